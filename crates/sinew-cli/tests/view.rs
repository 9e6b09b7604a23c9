//! `sinew view` in a real window: each test starts its own Xvfb, runs the viewer in it on
//! lavapipe (or whatever Vulkan driver there is), and looks at the window from outside —
//! grabbed with ImageMagick's `import`, keys sent with `xdotool`, a file dropped through the
//! X drag-and-drop protocol (XDND) as a file manager drops one.
//!
//! They need `Xvfb`, `xdotool` and `import` (Debian: xvfb, xdotool, imagemagick) and a
//! Vulkan driver; without them they skip, saying so, unless `SINEW_REQUIRE_WINDOW=1` (CI),
//! where they fail.
#![cfg(feature = "wgpu")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The window's size: small, as lavapipe draws on the CPU.
const SIZE: (u32, u32) = (640, 360);
/// The panel's width at scale 1 (`sinew_view::panel::WIDTH`); the scene is left of it.
const PANEL: u32 = 270;
/// How long a viewer may run before it closes itself (`--exit-after`).
const LIFETIME: u32 = 120;

/// One viewer at a time: lavapipe uses every core.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Whether the tools are here; `false` skips the test (saying so), unless
/// `SINEW_REQUIRE_WINDOW=1`, where a missing tool fails it.
fn tools_present() -> bool {
    let missing: Vec<&str> = ["Xvfb", "xdotool", "import"]
        .into_iter()
        .filter(|tool| {
            Command::new("sh")
                .args(["-c", &format!("command -v {tool}")])
                .stdout(Stdio::null())
                .status()
                .map_or(true, |s| !s.success())
        })
        .collect();
    if missing.is_empty() {
        return true;
    }
    assert_ne!(
        std::env::var("SINEW_REQUIRE_WINDOW").as_deref(),
        Ok("1"),
        "{missing:?} missing but SINEW_REQUIRE_WINDOW=1 (apt-get install xvfb xdotool imagemagick)"
    );
    eprintln!("skipping: {missing:?} not installed (apt-get install xvfb xdotool imagemagick)");
    false
}

/// An Xvfb server on a display number no other server holds; stopped when dropped.
struct Display {
    name: String,
    server: Child,
}

impl Display {
    fn start() -> Self {
        for number in 70..200 {
            let socket = PathBuf::from(format!("/tmp/.X11-unix/X{number}"));
            let lock = PathBuf::from(format!("/tmp/.X{number}-lock"));
            if socket.exists() || lock.exists() {
                continue;
            }
            let name = format!(":{number}");
            let mut server = Command::new("Xvfb")
                // `-noreset`: by default the server resets when its last client leaves (here the
                // readiness check below), and a client connecting during the reset (the viewer)
                // is refused.
                .args([
                    &name,
                    "-screen",
                    "0",
                    "1024x768x24",
                    "-nolisten",
                    "tcp",
                    "-noreset",
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("Xvfb starts");
            let started = Instant::now();
            while started.elapsed() < Duration::from_secs(10) {
                // Ready once it takes connections (its socket appears a little before).
                // Ours only while our server is still running: one started by another
                // process on the same number makes ours exit.
                if socket.exists()
                    && x11rb::connect(Some(&name)).is_ok()
                    && matches!(server.try_wait(), Ok(None))
                {
                    return Self { name, server };
                }
                if server.try_wait().unwrap().is_some() {
                    break; // another server took the number meanwhile: try the next
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = server.kill();
            let _ = server.wait();
        }
        panic!("no free X display number between :70 and :199");
    }

    /// `program args…` with `DISPLAY` set to this server; its output if it succeeds.
    fn run(&self, program: &str, args: &[&str]) -> Result<Vec<u8>, String> {
        let out = Command::new("timeout")
            .arg("20")
            .arg(program)
            .args(args)
            .env("DISPLAY", &self.name)
            .output()
            .map_err(|e| format!("{program}: {e}"))?;
        if out.status.success() {
            Ok(out.stdout)
        } else {
            Err(format!(
                "{program} {args:?}: {}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    }
}

impl Drop for Display {
    fn drop(&mut self) {
        // SIGTERM, so that the server removes its socket and lock file.
        let _ = Command::new("kill")
            .arg(self.server.id().to_string())
            .status();
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(5) {
            if self.server.try_wait().ok().flatten().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.server.kill();
        let _ = self.server.wait();
    }
}

/// `sinew view` running in a display; killed when dropped if still running.
struct Viewer {
    child: Child,
    window: String,
    log: PathBuf,
}

impl Viewer {
    /// Starts the viewer with `args` and waits for its window; `None` (the test skips) when
    /// there is no Vulkan driver and neither `SINEW_REQUIRE_GPU` nor `SINEW_REQUIRE_WINDOW`
    /// is 1.
    fn start(display: &Display, args: &[&str], dir: &Path) -> Option<Self> {
        let log = dir.join("viewer.log");
        let size = format!("{}x{}", SIZE.0, SIZE.1);
        let lifetime = LIFETIME.to_string();
        let mut child = Command::new(env!("CARGO_BIN_EXE_sinew"))
            .args(["view", "--size", &size, "--exit-after", &lifetime])
            .args(args)
            .env("DISPLAY", &display.name)
            .stdout(std::fs::File::create(dir.join("viewer.out")).unwrap())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("sinew view starts");
        let started = Instant::now();
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                let log = std::fs::read_to_string(&log).unwrap_or_default();
                let required = ["SINEW_REQUIRE_GPU", "SINEW_REQUIRE_WINDOW"]
                    .iter()
                    .any(|v| std::env::var(v).as_deref() == Ok("1"));
                if log.contains("no GPU adapter") && !required {
                    eprintln!("skipping: {log}");
                    return None;
                }
                panic!("sinew view {args:?} exited ({status}) before its window showed: {log}");
            }
            if let Ok(out) = display.run("xdotool", &["search", "--name", "^sinew view"]) {
                if let Some(id) = String::from_utf8_lossy(&out).split_whitespace().next() {
                    return Some(Self {
                        child,
                        window: id.to_owned(),
                        log,
                    });
                }
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "no window after 60 s"
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// The window's pixels as the X server has them (not sinew's own read-back).
    fn grab(&self, display: &Display) -> image::RgbaImage {
        let png = display
            .run("import", &["-window", &self.window, "png:-"])
            .expect("import grabs the window");
        image::load_from_memory(&png)
            .expect("import writes a PNG")
            .to_rgba8()
    }

    /// Grabs until the scene's part shows the model (the first frames take a while on
    /// lavapipe), and returns that grab.
    fn wait_for_model(&self, display: &Display) -> image::RgbaImage {
        let started = Instant::now();
        loop {
            let grab = self.grab(display);
            if grab.dimensions() == SIZE && model_fraction(&grab) > 0.01 {
                return grab;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "the model is not drawn after 60 s ({:?}, {:.4} of the scene covered)",
                grab.dimensions(),
                model_fraction(&grab)
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    /// Focuses the window and types `key` (XTEST, as a keyboard would).
    fn key(&self, display: &Display, key: &str) {
        display
            .run("xdotool", &["windowfocus", "--sync", &self.window])
            .expect("xdotool focuses the window");
        display
            .run("xdotool", &["key", key])
            .expect("xdotool types");
    }

    /// Waits for the viewer to exit by itself.
    fn wait(&mut self, limit: Duration) -> std::process::ExitStatus {
        let started = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(started.elapsed() < limit, "still running after {limit:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn still_running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The scene's part of a grab: left of the panel, whose numbers (frame times) change every
/// frame.
fn scene_part(grab: &image::RgbaImage) -> image::RgbaImage {
    image::imageops::crop_imm(grab, 0, 0, SIZE.0 - PANEL - 10, SIZE.1).to_image()
}

/// The part of the scene's pixels that are not the background (its top-left pixel).
fn model_fraction(grab: &image::RgbaImage) -> f32 {
    let scene = scene_part(grab);
    let background = *scene.get_pixel(0, 0);
    let covered = scene.pixels().filter(|&&p| p != background).count();
    covered as f32 / (scene.width() * scene.height()) as f32
}

/// Pixels that differ between two grabs' scene parts.
fn differing(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    scene_part(a)
        .pixels()
        .zip(scene_part(b).pixels())
        .filter(|(p, q)| p != q)
        .count()
}

/// The panel's pixels of the error colour (a light red, `Color32::from_rgb(255, 110, 100)`
/// and its anti-aliased edges).
fn error_pixels(grab: &image::RgbaImage) -> usize {
    image::imageops::crop_imm(grab, SIZE.0 - PANEL, 0, PANEL, SIZE.1)
        .to_image()
        .pixels()
        .filter(|p| p[0] > 150 && p[0] as i32 - p[1] as i32 > 70 && p[0] as i32 - p[2] as i32 > 70)
        .count()
}

/// A fresh folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-view-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The character is drawn, it moves (two grabs half a second apart differ), it still does
/// after G switched the skinning back end, after the pause key it stands still (two grabs
/// half a second apart are equal), and Escape closes the window.
fn plays_and_pauses(backend: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !tools_present() {
        return;
    }
    let dir = scratch(backend);
    let display = Display::start();
    let Some(mut viewer) = Viewer::start(&display, &["--backend", backend], &dir) else {
        return;
    };
    let first = viewer.wait_for_model(&display);
    let covered = model_fraction(&first);
    assert!(
        (0.01..0.6).contains(&covered),
        "{backend}: the character covers {covered} of the scene"
    );
    std::thread::sleep(Duration::from_millis(500));
    let later = viewer.grab(&display);
    let moved = differing(&first, &later);
    assert!(
        moved > 50,
        "{backend}: it animates ({moved} pixels changed)"
    );

    // G switches the skinning back end at run time: still drawn, still moving.
    viewer.key(&display, "g");
    std::thread::sleep(Duration::from_millis(1500));
    let switched = viewer.grab(&display);
    assert!(
        model_fraction(&switched) > 0.01,
        "{backend}: drawn after the switch"
    );
    std::thread::sleep(Duration::from_millis(500));
    let moved = differing(&switched, &viewer.grab(&display));
    assert!(
        moved > 50,
        "{backend}: it animates after the switch ({moved})"
    );

    viewer.key(&display, "space");
    // The frame in flight when the key arrived may still show the last step.
    std::thread::sleep(Duration::from_millis(1000));
    let paused = viewer.grab(&display);
    std::thread::sleep(Duration::from_millis(500));
    let still = viewer.grab(&display);
    assert_eq!(
        differing(&paused, &still),
        0,
        "{backend}: paused, the picture holds"
    );
    assert!(model_fraction(&still) > 0.01, "{backend}: still drawn");
    assert!(viewer.still_running(), "{}", viewer.log());

    // Escape closes the window; the summary printed at exit names the back end switched to.
    viewer.key(&display, "Escape");
    let status = viewer.wait(Duration::from_secs(30));
    assert!(
        status.success(),
        "{backend}: exit {status}: {}",
        viewer.log()
    );
    let summary = std::fs::read_to_string(dir.join("viewer.out")).unwrap();
    let now = if backend == "cpu" {
        "GPU skinning"
    } else {
        "CPU skinning"
    };
    assert!(summary.contains(now), "{backend}: {summary}");
}

#[test]
fn the_demo_plays_and_pauses_in_a_window_cpu_skinned() {
    plays_and_pauses("cpu");
}

/// The same with the GPU skinning system's output buffers drawn in place.
#[test]
fn the_demo_plays_and_pauses_in_a_window_gpu_skinned() {
    plays_and_pauses("wgpu");
}

/// A broken `.glb` dropped on the window (a real XDND drop): the viewer keeps running and
/// drawing the demo, and shows the error in its panel.
#[test]
fn a_broken_file_dropped_on_the_window_shows_an_error() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !tools_present() {
        return;
    }
    let dir = scratch("drop");
    let broken = dir.join("broken.glb");
    std::fs::write(
        &broken,
        b"glTF\x02\x00\x00\x00 definitely not a binary glTF",
    )
    .unwrap();
    let display = Display::start();
    let Some(mut viewer) = Viewer::start(&display, &[], &dir) else {
        return;
    };
    let before = viewer.wait_for_model(&display);
    assert_eq!(error_pixels(&before), 0, "no error shown yet");

    xdnd::drop_file(&display.name, &viewer.window, &broken).expect("the drop is delivered");
    let started = Instant::now();
    let after = loop {
        let grab = viewer.grab(&display);
        if error_pixels(&grab) > 20 {
            break grab;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no error shown 30 s after the drop; log: {}",
            viewer.log()
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    assert!(viewer.still_running(), "{}", viewer.log());
    assert!(model_fraction(&after) > 0.01, "the demo is still drawn");
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        differing(&after, &viewer.grab(&display)) > 50,
        "and still plays"
    );
    let log = viewer.log();
    assert!(
        log.contains("broken.glb"),
        "the error names the file: {log}"
    );
}

/// The source side of the X drag-and-drop protocol (XDND version 5,
/// <https://freedesktop.org/wiki/Specifications/XDND/>): what a file manager does when a
/// file is dropped on a window, without a pointer.
mod xdnd {
    use std::path::Path;
    use std::time::{Duration, Instant};

    use x11rb::connection::Connection;
    use x11rb::protocol::xproto::{
        self, ClientMessageEvent, ConnectionExt as _, CreateWindowAux, EventMask, PropMode,
        SelectionNotifyEvent, WindowClass,
    };
    use x11rb::protocol::Event;

    /// Answers the target's request for the selection (text/uri-list): the file's URI in the
    /// property it names, then a SelectionNotify.
    fn serve_selection(
        conn: &impl Connection,
        request: &xproto::SelectionRequestEvent,
        uri_list: u32,
        uri: &str,
    ) -> Result<(), Box<dyn std::error::Error>> {
        let property = if request.property == x11rb::NONE {
            request.target
        } else {
            request.property
        };
        conn.change_property(
            PropMode::REPLACE,
            request.requestor,
            property,
            uri_list,
            8,
            uri.len() as u32,
            uri.as_bytes(),
        )?;
        let notify = SelectionNotifyEvent {
            response_type: xproto::SELECTION_NOTIFY_EVENT,
            sequence: 0,
            time: request.time,
            requestor: request.requestor,
            selection: request.selection,
            target: request.target,
            property,
        };
        conn.send_event(false, request.requestor, EventMask::NO_EVENT, notify)?;
        conn.flush()?;
        Ok(())
    }

    /// Drops `path` on `window` (an X window id, as xdotool prints it) of `display`.
    pub fn drop_file(display: &str, window: &str, path: &Path) -> Result<(), String> {
        let fail = |e: &dyn std::fmt::Display| format!("XDND: {e}");
        let target: u32 = window.parse().map_err(|e| fail(&e))?;
        let (conn, screen) = x11rb::connect(Some(display)).map_err(|e| fail(&e))?;
        let root = conn.setup().roots[screen].root;
        let atom = |name: &str| -> Result<u32, String> {
            Ok(conn
                .intern_atom(false, name.as_bytes())
                .map_err(|e| fail(&e))?
                .reply()
                .map_err(|e| fail(&e))?
                .atom)
        };
        let [selection, enter, position, status, drop, finished, copy, uri_list] = [
            "XdndSelection",
            "XdndEnter",
            "XdndPosition",
            "XdndStatus",
            "XdndDrop",
            "XdndFinished",
            "XdndActionCopy",
            "text/uri-list",
        ]
        .map(atom);
        let (selection, enter, position, status, drop, finished, copy, uri_list) = (
            selection?, enter?, position?, status?, drop?, finished?, copy?, uri_list?,
        );
        // The source window owns the selection the target asks for the file names.
        let source = conn.generate_id().map_err(|e| fail(&e))?;
        conn.create_window(
            x11rb::COPY_DEPTH_FROM_PARENT,
            source,
            root,
            0,
            0,
            1,
            1,
            0,
            WindowClass::INPUT_OUTPUT,
            x11rb::COPY_FROM_PARENT,
            &CreateWindowAux::new(),
        )
        .map_err(|e| fail(&e))?;
        conn.set_selection_owner(source, selection, x11rb::CURRENT_TIME)
            .map_err(|e| fail(&e))?;
        let send = |kind: u32, data: [u32; 5]| -> Result<(), String> {
            let message = ClientMessageEvent::new(32, target, kind, data);
            conn.send_event(false, target, EventMask::NO_EVENT, message)
                .map_err(|e| fail(&e))?;
            conn.flush().map_err(|e| fail(&e))
        };
        // Enter: version 5 in the top byte, at most three types (no type list property).
        send(enter, [source, 5 << 24, uri_list, 0, 0])?;
        // Position: over the window's middle, in root coordinates, asking to copy.
        send(
            position,
            [source, 0, (200 << 16) | 150, x11rb::CURRENT_TIME, copy],
        )?;
        let uri = format!(
            "file://{}\r\n",
            path.canonicalize().map_err(|e| fail(&e))?.display()
        );
        let (mut served, mut accepted, mut dropped) = (false, false, false);
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(30) {
            let Some(event) = conn.poll_for_event().map_err(|e| fail(&e))? else {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            };
            match event {
                Event::SelectionRequest(request) => {
                    serve_selection(&conn, &request, uri_list, &uri).map_err(|e| fail(&e))?;
                    served = true;
                }
                Event::ClientMessage(message) if message.type_ == status => {
                    // Bit 0 of the second word: the target accepts the drop.
                    accepted = message.data.as_data32()[1] & 1 == 1;
                    if !accepted {
                        return Err("XDND: the window refused the drop".into());
                    }
                }
                Event::ClientMessage(message) if message.type_ == finished => return Ok(()),
                _ => {}
            }
            // Drop once the window has the file's name (the X server delivers the
            // selection's notification before this message: both go to the same window).
            if served && accepted && !dropped {
                send(drop, [source, 0, x11rb::CURRENT_TIME, 0, 0])?;
                dropped = true;
            }
        }
        Err(format!(
            "XDND: no XdndFinished within 30 s (selection served: {served}, accepted: {accepted})"
        ))
    }
}

/// Bad arguments are refused before any window opens, each naming the flag.
#[test]
fn bad_arguments_are_refused_without_a_window() {
    for (args, expected) in [
        (
            &["--backend", "metal"][..],
            "--backend \"metal\": expected cpu or wgpu",
        ),
        (&["--instances", "0"][..], "--instances 0: expected 1 to"),
        (
            &["--exit-after=-1"][..],
            "--exit-after -1: expected seconds",
        ),
        (
            &["--size", "10x10"][..],
            "--size \"10x10\": expected WIDTHxHEIGHT",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_sinew"))
            .arg("view")
            .args(args)
            // No display: an argument check that came too late would fail differently.
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}
