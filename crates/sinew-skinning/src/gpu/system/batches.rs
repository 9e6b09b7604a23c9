//! Which mesh nodes go in which batch: changes found, members rebuilt, batches resized.

use std::collections::HashMap;
use std::sync::Arc;

use hecs::{Entity, World};
use sinew_scene::{MeshBinding, SkinBinding};

use crate::gpu::{OutputFormat, PackedMesh, Result};
use crate::{JointBounds, SkinningError, SkinningReport};

use super::{GpuSkinningBackend, GpuSkinningSystem, Group, OutputRequest, Primitive};

impl<B: GpuSkinningBackend> GpuSkinningSystem<B> {
    /// Adds, removes and moves nodes, resizes batches and writes the moved nodes'
    /// components.
    pub(super) fn update_batches(
        &mut self,
        world: &mut World,
        report: &mut SkinningReport,
    ) -> Result<()> {
        self.frame += 1;
        let frame = self.frame;
        let keep = self.frames_in_flight;
        self.retired.retain(|(at, _)| frame <= at + keep);

        if self.scan_changed(world) {
            self.rebuild_members(world);
        }
        for g in 0..self.groups.len() {
            if self.groups[g].moved {
                self.resize(g, report)?;
            }
        }
        self.write_components(world);
        Ok(())
    }

    /// Scans the mesh nodes in query order against last frame's; `true` when anything
    /// differs (then `seen` is refreshed).
    pub(super) fn scan_changed(&mut self, world: &World) -> bool {
        let mut query = world.query::<(Entity, &MeshBinding, Option<&SkinBinding>)>();
        let mut changed = false;
        let mut i = 0;
        let mut current = Vec::new();
        let mut keys = DeformedKeys::default();
        for (entity, binding, skin) in query.iter() {
            let Some(key) = keys.key(binding, skin) else {
                continue;
            };
            let item = (entity, key.0, key.1);
            if !changed {
                if self.seen.get(i) == Some(&item) {
                    i += 1;
                    continue;
                }
                changed = true;
                current.extend_from_slice(&self.seen[..i]);
            }
            current.push(item);
        }
        if !changed && i != self.seen.len() {
            changed = true;
            current.extend_from_slice(&self.seen[..i]);
        }
        if changed {
            self.seen = current;
        }
        changed
    }

    /// Updates membership from `seen`: removed nodes leave (the batch's last instance takes
    /// the slot), new ones join at the end of their group.
    pub(super) fn rebuild_members(&mut self, world: &World) {
        let current: HashMap<Entity, (usize, usize)> =
            self.seen.iter().map(|&(e, m, j)| (e, (m, j))).collect();
        // Leave: nodes gone, or whose mesh or skin changed.
        let leaving: Vec<Entity> = self
            .members
            .iter()
            .filter(|(e, &(g, _))| {
                let group = &self.groups[g];
                current.get(e) != Some(&(Arc::as_ptr(&group.mesh) as usize, group.joint_count))
            })
            .map(|(&e, _)| e)
            .collect();
        for e in leaving {
            let (g, slot) = self.members.remove(&e).expect("a member");
            let group = &mut self.groups[g];
            group.nodes.swap_remove(slot as usize);
            if let Some(&moved) = group.nodes.get(slot as usize) {
                self.members.insert(moved, (g, slot));
            }
            group.moved = true;
            if world.contains(e) {
                self.left.push(e);
            }
        }
        // Join, in query order.
        for &(entity, mesh_addr, joints) in &self.seen {
            if self.members.contains_key(&entity) {
                continue;
            }
            let g = match self.by_key.get(&(mesh_addr, joints)) {
                Some(&g) => g,
                None => {
                    let Ok(binding) = world.get::<&MeshBinding>(entity) else {
                        continue;
                    };
                    self.groups.push(Group {
                        joint_bounds: JointBounds::new(&binding.mesh, joints),
                        bounds: Vec::new(),
                        mesh: binding.mesh.clone(),
                        mesh_index: binding.mesh_index,
                        joint_count: joints,
                        nodes: Vec::new(),
                        capacity: 0,
                        primitives: Vec::new(),
                        moved: true,
                    });
                    let g = self.groups.len() - 1;
                    self.by_key.insert((mesh_addr, joints), g);
                    g
                }
            };
            let group = &mut self.groups[g];
            self.members.insert(entity, (g, group.nodes.len() as u32));
            group.nodes.push(entity);
            group.moved = true;
        }
        // Groups left empty go (their meshes are no longer held); indices are renumbered.
        if self.groups.iter().any(|g| g.nodes.is_empty()) {
            let frame = self.frame;
            let mut kept = Vec::with_capacity(self.groups.len());
            for mut g in std::mem::take(&mut self.groups) {
                if g.nodes.is_empty() {
                    for p in g.primitives.iter_mut().flatten() {
                        for (b, _) in p.batches.drain(..) {
                            self.retired.push((frame, b));
                        }
                    }
                } else {
                    kept.push(g);
                }
            }
            self.groups = kept;
            self.by_key.clear();
            self.members.clear();
            for (i, g) in self.groups.iter_mut().enumerate() {
                self.by_key
                    .insert((Arc::as_ptr(&g.mesh) as usize, g.joint_count), i);
                for (slot, &e) in g.nodes.iter().enumerate() {
                    self.members.insert(e, (i, slot as u32));
                }
                g.moved = true;
            }
        }
    }

    /// Uploads a new group's primitives and (re)creates its batches when its node count no
    /// longer fits (or fits in a quarter of) their capacity.
    pub(super) fn resize(&mut self, g: usize, report: &mut SkinningReport) -> Result<()> {
        let group = &mut self.groups[g];
        if group.primitives.is_empty() {
            // Built aside and kept only whole, so that an upload failing half-way leaves the
            // group to be uploaded again next frame (entry `i` is always primitive `i`).
            let mut primitives = Vec::with_capacity(group.mesh.primitives.len());
            for (i, primitive) in group.mesh.primitives.iter().enumerate() {
                let skinned = group.joint_count > 0 && primitive.is_skinnable();
                let morphed = !primitive.targets.is_empty();
                if primitive.positions.is_empty() || (!skinned && !morphed) {
                    primitives.push(None);
                    continue;
                }
                let joints = if skinned { group.joint_count } else { 0 };
                let packed = match PackedMesh::from_primitive(primitive, joints) {
                    Ok(p) => p,
                    Err(e) => {
                        let e = SkinningError::Gpu(format!("primitives[{i}]: {e}"));
                        report
                            .errors
                            .extend(group.nodes.iter().map(|&n| (n, e.clone())));
                        primitives.push(None);
                        continue;
                    }
                };
                let mesh = self.backend.upload_mesh(&packed)?;
                primitives.push(Some(Primitive {
                    mesh,
                    batches: Vec::new(),
                    per_batch: 0,
                }));
            }
            group.primitives = primitives;
        }
        let needed = group.nodes.len() as u32;
        let fits = needed <= group.capacity && needed.saturating_mul(4) > group.capacity;
        if fits
            && group
                .primitives
                .iter()
                .flatten()
                .all(|p| !p.batches.is_empty())
        {
            return Ok(());
        }
        let capacity = needed.max(1).next_power_of_two();
        let max_binding = self.backend.max_binding_size();
        for (i, slot) in group.primitives.iter_mut().enumerate() {
            let Some(prim) = slot else { continue };
            let packed = B::packed(&prim.mesh);
            let per = capacity
                .min(max_instances(&self.format, packed, max_binding))
                .min(self.max_batch_instances);
            let mut batches = Vec::with_capacity(capacity.div_ceil(per) as usize);
            for _ in 0..capacity.div_ceil(per) {
                let mut layout = self.format.layout(packed, per);
                let engine = match &mut self.allocator {
                    Some(allocate) => allocate(&OutputRequest {
                        mesh: &group.mesh,
                        mesh_index: group.mesh_index,
                        primitive: i,
                        layout,
                    }),
                    None => None,
                };
                let engine = engine.map(|(buffer, offset)| {
                    layout.base_offset = offset;
                    buffer
                });
                let batch = self.backend.create_batch_with(&prim.mesh, layout, engine)?;
                batches.push((batch, layout));
            }
            let frame = self.frame;
            for (old, _) in std::mem::replace(&mut prim.batches, batches) {
                self.retired.push((frame, old));
            }
            prim.per_batch = per;
        }
        group.capacity = capacity;
        Ok(())
    }
}

/// Every batch holding at least one of its group's instances.
pub(super) fn active_batches<B: GpuSkinningBackend>(groups: &[Group<B>]) -> Vec<&B::Batch> {
    groups
        .iter()
        .flat_map(|g| {
            g.primitives
                .iter()
                .flatten()
                .flat_map(move |p| p.in_use(g.nodes.len()).map(|((b, _), _)| b))
        })
        .collect()
}

/// How many instances of `packed` one batch can hold in `format` with bindings of at most
/// `max_binding` bytes (output, joint matrices, morph weights) and 32-bit indices.
pub(super) fn max_instances(format: &OutputFormat, packed: &PackedMesh, max_binding: u64) -> u32 {
    let one = format.layout(packed, 1);
    let by_output = match max_binding.checked_sub(one.end()) {
        Some(rest) => 1 + rest / one.instance_stride.max(1),
        None => 1,
    };
    let by_joints = max_binding / (64 * packed.joint_count.max(1) as u64);
    let by_weights = max_binding / (4 * packed.target_count.max(1) as u64);
    let by_index = u32::MAX as u64 / packed.vertex_count.max(1) as u64;
    let by_words = (u32::MAX as u64 * 4) / one.instance_stride.max(1);
    by_output
        .min(by_joints)
        .min(by_weights)
        .min(by_index)
        .min(by_words)
        .clamp(1, u32::MAX as u64) as u32
}

/// The `(mesh address, joint count)` a mesh node is batched by, `None` when its mesh is not
/// deformed (the rule of [`Mesh::is_deformed`], as the CPU system's).
///
/// What the mesh itself decides (whether it is deformed, whether any primitive is skinnable)
/// is kept for the last mesh seen: a crowd's nodes share one mesh, so one scan looks at each
/// mesh's primitives about once instead of once per node. Kept for one scan only, while every
/// node's `MeshBinding` holds its mesh alive, so an address cannot be reused in between.
#[derive(Default)]
struct DeformedKeys {
    /// `(mesh address, whether the node has a skin)` → `(deformed, any primitive skinnable)`.
    last: Option<((usize, bool), (bool, bool))>,
}

impl DeformedKeys {
    fn key(&mut self, binding: &MeshBinding, skin: Option<&SkinBinding>) -> Option<(usize, usize)> {
        let mesh = &binding.mesh;
        let id = (Arc::as_ptr(mesh) as usize, skin.is_some());
        let (deformed, skinnable) = match self.last {
            Some((last, answer)) if last == id => answer,
            _ => {
                let answer = (
                    mesh.is_deformed(skin.is_some()),
                    mesh.primitives.iter().any(|p| p.is_skinnable()),
                );
                self.last = Some((id, answer));
                answer
            }
        };
        if !deformed {
            return None;
        }
        let joints = skin.filter(|_| skinnable).map_or(0, |s| s.joints.len());
        Some((id.0, joints))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_scene::{Mesh, MorphTarget, Primitive, Skin};

    /// The key by the rule itself, looking at the mesh every time.
    fn plain_key(binding: &MeshBinding, skin: Option<&SkinBinding>) -> Option<(usize, usize)> {
        let mesh = &binding.mesh;
        if !mesh.is_deformed(skin.is_some()) {
            return None;
        }
        let skinnable = mesh.primitives.iter().any(|p| p.is_skinnable());
        let joints = skin.filter(|_| skinnable).map_or(0, |s| s.joints.len());
        Some((Arc::as_ptr(mesh) as usize, joints))
    }

    #[test]
    fn remembered_mesh_answers_match_the_rule_whatever_the_order() {
        let binding = |primitive: Primitive| MeshBinding {
            mesh: Arc::new(Mesh {
                primitives: vec![primitive],
                ..Default::default()
            }),
            mesh_index: 0,
            materials: vec![None],
        };
        let skinnable = binding(Primitive {
            positions: vec![[0.0; 3]],
            joints: vec![vec![[0; 4]]],
            weights: vec![vec![[1.0, 0.0, 0.0, 0.0]]],
            ..Default::default()
        });
        let morphed = binding(Primitive {
            positions: vec![[0.0; 3]],
            targets: vec![MorphTarget::default()],
            ..Default::default()
        });
        let rigid = binding(Primitive {
            positions: vec![[0.0; 3]],
            ..Default::default()
        });
        let skin = SkinBinding {
            skin: Arc::new(Skin {
                name: None,
                joints: vec![0, 1],
                inverse_bind_matrices: Vec::new(),
                skeleton: None,
            }),
            skin_index: 0,
            joints: vec![Entity::DANGLING; 2],
            skeleton: None,
        };
        // The same mesh with and without a skin, meshes alternating, a mesh that is not
        // deformed between two that are.
        let nodes = [
            (&skinnable, Some(&skin)),
            (&skinnable, Some(&skin)),
            (&skinnable, None),
            (&morphed, Some(&skin)),
            (&skinnable, Some(&skin)),
            (&rigid, Some(&skin)),
            (&rigid, None),
            (&morphed, None),
            (&skinnable, Some(&skin)),
        ];
        let mut keys = DeformedKeys::default();
        for (i, &(binding, skin)) in nodes.iter().enumerate() {
            assert_eq!(
                keys.key(binding, skin),
                plain_key(binding, skin),
                "node {i}"
            );
        }
        assert_eq!(keys.key(&skinnable, Some(&skin)).map(|k| k.1), Some(2));
        assert_eq!(keys.key(&skinnable, None), None);
        assert_eq!(keys.key(&morphed, Some(&skin)).map(|k| k.1), Some(0));
    }
}
