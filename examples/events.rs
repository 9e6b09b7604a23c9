//! Playback events: markers (footsteps added in code, or read from
//! `animations[i].extras.markers`), loops, a crossfade and the end of a clip.
//!
//! ```sh
//! cargo run --release --example events               # the demo character's "Walk", then "Wave"
//! cargo run --release --example events -- Fox.glb    # the Fox's "Walk", then "Survey"
//! ```

use sinew::animation::AnimationEvent;
use sinew::hecs::World;
use sinew::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1);
    let (mut asset, walk, then) = match &path {
        Some(path) => (GltfAsset::from_path(path)?, "Walk", "Survey"),
        None => (GltfAsset::demo(), "Walk", "Wave"),
    };
    // Footsteps at a quarter and three quarters of the walk cycle.
    let cycle = asset
        .animations
        .iter()
        .find(|c| c.name.as_deref() == Some(walk))
        .ok_or("no Walk clip")?
        .duration;
    asset.add_marker(walk, 0.25 * cycle, "step_left")?;
    asset.add_marker(walk, 0.75 * cycle, "step_right")?;

    let mut world = World::new();
    let instance = asset.spawn(&mut world)?;
    let mut player = AnimationPlayer::new(&instance)?;
    player.record_events(true);
    player.play_named(walk)?.set_loop_mode(LoopMode::Repeat);
    let character = world.spawn((player,));
    let names = world.get::<&AnimationPlayer>(character)?.clip_names();

    let dt = 1.0 / 30.0;
    for frame in 1..=150 {
        if frame == 75 {
            // Into a clip that plays once; the crossfade keeps Repeat unless told otherwise.
            let mut player = world.get::<&mut AnimationPlayer>(character)?;
            player
                .crossfade_named(then, 0.5)?
                .set_loop_mode(LoopMode::Once);
            println!("frame {frame}: crossfade to {then:?} over 0.5 s");
        }
        animate(&mut world, dt);
        // Read every few frames: events wait in the player until drained.
        if frame % 5 != 0 {
            continue;
        }
        let events = world.get::<&mut AnimationPlayer>(character)?.drain_events();
        for event in events {
            let clip = |i: usize| names[i].as_str();
            let what = match event {
                AnimationEvent::Started { clip: c } => format!("{:?} started", clip(c)),
                AnimationEvent::Finished { clip: c } => format!("{:?} finished", clip(c)),
                AnimationEvent::Looped { clip: c, count } => {
                    format!("{:?} looped ({count} times so far)", clip(c))
                }
                AnimationEvent::CrossfadeCompleted { clip: c } => {
                    format!("crossfade to {:?} completed", clip(c))
                }
                AnimationEvent::Marker {
                    clip: c,
                    name,
                    time,
                    ..
                } => format!("{:?}: marker {name:?} at {time:.2} s", clip(c)),
            };
            println!(
                "by frame {frame:3} (t = {:.2} s): {what}",
                frame as f32 * dt
            );
        }
    }
    Ok(())
}
