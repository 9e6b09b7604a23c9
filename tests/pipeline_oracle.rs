//! The whole sinew frame against `../shared/oracle`: for every skinned or morphed model of
//! `../shared/assets`, at every sample of its oracle file, `animate` (the animation alone,
//! from the rest pose) → `TransformPropagation` → `SkinningSystem`, then world-space vertex
//! positions within 1e-4 × max(0.1, d) and normals within 1e-3 (README "Tolerances"),
//! honouring `vertexStride`. Unlike `skinning_oracle.rs`, nothing here comes from the oracle
//! but the expected values: morph weights and joint matrices are sinew's own.

mod common;

use sinew::gltf::GltfAsset;
use sinew::scene::GlobalTransform;
use sinew::skinning::SkinningSystem;
use sinew::transform::TransformPropagation;

#[test]
fn animated_skinned_and_morphed_vertices_match_the_oracle() {
    let Some(oracle_dir) = common::oracle_dir() else {
        return;
    };
    let mut models = 0;
    let mut check = common::VertexCheck::default();
    for (rel, path) in common::all_models() {
        let asset = GltfAsset::from_path(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        if !common::is_deformed(&asset) {
            continue;
        }
        assert!(
            oracle_dir.join(format!("{rel}.json")).is_file(),
            "{rel}: no oracle file"
        );
        let oracle = common::oracle_for(&rel).unwrap();
        check.set_oracle(&oracle);
        models += 1;

        let (mut world, instance, player) = common::spawn_with_player(&asset, &rel);
        let mut propagation = TransformPropagation::new();
        let mut skinning = SkinningSystem::new();

        for sample in oracle["samples"].as_array().unwrap() {
            let (anim, time) =
                common::pose_oracle_sample(&mut world, player, &mut propagation, sample, &rel);
            let report = skinning.run(&mut world);
            assert!(report.errors.is_empty(), "{rel}: {:?}", report.errors);

            // Skinned output is in mesh-node space, drawn with the node's global transform.
            let global = |node| {
                let entity = instance.entity(node).unwrap();
                world.get::<&GlobalTransform>(entity).unwrap().0.to_mat4()
            };
            let label = format!("{rel} anim {anim:?} t {time}");
            for prim in sample["primitives"].as_array().unwrap() {
                check.compare_primitive(&world, &asset, &instance, prim, global, &label);
            }
        }
    }
    eprintln!("{models} models, {} vertices compared", check.vertices);
    assert!(models > 0, "no skinned or morphed model found");
    check.assert_none();
}
