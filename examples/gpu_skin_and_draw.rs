//! Skin on the GPU and draw the result in place, inside an engine's own wgpu frame: the engine
//! owns the device, the command encoder and the render pipeline; sinew's `GpuSkinningSystem`
//! records its compute pass into that encoder, and the engine's draw reads the batch's output
//! buffer as a storage buffer — one draw call for every instance, the instance index picking
//! the instance's vertices. Nothing is read back but the finished picture, which the example
//! checks: each character is drawn where it stands.
//!
//! ```sh
//! cargo run --release --example gpu_skin_and_draw --features wgpu
//! ```
use sinew::glam::{Mat4, Vec3};
use sinew::hecs::World;
use sinew::prelude::*;
use sinew::skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew::skinning::gpu::{wgpu, GpuSkinningSystem, OutputFormat};
use wgpu::util::DeviceExt;

const SIZE: (u32, u32) = (256, 128);
/// Instance i's vertex v's position starts at float `i * strides.x + v * strides.y` (the
/// batch's `OutputLayout` in 4-byte words: base offset 0, `instance_stride`, position
/// stride); its mesh node matrix is `models[i]`.
const DRAW_WGSL: &str = r#"
@group(0) @binding(0) var<uniform> view_projection: mat4x4<f32>;
@group(0) @binding(1) var<uniform> strides: vec2<u32>;
@group(0) @binding(2) var<storage, read> models: array<mat4x4<f32>>;
@group(0) @binding(3) var<storage, read> skinned: array<f32>;
@vertex fn vs(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> @builtin(position) vec4<f32> {
    let w = i * strides.x + v * strides.y;
    let p = vec3<f32>(skinned[w], skinned[w + 1u], skinned[w + 2u]);
    return view_projection * models[i] * vec4<f32>(p, 1.0);
}
@fragment fn fs() -> @location(0) vec4<f32> { return vec4<f32>(1.0, 0.6, 0.2, 1.0); }
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match run()? {
        Some(covered) => println!("drawn in place: {covered:?} pixels under each character"),
        None => println!("no GPU adapter; an engine would skin on the CPU (Runtime::new())"),
    }
    Ok(())
}

/// Skins and draws two walking demo characters side by side; returns how many pixels each
/// covers (`None` without a GPU adapter). Fails if either is missing from its half.
pub fn run() -> Result<Option<[usize; 2]>, Box<dyn std::error::Error>> {
    // --- The engine's device. ---
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let Ok(adapter) = pollster::block_on(instance.request_adapter(&Default::default())) else {
        return Ok(None);
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&Default::default()))?;

    // --- The scene: two characters 1.5 heights apart on x, walking at different phases. ---
    let asset = GltfAsset::demo();
    let (lo, hi) = asset.meshes[0].primitives[0]
        .bounds()
        .ok_or("no positions")?;
    let (lo, hi) = (Vec3::from(lo), Vec3::from(hi));
    let spacing = 1.5 * (hi - lo).max_element();
    let mut world = World::new();
    for (k, x) in [-0.5, 0.5].into_iter().enumerate() {
        let anchor = world.spawn((
            Transform::from_translation(Vec3::X * x * spacing),
            GlobalTransform::default(),
        ));
        let character = asset.spawn_under(&mut world, anchor)?;
        let mut player = AnimationPlayer::new(&character)?;
        player.play(0)?.seek(0.3 * k as f32);
        world.insert_one(character.roots[0], player)?;
    }

    // --- sinew on the engine's device: positions only, Float32x4 (16 bytes a vertex). ---
    let format = OutputFormat {
        normals: false,
        tangents: false,
        ..OutputFormat::default()
    };
    let mut skinning =
        GpuSkinningSystem::new(WgpuSkinner::new(&device, &queue)?).with_output_format(format);
    animate(&mut world, 0.25);
    TransformPropagation::new().run(&mut world)?;
    let report = skinning.prepare(&mut world)?;
    assert!(report.errors.is_empty(), "{:?}", report.errors);

    // --- The engine's pipeline and offscreen target. ---
    let color = wgpu::TextureFormat::Rgba8Unorm;
    let pipeline = draw_pipeline(&device, color);
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("frame"),
        size: wgpu::Extent3d {
            width: SIZE.0,
            height: SIZE.1,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: color,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let buffer = |contents: &[u8], usage| {
        let descriptor = wgpu::util::BufferInitDescriptor {
            label: None,
            contents,
            usage,
        };
        device.create_buffer_init(&descriptor)
    };
    // Orthographic, x in ±spacing across the width, y ±spacing / 2 around the body's middle.
    let center = 0.5 * (lo + hi);
    let view_projection = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.5)) // depth in 0..1
        * Mat4::from_scale(Vec3::new(1.0 / spacing, 2.0 / spacing, 0.01 / spacing))
        * Mat4::from_translation(Vec3::new(0.0, -center.y, 0.0));
    let camera = buffer(
        bytemuck::bytes_of(&view_projection),
        wgpu::BufferUsages::UNIFORM,
    );

    // --- One frame: sinew's compute pass, then the engine's draw, in one encoder. The
    // encoder's order is the GPU's: the draw reads what the dispatch wrote. ---
    let mut encoder = device.create_command_encoder(&Default::default());
    skinning.encode(&mut encoder);
    let batch = skinning.batches().next().ok_or("nothing skinned")?;
    let (layout, instances) = (batch.layout, batch.nodes.len() as u32);
    assert_eq!((layout.base_offset, instances), (0, 2));
    let words = [layout.instance_stride, layout.position.stride].map(|bytes| bytes as u32 / 4);
    let models: Vec<Mat4> = batch
        .nodes
        .iter()
        .map(|&node| world.get::<&GlobalTransform>(node).map(|g| g.0.to_mat4()))
        .collect::<Result<_, _>>()?;
    let indices = asset.meshes[0].primitives[0]
        .indices
        .as_ref()
        .ok_or("no indices")?;
    let index = buffer(bytemuck::cast_slice(indices), wgpu::BufferUsages::INDEX);
    let words = buffer(bytemuck::cast_slice(&words), wgpu::BufferUsages::UNIFORM);
    let models = buffer(bytemuck::cast_slice(&models), wgpu::BufferUsages::STORAGE);
    let entries = [&camera, &words, &models, &batch.buffer].map(|b| b.as_entire_binding());
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries
            .into_iter()
            .enumerate()
            .map(|(binding, resource)| wgpu::BindGroupEntry {
                binding: binding as u32,
                resource,
            })
            .collect::<Vec<_>>(),
    });
    {
        let view = target.create_view(&Default::default());
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("draw in place"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.set_index_buffer(index.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..indices.len() as u32, 0, 0..instances); // every instance at once
    }

    // --- The check: the picture read back, lit pixels counted in each half. ---
    let covered = lit_per_half(&device, &queue, encoder, &target)?;
    let half = (SIZE.0 / 2 * SIZE.1) as usize;
    for (side, &n) in covered.iter().enumerate() {
        // A character stands in each half: a few percent of it drawn, far from all.
        assert!(
            n > half / 40 && n < half / 2,
            "half {side}: {n} pixels drawn"
        );
    }
    Ok(Some(covered))
}

/// The engine's pipeline: no vertex buffers (the shader reads sinew's output itself), one
/// colour target of `color`.
fn draw_pipeline(device: &wgpu::Device, color: wgpu::TextureFormat) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("draw skinned"),
        source: wgpu::ShaderSource::Wgsl(DRAW_WGSL.into()),
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("draw skinned"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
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

/// Copies `target` out at the end of `encoder`, submits, waits, and counts the pixels that are
/// not the black background in its left and right halves.
fn lit_per_half(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut encoder: wgpu::CommandEncoder,
    target: &wgpu::Texture,
) -> Result<[usize; 2], Box<dyn std::error::Error>> {
    let row = SIZE.0 * 4;
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("picture"),
        size: u64::from(row * SIZE.1),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        target.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: None,
            },
        },
        target.size(),
    );
    queue.submit([encoder.finish()]);
    readback.map_async(wgpu::MapMode::Read, .., |_| {});
    device.poll(wgpu::PollType::wait_indefinitely())?;
    let pixels = readback.get_mapped_range(..)?;
    let mut covered = [0; 2];
    for (k, pixel) in pixels.chunks_exact(4).enumerate() {
        if pixel[..3] != [0, 0, 0] {
            covered[usize::from(k as u32 % SIZE.0 >= SIZE.0 / 2)] += 1; // left or right half
        }
    }
    Ok(covered)
}
