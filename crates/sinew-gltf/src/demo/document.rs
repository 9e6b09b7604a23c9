//! The glTF JSON: nodes, the mesh, the skin, camera, lights, and the document around them.

use glam::{Affine3A, EulerRot, Mat4, Quat, Vec3};
use serde_json::{json, Value};

use super::buffers::nums;
use super::clips::{animation_json, node_of, walk, wave};
use super::mesh::{build_mesh, MeshData};
use super::skeleton::{body_rotation, root_rotation};
use super::{
    joint, Buffers, Rig, ARRAY_BUFFER, BODY_SCALE, BODY_TRANSLATION, ELEMENT_ARRAY_BUFFER,
    NODE_BODY, NODE_CAMERA, NODE_RIM_LIGHT, NODE_ROOT, NODE_SUN, ROOT_TRANSLATION, TRIANGLES,
};

pub(super) fn trs_json(name: &str, translation: Vec3, rotation: Quat, scale: Vec3) -> Value {
    let mut node = json!({"name": name});
    if translation != Vec3::ZERO {
        node["translation"] = nums(&translation.to_array());
    }
    if rotation != Quat::IDENTITY {
        node["rotation"] = nums(&rotation.to_array());
    }
    if scale != Vec3::ONE {
        node["scale"] = nums(&scale.to_array());
    }
    node
}

/// Rotation turning a node's -Z (the view/light direction, §3.10 "Cameras") towards `target`,
/// without roll.
pub(super) fn look_at(from: Vec3, target: Vec3) -> Quat {
    let d = (target - from).normalize();
    let yaw = (-d.x).atan2(-d.z);
    let pitch = d.y.asin();
    Quat::from_euler(EulerRot::YXZ, yaw, pitch, 0.0)
}

pub(super) fn nodes_json(rig: &Rig) -> Vec<Value> {
    let mut root = trs_json("Critter", ROOT_TRANSLATION, root_rotation(), Vec3::ONE);
    root["children"] = json!([node_of(joint::HIPS)]);
    let mut body = trs_json(
        "Critter.Body",
        BODY_TRANSLATION,
        body_rotation(),
        Vec3::splat(BODY_SCALE),
    );
    body["mesh"] = json!(0);
    body["skin"] = json!(0);
    let mut nodes = vec![root, body];
    for (j, def) in rig.joints.iter().enumerate() {
        let mut node = trs_json(
            &def.name,
            rig.local_translation[j],
            rig.local_rotation[j],
            Vec3::ONE,
        );
        let children: Vec<usize> = (0..rig.joints.len())
            .filter(|&c| rig.joints[c].parent == Some(j))
            .map(node_of)
            .collect();
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        nodes.push(node);
    }
    let look = Vec3::new(0.3, 1.0, -0.2);
    let camera_at = Vec3::new(0.0, 1.3, 3.8);
    let mut camera = trs_json("Camera", camera_at, look_at(camera_at, look), Vec3::ONE);
    camera["camera"] = json!(0);
    let sun_at = Vec3::new(2.0, 4.0, 3.0);
    let mut sun = trs_json("Sun", sun_at, look_at(sun_at, look), Vec3::ONE);
    sun["extensions"] = json!({"KHR_lights_punctual": {"light": 0}});
    let rim_at = Vec3::new(-1.5, 2.5, -2.5);
    let mut rim = trs_json("RimLight", rim_at, look_at(rim_at, look), Vec3::ONE);
    rim["extensions"] = json!({"KHR_lights_punctual": {"light": 1}});
    nodes.extend([camera, sun, rim]);
    nodes
}

pub(super) fn mesh_json(mesh: &MeshData, buffers: &mut Buffers) -> Value {
    let position = buffers.vec3s(&mesh.positions, Some(ARRAY_BUFFER), true);
    let normal = buffers.vec3s(&mesh.normals, Some(ARRAY_BUFFER), false);
    let tangents: Vec<[f32; 4]> = mesh.tangents.iter().map(|t| t.to_array()).collect();
    let tangent = buffers.floats(&tangents, "VEC4", Some(ARRAY_BUFFER), false);
    let uvs: Vec<[f32; 2]> = mesh.uvs.iter().map(|t| t.to_array()).collect();
    let texcoord = buffers.floats(&uvs, "VEC2", Some(ARRAY_BUFFER), false);
    let joints0 = buffers.joints(&mesh.joints[0]);
    let weights0 = buffers.floats(&mesh.weights[0], "VEC4", Some(ARRAY_BUFFER), false);
    let joints1 = buffers.joints(&mesh.joints[1]);
    let weights1 = buffers.floats(&mesh.weights[1], "VEC4", Some(ARRAY_BUFFER), false);
    let indices = buffers.u16s(&mesh.indices, Some(ELEMENT_ARRAY_BUFFER));
    // Morph target POSITION accessors need min/max too (§3.7.2.2 "Morph Targets").
    let breathe_position = buffers.vec3s(&mesh.breathe_positions, Some(ARRAY_BUFFER), true);
    let breathe_normal = buffers.vec3s(&mesh.breathe_normals, Some(ARRAY_BUFFER), false);
    json!({
        "name": "CritterBody",
        "primitives": [{
            "attributes": {
                "POSITION": position, "NORMAL": normal, "TANGENT": tangent, "TEXCOORD_0": texcoord,
                "JOINTS_0": joints0, "WEIGHTS_0": weights0, "JOINTS_1": joints1, "WEIGHTS_1": weights1,
            },
            "indices": indices,
            "material": 0,
            "mode": TRIANGLES,
            "targets": [{"POSITION": breathe_position, "NORMAL": breathe_normal}],
        }],
        "weights": [0.0],
        "extras": {"targetNames": ["Breathe"]},
    })
}

pub(super) fn document(buffers: &mut Buffers) -> Value {
    let rig = Rig::new();
    let mesh = build_mesh(&rig);
    let mesh_json = mesh_json(&mesh, buffers);
    // Affine inverses keep the last row exactly (0, 0, 0, 1), as §3.7.3.1 requires.
    let inverse_bind_matrices: Vec<Mat4> = rig
        .world
        .iter()
        .map(|m| Mat4::from(Affine3A::from_mat4(*m).inverse()))
        .collect();
    let ibm = buffers.matrices(&inverse_bind_matrices);
    let walk = walk(&rig, buffers);
    let wave = wave(&rig, buffers);
    let joints: Vec<usize> = (0..rig.joints.len()).map(node_of).collect();
    json!({
        "asset": {"version": "2.0", "generator": "sinew demo_glb (procedural)"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"name": "Sun", "type": "directional", "color": [1.0, 0.96, 0.9], "intensity": 3.0},
            {"name": "RimLight", "type": "spot", "color": [0.6, 0.7, 1.0], "intensity": 40.0,
             "range": 12.0, "spot": {"innerConeAngle": 0.25, "outerConeAngle": 0.6}},
        ]}},
        "scene": 0,
        "scenes": [{"name": "Demo", "nodes": [NODE_ROOT, NODE_BODY, NODE_CAMERA, NODE_SUN, NODE_RIM_LIGHT]}],
        "nodes": nodes_json(&rig),
        "meshes": [mesh_json],
        "skins": [{"name": "CritterSkin", "inverseBindMatrices": ibm, "joints": joints,
                   "skeleton": node_of(joint::HIPS)}],
        "materials": [{"name": "CritterSkin", "pbrMetallicRoughness": {
            "baseColorFactor": [0.85, 0.55, 0.4, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7}}],
        "cameras": [{"name": "Camera", "type": "perspective", "perspective": {
            "yfov": 0.7, "aspectRatio": 1.777_777_8, "znear": 0.05, "zfar": 100.0}}],
        "animations": [animation_json("Walk", &walk), animation_json("Wave", &wave)],
        "buffers": [{"byteLength": buffers.bin.len()}],
        "bufferViews": std::mem::take(&mut buffers.views),
        "accessors": std::mem::take(&mut buffers.accessors),
    })
}
