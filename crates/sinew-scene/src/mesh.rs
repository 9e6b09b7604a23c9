//! Meshes: primitives with decoded vertex streams and morph targets (glTF 2.0 §3.7.2).
//!
//! Every stream is decoded once at load into a typed array of `f32` (or `u16` for joint
//! indices) whatever its component type in the file: normalized integers are converted with
//! the spec's formulas (§3.11 "Animations", table of `normalized` conversions), sparse
//! accessors are applied, and every stream of a primitive has [`Primitive::vertex_count`]
//! elements.

use std::sync::Arc;

/// How a primitive's vertices form geometry (glTF `primitive.mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum PrimitiveMode {
    /// 0
    Points,
    /// 1
    Lines,
    /// 2
    LineLoop,
    /// 3
    LineStrip,
    /// 4 (the default)
    #[default]
    Triangles,
    /// 5
    TriangleStrip,
    /// 6
    TriangleFan,
}

impl PrimitiveMode {
    /// The glTF `mode` number.
    pub fn as_gltf_u32(self) -> u32 {
        self as u32
    }

    /// The mode for a glTF `mode` number, `None` if it is not one of 0..=6.
    pub fn from_gltf_u32(mode: u32) -> Option<Self> {
        Some(match mode {
            0 => Self::Points,
            1 => Self::Lines,
            2 => Self::LineLoop,
            3 => Self::LineStrip,
            4 => Self::Triangles,
            5 => Self::TriangleStrip,
            6 => Self::TriangleFan,
            _ => return None,
        })
    }
}

/// One morph target: per-vertex displacements added to the base streams, scaled by the
/// target's weight (glTF 2.0 §3.7.2.2 "Morph Targets"). A stream absent here displaces nothing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MorphTarget {
    /// POSITION deltas.
    pub positions: Option<Vec<[f32; 3]>>,
    /// NORMAL deltas.
    pub normals: Option<Vec<[f32; 3]>>,
    /// TANGENT deltas (xyz only; a morph target has no handedness).
    pub tangents: Option<Vec<[f32; 3]>>,
}

/// Geometry drawn with one material (glTF `mesh.primitives[i]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Primitive {
    /// Topology.
    pub mode: PrimitiveMode,
    /// Vertex indices, or `None` for non-indexed drawing. Every index is `< vertex_count`.
    pub indices: Option<Vec<u32>>,
    /// The glTF material index, if any.
    pub material: Option<usize>,
    /// Number of vertices (the count of every stream below).
    pub vertex_count: usize,
    /// POSITION, in the mesh's local space. Empty when the primitive has no POSITION
    /// (the spec lets clients skip drawing such primitives).
    pub positions: Vec<[f32; 3]>,
    /// NORMAL, unit length.
    pub normals: Option<Vec<[f32; 3]>>,
    /// TANGENT: xyz unit vector, w = ±1 handedness of the bitangent.
    pub tangents: Option<Vec<[f32; 4]>>,
    /// TEXCOORD_0, TEXCOORD_1, … in set order.
    pub texcoords: Vec<Vec<[f32; 2]>>,
    /// COLOR_0, COLOR_1, … as linear RGBA (alpha 1 for VEC3 colours).
    pub colors: Vec<Vec<[f32; 4]>>,
    /// JOINTS_0, JOINTS_1, …: indices into the skin's joint list.
    pub joints: Vec<Vec<[u16; 4]>>,
    /// WEIGHTS_0, WEIGHTS_1, …, as stored (decoded to floats, not renormalized).
    pub weights: Vec<Vec<[f32; 4]>>,
    /// Morph targets, in glTF order.
    pub targets: Vec<MorphTarget>,
}

impl Primitive {
    /// Whether the primitive has the streams linear blend skinning needs
    /// (at least one JOINTS_n/WEIGHTS_n pair).
    pub fn is_skinnable(&self) -> bool {
        !self.joints.is_empty() && !self.weights.is_empty()
    }

    /// The axis-aligned box around the positions, `None` when there are none.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
            )
        }))
    }
}

/// A mesh (glTF `meshes[i]`), shared by every instance through `Arc`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// The primitives, in glTF order.
    pub primitives: Vec<Primitive>,
    /// Default morph target weights (`mesh.weights`), or zeros, one per morph target.
    pub weights: Vec<f32>,
}

impl Mesh {
    /// Number of morph targets (the same for every primitive, per the spec).
    pub fn morph_target_count(&self) -> usize {
        self.primitives.first().map_or(0, |p| p.targets.len())
    }

    /// Whether skinning or morphing changes this mesh's vertices on a node that has a skin
    /// (`skinned`) or not: it has morph targets (glTF 2.0 §3.7.2.2), or its node has a skin
    /// and some primitive has JOINTS_n/WEIGHTS_n (§3.7.3). The one rule the CPU and GPU
    /// skinning systems and the benchmarks' vertex counts share.
    pub fn is_deformed(&self, skinned: bool) -> bool {
        self.morph_target_count() > 0
            || (skinned && self.primitives.iter().any(Primitive::is_skinnable))
    }
}

/// Convenience alias: meshes are always shared.
pub type SharedMesh = Arc<Mesh>;
