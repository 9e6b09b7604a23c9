//! What both CPU loops (`kernel`'s portable one and `avx2`) work with: a job's validated
//! inputs ([`Src`]), a range of outputs ([`Dst`]), the block they are cut into ([`BLOCK`]),
//! and the morph-target step over one block, which both loops share.

use sinew_scene::MorphTarget;

use crate::{Influences, MorphBlocks};
use glam::Mat4;

/// Vertices per block: morphed inputs and squared lengths of a block live on the stack, and
/// [`Influences`] orders each block by influence count. Ranges given to the loops start on a
/// block boundary.
pub(crate) const BLOCK: usize = 64;

/// Inputs of one job, validated; absent streams are empty slices.
pub(crate) struct Src<'a> {
    /// Joint matrices; empty when the mesh is not skinned (morph targets only).
    pub mats: &'a [Mat4],
    /// `Some` exactly when `mats` is not empty.
    pub influences: Option<&'a Influences>,
    /// Morph targets and weights, `None` when no target has a non-zero weight.
    pub morph: Option<(&'a [MorphTarget], &'a [f32])>,
    /// Which blocks each target moves; `None`: every target may move every block.
    pub morph_blocks: Option<&'a MorphBlocks>,
    pub positions: &'a [[f32; 3]],
    pub normals: &'a [[f32; 3]],
    pub tangents: &'a [[f32; 4]],
}

impl Src<'_> {
    /// Whether `other` skins the same vertices: the same input slices (by address) and the
    /// same influences. Joint matrices and morph input may differ (each instance's own are
    /// applied where its weighted targets move a block).
    pub fn same_mesh(&self, other: &Src<'_>) -> bool {
        fn same<T>(a: &[T], b: &[T]) -> bool {
            core::ptr::eq(a, b)
        }
        let influences = match (self.influences, other.influences) {
            (Some(a), Some(b)) => core::ptr::eq(a, b),
            (None, None) => true,
            _ => false,
        };
        influences
            && same(self.positions, other.positions)
            && same(self.normals, other.normals)
            && same(self.tangents, other.tangents)
    }
}

/// Outputs of one range of vertices; absent streams are empty slices.
pub(crate) struct Dst<'a> {
    pub positions: &'a mut [[f32; 3]],
    pub normals: &'a mut [[f32; 3]],
    pub tangents: &'a mut [[f32; 4]],
}

impl<'a> Dst<'a> {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Splits at vertex `mid` (`mid <= len`).
    pub fn split_at(self, mid: usize) -> (Dst<'a>, Dst<'a>) {
        fn split<T>(s: &mut [T], mid: usize) -> (&mut [T], &mut [T]) {
            if s.is_empty() {
                (Default::default(), Default::default())
            } else {
                s.split_at_mut(mid)
            }
        }
        let (p0, p1) = split(self.positions, mid);
        let (n0, n1) = split(self.normals, mid);
        let (t0, t1) = split(self.tangents, mid);
        (
            Dst {
                positions: p0,
                normals: n0,
                tangents: t0,
            },
            Dst {
                positions: p1,
                normals: n1,
                tangents: t1,
            },
        )
    }
}

/// `a * b + c`, fused when the version has FMA (a separate multiply and add otherwise:
/// `f32::mul_add` without hardware FMA is a slow library call).
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// base + Σ_k w_k · Δ_k for one block (glTF 2.0 §3.7.2.2), skipping zero weights and the
/// targets whose bit (`min(k, 63)`) is not in `moved`. A target without a stream displaces
/// nothing; tangent deltas move xyz and keep the base's w.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn morph_block<const FMA: bool, const N: bool, const T: bool>(
    src: &Src<'_>,
    targets: &[MorphTarget],
    weights: &[f32],
    v0: usize,
    l: usize,
    pb: &mut [[f32; 3]; BLOCK],
    nb: &mut [[f32; 3]; BLOCK],
    tb: &mut [[f32; 4]; BLOCK],
    moved: u64,
) {
    let pb = &mut pb[..l];
    pb.copy_from_slice(&src.positions[v0..v0 + l]);
    let nb = &mut nb[..l];
    if N {
        nb.copy_from_slice(&src.normals[v0..v0 + l]);
    }
    let tb = &mut tb[..l];
    if T {
        tb.copy_from_slice(&src.tangents[v0..v0 + l]);
    }
    for (k, (target, &w)) in targets.iter().zip(weights).enumerate() {
        if w == 0.0 || moved & 1 << k.min(63) == 0 {
            continue;
        }
        if let Some(d) = &target.positions {
            for (o, d) in pb.iter_mut().zip(&d[v0..v0 + l]) {
                for c in 0..3 {
                    o[c] = madd::<FMA>(w, d[c], o[c]);
                }
            }
        }
        if N {
            if let Some(d) = &target.normals {
                for (o, d) in nb.iter_mut().zip(&d[v0..v0 + l]) {
                    for c in 0..3 {
                        o[c] = madd::<FMA>(w, d[c], o[c]);
                    }
                }
            }
        }
        if T {
            if let Some(d) = &target.tangents {
                for (o, d) in tb.iter_mut().zip(&d[v0..v0 + l]) {
                    for c in 0..3 {
                        o[c] = madd::<FMA>(w, d[c], o[c]);
                    }
                }
            }
        }
    }
}

/// The targets a block must read: those with a non-zero weight (`active`, from
/// `morph::active_mask`) that move block `v0 / BLOCK`; 0 when the block keeps its rest streams.
#[inline(always)]
pub(crate) fn moved_targets(src: &Src<'_>, active: u64, v0: usize) -> u64 {
    match src.morph_blocks {
        Some(blocks) => active & blocks.mask(v0 / BLOCK),
        None => active,
    }
}
