//! The two operations of the hot loops — `T · R · S` of four transforms and the parent
//! product — behind one trait, so that each loop is written once and compiled twice: for any
//! CPU ([`Portable`], glam's SSE2 or scalar code) and, on x86-64 CPUs with AVX2
//! (x86-64-v3, detected at run time by `pulp`), with 256-bit registers. Both work on
//! [`Affine3x4`]s, the three rows of a matrix that are not `(0, 0, 0, 1)`.
//!
//! Both give the same bits: the AVX2 product performs, lane by lane, exactly the
//! multiplications and additions of [`Affine3x4::mul_affine`] (which are glam's
//! `Mat4::mul_mat4`'s), in the same order, and nothing is fused into a multiply-add (Rust
//! never contracts `a * b + c`). (Only which NaN comes out of a NaN input is unspecified, as
//! everywhere in Rust.)

use glam::{Mat4, Vec4};
use sinew_scene::{Affine3x4, Transform};

/// The parent index of a root node.
pub const NO_PARENT: u32 = u32::MAX;

/// `T · R · S` of four transforms with one SIMD lane per transform (structure of arrays, as
/// ozz-animation does), bit-identical to the rows of `Mat4::from_scale_rotation_translation`
/// of each: every lane performs exactly glam's scalar operations, in the same order
/// (quaternion to rotation matrix as in glam's `quat_to_axes`, then each axis times its
/// scale).
#[inline(always)]
pub(crate) fn trs_x4(t: [&Transform; 4]) -> [Affine3x4; 4] {
    // Transposing four quaternions gives x, y, z, w across the four transforms.
    let q = Mat4::from_cols(
        Vec4::from(t[0].rotation),
        Vec4::from(t[1].rotation),
        Vec4::from(t[2].rotation),
        Vec4::from(t[3].rotation),
    )
    .transpose();
    let (x, y, z, w) = (q.x_axis, q.y_axis, q.z_axis, q.w_axis);
    let (x2, y2, z2) = (x + x, y + y, z + z);
    let (xx, xy, xz) = (x * x2, x * y2, x * z2);
    let (yy, yz, zz) = (y * y2, y * z2, z * z2);
    let (wx, wy, wz) = (w * x2, w * y2, w * z2);
    let one = Vec4::ONE;
    // Component `axis` of four vectors, one transform per lane.
    let across = |v: [&glam::Vec3; 4], axis: usize| {
        Vec4::new(v[0][axis], v[1][axis], v[2][axis], v[3][axis])
    };
    let scales = [&t[0].scale, &t[1].scale, &t[2].scale, &t[3].scale];
    let (sx, sy, sz) = (across(scales, 0), across(scales, 1), across(scales, 2));
    let translations = [
        &t[0].translation,
        &t[1].translation,
        &t[2].translation,
        &t[3].translation,
    ];
    let translation = |axis: usize| across(translations, axis);
    // Row r of the matrix across the four transforms (the entries of rotation·scale column
    // j are glam's `quat_to_axes` axis j times scale j), transposed to one row per transform.
    let row0 = Mat4::from_cols(
        (one - (yy + zz)) * sx,
        (xy - wz) * sy,
        (xz + wy) * sz,
        translation(0),
    )
    .transpose();
    let row1 = Mat4::from_cols(
        (xy + wz) * sx,
        (one - (xx + zz)) * sy,
        (yz - wx) * sz,
        translation(1),
    )
    .transpose();
    let row2 = Mat4::from_cols(
        (xz - wy) * sx,
        (yz + wx) * sy,
        (one - (xx + yy)) * sz,
        translation(2),
    )
    .transpose();
    [
        [row0.x_axis, row1.x_axis, row2.x_axis],
        [row0.y_axis, row1.y_axis, row2.y_axis],
        [row0.z_axis, row1.z_axis, row2.z_axis],
        [row0.w_axis, row1.w_axis, row2.w_axis],
    ]
    .map(|rows| Affine3x4 { rows })
}

/// The arithmetic of the propagation loops.
pub(crate) trait Math: Copy {
    /// `globals[i] = globals[p] · local` (glTF 2.0 §3.5.3: a node's global matrix is its
    /// parent's times its local one; `p < i`), or `local` when `p` is [`NO_PARENT`]; returns
    /// the matrix too. The product goes through [`store`](Self::store) on its own branch, so
    /// that its rows reach the store as they are computed (through the `if`, the compiler
    /// would merge the two results into three 16-byte values and store those).
    #[inline(always)]
    fn compose_into(
        self,
        globals: &mut [Affine3x4],
        i: usize,
        p: u32,
        local: &Affine3x4,
    ) -> Affine3x4 {
        if p == NO_PARENT {
            globals[i] = *local;
            *local
        } else {
            let global = self.product(&globals[p as usize], local);
            self.store(&mut globals[i], &global);
            global
        }
    }

    /// `parent · local`, [`Affine3x4::mul_affine`] bit for bit.
    fn product(self, parent: &Affine3x4, local: &Affine3x4) -> Affine3x4;

    /// `*to = value`, for a matrix that a later [`product`](Self::product) may read as a
    /// parent soon after.
    #[inline(always)]
    fn store(self, to: &mut Affine3x4, value: &Affine3x4) {
        *to = *value;
    }

    /// Asks for the cache line holding `*p` in L2, for a store soon; never reads or writes
    /// through `p` (a hint: any address is fine). A no-op where there is no safe way to say it.
    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        let _ = p;
    }

    /// `T · R · S` of four transforms, bit for bit the rows of
    /// `Mat4::from_scale_rotation_translation`.
    #[inline(always)]
    fn trs_x4(self, t: [&Transform; 4]) -> [Affine3x4; 4] {
        trs_x4(t)
    }

    /// `T · R · S` of eight transforms into `out`, the same bits as
    /// [`trs_x4`](Self::trs_x4). Written in place rather than returned: returned, the eight
    /// matrices went through a copy on the stack when the crate was built as one codegen unit
    /// (as the bench profile builds it; BENCHMARKS.md, "Transform propagation").
    #[inline(always)]
    fn trs_x8(self, t: [&Transform; 8], out: &mut [Affine3x4; 8]) {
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
    fn product(self, parent: &Affine3x4, local: &Affine3x4) -> Affine3x4 {
        parent.mul_affine(local)
    }
}

#[cfg(target_arch = "x86_64")]
impl Math for pulp::x86::V3 {
    #[inline(always)]
    fn product(self, parent: &Affine3x4, local: &Affine3x4) -> Affine3x4 {
        mul_affine_avx(self, parent, local)
    }

    #[inline(always)]
    fn trs_x8(self, t: [&Transform; 8], out: &mut [Affine3x4; 8]) {
        trs_x8_avx(self, t, out)
    }

    #[inline(always)]
    fn store(self, to: &mut Affine3x4, value: &Affine3x4) {
        let [r0, r1, r2]: [core::arch::x86_64::__m128; 3] = bytemuck::cast(value.rows);
        let top = self
            .avx
            ._mm256_insertf128_ps::<1>(self.avx._mm256_castps128_ps256(r0), r1);
        store_rows(to, top, r2);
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
/// [`mul_affine_avx`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn trs_x8_avx(s: pulp::x86::V3, t: [&Transform; 8], out: &mut [Affine3x4; 8]) {
    let avx = s.avx;
    // The rotations, one lane per transform. Loops, not `array::map`: a closure would be
    // compiled without AVX2.
    let mut rotations = [glam::Vec4::ZERO; 8];
    for (rotation, t) in rotations.iter_mut().zip(&t) {
        *rotation = t.rotation.into();
    }
    let [x, y, z, w] = lanes(s, rotations);
    let mut scales = [&t[0].scale; 8];
    let mut translations = [&t[0].translation; 8];
    for i in 0..8 {
        scales[i] = &t[i].scale;
        translations[i] = &t[i].translation;
    }
    let [sx, sy, sz] = vec3_lanes(s, scales);
    let [tx, ty, tz] = vec3_lanes(s, translations);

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
    // Row r of the matrix, across the eight transforms: rotation·scale columns 0, 1, 2
    // (glam's `quat_to_axes`, each axis times its scale), then the translation.
    let row0 = [
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(yy, zz)), sx),
        avx._mm256_mul_ps(avx._mm256_sub_ps(xy, wz), sy),
        avx._mm256_mul_ps(avx._mm256_add_ps(xz, wy), sz),
        tx,
    ];
    let row1 = [
        avx._mm256_mul_ps(avx._mm256_add_ps(xy, wz), sx),
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(xx, zz)), sy),
        avx._mm256_mul_ps(avx._mm256_sub_ps(yz, wx), sz),
        ty,
    ];
    let row2 = [
        avx._mm256_mul_ps(avx._mm256_sub_ps(xz, wy), sx),
        avx._mm256_mul_ps(avx._mm256_add_ps(yz, wx), sy),
        avx._mm256_mul_ps(avx._mm256_sub_ps(one, avx._mm256_add_ps(xx, yy)), sz),
        tz,
    ];
    // Back to one row per transform: `r0[i]` holds row 0 of transforms i (low half) and
    // i + 4 (high half).
    let (r0, r1, r2) = (
        transpose_halves(s, row0),
        transpose_halves(s, row1),
        transpose_halves(s, row2),
    );
    for i in 0..4 {
        let first = avx._mm256_permute2f128_ps::<0x20>(r0[i], r1[i]);
        let second = avx._mm256_permute2f128_ps::<0x31>(r0[i], r1[i]);
        let (low, high) = (
            avx._mm256_castps256_ps128(r2[i]),
            avx._mm256_extractf128_ps::<1>(r2[i]),
        );
        store_rows(&mut out[i], first, low);
        store_rows(&mut out[i + 4], second, high);
    }
}

/// Writes rows 0 and 1 with one 32-byte store and row 2 with a 16-byte one. Written as two
/// 16-byte stores (what the compiler does with three `Vec4`s), rows 0 and 1 could not be
/// forwarded to the 32-byte load of [`mul_affine_avx`] when a child follows its parent
/// closely: the load would wait for both stores to reach the cache (measured on 1,000 Foxes:
/// 9.0 ns a node with two stores, 6.4 with one; BENCHMARKS.md, "Transform propagation").
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn store_rows(
    to: &mut Affine3x4,
    top: core::arch::x86_64::__m256,
    bottom: core::arch::x86_64::__m128,
) {
    let to: &mut [f32; 12] = bytemuck::cast_mut(&mut to.rows);
    let (first, last) = to.split_at_mut(8);
    if let (Ok(first), Ok(last)) = (
        <&mut [f32; 8]>::try_from(first),
        <&mut [f32; 4]>::try_from(last),
    ) {
        *first = bytemuck::cast(top);
        *last = bytemuck::cast(bottom);
    }
}

/// Eight `Vec3`s as three registers, lane `j` of register `c` holding component `c` of vector
/// `j`: vectors `i` and `i + 4` put together in one register from loads and blends (a `Vec3`
/// made into a vector costs the compiler two shuffles, and the frame follows its instruction
/// count: BENCHMARKS.md, "Transform propagation"), then a 4×4 transpose in each half. Lanes 3
/// and 7 (a zero and whatever) only reach the fourth transposed register, which is dropped.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn vec3_lanes(s: pulp::x86::V3, v: [&glam::Vec3; 8]) -> [core::arch::x86_64::__m256; 3] {
    let avx = s.avx;
    let mut pairs = [avx._mm256_setzero_ps(); 4];
    for (i, pair) in pairs.iter_mut().enumerate() {
        let low = avx._mm256_castps128_ps256(s.sse2._mm_castpd_ps(s.sse2._mm_set_sd(xy(v[i]))));
        let low = avx._mm256_blend_ps::<0b0000_0100>(low, avx._mm256_broadcast_ss(&v[i].z));
        *pair = with_high_vec3(s, low, v[i + 4]);
    }
    let [a, b, c, _] = transpose_halves(s, pairs);
    [a, b, c]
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

/// `parent · local` ([`Affine3x4::mul_affine`]): rows 0 and 1 of the result together in a
/// 256-bit register (each local row broadcast to both halves, each entry of the two parent
/// rows spread across its half), row 2 in a 128-bit one (its parent entries broadcast straight
/// from memory, which costs loads rather than shuffles); per row
/// `((p0·l0 + p1·l1) + p2·l2) + p3·(0, 0, 0, 1)`.
///
/// No closures here or in the loops that call it: a closure is a function of its own,
/// compiled without the caller's target features, so the intrinsics would not inline.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mul_affine_avx(s: pulp::x86::V3, parent: &Affine3x4, local: &Affine3x4) -> Affine3x4 {
    use core::arch::x86_64::{__m128, __m256};
    let (avx, sse) = (s.avx, s.sse);
    let l: &[__m128; 3] = bytemuck::cast_ref(&local.rows);
    // Rows 0 and 1 in one load (see `store_rows` for why the parent was stored that way).
    let top: &[f32; 12] = bytemuck::cast_ref(&parent.rows);
    let top: __m256 = match <&[f32; 8]>::try_from(&top[..8]) {
        Ok(top) => bytemuck::cast(*top),
        Err(_) => avx._mm256_setzero_ps(), // never: 8 of 12
    };
    let both = [
        avx._mm256_broadcast_ps(&l[0]),
        avx._mm256_broadcast_ps(&l[1]),
        avx._mm256_broadcast_ps(&l[2]),
    ];
    let w = avx._mm256_setr_ps(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let x = avx._mm256_mul_ps(avx._mm256_permute_ps::<0b00_00_00_00>(top), both[0]);
    let y = avx._mm256_mul_ps(avx._mm256_permute_ps::<0b01_01_01_01>(top), both[1]);
    let z = avx._mm256_mul_ps(avx._mm256_permute_ps::<0b10_10_10_10>(top), both[2]);
    let t = avx._mm256_mul_ps(avx._mm256_permute_ps::<0b11_11_11_11>(top), w);
    let top: [__m128; 2] =
        bytemuck::cast(avx._mm256_add_ps(avx._mm256_add_ps(avx._mm256_add_ps(x, y), z), t));
    let p = &parent.rows[2];
    let x = sse._mm_mul_ps(avx._mm_broadcast_ss(&p.x), l[0]);
    let y = sse._mm_mul_ps(avx._mm_broadcast_ss(&p.y), l[1]);
    let z = sse._mm_mul_ps(avx._mm_broadcast_ss(&p.z), l[2]);
    let t = sse._mm_mul_ps(avx._mm_broadcast_ss(&p.w), avx._mm256_castps256_ps128(w));
    let bottom = sse._mm_add_ps(sse._mm_add_ps(sse._mm_add_ps(x, y), z), t);
    Affine3x4 {
        rows: bytemuck::cast([top[0], top[1], bottom]),
    }
}

/// A loop to run with the best [`Math`] this CPU has.
pub(crate) trait WithMath {
    /// What the loop returns.
    type Output;
    /// Runs the loop with `math`.
    fn run<M: Math>(self, math: M) -> Self::Output;
}

#[cfg(test)]
thread_local! {
    /// In tests: `dispatch` on this thread runs [`Portable`] even where the CPU has AVX2, so
    /// that both paths can be compared on one machine.
    pub(crate) static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with AVX2 arithmetic (compiled for x86-64-v3) where the CPU has it, else with
/// [`Portable`].
#[inline]
pub(crate) fn dispatch<F: WithMath>(f: F) -> F::Output {
    #[cfg(test)]
    if PORTABLE_ONLY.with(|p| p.get()) {
        return f.run(Portable);
    }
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
    use glam::{Quat, Vec3, Vec4};

    #[test]
    fn trs_x4_is_bit_identical_to_glam() {
        let mut ts = Vec::new();
        for i in 0..64 {
            let f = i as f32;
            let q = Quat::from_xyzw((f * 0.7).sin(), (f * 1.3).cos(), -(f * 0.2).sin(), f * 0.1);
            ts.push(Transform {
                translation: Vec3::new(f, -0.0, 1e-3 * f),
                // Normalized, not normalized, identity, a half turn (exact zeros).
                rotation: match i % 4 {
                    0 => q.normalize(),
                    1 => q,
                    2 => Quat::IDENTITY,
                    _ => Quat::from_rotation_z(std::f32::consts::PI),
                },
                // Negative and zero scales give signed zeros in the w row.
                scale: Vec3::new(1.0 + f, if i % 3 == 0 { -2.0 } else { 0.5 }, -0.0),
            });
        }
        for four in ts.chunks_exact(4) {
            let got = trs_x4([&four[0], &four[1], &four[2], &four[3]]);
            for (g, t) in got.iter().zip(four) {
                assert_eq!(
                    g.to_rows_array().map(f32::to_bits),
                    Affine3x4::from_mat4(t.compute_matrix())
                        .to_rows_array()
                        .map(f32::to_bits)
                );
            }
        }
    }

    /// Bits of a matrix, every NaN the same: which NaN a product yields is unspecified
    /// (Rust's float semantics; the compiler may commute operands), only that it is NaN.
    fn bits(m: Affine3x4) -> [u32; 12] {
        m.to_rows_array().map(|x| {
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
            let expected: [Affine3x4; 8] =
                std::array::from_fn(|i| Affine3x4::from_mat4(t[i].compute_matrix()));
            let expected = expected.map(bits);
            let refs: [&Transform; 8] = std::array::from_fn(|i| &t[i]);
            let mut got = [Affine3x4::NAN; 8];
            Portable.trs_x8(refs, &mut got);
            assert_eq!(got.map(bits), expected);
            #[cfg(target_arch = "x86_64")]
            if let Some(simd) = pulp::x86::V3::try_new() {
                let mut got = [Affine3x4::NAN; 8];
                simd.trs_x8(refs, &mut got);
                assert_eq!(got.map(bits), expected, "{t:?}");
            }
        }
    }

    /// The AVX2 product and the portable one (glam's `Mat4` product's bits) agree bit for
    /// bit, signed zeros, infinities and subnormals included (and NaN where glam gives NaN).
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
                let mut affine = || Affine3x4 {
                    rows: [(); 3].map(|_| Vec4::new(value(), value(), value(), value())),
                };
                let (a, b) = (affine(), affine());
                let expected = bits(a.mul_affine(&b));
                assert_eq!(
                    expected,
                    bits(Affine3x4::from_mat4(a.to_mat4() * b.to_mat4()))
                );
                let got = bits(mul_affine_avx(simd, &a, &b));
                assert_eq!(got, expected, "{a:?} · {b:?}");
                let mut globals = [a, Affine3x4::NAN];
                let got = bits(simd.compose_into(&mut globals, 1, 0, &b));
                assert_eq!(got, expected);
                assert_eq!(bits(globals[1]), expected);
            }
            let t = Transform {
                translation: Vec3::new(1.0, -2.0, 0.5),
                rotation: Quat::from_rotation_y(0.3),
                scale: Vec3::new(-1.0, 2.0, 1.0),
            };
            let local = Affine3x4::from_mat4(t.compute_matrix());
            for root in [
                simd.compose_into(&mut [Affine3x4::NAN], 0, NO_PARENT, &local),
                Portable.compose_into(&mut [Affine3x4::NAN], 0, NO_PARENT, &local),
            ] {
                assert_eq!(root, local);
            }
        }
    }
}
