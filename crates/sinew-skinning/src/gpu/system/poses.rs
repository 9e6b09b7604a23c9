//! Each frame's poses: joint matrices and morph weights per instance, uploaded, and the
//! components written.

use glam::Mat4;
use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{GlobalTransform, MorphWeights, SkinBinding};

use crate::gpu::Result;
use crate::{joint_matrices_in_view, SkinnedBounds, SkinningError, SkinningReport};

use super::{GpuBatchSlot, GpuSkinnedMesh, GpuSkinningBackend, GpuSkinningSystem};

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

    /// Every group's joint matrices (`inverse(mesh node global) · joint global · IBM`,
    /// glTF 2.0 §3.7.3) and morph weights, instance-major, instances in parallel.
    pub(super) fn compute_poses(&mut self, world: &mut World, report: &mut SkinningReport) {
        self.compute_poses_in(world, report);
        if !self.write_bounds {
            return;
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
    }

    pub(super) fn compute_poses_in(&mut self, world: &World, report: &mut SkinningReport) {
        let nodes = world.view::<(
            &GlobalTransform,
            Option<&SkinBinding>,
            Option<&MorphWeights>,
        )>();
        let joint_globals = world.view::<&GlobalTransform>();
        for group in &mut self.groups {
            let joints = group.joint_count;
            let targets = group.mesh.morph_target_count();
            let count = group.nodes.len();
            // At least one slot an instance, so that each instance gets its own piece of
            // both (`par_chunks_mut(0)` would panic); a group without joints or targets
            // uploads none of them.
            group
                .joint_matrices
                .resize(joints.max(1) * count, Mat4::IDENTITY);
            group.morph_weights.resize(targets.max(1) * count, 0.0);
            group.bounds.resize(count, SkinnedBounds::ZERO);
            let default_weights = &group.mesh.weights;
            let joint_bounds = self.write_bounds.then_some(&group.joint_bounds);
            let failed: Vec<(Entity, SkinningError)> = group
                .nodes
                .par_iter()
                .zip(group.joint_matrices.par_chunks_mut(joints.max(1)))
                .zip(group.morph_weights.par_chunks_mut(targets.max(1)))
                .zip(group.bounds.par_iter_mut())
                .filter_map(|(((&node, matrices), weights), bounds)| {
                    let Some((global, skin, morph)) = nodes.get(node) else {
                        return Some((node, SkinningError::MissingNodeTransform));
                    };
                    if joints > 0 {
                        let skin = skin?;
                        if let Err(e) = joint_matrices_in_view(
                            &joint_globals,
                            skin,
                            global.0.to_mat4(),
                            matrices,
                        ) {
                            return Some((node, e));
                        }
                    }
                    if targets > 0 {
                        match morph {
                            Some(w) if w.0.len() == targets => weights.copy_from_slice(&w.0),
                            _ if default_weights.len() == targets => {
                                weights.copy_from_slice(default_weights)
                            }
                            _ => weights.fill(0.0),
                        }
                    }
                    let matrices = if joints > 0 { &matrices[..] } else { &[] };
                    let weights = if targets > 0 { &weights[..] } else { &[] };
                    if let Some(joint_bounds) = joint_bounds {
                        *bounds = joint_bounds
                            .bounds(matrices, weights)
                            .unwrap_or(SkinnedBounds::ZERO);
                    }
                    None
                })
                .collect();
            report.errors.extend(failed);
        }
    }

    /// Writes every group's poses to its primitives' batches (joint matrices only to skinned
    /// primitives, weights only to morphed ones).
    pub(super) fn upload(&mut self) -> Result<()> {
        for group in &mut self.groups {
            let count = group.nodes.len();
            if count == 0 {
                continue;
            }
            let targets = group.mesh.morph_target_count();
            for prim in group.primitives.iter_mut().flatten() {
                let per = prim.per_batch.max(1) as usize;
                for (k, (batch, _)) in prim.batches.iter_mut().enumerate() {
                    let slots = (k * per).min(count)..((k + 1) * per).min(count);
                    if slots.is_empty() {
                        continue;
                    }
                    let joints: &[Mat4] = if prim.skinned {
                        let jc = group.joint_count;
                        &group.joint_matrices[slots.start * jc..slots.end * jc]
                    } else {
                        &[]
                    };
                    let weights: &[f32] = if prim.morphed {
                        &group.morph_weights[slots.start * targets..slots.end * targets]
                    } else {
                        &[]
                    };
                    self.backend.write_pose(batch, joints, weights)?;
                }
            }
        }
        Ok(())
    }
}
