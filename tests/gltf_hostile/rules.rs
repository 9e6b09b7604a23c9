//! One hand-written file per validation rule: `gen.py`'s base file, and for each rule a
//! mutation of it that breaks the rule, with the element path its error must name.

use base64::Engine as _;
use serde_json::{json, Value};
use sinew::gltf::{Error, GltfAsset, LoadOptions};

/// The layout of `gen.py`'s base file: positions, u16 indices, 2 times, 2 quaternions.
pub(crate) fn base_bin() -> Vec<u8> {
    let mut bin = Vec::new();
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        bin.extend(v.to_le_bytes());
    }
    for i in [0u16, 1, 2, 0] {
        bin.extend(i.to_le_bytes());
    }
    for v in [0.0f32, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] {
        bin.extend(v.to_le_bytes());
    }
    bin
}

pub(crate) fn data_uri(bin: &[u8]) -> String {
    format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bin)
    )
}

pub(crate) fn base_doc(bin: &[u8]) -> Value {
    json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len(), "uri": data_uri(bin)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6},
            {"buffer": 0, "byteOffset": 44, "byteLength": 8},
            {"buffer": 0, "byteOffset": 52, "byteLength": 32}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "SCALAR"},
            {"bufferView": 3, "componentType": 5126, "count": 2, "type": "VEC4"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0}, {"children": [2]}, {}],
        "skins": [{"joints": [1, 2]}],
        "animations": [{"samplers": [{"input": 2, "output": 3}],
                        "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}]}],
        "scenes": [{"nodes": [0, 1]}],
        "scene": 0
    })
}

/// Appends `bytes` to the buffer as a new bufferView and adds an accessor over it; returns
/// the accessor's index.
pub(crate) fn append_accessor(
    d: &mut Value,
    b: &mut Vec<u8>,
    bytes: &[u8],
    component_type: u32,
    count: usize,
    kind: &str,
) -> usize {
    let at = b.len();
    b.extend_from_slice(bytes);
    d["buffers"][0]["byteLength"] = b.len().into();
    let views = d["bufferViews"].as_array_mut().unwrap();
    views.push(json!({"buffer": 0, "byteOffset": at, "byteLength": bytes.len()}));
    let view = views.len() - 1;
    let accessors = d["accessors"].as_array_mut().unwrap();
    accessors.push(
        json!({"bufferView": view, "componentType": component_type, "count": count, "type": kind}),
    );
    accessors.len() - 1
}

/// Gives primitive 0 of mesh 0 (three vertices) JOINTS_0 (unsigned bytes) and WEIGHTS_0
/// (floats), and node 0 skin 0.
pub(crate) fn add_skin_attributes(
    d: &mut Value,
    b: &mut Vec<u8>,
    joints: [u8; 12],
    weights: [f32; 12],
) {
    let weights: Vec<u8> = weights.iter().flat_map(|w| w.to_le_bytes()).collect();
    let joints = append_accessor(d, b, &joints, 5121, 3, "VEC4");
    let weights = append_accessor(d, b, &weights, 5126, 3, "VEC4");
    let attributes = &mut d["meshes"][0]["primitives"][0]["attributes"];
    attributes["JOINTS_0"] = joints.into();
    attributes["WEIGHTS_0"] = weights.into();
    d["nodes"][0]["skin"] = 0.into();
}

pub(crate) fn load_case(mutate: impl Fn(&mut Value, &mut Vec<u8>)) -> Result<GltfAsset, Error> {
    let mut bin = base_bin();
    let mut doc = base_doc(&bin);
    let base_uri = data_uri(&bin);
    mutate(&mut doc, &mut bin);
    if doc["buffers"][0]["uri"].as_str() == Some(&base_uri) {
        doc["buffers"][0]["uri"] = data_uri(&bin).into();
    }
    GltfAsset::from_slice(&serde_json::to_vec(&doc).unwrap(), &LoadOptions::default())
}

/// Breaks one rule of the base file (its document and buffer).
pub(crate) type Mutation = fn(&mut Value, &mut Vec<u8>);

/// A rule: its label, the element path its error names, the mutation that breaks it.
pub(crate) type Case = (&'static str, &'static str, Mutation);

/// Every rule, grouped as the loader checks them.
pub(crate) fn cases() -> Vec<Case> {
    [
        index_cases(),
        byte_range_cases(),
        semantic_cases(),
        node_graph_cases(),
        skin_cases(),
        animation_cases(),
        resource_cases(),
        document_cases(),
    ]
    .concat()
}

/// Indices out of range.
fn index_cases() -> Vec<Case> {
    vec![
        ("node mesh", "nodes[0].mesh", |d, _| {
            d["nodes"][0]["mesh"] = 5.into()
        }),
        ("node child", "nodes[1].children[0]", |d, _| {
            d["nodes"][1]["children"] = json!([9])
        }),
        ("node skin", "nodes[0].skin", |d, _| {
            d["nodes"][0]["skin"] = 3.into()
        }),
        ("node camera", "nodes[0].camera", |d, _| {
            d["nodes"][0]["camera"] = 0.into()
        }),
        ("scene node", "scenes[0].nodes[1]", |d, _| {
            d["scenes"][0]["nodes"] = json!([0, 7])
        }),
        ("default scene", "scene", |d, _| d["scene"] = 2.into()),
        (
            "attribute accessor",
            "meshes[0].primitives[0].attributes.NORMAL",
            |d, _| d["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 40.into(),
        ),
        (
            "primitive material",
            "meshes[0].primitives[0].material",
            |d, _| d["meshes"][0]["primitives"][0]["material"] = 0.into(),
        ),
        ("accessor view", "accessors[0].bufferView", |d, _| {
            d["accessors"][0]["bufferView"] = 4.into()
        }),
        ("view buffer", "bufferViews[0].buffer", |d, _| {
            d["bufferViews"][0]["buffer"] = 1.into()
        }),
        ("skin joint", "skins[0].joints[1]", |d, _| {
            d["skins"][0]["joints"] = json!([1, 3])
        }),
        ("skin skeleton", "skins[0].skeleton", |d, _| {
            d["skins"][0]["skeleton"] = 3.into()
        }),
        (
            "sampler input",
            "animations[0].samplers[0].input",
            |d, _| d["animations"][0]["samplers"][0]["input"] = 9.into(),
        ),
        (
            "channel sampler",
            "animations[0].channels[0].sampler",
            |d, _| d["animations"][0]["channels"][0]["sampler"] = 1.into(),
        ),
        (
            "channel node",
            "animations[0].channels[0].target.node",
            |d, _| d["animations"][0]["channels"][0]["target"]["node"] = 3.into(),
        ),
        ("texture source", "textures[0].source", |d, _| {
            d["textures"] = json!([{"source": 0}])
        }),
        (
            "material texture",
            "materials[0].pbrMetallicRoughness.baseColorTexture.index",
            |d, _| {
                d["materials"] =
                    json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}])
            },
        ),
        (
            "light",
            "nodes[0].extensions.KHR_lights_punctual.light",
            |d, _| d["nodes"][0]["extensions"] = json!({"KHR_lights_punctual": {"light": 0}}),
        ),
    ]
}

/// Byte ranges (overflow-safe).
fn byte_range_cases() -> Vec<Case> {
    vec![
        ("view past buffer", "bufferViews[3]", |d, _| {
            d["bufferViews"][3]["byteLength"] = 33.into()
        }),
        ("view offset overflow", "bufferViews[0]", |d, _| {
            d["bufferViews"][0]["byteOffset"] = json!(18446744073709551615u64)
        }),
        (
            "buffer shorter than byteLength",
            "buffers[0].byteLength",
            |d, _| d["buffers"][0]["byteLength"] = 85.into(),
        ),
        ("accessor past view", "accessors[3]", |d, _| {
            d["accessors"][3]["byteOffset"] = 4.into()
        }),
        ("accessor count wraps", "accessors[0].count", |d, _| {
            d["accessors"][0]["count"] = json!(1u64 << 62)
        }),
        ("accessor count 0", "accessors[0].count", |d, _| {
            d["accessors"][0]["count"] = 0.into()
        }),
        ("stride below element", "accessors[0]", |d, _| {
            d["bufferViews"][0]["byteStride"] = 8.into()
        }),
        (
            "stride not multiple of 4",
            "bufferViews[0].byteStride",
            |d, _| d["bufferViews"][0]["byteStride"] = 13.into(),
        ),
        ("normalized float", "accessors[0].normalized", |d, _| {
            d["accessors"][0]["normalized"] = true.into()
        }),
        (
            "sparse indices past view",
            "accessors[0].sparse.indices",
            |d, _| {
                d["accessors"][0]["sparse"] = json!({"count": 3, "indices": {"bufferView": 1, "componentType": 5125},
                "values": {"bufferView": 0}})
            },
        ),
        (
            "sparse values past view",
            "accessors[0].sparse.values",
            |d, _| {
                d["accessors"][0]["sparse"] = json!({"count": 2, "indices": {"bufferView": 1, "componentType": 5123},
                "values": {"bufferView": 2}})
            },
        ),
        (
            "sparse indices unsorted",
            "accessors[0].sparse.indices",
            |d, b| {
                b[36..40].copy_from_slice(&[2, 0, 1, 0]);
                d["accessors"][0]["sparse"] = json!({"count": 2, "indices": {"bufferView": 1, "componentType": 5123},
                "values": {"bufferView": 0}})
            },
        ),
        (
            "sparse index repeated",
            "accessors[0].sparse.indices",
            |d, b| {
                b[36..40].copy_from_slice(&[1, 0, 1, 0]);
                d["accessors"][0]["sparse"] = json!({"count": 2, "indices": {"bufferView": 1, "componentType": 5123},
                "values": {"bufferView": 0}})
            },
        ),
        (
            "sparse index past count",
            "accessors[2].sparse.indices",
            |d, b| {
                b[36..40].copy_from_slice(&[0, 0, 2, 0]);
                d["accessors"][2]["sparse"] = json!({"count": 2, "indices": {"bufferView": 1, "componentType": 5123},
                "values": {"bufferView": 2}})
            },
        ),
        (
            "sparse count above count",
            "accessors[2].sparse.count",
            |d, _| {
                d["accessors"][2]["sparse"] = json!({"count": 3, "indices": {"bufferView": 1, "componentType": 5123},
                "values": {"bufferView": 0}})
            },
        ),
        (
            "sparse index type",
            "accessors[2].sparse.indices.componentType",
            |d, _| {
                d["accessors"][2]["sparse"] = json!({"count": 1, "indices": {"bufferView": 1, "componentType": 5126},
                "values": {"bufferView": 2}})
            },
        ),
        ("zero-fill over budget", "accessors[0]", |d, _| {
            d["accessors"][0] = json!({"componentType": 5126, "count": 1u64 << 36, "type": "VEC3"})
        }),
    ]
}

/// Per-semantic types and counts.
fn semantic_cases() -> Vec<Case> {
    vec![
        ("index values", "meshes[0].primitives[0].indices", |_, b| {
            b[40] = 3
        }),
        ("indices type", "meshes[0].primitives[0].indices", |d, _| {
            d["accessors"][1]["componentType"] = 5122.into()
        }),
        (
            "position type",
            "meshes[0].primitives[0].attributes.POSITION",
            |d, _| d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 3.into(),
        ),
        (
            "attribute counts differ",
            "meshes[0].primitives[0].attributes.TEXCOORD_0",
            |d, _| {
                d["accessors"].as_array_mut().unwrap().push(
                    json!({"bufferView": 3, "componentType": 5126, "count": 2, "type": "VEC2"}),
                );
                d["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 4.into()
            },
        ),
        (
            "joints float",
            "meshes[0].primitives[0].attributes.JOINTS_0",
            |d, _| {
                d["accessors"].as_array_mut().unwrap().push(
                    json!({"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC4"}),
                );
                d["meshes"][0]["primitives"][0]["attributes"]["JOINTS_0"] = 4.into()
            },
        ),
        (
            "morph target count",
            "meshes[0].primitives[0].targets[0].POSITION",
            |d, _| d["meshes"][0]["primitives"][0]["targets"] = json!([{"POSITION": 2}]),
        ),
        ("primitive mode", "meshes[0].primitives[0].mode", |d, _| {
            d["meshes"][0]["primitives"][0]["mode"] = 7.into()
        }),
        (
            "joint index past skin",
            "meshes[0].primitives[0].attributes.JOINTS_0",
            |d, b| {
                // Vertex 0 uses joint 5.
                let joints = [0, 5, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0];
                let weights = [0.5, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
                add_skin_attributes(d, b, joints, weights);
            },
        ),
        (
            "negative weight",
            "meshes[0].primitives[0].attributes.WEIGHTS_0",
            |d, b| {
                let joints = [0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0];
                let weights = [1.5, -0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
                add_skin_attributes(d, b, joints, weights);
            },
        ),
    ]
}

/// The node graph: a forest.
fn node_graph_cases() -> Vec<Case> {
    vec![
        ("self child", "nodes[2].children[0]", |d, _| {
            d["nodes"][2]["children"] = json!([2])
        }),
        ("two parents", "nodes[1].children[0]", |d, _| {
            d["nodes"][0]["children"] = json!([2])
        }),
        ("cycle", "nodes[1].children", |d, _| {
            d["nodes"][2]["children"] = json!([1]);
            d["scenes"][0]["nodes"] = json!([0]);
        }),
        ("scene root is a child", "scenes[0].nodes[2]", |d, _| {
            d["scenes"][0]["nodes"] = json!([0, 1, 2])
        }),
        ("scene root twice", "scenes[0].nodes[1]", |d, _| {
            d["scenes"][0]["nodes"] = json!([0, 0])
        }),
    ]
}

/// Skins.
fn skin_cases() -> Vec<Case> {
    vec![
        ("ibm count", "skins[0].inverseBindMatrices", |d, b| {
            let ibm = append_accessor(d, b, &[0; 64 * 3], 5126, 3, "MAT4");
            d["skins"][0]["inverseBindMatrices"] = ibm.into();
        }),
        ("ibm type", "skins[0].inverseBindMatrices", |d, _| {
            d["skins"][0]["inverseBindMatrices"] = 3.into()
        }),
        ("empty skin", "skins[0].joints", |d, _| {
            d["skins"][0]["joints"] = json!([])
        }),
    ]
}

/// Animation samplers.
fn animation_cases() -> Vec<Case> {
    vec![
        (
            "input not increasing",
            "animations[0].samplers[0].input",
            |_, b| b[44..48].copy_from_slice(&2.0f32.to_le_bytes()),
        ),
        (
            "input equal keys",
            "animations[0].samplers[0].input",
            |_, b| b[44..48].copy_from_slice(&1.0f32.to_le_bytes()),
        ),
        ("input NaN", "animations[0].samplers[0].input", |_, b| {
            b[44..48].copy_from_slice(&f32::NAN.to_le_bytes())
        }),
        (
            "input infinite",
            "animations[0].samplers[0].input",
            |_, b| b[48..52].copy_from_slice(&f32::INFINITY.to_le_bytes()),
        ),
        ("input type", "animations[0].samplers[0].input", |d, _| {
            d["animations"][0]["samplers"][0]["input"] = 1.into()
        }),
        (
            "cubic output count",
            "animations[0].samplers[0].output",
            |d, _| d["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE".into(),
        ),
        (
            "linear output count",
            "animations[0].samplers[0].output",
            |d, _| d["accessors"][3]["count"] = 1.into(),
        ),
        (
            "translation output type",
            "animations[0].samplers[0].output",
            |d, _| d["animations"][0]["channels"][0]["target"]["path"] = "translation".into(),
        ),
        (
            "scale output type",
            "animations[0].samplers[0].output",
            |d, _| d["animations"][0]["channels"][0]["target"]["path"] = "scale".into(),
        ),
        (
            "rotation output type",
            "animations[0].samplers[0].output",
            |d, _| d["animations"][0]["samplers"][0]["output"] = 0.into(),
        ),
        (
            "weights output type",
            "animations[0].samplers[0].output",
            |d, _| {
                d["animations"][0]["channels"][0]["target"] = json!({"node": 0, "path": "weights"});
                d["meshes"][0]["primitives"][0]["targets"] = json!([{"POSITION": 0}]);
            },
        ),
        (
            "unknown path",
            "animations[0].channels[0].target.path",
            |d, _| d["animations"][0]["channels"][0]["target"]["path"] = "colour".into(),
        ),
        (
            "unknown interpolation",
            "animations[0].samplers[0].interpolation",
            |d, _| d["animations"][0]["samplers"][0]["interpolation"] = "SMOOTH".into(),
        ),
    ]
}

/// Resources.
fn resource_cases() -> Vec<Case> {
    vec![
        ("escaping uri", "buffers[0].uri", |d, _| {
            d["buffers"][0]["uri"] = "../x.bin".into()
        }),
        ("absolute uri", "buffers[0].uri", |d, _| {
            d["buffers"][0]["uri"] = "/etc/hostname".into()
        }),
        ("file uri", "buffers[0].uri", |d, _| {
            d["buffers"][0]["uri"] = "file:///etc/hostname".into()
        }),
        ("bad base64", "buffers[0].uri", |d, _| {
            d["buffers"][0]["uri"] = "data:;base64,@@@@".into()
        }),
        ("no resolver", "buffers[0].uri", |d, _| {
            d["buffers"][0]["uri"] = "x.bin".into()
        }),
        ("image without source", "images[0]", |d, _| {
            d["images"] = json!([{}])
        }),
    ]
}

/// The document.
fn document_cases() -> Vec<Case> {
    vec![
        ("version", "asset.version", |d, _| {
            d["asset"]["version"] = "1.0".into()
        }),
        ("wrong JSON type", "nodes[0].translation", |d, _| {
            d["nodes"][0]["translation"] = "up".into()
        }),
        ("wrong arity", "nodes[0].rotation", |d, _| {
            d["nodes"][0]["rotation"] = json!([0, 0, 1])
        }),
        ("required extension", "extensionsRequired", |d, _| {
            d["extensionsRequired"] = json!([
                "KHR_draco_mesh_compression",
                "KHR_mesh_quantization",
                "EXT_meshopt_compression"
            ])
        }),
    ]
}
