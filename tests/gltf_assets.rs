//! Every model under `../shared/assets` loads, and what the loader decoded matches values
//! computed here independently from the raw JSON and bytes.

mod common;

use std::path::Path;

use base64::Engine as _;
use serde_json::Value;
use sinew::gltf::GltfAsset;
use sinew::scene::{GltfNode, SkinBinding, TargetPath};

/// The raw document and its buffers, read without the loader.
struct Raw {
    json: Value,
    buffers: Vec<Vec<u8>>,
}

fn read_raw(path: &Path) -> Raw {
    let bytes = std::fs::read(path).unwrap();
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        let json_len = u32_at(12);
        let json = bytes[20..20 + json_len].to_vec();
        let bin_at = 20 + json_len;
        let bin = (bin_at + 8 <= bytes.len()).then(|| {
            let len = u32_at(bin_at);
            bytes[bin_at + 8..bin_at + 8 + len].to_vec()
        });
        (json, bin)
    } else {
        (bytes, None)
    };
    let json: Value = serde_json::from_slice(&json_bytes).unwrap();
    let mut buffers = Vec::new();
    for b in json["buffers"].as_array().into_iter().flatten() {
        let data = match b["uri"].as_str() {
            None => bin.clone().unwrap(),
            Some(uri) if uri.starts_with("data:") => {
                let payload = &uri[uri.find(',').unwrap() + 1..];
                base64::engine::general_purpose::STANDARD
                    .decode(payload)
                    .unwrap()
            }
            Some(uri) => {
                std::fs::read(path.parent().unwrap().join(uri.replace("%20", " "))).unwrap()
            }
        };
        buffers.push(data);
    }
    Raw { json, buffers }
}

/// Reads component `k` of element `e` the slow, obvious way (glTF 2.0 §3.6.2).
fn reference_accessor(raw: &Raw, index: usize) -> Vec<f32> {
    let a = &raw.json["accessors"][index];
    let count = a["count"].as_u64().unwrap() as usize;
    let ct = a["componentType"].as_u64().unwrap();
    let normalized = a["normalized"].as_bool().unwrap_or(false);
    let (n, cols): (usize, usize) = match a["type"].as_str().unwrap() {
        "SCALAR" => (1, 0),
        "VEC2" => (2, 0),
        "VEC3" => (3, 0),
        "VEC4" => (4, 0),
        "MAT2" => (4, 2),
        "MAT3" => (9, 3),
        "MAT4" => (16, 4),
        t => panic!("{t}"),
    };
    let size = match ct {
        5120 | 5121 => 1,
        5122 | 5123 => 2,
        _ => 4,
    };
    let comp_offset = |k: usize| -> usize {
        match n.checked_div(cols) {
            None => k * size,
            Some(rows) => {
                let col_bytes = (rows * size).div_ceil(4) * 4;
                (k / rows) * col_bytes + (k % rows) * size
            }
        }
    };
    let element = if cols == 0 {
        n * size
    } else {
        comp_offset(n - 1) + size
    };
    let element = if cols == 0 {
        element
    } else {
        element.div_ceil(4) * 4
    };
    let read = |buf: &[u8], at: usize| -> f32 {
        let b = &buf[at..];
        let raw_int = |v: f64, max: f64| if normalized { (v / max).max(-1.0) } else { v };
        (match ct {
            5120 => raw_int(b[0] as i8 as f64, 127.0),
            5121 => raw_int(b[0] as f64, 255.0),
            5122 => raw_int(i16::from_le_bytes([b[0], b[1]]) as f64, 32767.0),
            5123 => raw_int(u16::from_le_bytes([b[0], b[1]]) as f64, 65535.0),
            5125 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            _ => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
        }) as f32
    };
    let view_of = |v: &Value| {
        let view = &raw.json["bufferViews"][v.as_u64().unwrap() as usize];
        let buf = &raw.buffers[view["buffer"].as_u64().unwrap() as usize];
        let off = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        (buf, off, view["byteStride"].as_u64().map(|s| s as usize))
    };
    let mut out = vec![0.0f32; count * n];
    if !a["bufferView"].is_null() {
        let (buf, off, stride) = view_of(&a["bufferView"]);
        let stride = stride.unwrap_or(element);
        let base = off + a["byteOffset"].as_u64().unwrap_or(0) as usize;
        for e in 0..count {
            for k in 0..n {
                out[e * n + k] = read(buf, base + e * stride + comp_offset(k));
            }
        }
    }
    if let Some(s) = a.get("sparse") {
        let sc = s["count"].as_u64().unwrap() as usize;
        let (ibuf, ioff, _) = view_of(&s["indices"]["bufferView"]);
        let ioff = ioff + s["indices"]["byteOffset"].as_u64().unwrap_or(0) as usize;
        let (vbuf, voff, _) = view_of(&s["values"]["bufferView"]);
        let voff = voff + s["values"]["byteOffset"].as_u64().unwrap_or(0) as usize;
        for j in 0..sc {
            let target = match s["indices"]["componentType"].as_u64().unwrap() {
                5121 => ibuf[ioff + j] as usize,
                5123 => u16::from_le_bytes([ibuf[ioff + 2 * j], ibuf[ioff + 2 * j + 1]]) as usize,
                _ => u32::from_le_bytes(ibuf[ioff + 4 * j..ioff + 4 * j + 4].try_into().unwrap())
                    as usize,
            };
            for k in 0..n {
                out[target * n + k] = read(vbuf, voff + j * element + comp_offset(k));
            }
        }
    }
    out
}

fn assert_close(label: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{label}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-6 * w.abs().max(1.0),
            "{label}: element {i}: got {g}, want {w}"
        );
    }
}

fn len(v: &Value) -> usize {
    v.as_array().map_or(0, Vec::len)
}

#[derive(Default)]
struct Tally {
    accessors: usize,
    sparse: usize,
    normalized: usize,
}

/// One model's asset beside the reference reading of its file.
struct Model<'a> {
    name: &'a str,
    asset: &'a GltfAsset,
    raw: &'a Raw,
    j: &'a Value,
    tally: &'a mut Tally,
}

fn check_model(name: &str, path: &Path, tally: &mut Tally) {
    let asset = GltfAsset::from_path(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let raw = read_raw(path);
    let j = &raw.json;
    assert_eq!(asset.nodes.len(), len(&j["nodes"]), "{name}: nodes");
    assert_eq!(asset.meshes.len(), len(&j["meshes"]), "{name}: meshes");
    assert_eq!(asset.skins.len(), len(&j["skins"]), "{name}: skins");
    assert_eq!(asset.scenes.len(), len(&j["scenes"]), "{name}: scenes");
    assert_eq!(
        asset.animations.len(),
        len(&j["animations"]),
        "{name}: animations"
    );
    assert_eq!(
        asset.materials.len(),
        len(&j["materials"]),
        "{name}: materials"
    );
    let mut model = Model {
        name,
        asset: &asset,
        raw: &raw,
        j,
        tally,
    };
    model.check_meshes();
    model.check_skins();
    model.check_animations();
    model.check_spawn();
}

impl Model<'_> {
    /// Decoded values `got` against the reference reading of `accessor` (an index), counted.
    fn check(&mut self, label: String, got: &[f32], accessor: &Value) {
        let i = accessor.as_u64().unwrap() as usize;
        let a = &self.j["accessors"][i];
        self.tally.accessors += 1;
        self.tally.sparse += a.get("sparse").is_some() as usize;
        self.tally.normalized += a["normalized"].as_bool().unwrap_or(false) as usize;
        assert_close(
            &format!("{}: {label}", self.name),
            got,
            &reference_accessor(self.raw, i),
        );
    }

    /// Every attribute, index and morph target of every primitive.
    fn check_meshes(&mut self) {
        let (name, asset, j) = (self.name, self.asset, self.j);
        for (m, mesh) in asset.meshes.iter().enumerate() {
            let jm = &j["meshes"][m];
            assert_eq!(
                mesh.primitives.len(),
                len(&jm["primitives"]),
                "{name}: meshes[{m}]"
            );
            for (p, prim) in mesh.primitives.iter().enumerate() {
                let jp = &jm["primitives"][p];
                let at = &jp["attributes"];
                let label = |s: &str| format!("meshes[{m}].primitives[{p}].{s}");
                if !at["POSITION"].is_null() {
                    self.check(
                        label("POSITION"),
                        prim.positions.as_flattened(),
                        &at["POSITION"],
                    );
                }
                if let Some(n) = &prim.normals {
                    self.check(label("NORMAL"), n.as_flattened(), &at["NORMAL"]);
                }
                if let Some(t) = &prim.tangents {
                    self.check(label("TANGENT"), t.as_flattened(), &at["TANGENT"]);
                }
                for (s, uv) in prim.texcoords.iter().enumerate() {
                    self.check(
                        label(&format!("TEXCOORD_{s}")),
                        uv.as_flattened(),
                        &at[format!("TEXCOORD_{s}")],
                    );
                }
                for (s, w) in prim.weights.iter().enumerate() {
                    self.check(
                        label(&format!("WEIGHTS_{s}")),
                        w.as_flattened(),
                        &at[format!("WEIGHTS_{s}")],
                    );
                }
                for (s, js) in prim.joints.iter().enumerate() {
                    let as_f32: Vec<f32> = js.as_flattened().iter().map(|&x| x as f32).collect();
                    self.check(
                        label(&format!("JOINTS_{s}")),
                        &as_f32,
                        &at[format!("JOINTS_{s}")],
                    );
                }
                for (s, c) in prim.colors.iter().enumerate() {
                    let acc = &at[format!("COLOR_{s}")];
                    let vec3 = j["accessors"][acc.as_u64().unwrap() as usize]["type"] == "VEC3";
                    let flat: Vec<f32> = if vec3 {
                        c.iter().flat_map(|v| [v[0], v[1], v[2]]).collect()
                    } else {
                        c.as_flattened().to_vec()
                    };
                    self.check(label(&format!("COLOR_{s}")), &flat, acc);
                }
                if let Some(idx) = &prim.indices {
                    let f: Vec<f32> = idx.iter().map(|&x| x as f32).collect();
                    self.check(label("indices"), &f, &jp["indices"]);
                }
                assert_eq!(
                    prim.targets.len(),
                    len(&jp["targets"]),
                    "{name}: {}",
                    label("targets")
                );
                for (t, target) in prim.targets.iter().enumerate() {
                    if let Some(d) = &target.positions {
                        self.check(
                            label(&format!("targets[{t}].POSITION")),
                            d.as_flattened(),
                            &jp["targets"][t]["POSITION"],
                        );
                    }
                    if let Some(d) = &target.normals {
                        self.check(
                            label(&format!("targets[{t}].NORMAL")),
                            d.as_flattened(),
                            &jp["targets"][t]["NORMAL"],
                        );
                    }
                }
            }
        }
    }

    /// Every skin's joints and inverse bind matrices.
    fn check_skins(&mut self) {
        let (name, asset, j) = (self.name, self.asset, self.j);
        for (s, skin) in asset.skins.iter().enumerate() {
            let js = &j["skins"][s];
            assert_eq!(
                skin.joints.len(),
                len(&js["joints"]),
                "{name}: skins[{s}].joints"
            );
            if !js["inverseBindMatrices"].is_null() {
                let flat: Vec<f32> = skin
                    .inverse_bind_matrices
                    .iter()
                    .flat_map(|m| m.to_cols_array())
                    .collect();
                self.check(
                    format!("skins[{s}].inverseBindMatrices"),
                    &flat,
                    &js["inverseBindMatrices"],
                );
            }
        }
    }

    /// Every channel's target, interpolation, times and values, and every clip's duration.
    fn check_animations(&mut self) {
        let (name, asset, j, raw) = (self.name, self.asset, self.j, self.raw);
        for (a, clip) in asset.animations.iter().enumerate() {
            let ja = &j["animations"][a];
            let with_node: Vec<&Value> = ja["channels"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|c| !c["target"]["node"].is_null())
                .collect();
            assert_eq!(
                clip.channels.len(),
                with_node.len(),
                "{name}: animations[{a}] channels"
            );
            let mut duration = 0.0f32;
            for (c, (ch, jc)) in clip.channels.iter().zip(&with_node).enumerate() {
                assert_eq!(
                    ch.target_node as u64,
                    jc["target"]["node"].as_u64().unwrap()
                );
                assert_eq!(
                    ch.path.as_gltf_str(),
                    jc["target"]["path"].as_str().unwrap()
                );
                let sampler = &ja["samplers"][jc["sampler"].as_u64().unwrap() as usize];
                assert_eq!(
                    ch.interpolation.as_gltf_str(),
                    sampler["interpolation"].as_str().unwrap_or("LINEAR"),
                    "{name}: animations[{a}].channels[{c}]"
                );
                let times = clip.channel_times(ch);
                self.check(
                    format!("animations[{a}].channels[{c}] input"),
                    times,
                    &sampler["input"],
                );
                duration = duration.max(*times.last().unwrap());
                if ch.path == TargetPath::Rotation {
                    // The loader normalizes keyframe quaternions; compare directions.
                    let want =
                        reference_accessor(raw, sampler["output"].as_u64().unwrap() as usize);
                    let per_key = ch.elements_per_key();
                    for (e, (g, w)) in ch.values.chunks(4).zip(want.chunks(4)).enumerate() {
                        let wl = w.iter().map(|x| x * x).sum::<f32>().sqrt();
                        let scale = if per_key == 1 || e % 3 == 1 {
                            wl.max(f32::MIN_POSITIVE)
                        } else {
                            1.0
                        };
                        for k in 0..4 {
                            assert!(
                                (g[k] - w[k] / scale).abs() < 1e-5,
                                "{name}: animations[{a}].channels[{c}] key {e}"
                            );
                        }
                    }
                } else {
                    self.check(
                        format!("animations[{a}].channels[{c}] output"),
                        &ch.values,
                        &sampler["output"],
                    );
                }
            }
            assert_eq!(clip.duration, duration, "{name}: animations[{a}] duration");
        }
    }

    /// Spawning creates one entity per scene node, wired as in the file.
    fn check_spawn(&self) {
        let (name, asset) = (self.name, self.asset);
        let mut world = hecs::World::new();
        let instance = asset.spawn(&mut world).unwrap();
        let spawned = asset.scene_nodes(asset.default_scene).unwrap();
        assert_eq!(
            instance.entities().count(),
            spawned.len(),
            "{name}: spawned entities"
        );
        assert_eq!(world.len() as usize, spawned.len());
        for &n in spawned {
            let e = instance.entity(n).unwrap();
            assert_eq!(world.get::<&GltfNode>(e).unwrap().0, n);
            if let Ok(skin) = world.get::<&SkinBinding>(e) {
                for (k, &joint) in skin.joints.iter().enumerate() {
                    assert_eq!(
                        world.get::<&GltfNode>(joint).unwrap().0,
                        skin.skin.joints[k]
                    );
                }
            }
        }
        assert_eq!(instance.despawn(&mut world), spawned.len());
        assert_eq!(world.len(), 0);
    }
}

#[test]
fn every_model_loads_and_decodes_like_the_reference() {
    let models = common::all_models();
    let mut tally = Tally::default();
    for (name, path) in &models {
        check_model(name, path, &mut tally);
    }
    eprintln!(
        "{} models, {} accessors compared ({} sparse, {} normalized)",
        models.len(),
        tally.accessors,
        tally.sparse,
        tally.normalized
    );
}

/// Pseudo-random bytes (a fixed LCG), so that decoded values are not trivial patterns.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u8 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 56) as u8
    }
    fn f32(&mut self) -> f32 {
        (self.next() as f32 - 128.0) / 16.0
    }
}

/// The Khronos corpus has no sparse or normalized accessors, so this model has them all:
/// an interleaved view with byteStride, normalized BYTE normals, UNSIGNED_SHORT texcoords,
/// UNSIGNED_BYTE colours (VEC3) and weights, UNSIGNED_BYTE joints and indices, a sparse
/// POSITION over a base and a sparse morph target over zeros, normalized SHORT rotations
/// and normalized UNSIGNED_BYTE morph weights keyframes, in an external `.bin`.
#[test]
fn synthetic_sparse_and_normalized_model_decodes_like_the_reference() {
    let (bin, views) = synthetic_buffer();
    let doc = synthetic_document(bin.len(), views);
    let dir = std::env::temp_dir().join(format!("sinew-synthetic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("synthetic data.bin"), &bin).unwrap();
    let path = dir.join("synthetic.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let mut tally = Tally::default();
    check_model("synthetic", &path, &mut tally);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(
        (tally.sparse, tally.normalized),
        (2, 5),
        "accessors exercised"
    );
}

/// The synthetic model's buffer (pseudo-random values) and its bufferViews.
fn synthetic_buffer() -> (Vec<u8>, Vec<Value>) {
    let mut r = Lcg(7);
    let mut bin: Vec<u8> = Vec::new();
    let mark = |bin: &mut Vec<u8>| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        bin.len()
    };
    // view 0: 4 × (POSITION f32×3, NORMAL i8×3 normalized, pad), stride 16.
    let v0 = mark(&mut bin);
    for _ in 0..4 {
        for _ in 0..3 {
            bin.extend(r.f32().to_le_bytes());
        }
        bin.extend([r.next(), 0x80, r.next(), 0]); // 0x80 = −128 → −1 after clamping
    }
    let v1 = mark(&mut bin);
    for _ in 0..8 {
        bin.extend([r.next(), r.next()]);
    }
    let v2 = mark(&mut bin); // COLOR_0 u8 VEC3, byteStride 4
    for _ in 0..4 {
        bin.extend([r.next(), r.next(), r.next(), 0]);
    }
    let v3 = mark(&mut bin); // JOINTS_0: joints 0 and 1 only
    for _ in 0..4 {
        bin.extend([r.next() % 2, r.next() % 2, 0, 1]);
    }
    let v4 = mark(&mut bin);
    for _ in 0..4 {
        bin.extend([r.next(), r.next(), r.next(), r.next()]);
    }
    let v5 = mark(&mut bin);
    bin.extend([0, 1, 2, 0, 2, 3]);
    let v6 = mark(&mut bin);
    bin.extend(1u16.to_le_bytes());
    bin.extend(3u16.to_le_bytes());
    let v7 = mark(&mut bin);
    for _ in 0..6 {
        bin.extend(r.f32().to_le_bytes());
    }
    let v8 = mark(&mut bin);
    for j in 0..2 {
        let m = sinew::glam::Mat4::from_translation(sinew::glam::Vec3::new(0.0, -(j as f32), 0.0));
        for x in m.to_cols_array() {
            bin.extend(x.to_le_bytes());
        }
    }
    let v9 = mark(&mut bin);
    for t in [0.0f32, 0.5, 1.25] {
        bin.extend(t.to_le_bytes());
    }
    let v10 = mark(&mut bin);
    for _ in 0..12 {
        bin.extend((r.next() as i16 * 100 + 1).to_le_bytes());
    }
    let v11 = mark(&mut bin);
    bin.extend([r.next(), r.next(), 255]);
    let end = bin.len();
    let views = [
        (v0, v1 - v0, Some(16)),
        (v1, v2 - v1, None),
        (v2, v3 - v2, Some(4)),
        (v3, v4 - v3, None),
        (v4, v5 - v4, None),
        (v5, 6, None),
        (v6, 4, None),
        (v7, 24, None),
        (v8, 128, None),
        (v9, 12, None),
        (v10, 24, None),
        (v11, end - v11, None),
    ];
    let views: Vec<Value> = views
        .iter()
        .map(|&(o, l, s)| {
            let mut v = serde_json::json!({"buffer": 0, "byteOffset": o, "byteLength": l});
            if let Some(s) = s {
                v["byteStride"] = s.into();
            }
            v
        })
        .collect();
    (bin, views)
}

/// The synthetic model's document over a buffer of `byte_length` bytes with `views`, in the
/// external file `synthetic data.bin`.
fn synthetic_document(byte_length: usize, views: Vec<Value>) -> Value {
    let sparse = serde_json::json!({"count": 2, "indices": {"bufferView": 6, "componentType": 5123},
        "values": {"bufferView": 7}});
    serde_json::json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": byte_length, "uri": "synthetic%20data.bin"}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "sparse": sparse},
            {"bufferView": 0, "byteOffset": 12, "componentType": 5120, "normalized": true, "count": 4, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "normalized": true, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5121, "normalized": true, "count": 4, "type": "VEC3"},
            {"bufferView": 3, "componentType": 5121, "count": 4, "type": "VEC4"},
            {"bufferView": 4, "componentType": 5121, "normalized": true, "count": 4, "type": "VEC4"},
            {"bufferView": 5, "componentType": 5121, "count": 6, "type": "SCALAR"},
            {"componentType": 5126, "count": 4, "type": "VEC3", "sparse": sparse},
            {"bufferView": 8, "componentType": 5126, "count": 2, "type": "MAT4"},
            {"bufferView": 9, "componentType": 5126, "count": 3, "type": "SCALAR"},
            {"bufferView": 10, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC4"},
            {"bufferView": 11, "componentType": 5121, "normalized": true, "count": 3, "type": "SCALAR"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2,
            "COLOR_0": 3, "JOINTS_0": 4, "WEIGHTS_0": 5}, "indices": 6, "targets": [{"POSITION": 7}]}]}],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": 8}],
        "nodes": [{"mesh": 0, "skin": 0}, {"children": [2]}, {"translation": [0, 1, 0]}],
        "animations": [{"samplers": [{"input": 9, "output": 10}, {"input": 9, "output": 11, "interpolation": "STEP"}],
            "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}},
                         {"sampler": 1, "target": {"node": 0, "path": "weights"}}]}],
        "scenes": [{"nodes": [0, 1]}]
    })
}

/// Spawned rest-pose world matrices match `../shared/oracle`: every node of an oracle sample
/// that neither it nor an ancestor is moved by the sample's animation (all nodes of rest
/// samples) has the oracle's world matrix, and the spawned node set is the oracle's scene
/// (plus its `extraNodes`).
#[test]
fn rest_pose_world_matrices_match_the_oracle() {
    use sinew::scene::GlobalTransform;
    let mut compared = 0usize;
    for (name, path) in common::all_models() {
        let Some(oracle) = common::oracle_for(&name) else {
            return;
        };
        let asset = GltfAsset::from_path(&path).unwrap();
        let mut world = hecs::World::new();
        let instance = asset.spawn(&mut world).unwrap();
        let d = common::oracle_diagonal(&oracle).max(1.0);
        // TRS-animated nodes per animation index.
        let animated: Vec<Vec<usize>> = asset
            .animations
            .iter()
            .map(|clip| {
                clip.channels
                    .iter()
                    .filter(|c| c.path != TargetPath::Weights)
                    .map(|c| c.target_node)
                    .collect()
            })
            .collect();
        let moved = |anim: Option<usize>, mut n: usize| -> bool {
            let Some(a) = anim else { return false };
            loop {
                if animated[a].contains(&n) {
                    return true;
                }
                match asset.nodes[n].parent {
                    Some(p) => n = p,
                    None => return false,
                }
            }
        };
        for sample in oracle["samples"].as_array().unwrap() {
            let anim = sample["anim"].as_u64().map(|a| a as usize);
            let mut listed = Vec::new();
            for key in ["nodes", "extraNodes"] {
                for node in sample[key].as_array().into_iter().flatten() {
                    let n = node["index"].as_u64().unwrap() as usize;
                    listed.push(n);
                    let entity = instance
                        .entity(n)
                        .unwrap_or_else(|| panic!("{name}: node {n} not spawned"));
                    if moved(anim, n) {
                        continue;
                    }
                    let want = common::f32_array(&node["world"]);
                    let got = world
                        .get::<&GlobalTransform>(entity)
                        .unwrap()
                        .0
                        .to_mat4()
                        .to_cols_array();
                    for k in 0..16 {
                        assert!(
                            (got[k] - want[k]).abs() <= 1e-4 * d,
                            "{name}: node {n} world[{k}] = {}, oracle {}",
                            got[k],
                            want[k]
                        );
                    }
                    compared += 1;
                }
            }
            listed.sort_unstable();
            let mut spawned = asset.scene_nodes(asset.default_scene).unwrap().to_vec();
            spawned.sort_unstable();
            assert_eq!(listed, spawned, "{name}: spawned nodes");
        }
    }
    eprintln!("{compared} rest-pose world matrices compared");
    if common::oracle_dir().is_some() {
        assert!(compared > 0);
    }
}
