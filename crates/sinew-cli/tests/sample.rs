//! `sinew sample` against `../shared/oracle`: for every model under `../shared/assets`, every
//! oracle sample (each animation at the oracle's times, and the rest pose) reproduced by the
//! command: node world matrices within 1e-4 × max(1, d), vertex positions within
//! 1e-4 × max(0.1, d), normals within 1e-3, skin weight sums within 1e-6.

mod common;

use std::process::Command;

use serde_json::Value;

use common::{models, shared};

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// The oracle's size `d`: diagonal of the box around reference positions and node origins.
fn diagonal(oracle: &Value) -> f32 {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    let mut add = |p: &[f32]| {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    };
    for s in oracle["samples"].as_array().unwrap() {
        for key in ["nodes", "extraNodes"] {
            for n in s[key].as_array().into_iter().flatten() {
                add(&f32s(&n["world"])[12..15]);
            }
        }
        for p in s["primitives"].as_array().into_iter().flatten() {
            if p["positions"].is_array() {
                f32s(&p["positions"]).chunks_exact(3).for_each(&mut add);
            }
        }
    }
    if lo[0] > hi[0] {
        return 0.0;
    }
    (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt()
}

/// The tolerances for one model, from the oracle's size `d`.
#[derive(Clone, Copy)]
struct Tolerance {
    /// Node world matrices: 1e-4 × max(1, d).
    world: f32,
    /// Vertex positions: 1e-4 × max(0.1, d).
    position: f32,
}

#[test]
fn sample_matches_the_oracle_for_every_model() {
    let (Some(assets), Some(oracle_dir)) = (
        shared("SINEW_ASSETS", "assets"),
        shared("SINEW_ORACLE", "oracle"),
    ) else {
        return;
    };
    let all = models(&assets);
    assert!(!all.is_empty());
    for path in &all {
        let rel = path
            .strip_prefix(&assets)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let oracle: Value = serde_json::from_str(
            &std::fs::read_to_string(oracle_dir.join(format!("{rel}.json"))).unwrap(),
        )
        .unwrap();
        let d = diagonal(&oracle);
        let tolerance = Tolerance {
            world: 1e-4 * d.max(1.0),
            position: 1e-4 * d.max(0.1),
        };
        let samples = oracle["samples"].as_array().unwrap();
        // One run per animation (and one for the rest pose), at the oracle's times.
        let mut anims: Vec<Option<u64>> = samples.iter().map(|s| s["anim"].as_u64()).collect();
        anims.dedup();
        for anim in anims {
            let wanted: Vec<&Value> = samples
                .iter()
                .filter(|s| s["anim"].as_u64() == anim)
                .collect();
            let got = run_sample(path, &rel, anim, &wanted);
            assert_eq!(
                got["animations"].as_array().unwrap().len(),
                oracle["animations"].as_array().unwrap().len()
            );
            let got_samples = got["samples"].as_array().unwrap();
            assert_eq!(got_samples.len(), wanted.len(), "{rel} anim {anim:?}");
            for (g, w) in got_samples.iter().zip(&wanted) {
                assert_eq!(g["anim"], w["anim"]);
                assert_eq!(
                    g["time"].as_f64().unwrap() as f32,
                    w["time"].as_f64().unwrap() as f32
                );
                check_primitives(&rel, anim, g, w, tolerance);
                check_nodes(&rel, anim, g, w, tolerance);
            }
        }
    }
}

/// `sinew sample --vertices` of `path` for animation `anim` at the times of the oracle's
/// samples `wanted` (the rest pose for `None`), parsed.
fn run_sample(path: &std::path::Path, rel: &str, anim: Option<u64>, wanted: &[&Value]) -> Value {
    let times: Vec<String> = wanted.iter().map(|s| s["time"].to_string()).collect();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sinew"));
    cmd.arg("sample").arg("--vertices").arg(path);
    match anim {
        Some(a) => cmd.args(["--anim", &a.to_string(), "--times", &times.join(",")]),
        None => cmd.args(["--anim", "rest"]),
    };
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{rel}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The primitives of sample `g` against the oracle's sample `w`: the same primitives, their
/// positions, normals and skin weight sums within the tolerances.
fn check_primitives(rel: &str, anim: Option<u64>, g: &Value, w: &Value, tolerance: Tolerance) {
    let (gp, wp) = (
        g["primitives"].as_array().unwrap(),
        w["primitives"].as_array().unwrap(),
    );
    assert_eq!(gp.len(), wp.len(), "{rel}: primitives");
    for (a, b) in gp.iter().zip(wp) {
        for key in [
            "mesh",
            "primitive",
            "node",
            "skinned",
            "mode",
            "vertexCount",
        ] {
            assert_eq!(a[key], b[key], "{rel}: primitive {key}");
        }
        let stride = b["vertexStride"].as_u64().unwrap_or(1) as usize;
        let got = f32s(&a["positions"]);
        for (i, e) in f32s(&b["positions"]).chunks_exact(3).enumerate() {
            for k in 0..3 {
                let x = got[3 * i * stride + k];
                assert!(
                    (x - e[k]).abs() <= tolerance.position,
                    "{rel} anim {anim:?} t={}: vertex {i}: {x} vs {}",
                    w["time"],
                    e[k]
                );
            }
        }
        assert_eq!(
            a["normals"].is_null(),
            b["normals"].is_null(),
            "{rel}: normals"
        );
        if b["normals"].is_array() {
            let got = f32s(&a["normals"]);
            for (i, e) in f32s(&b["normals"]).chunks_exact(3).enumerate() {
                for k in 0..3 {
                    assert!(
                        (got[3 * i * stride + k] - e[k]).abs() <= 1e-3,
                        "{rel}: normal {i}"
                    );
                }
            }
        }
        if b["weightSum"].is_array() {
            for (x, y) in f32s(&a["weightSum"]).iter().zip(f32s(&b["weightSum"])) {
                assert!((x - y).abs() <= 1e-6, "{rel}: weightSum {x} vs {y}");
            }
        }
    }
}

/// The nodes (in and outside the scene) of sample `g` against the oracle's sample `w`: the
/// same nodes, their world matrices within the tolerance.
fn check_nodes(rel: &str, anim: Option<u64>, g: &Value, w: &Value, tolerance: Tolerance) {
    for key in ["nodes", "extraNodes"] {
        let (gn, wn) = (g[key].as_array(), w[key].as_array());
        assert_eq!(gn.map(Vec::len), wn.map(Vec::len), "{rel}: {key}");
        for (a, b) in gn.into_iter().flatten().zip(wn.into_iter().flatten()) {
            assert_eq!(a["index"], b["index"], "{rel}");
            assert_eq!(a["name"], b["name"], "{rel}");
            for (x, y) in f32s(&a["world"]).iter().zip(f32s(&b["world"])) {
                assert!(
                    (x - y).abs() <= tolerance.world,
                    "{rel} anim {anim:?} t={}: {x} vs {y}",
                    w["time"]
                );
            }
        }
    }
}
