//! `sinew render` over `../shared`: every model draws (its first animation, or its rest pose)
//! into a PNG of the asked size with something on it; the Fox gets its texture and runs in
//! an animated GIF; every hostile file ends in a clean error or a picture, never a crash.
//!
//! Needs the `wgpu` feature; skips without a GPU adapter unless `SINEW_REQUIRE_GPU=1` (CI,
//! on Mesa's lavapipe).
#![cfg(feature = "wgpu")]

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{models, shared};

/// Runs `sinew render FILE ARGS -o OUT` into a temporary folder; `None` (skip) when there is
/// no GPU adapter and `SINEW_REQUIRE_GPU` is not 1.
fn render(file: &Path, args: &[&str], out: &Path) -> Option<Output> {
    let output = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .arg("render")
        .arg(file)
        .args(args)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("no GPU adapter") && std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1")
    {
        eprintln!("skipping: {stderr}");
        return None;
    }
    Some(output)
}

/// [`render`] that must succeed: `None` only when it skipped.
fn rendered(file: &Path, args: &[&str], out: &Path) -> Option<()> {
    let result = render(file, args, out)?;
    assert!(
        result.status.success(),
        "{}: {}",
        file.display(),
        String::from_utf8_lossy(&result.stderr)
    );
    Some(())
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-render-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn every_model_draws() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let all = models(&assets);
    assert!(!all.is_empty());
    for (k, path) in all.iter().enumerate() {
        let out = scratch(&format!("model-{k}.png"));
        let Some(()) = rendered(path, &["--size", "48x40", "--times", "0,0.5"], &out) else {
            return;
        };
        let image = image::open(&out).unwrap().to_rgba8();
        let (w, h) = image.dimensions();
        // Two tiles side by side, or one for a file without animations (its rest pose).
        assert!(
            (w, h) == (96, 40) || (w, h) == (48, 40),
            "{}: {w}x{h}",
            path.display()
        );
        let background = *image.get_pixel(0, 0);
        let drawn = image.pixels().filter(|&&p| p != background).count();
        assert!(drawn > 20, "{}: only {drawn} pixels drawn", path.display());
    }
}

#[test]
fn the_fox_is_orange() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let fox = assets.join("khronos/Fox/glTF-Binary/Fox.glb");
    let out = scratch("fox.png");
    let args = ["--anim", "Run", "--times", "0.3", "--size", "160x120"];
    let Some(()) = rendered(&fox, &args, &out) else {
        return;
    };
    let image = image::open(&out).unwrap().to_rgba8();
    let background = *image.get_pixel(0, 0);
    let fox: Vec<_> = image.pixels().filter(|&&p| p != background).collect();
    assert!(fox.len() > 1000, "{} pixels", fox.len());
    let mean = |c: usize| fox.iter().map(|p| f64::from(p[c])).sum::<f64>() / fox.len() as f64;
    // The base colour texture is mostly orange: far more red than blue (untextured, the
    // material's white factor would give grey).
    assert!(
        mean(0) > mean(2) + 50.0,
        "r {} g {} b {}",
        mean(0),
        mean(1),
        mean(2)
    );
}

#[test]
fn a_gif_plays_the_fox_running() {
    use image::AnimationDecoder;
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let fox = assets.join("khronos/Fox/glTF-Binary/Fox.glb");
    let out = scratch("fox.gif");
    let Some(()) = rendered(&fox, &["--anim", "Run", "--size", "64x48"], &out) else {
        return;
    };
    let file = std::io::BufReader::new(std::fs::File::open(&out).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(file)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    // The Run clip (1.16 s) at 25 frames a second.
    assert_eq!(frames.len(), 29);
    assert!(frames.iter().all(|f| f.buffer().dimensions() == (64, 48)));
    assert_ne!(frames[0].buffer(), frames[10].buffer());
}

#[test]
fn a_gltf_camera_can_be_chosen() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let file = assets.join("khronos/Cameras/glTF/Cameras.gltf");
    let (auto, chosen) = (scratch("auto.png"), scratch("camera.png"));
    let Some(()) = rendered(&file, &["--size", "64x64"], &auto) else {
        return;
    };
    rendered(&file, &["--size", "64x64", "--camera", "1"], &chosen).unwrap();
    let (a, b) = (image::open(&auto).unwrap(), image::open(&chosen).unwrap());
    assert_ne!(a.as_bytes(), b.as_bytes(), "cameras[1] sees it differently");
    let c = render(&file, &["--camera", "7"], &scratch("none.png")).unwrap();
    assert!(!c.status.success());
    assert!(String::from_utf8_lossy(&c.stderr).contains("--camera 7: the file has 2 cameras"));
}

#[test]
fn hostile_files_end_cleanly() {
    // Beside the assets folder, as the loader's hostile-input tests find it.
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let hostile = assets.parent().unwrap().join("hostile");
    if !hostile.is_dir() {
        assert_ne!(
            std::env::var("SINEW_REQUIRE_SHARED").as_deref(),
            Ok("1"),
            "no {}",
            hostile.display()
        );
        return;
    }
    let files = models(&hostile);
    assert!(!files.is_empty());
    for (k, path) in files.iter().enumerate() {
        let Some(result) = render(
            path,
            &["--size", "16x16"],
            &scratch(&format!("hostile-{k}.png")),
        ) else {
            return;
        };
        // An exit code (no signal: no crash, no abort), and a one-line error when refused.
        let code = result.status.code();
        assert!(code.is_some(), "{}: killed by a signal", path.display());
        if code != Some(0) {
            let stderr = String::from_utf8_lossy(&result.stderr);
            assert!(
                stderr.contains("error: ") && !stderr.contains("panicked"),
                "{}: {stderr}",
                path.display()
            );
        }
    }
}

/// On a machine without `XDG_RUNTIME_DIR` (CI containers, headless servers) `sinew render`
/// says nothing alarming on success: the Vulkan loader's "XDG_RUNTIME_DIR is invalid or not
/// set" is not printed.
#[test]
fn no_runtime_dir_warning_without_xdg_runtime_dir() {
    let out = scratch("no-xdg.png");
    let output = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(["render", "--size", "64x64", "-o"])
        .arg(&out)
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("no GPU adapter") && std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1")
    {
        eprintln!("skipping: {stderr}");
        return;
    }
    assert!(output.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    assert!(!stderr.contains("error"), "{stderr}");
}
