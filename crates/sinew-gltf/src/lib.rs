//! # sinew-gltf
//!
//! sinew's glTF 2.0 loader. It decodes a `.gltf` or `.glb` file once into a [`GltfAsset`]
//! — validated, with every accessor decoded into the typed arrays of [`sinew_scene`] — and
//! spawns its scenes into a [`hecs::World`] as one entity per node, as often as you like:
//! every instance shares the asset's meshes, skins and animation clips through `Arc`.
//!
//! ```
//! use sinew_gltf::{GltfAsset, LoadOptions};
//! use sinew_scene::{GlobalTransform, MeshBinding, Name};
//!
//! // A triangle in an inline glTF, translated by (0, 2, 0).
//! let gltf = r#"{
//!   "asset": {"version": "2.0"},
//!   "buffers": [{"byteLength": 36,
//!     "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}],
//!   "bufferViews": [{"buffer": 0, "byteLength": 36}],
//!   "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
//!   "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
//!   "nodes": [{"name": "tri", "mesh": 0, "translation": [0, 2, 0]}],
//!   "scenes": [{"nodes": [0]}]
//! }"#;
//! let asset = GltfAsset::from_slice(gltf.as_bytes(), &LoadOptions::default())?;
//! assert_eq!(asset.meshes[0].primitives[0].positions[1], [1.0, 0.0, 0.0]);
//!
//! let mut world = hecs::World::new();
//! let instance = asset.spawn(&mut world)?;
//! let entity = instance.entity(0).unwrap();
//! assert_eq!(world.get::<&Name>(entity)?.0, "tri");
//! assert_eq!(world.get::<&GlobalTransform>(entity)?.0.translation().y, 2.0);
//! assert!(world.get::<&MeshBinding>(entity).is_ok());
//!
//! // The built-in demo asset loads the same way.
//! let demo = GltfAsset::demo();
//! assert!(!demo.nodes.is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! With the cargo feature `gltf`, a document already parsed by the [`gltf`](https://docs.rs/gltf)
//! crate goes through the same loader: `GltfAsset::from_gltf(&gltf::Gltf, &LoadOptions)`,
//! `GltfAsset::from_document` and, with the buffers `gltf::import` read,
//! `GltfAsset::from_imported`.
//!
//! ## What is checked
//!
//! Before anything is spawned: the GLB container's lengths; every index; every buffer view
//! and accessor byte range (overflow-checked, before allocating); strides; accessor
//! component and element types per attribute semantic and animation path; sparse indices
//! (strictly increasing, below `count`); index values below the vertex count; the node graph
//! being a forest; skins' inverse bind matrix counts; animation inputs (finite, strictly
//! increasing) and output counts. A failure is an [`Error`] whose message starts with the
//! element path (`accessors[3].sparse.indices: …`). Files are read with a size cap; URIs are
//! percent-decoded and confined to the asset's folder unless
//! [`LoadOptions::allow_outside_paths`]. Problems that do not prevent a correct load
//! (a missing image file, an unsupported but optional extension) are strings in
//! [`GltfAsset::warnings`].
//!
//! Work stays proportional to the file: JSON is parsed with `serde_json`'s 128-level
//! recursion limit (deeper nesting is an error, not a stack overflow); every walk of the node
//! graph is iterative; decoded data is charged to [`LoadOptions::max_decoded_bytes`]; a file
//! or buffer view named by many buffers or images is read and held once; the spawn plan of a
//! scene is built on first use. The document's shape is bounded too — nodes, hierarchy depth,
//! joints per skin, keyframes per sampler, morph targets per primitive, image pixels (the
//! `max_*` fields of [`LoadOptions`]) — and an exceeded limit is an [`Error`] naming the
//! element and the field to raise:
//!
//! ```
//! use sinew_gltf::{GltfAsset, LoadOptions};
//!
//! let chain = r#"{"asset": {"version": "2.0"},
//!   "nodes": [{"children": [1]}, {"children": [2]}, {}]}"#;
//! let tight = LoadOptions { max_hierarchy_depth: 2, ..LoadOptions::default() };
//! let e = GltfAsset::from_slice(chain.as_bytes(), &tight).unwrap_err();
//! assert_eq!(e.element_path(), Some("nodes[2]"));
//! assert!(e.to_string().contains("LoadOptions::max_hierarchy_depth"));
//! assert!(GltfAsset::from_slice(chain.as_bytes(), &LoadOptions::default()).is_ok());
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod accessor;
pub mod demo;
mod error;
#[cfg(feature = "gltf")]
mod interop;
mod json;
mod limits;
mod load;
mod markers;
mod source;
mod spawn;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Mat4;
use hecs::World;
use sinew_scene::{
    AnimationClip, Camera, Image, Light, Material, Mesh, Sampler, SceneInstance, Skin, Texture,
    Transform,
};

pub use error::{Error, Result};
pub use load::SUPPORTED_EXTENSIONS;
pub use source::Resolver;
pub use spawn::Placement;

/// How a file is loaded.
#[derive(Clone)]
pub struct LoadOptions {
    /// Fetches external resources (`.bin` buffers, image files) by relative URI. When `None`,
    /// [`GltfAsset::from_path`] reads files next to the asset and [`GltfAsset::from_slice`]
    /// reads from [`LoadOptions::base_dir`] if set, else has no external access.
    pub resolver: Option<Resolver>,
    /// Folder that relative URIs are resolved against by [`GltfAsset::from_slice`] when there
    /// is no resolver.
    pub base_dir: Option<PathBuf>,
    /// Allow URIs that are absolute, `file:`, or escape the asset's folder with `..`
    /// (refused by default: a downloaded asset must not read `/etc/passwd`).
    pub allow_outside_paths: bool,
    /// Largest file (asset, buffer or image) the loader reads, and the most bytes
    /// [`GltfAsset::from_slice`] accepts. Default 1 GiB.
    pub max_file_bytes: u64,
    /// Most bytes of decoded vertex, index and keyframe data the loader may allocate.
    /// `None` (the default) allows 64 MiB plus 32 times the size of the file's JSON and
    /// buffers, which every valid file fits in unless it declares huge zero-filled accessors.
    pub max_decoded_bytes: Option<u64>,
    /// Most nodes a document may have (`nodes`). Default 1,048,576 (2²⁰), far above the few
    /// thousand of a large character or level chunk.
    pub max_nodes: usize,
    /// Deepest node hierarchy, a root being at depth 1. Default 1,024: skeletons are tens of
    /// joints deep, and engines that walk hierarchies recursively need a bound.
    pub max_hierarchy_depth: usize,
    /// Most joints one skin may list (`skins[i].joints`). Default 65,536, the most that 16-bit
    /// `JOINTS_n` values can address.
    pub max_joints_per_skin: usize,
    /// Most keyframes of one animation sampler (the count of its `input` accessor). Default
    /// 1,048,576 (2²⁰): over 9 hours of keys at 30 per second.
    pub max_keyframes: usize,
    /// Most morph targets of one primitive (`targets`). Default 1,024 (facial rigs use tens to
    /// a few hundred).
    pub max_morph_targets: usize,
    /// Largest image, in pixels (width × height as its PNG, JPEG, WebP, KTX2, … header declares,
    /// read without decoding). Default 268,435,456 (16,384²), the largest 2D texture of
    /// common GPUs.
    pub max_image_pixels: u64,
    /// Read external image files into [`sinew_scene::ImageSource::Bytes`] (default `true`);
    /// when `false` they stay [`sinew_scene::ImageSource::Uri`].
    pub load_images: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            resolver: None,
            base_dir: None,
            allow_outside_paths: false,
            max_file_bytes: 1 << 30,
            max_decoded_bytes: None,
            max_nodes: 1 << 20,
            max_hierarchy_depth: 1024,
            max_joints_per_skin: 1 << 16,
            max_keyframes: 1 << 20,
            max_morph_targets: 1024,
            max_image_pixels: 1 << 28,
            load_images: true,
        }
    }
}

impl std::fmt::Debug for LoadOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadOptions")
            .field("resolver", &self.resolver.as_ref().map(|_| "<fn>"))
            .field("base_dir", &self.base_dir)
            .field("allow_outside_paths", &self.allow_outside_paths)
            .field("max_file_bytes", &self.max_file_bytes)
            .field("max_decoded_bytes", &self.max_decoded_bytes)
            .field("max_nodes", &self.max_nodes)
            .field("max_hierarchy_depth", &self.max_hierarchy_depth)
            .field("max_joints_per_skin", &self.max_joints_per_skin)
            .field("max_keyframes", &self.max_keyframes)
            .field("max_morph_targets", &self.max_morph_targets)
            .field("max_image_pixels", &self.max_image_pixels)
            .field("load_images", &self.load_images)
            .finish()
    }
}

/// A glTF node as decoded (glTF `nodes[i]`).
#[derive(Clone, Debug, PartialEq)]
pub struct NodeDesc {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// The local transform: the node's TRS, or its `matrix` decomposed.
    pub transform: Transform,
    /// The node's `matrix`, kept exactly, when it has one and no animation targets its
    /// translation, rotation or scale (an animated matrix node is decomposed into
    /// [`NodeDesc::transform`] with a warning, as the spec forbids it).
    pub matrix: Option<Mat4>,
    /// Child node indices, in glTF order.
    pub children: Vec<usize>,
    /// The parent node index (the graph is checked to be a forest).
    pub parent: Option<usize>,
    /// Index into [`GltfAsset::meshes`].
    pub mesh: Option<usize>,
    /// Index into [`GltfAsset::skins`].
    pub skin: Option<usize>,
    /// Index into [`GltfAsset::cameras`].
    pub camera: Option<usize>,
    /// Index into [`GltfAsset::lights`] (`KHR_lights_punctual`).
    pub light: Option<usize>,
    /// The node's own morph target weights (`node.weights`), overriding the mesh's.
    pub weights: Option<Vec<f32>>,
}

/// A glTF scene (`scenes[i]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneDesc {
    /// The glTF `name`, if any.
    pub name: Option<String>,
    /// Root node indices, in glTF order.
    pub nodes: Vec<usize>,
}

/// A decoded, validated glTF file, ready to spawn any number of times.
///
/// Decoding happens once; the asset is cheap to share (meshes, skins and clips are `Arc`s,
/// and every spawned instance points at the same data).
#[derive(Clone, Debug)]
pub struct GltfAsset {
    /// Every node of the document.
    pub nodes: Vec<NodeDesc>,
    /// Every scene.
    pub scenes: Vec<SceneDesc>,
    /// The scene [`GltfAsset::spawn`] uses: glTF `scene`, else scene 0, else none.
    pub default_scene: Option<usize>,
    /// Meshes with decoded vertex streams.
    pub meshes: Vec<Arc<Mesh>>,
    /// Skins.
    pub skins: Vec<Arc<Skin>>,
    /// Animation clips (rotation keys normalized; shared inputs decoded once per clip).
    pub animations: Arc<[Arc<AnimationClip>]>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Textures.
    pub textures: Vec<Texture>,
    /// Texture samplers.
    pub samplers: Vec<Sampler>,
    /// Images (not decoded).
    pub images: Vec<Image>,
    /// Cameras.
    pub cameras: Vec<Camera>,
    /// Punctual lights (`KHR_lights_punctual`).
    pub lights: Vec<Light>,
    /// What was accepted but is worth knowing (missing images, unsupported optional
    /// extensions, out-of-scene joints, …), each starting with the element path.
    pub warnings: Vec<String>,
    plans: Vec<std::sync::OnceLock<Arc<spawn::Plan>>>,
    loose_plan: Arc<spawn::Plan>,
}

impl GltfAsset {
    /// Loads a `.gltf` or `.glb` file with default options; external files are read from
    /// the file's folder.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self> {
        Self::from_path_with(path, &LoadOptions::default())
    }

    /// Loads a `.gltf` or `.glb` file. Without [`LoadOptions::resolver`], external files are
    /// read from the file's folder.
    pub fn from_path_with(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Self> {
        let path = path.as_ref();
        let bytes = source::read_capped(path, options.max_file_bytes, false).map_err(|m| {
            match std::fs::metadata(path) {
                Err(e) => Error::Io {
                    path: path.display().to_string(),
                    source: e,
                },
                Ok(_) => Error::invalid(path.display().to_string(), m),
            }
        })?;
        let fetcher = match &options.resolver {
            Some(r) => source::Fetcher::Custom(r.clone()),
            None => source::Fetcher::Dir(path.parent().map(Path::to_path_buf).unwrap_or_default()),
        };
        load::load(&bytes, options, &fetcher)
    }

    /// Loads glTF JSON or GLB bytes. External resources go through
    /// [`LoadOptions::resolver`] (or [`LoadOptions::base_dir`]).
    pub fn from_slice(bytes: &[u8], options: &LoadOptions) -> Result<Self> {
        limits::check_input(bytes.len(), options)?;
        let fetcher = match (&options.resolver, &options.base_dir) {
            (Some(r), _) => source::Fetcher::Custom(r.clone()),
            (None, Some(dir)) => source::Fetcher::Dir(dir.clone()),
            (None, None) => source::Fetcher::None,
        };
        load::load(bytes, options, &fetcher)
    }

    /// The built-in demo asset (generated by [`demo::demo_glb`]).
    pub fn demo() -> Self {
        Self::from_slice(&demo::demo_glb(), &LoadOptions::default())
            .expect("the built-in demo asset is valid")
    }

    /// Spawns the default scene (when the document has no scenes: every root node) and
    /// returns the instance: its root entities and the node index → entity map.
    ///
    /// Each node becomes one entity with [`Name`](sinew_scene::Name) (empty for unnamed nodes),
    /// [`Transform`], [`GlobalTransform`](sinew_scene::GlobalTransform) (rest-pose world
    /// matrix), [`GltfNode`](sinew_scene::GltfNode), and as applicable
    /// [`LocalMatrix`](sinew_scene::LocalMatrix), [`Parent`](sinew_scene::Parent),
    /// [`Children`](sinew_scene::Children), [`MeshBinding`](sinew_scene::MeshBinding),
    /// [`MorphWeights`](sinew_scene::MorphWeights), [`SkinBinding`](sinew_scene::SkinBinding),
    /// [`Camera`], [`Light`]. Skin joints outside the scene are spawned too (their roots are
    /// appended to [`SceneInstance::roots`]).
    pub fn spawn(&self, world: &mut World) -> Result<SceneInstance> {
        match self.default_scene {
            Some(s) => self.spawn_scene(world, s),
            None => spawn::spawn(self, &self.loose_plan, world),
        }
    }

    /// Spawns scene `index` (see [`GltfAsset::spawn`]).
    pub fn spawn_scene(&self, world: &mut World, index: usize) -> Result<SceneInstance> {
        let plan = self.plan(index).ok_or_else(|| {
            Error::invalid(
                format!("scenes[{index}]"),
                format!("no such scene ({} scenes)", self.scenes.len()),
            )
        })?;
        spawn::spawn(self, plan, world)
    }

    /// The node indices scene `index` spawns (its nodes and any out-of-scene skin joints),
    /// parents before children; `None` for no such scene. `scene_nodes(None)` is what
    /// [`GltfAsset::spawn`] spawns for a document without scenes: every root node's tree.
    pub fn scene_nodes(&self, index: Option<usize>) -> Option<&[usize]> {
        match index {
            Some(i) => self.plan(i).map(|p| p.nodes.as_slice()),
            None => Some(&self.loose_plan.nodes),
        }
    }

    /// The spawn plan of scene `index`, built on first use.
    fn plan(&self, index: usize) -> Option<&spawn::Plan> {
        let cell = self.plans.get(index)?;
        Some(cell.get_or_init(|| {
            // Warnings of a non-default scene have nowhere to go once loading is done.
            let mut ignored = Vec::new();
            let path = format!("scenes[{index}]");
            Arc::new(spawn::Plan::build(
                &self.nodes,
                &self.skins,
                &self.scenes[index].nodes,
                &path,
                &mut ignored,
            ))
        }))
    }
}
