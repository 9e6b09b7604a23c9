//! The ECS-free core: local matrices in, global matrices out, over plain slices.
//!
//! Modelled on ozz-animation's `LocalToModelJob`: the caller lays the nodes of a hierarchy out
//! so that every parent comes before its children, passes the index of each node's parent
//! ([`NO_PARENT`] for roots) and its local transform, and gets each node's global matrix back:
//! `global[i] = global[parents[i]] · local[i]` (glTF 2.0 §3.5.3 "Transformations": "the
//! transformation matrix of a node is the product of the matrices of its ancestors and its
//! own"). One forward pass, no recursion, no allocation. Matrices are [`Affine3x4`]s (the
//! rows of a `Mat4` above its `(0, 0, 0, 1)`), as in [`GlobalTransform`](sinew_scene::GlobalTransform).

use glam::Mat4;
use sinew_scene::{Affine3x4, LocalMatrix, Transform};

use crate::simd::{dispatch, trs_x4, Math, Portable, WithMath};

pub use crate::simd::NO_PARENT;

/// Why a [`LocalToGlobalJob`] cannot run.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JobError {
    /// `locals` and `parents` have different lengths.
    #[error("locals has {locals} entries but parents has {parents}")]
    LocalsLength {
        /// `parents.len()`.
        parents: usize,
        /// `locals.len()`.
        locals: usize,
    },
    /// `globals` and `parents` have different lengths.
    #[error("globals has {globals} entries but parents has {parents}")]
    GlobalsLength {
        /// `parents.len()`.
        parents: usize,
        /// `globals.len()`.
        globals: usize,
    },
    /// A node's parent does not come before it (this also rules out cycles).
    #[error("node {node} has parent {parent}, which does not come before it")]
    ParentNotBefore {
        /// Index of the node.
        node: usize,
        /// Its parent index as given.
        parent: u32,
    },
    /// More nodes than `u32` indices can address (`NO_PARENT` is reserved).
    #[error("{0} nodes; at most u32::MAX are supported")]
    TooManyNodes(usize),
}

/// Anything that yields a node's local matrix.
///
/// Implemented for [`Transform`] (`T · R · S`), [`LocalMatrix`], [`Mat4`] and [`Affine3x4`]
/// (used as is; a `Mat4`'s last row is taken to be `(0, 0, 0, 1)`, as glTF requires of a
/// node's `matrix`) and [`Local`] (either).
pub trait ToLocalMatrix {
    /// The local matrix relative to the parent (glTF 2.0 §3.5.3).
    fn local_matrix(&self) -> Affine3x4;

    /// Four local matrices at once, bit for bit `local_matrix` of each; implementations may
    /// use SIMD across the four (the default just calls `local_matrix`).
    #[inline(always)]
    fn local_matrices_x4(four: [&Self; 4]) -> [Affine3x4; 4] {
        four.map(Self::local_matrix)
    }
}

impl ToLocalMatrix for Transform {
    #[inline(always)]
    fn local_matrix(&self) -> Affine3x4 {
        Affine3x4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    #[inline(always)]
    fn local_matrices_x4(four: [&Self; 4]) -> [Affine3x4; 4] {
        trs_x4(four)
    }
}

impl ToLocalMatrix for Affine3x4 {
    #[inline(always)]
    fn local_matrix(&self) -> Affine3x4 {
        *self
    }
}

impl ToLocalMatrix for Mat4 {
    #[inline(always)]
    fn local_matrix(&self) -> Affine3x4 {
        Affine3x4::from_mat4(*self)
    }
}

impl ToLocalMatrix for LocalMatrix {
    #[inline(always)]
    fn local_matrix(&self) -> Affine3x4 {
        self.0.local_matrix()
    }
}

/// A local transform given either way a glTF node can give it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Local {
    /// `translation`, `rotation`, `scale`: the matrix is `T · R · S`.
    Trs(Transform),
    /// A glTF `matrix`, used exactly as given.
    Matrix(Mat4),
}

impl ToLocalMatrix for Local {
    #[inline(always)]
    fn local_matrix(&self) -> Affine3x4 {
        match self {
            Local::Trs(t) => t.local_matrix(),
            Local::Matrix(m) => m.local_matrix(),
        }
    }

    #[inline(always)]
    fn local_matrices_x4(four: [&Self; 4]) -> [Affine3x4; 4] {
        match four {
            [Local::Trs(a), Local::Trs(b), Local::Trs(c), Local::Trs(d)] => trs_x4([a, b, c, d]),
            _ => four.map(Self::local_matrix),
        }
    }
}

impl From<Transform> for Local {
    fn from(t: Transform) -> Self {
        Local::Trs(t)
    }
}

impl From<Mat4> for Local {
    fn from(m: Mat4) -> Self {
        Local::Matrix(m)
    }
}

/// Computes global (model-space) matrices from local transforms, like ozz-animation's
/// `LocalToModelJob`.
///
/// Inputs: `parents[i]` is the index of node `i`'s parent, smaller than `i`, or
/// [`NO_PARENT`]; `locals[i]` its local transform. Output: `globals[i] = globals[parents[i]] ·
/// locals[i]`, or `locals[i]` for a root.
///
/// ```
/// use sinew_transform::{LocalToGlobalJob, NO_PARENT};
/// use sinew_scene::{Affine3x4, Transform};
/// use glam::Vec3;
///
/// let parents = [NO_PARENT, 0, 1];
/// let locals = [Transform::from_translation(Vec3::X); 3];
/// let mut globals = [Affine3x4::IDENTITY; 3];
/// LocalToGlobalJob { parents: &parents, locals: &locals, globals: &mut globals }.run()?;
/// assert_eq!(globals[2].translation(), Vec3::new(3.0, 0.0, 0.0));
/// # Ok::<(), sinew_transform::JobError>(())
/// ```
#[derive(Debug)]
pub struct LocalToGlobalJob<'a, L> {
    /// Parent index of every node ([`NO_PARENT`] for roots); parents come before children.
    pub parents: &'a [u32],
    /// Local transform of every node.
    pub locals: &'a [L],
    /// Receives the global matrix of every node.
    pub globals: &'a mut [Affine3x4],
}

impl<L: ToLocalMatrix> LocalToGlobalJob<'_, L> {
    /// Checks the inputs: equal lengths and every parent before its child.
    pub fn validate(&self) -> Result<(), JobError> {
        validate_parents(self.parents)?;
        if self.locals.len() != self.parents.len() {
            return Err(JobError::LocalsLength {
                parents: self.parents.len(),
                locals: self.locals.len(),
            });
        }
        if self.globals.len() != self.parents.len() {
            return Err(JobError::GlobalsLength {
                parents: self.parents.len(),
                globals: self.globals.len(),
            });
        }
        Ok(())
    }

    /// Validates, then computes every global matrix.
    pub fn run(&mut self) -> Result<(), JobError> {
        self.validate()?;
        struct Run<'a, L> {
            parents: &'a [u32],
            locals: &'a [L],
            globals: &'a mut [Affine3x4],
        }
        impl<L: ToLocalMatrix> WithMath for Run<'_, L> {
            type Output = ();
            // Plain loops, no closures: a closure would be compiled without the AVX2 of
            // `dispatch`.
            #[inline(always)]
            fn run<M: Math>(self, math: M) {
                let Run {
                    parents,
                    locals,
                    globals,
                } = self;
                let globals = &mut globals[..parents.len()];
                // Local matrices four at a time (SIMD across nodes), then the parent products
                // in order; the last `len % 4` nodes one by one.
                let split = parents.len() / 4 * 4;
                let (locals4, rest) = locals.split_at(split);
                let blocks = locals4
                    .chunks_exact(4)
                    .zip(parents[..split].chunks_exact(4));
                for (b, (block, parents4)) in blocks.enumerate() {
                    let local = L::local_matrices_x4([&block[0], &block[1], &block[2], &block[3]]);
                    for (j, (l, &p)) in local.iter().zip(parents4).enumerate() {
                        let i = b * 4 + j;
                        math.compose_into(globals, i, p, l);
                    }
                }
                for (i, l) in (split..).zip(rest) {
                    math.compose_into(globals, i, parents[i], &l.local_matrix());
                }
            }
        }
        dispatch(Run {
            parents: self.parents,
            locals: self.locals,
            globals: self.globals,
        });
        Ok(())
    }
}

/// [`LocalToGlobalJob::run`] as a function.
pub fn local_to_global<L: ToLocalMatrix>(
    parents: &[u32],
    locals: &[L],
    globals: &mut [Affine3x4],
) -> Result<(), JobError> {
    LocalToGlobalJob {
        parents,
        locals,
        globals,
    }
    .run()
}

/// Checks that every entry of `parents` is [`NO_PARENT`] or smaller than its own index.
pub fn validate_parents(parents: &[u32]) -> Result<(), JobError> {
    if parents.len() > u32::MAX as usize {
        return Err(JobError::TooManyNodes(parents.len()));
    }
    match parents
        .iter()
        .enumerate()
        .find(|&(i, &p)| p != NO_PARENT && p as usize >= i)
    {
        Some((node, &parent)) => Err(JobError::ParentNotBefore { node, parent }),
        None => Ok(()),
    }
}

/// The kernel: one forward pass, `local(i)` supplies node `i`'s local matrix.
///
/// `parents` must satisfy [`validate_parents`] and `globals.len() >= parents.len()`; with a
/// parent that is not before its child this does not panic but reads a stale global (index
/// checks keep it memory-safe).
#[inline(always)]
pub(crate) fn propagate_with(
    parents: &[u32],
    globals: &mut [Affine3x4],
    mut local: impl FnMut(usize) -> Affine3x4,
) {
    let globals = &mut globals[..parents.len()];
    for (i, &p) in parents.iter().enumerate() {
        let l = local(i);
        Portable.compose_into(globals, i, p, &l);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    #[test]
    fn chain_composes_parent_times_local() {
        let a = Transform {
            translation: Vec3::new(1.0, 2.0, 3.0),
            rotation: Quat::from_rotation_y(0.7),
            scale: Vec3::new(2.0, 1.0, 0.5),
        };
        let b = Transform {
            translation: Vec3::new(-1.0, 0.5, 0.0),
            rotation: Quat::from_rotation_x(-0.3),
            scale: Vec3::splat(1.5),
        };
        let locals = [
            Local::Trs(a),
            Local::Matrix(b.compute_matrix()),
            Local::Trs(b),
        ];
        let mut globals = [Affine3x4::NAN; 3];
        local_to_global(&[NO_PARENT, 0, NO_PARENT], &locals, &mut globals).unwrap();
        let affine = |m: Mat4| Affine3x4::from_mat4(m);
        assert_eq!(globals[0], affine(a.compute_matrix()));
        assert_eq!(globals[1], affine(a.compute_matrix() * b.compute_matrix()));
        assert_eq!(globals[2], affine(b.compute_matrix()));
    }

    #[test]
    fn matrix_locals_are_used_exactly() {
        // Not decomposable (shear): must pass through untouched.
        let shear = Mat4::from_cols_array(&[
            1.0, 0.5, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let mut globals = [Affine3x4::NAN];
        local_to_global(&[NO_PARENT], &[LocalMatrix(shear)], &mut globals).unwrap();
        assert_eq!(globals[0].to_mat4(), shear);
    }

    #[test]
    fn rejects_parent_after_child_and_self_parent() {
        let mut g = [Affine3x4::IDENTITY; 2];
        let locals = [Mat4::IDENTITY; 2];
        assert_eq!(
            local_to_global(&[1, NO_PARENT], &locals, &mut g),
            Err(JobError::ParentNotBefore { node: 0, parent: 1 })
        );
        assert_eq!(
            local_to_global(&[NO_PARENT, 1], &locals, &mut g),
            Err(JobError::ParentNotBefore { node: 1, parent: 1 })
        );
    }

    #[test]
    fn rejects_length_mismatch() {
        let mut g = [Affine3x4::IDENTITY; 2];
        assert_eq!(
            local_to_global(&[NO_PARENT, 0], &[Mat4::IDENTITY], &mut g),
            Err(JobError::LocalsLength {
                parents: 2,
                locals: 1
            })
        );
        let mut g1 = [Affine3x4::IDENTITY; 1];
        assert_eq!(
            local_to_global(&[NO_PARENT, 0], &[Mat4::IDENTITY; 2], &mut g1),
            Err(JobError::GlobalsLength {
                parents: 2,
                globals: 1
            })
        );
    }

    #[test]
    fn empty_input_is_fine() {
        local_to_global::<Transform>(&[], &[], &mut []).unwrap();
    }
}
