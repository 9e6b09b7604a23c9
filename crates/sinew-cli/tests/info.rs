//! `sinew info` on every model under `../shared/assets`, on the demo, and on files it
//! cannot load.

mod common;

use std::process::{Command, Output};

use serde_json::Value;

use common::{assets_dir, models};

fn sinew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(args)
        .output()
        .expect("run sinew")
}

fn json_of(output: &Output) -> Value {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("stdout is JSON")
}

/// The top-level glTF arrays `sinew info --json` lists one entry per element of.
const COUNTED: [&str; 6] = [
    "nodes",
    "meshes",
    "skins",
    "animations",
    "scenes",
    "cameras",
];

fn check_keys(v: &Value) {
    for key in COUNTED.into_iter().chain(["lights", "warnings"]) {
        assert!(v[key].is_array(), "key {key} in {v}");
    }
    for a in v["animations"].as_array().unwrap() {
        assert!(
            a.get("name").is_some() && a["duration"].is_number() && a["channels"].is_number(),
            "{a}"
        );
    }
}

#[test]
fn info_describes_every_model() {
    let Some(root) = assets_dir() else { return };
    let models = models(&root);
    assert!(!models.is_empty());
    for path in models {
        let p = path.to_str().unwrap();
        let text = sinew(&["info", p]);
        assert!(
            text.status.success(),
            "{p}: {}",
            String::from_utf8_lossy(&text.stderr)
        );
        let text = String::from_utf8(text.stdout).unwrap();
        let v = json_of(&sinew(&["info", p, "--json"]));
        check_keys(&v);
        // Counts agree with the file's own JSON (GLB: the JSON chunk).
        let bytes = std::fs::read(&path).unwrap();
        let doc: Value = if bytes.starts_with(b"glTF") {
            let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
            serde_json::from_slice(&bytes[20..20 + len]).unwrap()
        } else {
            serde_json::from_slice(&bytes).unwrap()
        };
        for key in COUNTED {
            let want = doc[key].as_array().map_or(0, Vec::len);
            assert_eq!(v[key].as_array().unwrap().len(), want, "{p}: {key}");
        }
        // The text names every named node and every skin's joint count.
        for node in doc["nodes"].as_array().into_iter().flatten() {
            if let Some(name) = node["name"].as_str() {
                assert!(
                    text.contains(&format!("\"{name}\"")),
                    "{p}: node {name} missing from\n{text}"
                );
            }
        }
        for skin in doc["skins"].as_array().into_iter().flatten() {
            let joints = skin["joints"].as_array().unwrap().len();
            assert!(text.contains(&format!("{joints} joints")), "{p}");
        }
    }
}

#[test]
fn info_without_a_file_describes_the_demo() {
    let v = json_of(&sinew(&["info", "--json"]));
    check_keys(&v);
    assert!(!v["nodes"].as_array().unwrap().is_empty());
    let text = sinew(&["info"]);
    assert!(text.status.success());
    assert!(String::from_utf8(text.stdout)
        .unwrap()
        .contains("built-in demo"));
}

#[test]
fn unloadable_files_fail_with_one_line() {
    let dir = std::env::temp_dir().join(format!("sinew-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.gltf");
    std::fs::write(
        &bad,
        r#"{"asset":{"version":"2.0"},"nodes":[{"children":[0]}]}"#,
    )
    .unwrap();
    let missing = dir.join("missing.glb");
    for (path, needle) in [(&bad, "nodes[0].children[0]"), (&missing, "missing.glb")] {
        for json in [false, true] {
            let mut args = vec!["info", path.to_str().unwrap()];
            if json {
                args.push("--json");
            }
            let out = sinew(&args);
            assert!(!out.status.success());
            let err = String::from_utf8(out.stderr).unwrap();
            assert_eq!(err.trim_end().lines().count(), 1, "{err}");
            assert!(err.contains(needle), "{err}");
            assert!(out.stdout.is_empty());
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A chain as deep as the loader's default `LoadOptions::max_hierarchy_depth` (1,024) prints in
/// linear size (an indented tree would be quadratic); one node deeper is refused in one line
/// naming the limit.
#[test]
fn info_prints_a_chain_as_deep_as_the_limit_in_linear_size() {
    let chain = |n: usize| {
        let mut nodes: Vec<String> = (0..n - 1)
            .map(|i| format!("{{\"children\":[{}]}}", i + 1))
            .collect();
        nodes.push("{}".into());
        format!(
            "{{\"asset\":{{\"version\":\"2.0\"}},\"nodes\":[{}],\"scenes\":[{{\"nodes\":[0]}}]}}",
            nodes.join(",")
        )
    };
    let n = 1024;
    let path = std::env::temp_dir().join(format!("sinew-cli-chain-{}.gltf", std::process::id()));
    std::fs::write(&path, chain(n)).unwrap();
    let out = sinew(&["info", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("(depth 1024) - nodes[1023]"),
        "deepest node shown with its depth"
    );
    assert!(text.len() < n * 120, "{} bytes", text.len());

    std::fs::write(&path, chain(n + 1)).unwrap();
    let out = sinew(&["info", path.to_str().unwrap()]);
    std::fs::remove_file(&path).unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("nodes[1024]") && err.contains("max_hierarchy_depth"),
        "{err}"
    );
}
