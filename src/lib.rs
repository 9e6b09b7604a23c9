//! # sinew
//!
//! A runtime that plays glTF 2.0 skeletal animation, morph targets and skinning inside game
//! engines built on [`hecs`]. This umbrella crate re-exports the member crates, in data-flow
//! order, and a [`prelude`].
//!
//! | module | crate | job | start at |
//! |---|---|---|---|
//! | [`scene`] | `sinew-scene` | components and `Arc`-shared assets | [`scene::components`], [`scene::Mesh`], [`scene::AnimationClip`] |
//! | [`gltf`] | `sinew-gltf` | validated glTF 2.0 loading and spawning | [`gltf::GltfAsset`], [`gltf::LoadOptions`], [`gltf::Error`] |
//! | [`animation`] | `sinew-animation` | clip sampling, playback, blending | [`animation::AnimationPlayer`], [`animation::animate`], [`animation::RuntimeClip`] |
//! | [`transform`] | `sinew-transform` | transform propagation and hierarchy helpers | [`transform::TransformPropagation`], [`transform::LocalToGlobalJob`], [`transform::set_parent`] |
//! | [`skinning`] | `sinew-skinning` | morph targets and skinning (CPU; GPU with features `wgpu`, `vulkan`) | [`skinning::SkinningSystem`], [`skinning::SkinningJob`], `skinning::gpu` (features `wgpu`, `vulkan`) |
//!
//! [`Runtime`] runs the per-frame systems (animate → propagate → skin) in that order; the
//! example on it is the whole of what an engine needs to play a character. Each step runs on
//! the current [`rayon`] pool (re-exported here, so `sinew::rayon::ThreadPoolBuilder` builds
//! one and `ThreadPool::install` runs the frame inside it without a dependency of your own).
//! Every error type is in the [`prelude`] (the loader's as `GltfError`).
//!
//! Cargo features: `gltf` (hand over a document parsed by the [`gltf`](https://docs.rs/gltf)
//! crate: `GltfAsset::from_gltf`), `wgpu` and `vulkan` (GPU skinning back ends), `render`
//! (`sinew::render`: the `sinew-render` preview renderer on wgpu, which draws CPU-skinned
//! meshes and the GPU skinning system's output in place).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod runtime;
pub use runtime::{FrameReport, Runtime, RuntimeError};

#[doc(inline)]
pub use sinew_animation as animation;
#[doc(inline)]
pub use sinew_gltf as gltf;
#[cfg(feature = "render")]
#[doc(inline)]
pub use sinew_render as render;
#[doc(inline)]
pub use sinew_scene as scene;
#[doc(inline)]
pub use sinew_skinning as skinning;
#[doc(inline)]
pub use sinew_transform as transform;

pub use rayon;

pub use sinew_scene::glam;
pub use sinew_scene::hecs;

/// The types most programs need, in one `use sinew::prelude::*;`.
pub mod prelude {
    pub use crate::{FrameReport, Runtime, RuntimeError};
    pub use sinew_animation::AnimationError;
    pub use sinew_gltf::{Error as GltfError, GltfAsset, LoadOptions};
    pub use sinew_scene::{
        Affine3x4, AnimationClip, Camera, Children, GlobalTransform, GltfNode, Light, LocalMatrix,
        MeshBinding, MorphWeights, Name, Parent, SceneInstance, SkinBinding, Transform,
    };
    pub use sinew_skinning::SkinningError;
    pub use sinew_skinning::{SkinnedMesh, SkinnedVertices, SkinningSystem};
    pub use sinew_transform::{despawn_recursive, remove_parent, set_parent, TransformPropagation};
    pub use sinew_transform::{HierarchyError, TransformError};

    pub use sinew_animation::{
        animate, AdditiveReference, AnimationEvent, AnimationPlayer, LoopMode, PlayerEvent,
        PlayingClip, RuntimeClip,
    };
}
