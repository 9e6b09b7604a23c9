//! [`StridedSkinningJob`]: the [`SkinningJob`](crate::SkinningJob)'s deformation written into
//! a caller's strided or interleaved vertex memory (an engine's vertex format).

use glam::Mat4;
use sinew_scene::MorphTarget;

use crate::block::Dst;
use crate::job::{check_inputs, source, MorphInput};
use crate::kernel;
use crate::{Influences, MorphBlocks, SkinningError};

/// Vertices deformed per pass through the kernel before they are scattered to the caller's
/// memory: the scratch (40 bytes a vertex) stays in L1.
const SCRATCH_VERTICES: usize = 256;

/// Where one stream goes in a [`StridedOutput`]: vertex `v`'s floats start at
/// `offset + v · stride` (both in `f32`s), `components` of them (3, or 4 for a position's
/// `w = 1`, a normal's `w = 0` or a tangent's handedness).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StridedStream {
    /// Floats before vertex 0.
    pub offset: usize,
    /// Floats from one vertex to the next.
    pub stride: usize,
    /// Floats written per vertex: 3 or 4.
    pub components: usize,
}

/// A caller's vertex memory as `f32`s (for instance `bytemuck::cast_slice_mut` of a mapped
/// vertex buffer) and where each deformed stream goes in it. Floats outside the streams are
/// never written, so UVs and colours interleaved with them stay as they are.
#[derive(Debug)]
pub struct StridedOutput<'a> {
    /// The memory.
    pub data: &'a mut [f32],
    /// Deformed positions.
    pub position: StridedStream,
    /// Deformed unit normals, if wanted.
    pub normal: Option<StridedStream>,
    /// Deformed unit tangents (handedness kept in a 4th component), if wanted.
    pub tangent: Option<StridedStream>,
}

impl StridedOutput<'_> {
    /// The same memory and streams, borrowed for a shorter time (to run a job on it while
    /// keeping the output).
    pub fn reborrow(&mut self) -> StridedOutput<'_> {
        StridedOutput {
            data: self.data,
            position: self.position,
            normal: self.normal,
            tangent: self.tangent,
        }
    }
}

/// Deforms one primitive exactly as [`SkinningJob`](crate::SkinningJob) does (the same
/// kernels, the same bits), writing into a [`StridedOutput`]: blocks of vertices are deformed
/// into a small scratch and scattered to their strides, so the caller's memory is written
/// once and never read.
///
/// ```
/// use sinew_skinning::{Influences, StridedOutput, StridedSkinningJob, StridedStream};
/// use glam::Mat4;
///
/// // Two vertices in the engine's 8-float format: position, normal, UV (the UV is left as is).
/// let positions = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
/// let normals = [[0.0, 1.0, 0.0]; 2];
/// let influences = Influences::new(&[vec![[0u16, 0, 0, 0]; 2]], &[vec![[1.0f32, 0.0, 0.0, 0.0]; 2]], 1)?;
/// let joints = [Mat4::from_translation(glam::Vec3::Z)];
/// let mut vertices = [9.0f32; 16];
/// let out = StridedOutput {
///     data: &mut vertices,
///     position: StridedStream { offset: 0, stride: 8, components: 3 },
///     normal: Some(StridedStream { offset: 3, stride: 8, components: 3 }),
///     tangent: None,
/// };
/// StridedSkinningJob::new(&positions, out)
///     .normals(&normals)
///     .skin(&joints, &influences)
///     .run()?;
/// assert_eq!(vertices[..8], [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 9.0, 9.0]);
/// assert_eq!(vertices[8..11], [2.0, 0.0, 1.0]);
/// # Ok::<(), sinew_skinning::SkinningError>(())
/// ```
#[derive(Debug)]
pub struct StridedSkinningJob<'a> {
    skin: Option<(&'a [Mat4], &'a Influences)>,
    morph: Option<MorphInput<'a>>,
    morph_blocks: Option<&'a MorphBlocks>,
    positions: &'a [[f32; 3]],
    normals: Option<&'a [[f32; 3]]>,
    tangents: Option<&'a [[f32; 4]]>,
    out: StridedOutput<'a>,
}

impl<'a> StridedSkinningJob<'a> {
    /// A job deforming `positions` (and, when given with [`normals`](Self::normals) /
    /// [`tangents`](Self::tangents), the streams `out` asks for) into `out`.
    pub fn new(positions: &'a [[f32; 3]], out: StridedOutput<'a>) -> Self {
        Self {
            skin: None,
            morph: None,
            morph_blocks: None,
            positions,
            normals: None,
            tangents: None,
            out,
        }
    }

    /// The rest normals (needed when `out.normal` is set).
    pub fn normals(mut self, normals: &'a [[f32; 3]]) -> Self {
        self.normals = Some(normals);
        self
    }

    /// The rest tangents (needed when `out.tangent` is set).
    pub fn tangents(mut self, tangents: &'a [[f32; 4]]) -> Self {
        self.tangents = Some(tangents);
        self
    }

    /// Skins with `joint_matrices` and `influences`, as [`SkinningJob::skin`](crate::SkinningJob::skin).
    pub fn skin(mut self, joint_matrices: &'a [Mat4], influences: &'a Influences) -> Self {
        self.skin = Some((joint_matrices, influences));
        self
    }

    /// Applies morph targets first, as [`SkinningJob::morph`](crate::SkinningJob::morph).
    pub fn morph(mut self, targets: &'a [MorphTarget], weights: &'a [f32]) -> Self {
        self.morph = Some(MorphInput { targets, weights });
        self
    }

    /// Which blocks the morph targets move ([`MorphBlocks::new`] of the same targets, made
    /// once): blocks that no weighted target moves skip the morph step. The same bits as
    /// without.
    pub fn morph_blocks(mut self, blocks: &'a MorphBlocks) -> Self {
        self.morph_blocks = Some(blocks);
        self
    }

    /// Checks the inputs as [`SkinningJob::validate`](crate::SkinningJob::validate) does, and
    /// that every stream fits the memory (3 or 4 components, a stride at least that, the last
    /// vertex inside `data`).
    ///
    /// # Errors
    /// [`SkinningError::LengthMismatch`] / [`SkinningError::MissingInput`] as the plain job,
    /// and [`SkinningError::LengthMismatch`] naming the output stream that does not fit.
    pub fn validate(&self) -> Result<(), SkinningError> {
        let n = self.positions.len();
        let fits = |stream: &'static str, s: &StridedStream| {
            let last = if n == 0 {
                0
            } else {
                s.offset
                    .checked_add((n - 1).saturating_mul(s.stride))
                    .and_then(|x| x.checked_add(s.components))
                    .unwrap_or(usize::MAX)
            };
            if !(3..=4).contains(&s.components)
                || s.stride < s.components
                || last > self.out.data.len()
            {
                return Err(SkinningError::LengthMismatch {
                    stream,
                    len: self.out.data.len(),
                    expected: last.max(s.components),
                });
            }
            Ok(())
        };
        fits("strided output positions", &self.out.position)?;
        if let Some(s) = &self.out.normal {
            fits("strided output normals", s)?;
        }
        if let Some(s) = &self.out.tangent {
            fits("strided output tangents", s)?;
        }
        check_inputs(
            n,
            self.out.normal.is_some().then_some(self.normals),
            self.out.tangent.is_some().then_some(self.tangents),
            self.skin,
            self.morph,
            self.morph_blocks,
        )
    }

    /// Validates, then deforms every vertex on the calling thread (no allocation).
    ///
    /// # Errors
    /// As [`validate`](Self::validate); nothing is written then.
    pub fn run(&mut self) -> Result<(), SkinningError> {
        self.validate()?;
        let (want_n, want_t) = (self.out.normal.is_some(), self.out.tangent.is_some());
        let src = source(
            self.skin,
            self.morph,
            self.morph_blocks,
            self.positions,
            self.normals.filter(|_| want_n),
            self.tangents.filter(|_| want_t),
        );
        let mut positions = [[0.0f32; 3]; SCRATCH_VERTICES];
        let mut normals = [[0.0f32; 3]; SCRATCH_VERTICES];
        let mut tangents = [[0.0f32; 4]; SCRATCH_VERTICES];
        let n = self.positions.len();
        let mut start = 0;
        while start < n {
            let len = (n - start).min(SCRATCH_VERTICES);
            let mut dst = Dst {
                positions: &mut positions[..len],
                normals: if want_n { &mut normals[..len] } else { &mut [] },
                tangents: if want_t {
                    &mut tangents[..len]
                } else {
                    &mut []
                },
            };
            kernel::run_range(&src, start, &mut dst);
            let out = &mut self.out;
            scatter(out.data, &out.position, start, &positions[..len], 1.0);
            if let Some(s) = &out.normal {
                scatter(out.data, s, start, &normals[..len], 0.0);
            }
            if let Some(s) = &out.tangent {
                for (i, t) in tangents[..len].iter().enumerate() {
                    let at = s.offset + (start + i) * s.stride;
                    out.data[at..at + s.components].copy_from_slice(&t[..s.components]);
                }
            }
            start += len;
        }
        Ok(())
    }
}

/// Writes `values` (vertices `start..`) to `stream`, with `w` as a 4th component if asked.
fn scatter(data: &mut [f32], stream: &StridedStream, start: usize, values: &[[f32; 3]], w: f32) {
    for (i, v) in values.iter().enumerate() {
        let at = stream.offset + (start + i) * stream.stride;
        data[at..at + 3].copy_from_slice(v);
        if stream.components == 4 {
            data[at + 3] = w;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SkinningJob;
    use glam::{Quat, Vec3};

    /// The strided job writes the plain job's bits, at the strides, and nothing else.
    #[test]
    fn same_bits_as_the_plain_job_and_nothing_else_written() {
        let n = 700; // several scratch blocks, the last one partial
        let positions: Vec<[f32; 3]> = (0..n).map(|i| [i as f32 * 0.01, 1.0, -0.5]).collect();
        let normals: Vec<[f32; 3]> = (0..n).map(|i| [0.0, 1.0, i as f32 * 0.001]).collect();
        let tangents: Vec<[f32; 4]> = (0..n).map(|_| [1.0, 0.0, 0.0, -1.0]).collect();
        let joints: Vec<[u16; 4]> = (0..n).map(|i| [0, 1, (i % 3) as u16, 0]).collect();
        let weights: Vec<[f32; 4]> = (0..n).map(|_| [0.5, 0.3, 0.2, 0.0]).collect();
        let influences = Influences::new(&[joints], &[weights], 3).unwrap();
        let mats = [
            Mat4::from_rotation_translation(Quat::from_rotation_x(0.3), Vec3::X),
            Mat4::from_scale_rotation_translation(
                Vec3::splat(1.2),
                Quat::from_rotation_y(1.0),
                Vec3::Y,
            ),
            Mat4::from_translation(Vec3::Z),
        ];
        let (mut p, mut nn, mut t) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n], vec![[0.0; 4]; n]);
        SkinningJob::new(&positions, &mut p)
            .normals(&normals, &mut nn)
            .tangents(&tangents, &mut t)
            .skin(&mats, &influences)
            .run()
            .unwrap();
        // 12 floats a vertex: position (4), normal (3), a UV the job must not touch (2),
        // tangent (3).
        let mut data = vec![7.0f32; 12 * n];
        let out = StridedOutput {
            data: &mut data,
            position: StridedStream {
                offset: 0,
                stride: 12,
                components: 4,
            },
            normal: Some(StridedStream {
                offset: 4,
                stride: 12,
                components: 3,
            }),
            tangent: Some(StridedStream {
                offset: 9,
                stride: 12,
                components: 3,
            }),
        };
        StridedSkinningJob::new(&positions, out)
            .normals(&normals)
            .tangents(&tangents)
            .skin(&mats, &influences)
            .run()
            .unwrap();
        for v in 0..n {
            let r = &data[12 * v..12 * v + 12];
            assert_eq!(r[..3], p[v], "vertex {v}");
            assert_eq!(r[3], 1.0);
            assert_eq!(r[4..7], nn[v]);
            assert_eq!(r[7..9], [7.0, 7.0], "the UV is untouched");
            assert_eq!(r[9..12], t[v][..3]);
        }
    }

    #[test]
    fn streams_that_do_not_fit_are_errors_and_write_nothing() {
        let positions = [[1.0f32, 2.0, 3.0]; 4];
        let mut data = [0.0f32; 15];
        let out = StridedOutput {
            data: &mut data,
            position: StridedStream {
                offset: 0,
                stride: 4,
                components: 4,
            },
            normal: None,
            tangent: None,
        };
        // 4 vertices of stride 4 need 16 floats.
        assert!(StridedSkinningJob::new(&positions, out).run().is_err());
        assert_eq!(data, [0.0; 15]);
        let mut data = [0.0f32; 16];
        let out = StridedOutput {
            data: &mut data,
            position: StridedStream {
                offset: 0,
                stride: 4,
                components: 4,
            },
            normal: Some(StridedStream {
                offset: 0,
                stride: 4,
                components: 3,
            }),
            tangent: None,
        };
        // Normals asked for without rest normals.
        assert_eq!(
            StridedSkinningJob::new(&positions, out).run(),
            Err(SkinningError::MissingInput("normals"))
        );
    }
}
