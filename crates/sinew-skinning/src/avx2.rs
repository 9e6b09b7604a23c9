//! The skinning loop for x86-64 CPUs with AVX2 and FMA (x86-64-v3), picked at run time by
//! `kernel::run_range`.
//!
//! Blending is done two matrix columns at a time in 256-bit registers (8 fused multiply-adds
//! for four influences), transforms in 128-bit columns with FMA. Normals and tangents are
//! normalized afterwards in a pass of their own over each block, eight side by side, with
//! `rsqrt` refined by one Newton–Raphson step (relative error about 1e-7, far inside the 1e-3
//! the oracle asks of normals), so the divider never limits. Jobs on skins of at most 256
//! joints read their joint matrices from a per-thread copy indexed by the joint's byte, so
//! that no influence is bounds-checked (see BENCHMARKS.md, "Where a Fox vertex's
//! instructions go").
//!
//! Safe Rust throughout: the `pulp` crate detects the CPU features once and hands out a
//! token ([`V3`]) whose methods are the intrinsics, callable only when the features exist;
//! memory goes through slices and `bytemuck` casts.

use core::arch::x86_64::{__m128, __m256, _CMP_GT_OQ};
use std::cell::RefCell;

use glam::Mat4;
use pulp::x86::V3;

use crate::block::{morph_block, moved_targets, Dst, Src, BLOCK};
use crate::influences::{BlockPlan, Compact4, Packed, UNORM16};
use crate::morph::active_mask;
use crate::Influence4;

mod instances;
pub(crate) use instances::try_run_instances;
use instances::{INSTANCE_STRIDE, MAX_INSTANCES};

/// Runs the AVX2+FMA loop if this CPU has it; `false` (nothing done) otherwise.
pub(crate) fn try_run_range(src: &Src<'_>, start: usize, dst: &mut Dst<'_>) -> bool {
    let Some(simd) = V3::try_new() else {
        return false;
    };
    let run = |dst: &mut Dst<'_>, table: Option<&[Mat4; 256]>| {
        simd.vectorize(Run {
            simd,
            src,
            start,
            dst,
            table,
        })
    };
    // Only for ranges of at least 4 vertices a joint: copying a matrix costs about as much as
    // the bounds checks of a few vertices.
    match src.influences.map(|i| i.joint_count().min(src.mats.len())) {
        Some(n) if n <= 256 && dst.len() >= 4 * n => JOINT_TABLE.with_borrow_mut(|table| {
            table.0[..n].copy_from_slice(&src.mats[..n]);
            run(dst, Some(table.0[..256].try_into().unwrap()))
        }),
        _ => run(dst, None),
    }
    true
}

thread_local! {
    /// Each thread's [`JointTable`] copy of a job's joint matrices (skins of at most 256
    /// joints), or of several instances' matrices side by side (`instances`). Per thread
    /// rather than on the stack: nothing to clear per job (entries past the skin's joint
    /// count are never read), and 28 KiB less stack for a loop that a debug build runs in
    /// deep frames.
    static JOINT_TABLE: RefCell<Table> = const { RefCell::new(Table([Mat4::ZERO; TABLE_LEN])) };
}

/// The joint table, aligned to a cache line: the loop loads each matrix as two 32-byte
/// halves, and at `Mat4`'s own alignment (16) half of those loads can straddle two 64-byte
/// lines, each costing two cache accesses.
#[repr(C, align(64))]
struct Table([Mat4; TABLE_LEN]);

/// 256 matrices, and room for each instance after the first to index a window of 256 from
/// its first matrix.
const TABLE_LEN: usize = 256 + (MAX_INSTANCES - 1) * INSTANCE_STRIDE;

struct Run<'a, 'b, 'c, 'd, 'e> {
    simd: V3,
    src: &'a Src<'b>,
    start: usize,
    dst: &'c mut Dst<'d>,
    /// The joint matrices copied into a table, when the skin fits one.
    table: Option<&'e [Mat4; 256]>,
}

impl pulp::NullaryFnOnce for Run<'_, '_, '_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let n = !self.dst.normals.is_empty();
        let t = !self.dst.tangents.is_empty();
        let (s, src, start, dst) = (self.simd, self.src, self.start, self.dst);
        match self.table {
            Some(table) => by_streams(s, src, start, dst, table, n, t),
            None => by_streams(s, src, start, dst, src.mats, n, t),
        }
    }
}

/// [`blocks`] for the job's streams: normals (`n`) and tangents (`t`) chosen at compile time.
#[inline(always)]
fn by_streams<M: JointTable>(
    s: V3,
    src: &Src<'_>,
    start: usize,
    dst: &mut Dst<'_>,
    mats: M,
    n: bool,
    t: bool,
) {
    match (n, t) {
        (false, false) => blocks::<_, false, false>(s, src, start, dst, mats),
        (true, false) => blocks::<_, true, false>(s, src, start, dst, mats),
        (false, true) => blocks::<_, false, true>(s, src, start, dst, mats),
        (true, true) => blocks::<_, true, true>(s, src, start, dst, mats),
    }
}

/// Where the loop reads joint matrices from: the job's slice (each index bounds-checked), or
/// a copy in a table of 256, which an index below 256 reads without a check (with one check
/// per influence the check is a tenth of a one- or two-influence vertex's instructions).
trait JointTable: Copy {
    /// The matrix of `joint` (below the skin's joint count) as two halves.
    fn matrix(self, joint: usize) -> [__m256; 2];
}

impl JointTable for &[Mat4] {
    #[inline(always)]
    fn matrix(self, joint: usize) -> [__m256; 2] {
        bytemuck::cast(self[joint])
    }
}

impl JointTable for &[Mat4; 256] {
    #[inline(always)]
    fn matrix(self, joint: usize) -> [__m256; 2] {
        // Only used when the skin has at most 256 joints: `Influences` checked every joint
        // index against that count, so the byte is the whole index.
        bytemuck::cast(self[usize::from(joint as u8)])
    }
}

/// The range's blocks, one by one. Not inlined in debug builds: there, without stack slot
/// reuse, the eight instances (joint table or not, normals, tangents) inlined together need
/// over 1 MiB of stack.
#[cfg_attr(debug_assertions, inline(never))]
#[cfg_attr(not(debug_assertions), inline(always))]
fn blocks<M: JointTable, const N: bool, const T: bool>(
    s: V3,
    src: &Src<'_>,
    start: usize,
    dst: &mut Dst<'_>,
    mats: M,
) {
    let len = dst.len();
    let mut pb = [[0f32; 3]; BLOCK];
    let mut nb = [[0f32; 3]; BLOCK];
    let mut tb = [[0f32; 4]; BLOCK];
    let mut scratch = Scratch::default();
    let active = src
        .morph
        .map_or(0, |(targets, weights)| active_mask(targets, weights));
    let mut off = 0;
    while off < len {
        let l = BLOCK.min(len - off);
        let moved = moved_targets(src, active, start + off);
        let morphed = (&mut pb, &mut nb, &mut tb);
        one_block::<M, N, T>(
            s,
            src,
            start,
            off,
            l,
            moved,
            dst,
            mats,
            morphed,
            &mut scratch,
        );
        off += l;
    }
}

/// The block scratch that a morphed block's inputs are written to (positions, normals,
/// tangents).
type Morphed<'a> = (
    &'a mut [[f32; 3]; BLOCK],
    &'a mut [[f32; 3]; BLOCK],
    &'a mut [[f32; 4]; BLOCK],
);

/// Vertices `off .. off + l` of the range that starts at vertex `start` (one block), of one
/// instance: its inputs morphed into `morphed` by the `moved` targets (or the rest streams
/// when none), skinned with `mats` into `dst`. The body of the one-instance loop, and of the
/// instances loop for the blocks it skins instance by instance.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn one_block<M: JointTable, const N: bool, const T: bool>(
    s: V3,
    src: &Src<'_>,
    start: usize,
    off: usize,
    l: usize,
    moved: u64,
    dst: &mut Dst<'_>,
    mats: M,
    (pb, nb, tb): Morphed<'_>,
    scratch: &mut Scratch,
) {
    let v0 = start + off;
    #[allow(clippy::type_complexity)]
    let (p, n, t): (&[[f32; 3]], &[[f32; 3]], &[[f32; 4]]) = match src.morph.filter(|_| moved != 0)
    {
        Some((targets, weights)) => {
            morph_block::<true, N, T>(src, targets, weights, v0, l, pb, nb, tb, moved);
            (&pb[..l], &nb[..l], &tb[..l])
        }
        None => (
            &src.positions[v0..v0 + l],
            if N { &src.normals[v0..v0 + l] } else { &[] },
            if T { &src.tangents[v0..v0 + l] } else { &[] },
        ),
    };
    let po = &mut dst.positions[off..off + l];
    let no: &mut [[f32; 3]] = if N {
        &mut dst.normals[off..off + l]
    } else {
        &mut []
    };
    let to: &mut [[f32; 4]] = if T {
        &mut dst.tangents[off..off + l]
    } else {
        &mut []
    };
    let io = (p, n, t, po, no, to);
    match src.influences {
        None => unskinned::<N, T>(s, io),
        Some(influences) => {
            let g = influences.groups();
            let block = Block {
                mats,
                groups: g,
                plan: influences.plan(v0 / BLOCK),
                order: &influences.order()[v0..v0 + l],
            };
            let entries = v0 * g..(v0 + l) * g;
            match influences.packed() {
                Packed::Wide(d) => skin_block::<_, _, N, T>(s, &block, &d[entries], io, scratch),
                Packed::Compact(d) => skin_block::<_, _, N, T>(s, &block, &d[entries], io, scratch),
            }
        }
    }
}

/// One block's inputs and outputs: positions, normals, tangents in (morphed, or the rest
/// streams), then out (absent streams empty).
type Io<'a> = (
    &'a [[f32; 3]],
    &'a [[f32; 3]],
    &'a [[f32; 4]],
    &'a mut [[f32; 3]],
    &'a mut [[f32; 3]],
    &'a mut [[f32; 4]],
);

/// What the loop over one block needs besides its streams and stored influences.
struct Block<'a, M> {
    mats: M,
    groups: usize,
    plan: &'a BlockPlan,
    /// For each stored entry of the block, its vertex within the block.
    order: &'a [u8],
}

/// A run's weights decoded to `f32`.
struct Weights([[f32; 4]; BLOCK]);

impl Default for Weights {
    fn default() -> Self {
        Self([[0.0; 4]; BLOCK])
    }
}

/// One stored group of four influences, for each encoding.
trait Blend: Copy {
    /// Decodes the weights of `heads` into `out`, all before the vertex loop: converted there
    /// per vertex, the widening and scaling would lengthen every vertex's chain of dependent
    /// instructions, and the loop is bound by that chain more than by memory (nothing to do
    /// where weights are stored as `f32`).
    fn decode<'a>(s: V3, heads: impl Iterator<Item = &'a Self>, out: &mut Self::Decoded)
    where
        Self: 'a;
    /// Where [`decode`](Self::decode) puts a run's weights (nothing for `f32` weights).
    type Decoded: Default;
    /// Weight `k` of this group, the run's entry `i` (`decoded` from [`decode`](Self::decode)).
    fn weight(&self, decoded: &Self::Decoded, i: usize, k: usize) -> f32;
    /// The four weights of this group, decoded on the spot (groups after a vertex's first).
    fn weights(&self, s: V3) -> [f32; 4];
    /// Joint index of slot `k`.
    fn joint(&self, k: usize) -> usize;
}

impl Blend for Influence4 {
    type Decoded = ();

    #[inline(always)]
    fn decode<'a>(_: V3, _: impl Iterator<Item = &'a Self>, _: &mut ()) {}

    #[inline(always)]
    fn weight(&self, _: &(), _: usize, k: usize) -> f32 {
        self.weights[k]
    }

    #[inline(always)]
    fn weights(&self, _: V3) -> [f32; 4] {
        self.weights
    }

    #[inline(always)]
    fn joint(&self, k: usize) -> usize {
        usize::from(self.joints[k])
    }
}

impl Blend for Compact4 {
    type Decoded = Weights;

    #[inline(always)]
    fn decode<'a>(s: V3, heads: impl Iterator<Item = &'a Self>, out: &mut Weights) {
        for (o, a) in out.0.iter_mut().zip(heads) {
            *o = a.weights(s);
        }
    }

    #[inline(always)]
    fn weight(&self, decoded: &Weights, i: usize, k: usize) -> f32 {
        decoded.0[i][k]
    }

    #[inline(always)]
    fn weights(&self, s: V3) -> [f32; 4] {
        let q: u64 = bytemuck::cast(self.weights);
        let q = s
            .sse4_1
            ._mm_cvtepu16_epi32(s.sse2._mm_set_epi64x(0, q as i64));
        let w = s
            .sse
            ._mm_mul_ps(s.sse2._mm_cvtepi32_ps(q), s.sse._mm_set1_ps(UNORM16));
        bytemuck::cast(w)
    }

    #[inline(always)]
    fn joint(&self, k: usize) -> usize {
        usize::from(self.joints[k])
    }
}

/// [`blend`] of a run's entry `i`, each weight read where it is stored (so that it is
/// broadcast straight from memory, as a load rather than a shuffle).
#[inline(always)]
fn blend_head<E: Blend, M: JointTable, const K: usize>(
    s: V3,
    mats: M,
    head: &E,
    decoded: &E::Decoded,
    i: usize,
) -> [__m256; 2] {
    weighted_sum::<K>(s, |k| {
        let wk = s.avx._mm256_set1_ps(head.weight(decoded, i, k));
        (mats.matrix(head.joint(k)), wk)
    })
}

/// Σ_{k<K} w_k · M_{j_k} (glTF 2.0 §3.7.3, `1 <= K <= 4`), as two halves: columns (x, y),
/// (z, w).
#[inline(always)]
fn blend<M: JointTable, const K: usize>(
    s: V3,
    mats: M,
    joints: [usize; 4],
    w: &[f32; 4],
) -> [__m256; 2] {
    weighted_sum::<K>(s, |k| (mats.matrix(joints[k]), s.avx._mm256_set1_ps(w[k])))
}

/// The blend of a vertex with more than four influences: every group of four blended and
/// the groups summed.
#[inline(always)]
fn blend_groups<E: Blend, M: JointTable>(s: V3, mats: M, groups: &[E]) -> [__m256; 2] {
    let mut m = [s.avx._mm256_setzero_ps(); 2];
    for a in groups {
        let b = blend::<M, 4>(
            s,
            mats,
            [a.joint(0), a.joint(1), a.joint(2), a.joint(3)],
            &a.weights(s),
        );
        m = [
            s.avx._mm256_add_ps(m[0], b[0]),
            s.avx._mm256_add_ps(m[1], b[1]),
        ];
    }
    m
}

/// Σ_{k<K} w_k · M_k (`1 <= K <= 4`) for `term(k) = (M_k, w_k broadcast)`, in two
/// independent chains (even and odd k) added at the end.
///
/// The blend starts each vertex's chain of dependent instructions (joint byte → matrix loads
/// → blend → position transform). One chain of four fused multiply-adds (4 cycles each on
/// Zen 3) makes the blend 16 cycles of it; two chains of a multiply and a multiply-add each,
/// summed by one add, make it 3 + 4 + 3 = 10, for one more instruction a half (about 2 %
/// faster with four influences, see BENCHMARKS.md, "What limits it"). Two influences start
/// with a multiply rather than a multiply-add onto zero (3 cycles instead of 4, same count).
#[inline(always)]
fn weighted_sum<const K: usize>(
    s: V3,
    mut term: impl FnMut(usize) -> ([__m256; 2], __m256),
) -> [__m256; 2] {
    let mul = |(m, w): ([__m256; 2], __m256)| {
        [s.avx._mm256_mul_ps(m[0], w), s.avx._mm256_mul_ps(m[1], w)]
    };
    let fma = |(m, w): ([__m256; 2], __m256), acc: [__m256; 2]| {
        [
            s.fma._mm256_fmadd_ps(m[0], w, acc[0]),
            s.fma._mm256_fmadd_ps(m[1], w, acc[1]),
        ]
    };
    let mut even = mul(term(0));
    if K == 2 {
        return fma(term(1), even);
    }
    if K < 2 {
        return even;
    }
    let mut odd = mul(term(1));
    even = fma(term(2), even);
    if K > 3 {
        odd = fma(term(3), odd);
    }
    [
        s.avx._mm256_add_ps(even[0], odd[0]),
        s.avx._mm256_add_ps(even[1], odd[1]),
    ]
}

/// The four 128-bit columns of a blended matrix.
#[inline(always)]
fn columns(s: V3, m: [__m256; 2]) -> [__m128; 4] {
    [
        s.avx._mm256_castps256_ps128(m[0]),
        s.avx._mm256_extractf128_ps::<1>(m[0]),
        s.avx._mm256_castps256_ps128(m[1]),
        s.avx._mm256_extractf128_ps::<1>(m[1]),
    ]
}

/// `c0·x + c1·y + c2·z + c3` (lane w unused: no divide by w, as in the spec's formula).
#[inline(always)]
fn point(s: V3, c: &[__m128; 4], p: [f32; 3]) -> __m128 {
    point_of(s, c, &splat(s, p))
}

/// [`point`] of a position whose coordinates are already broadcast (`p[i]` all lanes of
/// coordinate `i`).
#[inline(always)]
fn point_of(s: V3, c: &[__m128; 4], p: &[__m128; 3]) -> __m128 {
    let o = s.fma._mm_fmadd_ps(c[2], p[2], c[3]);
    let o = s.fma._mm_fmadd_ps(c[1], p[1], o);
    s.fma._mm_fmadd_ps(c[0], p[0], o)
}

/// Upper 3×3 times `v`.
#[inline(always)]
fn vector(s: V3, c: &[__m128; 4], v: [f32; 3]) -> __m128 {
    vector_of(s, c, &splat(s, v))
}

/// [`vector`] of a vector whose coordinates are already broadcast.
#[inline(always)]
fn vector_of(s: V3, c: &[__m128; 4], v: &[__m128; 3]) -> __m128 {
    let o = s.sse._mm_mul_ps(c[2], v[2]);
    let o = s.fma._mm_fmadd_ps(c[1], v[1], o);
    s.fma._mm_fmadd_ps(c[0], v[0], o)
}

/// Each coordinate of `x` broadcast to four lanes.
#[inline(always)]
fn splat(s: V3, x: [f32; 3]) -> [__m128; 3] {
    x.map(|c| s.sse._mm_set1_ps(c))
}

/// xyz / |xyz| (zero stays zero); lane w garbage.
#[inline(always)]
fn normalize(s: V3, v: __m128) -> __m128 {
    let d = s.sse4_1._mm_dp_ps::<0x7F>(v, v);
    let r = s.sse._mm_rsqrt_ps(d);
    // One Newton–Raphson step: r' = r · (1.5 − 0.5 · d · r²).
    let half_d = s.sse._mm_mul_ps(d, s.sse._mm_set1_ps(0.5));
    let r = s.sse._mm_mul_ps(
        r,
        s.fma
            ._mm_fnmadd_ps(s.sse._mm_mul_ps(half_d, r), r, s.sse._mm_set1_ps(1.5)),
    );
    let nonzero = s.sse._mm_cmpgt_ps(d, s.sse._mm_setzero_ps());
    s.sse._mm_and_ps(s.sse._mm_mul_ps(v, r), nonzero)
}

/// Stores xyz as element `v` of a packed `[f32; 3]` stream: one 16-byte store whose fourth
/// lane spills into element `v + 1` (written next), except for the last element.
#[inline(always)]
fn store3(out: &mut [f32], v: usize, o: __m128) {
    let o: [f32; 4] = bytemuck::cast(o);
    match out.get_mut(3 * v..3 * v + 4) {
        Some(dst) => dst.copy_from_slice(&o),
        None => out[3 * v..3 * v + 3].copy_from_slice(&o[..3]),
    }
}

/// Tangent xyz with the input's w.
#[inline(always)]
fn with_w(s: V3, o: __m128, w: f32) -> [f32; 4] {
    bytemuck::cast(s.sse4_1._mm_blend_ps::<0b1000>(o, s.sse._mm_set1_ps(w)))
}

#[inline(always)]
fn load3(s: V3, x: [f32; 3]) -> __m128 {
    s.sse._mm_setr_ps(x[0], x[1], x[2], 0.0)
}

/// A block's normals and tangents transformed but not yet normalized (xyz, and a tangent's w).
///
/// The vertex loop stores them here and a second loop over the block normalizes them into the
/// outputs, eight vectors at a time side by side ([`normalize8`]). In one loop, each vertex's
/// chain of dependent instructions (joint index → matrix loads → blend → transform → length →
/// `rsqrt` step, about 80 cycles) is longer than the out-of-order window can overlap across
/// vertices, so the processor waited on the normalization at the end of every vertex; split
/// off, the vertex loop's chain ends at the transform, and eight lengths take one `rsqrt`
/// instead of eight `dpps`. Outputs are only written, never read back (they may be a mapped
/// GPU buffer).
struct Scratch {
    normals: [[f32; 4]; BLOCK],
    tangents: [[f32; 4]; BLOCK],
}

impl Default for Scratch {
    fn default() -> Self {
        Self {
            normals: [[0.0; 4]; BLOCK],
            tangents: [[0.0; 4]; BLOCK],
        }
    }
}

/// Skins one block: each run of its plan (vertices with 1, 2, 3, 4 influences, then those
/// with more) in a loop made for that count, then normalizes its normals and tangents.
#[inline(always)]
fn skin_block<E: Blend, M: JointTable, const N: bool, const T: bool>(
    s: V3,
    b: &Block<'_, M>,
    inf: &[E],
    io: Io<'_>,
    scratch: &mut Scratch,
) {
    let (p, n, t, po, no_out, to_out) = io;
    let l = po.len();
    let p = &p[..l];
    let n = if N { &n[..l] } else { n };
    let t = if T { &t[..l] } else { t };
    let po: &mut [f32] = bytemuck::cast_slice_mut(po);
    let Scratch { normals, tangents } = scratch;
    let no: &mut [[f32; 4]] = if N { &mut normals[..l] } else { &mut [] };
    let to: &mut [[f32; 4]] = if T { &mut tangents[..l] } else { &mut [] };
    let g = b.groups;
    let mut first = 0;
    for (class, &count) in b.plan.runs.iter().enumerate() {
        let count = usize::from(count);
        if count == 0 {
            continue;
        }
        let run = RunOf {
            mats: b.mats,
            groups: g,
            inf: &inf[first * g..(first + count) * g],
            order: &b.order[first..first + count],
            first,
        };
        let io = (p, n, t, &mut *po, &mut *no, &mut *to);
        macro_rules! go {
            ($k:literal) => {
                match (b.plan.sorted, g == 1) {
                    (false, true) => run.go::<$k, false, true, N, T>(s, io),
                    (false, false) => run.go::<$k, false, false, N, T>(s, io),
                    (true, true) => run.go::<$k, true, true, N, T>(s, io),
                    (true, false) => run.go::<$k, true, false, N, T>(s, io),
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
    finish::<N, T>(s, normals, tangents, no_out, to_out);
}

/// Normalizes a block's transformed normals and tangents (`Scratch`) into the outputs (the
/// first `no.len()` / `to.len()` vertices), eight at a time side by side.
#[inline(always)]
fn finish<const N: bool, const T: bool>(
    s: V3,
    normals: &[[f32; 4]; BLOCK],
    tangents: &[[f32; 4]; BLOCK],
    no: &mut [[f32; 3]],
    to: &mut [[f32; 4]],
) {
    if N {
        let l = no.len();
        let no: &mut [f32] = bytemuck::cast_slice_mut(no);
        // Whole groups of eight first, so that their stores are not checked one by one.
        let whole = l / 8;
        let groups = normals.chunks_exact(8).take(l.div_ceil(8));
        for (g, rows) in groups.enumerate() {
            let rows = normalize8(s, bytemuck::cast(<[[f32; 4]; 8]>::try_from(rows).unwrap()));
            let rows: [__m128; 8] = bytemuck::cast(rows);
            if g < whole {
                let out = &mut no[24 * g..24 * g + 24];
                for (k, &row) in rows.iter().enumerate() {
                    store3(out, k, row);
                }
            } else {
                for (k, &row) in rows.iter().enumerate().take(l - 8 * g) {
                    store3(no, 8 * g + k, row);
                }
            }
        }
    }
    if T {
        let l = to.len();
        for (g, rows) in tangents.chunks_exact(8).take(l.div_ceil(8)).enumerate() {
            let rows = normalize8(s, bytemuck::cast(<[[f32; 4]; 8]>::try_from(rows).unwrap()));
            let out: [[f32; 4]; 8] = bytemuck::cast(rows);
            match to.get_mut(8 * g..8 * g + 8) {
                // A copy of fixed length (four 32-byte stores), not a call to `memcpy`.
                Some(to) => to.copy_from_slice(&out),
                None => {
                    let n = l - 8 * g;
                    to[8 * g..].copy_from_slice(&out[..n]);
                }
            }
        }
    }
}

/// The in-lane 4×4 transpose of four rows: rows (a|b), (c|d), (e|f), (g|h) of four floats
/// each become the columns x, y, z, w of (a, c, e, g | b, d, f, h); applied twice it gives
/// the rows back.
#[inline(always)]
fn transpose(s: V3, r: [__m256; 4]) -> [__m256; 4] {
    let t0 = s.avx._mm256_unpacklo_ps(r[0], r[1]);
    let t1 = s.avx._mm256_unpackhi_ps(r[0], r[1]);
    let t2 = s.avx._mm256_unpacklo_ps(r[2], r[3]);
    let t3 = s.avx._mm256_unpackhi_ps(r[2], r[3]);
    [
        s.avx._mm256_shuffle_ps::<0b01_00_01_00>(t0, t2),
        s.avx._mm256_shuffle_ps::<0b11_10_11_10>(t0, t2),
        s.avx._mm256_shuffle_ps::<0b01_00_01_00>(t1, t3),
        s.avx._mm256_shuffle_ps::<0b11_10_11_10>(t1, t3),
    ]
}

/// Eight vectors (two to a row, xyzw) normalized by their xyz (zero stays zero), w kept: one
/// `rsqrt` refined by one Newton–Raphson step for all eight.
#[inline(always)]
fn normalize8(s: V3, rows: [__m256; 4]) -> [__m256; 4] {
    let [x, y, z, w] = transpose(s, rows);
    let d = s
        .fma
        ._mm256_fmadd_ps(z, z, s.fma._mm256_fmadd_ps(y, y, s.avx._mm256_mul_ps(x, x)));
    let r = s.avx._mm256_rsqrt_ps(d);
    // r' = r · (1.5 − 0.5 · d · r²).
    let half_d = s.avx._mm256_mul_ps(d, s.avx._mm256_set1_ps(0.5));
    let r = s.avx._mm256_mul_ps(
        r,
        s.fma
            ._mm256_fnmadd_ps(s.avx._mm256_mul_ps(half_d, r), r, s.avx._mm256_set1_ps(1.5)),
    );
    let nonzero = s
        .avx
        ._mm256_cmp_ps::<_CMP_GT_OQ>(d, s.avx._mm256_setzero_ps());
    let r = s.avx._mm256_and_ps(r, nonzero);
    transpose(
        s,
        [
            s.avx._mm256_mul_ps(x, r),
            s.avx._mm256_mul_ps(y, r),
            s.avx._mm256_mul_ps(z, r),
            w,
        ],
    )
}

/// One run of a block's plan: `inf` holds its entries' groups, `order` their vertices.
struct RunOf<'a, E, M> {
    mats: M,
    groups: usize,
    inf: &'a [E],
    order: &'a [u8],
    /// The run's first stored entry within the block.
    first: usize,
}

/// A block's streams with the positions out as flat `f32` (packed by 3), normals and
/// tangents out to the block's `Scratch`.
type FlatIo<'a> = (
    &'a [[f32; 3]],
    &'a [[f32; 3]],
    &'a [[f32; 4]],
    &'a mut [f32],
    &'a mut [[f32; 4]],
    &'a mut [[f32; 4]],
);

impl<E: Blend, M: JointTable> RunOf<'_, E, M> {
    /// `K` influences per vertex (0: all groups, four each); `SORTED`: entries are not in
    /// vertex order, so each output is stored alone (the 16-byte store of `store3` could
    /// spill into a neighbour already written); `G1`: one group per vertex.
    #[inline(always)]
    fn go<const K: usize, const SORTED: bool, const G1: bool, const N: bool, const T: bool>(
        &self,
        s: V3,
        io: FlatIo<'_>,
    ) {
        let (p, n, t, po, no, to) = io;
        let count = self.order.len();
        // With one group, entry `i` is `inf[i]`: sliced to the run so that it is not
        // bounds-checked per vertex.
        let inf = if G1 { &self.inf[..count] } else { self.inf };
        let mut decoded = E::Decoded::default();
        if K > 1 {
            E::decode(s, self.inf.iter().step_by(self.groups), &mut decoded);
        }
        if SORTED {
            for (i, &local) in self.order.iter().enumerate() {
                let m = self.matrix::<K, G1>(s, inf, &decoded, i);
                vertex::<true, N, T>(s, m, usize::from(local), (p, n, t, po, no, to));
            }
        } else {
            // In vertex order: the run's streams sliced, so that nothing is bounds-checked.
            let r = self.first..self.first + count;
            let p = &p[r.clone()];
            let n = if N { &n[r.clone()] } else { n };
            let t = if T { &t[r.clone()] } else { t };
            let po = &mut po[3 * r.start..3 * r.end];
            let no = if N { &mut no[r.clone()] } else { no };
            let to = if T { &mut to[r] } else { to };
            for i in 0..count {
                let m = self.matrix::<K, G1>(s, inf, &decoded, i);
                vertex::<false, N, T>(s, m, i, (p, n, t, &mut *po, &mut *no, &mut *to));
            }
        }
    }

    /// The blended matrix of the run's entry `i`.
    #[inline(always)]
    fn matrix<const K: usize, const G1: bool>(
        &self,
        s: V3,
        inf: &[E],
        decoded: &E::Decoded,
        i: usize,
    ) -> [__m256; 2] {
        let head = if G1 { &inf[i] } else { &inf[i * self.groups] };
        match K {
            0 => {
                let g = self.groups;
                blend_groups(s, self.mats, &inf[i * g..(i + 1) * g])
            }
            1 => self.mats.matrix(head.joint(0)),
            _ => blend_head::<E, M, K>(s, self.mats, head, decoded, i),
        }
    }
}

/// Transforms vertex `v` of the streams by the blended matrix `m` and stores it (normals and
/// tangents not yet normalized).
#[inline(always)]
fn vertex<const SORTED: bool, const N: bool, const T: bool>(
    s: V3,
    m: [__m256; 2],
    v: usize,
    io: FlatIo<'_>,
) {
    let (p, n, t, po, no, to) = io;
    let c = columns(s, m);
    store::<SORTED>(po, v, point(s, &c, p[v]));
    if N {
        no[v] = bytemuck::cast(vector(s, &c, n[v]));
    }
    if T {
        let tv = t[v];
        to[v] = with_w(s, vector(s, &c, [tv[0], tv[1], tv[2]]), tv[3]);
    }
}

/// `store3_exact` where entries are out of vertex order, else `store3`.
#[inline(always)]
fn store<const SORTED: bool>(out: &mut [f32], v: usize, o: __m128) {
    if SORTED {
        store3_exact(out, v, o)
    } else {
        store3(out, v, o)
    }
}

/// Stores xyz as element `v` of a packed `[f32; 3]` stream, touching nothing else.
#[inline(always)]
fn store3_exact(out: &mut [f32], v: usize, o: __m128) {
    let o: [f32; 4] = bytemuck::cast(o);
    out[3 * v..3 * v + 3].copy_from_slice(&o[..3]);
}

/// Morph-only meshes: copy positions, normalize normals and tangents.
#[inline(always)]
fn unskinned<const N: bool, const T: bool>(s: V3, io: Io<'_>) {
    let (p, n, t, po, no, to) = io;
    po.copy_from_slice(p);
    if N {
        let no: &mut [f32] = bytemuck::cast_slice_mut(no);
        for (v, x) in n.iter().enumerate() {
            store3(no, v, normalize(s, load3(s, *x)));
        }
    }
    if T {
        for (o, x) in to.iter_mut().zip(t) {
            *o = with_w(s, normalize(s, load3(s, [x[0], x[1], x[2]])), x[3]);
        }
    }
}

#[cfg(test)]
mod tests {
    /// The joint table starts on a cache line: at `Mat4`'s alignment of 16 half of the loop's
    /// 32-byte matrix loads straddled two lines (8 % of `mesh100k` PN's time).
    #[test]
    fn joint_table_is_cache_line_aligned() {
        super::JOINT_TABLE.with_borrow(|table| assert_eq!(table.0.as_ptr() as usize % 64, 0));
    }
}
