//! The ECS layer: [`TransformPropagation`], a cached parent-before-child order over a
//! `hecs::World`, fed to the slice kernel of [`crate::job`].

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use hecs::{Entity, Or, World};
use rayon::prelude::*;
use sinew_scene::{Affine3x4, GlobalTransform, LocalMatrix, Parent, Transform};

use crate::job::{propagate_with, ToLocalMatrix, NO_PARENT};
use crate::simd::{dispatch, Math, WithMath};

/// How a pass over the cached order ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pass {
    /// Every node written.
    Done,
    /// The world no longer matches the cached order.
    Stale,
}

/// Marks an entity id with no slot in the cached order.
const NO_SLOT: u32 = u32::MAX;

/// Entities per batch of the parallel `GlobalTransform` write-back.
const WRITE_BATCH: u32 = 4096;

/// Why [`TransformPropagation::run`] could not give every entity a global matrix.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TransformError {
    /// These entities' `Parent` links form a cycle or lead into one, so they have no root.
    /// Every other entity was propagated; these kept their old `GlobalTransform` (or got the
    /// identity, if they had none).
    #[error("{} entities are in or below a Parent cycle (first: {:?})", .0.len(), .0.first())]
    Cycle(Vec<Entity>),
}

/// Whether [`TransformPropagation`] asks the CPU for the `GlobalTransform` rows it is about
/// to write while it computes them (a hint to the cache: results never depend on it).
///
/// Writing a row that is not in the cache first waits for memory to send it. When
/// propagation runs frame after frame with nothing else in between (a propagation-only
/// benchmark), a crowd whose rows fit in a core's L2 cache finds them still there, and asking
/// again only costs time; when skinning, rendering or anything else has streamed through the
/// caches since the last frame, as in an engine's frame, asking a few hundred nodes ahead
/// saves a good part of the time. Measured on a 2-vCPU Xeon VM (BENCHMARKS.md): 1,000 Foxes
/// alone, about 0.5 ns a node more with the hints; the built-in demo crowd in `sinew bench`'s
/// whole frame (animation, propagation, skinning), 16–18 ns a node with them against 20–22
/// without.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Prefetch {
    /// Only when the nodes' `GlobalTransform`s take more than 2 MiB (a core's L2 cache on the
    /// benchmark machine), which no cache holds from one frame to the next anyway: right for
    /// propagation run on its own.
    #[default]
    Auto,
    /// Always: right when other systems run between two propagations, as in a whole frame
    /// (what the `sinew` crate's `Runtime` and `sinew bench` use).
    Always,
    /// Never (or on CPUs without AVX2, where the hints are not given anyway).
    Never,
}

/// Transform propagation for a `hecs::World`: computes every node's [`GlobalTransform`].
///
/// **Reads** [`Transform`] and [`LocalMatrix`] (which, when present, takes precedence: a glTF
/// `matrix` is used exactly) and [`Parent`]. **Writes** [`GlobalTransform`] (inserted on
/// entities that lack it). The nodes are the entities that have a `Transform` or a
/// `LocalMatrix`; an entity whose `Parent` is not such a node is a root (an *orphan*, see
/// below). [`Children`] is not read: `Parent` is the source of truth, and the
/// [`hierarchy`](crate::hierarchy) helpers keep both in step for everyone else.
///
/// **Order in a frame:** run it *after* animation (which writes `Transform`) and *before*
/// skinning, cameras, lights and rendering (which read `GlobalTransform`).
///
/// Result: a root's global is its local; a child's is `parent global · local`, with the
/// local `T · R · S` (glTF 2.0 §3.5.3 "Transformations").
///
/// # What is cached, and when it is rebuilt
///
/// The struct keeps every node in parent-before-child order, in blocks of whole trees (about
/// 256 nodes, whose matrices stay in L1) grouped into chunks that rayon propagates in
/// parallel. Within a block the order prefers, among the nodes whose parent is already
/// placed, the next row of the archetype just used, so nodes spawned tree after tree (as
/// `sinew-gltf` spawns scenes) form a few long runs of consecutive rows, one per archetype:
/// a frame then reads `Transform` and writes `GlobalTransform` as contiguous slices of the
/// world's archetype columns, the way the slice kernel reads and writes its arrays, rather
/// than looking each entity up. Each [`run`](Self::run) checks, without a separate scan of
/// the world:
///
/// * the number of entities with `Transform` or `LocalMatrix` (a sum over archetypes, not
///   over entities) against the cached count — this catches spawns, and components added;
/// * that every archetype holding nodes has its cached length, and that every cached row
///   still holds the cached node — the same entity id and, for the nodes with children,
///   alive with the same generation (not despawned with its id reused in the same row; a
///   reused leaf gets the right matrix anyway) — with the same `Parent` as when the order
///   was built: this catches despawns, components added or removed (the entity moves
///   to another archetype) and reparenting. These checks run in tight loops over the runs of
///   rows, block by block (so in parallel, each chunk over its own rows), before the block
///   writes anything.
///
/// Together these detect every change that affects the result, whether made with the
/// [`hierarchy`](crate::hierarchy) helpers or with plain `hecs` calls (`spawn`, `despawn`,
/// `insert_one(e, Parent(..))`, `remove_one::<Parent>`): if the cached nodes are all still
/// nodes with unchanged parents and the count is unchanged, the node set and the hierarchy
/// are exactly the cached ones. On a mismatch the order is rebuilt (iteratively, in
/// O(n log n)) and the frame re-run. Edits to `Children` alone are not looked at (it is not
/// read), and moving a node (writing `Transform` or `LocalMatrix`) or spawning entities that
/// are not nodes never causes a rebuild.
/// [`mark_hierarchy_changed`](Self::mark_hierarchy_changed) forces a rebuild anyway.
///
/// # Faults made by game code
///
/// * **A `Parent` naming a despawned entity** (a plain `World::despawn` of a parent instead of
///   [`despawn_recursive`](crate::despawn_recursive)), or an entity that is not a node: the
///   child is an orphan, propagated as a root — its global matrix is its local one, and its
///   subtree follows it. [`take_orphans`](Self::take_orphans) reports each such link once;
///   [`orphans`](Self::orphans) lists the current ones. No error, no panic, and no other
///   node changes.
/// * **NaN or infinite values written into a `Transform` or `LocalMatrix`**: not checked (a
///   test per node would cost every frame of every valid scene). They reach the global
///   matrices of that node and of its descendants, and no others: each global is computed
///   from its own ancestors only, in every code path (parallel or not), so other trees —
///   other instances — keep their exact bits. Nothing accumulates from frame to frame: once the
///   values are finite again, the next run gives the right matrices.
///
/// # Why unchanged subtrees are recomputed
///
/// `hecs` keeps no change ticks, so skipping unchanged nodes would mean comparing every
/// `Transform` against a stored copy: a 48-byte load and compare per node, plus a flag per
/// subtree, against the ~30 SIMD multiply-adds (T·R·S and one affine product) it would save. With
/// animation every joint moves every frame, where that check is pure overhead; so every node
/// is recomputed every frame.
///
/// # Threads
///
/// Results are bit-identical however many threads run it: each node's matrix is computed by
/// the same operations in the same order, only different trees go to different threads.
/// (On x86-64 CPUs with AVX2 the loops run with 256-bit registers; the operations, hence
/// the bits, are the same as the portable product, [`Affine3x4::mul_affine`].)
/// When trees were spawned one after another (as `sinew-gltf` spawns scenes), each chunk's
/// rows are disjoint from the other chunks' in every archetype, so each parallel task is
/// handed its own pieces of the `GlobalTransform` columns and writes them in place: one
/// pass, no shared mutable access. Otherwise (rows of different chunks interleave, e.g.
/// after components were added to some roots) the parallel path computes into a buffer and
/// then writes back in parallel in archetype order.
///
/// [`run`](Self::run) uses the current rayon pool: the calling thread takes chunks itself,
/// beside one helper job per other worker, each with a contiguous share of the chunks that
/// the others take from the back once theirs is done; at the end the caller waits for the
/// helpers' last chunks spinning, for at most twice its own mean chunk time, rather than
/// falling asleep and having to be woken. Call it from inside the pool that runs the engine's
/// systems (rayon's `ThreadPool::install`, `sinew::rayon` in the umbrella crate, or from a
/// rayon task), right after a system that ran in parallel on it (as `sinew-animation`'s
/// does): the other workers are then still awake.
/// After a serial step they sleep, and waking one cost the caller about 50 µs on the 2-vCPU
/// benchmark VM (5 % of a 10,000-Fox frame on two threads). A call from a thread outside any
/// pool takes the place of one of the global pool's workers; it then waits on a lock for the
/// helper jobs to run, so a global pool busy with other jobs delays it.
///
/// In an engine's frame, where skinning or rendering run between two propagations, build it
/// with [`with_prefetch`](Self::with_prefetch)`(`[`Prefetch::Always`]`)`: the rows it writes
/// have left the caches by then (see [`Prefetch`] for the measured difference).
///
/// On the first run after nodes were spawned without a `GlobalTransform`, the component is
/// inserted (moving them to another archetype, hence one rebuild), so that every pass can
/// write in place.
///
/// ```
/// use sinew_transform::{TransformPropagation, hierarchy::set_parent};
/// use sinew_scene::{GlobalTransform, Transform};
/// use glam::Vec3;
///
/// let mut world = hecs::World::new();
/// let root = world.spawn((Transform::from_translation(Vec3::X),));
/// let child = world.spawn((Transform::from_translation(Vec3::Y),));
/// set_parent(&mut world, child, root)?;
///
/// let mut propagation = TransformPropagation::new();
/// // Each frame: animation, then
/// propagation.run(&mut world)?;
/// // then skinning and rendering read GlobalTransform.
/// let global = world.get::<&GlobalTransform>(child)?.0;
/// assert_eq!(global.translation(), Vec3::new(1.0, 1.0, 0.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// [`Children`]: sinew_scene::Children
#[derive(Debug, Default)]
pub struct TransformPropagation {
    /// Nodes in parent-before-child order, each block (of whole trees) contiguous.
    entities: Vec<Entity>,
    /// The `Parent` each node had when the order was built, as [`parent_bits`] (never 0), or
    /// 0 for none: bits, so that a frame compares a run of them in a vectorized loop.
    parent_bits: Vec<u64>,
    /// Parent index of each node relative to the start of its block, or `NO_PARENT`.
    parents: Vec<u32>,
    /// Node ranges of the blocks; each holds whole trees, about `BLOCK_NODES` nodes.
    blocks: Vec<Range<usize>>,
    /// Block ranges of the chunks (parallel tasks); each holds whole blocks.
    chunk_blocks: Vec<Range<usize>>,
    /// Number of trees (roots).
    roots: usize,
    /// Nodes left out because they have no root, with the `Parent` they had.
    cyclic: Vec<(Entity, Option<Entity>)>,
    /// Orphans as of the last rebuild: nodes whose `Parent` names an entity that is not a
    /// live node, with that entity.
    orphans: Vec<(Entity, Entity)>,
    /// Orphans found by a rebuild and not yet returned by `take_orphans`.
    unreported_orphans: Vec<(Entity, Entity)>,
    /// Orphans already returned by `take_orphans` that are still orphans.
    reported_orphans: std::collections::HashSet<(Entity, Entity)>,
    /// `Entity::id()` → slot in `entities`, or `NO_SLOT`.
    slot_of: Vec<u32>,
    /// Global matrix of each node, in `entities` order.
    globals: Vec<Affine3x4>,
    /// `entities.len() + cyclic.len()`: the node count at build time.
    node_count: usize,
    /// Rebuild on the next run.
    dirty: bool,
    /// Whether an order was ever built.
    built: bool,
    /// How many times the order was built.
    rebuilds: u64,
    /// Smallest chunk for the parallel pass; `None`: `DEFAULT_MIN_CHUNK_NODES`.
    min_chunk_nodes: Option<usize>,
    /// When to prefetch the `GlobalTransform` rows.
    prefetch: Prefetch,
    /// Where each node's components are stored.
    storage: Storage,
    /// Per chunk: room for the globals of its largest block, allocated at each rebuild so that
    /// a frame does not allocate and fill them anew (a 100,000-node chain is one 6 MiB block).
    buffers: Vec<Vec<Affine3x4>>,
}

/// Where the cached nodes' components lie in the world's archetype tables, so that a frame
/// reads and writes columns by row instead of looking each entity up.
#[derive(Debug, Default)]
struct Storage {
    /// Index in `World::archetypes()` of each archetype that holds nodes.
    archetypes: Vec<usize>,
    /// `rows[c * archetypes.len() + k]`: the rows of archetype `k` that chunk `c` touches.
    /// Empty when the chunks' rows are not disjoint and increasing in every archetype: then
    /// the fused pass cannot hand each chunk its own `&mut [GlobalTransform]` pieces.
    rows: Vec<Range<u32>>,
    /// Each archetype's length when the order was built.
    lens: Vec<u32>,
    /// The nodes in cached order as runs of consecutive rows of one archetype.
    runs: Vec<Run>,
    /// Per block: its range of `runs`.
    block_runs: Vec<Range<u32>>,
}

/// Consecutive nodes of the cached order that lie in consecutive rows of one archetype.
#[derive(Clone, Copy, Debug)]
struct Run {
    /// Index into `Storage::archetypes`.
    archetype: u32,
    /// First row.
    row: u32,
    /// Number of nodes (and rows).
    len: u32,
    /// Whether some node of the run has children (see `Frame::block`).
    watched: bool,
    /// Whether some node of the run is a root (the others' products need no test for it).
    roots: bool,
}

/// One archetype's columns, borrowed for a frame.
struct Columns<'w> {
    /// The entity id in each row.
    ids: &'w [u32],
    transform: Option<&'w [Transform]>,
    matrix: Option<&'w [LocalMatrix]>,
    parent: Option<&'w [Parent]>,
}

/// Nodes per block (whole trees, so a block may be larger): 256 matrices are 12 KiB, which
/// stay in L1 between computing the locals and composing them.
const BLOCK_NODES: usize = 256;

/// With [`Prefetch::Auto`], above this many bytes of `GlobalTransform` the rows to be written
/// are prefetched. Rows that fit in a core's L2 (2 MiB on the benchmark machine) are still
/// cached from the previous frame when nothing else ran in between, and the prefetches then
/// only cost time (about 0.5 ns per node measured on 1,000 Foxes, 1.6 MiB); larger crowds
/// never are, and gain a quarter of their time.
const PREFETCH_BYTES: usize = 2 << 20;

/// Default smallest number of nodes per parallel chunk.
const DEFAULT_MIN_CHUNK_NODES: usize = 512;

impl TransformPropagation {
    /// An empty cache; the first [`run`](Self::run) builds it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the smallest number of nodes (whole trees) that one parallel task propagates
    /// (default 512); smaller chunks balance better but cost more scheduling. Takes effect at
    /// the next rebuild. Results do not depend on it.
    pub fn with_min_chunk_nodes(mut self, nodes: usize) -> Self {
        self.min_chunk_nodes = Some(nodes.max(1));
        self.dirty = true;
        self
    }

    /// Sets when the `GlobalTransform` rows are prefetched (default [`Prefetch::Auto`]; use
    /// [`Prefetch::Always`] when other systems run between two propagations). Results do not
    /// depend on it.
    ///
    /// ```
    /// use sinew_transform::{Prefetch, TransformPropagation};
    ///
    /// // In an engine's frame, skinning and rendering run between two propagations.
    /// let mut propagation = TransformPropagation::new().with_prefetch(Prefetch::Always);
    /// let mut world = hecs::World::new();
    /// propagation.run(&mut world)?;
    /// # Ok::<(), sinew_transform::TransformError>(())
    /// ```
    pub fn with_prefetch(mut self, prefetch: Prefetch) -> Self {
        self.prefetch = prefetch;
        self
    }

    /// Forces a rebuild of the cached order on the next [`run`](Self::run).
    ///
    /// Never needed for correctness (see the type's docs for what is detected); useful to
    /// move the rebuild cost to a frame of your choice.
    pub fn mark_hierarchy_changed(&mut self) {
        self.dirty = true;
    }

    /// Number of nodes propagated by the last run.
    pub fn len(&self) -> usize {
        self.entities.len()
    }

    /// Whether the last run propagated no node.
    pub fn is_empty(&self) -> bool {
        self.entities.is_empty()
    }

    /// Number of independent hierarchies (roots) in the cached order.
    pub fn root_count(&self) -> usize {
        self.roots
    }

    /// How many times the cached order has been built so far.
    pub fn rebuild_count(&self) -> u64 {
        self.rebuilds
    }

    /// The cached nodes in propagation order (parents before children).
    pub fn entities(&self) -> &[Entity] {
        &self.entities
    }

    /// The orphans as of the last rebuild of the cached order: each node whose [`Parent`]
    /// names an entity that is not a live node (despawned with plain `hecs` calls rather than
    /// [`despawn_recursive`](crate::despawn_recursive), or never one), with that entity.
    ///
    /// An orphan is propagated as a root: its global matrix is its local one, and its
    /// subtree follows it. Its `Parent` component is left as it is (reparent it with
    /// [`set_parent`](crate::set_parent) or drop it with [`remove_parent`](crate::remove_parent)).
    pub fn orphans(&self) -> &[(Entity, Entity)] {
        &self.orphans
    }

    /// The orphans (see [`orphans`](Self::orphans)) not returned by an earlier call: each
    /// dangling `Parent` is reported once, however many frames it stays, and again only if it
    /// is fixed and then dangles anew. Cheap: orphans are found when the order is rebuilt,
    /// which the despawn that made them causes, not every frame.
    ///
    /// ```
    /// use sinew_scene::{GlobalTransform, Transform};
    /// use sinew_transform::{set_parent, TransformPropagation};
    /// use glam::Vec3;
    ///
    /// let mut world = hecs::World::new();
    /// let parent = world.spawn((Transform::from_translation(Vec3::X),));
    /// let child = world.spawn((Transform::from_translation(Vec3::Y),));
    /// set_parent(&mut world, child, parent)?;
    /// let mut propagation = TransformPropagation::new();
    /// propagation.run(&mut world)?;
    ///
    /// world.despawn(parent)?; // a plain despawn leaves child's Parent dangling
    /// propagation.run(&mut world)?;
    /// assert_eq!(propagation.take_orphans(), vec![(child, parent)]);
    /// assert_eq!(world.get::<&GlobalTransform>(child)?.0.translation(), Vec3::Y);
    /// propagation.run(&mut world)?;
    /// assert!(propagation.take_orphans().is_empty(), "reported once");
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn take_orphans(&mut self) -> Vec<(Entity, Entity)> {
        let taken = std::mem::take(&mut self.unreported_orphans);
        self.reported_orphans.extend(taken.iter().copied());
        taken
    }

    /// Propagates: writes every node's [`GlobalTransform`], on the current rayon pool.
    ///
    /// Returns [`TransformError::Cycle`] when some `Parent` links form a cycle (possible only
    /// through plain `hecs` edits; the helpers refuse them); all other nodes are still
    /// written.
    pub fn run(&mut self, world: &mut World) -> Result<(), TransformError> {
        self.run_with(world, rayon::current_num_threads() > 1)
    }

    /// Like [`run`](Self::run), but on the calling thread only, in one fused pass, whatever
    /// the rayon pool; gives the same bits as `run`.
    pub fn run_single_threaded(&mut self, world: &mut World) -> Result<(), TransformError> {
        self.run_with(world, false)
    }

    fn run_with(&mut self, world: &mut World, parallel: bool) -> Result<(), TransformError> {
        let (count, missing_global) = scan(world);
        if missing_global {
            // Inserting moves entities to other archetypes: the stored rows are stale.
            insert_missing_globals(world);
            self.dirty = true;
        }
        if !self.built || self.dirty || count != self.node_count {
            self.rebuild(world);
        }
        let parallel = parallel && self.chunk_blocks.len() > 1;
        let mut outcome = self.pass(world, parallel);
        if outcome == Pass::Stale {
            // The hierarchy changed in a way only the pass itself sees: rebuild and redo.
            // The world is unchanged since, so the second pass cannot go stale.
            self.rebuild(world);
            outcome = self.pass(world, parallel);
            debug_assert!(outcome != Pass::Stale);
        }
        if self.cyclic.is_empty() {
            Ok(())
        } else {
            Err(TransformError::Cycle(
                self.cyclic.iter().map(|&(e, _)| e).collect(),
            ))
        }
    }

    /// One propagation over the cached order. Same formula, same bits on every path.
    fn pass(&mut self, world: &mut World, parallel: bool) -> Pass {
        if !self.cyclic_unchanged(world) {
            return Pass::Stale;
        }
        if !parallel || !self.storage.rows.is_empty() {
            // Gather, compute and write in one pass, straight on the archetype columns; in
            // parallel each chunk of trees owns its own rows of every `GlobalTransform` column.
            self.fused(world, parallel)
        } else {
            // The chunks' rows interleave in some archetype, so they cannot own disjoint
            // pieces of it: compute into a buffer in parallel, then write back in parallel in
            // archetype order.
            let outcome = self.compute(world);
            if outcome == Pass::Done {
                self.write_back(world);
            }
            outcome
        }
    }

    /// Builds the parent-before-child order from scratch. Iterative, O(n log n): the order
    /// within a block keeps the nodes ready to place in a sorted map.
    fn rebuild(&mut self, world: &World) {
        self.dirty = false;
        self.built = true;
        self.rebuilds += 1;

        // Nodes in query order, with their raw Parent.
        let nodes: Vec<(Entity, Option<Entity>)> = world
            .query::<(Entity, Option<&Parent>, Or<&Transform, &LocalMatrix>)>()
            .iter()
            .map(|(e, p, _)| (e, p.map(|p| p.0)))
            .collect();
        let n = nodes.len();
        self.node_count = n;

        // Entity id → query index (dense: hecs ids are small and recycled).
        let max_id = nodes.iter().map(|(e, _)| e.id() as usize + 1).max();
        self.slot_of.clear();
        self.slot_of.resize(max_id.unwrap_or(0), NO_SLOT);
        for (k, (e, _)) in nodes.iter().enumerate() {
            self.slot_of[e.id() as usize] = k as u32;
        }
        let index_of = |e: Entity, slot_of: &[u32], nodes: &[(Entity, Option<Entity>)]| {
            let k = *slot_of.get(e.id() as usize)?;
            (k != NO_SLOT && nodes[k as usize].0 == e).then_some(k)
        };
        // Parent query index per node (NO_PARENT: a root). A `Parent` naming an entity that
        // is not a live node makes an orphan, propagated as a root.
        self.orphans.clear();
        let parent_of: Vec<u32> = nodes
            .iter()
            .map(|&(e, p)| {
                let p = p?;
                let k = index_of(p, &self.slot_of, &nodes);
                if k.is_none() {
                    self.orphans.push((e, p));
                }
                k
            })
            .map(|k| k.unwrap_or(NO_PARENT))
            .collect();
        self.note_orphans();

        // Children in compressed rows: child_start[k]..child_start[k+1] indexes `child_list`.
        let mut child_start = vec![0u32; n + 1];
        for &p in &parent_of {
            if p != NO_PARENT {
                child_start[p as usize + 1] += 1;
            }
        }
        for k in 0..n {
            child_start[k + 1] += child_start[k];
        }
        let mut fill = child_start.clone();
        let mut child_list = vec![0u32; n - parent_of.iter().filter(|&&p| p == NO_PARENT).count()];
        for (k, &p) in parent_of.iter().enumerate() {
            if p != NO_PARENT {
                child_list[fill[p as usize] as usize] = k as u32;
                fill[p as usize] += 1;
            }
        }

        // Depth-first pre-order from every root with an explicit stack: each tree ends up
        // contiguous in `dfs`, every parent before its children.
        let mut dfs: Vec<u32> = Vec::with_capacity(n);
        let mut reached = vec![false; n];
        let mut tree_ends = Vec::new();
        let mut stack: Vec<u32> = Vec::new();
        for root in (0..n as u32).filter(|&k| parent_of[k as usize] == NO_PARENT) {
            stack.push(root);
            while let Some(k) = stack.pop() {
                dfs.push(k);
                reached[k as usize] = true;
                let children = &child_list[child_start[k as usize] as usize..]
                    [..(child_start[k as usize + 1] - child_start[k as usize]) as usize];
                // Reversed, so the first child is visited first.
                stack.extend(children.iter().rev());
            }
            tree_ends.push(dfs.len());
        }
        self.roots = tree_ends.len();

        // Nodes never reached have no root: they are in or below a cycle.
        self.cyclic.clear();
        for (k, &r) in reached.iter().enumerate() {
            if !r {
                self.cyclic.push(nodes[k]);
            }
        }

        // Where each node's components lie: (index into `storage.archetypes`, row).
        let st = &mut self.storage;
        st.archetypes.clear();
        st.lens.clear();
        let mut location = vec![(u32::MAX, u32::MAX); n];
        for (index, archetype) in world.archetypes().enumerate() {
            if archetype.is_empty()
                || !(archetype.has::<Transform>() || archetype.has::<LocalMatrix>())
            {
                continue;
            }
            let k = st.archetypes.len() as u32;
            st.archetypes.push(index);
            st.lens.push(archetype.len());
            for (row, &id) in archetype.ids().iter().enumerate() {
                // Ids are unique among live entities, so the id alone identifies the node.
                if let Some(&q) = self.slot_of.get(id as usize) {
                    if q != NO_SLOT {
                        location[q as usize] = (k, row as u32);
                    }
                }
            }
        }

        // Blocks of whole trees, each small enough for its matrices to stay in L1 while its
        // locals are gathered and composed.
        self.blocks.clear();
        let mut start = 0;
        for (t, &end) in tree_ends.iter().enumerate() {
            if end - start >= BLOCK_NODES || t + 1 == tree_ends.len() {
                self.blocks.push(start..end);
                start = end;
            }
        }

        // Within each block, an order that keeps parents before children and, among the
        // nodes whose parent is placed, prefers the next row of the archetype just used:
        // nodes spawned tree after tree then form a few long runs of consecutive rows, one
        // per archetype, that a frame reads and writes as contiguous slices.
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
            for &q in &dfs[block.clone()] {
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
                let watched = child_start[q + 1] > child_start[q];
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
                for &c in &child_list[child_start[q] as usize..child_start[q + 1] as usize] {
                    ready.insert(location[c as usize], c);
                }
            }
            debug_assert_eq!(self.entities.len() - base, block.len());
            st.block_runs.push(first_run..st.runs.len() as u32);
        }

        // Chunks of whole blocks, enough of them for rayon to balance, big enough to amortise
        // the scheduling.
        self.chunk_blocks.clear();
        let threads = rayon::current_num_threads().max(1);
        let target = (self.entities.len() / (threads * 8))
            .max(self.min_chunk_nodes.unwrap_or(DEFAULT_MIN_CHUNK_NODES));
        let (mut first_block, mut start) = (0, 0);
        for (b, block) in self.blocks.iter().enumerate() {
            if block.end - start >= target || b + 1 == self.blocks.len() {
                self.chunk_blocks.push(first_block..b + 1);
                (first_block, start) = (b + 1, block.end);
            }
        }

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

        // Whether every chunk's rows are disjoint from and after the previous chunk's in every
        // archetype (true when trees were spawned one after another, as a glTF scene is),
        // which the parallel fused pass needs to hand each chunk its own pieces of the
        // `GlobalTransform` columns.
        let kinds = st.archetypes.len();
        st.rows.clear();
        // Start at u32::MAX, end at 0: no row seen yet.
        #[allow(clippy::reversed_empty_ranges)]
        let mut rows = vec![u32::MAX..0; self.chunk_blocks.len() * kinds];
        for (c, blocks) in self.chunk_blocks.iter().enumerate() {
            let runs = st.block_runs[blocks.start].start..st.block_runs[blocks.end - 1].end;
            for run in &st.runs[runs.start as usize..runs.end as usize] {
                let r = &mut rows[c * kinds + run.archetype as usize];
                r.start = r.start.min(run.row);
                r.end = r.end.max(run.row + run.len);
            }
        }
        for k in 0..kinds {
            let mut end = 0;
            for c in 0..self.chunk_blocks.len() {
                let r = &mut rows[c * kinds + k];
                if r.start == u32::MAX {
                    // This chunk has no node in archetype k: an empty piece.
                    *r = end..end;
                } else if r.start < end {
                    return; // interleaved: leave `rows` empty
                } else {
                    end = r.end;
                }
            }
        }
        st.rows = rows;
    }

    /// After a rebuild: forgets reported orphans that are no longer orphans and queues the
    /// new ones for `take_orphans`.
    fn note_orphans(&mut self) {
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

    /// The fused pass, straight on the archetype columns, one block of trees at a time (see
    /// [`Frame::block`]). With `parallel`, chunks of blocks run on rayon, each owning the
    /// `GlobalTransform` rows of its own trees.
    fn fused(&mut self, world: &mut World, parallel: bool) -> Pass {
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

    /// Whether the entities left out as cyclic still have the same `Parent` (a fix must be
    /// noticed).
    fn cyclic_unchanged(&self, world: &mut World) -> bool {
        let view = world.view_mut::<(Option<&Transform>, Option<&LocalMatrix>, Option<&Parent>)>();
        self.cyclic.iter().all(|&(e, p)| {
            matches!(view.get(e), Some((t, m, parent))
                if (t.is_some() || m.is_some()) && parent.map(|x| x.0) == p)
        })
    }

    /// Gathers locals and computes globals, blocks in parallel, into `self.globals` only.
    fn compute(&mut self, world: &mut World) -> Pass {
        if !self.cyclic_unchanged(world) {
            return Pass::Stale;
        }
        let view = world.view_mut::<(Option<&Transform>, Option<&LocalMatrix>, Option<&Parent>)>();
        let stale = AtomicBool::new(false);
        self.globals
            .resize(self.entities.len(), Affine3x4::IDENTITY);

        let mut parts = Vec::with_capacity(self.blocks.len());
        let mut rest = &mut self.globals[..];
        for range in &self.blocks {
            let (head, tail) = rest.split_at_mut(range.len());
            parts.push((range.clone(), head));
            rest = tail;
        }
        let (entities, parent_bits_of, parents) =
            (&self.entities, &self.parent_bits, &self.parents);
        parts.into_par_iter().for_each(|(range, globals)| {
            let entities = &entities[range.clone()];
            let expected = &parent_bits_of[range.clone()];
            let mut ok = true;
            propagate_with(&parents[range], globals, |i| {
                match view.get(entities[i]) {
                    Some((t, m, p)) if parent_bits(p.map(|p| p.0)) == expected[i] => match (m, t) {
                        // A glTF `matrix` wins over TRS and is used exactly.
                        (Some(m), _) => m.local_matrix(),
                        (None, Some(t)) => t.local_matrix(),
                        (None, None) => {
                            ok = false;
                            Affine3x4::IDENTITY
                        }
                    },
                    _ => {
                        ok = false;
                        Affine3x4::IDENTITY
                    }
                }
            });
            if !ok {
                stale.store(true, Ordering::Relaxed);
            }
        });
        if stale.load(Ordering::Relaxed) {
            Pass::Stale
        } else {
            Pass::Done
        }
    }

    /// Copies the computed globals into `GlobalTransform`, in archetype order, in parallel.
    fn write_back(&mut self, world: &mut World) {
        let (slot_of, entities, globals) = (&self.slot_of, &self.entities, &self.globals);
        // Collected first: a Vec splits evenly across threads without par_bridge's lock.
        let batches: Vec<_> = world
            .query_mut::<(Entity, &mut GlobalTransform)>()
            .into_iter_batched(WRITE_BATCH)
            .collect();
        batches.into_par_iter().for_each(|batch| {
            for (e, g) in batch {
                if let Some(&s) = slot_of.get(e.id() as usize) {
                    if s != NO_SLOT && entities[s as usize] == e {
                        g.0 = globals[s as usize];
                    }
                }
            }
        });
    }
}

/// Counts the nodes (a sum over archetypes, not entities) and says whether some lack a
/// `GlobalTransform`.
fn scan(world: &World) -> (usize, bool) {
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
fn insert_missing_globals(world: &mut World) {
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

/// Runs `run` once on every task, tasks in parallel; `false` when some run returned `false`
/// (most tasks not taken yet are then skipped).
///
/// As many participants as the current pool has threads (the global pool's, from outside
/// one): the calling thread, and one helper job for each of the others. Each owns a
/// contiguous share of the tasks and takes them from its front; one that runs out takes the
/// others' from their back. So the caller keeps the first share frame after frame (with two
/// threads, the other worker the second: the rows a parallel system before it, split the same
/// way, left in its cache), while a worker that wakes late (tens of microseconds on a virtual
/// machine) only does less. Once no task is left to take, the caller waits for the helpers'
/// last tasks spinning (and running helper jobs of its own still queued), for at most twice
/// its own mean task time, rather than entering rayon's wait at once, which soon sleeps and
/// then has to be woken (as long again on such a machine). After that, like any rayon scope,
/// it waits until every helper job has run.
fn run_chunks<T: Send>(
    tasks: impl IntoIterator<Item = T>,
    run: impl Fn(usize, T) -> bool + Sync,
) -> bool {
    let slots: Vec<Mutex<Option<T>>> = tasks.into_iter().map(|t| Mutex::new(Some(t))).collect();
    let count = slots.len();
    let threads = rayon::current_num_threads().clamp(1, count.max(1));
    let shares: Vec<Share> = (0..threads)
        .map(|p| Share::new(p * count / threads..(p + 1) * count / threads))
        .collect();
    let left = AtomicUsize::new(count);
    let ok = AtomicBool::new(true);
    // Participant `p`'s loop; returns how many tasks it ran.
    let work = |p: usize| {
        let mut ran = 0u32;
        while ok.load(Ordering::Relaxed) {
            let next = shares[p]
                .take_front()
                .or_else(|| (1..threads).find_map(|d| shares[(p + d) % threads].take_back()));
            let Some(c) = next else { break };
            // Each index is handed out once, so the lock is never contended.
            let task = slots[c]
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take();
            if let Some(task) = task {
                if !run(c, task) {
                    ok.store(false, Ordering::Relaxed);
                }
                ran += 1;
            }
            left.fetch_sub(1, Ordering::Release);
        }
        ran
    };
    rayon::in_place_scope(|scope| {
        let work = &work;
        // Participants 1.. start as a tree: the caller pays for waking about log2(threads)
        // sleeping workers, not one per worker.
        spawn_others(scope, work, 0..threads);
        let start = Instant::now();
        let ran = work(0);
        let deadline = Instant::now() + start.elapsed() * 2 / ran.max(1);
        while left.load(Ordering::Acquire) > 0
            && ok.load(Ordering::Relaxed)
            && Instant::now() < deadline
        {
            // Local jobs only: a job stolen from elsewhere could take any time.
            if rayon::yield_local() != Some(rayon::Yield::Executed) {
                std::hint::spin_loop();
            }
        }
    });
    ok.load(Ordering::Relaxed)
}

/// Starts participants `ids.start + 1..ids.end` of [`run_chunks`]: hands the upper half of
/// them to a new job, which starts its own half the same way and then works as the first of
/// it, then the upper half of the rest, and so on. Each `spawn` may wake a sleeping worker
/// (tens of microseconds on a virtual machine), so the wake-ups spread as a tree, the way
/// rayon's own splitting spreads them.
fn spawn_others<'scope, W: Fn(usize) -> u32 + Sync>(
    scope: &rayon::Scope<'scope>,
    work: &'scope W,
    mut ids: Range<usize>,
) {
    while ids.len() > 1 {
        let upper = ids.start + ids.len() / 2..ids.end;
        ids.end = upper.start;
        scope.spawn(move |scope| {
            let first = upper.start;
            spawn_others(scope, work, upper);
            work(first);
        });
    }
}

/// One participant's share of [`run_chunks`]'s tasks: the indices `front..back` not handed
/// out yet, both packed in one atomic so that the owner (from the front) and the others
/// (from the back) never hand out the same index. 32 bits each: there are fewer chunks than
/// nodes, and `hecs` entity ids are 32-bit.
struct Share(AtomicU64);

impl Share {
    fn new(tasks: Range<usize>) -> Self {
        debug_assert!(tasks.end <= u32::MAX as usize);
        Share(AtomicU64::new(
            tasks.start as u64 | (tasks.end as u64) << 32,
        ))
    }

    /// Hands out the first index left, if any.
    fn take_front(&self) -> Option<usize> {
        self.take(|front, back| (front < back).then(|| (front + 1, back, front)))
    }

    /// Hands out the last index left, if any.
    fn take_back(&self) -> Option<usize> {
        // Lazily: `back - 1` must not be computed for an empty share ending at 0.
        self.take(|front, back| (front < back).then(|| (front, back - 1, back - 1)))
    }

    /// Applies `step` (front, back → new front, new back, index handed out) atomically.
    fn take(&self, step: impl Fn(u64, u64) -> Option<(u64, u64, u64)>) -> Option<usize> {
        let mut taken = 0;
        self.0
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |bits| {
                let (front, back, index) = step(bits & 0xffff_ffff, bits >> 32)?;
                taken = index;
                Some(front | back << 32)
            })
            .ok()
            .map(|_| taken as usize)
    }
}

/// Runs [`Frame::block`] over `blocks` in order; `false` as soon as one finds the cache stale.
/// With AVX2 arithmetic where the CPU has it (same bits either way, see [`crate::simd`]).
fn run_blocks(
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
struct Frame<'a, 'w> {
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
    fn block<M: Math>(
        &self,
        math: M,
        b: usize,
        outputs: &mut [&mut [GlobalTransform]],
        first: &[Range<u32>],
        buffer: &mut [Affine3x4],
    ) -> bool {
        // Padding for the lanes of a last, partial group of four.
        const PAD: Transform = Transform::IDENTITY;
        let nodes = self.blocks[b].clone();
        let entities = &self.entities[nodes.clone()];
        let expected = &self.parent_bits[nodes.clone()];
        let parents = &self.parents[nodes.clone()];
        let Some(buffer) = buffer.get_mut(..nodes.len()) else {
            return false;
        };
        let range = &self.block_runs[b];
        let runs = &self.runs[range.start as usize..range.end as usize];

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

        let mut start = 0;
        for run in runs {
            let (rows, here) = run.ranges(start);
            start = here.end;
            let k = run.archetype as usize;
            let (Some(out), Some(first)) = (outputs.get_mut(k), first.get(k)) else {
                return false;
            };
            let first = first.start as usize;
            let Some(out) =
                out.get_mut(rows.start.wrapping_sub(first)..rows.end.wrapping_sub(first))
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
}

/// Composes one run, parents before children: node `start + j` of `buffer` becomes
/// `buffer[parents[j]] · buffer[start + j]` (or stays, for a root, when `ROOTS`), also written
/// to `out[j]`. Parents come before their children in the same block (by construction).
///
/// Indexed over slices cut to the run, so that the compiler drops the bounds tests of
/// `buffer[i]`, `parents[j]` and `out[j]` (zipped iterators kept a test of `i` and spilled a
/// pointer: 5 instructions a node of ~85, callgrind).
#[inline(always)]
fn compose_run<M: Math, const ROOTS: bool>(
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
    fn ranges(&self, start: usize) -> (Range<usize>, Range<usize>) {
        let (row, len) = (self.row as usize, self.len as usize);
        (row..row + len, start..start + len)
    }
}

/// `Entity::to_bits` of a `Parent` (never 0), halves swapped, or 0 for none. Swapped: hecs
/// stores an `Entity` as its id then its generation, which read as one little-endian `u64` is
/// `to_bits` with its halves swapped, so comparing a column of parents with these is plain
/// 256-bit loads and XORs; with `to_bits` itself the compiler splits and rebuilds every value.
/// (Only the speed depends on hecs's layout; the comparison is exact either way.)
#[inline(always)]
fn parent_bits(parent: Option<Entity>) -> u64 {
    parent.map_or(0, |p| p.to_bits().get().rotate_left(32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::local_to_global;
    use crate::simd::PORTABLE_ONLY;
    use glam::{Mat4, Quat, Vec3};

    /// A matrix's bits, NaN never expected (the inputs are finite).
    fn bits(g: &Affine3x4) -> [u32; 12] {
        g.to_rows_array().map(f32::to_bits)
    }

    /// The fused pass and the slice job give the same bits with the portable arithmetic as
    /// with AVX2 (where the CPU has it; elsewhere both runs are portable): trees of many
    /// sizes (so every group of eight, four and the rest of `T·R·S`), a glTF `matrix` here
    /// and there, negative scales and signed zeros.
    #[test]
    fn portable_and_avx2_passes_give_the_same_bits() {
        let mut state = 0x2545_f491u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let mut world = World::new();
        let (mut nodes, mut parents, mut locals) = (Vec::new(), Vec::new(), Vec::new());
        for tree in 0..40 {
            let start = nodes.len();
            for i in 0..(tree % 13) + 1 {
                let t = Transform {
                    translation: Vec3::new(next(), next(), -0.0),
                    rotation: Quat::from_xyzw(next(), next(), next(), next() + 1.5).normalize(),
                    scale: Vec3::new(next() + 1.5, if i % 3 == 0 { -1.0 } else { 0.5 }, 1.0),
                };
                let parent = (i > 0).then(|| start + (i - 1) / 2);
                let e = match (parent, i % 5 == 4) {
                    (None, _) => world.spawn((t,)),
                    (Some(p), false) => world.spawn((t, Parent(nodes[p]))),
                    (Some(p), true) => {
                        world.spawn((t, LocalMatrix(t.compute_matrix()), Parent(nodes[p])))
                    }
                };
                nodes.push(e);
                parents.push(parent.map_or(NO_PARENT, |p| p as u32));
                locals.push(t);
            }
        }
        let mut runs = Vec::new();
        let mut jobs = Vec::new();
        for portable in [false, true] {
            PORTABLE_ONLY.with(|p| p.set(portable));
            for g in world.query_mut::<&mut GlobalTransform>() {
                g.0 = Affine3x4::NAN;
            }
            TransformPropagation::new()
                .run_single_threaded(&mut world)
                .unwrap();
            runs.push(
                nodes
                    .iter()
                    .map(|&e| bits(&world.get::<&GlobalTransform>(e).unwrap().0))
                    .collect::<Vec<_>>(),
            );
            let mut globals = vec![Affine3x4::NAN; locals.len()];
            local_to_global(&parents, &locals, &mut globals).unwrap();
            jobs.push(globals.iter().map(bits).collect::<Vec<_>>());
        }
        PORTABLE_ONLY.with(|p| p.set(false));
        assert_eq!(runs[0], runs[1]);
        assert_eq!(jobs[0], jobs[1]);
        // And the values are the products (the straightforward `Mat4` chain).
        let mut want = vec![Mat4::IDENTITY; nodes.len()];
        for i in 0..nodes.len() {
            let local = locals[i].compute_matrix();
            want[i] = match parents[i] {
                NO_PARENT => local,
                p => want[p as usize] * local,
            };
            let got = world.get::<&GlobalTransform>(nodes[i]).unwrap().0;
            assert!(got.to_mat4().abs_diff_eq(want[i], 1e-5), "node {i}");
        }
    }

    /// `run_chunks` runs every task exactly once and reports a `false`, from inside pools of
    /// one to four threads (also two calls at once, nested in rayon tasks) and from a thread
    /// outside any pool (the caller then takes the place
    /// of one of the global pool's workers).
    #[test]
    fn run_chunks_runs_every_task_once() {
        use std::sync::atomic::AtomicU32;
        let check = || {
            for count in [0, 1, 2, 7, 64] {
                let runs: Vec<AtomicU32> = (0..count).map(|_| AtomicU32::new(0)).collect();
                let ok = run_chunks(0..count, |c, task| {
                    assert_eq!(c, task);
                    runs[task].fetch_add(1, Ordering::Relaxed);
                    true
                });
                assert!(ok);
                assert!(
                    runs.iter().all(|r| r.load(Ordering::Relaxed) == 1),
                    "{count}"
                );
                // One task fails: the result says so and no task runs twice.
                let again: Vec<AtomicU32> = (0..count).map(|_| AtomicU32::new(0)).collect();
                let ok = run_chunks(0..count, |c, _| {
                    again[c].fetch_add(1, Ordering::Relaxed);
                    c != count / 2
                });
                assert_eq!(ok, count == 0);
                assert!(again.iter().all(|r| r.load(Ordering::Relaxed) <= 1));
                if count > 0 {
                    assert_eq!(again[count / 2].load(Ordering::Relaxed), 1);
                }
            }
        };
        check();
        for threads in 1..=4 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(check);
            // Nested: two calls at once, from inside rayon tasks.
            pool.install(|| rayon::join(check, check));
        }
    }

    /// A share hands out each of its indices once, from the front to its owner and from the
    /// back to the others, until the two meet.
    #[test]
    fn share_hands_out_each_index_once() {
        let share = Share::new(3..9);
        let mut got = vec![
            share.take_front(),
            share.take_back(),
            share.take_back(),
            share.take_front(),
        ];
        got.extend(std::iter::from_fn(|| share.take_front()).map(Some));
        assert_eq!(got, [3, 8, 7, 4, 5, 6].map(Some));
        assert_eq!((share.take_front(), share.take_back()), (None, None));
        let empty = Share::new(5..5);
        assert_eq!((empty.take_front(), empty.take_back()), (None, None));
        // Regression: an empty share at 0 once computed `0 - 1` (a panic with overflow
        // checks), seen as a rare failure of `run_chunks_runs_every_task_once`.
        let first = Share::new(0..1);
        assert_eq!(first.take_back(), Some(0));
        assert_eq!((first.take_back(), first.take_front()), (None, None));
        let none = Share::new(0..0);
        assert_eq!((none.take_back(), none.take_front()), (None, None));
    }

    /// `spawn_others` starts every participant but the first exactly once, for any count.
    #[test]
    fn spawn_others_starts_each_participant_once() {
        use std::sync::atomic::AtomicU32;
        for threads in 0..20 {
            let started: Vec<AtomicU32> = (0..threads).map(|_| AtomicU32::new(0)).collect();
            let work = |p: usize| started[p].fetch_add(1, Ordering::Relaxed);
            rayon::in_place_scope(|scope| spawn_others(scope, &work, 0..threads));
            let counts: Vec<u32> = started.iter().map(|s| s.load(Ordering::Relaxed)).collect();
            let want: Vec<u32> = (0..threads).map(|p| u32::from(p > 0)).collect();
            assert_eq!(counts, want, "{threads}");
        }
    }
}
