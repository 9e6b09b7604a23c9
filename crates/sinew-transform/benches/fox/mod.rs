//! Fox-shaped crowds shared by the `transform` bench and the `propagate_frames` example (the
//! example includes this file by path): Fox.glb's hierarchy, a pose per node and frame,
//! hand-built instances for when the asset is absent, the slice kernel's parent array and the
//! naive `world.get` baseline.

use glam::{Quat, Vec3};
use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{Affine3x4, Children, GlobalTransform, GltfNode, Name, Parent, Transform};
use sinew_transform::NO_PARENT;

/// Fox.glb's node hierarchy: parent of node i (-1: root). Node 1 is the mesh node.
pub const FOX_PARENTS: [i32; 26] = [
    -1, -1, 0, 2, 3, 4, 5, 6, 7, 6, 9, 10, 6, 12, 13, 4, 15, 16, 4, 18, 19, 20, 4, 22, 23, 24,
];

/// Node `i`'s pose at `frame`.
pub fn pose(i: usize, frame: u32) -> Transform {
    let a = (i as f32 * 0.37 + frame as f32 * 0.01).sin();
    Transform {
        translation: Vec3::new(0.0, 0.1 + 0.01 * a, 0.02 * a),
        rotation: Quat::from_euler(glam::EulerRot::XYZ, 0.3 * a, 0.2, -0.1 * a),
        scale: Vec3::ONE,
    }
}

/// Every Fox node's pose rotation at `frame` (`pose(n, frame).rotation` for node `n`): what
/// the "animation" writes, computed once a frame rather than once per node of the crowd.
pub fn rotations(frame: u32) -> [Quat; 26] {
    std::array::from_fn(|n| pose(n, frame).rotation)
}

/// The "animation" of the slice benchmarks: local `k` is node `k % 26` of a Fox.
pub fn pose_locals(locals: &mut [Transform], frame: u32) {
    let rotations = rotations(frame);
    for (k, l) in locals.iter_mut().enumerate() {
        l.rotation = rotations[k % 26];
    }
}

/// The "animation" of the ECS benchmarks: every `Transform` changes, by its glTF node, in
/// batches in parallel on the current rayon pool, as `sinew-animation`'s system writes them.
/// Then the pool's other workers are still awake when propagation starts, as in an engine's
/// frame; after a serial step ([`animate_serially`]) they have to be woken first.
pub fn animate(world: &mut World, frame: u32) {
    let rotations = rotations(frame);
    let batches: Vec<_> = world
        .query_mut::<(&GltfNode, &mut Transform)>()
        .into_iter_batched(4096)
        .collect();
    batches.into_par_iter().for_each(|batch| {
        for (n, t) in batch {
            t.rotation = rotations[n.0 % 26];
        }
    });
}

/// [`animate`] on the calling thread alone.
pub fn animate_serially(world: &mut World, frame: u32) {
    let rotations = rotations(frame);
    for (n, t) in world.query_mut::<(&GltfNode, &mut Transform)>() {
        t.rotation = rotations[n.0 % 26];
    }
}

/// `instances` hand-built Fox-shaped hierarchies, spawned one after another as a glTF loader
/// spawns scenes, with Fox.glb's components but the mesh/skin bindings.
pub fn spawn_fox_shaped(world: &mut World, instances: usize) {
    for f in 0..instances {
        let mut entities: Vec<Entity> = Vec::with_capacity(26);
        for (n, &p) in FOX_PARENTS.iter().enumerate() {
            let (name, node, g) = (
                Name(format!("node{n}")),
                GltfNode(n),
                GlobalTransform::default(),
            );
            let e = if p < 0 {
                let root = Transform::from_translation(Vec3::new(f as f32, 0.0, 0.0));
                world.spawn((name, node, root, g))
            } else {
                world.spawn((name, node, pose(n, 0), g, Parent(entities[p as usize])))
            };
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
}

/// The slice kernel's parents for `instances` Fox hierarchies laid out one after another.
pub fn fox_parents(instances: usize) -> Vec<u32> {
    (0..instances)
        .flat_map(|f| {
            FOX_PARENTS.iter().map(move |&p| {
                if p < 0 {
                    NO_PARENT
                } else {
                    (f * 26) as u32 + p as u32
                }
            })
        })
        .collect()
}

/// The roots: nodes without a `Parent`.
pub fn roots(world: &World) -> Vec<Entity> {
    world
        .query::<hecs::Without<Entity, &Parent>>()
        .with::<&Transform>()
        .iter()
        .collect()
}

/// The naive baseline: recursive descent from each root, every access a `world.get`.
pub fn naive(world: &World, roots: &[Entity]) {
    fn visit(world: &World, e: Entity, parent: Affine3x4) {
        let local = Affine3x4::from_mat4(world.get::<&Transform>(e).unwrap().compute_matrix());
        let global = parent.mul_affine(&local);
        world.get::<&mut GlobalTransform>(e).unwrap().0 = global;
        if let Ok(children) = world.get::<&Children>(e) {
            for &c in &children.0 {
                visit(world, c, global);
            }
        }
    }
    for &r in roots {
        visit(world, r, Affine3x4::IDENTITY);
    }
}

/// Frames of a one-thread and a many-thread propagation measured in alternating rounds.
pub struct Paired {
    /// Every frame of the one-thread rounds, then of the many-thread rounds, sorted.
    pub frames: [Vec<std::time::Duration>; 2],
    /// One ratio per pair of adjacent rounds: one-thread median frame ÷ many-thread median.
    pub round_ratios: Vec<f64>,
}

impl Paired {
    /// Frames of ten in each round. Ten, because the first frame after a switch pays for
    /// moving the crowd between the cores' caches and the rounds' medians leave it out.
    pub const ROUND: usize = 10;

    /// Alternates rounds of [`Self::ROUND`] frames, each after `animate` (in the same pool),
    /// propagated in `one` (a one-thread pool), then in `many`, `rounds` times over the same
    /// `world` and the same `propagation` (its cached order stays valid; one untimed frame
    /// first builds it). On a host whose speed moves from minute to minute, both sides then
    /// see the same minutes, and the ratio of their medians measures the scaling rather than
    /// when each side ran.
    pub fn measure(
        world: &mut World,
        propagation: &mut sinew_transform::TransformPropagation,
        pools: [&rayon::ThreadPool; 2],
        rounds: usize,
        animate: fn(&mut World, u32),
    ) -> Self {
        // Untimed: builds the cached order if `propagation` is new.
        pools[0].install(|| propagation.run(world)).unwrap();
        let mut frames = [Vec::new(), Vec::new()];
        let mut round_ratios = Vec::with_capacity(rounds);
        let mut frame = 0;
        for _ in 0..rounds {
            let medians = [0, 1].map(|side| {
                let mut round: Vec<_> = pools[side].install(|| {
                    (0..Self::ROUND)
                        .map(|_| {
                            frame += 1;
                            animate(world, frame);
                            let start = std::time::Instant::now();
                            propagation.run(world).unwrap();
                            start.elapsed()
                        })
                        .collect()
                });
                frames[side].extend_from_slice(&round);
                round.sort();
                round[round.len() / 2].as_secs_f64()
            });
            round_ratios.push(medians[0] / medians[1]);
        }
        frames.iter_mut().for_each(|f| f.sort());
        round_ratios.sort_by(f64::total_cmp);
        Paired {
            frames,
            round_ratios,
        }
    }

    /// One line: each side's median frame in ns per node over `nodes` nodes, their ratio,
    /// and the median and quartiles of the round ratios.
    pub fn summary(&self, nodes: usize) -> String {
        let median = |f: &[std::time::Duration]| f[f.len() / 2].as_nanos() as f64 / nodes as f64;
        let (one, many) = (median(&self.frames[0]), median(&self.frames[1]));
        let r = &self.round_ratios;
        let at = |q: f64| r[((r.len() - 1) as f64 * q) as usize];
        format!(
            "median frame 1 thread {one:.2} ns/node, all {many:.2}: ratio {:.2}; \
             ratio of adjacent rounds: median {:.2} (quartiles {:.2}, {:.2}), {} pairs",
            one / many,
            at(0.5),
            at(0.25),
            at(0.75),
            r.len()
        )
    }
}
