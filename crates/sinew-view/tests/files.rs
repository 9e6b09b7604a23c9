//! Every file a user could drop on the window, through the code the drop handler runs
//! (`scene::load`, then `Scene::new` and a few frames of the library's stages on a crowd):
//! the hostile files of `../shared/hostile` give an error or play, and never panic; every
//! sample model of `../shared/assets` plays.
//!
//! The folders come from `SINEW_ASSETS` (the hostile one beside it), else `../shared`; without
//! them the test skips, unless `SINEW_REQUIRE_SHARED=1` (CI), where it fails.

use std::path::{Path, PathBuf};

use sinew_view::scene::{load, Scene};

fn shared(name: &str) -> Option<PathBuf> {
    let assets = match std::env::var_os("SINEW_ASSETS") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets"),
    };
    let dir = match name {
        "assets" => assets,
        other => assets.parent()?.join(other),
    };
    if dir.is_dir() {
        return Some(dir);
    }
    assert_ne!(
        std::env::var("SINEW_REQUIRE_SHARED").as_deref(),
        Ok("1"),
        "{} missing but SINEW_REQUIRE_SHARED=1",
        dir.display()
    );
    eprintln!("skipping: {} not found (set SINEW_ASSETS)", dir.display());
    None
}

fn models(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("gltf" | "glb")
            ) {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// Loads `path` as a drop does and plays a few frames of a crowd of 4; `Err` is the error the
/// panel would show.
fn drop_and_play(path: &Path) -> Result<(), String> {
    let (label, asset) = load(Some(path))?;
    let mut scene = Scene::new(label, asset, 4)?;
    for clip in 0..scene.asset.animations.len().min(3) {
        scene.play(clip)?;
        for _ in 0..3 {
            scene.update(1.0 / 30.0)?;
        }
    }
    scene.update(1.0 / 30.0)?;
    let _ = scene.bounds();
    // A file with cameras on its scene's nodes offers them, with their world matrices.
    let used = scene.asset.nodes.iter().any(|n| n.camera.is_some());
    if used && !scene.cameras.is_empty() {
        for c in 0..scene.cameras.len() {
            let (world, _) = scene.camera(c).ok_or("a listed camera has no matrix")?;
            if !world.is_finite() {
                return Err(format!("cameras: {world} is not finite"));
            }
        }
    }
    Ok(())
}

#[test]
fn hostile_files_give_errors_naming_the_file() {
    let Some(dir) = shared("hostile") else {
        return;
    };
    let files = models(&dir);
    assert!(!files.is_empty(), "no files in {}", dir.display());
    let mut refused = 0;
    for path in &files {
        if let Err(e) = drop_and_play(path) {
            let name = path.file_name().unwrap().to_string_lossy();
            assert!(
                e.contains(&*name),
                "{}: the error names the file: {e}",
                path.display()
            );
            refused += 1;
        }
    }
    assert!(
        refused > files.len() / 2,
        "only {refused} of {} refused",
        files.len()
    );
}

#[test]
fn every_sample_model_plays() {
    let Some(dir) = shared("assets") else {
        return;
    };
    for path in models(&dir) {
        drop_and_play(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    // Khronos' Cameras sample puts two cameras on its scene's nodes: both can be picked.
    let cameras = dir.join("khronos/Cameras/glTF/Cameras.gltf");
    if cameras.is_file() {
        let (label, asset) = load(Some(&cameras)).unwrap();
        let mut scene = Scene::new(label, asset, 1).unwrap();
        scene.update(0.0).unwrap();
        assert_eq!(scene.cameras.len(), 2, "{:?}", scene.cameras);
        assert!(scene.camera(1).is_some());
    }
}
