//! Decoding a glTF document into a [`GltfAsset`]: every element validated, with its path in
//! the error, before anything is spawned.
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | the document: version, extensions, limits, the order of the steps, the asset |
//! | `buffers.rs` | buffers: the GLB BIN chunk, data URIs, files |
//! | `accessor_types.rs` | the component types each attribute semantic and animation path accepts |
//! | `materials.rs` | samplers, images, textures, materials |
//! | `cameras.rs` | cameras and `KHR_lights_punctual` lights |
//! | `meshes.rs` | primitives: attributes, indices, morph targets |
//! | `nodes.rs` | nodes, the forest check, scenes |
//! | `skins.rs` | skins and the joint indices of the meshes they skin |
//! | `animations.rs` | animation samplers and channels |

mod accessor_types;
mod animations;
mod buffers;
mod cameras;
mod materials;
mod meshes;
mod nodes;
mod skins;
#[cfg(test)]
mod tests;

use std::sync::Arc;

use serde_json::Value;
use sinew_scene::{Mesh, Skin};

use crate::accessor::{self, Decoder};
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::source::{self, Fetcher};
use crate::spawn::Plan;
use crate::{GltfAsset, LoadOptions, NodeDesc};
use animations::parse_animations;
use buffers::read_buffers;
use cameras::{parse_cameras, parse_lights};
use materials::{parse_images, parse_materials, parse_samplers, parse_textures};
use meshes::parse_meshes;
use nodes::{check_forest, parse_nodes, parse_scenes};
use skins::{check_joint_indices, parse_skins};

/// Extensions whose data sinew reads (or, for quantization, whose relaxed accessor types it
/// accepts).
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_unlit",
    "KHR_texture_transform",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_mesh_quantization",
];

struct Ctx<'a> {
    root: &'a Obj,
    warnings: Vec<String>,
}

fn each<'a>(
    root: &'a Obj,
    key: &str,
) -> Result<impl Iterator<Item = Result<(usize, String, &'a Obj)>> + 'a> {
    let key = key.to_owned();
    Ok(json::array(root, &key, "")?
        .iter()
        .enumerate()
        .map(move |(i, v)| {
            let path = format!("{key}[{i}]");
            let o = json::as_obj(v, &path)?;
            Ok((i, path, o))
        }))
}

fn count(root: &Obj, key: &str) -> Result<usize> {
    Ok(json::array(root, key, "")?.len())
}

pub(crate) fn load(bytes: &[u8], options: &LoadOptions, fetcher: &Fetcher) -> Result<GltfAsset> {
    load_container(source::split(bytes)?, options, fetcher)
}

/// [`load`] once the JSON and BIN chunks are apart (also the `gltf` crate's way in).
pub(crate) fn load_container(
    container: source::Container<'_>,
    options: &LoadOptions,
    fetcher: &Fetcher,
) -> Result<GltfAsset> {
    let value: Value =
        serde_json::from_slice(container.json).map_err(|e| Error::Json(e.to_string()))?;
    let root = json::as_obj(&value, "(document)")?;
    let mut cx = Ctx {
        root,
        warnings: Vec::new(),
    };

    check_asset_version(root)?;
    check_extensions(&mut cx)?;
    crate::limits::check_document(root, options)?;

    let (buffers, input_bytes) = read_buffers(root, &container, options, fetcher)?;
    let buffer_lens: Vec<usize> = buffers.iter().map(|b| b.len()).collect();
    let views = accessor::parse_views(root, &buffer_lens)?;
    let accessors = accessor::parse_accessors(root, &views)?;
    let budget = options
        .max_decoded_bytes
        .unwrap_or_else(|| (64u64 << 20).saturating_add(input_bytes.saturating_mul(32)));
    let dec = Decoder::new(&buffers, &accessors, budget);
    // Sparse indices of every accessor, used or not, so that no file with unsorted or
    // out-of-range substitutions is accepted.
    for i in 0..accessors.len() {
        dec.sparse_indices(i)?;
    }

    let samplers = parse_samplers(root)?;
    let images = parse_images(&mut cx, &buffers, &views, options, fetcher)?;
    crate::limits::check_images(&images, options)?;
    let textures = parse_textures(root, images.len(), samplers.len())?;
    let materials = parse_materials(root, textures.len())?;
    let cameras = parse_cameras(root)?;
    let lights = parse_lights(root)?;
    let mut meshes = parse_meshes(&mut cx, &dec, materials.len())?;
    let mut nodes = parse_nodes(root, &mut cx.warnings, &meshes, cameras.len(), lights.len())?;
    let skins = parse_skins(root, &dec, nodes.len())?;
    for (i, node) in nodes.iter().enumerate() {
        if node.skin.is_some() && node.mesh.is_none() {
            cx.warnings
                .push(format!("nodes[{i}]: has a skin but no mesh"));
        }
    }
    check_joint_indices(&mut cx, &nodes, &mut meshes, &skins)?;
    check_instance_size(&nodes, &meshes, &skins, budget)?;
    let animations = parse_animations(&mut cx, &dec, &mut nodes, &meshes)?;
    check_forest(&mut nodes)?;
    crate::limits::check_depth(&nodes, options)?;
    let scenes = parse_scenes(root, &nodes)?;
    let default_scene = match json::opt_index(root, "scene", "", scenes.len(), "scenes")? {
        Some(s) => Some(s),
        None => (!scenes.is_empty()).then_some(0),
    };
    let meshes: Vec<Arc<Mesh>> = meshes.into_iter().map(Arc::new).collect();
    let skins: Vec<Arc<Skin>> = skins.into_iter().map(Arc::new).collect();

    // Spawn plans are built on first use: a file with many scenes over one large
    // hierarchy must not cost scenes × nodes at load. The default scene's is built now, so
    // that its warnings (out-of-scene joints) are in `warnings`.
    let plans: Vec<std::sync::OnceLock<Arc<Plan>>> =
        scenes.iter().map(|_| std::sync::OnceLock::new()).collect();
    if let Some(s) = default_scene {
        let plan = Plan::build(
            &nodes,
            &skins,
            &scenes[s].nodes,
            &format!("scenes[{s}]"),
            &mut cx.warnings,
        );
        let _ = plans[s].set(Arc::new(plan));
    }
    let roots: Vec<usize> = (0..nodes.len())
        .filter(|&n| nodes[n].parent.is_none())
        .collect();
    let loose_plan = Arc::new(Plan::build(
        &nodes,
        &skins,
        &roots,
        "(all root nodes)",
        &mut cx.warnings,
    ));

    Ok(GltfAsset {
        nodes,
        scenes,
        default_scene,
        meshes,
        skins,
        animations: animations
            .into_iter()
            .map(Arc::new)
            .collect::<Vec<_>>()
            .into(),
        materials,
        textures,
        samplers,
        images,
        cameras,
        lights,
        warnings: cx.warnings,
        plans,
        loose_plan,
    })
}

/// `asset.version` (glTF 2.0 §5.4 "asset"): required, and only 2.x is read.
fn check_asset_version(root: &Obj) -> Result<()> {
    let asset = json::opt_obj(root, "asset", "")?
        .ok_or_else(|| Error::invalid("asset", "required property is missing"))?;
    let version = json::opt_str(asset, "version", "asset")?
        .ok_or_else(|| Error::invalid("asset.version", "required property is missing"))?;
    if version.split('.').next() != Some("2") {
        return Err(Error::invalid(
            "asset.version",
            format!("\"{version}\" is not glTF 2.x"),
        ));
    }
    Ok(())
}

/// Per-instance data spawn will allocate (joint entity lists, morph weights): a few bytes of
/// JSON per node must not make each spawn allocate nodes × joints.
fn check_instance_size(
    nodes: &[NodeDesc],
    meshes: &[Mesh],
    skins: &[Skin],
    budget: u64,
) -> Result<()> {
    let mut per_instance: u64 = 0;
    for node in nodes {
        if let Some(s) = node.skin {
            per_instance = per_instance.saturating_add(skins[s].joints.len() as u64 * 8);
        }
        if let Some(m) = node.mesh {
            per_instance = per_instance.saturating_add(meshes[m].morph_target_count() as u64 * 4);
        }
    }
    if per_instance > budget {
        return Err(Error::invalid(
            "nodes",
            format!("each instance would need {per_instance} bytes of joint lists and morph weights, more than the memory budget (LoadOptions::max_decoded_bytes)"),
        ));
    }
    Ok(())
}

fn check_extensions(cx: &mut Ctx) -> Result<()> {
    let names = |key: &str| -> Result<Vec<String>> {
        json::array(cx.root, key, "")?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.as_str()
                    .map(str::to_owned)
                    .ok_or_else(|| Error::invalid(format!("{key}[{i}]"), "expected a string"))
            })
            .collect()
    };
    let required: Vec<String> = names("extensionsRequired")?
        .into_iter()
        .filter(|e| !SUPPORTED_EXTENSIONS.contains(&e.as_str()))
        .collect();
    if !required.is_empty() {
        return Err(Error::UnsupportedExtensions(required));
    }
    for e in names("extensionsUsed")? {
        if !SUPPORTED_EXTENSIONS.contains(&e.as_str()) {
            cx.warnings.push(format!(
                "extensionsUsed: {e} is not supported; its data is ignored"
            ));
        }
    }
    Ok(())
}
