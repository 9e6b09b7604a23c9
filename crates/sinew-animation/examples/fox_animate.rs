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
//! the rest pose), with EVENTS=1 the players record events (two markers on `Run`, collected
//! every frame with `collect_events`), with ROOT=1 they extract root motion. Needs SINEW_ASSETS (or
//! ../shared/assets).

use std::path::PathBuf;
use std::time::Instant;

use hecs::World;
use sinew_animation::{
    animate, collect_events, AnimationPlayer, LoopMode, Mask, RootMotionSettings,
};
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
    let head = Mask::subtree(&asset, "b_Neck_04").expect("neck").invert();
    let settings = RootMotionSettings::new(&asset).expect("root");
    let mut world = World::new();
    for i in 0..instances {
        let instance = asset.spawn(&mut world).expect("spawn");
        let mut player = AnimationPlayer::new(&instance).expect("player");
        let run = player.clip_index("Run").expect("Run");
        let clip = player.play(run).expect("play");
        clip.set_loop_mode(LoopMode::Repeat);
        let d = clip.sample_time().max(0.0) + 1.0;
        clip.seek((i as f32 * 0.618_034).fract() * d);
        if mask == 1 {
            clip.set_mask(head.clone());
        }
        player.record_events(events == 1);
        if root_motion == 1 {
            player
                .set_root_motion(Some(settings.clone()))
                .expect("root motion");
        }
        world.spawn((player,));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| animate(&mut world, 1.0 / 60.0)); // bind
    let (start, cpu) = (Instant::now(), process_cpu_time());
    let mut reported = 0usize;
    // Read as an engine reads them: one list for the frame, emptied and refilled, so that
    // neither it nor the players' queues allocate per frame.
    let mut frame_events = Vec::new();
    for _ in 0..frames {
        pool.install(|| animate(&mut world, 1.0 / 60.0));
        if events == 1 {
            collect_events(&mut world, &mut frame_events);
            reported += frame_events.len();
            frame_events.clear();
        }
    }
    if events == 1 {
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
