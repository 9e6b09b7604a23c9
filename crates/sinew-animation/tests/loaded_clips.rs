//! Clips as the loader gives them: a sparse accessor as an animation's input and another as
//! its output (glTF 2.0 §3.6.2.3 "Sparse Accessors": the substitutions are applied before
//! the clip is sampled), and markers from `animations[i].extras.markers`.

use base64::Engine;
use sinew_animation::{animate, AnimationEvent, AnimationPlayer, RuntimeClip};
use sinew_gltf::{GltfAsset, LoadOptions};
use sinew_scene::Transform;

#[test]
fn sparse_input_and_sparse_output_sample_as_their_dense_values() {
    let mut bytes = Vec::new();
    // bufferView 0: input sparse indices (UNSIGNED_BYTE 1, 2), padded to 4 bytes.
    bytes.extend([1u8, 2, 0, 0]);
    // bufferView 1: input sparse values: times 0.5 and 1.0 (the base is all zeros).
    for v in [0.5f32, 1.0] {
        bytes.extend(v.to_le_bytes());
    }
    // bufferView 2: output base values: (0,0,0), (1,0,0), (2,0,0).
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0] {
        bytes.extend(v.to_le_bytes());
    }
    // bufferView 3: output sparse index (UNSIGNED_SHORT 2), padded.
    bytes.extend([2u8, 0, 0, 0]);
    // bufferView 4: output sparse value: element 2 becomes (3,0,0).
    for v in [3.0f32, 0.0, 0.0] {
        bytes.extend(v.to_le_bytes());
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bytes)
    );
    let doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "mover"}],
        "buffers": [{"byteLength": bytes.len(), "uri": uri}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 2},
            {"buffer": 0, "byteOffset": 4, "byteLength": 8},
            {"buffer": 0, "byteOffset": 12, "byteLength": 36},
            {"buffer": 0, "byteOffset": 48, "byteLength": 2},
            {"buffer": 0, "byteOffset": 52, "byteLength": 12}
        ],
        "accessors": [
            {"componentType": 5126, "count": 3, "type": "SCALAR", "min": [0.0], "max": [1.0],
             "sparse": {"count": 2,
                "indices": {"bufferView": 0, "componentType": 5121},
                "values": {"bufferView": 1}}},
            {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3",
             "sparse": {"count": 1,
                "indices": {"bufferView": 3, "componentType": 5123},
                "values": {"bufferView": 4}}}
        ],
        "animations": [{"name": "slide",
            "samplers": [{"input": 0, "output": 1}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}],
            "extras": {"markers": [{"time": 0.75, "name": "peak"}, {"time": 0.25, "name": "rise"}]}}]
    });
    let asset = GltfAsset::from_slice(
        serde_json::to_string(&doc).unwrap().as_bytes(),
        &LoadOptions::default(),
    )
    .expect("loads");
    let clip = &asset.animations[0];
    assert_eq!(clip.times, [vec![0.0, 0.5, 1.0]]);
    assert_eq!(
        clip.channels[0].values,
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 3.0, 0.0, 0.0]
    );
    let runtime = RuntimeClip::new(clip).unwrap();
    assert_eq!(runtime.duration(), 1.0);
    let mut cursor = runtime.cursor();
    let mut pose = [Transform::IDENTITY];
    // Linear between the keys: 0.25 s is halfway from (0,0,0) to (1,0,0); 0.75 s halfway
    // from (1,0,0) to the substituted (3,0,0).
    for (t, x) in [(0.25, 0.5), (0.75, 2.0), (1.0, 3.0)] {
        runtime.sample(t, &mut cursor, &mut pose, &mut []).unwrap();
        assert_eq!(pose[0].translation.x, x, "at {t} s");
    }

    // The markers, sorted by time, reported by a player as it passes them.
    let names: Vec<&str> = clip.markers.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["rise", "peak"]);
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    let mut player = AnimationPlayer::new(&instance).unwrap();
    player.record_events(true);
    player.play_named("slide").unwrap();
    let holder = world.spawn((player,));
    animate(&mut world, 0.5);
    animate(&mut world, 0.5);
    let events = world
        .get::<&mut AnimationPlayer>(holder)
        .unwrap()
        .drain_events();
    let marker = |name: &str, time: f32| AnimationEvent::Marker {
        clip: 0,
        marker: names.iter().position(|n| *n == name).unwrap(),
        name: name.into(),
        time,
    };
    assert_eq!(
        events,
        [
            AnimationEvent::Started { clip: 0 },
            marker("rise", 0.25),
            marker("peak", 0.75),
            AnimationEvent::Finished { clip: 0 },
        ]
    );
}
