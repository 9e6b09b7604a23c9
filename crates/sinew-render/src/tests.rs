//! Tests that draw: they need a Vulkan adapter (Mesa's lavapipe will do) and skip without one
//! unless `SINEW_REQUIRE_GPU=1`.

use sinew_animation::{animate, AnimationPlayer, LoopMode};
use sinew_gltf::GltfAsset;
use sinew_scene::glam::Vec3;
use sinew_scene::hecs::World;
use sinew_scene::{GlobalTransform, Transform};
use sinew_skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew_skinning::gpu::{Arrangement, GpuSkinningSystem, OutputFormat, VertexFormat};
use sinew_skinning::SkinningSystem;
use sinew_transform::{set_parent, TransformPropagation};

use super::*;

/// A headless renderer, or `None` (the test skips, saying so) without a GPU adapter unless
/// `SINEW_REQUIRE_GPU=1`.
fn renderer() -> Option<Renderer> {
    match Renderer::headless() {
        Ok(r) => Some(r),
        Err(RenderError::NoAdapter(e))
            if std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1") =>
        {
            eprintln!("skipping: no GPU adapter ({e})");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// `count` demo characters in a row, each under an anchor 2 units from the last, playing
/// their walk at different phases, posed at 0.3 s.
fn crowd(asset: &GltfAsset, count: usize) -> World {
    let mut world = World::new();
    for i in 0..count {
        let anchor = world.spawn((
            Transform::from_translation(Vec3::X * 2.0 * i as f32),
            GlobalTransform::default(),
        ));
        let character = asset.spawn(&mut world).unwrap();
        for &root in &character.roots {
            set_parent(&mut world, root, anchor).unwrap();
        }
        let mut player = AnimationPlayer::new(&character).unwrap();
        let clip = player.play(0).unwrap();
        clip.set_loop_mode(LoopMode::Repeat);
        clip.seek(0.2 * i as f32);
        world.insert_one(character.roots[0], player).unwrap();
    }
    animate(&mut world, 0.3);
    TransformPropagation::new().run(&mut world).unwrap();
    world
}

fn differing(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count()
}

fn background(image: &image::RgbaImage) -> usize {
    let bg = *image.get_pixel(0, 0);
    image.pixels().filter(|&&p| p == bg).count()
}

/// The GPU skinning system's batches drawn in place (one draw call per batch for every
/// instance) look as the CPU-skinned vertices uploaded: every character of the crowd, at its
/// own phase, in its own place. A few edge pixels may differ with the last bits of the
/// positions (the matrix products run in another order).
#[test]
fn gpu_batches_drawn_in_place_match_the_cpu_draws() {
    let Some(mut renderer) = renderer() else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = crowd(&asset, 3);
    let materials = renderer.materials(&asset);
    let size = (192, 96);
    let offscreen = Offscreen::new(&renderer, size).unwrap();

    let report = SkinningSystem::new().run(&mut world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    let draws = gather(&world, &asset.materials);
    let mut bounds = Bounds::default();
    bounds.add(&draws);
    let view = bounds.view(2.0);
    let cpu_frame = Frame {
        draws: &draws,
        ..Frame::new(view, &materials)
    };
    let cpu = renderer.render_image(&offscreen, &cpu_frame).unwrap();

    // The default output (Float32x4, interleaved, with normals) and an engine-like one
    // (packed Float32x3, separate streams): the shader reads both through the layout.
    let formats = [
        OutputFormat::default(),
        OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            tangents: false,
            ..OutputFormat::default()
        },
    ];
    for format in formats {
        let skinner = WgpuSkinner::new(renderer.device(), renderer.queue()).unwrap();
        let mut system = GpuSkinningSystem::new(skinner).with_output_format(format);
        // Submitted on the renderer's queue: the draw's later submission sees the output.
        let report = system.run(&mut world).unwrap();
        assert!(report.errors.is_empty(), "{:?}", report.errors);
        let batches = gpu_batches(&system, &world);
        assert_eq!(
            batches.len(),
            1,
            "the demo's one primitive, all instances in one batch"
        );
        assert_eq!(batches[0].models.len(), 3);
        let rest = gather_with(
            &world,
            &asset.materials,
            &GatherOptions {
                skip_gpu_skinned: true,
                ..Default::default()
            },
        );
        assert!(rest.is_empty(), "everything is skinned on the GPU");
        let gpu_frame = Frame {
            batches: &batches,
            ..Frame::new(view, &materials)
        };
        let gpu = renderer.render_image(&offscreen, &gpu_frame).unwrap();

        let covered = size.0 as usize * size.1 as usize - background(&cpu);
        assert!(covered > 1000, "the crowd covers {covered} pixels");
        let changed = differing(&cpu, &gpu);
        assert!(
            changed <= covered / 50,
            "{format:?}: {changed} of {covered} pixels differ"
        );
        // Each character drawn where the CPU one is: a third of the picture each.
        for third in 0..3 {
            let part = |image: &image::RgbaImage| {
                image::imageops::crop_imm(image, third * 64, 0, 64, 96).to_image()
            };
            let (c, g) = (part(&cpu), part(&gpu));
            let drawn = 64 * 96 - background(&g);
            assert!(drawn > 200, "character {third}: {drawn} pixels");
            assert!(
                differing(&c, &g) <= drawn / 20,
                "{format:?}: character {third}"
            );
        }
    }
}

/// Debug lines are drawn over the model, in their colour, and only where asked.
#[test]
fn lines_are_drawn_over_everything() {
    let Some(mut renderer) = renderer() else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = crowd(&asset, 1);
    SkinningSystem::new().run(&mut world);
    let materials = renderer.materials(&asset);
    let draws = gather(&world, &asset.materials);
    let mut bounds = Bounds::default();
    bounds.add(&draws);
    let view = bounds.view(1.0);
    let offscreen = Offscreen::new(&renderer, (96, 96)).unwrap();
    let plain = Frame {
        draws: &draws,
        ..Frame::new(view, &materials)
    };
    let without = renderer.render_image(&offscreen, &plain).unwrap();
    let skeleton = skeleton_lines(&world);
    let boxes = bounds_lines(&world);
    assert!(!skeleton.is_empty() && boxes.len() == 12);
    let lines: Vec<Line> = skeleton.iter().chain(&boxes).copied().collect();
    let with = renderer
        .render_image(
            &offscreen,
            &Frame {
                lines: &lines,
                ..plain
            },
        )
        .unwrap();
    // The skeleton is inside the body: seen there only because lines ignore depth.
    let bg = *without.get_pixel(0, 0);
    let over_the_model = without
        .pixels()
        .zip(with.pixels())
        .filter(|&(a, b)| *a != bg && a != b)
        .count();
    assert!(
        over_the_model > 20,
        "{over_the_model} pixels of lines over the model"
    );
    // The box's green where there was only background.
    let green = with
        .pixels()
        .zip(without.pixels())
        .filter(|&(p, q)| *q == bg && p[1] > 150 && p[1] > p[0] && p[1] > p[2])
        .count();
    assert!(green > 20, "{green} pixels of the bounds box");
}

/// An error wgpu reports outside a call's result (here a buffer beyond the device's limit)
/// comes back from `check`, once, not as wgpu's default handler's panic.
#[test]
fn wgpu_errors_are_returned() {
    let Some(renderer) = renderer() else {
        return;
    };
    assert_eq!(renderer.check(), Ok(()));
    let _too_big = renderer.device().create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: renderer.device().limits().max_buffer_size + 4,
        usage: wgpu::BufferUsages::VERTEX,
        mapped_at_creation: false,
    });
    assert!(matches!(renderer.check(), Err(RenderError::Device(_))));
    assert_eq!(renderer.check(), Ok(()), "reported once");
    let huge = Offscreen::new(&renderer, (1 << 20, 8));
    assert!(matches!(huge, Err(RenderError::Unsupported(_))));
}

/// A renderer on a caller's device, single-sampled into a BGRA target (a window surface's
/// usual format), draws the picture the RGBA one does: the read-back swaps the channels back.
#[test]
fn a_bgra_target_on_a_callers_device_draws_the_same_picture() {
    let Some(headless) = renderer() else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = crowd(&asset, 1);
    SkinningSystem::new().run(&mut world);
    let draws = gather(&world, &asset.materials);
    let mut bounds = Bounds::default();
    bounds.add(&draws);
    let pictures: Vec<image::RgbaImage> = [
        wgpu::TextureFormat::Rgba8UnormSrgb,
        wgpu::TextureFormat::Bgra8UnormSrgb,
    ]
    .into_iter()
    .map(|format| {
        let mut renderer = Renderer::new(headless.device(), headless.queue(), format, 1);
        assert_eq!((renderer.format(), renderer.sample_count()), (format, 1));
        let materials = renderer.materials(&asset);
        let frame = Frame {
            draws: &draws,
            ..Frame::new(bounds.view(1.0), &materials)
        };
        let offscreen = Offscreen::new(&renderer, (64, 64)).unwrap();
        renderer.render_image(&offscreen, &frame).unwrap()
    })
    .collect();
    assert!(
        64 * 64 - background(&pictures[0]) > 200,
        "the character is drawn"
    );
    assert_eq!(differing(&pictures[0], &pictures[1]), 0);
    headless.check().unwrap();
}

/// A GPU batch whose layout runs past its buffer is refused with an error naming the sizes,
/// before anything is recorded that would read out of bounds.
#[test]
fn a_gpu_batch_larger_than_its_buffer_is_an_error() {
    let Some(mut renderer) = renderer() else {
        return;
    };
    let asset = GltfAsset::demo();
    let materials = renderer.materials(&asset);
    let mesh = asset.meshes[0].clone();
    let packed = sinew_skinning::gpu::PackedMesh::from_primitive(&mesh.primitives[0], 0).unwrap();
    let layout = sinew_skinning::gpu::OutputFormat::default().layout(&packed, 2);
    let buffer = renderer.device().create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 256,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let batches = [GpuBatch {
        buffer,
        layout,
        mesh,
        primitive: 0,
        material: None,
        models: vec![sinew_scene::glam::Mat4::IDENTITY; 2],
    }];
    let frame = Frame {
        batches: &batches,
        ..Frame::new(Bounds::default().view(1.0), &materials)
    };
    let offscreen = Offscreen::new(&renderer, (8, 8)).unwrap();
    let error = renderer.render_image(&offscreen, &frame).unwrap_err();
    assert!(
        matches!(&error, RenderError::Input(e) if e.contains("GPU batch of 256 bytes")),
        "{error}"
    );
    renderer.check().unwrap();
}

/// Drawn into a viewport, the frame stays inside it (the rest of the target is only
/// cleared), and a viewport outside the target draws nothing.
#[test]
fn a_viewport_keeps_the_frame_inside_it() {
    let Some(mut renderer) = renderer() else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = crowd(&asset, 1);
    SkinningSystem::new().run(&mut world);
    let materials = renderer.materials(&asset);
    let draws = gather(&world, &asset.materials);
    let mut bounds = Bounds::default();
    bounds.add(&draws);
    let frame = Frame {
        draws: &draws,
        ..Frame::new(bounds.view(1.0), &materials)
    };
    let target = renderer.device().create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: 128,
            height: 64,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: renderer.format(),
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    let right = Viewport {
        x: 64,
        y: 0,
        width: 64,
        height: 64,
    };
    let mut encoder = renderer
        .device()
        .create_command_encoder(&Default::default());
    renderer
        .render_viewport(&mut encoder, &view, (128, 64), right, &frame)
        .unwrap();
    renderer.queue().submit([encoder.finish()]);
    renderer.check().unwrap();
    // The same frame into a 64 × 64 picture is what the right half must hold.
    let alone = renderer
        .render_image(&Offscreen::new(&renderer, (64, 64)).unwrap(), &frame)
        .unwrap();
    assert!(64 * 64 - background(&alone) > 200);
    let beside = right_half_and_left_background(&mut renderer, &frame);
    assert_eq!(
        differing(&alone, &beside.0),
        0,
        "the right half is the frame"
    );
    assert!(beside.1, "the left half is background");
    assert_eq!(
        Viewport { x: 200, ..right }.clamped((128, 64)),
        None,
        "outside the target"
    );
}

/// The frame drawn into the right half of a 128 × 64 offscreen picture (by a viewport on an
/// offscreen of the whole size): that half, and whether the left half is all background.
fn right_half_and_left_background(
    renderer: &mut Renderer,
    frame: &Frame,
) -> (image::RgbaImage, bool) {
    let offscreen = Offscreen::new(renderer, (128, 64)).unwrap();
    let picture = renderer
        .render_image_viewport(
            &offscreen,
            Viewport {
                x: 64,
                y: 0,
                width: 64,
                height: 64,
            },
            frame,
        )
        .unwrap();
    let left = image::imageops::crop_imm(&picture, 0, 0, 64, 64).to_image();
    let right = image::imageops::crop_imm(&picture, 64, 0, 64, 64).to_image();
    (right, background(&left) == 64 * 64)
}

/// The sample count for a window: 1 on a CPU adapter (lavapipe), at most 4, and one the
/// format supports.
#[test]
fn a_window_on_a_cpu_adapter_draws_single_sampled() {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = wgpu::Backends::VULKAN;
    let instance = wgpu::Instance::new(desc);
    let Ok(adapter) = pollster::block_on(instance.request_adapter(&Default::default())) else {
        assert_ne!(std::env::var("SINEW_REQUIRE_GPU").as_deref(), Ok("1"));
        return eprintln!("skipping: no GPU adapter");
    };
    let format = wgpu::TextureFormat::Bgra8UnormSrgb;
    let samples = Renderer::sample_count_for(&adapter, format);
    if adapter.get_info().device_type == wgpu::DeviceType::Cpu {
        assert_eq!(samples, 1);
    } else {
        assert!(samples == 1 || samples == 4);
    }
    let features = adapter.get_texture_format_features(format).flags;
    assert!(features.sample_count_supported(samples));
}
