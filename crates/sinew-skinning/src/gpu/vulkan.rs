//! GPU skinning on raw Vulkan through ash 0.38 (feature `vulkan`).
//!
//! The compute shader is [`SKINNING_WGSL`](super::SKINNING_WGSL), translated to SPIR-V by naga
//! once per process ([`spirv`]); there is no second shader and no external compiler. Memory
//! comes from gpu-allocator (sub-allocated blocks, not one `vkAllocateMemory` per buffer).
//!
//! # Embedding
//! [`VulkanSkinner::new`] takes the engine's `ash::Instance`, `ash::Device`, physical device,
//! queue family index and queue (a family with compute support; the queue is used for uploads,
//! read-backs and [`VulkanSkinner::skin`]). The output of each batch,
//! [`VulkanBatch::output_buffer`], has usage `VERTEX_BUFFER | STORAGE_BUFFER | TRANSFER_SRC`
//! and the layout [`OutputLayout`].
//!
//! Two ways to run a frame:
//! * [`VulkanSkinner::record`] records into the engine's command buffer (one pipeline bind,
//!   one dispatch per batch). Before drawing the output, the engine needs a barrier from the
//!   compute shader's writes to the vertex input's reads:
//!   `srcStage = COMPUTE_SHADER, srcAccess = SHADER_WRITE → dstStage = VERTEX_INPUT,
//!   dstAccess = VERTEX_ATTRIBUTE_READ` — [`VulkanSkinner::record_vertex_barrier`] records
//!   exactly that. The per-frame inputs ([`VulkanSkinner::write_pose`]) live in host-visible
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

use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use ash::vk;
use glam::Mat4;
use gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use gpu_allocator::MemoryLocation;

use super::{
    dispatch_size, GpuError, GpuSkinnedMesh, GpuSkinningBackend, OutputFormat, OutputLayout,
    PackedMesh, ReadBack, Result,
};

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

/// The SPIR-V of [`SKINNING_WGSL`](super::SKINNING_WGSL), translated by naga on first use
/// (bounds checks: out-of-range indices are clamped, so a bad input can never read or write
/// outside a buffer).
///
/// # Errors
/// [`GpuError::Backend`] if naga rejects the shader (a build defect, reported not panicked).
pub fn spirv() -> Result<&'static [u32]> {
    static SPIRV: OnceLock<std::result::Result<Vec<u32>, String>> = OnceLock::new();
    SPIRV
        .get_or_init(|| {
            let module = naga::front::wgsl::parse_str(super::SKINNING_WGSL)
                .map_err(|e| e.emit_to_string(super::SKINNING_WGSL))?;
            let info = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .map_err(|e| format!("{e:?}"))?;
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
            naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline))
                .map_err(|e| e.to_string())
        })
        .as_deref()
        .map_err(|e| GpuError::Backend(format!("WGSL → SPIR-V translation failed: {e}")))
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

/// A buffer with its sub-allocated memory; freed on drop.
struct GpuBuffer {
    buffer: vk::Buffer,
    allocation: Option<Allocation>,
    size: u64,
    shared: Arc<Shared>,
}

impl GpuBuffer {
    fn new(
        shared: &Arc<Shared>,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Result<Self> {
        // Zero-sized buffers are invalid; an absent stream gets a dummy (one mat4).
        let size = size.max(64);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: `info` is a valid create info; the device is alive (held by `shared`).
        let buffer = unsafe { shared.device.create_buffer(&info, None) }
            .map_err(|e| vk_err("vkCreateBuffer", e))?;
        // SAFETY: `buffer` was just created on this device.
        let requirements = unsafe { shared.device.get_buffer_memory_requirements(buffer) };
        let allocation = lock(&shared.allocator).allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unused and unbound; destroyed once.
                unsafe { shared.device.destroy_buffer(buffer, None) };
                return Err(GpuError::Backend(format!(
                    "allocating {size} bytes for {name}: {e}"
                )));
            }
        };
        let me = Self {
            buffer,
            allocation: Some(allocation),
            size,
            shared: shared.clone(),
        };
        let a = me.allocation.as_ref().expect("just set");
        // SAFETY: the allocation satisfies `requirements` of this buffer (gpu-allocator) and
        // the buffer is bound once, before any use.
        unsafe {
            shared
                .device
                .bind_buffer_memory(buffer, a.memory(), a.offset())
        }
        .map_err(|e| vk_err("vkBindBufferMemory", e))?;
        Ok(me)
    }

    fn mapped_mut(&mut self) -> Result<&mut [u8]> {
        let size = self.size as usize;
        self.allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..size])
            .ok_or_else(|| GpuError::Backend("host-visible buffer is not mapped".into()))
    }

    fn mapped(&self) -> Result<&[u8]> {
        let size = self.size as usize;
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..size])
            .ok_or_else(|| GpuError::Backend("host-visible buffer is not mapped".into()))
    }
}

impl Drop for GpuBuffer {
    fn drop(&mut self) {
        if let Some(a) = self.allocation.take() {
            let _ = lock(&self.shared.allocator).free(a);
        }
        // SAFETY: the buffer belongs to this device, is destroyed once, and the API contract
        // (documented on the types) is that no pending GPU work still uses it.
        unsafe { self.shared.device.destroy_buffer(self.buffer, None) };
    }
}

/// A primitive's static data on the GPU, shared by every batch of its instances.
#[derive(Clone)]
pub struct VulkanMesh {
    inner: Arc<MeshBuffers>,
}

struct MeshBuffers {
    packed: PackedMesh,
    base: GpuBuffer,
    influences: GpuBuffer,
    morph_deltas: GpuBuffer,
}

impl VulkanMesh {
    /// The packed streams this mesh was uploaded from.
    pub fn packed(&self) -> &PackedMesh {
        &self.inner.packed
    }
}

/// `instance_count` instances of one [`VulkanMesh`]: per-frame inputs (host-visible) and the
/// skinned output (device-local). Drop it only when no submitted work uses it.
pub struct VulkanBatch {
    mesh: VulkanMesh,
    layout: OutputLayout,
    /// Instances written by the last `write_pose` (dispatched by `record` / `skin`).
    active: u32,
    // Field order = drop order: the descriptor pool goes before the buffers it points at.
    _pool: DescriptorPool,
    /// One set of per-frame inputs per frame in flight; `write_pose` moves to the next.
    poses: Vec<PoseSlot>,
    current: usize,
    /// The counts and layout, with `instance_count` the batch's capacity.
    params: super::Params,
    output: Output,
}

/// One frame's inputs of a batch, in host-visible memory, and the descriptor set that binds
/// them.
struct PoseSlot {
    set: vk::DescriptorSet,
    /// `Params` with this frame's active instance count.
    params: GpuBuffer,
    joints: GpuBuffer,
    weights: GpuBuffer,
    /// The skinner's submission that last read it (0: none).
    last_used: std::sync::atomic::AtomicU64,
}

struct DescriptorPool {
    pool: vk::DescriptorPool,
    shared: Arc<Shared>,
}

impl Drop for DescriptorPool {
    fn drop(&mut self) {
        // SAFETY: the pool belongs to this device and is destroyed once (freeing its set).
        unsafe { self.shared.device.destroy_descriptor_pool(self.pool, None) };
    }
}

impl VulkanBatch {
    /// The skinned vertices, laid out as [`output_layout`](Self::output_layout) says: a
    /// buffer of the skinner's (`VERTEX_BUFFER | STORAGE_BUFFER | TRANSFER_SRC`) or the
    /// engine's own.
    pub fn output_buffer(&self) -> vk::Buffer {
        self.output.buffer()
    }

    /// The layout of [`output_buffer`](Self::output_buffer).
    pub fn output_layout(&self) -> OutputLayout {
        self.layout
    }

    /// Instances the batch has room for.
    pub fn instance_count(&self) -> u32 {
        self.layout.instance_count
    }

    /// Instances written by the last [`VulkanSkinner::write_pose`] and dispatched by
    /// [`VulkanSkinner::record`] / [`VulkanSkinner::skin`].
    pub fn active_instances(&self) -> u32 {
        self.active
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
    pipeline: vk::Pipeline,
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
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

impl VulkanSkinner {
    /// Creates the skinning pipeline on an engine's Vulkan device.
    ///
    /// # Safety
    /// `instance`, `device`, `physical_device` and `queue` must be valid and belong together;
    /// `queue` must come from `queue_family_index`, which must support compute. The device
    /// must outlive the skinner and every mesh and batch made with it, and the engine must not
    /// use `queue` from another thread while a skinner method that submits (upload, `skin`,
    /// `read_back`) runs (Vulkan's external synchronization rule for queues).
    ///
    /// # Errors
    /// [`GpuError::MissingFeature`] if the queue family has no compute support,
    /// [`GpuError::Backend`] / [`GpuError::DeviceLost`] if an object cannot be created.
    pub unsafe fn new(
        instance: &ash::Instance,
        device: &ash::Device,
        physical_device: vk::PhysicalDevice,
        queue_family_index: u32,
        queue: vk::Queue,
    ) -> Result<Self> {
        Self::build(
            None,
            instance.clone(),
            device.clone(),
            false,
            physical_device,
            queue_family_index,
            queue,
        )
    }

    /// Creates its own Vulkan instance and device (the first discrete GPU, else integrated,
    /// virtual or CPU device with a compute queue), for tools, tests and benchmarks.
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] when the Vulkan loader is missing or no device has a compute
    /// queue; other variants when creation fails.
    pub fn standalone() -> Result<Self> {
        // SAFETY: loading the system's Vulkan loader library; ash checks its entry points.
        let entry = unsafe { ash::Entry::load() }
            .map_err(|e| GpuError::NoAdapter(format!("Vulkan loader: {e}")))?;
        let app = vk::ApplicationInfo::default()
            .application_name(c"sinew")
            .engine_name(c"sinew")
            .api_version(vk::API_VERSION_1_1);
        let info = vk::InstanceCreateInfo::default().application_info(&app);
        // SAFETY: `info` and what it points at live through the call.
        let instance = unsafe { entry.create_instance(&info, None) }
            .map_err(|e| GpuError::NoAdapter(format!("vkCreateInstance: {e}")))?;
        let destroy_instance = |instance: &ash::Instance| {
            // SAFETY: nothing was created from this instance yet (error path).
            unsafe { instance.destroy_instance(None) }
        };
        // SAFETY: the instance is valid.
        let devices = match unsafe { instance.enumerate_physical_devices() } {
            Ok(d) => d,
            Err(e) => {
                destroy_instance(&instance);
                return Err(GpuError::NoAdapter(format!(
                    "vkEnumeratePhysicalDevices: {e}"
                )));
            }
        };
        let rank = |t: vk::PhysicalDeviceType| match t {
            vk::PhysicalDeviceType::DISCRETE_GPU => 0,
            vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
            vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
            vk::PhysicalDeviceType::CPU => 3,
            _ => 4,
        };
        let mut best: Option<(u32, vk::PhysicalDevice, u32)> = None;
        for pd in devices {
            // SAFETY: `pd` was enumerated from this instance.
            let props = unsafe { instance.get_physical_device_properties(pd) };
            // SAFETY: as above.
            let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
            let Some(family) = families
                .iter()
                .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE) && f.queue_count > 0)
            else {
                continue;
            };
            let r = rank(props.device_type);
            if best.is_none_or(|(br, _, _)| r < br) {
                best = Some((r, pd, family as u32));
            }
        }
        let Some((_, physical_device, family)) = best else {
            destroy_instance(&instance);
            return Err(GpuError::NoAdapter(
                "no Vulkan device with a compute queue".into(),
            ));
        };
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let dinfo = vk::DeviceCreateInfo::default().queue_create_infos(&queues);
        // SAFETY: `physical_device` belongs to `instance`; `dinfo` lives through the call.
        let device = match unsafe { instance.create_device(physical_device, &dinfo, None) } {
            Ok(d) => d,
            Err(e) => {
                destroy_instance(&instance);
                return Err(vk_err("vkCreateDevice", e));
            }
        };
        // SAFETY: the device was created with one queue of `family`.
        let queue = unsafe { device.get_device_queue(family, 0) };
        Self::build(
            Some(entry),
            instance,
            device,
            true,
            physical_device,
            family,
            queue,
        )
    }

    fn build(
        entry: Option<ash::Entry>,
        instance: ash::Instance,
        device: ash::Device,
        owns_device: bool,
        physical_device: vk::PhysicalDevice,
        queue_family_index: u32,
        queue: vk::Queue,
    ) -> Result<Self> {
        // SAFETY: the caller guarantees (or `standalone` made sure) these handles are valid.
        let props = unsafe { instance.get_physical_device_properties(physical_device) };
        // SAFETY: as above.
        let families =
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let compute = families
            .get(queue_family_index as usize)
            .is_some_and(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE));
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                if owns_device {
                    // SAFETY: nothing was created on the owned device and instance yet.
                    unsafe {
                        device.destroy_device(None);
                        instance.destroy_instance(None);
                    }
                }
                return Err(GpuError::Backend(format!("gpu-allocator: {e}")));
            }
        };
        // From here on, `shared`'s Drop cleans up the device (if owned) on every error path.
        let shared = Arc::new(Shared {
            _entry: entry,
            instance,
            device,
            owns_device,
            allocator: Mutex::new(ManuallyDrop::new(allocator)),
        });
        if !compute {
            return Err(GpuError::MissingFeature(format!(
                "queue family {queue_family_index} has no compute support"
            )));
        }
        let device_name = props
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let d = &shared.device;
        let code = spirv()?;

        // Objects are created one by one; on an error the ones made so far are destroyed.
        let mut skinner = Self {
            shared: shared.clone(),
            queue,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pipeline: vk::Pipeline::null(),
            command_pool: vk::CommandPool::null(),
            command_buffer: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            frames: Vec::new(),
            next_serial: 1,
            max_binding: props.limits.max_storage_buffer_range as u64,
            device_name,
            physical_device,
            lost: None,
        };
        let bindings: Vec<_> = (0..7)
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(if b == 0 {
                        vk::DescriptorType::UNIFORM_BUFFER
                    } else {
                        vk::DescriptorType::STORAGE_BUFFER
                    })
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        // SAFETY: valid create info on a valid device (for all object creations below too).
        skinner.set_layout = unsafe { d.create_descriptor_set_layout(&info, None) }
            .map_err(|e| vk_err("vkCreateDescriptorSetLayout", e))?;
        let set_layouts = [skinner.set_layout];
        let info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
        // SAFETY: as above.
        skinner.pipeline_layout = unsafe { d.create_pipeline_layout(&info, None) }
            .map_err(|e| vk_err("vkCreatePipelineLayout", e))?;
        let info = vk::ShaderModuleCreateInfo::default().code(code);
        // SAFETY: `code` is SPIR-V produced and validated by naga.
        let module = unsafe { d.create_shader_module(&info, None) }
            .map_err(|e| vk_err("vkCreateShaderModule", e))?;
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main");
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(skinner.pipeline_layout)];
        // SAFETY: the module and layout are valid; the module is destroyed once, after use.
        let pipelines = unsafe {
            let r = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            r
        };
        skinner.pipeline = pipelines.map_err(|(_, e)| vk_err("vkCreateComputePipelines", e))?[0];
        let info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family_index)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: as above.
        skinner.command_pool = unsafe { d.create_command_pool(&info, None) }
            .map_err(|e| vk_err("vkCreateCommandPool", e))?;
        let info = vk::CommandBufferAllocateInfo::default()
            .command_pool(skinner.command_pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1 + FRAMES_IN_FLIGHT as u32);
        // SAFETY: as above.
        let buffers = unsafe { d.allocate_command_buffers(&info) }
            .map_err(|e| vk_err("vkAllocateCommandBuffers", e))?;
        skinner.command_buffer = buffers[0];
        let info = vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED);
        // SAFETY: as above.
        skinner.fence =
            unsafe { d.create_fence(&info, None) }.map_err(|e| vk_err("vkCreateFence", e))?;
        for &cmd in &buffers[1..] {
            // SAFETY: as above.
            let fence =
                unsafe { d.create_fence(&info, None) }.map_err(|e| vk_err("vkCreateFence", e))?;
            skinner.frames.push(FrameSlot {
                cmd,
                fence,
                serial: 0,
            });
        }
        Ok(skinner)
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

    /// Records commands with `f` into the skinner's own command buffer, submits them on its
    /// queue and waits.
    fn one_shot(&mut self, f: impl FnOnce(&ash::Device, vk::CommandBuffer)) -> Result<()> {
        self.check_lost()?;
        let r = self.one_shot_inner(f);
        if let Err(e @ GpuError::DeviceLost(_)) = &r {
            self.lost = Some(e.clone());
        }
        r
    }

    fn check_lost(&self) -> Result<()> {
        self.lost.clone().map_or(Ok(()), Err)
    }

    fn one_shot_inner(&mut self, f: impl FnOnce(&ash::Device, vk::CommandBuffer)) -> Result<()> {
        let (cmd, fence) = (self.command_buffer, self.fence);
        // The command buffer must not be pending when it is reset and re-recorded.
        self.wait_fences(&[fence])?;
        // SAFETY: the fence was waited on, so `cmd` is not pending; the queue is ours to use
        // for the duration of the call (external synchronization is the caller's, see `new`).
        unsafe { record_and_submit(&self.shared.device, self.queue, cmd, fence, f) }?;
        self.wait_fences(&[fence])
    }

    /// Uploads a primitive's static streams once (device-local memory, through a staging
    /// buffer; waits for the copy).
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when a stream exceeds the device's storage buffer range;
    /// device errors otherwise.
    pub fn upload_mesh(&mut self, packed: &PackedMesh) -> Result<VulkanMesh> {
        self.check_lost()?;
        let streams: [&[u8]; 3] = [
            bytemuck::cast_slice(&packed.base),
            bytemuck::cast_slice(&packed.influences),
            bytemuck::cast_slice(&packed.morph_deltas),
        ];
        let total: u64 = streams.iter().map(|s| s.len() as u64).sum();
        if let Some(big) = streams.iter().find(|s| s.len() as u64 > self.max_binding) {
            return Err(GpuError::InvalidInput(format!(
                "a static stream of {} bytes exceeds the device's storage buffer range of {}",
                big.len(),
                self.max_binding
            )));
        }
        let mut staging = GpuBuffer::new(
            &self.shared,
            "sinew staging",
            total,
            vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::CpuToGpu,
        )?;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST;
        let names = [
            "sinew base vertices",
            "sinew influences",
            "sinew morph deltas",
        ];
        let mut dst = Vec::with_capacity(3);
        {
            let map = staging.mapped_mut()?;
            let mut at = 0;
            for (s, name) in streams.iter().zip(names) {
                map[at..at + s.len()].copy_from_slice(s);
                at += s.len();
                dst.push(GpuBuffer::new(
                    &self.shared,
                    name,
                    s.len() as u64,
                    usage,
                    MemoryLocation::GpuOnly,
                )?);
            }
        }
        let src = staging.buffer;
        let copies: Vec<(vk::Buffer, u64, u64)> = {
            let mut at = 0;
            streams
                .iter()
                .zip(&dst)
                .map(|(s, b)| {
                    let c = (b.buffer, at, s.len() as u64);
                    at += s.len() as u64;
                    c
                })
                .collect()
        };
        self.one_shot(|d, cmd| {
            for &(buffer, offset, size) in &copies {
                if size == 0 {
                    continue;
                }
                let region = [vk::BufferCopy {
                    src_offset: offset,
                    dst_offset: 0,
                    size,
                }];
                // SAFETY: both buffers are alive, the regions are inside them, `cmd` records.
                unsafe { d.cmd_copy_buffer(cmd, src, buffer, &region) };
            }
            // SAFETY: `cmd` is recording on this device, outside a render pass.
            unsafe { memory_barrier(d, cmd, TRANSFER_WRITE, SHADER_READ) };
        })?;
        let mut dst = dst.into_iter();
        let mut next = || dst.next().expect("three buffers");
        Ok(VulkanMesh {
            inner: Arc::new(MeshBuffers {
                packed: packed.clone(),
                base: next(),
                influences: next(),
                morph_deltas: next(),
            }),
        })
    }

    /// Creates the buffers and descriptor set for `instance_count` instances of `mesh`, the
    /// output in its own buffer laid out by [`OutputFormat::default`].
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when `instance_count` is 0 or a buffer would exceed the
    /// device's storage buffer range (split the crowd into several batches).
    pub fn create_batch(&mut self, mesh: &VulkanMesh, instance_count: u32) -> Result<VulkanBatch> {
        let layout = OutputFormat::default().layout(mesh.packed(), instance_count);
        self.create_batch_with(mesh, layout, None)
    }

    /// Creates the buffers and descriptor set for `layout.instance_count` instances of `mesh`
    /// whose output is written as `layout` says: into a device-local buffer of the skinner's
    /// (`output` = `None`, `layout.end()` bytes) or into the engine's `output`. Bytes of the
    /// buffer outside the layout's streams are never written.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when the layout does not suit the mesh or the buffer (see
    /// [`OutputLayout::validate`]) or a buffer would exceed the device's storage buffer range.
    pub fn create_batch_with(
        &mut self,
        mesh: &VulkanMesh,
        layout: OutputLayout,
        output: Option<VulkanEngineBuffer>,
    ) -> Result<VulkanBatch> {
        self.check_lost()?;
        let packed = mesh.packed();
        let size = output.map_or(layout.end().next_multiple_of(4), |e| e.size);
        packed.check_batch(&layout, size, self.max_binding)?;
        let instance_count = layout.instance_count;
        let host = MemoryLocation::CpuToGpu;
        let params = packed.params(&layout);
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let n = instance_count as u64;
        let mut inputs = Vec::with_capacity(FRAMES_IN_FLIGHT);
        for _ in 0..FRAMES_IN_FLIGHT {
            let mut params_buffer = GpuBuffer::new(
                &self.shared,
                "sinew skinning params",
                std::mem::size_of::<super::Params>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                host,
            )?;
            params_buffer.mapped_mut()?[..std::mem::size_of::<super::Params>()]
                .copy_from_slice(bytemuck::bytes_of(&params));
            let joints = GpuBuffer::new(
                &self.shared,
                "sinew joint matrices",
                64 * packed.joint_count as u64 * n,
                storage,
                host,
            )?;
            let weights = GpuBuffer::new(
                &self.shared,
                "sinew morph weights",
                4 * packed.target_count as u64 * n,
                storage,
                host,
            )?;
            inputs.push((params_buffer, joints, weights));
        }
        let output = match output {
            Some(engine) => Output::Engine(engine),
            None => Output::Own(GpuBuffer::new(
                &self.shared,
                "sinew skinned vertices",
                size,
                vk::BufferUsageFlags::VERTEX_BUFFER | storage | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
            )?),
        };
        let d = &self.shared.device;
        let sizes = [
            vk::DescriptorPoolSize {
                ty: vk::DescriptorType::UNIFORM_BUFFER,
                descriptor_count: FRAMES_IN_FLIGHT as u32,
            },
            vk::DescriptorPoolSize {
                ty: vk::DescriptorType::STORAGE_BUFFER,
                descriptor_count: 6 * FRAMES_IN_FLIGHT as u32,
            },
        ];
        let info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(FRAMES_IN_FLIGHT as u32)
            .pool_sizes(&sizes);
        // SAFETY: valid create info on a valid device.
        let pool = unsafe { d.create_descriptor_pool(&info, None) }
            .map_err(|e| vk_err("vkCreateDescriptorPool", e))?;
        let pool = DescriptorPool {
            pool,
            shared: self.shared.clone(),
        };
        let layouts = [self.set_layout; FRAMES_IN_FLIGHT];
        let info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool.pool)
            .set_layouts(&layouts);
        // SAFETY: the pool has room for exactly these sets.
        let sets = unsafe { d.allocate_descriptor_sets(&info) }
            .map_err(|e| vk_err("vkAllocateDescriptorSets", e))?;
        let m = &mesh.inner;
        let mut poses = Vec::with_capacity(FRAMES_IN_FLIGHT);
        for (set, (params_buffer, joints, weights)) in sets.into_iter().zip(inputs) {
            let buffers = [
                params_buffer.buffer,
                m.base.buffer,
                m.influences.buffer,
                m.morph_deltas.buffer,
                joints.buffer,
                weights.buffer,
                output.buffer(),
            ];
            let infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
                .iter()
                .map(|&buffer| {
                    [vk::DescriptorBufferInfo {
                        buffer,
                        offset: 0,
                        range: vk::WHOLE_SIZE,
                    }]
                })
                .collect();
            let writes: Vec<_> = infos
                .iter()
                .enumerate()
                .map(|(b, info)| {
                    vk::WriteDescriptorSet::default()
                        .dst_set(set)
                        .dst_binding(b as u32)
                        .descriptor_type(if b == 0 {
                            vk::DescriptorType::UNIFORM_BUFFER
                        } else {
                            vk::DescriptorType::STORAGE_BUFFER
                        })
                        .buffer_info(info)
                })
                .collect();
            // SAFETY: the set and every buffer are alive; the set is not in use by the GPU.
            unsafe { d.update_descriptor_sets(&writes, &[]) };
            poses.push(PoseSlot {
                set,
                params: params_buffer,
                joints,
                weights,
                last_used: Default::default(),
            });
        }
        Ok(VulkanBatch {
            mesh: mesh.clone(),
            layout,
            active: instance_count,
            _pool: pool,
            poses,
            current: 0,
            params,
            output,
        })
    }

    /// Writes this frame's input of the first instances of `batch` straight into its
    /// host-visible buffers: `joint_matrices` holds `joint_count` matrices per instance
    /// (instance-major), `morph_weights` `target_count` weights per instance, for as many
    /// instances as the batch should skin (at most its capacity).
    ///
    /// Each batch keeps [`FRAMES_IN_FLIGHT`] copies of its inputs and writes the next one
    /// each call, so the GPU may still be reading the previous frames'. The skinner waits
    /// here only for its own submission ([`submit`](Self::submit)) that read this copy
    /// `FRAMES_IN_FLIGHT` frames ago; after [`record`](Self::record) into the engine's
    /// command buffers, the engine must keep at most `FRAMES_IN_FLIGHT` frames in flight
    /// (wait for frame `n - FRAMES_IN_FLIGHT` before writing frame `n`), as it does for its
    /// own per-frame buffers.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] on wrong lengths.
    pub fn write_pose(
        &mut self,
        batch: &mut VulkanBatch,
        joint_matrices: &[Mat4],
        morph_weights: &[f32],
    ) -> Result<()> {
        self.check_lost()?;
        let active = batch.mesh.packed().check_pose(
            batch.layout.instance_count,
            joint_matrices.len(),
            morph_weights.len(),
        )?;
        // The next frame's copy of the inputs; the skinner's own submission that last read it
        // was FRAMES_IN_FLIGHT submissions ago, so this rarely waits.
        batch.current = (batch.current + 1) % FRAMES_IN_FLIGHT;
        let slot = &mut batch.poses[batch.current];
        self.wait_serial(slot.last_used.load(std::sync::atomic::Ordering::Relaxed))?;
        // The shader's bound: the last workgroup must not skin instances past the active
        // ones with poses they were not given.
        let params = super::Params {
            instance_count: active,
            ..batch.params
        };
        slot.params.mapped_mut()?[..std::mem::size_of::<super::Params>()]
            .copy_from_slice(bytemuck::bytes_of(&params));
        batch.active = active;
        if !joint_matrices.is_empty() {
            // glam's `Mat4` is column-major `[f32; 16]`, the shader's `mat4x4<f32>` layout.
            let bytes: &[u8] = bytemuck::cast_slice(joint_matrices);
            slot.joints.mapped_mut()?[..bytes.len()].copy_from_slice(bytes);
        }
        if !morph_weights.is_empty() {
            let bytes: &[u8] = bytemuck::cast_slice(morph_weights);
            slot.weights.mapped_mut()?[..bytes.len()].copy_from_slice(bytes);
        }
        Ok(())
    }

    /// Records the skinning of every batch into `cmd`: binds the pipeline (and its descriptor
    /// sets; the engine's compute bindings must be re-bound afterwards), one dispatch per
    /// batch. Follow it with [`record_vertex_barrier`](Self::record_vertex_barrier) (or an
    /// equivalent barrier) before drawing the outputs.
    ///
    /// # Safety
    /// `cmd` must be a primary or secondary command buffer of this skinner's device in the
    /// recording state, outside a render pass, and submitted to a queue of a family with
    /// compute support; the batches must stay alive until that submission completes.
    pub unsafe fn record(&self, cmd: vk::CommandBuffer, batches: &[&VulkanBatch]) {
        let d = &self.shared.device;
        // SAFETY: the caller guarantees `cmd` is recording on this device; pipeline, layout and
        // sets are ours and alive.
        unsafe {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.pipeline);
            for batch in batches {
                if batch.active == 0 {
                    continue;
                }
                let (x, y) =
                    dispatch_size(batch.mesh.packed().vertex_count as u64 * batch.active as u64);
                d.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::COMPUTE,
                    self.pipeline_layout,
                    0,
                    &[batch.poses[batch.current].set],
                    &[],
                );
                d.cmd_dispatch(cmd, x, y, 1);
            }
        }
    }

    /// Records the barrier the engine needs between [`record`](Self::record) and a draw that
    /// reads the outputs as vertex buffers: `COMPUTE_SHADER / SHADER_WRITE →
    /// VERTEX_INPUT / VERTEX_ATTRIBUTE_READ` (a global memory barrier).
    ///
    /// # Safety
    /// As [`record`](Self::record): `cmd` is recording on this device, outside a render pass.
    pub unsafe fn record_vertex_barrier(&self, cmd: vk::CommandBuffer) {
        // SAFETY: `cmd` is recording on this device, outside a render pass.
        unsafe { memory_barrier(&self.shared.device, cmd, SHADER_WRITE, VERTEX_READ) };
    }

    /// Skins every batch in one submission on the skinner's queue (one dispatch per batch,
    /// then the vertex-input barrier) and waits for it.
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] when the device is lost (or the work does not finish within
    /// two minutes), [`GpuError::Backend`] on other Vulkan errors.
    pub fn skin(&mut self, batches: &[&VulkanBatch]) -> Result<()> {
        self.submit(batches)?;
        self.wait_own()
    }

    /// Skins every batch in one submission on the skinner's queue (one dispatch per batch,
    /// then the vertex-input barrier) without waiting for it; [`write_pose`](Self::write_pose)
    /// and [`wait`](Self::wait) wait for it.
    ///
    /// # Errors
    /// As [`skin`](Self::skin).
    pub fn submit(&mut self, batches: &[&VulkanBatch]) -> Result<()> {
        self.check_lost()?;
        let r = self.submit_inner(batches);
        if let Err(e @ GpuError::DeviceLost(_)) = &r {
            self.lost = Some(e.clone());
        }
        r
    }

    fn submit_inner(&mut self, batches: &[&VulkanBatch]) -> Result<()> {
        let serial = self.next_serial;
        let frame = (serial % FRAMES_IN_FLIGHT as u64) as usize;
        // The slot's previous submission (FRAMES_IN_FLIGHT ago) must be done before its
        // command buffer is re-recorded.
        self.wait_serial(self.frames[frame].serial)?;
        let FrameSlot { cmd, fence, .. } = self.frames[frame];
        // SAFETY: the fence was waited on, so `cmd` is not pending; pipeline, layout and sets
        // are alive, and `record`'s contract holds for a command buffer of ours.
        unsafe {
            record_and_submit(&self.shared.device, self.queue, cmd, fence, |d, cmd| {
                self.record(cmd, batches);
                memory_barrier(d, cmd, SHADER_WRITE, both(VERTEX_READ, TRANSFER_READ));
            })
        }?;
        self.frames[frame].serial = serial;
        self.next_serial += 1;
        for batch in batches {
            batch.poses[batch.current]
                .last_used
                .store(serial, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(())
    }

    /// Waits for the skinner's submission `serial` (0, or one already known done: no wait).
    fn wait_serial(&mut self, serial: u64) -> Result<()> {
        if serial == 0 {
            return Ok(());
        }
        let frame = &self.frames[(serial % FRAMES_IN_FLIGHT as u64) as usize];
        // A slot holding a later submission was waited on before that one was recorded.
        if frame.serial != serial {
            return Ok(());
        }
        let fence = frame.fence;
        self.wait_fences(&[fence])
    }

    /// Waits for every submission of the skinner's.
    fn wait_own(&mut self) -> Result<()> {
        let mut fences: Vec<vk::Fence> = self.frames.iter().map(|f| f.fence).collect();
        fences.push(self.fence);
        self.wait_fences(&fences)
    }

    fn wait_fences(&mut self, fences: &[vk::Fence]) -> Result<()> {
        // SAFETY: the fences are ours.
        let r = unsafe {
            self.shared
                .device
                .wait_for_fences(fences, true, FENCE_TIMEOUT_NS)
        };
        let r = match r {
            Ok(()) => Ok(()),
            Err(vk::Result::TIMEOUT) => Err(GpuError::DeviceLost(
                "GPU work did not finish within 120 s".into(),
            )),
            Err(e) => Err(vk_err("vkWaitForFences", e)),
        };
        if let Err(e @ GpuError::DeviceLost(_)) = &r {
            self.lost = Some(e.clone());
        }
        r
    }

    /// Waits until the skinner's submissions have finished.
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] when the device was lost or the work did not finish.
    pub fn wait(&mut self) -> Result<()> {
        self.check_lost()?;
        self.wait_own()
    }

    /// Copies `batch`'s output back to the CPU (waits). For tests and tools; an engine's
    /// output buffer needs `TRANSFER_SRC` for it.
    ///
    /// # Errors
    /// Device errors, as [`skin`](Self::skin).
    pub fn read_back(&mut self, batch: &VulkanBatch) -> Result<ReadBack> {
        if let Output::Engine(e) = &batch.output {
            if !e.copy_src {
                return Err(GpuError::InvalidInput(
                    "the engine's output buffer has no TRANSFER_SRC usage to read it back".into(),
                ));
            }
        }
        // Only the layout's bytes are copied; the unpacked layout then starts at 0.
        let start = batch.layout.base_offset;
        let size = batch.layout.end() - start;
        let layout = OutputLayout {
            base_offset: 0,
            ..batch.layout
        };
        let staging = GpuBuffer::new(
            &self.shared,
            "sinew read-back",
            size,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let (src, dst) = (batch.output.buffer(), staging.buffer);
        self.one_shot(|d, cmd| {
            // SAFETY: `cmd` is recording on this device, outside a render pass.
            unsafe { memory_barrier(d, cmd, SHADER_WRITE, TRANSFER_READ) };
            let region = [vk::BufferCopy {
                src_offset: start,
                dst_offset: 0,
                size,
            }];
            // SAFETY: both buffers are alive and hold the region; `cmd` records.
            unsafe { d.cmd_copy_buffer(cmd, src, dst, &region) };
            // SAFETY: `cmd` is recording on this device, outside a render pass.
            unsafe { memory_barrier(d, cmd, TRANSFER_WRITE, HOST_READ) };
        })?;
        layout.unpack(&staging.mapped()?[..size as usize])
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

impl super::GpuSkinningSystem<VulkanSkinner> {
    /// Records the dispatches of every batch into the engine's command buffer `cmd` (see
    /// [`VulkanSkinner::record`]); follow it with
    /// [`VulkanSkinner::record_vertex_barrier`] before drawing the outputs.
    ///
    /// # Safety
    /// As [`VulkanSkinner::record`]; also, the engine must wait for this command buffer
    /// before the next [`prepare`](Self::prepare) (which writes the batches' pose buffers).
    pub unsafe fn record(&self, cmd: vk::CommandBuffer) {
        let batches = self.backend_batches();
        // SAFETY: the caller's contract.
        unsafe { self.backend().record(cmd, &batches) };
    }
}

/// Resets `cmd`, records `f` into it (one-time submit), and submits it on `queue` to signal
/// `fence` (reset first). Does not wait.
///
/// # Safety
/// `cmd` and `fence` belong to `d`, `cmd` is not pending and its pool allows resetting it, and
/// the caller has the external synchronization of `queue`.
unsafe fn record_and_submit(
    d: &ash::Device,
    queue: vk::Queue,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    f: impl FnOnce(&ash::Device, vk::CommandBuffer),
) -> Result<()> {
    // SAFETY: the function's contract; `cmd` is recording between begin and end.
    unsafe {
        d.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
            .map_err(|e| vk_err("vkResetCommandBuffer", e))?;
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        d.begin_command_buffer(cmd, &begin)
            .map_err(|e| vk_err("vkBeginCommandBuffer", e))?;
        f(d, cmd);
        d.end_command_buffer(cmd)
            .map_err(|e| vk_err("vkEndCommandBuffer", e))?;
        d.reset_fences(&[fence])
            .map_err(|e| vk_err("vkResetFences", e))?;
        let cmds = [cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        d.queue_submit(queue, &submit, fence)
            .map_err(|e| vk_err("vkQueueSubmit", e))
    }
}

/// A pipeline stage and the accesses it makes, one side of a [`memory_barrier`].
type Scope = (vk::PipelineStageFlags, vk::AccessFlags);

/// The compute shader reading its storage buffers.
const SHADER_READ: Scope = (
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::SHADER_READ,
);
/// The compute shader writing the output buffer.
const SHADER_WRITE: Scope = (
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::SHADER_WRITE,
);
/// A copy command reading a buffer.
const TRANSFER_READ: Scope = (
    vk::PipelineStageFlags::TRANSFER,
    vk::AccessFlags::TRANSFER_READ,
);
/// A copy command writing a buffer.
const TRANSFER_WRITE: Scope = (
    vk::PipelineStageFlags::TRANSFER,
    vk::AccessFlags::TRANSFER_WRITE,
);
/// The engine's draw reading the output as a vertex buffer.
const VERTEX_READ: Scope = (
    vk::PipelineStageFlags::VERTEX_INPUT,
    vk::AccessFlags::VERTEX_ATTRIBUTE_READ,
);
/// The host reading mapped memory.
const HOST_READ: Scope = (vk::PipelineStageFlags::HOST, vk::AccessFlags::HOST_READ);

/// Both scopes at once.
const fn both(a: Scope, b: Scope) -> Scope {
    (
        vk::PipelineStageFlags::from_raw(a.0.as_raw() | b.0.as_raw()),
        vk::AccessFlags::from_raw(a.1.as_raw() | b.1.as_raw()),
    )
}

/// Records a global memory barrier `src → dst` (stage, access) into `cmd`.
///
/// # Safety
/// `cmd` is a command buffer of `d` in the recording state, outside a render pass.
unsafe fn memory_barrier(d: &ash::Device, cmd: vk::CommandBuffer, src: Scope, dst: Scope) {
    let barrier = [vk::MemoryBarrier::default()
        .src_access_mask(src.1)
        .dst_access_mask(dst.1)];
    // SAFETY: the function's contract.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            src.0,
            dst.0,
            vk::DependencyFlags::empty(),
            &barrier,
            &[],
            &[],
        )
    };
}
