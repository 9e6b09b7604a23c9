//! Root motion and masks on the Fox (`../shared/assets/khronos/Fox`), against values
//! computed from the clip itself.

use std::path::PathBuf;

use sinew_animation::{AnimationPlayer, LoopMode, Mask, RootMotionSettings, RuntimeClip};
use sinew_gltf::GltfAsset;
use sinew_scene::Transform;

/// The Fox, or `None` (skipped) when the shared assets are absent outside CI.
fn fox() -> Option<GltfAsset> {
    let root = std::env::var_os("SINEW_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets")
        });
    let path = root.join("khronos/Fox/glTF-Binary/Fox.glb");
    if !path.is_file() {
        assert_ne!(
            std::env::var("SINEW_REQUIRE_SHARED").as_deref(),
            Ok("1"),
            "{} is missing",
            path.display()
        );
        eprintln!("skipping: {} not found (set SINEW_ASSETS)", path.display());
        return None;
    }
    Some(GltfAsset::from_path(path).expect("Fox loads"))
}

fn node(asset: &GltfAsset, name: &str) -> usize {
    asset
        .nodes
        .iter()
        .position(|n| n.name.as_deref() == Some(name))
        .unwrap()
}

/// The pose of `clip` alone at `time` (over the rest pose).
fn sampled(asset: &GltfAsset, clip: usize, time: f32) -> Vec<Transform> {
    let runtime = RuntimeClip::new(&asset.animations[clip]).unwrap();
    let mut pose: Vec<Transform> = asset.nodes.iter().map(|n| n.transform).collect();
    runtime
        .sample(time, &mut runtime.cursor(), &mut pose, &mut [])
        .unwrap();
    pose
}

#[test]
fn run_root_motion_over_the_loop_boundary_is_the_clips_own_displacement() {
    let Some(asset) = fox() else { return };
    let run = asset
        .animations
        .iter()
        .position(|c| c.name.as_deref() == Some("Run"))
        .unwrap();
    let settings = RootMotionSettings::new(&asset).unwrap();
    let hip = node(&asset, "b_Hip_01");
    assert_eq!(settings.node, hip, "the animated root is the hips");
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    let mut player = AnimationPlayer::new(&instance).unwrap();
    player.set_root_motion(Some(settings.clone())).unwrap();
    let d = RuntimeClip::new(&asset.animations[run]).unwrap().duration();
    let start = d - 0.1;
    let layer = player.play(run).unwrap();
    layer.set_loop_mode(LoopMode::Repeat);
    layer.seek(start);
    player.bind(&world);
    let mut total = glam::Vec3::ZERO;
    let dt = 1.0 / 30.0;
    for _ in 0..6 {
        player.update(dt);
        total += player.root_motion().translation;
        // The hips stay at their rest position horizontally (instance space).
        let at = settings
            .parent_matrix
            .transform_point3(player.pose()[hip].translation);
        let rest = settings
            .parent_matrix
            .transform_point3(asset.nodes[hip].transform.translation);
        assert!((at.x - rest.x).abs() < 1e-3 && (at.z - rest.z).abs() < 1e-3);
    }
    // From d − 0.1 over the wrap to 0.1: (h(d) − h(d − 0.1)) + (h(0.1) − h(0)).
    let end = 6.0 * dt - 0.1;
    let h = |t: f32| sampled(&asset, run, t)[hip].translation;
    let local = (h(d) - h(start)) + (h(end) - h(0.0));
    let want = settings.parent_matrix.transform_vector3(local);
    let want = glam::Vec3::new(want.x, 0.0, want.z);
    assert!(
        total.abs_diff_eq(want, 1e-3),
        "root motion {total}, the clip's own displacement {want}"
    );
    assert!(want.length() > 0.01, "the test covers some motion: {want}");
}

#[test]
fn survey_on_the_head_and_front_legs_over_run() {
    let Some(asset) = fox() else { return };
    let clip = |name: &str| {
        asset
            .animations
            .iter()
            .position(|c| c.name.as_deref() == Some(name))
            .unwrap()
    };
    let (survey, run) = (clip("Survey"), clip("Run"));
    let upper = Mask::subtree(&asset, "b_Neck_04")
        .unwrap()
        .union(&Mask::subtree(&asset, "b_RightUpperArm_06").unwrap())
        .union(&Mask::subtree(&asset, "b_LeftUpperArm_09").unwrap());
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    let mut player = AnimationPlayer::new(&instance).unwrap();
    player.play(run).unwrap().set_mask(upper.invert());
    player.blend(survey, 1.0).unwrap().set_mask(upper.clone());
    player.seek(0.3);
    player.bind(&world);
    player.update(0.0);
    let (s, r) = (sampled(&asset, survey, 0.3), sampled(&asset, run, 0.3));
    for (i, pose) in player.pose().iter().enumerate().take(asset.nodes.len()) {
        let want = if upper.weight(i) == 1.0 { s[i] } else { r[i] };
        let q = pose.rotation.dot(want.rotation).abs();
        assert!(q > 1.0 - 1e-5, "node {i}: {pose:?} vs {want:?}");
        assert!(
            pose.translation.abs_diff_eq(want.translation, 1e-3),
            "node {i}"
        );
    }
}
