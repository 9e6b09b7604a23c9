//! `sinew sample [FILE] [--anim all|INDEX|NAME|rest] [--times T1,T2,…] [-o OUT.json]
//! [--backend cpu|wgpu|vulkan]`:
//! world matrices of every node and world-space vertices of every primitive, each chosen
//! animation sampled alone from the rest pose, in the JSON format of `../shared/oracle` (see
//! its README), so the two compare directly.
//!
//! One frame of the whole pipeline per sample: `animate` → `TransformPropagation` →
//! `SkinningSystem`. Every vertex is written (`vertexStride` 1). With `--backend wgpu|vulkan`
//! the skinned and morphed primitives' vertices come from the GPU back end instead (same
//! joint matrices and morph weights, one submission per sample).

use std::fmt::Write as _;
use std::path::Path;

use sinew_animation::{animate, AnimationPlayer};
use sinew_gltf::GltfAsset;
use sinew_scene::glam::Mat4;
use sinew_scene::glam::{Mat3, Vec3};
use sinew_scene::hecs::{Entity, World};
use sinew_scene::{GlobalTransform, MeshBinding, SceneInstance, SkinBinding};
use sinew_skinning::{SkinnedMesh, SkinningSystem};
use sinew_transform::{Prefetch, TransformPropagation};

/// Which animations `--anim` selects.
#[derive(Debug, PartialEq)]
pub(crate) enum Selection {
    Rest,
    All,
    One(usize),
}

pub(crate) fn select(asset: &GltfAsset, anim: Option<&str>) -> Result<Selection, String> {
    let count = asset.animations.len();
    match anim {
        None if count == 0 => Ok(Selection::Rest),
        None | Some("all") => Ok(Selection::All),
        Some("rest") => Ok(Selection::Rest),
        Some(s) => {
            if let Ok(i) = s.parse::<usize>() {
                if i < count {
                    return Ok(Selection::One(i));
                }
                return Err(format!("--anim {i}: the file has {count} animations"));
            }
            asset
                .animations
                .iter()
                .position(|a| a.name.as_deref() == Some(s))
                .map(Selection::One)
                .ok_or_else(|| format!("--anim {s:?}: no animation of that name"))
        }
    }
}

/// Parses `--times` (comma-separated seconds).
pub(crate) fn parse_times(times: &str) -> Result<Vec<f32>, String> {
    times
        .split(',')
        .map(|t| {
            let v: f32 = t
                .trim()
                .parse()
                .map_err(|_| format!("--times: {t:?} is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("--times: {t:?} is not finite"))
            }
        })
        .collect()
}

/// A float as the shortest decimal that parses back to the same `f32` (the oracle's
/// convention); Rust's `Display` for `f32` is exactly that.
fn num(out: &mut String, v: f32) {
    if v == 0.0 {
        out.push('0'); // also for -0.0
    } else {
        write!(out, "{v}").expect("write to String");
    }
}

fn json_str(s: Option<&str>) -> String {
    match s {
        Some(s) => serde_json::to_string(s).expect("string"),
        None => "null".to_owned(),
    }
}

/// Nodes of the default scene (all nodes reachable from its roots; every node when the file
/// has no scenes), by index.
fn scene_membership(asset: &GltfAsset) -> Vec<bool> {
    let mut member = vec![false; asset.nodes.len()];
    let roots: Vec<usize> = match asset.default_scene {
        Some(s) => asset.scenes[s].nodes.clone(),
        None => (0..asset.nodes.len())
            .filter(|&i| asset.nodes[i].parent.is_none())
            .collect(),
    };
    let mut stack = roots;
    while let Some(n) = stack.pop() {
        if n < member.len() && !member[n] {
            member[n] = true;
            stack.extend(&asset.nodes[n].children);
        }
    }
    member
}

#[cfg(any(feature = "wgpu", feature = "vulkan"))]
use crate::gpu::{Deformed, GpuCrowd};

/// One primitive's vertices: positions and normals, in the mesh node's space.
#[cfg(not(any(feature = "wgpu", feature = "vulkan")))]
type Deformed = (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>);

/// Stands in for the GPU crowd when sinew is built without GPU back ends: it cannot be made.
#[cfg(not(any(feature = "wgpu", feature = "vulkan")))]
enum GpuCrowd {}

#[cfg(not(any(feature = "wgpu", feature = "vulkan")))]
impl GpuCrowd {
    fn new(backend: &str, _: &mut World) -> Result<Self, String> {
        Err(format!(
            "--backend {backend}: sinew was built without GPU skinning (rebuild with `--features {backend}`)"
        ))
    }

    fn skin(&mut self, _: &mut World) -> Result<(), String> {
        match *self {}
    }

    fn read_back(&mut self) -> Result<GpuVertices, String> {
        match *self {}
    }
}

/// Poses `world` at `time` of clip `anim` (`None`: the rest pose), played alone from the rest
/// pose by the `AnimationPlayer` on `player`, and propagates: animation first, then
/// propagation, the order every frame needs.
pub(crate) fn pose_clip(
    world: &mut World,
    player: Entity,
    anim: Option<usize>,
    time: f32,
    propagation: &mut TransformPropagation,
) -> Result<(), String> {
    {
        let mut p = world
            .get::<&mut AnimationPlayer>(player)
            .map_err(|e| e.to_string())?;
        match anim {
            None => p.stop(),
            Some(a) => p.play(a).map_err(|e| e.to_string())?.seek(time),
        }
    }
    animate(world, 0.0);
    propagation.run(world).map_err(|e| e.to_string())
}

/// Samples and returns the JSON text, the vertices skinned by `backend` (`cpu`, `wgpu` or
/// `vulkan`).
pub fn sample_json(
    label: &str,
    asset: &GltfAsset,
    anim: Option<&str>,
    times: Option<&str>,
    vertices: bool,
    backend: &str,
) -> Result<String, String> {
    if !matches!(backend, "cpu" | "wgpu" | "vulkan") {
        return Err(format!(
            "--backend {backend:?}: expected cpu, wgpu or vulkan"
        ));
    }
    let selection = select(asset, anim)?;
    let times = times.map(parse_times).transpose()?;
    let mut world = World::new();
    let instance = asset.spawn(&mut world).map_err(|e| e.to_string())?;
    let player = AnimationPlayer::new(&instance).map_err(|e| e.to_string())?;
    let player = world.spawn((player,));
    // Skinning runs between two propagations: prefetch the rows (see `Prefetch`).
    let mut propagation = TransformPropagation::new().with_prefetch(Prefetch::Always);
    let mut skinning = SkinningSystem::new();
    // Built once: the GPU back end uploads the meshes once and skins every sample from them.
    let mut gpu = if vertices && backend != "cpu" {
        Some(GpuCrowd::new(backend, &mut world)?)
    } else {
        None
    };
    let scene = Scene::new(asset, &instance, vertices);

    let mut out = header(label, asset);
    let anims: Vec<Option<usize>> = match selection {
        Selection::Rest => vec![None],
        Selection::All => (0..asset.animations.len()).map(Some).collect(),
        Selection::One(i) => vec![Some(i)],
    };
    let mut first = true;
    let bar = crate::progress::bar(anims.len() as u64, "sample: animations");
    for anim in anims {
        bar.inc(1);
        let duration = anim.map_or(0.0, |a| asset.animations[a].duration);
        let sample_times: Vec<f32> = match (&times, anim) {
            (_, None) => vec![0.0],
            (Some(t), _) => t.iter().map(|t| t.clamp(0.0, duration)).collect(),
            (None, _) => (0..=10).map(|i| duration * i as f32 / 10.0).collect(),
        };
        for time in sample_times {
            pose_clip(&mut world, player, anim, time, &mut propagation)?;
            let worlds: Vec<Option<Mat4>> = (0..asset.nodes.len())
                .map(|n| {
                    let e = instance.entity(n)?;
                    world.get::<&GlobalTransform>(e).ok().map(|g| g.0.to_mat4())
                })
                .collect();
            // The GPU back end, when asked for, skins every deformed primitive; else the CPU one.
            let gpu_out = match &mut gpu {
                Some(crowd) => {
                    crowd.skin(&mut world)?;
                    crowd.read_back()?
                }
                None => {
                    if vertices {
                        let report = skinning.run(&mut world);
                        if let Some((_, e)) = report.errors.first() {
                            return Err(format!("skinning: {e}"));
                        }
                    }
                    Default::default()
                }
            };
            if !first {
                out.push(',');
            }
            first = false;
            scene.write_sample(&mut out, &world, anim, time, &worlds, &gpu_out);
        }
    }
    bar.finish_and_clear();
    out.push_str("]}\n");
    Ok(out)
}

/// The start of the JSON: the asset's label and its animations, up to the samples' list.
fn header(label: &str, asset: &GltfAsset) -> String {
    let mut out = String::new();
    write!(
        out,
        "{{\"asset\":{},\"animations\":[",
        json_str(Some(label))
    )
    .expect("write");
    for (i, a) in asset.animations.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        write!(
            out,
            "{{\"index\":{i},\"name\":{},\"duration\":",
            json_str(a.name.as_deref())
        )
        .expect("write");
        num(&mut out, a.duration);
        out.push('}');
    }
    out.push_str("],\"samples\":[");
    out
}

/// The vertices the GPU back end read back, by mesh entity and primitive.
type GpuVertices = std::collections::HashMap<(Entity, usize), Deformed>;

/// What does not change from sample to sample.
struct Scene<'a> {
    asset: &'a GltfAsset,
    instance: &'a SceneInstance,
    /// The spawned nodes, by index, sorted.
    spawned: Vec<usize>,
    /// Per node: whether it is in the default scene.
    member: Vec<bool>,
    /// The spawned nodes in and out of the scene.
    in_out: [Vec<usize>; 2],
    /// Each primitive's range of summed skin weights (from the asset, not the pose).
    weight_sums: Vec<Vec<(f32, f32)>>,
    /// Whether to write the primitives' vertices.
    vertices: bool,
}

impl<'a> Scene<'a> {
    fn new(asset: &'a GltfAsset, instance: &'a SceneInstance, vertices: bool) -> Self {
        let member = scene_membership(asset);
        let spawned: Vec<usize> = {
            let mut v = asset
                .scene_nodes(asset.default_scene)
                .unwrap_or(&[])
                .to_vec();
            v.sort_unstable();
            v
        };
        let in_out: [Vec<usize>; 2] = [true, false].map(|in_scene| {
            spawned
                .iter()
                .copied()
                .filter(|&n| member[n] == in_scene)
                .collect()
        });
        let weight_sums = asset
            .meshes
            .iter()
            .map(|mesh| mesh.primitives.iter().map(weight_sum_range).collect())
            .collect();
        Scene {
            asset,
            instance,
            spawned,
            member,
            in_out,
            weight_sums,
            vertices,
        }
    }

    /// One sample's object: clip, time, the nodes' world matrices (`worlds`) and, with
    /// vertices, every primitive of the scene's mesh nodes.
    fn write_sample(
        &self,
        out: &mut String,
        world: &World,
        anim: Option<usize>,
        time: f32,
        worlds: &[Option<Mat4>],
        gpu_out: &GpuVertices,
    ) {
        match anim {
            Some(a) => write!(out, "{{\"anim\":{a},\"time\":"),
            None => write!(out, "{{\"anim\":null,\"time\":"),
        }
        .expect("write");
        num(out, time);
        self.write_nodes(out, "nodes", true, worlds);
        self.write_nodes(out, "extraNodes", false, worlds);
        out.push_str(",\"primitives\":[");
        let mut first_prim = true;
        for &n in self
            .spawned
            .iter()
            .filter(|&&n| self.vertices && self.member[n])
        {
            let Some(e) = self.instance.entity(n) else {
                continue;
            };
            let Ok(binding) = world.get::<&MeshBinding>(e) else {
                continue;
            };
            let has_skin = world.get::<&SkinBinding>(e).is_ok();
            let deformed = world.get::<&SkinnedMesh>(e).ok();
            let g = worlds[n].unwrap_or(Mat4::IDENTITY);
            for (pi, prim) in binding.mesh.primitives.iter().enumerate() {
                let skinned = has_skin && prim.is_skinnable();
                let (positions, normals) = match (gpu_out.get(&(e, pi)), &deformed) {
                    (Some((p, ns)), _) => (p, ns.as_ref()),
                    (None, Some(d)) => (
                        &d.primitives[pi].positions,
                        d.primitives[pi].normals.as_ref(),
                    ),
                    (None, None) => (&prim.positions, prim.normals.as_ref()),
                };
                if !first_prim {
                    out.push(',');
                }
                first_prim = false;
                write!(
                    out,
                    "{{\"mesh\":{},\"primitive\":{pi},\"node\":{n},\"skinned\":{skinned},\"mode\":{},\"vertexCount\":{},\"positions\":[",
                    binding.mesh_index,
                    prim.mode.as_gltf_u32(),
                    prim.vertex_count
                )
                .expect("write");
                write_vertices(out, g, skinned, positions, normals);
                if skinned {
                    let (lo, hi) = self.weight_sums[binding.mesh_index][pi];
                    out.push_str(",\"weightSum\":[");
                    num(out, lo);
                    out.push(',');
                    num(out, hi);
                    out.push(']');
                }
                out.push('}');
            }
        }
        out.push_str("]}");
    }

    /// The nodes in the scene (`in_scene`) or spawned outside it, as `key`, with their world
    /// matrices; nothing for an empty list of nodes outside the scene.
    fn write_nodes(&self, out: &mut String, key: &str, in_scene: bool, worlds: &[Option<Mat4>]) {
        let nodes = &self.in_out[usize::from(!in_scene)];
        if !in_scene && nodes.is_empty() {
            return;
        }
        write!(out, ",\"{key}\":[").expect("write");
        for (k, &n) in nodes.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            write!(
                out,
                "{{\"index\":{n},\"name\":{},\"world\":[",
                json_str(self.asset.nodes[n].name.as_deref())
            )
            .expect("write");
            let m = worlds[n].unwrap_or(Mat4::IDENTITY).to_cols_array();
            for (j, v) in m.iter().enumerate() {
                if j > 0 {
                    out.push(',');
                }
                num(out, *v);
            }
            out.push_str("]}");
        }
        out.push(']');
    }
}

/// A primitive's world-space positions (its list already opened) and normals (or `null`),
/// from vertices in the space of the mesh node whose world matrix is `g`.
fn write_vertices(
    out: &mut String,
    g: Mat4,
    skinned: bool,
    positions: &[[f32; 3]],
    normals: Option<&Vec<[f32; 3]>>,
) {
    let list = |out: &mut String, vs: &mut dyn Iterator<Item = Vec3>| {
        for (k, v) in vs.enumerate() {
            for (j, c) in v.to_array().into_iter().enumerate() {
                if k + j > 0 {
                    out.push(',');
                }
                num(out, c);
            }
        }
    };
    // Skinned output is in the mesh node's space: world = G · p.
    list(
        out,
        &mut positions.iter().map(|p| g.transform_point3(Vec3::from(*p))),
    );
    out.push_str("],\"normals\":");
    match normals {
        // README "Normals": skinned, the blended joint 3×3 (already applied, then G's 3×3);
        // unskinned, the inverse-transpose of the world 3×3.
        Some(ns) => {
            let g3 = Mat3::from_mat4(g);
            let m = if skinned {
                g3
            } else {
                g3.inverse().transpose()
            };
            out.push('[');
            list(
                out,
                &mut ns.iter().map(|v| (m * Vec3::from(*v)).normalize_or_zero()),
            );
            out.push(']');
        }
        None => out.push_str("null"),
    }
}

/// Runs `sinew sample`: loads `file` (the built-in demo when `None`), samples, and writes
/// the JSON to `output` or stdout.
pub fn run(
    file: Option<&Path>,
    anim: Option<&str>,
    times: Option<&str>,
    output: Option<&Path>,
    vertices: bool,
    backend: &str,
) -> Result<(), String> {
    let (label, asset) = crate::load(file)?;
    // A GPU back end only makes sense for vertices: asking for one implies --vertices.
    let vertices = vertices || backend != "cpu";
    let text = sample_json(&label, &asset, anim, times, vertices, backend)?;
    match output {
        Some(path) => std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display())),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// The smallest and largest sum of a vertex's skin weights over all JOINTS_n/WEIGHTS_n sets
/// (infinite bounds for a primitive without vertices).
fn weight_sum_range(prim: &sinew_scene::Primitive) -> (f32, f32) {
    (0..prim.vertex_count).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
        let sum: f32 = prim
            .weights
            .iter()
            .map(|set| set[v].iter().sum::<f32>())
            .sum();
        (lo.min(sum), hi.max(sum))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_only_with_vertices() {
        let demo = GltfAsset::demo();
        for vertices in [false, true] {
            let text = sample_json("demo", &demo, Some("0"), Some("0.3"), vertices, "cpu").unwrap();
            let json: serde_json::Value = serde_json::from_str(&text).unwrap();
            let primitives = json["samples"][0]["primitives"].as_array().unwrap();
            assert_eq!(primitives.is_empty(), !vertices);
        }
    }

    #[test]
    fn numbers_are_shortest_f32_decimals() {
        let mut s = String::new();
        for v in [0.1f32, -0.0, 1.0, 1e-7, 3.4166667] {
            num(&mut s, v);
            s.push(' ');
        }
        assert_eq!(s, "0.1 0 1 0.0000001 3.4166667 ");
        for t in s.split_whitespace() {
            assert!(t.parse::<f32>().is_ok());
        }
    }

    #[test]
    fn times_and_selection() {
        assert_eq!(parse_times("0, 0.5,2").unwrap(), vec![0.0, 0.5, 2.0]);
        assert!(parse_times("0,x").is_err());
        assert!(parse_times("inf").is_err());
        let demo = GltfAsset::demo();
        assert_eq!(select(&demo, Some("rest")).unwrap(), Selection::Rest);
        assert!(select(&demo, Some("999")).is_err());
        assert!(select(&demo, Some("no such name")).is_err());
    }

    #[test]
    fn demo_sample_is_valid_json_in_the_oracle_shape() {
        let demo = GltfAsset::demo();
        let text = sample_json("demo", &demo, None, Some("0,0.5,100"), true, "cpu").unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let samples = v["samples"].as_array().unwrap();
        let per_anim = if demo.animations.is_empty() { 1 } else { 3 };
        assert_eq!(samples.len(), per_anim * demo.animations.len().max(1));
        for s in samples {
            assert!(s["nodes"].as_array().unwrap().iter().all(|n| n["world"]
                .as_array()
                .unwrap()
                .len()
                == 16));
            for p in s["primitives"].as_array().unwrap() {
                let count = p["vertexCount"].as_u64().unwrap() as usize;
                assert_eq!(p["positions"].as_array().unwrap().len(), 3 * count);
            }
        }
    }

    /// `--backend wgpu|vulkan` writes the same vertices as the CPU back end (the demo is
    /// skinned, with tangents and a non-identity mesh node). Skips without a GPU adapter
    /// unless `SINEW_REQUIRE_GPU=1`.
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    #[test]
    fn gpu_backends_write_the_cpu_vertices() {
        let demo = GltfAsset::demo();
        let floats = |text: &str, key: &str| -> Vec<f64> {
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            let mut out = Vec::new();
            for s in v["samples"].as_array().unwrap() {
                for p in s["primitives"].as_array().unwrap() {
                    if let Some(a) = p[key].as_array() {
                        out.extend(a.iter().map(|x| x.as_f64().unwrap()));
                    }
                }
            }
            out
        };
        let cpu = sample_json("demo", &demo, None, Some("0,0.4"), true, "cpu").unwrap();
        for &backend in crate::GPU_BACKENDS {
            let gpu = sample_json("demo", &demo, None, Some("0,0.4"), true, backend);
            let Some(gpu) = crate::unless_no_gpu(backend, gpu) else {
                continue;
            };
            for (key, tol) in [("positions", 1e-4), ("normals", 1e-3)] {
                let (a, b) = (floats(&cpu, key), floats(&gpu, key));
                assert_eq!(a.len(), b.len(), "{backend} {key}");
                assert!(!a.is_empty(), "the demo has {key}");
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                assert!(worst <= tol, "{backend} {key}: off by {worst}");
            }
        }
    }
}
