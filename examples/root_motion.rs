//! Root motion: the character runs in place and the game moves its entity by the animation's
//! own movement.
//!
//! ```sh
//! cargo run --release --example root_motion                 # the demo character's "Walk"
//! cargo run --release --example root_motion -- Fox.glb Run  # a file and a clip
//! ```
//!
//! The instance is spawned with a root transform (an anchor entity above the glTF roots, which
//! no clip touches); each frame the extracted [`RootMotion`] moves the anchor, turned by the
//! anchor's heading, while the hips stay where the rest pose has them within the instance.

use sinew::animation::{RootMotion, RootMotionSettings};
use sinew::glam::Vec3;
use sinew::hecs::World;
use sinew::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let asset = match args.next() {
        Some(path) => GltfAsset::from_path(path)?,
        None => GltfAsset::demo(),
    };
    let clip = args.next().unwrap_or_else(|| "Walk".to_owned());
    let mut world = World::new();
    let start = Transform::from_translation(Vec3::new(0.0, 0.0, 0.0));
    let instance = asset.spawn_with_transform(&mut world, start)?;
    let anchor = instance.anchor.expect("spawned with a transform");

    let settings = RootMotionSettings::new(&asset)?;
    let root_name = asset.nodes[settings.node].name.clone().unwrap_or_default();
    println!(
        "root motion of {root_name:?} (horizontal {}, vertical {}, yaw {})",
        settings.horizontal, settings.vertical, settings.yaw
    );
    let mut player = AnimationPlayer::new(&instance)?;
    player.set_root_motion(Some(settings))?;
    let length = player.play_named(&clip)?.duration();
    player.set_loop_mode(LoopMode::Repeat);
    // The player and its RootMotion live on the anchor, which the game moves.
    world.insert(anchor, (player, RootMotion::default()))?;

    let root = instance.find(&world, &root_name).expect("root spawned");
    let mut propagation = TransformPropagation::new();
    let dt = 1.0 / 30.0;
    let frames = (2.5 * length / dt).ceil() as usize;
    for frame in 1..=frames {
        animate(&mut world, dt);
        // The game's part: move the anchor by the animation's movement, in its own heading.
        let motion = *world.get::<&RootMotion>(anchor)?;
        {
            let mut placement = world.get::<&mut Transform>(anchor)?;
            let step = placement.rotation * (motion.translation * placement.scale);
            placement.translation += step;
            placement.rotation = (placement.rotation * motion.rotation).normalize();
        }
        propagation.run(&mut world)?;
        if frame % 10 == 0 || frame == frames {
            let t = frame as f32 * dt;
            let placed = world.get::<&Transform>(anchor)?.translation;
            let hips = world.get::<&GlobalTransform>(root)?.0.translation();
            println!(
                "t = {t:5.2} s (loop {:.2})  entity at {placed:8.3}  {root_name} at {hips:8.3}",
                t / length
            );
        }
    }
    Ok(())
}
