//! GPU skinning of a whole world for `sinew bench`, `sinew sample` and `sinew render` with
//! `--backend wgpu|vulkan`: every instance of a mesh in one batch, uploaded once, so one
//! frame is one upload of joint matrices and morph weights per batch and one submission for
//! all of them.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use sinew_scene::glam::Mat4;
use sinew_scene::hecs::{Entity, World};
use sinew_scene::{GlobalTransform, Mesh, MeshBinding, MorphWeights, SkinBinding};
use sinew_skinning::gpu::PackedMesh;
use sinew_skinning::joint_matrices_in_view;

/// The nodes that share one mesh, and the pose buffers they fill each frame.
struct Group {
    mesh: Arc<Mesh>,
    joint_count: usize,
    nodes: Vec<Entity>,
    joint_matrices: Vec<Mat4>,
    morph_weights: Vec<f32>,
    /// Per primitive of `mesh`: its batch in the back end's list and whether that batch takes
    /// joint matrices; `None` for a primitive the GPU leaves alone (no positions, or neither
    /// skinned nor morphed).
    batches: Vec<Option<(usize, bool)>>,
}

/// Where one GPU skinning frame's time went.
#[derive(Clone, Copy, Debug, Default)]
pub struct SkinTimes {
    /// Every instance's joint matrices and morph weights computed on the CPU.
    pub poses: std::time::Duration,
    /// Written to the back end's buffers.
    pub upload: std::time::Duration,
    /// From the submission until the GPU finished.
    pub gpu: std::time::Duration,
}

/// One primitive's vertices read back from the GPU: positions and normals, in the mesh
/// node's space.
pub type Deformed = (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>);

enum Skinner {
    #[cfg(feature = "wgpu")]
    Wgpu {
        skinner: sinew_skinning::gpu::wgpu_backend::WgpuSkinner,
        batches: Vec<sinew_skinning::gpu::wgpu_backend::WgpuBatch>,
    },
    #[cfg(feature = "vulkan")]
    Vulkan {
        skinner: sinew_skinning::gpu::vulkan::VulkanSkinner,
        batches: Vec<sinew_skinning::gpu::vulkan::VulkanBatch>,
    },
}

/// Every skinned or morphed mesh node of a world, skinned on one GPU back end.
pub struct GpuCrowd {
    skinner: Skinner,
    groups: Vec<Group>,
    device: String,
    backend: &'static str,
}

fn gpu_error(e: impl std::fmt::Display) -> String {
    format!("GPU skinning: {e}")
}

impl GpuCrowd {
    /// Starts the back end `name` (`wgpu` or `vulkan`) on its own device and uploads every
    /// deformable mesh of `world` once, with a batch sized for all of its nodes.
    pub fn new(name: &str, world: &mut World) -> Result<Self, String> {
        // Group the nodes by mesh (Arc identity): instances of one asset share one upload.
        let mut by_mesh: HashMap<*const Mesh, usize> = HashMap::new();
        let mut groups: Vec<Group> = Vec::new();
        for (entity, binding, skin) in world
            .query::<(Entity, &MeshBinding, Option<&SkinBinding>)>()
            .iter()
        {
            let mesh = &binding.mesh;
            let joint_count = skin.map_or(0, |s| s.joints.len());
            if !mesh.is_deformed(skin.is_some()) {
                continue;
            }
            let index = *by_mesh.entry(Arc::as_ptr(mesh)).or_insert_with(|| {
                groups.push(Group {
                    mesh: mesh.clone(),
                    joint_count,
                    nodes: Vec::new(),
                    joint_matrices: Vec::new(),
                    morph_weights: Vec::new(),
                    batches: Vec::new(),
                });
                groups.len() - 1
            });
            if groups[index].joint_count != joint_count {
                return Err(format!(
                    "{entity:?}: a mesh bound to skins of different joint counts"
                ));
            }
            groups[index].nodes.push(entity);
        }

        let mut packed = Vec::new();
        for group in &mut groups {
            for (i, primitive) in group.mesh.primitives.iter().enumerate() {
                let skinned = group.joint_count > 0 && primitive.is_skinnable();
                if primitive.positions.is_empty() || (!skinned && primitive.targets.is_empty()) {
                    group.batches.push(None);
                    continue;
                }
                let joint_count = if skinned { group.joint_count } else { 0 };
                let mesh = PackedMesh::from_primitive(primitive, joint_count)
                    .map_err(|e| format!("meshes: primitives[{i}]: {e}"))?;
                group.batches.push(Some((packed.len(), skinned)));
                packed.push((mesh, group.nodes.len() as u32));
            }
        }

        let (skinner, device, backend) = match name {
            #[cfg(feature = "wgpu")]
            "wgpu" => {
                use sinew_skinning::gpu::wgpu_backend::WgpuSkinner;
                let skinner = WgpuSkinner::standalone().map_err(gpu_error)?;
                let batches = packed
                    .iter()
                    .map(|(mesh, instances)| {
                        let uploaded = skinner.upload_mesh(mesh)?;
                        skinner.create_batch(&uploaded, *instances)
                    })
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(gpu_error)?;
                let device = skinner.adapter_name();
                (Skinner::Wgpu { skinner, batches }, device, "wgpu")
            }
            #[cfg(feature = "vulkan")]
            "vulkan" => {
                use sinew_skinning::gpu::vulkan::VulkanSkinner;
                let mut skinner = VulkanSkinner::standalone().map_err(gpu_error)?;
                let batches = packed
                    .iter()
                    .map(|(mesh, instances)| {
                        let uploaded = skinner.upload_mesh(mesh)?;
                        skinner.create_batch(&uploaded, *instances)
                    })
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(gpu_error)?;
                let device = skinner.device_name().to_string();
                (Skinner::Vulkan { skinner, batches }, device, "vulkan")
            }
            other => {
                return Err(format!(
                    "--backend {other}: this sinew was built without that back end \
                     (rebuild with `--features {other}`)"
                ))
            }
        };
        Ok(Self {
            skinner,
            groups,
            device,
            backend,
        })
    }

    /// `wgpu (device name)`.
    pub fn describe(&self) -> String {
        format!("{} ({})", self.backend, self.device)
    }

    /// Gathers every node's joint matrices and morph weights, uploads them (one write per
    /// batch), skins all batches in one submission and waits for the GPU; returns how long
    /// each of the three took.
    pub fn skin(&mut self, world: &mut World) -> Result<SkinTimes, String> {
        let start = Instant::now();
        for group in &mut self.groups {
            fill_pose(world, group)?;
        }
        let posed = Instant::now();
        let uploaded = match &mut self.skinner {
            #[cfg(feature = "wgpu")]
            Skinner::Wgpu { skinner, batches } => {
                write_poses(&self.groups, batches, |b, j, w| skinner.write_pose(b, j, w))?;
                let uploaded = Instant::now();
                let all: Vec<_> = batches.iter().collect();
                skinner.skin(&all).map_err(gpu_error)?;
                skinner.wait().map_err(gpu_error)?;
                uploaded
            }
            #[cfg(feature = "vulkan")]
            Skinner::Vulkan { skinner, batches } => {
                write_poses(&self.groups, batches, |b, j, w| skinner.write_pose(b, j, w))?;
                let uploaded = Instant::now();
                let all: Vec<_> = batches.iter().collect();
                skinner.skin(&all).map_err(gpu_error)?;
                uploaded
            }
        };
        Ok(SkinTimes {
            poses: posed - start,
            upload: uploaded - posed,
            gpu: uploaded.elapsed(),
        })
    }

    /// The vertices of the last [`skin`](Self::skin), per mesh node entity and primitive index
    /// (for tools and tests: this copies every output buffer back to the CPU).
    pub fn read_back(&mut self) -> Result<HashMap<(Entity, usize), Deformed>, String> {
        let mut out = HashMap::new();
        for group in &self.groups {
            for (primitive, batch) in group.batches.iter().enumerate() {
                let Some((batch, _)) = *batch else { continue };
                let read = match &mut self.skinner {
                    #[cfg(feature = "wgpu")]
                    Skinner::Wgpu { skinner, batches } => skinner.read_back(&batches[batch]),
                    #[cfg(feature = "vulkan")]
                    Skinner::Vulkan { skinner, batches } => skinner.read_back(&batches[batch]),
                }
                .map_err(gpu_error)?;
                for (i, &node) in group.nodes.iter().enumerate() {
                    let range = read.instance_range(i as u32);
                    let normals = read.normals.as_ref().map(|n| n[range.clone()].to_vec());
                    out.insert((node, primitive), (read.positions[range].to_vec(), normals));
                }
            }
        }
        Ok(out)
    }
}

/// Uploads every group's pose to its primitives' batches through the back end's
/// `write_pose` (joint matrices only to the batches of skinned primitives, morph weights only
/// to primitives with morph targets).
fn write_poses<B, E: std::fmt::Display>(
    groups: &[Group],
    batches: &mut [B],
    mut write_pose: impl FnMut(&mut B, &[Mat4], &[f32]) -> Result<(), E>,
) -> Result<(), String> {
    for group in groups {
        for (primitive, batch) in group.mesh.primitives.iter().zip(&group.batches) {
            let Some((batch, skinned)) = *batch else {
                continue;
            };
            let joints: &[Mat4] = if skinned { &group.joint_matrices } else { &[] };
            let weights: &[f32] = if primitive.targets.is_empty() {
                &[]
            } else {
                &group.morph_weights
            };
            write_pose(&mut batches[batch], joints, weights).map_err(gpu_error)?;
        }
    }
    Ok(())
}

/// Writes `group`'s joint matrices (`inverse(mesh node global) · joint global · IBM`, glTF
/// 2.0 §3.7.3) and morph weights for this frame, instance-major, instances in parallel.
fn fill_pose(world: &World, group: &mut Group) -> Result<(), String> {
    let joints = group.joint_count;
    let targets = group.mesh.morph_target_count();
    let count = group.nodes.len();
    // At least one slot an instance, so that each instance gets its own piece of both
    // (`par_chunks_mut(0)` would panic); a group without joints or targets never uploads
    // those slots (see `write_poses`).
    group
        .joint_matrices
        .resize(joints.max(1) * count, Mat4::IDENTITY);
    group.morph_weights.resize(targets.max(1) * count, 0.0);
    // Views, shared by every task: lookups through them touch no shared counter.
    let nodes = world.view::<(
        &GlobalTransform,
        Option<&SkinBinding>,
        Option<&MorphWeights>,
    )>();
    let joint_globals = world.view::<&GlobalTransform>();
    let default_weights = &group.mesh.weights;
    let matrices = group.joint_matrices.par_chunks_mut(joints.max(1));
    let weights = group.morph_weights.par_chunks_mut(targets.max(1));
    group
        .nodes
        .par_iter()
        .zip(matrices)
        .zip(weights)
        .try_for_each(|((&node, matrices), weights)| {
            let (global, skin, morph) = nodes
                .get(node)
                .ok_or_else(|| format!("{node:?}: no GlobalTransform"))?;
            if joints > 0 {
                let skin = skin.ok_or_else(|| format!("{node:?}: no SkinBinding"))?;
                let global = global.0.to_mat4();
                joint_matrices_in_view(&joint_globals, skin, global, matrices)
                    .map_err(|e| format!("{node:?}: {e}"))?;
            }
            if targets > 0 {
                match morph {
                    Some(w) if w.0.len() == targets => weights.copy_from_slice(&w.0),
                    _ => weights.copy_from_slice(default_weights),
                }
            }
            Ok(())
        })
}
