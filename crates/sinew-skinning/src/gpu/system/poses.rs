//! Each frame's poses: joint matrices and morph weights per instance, uploaded, and the
//! components written.

use glam::Mat4;
use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{GlobalTransform, MorphWeights, SkinBinding};

use crate::gpu::upload::Sendable;
use crate::gpu::{write_joint_matrix, GpuError, PoseMemory, Result, JOINT_MATRIX_BYTES};
use crate::{joint_matrices_in_view, JointBounds, SkinnedBounds, SkinningError, SkinningReport};

use super::{GpuBatchSlot, GpuSkinnedMesh, GpuSkinningBackend, GpuSkinningSystem, Primitive};

impl<B: GpuSkinningBackend> GpuSkinningSystem<B> {
    /// Writes [`GpuSkinnedMesh`] on the nodes of moved groups and removes it from nodes that
    /// left.
    pub(super) fn write_components(&mut self, world: &mut World) {
        for e in self.left.drain(..) {
            let _ = world.remove_one::<GpuSkinnedMesh<B::Buffer>>(e);
            let _ = world.remove_one::<SkinnedBounds>(e);
        }
        for group in &mut self.groups {
            if !group.moved {
                continue;
            }
            group.moved = false;
            let rest = group.joint_bounds.rest(&group.mesh.weights);
            for (slot, &node) in group.nodes.iter().enumerate() {
                let slot = slot as u32;
                let primitives = group
                    .primitives
                    .iter()
                    .map(|p| {
                        let (batch, layout, instance) = p.as_ref()?.locate(slot)?;
                        Some(GpuBatchSlot {
                            buffer: B::output_buffer(batch),
                            layout: layout.instance(instance),
                            instance,
                        })
                    })
                    .collect();
                if self.write_bounds {
                    let _ = world.insert(node, (GpuSkinnedMesh { primitives }, rest));
                } else {
                    let _ = world.insert_one(node, GpuSkinnedMesh { primitives });
                }
            }
        }
    }

    /// Starts this frame's pose of every batch in use (see
    /// [`GpuSkinningBackend::begin_pose`]).
    pub(super) fn begin_upload(&mut self) -> Result<()> {
        for group in &mut self.groups {
            let count = group.nodes.len();
            for prim in group.primitives.iter_mut().flatten() {
                let per = prim.per_batch.max(1) as usize;
                for (k, (batch, _)) in prim.batches.iter_mut().enumerate() {
                    let instances = count.saturating_sub(k * per).min(per);
                    if instances > 0 {
                        self.backend.begin_pose(batch, instances as u32)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Hands every batch's pose, written by [`compute_poses`](Self::compute_poses), to the GPU.
    pub(super) fn finish_upload(&mut self) {
        for group in &mut self.groups {
            let count = group.nodes.len();
            for prim in group.primitives.iter_mut().flatten() {
                let per = prim.per_batch.max(1) as usize;
                for (batch, _) in prim.batches.iter_mut().take(count.div_ceil(per)) {
                    self.backend.finish_pose(batch);
                }
            }
        }
    }

    /// Every group's joint matrices (`inverse(mesh node global) · joint global · IBM`,
    /// glTF 2.0 §3.7.3) and morph weights, written into the batches' upload memory begun by
    /// [`begin_upload`](Self::begin_upload), and the instances' [`SkinnedBounds`].
    pub(super) fn compute_poses(
        &mut self,
        world: &mut World,
        report: &mut SkinningReport,
    ) -> Result<()> {
        self.compute_poses_in(world, report)?;
        if !self.write_bounds {
            return Ok(());
        }
        // This frame's boxes into the nodes' components, one cheap lookup each.
        let mut query = world.query_mut::<&mut SkinnedBounds>();
        let mut view = query.view();
        for group in &self.groups {
            for (&node, &b) in group.nodes.iter().zip(&group.bounds) {
                if let Some(slot) = view.get_mut(node) {
                    *slot = b;
                }
            }
        }
        Ok(())
    }

    fn compute_poses_in(&mut self, world: &World, report: &mut SkinningReport) -> Result<()> {
        let nodes = world.view::<NodeQuery>();
        let joint_globals = world.view::<&GlobalTransform>();
        let write_bounds = self.write_bounds;
        for group in &mut self.groups {
            let count = group.nodes.len();
            if count == 0 {
                continue;
            }
            group.bounds.resize(count, SkinnedBounds::ZERO);
            let joints = group.joint_count;
            let targets = group.mesh.morph_target_count();
            let chunks = carve::<B>(
                &mut group.primitives,
                &mut group.bounds[..count],
                group.joint_count,
            )?;
            let ctx = PoseContext {
                nodes: &nodes,
                joint_globals: &joint_globals,
                entities: &group.nodes,
                joints,
                targets,
                default_weights: &group.mesh.weights,
                joint_bounds: write_bounds.then_some(&group.joint_bounds),
            };
            let failed: Vec<(Entity, SkinningError)> = chunks
                .into_par_iter()
                .map_init(Scratch::default, |scratch, chunk| {
                    ctx.write_chunk(chunk, scratch)
                })
                .flatten_iter()
                .collect();
            report.errors.extend(failed);
        }
        Ok(())
    }
}

/// Instances per piece of work of the parallel pose pass.
const CHUNK: usize = 32;

/// A run of a group's slots that lies in one batch of each primitive, with its pieces of the
/// primitives' upload memory and of the group's bounds.
struct Chunk<'a> {
    slots: std::ops::Range<usize>,
    /// `(joint matrices, morph weights)` of each skinned or morphed primitive (empty where it
    /// takes none).
    memory: Vec<(Sendable<'a>, Sendable<'a>)>,
    bounds: &'a mut [SkinnedBounds],
}

/// Splits the upload memory of every batch in use of a group's `primitives`, and the
/// `bounds` of its instances, into [`Chunk`]s of at most [`CHUNK`] slots that never cross a
/// batch boundary of any primitive.
fn carve<'a, B: GpuSkinningBackend>(
    primitives: &'a mut [Option<Primitive<B>>],
    bounds: &'a mut [SkinnedBounds],
    joint_count: usize,
) -> Result<Vec<Chunk<'a>>> {
    let count = bounds.len();
    struct Cursor<'a> {
        per: usize,
        joint_bytes: usize,
        weight_bytes: usize,
        batches: std::vec::IntoIter<PoseMemory<'a>>,
        current: (Sendable<'a>, Sendable<'a>),
    }
    let mut cursors = Vec::new();
    for prim in primitives.iter_mut().flatten() {
        let per = prim.per_batch.max(1) as usize;
        let packed = B::packed(&prim.mesh);
        let (jc, tc) = (packed.joint_count as usize, packed.target_count as usize);
        if jc != 0 && jc != joint_count {
            return Err(GpuError::InvalidInput(format!(
                "a primitive packed for {jc} joints in a group of {joint_count} joints"
            )));
        }
        let batches = prim
            .batches
            .iter_mut()
            .take(count.div_ceil(per))
            .map(|(b, _)| B::pose_memory(b))
            .collect::<Result<Vec<_>>>()?;
        cursors.push(Cursor {
            per,
            joint_bytes: jc * JOINT_MATRIX_BYTES,
            weight_bytes: tc * 4,
            batches: batches.into_iter(),
            current: (Sendable::empty(), Sendable::empty()),
        });
    }
    let mut chunks = Vec::with_capacity(count.div_ceil(CHUNK) + cursors.len());
    let mut bounds = bounds;
    let mut start = 0;
    while start < count {
        let end = cursors
            .iter()
            .map(|c| (start / c.per + 1) * c.per)
            .fold((start + CHUNK).min(count), usize::min);
        let n = end - start;
        let mut memory = Vec::with_capacity(cursors.len());
        for c in &mut cursors {
            if start % c.per == 0 {
                let next = c.batches.next().ok_or_else(|| {
                    GpuError::Backend("a batch in use without pose memory".into())
                })?;
                c.current = (
                    next.joint_matrices.into_sendable(JOINT_MATRIX_BYTES),
                    next.morph_weights.into_sendable(4),
                );
            }
            let joints_here = c.current.0.take_front(n * c.joint_bytes);
            let weights_here = c.current.1.take_front(n * c.weight_bytes);
            memory.push((joints_here, weights_here));
        }
        let (here, rest) = std::mem::take(&mut bounds).split_at_mut(n);
        bounds = rest;
        chunks.push(Chunk {
            slots: start..end,
            memory,
            bounds: here,
        });
        start = end;
    }
    Ok(chunks)
}

/// A thread's buffers in the pose pass: one instance's joint matrices and weights, and the
/// whole chunk's in the upload layout.
#[derive(Default)]
struct Scratch {
    matrices: Vec<Mat4>,
    weights: Vec<f32>,
    rows: Vec<[f32; JOINT_MATRIX_BYTES / 4]>,
    chunk_weights: Vec<f32>,
}

/// What the pose pass reads of each mesh node.
type NodeQuery = (
    &'static GlobalTransform,
    Option<&'static SkinBinding>,
    Option<&'static MorphWeights>,
);

/// What every piece of the parallel pose pass reads.
struct PoseContext<'w, 'g> {
    nodes: &'g hecs::ViewBorrow<'w, NodeQuery>,
    joint_globals: &'g hecs::ViewBorrow<'w, &'static GlobalTransform>,
    entities: &'g [Entity],
    joints: usize,
    targets: usize,
    default_weights: &'g [f32],
    joint_bounds: Option<&'g JointBounds>,
}

impl PoseContext<'_, '_> {
    /// Computes the pose of each instance of `chunk` into `matrices` and `weights` (a
    /// thread's scratch, a few cache lines) and writes it into each primitive's memory.
    fn write_chunk(&self, chunk: Chunk<'_>, scratch: &mut Scratch) -> Vec<(Entity, SkinningError)> {
        let mut failed = Vec::new();
        let Chunk {
            slots,
            mut memory,
            bounds,
        } = chunk;
        // Mapped memory (Vulkan) takes each instance's joint matrices in place; staged memory
        // (wgpu) takes them in one copy a chunk, through `rows`.
        let in_place = memory.iter().all(|(j, _)| j.is_mapped());
        let Scratch {
            matrices,
            weights,
            rows,
            chunk_weights,
        } = scratch;
        rows.clear();
        chunk_weights.clear();
        for (slot, bounds) in slots.zip(bounds) {
            let node = self.entities[slot];
            // Every entry is written below; the scratch keeps its length across instances.
            matrices.resize(self.joints, Mat4::IDENTITY);
            weights.resize(self.targets, 0.0);
            // Without a readable pose: the bind pose, as the upload memory holds no earlier
            // pose to keep.
            let mut posed = false;
            match self.nodes.get(node) {
                None => {
                    weights.fill(0.0);
                    failed.push((node, SkinningError::MissingNodeTransform));
                }
                Some((global, skin, morph)) => {
                    if let (true, Some(skin)) = (self.joints > 0, skin) {
                        match joint_matrices_in_view(
                            self.joint_globals,
                            skin,
                            global.0.to_mat4(),
                            matrices,
                        ) {
                            Ok(()) => posed = true,
                            Err(e) => failed.push((node, e)),
                        }
                    }
                    match morph {
                        Some(w) if w.0.len() == self.targets => weights.copy_from_slice(&w.0),
                        _ if self.default_weights.len() == self.targets => {
                            weights.copy_from_slice(self.default_weights)
                        }
                        _ => weights.fill(0.0),
                    }
                }
            }
            if !posed {
                matrices.fill(Mat4::IDENTITY);
            }
            if let Some(joint_bounds) = self.joint_bounds {
                *bounds = joint_bounds
                    .bounds(matrices, weights)
                    .unwrap_or(SkinnedBounds::ZERO);
            }
            if in_place {
                for (j, _) in memory.iter_mut().filter(|(j, _)| !j.is_empty()) {
                    j.write_joint_matrices(matrices);
                }
            } else {
                rows.extend(matrices.iter().map(|m| {
                    let mut w = [0.0; JOINT_MATRIX_BYTES / 4];
                    write_joint_matrix(m, &mut w);
                    w
                }));
            }
            chunk_weights.extend_from_slice(weights);
        }
        // Staged memory: one copy a chunk and primitive (tens of kilobytes), much cheaper than
        // one small copy per instance into memory last touched frames ago.
        let joint_bytes: &[u8] = bytemuck::cast_slice(rows);
        let weight_bytes: &[u8] = bytemuck::cast_slice(chunk_weights);
        for (mut j, mut w) in memory {
            if !in_place && !j.is_empty() {
                j.write_front(joint_bytes);
            }
            if !w.is_empty() {
                w.write_front(weight_bytes);
            }
        }
        failed
    }
}
