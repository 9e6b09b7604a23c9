//! Conformance of skinning and morph targets with `../shared/oracle`: every skinned or
//! morphed model of `../shared/assets`, at every sample of its oracle file.
//!
//! The test poses each model with the oracle's own node world matrices (so it checks
//! skinning alone, not animation or transform propagation), and morph weights sampled from
//! the model's `weights` channels with the README's rules (each animation alone, from rest;
//! clip time clamped to [0, duration]; STEP / LINEAR / CUBICSPLINE of Appendix C). It then
//! runs [`SkinningSystem`] and compares world-space positions (mesh node global × the
//! skinned, mesh-node-space output) within 1e-4 × max(0.1, d) and normals within 1e-3, as
//! `../shared/oracle/README.md` defines, honouring `vertexStride`.

mod common;

use std::collections::HashMap;

use glam::Mat4;
use sinew::gltf::GltfAsset;
use sinew::scene::{
    AnimationClip, Channel, GlobalTransform, Interpolation, MeshBinding, MorphWeights, TargetPath,
};
use sinew::skinning::SkinningSystem;

/// Morph weights of `node` for animation `clip` at `time` (README "Sampling"), or `None`
/// when the clip has no weights channel for it.
fn sample_weights(clip: &AnimationClip, node: usize, time: f32) -> Option<Vec<f32>> {
    let ch: &Channel = clip
        .channels
        .iter()
        .find(|c| c.target_node == node && c.path == TargetPath::Weights)?;
    let times = clip.channel_times(ch);
    let n = ch.components;
    let cubic = ch.interpolation == Interpolation::CubicSpline;
    let e = ch.elements_per_key();
    let element = |k: usize, which: usize| &ch.values[(k * e + which) * n..(k * e + which + 1) * n];
    let value = |k: usize| element(k, usize::from(cubic));
    let t = time.clamp(0.0, clip.duration);
    let last = times.len() - 1;
    if t <= times[0] {
        return Some(value(0).to_vec());
    }
    if t >= times[last] {
        return Some(value(last).to_vec());
    }
    let k = times.partition_point(|&x| x <= t) - 1;
    let (t0, t1) = (times[k], times[k + 1]);
    let u = (t - t0) / (t1 - t0);
    Some(match ch.interpolation {
        Interpolation::Step => value(k).to_vec(),
        Interpolation::Linear => value(k)
            .iter()
            .zip(value(k + 1))
            .map(|(a, b)| a + (b - a) * u)
            .collect(),
        Interpolation::CubicSpline => {
            let td = t1 - t0;
            let (u2, u3) = (u * u, u * u * u);
            let (v0, b0) = (element(k, 1), element(k, 2));
            let (a1, v1) = (element(k + 1, 0), element(k + 1, 1));
            (0..n)
                .map(|i| {
                    (2.0 * u3 - 3.0 * u2 + 1.0) * v0[i]
                        + td * (u3 - 2.0 * u2 + u) * b0[i]
                        + (-2.0 * u3 + 3.0 * u2) * v1[i]
                        + td * (u3 - u2) * a1[i]
                })
                .collect()
        }
    })
}

fn mat(v: &serde_json::Value) -> Mat4 {
    Mat4::from_cols_slice(&common::f32_array(v))
}

#[test]
fn skinned_and_morphed_models_match_the_oracle() {
    let Some(oracle_dir) = common::oracle_dir() else {
        return;
    };
    let mut models = 0;
    let mut samples = 0;
    let mut check = common::VertexCheck::default();
    for (rel, path) in common::all_models() {
        if !oracle_dir.join(format!("{rel}.json")).is_file() {
            continue;
        }
        let asset = GltfAsset::from_path(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        if !common::is_deformed(&asset) {
            continue;
        }
        let oracle = common::oracle_for(&rel).unwrap();
        check.set_oracle(&oracle);
        models += 1;

        let mut world = hecs::World::new();
        let instance = asset
            .spawn(&mut world)
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        // Rest weights of every mesh node (node.weights, else mesh.weights).
        let rest: HashMap<hecs::Entity, Vec<f32>> = world
            .query::<(hecs::Entity, &MeshBinding, Option<&MorphWeights>)>()
            .iter()
            .map(|(e, m, w)| (e, w.map_or_else(|| m.mesh.weights.clone(), |w| w.0.clone())))
            .collect();
        let mut system = SkinningSystem::new();

        for sample in oracle["samples"].as_array().unwrap() {
            samples += 1;
            let anim = sample["anim"].as_u64().map(|a| a as usize);
            let time = sample["time"].as_f64().unwrap() as f32;
            let mut worlds = HashMap::new();
            for key in ["nodes", "extraNodes"] {
                for node in sample[key].as_array().into_iter().flatten() {
                    let index = node["index"].as_u64().unwrap() as usize;
                    let m = mat(&node["world"]);
                    worlds.insert(index, m);
                    if let Some(e) = instance.entity(index) {
                        world.insert_one(e, GlobalTransform::from_mat4(m)).unwrap();
                    }
                }
            }
            for (&e, w) in &rest {
                let node = world.get::<&sinew::scene::GltfNode>(e).unwrap().0;
                let sampled = anim.and_then(|a| sample_weights(&asset.animations[a], node, time));
                world
                    .insert_one(e, MorphWeights(sampled.unwrap_or_else(|| w.clone())))
                    .unwrap();
            }
            let report = system.run(&mut world);
            assert!(report.errors.is_empty(), "{rel}: {:?}", report.errors);

            let label = format!("{rel} anim {anim:?} t {time}");
            for prim in sample["primitives"].as_array().unwrap() {
                check.compare_primitive(&world, &asset, &instance, prim, |n| worlds[&n], &label);
            }
        }
    }
    eprintln!(
        "{models} models, {samples} samples, {} vertices compared, {} failures",
        check.vertices, check.mismatches
    );
    assert!(models > 0, "no skinned or morphed model found");
    check.assert_none();
}
