use super::*;
use glam::Vec3;
use sinew_scene::{AnimationClip, Channel};
use std::f32::consts::PI;

fn exact_slerp(a: Quat, b: Quat, t: f32) -> Quat {
    // float64 reference of the spec formula (shorter arc).
    let (a, mut b) = (a.to_array().map(f64::from), b.to_array().map(f64::from));
    let mut d: f64 = (0..4).map(|i| a[i] * b[i]).sum();
    if d < 0.0 {
        d = -d;
        b = b.map(|x| -x);
    }
    let th = d.min(1.0).acos();
    let (ca, cb) = if th < 1e-12 {
        (1.0 - t as f64, t as f64)
    } else {
        (
            ((1.0 - t as f64) * th).sin() / th.sin(),
            (t as f64 * th).sin() / th.sin(),
        )
    };
    let q: Vec<f64> = (0..4).map(|i| a[i] * ca + b[i] * cb).collect();
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    Quat::from_xyzw(
        (q[0] / n) as f32,
        (q[1] / n) as f32,
        (q[2] / n) as f32,
        (q[3] / n) as f32,
    )
}

fn clip1(
    path: TargetPath,
    interp: Interpolation,
    times: Vec<f32>,
    values: Vec<f32>,
) -> RuntimeClip {
    let components = match path {
        TargetPath::Rotation => 4,
        TargetPath::Weights => {
            values.len()
                / times.len()
                / if interp == Interpolation::CubicSpline {
                    3
                } else {
                    1
                }
        }
        _ => 3,
    };
    RuntimeClip::new(&AnimationClip {
        markers: Vec::new(),
        name: None,
        duration: *times.last().unwrap(),
        times: vec![times],
        channels: vec![Channel {
            target_node: 0,
            path,
            interpolation: interp,
            times: 0,
            values,
            components,
        }],
    })
    .unwrap()
}

fn sample_t(c: &RuntimeClip, t: f32) -> Transform {
    let mut pose = vec![Transform::IDENTITY; c.node_count()];
    let mut w = vec![0.0; c.weights_len()];
    c.sample(t, &mut c.cursor(), &mut pose, &mut w).unwrap();
    pose[0]
}

#[test]
fn slerp_matches_float64_reference_everywhere() {
    let mut worst = 0.0f32;
    for i in 0..200 {
        let ang = i as f32 / 199.0 * 2.0 * PI; // up to a full turn apart
        let a = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 0.2);
        let axis = Vec3::new(0.2, 1.0, -0.4).normalize();
        let b = a * Quat::from_axis_angle(axis, ang);
        for j in 0..=20 {
            let t = j as f32 / 20.0;
            let got = slerp(a, b, t);
            let want = exact_slerp(a, b, t);
            worst = worst.max((got - want).length().min((got + want).length()));
        }
    }
    assert!(worst < 2e-6, "worst {worst}");
}

#[test]
fn slerp_takes_the_shorter_arc_for_q_and_minus_q_neighbours() {
    let a = Quat::from_rotation_z(0.2);
    let b = -Quat::from_rotation_z(0.6); // same rotation as +, stored negated
    let mid = slerp(a, b, 0.5);
    let want = Quat::from_rotation_z(0.4);
    assert!(mid.dot(want).abs() > 1.0 - 1e-6, "{mid:?}");
    // q and -q: no motion at all.
    let q = Quat::from_rotation_y(1.0);
    let m = slerp(q, -q, 0.37);
    assert!(m.dot(q).abs() > 1.0 - 1e-6);
}

#[test]
fn slerp_of_rotations_180_degrees_apart() {
    let a = Quat::IDENTITY;
    let b = Quat::from_xyzw(0.0, 0.0, 1.0, 0.0); // 180° about z: a · b = 0 exactly
    for t in [0.25f32, 0.5, 0.75] {
        let m = slerp(a, b, t);
        let want = Quat::from_rotation_z(PI * t);
        assert!(m.dot(want).abs() > 1.0 - 1e-6, "{m:?}");
        assert!((m.length() - 1.0).abs() < 1e-6);
    }
    // Slightly more than 180° apart: the shorter arc goes the other way round.
    let b = Quat::from_rotation_z(PI + 0.01);
    let m = slerp(a, b, 0.5);
    assert!(m.dot(Quat::from_rotation_z(-(PI - 0.01) / 2.0)).abs() > 1.0 - 1e-6);
}

#[test]
fn slerp_nearly_parallel_is_stable_and_unit() {
    let a = Quat::from_rotation_x(0.5);
    let b = Quat::from_rotation_x(0.5 + 1e-6);
    for t in [0.0, 0.25, 0.5, 1.0] {
        let m = slerp(a, b, t);
        assert!(m.is_finite());
        assert!((m.length() - 1.0).abs() < 1e-6);
        assert!(m.dot(a) > 1.0 - 1e-6);
    }
}

#[test]
fn linear_translation_edges() {
    let c = clip1(
        TargetPath::Translation,
        Interpolation::Linear,
        vec![1.0, 2.0, 4.0],
        vec![1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 7.0, 1.0, 0.0],
    );
    assert_eq!(sample_t(&c, 0.0).translation, Vec3::new(1.0, 0.0, 0.0)); // before first
    assert_eq!(sample_t(&c, -5.0).translation, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(sample_t(&c, 2.0).translation, Vec3::new(3.0, 0.0, 0.0)); // on a key
    assert_eq!(sample_t(&c, 4.0).translation, Vec3::new(7.0, 1.0, 0.0)); // last key
    assert_eq!(sample_t(&c, 9.0).translation, Vec3::new(7.0, 1.0, 0.0)); // after last
    assert_eq!(sample_t(&c, f32::NAN).translation, Vec3::new(1.0, 0.0, 0.0));
    let mid = sample_t(&c, 3.0).translation;
    assert!(mid.abs_diff_eq(Vec3::new(5.0, 0.5, 0.0), 1e-6), "{mid}");
    let q = sample_t(&c, 1.25).translation;
    assert!(q.abs_diff_eq(Vec3::new(1.5, 0.0, 0.0), 1e-6), "{q}");
}

#[test]
fn step_holds_the_last_key_at_or_before_t() {
    let c = clip1(
        TargetPath::Scale,
        Interpolation::Step,
        vec![0.0, 1.0, 2.0],
        vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0],
    );
    assert_eq!(sample_t(&c, 0.999).scale, Vec3::splat(1.0));
    assert_eq!(sample_t(&c, 1.0).scale, Vec3::splat(2.0));
    assert_eq!(sample_t(&c, 1.5).scale, Vec3::splat(2.0));
    assert_eq!(sample_t(&c, 2.0).scale, Vec3::splat(3.0));
    assert_eq!(sample_t(&c, 3.0).scale, Vec3::splat(3.0));
}

#[test]
fn single_key_channel_is_constant() {
    for interp in [Interpolation::Step, Interpolation::Linear] {
        let c = clip1(
            TargetPath::Translation,
            interp,
            vec![0.5],
            vec![1.0, 2.0, 3.0],
        );
        for t in [-1.0, 0.0, 0.5, 0.7, 100.0] {
            assert_eq!(sample_t(&c, t).translation, Vec3::new(1.0, 2.0, 3.0));
        }
    }
    let c = clip1(
        TargetPath::Rotation,
        Interpolation::CubicSpline,
        vec![0.5],
        [
            [9.0, 9.0, 9.0, 9.0],
            Quat::from_rotation_y(1.0).to_array(),
            [9.0; 4],
        ]
        .concat(),
    );
    for t in [0.0, 0.5, 3.0] {
        assert_eq!(sample_t(&c, t).rotation, Quat::from_rotation_y(1.0));
    }
}

#[test]
fn linear_rotation_exact_on_keys_and_slerp_between() {
    let q0 = Quat::from_rotation_y(0.1);
    let q1 = Quat::from_rotation_y(1.3);
    let c = clip1(
        TargetPath::Rotation,
        Interpolation::Linear,
        vec![0.0, 1.0],
        [q0.to_array(), q1.to_array()].concat(),
    );
    assert_eq!(sample_t(&c, 0.0).rotation, q0);
    assert_eq!(sample_t(&c, 1.0).rotation, q1);
    assert_eq!(sample_t(&c, 2.0).rotation, q1);
    let m = sample_t(&c, 0.25).rotation;
    assert!(m.dot(Quat::from_rotation_y(0.4)) > 1.0 - 1e-6);
}

#[test]
fn linear_rotation_keys_180_degrees_apart_and_negated_neighbours() {
    // Identity → 180° about z (a · b = 0 exactly): halfway is 90° about z.
    let c = clip1(
        TargetPath::Rotation,
        Interpolation::Linear,
        vec![0.0, 1.0, 2.0],
        [
            Quat::IDENTITY.to_array(),
            [0.0, 0.0, 1.0, 0.0],
            // The next key stores the same rotation as key 1 negated: no motion.
            [0.0, 0.0, -1.0, 0.0],
        ]
        .concat(),
    );
    for t in [0.25f32, 0.5, 0.75] {
        let q = sample_t(&c, t).rotation;
        assert!(
            q.dot(Quat::from_rotation_z(PI * t)).abs() > 1.0 - 1e-6,
            "t={t}: {q:?}"
        );
    }
    for t in [1.25f32, 1.5, 1.75] {
        let q = sample_t(&c, t).rotation;
        assert!(
            q.dot(Quat::from_xyzw(0.0, 0.0, 1.0, 0.0)).abs() > 1.0 - 1e-6,
            "{q:?}"
        );
    }
}

#[test]
fn cubic_spline_is_the_appendix_c_hermite() {
    // value v, out-tangent b, in-tangent a; interval 2 s so tangents are scaled by 2.
    let (a0, v0, b0) = ([0.0; 3], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]);
    let (a1, v1, b1) = ([3.0, -1.0, 0.5], [4.0, 1.0, 2.0], [0.0; 3]);
    let c = clip1(
        TargetPath::Translation,
        Interpolation::CubicSpline,
        vec![1.0, 3.0],
        [a0, v0, b0, a1, v1, b1].concat(),
    );
    for &t in &[1.0f32, 1.3, 2.0, 2.9, 3.0] {
        let u = ((t - 1.0) / 2.0).clamp(0.0, 1.0);
        let (u2, u3) = (u * u, u * u * u);
        let want = Vec3::from(v0) * (2.0 * u3 - 3.0 * u2 + 1.0)
            + Vec3::from(b0) * 2.0 * (u3 - 2.0 * u2 + u)
            + Vec3::from(v1) * (-2.0 * u3 + 3.0 * u2)
            + Vec3::from(a1) * 2.0 * (u3 - u2);
        let got = sample_t(&c, t).translation;
        assert!(got.abs_diff_eq(want, 1e-5), "t={t}: {got} vs {want}");
    }
    assert_eq!(sample_t(&c, 0.0).translation, Vec3::from(v0));
    assert_eq!(sample_t(&c, 3.0).translation, Vec3::from(v1));
    assert_eq!(sample_t(&c, 5.0).translation, Vec3::from(v1));
}

#[test]
fn cubic_spline_rotation_is_normalized() {
    let q0 = Quat::from_rotation_x(0.0);
    let q1 = Quat::from_rotation_x(1.0);
    let tan = [0.3, 0.0, 0.0, 0.1];
    let c = clip1(
        TargetPath::Rotation,
        Interpolation::CubicSpline,
        vec![0.0, 1.0],
        [tan, q0.to_array(), tan, tan, q1.to_array(), tan].concat(),
    );
    let m = sample_t(&c, 0.5).rotation;
    assert!((m.length() - 1.0).abs() < 1e-6);
    assert_eq!(sample_t(&c, 1.0).rotation, q1);
}

#[test]
fn weights_linear_step_and_cubic() {
    let c = clip1(
        TargetPath::Weights,
        Interpolation::Linear,
        vec![0.0, 1.0],
        vec![0.0, 1.0, 1.0, 0.0],
    );
    let mut pose = vec![Transform::IDENTITY; 1];
    let mut w = vec![0.0; 2];
    c.sample(0.25, &mut c.cursor(), &mut pose, &mut w).unwrap();
    assert_eq!(w, vec![0.25, 0.75]);
    assert_eq!(
        c.weight_targets(),
        &[WeightTarget {
            node: 0,
            offset: 0,
            len: 2
        }]
    );
    // CUBICSPLINE weights: n in-tangents, n values, n out-tangents per key.
    let c = clip1(
        TargetPath::Weights,
        Interpolation::CubicSpline,
        vec![0.0, 1.0],
        vec![0.0, 0.0, 0.2, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0, 0.6, 0.0, 0.0],
    );
    c.sample(0.5, &mut c.cursor(), &mut pose, &mut w).unwrap();
    // Zero tangents: h00·v0 + h01·v1 with h00 = h01 = 0.5.
    assert!(
        (w[0] - 0.6).abs() < 1e-6 && (w[1] - 0.5).abs() < 1e-6,
        "{w:?}"
    );
}

#[test]
fn cursor_playback_forward_backward_and_jumps_match_fresh_search() {
    let times: Vec<f32> = (0..50)
        .map(|i| i as f32 * 0.1 + (i % 3) as f32 * 0.01)
        .collect();
    let values: Vec<f32> = (0..50)
        .flat_map(|i| [i as f32, (i * i) as f32, 1.0])
        .collect();
    let c = clip1(
        TargetPath::Translation,
        Interpolation::Linear,
        times,
        values,
    );
    let mut cursor = c.cursor();
    let mut pose = vec![Transform::IDENTITY; 1];
    let mut t = -0.3f32;
    let mut seq = Vec::new();
    for _ in 0..400 {
        t += 1.0 / 60.0;
        seq.push(t);
    }
    seq.extend((0..300).map(|i| 5.5 - i as f32 / 60.0)); // backwards
    seq.extend([3.3, 0.05, 4.9, 4.9, 2.0, 7.0, -1.0, 2.5]); // jumps
    for &t in &seq {
        c.sample(t, &mut cursor, &mut pose, &mut []).unwrap();
        assert_eq!(pose[0], sample_t(&c, t), "t={t}");
    }
}

#[test]
fn clips_built_in_code_are_validated_and_normalized_like_loaded_ones() {
    let ch = |path, interpolation, values: Vec<f32>, components| Channel {
        target_node: 0,
        path,
        interpolation,
        times: 0,
        values,
        components,
    };
    let mk = |channels: Vec<Channel>| {
        RuntimeClip::new(&AnimationClip {
            name: None,
            duration: 1.0,
            times: vec![vec![0.0, 1.0]],
            channels,
            markers: Vec::new(),
        })
    };
    // Non-finite values and a second channel for the same target are refused.
    let mut values = vec![0.0; 6];
    values[4] = f32::INFINITY;
    let err = mk(vec![ch(
        TargetPath::Translation,
        Interpolation::Linear,
        values,
        3,
    )]);
    assert_eq!(
        err.unwrap_err(),
        AnimationError::NotFinite {
            channel: 0,
            value: 4
        }
    );
    let t = || {
        ch(
            TargetPath::Translation,
            Interpolation::Step,
            vec![0.0; 6],
            3,
        )
    };
    assert_eq!(
        mk(vec![t(), t()]).unwrap_err().to_string(),
        "channel 1: a second channel for node 0 Translation (first: channel 0)"
    );
    // A rotation key of length 2 is halved (the loader divides by the length); the
    // CUBICSPLINE tangents are kept.
    let clip = mk(vec![ch(
        TargetPath::Rotation,
        Interpolation::Step,
        vec![0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        4,
    )])
    .unwrap();
    let mut pose = [Transform::IDENTITY];
    clip.sample(0.0, &mut clip.cursor(), &mut pose, &mut [])
        .unwrap();
    assert_eq!(pose[0].rotation, Quat::from_xyzw(0.0, 0.0, 1.0, 0.0));
    let cubic = mk(vec![ch(
        TargetPath::Rotation,
        Interpolation::CubicSpline,
        [
            [3.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 4.0],
            [5.0, 0.0, 0.0, 0.0],
        ]
        .concat()
        .repeat(2),
        4,
    )])
    .unwrap();
    assert_eq!(
        &cubic.quat_values[..3],
        &[
            Quat::from_xyzw(3.0, 0.0, 0.0, 0.0),
            Quat::IDENTITY,
            Quat::from_xyzw(5.0, 0.0, 0.0, 0.0)
        ]
    );
    // A value of unit length to rounding (as every loaded one is) is kept bit for bit.
    let q = Quat::from_rotation_y(0.3).to_array();
    let kept = mk(vec![ch(
        TargetPath::Rotation,
        Interpolation::Step,
        [q, q].concat(),
        4,
    )])
    .unwrap();
    assert_eq!(kept.quat_values[0].to_array(), q);
}

#[test]
fn validation_errors() {
    let ch = |times, values: Vec<f32>, components| Channel {
        target_node: 0,
        path: TargetPath::Translation,
        interpolation: Interpolation::Linear,
        times,
        values,
        components,
    };
    let mk = |times: Vec<Vec<f32>>, c: Channel| {
        RuntimeClip::new(&AnimationClip {
            markers: Vec::new(),
            name: None,
            duration: 1.0,
            times,
            channels: vec![c],
        })
    };
    assert!(matches!(
        mk(vec![vec![0.0, 0.0]], ch(0, vec![0.0; 6], 3)),
        Err(AnimationError::BadTimes { .. })
    ));
    assert!(matches!(
        mk(vec![vec![]], ch(0, vec![], 3)),
        Err(AnimationError::BadTimes { .. })
    ));
    assert!(matches!(
        mk(vec![vec![0.0, f32::NAN]], ch(0, vec![0.0; 6], 3)),
        Err(AnimationError::BadTimes { .. })
    ));
    assert!(matches!(
        mk(vec![vec![0.0, 1.0]], ch(1, vec![0.0; 6], 3)),
        Err(AnimationError::BadTimesIndex { .. })
    ));
    assert!(matches!(
        mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 5], 3)),
        Err(AnimationError::BadValueCount { .. })
    ));
    assert!(matches!(
        mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 8], 4)),
        Err(AnimationError::BadComponents { .. })
    ));
    let ok = mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 6], 3)).unwrap();
    assert!(matches!(
        ok.sample(0.0, &mut ok.cursor(), &mut [], &mut []),
        Err(AnimationError::OutputTooSmall { .. })
    ));
    assert!(matches!(
        ok.sample(
            0.0,
            &mut SamplingCursor::default(),
            &mut [Transform::IDENTITY],
            &mut []
        ),
        Err(AnimationError::CursorMismatch)
    ));
}
