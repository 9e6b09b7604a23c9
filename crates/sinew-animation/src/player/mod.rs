//! [`AnimationPlayer`]: playback controls, loop modes, blending, crossfades, additive layers.
//!
//! The player is plain data plus a pose computation ([`AnimationPlayer::update`]); the ECS
//! side (binding to entities, writing components) is in [`crate::system`].
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | [`AnimationPlayer`], its controls (play, blend, crossfade, additive layers, events, root motion settings) and [`runtime_clips`] |
//! | `layer.rs` | [`PlayingClip`]: one clip's play head, speed, loop mode, weight and fade |
//! | `binding.rs` | [`AnimationPlayer::bind`]: targets resolved to entities, the rest pose captured |
//! | `update.rs` | [`AnimationPlayer::update`]: the clips advanced, the fast single-clip paths, root motion taken out |
//! | `blend.rs` | blending the layers (plain and masked), the additive layers, [`apply_delta`] |

mod binding;
mod blend;
mod layer;
mod mask_plan;
#[cfg(test)]
pub(crate) mod tests;
mod update;

use std::sync::{Arc, Mutex, Weak};

use glam::{Vec3, Vec4};
use hecs::Entity;
use sinew_scene::{AnimationClip, SceneInstance, Transform};

use crate::events::{Crossing, PlayerEvent};
use crate::root_motion::{RootMotion, RootMotionSettings, RootMotionState};
use crate::{AnimationError, AnimationEvent, RuntimeClip};

pub(crate) use binding::{Binding, Located, MAX_SPANS, NOT_FOUND};
pub use blend::apply_delta;
pub use layer::PlayingClip;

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

struct AdditiveClip {
    playing: PlayingClip,
    reference: AdditiveReference,
    /// Reference pose (full, rest-filled) and weights, computed on first use.
    reference_pose: Option<(Vec<Transform>, Vec<f32>)>,
}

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
    /// Whether events are recorded (the queue is in `extras`): a flag here, so that a frame
    /// need not look into `extras` to know.
    recording_events: bool,
    /// Whether the event queue may hold events (set when one is queued, cleared when it is
    /// drained): beside `recording_events`, so that [`crate::collect_events`] reads one
    /// line of a player with nothing queued, not its `extras`.
    events_pending: bool,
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
    /// Root motion, when on: built from the settings at bind time. Boxed on its own rather
    /// than in `extras`: a frame with root motion reads one small block of its own (the rest of
    /// the state is shared, see `RootMotionState`), and the player without it grows by a
    /// pointer only.
    root_motion: Option<Box<RootMotionState>>,
    /// What masks, events and root motion need; `None` until one of them is used, so that a
    /// player without them stays as small (and its frame touches as few cache lines) as
    /// before they existed.
    extras: Option<Box<Extras>>,
}

/// The parts of an [`AnimationPlayer`] only its optional features use.
#[derive(Default)]
struct Extras {
    /// Events not yet drained; `None` while not recording.
    events: Option<Vec<AnimationEvent>>,
    /// Per node and per pose weight: the summed clip weights (masked blending only).
    totals: Vec<f32>,
    totals_weights: Vec<f32>,
    crossings: Vec<Crossing>,
    root_motion_settings: Option<RootMotionSettings>,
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
            recording_events: false,
            events_pending: false,
            binding: None,
            pose: Vec::new(),
            pose_weights: Vec::new(),
            scratch: Vec::new(),
            scratch_weights: Vec::new(),
            clip_weights: Vec::new(),
            acc: Vec::new(),
            acc_weights: Vec::new(),
            pose_is_clip: None,
            root_motion: None,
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
        self.root_motion = None;
        let extras = self.extras.get_or_insert_with(Box::default);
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
        self.root_motion = Some(Box::new(RootMotionState::new(
            settings.clone(),
            &self.animations,
            self.clips.iter().map(|c| c.duration()),
            rest,
        )?));
        Ok(())
    }

    /// The root motion extracted by the last update (zero when off or before the first).
    pub fn root_motion(&self) -> RootMotion {
        self.root_motion
            .as_ref()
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
                    l.fresh = l.fresh && l.time == 0.0 && !l.paused;
                    l.quiet = layer::NO_INTERVAL;
                }
                self.extras.get_or_insert_with(Box::default).events = Some(Vec::new());
                self.recording_events = true;
            }
            (false, true) => {
                if let Some(x) = self.extras.as_mut() {
                    x.events = None;
                }
                self.recording_events = false;
                self.events_pending = false;
            }
            _ => {}
        }
    }

    /// Whether events may be queued (see `events_pending`).
    #[inline]
    pub(crate) fn events_pending(&self) -> bool {
        self.events_pending
    }

    /// Whether [`Self::record_events`] is on.
    pub fn is_recording_events(&self) -> bool {
        self.recording_events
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
        self.events_pending = false;
        match self.extras.as_mut().and_then(|x| x.events.as_mut()) {
            Some(events) => std::mem::take(events),
            None => Vec::new(),
        }
    }

    /// Moves the recorded events, oldest first, to the end of `out`, each with `entity`
    /// (the queue keeps its capacity: no allocation per frame). What
    /// [`crate::events::collect_events`] runs on every player.
    pub fn drain_events_into(&mut self, entity: Entity, out: &mut Vec<PlayerEvent>) {
        if !std::mem::take(&mut self.events_pending) {
            // Most frames have no event: the queue is not looked at.
            return;
        }
        match self.extras.as_mut().and_then(|x| x.events.as_mut()) {
            Some(events) if !events.is_empty() => {
                out.extend(events.drain(..).map(|event| PlayerEvent { entity, event }));
            }
            _ => {}
        }
    }

    fn started(&mut self, clip: usize) {
        if let Some(events) = self.extras.as_mut().and_then(|x| x.events.as_mut()) {
            events.push(AnimationEvent::Started { clip });
            self.events_pending = true;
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
}
