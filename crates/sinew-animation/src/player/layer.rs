//! [`PlayingClip`]: one clip's play head, speed, loop mode, weight and fade.

use std::sync::Arc;

use sinew_scene::Marker;

use super::mask_plan::MaskPlan;
use super::LoopMode;
use crate::events::{marker_crossings, quiet_interval, Crossing};
use crate::root_motion::{RootMotionState, RootSample};
use crate::{AnimationEvent, Mask, RuntimeClip, SamplingCursor};

/// One clip being played by an [`AnimationPlayer`](super::AnimationPlayer).
///
/// Laid out by hand (96 bytes, the plain path's fields first): the timed runs are sensitive
/// to its size and offsets (at 88 and at 104 bytes the plain path ran 4–10 % slower with the
/// same instructions, through where the players' allocations land).
#[derive(Clone, Debug)]
#[repr(C)]
pub struct PlayingClip {
    pub(super) cursor: SamplingCursor,
    /// While recording events: the play head positions between the nearest markers or loop
    /// boundaries around the head (see `events::quiet_interval`), found when the head last
    /// crossed one. A frame that stays inside reports nothing, and is advanced without the
    /// event job, the clip's markers or the player's queue. `(NaN, NaN)` (nothing is inside)
    /// until found, and again when the loop mode changes or recording restarts.
    pub(super) quiet: (f32, f32),
    /// Loop boundaries passed since it started (counted only while recording events). Here
    /// rather than in `extras`, as `fresh`, so that a clip with events and no mask or root
    /// motion has no `extras`, which the frame would read.
    pub(super) loops: u32,
    /// Mask and root-motion state; `None` (a clip without either) keeps the struct small and
    /// its frame from reading another cache line.
    pub(super) extras: Option<Box<LayerExtras>>,
    /// Index in `animations` (u32: keeps the struct at 96 bytes).
    pub(super) clip: u32,
    pub(super) duration: f32,
    /// Play head; in `[0, d]` (Once, Repeat) or `[0, 2d)` (PingPong).
    pub(super) time: f32,
    pub(super) speed: f32,
    pub(super) weight: f32,
    pub(super) fade_from: f32,
    pub(super) fade_to: f32,
    pub(super) fade_elapsed: f32,
    pub(super) fade_duration: f32,
    pub(super) paused: bool,
    pub(super) mode: LoopMode,
    /// Not moved yet since it started (events: a marker at the start time is reported).
    pub(super) fresh: bool,
}

/// `PlayingClip::quiet` before an interval is found: no frame is inside.
pub(super) const NO_INTERVAL: (f32, f32) = (f32::NAN, f32::NAN);

/// The state of a [`PlayingClip`] only its optional features use.
///
/// Laid out (and aligned) so that what a frame with root motion reads, the mask, the root's
/// last sample and wraps and whether there is a mask plan, is one cache line.
#[derive(Clone, Debug, Default)]
#[repr(C, align(64))]
pub(super) struct LayerExtras {
    pub(super) mask: Option<Arc<Mask>>,
    pub(super) root: Option<LayerRoot>,
    /// How `mask` applies to this clip under the player's binding; worked out on the first
    /// update that needs it, dropped when the mask or the binding changes.
    pub(super) mask_plan: Option<MaskPlan>,
    /// Where the root's own clip was last sampled (see `RootMotionShared::sample`), for a
    /// clip whose root is not the pose's.
    pub(super) root_cursor: SamplingCursor,
}

/// What a playing clip keeps for root motion.
#[derive(Clone, Copy, Debug)]
pub(super) struct LayerRoot {
    /// The root at the last sample (`None`: start afresh).
    pub(super) prev: Option<RootSample>,
    /// Loop wraps in the current frame (negative backwards).
    pub(super) wraps: f32,
}

impl PlayingClip {
    pub(super) fn new(clip: usize, runtime: &RuntimeClip) -> Self {
        Self {
            clip: clip as u32, // `check` bounded it by the clip count, itself a u32 in sinew
            duration: runtime.duration(),
            time: 0.0,
            speed: 1.0,
            weight: 1.0,
            mode: LoopMode::Once,
            paused: false,
            fade_from: 1.0,
            fade_to: 1.0,
            fade_elapsed: 0.0,
            fade_duration: 0.0,
            cursor: runtime.cursor(),
            quiet: NO_INTERVAL,
            fresh: true,
            loops: 0,
            extras: None,
        }
    }

    pub(super) fn extras_mut(&mut self) -> &mut LayerExtras {
        self.extras.get_or_insert_with(Box::default)
    }

    pub(super) fn mask_ref(&self) -> Option<&Mask> {
        self.extras.as_ref().and_then(|x| x.mask.as_deref())
    }

    /// The clip's length in seconds (glTF 2.0 §3.11: the latest keyframe time).
    pub fn duration(&self) -> f32 {
        self.duration
    }

    /// [`Self::sample_time`] as a fraction of the duration, in `[0, 1]` (0 for a clip of
    /// duration 0).
    pub fn normalized_time(&self) -> f32 {
        if self.duration > 0.0 {
            self.sample_time() / self.duration
        } else {
            0.0
        }
    }

    /// The blend weight set with [`Self::set_weight`] (without the crossfade factor).
    pub fn weight(&self) -> f32 {
        self.weight
    }

    /// Whether the clip's weight is fading (in or out, by a crossfade).
    pub fn is_fading(&self) -> bool {
        self.fade_duration > 0.0 && self.fade_elapsed < self.fade_duration
    }

    /// Seconds left of the clip's fade (0 when not fading).
    pub fn fade_remaining(&self) -> f32 {
        if self.is_fading() {
            self.fade_duration - self.fade_elapsed
        } else {
            0.0
        }
    }

    /// The weight the fade is heading to: 1 for a clip fading in, 0 for one fading out (it
    /// is then dropped).
    pub fn fade_target(&self) -> f32 {
        self.fade_to
    }

    /// Restricts the clip to part of the skeleton: on each node its weight is multiplied by
    /// the mask's (see [`Mask`] for the blending rule).
    pub fn set_mask(&mut self, mask: impl Into<Arc<Mask>>) {
        let extras = self.extras_mut();
        extras.mask = Some(mask.into());
        extras.mask_plan = None;
    }

    /// Removes the mask: the clip counts on every node again.
    pub fn clear_mask(&mut self) {
        if let Some(x) = self.extras.as_mut() {
            x.mask = None;
            x.mask_plan = None;
        }
    }

    /// The clip's mask, if any.
    pub fn mask(&self) -> Option<&Arc<Mask>> {
        self.extras.as_ref().and_then(|x| x.mask.as_ref())
    }

    /// Loop boundaries passed since the clip started (counted while the player records
    /// events, see [`AnimationEvent::Looped`]).
    pub fn loop_count(&self) -> u32 {
        self.loops
    }

    /// Index of the clip in the instance's `animations`.
    pub fn clip(&self) -> usize {
        self.clip as usize
    }

    /// The time within the clip that is sampled, in `[0, duration]`.
    pub fn sample_time(&self) -> f32 {
        let d = self.duration;
        match self.mode {
            LoopMode::PingPong if self.time > d => (2.0 * d - self.time).max(0.0),
            _ => self.time.min(d),
        }
    }

    /// Moves the play head to `time` seconds (wrapped for Repeat / PingPong, clamped for Once).
    pub fn seek(&mut self, time: f32) {
        self.time = self.wrap(time);
        if let Some(root) = self.extras.as_mut().and_then(|x| x.root.as_mut()) {
            root.prev = None;
        }
    }

    /// Playback rate; negative plays backwards. Default 1.
    pub fn set_speed(&mut self, speed: f32) {
        self.speed = if speed.is_finite() { speed } else { 0.0 };
    }

    /// The playback rate.
    pub fn speed(&self) -> f32 {
        self.speed
    }

    /// Blend weight (default 1); clamped to ≥ 0.
    pub fn set_weight(&mut self, weight: f32) {
        self.weight = if weight.is_finite() {
            weight.max(0.0)
        } else {
            0.0
        };
    }

    /// The blend weight, times the crossfade factor.
    pub fn effective_weight(&self) -> f32 {
        self.weight * self.fade_factor()
    }

    /// Sets the loop mode (the play head is re-wrapped).
    pub fn set_loop_mode(&mut self, mode: LoopMode) {
        let t = self.sample_time();
        self.mode = mode;
        self.time = self.wrap(t);
        self.quiet = NO_INTERVAL;
        if let Some(root) = self.extras.as_mut().and_then(|x| x.root.as_mut()) {
            root.prev = None;
        }
    }

    /// The loop mode.
    pub fn loop_mode(&self) -> LoopMode {
        self.mode
    }

    /// Stops the play head (the pose stays).
    pub fn pause(&mut self) {
        self.paused = true;
    }

    /// Restarts the play head after [`Self::pause`].
    pub fn resume(&mut self) {
        self.paused = false;
    }

    /// Whether paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// A [`LoopMode::Once`] clip that has reached its end (its start when playing backwards).
    pub fn is_finished(&self) -> bool {
        self.mode == LoopMode::Once
            && ((self.speed > 0.0 && self.time >= self.duration)
                || (self.speed < 0.0 && self.time <= 0.0))
    }

    pub(super) fn wrap(&self, t: f32) -> f32 {
        let d = self.duration;
        if !t.is_finite() || d <= 0.0 {
            return 0.0;
        }
        // `rem_euclid` is a slow software `fmod`; the play head moves by less than a period
        // per frame, so one subtraction usually suffices.
        let wrap = |t: f32, period: f32| {
            let r = if (0.0..period).contains(&t) {
                t
            } else if (period..2.0 * period).contains(&t) {
                t - period
            } else if (-period..0.0).contains(&t) {
                t + period
            } else {
                t - period * (t / period).floor()
            };
            // Rounding can land exactly on the period (e.g. tiny negative t + period).
            if r >= period || r < 0.0 {
                0.0
            } else {
                r
            }
        };
        match self.mode {
            LoopMode::Once => t.clamp(0.0, d),
            LoopMode::Repeat => wrap(t, d),
            LoopMode::PingPong => wrap(t, 2.0 * d),
        }
    }

    pub(super) fn fade_factor(&self) -> f32 {
        if self.fade_duration <= 0.0 {
            return self.fade_to;
        }
        let a = (self.fade_elapsed / self.fade_duration).min(1.0);
        self.fade_from + (self.fade_to - self.fade_from) * a
    }

    pub(super) fn start_fade(&mut self, to: f32, duration: f32) {
        self.fade_from = self.fade_factor();
        self.fade_to = to;
        self.fade_elapsed = 0.0;
        self.fade_duration = duration;
    }

    pub(super) fn fade_done_out(&self) -> bool {
        self.fade_to == 0.0 && self.fade_elapsed >= self.fade_duration
    }

    pub(super) fn advance(&mut self, dt: f32) {
        self.fade_elapsed += dt.abs();
        if !self.paused {
            self.time = self.wrap(self.time + dt * self.speed);
        }
    }

    /// The loop wraps of this frame's advance by `dt` (negative backwards), for root motion;
    /// `to` is the unwrapped play head it moves to.
    fn wraps(&self, to: f32) -> f32 {
        let d = self.duration;
        // Within one loop (most frames): no division, no `floor` (a libm call on x86-64).
        let within = (0.0..d).contains(&to) && (0.0..d).contains(&self.time);
        if self.mode != LoopMode::Repeat || d <= 0.0 || within {
            0.0
        } else {
            (to / d).floor() - (self.time / d).floor()
        }
    }

    /// Notes in the root-motion state the loop wraps of this frame's advance by `dt`, and
    /// where the clip starts afresh, its root's sample at the play head before the advance.
    #[inline]
    pub(super) fn note_wraps(&mut self, dt: f32, rm: &RootMotionState) {
        let to = if self.paused {
            self.time
        } else {
            self.time + dt * self.speed
        };
        let wraps = self.wraps(to);
        match self.extras.as_mut().and_then(|x| x.root.as_mut()) {
            Some(root) if root.prev.is_some() => root.wraps = wraps,
            _ => self.start_root(rm, wraps),
        }
    }

    /// The root-motion state of a clip that starts afresh: its root's sample at the play head.
    #[cold]
    #[inline(never)]
    fn start_root(&mut self, rm: &RootMotionState, wraps: f32) {
        let (clip, time) = (self.clip(), self.sample_time());
        let x = self.extras_mut();
        if x.root.is_none() {
            x.root_cursor = rm.cursor(clip);
        }
        let prev = Some(rm.root_sample(&rm.sample(clip, &mut x.root_cursor, time)));
        x.root = Some(LayerRoot { prev, wraps });
    }

    /// [`Self::note_wraps`] and [`Self::advance`] in one.
    #[inline]
    pub(super) fn advance_noting_wraps(&mut self, dt: f32, rm: &RootMotionState) {
        self.note_wraps(dt, rm);
        self.advance(dt);
    }

    /// [`Self::advance`] when the frame, recording events, has nothing to report: the play
    /// head stays inside `quiet` (or does not move) and no fade-in completes. Returns
    /// whether it advanced; when not, [`Self::advance_recording`] must. Reads nothing
    /// outside the struct: most frames of a clip with events take this path.
    #[inline]
    pub(super) fn advance_quietly(&mut self, dt: f32) -> bool {
        let from = self.time;
        let to = if self.paused {
            from
        } else {
            from + dt * self.speed
        };
        // The test `events::quiet_interval` documents. A head that does not move reports
        // nothing (the job's own first test), and stays fresh.
        let (after, before) = self.quiet;
        let moved = to != from;
        let inside = !moved || (after <= from && from <= before && after < to && to < before);
        if !inside || (self.fade_to == 1.0 && self.is_fading()) {
            return false;
        }
        // `advance` without its wrap: a head that moved inside its interval is its own wrap
        // but for Once's clamp (for Repeat and PingPong the interval lies in `[0, period)`,
        // and there is one only for a duration above 0); one that did not move already is.
        self.fade_elapsed += dt.abs();
        self.time = if moved && self.mode == LoopMode::Once {
            to.clamp(0.0, self.duration)
        } else {
            to
        };
        true
    }

    /// [`Self::advance`], appending to `events` what happened on the way.
    pub(super) fn advance_recording(
        &mut self,
        dt: f32,
        markers: &[Marker],
        crossings: &mut Vec<Crossing>,
        events: &mut Vec<AnimationEvent>,
    ) {
        let fading_in = self.fade_to == 1.0 && self.is_fading();
        let from = self.time;
        let to = if self.paused {
            from
        } else {
            from + dt * self.speed
        };
        crossings.clear();
        marker_crossings(
            markers,
            self.mode,
            self.duration,
            from,
            to,
            self.fresh,
            crossings,
        );
        if to != from {
            self.fresh = false;
        }
        let clip = self.clip();
        for &c in crossings.iter() {
            events.push(match c {
                Crossing::Marker(i) => AnimationEvent::Marker {
                    clip,
                    marker: i,
                    name: markers[i].name.clone(),
                    time: markers[i].time,
                },
                Crossing::Loop => {
                    self.loops = self.loops.saturating_add(1);
                    AnimationEvent::Looped {
                        clip,
                        count: self.loops,
                    }
                }
                Crossing::Finished => AnimationEvent::Finished { clip },
            });
        }
        self.advance(dt);
        if to != from {
            // Not fresh any more (a fresh clip keeps no interval, so that its first move
            // reports a marker at its start). On a marker or an end, the side the speed
            // heads to.
            let backward = self.speed <= 0.0; // `set_speed` keeps it finite
            self.quiet = quiet_interval(markers, self.mode, self.duration, self.time, backward);
        }
        if fading_in && !self.is_fading() {
            events.push(AnimationEvent::CrossfadeCompleted { clip });
        }
    }
}
