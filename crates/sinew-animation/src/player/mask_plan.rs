//! The cheap case of a mask: every node the clip animates weighs 0 or 1.
//!
//! Most masks are subtrees and their unions, differences and inverses, whose weights are
//! all 0 or 1. For one such clip at full weight, the masked pose is the clip's pose where the mask is 1
//! and the rest pose where it is 0 (the rule of [`crate::Mask`] with `w ∈ {0, 1}`), so the
//! player samples the clip as if it had no mask — over the previous frame's pose, only the
//! properties it animates — and then puts the rest pose back on the nodes the mask leaves out.
//! The pose still equals the rest pose but for properties the clip animates, which is what
//! the reuse of the previous pose needs (see `AnimationPlayer::update`).

use sinew_scene::Transform;

use crate::{Mask, RuntimeClip};

/// How a clip's mask is applied, worked out once per clip, mask and binding.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum MaskPlan {
    /// The mask is 0 or 1 on every node the clip animates.
    Binary(Excluded),
    /// Some node the clip animates weighs strictly between 0 and 1: blend node by node.
    Fractional,
}

/// What a binary mask leaves out of its clip.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Excluded {
    /// Nodes the clip animates (translation, rotation or scale) that the mask weighs 0.
    nodes: Box<[u32]>,
    /// `(start, len)` ranges of the pose weights of the nodes the clip morphs that the mask
    /// weighs 0.
    weights: Box<[(u32, u32)]>,
}

impl MaskPlan {
    /// The plan for `clip` under `mask`; `weight_map` is the clip's
    /// `(clip offset, pose start, len)` list of the binding, parallel to
    /// [`RuntimeClip::weight_targets`].
    pub(super) fn new(
        mask: &Mask,
        clip: &RuntimeClip,
        weight_map: &[(usize, usize, usize)],
    ) -> Self {
        let binary = |w: f32| w == 0.0 || w == 1.0;
        let mut nodes: Vec<u32> = Vec::new();
        for (node, _) in clip.transform_targets() {
            let w = mask.weight(node);
            if !binary(w) {
                return Self::Fractional;
            }
            if w == 0.0 && !nodes.contains(&(node as u32)) {
                nodes.push(node as u32);
            }
        }
        let mut weights = Vec::new();
        for (target, &(_, start, len)) in clip.weight_targets().iter().zip(weight_map) {
            let w = mask.weight(target.node);
            if !binary(w) {
                return Self::Fractional;
            }
            if w == 0.0 {
                weights.push((start as u32, len as u32));
            }
        }
        Self::Binary(Excluded {
            nodes: nodes.into_boxed_slice(),
            weights: weights.into_boxed_slice(),
        })
    }
}

impl Excluded {
    /// Puts the rest pose back where the mask is 0.
    pub(super) fn restore(
        &self,
        pose: &mut [Transform],
        pose_weights: &mut [f32],
        rest: &[Transform],
        rest_weights: &[f32],
    ) {
        for &node in self.nodes.iter() {
            let node = node as usize;
            if let (Some(p), Some(r)) = (pose.get_mut(node), rest.get(node)) {
                *p = *r;
            }
        }
        for &(start, len) in self.weights.iter() {
            let range = start as usize..(start + len) as usize;
            if let (Some(p), Some(r)) =
                (pose_weights.get_mut(range.clone()), rest_weights.get(range))
            {
                p.copy_from_slice(r);
            }
        }
    }
}
