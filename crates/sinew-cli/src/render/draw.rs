//! The wgpu side of `sinew render`: pipelines, materials (uniforms, decoded base colour
//! textures with their glTF samplers) and one tile drawn and read back at a time.

use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use sinew_gltf::GltfAsset;
use sinew_scene::{AlphaMode, ImageSource, Material};
use sinew_skinning::gpu::wgpu;

use super::{Draw, Topology, Vertex, View};

/// The shader of every pipeline (WGSL).
const SHADER: &str = include_str!("preview.wgsl");

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GlobalsUniform {
    view_projection: [f32; 16],
    eye: [f32; 4],
    light: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    base_color: [f32; 4],
    emissive: [f32; 4],
    params: [f32; 4],
}

/// The device, pipelines and per-material bind groups; draws one tile at a time.
pub(super) struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The adapter's name.
    pub(super) adapter: String,
    /// The first error wgpu reported outside a call's result (see [`Renderer::check`]).
    error: Arc<Mutex<Option<String>>>,
    size: (u32, u32),
    globals: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    /// One per asset material, then one for the default material.
    materials: Vec<(wgpu::BindGroup, AlphaMode)>,
    opaque: [wgpu::RenderPipeline; 3],
    blended: wgpu::RenderPipeline,
    /// What the pass draws into: the multisampled texture, or `target` itself.
    color: wgpu::TextureView,
    /// `target`'s view when `color` is multisampled (the pass resolves into it).
    resolve: Option<wgpu::TextureView>,
    /// The single-sampled tile, copied to `staging`.
    target: wgpu::Texture,
    depth: wgpu::TextureView,
    /// The tile read back, `row` bytes a line (the copy's alignment).
    staging: wgpu::Buffer,
    row: u32,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

impl Renderer {
    /// A device on the first Vulkan adapter, pipelines for `size` tiles, and one bind group
    /// per material of `asset` (and one for the default material).
    pub(super) fn new(asset: &GltfAsset, size: (u32, u32)) -> Result<Self, String> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| format!("render: no GPU adapter ({e}); install a Vulkan driver (e.g. Mesa's lavapipe: mesa-vulkan-drivers)"))?;
        let name = adapter.get_info().name;
        let limits = wgpu::Limits::default().using_resolution(adapter.limits());
        let max_texture = limits.max_texture_dimension_2d;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sinew render"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| format!("render: {e}"))?;
        // wgpu's default handler panics on a validation or out-of-memory error; keep the first
        // one instead, for `check` to return.
        let error = Arc::new(Mutex::new(None));
        let slot = error.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = slot.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));
        if size.0 > max_texture || size.1 > max_texture {
            return Err(format!(
                "--size: {}x{} is larger than this device's {max_texture}-pixel textures",
                size.0, size.1
            ));
        }
        let samples = if adapter
            .get_texture_format_features(FORMAT)
            .flags
            .sample_count_supported(4)
        {
            4
        } else {
            1
        };

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sinew render"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniform = |binding, visibility| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[uniform(0, wgpu::ShaderStages::VERTEX_FRAGMENT)],
        });
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                uniform(0, wgpu::ShaderStages::FRAGMENT),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sinew render"),
            bind_group_layouts: &[Some(&globals_layout), Some(&material_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2
        ];
        let pipeline = |topology, blend: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("sinew render"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(!blend),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: FORMAT,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let opaque = [
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::PrimitiveTopology::LineList,
            wgpu::PrimitiveTopology::PointList,
        ]
        .map(|t| pipeline(t, false));
        let blended = pipeline(wgpu::PrimitiveTopology::TriangleList, true);

        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<GlobalsUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });

        // Textures decoded once per glTF texture the materials use; a white texel for none.
        let white = upload_texture(
            &device,
            &queue,
            &image::RgbaImage::from_pixel(1, 1, image::Rgba([255; 4])),
        );
        let white_sampler = device.create_sampler(&Default::default());
        // Per glTF texture: not tried yet (`None`), or loaded (`Some(None)` when it failed, so
        // that a bad image is decoded and reported once however many materials use it).
        type Loaded = Option<(wgpu::TextureView, wgpu::Sampler)>;
        let mut textures: Vec<Option<Loaded>> = (0..asset.textures.len()).map(|_| None).collect();
        let defaults = [Material::default()];
        let mut materials = Vec::with_capacity(asset.materials.len() + 1);
        for (m, material) in asset.materials.iter().chain(&defaults).enumerate() {
            let (base_color, texture) = super::base_color(material);
            let texture = texture.and_then(|t| {
                let slot = textures.get_mut(t.texture)?;
                slot.get_or_insert_with(|| {
                    load_texture(&device, &queue, asset, t.texture, max_texture)
                        .map_err(|e| eprintln!("warning: materials[{m}]: {e}; drawn without it"))
                        .ok()
                })
                .as_ref()
            });
            let (view, sampler) = match texture {
                Some((view, sampler)) => (view, sampler),
                None => (&white, &white_sampler),
            };
            let cutoff = match material.alpha_mode {
                AlphaMode::Mask => material.alpha_cutoff,
                _ => -1.0,
            };
            let opaque = f32::from(u8::from(material.alpha_mode != AlphaMode::Blend));
            let uniform = MaterialUniform {
                base_color,
                emissive: [
                    material.emissive_factor[0],
                    material.emissive_factor[1],
                    material.emissive_factor[2],
                    0.0,
                ],
                params: [cutoff, f32::from(u8::from(material.unlit)), opaque, 0.0],
            };
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("material"),
                size: std::mem::size_of::<MaterialUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&buffer, 0, bytemuck::bytes_of(&uniform));
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("material"),
                layout: &material_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            });
            materials.push((group, material.alpha_mode));
        }

        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: size.0,
                    height: size.1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let target_usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let target = texture("tile", FORMAT, 1, target_usage);
        let (color, resolve) = if samples > 1 {
            let msaa = texture(
                "tile (multisampled)",
                FORMAT,
                samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            );
            (
                msaa.create_view(&Default::default()),
                Some(target.create_view(&Default::default())),
            )
        } else {
            (target.create_view(&Default::default()), None)
        };
        let row = (4 * size.0).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tile read-back"),
            size: u64::from(row) * u64::from(size.1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let depth = texture(
            "depth",
            DEPTH,
            samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let renderer = Self {
            device,
            queue,
            adapter: name,
            error,
            size,
            globals,
            globals_group,
            materials,
            opaque,
            blended,
            color,
            resolve,
            target,
            depth,
            staging,
            row,
        };
        renderer.check()?;
        Ok(renderer)
    }

    /// Draws one tile and reads it back.
    pub(super) fn draw(&mut self, draws: &[Draw], view: &View) -> Result<image::RgbaImage, String> {
        let globals = GlobalsUniform {
            view_projection: view.view_projection.to_cols_array(),
            eye: view.eye.extend(1.0).to_array(),
            light: view.light.extend(0.0).to_array(),
        };
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        // All vertices and indices of the frame in one buffer each.
        let mut vertices: Vec<Vertex> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut ranges = Vec::with_capacity(draws.len());
        for d in draws {
            let (base, first) = (vertices.len() as i32, indices.len() as u32);
            vertices.extend_from_slice(&d.vertices);
            indices.extend_from_slice(&d.indices);
            ranges.push((base, first..indices.len() as u32));
        }
        let buffer = |contents: &[u8], usage| {
            let b = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("frame"),
                size: (contents.len() as u64).max(4).next_multiple_of(4),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.queue.write_buffer(&b, 0, contents);
            b
        };
        let vertex_buffer = buffer(bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX);
        let index_buffer = buffer(bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX);

        let ((width, height), row, staging) = (self.size, self.row, &self.staging);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("tile"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color,
                    depth_slice: None,
                    resolve_target: self.resolve.as_ref(),
                    ops: wgpu::Operations {
                        // Linear values (the target is sRGB): a dark grey-blue.
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: 0.02,
                            g: 0.022,
                            b: 0.028,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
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
            pass.set_bind_group(0, &self.globals_group, &[]);
            pass.set_vertex_buffer(0, vertex_buffer.slice(..));
            pass.set_index_buffer(index_buffer.slice(..), wgpu::IndexFormat::Uint32);
            let default_material = self.materials.len() - 1;
            // Opaque and masked first, blended after them (unsorted: a preview).
            for blended in [false, true] {
                for (d, (base, range)) in draws.iter().zip(&ranges) {
                    let m = d
                        .material
                        .filter(|&m| m < default_material)
                        .unwrap_or(default_material);
                    let (group, mode) = &self.materials[m];
                    let is_blend = *mode == AlphaMode::Blend && d.topology == Topology::Triangles;
                    if is_blend != blended || range.is_empty() {
                        continue;
                    }
                    let pipeline = match (is_blend, d.topology) {
                        (true, _) => &self.blended,
                        (false, Topology::Triangles) => &self.opaque[0],
                        (false, Topology::Lines) => &self.opaque[1],
                        (false, Topology::Points) => &self.opaque[2],
                    };
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(1, group, &[]);
                    pass.draw_indexed(range.clone(), *base, 0..1);
                }
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| format!("render: {e}"))?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(format!("render: reading the tile back: {e}")),
            Err(_) => return Err("render: reading the tile back never completed".into()),
        }
        let mut tile = image::RgbaImage::new(width, height);
        {
            let mapped = staging
                .get_mapped_range(..)
                .map_err(|e| format!("render: {e}"))?;
            for (y, line) in mapped.chunks_exact(row as usize).enumerate() {
                for (x, px) in line[..4 * width as usize].chunks_exact(4).enumerate() {
                    tile.put_pixel(
                        x as u32,
                        y as u32,
                        image::Rgba([px[0], px[1], px[2], px[3]]),
                    );
                }
            }
        }
        staging.unmap();
        self.check()?;
        Ok(tile)
    }

    /// The first error wgpu reported since the device was made (a buffer larger than the
    /// device allows, out of memory, …), as this command's error.
    fn check(&self) -> Result<(), String> {
        match self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(e) => Err(format!("render: {e}")),
            None => Ok(()),
        }
    }
}

/// The largest texture image decoded: 8,192 pixels a side, 256 MiB of decoder memory.
const MAX_IMAGE_SIDE: u32 = 8192;
const MAX_IMAGE_BYTES: u64 = 256 << 20;

/// Decodes `textures[index]`'s image and uploads it with the glTF sampler's filters and
/// wrapping (§3.8.4; no mipmaps, so minification filters use their base level).
fn load_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    asset: &GltfAsset,
    index: usize,
    max_size: u32,
) -> Result<(wgpu::TextureView, wgpu::Sampler), String> {
    let texture = &asset.textures[index];
    let source = texture
        .source
        .ok_or_else(|| format!("textures[{index}] has no source image"))?;
    let image = asset
        .images
        .get(source)
        .ok_or_else(|| format!("textures[{index}]: no images[{source}]"))?;
    let bytes = match &image.source {
        ImageSource::Bytes(bytes) => bytes,
        ImageSource::Uri(uri) => return Err(format!("images[{source}] ({uri}) was not loaded")),
    };
    let mut decoded = decode_image(bytes, source)?;
    if decoded.width() > max_size || decoded.height() > max_size {
        let scale = max_size as f32 / decoded.width().max(decoded.height()) as f32;
        let (w, h) = (
            ((decoded.width() as f32 * scale) as u32).max(1),
            ((decoded.height() as f32 * scale) as u32).max(1),
        );
        decoded = image::imageops::resize(&decoded, w, h, image::imageops::FilterType::Triangle);
    }
    let view = upload_texture(device, queue, &decoded);
    let sampler = asset
        .samplers
        .get(texture.sampler.unwrap_or(usize::MAX))
        .copied()
        .unwrap_or_default();
    let address = |wrap: u32| match wrap {
        33071 => wgpu::AddressMode::ClampToEdge,
        33648 => wgpu::AddressMode::MirrorRepeat,
        _ => wgpu::AddressMode::Repeat,
    };
    // 9728 NEAREST and the NEAREST_MIPMAP_* minifications sample the nearest texel.
    let filter = |f: Option<u32>| match f {
        Some(9728 | 9984 | 9986) => wgpu::FilterMode::Nearest,
        _ => wgpu::FilterMode::Linear,
    };
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("base colour"),
        address_mode_u: address(sampler.wrap_s),
        address_mode_v: address(sampler.wrap_t),
        mag_filter: filter(sampler.mag_filter),
        min_filter: filter(sampler.min_filter),
        ..Default::default()
    });
    Ok((view, sampler))
}

/// Decodes `images[source]`'s bytes to RGBA8, within [`MAX_IMAGE_SIDE`] and
/// [`MAX_IMAGE_BYTES`]: a hostile header cannot make the decoder allocate gigabytes.
fn decode_image(bytes: &[u8], source: usize) -> Result<image::RgbaImage, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("images[{source}]: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_BYTES);
    reader.limits(limits);
    Ok(reader
        .decode()
        .map_err(|e| format!("images[{source}]: {e}"))?
        .to_rgba8())
}

/// An sRGB RGBA8 texture holding `image`.
fn upload_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    image: &image::RgbaImage,
) -> wgpu::TextureView {
    let size = wgpu::Extent3d {
        width: image.width(),
        height: image.height(),
        depth_or_array_layers: 1,
    };
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("base colour"),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        // glTF base colour textures are sRGB (§3.9.2).
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        image.as_raw(),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * image.width()),
            rows_per_image: Some(image.height()),
        },
        size,
    );
    texture.create_view(&Default::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CRC-32 (ISO-HDLC, as PNG chunks use), bit by bit: enough for a test.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// A 2×2 PNG, and the same with its header claiming `width`×`height` (CRC fixed).
    fn png(size: Option<(u32, u32)>) -> Vec<u8> {
        let mut bytes = Vec::new();
        image::RgbaImage::from_pixel(2, 2, image::Rgba([200, 100, 50, 255]))
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        if let Some((w, h)) = size {
            // Signature (8), IHDR length (4), "IHDR" (4), width, height, …, CRC over type + data.
            bytes[16..20].copy_from_slice(&w.to_be_bytes());
            bytes[20..24].copy_from_slice(&h.to_be_bytes());
            let crc = crc32(&bytes[12..29]);
            bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        }
        bytes
    }

    #[test]
    fn images_decode_within_bounds() {
        let small = decode_image(&png(None), 0).unwrap();
        assert_eq!(small.dimensions(), (2, 2));
        assert_eq!(small.get_pixel(1, 1).0, [200, 100, 50, 255]);
        // A header claiming 100,000 × 100,000 pixels (40 GB of RGBA) is refused before any
        // allocation, with the image named.
        let huge = decode_image(&png(Some((100_000, 100_000))), 3).unwrap_err();
        assert!(
            huge.starts_with("images[3]: ") && huge.contains("limit"),
            "{huge}"
        );
        let not_an_image = decode_image(b"definitely not a PNG", 1).unwrap_err();
        assert!(not_an_image.starts_with("images[1]: "), "{not_an_image}");
    }

    /// An error wgpu reports outside a call's result (here a buffer beyond the device's
    /// limit) comes back as the command's error, not the default handler's panic. Skips
    /// without a GPU adapter unless `SINEW_REQUIRE_GPU=1`.
    #[test]
    fn wgpu_errors_are_returned() {
        let demo = GltfAsset::demo();
        let Some(renderer) = crate::unless_no_gpu("render", Renderer::new(&demo, (8, 8))) else {
            return;
        };
        assert_eq!(renderer.check(), Ok(()));
        let _too_big = renderer.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: renderer.device.limits().max_buffer_size + 4,
            usage: wgpu::BufferUsages::VERTEX,
            mapped_at_creation: false,
        });
        let error = renderer.check().unwrap_err();
        assert!(error.starts_with("render: "), "{error}");
        assert_eq!(renderer.check(), Ok(()), "reported once");
    }
}
