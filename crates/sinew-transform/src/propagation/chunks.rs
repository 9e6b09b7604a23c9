//! Running the chunks on the rayon pool: one share per participant, taken from the front by
//! its owner and from the back by the others.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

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
pub(super) fn run_chunks<T: Send>(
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
pub(super) fn spawn_others<'scope, W: Fn(usize) -> u32 + Sync>(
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
pub(super) struct Share(AtomicU64);

impl Share {
    pub(super) fn new(tasks: Range<usize>) -> Self {
        debug_assert!(tasks.end <= u32::MAX as usize);
        Share(AtomicU64::new(
            tasks.start as u64 | (tasks.end as u64) << 32,
        ))
    }

    /// Hands out the first index left, if any.
    pub(super) fn take_front(&self) -> Option<usize> {
        self.take(|front, back| (front < back).then(|| (front + 1, back, front)))
    }

    /// Hands out the last index left, if any.
    pub(super) fn take_back(&self) -> Option<usize> {
        // Lazily: `back - 1` must not be computed for an empty share ending at 0.
        self.take(|front, back| (front < back).then(|| (front, back - 1, back - 1)))
    }

    /// Applies `step` (front, back → new front, new back, index handed out) atomically.
    pub(super) fn take(&self, step: impl Fn(u64, u64) -> Option<(u64, u64, u64)>) -> Option<usize> {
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
