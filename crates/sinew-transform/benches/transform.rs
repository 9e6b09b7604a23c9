//! Transform propagation of 1,000 and 10,000 Fox-shaped hierarchies (Fox.glb's 26 nodes: a
//! skeleton of 25 nodes — the 24 skin joints under a `root` node — plus the mesh node), every
//! `Transform` changed before each frame (not timed), in parallel on the frame's pool as
//! `sinew-animation` writes them (`fox::animate`).
//!
//! Reported per frame; divide by the node count (26 per instance) for ns per node:
//! * `job`: the slice kernel alone (`local_to_global`), no ECS;
//! * `copy/1thread`, `copy/all`: the memory floor — each local read and a matrix written, no
//!   product — on one thread and on all;
//! * `system/1thread`: `TransformPropagation::run` in a one-thread rayon pool;
//! * `system/all`: the same in a pool of one thread per core;
//! * `naive`: a per-entity recursive walk from each root through `world.get`.
//!
//! After criterion's report, each benchmark's frames are summarized one by one: the median
//! frame (and the 10th and 90th percentiles) over every timed frame, warm-up included, in ns
//! per node. criterion's median is that of samples each averaging many frames, so a burst of
//! slow frames from the host moves it; the median frame shows the typical frame. Last, the
//! scaling at 10,000 Foxes once more, from `system` frames on one thread and on all in 40
//! alternating pairs of ten-frame rounds (`fox::Paired`), so that both sides see the same
//! minutes of the host: after that parallel step, then after a serial one (the pool's other
//! workers asleep when propagation starts).
//!
//! `cargo bench -p sinew-transform --bench transform -- --warm-up-time 1 --measurement-time 3`

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use hecs::World;
use rayon::prelude::*;
use sinew_scene::{Affine3x4, Transform};
use sinew_transform::{local_to_global, TransformPropagation};

mod fox;
use fox::{
    animate, animate_serially, fox_parents, naive, pose, pose_locals, roots, spawn_fox_shaped,
    Paired, FOX_PARENTS,
};

/// Fox.glb from `SINEW_ASSETS` (or `../shared/assets`), if present.
fn fox_asset() -> Option<sinew_gltf::GltfAsset> {
    let assets = std::env::var_os("SINEW_ASSETS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/assets").into());
    let path = assets.join("khronos/Fox/glTF-Binary/Fox.glb");
    path.exists()
        .then(|| sinew_gltf::GltfAsset::from_path(&path).expect("Fox.glb loads"))
}

/// `instances` real Fox.glb instances when the asset is found, else hand-built ones of the
/// same shape (same hierarchy, same components but the mesh/skin bindings).
fn spawn_foxes(instances: usize) -> World {
    let mut world = World::new();
    if let Some(fox) = fox_asset() {
        for (n, &p) in fox.nodes.iter().zip(&FOX_PARENTS) {
            assert_eq!(n.parent.map_or(-1, |p| p as i32), p);
        }
        for _ in 0..instances {
            fox.spawn(&mut world).unwrap();
        }
        return world;
    }
    eprintln!("Fox.glb not found (set SINEW_ASSETS): using hand-built Fox-shaped hierarchies");
    spawn_fox_shaped(&mut world, instances);
    world
}

/// Times one frame and keeps its time.
fn clock(kept: &mut Vec<Duration>, frame: impl FnOnce()) -> Duration {
    let start = Instant::now();
    frame();
    let elapsed = start.elapsed();
    kept.push(elapsed);
    elapsed
}

/// The copy baseline: each local's fields moved into a matrix, no product.
fn copy(globals: &mut [Affine3x4], locals: &[Transform]) {
    for (g, l) in globals.iter_mut().zip(locals) {
        g.rows = [
            l.translation.extend(1.0),
            l.rotation.into(),
            l.scale.extend(0.0),
        ];
    }
}

/// Every timed frame of each benchmark, for the frame-by-frame summary.
#[derive(Default)]
struct Frames(Vec<(String, usize, Vec<Duration>)>);

impl Frames {
    /// The frame list of benchmark `name` over `nodes` nodes.
    fn of(&mut self, name: &str, nodes: usize) -> &mut Vec<Duration> {
        self.0.push((name.to_owned(), nodes, Vec::new()));
        &mut self.0.last_mut().unwrap().2
    }

    /// Prints each benchmark's median frame and 10th and 90th percentiles, in ns per node.
    fn report(mut self) {
        println!("\nframe by frame, ns per node: median (10th percentile, 90th), frames");
        for (name, nodes, frames) in &mut self.0 {
            if frames.is_empty() {
                continue;
            }
            frames.sort();
            let at = |q: f64| {
                let d = frames[((frames.len() - 1) as f64 * q) as usize];
                d.as_nanos() as f64 / *nodes as f64
            };
            println!(
                "{name:<28} {:>7.2} ({:.2}, {:.2})  {}",
                at(0.5),
                at(0.1),
                at(0.9),
                frames.len()
            );
        }
    }
}

/// Times `frame` (after an untimed `animate`) `iters` times, keeping each frame's time.
fn timed(
    world: &mut World,
    iters: u64,
    frames: &mut Vec<Duration>,
    mut frame: impl FnMut(&mut World),
) -> Duration {
    let mut total = Duration::ZERO;
    for i in 0..iters {
        animate(world, i as u32);
        total += clock(frames, || frame(world));
    }
    total
}

fn bench(c: &mut Criterion) {
    // Every timed frame runs inside a pool, as an engine's systems do: a parallel section
    // then wakes the other workers, not also the calling thread.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let all = rayon::ThreadPoolBuilder::new().build().unwrap();
    let mut group = c.benchmark_group("transform");
    let mut frames = Frames::default();
    for instances in [1_000usize, 10_000] {
        let nodes = instances * FOX_PARENTS.len();
        group.throughput(Throughput::Elements(nodes as u64));

        // The slice kernel alone.
        let parents = fox_parents(instances);
        let mut locals: Vec<Transform> = (0..nodes).map(|i| pose(i % 26, 0)).collect();
        let mut globals = vec![Affine3x4::IDENTITY; nodes];
        let kept = frames.of(&format!("job/1thread/{instances}"), nodes);
        group.bench_function(BenchmarkId::new("job/1thread", instances), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for i in 0..iters {
                    pose_locals(&mut locals, i as u32);
                    total += clock(kept, || {
                        local_to_global(&parents, &locals, &mut globals).unwrap();
                    });
                }
                std::hint::black_box(&globals);
                total
            })
        });

        // The memory floor: read every local and write every global, no arithmetic to speak
        // of; on one thread and, split in chunks of 4,096 nodes, on all. On a crowd that does
        // not fit the caches, no propagation can beat it, nor scale better with threads.
        for (name, pool) in [("copy/1thread", &one), ("copy/all", &all)] {
            let kept = frames.of(&format!("{name}/{instances}"), nodes);
            group.bench_function(BenchmarkId::new(name, instances), |b| {
                b.iter_custom(|iters| {
                    pool.install(|| {
                        let mut total = Duration::ZERO;
                        for i in 0..iters {
                            pose_locals(&mut locals, i as u32);
                            total += clock(kept, || {
                                globals
                                    .par_chunks_mut(4096)
                                    .zip(locals.par_chunks(4096))
                                    .for_each(|(g, l)| copy(g, l));
                                std::hint::black_box(&mut globals);
                            });
                        }
                        total
                    })
                })
            });
        }

        let mut world = spawn_foxes(instances);
        for (name, pool) in [("system/1thread", &one), ("system/all", &all)] {
            let kept = frames.of(&format!("{name}/{instances}"), nodes);
            let mut propagation = TransformPropagation::new();
            group.bench_function(BenchmarkId::new(name, instances), |b| {
                b.iter_custom(|iters| {
                    pool.install(|| timed(&mut world, iters, kept, |w| propagation.run(w).unwrap()))
                })
            });
        }

        let roots = roots(&world);
        let kept = frames.of(&format!("naive/{instances}"), nodes);
        group.bench_function(BenchmarkId::new("naive", instances), |b| {
            b.iter_custom(|iters| timed(&mut world, iters, kept, |w| naive(w, &roots)))
        });
    }
    group.finish();
    frames.report();

    // The scaling again, from one-thread and all-thread frames in alternating rounds: the
    // two criterion benchmarks above run seconds apart, and on a host whose speed changes
    // from one minute to the next their ratio also measures that change.
    let instances = 10_000;
    let mut world = spawn_foxes(instances);
    let mut propagation = TransformPropagation::new();
    for (animate, after) in [
        (animate as fn(&mut World, u32), "a parallel animate"),
        (animate_serially, "a serial animate"),
    ] {
        let paired = Paired::measure(&mut world, &mut propagation, [&one, &all], 40, animate);
        println!(
            "\npaired rounds, system at {instances} Foxes after {after}, {} threads against 1 \
             ({} frames a round): {}",
            all.current_num_threads(),
            Paired::ROUND,
            paired.summary(instances * FOX_PARENTS.len())
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
