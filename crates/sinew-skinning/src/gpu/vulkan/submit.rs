//! Running the batches: recorded into the engine's command buffer or submitted on the
//! skinner's own, waits, read-backs, and the memory barriers between the stages.

use ash::vk;
use gpu_allocator::MemoryLocation;

use crate::gpu::{dispatch_size, GpuError, OutputLayout, ReadBack, Result};

use super::{
    vk_err, FrameSlot, GpuBuffer, Output, VulkanBatch, VulkanSkinner, FENCE_TIMEOUT_NS,
    FRAMES_IN_FLIGHT,
};

impl VulkanSkinner {
    /// Records commands with `f` into the skinner's own command buffer, submits them on its
    /// queue and waits.
    pub(super) fn one_shot(
        &mut self,
        f: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<()> {
        self.check_lost()?;
        let r = self.one_shot_inner(f);
        if let Err(e @ GpuError::DeviceLost(_)) = &r {
            self.lost = Some(e.clone());
        }
        r
    }

    pub(super) fn check_lost(&self) -> Result<()> {
        self.lost.clone().map_or(Ok(()), Err)
    }

    pub(super) fn one_shot_inner(
        &mut self,
        f: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<()> {
        let (cmd, fence) = (self.command_buffer, self.fence);
        // The command buffer must not be pending when it is reset and re-recorded.
        self.wait_fences(&[fence])?;
        // SAFETY: the fence was waited on, so `cmd` is not pending; the queue is ours to use
        // for the duration of the call (external synchronization is the caller's, see `new`).
        unsafe { record_and_submit(&self.shared.device, self.queue, cmd, fence, f) }?;
        self.wait_fences(&[fence])
    }

    /// Records the skinning of every batch into `cmd`: binds each batch's pipeline (one per
    /// output layout shape, bound when it changes) and descriptor set (the engine's compute
    /// bindings must be re-bound afterwards), one dispatch per batch. Follow it with
    /// [`record_vertex_barrier`](Self::record_vertex_barrier) (or an equivalent barrier)
    /// before drawing the outputs.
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
            let mut bound = vk::Pipeline::null();
            for batch in batches {
                if batch.active == 0 {
                    continue;
                }
                // One pipeline per output layout shape; bound only when it changes.
                if batch.pipeline != bound {
                    d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, batch.pipeline);
                    bound = batch.pipeline;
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

    pub(super) fn submit_inner(&mut self, batches: &[&VulkanBatch]) -> Result<()> {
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
    pub(super) fn wait_serial(&mut self, serial: u64) -> Result<()> {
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
    pub(super) fn wait_own(&mut self) -> Result<()> {
        let mut fences: Vec<vk::Fence> = self.frames.iter().map(|f| f.fence).collect();
        fences.push(self.fence);
        self.wait_fences(&fences)
    }

    pub(super) fn wait_fences(&mut self, fences: &[vk::Fence]) -> Result<()> {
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

impl crate::gpu::GpuSkinningSystem<VulkanSkinner> {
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
pub(super) type Scope = (vk::PipelineStageFlags, vk::AccessFlags);

/// The compute shader reading its storage buffers.
pub(super) const SHADER_READ: Scope = (
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::SHADER_READ,
);
/// The compute shader writing the output buffer.
pub(super) const SHADER_WRITE: Scope = (
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::SHADER_WRITE,
);
/// A copy command reading a buffer.
pub(super) const TRANSFER_READ: Scope = (
    vk::PipelineStageFlags::TRANSFER,
    vk::AccessFlags::TRANSFER_READ,
);
/// A copy command writing a buffer.
pub(super) const TRANSFER_WRITE: Scope = (
    vk::PipelineStageFlags::TRANSFER,
    vk::AccessFlags::TRANSFER_WRITE,
);
/// The engine's draw reading the output as a vertex buffer.
pub(super) const VERTEX_READ: Scope = (
    vk::PipelineStageFlags::VERTEX_INPUT,
    vk::AccessFlags::VERTEX_ATTRIBUTE_READ,
);
/// The host reading mapped memory.
pub(super) const HOST_READ: Scope = (vk::PipelineStageFlags::HOST, vk::AccessFlags::HOST_READ);

/// Both scopes at once.
pub(super) const fn both(a: Scope, b: Scope) -> Scope {
    (
        vk::PipelineStageFlags::from_raw(a.0.as_raw() | b.0.as_raw()),
        vk::AccessFlags::from_raw(a.1.as_raw() | b.1.as_raw()),
    )
}

/// Records a global memory barrier `src → dst` (stage, access) into `cmd`.
///
/// # Safety
/// `cmd` is a command buffer of `d` in the recording state, outside a render pass.
pub(super) unsafe fn memory_barrier(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    src: Scope,
    dst: Scope,
) {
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
