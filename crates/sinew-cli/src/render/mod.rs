//! `sinew render [FILE] [--anim INDEX|NAME|rest] [--times T1,T2,…] [--size WxH]
//! [--camera auto|INDEX] [--backend cpu|wgpu|vulkan] [-o OUT.png|OUT.gif]`: pictures of an
//! animation drawn with wgpu (any Vulkan driver, Mesa's lavapipe included): one tile per time
//! in one PNG, or, for a `.gif` output, an animated GIF of the clip at its own pace.
//!
//! Each tile or frame is one frame of the whole pipeline (`animate` → `TransformPropagation`
//! → `SkinningSystem` on the CPU, or with `--backend wgpu|vulkan` that GPU back end's output
//! read back; the clip sampled alone from the rest pose as `sinew sample` does), then every
//! primitive of every mesh node of the default scene drawn in world space: base colour (factor × `COLOR_0` × base colour texture, with `KHR_texture_transform` and
//! the glTF sampler; the diffuse ones for `KHR_materials_pbrSpecularGlossiness`), alpha
//! modes (`MASK` cut out, `BLEND` blended after the opaque ones), emissive factor, and a
//! Lambert light from above the camera, both faces lit (no culling, so the winding that a
//! negative-determinant node flips does not matter). A preview, not a PBR renderer: metal,
//! roughness, normal and occlusion maps and punctual lights are not drawn.
//!
//! The camera is the same for every tile or frame: by default framed on the union of all
//! their vertices, looking at the model's front (+Z, glTF 2.0 §3.4) from a little above and
//! to the right; with `--camera INDEX`, the first node of the scene that uses
//! `cameras[INDEX]`, with the spec's projection (§3.10.3) mapped to wgpu's 0..1 depth.

use std::collections::HashMap;
use std::path::Path;

use bytemuck::{Pod, Zeroable};
use sinew_animation::AnimationPlayer;
use sinew_gltf::GltfAsset;
use sinew_scene::glam::{Mat3, Mat4, Vec3, Vec4};
use sinew_scene::hecs::{Entity, World};
use sinew_scene::{
    Camera, GlobalTransform, Material, MeshBinding, Primitive, PrimitiveMode, Projection,
    TextureRef,
};
use sinew_skinning::{SkinnedMesh, SkinningSystem};
use sinew_transform::TransformPropagation;

use crate::gpu::{Deformed, GpuCrowd};
use crate::sample::{parse_times, pose_clip, select, Selection};
use draw::Renderer;

mod draw;

/// What `sinew render` was asked for.
pub struct Settings<'a> {
    /// The glTF file; the built-in demo when `None`.
    pub file: Option<&'a Path>,
    /// `--anim`: an index, a name or `rest`; the first animation when `None`.
    pub anim: Option<&'a str>,
    /// `--times`: comma-separated seconds.
    pub times: Option<&'a str>,
    /// `--size`: `WIDTHxHEIGHT` of one tile (or GIF frame).
    pub size: &'a str,
    /// `--camera`: `auto` or a glTF camera index.
    pub camera: &'a str,
    /// `--backend`: who skins, `cpu`, `wgpu` or `vulkan`.
    pub backend: &'a str,
    /// Where the PNG goes (or the animated GIF, for a name ending in `.gif`).
    pub output: &'a Path,
}

/// Loads the file, renders it and writes the PNG (or, for a `.gif` output, an animated GIF);
/// prints what it wrote.
pub fn run(settings: &Settings) -> Result<(), String> {
    let (label, asset) = crate::load(settings.file)?;
    let size = parse_size(settings.size)?;
    let camera = match settings.camera {
        "auto" => None,
        s => Some(
            s.parse::<usize>()
                .map_err(|_| format!("--camera {s:?}: expected auto or a camera index"))?,
        ),
    };
    let request = Request::new(
        &asset,
        settings.anim,
        settings.times,
        size,
        camera,
        settings.backend,
    )?;
    let is_gif = settings
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
    let (drawn, what) = if is_gif {
        let file = std::fs::File::create(settings.output)
            .map_err(|e| format!("{}: {e}", settings.output.display()))?;
        let movie = render_gif(&request, std::io::BufWriter::new(file))?;
        let what = format!(
            "{} frames of {:.0} ms, {}x{}",
            movie.drawn.times.len(),
            movie.delay.as_secs_f64() * 1e3,
            size.0,
            size.1
        );
        (movie.drawn, what)
    } else {
        let picture = render(&request)?;
        picture
            .image
            .save_with_format(settings.output, image::ImageFormat::Png)
            .map_err(|e| format!("{}: {e}", settings.output.display()))?;
        (picture.drawn, format!("{}x{} tiles", size.0, size.1))
    };
    let Drawn {
        times,
        animation,
        adapter,
    } = drawn;
    // Three decimals at most: the times are clamped to the clip, so rarely the ones typed.
    let short = |t: &f32| {
        let s = format!("{t:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    };
    let shown = match times.as_slice() {
        [only] => format!("1 frame at t = {} s", short(only)),
        [first, .., last] if times.len() > 8 => format!(
            "{} frames, t = {} to {} s",
            times.len(),
            short(first),
            short(last)
        ),
        _ => format!(
            "frames at t = {} s",
            times.iter().map(short).collect::<Vec<_>>().join(", ")
        ),
    };
    println!(
        "{label}: {animation} ({shown}), skinned on {}, drawn on {adapter}, {what} -> {}",
        settings.backend,
        settings.output.display()
    );
    Ok(())
}

/// Parses `WIDTHxHEIGHT` (each 1 to 4096).
fn parse_size(size: &str) -> Result<(u32, u32), String> {
    let bad = || format!("--size {size:?}: expected WIDTHxHEIGHT, e.g. 320x320 (1 to 4096 each)");
    let (w, h) = size.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(1..=4096).contains(&w) || !(1..=4096).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// A tile sheet written by [`render`].
pub struct Picture {
    /// The tiles, left to right and top to bottom in time order.
    pub image: image::RgbaImage,
    /// Its tiles.
    pub drawn: Drawn,
}

/// Tiles in a row up to this many; more make a square-ish grid.
const MAX_ROW: usize = 4;

/// The most tiles (times) one picture holds.
const MAX_TILES: usize = 64;

/// The largest picture: 16,384 pixels a side, 64 Mpixels (256 MiB) in all.
const MAX_IMAGE_SIDE: u32 = 16384;
const MAX_IMAGE_PIXELS: u64 = 1 << 26;

/// What to draw, checked from the command's arguments.
pub struct Request<'a> {
    asset: &'a GltfAsset,
    /// The animation, `None` for the rest pose.
    anim: Option<usize>,
    /// `--times`, clamped to the clip; `None`: each output's default.
    asked: Option<Vec<f32>>,
    size: (u32, u32),
    camera: Option<usize>,
    backend: &'a str,
}

impl<'a> Request<'a> {
    /// Checks the arguments: the animation (an index, a name or `rest`; the first one when
    /// `None`), `--times` (comma-separated seconds), the glTF camera's index (`None`: framed
    /// automatically) and who skins (`cpu`, `wgpu` or `vulkan`).
    pub fn new(
        asset: &'a GltfAsset,
        anim: Option<&str>,
        times: Option<&str>,
        size: (u32, u32),
        camera: Option<usize>,
        backend: &'a str,
    ) -> Result<Self, String> {
        if !matches!(backend, "cpu" | "wgpu" | "vulkan") {
            return Err(format!(
                "--backend {backend:?}: expected cpu, wgpu or vulkan"
            ));
        }
        let anim = match (anim, asset.animations.is_empty()) {
            (Some("all"), _) => {
                return Err("--anim all: render draws one animation; give its index or name".into())
            }
            (None, false) => Some(0),
            _ => match select(asset, anim)? {
                Selection::One(i) => Some(i),
                Selection::Rest | Selection::All => None,
            },
        };
        if let Some(i) = camera.filter(|&i| i >= asset.cameras.len()) {
            return Err(format!(
                "--camera {i}: the file has {} cameras",
                asset.cameras.len()
            ));
        }
        let mut request = Self {
            asset,
            anim,
            asked: None,
            size,
            camera,
            backend,
        };
        let duration = request.duration();
        request.asked = times
            .map(parse_times)
            .transpose()?
            .map(|t| t.iter().map(|t| t.clamp(0.0, duration)).collect());
        Ok(request)
    }

    /// The clip's duration (0 for the rest pose).
    fn duration(&self) -> f32 {
        self.anim.map_or(0.0, |a| self.asset.animations[a].duration)
    }

    /// The times to draw: the rest pose once; else `--times`, or `default` of the clip's
    /// duration.
    fn times(&self, default: impl FnOnce(f32) -> Vec<f32>) -> Vec<f32> {
        match (&self.asked, self.anim) {
            (_, None) => vec![0.0],
            (Some(t), _) => t.clone(),
            (None, _) => default(self.duration()),
        }
    }

    /// `"Run" (animations[2])`, or `rest pose`.
    fn animation(&self) -> String {
        match self.anim {
            Some(a) => match &self.asset.animations[a].name {
                Some(name) => format!("{name:?} (animations[{a}])"),
                None => format!("animations[{a}]"),
            },
            None => "rest pose".to_owned(),
        }
    }

    /// Poses and draws each time in turn, handing `each` the time's index and its picture;
    /// returns the adapter's name.
    fn draw(
        &self,
        times: &[f32],
        mut each: impl FnMut(usize, image::RgbaImage) -> Result<(), String>,
    ) -> Result<String, String> {
        let (asset, anim, size) = (self.asset, self.anim, self.size);
        let mut world = World::new();
        let instance = asset.spawn(&mut world).map_err(|e| e.to_string())?;
        let player = AnimationPlayer::new(&instance).map_err(|e| e.to_string())?;
        let player = world.spawn((player,));
        let camera_node = match self.camera {
            None => None,
            Some(i) => Some(
                (0..asset.nodes.len())
                    .filter(|&n| asset.nodes[n].camera == Some(i))
                    .find_map(|n| instance.entity(n))
                    .ok_or_else(|| {
                        format!("--camera {i}: no node of the scene uses cameras[{i}]")
                    })?,
            ),
        };
        let mut propagation = TransformPropagation::new();
        let mut skinning = SkinningSystem::new();
        // A GPU back end skins every deformed primitive instead, read back for drawing.
        let mut crowd = match self.backend {
            "cpu" => None,
            name => Some(GpuCrowd::new(name, &mut world)?),
        };
        // One frame of the pipeline at `time`: the draws in world space, and the glTF
        // camera's world matrix and projection if one was asked for.
        let mut pose = |time: f32| -> Result<Posed, String> {
            pose_clip(&mut world, player, anim, time, &mut propagation)?;
            let deformed = match &mut crowd {
                Some(crowd) => {
                    crowd.skin(&mut world)?;
                    Some(crowd.read_back()?)
                }
                None => {
                    let report = skinning.run(&mut world);
                    if let Some((_, e)) = report.errors.first() {
                        return Err(format!("skinning: {e}"));
                    }
                    None
                }
            };
            let camera = match camera_node {
                Some(node) => {
                    let global = world
                        .get::<&GlobalTransform>(node)
                        .map_err(|e| format!("camera node: {e}"))?;
                    let camera = world
                        .get::<&Camera>(node)
                        .map_err(|e| format!("camera node: {e}"))?;
                    Some((global.0.to_mat4(), (*camera).clone()))
                }
                None => None,
            };
            Ok((gather(&world, asset, deformed.as_ref()), camera))
        };

        // The automatic camera is the same for every time, framed on all of them: a first
        // pass finds their box (posing twice rather than keeping every time's vertices).
        let aspect = size.0 as f32 / size.1 as f32;
        let framing = match camera_node {
            Some(_) => None,
            None => {
                let mut bounds = Bounds::default();
                for &time in times {
                    bounds.add(&pose(time)?.0);
                }
                Some(bounds.view(aspect))
            }
        };
        let mut gpu = Renderer::new(asset, size)?;
        for (k, &time) in times.iter().enumerate() {
            let (draws, camera) = pose(time)?;
            let view = match &camera {
                Some((global, camera)) => View::from_camera(global, camera, aspect),
                None => framing.unwrap_or_else(|| Bounds::default().view(aspect)),
            };
            each(k, gpu.draw(&draws, &view)?)?;
        }
        Ok(gpu.adapter.clone())
    }
}

/// What a render drew.
pub struct Drawn {
    /// The time of each tile or frame, seconds.
    pub times: Vec<f32>,
    /// Which animation (`"Run" (animations[2])`, or `rest pose`).
    pub animation: String,
    /// The adapter that drew it.
    pub adapter: String,
}

/// Draws `request` at its times (default: four evenly spaced over the clip), one tile of its
/// size each, into one picture.
pub fn render(request: &Request) -> Result<Picture, String> {
    let times = request.times(|duration| (0..4).map(|i| duration * i as f32 / 4.0).collect());
    if times.len() > MAX_TILES {
        return Err(format!(
            "--times: {} times; at most {MAX_TILES} tiles",
            times.len()
        ));
    }
    let columns = if times.len() <= MAX_ROW {
        times.len()
    } else {
        (times.len() as f32).sqrt().ceil() as usize
    };
    let rows = times.len().div_ceil(columns);
    let size = request.size;
    let (width, height) = (size.0 * columns as u32, size.1 * rows as u32);
    if width > MAX_IMAGE_SIDE
        || height > MAX_IMAGE_SIDE
        || u64::from(width) * u64::from(height) > MAX_IMAGE_PIXELS
    {
        return Err(format!(
            "{} tiles of {}x{} make a {width}x{height} image; at most {MAX_IMAGE_SIDE} pixels \
             a side and {MAX_IMAGE_PIXELS} in all (fewer --times or a smaller --size)",
            times.len(),
            size.0,
            size.1
        ));
    }
    let mut image = image::RgbaImage::new(width, height);
    let adapter = request.draw(&times, |k, tile| {
        let (x, y) = ((k % columns) as u32 * size.0, (k / columns) as u32 * size.1);
        image::imageops::replace(&mut image, &tile, i64::from(x), i64::from(y));
        Ok(())
    })?;
    Ok(Picture {
        image,
        drawn: Drawn {
            times,
            animation: request.animation(),
            adapter,
        },
    })
}

/// Frames a second of an animated GIF (its delays count hundredths of a second, so 25 is
/// exact), and the most frames one holds (10 s at that rate; longer clips get fewer a
/// second).
const GIF_FPS: f32 = 25.0;
const MAX_GIF_FRAMES: usize = 250;

/// An animated GIF written by [`render_gif`].
pub struct Movie {
    /// How long each frame shows.
    pub delay: std::time::Duration,
    /// Its frames.
    pub drawn: Drawn,
}

/// Draws `request` as an animated GIF into `out`, looping: by default the whole clip at 25
/// frames a second (fewer for clips over 10 s), else one frame per `--times` entry shown for
/// 1/25 s each. Frames are encoded as they are drawn, so memory holds one.
pub fn render_gif(request: &Request, out: impl std::io::Write) -> Result<Movie, String> {
    let times = request.times(|duration| {
        let n = ((duration * GIF_FPS).ceil() as usize).clamp(1, MAX_GIF_FRAMES);
        (0..n).map(|i| duration * i as f32 / n as f32).collect()
    });
    let frames = times.len();
    if frames > MAX_GIF_FRAMES {
        return Err(format!(
            "--times: {frames} times; at most {MAX_GIF_FRAMES} frames"
        ));
    }
    // The clip's own pace when the times are the default ones, else 1/25 s a frame.
    let delay = if request.asked.is_none() && request.anim.is_some() && frames > 1 {
        std::time::Duration::from_secs_f32(request.duration() / frames as f32)
    } else {
        std::time::Duration::from_secs_f32(1.0 / GIF_FPS)
    };
    let mut encoder = image::codecs::gif::GifEncoder::new_with_speed(out, 10);
    encoder
        .set_repeat(image::codecs::gif::Repeat::Infinite)
        .map_err(|e| format!("GIF: {e}"))?;
    let bar = crate::progress::bar(frames as u64, "render: GIF frames");
    let adapter = request.draw(&times, |_, picture| {
        let frame =
            image::Frame::from_parts(picture, 0, 0, image::Delay::from_saturating_duration(delay));
        bar.inc(1);
        encoder.encode_frame(frame).map_err(|e| format!("GIF: {e}"))
    })?;
    bar.finish_and_clear();
    Ok(Movie {
        delay,
        drawn: Drawn {
            times,
            animation: request.animation(),
            adapter,
        },
    })
}

/// One posed frame: its draws, and the chosen glTF camera's world matrix and projection.
type Posed = (Vec<Draw>, Option<(Mat4, Camera)>);

/// One vertex as the shader reads it, in world space.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    /// Zero when the primitive has no normals (the shader then shades the face flat).
    normal: [f32; 3],
    color: [f32; 4],
    uv: [f32; 2],
}

/// How a draw's indices connect its vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Topology {
    Triangles,
    Lines,
    Points,
}

/// One primitive of one mesh node, ready to draw.
struct Draw {
    /// Index into the asset's materials; `None`: the default material.
    material: Option<usize>,
    topology: Topology,
    vertices: Vec<Vertex>,
    /// As a list of `topology` (strips, fans and loops unrolled).
    indices: Vec<u32>,
}

/// Every primitive of every mesh node in `world`, in world space: deformed as a GPU back end
/// read them back (`gpu`, by node and primitive), else as `SkinningSystem` deformed them,
/// else as the mesh has them.
fn gather(
    world: &World,
    asset: &GltfAsset,
    gpu: Option<&HashMap<(Entity, usize), Deformed>>,
) -> Vec<Draw> {
    let mut draws = Vec::new();
    let mut query = world.query::<(Entity, &MeshBinding, &GlobalTransform, Option<&SkinnedMesh>)>();
    for (entity, binding, global, deformed) in query.iter() {
        let g = global.0.to_mat4();
        // Normals go through the inverse transpose of the upper 3×3 (non-uniform scale).
        let normal_matrix = Mat3::from_mat4(g).inverse().transpose();
        for (index, prim) in binding.mesh.primitives.iter().enumerate() {
            if prim.positions.is_empty() {
                continue; // clients may skip primitives without POSITION (glTF 2.0 §3.7.2.1)
            }
            let from_gpu = gpu.and_then(|g| g.get(&(entity, index)));
            let from_cpu = deformed.and_then(|d| d.primitives.get(index));
            let (positions, normals) = match (from_gpu, from_cpu) {
                (Some((p, n)), _) if p.len() == prim.positions.len() => (p, n.as_ref()),
                (_, Some(d)) if d.positions.len() == prim.positions.len() => {
                    (&d.positions, d.normals.as_ref())
                }
                _ => (&prim.positions, prim.normals.as_ref()),
            };
            let material = binding.materials.get(index).copied().flatten();
            let texture = material
                .and_then(|m| asset.materials.get(m))
                .and_then(|m| base_color(m).1);
            // KHR_texture_transform's `uv' = T · R · S · uv`, with R the rotation matrix its
            // spec gives ((cos, sin), (−sin, cos)): its sine and cosine once a primitive.
            let uvs = texture.and_then(|t| {
                let set = t.transform.and_then(|x| x.tex_coord).unwrap_or(t.tex_coord);
                let transform = t
                    .transform
                    .map(|x| (x.rotation.sin_cos(), x.scale, x.offset));
                prim.texcoords.get(set as usize).map(|uv| (uv, transform))
            });
            let vertices = (0..positions.len())
                .map(|v| {
                    let n = normals.and_then(|n| n.get(v)).map_or(Vec3::ZERO, |&n| {
                        (normal_matrix * Vec3::from(n)).normalize_or_zero()
                    });
                    let uv = uvs.and_then(|(uv, transform)| {
                        let [u, w] = *uv.get(v)?;
                        Some(match transform {
                            Some(((s, c), scale, offset)) => {
                                let (su, sv) = (scale[0] * u, scale[1] * w);
                                [c * su + s * sv + offset[0], -s * su + c * sv + offset[1]]
                            }
                            None => [u, w],
                        })
                    });
                    Vertex {
                        position: g.transform_point3(Vec3::from(positions[v])).to_array(),
                        normal: n.to_array(),
                        color: prim
                            .colors
                            .first()
                            .and_then(|c| c.get(v))
                            .copied()
                            .unwrap_or([1.0; 4]),
                        uv: uv.unwrap_or([0.0; 2]),
                    }
                })
                .collect();
            let (topology, indices) = list_indices(prim);
            draws.push(Draw {
                material,
                topology,
                vertices,
                indices,
            });
        }
    }
    draws
}

/// The base colour factor and texture the shader multiplies: the metallic-roughness ones,
/// or the diffuse ones of `KHR_materials_pbrSpecularGlossiness`.
fn base_color(material: &Material) -> ([f32; 4], Option<TextureRef>) {
    match &material.specular_glossiness {
        Some(sg) => (sg.diffuse_factor, sg.diffuse_texture),
        None => (material.base_color_factor, material.base_color_texture),
    }
}

/// The primitive's indices as a plain list of its topology (glTF 2.0 §3.7.2.1): strips and
/// fans unrolled into triangles, strips and loops into line segments.
fn list_indices(prim: &Primitive) -> (Topology, Vec<u32>) {
    let index: Vec<u32> = match &prim.indices {
        Some(i) => i.clone(),
        None => (0..prim.positions.len() as u32).collect(),
    };
    let n = index.len();
    match prim.mode {
        PrimitiveMode::Points => (Topology::Points, index),
        PrimitiveMode::Lines => (Topology::Lines, index[..n - n % 2].to_vec()),
        PrimitiveMode::LineStrip | PrimitiveMode::LineLoop => {
            let mut out: Vec<u32> = index.windows(2).flatten().copied().collect();
            if prim.mode == PrimitiveMode::LineLoop && n > 2 {
                out.extend([index[n - 1], index[0]]);
            }
            (Topology::Lines, out)
        }
        PrimitiveMode::Triangles => (Topology::Triangles, index[..n - n % 3].to_vec()),
        PrimitiveMode::TriangleStrip => (
            Topology::Triangles,
            (0..n.saturating_sub(2))
                .flat_map(|i| match i % 2 {
                    0 => [index[i], index[i + 1], index[i + 2]],
                    _ => [index[i + 1], index[i], index[i + 2]],
                })
                .collect(),
        ),
        PrimitiveMode::TriangleFan => (
            Topology::Triangles,
            (1..n.saturating_sub(1))
                .flat_map(|i| [index[i], index[i + 1], index[0]])
                .collect(),
        ),
    }
}

/// Where the camera is and how it projects.
#[derive(Clone, Copy, Debug)]
struct View {
    view_projection: Mat4,
    eye: Vec3,
    /// Towards the light, in world space.
    light: Vec3,
}

impl View {
    /// The view of a glTF camera whose node has the global matrix `global`: it looks down
    /// its local −Z (§3.10.1); the spec's projection is OpenGL's (z in −w..w), mapped here to
    /// wgpu's 0..w.
    fn from_camera(global: &Mat4, camera: &Camera, aspect: f32) -> Self {
        let to_zero_one = Mat4::from_cols(
            Vec4::X,
            Vec4::Y,
            Vec4::Z * 0.5,
            Vec4::new(0.0, 0.0, 0.5, 1.0),
        );
        Self::new(to_zero_one * camera.projection(aspect), *global)
    }

    /// With the camera's world matrix `camera` (its inverse is the view matrix).
    fn new(projection: Mat4, camera: Mat4) -> Self {
        let eye = camera.w_axis.truncate();
        // From above and to the left of the camera, a little towards the model.
        let light = (camera.x_axis.truncate() * -0.4
            + camera.y_axis.truncate() * 0.8
            + camera.z_axis.truncate() * 0.6)
            .normalize_or(Vec3::Y);
        Self {
            view_projection: projection * camera.inverse(),
            eye,
            light,
        }
    }
}

/// The box around the finite vertex positions seen so far.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    lo: Vec3,
    hi: Vec3,
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            lo: Vec3::splat(f32::INFINITY),
            hi: Vec3::splat(f32::NEG_INFINITY),
        }
    }
}

impl Bounds {
    fn add(&mut self, draws: &[Draw]) {
        for v in draws.iter().flat_map(|d| &d.vertices) {
            let p = Vec3::from(v.position);
            if p.is_finite() {
                self.lo = self.lo.min(p);
                self.hi = self.hi.max(p);
            }
        }
    }

    /// A camera that sees the whole box: looking at it from the front (+Z), 25° to the
    /// right and 15° above, with a 40° vertical field of view, as close as its corners allow.
    fn view(self, aspect: f32) -> View {
        let (lo, hi) = if self.lo.x > self.hi.x {
            (Vec3::splat(-1.0), Vec3::splat(1.0)) // nothing to see
        } else {
            (self.lo, self.hi)
        };
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-4);
        let yfov = 40f32.to_radians();
        let (azimuth, elevation) = (25f32.to_radians(), 15f32.to_radians());
        let direction = Vec3::new(
            azimuth.sin() * elevation.cos(),
            elevation.sin(),
            azimuth.cos() * elevation.cos(),
        );
        let forward = -direction;
        let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(forward);
        // The nearest distance from the centre at which every corner of the box is inside both
        // fields of view: a corner at (x, y) across and z towards the camera needs
        // |x| <= tan(half horizontal fov) · (distance − z), and so for y.
        let (tan_y, tan_x) = ((0.5 * yfov).tan(), (0.5 * yfov).tan() * aspect);
        let mut distance: f32 = radius * 1e-3;
        for corner in 0..8 {
            let pick = |bit: usize, a: f32, b: f32| if corner & bit == 0 { a } else { b };
            let p = Vec3::new(
                pick(1, lo.x, hi.x),
                pick(2, lo.y, hi.y),
                pick(4, lo.z, hi.z),
            ) - center;
            let z = p.dot(direction);
            distance = distance
                .max(p.dot(right).abs() / tan_x + z)
                .max(p.dot(up).abs() / tan_y + z);
        }
        let distance = distance * 1.08; // a margin
        let eye = center + direction * distance;
        let near = (distance - radius * 1.5).max(distance * 1e-3);
        let far = distance + radius * 1.5;
        // The camera's world matrix: it looks down its −Z at the centre, +Y up.
        let world = Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            (-forward).extend(0.0),
            eye.extend(1.0),
        );
        let camera = Camera {
            name: None,
            projection: Projection::Perspective {
                yfov,
                aspect_ratio: Some(aspect),
                znear: near,
                zfar: Some(far),
            },
        };
        View::from_camera(&world, &camera, aspect)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`render`] of a [`Request`] from these arguments.
    fn sheet(
        asset: &GltfAsset,
        anim: Option<&str>,
        times: Option<&str>,
        size: (u32, u32),
        camera: Option<usize>,
        backend: &str,
    ) -> Result<Picture, String> {
        render(&Request::new(asset, anim, times, size, camera, backend)?)
    }

    /// [`render_gif`] of a [`Request`] from these arguments.
    fn gif(
        asset: &GltfAsset,
        anim: Option<&str>,
        times: Option<&str>,
        size: (u32, u32),
        out: impl std::io::Write,
    ) -> Result<Movie, String> {
        render_gif(&Request::new(asset, anim, times, size, None, "cpu")?, out)
    }

    fn primitive(mode: PrimitiveMode, vertices: usize, indices: Option<Vec<u32>>) -> Primitive {
        Primitive {
            mode,
            indices,
            vertex_count: vertices,
            positions: vec![[0.0; 3]; vertices],
            ..Default::default()
        }
    }

    #[test]
    fn sizes() {
        assert_eq!(parse_size("320x240"), Ok((320, 240)));
        assert_eq!(parse_size(" 64 X 32"), Ok((64, 32)));
        for bad in ["0x10", "10x0", "5000x10", "abc", "10", "10x", "-1x5"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn topologies_become_lists() {
        // glTF 2.0 §3.7.2.1: strip triangle i is (i, i+1, i+2), odd ones (i+1, i, i+2).
        let strip = primitive(PrimitiveMode::TriangleStrip, 5, None);
        assert_eq!(
            list_indices(&strip),
            (Topology::Triangles, vec![0, 1, 2, 2, 1, 3, 2, 3, 4])
        );
        let fan = primitive(PrimitiveMode::TriangleFan, 4, Some(vec![3, 2, 1, 0]));
        assert_eq!(
            list_indices(&fan),
            (Topology::Triangles, vec![2, 1, 3, 1, 0, 3])
        );
        let looped = primitive(PrimitiveMode::LineLoop, 3, None);
        assert_eq!(
            list_indices(&looped),
            (Topology::Lines, vec![0, 1, 1, 2, 2, 0])
        );
        let strip = primitive(PrimitiveMode::LineStrip, 3, None);
        assert_eq!(list_indices(&strip), (Topology::Lines, vec![0, 1, 1, 2]));
        // Incomplete trailing primitives are dropped; too few vertices draw nothing.
        let lines = primitive(PrimitiveMode::Lines, 3, None);
        assert_eq!(list_indices(&lines), (Topology::Lines, vec![0, 1]));
        let triangles = primitive(PrimitiveMode::Triangles, 4, None);
        assert_eq!(
            list_indices(&triangles),
            (Topology::Triangles, vec![0, 1, 2])
        );
        for mode in [PrimitiveMode::TriangleStrip, PrimitiveMode::TriangleFan] {
            assert!(list_indices(&primitive(mode, 2, None)).1.is_empty());
        }
        assert!(list_indices(&primitive(PrimitiveMode::LineStrip, 1, None))
            .1
            .is_empty());
        let points = primitive(PrimitiveMode::Points, 2, None);
        assert_eq!(list_indices(&points), (Topology::Points, vec![0, 1]));
    }

    /// Clip-space position of `p` as x/w, y/w, z/w.
    fn project(view: &View, p: Vec3) -> Vec3 {
        let c = view.view_projection * p.extend(1.0);
        c.truncate() / c.w
    }

    #[test]
    fn the_automatic_camera_sees_every_vertex() {
        let points = [
            [0.0, 0.0, 0.0],
            [4.0, 1.0, -2.0],
            [-1.0, 7.0, 3.0],
            [2.0, -3.0, 0.5],
        ];
        let draw = Draw {
            material: None,
            topology: Topology::Points,
            vertices: points
                .iter()
                .map(|&position| Vertex {
                    position,
                    normal: [0.0; 3],
                    color: [1.0; 4],
                    uv: [0.0; 2],
                })
                .collect(),
            indices: vec![0, 1, 2, 3],
        };
        for aspect in [0.5, 1.0, 3.0] {
            let mut bounds = Bounds::default();
            bounds.add(std::slice::from_ref(&draw));
            let view = bounds.view(aspect);
            let mut widest: f32 = 0.0;
            for p in points {
                let ndc = project(&view, Vec3::from(p));
                assert!(ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0, "{aspect}: {ndc}");
                assert!(ndc.z > 0.0 && ndc.z < 1.0, "{aspect}: depth {}", ndc.z);
                widest = widest.max(ndc.x.abs()).max(ndc.y.abs());
            }
            // Framed closely: the box's corners may stick out further than the points.
            assert!(
                widest > 0.5,
                "{aspect}: the model fills {widest} of the frame"
            );
            // Looking at the front (+Z) from above.
            assert!(view.eye.z > 0.0 && view.eye.y > 2.0);
        }
    }

    #[test]
    fn a_gltf_camera_maps_its_depth_range_to_zero_one() {
        let camera = Camera {
            name: None,
            projection: Projection::Perspective {
                yfov: 1.0,
                aspect_ratio: None,
                znear: 0.5,
                zfar: Some(10.0),
            },
        };
        // The camera at (0, 0, 5), looking down −Z (§3.10.1).
        let global = Mat4::from_translation(Vec3::new(0.0, 0.0, 5.0));
        let view = View::from_camera(&global, &camera, 1.0);
        assert!(project(&view, Vec3::new(0.0, 0.0, 4.5)).z.abs() < 1e-6);
        assert!((project(&view, Vec3::new(0.0, 0.0, -5.0)).z - 1.0).abs() < 1e-5);
        assert_eq!(view.eye, Vec3::new(0.0, 0.0, 5.0));
        let orthographic = Camera {
            name: None,
            projection: Projection::Orthographic {
                xmag: 2.0,
                ymag: 2.0,
                znear: 1.0,
                zfar: 3.0,
            },
        };
        let view = View::from_camera(&global, &orthographic, 1.0);
        let p = project(&view, Vec3::new(2.0, -2.0, 3.0));
        assert!((p - Vec3::new(1.0, -1.0, 0.5)).length() < 1e-5, "{p}");
    }

    #[test]
    fn bad_requests_are_refused_before_any_drawing() {
        let demo = GltfAsset::demo();
        let err = |anim, times, size, camera| {
            sheet(&demo, anim, times, size, camera, "cpu")
                .err()
                .unwrap()
        };
        assert!(err(Some("all"), None, (8, 8), None).contains("one animation"));
        assert!(err(Some("nope"), None, (8, 8), None).contains("no animation"));
        assert!(err(None, None, (8, 8), Some(99)).contains("--camera 99: the file has"));
        assert!(err(None, Some("0,x"), (8, 8), None).contains("--times"));
        let many = vec!["0"; 65].join(",");
        assert!(err(None, Some(&many), (8, 8), None).contains("at most 64"));
        assert!(err(None, Some("0,1,2,3,4"), (4096, 4096), None).contains("at most"));
    }

    /// The demo drawn at two times: tiles of the asked size side by side, background at the
    /// corners, the character in the middle, and the two poses different. Skips without a
    /// GPU adapter unless `SINEW_REQUIRE_GPU=1`.
    #[test]
    fn the_demo_walks() {
        let demo = GltfAsset::demo();
        let rendered = sheet(&demo, None, Some("0,0.45"), (96, 128), None, "cpu");
        let Some(picture) = crate::unless_no_gpu("render", rendered) else {
            return;
        };
        let image = &picture.image;
        assert_eq!(image.dimensions(), (192, 128));
        assert_eq!(picture.drawn.times, [0.0, 0.45]);
        let background = *image.get_pixel(0, 0);
        for (x, y) in [(95, 0), (96, 127), (191, 127)] {
            assert_eq!(*image.get_pixel(x, y), background);
        }
        let tile = |k: u32| image::imageops::crop_imm(image, 96 * k, 0, 96, 128).to_image();
        let (a, b) = (tile(0), tile(1));
        let model = |t: &image::RgbaImage| t.pixels().filter(|&&p| p != background).count();
        // The character covers a good part of each tile, and not all of it.
        for t in [&a, &b] {
            let covered = model(t) as f32 / (96.0 * 128.0);
            assert!((0.05..0.8).contains(&covered), "covered {covered}");
            assert!(t.pixels().all(|p| p[3] == 255), "opaque everywhere");
        }
        // The silhouettes differ (shading alone would change too if only normals moved).
        let differing = a
            .pixels()
            .zip(b.pixels())
            .filter(|&(p, q)| (*p == background) != (*q == background))
            .count();
        assert!(
            differing > 50,
            "the pose changed ({differing} pixels differ)"
        );
    }

    /// Drawn from a GPU back end's vertices, the demo looks as drawn from the CPU's (a few
    /// edge pixels may differ with the last bits of the positions). Skips without a GPU
    /// adapter unless `SINEW_REQUIRE_GPU=1`.
    #[test]
    fn gpu_skinned_pictures_match_the_cpu_ones() {
        let demo = GltfAsset::demo();
        let draw = |backend| sheet(&demo, None, Some("0.45"), (96, 128), None, backend);
        let Some(cpu) = crate::unless_no_gpu("render", draw("cpu")) else {
            return;
        };
        for &backend in crate::GPU_BACKENDS {
            let gpu = draw(backend).unwrap().image;
            let differing = cpu
                .image
                .pixels()
                .zip(gpu.pixels())
                .filter(|(p, q)| p != q)
                .count();
            assert!(
                differing <= 96 * 128 / 200,
                "{backend}: {differing} pixels differ"
            );
        }
        assert!(sheet(&demo, None, None, (8, 8), None, "metal")
            .err()
            .unwrap()
            .contains("expected cpu, wgpu or vulkan"));
    }

    /// An animated GIF of the demo's walk: by default the whole clip at its own pace, every
    /// frame the asked size, the pose moving between frames, looping. Skips without a GPU
    /// adapter unless `SINEW_REQUIRE_GPU=1`.
    #[test]
    fn the_demo_walks_in_a_gif() {
        use image::AnimationDecoder;
        let demo = GltfAsset::demo();
        let mut bytes = Vec::new();
        let made = gif(&demo, None, None, (48, 64), &mut bytes);
        let Some(movie) = crate::unless_no_gpu("render", made) else {
            return;
        };
        let duration = demo.animations[0].duration;
        let expected = (duration * GIF_FPS).ceil() as usize;
        assert_eq!(movie.drawn.times.len(), expected);
        assert!((movie.delay.as_secs_f32() * expected as f32 - duration).abs() < 1e-3);
        let decoder = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(&bytes)).unwrap();
        let frames = decoder.into_frames().collect_frames().unwrap();
        assert_eq!(frames.len(), expected);
        for f in &frames {
            assert_eq!(f.buffer().dimensions(), (48, 64));
        }
        let (first, middle) = (frames[0].buffer(), frames[expected / 2].buffer());
        let differing = first
            .pixels()
            .zip(middle.pixels())
            .filter(|(p, q)| p != q)
            .count();
        assert!(differing > 30, "the pose moved ({differing} pixels differ)");

        let many = vec!["0"; MAX_GIF_FRAMES + 1].join(",");
        let err = gif(&demo, None, Some(&many), (8, 8), Vec::new());
        assert!(err.err().unwrap().contains("at most 250 frames"));
    }
}
