//! Spawning a scene as `hecs` entities.
//!
//! Everything that is the same for every instance is computed once at load into a [`Plan`]
//! (which nodes, in which order, their parents and children, and the rest-pose world
//! matrices); spawning then only creates entities and clones `Arc`s.

use std::sync::Arc;

use hecs::{Entity, EntityBuilder, World};
use sinew_scene::{
    Affine3x4, Children, GlobalTransform, GltfNode, LocalMatrix, MeshBinding, MorphWeights, Name,
    Parent, SceneInstance, Skin, SkinBinding, Transform,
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

/// Where [`GltfAsset::spawn_placed`] puts an instance: under an existing entity, with a
/// transform of its own, both, or neither (then it is [`GltfAsset::spawn`]).
///
/// `Default` is neither.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Placement {
    /// An existing entity the instance becomes a child of (its roots, or its anchor when
    /// `transform` is set, get this `Parent` and join its `Children`).
    pub parent: Option<Entity>,
    /// The instance's own placement: an anchor entity with this `Transform` is spawned above
    /// the roots ([`SceneInstance::anchor`]), so that a clip animating a root leaves it alone.
    pub transform: Option<Transform>,
    /// The scene to spawn; `None` is the default scene (what [`GltfAsset::spawn`] spawns).
    pub scene: Option<usize>,
}

impl GltfAsset {
    /// Spawns the default scene as a child of `parent` (an existing entity): the roots get
    /// `Parent(parent)` and join its `Children`, and their `GlobalTransform`s start from the
    /// parent's. [`SceneInstance::despawn`] takes them out of `Children` again.
    ///
    /// ```
    /// use sinew_gltf::GltfAsset;
    /// use sinew_scene::{Children, Transform, GlobalTransform};
    /// let asset = GltfAsset::demo();
    /// let mut world = hecs::World::new();
    /// let vehicle = world.spawn((Transform::IDENTITY, GlobalTransform::IDENTITY));
    /// let rider = asset.spawn_under(&mut world, vehicle)?;
    /// assert_eq!(world.get::<&Children>(vehicle)?.0, rider.roots);
    /// rider.despawn(&mut world);
    /// assert!(world.get::<&Children>(vehicle)?.0.is_empty());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn spawn_under(&self, world: &mut World, parent: Entity) -> Result<SceneInstance> {
        self.spawn_placed(
            world,
            &Placement {
                parent: Some(parent),
                ..Placement::default()
            },
        )
    }

    /// Spawns the default scene placed by `transform`: an anchor entity holding it is spawned
    /// above the roots ([`SceneInstance::anchor`]); move the instance by writing the anchor's
    /// `Transform`, which no clip touches.
    pub fn spawn_with_transform(
        &self,
        world: &mut World,
        transform: Transform,
    ) -> Result<SceneInstance> {
        self.spawn_placed(
            world,
            &Placement {
                transform: Some(transform),
                ..Placement::default()
            },
        )
    }

    /// Spawns a scene as [`Placement`] says (see [`Self::spawn_under`] and
    /// [`Self::spawn_with_transform`]). Errors when the parent entity does not exist or the
    /// scene index is out of range.
    pub fn spawn_placed(&self, world: &mut World, placement: &Placement) -> Result<SceneInstance> {
        let plan = match placement.scene.or(self.default_scene) {
            Some(index) => self.plan(index).ok_or_else(|| {
                Error::invalid(
                    format!("scenes[{index}]"),
                    format!("no such scene ({} scenes)", self.scenes.len()),
                )
            })?,
            None => &self.loose_plan,
        };
        let parent = match placement.parent {
            Some(p) if !world.contains(p) => {
                return Err(Error::invalid(
                    "spawn parent",
                    format!("entity {p:?} does not exist"),
                ))
            }
            Some(p) => {
                let global = world
                    .get::<&GlobalTransform>(p)
                    .map(|g| g.0)
                    .unwrap_or(Affine3x4::IDENTITY);
                Some((p, global))
            }
            None => None,
        };
        let anchor = placement.transform.map(|t| {
            let local = Affine3x4::from_mat4(t.compute_matrix());
            let global = match parent {
                Some((_, g)) => g.mul_affine(&local),
                None => local,
            };
            let anchor = world.spawn((t, GlobalTransform(global)));
            if let Some((p, _)) = parent {
                attach(world, anchor, p);
            }
            (anchor, global)
        });
        let above = anchor.or(parent);
        let mut instance = spawn_below(self, plan, world, above)?;
        if let Some((top, _)) = above {
            for &root in &instance.roots {
                attach_child_list(world, top, root);
            }
        }
        instance.anchor = anchor.map(|(a, _)| a);
        Ok(instance)
    }
}

/// Gives `child` the parent `parent` and appends it to the parent's `Children`.
fn attach(world: &mut World, child: Entity, parent: Entity) {
    // `child` was just spawned by us and `parent` exists: neither insert can fail.
    let _ = world.insert_one(child, Parent(parent));
    attach_child_list(world, parent, child);
}

/// Appends `child` to `parent`'s `Children`, adding the component when missing.
fn attach_child_list(world: &mut World, parent: Entity, child: Entity) {
    if let Ok(mut children) = world.get::<&mut Children>(parent) {
        children.0.push(child);
        return;
    }
    let _ = world.insert_one(parent, Children(vec![child]));
}

pub(crate) fn spawn(asset: &GltfAsset, plan: &Plan, world: &mut World) -> Result<SceneInstance> {
    spawn_below(asset, plan, world, None)
}

/// Spawns `plan`; with `above = Some((entity, its world matrix))` the roots get that entity as
/// `Parent` and their rest-pose `GlobalTransform`s are placed under it (the caller adds them
/// to its `Children`).
fn spawn_below(
    asset: &GltfAsset,
    plan: &Plan,
    world: &mut World,
    above: Option<(Entity, Affine3x4)>,
) -> Result<SceneInstance> {
    let count = u32::try_from(plan.nodes.len())
        .map_err(|_| Error::invalid("nodes", "too many nodes to spawn"))?;
    let entities: Vec<Entity> = world.reserve_entities(count).collect();
    let global = |slot: usize| match above {
        Some((_, g)) => g.mul_affine(&plan.global[slot]),
        None => plan.global[slot],
    };
    let parent_of = |slot: usize| match plan.parent[slot] {
        Some(p) => Some(entities[p as usize]),
        None => above.map(|(e, _)| e),
    };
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
                GlobalTransform(global(slot)),
                GltfNode(n),
            );
            let children = &plan.children[slot];
            let children = (!children.is_empty())
                .then(|| Children(children.iter().map(|&c| entities[c as usize]).collect()));
            let e = entities[slot];
            match (parent_of(slot), children) {
                (Some(p), Some(ch)) => world.spawn_at(e, (a, b, c, d, Parent(p), ch)),
                (Some(p), None) => world.spawn_at(e, (a, b, c, d, Parent(p))),
                (None, Some(ch)) => world.spawn_at(e, (a, b, c, d, ch)),
                (None, None) => world.spawn_at(e, (a, b, c, d)),
            }
            continue;
        }
        builder
            .add(Name(node.name.clone().unwrap_or_default()))
            .add(node.transform)
            .add(GlobalTransform(global(slot)))
            .add(GltfNode(n));
        if let Some(m) = node.matrix {
            builder.add(LocalMatrix(m));
        }
        if let Some(p) = parent_of(slot) {
            builder.add(Parent(p));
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
        anchor: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    #[test]
    fn spawning_placed_under_a_parent_and_with_a_root_transform() {
        let asset = GltfAsset::demo();
        let mut world = World::new();
        let plain = asset.spawn(&mut world).unwrap();
        let global = |world: &World, e: Entity| world.get::<&GlobalTransform>(e).unwrap().0;
        let place = Transform {
            translation: Vec3::new(5.0, 0.0, -2.0),
            rotation: Quat::from_rotation_y(1.0),
            scale: Vec3::splat(2.0),
        };
        let parent_matrix = Affine3x4::from_mat4(place.compute_matrix());
        let parent = world.spawn((place, GlobalTransform(parent_matrix)));

        // Under a parent: roots get the Parent, join its Children, start from its matrix.
        let under = asset.spawn_under(&mut world, parent).unwrap();
        assert_eq!(under.anchor, None);
        assert_eq!(world.get::<&Children>(parent).unwrap().0, under.roots);
        for (i, e) in under.nodes.iter().enumerate() {
            let (Some(e), Some(p)) = (e, plain.entity(i)) else {
                continue;
            };
            let want = parent_matrix.mul_affine(&global(&world, p));
            let got = global(&world, *e);
            assert!(got.to_mat4().abs_diff_eq(want.to_mat4(), 1e-5), "node {i}");
        }
        for &root in &under.roots {
            assert_eq!(world.get::<&Parent>(root).unwrap().0, parent);
        }

        // With a root transform: an anchor above the roots holds it.
        let placed = asset.spawn_with_transform(&mut world, place).unwrap();
        let anchor = placed.anchor.unwrap();
        assert_eq!(*world.get::<&Transform>(anchor).unwrap(), place);
        assert_eq!(world.get::<&Children>(anchor).unwrap().0, placed.roots);
        assert!(world.get::<&Parent>(anchor).is_err());
        let root_global = global(&world, placed.roots[0]);
        let want = parent_matrix.mul_affine(&global(&world, plain.roots[0]));
        assert!(root_global.to_mat4().abs_diff_eq(want.to_mat4(), 1e-5));

        // Both: the anchor is the parent's child.
        let both = asset
            .spawn_placed(
                &mut world,
                &Placement {
                    parent: Some(parent),
                    transform: Some(Transform::IDENTITY),
                    scene: None,
                },
            )
            .unwrap();
        let both_anchor = both.anchor.unwrap();
        assert_eq!(
            world.get::<&Children>(parent).unwrap().0,
            [under.roots.clone(), vec![both_anchor]].concat()
        );

        // Despawning takes each out of the parent's Children (and the anchors go too).
        let nodes = under.entities().count();
        assert_eq!(under.despawn(&mut world), nodes);
        assert_eq!(world.get::<&Children>(parent).unwrap().0, [both_anchor]);
        assert_eq!(both.despawn(&mut world), nodes + 1);
        assert!(world.get::<&Children>(parent).unwrap().0.is_empty());
        assert_eq!(placed.despawn(&mut world), nodes + 1);
        assert!(!world.contains(anchor));

        // A parent that does not exist, a scene that does not exist.
        world.despawn(parent).unwrap();
        let err = asset.spawn_under(&mut world, parent).unwrap_err();
        assert!(err.to_string().starts_with("spawn parent: entity"), "{err}");
        let err = asset
            .spawn_placed(
                &mut world,
                &Placement {
                    scene: Some(7),
                    ..Placement::default()
                },
            )
            .unwrap_err();
        assert_eq!(err.to_string(), "scenes[7]: no such scene (1 scenes)");
    }
}
