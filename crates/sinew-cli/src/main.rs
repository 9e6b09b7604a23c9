//! `sinew`: command-line tools for glTF files.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
#[cfg(any(feature = "wgpu", feature = "vulkan"))]
mod gpu;
mod info;
mod progress;
#[cfg(feature = "wgpu")]
mod render;
mod sample;

/// sinew: glTF 2.0 skeletal animation, morph targets and skinning.
#[derive(Parser)]
#[command(name = "sinew", version, about)]
struct Cli {
    /// No progress bars (they are only drawn when standard error is a terminal anyway).
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a glTF file: scene tree, skins, animations, warnings.
    Info {
        /// A `.gltf` or `.glb` file; the built-in demo asset when omitted.
        file: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Sample animations alone from the rest pose and print every node's world matrix, in
    /// the JSON format of ../shared/oracle.
    Sample {
        /// A `.gltf` or `.glb` file; the built-in demo asset when omitted.
        file: Option<PathBuf>,
        /// `all` (default), an animation index or name, or `rest` (the default for a file
        /// without animations).
        #[arg(long)]
        anim: Option<String>,
        /// Comma-separated times in seconds (clamped to each clip); default: 0, the duration
        /// and 9 evenly spaced times between.
        #[arg(long)]
        times: Option<String>,
        /// Write the JSON here instead of stdout.
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
        /// Also write every primitive's world-space vertices (`primitives`); without it
        /// `primitives` is an empty list.
        #[arg(long)]
        vertices: bool,
        /// Skinning back end for the vertices: `cpu`, `wgpu` or `vulkan` (the GPU ones need
        /// the cargo features of the same names; implies `--vertices`).
        #[arg(long, default_value = "cpu")]
        backend: String,
    },
    /// Animate, propagate and skin a crowd of instances for a number of frames and print the
    /// median time of each stage (sinew's main job; the built-in demo character by default).
    Bench {
        /// A `.gltf` or `.glb` file; the built-in demo asset when omitted.
        file: Option<PathBuf>,
        /// Instances to spawn.
        #[arg(long, default_value_t = 1000)]
        instances: usize,
        /// Frames to time (after one warm-up frame).
        #[arg(long, default_value_t = 120)]
        frames: usize,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Skinning back end: `cpu`, `wgpu` or `vulkan` (the GPU ones need the cargo features
        /// of the same names).
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Draw an animation at a few times into one PNG, a tile per time, or into an animated
    /// GIF, with wgpu (needs the `wgpu` cargo feature and a Vulkan driver; Mesa's lavapipe
    /// will do).
    Render {
        /// A `.gltf` or `.glb` file; the built-in demo asset when omitted.
        file: Option<PathBuf>,
        /// An animation index or name, or `rest`; default: the first animation.
        #[arg(long)]
        anim: Option<String>,
        /// Comma-separated times in seconds (clamped to the clip); default: four times evenly
        /// spaced over it.
        #[arg(long)]
        times: Option<String>,
        /// Size of one tile, WIDTHxHEIGHT.
        #[arg(long, default_value = "320x320")]
        size: String,
        /// `auto` (framed on the model, from its front) or the index of a glTF camera.
        #[arg(long, default_value = "auto")]
        camera: String,
        /// The PNG to write; a name ending in `.gif` writes an animated GIF instead (the whole
        /// clip at 25 frames a second unless `--times` says otherwise).
        #[arg(short = 'o', long = "output", default_value = "sinew-render.png")]
        output: PathBuf,
        /// Who skins the vertices drawn: `cpu`, `wgpu` or `vulkan` (the GPU back end's
        /// output read back; `vulkan` needs that cargo feature too).
        #[arg(long, default_value = "cpu")]
        backend: String,
    },
    /// Play a glTF file in a window: clips, crossfades, speed, a crowd, CPU or GPU skinning,
    /// frame times (needs the `wgpu` cargo feature, a display and a Vulkan driver). Drop a
    /// `.gltf` or `.glb` on the window to open it; keys: space pauses, arrows step a frame,
    /// 1 to 9 pick a clip, F frames the model, G switches CPU / GPU skinning, S and B toggle
    /// skeleton lines and bounds, H hides the panel, Escape quits.
    View {
        /// A `.gltf` or `.glb` file; the built-in demo asset when omitted.
        file: Option<PathBuf>,
        /// Who skins at the start: `cpu` or `wgpu` (the panel switches at run time).
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// Instances at the start, on a grid at different phases.
        #[arg(long, default_value_t = 1)]
        instances: usize,
        /// Close the window after this many seconds.
        #[arg(long)]
        exit_after: Option<f64>,
        /// The window's size, WIDTHxHEIGHT.
        #[arg(long, default_value = "1280x720")]
        size: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    progress::set_quiet(cli.quiet);
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    ensure_runtime_dir();
    let result = match cli.command {
        Command::Info { file, json } => info::run(file.as_deref(), json),
        Command::Sample {
            file,
            anim,
            times,
            output,
            vertices,
            backend,
        } => sample::run(
            file.as_deref(),
            anim.as_deref(),
            times.as_deref(),
            output.as_deref(),
            vertices,
            &backend,
        ),
        Command::Bench {
            file,
            instances,
            frames,
            threads,
            backend,
            json,
        } => bench::run(&bench::Settings {
            file: file.as_deref(),
            instances,
            frames,
            threads,
            backend: &backend,
            json,
        }),
        Command::Render {
            file,
            anim,
            times,
            size,
            camera,
            output,
            backend,
        } => {
            #[cfg(feature = "wgpu")]
            let rendered = render::run(&render::Settings {
                file: file.as_deref(),
                anim: anim.as_deref(),
                times: times.as_deref(),
                size: &size,
                camera: &camera,
                output: &output,
                backend: &backend,
            });
            #[cfg(not(feature = "wgpu"))]
            let rendered = {
                let _ = (file, anim, times, size, camera, output, backend);
                Err("render: sinew was built without wgpu (rebuild with `--features wgpu`)".into())
            };
            rendered
        }
        Command::View {
            file,
            backend,
            instances,
            exit_after,
            size,
        } => view(file, &backend, instances, exit_after, &size),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// `sinew view`: the arguments checked, then the viewer (`sinew-view`) runs; its summary is
/// printed at exit.
#[cfg(feature = "wgpu")]
fn view(
    file: Option<PathBuf>,
    backend: &str,
    instances: usize,
    exit_after: Option<f64>,
    size: &str,
) -> Result<(), String> {
    let skinning = match backend {
        "cpu" => sinew_view::Skinning::Cpu,
        "wgpu" => sinew_view::Skinning::Gpu,
        other => return Err(format!("--backend {other:?}: expected cpu or wgpu")),
    };
    if !(1..=sinew_view::scene::MAX_INSTANCES).contains(&instances) {
        return Err(format!(
            "--instances {instances}: expected 1 to {}",
            sinew_view::scene::MAX_INSTANCES
        ));
    }
    if let Some(s) = exit_after.filter(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(format!("--exit-after {s}: expected seconds, 0 or more"));
    }
    let size = parse_window_size(size)?;
    let summary = sinew_view::run(sinew_view::Options {
        file,
        skinning,
        instances,
        exit_after,
        size,
    })?;
    println!("{summary}");
    Ok(())
}

#[cfg(not(feature = "wgpu"))]
fn view(_: Option<PathBuf>, _: &str, _: usize, _: Option<f64>, _: &str) -> Result<(), String> {
    Err("view: sinew was built without wgpu (rebuild with `--features wgpu`)".into())
}

/// Parses `WIDTHxHEIGHT` for the window (each 16 to 8192).
#[cfg(feature = "wgpu")]
fn parse_window_size(size: &str) -> Result<(u32, u32), String> {
    let bad = || format!("--size {size:?}: expected WIDTHxHEIGHT, e.g. 1280x720 (16 to 8192 each)");
    let (w, h) = size.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Gives the process a private `XDG_RUNTIME_DIR` when it has none (a headless machine, a CI
/// container): the Vulkan loader's window-system layers print "XDG_RUNTIME_DIR is invalid or
/// not set" on every instance otherwise, an error where there is none. Runs first, before
/// any thread exists.
#[cfg(any(feature = "wgpu", feature = "vulkan"))]
fn ensure_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let usable = |dir: &std::path::Path| {
        std::fs::metadata(dir).is_ok_and(|m| m.is_dir() && m.mode() & 0o777 == 0o700)
    };
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| usable(std::path::Path::new(&d))) {
        return;
    }
    // One folder per user, reused by later runs: `/proc/self` belongs to this process's user.
    let Ok(uid) = std::fs::metadata("/proc/self").map(|m| m.uid()) else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("sinew-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    let ours = std::fs::metadata(&dir).is_ok_and(|m| m.uid() == uid);
    if ours && usable(&dir) {
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

/// For the tests of GPU paths: `Ok` as `Some`; a missing GPU adapter as `None` (the test skips,
/// saying so) unless `SINEW_REQUIRE_GPU=1` (CI, on lavapipe); any other error fails the test.
#[cfg(test)]
fn unless_no_gpu<T>(what: &str, result: Result<T, String>) -> Option<T> {
    match result {
        Ok(value) => Some(value),
        Err(e)
            if e.contains("no GPU adapter")
                && std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1") =>
        {
            eprintln!("skipping {what}: {e}");
            None
        }
        Err(e) => panic!("{what}: {e}"),
    }
}

/// The GPU back ends this build has, for tests.
#[cfg(test)]
const GPU_BACKENDS: &[&str] = &[
    #[cfg(feature = "wgpu")]
    "wgpu",
    #[cfg(feature = "vulkan")]
    "vulkan",
];

/// The asset a command works on: `file` loaded (its path as the label), or the built-in demo
/// when `None`; the error names the file.
fn load(file: Option<&std::path::Path>) -> Result<(String, sinew_gltf::GltfAsset), String> {
    match file {
        Some(path) => Ok((
            path.display().to_string(),
            sinew_gltf::GltfAsset::from_path(path)
                .map_err(|e| format!("{}: {e}", path.display()))?,
        )),
        None => Ok(("built-in demo".to_owned(), sinew_gltf::GltfAsset::demo())),
    }
}
