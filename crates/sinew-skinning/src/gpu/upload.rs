//! The per-frame pose memory of a batch: where this frame's joint matrices and morph weights
//! are written for the GPU, and the joint matrices' layout there.

use glam::{Mat4, Vec4};

/// Bytes of one joint matrix in the shader's joint-matrix buffer (binding 4 of
/// [`SKINNING_WGSL`](super::SKINNING_WGSL)), as [`write_joint_matrix`] lays it out: 48, three
/// rows of four floats.
pub const JOINT_MATRIX_BYTES: usize = 48;

/// Writes joint matrix `m` into `out` as the shader reads it: its first three rows, each
/// `[m(r,0), m(r,1), m(r,2), m(r,3)]` (the columns of the shader's `mat3x4<f32>`). The
/// fourth row is left out: a skinned position's `xyz` is the first three rows times
/// `(p, 1)` (glTF 2.0 §3.7.3), and normals and tangents use the upper 3×3, so it never
/// reaches the output; 48 bytes a joint instead of 64.
///
/// ```
/// use glam::{Mat4, Vec3};
/// use sinew_skinning::gpu::write_joint_matrix;
/// let mut rows = [0.0; 12];
/// write_joint_matrix(&Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0)), &mut rows);
/// assert_eq!(rows, [1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0]);
/// ```
#[inline(always)]
pub fn write_joint_matrix(m: &Mat4, out: &mut [f32; JOINT_MATRIX_BYTES / 4]) {
    *out = bytemuck::cast(joint_matrix_rows(m));
}

/// The first three rows of `m`, as [`write_joint_matrix`] lays them out; kept in registers
/// by the in-place writes of mapped memory.
#[inline(always)]
fn joint_matrix_rows(m: &Mat4) -> [Vec4; 3] {
    let t = m.transpose();
    [t.x_axis, t.y_axis, t.z_axis]
}

/// A run of a batch's per-frame input memory that the GPU reads: the back end's mapped pose
/// buffer (Vulkan) or a staging view of `Queue::write_buffer_with` (wgpu). Write-only (reading
/// mapped or staging memory can be slow and is never needed); split it to hand pieces to
/// threads.
pub enum PoseBytes<'a> {
    /// Host-visible memory the GPU reads directly.
    Mapped(&'a mut [u8]),
    /// wgpu staging memory, copied into the buffer before the next submission.
    #[cfg(feature = "wgpu")]
    Staged(wgpu::WriteOnly<'a, [u8]>),
}

impl<'a> PoseBytes<'a> {
    /// No bytes.
    pub fn empty() -> Self {
        Self::Mapped(&mut [])
    }

    /// Its length in bytes.
    pub fn len(&self) -> usize {
        match self {
            Self::Mapped(b) => b.len(),
            #[cfg(feature = "wgpu")]
            Self::Staged(b) => b.len(),
        }
    }

    /// Whether it has no bytes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The first `mid` bytes and the rest.
    ///
    /// # Panics
    /// If `mid > self.len()`, as `slice::split_at_mut`.
    pub fn split_at(self, mid: usize) -> (Self, Self) {
        match self {
            Self::Mapped(b) => {
                let (front, back) = b.split_at_mut(mid);
                (Self::Mapped(front), Self::Mapped(back))
            }
            #[cfg(feature = "wgpu")]
            Self::Staged(b) => {
                let (front, back) = b.split_at(mid);
                (Self::Staged(front), Self::Staged(back))
            }
        }
    }

    /// Writes `bytes` at its start and returns the rest.
    ///
    /// # Panics
    /// If `bytes` is longer than it.
    pub fn write_front(self, bytes: &[u8]) -> Self {
        let (front, rest) = self.split_at(bytes.len());
        match front {
            Self::Mapped(b) => b.copy_from_slice(bytes),
            #[cfg(feature = "wgpu")]
            Self::Staged(mut b) => b.copy_from_slice(bytes),
        }
        rest
    }
}

/// [`PoseBytes`] in a form that threads may take pieces of: wgpu's `WriteOnly<[u8]>` is not
/// `Send` (its `Send` implementation needs a sized type), its fixed-size pieces are, so staged
/// memory becomes one piece per joint matrix or per weight.
pub(crate) enum Sendable<'a> {
    Mapped(&'a mut [u8]),
    #[cfg(feature = "wgpu")]
    Matrices(std::vec::IntoIter<wgpu::WriteOnly<'a, [u8; JOINT_MATRIX_BYTES]>>),
    #[cfg(feature = "wgpu")]
    Words(std::vec::IntoIter<wgpu::WriteOnly<'a, [u8; 4]>>),
}

impl<'a> PoseBytes<'a> {
    /// The same memory as a [`Sendable`]; `unit` is the size of what will be written into it,
    /// [`JOINT_MATRIX_BYTES`] or 4 (a weight).
    // `unit` matters only to wgpu's staged memory.
    #[cfg_attr(not(feature = "wgpu"), allow(unused_variables))]
    pub(crate) fn into_sendable(self, unit: usize) -> Sendable<'a> {
        match self {
            Self::Mapped(b) => Sendable::Mapped(b),
            #[cfg(feature = "wgpu")]
            Self::Staged(b) if unit == JOINT_MATRIX_BYTES => {
                let (whole, _) = b.into_chunks::<JOINT_MATRIX_BYTES>();
                Sendable::Matrices(whole.into_iter().collect::<Vec<_>>().into_iter())
            }
            #[cfg(feature = "wgpu")]
            Self::Staged(b) => {
                let (whole, _) = b.into_chunks::<4>();
                Sendable::Words(whole.into_iter().collect::<Vec<_>>().into_iter())
            }
        }
    }
}

impl Sendable<'_> {
    pub(crate) fn empty() -> Self {
        Self::Mapped(&mut [])
    }

    pub(crate) fn is_empty(&self) -> bool {
        match self {
            Self::Mapped(b) => b.is_empty(),
            #[cfg(feature = "wgpu")]
            Self::Matrices(m) => m.len() == 0,
            #[cfg(feature = "wgpu")]
            Self::Words(w) => w.len() == 0,
        }
    }

    /// Its first `bytes` bytes (whole units), as a piece of its own.
    pub(crate) fn take_front(&mut self, bytes: usize) -> Self {
        match self {
            Self::Mapped(b) => {
                let (front, rest) = std::mem::take(b).split_at_mut(bytes);
                *b = rest;
                Self::Mapped(front)
            }
            #[cfg(feature = "wgpu")]
            Self::Matrices(m) => Self::Matrices(
                m.by_ref()
                    .take(bytes / JOINT_MATRIX_BYTES)
                    .collect::<Vec<_>>()
                    .into_iter(),
            ),
            #[cfg(feature = "wgpu")]
            Self::Words(w) => {
                Self::Words(w.by_ref().take(bytes / 4).collect::<Vec<_>>().into_iter())
            }
        }
    }

    /// Whether it is mapped memory, which [`write_joint_matrices`](Self::write_joint_matrices)
    /// writes in place.
    pub(crate) fn is_mapped(&self) -> bool {
        matches!(self, Self::Mapped(_))
    }

    /// Writes `matrices` at its front as [`write_joint_matrix`] lays them out and moves past
    /// them: each joint's three rows stored straight from registers, three 16-byte stores,
    /// in memory order (no scratch copy in between). Nothing for staged memory, which
    /// [`write_front`](Self::write_front) takes instead.
    ///
    /// # Panics
    /// If `matrices` take more room than it has.
    pub(crate) fn write_joint_matrices(&mut self, matrices: &[Mat4]) {
        match self {
            Self::Mapped(b) => {
                let (front, rest) =
                    std::mem::take(b).split_at_mut(matrices.len() * JOINT_MATRIX_BYTES);
                for (out, m) in front.chunks_exact_mut(JOINT_MATRIX_BYTES).zip(matrices) {
                    out.copy_from_slice(bytemuck::bytes_of(&joint_matrix_rows(m)));
                }
                *b = rest;
            }
            #[cfg(feature = "wgpu")]
            _ => {}
        }
    }

    /// Writes `bytes` (whole units) at its front and moves past them.
    ///
    /// # Panics
    /// If `bytes` is longer than it.
    pub(crate) fn write_front(&mut self, bytes: &[u8]) {
        match self {
            Self::Mapped(b) => {
                let (front, rest) = std::mem::take(b).split_at_mut(bytes.len());
                front.copy_from_slice(bytes);
                *b = rest;
            }
            #[cfg(feature = "wgpu")]
            Self::Matrices(m) => {
                for c in bytes.chunks_exact(JOINT_MATRIX_BYTES) {
                    let piece = m.next().expect("room for the joint matrices");
                    piece.write(c.try_into().expect("whole matrices"));
                }
            }
            #[cfg(feature = "wgpu")]
            Self::Words(w) => {
                for c in bytes.chunks_exact(4) {
                    let piece = w.next().expect("room for the weights");
                    piece.write(c.try_into().expect("whole words"));
                }
            }
        }
    }
}

/// One batch's input for this frame, from the back end's `pose_memory` after `begin_pose`:
/// every byte must be written.
pub struct PoseMemory<'a> {
    /// `joint_count · instances` joint matrices of [`JOINT_MATRIX_BYTES`] each, instance-major
    /// (instance `i`, joint `j` at matrix `i · joint_count + j`), laid out by
    /// [`write_joint_matrix`]; empty for a primitive that is not skinned.
    pub joint_matrices: PoseBytes<'a>,
    /// `target_count · instances` morph weights (`f32`), instance-major; empty without morph
    /// targets.
    pub morph_weights: PoseBytes<'a>,
}

impl PoseMemory<'_> {
    /// Writes `joint_matrices` (converted by [`write_joint_matrix`]) and `morph_weights`,
    /// which must fill it exactly.
    ///
    /// # Panics
    /// If their sizes differ from the memory's.
    pub(crate) fn write_all(self, joint_matrices: &[Mat4], morph_weights: &[f32]) {
        assert_eq!(
            self.joint_matrices.len(),
            joint_matrices.len() * JOINT_MATRIX_BYTES
        );
        assert_eq!(
            self.morph_weights.len(),
            std::mem::size_of_val(morph_weights)
        );
        // Converted through a small stack buffer so that each piece is one copy.
        let mut out = self.joint_matrices;
        let mut words = [[0.0f32; JOINT_MATRIX_BYTES / 4]; 64];
        for ms in joint_matrices.chunks(64) {
            for (m, w) in ms.iter().zip(&mut words) {
                write_joint_matrix(m, w);
            }
            out = out.write_front(bytemuck::cast_slice(&words[..ms.len()]));
        }
        self.morph_weights
            .write_front(bytemuck::cast_slice(morph_weights));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    #[test]
    fn matrices_written_in_place_are_laid_out_as_write_joint_matrix() {
        let matrices = [
            Mat4::from_scale_rotation_translation(
                Vec3::new(1.0, 2.0, 0.5),
                Quat::from_rotation_y(0.3),
                Vec3::new(4.0, -1.0, 2.0),
            ),
            Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0)),
        ];
        let mut expected = Vec::new();
        for m in &matrices {
            let mut rows = [0.0; JOINT_MATRIX_BYTES / 4];
            write_joint_matrix(m, &mut rows);
            expected.extend_from_slice(bytemuck::cast_slice::<f32, u8>(&rows));
        }
        // One byte more than the matrices take: it stays, and the rest is what is left.
        let mut memory = vec![7u8; 2 * JOINT_MATRIX_BYTES + 1];
        let mut sendable = Sendable::Mapped(&mut memory);
        sendable.write_joint_matrices(&matrices);
        assert!(!sendable.is_empty(), "the last byte is left");
        let rest = sendable.take_front(1);
        assert!(sendable.is_empty() && !rest.is_empty());
        assert_eq!(&memory[..2 * JOINT_MATRIX_BYTES], &expected[..]);
        assert_eq!(memory[2 * JOINT_MATRIX_BYTES], 7);
    }
}
