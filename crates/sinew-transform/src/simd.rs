//! The two operations of the hot loops — `T · R · S` of four transforms and the parent
//! product — behind one trait, so that each loop is written once and compiled twice: for any
//! CPU ([`Portable`], glam's SSE2 or scalar code) and, on x86-64 CPUs with AVX2
//! (x86-64-v3, detected at run time by `pulp`), with 256-bit registers.
//!
//! Both give the same bits: the AVX2 product performs, lane by lane, exactly the
//! multiplications and additions of glam's `Mat4::mul_mat4`, in the same order, and nothing
//! is fused into a multiply-add (Rust never contracts `a * b + c`). (Only which NaN comes
//! out of a NaN input is unspecified, as everywhere in Rust.)

use glam::Mat4;
use sinew_scene::Transform;

use crate::job::{trs_x4, NO_PARENT};

/// The arithmetic of the propagation loops.
pub(crate) trait Math: Copy {
    /// `globals[p] · local` (glTF 2.0 §3.5.3: a node's global matrix is its parent's times
    /// its local one), or `local` when `p` is [`NO_PARENT`].
    #[inline(always)]
    fn compose(self, globals: &[Mat4], p: u32, local: &Mat4) -> Mat4 {
        if p == NO_PARENT {
            *local
        } else {
            self.product(&globals[p as usize], local)
        }
    }

    /// `parent · local`, glam's `Mat4::mul_mat4`, bit for bit.
    fn product(self, parent: &Mat4, local: &Mat4) -> Mat4;

    /// Asks for the cache line holding `*p` in L2, for a store soon; never reads or writes
    /// through `p` (a hint: any address is fine). A no-op where there is no safe way to say it.
    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        let _ = p;
    }

    /// `T · R · S` of four transforms, bit for bit `Mat4::from_scale_rotation_translation`.
    #[inline(always)]
    fn trs_x4(self, t: [&Transform; 4]) -> [Mat4; 4] {
        trs_x4(t)
    }

    /// `T · R · S` of eight transforms into `out`, the same bits as
    /// [`trs_x4`](Self::trs_x4). Written in place rather than returned: returned, the eight
    /// matrices went through a copy on the stack when the crate was built as one codegen unit
    /// (BENCHMARKS.md, session 5).
    #[inline(always)]
    fn trs_x8(self, t: [&Transform; 8], out: &mut [Mat4; 8]) {
        let [a, b] = [
            self.trs_x4([t[0], t[1], t[2], t[3]]),
            self.trs_x4([t[4], t[5], t[6], t[7]]),
        ];
        *out = [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]];
    }
}

/// glam's own arithmetic: SSE2 on x86-64, NEON or scalar elsewhere.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Math for Portable {
    #[inline(always)]
    fn product(self, parent: &Mat4, local: &Mat4) -> Mat4 {
        parent.mul_mat4(local)
    }
}

#[cfg(target_arch = "x86_64")]
impl Math for pulp::x86::V3 {
    #[inline(always)]
    fn product(self, parent: &Mat4, local: &Mat4) -> Mat4 {
        mul_mat4_avx(self, parent, local)
    }

    #[inline(always)]
    fn trs_x8(self, t: [&Transform; 8], out: &mut [Mat4; 8]) {
        trs_x8_avx(self, t, out)
    }

    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        // To L2 only (T1): a line brought into L1 early would evict the block's buffer.
        self.sse
            ._mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T1 }>(p as *const i8);
    }
}

/// `T · R · S` of eight transforms with one 256-bit lane each: the lane-wise operations of
/// [`trs_x4`] (which are glam's scalar ones), so the same bits. No closures (see
/// [`mul_mat4_avx`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn trs_x8_avx(s: pulp::x86::V3, t: [&Transform; 8], out: &mut [Mat4; 8]) {
    use core::arch::x86_64::__m256;
    let avx = s.avx;
    // The rotations, one lane per transform. Loops, not `array::map`: a closure would be
    // compiled without AVX2.
    let mut rotations = [glam::Vec4::ZERO; 8];
    for (rotation, t) in rotations.iter_mut().zip(&t) {
        *rotation = t.rotation.into();
    }
    let [x, y, z, w] = lanes(s, rotations);
    // The scales likewise, transforms i and i + 4 in one register, put together from loads
    // and blends: a `Vec3` made into a vector costs the compiler two shuffles, and the frame
    // follows its instruction count (BENCHMARKS.md, session 4). Lanes 3 and 7 (a zero and
    // whatever) only reach the fourth transposed register, which is not used.
    let mut pairs = [avx._mm256_setzero_ps(); 4];
    for (i, pair) in pairs.iter_mut().enumerate() {
        let low =
            avx._mm256_castps128_ps256(s.sse2._mm_castpd_ps(s.sse2._mm_set_sd(xy(&t[i].scale))));
        let low = avx._mm256_blend_ps::<0b0000_0100>(low, avx._mm256_broadcast_ss(&t[i].scale.z));
        *pair = with_high_vec3(s, low, &t[i + 4].scale);
    }
    let [sx, sy, sz, _] = transpose_halves(s, pairs);

    let (x2, y2, z2) = (
        avx._mm256_add_ps(x, x),
        avx._mm256_add_ps(y, y),
        avx._mm256_add_ps(z, z),
    );
    let (xx, xy, xz) = (
        avx._mm256_mul_ps(x, x2),
        avx._mm256_mul_ps(x, y2),
        avx._mm256_mul_ps(x, z2),
    );
    let (yy, yz, zz) = (
        avx._mm256_mul_ps(y, y2),
        avx._mm256_mul_ps(y, z2),
        avx._mm256_mul_ps(z, z2),
    );
    let (wx, wy, wz) = (
        avx._mm256_mul_ps(w, x2),
        avx._mm256_mul_ps(w, y2),
        avx._mm256_mul_ps(w, z2),
    );
    let one = avx._mm256_set1_ps(1.0);
    let zero = avx._mm256_setzero_ps();
    // Rows 0..4 of rotation·scale column c, across the eight transforms (glam's
    // `quat_to_axes`, each axis times its scale; row 3 is `0 · scale`, which keeps the sign
    // of a negative scale on the zero).
    let c0 = [
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(yy, zz)), sx),
        avx._mm256_mul_ps(avx._mm256_add_ps(xy, wz), sx),
        avx._mm256_mul_ps(avx._mm256_sub_ps(xz, wy), sx),
        avx._mm256_mul_ps(zero, sx),
    ];
    let c1 = [
        avx._mm256_mul_ps(avx._mm256_sub_ps(xy, wz), sy),
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(xx, zz)), sy),
        avx._mm256_mul_ps(avx._mm256_add_ps(yz, wx), sy),
        avx._mm256_mul_ps(zero, sy),
    ];
    let c2 = [
        avx._mm256_mul_ps(avx._mm256_add_ps(xz, wy), sz),
        avx._mm256_mul_ps(avx._mm256_sub_ps(yz, wx), sz),
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(xx, yy)), sz),
        avx._mm256_mul_ps(zero, sz),
    ];
    // Back to one column per transform: `k0[i]` holds column 0 of transforms i (low half)
    // and i + 4 (high half).
    let (k0, k1, k2) = (
        transpose_halves(s, c0),
        transpose_halves(s, c1),
        transpose_halves(s, c2),
    );
    // Column 3 is the translation with w = 1, blended in like the scales (the halves of
    // `k2[i]` swapped for transform i + 4).
    let one = avx._mm256_set1_ps(1.0);
    for i in 0..4 {
        let (column2, swapped) = (k2[i], avx._mm256_permute2f128_ps::<0x01>(k2[i], k2[i]));
        let first: [__m256; 2] = [
            avx._mm256_permute2f128_ps::<0x20>(k0[i], k1[i]),
            avx._mm256_blend_ps::<0b1000_0000>(with_high_vec3(s, column2, &t[i].translation), one),
        ];
        let second: [__m256; 2] = [
            avx._mm256_permute2f128_ps::<0x31>(k0[i], k1[i]),
            avx._mm256_blend_ps::<0b1000_0000>(
                with_high_vec3(s, swapped, &t[i + 4].translation),
                one,
            ),
        ];
        out[i] = bytemuck::cast(first);
        out[i + 4] = bytemuck::cast(second);
    }
}

/// `v.x` and `v.y` as one `f64`, which loads as one 8-byte move.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn xy(v: &glam::Vec3) -> f64 {
    f64::from_bits(bytemuck::cast([v.x, v.y]))
}

/// `into` with `v` in lanes 4, 5 and 6: broadcast loads and blends, which run on more ports
/// than the shuffles of inserting a `Vec3`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn with_high_vec3(
    s: pulp::x86::V3,
    into: core::arch::x86_64::__m256,
    v: &glam::Vec3,
) -> core::arch::x86_64::__m256 {
    let avx = s.avx;
    let both = avx._mm256_castpd_ps(avx._mm256_broadcast_sd(&xy(v)));
    let into = avx._mm256_blend_ps::<0b0011_0000>(into, both);
    avx._mm256_blend_ps::<0b0100_0000>(into, avx._mm256_broadcast_ss(&v.z))
}

/// Eight `Vec4`s transposed into four registers: lane `j` of register `c` is component `c`
/// of vector `j` (vectors `i` and `i + 4` share a register, then a 4×4 transpose in each half).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn lanes(s: pulp::x86::V3, v: [glam::Vec4; 8]) -> [core::arch::x86_64::__m256; 4] {
    use core::arch::x86_64::__m128;
    let avx = s.avx;
    let mut pairs = [avx._mm256_setzero_ps(); 4];
    for (i, pair) in pairs.iter_mut().enumerate() {
        let (low, high): (__m128, __m128) = (bytemuck::cast(v[i]), bytemuck::cast(v[i + 4]));
        *pair = avx._mm256_insertf128_ps::<1>(avx._mm256_castps128_ps256(low), high);
    }
    transpose_halves(s, pairs)
}

/// A 4×4 transpose in each 128-bit half of four registers.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn transpose_halves(
    s: pulp::x86::V3,
    r: [core::arch::x86_64::__m256; 4],
) -> [core::arch::x86_64::__m256; 4] {
    let avx = s.avx;
    let (u0, u1) = (
        avx._mm256_unpacklo_ps(r[0], r[1]),
        avx._mm256_unpacklo_ps(r[2], r[3]),
    );
    let (u2, u3) = (
        avx._mm256_unpackhi_ps(r[0], r[1]),
        avx._mm256_unpackhi_ps(r[2], r[3]),
    );
    [
        avx._mm256_shuffle_ps::<0x44>(u0, u1),
        avx._mm256_shuffle_ps::<0xEE>(u0, u1),
        avx._mm256_shuffle_ps::<0x44>(u2, u3),
        avx._mm256_shuffle_ps::<0xEE>(u2, u3),
    ]
}

/// `parent · local` two columns at a time: each parent column broadcast to both halves of a
/// 256-bit register, each element of two local columns spread across its half, then
/// `((p0·x + p1·y) + p2·z) + p3·w` per result column, as glam's `Mat4::mul_vec4` computes it.
///
/// No closures here or in the loops that call it: a closure is a function of its own,
/// compiled without the caller's target features, so the intrinsics would not inline.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mul_mat4_avx(s: pulp::x86::V3, parent: &Mat4, local: &Mat4) -> Mat4 {
    use core::arch::x86_64::{__m128, __m256};
    let p: &[__m128; 4] = bytemuck::cast_ref(parent);
    let l: [__m256; 2] = bytemuck::cast(*local);
    let avx = s.avx;
    let p = [
        avx._mm256_broadcast_ps(&p[0]),
        avx._mm256_broadcast_ps(&p[1]),
        avx._mm256_broadcast_ps(&p[2]),
        avx._mm256_broadcast_ps(&p[3]),
    ];
    bytemuck::cast([two_columns(s, &p, l[0]), two_columns(s, &p, l[1])])
}

/// Two result columns of [`mul_mat4_avx`]: `v` holds two local columns.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn two_columns(
    s: pulp::x86::V3,
    p: &[core::arch::x86_64::__m256; 4],
    v: core::arch::x86_64::__m256,
) -> core::arch::x86_64::__m256 {
    let avx = s.avx;
    let x = avx._mm256_mul_ps(p[0], avx._mm256_permute_ps::<0b00_00_00_00>(v));
    let y = avx._mm256_mul_ps(p[1], avx._mm256_permute_ps::<0b01_01_01_01>(v));
    let z = avx._mm256_mul_ps(p[2], avx._mm256_permute_ps::<0b10_10_10_10>(v));
    let w = avx._mm256_mul_ps(p[3], avx._mm256_permute_ps::<0b11_11_11_11>(v));
    avx._mm256_add_ps(avx._mm256_add_ps(avx._mm256_add_ps(x, y), z), w)
}

/// A loop to run with the best [`Math`] this CPU has.
pub(crate) trait WithMath {
    /// What the loop returns.
    type Output;
    /// Runs the loop with `math`.
    fn run<M: Math>(self, math: M) -> Self::Output;
}

/// Runs `f` with AVX2 arithmetic (compiled for x86-64-v3) where the CPU has it, else with
/// [`Portable`].
#[inline]
pub(crate) fn dispatch<F: WithMath>(f: F) -> F::Output {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        struct Call<F>(pulp::x86::V3, F);
        impl<F: WithMath> pulp::NullaryFnOnce for Call<F> {
            type Output = F::Output;
            #[inline(always)]
            fn call(self) -> F::Output {
                self.1.run(self.0)
            }
        }
        return simd.vectorize(Call(simd, f));
    }
    f.run(Portable)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    /// Bits of a matrix, every NaN the same: which NaN a product yields is unspecified
    /// (Rust's float semantics; the compiler may commute operands), only that it is NaN.
    fn bits(m: Mat4) -> [u32; 16] {
        m.to_cols_array().map(|x| {
            if x.is_nan() {
                f32::NAN.to_bits()
            } else {
                x.to_bits()
            }
        })
    }

    /// The eight-lane `T · R · S` and glam's agree bit for bit, negative scales and signed
    /// zeros included.
    #[test]
    fn trs_x8_is_bit_identical_to_glam() {
        let mut k = 0u32;
        let mut next = || {
            k = k.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (k >> 8) as f32 / (1u32 << 24) as f32 * 4.0 - 2.0
        };
        for round in 0..500 {
            let t: Vec<Transform> = (0..8)
                .map(|i| {
                    let mut t = Transform {
                        translation: Vec3::new(next(), next(), next()),
                        rotation: Quat::from_xyzw(next(), next(), next(), next()).normalize(),
                        scale: Vec3::new(next(), next(), next()),
                    };
                    if (round + i) % 5 == 0 {
                        t.rotation = Quat::IDENTITY;
                        t.scale = Vec3::new(-0.0, 1.0, -2.0);
                    }
                    t
                })
                .collect();
            let expected: [Mat4; 8] = std::array::from_fn(|i| t[i].compute_matrix());
            let expected = expected.map(bits);
            let refs: [&Transform; 8] = std::array::from_fn(|i| &t[i]);
            let mut got = [Mat4::NAN; 8];
            Portable.trs_x8(refs, &mut got);
            assert_eq!(got.map(bits), expected);
            #[cfg(target_arch = "x86_64")]
            if let Some(simd) = pulp::x86::V3::try_new() {
                let mut got = [Mat4::NAN; 8];
                simd.trs_x8(refs, &mut got);
                assert_eq!(got.map(bits), expected, "{t:?}");
            }
        }
    }

    /// The AVX2 product and glam's agree bit for bit, signed zeros, infinities and
    /// subnormals included (and NaN where glam gives NaN).
    #[test]
    fn avx_product_is_bit_identical_to_glam() {
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            let mut state = 0x9e37_79b9u32;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                state
            };
            let specials = [0.0, -0.0, 1.0, -1.0, f32::INFINITY, f32::NAN, 1e-40, 3.0e38];
            for round in 0..2000 {
                let mut value = || {
                    let r = next();
                    if round % 4 == 0 && r % 5 == 0 {
                        specials[(r >> 8) as usize % specials.len()]
                    } else {
                        (r as f32 / u32::MAX as f32 - 0.5) * 8.0
                    }
                };
                let a = Mat4::from_cols_array(&std::array::from_fn(|_| value()));
                let b = Mat4::from_cols_array(&std::array::from_fn(|_| value()));
                let expected = bits(a.mul_mat4(&b));
                let got = bits(mul_mat4_avx(simd, &a, &b));
                assert_eq!(got, expected, "{a:?} · {b:?}");
                let globals = [a];
                let got = bits(simd.compose(&globals, 0, &b));
                assert_eq!(got, expected);
            }
            let t = Transform {
                translation: Vec3::new(1.0, -2.0, 0.5),
                rotation: Quat::from_rotation_y(0.3),
                scale: Vec3::new(-1.0, 2.0, 1.0),
            };
            let local = t.compute_matrix();
            assert_eq!(simd.compose(&[], NO_PARENT, &local), local);
            assert_eq!(Portable.compose(&[], NO_PARENT, &local), local);
        }
    }
}
