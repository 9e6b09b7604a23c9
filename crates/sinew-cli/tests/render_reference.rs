//! `sinew render` draws the pictures it drew before its renderer became the `sinew-render`
//! crate: the PNGs in `tests/reference/` were made by the command as it was then (the demo and
//! the textured Fox skinned on the CPU and with wgpu, the Cameras file through both glTF
//! cameras, a morphed and a node-animated cube; 160×120 tiles on lavapipe), and each is drawn
//! again with the same arguments and compared.
//!
//! Tolerance: a pixel matches when no channel differs by more than [`CHANNEL_TOLERANCE`]
//! (2 of 255), and at most [`MOVED_PIXELS`] (0.5 %) of the pixels may differ by more. On the
//! lavapipe the references were made with, the pictures are identical byte for byte (the
//! renderer's arithmetic is unchanged, and lavapipe is deterministic); the tolerance lets
//! another lavapipe or LLVM build round a shading term's last bit differently and move a few
//! anti-aliased edge pixels, while a pose 0.05 s off, another camera, a lost texture or a
//! changed light moves far more (the last test shows the first of these is caught).
//!
//! Needs the `wgpu` feature; skips without a GPU adapter unless `SINEW_REQUIRE_GPU=1`.
#![cfg(feature = "wgpu")]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::shared;

/// The largest difference of one channel for a pixel to count as the same.
const CHANNEL_TOLERANCE: u8 = 2;
/// The share of pixels that may differ by more, in thousandths.
const MOVED_PIXELS: usize = 5;

/// The reference picture `name`.
fn reference(name: &str) -> image::RgbaImage {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(name);
    image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

/// `sinew render [FILE] ARGS` drawn now; `None` (skip) without a GPU adapter unless
/// `SINEW_REQUIRE_GPU=1`.
fn draw(file: Option<&Path>, args: &[&str], name: &str) -> Option<image::RgbaImage> {
    let dir = std::env::temp_dir().join(format!("sinew-render-reference-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join(name);
    let output = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .arg("render")
        .args(file)
        .args(args)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("no GPU adapter") && std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1")
    {
        eprintln!("skipping: {stderr}");
        return None;
    }
    assert!(output.status.success(), "{name}: {stderr}");
    Some(image::open(&out).unwrap().to_rgba8())
}

/// Pixels of `a` and `b` (the same size) with a channel more than the tolerance apart.
fn moved(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| {
            p.0.iter()
                .zip(q.0)
                .any(|(x, y)| x.abs_diff(y) > CHANNEL_TOLERANCE)
        })
        .count()
}

fn assert_matches(name: &str, now: &image::RgbaImage) {
    let before = reference(name);
    assert_eq!(before.dimensions(), now.dimensions(), "{name}");
    let pixels = (before.width() * before.height()) as usize;
    let moved = moved(&before, now);
    assert!(
        moved * 1000 <= pixels * MOVED_PIXELS,
        "{name}: {moved} of {pixels} pixels differ from the reference"
    );
}

fn khronos(assets: &Path, file: &str) -> PathBuf {
    assets.join("khronos").join(file)
}

#[test]
fn the_demo_draws_as_before() {
    for backend in ["cpu", "wgpu"] {
        let name = format!("demo-{backend}.png");
        let args = [
            "--size",
            "160x120",
            "--times",
            "0,0.45",
            "--backend",
            backend,
        ];
        let Some(now) = draw(None, &args, &name) else {
            return;
        };
        assert_matches(&name, &now);
    }
}

#[test]
fn the_textured_fox_draws_as_before() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let fox = khronos(&assets, "Fox/glTF-Binary/Fox.glb");
    for backend in ["cpu", "wgpu"] {
        let name = format!("fox-run-{backend}.png");
        let args = [
            "--anim",
            "Run",
            "--times",
            "0.2,0.5",
            "--size",
            "160x120",
            "--backend",
            backend,
        ];
        let Some(now) = draw(Some(&fox), &args, &name) else {
            return;
        };
        assert_matches(&name, &now);
    }
}

#[test]
fn gltf_cameras_and_node_and_morph_animation_draw_as_before() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let cameras = khronos(&assets, "Cameras/glTF/Cameras.gltf");
    let cases: [(&Path, &[&str], &str); 4] = [
        (&cameras, &["--camera", "0"], "cameras-0.png"),
        (&cameras, &["--camera", "1"], "cameras-1.png"),
        (
            &khronos(
                &assets,
                "AnimatedMorphCube/glTF-Binary/AnimatedMorphCube.glb",
            ),
            &["--times", "0.5"],
            "morph-cube.png",
        ),
        (
            &khronos(&assets, "BoxAnimated/glTF-Binary/BoxAnimated.glb"),
            &["--times", "1"],
            "box-animated.png",
        ),
    ];
    for (file, args, name) in cases {
        let args: Vec<&str> = args.iter().copied().chain(["--size", "160x120"]).collect();
        let Some(now) = draw(Some(file), &args, name) else {
            return;
        };
        assert_matches(name, &now);
    }
}

/// The comparison sees a small change: the Fox's run 0.05 s later is not the reference.
#[test]
fn the_tolerance_catches_a_pose_a_little_off() {
    let Some(assets) = shared("SINEW_ASSETS", "assets") else {
        return;
    };
    let fox = khronos(&assets, "Fox/glTF-Binary/Fox.glb");
    let args = ["--anim", "Run", "--times", "0.25,0.55", "--size", "160x120"];
    let Some(now) = draw(Some(&fox), &args, "fox-later.png") else {
        return;
    };
    let before = reference("fox-run-cpu.png");
    let pixels = (before.width() * before.height()) as usize;
    assert!(
        moved(&before, &now) * 1000 > pixels * MOVED_PIXELS,
        "a pose 0.05 s later passed as the same picture"
    );
}
