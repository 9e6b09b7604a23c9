//! Every fuzz target's inputs, replayed once without mutation, so that `cargo test` on stable
//! keeps what the fuzzers found fixed: the minimized inputs committed under
//! `fuzz/regressions/<target>/`, and the files of `../shared/hostile` and `../shared/assets`
//! (read in place). The target bodies are `fuzz/src/lib.rs`, the same file the cargo-fuzz
//! binaries call (see docs/RELIABILITY.md).

mod common;

#[allow(dead_code)]
#[path = "../fuzz/src/lib.rs"]
mod fuzz;

use std::path::{Path, PathBuf};

/// The committed inputs of one target, sorted by name.
fn regressions(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

fn replay(target: &str, body: fn(&[u8])) -> usize {
    let files = regressions(target);
    assert!(!files.is_empty(), "no committed inputs for {target}");
    for path in &files {
        let bytes = std::fs::read(path).unwrap();
        eprintln!("{target}: {}", path.display());
        body(&bytes);
    }
    files.len()
}

#[test]
fn load_regressions_replay() {
    replay("load", fuzz::load);
}

#[test]
fn pipeline_regressions_replay() {
    replay("pipeline", fuzz::pipeline);
}

#[test]
fn structured_regressions_replay() {
    replay("structured", fuzz::structured);
}

/// Every file of `../shared/hostile` through the `load` and `pipeline` targets (and, as raw
/// bytes, the `structured` one).
#[test]
fn shared_hostile_files_replay() {
    let Some(dir) = common::hostile_dir() else {
        return;
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("gltf" | "glb")))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no files in {}", dir.display());
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        eprintln!("hostile: {}", path.display());
        fuzz::load(&bytes);
        fuzz::pipeline(&bytes);
        fuzz::structured(&bytes);
    }
}

/// Every model of `../shared/assets` through the targets, and, loaded from its folder (so
/// that its `.bin` and image files are found), through the whole pipeline of [`fuzz::exercise`]:
/// two instances played alike stay identical, and faults written into one leave the other
/// unchanged.
#[test]
fn shared_assets_replay() {
    for (name, path) in common::all_models() {
        eprintln!("asset: {name}");
        let bytes = std::fs::read(&path).unwrap();
        fuzz::load(&bytes);
        fuzz::structured(&bytes);
        let asset =
            sinew::gltf::GltfAsset::from_path(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        fuzz::exercise(&asset);
    }
    fuzz::exercise(&sinew::gltf::GltfAsset::demo());
}
