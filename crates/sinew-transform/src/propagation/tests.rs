use std::sync::atomic::Ordering;

use sinew_scene::GlobalTransform;

use super::chunks::{run_chunks, spawn_others, Share};
use super::*;
use crate::job::local_to_global;
use crate::job::NO_PARENT;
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
