//! Transform propagation for sinew: every glTF node's global matrix, fast enough for crowds.
//!
//! Every frame, after animation has written the local [`Transform`]s, each node's global
//! matrix is the product of the local matrices from its root down (glTF 2.0 §3.5.3
//! "Transformations"): `global = parent global · local`, with `local = T · R · S`, or a glTF
//! `matrix` ([`LocalMatrix`]) used exactly. Skinning, cameras, lights and the renderer read
//! the result, [`GlobalTransform`].
//!
//! Three layers:
//!
//! * [`job`]: the ECS-free core, [`LocalToGlobalJob`] / [`local_to_global`], over plain slices
//!   (parents before children, locals in, globals out, with a `validate` step), like
//!   ozz-animation's `LocalToModelJob`.
//! * [`TransformPropagation`]: the `hecs` system. It caches the parent-before-child order,
//!   notices hierarchy changes without a scan of its own, and propagates independent
//!   hierarchies in parallel with rayon, bit-identical to one thread.
//! * [`hierarchy`]: [`set_parent`], [`remove_parent`], [`despawn_recursive`], which keep
//!   [`Parent`] and [`Children`] consistent and refuse cycles.
//!
//! Nothing recurses: 100,000-deep chains and wide fan-outs are fine.
//!
//! ```
//! use sinew_transform::{TransformPropagation, set_parent};
//! use sinew_scene::{GlobalTransform, LocalMatrix, Transform};
//! use glam::{Mat4, Quat, Vec3};
//!
//! let mut world = hecs::World::new();
//! let hips = world.spawn((Transform::from_translation(Vec3::new(0.0, 1.0, 0.0)),));
//! let spine = world.spawn((Transform {
//!     rotation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
//!     ..Transform::from_translation(Vec3::new(0.0, 0.5, 0.0))
//! },));
//! let head = world.spawn((Transform::IDENTITY, LocalMatrix(Mat4::from_translation(Vec3::X))));
//! set_parent(&mut world, spine, hips)?;
//! set_parent(&mut world, head, spine)?;
//!
//! let mut propagation = TransformPropagation::new();
//! propagation.run(&mut world)?; // after animation, before skinning
//!
//! // head: (0,1,0) + (0,0.5,0) + rotate_z(90°)·(1,0,0) = (0, 2.5, 0)
//! let head_global = world.get::<&GlobalTransform>(head)?.0;
//! assert!(head_global.translation().abs_diff_eq(Vec3::new(0.0, 2.5, 0.0), 1e-6));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`Transform`]: sinew_scene::Transform
//! [`LocalMatrix`]: sinew_scene::LocalMatrix
//! [`GlobalTransform`]: sinew_scene::GlobalTransform
//! [`Parent`]: sinew_scene::Parent
//! [`Children`]: sinew_scene::Children
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod hierarchy;
pub mod job;
mod propagation;
mod simd;

pub use hierarchy::{despawn_recursive, remove_parent, set_parent, HierarchyError};
pub use job::{
    local_to_global, validate_parents, JobError, Local, LocalToGlobalJob, ToLocalMatrix, NO_PARENT,
};
pub use propagation::{Prefetch, TransformError, TransformPropagation};
