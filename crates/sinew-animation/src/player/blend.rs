//! Blending the layers into the pose (plain and masked) and applying the additive layers.

use glam::{Quat, Vec3, Vec4};
use sinew_scene::Transform;

use super::{AdditiveReference, AnimationPlayer};
use crate::{RuntimeClip, SamplingCursor};

impl AnimationPlayer {
    pub(super) fn blend_layers(&mut self) {
        let n = self.pose.len();
        self.acc
            .iter_mut()
            .for_each(|a| *a = (Vec3::ZERO, Vec4::ZERO, Vec3::ZERO));
        let mut acc_w = std::mem::take(&mut self.acc_weights);
        acc_w.clear();
        acc_w.resize(self.pose_weights.len(), 0.0);
        let mut total = 0.0f32;
        for li in 0..self.layers.len() {
            let w = self.layers[li].effective_weight();
            if w <= 0.0 {
                continue;
            }
            total += w;
            let (clip, time) = (self.layers[li].clip(), self.layers[li].sample_time());
            let mut cursor = std::mem::take(&mut self.layers[li].cursor);
            self.sample_into_scratch(clip, time, &mut cursor);
            self.layers[li].cursor = cursor;
            accumulate(
                &mut self.acc,
                &mut acc_w,
                &self.scratch,
                &self.scratch_weights,
                w,
            );
        }
        let b = self.binding.as_ref().expect("bound");
        if total < 1.0 {
            // The rest pose makes up the missing weight.
            accumulate(
                &mut self.acc,
                &mut acc_w,
                &b.rest,
                &b.rest_weights,
                1.0 - total,
            );
            total = 1.0;
        }
        let inv = 1.0 / total;
        for i in 0..n {
            let (t, r, s) = self.acc[i];
            self.pose[i] = Transform {
                translation: t * inv,
                rotation: Quat::from_vec4(r.normalize_or(Vec4::W)),
                scale: s * inv,
            };
        }
        for (o, a) in self.pose_weights.iter_mut().zip(&acc_w) {
            *o = a * inv;
        }
        self.acc_weights = acc_w;
    }

    /// One masked clip: per node `w = weight × mask`, the clip's pose at `w` and the rest pose
    /// at `1 − w` (the general rule of [`Self::blend_layers_masked`] for a single clip, without
    /// its accumulators).
    pub(super) fn blend_single_masked(&mut self) {
        let (clip, time) = (self.layers[0].clip(), self.layers[0].sample_time());
        let weight = self.layers[0].effective_weight();
        let mut cursor = std::mem::take(&mut self.layers[0].cursor);
        self.sample_into_scratch(clip, time, &mut cursor);
        self.layers[0].cursor = cursor;
        let b = self.binding.as_ref().expect("bound");
        let mask = self.layers[0].mask_ref().expect("masked");
        let blend = |rest: &Transform, sample: &Transform, w: f32| {
            if w >= 1.0 {
                return *sample;
            }
            if w <= 0.0 {
                return *rest;
            }
            let (a, q) = (Vec4::from(rest.rotation), Vec4::from(sample.rotation));
            let q = if a.dot(q) < 0.0 { -q } else { q };
            Transform {
                translation: rest.translation.lerp(sample.translation, w),
                rotation: Quat::from_vec4(a.lerp(q, w).normalize_or(Vec4::W)),
                scale: rest.scale.lerp(sample.scale, w),
            }
        };
        for (i, ((pose, rest), sample)) in self
            .pose
            .iter_mut()
            .zip(&b.rest)
            .zip(&self.scratch)
            .enumerate()
        {
            *pose = blend(rest, sample, weight * mask.weight(i));
        }
        for &(node, start, len) in &b.weight_nodes {
            let w = (weight * mask.weight(node)).min(1.0);
            let range = start..start + len;
            for ((o, r), c) in self.pose_weights[range.clone()]
                .iter_mut()
                .zip(&b.rest_weights[range.clone()])
                .zip(&self.scratch_weights[range])
            {
                *o = r + (c - r) * w;
            }
        }
    }

    /// [`Self::blend_layers`] with per-node weights: a layer's weight on node `i` is its
    /// effective weight times its mask's weight there; where the weights on a node sum to
    /// less than 1 the rest pose makes up the remainder, where more they are normalized.
    pub(super) fn blend_layers_masked(&mut self) {
        let n = self.pose.len();
        let slots = self.pose_weights.len();
        self.acc
            .iter_mut()
            .for_each(|a| *a = (Vec3::ZERO, Vec4::ZERO, Vec3::ZERO));
        let mut acc_w = std::mem::take(&mut self.acc_weights);
        acc_w.clear();
        acc_w.resize(slots, 0.0);
        let extras = self.extras.get_or_insert_with(Box::default);
        let mut totals = std::mem::take(&mut extras.totals);
        totals.clear();
        totals.resize(n, 0.0);
        let mut totals_w = std::mem::take(&mut extras.totals_weights);
        totals_w.clear();
        totals_w.resize(slots, 0.0);
        for li in 0..self.layers.len() {
            let w = self.layers[li].effective_weight();
            if w <= 0.0 {
                continue;
            }
            let (clip, time) = (self.layers[li].clip(), self.layers[li].sample_time());
            let mut cursor = std::mem::take(&mut self.layers[li].cursor);
            self.sample_into_scratch(clip, time, &mut cursor);
            self.layers[li].cursor = cursor;
            let b = self.binding.as_ref().expect("bound");
            let mask = self.layers[li].mask_ref();
            let node_weight = |i: usize| mask.map_or(w, |m| w * m.weight(i));
            accumulate_per_node(&mut self.acc, &mut totals, &self.scratch, &node_weight);
            accumulate_weights_per_node(
                &mut acc_w,
                &mut totals_w,
                &self.scratch_weights,
                &b.weight_nodes,
                &node_weight,
            );
        }
        let b = self.binding.as_ref().expect("bound");
        // The rest pose makes up the missing weight, node by node.
        for (((pose, a), total), rest) in self
            .pose
            .iter_mut()
            .zip(&mut self.acc)
            .zip(&totals)
            .zip(&b.rest)
            .take(n)
        {
            let fill = (1.0 - total).max(0.0);
            if fill > 0.0 {
                let q = Vec4::from(rest.rotation);
                let q = if a.1.dot(q) < 0.0 { -q } else { q };
                a.0 += rest.translation * fill;
                a.1 += q * fill;
                a.2 += rest.scale * fill;
            }
            let inv = 1.0 / (total + fill).max(1.0);
            *pose = Transform {
                translation: a.0 * inv,
                rotation: Quat::from_vec4(a.1.normalize_or(Vec4::W)),
                scale: a.2 * inv,
            };
        }
        for (((o, a), total), rest) in self
            .pose_weights
            .iter_mut()
            .zip(&acc_w)
            .zip(&totals_w)
            .zip(&b.rest_weights)
        {
            let fill = (1.0 - total).max(0.0);
            *o = (a + fill * rest) / (total + fill).max(1.0);
        }
        self.acc_weights = acc_w;
        let extras = self.extras.get_or_insert_with(Box::default);
        extras.totals = totals;
        extras.totals_weights = totals_w;
    }

    pub(super) fn apply_additive(&mut self) {
        for ai in 0..self.additive.len() {
            let w = self.additive[ai].playing.effective_weight();
            if w <= 0.0 {
                continue;
            }
            let clip = self.additive[ai].playing.clip();
            if self.additive[ai].reference_pose.is_none() {
                let b = self.binding.as_ref().expect("bound");
                let r = match self.additive[ai].reference {
                    AdditiveReference::RestPose => (b.rest.clone(), b.rest_weights.clone()),
                    AdditiveReference::ClipTime(t) => {
                        let mut cursor = self.clips[clip].cursor();
                        self.sample_into_scratch(clip, t, &mut cursor);
                        (self.scratch.clone(), self.scratch_weights.clone())
                    }
                };
                self.additive[ai].reference_pose = Some(r);
            }
            let time = self.additive[ai].playing.sample_time();
            let mut cursor = std::mem::take(&mut self.additive[ai].playing.cursor);
            self.sample_into_scratch(clip, time, &mut cursor);
            self.additive[ai].playing.cursor = cursor;
            let (ref_pose, ref_w) = self.additive[ai].reference_pose.as_ref().expect("set");
            if let Some(mask) = self.additive[ai].playing.mask_ref() {
                let b = self.binding.as_ref().expect("bound");
                for (i, ((p, c), r)) in self
                    .pose
                    .iter_mut()
                    .zip(&self.scratch)
                    .zip(ref_pose)
                    .enumerate()
                {
                    let wi = w * mask.weight(i);
                    if wi > 0.0 {
                        *p = apply_delta(*p, *c, *r, wi);
                    }
                }
                for &(node, start, len) in &b.weight_nodes {
                    let wi = w * mask.weight(node);
                    let range = start..start + len;
                    for ((p, c), r) in self.pose_weights[range.clone()]
                        .iter_mut()
                        .zip(&self.scratch_weights[range.clone()])
                        .zip(&ref_w[range])
                    {
                        *p += wi * (c - r);
                    }
                }
                continue;
            }
            for ((p, c), r) in self.pose.iter_mut().zip(&self.scratch).zip(ref_pose) {
                *p = apply_delta(*p, *c, *r, w);
            }
            for ((p, c), r) in self
                .pose_weights
                .iter_mut()
                .zip(&self.scratch_weights)
                .zip(ref_w)
            {
                *p += w * (c - r);
            }
        }
    }
}

/// Samples `rc` at `time` over what `pose` / `pose_weights` already hold: the properties the
/// clip animates are overwritten, the rest kept; its morph weights go through `maps`
/// (`(clip offset, node-weight offset, length)` ranges, clamped to `pose_weights`), with
/// `clip_weights` as scratch.
#[allow(clippy::too_many_arguments)]
pub(super) fn sample_over(
    rc: &RuntimeClip,
    maps: &[(usize, usize, usize)],
    time: f32,
    cursor: &mut SamplingCursor,
    pose: &mut [Transform],
    pose_weights: &mut [f32],
    clip_weights: &mut Vec<f32>,
) {
    clip_weights.resize(rc.weights_len(), 0.0);
    rc.sample(time, cursor, pose, clip_weights)
        .expect("pose sized at bind");
    for &(from, to, len) in maps {
        let len = len.min(pose_weights.len().saturating_sub(to));
        pose_weights[to..to + len].copy_from_slice(&clip_weights[from..from + len]);
    }
}

/// Adds `w ·` pose to the accumulators; rotations are flipped into the hemisphere of what is
/// accumulated so far (q and −q are the same rotation; summing them would cancel).
pub(super) fn accumulate(
    acc: &mut [(Vec3, Vec4, Vec3)],
    acc_w: &mut [f32],
    pose: &[Transform],
    weights: &[f32],
    w: f32,
) {
    for (a, p) in acc.iter_mut().zip(pose) {
        let q = Vec4::from(p.rotation);
        let q = if a.1.dot(q) < 0.0 { -q } else { q };
        a.0 += p.translation * w;
        a.1 += q * w;
        a.2 += p.scale * w;
    }
    for (a, v) in acc_w.iter_mut().zip(weights) {
        *a += w * v;
    }
}

/// Adds `weight(i) ·` pose to the accumulators node by node (skipping weight 0), and the
/// weights to `totals`; rotations hemisphere-aligned as in [`accumulate`].
pub(super) fn accumulate_per_node(
    acc: &mut [(Vec3, Vec4, Vec3)],
    totals: &mut [f32],
    pose: &[Transform],
    weight: &impl Fn(usize) -> f32,
) {
    for (i, ((a, total), p)) in acc.iter_mut().zip(totals.iter_mut()).zip(pose).enumerate() {
        let w = weight(i);
        if w <= 0.0 {
            continue;
        }
        let q = Vec4::from(p.rotation);
        let q = if a.1.dot(q) < 0.0 { -q } else { q };
        a.0 += p.translation * w;
        a.1 += q * w;
        a.2 += p.scale * w;
        *total += w;
    }
}

/// The morph-weight part of [`accumulate_per_node`]: each node's range of weights gets that
/// node's weight.
pub(super) fn accumulate_weights_per_node(
    acc_w: &mut [f32],
    totals_w: &mut [f32],
    weights: &[f32],
    nodes: &[(usize, usize, usize)],
    weight: &impl Fn(usize) -> f32,
) {
    for &(node, start, len) in nodes {
        let w = weight(node);
        if w <= 0.0 {
            continue;
        }
        for k in start..start + len {
            acc_w[k] += w * weights[k];
            totals_w[k] += w;
        }
    }
}

/// Applies `weight ·` (clip − reference) on top of `base` (see
/// [`AnimationPlayer::add_additive`]). The rotation delta `q_ref⁻¹ · q` is scaled by
/// normalized lerp from identity (shorter arc) and applied as `base · delta`.
pub fn apply_delta(
    base: Transform,
    clip: Transform,
    reference: Transform,
    weight: f32,
) -> Transform {
    let delta_r = reference.rotation.conjugate() * clip.rotation;
    let delta_r = if delta_r.w < 0.0 { -delta_r } else { delta_r };
    let scaled_r = Quat::from_vec4(
        Vec4::from(Quat::IDENTITY)
            .lerp(Vec4::from(delta_r), weight)
            .normalize_or(Vec4::W),
    );
    let ratio = Vec3::select(
        reference.scale.cmpeq(Vec3::ZERO),
        Vec3::ONE,
        clip.scale / reference.scale,
    );
    Transform {
        translation: base.translation + (clip.translation - reference.translation) * weight,
        rotation: (base.rotation * scaled_r).normalize(),
        scale: base.scale * Vec3::ONE.lerp(ratio, weight),
    }
}
