//! Building a [`RuntimeClip`]: the clip validated, its channels grouped by path, LINEAR
//! rotations gathered into SIMD quads.

use glam::{Vec3A, Vec4};
use sinew_scene::{AnimationClip, Channel, Interpolation, TargetPath};

use super::slerp::slerp_plane;
use super::{
    normalized_key, to_u32, QuadKey, RotationQuad, RuntimeClip, Track, WeightTarget, WeightsTrack,
};
use crate::AnimationError;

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
        check_times(clip)?;
        let mut rc = RuntimeClip::empty(clip);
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
                let times = check_channel(clip, ci)?;
                rc.push_channel(ch, times)?;
            }
        }
        to_u32(rc.vec3_values.len())?;
        to_u32(rc.quat_values.len())?;
        rc.build_quads()?;
        Ok(rc)
    }

    /// The clip's name and time arrays, no channels yet.
    fn empty(clip: &AnimationClip) -> Self {
        RuntimeClip {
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
        }
    }

    /// Appends channel `ch` (already checked, keyframe times `times`) to its path's group.
    fn push_channel(&mut self, ch: &Channel, times: &[f32]) -> Result<(), AnimationError> {
        let node = to_u32(ch.target_node)?;
        self.node_count = self.node_count.max(ch.target_node + 1);
        self.duration = self.duration.max(*times.last().unwrap_or(&0.0));
        self.channel_count += 1;
        let times_idx = ch.times as u32;
        match ch.path {
            TargetPath::Translation | TargetPath::Scale => {
                let track = Track {
                    node,
                    times: times_idx,
                    start: to_u32(self.vec3_values.len())?,
                    interpolation: ch.interpolation,
                };
                self.vec3_values
                    .extend(ch.values.chunks_exact(3).map(Vec3A::from_slice));
                if ch.path == TargetPath::Translation {
                    self.translations.push(track);
                } else {
                    self.scales.push(track);
                }
            }
            TargetPath::Rotation => {
                self.rotations.push(Track {
                    node,
                    times: times_idx,
                    start: to_u32(self.quat_values.len())?,
                    interpolation: ch.interpolation,
                });
                let per_key = ch.elements_per_key();
                self.quat_values.extend(
                    ch.values
                        .chunks_exact(4)
                        .enumerate()
                        .map(|(e, q)| normalized_key(q, per_key == 1 || e % 3 == 1)),
                );
            }
            TargetPath::Weights => {
                if ch.components == 0 {
                    return Ok(());
                }
                let offset = self.weights_len;
                self.weights.push(WeightsTrack {
                    times: times_idx,
                    start: to_u32(self.weight_values.len())?,
                    components: to_u32(ch.components)?,
                    offset: to_u32(offset)?,
                    interpolation: ch.interpolation,
                });
                self.weight_values.extend_from_slice(&ch.values);
                self.weight_targets.push(WeightTarget {
                    node: ch.target_node,
                    offset,
                    len: ch.components,
                });
                self.weights_len += ch.components;
                to_u32(self.weights_len)?;
            }
        }
        Ok(())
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
}

/// Every time array non-empty, finite and strictly increasing, and their counts within `u32`.
fn check_times(clip: &AnimationClip) -> Result<(), AnimationError> {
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
    Ok(())
}

/// Checks channel `ci` of `clip` against its time array, its path and the channels before
/// it, and returns that time array.
fn check_channel(clip: &AnimationClip, ci: usize) -> Result<&[f32], AnimationError> {
    let ch = &clip.channels[ci];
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
    Ok(times)
}
