//! Materials, textures, samplers and images (glTF 2.0 §3.9 "Materials", §3.8 "Textures").
//!
//! sinew's libraries do not render (only the `sinew render` preview in the command line tool
//! does); they keep these so that the engine that does has everything the file said. Images
//! are not decoded: an [`Image`] holds the bytes or where to find them.

use std::sync::Arc;

/// `KHR_texture_transform` on a texture reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureTransform {
    /// UV offset (default 0, 0).
    pub offset: [f32; 2],
    /// Rotation in radians, counter-clockwise (default 0).
    pub rotation: f32,
    /// UV scale (default 1, 1).
    pub scale: [f32; 2],
    /// Overrides the reference's `texCoord` when present.
    pub tex_coord: Option<u32>,
}

/// A reference from a material to a texture (glTF `textureInfo`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    /// Index into the document's textures.
    pub texture: usize,
    /// Which TEXCOORD_n set to sample with (default 0).
    pub tex_coord: u32,
    /// `KHR_texture_transform`, when present.
    pub transform: Option<TextureTransform>,
}

/// A normal map reference (`normalTextureInfo`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalTextureRef {
    /// The texture.
    pub texture: TextureRef,
    /// Scale applied to the sampled X and Y (default 1).
    pub scale: f32,
}

/// An occlusion map reference (`occlusionTextureInfo`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionTextureRef {
    /// The texture.
    pub texture: TextureRef,
    /// Occlusion strength (default 1).
    pub strength: f32,
}

/// How alpha is interpreted (glTF `material.alphaMode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AlphaMode {
    /// Alpha ignored (the default).
    #[default]
    Opaque,
    /// Alpha compared with [`Material::alpha_cutoff`].
    Mask,
    /// Alpha blended.
    Blend,
}

/// `KHR_materials_pbrSpecularGlossiness` parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpecularGlossiness {
    /// Diffuse colour factor (default 1, 1, 1, 1).
    pub diffuse_factor: [f32; 4],
    /// Diffuse texture.
    pub diffuse_texture: Option<TextureRef>,
    /// Specular colour factor (default 1, 1, 1).
    pub specular_factor: [f32; 3],
    /// Glossiness factor (default 1).
    pub glossiness_factor: f32,
    /// Specular-glossiness texture.
    pub specular_glossiness_texture: Option<TextureRef>,
}

/// A metallic-roughness material (glTF `materials[i]`) with the extensions sinew keeps.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// Base colour factor, linear RGBA (default 1, 1, 1, 1).
    pub base_color_factor: [f32; 4],
    /// Base colour texture (sRGB).
    pub base_color_texture: Option<TextureRef>,
    /// Metalness factor (default 1).
    pub metallic_factor: f32,
    /// Roughness factor (default 1).
    pub roughness_factor: f32,
    /// Metallic (B) and roughness (G) texture.
    pub metallic_roughness_texture: Option<TextureRef>,
    /// Tangent-space normal map.
    pub normal_texture: Option<NormalTextureRef>,
    /// Ambient occlusion map (R).
    pub occlusion_texture: Option<OcclusionTextureRef>,
    /// Emissive texture (sRGB).
    pub emissive_texture: Option<TextureRef>,
    /// Emissive factor, linear RGB (default 0, 0, 0).
    pub emissive_factor: [f32; 3],
    /// Alpha mode.
    pub alpha_mode: AlphaMode,
    /// Alpha cutoff for [`AlphaMode::Mask`] (default 0.5).
    pub alpha_cutoff: f32,
    /// Whether back faces are drawn (default false).
    pub double_sided: bool,
    /// `KHR_materials_unlit` present.
    pub unlit: bool,
    /// `KHR_materials_pbrSpecularGlossiness`, when present.
    pub specular_glossiness: Option<SpecularGlossiness>,
}

impl Default for Material {
    /// The glTF default material (§3.9.6 "Default Material").
    fn default() -> Self {
        Self {
            name: None,
            base_color_factor: [1.0; 4],
            base_color_texture: None,
            metallic_factor: 1.0,
            roughness_factor: 1.0,
            metallic_roughness_texture: None,
            normal_texture: None,
            occlusion_texture: None,
            emissive_texture: None,
            emissive_factor: [0.0; 3],
            alpha_mode: AlphaMode::Opaque,
            alpha_cutoff: 0.5,
            double_sided: false,
            unlit: false,
            specular_glossiness: None,
        }
    }
}

/// A texture: an image plus how to sample it (glTF `textures[i]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Texture {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// Index into the document's images; `None` when the texture has no `source`
    /// (allowed when an extension supplies the image).
    pub source: Option<usize>,
    /// Index into the document's samplers; `None` means repeat wrapping and auto filtering.
    pub sampler: Option<usize>,
}

/// Texture sampling parameters (glTF `samplers[i]`), as the GL enum values the spec uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampler {
    /// Magnification filter (9728 NEAREST, 9729 LINEAR), `None` if unspecified.
    pub mag_filter: Option<u32>,
    /// Minification filter (9728..=9987), `None` if unspecified.
    pub min_filter: Option<u32>,
    /// S wrap mode (33071 CLAMP_TO_EDGE, 33648 MIRRORED_REPEAT, 10497 REPEAT, the default).
    pub wrap_s: u32,
    /// T wrap mode.
    pub wrap_t: u32,
}

impl Default for Sampler {
    fn default() -> Self {
        Self {
            mag_filter: None,
            min_filter: None,
            wrap_s: 10497,
            wrap_t: 10497,
        }
    }
}

/// Where an image's encoded bytes are.
#[derive(Clone, Debug, PartialEq)]
pub enum ImageSource {
    /// The encoded bytes (from a buffer view, a `data:` URI or a file the loader read).
    Bytes(Arc<[u8]>),
    /// A URI the loader did not read (missing file, or a scheme it does not fetch),
    /// percent-decoded; a warning says why.
    Uri(String),
}

/// An image (glTF `images[i]`), not decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// The bytes or where they are.
    pub source: ImageSource,
    /// `image/png`, `image/jpeg`, …, from the glTF or guessed from the URI's extension.
    pub mime_type: Option<String>,
}
