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

use glam::{Mat4, Quat, Vec3};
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
/// there): built once per asset and root node, shared by every player (cached by the clips'
/// `Arc` identity while a player holds them).
type RootClips = Arc<[RuntimeClip]>;
type RootCache = Vec<(Weak<[Arc<AnimationClip>]>, usize, Weak<[RuntimeClip]>)>;
static ROOT_CACHE: Mutex<RootCache> = Mutex::new(Vec::new());

fn root_clips(
    animations: &Arc<[Arc<AnimationClip>]>,
    node: usize,
) -> Result<RootClips, AnimationError> {
    let mut cache = ROOT_CACHE.lock().unwrap_or_else(|e| e.into_inner());
    cache.retain(|(a, _, r)| a.strong_count() > 0 && r.strong_count() > 0);
    for (a, n, r) in cache.iter() {
        if let (Some(a), Some(r)) = (a.upgrade(), r.upgrade()) {
            if *n == node && Arc::ptr_eq(&a, animations) {
                return Ok(r);
            }
        }
    }
    let built: RootClips = animations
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
        .collect::<Result<Vec<_>, _>>()?
        .into();
    cache.push((Arc::downgrade(animations), node, Arc::downgrade(&built)));
    Ok(built)
}

/// What a player keeps for root motion.
#[derive(Clone, Debug)]
pub(crate) struct RootMotionState {
    pub(crate) settings: RootMotionSettings,
    parent_inverse: Mat4,
    parent_rotation: Quat,
    /// Per clip of the asset.
    clips: RootClips,
    tracks: Vec<RootTrack>,
    rest: Transform,
    /// The rest pose's position in the instance's space, and its twist about Y there.
    rest_position: Vec3,
    rest_twist: Quat,
    pub(crate) delta: RootMotion,
}

impl RootMotionState {
    /// `durations`: each clip's duration (its runtime form's).
    pub(crate) fn new(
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
        Ok(Self {
            parent_inverse: settings.parent_matrix.inverse(),
            parent_rotation,
            rest_position: settings.parent_matrix.transform_point3(rest.translation),
            rest_twist: twist_y(parent_rotation * rest.rotation),
            settings,
            clips,
            tracks,
            rest,
            delta: RootMotion::default(),
        })
    }

    pub(crate) fn cursor(&self, clip: usize) -> SamplingCursor {
        self.clips[clip].cursor()
    }

    /// The root's local transform in clip `clip` at `time`.
    pub(crate) fn sample(&self, clip: usize, cursor: &mut SamplingCursor, time: f32) -> Transform {
        sample_root(&self.clips[clip], cursor, self.rest, time)
    }

    /// The root's extracted movement from `prev` to `now` in clip `clip`, with `wraps` loop
    /// wraps in between (negative backwards): instance-space translation and yaw angle.
    pub(crate) fn clip_delta(
        &self,
        clip: usize,
        prev: Transform,
        now: Transform,
        wraps: f32,
    ) -> (Vec3, f32) {
        let track = &self.tracks[clip];
        let local = now.translation - prev.translation
            + wraps * (track.end.translation - track.start.translation);
        let translation = self.settings.parent_matrix.transform_vector3(local);
        if !self.settings.yaw {
            return (translation, 0.0);
        }
        // The turn between the two twists about Y: one angle from their quotient.
        let twist = |q: Quat| twist_y(self.parent_rotation * q);
        let turn = twist(now.rotation) * twist(prev.rotation).conjugate();
        let turn = yaw_of(turn) + wraps * track.loop_yaw;
        (translation, turn)
    }

    /// Keeps the extracted parts of a blended (translation, yaw) delta and stores it.
    pub(crate) fn set_delta(&mut self, translation: Vec3, turn: f32) {
        let s = &self.settings;
        let keep = Vec3::new(
            if s.horizontal { 1.0 } else { 0.0 },
            if s.vertical { 1.0 } else { 0.0 },
            if s.horizontal { 1.0 } else { 0.0 },
        );
        self.delta = RootMotion {
            translation: translation * keep,
            rotation: if s.yaw {
                Quat::from_rotation_y(turn)
            } else {
                Quat::IDENTITY
            },
        };
    }

    /// Takes the extracted parts out of the root's pose: they are set to the rest pose's.
    pub(crate) fn remove_from(&self, pose: &mut Transform) {
        let s = &self.settings;
        let m = s.parent_matrix;
        let mut at = m.transform_point3(pose.translation);
        let rest = self.rest_position;
        if s.horizontal {
            at.x = rest.x;
            at.z = rest.z;
        }
        if s.vertical {
            at.y = rest.y;
        }
        pose.translation = self.parent_inverse.transform_point3(at);
        if s.yaw {
            // Replace the twist about Y by the rest pose's: rest_twist · twist⁻¹ · q.
            let world = self.parent_rotation * pose.rotation;
            let fix = self.rest_twist * twist_y(world).conjugate();
            pose.rotation = (self.parent_rotation.conjugate() * fix * world).normalize();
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
