//! Joint masks: one clip on part of the skeleton, another on the rest.
//!
//! ```sh
//! cargo run --release --example mask                  # the demo: "Wave" on the left arm over "Walk"
//! cargo run --release --example mask -- Fox.glb       # the Fox: "Survey" on the head and front legs over "Run"
//! ```
//!
//! Prints, for a few frames, how far a joint inside the mask and one outside it are from the
//! pose each clip alone would give: 0° from the clip that owns that part of the body.

use sinew::animation::Mask;
use sinew::glam::Quat;
use sinew::hecs::World;
use sinew::prelude::*;

/// Any error, for the example's `?`.
type BoxError = Box<dyn std::error::Error>;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1);
    let asset = match &path {
        Some(path) => GltfAsset::from_path(path)?,
        None => GltfAsset::demo(),
    };
    // (upper clip, lower clip, the mask's subtrees, a joint inside, a joint outside)
    let (upper, lower, subtrees, inside, outside) = if path.is_some() {
        (
            "Survey",
            "Run",
            vec!["b_Neck_04", "b_RightUpperArm_06", "b_LeftUpperArm_09"],
            "b_Head_05",
            "b_LeftLeg01_015",
        )
    } else {
        (
            "Wave",
            "Walk",
            vec!["UpperArm.L"],
            "LowerArm.L",
            "UpperLeg.L",
        )
    };
    let mut mask = Mask::default();
    for name in &subtrees {
        mask = mask.union(&Mask::subtree(&asset, name)?);
    }
    println!(
        "{upper:?} on {} (nodes with weight 1: {}), {lower:?} on the rest",
        subtrees.join(" + "),
        mask.weights().iter().filter(|&&w| w == 1.0).count()
    );

    // Three instances: the masked layering, and each clip alone for comparison.
    let mut world = World::new();
    let mut spawn = |setup: &dyn Fn(&mut AnimationPlayer) -> Result<(), BoxError>| {
        let instance = asset.spawn(&mut world)?;
        let mut player = AnimationPlayer::new(&instance)?;
        setup(&mut player)?;
        player.set_loop_mode(LoopMode::Repeat);
        world.spawn((player,));
        Ok::<_, Box<dyn std::error::Error>>(instance)
    };
    let layered = spawn(&|p| {
        p.play_named(lower)?.set_mask(mask.invert());
        p.blend_named(upper, 1.0)?.set_mask(mask.clone());
        Ok(())
    })?;
    let upper_alone = spawn(&|p| Ok(p.play_named(upper).map(|_| ())?))?;
    let lower_alone = spawn(&|p| Ok(p.play_named(lower).map(|_| ())?))?;

    let rotation = |world: &World, instance: &SceneInstance, name: &str| -> Quat {
        let entity = instance.find(world, name).expect("joint exists");
        world
            .get::<&Transform>(entity)
            .expect("has a transform")
            .rotation
    };
    let degrees = |a: Quat, b: Quat| a.angle_between(b).to_degrees();
    for frame in 0..=40 {
        animate(&mut world, 1.0 / 30.0);
        if frame % 10 != 0 {
            continue;
        }
        let t = frame as f32 / 30.0;
        let here = |name| rotation(&world, &layered, name);
        println!(
            "t = {t:.2} s  {inside}: {:5.1}° from {upper:?}, {:5.1}° from {lower:?}   {outside}: {:5.1}° from {upper:?}, {:5.1}° from {lower:?}",
            degrees(here(inside), rotation(&world, &upper_alone, inside)),
            degrees(here(inside), rotation(&world, &lower_alone, inside)),
            degrees(here(outside), rotation(&world, &upper_alone, outside)),
            degrees(here(outside), rotation(&world, &lower_alone, outside)),
        );
    }
    Ok(())
}
