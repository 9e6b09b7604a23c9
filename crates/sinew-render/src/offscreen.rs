//! [`Offscreen`]: a colour texture of the renderer's format and its read-back buffer, for
//! pictures (`sinew render`, tests) rather than a window.

use crate::{wgpu, Frame, RenderError, Renderer, Viewport};

/// An offscreen target of one size, read back into an [`image::RgbaImage`] after each
/// [`Renderer::render_image`].
pub struct Offscreen {
    size: (u32, u32),
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    /// The picture read back, `row` bytes a line (the copy's alignment).
    staging: wgpu::Buffer,
    row: u32,
}

impl Offscreen {
    /// A `size` target for `renderer`, whose format must be 4 bytes a pixel of RGBA or BGRA
    /// (the read-back gives RGBA).
    ///
    /// # Errors
    /// [`RenderError::Unsupported`] when a side is 0 or more than the device's largest
    /// texture, or the renderer's format is not RGBA8 / BGRA8.
    pub fn new(renderer: &Renderer, size: (u32, u32)) -> Result<Self, RenderError> {
        let device = renderer.device();
        let max = device.limits().max_texture_dimension_2d;
        if size.0 == 0 || size.1 == 0 || size.0 > max || size.1 > max {
            return Err(RenderError::Unsupported(format!(
                "{}x{} is larger than this device's {max}-pixel textures (or empty)",
                size.0, size.1
            )));
        }
        if swizzle(renderer.format()).is_none() {
            return Err(RenderError::Unsupported(format!(
                "offscreen pictures need an RGBA8 or BGRA8 format, not {:?}",
                renderer.format()
            )));
        }
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: renderer.format(),
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let row = (4 * size.0).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("offscreen read-back"),
            size: u64::from(row) * u64::from(size.1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            size,
            view: texture.create_view(&Default::default()),
            texture,
            staging,
            row,
        })
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }
}

/// Whether the format's bytes are RGBA (`Some(false)`) or BGRA (`Some(true)`).
fn swizzle(format: wgpu::TextureFormat) -> Option<bool> {
    use wgpu::TextureFormat as F;
    match format {
        F::Rgba8Unorm | F::Rgba8UnormSrgb => Some(false),
        F::Bgra8Unorm | F::Bgra8UnormSrgb => Some(true),
        _ => None,
    }
}

impl Renderer {
    /// Draws `frame` into `offscreen`, submits, waits and reads the picture back.
    ///
    /// # Errors
    /// As [`render`](Self::render), [`check`](Self::check), and a failed read-back.
    pub fn render_image(
        &mut self,
        offscreen: &Offscreen,
        frame: &Frame,
    ) -> Result<image::RgbaImage, RenderError> {
        let (width, height) = offscreen.size;
        let whole = Viewport {
            x: 0,
            y: 0,
            width,
            height,
        };
        self.render_image_viewport(offscreen, whole, frame)
    }

    /// [`render_image`](Self::render_image) with the frame drawn into `viewport` only (see
    /// [`render_viewport`](Self::render_viewport)).
    ///
    /// # Errors
    /// As [`render_image`](Self::render_image).
    pub fn render_image_viewport(
        &mut self,
        offscreen: &Offscreen,
        viewport: Viewport,
        frame: &Frame,
    ) -> Result<image::RgbaImage, RenderError> {
        let ((width, height), row) = (offscreen.size, offscreen.row);
        let mut encoder = self.device().create_command_encoder(&Default::default());
        self.render_viewport(
            &mut encoder,
            &offscreen.view,
            offscreen.size,
            viewport,
            frame,
        )?;
        encoder.copy_texture_to_buffer(
            offscreen.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &offscreen.staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(height),
                },
            },
            offscreen.texture.size(),
        );
        self.queue().submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        offscreen
            .staging
            .map_async(wgpu::MapMode::Read, .., move |r| {
                let _ = tx.send(r);
            });
        self.device()
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Device(e.to_string()))?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                return Err(RenderError::Device(format!(
                    "reading the picture back: {e}"
                )))
            }
            Err(_) => {
                return Err(RenderError::Device(
                    "reading the picture back never completed".into(),
                ))
            }
        }
        let bgra = swizzle(self.format()) == Some(true);
        let mut picture = image::RgbaImage::new(width, height);
        {
            let mapped = offscreen
                .staging
                .get_mapped_range(..)
                .map_err(|e| RenderError::Device(e.to_string()))?;
            for (y, line) in mapped.chunks_exact(row as usize).enumerate() {
                for (x, px) in line[..4 * width as usize].chunks_exact(4).enumerate() {
                    let rgba = match bgra {
                        true => [px[2], px[1], px[0], px[3]],
                        false => [px[0], px[1], px[2], px[3]],
                    };
                    picture.put_pixel(x as u32, y as u32, image::Rgba(rgba));
                }
            }
        }
        offscreen.staging.unmap();
        self.check()?;
        Ok(picture)
    }
}
