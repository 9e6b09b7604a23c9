//! Building the cached order: parent before child, blocks of whole trees, runs of rows, chunks.

use std::collections::BTreeMap;
use std::ops::Range;

use hecs::{Entity, Or, World};
use sinew_scene::{Affine3x4, GlobalTransform, LocalMatrix, Parent, Transform};

use crate::job::NO_PARENT;

use super::{
    parent_bits, Run, Storage, TransformPropagation, BLOCK_NODES, DEFAULT_MIN_CHUNK_NODES, NO_SLOT,
};

/// The nodes in query order, with their raw `Parent`.
type Nodes = Vec<(Entity, Option<Entity>)>;

/// Each node's children, in compressed rows: `list[start[k]..start[k + 1]]` are node `k`'s
/// (query indices).
struct ChildLists {
    start: Vec<u32>,
    list: Vec<u32>,
}

impl ChildLists {
    /// From each node's parent query index (`NO_PARENT`: a root).
    fn new(parent_of: &[u32]) -> Self {
        let n = parent_of.len();
        let mut start = vec![0u32; n + 1];
        for &p in parent_of {
            if p != NO_PARENT {
                start[p as usize + 1] += 1;
            }
        }
        for k in 0..n {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; n - parent_of.iter().filter(|&&p| p == NO_PARENT).count()];
        for (k, &p) in parent_of.iter().enumerate() {
            if p != NO_PARENT {
                list[fill[p as usize] as usize] = k as u32;
                fill[p as usize] += 1;
            }
        }
        ChildLists { start, list }
    }

    /// The children of node `k`.
    fn of(&self, k: usize) -> &[u32] {
        &self.list[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// The trees in depth-first pre-order: each contiguous in `order`, every parent before its
/// children.
struct Trees {
    /// Query indices.
    order: Vec<u32>,
    /// Where each tree ends in `order`.
    ends: Vec<usize>,
    /// Per node: whether a root reaches it (the others are in or below a cycle).
    reached: Vec<bool>,
}

impl Trees {
    /// From every root, with an explicit stack.
    fn new(parent_of: &[u32], children: &ChildLists) -> Self {
        let n = parent_of.len();
        let mut order: Vec<u32> = Vec::with_capacity(n);
        let mut reached = vec![false; n];
        let mut ends = Vec::new();
        let mut stack: Vec<u32> = Vec::new();
        for root in (0..n as u32).filter(|&k| parent_of[k as usize] == NO_PARENT) {
            stack.push(root);
            while let Some(k) = stack.pop() {
                order.push(k);
                reached[k as usize] = true;
                // Reversed, so the first child is visited first.
                stack.extend(children.of(k as usize).iter().rev());
            }
            ends.push(order.len());
        }
        Trees {
            order,
            ends,
            reached,
        }
    }
}

impl TransformPropagation {
    /// Builds the parent-before-child order from scratch. Iterative, O(n log n): the order
    /// within a block keeps the nodes ready to place in a sorted map.
    pub(super) fn rebuild(&mut self, world: &World) {
        self.dirty = false;
        self.built = true;
        self.rebuilds += 1;

        let nodes: Nodes = world
            .query::<(Entity, Option<&Parent>, Or<&Transform, &LocalMatrix>)>()
            .iter()
            .map(|(e, p, _)| (e, p.map(|p| p.0)))
            .collect();
        self.node_count = nodes.len();
        let parent_of = self.resolve_parents(&nodes);
        self.note_orphans();
        let children = ChildLists::new(&parent_of);
        let trees = Trees::new(&parent_of, &children);
        self.roots = trees.ends.len();

        // Nodes never reached have no root: they are in or below a cycle.
        self.cyclic.clear();
        for (k, &r) in trees.reached.iter().enumerate() {
            if !r {
                self.cyclic.push(nodes[k]);
            }
        }

        let location = self.storage.locate(world, &self.slot_of, nodes.len());
        self.blocks = blocks_of(&trees.ends);
        self.order_blocks(&nodes, &parent_of, &children, &trees.order, &location);
        self.chunk_blocks = chunks_of(
            &self.blocks,
            self.entities.len(),
            self.min_chunk_nodes.unwrap_or(DEFAULT_MIN_CHUNK_NODES),
        );

        // Entity id → slot in the new order, for the write-back.
        self.slot_of.iter_mut().for_each(|s| *s = NO_SLOT);
        for (s, e) in self.entities.iter().enumerate() {
            self.slot_of[e.id() as usize] = s as u32;
        }
        self.globals.clear();
        let largest = |c: &Range<usize>| c.clone().map(|b| self.blocks[b].len()).max();
        self.buffers = self
            .chunk_blocks
            .iter()
            .map(|c| vec![Affine3x4::IDENTITY; largest(c).unwrap_or(0)])
            .collect();

        let st = &mut self.storage;
        st.rows = disjoint_rows(&self.chunk_blocks, st);
    }

    /// Fills `slot_of` (entity id → query index) and `orphans`, and returns each node's
    /// parent query index (`NO_PARENT`: a root). A `Parent` naming an entity that is not a
    /// live node makes an orphan, propagated as a root.
    fn resolve_parents(&mut self, nodes: &Nodes) -> Vec<u32> {
        // Dense: hecs ids are small and recycled.
        let max_id = nodes.iter().map(|(e, _)| e.id() as usize + 1).max();
        self.slot_of.clear();
        self.slot_of.resize(max_id.unwrap_or(0), NO_SLOT);
        for (k, (e, _)) in nodes.iter().enumerate() {
            self.slot_of[e.id() as usize] = k as u32;
        }
        let index_of = |e: Entity, slot_of: &[u32], nodes: &Nodes| {
            let k = *slot_of.get(e.id() as usize)?;
            (k != NO_SLOT && nodes[k as usize].0 == e).then_some(k)
        };
        self.orphans.clear();
        nodes
            .iter()
            .map(|&(e, p)| {
                let p = p?;
                let k = index_of(p, &self.slot_of, nodes);
                if k.is_none() {
                    self.orphans.push((e, p));
                }
                k
            })
            .map(|k| k.unwrap_or(NO_PARENT))
            .collect()
    }

    /// Within each block, an order that keeps parents before children and, among the nodes
    /// whose parent is placed, prefers the next row of the archetype just used: nodes spawned
    /// tree after tree then form a few long runs of consecutive rows, one per archetype, that
    /// a frame reads and writes as contiguous slices. Fills `entities`, `parent_bits`,
    /// `parents` and the storage's `runs` and `block_runs`.
    fn order_blocks(
        &mut self,
        nodes: &Nodes,
        parent_of: &[u32],
        children: &ChildLists,
        trees: &[u32],
        location: &[(u32, u32)],
    ) {
        let n = nodes.len();
        let st = &mut self.storage;
        self.entities.clear();
        self.parent_bits.clear();
        self.parents.clear();
        st.runs.clear();
        st.block_runs.clear();
        self.entities.reserve(n);
        let mut new_slot = vec![NO_SLOT; n];
        let mut ready: BTreeMap<(u32, u32), u32> = BTreeMap::new();
        for block in &self.blocks {
            let base = self.entities.len();
            let first_run = st.runs.len() as u32;
            for &q in &trees[block.clone()] {
                let q = q as usize;
                if parent_of[q] == NO_PARENT {
                    ready.insert(location[q], q as u32);
                }
            }
            let mut last: Option<(u32, u32)> = None;
            while let Some(((k, row), q)) = last
                .and_then(|(k, row)| ready.remove_entry(&(k, row + 1)))
                .or_else(|| ready.pop_first())
            {
                let q = q as usize;
                let slot = self.entities.len();
                new_slot[q] = slot as u32;
                self.entities.push(nodes[q].0);
                self.parent_bits.push(parent_bits(nodes[q].1));
                let p = parent_of[q];
                self.parents.push(if p == NO_PARENT {
                    NO_PARENT
                } else {
                    // The parent is in the same tree, hence the same block, and placed.
                    new_slot[p as usize] - base as u32
                });
                // `last` is `None` at the start of each block, so runs never span blocks.
                let kids = children.of(q);
                let watched = !kids.is_empty();
                let root = p == NO_PARENT;
                match st.runs.last_mut() {
                    Some(run) if last == Some((k, row.wrapping_sub(1))) => {
                        run.len += 1;
                        run.watched |= watched;
                        run.roots |= root;
                    }
                    _ => st.runs.push(Run {
                        archetype: k,
                        row,
                        len: 1,
                        watched,
                        roots: root,
                    }),
                }
                last = Some((k, row));
                for &c in kids {
                    ready.insert(location[c as usize], c);
                }
            }
            debug_assert_eq!(self.entities.len() - base, block.len());
            st.block_runs.push(first_run..st.runs.len() as u32);
        }
    }

    /// After a rebuild: forgets reported orphans that are no longer orphans and queues the
    /// new ones for `take_orphans`.
    pub(super) fn note_orphans(&mut self) {
        if self.orphans.is_empty() && self.reported_orphans.is_empty() {
            self.unreported_orphans.clear();
            return;
        }
        let current: std::collections::HashSet<(Entity, Entity)> =
            self.orphans.iter().copied().collect();
        self.reported_orphans.retain(|o| current.contains(o));
        self.unreported_orphans = self
            .orphans
            .iter()
            .copied()
            .filter(|o| !self.reported_orphans.contains(o))
            .collect();
    }
}

impl Storage {
    /// Records the archetypes that hold nodes (index and length) and returns where each
    /// node's components lie: (index into `archetypes`, row), by query index (`slot_of`).
    fn locate(&mut self, world: &World, slot_of: &[u32], n: usize) -> Vec<(u32, u32)> {
        self.archetypes.clear();
        self.lens.clear();
        let mut location = vec![(u32::MAX, u32::MAX); n];
        for (index, archetype) in world.archetypes().enumerate() {
            if archetype.is_empty()
                || !(archetype.has::<Transform>() || archetype.has::<LocalMatrix>())
            {
                continue;
            }
            let k = self.archetypes.len() as u32;
            self.archetypes.push(index);
            self.lens.push(archetype.len());
            for (row, &id) in archetype.ids().iter().enumerate() {
                // Ids are unique among live entities, so the id alone identifies the node.
                if let Some(&q) = slot_of.get(id as usize) {
                    if q != NO_SLOT {
                        location[q as usize] = (k, row as u32);
                    }
                }
            }
        }
        location
    }
}

/// Blocks of whole trees (given where each tree ends), each small enough for its matrices to
/// stay in L1 while its locals are gathered and composed.
fn blocks_of(tree_ends: &[usize]) -> Vec<Range<usize>> {
    let mut blocks = Vec::new();
    let mut start = 0;
    for (t, &end) in tree_ends.iter().enumerate() {
        if end - start >= BLOCK_NODES || t + 1 == tree_ends.len() {
            blocks.push(start..end);
            start = end;
        }
    }
    blocks
}

/// Chunks of whole blocks, enough of them for rayon to balance, big enough (at least
/// `min_nodes`) to amortise the scheduling.
fn chunks_of(blocks: &[Range<usize>], nodes: usize, min_nodes: usize) -> Vec<Range<usize>> {
    let mut chunks = Vec::new();
    let threads = rayon::current_num_threads().max(1);
    let target = (nodes / (threads * 8)).max(min_nodes);
    let (mut first_block, mut start) = (0, 0);
    for (b, block) in blocks.iter().enumerate() {
        if block.end - start >= target || b + 1 == blocks.len() {
            chunks.push(first_block..b + 1);
            (first_block, start) = (b + 1, block.end);
        }
    }
    chunks
}

/// `rows[c * archetypes + k]`: the rows of archetype `k` that chunk `c` touches, when every
/// chunk's rows are disjoint from and after the previous chunk's in every archetype (true
/// when trees were spawned one after another, as a glTF scene is), which the parallel fused
/// pass needs to hand each chunk its own pieces of the `GlobalTransform` columns; empty
/// otherwise.
fn disjoint_rows(chunk_blocks: &[Range<usize>], st: &Storage) -> Vec<Range<u32>> {
    let kinds = st.archetypes.len();
    // Start at u32::MAX, end at 0: no row seen yet.
    #[allow(clippy::reversed_empty_ranges)]
    let mut rows = vec![u32::MAX..0; chunk_blocks.len() * kinds];
    for (c, blocks) in chunk_blocks.iter().enumerate() {
        let runs = st.block_runs[blocks.start].start..st.block_runs[blocks.end - 1].end;
        for run in &st.runs[runs.start as usize..runs.end as usize] {
            let r = &mut rows[c * kinds + run.archetype as usize];
            r.start = r.start.min(run.row);
            r.end = r.end.max(run.row + run.len);
        }
    }
    for k in 0..kinds {
        let mut end = 0;
        for c in 0..chunk_blocks.len() {
            let r = &mut rows[c * kinds + k];
            if r.start == u32::MAX {
                // This chunk has no node in archetype k: an empty piece.
                *r = end..end;
            } else if r.start < end {
                return Vec::new(); // interleaved
            } else {
                end = r.end;
            }
        }
    }
    rows
}

/// Counts the nodes (a sum over archetypes, not entities) and says whether some lack a
/// `GlobalTransform`.
pub(super) fn scan(world: &World) -> (usize, bool) {
    let mut count = 0;
    let mut missing = false;
    for archetype in world.archetypes() {
        if !archetype.is_empty() && (archetype.has::<Transform>() || archetype.has::<LocalMatrix>())
        {
            count += archetype.len() as usize;
            missing |= !archetype.has::<GlobalTransform>();
        }
    }
    (count, missing)
}

/// Gives `GlobalTransform` to the nodes without one (first run after they were spawned), so
/// that every pass can write in place.
pub(super) fn insert_missing_globals(world: &mut World) {
    let missing: Vec<Entity> = world
        .query::<(Entity, Or<&Transform, &LocalMatrix>)>()
        .without::<&GlobalTransform>()
        .iter()
        .map(|(e, _)| e)
        .collect();
    for e in missing {
        // The entity is alive: the query just returned it.
        let _ = world.insert_one(e, GlobalTransform::default());
    }
}
