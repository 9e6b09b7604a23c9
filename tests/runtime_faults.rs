//! Faults made by an engine or by game code while sinew runs, each with the behaviour that
//! `Runtime::update` gives it today: no panic, and no other instance's results changed.
//! (Propagation's own faults — a `Parent` naming a despawned entity, NaN in a `Transform` —
//! are tested in `crates/sinew-transform/tests/faults.rs`; the fuzz target `pipeline` checks
//! the same properties on every input it loads, see `fuzz/src/lib.rs`.)

use sinew::hecs::{Entity, World};
use sinew::prelude::*;

/// Two instances of the demo character, each playing `Walk` from its root.
fn two_walkers(asset: &GltfAsset) -> (World, Vec<SceneInstance>) {
    let mut world = World::new();
    let mut instances = Vec::new();
    for _ in 0..2 {
        let instance = asset.spawn(&mut world).unwrap();
        let mut player = AnimationPlayer::new(&instance).unwrap();
        player
            .play_named("Walk")
            .unwrap()
            .set_loop_mode(LoopMode::Repeat);
        world.insert_one(instance.roots[0], player).unwrap();
        instances.push(instance);
    }
    (world, instances)
}

/// The node with a skin (the demo's body).
fn skinned_node(world: &World, instance: &SceneInstance) -> Entity {
    instance
        .entities()
        .find(|&e| world.get::<&SkinBinding>(e).is_ok())
        .expect("the demo has a skinned node")
}

/// Every skinned position of `instance` and every world matrix, as bits.
fn snapshot(world: &World, instance: &SceneInstance) -> (Vec<u32>, Vec<u32>) {
    let mut positions = Vec::new();
    let mut globals = Vec::new();
    for e in instance.entities() {
        if let Ok(s) = world.get::<&SkinnedMesh>(e) {
            for p in &s.primitives {
                positions.extend(p.positions.iter().flatten().map(|f| f.to_bits()));
            }
        }
        if let Ok(g) = world.get::<&GlobalTransform>(e) {
            globals.extend(g.0.to_mat4().to_cols_array().map(f32::to_bits));
        }
    }
    (positions, globals)
}

/// A joint despawned by the engine (a plain `World::despawn`): the mesh node that uses it is
/// skipped and listed in the report with its reason; the other instance is skinned as before.
#[test]
fn a_despawned_joint_skips_that_mesh_only() {
    let asset = GltfAsset::demo();
    let (mut world, instances) = two_walkers(&asset);
    let mut runtime = Runtime::new();
    let report = runtime.update(&mut world, 0.1).unwrap();
    assert!(
        report.skinning.errors.is_empty(),
        "{:?}",
        report.skinning.errors
    );
    let body = skinned_node(&world, &instances[0]);
    let joints = world.get::<&SkinBinding>(body).unwrap().joints.clone();
    let last_joint = *joints.last().unwrap();
    // Same pose again (dt 0), one joint of instance 0 gone.
    let before = snapshot(&world, &instances[1]);
    let body_before = world.get::<&SkinnedMesh>(body).unwrap().primitives[0]
        .positions
        .clone();
    world.despawn(last_joint).unwrap();
    let report = runtime.update(&mut world, 0.0).unwrap();
    assert_eq!(
        report.skinning.errors.len(),
        1,
        "{:?}",
        report.skinning.errors
    );
    assert_eq!(report.skinning.errors[0].0, body);
    assert_eq!(snapshot(&world, &instances[1]), before);
    // The skipped node keeps its last skinned vertices.
    let body_after = world.get::<&SkinnedMesh>(body).unwrap().primitives[0]
        .positions
        .clone();
    assert_eq!(body_after, body_before);
}

/// NaN and infinity written into one instance's `MorphWeights` and `Transform`s by game code:
/// the other instance's skinned vertices and matrices keep their bits.
#[test]
fn non_finite_values_in_one_instance_do_not_reach_another() {
    let asset = GltfAsset::demo();
    let (mut world, instances) = two_walkers(&asset);
    let mut runtime = Runtime::new();
    runtime.update(&mut world, 0.1).unwrap();
    let before = snapshot(&world, &instances[1]);
    // Pause instance 0's player so that what is written stays for the frame.
    let root = instances[0].roots[0];
    world.get::<&mut AnimationPlayer>(root).unwrap().pause();
    let mut wrote_weights = false;
    for e in instances[0].entities() {
        if let Ok(mut w) = world.get::<&mut MorphWeights>(e) {
            w.0.iter_mut().for_each(|w| *w = f32::NAN);
            wrote_weights = true;
        }
        if let Ok(mut t) = world.get::<&mut Transform>(e) {
            t.translation.y = f32::INFINITY;
        }
    }
    assert!(wrote_weights, "the demo has morph weights");
    let report = runtime.update(&mut world, 0.0).unwrap();
    assert!(
        report.skinning.errors.is_empty(),
        "{:?}",
        report.skinning.errors
    );
    assert_eq!(snapshot(&world, &instances[1]), before);
}

/// A player outliving its asset (the `GltfAsset` dropped, the clips held by the player through
/// `Arc`), and a player whose instance was despawned under it: both keep running, no panic.
#[test]
fn players_outlive_their_asset_and_their_instance() {
    let asset = GltfAsset::demo();
    let (mut world, instances) = two_walkers(&asset);
    drop(asset);
    let mut runtime = Runtime::new();
    runtime.update(&mut world, 0.1).unwrap();
    let skinned = skinned_node(&world, &instances[0]);
    assert!(world.get::<&SkinnedMesh>(skinned).is_ok());

    // Instance 1's player moved to an entity of its own, then instance 1 despawned.
    let player = world
        .remove_one::<AnimationPlayer>(instances[1].roots[0])
        .unwrap();
    let holder = world.spawn((player,));
    instances[1].despawn(&mut world);
    for _ in 0..3 {
        runtime.update(&mut world, 0.1).unwrap();
    }
    assert!(world.get::<&AnimationPlayer>(holder).is_ok());
    assert!(world.get::<&SkinnedMesh>(skinned).is_ok());
}
