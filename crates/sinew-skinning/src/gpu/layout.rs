//! Where the GPU back ends write skinned vertices: [`OutputFormat`] (what an engine asks for,
//! whatever the primitive), [`OutputLayout`] (the exact byte layout of one batch's output)
//! and [`ReadBack`] (the output copied back to the CPU).

use super::{GpuError, PackedMesh, Result};

/// How one stream's vertices are stored: 3 or 4 `f32`s (the names of wgpu's
/// `VertexFormat`s, which a vertex attribute reading the stream uses).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum VertexFormat {
    /// `x, y, z` (12 bytes). A tangent stored this way loses its handedness `w`.
    Float32x3,
    /// `x, y, z, w` (16 bytes): `w` is 1 for positions, 0 for normals and the handedness
    /// (±1) for tangents.
    #[default]
    Float32x4,
}

impl VertexFormat {
    /// Floats per vertex (3 or 4).
    pub fn components(self) -> u32 {
        match self {
            Self::Float32x3 => 3,
            Self::Float32x4 => 4,
        }
    }

    /// Bytes per vertex (12 or 16).
    pub fn size(self) -> u64 {
        4 * self.components() as u64
    }
}

/// Where one stream (position, normal or tangent) of an instance lies in an output buffer:
/// vertex `v` starts at byte `offset + v · stride` from the instance's first byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StreamPlacement {
    /// Bytes from the instance's first byte to the stream's vertex 0.
    pub offset: u64,
    /// Bytes from one vertex of the stream to the next (`array_stride` of the vertex buffer
    /// layout that reads it).
    pub stride: u64,
    /// 3 or 4 floats.
    pub format: VertexFormat,
}

/// How the streams of a vertex are arranged in an [`OutputFormat`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Arrangement {
    /// One record per vertex: position, then normal, then tangent (those written), one
    /// `array_stride` for all: bind the buffer once.
    #[default]
    Interleaved,
    /// Each stream contiguous, one after the other within an instance (all positions, then
    /// all normals, then all tangents): bind the buffer once per stream, at the stream's
    /// offset.
    Separate,
}

/// What an engine asks the GPU back ends to write for each instance of a primitive,
/// whatever the primitive: the [`OutputLayout`] of a batch follows from it
/// ([`layout`](Self::layout)). UVs, colours and indices are not deformed, so they stay in the
/// engine's static vertex buffers.
///
/// The default is every stream the primitive has, `Float32x4`, interleaved.
///
/// ```
/// use sinew_skinning::gpu::{Arrangement, OutputFormat, VertexFormat};
///
/// // Positions and normals as packed vec3s, interleaved, no tangents: 24 bytes a vertex.
/// let format = OutputFormat {
///     format: VertexFormat::Float32x3,
///     tangents: false,
///     ..OutputFormat::default()
/// };
/// assert_eq!(format.arrangement, Arrangement::Interleaved);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct OutputFormat {
    /// Floats per position and normal.
    pub format: VertexFormat,
    /// Floats per tangent (`Float32x3` drops the handedness).
    pub tangent_format: VertexFormat,
    /// Write normals when the primitive has NORMAL.
    pub normals: bool,
    /// Write tangents when the primitive has TANGENT.
    pub tangents: bool,
    /// Interleaved records or separate streams.
    pub arrangement: Arrangement,
}

impl Default for OutputFormat {
    fn default() -> Self {
        Self {
            format: VertexFormat::Float32x4,
            tangent_format: VertexFormat::Float32x4,
            normals: true,
            tangents: true,
            arrangement: Arrangement::Interleaved,
        }
    }
}

impl OutputFormat {
    /// The layout of `instance_count` instances of `mesh` in this format, from byte 0 of a
    /// buffer (add a [`base_offset`](OutputLayout::base_offset) to place it elsewhere).
    pub fn layout(&self, mesh: &PackedMesh, instance_count: u32) -> OutputLayout {
        let n = mesh.vertex_count as u64;
        let mut streams = vec![self.format];
        let normal = (mesh.has_normals && self.normals).then(|| {
            streams.push(self.format);
            streams.len() - 1
        });
        let tangent = (mesh.has_tangents && self.tangents).then(|| {
            streams.push(self.tangent_format);
            streams.len() - 1
        });
        let record: u64 = streams.iter().map(|f| f.size()).sum();
        let mut placements = Vec::with_capacity(streams.len());
        let mut offset = 0;
        for f in &streams {
            match self.arrangement {
                Arrangement::Interleaved => {
                    placements.push(StreamPlacement {
                        offset,
                        stride: record,
                        format: *f,
                    });
                    offset += f.size();
                }
                Arrangement::Separate => {
                    placements.push(StreamPlacement {
                        offset,
                        stride: f.size(),
                        format: *f,
                    });
                    offset += f.size() * n;
                }
            }
        }
        OutputLayout {
            vertex_count: mesh.vertex_count,
            instance_count,
            base_offset: 0,
            instance_stride: record * n,
            position: placements[0],
            normal: normal.map(|i| placements[i]),
            tangent: tangent.map(|i| placements[i]),
        }
    }
}

/// The exact layout of a batch's output buffer. All sizes in bytes, all multiples of 4.
///
/// Stream `s` of instance `i`, vertex `v` starts at byte
/// `base_offset + i · instance_stride + s.offset + v · s.stride`.
///
/// To draw instance `i` of a stream, bind the buffer as a vertex buffer at byte
/// `base_offset + i · instance_stride + s.offset` (or at `base_offset + s.offset` with a base
/// vertex of `i · instance_stride / s.stride` when that divides) with `array_stride =
/// s.stride` and an attribute of `s.format` at offset 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct OutputLayout {
    /// Vertices per instance.
    pub vertex_count: u32,
    /// Instances the buffer has room for.
    pub instance_count: u32,
    /// Byte of the buffer where instance 0 starts.
    pub base_offset: u64,
    /// Bytes from one instance's first byte to the next's.
    pub instance_stride: u64,
    /// The skinned positions (`w` = 1 in `Float32x4`).
    pub position: StreamPlacement,
    /// The skinned unit normals (`w` = 0), if written.
    pub normal: Option<StreamPlacement>,
    /// The skinned unit tangents (`w` = handedness), if written.
    pub tangent: Option<StreamPlacement>,
}

impl OutputLayout {
    /// The streams written, in the order position, normal, tangent.
    pub fn streams(&self) -> impl Iterator<Item = StreamPlacement> + '_ {
        std::iter::once(self.position)
            .chain(self.normal)
            .chain(self.tangent)
    }

    /// The smallest buffer size that holds every written byte (`base_offset` included).
    pub fn end(&self) -> u64 {
        if self.vertex_count == 0 || self.instance_count == 0 {
            return self.base_offset;
        }
        let last = self
            .streams()
            .map(|s| s.offset + (self.vertex_count as u64 - 1) * s.stride + s.format.size())
            .max()
            .unwrap_or(0);
        self.base_offset + (self.instance_count as u64 - 1) * self.instance_stride + last
    }

    /// The layout of instance `i` alone: one instance, starting at instance `i`'s first byte.
    pub fn instance(&self, i: u32) -> OutputLayout {
        OutputLayout {
            instance_count: 1,
            base_offset: self.base_offset + i as u64 * self.instance_stride,
            ..*self
        }
    }

    /// Checks that the layout suits `mesh` and a buffer of `buffer_size` bytes: every offset
    /// and stride a multiple of 4, each stride at least its stream's size, the streams the
    /// mesh can give, and every byte inside the buffer and addressable with 32-bit word
    /// indices. Streams overlapping one another are the caller's choice, not checked.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] saying which rule is broken.
    pub fn validate(&self, mesh: &PackedMesh, buffer_size: u64) -> Result<()> {
        let invalid = |msg: String| Err(GpuError::InvalidInput(format!("output layout: {msg}")));
        if self.vertex_count != mesh.vertex_count {
            return invalid(format!(
                "{} vertices for a primitive of {}",
                self.vertex_count, mesh.vertex_count
            ));
        }
        if self.normal.is_some() && !mesh.has_normals {
            return invalid("normals asked of a primitive without NORMAL".into());
        }
        if self.tangent.is_some() && !mesh.has_tangents {
            return invalid("tangents asked of a primitive without TANGENT".into());
        }
        if !self.base_offset.is_multiple_of(4) || !self.instance_stride.is_multiple_of(4) {
            return invalid("base offset and instance stride must be multiples of 4".into());
        }
        for s in self.streams() {
            if s.offset % 4 != 0 || s.stride % 4 != 0 || s.stride < s.format.size() {
                return invalid(format!(
                    "stream at offset {} with stride {}: offsets and strides must be multiples \
                     of 4 and a stride at least {} bytes",
                    s.offset,
                    s.stride,
                    s.format.size()
                ));
            }
        }
        let end = self.end();
        if end > buffer_size {
            return invalid(format!(
                "{} instances need {end} bytes, the buffer has {buffer_size}",
                self.instance_count
            ));
        }
        if end / 4 > u32::MAX as u64 {
            return invalid(format!("{end} bytes exceed 32-bit word indexing"));
        }
        Ok(())
    }

    /// The per-batch part of the shader's view of this layout, in 4-byte words: base offset,
    /// instance stride and the offset of the position, normal and tangent streams (0 for a
    /// stream not written). These vary with the mesh (a separate stream's offset is a
    /// multiple of the vertex count), so they are uniforms, not pipeline constants.
    pub(crate) fn shader_offsets(&self) -> [u32; 5] {
        let words = |b: u64| (b / 4) as u32;
        let offset = |s: Option<StreamPlacement>| s.map_or(0, |s| words(s.offset));
        [
            words(self.base_offset),
            words(self.instance_stride),
            offset(Some(self.position)),
            offset(self.normal),
            offset(self.tangent),
        ]
    }

    /// The part of this layout the shader is specialized for (its pipeline-overridable
    /// constants): each stream's stride and component count. It depends only on the
    /// [`OutputFormat`] and which streams the primitive has, so an engine's meshes share a
    /// handful of pipelines.
    pub(crate) fn shader_layout(&self) -> ShaderLayout {
        let stream = |s: Option<StreamPlacement>| {
            s.map_or((0, 0), |s| ((s.stride / 4) as u32, s.format.components()))
        };
        let [p, n, t] = [Some(self.position), self.normal, self.tangent].map(stream);
        ShaderLayout {
            strides: [p.0, n.0, t.0],
            components: [p.1, n.1, t.1],
        }
    }

    /// Unpacks the bytes of the whole buffer (at least [`end`](Self::end) long) into streams.
    ///
    /// # Errors
    /// [`GpuError::InvalidInput`] if `bytes` is shorter than [`end`](Self::end).
    pub fn unpack(&self, bytes: &[u8]) -> Result<ReadBack> {
        if (bytes.len() as u64) < self.end() {
            return Err(GpuError::InvalidInput(format!(
                "read back {} bytes, the layout needs {}",
                bytes.len(),
                self.end()
            )));
        }
        let n = self.vertex_count as usize;
        let count = n * self.instance_count as usize;
        let read = |s: StreamPlacement, index: usize| {
            let (i, v) = (index / n, index % n);
            let at = (self.base_offset + i as u64 * self.instance_stride + s.offset) as usize
                + v * s.stride as usize;
            let mut out = [0.0f32; 4];
            for (c, o) in out
                .iter_mut()
                .take(s.format.components() as usize)
                .enumerate()
            {
                let b = &bytes[at + 4 * c..at + 4 * c + 4];
                *o = f32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
            }
            out
        };
        let positions = (0..count)
            .map(|x| {
                let f = read(self.position, x);
                [f[0], f[1], f[2]]
            })
            .collect();
        let normals = self.normal.map(|s| {
            (0..count)
                .map(|x| {
                    let f = read(s, x);
                    [f[0], f[1], f[2]]
                })
                .collect()
        });
        let tangents = self
            .tangent
            .map(|s| (0..count).map(|x| read(s, x)).collect());
        Ok(ReadBack {
            vertex_count: self.vertex_count,
            instance_count: self.instance_count,
            positions,
            normals,
            tangents,
        })
    }
}

/// The values of the shader's pipeline-overridable constants for one [`OutputLayout`]: the
/// stride (in 4-byte words) and component count (3 or 4; 0 = not written) of the position,
/// normal and tangent streams. Each back end creates one compute pipeline per distinct value
/// and caches it, so the shader's stores see constant strides and widths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct ShaderLayout {
    pub strides: [u32; 3],
    pub components: [u32; 3],
}

impl ShaderLayout {
    /// The `override` declarations of [`SKINNING_WGSL`](super::SKINNING_WGSL) and their
    /// values, as wgpu's `PipelineCompilationOptions::constants` and naga's
    /// `process_overrides` take them.
    pub(crate) fn constants(&self) -> [(&'static str, f64); 6] {
        let [ps, ns, ts] = self.strides.map(f64::from);
        let [pc, nc, tc] = self.components.map(f64::from);
        [
            ("position_stride", ps),
            ("position_components", pc),
            ("normal_stride", ns),
            ("normal_components", nc),
            ("tangent_stride", ts),
            ("tangent_components", tc),
        ]
    }
}

/// Skinned vertices read back from the GPU (for tests and tools), instance-major: instance
/// `i`'s vertices are `i · vertex_count .. (i + 1) · vertex_count` of every stream.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadBack {
    /// Vertices per instance.
    pub vertex_count: u32,
    /// Instances.
    pub instance_count: u32,
    /// Skinned positions, in the mesh node's space.
    pub positions: Vec<[f32; 3]>,
    /// Skinned unit normals, if written.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Skinned unit tangents with their handedness, if written (`w` is 0 when the layout
    /// stores tangents as `Float32x3`).
    pub tangents: Option<Vec<[f32; 4]>>,
}

impl ReadBack {
    /// The index range of instance `i` in every stream.
    pub fn instance_range(&self, i: u32) -> std::ops::Range<usize> {
        let n = self.vertex_count as usize;
        i as usize * n..(i as usize + 1) * n
    }

    /// Instance `i`'s vertices alone (a copy; `instance_count` 1).
    pub fn instance(&self, i: u32) -> ReadBack {
        let range = self.instance_range(i);
        ReadBack {
            vertex_count: self.vertex_count,
            instance_count: 1,
            positions: self.positions[range.clone()].to_vec(),
            normals: self.normals.as_ref().map(|n| n[range.clone()].to_vec()),
            tangents: self.tangents.as_ref().map(|t| t[range].to_vec()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh(normals: bool, tangents: bool) -> PackedMesh {
        PackedMesh {
            vertex_count: 3,
            has_normals: normals,
            has_tangents: tangents,
            ..Default::default()
        }
    }

    #[test]
    fn default_is_interleaved_vec4_of_every_stream() {
        let l = OutputFormat::default().layout(&mesh(true, true), 2);
        assert_eq!(l.position.stride, 48);
        assert_eq!(l.normal.unwrap().offset, 16);
        assert_eq!(l.tangent.unwrap().offset, 32);
        assert_eq!(l.instance_stride, 144);
        assert_eq!(l.end(), 288);
        let l = OutputFormat::default().layout(&mesh(false, false), 2);
        assert_eq!((l.position.stride, l.normal, l.tangent), (16, None, None));
    }

    #[test]
    fn separate_packed_streams() {
        let format = OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            tangents: false,
            ..Default::default()
        };
        let l = format.layout(&mesh(true, true), 2);
        assert_eq!(
            l.position,
            StreamPlacement {
                offset: 0,
                stride: 12,
                format: VertexFormat::Float32x3
            }
        );
        assert_eq!(l.normal.unwrap().offset, 36);
        assert_eq!(l.tangent, None);
        assert_eq!(l.instance_stride, 72);
        assert_eq!(l.end(), 144);
        assert_eq!(l.instance(1).base_offset, 72);
        // Offsets (per batch, uniforms) in words; strides and widths (pipeline constants).
        assert_eq!(l.instance(1).shader_offsets(), [18, 18, 0, 9, 0]);
        assert_eq!(
            l.shader_layout(),
            ShaderLayout {
                strides: [3, 3, 0],
                components: [3, 3, 0]
            }
        );
    }

    /// The shader's `override` defaults are the default format's constants for a primitive
    /// with every stream, and every constant a layout gives is declared in the shader.
    #[test]
    fn shader_override_defaults_are_the_default_layout() {
        let layout = OutputFormat::default().layout(&mesh(true, true), 1);
        for (name, value) in layout.shader_layout().constants() {
            let declaration = format!("override {name}: u32 = {value}u;");
            assert!(
                crate::gpu::SKINNING_WGSL.contains(&declaration),
                "the shader lacks `{declaration}`"
            );
        }
    }

    #[test]
    fn unpack_reads_each_stream_where_the_layout_says() {
        let format = OutputFormat {
            format: VertexFormat::Float32x3,
            arrangement: Arrangement::Separate,
            ..Default::default()
        };
        let mut l = format.layout(&mesh(true, false), 2);
        l.base_offset = 8;
        let floats: Vec<f32> = (0..(2 + 2 * 18)).map(|x| x as f32).collect();
        let r = l.unpack(bytemuck::cast_slice(&floats)).unwrap();
        // Instance 1 vertex 2: positions at word 2 + 18 + 6.
        assert_eq!(r.positions[5], [26.0, 27.0, 28.0]);
        assert_eq!(r.normals.as_ref().unwrap()[5], [35.0, 36.0, 37.0]);
        assert_eq!(r.instance_range(1), 3..6);
        assert!(l.unpack(&[0u8; 4]).is_err());
    }

    #[test]
    fn validation() {
        let m = mesh(true, false);
        let l = OutputFormat::default().layout(&m, 4);
        assert!(l.validate(&m, l.end()).is_ok());
        assert!(l.validate(&m, l.end() - 4).is_err());
        let mut bad = l;
        bad.base_offset = 2;
        assert!(bad.validate(&m, 1 << 20).is_err());
        let mut bad = l;
        bad.position.stride = 8;
        assert!(bad.validate(&m, 1 << 20).is_err());
        let with_tangents = OutputFormat::default().layout(&mesh(true, true), 1);
        assert!(with_tangents.validate(&m, 1 << 20).is_err());
    }
}
