//! The skinning loop for x86-64 CPUs with AVX2 and FMA (x86-64-v3), picked at run time by
//! `kernel::run_range`.
//!
//! Blending is done two matrix columns at a time in 256-bit registers (8 fused multiply-adds
//! for four influences), transforms in 128-bit columns with FMA, and normals/tangents are
//! normalized in registers with `rsqrt` refined by one Newton–Raphson step (relative error
//! about 1e-7, far inside the 1e-3 the oracle asks of normals), so the divider never limits.
//!
//! Safe Rust throughout: the `pulp` crate detects the CPU features once and hands out a
//! token ([`V3`]) whose methods are the intrinsics, callable only when the features exist;
//! memory goes through slices and `bytemuck` casts.

use core::arch::x86_64::{__m128, __m256};

use glam::Mat4;
use pulp::x86::V3;

use crate::block::{morph_block, Dst, Src, BLOCK};
use crate::Influence4;

/// Runs the AVX2+FMA loop if this CPU has it; `false` (nothing done) otherwise.
pub(crate) fn try_run_range(src: &Src<'_>, start: usize, dst: &mut Dst<'_>) -> bool {
    let Some(simd) = V3::try_new() else {
        return false;
    };
    simd.vectorize(Run {
        simd,
        src,
        start,
        dst,
    });
    true
}

struct Run<'a, 'b, 'c, 'd> {
    simd: V3,
    src: &'a Src<'b>,
    start: usize,
    dst: &'c mut Dst<'d>,
}

impl pulp::NullaryFnOnce for Run<'_, '_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let n = !self.dst.normals.is_empty();
        let t = !self.dst.tangents.is_empty();
        let (s, src, start, dst) = (self.simd, self.src, self.start, self.dst);
        match (n, t) {
            (false, false) => range::<false, false>(s, src, start, dst),
            (true, false) => range::<true, false>(s, src, start, dst),
            (false, true) => range::<false, true>(s, src, start, dst),
            (true, true) => range::<true, true>(s, src, start, dst),
        }
    }
}

#[inline(always)]
fn range<const N: bool, const T: bool>(s: V3, src: &Src<'_>, start: usize, dst: &mut Dst<'_>) {
    let len = dst.len();
    let mut pb = [[0f32; 3]; BLOCK];
    let mut nb = [[0f32; 3]; BLOCK];
    let mut tb = [[0f32; 4]; BLOCK];
    let mut off = 0;
    while off < len {
        let l = BLOCK.min(len - off);
        let v0 = start + off;
        #[allow(clippy::type_complexity)]
        let (p, n, t): (&[[f32; 3]], &[[f32; 3]], &[[f32; 4]]) = match src.morph {
            Some((targets, weights)) => {
                morph_block::<true, N, T>(src, targets, weights, v0, l, &mut pb, &mut nb, &mut tb);
                (&pb[..l], &nb[..l], &tb[..l])
            }
            None => (
                &src.positions[v0..v0 + l],
                if N { &src.normals[v0..v0 + l] } else { &[] },
                if T { &src.tangents[v0..v0 + l] } else { &[] },
            ),
        };
        let po = &mut dst.positions[off..off + l];
        let no: &mut [[f32; 3]] = if N {
            &mut dst.normals[off..off + l]
        } else {
            &mut []
        };
        let to: &mut [[f32; 4]] = if T {
            &mut dst.tangents[off..off + l]
        } else {
            &mut []
        };
        let g = src.groups;
        if src.mats.is_empty() {
            unskinned::<N, T>(s, p, n, t, po, no, to);
        } else if g == 1 {
            let inf = &src.influences[v0..v0 + l];
            skin_block::<true, N, T>(s, src.mats, inf, 1, p, n, t, po, no, to);
        } else {
            let inf = &src.influences[v0 * g..(v0 + l) * g];
            skin_block::<false, N, T>(s, src.mats, inf, g, p, n, t, po, no, to);
        }
        off += l;
    }
}

/// Σ w_i · M_i over four influences added to `acc`, as two halves: columns (x, y), (z, w).
#[inline(always)]
fn blend4(s: V3, mats: &[Mat4], a: &Influence4, acc: [__m256; 2]) -> [__m256; 2] {
    let [mut lo, mut hi] = acc;
    for k in 0..4 {
        let m: [__m256; 2] = bytemuck::cast(mats[usize::from(a.joints[k])]);
        let w = s.avx._mm256_set1_ps(a.weights[k]);
        lo = s.fma._mm256_fmadd_ps(m[0], w, lo);
        hi = s.fma._mm256_fmadd_ps(m[1], w, hi);
    }
    [lo, hi]
}

/// The four 128-bit columns of a blended matrix.
#[inline(always)]
fn columns(s: V3, m: [__m256; 2]) -> [__m128; 4] {
    [
        s.avx._mm256_castps256_ps128(m[0]),
        s.avx._mm256_extractf128_ps::<1>(m[0]),
        s.avx._mm256_castps256_ps128(m[1]),
        s.avx._mm256_extractf128_ps::<1>(m[1]),
    ]
}

/// `c0·x + c1·y + c2·z + c3` (lane w unused: no divide by w, as in the spec's formula).
#[inline(always)]
fn point(s: V3, c: &[__m128; 4], p: [f32; 3]) -> __m128 {
    let o = s.fma._mm_fmadd_ps(c[2], s.sse._mm_set1_ps(p[2]), c[3]);
    let o = s.fma._mm_fmadd_ps(c[1], s.sse._mm_set1_ps(p[1]), o);
    s.fma._mm_fmadd_ps(c[0], s.sse._mm_set1_ps(p[0]), o)
}

/// Upper 3×3 times `v`.
#[inline(always)]
fn vector(s: V3, c: &[__m128; 4], v: [f32; 3]) -> __m128 {
    let o = s.sse._mm_mul_ps(c[2], s.sse._mm_set1_ps(v[2]));
    let o = s.fma._mm_fmadd_ps(c[1], s.sse._mm_set1_ps(v[1]), o);
    s.fma._mm_fmadd_ps(c[0], s.sse._mm_set1_ps(v[0]), o)
}

/// xyz / |xyz| (zero stays zero); lane w garbage.
#[inline(always)]
fn normalize(s: V3, v: __m128) -> __m128 {
    let d = s.sse4_1._mm_dp_ps::<0x7F>(v, v);
    let r = s.sse._mm_rsqrt_ps(d);
    // One Newton–Raphson step: r' = r · (1.5 − 0.5 · d · r²).
    let half_d = s.sse._mm_mul_ps(d, s.sse._mm_set1_ps(0.5));
    let r = s.sse._mm_mul_ps(
        r,
        s.fma
            ._mm_fnmadd_ps(s.sse._mm_mul_ps(half_d, r), r, s.sse._mm_set1_ps(1.5)),
    );
    let nonzero = s.sse._mm_cmpgt_ps(d, s.sse._mm_setzero_ps());
    s.sse._mm_and_ps(s.sse._mm_mul_ps(v, r), nonzero)
}

/// Normalizes two vectors at once (normal and tangent): both squared lengths in one
/// register, one `rsqrt` and Newton–Raphson step for both.
#[inline(always)]
fn normalize2(s: V3, a: __m128, b: __m128) -> (__m128, __m128) {
    let aa = s.sse._mm_mul_ps(a, a);
    let bb = s.sse._mm_mul_ps(b, b);
    // lo = (a0, b0, a1, b1), hi = (a2, b2, ·, ·): lanes 0 and 1 of lo + lo.zw + hi are
    // |a|² and |b|² (the w lanes never enter).
    let lo = s.sse._mm_unpacklo_ps(aa, bb);
    let hi = s.sse._mm_unpackhi_ps(aa, bb);
    let d = s
        .sse
        ._mm_add_ps(s.sse._mm_add_ps(lo, s.sse._mm_movehl_ps(lo, lo)), hi);
    let r = s.sse._mm_rsqrt_ps(d);
    let half_d = s.sse._mm_mul_ps(d, s.sse._mm_set1_ps(0.5));
    let r = s.sse._mm_mul_ps(
        r,
        s.fma
            ._mm_fnmadd_ps(s.sse._mm_mul_ps(half_d, r), r, s.sse._mm_set1_ps(1.5)),
    );
    let r = s
        .sse
        ._mm_and_ps(r, s.sse._mm_cmpgt_ps(d, s.sse._mm_setzero_ps()));
    let ra = s.sse._mm_shuffle_ps::<0b00_00_00_00>(r, r);
    let rb = s.sse._mm_shuffle_ps::<0b01_01_01_01>(r, r);
    (s.sse._mm_mul_ps(a, ra), s.sse._mm_mul_ps(b, rb))
}

/// Stores xyz as element `v` of a packed `[f32; 3]` stream: one 16-byte store whose fourth
/// lane spills into element `v + 1` (written next), except for the last element.
#[inline(always)]
fn store3(out: &mut [f32], v: usize, o: __m128) {
    let o: [f32; 4] = bytemuck::cast(o);
    match out.get_mut(3 * v..3 * v + 4) {
        Some(dst) => dst.copy_from_slice(&o),
        None => out[3 * v..3 * v + 3].copy_from_slice(&o[..3]),
    }
}

/// Tangent xyz with the input's w.
#[inline(always)]
fn with_w(s: V3, o: __m128, w: f32) -> [f32; 4] {
    bytemuck::cast(s.sse4_1._mm_blend_ps::<0b1000>(o, s.sse._mm_set1_ps(w)))
}

#[inline(always)]
fn load3(s: V3, x: [f32; 3]) -> __m128 {
    s.sse._mm_setr_ps(x[0], x[1], x[2], 0.0)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn skin_block<const G1: bool, const N: bool, const T: bool>(
    s: V3,
    mats: &[Mat4],
    inf: &[Influence4],
    groups: usize,
    p: &[[f32; 3]],
    n: &[[f32; 3]],
    t: &[[f32; 4]],
    po: &mut [[f32; 3]],
    no: &mut [[f32; 3]],
    to: &mut [[f32; 4]],
) {
    let l = po.len();
    let p = &p[..l];
    let n = if N { &n[..l] } else { n };
    let t = if T { &t[..l] } else { t };
    let po: &mut [f32] = bytemuck::cast_slice_mut(po);
    let no: &mut [f32] = bytemuck::cast_slice_mut(if N { &mut no[..l] } else { no });
    let to = if T { &mut to[..l] } else { to };
    let inf = &inf[..l * groups];
    let zero = [s.avx._mm256_setzero_ps(); 2];
    for v in 0..l {
        let m = if G1 {
            blend4(s, mats, &inf[v], zero)
        } else {
            let mut m = zero;
            for a in &inf[v * groups..(v + 1) * groups] {
                m = blend4(s, mats, a, m);
            }
            m
        };
        let c = columns(s, m);
        store3(po, v, point(s, &c, p[v]));
        if N && T {
            let tv = t[v];
            let (nn, tt) = normalize2(s, vector(s, &c, n[v]), vector(s, &c, [tv[0], tv[1], tv[2]]));
            store3(no, v, nn);
            to[v] = with_w(s, tt, tv[3]);
        } else if N {
            store3(no, v, normalize(s, vector(s, &c, n[v])));
        } else if T {
            let tv = t[v];
            to[v] = with_w(s, normalize(s, vector(s, &c, [tv[0], tv[1], tv[2]])), tv[3]);
        }
    }
}

/// Morph-only meshes: copy positions, normalize normals and tangents.
#[inline(always)]
fn unskinned<const N: bool, const T: bool>(
    s: V3,
    p: &[[f32; 3]],
    n: &[[f32; 3]],
    t: &[[f32; 4]],
    po: &mut [[f32; 3]],
    no: &mut [[f32; 3]],
    to: &mut [[f32; 4]],
) {
    po.copy_from_slice(p);
    if N {
        let no: &mut [f32] = bytemuck::cast_slice_mut(no);
        for (v, x) in n.iter().enumerate() {
            store3(no, v, normalize(s, load3(s, *x)));
        }
    }
    if T {
        for (o, x) in to.iter_mut().zip(t) {
            *o = with_w(s, normalize(s, load3(s, [x[0], x[1], x[2]])), x[3]);
        }
    }
}
