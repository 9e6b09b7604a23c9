//! The core sampler: clip data and a time in, node transforms and morph weights out.
//!
//! No ECS here. [`RuntimeClip`] is the sampling-friendly form of an [`AnimationClip`], built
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

use glam::{Quat, Vec3A, Vec4};
use sinew_scene::{AnimationClip, Interpolation, TargetPath, Transform};

use crate::AnimationError;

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

/// An [`AnimationClip`] prepared for sampling: validated, channels grouped by path, values as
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
    keys: Vec<u32>,
    segments: Vec<Segment>,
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
    /// Validates `clip` and builds its runtime form.
    ///
    /// Rejects what the loader rejects: a channel naming a missing time array, an empty or
    /// non-finite time array, one that is not strictly increasing (zero-length intervals), an
    /// element size that does not fit the path (3 for translation/scale, 4 for rotation), a
    /// value count other than keys × elements per key × components, a value that is not
    /// finite, and a second channel for the same node and path. Rotation keyframe values are
    /// normalized as the loader normalizes them, so a clip built in code samples like the same
    /// clip loaded from a file.
    pub fn new(clip: &AnimationClip) -> Result<Self, AnimationError> {
        for (i, times) in clip.times.iter().enumerate() {
            if times.is_empty() {
                return Err(AnimationError::BadTimes {
                    times: i,
                    reason: "no keyframes",
                });
            }
            if times.iter().any(|t| !t.is_finite()) {
                return Err(AnimationError::BadTimes {
                    times: i,
                    reason: "not finite",
                });
            }
            if times.windows(2).any(|w| w[0] >= w[1]) {
                return Err(AnimationError::BadTimes {
                    times: i,
                    reason: "not strictly increasing",
                });
            }
            to_u32(times.len())?;
        }
        to_u32(clip.times.len())?;
        let mut rc = RuntimeClip {
            name: clip.name.clone(),
            duration: 0.0,
            times: clip
                .times
                .iter()
                .map(|t| t.clone().into_boxed_slice())
                .collect(),
            translations: Vec::new(),
            rotations: Vec::new(),
            scales: Vec::new(),
            weights: Vec::new(),
            vec3_values: Vec::new(),
            quat_values: Vec::new(),
            weight_values: Vec::new(),
            weight_targets: Vec::new(),
            weights_len: 0,
            node_count: 0,
            channel_count: 0,
            quads: Vec::new(),
            quad_keys: Vec::new(),
        };
        // Translations first, then scales, so each group's values are contiguous.
        for pass in [
            TargetPath::Translation,
            TargetPath::Scale,
            TargetPath::Rotation,
            TargetPath::Weights,
        ] {
            for (ci, ch) in clip
                .channels
                .iter()
                .enumerate()
                .filter(|(_, c)| c.path == pass)
            {
                let Some(times) = clip.times.get(ch.times) else {
                    return Err(AnimationError::BadTimesIndex {
                        channel: ci,
                        times: ch.times,
                        count: clip.times.len(),
                    });
                };
                let want = match ch.path {
                    TargetPath::Translation | TargetPath::Scale => Some(3),
                    TargetPath::Rotation => Some(4),
                    TargetPath::Weights => None,
                };
                if want.is_some_and(|w| w != ch.components) {
                    return Err(AnimationError::BadComponents {
                        channel: ci,
                        path: ch.path,
                        components: ch.components,
                    });
                }
                let expected = times
                    .len()
                    .checked_mul(ch.elements_per_key())
                    .and_then(|n| n.checked_mul(ch.components))
                    .ok_or(AnimationError::TooLarge)?;
                if ch.values.len() != expected {
                    return Err(AnimationError::BadValueCount {
                        channel: ci,
                        expected,
                        found: ch.values.len(),
                    });
                }
                if let Some(k) = ch.values.iter().position(|v| !v.is_finite()) {
                    return Err(AnimationError::NotFinite {
                        channel: ci,
                        value: k,
                    });
                }
                if let Some(first) = clip.channels[..ci]
                    .iter()
                    .position(|c| c.target_node == ch.target_node && c.path == ch.path)
                {
                    return Err(AnimationError::DuplicateChannel {
                        channel: ci,
                        first,
                        node: ch.target_node,
                        path: ch.path,
                    });
                }
                let node = to_u32(ch.target_node)?;
                rc.node_count = rc.node_count.max(ch.target_node + 1);
                rc.duration = rc.duration.max(*times.last().unwrap_or(&0.0));
                rc.channel_count += 1;
                let times_idx = ch.times as u32;
                match ch.path {
                    TargetPath::Translation | TargetPath::Scale => {
                        let track = Track {
                            node,
                            times: times_idx,
                            start: to_u32(rc.vec3_values.len())?,
                            interpolation: ch.interpolation,
                        };
                        rc.vec3_values
                            .extend(ch.values.chunks_exact(3).map(Vec3A::from_slice));
                        if ch.path == TargetPath::Translation {
                            rc.translations.push(track);
                        } else {
                            rc.scales.push(track);
                        }
                    }
                    TargetPath::Rotation => {
                        rc.rotations.push(Track {
                            node,
                            times: times_idx,
                            start: to_u32(rc.quat_values.len())?,
                            interpolation: ch.interpolation,
                        });
                        let per_key = ch.elements_per_key();
                        rc.quat_values.extend(
                            ch.values
                                .chunks_exact(4)
                                .enumerate()
                                .map(|(e, q)| normalized_key(q, per_key == 1 || e % 3 == 1)),
                        );
                    }
                    TargetPath::Weights => {
                        if ch.components == 0 {
                            continue;
                        }
                        let offset = rc.weights_len;
                        rc.weights.push(WeightsTrack {
                            times: times_idx,
                            start: to_u32(rc.weight_values.len())?,
                            components: to_u32(ch.components)?,
                            offset: to_u32(offset)?,
                            interpolation: ch.interpolation,
                        });
                        rc.weight_values.extend_from_slice(&ch.values);
                        rc.weight_targets.push(WeightTarget {
                            node: ch.target_node,
                            offset,
                            len: ch.components,
                        });
                        rc.weights_len += ch.components;
                        to_u32(rc.weights_len)?;
                    }
                }
            }
        }
        to_u32(rc.vec3_values.len())?;
        to_u32(rc.quat_values.len())?;
        rc.build_quads()?;
        Ok(rc)
    }

    /// Moves the LINEAR rotation channels into [`RotationQuad`]s.
    fn build_quads(&mut self) -> Result<(), AnimationError> {
        let (mut linear, other): (Vec<Track>, Vec<Track>) = self
            .rotations
            .iter()
            .partition(|t| t.interpolation == Interpolation::Linear);
        self.rotations = other;
        // Group by time array (stable, so glTF order is kept within a group).
        linear.sort_by_key(|t| t.times);
        for group in linear.chunk_by(|a, b| a.times == b.times) {
            for chunk in group.chunks(4) {
                let lane = |i: usize| chunk[i.min(chunk.len() - 1)];
                let lanes = [lane(0), lane(1), lane(2), lane(3)];
                let n = self.times[chunk[0].times as usize].len();
                self.quads.push(RotationQuad {
                    times: chunk[0].times,
                    nodes: lanes.map(|t| t.node),
                    start: to_u32(self.quad_keys.len())?,
                });
                for k in 0..n {
                    let mut key = QuadKey {
                        a: [Vec4::ZERO; 4],
                        c: [Vec4::ZERO; 4],
                        theta: Vec4::ZERO,
                        small: false,
                    };
                    let mut theta = [0.0f32; 4];
                    for (l, t) in lanes.iter().enumerate() {
                        let a = self.quat_values[(t.start as usize) + k];
                        for (row, v) in key.a.iter_mut().zip(a.to_array()) {
                            row[l] = v;
                        }
                        if k + 1 < n {
                            let b = self.quat_values[(t.start as usize) + k + 1];
                            let (c, th) = slerp_plane(a, b);
                            for (row, v) in key.c.iter_mut().zip(c) {
                                row[l] = v;
                            }
                            theta[l] = th;
                        }
                    }
                    key.theta = Vec4::from_array(theta);
                    key.small = theta.iter().all(|&t| t <= 0.25);
                    self.quad_keys.push(key);
                }
            }
        }
        Ok(())
    }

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
            keys: vec![0; self.times.len()],
            segments: vec![Segment::default(); self.times.len()],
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

/// Finds the keyframe interval of `t` in `times` (non-empty, strictly increasing), starting
/// from the remembered key `*key` (and updating it).
///
/// Before the first key and after the last, the segment is clamped (`k0 = k1`, `u = 0`),
/// which makes every interpolation return that key's value exactly (glTF 2.0 §3.11: "the
/// first / last value is used").
#[inline]
fn locate(times: &[f32], t: f32, key: &mut u32) -> Segment {
    let last = times.len() - 1;
    // `!(t > first)` also catches NaN, which thus samples the first key.
    if t.is_nan() || t <= times[0] {
        *key = 0;
        return Segment::default();
    }
    if t >= times[last] {
        *key = last as u32;
        return Segment {
            k0: last as u32,
            k1: last as u32,
            u: 0.0,
            td: 0.0,
        };
    }
    // Here times[0] < t < times[last], so the answer k satisfies 0 <= k < last.
    let mut k = (*key as usize).min(last - 1);
    if times[k] <= t {
        if t >= times[k + 1] {
            k += 1; // k + 1 < last, because t < times[last]
            if t >= times[k + 1] {
                k = times.partition_point(|&x| x <= t) - 1;
            }
        }
    } else {
        // t < times[k] with k >= 1 (t > times[0]): playing backwards.
        k -= 1;
        if t < times[k] {
            k = times.partition_point(|&x| x <= t) - 1;
        }
    }
    *key = k as u32;
    let t0 = times[k];
    let td = times[k + 1] - t0;
    Segment {
        k0: k as u32,
        k1: k as u32 + 1,
        u: (t - t0) / td,
        td,
    }
}

/// Hermite basis of glTF 2.0 Appendix C for `u`:
/// `(2u³-3u²+1, u³-2u²+u, -2u³+3u², u³-u²)`.
#[inline(always)]
fn hermite_basis(u: f32) -> (f32, f32, f32, f32) {
    let u2 = u * u;
    let u3 = u2 * u;
    (
        2.0 * u3 - 3.0 * u2 + 1.0,
        u3 - 2.0 * u2 + u,
        -2.0 * u3 + 3.0 * u2,
        u3 - u2,
    )
}

#[inline(always)]
fn eval_vec3(tr: &Track, values: &[Vec3A], s: Segment) -> Vec3A {
    let v = &values[tr.start as usize..];
    match tr.interpolation {
        Interpolation::Step => v[s.k0 as usize],
        // glam's lerp is `a * (1 - u) + b * u`: exactly `a` at u = 0.
        Interpolation::Linear => v[s.k0 as usize].lerp(v[s.k1 as usize], s.u),
        Interpolation::CubicSpline => {
            // Key layout [in-tangent a, value v, out-tangent b] (Appendix C).
            let (k0, k1) = (3 * s.k0 as usize, 3 * s.k1 as usize);
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            v[k0 + 1] * h00 + v[k0 + 2] * (s.td * h10) + v[k1 + 1] * h01 + v[k1] * (s.td * h11)
        }
    }
}

#[inline(always)]
fn eval_quat(tr: &Track, values: &[Quat], s: Segment) -> Quat {
    let v = &values[tr.start as usize..];
    match tr.interpolation {
        Interpolation::Step => v[s.k0 as usize],
        Interpolation::Linear => {
            if s.u == 0.0 {
                // Exactly on a key, or clamped: the (load-normalized) key as is.
                v[s.k0 as usize]
            } else {
                slerp(v[s.k0 as usize], v[s.k1 as usize], s.u)
            }
        }
        Interpolation::CubicSpline => {
            let (k0, k1) = (3 * s.k0 as usize, 3 * s.k1 as usize);
            if s.u == 0.0 {
                return v[k0 + 1];
            }
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            let q: Vec4 = Vec4::from(v[k0 + 1]) * h00
                + Vec4::from(v[k0 + 2]) * (s.td * h10)
                + Vec4::from(v[k1 + 1]) * h01
                + Vec4::from(v[k1]) * (s.td * h11);
            // Appendix C: the spline result is normalized before use.
            Quat::from_vec4(q.normalize_or(Vec4::W))
        }
    }
}

#[inline(always)]
fn eval_weights(interp: Interpolation, v: &[f32], n: usize, s: Segment, out: &mut [f32]) {
    match interp {
        Interpolation::Step => {
            out.copy_from_slice(&v[s.k0 as usize * n..][..n]);
        }
        Interpolation::Linear => {
            let a = &v[s.k0 as usize * n..][..n];
            let b = &v[s.k1 as usize * n..][..n];
            let u = s.u;
            for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
                *o = a * (1.0 - u) + b * u;
            }
        }
        Interpolation::CubicSpline => {
            // Per key: n in-tangents, n values, n out-tangents.
            let k0 = &v[s.k0 as usize * 3 * n..][..3 * n];
            let k1 = &v[s.k1 as usize * 3 * n..][..3 * n];
            let (h00, h10, h01, h11) = hermite_basis(s.u);
            let (h10, h11) = (s.td * h10, s.td * h11);
            for (i, o) in out.iter_mut().enumerate() {
                *o = h00 * k0[n + i] + h10 * k0[2 * n + i] + h01 * k1[n + i] + h11 * k1[i];
            }
        }
    }
}

/// Below this `|q0 · q1|` (keys more than ~91° of rotation apart) [`slerp`] evaluates
/// `sin`/`acos` exactly; above it, the polynomial of Eberly, which is accurate there to
/// ~1e-8 (below `f32` precision).
const POLY_MIN_DOT: f32 = 0.7;

/// Spherical linear interpolation along the shorter arc, normalized
/// (glTF 2.0 §3.11, Appendix C: `a = acos|d|`, `s = sign(d)`).
///
/// `a` and `b` should be unit quaternions. When `a · b < 0`, `-b` is used (the same rotation
/// on the shorter arc). For keys closer than ~91° of rotation (`|a · b| ≥ 0.7`, nearly all
/// keyframe pairs) the `sin(tθ)/sin θ` weights come from D. Eberly's polynomial ("A Fast and
/// Accurate Algorithm for Computing SLERP", JGT 2011; 6 terms, error ≤ 1.1e-8 on that range)
/// instead of `acos`/`sin`: it needs no division, and as `θ → 0` it turns continuously into
/// linear interpolation, which is the usual nlerp fallback for nearly parallel
/// quaternions without a branch. Farther apart keys use `acos`/`sin` directly (there
/// `sin θ > 0.7`, so the division is well-conditioned). The result is normalized, as the
/// Khronos sample viewer does.
#[inline]
pub fn slerp(a: Quat, b: Quat, t: f32) -> Quat {
    let mut x = a.dot(b);
    let b = if x < 0.0 {
        x = -x;
        -b
    } else {
        b
    };
    let (ca, cb) = if x >= POLY_MIN_DOT {
        eberly_weights(x, t)
    } else {
        let theta = x.acos();
        let inv = 1.0 / theta.sin();
        (((1.0 - t) * theta).sin() * inv, (t * theta).sin() * inv)
    };
    let q = Vec4::from(a) * ca + Vec4::from(b) * cb;
    Quat::from_vec4(q.normalize_or(Vec4::from(a)))
}

/// `θ` and the unit `c ⊥ a` of [`QuadKey`] for the keys `a`, `b` (shorter arc), in `f64`.
fn slerp_plane(a: Quat, b: Quat) -> ([f32; 4], f32) {
    let a = a.to_array().map(f64::from);
    let mut b = b.to_array().map(f64::from);
    let mut d: f64 = (0..4).map(|i| a[i] * b[i]).sum();
    if d < 0.0 {
        d = -d;
        b = b.map(|x| -x);
    }
    let c: Vec<f64> = (0..4).map(|i| b[i] - a[i] * d).collect();
    let len = c.iter().map(|x| x * x).sum::<f64>().sqrt();
    if len.is_nan() || len <= 0.0 || len.is_infinite() {
        return ([0.0; 4], 0.0);
    }
    let theta = len.atan2(d);
    ([0, 1, 2, 3].map(|i| (c[i] / len) as f32), theta as f32)
}

/// Samples the four lanes of a [`RotationQuad`] at fraction `u` of the interval starting at
/// `key`: `normalize(a cos(uθ) + c sin(uθ))`, exactly `a` when `u = 0`.
#[inline(always)]
fn slerp_quad(key: &QuadKey, u: f32) -> [Quat; 4] {
    use glam::Mat4;
    let [ax, ay, az, aw] = key.a;
    if u == 0.0 {
        let r = Mat4::from_cols(ax, ay, az, aw).transpose();
        return [r.x_axis, r.y_axis, r.z_axis, r.w_axis].map(Quat::from_vec4);
    }
    let [cx, cy, cz, cw] = key.c;
    let phi = key.theta * u; // in [0, θ] ⊂ [0, π/2]
    let p2 = phi * phi;
    let (sin, cos) = if key.small {
        // θ ≤ 0.25 in all lanes (typical for neighbouring keys): Taylor to φ⁵ / φ⁶,
        // truncation error < 1.3e-8 / 4e-10.
        (
            phi * (Vec4::ONE + p2 * (-1.0 / 6.0 + p2 * (1.0 / 120.0 + p2 * (-1.0 / 5040.0)))),
            Vec4::ONE
                + p2 * (-0.5 + p2 * (1.0 / 24.0 + p2 * (-1.0 / 720.0 + p2 * (1.0 / 40_320.0)))),
        )
    } else {
        // Taylor to φ¹¹ / φ¹²: truncation error < 6e-8 / 7e-9 on [0, π/2].
        (
            phi * (Vec4::ONE
                + p2 * (-1.0 / 6.0
                    + p2 * (1.0 / 120.0
                        + p2 * (-1.0 / 5040.0
                            + p2 * (1.0 / 362_880.0 + p2 * (-1.0 / 39_916_800.0)))))),
            Vec4::ONE
                + p2 * (-0.5
                    + p2 * (1.0 / 24.0
                        + p2 * (-1.0 / 720.0
                            + p2 * (1.0 / 40_320.0
                                + p2 * (-1.0 / 3_628_800.0 + p2 * (1.0 / 479_001_600.0)))))),
        )
    };
    // a and c are orthonormal (c to f32 rounding, a normalized at load), so
    // |a cos + c sin| = 1 within ~2e-7: the result is already normalized; dividing by its
    // length would only add a long sqrt/div dependency chain for a sub-ulp-scale change.
    let r = Mat4::from_cols(
        ax * cos + cx * sin,
        ay * cos + cy * sin,
        az * cos + cz * sin,
        aw * cos + cw * sin,
    )
    .transpose();
    [r.x_axis, r.y_axis, r.z_axis, r.w_axis].map(Quat::from_vec4)
}

const EBERLY_MU: f32 = 1.154;
const EBERLY_U: [f32; 6] = [
    1.0 / 3.0,
    1.0 / 10.0,
    1.0 / 21.0,
    1.0 / 36.0,
    1.0 / 55.0,
    EBERLY_MU / 78.0,
];
const EBERLY_V: [f32; 6] = [
    1.0 / 3.0,
    2.0 / 5.0,
    3.0 / 7.0,
    4.0 / 9.0,
    5.0 / 11.0,
    EBERLY_MU * 6.0 / 13.0,
];

/// `(sin((1-t)θ)/sin θ, sin(tθ)/sin θ)` for `cos θ = x`, by Eberly's polynomial
/// `c(t) = t · (1 + b₁(1 + b₂(1 + …)))`, `bᵢ = (uᵢ t² − vᵢ)(x − 1)`, `uᵢ = 1/(i(2i+1))`,
/// `vᵢ = i/(2i+1)`, the last term scaled by μ (fitted for 6 terms on `x ∈ [0.7, 1]`).
#[inline(always)]
fn eberly_weights(x: f32, t: f32) -> (f32, f32) {
    const U: [f32; 6] = EBERLY_U;
    const V: [f32; 6] = EBERLY_V;
    let d = 1.0 - t;
    // Two lanes at once: x = weight of b (parameter t), y = weight of a (parameter 1 - t).
    let p = Vec4::new(t, d, 0.0, 0.0);
    let sq = p * p;
    let xm1 = Vec4::splat(x - 1.0);
    let mut acc = Vec4::ONE;
    let mut i = 6;
    while i > 0 {
        i -= 1;
        acc = Vec4::ONE + (sq * U[i] - Vec4::splat(V[i])) * xm1 * acc;
    }
    let c = p * acc;
    (c.y, c.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use sinew_scene::Channel;
    use std::f32::consts::PI;

    fn exact_slerp(a: Quat, b: Quat, t: f32) -> Quat {
        // float64 reference of the spec formula (shorter arc).
        let (a, mut b) = (a.to_array().map(f64::from), b.to_array().map(f64::from));
        let mut d: f64 = (0..4).map(|i| a[i] * b[i]).sum();
        if d < 0.0 {
            d = -d;
            b = b.map(|x| -x);
        }
        let th = d.min(1.0).acos();
        let (ca, cb) = if th < 1e-12 {
            (1.0 - t as f64, t as f64)
        } else {
            (
                ((1.0 - t as f64) * th).sin() / th.sin(),
                (t as f64 * th).sin() / th.sin(),
            )
        };
        let q: Vec<f64> = (0..4).map(|i| a[i] * ca + b[i] * cb).collect();
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        Quat::from_xyzw(
            (q[0] / n) as f32,
            (q[1] / n) as f32,
            (q[2] / n) as f32,
            (q[3] / n) as f32,
        )
    }

    fn clip1(
        path: TargetPath,
        interp: Interpolation,
        times: Vec<f32>,
        values: Vec<f32>,
    ) -> RuntimeClip {
        let components = match path {
            TargetPath::Rotation => 4,
            TargetPath::Weights => {
                values.len()
                    / times.len()
                    / if interp == Interpolation::CubicSpline {
                        3
                    } else {
                        1
                    }
            }
            _ => 3,
        };
        RuntimeClip::new(&AnimationClip {
            markers: Vec::new(),
            name: None,
            duration: *times.last().unwrap(),
            times: vec![times],
            channels: vec![Channel {
                target_node: 0,
                path,
                interpolation: interp,
                times: 0,
                values,
                components,
            }],
        })
        .unwrap()
    }

    fn sample_t(c: &RuntimeClip, t: f32) -> Transform {
        let mut pose = vec![Transform::IDENTITY; c.node_count()];
        let mut w = vec![0.0; c.weights_len()];
        c.sample(t, &mut c.cursor(), &mut pose, &mut w).unwrap();
        pose[0]
    }

    #[test]
    fn slerp_matches_float64_reference_everywhere() {
        let mut worst = 0.0f32;
        for i in 0..200 {
            let ang = i as f32 / 199.0 * 2.0 * PI; // up to a full turn apart
            let a = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 0.2);
            let axis = Vec3::new(0.2, 1.0, -0.4).normalize();
            let b = a * Quat::from_axis_angle(axis, ang);
            for j in 0..=20 {
                let t = j as f32 / 20.0;
                let got = slerp(a, b, t);
                let want = exact_slerp(a, b, t);
                worst = worst.max((got - want).length().min((got + want).length()));
            }
        }
        assert!(worst < 2e-6, "worst {worst}");
    }

    #[test]
    fn slerp_takes_the_shorter_arc_for_q_and_minus_q_neighbours() {
        let a = Quat::from_rotation_z(0.2);
        let b = -Quat::from_rotation_z(0.6); // same rotation as +, stored negated
        let mid = slerp(a, b, 0.5);
        let want = Quat::from_rotation_z(0.4);
        assert!(mid.dot(want).abs() > 1.0 - 1e-6, "{mid:?}");
        // q and -q: no motion at all.
        let q = Quat::from_rotation_y(1.0);
        let m = slerp(q, -q, 0.37);
        assert!(m.dot(q).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn slerp_of_rotations_180_degrees_apart() {
        let a = Quat::IDENTITY;
        let b = Quat::from_xyzw(0.0, 0.0, 1.0, 0.0); // 180° about z: a · b = 0 exactly
        for t in [0.25f32, 0.5, 0.75] {
            let m = slerp(a, b, t);
            let want = Quat::from_rotation_z(PI * t);
            assert!(m.dot(want).abs() > 1.0 - 1e-6, "{m:?}");
            assert!((m.length() - 1.0).abs() < 1e-6);
        }
        // Slightly more than 180° apart: the shorter arc goes the other way round.
        let b = Quat::from_rotation_z(PI + 0.01);
        let m = slerp(a, b, 0.5);
        assert!(m.dot(Quat::from_rotation_z(-(PI - 0.01) / 2.0)).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn slerp_nearly_parallel_is_stable_and_unit() {
        let a = Quat::from_rotation_x(0.5);
        let b = Quat::from_rotation_x(0.5 + 1e-6);
        for t in [0.0, 0.25, 0.5, 1.0] {
            let m = slerp(a, b, t);
            assert!(m.is_finite());
            assert!((m.length() - 1.0).abs() < 1e-6);
            assert!(m.dot(a) > 1.0 - 1e-6);
        }
    }

    #[test]
    fn linear_translation_edges() {
        let c = clip1(
            TargetPath::Translation,
            Interpolation::Linear,
            vec![1.0, 2.0, 4.0],
            vec![1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 7.0, 1.0, 0.0],
        );
        assert_eq!(sample_t(&c, 0.0).translation, Vec3::new(1.0, 0.0, 0.0)); // before first
        assert_eq!(sample_t(&c, -5.0).translation, Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(sample_t(&c, 2.0).translation, Vec3::new(3.0, 0.0, 0.0)); // on a key
        assert_eq!(sample_t(&c, 4.0).translation, Vec3::new(7.0, 1.0, 0.0)); // last key
        assert_eq!(sample_t(&c, 9.0).translation, Vec3::new(7.0, 1.0, 0.0)); // after last
        assert_eq!(sample_t(&c, f32::NAN).translation, Vec3::new(1.0, 0.0, 0.0));
        let mid = sample_t(&c, 3.0).translation;
        assert!(mid.abs_diff_eq(Vec3::new(5.0, 0.5, 0.0), 1e-6), "{mid}");
        let q = sample_t(&c, 1.25).translation;
        assert!(q.abs_diff_eq(Vec3::new(1.5, 0.0, 0.0), 1e-6), "{q}");
    }

    #[test]
    fn step_holds_the_last_key_at_or_before_t() {
        let c = clip1(
            TargetPath::Scale,
            Interpolation::Step,
            vec![0.0, 1.0, 2.0],
            vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0],
        );
        assert_eq!(sample_t(&c, 0.999).scale, Vec3::splat(1.0));
        assert_eq!(sample_t(&c, 1.0).scale, Vec3::splat(2.0));
        assert_eq!(sample_t(&c, 1.5).scale, Vec3::splat(2.0));
        assert_eq!(sample_t(&c, 2.0).scale, Vec3::splat(3.0));
        assert_eq!(sample_t(&c, 3.0).scale, Vec3::splat(3.0));
    }

    #[test]
    fn single_key_channel_is_constant() {
        for interp in [Interpolation::Step, Interpolation::Linear] {
            let c = clip1(
                TargetPath::Translation,
                interp,
                vec![0.5],
                vec![1.0, 2.0, 3.0],
            );
            for t in [-1.0, 0.0, 0.5, 0.7, 100.0] {
                assert_eq!(sample_t(&c, t).translation, Vec3::new(1.0, 2.0, 3.0));
            }
        }
        let c = clip1(
            TargetPath::Rotation,
            Interpolation::CubicSpline,
            vec![0.5],
            [
                [9.0, 9.0, 9.0, 9.0],
                Quat::from_rotation_y(1.0).to_array(),
                [9.0; 4],
            ]
            .concat(),
        );
        for t in [0.0, 0.5, 3.0] {
            assert_eq!(sample_t(&c, t).rotation, Quat::from_rotation_y(1.0));
        }
    }

    #[test]
    fn linear_rotation_exact_on_keys_and_slerp_between() {
        let q0 = Quat::from_rotation_y(0.1);
        let q1 = Quat::from_rotation_y(1.3);
        let c = clip1(
            TargetPath::Rotation,
            Interpolation::Linear,
            vec![0.0, 1.0],
            [q0.to_array(), q1.to_array()].concat(),
        );
        assert_eq!(sample_t(&c, 0.0).rotation, q0);
        assert_eq!(sample_t(&c, 1.0).rotation, q1);
        assert_eq!(sample_t(&c, 2.0).rotation, q1);
        let m = sample_t(&c, 0.25).rotation;
        assert!(m.dot(Quat::from_rotation_y(0.4)) > 1.0 - 1e-6);
    }

    #[test]
    fn linear_rotation_keys_180_degrees_apart_and_negated_neighbours() {
        // Identity → 180° about z (a · b = 0 exactly): halfway is 90° about z.
        let c = clip1(
            TargetPath::Rotation,
            Interpolation::Linear,
            vec![0.0, 1.0, 2.0],
            [
                Quat::IDENTITY.to_array(),
                [0.0, 0.0, 1.0, 0.0],
                // The next key stores the same rotation as key 1 negated: no motion.
                [0.0, 0.0, -1.0, 0.0],
            ]
            .concat(),
        );
        for t in [0.25f32, 0.5, 0.75] {
            let q = sample_t(&c, t).rotation;
            assert!(
                q.dot(Quat::from_rotation_z(PI * t)).abs() > 1.0 - 1e-6,
                "t={t}: {q:?}"
            );
        }
        for t in [1.25f32, 1.5, 1.75] {
            let q = sample_t(&c, t).rotation;
            assert!(
                q.dot(Quat::from_xyzw(0.0, 0.0, 1.0, 0.0)).abs() > 1.0 - 1e-6,
                "{q:?}"
            );
        }
    }

    #[test]
    fn cubic_spline_is_the_appendix_c_hermite() {
        // value v, out-tangent b, in-tangent a; interval 2 s so tangents are scaled by 2.
        let (a0, v0, b0) = ([0.0; 3], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]);
        let (a1, v1, b1) = ([3.0, -1.0, 0.5], [4.0, 1.0, 2.0], [0.0; 3]);
        let c = clip1(
            TargetPath::Translation,
            Interpolation::CubicSpline,
            vec![1.0, 3.0],
            [a0, v0, b0, a1, v1, b1].concat(),
        );
        for &t in &[1.0f32, 1.3, 2.0, 2.9, 3.0] {
            let u = ((t - 1.0) / 2.0).clamp(0.0, 1.0);
            let (u2, u3) = (u * u, u * u * u);
            let want = Vec3::from(v0) * (2.0 * u3 - 3.0 * u2 + 1.0)
                + Vec3::from(b0) * 2.0 * (u3 - 2.0 * u2 + u)
                + Vec3::from(v1) * (-2.0 * u3 + 3.0 * u2)
                + Vec3::from(a1) * 2.0 * (u3 - u2);
            let got = sample_t(&c, t).translation;
            assert!(got.abs_diff_eq(want, 1e-5), "t={t}: {got} vs {want}");
        }
        assert_eq!(sample_t(&c, 0.0).translation, Vec3::from(v0));
        assert_eq!(sample_t(&c, 3.0).translation, Vec3::from(v1));
        assert_eq!(sample_t(&c, 5.0).translation, Vec3::from(v1));
    }

    #[test]
    fn cubic_spline_rotation_is_normalized() {
        let q0 = Quat::from_rotation_x(0.0);
        let q1 = Quat::from_rotation_x(1.0);
        let tan = [0.3, 0.0, 0.0, 0.1];
        let c = clip1(
            TargetPath::Rotation,
            Interpolation::CubicSpline,
            vec![0.0, 1.0],
            [tan, q0.to_array(), tan, tan, q1.to_array(), tan].concat(),
        );
        let m = sample_t(&c, 0.5).rotation;
        assert!((m.length() - 1.0).abs() < 1e-6);
        assert_eq!(sample_t(&c, 1.0).rotation, q1);
    }

    #[test]
    fn weights_linear_step_and_cubic() {
        let c = clip1(
            TargetPath::Weights,
            Interpolation::Linear,
            vec![0.0, 1.0],
            vec![0.0, 1.0, 1.0, 0.0],
        );
        let mut pose = vec![Transform::IDENTITY; 1];
        let mut w = vec![0.0; 2];
        c.sample(0.25, &mut c.cursor(), &mut pose, &mut w).unwrap();
        assert_eq!(w, vec![0.25, 0.75]);
        assert_eq!(
            c.weight_targets(),
            &[WeightTarget {
                node: 0,
                offset: 0,
                len: 2
            }]
        );
        // CUBICSPLINE weights: n in-tangents, n values, n out-tangents per key.
        let c = clip1(
            TargetPath::Weights,
            Interpolation::CubicSpline,
            vec![0.0, 1.0],
            vec![0.0, 0.0, 0.2, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0, 0.6, 0.0, 0.0],
        );
        c.sample(0.5, &mut c.cursor(), &mut pose, &mut w).unwrap();
        // Zero tangents: h00·v0 + h01·v1 with h00 = h01 = 0.5.
        assert!(
            (w[0] - 0.6).abs() < 1e-6 && (w[1] - 0.5).abs() < 1e-6,
            "{w:?}"
        );
    }

    #[test]
    fn cursor_playback_forward_backward_and_jumps_match_fresh_search() {
        let times: Vec<f32> = (0..50)
            .map(|i| i as f32 * 0.1 + (i % 3) as f32 * 0.01)
            .collect();
        let values: Vec<f32> = (0..50)
            .flat_map(|i| [i as f32, (i * i) as f32, 1.0])
            .collect();
        let c = clip1(
            TargetPath::Translation,
            Interpolation::Linear,
            times,
            values,
        );
        let mut cursor = c.cursor();
        let mut pose = vec![Transform::IDENTITY; 1];
        let mut t = -0.3f32;
        let mut seq = Vec::new();
        for _ in 0..400 {
            t += 1.0 / 60.0;
            seq.push(t);
        }
        seq.extend((0..300).map(|i| 5.5 - i as f32 / 60.0)); // backwards
        seq.extend([3.3, 0.05, 4.9, 4.9, 2.0, 7.0, -1.0, 2.5]); // jumps
        for &t in &seq {
            c.sample(t, &mut cursor, &mut pose, &mut []).unwrap();
            assert_eq!(pose[0], sample_t(&c, t), "t={t}");
        }
    }

    #[test]
    fn clips_built_in_code_are_validated_and_normalized_like_loaded_ones() {
        let ch = |path, interpolation, values: Vec<f32>, components| Channel {
            target_node: 0,
            path,
            interpolation,
            times: 0,
            values,
            components,
        };
        let mk = |channels: Vec<Channel>| {
            RuntimeClip::new(&AnimationClip {
                name: None,
                duration: 1.0,
                times: vec![vec![0.0, 1.0]],
                channels,
                markers: Vec::new(),
            })
        };
        // Non-finite values and a second channel for the same target are refused.
        let mut values = vec![0.0; 6];
        values[4] = f32::INFINITY;
        let err = mk(vec![ch(
            TargetPath::Translation,
            Interpolation::Linear,
            values,
            3,
        )]);
        assert_eq!(
            err.unwrap_err(),
            AnimationError::NotFinite {
                channel: 0,
                value: 4
            }
        );
        let t = || {
            ch(
                TargetPath::Translation,
                Interpolation::Step,
                vec![0.0; 6],
                3,
            )
        };
        assert_eq!(
            mk(vec![t(), t()]).unwrap_err().to_string(),
            "channel 1: a second channel for node 0 Translation (first: channel 0)"
        );
        // A rotation key of length 2 is halved (the loader divides by the length); the
        // CUBICSPLINE tangents are kept.
        let clip = mk(vec![ch(
            TargetPath::Rotation,
            Interpolation::Step,
            vec![0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            4,
        )])
        .unwrap();
        let mut pose = [Transform::IDENTITY];
        clip.sample(0.0, &mut clip.cursor(), &mut pose, &mut [])
            .unwrap();
        assert_eq!(pose[0].rotation, Quat::from_xyzw(0.0, 0.0, 1.0, 0.0));
        let cubic = mk(vec![ch(
            TargetPath::Rotation,
            Interpolation::CubicSpline,
            [
                [3.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 4.0],
                [5.0, 0.0, 0.0, 0.0],
            ]
            .concat()
            .repeat(2),
            4,
        )])
        .unwrap();
        assert_eq!(
            &cubic.quat_values[..3],
            &[
                Quat::from_xyzw(3.0, 0.0, 0.0, 0.0),
                Quat::IDENTITY,
                Quat::from_xyzw(5.0, 0.0, 0.0, 0.0)
            ]
        );
        // A value of unit length to rounding (as every loaded one is) is kept bit for bit.
        let q = Quat::from_rotation_y(0.3).to_array();
        let kept = mk(vec![ch(
            TargetPath::Rotation,
            Interpolation::Step,
            [q, q].concat(),
            4,
        )])
        .unwrap();
        assert_eq!(kept.quat_values[0].to_array(), q);
    }

    #[test]
    fn validation_errors() {
        let ch = |times, values: Vec<f32>, components| Channel {
            target_node: 0,
            path: TargetPath::Translation,
            interpolation: Interpolation::Linear,
            times,
            values,
            components,
        };
        let mk = |times: Vec<Vec<f32>>, c: Channel| {
            RuntimeClip::new(&AnimationClip {
                markers: Vec::new(),
                name: None,
                duration: 1.0,
                times,
                channels: vec![c],
            })
        };
        assert!(matches!(
            mk(vec![vec![0.0, 0.0]], ch(0, vec![0.0; 6], 3)),
            Err(AnimationError::BadTimes { .. })
        ));
        assert!(matches!(
            mk(vec![vec![]], ch(0, vec![], 3)),
            Err(AnimationError::BadTimes { .. })
        ));
        assert!(matches!(
            mk(vec![vec![0.0, f32::NAN]], ch(0, vec![0.0; 6], 3)),
            Err(AnimationError::BadTimes { .. })
        ));
        assert!(matches!(
            mk(vec![vec![0.0, 1.0]], ch(1, vec![0.0; 6], 3)),
            Err(AnimationError::BadTimesIndex { .. })
        ));
        assert!(matches!(
            mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 5], 3)),
            Err(AnimationError::BadValueCount { .. })
        ));
        assert!(matches!(
            mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 8], 4)),
            Err(AnimationError::BadComponents { .. })
        ));
        let ok = mk(vec![vec![0.0, 1.0]], ch(0, vec![0.0; 6], 3)).unwrap();
        assert!(matches!(
            ok.sample(0.0, &mut ok.cursor(), &mut [], &mut []),
            Err(AnimationError::OutputTooSmall { .. })
        ));
        assert!(matches!(
            ok.sample(
                0.0,
                &mut SamplingCursor::default(),
                &mut [Transform::IDENTITY],
                &mut []
            ),
            Err(AnimationError::CursorMismatch)
        ));
    }
}

#[cfg(test)]
mod quad_tests {
    use super::*;
    use sinew_scene::Channel;

    /// Deterministic pseudo-random unit quaternions (xorshift), some far apart, some negated,
    /// some equal.
    fn keys(seed: u32, n: usize) -> Vec<Quat> {
        let mut x = seed.max(1);
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as f32 / u32::MAX as f32) * 2.0 - 1.0
        };
        let mut q = Quat::IDENTITY;
        (0..n)
            .map(|i| {
                let step = match i % 5 {
                    0 => 0.05,
                    1 => 1.2,
                    2 => 3.0, // more than 180° of rotation: the shorter arc is the other way
                    3 => 0.0, // repeated key
                    _ => 0.3,
                };
                let axis = glam::Vec3::new(next(), next(), next()).normalize_or(glam::Vec3::X);
                q = (q * Quat::from_axis_angle(axis, step)).normalize();
                if i % 3 == 0 {
                    -q
                } else {
                    q
                }
            })
            .collect()
    }

    #[test]
    fn quad_slerp_matches_scalar_slerp_and_float64() {
        // 6 LINEAR rotation channels on one time array (a quad and a padded quad) and one on
        // its own array.
        let n = 40;
        let times: Vec<f32> = (0..n).map(|i| i as f32 * 0.25).collect();
        let tracks: Vec<Vec<Quat>> = (0..7).map(|c| keys(c + 7, n)).collect();
        let channels = tracks
            .iter()
            .enumerate()
            .map(|(c, k)| Channel {
                target_node: c,
                path: TargetPath::Rotation,
                interpolation: Interpolation::Linear,
                times: usize::from(c == 6),
                values: k.iter().flat_map(|q| q.to_array()).collect(),
                components: 4,
            })
            .collect();
        let clip = AnimationClip {
            markers: Vec::new(),
            name: None,
            duration: times[n - 1],
            times: vec![times.clone(), times.iter().map(|t| t * 0.5).collect()],
            channels,
        };
        let rc = RuntimeClip::new(&clip).unwrap();
        let mut cursor = rc.cursor();
        let mut pose = vec![Transform::IDENTITY; 7];
        let mut worst = 0.0f32;
        for step in 0..(n * 16) {
            let t = step as f32 * 0.25 / 16.0;
            rc.sample(t, &mut cursor, &mut pose, &mut []).unwrap();
            for (c, k) in tracks.iter().enumerate() {
                let tt = if c == 6 { t * 2.0 } else { t };
                let f = (tt / 0.25).min((n - 1) as f32);
                let k0 = (f.floor() as usize).min(n - 1);
                let u = f - k0 as f32;
                let want = if u == 0.0 {
                    k[k0]
                } else {
                    slerp(k[k0], k[k0 + 1], u)
                };
                let got = pose[c].rotation;
                if u == 0.0 {
                    assert_eq!(got, want, "exact key value at t={t}");
                }
                worst = worst.max((got - want).length().min((got + want).length()));
                assert!((got.length() - 1.0).abs() < 5e-7, "|q| = {}", got.length());
            }
        }
        assert!(worst < 2e-6, "worst {worst}");
    }
}
