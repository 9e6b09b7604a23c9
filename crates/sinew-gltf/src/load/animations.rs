//! Animations: samplers and channels decoded into clips (glTF 2.0 §3.11).

use std::collections::{HashMap, HashSet};

use sinew_scene::{AnimationClip, Channel, Interpolation, Mesh, TargetPath};

use crate::accessor::Decoder;
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::NodeDesc;

use super::accessor_types::{float, signed_normalized_ok_any};
use super::{each, Ctx};

/// One `animation.sampler`: its input and output accessors, interpolation and element path.
struct AnimationSampler {
    input: usize,
    output: usize,
    interpolation: Interpolation,
    path: String,
}

/// What a channel animates, once its target and its sampler's accessors are checked.
struct ChannelTarget<'a> {
    node: usize,
    path: TargetPath,
    /// `target.path` as written, for the warnings.
    path_name: &'a str,
    sampler: &'a AnimationSampler,
    /// Components per element: 3 (translation, scale), 4 (rotation) or the morph targets.
    components: usize,
    /// Elements per keyframe: 3 for CUBICSPLINE (in-tangent, value, out-tangent), else 1.
    per_key: usize,
}

pub(super) fn parse_animations(
    cx: &mut Ctx,
    dec: &Decoder,
    nodes: &mut [NodeDesc],
    meshes: &[Mesh],
) -> Result<Vec<AnimationClip>> {
    let mut clips = Vec::new();
    let mut trs_animated = vec![false; nodes.len()];
    for item in each(cx.root, "animations")? {
        let (_, path, o) = item?;
        let samplers = parse_animation_samplers(o, &path, dec.accessors.len())?;
        let mut clip = AnimationClip {
            name: json::name(o, &path)?,
            markers: crate::markers::read(o, &path, &mut cx.warnings),
            ..AnimationClip::default()
        };
        // Input accessor → index into clip.times (shared inputs decoded once).
        let mut times_of: HashMap<usize, usize> = HashMap::new();
        let mut seen = HashSet::new();
        for (ci, cv) in json::array(o, "channels", &path)?.iter().enumerate() {
            let cp = format!("{path}.channels[{ci}]");
            let co = json::as_obj(cv, &cp)?;
            let Some(target) = parse_channel_target(cx, dec, nodes, meshes, &samplers, co, &cp)?
            else {
                continue;
            };
            let (node, sampler) = (target.node, target.sampler);
            if !seen.insert((node, target.path)) {
                cx.warnings.push(format!(
                    "{cp}: a second channel for nodes[{node}].{}; skipped",
                    target.path_name
                ));
                continue;
            }
            let times = match times_of.get(&sampler.input) {
                Some(&t) => t,
                None => {
                    let t = decode_times(dec, sampler)?;
                    clip.duration = clip.duration.max(*t.last().unwrap_or(&0.0));
                    clip.times.push(t);
                    times_of.insert(sampler.input, clip.times.len() - 1);
                    clip.times.len() - 1
                }
            };
            let values = decode_values(dec, &target)?;
            if target.path != TargetPath::Weights {
                trs_animated[node] = true;
            }
            clip.channels.push(Channel {
                target_node: node,
                path: target.path,
                interpolation: sampler.interpolation,
                times,
                values,
                components: target.components,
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

/// The `samplers` of the animation `o` at `path`.
fn parse_animation_samplers(
    o: &Obj,
    path: &str,
    accessors: usize,
) -> Result<Vec<AnimationSampler>> {
    let sampler_list = json::array(o, "samplers", path)?;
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
        samplers.push(AnimationSampler {
            input,
            output,
            interpolation,
            path: sp,
        });
    }
    Ok(samplers)
}

/// The target of the channel `co` at `cp`, its sampler's accessors checked against it; `None`
/// (with a warning) for a channel sinew skips.
fn parse_channel_target<'a>(
    cx: &mut Ctx,
    dec: &Decoder,
    nodes: &[NodeDesc],
    meshes: &[Mesh],
    samplers: &'a [AnimationSampler],
    co: &'a Obj,
    cp: &str,
) -> Result<Option<ChannelTarget<'a>>> {
    let s = json::req_index(co, "sampler", cp, samplers.len(), "samplers")?;
    let tp = format!("{cp}.target");
    let target = json::opt_obj(co, "target", cp)?
        .ok_or_else(|| Error::invalid(&tp, "required property is missing"))?;
    let path_name = json::opt_str(target, "path", &tp)?
        .ok_or_else(|| Error::invalid(format!("{tp}.path"), "required property is missing"))?;
    let path = match path_name {
        "translation" => TargetPath::Translation,
        "rotation" => TargetPath::Rotation,
        "scale" => TargetPath::Scale,
        "weights" => TargetPath::Weights,
        "pointer" => {
            cx.warnings.push(format!(
                "{tp}: path \"pointer\" (KHR_animation_pointer) is not supported; channel skipped"
            ));
            return Ok(None);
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
        return Ok(None);
    };
    let sampler = &samplers[s];
    let sp = &sampler.path;
    dec.expect(
        sampler.input,
        || format!("{sp}.input"),
        &["SCALAR"],
        float,
        "FLOAT",
    )?;
    let Some(components) = output_components(cx, dec, sampler, path, nodes, meshes, node, &tp)?
    else {
        return Ok(None);
    };
    let per_key = if sampler.interpolation == Interpolation::CubicSpline {
        3
    } else {
        1
    };
    let keys = dec.get(sampler.input).count;
    let expected = keys.checked_mul(per_key * components);
    let output = dec.get(sampler.output);
    let out_count = output.count * output.element.components;
    if expected != Some(out_count) {
        return Err(Error::invalid(
            format!("{sp}.output"),
            format!(
                "has {out_count} values, but {keys} keyframes of {} need {}",
                sampler.interpolation.as_gltf_str(),
                // In u128: a count near 2^61 (no bufferView) overflows usize here.
                keys as u128 * per_key as u128 * components as u128
            ),
        ));
    }
    Ok(Some(ChannelTarget {
        node,
        path,
        path_name,
        sampler,
        components,
        per_key,
    }))
}

/// Checks the type of `sampler`'s output accessor for `path` and returns the components per
/// element; `None` (with a warning) for a weights channel whose node has no morph targets.
#[allow(clippy::too_many_arguments)]
fn output_components(
    cx: &mut Ctx,
    dec: &Decoder,
    sampler: &AnimationSampler,
    path: TargetPath,
    nodes: &[NodeDesc],
    meshes: &[Mesh],
    node: usize,
    tp: &str,
) -> Result<Option<usize>> {
    let (output, sp) = (sampler.output, &sampler.path);
    Ok(Some(match path {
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
                    cx.warnings.push(format!(
                        "{tp}: weights target nodes[{node}] has no morph targets; channel skipped"
                    ));
                    return Ok(None);
                }
            }
        }
    }))
}

/// The keyframe times of `sampler`'s input: §3.11 says they are strictly increasing, and
/// NaN or ∞ would break sampling.
fn decode_times(dec: &Decoder, sampler: &AnimationSampler) -> Result<Vec<f32>> {
    let t = dec.f32s(sampler.input)?;
    let sp = &sampler.path;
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
    Ok(t)
}

/// The output values of `target`'s sampler, finite, rotation keyframes normalized.
fn decode_values(dec: &Decoder, target: &ChannelTarget) -> Result<Vec<f32>> {
    let mut values = dec.f32s(target.sampler.output)?;
    if let Some(k) = values.iter().position(|x| !x.is_finite()) {
        return Err(Error::invalid(
            format!("{}.output", target.sampler.path),
            format!("value {k} is not finite"),
        ));
    }
    if target.path == TargetPath::Rotation {
        // Normalize keyframe quaternions, not CUBICSPLINE tangents (elements 0 and 2).
        for (e, q) in values.chunks_exact_mut(4).enumerate() {
            if target.per_key == 3 && e % 3 != 1 {
                continue;
            }
            let n = sinew_scene::normalize_rotation_key([q[0], q[1], q[2], q[3]]);
            q.copy_from_slice(&n);
        }
    }
    Ok(values)
}
