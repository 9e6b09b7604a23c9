//! The two clips, `Walk` and `Wave`: keyframes computed from the rig, written as channels.

use std::f32::consts::TAU;

use glam::{Quat, Vec3};
use serde_json::{json, Value};

use super::{joint, Buffers, Rig, NODE_BODY, NODE_FIRST_JOINT};

/// Walk cycle length and key spacing (seconds).
pub(super) const WALK_DURATION: f32 = 1.2;
pub(super) const WALK_ROTATION_KEYS: usize = 13;
pub(super) const WALK_SPLINE_KEYS: usize = 13;
pub(super) const WALK_BREATH_KEYS: usize = 7;
/// Wave clip length (seconds).
pub(super) const WAVE_DURATION: f32 = 2.0;
pub(super) const WAVE_ARM_KEYS: usize = 21;
/// The right arm is up from .0 to .1 (seconds) and the forearm waves at this rate (Hz).
pub(super) const WAVE_HOLD: (f32, f32) = (0.4, 1.6);
pub(super) const WAVE_FREQUENCY: f32 = 2.5;
/// Walk amplitudes (radians, or metres for the hips).
pub(super) const THIGH_SWING: f32 = 0.45;
pub(super) const FOOT_ROLL: f32 = 0.2;
pub(super) const ARM_SWING: f32 = 0.4;
pub(super) const ELBOW_BEND: f32 = 0.25;
pub(super) const ELBOW_SWING: f32 = 0.15;
pub(super) const SPINE_TWIST: f32 = 0.12;
pub(super) const HEAD_NOD: f32 = 0.05;
pub(super) const TAIL_SWAY: f32 = 0.25;
/// Phase lag between consecutive tail joints (radians), so the sway travels down the tail.
pub(super) const TAIL_LAG: f32 = 0.6;
pub(super) const HIP_SWAY: f32 = 0.03;
pub(super) const HIP_BOB: f32 = 0.025;
/// Wave poses (radians) and the tail tip's puffed scale.
pub(super) const ARM_RAISE: f32 = 1.2;
pub(super) const FOREARM_LIFT: f32 = 1.0;
pub(super) const FOREARM_SWING: f32 = 0.4;
pub(super) const HEAD_LOOK: f32 = 0.5;
pub(super) const HAND_FLICK: f32 = 0.3;
pub(super) const HAND_FLICKS: usize = 9;
pub(super) const TAIL_PUFF: f32 = 1.4;
/// Knee bend amplitude (radians) and how far it leads the thigh's swing (radians of phase):
/// the knee is most bent early in the swing, as the foot passes under the body.
pub(super) const KNEE_BEND: f32 = 0.35;
pub(super) const KNEE_LEAD: f32 = 0.3;

/// One animation channel and its sampler, before it is written out.
pub(super) struct Track {
    pub(super) node: usize,
    pub(super) path: &'static str,
    pub(super) interpolation: &'static str,
    pub(super) input: usize,
    pub(super) output: usize,
}

impl Track {
    pub(super) fn new(
        node: usize,
        path: &'static str,
        interpolation: &'static str,
        input: usize,
        output: usize,
    ) -> Self {
        Track {
            node,
            path,
            interpolation,
            input,
            output,
        }
    }
}

/// `n` evenly spaced key times from 0 to `duration` inclusive (strictly increasing).
pub(super) fn key_times(n: usize, duration: f32) -> Vec<f32> {
    (0..n)
        .map(|i| duration * i as f32 / (n - 1) as f32)
        .collect()
}

/// Keeps consecutive quaternions in one hemisphere so LINEAR slerp takes the short way.
pub(super) fn continuous(mut keys: Vec<Quat>) -> Vec<Quat> {
    for i in 1..keys.len() {
        if keys[i].dot(keys[i - 1]) < 0.0 {
            keys[i] = -keys[i];
        }
    }
    keys
}

/// Rotation keys of joint `j` turning about a creature-space `axis` by `angle(t)`.
pub(super) fn rotation_keys(
    rig: &Rig,
    j: usize,
    axis: Vec3,
    times: &[f32],
    angle: impl Fn(f32) -> f32,
) -> Vec<Quat> {
    continuous(
        times
            .iter()
            .map(|&t| rig.turned(j, axis, angle(t)))
            .collect(),
    )
}

/// CUBICSPLINE output of a `N`-vector function: per key [in-tangent, value, out-tangent]
/// (Appendix C "Spline Interpolation"); tangents are the derivative in units per second.
pub(super) fn cubic_keys<const N: usize>(
    times: &[f32],
    value: impl Fn(f32) -> [f32; N],
    derivative: impl Fn(f32) -> [f32; N],
) -> Vec<[f32; N]> {
    times
        .iter()
        .flat_map(|&t| [derivative(t), value(t), derivative(t)])
        .collect()
}

pub(super) fn node_of(j: usize) -> usize {
    NODE_FIRST_JOINT + j
}

pub(super) fn walk(rig: &Rig, buffers: &mut Buffers) -> Vec<Track> {
    let omega = TAU / WALK_DURATION;
    let times = key_times(WALK_ROTATION_KEYS, WALK_DURATION);
    let input = buffers.scalars(&times, true);
    let mut tracks = Vec::new();
    let mut rotate = |buffers: &mut Buffers, j: usize, axis: Vec3, angle: &dyn Fn(f32) -> f32| {
        let keys = rotation_keys(rig, j, axis, &times, angle);
        let output = buffers.quats(&keys);
        tracks.push(Track::new(node_of(j), "rotation", "LINEAR", input, output));
    };
    for (leg, phase) in [(joint::LEG_L, 0.0), (joint::LEG_R, 0.5 * TAU)] {
        // Thigh swings forward (negative about +X moves the foot to +Z), the knee bends while
        // the leg swings through, the foot stays roughly level.
        rotate(buffers, leg + joint::UPPER_LEG, Vec3::X, &|t| {
            -THIGH_SWING * (omega * t + phase).sin()
        });
        rotate(buffers, leg + joint::LOWER_LEG, Vec3::X, &|t| {
            KNEE_BEND * (1.0 + (omega * t + phase + KNEE_LEAD).cos())
        });
        rotate(buffers, leg + joint::FOOT, Vec3::X, &|t| {
            FOOT_ROLL * (omega * t + phase).sin()
        });
    }
    for (arm, phase) in [(joint::ARM_L, 0.5 * TAU), (joint::ARM_R, 0.0)] {
        rotate(buffers, arm + joint::UPPER_ARM, Vec3::X, &|t| {
            -ARM_SWING * (omega * t + phase).sin()
        });
        rotate(buffers, arm + joint::LOWER_ARM, Vec3::X, &|t| {
            -ELBOW_BEND - ELBOW_SWING * (omega * t + phase).sin()
        });
    }
    rotate(buffers, joint::SPINE, Vec3::Y, &|t| {
        SPINE_TWIST * (omega * t).sin()
    });
    rotate(buffers, joint::HEAD, Vec3::X, &|t| {
        HEAD_NOD * (2.0 * omega * t).cos()
    });
    for k in 0..3 {
        let lag = TAIL_LAG * k as f32;
        rotate(buffers, joint::TAIL + k, Vec3::Y, &|t| {
            TAIL_SWAY * (omega * t - lag).sin()
        });
    }

    // Hips bob (twice per cycle) and sway (once), as a Hermite spline.
    let spline_times = key_times(WALK_SPLINE_KEYS, WALK_DURATION);
    let rest = rig.local_translation[joint::HIPS];
    let bob = |t: f32| {
        [
            HIP_SWAY * (omega * t).sin(),
            HIP_BOB * (2.0 * omega * t).cos(),
            0.0,
        ]
    };
    let offset = |t: f32| {
        let b = bob(t);
        [rest.x + b[0], rest.y + b[1], rest.z + b[2]]
    };
    let velocity = |t: f32| {
        [
            HIP_SWAY * omega * (omega * t).cos(),
            -2.0 * HIP_BOB * omega * (2.0 * omega * t).sin(),
            0.0,
        ]
    };
    let values = cubic_keys(&spline_times, offset, velocity);
    let input = buffers.scalars(&spline_times, true);
    let output = buffers.floats(&values, "VEC3", None, false);
    tracks.push(Track::new(
        node_of(joint::HIPS),
        "translation",
        "CUBICSPLINE",
        input,
        output,
    ));

    // One breath per cycle: w = (1 - cos ωt) / 2.
    let breath_times = key_times(WALK_BREATH_KEYS, WALK_DURATION);
    let values = cubic_keys(
        &breath_times,
        |t| [0.5 - 0.5 * (omega * t).cos()],
        |t| [0.5 * omega * (omega * t).sin()],
    );
    let input = buffers.scalars(&breath_times, true);
    let output = buffers.floats(&values, "SCALAR", None, false);
    tracks.push(Track::new(
        NODE_BODY,
        "weights",
        "CUBICSPLINE",
        input,
        output,
    ));
    tracks
}

pub(super) fn wave(rig: &Rig, buffers: &mut Buffers) -> Vec<Track> {
    let mut tracks = Vec::new();
    let upper = joint::ARM_R + joint::UPPER_ARM;
    let lower = joint::ARM_R + joint::LOWER_ARM;
    let hand = joint::ARM_R + joint::HAND;

    // Raise the right arm (it points to -X; turning about -Z lifts it), hold, lower it.
    let raise_times = [0.0, WAVE_HOLD.0, WAVE_HOLD.1, WAVE_DURATION];
    let raise = [0.0, ARM_RAISE, ARM_RAISE, 0.0];
    let keys: Vec<Quat> = raise
        .iter()
        .map(|&a| rig.turned(upper, Vec3::NEG_Z, a))
        .collect();
    let input = buffers.scalars(&raise_times, true);
    let output = buffers.quats(&continuous(keys));
    tracks.push(Track::new(
        node_of(upper),
        "rotation",
        "LINEAR",
        input,
        output,
    ));

    // The forearm stands up (turning about -Z lifts it too) and swings while the arm is up.
    let times = key_times(WAVE_ARM_KEYS, WAVE_DURATION);
    let swing = |t: f32| {
        if (WAVE_HOLD.0..=WAVE_HOLD.1).contains(&t) {
            FOREARM_LIFT + FOREARM_SWING * (TAU * WAVE_FREQUENCY * (t - WAVE_HOLD.0)).sin()
        } else {
            0.0
        }
    };
    let keys = rotation_keys(rig, lower, Vec3::NEG_Z, &times, swing);
    let input = buffers.scalars(&times, true);
    let output = buffers.quats(&keys);
    tracks.push(Track::new(
        node_of(lower),
        "rotation",
        "LINEAR",
        input,
        output,
    ));

    // STEP: the head snaps round to look at the hand and back; the hand flicks.
    let look_times = [0.0, 0.5, 1.5];
    let look = [0.0, -HEAD_LOOK, 0.0];
    let keys: Vec<Quat> = look
        .iter()
        .map(|&a| rig.turned(joint::HEAD, Vec3::Y, a))
        .collect();
    let input = buffers.scalars(&look_times, true);
    let output = buffers.quats(&continuous(keys));
    tracks.push(Track::new(
        node_of(joint::HEAD),
        "rotation",
        "STEP",
        input,
        output,
    ));

    let flick_times = key_times(HAND_FLICKS, WAVE_DURATION);
    let flicks: Vec<Quat> = (0..HAND_FLICKS)
        .map(|i| {
            rig.turned(
                hand,
                Vec3::Z,
                if i % 2 == 0 { HAND_FLICK } else { -HAND_FLICK },
            )
        })
        .collect();
    let keys = continuous(flicks);
    let input = buffers.scalars(&flick_times, true);
    let output = buffers.quats(&keys);
    tracks.push(Track::new(node_of(hand), "rotation", "STEP", input, output));

    // The tail tip puffs up and back.
    let puff_times = [0.0, 1.0, WAVE_DURATION];
    let puff = [[1.0; 3], [TAIL_PUFF; 3], [1.0; 3]];
    let input = buffers.scalars(&puff_times, true);
    let output = buffers.floats(&puff, "VEC3", None, false);
    tracks.push(Track::new(
        node_of(joint::TAIL + 2),
        "scale",
        "LINEAR",
        input,
        output,
    ));

    // One deep breath.
    let input = buffers.scalars(&puff_times, true);
    let output = buffers.scalars(&[0.0, 1.0, 0.0], false);
    tracks.push(Track::new(NODE_BODY, "weights", "LINEAR", input, output));
    tracks
}

pub(super) fn animation_json(name: &str, tracks: &[Track]) -> Value {
    let samplers: Vec<Value> = tracks
        .iter()
        .map(|t| json!({"input": t.input, "output": t.output, "interpolation": t.interpolation}))
        .collect();
    let channels: Vec<Value> = tracks
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"sampler": i, "target": {"node": t.node, "path": t.path}}))
        .collect();
    json!({"name": name, "samplers": samplers, "channels": channels})
}

// ---------------------------------------------------------------------------------------------
// Nodes, scene and file.
