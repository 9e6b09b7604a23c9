//! `SkinnedBounds` on every deformed model of `../shared/assets`, at every oracle sample: the
//! box from per-joint boxes (the default) contains every skinned vertex, and is at most
//! [`MAX_DIAGONAL_RATIO`] times the exact box's diagonal (the box around the vertices, which
//! `SkinningSystem::with_exact_bounds` writes).

mod common;

use sinew::gltf::GltfAsset;
use sinew::hecs::Entity;
use sinew::skinning::{SkinnedBounds, SkinnedMesh, SkinningSystem};
use sinew::transform::TransformPropagation;

/// The largest ratio of the joint-based box's diagonal to the exact one's allowed over the
/// sample models (measured: see the test's output; the worst models are those whose joints
/// each carry a large part of the mesh while the pose folds it).
const MAX_DIAGONAL_RATIO: f32 = 2.0;

#[test]
fn joint_boxes_contain_every_vertex_and_stay_close_to_exact() {
    let mut worst = (1.0f32, String::new());
    let mut checked = 0;
    for (rel, path) in common::all_models() {
        let Ok(asset) = GltfAsset::from_path(&path) else {
            continue;
        };
        if !common::is_deformed(&asset) {
            continue;
        }
        let Some(oracle) = common::oracle_for(&rel) else {
            continue;
        };
        let tol = 1e-4 * common::oracle_diagonal(&oracle).max(0.1);
        let (mut world, _instance, player) = common::spawn_with_player(&asset, &rel);
        let mut propagation = TransformPropagation::new();
        let mut joint_boxes = SkinningSystem::new();
        let mut exact = SkinningSystem::new().with_exact_bounds(true);
        for sample in oracle["samples"].as_array().expect("samples") {
            common::pose_oracle_sample(&mut world, player, &mut propagation, sample, &rel);
            assert!(joint_boxes.run(&mut world).errors.is_empty(), "{rel}");
            let boxes: Vec<(Entity, SkinnedBounds)> = world
                .query::<(Entity, &SkinnedBounds)>()
                .iter()
                .map(|(e, b)| (e, *b))
                .collect();
            assert!(!boxes.is_empty(), "{rel}: no SkinnedBounds written");
            for &(node, b) in &boxes {
                let skinned = world.get::<&SkinnedMesh>(node).unwrap();
                for p in skinned.primitives.iter().flat_map(|p| &p.positions) {
                    assert!(
                        b.contains((*p).into(), tol),
                        "{rel} t={}: {p:?} outside {b:?}",
                        sample["time"]
                    );
                }
            }
            assert!(exact.run(&mut world).errors.is_empty(), "{rel}");
            for (node, b) in boxes {
                let e = *world.get::<&SkinnedBounds>(node).unwrap();
                assert!(b.contains(e.min, tol) && b.contains(e.max, tol), "{rel}");
                let ratio = b.diagonal() / e.diagonal().max(tol);
                if ratio > worst.0 {
                    worst = (ratio, format!("{rel} t={}", sample["time"]));
                }
            }
        }
        checked += 1;
    }
    println!(
        "{checked} models; joint-box diagonal / exact diagonal, worst: {:.3} ({})",
        worst.0, worst.1
    );
    if checked > 0 {
        assert!(
            worst.0 <= MAX_DIAGONAL_RATIO,
            "joint boxes {:.2}× the exact ones ({})",
            worst.0,
            worst.1
        );
    }
}
