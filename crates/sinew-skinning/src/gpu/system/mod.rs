//! [`GpuSkinningSystem`]: GPU skinning of every mesh node of a `hecs::World`, on any back end
//! that implements [`GpuSkinningBackend`] (wgpu's `WgpuSkinner`, Vulkan's `VulkanSkinner`).

//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | the [`GpuSkinningBackend`] trait, [`GpuSkinningSystem`] and its per-frame calls |
//! | `batches.rs` | which mesh nodes go in which batch: changes found, batches resized |
//! | `poses.rs` | each frame's joint matrices and morph weights, uploaded; components written |

mod batches;
mod poses;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Mat4;
use hecs::{Entity, World};
use sinew_scene::Mesh;

use super::{GpuError, OutputFormat, OutputLayout, PackedMesh, PoseMemory, ReadBack, Result};
use crate::{JointBounds, SkinnedBounds, SkinningReport};
use batches::active_batches;

/// What [`GpuSkinningSystem`] needs of a GPU back end. Implemented by
/// `wgpu_backend::WgpuSkinner` and `vulkan::VulkanSkinner`; each method is the back end's
/// own call of the same name.
pub trait GpuSkinningBackend {
    /// A primitive's static data on the device.
    type Mesh;
    /// Instances of one primitive: per-frame inputs and the output.
    type Batch;
    /// The output buffer as the engine binds it (`wgpu::Buffer`, `vk::Buffer`).
    type Buffer: Clone + Send + Sync + 'static;
    /// An engine-owned buffer handed in for a batch's output.
    type EngineBuffer;

    /// A name for the back end and its device, e.g. `wgpu (llvmpipe …)`.
    fn describe(&self) -> String;
    /// The packed streams a mesh was uploaded from.
    fn packed(mesh: &Self::Mesh) -> &PackedMesh;
    /// Uploads a primitive's static streams once.
    fn upload_mesh(&mut self, packed: &PackedMesh) -> Result<Self::Mesh>;
    /// Creates a batch of `layout.instance_count` instances whose output is laid out as
    /// `layout`, in a buffer of its own or in `output`.
    fn create_batch_with(
        &mut self,
        mesh: &Self::Mesh,
        layout: OutputLayout,
        output: Option<Self::EngineBuffer>,
    ) -> Result<Self::Batch>;
    /// The batch's output buffer.
    fn output_buffer(batch: &Self::Batch) -> Self::Buffer;
    /// The largest buffer one binding of the shader may cover (the device's storage binding
    /// limit): larger crowds are split into several batches.
    fn max_binding_size(&self) -> u64;
    /// Starts this frame's input of the batch's first `instances` instances (the others are
    /// not skinned this frame): the next pose copy of the batch's ring, waited for if the GPU
    /// may still read it. Then [`pose_memory`](Self::pose_memory) gives the memory to write
    /// and [`finish_pose`](Self::finish_pose) hands it to the GPU.
    fn begin_pose(&mut self, batch: &mut Self::Batch, instances: u32) -> Result<()>;
    /// The memory of the pose begun by [`begin_pose`](Self::begin_pose), written in place
    /// (no copy after): every byte of it must be written before
    /// [`finish_pose`](Self::finish_pose).
    fn pose_memory(batch: &mut Self::Batch) -> Result<PoseMemory<'_>>;
    /// Hands the pose written since [`begin_pose`](Self::begin_pose) to the GPU.
    fn finish_pose(&mut self, batch: &mut Self::Batch);
    /// Uploads the joint matrices and morph weights of the batch's first
    /// `joint_matrices.len() / joint_count` instances (the others are not skinned this frame).
    fn write_pose(
        &mut self,
        batch: &mut Self::Batch,
        joint_matrices: &[Mat4],
        morph_weights: &[f32],
    ) -> Result<()>;
    /// Skins `batches` in one submission on the back end's own queue, without waiting.
    fn submit(&mut self, batches: &[&Self::Batch]) -> Result<()>;
    /// Waits until every submission has finished.
    fn wait(&mut self) -> Result<()>;
    /// Copies a batch's output back (waits). For tests and tools.
    fn read_back(&mut self, batch: &Self::Batch) -> Result<ReadBack>;
}

/// Where one primitive of one mesh node's skinned vertices are: a part of a batch's output
/// buffer.
#[derive(Clone, Debug)]
pub struct GpuBatchSlot<Buffer> {
    /// The batch's output buffer (shared by every instance of the batch).
    pub buffer: Buffer,
    /// This instance's vertices alone: `base_offset` is the byte of the buffer where they
    /// start, `instance_count` is 1, the streams are where the layout says.
    pub layout: OutputLayout,
    /// The instance's index in the batch (its vertices start at
    /// `batch base_offset + instance · instance_stride`).
    pub instance: u32,
}

/// Component written by [`GpuSkinningSystem`] on every mesh node it skins: per primitive of
/// the node's mesh (glTF order), where its skinned vertices are (`None` for a primitive the
/// GPU leaves alone: no positions, or neither skinned nor morphed). The vertices are in the
/// mesh node's space: draw them with its `GlobalTransform`.
///
/// It changes only when the system moves the instance (another instance of the same mesh was
/// despawned, or the batch grew or shrank): read it each frame, or draw whole batches through
/// [`GpuSkinningSystem::batches`].
#[derive(Clone, Debug)]
pub struct GpuSkinnedMesh<Buffer> {
    /// One entry per primitive of the mesh.
    pub primitives: Vec<Option<GpuBatchSlot<Buffer>>>,
}

/// What the engine is asked when the system needs an output buffer for a batch (see
/// [`GpuSkinningSystem::with_output_allocator`]).
#[derive(Clone, Copy, Debug)]
pub struct OutputRequest<'a> {
    /// The mesh.
    pub mesh: &'a Arc<Mesh>,
    /// Its index in the glTF document (`meshes[i]`).
    pub mesh_index: usize,
    /// The primitive's index in the mesh.
    pub primitive: usize,
    /// The layout sinew will write, from byte 0 (the engine's answer may move it by a base
    /// offset); `end()` bytes are needed.
    pub layout: OutputLayout,
}

/// One batch, for engines that draw every instance of a primitive at once.
pub struct BatchInfo<'a, Buffer> {
    /// The mesh.
    pub mesh: &'a Arc<Mesh>,
    /// The primitive's index in the mesh.
    pub primitive: usize,
    /// The output buffer.
    pub buffer: Buffer,
    /// Its layout for every instance the batch has room for.
    pub layout: OutputLayout,
    /// The mesh node of each skinned instance, in batch order: instance `i` is `nodes[i]`
    /// (only these `nodes.len()` instances are written this frame).
    pub nodes: &'a [Entity],
}

type Allocator<E> = Box<dyn FnMut(&OutputRequest<'_>) -> Option<(E, u64)> + Send>;

/// A primitive the GPU deforms; whether it is skinned and morphed is in its packed mesh's
/// joint and target counts.
struct Primitive<B: GpuSkinningBackend> {
    mesh: B::Mesh,
    /// Batch `k` holds the group's slots `k · per_batch ..`; all have room for `per_batch`
    /// instances (the device's binding limit decides how many fit one batch).
    batches: Vec<(B::Batch, OutputLayout)>,
    per_batch: u32,
}

impl<B: GpuSkinningBackend> Primitive<B> {
    /// The batch and instance of group slot `slot`.
    fn locate(&self, slot: u32) -> Option<(&B::Batch, &OutputLayout, u32)> {
        let per = self.per_batch.max(1);
        let (b, layout) = self.batches.get((slot / per) as usize)?;
        Some((b, layout, slot % per))
    }

    /// Each batch with the range of group slots it holds among `count` instances (empty
    /// ranges left out).
    fn in_use(
        &self,
        count: usize,
    ) -> impl Iterator<Item = (&(B::Batch, OutputLayout), std::ops::Range<usize>)> + '_ {
        let per = self.per_batch.max(1) as usize;
        self.batches
            .iter()
            .enumerate()
            .map(move |(k, b)| (b, (k * per).min(count)..((k + 1) * per).min(count)))
            .filter(|(_, r)| !r.is_empty())
    }
}

/// The mesh nodes that share one mesh (and joint count), and their pose buffers.
struct Group<B: GpuSkinningBackend> {
    mesh: Arc<Mesh>,
    mesh_index: usize,
    joint_count: usize,
    nodes: Vec<Entity>,
    capacity: u32,
    /// `None` for a primitive the GPU leaves alone.
    primitives: Vec<Option<Primitive<B>>>,
    /// The per-joint boxes, and this frame's box of each instance.
    joint_bounds: JointBounds,
    bounds: Vec<SkinnedBounds>,
    /// Members or batches changed: the nodes' components need writing.
    moved: bool,
}

/// Skins every skinned or morphed mesh node of a world on a GPU back end, every frame.
///
/// Run it **after transform propagation**, like the CPU [`SkinningSystem`](crate::SkinningSystem):
///
/// * Reads: [`MeshBinding`], [`SkinBinding`] (optional), [`MorphWeights`] (optional; else
///   the mesh's default `weights`), [`GlobalTransform`] of each mesh node and of every joint.
/// * Writes: [`GpuSkinnedMesh<B::Buffer>`](GpuSkinnedMesh) on each node it skins (inserted when
///   the node first appears or moves within its batch, removed when its mesh stops being
///   deformed); [`SkinnedBounds`] on the same nodes, every frame (from the mesh's
///   [`JointBounds`] and the frame's joint matrices, computed on the CPU); on the GPU, each
///   batch's output buffer.
///
/// Instances of one mesh (`Arc` identity) with one joint count share a batch per primitive:
/// one upload of all their joint matrices and morph weights and one dispatch per primitive
/// each frame, whatever the number of instances (a crowd larger than one storage binding of
/// the device holds is split into as few batches as fit). Batches grow (to the next power of two) when
/// instances are spawned and shrink when fewer than a quarter remain; a despawned instance's
/// slot is filled by the batch's last instance (whose [`GpuSkinnedMesh`] is rewritten), so
/// no other instance's vertices move. Replaced buffers are dropped only after
/// [`frames_in_flight`](Self::with_frames_in_flight) more frames, so a frame still on the GPU
/// never loses its buffers.
///
/// A frame is [`prepare`](Self::prepare) (membership, poses, upload) then either the back
/// end's recording call into the engine's own command encoder / command buffer
/// (`encode` on wgpu, `record` on Vulkan) or [`submit`](Self::submit); [`run`](Self::run)
/// does `prepare` + `submit`.
///
/// # Synchronization
/// * wgpu: submit the encoder holding the skinning pass before (or in the same submission
///   as) the render pass that reads the outputs; wgpu orders the storage writes before the
///   vertex reads. Poses are written into `Queue::write_buffer_with` staging memory, which
///   wgpu copies before the next submission's commands, so nothing waits on the GPU.
/// * Vulkan: after `record`, record `VulkanSkinner::record_vertex_barrier` (compute shader
///   write → vertex attribute read) before the draws; see the `vulkan` module for the
///   frames-in-flight rule of the pose buffers.
///
/// ```
/// # #[cfg(not(feature = "wgpu"))] fn main() {} // the example needs the `wgpu` feature
/// # #[cfg(feature = "wgpu")]
/// use sinew_skinning::gpu::{wgpu_backend::WgpuSkinner, GpuError, GpuSkinnedMesh, GpuSkinningSystem};
/// # #[cfg(feature = "wgpu")]
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let asset = sinew_gltf::GltfAsset::demo();
/// let mut world = hecs::World::new();
/// let instance = asset.spawn(&mut world)?;
/// let skinner = match WgpuSkinner::standalone() {
///     Ok(s) => s,
///     Err(GpuError::NoAdapter(_)) => return Ok(()), // no GPU: skin on the CPU instead
///     Err(e) => return Err(e.into()),
/// };
/// let mut skinning = GpuSkinningSystem::new(skinner);
/// let report = skinning.run(&mut world)?;
/// assert!(report.errors.is_empty());
/// let body = instance.entity(1).unwrap();
/// let out = world.get::<&GpuSkinnedMesh<wgpu::Buffer>>(body)?;
/// let slot = out.primitives[0].as_ref().unwrap();
/// assert_eq!(slot.layout.vertex_count as usize, asset.meshes[0].primitives[0].vertex_count);
/// # Ok(()) }
/// ```
///
/// [`MeshBinding`]: sinew_scene::MeshBinding
/// [`SkinBinding`]: sinew_scene::SkinBinding
/// [`MorphWeights`]: sinew_scene::MorphWeights
/// [`GlobalTransform`]: sinew_scene::GlobalTransform
pub struct GpuSkinningSystem<B: GpuSkinningBackend> {
    backend: B,
    format: OutputFormat,
    allocator: Option<Allocator<B::EngineBuffer>>,
    groups: Vec<Group<B>>,
    /// `(mesh address, joint count)` → group.
    by_key: HashMap<(usize, usize), usize>,
    /// Mesh node → (group, slot).
    members: HashMap<Entity, (usize, u32)>,
    /// Last frame's deformed mesh nodes in query order, to see cheaply that nothing changed.
    seen: Vec<(Entity, usize, usize)>,
    retired: Vec<(u64, B::Batch)>,
    frame: u64,
    frames_in_flight: u64,
    max_batch_instances: u32,
    write_bounds: bool,
    /// Nodes that left the system but still exist: their component is removed.
    left: Vec<Entity>,
    times: PrepareTimes,
}

/// Where one [`GpuSkinningSystem::prepare`] spent its time on the CPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PrepareTimes {
    /// Batches brought up to date, then every instance's joint matrices and morph weights,
    /// written straight into the back end's upload memory.
    pub poses: Duration,
    /// The back end's calls around those writes: the next pose copy of each batch found
    /// (Vulkan, waited for if still read by the GPU) or its staging memory taken (wgpu), and
    /// handed to the GPU after.
    pub upload: Duration,
}

impl<B: GpuSkinningBackend> GpuSkinningSystem<B> {
    /// A system on `backend`, writing [`OutputFormat::default`] into buffers of its own.
    pub fn new(backend: B) -> Self {
        Self {
            backend,
            format: OutputFormat::default(),
            allocator: None,
            groups: Vec::new(),
            by_key: HashMap::new(),
            members: HashMap::new(),
            seen: Vec::new(),
            retired: Vec::new(),
            frame: 0,
            frames_in_flight: 3,
            max_batch_instances: u32::MAX,
            write_bounds: true,
            left: Vec::new(),
            times: PrepareTimes::default(),
        }
    }

    /// Writes every batch in `format` (the engine's vertex format for skinned streams).
    /// Batches made before keep theirs until they are recreated; set it before the first
    /// frame.
    pub fn with_output_format(mut self, format: OutputFormat) -> Self {
        self.format = format;
        self
    }

    /// Asks `allocator` for each new batch's output buffer: it gets the request (mesh,
    /// primitive, layout, bytes needed) and answers with a buffer of its own and the byte
    /// offset in it where the batch starts (a multiple of 4), or `None` to let sinew allocate
    /// one. A buffer that does not fit the request makes the batch fail with an error.
    pub fn with_output_allocator(
        mut self,
        allocator: impl FnMut(&OutputRequest<'_>) -> Option<(B::EngineBuffer, u64)> + Send + 'static,
    ) -> Self {
        self.allocator = Some(Box::new(allocator));
        self
    }

    /// Keeps replaced buffers alive for this many frames (default 3): at least the number of
    /// frames the engine has in flight.
    pub fn with_frames_in_flight(mut self, frames: u64) -> Self {
        self.frames_in_flight = frames.max(1);
        self
    }

    /// Puts at most `instances` instances in one batch (default: as many as the device's
    /// storage binding limit allows, which splits large crowds already): smaller buffers for
    /// an engine that sub-allocates them.
    pub fn with_max_batch_instances(mut self, instances: u32) -> Self {
        self.max_batch_instances = instances.max(1);
        self
    }

    /// Whether to write [`SkinnedBounds`] (default `true`): about a sixth of the CPU's
    /// per-instance cost for a 24-joint character, for engines that do not cull by it.
    pub fn with_bounds(mut self, write: bool) -> Self {
        self.write_bounds = write;
        self
    }

    /// The back end.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The back end, mutably (for its recording calls and read-back).
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// Every batch with at least one instance.
    pub fn batches(&self) -> impl Iterator<Item = BatchInfo<'_, B::Buffer>> + '_ {
        self.groups.iter().flat_map(|g| {
            g.primitives
                .iter()
                .enumerate()
                .filter_map(|(p, prim)| Some((p, prim.as_ref()?)))
                .flat_map(move |(p, prim)| {
                    prim.in_use(g.nodes.len())
                        .map(move |((batch, layout), range)| BatchInfo {
                            mesh: &g.mesh,
                            primitive: p,
                            buffer: B::output_buffer(batch),
                            layout: *layout,
                            nodes: &g.nodes[range],
                        })
                })
        })
    }

    /// The back end's batches with at least one instance (for its recording calls).
    pub fn backend_batches(&self) -> Vec<&B::Batch> {
        active_batches(&self.groups)
    }

    /// Where the last [`prepare`](Self::prepare) spent its time.
    pub fn times(&self) -> PrepareTimes {
        self.times
    }

    /// Mesh nodes skinned by the last [`prepare`](Self::prepare).
    pub fn node_count(&self) -> usize {
        self.members.len()
    }

    /// Brings the batches up to date with `world` (new, despawned and changed mesh nodes),
    /// computes every instance's joint matrices and morph weights (instances in parallel),
    /// writing them straight into each batch's upload memory: everything of a frame but the
    /// dispatches.
    ///
    /// # Errors
    /// A [`GpuError`] of the back end (device lost, out of memory). Problems of single nodes
    /// are listed in the report instead: a mesh the GPU cannot take keeps its last output; a
    /// node whose joints cannot be read (a despawned joint) is skinned in its bind pose
    /// (identity joint matrices) that frame, as the upload memory holds no earlier pose.
    pub fn prepare(&mut self, world: &mut World) -> Result<SkinningReport> {
        let start = Instant::now();
        let mut report = SkinningReport::default();
        self.update_batches(world, &mut report)?;
        let begin = Instant::now();
        self.begin_upload()?;
        let begun = Instant::now();
        self.compute_poses(world, &mut report)?;
        let posed = Instant::now();
        self.finish_upload();
        self.times = PrepareTimes {
            poses: (begin - start) + (posed - begun),
            upload: (begun - begin) + posed.elapsed(),
        };
        report.deformed = self.members.len() - report.errors.len().min(self.members.len());
        Ok(report)
    }

    /// [`prepare`](Self::prepare), then [`submit`](Self::submit).
    ///
    /// # Errors
    /// As the two.
    pub fn run(&mut self, world: &mut World) -> Result<SkinningReport> {
        let report = self.prepare(world)?;
        self.submit()?;
        Ok(report)
    }

    /// Dispatches every batch in one submission on the back end's own queue, without
    /// waiting for the GPU.
    ///
    /// # Errors
    /// The back end's device errors.
    pub fn submit(&mut self) -> Result<()> {
        let batches = active_batches(&self.groups);
        if batches.is_empty() {
            return Ok(());
        }
        self.backend.submit(&batches)
    }

    /// The skinned vertices of `node`'s primitive `primitive`, copied back from the GPU
    /// (waits). For tests and tools.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when the system does not skin that node and primitive;
    /// device errors otherwise.
    pub fn read_back(&mut self, node: Entity, primitive: usize) -> Result<ReadBack> {
        let &(g, slot) = self
            .members
            .get(&node)
            .ok_or_else(|| GpuError::InvalidInput(format!("{node:?} is not skinned here")))?;
        let (batch, _, instance) = self.groups[g]
            .primitives
            .get(primitive)
            .and_then(|p| p.as_ref()?.locate(slot))
            .ok_or_else(|| {
                GpuError::InvalidInput(format!("{node:?}: primitive {primitive} is not skinned"))
            })?;
        Ok(self.backend.read_back(batch)?.instance(instance))
    }

    /// Every skinned node's vertices, per primitive, copied back from the GPU (waits; one
    /// copy per batch). For tests and tools.
    ///
    /// # Errors
    /// The back end's device errors.
    pub fn read_back_all(&mut self) -> Result<Vec<(Entity, usize, ReadBack)>> {
        let mut out = Vec::with_capacity(self.members.len());
        for group in &self.groups {
            for (p, prim) in group.primitives.iter().enumerate() {
                let Some(prim) = prim else { continue };
                for ((batch, _), slots) in prim.in_use(group.nodes.len()) {
                    let all = self.backend.read_back(batch)?;
                    for (i, &node) in group.nodes[slots].iter().enumerate() {
                        out.push((node, p, all.instance(i as u32)));
                    }
                }
            }
        }
        Ok(out)
    }
}

/// A [`GpuSkinningSystem`] of any back end as one per-frame step, so that a caller (such as
/// the `sinew` crate's `Runtime`) can hold one without naming the back end.
pub trait GpuSkinningStep: Send {
    /// [`GpuSkinningSystem::run`].
    ///
    /// # Errors
    /// As [`GpuSkinningSystem::run`].
    fn run(&mut self, world: &mut World) -> Result<SkinningReport>;

    /// The system itself, to get its concrete type back with `downcast_mut`.
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

impl<B> GpuSkinningStep for GpuSkinningSystem<B>
where
    B: GpuSkinningBackend + Send + 'static,
    B::Batch: Send,
    B::Mesh: Send,
    B::EngineBuffer: 'static,
{
    fn run(&mut self, world: &mut World) -> Result<SkinningReport> {
        GpuSkinningSystem::run(self, world)
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
