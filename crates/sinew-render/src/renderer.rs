//! [`Renderer`]: pipelines on a caller's wgpu device, recording one [`Frame`] into the
//! caller's command encoder and colour target.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use sinew_gltf::GltfAsset;
use sinew_scene::{AlphaMode, Material};

use crate::cpu_source::{Draw, Topology};
use crate::gpu_source::{instance_records, BatchUniform, GpuBatch, StaticKey, StaticStreams};
use crate::lines::{line_vertices, Line};
use crate::material::{self, Materials, White};
use crate::pipeline::{Layouts, Pipelines, Target, DEPTH};
use crate::{wgpu, RenderError, View};

/// The globals uniform of the shader (group 0).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GlobalsUniform {
    view_projection: [f32; 16],
    eye: [f32; 4],
    light: [f32; 4],
}

/// The background of the pictures `sinew render` makes, in linear values (the targets are
/// sRGB): a dark grey-blue.
pub const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.02,
    g: 0.022,
    b: 0.028,
    a: 1.0,
};

/// What one [`Renderer::render`] draws.
#[derive(Clone, Copy)]
pub struct Frame<'a> {
    /// The camera.
    pub view: View,
    /// The materials `draws` and `batches` name (one asset's, from [`Renderer::materials`]).
    pub materials: &'a Materials,
    /// The CPU vertex source: world-space primitives (see [`gather`](crate::gather)).
    pub draws: &'a [Draw],
    /// The GPU vertex source: batches of the GPU skinning system drawn in place (see
    /// [`gpu_batches`](crate::gpu_batches)).
    pub batches: &'a [GpuBatch],
    /// Debug lines, drawn over everything (see [`skeleton_lines`](crate::skeleton_lines)).
    pub lines: &'a [Line],
    /// What the target is cleared to first.
    pub clear: wgpu::Color,
}

impl<'a> Frame<'a> {
    /// A frame of nothing seen by `view`, on the [`BACKGROUND`]: set the fields to draw.
    pub fn new(view: View, materials: &'a Materials) -> Self {
        Self {
            view,
            materials,
            draws: &[],
            batches: &[],
            lines: &[],
            clear: BACKGROUND,
        }
    }
}

/// A rectangle of a render target in pixels, from its top-left corner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Viewport {
    /// Left edge.
    pub x: u32,
    /// Top edge.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Viewport {
    /// The part of it inside a target of `size`; `None` when that is empty.
    pub fn clamped(self, size: (u32, u32)) -> Option<Self> {
        let x = self.x.min(size.0);
        let y = self.y.min(size.1);
        let width = self.width.min(size.0 - x);
        let height = self.height.min(size.1 - y);
        (width > 0 && height > 0).then_some(Self {
            x,
            y,
            width,
            height,
        })
    }
}

/// The multisampled colour and the depth textures, for one target size.
struct Attachments {
    size: (u32, u32),
    /// `None` when drawing single-sampled straight into the target.
    color: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
}

/// A buffer reused frame after frame, replaced by a larger one when needed.
struct Reused {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
}

impl Reused {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self {
            label,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            buffer: None,
        }
    }

    /// The buffer, holding `bytes` from byte 0 once the queue's next submission starts.
    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) -> &wgpu::Buffer {
        let needed = (bytes.len() as u64).max(4).next_multiple_of(4);
        if self.buffer.as_ref().is_none_or(|b| b.size() < needed) {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: needed.next_power_of_two().max(256),
                usage: self.usage,
                mapped_at_creation: false,
            }));
        }
        let buffer = self.buffer.as_ref().expect("made above");
        if !bytes.is_empty() {
            queue.write_buffer(buffer, 0, bytes);
        }
        buffer
    }
}

/// Static streams of GPU-skinned primitives not drawn for this many frames are dropped.
const STATIC_STREAMS_KEPT_FRAMES: u64 = 120;

/// sinew's preview renderer on a wgpu device: base colour (factor × `COLOR_0` × texture, with
/// `KHR_texture_transform` and the glTF sampler), alpha modes (`MASK` cut out, `BLEND`
/// blended after the opaque ones), emissive, a Lambert light from above the camera, depth,
/// both faces lit; debug lines over it. A preview, not a PBR renderer: metal, roughness,
/// normal and occlusion maps and punctual lights are not drawn.
///
/// A frame: [`gather`](crate::gather) (CPU source) and/or
/// [`gpu_batches`](crate::gpu_batches) (GPU source), a [`View`], then
/// [`render`](Self::render) into the engine's encoder and target view, then the engine's own
/// passes (e.g. egui) and its submission. Offscreen pictures: [`Offscreen`](crate::Offscreen).
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    /// The first error wgpu reported outside a call's result, on a device the renderer made.
    errors: Option<Arc<Mutex<Option<String>>>>,
    target: Target,
    layouts: Layouts,
    pipelines: Pipelines,
    white: White,
    globals: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    /// Unlit white: the debug lines' material.
    overlay_material: wgpu::BindGroup,
    attachments: Option<Attachments>,
    vertices: Reused,
    indices: Reused,
    line_buffer: Reused,
    statics: HashMap<StaticKey, StaticStreams>,
    frame: u64,
}

impl Renderer {
    /// A renderer on the caller's device and queue, drawing into colour targets of `format`
    /// with `sample_count` samples a pixel (1, or 4 where the adapter's
    /// `get_texture_format_features(format)` supports it; the renderer resolves into the
    /// target). Errors wgpu raises go to the device's own error handler.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        format: wgpu::TextureFormat,
        sample_count: u32,
    ) -> Self {
        let target = Target {
            format,
            samples: sample_count.max(1),
        };
        let layouts = Layouts::new(device);
        let pipelines = Pipelines::new(device, &layouts, target);
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<GlobalsUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layouts.globals,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let white = White::new(device, queue);
        let unlit = Material {
            unlit: true,
            ..Material::default()
        };
        let overlay_material = material::bind_group(
            device,
            queue,
            &layouts.material,
            &material::uniform(&unlit),
            &white.view,
            &white.sampler,
        );
        Self {
            device: device.clone(),
            queue: queue.clone(),
            adapter: String::new(),
            errors: None,
            target,
            layouts,
            pipelines,
            white,
            globals,
            globals_group,
            overlay_material,
            attachments: None,
            vertices: Reused::new("frame vertices", wgpu::BufferUsages::VERTEX),
            indices: Reused::new("frame indices", wgpu::BufferUsages::INDEX),
            line_buffer: Reused::new("debug lines", wgpu::BufferUsages::VERTEX),
            statics: HashMap::new(),
            frame: 0,
        }
    }

    /// A renderer on a device of its own, on the first Vulkan adapter (Mesa's lavapipe will
    /// do): sRGB RGBA8 targets, 4 samples a pixel where supported. wgpu's errors outside a
    /// call's result are kept for [`check`](Self::check) instead of wgpu's default panic.
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`] without a Vulkan driver, [`RenderError::Device`] when the
    /// device cannot be made.
    pub fn headless() -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let limits = wgpu::Limits::default().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sinew render"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        // wgpu's default handler panics on a validation or out-of-memory error; keep the first
        // one instead, for `check` to return.
        let errors = Arc::new(Mutex::new(None));
        let slot = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = slot.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let samples = if adapter
            .get_texture_format_features(format)
            .flags
            .sample_count_supported(4)
        {
            4
        } else {
            1
        };
        let mut renderer = Self::new(&device, &queue, format, samples);
        renderer.adapter = adapter.get_info().name;
        renderer.errors = Some(errors);
        renderer.check()?;
        Ok(renderer)
    }

    /// The sample count a window on `adapter` should ask for in [`new`](Self::new): 4 where
    /// the adapter can multisample `format`, except on a CPU adapter (Mesa's lavapipe), where
    /// 4× MSAA at 1280×720 costs some 50 ms a frame (`benches/crowd_frame.rs`); else 1.
    /// ([`headless`](Self::headless) pictures always take 4 where supported.)
    pub fn sample_count_for(adapter: &wgpu::Adapter, format: wgpu::TextureFormat) -> u32 {
        let cpu = adapter.get_info().device_type == wgpu::DeviceType::Cpu;
        let four = adapter
            .get_texture_format_features(format)
            .flags
            .sample_count_supported(4);
        if four && !cpu {
            4
        } else {
            1
        }
    }

    /// The device it draws with.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue its uploads go to.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The adapter's name for a [`headless`](Self::headless) renderer; empty on a caller's
    /// device.
    pub fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// The colour targets' format.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.target.format
    }

    /// Samples a pixel.
    pub fn sample_count(&self) -> u32 {
        self.target.samples
    }

    /// The first error wgpu reported since the last call (a buffer larger than the device
    /// allows, out of memory, …) on a [`headless`](Self::headless) renderer's device; always
    /// `Ok` on a caller's device, whose own handler gets them.
    ///
    /// # Errors
    /// [`RenderError::Device`] with wgpu's message, reported once.
    pub fn check(&self) -> Result<(), RenderError> {
        let Some(errors) = &self.errors else {
            return Ok(());
        };
        match errors.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(e) => Err(RenderError::Device(e)),
            None => Ok(()),
        }
    }

    /// `asset`'s materials on this device: each texture decoded once; an image that does
    /// not decode leaves its materials untextured, with a warning in
    /// [`Materials::warnings`].
    pub fn materials(&self, asset: &GltfAsset) -> Materials {
        material::load(
            &self.device,
            &self.queue,
            &self.layouts.material,
            &self.white,
            asset,
        )
    }

    /// Records `frame` into `encoder` as one render pass drawing into `target` (a view of a
    /// texture of this renderer's [`format`](Self::format), `size` pixels, usage
    /// `RENDER_ATTACHMENT`): cleared, then opaque primitives (CPU source, then GPU
    /// batches), blended ones, and the debug lines. The frame's uploads go through the queue
    /// and land before the next submission: submit the encoder before the next `render`.
    ///
    /// GPU batches must be skinned before the draw reads them: record the skinning system's
    /// compute pass (`GpuSkinningSystem::encode`) into the same encoder first, or submit it
    /// earlier on the same queue.
    ///
    /// # Errors
    /// [`RenderError::Input`] for a GPU batch whose buffer or layout the shader cannot read.
    pub fn render(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        frame: &Frame,
    ) -> Result<(), RenderError> {
        let whole = Viewport {
            x: 0,
            y: 0,
            width: size.0,
            height: size.1,
        };
        self.render_viewport(encoder, target, size, whole, frame)
    }

    /// [`render`](Self::render) into the `viewport` part of the target only (the scene's
    /// part of a window beside a panel): the whole target is cleared, the frame is drawn
    /// inside the rectangle (clamped to the target), the view's projection fills it (give the
    /// view the viewport's aspect ratio).
    ///
    /// # Errors
    /// As [`render`](Self::render).
    pub fn render_viewport(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        viewport: Viewport,
        frame: &Frame,
    ) -> Result<(), RenderError> {
        self.frame += 1;
        let globals = GlobalsUniform {
            view_projection: frame.view.view_projection.to_cols_array(),
            eye: frame.view.eye.extend(1.0).to_array(),
            light: frame.view.light.extend(0.0).to_array(),
        };
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        let batches = self.prepare_batches(frame)?;
        let ranges = self.upload_draws(frame.draws);
        let lines = line_vertices(frame.lines);
        self.line_buffer
            .write(&self.device, &self.queue, bytemuck::cast_slice(&lines));
        self.ensure_attachments(size);
        let attachments = self.attachments.as_ref().expect("made above");
        let (view, resolve_target) = match &attachments.color {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("sinew render"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(frame.clear),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &attachments.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let Some(viewport) = viewport.clamped(size) else {
            return Ok(()); // nothing of the target to draw in
        };
        let Viewport {
            x,
            y,
            width,
            height,
        } = viewport;
        pass.set_viewport(x as f32, y as f32, width as f32, height as f32, 0.0, 1.0);
        pass.set_scissor_rect(x, y, width, height);
        pass.set_bind_group(0, &self.globals_group, &[]);
        // Opaque and masked first, blended after them (unsorted: a preview).
        for blended in [false, true] {
            self.draw_cpu(&mut pass, frame, &ranges, blended);
            self.draw_batches(&mut pass, frame, &batches, blended);
        }
        if !lines.is_empty() {
            pass.set_pipeline(&self.pipelines.overlay);
            pass.set_bind_group(1, &self.overlay_material, &[]);
            let buffer = self.line_buffer.buffer.as_ref().expect("written above");
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..lines.len() as u32, 0..1);
        }
        drop(pass);
        let frame_now = self.frame;
        self.statics
            .retain(|_, s| frame_now - s.last_used < STATIC_STREAMS_KEPT_FRAMES);
        Ok(())
    }

    /// Every draw's vertices and indices in one buffer each; per draw its base vertex and
    /// index range.
    fn upload_draws(&mut self, draws: &[Draw]) -> Vec<(i32, std::ops::Range<u32>)> {
        let mut vertices = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut ranges = Vec::with_capacity(draws.len());
        for d in draws {
            let (base, first) = (vertices.len() as i32, indices.len() as u32);
            vertices.extend_from_slice(&d.vertices);
            indices.extend_from_slice(&d.indices);
            ranges.push((base, first..indices.len() as u32));
        }
        self.vertices
            .write(&self.device, &self.queue, bytemuck::cast_slice(&vertices));
        self.indices
            .write(&self.device, &self.queue, bytemuck::cast_slice(&indices));
        ranges
    }

    /// Draws the CPU source's primitives that are (or are not) blended.
    fn draw_cpu(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        frame: &Frame,
        ranges: &[(i32, std::ops::Range<u32>)],
        blended: bool,
    ) {
        let (Some(vertices), Some(indices)) = (&self.vertices.buffer, &self.indices.buffer) else {
            return;
        };
        let mut bound = false;
        for (d, (base, range)) in frame.draws.iter().zip(ranges) {
            let (group, mode) = frame.materials.get(d.material);
            let is_blend = *mode == AlphaMode::Blend && d.topology == Topology::Triangles;
            if is_blend != blended || range.is_empty() {
                continue;
            }
            if !bound {
                pass.set_vertex_buffer(0, vertices.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                bound = true;
            }
            pass.set_pipeline(self.pipelines.cpu.get(is_blend, d.topology));
            pass.set_bind_group(1, group, &[]);
            pass.draw_indexed(range.clone(), *base, 0..1);
        }
    }

    /// Draws the GPU batches that are (or are not) blended: one indexed draw per batch, the
    /// instance index selecting the instance's vertices in the output buffer.
    fn draw_batches(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        frame: &Frame,
        batches: &[(StaticKey, wgpu::BindGroup, u32)],
        blended: bool,
    ) {
        for (batch, (key, group, instances)) in frame.batches.iter().zip(batches) {
            let Some(streams) = self.statics.get(key) else {
                continue;
            };
            let (material, mode) = frame.materials.get(batch.material);
            let is_blend = *mode == AlphaMode::Blend && streams.topology == Topology::Triangles;
            if is_blend != blended || streams.index_count == 0 || *instances == 0 {
                continue;
            }
            pass.set_pipeline(self.pipelines.skinned.get(is_blend, streams.topology));
            pass.set_bind_group(1, material, &[]);
            pass.set_bind_group(2, group, &[]);
            pass.set_vertex_buffer(0, streams.vertices.slice(..));
            pass.set_index_buffer(streams.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..streams.index_count, 0, 0..*instances);
        }
    }

    /// Per GPU batch of `frame`: its static streams (uploaded the first time), and a bind
    /// group of its layout uniform, instance matrices and output buffer.
    fn prepare_batches(
        &mut self,
        frame: &Frame,
    ) -> Result<Vec<(StaticKey, wgpu::BindGroup, u32)>, RenderError> {
        let max_binding = self.device.limits().max_storage_buffer_binding_size;
        let mut prepared = Vec::with_capacity(frame.batches.len());
        for batch in frame.batches {
            if batch.buffer.size() > max_binding || batch.layout.end() > batch.buffer.size() {
                return Err(RenderError::Input(format!(
                    "GPU batch of {} bytes (layout ending at byte {}): more than the buffer, or \
                     than the device binds as one storage buffer ({max_binding})",
                    batch.buffer.size(),
                    batch.layout.end()
                )));
            }
            let uniform = BatchUniform::new(&batch.layout)?;
            let key = StaticStreams::key(batch);
            let frame_now = self.frame;
            match self.statics.get_mut(&key) {
                Some(streams) => streams.last_used = frame_now,
                None => {
                    let material = batch
                        .material
                        .and_then(|m| frame.materials.gltf_materials().get(m));
                    if let Some(streams) =
                        StaticStreams::upload(&self.device, &self.queue, batch, material, frame_now)
                    {
                        self.statics.insert(key, streams);
                    }
                }
            }
            let instances = (batch.models.len() as u32).min(batch.layout.instance_count);
            let records = instance_records(&batch.models[..instances as usize]);
            let buffer = |label, bytes: &[u8], usage| {
                let b = self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: (bytes.len() as u64).max(256),
                    usage: usage | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                self.queue.write_buffer(&b, 0, bytes);
                b
            };
            let layout = buffer(
                "GPU batch layout",
                bytemuck::bytes_of(&uniform),
                wgpu::BufferUsages::UNIFORM,
            );
            let models = buffer(
                "GPU batch instances",
                bytemuck::cast_slice(&records),
                wgpu::BufferUsages::STORAGE,
            );
            let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("GPU batch"),
                layout: &self.layouts.batch,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: layout.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: models.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: batch.buffer.as_entire_binding(),
                    },
                ],
            });
            prepared.push((key, group, instances));
        }
        Ok(prepared)
    }

    /// Makes the multisampled colour and depth textures for `size` when it changed.
    fn ensure_attachments(&mut self, size: (u32, u32)) {
        if self.attachments.as_ref().is_some_and(|a| a.size == size) {
            return;
        }
        let texture = |label, format, usage| {
            self.device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width: size.0.max(1),
                        height: size.1.max(1),
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: self.target.samples,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let color = (self.target.samples > 1).then(|| {
            texture(
                "colour (multisampled)",
                self.target.format,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
        });
        let depth = texture("depth", DEPTH, wgpu::TextureUsages::RENDER_ATTACHMENT);
        self.attachments = Some(Attachments { size, color, depth });
    }
}
