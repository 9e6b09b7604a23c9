//! Linear blend skinning and morph targets for sinew (glTF 2.0 §3.7.2.2 "Morph Targets",
//! §3.7.3 "Skins").
//!
//! The CPU back end lives here; GPU compute back ends are behind the `wgpu` and `vulkan`
//! features. Layers, from the bottom:
//!
//! * [`compute_joint_matrices`]: `jointMatrix[j] = inverse(meshGlobal) · jointGlobal[j] ·
//!   inverseBindMatrix[j]` over plain slices, so skinned vertices come out in the mesh node's
//!   space and the engine draws them with that node's [`GlobalTransform`](sinew_scene::GlobalTransform).
//! * [`Influences`]: a primitive's JOINTS_n/WEIGHTS_n sets repacked once (weights renormalized,
//!   joint indices validated, each block of 64 vertices ordered by influence count so that the
//!   loop blends only the influences a vertex has), and [`MorphBlocks`] (which blocks each
//!   morph target moves), shared through `Arc` by every instance ([`PreparedMesh`],
//!   [`SkinningCache`]).
//! * [`SkinningJob`]: explicit input and output slices, [`SkinningJob::validate`] then
//!   [`SkinningJob::run`] (or [`SkinningJob::run_parallel`]): morph targets first, then linear
//!   blend skinning, written straight into the caller's slices (for example an engine's mapped
//!   vertex buffer). On x86-64 CPUs with AVX2+FMA (detected at run time through the `pulp`
//!   crate, in safe Rust) a hand-vectorized loop: four influences blended with eight 256-bit
//!   fused multiply-adds, normals and tangents renormalized afterwards, eight at a time, in a
//!   second pass over each block; elsewhere a portable loop. No allocation per frame; rayon splits large meshes into chunks with
//!   bit-identical results. [`SkinningJob::run_all`] skins a crowd of one mesh four
//!   instances at a time, each vertex read once for the four, with the same bits. [`reference`](mod@reference) is the plain scalar version everything is checked
//!   (and benchmarked) against.
//! * [`SkinningSystem`]: the `hecs` system that runs all of it for every mesh node (nodes
//!   sharing a mesh four at a time, where that pays) and writes
//!   [`SkinnedMesh`] and [`SkinnedBounds`] components, or ([`SkinningSystem::run_into`], with
//!   [`StridedSkinningJob`]) the engine's own vertex memory in its format.
//! * `gpu::GpuSkinningSystem` (features `wgpu`, `vulkan`): the same on the GPU, batched per
//!   mesh, recorded into the engine's command encoder or buffer; see the `gpu` module.
//!
//! ```
//! use sinew_skinning::{compute_joint_matrices, Influences, SkinningJob};
//! use glam::{Mat4, Vec3};
//!
//! // Two vertices, the first bound to joint 0, the second half/half to joints 0 and 1.
//! let influences = Influences::new(
//!     &[vec![[0, 0, 0, 0], [0, 1, 0, 0]]],
//!     &[vec![[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]]],
//!     2,
//! )?;
//! // Joint 1 moved up by 2; the mesh node and the bind pose are at the origin.
//! let globals = [Mat4::IDENTITY, Mat4::from_translation(Vec3::Y * 2.0)];
//! let mut joints = [Mat4::IDENTITY; 2];
//! compute_joint_matrices(Mat4::IDENTITY, &globals, &[Mat4::IDENTITY; 2], &mut joints)?;
//!
//! let positions = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
//! let mut out = [[0.0; 3]; 2];
//! let mut job = SkinningJob::new(&positions, &mut out).skin(&joints, &influences);
//! job.validate()?;
//! job.run()?;
//! assert_eq!(out, [[1.0, 0.0, 0.0], [2.0, 1.0, 0.0]]);
//! # Ok::<(), sinew_skinning::SkinningError>(())
//! ```
#![cfg_attr(not(feature = "vulkan"), forbid(unsafe_code))]
#![cfg_attr(feature = "vulkan", deny(unsafe_code))]
#![warn(missing_docs)]

#[cfg(target_arch = "x86_64")]
mod avx2;
mod block;
mod bounds;
mod error;
#[cfg(any(feature = "wgpu", feature = "vulkan"))]
pub mod gpu;
mod influences;
mod job;
mod joints;
mod kernel;
mod morph;
mod prefetch;
pub mod reference;
mod strided;
mod system;
#[cfg(test)]
mod tests;

pub use bounds::{JointBounds, SkinnedBounds};
pub use error::SkinningError;
pub use influences::{Influence4, InfluenceEncoding, InfluenceOptions, Influences};
pub use job::{MorphInput, SkinningJob, DEFAULT_CHUNK_VERTICES, INSTANCES_AT_ONCE};
pub use joints::compute_joint_matrices;
pub use kernel::selected_target;
pub use morph::MorphBlocks;
pub use strided::{StridedOutput, StridedSkinningJob, StridedStream};
pub use system::{
    joint_matrices_in_view, joint_matrices_in_world, PreparedMesh, PreparedPrimitive, SkinTarget,
    SkinnedMesh, SkinnedVertices, SkinningCache, SkinningReport, SkinningSystem,
};
