//! Nodes, the hierarchy check and scenes (glTF 2.0 §3.5).

use glam::{Mat4, Quat, Vec3};
use sinew_scene::{Mesh, Transform};

use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::{NodeDesc, SceneDesc};

use super::{count, each};

pub(super) fn parse_nodes(
    root: &Obj,
    warnings: &mut Vec<String>,
    meshes: &[Mesh],
    cameras: usize,
    lights: usize,
) -> Result<Vec<NodeDesc>> {
    let n = count(root, "nodes")?;
    let skins = count(root, "skins")?;
    let mut nodes = Vec::with_capacity(n);
    for item in each(root, "nodes")? {
        let (_, path, o) = item?;
        let children = json::index_array(o, "children", &path, n, "nodes")?;
        let mesh = json::opt_index(o, "mesh", &path, meshes.len(), "meshes")?;
        let skin = json::opt_index(o, "skin", &path, skins, "skins")?;
        let camera = json::opt_index(o, "camera", &path, cameras, "cameras")?;
        let mut light = None;
        if let Some(ext) = json::opt_obj(o, "extensions", &path)? {
            let ep = format!("{path}.extensions");
            if let Some(l) = json::opt_obj(ext, "KHR_lights_punctual", &ep)? {
                light = Some(json::req_index(
                    l,
                    "light",
                    &format!("{ep}.KHR_lights_punctual"),
                    lights,
                    "lights",
                )?);
            }
        }
        let matrix = json::opt_f32_n::<16>(o, "matrix", &path)?.map(|m| Mat4::from_cols_array(&m));
        let t = json::opt_f32_n::<3>(o, "translation", &path)?;
        let r = json::opt_f32_n::<4>(o, "rotation", &path)?;
        let s = json::opt_f32_n::<3>(o, "scale", &path)?;
        let transform = match matrix {
            Some(m) => {
                let last_row = m.row(3);
                if last_row != glam::Vec4::W {
                    // Propagation keeps the three rows above it (`Affine3x4`).
                    warnings.push(format!(
                        "{path}.matrix: last row is {:?}, not [0, 0, 0, 1] (glTF 2.0 §3.5.3: a \
                         node matrix must be decomposable into translation, rotation and \
                         scale); it is taken as [0, 0, 0, 1]",
                        last_row.to_array()
                    ));
                }
                if t.is_some() || r.is_some() || s.is_some() {
                    warnings.push(format!(
                        "{path}: has both matrix and translation/rotation/scale; the matrix is used"
                    ));
                }
                Transform::from_matrix(m)
            }
            None => {
                let mut rotation = r.map_or(Quat::IDENTITY, Quat::from_array);
                let len = rotation.length();
                if len > 0.0 && len.is_finite() {
                    rotation /= len;
                } else {
                    return Err(Error::invalid(
                        format!("{path}.rotation"),
                        "is not a non-zero quaternion",
                    ));
                }
                Transform {
                    translation: t.map_or(Vec3::ZERO, Vec3::from_array),
                    rotation,
                    scale: s.map_or(Vec3::ONE, Vec3::from_array),
                }
            }
        };
        let weights = json::opt_f32_vec(o, "weights", &path)?;
        if let (Some(w), Some(m)) = (&weights, mesh) {
            let targets = meshes[m].morph_target_count();
            if w.len() != targets {
                return Err(Error::invalid(
                    format!("{path}.weights"),
                    format!(
                        "has {} weights, meshes[{m}] has {targets} morph targets",
                        w.len()
                    ),
                ));
            }
        }
        nodes.push(NodeDesc {
            name: json::name(o, &path)?,
            transform,
            matrix,
            children,
            parent: None,
            mesh,
            skin,
            camera,
            light,
            weights,
        });
    }
    Ok(nodes)
}

/// The node graph must be a forest (§3.5.2 "Nodes and Hierarchy"): no node is its own
/// ancestor and none has two parents. Checked iteratively, in O(nodes).
pub(super) fn check_forest(nodes: &mut [NodeDesc]) -> Result<()> {
    let n = nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (p, node) in nodes.iter().enumerate() {
        for (k, &c) in node.children.iter().enumerate() {
            let path = format!("nodes[{p}].children[{k}]");
            if c == p {
                return Err(Error::invalid(
                    path,
                    format!("node {p} lists itself as a child"),
                ));
            }
            if let Some(q) = parent[c] {
                return Err(Error::invalid(
                    path,
                    format!("node {c} already has parent {q}; a node can have only one parent"),
                ));
            }
            parent[c] = Some(p);
        }
    }
    // 0 unknown, 1 on the current upward walk, 2 reaches a root.
    let mut state = vec![0u8; n];
    let mut walk = Vec::new();
    for start in 0..n {
        let mut at = start;
        loop {
            match state[at] {
                2 => break,
                1 => {
                    return Err(Error::invalid(
                        format!("nodes[{at}].children"),
                        format!("cycle: node {at} is its own ancestor"),
                    ))
                }
                _ => {}
            }
            state[at] = 1;
            walk.push(at);
            match parent[at] {
                Some(p) => at = p,
                None => break,
            }
        }
        for w in walk.drain(..) {
            state[w] = 2;
        }
    }
    for (node, p) in nodes.iter_mut().zip(parent) {
        node.parent = p;
    }
    Ok(())
}

pub(super) fn parse_scenes(root: &Obj, nodes: &[NodeDesc]) -> Result<Vec<SceneDesc>> {
    each(root, "scenes")?
        .map(|item| {
            let (_, path, o) = item?;
            let roots = json::index_array(o, "nodes", &path, nodes.len(), "nodes")?;
            let mut seen = std::collections::HashSet::new();
            for (k, &r) in roots.iter().enumerate() {
                let p = format!("{path}.nodes[{k}]");
                if let Some(parent) = nodes[r].parent {
                    return Err(Error::invalid(
                        p,
                        format!(
                            "node {r} is a child of node {parent}; scene roots must be root nodes"
                        ),
                    ));
                }
                if !seen.insert(r) {
                    return Err(Error::invalid(p, format!("node {r} is listed twice")));
                }
            }
            Ok(SceneDesc {
                name: json::name(o, &path)?,
                nodes: roots,
            })
        })
        .collect()
}
