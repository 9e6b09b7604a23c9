//! sinew's shared data model.
//!
//! Two kinds of types live here, used by every other sinew crate:
//!
//! * **Components** ([`components`]) that sinew puts on `hecs` entities: one entity per
//!   glTF node, with its [`Name`], local [`Transform`] (or exact [`LocalMatrix`]),
//!   [`GlobalTransform`] (an [`Affine3x4`]), hierarchy ([`Parent`], [`Children`]), the glTF node index
//!   ([`GltfNode`]), [`MorphWeights`], and bindings to meshes ([`MeshBinding`]), skins
//!   ([`SkinBinding`]), cameras ([`Camera`]) and lights ([`Light`]).
//! * **Assets**: immutable data decoded once from a glTF file and shared through
//!   [`std::sync::Arc`] by every instance and thread: [`Mesh`] (vertex streams and morph
//!   targets), [`Skin`], [`AnimationClip`], [`Material`], [`Texture`], [`Sampler`],
//!   [`Image`].
//!
//! Conventions (the glTF 2.0 ones, see spec §3.4 "Coordinate system and units"): right-handed,
//! +Y up, metres, radians; matrices are column-major `glam::Mat4` applied to column vectors
//! (global transforms are [`Affine3x4`]: the three rows above a `Mat4`'s `(0, 0, 0, 1)`);
//! quaternions are `glam::Quat` in (x, y, z, w) order.
//!
//! ```
//! use sinew_scene::{Transform, GlobalTransform};
//! use glam::{Quat, Vec3};
//!
//! let local = Transform {
//!     translation: Vec3::new(1.0, 2.0, 3.0),
//!     rotation: Quat::from_rotation_y(std::f32::consts::FRAC_PI_2),
//!     scale: Vec3::splat(2.0),
//! };
//! // M = T · R · S (glTF 2.0 §3.5.3 "Transformations").
//! let global = GlobalTransform::from_mat4(local.compute_matrix());
//! assert!(global.0.transform_point3(Vec3::X).abs_diff_eq(Vec3::new(1.0, 2.0, 1.0), 1e-6));
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod affine;
pub mod animation;
pub mod camera;
pub mod components;
pub mod light;
pub mod material;
pub mod mesh;
pub mod skin;

pub use affine::Affine3x4;
pub use animation::{
    normalize_rotation_key, AnimationClip, Channel, Interpolation, Marker, TargetPath,
};
pub use camera::{Camera, Projection};
pub use components::{
    Children, GlobalTransform, GltfNode, LocalMatrix, MeshBinding, MorphWeights, Name, Parent,
    SceneInstance, SkinBinding, Transform,
};
pub use light::{Light, LightKind};
pub use material::{
    AlphaMode, Image, ImageSource, Material, NormalTextureRef, OcclusionTextureRef, Sampler,
    SpecularGlossiness, Texture, TextureRef, TextureTransform,
};
pub use mesh::{Mesh, MorphTarget, Primitive, PrimitiveMode};
pub use skin::Skin;

pub use glam;
pub use hecs;
