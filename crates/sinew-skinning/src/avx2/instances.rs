//! Several instances of one mesh skinned in one pass (`SkinningJob::run_all`): each vertex's
//! inputs are broadcast and its influences decoded once, then every instance blends its own
//! joint matrices, transforms and stores. An instance's vertex gets the same instructions as
//! in the one-instance loop of the parent module (the same blend, transform, normalization
//! pass and stores), so the same bits; only what the instances share is done once.
//!
//! The one-instance loop keeps its own code: written generically over the instance count, it
//! came out 3–5 % slower with one instance (the compiler placed the input broadcasts and
//! spilled the stream pointers differently; BENCHMARKS.md, "Instances skinned together").

use core::arch::x86_64::{__m128, __m256};

use glam::Mat4;
use pulp::x86::V3;

use super::{
    blend_groups, columns, finish, one_block, point_of, splat, store3, vector_of, weighted_sum,
    Blend, JointTable, Scratch, Table, JOINT_TABLE,
};
use crate::block::{moved_targets, Dst, Src, BLOCK};
use crate::influences::{BlockPlan, Packed};
use crate::morph::active_mask;

/// The most instances [`try_run_instances`] skins at once.
pub(crate) const MAX_INSTANCES: usize = 4;

/// Where each instance's matrices start in the joint table, in matrices: a constant, so that
/// an instance's matrix is one load at a fixed displacement from the table (no register, and
/// no reload, for each instance's matrices).
pub(super) const INSTANCE_STRIDE: usize = 64;

/// Skins `I` instances of one mesh at once: instance `i` is `srcs[i]` (the same streams and
/// influences for all, `Src::same_mesh`; each its own joint matrices and morph input) into
/// `dsts[i]` (all of `dsts[0]`'s length, from vertex `start`). Blocks that no instance's
/// weighted target moves are skinned together; the others instance by instance, each morphed
/// with its own weights, by the one-instance loop. `false` (nothing done) where the CPU lacks
/// AVX2+FMA, the mesh is not skinned, the outputs include tangents, or the skin has more than
/// [`INSTANCE_STRIDE`] joints or fewer than 4 vertices a joint in the range (then the
/// matrices cost more to copy than they save).
pub(crate) fn try_run_instances<const I: usize>(
    srcs: [&Src<'_>; I],
    start: usize,
    dsts: [&mut Dst<'_>; I],
) -> bool {
    const { assert!(I <= MAX_INSTANCES) };
    let Some(simd) = V3::try_new() else {
        return false;
    };
    let Some(n) = srcs[0].influences.map(|i| i.joint_count()) else {
        return false;
    };
    if n > INSTANCE_STRIDE || dsts[0].len() < 4 * n || srcs.iter().any(|s| s.mats.len() < n) {
        return false;
    }
    // With tangents, four instances write twelve output streams at once: once the outputs
    // leave the caches that ran 3–5 % slower than one instance at a time (BENCHMARKS.md,
    // "Instances skinned together"), so tangent jobs are skinned one by one.
    if !dsts[0].tangents.is_empty() {
        return false;
    }
    JOINT_TABLE.with_borrow_mut(|table| {
        for (i, src) in srcs.iter().enumerate() {
            let first = i * INSTANCE_STRIDE;
            table.0[first..first + n].copy_from_slice(&src.mats[..n]);
        }
        simd.vectorize(Run {
            simd,
            srcs,
            start,
            dsts,
            table,
        })
    });
    true
}

impl Table {
    /// Instance `k`'s matrices as the one-instance loop reads a table: 256 entries from its
    /// first.
    #[inline(always)]
    fn window(&self, k: usize) -> &[Mat4; 256] {
        let first = k * INSTANCE_STRIDE;
        self.0[first..first + 256].try_into().unwrap()
    }
}

/// Instance `i`'s matrices: the joint table from entry `i · INSTANCE_STRIDE`, indexed by the
/// joint's byte (as the one-instance table is).
#[derive(Clone, Copy)]
struct Window<'a> {
    table: &'a Table,
    first: usize,
}

impl JointTable for Window<'_> {
    #[inline(always)]
    fn matrix(self, joint: usize) -> [__m256; 2] {
        // `first` is a constant below `TABLE_LEN - 255` once the loop over instances is
        // unrolled, and the joint's byte is the whole index (at most 64 joints, checked by
        // `Influences`), so the index needs no check.
        bytemuck::cast(self.table.0[self.first + usize::from(joint as u8)])
    }
}

struct Run<'a, 'b, 'c, 'd, 'e, const I: usize> {
    simd: V3,
    srcs: [&'a Src<'b>; I],
    start: usize,
    dsts: [&'c mut Dst<'d>; I],
    table: &'e Table,
}

impl<const I: usize> pulp::NullaryFnOnce for Run<'_, '_, '_, '_, '_, I> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        // Tangents are not skinned here (`try_run_instances`).
        let n = !self.dsts[0].normals.is_empty();
        let (s, srcs, start, mut dsts, table) =
            (self.simd, self.srcs, self.start, self.dsts, self.table);
        match n {
            false => blocks::<false, I>(s, srcs, start, &mut dsts, table),
            true => blocks::<true, I>(s, srcs, start, &mut dsts, table),
        }
    }
}

/// One block's inputs: positions and normals (morphed, or the rest streams; normals empty
/// when absent).
type In<'a> = (&'a [[f32; 3]], &'a [[f32; 3]]);

/// The range's blocks, one by one, for the `I` instances: together where no instance's
/// weighted morph target moves the block, else instance by instance. Not inlined in debug
/// builds, for the stack (as the one-instance loop).
#[cfg_attr(debug_assertions, inline(never))]
#[cfg_attr(not(debug_assertions), inline(always))]
fn blocks<const N: bool, const I: usize>(
    s: V3,
    srcs: [&Src<'_>; I],
    start: usize,
    dsts: &mut [&mut Dst<'_>; I],
    table: &Table,
) {
    let src = srcs[0];
    let Some(influences) = src.influences else {
        return;
    };
    let len = dsts[0].len();
    let mut pb = [[0f32; 3]; BLOCK];
    let mut nb = [[0f32; 3]; BLOCK];
    let mut tb = [[0f32; 4]; BLOCK];
    let mut scratch: [Scratch; I] = core::array::from_fn(|_| Scratch::default());
    let active = srcs.map(|src| {
        src.morph
            .map_or(0, |(targets, weights)| active_mask(targets, weights))
    });
    let g = influences.groups();
    let mut off = 0;
    while off < len {
        let l = BLOCK.min(len - off);
        let v0 = start + off;
        let block = Block {
            table,
            groups: g,
            plan: influences.plan(v0 / BLOCK),
            order: &influences.order()[v0..v0 + l],
        };
        let entries = v0 * g..(v0 + l) * g;
        let moved: [u64; I] = core::array::from_fn(|k| moved_targets(srcs[k], active[k], v0));
        if moved.iter().any(|&m| m != 0) {
            for (k, dst) in dsts.iter_mut().enumerate() {
                let morphed = (&mut pb, &mut nb, &mut tb);
                let mats = table.window(k);
                let scratch = &mut scratch[k];
                one_block::<_, N, false>(
                    s, srcs[k], start, off, l, moved[k], dst, mats, morphed, scratch,
                );
            }
            off += l;
            continue;
        }
        let ins = rest::<N>(src, v0, l);
        let mut outs: [Out<'_>; I] = core::array::from_fn(|_| Out::default());
        for ((o, dst), scratch) in outs.iter_mut().zip(dsts.iter_mut()).zip(&mut scratch) {
            *o = Out {
                positions: &mut dst.positions[off..off + l],
                normals: if N {
                    &mut scratch.normals[..l]
                } else {
                    &mut []
                },
            };
        }
        match influences.packed() {
            Packed::Wide(d) => skin_block::<_, N, I>(s, &block, &d[entries], ins, &mut outs),
            Packed::Compact(d) => skin_block::<_, N, I>(s, &block, &d[entries], ins, &mut outs),
        }
        if N {
            for (dst, scratch) in dsts.iter_mut().zip(&scratch) {
                let no = &mut dst.normals[off..off + l];
                finish::<N, false>(s, &scratch.normals, &scratch.tangents, no, &mut []);
            }
        }
        off += l;
    }
}

/// The rest streams of the block `v0 .. v0 + l` (normals empty when absent).
#[inline(always)]
fn rest<'a, const N: bool>(src: &Src<'a>, v0: usize, l: usize) -> In<'a> {
    (
        &src.positions[v0..v0 + l],
        if N { &src.normals[v0..v0 + l] } else { &[] },
    )
}

/// What the loop over one block needs besides its streams and stored influences.
struct Block<'a> {
    table: &'a Table,
    groups: usize,
    plan: &'a BlockPlan,
    /// For each stored entry of the block, its vertex within the block.
    order: &'a [u8],
}

/// One instance's outputs for a block: its positions, and its normals to its block
/// `Scratch` (empty when absent).
#[derive(Default)]
struct Out<'a> {
    positions: &'a mut [[f32; 3]],
    normals: &'a mut [[f32; 4]],
}

/// Skins one block for every instance: each run of its plan (vertices with 1, 2, 3, 4
/// influences, then those with more) in a loop made for that count.
#[inline(always)]
fn skin_block<E: Blend, const N: bool, const I: usize>(
    s: V3,
    b: &Block<'_>,
    inf: &[E],
    ins: In<'_>,
    outs: &mut [Out<'_>; I],
) {
    let g = b.groups;
    let mut first = 0;
    for (class, &count) in b.plan.runs.iter().enumerate() {
        let count = usize::from(count);
        if count == 0 {
            continue;
        }
        let run = RunOf {
            table: b.table,
            groups: g,
            inf: &inf[first * g..(first + count) * g],
            order: &b.order[first..first + count],
            first,
        };
        macro_rules! go {
            ($k:literal) => {
                match (b.plan.sorted, g == 1) {
                    (false, true) => run.go::<$k, false, true, N, I>(s, ins, outs),
                    (false, false) => run.go::<$k, false, false, N, I>(s, ins, outs),
                    (true, true) => run.go::<$k, true, true, N, I>(s, ins, outs),
                    (true, false) => run.go::<$k, true, false, N, I>(s, ins, outs),
                }
            };
        }
        match class {
            0 => go!(1),
            1 => go!(2),
            2 => go!(3),
            3 => go!(4),
            _ => go!(0),
        }
        first += count;
    }
}

/// One run of a block's plan: `inf` holds its entries' groups, `order` their vertices.
struct RunOf<'a, E> {
    table: &'a Table,
    groups: usize,
    inf: &'a [E],
    order: &'a [u8],
    /// The run's first stored entry within the block.
    first: usize,
}

/// A vertex's influences, read once for all instances: its joints' indices and (`K` of 2 to
/// 4) its weights, broadcast.
struct Head {
    joints: [usize; 4],
    weights: [__m256; 4],
}

impl<E: Blend> RunOf<'_, E> {
    /// As the one-instance loop's `go` (`K` influences, 0: all groups; `SORTED`: entries out
    /// of vertex order; `G1`: one group per vertex), for `I` instances.
    #[inline(always)]
    fn go<const K: usize, const SORTED: bool, const G1: bool, const N: bool, const I: usize>(
        &self,
        s: V3,
        ins: In<'_>,
        outs: &mut [Out<'_>; I],
    ) {
        let count = self.order.len();
        let inf = if G1 { &self.inf[..count] } else { self.inf };
        let mut decoded = E::Decoded::default();
        if K > 1 {
            E::decode(s, self.inf.iter().step_by(self.groups), &mut decoded);
        }
        // The outputs are the block's, indexed by the vertex's place in the block: four
        // instances' slices do not fit the registers, and slicing them again for each run
        // (an array of twelve slices) costs more than the bounds checks it would save.
        if SORTED {
            for (i, &local) in self.order.iter().enumerate() {
                let v = usize::from(local);
                let head = self.head::<K, G1>(s, inf, &decoded, i);
                let inputs = Inputs::read::<N>(s, ins, v);
                for (k, out) in outs.iter_mut().enumerate() {
                    let m = self.matrix::<K, G1>(s, k, inf, &head, i);
                    vertex::<true, N>(s, m, v, &inputs, out);
                }
            }
        } else {
            // In vertex order: a 16-byte store's fourth lane lands on the next vertex, which
            // this run or a later one writes afterwards (the block's last vertex is stored
            // exactly).
            for i in 0..count {
                let v = self.first + i;
                let head = self.head::<K, G1>(s, inf, &decoded, i);
                let inputs = Inputs::read::<N>(s, ins, v);
                for (k, out) in outs.iter_mut().enumerate() {
                    let m = self.matrix::<K, G1>(s, k, inf, &head, i);
                    vertex::<false, N>(s, m, v, &inputs, out);
                }
            }
        }
    }

    /// The joints and broadcast weights of the run's entry `i`.
    #[inline(always)]
    fn head<const K: usize, const G1: bool>(
        &self,
        s: V3,
        inf: &[E],
        decoded: &E::Decoded,
        i: usize,
    ) -> Head {
        let head = if G1 { &inf[i] } else { &inf[i * self.groups] };
        let mut joints = [0; 4];
        let mut weights = [s.avx._mm256_setzero_ps(); 4];
        if (1..=4).contains(&K) {
            for (k, j) in joints.iter_mut().enumerate().take(K) {
                *j = head.joint(k);
            }
        }
        if (2..=4).contains(&K) {
            for (k, w) in weights.iter_mut().enumerate().take(K) {
                *w = s.avx._mm256_set1_ps(head.weight(decoded, i, k));
            }
        }
        Head { joints, weights }
    }

    /// The blended matrix of the run's entry `i` for instance `instance`.
    #[inline(always)]
    fn matrix<const K: usize, const G1: bool>(
        &self,
        s: V3,
        instance: usize,
        inf: &[E],
        head: &Head,
        i: usize,
    ) -> [__m256; 2] {
        let mats = Window {
            table: self.table,
            first: instance * INSTANCE_STRIDE,
        };
        match K {
            0 => {
                let g = self.groups;
                blend_groups(s, mats, &inf[i * g..(i + 1) * g])
            }
            1 => mats.matrix(head.joints[0]),
            _ => weighted_sum::<K>(s, |k| (mats.matrix(head.joints[k]), head.weights[k])),
        }
    }
}

/// One vertex's inputs, each coordinate broadcast to the four lanes (from memory, once for
/// all instances).
struct Inputs {
    position: [__m128; 3],
    normal: [__m128; 3],
}

impl Inputs {
    #[inline(always)]
    fn read<const N: bool>(s: V3, ins: In<'_>, v: usize) -> Self {
        let (p, n) = ins;
        Inputs {
            position: splat(s, p[v]),
            normal: if N {
                splat(s, n[v])
            } else {
                [s.sse._mm_setzero_ps(); 3]
            },
        }
    }
}

/// Transforms one vertex's inputs by the blended matrix `m` and stores them as vertex `v` of
/// `out` (normals not yet normalized), as the one-instance loop does.
#[inline(always)]
fn vertex<const SORTED: bool, const N: bool>(
    s: V3,
    m: [__m256; 2],
    v: usize,
    ins: &Inputs,
    out: &mut Out<'_>,
) {
    let c = columns(s, m);
    let o = point_of(s, &c, &ins.position);
    if SORTED {
        let o: [f32; 4] = bytemuck::cast(o);
        out.positions[v] = [o[0], o[1], o[2]];
    } else {
        store3(bytemuck::cast_slice_mut(out.positions), v, o);
    }
    if N {
        out.normals[v] = bytemuck::cast(vector_of(s, &c, &ins.normal));
    }
}
