//! The per-frame update: clips advanced (with events and root motion when on), then the pose.

use std::sync::Arc;

use glam::Vec3;
use sinew_scene::{AnimationClip, Transform};

use super::blend::sample_over;
use super::layer::PlayingClip;
use super::mask_plan::MaskPlan;
use super::{AnimationPlayer, Extras};
use crate::root_motion::ClipDelta;
use crate::SamplingCursor;

impl AnimationPlayer {
    /// The pose computed by the last [`Self::update`], indexed by glTF node.
    pub fn pose(&self) -> &[Transform] {
        &self.pose
    }

    /// Samples `clip` at `time` into `self.scratch` / `self.scratch_weights`, from rest.
    pub(super) fn sample_into_scratch(
        &mut self,
        clip: usize,
        time: f32,
        cursor: &mut SamplingCursor,
    ) {
        let b = self.binding.as_ref().expect("bound");
        let rc = &self.clips[clip];
        self.scratch.copy_from_slice(&b.rest);
        self.scratch_weights.copy_from_slice(&b.rest_weights);
        sample_over(
            rc,
            &b.clip_weight_maps[clip],
            time,
            cursor,
            &mut self.scratch,
            &mut self.scratch_weights,
            &mut self.clip_weights,
        );
    }

    /// Advances every clip by `dt` seconds (scaled by each clip's speed; fades by real time)
    /// and computes the pose ([`Self::pose`]). Does nothing before [`Self::bind`].
    pub fn update(&mut self, dt: f32) {
        if self.binding.is_none() {
            return;
        }
        let dt = if self.paused || !dt.is_finite() {
            0.0
        } else {
            dt
        };
        // Events and root motion off (the common case) cost one test here.
        let plain = !self.recording_events && self.root_motion.is_none();
        if plain {
            for l in &mut self.layers {
                l.advance(dt);
            }
            for a in &mut self.additive {
                a.playing.advance(dt);
            }
        } else {
            self.advance_with_events_and_root_motion(dt);
        }
        self.layers.retain(|l| !l.fade_done_out());

        // One clip at full weight, unmasked or with a mask of only 0s and 1s on what it
        // animates (put back to rest below): sampled like an unmasked clip.
        let single = self.layers.len() == 1
            && self.layers[0].effective_weight() >= 1.0
            && (self.layers[0].mask_ref().is_none() || self.single_mask_is_binary());
        let reuse = single && self.pose_is_clip == Some(self.layers[0].clip());
        if reuse {
            // Fastest path: the pose is this clip's previous sample over the rest pose, so only
            // the properties the clip animates change; no copy of the rest pose needed.
            let layer = &mut self.layers[0];
            let (clip, time) = (layer.clip(), layer.sample_time());
            let b = self.binding.as_ref().expect("bound");
            sample_over(
                &self.clips[clip],
                &b.clip_weight_maps[clip],
                time,
                &mut layer.cursor,
                &mut self.pose,
                &mut self.pose_weights,
                &mut self.clip_weights,
            );
        } else if single {
            // Fast path: one clip at full weight is sampled over the rest pose.
            let layer = &mut self.layers[0];
            let (clip, time) = (layer.clip(), layer.sample_time());
            let mut cursor = std::mem::take(&mut layer.cursor);
            self.sample_into_scratch(clip, time, &mut cursor);
            self.layers[0].cursor = cursor;
            std::mem::swap(&mut self.pose, &mut self.scratch);
            std::mem::swap(&mut self.pose_weights, &mut self.scratch_weights);
        } else if self.layers.len() == 1 && self.layers[0].mask_ref().is_some() {
            self.blend_single_masked();
        } else if self.layers.iter().any(|l| l.mask_ref().is_some()) {
            self.blend_layers_masked();
        } else {
            self.blend_layers();
        }
        if single && self.layers[0].extras.is_some() {
            self.restore_masked_out();
        }
        // Additive layers modify the pose in place: the next frame cannot reuse it. (Root
        // motion only sets some of the root's properties to the rest pose's, which the next
        // frame's sample either overwrites or, where the clip does not animate them, finds
        // already so.)
        self.pose_is_clip = (single && self.additive.is_empty()).then(|| self.layers[0].clip());
        self.apply_additive();
        if !plain {
            self.extract_root_motion();
        }
    }

    /// Whether the only layer's mask weighs 0 or 1 on every node its clip animates (its
    /// [`MaskPlan`] worked out on first use).
    fn single_mask_is_binary(&mut self) -> bool {
        let b = self.binding.as_ref().expect("bound");
        let layer = &mut self.layers[0];
        let clip = layer.clip();
        let Some(x) = layer.extras.as_mut() else {
            return false;
        };
        let Some(mask) = x.mask.as_deref() else {
            return false;
        };
        let plan = x.mask_plan.get_or_insert_with(|| {
            MaskPlan::new(mask, &self.clips[clip], &b.clip_weight_maps[clip])
        });
        matches!(plan, MaskPlan::Binary(_))
    }

    /// Puts the rest pose back on the nodes the only layer's binary mask leaves out.
    fn restore_masked_out(&mut self) {
        let plan = self.layers[0]
            .extras
            .as_ref()
            .and_then(|x| x.mask_plan.as_ref());
        if let (Some(MaskPlan::Binary(excluded)), Some(b)) = (plan, self.binding.as_ref()) {
            excluded.restore(
                &mut self.pose,
                &mut self.pose_weights,
                &b.rest,
                &b.rest_weights,
            );
        }
    }

    /// The clips' advance when recording events or extracting root motion (kept out of
    /// [`Self::update`] so that the plain path stays as it was).
    #[cold]
    #[inline(never)]
    pub(super) fn advance_with_events_and_root_motion(&mut self, dt: f32) {
        if let (false, Some(rm)) = (self.recording_events, self.root_motion.as_deref()) {
            // Root motion alone: each clip's loop wraps noted as it advances.
            for l in &mut self.layers {
                l.advance_noting_wraps(dt, rm);
            }
            for a in &mut self.additive {
                a.playing.advance(dt);
            }
            return;
        }
        if let Some(rm) = self.root_motion.as_deref() {
            for l in &mut self.layers {
                l.note_wraps(dt, rm);
            }
        }
        // The clips' list by reference: read only by a frame that reports something.
        let (extras, animations) = (&mut self.extras, &self.animations);
        let pending = &mut self.events_pending;
        for l in &mut self.layers {
            advance_recording(l, dt, extras, animations, pending);
        }
        for a in &mut self.additive {
            advance_recording(&mut a.playing, dt, extras, animations, pending);
        }
    }

    /// Blends the clips' root movements since the last frame into the root motion delta and
    /// takes the extracted parts out of the root's pose (see [`crate::root_motion`]).
    pub(super) fn extract_root_motion(&mut self) {
        let Some(rm) = self.root_motion.as_mut() else {
            return;
        };
        let node = rm.settings.node;
        // One clip at full weight, nothing added (most frames): the pose's root is that
        // clip's sample, and its delta is the delta.
        if let ([l], [], Some(pose)) = (
            &mut self.layers[..],
            &self.additive[..],
            self.pose.get_mut(node),
        ) {
            if l.effective_weight() >= 1.0 && l.mask_ref().is_none() {
                let clip = l.clip();
                if let Some(root) = l.extras.as_mut().and_then(|x| x.root.as_mut()) {
                    rm.extract_alone(clip, &mut root.prev, root.wraps, pose);
                    return;
                }
            }
        }
        // The first clip's delta kept as is: alone at full weight it is the delta, and its
        // turn needs no angle.
        let mut first: Option<(ClipDelta, f32)> = None;
        let (mut translation, mut turn, mut total) = (Vec3::ZERO, 0.0f32, 0.0f32);
        for l in &mut self.layers {
            let (clip, time) = (l.clip(), l.sample_time());
            let w = l.effective_weight() * l.mask_ref().map_or(1.0, |m| m.weight(node));
            let Some(x) = l.extras.as_deref_mut() else {
                continue;
            };
            let Some(root) = x.root.as_mut() else {
                continue;
            };
            let now = rm.root_sample(&rm.sample(clip, &mut x.root_cursor, time));
            let prev = root.prev.replace(now).unwrap_or(now);
            if w <= 0.0 {
                continue;
            }
            let delta = rm.clip_delta(clip, prev, now, root.wraps);
            if first.is_none() {
                first = Some((delta, w));
            } else {
                translation += delta.translation * w;
                turn += delta.yaw() * w;
            }
            total += w;
        }
        match first {
            Some((delta, w)) if w == total && w >= 1.0 => rm.set_delta_of(delta),
            Some((delta, w)) => {
                // The rest pose, which does not move, makes up a sum of weights below 1.
                let inverse = 1.0 / total.max(1.0);
                translation += delta.translation * w;
                turn += delta.yaw() * w;
                rm.set_delta(translation * inverse, turn * inverse);
            }
            None => rm.set_delta(Vec3::ZERO, 0.0),
        }
        if let Some(root) = self.pose.get_mut(node) {
            rm.remove_from(root, None);
        }
    }
}

/// Advances one clip of a player recording events. Most frames cross nothing: the clip is
/// advanced from its own fields, without the player's event queue, the clip's markers or
/// its extras.
#[inline(always)]
fn advance_recording(
    clip: &mut PlayingClip,
    dt: f32,
    extras: &mut Option<Box<Extras>>,
    animations: &Arc<[Arc<AnimationClip>]>,
    pending: &mut bool,
) {
    if !clip.advance_quietly(dt) {
        advance_reporting(clip, dt, extras, animations, pending);
    }
}

/// [`advance_recording`] of a frame that may report something: the event job runs.
#[cold]
#[inline(never)]
fn advance_reporting(
    clip: &mut PlayingClip,
    dt: f32,
    extras: &mut Option<Box<Extras>>,
    animations: &Arc<[Arc<AnimationClip>]>,
    pending: &mut bool,
) {
    let Some((events, crossings)) = extras
        .as_deref_mut()
        .and_then(|x| x.events.as_mut().map(|e| (e, &mut x.crossings)))
    else {
        clip.advance(dt);
        return;
    };
    let markers = &animations[clip.clip()].markers;
    clip.advance_recording(dt, markers, crossings, events);
    *pending |= !events.is_empty();
}
