//! Runs transform propagation for N frames over Fox-shaped hierarchies, for CPU-time
//! measurements that a loaded machine does not distort as much as wall-clock ones:
//!
//! ```text
//! cargo build --release -p sinew-transform --example propagate_frames
//! perf stat -e task-clock target/release/examples/propagate_frames system 1000 2000 1
//! ```
//!
//! With `SINEW_FOX=path/to/Fox.glb` the instances are real Fox.glb scenes spawned by
//! `sinew-gltf` instead of hand-built ones of the same shape.
//!
//! Arguments: mode (`job`, `system`, `naive`, `animate`, `scaling`), instances, frames,
//! threads, and for `system` and `scaling` optionally the prefetch setting (`auto`, the
//! default, `always`, `never`). Every frame first gives every `Transform` a new rotation (the
//! only thing mode `animate` does, so that its CPU time, and the set-up's, can be
//! subtracted), then propagates. Prints the wall time per node of the propagation step alone:
//! mean, median and best frame. Mode `scaling` runs `system` frames on one thread and on
//! `threads` in alternating rounds of ten (`frames` in all) and prints both medians and their
//! ratio; its sixth argument says how the rotations are written, `parallel` (the default, on
//! the round's pool, as `sinew-animation` does) or `serial` (then the pool's other workers
//! fall asleep before each propagation and have to be woken).

use std::time::{Duration, Instant};

use hecs::World;
use sinew_scene::{Affine3x4, Transform};
use sinew_transform::{local_to_global, Prefetch, TransformPropagation};

#[path = "../benches/fox/mod.rs"]
mod fox;
use fox::{
    animate, animate_serially, fox_parents, naive, pose_locals, roots, spawn_fox_shaped, Paired,
    FOX_PARENTS,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("system", String::as_str).to_owned();
    let instances: usize = args.get(2).map_or(1000, |a| a.parse().unwrap());
    let frames: u32 = args.get(3).map_or(1000, |a| a.parse().unwrap());
    let threads: usize = args.get(4).map_or(1, |a| a.parse().unwrap());
    let prefetch = match args.get(5).map_or("auto", String::as_str) {
        "auto" => Prefetch::Auto,
        "always" => Prefetch::Always,
        "never" => Prefetch::Never,
        other => panic!("unknown prefetch setting {other}"),
    };
    // The frames run inside the pool, as an engine's systems would: a parallel section then
    // wakes the other workers only, not also the calling thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let nodes = instances * FOX_PARENTS.len();
    let mut world = World::new();
    match std::env::var_os("SINEW_FOX") {
        // The real Fox.glb, spawned by sinew-gltf (as the criterion bench does).
        Some(path) => {
            let fox = sinew_gltf::GltfAsset::from_path(std::path::Path::new(&path)).unwrap();
            for _ in 0..instances {
                fox.spawn(&mut world).unwrap();
            }
        }
        None => spawn_fox_shaped(&mut world, instances),
    }
    let roots = roots(&world);
    let parents = fox_parents(instances);
    let mut locals: Vec<Transform> = world
        .query_mut::<&Transform>()
        .into_iter()
        .copied()
        .collect();
    locals.truncate(nodes);
    let mut globals = vec![Affine3x4::IDENTITY; nodes];
    let mut propagation = TransformPropagation::new().with_prefetch(prefetch);

    if mode == "scaling" {
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let rounds = (frames as usize / (2 * Paired::ROUND)).max(1);
        let animate = match args.get(6).map_or("parallel", String::as_str) {
            "parallel" => animate,
            "serial" => animate_serially,
            other => panic!("unknown animate setting {other}"),
        };
        let paired = Paired::measure(&mut world, &mut propagation, [&one, &pool], rounds, animate);
        println!(
            "scaling instances={instances} threads={threads}: {}",
            paired.summary(nodes)
        );
        return;
    }

    let mut times: Vec<Duration> = Vec::with_capacity(frames as usize);
    pool.install(|| {
        for frame in 0..frames {
            // The same "animation" in every mode, so that mode `animate` measures it alone.
            pose_locals(&mut locals, frame);
            animate(&mut world, frame);
            let start = Instant::now();
            match mode.as_str() {
                "job" => local_to_global(&parents, &locals, &mut globals).unwrap(),
                "system" => propagation.run(&mut world).unwrap(),
                "naive" => naive(&world, &roots),
                "animate" => {}
                other => panic!("unknown mode {other}"),
            }
            times.push(start.elapsed());
        }
    });
    std::hint::black_box(&globals);
    if mode == "system" {
        eprintln!("rebuilds: {}", propagation.rebuild_count());
    }
    let per_node = |d: Duration| d.as_nanos() as f64 / nodes as f64;
    let mean = times.iter().sum::<Duration>() / frames.max(1);
    times.sort();
    println!(
        "{mode} instances={instances} frames={frames} threads={threads}: ns/node (wall, \
         propagation only) mean {:.2} median {:.2} best {:.2}",
        per_node(mean),
        per_node(times[times.len() / 2]),
        per_node(times[0]),
    );
}
