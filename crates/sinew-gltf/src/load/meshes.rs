//! Meshes: primitives, their attributes, indices and morph targets (glTF 2.0 §3.7.2).

use sinew_scene::{Mesh, MorphTarget, Primitive, PrimitiveMode};

use crate::accessor::{chunked, ComponentType as Ct, Decoder};
use crate::error::{Error, Result};
use crate::json::{self, Obj};

use super::accessor_types::{
    float_or_small_int_ok, indices_ok, joints_ok, signed_normalized_ok, unsigned_normalized_ok,
};
use super::{each, Ctx};

/// The attribute sets of one primitive: `TEXCOORD_n`, `COLOR_n`, `JOINTS_n`, `WEIGHTS_n`,
/// each as `(n, accessor, element path)`.
type AttributeSets = [Vec<(u64, usize, String)>; 4];

/// A numbered attribute semantic (glTF 2.0 §3.7.2.1, "Meshes"): its name before the set
/// index, the accessor types and component types it allows, and how the error says the
/// latter. Listed in the order of [`AttributeSets`].
struct NumberedSet {
    prefix: &'static str,
    types: &'static [&'static str],
    component_ok: fn(Ct, bool) -> bool,
    expected: &'static str,
}

const NUMBERED_SETS: [NumberedSet; 4] = [
    NumberedSet {
        prefix: "TEXCOORD_",
        types: &["VEC2"],
        component_ok: float_or_small_int_ok,
        expected: "FLOAT or 8/16-bit integers",
    },
    NumberedSet {
        prefix: "COLOR_",
        types: &["VEC3", "VEC4"],
        component_ok: unsigned_normalized_ok,
        expected: "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT",
    },
    NumberedSet {
        prefix: "JOINTS_",
        types: &["VEC4"],
        component_ok: joints_ok,
        expected: "UNSIGNED_BYTE/UNSIGNED_SHORT",
    },
    NumberedSet {
        prefix: "WEIGHTS_",
        types: &["VEC4"],
        component_ok: unsigned_normalized_ok,
        expected: "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT",
    },
];

pub(super) fn parse_meshes(cx: &mut Ctx, dec: &Decoder, materials: usize) -> Result<Vec<Mesh>> {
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
            let prim = parse_primitive(cx, dec, materials, po, &pp)?;
            let targets = prim.targets.len();
            match target_count {
                None => target_count = Some(targets),
                Some(n) if n != targets => {
                    return Err(Error::invalid(
                        format!("{pp}.targets"),
                        format!("has {targets} morph targets, primitive 0 has {n}"),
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

/// The primitive `po` at `pp` (glTF 2.0 §3.7.2.1): mode, material, attributes, indices and
/// morph targets, decoded.
fn parse_primitive(
    cx: &mut Ctx,
    dec: &Decoder,
    materials: usize,
    po: &Obj,
    pp: &str,
) -> Result<Primitive> {
    let mode_raw = json::opt_u64(po, "mode", pp)?.unwrap_or(4);
    let mode = PrimitiveMode::from_gltf_u32(mode_raw.min(u32::MAX as u64) as u32)
        .ok_or_else(|| Error::invalid(format!("{pp}.mode"), format!("{mode_raw} is not 0..=6")))?;
    let material = json::opt_index(po, "material", pp, materials, "materials")?;
    let ap = format!("{pp}.attributes");
    let attrs = json::opt_obj(po, "attributes", pp)?
        .ok_or_else(|| Error::invalid(&ap, "required property is missing"))?;
    let mut prim = Primitive {
        mode,
        material,
        ..Primitive::default()
    };
    let (vertices, mut sets) = read_attributes(cx, dec, attrs, &ap, &mut prim)?;
    decode_sets(cx, dec, &mut sets, &ap, &mut prim)?;
    prim.vertex_count = vertices;
    if prim.positions.is_empty() {
        cx.warnings.push(format!(
            "{ap}: no POSITION; the primitive will not be drawn"
        ));
    }
    prim.indices = read_indices(dec, po, pp, vertices)?;
    prim.targets = read_morph_targets(dec, po, pp, vertices)?;
    Ok(prim)
}

/// Checks every attribute's accessor against its semantic and that all have one count (the
/// vertex count, returned); decodes POSITION, NORMAL and TANGENT into `prim` and returns the
/// numbered sets to decode in order.
fn read_attributes(
    cx: &mut Ctx,
    dec: &Decoder,
    attrs: &Obj,
    ap: &str,
    prim: &mut Primitive,
) -> Result<(usize, AttributeSets)> {
    let accessors = dec.accessors.len();
    let mut vertex_count: Option<(usize, String)> = None;
    let mut sets: AttributeSets = Default::default();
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
                let numbered = NUMBERED_SETS
                    .iter()
                    .enumerate()
                    .find_map(|(i, s)| Some((i, s, set(s.prefix)?)));
                if let Some((i, s, n)) = numbered {
                    dec.expect(a, || site.clone(), s.types, s.component_ok, s.expected)?;
                    sets[i].push((n, a, site));
                } else if !name.starts_with('_') {
                    cx.warnings
                        .push(format!("{site}: unknown attribute semantic, ignored"));
                }
            }
        }
    }
    Ok((vertex_count.map_or(0, |v| v.0), sets))
}

/// Sorts the numbered sets (warning where `n` is not contiguous from 0) and decodes them into
/// `prim`: texture coordinates, colours (RGB widened to RGBA), joints and weights.
fn decode_sets(
    cx: &mut Ctx,
    dec: &Decoder,
    sets: &mut AttributeSets,
    ap: &str,
    prim: &mut Primitive,
) -> Result<()> {
    for list in sets.iter_mut() {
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
    Ok(())
}

/// The primitive's `indices`, each checked against the vertex count.
fn read_indices(dec: &Decoder, po: &Obj, pp: &str, vertices: usize) -> Result<Option<Vec<u32>>> {
    let accessors = dec.accessors.len();
    let Some(ia) = json::opt_index(po, "indices", pp, accessors, "accessors")? else {
        return Ok(None);
    };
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
            format!("index {bad} at position {k} is out of range ({vertices} vertices)"),
        ));
    }
    Ok(Some(idx))
}

/// The primitive's morph `targets` (glTF 2.0 §3.7.2.2), each attribute's count checked
/// against the vertex count.
fn read_morph_targets(
    dec: &Decoder,
    po: &Obj,
    pp: &str,
    vertices: usize,
) -> Result<Vec<MorphTarget>> {
    let accessors = dec.accessors.len();
    let targets = json::array(po, "targets", pp)?;
    let mut out = Vec::new();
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
        out.push(target);
    }
    Ok(out)
}
