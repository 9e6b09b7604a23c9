//! A GPU device lost in the middle of a frame (wgpu back end, feature `wgpu`): the calls that
//! follow return `GpuError`s instead of panicking, and a skinner on a new device works.
//! The loss is made with `wgpu::Device::destroy`, between the pose upload and the dispatch.
//! Skips without a GPU adapter unless `SINEW_REQUIRE_GPU=1` (CI, on lavapipe).
#![cfg(feature = "wgpu")]

use sinew::glam::Mat4;
use sinew::gltf::GltfAsset;
use sinew::skinning::gpu::wgpu_backend::{WgpuBatch, WgpuSkinner};
use sinew::skinning::gpu::{GpuError, PackedMesh};

fn skinner() -> Option<WgpuSkinner> {
    match WgpuSkinner::standalone() {
        Ok(s) => Some(s),
        Err(GpuError::NoAdapter(msg))
            if std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1") =>
        {
            eprintln!("skipping: no adapter ({msg}); set SINEW_REQUIRE_GPU=1 to fail");
            None
        }
        Err(e) => panic!("wgpu failed to start: {e}"),
    }
}

/// The demo's skinned body as two instances, posed at rest.
fn batch(
    skinner: &WgpuSkinner,
    asset: &GltfAsset,
) -> Result<(WgpuBatch, Vec<Mat4>, Vec<f32>), GpuError> {
    let joints = asset.skins[0].joints.len();
    let primitive = &asset.meshes[0].primitives[0];
    let packed = PackedMesh::from_primitive(primitive, joints)?;
    let mesh = skinner.upload_mesh(&packed)?;
    let batch = skinner.create_batch(&mesh, 2)?;
    let matrices = vec![Mat4::IDENTITY; joints * 2];
    let weights = vec![0.0; asset.meshes[0].morph_target_count() * 2];
    Ok((batch, matrices, weights))
}

fn frame(
    skinner: &WgpuSkinner,
    batch: &mut WgpuBatch,
    m: &[Mat4],
    w: &[f32],
) -> Result<(), GpuError> {
    skinner.write_pose(batch, m, w)?;
    skinner.skin(&[batch])?;
    skinner.wait()?;
    skinner.read_back(batch).map(|_| ())
}

#[test]
fn a_lost_device_is_an_error_and_a_new_device_works() {
    let asset = GltfAsset::demo();
    let Some(first) = skinner() else { return };
    let (mut b, m, w) = batch(&first, &asset).unwrap();
    frame(&first, &mut b, &m, &w).expect("a frame before the loss");

    // Mid-frame: the pose is uploaded, then the device goes.
    first.write_pose(&mut b, &m, &w).unwrap();
    first.device().destroy();
    let after = first
        .skin(&[&b])
        .and_then(|_| first.wait())
        .and_then(|_| first.read_back(&b).map(|_| ()));
    assert!(
        after.is_err(),
        "work on a destroyed device reported success"
    );
    // Every later call on the old skinner is an error too, never a panic.
    assert!(frame(&first, &mut b, &m, &w).is_err());
    assert!(batch(&first, &asset).is_err());

    // A new device: the engine recreates the skinner and carries on.
    let second = skinner().expect("a second device");
    let (mut b2, m2, w2) = batch(&second, &asset).unwrap();
    frame(&second, &mut b2, &m2, &w2).expect("a frame on the new device");
}
