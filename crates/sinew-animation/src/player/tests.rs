use super::blend::accumulate;
use super::*;
use crate::animate;
use crate::Mask;
use glam::Quat;
use sinew_scene::{Channel, Interpolation, MorphWeights, TargetPath};
use std::f32::consts::FRAC_PI_2;

fn lin(node: usize, path: TargetPath, times: usize, values: Vec<f32>) -> Channel {
    let components = match path {
        TargetPath::Rotation => 4,
        TargetPath::Weights => 2,
        _ => 3,
    };
    Channel {
        target_node: node,
        path,
        interpolation: Interpolation::Linear,
        times,
        values,
        components,
    }
}

/// Node 0: root (rest translation (0,1,0)), node 1: child with morph weights, node 2:
/// never animated.
/// * clip 0 "move": node 0 translation x 0 → 4 over 0..2 s; node 1 weights [0,0] → [1,0].
/// * clip 1 "turn": node 0 rotation identity → 90° about z over 0..1 s; translation x = 10 held.
/// * clip 2 "nod": node 1 rotation identity → 90° about x over 0..1 s.
pub(crate) fn setup() -> (hecs::World, SceneInstance, [hecs::Entity; 3]) {
    let q90 = Quat::from_rotation_z(FRAC_PI_2).to_array();
    let x90 = Quat::from_rotation_x(FRAC_PI_2).to_array();
    let id = Quat::IDENTITY.to_array();
    let clips = vec![
        AnimationClip {
            markers: Vec::new(),
            name: Some("move".into()),
            duration: 2.0,
            times: vec![vec![0.0, 2.0]],
            channels: vec![
                lin(
                    0,
                    TargetPath::Translation,
                    0,
                    vec![0.0, 0.0, 0.0, 4.0, 0.0, 0.0],
                ),
                lin(1, TargetPath::Weights, 0, vec![0.0, 0.0, 1.0, 0.0]),
            ],
        },
        AnimationClip {
            markers: Vec::new(),
            name: Some("turn".into()),
            duration: 1.0,
            times: vec![vec![0.0, 1.0], vec![0.5]],
            channels: vec![
                lin(0, TargetPath::Rotation, 0, [id, q90].concat()),
                lin(0, TargetPath::Translation, 1, vec![10.0, 0.0, 0.0]),
            ],
        },
        AnimationClip {
            markers: Vec::new(),
            name: Some("nod".into()),
            duration: 1.0,
            times: vec![vec![0.0, 1.0]],
            channels: vec![lin(1, TargetPath::Rotation, 0, [id, x90].concat())],
        },
    ];
    let mut world = hecs::World::new();
    let a = world.spawn((Transform::from_translation(Vec3::Y),));
    let b = world.spawn((Transform::IDENTITY, MorphWeights(vec![0.5, 0.25])));
    let c = world.spawn((Transform::from_translation(Vec3::Z),));
    let inst = SceneInstance {
        anchor: None,
        roots: vec![a],
        nodes: vec![Some(a), Some(b), Some(c)],
        animations: Arc::from(clips.into_iter().map(Arc::new).collect::<Vec<_>>()),
    };
    (world, inst, [a, b, c])
}

fn tr(world: &hecs::World, e: hecs::Entity) -> Transform {
    *world.get::<&Transform>(e).unwrap()
}

fn weights(world: &hecs::World, e: hecs::Entity) -> Vec<f32> {
    world.get::<&MorphWeights>(e).unwrap().0.clone()
}

fn near(a: Vec3, b: Vec3) -> bool {
    a.abs_diff_eq(b, 1e-5)
}

fn qnear(a: Quat, b: Quat) -> bool {
    a.dot(b).abs() > 1.0 - 1e-6
}

#[test]
fn plays_and_keeps_rest_for_untargeted() {
    let (mut world, inst, [a, b, c]) = setup();
    let mut p = AnimationPlayer::new(&inst).unwrap();
    p.play_named("move").unwrap();
    world.insert_one(a, p).unwrap();
    animate(&mut world, 0.5);
    // Translation animated; y of the clip value (0) replaces the rest y.
    assert!(near(tr(&world, a).translation, Vec3::new(1.0, 0.0, 0.0)));
    assert_eq!(weights(&world, b), vec![0.25, 0.0]);
    // Node 2 is not animated by any clip: untouched.
    assert_eq!(tr(&world, c), Transform::from_translation(Vec3::Z));
    // Switching to "nod": node 0 is not in "nod", so it returns to its rest pose, and
    // node 1's weights go back to the defaults.
    world
        .get::<&mut AnimationPlayer>(a)
        .unwrap()
        .play(2)
        .unwrap();
    animate(&mut world, 0.5);
    assert_eq!(tr(&world, a), Transform::from_translation(Vec3::Y));
    assert_eq!(weights(&world, b), vec![0.5, 0.25]);
    let r = tr(&world, b).rotation;
    assert!(qnear(r, Quat::from_rotation_x(FRAC_PI_2 / 2.0)), "{r:?}");
    assert!(world
        .get::<&mut AnimationPlayer>(a)
        .unwrap()
        .play_named("nope")
        .is_err());
}

fn player_at(inst: &SceneInstance, world: &mut hecs::World, e: hecs::Entity) -> AnimationPlayer {
    let mut p = AnimationPlayer::new(inst).unwrap();
    p.bind(world);
    let _ = e;
    p
}

#[test]
fn blending_two_clips_matches_hand_computed_pose() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.blend(0, 0.25).unwrap().seek(1.0); // move: x = 2, rotation identity
    p.blend(1, 0.75).unwrap().seek(1.0); // turn: x = 10, rotation 90° z
    p.update(0.0);
    let pose = p.pose()[0];
    assert!(near(
        pose.translation,
        Vec3::new(0.25 * 2.0 + 0.75 * 10.0, 0.0, 0.0)
    ));
    // Weighted sum of identity (0.25) and 90° z (0.75), normalized.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let want = Quat::from_xyzw(0.0, 0.0, 0.75 * s, 0.25 + 0.75 * s).normalize();
    assert!(qnear(pose.rotation, want), "{:?}", pose.rotation);
    // Morph weights: only "move" has them; "turn" contributes the defaults.
    let w = p.pose_weights.clone();
    assert!((w[0] - (0.25 * 0.5 + 0.75 * 0.5)).abs() < 1e-6, "{w:?}");
    assert!((w[1] - (0.25 * 0.0 + 0.75 * 0.25)).abs() < 1e-6, "{w:?}");
}

#[test]
fn blend_weights_below_one_are_filled_by_rest_and_hemisphere_is_aligned() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.blend(0, 0.5).unwrap().seek(2.0); // x = 4
    p.update(0.0);
    // 0.5 · (4,0,0) + 0.5 · rest (0,1,0)
    assert!(near(p.pose()[0].translation, Vec3::new(2.0, 0.5, 0.0)));
    // q and -q blend to q, not to a zero quaternion.
    let mut acc = vec![(Vec3::ZERO, Vec4::ZERO, Vec3::ZERO)];
    let q = Quat::from_rotation_y(0.7);
    let t = |q| Transform {
        rotation: q,
        ..Transform::IDENTITY
    };
    accumulate(&mut acc, &mut [], &[t(q)], &[], 0.5);
    accumulate(&mut acc, &mut [], &[t(-q)], &[], 0.5);
    assert!(qnear(Quat::from_vec4(acc[0].1.normalize()), q));
}

#[test]
fn crossfade_moves_weight_linearly_then_drops_the_old_clip() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.play(0).unwrap().set_speed(0.0); // move, held at t = 0: x = 0
    p.update(0.0);
    p.crossfade(1, 1.0).unwrap().set_speed(0.0); // turn held at t = 0: x = 10
    p.update(0.25);
    assert!(
        near(p.pose()[0].translation, Vec3::new(2.5, 0.0, 0.0)),
        "{:?}",
        p.pose()[0]
    );
    p.update(0.5);
    assert!(near(p.pose()[0].translation, Vec3::new(7.5, 0.0, 0.0)));
    p.update(0.5);
    assert_eq!(p.playing().len(), 1);
    assert_eq!(p.playing()[0].clip(), 1);
    assert!(near(p.pose()[0].translation, Vec3::new(10.0, 0.0, 0.0)));
}

#[test]
fn additive_layer_adds_the_difference_from_its_reference() {
    let (mut world, inst, [a, b, _]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.play(0).unwrap().seek(1.0); // x = 2, weights [0.5, 0]
                                  // "turn" at 1 s relative to its own first frame: rotation +90° z, translation 0.
    p.add_additive(1, AdditiveReference::ClipTime(0.0), 0.5)
        .unwrap()
        .seek(1.0);
    // "nod" relative to the rest pose, weight 1: node 1 rotates by its full delta.
    p.add_additive(2, AdditiveReference::RestPose, 1.0)
        .unwrap()
        .seek(0.5);
    p.update(0.0);
    let pose = p.pose();
    assert!(near(pose[0].translation, Vec3::new(2.0, 0.0, 0.0)));
    // Half of the 90° delta, by nlerp from identity: exactly 45° by symmetry.
    assert!(qnear(
        pose[0].rotation,
        Quat::from_rotation_z(FRAC_PI_2 / 2.0)
    ));
    assert!(qnear(
        pose[1].rotation,
        Quat::from_rotation_x(FRAC_PI_2 / 2.0)
    ));
    let _ = b;
    let base = Transform {
        translation: Vec3::ONE,
        rotation: Quat::from_rotation_y(0.3),
        scale: Vec3::splat(2.0),
    };
    let reference = Transform {
        scale: Vec3::splat(2.0),
        ..Transform::IDENTITY
    };
    let clip = Transform {
        translation: Vec3::X,
        rotation: Quat::from_rotation_x(0.4),
        scale: Vec3::splat(3.0),
    };
    let out = apply_delta(base, clip, reference, 1.0);
    assert!(near(out.translation, Vec3::new(2.0, 1.0, 1.0)));
    assert!(near(out.scale, Vec3::splat(3.0)));
    assert!(qnear(
        out.rotation,
        base.rotation * Quat::from_rotation_x(0.4)
    ));
}

#[test]
fn loop_modes_and_negative_speed() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    let x = |p: &AnimationPlayer| p.pose()[0].translation.x;
    // Once: holds at the end and is finished.
    p.play(0).unwrap();
    p.update(1.5);
    assert!((x(&p) - 3.0).abs() < 1e-5);
    assert!(!p.is_finished());
    p.update(1.0);
    assert_eq!(x(&p), 4.0);
    assert!(p.is_finished());
    // Negative speed from the end: runs backwards, finished at 0.
    p.set_speed(-2.0);
    assert!(!p.is_finished());
    p.update(0.25);
    assert!((x(&p) - 3.0).abs() < 1e-5);
    p.update(5.0);
    assert_eq!(x(&p), 0.0);
    assert!(p.is_finished());
    // Repeat: 2.5 s into a 2 s clip is 0.5 s; backwards wraps too.
    p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
    p.update(2.5);
    assert!((x(&p) - 1.0).abs() < 1e-5);
    assert!(!p.is_finished());
    p.set_speed(-1.0);
    p.update(1.0); // 0.5 - 1.0 → 1.5
    assert!((x(&p) - 3.0).abs() < 1e-5);
    // PingPong: 2.5 s is 1.5 s on the way back.
    p.play(0).unwrap().set_loop_mode(LoopMode::PingPong);
    p.update(2.5);
    assert!((x(&p) - 3.0).abs() < 1e-5);
    p.update(1.0); // 3.5 → 0.5
    assert!((x(&p) - 1.0).abs() < 1e-5);
    p.update(1.0); // 4.5 → wraps to 0.5 going forward
    assert!((x(&p) - 1.0).abs() < 1e-5);
    // Pause / resume / seek.
    p.pause();
    p.update(0.3);
    assert!((x(&p) - 1.0).abs() < 1e-5);
    p.resume();
    p.seek(1.0);
    p.update(0.0);
    assert!((x(&p) - 2.0).abs() < 1e-5);
}

#[test]
fn frame_after_frame_equals_a_fresh_sample() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.play(1).unwrap().set_loop_mode(LoopMode::Repeat);
    for frame in 1..=40 {
        p.update(0.05);
        let mut fresh = player_at(&inst, &mut world, a);
        let now = &p.playing()[0];
        fresh.play(now.clip()).unwrap().seek(now.sample_time());
        fresh.update(0.0);
        assert_eq!(p.pose(), fresh.pose(), "frame {frame}");
        assert_eq!(p.pose_weights, fresh.pose_weights);
        if frame == 20 {
            p.play(0).unwrap().set_loop_mode(LoopMode::PingPong); // switch clips mid-way
        }
        if frame == 30 {
            p.play(1).unwrap();
        }
    }
}

#[test]
fn runtime_clips_are_built_once_per_asset() {
    let (_, inst, _) = setup();
    let a = AnimationPlayer::new(&inst).unwrap();
    let b = AnimationPlayer::new(&inst).unwrap();
    assert!(Arc::ptr_eq(&a.clips, &b.clips));
    // Another asset (a different `animations` Arc) gets its own.
    let (_, other, _) = setup();
    let c = AnimationPlayer::new(&other).unwrap();
    assert!(!Arc::ptr_eq(&a.clips, &c.clips));
}

#[test]
fn parallel_results_equal_single_threaded() {
    let run = |threads: usize| {
        let (mut world, inst, _) = setup();
        let mut roots = Vec::new();
        for i in 0..200 {
            let a = world.spawn((Transform::IDENTITY,));
            let b = world.spawn((Transform::IDENTITY, MorphWeights(vec![0.0, 0.0])));
            let inst = SceneInstance {
                anchor: None,
                roots: vec![a],
                nodes: vec![Some(a), Some(b)],
                ..inst.clone()
            };
            let mut p = AnimationPlayer::new(&inst).unwrap();
            p.blend(0, 0.6).unwrap().set_loop_mode(LoopMode::Repeat);
            p.blend(1, 0.4).unwrap().seek(i as f32 * 0.01);
            p.set_loop_mode(LoopMode::PingPong);
            world.spawn((p,));
            roots.push((a, b));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        for _ in 0..30 {
            pool.install(|| animate(&mut world, 1.0 / 60.0));
        }
        roots
            .iter()
            .map(|&(a, b)| (tr(&world, a), tr(&world, b), weights(&world, b)))
            .collect::<Vec<_>>()
    };
    let one = run(1);
    assert_eq!(one, run(4));
    assert_ne!(one[0], one[50]);
}

#[test]
fn names_first_api_and_errors_list_the_clip_names() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    let err = p.crossfade_named("Run", 0.2).unwrap_err().to_string();
    assert_eq!(
        err,
        r#"no animation named "Run" (the asset has: "move", "turn", "nod")"#
    );
    assert!(p.blend_named("Jump", 0.5).is_err());
    assert!(p
        .add_additive_named("Jump", AdditiveReference::RestPose, 1.0)
        .is_err());
    assert_eq!(p.blend_named("turn", 0.5).unwrap().clip(), 1);
    assert_eq!(p.crossfade_named("nod", 0.5).unwrap().clip(), 2);
    let layer = p
        .add_additive_named("move", AdditiveReference::RestPose, 0.5)
        .unwrap();
    assert_eq!((layer.clip(), layer.duration()), (0, 2.0));
}

/// Regression: a crossfade started the incoming clip as `Once` at speed 1, so a looping
/// character froze at the end of the new clip.
#[test]
fn crossfade_keeps_the_outgoing_loop_mode_and_speed() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    let walk = p.play(0).unwrap();
    walk.set_loop_mode(LoopMode::Repeat);
    walk.set_speed(2.0);
    p.update(0.5); // move at 1.0 s
    let turn = p.crossfade(1, 0.5).unwrap();
    assert_eq!((turn.loop_mode(), turn.speed()), (LoopMode::Repeat, 2.0));
    p.update(0.25);
    assert!(p.is_crossfading());
    assert!((p.crossfade_remaining() - 0.25).abs() < 1e-6);
    let state: Vec<_> = p
        .playing()
        .iter()
        .map(|l| (l.clip(), l.effective_weight(), l.normalized_time()))
        .collect();
    // move: 1.0 + 0.5 = 1.5 s of 2 s, fading out; turn: 0.5 s of 1 s, fading in.
    assert_eq!(state, [(0, 0.5, 0.75), (1, 0.5, 0.5)]);
    p.update(0.25); // turn at 1.0 s: wraps (Repeat), does not hold at the end
    assert!(!p.is_crossfading());
    assert_eq!(p.crossfade_remaining(), 0.0);
    assert_eq!(p.playing().len(), 1);
    assert_eq!(p.playing()[0].sample_time(), 0.0);
    p.update(0.2);
    assert!((p.playing()[0].sample_time() - 0.4).abs() < 1e-6);
    assert!(!p.is_finished());
    // Told otherwise: the returned clip's settings win.
    p.crossfade(2, 0.5).unwrap().set_loop_mode(LoopMode::Once);
    assert_eq!(p.playing_mut(2).unwrap().loop_mode(), LoopMode::Once);
    // A zero-length crossfade is a `play` that keeps them too.
    let now = p.crossfade(0, 0.0).unwrap();
    assert_eq!((now.loop_mode(), now.speed()), (LoopMode::Repeat, 2.0));
}

#[test]
fn additive_layers_are_listed_and_removed_one_by_one() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.play(0).unwrap().seek(1.0);
    p.add_additive(1, AdditiveReference::ClipTime(0.0), 0.5)
        .unwrap()
        .seek(1.0);
    p.add_additive(2, AdditiveReference::RestPose, 1.0)
        .unwrap()
        .seek(0.5);
    let listed: Vec<_> = p.additive_layers().map(|l| l.clip()).collect();
    assert_eq!(listed, [1, 2]);
    assert_eq!(p.additive_reference(1), Some(AdditiveReference::RestPose));
    assert_eq!(p.remove_additive(0).unwrap().clip(), 1);
    assert!(p.remove_additive(5).is_none());
    p.additive_layer_mut(0).unwrap().set_weight(0.5);
    p.update(0.0);
    // Only "nod" at half weight is left: node 0 has no rotation, node 1 turns 22.5°.
    assert!(qnear(p.pose()[0].rotation, Quat::IDENTITY));
    assert!(qnear(
        p.pose()[1].rotation,
        Quat::from_rotation_x(FRAC_PI_2 / 4.0)
    ));
}

#[test]
fn masks_weigh_each_node_and_the_rest_pose_fills_the_remainder() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    // One clip on half of node 0: half its pose, half the rest pose.
    let m = p.play(0).unwrap();
    m.seek(1.0); // x = 2, node 1 weights [0.5, 0]
    m.set_mask(Mask::from_weights([0.5, 0.5]));
    p.update(0.0);
    assert!(near(p.pose()[0].translation, Vec3::new(1.0, 0.5, 0.0)));
    // Node 1: 0.5 · [0.5, 0] + 0.5 · rest [0.5, 0.25].
    assert_eq!(p.pose_weights, [0.5, 0.125]);

    // Two masked clips whose weights on node 0 sum to 0.75.
    p.blend(1, 1.0)
        .unwrap()
        .set_mask(Mask::from_weights([0.25, 0.0]));
    p.playing_mut(1).unwrap().seek(1.0); // x = 10, 90° about z
    p.update(0.0);
    let pose = p.pose()[0];
    // 0.5 · (2,0,0) + 0.25 · (10,0,0) + 0.25 · rest (0,1,0)
    assert!(
        near(pose.translation, Vec3::new(3.5, 0.25, 0.0)),
        "{pose:?}"
    );
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let want = Quat::from_xyzw(0.0, 0.0, 0.25 * s, 0.75 + 0.25 * s).normalize();
    assert!(qnear(pose.rotation, want), "{:?}", pose.rotation);
    assert_eq!(p.pose_weights, [0.5, 0.125]);

    // Weights above 1 on a node are normalized: an unmasked clip at 1 and the masked one.
    p.playing_mut(0).unwrap().clear_mask();
    p.update(0.0);
    let x = p.pose()[0].translation.x;
    assert!((x - (2.0 + 0.25 * 10.0) / 1.25).abs() < 1e-5, "{x}");

    // A masked additive layer: "turn" relative to its first frame, on node 0 at 0.5.
    p.play(0).unwrap().seek(1.0);
    p.add_additive(1, AdditiveReference::ClipTime(0.0), 1.0)
        .unwrap()
        .set_mask(Mask::from_weights([0.5]));
    p.additive_layer_mut(0).unwrap().seek(1.0);
    p.update(0.0);
    assert!(qnear(
        p.pose()[0].rotation,
        Quat::from_rotation_z(FRAC_PI_2 / 2.0)
    ));
    assert!(near(p.pose()[0].translation, Vec3::new(2.0, 0.0, 0.0)));
}

#[test]
fn a_mask_of_zeros_and_ones_keeps_the_rest_pose_where_it_is_zero() {
    // The binary-mask path (sampled like an unmasked clip, then the masked-out nodes put
    // back to rest) against the rule: clip where the mask is 1, rest pose where it is 0.
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    let rest_weights = [0.5, 0.25];
    let m = p.play(0).unwrap();
    m.seek(1.0); // node 0 x = 2, node 1 weights [0.5, 0]
    m.set_mask(Mask::from_weights([1.0, 0.0]));
    p.update(0.0);
    assert!(near(p.pose()[0].translation, Vec3::new(2.0, 0.0, 0.0)));
    assert_eq!(p.pose_weights, rest_weights);
    // The next frame reuses the pose: still rest where masked out.
    p.update(0.5); // x = 3, weights [0.75, 0]
    assert!(near(p.pose()[0].translation, Vec3::new(3.0, 0.0, 0.0)));
    assert_eq!(p.pose_weights, rest_weights);
    // The other way round: node 0 back at rest, node 1 morphed.
    p.playing_mut(0)
        .unwrap()
        .set_mask(Mask::from_weights([0.0, 1.0]));
    p.update(0.0);
    assert!(near(p.pose()[0].translation, Vec3::new(0.0, 1.0, 0.0)));
    assert_eq!(p.pose_weights, [0.75, 0.0]);
    p.update(0.25); // x = 3.5, weights [0.875, 0]
    assert!(near(p.pose()[0].translation, Vec3::new(0.0, 1.0, 0.0)));
    assert_eq!(p.pose_weights, [0.875, 0.0]);
    // Without the mask the clip counts everywhere again.
    p.playing_mut(0).unwrap().clear_mask();
    p.update(0.0);
    assert!(near(p.pose()[0].translation, Vec3::new(3.5, 0.0, 0.0)));
    // A fractional weight takes the blending path; at weight 0.5 on node 0: half of
    // (3.5, 0, 0) and half of the rest (0, 1, 0).
    p.playing_mut(0)
        .unwrap()
        .set_mask(Mask::from_weights([0.5, 0.0]));
    p.update(0.0);
    assert!(near(p.pose()[0].translation, Vec3::new(1.75, 0.5, 0.0)));
    assert_eq!(p.pose_weights, rest_weights);
}

fn with_markers(inst: &SceneInstance, clip: usize, times: &[f32]) -> SceneInstance {
    let mut clips: Vec<Arc<AnimationClip>> = inst.animations.to_vec();
    let c = Arc::make_mut(&mut clips[clip]);
    for (i, &t) in times.iter().enumerate() {
        c.add_marker(t, format!("m{i}"));
    }
    SceneInstance {
        animations: Arc::from(clips),
        ..inst.clone()
    }
}

fn summary(events: &[AnimationEvent]) -> Vec<String> {
    events
        .iter()
        .map(|e| match e {
            AnimationEvent::Started { clip } => format!("start {clip}"),
            AnimationEvent::Finished { clip } => format!("finish {clip}"),
            AnimationEvent::Looped { clip, count } => format!("loop {clip} {count}"),
            AnimationEvent::CrossfadeCompleted { clip } => format!("faded {clip}"),
            AnimationEvent::Marker { clip, name, .. } => format!("{name} {clip}"),
        })
        .collect()
}

#[test]
fn events_are_reported_once_in_order_and_kept_until_drained() {
    let (mut world, inst, [a, ..]) = setup();
    let inst = with_markers(&inst, 0, &[0.5, 1.5]);
    let mut p = player_at(&inst, &mut world, a);
    p.update(0.1);
    assert!(p.drain_events().is_empty(), "not recording: nothing");
    p.record_events(true);
    p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
    // One large step over a wrap: 0 → 3 s of a 2 s clip.
    p.update(3.0);
    // Read late: a second frame before draining, backwards 1 → 0 s (the wrap at 0).
    p.set_speed(-1.0);
    p.update(1.0);
    assert_eq!(
        summary(&p.drain_events()),
        ["start 0", "m0 0", "m1 0", "loop 0 1", "m0 0", "m0 0", "loop 0 2"]
    );
    assert!(p.events().is_empty());
    // Crossfade into a Once clip: started, completed, then finished; the outgoing clip
    // still plays while it fades (backwards from 0 it passes 1.5 s).
    p.crossfade(2, 0.5).unwrap().set_loop_mode(LoopMode::Once);
    p.playing_mut(2).unwrap().set_speed(1.0);
    p.update(0.5);
    p.update(0.75);
    let events = summary(&p.drain_events());
    assert_eq!(events, ["start 2", "m1 0", "faded 2", "finish 2"]);
    // Many frames at any speed report each marker once per pass.
    p.play(0).unwrap().set_loop_mode(LoopMode::PingPong);
    p.set_speed(3.7);
    for _ in 0..100 {
        p.update(1.0 / 60.0);
    }
    // 100 / 60 · 3.7 = 6.17 s of head: 0.5 (×2 per 4 s cycle) …
    let markers = p
        .drain_events()
        .iter()
        .filter(|e| matches!(e, AnimationEvent::Marker { .. }))
        .count();
    // Head 0 → 6.1667 over a 4 s cycle: 0.5, 1.5, (turn 2), 2.5, 3.5, (turn 4), 4.5, 5.5.
    assert_eq!(markers, 6);
}

#[test]
fn root_motion_is_continuous_over_wraps_seeks_and_blends() {
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    // "move" translates node 0 along x at 2 units per second (0 → 4 over 2 s).
    p.set_root_motion(Some(RootMotionSettings {
        node: 0,
        horizontal: true,
        vertical: false,
        yaw: false,
        parent_matrix: glam::Mat4::IDENTITY,
    }))
    .unwrap();
    let dx = |p: &AnimationPlayer| p.root_motion().translation.x;
    let layer = p.play(0).unwrap();
    layer.set_loop_mode(LoopMode::Repeat);
    layer.seek(1.5);
    // Over the wrap at 2 s: 0.5 per quarter second, every frame, no jump.
    for _ in 0..4 {
        p.update(0.25);
        assert!((dx(&p) - 0.5).abs() < 1e-5, "{}", dx(&p));
        // Taken out of the pose: the root stays at its rest x (0); y is the clip's (0).
        assert!(
            near(p.pose()[0].translation, Vec3::ZERO),
            "{:?}",
            p.pose()[0]
        );
    }
    assert!((p.playing()[0].sample_time() - 0.5).abs() < 1e-5);
    // Backwards over the wrap at 0: -2 in one second.
    p.set_speed(-1.0);
    p.update(1.0);
    assert!((dx(&p) + 2.0).abs() < 1e-5, "{}", dx(&p));
    // A seek is not motion: the next frame moves by its own 0.25 s only.
    p.seek(0.25);
    p.set_speed(1.0);
    p.update(0.25);
    assert!((dx(&p) - 0.5).abs() < 1e-5, "{}", dx(&p));
    // PingPong over the turn at 2 s: out 0.5 and back 0.5 in one frame is no motion.
    p.set_loop_mode(LoopMode::PingPong);
    p.seek(1.5);
    p.update(1.0);
    assert!(dx(&p).abs() < 1e-5, "{}", dx(&p));
    // Blended with a clip that holds still ("turn" holds x = 10) at half weight each:
    // half the motion.
    p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
    p.playing_mut(0).unwrap().set_weight(0.5);
    p.blend(1, 0.5).unwrap();
    p.update(0.25);
    assert!((dx(&p) - 0.25).abs() < 1e-5, "{}", dx(&p));
    // Off again: nothing reported, the pose keeps its x.
    p.set_root_motion(None).unwrap();
    p.update(0.25);
    assert_eq!(p.root_motion(), RootMotion::default());
    assert!(p.pose()[0].translation.x > 1.0);
}

#[test]
fn root_motion_yaw_is_extracted_and_removed_from_the_pose() {
    // Node 0 turns 0 → 90° about Y over 1 s (and leans 0.2 rad about X throughout).
    let lean = Quat::from_rotation_x(0.2);
    let keys = [lean, Quat::from_rotation_y(FRAC_PI_2) * lean]
        .map(|q| q.to_array())
        .concat();
    let clip = AnimationClip {
        name: Some("spin".into()),
        duration: 1.0,
        times: vec![vec![0.0, 1.0]],
        channels: vec![lin(0, TargetPath::Rotation, 0, keys)],
        markers: Vec::new(),
    };
    let mut world = hecs::World::new();
    let a = world.spawn((Transform::IDENTITY,));
    let inst = SceneInstance {
        roots: vec![a],
        nodes: vec![Some(a)],
        animations: Arc::from(vec![Arc::new(clip)]),
        anchor: None,
    };
    let mut p = player_at(&inst, &mut world, a);
    p.set_root_motion(Some(RootMotionSettings {
        node: 0,
        horizontal: false,
        vertical: false,
        yaw: true,
        parent_matrix: glam::Mat4::IDENTITY,
    }))
    .unwrap();
    let layer = p.play(0).unwrap();
    layer.set_loop_mode(LoopMode::Repeat);
    layer.seek(0.5);
    // 22.5° per quarter second, over the wrap too (the loop turns 90° in all).
    for _ in 0..4 {
        p.update(0.25);
        let turn = p.root_motion().rotation;
        assert!(
            qnear(turn, Quat::from_rotation_y(FRAC_PI_2 / 4.0)),
            "{turn:?}"
        );
        // Taken out of the pose: the lean stays, the turn about Y is the rest pose's (0).
        assert!(qnear(p.pose()[0].rotation, lean), "{:?}", p.pose()[0]);
    }
}

#[test]
fn a_playing_clip_holds_its_event_state_within_96_bytes() {
    // 88 and 104 bytes both made the plain path slower in time (see `PlayingClip`);
    // the event state (quiet interval, fresh, loops) lives here so that a clip with events
    // needs no `extras`.
    assert_eq!(std::mem::size_of::<PlayingClip>(), 96);
    let (mut world, inst, [a, ..]) = setup();
    let mut p = player_at(&inst, &mut world, a);
    p.record_events(true);
    p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
    for _ in 0..200 {
        p.update(0.1);
    }
    assert!(p.playing()[0].loop_count() > 5);
    assert!(p.playing()[0].extras.is_none());
}

#[test]
fn what_a_root_motion_frame_reads_of_a_clips_extras_is_one_cache_line() {
    use super::layer::LayerExtras;
    use std::mem::{align_of, offset_of};
    assert_eq!(align_of::<LayerExtras>(), 64);
    // The mask, the root's last sample and wraps, and the first word of the mask plan (its
    // `None` or not).
    let hot = offset_of!(LayerExtras, mask_plan) + 8;
    assert!(hot <= 64, "{hot} bytes");
    for field in [offset_of!(LayerExtras, mask), offset_of!(LayerExtras, root)] {
        assert!(field < hot, "{field} >= {hot}");
    }
}

#[test]
fn frames_that_cross_nothing_skip_the_event_job_and_report_the_same() {
    // Two players driven alike; the reference forgets its clips' quiet intervals before
    // every frame, so that each of its frames runs the event job. Frames land exactly on
    // markers and ends (dyadic steps), in both directions, over several loops in one step,
    // in every loop mode, paused, seeking, crossfading; events are read every few frames.
    let (mut world, inst, [a, ..]) = setup();
    let inst = with_markers(&inst, 0, &[0.0, 0.5, 1.5, 2.0]);
    let inst = with_markers(&inst, 2, &[0.25, 0.75]);
    let mut fast = player_at(&inst, &mut world, a);
    let mut slow = player_at(&inst, &mut world, a);
    let mut seed = 11u32;
    let mut next = move || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        seed >> 8
    };
    let (mut skipped, mut fast_events, mut slow_events) = (0, Vec::new(), Vec::new());
    for p in [&mut fast, &mut slow] {
        p.record_events(true);
        p.play(2).unwrap().set_loop_mode(LoopMode::Repeat);
        // Faded in while paused (a frame that runs the job without moving): still fresh
        // after it, so the marker at 0 is reported when it moves.
        p.crossfade(0, 0.25).unwrap().pause();
        p.update(0.25);
        p.playing_mut(0).unwrap().resume();
        p.update(0.25);
    }
    assert_eq!(
        summary(fast.events()),
        ["start 2", "start 0", "m0 2", "faded 0", "m0 0"],
        "the first move reports the marker at the start"
    );
    for frame in 0..4000 {
        let action = next() % 64;
        let value = next();
        for p in [&mut fast, &mut slow] {
            match action {
                0..=3 => p.set_speed([1.0, -1.0, 2.0, -0.5, 9.0, -9.0, 0.0][value as usize % 7]),
                4 => p.set_loop_mode(
                    [LoopMode::Once, LoopMode::Repeat, LoopMode::PingPong][value as usize % 3],
                ),
                // Onto a marker or an end exactly, or anywhere.
                5 => p.seek([0.0, 0.5, 1.5, 2.0, 0.3, 3.5][value as usize % 6]),
                6 if p.is_paused() => p.resume(),
                6 => p.pause(),
                7 | 8 => {
                    p.crossfade(2 - (p.playing()[0].clip() == 2) as usize * 2, 0.25)
                        .unwrap();
                }
                _ => {}
            }
        }
        // A negative step moves against the speed.
        let dt = [0.25, 0.125, 1.0 / 60.0, 0.5, 3.0, -0.125][next() as usize % 6];
        skipped += fast
            .playing()
            .iter()
            .filter(|l| !l.quiet.0.is_nan())
            .count();
        for l in &mut slow.layers {
            l.quiet = layer::NO_INTERVAL;
        }
        fast.update(dt);
        slow.update(dt);
        let heads = |p: &AnimationPlayer| {
            let clips = p.playing().iter();
            clips
                .map(|l| (l.clip(), l.time, l.loop_count()))
                .collect::<Vec<_>>()
        };
        assert_eq!(heads(&fast), heads(&slow), "frame {frame}");
        if frame % 5 == 0 {
            fast_events.extend(fast.drain_events());
            slow_events.extend(slow.drain_events());
            assert_eq!(fast_events, slow_events, "frame {frame}");
        }
    }
    let markers = fast_events
        .iter()
        .filter(|e| matches!(e, AnimationEvent::Marker { .. }))
        .count();
    assert!(markers > 500, "{markers} markers");
    let faded = fast_events
        .iter()
        .filter(|e| matches!(e, AnimationEvent::CrossfadeCompleted { .. }))
        .count();
    assert!(faded > 20, "{faded} crossfades completed");
    assert!(skipped > 1000, "the quiet path ran {skipped} times");
}
