//! Faults made by game code, and what propagation does with them (see "Faults made by game
//! code" on `TransformPropagation`): a `Parent` left pointing at a despawned entity, and NaN or
//! infinite values written into a `Transform` or `LocalMatrix`.

use glam::{Mat4, Quat, Vec3};
use hecs::{Entity, World};
use sinew_scene::{GlobalTransform, LocalMatrix, Parent, Transform};
use sinew_transform::{set_parent, TransformPropagation};

/// `trees` chains of `depth` nodes, each node one unit up from its parent and turned a little.
fn forest(world: &mut World, trees: usize, depth: usize) -> Vec<Vec<Entity>> {
    (0..trees)
        .map(|t| {
            let mut chain: Vec<Entity> = Vec::new();
            for d in 0..depth {
                let transform = Transform {
                    translation: Vec3::new(t as f32, 1.0, 0.0),
                    rotation: Quat::from_rotation_y(0.1 * d as f32),
                    scale: Vec3::splat(1.01),
                };
                let e = world.spawn((transform,));
                if let Some(&parent) = chain.last() {
                    set_parent(world, e, parent).unwrap();
                }
                chain.push(e);
            }
            chain
        })
        .collect()
}

fn bits(world: &World, e: Entity) -> [u32; 16] {
    world
        .get::<&GlobalTransform>(e)
        .unwrap()
        .0
        .to_mat4()
        .to_cols_array()
        .map(f32::to_bits)
}

fn finite(world: &World, e: Entity) -> bool {
    world
        .get::<&GlobalTransform>(e)
        .unwrap()
        .0
        .to_mat4()
        .is_finite()
}

#[test]
fn a_despawned_parent_makes_its_children_roots_reported_once() {
    let mut world = World::new();
    let trees = forest(&mut world, 3, 4);
    let mut propagation = TransformPropagation::new();
    propagation.run(&mut world).unwrap();
    assert!(propagation.take_orphans().is_empty());
    let untouched: Vec<[u32; 16]> = trees[1].iter().map(|&e| bits(&world, e)).collect();

    // A plain despawn of tree 0's second node: its child (node 2) now names a dead entity.
    let (dead, orphan) = (trees[0][1], trees[0][2]);
    world.despawn(dead).unwrap();
    propagation.run(&mut world).unwrap();
    assert_eq!(propagation.take_orphans(), vec![(orphan, dead)]);
    assert_eq!(propagation.orphans(), &[(orphan, dead)]);
    // The orphan is a root: its global is its local; its child follows it.
    let local = world.get::<&Transform>(orphan).unwrap().compute_matrix();
    assert!(world
        .get::<&GlobalTransform>(orphan)
        .unwrap()
        .0
        .to_mat4()
        .abs_diff_eq(local, 1e-6));
    let child_local = world
        .get::<&Transform>(trees[0][3])
        .unwrap()
        .compute_matrix();
    assert!(world
        .get::<&GlobalTransform>(trees[0][3])
        .unwrap()
        .0
        .to_mat4()
        .abs_diff_eq(local * child_local, 1e-5));
    // Its Parent is left as it was; other trees keep their bits.
    assert_eq!(world.get::<&Parent>(orphan).unwrap().0, dead);
    let now: Vec<[u32; 16]> = trees[1].iter().map(|&e| bits(&world, e)).collect();
    assert_eq!(now, untouched);

    // Reported once, not every frame.
    for _ in 0..3 {
        propagation.run(&mut world).unwrap();
        assert!(propagation.take_orphans().is_empty());
    }
    assert_eq!(propagation.orphans().len(), 1, "still an orphan");

    // Reparented, it is no orphan; made an orphan again, it is reported again.
    set_parent(&mut world, orphan, trees[0][0]).unwrap();
    propagation.run(&mut world).unwrap();
    assert!(propagation.orphans().is_empty());
    assert!(propagation.take_orphans().is_empty());
    world.insert_one(orphan, Parent(dead)).unwrap();
    propagation.run(&mut world).unwrap();
    assert_eq!(propagation.take_orphans(), vec![(orphan, dead)]);
}

/// A dead parent's id reused by a new entity (a new generation) is still a dead parent.
#[test]
fn a_reused_parent_id_is_not_the_parent() {
    let mut world = World::new();
    let trees = forest(&mut world, 1, 2);
    let mut propagation = TransformPropagation::new();
    propagation.run(&mut world).unwrap();
    let (dead, orphan) = (trees[0][0], trees[0][1]);
    world.despawn(dead).unwrap();
    let reused = world.spawn((Transform::from_translation(Vec3::splat(100.0)),));
    assert_eq!(reused.id(), dead.id(), "hecs reuses the id");
    propagation.run(&mut world).unwrap();
    assert_eq!(propagation.take_orphans(), vec![(orphan, dead)]);
    let local = world.get::<&Transform>(orphan).unwrap().compute_matrix();
    assert!(world
        .get::<&GlobalTransform>(orphan)
        .unwrap()
        .0
        .to_mat4()
        .abs_diff_eq(local, 1e-6));
}

/// NaN and infinities written into one tree reach that node's subtree only, on the parallel
/// and the single-threaded path, and are gone the frame after they are fixed.
#[test]
fn non_finite_transforms_stay_in_their_subtree() {
    for parallel in [false, true] {
        let mut world = World::new();
        // Enough trees for several parallel chunks.
        let trees = forest(&mut world, 64, 24);
        let mut propagation = TransformPropagation::new().with_min_chunk_nodes(64);
        let run = |p: &mut TransformPropagation, w: &mut World| {
            if parallel {
                p.run(w).unwrap()
            } else {
                p.run_single_threaded(w).unwrap()
            }
        };
        run(&mut propagation, &mut world);
        let clean: Vec<Vec<[u32; 16]>> = trees
            .iter()
            .map(|t| t.iter().map(|&e| bits(&world, e)).collect())
            .collect();

        // Tree 5: NaN in the translation of node 10; tree 40: +∞ in a LocalMatrix at node 3.
        let saved = *world.get::<&Transform>(trees[5][10]).unwrap();
        world
            .get::<&mut Transform>(trees[5][10])
            .unwrap()
            .translation
            .x = f32::NAN;
        let mut m = Mat4::IDENTITY;
        m.w_axis.y = f32::INFINITY;
        world.insert_one(trees[40][3], LocalMatrix(m)).unwrap();
        run(&mut propagation, &mut world);
        for (t, tree) in trees.iter().enumerate() {
            for (d, &e) in tree.iter().enumerate() {
                let hit = (t == 5 && d >= 10) || (t == 40 && d >= 3);
                if hit {
                    assert!(!finite(&world, e), "tree {t} node {d} below the fault");
                } else {
                    assert_eq!(bits(&world, e), clean[t][d], "tree {t} node {d} changed");
                }
            }
        }

        // Fixed, the next run gives the clean bits again.
        *world.get::<&mut Transform>(trees[5][10]).unwrap() = saved;
        world.remove_one::<LocalMatrix>(trees[40][3]).unwrap();
        run(&mut propagation, &mut world);
        for (t, tree) in trees.iter().enumerate() {
            for (d, &e) in tree.iter().enumerate() {
                assert_eq!(
                    bits(&world, e),
                    clean[t][d],
                    "tree {t} node {d} after the fix"
                );
            }
        }
    }
}
