//! sinew's preview renderer, on wgpu: what `sinew render` and `sinew view` draw with, and a
//! worked example of drawing the GPU skinning system's output in place.
//!
//! It sits above the runtime crates (it reads a `hecs::World` that `sinew-animation`,
//! `sinew-transform` and `sinew-skinning` wrote) and beside the CLI; nothing in the runtime
//! depends on it.
//!
//! # Reading order
//! * [`renderer`](Renderer): the [`Renderer`] on a caller's device (or
//!   [`Renderer::headless`]), and the [`Frame`] it records into a caller's encoder and target;
//! * [`camera`](View): [`View`] from a glTF camera, from orbit parameters ([`LookAt`]), or
//!   framing a box ([`Bounds`]);
//! * the CPU vertex source: [`gather`] (world-space [`Draw`]s of every mesh node);
//! * the GPU vertex source: [`gpu_batches`] ([`GpuBatch`]es of
//!   `GpuSkinningSystem<WgpuSkinner>`, drawn in place: one draw call per primitive per
//!   batch, the instance index selecting the instance's vertices);
//! * materials ([`Materials`]: base colour, texture, sampler, `KHR_texture_transform`, alpha
//!   modes, emissive) and their textures;
//! * debug lines: [`skeleton_lines`], [`bounds_lines`] (pass them in [`Frame::lines`], or
//!   none, to toggle them);
//! * crowds: [`grid_positions`] for the instances' anchors;
//! * pictures: [`Offscreen`] and [`Renderer::render_image`].
//!
//! # A frame
//! ```
//! use sinew_render::{gather, Bounds, Frame, Offscreen, RenderError, Renderer};
//! use sinew_scene::hecs::World;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let asset = sinew_gltf::GltfAsset::demo();
//! let mut world = World::new();
//! asset.spawn(&mut world)?;
//! // … animate, propagate, skin (sinew's Runtime) …
//! // On an engine's device: Renderer::new(&device, &queue, surface_format, 4).
//! let mut renderer = match Renderer::headless() {
//!     Ok(renderer) => renderer,
//!     Err(RenderError::NoAdapter(_)) => return Ok(()), // no Vulkan driver here
//!     Err(e) => return Err(e.into()),
//! };
//! let materials = renderer.materials(&asset);
//! let draws = gather(&world, &asset.materials); // the CPU vertex source
//! let mut bounds = Bounds::default();
//! bounds.add(&draws);
//! let frame = Frame { draws: &draws, ..Frame::new(bounds.view(4.0 / 3.0), &materials) };
//! // Into an engine's encoder and view: renderer.render(&mut encoder, &view, (w, h), &frame)?;
//! let picture = renderer.render_image(&Offscreen::new(&renderer, (80, 60))?, &frame)?;
//! let background = *picture.get_pixel(0, 0);
//! assert!(picture.pixels().any(|&p| p != background)); // the character is drawn
//! # Ok(()) }
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod camera;
mod cpu_source;
mod crowd;
mod gpu_source;
mod lines;
mod material;
mod offscreen;
mod pipeline;
mod renderer;
mod texture;

pub use camera::{Bounds, LookAt, View};
pub use cpu_source::{
    base_color, gather, gather_with, list_indices, Deformed, Draw, GatherOptions, Topology, Vertex,
};
pub use crowd::grid_positions;
pub use gpu_source::{gpu_batches, GpuBatch, StaticVertex};
pub use lines::{bounds_lines, skeleton_lines, Line, BOUNDS_COLOR, SKELETON_COLOR};
pub use material::Materials;
pub use offscreen::Offscreen;
pub use renderer::{Frame, Renderer, Viewport, BACKGROUND};

/// The `wgpu` crate the renderer is built with (the same as `sinew_skinning::gpu::wgpu`).
pub use sinew_skinning::gpu::wgpu;

/// Why the renderer could not start or draw.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    /// No Vulkan adapter (no GPU, no driver, no loader).
    #[error(
        "no GPU adapter ({0}); install a Vulkan driver (e.g. Mesa's lavapipe: mesa-vulkan-drivers)"
    )]
    NoAdapter(String),
    /// The device cannot do what was asked (a picture larger than its textures, a format
    /// that cannot be read back).
    #[error("{0}")]
    Unsupported(String),
    /// What was handed in cannot be drawn (a GPU batch the shader cannot address).
    #[error("{0}")]
    Input(String),
    /// wgpu reported an error (device lost, out of memory, validation).
    #[error("{0}")]
    Device(String),
}

#[cfg(test)]
mod tests;
