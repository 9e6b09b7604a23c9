//! IK solves: one two-bone solve and one aim solve (a 3-joint chain), the jobs alone (no
//! ECS), as ozz-animation's `TwoBoneIKJob` / `AimIKJob` benchmarks measure theirs.

use criterion::{criterion_group, criterion_main, Criterion};
use glam::{Quat, Vec3};
use sinew_animation::ik::{AimIk, AimJoint, TwoBoneIk};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("ik");
    let ik = TwoBoneIk {
        start: Vec3::new(0.1, 1.0, 0.0),
        mid: Vec3::new(0.1, 0.55, 0.05),
        end: Vec3::new(0.1, 0.1, 0.0),
        target: Vec3::new(0.15, 0.2, 0.3),
        pole: Vec3::Z,
        weight: 1.0,
        soften: 0.97,
    };
    group.bench_function("two_bone", |b| b.iter(|| black_box(black_box(&ik).run())));
    let aim = AimIk {
        target: Vec3::new(2.0, 1.8, 3.0),
        forward: Vec3::Z,
        up: Vec3::Y,
        pole: Vec3::Y,
    };
    let chain = [
        AimJoint {
            position: Vec3::new(0.0, 1.3, 0.0),
            rotation: Quat::from_rotation_x(0.1),
            weight: 0.3,
        },
        AimJoint {
            position: Vec3::new(0.0, 1.5, 0.02),
            rotation: Quat::from_rotation_x(0.05),
            weight: 0.6,
        },
        AimJoint {
            position: Vec3::new(0.0, 1.62, 0.03),
            rotation: Quat::IDENTITY,
            weight: 1.0,
        },
    ];
    let mut corrections = [Quat::IDENTITY; 3];
    group.bench_function("aim_chain_of_3", |b| {
        b.iter(|| {
            let mut joints = chain;
            black_box(&aim).run(&mut joints, &mut corrections).unwrap();
            black_box(corrections)
        })
    });
    let one = [chain[2]];
    let mut correction = [Quat::IDENTITY];
    group.bench_function("aim_one_joint", |b| {
        b.iter(|| {
            let mut joints = one;
            black_box(&aim).run(&mut joints, &mut correction).unwrap();
            black_box(correction)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
