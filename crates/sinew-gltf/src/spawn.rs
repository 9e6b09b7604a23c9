//! Spawning a scene as `hecs` entities.
//!
//! Everything that is the same for every instance is computed once at load into a [`Plan`]
//! (which nodes, in which order, their parents and children, and the rest-pose world
//! matrices); spawning then only creates entities and clones `Arc`s.

use std::sync::Arc;

use hecs::{Entity, EntityBuilder, World};
use sinew_scene::{
    Affine3x4, Children, GlobalTransform, GltfNode, LocalMatrix, MeshBinding, MorphWeights, Name,
    Parent, SceneInstance, Skin, SkinBinding,
};

use crate::error::{Error, Result};
use crate::{GltfAsset, NodeDesc};

/// The nodes one scene spawns, in parent-before-child order ("slots").
#[derive(Debug)]
pub(crate) struct Plan {
    /// glTF node index of each slot.
    pub nodes: Vec<usize>,
    /// Parent slot of each slot.
    parent: Vec<Option<u32>>,
    /// Children slots of each slot, in glTF order.
    children: Vec<Vec<u32>>,
    /// Rest-pose world matrix of each slot.
    global: Vec<Affine3x4>,
    /// Root slots: the scene's roots, then roots spawned only for out-of-scene joints.
    roots: Vec<u32>,
}

impl Plan {
    /// Walks the (validated) forest from `roots` iteratively, then adds the ancestor chains
    /// of skin joints that the scene does not contain, so that skinning finds every joint.
    pub(crate) fn build(
        nodes: &[NodeDesc],
        skins: &[Arc<Skin>],
        roots: &[usize],
        path: &str,
        warnings: &mut Vec<String>,
    ) -> Self {
        let mut slot_of: Vec<Option<u32>> = vec![None; nodes.len()];
        let mut plan = Plan {
            nodes: Vec::new(),
            parent: Vec::new(),
            children: Vec::new(),
            global: Vec::new(),
            roots: Vec::new(),
        };
        let mut stack: Vec<(usize, Option<u32>)> = Vec::new();
        for &r in roots {
            stack.push((r, None));
            while let Some((n, parent)) = stack.pop() {
                let slot = plan.push(nodes, n, parent);
                slot_of[n] = Some(slot);
                if parent.is_none() {
                    plan.roots.push(slot);
                }
                // Reverse so that children come out in glTF order (pre-order walk).
                stack.extend(nodes[n].children.iter().rev().map(|&c| (c, Some(slot))));
            }
        }
        // Joints outside the scene: spawn each missing ancestor chain, top first.
        let mut skins_used: Vec<usize> = plan.nodes.iter().filter_map(|&n| nodes[n].skin).collect();
        skins_used.sort_unstable();
        skins_used.dedup();
        for s in skins_used {
            let missing: Vec<usize> = skins[s]
                .joints
                .iter()
                .copied()
                .filter(|&j| slot_of[j].is_none())
                .collect();
            if missing.is_empty() {
                continue;
            }
            let shown: Vec<String> = missing
                .iter()
                .take(8)
                .map(|j| format!("nodes[{j}]"))
                .collect();
            warnings.push(format!(
                "{path}: {} joint(s) of skins[{s}] are not in the scene ({}{}); they are spawned with their ancestors",
                missing.len(),
                shown.join(", "),
                if missing.len() > 8 { ", …" } else { "" }
            ));
            for j in missing {
                if slot_of[j].is_some() {
                    continue; // spawned as an ancestor of an earlier joint
                }
                let mut chain = vec![j];
                let mut at = j;
                while let Some(p) = nodes[at].parent {
                    if slot_of[p].is_some() {
                        break;
                    }
                    chain.push(p);
                    at = p;
                }
                let mut parent = nodes[at].parent.and_then(|p| slot_of[p]);
                for &n in chain.iter().rev() {
                    let slot = plan.push(nodes, n, parent);
                    slot_of[n] = Some(slot);
                    if parent.is_none() {
                        plan.roots.push(slot);
                    }
                    parent = Some(slot);
                }
            }
        }
        plan
    }

    fn push(&mut self, nodes: &[NodeDesc], n: usize, parent: Option<u32>) -> u32 {
        let slot = self.nodes.len() as u32;
        let node = &nodes[n];
        let local = Affine3x4::from_mat4(
            node.matrix
                .unwrap_or_else(|| node.transform.compute_matrix()),
        );
        let global = match parent {
            Some(p) => {
                self.children[p as usize].push(slot);
                self.global[p as usize].mul_affine(&local)
            }
            None => local,
        };
        self.nodes.push(n);
        self.parent.push(parent);
        self.children.push(Vec::new());
        self.global.push(global);
        slot
    }
}

pub(crate) fn spawn(asset: &GltfAsset, plan: &Plan, world: &mut World) -> Result<SceneInstance> {
    let count = u32::try_from(plan.nodes.len())
        .map_err(|_| Error::invalid("nodes", "too many nodes to spawn"))?;
    let entities: Vec<Entity> = world.reserve_entities(count).collect();
    let mut nodes = vec![None; asset.nodes.len()];
    for (slot, &n) in plan.nodes.iter().enumerate() {
        nodes[n] = Some(entities[slot]);
    }
    let mut builder = EntityBuilder::new();
    for (slot, &n) in plan.nodes.iter().enumerate() {
        let node = &asset.nodes[n];
        // Most nodes (skeleton joints) are plain transforms: spawn them as static bundles,
        // which hecs places without per-component type lookups.
        let plain = node.mesh.is_none()
            && node.skin.is_none()
            && node.camera.is_none()
            && node.light.is_none()
            && node.matrix.is_none();
        if plain {
            let (a, b, c, d) = (
                Name(node.name.clone().unwrap_or_default()),
                node.transform,
                GlobalTransform(plan.global[slot]),
                GltfNode(n),
            );
            let children = &plan.children[slot];
            let children = (!children.is_empty())
                .then(|| Children(children.iter().map(|&c| entities[c as usize]).collect()));
            let e = entities[slot];
            match (plan.parent[slot], children) {
                (Some(p), Some(ch)) => {
                    world.spawn_at(e, (a, b, c, d, Parent(entities[p as usize]), ch))
                }
                (Some(p), None) => world.spawn_at(e, (a, b, c, d, Parent(entities[p as usize]))),
                (None, Some(ch)) => world.spawn_at(e, (a, b, c, d, ch)),
                (None, None) => world.spawn_at(e, (a, b, c, d)),
            }
            continue;
        }
        builder
            .add(Name(node.name.clone().unwrap_or_default()))
            .add(node.transform)
            .add(GlobalTransform(plan.global[slot]))
            .add(GltfNode(n));
        if let Some(m) = node.matrix {
            builder.add(LocalMatrix(m));
        }
        if let Some(p) = plan.parent[slot] {
            builder.add(Parent(entities[p as usize]));
        }
        let children = &plan.children[slot];
        if !children.is_empty() {
            builder.add(Children(
                children.iter().map(|&c| entities[c as usize]).collect(),
            ));
        }
        if let Some(m) = node.mesh {
            let mesh = &asset.meshes[m];
            let targets = mesh.morph_target_count();
            if targets > 0 {
                let weights = node.weights.clone().unwrap_or_else(|| mesh.weights.clone());
                builder.add(MorphWeights(weights));
            }
            builder.add(MeshBinding {
                mesh: mesh.clone(),
                mesh_index: m,
                materials: mesh.primitives.iter().map(|p| p.material).collect(),
            });
        }
        if let Some(s) = node.skin {
            let skin = &asset.skins[s];
            builder.add(SkinBinding {
                skin: skin.clone(),
                skin_index: s,
                // Every joint is in the plan (Plan::build adds missing ones).
                joints: skin
                    .joints
                    .iter()
                    .map(|&j| nodes[j].unwrap_or(Entity::DANGLING))
                    .collect(),
                skeleton: skin.skeleton.and_then(|k| nodes[k]),
            });
        }
        if let Some(c) = node.camera {
            builder.add(asset.cameras[c].clone());
        }
        if let Some(l) = node.light {
            builder.add(asset.lights[l].clone());
        }
        world.spawn_at(entities[slot], builder.build());
    }
    Ok(SceneInstance {
        roots: plan.roots.iter().map(|&r| entities[r as usize]).collect(),
        nodes,
        animations: asset.animations.clone(),
    })
}
