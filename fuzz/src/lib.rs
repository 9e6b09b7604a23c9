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

#[path = "generator/mod.rs"]
mod generator;
// `glb_file` and `Generated` are the fuzz binaries' and the corpus tools', not this file's.
#[allow(unused_imports)]
pub use generator::{glb_file, Generated, Generator};
