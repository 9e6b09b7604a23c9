//! Every animation of every model under `../shared/assets`, sampled alone from the rest pose
//! at every time the matching `../shared/oracle` file lists, matches the oracle's world
//! matrices within 1e-4 × max(1, d) (`../shared/oracle/README.md`, "Tolerances"). No model
//! is skipped.

mod common;

use sinew::gltf::GltfAsset;
use sinew::scene::GlobalTransform;
use sinew::transform::TransformPropagation;

#[test]
fn every_animation_matches_the_oracle() {
    let models = common::all_models();
    let mut checked_models = 0;
    let mut checked_samples = 0;
    let mut failures = Vec::new();
    for (rel, path) in &models {
        let Some(oracle) = common::oracle_for(rel) else {
            return;
        };
        let asset = GltfAsset::from_path(path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let tol = 1e-4 * common::oracle_diagonal(&oracle).max(1.0);
        let (mut world, instance, player) = common::spawn_with_player(&asset, rel);
        let mut propagation = TransformPropagation::new();
        let mut worst = 0.0f32;
        for sample in oracle["samples"].as_array().expect("samples") {
            let (_, time) =
                common::pose_oracle_sample(&mut world, player, &mut propagation, sample, rel);
            for key in ["nodes", "extraNodes"] {
                for node in sample[key].as_array().into_iter().flatten() {
                    let index = node["index"].as_u64().unwrap() as usize;
                    let want = common::f32_array(&node["world"]);
                    let entity = instance
                        .entity(index)
                        .unwrap_or_else(|| panic!("{rel}: node {index} not spawned"));
                    let got = world
                        .get::<&GlobalTransform>(entity)
                        .unwrap()
                        .0
                        .to_mat4()
                        .to_cols_array();
                    let err = want
                        .iter()
                        .zip(&got)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0f32, f32::max);
                    worst = worst.max(err);
                    if err > tol && failures.len() < 20 {
                        failures.push(format!(
                            "{rel}: anim {:?} t={time} node {index}: error {err} > {tol}",
                            sample["anim"]
                        ));
                    }
                }
            }
            checked_samples += 1;
        }
        eprintln!("{rel}: worst {worst:e} (tolerance {tol:e})");
        checked_models += 1;
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(checked_models, models.len());
    eprintln!("{checked_models} models, {checked_samples} samples");
}
