//! The load limits of [`LoadOptions`] that bound a document's shape (nodes, hierarchy depth,
//! joints per skin, keyframes per sampler, morph targets, image pixels, input size). Each is
//! checked as early as its data allows, and exceeding one is an [`Error`] that names the
//! element and the option that would raise it.

use serde_json::Value;
use sinew_scene::{Image, ImageSource};

use crate::error::{Error, Result};
use crate::json::Obj;
use crate::{LoadOptions, NodeDesc};

fn exceeded(
    path: impl Into<String>,
    what: String,
    option: &str,
    limit: impl std::fmt::Display,
) -> Error {
    Error::invalid(
        path,
        format!("{what}, more than LoadOptions::{option} ({limit})"),
    )
}

/// Bytes given to [`GltfAsset::from_slice`](crate::GltfAsset::from_slice) against
/// [`LoadOptions::max_file_bytes`] (files are capped while they are read).
pub(crate) fn check_input(len: usize, options: &LoadOptions) -> Result<()> {
    if len as u64 > options.max_file_bytes {
        return Err(exceeded(
            "(input)",
            format!("{len} bytes"),
            "max_file_bytes",
            options.max_file_bytes,
        ));
    }
    Ok(())
}

/// `o[key]` as an array, empty when absent or not an array.
fn list<'a>(o: &'a Obj, key: &str) -> &'a [Value] {
    o.get(key)
        .and_then(Value::as_array)
        .map_or(&[], Vec::as_slice)
}

/// The limits that the JSON alone decides, checked before any buffer is read or decoded.
/// Malformed properties are skipped here: the parsers report them with their paths.
pub(crate) fn check_document(root: &Obj, options: &LoadOptions) -> Result<()> {
    let nodes = list(root, "nodes").len();
    if nodes > options.max_nodes {
        return Err(exceeded(
            "nodes",
            format!("{nodes} nodes"),
            "max_nodes",
            options.max_nodes,
        ));
    }
    for (i, skin) in list(root, "skins").iter().enumerate() {
        let joints = skin.as_object().map_or(0, |s| list(s, "joints").len());
        if joints > options.max_joints_per_skin {
            return Err(exceeded(
                format!("skins[{i}].joints"),
                format!("{joints} joints"),
                "max_joints_per_skin",
                options.max_joints_per_skin,
            ));
        }
    }
    for (m, mesh) in list(root, "meshes").iter().enumerate() {
        let Some(mesh) = mesh.as_object() else {
            continue;
        };
        for (p, primitive) in list(mesh, "primitives").iter().enumerate() {
            let targets = primitive
                .as_object()
                .map_or(0, |p| list(p, "targets").len());
            if targets > options.max_morph_targets {
                return Err(exceeded(
                    format!("meshes[{m}].primitives[{p}].targets"),
                    format!("{targets} morph targets"),
                    "max_morph_targets",
                    options.max_morph_targets,
                ));
            }
        }
    }
    let accessors = list(root, "accessors");
    for (a, animation) in list(root, "animations").iter().enumerate() {
        let Some(animation) = animation.as_object() else {
            continue;
        };
        for (s, sampler) in list(animation, "samplers").iter().enumerate() {
            let keys = sampler
                .get("input")
                .and_then(Value::as_u64)
                .and_then(|i| accessors.get(usize::try_from(i).ok()?))
                .and_then(|acc| acc.get("count"))
                .and_then(Value::as_u64);
            if let Some(keys) = keys.filter(|&k| k > options.max_keyframes as u64) {
                return Err(exceeded(
                    format!("animations[{a}].samplers[{s}].input"),
                    format!("{keys} keyframes"),
                    "max_keyframes",
                    options.max_keyframes,
                ));
            }
        }
    }
    Ok(())
}

/// The depth of the (validated) forest: a root has depth 1. Computed without recursion, each
/// node's depth once.
pub(crate) fn check_depth(nodes: &[NodeDesc], options: &LoadOptions) -> Result<()> {
    let mut depth = vec![0usize; nodes.len()];
    let mut chain = Vec::new();
    for start in 0..nodes.len() {
        let mut at = start;
        // Up to the first node whose depth is known (or past the root).
        while depth[at] == 0 {
            chain.push(at);
            match nodes[at].parent {
                Some(p) => at = p,
                None => break,
            }
        }
        let mut d = if depth[at] == 0 { 0 } else { depth[at] };
        for &n in chain.iter().rev() {
            d += 1;
            depth[n] = d;
            if d > options.max_hierarchy_depth {
                return Err(exceeded(
                    format!("nodes[{n}]"),
                    format!("is at depth {d} of the node hierarchy"),
                    "max_hierarchy_depth",
                    options.max_hierarchy_depth,
                ));
            }
        }
        chain.clear();
    }
    Ok(())
}

/// Images whose header (PNG, JPEG, WebP, GIF, KTX2, DDS, … as `imagesize` reads them, without
/// decoding) declares more than [`LoadOptions::max_image_pixels`]. Images whose size cannot be
/// read are left to the engine's decoder.
pub(crate) fn check_images(images: &[Image], options: &LoadOptions) -> Result<()> {
    for (i, image) in images.iter().enumerate() {
        let ImageSource::Bytes(bytes) = &image.source else {
            continue;
        };
        let Ok(size) = imagesize::blob_size(bytes) else {
            continue;
        };
        let pixels = (size.width as u64).saturating_mul(size.height as u64);
        if pixels > options.max_image_pixels {
            return Err(exceeded(
                format!("images[{i}]"),
                format!("{}×{} = {pixels} pixels", size.width, size.height),
                "max_image_pixels",
                options.max_image_pixels,
            ));
        }
    }
    Ok(())
}
