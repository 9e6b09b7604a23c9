//! Rest-pose transform propagation on every model under `../shared/assets`: each node's
//! `GlobalTransform`, as written by `TransformPropagation`, against (a) a straightforward
//! computation here from the loader's node list and (b) the oracle's world matrices for the
//! rest-pose samples (`"anim": null`), to 1e-5 relative: |a − b| ≤ 1e-5 · max(1, |b|).

mod common;

use sinew::glam::Mat4;
use sinew::gltf::GltfAsset;
use sinew::scene::{Affine3x4, GlobalTransform};
use sinew::transform::TransformPropagation;

fn assert_close(what: &str, got: Mat4, want: &[f32]) {
    for (k, (&a, &b)) in got.to_cols_array().iter().zip(want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5 * b.abs().max(1.0),
            "{what}: element {k}: {a} vs {b}\n got {got}\nwant {want:?}"
        );
    }
}

#[test]
fn rest_pose_globals_match_reference_and_oracle() {
    let mut oracle_nodes = 0;
    for (rel, path) in common::all_models() {
        let asset = GltfAsset::from_path(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let mut world = sinew::hecs::World::new();
        let instance = asset.spawn(&mut world).unwrap();
        // The loader already wrote rest globals; erase them so only propagation writes.
        for g in world.query_mut::<&mut GlobalTransform>() {
            g.0 = Affine3x4::NAN;
        }
        let mut propagation = TransformPropagation::new();
        propagation.run(&mut world).unwrap();
        assert_eq!(propagation.len(), instance.entities().count(), "{rel}");

        // (a) global = local(root) · … · local(node), walking `parent` up (glTF 2.0 §3.5.3);
        // a node with `matrix` uses it as is.
        let local = |i: usize| {
            let n = &asset.nodes[i];
            n.matrix.unwrap_or_else(|| n.transform.compute_matrix())
        };
        for (i, entity) in instance.nodes.iter().enumerate() {
            let Some(entity) = *entity else { continue };
            let mut chain = vec![i];
            while let Some(p) = asset.nodes[*chain.last().unwrap()].parent {
                chain.push(p);
            }
            let want = chain
                .iter()
                .rev()
                .fold(Mat4::IDENTITY, |g, &n| g * local(n));
            let got = world.get::<&GlobalTransform>(entity).unwrap().0;
            assert_close(
                &format!("{rel} node {i}"),
                got.to_mat4(),
                &want.to_cols_array(),
            );
        }

        // (b) the oracle's rest-pose world matrices.
        let Some(oracle) = common::oracle_for(&rel) else {
            continue;
        };
        for sample in oracle["samples"].as_array().unwrap() {
            if !sample["anim"].is_null() {
                continue;
            }
            for key in ["nodes", "extraNodes"] {
                for node in sample[key].as_array().into_iter().flatten() {
                    let index = node["index"].as_u64().unwrap() as usize;
                    let entity = instance
                        .entity(index)
                        .unwrap_or_else(|| panic!("{rel}: node {index} not spawned"));
                    let got = world.get::<&GlobalTransform>(entity).unwrap().0;
                    let want = common::f32_array(&node["world"]);
                    assert_close(&format!("{rel} oracle node {index}"), got.to_mat4(), &want);
                    oracle_nodes += 1;
                }
            }
        }
    }
    assert!(
        oracle_nodes > 0,
        "no rest-pose oracle samples were compared"
    );
}
