//! GPU compute skinning: the parts shared by the wgpu (`wgpu_backend`) and Vulkan
//! (`vulkan`) back ends.
//!
//! Both back ends run one WGSL compute shader ([`SKINNING_WGSL`]; the Vulkan back end gets
//! SPIR-V from it through naga) that does exactly what the CPU back end does:
//!
//! 1. morph targets: `base + Σ_k w_k · Δ_k` for POSITION, NORMAL and TANGENT (glTF 2.0
//!    §3.7.2.2 "Morph Targets");
//! 2. linear blend skinning with every JOINTS_n/WEIGHTS_n set: `p' = Σ_i w_i · J[joint_i] · p`
//!    (§3.7.3 "Skins"), with each vertex's weights (all sets together) renormalized to sum 1 —
//!    done once, on the CPU, by [`PackedMesh::from_primitive`]; a vertex whose weights sum to 0
//!    is bound fully to its first JOINTS_0 joint;
//! 3. normals and tangents by the upper 3×3 of the blended matrix, then renormalized; the
//!    tangent's `w` (handedness) is kept.
//!
//! The joint matrices are the caller's, one per skin joint and instance, computed on the CPU as
//! `inverse(global of the mesh node) × jointGlobal[j] × inverse_bind_matrices[j]` (see
//! [`compute_joint_matrices`](crate::compute_joint_matrices)), so the output is in the mesh
//! node's space.
//!
//! # Data flow
//! * once per primitive: [`PackedMesh`] (static streams) is uploaded and shared by all its
//!   instances;
//! * per frame: only the joint matrices and morph weights of *all* instances travel, in one
//!   upload each, and all instances are skinned by one dispatch;
//! * the output stays on the GPU in a buffer usable as a vertex buffer, laid out as the
//!   batch's [`OutputLayout`] says; read-back ([`ReadBack`]) is for tests and tools.
//!
//! # Two levels
//! * [`GpuSkinningSystem`]: the ECS system an engine drops in. Each frame it finds every
//!   skinned or morphed mesh node of a `hecs::World`, keeps the instances of each mesh in one
//!   batch per primitive (growing and shrinking as entities come and go), computes all joint
//!   matrices in parallel, uploads them, and records the dispatches into the engine's command
//!   encoder / command buffer or submits them itself; every mesh node gets a
//!   [`GpuSkinnedMesh`] saying where its vertices are.
//! * The back ends' own calls (`upload_mesh`, `create_batch`, `write_pose`, `encode` /
//!   `record`, `skin`), for engines that gather poses themselves.
//!
//! # Choosing a back end
//! Start-up asks for the GPU back end it wants: `wgpu_backend::WgpuSkinner::new` /
//! `standalone`, `vulkan::VulkanSkinner::new` / `standalone`, or [`skin_once`] with a
//! [`GpuBackend`]. Every failure is an `Err` the caller can answer by using the CPU back end:
//! [`GpuError::NoAdapter`] (no GPU or no Vulkan loader), [`GpuError::MissingFeature`] (a
//! limit the shader needs, or sinew built without the cargo feature), [`GpuError::DeviceLost`]
//! (also returned by any later call once the device is lost; never a panic).
//!
//! # Output layout
//! The engine chooses it, per system or per batch, with an [`OutputFormat`]: which streams
//! (position always, normal and tangent when the primitive has them), `Float32x3` or
//! `Float32x4`, interleaved or separate streams. The batch's [`OutputLayout`] gives the exact
//! bytes (stream `s` of instance `i`, vertex `v` starts at byte
//! `base_offset + i · instance_stride + s.offset + v · s.stride`), so the output can be exactly
//! the engine's vertex format, and UVs and colours stay in the engine's static buffers. The
//! engine may also hand in its own buffer (and a base offset in it) for a batch's output. How the
//! layout reaches the shader: the one WGSL source declares each stream's stride and
//! component count as pipeline-overridable constants (`override`), and each back end creates
//! one compute pipeline per distinct set of values among its batches (wgpu through
//! `PipelineCompilationOptions::constants`, Vulkan by having naga substitute them before
//! writing that pipeline's SPIR-V), on the batch's creation, cached for the skinner's
//! lifetime. These values depend only on the [`OutputFormat`] and on which streams a
//! primitive has, so an engine uses a handful of pipelines. What varies with the mesh or the
//! batch (the base offset, the instance stride, each stream's offset) stays in the batch's
//! uniform block; a frame binds a pipeline only where it changes from one batch to the next.
//!
//! # Drawing the output in place
//! The skinned streams never need to leave the GPU: the engine's draw reads the batch's
//! output buffer itself (usage `VERTEX | STORAGE | COPY_SRC` for wgpu, `VERTEX_BUFFER |
//! STORAGE_BUFFER | TRANSFER_SRC` for Vulkan). What it needs is in
//! [`GpuSkinningSystem::batches`] (per batch: the buffer, its [`OutputLayout`], and the mesh
//! node of each instance in batch order) or in each node's [`GpuSkinnedMesh`] (per primitive:
//! the buffer and that instance's own layout).
//!
//! **Vertex layout.** Every stream is `f32`s, [`VertexFormat::Float32x3`] (12 bytes) or
//! [`VertexFormat::Float32x4`] (16 bytes; `w` is 1 for positions, 0 for normals, the
//! handedness ±1 for tangents), in the order position, normal, tangent (those written):
//!
//! | [`OutputFormat`] | vertex `v` of a stream at (from the instance's first byte) | `array_stride` | `instance_stride` |
//! |---|---|---|---|
//! | default: `Float32x4`, [`Arrangement::Interleaved`], position + normal + tangent | position `48·v`, normal `48·v + 16`, tangent `48·v + 32` | 48 | `48 · vertex_count` |
//! | `Float32x3`, interleaved, position + normal | position `24·v`, normal `24·v + 12` | 24 | `24 · vertex_count` |
//! | `Float32x4`, [`Arrangement::Separate`], position + normal | position `16·v`, normal `16·vertex_count + 16·v` | 16 | `32 · vertex_count` |
//!
//! (a stream the primitive lacks is left out, and the later ones move up). Read the numbers
//! from the layout rather than this table: stream `s` of instance `i`, vertex `v` starts at
//! byte `base_offset + i · instance_stride + s.offset + v · s.stride`, with `s` one of
//! [`OutputLayout::position`], [`normal`](OutputLayout::normal),
//! [`tangent`](OutputLayout::tangent). The vertices are in the mesh node's space: the draw
//! applies the node's `GlobalTransform` (and its inverse transpose to normals and tangents).
//! UVs, colours and indices are not deformed: they come from the engine's own static buffers,
//! made from the primitive as for any mesh.
//!
//! **One draw per instance, as a vertex buffer.** For instance `i`, bind the buffer at byte
//! `base_offset + i · instance_stride + s.offset` with `array_stride = s.stride` and an
//! attribute of format `s.format` at offset 0 (an interleaved record can be bound once, its
//! streams as attributes at their `offset`s); or bind it once at `base_offset + s.offset` and
//! pass a base vertex of `i · instance_stride / s.stride` (always whole for interleaved
//! outputs). `examples/gpu_skinning_wgpu.rs` draws this way.
//!
//! **One draw per batch, as a storage buffer.** Bind the buffer read-only in the vertex
//! shader (`var<storage, read> skinned: array<f32>`), draw the primitive's indices once with
//! `instance_count = nodes.len()`, and let the instance index select the vertices: the
//! position of `(instance_index, vertex_index)` is the float at word
//! `(base_offset + instance_index · instance_stride + position.offset + vertex_index ·
//! position.stride) / 4` (every term is a multiple of 4); the instance's node matrix comes from
//! a per-batch buffer in the same order (`nodes[instance_index]`). `examples/gpu_skin_and_draw.rs`
//! and `sinew-render` draw this way.
//!
//! **Ordering between the compute pass and the draw.**
//! * wgpu: record `GpuSkinningSystem::encode` into the same command encoder before the
//!   render pass that draws (or submit the skinning on the same queue earlier, as
//!   [`GpuSkinningSystem::run`] does). wgpu's resource tracking puts the barrier between the
//!   compute shader's storage writes and the vertex input's (or vertex shader's) reads; the
//!   poses of [`GpuSkinningSystem::prepare`] are written into `Queue::write_buffer_with`
//!   staging memory and land before the next submission's commands.
//! * Vulkan: after `record` into the engine's command buffer, a memory barrier
//!   `srcStage = COMPUTE_SHADER, srcAccess = SHADER_WRITE → dstStage = VERTEX_INPUT,
//!   dstAccess = VERTEX_ATTRIBUTE_READ` before the render pass (`record_vertex_barrier`
//!   records exactly that, a global memory barrier; a buffer memory barrier on the output's
//!   range is equivalent). An engine reading the output as a storage buffer in its vertex
//!   shader needs `dstStage = VERTEX_SHADER, dstAccess = SHADER_READ` instead (or both).
//!   The same command buffer, or a later submission on the same queue, keeps the order; a
//!   draw on another queue also needs a semaphore.

use glam::Mat4;
use sinew_scene::Primitive;

mod layout;
mod system;
pub(crate) mod upload;
#[cfg(feature = "vulkan")]
#[allow(unsafe_code)]
pub mod vulkan;
#[cfg(feature = "wgpu")]
pub mod wgpu_backend;

pub(crate) use layout::ShaderLayout;
pub use layout::{
    Arrangement, OutputFormat, OutputLayout, ReadBack, StreamPlacement, VertexFormat,
};
pub use system::{
    BatchInfo, GpuBatchSlot, GpuSkinnedMesh, GpuSkinningBackend, GpuSkinningStep,
    GpuSkinningSystem, OutputRequest, PrepareTimes,
};
pub use upload::{write_joint_matrix, PoseBytes, PoseMemory, JOINT_MATRIX_BYTES};

/// The `ash` crate the Vulkan back end is built with (engines use it to match versions).
#[cfg(feature = "vulkan")]
pub use ash;
/// The `wgpu` crate the wgpu back end is built with (engines use it to match versions).
#[cfg(feature = "wgpu")]
pub use wgpu;

/// The compute shader both back ends run (WGSL; entry point `main`, workgroup size
/// [`WORKGROUP_SIZE`], bind group 0 as described in [`PackedMesh`]).
pub const SKINNING_WGSL: &str = include_str!("../../shaders/skinning.wgsl");

/// Invocations per workgroup of [`SKINNING_WGSL`] (one invocation per vertex and instance).
pub const WORKGROUP_SIZE: u32 = 64;

/// Most workgroups along one dispatch dimension (WebGPU's and Vulkan's guaranteed minimum).
const MAX_WORKGROUPS_PER_DIM: u32 = 65_535;

/// Why a GPU back end could not start or run. Every variant lets the caller fall back to the
/// CPU back end.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum GpuError {
    /// No GPU (adapter / physical device) with compute support was found, or the API's loader
    /// is missing.
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    /// The device was lost (driver reset, removal, hang); recreate the skinner or fall back.
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    /// The device lacks a feature or limit the shader needs.
    #[error("GPU feature missing: {0}")]
    MissingFeature(String),
    /// The input does not fit the mesh or batch (wrong counts, joint index out of range,
    /// non-finite weight, too large for the device's buffer limits).
    #[error("invalid skinning input: {0}")]
    InvalidInput(String),
    /// Any other error reported by the graphics API (out of memory, validation, …).
    #[error("GPU error: {0}")]
    Backend(String),
}

/// Shorthand for results of the GPU back ends.
pub type Result<T, E = GpuError> = std::result::Result<T, E>;

/// The uniform block of [`SKINNING_WGSL`] (binding 0), 48 bytes: the primitive's counts and
/// flags, then where the batch's output starts ([`OutputLayout::shader_offsets`], in 4-byte
/// words). Strides and component counts are pipeline constants ([`ShaderLayout`]).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Params {
    pub vertex_count: u32,
    pub instance_count: u32,
    pub joint_count: u32,
    pub target_count: u32,
    pub set_count: u32,
    pub attr_stride: u32,
    pub flags: u32,
    /// Output: base offset, instance stride, then the offsets of position, normal and
    /// tangent.
    pub output: [u32; 5],
}

/// A primitive's static streams packed for the GPU, built once per primitive on the CPU and
/// uploaded once; every instance shares it.
///
/// Bindings of [`SKINNING_WGSL`] (group 0):
///
/// | binding | contents | per frame |
/// |---|---|---|
/// | 0 | `Params` uniform (counts, flags) | no |
/// | 1 | [`base`](Self::base): per vertex [`attr_stride`](Self::attr_stride) `vec4<f32>`: position (w 1), normal (w 0)?, tangent (w ±1)? | no |
/// | 2 | [`influences`](Self::influences): per vertex, per set: `j0 \| j1 << 16`, `j2 \| j3 << 16`, 4 × f32 bits of renormalized weights | no |
/// | 3 | [`morph_deltas`](Self::morph_deltas): target `k`, vertex `v`, attribute `a` at `(k · vertex_count + v) · attr_stride + a` | no |
/// | 4 | joint matrices, `mat3x4<f32>` (48 bytes: the first three rows of each, see [`write_joint_matrix`]), instance `i` joint `j` at `i · joint_count + j` | yes |
/// | 5 | morph weights, `f32`, instance `i` target `k` at `i · target_count + k` | yes |
/// | 6 | output (`array<f32>`), see [`OutputLayout`] | written |
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PackedMesh {
    /// Vertices of the primitive.
    pub vertex_count: u32,
    /// Joints of the skin (matrices per instance); 0 for a morph-only primitive.
    pub joint_count: u32,
    /// Morph targets (weights per instance).
    pub target_count: u32,
    /// JOINTS_n/WEIGHTS_n sets used (0 = not skinned).
    pub set_count: u32,
    /// Whether NORMAL is present (and output).
    pub has_normals: bool,
    /// Whether TANGENT is present (and output).
    pub has_tangents: bool,
    /// Binding 1, see the type's documentation.
    pub base: Vec<[f32; 4]>,
    /// Binding 2, see the type's documentation.
    pub influences: Vec<u32>,
    /// Binding 3, see the type's documentation (empty without morph targets).
    pub morph_deltas: Vec<[f32; 4]>,
}

impl PackedMesh {
    /// Packs `primitive` for a skin with `joint_count` joints (pass 0 for a primitive that is
    /// only morphed, or whose node has no skin: its influence sets are then ignored).
    ///
    /// Weights of all sets are renormalized per vertex to sum 1 here, once, by the rule the
    /// CPU back end's [`Influences`](crate::Influences) uses (so both skin with the same
    /// weights): a vertex whose weights sum to 0 is bound fully to its first JOINTS_0 joint
    /// (the rule of `../shared/oracle/README.md`), and a vertex's non-zero influences fill
    /// the slots of its sets in order. Only JOINTS_n/WEIGHTS_n pairs are used (a set without
    /// its partner is ignored).
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when the primitive has no positions, a stream's length is
    /// not `vertex_count`, a weight is not finite or negative, a joint with non-zero weight is
    /// `>= joint_count`, or a count does not fit the shader's 32-bit indices.
    pub fn from_primitive(primitive: &Primitive, joint_count: usize) -> Result<Self> {
        let set_count = check_streams(primitive, joint_count)?;
        let (has_normals, has_tangents) =
            (primitive.normals.is_some(), primitive.tangents.is_some());
        let targets = &primitive.targets;
        Ok(Self {
            vertex_count: primitive.vertex_count as u32,
            joint_count: if set_count == 0 {
                0
            } else {
                joint_count as u32
            },
            target_count: targets.len() as u32,
            set_count: set_count as u32,
            has_normals,
            has_tangents,
            base: pack_base(primitive),
            influences: pack_influences(primitive, set_count, joint_count)?,
            morph_deltas: pack_morph_deltas(primitive),
        })
    }

    /// `vec4<f32>`s per vertex in [`base`](Self::base), the morph deltas and the output.
    pub fn attr_stride(&self) -> u32 {
        1 + self.has_normals as u32 + self.has_tangents as u32
    }

    pub(crate) fn params(&self, layout: &OutputLayout) -> Params {
        Params {
            vertex_count: self.vertex_count,
            instance_count: layout.instance_count,
            joint_count: self.joint_count,
            target_count: self.target_count,
            set_count: self.set_count,
            attr_stride: self.attr_stride(),
            flags: self.has_normals as u32 | (self.has_tangents as u32) << 1,
            output: layout.shader_offsets(),
        }
    }

    /// Checks a batch: `layout` must suit this mesh and an output buffer of `buffer_size`
    /// bytes, and its per-frame inputs must fit `max_binding_bytes` and 32-bit indices.
    pub(crate) fn check_batch(
        &self,
        layout: &OutputLayout,
        buffer_size: u64,
        max_binding_bytes: u64,
    ) -> Result<()> {
        let instance_count = layout.instance_count;
        if instance_count == 0 {
            return Err(GpuError::InvalidInput("instance_count is 0".into()));
        }
        if self.vertex_count as u64 * instance_count as u64 > u32::MAX as u64 {
            return Err(GpuError::InvalidInput(format!(
                "{instance_count} instances of {} vertices exceed 32-bit indexing",
                self.vertex_count
            )));
        }
        layout.validate(self, buffer_size)?;
        let joints = self.joint_count as u64 * instance_count as u64 * JOINT_MATRIX_BYTES as u64;
        let weights = self.target_count as u64 * instance_count as u64 * 4;
        for (what, bytes) in [
            ("output", buffer_size),
            ("joint matrices", joints),
            ("morph weights", weights),
        ] {
            if bytes > max_binding_bytes {
                return Err(GpuError::InvalidInput(format!(
                    "{what} of {instance_count} instances need {bytes} bytes, \
                     more than the device's storage binding limit of {max_binding_bytes}; \
                     split the instances into several batches"
                )));
            }
        }
        Ok(())
    }

    /// Checks the per-frame input of `instances` of the `capacity` instances of a batch, and
    /// returns how many instances it holds.
    pub(crate) fn check_pose(
        &self,
        capacity: u32,
        joint_matrices: usize,
        morph_weights: usize,
    ) -> Result<u32> {
        let (per, len, what) = if self.joint_count > 0 {
            (self.joint_count as usize, joint_matrices, "joint matrices")
        } else {
            (self.target_count as usize, morph_weights, "morph weights")
        };
        let instances = len.checked_div(per).unwrap_or(0);
        let want_j = self.joint_count as usize * instances;
        let want_w = self.target_count as usize * instances;
        if per == 0 || len % per != 0 || instances > capacity as usize {
            return Err(GpuError::InvalidInput(format!(
                "{len} {what}: expected a multiple of {per} for at most {capacity} instances"
            )));
        }
        if joint_matrices != want_j {
            return Err(GpuError::InvalidInput(format!(
                "{joint_matrices} joint matrices, expected {want_j} ({} joints × {instances} instances)",
                self.joint_count
            )));
        }
        if morph_weights != want_w {
            return Err(GpuError::InvalidInput(format!(
                "{morph_weights} morph weights, expected {want_w} ({} targets × {instances} instances)",
                self.target_count
            )));
        }
        Ok(instances as u32)
    }

    /// Bytes uploaded once for this primitive (bindings 1–3).
    pub fn static_bytes(&self) -> u64 {
        16 * (self.base.len() + self.morph_deltas.len()) as u64 + 4 * self.influences.len() as u64
    }
}

/// Which GPU back end to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GpuBackend {
    /// wgpu 30 (`wgpu_backend`, feature `wgpu`).
    Wgpu,
    /// Raw Vulkan through ash (`vulkan`, feature `vulkan`).
    Vulkan,
}

impl std::str::FromStr for GpuBackend {
    type Err = GpuError;

    /// `"wgpu"` or `"vulkan"` (as `sinew … --backend` spells them).
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "wgpu" => Ok(Self::Wgpu),
            "vulkan" => Ok(Self::Vulkan),
            other => Err(GpuError::InvalidInput(format!(
                "unknown GPU back end {other:?} (expected \"wgpu\" or \"vulkan\")"
            ))),
        }
    }
}

/// One primitive to skin with [`skin_once`]: `instances` instances, their joint matrices
/// (`joint_count` per instance) and morph weights (`target_count` per instance).
#[derive(Clone, Copy, Debug)]
pub struct SkinJob<'a> {
    /// The packed primitive.
    pub mesh: &'a PackedMesh,
    /// Instances to skin.
    pub instances: u32,
    /// `mesh.joint_count × instances` matrices, instance-major.
    pub joint_matrices: &'a [Mat4],
    /// `mesh.target_count × instances` weights, instance-major.
    pub morph_weights: &'a [f32],
}

/// Skins `jobs` once on a standalone device of `backend` (one submission for all of them) and
/// reads the results back: the entry point for tools such as `sinew sample --vertices
/// --backend wgpu|vulkan`. Engines keep a skinner instead (uploads happen once there).
///
/// # Errors
/// [`GpuError::MissingFeature`] when sinew was built without the back end's cargo feature,
/// [`GpuError::NoAdapter`] without a GPU (fall back to the CPU back end), and the errors of
/// the back end's methods.
///
/// ```
/// use sinew_skinning::gpu::{skin_once, GpuBackend, GpuError, PackedMesh, SkinJob};
/// use sinew_scene::Primitive;
/// use glam::{Mat4, Vec3};
///
/// let primitive = Primitive {
///     vertex_count: 1,
///     positions: vec![[1.0, 0.0, 0.0]],
///     joints: vec![vec![[0, 0, 0, 0]]],
///     weights: vec![vec![[1.0, 0.0, 0.0, 0.0]]],
///     ..Default::default()
/// };
/// let mesh = PackedMesh::from_primitive(&primitive, 1)?;
/// let joints = [Mat4::from_translation(Vec3::Y)];
/// let job = SkinJob { mesh: &mesh, instances: 1, joint_matrices: &joints, morph_weights: &[] };
/// # let backend = if cfg!(feature = "wgpu") { GpuBackend::Wgpu } else { GpuBackend::Vulkan };
/// match skin_once(backend, &[job]) {
///     Ok(out) => assert_eq!(out[0].positions[0], [1.0, 1.0, 0.0]),
///     // No GPU here: a real caller would run the CPU back end instead.
///     Err(GpuError::NoAdapter(_)) => {}
///     Err(e) => return Err(e),
/// }
/// # Ok::<(), GpuError>(())
/// ```
pub fn skin_once(backend: GpuBackend, jobs: &[SkinJob<'_>]) -> Result<Vec<ReadBack>> {
    // The two skinners have the same methods but no common trait (Vulkan's take `&mut self`),
    // so the one sequence both run is spelled once here.
    macro_rules! upload_skin_read_back {
        ($skinner:expr) => {{
            #[allow(unused_mut)]
            let mut s = $skinner;
            let mut batches = Vec::with_capacity(jobs.len());
            for job in jobs {
                let mesh = s.upload_mesh(job.mesh)?;
                let mut batch = s.create_batch(&mesh, job.instances)?;
                s.write_pose(&mut batch, job.joint_matrices, job.morph_weights)?;
                batches.push(batch);
            }
            s.skin(&batches.iter().collect::<Vec<_>>())?;
            batches.iter().map(|b| s.read_back(b)).collect()
        }};
    }
    match backend {
        #[cfg(feature = "wgpu")]
        GpuBackend::Wgpu => upload_skin_read_back!(wgpu_backend::WgpuSkinner::standalone()?),
        #[cfg(feature = "vulkan")]
        GpuBackend::Vulkan => upload_skin_read_back!(vulkan::VulkanSkinner::standalone()?),
        #[allow(unreachable_patterns)]
        other => {
            let _ = jobs;
            Err(GpuError::MissingFeature(format!(
                "sinew-skinning was built without the `{}` cargo feature",
                if other == GpuBackend::Wgpu {
                    "wgpu"
                } else {
                    "vulkan"
                }
            )))
        }
    }
}

/// Workgroup counts `(x, y)` covering `invocations` with [`WORKGROUP_SIZE`]-wide groups (the
/// grid is 2-D because one dimension is limited to 65,535 groups).
pub(crate) fn dispatch_size(invocations: u64) -> (u32, u32) {
    let groups = invocations.div_ceil(WORKGROUP_SIZE as u64).max(1);
    let x = groups.min(MAX_WORKGROUPS_PER_DIM as u64);
    let y = groups.div_ceil(x);
    (x as u32, y as u32)
}

/// Checks the streams of `primitive` against its vertex count, the joint count and the
/// shader's 32-bit indices (see [`PackedMesh::from_primitive`]); returns the number of
/// JOINTS_n/WEIGHTS_n sets to pack (0 without joints).
fn check_streams(primitive: &Primitive, joint_count: usize) -> Result<usize> {
    let invalid = |msg: String| Err(GpuError::InvalidInput(msg));
    let n = primitive.vertex_count;
    if n == 0 || primitive.positions.len() != n {
        return invalid(format!(
            "primitive has {} positions for vertex_count {n} (need at least one)",
            primitive.positions.len()
        ));
    }
    let check_len = |what: &str, len: usize| {
        if len == n {
            Ok(())
        } else {
            Err(GpuError::InvalidInput(format!(
                "{what} has {len} elements, expected {n}"
            )))
        }
    };
    if let Some(normals) = &primitive.normals {
        check_len("NORMAL", normals.len())?;
    }
    if let Some(tangents) = &primitive.tangents {
        check_len("TANGENT", tangents.len())?;
    }
    let has_normals = primitive.normals.is_some();
    let has_tangents = primitive.tangents.is_some();
    let stride = 1 + has_normals as usize + has_tangents as usize;
    let set_count = if joint_count == 0 {
        0
    } else {
        primitive.joints.len().min(primitive.weights.len())
    };
    if joint_count > u16::MAX as usize + 1 {
        return invalid(format!(
            "{joint_count} joints; at most 65536 are addressable"
        ));
    }
    for s in 0..set_count {
        check_len(&format!("JOINTS_{s}"), primitive.joints[s].len())?;
        check_len(&format!("WEIGHTS_{s}"), primitive.weights[s].len())?;
    }
    let targets = &primitive.targets;
    for (k, t) in targets.iter().enumerate() {
        for (what, len) in [
            ("POSITION", t.positions.as_ref().map(Vec::len)),
            ("NORMAL", t.normals.as_ref().map(Vec::len)),
            ("TANGENT", t.tangents.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len {
                check_len(&format!("morph target {k} {what}"), len)?;
            }
        }
    }
    // Every index the shader computes must fit u32 (and the buffers a device's limits,
    // checked by the back ends).
    let words = n as u128 * stride as u128 * (targets.len() as u128 + 1) * 4;
    if words > u32::MAX as u128 || n as u128 * set_count as u128 * 6 > u32::MAX as u128 {
        return invalid(format!(
            "primitive too large for the GPU back end ({n} vertices)"
        ));
    }
    Ok(set_count)
}

/// Binding 1: per vertex, the position (w = 1), then the normal (w = 0) and the tangent when
/// present.
fn pack_base(primitive: &Primitive) -> Vec<[f32; 4]> {
    let n = primitive.vertex_count;
    let stride = 1 + primitive.normals.is_some() as usize + primitive.tangents.is_some() as usize;
    let mut base = Vec::with_capacity(n * stride);
    for v in 0..n {
        let p = primitive.positions[v];
        base.push([p[0], p[1], p[2], 1.0]);
        if let Some(normals) = &primitive.normals {
            let q = normals[v];
            base.push([q[0], q[1], q[2], 0.0]);
        }
        if let Some(tangents) = &primitive.tangents {
            base.push(tangents[v]);
        }
    }
    base
}

/// Binding 2: per vertex and set, two words of four 16-bit joints and four weight bits, the
/// weights renormalized by the CPU back end's rule; errors on a weight that is not finite or
/// negative, or a joint with weight `>= joint_count`.
fn pack_influences(
    primitive: &Primitive,
    set_count: usize,
    joint_count: usize,
) -> Result<Vec<u32>> {
    let invalid = |msg: String| Err(GpuError::InvalidInput(msg));
    let n = primitive.vertex_count;
    let mut influences = Vec::with_capacity(n * set_count * 6);
    let (joint_sets, weight_sets) = (
        &primitive.joints[..set_count],
        &primitive.weights[..set_count],
    );
    let mut entries = Vec::with_capacity(4 * set_count);
    for v in 0..n {
        for (s, w) in weight_sets.iter().enumerate() {
            for (c, &w) in w[v].iter().enumerate() {
                if !w.is_finite() || w < 0.0 {
                    return invalid(format!("vertex {v}: WEIGHTS_{s}[{c}] = {w}"));
                }
            }
        }
        if set_count == 0 {
            continue;
        }
        // The CPU back end's rule, so both see the same weights.
        crate::influences::vertex_influences(joint_sets, weight_sets, v, joint_count, &mut entries)
            .map_err(|e| GpuError::InvalidInput(e.to_string()))?;
        // Set `s` slot `c` holds the `4s + c`-th non-zero influence; unused slots weight 0
        // (joint 0).
        for s in 0..set_count {
            let mut j = [0u32; 4];
            let mut w = [0.0f32; 4];
            for c in 0..4 {
                if let Some(&(joint, weight)) = entries.get(4 * s + c) {
                    (j[c], w[c]) = (u32::from(joint), weight);
                }
            }
            influences.push(j[0] | j[1] << 16);
            influences.push(j[2] | j[3] << 16);
            influences.extend(w.iter().map(|x| x.to_bits()));
        }
    }
    Ok(influences)
}

/// Binding 3: per target and vertex, the position delta, then the normal and tangent deltas
/// when the primitive has those streams (zeros where the target has none).
fn pack_morph_deltas(primitive: &Primitive) -> Vec<[f32; 4]> {
    let n = primitive.vertex_count;
    let (has_normals, has_tangents) = (primitive.normals.is_some(), primitive.tangents.is_some());
    let stride = 1 + has_normals as usize + has_tangents as usize;
    let targets = &primitive.targets;
    let mut morph_deltas = Vec::with_capacity(n * stride * targets.len());
    for t in targets {
        for v in 0..n {
            let d3 = |s: &Option<Vec<[f32; 3]>>| {
                s.as_ref()
                    .map_or([0.0; 4], |d| [d[v][0], d[v][1], d[v][2], 0.0])
            };
            morph_deltas.push(d3(&t.positions));
            if has_normals {
                morph_deltas.push(d3(&t.normals));
            }
            if has_tangents {
                morph_deltas.push(d3(&t.tangents));
            }
        }
    }
    morph_deltas
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_scene::MorphTarget;

    fn prim() -> Primitive {
        Primitive {
            vertex_count: 2,
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0]],
            normals: Some(vec![[0.0, 1.0, 0.0]; 2]),
            joints: vec![
                vec![[1, 2, 0, 0], [3, 0, 0, 0]],
                vec![[0, 0, 0, 0], [2, 0, 0, 0]],
            ],
            weights: vec![vec![[0.25, 0.25, 0.0, 0.0], [0.0; 4]], vec![[0.0; 4]; 2]],
            targets: vec![MorphTarget {
                positions: Some(vec![[1.0; 3]; 2]),
                ..Default::default()
            }],
            ..Default::default()
        }
    }

    #[test]
    fn weights_renormalized_and_zero_sum_bound_to_first_joint() {
        let p = PackedMesh::from_primitive(&prim(), 4).unwrap();
        assert_eq!(p.set_count, 2);
        let w = |v: usize, s: usize, c: usize| f32::from_bits(p.influences[v * 12 + s * 6 + 2 + c]);
        assert_eq!((w(0, 0, 0), w(0, 0, 1)), (0.5, 0.5));
        assert_eq!(p.influences[0], 1 | 2 << 16);
        // Vertex 1 sums to 0: all weight on its first JOINTS_0 joint (3).
        assert_eq!(w(1, 0, 0), 1.0);
        assert_eq!(p.influences[12] & 0xffff, 3);
        assert_eq!(w(1, 1, 0), 0.0);
        assert_eq!(p.attr_stride(), 2);
        assert_eq!(p.morph_deltas.len(), 4);
        assert_eq!(p.morph_deltas[1], [0.0; 4]);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(PackedMesh::from_primitive(&prim(), 3).is_err()); // joint 3 out of range
        let mut bad = prim();
        bad.weights[0][0][0] = f32::NAN;
        assert!(PackedMesh::from_primitive(&bad, 4).is_err());
        let mut bad = prim();
        bad.normals = Some(vec![[0.0; 3]]);
        assert!(PackedMesh::from_primitive(&bad, 4).is_err());
        assert!(PackedMesh::from_primitive(&Primitive::default(), 4).is_err());
        let p = PackedMesh::from_primitive(&prim(), 4).unwrap();
        assert_eq!(p.check_pose(2, 8, 2), Ok(2));
        assert_eq!(p.check_pose(3, 4, 1), Ok(1));
        assert!(p.check_pose(2, 7, 2).is_err());
        assert!(p.check_pose(2, 8, 1).is_err());
        assert!(p.check_pose(1, 8, 2).is_err());
        let layout = |n| OutputFormat::default().layout(&p, n);
        assert!(p.check_batch(&layout(0), 1 << 20, 1 << 20).is_err());
        assert!(p.check_batch(&layout(4), 1 << 20, 1 << 20).is_ok());
        assert!(p.check_batch(&layout(4), 8, 1 << 20).is_err());
        assert!(p.check_batch(&layout(1 << 20), 1 << 26, 1 << 20).is_err());
    }

    #[test]
    fn dispatch_covers_every_invocation() {
        for n in [1u64, 64, 65, 1_000_000, 64 * 65_535 + 1, 100_000_000] {
            let (x, y) = dispatch_size(n);
            assert!(x <= MAX_WORKGROUPS_PER_DIM && y <= MAX_WORKGROUPS_PER_DIM);
            assert!(x as u64 * y as u64 * 64 >= n);
            assert!((x as u64 * (y as u64 - 1)) * 64 < n);
        }
    }
}
