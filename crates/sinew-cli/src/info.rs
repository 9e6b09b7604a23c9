//! `sinew info [FILE] [--json]`: what a glTF file contains, as sinew loads it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde_json::{json, Value};
use sinew_gltf::GltfAsset;
use sinew_scene::{LightKind, Projection};

/// Loads `file` (the built-in demo when `None`) and prints its description to stdout, as
/// text or JSON. Returns the one-line error message when the file cannot be loaded.
pub fn run(file: Option<&Path>, as_json: bool) -> Result<(), String> {
    let (label, asset) = crate::load(file)?;
    let out = if as_json {
        let mut text = serde_json::to_string_pretty(&describe_json(&label, &asset))
            .map_err(|e| e.to_string())?;
        text.push('\n');
        text
    } else {
        describe_text(&label, &asset)
    };
    print!("{out}");
    Ok(())
}

/// Deepest tree level drawn with indentation.
const MAX_INDENT: usize = 40;

fn name(n: &Option<String>) -> String {
    n.as_deref()
        .map_or_else(|| "(unnamed)".to_owned(), |s| format!("\"{s}\""))
}

/// Channel counts per target path, and the interpolations used, of clip `a`.
fn channel_summary(
    asset: &GltfAsset,
    a: usize,
) -> (BTreeMap<&'static str, usize>, Vec<&'static str>) {
    let clip = &asset.animations[a];
    let mut per_path = BTreeMap::new();
    let mut interpolations = Vec::new();
    for ch in &clip.channels {
        *per_path.entry(ch.path.as_gltf_str()).or_insert(0) += 1;
        let i = ch.interpolation.as_gltf_str();
        if !interpolations.contains(&i) {
            interpolations.push(i);
        }
    }
    (per_path, interpolations)
}

fn node_tags(asset: &GltfAsset, n: usize) -> Vec<String> {
    let node = &asset.nodes[n];
    let mut tags = Vec::new();
    if let Some(m) = node.mesh {
        tags.push(format!("mesh {m} {}", name(&asset.meshes[m].name)));
    }
    if let Some(s) = node.skin {
        tags.push(format!("skin {s}"));
    }
    if let Some(c) = node.camera {
        tags.push(format!("camera {c}"));
    }
    if let Some(l) = node.light {
        tags.push(format!("light {l}"));
    }
    if node.matrix.is_some() {
        tags.push("matrix".into());
    }
    tags
}

/// The human-readable description.
pub fn describe_text(label: &str, asset: &GltfAsset) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{label}");
    let _ = writeln!(
        s,
        "{} nodes, {} meshes, {} skins, {} animations, {} materials, {} cameras, {} lights",
        asset.nodes.len(),
        asset.meshes.len(),
        asset.skins.len(),
        asset.animations.len(),
        asset.materials.len(),
        asset.cameras.len(),
        asset.lights.len()
    );
    let mut trees: Vec<(String, Vec<usize>)> = asset
        .scenes
        .iter()
        .enumerate()
        .map(|(i, sc)| {
            let default = if asset.default_scene == Some(i) {
                ", default"
            } else {
                ""
            };
            (
                format!("scene {i} {}{default}", name(&sc.name)),
                sc.nodes.clone(),
            )
        })
        .collect();
    if trees.is_empty() {
        let roots = (0..asset.nodes.len())
            .filter(|&n| asset.nodes[n].parent.is_none())
            .collect();
        trees.push(("no scenes; root nodes".into(), roots));
    }
    for (title, roots) in trees {
        let _ = writeln!(s, "{title}:");
        // Iterative walk: deep hierarchies must not overflow the stack.
        let mut stack: Vec<(usize, usize)> = roots.iter().rev().map(|&r| (r, 1)).collect();
        while let Some((n, depth)) = stack.pop() {
            let tags = node_tags(asset, n);
            let tags = if tags.is_empty() {
                String::new()
            } else {
                format!(" [{}]", tags.join(", "))
            };
            // Indentation is capped so that a 200,000-deep chain prints in linear size.
            let indent = if depth <= MAX_INDENT {
                "  ".repeat(depth)
            } else {
                format!("{}(depth {depth}) ", "  ".repeat(MAX_INDENT))
            };
            let _ = writeln!(
                s,
                "{indent}- nodes[{n}] {}{tags}",
                name(&asset.nodes[n].name)
            );
            stack.extend(
                asset.nodes[n]
                    .children
                    .iter()
                    .rev()
                    .map(|&c| (c, depth + 1)),
            );
        }
    }
    if !asset.skins.is_empty() {
        let _ = writeln!(s, "skins:");
        for (i, skin) in asset.skins.iter().enumerate() {
            let skeleton = skin
                .skeleton
                .map_or(String::new(), |k| format!(", skeleton nodes[{k}]"));
            let _ = writeln!(
                s,
                "  skins[{i}] {}: {} joints{skeleton}",
                name(&skin.name),
                skin.joints.len()
            );
        }
    }
    if !asset.animations.is_empty() {
        let _ = writeln!(s, "animations:");
        for (i, clip) in asset.animations.iter().enumerate() {
            let (per_path, interps) = channel_summary(asset, i);
            let paths: Vec<String> = per_path.iter().map(|(p, c)| format!("{p} {c}")).collect();
            let _ = writeln!(
                s,
                "  animations[{i}] {}: {:.3} s, {} channels ({}), {}",
                name(&clip.name),
                clip.duration,
                clip.channels.len(),
                paths.join(", "),
                interps.join("/")
            );
        }
    }
    if !asset.warnings.is_empty() {
        let _ = writeln!(s, "warnings:");
        for w in &asset.warnings {
            let _ = writeln!(s, "  - {w}");
        }
    }
    s
}

/// The JSON description (keys `nodes`, `meshes`, `skins`, `animations`, `scenes`, `cameras`,
/// `lights`, `warnings`, …).
pub fn describe_json(label: &str, asset: &GltfAsset) -> Value {
    let nodes: Vec<Value> = asset
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| {
            json!({
                "index": i, "name": n.name, "parent": n.parent, "children": n.children,
                "mesh": n.mesh, "skin": n.skin, "camera": n.camera, "light": n.light,
                "matrix": n.matrix.is_some(),
            })
        })
        .collect();
    let meshes: Vec<Value> = asset
        .meshes
        .iter()
        .map(|m| {
            json!({
                "name": m.name,
                "primitives": m.primitives.len(),
                "vertices": m.primitives.iter().map(|p| p.vertex_count).sum::<usize>(),
                "morph_targets": m.morph_target_count(),
                "skinnable": m.primitives.iter().any(|p| p.is_skinnable()),
            })
        })
        .collect();
    let skins: Vec<Value> = asset
        .skins
        .iter()
        .map(|s| json!({"name": s.name, "joints": s.joints.len(), "skeleton": s.skeleton}))
        .collect();
    let animations: Vec<Value> = asset
        .animations
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (per_path, interps) = channel_summary(asset, i);
            json!({
                "name": c.name, "duration": c.duration, "channels": c.channels.len(),
                "channels_per_path": per_path, "interpolations": interps,
            })
        })
        .collect();
    let scenes: Vec<Value> = asset
        .scenes
        .iter()
        .map(|s| json!({"name": s.name, "nodes": s.nodes}))
        .collect();
    let cameras: Vec<Value> = asset
        .cameras
        .iter()
        .map(|c| {
            let kind = match c.projection {
                Projection::Perspective { .. } => "perspective",
                Projection::Orthographic { .. } => "orthographic",
            };
            json!({"name": c.name, "type": kind})
        })
        .collect();
    let lights: Vec<Value> = asset
        .lights
        .iter()
        .map(|l| {
            let kind = match l.kind {
                LightKind::Directional => "directional",
                LightKind::Point => "point",
                LightKind::Spot { .. } => "spot",
            };
            json!({"name": l.name, "type": kind, "intensity": l.intensity})
        })
        .collect();
    json!({
        "file": label,
        "default_scene": asset.default_scene,
        "nodes": nodes,
        "meshes": meshes,
        "skins": skins,
        "animations": animations,
        "scenes": scenes,
        "cameras": cameras,
        "lights": lights,
        "materials": asset.materials.len(),
        "warnings": asset.warnings,
    })
}
