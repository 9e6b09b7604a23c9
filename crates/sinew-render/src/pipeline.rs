//! The bind group layouts and render pipelines of [`preview.wgsl`](../preview.wgsl): for each
//! vertex source (CPU uploads, GPU skinning output in place) opaque triangles, lines and
//! points and blended triangles, and the debug lines drawn over everything.

use crate::cpu_source::{Topology, Vertex};
use crate::wgpu;

/// The shader of every pipeline (WGSL).
const SHADER: &str = include_str!("preview.wgsl");

/// The depth buffer's format.
pub(crate) const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Group 0 (globals), group 1 (a material) and group 2 (a GPU batch) of the shader.
pub(crate) struct Layouts {
    pub(crate) globals: wgpu::BindGroupLayout,
    pub(crate) material: wgpu::BindGroupLayout,
    pub(crate) batch: wgpu::BindGroupLayout,
}

impl Layouts {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let buffer = |binding, visibility, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let uniform = wgpu::BufferBindingType::Uniform;
        let storage = wgpu::BufferBindingType::Storage { read_only: true };
        let globals = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[buffer(0, wgpu::ShaderStages::VERTEX_FRAGMENT, uniform)],
        });
        let material = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                buffer(0, wgpu::ShaderStages::FRAGMENT, uniform),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let batch = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("GPU batch"),
            entries: &[
                buffer(0, wgpu::ShaderStages::VERTEX, uniform),
                buffer(1, wgpu::ShaderStages::VERTEX, storage),
                buffer(2, wgpu::ShaderStages::VERTEX, storage),
            ],
        });
        Self {
            globals,
            material,
            batch,
        }
    }
}

/// One vertex source's pipelines.
pub(crate) struct SourcePipelines {
    /// Triangles, lines, points.
    opaque: [wgpu::RenderPipeline; 3],
    blended: wgpu::RenderPipeline,
}

impl SourcePipelines {
    /// The pipeline for `topology`, blended or not (only triangles blend).
    pub(crate) fn get(&self, blended: bool, topology: Topology) -> &wgpu::RenderPipeline {
        match (blended, topology) {
            (true, _) => &self.blended,
            (false, Topology::Triangles) => &self.opaque[0],
            (false, Topology::Lines) => &self.opaque[1],
            (false, Topology::Points) => &self.opaque[2],
        }
    }
}

/// Every pipeline the renderer draws with.
pub(crate) struct Pipelines {
    /// World-space vertices uploaded from the CPU ([`Vertex`]).
    pub(crate) cpu: SourcePipelines,
    /// The GPU skinning output read as a storage buffer, colours and UVs from a static
    /// vertex buffer ([`StaticVertex`](crate::gpu_source::StaticVertex)).
    pub(crate) skinned: SourcePipelines,
    /// Debug lines: CPU vertices, unlit, over everything (no depth test).
    pub(crate) overlay: wgpu::RenderPipeline,
}

/// How the pass's colour target is made: its format and sample count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Target {
    pub(crate) format: wgpu::TextureFormat,
    pub(crate) samples: u32,
}

/// Depth testing of one pipeline.
#[derive(Clone, Copy)]
enum Depth {
    /// Tested and written (opaque).
    Write,
    /// Tested, not written (blended).
    Test,
    /// Neither (drawn over everything).
    Ignore,
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device, layouts: &Layouts, target: Target) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sinew render"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let cpu_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sinew render"),
            bind_group_layouts: &[Some(&layouts.globals), Some(&layouts.material)],
            immediate_size: 0,
        });
        let skinned_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sinew render (GPU skinned)"),
            bind_group_layouts: &[
                Some(&layouts.globals),
                Some(&layouts.material),
                Some(&layouts.batch),
            ],
            immediate_size: 0,
        });
        let cpu_attributes = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2
        ];
        let cpu_buffer = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &cpu_attributes,
        };
        let static_attributes = wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x2];
        let static_buffer = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<crate::gpu_source::StaticVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &static_attributes,
        };
        let pipeline = |layout: &wgpu::PipelineLayout,
                        entry: &str,
                        buffer: &wgpu::VertexBufferLayout,
                        topology,
                        blend: bool,
                        depth: Depth| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("sinew render"),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    buffers: &[Some(buffer.clone())],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    // No culling, so the winding that a negative-determinant node flips does
                    // not matter: both faces are lit.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(matches!(depth, Depth::Write)),
                    depth_compare: Some(match depth {
                        Depth::Ignore => wgpu::CompareFunction::Always,
                        _ => wgpu::CompareFunction::Less,
                    }),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: target.samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: target.format,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let source = |layout, entry, buffer| SourcePipelines {
            opaque: [
                wgpu::PrimitiveTopology::TriangleList,
                wgpu::PrimitiveTopology::LineList,
                wgpu::PrimitiveTopology::PointList,
            ]
            .map(|t| pipeline(layout, entry, buffer, t, false, Depth::Write)),
            blended: pipeline(
                layout,
                entry,
                buffer,
                wgpu::PrimitiveTopology::TriangleList,
                true,
                Depth::Test,
            ),
        };
        Self {
            cpu: source(&cpu_layout, "vs", &cpu_buffer),
            skinned: source(&skinned_layout, "vs_skinned", &static_buffer),
            overlay: pipeline(
                &cpu_layout,
                "vs",
                &cpu_buffer,
                wgpu::PrimitiveTopology::LineList,
                false,
                Depth::Ignore,
            ),
        }
    }
}
