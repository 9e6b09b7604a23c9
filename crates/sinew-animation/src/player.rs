//! [`AnimationPlayer`]: playback controls, loop modes, blending, crossfades, additive layers.
//!
//! The player is plain data plus a pose computation ([`AnimationPlayer::update`]); the ECS
//! side (binding to entities, writing components) is in [`crate::system`].

use std::sync::{Arc, Mutex, Weak};

use glam::{Quat, Vec3, Vec4};
use hecs::Entity;
use sinew_scene::{AnimationClip, Marker, SceneInstance, TargetPath, Transform};

use crate::events::{marker_crossings, Crossing};
use crate::root_motion::{RootMotion, RootMotionSettings, RootMotionState};
use crate::{AnimationError, AnimationEvent, Mask, RuntimeClip, SamplingCursor};

/// What happens when playback reaches the end of a clip (or its start, at negative speed).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LoopMode {
    /// Play once and hold the last (first, when reversed) pose; the clip is then finished.
    #[default]
    Once,
    /// Wrap around: `time mod duration`.
    Repeat,
    /// Play forwards then backwards, endlessly.
    PingPong,
}

/// Which pose an additive clip is measured against (its delta is `clip pose − reference`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AdditiveReference {
    /// The instance's rest pose (as bound).
    RestPose,
    /// The additive clip's own pose at this time (seconds), typically `0.0`.
    ClipTime(f32),
}

/// One clip being played by an [`AnimationPlayer`].
#[derive(Clone, Debug)]
pub struct PlayingClip {
    /// Index in `animations` (u32: keeps the struct at 96 bytes, with `extras`).
    clip: u32,
    duration: f32,
    /// Play head; in `[0, d]` (Once, Repeat) or `[0, 2d)` (PingPong).
    time: f32,
    speed: f32,
    weight: f32,
    mode: LoopMode,
    paused: bool,
    fade_from: f32,
    fade_to: f32,
    fade_elapsed: f32,
    fade_duration: f32,
    cursor: SamplingCursor,
    /// Mask, event and root-motion state; `None` (a clip without a mask that started with
    /// nothing recorded, fresh, no loops counted) keeps the struct as small as before these
    /// features.
    extras: Option<Box<LayerExtras>>,
}

/// The state of a [`PlayingClip`] only its optional features use.
#[derive(Clone, Debug)]
struct LayerExtras {
    mask: Option<Arc<Mask>>,
    /// Not moved yet since it started (events: a marker at the start time is reported).
    fresh: bool,
    /// Loop boundaries passed since it started (counted only while recording events).
    loops: u32,
    root: Option<LayerRoot>,
}

impl Default for LayerExtras {
    fn default() -> Self {
        Self {
            mask: None,
            fresh: true,
            loops: 0,
            root: None,
        }
    }
}

/// What a playing clip keeps for root motion.
#[derive(Clone, Debug)]
struct LayerRoot {
    /// The root's local transform at the last sample (`None`: start afresh).
    prev: Option<Transform>,
    cursor: SamplingCursor,
    /// Loop wraps in the current frame (negative backwards).
    wraps: f32,
}

impl PlayingClip {
    fn new(clip: usize, runtime: &RuntimeClip) -> Self {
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
            extras: None,
        }
    }

    fn extras_mut(&mut self) -> &mut LayerExtras {
        self.extras.get_or_insert_with(Box::default)
    }

    fn mask_ref(&self) -> Option<&Mask> {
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
        self.extras_mut().mask = Some(mask.into());
    }

    /// Removes the mask: the clip counts on every node again.
    pub fn clear_mask(&mut self) {
        if let Some(x) = self.extras.as_mut() {
            x.mask = None;
        }
    }

    /// The clip's mask, if any.
    pub fn mask(&self) -> Option<&Arc<Mask>> {
        self.extras.as_ref().and_then(|x| x.mask.as_ref())
    }

    /// Loop boundaries passed since the clip started (counted while the player records
    /// events, see [`AnimationEvent::Looped`]).
    pub fn loop_count(&self) -> u32 {
        self.extras.as_ref().map_or(0, |x| x.loops)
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

    fn wrap(&self, t: f32) -> f32 {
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

    fn fade_factor(&self) -> f32 {
        if self.fade_duration <= 0.0 {
            return self.fade_to;
        }
        let a = (self.fade_elapsed / self.fade_duration).min(1.0);
        self.fade_from + (self.fade_to - self.fade_from) * a
    }

    fn start_fade(&mut self, to: f32, duration: f32) {
        self.fade_from = self.fade_factor();
        self.fade_to = to;
        self.fade_elapsed = 0.0;
        self.fade_duration = duration;
    }

    fn fade_done_out(&self) -> bool {
        self.fade_to == 0.0 && self.fade_elapsed >= self.fade_duration
    }

    fn advance(&mut self, dt: f32) {
        self.fade_elapsed += dt.abs();
        if !self.paused {
            self.time = self.wrap(self.time + dt * self.speed);
        }
    }

    /// [`Self::advance`], appending to `events` what happened on the way.
    fn advance_recording(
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
            self.extras.as_ref().is_none_or(|x| x.fresh),
            crossings,
        );
        if to != from {
            self.extras_mut().fresh = false;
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
                    let x = self.extras_mut();
                    x.loops = x.loops.saturating_add(1);
                    AnimationEvent::Looped {
                        clip,
                        count: x.loops,
                    }
                }
                Crossing::Finished => AnimationEvent::Finished { clip },
            });
        }
        self.advance(dt);
        if fading_in && !self.is_fading() {
            events.push(AnimationEvent::CrossfadeCompleted { clip });
        }
    }
}

struct AdditiveClip {
    playing: PlayingClip,
    reference: AdditiveReference,
    /// Reference pose (full, rest-filled) and weights, computed on first use.
    reference_pose: Option<(Vec<Transform>, Vec<f32>)>,
}

/// Per node: which properties any clip of the asset animates.
const T: u8 = 1;
const R: u8 = 2;
const S: u8 = 4;

/// Everything resolved once, when the player is bound to its instance's entities.
#[derive(Clone, Debug)]
pub(crate) struct Binding {
    /// Node index → entity (only nodes some clip animates and the instance spawned).
    pub(crate) transform_targets: Vec<(usize, Entity)>,
    /// (entity, start, len) into the pose weights.
    pub(crate) weight_targets: Vec<(Entity, usize, usize)>,
    pub(crate) rest: Vec<Transform>,
    pub(crate) rest_weights: Vec<f32>,
    /// (node, start, len) of every node's range of the pose weights (for masks).
    weight_nodes: Box<[(usize, usize, usize)]>,
    /// Per clip: (clip weight offset, pose weight start, len).
    clip_weight_maps: Vec<Vec<(usize, usize, usize)>>,
    /// Where [`crate::animate`] last found `transform_targets` in the world; `None` until it
    /// looks, and again once a target was not where it said.
    pub(crate) located: Option<Located>,
}

/// Where a player's transform targets are in the world's archetypes (found by
/// `crate::system`, checked there before every write).
#[derive(Clone, Debug, Default)]
pub(crate) struct Located {
    /// Per transform target: its archetype's index in `World::archetypes` and its row there,
    /// or `(NOT_FOUND, 0)` for a target that had no `Transform` (or was despawned).
    pub(crate) rows: Vec<(u32, u32)>,
    /// Per archetype holding some target (the first `span_count`): its index and the first
    /// and end rows of their span. Inline, not a `Vec`: every frame reads it for every
    /// player, and a second cache miss per player showed in the frame.
    pub(crate) spans: [(u32, u32, u32); MAX_SPANS],
    /// How many of `spans` are used.
    pub(crate) span_count: u8,
    /// Whether in each archetype the targets' span holds no other instance's rows (and they
    /// are in at most [`MAX_SPANS`] archetypes).
    pub(crate) compact: bool,
    /// Whether another player is bound to one of the targets.
    pub(crate) shares: bool,
}

/// The archetype index of a target that [`Located`] did not find.
pub(crate) const NOT_FOUND: u32 = u32::MAX;

/// Archetypes a player's targets may span and still be written from its own task.
pub(crate) const MAX_SPANS: usize = 8;

/// Plays the clips of one glTF scene instance on that instance's entities.
///
/// Put it on the instance's root entity, or on any entity: it keeps its own copy of the
/// instance's node → entity map. [`crate::animate`] binds it on its first run (clip targets
/// resolved to entities and the rest pose captured from their [`Transform`] and
/// [`sinew_scene::MorphWeights`]), then every frame advances it and writes the pose.
///
/// Pose rules: each playing clip gives a full pose (the rest pose where the clip does not
/// animate a property); the clips are blended by weight (translation and scale linearly,
/// rotations by a hemisphere-aligned weighted sum, normalized; morph weights linearly); when
/// the weights sum to less than 1 the rest pose makes up the difference, when more they are
/// normalized. Additive clips are then applied on top, each as its difference from its
/// reference pose, scaled by its weight. Nodes that no clip of the asset animates are never
/// written; animated nodes that no active clip moves get their rest pose.
///
/// ```
/// use std::sync::Arc;
/// use sinew_animation::{animate, AnimationPlayer, LoopMode};
/// use sinew_scene::{hecs::World, AnimationClip, Channel, Interpolation, SceneInstance,
///     TargetPath, Transform};
///
/// let mut world = World::new();
/// let node = world.spawn((Transform::IDENTITY,));
/// let clip = AnimationClip {
///     markers: Vec::new(),
///     name: Some("slide".into()),
///     duration: 1.0,
///     times: vec![vec![0.0, 1.0]],
///     channels: vec![Channel {
///         target_node: 0, path: TargetPath::Translation,
///         interpolation: Interpolation::Linear, times: 0,
///         values: vec![0.0, 0.0, 0.0, 2.0, 0.0, 0.0], components: 3,
///     }],
/// };
/// let instance = SceneInstance {
///     anchor: None,
///     roots: vec![node],
///     nodes: vec![Some(node)],
///     animations: Arc::from(vec![Arc::new(clip)]),
/// };
/// let mut player = AnimationPlayer::new(&instance).unwrap();
/// player.play_named("slide").unwrap().set_loop_mode(LoopMode::Repeat);
/// world.insert_one(node, player).unwrap();
///
/// animate(&mut world, 0.25);
/// assert_eq!(world.get::<&Transform>(node).unwrap().translation.x, 0.5);
/// ```
pub struct AnimationPlayer {
    animations: Arc<[Arc<AnimationClip>]>,
    clips: Arc<[Arc<RuntimeClip>]>,
    pub(crate) nodes: Vec<Option<Entity>>,
    layers: Vec<PlayingClip>,
    additive: Vec<AdditiveClip>,
    paused: bool,
    pub(crate) binding: Option<Binding>,
    pub(crate) pose: Vec<Transform>,
    pub(crate) pose_weights: Vec<f32>,
    scratch: Vec<Transform>,
    scratch_weights: Vec<f32>,
    clip_weights: Vec<f32>,
    acc: Vec<(Vec3, Vec4, Vec3)>,
    acc_weights: Vec<f32>,
    /// `Some(clip)` when `pose` is exactly `clip` sampled over the rest pose (nothing else
    /// applied), so the next single-clip frame need only resample the clip's properties.
    pose_is_clip: Option<usize>,
    /// What masks, events and root motion need; `None` until one of them is used, so that a
    /// player without them stays as small (and its frame touches as few cache lines) as
    /// before they existed.
    extras: Option<Box<Extras>>,
}

/// The parts of an [`AnimationPlayer`] only its optional features use.
#[derive(Default)]
struct Extras {
    /// Per node and per pose weight: the summed clip weights (masked blending only).
    totals: Vec<f32>,
    totals_weights: Vec<f32>,
    /// Events not yet drained; `None` while not recording.
    events: Option<Vec<AnimationEvent>>,
    crossings: Vec<Crossing>,
    root_motion_settings: Option<RootMotionSettings>,
    /// Built from the settings at bind time.
    root_motion: Option<RootMotionState>,
}

type ClipCache = Vec<(Weak<[Arc<AnimationClip>]>, Weak<[Arc<RuntimeClip>]>)>;
static RUNTIME_CACHE: Mutex<ClipCache> = Mutex::new(Vec::new());

/// The runtime form of every clip of `animations`, built once per asset and shared by every
/// player of it (cached by the `Arc`'s identity while any player holds it).
pub fn runtime_clips(
    animations: &Arc<[Arc<AnimationClip>]>,
) -> Result<Arc<[Arc<RuntimeClip>]>, AnimationError> {
    let mut cache = RUNTIME_CACHE.lock().unwrap_or_else(|e| e.into_inner());
    cache.retain(|(a, r)| a.strong_count() > 0 && r.strong_count() > 0);
    for (a, r) in cache.iter() {
        if let (Some(a), Some(r)) = (a.upgrade(), r.upgrade()) {
            if Arc::ptr_eq(&a, animations) {
                return Ok(r);
            }
        }
    }
    let built: Arc<[Arc<RuntimeClip>]> = animations
        .iter()
        .map(|c| RuntimeClip::new(c).map(Arc::new))
        .collect::<Result<Vec<_>, _>>()?
        .into();
    cache.push((Arc::downgrade(animations), Arc::downgrade(&built)));
    Ok(built)
}

impl AnimationPlayer {
    /// A player for the clips of `instance`, playing nothing yet.
    ///
    /// Errors when a clip of the asset is malformed (see [`RuntimeClip::new`]).
    pub fn new(instance: &SceneInstance) -> Result<Self, AnimationError> {
        Ok(Self {
            animations: instance.animations.clone(),
            clips: runtime_clips(&instance.animations)?,
            nodes: instance.nodes.clone(),
            layers: Vec::new(),
            additive: Vec::new(),
            paused: false,
            binding: None,
            pose: Vec::new(),
            pose_weights: Vec::new(),
            scratch: Vec::new(),
            scratch_weights: Vec::new(),
            clip_weights: Vec::new(),
            acc: Vec::new(),
            acc_weights: Vec::new(),
            pose_is_clip: None,
            extras: None,
        })
    }

    /// Extracts root motion as `settings` say (`None`: off, the default), from the next
    /// update on: see [`crate::root_motion`]. Each update then takes the root's movement out
    /// of the pose and keeps it as [`Self::root_motion`] (and [`crate::animate`] writes it
    /// into the player entity's [`RootMotion`] component, if it has one).
    ///
    /// ```
    /// use sinew_animation::{AnimationPlayer, LoopMode, RootMotionSettings};
    /// use sinew_gltf::GltfAsset;
    /// let asset = GltfAsset::demo();
    /// let mut world = hecs::World::new();
    /// let instance = asset.spawn(&mut world)?;
    /// let mut player = AnimationPlayer::new(&instance)?;
    /// player.set_root_motion(Some(RootMotionSettings::new(&asset)?))?;
    /// player.play_named("Walk")?.set_loop_mode(LoopMode::Repeat);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn set_root_motion(
        &mut self,
        settings: Option<RootMotionSettings>,
    ) -> Result<(), AnimationError> {
        let extras = self.extras.get_or_insert_with(Box::default);
        extras.root_motion = None;
        extras.root_motion_settings = settings;
        self.build_root_motion()?;
        for l in self.layers.iter_mut() {
            if let Some(x) = l.extras.as_mut() {
                x.root = None;
            }
        }
        self.pose_is_clip = None;
        Ok(())
    }

    fn build_root_motion(&mut self) -> Result<(), AnimationError> {
        let Some(extras) = self.extras.as_mut() else {
            return Ok(());
        };
        let (Some(settings), Some(binding)) = (&extras.root_motion_settings, &self.binding) else {
            return Ok(());
        };
        let rest = binding
            .rest
            .get(settings.node)
            .copied()
            .unwrap_or(Transform::IDENTITY);
        extras.root_motion = Some(RootMotionState::new(
            settings.clone(),
            &self.animations,
            self.clips.iter().map(|c| c.duration()),
            rest,
        )?);
        Ok(())
    }

    /// The root motion extracted by the last update (zero when off or before the first).
    pub fn root_motion(&self) -> RootMotion {
        self.extras
            .as_ref()
            .and_then(|x| x.root_motion.as_ref())
            .map_or_else(RootMotion::default, |r| r.delta)
    }

    /// The names of the clips, in glTF order; an unnamed clip is listed as `animations[i]`.
    pub fn clip_names(&self) -> Vec<String> {
        self.animations
            .iter()
            .enumerate()
            .map(|(i, c)| c.name.clone().unwrap_or_else(|| format!("animations[{i}]")))
            .collect()
    }

    /// The clip named `name`, or an error listing the names there are.
    fn named(&self, name: &str) -> Result<usize, AnimationError> {
        self.clip_index(name)
            .ok_or_else(|| AnimationError::NoSuchName {
                name: name.to_owned(),
                available: self.clip_names(),
            })
    }

    /// Starts or stops recording [`AnimationEvent`]s (off by default: a player nobody reads
    /// events from does no event work and keeps no queue). Stopping drops the queued events.
    pub fn record_events(&mut self, on: bool) {
        match (on, self.is_recording_events()) {
            (true, false) => {
                // Clips already playing are not starting now: a marker at their current time
                // is not reported until they pass it.
                let playing = self.layers.iter_mut();
                for l in playing.chain(self.additive.iter_mut().map(|a| &mut a.playing)) {
                    let fresh = l.extras.as_ref().is_none_or(|x| x.fresh);
                    let (time, paused) = (l.time, l.paused);
                    l.extras_mut().fresh = fresh && time == 0.0 && !paused;
                }
                self.extras.get_or_insert_with(Box::default).events = Some(Vec::new());
            }
            (false, true) => {
                if let Some(x) = self.extras.as_mut() {
                    x.events = None;
                }
            }
            _ => {}
        }
    }

    /// Whether [`Self::record_events`] is on.
    pub fn is_recording_events(&self) -> bool {
        self.extras.as_ref().is_some_and(|x| x.events.is_some())
    }

    /// The events recorded since the last drain, oldest first (they stay queued until taken,
    /// however many frames later).
    pub fn events(&self) -> &[AnimationEvent] {
        self.extras
            .as_ref()
            .and_then(|x| x.events.as_deref())
            .unwrap_or(&[])
    }

    /// Takes the recorded events, oldest first.
    pub fn drain_events(&mut self) -> Vec<AnimationEvent> {
        match self.extras.as_mut().and_then(|x| x.events.as_mut()) {
            Some(events) => std::mem::take(events),
            None => Vec::new(),
        }
    }

    fn started(&mut self, clip: usize) {
        if let Some(events) = self.extras.as_mut().and_then(|x| x.events.as_mut()) {
            events.push(AnimationEvent::Started { clip });
        }
    }

    /// The number of clips available.
    pub fn clip_count(&self) -> usize {
        self.clips.len()
    }

    /// The runtime form of clip `index`.
    pub fn runtime_clip(&self, index: usize) -> Option<&Arc<RuntimeClip>> {
        self.clips.get(index)
    }

    /// The index of the first clip named `name`.
    pub fn clip_index(&self, name: &str) -> Option<usize> {
        self.animations
            .iter()
            .position(|c| c.name.as_deref() == Some(name))
    }

    fn check(&self, index: usize) -> Result<(), AnimationError> {
        if index < self.clips.len() {
            Ok(())
        } else {
            Err(AnimationError::NoSuchIndex(index))
        }
    }

    /// Stops everything and plays clip `index` from time 0 at weight 1 ([`LoopMode::Once`],
    /// speed 1); returns it for further settings.
    pub fn play(&mut self, index: usize) -> Result<&mut PlayingClip, AnimationError> {
        self.check(index)?;
        self.layers.clear();
        self.additive.clear();
        self.started(index);
        self.layers
            .push(PlayingClip::new(index, &self.clips[index]));
        Ok(self.layers.last_mut().expect("just pushed"))
    }

    /// [`Self::play`] by glTF animation name; the error lists the asset's clip names.
    pub fn play_named(&mut self, name: &str) -> Result<&mut PlayingClip, AnimationError> {
        let index = self.named(name)?;
        self.play(index)
    }

    /// [`Self::blend`] by glTF animation name.
    pub fn blend_named(
        &mut self,
        name: &str,
        weight: f32,
    ) -> Result<&mut PlayingClip, AnimationError> {
        let index = self.named(name)?;
        self.blend(index, weight)
    }

    /// [`Self::crossfade`] by glTF animation name.
    pub fn crossfade_named(
        &mut self,
        name: &str,
        duration: f32,
    ) -> Result<&mut PlayingClip, AnimationError> {
        let index = self.named(name)?;
        self.crossfade(index, duration)
    }

    /// [`Self::add_additive`] by glTF animation name.
    pub fn add_additive_named(
        &mut self,
        name: &str,
        reference: AdditiveReference,
        weight: f32,
    ) -> Result<&mut PlayingClip, AnimationError> {
        let index = self.named(name)?;
        self.add_additive(index, reference, weight)
    }

    /// Adds clip `index` to the blend with `weight`, keeping what plays (if it already plays,
    /// only its weight changes).
    pub fn blend(&mut self, index: usize, weight: f32) -> Result<&mut PlayingClip, AnimationError> {
        self.check(index)?;
        let pos = match self.layers.iter().position(|l| l.clip() == index) {
            Some(p) => p,
            None => {
                self.started(index);
                self.layers
                    .push(PlayingClip::new(index, &self.clips[index]));
                self.layers.len() - 1
            }
        };
        let layer = &mut self.layers[pos];
        layer.set_weight(weight);
        Ok(layer)
    }

    /// Crossfades to clip `index` over `duration` seconds: every clip playing now fades out
    /// linearly to weight 0 (and is then dropped) while `index` fades in from 0 (from its
    /// current fade if it already plays) to 1. `duration ≤ 0` is [`Self::play`].
    ///
    /// A clip that was not playing starts at time 0 with the loop mode and speed of the
    /// outgoing clip (the one with the largest weight now), so a looping character keeps
    /// looping; set others on the returned clip.
    pub fn crossfade(
        &mut self,
        index: usize,
        duration: f32,
    ) -> Result<&mut PlayingClip, AnimationError> {
        self.check(index)?;
        let outgoing = self
            .layers
            .iter()
            .filter(|l| l.clip() != index)
            .max_by(|a, b| a.effective_weight().total_cmp(&b.effective_weight()))
            .map(|l| (l.mode, l.speed));
        if duration.is_nan() || duration <= 0.0 {
            let layer = self.play(index)?;
            if let Some((mode, speed)) = outgoing {
                layer.set_loop_mode(mode);
                layer.set_speed(speed);
            }
            return Ok(layer);
        }
        for layer in &mut self.layers {
            if layer.clip() != index {
                layer.start_fade(0.0, duration);
            }
        }
        let pos = match self.layers.iter().position(|l| l.clip() == index) {
            Some(p) => p,
            None => {
                self.started(index);
                let mut l = PlayingClip::new(index, &self.clips[index]);
                l.fade_from = 0.0;
                l.fade_to = 0.0;
                if let Some((mode, speed)) = outgoing {
                    l.set_loop_mode(mode);
                    l.set_speed(speed);
                }
                self.layers.push(l);
                self.layers.len() - 1
            }
        };
        let layer = &mut self.layers[pos];
        layer.start_fade(1.0, duration);
        Ok(layer)
    }

    /// Adds clip `index` as an additive layer with `weight`: its difference from `reference`
    /// (translation `t − t_ref`, rotation `q_ref⁻¹ · q`, scale `s / s_ref`, morph weights
    /// `w − w_ref`), scaled by `weight`, is applied on top of the blended pose.
    pub fn add_additive(
        &mut self,
        index: usize,
        reference: AdditiveReference,
        weight: f32,
    ) -> Result<&mut PlayingClip, AnimationError> {
        self.check(index)?;
        self.started(index);
        let mut playing = PlayingClip::new(index, &self.clips[index]);
        playing.set_weight(weight);
        self.additive.push(AdditiveClip {
            playing,
            reference,
            reference_pose: None,
        });
        Ok(&mut self.additive.last_mut().expect("just pushed").playing)
    }

    /// Stops every clip (the bound nodes return to their rest pose on the next update).
    pub fn stop(&mut self) {
        self.layers.clear();
        self.additive.clear();
    }

    /// Pauses the whole player: time and fades stand still.
    pub fn pause(&mut self) {
        self.paused = true;
    }

    /// Resumes after [`Self::pause`].
    pub fn resume(&mut self) {
        self.paused = false;
    }

    /// Whether the player is paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Moves the play head of every playing clip to `time` seconds.
    pub fn seek(&mut self, time: f32) {
        self.clips_mut().for_each(|c| c.seek(time));
    }

    /// Sets the speed of every playing clip (negative plays backwards).
    pub fn set_speed(&mut self, speed: f32) {
        self.clips_mut().for_each(|c| c.set_speed(speed));
    }

    /// Sets the loop mode of every playing clip.
    pub fn set_loop_mode(&mut self, mode: LoopMode) {
        self.clips_mut().for_each(|c| c.set_loop_mode(mode));
    }

    /// True when nothing plays any more: no blended clip, or every one of them is a finished
    /// [`LoopMode::Once`] clip and no crossfade is in progress.
    pub fn is_finished(&self) -> bool {
        self.layers
            .iter()
            .all(|l| l.is_finished() && l.fade_elapsed >= l.fade_duration)
    }

    /// The blended clips playing now (crossfading ones included), in the order they started.
    pub fn playing(&self) -> &[PlayingClip] {
        &self.layers
    }

    /// The blended clip playing with index `index`, for changing its settings.
    pub fn playing_mut(&mut self, index: usize) -> Option<&mut PlayingClip> {
        self.layers.iter_mut().find(|l| l.clip() == index)
    }

    /// Whether a crossfade is in progress (some blended clip's weight is fading).
    pub fn is_crossfading(&self) -> bool {
        self.layers.iter().any(PlayingClip::is_fading)
    }

    /// Seconds until every fade in progress is done (0 when none is).
    pub fn crossfade_remaining(&self) -> f32 {
        self.layers
            .iter()
            .map(PlayingClip::fade_remaining)
            .fold(0.0, f32::max)
    }

    /// The additive layers, in the order added (their index is what
    /// [`Self::remove_additive`] takes).
    pub fn additive_layers(&self) -> impl ExactSizeIterator<Item = &PlayingClip> {
        self.additive.iter().map(|a| &a.playing)
    }

    /// Additive layer `layer` (an index into [`Self::additive_layers`]), for changing its
    /// settings.
    pub fn additive_layer_mut(&mut self, layer: usize) -> Option<&mut PlayingClip> {
        self.additive.get_mut(layer).map(|a| &mut a.playing)
    }

    /// What additive layer `layer` is measured against.
    pub fn additive_reference(&self, layer: usize) -> Option<AdditiveReference> {
        self.additive.get(layer).map(|a| a.reference)
    }

    /// Removes additive layer `layer` (an index into [`Self::additive_layers`]; later layers
    /// move down by one); returns it, or `None` when there is no such layer.
    pub fn remove_additive(&mut self, layer: usize) -> Option<PlayingClip> {
        (layer < self.additive.len()).then(|| self.additive.remove(layer).playing)
    }

    /// The playing (blended or additive) clip with index `index`.
    pub fn clip_mut(&mut self, index: usize) -> Option<&mut PlayingClip> {
        self.clips_mut().find(|c| c.clip() == index)
    }

    fn clips_mut(&mut self) -> impl Iterator<Item = &mut PlayingClip> {
        self.layers
            .iter_mut()
            .chain(self.additive.iter_mut().map(|a| &mut a.playing))
    }

    /// Whether [`Self::bind`] has run.
    pub fn is_bound(&self) -> bool {
        self.binding.is_some()
    }

    /// Resolves clip targets to this instance's entities and captures the rest pose from their
    /// current [`Transform`] / [`sinew_scene::MorphWeights`] (missing components: identity /
    /// zeros). [`crate::animate`] calls it on a player's first run; call it again to
    /// re-capture the rest pose.
    pub fn bind(&mut self, world: &hecs::World) {
        let n = self
            .clips
            .iter()
            .map(|c| c.node_count())
            .max()
            .unwrap_or(0)
            .max(self.nodes.len());
        let mut mask = vec![0u8; n];
        let mut weight_len: Vec<Option<usize>> = vec![None; n];
        for clip in self.clips.iter() {
            for (node, path) in clip.transform_targets() {
                mask[node] |= match path {
                    TargetPath::Translation => T,
                    TargetPath::Rotation => R,
                    _ => S,
                };
            }
            for wt in clip.weight_targets() {
                let l = weight_len[wt.node].get_or_insert(0);
                *l = (*l).max(wt.len);
            }
        }
        let entity = |i: usize| self.nodes.get(i).copied().flatten();
        let mut rest = vec![Transform::IDENTITY; n];
        let mut transform_targets = Vec::new();
        for (i, r) in rest.iter_mut().enumerate() {
            let Some(e) = entity(i) else { continue };
            if let Ok(t) = world.get::<&Transform>(e) {
                *r = *t;
            }
            if mask[i] != 0 {
                transform_targets.push((i, e));
            }
        }
        let mut rest_weights = Vec::new();
        let mut weight_targets = Vec::new();
        let mut node_start = vec![usize::MAX; n];
        let mut weight_nodes = Vec::new();
        for (i, len) in weight_len.iter().enumerate() {
            let Some(len) = *len else { continue };
            let e = entity(i);
            let stored = e.and_then(|e| {
                world
                    .get::<&sinew_scene::MorphWeights>(e)
                    .ok()
                    .map(|w| w.0.clone())
            });
            let mut w = stored.unwrap_or_default();
            w.resize(w.len().max(len), 0.0);
            node_start[i] = rest_weights.len();
            weight_nodes.push((i, rest_weights.len(), w.len()));
            if let Some(e) = e {
                weight_targets.push((e, rest_weights.len(), w.len()));
            }
            rest_weights.extend_from_slice(&w);
        }
        let clip_weight_maps = self
            .clips
            .iter()
            .map(|c| {
                c.weight_targets()
                    .iter()
                    .map(|wt| (wt.offset, node_start[wt.node], wt.len))
                    .collect()
            })
            .collect();
        self.pose = rest.clone();
        self.pose_weights = rest_weights.clone();
        self.scratch = rest.clone();
        self.scratch_weights = rest_weights.clone();
        self.acc = vec![(Vec3::ZERO, Vec4::ZERO, Vec3::ZERO); n];
        for a in &mut self.additive {
            a.reference_pose = None;
        }
        self.pose_is_clip = None;
        self.binding = Some(Binding {
            transform_targets,
            weight_targets,
            rest,
            rest_weights,
            weight_nodes: weight_nodes.into_boxed_slice(),
            clip_weight_maps,
            located: None,
        });
        // The clips were validated when the player was made; their root channels are too.
        let _ = self.build_root_motion();
    }

    /// The pose computed by the last [`Self::update`], indexed by glTF node.
    pub fn pose(&self) -> &[Transform] {
        &self.pose
    }

    /// Samples `clip` at `time` into `self.scratch` / `self.scratch_weights`, from rest.
    fn sample_into_scratch(&mut self, clip: usize, time: f32, cursor: &mut SamplingCursor) {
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
        let plain = self
            .extras
            .as_ref()
            .is_none_or(|x| x.events.is_none() && x.root_motion.is_none());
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

        let single = self.layers.len() == 1
            && self.layers[0].effective_weight() >= 1.0
            && self.layers[0].mask_ref().is_none();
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

    /// The clips' advance when recording events or extracting root motion (kept out of
    /// [`Self::update`] so that the plain path stays as it was).
    #[cold]
    #[inline(never)]
    fn advance_with_events_and_root_motion(&mut self, dt: f32) {
        let Some(extras) = self.extras.as_mut() else {
            return;
        };
        if let Some(rm) = &extras.root_motion {
            for l in &mut self.layers {
                let (clip, time) = (l.clip(), l.sample_time());
                let to = if l.paused {
                    l.time
                } else {
                    l.time + dt * l.speed
                };
                let wraps = if l.mode == LoopMode::Repeat && l.duration > 0.0 {
                    (to / l.duration).floor() - (l.time / l.duration).floor()
                } else {
                    0.0
                };
                let root = l.extras_mut().root.get_or_insert_with(|| LayerRoot {
                    prev: None,
                    cursor: rm.cursor(clip),
                    wraps: 0.0,
                });
                if root.prev.is_none() {
                    root.prev = Some(rm.sample(clip, &mut root.cursor, time));
                }
                root.wraps = wraps;
            }
        }
        match &mut extras.events {
            None => {
                for l in &mut self.layers {
                    l.advance(dt);
                }
                for a in &mut self.additive {
                    a.playing.advance(dt);
                }
            }
            Some(events) => {
                let layers = self
                    .layers
                    .iter_mut()
                    .chain(self.additive.iter_mut().map(|a| &mut a.playing));
                for l in layers {
                    let markers = &self.animations[l.clip()].markers;
                    l.advance_recording(dt, markers, &mut extras.crossings, events);
                }
            }
        }
    }

    /// Blends the clips' root movements since the last frame into the root motion delta and
    /// takes the extracted parts out of the root's pose (see [`crate::root_motion`]).
    fn extract_root_motion(&mut self) {
        let Some(rm) = self.extras.as_mut().and_then(|x| x.root_motion.as_mut()) else {
            return;
        };
        let node = rm.settings.node;
        // One clip at full weight, nothing added: the pose's root is that clip's sample.
        let posed = (self.layers.len() == 1
            && self.additive.is_empty()
            && self.layers[0].mask_ref().is_none()
            && self.layers[0].effective_weight() >= 1.0)
            .then(|| self.pose.get(node).copied())
            .flatten();
        let (mut translation, mut turn, mut total) = (Vec3::ZERO, 0.0f32, 0.0f32);
        for l in &mut self.layers {
            let (clip, time) = (l.clip(), l.sample_time());
            let w = l.effective_weight() * l.mask_ref().map_or(1.0, |m| m.weight(node));
            let Some(root) = l.extras.as_mut().and_then(|x| x.root.as_mut()) else {
                continue;
            };
            let now = match posed {
                Some(pose) => pose,
                None => rm.sample(clip, &mut root.cursor, time),
            };
            let prev = root.prev.replace(now).unwrap_or(now);
            if w <= 0.0 {
                continue;
            }
            let (t, y) = rm.clip_delta(clip, prev, now, root.wraps);
            translation += t * w;
            turn += y * w;
            total += w;
        }
        let inv = 1.0 / total.max(1.0);
        rm.set_delta(translation * inv, turn * inv);
        if let Some(root) = self.pose.get_mut(node) {
            rm.remove_from(root);
        }
    }

    fn blend_layers(&mut self) {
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
    fn blend_single_masked(&mut self) {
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
    fn blend_layers_masked(&mut self) {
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

    fn apply_additive(&mut self) {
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
fn sample_over(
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
fn accumulate(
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
fn accumulate_per_node(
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
fn accumulate_weights_per_node(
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::animate;
    use sinew_scene::{Channel, Interpolation, MorphWeights};
    use std::f32::consts::FRAC_PI_2;

    fn lin(node: usize, path: TargetPath, times: usize, values: Vec<f32>) -> Channel {
        let components = match path {
            TargetPath::Rotation => 4,
            TargetPath::Weights => 2,
            _ => 3,
        };
        Channel {
            target_node: node,
            path,
            interpolation: Interpolation::Linear,
            times,
            values,
            components,
        }
    }

    /// Node 0: root (rest translation (0,1,0)), node 1: child with morph weights, node 2:
    /// never animated.
    /// * clip 0 "move": node 0 translation x 0 → 4 over 0..2 s; node 1 weights [0,0] → [1,0].
    /// * clip 1 "turn": node 0 rotation identity → 90° about z over 0..1 s; translation x = 10 held.
    /// * clip 2 "nod": node 1 rotation identity → 90° about x over 0..1 s.
    pub(crate) fn setup() -> (hecs::World, SceneInstance, [hecs::Entity; 3]) {
        let q90 = Quat::from_rotation_z(FRAC_PI_2).to_array();
        let x90 = Quat::from_rotation_x(FRAC_PI_2).to_array();
        let id = Quat::IDENTITY.to_array();
        let clips = vec![
            AnimationClip {
                markers: Vec::new(),
                name: Some("move".into()),
                duration: 2.0,
                times: vec![vec![0.0, 2.0]],
                channels: vec![
                    lin(
                        0,
                        TargetPath::Translation,
                        0,
                        vec![0.0, 0.0, 0.0, 4.0, 0.0, 0.0],
                    ),
                    lin(1, TargetPath::Weights, 0, vec![0.0, 0.0, 1.0, 0.0]),
                ],
            },
            AnimationClip {
                markers: Vec::new(),
                name: Some("turn".into()),
                duration: 1.0,
                times: vec![vec![0.0, 1.0], vec![0.5]],
                channels: vec![
                    lin(0, TargetPath::Rotation, 0, [id, q90].concat()),
                    lin(0, TargetPath::Translation, 1, vec![10.0, 0.0, 0.0]),
                ],
            },
            AnimationClip {
                markers: Vec::new(),
                name: Some("nod".into()),
                duration: 1.0,
                times: vec![vec![0.0, 1.0]],
                channels: vec![lin(1, TargetPath::Rotation, 0, [id, x90].concat())],
            },
        ];
        let mut world = hecs::World::new();
        let a = world.spawn((Transform::from_translation(Vec3::Y),));
        let b = world.spawn((Transform::IDENTITY, MorphWeights(vec![0.5, 0.25])));
        let c = world.spawn((Transform::from_translation(Vec3::Z),));
        let inst = SceneInstance {
            anchor: None,
            roots: vec![a],
            nodes: vec![Some(a), Some(b), Some(c)],
            animations: Arc::from(clips.into_iter().map(Arc::new).collect::<Vec<_>>()),
        };
        (world, inst, [a, b, c])
    }

    fn tr(world: &hecs::World, e: hecs::Entity) -> Transform {
        *world.get::<&Transform>(e).unwrap()
    }

    fn weights(world: &hecs::World, e: hecs::Entity) -> Vec<f32> {
        world.get::<&MorphWeights>(e).unwrap().0.clone()
    }

    fn near(a: Vec3, b: Vec3) -> bool {
        a.abs_diff_eq(b, 1e-5)
    }

    fn qnear(a: Quat, b: Quat) -> bool {
        a.dot(b).abs() > 1.0 - 1e-6
    }

    #[test]
    fn plays_and_keeps_rest_for_untargeted() {
        let (mut world, inst, [a, b, c]) = setup();
        let mut p = AnimationPlayer::new(&inst).unwrap();
        p.play_named("move").unwrap();
        world.insert_one(a, p).unwrap();
        animate(&mut world, 0.5);
        // Translation animated; y of the clip value (0) replaces the rest y.
        assert!(near(tr(&world, a).translation, Vec3::new(1.0, 0.0, 0.0)));
        assert_eq!(weights(&world, b), vec![0.25, 0.0]);
        // Node 2 is not animated by any clip: untouched.
        assert_eq!(tr(&world, c), Transform::from_translation(Vec3::Z));
        // Switching to "nod": node 0 is not in "nod", so it returns to its rest pose, and
        // node 1's weights go back to the defaults.
        world
            .get::<&mut AnimationPlayer>(a)
            .unwrap()
            .play(2)
            .unwrap();
        animate(&mut world, 0.5);
        assert_eq!(tr(&world, a), Transform::from_translation(Vec3::Y));
        assert_eq!(weights(&world, b), vec![0.5, 0.25]);
        let r = tr(&world, b).rotation;
        assert!(qnear(r, Quat::from_rotation_x(FRAC_PI_2 / 2.0)), "{r:?}");
        assert!(world
            .get::<&mut AnimationPlayer>(a)
            .unwrap()
            .play_named("nope")
            .is_err());
    }

    fn player_at(
        inst: &SceneInstance,
        world: &mut hecs::World,
        e: hecs::Entity,
    ) -> AnimationPlayer {
        let mut p = AnimationPlayer::new(inst).unwrap();
        p.bind(world);
        let _ = e;
        p
    }

    #[test]
    fn blending_two_clips_matches_hand_computed_pose() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.blend(0, 0.25).unwrap().seek(1.0); // move: x = 2, rotation identity
        p.blend(1, 0.75).unwrap().seek(1.0); // turn: x = 10, rotation 90° z
        p.update(0.0);
        let pose = p.pose()[0];
        assert!(near(
            pose.translation,
            Vec3::new(0.25 * 2.0 + 0.75 * 10.0, 0.0, 0.0)
        ));
        // Weighted sum of identity (0.25) and 90° z (0.75), normalized.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let want = Quat::from_xyzw(0.0, 0.0, 0.75 * s, 0.25 + 0.75 * s).normalize();
        assert!(qnear(pose.rotation, want), "{:?}", pose.rotation);
        // Morph weights: only "move" has them; "turn" contributes the defaults.
        let w = p.pose_weights.clone();
        assert!((w[0] - (0.25 * 0.5 + 0.75 * 0.5)).abs() < 1e-6, "{w:?}");
        assert!((w[1] - (0.25 * 0.0 + 0.75 * 0.25)).abs() < 1e-6, "{w:?}");
    }

    #[test]
    fn blend_weights_below_one_are_filled_by_rest_and_hemisphere_is_aligned() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.blend(0, 0.5).unwrap().seek(2.0); // x = 4
        p.update(0.0);
        // 0.5 · (4,0,0) + 0.5 · rest (0,1,0)
        assert!(near(p.pose()[0].translation, Vec3::new(2.0, 0.5, 0.0)));
        // q and -q blend to q, not to a zero quaternion.
        let mut acc = vec![(Vec3::ZERO, Vec4::ZERO, Vec3::ZERO)];
        let q = Quat::from_rotation_y(0.7);
        let t = |q| Transform {
            rotation: q,
            ..Transform::IDENTITY
        };
        accumulate(&mut acc, &mut [], &[t(q)], &[], 0.5);
        accumulate(&mut acc, &mut [], &[t(-q)], &[], 0.5);
        assert!(qnear(Quat::from_vec4(acc[0].1.normalize()), q));
    }

    #[test]
    fn crossfade_moves_weight_linearly_then_drops_the_old_clip() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.play(0).unwrap().set_speed(0.0); // move, held at t = 0: x = 0
        p.update(0.0);
        p.crossfade(1, 1.0).unwrap().set_speed(0.0); // turn held at t = 0: x = 10
        p.update(0.25);
        assert!(
            near(p.pose()[0].translation, Vec3::new(2.5, 0.0, 0.0)),
            "{:?}",
            p.pose()[0]
        );
        p.update(0.5);
        assert!(near(p.pose()[0].translation, Vec3::new(7.5, 0.0, 0.0)));
        p.update(0.5);
        assert_eq!(p.playing().len(), 1);
        assert_eq!(p.playing()[0].clip(), 1);
        assert!(near(p.pose()[0].translation, Vec3::new(10.0, 0.0, 0.0)));
    }

    #[test]
    fn additive_layer_adds_the_difference_from_its_reference() {
        let (mut world, inst, [a, b, _]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.play(0).unwrap().seek(1.0); // x = 2, weights [0.5, 0]
                                      // "turn" at 1 s relative to its own first frame: rotation +90° z, translation 0.
        p.add_additive(1, AdditiveReference::ClipTime(0.0), 0.5)
            .unwrap()
            .seek(1.0);
        // "nod" relative to the rest pose, weight 1: node 1 rotates by its full delta.
        p.add_additive(2, AdditiveReference::RestPose, 1.0)
            .unwrap()
            .seek(0.5);
        p.update(0.0);
        let pose = p.pose();
        assert!(near(pose[0].translation, Vec3::new(2.0, 0.0, 0.0)));
        // Half of the 90° delta, by nlerp from identity: exactly 45° by symmetry.
        assert!(qnear(
            pose[0].rotation,
            Quat::from_rotation_z(FRAC_PI_2 / 2.0)
        ));
        assert!(qnear(
            pose[1].rotation,
            Quat::from_rotation_x(FRAC_PI_2 / 2.0)
        ));
        let _ = b;
        let base = Transform {
            translation: Vec3::ONE,
            rotation: Quat::from_rotation_y(0.3),
            scale: Vec3::splat(2.0),
        };
        let reference = Transform {
            scale: Vec3::splat(2.0),
            ..Transform::IDENTITY
        };
        let clip = Transform {
            translation: Vec3::X,
            rotation: Quat::from_rotation_x(0.4),
            scale: Vec3::splat(3.0),
        };
        let out = apply_delta(base, clip, reference, 1.0);
        assert!(near(out.translation, Vec3::new(2.0, 1.0, 1.0)));
        assert!(near(out.scale, Vec3::splat(3.0)));
        assert!(qnear(
            out.rotation,
            base.rotation * Quat::from_rotation_x(0.4)
        ));
    }

    #[test]
    fn loop_modes_and_negative_speed() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        let x = |p: &AnimationPlayer| p.pose()[0].translation.x;
        // Once: holds at the end and is finished.
        p.play(0).unwrap();
        p.update(1.5);
        assert!((x(&p) - 3.0).abs() < 1e-5);
        assert!(!p.is_finished());
        p.update(1.0);
        assert_eq!(x(&p), 4.0);
        assert!(p.is_finished());
        // Negative speed from the end: runs backwards, finished at 0.
        p.set_speed(-2.0);
        assert!(!p.is_finished());
        p.update(0.25);
        assert!((x(&p) - 3.0).abs() < 1e-5);
        p.update(5.0);
        assert_eq!(x(&p), 0.0);
        assert!(p.is_finished());
        // Repeat: 2.5 s into a 2 s clip is 0.5 s; backwards wraps too.
        p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
        p.update(2.5);
        assert!((x(&p) - 1.0).abs() < 1e-5);
        assert!(!p.is_finished());
        p.set_speed(-1.0);
        p.update(1.0); // 0.5 - 1.0 → 1.5
        assert!((x(&p) - 3.0).abs() < 1e-5);
        // PingPong: 2.5 s is 1.5 s on the way back.
        p.play(0).unwrap().set_loop_mode(LoopMode::PingPong);
        p.update(2.5);
        assert!((x(&p) - 3.0).abs() < 1e-5);
        p.update(1.0); // 3.5 → 0.5
        assert!((x(&p) - 1.0).abs() < 1e-5);
        p.update(1.0); // 4.5 → wraps to 0.5 going forward
        assert!((x(&p) - 1.0).abs() < 1e-5);
        // Pause / resume / seek.
        p.pause();
        p.update(0.3);
        assert!((x(&p) - 1.0).abs() < 1e-5);
        p.resume();
        p.seek(1.0);
        p.update(0.0);
        assert!((x(&p) - 2.0).abs() < 1e-5);
    }

    #[test]
    fn frame_after_frame_equals_a_fresh_sample() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.play(1).unwrap().set_loop_mode(LoopMode::Repeat);
        for frame in 1..=40 {
            p.update(0.05);
            let mut fresh = player_at(&inst, &mut world, a);
            let now = &p.playing()[0];
            fresh.play(now.clip()).unwrap().seek(now.sample_time());
            fresh.update(0.0);
            assert_eq!(p.pose(), fresh.pose(), "frame {frame}");
            assert_eq!(p.pose_weights, fresh.pose_weights);
            if frame == 20 {
                p.play(0).unwrap().set_loop_mode(LoopMode::PingPong); // switch clips mid-way
            }
            if frame == 30 {
                p.play(1).unwrap();
            }
        }
    }

    #[test]
    fn runtime_clips_are_built_once_per_asset() {
        let (_, inst, _) = setup();
        let a = AnimationPlayer::new(&inst).unwrap();
        let b = AnimationPlayer::new(&inst).unwrap();
        assert!(Arc::ptr_eq(&a.clips, &b.clips));
        // Another asset (a different `animations` Arc) gets its own.
        let (_, other, _) = setup();
        let c = AnimationPlayer::new(&other).unwrap();
        assert!(!Arc::ptr_eq(&a.clips, &c.clips));
    }

    #[test]
    fn parallel_results_equal_single_threaded() {
        let run = |threads: usize| {
            let (mut world, inst, _) = setup();
            let mut roots = Vec::new();
            for i in 0..200 {
                let a = world.spawn((Transform::IDENTITY,));
                let b = world.spawn((Transform::IDENTITY, MorphWeights(vec![0.0, 0.0])));
                let inst = SceneInstance {
                    anchor: None,
                    roots: vec![a],
                    nodes: vec![Some(a), Some(b)],
                    ..inst.clone()
                };
                let mut p = AnimationPlayer::new(&inst).unwrap();
                p.blend(0, 0.6).unwrap().set_loop_mode(LoopMode::Repeat);
                p.blend(1, 0.4).unwrap().seek(i as f32 * 0.01);
                p.set_loop_mode(LoopMode::PingPong);
                world.spawn((p,));
                roots.push((a, b));
            }
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for _ in 0..30 {
                pool.install(|| animate(&mut world, 1.0 / 60.0));
            }
            roots
                .iter()
                .map(|&(a, b)| (tr(&world, a), tr(&world, b), weights(&world, b)))
                .collect::<Vec<_>>()
        };
        let one = run(1);
        assert_eq!(one, run(4));
        assert_ne!(one[0], one[50]);
    }

    #[test]
    fn names_first_api_and_errors_list_the_clip_names() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        let err = p.crossfade_named("Run", 0.2).unwrap_err().to_string();
        assert_eq!(
            err,
            r#"no animation named "Run" (the asset has: "move", "turn", "nod")"#
        );
        assert!(p.blend_named("Jump", 0.5).is_err());
        assert!(p
            .add_additive_named("Jump", AdditiveReference::RestPose, 1.0)
            .is_err());
        assert_eq!(p.blend_named("turn", 0.5).unwrap().clip(), 1);
        assert_eq!(p.crossfade_named("nod", 0.5).unwrap().clip(), 2);
        let layer = p
            .add_additive_named("move", AdditiveReference::RestPose, 0.5)
            .unwrap();
        assert_eq!((layer.clip(), layer.duration()), (0, 2.0));
    }

    /// Regression: a crossfade started the incoming clip as `Once` at speed 1, so a looping
    /// character froze at the end of the new clip.
    #[test]
    fn crossfade_keeps_the_outgoing_loop_mode_and_speed() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        let walk = p.play(0).unwrap();
        walk.set_loop_mode(LoopMode::Repeat);
        walk.set_speed(2.0);
        p.update(0.5); // move at 1.0 s
        let turn = p.crossfade(1, 0.5).unwrap();
        assert_eq!((turn.loop_mode(), turn.speed()), (LoopMode::Repeat, 2.0));
        p.update(0.25);
        assert!(p.is_crossfading());
        assert!((p.crossfade_remaining() - 0.25).abs() < 1e-6);
        let state: Vec<_> = p
            .playing()
            .iter()
            .map(|l| (l.clip(), l.effective_weight(), l.normalized_time()))
            .collect();
        // move: 1.0 + 0.5 = 1.5 s of 2 s, fading out; turn: 0.5 s of 1 s, fading in.
        assert_eq!(state, [(0, 0.5, 0.75), (1, 0.5, 0.5)]);
        p.update(0.25); // turn at 1.0 s: wraps (Repeat), does not hold at the end
        assert!(!p.is_crossfading());
        assert_eq!(p.crossfade_remaining(), 0.0);
        assert_eq!(p.playing().len(), 1);
        assert_eq!(p.playing()[0].sample_time(), 0.0);
        p.update(0.2);
        assert!((p.playing()[0].sample_time() - 0.4).abs() < 1e-6);
        assert!(!p.is_finished());
        // Told otherwise: the returned clip's settings win.
        p.crossfade(2, 0.5).unwrap().set_loop_mode(LoopMode::Once);
        assert_eq!(p.playing_mut(2).unwrap().loop_mode(), LoopMode::Once);
        // A zero-length crossfade is a `play` that keeps them too.
        let now = p.crossfade(0, 0.0).unwrap();
        assert_eq!((now.loop_mode(), now.speed()), (LoopMode::Repeat, 2.0));
    }

    #[test]
    fn additive_layers_are_listed_and_removed_one_by_one() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        p.play(0).unwrap().seek(1.0);
        p.add_additive(1, AdditiveReference::ClipTime(0.0), 0.5)
            .unwrap()
            .seek(1.0);
        p.add_additive(2, AdditiveReference::RestPose, 1.0)
            .unwrap()
            .seek(0.5);
        let listed: Vec<_> = p.additive_layers().map(|l| l.clip()).collect();
        assert_eq!(listed, [1, 2]);
        assert_eq!(p.additive_reference(1), Some(AdditiveReference::RestPose));
        assert_eq!(p.remove_additive(0).unwrap().clip(), 1);
        assert!(p.remove_additive(5).is_none());
        p.additive_layer_mut(0).unwrap().set_weight(0.5);
        p.update(0.0);
        // Only "nod" at half weight is left: node 0 has no rotation, node 1 turns 22.5°.
        assert!(qnear(p.pose()[0].rotation, Quat::IDENTITY));
        assert!(qnear(
            p.pose()[1].rotation,
            Quat::from_rotation_x(FRAC_PI_2 / 4.0)
        ));
    }

    #[test]
    fn masks_weigh_each_node_and_the_rest_pose_fills_the_remainder() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        // One clip on half of node 0: half its pose, half the rest pose.
        let m = p.play(0).unwrap();
        m.seek(1.0); // x = 2, node 1 weights [0.5, 0]
        m.set_mask(Mask::from_weights([0.5, 0.5]));
        p.update(0.0);
        assert!(near(p.pose()[0].translation, Vec3::new(1.0, 0.5, 0.0)));
        // Node 1: 0.5 · [0.5, 0] + 0.5 · rest [0.5, 0.25].
        assert_eq!(p.pose_weights, [0.5, 0.125]);

        // Two masked clips whose weights on node 0 sum to 0.75.
        p.blend(1, 1.0)
            .unwrap()
            .set_mask(Mask::from_weights([0.25, 0.0]));
        p.playing_mut(1).unwrap().seek(1.0); // x = 10, 90° about z
        p.update(0.0);
        let pose = p.pose()[0];
        // 0.5 · (2,0,0) + 0.25 · (10,0,0) + 0.25 · rest (0,1,0)
        assert!(
            near(pose.translation, Vec3::new(3.5, 0.25, 0.0)),
            "{pose:?}"
        );
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let want = Quat::from_xyzw(0.0, 0.0, 0.25 * s, 0.75 + 0.25 * s).normalize();
        assert!(qnear(pose.rotation, want), "{:?}", pose.rotation);
        assert_eq!(p.pose_weights, [0.5, 0.125]);

        // Weights above 1 on a node are normalized: an unmasked clip at 1 and the masked one.
        p.playing_mut(0).unwrap().clear_mask();
        p.update(0.0);
        let x = p.pose()[0].translation.x;
        assert!((x - (2.0 + 0.25 * 10.0) / 1.25).abs() < 1e-5, "{x}");

        // A masked additive layer: "turn" relative to its first frame, on node 0 at 0.5.
        p.play(0).unwrap().seek(1.0);
        p.add_additive(1, AdditiveReference::ClipTime(0.0), 1.0)
            .unwrap()
            .set_mask(Mask::from_weights([0.5]));
        p.additive_layer_mut(0).unwrap().seek(1.0);
        p.update(0.0);
        assert!(qnear(
            p.pose()[0].rotation,
            Quat::from_rotation_z(FRAC_PI_2 / 2.0)
        ));
        assert!(near(p.pose()[0].translation, Vec3::new(2.0, 0.0, 0.0)));
    }

    fn with_markers(inst: &SceneInstance, clip: usize, times: &[f32]) -> SceneInstance {
        let mut clips: Vec<Arc<AnimationClip>> = inst.animations.to_vec();
        let c = Arc::make_mut(&mut clips[clip]);
        for (i, &t) in times.iter().enumerate() {
            c.add_marker(t, format!("m{i}"));
        }
        SceneInstance {
            animations: Arc::from(clips),
            ..inst.clone()
        }
    }

    fn summary(events: &[AnimationEvent]) -> Vec<String> {
        events
            .iter()
            .map(|e| match e {
                AnimationEvent::Started { clip } => format!("start {clip}"),
                AnimationEvent::Finished { clip } => format!("finish {clip}"),
                AnimationEvent::Looped { clip, count } => format!("loop {clip} {count}"),
                AnimationEvent::CrossfadeCompleted { clip } => format!("faded {clip}"),
                AnimationEvent::Marker { clip, name, .. } => format!("{name} {clip}"),
            })
            .collect()
    }

    #[test]
    fn events_are_reported_once_in_order_and_kept_until_drained() {
        let (mut world, inst, [a, ..]) = setup();
        let inst = with_markers(&inst, 0, &[0.5, 1.5]);
        let mut p = player_at(&inst, &mut world, a);
        p.update(0.1);
        assert!(p.drain_events().is_empty(), "not recording: nothing");
        p.record_events(true);
        p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
        // One large step over a wrap: 0 → 3 s of a 2 s clip.
        p.update(3.0);
        // Read late: a second frame before draining, backwards 1 → 0 s (the wrap at 0).
        p.set_speed(-1.0);
        p.update(1.0);
        assert_eq!(
            summary(&p.drain_events()),
            ["start 0", "m0 0", "m1 0", "loop 0 1", "m0 0", "m0 0", "loop 0 2"]
        );
        assert!(p.events().is_empty());
        // Crossfade into a Once clip: started, completed, then finished; the outgoing clip
        // still plays while it fades (backwards from 0 it passes 1.5 s).
        p.crossfade(2, 0.5).unwrap().set_loop_mode(LoopMode::Once);
        p.playing_mut(2).unwrap().set_speed(1.0);
        p.update(0.5);
        p.update(0.75);
        let events = summary(&p.drain_events());
        assert_eq!(events, ["start 2", "m1 0", "faded 2", "finish 2"]);
        // Many frames at any speed report each marker once per pass.
        p.play(0).unwrap().set_loop_mode(LoopMode::PingPong);
        p.set_speed(3.7);
        for _ in 0..100 {
            p.update(1.0 / 60.0);
        }
        // 100 / 60 · 3.7 = 6.17 s of head: 0.5 (×2 per 4 s cycle) …
        let markers = p
            .drain_events()
            .iter()
            .filter(|e| matches!(e, AnimationEvent::Marker { .. }))
            .count();
        // Head 0 → 6.1667 over a 4 s cycle: 0.5, 1.5, (turn 2), 2.5, 3.5, (turn 4), 4.5, 5.5.
        assert_eq!(markers, 6);
    }

    #[test]
    fn root_motion_is_continuous_over_wraps_seeks_and_blends() {
        let (mut world, inst, [a, ..]) = setup();
        let mut p = player_at(&inst, &mut world, a);
        // "move" translates node 0 along x at 2 units per second (0 → 4 over 2 s).
        p.set_root_motion(Some(RootMotionSettings {
            node: 0,
            horizontal: true,
            vertical: false,
            yaw: false,
            parent_matrix: glam::Mat4::IDENTITY,
        }))
        .unwrap();
        let dx = |p: &AnimationPlayer| p.root_motion().translation.x;
        let layer = p.play(0).unwrap();
        layer.set_loop_mode(LoopMode::Repeat);
        layer.seek(1.5);
        // Over the wrap at 2 s: 0.5 per quarter second, every frame, no jump.
        for _ in 0..4 {
            p.update(0.25);
            assert!((dx(&p) - 0.5).abs() < 1e-5, "{}", dx(&p));
            // Taken out of the pose: the root stays at its rest x (0); y is the clip's (0).
            assert!(
                near(p.pose()[0].translation, Vec3::ZERO),
                "{:?}",
                p.pose()[0]
            );
        }
        assert!((p.playing()[0].sample_time() - 0.5).abs() < 1e-5);
        // Backwards over the wrap at 0: -2 in one second.
        p.set_speed(-1.0);
        p.update(1.0);
        assert!((dx(&p) + 2.0).abs() < 1e-5, "{}", dx(&p));
        // A seek is not motion: the next frame moves by its own 0.25 s only.
        p.seek(0.25);
        p.set_speed(1.0);
        p.update(0.25);
        assert!((dx(&p) - 0.5).abs() < 1e-5, "{}", dx(&p));
        // PingPong over the turn at 2 s: out 0.5 and back 0.5 in one frame is no motion.
        p.set_loop_mode(LoopMode::PingPong);
        p.seek(1.5);
        p.update(1.0);
        assert!(dx(&p).abs() < 1e-5, "{}", dx(&p));
        // Blended with a clip that holds still ("turn" holds x = 10) at half weight each:
        // half the motion.
        p.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
        p.playing_mut(0).unwrap().set_weight(0.5);
        p.blend(1, 0.5).unwrap();
        p.update(0.25);
        assert!((dx(&p) - 0.25).abs() < 1e-5, "{}", dx(&p));
        // Off again: nothing reported, the pose keeps its x.
        p.set_root_motion(None).unwrap();
        p.update(0.25);
        assert_eq!(p.root_motion(), RootMotion::default());
        assert!(p.pose()[0].translation.x > 1.0);
    }

    #[test]
    fn root_motion_yaw_is_extracted_and_removed_from_the_pose() {
        // Node 0 turns 0 → 90° about Y over 1 s (and leans 0.2 rad about X throughout).
        let lean = Quat::from_rotation_x(0.2);
        let keys = [lean, Quat::from_rotation_y(FRAC_PI_2) * lean]
            .map(|q| q.to_array())
            .concat();
        let clip = AnimationClip {
            name: Some("spin".into()),
            duration: 1.0,
            times: vec![vec![0.0, 1.0]],
            channels: vec![lin(0, TargetPath::Rotation, 0, keys)],
            markers: Vec::new(),
        };
        let mut world = hecs::World::new();
        let a = world.spawn((Transform::IDENTITY,));
        let inst = SceneInstance {
            roots: vec![a],
            nodes: vec![Some(a)],
            animations: Arc::from(vec![Arc::new(clip)]),
            anchor: None,
        };
        let mut p = player_at(&inst, &mut world, a);
        p.set_root_motion(Some(RootMotionSettings {
            node: 0,
            horizontal: false,
            vertical: false,
            yaw: true,
            parent_matrix: glam::Mat4::IDENTITY,
        }))
        .unwrap();
        let layer = p.play(0).unwrap();
        layer.set_loop_mode(LoopMode::Repeat);
        layer.seek(0.5);
        // 22.5° per quarter second, over the wrap too (the loop turns 90° in all).
        for _ in 0..4 {
            p.update(0.25);
            let turn = p.root_motion().rotation;
            assert!(
                qnear(turn, Quat::from_rotation_y(FRAC_PI_2 / 4.0)),
                "{turn:?}"
            );
            // Taken out of the pose: the lean stays, the turn about Y is the rest pose's (0).
            assert!(qnear(p.pose()[0].rotation, lean), "{:?}", p.pose()[0]);
        }
    }
}
