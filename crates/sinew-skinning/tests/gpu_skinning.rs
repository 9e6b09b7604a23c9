//! GPU back ends against a straightforward CPU reference (and the CPU back end): a hand-built mesh (two influence
//! sets, morph targets on every stream, tangents, odd weight sums) and every skinned or
//! morphed primitive of `../shared/assets`, at several poses, on wgpu and on Vulkan.
//!
//! Without a GPU adapter the tests skip, unless `SINEW_REQUIRE_GPU=1` (CI, on lavapipe): then
//! they fail. Tolerances: positions 1e-4 × the bounding-box diagonal, normals/tangents 1e-3.
#![cfg(any(feature = "wgpu", feature = "vulkan"))]

mod common;

use glam::{Mat3, Mat4, Quat, Vec3, Vec4};
use sinew_scene::{MorphTarget, Primitive};
use sinew_skinning::gpu::{skin_once, GpuBackend, GpuError, PackedMesh, ReadBack, SkinJob};

use common::{assets_dir, models};

/// A deterministic pseudo-random stream (xorshift), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
    fn vec3(&mut self, s: f32) -> Vec3 {
        Vec3::new(self.range(-s, s), self.range(-s, s), self.range(-s, s))
    }
    fn rotation(&mut self, max_angle: f32) -> Quat {
        let axis = self.vec3(1.0).try_normalize().unwrap_or(Vec3::Y);
        Quat::from_axis_angle(axis, self.range(-max_angle, max_angle))
    }
}

fn require_gpu() -> bool {
    std::env::var("SINEW_REQUIRE_GPU").as_deref() == Ok("1")
}

/// `Some(value)`, or `None` (skip) when the back end has no adapter and a GPU is not required.
fn available<T>(backend: &str, r: Result<T, GpuError>) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(GpuError::NoAdapter(msg)) if !require_gpu() => {
            eprintln!("skipping {backend}: no adapter ({msg}); set SINEW_REQUIRE_GPU=1 to fail");
            None
        }
        Err(e) => panic!("{backend} failed to start: {e}"),
    }
}

/// The reference: morph, renormalize weights (all sets; sum 0 → first JOINTS_0 joint), blend
/// matrices, transform, renormalize normals/tangents. Written independently of `PackedMesh`.
struct Reference {
    positions: Vec<[f32; 3]>,
    normals: Option<Vec<[f32; 3]>>,
    tangents: Option<Vec<[f32; 4]>>,
}

fn reference(prim: &Primitive, skinned: bool, joints: &[Mat4], weights: &[f32]) -> Reference {
    let n = prim.vertex_count;
    let mut positions = Vec::with_capacity(n);
    let mut normals = prim.normals.as_ref().map(|_| Vec::with_capacity(n));
    let mut tangents = prim.tangents.as_ref().map(|_| Vec::with_capacity(n));
    let sets = if skinned {
        prim.joints.len().min(prim.weights.len())
    } else {
        0
    };
    for v in 0..n {
        let mut p = Vec3::from(prim.positions[v]);
        let mut nn = prim
            .normals
            .as_ref()
            .map_or(Vec3::ZERO, |s| Vec3::from(s[v]));
        let mut t = prim
            .tangents
            .as_ref()
            .map_or(Vec4::ZERO, |s| Vec4::from(s[v]));
        for (k, target) in prim.targets.iter().enumerate() {
            let w = weights[k];
            if let Some(d) = &target.positions {
                p += w * Vec3::from(d[v]);
            }
            if let Some(d) = &target.normals {
                nn += w * Vec3::from(d[v]);
            }
            if let Some(d) = &target.tangents {
                t += (w * Vec3::from(d[v])).extend(0.0);
            }
        }
        if sets > 0 {
            let sum: f32 = (0..sets).flat_map(|s| prim.weights[s][v]).sum();
            let mut m = Mat4::ZERO;
            if sum > 0.0 {
                for s in 0..sets {
                    for c in 0..4 {
                        let w = prim.weights[s][v][c] / sum;
                        if w != 0.0 {
                            m += joints[prim.joints[s][v][c] as usize] * w;
                        }
                    }
                }
            } else {
                m = joints[prim.joints[0][v][0] as usize];
            }
            p = m.transform_point3(p);
            let m3 = Mat3::from_mat4(m);
            nn = m3 * nn;
            t = (m3 * t.truncate()).extend(t.w);
        }
        positions.push(p.to_array());
        if let Some(out) = &mut normals {
            out.push(nn.normalize_or_zero().to_array());
        }
        if let Some(out) = &mut tangents {
            out.push(t.truncate().normalize_or_zero().extend(t.w).to_array());
        }
    }
    Reference {
        positions,
        normals,
        tangents,
    }
}

/// One test case: a primitive, its joint count (0 = morph only) and, per instance, joint
/// matrices and morph weights.
struct Case {
    name: String,
    prim: Primitive,
    joint_count: usize,
    poses: Vec<(Vec<Mat4>, Vec<f32>)>,
}

/// The CPU back end's result (`SkinningJob`, the official implementation) for one pose.
fn cpu_backend(case: &Case, joints: &[Mat4], weights: &[f32]) -> Reference {
    let prim = &case.prim;
    let n = prim.vertex_count;
    let influences = (case.joint_count > 0)
        .then(|| sinew_skinning::Influences::from_primitive(prim, case.joint_count).unwrap())
        .flatten();
    let mut positions = vec![[0.0; 3]; n];
    let mut normals = prim.normals.as_ref().map(|_| vec![[0.0; 3]; n]);
    let mut tangents = prim.tangents.as_ref().map(|_| vec![[0.0; 4]; n]);
    let mut job = sinew_skinning::SkinningJob::new(&prim.positions, &mut positions)
        .morph(&prim.targets, weights);
    if let (Some(src), Some(dst)) = (&prim.normals, &mut normals) {
        job = job.normals(src, dst);
    }
    if let (Some(src), Some(dst)) = (&prim.tangents, &mut tangents) {
        job = job.tangents(src, dst);
    }
    if let Some(influences) = &influences {
        job = job.skin(joints, influences);
    }
    job.run()
        .unwrap_or_else(|e| panic!("{}: CPU back end: {e}", case.name));
    Reference {
        positions,
        normals,
        tangents,
    }
}

fn compare(case: &Case, backend: &str, got: &ReadBack) {
    // Against this file's scalar reference, then against the CPU back end.
    let cpu: Vec<Reference> = case
        .poses
        .iter()
        .map(|(j, w)| cpu_backend(case, j, w))
        .collect();
    compare_with(case, backend, got, "reference", None);
    compare_with(case, backend, got, "cpu", Some(cpu));
}

fn compare_with(
    case: &Case,
    backend: &str,
    got: &ReadBack,
    what: &str,
    given: Option<Vec<Reference>>,
) {
    let mut lo = Vec3::splat(f32::MAX);
    let mut hi = Vec3::splat(f32::MIN);
    let refs: Vec<Reference> = given.unwrap_or_else(|| {
        case.poses
            .iter()
            .map(|(j, w)| reference(&case.prim, case.joint_count > 0, j, w))
            .collect()
    });
    for r in &refs {
        for p in &r.positions {
            lo = lo.min(Vec3::from(*p));
            hi = hi.max(Vec3::from(*p));
        }
    }
    let tol_p = 1e-4 * (hi - lo).length().max(0.1);
    let (mut dp, mut dn, mut dt) = (0.0f32, 0.0f32, 0.0f32);
    for (i, r) in refs.iter().enumerate() {
        let range = got.instance_range(i as u32);
        for (a, b) in got.positions[range.clone()].iter().zip(&r.positions) {
            dp = dp.max((Vec3::from(*a) - Vec3::from(*b)).abs().max_element());
        }
        match (&got.normals, &r.normals) {
            (Some(g), Some(e)) => {
                for (a, b) in g[range.clone()].iter().zip(e) {
                    dn = dn.max((Vec3::from(*a) - Vec3::from(*b)).abs().max_element());
                }
            }
            (None, None) => {}
            _ => panic!("{}: {backend}: normals present on one side only", case.name),
        }
        match (&got.tangents, &r.tangents) {
            (Some(g), Some(e)) => {
                for (a, b) in g[range.clone()].iter().zip(e) {
                    dt = dt.max((Vec4::from(*a) - Vec4::from(*b)).abs().max_element());
                }
            }
            (None, None) => {}
            _ => panic!(
                "{}: {backend}: tangents present on one side only",
                case.name
            ),
        }
    }
    eprintln!(
        "{backend:6} vs {what:9} {:60} {} inst × {} verts: max |Δp| {dp:.2e} (tol {tol_p:.1e}), |Δn| {dn:.2e}, |Δt| {dt:.2e}",
        case.name,
        case.poses.len(),
        case.prim.vertex_count
    );
    assert!(
        dp <= tol_p,
        "{}: {backend}: positions differ by {dp} > {tol_p}",
        case.name
    );
    assert!(
        dn <= 1e-3,
        "{}: {backend}: normals differ by {dn}",
        case.name
    );
    assert!(
        dt <= 1e-3,
        "{}: {backend}: tangents differ by {dt}",
        case.name
    );
    assert_eq!(
        got.positions.len(),
        case.poses.len() * case.prim.vertex_count
    );
}

fn flatten(case: &Case) -> (Vec<Mat4>, Vec<f32>) {
    let j = case
        .poses
        .iter()
        .flat_map(|(j, _)| j.iter().copied())
        .collect();
    let w = case
        .poses
        .iter()
        .flat_map(|(_, w)| w.iter().copied())
        .collect();
    (j, w)
}

/// Skins every case on `backend`, all batches in one submission as an engine would, and
/// compares each with the reference.
fn run_on(backend: GpuBackend, name: &str, cases: &[Case]) {
    let packed: Vec<PackedMesh> = cases
        .iter()
        .map(|c| PackedMesh::from_primitive(&c.prim, c.joint_count).expect(&c.name))
        .collect();
    let poses: Vec<_> = cases.iter().map(flatten).collect();
    let jobs: Vec<SkinJob> = cases
        .iter()
        .zip(&packed)
        .zip(&poses)
        .map(|((case, mesh), (j, w))| SkinJob {
            mesh,
            instances: case.poses.len() as u32,
            joint_matrices: j,
            morph_weights: w,
        })
        .collect();
    let Some(outputs) = available(name, skin_once(backend, &jobs)) else {
        return;
    };
    for (case, out) in cases.iter().zip(&outputs) {
        compare(case, name, out);
    }
}

fn run_all(cases: &[Case]) {
    #[cfg(feature = "wgpu")]
    run_on(GpuBackend::Wgpu, "wgpu", cases);
    #[cfg(feature = "vulkan")]
    run_on(GpuBackend::Vulkan, "vulkan", cases);
}

/// 301 vertices, 7 joints, two influence sets, 3 morph targets (positions, normals, tangents;
/// one target without normals), weight sums 0, 0.5, 1 and 2, random poses.
fn hand_built(tangents: bool, rng: &mut Rng) -> Case {
    let n = 301;
    let joints = 7u16;
    let mut prim = Primitive {
        vertex_count: n,
        ..Default::default()
    };
    prim.positions = (0..n).map(|_| rng.vec3(2.0).to_array()).collect();
    prim.normals = Some(
        (0..n)
            .map(|_| rng.vec3(1.0).normalize().to_array())
            .collect(),
    );
    if tangents {
        prim.tangents = Some(
            (0..n)
                .map(|v| {
                    let w = if v % 3 == 0 { -1.0 } else { 1.0 };
                    rng.vec3(1.0).normalize().extend(w).to_array()
                })
                .collect(),
        );
    }
    for _set in 0..2 {
        let mut js = Vec::new();
        let mut ws = Vec::new();
        for v in 0..n {
            let j = [0; 4].map(|_| (rng.next() * joints as f32) as u16 % joints);
            let mut w = [0; 4].map(|_| rng.next());
            let target_sum = [1.0, 0.5, 2.0, 0.0][v % 4] / 2.0; // over both sets
            let s: f32 = w.iter().sum();
            w = w.map(|x| x / s * target_sum);
            if v % 7 == 0 {
                w[1] = 0.0;
            }
            js.push(j);
            ws.push(w);
        }
        prim.joints.push(js);
        prim.weights.push(ws);
    }
    let deltas = |rng: &mut Rng, s: f32| Some((0..n).map(|_| rng.vec3(s).to_array()).collect());
    prim.targets = vec![
        MorphTarget {
            positions: deltas(rng, 0.5),
            normals: deltas(rng, 0.3),
            tangents: if tangents { deltas(rng, 0.3) } else { None },
        },
        MorphTarget {
            positions: deltas(rng, 0.5),
            normals: None,
            tangents: None,
        },
        MorphTarget {
            positions: None,
            normals: deltas(rng, 0.3),
            tangents: if tangents { deltas(rng, 0.3) } else { None },
        },
    ];
    let mut poses = Vec::new();
    for i in 0..5 {
        let mats = (0..joints)
            .map(|_| {
                Mat4::from_scale_rotation_translation(
                    Vec3::new(
                        rng.range(0.5, 1.5),
                        rng.range(0.5, 1.5),
                        rng.range(0.5, 1.5),
                    ),
                    rng.rotation(3.0),
                    rng.vec3(3.0),
                )
            })
            .collect();
        let weights = if i == 0 {
            vec![0.0; 3]
        } else {
            (0..3).map(|_| rng.range(-0.5, 1.0)).collect()
        };
        poses.push((mats, weights));
    }
    Case {
        name: format!("hand-built (tangents: {tangents})"),
        prim,
        joint_count: joints as usize,
        poses,
    }
}

#[test]
fn hand_built_meshes_match_reference() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut morph_only = hand_built(true, &mut rng);
    morph_only.name = "hand-built, morph only".into();
    morph_only.joint_count = 0;
    for p in &mut morph_only.poses {
        p.0.clear();
    }
    let cases = vec![
        hand_built(true, &mut rng),
        hand_built(false, &mut rng),
        morph_only,
    ];
    run_all(&cases);
}

#[test]
fn a_rigidly_bound_vertex_moves_with_its_joint() {
    // Independent of the reference: one joint, weight 0.3 (renormalized to 1).
    let m = Mat4::from_rotation_translation(Quat::from_rotation_z(1.0), Vec3::new(1.0, 2.0, 3.0));
    let prim = Primitive {
        vertex_count: 1,
        positions: vec![[1.0, 0.0, 0.0]],
        normals: Some(vec![[0.0, 1.0, 0.0]]),
        joints: vec![vec![[1, 0, 0, 0]]],
        weights: vec![vec![[0.3, 0.0, 0.0, 0.0]]],
        ..Default::default()
    };
    let packed = PackedMesh::from_primitive(&prim, 2).unwrap();
    let expect_p = m.transform_point3(Vec3::X);
    let expect_n = m.transform_vector3(Vec3::Y);
    let check = |r: ReadBack| {
        assert!(
            Vec3::from(r.positions[0]).abs_diff_eq(expect_p, 1e-5),
            "{:?}",
            r.positions
        );
        assert!(Vec3::from(r.normals.unwrap()[0]).abs_diff_eq(expect_n, 1e-5));
    };
    let joints = [Mat4::IDENTITY, m];
    #[cfg(feature = "wgpu")]
    if let Some(s) = available(
        "wgpu",
        sinew_skinning::gpu::wgpu_backend::WgpuSkinner::standalone(),
    ) {
        let mesh = s.upload_mesh(&packed).unwrap();
        let mut b = s.create_batch(&mesh, 1).unwrap();
        assert!(s.write_pose(&mut b, &joints[..1], &[]).is_err());
        s.write_pose(&mut b, &joints, &[]).unwrap();
        s.skin(&[&b]).unwrap();
        check(s.read_back(&b).unwrap());
    }
    #[cfg(feature = "vulkan")]
    if let Some(mut s) = available(
        "vulkan",
        sinew_skinning::gpu::vulkan::VulkanSkinner::standalone(),
    ) {
        let mesh = s.upload_mesh(&packed).unwrap();
        let mut b = s.create_batch(&mesh, 1).unwrap();
        assert!(s.write_pose(&mut b, &joints[..1], &[]).is_err());
        s.write_pose(&mut b, &joints, &[]).unwrap();
        s.skin(&[&b]).unwrap();
        check(s.read_back(&b).unwrap());
    }
}

fn asset_cases(asset: &sinew_gltf::GltfAsset, rel: &str) -> Vec<Case> {
    let count = asset.nodes.len();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03 ^ rel.len() as u64);
    // Pose 0: rest; poses 1–3: every node's rotation perturbed by up to ~0.6 rad (a node
    // with a `matrix` keeps it at rest and uses its decomposition when perturbed).
    let poses: Vec<Vec<Mat4>> = (0..4)
        .map(|pose| {
            let local: Vec<Mat4> = asset
                .nodes
                .iter()
                .map(|n| match (pose, n.matrix) {
                    (0, Some(m)) => m,
                    _ => {
                        let t = &n.transform;
                        let r = if pose == 0 {
                            t.rotation
                        } else {
                            rng.rotation(0.6) * t.rotation
                        };
                        Mat4::from_scale_rotation_translation(t.scale, r, t.translation)
                    }
                })
                .collect();
            (0..count)
                .map(|mut i| {
                    let mut m = local[i];
                    while let Some(p) = asset.nodes[i].parent {
                        m = local[p] * m;
                        i = p;
                    }
                    m
                })
                .collect()
        })
        .collect();
    let mut cases = Vec::new();
    for (ni, node) in asset.nodes.iter().enumerate() {
        let Some(mesh) = node.mesh.map(|m| &asset.meshes[m]) else {
            continue;
        };
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            if prim.positions.is_empty() {
                continue;
            }
            let skin = node
                .skin
                .map(|s| &asset.skins[s])
                .filter(|_| prim.is_skinnable());
            if skin.is_none() && prim.targets.is_empty() {
                continue;
            }
            let mut case = Case {
                name: format!("{rel} node {ni} prim {pi}"),
                joint_count: skin.map_or(0, |s| s.joints.len()),
                prim: prim.clone(),
                poses: Vec::new(),
            };
            for (k, globals) in poses.iter().enumerate() {
                let mut mats = Vec::new();
                if let Some(skin) = skin {
                    let jg: Vec<Mat4> = skin.joints.iter().map(|&j| globals[j]).collect();
                    mats.resize(jg.len(), Mat4::ZERO);
                    sinew_skinning::compute_joint_matrices(
                        globals[ni],
                        &jg,
                        &skin.inverse_bind_matrices,
                        &mut mats,
                    )
                    .unwrap();
                }
                let weights = (0..prim.targets.len())
                    .map(|_| if k == 0 { 0.0 } else { rng.range(0.0, 1.0) })
                    .collect();
                case.poses.push((mats, weights));
            }
            cases.push(case);
        }
    }
    cases
}

#[test]
fn every_skinned_or_morphed_asset_matches_reference() {
    let Some(root) = assets_dir() else { return };
    let mut cases = Vec::new();
    for path in models(&root) {
        let rel = path
            .strip_prefix(&root)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let asset =
            sinew_gltf::GltfAsset::from_path(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        cases.extend(asset_cases(&asset, &rel));
    }
    // The built-in demo asset (skinned, tangents, non-identity mesh node) too.
    cases.extend(asset_cases(&sinew_gltf::GltfAsset::demo(), "demo"));
    let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
    // The shared assets have skinned (Fox, RiggedFigure, SimpleSkin, …) and morphed
    // (AnimatedMorphCube, SimpleMorph) models; finding none means the loader above is broken.
    assert!(names.iter().any(|n| n.contains("Fox")), "{names:?}");
    assert!(names.iter().any(|n| n.contains("SimpleMorph")), "{names:?}");
    assert!(names.iter().any(|n| n.starts_with("demo")), "{names:?}");
    run_all(&cases);
}

#[cfg(feature = "wgpu")]
#[test]
fn wgpu_device_lost_is_an_error_not_a_panic() {
    use sinew_skinning::gpu::wgpu_backend::WgpuSkinner;
    let Some(s) = available("wgpu", WgpuSkinner::standalone()) else {
        return;
    };
    let prim = Primitive {
        vertex_count: 1,
        positions: vec![[0.0; 3]],
        joints: vec![vec![[0; 4]]],
        weights: vec![vec![[1.0, 0.0, 0.0, 0.0]]],
        ..Default::default()
    };
    let mesh = s
        .upload_mesh(&PackedMesh::from_primitive(&prim, 1).unwrap())
        .unwrap();
    let mut batch = s.create_batch(&mesh, 2).unwrap();
    s.device().destroy();
    let r = s
        .write_pose(&mut batch, &[Mat4::IDENTITY; 2], &[])
        .and_then(|()| s.skin(&[&batch]).map(|_| ()))
        .and_then(|()| s.read_back(&batch).map(|_| ()));
    assert!(matches!(r, Err(GpuError::DeviceLost(_))), "{r:?}");
    assert!(matches!(
        s.create_batch(&mesh, 1),
        Err(GpuError::DeviceLost(_))
    ));
}

/// Several frames submitted without waiting each read their own copy of the pose (the
/// Vulkan back end keeps `FRAMES_IN_FLIGHT` copies, wgpu stages each write), and a pose for
/// fewer instances than the batch holds skins only those: the others keep their last output.
#[test]
fn frames_in_flight_and_partial_batches() {
    let prim = Primitive {
        vertex_count: 1,
        positions: vec![[1.0, 0.0, 0.0]],
        joints: vec![vec![[0, 0, 0, 0]]],
        weights: vec![vec![[1.0, 0.0, 0.0, 0.0]]],
        ..Default::default()
    };
    let packed = PackedMesh::from_primitive(&prim, 1).unwrap();
    let pose = |frame: usize, instances: usize| -> Vec<Mat4> {
        (0..instances)
            .map(|i| Mat4::from_translation(Vec3::new(frame as f32, i as f32, 0.0)))
            .collect()
    };
    let check = |r: ReadBack, backend: &str| {
        // Instance 0 has the last frame (9); instance 1 stopped at frame 8.
        assert_eq!(
            r.positions,
            [[10.0, 0.0, 0.0], [9.0, 1.0, 0.0]],
            "{backend}"
        );
    };
    #[cfg(feature = "wgpu")]
    if let Some(s) = available(
        "wgpu",
        sinew_skinning::gpu::wgpu_backend::WgpuSkinner::standalone(),
    ) {
        let mesh = s.upload_mesh(&packed).unwrap();
        let mut b = s.create_batch(&mesh, 2).unwrap();
        for frame in 0..9 {
            s.write_pose(&mut b, &pose(frame, 2), &[]).unwrap();
            s.skin(&[&b]).unwrap();
        }
        s.write_pose(&mut b, &pose(9, 1), &[]).unwrap();
        assert_eq!(b.active_instances(), 1);
        s.skin(&[&b]).unwrap();
        s.wait().unwrap();
        check(s.read_back(&b).unwrap(), "wgpu");
    }
    #[cfg(feature = "vulkan")]
    if let Some(mut s) = available(
        "vulkan",
        sinew_skinning::gpu::vulkan::VulkanSkinner::standalone(),
    ) {
        let mesh = s.upload_mesh(&packed).unwrap();
        let mut b = s.create_batch(&mesh, 2).unwrap();
        for frame in 0..9 {
            s.write_pose(&mut b, &pose(frame, 2), &[]).unwrap();
            s.submit(&[&b]).unwrap();
        }
        s.write_pose(&mut b, &pose(9, 1), &[]).unwrap();
        assert_eq!(b.active_instances(), 1);
        s.submit(&[&b]).unwrap();
        s.wait().unwrap();
        check(s.read_back(&b).unwrap(), "vulkan");
    }
}
