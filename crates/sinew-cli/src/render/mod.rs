//! `sinew render [FILE] [--anim INDEX|NAME|rest] [--times T1,T2,…] [--size WxH]
//! [--camera auto|INDEX] [--backend cpu|wgpu|vulkan] [-o OUT.png|OUT.gif]`: pictures of an
//! animation drawn with wgpu (any Vulkan driver, Mesa's lavapipe included): one tile per time
//! in one PNG, or, for a `.gif` output, an animated GIF of the clip at its own pace.
//!
//! Each tile or frame is one frame of the whole pipeline (`animate` → `TransformPropagation`
//! → skinning; the clip sampled alone from the rest pose as `sinew sample` does), then every
//! primitive of every mesh node of the default scene drawn by `sinew-render` (what it draws:
//! [`sinew_render::Renderer`]). Who skins: `SkinningSystem` on the CPU, its vertices uploaded
//! (`--backend cpu`); the wgpu `GpuSkinningSystem`, with the renderer on its device drawing
//! the output buffers in place (`--backend wgpu`); or the Vulkan back end on a device of its
//! own, its output read back and uploaded (`--backend vulkan`).
//!
//! The camera is the same for every tile or frame: by default framed on the union of all
//! their vertices (for a GPU back end, read back once for this), looking at the model's front
//! (+Z, glTF 2.0 §3.4) from a little above and to the right; with `--camera INDEX`, the first
//! node of the scene that uses `cameras[INDEX]`, with the spec's projection (§3.10.3) mapped
//! to wgpu's 0..1 depth.
//!
//! This module is the command: its arguments, the posing loop, tile sheets and GIFs.

use std::path::Path;

use sinew_animation::AnimationPlayer;
use sinew_gltf::GltfAsset;
use sinew_render::{
    gather_with, gpu_batches, wgpu, Bounds, Draw, Frame, GatherOptions, GpuBatch, Offscreen,
    Renderer, View,
};
use sinew_scene::glam::Mat4;
use sinew_scene::hecs::World;
use sinew_scene::{Camera, GlobalTransform};
use sinew_skinning::SkinningSystem;
use sinew_transform::TransformPropagation;

use crate::gpu::GpuCrowd;
use crate::sample::{parse_times, pose_clip, select, Selection};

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
        let mut crowd = match self.backend {
            "cpu" => None,
            name => Some(GpuCrowd::new(name, &mut world)?),
        };
        let (mut renderer, adapter) = renderer_for(crowd.as_ref())?;
        let materials = renderer.materials(asset);
        for warning in &materials.warnings {
            eprintln!("warning: {warning}");
        }
        // One frame of the pipeline at `time`: the draws in world space (and the GPU batches
        // when they are drawn in place), and the glTF camera's world matrix and projection if
        // one was asked for. `read_back`: a GPU back end's vertices come back to the CPU.
        let mut pose = |time: f32, read_back: bool| -> Result<Posed, String> {
            pose_clip(&mut world, player, anim, time, &mut propagation)?;
            let mut replaced = None;
            let mut batches = Vec::new();
            match &mut crowd {
                Some(crowd) => {
                    crowd.skin(&mut world)?;
                    match crowd {
                        #[cfg(feature = "wgpu")]
                        GpuCrowd::Wgpu(system) if !read_back => {
                            batches = gpu_batches(system, &world);
                        }
                        _ => replaced = Some(crowd.read_back()?),
                    }
                }
                None => {
                    let report = skinning.run(&mut world);
                    if let Some((_, e)) = report.errors.first() {
                        return Err(format!("skinning: {e}"));
                    }
                }
            }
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
            let options = GatherOptions {
                replaced: replaced.as_ref(),
                skip_gpu_skinned: !batches.is_empty(),
            };
            let draws = gather_with(&world, &asset.materials, &options);
            Ok(Posed {
                draws,
                batches,
                camera,
            })
        };

        // The automatic camera is the same for every time, framed on all of them: a first
        // pass finds their box (posing twice rather than keeping every time's vertices).
        let aspect = size.0 as f32 / size.1 as f32;
        let framing = match camera_node {
            Some(_) => None,
            None => {
                let mut bounds = Bounds::default();
                for &time in times {
                    bounds.add(&pose(time, true)?.draws);
                }
                Some(bounds.view(aspect))
            }
        };
        let offscreen = Offscreen::new(&renderer, size).map_err(|e| format!("--size: {e}"))?;
        for (k, &time) in times.iter().enumerate() {
            let posed = pose(time, false)?;
            let view = match &posed.camera {
                Some((global, camera)) => View::from_camera(global, camera, aspect),
                None => framing.unwrap_or_else(|| Bounds::default().view(aspect)),
            };
            let frame = Frame {
                draws: &posed.draws,
                batches: &posed.batches,
                ..Frame::new(view, &materials)
            };
            let picture = renderer
                .render_image(&offscreen, &frame)
                .map_err(|e| format!("render: {e}"))?;
            each(k, picture)?;
        }
        Ok(adapter)
    }
}

/// The renderer: on the wgpu skinning system's own device (its output drawn in place), else
/// on a device of its own; and the adapter's name.
fn renderer_for(crowd: Option<&GpuCrowd>) -> Result<(Renderer, String), String> {
    #[cfg(feature = "wgpu")]
    if let Some(GpuCrowd::Wgpu(system)) = crowd {
        let skinner = system.backend();
        // sRGB RGBA8 with 4 samples a pixel: WebGPU guarantees both on every adapter.
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let renderer = Renderer::new(skinner.device(), skinner.queue(), format, 4);
        return Ok((renderer, skinner.adapter_name()));
    }
    let _ = crowd;
    let renderer = Renderer::headless().map_err(|e| format!("render: {e}"))?;
    let adapter = renderer.adapter_name().to_owned();
    Ok((renderer, adapter))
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

/// One posed frame: its CPU draws, its GPU batches drawn in place, and the chosen glTF
/// camera's world matrix and projection.
struct Posed {
    draws: Vec<Draw>,
    batches: Vec<GpuBatch>,
    camera: Option<(Mat4, Camera)>,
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

    #[test]
    fn sizes() {
        assert_eq!(parse_size("320x240"), Ok((320, 240)));
        assert_eq!(parse_size(" 64 X 32"), Ok((64, 32)));
        for bad in ["0x10", "10x0", "5000x10", "abc", "10", "10x", "-1x5"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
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
