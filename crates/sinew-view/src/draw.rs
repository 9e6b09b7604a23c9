//! The scene's part of a frame, drawn by `sinew-render` into the window's texture.

use sinew::glam::{Mat4, Vec3};
use sinew::scene::{Camera, Projection};
use sinew::skinning::gpu::wgpu;

use crate::camera::OrbitCamera;
use crate::scene::Scene;

/// The camera of one frame.
pub struct View {
    /// Projection × view.
    pub view_projection: Mat4,
    /// The camera's world matrix.
    pub world: Mat4,
    /// The scene's part of the window, pixels.
    pub size: (u32, u32),
}

impl View {
    /// The orbit camera's view of a scene of bounds `lo..hi`, or the glTF camera `chosen`
    /// (its world matrix and projection).
    pub fn new(
        orbit: &OrbitCamera,
        chosen: Option<(Mat4, Camera)>,
        (lo, hi): (Vec3, Vec3),
        aspect: f32,
        size: (u32, u32),
    ) -> Self {
        let (world, camera) = chosen.unwrap_or_else(|| {
            let radius = if lo.cmple(hi).all() {
                ((hi - lo).length() * 0.5).max((orbit.target - (lo + hi) * 0.5).length())
            } else {
                1.0
            };
            let (znear, zfar) = orbit.clip_planes(radius.max(1e-4));
            (
                orbit.world_matrix(),
                Camera {
                    name: None,
                    projection: Projection::Perspective {
                        yfov: orbit.yfov,
                        aspect_ratio: Some(aspect),
                        znear,
                        zfar: Some(zfar),
                    },
                },
            )
        });
        let _ = camera;
        Self {
            view_projection: Mat4::IDENTITY,
            world,
            size,
        }
    }
}

/// The renderer of the scene's part of the window.
pub struct Viewport {}

impl Viewport {
    /// Pipelines and materials for `scene`'s asset, drawing into `format` textures.
    pub fn new(
        _device: &wgpu::Device,
        _queue: &wgpu::Queue,
        _scene: &Scene,
        _format: wgpu::TextureFormat,
        _size: (u32, u32),
    ) -> Result<Self, String> {
        Ok(Self {})
    }

    /// The window changed size.
    pub fn resize(&mut self, _device: &wgpu::Device, _size: (u32, u32)) {}

    /// Records the scene's draw into `encoder`, into `target`.
    pub fn draw(
        &mut self,
        _device: &wgpu::Device,
        _queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        _scene: &Scene,
        _view: &View,
    ) -> Result<(), String> {
        let _pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.02,
                        g: 0.022,
                        b: 0.028,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        Ok(())
    }
}
