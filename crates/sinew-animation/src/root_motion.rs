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

use glam::{Mat3, Mat3A, Mat4, Quat, Vec3, Vec3A, Vec4};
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

/// A rotation about the instance's Y axis, kept as the two non-zero components `(y, w)` of its
/// unit quaternion `(0, y, 0, w)`. The twist of a rotation `q` about Y (the rotation about Y
/// by [`yaw_of`]`(q)`) is one, found without trigonometry: the swing–twist decomposition's
/// normalized `(0, q.y, 0, q.w)` part of `q`. The products of two such rotations (which
/// commute) and of one with a general rotation need a fraction of a general quaternion
/// product.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Twist {
    y: f32,
    w: f32,
}

impl Twist {
    const IDENTITY: Self = Self { y: 0.0, w: 1.0 };

    /// `(0, y, 0, w)` normalized; the identity where both are zero (a rotation whose twist
    /// about Y is undefined, a half turn about a horizontal axis).
    #[inline]
    fn normalized(y: f32, w: f32) -> Self {
        let squared = y * y + w * w;
        if squared > 0.0 {
            let inverse = 1.0 / squared.sqrt();
            Self {
                y: y * inverse,
                w: w * inverse,
            }
        } else {
            Self::IDENTITY
        }
    }

    /// `self · other⁻¹`: the Hamilton product of `(0, a, 0, p)` and `(0, −b, 0, q)` is
    /// `(0, aq − pb, 0, pq + ab)`.
    #[inline]
    fn after_inverse_of(self, other: Self) -> Self {
        Self {
            y: self.y * other.w - self.w * other.y,
            w: self.w * other.w + self.y * other.y,
        }
    }

    #[inline]
    fn quat(self) -> Quat {
        Quat::from_xyzw(0.0, self.y, 0.0, self.w)
    }

    /// The angle, in `(−π, π]`.
    fn angle(self) -> f32 {
        yaw_of(self.quat())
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

/// What a clip's root movement is measured between: a sample's local translation and its
/// twist about the instance's Y axis (the identity without yaw extraction). Each sample's
/// twist is worked out once, when it is the frame's, and kept for when it is the previous.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RootSample {
    translation: Vec3,
    pub(crate) twist: Twist,
}

/// One clip's root movement over a frame (see [`RootMotionShared::clip_delta`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct ClipDelta {
    /// Instance-space translation, in the extracted axes only.
    pub(crate) translation: Vec3,
    /// The turn about Y between the two samples, without the loop wraps.
    turn: Twist,
    /// The turn of the loop wraps in between, radians.
    loop_turns: f32,
}

impl ClipDelta {
    /// The whole turn as an angle about Y, radians (for weighting).
    pub(crate) fn yaw(&self) -> f32 {
        self.turn.angle() + self.loop_turns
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
    extracted: Mat3A,
    /// `P · L`: a local offset's extracted part in the instance's space.
    to_instance: Mat3A,
    /// With `(x, y, z, w)` the parent's rotation, the rows whose dot products with a local
    /// rotation `q` are the `y` and `w` components of the instance-space `parent · q`
    /// (the Hamilton product's), all its twist about Y needs.
    twist_rows: [Vec4; 2],
    /// The instance's Y axis in the parent's space, `parent⁻¹ · Y`: a turn about the
    /// instance's Y is, in the parent's space, the same turn about this axis.
    up_in_parent: Vec3A,
    /// The rest pose's twist about Y in the instance's space.
    rest_twist: Twist,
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
    #[inline]
    pub(crate) fn set_delta_of(&mut self, delta: ClipDelta) {
        let turn = if delta.loop_turns == 0.0 {
            delta.turn.quat()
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

    /// `translation` is in the extracted axes only already (see [`ClipDelta`]).
    #[inline]
    fn set_delta_rotation(&mut self, translation: Vec3, rotation: Quat) {
        // One sign for the same rotation, so that deltas compare equal whichever way they
        // were computed.
        let rotation = if rotation.w < 0.0 {
            -rotation
        } else {
            rotation
        };
        self.delta = RootMotion {
            translation,
            rotation: if self.settings.yaw {
                rotation
            } else {
                Quat::IDENTITY
            },
        };
    }

    /// The frame of one clip at full weight, alone, whose sample is the pose's root `pose`:
    /// its movement from `prev` (which becomes this frame's sample) is the delta, with `wraps`
    /// loop wraps in between; then the extracted parts are taken out of `pose`.
    #[inline]
    pub(crate) fn extract_alone(
        &mut self,
        clip: usize,
        prev: &mut Option<RootSample>,
        wraps: f32,
        pose: &mut Transform,
    ) {
        let now = self.root_sample(pose);
        let before = prev.replace(now).unwrap_or(now);
        self.set_delta_of(self.clip_delta(clip, before, now, wraps));
        self.remove_from(pose, Some(now.twist));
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
        let rest_twist = parent_rotation * rest.rotation;
        let [x, y, z, w] = parent_rotation.to_array();
        Ok(Self {
            extracted: Mat3A::from(linear.inverse() * projection * linear),
            to_instance: Mat3A::from(projection * linear),
            // (p q).w = pw qw − px qx − py qy − pz qz; (p q).y = pw qy + py qw + pz qx − px qz.
            twist_rows: [Vec4::new(z, w, -x, y), Vec4::new(-x, -y, -z, w)],
            up_in_parent: parent_rotation.conjugate() * Vec3A::Y,
            rest_twist: Twist::normalized(rest_twist.y, rest_twist.w),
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

    /// A local root transform's [`RootSample`].
    #[inline]
    pub(crate) fn root_sample(&self, local: &Transform) -> RootSample {
        RootSample {
            translation: local.translation,
            twist: if self.settings.yaw {
                self.twist_of(local.rotation)
            } else {
                Twist::IDENTITY
            },
        }
    }

    /// The twist about the instance's Y axis of the local rotation `q`, i.e. of `parent · q`.
    #[inline]
    fn twist_of(&self, q: Quat) -> Twist {
        let q = Vec4::from(q);
        Twist::normalized(q.dot(self.twist_rows[0]), q.dot(self.twist_rows[1]))
    }

    /// The root's extracted movement from `prev` to `now` in clip `clip`, with `wraps` loop
    /// wraps in between (negative backwards): instance-space translation and the turn about
    /// the instance's Y axis (identity without yaw extraction).
    #[inline]
    pub(crate) fn clip_delta(
        &self,
        clip: usize,
        prev: RootSample,
        now: RootSample,
        wraps: f32,
    ) -> ClipDelta {
        let mut local = now.translation - prev.translation;
        let mut loop_turns = 0.0;
        if wraps != 0.0 {
            // Read only in the frames that wrap: the tracks are another cache line per player.
            let track = &self.tracks[clip];
            local += wraps * (track.end.translation - track.start.translation);
            loop_turns = wraps * track.loop_yaw;
        }
        ClipDelta {
            translation: (self.to_instance * Vec3A::from(local)).into(),
            // The turn between the two twists about Y (a rotation about Y itself).
            turn: now.twist.after_inverse_of(prev.twist),
            loop_turns: if self.settings.yaw { loop_turns } else { 0.0 },
        }
    }

    /// Takes the extracted parts of the root's movement out of its local `pose`: the chosen
    /// axes of its position and its twist about Y become the rest pose's. `twist` is the
    /// pose's twist (see [`Self::root_sample`]) where the caller has it.
    #[inline]
    pub(crate) fn remove_from(&self, pose: &mut Transform, twist: Option<Twist>) {
        // In the instance's space the root moves to `M·p` with its extracted axes set to the
        // rest position's, `M·p − P·(M·p − M·r) = M·p − P·L·(p − r)`; back in the parent's
        // space that is `p − L⁻¹·P·L·(p − r)`, one matrix product.
        let offset = Vec3A::from(pose.translation - self.rest.translation);
        pose.translation -= Vec3::from(self.extracted * offset);
        if self.settings.yaw {
            // Replace the twist about Y by the rest pose's, in the instance's space: with
            // `world = parent · q`, the new world rotation is `D · world`, `D = rest_twist ·
            // twist⁻¹` a turn about Y; in the parent's space that is `parent⁻¹ · D · parent`,
            // the same turn about `up_in_parent`, `(D.y · up_in_parent, D.w)`. A product of
            // unit quaternions: no normalization needed (the pose is sampled afresh every
            // frame, so rounding does not accumulate).
            let twist = twist.unwrap_or_else(|| self.twist_of(pose.rotation));
            let turn = self.rest_twist.after_inverse_of(twist);
            let local_turn = Quat::from_vec4((self.up_in_parent * turn.y).extend(turn.w));
            pose.rotation = local_turn * pose.rotation;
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
    use std::f32::consts::FRAC_PI_2;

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
        let t = Twist::normalized(q.y, q.w).quat();
        assert!(t.abs_diff_eq(Quat::from_rotation_y(0.7), 1e-6), "{t}");
        // Two turns about Y: the product of the (y, w) pairs is the quaternions'.
        let (a, b) = (Quat::from_rotation_y(0.4), Quat::from_rotation_y(-2.9));
        let ab = Twist::normalized(a.y, a.w).after_inverse_of(Twist::normalized(b.y, b.w));
        assert!(ab.quat().abs_diff_eq(a * b.conjugate(), 1e-6), "{ab:?}");
    }

    /// A parent turned off the instance's axes (Z-up to Y-up, as the Fox's, and then some),
    /// and its root with a rest pose and a pose turned about all three axes.
    fn tilted() -> (RootMotionShared, Quat, Transform) {
        let parent = Quat::from_rotation_x(-FRAC_PI_2) * Quat::from_rotation_z(0.3);
        let settings = RootMotionSettings {
            node: 0,
            horizontal: true,
            vertical: false,
            yaw: true,
            parent_matrix: Mat4::from_rotation_translation(parent, Vec3::new(1.0, 2.0, 3.0)),
        };
        let rest = Transform {
            translation: Vec3::new(0.5, -0.25, 2.0),
            rotation: Quat::from_euler(glam::EulerRot::XYZ, 0.2, -0.5, 0.9),
            scale: Vec3::ONE,
        };
        let animations: Arc<[Arc<AnimationClip>]> = Arc::from(Vec::new());
        let shared = RootMotionShared::new(settings, &animations, std::iter::empty(), rest)
            .expect("no clips to refuse");
        let pose = Transform {
            translation: Vec3::new(4.0, 1.5, -3.0),
            rotation: Quat::from_euler(glam::EulerRot::YXZ, 2.1, 0.4, -0.7),
            scale: Vec3::ONE,
        };
        (shared, parent, pose)
    }

    #[test]
    fn the_twist_and_its_removal_under_a_tilted_parent_are_the_quaternion_products() {
        let (shared, parent, pose) = tilted();
        // The twist about the instance's Y of the local rotation is that of `parent · q`.
        let world = parent * pose.rotation;
        let twist = shared.root_sample(&pose).twist.quat();
        let want = Quat::from_rotation_y(yaw_of(world));
        assert!(twist.dot(want).abs() > 1.0 - 1e-6, "{twist} vs {want}");
        // Removed: parent⁻¹ · rest_twist · twist⁻¹ · parent · q, all as plain products.
        let rest_twist = Quat::from_rotation_y(yaw_of(parent * shared.rest.rotation));
        let want = parent.conjugate() * rest_twist * want.conjugate() * world;
        let mut removed = pose;
        shared.remove_from(&mut removed, None);
        assert!(removed.rotation.dot(want).abs() > 1.0 - 1e-6, "{removed:?}");
        // So in the instance's space the root turns about Y as the rest pose does, and its
        // swing (what is left of it without the twist) is the pose's.
        let yaw = yaw_of(parent * removed.rotation);
        assert!(
            (yaw - yaw_of(parent * shared.rest.rotation)).abs() < 1e-5,
            "{yaw}"
        );
        let swing = |q: Quat| Quat::from_rotation_y(-yaw_of(q)) * q;
        let (a, b) = (swing(parent * removed.rotation), swing(world));
        assert!(a.dot(b).abs() > 1.0 - 1e-6, "{a} vs {b}");
        // The horizontal position in the instance's space is the rest pose's; the height
        // is the pose's.
        let m = shared.settings.parent_matrix;
        let (at, rest, posed) = (
            m.transform_point3(removed.translation),
            m.transform_point3(shared.rest.translation),
            m.transform_point3(pose.translation),
        );
        assert!(
            (at.x - rest.x).abs() < 1e-5 && (at.z - rest.z).abs() < 1e-5,
            "{at}"
        );
        assert!((at.y - posed.y).abs() < 1e-5, "{at}");
        // The pose's own twist, where the caller has it, gives the same.
        let mut given = pose;
        shared.remove_from(&mut given, Some(shared.root_sample(&pose).twist));
        assert!(given.rotation.abs_diff_eq(removed.rotation, 1e-6));
    }

    #[test]
    fn a_clip_delta_under_a_tilted_parent_is_the_instance_space_movement() {
        let (shared, parent, pose) = tilted();
        let mut later = pose;
        later.translation += Vec3::new(0.3, -0.2, 0.6);
        later.rotation =
            Quat::from_axis_angle(Vec3::new(0.2, 0.9, -0.1).normalize(), 0.5) * pose.rotation;
        let (prev, now) = (shared.root_sample(&pose), shared.root_sample(&later));
        let delta = shared.clip_delta(0, prev, now, 0.0);
        let moved = shared
            .settings
            .parent_matrix
            .transform_vector3(later.translation - pose.translation);
        let want = Vec3::new(moved.x, 0.0, moved.z);
        assert!(
            delta.translation.abs_diff_eq(want, 1e-5),
            "{}",
            delta.translation
        );
        let turn = yaw_of(parent * later.rotation) - yaw_of(parent * pose.rotation);
        assert!(
            (delta.yaw() - wrap_angle(turn)).abs() < 1e-5,
            "{}",
            delta.yaw()
        );
    }
}
