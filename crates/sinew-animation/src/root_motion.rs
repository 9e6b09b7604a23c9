//! Root motion: moving the character by its animation instead of in its animation.
//!
//! A clip such as a run cycle moves its root node forwards; played as is, the character runs
//! away from its entity and snaps back at every loop. With root motion on
//! ([`crate::AnimationPlayer::set_root_motion`]), the player takes the chosen parts of the
//! root's movement out of the pose (the root stays at its rest position in those parts, the
//! character runs in place) and reports them each frame as a [`RootMotion`] delta, for the
//! game to move the entity.
//!
//! The delta of each clip is the change of its root between the previous sample and this
//! one; when a Repeat clip wraps, its whole displacement over one loop (`root(d) − root(0)`)
//! is added per wrap, so the delta has no jump at the loop boundary, at any speed or
//! direction. PingPong and Once clips move continuously and need no correction. A seek
//! (or a change of loop mode) starts the clip's delta afresh: the jump is not motion.
//! Blended clips' deltas are weighted like their poses (their blend weight, crossfade factor
//! and mask weight at the root; the rest pose, which does not move, makes up a sum below 1).
//! Additive layers add no root motion.

use std::f32::consts::{PI, TAU};
use std::sync::{Arc, Mutex, Weak};

use glam::{Mat3, Mat4, Quat, Vec3};
use sinew_gltf::GltfAsset;
use sinew_scene::{AnimationClip, TargetPath, Transform};

use crate::{AnimationError, RuntimeClip, SamplingCursor};

/// Which parts of the root's movement are extracted, and from which node.
///
/// Directions are those of the instance's space (glTF 2.0 §3.4: +Y is up): horizontal is
/// X and Z, vertical is Y, yaw is the rotation about Y.
#[derive(Clone, Debug, PartialEq)]
pub struct RootMotionSettings {
    /// The glTF node whose movement is extracted.
    pub node: usize,
    /// Extract the movement along X and Z.
    pub horizontal: bool,
    /// Extract the movement along Y.
    pub vertical: bool,
    /// Extract the turning about Y.
    pub yaw: bool,
    /// The rest-pose world matrix of the node's parent in the instance (the identity for a
    /// scene root): converts the node's local movement into the instance's space.
    pub parent_matrix: Mat4,
}

impl RootMotionSettings {
    /// Horizontal movement and yaw of `asset`'s animated root: of the nodes some clip
    /// translates, the one nearest a scene root (the hips of a skeleton; ties: the lowest
    /// index). Errors when no clip translates any node.
    pub fn new(asset: &GltfAsset) -> Result<Self, AnimationError> {
        let depth = |mut n: usize| {
            let mut d = 0usize;
            while let Some(p) = asset.nodes[n].parent {
                n = p;
                d += 1;
                if d > asset.nodes.len() {
                    break;
                }
            }
            d
        };
        let node = asset
            .animations
            .iter()
            .flat_map(|c| c.channels.iter())
            .filter(|c| c.path == TargetPath::Translation && c.target_node < asset.nodes.len())
            .map(|c| (depth(c.target_node), c.target_node))
            .min()
            .map(|(_, n)| n)
            .ok_or(AnimationError::NoRootMotionNode)?;
        Ok(Self::for_node(asset, node))
    }

    /// Horizontal movement and yaw of node `node` of `asset`.
    pub fn for_node(asset: &GltfAsset, node: usize) -> Self {
        let mut parent_matrix = Mat4::IDENTITY;
        let mut at = asset.nodes.get(node).and_then(|n| n.parent);
        let mut steps = 0;
        while let Some(p) = at {
            let n = &asset.nodes[p];
            let local = n.matrix.unwrap_or_else(|| n.transform.compute_matrix());
            parent_matrix = local * parent_matrix;
            at = n.parent;
            steps += 1;
            if steps > asset.nodes.len() {
                break;
            }
        }
        Self {
            node,
            horizontal: true,
            vertical: false,
            yaw: true,
            parent_matrix,
        }
    }
}

/// The movement the animation made in the last frame, taken out of the pose: add it to the
/// entity's placement. In the instance's space (see [`RootMotionSettings`]).
///
/// Put it on the entity that holds the [`crate::AnimationPlayer`]; [`crate::animate`]
/// writes it every frame when the player extracts root motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootMotion {
    /// Translation this frame.
    pub translation: Vec3,
    /// Rotation this frame (about Y only).
    pub rotation: Quat,
}

impl Default for RootMotion {
    fn default() -> Self {
        Self {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        }
    }
}

/// Angle of the rotation `q` about Y (its twist about the up axis), in `(−π, π]`.
pub fn yaw_of(q: Quat) -> f32 {
    if q.y == 0.0 && q.w == 0.0 {
        return 0.0;
    }
    wrap_angle(2.0 * q.y.atan2(q.w))
}

/// `a` wrapped to `(−π, π]`.
fn wrap_angle(a: f32) -> f32 {
    // The angles here are differences of two wrapped angles, so one step usually suffices;
    // `rem_euclid` (a software `fmod`) only for anything larger.
    let r = if a > PI && a <= 3.0 * PI {
        a - TAU
    } else if a <= -PI && a > -3.0 * PI {
        a + TAU
    } else if (-PI..=PI).contains(&a) {
        a
    } else {
        (a + PI).rem_euclid(TAU) - PI
    };
    if r <= -PI {
        PI
    } else {
        r
    }
}

/// The twist of `q` about Y: the rotation about Y by [`yaw_of`]`(q)`, found without
/// trigonometry (swing–twist decomposition: the normalized `(0, y, 0, w)` part of `q`).
fn twist_y(q: Quat) -> Quat {
    let len = (q.y * q.y + q.w * q.w).sqrt();
    if len > 0.0 {
        Quat::from_xyzw(0.0, q.y / len, 0.0, q.w / len)
    } else {
        Quat::IDENTITY
    }
}

/// One clip's root at its start and end (for this player's rest pose), and the yaw between.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RootTrack {
    start: Transform,
    end: Transform,
    loop_yaw: f32,
}

/// Per clip of an asset, its root channels as a clip of their own (the root is node 0
/// there); built with the rest of [`RootMotionShared`], so once per asset, settings and rest
/// pose.
fn root_clips(
    animations: &[Arc<AnimationClip>],
    node: usize,
) -> Result<Vec<RuntimeClip>, AnimationError> {
    animations
        .iter()
        .map(|clip| {
            // Only the root's channels, and only their time arrays (sampling locates the key
            // interval in every time array of a clip).
            let mut times = Vec::new();
            let mut channels = Vec::new();
            for c in clip.channels.iter() {
                if c.target_node != node || c.path == TargetPath::Weights {
                    continue;
                }
                let Some(t) = clip.times.get(c.times) else {
                    continue; // RuntimeClip::new of the whole clip has refused this already
                };
                let index = match times.iter().position(|(i, _)| *i == c.times) {
                    Some(k) => k,
                    None => {
                        times.push((c.times, t.clone()));
                        times.len() - 1
                    }
                };
                channels.push(sinew_scene::Channel {
                    target_node: 0,
                    times: index,
                    ..c.clone()
                });
            }
            RuntimeClip::new(&AnimationClip {
                name: None,
                duration: clip.duration,
                times: times.into_iter().map(|(_, t)| t).collect(),
                channels,
                markers: Vec::new(),
            })
        })
        .collect()
}

/// What a player keeps for root motion.
/// One clip's root movement over a frame (see [`RootMotionState::clip_delta`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct ClipDelta {
    /// Instance-space translation.
    pub(crate) translation: Vec3,
    /// The turn about Y between the two samples, without the loop wraps.
    turn: Quat,
    /// The turn of the loop wraps in between, radians.
    loop_turns: f32,
}

impl ClipDelta {
    /// The whole turn as an angle about Y, radians (for weighting).
    pub(crate) fn yaw(&self) -> f32 {
        yaw_of(self.turn) + self.loop_turns
    }
}

/// A player's root-motion state: what it shares with every player of the same asset,
/// settings and rest pose, and its own delta. Shared, the part every frame reads stays in
/// cache across a crowd; a copy per player was a few more cache misses per player and frame.
#[derive(Clone, Debug)]
pub(crate) struct RootMotionState {
    shared: Arc<RootMotionShared>,
    pub(crate) delta: RootMotion,
}

impl std::ops::Deref for RootMotionState {
    type Target = RootMotionShared;

    fn deref(&self) -> &RootMotionShared {
        &self.shared
    }
}

/// What [`RootMotionState`] derives from the asset, the settings and the rest pose.
#[derive(Debug)]
pub(crate) struct RootMotionShared {
    pub(crate) settings: RootMotionSettings,
    /// `L⁻¹ · P · L`, with `L` the parent matrix's linear part and `P` the projection on the
    /// extracted axes (`diag(h, v, h)`): what [`Self::remove_from`] takes out of a local
    /// offset from the rest position.
    extracted: Mat3,
    parent_rotation: Quat,
    /// `parent_rotation⁻¹ · rest_twist`, the fixed factor of [`Self::remove_from`]'s rotation.
    rest_twist_local: Quat,
    rest: Transform,
    /// Per clip of the asset.
    clips: Vec<RuntimeClip>,
    tracks: Vec<RootTrack>,
}

type SharedKey = (Weak<[Arc<AnimationClip>]>, RootMotionSettings, Transform);
type SharedCache = Vec<(SharedKey, Weak<RootMotionShared>)>;
static SHARED_CACHE: Mutex<SharedCache> = Mutex::new(Vec::new());

impl RootMotionState {
    /// `durations`: each clip's duration (its runtime form's).
    pub(crate) fn new(
        settings: RootMotionSettings,
        animations: &Arc<[Arc<AnimationClip>]>,
        durations: impl Iterator<Item = f32>,
        rest: Transform,
    ) -> Result<Self, AnimationError> {
        let mut cache = SHARED_CACHE.lock().unwrap_or_else(|e| e.into_inner());
        cache.retain(|((a, ..), r)| a.strong_count() > 0 && r.strong_count() > 0);
        let found = cache.iter().find_map(|((a, s, t), r)| {
            let a = a.upgrade()?;
            (Arc::ptr_eq(&a, animations) && *s == settings && *t == rest)
                .then(|| r.upgrade())
                .flatten()
        });
        let shared = match found {
            Some(shared) => shared,
            None => {
                let key = (Arc::downgrade(animations), settings.clone(), rest);
                let shared = Arc::new(RootMotionShared::new(
                    settings, animations, durations, rest,
                )?);
                cache.push((key, Arc::downgrade(&shared)));
                shared
            }
        };
        Ok(Self {
            shared,
            delta: RootMotion::default(),
        })
    }

    /// Sets the delta from one clip's movement at full weight: its turn as is, without going
    /// through an angle (no trigonometry in the common case).
    pub(crate) fn set_delta_of(&mut self, delta: ClipDelta) {
        let turn = if delta.loop_turns == 0.0 {
            delta.turn
        } else {
            Quat::from_rotation_y(delta.yaw())
        };
        self.set_delta_rotation(delta.translation, turn);
    }

    /// Sets the delta from the weighted mean of several clips' movements (yaw angle in
    /// radians).
    pub(crate) fn set_delta(&mut self, translation: Vec3, turn: f32) {
        let rotation = if self.settings.yaw {
            Quat::from_rotation_y(turn)
        } else {
            Quat::IDENTITY
        };
        self.set_delta_rotation(translation, rotation);
    }

    fn set_delta_rotation(&mut self, translation: Vec3, rotation: Quat) {
        let (horizontal, vertical, yaw) = (
            self.settings.horizontal,
            self.settings.vertical,
            self.settings.yaw,
        );
        let on = |b: bool| if b { 1.0 } else { 0.0 };
        let keep = Vec3::new(on(horizontal), on(vertical), on(horizontal));
        // One sign for the same rotation, so that deltas compare equal whichever way they
        // were computed.
        let rotation = if rotation.w < 0.0 {
            -rotation
        } else {
            rotation
        };
        self.delta = RootMotion {
            translation: translation * keep,
            rotation: if yaw { rotation } else { Quat::IDENTITY },
        };
    }
}

impl RootMotionShared {
    /// `durations`: each clip's duration (its runtime form's).
    fn new(
        settings: RootMotionSettings,
        animations: &Arc<[Arc<AnimationClip>]>,
        durations: impl Iterator<Item = f32>,
        rest: Transform,
    ) -> Result<Self, AnimationError> {
        let clips = root_clips(animations, settings.node)?;
        let (_, parent_rotation, _) = settings.parent_matrix.to_scale_rotation_translation();
        let parent_rotation = parent_rotation.normalize();
        let tracks = clips
            .iter()
            .zip(durations)
            .map(|(clip, duration)| {
                let mut cursor = clip.cursor();
                let start = sample_root(clip, &mut cursor, rest, 0.0);
                let end = sample_root(clip, &mut cursor, rest, duration);
                let yaw = |q: Quat| yaw_of(parent_rotation * q);
                RootTrack {
                    start,
                    end,
                    loop_yaw: wrap_angle(yaw(end.rotation) - yaw(start.rotation)),
                }
            })
            .collect();
        let linear = Mat3::from_mat4(settings.parent_matrix);
        let on = |b: bool| if b { 1.0 } else { 0.0 };
        let projection = Mat3::from_diagonal(Vec3::new(
            on(settings.horizontal),
            on(settings.vertical),
            on(settings.horizontal),
        ));
        let rest_twist = twist_y(parent_rotation * rest.rotation);
        Ok(Self {
            extracted: linear.inverse() * projection * linear,
            parent_rotation,
            rest_twist_local: parent_rotation.conjugate() * rest_twist,
            settings,
            clips,
            tracks,
            rest,
        })
    }

    pub(crate) fn cursor(&self, clip: usize) -> SamplingCursor {
        self.clips[clip].cursor()
    }

    /// The root's local transform in clip `clip` at `time`.
    pub(crate) fn sample(&self, clip: usize, cursor: &mut SamplingCursor, time: f32) -> Transform {
        sample_root(&self.clips[clip], cursor, self.rest, time)
    }

    /// A local root transform with its twist about the instance's Y axis (identity without yaw
    /// extraction), the form [`Self::clip_delta`] takes: each sample's twist is worked out
    /// once, when it is `now`, and kept for when it is `prev`.
    pub(crate) fn with_twist(&self, local: Transform) -> (Transform, Quat) {
        let twist = if self.settings.yaw {
            twist_y(self.parent_rotation * local.rotation)
        } else {
            Quat::IDENTITY
        };
        (local, twist)
    }

    /// The root's extracted movement from `prev` to `now` (each with its twist, see
    /// [`Self::with_twist`]) in clip `clip`, with `wraps` loop wraps in between (negative
    /// backwards): instance-space translation and the turn about the instance's Y axis
    /// (identity without yaw extraction).
    pub(crate) fn clip_delta(
        &self,
        clip: usize,
        prev: (Transform, Quat),
        now: (Transform, Quat),
        wraps: f32,
    ) -> ClipDelta {
        let mut local = now.0.translation - prev.0.translation;
        let mut loop_turns = 0.0;
        if wraps != 0.0 {
            // Read only in the frames that wrap: the tracks are another cache line per player.
            let track = &self.tracks[clip];
            local += wraps * (track.end.translation - track.start.translation);
            loop_turns = wraps * track.loop_yaw;
        }
        ClipDelta {
            translation: self.settings.parent_matrix.transform_vector3(local),
            // The turn between the two twists about Y (a rotation about Y itself).
            turn: now.1 * prev.1.conjugate(),
            loop_turns: if self.settings.yaw { loop_turns } else { 0.0 },
        }
    }

    /// Takes the extracted parts of the root's movement out of its local `pose`: the chosen
    /// axes of its position and its twist about Y become the rest pose's. `twist` is the
    /// pose's twist (see [`Self::with_twist`]) where the caller has it.
    pub(crate) fn remove_from(&self, pose: &mut Transform, twist: Option<Quat>) {
        // In the instance's space the root moves to `M·p` with its extracted axes set to the
        // rest position's, `M·p − P·(M·p − M·r) = M·p − P·L·(p − r)`; back in the parent's
        // space that is `p − L⁻¹·P·L·(p − r)`, one matrix product.
        pose.translation -= self.extracted * (pose.translation - self.rest.translation);
        if self.settings.yaw {
            // Replace the twist about Y by the rest pose's, in the instance's space:
            // parent⁻¹ · rest_twist · twist⁻¹ · (parent · q). A product of unit quaternions:
            // no normalization needed (the pose is sampled afresh every frame, so rounding
            // does not accumulate).
            let world = self.parent_rotation * pose.rotation;
            let twist = twist.unwrap_or_else(|| twist_y(world));
            pose.rotation = self.rest_twist_local * twist.conjugate() * world;
        }
    }
}

fn sample_root(
    clip: &RuntimeClip,
    cursor: &mut SamplingCursor,
    rest: Transform,
    time: f32,
) -> Transform {
    let mut pose = [rest];
    if clip.node_count() == 0 {
        return rest;
    }
    clip.sample(time, cursor, &mut pose, &mut [])
        .expect("root pose sized for node 0");
    pose[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_is_the_twist_about_y() {
        let q = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.3);
        assert!((yaw_of(q) - 0.7).abs() < 1e-6);
        assert!((yaw_of(Quat::from_rotation_y(3.0)) - 3.0).abs() < 1e-6);
        assert!((yaw_of(Quat::from_rotation_y(-3.0)) + 3.0).abs() < 1e-6);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-1.5 * PI) - 0.5 * PI).abs() < 1e-6);
        assert!((wrap_angle(11.0) - (11.0 - 2.0 * TAU)).abs() < 1e-5);
        let t = twist_y(q);
        assert!(t.abs_diff_eq(Quat::from_rotation_y(0.7), 1e-6), "{t}");
    }
}
