//! The ECS layer: prepared meshes, their cache, the [`SkinnedMesh`] component and
//! [`SkinningSystem`].

use std::collections::HashMap;
use std::sync::Arc;

use arrayvec::ArrayVec;
use glam::Mat4;
use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{GlobalTransform, Mesh, MeshBinding, MorphWeights, SkinBinding};

use crate::joints::{check_lengths, joint_matrix};
use crate::prefetch::prefetch;
use crate::{
    compute_joint_matrices, Influences, JointBounds, MorphBlocks, SkinnedBounds, SkinningError,
    SkinningJob, DEFAULT_CHUNK_VERTICES, INSTANCES_AT_ONCE,
};

/// One primitive, prepared for deformation.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedPrimitive {
    /// Its influences, `None` when it is not skinned (no skin on the node, or no
    /// `JOINTS_0`/`WEIGHTS_0` on the primitive): then only morph targets apply.
    pub influences: Option<Influences>,
    /// Which blocks of vertices its morph targets move, `None` without targets.
    pub morph_blocks: Option<MorphBlocks>,
}

/// A mesh prepared once for a skin of a given joint count, shared through `Arc` by every
/// instance of the mesh (see [`SkinningCache`]).
#[derive(Clone, Debug)]
pub struct PreparedMesh {
    mesh: Arc<Mesh>,
    joint_count: usize,
    /// One entry per primitive of the mesh, in glTF order.
    pub primitives: Vec<PreparedPrimitive>,
    /// The per-joint boxes each frame's [`SkinnedBounds`] comes from.
    pub bounds: JointBounds,
}

impl PreparedMesh {
    /// Prepares `mesh` for a skin of `joint_count` joints (`None`: no skin, morph targets only).
    /// Errors on invalid influences (see [`Influences::new`]).
    pub fn new(mesh: Arc<Mesh>, joint_count: Option<usize>) -> Result<Self, SkinningError> {
        let primitives = mesh
            .primitives
            .iter()
            .map(|p| {
                Ok(PreparedPrimitive {
                    influences: match joint_count {
                        Some(joints) => Influences::from_primitive(p, joints)?,
                        None => None,
                    },
                    morph_blocks: (!p.targets.is_empty())
                        .then(|| MorphBlocks::new(&p.targets, p.vertex_count)),
                })
            })
            .collect::<Result<_, SkinningError>>()?;
        let bounds = JointBounds::new(&mesh, joint_count.unwrap_or(0));
        Ok(Self {
            mesh,
            joint_count: joint_count.unwrap_or(0),
            primitives,
            bounds,
        })
    }

    /// The mesh this was prepared from.
    pub fn mesh(&self) -> &Arc<Mesh> {
        &self.mesh
    }

    /// The skin's joint count (0 without a skin).
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// Whether any primitive is skinned.
    pub fn is_skinned(&self) -> bool {
        self.primitives.iter().any(|p| p.influences.is_some())
    }
}

/// Prepared meshes by mesh (`Arc` identity) and joint count, so that every instance of a mesh
/// shares one [`PreparedMesh`]. Failures are cached too, so a broken asset is reported but
/// not re-prepared every frame.
#[derive(Debug, Default)]
pub struct SkinningCache {
    entries: HashMap<(usize, Option<usize>), Result<Arc<PreparedMesh>, SkinningError>>,
    failed_meshes: Vec<Arc<Mesh>>,
}

impl SkinningCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The prepared form of `mesh` for a skin of `joint_count` joints, preparing it on first use.
    pub fn get_or_prepare(
        &mut self,
        mesh: &Arc<Mesh>,
        joint_count: Option<usize>,
    ) -> Result<Arc<PreparedMesh>, SkinningError> {
        // The entry keeps the mesh alive (inside PreparedMesh, or in `failed_meshes`), so its
        // address cannot be reused by another mesh while the key exists.
        let key = (Arc::as_ptr(mesh) as usize, joint_count);
        if let Some(entry) = self.entries.get(&key) {
            return entry.clone();
        }
        let entry = PreparedMesh::new(mesh.clone(), joint_count).map(Arc::new);
        if entry.is_err() {
            self.failed_meshes.push(mesh.clone());
        }
        self.entries.insert(key, entry.clone());
        entry
    }

    /// Number of cached entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the cache is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Drops prepared meshes no instance uses any more (and whose mesh nobody else holds).
    pub fn purge_unused(&mut self) {
        self.entries.retain(|_, e| match e {
            Ok(p) => Arc::strong_count(p) > 1 || Arc::strong_count(&p.mesh) > 1,
            Err(_) => true,
        });
    }
}

/// Deformed vertices of one primitive, in the mesh node's space (draw them with the mesh
/// node's [`GlobalTransform`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkinnedVertices {
    /// Deformed POSITION (empty when the primitive has none).
    pub positions: Vec<[f32; 3]>,
    /// Deformed, unit NORMAL, when the primitive has normals.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Deformed TANGENT (unit xyz, w kept), when the primitive has tangents.
    pub tangents: Option<Vec<[f32; 4]>>,
}

/// Component written by [`SkinningSystem`] on every node whose mesh is skinned or has morph
/// targets: the deformed vertices of each primitive, in the mesh node's space.
#[derive(Clone, Debug)]
pub struct SkinnedMesh {
    /// One entry per primitive of the mesh, in glTF order.
    pub primitives: Vec<SkinnedVertices>,
    prepared: Arc<PreparedMesh>,
    joint_matrices: Vec<Mat4>,
}

impl SkinnedMesh {
    /// Output buffers for `prepared` (allocated once, reused every frame).
    pub fn new(prepared: Arc<PreparedMesh>) -> Self {
        let primitives = prepared
            .mesh
            .primitives
            .iter()
            .map(|p| {
                let n = p.positions.len();
                SkinnedVertices {
                    positions: vec![[0.0; 3]; n],
                    normals: p.normals.as_ref().map(|_| vec![[0.0; 3]; n]),
                    tangents: p.tangents.as_ref().map(|_| vec![[0.0; 4]; n]),
                }
            })
            .collect();
        let joints = prepared.joint_count;
        Self {
            primitives,
            prepared,
            joint_matrices: vec![Mat4::IDENTITY; joints],
        }
    }

    /// The prepared mesh the vertices come from.
    pub fn prepared(&self) -> &Arc<PreparedMesh> {
        &self.prepared
    }

    /// This frame's joint matrices (`inverse(meshGlobal) · jointGlobal · inverseBindMatrix`),
    /// e.g. for a GPU back end; empty without a skin.
    pub fn joint_matrices(&self) -> &[Mat4] {
        &self.joint_matrices
    }

    /// This frame's box: from the prepared joint boxes, or (`exact`) around the deformed
    /// positions.
    fn bounds(&self, weights: &[f32], exact: bool) -> Option<SkinnedBounds> {
        if exact {
            SkinnedBounds::around(
                self.primitives
                    .iter()
                    .flat_map(|p| p.positions.iter().map(|&q| glam::Vec3::from(q))),
            )
        } else {
            self.prepared.bounds.bounds(&self.joint_matrices, weights)
        }
    }

    /// Deforms every primitive with the current joint matrices and `weights`.
    fn deform(&mut self, weights: &[f32], chunk: usize) -> Result<(), SkinningError> {
        for index in 0..self.primitives.len() {
            if let Some(mut job) = self.job(index, weights) {
                if job.vertex_count() > chunk {
                    job.run_parallel(chunk)?;
                } else {
                    job.run()?;
                }
            }
        }
        Ok(())
    }

    /// The job that deforms primitive `index` into its output with the current joint
    /// matrices and `weights` (`None` for a primitive without positions).
    fn job<'a>(&'a mut self, index: usize, weights: &'a [f32]) -> Option<SkinningJob<'a>> {
        let prim = &self.prepared.mesh.primitives[index];
        let prep = &self.prepared.primitives[index];
        let out = &mut self.primitives[index];
        if prim.positions.is_empty() {
            return None;
        }
        let mut job = SkinningJob::new(&prim.positions, &mut out.positions);
        if let (Some(n), Some(o)) = (&prim.normals, &mut out.normals) {
            job = job.normals(n, o);
        }
        if let (Some(t), Some(o)) = (&prim.tangents, &mut out.tangents) {
            job = job.tangents(t, o);
        }
        if let Some(inf) = &prep.influences {
            job = job.skin(&self.joint_matrices, inf);
        }
        if !prim.targets.is_empty() {
            job = job.morph(&prim.targets, weights);
        }
        if let Some(blocks) = &prep.morph_blocks {
            job = job.morph_blocks(blocks);
        }
        Some(job)
    }
}

/// Deforms a few instances of one prepared mesh whose joint matrices are up to date, each
/// primitive's jobs together ([`SkinningJob::run_all`]); `Err` when one of the jobs is
/// invalid, and then nothing of that primitive is deformed.
fn deform_instances(instances: &mut [(&mut SkinnedMesh, &[f32])]) -> Result<(), SkinningError> {
    let primitives = instances.first().map_or(0, |(out, _)| out.primitives.len());
    for index in 0..primitives {
        let mut jobs: ArrayVec<SkinningJob<'_>, INSTANCES_AT_ONCE> = instances
            .iter_mut()
            .filter_map(|(out, weights)| out.job(index, weights))
            .collect();
        SkinningJob::run_all(&mut jobs)?;
    }
    Ok(())
}

/// One destination of [`SkinningSystem::run_into`]: primitive `primitive` of mesh node
/// `node`, deformed into `output`.
#[derive(Debug)]
pub struct SkinTarget<'a> {
    /// The mesh node.
    pub node: Entity,
    /// The primitive's index in the node's mesh.
    pub primitive: usize,
    /// The engine's memory for it.
    pub output: crate::StridedOutput<'a>,
}

/// What one [`SkinningSystem::run`] did.
#[derive(Debug, Default)]
pub struct SkinningReport {
    /// Number of mesh nodes deformed.
    pub deformed: usize,
    /// Mesh nodes left as they were, and why.
    pub errors: Vec<(Entity, SkinningError)>,
}

/// Skins and morphs every mesh node of a world.
///
/// Run it **after transform propagation** (and so after animation): it reads this frame's
/// [`GlobalTransform`]s.
///
/// * Reads: [`MeshBinding`], [`SkinBinding`] (optional), [`MorphWeights`] (optional; else the
///   mesh's default `weights`), [`GlobalTransform`] of the mesh node and of every joint entity.
/// * Writes: [`SkinnedMesh`] on every node whose mesh has a skin with a skinned primitive or
///   has morph targets, inserting it on first run (and again if the node's mesh or skin
///   changes); nodes with static meshes get nothing. Vertices are in the mesh node's space.
///   [`SkinnedBounds`] on the same nodes: the frame's box in that space (from per-joint boxes,
///   or around the vertices with [`with_exact_bounds`](Self::with_exact_bounds)).
///
/// Nodes are deformed in parallel with rayon, large primitives in chunks; nodes sharing a
/// mesh four at a time, each vertex read once for the four ([`SkinningJob::run_all`]), where
/// the mesh fits one chunk, or has no tangents and at least four nodes a thread. Each task
/// takes a few such groups in turn and prefetches the next group's joint lists and joint
/// matrices (allocations of their own, cold in a crowd frame) while it deforms one. The
/// result does not depend on the thread count or on how nodes were grouped. A node whose input is invalid (bad joint indices, a despawned
/// joint) is skipped and listed in the returned [`SkinningReport`].
///
/// ```
/// use std::sync::Arc;
/// use sinew_scene::{GlobalTransform, Mesh, MeshBinding, MorphTarget, MorphWeights, Primitive};
/// use sinew_skinning::{SkinnedMesh, SkinningSystem};
///
/// // A one-vertex mesh with one morph target that moves it up.
/// let prim = Primitive {
///     vertex_count: 1,
///     positions: vec![[0.0, 0.0, 0.0]],
///     targets: vec![MorphTarget { positions: Some(vec![[0.0, 1.0, 0.0]]), ..Default::default() }],
///     ..Default::default()
/// };
/// let mesh = Arc::new(Mesh { name: None, primitives: vec![prim], weights: vec![0.0] });
/// let mut world = hecs::World::new();
/// let node = world.spawn((
///     MeshBinding { mesh, mesh_index: 0, materials: vec![None] },
///     MorphWeights(vec![0.25]),
///     GlobalTransform::default(),
/// ));
/// let mut skinning = SkinningSystem::new();
/// let report = skinning.run(&mut world);
/// assert!(report.errors.is_empty());
/// let out = world.get::<&SkinnedMesh>(node).unwrap();
/// assert_eq!(out.primitives[0].positions, [[0.0, 0.25, 0.0]]);
/// ```
#[derive(Debug)]
pub struct SkinningSystem {
    cache: SkinningCache,
    chunk_vertices: usize,
    exact_bounds: bool,
}

impl Default for SkinningSystem {
    fn default() -> Self {
        Self::new()
    }
}

impl SkinningSystem {
    /// A system with an empty cache and [`DEFAULT_CHUNK_VERTICES`].
    pub fn new() -> Self {
        Self {
            cache: SkinningCache::new(),
            chunk_vertices: DEFAULT_CHUNK_VERTICES,
            exact_bounds: false,
        }
    }

    /// Primitives with more vertices than this are split into parallel chunks of this size.
    pub fn with_chunk_vertices(mut self, chunk_vertices: usize) -> Self {
        self.chunk_vertices = chunk_vertices.max(1);
        self
    }

    /// Writes [`SkinnedBounds`] around the skinned vertices (one pass over the positions of
    /// every deformed node) instead of from the per-joint boxes ([`JointBounds`]: cheaper,
    /// conservative).
    pub fn with_exact_bounds(mut self, exact: bool) -> Self {
        self.exact_bounds = exact;
        self
    }

    /// The prepared-mesh cache.
    pub fn cache(&mut self) -> &mut SkinningCache {
        &mut self.cache
    }

    /// Deforms every mesh node of `world` (see the type's documentation).
    pub fn run(&mut self, world: &mut World) -> SkinningReport {
        let mut report = SkinningReport::default();
        self.attach(world, &mut report);

        let mut query = world.query::<(
            Entity,
            &MeshBinding,
            Option<&SkinBinding>,
            Option<&MorphWeights>,
            &GlobalTransform,
            &mut SkinnedMesh,
            Option<&mut SkinnedBounds>,
        )>();
        let mut work: Vec<_> = query
            .iter()
            .map(|(entity, binding, skin, weights, global, out, bounds)| {
                let weights = weights.map_or(&binding.mesh.weights[..], |w| &w.0[..]);
                (entity, skin, global, out, weights, bounds)
            })
            .collect();
        // Instances of one prepared mesh side by side, so that those of small meshes can be
        // skinned a few at a time (each vertex read once for all of them). Spawned crowds
        // usually come in that order already.
        let mesh_of = |item: &Work<'_>| Arc::as_ptr(&item.3.prepared) as usize;
        if !work.is_sorted_by_key(mesh_of) {
            work.sort_by_key(mesh_of);
        }
        // One view for every task: looking joints up through it touches no shared counter,
        // where each `World::get` would count a borrow of the column on a shared atomic.
        let joint_globals = world.view::<&GlobalTransform>();
        let chunk = self.chunk_vertices;
        let exact = self.exact_bounds;
        let deformed = work.len();
        // Joint matrices in the tasks too: computed on one thread before, through `World::get`,
        // they took ~20 of the ~85 ms of skinning 10,000 Foxes and kept the other threads
        // waiting (BENCHMARKS.md, "Whole pipeline").
        let failed: Vec<(Entity, SkinningError)> = work
            .par_chunk_by_mut(|a, b| mesh_of(a) == mesh_of(b))
            .flat_map(|same| {
                // A few instances at a time where that leaves every thread work: meshes of
                // one chunk, or crowds of at least four instances a thread of a mesh without
                // tangents (whose instances would be skinned one by one anyway, and are
                // better split into chunks). Otherwise one by one, each in parallel chunks.
                let primitives = &same[0].3.prepared.mesh.primitives;
                let small = primitives.iter().all(|p| p.positions.len() <= chunk);
                let crowd = same.len() >= INSTANCES_AT_ONCE * rayon::current_num_threads()
                    && primitives.iter().all(|p| p.tangents.is_none());
                let group = if small || crowd { INSTANCES_AT_ONCE } else { 1 };
                // Several groups a task, so that each group's buffers can be asked for while
                // the group before is deformed; as many as leave every thread a few tasks.
                let tasks = rayon::current_num_threads() * TASKS_PER_THREAD;
                let groups = (same.len().div_ceil(group) / tasks).clamp(1, GROUPS_PER_TASK);
                same.par_chunks_mut(group * groups)
                    .map(move |task| (task, group))
            })
            .flat_map_iter(|(task, group)| deform_task(task, group, &joint_globals, chunk, exact))
            .collect();
        report.deformed = deformed - failed.len();
        report.errors.extend(failed);
        report
    }

    /// Deforms the primitives `targets` name straight into the engine's memory, in parallel,
    /// instead of into [`SkinnedMesh`] components: the same vertices as [`run`](Self::run)
    /// (the same kernels, the same bits), written to each target's [`StridedOutput`](crate::StridedOutput) in the
    /// engine's vertex format.
    ///
    /// * Reads: as [`run`](Self::run), for the targets' nodes only.
    /// * Writes: only the targets' memory (no component, no [`SkinnedBounds`]).
    ///
    /// ```
    /// use sinew_skinning::{SkinTarget, SkinningSystem, StridedOutput, StridedStream};
    ///
    /// let asset = sinew_gltf::GltfAsset::demo();
    /// let mut world = hecs::World::new();
    /// let instance = asset.spawn(&mut world)?;
    /// let body = instance.entity(1).unwrap();
    /// let n = asset.meshes[0].primitives[0].vertex_count;
    /// // The engine's buffer: position (3 floats) and normal (3) in 8-float records.
    /// let mut vertices = vec![0.0f32; 8 * n];
    /// let mut targets = [SkinTarget {
    ///     node: body,
    ///     primitive: 0,
    ///     output: StridedOutput {
    ///         data: &mut vertices,
    ///         position: StridedStream { offset: 0, stride: 8, components: 3 },
    ///         normal: Some(StridedStream { offset: 3, stride: 8, components: 3 }),
    ///         tangent: None,
    ///     },
    /// }];
    /// let mut skinning = SkinningSystem::new();
    /// let report = skinning.run_into(&mut world, &mut targets);
    /// assert!(report.errors.is_empty());
    ///
    /// // The same vertices as `run` writes into `SkinnedMesh`.
    /// skinning.run(&mut world);
    /// let skinned = world.get::<&sinew_skinning::SkinnedMesh>(body)?;
    /// let own = &skinned.primitives[0];
    /// for v in 0..n {
    ///     assert_eq!(vertices[8 * v..8 * v + 3], own.positions[v]);
    ///     assert_eq!(vertices[8 * v + 3..8 * v + 6], own.normals.as_ref().unwrap()[v]);
    /// }
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn run_into(
        &mut self,
        world: &mut World,
        targets: &mut [SkinTarget<'_>],
    ) -> SkinningReport {
        let mut report = SkinningReport::default();
        // Prepared meshes, looked up once per target on this thread.
        let prepared: Vec<Option<Arc<PreparedMesh>>> = {
            let bindings = world.view::<(&MeshBinding, Option<&SkinBinding>)>();
            targets
                .iter()
                .map(|t| {
                    let (binding, skin) = bindings.get(t.node)?;
                    let mesh = &binding.mesh;
                    let joints = skin
                        .map(|s| s.joints.len())
                        .filter(|_| mesh.primitives.iter().any(|p| p.is_skinnable()));
                    match self.cache.get_or_prepare(mesh, joints) {
                        Ok(p) => Some(p),
                        Err(e) => {
                            report.errors.push((t.node, e));
                            None
                        }
                    }
                })
                .collect()
        };
        let nodes = world.view::<(
            &GlobalTransform,
            Option<&SkinBinding>,
            Option<&MorphWeights>,
        )>();
        let joint_globals = world.view::<&GlobalTransform>();
        let failed: Vec<(Entity, SkinningError)> = targets
            .par_iter_mut()
            .zip(prepared)
            .map_init(Vec::new, |matrices, (target, prepared)| {
                let prepared = prepared?;
                let node = target.node;
                let fail = |e| Some((node, e));
                let Some((global, skin, morph)) = nodes.get(node) else {
                    return fail(SkinningError::MissingNodeTransform);
                };
                let mesh = prepared.mesh();
                let Some((primitive, prep)) = mesh
                    .primitives
                    .get(target.primitive)
                    .zip(prepared.primitives.get(target.primitive))
                else {
                    return fail(SkinningError::LengthMismatch {
                        stream: "primitives",
                        len: mesh.primitives.len(),
                        expected: target.primitive + 1,
                    });
                };
                let weights = morph.map_or(&mesh.weights[..], |w| &w.0[..]);
                let mut job =
                    crate::StridedSkinningJob::new(&primitive.positions, target.output.reborrow());
                if let Some(n) = &primitive.normals {
                    job = job.normals(n);
                }
                if let Some(t) = &primitive.tangents {
                    job = job.tangents(t);
                }
                if let (Some(influences), Some(skin)) = (&prep.influences, skin) {
                    matrices.resize(skin.joints.len(), Mat4::IDENTITY);
                    if let Err(e) =
                        joint_matrices_in_view(&joint_globals, skin, global.0.to_mat4(), matrices)
                    {
                        return fail(e);
                    }
                    job = job.skin(matrices, influences);
                }
                if !primitive.targets.is_empty() {
                    job = job.morph(&primitive.targets, weights);
                }
                if let Some(blocks) = &prep.morph_blocks {
                    job = job.morph_blocks(blocks);
                }
                job.run().err().map(|e| (node, e))
            })
            .flatten()
            .collect();
        report.deformed = targets.len() - failed.len() - report.errors.len().min(targets.len());
        report.errors.extend(failed);
        report
    }

    /// Inserts (or replaces) `SkinnedMesh` where it is missing or stale.
    fn attach(&mut self, world: &mut World, report: &mut SkinningReport) {
        let mut new = Vec::new();
        for (entity, binding, skin, current) in world
            .query::<(
                Entity,
                &MeshBinding,
                Option<&SkinBinding>,
                Option<&SkinnedMesh>,
            )>()
            .iter()
        {
            let mesh = &binding.mesh;
            let joints = skin
                .map(|s| s.joints.len())
                .filter(|_| mesh.primitives.iter().any(|p| p.is_skinnable()));
            if !mesh.is_deformed(skin.is_some()) {
                continue;
            }
            if let Some(c) = current {
                if Arc::ptr_eq(&c.prepared.mesh, mesh)
                    && c.prepared.joint_count == joints.unwrap_or(0)
                {
                    continue;
                }
            }
            match self.cache.get_or_prepare(mesh, joints) {
                Ok(prepared) => new.push((entity, SkinnedMesh::new(prepared))),
                Err(e) => report.errors.push((entity, e)),
            }
        }
        for (entity, skinned) in new {
            // Filled by the first deformation; the rest-pose box until then.
            let bounds = skinned.prepared.bounds.rest(&skinned.prepared.mesh.weights);
            // The entity was just returned by a query, so it exists.
            let _ = world.insert(entity, (skinned, bounds));
        }
    }
}

/// One mesh node's part of [`SkinningSystem::run`]: its entity, skin, global transform,
/// output, morph weights and bounds.
type Work<'a> = (
    Entity,
    Option<&'a SkinBinding>,
    &'a GlobalTransform,
    &'a mut SkinnedMesh,
    &'a [f32],
    Option<&'a mut SkinnedBounds>,
);

/// Fewest tasks a thread in [`SkinningSystem::run`], for rayon to balance.
const TASKS_PER_THREAD: usize = 8;

/// Most groups in one of [`SkinningSystem::run`]'s tasks.
const GROUPS_PER_TASK: usize = 8;

/// [`deform_group`] on each group of `group` nodes of `task` in turn, with the buffers of the
/// next group prefetched before each (see [`crate::prefetch`]).
fn deform_task(
    task: &mut [Work<'_>],
    group: usize,
    joint_globals: &hecs::ViewBorrow<&GlobalTransform>,
    chunk: usize,
    exact: bool,
) -> Vec<(Entity, SkinningError)> {
    let mut failed = Vec::new();
    let mut groups = task.chunks_mut(group).peekable();
    if let Some(first) = groups.peek() {
        prefetch_group(first);
    }
    while let Some(this) = groups.next() {
        if let Some(next) = groups.peek() {
            prefetch_group(next);
        }
        failed.extend(deform_group(this, joint_globals, chunk, exact));
    }
    failed
}

/// Asks for the buffers [`deform_group`] reads and writes first for each node of `group`: its
/// skin's joint entities and its joint matrices.
fn prefetch_group(group: &[Work<'_>]) {
    for (_, skin, _, out, _, _) in group {
        if let Some(skin) = skin {
            prefetch(&skin.joints);
        }
        prefetch(&out.joint_matrices);
    }
}

/// Updates the joint matrices of `group` (nodes of one prepared mesh), deforms them (one
/// alone in chunks of `chunk` vertices, several together), and writes their bounds; returns
/// the nodes that failed, and why.
fn deform_group(
    group: &mut [Work<'_>],
    joint_globals: &hecs::ViewBorrow<&GlobalTransform>,
    chunk: usize,
    exact: bool,
) -> Vec<(Entity, SkinningError)> {
    let mut failed = Vec::new();
    let mut ready: ArrayVec<(&mut SkinnedMesh, &[f32]), INSTANCES_AT_ONCE> = ArrayVec::new();
    let mut bounds_of: ArrayVec<_, INSTANCES_AT_ONCE> = ArrayVec::new();
    for (entity, skin, global, out, weights, bounds) in group.iter_mut() {
        let skinned = match skin.filter(|_| out.prepared.joint_count > 0) {
            Some(skin) => update_joint_matrices(joint_globals, skin, global, out),
            None => Ok(()),
        };
        match skinned {
            Ok(()) => {
                ready.push((&mut **out, *weights));
                bounds_of.push((*entity, bounds.as_deref_mut()));
            }
            Err(e) => failed.push((*entity, e)),
        }
    }
    let result = match &mut ready[..] {
        [] => Ok(()),
        [(out, weights)] => out.deform(weights, chunk),
        several => deform_instances(several),
    };
    if result.is_err() {
        // Which of several failed: each alone (invalid input is rare, and the primitive whose
        // jobs were invalid was not written).
        for ((out, weights), (entity, _)) in ready.iter_mut().zip(&bounds_of) {
            if let Err(e) = out.deform(weights, chunk) {
                failed.push((*entity, e));
            }
        }
    }
    for ((out, weights), (entity, bounds)) in ready.iter().zip(bounds_of) {
        if failed.iter().any(|(e, _)| *e == entity) {
            continue;
        }
        if let (Some(bounds), Some(b)) = (bounds, out.bounds(weights, exact)) {
            *bounds = b;
        }
    }
    failed
}

fn update_joint_matrices(
    joint_globals: &hecs::ViewBorrow<&GlobalTransform>,
    skin: &SkinBinding,
    mesh_global: &GlobalTransform,
    out: &mut SkinnedMesh,
) -> Result<(), SkinningError> {
    if skin.joints.len() != out.joint_matrices.len() {
        return Err(SkinningError::LengthMismatch {
            stream: "skin joints",
            len: skin.joints.len(),
            expected: out.joint_matrices.len(),
        });
    }
    joint_matrices_in_view(
        joint_globals,
        skin,
        mesh_global.0.to_mat4(),
        &mut out.joint_matrices,
    )
}

/// The joint matrices of `skin` for a mesh node whose global matrix is `mesh_global`
/// ([`compute_joint_matrices`], glTF 2.0 §3.7.3.3), reading each joint's [`GlobalTransform`]
/// from `world`; `joint_globals` is scratch (cleared and refilled, so that `out` is left as it
/// was when a joint has no `GlobalTransform`). For callers that drive skinning themselves,
/// e.g. a GPU back end fed from the ECS. To fill many instances' matrices from several
/// threads, use [`joint_matrices_in_view`] with one view shared by all.
///
/// **Reads** `GlobalTransform` of every joint entity.
///
/// # Errors
/// [`SkinningError::MissingJointTransform`] for the first joint without a `GlobalTransform`,
/// and the errors of [`compute_joint_matrices`] (lengths).
pub fn joint_matrices_in_world(
    world: &World,
    skin: &SkinBinding,
    mesh_global: Mat4,
    joint_globals: &mut Vec<Mat4>,
    out: &mut [Mat4],
) -> Result<(), SkinningError> {
    let globals = world.view::<&GlobalTransform>();
    joint_globals.clear();
    for (j, &entity) in skin.joints.iter().enumerate() {
        let global = globals
            .get(entity)
            .ok_or(SkinningError::MissingJointTransform(j))?;
        joint_globals.push(global.0.to_mat4());
    }
    compute_joint_matrices(
        mesh_global,
        joint_globals,
        &skin.skin.inverse_bind_matrices,
        out,
    )
}

/// [`joint_matrices_in_world`] in one pass, with no scratch, reading the joints'
/// [`GlobalTransform`]s through a view of the world (`World::view`), which threads can share:
/// lookups through it touch no shared counter (each `World::get` counts a borrow on an
/// atomic). The same bits as [`compute_joint_matrices`].
///
/// ```
/// use std::sync::Arc;
/// use glam::{Mat4, Vec3};
/// use sinew_scene::{GlobalTransform, Skin, SkinBinding};
///
/// let mut world = hecs::World::new();
/// let joint = world.spawn((GlobalTransform::from_mat4(Mat4::from_translation(Vec3::Y)),));
/// let skin = SkinBinding {
///     skin: Arc::new(Skin {
///         name: None,
///         joints: vec![0],
///         inverse_bind_matrices: vec![Mat4::IDENTITY],
///         skeleton: None,
///     }),
///     skin_index: 0,
///     joints: vec![joint],
///     skeleton: None,
/// };
/// let globals = world.view::<&GlobalTransform>();
/// let mut out = [Mat4::ZERO];
/// sinew_skinning::joint_matrices_in_view(&globals, &skin, Mat4::IDENTITY, &mut out)?;
/// assert_eq!(out[0], Mat4::from_translation(Vec3::Y));
/// # Ok::<(), sinew_skinning::SkinningError>(())
/// ```
///
/// # Errors
/// As [`joint_matrices_in_world`], checked before anything is written, except for
/// [`SkinningError::MissingJointTransform`]: then `out` holds the matrices of the joints
/// before that one.
pub fn joint_matrices_in_view(
    globals: &hecs::ViewBorrow<&GlobalTransform>,
    skin: &SkinBinding,
    mesh_global: Mat4,
    out: &mut [Mat4],
) -> Result<(), SkinningError> {
    let inverse_bind_matrices = &skin.skin.inverse_bind_matrices;
    check_lengths(skin.joints.len(), inverse_bind_matrices, out)?;
    // As in `compute_joint_matrices`: a singular mesh node matrix collapses the mesh.
    let to_mesh = mesh_global.inverse();
    for (j, (o, &entity)) in out.iter_mut().zip(&skin.joints).enumerate() {
        let global = globals
            .get(entity)
            .ok_or(SkinningError::MissingJointTransform(j))?;
        *o = joint_matrix(&to_mesh, global.0.to_mat4(), inverse_bind_matrices.get(j));
    }
    Ok(())
}
