//! The per-vertex loop: morph targets, then linear blend skinning, in blocks of
//! [`BLOCK`] vertices.
//!
//! Two loops: `crate::avx2` (x86-64 with AVX2+FMA, detected at run time) and the portable
//! one here, plain array arithmetic for the compiler's vectorizer. Morph targets and
//! normalization over a block are shared.
//!
//! Every vertex is computed by the same instructions whatever block or chunk it falls in, so
//! chunked and parallel runs give bit-identical results.

use glam::Mat4;

use crate::block::{madd, morph_block, moved_targets, Dst, Src, BLOCK};
use crate::influences::{BlockPlan, Group, Packed};
use crate::morph::active_mask;

/// The name of the code version the skinning loop runs on this CPU: `"x86-64-v3 (AVX2+FMA)"`
/// or `"portable"` (SSE2 on x86-64 via the compiler's vectorizer, the compile-time target
/// elsewhere).
pub fn selected_target() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if pulp::x86::V3::is_available() && !force_portable() {
        return "x86-64-v3 (AVX2+FMA)";
    }
    "portable"
}

#[cfg(test)]
thread_local! {
    /// Tests set this to run the portable loop on machines that have AVX2.
    pub(crate) static FORCE_PORTABLE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[inline]
fn force_portable() -> bool {
    #[cfg(test)]
    return FORCE_PORTABLE.with(|f| f.get());
    #[cfg(not(test))]
    false
}

/// Morphs and skins vertices `start .. start + dst.len()` of `src` into `dst`: the AVX2+FMA
/// loop (`crate::avx2`) where the CPU has it, else the portable one.
pub(crate) fn run_range(src: &Src<'_>, start: usize, dst: &mut Dst<'_>) {
    #[cfg(target_arch = "x86_64")]
    if !force_portable() && crate::avx2::try_run_range(src, start, dst) {
        return;
    }
    portable(src, start, dst);
}

/// Skins `I` instances of one mesh (`srcs`, `Src::same_mesh`) into `dsts` together, where
/// the AVX2+FMA loop can (`crate::avx2::try_run_instances`); `false` (nothing done)
/// otherwise.
pub(crate) fn run_instances<const I: usize>(
    srcs: [&Src<'_>; I],
    start: usize,
    dsts: [&mut Dst<'_>; I],
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if !force_portable() {
        return crate::avx2::try_run_instances(srcs, start, dsts);
    }
    let _ = (srcs, start, dsts);
    false
}

/// The portable loop, written as array arithmetic for the compiler's vectorizer.
fn portable(src: &Src<'_>, start: usize, dst: &mut Dst<'_>) {
    // Without hardware FMA `f32::mul_add` is a slow library call: plain multiply and add.
    const FMA: bool = false;
    let skin = !src.mats.is_empty();
    let n = !dst.normals.is_empty();
    let t = !dst.tangents.is_empty();
    match (skin, n, t) {
        (true, false, false) => range::<FMA, true, false, false>(src, start, dst),
        (true, true, false) => range::<FMA, true, true, false>(src, start, dst),
        (true, false, true) => range::<FMA, true, false, true>(src, start, dst),
        (true, true, true) => range::<FMA, true, true, true>(src, start, dst),
        (false, false, false) => range::<FMA, false, false, false>(src, start, dst),
        (false, true, false) => range::<FMA, false, true, false>(src, start, dst),
        (false, false, true) => range::<FMA, false, false, true>(src, start, dst),
        (false, true, true) => range::<FMA, false, true, true>(src, start, dst),
    }
}

#[inline(always)]
fn range<const FMA: bool, const S: bool, const N: bool, const T: bool>(
    src: &Src<'_>,
    start: usize,
    dst: &mut Dst<'_>,
) {
    let len = dst.len();
    let mut pb = [[0f32; 3]; BLOCK];
    let mut nb = [[0f32; 3]; BLOCK];
    let mut tb = [[0f32; 4]; BLOCK];
    let active = src
        .morph
        .map_or(0, |(targets, weights)| active_mask(targets, weights));
    let mut off = 0;
    while off < len {
        let l = BLOCK.min(len - off);
        let v0 = start + off;
        let moved = moved_targets(src, active, v0);
        #[allow(clippy::type_complexity)]
        let (p, n, t): (&[[f32; 3]], &[[f32; 3]], &[[f32; 4]]) =
            match src.morph.filter(|_| moved != 0) {
                Some((targets, weights)) => {
                    morph_block::<FMA, N, T>(
                        src, targets, weights, v0, l, &mut pb, &mut nb, &mut tb, moved,
                    );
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
        if let Some(influences) = src.influences.filter(|_| S) {
            let g = influences.groups();
            let plan = influences.plan(v0 / BLOCK);
            let order = &influences.order()[v0..v0 + l];
            let entries = v0 * g..(v0 + l) * g;
            let io = (p, n, t, &mut *po, &mut *no, &mut *to);
            match influences.packed() {
                Packed::Wide(d) => {
                    skin_block::<FMA, _, N, T>(src.mats, g, plan, order, &d[entries], io)
                }
                Packed::Compact(d) => {
                    skin_block::<FMA, _, N, T>(src.mats, g, plan, order, &d[entries], io)
                }
            }
        } else {
            po.copy_from_slice(p);
            if N {
                no.copy_from_slice(n);
            }
            if T {
                to.copy_from_slice(t);
            }
        }
        if N {
            normalize_block::<3>(no);
        }
        if T {
            normalize_block::<4>(to);
        }
        off += l;
    }
}

/// A blended joint matrix as two halves of eight lanes: columns (x, y) and (z, w), in
/// glam's column-major order. Eight-lane arrays whose every lane is used are what the
/// vectorizer turns into single 256-bit operations in the AVX2 build (two 128-bit ones in
/// the baseline build).
type Halves = [[f32; 8]; 2];

/// Σ_{k<count} w_k · M_k of one group (glTF 2.0 §3.7.3, linear blend skinning), added to
/// `acc`.
#[inline(always)]
fn blend<const FMA: bool, E: Group>(mats: &[Mat4], a: &E, count: usize, acc: &mut Halves) {
    for k in 0..count {
        let m: &[[f32; 8]; 2] = bytemuck::cast_ref(&mats[a.joint(k)]);
        let w = a.weight(k);
        for h in 0..2 {
            for i in 0..8 {
                acc[h][i] = madd::<FMA>(m[h][i], w, acc[h][i]);
            }
        }
    }
}

/// `c0·x + c1·y + c2·z + c3·s` as `(c0, c1)·(x…, y…) + (c2, c3)·(z…, s…)` then the two
/// halves added: `s = 1` for points, `0` for directions. Lane w of the result is garbage
/// (the w row is never used: no divide by w, as in the spec's skinning formula) but is
/// computed anyway so that every operation stays a full vector.
#[inline(always)]
fn transform<const FMA: bool>(m: &Halves, v: [f32; 3], s: f32) -> [f32; 4] {
    let xy = [v[0], v[0], v[0], v[0], v[1], v[1], v[1], v[1]];
    let zs = [v[2], v[2], v[2], v[2], s, s, s, s];
    let mut t = [0f32; 8];
    for i in 0..8 {
        t[i] = madd::<FMA>(m[0][i], xy[i], m[1][i] * zs[i]);
    }
    [t[0] + t[4], t[1] + t[5], t[2] + t[6], t[3] + t[7]]
}

/// One block's inputs and outputs: positions, normals, tangents in, then out.
type Io<'a> = (
    &'a [[f32; 3]],
    &'a [[f32; 3]],
    &'a [[f32; 4]],
    &'a mut [[f32; 3]],
    &'a mut [[f32; 3]],
    &'a mut [[f32; 4]],
);

/// Skins one block run by run of its plan (`Influences` orders a block by influence count):
/// vertices with one influence take their joint matrix, those with 2 to 4 blend that many,
/// the rest all groups. `order` gives each stored entry's vertex within the block.
#[inline(always)]
fn skin_block<const FMA: bool, E: Group, const N: bool, const T: bool>(
    mats: &[Mat4],
    groups: usize,
    plan: &BlockPlan,
    order: &[u8],
    inf: &[E],
    io: Io<'_>,
) {
    let (p, n, t, po, no, to) = io;
    let mut first = 0;
    for (class, &count) in plan.runs.iter().enumerate() {
        let count = usize::from(count);
        for i in first..first + count {
            let v = usize::from(order[i]);
            let entry = &inf[i * groups..(i + 1) * groups];
            let mut m = [[0f32; 8]; 2];
            match class {
                0 => m = bytemuck::cast(mats[entry[0].joint(0)]),
                1..=3 => blend::<FMA, E>(mats, &entry[0], class + 1, &mut m),
                _ => {
                    for a in entry {
                        blend::<FMA, E>(mats, a, 4, &mut m);
                    }
                }
            }
            let o = transform::<FMA>(&m, p[v], 1.0);
            po[v] = [o[0], o[1], o[2]];
            if N {
                let o = transform::<FMA>(&m, n[v], 0.0);
                no[v] = [o[0], o[1], o[2]];
            }
            if T {
                let o = transform::<FMA>(&m, [t[v][0], t[v][1], t[v][2]], 0.0);
                to[v] = [o[0], o[1], o[2], t[v][3]];
            }
        }
        first += count;
    }
}

/// Normalizes the xyz of every element (a tangent's w is kept). Squared lengths first, then
/// all reciprocal square roots of the block in one vectorizable loop (8 lanes with AVX),
/// then the scaling: a square root and a divide per vertex and stream would otherwise
/// saturate the divider. Zero vectors stay zero.
#[inline(always)]
fn normalize_block<const K: usize>(v: &mut [[f32; K]]) {
    let mut inv = [0f32; BLOCK];
    let inv = &mut inv[..v.len()];
    for (i, x) in inv.iter_mut().zip(v.iter()) {
        *i = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    }
    for i in inv.iter_mut() {
        *i = if *i > 0.0 { 1.0 / i.sqrt() } else { 0.0 };
    }
    for (x, &i) in v.iter_mut().zip(inv.iter()) {
        x[0] *= i;
        x[1] *= i;
        x[2] *= i;
    }
}
