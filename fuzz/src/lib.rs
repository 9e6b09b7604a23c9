//! The bodies of sinew's fuzz targets.
//!
//! Each target is a plain function of the fuzzer's bytes, so that two programs share it: the
//! cargo-fuzz binaries in `fuzz/fuzz_targets/` (nightly, libFuzzer) and the root test
//! `tests/fuzz_corpus.rs` (stable), which includes this file with `#[path]` and replays every
//! committed input once, without mutation. A target "finds" something when it panics, aborts,
//! hangs or allocates without bound; every `assert!` here states an invariant of sinew's.
//!
//! * [`load`]: `GltfAsset::from_slice` on `.gltf` JSON or `.glb` bytes, with a resolver
//!   serving a second buffer from the same input (after [`RESOURCE_MARKER`]).
//! * [`pipeline`]: [`load`], then for whatever loaded: spawn, sample every animation at a few
//!   times, propagate, skin on the CPU ([`exercise`]).
//! * [`structured`]: glTF documents of valid shape and hostile values built from the bytes
//!   with [`arbitrary`], loaded and, when they load, [`exercise`]d.

use std::sync::Arc;

use arbitrary::Unstructured;
use serde_json::{json, Map, Value};
use sinew::hecs::{Entity, World};
use sinew::prelude::*;

/// Separates the document from the resource the resolver serves in [`load`]'s input: the
/// bytes before the first occurrence are the `.gltf`/`.glb`, the bytes after it are returned
/// for every external URI. Without it the whole input is the document and the resolver
/// serves nothing.
pub const RESOURCE_MARKER: &[u8] = b"\n#sinew-resource#\n";

/// Splits a [`load`] input at [`RESOURCE_MARKER`].
pub fn split_input(data: &[u8]) -> (&[u8], Option<&[u8]>) {
    match data
        .windows(RESOURCE_MARKER.len())
        .position(|w| w == RESOURCE_MARKER)
    {
        Some(at) => (&data[..at], Some(&data[at + RESOURCE_MARKER.len()..])),
        None => (data, None),
    }
}

/// Load options whose resolver serves `resource` for every URI (or refuses, when `None`).
pub fn options_serving(resource: Option<&[u8]>) -> LoadOptions {
    let resource: Option<Arc<[u8]>> = resource.map(Arc::from);
    LoadOptions {
        resolver: Some(Arc::new(move |uri: &str| match &resource {
            Some(bytes) => Ok(bytes.to_vec()),
            None => Err(format!("{uri}: not served")),
        })),
        ..LoadOptions::default()
    }
}

/// Loads a [`load`]-format input.
pub fn load_asset(data: &[u8]) -> sinew::gltf::Result<GltfAsset> {
    let (document, resource) = split_input(data);
    GltfAsset::from_slice(document, &options_serving(resource))
}

/// Target `load`: the loader returns, with an asset or an error that names an element.
pub fn load(data: &[u8]) {
    if let Err(e) = load_asset(data) {
        check_error(&e);
    }
}

/// Every error but a JSON syntax error starts with the element path it is about.
pub fn check_error(e: &sinew::gltf::Error) {
    let text = e.to_string();
    match e.element_path() {
        Some(path) => assert!(
            !path.is_empty() && text.starts_with(path),
            "error without its element path: {text}"
        ),
        None => assert!(text.starts_with("JSON: "), "error without a path: {text}"),
    }
}

/// Target `pipeline`: [`load`], then [`exercise`] whatever loaded.
pub fn pipeline(data: &[u8]) {
    match load_asset(data) {
        Ok(asset) => exercise(&asset),
        Err(e) => check_error(&e),
    }
}

/// Bit patterns of an instance's node world matrices, by glTF node index.
fn globals(world: &World, instance: &SceneInstance) -> Vec<Option<[u32; 16]>> {
    instance
        .nodes
        .iter()
        .map(|e| {
            let g = world.get::<&GlobalTransform>((*e)?).ok()?;
            Some(g.0.to_mat4().to_cols_array().map(f32::to_bits))
        })
        .collect()
}

/// Bit patterns of every skinned vertex position of an instance, by glTF node index.
fn skinned(world: &World, instance: &SceneInstance) -> Vec<Option<Vec<u32>>> {
    instance
        .nodes
        .iter()
        .map(|e| {
            let e = (*e)?;
            let s = world.get::<&SkinnedMesh>(e).ok()?;
            Some(
                s.primitives
                    .iter()
                    .flat_map(|p| p.positions.iter().flatten().map(|f| f.to_bits()))
                    .collect(),
            )
        })
        .collect()
}

/// Spawns two instances of `asset`, plays every clip on both at a few times (looping,
/// backwards, past the end), runs [`Runtime::update`] after each, and checks that the two
/// instances stay bit-identical; then writes NaN and infinity into one instance's
/// [`Transform`]s and [`MorphWeights`], despawns one of its entities, and checks that the other
/// instance's results do not change.
pub fn exercise(asset: &GltfAsset) {
    let mut world = World::new();
    let mut instances = Vec::new();
    for _ in 0..2 {
        match asset.spawn(&mut world) {
            Ok(i) => instances.push(i),
            Err(e) => {
                check_error(&e);
                return;
            }
        }
    }
    let mut holders: Vec<Option<Entity>> = Vec::new();
    for instance in &instances {
        let player = AnimationPlayer::new(instance)
            .unwrap_or_else(|e| panic!("the loader accepted a clip the player refuses: {e}"));
        let holder = instance.roots.first().copied();
        if let Some(h) = holder {
            world.insert_one(h, player).expect("root entity is alive");
        }
        holders.push(holder);
    }
    let mut runtime = Runtime::new();
    let frame = |world: &mut World, runtime: &mut Runtime, dt: f32| {
        runtime
            .update(world, dt)
            .expect("a spawned hierarchy has no Parent cycle");
    };
    frame(&mut world, &mut runtime, 0.0);
    let clips = asset.animations.len().min(8);
    for clip in 0..clips {
        let duration = asset.animations[clip].duration;
        for (step, &(time, speed, dt)) in [
            (0.0, 1.0, 0.0),
            (duration * 0.37, 1.0, 1.0 / 60.0),
            (duration, -1.0, 0.25),
            (duration * 2.5 + 0.1, 3.0, 1.0e6),
        ]
        .iter()
        .enumerate()
        {
            for h in holders.iter().flatten() {
                let mut player = world.get::<&mut AnimationPlayer>(*h).expect("player");
                player.play(clip).expect("clip index in range");
                player.set_loop_mode(if step % 2 == 0 {
                    LoopMode::Repeat
                } else {
                    LoopMode::Once
                });
                player.set_speed(speed);
                player.seek(time);
            }
            frame(&mut world, &mut runtime, dt);
            if holders.iter().all(Option::is_some) {
                assert_eq!(
                    globals(&world, &instances[0]),
                    globals(&world, &instances[1]),
                    "two instances played alike differ (clip {clip}, step {step})"
                );
                assert_eq!(
                    skinned(&world, &instances[0]),
                    skinned(&world, &instances[1]),
                    "two instances skinned alike differ (clip {clip}, step {step})"
                );
            }
        }
    }
    // Faults in instance 0; instance 1 is played at the same time (dt 0) and must not move.
    frame(&mut world, &mut runtime, 0.0);
    let clean_globals = globals(&world, &instances[1]);
    let clean_skinned = skinned(&world, &instances[1]);
    for (k, e) in instances[0].entities().enumerate() {
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][k % 3];
        if let Ok(mut t) = world.get::<&mut Transform>(e) {
            t.translation.x = bad;
            t.rotation.w = bad;
        }
        if let Ok(mut w) = world.get::<&mut MorphWeights>(e) {
            w.0.iter_mut().for_each(|w| *w = bad);
        }
    }
    frame(&mut world, &mut runtime, 0.0);
    assert_eq!(
        clean_globals,
        globals(&world, &instances[1]),
        "NaN in one instance's transforms changed another instance"
    );
    assert_eq!(
        clean_skinned,
        skinned(&world, &instances[1]),
        "NaN in one instance changed another instance's skinned vertices"
    );
    // Despawn an inner entity of instance 0 (a joint or a parent, when there is one).
    let entities: Vec<Entity> = instances[0].entities().collect();
    if let Some(&victim) = entities.get(entities.len() / 2) {
        if Some(victim) != holders[0] {
            let _ = world.despawn(victim);
        }
    }
    frame(&mut world, &mut runtime, 0.0);
    frame(&mut world, &mut runtime, 0.0);
    assert_eq!(
        clean_globals,
        globals(&world, &instances[1]),
        "despawning one instance's entity changed another instance"
    );
    assert_eq!(
        clean_skinned,
        skinned(&world, &instances[1]),
        "despawning one instance's entity changed another instance's skinned vertices"
    );
    instances[0].despawn(&mut world);
    frame(&mut world, &mut runtime, 0.0);
}

/// Target `structured`: a glTF document of valid shape and hostile values, built from the
/// bytes (see [`Generator`]), loaded (as `.gltf` with a data URI, or as `.glb`) and, when it
/// loads, [`exercise`]d.
pub fn structured(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(generated) = Generator::generate(&mut u) else {
        return;
    };
    let options = options_serving(Some(&generated.bin));
    match GltfAsset::from_slice(&generated.file, &options) {
        Ok(asset) => exercise(&asset),
        Err(e) => check_error(&e),
    }
}

/// A generated file: the `.gltf`/`.glb` bytes and the buffer the resolver serves.
pub struct Generated {
    /// The file.
    pub file: Vec<u8>,
    /// What the resolver returns for every external URI (also buffer 0's data).
    pub bin: Vec<u8>,
    /// One value in `rarity` was made hostile.
    pub rarity: u32,
}

/// Builds glTF documents whose shape is right (the properties the spec names, in the types it
/// gives, mostly) and whose values are chosen to be hostile: indices in and just out of range,
/// counts, offsets and strides near the limits of `u32`/`u64`/`f64` integers, URIs with any
/// Unicode, extreme and non-finite-after-rounding floats, and deep, wide or cyclic hierarchies.
///
/// How often a value is hostile is chosen once per document (from about one value in 200 to
/// one in 3), so that some documents are nearly valid and reach animation, propagation and
/// skinning while others probe the validation; references to accessors are mostly to ones of
/// the type their use needs (a `SCALAR` `FLOAT` input, a `VEC4` joints accessor, …).
pub struct Generator<'a, 'b> {
    u: &'b mut Unstructured<'a>,
    /// A value is hostile with probability 1 / `rarity`.
    rarity: u32,
    /// The accessors' types and component types, as generated.
    kinds: Vec<(&'static str, u64)>,
    /// The count most accessors get, so that a primitive's attributes agree.
    common_count: u64,
    buffers: usize,
    views: usize,
    accessors: usize,
    meshes: usize,
    nodes: usize,
    skins: usize,
    materials: usize,
    textures: usize,
    images: usize,
    samplers: usize,
    cameras: usize,
    lights: usize,
}

type G<T> = arbitrary::Result<T>;

/// What a use of an accessor needs: element types and component types.
type Want = (&'static [&'static str], &'static [u64]);
const TIMES: Want = (&["SCALAR"], &[5126]);
const VEC3_FLOAT: Want = (&["VEC3"], &[5126]);
const VEC4_FLOAT: Want = (&["VEC4"], &[5126]);
const JOINTS: Want = (&["VEC4"], &[5121, 5123]);
const INDICES: Want = (&["SCALAR"], &[5121, 5123, 5125]);
const MATRICES: Want = (&["MAT4"], &[5126]);
const WEIGHTS: Want = (&["SCALAR"], &[5126]);
const TEXCOORDS: Want = (&["VEC2"], &[5126]);

impl<'a, 'b> Generator<'a, 'b> {
    /// One document from `u`.
    pub fn generate(u: &'b mut Unstructured<'a>) -> G<Generated> {
        let rarity = *u.choose(&[100_000u32, 1000, 200, 40, 8])?;
        let mut g = Generator {
            rarity,
            kinds: Vec::new(),
            common_count: u.int_in_range(1..=8)?,
            buffers: 1 + usize::from(u.ratio(1, 4)?),
            views: u.int_in_range(1..=8)?,
            accessors: u.int_in_range(7..=16)?,
            meshes: u.int_in_range(0..=3)?,
            nodes: 0,
            skins: u.int_in_range(0..=2)?,
            materials: u.int_in_range(0..=2)?,
            textures: u.int_in_range(0..=2)?,
            images: u.int_in_range(0..=2)?,
            samplers: u.int_in_range(0..=1)?,
            cameras: u.int_in_range(0..=1)?,
            lights: u.int_in_range(0..=1)?,
            u,
        };
        g.nodes = match g.u.int_in_range(0..=9)? {
            0 => g.u.int_in_range(500..=3000)?,
            1 => 0,
            _ => g.u.int_in_range(1..=12)?,
        };
        let bin = g.bin()?;
        let glb = g.u.ratio(1, 3)?;
        let doc = g.document(&bin, glb)?;
        let text = serde_json::to_vec(&doc).expect("a Value serializes");
        let file = if glb { glb_file(&text, &bin) } else { text };
        Ok(Generated {
            file,
            bin,
            rarity: g.rarity,
        })
    }

    fn pick<T: Clone>(&mut self, items: &[T]) -> G<T> {
        Ok(self.u.choose(items)?.clone())
    }

    /// Whether this value is hostile.
    fn rare(&mut self) -> G<bool> {
        self.u.ratio(1, self.rarity)
    }

    /// Runs of four-byte words, each run one kind: increasing floats (valid keyframe times),
    /// small floats, unit quaternions, joint indices, weights, extremes, or raw bytes.
    fn bin(&mut self) -> G<Vec<u8>> {
        let words = self.u.int_in_range(64..=512)?;
        let mut out = Vec::with_capacity(words * 4);
        let mut k = 0usize;
        while k < words {
            let run = self.u.int_in_range(4..=48)?.min(words - k);
            let kind = self.u.int_in_range(0..=7)?;
            for r in 0..run {
                let word: [u8; 4] = match kind {
                    0 | 1 => ((k + r) as f32 * 0.25).to_le_bytes(),
                    2 => self
                        .pick(&[0.0f32, 1.0, -1.0, 0.5, 2.0, -0.0, 1e-3])?
                        .to_le_bytes(),
                    3 => [0.0f32, 0.0, 0.0, 1.0][r % 4].to_le_bytes(),
                    4 => [
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                        self.u.int_in_range(0..=3)?,
                    ],
                    5 => [1.0f32, 0.0, 0.0, 0.0][r % 4].to_le_bytes(),
                    6 => self
                        .pick(&[
                            f32::NAN,
                            f32::INFINITY,
                            f32::MAX,
                            f32::MIN_POSITIVE,
                            1e-45,
                            -1e30,
                        ])?
                        .to_le_bytes(),
                    _ => self.u.arbitrary()?,
                };
                out.extend_from_slice(&word);
            }
            k += run;
        }
        Ok(out)
    }

    /// An index into an array of `len`: mostly in range, else just past it, huge, negative,
    /// fractional or of the wrong JSON type.
    fn index(&mut self, len: usize) -> G<Value> {
        if len > 0 && !self.rare()? {
            return Ok(json!(self.u.int_in_range(0..=len - 1)?));
        }
        Ok(match self.u.int_in_range(0..=8)? {
            0 => json!(len),
            1 => json!(len + 1),
            2 => json!(u64::MAX),
            3 => json!(-1),
            4 => json!(1.5),
            5 => json!(u32::MAX as u64 + 1),
            6 => json!(9_007_199_254_740_993u64),
            7 => json!("0"),
            _ => json!(1e300),
        })
    }

    /// An accessor index, mostly of one that fits `want`.
    fn accessor_index(&mut self, want: Want) -> G<Value> {
        let fitting: Vec<usize> = (0..self.kinds.len())
            .filter(|&i| want.0.contains(&self.kinds[i].0) && want.1.contains(&self.kinds[i].1))
            .collect();
        if !fitting.is_empty() && !self.rare()? {
            return Ok(json!(self.pick(&fitting)?));
        }
        self.index(self.accessors)
    }

    /// Half the time, `obj[key]` = an index into an array of `len` (when `len` is 0, only as
    /// a hostile value).
    fn opt_index(&mut self, obj: &mut Map<String, Value>, key: &str, len: usize) -> G<()> {
        let insert = if len == 0 {
            self.rare()?
        } else {
            self.u.ratio(1, 2)?
        };
        if insert {
            obj.insert(key.into(), self.index(len)?);
        }
        Ok(())
    }

    /// A count: mostly small, else 0 or sizes whose products overflow.
    fn count(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(self.u.int_in_range(1..=8u64)?));
        }
        Ok(json!(self.pick(&[
            0u64,
            2,
            255,
            65_536,
            1 << 31,
            u32::MAX as u64,
            1 << 32,
            (1 << 53) - 1,
            1 << 61,
            2_000_000_000_000_000_000,
            u64::MAX / 3,
            u64::MAX,
        ])?))
    }

    /// A byte offset: mostly a small multiple of 4, else odd or huge.
    fn bytes(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(4 * self.u.int_in_range(0..=16u64)?));
        }
        Ok(json!(self.pick(&[
            1u64,
            3,
            641,
            u32::MAX as u64,
            1 << 32,
            (1 << 53) - 1,
            u64::MAX - 3,
            u64::MAX,
        ])?))
    }

    /// A number for a float property: mostly ordinary, else extreme.
    fn float(&mut self) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(self.pick(&[0.0, 1.0, -1.0, 0.5, 2.0, 0.75, 10.0])?));
        }
        Ok(json!(self.pick(&[
            3.402_823_5e38,
            3.5e38,
            1e308,
            -1e308,
            1e-45,
            1e-310,
            -0.0,
            f64::MIN_POSITIVE,
        ])?))
    }

    /// `n` numbers (another count when hostile).
    fn floats(&mut self, n: usize) -> G<Value> {
        let n = if self.rare()? {
            self.u.int_in_range(0..=n + 2)?
        } else {
            n
        };
        (0..n)
            .map(|_| self.float())
            .collect::<G<Vec<_>>>()
            .map(Value::Array)
    }

    /// A URI: a data URI of the buffer, a relative file name (the resolver serves the buffer),
    /// or a hostile one (any Unicode, escapes, absolute paths, bad percent-encoding).
    fn uri(&mut self, bin: &[u8]) -> G<Value> {
        if !self.rare()? {
            return Ok(json!(match self.u.int_in_range(0..=3)? {
                0 | 1 => data_uri(bin),
                _ => self
                    .pick(&[
                        "a.bin",
                        "模型.bin",
                        "abcdé.bin",
                        "dir/../a.bin",
                        "a%20b.bin"
                    ])?
                    .to_owned(),
            }));
        }
        Ok(json!(match self.u.int_in_range(0..=1)? {
            0 => self
                .pick(&[
                    "../a.bin",
                    "/etc/passwd",
                    "file:///dev/zero",
                    "C:\\a.bin",
                    "%FF.bin",
                    "%2e%2e/a.bin",
                    "a%00.bin",
                    "http://example.com/a.bin",
                    "data:",
                    "data:;base64,@@",
                    "DATA:,%41%4",
                ])?
                .to_owned(),
            _ => self.u.arbitrary::<String>()?,
        }))
    }

    fn document(&mut self, bin: &[u8], glb: bool) -> G<Value> {
        let mut doc = Map::new();
        let version = if self.rare()? {
            self.pick(&["2.1", "1.0", "2", "", "3.0"])?
        } else {
            "2.0"
        };
        doc.insert("asset".into(), json!({ "version": version }));
        let mut buffers = Vec::new();
        for b in 0..self.buffers {
            let mut o = Map::new();
            let len = if self.rare()? {
                self.bytes()?
            } else {
                json!(bin.len())
            };
            o.insert("byteLength".into(), len);
            if !(glb && b == 0) || self.rare()? {
                o.insert("uri".into(), self.uri(bin)?);
            }
            buffers.push(Value::Object(o));
        }
        doc.insert("buffers".into(), Value::Array(buffers));
        let views = (0..self.views)
            .map(|_| {
                let mut o = Map::new();
                o.insert("buffer".into(), self.index(self.buffers)?);
                // Mostly a view from a multiple of 16 to the end of the buffer.
                let offset = 16 * self.u.int_in_range(0..=bin.len() / 32)?;
                if self.rare()? {
                    o.insert("byteOffset".into(), self.bytes()?);
                    o.insert("byteLength".into(), self.bytes()?);
                } else {
                    o.insert("byteOffset".into(), json!(offset));
                    o.insert("byteLength".into(), json!(bin.len() - offset));
                }
                if self.u.ratio(1, 6)? {
                    let stride = if self.rare()? {
                        json!(self.pick(&[0u64, 1, 3, 256, 1 << 32])?)
                    } else {
                        json!(4 * self.u.int_in_range(16..=40u64)?)
                    };
                    o.insert("byteStride".into(), stride);
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("bufferViews".into(), Value::Array(views));
        let accessors = (0..self.accessors)
            .map(|_| self.accessor())
            .collect::<G<Vec<_>>>()?;
        doc.insert("accessors".into(), Value::Array(accessors));
        let meshes = (0..self.meshes)
            .map(|_| self.mesh())
            .collect::<G<Vec<_>>>()?;
        doc.insert("meshes".into(), Value::Array(meshes));
        let nodes = self.hierarchy()?;
        doc.insert("nodes".into(), Value::Array(nodes));
        if self.nodes == 0 && !self.rare()? {
            self.skins = 0;
        }
        let skins = (0..self.skins)
            .map(|_| self.skin())
            .collect::<G<Vec<_>>>()?;
        doc.insert("skins".into(), Value::Array(skins));
        let animations = (0..self.u.int_in_range(0..=2)?)
            .map(|_| self.animation())
            .collect::<G<Vec<_>>>()?;
        doc.insert("animations".into(), Value::Array(animations));
        self.materials_and_images(&mut doc, bin)?;
        let scenes = self.u.int_in_range(0..=2)?;
        let scene_list = (0..scenes)
            .map(|_| {
                // Mostly roots that are roots: node 0 and a few more.
                let roots = if self.rare()? {
                    (0..self.u.int_in_range(0..=3)?)
                        .map(|_| self.index(self.nodes))
                        .collect::<G<Vec<_>>>()?
                } else if self.nodes > 0 {
                    vec![json!(0)]
                } else {
                    Vec::new()
                };
                Ok(json!({ "nodes": roots }))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("scenes".into(), Value::Array(scene_list));
        if scenes > 0 && self.u.ratio(1, 2)? || self.rare()? {
            doc.insert("scene".into(), self.index(scenes)?);
        }
        if self.rare()? {
            let e = self.pick(&[
                "KHR_mesh_quantization",
                "KHR_texture_transform",
                "EXT_unknown",
            ])?;
            doc.insert("extensionsUsed".into(), json!([e]));
            if self.u.ratio(1, 2)? {
                doc.insert("extensionsRequired".into(), json!([e]));
            }
        }
        if self.lights > 0 {
            let kind = if self.rare()? {
                "area"
            } else {
                self.pick(&["point", "spot", "directional"])?
            };
            doc.insert(
                "extensions".into(),
                json!({"KHR_lights_punctual": {"lights": [{"type": kind, "range": self.float()?}]}}),
            );
        }
        Ok(Value::Object(doc))
    }

    fn accessor(&mut self) -> G<Value> {
        let mut o = Map::new();
        if !self.rare()? {
            o.insert("bufferView".into(), self.index(self.views)?);
        }
        if self.u.ratio(1, 8)? || self.rare()? {
            o.insert("byteOffset".into(), self.bytes()?);
        }
        // The first accessors are one of each kind that some use needs.
        const KINDS: [(&str, u64); 7] = [
            ("SCALAR", 5126),
            ("VEC3", 5126),
            ("VEC4", 5126),
            ("VEC4", 5121),
            ("SCALAR", 5123),
            ("MAT4", 5126),
            ("VEC2", 5126),
        ];
        let (ty, ct) = if self.kinds.len() < KINDS.len() && !self.rare()? {
            KINDS[self.kinds.len()]
        } else if self.rare()? {
            (
                self.pick(&["VEC5", "MAT2", "MAT3", "SCALAR"])?,
                self.pick(&[5124u64, 0, 70_000, 5122])?,
            )
        } else {
            self.pick(&[
                ("SCALAR", 5126),
                ("SCALAR", 5126),
                ("VEC3", 5126),
                ("VEC3", 5126),
                ("VEC4", 5126),
                ("VEC4", 5126),
                ("VEC4", 5121),
                ("VEC4", 5123),
                ("SCALAR", 5123),
                ("SCALAR", 5125),
                ("MAT4", 5126),
                ("VEC2", 5126),
                ("VEC3", 5122),
                ("VEC4", 5120),
            ])?
        };
        self.kinds.push((ty, ct));
        o.insert("componentType".into(), json!(ct));
        let count = if self.rare()? {
            self.count()?
        } else if ty == "MAT4" {
            json!(self.u.int_in_range(1..=self.common_count)?)
        } else {
            json!(self.common_count)
        };
        o.insert("count".into(), count);
        o.insert("type".into(), json!(ty));
        let first_kinds = self.kinds.len() <= KINDS.len();
        if !first_kinds && (5120..=5123).contains(&ct) && self.u.ratio(1, 4)? || self.rare()? {
            o.insert("normalized".into(), json!(self.u.arbitrary::<bool>()?));
        }
        if self.u.ratio(1, 48)? {
            let mut indices = Map::new();
            indices.insert("bufferView".into(), self.index(self.views)?);
            if self.u.ratio(1, 3)? {
                indices.insert("byteOffset".into(), self.bytes()?);
            }
            indices.insert(
                "componentType".into(),
                json!(if self.rare()? {
                    5126
                } else {
                    self.pick(&[5121u64, 5123, 5125])?
                }),
            );
            let mut values = Map::new();
            values.insert("bufferView".into(), self.index(self.views)?);
            if self.u.ratio(1, 3)? {
                values.insert("byteOffset".into(), self.bytes()?);
            }
            let count = if self.rare()? {
                self.count()?
            } else {
                json!(1)
            };
            o.insert(
                "sparse".into(),
                json!({"count": count, "indices": indices, "values": values}),
            );
        }
        Ok(Value::Object(o))
    }

    fn mesh(&mut self) -> G<Value> {
        let targets = self.u.int_in_range(0..=2)?;
        let primitives = (0..self.u.int_in_range(1..=2)?)
            .map(|_| {
                let mut attributes = Map::new();
                if !self.rare()? {
                    let index = self.accessor_index(VEC3_FLOAT)?;
                    attributes.insert("POSITION".into(), index);
                }
                for _ in 0..self.u.int_in_range(0..=4)? {
                    let name = self.pick(&[
                        "POSITION",
                        "POSITION",
                        "NORMAL",
                        "TANGENT",
                        "TEXCOORD_0",
                        "TEXCOORD_1",
                        "COLOR_0",
                        "JOINTS_0",
                        "WEIGHTS_0",
                        "JOINTS_1",
                        "WEIGHTS_1",
                        "_CUSTOM",
                        "TEXCOORD_99999999999999999999",
                    ])?;
                    let want = match name {
                        "POSITION" | "NORMAL" => VEC3_FLOAT,
                        "TANGENT" | "COLOR_0" | "WEIGHTS_0" | "WEIGHTS_1" => VEC4_FLOAT,
                        "JOINTS_0" | "JOINTS_1" => JOINTS,
                        "TEXCOORD_0" | "TEXCOORD_1" => TEXCOORDS,
                        _ => TIMES,
                    };
                    let index = self.accessor_index(want)?;
                    attributes.insert(name.into(), index);
                }
                let mut p = Map::new();
                p.insert("attributes".into(), Value::Object(attributes));
                if self.u.ratio(1, 3)? {
                    let index = self.accessor_index(INDICES)?;
                    p.insert("indices".into(), index);
                }
                self.opt_index(&mut p, "material", self.materials)?;
                if self.u.ratio(1, 5)? {
                    let mode = if self.rare()? {
                        8
                    } else {
                        self.u.int_in_range(0..=6u64)?
                    };
                    p.insert("mode".into(), json!(mode));
                }
                let targets = (0..targets)
                    .map(|_| {
                        let mut t = Map::new();
                        for name in ["POSITION", "NORMAL", "TANGENT"] {
                            if self.u.ratio(1, 2)? {
                                let index = self.accessor_index(VEC3_FLOAT)?;
                                t.insert(name.into(), index);
                            }
                        }
                        Ok(Value::Object(t))
                    })
                    .collect::<G<Vec<_>>>()?;
                if !targets.is_empty() {
                    p.insert("targets".into(), Value::Array(targets));
                }
                Ok(Value::Object(p))
            })
            .collect::<G<Vec<_>>>()?;
        let mut m = Map::new();
        m.insert("primitives".into(), Value::Array(primitives));
        if self.u.ratio(1, 3)? {
            m.insert("weights".into(), self.floats(targets)?);
        }
        Ok(Value::Object(m))
    }

    /// The nodes: a chain, a star, a binary tree, random links, or links with self-children,
    /// cycles and second parents; each node with hostile transforms now and then.
    fn hierarchy(&mut self) -> G<Vec<Value>> {
        let n = self.nodes;
        let shape = self.u.int_in_range(0..=4)?;
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let children: Vec<Value> = match shape {
                0 => (i + 1 < n).then(|| json!(i + 1)).into_iter().collect(),
                1 if i == 0 => (1..n).map(|c| json!(c)).collect(),
                1 => Vec::new(),
                2 => [2 * i + 1, 2 * i + 2]
                    .into_iter()
                    .filter(|&c| c < n)
                    .map(|c| json!(c))
                    .collect(),
                3 => {
                    // Children only after the parent: a forest, unless the index is hostile.
                    let mut c = Vec::new();
                    if i + 1 < n && self.u.ratio(1, 2)? {
                        c.push(json!(self.u.int_in_range(i + 1..=n - 1)?));
                    }
                    c
                }
                _ => (0..self.u.int_in_range(0..=2)?)
                    .map(|_| self.index(n))
                    .collect::<G<Vec<_>>>()?,
            };
            // Big documents get plain nodes only, so that generating stays fast.
            let mut o = Map::new();
            if !children.is_empty() {
                o.insert("children".into(), Value::Array(children));
            }
            if n <= 64 || i < 8 {
                self.opt_index(&mut o, "mesh", self.meshes)?;
                self.opt_index(&mut o, "skin", self.skins)?;
                self.opt_index(&mut o, "camera", self.cameras)?;
                if self.lights > 0 && self.u.ratio(1, 4)? || self.rare()? {
                    o.insert(
                        "extensions".into(),
                        json!({"KHR_lights_punctual": {"light": self.index(self.lights)?}}),
                    );
                }
                match self.u.int_in_range(0..=5)? {
                    0 => {
                        o.insert("matrix".into(), self.floats(16)?);
                    }
                    1 => {
                        o.insert("translation".into(), self.floats(3)?);
                        o.insert("rotation".into(), self.floats(4)?);
                        o.insert("scale".into(), self.floats(3)?);
                    }
                    2 => {
                        let n = self.u.int_in_range(0..=3)?;
                        o.insert("weights".into(), self.floats(n)?);
                    }
                    _ => {}
                }
                if self.u.ratio(1, 10)? {
                    o.insert("name".into(), json!(self.u.arbitrary::<String>()?));
                }
            }
            nodes.push(Value::Object(o));
        }
        Ok(nodes)
    }

    fn skin(&mut self) -> G<Value> {
        let joints = if self.u.ratio(1, 8)? {
            self.u.int_in_range(0..=400)?
        } else {
            self.u.int_in_range(1..=6)?
        };
        let joints = (0..joints)
            .map(|_| self.index(self.nodes))
            .collect::<G<Vec<_>>>()?;
        let mut o = Map::new();
        o.insert("joints".into(), Value::Array(joints));
        if self.u.ratio(1, 2)? {
            let index = self.accessor_index(MATRICES)?;
            o.insert("inverseBindMatrices".into(), index);
        }
        if self.u.ratio(1, 4)? {
            o.insert("skeleton".into(), self.index(self.nodes)?);
        }
        Ok(Value::Object(o))
    }

    fn animation(&mut self) -> G<Value> {
        let samplers = self.u.int_in_range(0..=3)?;
        let sampler_list = (0..samplers)
            .map(|_| {
                let mut o = Map::new();
                let input = self.accessor_index(TIMES)?;
                o.insert("input".into(), input);
                let want = *self.u.choose(&[VEC3_FLOAT, VEC4_FLOAT, WEIGHTS])?;
                let output = self.accessor_index(want)?;
                o.insert("output".into(), output);
                if self.u.ratio(2, 3)? {
                    o.insert(
                        "interpolation".into(),
                        json!(if self.rare()? {
                            "CUBIC"
                        } else {
                            self.pick(&["LINEAR", "STEP", "CUBICSPLINE"])?
                        }),
                    );
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        let channels = if samplers > 0 || self.rare()? {
            self.u.int_in_range(0..=4)?
        } else {
            0
        };
        let channels = (0..channels)
            .map(|_| {
                let mut target = Map::new();
                if self.u.ratio(7, 8)? {
                    target.insert("node".into(), self.index(self.nodes)?);
                }
                target.insert(
                    "path".into(),
                    json!(if self.rare()? {
                        self.pick(&["pointer", "matrix"])?
                    } else {
                        self.pick(&["translation", "rotation", "scale", "weights"])?
                    }),
                );
                Ok(json!({"sampler": self.index(samplers)?, "target": target}))
            })
            .collect::<G<Vec<_>>>()?;
        Ok(json!({"samplers": sampler_list, "channels": channels}))
    }

    fn materials_and_images(&mut self, doc: &mut Map<String, Value>, bin: &[u8]) -> G<()> {
        let images = (0..self.images)
            .map(|_| {
                let mut o = Map::new();
                if self.u.ratio(1, 2)? {
                    o.insert("uri".into(), self.uri(bin)?);
                } else {
                    o.insert("bufferView".into(), self.index(self.views)?);
                }
                if self.u.ratio(1, 2)? {
                    o.insert(
                        "mimeType".into(),
                        json!(self.pick(&["image/png", "image/jpeg", "image/webp", ""])?),
                    );
                }
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("images".into(), Value::Array(images));
        let samplers = (0..self.samplers)
            .map(|_| Ok(json!({"magFilter": self.count()?, "wrapS": self.count()?})))
            .collect::<G<Vec<_>>>()?;
        doc.insert("samplers".into(), Value::Array(samplers));
        let textures = (0..self.textures)
            .map(|_| {
                let mut o = Map::new();
                self.opt_index(&mut o, "source", self.images)?;
                self.opt_index(&mut o, "sampler", self.samplers)?;
                Ok(Value::Object(o))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("textures".into(), Value::Array(textures));
        let materials = (0..self.materials)
            .map(|_| {
                let mut pbr = Map::new();
                pbr.insert("baseColorFactor".into(), self.floats(4)?);
                pbr.insert("metallicFactor".into(), self.float()?);
                if self.textures > 0 || self.rare()? {
                    let texture = json!({
                        "index": self.index(self.textures)?,
                        "texCoord": if self.rare()? { self.count()? } else { json!(0) },
                        "extensions": {"KHR_texture_transform": {
                            "offset": self.floats(2)?, "rotation": self.float()?, "scale": self.floats(2)?
                        }}
                    });
                    pbr.insert("baseColorTexture".into(), texture);
                }
                let alpha_mode = if self.rare()? {
                    "CLEAR"
                } else {
                    self.pick(&["OPAQUE", "MASK", "BLEND"])?
                };
                Ok(json!({
                    "pbrMetallicRoughness": pbr,
                    "alphaMode": alpha_mode,
                    "alphaCutoff": self.float()?
                }))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("materials".into(), Value::Array(materials));
        let cameras = (0..self.cameras)
            .map(|_| {
                let (yfov, znear, zfar) = if self.rare()? {
                    (self.float()?, self.float()?, self.float()?)
                } else {
                    (json!(0.8), json!(0.1), json!(100.0))
                };
                Ok(json!({"type": "perspective", "perspective": {
                    "yfov": yfov, "znear": znear, "zfar": zfar
                }}))
            })
            .collect::<G<Vec<_>>>()?;
        doc.insert("cameras".into(), Value::Array(cameras));
        Ok(())
    }
}

/// `data:application/octet-stream,` with every byte percent-encoded (RFC 2397).
fn data_uri(bin: &[u8]) -> String {
    let mut s = String::from("data:application/octet-stream,");
    for b in bin {
        s.push_str(&format!("%{b:02X}"));
    }
    s
}

/// A GLB (glTF 2.0 §4.4) of `json` and, when not empty, a BIN chunk of `bin`.
pub fn glb_file(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |n: usize| (4 - n % 4) % 4;
    let json_len = json.len() + pad(json.len());
    let bin_len = bin.len() + pad(bin.len());
    let total = 12 + 8 + json_len + if bin.is_empty() { 0 } else { 8 + bin_len };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_len as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.resize(out.len() + pad(json.len()), b' ');
    if !bin.is_empty() {
        out.extend_from_slice(&(bin_len as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(bin);
        out.resize(out.len() + pad(bin.len()), 0);
    }
    out
}
