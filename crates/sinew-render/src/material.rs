//! [`Materials`]: one bind group per glTF material of an asset (base colour factor and
//! texture with its sampler, alpha mode and cutoff, emissive factor, unlit), and one for the
//! default material.

use bytemuck::{Pod, Zeroable};
use sinew_gltf::GltfAsset;
use sinew_scene::{AlphaMode, Material};

use crate::cpu_source::base_color;
use crate::texture::{load_texture, upload_texture};
use crate::wgpu;

/// The material uniform of the shader (group 1, binding 0).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct MaterialUniform {
    pub(crate) base_color: [f32; 4],
    pub(crate) emissive: [f32; 4],
    /// Alpha cutoff (negative: none), 1 when unlit, 1 when opaque, unused.
    pub(crate) params: [f32; 4],
}

/// An asset's materials on the renderer's device, made by
/// [`Renderer::materials`](crate::Renderer::materials): textures decoded and uploaded once
/// per glTF texture the materials use.
pub struct Materials {
    /// One per asset material, then one for the default material.
    pub(crate) groups: Vec<(wgpu::BindGroup, AlphaMode)>,
    /// The asset's materials (for the texture coordinates of GPU-skinned primitives).
    pub(crate) materials: Vec<Material>,
    /// Problems met (an image that did not decode is drawn without its texture), each naming
    /// the glTF element.
    pub warnings: Vec<String>,
}

impl Materials {
    /// The bind group and alpha mode of `materials[index]`, the default material's for `None`
    /// or an index out of range.
    pub(crate) fn get(&self, index: Option<usize>) -> &(wgpu::BindGroup, AlphaMode) {
        let default = self.groups.len() - 1;
        &self.groups[index.filter(|&m| m < default).unwrap_or(default)]
    }

    /// The asset's glTF materials these were made from.
    pub fn gltf_materials(&self) -> &[Material] {
        &self.materials
    }
}

/// The uniform the shader reads for `material`.
pub(crate) fn uniform(material: &Material) -> MaterialUniform {
    let (base_color, _) = base_color(material);
    let cutoff = match material.alpha_mode {
        AlphaMode::Mask => material.alpha_cutoff,
        _ => -1.0,
    };
    let opaque = f32::from(u8::from(material.alpha_mode != AlphaMode::Blend));
    MaterialUniform {
        base_color,
        emissive: [
            material.emissive_factor[0],
            material.emissive_factor[1],
            material.emissive_factor[2],
            0.0,
        ],
        params: [cutoff, f32::from(u8::from(material.unlit)), opaque, 0.0],
    }
}

/// A material bind group of `layout` from its uniform, texture and sampler.
pub(crate) fn bind_group(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    layout: &wgpu::BindGroupLayout,
    uniform: &MaterialUniform,
    view: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
) -> wgpu::BindGroup {
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("material"),
        size: std::mem::size_of::<MaterialUniform>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&buffer, 0, bytemuck::bytes_of(uniform));
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("material"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    })
}

/// The white texel and plain sampler used where a material has no texture.
pub(crate) struct White {
    pub(crate) view: wgpu::TextureView,
    pub(crate) sampler: wgpu::Sampler,
}

impl White {
    pub(crate) fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Self {
        let view = upload_texture(
            device,
            queue,
            &image::RgbaImage::from_pixel(1, 1, image::Rgba([255; 4])),
        );
        Self {
            view,
            sampler: device.create_sampler(&Default::default()),
        }
    }
}

/// Every material of `asset` (and the default one) as bind groups of `layout`.
pub(crate) fn load(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    layout: &wgpu::BindGroupLayout,
    white: &White,
    asset: &GltfAsset,
) -> Materials {
    let max_texture = device.limits().max_texture_dimension_2d;
    let mut warnings = Vec::new();
    // Per glTF texture: not tried yet (`None`), or loaded (`Some(None)` when it failed, so
    // that a bad image is decoded and reported once however many materials use it).
    type Loaded = Option<(wgpu::TextureView, wgpu::Sampler)>;
    let mut textures: Vec<Option<Loaded>> = (0..asset.textures.len()).map(|_| None).collect();
    let defaults = [Material::default()];
    let mut groups = Vec::with_capacity(asset.materials.len() + 1);
    for (m, material) in asset.materials.iter().chain(&defaults).enumerate() {
        let texture = base_color(material).1.and_then(|t| {
            let slot = textures.get_mut(t.texture)?;
            slot.get_or_insert_with(|| {
                load_texture(device, queue, asset, t.texture, max_texture)
                    .map_err(|e| warnings.push(format!("materials[{m}]: {e}; drawn without it")))
                    .ok()
            })
            .as_ref()
        });
        let (view, sampler) = match texture {
            Some((view, sampler)) => (view, sampler),
            None => (&white.view, &white.sampler),
        };
        let group = bind_group(device, queue, layout, &uniform(material), view, sampler);
        groups.push((group, material.alpha_mode));
    }
    Materials {
        groups,
        materials: asset.materials.clone(),
        warnings,
    }
}
