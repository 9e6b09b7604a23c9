//! The ECS layer: [`TransformPropagation`], a cached parent-before-child order over a
//! `hecs::World`, fed to the slice kernel of [`crate::job`].
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | [`TransformPropagation`], its settings and the pass it picks each frame |
//! | `rebuild.rs` | building the cached order: blocks of whole trees, runs of rows, chunks |
//! | `frame.rs` | the fused pass over the archetype columns, block by block |
//! | `buffered.rs` | the pass for chunks whose rows interleave: compute, then write back |
//! | `chunks.rs` | running the chunks on the rayon pool |

mod buffered;
mod chunks;
mod frame;
mod rebuild;
#[cfg(test)]
mod tests;

use rebuild::{insert_missing_globals, scan};

use std::ops::Range;

use hecs::{Entity, World};
use sinew_scene::{Affine3x4, LocalMatrix, Parent, Transform};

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
/// [`GlobalTransform`]: sinew_scene::GlobalTransform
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

    /// Propagates: writes every node's [`GlobalTransform`](sinew_scene::GlobalTransform), on the current rayon pool.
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
