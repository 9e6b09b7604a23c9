//! `sinew view`: a window that plays any glTF file with sinew.
//!
//! A winit window with a wgpu surface; each frame runs the library's stages on a crowd of
//! instances of the asset (animate → propagate → skin, on the CPU or in the GPU skinning
//! system on the window's device), draws them with `sinew-render` (the GPU system's output
//! buffers bound in place, no read-back) and an egui panel over them.
//!
//! The CLI's `sinew view` parses its arguments into [`Options`] and calls [`run`]:
//!
//! ```no_run
//! let summary = sinew_view::run(sinew_view::Options {
//!     file: None, // the built-in demo
//!     instances: 100,
//!     exit_after: Some(10.0),
//!     ..Default::default()
//! })?;
//! println!("{summary}");
//! # Ok::<(), String>(())
//! ```
//!
//! Keys: space pauses, the left and right arrows step a frame back and on, 1 to 9 pick a
//! clip (crossfading), F frames the model, G switches between CPU and GPU skinning, S and B
//! toggle the skeleton lines and the skinned bounds, H hides the panel, Escape or Q quits. The left
//! mouse button drags the orbit camera round, the wheel zooms; a `.gltf` or `.glb` file
//! dropped on the window replaces the asset (an error is shown in the panel, the old asset
//! stays).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::path::PathBuf;

mod app;
pub mod camera;
mod draw;
pub mod panel;
pub mod scene;
pub mod stats;

pub use scene::Skinning;

/// What `sinew view` was asked for.
#[derive(Clone, Debug)]
pub struct Options {
    /// A `.gltf` or `.glb` file; the built-in demo when `None`.
    pub file: Option<PathBuf>,
    /// Who skins at the start (the panel switches at run time).
    pub skinning: Skinning,
    /// Instances in the crowd at the start.
    pub instances: usize,
    /// Close the window after this many seconds (tests, measurements).
    pub exit_after: Option<f64>,
    /// The window's inner size in pixels.
    pub size: (u32, u32),
}

impl Default for Options {
    fn default() -> Self {
        Self {
            file: None,
            skinning: Skinning::Cpu,
            instances: 1,
            exit_after: None,
            size: (1280, 720),
        }
    }
}

/// What a run measured, for the line `sinew view` prints at exit.
#[derive(Clone, Debug)]
pub struct Summary {
    /// What was shown last.
    pub label: String,
    /// Mean frame times since the last change of file, back end or crowd (after the first
    /// two seconds).
    pub means: stats::Means,
    /// The adapter.
    pub adapter: String,
    /// The window's size at the end, pixels.
    pub size: (u32, u32),
    /// Instances at the end.
    pub instances: usize,
    /// Who skinned at the end.
    pub skinning: Skinning,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let m = &self.means;
        let skinning = match self.skinning {
            Skinning::Cpu => "CPU",
            Skinning::Gpu => "GPU",
        };
        write!(
            f,
            "{}: {} instances, {skinning} skinning, {}x{} on {}: {:.1} FPS over {} frames \
             (ms a frame: animate {:.2}, propagate {:.2}, skin {:.2}, draw: scene {:.2}, \
             panel {:.2}, submit and present {:.2}; frame {:.2})",
            self.label,
            self.instances,
            self.size.0,
            self.size.1,
            self.adapter,
            m.fps,
            m.frames,
            m.stages[0],
            m.stages[1],
            m.stages[2],
            m.draw[0],
            m.draw[1],
            m.draw[2],
            m.frame
        )
    }
}

/// Opens the window and plays until it is closed (or [`Options::exit_after`] passes).
///
/// # Errors
/// No display or Vulkan driver, a file that cannot be loaded at the start, a device error.
/// Files dropped later never end the run: their errors are shown in the window.
pub fn run(options: Options) -> Result<Summary, String> {
    app::run(options)
}
