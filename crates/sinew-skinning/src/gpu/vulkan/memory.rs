//! Buffers with sub-allocated memory (gpu-allocator), mapped when host-visible.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use crate::gpu::{GpuError, Result};

use super::{lock, vk_err, Shared};

/// A buffer with its sub-allocated memory; freed on drop.
pub(super) struct GpuBuffer {
    pub(super) buffer: vk::Buffer,
    pub(super) allocation: Option<Allocation>,
    pub(super) size: u64,
    pub(super) shared: Arc<Shared>,
}

impl GpuBuffer {
    pub(super) fn new(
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

    pub(super) fn mapped_mut(&mut self) -> Result<&mut [u8]> {
        let size = self.size as usize;
        self.allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..size])
            .ok_or_else(|| GpuError::Backend("host-visible buffer is not mapped".into()))
    }

    pub(super) fn mapped(&self) -> Result<&[u8]> {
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
