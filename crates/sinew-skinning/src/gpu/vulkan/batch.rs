//! Meshes and batches: the static streams uploaded once, the per-batch output, pose slots and
//! descriptor sets, and the per-frame pose writes.

use std::sync::Arc;

use ash::vk;
use glam::Mat4;
use gpu_allocator::MemoryLocation;

use crate::gpu::{
    GpuError, OutputFormat, OutputLayout, PackedMesh, PoseBytes, PoseMemory, Result,
    JOINT_MATRIX_BYTES,
};

use super::submit::{memory_barrier, SHADER_READ, TRANSFER_WRITE};
use super::{
    vk_err, GpuBuffer, Output, Shared, VulkanEngineBuffer, VulkanSkinner, FRAMES_IN_FLIGHT,
};

/// A primitive's static data on the GPU, shared by every batch of its instances.
#[derive(Clone)]
pub struct VulkanMesh {
    pub(super) inner: Arc<MeshBuffers>,
}

pub(super) struct MeshBuffers {
    pub(super) packed: PackedMesh,
    pub(super) base: GpuBuffer,
    pub(super) influences: GpuBuffer,
    pub(super) morph_deltas: GpuBuffer,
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
    pub(super) mesh: VulkanMesh,
    pub(super) layout: OutputLayout,
    /// Instances written by the last `write_pose` (dispatched by `record` / `skin`).
    pub(super) active: u32,
    // Field order = drop order: the descriptor pool goes before the buffers it points at.
    pub(super) _pool: DescriptorPool,
    /// One set of per-frame inputs per frame in flight; `write_pose` moves to the next.
    pub(super) poses: Vec<PoseSlot>,
    pub(super) current: usize,
    /// The counts and layout, with `instance_count` the batch's capacity.
    pub(super) params: crate::gpu::Params,
    /// The skinner's pipeline specialized for `layout` (owned by the skinner).
    pub(super) pipeline: vk::Pipeline,
    pub(super) output: Output,
}

/// One frame's inputs of a batch, in host-visible memory, and the descriptor set that binds
/// them.
pub(super) struct PoseSlot {
    pub(super) set: vk::DescriptorSet,
    /// `Params` with this frame's active instance count.
    pub(super) params: GpuBuffer,
    pub(super) joints: GpuBuffer,
    pub(super) weights: GpuBuffer,
    /// The skinner's submission that last read it (0: none).
    pub(super) last_used: std::sync::atomic::AtomicU64,
}

pub(super) struct DescriptorPool {
    pub(super) pool: vk::DescriptorPool,
    pub(super) shared: Arc<Shared>,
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

impl VulkanSkinner {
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
    /// [`OutputLayout::validate`]) or a buffer would exceed the device's storage buffer range;
    /// [`GpuError::Backend`] if the layout's pipeline, made on its first use, fails.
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
        let params = packed.params(&layout);
        let pipeline = self.pipeline(layout.shader_layout())?;
        let inputs = self.pose_inputs(packed, &params, instance_count as u64)?;
        let output = match output {
            Some(engine) => Output::Engine(engine),
            None => Output::Own(GpuBuffer::new(
                &self.shared,
                "sinew skinned vertices",
                size,
                vk::BufferUsageFlags::VERTEX_BUFFER
                    | vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
            )?),
        };
        let (pool, sets) = self.descriptor_sets()?;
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
            self.write_descriptor_set(set, &buffers);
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
            pipeline,
            output,
        })
    }

    /// Per frame in flight: the parameters (written now), joint matrices and morph weights
    /// buffers of a batch of `n` instances, in host-visible memory.
    fn pose_inputs(
        &self,
        packed: &PackedMesh,
        params: &crate::gpu::Params,
        n: u64,
    ) -> Result<Vec<(GpuBuffer, GpuBuffer, GpuBuffer)>> {
        let host = MemoryLocation::CpuToGpu;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut inputs = Vec::with_capacity(FRAMES_IN_FLIGHT);
        for _ in 0..FRAMES_IN_FLIGHT {
            let mut params_buffer = GpuBuffer::new(
                &self.shared,
                "sinew skinning params",
                std::mem::size_of::<crate::gpu::Params>() as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                host,
            )?;
            params_buffer.mapped_mut()?[..std::mem::size_of::<crate::gpu::Params>()]
                .copy_from_slice(bytemuck::bytes_of(params));
            let joints = GpuBuffer::new(
                &self.shared,
                "sinew joint matrices",
                JOINT_MATRIX_BYTES as u64 * packed.joint_count as u64 * n,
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
        Ok(inputs)
    }

    /// A descriptor pool with one set of the pipeline's layout per frame in flight, and the
    /// sets.
    fn descriptor_sets(&self) -> Result<(DescriptorPool, Vec<vk::DescriptorSet>)> {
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
        Ok((pool, sets))
    }

    /// Points the bindings 0–6 of a new batch's descriptor `set` at `buffers`, whole.
    fn write_descriptor_set(&self, set: vk::DescriptorSet, buffers: &[vk::Buffer; 7]) {
        let d = &self.shared.device;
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
        // SAFETY: the set and every buffer are alive, and the set is not in use by the GPU:
        // the only caller, `create_batch_with`, passes a set it just allocated and the buffers
        // of the batch it is making and of that batch's mesh.
        unsafe { d.update_descriptor_sets(&writes, &[]) };
    }

    /// Writes this frame's input of the first instances of `batch` straight into its
    /// host-visible buffers: `joint_matrices` holds `joint_count` matrices per instance
    /// (instance-major), `morph_weights` `target_count` weights per instance, for as many
    /// instances as the batch should skin (at most its capacity). The same as
    /// [`begin_pose`](Self::begin_pose), writing [`VulkanBatch::pose_memory`], and
    /// [`finish_pose`](Self::finish_pose).
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] on wrong lengths.
    pub fn write_pose(
        &mut self,
        batch: &mut VulkanBatch,
        joint_matrices: &[Mat4],
        morph_weights: &[f32],
    ) -> Result<()> {
        let active = batch.mesh.packed().check_pose(
            batch.layout.instance_count,
            joint_matrices.len(),
            morph_weights.len(),
        )?;
        self.begin_pose(batch, active)?;
        batch
            .pose_memory()?
            .write_all(joint_matrices, morph_weights);
        self.finish_pose(batch);
        Ok(())
    }

    /// Starts this frame's input of the first `instances` instances of `batch` (at most its
    /// capacity): moves to the batch's next copy of its host-visible inputs, whose memory
    /// [`VulkanBatch::pose_memory`] then gives to write in place.
    ///
    /// Each batch keeps [`FRAMES_IN_FLIGHT`] copies of its inputs and takes the next one
    /// each call, so the GPU may still be reading the previous frames'. The skinner waits
    /// here only for its own submission ([`submit`](Self::submit)) that read this copy
    /// `FRAMES_IN_FLIGHT` frames ago; after [`record`](Self::record) into the engine's
    /// command buffers, the engine must keep at most `FRAMES_IN_FLIGHT` frames in flight
    /// (wait for frame `n - FRAMES_IN_FLIGHT` before writing frame `n`), as it does for its
    /// own per-frame buffers.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when `instances` exceeds the batch's capacity; device
    /// errors while waiting.
    pub fn begin_pose(&mut self, batch: &mut VulkanBatch, instances: u32) -> Result<()> {
        self.check_lost()?;
        if instances > batch.layout.instance_count {
            return Err(GpuError::InvalidInput(format!(
                "{instances} instances for a batch of {}",
                batch.layout.instance_count
            )));
        }
        // The next frame's copy of the inputs; the skinner's own submission that last read it
        // was FRAMES_IN_FLIGHT submissions ago, so this rarely waits.
        batch.current = (batch.current + 1) % FRAMES_IN_FLIGHT;
        let slot = &mut batch.poses[batch.current];
        self.wait_serial(slot.last_used.load(std::sync::atomic::Ordering::Relaxed))?;
        // The shader's bound: the last workgroup must not skin instances past the active
        // ones with poses they were not given.
        let params = crate::gpu::Params {
            instance_count: instances,
            ..batch.params
        };
        slot.params.mapped_mut()?[..std::mem::size_of::<crate::gpu::Params>()]
            .copy_from_slice(bytemuck::bytes_of(&params));
        batch.active = instances;
        Ok(())
    }

    /// Ends the pose begun by [`begin_pose`](Self::begin_pose). The memory is host-coherent,
    /// so there is nothing to flush: the next submission that dispatches the batch reads it.
    pub fn finish_pose(&mut self, batch: &mut VulkanBatch) {
        let _ = batch;
    }
}

impl VulkanBatch {
    /// This frame's input memory of the instances begun by [`VulkanSkinner::begin_pose`]:
    /// the current copy's mapped joint-matrix and morph-weight buffers, written in place.
    ///
    /// # Errors
    /// [`GpuError::Backend`] if the memory is not mapped (a defect, reported not panicked).
    pub fn pose_memory(&mut self) -> Result<PoseMemory<'_>> {
        let packed = self.mesh.packed();
        let n = self.active as usize;
        let joint_bytes = JOINT_MATRIX_BYTES * packed.joint_count as usize * n;
        let weight_bytes = 4 * packed.target_count as usize * n;
        let slot = &mut self.poses[self.current];
        let joints = &mut slot.joints.mapped_mut()?[..joint_bytes];
        let weights = &mut slot.weights.mapped_mut()?[..weight_bytes];
        Ok(PoseMemory {
            joint_matrices: PoseBytes::Mapped(joints),
            morph_weights: PoseBytes::Mapped(weights),
        })
    }
}
