//! These tests read the GLB back with their own minimal reader (JSON via `serde_json`,
//! bytes by hand) so they do not depend on the code that wrote it.
use super::demo_glb;
use glam::{Mat4, Quat, Vec3, Vec4};
use serde_json::Value;

struct Glb {
    json: Value,
    bin: Vec<u8>,
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

/// Splits the container, checking every length of the header and chunks.
fn parse(bytes: &[u8]) -> Glb {
    assert_eq!(&bytes[0..4], b"glTF");
    assert_eq!(u32_at(bytes, 4), 2);
    assert_eq!(u32_at(bytes, 8) as usize, bytes.len());
    let json_len = u32_at(bytes, 12) as usize;
    assert_eq!(&bytes[16..20], b"JSON");
    assert_eq!(json_len % 4, 0);
    let json_bytes = &bytes[20..20 + json_len];
    let bin_at = 20 + json_len;
    let bin_len = u32_at(bytes, bin_at) as usize;
    assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
    assert_eq!(bin_len % 4, 0);
    assert_eq!(bin_at + 8 + bin_len, bytes.len());
    let text_end = json_bytes.iter().rposition(|&b| b != b' ').unwrap() + 1;
    assert!(json_len - text_end < 4, "JSON padded with at most 3 spaces");
    Glb {
        json: serde_json::from_slice(json_bytes).unwrap(),
        bin: bytes[bin_at + 8..].to_vec(),
    }
}

fn components(kind: &str) -> usize {
    match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        other => panic!("unexpected accessor type {other}"),
    }
}

/// Raw little-endian components of accessor `index` (tightly packed, no stride).
fn raw(glb: &Glb, index: u64) -> (u64, usize, Vec<f64>) {
    let accessor = &glb.json["accessors"][index as usize];
    let view = &glb.json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    assert!(view.get("byteStride").is_none());
    let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize
        + accessor["byteOffset"].as_u64().unwrap_or(0) as usize;
    let n = components(accessor["type"].as_str().unwrap());
    let count = accessor["count"].as_u64().unwrap() as usize;
    let component = accessor["componentType"].as_u64().unwrap();
    let size = match component {
        5121 => 1,
        5123 => 2,
        5126 => 4,
        other => panic!("unexpected componentType {other}"),
    };
    let end = offset + count * n * size;
    let view_end = view["byteOffset"].as_u64().unwrap_or(0) as usize
        + view["byteLength"].as_u64().unwrap() as usize;
    assert!(end <= view_end, "accessor {index} overruns its bufferView");
    let bytes = &glb.bin[offset..end];
    let values = bytes
        .chunks_exact(size)
        .map(|c| match size {
            1 => f64::from(c[0]),
            2 => f64::from(u16::from_le_bytes([c[0], c[1]])),
            _ => f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        })
        .collect();
    (component, n, values)
}

fn floats(glb: &Glb, index: u64) -> Vec<Vec<f32>> {
    let (component, n, values) = raw(glb, index);
    assert_eq!(component, 5126, "accessor {index} is FLOAT");
    values
        .chunks_exact(n)
        .map(|c| c.iter().map(|&x| x as f32).collect())
        .collect()
}

fn uints(glb: &Glb, index: u64) -> Vec<Vec<u32>> {
    let (component, n, values) = raw(glb, index);
    assert_ne!(component, 5126, "accessor {index} is an integer accessor");
    values
        .chunks_exact(n)
        .map(|c| c.iter().map(|&x| x as u32).collect())
        .collect()
}

fn demo() -> Glb {
    parse(&demo_glb())
}

fn attribute(glb: &Glb, name: &str) -> u64 {
    glb.json["meshes"][0]["primitives"][0]["attributes"][name]
        .as_u64()
        .unwrap()
}

fn skin_joints(glb: &Glb) -> Vec<usize> {
    let joints = glb.json["skins"][0]["joints"].as_array().unwrap();
    joints
        .iter()
        .map(|j| j.as_u64().unwrap() as usize)
        .collect()
}

fn vec_or(node: &Value, key: &str, default: &[f32]) -> Vec<f32> {
    match node.get(key) {
        Some(v) => v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect(),
        None => default.to_vec(),
    }
}

/// Local matrix of node `i`, M = T·R·S (§3.5.3).
fn local(glb: &Glb, i: usize) -> Mat4 {
    let node = &glb.json["nodes"][i];
    assert!(node.get("matrix").is_none());
    let t = vec_or(node, "translation", &[0.0; 3]);
    let r = vec_or(node, "rotation", &[0.0, 0.0, 0.0, 1.0]);
    let s = vec_or(node, "scale", &[1.0; 3]);
    Mat4::from_scale_rotation_translation(
        Vec3::from_slice(&s),
        Quat::from_slice(&r),
        Vec3::from_slice(&t),
    )
}

fn parents(glb: &Glb) -> Vec<Option<usize>> {
    let nodes = glb.json["nodes"].as_array().unwrap();
    let mut parent = vec![None; nodes.len()];
    for (i, node) in nodes.iter().enumerate() {
        for c in node
            .get("children")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let c = c.as_u64().unwrap() as usize;
            assert!(parent[c].is_none(), "node {c} has two parents");
            parent[c] = Some(i);
        }
    }
    parent
}

fn global(glb: &Glb, parent: &[Option<usize>], i: usize) -> Mat4 {
    match parent[i] {
        Some(p) => global(glb, parent, p) * local(glb, i),
        None => local(glb, i),
    }
}

fn mesh_node(glb: &Glb) -> usize {
    let nodes = glb.json["nodes"].as_array().unwrap();
    nodes.iter().position(|n| n.get("mesh").is_some()).unwrap()
}

fn samplers(glb: &Glb) -> Vec<(String, Value, Value)> {
    let mut out = Vec::new();
    for animation in glb.json["animations"].as_array().unwrap() {
        let name = animation["name"].as_str().unwrap().to_owned();
        for channel in animation["channels"].as_array().unwrap() {
            let sampler = &animation["samplers"][channel["sampler"].as_u64().unwrap() as usize];
            out.push((name.clone(), channel.clone(), sampler.clone()));
        }
    }
    out
}

#[test]
fn gltf_crate_accepts_it_with_full_validation() {
    let bytes = demo_glb();
    let gltf = gltf::Gltf::from_slice(&bytes).expect("valid glTF");
    let skin = gltf.skins().next().unwrap();
    assert_eq!(skin.joints().count(), skin_joints(&demo()).len());
    assert_eq!(gltf.animations().count(), 2);
    assert_eq!(
        gltf.meshes()
            .next()
            .unwrap()
            .primitives()
            .next()
            .unwrap()
            .morph_targets()
            .count(),
        1
    );
    assert_eq!(gltf.default_scene().unwrap().name(), Some("Demo"));
    assert!(gltf.extensions_used().any(|e| e == "KHR_lights_punctual"));
    assert_eq!(gltf.lights().map(|l| l.count()), Some(2));
    assert_eq!(gltf.cameras().count(), 1);
}

#[test]
fn bytes_are_deterministic() {
    assert_eq!(demo_glb(), demo_glb());
}

#[test]
fn buffer_views_are_aligned_and_in_range() {
    let glb = demo();
    assert_eq!(
        glb.json["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
        glb.bin.len()
    );
    for view in glb.json["bufferViews"].as_array().unwrap() {
        let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        let length = view["byteLength"].as_u64().unwrap() as usize;
        assert_eq!(offset % 4, 0, "bufferView offset {offset} aligned to 4");
        assert!(offset + length <= glb.bin.len());
    }
    for i in 0..glb.json["accessors"].as_array().unwrap().len() {
        let _ = raw(&glb, i as u64); // asserts the accessor fits its view
    }
}

#[test]
fn has_enough_joints_and_vertices() {
    let glb = demo();
    let joints = skin_joints(&glb);
    assert!(joints.len() >= 16, "{} joints", joints.len());
    let vertices = floats(&glb, attribute(&glb, "POSITION")).len();
    assert!(vertices >= 2000, "{vertices} vertices");
    let ibm = glb.json["skins"][0]["inverseBindMatrices"]
        .as_u64()
        .unwrap();
    assert_eq!(floats(&glb, ibm).len(), joints.len());
    for name in [
        "NORMAL",
        "TANGENT",
        "TEXCOORD_0",
        "JOINTS_0",
        "WEIGHTS_0",
        "JOINTS_1",
        "WEIGHTS_1",
    ] {
        let count = glb.json["accessors"][attribute(&glb, name) as usize]["count"]
            .as_u64()
            .unwrap();
        assert_eq!(count as usize, vertices, "{name} count");
    }
    let indices = glb.json["meshes"][0]["primitives"][0]["indices"]
        .as_u64()
        .unwrap();
    let indices = uints(&glb, indices);
    assert_eq!(indices.len() % 3, 0);
    assert!(indices.iter().all(|i| (i[0] as usize) < vertices));
}

#[test]
fn inverse_bind_matrices_invert_the_rest_pose() {
    let glb = demo();
    let parent = parents(&glb);
    let ibm = glb.json["skins"][0]["inverseBindMatrices"]
        .as_u64()
        .unwrap();
    let ibm = floats(&glb, ibm);
    for (j, &node) in skin_joints(&glb).iter().enumerate() {
        assert_eq!(
            ibm[j][3..16].iter().step_by(4).collect::<Vec<_>>(),
            [&0.0, &0.0, &0.0, &1.0],
            "last row of IBM {j}"
        );
        let product = Mat4::from_cols_slice(&ibm[j]) * global(&glb, &parent, node);
        assert!(
            product.abs_diff_eq(Mat4::IDENTITY, 1e-5),
            "joint {j}: {product}"
        );
    }
}

#[test]
fn mesh_node_is_transformed_and_not_an_ancestor_of_the_joints() {
    let glb = demo();
    let parent = parents(&glb);
    let mesh = mesh_node(&glb);
    assert!(!local(&glb, mesh).abs_diff_eq(Mat4::IDENTITY, 1e-3));
    for &j in &skin_joints(&glb) {
        let mut at = Some(j);
        while let Some(n) = at {
            assert_ne!(n, mesh, "mesh node is an ancestor of joint node {j}");
            at = parent[n];
        }
    }
    // The skeleton root is an ancestor (or self) of every joint (§3.7.3.2).
    let skeleton = glb.json["skins"][0]["skeleton"].as_u64().unwrap() as usize;
    for &j in &skin_joints(&glb) {
        let mut at = Some(j);
        while at.is_some_and(|n| n != skeleton) {
            at = parent[at.unwrap()];
        }
        assert_eq!(at, Some(skeleton), "joint node {j} under the skeleton root");
    }
}

#[test]
fn skin_weights_are_normalised_and_in_range() {
    let glb = demo();
    let count = skin_joints(&glb).len() as u32;
    let joints: Vec<Vec<Vec<u32>>> = ["JOINTS_0", "JOINTS_1"]
        .iter()
        .map(|a| uints(&glb, attribute(&glb, a)))
        .collect();
    let weights: Vec<Vec<Vec<f32>>> = ["WEIGHTS_0", "WEIGHTS_1"]
        .iter()
        .map(|a| floats(&glb, attribute(&glb, a)))
        .collect();
    let mut beyond_four = 0;
    for v in 0..joints[0].len() {
        let mut sum = 0.0f64;
        let mut used = Vec::new();
        for set in 0..2 {
            for c in 0..4 {
                let (j, w) = (joints[set][v][c], weights[set][v][c]);
                assert!(j < count, "vertex {v} joint {j}");
                assert!((0.0..=1.0).contains(&w));
                sum += f64::from(w);
                if w > 0.0 {
                    assert!(!used.contains(&j), "vertex {v} uses joint {j} twice");
                    used.push(j);
                    beyond_four += usize::from(set == 1 && c == 0);
                }
            }
        }
        assert!((sum - 1.0).abs() <= 1e-6, "vertex {v} weights sum to {sum}");
    }
    assert!(beyond_four > 0, "some vertices use JOINTS_1/WEIGHTS_1");
}

#[test]
fn vertices_sit_near_their_heaviest_bone() {
    let glb = demo();
    let parent = parents(&glb);
    let nodes = skin_joints(&glb);
    let head = |n: usize| global(&glb, &parent, n).w_axis.truncate();
    // A joint's bone runs from it to its first child joint (a point for leaf joints).
    let bones: Vec<(Vec3, Vec3)> = nodes
        .iter()
        .map(|&n| {
            let child = glb.json["nodes"][n]["children"][0].as_u64();
            (head(n), child.map_or(head(n), |c| head(c as usize)))
        })
        .collect();
    let positions = floats(&glb, attribute(&glb, "POSITION"));
    let joints = uints(&glb, attribute(&glb, "JOINTS_0"));
    let weights = floats(&glb, attribute(&glb, "WEIGHTS_0"));
    for v in 0..positions.len() {
        let heaviest = (0..4)
            .max_by(|&a, &b| weights[v][a].total_cmp(&weights[v][b]))
            .unwrap();
        let (a, b) = bones[joints[v][heaviest] as usize];
        let p = Vec3::from_slice(&positions[v]);
        let t = if a == b {
            0.0
        } else {
            ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0)
        };
        let distance = p.distance(a + (b - a) * t);
        assert!(
            distance < 0.35,
            "vertex {v} at {p} is {distance} m from its bone {:?} (joint {:?} {:?})",
            (a, b),
            joints[v],
            weights[v]
        );
    }
}

#[test]
fn normals_and_tangents_are_unit() {
    let glb = demo();
    let normals = floats(&glb, attribute(&glb, "NORMAL"));
    let tangents = floats(&glb, attribute(&glb, "TANGENT"));
    for (n, t) in normals.iter().zip(&tangents) {
        let n = Vec3::from_slice(n);
        let t = Vec4::from_slice(t);
        assert!((n.length() - 1.0).abs() < 1e-5, "normal {n}");
        assert!((t.truncate().length() - 1.0).abs() < 1e-5, "tangent {t}");
        assert!(t.w == 1.0 || t.w == -1.0);
        assert!(
            n.dot(t.truncate()).abs() < 1e-4,
            "tangent {t} not orthogonal to {n}"
        );
    }
}

#[test]
fn position_bounds_match_the_data() {
    let glb = demo();
    let primitive = &glb.json["meshes"][0]["primitives"][0];
    let target = primitive["targets"][0]["POSITION"].as_u64().unwrap();
    for index in [attribute(&glb, "POSITION"), target] {
        let accessor = &glb.json["accessors"][index as usize];
        let data = floats(&glb, index);
        for c in 0..3 {
            let min = data.iter().map(|p| p[c]).fold(f32::INFINITY, f32::min);
            let max = data.iter().map(|p| p[c]).fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(accessor["min"][c].as_f64().unwrap() as f32, min);
            assert_eq!(accessor["max"][c].as_f64().unwrap() as f32, max);
        }
    }
    let height = floats(&glb, attribute(&glb, "POSITION"))
        .iter()
        .map(|p| p[1])
        .fold(0.0, f32::max);
    assert!((1.7..2.1).contains(&height), "creature is {height} m tall");
}

#[test]
fn morph_target_moves_part_of_the_mesh() {
    let glb = demo();
    let primitive = &glb.json["meshes"][0]["primitives"][0];
    let deltas = floats(&glb, primitive["targets"][0]["POSITION"].as_u64().unwrap());
    let normals = floats(&glb, primitive["targets"][0]["NORMAL"].as_u64().unwrap());
    let moved = deltas
        .iter()
        .filter(|d| Vec3::from_slice(d).length() > 1e-4)
        .count();
    assert!(
        moved > 100 && moved < deltas.len() / 2,
        "{moved} of {} vertices move",
        deltas.len()
    );
    assert!(normals.iter().any(|d| Vec3::from_slice(d).length() > 1e-3));
    let base = floats(&glb, attribute(&glb, "NORMAL"));
    for (n, d) in base.iter().zip(&normals) {
        let morphed = Vec3::from_slice(n) + Vec3::from_slice(d);
        assert!(
            (morphed.length() - 1.0).abs() < 1e-4,
            "full-weight normal stays unit"
        );
    }
    assert_eq!(
        glb.json["meshes"][0]["weights"].as_array().unwrap().len(),
        1
    );
}

#[test]
fn clips_use_every_interpolation_and_a_weights_channel() {
    let glb = demo();
    let mesh = mesh_node(&glb);
    let mut interpolations = std::collections::BTreeSet::new();
    let mut weights_on_mesh = 0;
    for (_, channel, sampler) in samplers(&glb) {
        interpolations.insert(
            sampler["interpolation"]
                .as_str()
                .unwrap_or("LINEAR")
                .to_owned(),
        );
        if channel["target"]["path"] == "weights" {
            assert_eq!(channel["target"]["node"].as_u64().unwrap() as usize, mesh);
            weights_on_mesh += 1;
        }
    }
    assert_eq!(
        interpolations.into_iter().collect::<Vec<_>>(),
        ["CUBICSPLINE", "LINEAR", "STEP"]
    );
    assert!(weights_on_mesh > 0);
}

#[test]
fn samplers_are_well_formed() {
    let glb = demo();
    let targets = glb.json["meshes"][0]["primitives"][0]["targets"]
        .as_array()
        .unwrap()
        .len();
    let mut durations = std::collections::BTreeMap::<String, f32>::new();
    for (clip, channel, sampler) in samplers(&glb) {
        let input_index = sampler["input"].as_u64().unwrap();
        let input: Vec<f32> = floats(&glb, input_index)
            .into_iter()
            .map(|k| k[0])
            .collect();
        assert_eq!(input[0], 0.0);
        assert!(
            input.windows(2).all(|w| w[0] < w[1]),
            "input strictly increasing"
        );
        let accessor = &glb.json["accessors"][input_index as usize];
        assert_eq!(accessor["min"][0].as_f64().unwrap() as f32, input[0]);
        assert_eq!(
            accessor["max"][0].as_f64().unwrap() as f32,
            *input.last().unwrap()
        );
        let d = durations.entry(clip).or_default();
        *d = d.max(*input.last().unwrap());

        let output = floats(&glb, sampler["output"].as_u64().unwrap());
        let path = channel["target"]["path"].as_str().unwrap();
        let per_key = if path == "weights" { targets } else { 1 };
        let cubic = sampler["interpolation"] == "CUBICSPLINE";
        let spline = if cubic { 3 } else { 1 };
        assert_eq!(
            output.len(),
            input.len() * per_key * spline,
            "{path} output count"
        );
        let width = match path {
            "rotation" => 4,
            "weights" => 1,
            _ => 3,
        };
        assert!(output.iter().all(|o| o.len() == width));
        if path == "rotation" {
            for q in &output {
                assert!(
                    (Vec4::from_slice(q).length() - 1.0).abs() < 1e-5,
                    "unit quaternion"
                );
            }
        }
        if cubic {
            check_spline_tangents(&input, &output);
        }
    }
    assert_eq!(durations.len(), 2);
    for (clip, duration) in durations {
        assert!((1.0..=3.0).contains(&duration), "{clip} lasts {duration} s");
    }
}

/// Skins the mesh with the spec's joint matrices,
/// `inverse(global(mesh node)) · global(joint) · IBM` (§3.7.3), with the Walk clip's
/// values at each of its rotation key times, and checks the creature stays on its feet:
/// nothing sinks below the floor or flies off.
#[test]
fn walk_keys_keep_the_creature_on_the_floor() {
    let glb = demo();
    let parent = parents(&glb);
    let mesh = mesh_node(&glb);
    let joints = skin_joints(&glb);
    let ibm = floats(
        &glb,
        glb.json["skins"][0]["inverseBindMatrices"]
            .as_u64()
            .unwrap(),
    );
    let positions = floats(&glb, attribute(&glb, "POSITION"));
    let sets: Vec<_> = [("JOINTS_0", "WEIGHTS_0"), ("JOINTS_1", "WEIGHTS_1")]
        .iter()
        .map(|(j, w)| {
            (
                uints(&glb, attribute(&glb, j)),
                floats(&glb, attribute(&glb, w)),
            )
        })
        .collect();
    let walk = samplers(&glb)
        .into_iter()
        .filter(|s| s.0 == "Walk")
        .collect::<Vec<_>>();
    let rotation_input = walk
        .iter()
        .find(|s| s.1["target"]["path"] == "rotation")
        .unwrap()
        .2["input"]
        .as_u64()
        .unwrap();
    for key in floats(&glb, rotation_input) {
        let mut doc = glb.json.clone();
        for (_, channel, sampler) in &walk {
            let path = channel["target"]["path"].as_str().unwrap();
            let input = floats(&glb, sampler["input"].as_u64().unwrap());
            let Some(k) = input.iter().position(|t| t[0] == key[0]) else {
                continue;
            };
            let output = floats(&glb, sampler["output"].as_u64().unwrap());
            let value = if sampler["interpolation"] == "CUBICSPLINE" {
                &output[3 * k + 1]
            } else {
                &output[k]
            };
            if path != "weights" {
                let node = channel["target"]["node"].as_u64().unwrap() as usize;
                doc["nodes"][node][path] = serde_json::json!(value);
            }
        }
        let posed = Glb {
            json: doc,
            bin: glb.bin.clone(),
        };
        let mesh_inverse = global(&posed, &parent, mesh).inverse();
        let joint_matrices: Vec<Mat4> = joints
            .iter()
            .enumerate()
            .map(|(j, &n)| {
                mesh_inverse * global(&posed, &parent, n) * Mat4::from_cols_slice(&ibm[j])
            })
            .collect();
        let world = global(&posed, &parent, mesh);
        let (mut low, mut high) = (f32::INFINITY, f32::NEG_INFINITY);
        for (v, p) in positions.iter().enumerate() {
            let mut skin = Mat4::ZERO;
            for (js, ws) in &sets {
                for c in 0..4 {
                    skin += joint_matrices[js[v][c] as usize] * ws[v][c];
                }
            }
            let y = (world * skin).transform_point3(Vec3::from_slice(p)).y;
            (low, high) = (low.min(y), high.max(y));
        }
        assert!(
            low > -0.08 && low < 0.1,
            "at {} s the lowest vertex is at {low} m",
            key[0]
        );
        assert!(
            high < 2.1,
            "at {} s the highest vertex is at {high} m",
            key[0]
        );
    }
}

/// With the [in-tangent, value, out-tangent] layout (Appendix C), each tangent agrees
/// with the central-difference slope of the neighbouring values, to within a quarter of
/// the largest tangent (the keys are a sixth of a period apart or closer).
fn check_spline_tangents(input: &[f32], output: &[Vec<f32>]) {
    let mut moving = 0;
    for c in 0..output[0].len() {
        let column: Vec<f32> = output.iter().map(|element| element[c]).collect();
        let (tangents_in, values, tangents_out) = (
            column.iter().step_by(3),
            &column[1..].iter().step_by(3).copied().collect::<Vec<f32>>(),
            column[2..].iter().step_by(3),
        );
        let tangents: Vec<(f32, f32)> = tangents_in.copied().zip(tangents_out.copied()).collect();
        let scale = tangents
            .iter()
            .fold(0.0f32, |m, t| m.max(t.0.abs()).max(t.1.abs()));
        moving += usize::from(scale > 0.0);
        for k in 1..input.len() - 1 {
            let slope = (values[k + 1] - values[k - 1]) / (input[k + 1] - input[k - 1]);
            for tangent in [tangents[k].0, tangents[k].1] {
                assert!(
                    (tangent - slope).abs() <= 0.25 * scale + 1e-4,
                    "tangent {tangent} vs slope {slope}"
                );
            }
        }
    }
    assert!(moving > 0, "a spline that moves");
}
