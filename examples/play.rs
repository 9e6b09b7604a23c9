//! Plays a glTF character the way an engine embeds sinew: load once, spawn, attach a player,
//! then one `Runtime::update` per frame.
//!
//! ```sh
//! cargo run --release --example play                 # the built-in demo character
//! cargo run --release --example play -- Fox.glb Run   # a file, and a clip by name
//! ```

use sinew::hecs::World;
use sinew::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let asset = match args.next() {
        Some(path) => GltfAsset::from_path(path)?,
        None => GltfAsset::demo(),
    };
    for warning in &asset.warnings {
        eprintln!("warning: {warning}");
    }

    let mut world = World::new();
    let instance = asset.spawn(&mut world)?;
    let mut player = AnimationPlayer::new(&instance)?;
    let clip = match args.next() {
        Some(name) => player
            .clip_index(&name)
            .ok_or(format!("no animation named {name:?}"))?,
        None => 0,
    };
    if player.clip_count() > 0 {
        player.play(clip)?.set_loop_mode(LoopMode::Repeat);
        world.insert_one(instance.roots[0], player)?;
    }

    let mut runtime = Runtime::new();
    for frame in 0..=30 {
        let report = runtime.update(&mut world, 1.0 / 30.0)?;
        for (entity, error) in &report.skinning.errors {
            eprintln!("skinning {entity:?}: {error}");
        }
        if frame % 10 != 0 {
            continue;
        }
        println!("frame {frame} (t = {:.2} s)", frame as f32 / 30.0);
        // Where each skinned mesh's first vertex is, in world space: the skinned vertices are
        // in the mesh node's space, so the renderer draws them with that node's global matrix.
        for (node, name, global, skinned) in world
            .query::<(&GltfNode, &Name, &GlobalTransform, &SkinnedMesh)>()
            .iter()
        {
            if let Some(first) = skinned.primitives.first().and_then(|p| p.positions.first()) {
                let world_position = global.0.transform_point3((*first).into());
                println!(
                    "  nodes[{}] {:?}: first vertex at {world_position:.3}",
                    node.0, name.0
                );
            }
        }
    }
    Ok(())
}
