//! [`Runtime`]: the three per-frame systems in the order they must run.

use sinew_scene::hecs::World;
use sinew_skinning::{SkinningReport, SkinningSystem};
use sinew_transform::{Prefetch, TransformError, TransformPropagation};

/// Runs sinew's per-frame systems on a world, in data-flow order:
///
/// 1. [`sinew_animation::animate`]: advances every `AnimationPlayer`, writes `Transform` and
///    `MorphWeights`;
/// 2. [`TransformPropagation::run`]: writes `GlobalTransform` from `Transform` / `LocalMatrix`
///    and `Parent`;
/// 3. [`SkinningSystem::run`] (CPU back end): writes `SkinnedMesh` from the mesh and skin
///    bindings, `MorphWeights` and the fresh `GlobalTransform`s.
///
/// It owns the two systems' caches (the propagation order, the prepared meshes), so keep one
/// `Runtime` per world. Engines that skin on the GPU, or interleave their own systems, call the
/// three steps themselves instead.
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
///     assert!(report.errors.is_empty());
/// }
/// // The skinned vertices of the character's mesh node, in that node's space.
/// let body = instance.entity(1).unwrap();
/// let skinned = world.get::<&SkinnedMesh>(body)?;
/// assert_eq!(skinned.primitives[0].positions.len(), asset.meshes[0].primitives[0].vertex_count);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct Runtime {
    /// The transform propagation system and its cached order. It prefetches the rows it
    /// writes ([`Prefetch::Always`]): skinning has streamed through the caches since the last
    /// frame's propagation.
    pub propagation: TransformPropagation,
    /// The CPU skinning system and its prepared-mesh cache.
    pub skinning: SkinningSystem,
}

impl Default for Runtime {
    fn default() -> Self {
        Self {
            propagation: TransformPropagation::new().with_prefetch(Prefetch::Always),
            skinning: SkinningSystem::new(),
        }
    }
}

impl Runtime {
    /// A runtime with empty caches (they fill on the first [`update`](Self::update)).
    pub fn new() -> Self {
        Self::default()
    }

    /// Advances animation by `dt` seconds, propagates transforms and skins every mesh node.
    ///
    /// Each step runs in parallel on the current rayon pool; call it from inside the pool
    /// (`ThreadPool::install`, as `sinew bench` does), so that each parallel step does not
    /// block the calling thread and wake every worker.
    ///
    /// # Errors
    /// [`TransformError`] when `Parent` links form a cycle (made with plain `hecs` calls);
    /// every other entity was still updated. Skinning problems of single nodes (a despawned
    /// joint, say) are listed in the returned report instead, and those nodes are skipped.
    pub fn update(&mut self, world: &mut World, dt: f32) -> Result<SkinningReport, TransformError> {
        sinew_animation::animate(world, dt);
        self.propagation.run(world)?;
        Ok(self.skinning.run(world))
    }
}
