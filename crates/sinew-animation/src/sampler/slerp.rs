//! Spherical linear interpolation: the scalar [`slerp`] and the four-lane one of a rotation quad.

use glam::{Quat, Vec4};

use super::QuadKey;

/// Below this `|q0 · q1|` (keys more than ~91° of rotation apart) [`slerp`] evaluates
/// `sin`/`acos` exactly; above it, the polynomial of Eberly, which is accurate there to
/// ~1e-8 (below `f32` precision).
pub(super) const POLY_MIN_DOT: f32 = 0.7;

/// Spherical linear interpolation along the shorter arc, normalized
/// (glTF 2.0 §3.11, Appendix C: `a = acos|d|`, `s = sign(d)`).
///
/// `a` and `b` should be unit quaternions. When `a · b < 0`, `-b` is used (the same rotation
/// on the shorter arc). For keys closer than ~91° of rotation (`|a · b| ≥ 0.7`, nearly all
/// keyframe pairs) the `sin(tθ)/sin θ` weights come from D. Eberly's polynomial ("A Fast and
/// Accurate Algorithm for Computing SLERP", JGT 2011; 6 terms, error ≤ 1.1e-8 on that range)
/// instead of `acos`/`sin`: it needs no division, and as `θ → 0` it turns continuously into
/// linear interpolation, which is the usual nlerp fallback for nearly parallel
/// quaternions without a branch. Farther apart keys use `acos`/`sin` directly (there
/// `sin θ > 0.7`, so the division is well-conditioned). The result is normalized, as the
/// Khronos sample viewer does.
#[inline]
pub fn slerp(a: Quat, b: Quat, t: f32) -> Quat {
    let mut x = a.dot(b);
    let b = if x < 0.0 {
        x = -x;
        -b
    } else {
        b
    };
    let (ca, cb) = if x >= POLY_MIN_DOT {
        eberly_weights(x, t)
    } else {
        let theta = x.acos();
        let inv = 1.0 / theta.sin();
        (((1.0 - t) * theta).sin() * inv, (t * theta).sin() * inv)
    };
    let q = Vec4::from(a) * ca + Vec4::from(b) * cb;
    Quat::from_vec4(q.normalize_or(Vec4::from(a)))
}

/// `θ` and the unit `c ⊥ a` of [`QuadKey`] for the keys `a`, `b` (shorter arc), in `f64`.
pub(super) fn slerp_plane(a: Quat, b: Quat) -> ([f32; 4], f32) {
    let a = a.to_array().map(f64::from);
    let mut b = b.to_array().map(f64::from);
    let mut d: f64 = (0..4).map(|i| a[i] * b[i]).sum();
    if d < 0.0 {
        d = -d;
        b = b.map(|x| -x);
    }
    let c: Vec<f64> = (0..4).map(|i| b[i] - a[i] * d).collect();
    let len = c.iter().map(|x| x * x).sum::<f64>().sqrt();
    if len.is_nan() || len <= 0.0 || len.is_infinite() {
        return ([0.0; 4], 0.0);
    }
    let theta = len.atan2(d);
    ([0, 1, 2, 3].map(|i| (c[i] / len) as f32), theta as f32)
}

/// Samples the four lanes of a [`RotationQuad`] at fraction `u` of the interval starting at
/// `key`: `normalize(a cos(uθ) + c sin(uθ))`, exactly `a` when `u = 0`.
#[inline(always)]
pub(super) fn slerp_quad(key: &QuadKey, u: f32) -> [Quat; 4] {
    use glam::Mat4;
    let [ax, ay, az, aw] = key.a;
    if u == 0.0 {
        let r = Mat4::from_cols(ax, ay, az, aw).transpose();
        return [r.x_axis, r.y_axis, r.z_axis, r.w_axis].map(Quat::from_vec4);
    }
    let [cx, cy, cz, cw] = key.c;
    let phi = key.theta * u; // in [0, θ] ⊂ [0, π/2]
    let p2 = phi * phi;
    let (sin, cos) = if key.small {
        // θ ≤ 0.25 in all lanes (typical for neighbouring keys): Taylor to φ⁵ / φ⁶,
        // truncation error < 1.3e-8 / 4e-10.
        (
            phi * (Vec4::ONE + p2 * (-1.0 / 6.0 + p2 * (1.0 / 120.0 + p2 * (-1.0 / 5040.0)))),
            Vec4::ONE
                + p2 * (-0.5 + p2 * (1.0 / 24.0 + p2 * (-1.0 / 720.0 + p2 * (1.0 / 40_320.0)))),
        )
    } else {
        // Taylor to φ¹¹ / φ¹²: truncation error < 6e-8 / 7e-9 on [0, π/2].
        (
            phi * (Vec4::ONE
                + p2 * (-1.0 / 6.0
                    + p2 * (1.0 / 120.0
                        + p2 * (-1.0 / 5040.0
                            + p2 * (1.0 / 362_880.0 + p2 * (-1.0 / 39_916_800.0)))))),
            Vec4::ONE
                + p2 * (-0.5
                    + p2 * (1.0 / 24.0
                        + p2 * (-1.0 / 720.0
                            + p2 * (1.0 / 40_320.0
                                + p2 * (-1.0 / 3_628_800.0 + p2 * (1.0 / 479_001_600.0)))))),
        )
    };
    // a and c are orthonormal (c to f32 rounding, a normalized at load), so
    // |a cos + c sin| = 1 within ~2e-7: the result is already normalized; dividing by its
    // length would only add a long sqrt/div dependency chain for a sub-ulp-scale change.
    let r = Mat4::from_cols(
        ax * cos + cx * sin,
        ay * cos + cy * sin,
        az * cos + cz * sin,
        aw * cos + cw * sin,
    )
    .transpose();
    [r.x_axis, r.y_axis, r.z_axis, r.w_axis].map(Quat::from_vec4)
}

const EBERLY_MU: f32 = 1.154;
const EBERLY_U: [f32; 6] = [
    1.0 / 3.0,
    1.0 / 10.0,
    1.0 / 21.0,
    1.0 / 36.0,
    1.0 / 55.0,
    EBERLY_MU / 78.0,
];
const EBERLY_V: [f32; 6] = [
    1.0 / 3.0,
    2.0 / 5.0,
    3.0 / 7.0,
    4.0 / 9.0,
    5.0 / 11.0,
    EBERLY_MU * 6.0 / 13.0,
];

/// `(sin((1-t)θ)/sin θ, sin(tθ)/sin θ)` for `cos θ = x`, by Eberly's polynomial
/// `c(t) = t · (1 + b₁(1 + b₂(1 + …)))`, `bᵢ = (uᵢ t² − vᵢ)(x − 1)`, `uᵢ = 1/(i(2i+1))`,
/// `vᵢ = i/(2i+1)`, the last term scaled by μ (fitted for 6 terms on `x ∈ [0.7, 1]`).
#[inline(always)]
pub(super) fn eberly_weights(x: f32, t: f32) -> (f32, f32) {
    const U: [f32; 6] = EBERLY_U;
    const V: [f32; 6] = EBERLY_V;
    let d = 1.0 - t;
    // Two lanes at once: x = weight of b (parameter t), y = weight of a (parameter 1 - t).
    let p = Vec4::new(t, d, 0.0, 0.0);
    let sq = p * p;
    let xm1 = Vec4::splat(x - 1.0);
    let mut acc = Vec4::ONE;
    let mut i = 6;
    while i > 0 {
        i -= 1;
        acc = Vec4::ONE + (sq * U[i] - Vec4::splat(V[i])) * xm1 * acc;
    }
    let c = p * acc;
    (c.y, c.x)
}
