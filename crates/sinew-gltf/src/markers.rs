//! Animation markers from `animations[i].extras.markers`.
//!
//! glTF 2.0 has no markers (named moments of a clip, such as footsteps); `extras` is the
//! place the specification gives applications for their own data (§3.12 "Extras"). sinew
//! reads this convention:
//!
//! ```json
//! "animations": [{ "name": "Run", "channels": [...], "samplers": [...],
//!   "extras": { "markers": [ {"time": 0.25, "name": "step_left"},
//!                            {"time": 0.6,  "name": "step_right"} ] } }]
//! ```
//!
//! `time` is in seconds from the start of the clip (a finite number), `name` a string. Since
//! `extras` belong to the application, a malformed entry does not fail the load: it is
//! skipped with a warning naming it.

use std::sync::Arc;

use sinew_scene::Marker;

use crate::error::{Error, Result};
use crate::json::Obj;
use crate::GltfAsset;

impl GltfAsset {
    /// Adds a marker at `time` seconds named `name` to the clip named `clip` (see
    /// [`sinew_scene::AnimationClip::add_marker`]). Instances spawned afterwards, and players
    /// made for them, see it; the other clips stay shared. Errors when no clip has that name.
    ///
    /// ```
    /// let mut asset = sinew_gltf::GltfAsset::demo();
    /// asset.add_marker("Walk", 0.3, "step_left")?;
    /// assert_eq!(asset.animations[0].markers[0].name, "step_left");
    /// assert!(asset.add_marker("Fly", 0.0, "x").is_err());
    /// # Ok::<(), sinew_gltf::Error>(())
    /// ```
    pub fn add_marker(&mut self, clip: &str, time: f32, name: impl Into<String>) -> Result<()> {
        let index = self
            .animations
            .iter()
            .position(|c| c.name.as_deref() == Some(clip))
            .ok_or_else(|| {
                let names: Vec<String> = self
                    .animations
                    .iter()
                    .enumerate()
                    .map(|(i, c)| match &c.name {
                        Some(n) => format!("{n:?}"),
                        None => format!("animations[{i}]"),
                    })
                    .collect();
                Error::invalid(
                    "animations",
                    format!(
                        "no animation named {clip:?} (the asset has: {})",
                        names.join(", ")
                    ),
                )
            })?;
        let mut clips: Vec<_> = self.animations.to_vec();
        Arc::make_mut(&mut clips[index]).add_marker(time, name);
        self.animations = clips.into();
        Ok(())
    }
}

/// The markers of the animation object `animation` (at `path`, e.g. `animations[2]`),
/// sorted by time; warnings for entries that are skipped.
pub(crate) fn read(animation: &Obj, path: &str, warnings: &mut Vec<String>) -> Vec<Marker> {
    let mut clip = sinew_scene::AnimationClip::default();
    let Some(extras) = animation.get("extras").and_then(|e| e.as_object()) else {
        return Vec::new();
    };
    let Some(list) = extras.get("markers") else {
        return Vec::new();
    };
    let Some(list) = list.as_array() else {
        warnings.push(format!(
            "{path}.extras.markers: not an array; markers ignored"
        ));
        return Vec::new();
    };
    for (i, entry) in list.iter().enumerate() {
        let at = format!("{path}.extras.markers[{i}]");
        let time = entry.get("time").and_then(|t| t.as_f64()).map(|t| t as f32);
        let name = entry.get("name").and_then(|n| n.as_str());
        match (time, name) {
            (Some(time), Some(name)) if time.is_finite() => clip.add_marker(time, name),
            _ => warnings.push(format!(
                "{at}: expected {{\"time\": seconds, \"name\": string}}; skipped"
            )),
        }
    }
    clip.markers
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn reads_sorts_and_skips_bad_entries() {
        let animation = json!({"extras": {"markers": [
            {"time": 0.5, "name": "b"},
            {"time": 0.25, "name": "a"},
            {"time": "soon", "name": "bad"},
            {"name": "no time"},
            {"time": 1e39, "name": "too large for f32"},
        ]}});
        let mut warnings = Vec::new();
        let markers = read(
            animation.as_object().unwrap(),
            "animations[0]",
            &mut warnings,
        );
        let got: Vec<(f32, &str)> = markers.iter().map(|m| (m.time, m.name.as_str())).collect();
        assert_eq!(got, [(0.25, "a"), (0.5, "b")]);
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[0].starts_with("animations[0].extras.markers[2]"));
        let none = json!({"extras": {"markers": 3}});
        assert!(read(none.as_object().unwrap(), "animations[1]", &mut warnings).is_empty());
        assert_eq!(warnings.len(), 4);
        assert!(read(json!({}).as_object().unwrap(), "a", &mut warnings).is_empty());
    }
}
