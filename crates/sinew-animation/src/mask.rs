//! [`Mask`]: a weight per node, restricting a clip to part of the skeleton.

use sinew_gltf::GltfAsset;

use crate::AnimationError;

/// How much a clip counts on each node of an asset, from 0 (not at all) to 1 (fully), for
/// any number of nodes. Put one on a playing clip, blend layer, crossfade or additive layer
/// with [`crate::PlayingClip::set_mask`].
///
/// Indexed by glTF node index; nodes past the end of the weights have weight 0.
///
/// The blending rule with masks (see [`crate::AnimationPlayer`]): on each node, a clip's
/// weight is its blend weight (times its crossfade factor) times its mask weight there. When
/// those weights sum to less than 1 on a node, the rest pose makes up the remainder; when
/// they sum to more, they are normalized. An additive layer adds its delta scaled by its
/// weight times its mask weight.
///
/// ```
/// use sinew_animation::Mask;
/// use sinew_gltf::GltfAsset;
///
/// let asset = GltfAsset::demo();
/// let arm = Mask::subtree(&asset, "UpperArm.L")?;
/// let upper_body = Mask::subtree(&asset, "Spine")?;
/// let rest_of_body = upper_body.difference(&arm);
/// assert_eq!(rest_of_body.weight(asset.nodes.iter().position(|n| n.name.as_deref() == Some("UpperArm.L")).unwrap()), 0.0);
/// assert!(arm.union(&arm.invert()).weights().iter().all(|&w| w == 1.0));
/// # Ok::<(), sinew_animation::AnimationError>(())
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mask {
    weights: Vec<f32>,
}

/// A weight clamped to 0..1, NaN as 0.
fn clamp01(w: f32) -> f32 {
    if w.is_nan() {
        0.0
    } else {
        w.clamp(0.0, 1.0)
    }
}

impl Mask {
    /// A mask of `node_count` nodes, every one at `weight` (clamped to 0..1).
    pub fn uniform(node_count: usize, weight: f32) -> Self {
        Self {
            weights: vec![clamp01(weight); node_count],
        }
    }

    /// A mask with these weights, one per glTF node (each clamped to 0..1, NaN as 0).
    pub fn from_weights(weights: impl IntoIterator<Item = f32>) -> Self {
        Self {
            weights: weights.into_iter().map(clamp01).collect(),
        }
    }

    /// Weight 1 on the first node of `asset` named `name` and on all its descendants, 0
    /// elsewhere. Errors when no node has that name.
    pub fn subtree(asset: &GltfAsset, name: &str) -> Result<Self, AnimationError> {
        let root = asset
            .nodes
            .iter()
            .position(|n| n.name.as_deref() == Some(name))
            .ok_or_else(|| AnimationError::NoSuchNode(name.to_owned()))?;
        Ok(Self::subtree_of(asset, root))
    }

    /// Weight 1 on node `root` of `asset` and its descendants (an index out of range gives an
    /// empty subtree).
    pub fn subtree_of(asset: &GltfAsset, root: usize) -> Self {
        let mut mask = Self::uniform(asset.nodes.len(), 0.0);
        let mut stack = vec![root];
        // The loader refuses cycles, but a node is visited at most once regardless.
        while let Some(n) = stack.pop() {
            let Some(w) = mask.weights.get_mut(n) else {
                continue;
            };
            if *w == 1.0 {
                continue;
            }
            *w = 1.0;
            stack.extend(asset.nodes[n].children.iter().copied());
        }
        mask
    }

    /// The same mask with node `node`'s weight set to `weight` (clamped to 0..1); grows the
    /// mask if needed.
    pub fn with_weight(mut self, node: usize, weight: f32) -> Self {
        self.set_weight(node, weight);
        self
    }

    /// Sets node `node`'s weight (clamped to 0..1), growing the mask if needed.
    pub fn set_weight(&mut self, node: usize, weight: f32) {
        if self.weights.len() <= node {
            self.weights.resize(node + 1, 0.0);
        }
        self.weights[node] = clamp01(weight);
    }

    /// Every weight multiplied by `factor` (then clamped to 0..1).
    pub fn scaled(&self, factor: f32) -> Self {
        Self::from_weights(self.weights.iter().map(|w| w * factor))
    }

    /// Per node the larger weight of the two.
    pub fn union(&self, other: &Self) -> Self {
        self.zip(other, f32::max)
    }

    /// Per node the smaller weight of the two.
    pub fn intersection(&self, other: &Self) -> Self {
        self.zip(other, f32::min)
    }

    /// Per node `self − other`, at least 0: `other`'s nodes taken out of `self`.
    pub fn difference(&self, other: &Self) -> Self {
        self.zip(other, |a, b| (a - b).max(0.0))
    }

    /// Per node `1 − weight`.
    pub fn invert(&self) -> Self {
        Self::from_weights(self.weights.iter().map(|w| 1.0 - w))
    }

    fn zip(&self, other: &Self, f: impl Fn(f32, f32) -> f32) -> Self {
        let n = self.weights.len().max(other.weights.len());
        Self::from_weights((0..n).map(|i| f(self.weight(i), other.weight(i))))
    }

    /// The weight of node `node` (0 past the end).
    pub fn weight(&self, node: usize) -> f32 {
        self.weights.get(node).copied().unwrap_or(0.0)
    }

    /// The weights, one per node.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subtree_and_set_operations() {
        let asset = GltfAsset::demo();
        let index = |name: &str| {
            asset
                .nodes
                .iter()
                .position(|n| n.name.as_deref() == Some(name))
                .unwrap()
        };
        let arm = Mask::subtree(&asset, "UpperArm.L").unwrap();
        let (upper, hand) = (index("UpperArm.L"), index("Hand.L"));
        assert_eq!((arm.weight(upper), arm.weight(hand)), (1.0, 1.0));
        assert_eq!(arm.weight(index("UpperArm.R")), 0.0);
        assert_eq!(arm.weight(index("Spine")), 0.0);
        let everything_else = arm.invert();
        assert_eq!(everything_else.weight(upper), 0.0);
        assert_eq!(everything_else.weight(index("Spine")), 1.0);
        let half = Mask::from_weights([0.25, 2.0, f32::NAN, -1.0]);
        assert_eq!(half.weights(), &[0.25, 1.0, 0.0, 0.0]);
        let other = Mask::from_weights([0.5, 0.5]);
        assert_eq!(half.union(&other).weights(), &[0.5, 1.0, 0.0, 0.0]);
        assert_eq!(half.intersection(&other).weights(), &[0.25, 0.5, 0.0, 0.0]);
        assert_eq!(half.difference(&other).weights(), &[0.0, 0.5, 0.0, 0.0]);
        assert_eq!(other.with_weight(3, 0.75).weights(), &[0.5, 0.5, 0.0, 0.75]);
        assert!(matches!(
            Mask::subtree(&asset, "Tail"),
            Err(AnimationError::NoSuchNode(_))
        ));
    }
}
