//! A plain loop over the `animate` system, for measuring CPU time and instructions on a busy
//! machine (criterion reports wall time):
//! `perf stat -e instructions:u,task-clock target/release/examples/fox_animate`.
//!
//! It prints the wall-clock and the process CPU time per frame; on a shared machine the CPU
//! time leaves out the time other work held the CPU.
//!
//! Spawns INSTANCES (default 1,000) Fox instances, each playing `Run` (Repeat) at its own
//! phase, and runs FRAMES (default 600) frames of `animate` at dt = 1/60 s on one thread.
//! With MASK=1 `Run` carries a mask (weight 1 everywhere but the head's subtree, which keeps
//! the rest pose), with EVENTS=1 the players record events (two markers on `Run`, drained
//! every frame), with ROOT=1 they extract root motion. With COMPARE=1 it runs a plain crowd
//! and one with those features in one process, alternating blocks of frames, and prints
//! both CPU times and their paired ratio (steadier on a shared machine than separate runs).
//! Needs SINEW_ASSETS (or ../shared/assets).

use std::path::PathBuf;
use std::time::Instant;

use hecs::World;
use sinew_animation::{animate, AnimationPlayer, LoopMode, Mask, RootMotionSettings};
use sinew_gltf::GltfAsset;

fn main() {
    let root = std::env::var_os("SINEW_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets")
        });
    let mut asset =
        GltfAsset::from_path(root.join("khronos/Fox/glTF-Binary/Fox.glb")).expect("Fox.glb");
    let number = |name: &str, default: usize| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (instances, frames) = (number("INSTANCES", 1000), number("FRAMES", 600));
    let (mask, events, root_motion) = (number("MASK", 0), number("EVENTS", 0), number("ROOT", 0));
    if events == 1 {
        asset.add_marker("Run", 0.2, "step_left").expect("Run");
        asset.add_marker("Run", 0.5, "step_right").expect("Run");
    }
    let features = Features {
        mask: (mask == 1).then(|| Mask::subtree(&asset, "b_Neck_04").expect("neck").invert()),
        events: events == 1,
        root_motion: (root_motion == 1).then(|| RootMotionSettings::new(&asset).expect("root")),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    if number("COMPARE", 0) == 1 {
        compare(&asset, instances, frames, &features, &pool);
        return;
    }
    let mut world = crowd(&asset, instances, &features);
    pool.install(|| animate(&mut world, 1.0 / 60.0)); // bind
    let (start, cpu) = (Instant::now(), process_cpu_time());
    let mut reported = 0usize;
    for _ in 0..frames {
        reported += frame(&mut world, &features, &pool);
    }
    if features.events {
        println!("{reported} events");
    }
    let per_frame = start.elapsed().as_secs_f64() / frames as f64;
    let cpu_per_frame = (process_cpu_time() - cpu) / frames as f64;
    println!(
        "{instances} instances, {frames} frames: {:.1} µs per frame (wall), {:.1} µs CPU",
        per_frame * 1e6,
        cpu_per_frame * 1e6
    );
}

/// What the players of a crowd use.
#[derive(Default)]
struct Features {
    mask: Option<Mask>,
    events: bool,
    root_motion: Option<RootMotionSettings>,
}

/// `instances` Foxes playing `Run` (Repeat), each at its own phase, with `features` on.
fn crowd(asset: &GltfAsset, instances: usize, features: &Features) -> World {
    let mut world = World::new();
    for i in 0..instances {
        let instance = asset.spawn(&mut world).expect("spawn");
        let mut player = AnimationPlayer::new(&instance).expect("player");
        let run = player.clip_index("Run").expect("Run");
        let clip = player.play(run).expect("play");
        clip.set_loop_mode(LoopMode::Repeat);
        let d = clip.sample_time().max(0.0) + 1.0;
        clip.seek((i as f32 * 0.618_034).fract() * d);
        if let Some(mask) = &features.mask {
            clip.set_mask(mask.clone());
        }
        player.record_events(features.events);
        if let Some(settings) = &features.root_motion {
            player
                .set_root_motion(Some(settings.clone()))
                .expect("root motion");
        }
        world.spawn((player,));
    }
    world
}

/// One frame of `animate` on `pool`, the events drained where recorded; returns how many.
fn frame(world: &mut World, features: &Features, pool: &rayon::ThreadPool) -> usize {
    pool.install(|| animate(world, 1.0 / 60.0));
    let mut reported = 0;
    if features.events {
        for player in world.query_mut::<&mut AnimationPlayer>() {
            reported += player.drain_events().len();
        }
    }
    reported
}

/// COMPARE=1: a plain crowd and one with `features`, in one process, alternating blocks of
/// 10 timed frames (which goes first alternates too, and each block starts with a frame
/// untimed, the other crowd having just left the caches), so that both see the same machine;
/// prints the median CPU time per frame of each and the median of the blocks' paired ratios.
fn compare(
    asset: &GltfAsset,
    instances: usize,
    frames: usize,
    features: &Features,
    pool: &rayon::ThreadPool,
) {
    const BLOCK: usize = 10;
    let plain = Features::default();
    let mut worlds = [
        (crowd(asset, instances, &plain), &plain, Vec::new()),
        (crowd(asset, instances, features), features, Vec::new()),
    ];
    for (world, features, _) in &mut worlds {
        frame(world, features, pool); // bind
    }
    for block in 0..frames.div_ceil(BLOCK) {
        for k in [block % 2, 1 - block % 2] {
            let (world, features, times) = &mut worlds[k];
            // One frame untimed: the other crowd's block has just left the caches.
            frame(world, features, pool);
            let cpu = process_cpu_time();
            for _ in 0..BLOCK {
                frame(world, features, pool);
            }
            times.push((process_cpu_time() - cpu) / BLOCK as f64);
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (a, b) = (&worlds[0].2, &worlds[1].2);
    let ratios: Vec<f64> = a.iter().zip(b).map(|(a, b)| b / a).collect();
    if std::env::var_os("VERBOSE").is_some() {
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            eprintln!("{i} {:.1} {:.1} {:.3}", x * 1e6, y * 1e6, y / x);
        }
    }
    println!(
        "{instances} instances, {} blocks of {BLOCK} frames: plain {:.1} µs CPU per frame, \
         with the features {:.1} µs (medians); paired ratio {:.3} (median)",
        a.len(),
        median(a) * 1e6,
        median(b) * 1e6,
        median(&ratios)
    );
}

/// The CPU time of the process's threads so far, seconds: the frames' work without the time
/// the process waited for the CPU (the frame loop runs on the pool's one thread; the main
/// thread sleeps meanwhile). Read from Linux's `/proc/self/task/*/schedstat` (nanoseconds on
/// the CPU, the first field), which works under valgrind too; 0 where there is none.
fn process_cpu_time() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    let nanoseconds: u64 = tasks
        .flatten()
        .filter_map(|task| std::fs::read_to_string(task.path().join("schedstat")).ok())
        .filter_map(|stat| stat.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    nanoseconds as f64 * 1e-9
}
