//! [`Runtime`]: the three per-frame systems in the order they must run.

use sinew_animation::ik::IkError;
use sinew_animation::PlayerEvent;
use sinew_scene::hecs::{Entity, World};
use sinew_skinning::{SkinningReport, SkinningSystem};
use sinew_transform::{Prefetch, TransformError, TransformPropagation};

/// What one [`Runtime::update`] did, besides the components it wrote.
#[derive(Debug, Default)]
pub struct FrameReport {
    /// Mesh nodes deformed, and those skipped with why.
    pub skinning: SkinningReport,
    /// IK constraints refused this frame (their joints kept the animated pose), and why.
    pub ik_refused: Vec<(Entity, IkError)>,
}

/// Why a [`Runtime::update`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// `Parent` links form a cycle; every other entity was still updated.
    #[error(transparent)]
    Transform(#[from] TransformError),
    /// The GPU back end failed (device lost, out of memory): skin on the CPU or make a new
    /// back end.
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    #[error(transparent)]
    Gpu(#[from] sinew_skinning::gpu::GpuError),
}

/// Runs sinew's per-frame systems on a world, in data-flow order:
///
/// 1. [`sinew_animation::animate`]: advances every `AnimationPlayer`, writes `Transform` and
///    `MorphWeights` (and, when [collecting events](Runtime::collect_events), moves the
///    players' events into the runtime's list);
/// 2. [`TransformPropagation::run`]: writes `GlobalTransform` from `Transform` / `LocalMatrix`
///    and `Parent`, then [`sinew_animation::ik::solve_ik`]: corrects the `GlobalTransform`s of
///    the chains of any IK constraint components (nothing to do without them);
/// 3. [`SkinningSystem::run`] (CPU back end): writes `SkinnedMesh` from the mesh and skin
///    bindings, `MorphWeights` and the fresh `GlobalTransform`s; or, in a runtime made with
///    `Runtime::with_gpu` (features `wgpu`, `vulkan`), the `GpuSkinningSystem` given to it,
///    which writes `GpuSkinnedMesh` and the GPU's output buffers and submits the dispatches.
///
/// It owns the systems' caches (the propagation order, the prepared meshes or GPU batches),
/// so keep one `Runtime` per world. Engines that interleave their own systems, or record the
/// GPU dispatches into their own command encoder, call the three steps themselves instead.
///
/// ```
/// use sinew::prelude::*;
/// use sinew::hecs::World;
///
/// let asset = GltfAsset::demo();
/// let mut world = World::new();
/// let instance = asset.spawn(&mut world)?;
/// let mut player = AnimationPlayer::new(&instance)?;
/// player.play_named("Walk")?.set_loop_mode(LoopMode::Repeat);
/// world.insert_one(instance.roots[0], player)?;
///
/// let mut runtime = Runtime::new();
/// for _frame in 0..3 {
///     let report = runtime.update(&mut world, 1.0 / 60.0)?;
///     assert!(report.skinning.errors.is_empty());
/// }
/// // The skinned vertices of the character's mesh node, in that node's space.
/// let body = instance.entity(1).unwrap();
/// let skinned = world.get::<&SkinnedMesh>(body)?;
/// assert_eq!(skinned.primitives[0].positions.len(), asset.meshes[0].primitives[0].vertex_count);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Runtime {
    /// The transform propagation system and its cached order. It prefetches the rows it
    /// writes ([`Prefetch::Always`]): skinning has streamed through the caches since the last
    /// frame's propagation.
    pub propagation: TransformPropagation,
    /// The CPU skinning system and its prepared-mesh cache (unused with a GPU system).
    pub skinning: SkinningSystem,
    /// The GPU skinning system, when skinning runs on the GPU.
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    gpu: Option<Box<dyn sinew_skinning::gpu::GpuSkinningStep>>,
    /// Every player's events since the engine last drained them, when collecting.
    events: Vec<PlayerEvent>,
    collect_events: bool,
}

impl std::fmt::Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("Runtime");
        d.field("propagation", &self.propagation)
            .field("events", &self.events.len())
            .field("skinning", &self.skinning);
        #[cfg(any(feature = "wgpu", feature = "vulkan"))]
        d.field("gpu", &self.gpu.is_some());
        d.finish()
    }
}

impl Default for Runtime {
    fn default() -> Self {
        Self {
            propagation: TransformPropagation::new().with_prefetch(Prefetch::Always),
            skinning: SkinningSystem::new(),
            #[cfg(any(feature = "wgpu", feature = "vulkan"))]
            gpu: None,
            events: Vec::new(),
            collect_events: false,
        }
    }
}

impl Runtime {
    /// A runtime with empty caches (they fill on the first [`update`](Self::update)),
    /// skinning on the CPU.
    pub fn new() -> Self {
        Self::default()
    }

    /// A runtime that skins with `gpu` (a `GpuSkinningSystem` on the wgpu or Vulkan back end):
    /// each [`update`](Self::update) runs animate → propagate → GPU skinning, submitting the
    /// dispatches on the back end's queue.
    ///
    /// ```
    /// use sinew::prelude::*;
    /// use sinew::hecs::World;
    /// use sinew::skinning::gpu::{wgpu_backend::{WgpuSkinnedMesh, WgpuSkinner}, GpuError, GpuSkinningSystem};
    ///
    /// let skinner = match WgpuSkinner::standalone() {
    ///     Ok(s) => s,
    ///     Err(GpuError::NoAdapter(_)) => return Ok(()), // no GPU: Runtime::new() skins on the CPU
    ///     Err(e) => return Err(e.into()),
    /// };
    /// let asset = GltfAsset::demo();
    /// let mut world = World::new();
    /// let instance = asset.spawn(&mut world)?;
    /// let mut runtime = Runtime::with_gpu(GpuSkinningSystem::new(skinner));
    /// runtime.update(&mut world, 1.0 / 60.0)?;
    /// // Where the body's skinned vertices are: a buffer to bind as the vertex buffer.
    /// let body = instance.entity(1).unwrap();
    /// let out = world.get::<&WgpuSkinnedMesh>(body)?;
    /// assert!(out.primitives[0].is_some());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    pub fn with_gpu<B>(gpu: sinew_skinning::gpu::GpuSkinningSystem<B>) -> Self
    where
        sinew_skinning::gpu::GpuSkinningSystem<B>: sinew_skinning::gpu::GpuSkinningStep,
        B: sinew_skinning::gpu::GpuSkinningBackend + 'static,
    {
        Self {
            gpu: Some(Box::new(gpu)),
            ..Self::default()
        }
    }

    /// The GPU skinning system given to [`with_gpu`](Self::with_gpu), if its back end is `B`
    /// (for its batches, read-back and recording calls).
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    pub fn gpu<B>(&mut self) -> Option<&mut sinew_skinning::gpu::GpuSkinningSystem<B>>
    where
        B: sinew_skinning::gpu::GpuSkinningBackend + 'static,
    {
        self.gpu.as_mut()?.as_any_mut().downcast_mut()
    }

    /// Collects the events of every player that records them
    /// ([`AnimationPlayer::record_events`](sinew_animation::AnimationPlayer::record_events))
    /// into one list after each update's animation step, to read with
    /// [`events`](Self::events) / [`drain_events`](Self::drain_events) (off by default: the
    /// players keep their own queues). The list keeps what the engine has not drained, however
    /// many frames later it reads; turning collection off keeps it too.
    ///
    /// ```
    /// use sinew::prelude::*;
    /// use sinew::hecs::World;
    ///
    /// let mut asset = GltfAsset::demo();
    /// asset.add_marker("Walk", 0.25, "footstep")?;
    /// let mut world = World::new();
    /// let instance = asset.spawn(&mut world)?;
    /// let mut player = AnimationPlayer::new(&instance)?;
    /// player.record_events(true);
    /// player.play_named("Walk")?.set_loop_mode(LoopMode::Repeat);
    /// let character = world.spawn((player,));
    ///
    /// let mut runtime = Runtime::new();
    /// runtime.collect_events(true);
    /// for _frame in 0..30 {
    ///     runtime.update(&mut world, 1.0 / 60.0)?;
    /// }
    /// let footsteps = runtime
    ///     .drain_events()
    ///     .filter(|e| e.entity == character)
    ///     .filter(|e| matches!(&e.event, AnimationEvent::Marker { name, .. } if name == "footstep"))
    ///     .count();
    /// assert_eq!(footsteps, 1);
    /// assert!(runtime.events().is_empty());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn collect_events(&mut self, on: bool) {
        self.collect_events = on;
    }

    /// The events collected since the last [`drain_events`](Self::drain_events): each
    /// player's oldest first, with the player's entity.
    pub fn events(&self) -> &[PlayerEvent] {
        &self.events
    }

    /// Takes the collected events (see [`events`](Self::events)).
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, PlayerEvent> {
        self.events.drain(..)
    }

    /// Advances animation by `dt` seconds, propagates transforms, solves IK constraints and
    /// skins every mesh node.
    ///
    /// Each step runs in parallel on the current rayon pool; call it from inside the pool
    /// (`ThreadPool::install`, as `sinew bench` does), so that each parallel step does not
    /// block the calling thread and wake every worker.
    ///
    /// # Errors
    /// [`RuntimeError::Transform`] when `Parent` links form a cycle (made with plain `hecs`
    /// calls); every other entity was still updated. With a GPU system, its device errors.
    /// Skinning problems of single nodes (a despawned joint, say) are listed in the returned
    /// report instead, and those nodes are skipped.
    pub fn update(&mut self, world: &mut World, dt: f32) -> Result<FrameReport, RuntimeError> {
        sinew_animation::animate(world, dt);
        if self.collect_events {
            sinew_animation::collect_events(world, &mut self.events);
        }
        self.propagation.run(world)?;
        let ik_refused = sinew_animation::ik::solve_ik(world);
        #[cfg(any(feature = "wgpu", feature = "vulkan"))]
        if let Some(gpu) = &mut self.gpu {
            let skinning = gpu.run(world)?;
            return Ok(FrameReport {
                skinning,
                ik_refused,
            });
        }
        Ok(FrameReport {
            skinning: self.skinning.run(world),
            ik_refused,
        })
    }
}
