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
    fn compose(self, globals: &[Mat4], p: u32, local: &Mat4) -> Mat4;

    /// `T · R · S` of four transforms, bit for bit `Mat4::from_scale_rotation_translation`.
    #[inline(always)]
    fn trs_x4(self, t: [&Transform; 4]) -> [Mat4; 4] {
        trs_x4(t)
    }
}

/// glam's own arithmetic: SSE2 on x86-64, NEON or scalar elsewhere.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Math for Portable {
    #[inline(always)]
    fn compose(self, globals: &[Mat4], p: u32, local: &Mat4) -> Mat4 {
        if p == NO_PARENT {
            *local
        } else {
            globals[p as usize].mul_mat4(local)
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl Math for pulp::x86::V3 {
    #[inline(always)]
    fn compose(self, globals: &[Mat4], p: u32, local: &Mat4) -> Mat4 {
        if p == NO_PARENT {
            *local
        } else {
            mul_mat4_avx(self, &globals[p as usize], local)
        }
    }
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
