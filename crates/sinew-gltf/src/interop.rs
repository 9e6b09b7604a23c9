//! A document already parsed by the [`gltf`] crate, handed to sinew's loader (feature `gltf`).
//!
//! The `gltf` crate keeps the document as typed JSON ([`gltf::json::Root`]) and the GLB's BIN
//! chunk as bytes. sinew writes the typed JSON back out with `serde_json` and runs it through
//! the very code [`GltfAsset::from_slice`] runs after splitting a GLB: the same validation,
//! decoding, limits and element paths in errors. With the `gltf` crate's `extensions` feature
//! (which this feature turns on) extensions it does not model itself are kept as raw JSON, so
//! `KHR_texture_transform`, `KHR_materials_unlit` and the rest reach sinew as written.
//!
//! What is not read twice: the file, the GLB container and, through
//! [`GltfAsset::from_imported`], the buffers. What is: the JSON, written as text from the
//! typed document and parsed again (about half of `from_slice`'s time once more: measured in
//! `docs/ARCHITECTURE.md`, "Why the loader reads the JSON itself").

use std::collections::HashMap;
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::source::{self, Fetcher, Uri};
use crate::{load, GltfAsset, LoadOptions, Resolver};

impl GltfAsset {
    /// Decodes a document the [`gltf`] crate has parsed ([`gltf::Gltf::from_slice`] or
    /// [`gltf::Gltf::open`]), through the same validation and decoding as
    /// [`GltfAsset::from_slice`]; `gltf.blob` is the GLB's BIN chunk. External buffers and
    /// images are read through [`LoadOptions::resolver`] or from [`LoadOptions::base_dir`], as
    /// for `from_slice`.
    ///
    /// ```
    /// use sinew_gltf::{GltfAsset, LoadOptions};
    ///
    /// let glb = sinew_gltf::demo::demo_glb();
    /// let parsed = gltf::Gltf::from_slice(&glb)?;          // the engine's own parse
    /// let asset = GltfAsset::from_gltf(&parsed, &LoadOptions::default())?;
    /// let direct = GltfAsset::from_slice(&glb, &LoadOptions::default())?;
    /// assert_eq!(asset.nodes, direct.nodes);
    /// assert_eq!(asset.meshes, direct.meshes);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_gltf(gltf: &gltf::Gltf, options: &LoadOptions) -> Result<Self> {
        Self::from_document(&gltf.document, gltf.blob.as_deref(), options)
    }

    /// [`GltfAsset::from_gltf`] from the parts: a [`gltf::Document`] (for instance the one
    /// `gltf::import` returns) and the GLB's BIN chunk, if the document came from a GLB.
    /// Buffers with a `uri` are read as [`GltfAsset::from_slice`] reads them (a `data:` URI
    /// decoded, a file through [`LoadOptions::resolver`] or [`LoadOptions::base_dir`]).
    pub fn from_document(
        document: &gltf::Document,
        blob: Option<&[u8]>,
        options: &LoadOptions,
    ) -> Result<Self> {
        let json = serde_json::to_vec(document.as_json())
            .map_err(|e| Error::Json(format!("writing the gltf crate's document: {e}")))?;
        let fetcher = match (&options.resolver, &options.base_dir) {
            (Some(r), _) => Fetcher::Custom(r.clone()),
            (None, Some(dir)) => Fetcher::Dir(dir.clone()),
            (None, None) => Fetcher::None,
        };
        let container = source::Container {
            json: &json,
            bin: blob,
        };
        load::load_container(container, options, &fetcher)
    }

    /// [`GltfAsset::from_document`] with the buffers already read, as `gltf::import` returns
    /// them (`let (document, buffers, _) = gltf::import(path)?`): `buffers[i]` is the data of
    /// the document's buffer `i`, so no buffer is read from disk again. The GLB's BIN chunk is
    /// the data of the buffer without a `uri`; buffers with a `data:` URI are decoded again
    /// (that is cheap next to everything else); images are read as `from_slice` reads them.
    ///
    /// ```
    /// use sinew_gltf::{GltfAsset, LoadOptions};
    ///
    /// let glb = sinew_gltf::demo::demo_glb();
    /// let (document, buffers, _images) = gltf::import_slice(&glb)?; // the engine's own import
    /// let asset = GltfAsset::from_imported(&document, &buffers, &LoadOptions::default())?;
    /// assert_eq!(asset.skins, GltfAsset::demo().skins);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    /// As [`GltfAsset::from_slice`]; a buffer the slice does not hold is `buffers[i]: …`.
    pub fn from_imported<B>(
        document: &gltf::Document,
        buffers: &[B],
        options: &LoadOptions,
    ) -> Result<Self>
    where
        B: std::ops::Deref<Target = [u8]>,
    {
        let mut blob = None;
        // Resolved path → data, for the buffers with a file URI.
        let mut files: HashMap<String, Arc<[u8]>> = HashMap::new();
        for buffer in document.buffers() {
            let i = buffer.index();
            let data = buffers.get(i).ok_or_else(|| {
                Error::invalid(
                    format!("buffers[{i}]"),
                    format!("no data given (buffers has {} elements)", buffers.len()),
                )
            })?;
            match buffer.source() {
                gltf::buffer::Source::Bin => blob = Some(&data[..]),
                gltf::buffer::Source::Uri(uri) => {
                    // The key the loader asks for: the URI percent-decoded and checked.
                    if let Ok(Uri::Path(path)) = source::parse_uri(uri, options.allow_outside_paths)
                    {
                        files.entry(path).or_insert_with(|| Arc::from(&data[..]));
                    }
                }
            }
        }
        // Everything else (images) as `from_slice` would fetch it.
        let fallback = match (&options.resolver, &options.base_dir) {
            (Some(r), _) => Fetcher::Custom(r.clone()),
            (None, Some(dir)) => Fetcher::Dir(dir.clone()),
            (None, None) => Fetcher::None,
        };
        let cap = options.max_file_bytes;
        let resolver: Resolver = Arc::new(move |path: &str| match files.get(path) {
            Some(data) => Ok(data.to_vec()),
            None => fallback.fetch(path, cap, false),
        });
        let options = LoadOptions {
            resolver: Some(resolver),
            ..options.clone()
        };
        Self::from_document(document, blob, &options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error from the `gltf` path names the element as `from_slice` does.
    #[test]
    fn errors_name_the_element_on_both_paths() {
        // Accepted by the gltf crate's parse (it checks indices, not byte ranges), refused by
        // sinew: a 12-byte VEC3 in an 8-byte buffer view.
        let json = r#"{
          "asset": {"version": "2.0"},
          "buffers": [{"byteLength": 8,
            "uri": "data:application/octet-stream;base64,AAAAAAAAAAA="}],
          "bufferViews": [{"buffer": 0, "byteLength": 8}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3",
            "min": [0, 0, 0], "max": [0, 0, 0]}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
          "nodes": [{"mesh": 0}]
        }"#;
        let direct = GltfAsset::from_slice(json.as_bytes(), &LoadOptions::default()).unwrap_err();
        let parsed = gltf::Gltf::from_slice(json.as_bytes()).expect("the gltf crate accepts it");
        let through = GltfAsset::from_gltf(&parsed, &LoadOptions::default()).unwrap_err();
        assert_eq!(direct.to_string(), through.to_string());
        assert!(
            through
                .element_path()
                .is_some_and(|p| p.starts_with("accessors[0]")),
            "{through}"
        );
    }

    /// The GLB's BIN chunk comes from `Gltf::blob`: without it the buffer has no data.
    #[test]
    fn the_blob_is_the_bin_chunk() {
        let glb = crate::demo::demo_glb();
        let parsed = gltf::Gltf::from_slice(&glb).unwrap();
        assert!(parsed.blob.is_some());
        GltfAsset::from_gltf(&parsed, &LoadOptions::default()).unwrap();
        let err =
            GltfAsset::from_document(&parsed.document, None, &LoadOptions::default()).unwrap_err();
        assert_eq!(err.element_path(), Some("buffers[0]"), "{err}");
    }

    /// Extensions the gltf crate models only behind features of its own (here
    /// `KHR_texture_transform`, `KHR_materials_unlit`) reach the loader as written.
    #[test]
    fn extensions_the_gltf_crate_does_not_model_are_kept() {
        let json = r#"{
          "asset": {"version": "2.0"},
          "extensionsUsed": ["KHR_texture_transform", "KHR_materials_unlit"],
          "images": [{"uri": "data:image/png;base64,AA=="}],
          "textures": [{"source": 0}],
          "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0,
            "extensions": {"KHR_texture_transform":
              {"offset": [0.5, 0.25], "rotation": 0.125, "scale": [2, 3]}}}},
            "extensions": {"KHR_materials_unlit": {}}}]
        }"#;
        let direct = GltfAsset::from_slice(json.as_bytes(), &LoadOptions::default()).unwrap();
        let parsed = gltf::Gltf::from_slice(json.as_bytes()).unwrap();
        let through = GltfAsset::from_gltf(&parsed, &LoadOptions::default()).unwrap();
        let transform = direct.materials[0]
            .base_color_texture
            .and_then(|t| t.transform)
            .expect("the transform is read from the original JSON");
        assert_eq!(transform.rotation, 0.125);
        assert!(direct.materials[0].unlit);
        assert_eq!(direct.materials, through.materials);
    }

    /// `from_imported` serves a buffer's file URI from the data given, percent-encoded
    /// name and all, without touching the disk.
    #[test]
    fn imported_buffers_are_not_read_again() {
        let json = r#"{
          "asset": {"version": "2.0"},
          "buffers": [{"byteLength": 36, "uri": "not%20on%20disk.bin"}],
          "bufferViews": [{"buffer": 0, "byteLength": 36}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
            "min": [0, 0, 0], "max": [1, 1, 0]}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
          "nodes": [{"mesh": 0}]
        }"#;
        let positions: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let data: Vec<u8> = positions.iter().flat_map(|f| f.to_le_bytes()).collect();
        let parsed = gltf::Gltf::from_slice(json.as_bytes()).unwrap();
        let options = LoadOptions {
            base_dir: Some("/nonexistent-sinew-folder".into()),
            ..LoadOptions::default()
        };
        assert!(
            GltfAsset::from_gltf(&parsed, &options).is_err(),
            "not on disk"
        );
        let asset = GltfAsset::from_imported(&parsed.document, &[data], &options).unwrap();
        assert_eq!(asset.meshes[0].primitives[0].positions[2], [0.0, 1.0, 0.0]);
    }
}
