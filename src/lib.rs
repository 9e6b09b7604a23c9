//! # sinew
//!
//! A runtime that plays glTF 2.0 skeletal animation, morph targets and skinning inside game
//! engines built on [`hecs`]. This umbrella crate re-exports the member crates, in data-flow
//! order, and a [`prelude`].
//!
//! | module | crate | job |
//! |---|---|---|
//! | [`scene`] | `sinew-scene` | components and `Arc`-shared assets |
//! | [`gltf`] | `sinew-gltf` | validated glTF 2.0 loading and spawning |
//! | [`animation`] | `sinew-animation` | clip sampling, playback, blending |
//! | [`transform`] | `sinew-transform` | transform propagation and hierarchy helpers |
//! | [`skinning`] | `sinew-skinning` | morph targets and skinning (CPU; GPU with features `wgpu`, `vulkan`) |
//!
//! [`Runtime`] runs the per-frame systems (animate → propagate → skin) in that order; the
//! example on it is the whole of what an engine needs to play a character.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod runtime;
pub use runtime::{Runtime, RuntimeError};

pub use sinew_animation as animation;
pub use sinew_gltf as gltf;
pub use sinew_scene as scene;
pub use sinew_skinning as skinning;
pub use sinew_transform as transform;

pub use sinew_scene::glam;
pub use sinew_scene::hecs;

/// The types most programs need, in one `use sinew::prelude::*;`.
pub mod prelude {
    pub use crate::{Runtime, RuntimeError};
    pub use sinew_gltf::{GltfAsset, LoadOptions};
    pub use sinew_scene::{
        Affine3x4, AnimationClip, Camera, Children, GlobalTransform, GltfNode, Light, LocalMatrix,
        MeshBinding, MorphWeights, Name, Parent, SceneInstance, SkinBinding, Transform,
    };
    pub use sinew_skinning::{SkinnedMesh, SkinnedVertices, SkinningSystem};
    pub use sinew_transform::{despawn_recursive, remove_parent, set_parent, TransformPropagation};

    pub use sinew_animation::{
        animate, AdditiveReference, AnimationPlayer, LoopMode, PlayingClip, RuntimeClip,
    };
}
