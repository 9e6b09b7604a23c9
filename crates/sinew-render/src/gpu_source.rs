//! The GPU vertex source: the batches of `GpuSkinningSystem<WgpuSkinner>` drawn in place.
//!
//! Each batch is drawn with one indexed draw call for all its instances: the vertex shader
//! (`vs_skinned`) reads the batch's output buffer as a storage buffer at
//! `base_offset + instance_index · instance_stride + stream offset + vertex_index · stride`
//! (the [`OutputLayout`] rule), and the instance's mesh node matrix from a per-batch storage
//! buffer. The deformed streams never leave the GPU; only what skinning does not change —
//! `COLOR_0`, the base colour texture's coordinates and the indices — comes from static
//! buffers uploaded once per primitive and material.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use sinew_scene::glam::{Mat3, Mat4};
use sinew_scene::hecs::World;
use sinew_scene::{GlobalTransform, Material, Mesh, MeshBinding};
use sinew_skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew_skinning::gpu::{GpuSkinningSystem, OutputLayout};

use crate::cpu_source::{list_indices, texture_coordinates, vertex_color, Topology};
use crate::{wgpu, RenderError};

/// The static per-vertex streams of a GPU-skinned primitive (vertex buffer of `vs_skinned`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct StaticVertex {
    /// `COLOR_0` (white without one).
    pub color: [f32; 4],
    /// The base colour texture's coordinates, `KHR_texture_transform` applied.
    pub uv: [f32; 2],
}

/// One batch of the GPU skinning system, ready to draw in place: its output buffer and
/// layout, what it skins, and each instance's mesh node matrix. Made by [`gpu_batches`].
#[derive(Clone, Debug)]
pub struct GpuBatch {
    /// The batch's output buffer (usage `VERTEX | STORAGE`; bound as a read-only storage
    /// buffer).
    pub buffer: wgpu::Buffer,
    /// Where each instance's skinned vertices are in it.
    pub layout: OutputLayout,
    /// The skinned mesh.
    pub mesh: Arc<Mesh>,
    /// The primitive's index in the mesh.
    pub primitive: usize,
    /// The primitive's material (`None`: the default material).
    pub material: Option<usize>,
    /// Instance `i`'s mesh node global matrix: the skinned vertices are in the node's space.
    pub models: Vec<Mat4>,
}

/// Every batch `system` skinned in its last `prepare`, with the instances' node matrices
/// read from `world` (a node without a `GlobalTransform` is drawn at the origin).
pub fn gpu_batches(system: &GpuSkinningSystem<WgpuSkinner>, world: &World) -> Vec<GpuBatch> {
    system
        .batches()
        .map(|batch| {
            let material = batch.nodes.first().and_then(|&node| {
                let binding = world.get::<&MeshBinding>(node).ok()?;
                binding.materials.get(batch.primitive).copied().flatten()
            });
            let models = batch
                .nodes
                .iter()
                .map(|&node| {
                    world
                        .get::<&GlobalTransform>(node)
                        .map_or(Mat4::IDENTITY, |g| g.0.to_mat4())
                })
                .collect();
            GpuBatch {
                buffer: batch.buffer,
                layout: batch.layout,
                mesh: batch.mesh.clone(),
                primitive: batch.primitive,
                material,
                models,
            }
        })
        .collect()
}

/// The `Batch` uniform of the shader (group 2, binding 0): the layout in 4-byte words.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub(crate) struct BatchUniform {
    base: u32,
    instance_stride: u32,
    position_offset: u32,
    position_stride: u32,
    normal_offset: u32,
    normal_stride: u32,
    _pad: [u32; 2],
}

impl BatchUniform {
    /// The words of `layout`, or an error when it does not fit the shader's 32-bit word
    /// indices.
    pub(crate) fn new(layout: &OutputLayout) -> Result<Self, RenderError> {
        let word = |bytes: u64| {
            u32::try_from(bytes / 4).map_err(|_| {
                RenderError::Input(format!(
                    "GPU batch: output offset {bytes} is beyond 32-bit word indices"
                ))
            })
        };
        // The shader reads the first three floats of each stream (Float32x3 or Float32x4).
        let end = layout.end();
        word(end)?;
        let (normal_offset, normal_stride) = match layout.normal {
            Some(n) => (word(n.offset)?, word(n.stride)?),
            None => (0, 0),
        };
        Ok(Self {
            base: word(layout.base_offset)?,
            instance_stride: word(layout.instance_stride)?,
            position_offset: word(layout.position.offset)?,
            position_stride: word(layout.position.stride)?,
            normal_offset,
            normal_stride,
            _pad: [0; 2],
        })
    }
}

/// Instance `i`'s record in the shader's `instances` (group 2, binding 1): the node matrix
/// and its normal matrix, the inverse transpose of the upper 3×3 (for non-uniform scale).
pub(crate) fn instance_records(models: &[Mat4]) -> Vec<[Mat4; 2]> {
    models
        .iter()
        .map(|m| {
            [
                *m,
                Mat4::from_mat3(Mat3::from_mat4(*m).inverse().transpose()),
            ]
        })
        .collect()
}

/// The static streams and indices of one primitive with one material, on the device.
pub(crate) struct StaticStreams {
    pub(crate) vertices: wgpu::Buffer,
    pub(crate) indices: wgpu::Buffer,
    pub(crate) index_count: u32,
    pub(crate) topology: Topology,
    /// Kept so that the key's mesh address is not reused while the entry lives.
    _mesh: Arc<Mesh>,
    /// The renderer's frame that last drew it.
    pub(crate) last_used: u64,
}

/// Which static streams a batch needs: the mesh's address, the primitive, the material.
pub(crate) type StaticKey = (usize, usize, Option<usize>);

impl StaticStreams {
    /// The key of `batch`'s streams.
    pub(crate) fn key(batch: &GpuBatch) -> StaticKey {
        (
            Arc::as_ptr(&batch.mesh) as usize,
            batch.primitive,
            batch.material,
        )
    }

    /// Uploads `batch`'s primitive's colours, texture coordinates (for `material`) and list
    /// indices; `None` for a primitive index out of the mesh's range.
    pub(crate) fn upload(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        batch: &GpuBatch,
        material: Option<&Material>,
        frame: u64,
    ) -> Option<Self> {
        let prim = batch.mesh.primitives.get(batch.primitive)?;
        let uvs = texture_coordinates(prim, material);
        let vertices: Vec<StaticVertex> = (0..prim.positions.len())
            .map(|v| StaticVertex {
                color: vertex_color(prim, v),
                uv: uvs
                    .as_ref()
                    .and_then(|uv| uv.get(v))
                    .copied()
                    .unwrap_or([0.0; 2]),
            })
            .collect();
        let (topology, indices) = list_indices(prim);
        let buffer = |label, bytes: &[u8], usage| {
            let b = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).max(4).next_multiple_of(4),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&b, 0, bytes);
            b
        };
        Some(Self {
            vertices: buffer(
                "static streams",
                bytemuck::cast_slice(&vertices),
                wgpu::BufferUsages::VERTEX,
            ),
            indices: buffer(
                "static indices",
                bytemuck::cast_slice(&indices),
                wgpu::BufferUsages::INDEX,
            ),
            index_count: indices.len() as u32,
            topology,
            _mesh: batch.mesh.clone(),
            last_used: frame,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_skinning::gpu::{Arrangement, OutputFormat, PackedMesh, VertexFormat};

    #[test]
    fn the_batch_uniform_is_the_layout_in_words() {
        let mesh = PackedMesh {
            vertex_count: 10,
            has_normals: true,
            ..Default::default()
        };
        let separate = OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            ..OutputFormat::default()
        };
        let mut layout = separate.layout(&mesh, 4);
        layout.base_offset = 64;
        let u = BatchUniform::new(&layout).unwrap();
        // Instance: 10 positions (30 words), then 10 normals.
        assert_eq!(
            (
                u.base,
                u.instance_stride,
                u.position_offset,
                u.position_stride
            ),
            (16, 60, 0, 3)
        );
        assert_eq!((u.normal_offset, u.normal_stride), (30, 3));
        let interleaved = OutputFormat::default().layout(&mesh, 4);
        let u = BatchUniform::new(&interleaved).unwrap();
        assert_eq!(
            (u.position_stride, u.normal_offset, u.normal_stride),
            (8, 4, 8)
        );
        let positions_only = OutputFormat {
            normals: false,
            ..OutputFormat::default()
        }
        .layout(&mesh, 1);
        assert_eq!(BatchUniform::new(&positions_only).unwrap().normal_stride, 0);
        layout.base_offset = 1 << 40;
        assert!(BatchUniform::new(&layout).is_err());
    }

    #[test]
    fn normal_matrices_undo_non_uniform_scale() {
        let model = Mat4::from_scale(sinew_scene::glam::Vec3::new(2.0, 1.0, 1.0));
        let [m, n] = instance_records(&[model])[0];
        assert_eq!(m, model);
        // A normal of the plane x = y keeps perpendicular to it after the scale.
        let tangent = model.transform_vector3(sinew_scene::glam::Vec3::new(1.0, 1.0, 0.0));
        let normal = n.transform_vector3(sinew_scene::glam::Vec3::new(1.0, -1.0, 0.0));
        assert!(tangent.dot(normal).abs() < 1e-6);
    }
}
