//! Samplers, images, textures and materials (glTF 2.0 §3.8, §3.9, and the material extensions sinew reads).

use std::collections::HashMap;
use std::sync::Arc;

use sinew_scene::{
    AlphaMode, Image, ImageSource, Material, NormalTextureRef, OcclusionTextureRef, Sampler,
    SpecularGlossiness, Texture, TextureRef, TextureTransform,
};

use crate::accessor::{self, Buf};
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::source::{self, Fetcher, Uri};
use crate::LoadOptions;

use super::{each, Ctx};

pub(super) fn parse_samplers(root: &Obj) -> Result<Vec<Sampler>> {
    each(root, "samplers")?
        .map(|item| {
            let (_, path, o) = item?;
            let gl = |key: &str| -> Result<Option<u32>> {
                Ok(json::opt_u64(o, key, &path)?.map(|v| v.min(u32::MAX as u64) as u32))
            };
            Ok(Sampler {
                mag_filter: gl("magFilter")?,
                min_filter: gl("minFilter")?,
                wrap_s: gl("wrapS")?.unwrap_or(10497),
                wrap_t: gl("wrapT")?.unwrap_or(10497),
            })
        })
        .collect()
}

pub(super) fn parse_images(
    cx: &mut Ctx,
    buffers: &[Buf<'_>],
    views: &[accessor::View],
    options: &LoadOptions,
    fetcher: &Fetcher,
) -> Result<Vec<Image>> {
    let mut out = Vec::new();
    // Images naming the same bufferView or file share one copy of the bytes.
    let mut by_view: HashMap<usize, Arc<[u8]>> = HashMap::new();
    let mut by_path: HashMap<String, std::result::Result<Arc<[u8]>, String>> = HashMap::new();
    for item in each(cx.root, "images")? {
        let (_, path, o) = item?;
        let name = json::name(o, &path)?;
        let mut mime_type = json::opt_str(o, "mimeType", &path)?.map(str::to_owned);
        let uri = json::opt_str(o, "uri", &path)?;
        let view = json::opt_index(o, "bufferView", &path, views.len(), "bufferViews")?;
        let source = match (uri, view) {
            (Some(_), Some(_)) => {
                return Err(Error::invalid(&path, "has both uri and bufferView"));
            }
            (None, None) => return Err(Error::invalid(&path, "has neither uri nor bufferView")),
            (None, Some(v)) => {
                let view = views[v];
                let bytes = by_view
                    .entry(v)
                    .or_insert_with(|| {
                        Arc::from(&buffers[view.buffer][view.offset..view.offset + view.length])
                    })
                    .clone();
                if mime_type.is_none() {
                    mime_type = source::mime_from_bytes(&bytes);
                    cx.warnings
                        .push(format!("{path}: bufferView image without mimeType"));
                }
                ImageSource::Bytes(bytes)
            }
            (Some(uri), None) => {
                let upath = format!("{path}.uri");
                // A missing or unreadable image is a warning, never a failed load.
                match source::parse_uri(uri, options.allow_outside_paths) {
                    Err(m) => {
                        cx.warnings.push(format!("{upath}: {m}; image not loaded"));
                        ImageSource::Uri(uri.to_owned())
                    }
                    Ok(Uri::Data { mime, bytes }) => {
                        mime_type = mime_type
                            .or(mime)
                            .or_else(|| source::mime_from_bytes(&bytes));
                        ImageSource::Bytes(bytes.into())
                    }
                    Ok(Uri::Path(p)) => {
                        if mime_type.is_none() {
                            mime_type = source::mime_from_path(&p);
                        }
                        if !options.load_images {
                            ImageSource::Uri(p)
                        } else {
                            let fetched = by_path
                                .entry(p.clone())
                                .or_insert_with(|| {
                                    fetcher
                                        .fetch(&p, options.max_file_bytes, false)
                                        .map(Arc::from)
                                })
                                .clone();
                            match fetched {
                                Ok(bytes) => ImageSource::Bytes(bytes),
                                Err(m) => {
                                    cx.warnings.push(format!("{upath}: {m}; image not loaded"));
                                    ImageSource::Uri(p)
                                }
                            }
                        }
                    }
                }
            }
        };
        out.push(Image {
            name,
            source,
            mime_type,
        });
    }
    Ok(out)
}

pub(super) fn parse_textures(root: &Obj, images: usize, samplers: usize) -> Result<Vec<Texture>> {
    each(root, "textures")?
        .map(|item| {
            let (_, path, o) = item?;
            Ok(Texture {
                name: json::name(o, &path)?,
                source: json::opt_index(o, "source", &path, images, "images")?,
                sampler: json::opt_index(o, "sampler", &path, samplers, "samplers")?,
            })
        })
        .collect()
}

pub(super) fn tex(
    o: &Obj,
    key: &str,
    path: &str,
    textures: usize,
) -> Result<Option<(TextureRef, String)>> {
    let Some(t) = json::opt_obj(o, key, path)? else {
        return Ok(None);
    };
    let p = json::join(path, key);
    let texture = json::req_index(t, "index", &p, textures, "textures")?;
    let tex_coord = json::opt_u64(t, "texCoord", &p)?
        .unwrap_or(0)
        .min(u32::MAX as u64) as u32;
    let mut transform = None;
    if let Some(ext) = json::opt_obj(t, "extensions", &p)? {
        let ep = format!("{p}.extensions");
        if let Some(tt) = json::opt_obj(ext, "KHR_texture_transform", &ep)? {
            let tp = format!("{ep}.KHR_texture_transform");
            transform = Some(TextureTransform {
                offset: json::opt_f32_n(tt, "offset", &tp)?.unwrap_or([0.0; 2]),
                rotation: json::opt_f32(tt, "rotation", &tp)?.unwrap_or(0.0),
                scale: json::opt_f32_n(tt, "scale", &tp)?.unwrap_or([1.0; 2]),
                tex_coord: json::opt_u64(tt, "texCoord", &tp)?
                    .map(|v| v.min(u32::MAX as u64) as u32),
            });
        }
    }
    Ok(Some((
        TextureRef {
            texture,
            tex_coord,
            transform,
        },
        p,
    )))
}

pub(super) fn parse_materials(root: &Obj, textures: usize) -> Result<Vec<Material>> {
    each(root, "materials")?
        .map(|item| {
            let (_, path, o) = item?;
            let mut m = Material {
                name: json::name(o, &path)?,
                ..Material::default()
            };
            if let Some(pbr) = json::opt_obj(o, "pbrMetallicRoughness", &path)? {
                let p = format!("{path}.pbrMetallicRoughness");
                m.base_color_factor =
                    json::opt_f32_n(pbr, "baseColorFactor", &p)?.unwrap_or([1.0; 4]);
                m.base_color_texture = tex(pbr, "baseColorTexture", &p, textures)?.map(|t| t.0);
                m.metallic_factor = json::opt_f32(pbr, "metallicFactor", &p)?.unwrap_or(1.0);
                m.roughness_factor = json::opt_f32(pbr, "roughnessFactor", &p)?.unwrap_or(1.0);
                m.metallic_roughness_texture =
                    tex(pbr, "metallicRoughnessTexture", &p, textures)?.map(|t| t.0);
            }
            if let Some((texture, p)) = tex(o, "normalTexture", &path, textures)? {
                let t = json::opt_obj(o, "normalTexture", &path)?.unwrap_or(json::empty_obj());
                m.normal_texture = Some(NormalTextureRef {
                    texture,
                    scale: json::opt_f32(t, "scale", &p)?.unwrap_or(1.0),
                });
            }
            if let Some((texture, p)) = tex(o, "occlusionTexture", &path, textures)? {
                let t = json::opt_obj(o, "occlusionTexture", &path)?.unwrap_or(json::empty_obj());
                m.occlusion_texture = Some(OcclusionTextureRef {
                    texture,
                    strength: json::opt_f32(t, "strength", &p)?.unwrap_or(1.0),
                });
            }
            m.emissive_texture = tex(o, "emissiveTexture", &path, textures)?.map(|t| t.0);
            m.emissive_factor = json::opt_f32_n(o, "emissiveFactor", &path)?.unwrap_or([0.0; 3]);
            m.alpha_mode = match json::opt_str(o, "alphaMode", &path)? {
                None | Some("OPAQUE") => AlphaMode::Opaque,
                Some("MASK") => AlphaMode::Mask,
                Some("BLEND") => AlphaMode::Blend,
                Some(other) => {
                    return Err(Error::invalid(
                        format!("{path}.alphaMode"),
                        format!("\"{other}\" is not OPAQUE, MASK or BLEND"),
                    ))
                }
            };
            m.alpha_cutoff = json::opt_f32(o, "alphaCutoff", &path)?.unwrap_or(0.5);
            m.double_sided = json::opt_bool(o, "doubleSided", &path)?.unwrap_or(false);
            if let Some(ext) = json::opt_obj(o, "extensions", &path)? {
                let ep = format!("{path}.extensions");
                m.unlit = ext.contains_key("KHR_materials_unlit");
                if let Some(sg) = json::opt_obj(ext, "KHR_materials_pbrSpecularGlossiness", &ep)? {
                    let p = format!("{ep}.KHR_materials_pbrSpecularGlossiness");
                    m.specular_glossiness = Some(SpecularGlossiness {
                        diffuse_factor: json::opt_f32_n(sg, "diffuseFactor", &p)?
                            .unwrap_or([1.0; 4]),
                        diffuse_texture: tex(sg, "diffuseTexture", &p, textures)?.map(|t| t.0),
                        specular_factor: json::opt_f32_n(sg, "specularFactor", &p)?
                            .unwrap_or([1.0; 3]),
                        glossiness_factor: json::opt_f32(sg, "glossinessFactor", &p)?
                            .unwrap_or(1.0),
                        specular_glossiness_texture: tex(
                            sg,
                            "specularGlossinessTexture",
                            &p,
                            textures,
                        )?
                        .map(|t| t.0),
                    });
                }
            }
            Ok(m)
        })
        .collect()
}
