//! [`MorphBlocks`]: which blocks of vertices each morph target moves, so that a frame skips
//! the blocks no weighted target moves.

use sinew_scene::MorphTarget;

use crate::block::BLOCK;
use crate::SkinningError;

/// For each block of 64 vertices, which of a primitive's morph targets move it (a non-zero
/// POSITION, NORMAL or TANGENT delta in the block), computed once per primitive.
///
/// A target often moves a small part of a mesh (a face, a chest): with these masks
/// [`SkinningJob::morph_blocks`](crate::SkinningJob::morph_blocks) skips the blocks that no
/// target with a non-zero weight moves — their rest streams are skinned as they are, with no
/// copy and no delta read — and in the others reads only the targets that move them. The
/// result is the same bits as without (`base + w · 0` is `base`).
///
/// ```
/// use sinew_scene::MorphTarget;
/// use sinew_skinning::MorphBlocks;
///
/// // 200 vertices; the target moves only vertex 150 (in the third block of 64).
/// let mut deltas = vec![[0.0f32; 3]; 200];
/// deltas[150] = [0.0, 1.0, 0.0];
/// let targets = [MorphTarget { positions: Some(deltas), ..Default::default() }];
/// let blocks = MorphBlocks::new(&targets, 200);
/// assert_eq!(blocks.moved_blocks(), 1);
/// ```
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MorphBlocks {
    vertex_count: usize,
    targets: usize,
    /// Per block: bit `k` set when target `k` moves it; targets from 63 on share bit 63.
    masks: Vec<u64>,
}

impl MorphBlocks {
    /// The masks of `targets` over `vertex_count` vertices (a stream shorter than that
    /// counts as moving the blocks it does not cover, so nothing is skipped wrongly; the job
    /// rejects such a stream anyway).
    pub fn new(targets: &[MorphTarget], vertex_count: usize) -> Self {
        let blocks = vertex_count.div_ceil(BLOCK);
        let mut masks = vec![0u64; blocks];
        for (k, target) in targets.iter().enumerate() {
            let bit = 1u64 << k.min(63);
            for (b, mask) in masks.iter_mut().enumerate() {
                let range = b * BLOCK..vertex_count.min((b + 1) * BLOCK);
                if moves(target, range) {
                    *mask |= bit;
                }
            }
        }
        Self {
            vertex_count,
            targets: targets.len(),
            masks,
        }
    }

    /// Number of blocks some target moves.
    pub fn moved_blocks(&self) -> usize {
        self.masks.iter().filter(|&&m| m != 0).count()
    }

    /// Checks that these masks were made for `targets.len()` targets over `vertex_count`
    /// vertices.
    pub(crate) fn check(&self, targets: usize, vertex_count: usize) -> Result<(), SkinningError> {
        if self.targets != targets || self.vertex_count != vertex_count {
            return Err(SkinningError::LengthMismatch {
                stream: "morph blocks",
                len: self.vertex_count,
                expected: vertex_count,
            });
        }
        Ok(())
    }

    /// The mask of block `block` (of [`BLOCK`] vertices from vertex 0).
    pub(crate) fn mask(&self, block: usize) -> u64 {
        self.masks.get(block).copied().unwrap_or(u64::MAX)
    }
}

/// Bit `min(k, 63)` for every target `k` with a non-zero weight.
pub(crate) fn active_mask(targets: &[MorphTarget], weights: &[f32]) -> u64 {
    targets
        .iter()
        .zip(weights)
        .enumerate()
        .filter(|(_, (_, &w))| w != 0.0)
        .fold(0, |m, (k, _)| m | 1u64 << k.min(63))
}

/// Whether `target` has a non-zero delta for a vertex of `range`.
fn moves(target: &MorphTarget, range: std::ops::Range<usize>) -> bool {
    fn any<const K: usize>(d: &Option<Vec<[f32; K]>>, r: &std::ops::Range<usize>) -> bool {
        d.as_ref().is_some_and(|d| {
            d.get(r.clone())
                .is_none_or(|d| d.iter().any(|x| x.iter().any(|&c| c != 0.0)))
        })
    }
    any(&target.positions, &range) || any(&target.normals, &range) || any(&target.tangents, &range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_name_the_targets_that_move_each_block() {
        let n = 3 * BLOCK + 5;
        let mut a = vec![[0.0f32; 3]; n];
        a[10] = [1.0, 0.0, 0.0];
        let mut b = vec![[0.0f32; 3]; n];
        b[3 * BLOCK + 1] = [0.0, 0.0, -0.5];
        let targets = [
            MorphTarget {
                positions: Some(a),
                ..Default::default()
            },
            MorphTarget {
                tangents: Some(b),
                ..Default::default()
            },
            MorphTarget::default(),
        ];
        let blocks = MorphBlocks::new(&targets, n);
        assert_eq!(blocks.masks, [0b01, 0, 0, 0b10]);
        assert_eq!(blocks.moved_blocks(), 2);
        assert_eq!(active_mask(&targets, &[0.0, 0.5, 1.0]), 0b110);
        assert!(blocks.check(3, n).is_ok());
        assert!(blocks.check(2, n).is_err());
        // A short stream counts as moving what it does not cover.
        let short = [MorphTarget {
            normals: Some(vec![[0.0; 3]; 10]),
            ..Default::default()
        }];
        assert_eq!(MorphBlocks::new(&short, n).masks, [1, 1, 1, 1]);
    }
}
