//! The CPU vertex source: every primitive of every mesh node of a world gathered into
//! world-space [`Draw`]s (skinned by `SkinningSystem`, read back from a GPU, or as the mesh
//! has them), uploaded by the renderer each frame.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};
use sinew_scene::glam::{Mat3, Vec3};
use sinew_scene::hecs::{Entity, World};
use sinew_scene::{GlobalTransform, Material, MeshBinding, Primitive, PrimitiveMode, TextureRef};
use sinew_skinning::gpu::wgpu_backend::WgpuSkinnedMesh;
use sinew_skinning::SkinnedMesh;

/// One vertex as the shader reads it, in world space.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// World-space position.
    pub position: [f32; 3],
    /// World-space unit normal; zero when the primitive has none (the shader then shades
    /// the face flat).
    pub normal: [f32; 3],
    /// `COLOR_0` (white without one).
    pub color: [f32; 4],
    /// The base colour texture's coordinates, `KHR_texture_transform` applied.
    pub uv: [f32; 2],
}

/// How a draw's indices connect its vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Topology {
    /// A triangle list.
    Triangles,
    /// A line list.
    Lines,
    /// A point list.
    Points,
}

/// One primitive of one mesh node, ready to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    /// Index into the asset's materials; `None`: the default material.
    pub material: Option<usize>,
    /// What the indices make.
    pub topology: Topology,
    /// The vertices, in world space.
    pub vertices: Vec<Vertex>,
    /// As a list of `topology` (strips, fans and loops unrolled).
    pub indices: Vec<u32>,
}

/// One primitive's vertices from elsewhere (a GPU back end's read-back): positions and
/// normals in the mesh node's space.
pub type Deformed = (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>);

/// What [`gather_with`] takes besides the world.
#[derive(Clone, Copy, Debug, Default)]
pub struct GatherOptions<'a> {
    /// Vertices to draw instead of the node's, by mesh node and primitive index (a GPU back
    /// end's read-back); used when the counts match.
    pub replaced: Option<&'a HashMap<(Entity, usize), Deformed>>,
    /// Leave out the primitives the GPU skinning system skins ([`WgpuSkinnedMesh`] names a
    /// slot for them): the renderer draws those in place from its batches.
    pub skip_gpu_skinned: bool,
}

/// Every primitive of every mesh node in `world`, in world space: as `SkinningSystem`
/// deformed them ([`SkinnedMesh`]), else as the mesh has them. `materials` are the asset's
/// (for the base colour texture's coordinate set and transform).
pub fn gather(world: &World, materials: &[Material]) -> Vec<Draw> {
    gather_with(world, materials, &GatherOptions::default())
}

/// [`gather`] with vertices replaced or GPU-skinned primitives left out (see
/// [`GatherOptions`]).
pub fn gather_with(world: &World, materials: &[Material], options: &GatherOptions) -> Vec<Draw> {
    let mut draws = Vec::new();
    let mut query = world.query::<(
        Entity,
        &MeshBinding,
        &GlobalTransform,
        Option<&SkinnedMesh>,
        Option<&WgpuSkinnedMesh>,
    )>();
    for (entity, binding, global, deformed, on_gpu) in query.iter() {
        let g = global.0.to_mat4();
        // Normals go through the inverse transpose of the upper 3×3 (non-uniform scale).
        let normal_matrix = Mat3::from_mat4(g).inverse().transpose();
        for (index, prim) in binding.mesh.primitives.iter().enumerate() {
            if prim.positions.is_empty() {
                continue; // clients may skip primitives without POSITION (glTF 2.0 §3.7.2.1)
            }
            let skinned_on_gpu = on_gpu
                .and_then(|o| o.primitives.get(index))
                .is_some_and(Option::is_some);
            if options.skip_gpu_skinned && skinned_on_gpu {
                continue;
            }
            let from_gpu = options.replaced.and_then(|g| g.get(&(entity, index)));
            let from_cpu = deformed.and_then(|d| d.primitives.get(index));
            let (positions, normals) = match (from_gpu, from_cpu) {
                (Some((p, n)), _) if p.len() == prim.positions.len() => (p, n.as_ref()),
                (_, Some(d)) if d.positions.len() == prim.positions.len() => {
                    (&d.positions, d.normals.as_ref())
                }
                _ => (&prim.positions, prim.normals.as_ref()),
            };
            let material = binding.materials.get(index).copied().flatten();
            let uvs = texture_coordinates(prim, material.and_then(|m| materials.get(m)));
            let vertices = (0..positions.len())
                .map(|v| {
                    let n = normals.and_then(|n| n.get(v)).map_or(Vec3::ZERO, |&n| {
                        (normal_matrix * Vec3::from(n)).normalize_or_zero()
                    });
                    Vertex {
                        position: g.transform_point3(Vec3::from(positions[v])).to_array(),
                        normal: n.to_array(),
                        color: vertex_color(prim, v),
                        uv: uvs
                            .as_ref()
                            .and_then(|uv| uv.get(v))
                            .copied()
                            .unwrap_or([0.0; 2]),
                    }
                })
                .collect();
            let (topology, indices) = list_indices(prim);
            draws.push(Draw {
                material,
                topology,
                vertices,
                indices,
            });
        }
    }
    draws
}

/// `COLOR_0` of vertex `v`, white without one.
pub(crate) fn vertex_color(prim: &Primitive, v: usize) -> [f32; 4] {
    prim.colors
        .first()
        .and_then(|c| c.get(v))
        .copied()
        .unwrap_or([1.0; 4])
}

/// The base colour texture's coordinates of every vertex of `prim` (`None` without a
/// texture or without that coordinate set), `KHR_texture_transform` applied: its
/// `uv' = T · R · S · uv`, with R the rotation matrix its spec gives ((cos, sin), (−sin, cos)).
pub(crate) fn texture_coordinates(
    prim: &Primitive,
    material: Option<&Material>,
) -> Option<Vec<[f32; 2]>> {
    let texture = base_color(material?).1?;
    let set = texture
        .transform
        .and_then(|x| x.tex_coord)
        .unwrap_or(texture.tex_coord);
    let uv = prim.texcoords.get(set as usize)?;
    let transform = texture
        .transform
        .map(|x| (x.rotation.sin_cos(), x.scale, x.offset));
    Some(
        uv.iter()
            .map(|&[u, w]| match transform {
                Some(((s, c), scale, offset)) => {
                    let (su, sv) = (scale[0] * u, scale[1] * w);
                    [c * su + s * sv + offset[0], -s * su + c * sv + offset[1]]
                }
                None => [u, w],
            })
            .collect(),
    )
}

/// The base colour factor and texture the shader multiplies: the metallic-roughness ones,
/// or the diffuse ones of `KHR_materials_pbrSpecularGlossiness`.
pub fn base_color(material: &Material) -> ([f32; 4], Option<TextureRef>) {
    match &material.specular_glossiness {
        Some(sg) => (sg.diffuse_factor, sg.diffuse_texture),
        None => (material.base_color_factor, material.base_color_texture),
    }
}

/// The primitive's indices as a plain list of its topology (glTF 2.0 §3.7.2.1): strips and
/// fans unrolled into triangles, strips and loops into line segments.
pub fn list_indices(prim: &Primitive) -> (Topology, Vec<u32>) {
    let index: Vec<u32> = match &prim.indices {
        Some(i) => i.clone(),
        None => (0..prim.positions.len() as u32).collect(),
    };
    let n = index.len();
    match prim.mode {
        PrimitiveMode::Points => (Topology::Points, index),
        PrimitiveMode::Lines => (Topology::Lines, index[..n - n % 2].to_vec()),
        PrimitiveMode::LineStrip | PrimitiveMode::LineLoop => {
            let mut out: Vec<u32> = index.windows(2).flatten().copied().collect();
            if prim.mode == PrimitiveMode::LineLoop && n > 2 {
                out.extend([index[n - 1], index[0]]);
            }
            (Topology::Lines, out)
        }
        PrimitiveMode::Triangles => (Topology::Triangles, index[..n - n % 3].to_vec()),
        PrimitiveMode::TriangleStrip => (
            Topology::Triangles,
            (0..n.saturating_sub(2))
                .flat_map(|i| match i % 2 {
                    0 => [index[i], index[i + 1], index[i + 2]],
                    _ => [index[i + 1], index[i], index[i + 2]],
                })
                .collect(),
        ),
        PrimitiveMode::TriangleFan => (
            Topology::Triangles,
            (1..n.saturating_sub(1))
                .flat_map(|i| [index[i], index[i + 1], index[0]])
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn primitive(mode: PrimitiveMode, vertices: usize, indices: Option<Vec<u32>>) -> Primitive {
        Primitive {
            mode,
            indices,
            vertex_count: vertices,
            positions: vec![[0.0; 3]; vertices],
            ..Default::default()
        }
    }

    #[test]
    fn topologies_become_lists() {
        // glTF 2.0 §3.7.2.1: strip triangle i is (i, i+1, i+2), odd ones (i+1, i, i+2).
        let strip = primitive(PrimitiveMode::TriangleStrip, 5, None);
        assert_eq!(
            list_indices(&strip),
            (Topology::Triangles, vec![0, 1, 2, 2, 1, 3, 2, 3, 4])
        );
        let fan = primitive(PrimitiveMode::TriangleFan, 4, Some(vec![3, 2, 1, 0]));
        assert_eq!(
            list_indices(&fan),
            (Topology::Triangles, vec![2, 1, 3, 1, 0, 3])
        );
        let looped = primitive(PrimitiveMode::LineLoop, 3, None);
        assert_eq!(
            list_indices(&looped),
            (Topology::Lines, vec![0, 1, 1, 2, 2, 0])
        );
        let strip = primitive(PrimitiveMode::LineStrip, 3, None);
        assert_eq!(list_indices(&strip), (Topology::Lines, vec![0, 1, 1, 2]));
        // Incomplete trailing primitives are dropped; too few vertices draw nothing.
        let lines = primitive(PrimitiveMode::Lines, 3, None);
        assert_eq!(list_indices(&lines), (Topology::Lines, vec![0, 1]));
        let triangles = primitive(PrimitiveMode::Triangles, 4, None);
        assert_eq!(
            list_indices(&triangles),
            (Topology::Triangles, vec![0, 1, 2])
        );
        for mode in [PrimitiveMode::TriangleStrip, PrimitiveMode::TriangleFan] {
            assert!(list_indices(&primitive(mode, 2, None)).1.is_empty());
        }
        assert!(list_indices(&primitive(PrimitiveMode::LineStrip, 1, None))
            .1
            .is_empty());
        let points = primitive(PrimitiveMode::Points, 2, None);
        assert_eq!(list_indices(&points), (Topology::Points, vec![0, 1]));
    }

    #[test]
    fn the_demo_gathers_every_primitive() {
        let demo = sinew_gltf::GltfAsset::demo();
        let mut world = World::new();
        demo.spawn(&mut world).unwrap();
        let draws = gather(&world, &demo.materials);
        let primitives: usize = demo.meshes.iter().map(|m| m.primitives.len()).sum();
        assert_eq!(draws.len(), primitives);
        let vertices: usize = draws.iter().map(|d| d.vertices.len()).sum();
        let expected: usize = demo
            .meshes
            .iter()
            .flat_map(|m| &m.primitives)
            .map(|p| p.positions.len())
            .sum();
        assert_eq!(vertices, expected);
        assert!(draws.iter().all(|d| d.topology == Topology::Triangles));
        // A primitive the GPU skins is left out only when asked.
        let skipped = gather_with(
            &world,
            &demo.materials,
            &GatherOptions {
                skip_gpu_skinned: true,
                ..Default::default()
            },
        );
        assert_eq!(
            skipped.len(),
            draws.len(),
            "no WgpuSkinnedMesh: nothing left out"
        );
    }
}
