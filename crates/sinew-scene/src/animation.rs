//! Animation clips as plain data (glTF 2.0 §3.11 "Animations").
//!
//! A clip is decoded once by the loader and shared by every instance through `Arc`. Its layout
//! is chosen for the sampling loop: each channel's keyframe values are one contiguous `f32`
//! array, and keyframe times live in [`AnimationClip::times`], one array per distinct glTF input
//! accessor, so that channels sharing an input share its decoded times. Sampling itself lives
//! in `sinew-animation`.

/// How values between keyframes are computed (glTF `animation.sampler.interpolation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Interpolation {
    /// `STEP`: the value of the last keyframe at or before `t`.
    Step,
    /// `LINEAR`: linear interpolation; rotations use spherical linear interpolation.
    Linear,
    /// `CUBICSPLINE`: the cubic Hermite spline of glTF 2.0 Appendix C, with an in-tangent, a
    /// value and an out-tangent per keyframe.
    CubicSpline,
}

impl Interpolation {
    /// The glTF spelling (`"STEP"`, `"LINEAR"`, `"CUBICSPLINE"`).
    pub fn as_gltf_str(self) -> &'static str {
        match self {
            Self::Step => "STEP",
            Self::Linear => "LINEAR",
            Self::CubicSpline => "CUBICSPLINE",
        }
    }
}

/// The node property a channel animates (glTF `animation.channel.target.path`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TargetPath {
    /// `translation`: 3 floats per value.
    Translation,
    /// `rotation`: a quaternion, 4 floats (x, y, z, w) per value.
    Rotation,
    /// `scale`: 3 floats per value.
    Scale,
    /// `weights`: one float per morph target of the node's mesh.
    Weights,
}

impl TargetPath {
    /// The glTF spelling (`"translation"`, `"rotation"`, `"scale"`, `"weights"`).
    pub fn as_gltf_str(self) -> &'static str {
        match self {
            Self::Translation => "translation",
            Self::Rotation => "rotation",
            Self::Scale => "scale",
            Self::Weights => "weights",
        }
    }
}

/// One animated property of one node, with its keyframes.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// The glTF node index the channel targets (`channel.target.node`).
    pub target_node: usize,
    /// The animated property.
    pub path: TargetPath,
    /// The sampler's interpolation.
    pub interpolation: Interpolation,
    /// Index into [`AnimationClip::times`] of this channel's keyframe times.
    pub times: usize,
    /// Keyframe values, flattened, `components` floats per element.
    ///
    /// For `STEP` and `LINEAR` there is one element per keyframe. For `CUBICSPLINE` there are
    /// three per keyframe, in glTF order: in-tangent, value, out-tangent (for `weights`: all
    /// in-tangents of the key, then all values, then all out-tangents, which is the same
    /// layout with `components` = target count). Rotation values are normalized at load.
    pub values: Vec<f32>,
    /// Floats per element: 3 (translation, scale), 4 (rotation) or the morph target count.
    pub components: usize,
}

/// A rotation keyframe value as sinew stores it: divided by its length (glTF 2.0 §3.11:
/// rotation outputs are unit quaternions). A zero quaternion is left as it is, and one already
/// of unit length to within float rounding (|length − 1| ≤ 1e-6) is kept bit for bit. The one
/// rule of the loader and of clips built in code (`sinew-animation`'s `RuntimeClip`).
/// CUBICSPLINE tangents are not keyframe values and are never normalized.
pub fn normalize_rotation_key(q: [f32; 4]) -> [f32; 4] {
    let len = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if len == 0.0 || (len - 1.0).abs() <= 1e-6 {
        return q;
    }
    q.map(|c| c / len)
}

impl Channel {
    /// Elements stored per keyframe: 3 for `CUBICSPLINE`, else 1.
    pub fn elements_per_key(&self) -> usize {
        match self.interpolation {
            Interpolation::CubicSpline => 3,
            _ => 1,
        }
    }
}

/// An animation: a set of channels played together (glTF `animations[i]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnimationClip {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// Length in seconds: the latest keyframe time over all channels.
    pub duration: f32,
    /// Keyframe times in seconds, one strictly increasing array per distinct glTF input
    /// accessor; channels refer to them by index.
    pub times: Vec<Vec<f32>>,
    /// The channels, in glTF order.
    pub channels: Vec<Channel>,
    /// Named moments of the clip, sorted by time (see [`AnimationClip::add_marker`]); the
    /// loader reads them from `animations[i].extras.markers`.
    pub markers: Vec<Marker>,
}

/// A named moment in a clip: a player reports it each time its play head crosses `time`.
///
/// glTF has no markers; sinew reads them from the animation's `extras`, a list of objects
/// with a `time` in seconds and a `name`:
/// `"extras": {"markers": [{"time": 0.25, "name": "footstep_left"}]}`.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// Seconds from the start of the clip.
    pub time: f32,
    /// What the marker means to the application.
    pub name: String,
}

impl AnimationClip {
    /// The keyframe times of `channel`.
    pub fn channel_times(&self, channel: &Channel) -> &[f32] {
        &self.times[channel.times]
    }

    /// Adds a marker at `time` seconds named `name`, keeping [`Self::markers`] sorted by time
    /// (markers at equal times keep the order they were added in). A non-finite `time` is
    /// ignored: it could never be crossed.
    ///
    /// ```
    /// use sinew_scene::AnimationClip;
    /// let mut clip = AnimationClip::default();
    /// clip.add_marker(0.5, "step_right");
    /// clip.add_marker(0.25, "step_left");
    /// assert_eq!(clip.markers[0].name, "step_left");
    /// ```
    pub fn add_marker(&mut self, time: f32, name: impl Into<String>) {
        if !time.is_finite() {
            return;
        }
        let at = self.markers.partition_point(|m| m.time <= time);
        self.markers.insert(
            at,
            Marker {
                time,
                name: name.into(),
            },
        );
    }
}
