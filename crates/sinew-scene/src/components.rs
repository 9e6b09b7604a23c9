//! ECS components that sinew puts on node entities.
//!
//! Every component here is plain data. Which system reads and writes each one:
//!
//! | component | written by | read by |
//! |---|---|---|
//! | [`Transform`] | loader (rest pose), animation | transform propagation |
//! | [`LocalMatrix`] | loader (nodes with a glTF `matrix`) | transform propagation |
//! | [`GlobalTransform`] | transform propagation | skinning, cameras, lights, the engine's renderer |
//! | [`Parent`], [`Children`] | loader, hierarchy helpers | transform propagation |
//! | [`MorphWeights`] | loader (defaults), animation | skinning (morph targets) |
//! | [`MeshBinding`], [`SkinBinding`] | loader | skinning |

use std::sync::Arc;

use glam::{Mat4, Quat, Vec3};
use hecs::Entity;

use crate::{Affine3x4, AnimationClip, Mesh, Skin};

/// The glTF `name` of a node (or an engine-chosen name).
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct Name(pub String);

/// The index of the glTF node an entity was spawned from (`nodes[i]`).
///
/// Lets users and tests find the entity of node `i` of an instance with a query.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct GltfNode(pub usize);

/// A node's local transform relative to its parent, as translation, rotation, scale.
///
/// The local matrix is `M = T · R · S` (glTF 2.0 §3.5.3 "Transformations"): scale first,
/// then rotate, then translate. Animation writes this component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation in the parent's space (glTF `translation`, default 0).
    pub translation: Vec3,
    /// Unit quaternion (glTF `rotation`, x, y, z, w; default identity).
    pub rotation: Quat,
    /// Non-uniform scale along the local axes (glTF `scale`, default 1).
    pub scale: Vec3,
}

impl Transform {
    /// The identity transform: no translation, no rotation, unit scale.
    pub const IDENTITY: Self = Self {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    /// A transform with only a translation.
    pub fn from_translation(translation: Vec3) -> Self {
        Self {
            translation,
            ..Self::IDENTITY
        }
    }

    /// The local matrix `T · R · S` (glTF 2.0 §3.5.3).
    #[inline]
    pub fn compute_matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    /// Decomposes an affine matrix into translation, rotation and scale.
    ///
    /// Exact only for matrices without shear; the glTF spec requires animated nodes to be
    /// decomposable this way (§3.5.3), which is the one place sinew uses it.
    pub fn from_matrix(matrix: Mat4) -> Self {
        let (scale, rotation, translation) = matrix.to_scale_rotation_translation();
        Self {
            translation,
            rotation,
            scale,
        }
    }
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// A node's local matrix given as a glTF `matrix`, kept exactly (never decomposed).
///
/// When an entity has a `LocalMatrix`, transform propagation uses it instead of its
/// [`Transform`]. The loader gives it only to nodes that no animation targets (an animated
/// node with a `matrix` violates the spec and is decomposed to a [`Transform`] with a
/// warning).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalMatrix(pub Mat4);

/// A node's world transform: the product of all local matrices from its root down
/// (`global = parent global · local`, glTF 2.0 §3.5.3). Written by transform propagation.
///
/// An [`Affine3x4`] (the three rows of the matrix that are not `(0, 0, 0, 1)`), not a `Mat4`:
/// propagation writes one per node every frame and skinning reads them, and on a crowd the
/// time goes with the bytes. `.0.to_mat4()` gives the `Mat4`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GlobalTransform(pub Affine3x4);

impl GlobalTransform {
    /// The identity transform.
    pub const IDENTITY: Self = Self(Affine3x4::IDENTITY);

    /// The global transform with matrix `m`, whose last row is assumed to be `(0, 0, 0, 1)`.
    pub fn from_mat4(m: Mat4) -> Self {
        Self(Affine3x4::from_mat4(m))
    }
}

/// The entity's parent in the node hierarchy. Roots have no `Parent`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Parent(pub Entity);

/// The entity's children in the node hierarchy, in glTF `children` order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Children(pub Vec<Entity>);

/// Morph target weights of a node's mesh (glTF `node.weights`, else `mesh.weights`, else 0),
/// one per morph target. Animation writes them; skinning reads them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MorphWeights(pub Vec<f32>);

/// Binds a node to a shared mesh (glTF `node.mesh`).
#[derive(Clone, Debug)]
pub struct MeshBinding {
    /// The mesh, shared by every instance.
    pub mesh: Arc<Mesh>,
    /// Index of the mesh in the glTF document (`meshes[i]`).
    pub mesh_index: usize,
    /// Material index of each primitive (glTF `primitive.material`), in primitive order.
    pub materials: Vec<Option<usize>>,
}

/// Binds a node's mesh to a skeleton (glTF `node.skin`).
#[derive(Clone, Debug)]
pub struct SkinBinding {
    /// The skin asset: joint node indices and inverse bind matrices, shared by every instance.
    pub skin: Arc<Skin>,
    /// Index of the skin in the glTF document (`skins[i]`).
    pub skin_index: usize,
    /// The joint entities of this instance, in skin order (`skin.joints[j]` is `joints[j]`).
    pub joints: Vec<Entity>,
    /// The entity of `skin.skeleton`, when the glTF names one.
    pub skeleton: Option<Entity>,
}

pub use crate::camera::Camera;
pub use crate::light::Light;

/// One spawned instance of a glTF scene: what `spawn` returns.
///
/// Holds the entities it created so that systems can resolve node indices to entities once
/// (animation binds clip targets through [`SceneInstance::nodes`]) and so that the instance can
/// be removed again with [`SceneInstance::despawn`].
#[derive(Clone, Debug)]
pub struct SceneInstance {
    /// The scene's root entities, in glTF `scene.nodes` order.
    pub roots: Vec<Entity>,
    /// Node index → entity, `None` for nodes not spawned (not in the scene).
    pub nodes: Vec<Option<Entity>>,
    /// The document's animation clips, shared with every other instance.
    pub animations: Arc<[Arc<AnimationClip>]>,
    /// An entity spawned above the roots to hold the instance's placement (spawning "with a
    /// root transform"), so that clips animating a root do not overwrite it; `None` when the
    /// roots were spawned without one. It is no glTF node; [`SceneInstance::despawn`]
    /// removes it with the nodes.
    pub anchor: Option<Entity>,
}

impl SceneInstance {
    /// The entity spawned for glTF node `index`, if it was spawned.
    pub fn entity(&self, index: usize) -> Option<Entity> {
        self.nodes.get(index).copied().flatten()
    }

    /// Every entity of this instance, in node index order.
    pub fn entities(&self) -> impl Iterator<Item = Entity> + '_ {
        self.nodes.iter().filter_map(|e| *e)
    }

    /// The first entity of this instance (in node index order) whose [`Name`] is `name`.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use sinew_scene::{Name, SceneInstance};
    /// let mut world = hecs::World::new();
    /// let hip = world.spawn((Name("Hip".into()),));
    /// let head = world.spawn((Name("Head".into()),));
    /// let instance = SceneInstance {
    ///     roots: vec![hip],
    ///     nodes: vec![Some(hip), Some(head)],
    ///     animations: Arc::from(Vec::new()),
    ///     anchor: None,
    /// };
    /// assert_eq!(instance.find(&world, "Head"), Some(head));
    /// assert_eq!(instance.find(&world, "Tail"), None);
    /// ```
    pub fn find(&self, world: &hecs::World, name: &str) -> Option<Entity> {
        self.find_all(world, name).next()
    }

    /// Every entity of this instance whose [`Name`] is `name`, in node index order (glTF does
    /// not require node names to be unique).
    pub fn find_all<'a>(
        &'a self,
        world: &'a hecs::World,
        name: &'a str,
    ) -> impl Iterator<Item = Entity> + 'a {
        self.entities()
            .filter(move |&e| world.get::<&Name>(e).is_ok_and(|n| n.0.as_str() == name))
    }

    /// Despawns exactly this instance's entities (its nodes and its [`Self::anchor`]), and
    /// removes them from the [`Children`] of an entity outside the instance that they were
    /// spawned under. Entities already gone are skipped.
    ///
    /// Returns the number of entities removed.
    pub fn despawn(&self, world: &mut hecs::World) -> usize {
        let tops: Vec<Entity> = match self.anchor {
            Some(anchor) => vec![anchor],
            None => self.roots.clone(),
        };
        for top in tops {
            let Some(parent) = world.get::<&Parent>(top).ok().map(|p| p.0) else {
                continue;
            };
            if self.nodes.contains(&Some(parent)) {
                continue;
            }
            if let Ok(mut children) = world.get::<&mut Children>(parent) {
                children.0.retain(|&c| c != top);
            }
        }
        self.entities()
            .chain(self.anchor)
            .filter(|&e| world.despawn(e).is_ok())
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trs_order_is_scale_rotate_translate() {
        let t = Transform {
            translation: Vec3::new(10.0, 0.0, 0.0),
            rotation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
            scale: Vec3::new(2.0, 1.0, 1.0),
        };
        // (1,0,0) scaled → (2,0,0), rotated 90° about z → (0,2,0), translated → (10,2,0).
        let p = t.compute_matrix().transform_point3(Vec3::X);
        assert!(p.abs_diff_eq(Vec3::new(10.0, 2.0, 0.0), 1e-6), "{p}");
    }

    #[test]
    fn from_matrix_round_trips_trs() {
        let t = Transform {
            translation: Vec3::new(1.0, -2.0, 3.0),
            rotation: Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 1.1),
            scale: Vec3::new(0.5, 2.0, 3.0),
        };
        let back = Transform::from_matrix(t.compute_matrix());
        assert!(back.translation.abs_diff_eq(t.translation, 1e-5));
        assert!(back.scale.abs_diff_eq(t.scale, 1e-5));
        assert!(back.rotation.dot(t.rotation).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn despawn_removes_exactly_the_instance() {
        let mut world = hecs::World::new();
        let other = world.spawn((Name("other".into()),));
        let a = world.spawn((GltfNode(0),));
        let b = world.spawn((GltfNode(1),));
        let instance = SceneInstance {
            roots: vec![a],
            nodes: vec![Some(a), Some(b), None],
            animations: Arc::from(Vec::new()),
            anchor: None,
        };
        assert_eq!(instance.entity(1), Some(b));
        assert_eq!(instance.entity(2), None);
        assert_eq!(instance.despawn(&mut world), 2);
        assert!(world.contains(other));
        assert!(!world.contains(a) && !world.contains(b));
        assert_eq!(instance.despawn(&mut world), 0);
    }

    #[test]
    fn despawn_leaves_the_outside_parent_without_the_instance() {
        let mut world = hecs::World::new();
        let keep = world.spawn((Name("keep".into()),));
        let a = world.spawn((Name("Hand".into()),));
        let b = world.spawn((Name("Hand".into()),));
        let parent = world.spawn((Children(vec![keep, a]),));
        world.insert_one(a, Parent(parent)).unwrap();
        world.insert_one(b, Parent(a)).unwrap();
        let instance = SceneInstance {
            roots: vec![a],
            nodes: vec![Some(a), Some(b)],
            animations: Arc::from(Vec::new()),
            anchor: None,
        };
        assert_eq!(
            instance.find_all(&world, "Hand").collect::<Vec<_>>(),
            [a, b]
        );
        assert_eq!(instance.despawn(&mut world), 2);
        assert_eq!(world.get::<&Children>(parent).unwrap().0, vec![keep]);

        // With an anchor: the anchor is the one under the parent, and goes too.
        let root = world.spawn(());
        let anchor = world.spawn((Parent(parent), Children(vec![root])));
        world.insert_one(root, Parent(anchor)).unwrap();
        world.get::<&mut Children>(parent).unwrap().0.push(anchor);
        let instance = SceneInstance {
            roots: vec![root],
            nodes: vec![Some(root)],
            animations: Arc::from(Vec::new()),
            anchor: Some(anchor),
        };
        assert_eq!(instance.despawn(&mut world), 2);
        assert!(!world.contains(anchor));
        assert_eq!(world.get::<&Children>(parent).unwrap().0, vec![keep]);
    }
}
