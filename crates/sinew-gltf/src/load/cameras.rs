//! Cameras (glTF 2.0 §3.10) and `KHR_lights_punctual` lights.

use sinew_scene::{Camera, Light, LightKind, Projection};

use crate::error::{Error, Result};
use crate::json::{self, Obj};

use super::each;

pub(super) fn parse_cameras(root: &Obj) -> Result<Vec<Camera>> {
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

pub(super) fn parse_lights(root: &Obj) -> Result<Vec<Light>> {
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
