//! [`Affine3x4`]: an affine transform stored as the three rows of its matrix that are not
//! `(0, 0, 0, 1)`.

use std::ops::Mul;

use glam::{Mat4, Vec3, Vec4};

/// An affine transform: a 4×4 matrix whose last row is `(0, 0, 0, 1)`, stored as its first
/// three rows, 48 bytes instead of a [`Mat4`]'s 64.
///
/// `rows[r] = (m[r][0], m[r][1], m[r][2], m[r][3])`: the first three entries of a row are the
/// linear part (rotation and scale), the fourth is the translation along axis `r`. It applies
/// to column vectors like a `Mat4` (glTF 2.0 §3.4, "Coordinate system and units"):
/// `p' = M · (x, y, z, 1)`, so `p'[r] = rows[r] · (x, y, z, 1)`.
///
/// Every node matrix of a glTF asset is affine: a node's `matrix` must be decomposable into
/// translation, rotation and scale (glTF 2.0 §3.5.3 "Transformations"), `T · R · S` is affine, and
/// so is the product of affine matrices. Global transforms are written for every node every
/// frame and read again by skinning, so their bytes count (BENCHMARKS.md, "Transform
/// propagation"); hence this type rather than a `Mat4` in
/// [`GlobalTransform`](crate::GlobalTransform).
///
/// ```
/// use sinew_scene::Affine3x4;
/// use glam::{Mat4, Quat, Vec3};
///
/// let m = Mat4::from_scale_rotation_translation(
///     Vec3::splat(2.0),
///     Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
///     Vec3::new(1.0, 2.0, 3.0),
/// );
/// let a = Affine3x4::from_mat4(m);
/// assert_eq!(a.translation(), Vec3::new(1.0, 2.0, 3.0));
/// assert!(a.transform_point3(Vec3::X).abs_diff_eq(Vec3::new(1.0, 4.0, 3.0), 1e-6));
/// assert_eq!(a.to_mat4(), m);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Affine3x4 {
    /// Rows 0, 1 and 2 of the matrix; row 3 is `(0, 0, 0, 1)`.
    pub rows: [Vec4; 3],
}

impl Default for Affine3x4 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Affine3x4 {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rows: [Vec4::X, Vec4::Y, Vec4::Z],
    };

    /// All entries NaN (a value to fill buffers that must be overwritten).
    pub const NAN: Self = Self {
        rows: [Vec4::NAN; 3],
    };

    /// The first three rows of `m`; its last row is assumed to be `(0, 0, 0, 1)` and dropped.
    #[inline]
    pub fn from_mat4(m: Mat4) -> Self {
        let t = m.transpose();
        Self {
            rows: [t.x_axis, t.y_axis, t.z_axis],
        }
    }

    /// The full column-major matrix, last row `(0, 0, 0, 1)`.
    #[inline]
    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_cols(self.rows[0], self.rows[1], self.rows[2], Vec4::W).transpose()
    }

    /// `T · R · S` (glTF 2.0 §3.5.3 "Transformations"), the rows of
    /// `Mat4::from_scale_rotation_translation` bit for bit.
    #[inline]
    pub fn from_scale_rotation_translation(
        scale: Vec3,
        rotation: glam::Quat,
        translation: Vec3,
    ) -> Self {
        Self::from_mat4(Mat4::from_scale_rotation_translation(
            scale,
            rotation,
            translation,
        ))
    }

    /// The twelve entries, row after row.
    #[inline]
    pub fn to_rows_array(&self) -> [f32; 12] {
        let rows = self.rows.map(|r| r.to_array());
        std::array::from_fn(|i| rows[i / 4][i % 4])
    }

    /// From twelve entries, row after row.
    #[inline]
    pub fn from_rows_array(m: &[f32; 12]) -> Self {
        Self {
            rows: std::array::from_fn(|r| Vec4::from_slice(&m[r * 4..r * 4 + 4])),
        }
    }

    /// The translation: the last column.
    #[inline]
    pub fn translation(&self) -> Vec3 {
        Vec3::new(self.rows[0].w, self.rows[1].w, self.rows[2].w)
    }

    /// `M · (p, 1)`: a point, translated.
    #[inline]
    pub fn transform_point3(&self, p: Vec3) -> Vec3 {
        self.mul_vec4(p.extend(1.0))
    }

    /// `M · (v, 0)`: a direction, not translated.
    #[inline]
    pub fn transform_vector3(&self, v: Vec3) -> Vec3 {
        self.mul_vec4(v.extend(0.0))
    }

    /// The first three entries of `M · v`.
    #[inline]
    fn mul_vec4(&self, v: Vec4) -> Vec3 {
        let [r0, r1, r2] = &self.rows;
        Vec3::new(r0.dot(v), r1.dot(v), r2.dot(v))
    }

    /// `self · rhs`, the rows of `self.to_mat4() * rhs.to_mat4()` bit for bit: each entry is
    /// `((a0 · b0 + a1 · b1) + a2 · b2) + a3 · b3` over row `r` of `self` and a column of
    /// `rhs`, in that order and unfused, as glam's `Mat4::mul_mat4` computes it (the terms
    /// with `rhs`'s last row, `(0, 0, 0, 1)`, included).
    #[inline]
    pub fn mul_affine(&self, rhs: &Self) -> Self {
        let b = &rhs.rows;
        let row = |a: Vec4| {
            Vec4::splat(a.x) * b[0]
                + Vec4::splat(a.y) * b[1]
                + Vec4::splat(a.z) * b[2]
                + Vec4::splat(a.w) * Vec4::W
        };
        Self {
            rows: [row(self.rows[0]), row(self.rows[1]), row(self.rows[2])],
        }
    }

    /// Whether every entry is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.rows.iter().all(|r| r.is_finite())
    }
}

impl Mul for Affine3x4 {
    type Output = Self;

    /// [`mul_affine`](Self::mul_affine).
    #[inline]
    fn mul(self, rhs: Self) -> Self {
        self.mul_affine(&rhs)
    }
}

impl From<Mat4> for Affine3x4 {
    /// [`from_mat4`](Affine3x4::from_mat4).
    fn from(m: Mat4) -> Self {
        Self::from_mat4(m)
    }
}

impl From<Affine3x4> for Mat4 {
    /// [`to_mat4`](Affine3x4::to_mat4).
    fn from(a: Affine3x4) -> Self {
        a.to_mat4()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn bits(a: Affine3x4) -> [u32; 12] {
        a.to_rows_array().map(f32::to_bits)
    }

    /// The affine product gives glam's `Mat4` product's bits, signed zeros included.
    #[test]
    fn product_matches_glam_bit_for_bit() {
        let mut k = 7u32;
        let mut next = || {
            k = k.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let x = (k >> 8) as f32 / (1u32 << 24) as f32 * 6.0 - 3.0;
            if k.is_multiple_of(11) {
                -0.0
            } else {
                x
            }
        };
        for _ in 0..1000 {
            let mut affine = || {
                let rows = [(); 3].map(|_| Vec4::new(next(), next(), next(), next()));
                Affine3x4 { rows }
            };
            let (a, b) = (affine(), affine());
            let glam = Affine3x4::from_mat4(a.to_mat4() * b.to_mat4());
            assert_eq!(bits(a * b), bits(glam));
        }
    }

    #[test]
    fn round_trips_and_applies_like_mat4() {
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(1.0, -2.0, 0.5),
            Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.2, 2.0),
            Vec3::new(4.0, 5.0, -6.0),
        );
        let a = Affine3x4::from(m);
        assert_eq!(Mat4::from(a), m);
        let p = Vec3::new(0.25, -3.0, 7.0);
        assert!(a
            .transform_point3(p)
            .abs_diff_eq(m.transform_point3(p), 1e-5));
        assert!(a
            .transform_vector3(p)
            .abs_diff_eq(m.transform_vector3(p), 1e-5));
        assert_eq!(a.translation(), m.w_axis.truncate());
        assert_eq!(Affine3x4::default(), Affine3x4::from_mat4(Mat4::IDENTITY));
        assert!(a.is_finite() && !Affine3x4::NAN.is_finite());
        assert_eq!(Affine3x4::from_rows_array(&a.to_rows_array()), a);
        assert_eq!(a.to_rows_array()[3], 4.0);
    }
}
