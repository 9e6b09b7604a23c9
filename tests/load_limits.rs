//! One test per load limit of `LoadOptions`: a document just over the limit is an `Err` that
//! names the element and the option, and the same document loads once the limit is raised.

use base64::Engine as _;
use serde_json::{json, Value};
use sinew::gltf::{Error, GltfAsset, LoadOptions};

/// Three vertices, two keyframe times and two rotations: the bytes of a small valid file.
fn bin() -> Vec<u8> {
    let floats = [
        0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, // positions
        0.0, 1.0, // times
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, // rotations
    ];
    floats.iter().flat_map(|f| f.to_le_bytes()).collect()
}

fn data_uri(mime: &str, bytes: &[u8]) -> String {
    format!(
        "data:{mime};base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

/// A skinned, animated triangle with two morph targets (both the positions accessor).
fn document() -> Value {
    let bin = bin();
    json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len(), "uri": data_uri("application/octet-stream", &bin)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 8},
            {"buffer": 0, "byteOffset": 44, "byteLength": 32}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC4"}
        ],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0},
            "targets": [{"POSITION": 0}, {"POSITION": 0}]
        }]}],
        "nodes": [{"mesh": 0, "skin": 0}, {"children": [2]}, {"children": [3]}, {}],
        "skins": [{"joints": [1, 2, 3]}],
        "animations": [{"samplers": [{"input": 1, "output": 2}],
                        "channels": [{"sampler": 0, "target": {"node": 3, "path": "rotation"}}]}],
        "scenes": [{"nodes": [0, 1]}]
    })
}

fn load(doc: &Value, options: &LoadOptions) -> Result<GltfAsset, Error> {
    GltfAsset::from_slice(&serde_json::to_vec(doc).unwrap(), options)
}

/// `doc` fails under `tight` naming `path` and `option`, and loads under `raised`.
fn check_limit(doc: &Value, tight: LoadOptions, raised: LoadOptions, path: &str, option: &str) {
    let e = load(doc, &tight).expect_err(option);
    assert_eq!(e.element_path(), Some(path), "{e}");
    let text = e.to_string();
    assert!(text.contains(&format!("LoadOptions::{option}")), "{text}");
    load(doc, &raised).unwrap_or_else(|e| panic!("{option} raised: {e}"));
}

#[test]
fn the_document_loads_with_default_limits() {
    let asset = load(&document(), &LoadOptions::default()).unwrap();
    assert_eq!(asset.nodes.len(), 4);
    assert_eq!(asset.skins[0].joints.len(), 3);
}

#[test]
fn max_nodes() {
    let o = |max_nodes| LoadOptions {
        max_nodes,
        ..LoadOptions::default()
    };
    check_limit(&document(), o(3), o(4), "nodes", "max_nodes");
}

#[test]
fn max_hierarchy_depth() {
    // Nodes 1 → 2 → 3 are three deep; node 3 is the first past a limit of 2.
    let o = |max_hierarchy_depth| LoadOptions {
        max_hierarchy_depth,
        ..LoadOptions::default()
    };
    check_limit(&document(), o(2), o(3), "nodes[3]", "max_hierarchy_depth");
}

#[test]
fn max_joints_per_skin() {
    let o = |max_joints_per_skin| LoadOptions {
        max_joints_per_skin,
        ..LoadOptions::default()
    };
    check_limit(
        &document(),
        o(2),
        o(3),
        "skins[0].joints",
        "max_joints_per_skin",
    );
}

#[test]
fn max_keyframes() {
    let o = |max_keyframes| LoadOptions {
        max_keyframes,
        ..LoadOptions::default()
    };
    check_limit(
        &document(),
        o(1),
        o(2),
        "animations[0].samplers[0].input",
        "max_keyframes",
    );
}

#[test]
fn max_morph_targets() {
    let o = |max_morph_targets| LoadOptions {
        max_morph_targets,
        ..LoadOptions::default()
    };
    check_limit(
        &document(),
        o(1),
        o(2),
        "meshes[0].primitives[0].targets",
        "max_morph_targets",
    );
}

/// The 33 bytes of a PNG's signature and IHDR chunk declaring `width` × `height` RGBA pixels:
/// all a header reader needs.
fn png_header(width: u32, height: u32) -> Vec<u8> {
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(b"IHDR");
    png.extend(width.to_be_bytes());
    png.extend(height.to_be_bytes());
    png.extend([8, 6, 0, 0, 0]);
    png.extend([0; 4]); // CRC, not checked by header readers
    png
}

#[test]
fn max_image_pixels() {
    let mut doc = document();
    doc["images"] = json!([{"uri": data_uri("image/png", &png_header(100, 30))}]);
    let o = |max_image_pixels| LoadOptions {
        max_image_pixels,
        ..LoadOptions::default()
    };
    check_limit(&doc, o(2_999), o(3_000), "images[0]", "max_image_pixels");
    // The default (16,384²) refuses a 60,000 × 60,000 header, as in ../shared/hostile.
    doc["images"] = json!([{"uri": data_uri("image/png", &png_header(60_000, 60_000))}]);
    let e = load(&doc, &LoadOptions::default()).unwrap_err();
    assert_eq!(e.element_path(), Some("images[0]"), "{e}");
}

#[test]
fn max_decoded_bytes() {
    // 100,000 vertices of zeros (an accessor without bufferView): 1.2 MB decoded from a few
    // bytes of JSON.
    let mut doc = document();
    doc["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({"componentType": 5126, "count": 100_000, "type": "VEC3"}));
    doc["meshes"][0]["primitives"][0] = json!({"attributes": {"POSITION": 3}});
    let o = |max_decoded_bytes| LoadOptions {
        max_decoded_bytes: Some(max_decoded_bytes),
        ..LoadOptions::default()
    };
    check_limit(
        &doc,
        o(1_000_000),
        o(2_000_000),
        "accessors[3]",
        "max_decoded_bytes",
    );
}

#[test]
fn max_file_bytes() {
    let doc = document();
    let bytes = serde_json::to_vec(&doc).unwrap();
    let o = |max_file_bytes| LoadOptions {
        max_file_bytes,
        ..LoadOptions::default()
    };
    // Bytes handed to from_slice.
    check_limit(
        &doc,
        o(bytes.len() as u64 - 1),
        o(bytes.len() as u64),
        "(input)",
        "max_file_bytes",
    );
    // A file read by from_path.
    let dir = std::env::temp_dir().join(format!("sinew-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tri.gltf");
    std::fs::write(&path, &bytes).unwrap();
    let e = GltfAsset::from_path_with(&path, &o(100)).unwrap_err();
    assert!(e.to_string().contains("LoadOptions::max_file_bytes"), "{e}");
    assert!(GltfAsset::from_path_with(&path, &o(bytes.len() as u64)).is_ok());
    // An external buffer (padded to 4 KiB, larger than the .gltf) over the limit.
    let mut bin = bin();
    bin.resize(4096, 0);
    std::fs::write(dir.join("tri.bin"), &bin).unwrap();
    let mut external = doc.clone();
    external["buffers"][0] = json!({"byteLength": bin.len(), "uri": "tri.bin"});
    std::fs::write(&path, serde_json::to_vec(&external).unwrap()).unwrap();
    let e = GltfAsset::from_path_with(&path, &o(bin.len() as u64 - 1)).unwrap_err();
    assert_eq!(e.element_path(), Some("buffers[0]"), "{e}");
    assert!(e.to_string().contains("LoadOptions::max_file_bytes"), "{e}");
    assert!(GltfAsset::from_path_with(&path, &o(1 << 20)).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}
