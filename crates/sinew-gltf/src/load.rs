//! Decoding a glTF document into a [`GltfAsset`]: every element validated, with its path in
//! the error, before anything is spawned.

use std::collections::HashMap;
use std::sync::Arc;

use glam::{Mat4, Quat, Vec3};
use serde_json::Value;
use sinew_scene::{
    AlphaMode, AnimationClip, Camera, Channel, Image, ImageSource, Interpolation, Light, LightKind,
    Material, Mesh, MorphTarget, NormalTextureRef, OcclusionTextureRef, Primitive, PrimitiveMode,
    Projection, Sampler, Skin, SpecularGlossiness, TargetPath, Texture, TextureRef,
    TextureTransform, Transform,
};

use crate::accessor::{self, chunked, Buf, ComponentType as Ct, Decoder};
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::source::{self, Fetcher, Uri};
use crate::spawn::Plan;
use crate::{GltfAsset, LoadOptions, NodeDesc, SceneDesc};

/// Extensions whose data sinew reads (or, for quantization, whose relaxed accessor types it
/// accepts).
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_unlit",
    "KHR_texture_transform",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_mesh_quantization",
];

struct Ctx<'a> {
    root: &'a Obj,
    warnings: Vec<String>,
}

fn each<'a>(
    root: &'a Obj,
    key: &str,
) -> Result<impl Iterator<Item = Result<(usize, String, &'a Obj)>> + 'a> {
    let key = key.to_owned();
    Ok(json::array(root, &key, "")?
        .iter()
        .enumerate()
        .map(move |(i, v)| {
            let path = format!("{key}[{i}]");
            let o = json::as_obj(v, &path)?;
            Ok((i, path, o))
        }))
}

fn count(root: &Obj, key: &str) -> Result<usize> {
    Ok(json::array(root, key, "")?.len())
}

pub(crate) fn load(bytes: &[u8], options: &LoadOptions, fetcher: &Fetcher) -> Result<GltfAsset> {
    load_container(source::split(bytes)?, options, fetcher)
}

/// [`load`] once the JSON and BIN chunks are apart (also the `gltf` crate's way in).
pub(crate) fn load_container(
    container: source::Container<'_>,
    options: &LoadOptions,
    fetcher: &Fetcher,
) -> Result<GltfAsset> {
    let value: Value =
        serde_json::from_slice(container.json).map_err(|e| Error::Json(e.to_string()))?;
    let root = json::as_obj(&value, "(document)")?;
    let mut cx = Ctx {
        root,
        warnings: Vec::new(),
    };

    // asset.version (§5.4): only 2.x.
    let asset = json::opt_obj(root, "asset", "")?
        .ok_or_else(|| Error::invalid("asset", "required property is missing"))?;
    let version = json::opt_str(asset, "version", "asset")?
        .ok_or_else(|| Error::invalid("asset.version", "required property is missing"))?;
    if version.split('.').next() != Some("2") {
        return Err(Error::invalid(
            "asset.version",
            format!("\"{version}\" is not glTF 2.x"),
        ));
    }
    check_extensions(&mut cx)?;
    crate::limits::check_document(root, options)?;

    // Buffers.
    let mut buffers: Vec<Buf<'_>> = Vec::new();
    // Files already read, by resolved path: each is read (and counted) once.
    let mut files: HashMap<String, Arc<[u8]>> = HashMap::new();
    // Each file is read up to the largest byteLength of the buffers naming it.
    let mut wanted: HashMap<String, u64> = HashMap::new();
    for v in json::array(root, "buffers", "")? {
        let Some(o) = v.as_object() else { continue };
        let (Some(uri), Some(len)) = (
            o.get("uri").and_then(Value::as_str),
            o.get("byteLength").and_then(Value::as_u64),
        ) else {
            continue;
        };
        if let Ok(Uri::Path(p)) = source::parse_uri(uri, options.allow_outside_paths) {
            let w = wanted.entry(p).or_insert(0);
            *w = (*w).max(len.min(options.max_file_bytes));
        }
    }
    let mut input_bytes = container.json.len() as u64;
    for item in each(root, "buffers")? {
        let (i, path, o) = item?;
        let len = json::req_u64(o, "byteLength", &path)?;
        let data: Buf<'_> = match json::opt_str(o, "uri", &path)? {
            None => {
                let bin = container.bin.filter(|_| i == 0).ok_or_else(|| {
                    Error::invalid(&path, "has no uri and is not the GLB BIN chunk")
                })?;
                input_bytes = input_bytes.saturating_add(bin.len() as u64);
                Buf::Borrowed(bin)
            }
            Some(uri) => {
                let upath = format!("{path}.uri");
                match source::parse_uri(uri, options.allow_outside_paths)
                    .map_err(|m| Error::invalid(&upath, m))?
                {
                    Uri::Data { bytes, .. } => {
                        input_bytes = input_bytes.saturating_add(bytes.len() as u64);
                        let n = bytes.len();
                        Buf::Shared(bytes.into(), n)
                    }
                    Uri::Path(p) => {
                        if len > options.max_file_bytes {
                            return Err(Error::invalid(
                                &path,
                                format!("byteLength {len} exceeds LoadOptions::max_file_bytes"),
                            ));
                        }
                        let bytes = match files.get(&p) {
                            Some(b) => b.clone(),
                            None => {
                                // Reads are capped; a file longer than needed is cut.
                                let cap = wanted.get(&p).copied().unwrap_or(len);
                                let b: Arc<[u8]> = fetcher
                                    .fetch(&p, cap, true)
                                    .map_err(|m| Error::invalid(&upath, m))?
                                    .into();
                                input_bytes = input_bytes.saturating_add(b.len() as u64);
                                files.insert(p, b.clone());
                                b
                            }
                        };
                        let n = bytes.len();
                        Buf::Shared(bytes, n)
                    }
                }
            }
        };
        if (data.len() as u64) < len {
            return Err(Error::invalid(
                format!("{path}.byteLength"),
                format!("is {len} but the data has only {} bytes", data.len()),
            ));
        }
        let data = match data {
            Buf::Borrowed(b) => Buf::Borrowed(&b[..len as usize]),
            Buf::Shared(a, _) => Buf::Shared(a, len as usize),
        };
        buffers.push(data);
    }
    let buffer_lens: Vec<usize> = buffers.iter().map(|b| b.len()).collect();
    let views = accessor::parse_views(root, &buffer_lens)?;
    let accessors = accessor::parse_accessors(root, &views)?;
    let budget = options
        .max_decoded_bytes
        .unwrap_or_else(|| (64u64 << 20).saturating_add(input_bytes.saturating_mul(32)));
    let dec = Decoder::new(&buffers, &accessors, budget);
    // Sparse indices of every accessor, used or not, so that no file with unsorted or
    // out-of-range substitutions is accepted.
    for i in 0..accessors.len() {
        dec.sparse_indices(i)?;
    }

    let samplers = parse_samplers(root)?;
    let images = parse_images(&mut cx, &buffers, &views, options, fetcher)?;
    crate::limits::check_images(&images, options)?;
    let textures = parse_textures(root, images.len(), samplers.len())?;
    let materials = parse_materials(root, textures.len())?;
    let cameras = parse_cameras(root)?;
    let lights = parse_lights(root)?;
    let mut meshes = parse_meshes(&mut cx, &dec, materials.len())?;
    let mut nodes = parse_nodes(root, &mut cx.warnings, &meshes, cameras.len(), lights.len())?;
    let skins = parse_skins(root, &dec, nodes.len())?;
    for (i, node) in nodes.iter().enumerate() {
        if node.skin.is_some() && node.mesh.is_none() {
            cx.warnings
                .push(format!("nodes[{i}]: has a skin but no mesh"));
        }
    }
    check_joint_indices(&mut cx, &nodes, &mut meshes, &skins)?;
    // Per-instance data spawn will allocate (joint entity lists, morph weights): a few
    // bytes of JSON per node must not make each spawn allocate nodes × joints.
    let mut per_instance: u64 = 0;
    for node in &nodes {
        if let Some(s) = node.skin {
            per_instance = per_instance.saturating_add(skins[s].joints.len() as u64 * 8);
        }
        if let Some(m) = node.mesh {
            per_instance = per_instance.saturating_add(meshes[m].morph_target_count() as u64 * 4);
        }
    }
    if per_instance > budget {
        return Err(Error::invalid(
            "nodes",
            format!("each instance would need {per_instance} bytes of joint lists and morph weights, more than the memory budget (LoadOptions::max_decoded_bytes)"),
        ));
    }
    let animations = parse_animations(&mut cx, &dec, &mut nodes, &meshes)?;
    check_forest(&mut nodes)?;
    crate::limits::check_depth(&nodes, options)?;
    let scenes = parse_scenes(root, &nodes)?;
    let default_scene = match json::opt_index(root, "scene", "", scenes.len(), "scenes")? {
        Some(s) => Some(s),
        None => (!scenes.is_empty()).then_some(0),
    };
    let meshes: Vec<Arc<Mesh>> = meshes.into_iter().map(Arc::new).collect();
    let skins: Vec<Arc<Skin>> = skins.into_iter().map(Arc::new).collect();

    // Spawn plans are built on first use: a file with many scenes over one large
    // hierarchy must not cost scenes × nodes at load. The default scene's is built now, so
    // that its warnings (out-of-scene joints) are in `warnings`.
    let plans: Vec<std::sync::OnceLock<Arc<Plan>>> =
        scenes.iter().map(|_| std::sync::OnceLock::new()).collect();
    if let Some(s) = default_scene {
        let plan = Plan::build(
            &nodes,
            &skins,
            &scenes[s].nodes,
            &format!("scenes[{s}]"),
            &mut cx.warnings,
        );
        let _ = plans[s].set(Arc::new(plan));
    }
    let roots: Vec<usize> = (0..nodes.len())
        .filter(|&n| nodes[n].parent.is_none())
        .collect();
    let loose_plan = Arc::new(Plan::build(
        &nodes,
        &skins,
        &roots,
        "(all root nodes)",
        &mut cx.warnings,
    ));

    Ok(GltfAsset {
        nodes,
        scenes,
        default_scene,
        meshes,
        skins,
        animations: animations
            .into_iter()
            .map(Arc::new)
            .collect::<Vec<_>>()
            .into(),
        materials,
        textures,
        samplers,
        images,
        cameras,
        lights,
        warnings: cx.warnings,
        plans,
        loose_plan,
    })
}

fn check_extensions(cx: &mut Ctx) -> Result<()> {
    let names = |key: &str| -> Result<Vec<String>> {
        json::array(cx.root, key, "")?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.as_str()
                    .map(str::to_owned)
                    .ok_or_else(|| Error::invalid(format!("{key}[{i}]"), "expected a string"))
            })
            .collect()
    };
    let required: Vec<String> = names("extensionsRequired")?
        .into_iter()
        .filter(|e| !SUPPORTED_EXTENSIONS.contains(&e.as_str()))
        .collect();
    if !required.is_empty() {
        return Err(Error::UnsupportedExtensions(required));
    }
    for e in names("extensionsUsed")? {
        if !SUPPORTED_EXTENSIONS.contains(&e.as_str()) {
            cx.warnings.push(format!(
                "extensionsUsed: {e} is not supported; its data is ignored"
            ));
        }
    }
    Ok(())
}

fn parse_samplers(root: &Obj) -> Result<Vec<Sampler>> {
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

fn parse_images(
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

fn parse_textures(root: &Obj, images: usize, samplers: usize) -> Result<Vec<Texture>> {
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

fn tex(o: &Obj, key: &str, path: &str, textures: usize) -> Result<Option<(TextureRef, String)>> {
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

fn parse_materials(root: &Obj, textures: usize) -> Result<Vec<Material>> {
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

fn parse_cameras(root: &Obj) -> Result<Vec<Camera>> {
    each(root, "cameras")?
        .map(|item| {
            let (_, path, o) = item?;
            let req = |o: &Obj, key: &str, p: &str| -> Result<f32> {
                json::opt_f32(o, key, p)?.ok_or_else(|| {
                    Error::invalid(json::join(p, key), "required property is missing")
                })
            };
            let projection = match json::opt_str(o, "type", &path)? {
                Some("perspective") => {
                    let p = format!("{path}.perspective");
                    let c = json::opt_obj(o, "perspective", &path)?
                        .ok_or_else(|| Error::invalid(&p, "required property is missing"))?;
                    let yfov = req(c, "yfov", &p)?;
                    let znear = req(c, "znear", &p)?;
                    let zfar = json::opt_f32(c, "zfar", &p)?;
                    if yfov <= 0.0 || znear <= 0.0 || zfar.is_some_and(|f| f <= znear) {
                        return Err(Error::invalid(
                            &p,
                            "needs yfov > 0, znear > 0 and zfar > znear",
                        ));
                    }
                    Projection::Perspective {
                        yfov,
                        aspect_ratio: json::opt_f32(c, "aspectRatio", &p)?,
                        znear,
                        zfar,
                    }
                }
                Some("orthographic") => {
                    let p = format!("{path}.orthographic");
                    let c = json::opt_obj(o, "orthographic", &path)?
                        .ok_or_else(|| Error::invalid(&p, "required property is missing"))?;
                    Projection::Orthographic {
                        xmag: req(c, "xmag", &p)?,
                        ymag: req(c, "ymag", &p)?,
                        znear: req(c, "znear", &p)?,
                        zfar: req(c, "zfar", &p)?,
                    }
                }
                _ => {
                    return Err(Error::invalid(
                        format!("{path}.type"),
                        "must be \"perspective\" or \"orthographic\"",
                    ))
                }
            };
            Ok(Camera {
                name: json::name(o, &path)?,
                projection,
            })
        })
        .collect()
}

fn parse_lights(root: &Obj) -> Result<Vec<Light>> {
    let Some(ext) = json::opt_obj(root, "extensions", "")? else {
        return Ok(Vec::new());
    };
    let Some(lp) = json::opt_obj(ext, "KHR_lights_punctual", "extensions")? else {
        return Ok(Vec::new());
    };
    let base = "extensions.KHR_lights_punctual";
    json::array(lp, "lights", base)?
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let path = format!("{base}.lights[{i}]");
            let o = json::as_obj(v, &path)?;
            let kind = match json::opt_str(o, "type", &path)? {
                Some("directional") => LightKind::Directional,
                Some("point") => LightKind::Point,
                Some("spot") => {
                    let sp = format!("{path}.spot");
                    let s = json::opt_obj(o, "spot", &path)?.unwrap_or(json::empty_obj());
                    LightKind::Spot {
                        inner_cone_angle: json::opt_f32(s, "innerConeAngle", &sp)?.unwrap_or(0.0),
                        outer_cone_angle: json::opt_f32(s, "outerConeAngle", &sp)?
                            .unwrap_or(std::f32::consts::FRAC_PI_4),
                    }
                }
                _ => {
                    return Err(Error::invalid(
                        format!("{path}.type"),
                        "must be \"directional\", \"point\" or \"spot\"",
                    ))
                }
            };
            Ok(Light {
                name: json::name(o, &path)?,
                color: json::opt_f32_n(o, "color", &path)?.unwrap_or([1.0; 3]),
                intensity: json::opt_f32(o, "intensity", &path)?.unwrap_or(1.0),
                range: json::opt_f32(o, "range", &path)?,
                kind,
            })
        })
        .collect()
}

// Accessor type rules per attribute semantic: glTF 2.0 §3.7.2.1 "Overview" (the table of
// mesh attributes), widened by KHR_mesh_quantization for POSITION, NORMAL, TANGENT, TEXCOORD
// and morph target attributes.
fn float(ct: Ct, _: bool) -> bool {
    ct == Ct::F32
}
/// POSITION and TEXCOORD_n: FLOAT, or any 8/16-bit integer, normalized or not
/// (KHR_mesh_quantization widens the core spec's types to these).
fn float_or_small_int_ok(ct: Ct, _: bool) -> bool {
    ct == Ct::F32 || ct.is_small_int()
}
fn signed_normalized_ok(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && matches!(ct, Ct::I8 | Ct::I16))
}
fn unsigned_normalized_ok(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && matches!(ct, Ct::U8 | Ct::U16))
}
fn joints_ok(ct: Ct, n: bool) -> bool {
    !n && matches!(ct, Ct::U8 | Ct::U16)
}
fn indices_ok(ct: Ct, n: bool) -> bool {
    !n && matches!(ct, Ct::U8 | Ct::U16 | Ct::U32)
}

fn parse_meshes(cx: &mut Ctx, dec: &Decoder, materials: usize) -> Result<Vec<Mesh>> {
    let accessors = dec.accessors.len();
    let mut meshes = Vec::new();
    for item in each(cx.root, "meshes")? {
        let (_, path, o) = item?;
        let mut primitives = Vec::new();
        let prims = json::array(o, "primitives", &path)?;
        if prims.is_empty() {
            return Err(Error::invalid(
                format!("{path}.primitives"),
                "must not be empty",
            ));
        }
        let mut target_count = None;
        for (pi, pv) in prims.iter().enumerate() {
            let pp = format!("{path}.primitives[{pi}]");
            let po = json::as_obj(pv, &pp)?;
            let mode_raw = json::opt_u64(po, "mode", &pp)?.unwrap_or(4);
            let mode = PrimitiveMode::from_gltf_u32(mode_raw.min(u32::MAX as u64) as u32)
                .ok_or_else(|| {
                    Error::invalid(format!("{pp}.mode"), format!("{mode_raw} is not 0..=6"))
                })?;
            let material = json::opt_index(po, "material", &pp, materials, "materials")?;
            let ap = format!("{pp}.attributes");
            let attrs = json::opt_obj(po, "attributes", &pp)?
                .ok_or_else(|| Error::invalid(&ap, "required property is missing"))?;
            let mut prim = Primitive {
                mode,
                material,
                ..Primitive::default()
            };
            let mut vertex_count: Option<(usize, String)> = None;
            let mut sets: [Vec<(u64, usize, String)>; 4] = Default::default();
            for (name, v) in attrs {
                let site = format!("{ap}.{name}");
                let a = json::index_value(v, &site, accessors, "accessors")?;
                let count = dec.get(a).count;
                match &vertex_count {
                    None => vertex_count = Some((count, site.clone())),
                    Some((c, first)) if *c != count => {
                        return Err(Error::invalid(
                            &site,
                            format!("has {count} elements but {first} has {c}"),
                        ))
                    }
                    _ => {}
                }
                let set = |prefix: &str| -> Option<u64> { name.strip_prefix(prefix)?.parse().ok() };
                match name.as_str() {
                    "POSITION" => {
                        dec.expect(
                            a,
                            || site.clone(),
                            &["VEC3"],
                            float_or_small_int_ok,
                            "FLOAT or (KHR_mesh_quantization) 8/16-bit integers",
                        )?;
                        prim.positions = chunked(dec.f32s(a)?);
                    }
                    "NORMAL" => {
                        dec.expect(
                            a,
                            || site.clone(),
                            &["VEC3"],
                            signed_normalized_ok,
                            "FLOAT or normalized BYTE/SHORT",
                        )?;
                        prim.normals = Some(chunked(dec.f32s(a)?));
                    }
                    "TANGENT" => {
                        dec.expect(
                            a,
                            || site.clone(),
                            &["VEC4"],
                            signed_normalized_ok,
                            "FLOAT or normalized BYTE/SHORT",
                        )?;
                        prim.tangents = Some(chunked(dec.f32s(a)?));
                    }
                    _ => {
                        if let Some(n) = set("TEXCOORD_") {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC2"],
                                float_or_small_int_ok,
                                "FLOAT or 8/16-bit integers",
                            )?;
                            sets[0].push((n, a, site));
                        } else if let Some(n) = set("COLOR_") {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC3", "VEC4"],
                                unsigned_normalized_ok,
                                "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT",
                            )?;
                            sets[1].push((n, a, site));
                        } else if let Some(n) = set("JOINTS_") {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC4"],
                                joints_ok,
                                "UNSIGNED_BYTE/UNSIGNED_SHORT",
                            )?;
                            sets[2].push((n, a, site));
                        } else if let Some(n) = set("WEIGHTS_") {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC4"],
                                unsigned_normalized_ok,
                                "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT",
                            )?;
                            sets[3].push((n, a, site));
                        } else if !name.starts_with('_') {
                            cx.warnings
                                .push(format!("{site}: unknown attribute semantic, ignored"));
                        }
                    }
                }
            }
            for list in &mut sets {
                list.sort();
                for (k, (n, _, site)) in list.iter().enumerate() {
                    if *n != k as u64 {
                        cx.warnings
                            .push(format!("{site}: set indices are not contiguous from 0"));
                    }
                }
            }
            for (_, a, _) in &sets[0] {
                prim.texcoords.push(chunked(dec.f32s(*a)?));
            }
            for (_, a, _) in &sets[1] {
                let v = dec.f32s(*a)?;
                prim.colors.push(if dec.get(*a).element.components == 3 {
                    v.chunks_exact(3).map(|c| [c[0], c[1], c[2], 1.0]).collect()
                } else {
                    chunked(v)
                });
            }
            for (_, a, _) in &sets[2] {
                let v = dec.u32s(*a)?;
                prim.joints.push(
                    v.chunks_exact(4)
                        .map(|c| [c[0] as u16, c[1] as u16, c[2] as u16, c[3] as u16])
                        .collect(),
                );
            }
            for (_, a, site) in &sets[3] {
                let weights = dec.f32s(*a)?;
                // glTF 2.0 §3.7.3.3 "Skinned Mesh Attributes": joint weights MUST NOT be
                // negative. Refusing them (and NaN/infinite floats) here gives every skinning
                // back end the same input.
                if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
                    return Err(Error::invalid(
                        site.clone(),
                        format!(
                            "vertex {} has weight {} (weights must be finite and not negative)",
                            i / 4,
                            weights[i]
                        ),
                    ));
                }
                prim.weights.push(chunked(weights));
            }
            if sets[2].len() != sets[3].len() {
                cx.warnings.push(format!(
                    "{ap}: JOINTS_n and WEIGHTS_n sets differ in number"
                ));
            }
            let vertices = vertex_count.as_ref().map_or(0, |v| v.0);
            prim.vertex_count = vertices;
            if prim.positions.is_empty() {
                cx.warnings.push(format!(
                    "{ap}: no POSITION; the primitive will not be drawn"
                ));
            }
            if let Some(ia) = json::opt_index(po, "indices", &pp, accessors, "accessors")? {
                let site = format!("{pp}.indices");
                dec.expect(
                    ia,
                    || site.clone(),
                    &["SCALAR"],
                    indices_ok,
                    "UNSIGNED_BYTE/UNSIGNED_SHORT/UNSIGNED_INT",
                )?;
                let idx = dec.u32s(ia)?;
                if let Some((k, &bad)) = idx
                    .iter()
                    .enumerate()
                    .find(|&(_, &i)| i as usize >= vertices)
                {
                    return Err(Error::invalid(
                        site,
                        format!(
                            "index {bad} at position {k} is out of range ({vertices} vertices)"
                        ),
                    ));
                }
                prim.indices = Some(idx);
            }
            let targets = json::array(po, "targets", &pp)?;
            for (ti, tv) in targets.iter().enumerate() {
                let tp = format!("{pp}.targets[{ti}]");
                let to = json::as_obj(tv, &tp)?;
                let mut target = MorphTarget::default();
                for (name, v) in to {
                    let site = format!("{tp}.{name}");
                    let a = json::index_value(v, &site, accessors, "accessors")?;
                    let check_count = |a: usize| -> Result<()> {
                        let c = dec.get(a).count;
                        if c != vertices {
                            return Err(Error::invalid(
                                &site,
                                format!("has {c} elements, the primitive has {vertices} vertices"),
                            ));
                        }
                        Ok(())
                    };
                    match name.as_str() {
                        "POSITION" => {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC3"],
                                float_or_small_int_ok,
                                "FLOAT or (KHR_mesh_quantization) 8/16-bit integers",
                            )?;
                            check_count(a)?;
                            target.positions = Some(chunked(dec.f32s(a)?));
                        }
                        "NORMAL" | "TANGENT" => {
                            dec.expect(
                                a,
                                || site.clone(),
                                &["VEC3"],
                                signed_normalized_ok,
                                "FLOAT or normalized BYTE/SHORT",
                            )?;
                            check_count(a)?;
                            let v = Some(chunked(dec.f32s(a)?));
                            if name == "NORMAL" {
                                target.normals = v;
                            } else {
                                target.tangents = v;
                            }
                        }
                        _ => {}
                    }
                }
                prim.targets.push(target);
            }
            match target_count {
                None => target_count = Some(targets.len()),
                Some(n) if n != targets.len() => {
                    return Err(Error::invalid(
                        format!("{pp}.targets"),
                        format!("has {} morph targets, primitive 0 has {n}", targets.len()),
                    ))
                }
                _ => {}
            }
            primitives.push(prim);
        }
        let targets = target_count.unwrap_or(0);
        let weights = match json::opt_f32_vec(o, "weights", &path)? {
            Some(w) if w.len() == targets => w,
            Some(w) => {
                cx.warnings.push(format!(
                    "{path}.weights: {} weights for {targets} morph targets; using zeros",
                    w.len()
                ));
                vec![0.0; targets]
            }
            None => vec![0.0; targets],
        };
        meshes.push(Mesh {
            name: json::name(o, &path)?,
            primitives,
            weights,
        });
    }
    Ok(meshes)
}

fn parse_nodes(
    root: &Obj,
    warnings: &mut Vec<String>,
    meshes: &[Mesh],
    cameras: usize,
    lights: usize,
) -> Result<Vec<NodeDesc>> {
    let n = count(root, "nodes")?;
    let skins = count(root, "skins")?;
    let mut nodes = Vec::with_capacity(n);
    for item in each(root, "nodes")? {
        let (_, path, o) = item?;
        let children = json::index_array(o, "children", &path, n, "nodes")?;
        let mesh = json::opt_index(o, "mesh", &path, meshes.len(), "meshes")?;
        let skin = json::opt_index(o, "skin", &path, skins, "skins")?;
        let camera = json::opt_index(o, "camera", &path, cameras, "cameras")?;
        let mut light = None;
        if let Some(ext) = json::opt_obj(o, "extensions", &path)? {
            let ep = format!("{path}.extensions");
            if let Some(l) = json::opt_obj(ext, "KHR_lights_punctual", &ep)? {
                light = Some(json::req_index(
                    l,
                    "light",
                    &format!("{ep}.KHR_lights_punctual"),
                    lights,
                    "lights",
                )?);
            }
        }
        let matrix = json::opt_f32_n::<16>(o, "matrix", &path)?.map(|m| Mat4::from_cols_array(&m));
        let t = json::opt_f32_n::<3>(o, "translation", &path)?;
        let r = json::opt_f32_n::<4>(o, "rotation", &path)?;
        let s = json::opt_f32_n::<3>(o, "scale", &path)?;
        let transform = match matrix {
            Some(m) => {
                let last_row = m.row(3);
                if last_row != glam::Vec4::W {
                    // Propagation keeps the three rows above it (`Affine3x4`).
                    warnings.push(format!(
                        "{path}.matrix: last row is {:?}, not [0, 0, 0, 1] (glTF 2.0 §3.5.3: a \
                         node matrix must be decomposable into translation, rotation and \
                         scale); it is taken as [0, 0, 0, 1]",
                        last_row.to_array()
                    ));
                }
                if t.is_some() || r.is_some() || s.is_some() {
                    warnings.push(format!(
                        "{path}: has both matrix and translation/rotation/scale; the matrix is used"
                    ));
                }
                Transform::from_matrix(m)
            }
            None => {
                let mut rotation = r.map_or(Quat::IDENTITY, Quat::from_array);
                let len = rotation.length();
                if len > 0.0 && len.is_finite() {
                    rotation /= len;
                } else {
                    return Err(Error::invalid(
                        format!("{path}.rotation"),
                        "is not a non-zero quaternion",
                    ));
                }
                Transform {
                    translation: t.map_or(Vec3::ZERO, Vec3::from_array),
                    rotation,
                    scale: s.map_or(Vec3::ONE, Vec3::from_array),
                }
            }
        };
        let weights = json::opt_f32_vec(o, "weights", &path)?;
        if let (Some(w), Some(m)) = (&weights, mesh) {
            let targets = meshes[m].morph_target_count();
            if w.len() != targets {
                return Err(Error::invalid(
                    format!("{path}.weights"),
                    format!(
                        "has {} weights, meshes[{m}] has {targets} morph targets",
                        w.len()
                    ),
                ));
            }
        }
        nodes.push(NodeDesc {
            name: json::name(o, &path)?,
            transform,
            matrix,
            children,
            parent: None,
            mesh,
            skin,
            camera,
            light,
            weights,
        });
    }
    Ok(nodes)
}

fn parse_skins(root: &Obj, dec: &Decoder, nodes: usize) -> Result<Vec<Skin>> {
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
fn check_joint_indices(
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

fn parse_animations(
    cx: &mut Ctx,
    dec: &Decoder,
    nodes: &mut [NodeDesc],
    meshes: &[Mesh],
) -> Result<Vec<AnimationClip>> {
    let accessors = dec.accessors.len();
    let mut clips = Vec::new();
    let mut trs_animated = vec![false; nodes.len()];
    for item in each(cx.root, "animations")? {
        let (_, path, o) = item?;
        let sampler_list = json::array(o, "samplers", &path)?;
        let mut samplers = Vec::with_capacity(sampler_list.len());
        for (si, sv) in sampler_list.iter().enumerate() {
            let sp = format!("{path}.samplers[{si}]");
            let so = json::as_obj(sv, &sp)?;
            let input = json::req_index(so, "input", &sp, accessors, "accessors")?;
            let output = json::req_index(so, "output", &sp, accessors, "accessors")?;
            let interpolation = match json::opt_str(so, "interpolation", &sp)? {
                None | Some("LINEAR") => Interpolation::Linear,
                Some("STEP") => Interpolation::Step,
                Some("CUBICSPLINE") => Interpolation::CubicSpline,
                Some(other) => {
                    return Err(Error::invalid(
                        format!("{sp}.interpolation"),
                        format!("\"{other}\" is not LINEAR, STEP or CUBICSPLINE"),
                    ))
                }
            };
            samplers.push((input, output, interpolation, sp));
        }
        let mut clip = AnimationClip {
            name: json::name(o, &path)?,
            markers: crate::markers::read(o, &path, &mut cx.warnings),
            ..AnimationClip::default()
        };
        // Input accessor → index into clip.times (shared inputs decoded once).
        let mut times_of: HashMap<usize, usize> = HashMap::new();
        let mut seen = std::collections::HashSet::new();
        for (ci, cv) in json::array(o, "channels", &path)?.iter().enumerate() {
            let cp = format!("{path}.channels[{ci}]");
            let co = json::as_obj(cv, &cp)?;
            let s = json::req_index(co, "sampler", &cp, samplers.len(), "samplers")?;
            let tp = format!("{cp}.target");
            let target = json::opt_obj(co, "target", &cp)?
                .ok_or_else(|| Error::invalid(&tp, "required property is missing"))?;
            let path_str = json::opt_str(target, "path", &tp)?.ok_or_else(|| {
                Error::invalid(format!("{tp}.path"), "required property is missing")
            })?;
            let target_path = match path_str {
                "translation" => TargetPath::Translation,
                "rotation" => TargetPath::Rotation,
                "scale" => TargetPath::Scale,
                "weights" => TargetPath::Weights,
                "pointer" => {
                    cx.warnings.push(format!("{tp}: path \"pointer\" (KHR_animation_pointer) is not supported; channel skipped"));
                    continue;
                }
                other => {
                    return Err(Error::invalid(
                        format!("{tp}.path"),
                        format!("\"{other}\" is not translation, rotation, scale or weights"),
                    ))
                }
            };
            // A channel without a target node is allowed (extensions may target other things).
            let Some(node) = json::opt_index(target, "node", &tp, nodes.len(), "nodes")? else {
                cx.warnings.push(format!("{tp}: no node; channel skipped"));
                continue;
            };
            let (input, output, interpolation, sp) = &samplers[s];
            let (input, output, interpolation) = (*input, *output, *interpolation);
            dec.expect(input, || format!("{sp}.input"), &["SCALAR"], float, "FLOAT")?;
            let keys = dec.get(input).count;
            let components = match target_path {
                TargetPath::Translation | TargetPath::Scale => {
                    dec.expect(
                        output,
                        || format!("{sp}.output"),
                        &["VEC3"],
                        float,
                        "FLOAT (for translation and scale)",
                    )?;
                    3
                }
                TargetPath::Rotation => {
                    dec.expect(
                        output,
                        || format!("{sp}.output"),
                        &["VEC4"],
                        signed_normalized_ok_any,
                        "FLOAT or normalized 8/16-bit integers (for rotation)",
                    )?;
                    4
                }
                TargetPath::Weights => {
                    dec.expect(
                        output,
                        || format!("{sp}.output"),
                        &["SCALAR"],
                        signed_normalized_ok_any,
                        "FLOAT or normalized 8/16-bit integers (for weights)",
                    )?;
                    match nodes[node].mesh.map(|m| meshes[m].morph_target_count()) {
                        Some(n) if n > 0 => n,
                        _ => {
                            cx.warnings.push(format!("{tp}: weights target nodes[{node}] has no morph targets; channel skipped"));
                            continue;
                        }
                    }
                }
            };
            let per_key = if interpolation == Interpolation::CubicSpline {
                3
            } else {
                1
            };
            let expected = keys.checked_mul(per_key * components);
            let out_count = dec.get(output).count * dec.get(output).element.components;
            if expected != Some(out_count) {
                return Err(Error::invalid(
                    format!("{sp}.output"),
                    format!(
                        "has {out_count} values, but {keys} keyframes of {} need {}",
                        interpolation.as_gltf_str(),
                        // In u128: a count near 2^61 (no bufferView) overflows usize here.
                        keys as u128 * per_key as u128 * components as u128
                    ),
                ));
            }
            if !seen.insert((node, target_path)) {
                cx.warnings.push(format!(
                    "{cp}: a second channel for nodes[{node}].{path_str}; skipped"
                ));
                continue;
            }
            let times = match times_of.get(&input) {
                Some(&t) => t,
                None => {
                    let t = dec.f32s(input)?;
                    // §3.11: input times are strictly increasing; NaN/∞ would break sampling.
                    if let Some(k) = t.iter().position(|x| !x.is_finite()) {
                        return Err(Error::invalid(
                            format!("{sp}.input"),
                            format!("keyframe {k} is not finite"),
                        ));
                    }
                    if let Some(k) = t.windows(2).position(|w| w[1] <= w[0]) {
                        return Err(Error::invalid(
                            format!("{sp}.input"),
                            format!(
                                "not strictly increasing: keyframe {} ({}) follows {}",
                                k + 1,
                                t[k + 1],
                                t[k]
                            ),
                        ));
                    }
                    clip.duration = clip.duration.max(*t.last().unwrap_or(&0.0));
                    clip.times.push(t);
                    times_of.insert(input, clip.times.len() - 1);
                    clip.times.len() - 1
                }
            };
            let mut values = dec.f32s(output)?;
            if let Some(k) = values.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("{sp}.output"),
                    format!("value {k} is not finite"),
                ));
            }
            if target_path == TargetPath::Rotation {
                // Normalize keyframe quaternions, not CUBICSPLINE tangents (elements 0 and 2).
                for (e, q) in values.chunks_exact_mut(4).enumerate() {
                    if per_key == 3 && e % 3 != 1 {
                        continue;
                    }
                    let n = sinew_scene::normalize_rotation_key([q[0], q[1], q[2], q[3]]);
                    q.copy_from_slice(&n);
                }
            }
            if target_path != TargetPath::Weights {
                trs_animated[node] = true;
            }
            clip.channels.push(Channel {
                target_node: node,
                path: target_path,
                interpolation,
                times,
                values,
                components,
            });
        }
        clips.push(clip);
    }
    for (i, node) in nodes.iter_mut().enumerate() {
        if trs_animated[i] && node.matrix.take().is_some() {
            cx.warnings.push(format!(
                "nodes[{i}]: has a matrix but is animated; decomposed into translation, rotation, scale"
            ));
        }
    }
    Ok(clips)
}

fn signed_normalized_ok_any(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && ct.is_small_int())
}

/// The node graph must be a forest (§3.5.2 "Nodes and Hierarchy"): no node is its own
/// ancestor and none has two parents. Checked iteratively, in O(nodes).
fn check_forest(nodes: &mut [NodeDesc]) -> Result<()> {
    let n = nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (p, node) in nodes.iter().enumerate() {
        for (k, &c) in node.children.iter().enumerate() {
            let path = format!("nodes[{p}].children[{k}]");
            if c == p {
                return Err(Error::invalid(
                    path,
                    format!("node {p} lists itself as a child"),
                ));
            }
            if let Some(q) = parent[c] {
                return Err(Error::invalid(
                    path,
                    format!("node {c} already has parent {q}; a node can have only one parent"),
                ));
            }
            parent[c] = Some(p);
        }
    }
    // 0 unknown, 1 on the current upward walk, 2 reaches a root.
    let mut state = vec![0u8; n];
    let mut walk = Vec::new();
    for start in 0..n {
        let mut at = start;
        loop {
            match state[at] {
                2 => break,
                1 => {
                    return Err(Error::invalid(
                        format!("nodes[{at}].children"),
                        format!("cycle: node {at} is its own ancestor"),
                    ))
                }
                _ => {}
            }
            state[at] = 1;
            walk.push(at);
            match parent[at] {
                Some(p) => at = p,
                None => break,
            }
        }
        for w in walk.drain(..) {
            state[w] = 2;
        }
    }
    for (node, p) in nodes.iter_mut().zip(parent) {
        node.parent = p;
    }
    Ok(())
}

fn parse_scenes(root: &Obj, nodes: &[NodeDesc]) -> Result<Vec<SceneDesc>> {
    each(root, "scenes")?
        .map(|item| {
            let (_, path, o) = item?;
            let roots = json::index_array(o, "nodes", &path, nodes.len(), "nodes")?;
            let mut seen = std::collections::HashSet::new();
            for (k, &r) in roots.iter().enumerate() {
                let p = format!("{path}.nodes[{k}]");
                if let Some(parent) = nodes[r].parent {
                    return Err(Error::invalid(
                        p,
                        format!(
                            "node {r} is a child of node {parent}; scene roots must be root nodes"
                        ),
                    ));
                }
                if !seen.insert(r) {
                    return Err(Error::invalid(p, format!("node {r} is listed twice")));
                }
            }
            Ok(SceneDesc {
                name: json::name(o, &path)?,
                nodes: roots,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use base64::Engine as _;
    use glam::{Mat4, Quat, Vec3};
    use serde_json::{json, Value};
    use sinew_scene::{
        Camera, GlobalTransform, Interpolation, Light, LocalMatrix, MeshBinding, MorphWeights,
        Name, Parent, Transform,
    };

    use crate::{GltfAsset, LoadOptions};

    /// A document whose buffer 0 is `floats` as a data URI, with one view and one accessor
    /// per `(offset, count, type)` span of it.
    fn doc(floats: &[f32], spans: &[(usize, usize, &str)], rest: Value) -> Vec<u8> {
        let bin: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        );
        let width = |t: &str| match t {
            "SCALAR" => 1,
            "VEC3" => 3,
            "VEC4" => 4,
            _ => 16,
        };
        let mut d = json!({
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": bin.len(), "uri": uri}],
            "bufferViews": spans.iter().map(|&(o, c, t)| json!({"buffer": 0, "byteOffset": o * 4, "byteLength": c * width(t) * 4})).collect::<Vec<_>>(),
            "accessors": spans.iter().enumerate().map(|(i, &(_, c, t))| json!({"bufferView": i, "componentType": 5126, "count": c, "type": t})).collect::<Vec<_>>(),
        });
        for (k, v) in rest.as_object().unwrap() {
            d[k] = v.clone();
        }
        serde_json::to_vec(&d).unwrap()
    }

    fn load(bytes: &[u8]) -> GltfAsset {
        GltfAsset::from_slice(bytes, &LoadOptions::default()).unwrap()
    }

    #[test]
    fn matrix_nodes_keep_their_matrix_and_globals_multiply_down() {
        let m = Mat4::from_cols_array(&[
            2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 2.0, 3.0, 1.0,
        ]);
        let bytes = doc(
            &[],
            &[],
            json!({
                "nodes": [{"matrix": m.to_cols_array(), "children": [1]}, {"translation": [1, 0, 0], "name": "child"}],
                "scenes": [{"nodes": [0]}]
            }),
        );
        let asset = load(&bytes);
        assert_eq!(
            asset.nodes[0].matrix,
            Some(m),
            "kept exactly (sheared, not decomposable)"
        );
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        let (root, child) = (inst.entity(0).unwrap(), inst.entity(1).unwrap());
        assert_eq!(world.get::<&LocalMatrix>(root).unwrap().0, m);
        assert!(world.get::<&LocalMatrix>(child).is_err());
        assert_eq!(world.get::<&Parent>(child).unwrap().0, root);
        assert_eq!(world.get::<&Name>(child).unwrap().0, "child");
        let want = m * Mat4::from_translation(Vec3::X);
        assert_eq!(
            world.get::<&GlobalTransform>(child).unwrap().0.to_mat4(),
            want
        );
    }

    /// A projective node matrix (not allowed by the spec) loads with a warning, and its
    /// globals use the affine part, the only part an `Affine3x4` holds.
    #[test]
    fn matrix_with_a_projective_last_row_warns() {
        let mut m = Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0));
        m.x_axis.w = 0.5;
        let bytes = doc(
            &[],
            &[],
            json!({
                "nodes": [{"matrix": m.to_cols_array()}, {"matrix": Mat4::IDENTITY.to_cols_array()}],
                "scenes": [{"nodes": [0, 1]}]
            }),
        );
        let asset = load(&bytes);
        let warned: Vec<&String> = asset
            .warnings
            .iter()
            .filter(|w| w.contains(".matrix: last row is [0.5, 0.0, 0.0, 1.0]"))
            .collect();
        assert_eq!(warned.len(), 1, "{:?}", asset.warnings);
        assert!(warned[0].starts_with("nodes[0].matrix"), "{warned:?}");
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        let global = world
            .get::<&GlobalTransform>(inst.entity(0).unwrap())
            .unwrap()
            .0;
        assert_eq!(global.translation(), Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(global.to_mat4().row(3), glam::Vec4::W);
    }

    #[test]
    fn animated_matrix_nodes_are_decomposed_with_a_warning() {
        let m = Transform {
            translation: Vec3::new(1.0, 2.0, 3.0),
            rotation: Quat::from_rotation_y(0.5),
            scale: Vec3::splat(2.0),
        }
        .compute_matrix();
        let bytes = doc(
            &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            &[(0, 2, "SCALAR"), (2, 2, "VEC3")],
            json!({
                "nodes": [{"matrix": m.to_cols_array()}],
                "animations": [{"samplers": [{"input": 0, "output": 1}], "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}],
            }),
        );
        let asset = load(&bytes);
        assert_eq!(asset.nodes[0].matrix, None);
        assert!(asset.nodes[0]
            .transform
            .compute_matrix()
            .abs_diff_eq(m, 1e-5));
        assert!(asset
            .warnings
            .iter()
            .any(|w| w.starts_with("nodes[0]: has a matrix but is animated")));
        assert_eq!(asset.default_scene, None);
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        assert_eq!(inst.roots.len(), 1, "no scenes: every root node");
    }

    #[test]
    fn morph_weights_come_from_node_then_mesh_then_zeros() {
        let floats = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let prim =
            json!({"attributes": {"POSITION": 0}, "targets": [{"POSITION": 0}, {"POSITION": 0}]});
        let bytes = doc(
            &floats,
            &[(0, 3, "VEC3")],
            json!({
                "meshes": [{"primitives": [prim], "weights": [0.25, 0.5]}, {"primitives": [prim]}],
                "nodes": [{"mesh": 0, "weights": [1.0, 0.0]}, {"mesh": 0}, {"mesh": 1}],
                "scenes": [{"nodes": [0, 1, 2]}]
            }),
        );
        let asset = load(&bytes);
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        let w = |n| {
            world
                .get::<&MorphWeights>(inst.entity(n).unwrap())
                .unwrap()
                .0
                .clone()
        };
        assert_eq!(
            (w(0), w(1), w(2)),
            (vec![1.0, 0.0], vec![0.25, 0.5], vec![0.0, 0.0])
        );
    }

    #[test]
    fn cameras_and_lights_become_components() {
        let bytes = doc(
            &[],
            &[],
            json!({
                "extensionsUsed": ["KHR_lights_punctual"],
                "extensions": {"KHR_lights_punctual": {"lights": [{"type": "spot", "intensity": 3.0, "spot": {"outerConeAngle": 0.5}}]}},
                "cameras": [{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1}}],
                "nodes": [{"camera": 0}, {"extensions": {"KHR_lights_punctual": {"light": 0}}}],
                "scenes": [{"nodes": [0, 1]}]
            }),
        );
        let asset = load(&bytes);
        assert!(asset.warnings.is_empty(), "{:?}", asset.warnings);
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        assert_eq!(
            *world.get::<&Camera>(inst.entity(0).unwrap()).unwrap(),
            asset.cameras[0]
        );
        let light = world.get::<&Light>(inst.entity(1).unwrap()).unwrap();
        assert_eq!(light.intensity, 3.0);
        assert!(
            matches!(light.kind, sinew_scene::LightKind::Spot { outer_cone_angle, inner_cone_angle }
            if outer_cone_angle == 0.5 && inner_cone_angle == 0.0)
        );
    }

    #[test]
    fn spawning_many_instances_shares_meshes_and_clips() {
        let asset = GltfAsset::demo();
        let mut world = hecs::World::new();
        let instances: Vec<_> = (0..1000)
            .map(|_| asset.spawn(&mut world).unwrap())
            .collect();
        let per = asset.scene_nodes(asset.default_scene).unwrap().len();
        assert_eq!(world.len() as usize, 1000 * per);
        for binding in world.query::<&MeshBinding>().iter() {
            assert!(Arc::ptr_eq(
                &binding.mesh,
                &asset.meshes[binding.mesh_index]
            ));
        }
        assert!(instances
            .iter()
            .all(|i| Arc::ptr_eq(&i.animations, &asset.animations)));
        assert_eq!(instances[10].despawn(&mut world), per);
        assert_eq!(world.len() as usize, 999 * per);
        assert!(asset
            .spawn_scene(&mut world, 99)
            .unwrap_err()
            .to_string()
            .starts_with("scenes[99]"));
    }

    #[test]
    fn default_scene_is_the_documents_scene() {
        let bytes = doc(
            &[],
            &[],
            json!({"nodes": [{}, {}], "scenes": [{"nodes": [0]}, {"nodes": [1]}], "scene": 1}),
        );
        let asset = load(&bytes);
        assert_eq!(asset.default_scene, Some(1));
        let mut world = hecs::World::new();
        let inst = asset.spawn(&mut world).unwrap();
        assert_eq!((inst.entity(0), inst.entity(1).is_some()), (None, true));
    }

    #[test]
    fn shared_inputs_are_decoded_once_and_cubic_tangents_stay_unnormalized() {
        // 2 keys; CUBICSPLINE rotation output: (in, value, out) × 2, values of length 2.
        let mut floats = vec![0.0, 1.0];
        for _ in 0..2 {
            floats.extend([3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 5.0, 0.0, 0.0, 0.0]);
        }
        floats.extend([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let bytes = doc(
            &floats,
            &[(0, 2, "SCALAR"), (2, 6, "VEC4"), (26, 2, "VEC3")],
            json!({
                "nodes": [{}],
                "animations": [{"samplers": [{"input": 0, "output": 1, "interpolation": "CUBICSPLINE"}, {"input": 0, "output": 2}],
                    "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}, {"sampler": 1, "target": {"node": 0, "path": "scale"}}]}]
            }),
        );
        let asset = load(&bytes);
        let clip = &asset.animations[0];
        assert_eq!(clip.times, vec![vec![0.0, 1.0]]);
        assert_eq!(clip.duration, 1.0);
        let rot = &clip.channels[0];
        assert_eq!(rot.interpolation, Interpolation::CubicSpline);
        assert_eq!(
            &rot.values[0..12],
            &[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 5.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(clip.channels[1].times, rot.times);
    }

    #[test]
    fn resolvers_and_outside_paths() {
        let floats: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
            .iter()
            .flat_map(|f| f.to_le_bytes())
            .collect();
        let gltf = |uri: &str| {
            serde_json::to_vec(&json!({
                "asset": {"version": "2.0"},
                "buffers": [{"byteLength": 36, "uri": uri}],
                "bufferViews": [{"buffer": 0, "byteLength": 36}],
                "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]
            }))
            .unwrap()
        };
        // A virtual file system.
        let data = floats.clone();
        let options = LoadOptions {
            resolver: Some(Arc::new(move |uri: &str| {
                if uri == "dir/my mesh.bin" {
                    Ok(data.clone())
                } else {
                    Err(format!("{uri}: not in the VFS"))
                }
            })),
            ..LoadOptions::default()
        };
        let asset = GltfAsset::from_slice(&gltf("dir/my%20mesh.bin"), &options).unwrap();
        assert_eq!(asset.meshes[0].primitives[0].positions[2], [0.0, 1.0, 0.0]);
        let e = GltfAsset::from_slice(&gltf("other.bin"), &options)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("buffers[0].uri: other.bin: not in the VFS"),
            "{e}"
        );

        // A file one folder up: refused unless allowed.
        let root = std::env::temp_dir().join(format!("sinew-gltf-unit-{}", std::process::id()));
        std::fs::create_dir_all(root.join("sub")).unwrap();
        std::fs::write(root.join("up.bin"), &floats).unwrap();
        std::fs::write(root.join("sub/a.gltf"), gltf("../up.bin")).unwrap();
        let e = GltfAsset::from_path(root.join("sub/a.gltf"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("escapes the asset's folder"), "{e}");
        let allow = LoadOptions {
            allow_outside_paths: true,
            ..LoadOptions::default()
        };
        assert!(GltfAsset::from_path_with(root.join("sub/a.gltf"), &allow).is_ok());
        // A file longer than byteLength is read only up to byteLength.
        std::fs::write(
            root.join("sub/long.bin"),
            [floats.as_slice(), &[7u8; 100]].concat(),
        )
        .unwrap();
        std::fs::write(root.join("sub/b.gltf"), gltf("long.bin")).unwrap();
        assert!(GltfAsset::from_path(root.join("sub/b.gltf")).is_ok());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn khr_mesh_quantization_assets_load() {
        // 3 vertices: POSITION as SHORT (stride 8), NORMAL as normalized BYTE (stride 4),
        // TEXCOORD_0 as UNSIGNED_SHORT (not normalized).
        let mut bin = Vec::new();
        for p in [[0i16, 0, 0], [100, 0, -7], [0, 300, 0]] {
            p.iter().for_each(|c| bin.extend(c.to_le_bytes()));
            bin.extend([0, 0]);
        }
        for n in [[0i8, 127, 0], [-128, 0, 0], [0, 0, 64]] {
            bin.extend(n.map(|c| c as u8));
            bin.push(0);
        }
        for t in [[0u16, 1], [2, 3], [4, 65535]] {
            t.iter().for_each(|c| bin.extend(c.to_le_bytes()));
        }
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        );
        let d = json!({
            "asset": {"version": "2.0"},
            "extensionsUsed": ["KHR_mesh_quantization"],
            "extensionsRequired": ["KHR_mesh_quantization"],
            "buffers": [{"byteLength": bin.len(), "uri": uri}],
            "bufferViews": [
                {"buffer": 0, "byteLength": 24, "byteStride": 8},
                {"buffer": 0, "byteOffset": 24, "byteLength": 12, "byteStride": 4},
                {"buffer": 0, "byteOffset": 36, "byteLength": 12}
            ],
            "accessors": [
                {"bufferView": 0, "componentType": 5122, "count": 3, "type": "VEC3"},
                {"bufferView": 1, "componentType": 5120, "normalized": true, "count": 3, "type": "VEC3"},
                {"bufferView": 2, "componentType": 5123, "count": 3, "type": "VEC2"}
            ],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}}]}],
            "nodes": [{"mesh": 0, "scale": [0.01, 0.01, 0.01]}]
        });
        let asset = load(&serde_json::to_vec(&d).unwrap());
        assert!(asset.warnings.is_empty(), "{:?}", asset.warnings);
        let prim = &asset.meshes[0].primitives[0];
        assert_eq!(
            prim.positions,
            vec![[0.0, 0.0, 0.0], [100.0, 0.0, -7.0], [0.0, 300.0, 0.0]]
        );
        assert_eq!(prim.normals.as_ref().unwrap()[1], [-1.0, 0.0, 0.0]);
        assert_eq!(prim.normals.as_ref().unwrap()[2][2], 64.0 / 127.0);
        assert_eq!(
            prim.texcoords[0],
            vec![[0.0, 1.0], [2.0, 3.0], [4.0, 65535.0]]
        );
    }

    #[test]
    fn materials_textures_samplers_and_images() {
        use sinew_scene::{AlphaMode, ImageSource};
        let png = b"\x89PNG\r\n\x1a\nrest-of-png".to_vec();
        let floats: Vec<f32> = png
            .chunks(4)
            .map(|c| {
                let mut b = [0u8; 4];
                b[..c.len()].copy_from_slice(c);
                f32::from_le_bytes(b)
            })
            .collect();
        let bytes = doc(
            &floats,
            &[],
            json!({
                "bufferViews": [{"buffer": 0, "byteLength": png.len()}],
                "images": [
                    {"bufferView": 0, "mimeType": "image/png"},
                    {"uri": "data:image/jpeg;base64,/9j/AA==", "name": "jpeg"},
                    {"uri": "textures/missing.webp"}
                ],
                "samplers": [{"magFilter": 9728, "wrapS": 33071}],
                "textures": [{"source": 0, "sampler": 0}, {"source": 1}, {}],
                "materials": [{
                    "name": "m",
                    "pbrMetallicRoughness": {"baseColorFactor": [1, 0.5, 0.25, 1], "metallicFactor": 0.0,
                        "baseColorTexture": {"index": 0, "texCoord": 1,
                            "extensions": {"KHR_texture_transform": {"offset": [0.5, 0], "rotation": 1.5, "scale": [2, 2], "texCoord": 0}}}},
                    "normalTexture": {"index": 1, "scale": 0.5},
                    "occlusionTexture": {"index": 1, "strength": 0.25},
                    "emissiveFactor": [1, 1, 0],
                    "alphaMode": "MASK", "alphaCutoff": 0.3, "doubleSided": true,
                    "extensions": {"KHR_materials_unlit": {}, "KHR_materials_pbrSpecularGlossiness": {
                        "diffuseFactor": [0.5, 0.5, 0.5, 1], "glossinessFactor": 0.1, "specularGlossinessTexture": {"index": 2}}}
                }, {}]
            }),
        );
        let asset = GltfAsset::from_slice(&bytes, &LoadOptions::default()).unwrap();
        assert_eq!(
            asset.images[0].source,
            ImageSource::Bytes(png.clone().into())
        );
        assert_eq!(asset.images[1].mime_type.as_deref(), Some("image/jpeg"));
        assert_eq!(
            asset.images[1].source,
            ImageSource::Bytes(vec![0xFF, 0xD8, 0xFF, 0].into())
        );
        // Missing file (no resolver): a warning, the URI kept, MIME type from the extension.
        assert_eq!(
            asset.images[2].source,
            ImageSource::Uri("textures/missing.webp".into())
        );
        assert_eq!(asset.images[2].mime_type.as_deref(), Some("image/webp"));
        assert!(asset
            .warnings
            .iter()
            .any(|w| w.starts_with("images[2].uri")));
        assert_eq!(
            (
                asset.samplers[0].mag_filter,
                asset.samplers[0].wrap_s,
                asset.samplers[0].wrap_t
            ),
            (Some(9728), 33071, 10497)
        );
        assert_eq!(
            (asset.textures[0].sampler, asset.textures[2].source),
            (Some(0), None)
        );
        let m = &asset.materials[0];
        assert_eq!(m.base_color_factor, [1.0, 0.5, 0.25, 1.0]);
        assert_eq!((m.metallic_factor, m.roughness_factor), (0.0, 1.0));
        let base = m.base_color_texture.unwrap();
        assert_eq!((base.texture, base.tex_coord), (0, 1));
        let tt = base.transform.unwrap();
        assert_eq!(
            (tt.offset, tt.rotation, tt.scale, tt.tex_coord),
            ([0.5, 0.0], 1.5, [2.0, 2.0], Some(0))
        );
        assert_eq!(m.normal_texture.unwrap().scale, 0.5);
        assert_eq!(m.occlusion_texture.unwrap().strength, 0.25);
        assert_eq!(m.emissive_factor, [1.0, 1.0, 0.0]);
        assert_eq!(
            (m.alpha_mode, m.alpha_cutoff, m.double_sided, m.unlit),
            (AlphaMode::Mask, 0.3, true, true)
        );
        let sg = m.specular_glossiness.unwrap();
        assert_eq!(
            (
                sg.diffuse_factor[0],
                sg.glossiness_factor,
                sg.specular_factor
            ),
            (0.5, 0.1, [1.0; 3])
        );
        assert_eq!(sg.specular_glossiness_texture.unwrap().texture, 2);
        assert_eq!(asset.materials[1], sinew_scene::Material::default());
    }

    #[test]
    fn repeated_references_share_one_copy() {
        use sinew_scene::ImageSource;
        use std::sync::atomic::{AtomicUsize, Ordering};
        let calls = Arc::new(AtomicUsize::new(0));
        let counter = calls.clone();
        let options = LoadOptions {
            resolver: Some(Arc::new(move |uri: &str| {
                counter.fetch_add(1, Ordering::Relaxed);
                match uri {
                    "big.bin" => Ok(vec![7u8; 1 << 16]),
                    "tex.png" => Ok(b"\x89PNG\r\n\x1a\n".to_vec()),
                    _ => Err("missing".into()),
                }
            })),
            ..LoadOptions::default()
        };
        let n = 2000;
        let d = json!({
            "asset": {"version": "2.0"},
            "buffers": (0..n).map(|i| json!({"uri": "big.bin", "byteLength": 1000 + i})).collect::<Vec<_>>(),
            "bufferViews": [{"buffer": 0, "byteLength": 1000}],
            "images": (0..n).map(|i| if i % 2 == 0 { json!({"bufferView": 0, "mimeType": "image/png"}) } else { json!({"uri": "tex.png"}) }).collect::<Vec<_>>(),
        });
        let asset = GltfAsset::from_slice(&serde_json::to_vec(&d).unwrap(), &options).unwrap();
        assert_eq!(
            calls.load(Ordering::Relaxed),
            2,
            "one read per distinct file"
        );
        let bytes = |i: usize| match &asset.images[i].source {
            ImageSource::Bytes(b) => b.clone(),
            other => panic!("{other:?}"),
        };
        assert!(Arc::ptr_eq(&bytes(0), &bytes(n - 2)) && Arc::ptr_eq(&bytes(1), &bytes(n - 1)));
        assert_eq!(asset.images[1].mime_type.as_deref(), Some("image/png"));
    }
}
