//! The built-in demo asset: a procedurally generated, skinned and animated creature.
//!
//! [`demo_glb`] builds a complete glTF 2.0 binary file (GLB, spec §4 "GLB File Format
//! Specification") in memory from sinew's own code: no file from elsewhere is read. It is what
//! `sinew info` describes when given no file, and what tests and benches use when they need a
//! character that exercises every animation feature sinew supports.
//!
//! # The character
//!
//! *Critter*: a 1.9 m tall biped with a three-joint tail, built from smooth tubes (swept circles
//! with hemispherical caps) around its bones. It stands at the origin of its root node, facing
//! +Z, +Y up, metres (spec §3.4 "Coordinate System and Units").
//!
//! | node | name | what it is |
//! |---|---|---|
//! | 0 | `Critter` | scene root: translation + rotation about +Y; parent of the skeleton |
//! | 1 | `Critter.Body` | scene root: the skinned mesh `CritterBody` with skin `CritterSkin`; its own translation, rotation and uniform scale 1.25 |
//! | 2–25 | the 24 joints | `Hips` (root joint, `skin.skeleton`) and its descendants, listed below |
//! | 26 | `Camera` | perspective camera looking at the creature |
//! | 27 | `Sun` | `KHR_lights_punctual` directional light |
//! | 28 | `RimLight` | `KHR_lights_punctual` spot light behind the creature |
//!
//! Joints, in skin order (joint `j` is node `j + 2`):
//! `Hips` → `Spine` → `Chest` → `Neck` → `Head`;
//! `Chest` → `Shoulder.L` → `UpperArm.L` → `LowerArm.L` → `Hand.L` (and the same `.R`);
//! `Hips` → `UpperLeg.L` → `LowerLeg.L` → `Foot.L` → `Toe.L` (and the same `.R`);
//! `Hips` → `Tail.1` → `Tail.2` → `Tail.3`.
//! Each joint's +Y axis points along its bone, so most rest rotations are not the identity.
//!
//! The mesh node is a scene root beside the skeleton's, not its ancestor, and has a
//! non-identity transform: a correct player computes each joint matrix as
//! `inverse(global(Critter.Body)) · global(joint) · inverse_bind_matrix` (spec §3.7.3 "Skins")
//! and the creature then renders where its skeleton is, whatever `Critter.Body`'s transform
//! (the spec: the skinned mesh node's transform is ignored). That is deliberate, so the Khronos
//! glTF-Validator (2.0.0-dev.3.10) reports the warning `NODE_SKINNED_MESH_LOCAL_TRANSFORMS`
//! for node 1, and two infos (TANGENT and TEXCOORD_0 unused, as the material has no
//! textures); no error.
//!
//! The inverse bind matrices are the inverses of the joints' rest global matrices, so vertex
//! positions are authored in the rest pose's world space.
//!
//! The mesh is one triangle primitive (4,572 vertices, 8,576 triangles) with POSITION, NORMAL,
//! TANGENT, TEXCOORD_0, JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1 (up to 8 influences per
//! vertex: 276 vertices near the shoulders and hips use more than 4), `u16` indices, the
//! material `CritterSkin` (base colour factor only), and one morph target, `Breathe`
//! (POSITION and NORMAL deltas that swell the chest; default weight 0).
//!
//! Both clips start at 0 s; `Walk`'s first and last keys are equal so it loops seamlessly.
//!
//! # Animations
//!
//! `Walk` (1.2 s, loops):
//! * LINEAR rotation of the legs, knees, feet, arms, elbows, spine, head and tail: a walk cycle;
//! * CUBICSPLINE translation of `Hips`: the body bobs twice per cycle and sways sideways;
//! * CUBICSPLINE weights of `Critter.Body`: one breath per cycle.
//!
//! `Wave` (2.0 s):
//! * LINEAR rotation of `UpperArm.R` (raise and lower) and `LowerArm.R` (the wave);
//! * STEP rotation of `Head` (snaps to look at the hand, then back) and of `Hand.R` (flicks);
//! * LINEAR scale of `Tail.3` (the tail tip puffs up);
//! * LINEAR weights of `Critter.Body`: one deep breath.
//!
//! # The files
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | the glTF constants, node indices, root and body transforms, [`demo_glb`] (the GLB container) |
//! | `skeleton.rs` | the joints, their rest pose (`Rig`) |
//! | `mesh.rs` | the tubes around the bones, skin weights, the `Breathe` morph target |
//! | `clips.rs` | `Walk` and `Wave`: their keyframes and channels |
//! | `buffers.rs` | the BIN chunk, bufferViews and accessors |
//! | `document.rs` | the JSON: nodes, mesh, skin, camera, lights |
//!
//! ```
//! let glb = sinew_gltf::demo::demo_glb();
//! assert_eq!(&glb[0..4], b"glTF");
//! assert_eq!(glb, sinew_gltf::demo::demo_glb(), "deterministic");
//! ```

mod buffers;
mod clips;
mod document;
mod mesh;
mod skeleton;
#[cfg(test)]
mod tests;

use glam::Vec3;
use serde_json::json;

use buffers::Buffers;
use document::document;
use skeleton::{joint, Rig};

// ---------------------------------------------------------------------------------------------
// Constants from the glTF 2.0 specification.

/// GLB header magic, ASCII `glTF` read as a little-endian `u32` (§4 "Header").
const GLB_MAGIC: u32 = 0x4654_6C67;
/// GLB container version (§4 "Header").
const GLB_VERSION: u32 = 2;
/// Chunk type of the JSON chunk, ASCII `JSON` (§4 "Chunks").
const CHUNK_TYPE_JSON: u32 = 0x4E4F_534A;
/// Chunk type of the binary buffer chunk, ASCII `BIN\0` (§4 "Chunks").
const CHUNK_TYPE_BIN: u32 = 0x004E_4942;
/// Size of the GLB header and of each chunk header, in bytes.
const GLB_HEADER_LEN: usize = 12;
const CHUNK_HEADER_LEN: usize = 8;
/// Chunks, buffer views and accessors are aligned to 4 bytes (§3.6.2.4 "Data Alignment").
const ALIGNMENT: usize = 4;

/// `accessor.componentType` values (§3.6.2.2 "Accessor Data Types").
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const FLOAT: u32 = 5126;
/// `bufferView.target` values (§3.6.1 "Buffers and Buffer Views").
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// `primitive.mode` TRIANGLES (§3.7.2.1).
const TRIANGLES: u32 = 4;

/// Room reserved for the BIN chunk up front (it is about 560 KiB).
const BIN_CAPACITY_HINT: usize = 640 * 1024;

/// Node indices of the document (see the module table).
const NODE_ROOT: usize = 0;
const NODE_BODY: usize = 1;
const NODE_FIRST_JOINT: usize = 2;
const NODE_CAMERA: usize = NODE_FIRST_JOINT + joint::COUNT;
const NODE_SUN: usize = NODE_CAMERA + 1;
const NODE_RIM_LIGHT: usize = NODE_CAMERA + 2;

/// Transform of the `Critter` root node.
const ROOT_TRANSLATION: Vec3 = Vec3::new(0.3, 0.0, -0.2);
const ROOT_YAW: f32 = 0.5;
/// Transform of the `Critter.Body` mesh node: deliberately far from the identity.
const BODY_TRANSLATION: Vec3 = Vec3::new(-0.4, 0.25, 0.6);
const BODY_EULER_XYZ: Vec3 = Vec3::new(0.2, -0.7, 0.35);
const BODY_SCALE: f32 = 1.25;

/// Appends one chunk (§4 "Chunks"): length, type, data padded to 4 bytes with `pad`.
fn push_chunk(out: &mut Vec<u8>, kind: u32, data: &[u8], pad: u8) {
    let padded = data.len().next_multiple_of(ALIGNMENT);
    out.extend_from_slice(&(padded as u32).to_le_bytes());
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len() + padded - data.len(), pad);
}

/// Builds the demo creature as a GLB file in memory.
///
/// The bytes are identical on every call and the file passes the glTF 2.0 rules (see the
/// [module documentation](self) for what it contains). Building it takes about a millisecond
/// in an optimised build (`cargo bench -p sinew-gltf --bench demo_glb`).
pub fn demo_glb() -> Vec<u8> {
    let mut buffers = Buffers {
        bin: Vec::with_capacity(BIN_CAPACITY_HINT),
        ..Buffers::default()
    };
    let mut doc = document(&mut buffers);
    // The buffer is the BIN chunk, padded to 4 bytes with zeros (§4 "Binary buffer").
    buffers
        .bin
        .resize(buffers.bin.len().next_multiple_of(ALIGNMENT), 0);
    doc["buffers"][0]["byteLength"] = json!(buffers.bin.len());
    let json = serde_json::to_vec(&doc).expect("a serde_json::Value always serialises");
    let json_len = json.len().next_multiple_of(ALIGNMENT);
    let total = GLB_HEADER_LEN + CHUNK_HEADER_LEN + json_len + CHUNK_HEADER_LEN + buffers.bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&GLB_MAGIC.to_le_bytes());
    out.extend_from_slice(&GLB_VERSION.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    // The JSON chunk is padded with spaces (0x20), the BIN chunk with zeros.
    push_chunk(&mut out, CHUNK_TYPE_JSON, &json, b' ');
    push_chunk(&mut out, CHUNK_TYPE_BIN, &buffers.bin, 0);
    debug_assert_eq!(out.len(), total);
    out
}
