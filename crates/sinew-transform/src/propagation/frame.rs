//! The fused pass: straight on the archetype columns, block by block, checking, gathering
//! the locals and composing them.

use std::ops::Range;

use hecs::{Entity, World};
use sinew_scene::{Affine3x4, GlobalTransform, LocalMatrix, Parent, Transform};

use crate::job::{ToLocalMatrix, NO_PARENT};
use crate::simd::{dispatch, Math, WithMath};

use super::chunks::run_chunks;
use super::{parent_bits, Columns, Pass, Prefetch, Run, TransformPropagation, PREFETCH_BYTES};

impl TransformPropagation {
    /// The fused pass, straight on the archetype columns, one block of trees at a time (see
    /// [`Frame::block`]). With `parallel`, chunks of blocks run on rayon, each owning the
    /// `GlobalTransform` rows of its own trees.
    pub(super) fn fused(&mut self, world: &mut World, parallel: bool) -> Pass {
        let world = &*world;
        let archetypes: Vec<_> = world.archetypes().collect();
        let st = &self.storage;
        let kinds = st.archetypes.len();
        let mut reads = Vec::with_capacity(kinds);
        let mut writes = Vec::with_capacity(kinds);
        for (&index, &len) in st.archetypes.iter().zip(&st.lens) {
            let Some(archetype) = archetypes.get(index) else {
                return Pass::Stale;
            };
            // `Frame::block` checks each run's rows: ids, generations and parents.
            if archetype.len() != len {
                return Pass::Stale;
            }
            let Some(globals) = archetype.get::<&mut GlobalTransform>() else {
                return Pass::Stale;
            };
            reads.push((
                archetype.ids(),
                archetype.get::<&Transform>(),
                archetype.get::<&LocalMatrix>(),
                archetype.get::<&Parent>(),
            ));
            writes.push(globals);
        }
        let columns: Vec<Columns> = reads
            .iter()
            .map(|(ids, t, m, p)| Columns {
                ids,
                transform: t.as_deref(),
                matrix: m.as_deref(),
                parent: p.as_deref(),
            })
            .collect();
        let mut outputs: Vec<&mut [GlobalTransform]> =
            writes.iter_mut().map(|g| &mut **g).collect();
        // `View::contains` is generic, so it inlines here, unlike `World::contains`.
        let alive = world.view::<()>();
        let frame = Frame {
            columns: &columns,
            alive: &alive,
            entities: &self.entities,
            parent_bits: &self.parent_bits,
            parents: &self.parents,
            blocks: &self.blocks,
            block_runs: &st.block_runs,
            runs: &st.runs,
            prefetch: match self.prefetch {
                Prefetch::Auto => {
                    self.entities.len() * std::mem::size_of::<GlobalTransform>() > PREFETCH_BYTES
                }
                Prefetch::Always => true,
                Prefetch::Never => false,
            },
        };
        let ok = if parallel {
            // Cut every archetype's `GlobalTransform` column into one piece per chunk.
            let chunks = self.chunk_blocks.len();
            let mut pieces: Vec<Vec<&mut [GlobalTransform]>> =
                (0..chunks).map(|_| Vec::with_capacity(kinds)).collect();
            for (k, column) in outputs.into_iter().enumerate() {
                let mut rest = column;
                let mut offset = 0;
                for (c, piece) in pieces.iter_mut().enumerate() {
                    let r = st.rows[c * kinds + k].clone();
                    let Some((_, tail)) = rest.split_at_mut_checked((r.start - offset) as usize)
                    else {
                        return Pass::Stale;
                    };
                    let Some((mine, tail)) = tail.split_at_mut_checked(r.len()) else {
                        return Pass::Stale;
                    };
                    piece.push(mine);
                    rest = tail;
                    offset = r.end;
                }
            }
            let chunk_blocks = &self.chunk_blocks;
            let tasks = pieces.into_iter().zip(self.buffers.iter_mut());
            run_chunks(tasks, |c, (mut piece, buffer)| {
                let first = &st.rows[c * kinds..(c + 1) * kinds];
                run_blocks(&frame, chunk_blocks[c].clone(), &mut piece, first, buffer)
            })
        } else {
            // Every block in one go, in the largest chunk's buffer (one buffer stays in L1).
            let whole = vec![0..0; kinds];
            let Some(buffer) = self.buffers.iter_mut().max_by_key(|b| b.len()) else {
                return Pass::Done; // no chunk: no node
            };
            run_blocks(&frame, 0..self.blocks.len(), &mut outputs, &whole, buffer)
        };
        if ok {
            Pass::Done
        } else {
            Pass::Stale
        }
    }
}

/// Runs [`Frame::block`] over `blocks` in order; `false` as soon as one finds the cache stale.
/// With AVX2 arithmetic where the CPU has it (same bits either way, see [`crate::simd`]).
pub(super) fn run_blocks(
    frame: &Frame,
    blocks: Range<usize>,
    outputs: &mut [&mut [GlobalTransform]],
    first: &[Range<u32>],
    buffer: &mut [Affine3x4],
) -> bool {
    struct Run<'a, 'b, 'c, 'w> {
        frame: &'a Frame<'b, 'w>,
        blocks: Range<usize>,
        outputs: &'a mut [&'c mut [GlobalTransform]],
        first: &'a [Range<u32>],
        buffer: &'a mut [Affine3x4],
    }
    impl WithMath for Run<'_, '_, '_, '_> {
        type Output = bool;
        #[inline(always)]
        fn run<M: Math>(self, math: M) -> bool {
            let Run {
                frame,
                blocks,
                outputs,
                first,
                buffer,
            } = self;
            // A loop, not `Iterator::all`: a closure would be compiled without AVX2.
            for b in blocks {
                if !frame.block(math, b, outputs, first, buffer) {
                    return false;
                }
            }
            true
        }
    }
    dispatch(Run {
        frame,
        blocks,
        outputs,
        first,
        buffer,
    })
}

/// What one frame's fused pass reads: the world's columns and the cached order.
pub(super) struct Frame<'a, 'w> {
    columns: &'a [Columns<'w>],
    alive: &'a hecs::ViewBorrow<'w, ()>,
    entities: &'a [Entity],
    parent_bits: &'a [u64],
    parents: &'a [u32],
    blocks: &'a [Range<usize>],
    block_runs: &'a [Range<u32>],
    runs: &'a [Run],
    /// Whether to prefetch the `GlobalTransform` rows (see [`Prefetch`]).
    prefetch: bool,
}

impl Frame<'_, '_> {
    /// Propagates block `b` (whole trees) in three steps, each a tight loop over runs of
    /// consecutive rows: check that every row still holds the cached node (alive, in runs that
    /// hold a parent) with the cached `Parent`; gather the local matrices into `buffer`, eight
    /// `T·R·S` at a time;
    /// compose parent before child in `buffer`, which stays in L1, writing each global to its
    /// `GlobalTransform` row as soon as it is known, so that the stores (mostly cache misses
    /// on a crowd) overlap the arithmetic of the next nodes. `outputs[k]` holds the rows of
    /// archetype `k` from `first[k].start` on.
    ///
    /// Returns `false`, having written nothing, when a node is not where, or not what, the
    /// cache says (the caller rebuilds and redoes the frame).
    #[inline(always)]
    pub(super) fn block<M: Math>(
        &self,
        math: M,
        b: usize,
        outputs: &mut [&mut [GlobalTransform]],
        first: &[Range<u32>],
        buffer: &mut [Affine3x4],
    ) -> bool {
        let nodes = self.blocks[b].clone();
        let entities = &self.entities[nodes.clone()];
        let expected = &self.parent_bits[nodes.clone()];
        let parents = &self.parents[nodes.clone()];
        let Some(buffer) = buffer.get_mut(..nodes.len()) else {
            return false;
        };
        let range = &self.block_runs[b];
        let runs = &self.runs[range.start as usize..range.end as usize];
        self.unchanged(runs, entities, expected)
            && self.gather_locals(math, runs, outputs, first, buffer)
            && compose_block(math, runs, parents, outputs, first, buffer)
    }

    /// The first step of [`Self::block`]: whether every row of `runs` still holds the cached
    /// node (the entities of the block, `entities`) with the cached `Parent` (`expected`), and
    /// the nodes of runs that hold a parent are alive.
    #[inline(always)]
    fn unchanged(&self, runs: &[Run], entities: &[Entity], expected: &[u64]) -> bool {
        let mut start = 0;
        for run in runs {
            let (rows, here) = run.ranges(start);
            start = here.end;
            let Some(c) = self.columns.get(run.archetype as usize) else {
                return false;
            };
            let (Some(entities), Some(expected)) =
                (entities.get(here.clone()), expected.get(here.clone()))
            else {
                return false;
            };
            // `Parent`s as bits, OR-ed together: one test per run, and a loop the compiler
            // vectorizes. (`Entity::to_bits` is never 0, the bits of "no parent". An archetype
            // never gains or loses `Parent`, so rows without the column can only have cached
            // parents if this is another `World` whose archetype at the same index differs.)
            let mut changed = 0;
            match c.parent {
                Some(column) => {
                    let Some(column) = column.get(rows.clone()) else {
                        return false;
                    };
                    for (p, &x) in column.iter().zip(expected) {
                        changed |= parent_bits(Some(p.0)) ^ x;
                    }
                }
                None => {
                    for &x in expected {
                        changed |= x;
                    }
                }
            }
            // Each row still holds the cached entity id.
            let Some(ids) = c.ids.get(rows.clone()) else {
                return false;
            };
            let mut moved = 0;
            for (&id, e) in ids.iter().zip(entities) {
                moved |= id ^ e.id();
            }
            // And the same entity, alive with the cached generation? A node despawned with
            // its id reused in the same row (same components, same `Parent`) gets the right
            // matrix for the new entity anyway; only the cached children of the dead one would
            // be wrong (their `Parent` is dead: they are roots now). So runs without children
            // skip this check, the dearest of all (a lookup in hecs's entity table per node).
            if changed != 0
                || moved != 0
                || (run.watched && !entities.iter().all(|&e| self.alive.contains(e)))
            {
                return false;
            }
        }
        true
    }

    /// The second step of [`Self::block`]: the local matrices of `runs` into `buffer`, eight
    /// `T·R·S` at a time (a glTF `matrix` as it is), the `GlobalTransform` rows to be written
    /// prefetched meanwhile when asked to.
    #[inline(always)]
    fn gather_locals<M: Math>(
        &self,
        math: M,
        runs: &[Run],
        outputs: &[&mut [GlobalTransform]],
        first: &[Range<u32>],
        buffer: &mut [Affine3x4],
    ) -> bool {
        // Padding for the lanes of a last, partial group of four.
        const PAD: Transform = Transform::IDENTITY;
        let mut start = 0;
        for run in runs {
            let (rows, here) = run.ranges(start);
            start = here.end;
            let k = run.archetype as usize;
            let c = &self.columns[k];
            let (Some(out), Some(globals), Some(first)) =
                (buffer.get_mut(here), outputs.get(k), first.get(k))
            else {
                return false;
            };
            // The `GlobalTransform` rows this run writes in the next loop: their cache lines
            // are requested now, while T·R·S computes, so that the stores do not each wait for
            // memory (see BENCHMARKS.md: a quarter of the time on crowds that left the caches).
            let rows_out = globals
                .as_ptr()
                .wrapping_add(rows.start.wrapping_sub(first.start as usize));
            match (c.matrix, c.transform) {
                // A glTF `matrix` wins over TRS and is used exactly.
                (Some(m), _) => {
                    let Some(m) = m.get(rows) else {
                        return false;
                    };
                    for (out, m) in out.iter_mut().zip(m) {
                        *out = m.local_matrix();
                    }
                }
                (None, Some(t)) => {
                    let Some(t) = t.get(rows) else {
                        return false;
                    };
                    let mut eights = t.chunks_exact(8);
                    let mut outs = out.chunks_exact_mut(8);
                    for (q, (t, out)) in (&mut eights).zip(&mut outs).enumerate() {
                        if self.prefetch {
                            for row in 0..8 {
                                math.prefetch(rows_out.wrapping_add(q * 8 + row));
                            }
                        }
                        let t: [&Transform; 8] =
                            [&t[0], &t[1], &t[2], &t[3], &t[4], &t[5], &t[6], &t[7]];
                        // Always eight: `chunks_exact_mut(8)`.
                        if let Ok(out) = <&mut [Affine3x4; 8]>::try_from(out) {
                            math.trs_x8(t, out);
                        }
                    }
                    let (t, out) = (eights.remainder(), outs.into_remainder());
                    let mut fours = t.chunks_exact(4);
                    let mut outs = out.chunks_exact_mut(4);
                    for (t, out) in (&mut fours).zip(&mut outs) {
                        out.copy_from_slice(&math.trs_x4([&t[0], &t[1], &t[2], &t[3]]));
                    }
                    let (t, out) = (fours.remainder(), outs.into_remainder());
                    let mut trs = [&PAD; 4];
                    for (lane, t) in trs.iter_mut().zip(t) {
                        *lane = t;
                    }
                    for (out, local) in out.iter_mut().zip(math.trs_x4(trs)) {
                        *out = local;
                    }
                }
                (None, None) => return false,
            }
        }
        true
    }
}

/// The third step of [`Frame::block`]: composes `runs` parent before child in `buffer`, which
/// stays in L1, writing each global to its `GlobalTransform` row as soon as it is known.
#[inline(always)]
fn compose_block<M: Math>(
    math: M,
    runs: &[Run],
    parents: &[u32],
    outputs: &mut [&mut [GlobalTransform]],
    first: &[Range<u32>],
    buffer: &mut [Affine3x4],
) -> bool {
    let mut start = 0;
    for run in runs {
        let (rows, here) = run.ranges(start);
        start = here.end;
        let k = run.archetype as usize;
        let (Some(out), Some(first)) = (outputs.get_mut(k), first.get(k)) else {
            return false;
        };
        let first = first.start as usize;
        let Some(out) = out.get_mut(rows.start.wrapping_sub(first)..rows.end.wrapping_sub(first))
        else {
            return false;
        };
        let Some(parents) = parents.get(here.clone()) else {
            return false;
        };
        let Some(buffer) = buffer.get_mut(..here.end) else {
            return false;
        };
        // Runs without a root (the usual case: roots lack `Parent`, so they have
        // archetypes of their own) need no test for one.
        if run.roots {
            compose_run::<M, true>(math, buffer, here.start, parents, out);
        } else {
            compose_run::<M, false>(math, buffer, here.start, parents, out);
        }
    }
    true
}

/// Composes one run, parents before children: node `start + j` of `buffer` becomes
/// `buffer[parents[j]] · buffer[start + j]` (or stays, for a root, when `ROOTS`), also written
/// to `out[j]`. Parents come before their children in the same block (by construction).
///
/// Indexed over slices cut to the run, so that the compiler drops the bounds tests of
/// `buffer[i]`, `parents[j]` and `out[j]` (zipped iterators kept a test of `i` and spilled a
/// pointer: 5 instructions a node of ~85, callgrind).
#[inline(always)]
pub(super) fn compose_run<M: Math, const ROOTS: bool>(
    math: M,
    buffer: &mut [Affine3x4],
    start: usize,
    parents: &[u32],
    out: &mut [GlobalTransform],
) {
    let len = parents.len().min(out.len()); // both the run's length
    let (parents, out) = (&parents[..len], &mut out[..len]);
    for j in 0..len {
        let i = start + j;
        let local = buffer[i];
        out[j].0 = if ROOTS && parents[j] == NO_PARENT {
            local // a root's global, already in `buffer[i]`
        } else {
            let global = math.product(&buffer[parents[j] as usize], &local);
            math.store(&mut buffer[i], &global);
            global
        };
    }
}

impl Run {
    /// The run's rows in its archetype, and its nodes' indices in its block given the index
    /// of its first node.
    #[inline(always)]
    pub(super) fn ranges(&self, start: usize) -> (Range<usize>, Range<usize>) {
        let (row, len) = (self.row as usize, self.len as usize);
        (row..row + len, start..start + len)
    }
}
