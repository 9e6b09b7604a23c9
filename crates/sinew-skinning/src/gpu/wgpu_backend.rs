//! GPU skinning on wgpu 30 (feature `wgpu`).
//!
//! * [`WgpuSkinner::new`] embeds in an engine: it takes the engine's `wgpu::Device` and
//!   `wgpu::Queue` (cheap clones of handles) and never replaces the engine's error or
//!   device-lost handlers; [`WgpuSkinner::standalone`] creates its own device for tools, tests
//!   and benchmarks.
//! * [`WgpuSkinner::upload_mesh`] uploads a [`PackedMesh`] once; [`WgpuSkinner::create_batch`]
//!   makes the per-instance buffers of `instance_count` instances of it, among them the output
//!   [`WgpuBatch::output_buffer`] (usage `VERTEX | STORAGE | COPY_SRC`, layout
//!   [`OutputLayout`]) that the renderer binds as a vertex buffer.
//! * Per frame: [`WgpuSkinner::write_pose`] (one staged queue write of all instances' joint
//!   matrices, one of their morph weights; or [`WgpuSkinner::begin_pose`] and
//!   [`WgpuBatch::pose_memory`] to write them into the staging memory in place), then [`WgpuSkinner::encode`] into the engine's
//!   encoder (one compute pass for all batches, one dispatch per batch) or
//!   [`WgpuSkinner::skin`] (encode + submit). wgpu inserts the barrier between the compute
//!   pass and a later render pass that reads the buffer as vertices.
//!
//! ```no_run
//! use sinew_skinning::gpu::{wgpu_backend::WgpuSkinner, PackedMesh};
//! # fn main() -> Result<(), sinew_skinning::gpu::GpuError> {
//! # let primitive = sinew_scene::Primitive::default();
//! # let (device, queue): (wgpu::Device, wgpu::Queue) = unimplemented!();
//! let skinner = WgpuSkinner::new(&device, &queue)?;
//! let mesh = skinner.upload_mesh(&PackedMesh::from_primitive(&primitive, 24)?)?;
//! let mut crowd = skinner.create_batch(&mesh, 1000)?;
//! // every frame:
//! # let (joint_matrices, morph_weights): (Vec<glam::Mat4>, Vec<f32>) = (vec![], vec![]);
//! skinner.write_pose(&mut crowd, &joint_matrices, &morph_weights)?; // 24 × 1000 matrices
//! let mut encoder = device.create_command_encoder(&Default::default());
//! skinner.encode(&mut encoder, &[&crowd]);
//! // ... the render pass binds crowd.output_buffer() as a vertex buffer ...
//! queue.submit([encoder.finish()]);
//! # Ok(()) }
//! ```

use std::sync::{Arc, Mutex};

use glam::Mat4;

use super::{
    dispatch_size, GpuError, GpuSkinnedMesh, GpuSkinningBackend, OutputFormat, OutputLayout,
    PackedMesh, PoseBytes, PoseMemory, ReadBack, Result, ShaderLayout, JOINT_MATRIX_BYTES,
};

/// The component [`GpuSkinningSystem`](super::GpuSkinningSystem) writes with this back end.
pub type WgpuSkinnedMesh = GpuSkinnedMesh<wgpu::Buffer>;

/// Compute skinning on a wgpu device (see the [module documentation](self)).
pub struct WgpuSkinner {
    device: wgpu::Device,
    queue: wgpu::Queue,
    layout: wgpu::BindGroupLayout,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    /// One compute pipeline per [`ShaderLayout`] in use (the shader's override values),
    /// created by the first batch that needs it; an engine uses a handful, so a short list.
    pipelines: Mutex<Vec<(ShaderLayout, wgpu::ComputePipeline)>>,
    max_binding: u64,
    /// Set by the device-lost callback / uncaptured-error handler of a standalone device.
    lost: Arc<Mutex<Option<GpuError>>>,
}

/// A primitive's static data on the GPU, shared by every batch of its instances.
#[derive(Clone)]
pub struct WgpuMesh {
    inner: Arc<MeshBuffers>,
}

struct MeshBuffers {
    packed: PackedMesh,
    base: wgpu::Buffer,
    influences: wgpu::Buffer,
    morph_deltas: wgpu::Buffer,
}

impl WgpuMesh {
    /// The packed streams this mesh was uploaded from (counts, flags; the arrays stay on the
    /// CPU too, for read-back checks and re-uploads).
    pub fn packed(&self) -> &PackedMesh {
        &self.inner.packed
    }
}

/// `instance_count` instances of one [`WgpuMesh`]: their per-frame input buffers and the
/// skinned output.
pub struct WgpuBatch {
    mesh: WgpuMesh,
    layout: OutputLayout,
    /// Instances written by the last `write_pose` (dispatched by `encode`), also in `params`.
    active: u32,
    params: wgpu::Buffer,
    joints: wgpu::Buffer,
    weights: wgpu::Buffer,
    output: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    /// The pipeline specialized for `layout`, and its index in the skinner's cache (to bind
    /// it only when it changes from one batch to the next).
    pipeline: (usize, wgpu::ComputePipeline),
    /// This frame's staging views of `joints` and `weights`, between `begin_pose` and
    /// `finish_pose` (`None` for no bytes).
    staged: (
        Option<wgpu::QueueWriteBufferView>,
        Option<wgpu::QueueWriteBufferView>,
    ),
}

impl WgpuBatch {
    /// This frame's input memory of the instances begun by [`WgpuSkinner::begin_pose`]:
    /// wgpu staging memory for the joint matrices and morph weights, written in place.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when no pose was begun.
    pub fn pose_memory(&mut self) -> Result<PoseMemory<'_>> {
        let packed = self.mesh.packed();
        let missing = |count: u32, view: &Option<wgpu::QueueWriteBufferView>| {
            count > 0 && self.active > 0 && view.is_none()
        };
        if missing(packed.joint_count, &self.staged.0)
            || missing(packed.target_count, &self.staged.1)
        {
            return Err(GpuError::InvalidInput(
                "pose_memory without begin_pose".into(),
            ));
        }
        fn view(v: &mut Option<wgpu::QueueWriteBufferView>) -> PoseBytes<'_> {
            v.as_mut()
                .map_or_else(PoseBytes::empty, |v| PoseBytes::Staged(v.slice(..)))
        }
        let (joints, weights) = &mut self.staged;
        Ok(PoseMemory {
            joint_matrices: view(joints),
            morph_weights: view(weights),
        })
    }

    /// The skinned vertices, laid out as [`output_layout`](Self::output_layout) says: a
    /// buffer of usage `VERTEX | STORAGE | COPY_SRC` made by the skinner, or the engine's own.
    pub fn output_buffer(&self) -> &wgpu::Buffer {
        &self.output
    }

    /// The layout of [`output_buffer`](Self::output_buffer).
    pub fn output_layout(&self) -> OutputLayout {
        self.layout
    }

    /// Instances the batch has room for.
    pub fn instance_count(&self) -> u32 {
        self.layout.instance_count
    }

    /// Instances written by the last [`WgpuSkinner::write_pose`] and skinned by
    /// [`WgpuSkinner::encode`] (all of them until the first `write_pose`).
    pub fn active_instances(&self) -> u32 {
        self.active
    }

    /// The mesh the batch skins.
    pub fn mesh(&self) -> &WgpuMesh {
        &self.mesh
    }
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn map_error(e: wgpu::Error) -> GpuError {
    match e {
        wgpu::Error::OutOfMemory { .. } => GpuError::Backend("out of GPU memory".into()),
        other => GpuError::Backend(other.to_string()),
    }
}

impl WgpuSkinner {
    /// Creates the skinning shader module and pipeline layout on an engine's device and
    /// queue; the compute pipelines, one per output layout shape (see the [`gpu`](super)
    /// module docs), are made by the first batch that needs each.
    ///
    /// # Errors
    /// [`GpuError::MissingFeature`] when the device's limits are below what the shader needs
    /// (compute shaders with 6 storage buffers and a uniform buffer per stage, 64 invocations
    /// per workgroup), [`GpuError::Backend`] if pipeline
    /// creation fails.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Self> {
        Self::with_lost_flag(device, queue, Arc::new(Mutex::new(None)))
    }

    fn with_lost_flag(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        lost: Arc<Mutex<Option<GpuError>>>,
    ) -> Result<Self> {
        let limits = device.limits();
        if limits.max_storage_buffers_per_shader_stage < 6
            || limits.max_compute_invocations_per_workgroup < super::WORKGROUP_SIZE
            || limits.max_compute_workgroup_size_x < super::WORKGROUP_SIZE
        {
            return Err(GpuError::MissingFeature(format!(
                "compute shaders with 6 storage buffers and {} invocations per workgroup \
                 (device: {} storage buffers, {} invocations)",
                super::WORKGROUP_SIZE,
                limits.max_storage_buffers_per_shader_stage,
                limits.max_compute_invocations_per_workgroup
            )));
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sinew skinning"),
            source: wgpu::ShaderSource::Wgsl(super::SKINNING_WGSL.into()),
        });
        let uniform = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sinew skinning"),
            entries: &[
                uniform,
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, true),
                storage_entry(5, true),
                storage_entry(6, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sinew skinning"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(map_error(e));
        }
        Ok(Self {
            device: device.clone(),
            queue: queue.clone(),
            layout,
            module,
            pipeline_layout,
            pipelines: Mutex::new(Vec::new()),
            max_binding: limits.max_storage_buffer_binding_size,
            lost,
        })
    }

    /// Creates its own instance, adapter (Vulkan, the highest-performance one) and device, for
    /// tools, tests and benchmarks.
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] when no adapter is found (the caller falls back to the CPU),
    /// [`GpuError::MissingFeature`] / [`GpuError::Backend`] when the device cannot be created.
    pub fn standalone() -> Result<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let alimits = adapter.limits();
        let mut limits = wgpu::Limits::default().using_resolution(alimits.clone());
        limits.max_storage_buffer_binding_size = alimits.max_storage_buffer_binding_size;
        limits.max_buffer_size = alimits.max_buffer_size;
        limits.max_storage_buffers_per_shader_stage = alimits
            .max_storage_buffers_per_shader_stage
            .max(limits.max_storage_buffers_per_shader_stage);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sinew skinning (standalone)"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| GpuError::MissingFeature(e.to_string()))?;
        let lost = Arc::new(Mutex::new(None));
        let flag = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            *flag.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(GpuError::DeviceLost(format!("{reason:?}: {msg}")));
        });
        // wgpu's default handler panics on errors outside a scope; record them instead.
        let flag = lost.clone();
        device.on_uncaptured_error(Arc::new(move |e| {
            let mut slot = flag.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert(map_error(e));
        }));
        Self::with_lost_flag(&device, &queue, lost)
    }

    /// The device (an engine passes it to its renderer when the skinner is standalone).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// A name for the adapter, e.g. `"llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)"`.
    pub fn adapter_name(&self) -> String {
        let info = self.device.adapter_info();
        format!("{} ({:?})", info.name, info.backend)
    }

    /// The compute pipeline specialized for `key` (its override values), created on first
    /// use and cached, and its index in the cache.
    fn pipeline(&self, key: ShaderLayout) -> Result<(usize, wgpu::ComputePipeline)> {
        let mut pipelines = self.pipelines.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = pipelines.iter().position(|(k, _)| *k == key) {
            return Ok((i, pipelines[i].1.clone()));
        }
        let constants = key.constants();
        let pipeline = self.scoped(|| {
            self.device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("sinew skinning"),
                    layout: Some(&self.pipeline_layout),
                    module: &self.module,
                    entry_point: Some("main"),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        ..Default::default()
                    },
                    cache: None,
                })
        })?;
        pipelines.push((key, pipeline.clone()));
        Ok((pipelines.len() - 1, pipeline))
    }

    /// How many compute pipelines the skinner has made: one per distinct output layout
    /// shape (strides and widths) of its batches.
    #[doc(hidden)]
    pub fn pipeline_count(&self) -> usize {
        self.pipelines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .len()
    }

    fn check_lost(&self) -> Result<()> {
        match self.lost.lock().unwrap_or_else(|p| p.into_inner()).clone() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn scoped<T>(&self, f: impl FnOnce() -> T) -> Result<T> {
        self.check_lost()?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v.or(o) {
            return Err(map_error(e));
        }
        self.check_lost()?;
        Ok(value)
    }

    fn buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            // Zero-sized bindings are invalid; an absent stream gets a dummy (one mat4).
            size: size.max(64).next_multiple_of(4),
            usage,
            mapped_at_creation: false,
        })
    }

    /// Uploads a primitive's static streams once.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when a stream exceeds the device's storage binding limit,
    /// [`GpuError::Backend`] / [`GpuError::DeviceLost`] on device errors.
    pub fn upload_mesh(&self, packed: &PackedMesh) -> Result<WgpuMesh> {
        let sizes = [
            16 * packed.base.len() as u64,
            4 * packed.influences.len() as u64,
            16 * packed.morph_deltas.len() as u64,
        ];
        if let Some(&big) = sizes.iter().find(|&&s| s > self.max_binding) {
            return Err(GpuError::InvalidInput(format!(
                "a static stream of {big} bytes exceeds the device's storage binding limit of {}",
                self.max_binding
            )));
        }
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        self.scoped(|| {
            let make = |label: &str, bytes: &[u8]| {
                let b = self.buffer(label, bytes.len() as u64, usage);
                if !bytes.is_empty() {
                    self.queue.write_buffer(&b, 0, bytes);
                }
                b
            };
            WgpuMesh {
                inner: Arc::new(MeshBuffers {
                    packed: packed.clone(),
                    base: make("sinew base vertices", bytemuck::cast_slice(&packed.base)),
                    influences: make("sinew influences", bytemuck::cast_slice(&packed.influences)),
                    morph_deltas: make(
                        "sinew morph deltas",
                        bytemuck::cast_slice(&packed.morph_deltas),
                    ),
                }),
            }
        })
    }

    /// Creates the buffers for `instance_count` instances of `mesh`, the output in its own
    /// buffer laid out by [`OutputFormat::default`].
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when `instance_count` is 0 or the output would exceed the
    /// device's storage binding limit (split the crowd into several batches).
    pub fn create_batch(&self, mesh: &WgpuMesh, instance_count: u32) -> Result<WgpuBatch> {
        let layout = OutputFormat::default().layout(mesh.packed(), instance_count);
        self.create_batch_with(mesh, layout, None)
    }

    /// Creates the buffers for `layout.instance_count` instances of `mesh` whose output is
    /// written as `layout` says: into a buffer of the skinner's (`output` = `None`; usage
    /// `VERTEX | STORAGE | COPY_SRC`, `layout.end()` bytes) or into the engine's `output`,
    /// which needs usage `STORAGE` (and `VERTEX` to draw from it, `COPY_SRC` for
    /// [`read_back`](Self::read_back)) and at least `layout.end()` bytes. Bytes of the
    /// buffer outside the layout's streams are never written.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when the layout does not suit the mesh or the buffer (see
    /// [`OutputLayout::validate`]), the engine's buffer lacks `STORAGE`, or a buffer would
    /// exceed the device's storage binding limit; [`GpuError::Backend`] if the layout's
    /// pipeline, made on its first use, fails to compile.
    pub fn create_batch_with(
        &self,
        mesh: &WgpuMesh,
        layout: OutputLayout,
        output: Option<wgpu::Buffer>,
    ) -> Result<WgpuBatch> {
        let packed = mesh.packed();
        if let Some(buffer) = &output {
            if !buffer.usage().contains(wgpu::BufferUsages::STORAGE) {
                return Err(GpuError::InvalidInput(format!(
                    "the engine's output buffer has usage {:?}, without STORAGE",
                    buffer.usage()
                )));
            }
        }
        let size = output
            .as_ref()
            .map_or(layout.end().next_multiple_of(4), |b| b.size());
        packed.check_batch(&layout, size, self.max_binding)?;
        let instance_count = layout.instance_count;
        let params = packed.params(&layout);
        let pipeline = self.pipeline(layout.shader_layout())?;
        self.scoped(|| {
            let params_buf = self.buffer(
                "sinew skinning params",
                std::mem::size_of::<super::Params>() as u64,
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            );
            self.queue
                .write_buffer(&params_buf, 0, bytemuck::bytes_of(&params));
            let input = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
            let joints = self.buffer(
                "sinew joint matrices",
                JOINT_MATRIX_BYTES as u64 * packed.joint_count as u64 * instance_count as u64,
                input,
            );
            let weights = self.buffer(
                "sinew morph weights",
                4 * packed.target_count as u64 * instance_count as u64,
                input,
            );
            let output = output.unwrap_or_else(|| {
                self.buffer(
                    "sinew skinned vertices",
                    size,
                    wgpu::BufferUsages::VERTEX
                        | wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_SRC,
                )
            });
            let m = &mesh.inner;
            fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
                wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                }
            }
            let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("sinew skinning"),
                layout: &self.layout,
                entries: &[
                    entry(0, &params_buf),
                    entry(1, &m.base),
                    entry(2, &m.influences),
                    entry(3, &m.morph_deltas),
                    entry(4, &joints),
                    entry(5, &weights),
                    entry(6, &output),
                ],
            });
            WgpuBatch {
                mesh: mesh.clone(),
                layout,
                active: instance_count,
                params: params_buf,
                joints,
                weights,
                output,
                bind_group,
                pipeline,
                staged: (None, None),
            }
        })
    }

    /// Uploads this frame's input of the first instances of `batch`: `joint_matrices` holds
    /// `joint_count` matrices per instance (instance-major, from [`compute_joint_matrices`](crate::compute_joint_matrices)),
    /// `morph_weights` holds `target_count` weights per instance, for as many instances as
    /// the batch should skin (at most its capacity). The same as
    /// [`begin_pose`](Self::begin_pose), writing [`WgpuBatch::pose_memory`], and
    /// [`finish_pose`](Self::finish_pose): two staged queue writes, which wgpu orders before
    /// the next submission, so this never waits for the GPU.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] on wrong lengths; [`GpuError::DeviceLost`] if the device is
    /// known to be lost.
    pub fn write_pose(
        &self,
        batch: &mut WgpuBatch,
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
    /// capacity): takes staging memory for their joint matrices and morph weights
    /// (`Queue::write_buffer_with`), which [`WgpuBatch::pose_memory`] then gives to write in
    /// place, and [`finish_pose`](Self::finish_pose) hands to the queue. Never waits for the
    /// GPU: wgpu copies the staging memory into the batch's buffers at the next submission,
    /// before its commands.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] when `instances` exceeds the batch's capacity;
    /// [`GpuError::DeviceLost`] if the device is known to be lost; [`GpuError::Backend`] if
    /// wgpu refuses the staging memory.
    pub fn begin_pose(&self, batch: &mut WgpuBatch, instances: u32) -> Result<()> {
        self.check_lost()?;
        if instances > batch.layout.instance_count {
            return Err(GpuError::InvalidInput(format!(
                "{instances} instances for a batch of {}",
                batch.layout.instance_count
            )));
        }
        if instances != batch.active {
            // The shader's bound (`Params::instance_count`): the last workgroup must not skin
            // instances past the active ones with poses they were not given.
            let at = std::mem::offset_of!(super::Params, instance_count) as u64;
            self.queue
                .write_buffer(&batch.params, at, bytemuck::bytes_of(&instances));
            batch.active = instances;
        }
        let packed = batch.mesh.packed();
        let n = instances as u64;
        let stage = |buffer: &wgpu::Buffer, bytes: u64| -> Result<_> {
            let Some(size) = wgpu::BufferSize::new(bytes) else {
                return Ok(None);
            };
            match self.queue.write_buffer_with(buffer, 0, size) {
                Some(view) => Ok(Some(view)),
                // wgpu reports why to the device's error handler or, for a lost device, to
                // its lost callback, which runs on the next poll.
                None => {
                    let _ = self.device.poll(wgpu::PollType::Poll);
                    self.check_lost()?;
                    Err(GpuError::Backend(format!(
                        "wgpu gave no staging memory for {bytes} bytes of pose"
                    )))
                }
            }
        };
        batch.staged = (
            stage(
                &batch.joints,
                JOINT_MATRIX_BYTES as u64 * packed.joint_count as u64 * n,
            )?,
            stage(&batch.weights, 4 * packed.target_count as u64 * n)?,
        );
        Ok(())
    }

    /// Hands the pose written since [`begin_pose`](Self::begin_pose) to the queue: its
    /// staging memory is copied into the batch's buffers at the next submission.
    pub fn finish_pose(&self, batch: &mut WgpuBatch) {
        // Dropping a `QueueWriteBufferView` schedules its copy.
        batch.staged = (None, None);
    }

    /// Records the skinning of every batch into `encoder`: one compute pass, one dispatch
    /// per batch (of its [`active_instances`](WgpuBatch::active_instances)). Submit the encoder before (or together with) the render pass that draws the
    /// output buffers; wgpu orders the storage writes before the vertex reads.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, batches: &[&WgpuBatch]) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("sinew skinning"),
            timestamp_writes: None,
        });
        let mut bound = None;
        for batch in batches {
            if batch.active == 0 {
                continue;
            }
            if bound != Some(batch.pipeline.0) {
                pass.set_pipeline(&batch.pipeline.1);
                bound = Some(batch.pipeline.0);
            }
            let (x, y) =
                dispatch_size(batch.mesh.packed().vertex_count as u64 * batch.active as u64);
            pass.set_bind_group(0, &batch.bind_group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        }
    }

    /// Encodes and submits the skinning of `batches` (one submit), without waiting; see
    /// [`wait`](Self::wait).
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] / [`GpuError::Backend`] on device errors.
    pub fn skin(&self, batches: &[&WgpuBatch]) -> Result<wgpu::SubmissionIndex> {
        self.scoped(|| {
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("sinew skinning"),
                });
            self.encode(&mut encoder, batches);
            self.queue.submit([encoder.finish()])
        })
    }

    /// Blocks until all submitted work has finished.
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] when the device was lost, [`GpuError::Backend`] on a timeout.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Backend(e.to_string()))?;
        self.check_lost()
    }

    /// Copies `batch`'s output back to the CPU (waits for the GPU). For tests and tools; an
    /// engine's output buffer needs usage `COPY_SRC` for it.
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] / [`GpuError::Backend`] when the copy or mapping fails.
    pub fn read_back(&self, batch: &WgpuBatch) -> Result<ReadBack> {
        // Only the layout's bytes are copied; the unpacked layout then starts at 0.
        let start = batch.layout.base_offset;
        let size = batch.layout.end() - start;
        let layout = OutputLayout {
            base_offset: 0,
            ..batch.layout
        };
        if !batch.output.usage().contains(wgpu::BufferUsages::COPY_SRC) {
            return Err(GpuError::InvalidInput(
                "the output buffer has no COPY_SRC usage to read it back".into(),
            ));
        }
        let staging = self.scoped(|| {
            let staging = self.buffer(
                "sinew read-back",
                size,
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            );
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("sinew read-back"),
                });
            encoder.copy_buffer_to_buffer(&batch.output, start, &staging, 0, size);
            self.queue.submit([encoder.finish()]);
            staging
        })?;
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, ..size, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::DeviceLost(format!("mapping failed: {e}"))),
            Err(_) => return Err(GpuError::DeviceLost("mapping never completed".into())),
        }
        let result = {
            let view = staging
                .get_mapped_range(..size)
                .map_err(|e| GpuError::Backend(e.to_string()))?;
            layout.unpack(&view)
        };
        staging.unmap();
        result
    }
}

impl GpuSkinningBackend for WgpuSkinner {
    type Mesh = WgpuMesh;
    type Batch = WgpuBatch;
    type Buffer = wgpu::Buffer;
    type EngineBuffer = wgpu::Buffer;

    fn describe(&self) -> String {
        format!("wgpu ({})", self.adapter_name())
    }

    fn packed(mesh: &WgpuMesh) -> &PackedMesh {
        mesh.packed()
    }

    fn upload_mesh(&mut self, packed: &PackedMesh) -> Result<WgpuMesh> {
        WgpuSkinner::upload_mesh(self, packed)
    }

    fn create_batch_with(
        &mut self,
        mesh: &WgpuMesh,
        layout: OutputLayout,
        output: Option<wgpu::Buffer>,
    ) -> Result<WgpuBatch> {
        WgpuSkinner::create_batch_with(self, mesh, layout, output)
    }

    fn output_buffer(batch: &WgpuBatch) -> wgpu::Buffer {
        batch.output.clone()
    }

    fn max_binding_size(&self) -> u64 {
        self.max_binding
    }

    fn begin_pose(&mut self, batch: &mut WgpuBatch, instances: u32) -> Result<()> {
        WgpuSkinner::begin_pose(self, batch, instances)
    }

    fn pose_memory(batch: &mut WgpuBatch) -> Result<PoseMemory<'_>> {
        batch.pose_memory()
    }

    fn finish_pose(&mut self, batch: &mut WgpuBatch) {
        WgpuSkinner::finish_pose(self, batch)
    }

    fn write_pose(
        &mut self,
        batch: &mut WgpuBatch,
        joint_matrices: &[Mat4],
        morph_weights: &[f32],
    ) -> Result<()> {
        WgpuSkinner::write_pose(self, batch, joint_matrices, morph_weights)
    }

    fn submit(&mut self, batches: &[&WgpuBatch]) -> Result<()> {
        self.skin(batches).map(drop)
    }

    fn wait(&mut self) -> Result<()> {
        WgpuSkinner::wait(self)
    }

    fn read_back(&mut self, batch: &WgpuBatch) -> Result<ReadBack> {
        WgpuSkinner::read_back(self, batch)
    }
}

impl super::GpuSkinningSystem<WgpuSkinner> {
    /// Records the dispatches of every batch into the engine's `encoder` (one compute pass);
    /// call it after [`prepare`](Self::prepare), and submit the encoder before or with the
    /// render pass that draws the outputs.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        let batches = self.backend_batches();
        if !batches.is_empty() {
            self.backend().encode(encoder, &batches);
        }
    }
}
