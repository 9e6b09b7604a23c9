//! Joint influences repacked once per primitive for the skinning loop.

use sinew_scene::Primitive;

use crate::block::BLOCK;
use crate::SkinningError;

/// Up to four joint influences of one vertex: joint indices and their weights.
///
/// A vertex with more than four non-zero influences uses several consecutive `Influence4`
/// (see [`Influences::groups`]); unused slots have weight 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Influence4 {
    /// Indices into the skin's joint list (`JOINTS_n`).
    pub joints: [u16; 4],
    /// Weights, renormalized so that all of a vertex's weights sum to 1.
    pub weights: [f32; 4],
}

/// Four influences in the compact encoding ([`InfluenceEncoding::Compact`]): `u8` joint
/// indices and weights as unsigned normalized 16-bit integers (`w = q / 65535`), 12 bytes
/// instead of [`Influence4`]'s 24.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct Compact4 {
    pub joints: [u8; 4],
    pub weights: [u16; 4],
}

/// The scale of [`Compact4::weights`]: `w = q · UNORM16`.
pub(crate) const UNORM16: f32 = 1.0 / 65535.0;

/// How [`Influences`] stores joint indices and weights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum InfluenceEncoding {
    /// `u16` joint indices and `f32` weights ([`Influence4`], 24 bytes per four influences):
    /// the renormalized weights exactly. The default: where the prepared data stays in cache
    /// (one mesh shared by a crowd, or a mesh of a few MB in a 32 MB L3) the loop is bound by
    /// its instructions, and decoding 16-bit weights costs more than the bytes it saves
    /// (BENCHMARKS.md, "CPU skinning").
    #[default]
    Wide,
    /// `u8` joint indices and unsigned normalized 16-bit weights (12 bytes per four
    /// influences), for skins of at most 256 joints (more fall back to [`Wide`](Self::Wide)):
    /// half the memory, for meshes whose influences do not stay in cache.
    ///
    /// A vertex's weights are rounded by largest remainder so that their integers sum to
    /// exactly 65535: each weight is within `1/65535` (1.6e-5) of its renormalized value and
    /// they still sum to 1, so the blend stays affine (a translation of every joint moves the
    /// vertex by exactly that). The position error is then at most
    /// `(n − 1) / 65535 · max_{i,j} |M_i·p − M_j·p|` for `n` influences — 4.6e-5 of the
    /// spread between the vertex's joint-transformed positions with four, inside the
    /// `1e-4 × max(0.1, d)` of `../shared/oracle/README.md` since that spread is at most the
    /// model's size in any pose the oracle samples. A vertex with one influence takes its
    /// joint matrix as is, with no error.
    Compact,
}

/// How to prepare [`Influences`] ([`Influences::with_options`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct InfluenceOptions {
    /// The storage of joint indices and weights.
    pub encoding: InfluenceEncoding,
    /// Orders each block of 64 vertices by influence count (the outputs keep the vertex
    /// order), so that the skinning loop blends only the influences a vertex has: 1, 2, 3 or
    /// 4 in specialized loops without a branch per vertex. Without it a block runs the loop
    /// of its busiest vertex, zero weights included.
    pub sort_by_count: bool,
}

impl Default for InfluenceOptions {
    /// [`InfluenceEncoding::Wide`], sorted by count.
    fn default() -> Self {
        Self {
            encoding: InfluenceEncoding::Wide,
            sort_by_count: true,
        }
    }
}

/// Influence classes of a block: vertices with 1, 2, 3, 4 influences, and those with more
/// (all of the mesh's groups of four).
pub(crate) const CLASSES: usize = 5;

/// How the skinning loop walks one block of [`BLOCK`] vertices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct BlockPlan {
    /// Vertices of each class, in the order they are stored: a run of one-influence vertices,
    /// then two, …
    pub runs: [u8; CLASSES],
    /// Whether the stored order differs from the vertex order (then `Influences::order` says
    /// which vertex each stored entry belongs to).
    pub sorted: bool,
}

/// The packed influences, by encoding.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Packed {
    Wide(Vec<Influence4>),
    Compact(Vec<Compact4>),
}

/// One stored group of four influences, decoded one slot at a time (the portable loop).
pub(crate) trait Group: Copy {
    /// Joint index of slot `k`.
    fn joint(&self, k: usize) -> usize;
    /// Weight of slot `k`.
    fn weight(&self, k: usize) -> f32;
}

impl Group for Influence4 {
    #[inline(always)]
    fn joint(&self, k: usize) -> usize {
        usize::from(self.joints[k])
    }

    #[inline(always)]
    fn weight(&self, k: usize) -> f32 {
        self.weights[k]
    }
}

impl Group for Compact4 {
    #[inline(always)]
    fn joint(&self, k: usize) -> usize {
        usize::from(self.joints[k])
    }

    #[inline(always)]
    fn weight(&self, k: usize) -> f32 {
        f32::from(self.weights[k]) * UNORM16
    }
}

/// A primitive's skin influences, prepared once and shared by every instance of its mesh.
///
/// Built from all `JOINTS_n`/`WEIGHTS_n` sets of a primitive (glTF 2.0 §3.7.3.3 "Skinned Mesh
/// Attributes"):
///
/// * the weights of each vertex, all sets together, are **renormalized to sum 1** (the spec
///   requires normalized weights; real assets are off by up to a factor of five, and
///   `../shared/oracle` renormalizes like three.js does);
/// * a vertex whose weights sum to zero (or are not finite) is bound fully to its first
///   `JOINTS_0` joint;
/// * zero-weight influences are dropped and the rest are packed into the fewest groups of four
///   the mesh needs (a mesh that declares 8 influences but never uses more than 4 takes the
///   fast 4-influence path);
/// * within each block of 64 vertices, vertices are stored by influence count
///   ([`InfluenceOptions::sort_by_count`]), so the loop never blends a zero weight;
/// * joint indices and weights are stored as [`InfluenceEncoding`] says (24 bytes per group
///   of four by default, 12 in [`Compact`](InfluenceEncoding::Compact));
/// * every joint index with a non-zero weight is checked against the skin's joint count (an
///   index with zero weight is never read, so it is replaced by a valid one rather than
///   rejected).
///
/// ```
/// use sinew_skinning::{InfluenceEncoding, InfluenceOptions, Influences};
///
/// let (joints, weights) = ([vec![[3u16, 1, 0, 0]]], [vec![[0.2f32, 0.6, 0.0, 0.0]]]);
/// let influences = Influences::new(&joints, &weights, 4)?;
/// assert_eq!(influences.encoding(), InfluenceEncoding::Wide);
/// assert!((influences.group(0, 0).weights[1] - 0.75).abs() < 1e-6);
///
/// let compact = InfluenceOptions { encoding: InfluenceEncoding::Compact, ..Default::default() };
/// let influences = Influences::with_options(&joints, &weights, 4, compact)?;
/// assert_eq!(influences.encoding(), InfluenceEncoding::Compact);
/// let group = influences.group(0, 0);
/// assert_eq!(group.joints[..2], [3, 1]);
/// assert!((group.weights[1] - 0.75).abs() <= 1.0 / 65535.0);
/// # Ok::<(), sinew_skinning::SkinningError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Influences {
    vertex_count: usize,
    groups: usize,
    joint_count: usize,
    encoding: InfluenceEncoding,
    data: Packed,
    /// For each stored entry, the index of its vertex within its block.
    order: Vec<u8>,
    plans: Vec<BlockPlan>,
}

impl Influences {
    /// Prepares the influences of `joint_count`-joint skin from the `JOINTS_n` and `WEIGHTS_n`
    /// sets (weights as decoded floats, not yet renormalized), with the default
    /// [`InfluenceOptions`].
    ///
    /// Errors if the set counts differ, the sets have different lengths, a joint index with a
    /// non-zero weight is `>= joint_count`, or `joint_count` exceeds what `u16` indices reach.
    pub fn new<J, W>(joints: &[J], weights: &[W], joint_count: usize) -> Result<Self, SkinningError>
    where
        J: AsRef<[[u16; 4]]>,
        W: AsRef<[[f32; 4]]>,
    {
        Self::with_options(joints, weights, joint_count, InfluenceOptions::default())
    }

    /// [`new`](Self::new) with an explicit encoding and order.
    pub fn with_options<J, W>(
        joints: &[J],
        weights: &[W],
        joint_count: usize,
        options: InfluenceOptions,
    ) -> Result<Self, SkinningError>
    where
        J: AsRef<[[u16; 4]]>,
        W: AsRef<[[f32; 4]]>,
    {
        let vertex_count = check_sets(joints, weights, joint_count)?;
        // First pass: every vertex's influence count, checking its joints.
        let mut entries: Vec<(u16, f32)> = Vec::with_capacity(4 * joints.len());
        let mut counts = Vec::with_capacity(vertex_count);
        for v in 0..vertex_count {
            vertex_influences(joints, weights, v, joint_count, &mut entries)?;
            counts.push(entries.len());
        }
        let groups = counts.iter().copied().max().unwrap_or(1).div_ceil(4).max(1);
        let class = |count: usize| if count <= 4 { count - 1 } else { CLASSES - 1 };
        let encoding = match options.encoding {
            InfluenceEncoding::Compact if joint_count <= 256 => InfluenceEncoding::Compact,
            _ => InfluenceEncoding::Wide,
        };
        let mut data = match encoding {
            InfluenceEncoding::Compact => {
                Packed::Compact(Vec::with_capacity(vertex_count * groups))
            }
            _ => Packed::Wide(Vec::with_capacity(vertex_count * groups)),
        };
        let mut order = Vec::with_capacity(vertex_count);
        let mut plans = Vec::with_capacity(vertex_count.div_ceil(BLOCK));
        for first in (0..vertex_count).step_by(BLOCK) {
            let block = &counts[first..vertex_count.min(first + BLOCK)];
            let mut local: Vec<u8> = (0..block.len() as u8).collect();
            let mut plan = BlockPlan::default();
            if options.sort_by_count {
                // Stable: vertices of one class keep their order.
                local.sort_by_key(|&i| class(block[usize::from(i)]));
                for &c in block {
                    plan.runs[class(c)] += 1;
                }
                plan.sorted = local.iter().enumerate().any(|(i, &l)| usize::from(l) != i);
            } else {
                let busiest = block.iter().copied().max().unwrap_or(1);
                plan.runs[class(busiest)] = block.len() as u8;
            }
            for &i in &local {
                let v = first + usize::from(i);
                vertex_influences(joints, weights, v, joint_count, &mut entries)?;
                pack_vertex(&entries, groups, &mut data);
            }
            order.extend_from_slice(&local);
            plans.push(plan);
        }
        Ok(Self {
            vertex_count,
            groups,
            joint_count,
            encoding,
            data,
            order,
            plans,
        })
    }

    /// Prepares a primitive's influences for a skin of `joint_count` joints.
    ///
    /// `Ok(None)` when the primitive has no `JOINTS_0`/`WEIGHTS_0` pair: such a primitive is
    /// drawn unskinned, as `../shared/oracle` treats it. Extra unpaired sets are ignored.
    pub fn from_primitive(
        primitive: &Primitive,
        joint_count: usize,
    ) -> Result<Option<Self>, SkinningError> {
        if !primitive.is_skinnable() {
            return Ok(None);
        }
        let sets = primitive.joints.len().min(primitive.weights.len());
        let influences = Self::new(
            &primitive.joints[..sets],
            &primitive.weights[..sets],
            joint_count,
        )?;
        if influences.vertex_count != primitive.vertex_count {
            return Err(SkinningError::LengthMismatch {
                stream: "JOINTS_0",
                len: influences.vertex_count,
                expected: primitive.vertex_count,
            });
        }
        Ok(Some(influences))
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Number of groups of four influences per vertex (1 for at most four non-zero
    /// influences).
    pub fn groups(&self) -> usize {
        self.groups
    }

    /// The joint count the indices were validated against.
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// The encoding used: [`InfluenceEncoding::Wide`] or [`InfluenceEncoding::Compact`].
    pub fn encoding(&self) -> InfluenceEncoding {
        self.encoding
    }

    /// Number of vertices the skinning loop blends with 1, 2, 3 and 4 influences, and with
    /// all [`groups`](Self::groups) (vertices with more than four). Without
    /// [`InfluenceOptions::sort_by_count`] a block counts as its busiest vertex's class.
    pub fn influence_counts(&self) -> [usize; 5] {
        let mut counts = [0; CLASSES];
        for plan in &self.plans {
            for (c, &r) in counts.iter_mut().zip(&plan.runs) {
                *c += usize::from(r);
            }
        }
        counts
    }

    /// Group `group` (`< groups()`) of vertex `vertex`'s influences, decoded: joint indices
    /// and weights (unused slots have weight 0).
    ///
    /// # Panics
    /// If `vertex >= vertex_count()` or `group >= groups()`.
    pub fn group(&self, vertex: usize, group: usize) -> Influence4 {
        assert!(vertex < self.vertex_count && group < self.groups);
        let first = vertex / BLOCK * BLOCK;
        let local = vertex - first;
        let stored = self.order[first..]
            .iter()
            .take(BLOCK)
            .position(|&l| usize::from(l) == local)
            .map_or(vertex, |i| first + i);
        let at = stored * self.groups + group;
        match &self.data {
            Packed::Wide(d) => d[at],
            Packed::Compact(d) => Influence4 {
                joints: d[at].joints.map(u16::from),
                weights: d[at].weights.map(|q| f32::from(q) * UNORM16),
            },
        }
    }

    pub(crate) fn packed(&self) -> &Packed {
        &self.data
    }

    pub(crate) fn order(&self) -> &[u8] {
        &self.order
    }

    pub(crate) fn plan(&self, block: usize) -> &BlockPlan {
        &self.plans[block]
    }
}

/// Checks the sets' counts and lengths and the joint count; the vertex count.
fn check_sets<J, W>(joints: &[J], weights: &[W], joint_count: usize) -> Result<usize, SkinningError>
where
    J: AsRef<[[u16; 4]]>,
    W: AsRef<[[f32; 4]]>,
{
    if joints.len() != weights.len() || joints.is_empty() {
        return Err(SkinningError::SetCountMismatch {
            joints: joints.len(),
            weights: weights.len(),
        });
    }
    if joint_count > usize::from(u16::MAX) + 1 {
        return Err(SkinningError::TooManyJoints(joint_count));
    }
    let vertex_count = joints[0].as_ref().len();
    for (j, w) in joints.iter().zip(weights) {
        for (stream, len) in [
            ("JOINTS_n", j.as_ref().len()),
            ("WEIGHTS_n", w.as_ref().len()),
        ] {
            if len != vertex_count {
                return Err(SkinningError::LengthMismatch {
                    stream,
                    len,
                    expected: vertex_count,
                });
            }
        }
    }
    Ok(vertex_count)
}

/// Appends one vertex's `entries` (renormalized, non-zero) as `groups` groups of four.
/// Padding slots reuse the first joint (its matrix is already in cache) with weight 0.
fn pack_vertex(entries: &[(u16, f32)], groups: usize, data: &mut Packed) {
    let pad = entries[0].0;
    match data {
        Packed::Wide(d) => {
            for g in 0..groups {
                let mut inf = Influence4 {
                    joints: [pad; 4],
                    weights: [0.0; 4],
                };
                for k in 0..4 {
                    if let Some(&(j, w)) = entries.get(g * 4 + k) {
                        inf.joints[k] = j;
                        inf.weights[k] = w;
                    }
                }
                d.push(inf);
            }
        }
        Packed::Compact(d) => {
            let q = unorm16_weights(entries);
            // Joints were checked against a count of at most 256, so they fit a byte.
            let byte = |j: u16| u8::try_from(j).unwrap_or(0);
            for g in 0..groups {
                let mut inf = Compact4 {
                    joints: [byte(pad); 4],
                    weights: [0; 4],
                };
                for k in 0..4 {
                    if let Some(&(j, _)) = entries.get(g * 4 + k) {
                        inf.joints[k] = byte(j);
                        inf.weights[k] = q[g * 4 + k];
                    }
                }
                d.push(inf);
            }
        }
    }
}

/// Weights summing to 1 as integers summing to exactly 65535 (largest remainder: each rounded
/// down, then the largest fractions rounded up), so every weight is within 1/65535 of its
/// value and the blend stays affine.
fn unorm16_weights(entries: &[(u16, f32)]) -> Vec<u16> {
    let scaled: Vec<f64> = entries.iter().map(|e| f64::from(e.1) * 65535.0).collect();
    let mut q: Vec<u32> = scaled
        .iter()
        .map(|&x| x.floor().min(65535.0) as u32)
        .collect();
    let sum: u32 = q.iter().sum();
    let mut by_fraction: Vec<usize> = (0..q.len()).collect();
    by_fraction.sort_by(|&a, &b| {
        let fa = scaled[a] - scaled[a].floor();
        let fb = scaled[b] - scaled[b].floor();
        fb.total_cmp(&fa)
    });
    if sum <= 65535 {
        for &i in by_fraction.iter().take((65535 - sum) as usize) {
            q[i] += 1;
        }
    } else if let Some(largest) = q.iter_mut().max() {
        // Float weights summing a little above 1 (by rounding) can floor to 65536.
        *largest -= sum - 65535;
    }
    q.into_iter().map(|x| x.min(65535) as u16).collect()
}

/// The influences of vertex `v` over all `JOINTS_n`/`WEIGHTS_n` sets, as the skinning formula
/// uses them (glTF 2.0 §3.7.3.3 "Skinned Mesh Attributes"): `out` is cleared, then receives
/// the non-zero `(joint, weight)` pairs in set order with the weights renormalized to sum 1,
/// or the single pair `(first JOINTS_0 joint, 1)` when the weights sum to zero or are not
/// finite. The one rule shared by [`Influences`] and the GPU back end's `PackedMesh`.
///
/// Errors with [`SkinningError::JointOutOfRange`] if a joint of `out` is `>= joint_count`
/// (joints with zero weight are not in `out`, so they are never checked). The caller has
/// checked that every set holds more than `v` vertices.
pub(crate) fn vertex_influences<J, W>(
    joints: &[J],
    weights: &[W],
    v: usize,
    joint_count: usize,
    out: &mut Vec<(u16, f32)>,
) -> Result<(), SkinningError>
where
    J: AsRef<[[u16; 4]]>,
    W: AsRef<[[f32; 4]]>,
{
    out.clear();
    let mut sum = 0.0f32;
    for (j, w) in joints.iter().zip(weights) {
        let (j, w) = (j.as_ref()[v], w.as_ref()[v]);
        for k in 0..4 {
            sum += w[k];
            if w[k] != 0.0 {
                out.push((j[k], w[k]));
            }
        }
    }
    if sum > 0.0 && sum.is_finite() {
        let inv = 1.0 / sum;
        for e in out.iter_mut() {
            e.1 *= inv;
        }
    } else {
        // Weights summing to zero: bind rigidly to the first JOINTS_0 joint.
        out.clear();
        out.push((joints[0].as_ref()[v][0], 1.0));
    }
    if let Some(&(joint, _)) = out.iter().find(|e| usize::from(e.0) >= joint_count) {
        return Err(SkinningError::JointOutOfRange {
            vertex: v,
            joint,
            joint_count,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ENCODINGS: [InfluenceEncoding; 2] = [InfluenceEncoding::Wide, InfluenceEncoding::Compact];

    fn with(
        j: &[Vec<[u16; 4]>],
        w: &[Vec<[f32; 4]>],
        joints: usize,
        encoding: InfluenceEncoding,
    ) -> Result<Influences, SkinningError> {
        let options = InfluenceOptions {
            encoding,
            sort_by_count: true,
        };
        Influences::with_options(j, w, joints, options)
    }

    fn one_set(j: [u16; 4], w: [f32; 4], joints: usize) -> Result<Influences, SkinningError> {
        Influences::new(&[vec![j]], &[vec![w]], joints)
    }

    /// How far a decoded weight may be from the renormalized float.
    fn tolerance(encoding: InfluenceEncoding) -> f32 {
        match encoding {
            InfluenceEncoding::Compact => UNORM16 + 1e-7,
            _ => 1e-6,
        }
    }

    #[test]
    fn weights_are_renormalized() {
        for encoding in ENCODINGS {
            for scale in [0.5f32, 2.0] {
                let w = [0.1 * scale, 0.2 * scale, 0.3 * scale, 0.4 * scale];
                let inf = with(&[vec![[0, 1, 2, 3]]], &[vec![w]], 4, encoding).unwrap();
                assert_eq!(inf.encoding(), encoding);
                let w = inf.group(0, 0).weights;
                let sum: f32 = w.iter().sum();
                assert!((sum - 1.0).abs() < 1e-6, "scale {scale}: {w:?}");
                assert!((w[3] - 0.4).abs() < tolerance(encoding), "{w:?}");
            }
        }
    }

    #[test]
    fn zero_sum_binds_to_first_joint() {
        let inf = one_set([2, 1, 0, 0], [0.0; 4], 3).unwrap();
        let d = inf.group(0, 0);
        assert_eq!(d.joints[0], 2);
        assert!((d.weights[0] - 1.0).abs() < 1e-6);
        assert_eq!(d.weights[1..], [0.0; 3]);
    }

    #[test]
    fn bad_joint_index_is_an_error() {
        assert_eq!(
            one_set([0, 5, 0, 0], [0.5, 0.5, 0.0, 0.0], 2),
            Err(SkinningError::JointOutOfRange {
                vertex: 0,
                joint: 5,
                joint_count: 2
            })
        );
        // Zero weight: never read, so not an error, and replaced by a valid index.
        let inf = one_set([0, 5, 0, 0], [1.0, 0.0, 0.0, 0.0], 2).unwrap();
        assert!(inf.group(0, 0).joints.iter().all(|&j| j < 2));
        // The zero-sum fallback joint must be valid too.
        assert!(one_set([7, 0, 0, 0], [0.0; 4], 2).is_err());
    }

    #[test]
    fn mismatched_sets_are_errors() {
        let j = vec![[0u16; 4]; 2];
        let w = vec![[1.0f32, 0.0, 0.0, 0.0]; 3];
        assert!(matches!(
            Influences::new(std::slice::from_ref(&j), &[w], 1),
            Err(SkinningError::LengthMismatch { .. })
        ));
        assert!(matches!(
            Influences::new(&[j.clone(), j], &[vec![[1.0f32; 4]; 2]], 1),
            Err(SkinningError::SetCountMismatch { .. })
        ));
    }

    #[test]
    fn eight_influences_use_two_groups_and_four_pack_into_one() {
        let j0 = vec![[0u16, 1, 2, 3], [0, 1, 0, 0]];
        let j1 = vec![[4u16, 5, 6, 7], [2, 3, 0, 0]];
        let w0 = vec![[0.125f32; 4], [0.25, 0.25, 0.0, 0.0]];
        let w1 = vec![[0.125f32; 4], [0.25, 0.25, 0.0, 0.0]];
        for encoding in ENCODINGS {
            let inf = with(
                &[j0.clone(), j1.clone()],
                &[w0.clone(), w1.clone()],
                8,
                encoding,
            )
            .unwrap();
            assert_eq!(inf.groups(), 2);
            // Second vertex: four non-zero influences spread over both sets, packed first;
            // stored before the first (fewer influences) but decoded by vertex.
            assert_eq!(inf.group(1, 0).joints, [0, 1, 2, 3]);
            assert_eq!(inf.group(1, 1).weights, [0.0; 4]);
            assert_eq!(inf.group(0, 1).joints, [4, 5, 6, 7]);
            assert_eq!(inf.influence_counts(), [0, 0, 0, 1, 1]);

            let w = vec![[0.5f32, 0.5, 0.0, 0.0]; 2];
            let inf = with(&[j0.clone(), j1.clone()], &[w.clone(), w], 8, encoding).unwrap();
            assert_eq!(inf.groups(), 1);
            let g = inf.group(0, 0);
            assert_eq!(g.joints, [0, 1, 4, 5]);
            for w in g.weights {
                assert!((w - 0.25).abs() < tolerance(encoding), "{g:?}");
            }
        }
    }

    #[test]
    fn unorm16_weights_sum_to_one_exactly() {
        for w in [
            vec![0.25f32; 4],
            vec![1.0 / 3.0; 3],
            vec![0.7, 0.2, 0.1],
            vec![0.5000001, 0.5],
            vec![0.999, 0.0005, 0.0005],
            vec![0.125; 8],
        ] {
            let entries: Vec<(u16, f32)> = w.iter().map(|&x| (0, x)).collect();
            let q = unorm16_weights(&entries);
            assert_eq!(q.iter().map(|&x| u32::from(x)).sum::<u32>(), 65535, "{w:?}");
            for (&q, &w) in q.iter().zip(&w) {
                assert!((f32::from(q) * UNORM16 - w).abs() <= UNORM16, "{w}: {q}");
            }
        }
    }

    /// Vertices with 1 to 6 influences in a shuffled order over several blocks: sorted runs
    /// per block, and every vertex decodes to its own influences in both encodings, with
    /// and without sorting.
    #[test]
    fn sorting_by_count_keeps_each_vertex_its_influences() {
        let n = 150;
        let counts: Vec<usize> = (0..n).map(|v| (v * 7 + v / 5) % 6 + 1).collect();
        let slot = |v: usize, k: usize| if k < counts[v] { 0.1 + k as f32 } else { 0.0 };
        let joints: Vec<Vec<[u16; 4]>> = (0..2)
            .map(|s| {
                (0..n)
                    .map(|v| [0, 1, 2, 3].map(|k| ((v + 4 * s + k) % 40) as u16))
                    .collect()
            })
            .collect();
        let weights: Vec<Vec<[f32; 4]>> = (0..2)
            .map(|s| {
                (0..n)
                    .map(|v| [0, 1, 2, 3].map(|k| slot(v, 4 * s + k)))
                    .collect()
            })
            .collect();
        for encoding in ENCODINGS {
            for sort_by_count in [false, true] {
                let options = InfluenceOptions {
                    encoding,
                    sort_by_count,
                };
                let inf = Influences::with_options(&joints, &weights, 40, options).unwrap();
                assert_eq!(inf.groups(), 2);
                let mut entries = Vec::new();
                for v in 0..n {
                    vertex_influences(&joints, &weights, v, 40, &mut entries).unwrap();
                    for (i, &(j, w)) in entries.iter().enumerate() {
                        let g = inf.group(v, i / 4);
                        assert_eq!(g.joints[i % 4], j, "vertex {v}");
                        assert!((g.weights[i % 4] - w).abs() < tolerance(encoding));
                    }
                }
                let runs = inf.influence_counts();
                assert_eq!(runs.iter().sum::<usize>(), n);
                if sort_by_count {
                    let expected = [1, 2, 3, 4].map(|c| counts.iter().filter(|&&x| x == c).count());
                    assert_eq!(runs[..4], expected);
                    assert!(inf.plans.iter().any(|p| p.sorted));
                } else {
                    // Every block of this mesh has a vertex with more than four.
                    assert_eq!(runs, [0, 0, 0, 0, n]);
                    assert!(inf.plans.iter().all(|p| !p.sorted));
                }
            }
        }
    }

    #[test]
    fn more_than_256_joints_stay_wide() {
        let j = vec![vec![[300u16, 0, 0, 0]]];
        let w = vec![vec![[1.0f32, 0.0, 0.0, 0.0]]];
        let inf = with(&j, &w, 301, InfluenceEncoding::Compact).unwrap();
        assert_eq!(inf.encoding(), InfluenceEncoding::Wide);
        assert_eq!(inf.group(0, 0).joints[0], 300);
        let inf = Influences::new(&j, &w, 256 + 45).unwrap();
        assert_eq!(inf.encoding(), InfluenceEncoding::Wide);
    }
}
