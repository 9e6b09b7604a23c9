//! Keyframe search and the STEP / LINEAR / CUBICSPLINE evaluation of one channel.

use glam::{Quat, Vec3A, Vec4};
use sinew_scene::Interpolation;

use super::slerp::slerp;
use super::{Segment, Track};

/// Finds the keyframe interval of `t` in `times` (non-empty, strictly increasing), starting
/// from the remembered key `*key` (and updating it).
///
/// Before the first key and after the last, the segment is clamped (`k0 = k1`, `u = 0`),
/// which makes every interpolation return that key's value exactly (glTF 2.0 §3.11: "the
/// first / last value is used").
#[inline]
pub(super) fn locate(times: &[f32], t: f32, key: &mut u32) -> Segment {
    let last = times.len() - 1;
    // `!(t > first)` also catches NaN, which thus samples the first key.
    if t.is_nan() || t <= times[0] {
        *key = 0;
        return Segment::default();
    }
    if t >= times[last] {
        *key = last as u32;
        return Segment {
            k0: last as u32,
            k1: last as u32,
            u: 0.0,
            td: 0.0,
        };
    }
    // Here times[0] < t < times[last], so the answer k satisfies 0 <= k < last.
    let mut k = (*key as usize).min(last - 1);
    if times[k] <= t {
        if t >= times[k + 1] {
            k += 1; // k + 1 < last, because t < times[last]
            if t >= times[k + 1] {
                k = times.partition_point(|&x| x <= t) - 1;
            }
        }
    } else {
        // t < times[k] with k >= 1 (t > times[0]): playing backwards.
        k -= 1;
        if t < times[k] {
            k = times.partition_point(|&x| x <= t) - 1;
        }
    }
    *key = k as u32;
    let t0 = times[k];
    let td = times[k + 1] - t0;
    Segment {
        k0: k as u32,
        k1: k as u32 + 1,
        u: (t - t0) / td,
        td,
    }
}

/// Hermite basis of glTF 2.0 Appendix C for `u`:
/// `(2u³-3u²+1, u³-2u²+u, -2u³+3u², u³-u²)`.
#[inline(always)]
pub(super) fn hermite_basis(u: f32) -> (f32, f32, f32, f32) {
    let u2 = u * u;
    let u3 = u2 * u;
    (
        2.0 * u3 - 3.0 * u2 + 1.0,
        u3 - 2.0 * u2 + u,
        -2.0 * u3 + 3.0 * u2,
        u3 - u2,
    )
}

#[inline(always)]
pub(super) fn eval_vec3(tr: &Track, values: &[Vec3A], s: Segment) -> Vec3A {
    let v = &values[tr.start as usize..];
    match tr.interpolation {
        Interpolation::Step => v[s.k0 as usize],
        // glam's lerp is `a * (1 - u) + b * u`: exactly `a` at u = 0.
        Interpolation::Linear => v[s.k0 as usize].lerp(v[s.k1 as usize], s.u),
        Interpolation::CubicSpline => {
            // Key layout [in-tangent a, value v, out-tangent b] (Appendix C).
            let (k0, k1) = (3 * s.k0 as usize, 3 * s.k1 as usize);
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            v[k0 + 1] * h00 + v[k0 + 2] * (s.td * h10) + v[k1 + 1] * h01 + v[k1] * (s.td * h11)
        }
    }
}

#[inline(always)]
pub(super) fn eval_quat(tr: &Track, values: &[Quat], s: Segment) -> Quat {
    let v = &values[tr.start as usize..];
    match tr.interpolation {
        Interpolation::Step => v[s.k0 as usize],
        Interpolation::Linear => {
            if s.u == 0.0 {
                // Exactly on a key, or clamped: the (load-normalized) key as is.
                v[s.k0 as usize]
            } else {
                slerp(v[s.k0 as usize], v[s.k1 as usize], s.u)
            }
        }
        Interpolation::CubicSpline => {
            let (k0, k1) = (3 * s.k0 as usize, 3 * s.k1 as usize);
            if s.u == 0.0 {
                return v[k0 + 1];
            }
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            let q: Vec4 = Vec4::from(v[k0 + 1]) * h00
                + Vec4::from(v[k0 + 2]) * (s.td * h10)
                + Vec4::from(v[k1 + 1]) * h01
                + Vec4::from(v[k1]) * (s.td * h11);
            // Appendix C: the spline result is normalized before use.
            Quat::from_vec4(q.normalize_or(Vec4::W))
        }
    }
}

#[inline(always)]
pub(super) fn eval_weights(
    interp: Interpolation,
    v: &[f32],
    n: usize,
    s: Segment,
    out: &mut [f32],
) {
    match interp {
        Interpolation::Step => {
            out.copy_from_slice(&v[s.k0 as usize * n..][..n]);
        }
        Interpolation::Linear => {
            let a = &v[s.k0 as usize * n..][..n];
            let b = &v[s.k1 as usize * n..][..n];
            let u = s.u;
            for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
                *o = a * (1.0 - u) + b * u;
            }
        }
        Interpolation::CubicSpline => {
            // Per key: n in-tangents, n values, n out-tangents.
            let k0 = &v[s.k0 as usize * 3 * n..][..3 * n];
            let k1 = &v[s.k1 as usize * 3 * n..][..3 * n];
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            let (h10, h11) = (s.td * h10, s.td * h11);
            for (i, o) in out.iter_mut().enumerate() {
                *o = h00 * k0[n + i] + h10 * k0[2 * n + i] + h01 * k1[n + i] + h11 * k1[i];
            }
        }
    }
}
