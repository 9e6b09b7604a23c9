//! The CPU side of GPU skinning against the CPU path's joint matrices, like for like, on a
//! crowd of Foxes (`../shared/assets/khronos/Fox`, 1,000 instances by default):
//!
//! * `cpu`: what `SkinningSystem::run` does per frame besides deforming the vertices: its
//!   query of the mesh nodes collected into a work list, then `joint_matrices_in_view` into
//!   each node's own matrices (a `Vec` per node, as `SkinnedMesh` holds them), in parallel
//!   over the nodes;
//! * `cpu+bounds`: the same, then the node's [`SkinnedBounds`] from its [`JointBounds`], as
//!   `SkinningSystem` writes them by default;
//! * `gpu`: `GpuSkinningSystem::prepare` on the Vulkan back end with `with_bounds(false)`:
//!   membership scan, joint matrices and morph weights written into the batches' mapped pose
//!   memory, no dispatch;
//! * `gpu+bounds`: the same with `SkinnedBounds` (the default).
//!
//! The four run in turn every frame, each after a 96 MiB write that evicts the caches, as the
//! vertex work between two frames does (the CPU path's deformation, or lavapipe's shader on
//! the same cores); `SINEW_WARM=1` leaves the eviction out. Each frame's ratios are taken in
//! the same minute, so the medians of the ratios hold on a loaded machine. Without a Vulkan
//! device, or without the Fox, it prints a note and measures nothing.
//!
//! ```sh
//! SINEW_ASSETS=../shared/assets cargo bench -p sinew-skinning --features vulkan \
//!     --bench gpu_system_cpu -- [instances] [frames] [threads]
//! ```
use std::path::PathBuf;
use std::time::{Duration, Instant};

use glam::Mat4;
use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{GlobalTransform, MeshBinding, SkinBinding};
use sinew_skinning::gpu::vulkan::VulkanSkinner;
use sinew_skinning::gpu::{GpuError, GpuSkinningSystem};
use sinew_skinning::{joint_matrices_in_view, JointBounds, SkinnedBounds};

fn fox_path() -> PathBuf {
    let assets = std::env::var_os("SINEW_ASSETS").map_or_else(
        || {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../../shared/assets"
            ))
        },
        PathBuf::from,
    );
    assets.join("khronos/Fox/glTF-Binary/Fox.glb")
}

/// A mesh node's joint matrices as the CPU path holds them (`SkinnedMesh` keeps a `Vec` per
/// node).
struct JointMatrices(Vec<Mat4>);

/// The CPU path's joint matrices (and bounds) of every mesh node, found and computed as
/// `SkinningSystem::run` does: one query collected into a work list, then the nodes in
/// parallel, reading the joints through one shared view.
fn cpu_frame(world: &mut World, joint_bounds: &JointBounds, bounds: bool) {
    let mut query = world.query::<(
        &SkinBinding,
        &GlobalTransform,
        &mut JointMatrices,
        Option<&mut SkinnedBounds>,
    )>();
    let work: Vec<_> = query.iter().collect();
    let globals = world.view::<&GlobalTransform>();
    work.into_par_iter()
        .for_each(|(skin, global, matrices, skinned_bounds)| {
            let ok = joint_matrices_in_view(&globals, skin, global.0.to_mat4(), &mut matrices.0);
            if let (Ok(()), true, Some(b)) = (ok, bounds, skinned_bounds) {
                *b = joint_bounds
                    .bounds(&matrices.0, &[])
                    .unwrap_or(SkinnedBounds::ZERO);
            }
        });
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Arguments after `--`; cargo's own `--bench` flag is skipped.
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let instances = args.first().copied().unwrap_or(1000);
    let frames = args.get(1).copied().unwrap_or(60);
    let threads = args.get(2).copied().unwrap_or(2);
    let warm = std::env::var("SINEW_WARM").as_deref() == Ok("1");

    let path = fox_path();
    if !path.is_file() {
        eprintln!(
            "{} not found (set SINEW_ASSETS): nothing measured",
            path.display()
        );
        return Ok(());
    }
    let make = || match VulkanSkinner::standalone() {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("no Vulkan device ({e}): nothing measured");
            None
        }
    };
    let (Some(with), Some(without)) = (make(), make()) else {
        return Ok(());
    };
    let mut gpu_bounds = GpuSkinningSystem::new(with);
    let mut gpu_plain = GpuSkinningSystem::new(without).with_bounds(false);

    let asset = sinew_gltf::GltfAsset::from_path(&path)?;
    let mut world = World::new();
    for _ in 0..instances {
        asset.spawn(&mut world)?;
    }
    let nodes: Vec<(Entity, usize)> = world
        .query_mut::<(Entity, &MeshBinding, &SkinBinding)>()
        .into_iter()
        .map(|(entity, _, skin)| (entity, skin.joints.len()))
        .collect();
    let &(first, joints) = nodes.first().ok_or("the Fox has no skinned mesh node")?;
    let mesh = world.get::<&MeshBinding>(first)?.mesh.clone();
    for &(entity, joints) in &nodes {
        world.insert(
            entity,
            (
                JointMatrices(vec![Mat4::IDENTITY; joints]),
                SkinnedBounds::ZERO,
            ),
        )?;
    }
    let joint_bounds = JointBounds::new(&mesh, joints);

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut evict = vec![0u8; 96 << 20];
    let mut times: [Vec<f64>; 4] = Default::default();
    let names = ["cpu", "cpu+bounds", "gpu", "gpu+bounds"];
    // Three frames to let the GPU systems build their batches and touch each pose copy once.
    for frame in 0..frames + 3 {
        for (k, t) in times.iter_mut().enumerate() {
            if !warm {
                evict.fill(frame as u8 ^ k as u8);
                std::hint::black_box(&evict);
            }
            let start = Instant::now();
            pool.install(|| -> Result<(), GpuError> {
                match k {
                    0 => cpu_frame(&mut world, &joint_bounds, false),
                    1 => cpu_frame(&mut world, &joint_bounds, true),
                    2 => drop(gpu_plain.prepare(&mut world)?),
                    _ => drop(gpu_bounds.prepare(&mut world)?),
                }
                Ok(())
            })?;
            let took: Duration = start.elapsed();
            if frame >= 3 {
                t.push(took.as_secs_f64() * 1e3);
            }
        }
    }

    let ratio = |a: usize, b: usize| {
        let mut r: Vec<f64> = times[a].iter().zip(&times[b]).map(|(x, y)| x / y).collect();
        median(&mut r)
    };
    let ratios = [
        ("gpu / cpu", ratio(2, 0)),
        ("gpu+bounds / cpu+bounds", ratio(3, 1)),
        ("gpu+bounds / cpu", ratio(3, 0)),
        ("cpu+bounds / cpu", ratio(1, 0)),
    ];
    println!(
        "{instances} Foxes, {frames} frames, {threads} threads, {}",
        if warm {
            "warm caches"
        } else {
            "caches evicted before each"
        }
    );
    for (name, t) in names.iter().zip(&mut times) {
        let min = t.iter().copied().fold(f64::INFINITY, f64::min);
        println!("{name:>12}: median {:.3} ms, min {min:.3} ms", median(t));
    }
    for (name, r) in ratios {
        println!("{name:>24}: {r:.3} (median of the frames' ratios)");
    }
    Ok(())
}
