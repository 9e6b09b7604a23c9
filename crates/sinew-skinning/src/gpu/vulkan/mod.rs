//! GPU skinning on raw Vulkan through ash 0.38 (feature `vulkan`).
//!
//! The compute shader is [`SKINNING_WGSL`](super::SKINNING_WGSL), parsed by naga once per
//! process and translated to SPIR-V once per output layout shape, with the shader's
//! `override` constants substituted (one pipeline each, cached by the skinner; [`spirv`] is
//! the default one); there is no second shader and no external compiler. Memory comes from
//! gpu-allocator (sub-allocated blocks, not one `vkAllocateMemory` per buffer).
//!
//! # Embedding
//! [`VulkanSkinner::new`] takes the engine's `ash::Instance`, `ash::Device`, physical device,
//! queue family index and queue (a family with compute support; the queue is used for uploads,
//! read-backs and [`VulkanSkinner::skin`]). The output of each batch,
//! [`VulkanBatch::output_buffer`], has usage `VERTEX_BUFFER | STORAGE_BUFFER | TRANSFER_SRC`
//! and the layout [`OutputLayout`].
//!
//! Two ways to run a frame:
//! * [`VulkanSkinner::record`] records into the engine's command buffer (a pipeline bind
//!   where the layout shape changes, one dispatch per batch). Before drawing the output, the
//!   engine needs a barrier from the compute shader's writes to the vertex input's reads:
//!   `srcStage = COMPUTE_SHADER, srcAccess = SHADER_WRITE → dstStage = VERTEX_INPUT,
//!   dstAccess = VERTEX_ATTRIBUTE_READ` — [`VulkanSkinner::record_vertex_barrier`] records
//!   exactly that. The per-frame inputs ([`VulkanSkinner::write_pose`], or
//!   [`VulkanSkinner::begin_pose`] and [`VulkanBatch::pose_memory`] written in place) live in host-visible
//!   memory written directly, [`FRAMES_IN_FLIGHT`] copies per batch used in turn, so the
//!   engine may have up to that many frames on the GPU (and must wait for older ones before
//!   writing a new frame's poses, as for its own per-frame buffers).
//! * [`VulkanSkinner::submit`] records and submits on the skinner's queue without waiting
//!   (command buffers and fences of its own, one per frame in flight);
//!   [`VulkanSkinner::skin`] also waits.
//! * [`GpuSkinningSystem`](super::GpuSkinningSystem) drives all of it from a `hecs::World`:
//!   its `record` (on `GpuSkinningSystem<VulkanSkinner>`) records into the engine's command
//!   buffer, its `submit` uses the skinner's own.
//!
//! [`VulkanSkinner::standalone`] creates its own instance and device for tools, tests and
//! benchmarks. All errors are `Err`s: a lost device is [`GpuError::DeviceLost`].
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | [`VulkanSkinner`], the SPIR-V, the [`GpuSkinningBackend`] implementation |
//! | `setup.rs` | making a skinner ([`VulkanSkinner::new`], [`VulkanSkinner::standalone`]) and its pipeline |
//! | `memory.rs` | buffers with sub-allocated memory |
//! | `batch.rs` | [`VulkanMesh`], [`VulkanBatch`], the per-frame pose writes |
//! | `submit.rs` | recording, submitting, waiting, reading back, the barriers |

mod batch;
mod memory;
mod setup;
mod submit;

use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use ash::vk;
use glam::Mat4;
use gpu_allocator::vulkan::Allocator;

use super::{
    GpuError, GpuSkinnedMesh, GpuSkinningBackend, OutputLayout, PackedMesh, PoseMemory, ReadBack,
    Result, ShaderLayout,
};
pub use batch::{VulkanBatch, VulkanMesh};
use memory::GpuBuffer;

/// The component [`GpuSkinningSystem`](super::GpuSkinningSystem) writes with this back end.
pub type VulkanSkinnedMesh = GpuSkinnedMesh<vk::Buffer>;

/// An engine's buffer handed to [`VulkanSkinner::create_batch_with`] for a batch's output.
#[derive(Clone, Copy, Debug)]
pub struct VulkanEngineBuffer {
    buffer: vk::Buffer,
    size: u64,
    copy_src: bool,
}

impl VulkanEngineBuffer {
    /// Wraps the engine's `buffer` of `size` bytes; `copy_src` says whether it was created
    /// with `TRANSFER_SRC` (needed only by [`VulkanSkinner::read_back`]).
    ///
    /// # Safety
    /// `buffer` must be a buffer of the skinner's device, created with `STORAGE_BUFFER` usage
    /// (and `VERTEX_BUFFER` to draw from it), at least `size` bytes, bound to memory, and
    /// outlive every batch made with it and the GPU work that uses them.
    pub unsafe fn new(buffer: vk::Buffer, size: u64, copy_src: bool) -> Self {
        Self {
            buffer,
            size,
            copy_src,
        }
    }
}

/// A batch's output: a buffer of the skinner's, or the engine's.
enum Output {
    Own(GpuBuffer),
    Engine(VulkanEngineBuffer),
}

impl Output {
    fn buffer(&self) -> vk::Buffer {
        match self {
            Self::Own(b) => b.buffer,
            Self::Engine(e) => e.buffer,
        }
    }
}

/// How long [`VulkanSkinner`] waits for its own submissions before reporting an error.
const FENCE_TIMEOUT_NS: u64 = 120_000_000_000;

/// Copies of each batch's per-frame inputs, and of the skinner's own command buffer: frames
/// that may be on the GPU while the CPU writes the next one.
pub const FRAMES_IN_FLIGHT: usize = 3;

/// The SPIR-V of [`SKINNING_WGSL`](super::SKINNING_WGSL) with its pipeline-overridable
/// constants at their defaults (the layout of `OutputFormat::default()` for a primitive with
/// every stream), translated by naga on first use (bounds checks: out-of-range indices are
/// clamped, so a bad input can never read or write outside a buffer). The skinner itself
/// translates one module per output layout shape (see the [`gpu`](super) module docs).
///
/// # Errors
/// [`GpuError::Backend`] if naga rejects the shader (a build defect, reported not panicked).
pub fn spirv() -> Result<&'static [u32]> {
    static SPIRV: OnceLock<std::result::Result<Vec<u32>, String>> = OnceLock::new();
    SPIRV
        .get_or_init(|| translate(&[]))
        .as_deref()
        .map_err(|e| GpuError::Backend(format!("WGSL → SPIR-V translation failed: {e}")))
}

/// The SPIR-V of the shader specialized for `layout`: naga substitutes the `override`
/// constants (`process_overrides`, what wgpu does for its own back ends) before writing
/// SPIR-V, so the driver compiles constant strides and widths.
///
/// # Errors
/// As [`spirv`].
pub(crate) fn specialized_spirv(layout: ShaderLayout) -> Result<Vec<u32>> {
    translate(&layout.constants())
        .map_err(|e| GpuError::Backend(format!("WGSL → SPIR-V translation failed: {e}")))
}

/// Parses and validates the WGSL once per process, then substitutes `constants` and writes
/// SPIR-V.
fn translate(constants: &[(&str, f64)]) -> std::result::Result<Vec<u32>, String> {
    static MODULE: OnceLock<std::result::Result<(naga::Module, naga::valid::ModuleInfo), String>> =
        OnceLock::new();
    let (module, info) = MODULE
        .get_or_init(|| {
            let module = naga::front::wgsl::parse_str(super::SKINNING_WGSL)
                .map_err(|e| e.emit_to_string(super::SKINNING_WGSL))?;
            let info = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .map_err(|e| format!("{e:?}"))?;
            Ok((module, info))
        })
        .as_ref()
        .map_err(Clone::clone)?;
    let constants: naga::back::PipelineConstants = constants
        .iter()
        .map(|&(name, value)| (name.to_owned(), value))
        .collect();
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        module,
        info,
        Some((naga::ShaderStage::Compute, "main")),
        &constants,
    )
    .map_err(|e| e.to_string())?;
    let restrict = naga::proc::BoundsCheckPolicy::Restrict;
    let options = naga::back::spv::Options {
        lang_version: (1, 0),
        flags: naga::back::spv::WriterFlags::empty(),
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: restrict,
            buffer: restrict,
            ..Default::default()
        },
        ..Default::default()
    };
    let pipeline = naga::back::spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: "main".into(),
    };
    naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline)).map_err(|e| e.to_string())
}

fn vk_err(what: &str, r: vk::Result) -> GpuError {
    match r {
        vk::Result::ERROR_DEVICE_LOST => GpuError::DeviceLost(format!("{what}: {r}")),
        vk::Result::ERROR_INITIALIZATION_FAILED | vk::Result::ERROR_INCOMPATIBLE_DRIVER => {
            GpuError::NoAdapter(format!("{what}: {r}"))
        }
        vk::Result::ERROR_FEATURE_NOT_PRESENT | vk::Result::ERROR_EXTENSION_NOT_PRESENT => {
            GpuError::MissingFeature(format!("{what}: {r}"))
        }
        _ => GpuError::Backend(format!("{what}: {r}")),
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// What every resource needs to free itself: the device, the allocator and, for a
/// standalone skinner, the instance it owns.
struct Shared {
    /// Kept loaded for as long as an owned instance exists.
    _entry: Option<ash::Entry>,
    instance: ash::Instance,
    device: ash::Device,
    owns_device: bool,
    allocator: Mutex<ManuallyDrop<Allocator>>,
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: the allocator is dropped exactly once, here, before the device it uses;
        // every allocation has been freed by the resources (each holds an `Arc<Shared>`).
        unsafe { ManuallyDrop::drop(&mut *lock(&self.allocator)) };
        if self.owns_device {
            // SAFETY: a standalone skinner created this device and instance; no resource of
            // theirs is left (this is the last `Arc<Shared>`), and they are destroyed once.
            unsafe {
                let _ = self.device.device_wait_idle();
                self.device.destroy_device(None);
                self.instance.destroy_instance(None);
            }
        }
    }
}

/// A command buffer and fence of [`VulkanSkinner::submit`], and the submission it holds.
struct FrameSlot {
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    serial: u64,
}

/// Compute skinning on a Vulkan device (see the [module documentation](self)).
pub struct VulkanSkinner {
    shared: Arc<Shared>,
    queue: vk::Queue,
    set_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// One compute pipeline per [`ShaderLayout`] in use (the shader's override values),
    /// created by the first batch that needs it; an engine uses a handful, so a short list.
    pipelines: Vec<(ShaderLayout, vk::Pipeline)>,
    command_pool: vk::CommandPool,
    /// For uploads and read-backs, which wait.
    command_buffer: vk::CommandBuffer,
    fence: vk::Fence,
    /// For `submit`, which does not: one per frame in flight.
    frames: Vec<FrameSlot>,
    /// The serial of the next `submit` (from 1).
    next_serial: u64,
    max_binding: u64,
    device_name: String,
    physical_device: vk::PhysicalDevice,
    /// Set once a call saw `VK_ERROR_DEVICE_LOST` (sticky: every later call reports it).
    lost: Option<GpuError>,
}

impl Drop for VulkanSkinner {
    fn drop(&mut self) {
        let d = &self.shared.device;
        // SAFETY: every object was created on this device by `build`; waiting on the fence
        // makes sure our own last submission is done before they are destroyed (once).
        unsafe {
            let _ = d.wait_for_fences(&[self.fence], true, FENCE_TIMEOUT_NS);
            d.destroy_fence(self.fence, None);
            for f in &self.frames {
                let _ = d.wait_for_fences(&[f.fence], true, FENCE_TIMEOUT_NS);
                d.destroy_fence(f.fence, None);
            }
            d.destroy_command_pool(self.command_pool, None);
            for &(_, pipeline) in &self.pipelines {
                d.destroy_pipeline(pipeline, None);
            }
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

impl VulkanSkinner {
    /// How many compute pipelines the skinner has made: one per distinct output layout
    /// shape (strides and widths) of its batches.
    #[doc(hidden)]
    pub fn pipeline_count(&self) -> usize {
        self.pipelines.len()
    }

    /// The physical device's name, e.g. `"llvmpipe (LLVM 15.0.6, 256 bits)"`.
    pub fn device_name(&self) -> &str {
        &self.device_name
    }

    /// The device the skinner runs on (the engine's, or its own when standalone), for
    /// creating buffers to hand back through [`VulkanEngineBuffer`].
    pub fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    /// The instance of [`device`](Self::device).
    pub fn instance(&self) -> &ash::Instance {
        &self.shared.instance
    }

    /// The physical device of [`device`](Self::device).
    pub fn physical_device(&self) -> vk::PhysicalDevice {
        self.physical_device
    }
}

impl GpuSkinningBackend for VulkanSkinner {
    type Mesh = VulkanMesh;
    type Batch = VulkanBatch;
    type Buffer = vk::Buffer;
    type EngineBuffer = VulkanEngineBuffer;

    fn describe(&self) -> String {
        format!("vulkan ({})", self.device_name())
    }

    fn packed(mesh: &VulkanMesh) -> &PackedMesh {
        mesh.packed()
    }

    fn upload_mesh(&mut self, packed: &PackedMesh) -> Result<VulkanMesh> {
        VulkanSkinner::upload_mesh(self, packed)
    }

    fn create_batch_with(
        &mut self,
        mesh: &VulkanMesh,
        layout: OutputLayout,
        output: Option<VulkanEngineBuffer>,
    ) -> Result<VulkanBatch> {
        VulkanSkinner::create_batch_with(self, mesh, layout, output)
    }

    fn output_buffer(batch: &VulkanBatch) -> vk::Buffer {
        batch.output_buffer()
    }

    fn max_binding_size(&self) -> u64 {
        self.max_binding
    }

    fn begin_pose(&mut self, batch: &mut VulkanBatch, instances: u32) -> Result<()> {
        VulkanSkinner::begin_pose(self, batch, instances)
    }

    fn pose_memory(batch: &mut VulkanBatch) -> Result<PoseMemory<'_>> {
        batch.pose_memory()
    }

    fn finish_pose(&mut self, batch: &mut VulkanBatch) {
        VulkanSkinner::finish_pose(self, batch)
    }

    fn write_pose(
        &mut self,
        batch: &mut VulkanBatch,
        joint_matrices: &[Mat4],
        morph_weights: &[f32],
    ) -> Result<()> {
        VulkanSkinner::write_pose(self, batch, joint_matrices, morph_weights)
    }

    fn submit(&mut self, batches: &[&VulkanBatch]) -> Result<()> {
        VulkanSkinner::submit(self, batches)
    }

    fn wait(&mut self) -> Result<()> {
        VulkanSkinner::wait(self)
    }

    fn read_back(&mut self, batch: &VulkanBatch) -> Result<ReadBack> {
        VulkanSkinner::read_back(self, batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shader's defaults are the default layout shape, and another shape is a different
    /// translation (naga substituted the values rather than ignoring them).
    #[test]
    fn each_layout_shape_is_its_own_translation() {
        let default = ShaderLayout {
            strides: [12; 3],
            components: [4; 3],
        };
        let packed = ShaderLayout {
            strides: [3, 3, 0],
            components: [3, 3, 0],
        };
        assert_eq!(specialized_spirv(default).unwrap(), spirv().unwrap());
        assert_ne!(specialized_spirv(packed).unwrap(), spirv().unwrap());
    }
}
