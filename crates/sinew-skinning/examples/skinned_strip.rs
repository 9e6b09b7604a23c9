//! A tiny skinned mesh built by hand: a vertical strip of six vertices on a two-joint
//! skeleton (like the glTF tutorial's SimpleSkin), bent by rotating the upper joint.
//!
//! Run with `cargo run -p sinew-skinning --example skinned_strip`.

use std::sync::Arc;

use glam::{Mat4, Quat, Vec3};
use sinew_scene::{GlobalTransform, Mesh, MeshBinding, Primitive, Skin, SkinBinding};
use sinew_skinning::{SkinnedMesh, SkinningSystem};

fn main() {
    // Vertices at heights 0, 0.5, …, 2.5; the lower ones follow joint 0 (at y = 0), the upper
    // ones joint 1 (at y = 1), blending in between.
    let heights = [0.0f32, 0.5, 1.0, 1.5, 2.0, 2.5];
    let positions: Vec<[f32; 3]> = heights.iter().map(|&y| [0.0, y, 0.0]).collect();
    let weights: Vec<[f32; 4]> = heights
        .iter()
        .map(|&y| {
            let upper = (y - 0.5).clamp(0.0, 1.0);
            [1.0 - upper, upper, 0.0, 0.0]
        })
        .collect();
    let primitive = Primitive {
        vertex_count: positions.len(),
        normals: Some(vec![[0.0, 0.0, 1.0]; positions.len()]),
        positions,
        joints: vec![vec![[0, 1, 0, 0]; heights.len()]],
        weights: vec![weights],
        ..Default::default()
    };
    let mesh = Arc::new(Mesh {
        name: Some("strip".into()),
        primitives: vec![primitive],
        weights: vec![],
    });
    // Bind pose: joint 0 at the origin, joint 1 one unit up.
    let bind = [Mat4::IDENTITY, Mat4::from_translation(Vec3::Y)];
    let skin = Arc::new(Skin {
        name: None,
        joints: vec![1, 2],
        inverse_bind_matrices: bind.iter().map(|m| m.inverse()).collect(),
        skeleton: Some(1),
    });

    let mut world = hecs::World::new();
    // Transform propagation would write these; here they are set by hand: joint 1 bent 90°
    // about z, and the mesh node moved 10 units along x (skinned vertices come out in its
    // space, so the engine draws them with its GlobalTransform).
    let root = world.spawn((GlobalTransform::IDENTITY,));
    let bent = Mat4::from_rotation_translation(
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        Vec3::Y,
    );
    let upper = world.spawn((GlobalTransform::from_mat4(bent),));
    let mesh_node = world.spawn((
        MeshBinding {
            mesh,
            mesh_index: 0,
            materials: vec![None],
        },
        SkinBinding {
            skin,
            skin_index: 0,
            joints: vec![root, upper],
            skeleton: Some(root),
        },
        GlobalTransform::from_mat4(Mat4::from_translation(Vec3::X * 10.0)),
    ));

    let mut skinning = SkinningSystem::new();
    let report = skinning.run(&mut world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);

    let node_global = world.get::<&GlobalTransform>(mesh_node).unwrap().0;
    let skinned = world.get::<&SkinnedMesh>(mesh_node).unwrap();
    println!("kernel: {}", sinew_skinning::selected_target());
    for (p, n) in skinned.primitives[0]
        .positions
        .iter()
        .zip(skinned.primitives[0].normals.as_ref().unwrap())
    {
        let world_p = node_global.transform_point3(Vec3::from(*p));
        println!(
            "mesh space {p:>+5.2?}  world {:>+5.2?}  normal {n:>+5.2?}",
            world_p.to_array()
        );
    }
}
