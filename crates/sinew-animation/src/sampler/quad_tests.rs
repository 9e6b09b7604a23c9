use super::*;
use sinew_scene::{AnimationClip, Channel};

/// Deterministic pseudo-random unit quaternions (xorshift), some far apart, some negated,
/// some equal.
fn keys(seed: u32, n: usize) -> Vec<Quat> {
    let mut x = seed.max(1);
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        (x as f32 / u32::MAX as f32) * 2.0 - 1.0
    };
    let mut q = Quat::IDENTITY;
    (0..n)
        .map(|i| {
            let step = match i % 5 {
                0 => 0.05,
                1 => 1.2,
                2 => 3.0, // more than 180° of rotation: the shorter arc is the other way
                3 => 0.0, // repeated key
                _ => 0.3,
            };
            let axis = glam::Vec3::new(next(), next(), next()).normalize_or(glam::Vec3::X);
            q = (q * Quat::from_axis_angle(axis, step)).normalize();
            if i % 3 == 0 {
                -q
            } else {
                q
            }
        })
        .collect()
}

#[test]
fn quad_slerp_matches_scalar_slerp_and_float64() {
    // 6 LINEAR rotation channels on one time array (a quad and a padded quad) and one on
    // its own array.
    let n = 40;
    let times: Vec<f32> = (0..n).map(|i| i as f32 * 0.25).collect();
    let tracks: Vec<Vec<Quat>> = (0..7).map(|c| keys(c + 7, n)).collect();
    let channels = tracks
        .iter()
        .enumerate()
        .map(|(c, k)| Channel {
            target_node: c,
            path: TargetPath::Rotation,
            interpolation: Interpolation::Linear,
            times: usize::from(c == 6),
            values: k.iter().flat_map(|q| q.to_array()).collect(),
            components: 4,
        })
        .collect();
    let clip = AnimationClip {
        markers: Vec::new(),
        name: None,
        duration: times[n - 1],
        times: vec![times.clone(), times.iter().map(|t| t * 0.5).collect()],
        channels,
    };
    let rc = RuntimeClip::new(&clip).unwrap();
    let mut cursor = rc.cursor();
    let mut pose = vec![Transform::IDENTITY; 7];
    let mut worst = 0.0f32;
    for step in 0..(n * 16) {
        let t = step as f32 * 0.25 / 16.0;
        rc.sample(t, &mut cursor, &mut pose, &mut []).unwrap();
        for (c, k) in tracks.iter().enumerate() {
            let tt = if c == 6 { t * 2.0 } else { t };
            let f = (tt / 0.25).min((n - 1) as f32);
            let k0 = (f.floor() as usize).min(n - 1);
            let u = f - k0 as f32;
            let want = if u == 0.0 {
                k[k0]
            } else {
                slerp(k[k0], k[k0 + 1], u)
            };
            let got = pose[c].rotation;
            if u == 0.0 {
                assert_eq!(got, want, "exact key value at t={t}");
            }
            worst = worst.max((got - want).length().min((got + want).length()));
            assert!((got.length() - 1.0).abs() < 5e-7, "|q| = {}", got.length());
        }
    }
    assert!(worst < 2e-6, "worst {worst}");
}
