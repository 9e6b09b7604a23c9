//! Errors of clip validation, sampling and playback.

use sinew_scene::TargetPath;

/// Why a clip cannot be prepared for sampling, or a sample or playback request is invalid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AnimationError {
    /// A channel refers to a keyframe time array that the clip does not have.
    #[error("channel {channel}: times index {times} out of range ({count} time arrays)")]
    BadTimesIndex {
        /// Channel index in the clip.
        channel: usize,
        /// The `times` index the channel names.
        times: usize,
        /// How many time arrays the clip has.
        count: usize,
    },
    /// A keyframe time array is empty, not finite or not strictly increasing.
    #[error("time array {times}: {reason}")]
    BadTimes {
        /// Index into `AnimationClip::times`.
        times: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A channel's element size does not fit its target path.
    #[error("channel {channel}: {components} components for path {path:?}")]
    BadComponents {
        /// Channel index in the clip.
        channel: usize,
        /// The path animated.
        path: TargetPath,
        /// Floats per element the channel declares.
        components: usize,
    },
    /// A channel's value count is not `keys × elements per key × components`.
    #[error("channel {channel}: {found} values, expected {expected}")]
    BadValueCount {
        /// Channel index in the clip.
        channel: usize,
        /// Floats expected.
        expected: usize,
        /// Floats found.
        found: usize,
    },
    /// A channel's keyframe values include NaN or an infinity.
    #[error("channel {channel}: value {value} is not finite")]
    NotFinite {
        /// Channel index in the clip.
        channel: usize,
        /// Index of the first bad float in the channel's values.
        value: usize,
    },
    /// Two channels animate the same property of the same node.
    #[error(
        "channel {channel}: a second channel for node {node} {path:?} (first: channel {first})"
    )]
    DuplicateChannel {
        /// Channel index in the clip.
        channel: usize,
        /// The earlier channel with the same target.
        first: usize,
        /// The target node.
        node: usize,
        /// The animated property.
        path: TargetPath,
    },
    /// A clip is too large for sinew's 32-bit indices.
    #[error("clip too large")]
    TooLarge,
    /// An output buffer is shorter than the clip needs.
    #[error("output too small: {what} has {found} elements, clip needs {needed}")]
    OutputTooSmall {
        /// Which buffer.
        what: &'static str,
        /// Elements needed.
        needed: usize,
        /// Elements given.
        found: usize,
    },
    /// A cursor was made for a different clip layout.
    #[error("cursor does not belong to this clip")]
    CursorMismatch,
    /// No clip with that index.
    #[error("no animation with index {0}")]
    NoSuchIndex(usize),
    /// No clip with that name.
    #[error("no animation named {name:?} (the asset has: {})", list_names(.available))]
    NoSuchName {
        /// The name asked for.
        name: String,
        /// The names of the asset's clips, in glTF order (unnamed ones as `animations[i]`).
        available: Vec<String>,
    },
    /// Root motion needs a node, and no clip of the asset translates any.
    #[error("no clip translates any node: no root for root motion")]
    NoRootMotionNode,
    /// No node with that name (building a mask).
    #[error("no node named {0:?}")]
    NoSuchNode(String),
}

fn list_names(names: &[String]) -> String {
    if names.is_empty() {
        return "no animations".to_owned();
    }
    names
        .iter()
        .map(|n| format!("{n:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}
