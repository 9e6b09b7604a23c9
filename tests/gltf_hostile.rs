//! Malformed input never panics: every file in `../shared/hostile` (and the larger ones its
//! `gen.py` makes), truncations and header bit flips of `Fox.glb`, and one hand-written file
//! per validation rule load correctly or give an `Err` naming the element.

mod common;

use serde_json::{json, Value};
use sinew::gltf::{Error, GltfAsset, LoadOptions};
use sinew::scene::GlobalTransform;

/// An `Err` must say which element (or, for JSON syntax, which line and column) is wrong.
fn assert_names_element(label: &str, e: &Error) {
    let text = e.to_string();
    match e {
        Error::Json(m) => assert!(m.contains("line"), "{label}: {text}"),
        _ => {
            let path = e
                .element_path()
                .unwrap_or_else(|| panic!("{label}: no element path: {text}"));
            assert!(
                !path.is_empty() && text.starts_with(path),
                "{label}: {text}"
            );
        }
    }
}

/// What the loader must do with each file in `../shared/hostile`: `None` loads, `Some(p)`
/// fails naming element `p` (from the file's `.report.json` description of the case).
fn expected(name: &str) -> Option<Option<&'static str>> {
    let p = match name {
        "ok_baseline"
        | "image_ok_file"
        | "image_missing_file"
        | "image_uri_bad_percent"
        | "position_u16"
        | "sparse_nobv_1e9_loop" => return Some(None),
        "accessor_offset_huge"
        | "count_huge_wrap"
        | "count_past_view"
        | "stride_small_used"
        | "sparse_nobv_huge" => "accessors[0]",
        "count_zero" => "accessors[0].count",
        // 60,000² pixels declared in its PNG header (LoadOptions::max_image_pixels).
        "image_png_huge_dims" => "images[0]",
        "indices_past_view" => "accessors[1]",
        "sparse_count_zero" => "accessors[2].sparse.count",
        "sparse_unsorted" => "accessors[4].sparse.indices",
        "anim_rotation_u32" | "anim_translation_vec4" => "animations[0].samplers[0].output",
        "anim_sampler_interp_invalid" => "animations[0].samplers[0].interpolation",
        "anim_target_node_oob" => "animations[0].channels[0].target.node",
        "anim_target_path_invalid" => "animations[0].channels[0].target.path",
        "buffer_abs_file"
        | "buffer_dev_zero"
        | "buffer_path_traversal"
        | "buffer_uri_bad_percent" => "buffers[1].uri",
        "color_vec2" => "meshes[0].primitives[0].attributes.COLOR_0",
        "joints_float" => "meshes[0].primitives[0].attributes.JOINTS_0",
        "position_vec2" => "meshes[0].primitives[0].attributes.POSITION",
        "texcoord_i16" => "meshes[0].primitives[0].attributes.TEXCOORD_0",
        "weights_i8" => "meshes[0].primitives[0].attributes.WEIGHTS_0",
        "index_oob_values" | "indices_float" => "meshes[0].primitives[0].indices",
        "glb_len_huge" | "glb_len_small" => "GLB header",
        "glb_bin_view_oob" | "image_view_past_buffer" => "bufferViews[4]",
        "view_offset_huge" | "view_past_buffer" => "bufferViews[0]",
        "node_dag_blowup" => "nodes[0].children[1]",
        "node_self_child" => "nodes[0].children[0]",
        _ => return None,
    };
    Some(Some(p))
}

#[test]
fn every_shared_hostile_file_loads_or_names_the_element() {
    let Some(dir) = common::hostile_dir() else {
        assert_ne!(
            std::env::var("SINEW_REQUIRE_SHARED").as_deref(),
            Ok("1"),
            "no ../shared/hostile"
        );
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("gltf" | "glb")))
        .collect();
    files.sort();
    assert!(files.len() >= 40, "{} hostile files", files.len());
    for path in files {
        let name = path.file_stem().unwrap().to_str().unwrap().to_owned();
        let result = GltfAsset::from_path(&path);
        match (expected(&name), &result) {
            (Some(None), Ok(asset)) => {
                let mut world = hecs::World::new();
                asset
                    .spawn(&mut world)
                    .unwrap_or_else(|e| panic!("{name}: spawn: {e}"));
                if name.starts_with("image_missing") || name.starts_with("image_uri_bad") {
                    assert!(
                        asset
                            .warnings
                            .iter()
                            .any(|w| w.starts_with("images[0].uri")),
                        "{name}: {:?}",
                        asset.warnings
                    );
                }
            }
            (Some(Some(p)), Err(e)) => {
                assert_names_element(&name, e);
                assert!(
                    e.element_path().is_some_and(|e| e.starts_with(p)),
                    "{name}: expected {p}: {e}"
                );
            }
            (None, Err(e)) => assert_names_element(&name, e),
            (None, Ok(_)) => {}
            (want, got) => panic!(
                "{name}: expected {want:?}, got {:?}",
                got.as_ref().map(|_| ()).map_err(|e| e.to_string())
            ),
        }
    }
}

fn baseline() -> Value {
    let dir = common::hostile_dir();
    match dir {
        Some(d) => {
            serde_json::from_slice(&std::fs::read(d.join("ok_baseline.gltf")).unwrap()).unwrap()
        }
        None => base_doc(&base_bin()),
    }
}

/// The three large cases of `gen.py`, built here: a 200,000-node chain (valid, and deeper
/// than the default hierarchy depth limit), and JSON
/// nested 100,000 deep in an unknown property and in `extras`.
#[test]
fn gen_py_large_cases_do_not_overflow_the_stack() {
    let base = baseline();
    // 200,000-node chain, each node 1 up from its parent.
    let n = 200_000usize;
    let mut doc = base.clone();
    let mut nodes: Vec<Value> = (0..n - 1)
        .map(|i| json!({"children": [i + 1], "translation": [0, 1, 0]}))
        .collect();
    nodes.push(json!({"mesh": 0, "translation": [0, 1, 0]}));
    doc["nodes"] = Value::Array(nodes);
    doc["scenes"] = json!([{"nodes": [0]}]);
    let bytes = serde_json::to_vec(&doc).unwrap();
    // Deeper than the default LoadOptions::max_hierarchy_depth (1,024) …
    let e = GltfAsset::from_slice(&bytes, &LoadOptions::default()).unwrap_err();
    assert_eq!(e.element_path(), Some("nodes[1024]"), "{e}");
    assert!(e.to_string().contains("max_hierarchy_depth"), "{e}");
    // … and loaded, spawned and propagated without recursion when the limit is raised.
    let options = LoadOptions {
        max_hierarchy_depth: n,
        ..LoadOptions::default()
    };
    let asset = GltfAsset::from_slice(&bytes, &options).unwrap();
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    assert_eq!(instance.entities().count(), n);
    let leaf = instance.entity(n - 1).unwrap();
    assert_eq!(
        world
            .get::<&GlobalTransform>(leaf)
            .unwrap()
            .0
            .translation()
            .y,
        n as f32
    );
    assert_eq!(instance.despawn(&mut world), n);

    let text = serde_json::to_string(&base).unwrap();
    let deep_unknown = format!(
        "{}, \"zzz\": {}{}}}",
        &text[..text.len() - 1],
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let deep_extras = text.replacen(
        "{\"mesh\":0}",
        &format!(
            "{{\"mesh\":0,\"extras\":{}1{}}}",
            "{\"a\":".repeat(100_000),
            "}".repeat(100_000)
        ),
        1,
    );
    assert!(
        deep_extras.len() > 500_000,
        "the extras replacement happened"
    );
    for (label, doc) in [("deep unknown", deep_unknown), ("deep extras", deep_extras)] {
        // serde_json's parser stops at 128 levels (its recursion limit) with an error
        // instead of recursing 100,000 deep.
        match GltfAsset::from_slice(doc.as_bytes(), &LoadOptions::default()) {
            Err(e @ Error::Json(_)) => {
                assert!(e.to_string().contains("recursion limit"), "{label}: {e}");
                assert_names_element(label, &e);
            }
            other => panic!("{label}: {:?}", other.map(|_| ())),
        }
        // The `gltf` crate's parser (used by the benchmark) survives it too.
        let _ = gltf::Gltf::from_slice(doc.as_bytes());
    }
}

fn fox() -> Option<Vec<u8>> {
    let assets = common::assets_dir()?;
    Some(std::fs::read(assets.join("khronos/Fox/glTF-Binary/Fox.glb")).unwrap())
}

#[test]
fn truncated_fox_glb_is_an_error_not_a_panic() {
    let Some(fox) = fox() else { return };
    GltfAsset::from_slice(&fox, &LoadOptions::default()).unwrap();
    for i in 0..64 {
        let k = i * fox.len() / 64;
        let cut = &fox[..k];
        let e = GltfAsset::from_slice(cut, &LoadOptions::default())
            .err()
            .unwrap_or_else(|| panic!("cut at {k} loaded"));
        assert_names_element(&format!("cut at {k}"), &e);
        // The same cut with the header's length patched to match, so that the chunk
        // headers themselves run past the end.
        if k >= 12 {
            let mut patched = cut.to_vec();
            patched[8..12].copy_from_slice(&(k as u32).to_le_bytes());
            let e = GltfAsset::from_slice(&patched, &LoadOptions::default())
                .err()
                .unwrap_or_else(|| panic!("patched cut at {k} loaded"));
            assert_names_element(&format!("patched cut at {k}"), &e);
        }
    }
}

#[test]
fn fox_glb_header_bit_flips_are_errors_or_loads() {
    let Some(fox) = fox() else { return };
    let json_len = u32::from_le_bytes(fox[12..16].try_into().unwrap()) as usize;
    let bin_header = 20 + json_len;
    // The 12-byte GLB header, the JSON chunk header and the BIN chunk header.
    let bytes: Vec<usize> = (0..20).chain(bin_header..bin_header + 8).collect();
    let mut errors = 0;
    for &at in &bytes {
        for bit in 0..8 {
            let mut flipped = fox.clone();
            flipped[at] ^= 1 << bit;
            match GltfAsset::from_slice(&flipped, &LoadOptions::default()) {
                Ok(asset) => {
                    let mut world = hecs::World::new();
                    asset.spawn(&mut world).unwrap();
                }
                Err(e) => {
                    errors += 1;
                    assert_names_element(&format!("byte {at} bit {bit}"), &e);
                }
            }
        }
    }
    // No header field of a GLB has a spare bit: every flip is caught.
    assert_eq!(errors, bytes.len() * 8, "flips that still loaded");
}

#[path = "gltf_hostile/rules.rs"]
mod rules;

use rules::{base_bin, base_doc, load_case};

#[test]
fn every_validation_rule_has_a_failing_file() {
    load_case(|_, _| {}).expect("the base file is valid");
    for (label, path, mutate) in rules::cases() {
        match load_case(mutate) {
            Ok(_) => panic!("{label}: loaded"),
            Err(e) => {
                assert_names_element(label, &e);
                assert_eq!(e.element_path(), Some(path), "{label}: {e}");
            }
        }
    }
}

#[test]
fn unsupported_required_extensions_are_listed() {
    let e = load_case(|d, _| {
        d["extensionsRequired"] = json!(["KHR_mesh_quantization", "EXT_a", "EXT_b"])
    })
    .unwrap_err();
    assert!(
        matches!(&e, Error::UnsupportedExtensions(v) if v == &["EXT_a", "EXT_b"]),
        "{e}"
    );
    assert!(e.to_string().contains("EXT_a, EXT_b"));
}

#[test]
fn accepted_oddities_give_warnings() {
    let asset = load_case(|d, _| {
        d["extensionsUsed"] = json!(["EXT_unknown"]);
        d["animations"][0]["channels"]
            .as_array_mut()
            .unwrap()
            .push(json!({"sampler": 0, "target": {"path": "rotation"}}));
        d["images"] = json!([{"uri": "missing.png"}]);
    })
    .unwrap();
    let w = asset.warnings.join("\n");
    assert!(w.contains("extensionsUsed: EXT_unknown"), "{w}");
    assert!(
        w.contains("animations[0].channels[1].target: no node"),
        "{w}"
    );
    assert!(w.contains("images[0].uri"), "{w}");
    assert_eq!(asset.animations[0].channels.len(), 1);
}

#[test]
fn out_of_scene_joints_are_spawned_and_bound() {
    // Node 0 is skinned to joints 1 and 2, but the scene lists only node 0.
    let asset = load_case(|d, _| {
        d["nodes"][0]["skin"] = 0.into();
        d["scenes"][0]["nodes"] = json!([0]);
    })
    .unwrap();
    assert!(
        asset
            .warnings
            .iter()
            .any(|w| w.contains("not in the scene")),
        "{:?}",
        asset.warnings
    );
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    assert_eq!(instance.entities().count(), 3);
    let skinned = instance.entity(0).unwrap();
    let binding = world.get::<&sinew::scene::SkinBinding>(skinned).unwrap();
    assert_eq!(
        binding.joints,
        vec![instance.entity(1).unwrap(), instance.entity(2).unwrap()]
    );
    assert_eq!(
        instance.roots.len(),
        2,
        "the joint chain's root is a root of the instance"
    );
}

/// Random single-byte changes anywhere in `Fox.glb` (JSON text, chunk headers, binary data)
/// and in a small `.gltf`: whatever they do, the loader returns and never panics.
#[test]
fn random_byte_mutations_never_panic() {
    let mut inputs = vec![serde_json::to_vec(&base_doc(&base_bin())).unwrap()];
    if let Some(fox) = fox() {
        inputs.push(fox);
    }
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let interesting = [
        b'0', b'9', b'-', b'[', b']', b'{', b'}', b'"', b',', b':', 0x00, 0xFF, b'e',
    ];
    let mut loaded = 0;
    for input in &inputs {
        // Mutate mostly the JSON part, where structure lives.
        let json_end = if input.starts_with(b"glTF") {
            20 + u32::from_le_bytes(input[12..16].try_into().unwrap()) as usize
        } else {
            input.len()
        };
        // SINEW_FUZZ_ROUNDS raises the count for a longer local run.
        let rounds: usize = std::env::var("SINEW_FUZZ_ROUNDS")
            .ok()
            .and_then(|r| r.parse().ok())
            .unwrap_or(600);
        for round in 0..rounds {
            let mut bytes = input.clone();
            for _ in 0..1 + round % 3 {
                let r = next() as usize;
                let at = if r.is_multiple_of(4) {
                    r / 4 % bytes.len()
                } else {
                    r / 4 % json_end
                };
                bytes[at] = if r.is_multiple_of(2) {
                    interesting[(r >> 8) % interesting.len()]
                } else {
                    (r >> 16) as u8
                };
            }
            if let Ok(asset) = GltfAsset::from_slice(&bytes, &LoadOptions::default()) {
                loaded += 1;
                let mut world = hecs::World::new();
                asset.spawn(&mut world).unwrap();
            }
        }
    }
    eprintln!("{loaded} mutated inputs loaded");
}

/// 20,000 scenes that all list the root of a 20,000-node chain: a few bytes of JSON per
/// scene must not cost a spawn plan of the whole chain per scene at load (4·10⁸ slots,
/// tens of GB).
#[test]
fn many_scenes_over_one_hierarchy_load_lazily() {
    let n = 20_000usize;
    let mut doc = base_doc(&base_bin());
    let nodes: Vec<Value> = (0..n)
        .map(|i| {
            if i + 1 < n {
                json!({"children": [i + 1]})
            } else {
                json!({})
            }
        })
        .collect();
    doc["nodes"] = Value::Array(nodes);
    doc["scenes"] = Value::Array(vec![json!({"nodes": [0]}); n]);
    doc["skins"] = json!([]);
    doc["animations"] = json!([]);
    let options = LoadOptions {
        max_hierarchy_depth: n,
        ..LoadOptions::default()
    };
    let asset = GltfAsset::from_slice(&serde_json::to_vec(&doc).unwrap(), &options).unwrap();
    let mut world = hecs::World::new();
    let instance = asset.spawn_scene(&mut world, n - 1).unwrap();
    assert_eq!(instance.entities().count(), n);
}

/// 20,000 nodes that all use one 20,000-joint skin: each spawn would allocate 20,000 joint
/// lists of 20,000 entities (3.2 GB) from a few hundred KB of JSON, so the load refuses.
#[test]
fn per_instance_data_is_bounded() {
    let n = 20_000usize;
    let mut doc = base_doc(&base_bin());
    doc["nodes"] = Value::Array(vec![json!({"mesh": 0, "skin": 0}); n]);
    doc["skins"] = json!([{"joints": (0..n).collect::<Vec<_>>()}]);
    doc["scenes"] = json!([{"nodes": (0..n).collect::<Vec<_>>()}]);
    doc["animations"] = json!([]);
    let e = GltfAsset::from_slice(&serde_json::to_vec(&doc).unwrap(), &LoadOptions::default())
        .unwrap_err();
    assert_eq!(e.element_path(), Some("nodes"), "{e}");
    // The same skin on one node is fine.
    doc["nodes"] = Value::Array(
        (0..n)
            .map(|i| {
                if i == 0 {
                    json!({"mesh": 0, "skin": 0})
                } else {
                    json!({})
                }
            })
            .collect(),
    );
    let asset =
        GltfAsset::from_slice(&serde_json::to_vec(&doc).unwrap(), &LoadOptions::default()).unwrap();
    let mut world = hecs::World::new();
    assert_eq!(asset.spawn(&mut world).unwrap().entities().count(), n);
}

// ---------------------------------------------------------------------------------------
// Panics that were reachable from input, each kept as a regression test.

/// A buffer or image `uri` whose fifth byte falls inside a multi-byte UTF-8 character used to
/// panic in the `data:` prefix check ("byte index 5 is not a char boundary").
#[test]
fn uris_with_multi_byte_characters_at_byte_five_load() {
    for name in ["模型.bin", "abcdé.bin", "data\u{e9}.bin"] {
        let served = name.to_owned();
        let bin = base_bin();
        let options = LoadOptions {
            resolver: Some(std::sync::Arc::new(move |uri: &str| {
                if uri == served {
                    Ok(base_bin())
                } else {
                    Err(format!("no {uri}"))
                }
            })),
            ..LoadOptions::default()
        };
        let mut doc = base_doc(&bin);
        doc["buffers"][0]["uri"] = name.into();
        let image = format!("{name}.png");
        doc["images"] = json!([{"uri": image}]);
        let asset = GltfAsset::from_slice(&serde_json::to_vec(&doc).unwrap(), &options)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(asset.meshes[0].primitives[0].positions.len(), 3, "{name}");
        assert!(
            asset
                .warnings
                .iter()
                .any(|w| w.starts_with("images[0].uri")),
            "{name}: the unserved image is a warning: {:?}",
            asset.warnings
        );
    }
}

/// A CUBICSPLINE rotation sampler whose input accessor has no bufferView and a count near
/// 2·10¹⁸: the number of values needed overflows `usize`, which used to panic (debug) or print
/// a wrapped number (release) while building the error message.
#[test]
fn cubicspline_output_count_overflow_is_reported_exactly() {
    let keys: u64 = 2_000_000_000_000_000_000;
    let mut doc = base_doc(&base_bin());
    doc["accessors"][2] = json!({"componentType": 5126, "count": keys, "type": "SCALAR"});
    doc["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE".into();
    let bytes = serde_json::to_vec(&doc).unwrap();
    // The keyframe limit refuses the count first …
    let e = GltfAsset::from_slice(&bytes, &LoadOptions::default()).unwrap_err();
    assert_eq!(
        e.element_path(),
        Some("animations[0].samplers[0].input"),
        "{e}"
    );
    // … and without it the output count check reports the overflowing product.
    let unlimited = LoadOptions {
        max_keyframes: usize::MAX,
        ..LoadOptions::default()
    };
    let e = GltfAsset::from_slice(&bytes, &unlimited).unwrap_err();
    assert_eq!(
        e.element_path(),
        Some("animations[0].samplers[0].output"),
        "{e}"
    );
    let need = keys as u128 * 3 * 4;
    assert!(e.to_string().contains(&format!("need {need}")), "{e}");
}
