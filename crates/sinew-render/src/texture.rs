//! Base colour textures: a glTF image decoded within bounds (a hostile header cannot make the
//! decoder allocate gigabytes), uploaded as sRGB with its glTF sampler.

use sinew_gltf::GltfAsset;
use sinew_scene::ImageSource;

use crate::wgpu;

/// The largest texture image decoded: 8,192 pixels a side, 256 MiB of decoder memory.
const MAX_IMAGE_SIDE: u32 = 8192;
const MAX_IMAGE_BYTES: u64 = 256 << 20;

/// Decodes `textures[index]`'s image and uploads it with the glTF sampler's filters and
/// wrapping (§3.8.4; no mipmaps, so minification filters use their base level).
pub(crate) fn load_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    asset: &GltfAsset,
    index: usize,
    max_size: u32,
) -> Result<(wgpu::TextureView, wgpu::Sampler), String> {
    let texture = &asset.textures[index];
    let source = texture
        .source
        .ok_or_else(|| format!("textures[{index}] has no source image"))?;
    let image = asset
        .images
        .get(source)
        .ok_or_else(|| format!("textures[{index}]: no images[{source}]"))?;
    let bytes = match &image.source {
        ImageSource::Bytes(bytes) => bytes,
        ImageSource::Uri(uri) => return Err(format!("images[{source}] ({uri}) was not loaded")),
    };
    let mut decoded = decode_image(bytes, source)?;
    if decoded.width() > max_size || decoded.height() > max_size {
        let scale = max_size as f32 / decoded.width().max(decoded.height()) as f32;
        let (w, h) = (
            ((decoded.width() as f32 * scale) as u32).max(1),
            ((decoded.height() as f32 * scale) as u32).max(1),
        );
        decoded = image::imageops::resize(&decoded, w, h, image::imageops::FilterType::Triangle);
    }
    let view = upload_texture(device, queue, &decoded);
    let sampler = asset
        .samplers
        .get(texture.sampler.unwrap_or(usize::MAX))
        .copied()
        .unwrap_or_default();
    let address = |wrap: u32| match wrap {
        33071 => wgpu::AddressMode::ClampToEdge,
        33648 => wgpu::AddressMode::MirrorRepeat,
        _ => wgpu::AddressMode::Repeat,
    };
    // 9728 NEAREST and the NEAREST_MIPMAP_* minifications sample the nearest texel.
    let filter = |f: Option<u32>| match f {
        Some(9728 | 9984 | 9986) => wgpu::FilterMode::Nearest,
        _ => wgpu::FilterMode::Linear,
    };
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("base colour"),
        address_mode_u: address(sampler.wrap_s),
        address_mode_v: address(sampler.wrap_t),
        mag_filter: filter(sampler.mag_filter),
        min_filter: filter(sampler.min_filter),
        ..Default::default()
    });
    Ok((view, sampler))
}

/// Decodes `images[source]`'s bytes to RGBA8, within [`MAX_IMAGE_SIDE`] and
/// [`MAX_IMAGE_BYTES`]: a hostile header cannot make the decoder allocate gigabytes.
fn decode_image(bytes: &[u8], source: usize) -> Result<image::RgbaImage, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("images[{source}]: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_BYTES);
    reader.limits(limits);
    Ok(reader
        .decode()
        .map_err(|e| format!("images[{source}]: {e}"))?
        .to_rgba8())
}

/// An sRGB RGBA8 texture holding `image`.
pub(crate) fn upload_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    image: &image::RgbaImage,
) -> wgpu::TextureView {
    let size = wgpu::Extent3d {
        width: image.width(),
        height: image.height(),
        depth_or_array_layers: 1,
    };
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("base colour"),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        // glTF base colour textures are sRGB (§3.9.2).
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        image.as_raw(),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * image.width()),
            rows_per_image: Some(image.height()),
        },
        size,
    );
    texture.create_view(&Default::default())
}

#[cfg(test)]
mod tests {
    use super::*;
    /// CRC-32 (ISO-HDLC, as PNG chunks use), bit by bit: enough for a test.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// A 2×2 PNG, and the same with its header claiming `width`×`height` (CRC fixed).
    fn png(size: Option<(u32, u32)>) -> Vec<u8> {
        let mut bytes = Vec::new();
        image::RgbaImage::from_pixel(2, 2, image::Rgba([200, 100, 50, 255]))
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        if let Some((w, h)) = size {
            // Signature (8), IHDR length (4), "IHDR" (4), width, height, …, CRC over type + data.
            bytes[16..20].copy_from_slice(&w.to_be_bytes());
            bytes[20..24].copy_from_slice(&h.to_be_bytes());
            let crc = crc32(&bytes[12..29]);
            bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        }
        bytes
    }

    #[test]
    fn images_decode_within_bounds() {
        let small = decode_image(&png(None), 0).unwrap();
        assert_eq!(small.dimensions(), (2, 2));
        assert_eq!(small.get_pixel(1, 1).0, [200, 100, 50, 255]);
        // A header claiming 100,000 × 100,000 pixels (40 GB of RGBA) is refused before any
        // allocation, with the image named.
        let huge = decode_image(&png(Some((100_000, 100_000))), 3).unwrap_err();
        assert!(
            huge.starts_with("images[3]: ") && huge.contains("limit"),
            "{huge}"
        );
        let not_an_image = decode_image(b"definitely not a PNG", 1).unwrap_err();
        assert!(not_an_image.starts_with("images[1]: "), "{not_an_image}");
    }
}
