//! Skins and the joint indices of the meshes they skin (glTF 2.0 §3.7.3).

use std::collections::HashMap;

use glam::Mat4;
use sinew_scene::{Mesh, Skin};

use crate::accessor::Decoder;
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::NodeDesc;

use super::accessor_types::float;
use super::{each, Ctx};

pub(super) fn parse_skins(root: &Obj, dec: &Decoder, nodes: usize) -> Result<Vec<Skin>> {
    each(root, "skins")?
        .map(|item| {
            let (_, path, o) = item?;
            let joints = json::index_array(o, "joints", &path, nodes, "nodes")?;
            if joints.is_empty() {
                return Err(Error::invalid(
                    format!("{path}.joints"),
                    "must not be empty",
                ));
            }
            let skeleton = json::opt_index(o, "skeleton", &path, nodes, "nodes")?;
            let inverse_bind_matrices = match json::opt_index(
                o,
                "inverseBindMatrices",
                &path,
                dec.accessors.len(),
                "accessors",
            )? {
                None => vec![Mat4::IDENTITY; joints.len()],
                Some(a) => {
                    let site = format!("{path}.inverseBindMatrices");
                    let acc = dec.expect(a, || site.clone(), &["MAT4"], float, "FLOAT")?;
                    if acc.count != joints.len() {
                        return Err(Error::invalid(
                            site,
                            format!(
                                "accessors[{a}] has {} matrices for {} joints",
                                acc.count,
                                joints.len()
                            ),
                        ));
                    }
                    dec.f32s(a)?
                        .chunks_exact(16)
                        .map(Mat4::from_cols_slice)
                        .collect()
                }
            };
            Ok(Skin {
                name: json::name(o, &path)?,
                joints,
                inverse_bind_matrices,
                skeleton,
            })
        })
        .collect()
}

/// Every JOINTS_n value with a non-zero weight must name a joint of the node's skin
/// (§3.7.3.3 "Skinned Mesh Attributes"); zero-weight ones out of range are set to 0 so that
/// skinning can index without checks.
pub(super) fn check_joint_indices(
    cx: &mut Ctx,
    nodes: &[NodeDesc],
    meshes: &mut [Mesh],
    skins: &[Skin],
) -> Result<()> {
    // Each mesh is checked once, against the smallest skin it is used with (many nodes
    // sharing a mesh must not cost nodes × vertices).
    let mut tightest: HashMap<usize, (usize, usize, usize)> = HashMap::new();
    for (ni, node) in nodes.iter().enumerate() {
        let (Some(m), Some(s)) = (node.mesh, node.skin) else {
            continue;
        };
        let count = skins[s].joints.len();
        let e = tightest.entry(m).or_insert((count, s, ni));
        if count < e.0 {
            *e = (count, s, ni);
        }
    }
    let mut order: Vec<_> = tightest.into_iter().collect();
    order.sort_unstable();
    for (m, (joint_count, s, ni)) in order {
        for (pi, prim) in meshes[m].primitives.iter_mut().enumerate() {
            let mut fixed = false;
            for (set, joints) in prim.joints.iter_mut().enumerate() {
                let weights = prim.weights.get(set);
                for (v, j) in joints.iter_mut().enumerate() {
                    for k in 0..4 {
                        if j[k] as usize >= joint_count {
                            let w = weights.map_or(0.0, |w| w[v][k]);
                            if w != 0.0 {
                                return Err(Error::invalid(
                                    format!("meshes[{m}].primitives[{pi}].attributes.JOINTS_{set}"),
                                    format!(
                                        "vertex {v} uses joint {} with weight {w}, but skins[{s}] (of nodes[{ni}]) has {joint_count} joints",
                                        j[k]
                                    ),
                                ));
                            }
                            j[k] = 0;
                            fixed = true;
                        }
                    }
                }
            }
            if fixed {
                cx.warnings.push(format!(
                    "meshes[{m}].primitives[{pi}]: zero-weight joint indices past skins[{s}]'s {joint_count} joints were set to 0"
                ));
            }
        }
    }
    Ok(())
}
