//! The one error type of the crate.

/// What can be wrong with skinning input. Every check happens before any vertex is written.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SkinningError {
    /// A vertex is influenced (with a non-zero weight) by a joint the skin does not have.
    #[error("vertex {vertex} uses joint {joint}, but the skin has only {joint_count} joints")]
    JointOutOfRange {
        /// Vertex index in the primitive.
        vertex: usize,
        /// The offending JOINTS_n value.
        joint: u16,
        /// Number of joints of the skin (or of the joint matrix slice).
        joint_count: usize,
    },
    /// A stream has the wrong number of elements.
    #[error("{stream} has {len} elements, expected {expected}")]
    LengthMismatch {
        /// Which stream (`"normals"`, `"WEIGHTS_1"`, `"joint matrices"`, …).
        stream: &'static str,
        /// Its length.
        len: usize,
        /// The length it must have.
        expected: usize,
    },
    /// JOINTS_n and WEIGHTS_n come in pairs (glTF 2.0 §3.7.3.3); the counts differ.
    #[error("{joints} JOINTS_n sets but {weights} WEIGHTS_n sets")]
    SetCountMismatch {
        /// Number of JOINTS_n sets.
        joints: usize,
        /// Number of WEIGHTS_n sets.
        weights: usize,
    },
    /// An output stream was asked for without the input stream it is computed from.
    #[error("output {0} requested but the input has no {0}")]
    MissingInput(&'static str),
    /// The skin has more joints than 16-bit JOINTS_n indices can address.
    #[error("{0} joints: more than JOINTS_n (u16) can index")]
    TooManyJoints(usize),
    /// A joint entity of a [`SkinBinding`](sinew_scene::SkinBinding) has no
    /// [`GlobalTransform`](sinew_scene::GlobalTransform) (despawned, or transform propagation
    /// has not run).
    #[error("joint {0} of the skin has no GlobalTransform")]
    MissingJointTransform(usize),
    /// The mesh node itself has no [`GlobalTransform`](sinew_scene::GlobalTransform).
    #[error("the mesh node has no GlobalTransform")]
    MissingNodeTransform,
    /// A GPU back end cannot take the primitive (too large for its indices or limits).
    #[error("GPU back end: {0}")]
    Gpu(String),
}
