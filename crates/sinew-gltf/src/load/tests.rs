use std::sync::Arc;

use base64::Engine as _;
use glam::{Mat4, Quat, Vec3};
use serde_json::{json, Value};
use sinew_scene::{
    Camera, GlobalTransform, Interpolation, Light, LocalMatrix, MeshBinding, MorphWeights, Name,
    Parent, Transform,
};

use crate::{GltfAsset, LoadOptions};

/// A document whose buffer 0 is `floats` as a data URI, with one view and one accessor
/// per `(offset, count, type)` span of it.
fn doc(floats: &[f32], spans: &[(usize, usize, &str)], rest: Value) -> Vec<u8> {
    let bin: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let width = |t: &str| match t {
        "SCALAR" => 1,
        "VEC3" => 3,
        "VEC4" => 4,
        _ => 16,
    };
    let mut d = json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": spans.iter().map(|&(o, c, t)| json!({"buffer": 0, "byteOffset": o * 4, "byteLength": c * width(t) * 4})).collect::<Vec<_>>(),
        "accessors": spans.iter().enumerate().map(|(i, &(_, c, t))| json!({"bufferView": i, "componentType": 5126, "count": c, "type": t})).collect::<Vec<_>>(),
    });
    for (k, v) in rest.as_object().unwrap() {
        d[k] = v.clone();
    }
    serde_json::to_vec(&d).unwrap()
}

fn load(bytes: &[u8]) -> GltfAsset {
    GltfAsset::from_slice(bytes, &LoadOptions::default()).unwrap()
}

#[test]
fn matrix_nodes_keep_their_matrix_and_globals_multiply_down() {
    let m = Mat4::from_cols_array(&[
        2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 2.0, 3.0, 1.0,
    ]);
    let bytes = doc(
        &[],
        &[],
        json!({
            "nodes": [{"matrix": m.to_cols_array(), "children": [1]}, {"translation": [1, 0, 0], "name": "child"}],
            "scenes": [{"nodes": [0]}]
        }),
    );
    let asset = load(&bytes);
    assert_eq!(
        asset.nodes[0].matrix,
        Some(m),
        "kept exactly (sheared, not decomposable)"
    );
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    let (root, child) = (inst.entity(0).unwrap(), inst.entity(1).unwrap());
    assert_eq!(world.get::<&LocalMatrix>(root).unwrap().0, m);
    assert!(world.get::<&LocalMatrix>(child).is_err());
    assert_eq!(world.get::<&Parent>(child).unwrap().0, root);
    assert_eq!(world.get::<&Name>(child).unwrap().0, "child");
    let want = m * Mat4::from_translation(Vec3::X);
    assert_eq!(
        world.get::<&GlobalTransform>(child).unwrap().0.to_mat4(),
        want
    );
}

/// A projective node matrix (not allowed by the spec) loads with a warning, and its
/// globals use the affine part, the only part an `Affine3x4` holds.
#[test]
fn matrix_with_a_projective_last_row_warns() {
    let mut m = Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0));
    m.x_axis.w = 0.5;
    let bytes = doc(
        &[],
        &[],
        json!({
            "nodes": [{"matrix": m.to_cols_array()}, {"matrix": Mat4::IDENTITY.to_cols_array()}],
            "scenes": [{"nodes": [0, 1]}]
        }),
    );
    let asset = load(&bytes);
    let warned: Vec<&String> = asset
        .warnings
        .iter()
        .filter(|w| w.contains(".matrix: last row is [0.5, 0.0, 0.0, 1.0]"))
        .collect();
    assert_eq!(warned.len(), 1, "{:?}", asset.warnings);
    assert!(warned[0].starts_with("nodes[0].matrix"), "{warned:?}");
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    let global = world
        .get::<&GlobalTransform>(inst.entity(0).unwrap())
        .unwrap()
        .0;
    assert_eq!(global.translation(), Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(global.to_mat4().row(3), glam::Vec4::W);
}

#[test]
fn animated_matrix_nodes_are_decomposed_with_a_warning() {
    let m = Transform {
        translation: Vec3::new(1.0, 2.0, 3.0),
        rotation: Quat::from_rotation_y(0.5),
        scale: Vec3::splat(2.0),
    }
    .compute_matrix();
    let bytes = doc(
        &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
        &[(0, 2, "SCALAR"), (2, 2, "VEC3")],
        json!({
            "nodes": [{"matrix": m.to_cols_array()}],
            "animations": [{"samplers": [{"input": 0, "output": 1}], "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}],
        }),
    );
    let asset = load(&bytes);
    assert_eq!(asset.nodes[0].matrix, None);
    assert!(asset.nodes[0]
        .transform
        .compute_matrix()
        .abs_diff_eq(m, 1e-5));
    assert!(asset
        .warnings
        .iter()
        .any(|w| w.starts_with("nodes[0]: has a matrix but is animated")));
    assert_eq!(asset.default_scene, None);
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    assert_eq!(inst.roots.len(), 1, "no scenes: every root node");
}

#[test]
fn morph_weights_come_from_node_then_mesh_then_zeros() {
    let floats = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let prim =
        json!({"attributes": {"POSITION": 0}, "targets": [{"POSITION": 0}, {"POSITION": 0}]});
    let bytes = doc(
        &floats,
        &[(0, 3, "VEC3")],
        json!({
            "meshes": [{"primitives": [prim], "weights": [0.25, 0.5]}, {"primitives": [prim]}],
            "nodes": [{"mesh": 0, "weights": [1.0, 0.0]}, {"mesh": 0}, {"mesh": 1}],
            "scenes": [{"nodes": [0, 1, 2]}]
        }),
    );
    let asset = load(&bytes);
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    let w = |n| {
        world
            .get::<&MorphWeights>(inst.entity(n).unwrap())
            .unwrap()
            .0
            .clone()
    };
    assert_eq!(
        (w(0), w(1), w(2)),
        (vec![1.0, 0.0], vec![0.25, 0.5], vec![0.0, 0.0])
    );
}

#[test]
fn cameras_and_lights_become_components() {
    let bytes = doc(
        &[],
        &[],
        json!({
            "extensionsUsed": ["KHR_lights_punctual"],
            "extensions": {"KHR_lights_punctual": {"lights": [{"type": "spot", "intensity": 3.0, "spot": {"outerConeAngle": 0.5}}]}},
            "cameras": [{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1}}],
            "nodes": [{"camera": 0}, {"extensions": {"KHR_lights_punctual": {"light": 0}}}],
            "scenes": [{"nodes": [0, 1]}]
        }),
    );
    let asset = load(&bytes);
    assert!(asset.warnings.is_empty(), "{:?}", asset.warnings);
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    assert_eq!(
        *world.get::<&Camera>(inst.entity(0).unwrap()).unwrap(),
        asset.cameras[0]
    );
    let light = world.get::<&Light>(inst.entity(1).unwrap()).unwrap();
    assert_eq!(light.intensity, 3.0);
    assert!(
        matches!(light.kind, sinew_scene::LightKind::Spot { outer_cone_angle, inner_cone_angle }
        if outer_cone_angle == 0.5 && inner_cone_angle == 0.0)
    );
}

#[test]
fn spawning_many_instances_shares_meshes_and_clips() {
    let asset = GltfAsset::demo();
    let mut world = hecs::World::new();
    let instances: Vec<_> = (0..1000)
        .map(|_| asset.spawn(&mut world).unwrap())
        .collect();
    let per = asset.scene_nodes(asset.default_scene).unwrap().len();
    assert_eq!(world.len() as usize, 1000 * per);
    for binding in world.query::<&MeshBinding>().iter() {
        assert!(Arc::ptr_eq(
            &binding.mesh,
            &asset.meshes[binding.mesh_index]
        ));
    }
    assert!(instances
        .iter()
        .all(|i| Arc::ptr_eq(&i.animations, &asset.animations)));
    assert_eq!(instances[10].despawn(&mut world), per);
    assert_eq!(world.len() as usize, 999 * per);
    assert!(asset
        .spawn_scene(&mut world, 99)
        .unwrap_err()
        .to_string()
        .starts_with("scenes[99]"));
}

#[test]
fn default_scene_is_the_documents_scene() {
    let bytes = doc(
        &[],
        &[],
        json!({"nodes": [{}, {}], "scenes": [{"nodes": [0]}, {"nodes": [1]}], "scene": 1}),
    );
    let asset = load(&bytes);
    assert_eq!(asset.default_scene, Some(1));
    let mut world = hecs::World::new();
    let inst = asset.spawn(&mut world).unwrap();
    assert_eq!((inst.entity(0), inst.entity(1).is_some()), (None, true));
}

#[test]
fn shared_inputs_are_decoded_once_and_cubic_tangents_stay_unnormalized() {
    // 2 keys; CUBICSPLINE rotation output: (in, value, out) × 2, values of length 2.
    let mut floats = vec![0.0, 1.0];
    for _ in 0..2 {
        floats.extend([3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 5.0, 0.0, 0.0, 0.0]);
    }
    floats.extend([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    let bytes = doc(
        &floats,
        &[(0, 2, "SCALAR"), (2, 6, "VEC4"), (26, 2, "VEC3")],
        json!({
            "nodes": [{}],
            "animations": [{"samplers": [{"input": 0, "output": 1, "interpolation": "CUBICSPLINE"}, {"input": 0, "output": 2}],
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}, {"sampler": 1, "target": {"node": 0, "path": "scale"}}]}]
        }),
    );
    let asset = load(&bytes);
    let clip = &asset.animations[0];
    assert_eq!(clip.times, vec![vec![0.0, 1.0]]);
    assert_eq!(clip.duration, 1.0);
    let rot = &clip.channels[0];
    assert_eq!(rot.interpolation, Interpolation::CubicSpline);
    assert_eq!(
        &rot.values[0..12],
        &[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 5.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(clip.channels[1].times, rot.times);
}

#[test]
fn resolvers_and_outside_paths() {
    let floats: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        .iter()
        .flat_map(|f| f.to_le_bytes())
        .collect();
    let gltf = |uri: &str| {
        serde_json::to_vec(&json!({
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": 36, "uri": uri}],
            "bufferViews": [{"buffer": 0, "byteLength": 36}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]
        }))
        .unwrap()
    };
    // A virtual file system.
    let data = floats.clone();
    let options = LoadOptions {
        resolver: Some(Arc::new(move |uri: &str| {
            if uri == "dir/my mesh.bin" {
                Ok(data.clone())
            } else {
                Err(format!("{uri}: not in the VFS"))
            }
        })),
        ..LoadOptions::default()
    };
    let asset = GltfAsset::from_slice(&gltf("dir/my%20mesh.bin"), &options).unwrap();
    assert_eq!(asset.meshes[0].primitives[0].positions[2], [0.0, 1.0, 0.0]);
    let e = GltfAsset::from_slice(&gltf("other.bin"), &options)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("buffers[0].uri: other.bin: not in the VFS"),
        "{e}"
    );

    // A file one folder up: refused unless allowed.
    let root = std::env::temp_dir().join(format!("sinew-gltf-unit-{}", std::process::id()));
    std::fs::create_dir_all(root.join("sub")).unwrap();
    std::fs::write(root.join("up.bin"), &floats).unwrap();
    std::fs::write(root.join("sub/a.gltf"), gltf("../up.bin")).unwrap();
    let e = GltfAsset::from_path(root.join("sub/a.gltf"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("escapes the asset's folder"), "{e}");
    let allow = LoadOptions {
        allow_outside_paths: true,
        ..LoadOptions::default()
    };
    assert!(GltfAsset::from_path_with(root.join("sub/a.gltf"), &allow).is_ok());
    // A file longer than byteLength is read only up to byteLength.
    std::fs::write(
        root.join("sub/long.bin"),
        [floats.as_slice(), &[7u8; 100]].concat(),
    )
    .unwrap();
    std::fs::write(root.join("sub/b.gltf"), gltf("long.bin")).unwrap();
    assert!(GltfAsset::from_path(root.join("sub/b.gltf")).is_ok());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn khr_mesh_quantization_assets_load() {
    // 3 vertices: POSITION as SHORT (stride 8), NORMAL as normalized BYTE (stride 4),
    // TEXCOORD_0 as UNSIGNED_SHORT (not normalized).
    let mut bin = Vec::new();
    for p in [[0i16, 0, 0], [100, 0, -7], [0, 300, 0]] {
        p.iter().for_each(|c| bin.extend(c.to_le_bytes()));
        bin.extend([0, 0]);
    }
    for n in [[0i8, 127, 0], [-128, 0, 0], [0, 0, 64]] {
        bin.extend(n.map(|c| c as u8));
        bin.push(0);
    }
    for t in [[0u16, 1], [2, 3], [4, 65535]] {
        t.iter().for_each(|c| bin.extend(c.to_le_bytes()));
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let d = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": [
            {"buffer": 0, "byteLength": 24, "byteStride": 8},
            {"buffer": 0, "byteOffset": 24, "byteLength": 12, "byteStride": 4},
            {"buffer": 0, "byteOffset": 36, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5122, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5120, "normalized": true, "count": 3, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "VEC2"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}}]}],
        "nodes": [{"mesh": 0, "scale": [0.01, 0.01, 0.01]}]
    });
    let asset = load(&serde_json::to_vec(&d).unwrap());
    assert!(asset.warnings.is_empty(), "{:?}", asset.warnings);
    let prim = &asset.meshes[0].primitives[0];
    assert_eq!(
        prim.positions,
        vec![[0.0, 0.0, 0.0], [100.0, 0.0, -7.0], [0.0, 300.0, 0.0]]
    );
    assert_eq!(prim.normals.as_ref().unwrap()[1], [-1.0, 0.0, 0.0]);
    assert_eq!(prim.normals.as_ref().unwrap()[2][2], 64.0 / 127.0);
    assert_eq!(
        prim.texcoords[0],
        vec![[0.0, 1.0], [2.0, 3.0], [4.0, 65535.0]]
    );
}

#[test]
fn materials_textures_samplers_and_images() {
    use sinew_scene::{AlphaMode, ImageSource};
    let png = b"\x89PNG\r\n\x1a\nrest-of-png".to_vec();
    let floats: Vec<f32> = png
        .chunks(4)
        .map(|c| {
            let mut b = [0u8; 4];
            b[..c.len()].copy_from_slice(c);
            f32::from_le_bytes(b)
        })
        .collect();
    let bytes = doc(
        &floats,
        &[],
        json!({
            "bufferViews": [{"buffer": 0, "byteLength": png.len()}],
            "images": [
                {"bufferView": 0, "mimeType": "image/png"},
                {"uri": "data:image/jpeg;base64,/9j/AA==", "name": "jpeg"},
                {"uri": "textures/missing.webp"}
            ],
            "samplers": [{"magFilter": 9728, "wrapS": 33071}],
            "textures": [{"source": 0, "sampler": 0}, {"source": 1}, {}],
            "materials": [{
                "name": "m",
                "pbrMetallicRoughness": {"baseColorFactor": [1, 0.5, 0.25, 1], "metallicFactor": 0.0,
                    "baseColorTexture": {"index": 0, "texCoord": 1,
                        "extensions": {"KHR_texture_transform": {"offset": [0.5, 0], "rotation": 1.5, "scale": [2, 2], "texCoord": 0}}}},
                "normalTexture": {"index": 1, "scale": 0.5},
                "occlusionTexture": {"index": 1, "strength": 0.25},
                "emissiveFactor": [1, 1, 0],
                "alphaMode": "MASK", "alphaCutoff": 0.3, "doubleSided": true,
                "extensions": {"KHR_materials_unlit": {}, "KHR_materials_pbrSpecularGlossiness": {
                    "diffuseFactor": [0.5, 0.5, 0.5, 1], "glossinessFactor": 0.1, "specularGlossinessTexture": {"index": 2}}}
            }, {}]
        }),
    );
    let asset = GltfAsset::from_slice(&bytes, &LoadOptions::default()).unwrap();
    assert_eq!(
        asset.images[0].source,
        ImageSource::Bytes(png.clone().into())
    );
    assert_eq!(asset.images[1].mime_type.as_deref(), Some("image/jpeg"));
    assert_eq!(
        asset.images[1].source,
        ImageSource::Bytes(vec![0xFF, 0xD8, 0xFF, 0].into())
    );
    // Missing file (no resolver): a warning, the URI kept, MIME type from the extension.
    assert_eq!(
        asset.images[2].source,
        ImageSource::Uri("textures/missing.webp".into())
    );
    assert_eq!(asset.images[2].mime_type.as_deref(), Some("image/webp"));
    assert!(asset
        .warnings
        .iter()
        .any(|w| w.starts_with("images[2].uri")));
    assert_eq!(
        (
            asset.samplers[0].mag_filter,
            asset.samplers[0].wrap_s,
            asset.samplers[0].wrap_t
        ),
        (Some(9728), 33071, 10497)
    );
    assert_eq!(
        (asset.textures[0].sampler, asset.textures[2].source),
        (Some(0), None)
    );
    let m = &asset.materials[0];
    assert_eq!(m.base_color_factor, [1.0, 0.5, 0.25, 1.0]);
    assert_eq!((m.metallic_factor, m.roughness_factor), (0.0, 1.0));
    let base = m.base_color_texture.unwrap();
    assert_eq!((base.texture, base.tex_coord), (0, 1));
    let tt = base.transform.unwrap();
    assert_eq!(
        (tt.offset, tt.rotation, tt.scale, tt.tex_coord),
        ([0.5, 0.0], 1.5, [2.0, 2.0], Some(0))
    );
    assert_eq!(m.normal_texture.unwrap().scale, 0.5);
    assert_eq!(m.occlusion_texture.unwrap().strength, 0.25);
    assert_eq!(m.emissive_factor, [1.0, 1.0, 0.0]);
    assert_eq!(
        (m.alpha_mode, m.alpha_cutoff, m.double_sided, m.unlit),
        (AlphaMode::Mask, 0.3, true, true)
    );
    let sg = m.specular_glossiness.unwrap();
    assert_eq!(
        (
            sg.diffuse_factor[0],
            sg.glossiness_factor,
            sg.specular_factor
        ),
        (0.5, 0.1, [1.0; 3])
    );
    assert_eq!(sg.specular_glossiness_texture.unwrap().texture, 2);
    assert_eq!(asset.materials[1], sinew_scene::Material::default());
}

#[test]
fn repeated_references_share_one_copy() {
    use sinew_scene::ImageSource;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let calls = Arc::new(AtomicUsize::new(0));
    let counter = calls.clone();
    let options = LoadOptions {
        resolver: Some(Arc::new(move |uri: &str| {
            counter.fetch_add(1, Ordering::Relaxed);
            match uri {
                "big.bin" => Ok(vec![7u8; 1 << 16]),
                "tex.png" => Ok(b"\x89PNG\r\n\x1a\n".to_vec()),
                _ => Err("missing".into()),
            }
        })),
        ..LoadOptions::default()
    };
    let n = 2000;
    let d = json!({
        "asset": {"version": "2.0"},
        "buffers": (0..n).map(|i| json!({"uri": "big.bin", "byteLength": 1000 + i})).collect::<Vec<_>>(),
        "bufferViews": [{"buffer": 0, "byteLength": 1000}],
        "images": (0..n).map(|i| if i % 2 == 0 { json!({"bufferView": 0, "mimeType": "image/png"}) } else { json!({"uri": "tex.png"}) }).collect::<Vec<_>>(),
    });
    let asset = GltfAsset::from_slice(&serde_json::to_vec(&d).unwrap(), &options).unwrap();
    assert_eq!(
        calls.load(Ordering::Relaxed),
        2,
        "one read per distinct file"
    );
    let bytes = |i: usize| match &asset.images[i].source {
        ImageSource::Bytes(b) => b.clone(),
        other => panic!("{other:?}"),
    };
    assert!(Arc::ptr_eq(&bytes(0), &bytes(n - 2)) && Arc::ptr_eq(&bytes(1), &bytes(n - 1)));
    assert_eq!(asset.images[1].mime_type.as_deref(), Some("image/png"));
}
