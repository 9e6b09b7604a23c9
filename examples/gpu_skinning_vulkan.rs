//! GPU skinning inside an engine that drives Vulkan itself through ash: the engine owns the
//! instance, device, queue and command buffer; sinew's `GpuSkinningSystem` records the
//! dispatches of a crowd of the built-in demo character (or FILE) into the engine's command
//! buffer, followed by the compute-write → vertex-read barrier, and the engine then binds each
//! mesh node's `GpuSkinnedMesh` buffer (at its offset) as a vertex buffer in its render pass.
//! The example checks the GPU's vertices against the CPU back end's.
//!
//! ```sh
//! cargo run --release --example gpu_skinning_vulkan --features vulkan [FILE.glb]
//! ```
use sinew::hecs::World;
use sinew::prelude::*;
use sinew::skinning::gpu::ash::{self, vk};
use sinew::skinning::gpu::vulkan::{VulkanSkinnedMesh, VulkanSkinner};
use sinew::skinning::gpu::GpuSkinningSystem;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let Some(engine) = Engine::new()? else {
        return Ok(());
    };
    let result = run(&engine);
    engine.destroy();
    result
}

/// The engine's Vulkan objects (sinew does not create them).
struct Engine {
    /// The loader: it must outlive every object made through it.
    _entry: ash::Entry,
    instance: ash::Instance,
    physical: vk::PhysicalDevice,
    family: u32,
    device: ash::Device,
    queue: vk::Queue,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

impl Engine {
    /// A device with a graphics + compute queue, a command buffer and a fence; `None` (said
    /// on stderr) without a Vulkan loader or such a device.
    fn new() -> Result<Option<Self>, Error> {
        // SAFETY: loads the system Vulkan loader; ash checks the entry points it resolves.
        let entry = match unsafe { ash::Entry::load() } {
            Ok(e) => e,
            Err(e) => {
                eprintln!("no Vulkan loader ({e}); an engine would fall back to CPU skinning");
                return Ok(None);
            }
        };
        let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_1);
        // SAFETY: the create info lives through the call.
        let instance = unsafe {
            entry.create_instance(
                &vk::InstanceCreateInfo::default().application_info(&app),
                None,
            )?
        };
        // SAFETY: the instance is valid.
        let physical = unsafe { instance.enumerate_physical_devices()? };
        let Some((physical, family)) = physical.into_iter().find_map(|pd| {
            // SAFETY: `pd` comes from this instance.
            let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
            families
                .iter()
                .position(|f| {
                    f.queue_flags
                        .contains(vk::QueueFlags::COMPUTE | vk::QueueFlags::GRAPHICS)
                })
                .map(|i| (pd, i as u32))
        }) else {
            eprintln!("no Vulkan device with a graphics+compute queue; fall back to CPU skinning");
            // SAFETY: nothing else was created from the instance.
            unsafe { instance.destroy_instance(None) };
            return Ok(None);
        };
        let priorities = [1.0];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        // SAFETY: `physical` belongs to `instance`; the create info lives through the call.
        let device = unsafe {
            instance.create_device(
                physical,
                &vk::DeviceCreateInfo::default().queue_create_infos(&queue_info),
                None,
            )?
        };
        // SAFETY: the device has one queue of `family`.
        let queue = unsafe { device.get_device_queue(family, 0) };
        // SAFETY: valid create infos on a valid device.
        let (pool, cmd, fence) = unsafe {
            let pool = device.create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            )?;
            let cmd = device.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )?[0];
            (pool, cmd, device.create_fence(&Default::default(), None)?)
        };
        Ok(Some(Engine {
            _entry: entry,
            instance,
            physical,
            family,
            device,
            queue,
            pool,
            cmd,
            fence,
        }))
    }

    /// Records sinew's dispatches into the engine's command buffer, then the barrier before
    /// the vertex reads, submits it and waits for it.
    fn submit_frame(&self, skinning: &GpuSkinningSystem<VulkanSkinner>) -> Result<(), Error> {
        let (device, cmd) = (&self.device, self.cmd);
        // SAFETY: `cmd` is a primary command buffer of this device, not pending (we waited
        // on its fence before this frame's `prepare`), recorded outside a render pass; the
        // batches outlive the submission.
        unsafe {
            device.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())?;
            skinning.record(cmd);
            // COMPUTE_SHADER/SHADER_WRITE → VERTEX_INPUT/VERTEX_ATTRIBUTE_READ
            skinning.backend().record_vertex_barrier(cmd);
            // ... the engine's render pass binds each node's GpuSkinnedMesh buffer here ...
            device.end_command_buffer(cmd)?;
            let cmds = [cmd];
            device.queue_submit(
                self.queue,
                &[vk::SubmitInfo::default().command_buffers(&cmds)],
                self.fence,
            )?;
            device.wait_for_fences(&[self.fence], true, u64::MAX)?;
            device.reset_fences(&[self.fence])?;
        }
        Ok(())
    }

    /// Destroys the engine's objects, once sinew's are dropped.
    fn destroy(self) {
        // SAFETY: all work finished (fence waited); sinew's objects are dropped (`run`
        // returned); destroyed once.
        unsafe {
            self.device.destroy_fence(self.fence, None);
            self.device.destroy_command_pool(self.pool, None);
            self.device.destroy_device(None);
            self.instance.destroy_instance(None);
        }
    }
}

/// The crowd on the engine's device, three frames, and the engine's check of one body.
fn run(engine: &Engine) -> Result<(), Error> {
    // --- The scene, as with CPU skinning: a crowd at different phases. ---
    let asset = match std::env::args().nth(1) {
        Some(path) => GltfAsset::from_path(path)?,
        None => GltfAsset::demo(),
    };
    let mut world = World::new();
    let mut characters = Vec::new();
    for i in 0..100 {
        let character = asset.spawn(&mut world)?;
        let mut player = AnimationPlayer::new(&character)?;
        if !asset.animations.is_empty() {
            let clip = player.play(0)?;
            clip.set_loop_mode(LoopMode::Repeat);
            clip.seek(0.01 * i as f32);
        }
        world.insert_one(character.roots[0], player)?;
        characters.push(character);
    }

    // --- Start-up: sinew on the engine's device. ---
    // SAFETY: the handles belong together, `family` supports compute, and the device
    // outlives the skinner and its batches (dropped at the end of this function, before
    // `Engine::destroy`).
    let skinner = unsafe {
        VulkanSkinner::new(
            &engine.instance,
            &engine.device,
            engine.physical,
            engine.family,
            engine.queue,
        )?
    };
    println!("device: {}", skinner.device_name());
    let mut skinning = GpuSkinningSystem::new(skinner);
    let mut propagation = TransformPropagation::new();

    for frame in 0..3 {
        // --- Per frame: animate, propagate, sinew's upload... ---
        animate(&mut world, 1.0 / 30.0);
        propagation.run(&mut world)?;
        let report = skinning.prepare(&mut world)?;
        assert!(report.errors.is_empty(), "{:?}", report.errors);
        // --- ...and its dispatches recorded into the engine's command buffer. ---
        engine.submit_frame(&skinning)?;
        println!(
            "frame {frame}: skinned {} mesh nodes in the engine's command buffer",
            skinning.node_count()
        );
    }
    check_against_cpu(&mut world, &mut skinning, &characters[7])
}

/// Where `character`'s body is, as the engine's draw would bind it, and the engine's own
/// check: the GPU's vertices are the CPU back end's.
fn check_against_cpu(
    world: &mut World,
    skinning: &mut GpuSkinningSystem<VulkanSkinner>,
    character: &SceneInstance,
) -> Result<(), Error> {
    let body = character
        .entities()
        .find(|&e| world.get::<&VulkanSkinnedMesh>(e).is_ok())
        .ok_or("no skinned mesh node")?;
    let slot = world.get::<&VulkanSkinnedMesh>(body)?.primitives[0]
        .clone()
        .ok_or("primitive 0 is not skinned")?;
    println!(
        "character 7: buffer {:?} from byte {}, {} vertices, {} bytes a vertex",
        slot.buffer, slot.layout.base_offset, slot.layout.vertex_count, slot.layout.position.stride
    );
    let gpu = skinning.read_back(body, 0)?;
    SkinningSystem::new().run(world);
    let cpu = world.get::<&SkinnedMesh>(body)?;
    let worst = gpu
        .positions
        .iter()
        .zip(&cpu.primitives[0].positions)
        .flat_map(|(g, c)| (0..3).map(move |k| (g[k] - c[k]).abs()))
        .fold(0.0f32, f32::max);
    println!("largest GPU - CPU difference: {worst:e}");
    assert!(worst < 1e-3, "GPU and CPU disagree by {worst}");
    Ok(())
}
