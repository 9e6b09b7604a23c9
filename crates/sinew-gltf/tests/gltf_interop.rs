//! `GltfAsset::from_gltf` and `GltfAsset::from_imported` against `GltfAsset::from_slice` on
//! every sample model under `../shared/assets` (or `SINEW_ASSETS`) that the `gltf` crate
//! parses: every path must give the same asset, field by field.
#![cfg(feature = "gltf")]

use std::path::{Path, PathBuf};

use sinew_gltf::{GltfAsset, LoadOptions};

/// `SINEW_ASSETS`, else `../shared/assets` beside the repository; `None` skips (unless
/// `SINEW_REQUIRE_SHARED=1`, as CI sets, which fails instead).
fn assets_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("SINEW_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets"));
    if dir.is_dir() {
        return Some(dir);
    }
    assert_ne!(
        std::env::var("SINEW_REQUIRE_SHARED").as_deref(),
        Ok("1"),
        "{} does not exist, but SINEW_REQUIRE_SHARED=1",
        dir.display()
    );
    eprintln!("skipping: {} not found (set SINEW_ASSETS)", dir.display());
    None
}

fn models(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("gltf" | "glb")
            ) {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// Every public field of the two assets, compared one by one so that a failure names it.
fn assert_same(name: &str, a: &GltfAsset, b: &GltfAsset) {
    macro_rules! same {
        ($($field:ident),*) => {$(
            assert!(a.$field == b.$field, "{name}: `{}` differs between the paths", stringify!($field));
        )*};
    }
    same!(
        nodes,
        scenes,
        default_scene,
        meshes,
        skins,
        animations,
        materials,
        textures,
        samplers,
        images,
        cameras,
        lights,
        warnings
    );
    for i in 0..a.scenes.len() {
        assert_eq!(a.scene_nodes(Some(i)), b.scene_nodes(Some(i)), "{name}");
    }
    assert_eq!(a.scene_nodes(None), b.scene_nodes(None), "{name}");
}

#[test]
fn from_gltf_and_from_imported_give_the_asset_from_slice_gives_for_every_sample_model() {
    let Some(root) = assets_dir() else { return };
    let mut compared = Vec::new();
    let mut refused = Vec::new();
    for path in models(&root) {
        let name = path.strip_prefix(&root).unwrap().display().to_string();
        let bytes = std::fs::read(&path).unwrap();
        let options = LoadOptions {
            base_dir: path.parent().map(Path::to_path_buf),
            ..LoadOptions::default()
        };
        let direct = GltfAsset::from_slice(&bytes, &options)
            .unwrap_or_else(|e| panic!("{name}: from_slice: {e}"));
        match gltf::Gltf::from_slice(&bytes) {
            Ok(parsed) => {
                let through = GltfAsset::from_gltf(&parsed, &options)
                    .unwrap_or_else(|e| panic!("{name}: from_gltf: {e}"));
                assert_same(&name, &direct, &through);
                // And with the buffers gltf::import read (no buffer read twice).
                let (document, buffers, _images) =
                    gltf::import(&path).unwrap_or_else(|e| panic!("{name}: gltf::import: {e}"));
                let imported = GltfAsset::from_imported(&document, &buffers, &options)
                    .unwrap_or_else(|e| panic!("{name}: from_imported: {e}"));
                assert_same(&name, &direct, &imported);
                compared.push(name);
            }
            Err(e) => refused.push(format!("{name}: {e}")),
        }
    }
    eprintln!(
        "compared {} models; the gltf crate refused {}: {refused:#?}",
        compared.len(),
        refused.len()
    );
    // Every sample model here is spec-valid glTF 2.0; the gltf crate parses nearly all.
    assert!(
        compared.len() * 2 > compared.len() + refused.len(),
        "compared only {compared:?}; refused {refused:#?}"
    );
    assert!(
        compared.iter().any(|n| n.ends_with("Fox.glb")),
        "{compared:?}"
    );
}

/// The built-in demo (a GLB with morph targets, eight influences, CUBICSPLINE, textures,
/// a light, a camera) through both paths.
#[test]
fn the_demo_asset_is_the_same_through_the_gltf_crate() {
    let glb = sinew_gltf::demo::demo_glb();
    let direct = GltfAsset::from_slice(&glb, &LoadOptions::default()).unwrap();
    let parsed = gltf::Gltf::from_slice(&glb).unwrap();
    let through = GltfAsset::from_gltf(&parsed, &LoadOptions::default()).unwrap();
    assert_same("demo", &direct, &through);
}

/// Spec-valid documents the `gltf` crate refuses (one reason sinew reads the JSON itself):
/// `animation.channel.target.node` is optional (glTF 2.0 §5.6.2; a channel without it is
/// ignored, and `KHR_animation_pointer` targets through an extension instead).
#[test]
fn channels_without_a_target_node_load_in_sinew_not_in_the_gltf_crate() {
    let doc = |target: &str| {
        format!(
            r#"{{
          "asset": {{"version": "2.0"}},
          "buffers": [{{"byteLength": 32,
            "uri": "data:application/octet-stream;base64,AAAAAAAAgD8AAAAAAAAAAAAAAAAAAIA/AAAAAAAAAAA="}}],
          "bufferViews": [{{"buffer": 0, "byteLength": 8}},
                          {{"buffer": 0, "byteOffset": 8, "byteLength": 24}}],
          "accessors": [
            {{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR",
              "min": [0], "max": [1]}},
            {{"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"}}],
          "nodes": [{{"name": "a"}}],
          "scenes": [{{"nodes": [0]}}],
          "animations": [{{"samplers": [{{"input": 0, "output": 1}}],
            "channels": [{{"sampler": 0, "target": {target}}}]}}]
        }}"#
        )
    };
    let plain = doc(r#"{"path": "translation"}"#);
    let pointer = doc(
        r#"{"path": "pointer", "extensions": {"KHR_animation_pointer":
            {"pointer": "/nodes/0/translation"}}}"#,
    );
    for json in [plain, pointer] {
        GltfAsset::from_slice(json.as_bytes(), &LoadOptions::default())
            .unwrap_or_else(|e| panic!("sinew refused a spec-valid channel: {e}\n{json}"));
        let err = gltf::Gltf::from_slice(json.as_bytes()).expect_err("the gltf crate accepts it");
        assert!(err.to_string().contains("node"), "{err}");
    }
}

/// A buffer the slice given to `from_imported` lacks is an error naming it, not a panic.
#[test]
fn from_imported_names_a_missing_buffer() {
    let glb = sinew_gltf::demo::demo_glb();
    let parsed = gltf::Gltf::from_slice(&glb).unwrap();
    let none: [&[u8]; 0] = [];
    let err =
        GltfAsset::from_imported(&parsed.document, &none, &LoadOptions::default()).unwrap_err();
    assert_eq!(err.element_path(), Some("buffers[0]"), "{err}");
    let blob = parsed.blob.as_deref().unwrap();
    let asset =
        GltfAsset::from_imported(&parsed.document, &[blob], &LoadOptions::default()).unwrap();
    let direct = GltfAsset::from_slice(&glb, &LoadOptions::default()).unwrap();
    assert_same("demo", &direct, &asset);
}
