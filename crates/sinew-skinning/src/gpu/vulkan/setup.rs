//! Making a skinner: on the engine's device, or on one of its own, and the compute pipeline.

use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use crate::gpu::{GpuError, Result, ShaderLayout};

use super::{specialized_spirv, spirv, vk_err, FrameSlot, Shared, VulkanSkinner, FRAMES_IN_FLIGHT};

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

    pub(super) fn build(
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
        // Translating the default specialization checks the shader before any batch needs
        // a pipeline.
        spirv()?;

        // Objects are created one by one; on an error the ones made so far are destroyed.
        let mut skinner = Self {
            shared: shared.clone(),
            queue,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pipelines: Vec::new(),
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
        skinner.create_pipeline_layout()?;
        skinner.create_commands(queue_family_index)?;
        Ok(skinner)
    }

    /// The descriptor set layout (bindings 0–6 of [`PackedMesh`](crate::gpu::PackedMesh))
    /// and the pipeline layout. On an error, what was made is destroyed with the skinner.
    fn create_pipeline_layout(&mut self) -> Result<()> {
        let shared = self.shared.clone();
        let d = &shared.device;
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
        self.set_layout = unsafe { d.create_descriptor_set_layout(&info, None) }
            .map_err(|e| vk_err("vkCreateDescriptorSetLayout", e))?;
        let set_layouts = [self.set_layout];
        let info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
        // SAFETY: as above.
        self.pipeline_layout = unsafe { d.create_pipeline_layout(&info, None) }
            .map_err(|e| vk_err("vkCreatePipelineLayout", e))?;
        Ok(())
    }

    /// The compute pipeline specialized for `key` (its override values), created from its
    /// own SPIR-V on first use and cached, destroyed with the skinner.
    pub(super) fn pipeline(&mut self, key: ShaderLayout) -> Result<vk::Pipeline> {
        if let Some(&(_, pipeline)) = self.pipelines.iter().find(|(k, _)| *k == key) {
            return Ok(pipeline);
        }
        let shared = self.shared.clone();
        let code = specialized_spirv(key)?;
        let d = &shared.device;
        let info = vk::ShaderModuleCreateInfo::default().code(&code);
        // SAFETY: `code` is SPIR-V produced and validated by naga.
        let module = unsafe { d.create_shader_module(&info, None) }
            .map_err(|e| vk_err("vkCreateShaderModule", e))?;
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main");
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(self.pipeline_layout)];
        // SAFETY: the module and layout are valid; the module is destroyed once, after use.
        let pipelines = unsafe {
            let r = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            r
        };
        let pipeline = pipelines.map_err(|(_, e)| vk_err("vkCreateComputePipelines", e))?[0];
        self.pipelines.push((key, pipeline));
        Ok(pipeline)
    }

    /// The command pool, the one-shot command buffer and fence, and one command buffer and
    /// fence per frame in flight. On an error, what was made is destroyed with the skinner.
    fn create_commands(&mut self, queue_family_index: u32) -> Result<()> {
        let shared = self.shared.clone();
        let d = &shared.device;
        let info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family_index)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: as above.
        self.command_pool = unsafe { d.create_command_pool(&info, None) }
            .map_err(|e| vk_err("vkCreateCommandPool", e))?;
        let info = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.command_pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1 + FRAMES_IN_FLIGHT as u32);
        // SAFETY: as above.
        let buffers = unsafe { d.allocate_command_buffers(&info) }
            .map_err(|e| vk_err("vkAllocateCommandBuffers", e))?;
        self.command_buffer = buffers[0];
        let info = vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED);
        // SAFETY: as above.
        self.fence =
            unsafe { d.create_fence(&info, None) }.map_err(|e| vk_err("vkCreateFence", e))?;
        for &cmd in &buffers[1..] {
            // SAFETY: as above.
            let fence =
                unsafe { d.create_fence(&info, None) }.map_err(|e| vk_err("vkCreateFence", e))?;
            self.frames.push(FrameSlot {
                cmd,
                fence,
                serial: 0,
            });
        }
        Ok(())
    }
}
