//! `GpuSkinningSystem` against the CPU `SkinningSystem` (itself checked against
//! `../shared/oracle` by `skinning_oracle.rs`): every deformed model of `../shared/assets`,
//! posed as oracle samples say, skinned by both GPU back ends in several output layouts,
//! matches the CPU vertices within the oracle's tolerances; instances spawned and despawned
//! between frames keep their own vertices, in crowds larger than the pose pass's pieces too; a
//! node that lost a joint is skinned in its bind pose; an engine's buffer is written only where
//! the layout says; batches of two layout shapes in one frame use one pipeline each, made once.
//!
//! Skips without a GPU adapter unless `SINEW_REQUIRE_GPU=1`; skips without the shared data
//! unless `SINEW_REQUIRE_SHARED=1`.
#![cfg(any(feature = "wgpu", feature = "vulkan"))]

mod common;

use std::collections::HashMap;

use sinew::animation::{animate, AnimationPlayer, LoopMode};
use sinew::gltf::GltfAsset;
use sinew::hecs::{Entity, World};
use sinew::scene::{MeshBinding, MorphWeights, SkinBinding};
use sinew::skinning::gpu::{
    Arrangement, GpuError, GpuSkinnedMesh, GpuSkinningBackend, GpuSkinningSystem, OutputFormat,
    VertexFormat,
};
use sinew::skinning::{SkinnedBounds, SkinnedMesh, SkinningSystem};
use sinew::transform::TransformPropagation;

/// The back ends this build has, each made on its own device; `None` (skipped) without an
/// adapter unless `SINEW_REQUIRE_GPU=1`.
fn available<B>(make: fn() -> Result<B, GpuError>) -> Option<B> {
    match make() {
        Ok(b) => Some(b),
        Err(GpuError::NoAdapter(e)) if std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1") => {
            eprintln!("skipping: no GPU adapter ({e})");
            None
        }
        Err(e) => panic!("GPU back end: {e}"),
    }
}

/// Formats every test runs: the default, and packed vec3 streams one after the other.
fn formats() -> [OutputFormat; 2] {
    [
        OutputFormat::default(),
        OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            ..OutputFormat::default()
        },
    ]
}

/// The CPU's vertices of every deformed node, by (node, primitive).
type Vertices = HashMap<(Entity, usize), (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>)>;

fn cpu_vertices(world: &mut World, cpu: &mut SkinningSystem) -> Vertices {
    let report = cpu.run(world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    let mut out = HashMap::new();
    for (entity, skinned) in world.query::<(Entity, &SkinnedMesh)>().iter() {
        for (p, v) in skinned.primitives.iter().enumerate() {
            if !v.positions.is_empty() {
                out.insert((entity, p), (v.positions.clone(), v.normals.clone()));
            }
        }
    }
    out
}

/// Skins `world` with `gpu`, reads every node back and compares it with the CPU's `expected`
/// (positions within `pos_tol`, normals within 1e-3 per component); every GPU node must be
/// one the CPU deformed and every CPU primitive with skinning or morphing must be on the GPU.
fn compare<B: GpuSkinningBackend>(
    gpu: &mut GpuSkinningSystem<B>,
    world: &mut World,
    expected: &Vertices,
    pos_tol: f32,
    label: &str,
) {
    let report = gpu.run(world).unwrap_or_else(|e| panic!("{label}: {e}"));
    assert!(report.errors.is_empty(), "{label}: {:?}", report.errors);
    assert_eq!(
        gpu.read_back_all().unwrap().len(),
        expected.len(),
        "{label}: primitives skinned"
    );
    // Which node each batch instance belongs to (the order the poses are computed in).
    let mut owner = HashMap::new();
    for batch in gpu.batches() {
        for (i, &node) in batch.nodes.iter().enumerate() {
            owner.insert((node, batch.primitive), (i as u32, batch.layout));
        }
    }
    for (&(node, p), (positions, normals)) in expected {
        // The node's component says where its vertices are: its own instance of the batch.
        let slot = {
            let skinned = world
                .get::<&GpuSkinnedMesh<B::Buffer>>(node)
                .unwrap_or_else(|_| panic!("{label}: {node:?} has no GpuSkinnedMesh"));
            skinned.primitives[p].clone().expect("a slot")
        };
        let (instance, batch_layout) = owner[&(node, p)];
        assert_eq!(slot.instance, instance, "{label}: {node:?}");
        assert_eq!(
            slot.layout,
            batch_layout.instance(instance),
            "{label}: {node:?}"
        );
        let out = gpu
            .read_back(node, p)
            .unwrap_or_else(|e| panic!("{label}: {e}"));
        assert_eq!(out.positions.len(), positions.len(), "{label}");
        // The system's box holds the node's vertices.
        let bounds = *world
            .get::<&SkinnedBounds>(node)
            .unwrap_or_else(|_| panic!("{label}: {node:?} has no SkinnedBounds"));
        for g in &out.positions {
            assert!(
                bounds.contains((*g).into(), pos_tol),
                "{label}: {g:?} outside {bounds:?}"
            );
        }
        for (v, (g, c)) in out.positions.iter().zip(positions).enumerate() {
            for k in 0..3 {
                assert!(
                    (g[k] - c[k]).abs() <= pos_tol,
                    "{label}: {node:?} primitive {p} vertex {v}: GPU {g:?}, CPU {c:?}"
                );
            }
        }
        if let (Some(g), Some(c)) = (&out.normals, normals) {
            for (v, (g, c)) in g.iter().zip(c).enumerate() {
                for k in 0..3 {
                    assert!(
                        (g[k] - c[k]).abs() <= 1e-3,
                        "{label}: {node:?} primitive {p} normal {v}: GPU {g:?}, CPU {c:?}"
                    );
                }
            }
        }
    }
}

/// Every deformed model, at up to four of its oracle samples, on back end `B` in each format.
fn models_match_the_cpu<B: GpuSkinningBackend>(make: fn() -> Result<B, GpuError>, name: &str) {
    let models = common::all_models();
    let mut checked = 0;
    for (rel, path) in &models {
        let asset = match GltfAsset::from_path(path) {
            Ok(a) => a,
            Err(_) => continue, // models the loader refuses are the loader tests' business
        };
        if !common::is_deformed(&asset) {
            continue;
        }
        let Some(oracle) = common::oracle_for(rel) else {
            continue;
        };
        let pos_tol = 1e-4 * common::oracle_diagonal(&oracle).max(0.1);
        let samples = oracle["samples"].as_array().expect("samples");
        let step = samples.len().div_ceil(4).max(1);
        for format in formats() {
            let Some(backend) = available(make) else {
                return;
            };
            let (mut world, _instance, player) = common::spawn_with_player(&asset, rel);
            let mut propagation = TransformPropagation::new();
            let mut cpu = SkinningSystem::new();
            let mut gpu = GpuSkinningSystem::new(backend).with_output_format(format);
            for sample in samples.iter().step_by(step) {
                common::pose_oracle_sample(&mut world, player, &mut propagation, sample, rel);
                let expected = cpu_vertices(&mut world, &mut cpu);
                let label = format!("{name} {rel} {format:?} t={}", sample["time"]);
                compare(&mut gpu, &mut world, &expected, pos_tol, &label);
            }
        }
        checked += 1;
    }
    if !models.is_empty() {
        assert!(
            checked > 5,
            "{name}: only {checked} deformed models checked"
        );
    }
}

/// A crowd of demo characters at different phases; instances are despawned and spawned
/// between frames, and every remaining one keeps its own vertices (no stale slot, no shift).
fn crowd_survives_spawns_and_despawns<B: GpuSkinningBackend>(
    make: fn() -> Result<B, GpuError>,
    name: &str,
    max_batch_instances: u32,
) {
    let Some(backend) = available(make) else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = World::new();
    let spawn = |world: &mut World, phase: f32| {
        let instance = asset.spawn(world).unwrap();
        let mut player = AnimationPlayer::new(&instance).unwrap();
        let clip = player.play_named("Walk").unwrap();
        clip.set_loop_mode(LoopMode::Repeat);
        clip.seek(phase);
        world.insert_one(instance.roots[0], player).unwrap();
        instance
    };
    let mut instances: Vec<_> = (0..6).map(|i| spawn(&mut world, 0.13 * i as f32)).collect();
    let mut propagation = TransformPropagation::new();
    let mut cpu = SkinningSystem::new();
    let mut gpu = GpuSkinningSystem::new(backend)
        .with_frames_in_flight(1)
        .with_max_batch_instances(max_batch_instances);
    let tol = 1e-4 * 2.0;
    let mut frame = |world: &mut World, label: &str| {
        animate(world, 1.0 / 30.0);
        propagation.run(world).unwrap();
        let expected = cpu_vertices(world, &mut cpu);
        compare(&mut gpu, world, &expected, tol, &format!("{name}: {label}"));
        gpu.node_count()
    };
    assert_eq!(frame(&mut world, "six"), 6);
    // Despawn two in the middle, spawn three: the batch grows past its 8 slots.
    for i in [3, 1] {
        let gone = instances.remove(i);
        gone.despawn(&mut world);
    }
    for i in 0..5 {
        instances.push(spawn(&mut world, 0.07 * i as f32));
    }
    assert_eq!(frame(&mut world, "nine"), 9);
    assert_eq!(frame(&mut world, "nine again"), 9);
    // Down to one: the batch shrinks.
    while instances.len() > 1 {
        let gone = instances.remove(0);
        gone.despawn(&mut world);
    }
    assert_eq!(frame(&mut world, "one"), 1);
    let slots: Vec<u32> = world
        .query::<&GpuSkinnedMesh<B::Buffer>>()
        .iter()
        .map(|s| s.primitives[0].as_ref().unwrap().instance)
        .collect();
    assert_eq!(slots, [0]);
    // None left: nothing to skin, nothing fails.
    instances.remove(0).despawn(&mut world);
    assert_eq!(frame(&mut world, "none"), 0);
    assert_eq!(gpu.batches().count(), 0);
}

/// A crowd larger than the system's pieces of parallel work (32 instances) in batches of 40:
/// the poses written straight into the upload memory are cut at both boundaries, and every
/// instance still gets its own.
fn crowd_of_many_pieces<B: GpuSkinningBackend>(make: fn() -> Result<B, GpuError>, name: &str) {
    let Some(backend) = available(make) else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = World::new();
    for i in 0..70 {
        let instance = asset.spawn(&mut world).unwrap();
        let mut player = AnimationPlayer::new(&instance).unwrap();
        let clip = player.play_named("Walk").unwrap();
        clip.set_loop_mode(LoopMode::Repeat);
        clip.seek(0.017 * i as f32);
        world.insert_one(instance.roots[0], player).unwrap();
    }
    let mut gpu = GpuSkinningSystem::new(backend).with_max_batch_instances(40);
    animate(&mut world, 1.0 / 30.0);
    TransformPropagation::new().run(&mut world).unwrap();
    let expected = cpu_vertices(&mut world, &mut SkinningSystem::new());
    compare(&mut gpu, &mut world, &expected, 2e-4, name);
    assert_eq!(gpu.node_count(), 70);
    assert_eq!(gpu.batches().count(), 2);
}

/// A node whose joint was despawned is reported and skinned in its bind pose (identity joint
/// matrices) that frame: the upload memory the poses are written into holds no earlier pose,
/// so nothing stale or uninitialized reaches the GPU.
fn a_node_without_its_joints_is_in_its_bind_pose<B: GpuSkinningBackend>(
    make: fn() -> Result<B, GpuError>,
    name: &str,
) {
    let Some(backend) = available(make) else {
        return;
    };
    let asset = GltfAsset::demo();
    let mut world = World::new();
    asset.spawn(&mut world).unwrap();
    TransformPropagation::new().run(&mut world).unwrap();
    let mut gpu = GpuSkinningSystem::new(backend);
    assert!(gpu.run(&mut world).unwrap().errors.is_empty(), "{name}");
    let (node, joint) = world
        .query::<(Entity, &SkinBinding)>()
        .iter()
        .map(|(e, s)| (e, s.joints[1]))
        .next()
        .expect("the demo is skinned");
    let (positions, targets) = {
        let binding = world.get::<&MeshBinding>(node).unwrap();
        let mesh = &binding.mesh;
        (
            mesh.primitives[0].positions.clone(),
            mesh.morph_target_count(),
        )
    };
    // No morph either, so that the bind pose is the primitive's positions.
    world
        .insert_one(node, MorphWeights(vec![0.0; targets]))
        .unwrap();
    world.despawn(joint).unwrap();
    let report = gpu.run(&mut world).unwrap();
    assert!(
        report.errors.iter().any(|&(e, _)| e == node),
        "{name}: {:?}",
        report.errors
    );
    let out = gpu.read_back(node, 0).unwrap();
    assert_eq!(out.positions.len(), positions.len());
    for (v, (got, rest)) in out.positions.iter().zip(&positions).enumerate() {
        for k in 0..3 {
            assert!(
                (got[k] - rest[k]).abs() <= 1e-4 * (1.0 + rest[k].abs()),
                "{name}: vertex {v}: {got:?} against the bind pose {rest:?}"
            );
        }
    }
}

/// Two batches whose output layouts differ in shape (the demo character writes positions and
/// normals, 8 words a vertex; SimpleSkin has no NORMAL, so positions alone, 4 words) are
/// skinned in the same frame by the same system with two specialized pipelines, both matching
/// the CPU; later frames with the same layout shapes make no new pipeline, even where a batch
/// is recreated larger because instances were spawned.
fn two_layouts_in_one_frame<B: GpuSkinningBackend>(
    make: fn() -> Result<B, GpuError>,
    name: &str,
    pipeline_count: fn(&B) -> usize,
) {
    let Some(assets) = common::assets_dir() else {
        return;
    };
    let Some(backend) = available(make) else {
        return;
    };
    let simple = GltfAsset::from_path(assets.join("khronos/SimpleSkin/glTF/SimpleSkin.gltf"))
        .expect("SimpleSkin");
    let models = [GltfAsset::demo(), simple];
    let spawn_each = |world: &mut World| {
        for asset in &models {
            let instance = asset.spawn(world).unwrap();
            let mut player = AnimationPlayer::new(&instance).unwrap();
            player.play(0).unwrap().set_loop_mode(LoopMode::Repeat);
            world.insert_one(instance.roots[0], player).unwrap();
        }
    };
    let mut world = World::new();
    spawn_each(&mut world);
    let mut propagation = TransformPropagation::new();
    let mut cpu = SkinningSystem::new();
    let mut gpu = GpuSkinningSystem::new(backend).with_frames_in_flight(1);
    let mut pipelines = Vec::new();
    let mut capacities = Vec::new();
    for frame in 0..3 {
        if frame == 1 {
            // A second instance of each: both batches are recreated with room for two.
            spawn_each(&mut world);
        }
        animate(&mut world, 0.4);
        propagation.run(&mut world).unwrap();
        let expected = cpu_vertices(&mut world, &mut cpu);
        let label = format!("{name}: two layouts, frame {frame}");
        compare(&mut gpu, &mut world, &expected, 2e-4, &label);
        let shapes: std::collections::BTreeSet<_> = gpu
            .batches()
            .map(|b| (b.layout.position.stride, b.layout.normal.is_some()))
            .collect();
        assert_eq!(shapes.len(), 2, "{label}: {shapes:?}");
        capacities.push(gpu.batches().map(|b| b.layout.instance_count).min());
        pipelines.push(pipeline_count(gpu.backend()));
    }
    assert_eq!(
        capacities,
        [Some(1), Some(2), Some(2)],
        "{name}: batch capacities"
    );
    assert_eq!(pipelines, [2, 2, 2], "{name}: pipelines after each frame");
}

#[cfg(feature = "wgpu")]
#[path = "gpu_system/picture.rs"]
mod picture;

#[cfg(feature = "wgpu")]
mod wgpu_back_end {
    use super::picture::draw;
    use super::*;
    use sinew::skinning::gpu::wgpu;
    use sinew::skinning::gpu::wgpu_backend::WgpuSkinner;

    #[test]
    fn every_model_matches_the_cpu() {
        models_match_the_cpu(WgpuSkinner::standalone, "wgpu");
    }

    #[test]
    fn crowd_survives_spawns_and_despawns() {
        super::crowd_survives_spawns_and_despawns(WgpuSkinner::standalone, "wgpu", u32::MAX);
        // Three instances a batch: slots move between batches too.
        super::crowd_survives_spawns_and_despawns(WgpuSkinner::standalone, "wgpu", 3);
    }

    #[test]
    fn crowd_of_many_pieces() {
        super::crowd_of_many_pieces(WgpuSkinner::standalone, "wgpu");
    }

    #[test]
    fn a_node_without_its_joints_is_in_its_bind_pose() {
        super::a_node_without_its_joints_is_in_its_bind_pose(WgpuSkinner::standalone, "wgpu");
    }

    #[test]
    fn two_layouts_in_one_frame() {
        super::two_layouts_in_one_frame(WgpuSkinner::standalone, "wgpu", |s| s.pipeline_count());
    }

    /// An engine's buffer: sinew writes the layout's streams at the engine's offset and no
    /// other byte.
    #[test]
    fn engine_buffer_is_written_only_where_the_layout_says() {
        let Some(skinner) = available(WgpuSkinner::standalone) else {
            return;
        };
        let device = skinner.device().clone();
        let queue = skinner.queue().clone();
        let asset = GltfAsset::demo();
        let mut world = World::new();
        asset.spawn(&mut world).unwrap();
        asset.spawn(&mut world).unwrap();
        TransformPropagation::new().run(&mut world).unwrap();
        let expected = cpu_vertices(&mut world, &mut SkinningSystem::new());

        const BASE: u64 = 256;
        const SIZE: u64 = 1 << 20;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("engine vertices"),
            size: SIZE,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::VERTEX
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&buffer, 0, &vec![0xAB; SIZE as usize]);
        let handed = buffer.clone();
        let format = OutputFormat {
            format: VertexFormat::Float32x3,
            tangents: false,
            ..OutputFormat::default()
        };
        let requests = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = requests.clone();
        let mut gpu = GpuSkinningSystem::new(skinner)
            .with_output_format(format)
            .with_output_allocator(move |request| {
                seen.lock().unwrap().push(request.layout);
                Some((handed.clone(), BASE))
            });
        compare(&mut gpu, &mut world, &expected, 2e-4, "wgpu engine buffer");
        let requests = requests.lock().unwrap().clone();
        assert_eq!(requests.len(), 1, "one primitive batch");
        let mut layout = requests[0];
        layout.base_offset = BASE;
        assert_eq!(layout.position.stride, 24, "packed position + normal");
        assert!(layout.tangent.is_none());

        // The buffer, read back whole: bytes outside [BASE, end) are untouched.
        let bytes = read_buffer(&device, &queue, &buffer, SIZE);
        assert!(bytes[..BASE as usize].iter().all(|&b| b == 0xAB));
        assert!(bytes[layout.end() as usize..].iter().all(|&b| b == 0xAB));
        // The component points into the engine's buffer, each instance at its own offset.
        let mut offsets: Vec<u64> = world
            .query::<&GpuSkinnedMesh<wgpu::Buffer>>()
            .iter()
            .map(|s| {
                let slot = s.primitives[0].as_ref().unwrap();
                assert_eq!(slot.buffer, buffer);
                slot.layout.base_offset
            })
            .collect();
        offsets.sort_unstable();
        assert_eq!(offsets, [BASE, BASE + layout.instance_stride]);
    }

    fn read_buffer(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        buffer: &wgpu::Buffer,
        size: u64,
    ) -> Vec<u8> {
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
        queue.submit([encoder.finish()]);
        staging.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
        device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        let view = staging.get_mapped_range(..).unwrap();
        view.to_vec()
    }

    /// The engine's path: the compute pass and the draw in one encoder, the batch's output
    /// bound in place as the vertex buffer (no read-back of vertices). The picture is the one
    /// drawn from the CPU back end's vertices, and it changes as the character moves.
    #[test]
    fn output_buffer_draws_in_place() {
        let Some(skinner) = available(WgpuSkinner::standalone) else {
            return;
        };
        let (device, queue) = (skinner.device().clone(), skinner.queue().clone());
        let asset = GltfAsset::demo();
        let mut world = World::new();
        let instance = asset.spawn(&mut world).unwrap();
        let mut player = AnimationPlayer::new(&instance).unwrap();
        player.play_named("Walk").unwrap();
        world.insert_one(instance.roots[0], player).unwrap();
        let body = instance.entity(1).unwrap();
        let primitive = &asset.meshes[0].primitives[0];
        let indices = primitive.indices.clone().expect("the demo is indexed");
        let (lo, hi) = primitive.bounds().unwrap();
        let (lo, hi) = (sinew::glam::Vec3::from(lo), sinew::glam::Vec3::from(hi));
        let k = 1.6 / (hi - lo).max_element();
        let view_projection =
            sinew::glam::Mat4::from_translation(sinew::glam::Vec3::new(0.0, 0.0, 0.5))
                * sinew::glam::Mat4::from_scale(sinew::glam::Vec3::new(k, k, 0.1 * k))
                * sinew::glam::Mat4::from_translation(-0.5 * (lo + hi));
        let format = OutputFormat {
            format: VertexFormat::Float32x3,
            tangents: false,
            ..OutputFormat::default()
        };
        let mut gpu = GpuSkinningSystem::new(skinner).with_output_format(format);
        let mut cpu = SkinningSystem::new();
        let mut propagation = TransformPropagation::new();
        let mut pictures = Vec::new();
        for dt in [0.0, 0.4] {
            animate(&mut world, dt);
            propagation.run(&mut world).unwrap();
            assert!(gpu.prepare(&mut world).unwrap().errors.is_empty());
            let slot = world
                .get::<&GpuSkinnedMesh<wgpu::Buffer>>(body)
                .unwrap()
                .primitives[0]
                .clone()
                .unwrap();
            assert_eq!(slot.layout.position.stride, 24);
            let mut encoder = device.create_command_encoder(&Default::default());
            gpu.encode(&mut encoder);
            let in_place = draw(
                &device,
                &queue,
                encoder,
                &slot.buffer,
                slot.layout.base_offset,
                &indices,
                view_projection,
            );

            // The same draw from the CPU's vertices, uploaded in the same 24-byte records.
            cpu.run(&mut world);
            let records: Vec<f32> = {
                let skinned = world.get::<&SkinnedMesh>(body).unwrap();
                let v = &skinned.primitives[0];
                v.positions
                    .iter()
                    .zip(v.normals.as_ref().unwrap())
                    .flat_map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]])
                    .collect()
            };
            let upload = device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size: (records.len() * 4) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&upload, 0, bytemuck::cast_slice(&records));
            let encoder = device.create_command_encoder(&Default::default());
            let from_cpu = draw(
                &device,
                &queue,
                encoder,
                &upload,
                0,
                &indices,
                view_projection,
            );

            let lit = in_place.iter().filter(|&&p| p).count();
            let differ = in_place
                .iter()
                .zip(&from_cpu)
                .filter(|(a, b)| a != b)
                .count();
            assert!(lit > 500, "only {lit} pixels drawn");
            assert!(
                differ * 200 < lit,
                "{differ} of {lit} pixels differ from the CPU's picture"
            );
            pictures.push(in_place);
        }
        let moved = pictures[0]
            .iter()
            .zip(&pictures[1])
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            moved > 50,
            "the picture did not change as the character walked ({moved} pixels)"
        );
    }

    /// The device lost in the middle of a game: the system's next frame is a `GpuError`, not a
    /// panic, and a system on a new device takes over every node (`compare` checks that each
    /// node's component is its slot in the new system's batches and the vertices are right).
    #[test]
    fn device_lost_then_a_new_device() {
        let Some(skinner) = available(WgpuSkinner::standalone) else {
            return;
        };
        let asset = GltfAsset::demo();
        let mut world = World::new();
        asset.spawn(&mut world).unwrap();
        TransformPropagation::new().run(&mut world).unwrap();
        let expected = cpu_vertices(&mut world, &mut SkinningSystem::new());
        let device = skinner.device().clone();
        let mut gpu = GpuSkinningSystem::new(skinner);
        gpu.run(&mut world).unwrap();
        device.destroy();
        let lost = gpu.run(&mut world).and_then(|_| gpu.backend_mut().wait());
        assert!(
            matches!(
                lost,
                Err(GpuError::DeviceLost(_)) | Err(GpuError::Backend(_))
            ),
            "{lost:?}"
        );
        drop(gpu);

        let mut gpu = GpuSkinningSystem::new(WgpuSkinner::standalone().unwrap());
        compare(
            &mut gpu,
            &mut world,
            &expected,
            2e-4,
            "wgpu after device loss",
        );
    }

    /// A buffer without STORAGE usage is refused with an error, not a panic.
    #[test]
    fn engine_buffer_without_storage_is_an_error() {
        let Some(skinner) = available(WgpuSkinner::standalone) else {
            return;
        };
        let buffer = skinner.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("vertex only"),
            size: 1 << 20,
            usage: wgpu::BufferUsages::VERTEX,
            mapped_at_creation: false,
        });
        let asset = GltfAsset::demo();
        let mut world = World::new();
        asset.spawn(&mut world).unwrap();
        let mut gpu = GpuSkinningSystem::new(skinner)
            .with_output_allocator(move |_| Some((buffer.clone(), 0)));
        match gpu.run(&mut world) {
            Err(GpuError::InvalidInput(e)) => assert!(e.contains("STORAGE"), "{e}"),
            other => panic!("expected an error, got {other:?}"),
        }
    }
}

#[cfg(feature = "vulkan")]
mod vulkan_back_end {
    use super::*;
    use sinew::skinning::gpu::ash::vk;
    use sinew::skinning::gpu::vulkan::{VulkanEngineBuffer, VulkanSkinner};

    /// An engine's `vk::Buffer` (host-visible here, so the test can look at every byte):
    /// sinew writes the layout's streams at the engine's offset and nothing else.
    #[test]
    fn engine_buffer_is_written_only_where_the_layout_says() {
        let Some(skinner) = available(VulkanSkinner::standalone) else {
            return;
        };
        const BASE: u64 = 512;
        const SIZE: u64 = 1 << 20;
        let device = skinner.device().clone();
        let memory_types = unsafe {
            // SAFETY: the physical device belongs to the instance.
            skinner
                .instance()
                .get_physical_device_memory_properties(skinner.physical_device())
        };
        // SAFETY: valid create and allocate infos on the skinner's live device; the buffer is
        // bound once, mapped once, and destroyed below before the device (owned by the
        // skinner) goes.
        let (buffer, memory, mapped) = unsafe {
            let buffer = device
                .create_buffer(
                    &vk::BufferCreateInfo::default().size(SIZE).usage(
                        vk::BufferUsageFlags::STORAGE_BUFFER
                            | vk::BufferUsageFlags::VERTEX_BUFFER
                            | vk::BufferUsageFlags::TRANSFER_SRC,
                    ),
                    None,
                )
                .unwrap();
            let needs = device.get_buffer_memory_requirements(buffer);
            let host =
                vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
            let index = (0..memory_types.memory_type_count)
                .find(|&i| {
                    needs.memory_type_bits & (1 << i) != 0
                        && memory_types.memory_types[i as usize]
                            .property_flags
                            .contains(host)
                })
                .expect("a host-visible memory type");
            let memory = device
                .allocate_memory(
                    &vk::MemoryAllocateInfo::default()
                        .allocation_size(needs.size)
                        .memory_type_index(index),
                    None,
                )
                .unwrap();
            device.bind_buffer_memory(buffer, memory, 0).unwrap();
            let mapped = device
                .map_memory(memory, 0, SIZE, vk::MemoryMapFlags::empty())
                .unwrap() as *mut u8;
            std::ptr::write_bytes(mapped, 0xAB, SIZE as usize);
            (buffer, memory, mapped)
        };
        let asset = GltfAsset::demo();
        let mut world = World::new();
        asset.spawn(&mut world).unwrap();
        asset.spawn(&mut world).unwrap();
        TransformPropagation::new().run(&mut world).unwrap();
        let expected = cpu_vertices(&mut world, &mut SkinningSystem::new());
        let format = OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            ..OutputFormat::default()
        };
        let layouts = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = layouts.clone();
        let mut gpu = GpuSkinningSystem::new(skinner)
            .with_output_format(format)
            .with_output_allocator(move |request| {
                seen.lock().unwrap().push(request.layout);
                // SAFETY: the buffer is this device's, has STORAGE usage, SIZE bytes, bound
                // memory, and outlives the batches' GPU work (destroyed after a wait below).
                Some((unsafe { VulkanEngineBuffer::new(buffer, SIZE, true) }, BASE))
            });
        compare(
            &mut gpu,
            &mut world,
            &expected,
            2e-4,
            "vulkan engine buffer",
        );
        gpu.backend_mut().wait().unwrap();
        let mut layout = layouts.lock().unwrap()[0];
        layout.base_offset = BASE;
        // SAFETY: the memory is mapped, coherent and SIZE bytes; the GPU is idle.
        let bytes = unsafe { std::slice::from_raw_parts(mapped, SIZE as usize) };
        assert!(bytes[..BASE as usize].iter().all(|&b| b == 0xAB));
        assert!(bytes[layout.end() as usize..].iter().all(|&b| b == 0xAB));
        assert!(bytes[BASE as usize..layout.end() as usize]
            .iter()
            .any(|&b| b != 0xAB));
        // SAFETY: no GPU work is pending (waited); the batches only hold the handle.
        unsafe {
            device.unmap_memory(memory);
            device.destroy_buffer(buffer, None);
            device.free_memory(memory, None);
        }
        drop(gpu);
    }

    #[test]
    fn every_model_matches_the_cpu() {
        models_match_the_cpu(VulkanSkinner::standalone, "vulkan");
    }

    #[test]
    fn crowd_survives_spawns_and_despawns() {
        super::crowd_survives_spawns_and_despawns(VulkanSkinner::standalone, "vulkan", u32::MAX);
        super::crowd_survives_spawns_and_despawns(VulkanSkinner::standalone, "vulkan", 3);
    }

    #[test]
    fn crowd_of_many_pieces() {
        super::crowd_of_many_pieces(VulkanSkinner::standalone, "vulkan");
    }

    #[test]
    fn a_node_without_its_joints_is_in_its_bind_pose() {
        super::a_node_without_its_joints_is_in_its_bind_pose(VulkanSkinner::standalone, "vulkan");
    }

    #[test]
    fn two_layouts_in_one_frame() {
        super::two_layouts_in_one_frame(VulkanSkinner::standalone, "vulkan", |s| {
            s.pipeline_count()
        });
    }
}
