//! Joint (skinning) matrices, glTF 2.0 §3.7.3 "Skins".

use glam::Mat4;

use crate::SkinningError;

/// Computes the skinning matrix of every joint of a skin:
///
/// `out[j] = inverse(mesh_global) · joint_globals[j] · inverse_bind_matrices[j]`
///
/// (glTF 2.0 §3.7.3 "Skins" and the spec's skinning overview). The inverse bind matrix takes a
/// vertex from the mesh's bind space into the joint's space, the joint's global transform
/// places it in the world, and the inverse of the mesh node's global transform brings it back
/// into the mesh node's space — so the skinned vertices are drawn with the mesh node's global
/// transform like any other mesh, whatever that node's transform is and wherever the joints
/// are in the hierarchy.
///
/// `inverse_bind_matrices` may be empty, meaning identity for every joint (glTF
/// `skin.inverseBindMatrices` absent); otherwise all three slices have one matrix per joint.
///
/// ```
/// use glam::{Mat4, Vec3};
/// let mesh_node = Mat4::from_translation(Vec3::X);
/// let joint = Mat4::from_translation(Vec3::new(1.0, 5.0, 0.0));
/// let mut out = [Mat4::ZERO];
/// sinew_skinning::compute_joint_matrices(mesh_node, &[joint], &[], &mut out)?;
/// assert!(out[0].abs_diff_eq(Mat4::from_translation(Vec3::Y * 5.0), 1e-6));
/// # Ok::<(), sinew_skinning::SkinningError>(())
/// ```
pub fn compute_joint_matrices(
    mesh_global: Mat4,
    joint_globals: &[Mat4],
    inverse_bind_matrices: &[Mat4],
    out: &mut [Mat4],
) -> Result<(), SkinningError> {
    check_lengths(joint_globals.len(), inverse_bind_matrices, out)?;
    // A singular mesh node matrix (zero scale) has no inverse; glam then yields non-finite
    // values and the mesh collapses, which is what a zero-scaled node should look like anyway.
    let to_mesh = mesh_global.inverse();
    for (j, (o, g)) in out.iter_mut().zip(joint_globals).enumerate() {
        *o = joint_matrix(&to_mesh, *g, inverse_bind_matrices.get(j));
    }
    Ok(())
}

/// Checks that a skin of `joints` joints has one inverse bind matrix per joint (or none) and
/// `out` room for one matrix per joint.
pub(crate) fn check_lengths(
    joints: usize,
    inverse_bind_matrices: &[Mat4],
    out: &[Mat4],
) -> Result<(), SkinningError> {
    if !inverse_bind_matrices.is_empty() && inverse_bind_matrices.len() != joints {
        return Err(SkinningError::LengthMismatch {
            stream: "inverse bind matrices",
            len: inverse_bind_matrices.len(),
            expected: joints,
        });
    }
    if out.len() != joints {
        return Err(SkinningError::LengthMismatch {
            stream: "joint matrix output",
            len: out.len(),
            expected: joints,
        });
    }
    Ok(())
}

/// One joint's matrix, `to_mesh · joint_global · inverse_bind_matrix` (identity when `None`),
/// with `to_mesh` the inverse of the mesh node's global matrix: the product every path to
/// joint matrices shares, so that all give the same bits.
#[inline(always)]
pub(crate) fn joint_matrix(
    to_mesh: &Mat4,
    joint_global: Mat4,
    inverse_bind_matrix: Option<&Mat4>,
) -> Mat4 {
    let m = *to_mesh * joint_global;
    match inverse_bind_matrix {
        Some(ibm) => m * *ibm,
        None => m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    #[test]
    fn mesh_node_transform_cancels_out() {
        // Skinned vertices are in the mesh node's space: mesh_global · out[j] must equal
        // joint_global · ibm whatever the mesh node's transform is.
        let mesh = Mat4::from_scale_rotation_translation(
            Vec3::new(2.0, 0.5, 1.0),
            Quat::from_rotation_y(0.7),
            Vec3::new(3.0, -1.0, 2.0),
        );
        let joints = [
            Mat4::from_rotation_x(0.3),
            Mat4::from_translation(Vec3::new(0.0, 4.0, 0.0)),
        ];
        let ibms = [
            Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)),
            Mat4::from_rotation_z(-0.2),
        ];
        let mut out = [Mat4::ZERO; 2];
        compute_joint_matrices(mesh, &joints, &ibms, &mut out).unwrap();
        for j in 0..2 {
            assert!((mesh * out[j]).abs_diff_eq(joints[j] * ibms[j], 1e-5));
        }
    }

    #[test]
    fn lengths_are_checked() {
        let mut out = [Mat4::ZERO; 1];
        assert!(matches!(
            compute_joint_matrices(Mat4::IDENTITY, &[Mat4::IDENTITY; 2], &[], &mut out),
            Err(SkinningError::LengthMismatch { .. })
        ));
        let mut out = [Mat4::ZERO; 2];
        assert!(matches!(
            compute_joint_matrices(
                Mat4::IDENTITY,
                &[Mat4::IDENTITY; 2],
                &[Mat4::IDENTITY],
                &mut out
            ),
            Err(SkinningError::LengthMismatch { .. })
        ));
    }
}
