//! A plain loop over the IK solves, for measuring CPU time or instructions on a busy machine:
//! `valgrind --tool=callgrind target/release/examples/ik_solves` (divide by SOLVES).
//!
//! Runs SOLVES (default 1,000,000) two-bone solves and as many aim solves on a 3-joint chain
//! and on one joint, with targets that change every solve, and prints the wall-clock ns per
//! solve.

use std::hint::black_box;
use std::time::Instant;

use glam::{Quat, Vec3};
use sinew_animation::ik::{AimIk, AimJoint, TwoBoneIk};

fn main() {
    let solves: usize = std::env::var("SOLVES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let target = |i: usize| {
        let a = i as f32 * 0.001;
        Vec3::new(0.15 + 0.1 * a.sin(), 0.2 + 0.1 * a.cos(), 0.3)
    };
    let mut ik = TwoBoneIk {
        start: Vec3::new(0.1, 1.0, 0.0),
        mid: Vec3::new(0.1, 0.55, 0.05),
        end: Vec3::new(0.1, 0.1, 0.0),
        target: Vec3::ZERO,
        pole: Vec3::Z,
        weight: 1.0,
        soften: 0.97,
    };
    let start = Instant::now();
    let mut reached = 0usize;
    for i in 0..solves {
        ik.target = target(i);
        reached += black_box(&ik).run().map_or(0, |o| o.reached as usize);
    }
    let two_bone = start.elapsed().as_secs_f64() * 1e9 / solves as f64;
    let chain = [
        (Vec3::new(0.0, 1.3, 0.0), 0.3),
        (Vec3::new(0.0, 1.5, 0.02), 0.6),
        (Vec3::new(0.0, 1.62, 0.03), 1.0),
    ]
    .map(|(position, weight)| AimJoint {
        position,
        rotation: Quat::IDENTITY,
        weight,
    });
    let mut aim = AimIk {
        target: Vec3::ZERO,
        forward: Vec3::Z,
        up: Vec3::Y,
        pole: Vec3::Y,
    };
    // AIM_JOINTS=1 or 3 runs only that aim loop (for callgrind, which counts both alike).
    let only = std::env::var("AIM_JOINTS").ok();
    let runs = |joints: &str| only.as_deref().is_none_or(|o| o == joints);
    let mut corrections = [Quat::IDENTITY; 3];
    let start = Instant::now();
    for i in 0..solves * runs("3") as usize {
        aim.target = target(i) + Vec3::new(1.0, 1.5, 2.0);
        let mut joints = chain;
        black_box(&aim)
            .run(&mut joints, &mut corrections)
            .expect("valid");
        black_box(&corrections);
    }
    let aim_ns = start.elapsed().as_secs_f64() * 1e9 / solves as f64;
    // One joint, as ozz-animation's `IKAimJob` solves (it runs once per joint of a chain).
    let mut correction = [Quat::IDENTITY; 1];
    let start = Instant::now();
    for i in 0..solves * runs("1") as usize {
        aim.target = target(i) + Vec3::new(1.0, 1.5, 2.0);
        let mut joint = [chain[2]];
        black_box(&aim)
            .run(&mut joint, &mut correction)
            .expect("valid");
        black_box(&correction);
    }
    let one_ns = start.elapsed().as_secs_f64() * 1e9 / solves as f64;
    println!(
        "{solves} solves each: two-bone {two_bone:.1} ns ({reached} reached), aim (3 joints) \
         {aim_ns:.1} ns, aim (1 joint) {one_ns:.1} ns"
    );
}
