//! A plain loop over the `animate` system, for measuring CPU time and instructions on a busy
//! machine (criterion reports wall time):
//! `perf stat -e instructions:u,task-clock target/release/examples/fox_animate`.
//!
//! Spawns INSTANCES (default 1,000) Fox instances, each playing `Run` (Repeat) at its own
//! phase, and runs FRAMES (default 600) frames of `animate` at dt = 1/60 s on one thread.
//! Needs SINEW_ASSETS (or ../shared/assets).

use std::path::PathBuf;
use std::time::Instant;

use hecs::World;
use sinew_animation::{animate, AnimationPlayer, LoopMode};
use sinew_gltf::GltfAsset;

fn main() {
    let root = std::env::var_os("SINEW_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets")
        });
    let asset =
        GltfAsset::from_path(root.join("khronos/Fox/glTF-Binary/Fox.glb")).expect("Fox.glb");
    let number = |name: &str, default: usize| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (instances, frames) = (number("INSTANCES", 1000), number("FRAMES", 600));
    let mut world = World::new();
    for i in 0..instances {
        let instance = asset.spawn(&mut world).expect("spawn");
        let mut player = AnimationPlayer::new(&instance).expect("player");
        let run = player.clip_index("Run").expect("Run");
        let clip = player.play(run).expect("play");
        clip.set_loop_mode(LoopMode::Repeat);
        let d = clip.sample_time().max(0.0) + 1.0;
        clip.seek((i as f32 * 0.618_034).fract() * d);
        world.spawn((player,));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| animate(&mut world, 1.0 / 60.0)); // bind
    let start = Instant::now();
    for _ in 0..frames {
        pool.install(|| animate(&mut world, 1.0 / 60.0));
    }
    let per_frame = start.elapsed().as_secs_f64() / frames as f64;
    println!(
        "{instances} instances, {frames} frames: {:.1} µs per frame (wall)",
        per_frame * 1e6
    );
}
