//! Inverse kinematics after propagation, before skinning: the demo character walks while its
//! left hand reaches for a point (two-bone IK on shoulder–elbow–wrist) and its head looks at
//! another (aim IK on the neck and head).
//!
//! ```sh
//! cargo run --release --example ik
//! ```
//!
//! Prints, per frame shown, how far the hand is from its target (0 when reachable) and the
//! angle between the head's forward axis and the direction to the look-at point (0°).

use sinew::animation::ik::{solve_ik, AimIk, AimIkConstraint, IkStatus, TwoBoneIkConstraint};
use sinew::glam::{Quat, Vec3};
use sinew::hecs::World;
use sinew::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let asset = GltfAsset::demo();
    let mut world = World::new();
    let instance = asset.spawn(&mut world)?;
    let joint = |world: &World, name: &str| instance.find(world, name).ok_or(format!("no {name}"));
    let (shoulder, elbow, hand) = (
        joint(&world, "UpperArm.L")?,
        joint(&world, "LowerArm.L")?,
        joint(&world, "Hand.L")?,
    );
    let (neck, head) = (joint(&world, "Neck")?, joint(&world, "Head")?);

    let mut player = AnimationPlayer::new(&instance)?;
    player.play_named("Walk")?.set_loop_mode(LoopMode::Repeat);
    world.spawn((player,));
    let mut propagation = TransformPropagation::new();
    propagation.run(&mut world)?;

    // The head's forward axis: whichever of its own axes points to +Z (the character's front)
    // in the rest pose.
    let rotation_of = |world: &World, e| -> Quat {
        let g = world.get::<&GlobalTransform>(e).expect("joint").0;
        g.to_mat4().to_scale_rotation_translation().1
    };
    let forward = rotation_of(&world, head).inverse() * Vec3::Z;
    let up = rotation_of(&world, head).inverse() * Vec3::Y;
    // A point in front of the left shoulder, at 80 % of the arm's length.
    let at = |world: &World, e| {
        world
            .get::<&GlobalTransform>(e)
            .expect("joint")
            .0
            .translation()
    };
    let arm_length = at(&world, shoulder).distance(at(&world, elbow))
        + at(&world, elbow).distance(at(&world, hand));
    let reach_for = at(&world, shoulder) + 0.8 * arm_length * Vec3::new(0.3, -0.3, 0.9).normalize();
    let look_at = Vec3::new(-1.0, 1.7, 2.0);
    let reach = world.spawn((
        TwoBoneIkConstraint {
            start: shoulder,
            mid: elbow,
            end: hand,
            target: reach_for,
            pole: Vec3::new(0.0, -1.0, -1.0),
            weight: 1.0,
            soften: 0.98,
        },
        IkStatus::default(),
    ));
    world.spawn((AimIkConstraint {
        chain: vec![(neck, 0.4), (head, 1.0)],
        aim: AimIk {
            target: look_at,
            forward,
            up,
            pole: Vec3::Y,
        },
    },));

    let position = |world: &World, e| {
        world
            .get::<&GlobalTransform>(e)
            .expect("joint")
            .0
            .translation()
    };
    for frame in 0..=30 {
        animate(&mut world, 1.0 / 30.0);
        propagation.run(&mut world)?;
        let hand_before = position(&world, hand);
        for (entity, error) in solve_ik(&mut world) {
            eprintln!("IK {entity:?} refused: {error}");
        }
        // (skinning would run here, on the corrected GlobalTransforms)
        if frame % 10 != 0 {
            continue;
        }
        let looking = rotation_of(&world, head) * forward;
        let to_target = (look_at - position(&world, head)).normalize();
        let reached = world.get::<&IkStatus>(reach)?.reached;
        println!(
            "frame {frame:2}: hand {:.3} m from its target (animation alone: {:.3} m, reachable: {reached}); head aim off by {:.2}°",
            position(&world, hand).distance(reach_for),
            hand_before.distance(reach_for),
            looking.angle_between(to_target).to_degrees(),
        );
    }
    Ok(())
}
