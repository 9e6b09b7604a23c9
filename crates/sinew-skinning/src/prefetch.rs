//! Software prefetch of the small per-instance buffers the system reads and writes before
//! each node's vertex loop: the joint entities of its [`SkinBinding`](sinew_scene::SkinBinding)
//! and its joint matrices. Each is an allocation of its own, so the hardware prefetcher,
//! which follows streams, does not see them coming: in a crowd frame (the caches flushed by
//! the last frame's outputs) the first read of a node's joint list and the stores of its
//! matrices missed every time, and one miss after another (BENCHMARKS.md, "The crowd
//! frames").

/// Asks for every cache line of `items` (at most [`MAX_LINES`]) to be brought into the
/// caches: `prefetcht0` on x86-64, through `pulp`'s safe wrapper (a hint, which never reads
/// or writes memory), nothing elsewhere.
#[inline(always)]
pub(crate) fn prefetch<T>(items: &[T]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(sse) = pulp::core_arch::x86::Sse::try_new() {
        let start = items.as_ptr().cast::<i8>();
        let lines = std::mem::size_of_val(items).div_ceil(LINE).min(MAX_LINES);
        for line in 0..lines {
            sse._mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>(
                start.wrapping_add(line * LINE),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = items;
}

/// The cache line, in bytes.
const LINE: usize = 64;

/// The most lines asked for per buffer: the joint matrices of a 64-joint skin.
const MAX_LINES: usize = 64;
