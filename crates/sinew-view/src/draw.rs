//! The scene's part of a frame, drawn by `sinew-render` into the window's texture, left of
//! the panel: the CPU skinning system's vertices uploaded, or the GPU skinning system's
//! output buffers drawn in place (one draw per primitive per batch), and the debug lines.

use sinew::glam::{Mat4, Vec3};
use sinew::scene::Camera;
use sinew::skinning::gpu::wgpu;
use sinew_render::{
    bounds_lines, gather, gather_with, gpu_batches, skeleton_lines, Frame, GatherOptions, LookAt,
    Materials, Renderer, View,
};

use crate::camera::OrbitCamera;
use crate::scene::{Scene, Skinning};

/// The camera of a frame: the orbit camera's, for a scene of bounds `lo..hi`, or the glTF
/// camera `chosen` (its world matrix and projection); `aspect` is the viewport's.
pub fn view(
    orbit: &OrbitCamera,
    chosen: Option<(Mat4, Camera)>,
    (lo, hi): (Vec3, Vec3),
    aspect: f32,
) -> View {
    if let Some((world, camera)) = chosen {
        return View::from_camera(&world, &camera, aspect);
    }
    // The near and far planes hold the whole scene, wherever the target has been moved.
    let radius = if lo.cmple(hi).all() && lo.is_finite() && hi.is_finite() {
        let centre = (lo + hi) * 0.5;
        (hi - lo).length() * 0.5 + (orbit.target - centre).length()
    } else {
        1.0
    };
    let (znear, zfar) = orbit.clip_planes(radius.max(1e-4));
    LookAt {
        eye: orbit.eye(),
        target: orbit.target,
        up: Vec3::Y,
        yfov: orbit.yfov,
        znear,
        zfar,
    }
    .view(aspect)
}

/// `sinew-render`'s renderer on the window's device, and the current asset's materials.
pub struct SceneRenderer {
    renderer: Renderer,
    materials: Materials,
}

/// What to draw besides the meshes.
#[derive(Clone, Copy, Debug, Default)]
pub struct Overlays {
    /// Lines from each joint to its parent.
    pub skeleton: bool,
    /// The skinned bounds boxes.
    pub bounds: bool,
}

impl SceneRenderer {
    /// A renderer drawing into `format` textures with `samples` samples a pixel, and the
    /// materials of `scene`'s asset. Returns the material warnings too (a texture that did
    /// not decode is drawn without it).
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        format: wgpu::TextureFormat,
        samples: u32,
    ) -> (Self, Vec<String>) {
        let renderer = Renderer::new(device, queue, format, samples);
        let materials = renderer.materials(&scene.asset);
        let warnings = materials.warnings.clone();
        (
            Self {
                renderer,
                materials,
            },
            warnings,
        )
    }

    /// The materials of a newly loaded asset; returns their warnings.
    pub fn set_scene(&mut self, scene: &Scene) -> Vec<String> {
        self.materials = self.renderer.materials(&scene.asset);
        self.materials.warnings.clone()
    }

    /// Records the scene's draw into `encoder`: the whole `target` (`size` pixels) cleared,
    /// the scene drawn into its left `viewport.0 × viewport.1` pixels.
    ///
    /// The GPU skinning system submitted its dispatches on the same queue in
    /// `Scene::update`, before this encoder is submitted, so the draw reads this frame's
    /// vertices.
    ///
    /// # Errors
    /// A GPU batch the renderer cannot address, as text.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        viewport: (u32, u32),
        scene: &Scene,
        view: View,
        overlays: Overlays,
    ) -> Result<(), String> {
        let world = &scene.world;
        let materials = &scene.asset.materials;
        let (draws, batches) = match (scene.skinning, scene.gpu()) {
            (Skinning::Gpu, Some(gpu)) => {
                let options = GatherOptions {
                    replaced: None,
                    skip_gpu_skinned: true,
                };
                (
                    gather_with(world, materials, &options),
                    gpu_batches(gpu, world),
                )
            }
            _ => (gather(world, materials), Vec::new()),
        };
        let mut lines = Vec::new();
        if overlays.skeleton {
            lines.extend(skeleton_lines(world));
        }
        if overlays.bounds {
            lines.extend(bounds_lines(world));
        }
        let frame = Frame {
            draws: &draws,
            batches: &batches,
            lines: &lines,
            ..Frame::new(view, &self.materials)
        };
        let rectangle = sinew_render::Viewport {
            x: 0,
            y: 0,
            width: viewport.0,
            height: viewport.1,
        };
        self.renderer
            .render_viewport(encoder, target, size, rectangle, &frame)
            .map_err(|e| format!("draw: {e}"))
    }
}
