//! GPU skinning inside a wgpu engine: the engine owns the device, queue, command encoder and
//! render pipeline; sinew's `GpuSkinningSystem` skins a crowd of the built-in demo character
//! (or FILE) in one compute pass recorded into the engine's encoder, and the engine's render
//! pass draws sinew's output buffer in place as its vertex buffer — no read-back. The example
//! checks its own picture.
//!
//! ```sh
//! cargo run --release --example gpu_skinning_wgpu --features wgpu [FILE.glb]
//! ```
use sinew::glam::{Mat4, Vec3};
use sinew::hecs::World;
use sinew::prelude::*;
use sinew::skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew::skinning::gpu::{wgpu, GpuSkinningSystem, OutputFormat, OutputLayout, VertexFormat};

const SIZE: u32 = 256;
const DRAW_WGSL: &str = r#"
@group(0) @binding(0) var<storage, read> models: array<mat4x4<f32>>; // per batch instance
@group(0) @binding(1) var<uniform> view_projection: mat4x4<f32>;
struct Out { @builtin(position) clip: vec4<f32>, @location(0) shade: f32 }
@vertex fn vs(@location(0) p: vec3<f32>, @location(1) n: vec3<f32>,
              @builtin(instance_index) i: u32) -> Out {
    let model = models[i];
    let normal = normalize((model * vec4<f32>(n, 0.0)).xyz);
    return Out(view_projection * model * vec4<f32>(p, 1.0), 0.3 + 0.7 * max(normal.z, 0.0));
}
@fragment fn fs(v: Out) -> @location(0) vec4<f32> { return vec4<f32>(v.shade, 0.5 * v.shade, 0.2, 1.0); }
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // --- The engine's own device (sinew does not create it). ---
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match pollster::block_on(instance.request_adapter(&Default::default())) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("no GPU adapter ({e}); an engine would skin on the CPU (Runtime::new())");
            return Ok(());
        }
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&Default::default()))?;
    println!("adapter: {}", adapter.get_info().name);

    // --- The scene, as with CPU skinning: a crowd of characters at different phases. ---
    let asset = match std::env::args().nth(1) {
        Some(path) => GltfAsset::from_path(path)?,
        None => GltfAsset::demo(),
    };
    // The mesh's rest box sets the grid's spacing and the camera.
    let (lo, hi) = asset.meshes[0].primitives[0]
        .bounds()
        .unwrap_or(([-1.0; 3], [1.0; 3]));
    let (lo, hi) = (Vec3::from(lo), Vec3::from(hi));
    let spacing = (hi - lo).max_element().max(1e-6);
    let mut world = spawn_crowd(&asset, 16, spacing)?;

    // --- sinew on the engine's device, writing the engine's vertex format: packed
    // position + normal, interleaved (24 bytes a vertex). ---
    let format = OutputFormat {
        format: VertexFormat::Float32x3,
        tangents: false,
        ..OutputFormat::default()
    };
    let mut skinning =
        GpuSkinningSystem::new(WgpuSkinner::new(&device, &queue)?).with_output_format(format);
    let mut propagation = TransformPropagation::new();

    // --- The engine's render pipeline and target. ---
    let color = wgpu::TextureFormat::Rgba8Unorm;
    let pipeline = draw_pipeline(&device, color);
    let target = frame_target(&device, color);
    let view = target.create_view(&Default::default());
    // An orthographic camera on the 4 × 4 grid, depth inside wgpu's 0..1.
    let k = 0.45 / spacing;
    let view_projection = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.5))
        * Mat4::from_scale(Vec3::new(k, k, 0.1 / spacing))
        * Mat4::from_translation(-0.5 * (lo + hi));
    let camera = upload(
        &device,
        &queue,
        "camera",
        bytemuck::bytes_of(&view_projection),
        wgpu::BufferUsages::UNIFORM,
    );

    let mut drawn = 0;
    for frame in 0..3 {
        // --- Per frame: animate, propagate, then sinew's upload and one compute pass... ---
        animate(&mut world, 1.0 / 30.0);
        propagation.run(&mut world)?;
        let report = skinning.prepare(&mut world)?;
        assert!(report.errors.is_empty(), "{:?}", report.errors);
        let mut encoder = device.create_command_encoder(&Default::default());
        skinning.encode(&mut encoder);

        // --- ...and the engine's draw of every batch, its output bound as the vertex buffer. ---
        let draws = batch_draws(&device, &queue, &skinning, &world, &pipeline, &camera);
        draw_crowd(&mut encoder, &view, &pipeline, &draws);
        queue.submit([encoder.finish()]);
        drawn = draws.iter().map(|d| d.instances).sum::<u32>();
        println!(
            "frame {frame}: skinned {} mesh nodes, drew {drawn} instances",
            skinning.node_count()
        );
    }

    // The engine's own check: the characters cover part of the picture.
    let lit = lit_pixels(&device, &queue, &target)?;
    println!("{lit} of {} pixels drawn", SIZE * SIZE);
    assert!(drawn > 0 && lit > 100, "nothing was drawn");
    Ok(())
}

/// `count` instances of `asset` on a 4-wide grid `spacing` apart, each playing its first
/// clip from a different time.
fn spawn_crowd(
    asset: &GltfAsset,
    count: usize,
    spacing: f32,
) -> Result<World, Box<dyn std::error::Error>> {
    let mut world = World::new();
    for i in 0..count {
        let cell = Vec3::new((i % 4) as f32 - 1.5, (i / 4) as f32 - 1.5, 0.0);
        let anchor = world.spawn((
            Transform::from_translation(cell * spacing),
            GlobalTransform::default(),
        ));
        let character = asset.spawn(&mut world)?;
        for &root in &character.roots {
            set_parent(&mut world, root, anchor)?;
        }
        let mut player = AnimationPlayer::new(&character)?;
        if !asset.animations.is_empty() {
            let clip = player.play(0)?;
            clip.set_loop_mode(LoopMode::Repeat);
            clip.seek(0.1 * i as f32);
        }
        world.insert_one(character.roots[0], player)?;
    }
    Ok(world)
}

/// The engine's render pipeline: `DRAW_WGSL` over sinew's 24-byte records (position, normal).
fn draw_pipeline(device: &wgpu::Device, color: wgpu::TextureFormat) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("draw"),
        source: wgpu::ShaderSource::Wgsl(DRAW_WGSL.into()),
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("draw skinned"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: 24,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
            })],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(color.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The picture the crowd is drawn into, `SIZE` × `SIZE`.
fn frame_target(device: &wgpu::Device, color: wgpu::TextureFormat) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("frame"),
        size: wgpu::Extent3d {
            width: SIZE,
            height: SIZE,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: color,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

/// A buffer holding `bytes` (at least 64 bytes long), for `usage`.
fn upload(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    bytes: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    let b = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.len().max(64) as u64,
        usage: usage | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&b, 0, bytes);
    b
}

/// One batch's draw: sinew's output buffer and layout, the engine's indices and bind group.
struct Draw {
    vertices: wgpu::Buffer,
    layout: OutputLayout,
    indices: wgpu::Buffer,
    index_count: u32,
    group: wgpu::BindGroup,
    instances: u32,
}

/// The draws of this frame's batches (those with indices): each instance's node matrix, in
/// batch order (instance i draws batch.nodes[i]), and the camera bound beside the indices.
fn batch_draws(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    skinning: &GpuSkinningSystem<WgpuSkinner>,
    world: &World,
    pipeline: &wgpu::RenderPipeline,
    camera: &wgpu::Buffer,
) -> Vec<Draw> {
    let mut draws = Vec::new();
    for batch in skinning.batches() {
        let primitive = &batch.mesh.primitives[batch.primitive];
        let Some(indices) = &primitive.indices else {
            continue;
        };
        let models: Vec<Mat4> = batch
            .nodes
            .iter()
            .map(|&n| {
                world
                    .get::<&GlobalTransform>(n)
                    .map_or(Mat4::IDENTITY, |g| g.0.to_mat4())
            })
            .collect();
        let models = upload(
            device,
            queue,
            "models",
            bytemuck::cast_slice(&models),
            wgpu::BufferUsages::STORAGE,
        );
        let index = upload(
            device,
            queue,
            "indices",
            bytemuck::cast_slice(indices),
            wgpu::BufferUsages::INDEX,
        );
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: models.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: camera.as_entire_binding(),
                },
            ],
        });
        draws.push(Draw {
            vertices: batch.buffer,
            layout: batch.layout,
            indices: index,
            index_count: indices.len() as u32,
            group,
            instances: batch.nodes.len() as u32,
        });
    }
    draws
}

/// Records the engine's render pass: every batch's instances, sinew's output bound in place
/// as the vertex buffer.
fn draw_crowd(
    encoder: &mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    pipeline: &wgpu::RenderPipeline,
    draws: &[Draw],
) {
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("draw crowd"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    for draw in draws {
        pass.set_bind_group(0, &draw.group, &[]);
        pass.set_vertex_buffer(0, draw.vertices.slice(draw.layout.base_offset..));
        pass.set_index_buffer(draw.indices.slice(..), wgpu::IndexFormat::Uint32);
        for i in 0..draw.instances {
            // Instance i's vertices start i · instance_stride bytes in: a base vertex of
            // i · vertex_count with the interleaved 24-byte stride.
            let base_vertex = (i * draw.layout.vertex_count) as i32;
            pass.draw_indexed(0..draw.index_count, base_vertex, i..i + 1);
        }
    }
}

/// Pixels of `target` that are not the black background.
fn lit_pixels(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    target: &wgpu::Texture,
) -> Result<usize, Box<dyn std::error::Error>> {
    let bytes = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("picture"),
        size: (SIZE * SIZE * 4) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        target.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &bytes,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(SIZE * 4),
                rows_per_image: None,
            },
        },
        target.size(),
    );
    queue.submit([encoder.finish()]);
    bytes.map_async(wgpu::MapMode::Read, .., |_| {});
    device.poll(wgpu::PollType::wait_indefinitely())?;
    let view = bytes.get_mapped_range(..)?;
    Ok(view.chunks_exact(4).filter(|p| p[..3] != [0, 0, 0]).count())
}
