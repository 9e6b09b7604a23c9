//! What one frame of drawing costs: a crowd of Foxes (or the built-in demo without
//! `../shared`) on a grid, drawn into a 1280×720 target, from CPU-skinned vertices (gathered
//! and uploaded) and from the GPU skinning system's batches in place. Prints the median of
//! the CPU's share (gather, or batch matrices, plus recording) and of the whole frame
//! (submitted and waited for; skinning not included).
//!
//! ```sh
//! cargo bench -p sinew-render --bench crowd_frame [-- INSTANCES...]
//! ```
use std::time::{Duration, Instant};

use sinew_animation::{animate, AnimationPlayer, LoopMode};
use sinew_gltf::GltfAsset;
use sinew_render::{
    gather, gather_with, gpu_batches, grid_positions, wgpu, Bounds, Frame, GatherOptions, Renderer,
};
use sinew_scene::hecs::World;
use sinew_scene::{GlobalTransform, Transform};
use sinew_skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew_skinning::gpu::GpuSkinningSystem;
use sinew_skinning::SkinningSystem;
use sinew_transform::{set_parent, TransformPropagation};

const SIZE: (u32, u32) = (1280, 720);
const FRAMES: usize = 20;

fn median(mut times: Vec<Duration>) -> f64 {
    times.sort();
    times[times.len() / 2].as_secs_f64() * 1e3
}

fn asset() -> (String, GltfAsset) {
    let dir = std::env::var_os("SINEW_ASSETS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/assets").into());
    let fox = dir.join("khronos/Fox/glTF-Binary/Fox.glb");
    match GltfAsset::from_path(&fox) {
        Ok(asset) => ("Fox".into(), asset),
        Err(_) => ("demo".into(), GltfAsset::demo()),
    }
}

/// `count` instances on a grid, posed a little into their first clip.
fn crowd(asset: &GltfAsset, count: usize, spacing: f32) -> World {
    let mut world = World::new();
    for (i, p) in grid_positions(count, spacing).into_iter().enumerate() {
        let anchor = world.spawn((Transform::from_translation(p), GlobalTransform::default()));
        let instance = asset.spawn(&mut world).unwrap();
        for &root in &instance.roots {
            set_parent(&mut world, root, anchor).unwrap();
        }
        let mut player = AnimationPlayer::new(&instance).unwrap();
        if !asset.animations.is_empty() {
            let clip = player.play(0).unwrap();
            clip.set_loop_mode(LoopMode::Repeat);
            clip.seek(0.07 * i as f32);
        }
        world.insert_one(instance.roots[0], player).unwrap();
    }
    animate(&mut world, 0.2);
    TransformPropagation::new().run(&mut world).unwrap();
    world
}

fn target(device: &wgpu::Device, format: wgpu::TextureFormat) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("bench target"),
            size: wgpu::Extent3d {
                width: SIZE.0,
                height: SIZE.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

fn main() {
    let counts: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let counts = if counts.is_empty() {
        vec![1, 100]
    } else {
        counts
    };
    let (name, asset) = asset();
    let headless = match Renderer::headless() {
        Ok(r) => r,
        Err(e) => return eprintln!("skipping: {e}"),
    };
    let view_target = target(headless.device(), headless.format());
    let rest = asset.meshes[0].primitives[0]
        .bounds()
        .unwrap_or(([-1.0; 3], [1.0; 3]));
    let spacing = 1.2 * (0..3).map(|k| rest.1[k] - rest.0[k]).fold(0.0, f32::max);
    println!(
        "{name}, {}x{}, {FRAMES} frames, on {}",
        SIZE.0,
        SIZE.1,
        headless.adapter_name()
    );
    for (count, samples) in counts.iter().flat_map(|&c| [(c, 4), (c, 1)]) {
        let (device, queue) = (headless.device(), headless.queue());
        let mut renderer = Renderer::new(device, queue, headless.format(), samples);
        let materials = renderer.materials(&asset);
        let mut world = crowd(&asset, count, spacing);
        SkinningSystem::new().run(&mut world);
        let mut bounds = Bounds::default();
        bounds.add(&gather(&world, &asset.materials));
        let view = bounds.view(SIZE.0 as f32 / SIZE.1 as f32);
        let mut gpu = GpuSkinningSystem::new(WgpuSkinner::new(device, queue).unwrap());
        gpu.run(&mut world).unwrap();
        for source in ["cpu", "gpu"] {
            let (mut cpu_side, mut whole) = (Vec::new(), Vec::new());
            for _ in 0..FRAMES {
                let start = Instant::now();
                let (draws, batches) = match source {
                    "cpu" => (gather(&world, &asset.materials), Vec::new()),
                    _ => {
                        let skip = GatherOptions {
                            skip_gpu_skinned: true,
                            ..Default::default()
                        };
                        let rest = gather_with(&world, &asset.materials, &skip);
                        (rest, gpu_batches(&gpu, &world))
                    }
                };
                let frame = Frame {
                    draws: &draws,
                    batches: &batches,
                    ..Frame::new(view, &materials)
                };
                let mut encoder = renderer
                    .device()
                    .create_command_encoder(&Default::default());
                renderer
                    .render(&mut encoder, &view_target, SIZE, &frame)
                    .unwrap();
                let recorded = start.elapsed();
                renderer.queue().submit([encoder.finish()]);
                renderer
                    .device()
                    .poll(wgpu::PollType::wait_indefinitely())
                    .unwrap();
                cpu_side.push(recorded);
                whole.push(start.elapsed());
            }
            println!(
                "{count:>5} instances, {samples} sample(s), {source} source: {:>7.2} ms on the CPU, {:>7.2} ms the frame",
                median(cpu_side),
                median(whole)
            );
        }
    }
}
