//! [`SkinningJob`]: morph targets and skinning over explicit input and output slices.

use glam::Mat4;
use sinew_scene::MorphTarget;

use crate::block::{Dst, Src, BLOCK};
use crate::kernel;
use crate::{Influences, MorphBlocks, SkinningError};

/// Vertices per parallel task in [`SkinningJob::run_parallel`] when the caller has no better
/// figure: large enough that a task costs far more than rayon's scheduling, small enough that
/// a 100,000-vertex mesh keeps a dozen threads busy.
pub const DEFAULT_CHUNK_VERTICES: usize = 4096;

/// Morph targets of a primitive and the weights to apply them with (glTF 2.0 §3.7.2.2).
///
/// Weights pair with targets in order; extra weights are ignored and missing ones count as 0.
#[derive(Clone, Copy, Debug)]
pub struct MorphInput<'a> {
    /// The primitive's morph targets.
    pub targets: &'a [MorphTarget],
    /// Their weights (`MorphWeights`, else `mesh.weights`).
    pub weights: &'a [f32],
}

/// Deforms one primitive's vertices: morph targets first (`base + Σ w_k · Δ_k` for POSITION,
/// NORMAL and TANGENT, zero weights skipped), then linear blend skinning
/// (`p' = (Σ_i w_i · jointMatrix_i) · p`, glTF 2.0 §3.7.3), with normals and tangents
/// transformed by the blended matrix's upper 3×3 and renormalized (a tangent's w is kept).
///
/// Without [`skin`](Self::skin) the job applies morph targets only (normals renormalized).
/// Outputs are the caller's slices — an engine can pass its mapped vertex buffer (cast with
/// `bytemuck` when it is a `[f32]` or bytes) — and only the streams given an output are
/// computed. Call [`validate`](Self::validate) once when setting up and
/// [`run`](Self::run) (or [`run_parallel`](Self::run_parallel)) every frame; `run`
/// validates again (cheaply: O(1) plus one check per morph target) and never allocates.
///
/// ```
/// use sinew_skinning::{Influences, SkinningJob};
/// use glam::{Mat4, Vec3};
///
/// let influences = Influences::new(&[vec![[0u16, 0, 0, 0]]], &[vec![[1.0f32, 0.0, 0.0, 0.0]]], 1)?;
/// let joints = [Mat4::from_rotation_z(std::f32::consts::FRAC_PI_2)];
/// let (p, n) = ([[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]);
/// let (mut po, mut no) = ([[0.0; 3]], [[0.0; 3]]);
/// SkinningJob::new(&p, &mut po)
///     .normals(&n, &mut no)
///     .skin(&joints, &influences)
///     .run()?;
/// assert!(Vec3::from(po[0]).abs_diff_eq(Vec3::Y, 1e-6));
/// assert!(Vec3::from(no[0]).abs_diff_eq(Vec3::Y, 1e-6));
/// # Ok::<(), sinew_skinning::SkinningError>(())
/// ```
#[derive(Debug)]
pub struct SkinningJob<'a> {
    skin: Option<(&'a [Mat4], &'a Influences)>,
    morph: Option<MorphInput<'a>>,
    morph_blocks: Option<&'a MorphBlocks>,
    positions: &'a [[f32; 3]],
    normals: Option<&'a [[f32; 3]]>,
    tangents: Option<&'a [[f32; 4]]>,
    out_positions: &'a mut [[f32; 3]],
    out_normals: Option<&'a mut [[f32; 3]]>,
    out_tangents: Option<&'a mut [[f32; 4]]>,
}

impl<'a> SkinningJob<'a> {
    /// A job that reads bind-pose `positions` and writes `out_positions` (same length).
    pub fn new(positions: &'a [[f32; 3]], out_positions: &'a mut [[f32; 3]]) -> Self {
        Self {
            skin: None,
            morph: None,
            morph_blocks: None,
            positions,
            normals: None,
            tangents: None,
            out_positions,
            out_normals: None,
            out_tangents: None,
        }
    }

    /// Also deforms normals (input, output).
    pub fn normals(mut self, normals: &'a [[f32; 3]], out: &'a mut [[f32; 3]]) -> Self {
        self.normals = Some(normals);
        self.out_normals = Some(out);
        self
    }

    /// Also deforms tangents (input, output); the w (handedness) is copied.
    pub fn tangents(mut self, tangents: &'a [[f32; 4]], out: &'a mut [[f32; 4]]) -> Self {
        self.tangents = Some(tangents);
        self.out_tangents = Some(out);
        self
    }

    /// Skins with these joint matrices (from [`compute_joint_matrices`](crate::compute_joint_matrices))
    /// and influences.
    pub fn skin(mut self, joint_matrices: &'a [Mat4], influences: &'a Influences) -> Self {
        self.skin = Some((joint_matrices, influences));
        self
    }

    /// Applies morph targets before skinning.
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

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Checks that every slice has the right length, that the joint matrices cover every
    /// joint index of the influences, and that each morph target stream that will be read has
    /// one delta per vertex.
    pub fn validate(&self) -> Result<(), SkinningError> {
        let n = self.positions.len();
        let check = |stream, len| same_len(stream, len, n);
        check("output positions", self.out_positions.len())?;
        if let Some(out) = &self.out_normals {
            check("output normals", out.len())?;
        }
        if let Some(out) = &self.out_tangents {
            check("output tangents", out.len())?;
        }
        check_inputs(
            n,
            self.out_normals.is_some().then_some(self.normals),
            self.out_tangents.is_some().then_some(self.tangents),
            self.skin,
            self.morph,
            self.morph_blocks,
        )
    }

    fn split(&mut self) -> (Src<'a>, Dst<'_>) {
        (self.source(), self.destination())
    }

    /// The kernel's view of the inputs (borrowing the caller's slices, not the job).
    fn source(&self) -> Src<'a> {
        let want_n = self.out_normals.is_some();
        let want_t = self.out_tangents.is_some();
        source(
            self.skin,
            self.morph,
            self.morph_blocks,
            self.positions,
            self.normals.filter(|_| want_n),
            self.tangents.filter(|_| want_t),
        )
    }

    fn destination(&mut self) -> Dst<'_> {
        Dst {
            positions: &mut *self.out_positions,
            normals: self.out_normals.as_deref_mut().unwrap_or(&mut []),
            tangents: self.out_tangents.as_deref_mut().unwrap_or(&mut []),
        }
    }

    /// Validates, then deforms every vertex on the calling thread.
    pub fn run(&mut self) -> Result<(), SkinningError> {
        self.validate()?;
        if self.positions.is_empty() {
            return Ok(());
        }
        let (src, mut dst) = self.split();
        kernel::run_range(&src, 0, &mut dst);
        Ok(())
    }

    /// Validates, then deforms the vertices in chunks of about `chunk_vertices` on the rayon
    /// thread pool. The result is bit-identical to [`run`](Self::run).
    pub fn run_parallel(&mut self, chunk_vertices: usize) -> Result<(), SkinningError> {
        self.validate()?;
        if self.positions.is_empty() {
            return Ok(());
        }
        let chunk = chunk_vertices.max(BLOCK);
        let (src, dst) = self.split();
        split_run(&src, 0, dst, chunk);
        Ok(())
    }

    /// Runs every job of `jobs` on the calling thread: the same vertices, to the bit, as
    /// [`run`](Self::run) on each. Where [`INSTANCES_AT_ONCE`] jobs in a row deform the same
    /// mesh — the same input slices and influences; only their joint matrices, morph input
    /// and outputs differ, as for a crowd of one character — they are skinned together: each
    /// vertex's inputs and influences are read and decoded once for all of them, which
    /// leaves each instance little more than its blend, transform and stores (see
    /// BENCHMARKS.md, "Instances skinned together"). Blocks that some instance's weighted
    /// morph target moves are skinned instance by instance. That needs the AVX2+FMA loop,
    /// skins of at most 64 joints and no tangent output (four instances' twelve output
    /// streams ran slower than one instance at a time); other jobs run one by one.
    ///
    /// Every job is validated first: on an error, it is returned and nothing is deformed.
    ///
    /// ```
    /// use sinew_skinning::{Influences, SkinningJob};
    /// use glam::{Mat4, Vec3};
    ///
    /// // One mesh of 64 vertices bound to its one joint.
    /// let joints = vec![[0u16, 0, 0, 0]; 64];
    /// let weights = vec![[1.0f32, 0.0, 0.0, 0.0]; 64];
    /// let influences = Influences::new(&[joints], &[weights], 1)?;
    /// let positions = vec![[1.0, 0.0, 0.0]; 64];
    /// // Five instances, each turned by its own angle.
    /// let poses: Vec<[Mat4; 1]> =
    ///     (0..5).map(|i| [Mat4::from_rotation_z(i as f32 * 0.1)]).collect();
    /// let mut outputs = vec![vec![[0.0; 3]; 64]; 5];
    /// let mut jobs: Vec<SkinningJob> = outputs
    ///     .iter_mut()
    ///     .zip(&poses)
    ///     .map(|(out, pose)| SkinningJob::new(&positions, out).skin(pose, &influences))
    ///     .collect();
    /// SkinningJob::run_all(&mut jobs)?;
    /// drop(jobs);
    /// for (out, pose) in outputs.iter().zip(&poses) {
    ///     let expected = pose[0].transform_point3(Vec3::X);
    ///     assert!(Vec3::from(out[63]).abs_diff_eq(expected, 1e-6));
    /// }
    /// # Ok::<(), sinew_skinning::SkinningError>(())
    /// ```
    pub fn run_all(jobs: &mut [SkinningJob<'_>]) -> Result<(), SkinningError> {
        for job in jobs.iter() {
            job.validate()?;
        }
        let mut rest = jobs;
        while !rest.is_empty() {
            let first = rest[0].source();
            let together = rest
                .iter()
                .take(INSTANCES_AT_ONCE)
                .take_while(|job| first.same_mesh(&job.source()))
                .count();
            let taken = if together == INSTANCES_AT_ONCE && !first.positions.is_empty() {
                let group: &mut [SkinningJob<'_>; INSTANCES_AT_ONCE] =
                    (&mut rest[..INSTANCES_AT_ONCE]).try_into().unwrap();
                run_together(group);
                INSTANCES_AT_ONCE
            } else {
                if !first.positions.is_empty() {
                    let (src, mut dst) = rest[0].split();
                    kernel::run_range(&src, 0, &mut dst);
                }
                1
            };
            rest = &mut rest[taken..];
        }
        Ok(())
    }
}

/// How many instances of one mesh [`SkinningJob::run_all`] skins together.
pub const INSTANCES_AT_ONCE: usize = 4;

/// `I` validated jobs of one mesh (`Src::same_mesh`): together where the loop can, else one by
/// one.
fn run_together<const I: usize>(group: &mut [SkinningJob<'_>; I]) {
    let srcs = group.each_ref().map(|job| job.source());
    let mut dsts = group.each_mut().map(|job| job.destination());
    if kernel::run_instances(srcs.each_ref(), 0, dsts.each_mut()) {
        return;
    }
    for job in group {
        let (src, mut dst) = job.split();
        kernel::run_range(&src, 0, &mut dst);
    }
}

/// `Ok` when `stream` has `expected` elements, else the [`SkinningError::LengthMismatch`].
fn same_len(stream: &'static str, len: usize, expected: usize) -> Result<(), SkinningError> {
    if len == expected {
        Ok(())
    } else {
        Err(SkinningError::LengthMismatch {
            stream,
            len,
            expected,
        })
    }
}

/// Checks a job's inputs against its `n` vertices: the rest normals and tangents when their
/// outputs are asked for (`Some(input)`), the influences and joint matrices, and every morph
/// target with a non-zero weight (only the streams that are output), and that the morph
/// blocks were made for these targets and vertices.
pub(crate) fn check_inputs(
    n: usize,
    normals: Option<Option<&[[f32; 3]]>>,
    tangents: Option<Option<&[[f32; 4]]>>,
    skin: Option<(&[Mat4], &Influences)>,
    morph: Option<MorphInput<'_>>,
    morph_blocks: Option<&MorphBlocks>,
) -> Result<(), SkinningError> {
    let check = |stream, len| same_len(stream, len, n);
    if let Some(normals) = normals {
        check(
            "normals",
            normals.ok_or(SkinningError::MissingInput("normals"))?.len(),
        )?;
    }
    if let Some(tangents) = tangents {
        check(
            "tangents",
            tangents
                .ok_or(SkinningError::MissingInput("tangents"))?
                .len(),
        )?;
    }
    if let Some((mats, inf)) = skin {
        check("influences", inf.vertex_count())?;
        if mats.len() < inf.joint_count() {
            return Err(SkinningError::LengthMismatch {
                stream: "joint matrices",
                len: mats.len(),
                expected: inf.joint_count(),
            });
        }
    }
    if let (Some(m), Some(blocks)) = (morph, morph_blocks) {
        blocks.check(m.targets.len(), n)?;
    }
    if let Some(m) = morph {
        for (t, &w) in m.targets.iter().zip(m.weights) {
            if w == 0.0 {
                continue;
            }
            if let Some(d) = &t.positions {
                check("morph target positions", d.len())?;
            }
            if let (Some(d), true) = (&t.normals, normals.is_some()) {
                check("morph target normals", d.len())?;
            }
            if let (Some(d), true) = (&t.tangents, tangents.is_some()) {
                check("morph target tangents", d.len())?;
            }
        }
    }
    Ok(())
}

/// The kernel's view of a job's inputs: absent streams (and streams with no output) empty,
/// morph targets only when some weight is not zero.
pub(crate) fn source<'a>(
    skin: Option<(&'a [Mat4], &'a Influences)>,
    morph: Option<MorphInput<'a>>,
    morph_blocks: Option<&'a MorphBlocks>,
    positions: &'a [[f32; 3]],
    normals: Option<&'a [[f32; 3]]>,
    tangents: Option<&'a [[f32; 4]]>,
) -> Src<'a> {
    let (mats, influences): (&[Mat4], _) = match skin {
        Some((m, inf)) => (m, Some(inf)),
        None => (&[], None),
    };
    let morph = morph
        .filter(|m| m.targets.iter().zip(m.weights).any(|(_, &w)| w != 0.0))
        .map(|m| (m.targets, m.weights));
    Src {
        mats,
        influences,
        morph,
        morph_blocks,
        positions,
        normals: normals.unwrap_or(&[]),
        tangents: tangents.unwrap_or(&[]),
    }
}

fn split_run(src: &Src<'_>, start: usize, mut dst: Dst<'_>, chunk: usize) {
    let len = dst.len();
    if len <= chunk {
        kernel::run_range(src, start, &mut dst);
        return;
    }
    // Split on a block boundary so that blocks have the same shape as in a serial run
    // (not needed for identical results, but keeps the vector loops full).
    let mid = (len / 2).div_ceil(BLOCK) * BLOCK;
    let (a, b) = dst.split_at(mid);
    rayon::join(
        || split_run(src, start, a, chunk),
        || split_run(src, start + mid, b, chunk),
    );
}
