//! The core sampler: clip data and a time in, node transforms and morph weights out.
//!
//! No ECS here. [`RuntimeClip`] is the sampling-friendly form of an [`AnimationClip`](sinew_scene::AnimationClip), built
//! once per clip and shared (`Arc`) by every instance; [`SamplingCursor`] is the small
//! per-instance state that makes playback O(1) amortized per keyframe array.
//!
//! Layout, chosen for the loop that reads it:
//! * keyframe times stay one array per glTF input accessor (channels that share an input share
//!   it), and the keyframe interval and its fraction `u` are found **once per time array**
//!   per sample, not once per channel;
//! * channels are grouped by path (translation, rotation, scale, weights), and the values of
//!   each group are one contiguous typed array (`Vec3A` / `Quat` / `f32`), so the inner loops
//!   have no dispatch on the path and no per-sample allocation.

//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | [`RuntimeClip`]'s layout, [`SamplingCursor`], [`RuntimeClip::sample`] |
//! | `build.rs` | [`RuntimeClip::new`]: validation, channels grouped by path, LINEAR rotations in quads |
//! | `interpolate.rs` | the keyframe search and the STEP / LINEAR / CUBICSPLINE evaluation |
//! | `slerp.rs` | [`slerp`] and the four-lane slerp of a rotation quad |

mod build;
mod interpolate;
#[cfg(test)]
mod quad_tests;
mod slerp;
#[cfg(test)]
mod tests;

use glam::{Quat, Vec3A, Vec4};
use sinew_scene::{Interpolation, TargetPath, Transform};

use crate::AnimationError;
use interpolate::{eval_quat, eval_vec3, eval_weights, locate};
pub use slerp::slerp;
use slerp::slerp_quad;

/// One channel of translation, rotation or scale in a [`RuntimeClip`].
#[derive(Clone, Copy, Debug)]
struct Track {
    node: u32,
    times: u32,
    /// First element of this channel in the group's value array.
    start: u32,
    interpolation: Interpolation,
}

/// One morph-weights channel in a [`RuntimeClip`].
#[derive(Clone, Copy, Debug)]
struct WeightsTrack {
    times: u32,
    start: u32,
    components: u32,
    /// Where this channel's weights go in the clip's weight output.
    offset: u32,
    interpolation: Interpolation,
}

/// Where a clip writes the morph weights of one node in its weight output (see
/// [`RuntimeClip::weight_targets`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WeightTarget {
    /// The glTF node index.
    pub node: usize,
    /// First weight of this node in the weight output.
    pub offset: usize,
    /// Number of weights (the node's morph target count).
    pub len: usize,
}

/// The keyframe interval containing a time, for one time array.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Segment {
    k0: u32,
    k1: u32,
    /// `(t - t_k0) / t_d`, in `[0, 1)`; exactly 0 at a key and when clamped.
    u: f32,
    /// Interval length `t_d = t_k1 - t_k0` (0 when clamped).
    td: f32,
}

/// An [`AnimationClip`](sinew_scene::AnimationClip) prepared for sampling: validated, channels grouped by path, values as
/// typed contiguous arrays. Build it once per clip ([`RuntimeClip::new`]) and share it.
///
/// ```
/// use sinew_animation::RuntimeClip;
/// use sinew_scene::{AnimationClip, Channel, Interpolation, TargetPath, Transform};
///
/// let clip = AnimationClip {
///     markers: Vec::new(),
///     name: Some("slide".into()),
///     duration: 2.0,
///     times: vec![vec![0.0, 2.0]],
///     channels: vec![Channel {
///         target_node: 0,
///         path: TargetPath::Translation,
///         interpolation: Interpolation::Linear,
///         times: 0,
///         values: vec![0.0, 0.0, 0.0, 4.0, 0.0, 0.0],
///         components: 3,
///     }],
/// };
/// let runtime = RuntimeClip::new(&clip).unwrap();
/// let mut cursor = runtime.cursor();
/// let mut pose = vec![Transform::IDENTITY; runtime.node_count()];
/// runtime.sample(0.5, &mut cursor, &mut pose, &mut []).unwrap();
/// assert_eq!(pose[0].translation.x, 1.0);
/// ```
#[derive(Clone, Debug)]
pub struct RuntimeClip {
    name: Option<String>,
    duration: f32,
    times: Vec<Box<[f32]>>,
    translations: Vec<Track>,
    rotations: Vec<Track>,
    scales: Vec<Track>,
    weights: Vec<WeightsTrack>,
    /// Translation then scale values, each channel contiguous.
    vec3_values: Vec<Vec3A>,
    quat_values: Vec<Quat>,
    weight_values: Vec<f32>,
    weight_targets: Vec<WeightTarget>,
    weights_len: usize,
    node_count: usize,
    channel_count: usize,
    /// LINEAR rotations, four channels sharing a time array per quad (see [`RotationQuad`]).
    quads: Vec<RotationQuad>,
    quad_keys: Vec<QuadKey>,
}

/// Four LINEAR rotation channels that share one time array, sampled together with one SIMD
/// lane per channel. A group whose size is not a multiple of 4 repeats its last channel
/// (writing the same value twice is harmless).
#[derive(Clone, Copy, Debug)]
struct RotationQuad {
    times: u32,
    nodes: [u32; 4],
    /// Index in `quad_keys` of key 0.
    start: u32,
}

/// One keyframe of a [`RotationQuad`], in structure-of-arrays form, with the interval that
/// starts there precomputed for slerp.
///
/// Slerp from `a` to `b` (after the shorter-arc flip of `b`) can be written
/// `a cos(uθ) + c sin(uθ)`, where `θ` is the angle between them and `c` is the unit
/// quaternion orthogonal to `a` in the plane of `a` and `b`: `c = (b − a cos θ) / sin θ`.
/// `θ` and `c` depend only on the two keys, so they are computed once, in `f64`, at build
/// time (`θ = atan2(|b − a (a·b)|, a·b)`, accurate also for tiny angles); sampling then
/// needs only `sin`/`cos` of `uθ ∈ [0, π/2]`, evaluated by polynomials accurate to `f32`
/// rounding. Keys that are equal or parallel get `c = 0, θ = 0` (the result is `a`).
#[derive(Clone, Copy, Debug)]
struct QuadKey {
    /// Key value rows: x, y, z, w of the 4 lanes.
    a: [Vec4; 4],
    /// Orthogonal complement rows (zero at the last key).
    c: [Vec4; 4],
    theta: Vec4,
    /// Every lane's `θ ≤ 0.25`: a shorter polynomial suffices.
    small: bool,
}

/// Per-instance sampling state for one [`RuntimeClip`]: the last keyframe found in each time
/// array, so that playback which advances time continues from there (O(1) amortized) instead
/// of searching; a jump falls back to a binary search.
#[derive(Clone, Debug, Default)]
pub struct SamplingCursor {
    // Boxed slices, not `Vec`s (their length never changes): two words each, which keeps
    // `PlayingClip` small enough to hold its event state beside its play head.
    keys: Box<[u32]>,
    segments: Box<[Segment]>,
}

impl SamplingCursor {
    /// Forgets the remembered keyframes (the next sample searches from the start).
    pub fn reset(&mut self) {
        self.keys.iter_mut().for_each(|k| *k = 0);
    }
}

/// A rotation key (`is_value`) normalized by the loader's rule, a CUBICSPLINE tangent as is.
fn normalized_key(q: &[f32], is_value: bool) -> Quat {
    let q = [q[0], q[1], q[2], q[3]];
    Quat::from_array(if is_value {
        sinew_scene::normalize_rotation_key(q)
    } else {
        q
    })
}

fn to_u32(n: usize) -> Result<u32, AnimationError> {
    u32::try_from(n).map_err(|_| AnimationError::TooLarge)
}

impl RuntimeClip {
    /// The glTF name of the clip.
    pub fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }

    /// Length in seconds: the latest keyframe time over all channels (glTF 2.0 §3.11).
    pub fn duration(&self) -> f32 {
        self.duration
    }

    /// One more than the largest target node index: the pose slice length [`Self::sample`]
    /// needs.
    pub fn node_count(&self) -> usize {
        self.node_count
    }

    /// Number of channels sampled per call (morph-weights channels with no targets excluded).
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// Length of the weight output [`Self::sample`] needs.
    pub fn weights_len(&self) -> usize {
        self.weights_len
    }

    /// Where each morph-weights channel writes in the weight output, in channel order.
    pub fn weight_targets(&self) -> &[WeightTarget] {
        &self.weight_targets
    }

    /// Nodes whose translation, rotation, scale this clip animates, as
    /// `(node, path)` pairs (weights: see [`Self::weight_targets`]).
    pub fn transform_targets(&self) -> impl Iterator<Item = (usize, TargetPath)> + '_ {
        let t = self
            .translations
            .iter()
            .map(|t| (t.node as usize, TargetPath::Translation));
        let r = self
            .rotations
            .iter()
            .map(|t| t.node)
            .chain(self.quads.iter().flat_map(|q| q.nodes))
            .map(|n| (n as usize, TargetPath::Rotation));
        let s = self
            .scales
            .iter()
            .map(|t| (t.node as usize, TargetPath::Scale));
        t.chain(r).chain(s)
    }

    /// A fresh cursor for sampling this clip.
    pub fn cursor(&self) -> SamplingCursor {
        SamplingCursor {
            keys: vec![0; self.times.len()].into_boxed_slice(),
            segments: vec![Segment::default(); self.times.len()].into_boxed_slice(),
        }
    }

    /// Samples every channel at `time` (seconds; not clamped to the duration, each channel holds
    /// its first value before its first keyframe and its last after its last), writing the
    /// animated properties into `pose[node]` and the morph weights into `weights` (layout:
    /// [`Self::weight_targets`]). Properties no channel animates are left as they are, so
    /// fill `pose` with the rest pose first to sample "from the rest pose".
    ///
    /// `cursor` must come from [`Self::cursor`] of this clip; it makes time that advances
    /// between calls O(1) amortized per time array, any other time costs a binary search.
    ///
    /// Errors: `pose` shorter than [`Self::node_count`], `weights` shorter than
    /// [`Self::weights_len`], or a cursor of another clip layout.
    pub fn sample(
        &self,
        time: f32,
        cursor: &mut SamplingCursor,
        pose: &mut [Transform],
        weights: &mut [f32],
    ) -> Result<(), AnimationError> {
        if pose.len() < self.node_count {
            return Err(AnimationError::OutputTooSmall {
                what: "pose",
                needed: self.node_count,
                found: pose.len(),
            });
        }
        if weights.len() < self.weights_len {
            return Err(AnimationError::OutputTooSmall {
                what: "weights",
                needed: self.weights_len,
                found: weights.len(),
            });
        }
        if cursor.keys.len() != self.times.len() || cursor.segments.len() != self.times.len() {
            return Err(AnimationError::CursorMismatch);
        }
        for ((times, key), seg) in self
            .times
            .iter()
            .zip(cursor.keys.iter_mut())
            .zip(cursor.segments.iter_mut())
        {
            *seg = locate(times, time, key);
        }
        let segs = &cursor.segments[..];
        let tv = &self.vec3_values[..];
        for tr in &self.translations {
            let s = segs[tr.times as usize];
            pose[tr.node as usize].translation = eval_vec3(tr, tv, s).into();
        }
        for tr in &self.scales {
            let s = segs[tr.times as usize];
            pose[tr.node as usize].scale = eval_vec3(tr, tv, s).into();
        }
        let qv = &self.quat_values[..];
        for quad in &self.quads {
            let s = segs[quad.times as usize];
            let key = &self.quad_keys[(quad.start + s.k0) as usize];
            let r = slerp_quad(key, s.u);
            for (&node, q) in quad.nodes.iter().zip(r) {
                pose[node as usize].rotation = q;
            }
        }
        for tr in &self.rotations {
            let s = segs[tr.times as usize];
            pose[tr.node as usize].rotation = eval_quat(tr, qv, s);
        }
        for tr in &self.weights {
            let s = segs[tr.times as usize];
            let n = tr.components as usize;
            let out = &mut weights[tr.offset as usize..tr.offset as usize + n];
            let v = &self.weight_values[tr.start as usize..];
            eval_weights(tr.interpolation, v, n, s, out);
        }
        Ok(())
    }
}
