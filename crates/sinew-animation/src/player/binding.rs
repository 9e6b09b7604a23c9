//! Binding a player to its instance's entities: targets resolved, the rest pose captured.

use glam::{Vec3, Vec4};
use hecs::Entity;
use sinew_scene::{TargetPath, Transform};

use super::AnimationPlayer;

/// Per node: which properties any clip of the asset animates.
const T: u8 = 1;
const R: u8 = 2;
const S: u8 = 4;

/// Everything resolved once, when the player is bound to its instance's entities.
#[derive(Clone, Debug)]
pub(crate) struct Binding {
    /// Node index → entity (only nodes some clip animates and the instance spawned). The
    /// index as a `u32` (the runtime clips hold them so): 12 bytes a target, which the
    /// write-back reads every frame for every target.
    pub(crate) transform_targets: Vec<(u32, Entity)>,
    /// (entity, start, len) into the pose weights.
    pub(crate) weight_targets: Vec<(Entity, usize, usize)>,
    pub(crate) rest: Vec<Transform>,
    pub(crate) rest_weights: Vec<f32>,
    /// (node, start, len) of every node's range of the pose weights (for masks).
    pub(super) weight_nodes: Box<[(usize, usize, usize)]>,
    /// Per clip: (clip weight offset, pose weight start, len).
    pub(super) clip_weight_maps: Vec<Vec<(usize, usize, usize)>>,
    /// Where [`crate::animate`] last found `transform_targets` in the world; `None` until it
    /// looks, and again once a target was not where it said.
    pub(crate) located: Option<Located>,
}

/// Where a player's transform targets are in the world's archetypes (found by
/// `crate::system`, checked there before every write).
#[derive(Clone, Debug, Default)]
pub(crate) struct Located {
    /// Per transform target: its archetype's index in `World::archetypes` and its row there,
    /// or `(NOT_FOUND, 0)` for a target that had no `Transform` (or was despawned).
    pub(crate) rows: Vec<(u32, u32)>,
    /// Per archetype holding some target (the first `span_count`): its index and the first
    /// and end rows of their span. Inline, not a `Vec`: every frame reads it for every
    /// player, and a second cache miss per player showed in the frame.
    pub(crate) spans: [(u32, u32, u32); MAX_SPANS],
    /// How many of `spans` are used.
    pub(crate) span_count: u8,
    /// Whether in each archetype the targets' span holds no other instance's rows (and they
    /// are in at most [`MAX_SPANS`] archetypes).
    pub(crate) compact: bool,
    /// Whether another player is bound to one of the targets.
    pub(crate) shares: bool,
}

/// The archetype index of a target that [`Located`] did not find.
pub(crate) const NOT_FOUND: u32 = u32::MAX;

/// Archetypes a player's targets may span and still be written from its own task.
pub(crate) const MAX_SPANS: usize = 8;

impl AnimationPlayer {
    /// Whether [`Self::bind`] has run.
    pub fn is_bound(&self) -> bool {
        self.binding.is_some()
    }

    /// Resolves clip targets to this instance's entities and captures the rest pose from their
    /// current [`Transform`] / [`sinew_scene::MorphWeights`] (missing components: identity /
    /// zeros). [`crate::animate`] calls it on a player's first run; call it again to
    /// re-capture the rest pose.
    pub fn bind(&mut self, world: &hecs::World) {
        let n = self
            .clips
            .iter()
            .map(|c| c.node_count())
            .max()
            .unwrap_or(0)
            .max(self.nodes.len());
        let mut mask = vec![0u8; n];
        let mut weight_len: Vec<Option<usize>> = vec![None; n];
        for clip in self.clips.iter() {
            for (node, path) in clip.transform_targets() {
                mask[node] |= match path {
                    TargetPath::Translation => T,
                    TargetPath::Rotation => R,
                    _ => S,
                };
            }
            for wt in clip.weight_targets() {
                let l = weight_len[wt.node].get_or_insert(0);
                *l = (*l).max(wt.len);
            }
        }
        let entity = |i: usize| self.nodes.get(i).copied().flatten();
        let mut rest = vec![Transform::IDENTITY; n];
        let mut transform_targets = Vec::new();
        for (i, r) in rest.iter_mut().enumerate() {
            let Some(e) = entity(i) else { continue };
            if let Ok(t) = world.get::<&Transform>(e) {
                *r = *t;
            }
            // Animated nodes' indices are `u32`s in the runtime clips: the conversion holds.
            if let (true, Ok(node)) = (mask[i] != 0, u32::try_from(i)) {
                transform_targets.push((node, e));
            }
        }
        let mut rest_weights = Vec::new();
        let mut weight_targets = Vec::new();
        let mut node_start = vec![usize::MAX; n];
        let mut weight_nodes = Vec::new();
        for (i, len) in weight_len.iter().enumerate() {
            let Some(len) = *len else { continue };
            let e = entity(i);
            let stored = e.and_then(|e| {
                world
                    .get::<&sinew_scene::MorphWeights>(e)
                    .ok()
                    .map(|w| w.0.clone())
            });
            let mut w = stored.unwrap_or_default();
            w.resize(w.len().max(len), 0.0);
            node_start[i] = rest_weights.len();
            weight_nodes.push((i, rest_weights.len(), w.len()));
            if let Some(e) = e {
                weight_targets.push((e, rest_weights.len(), w.len()));
            }
            rest_weights.extend_from_slice(&w);
        }
        let clip_weight_maps = self
            .clips
            .iter()
            .map(|c| {
                c.weight_targets()
                    .iter()
                    .map(|wt| (wt.offset, node_start[wt.node], wt.len))
                    .collect()
            })
            .collect();
        self.pose = rest.clone();
        self.pose_weights = rest_weights.clone();
        self.scratch = rest.clone();
        self.scratch_weights = rest_weights.clone();
        self.acc = vec![(Vec3::ZERO, Vec4::ZERO, Vec3::ZERO); n];
        for a in &mut self.additive {
            a.reference_pose = None;
        }
        self.pose_is_clip = None;
        // Mask plans name pose-weight ranges of the old binding.
        let layers = self.layers.iter_mut();
        for l in layers.chain(self.additive.iter_mut().map(|a| &mut a.playing)) {
            if let Some(x) = l.extras.as_mut() {
                x.mask_plan = None;
            }
        }
        self.binding = Some(Binding {
            transform_targets,
            weight_targets,
            rest,
            rest_weights,
            weight_nodes: weight_nodes.into_boxed_slice(),
            clip_weight_maps,
            located: None,
        });
        // The clips were validated when the player was made; their root channels are too.
        let _ = self.build_root_motion();
    }
}
