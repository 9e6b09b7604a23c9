//! Shared helpers for the conformance tests in `tests/`: where `../shared` is, and the
//! reference files in `../shared/oracle`.
//!
//! The shared data is found through `SINEW_ASSETS` / `SINEW_ORACLE`, else `../shared/assets`
//! and `../shared/oracle` beside the repository. When `SINEW_REQUIRE_SHARED=1` (as `.ci/run`
//! sets) a missing folder fails the test instead of skipping it, so CI never silently skips.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

fn shared_dir(var: &str, default: &str) -> Option<PathBuf> {
    let path = match std::env::var_os(var) {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join("shared")
            .join(default),
    };
    if path.is_dir() {
        return Some(path);
    }
    if std::env::var("SINEW_REQUIRE_SHARED").as_deref() == Ok("1") {
        panic!(
            "{var} is not set and {} does not exist, but SINEW_REQUIRE_SHARED=1",
            path.display()
        );
    }
    eprintln!("skipping: {} not found (set {var})", path.display());
    None
}

/// `../shared/assets`, or `None` (test skipped) outside CI when it is absent.
pub fn assets_dir() -> Option<PathBuf> {
    shared_dir("SINEW_ASSETS", "assets")
}

/// `../shared/oracle`, or `None` (test skipped) outside CI when it is absent.
pub fn oracle_dir() -> Option<PathBuf> {
    shared_dir("SINEW_ORACLE", "oracle")
}

/// `../shared/hostile` (beside the assets folder), or `None` (test skipped) outside CI when it
/// is absent.
pub fn hostile_dir() -> Option<PathBuf> {
    let assets = assets_dir()?;
    let hostile = assets.parent()?.join("hostile");
    if hostile.is_dir() {
        return Some(hostile);
    }
    if std::env::var("SINEW_REQUIRE_SHARED").as_deref() == Ok("1") {
        panic!(
            "{} does not exist (beside SINEW_ASSETS), but SINEW_REQUIRE_SHARED=1",
            hostile.display()
        );
    }
    eprintln!("skipping: {} not found", hostile.display());
    None
}

/// Every `.gltf` and `.glb` file under `../shared/assets`, sorted, with its path relative to
/// the assets folder (`khronos/Fox/glTF-Binary/Fox.glb`).
pub fn all_models() -> Vec<(String, PathBuf)> {
    let Some(root) = assets_dir() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("read assets dir") {
            let path = entry.expect("dir entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("gltf" | "glb")
            ) {
                let rel = path
                    .strip_prefix(&root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.push((rel, path));
            }
        }
    }
    out.sort();
    assert!(!out.is_empty(), "no models under {}", root.display());
    out
}

/// The oracle file for a model given by its path relative to the assets folder, parsed.
pub fn oracle_for(relative_model_path: &str) -> Option<serde_json::Value> {
    let path = oracle_dir()?.join(format!("{relative_model_path}.json"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("oracle file {}: {e}", path.display()));
    Some(serde_json::from_str(&text).expect("oracle JSON"))
}

/// A JSON array of numbers as `f32` (the oracle writes float32-exact decimals).
pub fn f32_array(value: &serde_json::Value) -> Vec<f32> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number") as f32)
        .collect()
}

/// The oracle's size measure `d`: the diagonal of the box around all reference positions
/// and node origins of the model (`../shared/oracle/README.md`, "Tolerances").
pub fn oracle_diagonal(oracle: &serde_json::Value) -> f32 {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut add = |p: &[f32]| {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    };
    for sample in oracle["samples"].as_array().into_iter().flatten() {
        for key in ["nodes", "extraNodes"] {
            for node in sample[key].as_array().into_iter().flatten() {
                let w = f32_array(&node["world"]);
                add(&w[12..15]);
            }
        }
        for prim in sample["primitives"].as_array().into_iter().flatten() {
            if prim["positions"].is_array() {
                for p in f32_array(&prim["positions"]).chunks_exact(3) {
                    add(p);
                }
            }
        }
    }
    if lo[0] > hi[0] {
        return 0.0;
    }
    ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt()
}

/// Poses `world` as one oracle sample says (README "Sampling"): the sample's animation alone,
/// from the rest pose, at its time (or the rest pose when `anim` is null), through the
/// player entity `player`, then propagates transforms. Returns the sample's `(anim, time)`.
pub fn pose_oracle_sample(
    world: &mut hecs::World,
    player: hecs::Entity,
    propagation: &mut sinew::transform::TransformPropagation,
    sample: &serde_json::Value,
    label: &str,
) -> (Option<usize>, f32) {
    use sinew::animation::{animate, AnimationPlayer};
    let anim = sample["anim"].as_u64().map(|a| a as usize);
    let time = sample["time"].as_f64().expect("time") as f32;
    {
        let mut p = world.get::<&mut AnimationPlayer>(player).unwrap();
        match anim {
            None => p.stop(),
            Some(a) => p.play(a).unwrap().seek(time),
        }
    }
    animate(world, 0.0);
    propagation
        .run(world)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    (anim, time)
}

/// Whether `asset` has anything the vertex oracles check: a skin or morph targets.
pub fn is_deformed(asset: &sinew::gltf::GltfAsset) -> bool {
    !asset.skins.is_empty() || asset.meshes.iter().any(|m| m.morph_target_count() > 0)
}

/// One instance of `asset` in a new world, and an entity holding an `AnimationPlayer` bound
/// to it (what [`pose_oracle_sample`] drives).
pub fn spawn_with_player(
    asset: &sinew::gltf::GltfAsset,
    label: &str,
) -> (
    sinew::hecs::World,
    sinew::scene::SceneInstance,
    sinew::hecs::Entity,
) {
    let mut world = sinew::hecs::World::new();
    let instance = asset
        .spawn(&mut world)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let player = sinew::animation::AnimationPlayer::new(&instance)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let player = world.spawn((player,));
    (world, instance, player)
}

/// Mismatches between sinew's vertices and the oracle's `primitives` entries, over a run.
#[derive(Default)]
pub struct VertexCheck {
    /// Position tolerance for the model being checked, `1e-4 × max(0.1, d)` (README
    /// "Tolerances"); set it per model.
    pub pos_tol: f32,
    /// Vertices compared so far.
    pub vertices: usize,
    /// Mismatches found so far.
    pub mismatches: usize,
    /// Messages of the first mismatches (at most 20, so a broken build prints a readable list).
    pub failures: Vec<String>,
}

impl VertexCheck {
    /// Sets [`pos_tol`](Self::pos_tol) for the model of `oracle`: `1e-4 × max(0.1, d)`, `d`
    /// its bounding-box diagonal (README "Tolerances").
    pub fn set_oracle(&mut self, oracle: &serde_json::Value) {
        self.pos_tol = 1e-4 * oracle_diagonal(oracle).max(0.1);
    }

    fn fail(&mut self, message: String) {
        self.mismatches += 1;
        if self.failures.len() < 20 {
            self.failures.push(message);
        }
    }

    /// Compares one `primitives[]` entry `prim` of an oracle sample with sinew's output for
    /// it: the mesh node's [`SkinnedMesh`](sinew::skinning::SkinnedMesh) when it has one,
    /// else the asset's primitive. World-space positions (`global(node)` × output) within
    /// [`pos_tol`](Self::pos_tol), normals within 1e-3, honouring `vertexStride`. Skinned
    /// normals go through the blended joint matrix's 3×3, so only the mesh node's 3×3 is left
    /// to apply; unskinned normals through the inverse-transpose of the world 3×3 (README
    /// "Normals").
    pub fn compare_primitive(
        &mut self,
        world: &hecs::World,
        asset: &sinew::gltf::GltfAsset,
        instance: &sinew::scene::SceneInstance,
        prim: &serde_json::Value,
        global: impl Fn(usize) -> glam::Mat4,
        label: &str,
    ) {
        use glam::{Mat3, Vec3};
        let node = prim["node"].as_u64().unwrap() as usize;
        let mesh = prim["mesh"].as_u64().unwrap() as usize;
        let pi = prim["primitive"].as_u64().unwrap() as usize;
        let skinned = prim["skinned"].as_bool().unwrap();
        let stride = prim["vertexStride"].as_u64().unwrap_or(1) as usize;
        let g = global(node);
        let entity = instance.entity(node).unwrap();
        let base = &asset.meshes[mesh].primitives[pi];
        let out = world.get::<&sinew::skinning::SkinnedMesh>(entity).ok();
        let (positions, normals) = match &out {
            Some(o) => (
                &o.primitives[pi].positions,
                o.primitives[pi].normals.as_ref(),
            ),
            None => (&base.positions, base.normals.as_ref()),
        };
        let g3 = Mat3::from_mat4(g);
        let normal_matrix = if skinned {
            g3
        } else {
            g3.inverse().transpose()
        };
        let expect_p = f32_array(&prim["positions"]);
        let expect_n = prim["normals"]
            .as_array()
            .map(|_| f32_array(&prim["normals"]));
        let what = format!("{label} mesh {mesh} prim {pi}");
        for (i, ep) in expect_p.chunks_exact(3).enumerate() {
            let v = i * stride;
            self.vertices += 1;
            let p = g.transform_point3(Vec3::from(positions[v]));
            let err = (p - Vec3::from_slice(ep)).abs().max_element();
            if err > self.pos_tol {
                let tol = self.pos_tol;
                self.fail(format!(
                    "{what} vertex {v}: position {p} vs {ep:?} (tol {tol})"
                ));
            }
            if let (Some(en), Some(n)) = (&expect_n, normals) {
                let n = (normal_matrix * Vec3::from(n[v])).normalize_or_zero();
                let e = Vec3::from_slice(&en[3 * i..3 * i + 3]);
                if (n - e).abs().max_element() > 1e-3 {
                    self.fail(format!("{what} vertex {v}: normal {n} vs {e}"));
                }
            }
        }
    }

    /// Panics with the first mismatches unless there were none.
    pub fn assert_none(&self) {
        assert!(
            self.mismatches == 0,
            "{} mismatches, first:\n{}",
            self.mismatches,
            self.failures.join("\n")
        );
    }
}
