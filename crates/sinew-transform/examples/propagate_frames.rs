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
//! Arguments: mode (`job`, `system`, `naive`, `animate`), instances, frames, threads. Every
//! frame first gives every `Transform` a new rotation (the only thing mode `animate` does, so
//! that its CPU time, and the set-up's, can be subtracted), then propagates. Prints the wall
//! time per node of the propagation step alone: mean, median and best frame.

use std::time::{Duration, Instant};

use glam::{Mat4, Quat, Vec3};
use hecs::{Entity, World};
use sinew_scene::{Children, GlobalTransform, Parent, Transform};
use sinew_transform::{local_to_global, TransformPropagation, NO_PARENT};

/// Fox.glb's node hierarchy: parent of node i (-1: root). Node 1 is the mesh node.
const FOX_PARENTS: [i32; 26] = [
    -1, -1, 0, 2, 3, 4, 5, 6, 7, 6, 9, 10, 6, 12, 13, 4, 15, 16, 4, 18, 19, 20, 4, 22, 23, 24,
];

fn rotation(i: usize, frame: u32) -> Quat {
    let a = (i as f32 * 0.37 + frame as f32 * 0.01).sin();
    Quat::from_euler(glam::EulerRot::XYZ, 0.3 * a, 0.2, -0.1 * a)
}

/// Fox-shaped hierarchies spawned the way a glTF loader spawns them (one scene after
/// another), with the components transform propagation looks at.
fn spawn(world: &mut World, instances: usize) -> Vec<Entity> {
    let mut roots = Vec::new();
    for f in 0..instances {
        let mut entities: Vec<Entity> = Vec::with_capacity(26);
        for (n, &p) in FOX_PARENTS.iter().enumerate() {
            let t = Transform {
                translation: Vec3::new(f as f32 * (p < 0) as u8 as f32, 0.1, 0.0),
                rotation: rotation(n, 0),
                scale: Vec3::ONE,
            };
            let e = if p < 0 {
                world.spawn((t, GlobalTransform::default()))
            } else {
                world.spawn((t, GlobalTransform::default(), Parent(entities[p as usize])))
            };
            if p < 0 {
                roots.push(e);
            }
            entities.push(e);
        }
        for (n, &e) in entities.iter().enumerate() {
            let kids: Vec<Entity> = (0..26)
                .filter(|&c| FOX_PARENTS[c] == n as i32)
                .map(|c| entities[c])
                .collect();
            if !kids.is_empty() {
                world.insert_one(e, Children(kids)).unwrap();
            }
        }
    }
    roots
}

fn naive(world: &World, roots: &[Entity]) {
    fn visit(world: &World, e: Entity, parent: Mat4) {
        let local = world.get::<&Transform>(e).unwrap().compute_matrix();
        let global = parent * local;
        world.get::<&mut GlobalTransform>(e).unwrap().0 = global;
        if let Ok(children) = world.get::<&Children>(e) {
            for &c in &children.0 {
                visit(world, c, global);
            }
        }
    }
    for &r in roots {
        visit(world, r, Mat4::IDENTITY);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("system", String::as_str).to_owned();
    let instances: usize = args.get(2).map_or(1000, |a| a.parse().unwrap());
    let frames: u32 = args.get(3).map_or(1000, |a| a.parse().unwrap());
    let threads: usize = args.get(4).map_or(1, |a| a.parse().unwrap());
    // The frames run inside the pool, as an engine's systems would: a parallel section then
    // wakes the other workers only, not also the calling thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let nodes = instances * FOX_PARENTS.len();
    let mut world = World::new();
    let roots = match std::env::var_os("SINEW_FOX") {
        // The real Fox.glb, spawned by sinew-gltf (as the criterion bench does).
        Some(path) => {
            let fox = sinew_gltf::GltfAsset::from_path(std::path::Path::new(&path)).unwrap();
            for _ in 0..instances {
                fox.spawn(&mut world).unwrap();
            }
            world
                .query::<hecs::Without<Entity, &Parent>>()
                .iter()
                .collect()
        }
        None => spawn(&mut world, instances),
    };

    let parents: Vec<u32> = (0..instances)
        .flat_map(|f| {
            FOX_PARENTS.iter().map(move |&p| {
                if p < 0 {
                    NO_PARENT
                } else {
                    (f * 26) as u32 + p as u32
                }
            })
        })
        .collect();
    let mut locals: Vec<Transform> = world
        .query_mut::<&Transform>()
        .into_iter()
        .copied()
        .collect();
    locals.truncate(nodes);
    let mut globals = vec![Mat4::IDENTITY; nodes];
    let mut propagation = TransformPropagation::new();

    let mut times: Vec<Duration> = Vec::with_capacity(frames as usize);
    pool.install(|| {
        for frame in 0..frames {
            // The same "animation" in every mode, so that mode `animate` measures it alone.
            let rotations: [Quat; 26] = std::array::from_fn(|n| rotation(n, frame));
            for (k, l) in locals.iter_mut().enumerate() {
                l.rotation = rotations[k % 26];
            }
            for (k, t) in world.query_mut::<&mut Transform>().into_iter().enumerate() {
                t.rotation = rotations[k % 26];
            }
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
