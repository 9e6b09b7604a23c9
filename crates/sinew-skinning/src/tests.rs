//! Unit tests of the job and the system, on meshes built by hand.

use std::sync::Arc;

use glam::{Mat4, Quat, Vec3};
use sinew_scene::{
    GlobalTransform, Mesh, MeshBinding, MorphTarget, MorphWeights, Primitive, Skin, SkinBinding,
};

use crate::reference::{self, ReferenceInput};
use crate::*;

/// Small deterministic generator (xorshift), so the tests need no `rand`.
struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn s(&mut self) -> f32 {
        self.f() * 2.0 - 1.0
    }
    fn v3(&mut self) -> [f32; 3] {
        [self.s(), self.s(), self.s()]
    }
    fn unit(&mut self) -> [f32; 3] {
        Vec3::from(self.v3()).normalize_or(Vec3::X).to_array()
    }
    fn below(&mut self, n: usize) -> usize {
        ((self.f() * n as f32) as usize).min(n - 1)
    }
    fn mat(&mut self) -> Mat4 {
        Mat4::from_scale_rotation_translation(
            Vec3::new(0.5 + self.f(), 0.5 + self.f(), 0.5 + self.f()),
            Quat::from_euler(
                glam::EulerRot::XYZ,
                self.s() * 3.0,
                self.s() * 3.0,
                self.s() * 3.0,
            ),
            Vec3::from(self.v3()) * 5.0,
        )
    }
}

/// One JOINTS_n set: four random joint indices below `joints` a vertex.
fn random_joints(rng: &mut Rng, vertices: usize, joints: usize) -> Vec<[u16; 4]> {
    (0..vertices)
        .map(|_| [0; 4].map(|_: u16| rng.below(joints) as u16))
        .collect()
}

/// A random primitive: `sets` influence sets with random (unnormalized) weights, normals,
/// tangents and `targets` morph targets.
fn random_primitive(
    rng: &mut Rng,
    vertices: usize,
    joints: usize,
    sets: usize,
    targets: usize,
) -> Primitive {
    let mut p = Primitive {
        vertex_count: vertices,
        positions: (0..vertices).map(|_| rng.v3()).collect(),
        normals: Some((0..vertices).map(|_| rng.unit()).collect()),
        tangents: Some(
            (0..vertices)
                .map(|i| {
                    let [x, y, z] = rng.unit();
                    [x, y, z, if i % 3 == 0 { -1.0 } else { 1.0 }]
                })
                .collect(),
        ),
        ..Default::default()
    };
    for _ in 0..sets {
        p.joints.push(random_joints(rng, vertices, joints));
        p.weights.push(
            (0..vertices)
                .map(|_| [0; 4].map(|_: u8| if rng.f() < 0.2 { 0.0 } else { rng.f() }))
                .collect(),
        );
    }
    for _ in 0..targets {
        p.targets.push(MorphTarget {
            positions: Some((0..vertices).map(|_| rng.v3()).collect()),
            normals: Some((0..vertices).map(|_| rng.v3().map(|x| x * 0.3)).collect()),
            tangents: Some((0..vertices).map(|_| rng.v3().map(|x| x * 0.3)).collect()),
        });
    }
    p
}

struct Out {
    p: Vec<[f32; 3]>,
    n: Vec<[f32; 3]>,
    t: Vec<[f32; 4]>,
}

/// The bits of a job's outputs.
fn bits(o: &Out) -> Vec<u32> {
    o.p.iter()
        .flatten()
        .chain(o.n.iter().flatten())
        .chain(o.t.iter().flatten())
        .map(|x| x.to_bits())
        .collect()
}

fn run_job(prim: &Primitive, mats: &[Mat4], weights: &[f32], parallel: Option<usize>) -> Out {
    run_job_with(prim, mats, weights, parallel, InfluenceOptions::default())
}

fn run_job_with(
    prim: &Primitive,
    mats: &[Mat4],
    weights: &[f32],
    parallel: Option<usize>,
    options: InfluenceOptions,
) -> Out {
    let n = prim.vertex_count;
    let mut o = Out {
        p: vec![[0.0; 3]; n],
        n: vec![[0.0; 3]; n],
        t: vec![[0.0; 4]; n],
    };
    let inf = prim.is_skinnable().then(|| {
        Influences::with_options(&prim.joints, &prim.weights, mats.len(), options).unwrap()
    });
    let mut job = SkinningJob::new(&prim.positions, &mut o.p)
        .normals(prim.normals.as_ref().unwrap(), &mut o.n)
        .tangents(prim.tangents.as_ref().unwrap(), &mut o.t)
        .morph(&prim.targets, weights);
    if let Some(inf) = &inf {
        job = job.skin(mats, inf);
    }
    job.validate().unwrap();
    match parallel {
        Some(chunk) => job.run_parallel(chunk).unwrap(),
        None => job.run().unwrap(),
    }
    o
}

fn reference_of(prim: &Primitive, mats: &[Mat4], weights: &[f32]) -> reference::ReferenceOutput {
    reference::deform(
        &ReferenceInput {
            positions: &prim.positions,
            normals: prim.normals.as_deref(),
            tangents: prim.tangents.as_deref(),
            joints: &prim.joints,
            weights: &prim.weights,
            targets: &prim.targets,
            morph_weights: weights,
        },
        mats,
    )
}

/// `out`'s positions and normals (renormalized) in world space, moved by the mesh node's
/// global transform `g`: skinned output is in the mesh node's space.
fn to_world(out: &SkinnedVertices, g: Mat4) -> (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>) {
    let positions = out
        .positions
        .iter()
        .map(|p| g.transform_point3(Vec3::from(*p)).to_array())
        .collect();
    let normals = out.normals.as_ref().map(|n| {
        n.iter()
            .map(|n| g.transform_vector3(Vec3::from(*n)).normalize().to_array())
            .collect()
    });
    (positions, normals)
}

fn assert_close<const K: usize>(a: &[[f32; K]], b: &[[f32; K]], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        for k in 0..K {
            let scale = 1.0f32.max(y[k].abs());
            assert!(
                (x[k] - y[k]).abs() <= tol * scale,
                "{what}[{i}]: {x:?} vs {y:?}"
            );
        }
    }
}

#[test]
fn vertex_bound_to_one_joint_moves_rigidly() {
    let mut rng = Rng(7);
    let joint = rng.mat();
    let mats = [Mat4::IDENTITY, joint];
    let mut prim = random_primitive(&mut rng, 5, 2, 1, 0);
    for (j, w) in prim.joints[0].iter_mut().zip(&mut prim.weights[0]) {
        *j = [1, 0, 0, 0];
        *w = [1.0, 0.0, 0.0, 0.0];
    }
    let o = run_job(&prim, &mats, &[], None);
    let normal_matrix = glam::Mat3::from_mat4(joint);
    for v in 0..5 {
        let p = joint.transform_point3(Vec3::from(prim.positions[v]));
        assert!(Vec3::from(o.p[v]).abs_diff_eq(p, 1e-5), "{v}");
        let n = (normal_matrix * Vec3::from(prim.normals.as_ref().unwrap()[v])).normalize();
        assert!(Vec3::from(o.n[v]).abs_diff_eq(n, 1e-5), "{v}");
        let t = prim.tangents.as_ref().unwrap()[v];
        let tt = (normal_matrix * Vec3::new(t[0], t[1], t[2])).normalize();
        assert!(Vec3::from_slice(&o.t[v][..3]).abs_diff_eq(tt, 1e-5));
        assert_eq!(o.t[v][3], t[3], "tangent w is kept");
    }
}

#[test]
fn weights_summing_to_half_or_two_are_renormalized() {
    let mut rng = Rng(11);
    let mats: Vec<Mat4> = (0..4).map(|_| rng.mat()).collect();
    let mut prim = random_primitive(&mut rng, 64, 4, 1, 0);
    for w in &mut prim.weights[0] {
        let s: f32 = w.iter().sum();
        *w = if s > 0.0 {
            w.map(|x| x / s)
        } else {
            [1.0, 0.0, 0.0, 0.0]
        };
    }
    let unit = run_job(&prim, &mats, &[], None);
    for scale in [0.5f32, 2.0] {
        let mut scaled = prim.clone();
        for w in &mut scaled.weights[0] {
            *w = w.map(|x| x * scale);
        }
        let o = run_job(&scaled, &mats, &[], None);
        assert_close(&o.p, &unit.p, 1e-5, "positions");
        assert_close(&o.n, &unit.n, 1e-5, "normals");
    }
}

#[test]
fn zero_sum_vertex_is_bound_to_its_first_joint() {
    let mut rng = Rng(3);
    let mats: Vec<Mat4> = (0..3).map(|_| rng.mat()).collect();
    let mut prim = random_primitive(&mut rng, 1, 3, 1, 0);
    prim.joints[0][0] = [2, 1, 0, 1];
    prim.weights[0][0] = [0.0; 4];
    let o = run_job(&prim, &mats, &[], None);
    let p = mats[2].transform_point3(Vec3::from(prim.positions[0]));
    assert!(Vec3::from(o.p[0]).abs_diff_eq(p, 1e-5));
}

#[test]
fn eight_influences_equal_the_mesh_split_by_hand() {
    // LBS is linear in the blended matrix: with s_0, s_1 the share of each set in the vertex's
    // total weight, skin(8 influences) = s_0 · skin(set 0 alone) + s_1 · skin(set 1 alone).
    let mut rng = Rng(5);
    let mats: Vec<Mat4> = (0..12).map(|_| rng.mat()).collect();
    let mut prim = random_primitive(&mut rng, 200, 12, 2, 0);
    for v in 0..200 {
        // Every weight non-zero, so each vertex really has eight influences.
        for s in 0..2 {
            prim.weights[s][v] = prim.weights[s][v].map(|w| w + 0.05);
        }
    }
    // Wide: the identity holds to float rounding only with the weights as renormalized.
    let wide = InfluenceOptions {
        encoding: InfluenceEncoding::Wide,
        sort_by_count: true,
    };
    let both = run_job_with(&prim, &mats, &[], None, wide);
    assert_eq!(
        Influences::from_primitive(&prim, 12)
            .unwrap()
            .unwrap()
            .groups(),
        2
    );
    let split = |s: usize| {
        let mut p = prim.clone();
        p.joints = vec![prim.joints[s].clone()];
        p.weights = vec![prim.weights[s].clone()];
        run_job_with(&p, &mats, &[], None, wide)
    };
    let (a, b) = (split(0), split(1));
    for v in 0..200 {
        let s0: f32 = prim.weights[0][v].iter().sum();
        let s1: f32 = prim.weights[1][v].iter().sum();
        let (f0, f1) = (s0 / (s0 + s1), s1 / (s0 + s1));
        let expect = Vec3::from(a.p[v]) * f0 + Vec3::from(b.p[v]) * f1;
        assert!(Vec3::from(both.p[v]).abs_diff_eq(expect, 1e-4), "{v}");
    }
}

#[test]
fn morph_only_mesh() {
    let mut rng = Rng(9);
    let prim = random_primitive(&mut rng, 100, 1, 0, 3);
    let weights = [0.5, 0.0, -0.25];
    let o = run_job(&prim, &[], &weights, None);
    for v in 0..100 {
        let mut p = Vec3::from(prim.positions[v]);
        let mut n = Vec3::from(prim.normals.as_ref().unwrap()[v]);
        for (t, w) in prim.targets.iter().zip(weights) {
            p += w * Vec3::from(t.positions.as_ref().unwrap()[v]);
            n += w * Vec3::from(t.normals.as_ref().unwrap()[v]);
        }
        assert!(Vec3::from(o.p[v]).abs_diff_eq(p, 1e-6), "{v}");
        assert!(Vec3::from(o.n[v]).abs_diff_eq(n.normalize(), 1e-6), "{v}");
    }
    // All weights zero: the base mesh.
    let o = run_job(&prim, &[], &[0.0; 3], None);
    assert_eq!(o.p, prim.positions);
}

#[test]
fn simd_path_matches_scalar_reference() {
    compare_with_reference();
}

#[test]
fn portable_path_matches_scalar_reference() {
    crate::kernel::FORCE_PORTABLE.with(|f| f.set(true));
    assert_eq!(selected_target(), "portable");
    compare_with_reference();
    crate::kernel::FORCE_PORTABLE.with(|f| f.set(false));
}

fn compare_with_reference() {
    let mut rng = Rng(13);
    for (sets, targets, vertices) in [
        (1, 0, 1000),
        (1, 2, 333),
        (2, 0, 257),
        (2, 1, 1000),
        (3, 0, 70),
    ] {
        let mats: Vec<Mat4> = (0..20).map(|_| rng.mat()).collect();
        let prim = random_primitive(&mut rng, vertices, 20, sets, targets);
        let weights: Vec<f32> = (0..targets).map(|_| rng.s()).collect();
        let r = reference_of(&prim, &mats, &weights);
        for sort_by_count in [false, true] {
            let wide = InfluenceOptions {
                encoding: InfluenceEncoding::Wide,
                sort_by_count,
            };
            let o = run_job_with(&prim, &mats, &weights, None, wide);
            assert_close(&o.p, &r.positions, 1e-5, "positions");
            assert_close(&o.n, &r.normals, 1e-5, "normals");
            assert_close(&o.t, &r.tangents, 1e-5, "tangents");

            let compact = InfluenceOptions {
                encoding: InfluenceEncoding::Compact,
                sort_by_count,
            };
            let o = run_job_with(&prim, &mats, &weights, None, compact);
            assert_within_compact_bound(&prim, &mats, &weights, &o.p, &r.positions);
            // Normals and tangents within the oracle's 1e-3 per component.
            assert_close(&o.n, &r.normals, 1e-3, "compact normals");
            assert_close(&o.t, &r.tangents, 1e-3, "compact tangents");
        }
    }
    eprintln!("kernel: {}", selected_target());
}

/// Skins at the edges of the AVX2 loop's joint table (at most 256 joints, ranges of at least
/// 4 vertices a joint) and past them, with joint matrices beyond the skin's count, against the
/// reference: every influence count, sorted and unsorted blocks, positions alone and with
/// normals and tangents. One thread runs them in turn, so the table holds the previous
/// case's matrices past the current joint count.
#[test]
fn joint_table_edges_match_the_reference() {
    let mut rng = Rng(29);
    let cases = [
        (300, 1300),
        (257, 1100),
        (256, 1100),
        (256, 1023),
        (255, 1100),
        (20, 600),
        (1, 600),
    ];
    // One set (mostly 1 to 4 influences) and two (mostly 5 to 8).
    for ((joints, vertices), sets) in cases.into_iter().flat_map(|c| [(c, 1), (c, 2)]) {
        let prim = random_primitive(&mut rng, vertices, joints, sets, 0);
        // Matrices beyond the skin's joints are never read.
        let mats: Vec<Mat4> = (0..joints + 3).map(|_| rng.mat()).collect();
        let r = reference_of(&prim, &mats[..joints], &[]);
        for sort_by_count in [false, true] {
            let options = InfluenceOptions {
                encoding: InfluenceEncoding::Wide,
                sort_by_count,
            };
            let inf =
                Influences::with_options(&prim.joints, &prim.weights, joints, options).unwrap();
            let what = format!(
                "{joints} joints, {vertices} vertices, {sets} sets, sorted: {sort_by_count}"
            );
            let mut p = vec![[0.0; 3]; vertices];
            SkinningJob::new(&prim.positions, &mut p)
                .skin(&mats, &inf)
                .run()
                .unwrap();
            assert_close(&p, &r.positions, 1e-5, &format!("positions alone, {what}"));
            let o = run_job_with(&prim, &mats[..joints], &[], None, options);
            assert_close(&o.p, &r.positions, 1e-5, &what);
            assert_close(&o.n, &r.normals, 1e-5, &what);
            assert_close(&o.t, &r.tangents, 1e-5, &what);
        }
    }
}

/// Positions skinned with compact influences against the reference: within the documented
/// bound of [`InfluenceEncoding::Compact`], `(n − 1) / 65535 · max_{i,j} |M_i·p − M_j·p|` for
/// a vertex with `n` influences (plus float rounding, 1e-5 relative).
fn assert_within_compact_bound(
    prim: &Primitive,
    mats: &[Mat4],
    weights: &[f32],
    got: &[[f32; 3]],
    expected: &[[f32; 3]],
) {
    let mut entries = Vec::new();
    let mut worst = 0.0f32;
    for v in 0..prim.vertex_count {
        crate::influences::vertex_influences(
            &prim.joints,
            &prim.weights,
            v,
            mats.len(),
            &mut entries,
        )
        .unwrap();
        // The morphed rest position, as the kernel skins it.
        let mut p = Vec3::from(prim.positions[v]);
        for (t, &w) in prim.targets.iter().zip(weights) {
            if let Some(d) = &t.positions {
                p += w * Vec3::from(d[v]);
            }
        }
        let moved: Vec<Vec3> = entries
            .iter()
            .map(|&(j, _)| mats[usize::from(j)].transform_point3(p))
            .collect();
        let spread = moved
            .iter()
            .flat_map(|a| moved.iter().map(move |b| a.distance(*b)))
            .fold(0.0f32, f32::max);
        let bound = (entries.len() - 1) as f32 / 65535.0 * spread;
        let error = Vec3::from(got[v]).distance(Vec3::from(expected[v]));
        let rounding = 1e-5 * Vec3::from(expected[v]).length().max(1.0);
        assert!(
            error <= bound + rounding,
            "vertex {v}: error {error}, bound {bound}"
        );
        worst = worst.max(error / spread.max(1e-6));
    }
    eprintln!("compact positions: worst error / spread = {worst:e}");
}

/// Normals and tangents are normalized in a pass of their own, eight at a time: every length
/// of a block's last group (meshes of 1 to 72 vertices), each stream alone and both, with
/// zero vectors that must stay zero, against the reference.
#[test]
fn normals_and_tangents_alone_and_every_tail_length_match_the_reference() {
    let mut rng = Rng(29);
    let mats: Vec<Mat4> = (0..12).map(|_| rng.mat()).collect();
    for vertices in 1..=72 {
        let mut prim = random_primitive(&mut rng, vertices, 12, 1, 0);
        let last = vertices - 1;
        prim.normals.as_mut().unwrap()[last] = [0.0; 3];
        prim.tangents.as_mut().unwrap()[last / 2] = [0.0, 0.0, 0.0, -1.0];
        let inf = Influences::new(&prim.joints, &prim.weights, mats.len()).unwrap();
        for (normals, tangents) in [(true, false), (false, true), (true, true)] {
            let what = format!("{vertices} vertices");
            let (_, n, t) = skin_and_compare(&prim, &mats, &inf, normals, tangents, &what);
            if normals {
                assert_eq!(n[last], [0.0; 3], "{vertices} vertices: zero normal");
            }
            if tangents {
                assert_eq!(t[last / 2], [0.0, 0.0, 0.0, -1.0], "{vertices} vertices");
            }
        }
    }
}

/// Skinned positions, normals and tangents.
type SkinnedStreams = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[f32; 4]>);

/// Skins `prim` (positions, and its normals and tangents where asked) with `mats`, compares
/// every stream with the scalar reference and returns the job's outputs. Outputs start at 9,
/// so that a vertex the job does not write fails the comparison.
fn skin_and_compare(
    prim: &Primitive,
    mats: &[Mat4],
    inf: &Influences,
    normals: bool,
    tangents: bool,
    what: &str,
) -> SkinnedStreams {
    let vertices = prim.positions.len();
    let r = reference::deform(
        &ReferenceInput {
            positions: &prim.positions,
            normals: prim.normals.as_deref().filter(|_| normals),
            tangents: prim.tangents.as_deref().filter(|_| tangents),
            joints: &prim.joints,
            weights: &prim.weights,
            targets: &[],
            morph_weights: &[],
        },
        mats,
    );
    let mut p = vec![[9.0; 3]; vertices];
    let mut n = vec![[9.0; 3]; if normals { vertices } else { 0 }];
    let mut t = vec![[9.0; 4]; if tangents { vertices } else { 0 }];
    let mut job = SkinningJob::new(&prim.positions, &mut p).skin(mats, inf);
    if normals {
        job = job.normals(prim.normals.as_ref().unwrap(), &mut n);
    }
    if tangents {
        job = job.tangents(prim.tangents.as_ref().unwrap(), &mut t);
    }
    job.run().unwrap();
    let what = format!("{what}, normals {normals}, tangents {tangents}");
    assert_close(&p, &r.positions, 1e-5, &format!("positions, {what}"));
    assert_close(&n, &r.normals, 1e-5, &format!("normals, {what}"));
    assert_close(&t, &r.tangents, 1e-5, &format!("tangents, {what}"));
    (p, n, t)
}

/// A primitive whose vertex `v` has exactly `counts[v]` non-zero influences (1 to 8; one set
/// when none has more than 4).
fn primitive_with_counts(rng: &mut Rng, counts: &[usize], joints: usize) -> Primitive {
    let vertices = counts.len();
    let mut p = random_primitive(rng, vertices, joints, 0, 0);
    let sets = if counts.iter().all(|&c| c <= 4) { 1 } else { 2 };
    for set in 0..sets {
        p.joints.push(random_joints(rng, vertices, joints));
        p.weights.push(
            counts
                .iter()
                .map(|&c| {
                    let mut w = [0.0; 4];
                    for (k, w) in w.iter_mut().enumerate() {
                        if 4 * set + k < c {
                            *w = 0.05 + rng.f();
                        }
                    }
                    w
                })
                .collect(),
        );
    }
    p
}

/// Each influence count's body against the reference: every count from 1 to 8, runs of odd
/// and even length, blocks in vertex order (every vertex with the same count) and sorted by
/// count (mixed counts), positions alone and with each of normals and tangents, each with
/// the AVX2 loop's joint table (ranges of at least 4 vertices a joint: 40 vertices and more
/// here) and without it.
#[test]
fn every_influence_count_and_run_length_match_the_reference() {
    let mut rng = Rng(41);
    let joints = 10;
    let mats: Vec<Mat4> = (0..joints).map(|_| rng.mat()).collect();
    let mut cases: Vec<(String, Vec<usize>)> = Vec::new();
    for count in 1..=8 {
        for vertices in [1, 2, 3, 39, 40, 64, 65, 66, 127, 130] {
            cases.push((
                format!("{vertices} vertices of {count}"),
                vec![count; vertices],
            ));
        }
    }
    // Mixed counts over 12 blocks: each block's runs, sorted by count, come out with odd and
    // even lengths (checked below).
    let mixed: Vec<usize> = (0..12 * 64 + 5).map(|_| 1 + rng.below(8)).collect();
    let few: Vec<usize> = (0..12 * 64 + 5).map(|_| 1 + rng.below(4)).collect();
    for counts in [&mixed, &few] {
        for parity in [0, 1] {
            for count in 1..=4 {
                let odd_and_even = counts
                    .chunks(64)
                    .any(|block| block.iter().filter(|&&c| c == count).count() % 2 == parity);
                assert!(
                    odd_and_even,
                    "no block with a run of {count} of parity {parity}"
                );
            }
        }
        cases.push(("mixed counts".to_string(), counts.clone()));
    }
    for (what, counts) in &cases {
        let prim = primitive_with_counts(&mut rng, counts, joints);
        let inf = Influences::new(&prim.joints, &prim.weights, joints).unwrap();
        for (normals, tangents) in [(false, false), (true, false), (false, true), (true, true)] {
            skin_and_compare(&prim, &mats, &inf, normals, tangents, what);
        }
    }
}

#[test]
fn chunked_and_parallel_are_bit_identical() {
    let mut rng = Rng(17);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    for (sets, targets) in [(1, 0), (2, 2)] {
        let mats: Vec<Mat4> = (0..30).map(|_| rng.mat()).collect();
        let prim = random_primitive(&mut rng, 10_007, 30, sets, targets);
        let weights: Vec<f32> = (0..targets).map(|_| rng.s()).collect();
        let serial = run_job(&prim, &mats, &weights, None);
        for chunk in [1, 100, 1000] {
            let par = pool.install(|| run_job(&prim, &mats, &weights, Some(chunk)));
            assert_eq!(bits(&par), bits(&serial), "chunk {chunk}");
        }
    }
}

#[test]
fn validate_rejects_bad_slices() {
    let inf = Influences::new(
        &[vec![[1u16, 0, 0, 0]; 2]],
        &[vec![[1.0f32, 0.0, 0.0, 0.0]; 2]],
        2,
    )
    .unwrap();
    let p = [[0.0; 3]; 2];
    let mut out = [[0.0; 3]; 1];
    assert!(matches!(
        SkinningJob::new(&p, &mut out).run(),
        Err(SkinningError::LengthMismatch { .. })
    ));
    let mut out = [[0.0; 3]; 2];
    let one_joint = [Mat4::IDENTITY];
    assert!(matches!(
        SkinningJob::new(&p, &mut out)
            .skin(&one_joint, &inf)
            .validate(),
        Err(SkinningError::LengthMismatch {
            stream: "joint matrices",
            ..
        })
    ));
    let three = [[0.0; 3]; 3];
    let mut out3 = [[0.0; 3]; 3];
    assert!(SkinningJob::new(&three, &mut out3)
        .skin(&[Mat4::IDENTITY; 2], &inf)
        .run()
        .is_err());
    let target = [MorphTarget {
        positions: Some(vec![[0.0; 3]; 1]),
        ..Default::default()
    }];
    assert!(SkinningJob::new(&p, &mut out)
        .morph(&target, &[1.0])
        .run()
        .is_err());
    // A zero weight means the bad target is never read.
    assert!(SkinningJob::new(&p, &mut out)
        .morph(&target, &[0.0])
        .run()
        .is_ok());
}

/// A world with a mesh node under its own transform and a skeleton beside it (joints are not
/// descendants of the mesh node), like the glTF spec's skinning example.
#[test]
fn system_with_transformed_mesh_node_and_foreign_joints() {
    let mut rng = Rng(23);
    let prim = random_primitive(&mut rng, 50, 3, 1, 1);
    let ibms: Vec<Mat4> = (0..3).map(|_| rng.mat().inverse()).collect();
    let joint_worlds: Vec<Mat4> = (0..3).map(|_| rng.mat()).collect();
    let mesh_world = rng.mat();
    let mesh = Arc::new(Mesh {
        name: None,
        primitives: vec![prim.clone()],
        weights: vec![0.0],
    });
    let skin = Arc::new(Skin {
        name: None,
        joints: vec![1, 2, 3],
        inverse_bind_matrices: ibms.clone(),
        skeleton: None,
    });

    let mut world = hecs::World::new();
    let joints: Vec<_> = joint_worlds
        .iter()
        .map(|m| world.spawn((GlobalTransform::from_mat4(*m),)))
        .collect();
    let node = world.spawn((
        MeshBinding {
            mesh,
            mesh_index: 0,
            materials: vec![None],
        },
        SkinBinding {
            skin,
            skin_index: 0,
            joints: joints.clone(),
            skeleton: None,
        },
        MorphWeights(vec![0.3]),
        GlobalTransform::from_mat4(mesh_world),
    ));
    let static_node = world.spawn((
        MeshBinding {
            mesh: Arc::new(Mesh {
                name: None,
                primitives: vec![Primitive::default()],
                weights: vec![],
            }),
            mesh_index: 1,
            materials: vec![None],
        },
        GlobalTransform::default(),
    ));
    let mut system = SkinningSystem::new().with_chunk_vertices(16);
    let report = system.run(&mut world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert_eq!(report.deformed, 1);
    assert!(world.get::<&SkinnedMesh>(static_node).is_err());

    // World space = mesh node global · output = Σ w · jointWorld · IBM · morphed v.
    let world_mats: Vec<Mat4> = joint_worlds
        .iter()
        .zip(&ibms)
        .map(|(j, i)| *j * *i)
        .collect();
    let r = reference_of(&prim, &world_mats, &[0.3]);
    let out = world.get::<&SkinnedMesh>(node).unwrap();
    let (got, got_n) = to_world(&out.primitives[0], mesh_world);
    assert_close(&got, &r.positions, 1e-4, "world positions");
    assert_close(&got_n.unwrap(), &r.normals, 1e-4, "world normals");
    drop(out);

    // A despawned joint is reported, not a panic.
    world.despawn(joints[1]).unwrap();
    let report = system.run(&mut world);
    assert_eq!(
        report.errors,
        vec![(node, SkinningError::MissingJointTransform(1))]
    );
    assert_eq!(system.cache().len(), 1);
}

#[test]
fn system_reports_bad_joint_indices() {
    let mut prim = Primitive {
        vertex_count: 1,
        positions: vec![[0.0; 3]],
        ..Default::default()
    };
    prim.joints = vec![vec![[4, 0, 0, 0]]];
    prim.weights = vec![vec![[1.0, 0.0, 0.0, 0.0]]];
    let mesh = Arc::new(Mesh {
        name: None,
        primitives: vec![prim],
        weights: vec![],
    });
    let skin = Arc::new(Skin {
        name: None,
        joints: vec![0],
        inverse_bind_matrices: vec![Mat4::IDENTITY],
        skeleton: None,
    });
    let mut world = hecs::World::new();
    let j = world.spawn((GlobalTransform::default(),));
    let node = world.spawn((
        MeshBinding {
            mesh,
            mesh_index: 0,
            materials: vec![None],
        },
        SkinBinding {
            skin,
            skin_index: 0,
            joints: vec![j],
            skeleton: None,
        },
        GlobalTransform::default(),
    ));
    let report = SkinningSystem::new().run(&mut world);
    assert!(
        matches!(report.errors[..], [(e, SkinningError::JointOutOfRange { joint: 4, .. })] if e == node)
    );
}

/// The built-in demo creature: its mesh node `Critter.Body` is a scene root beside the
/// skeleton with a non-identity transform, it has up to 8 influences (two sets), tangents and
/// a morph target. Its inverse bind matrices are the inverses of the rest-pose joint globals,
/// so at rest (morph weight 0) the skinned vertices, drawn with the mesh node's global
/// transform, land exactly on the authored positions; with a morph weight they match the
/// scalar reference with world-space joint matrices.
#[test]
fn demo_asset_non_identity_mesh_node() {
    let asset = sinew_gltf::GltfAsset::demo();
    let mut world = hecs::World::new();
    let instance = asset.spawn(&mut world).unwrap();
    let body = instance.entity(1).unwrap();
    let g = world.get::<&GlobalTransform>(body).unwrap().0.to_mat4();
    assert!(
        !g.abs_diff_eq(Mat4::IDENTITY, 1e-3),
        "the demo's mesh node is transformed"
    );
    let binding = MeshBinding::clone(&world.get::<&MeshBinding>(body).unwrap());
    let skin = SkinBinding::clone(&world.get::<&SkinBinding>(body).unwrap());
    let prim = &binding.mesh.primitives[0];
    assert!(prim.joints.len() >= 2 && prim.tangents.is_some() && !prim.targets.is_empty());

    let mut system = SkinningSystem::new();
    world.insert_one(body, MorphWeights(vec![0.0])).unwrap();
    let report = system.run(&mut world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    {
        let out = world.get::<&SkinnedMesh>(body).unwrap();
        let (got, _) = to_world(&out.primitives[0], g);
        assert_close(&got, &prim.positions, 1e-4, "rest pose");
    }

    // Bend the skeleton (every joint's global rotated differently) and breathe.
    let mut rng = Rng(31);
    for &j in &skin.joints {
        let m = world.get::<&GlobalTransform>(j).unwrap().0.to_mat4();
        world
            .insert_one(j, GlobalTransform::from_mat4(rng.mat() * m))
            .unwrap();
    }
    world.insert_one(body, MorphWeights(vec![0.7])).unwrap();
    let report = system.run(&mut world);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    let world_mats: Vec<Mat4> = skin
        .joints
        .iter()
        .zip(&skin.skin.inverse_bind_matrices)
        .map(|(&j, ibm)| world.get::<&GlobalTransform>(j).unwrap().0.to_mat4() * *ibm)
        .collect();
    let r = reference_of(prim, &world_mats, &[0.7]);
    let out = world.get::<&SkinnedMesh>(body).unwrap();
    let (got, got_n) = to_world(&out.primitives[0], g);
    assert_close(&got, &r.positions, 1e-4, "posed");
    // The oracle's normal tolerance: the compact weights (1/65535 each) move normals of this
    // strongly bent pose by up to about 1.5e-4.
    assert_close(&got_n.unwrap(), &r.normals, 1e-3, "posed normals");
}

/// The one-pass view path gives the same bits as the scratch path and as
/// `compute_joint_matrices`, refuses wrong lengths before writing, and names a missing joint.
#[test]
fn joint_matrices_agree_on_every_path() {
    let mut rng = Rng(0x5eed_1e55);
    let mut world = hecs::World::new();
    let joints: Vec<_> = (0..5)
        .map(|_| world.spawn((GlobalTransform::from_mat4(rng.mat()),)))
        .collect();
    let ibms: Vec<Mat4> = (0..5).map(|_| rng.mat().inverse()).collect();
    let mesh_global = rng.mat();
    let skin = |ibms: Vec<Mat4>| SkinBinding {
        skin: Arc::new(Skin {
            name: None,
            joints: (0..5).collect(),
            inverse_bind_matrices: ibms,
            skeleton: None,
        }),
        skin_index: 0,
        joints: joints.clone(),
        skeleton: None,
    };
    for skin in [skin(ibms.clone()), skin(Vec::new())] {
        let globals: Vec<Mat4> = joints
            .iter()
            .map(|&j| world.get::<&GlobalTransform>(j).unwrap().0.to_mat4())
            .collect();
        let mut expected = [Mat4::ZERO; 5];
        compute_joint_matrices(
            mesh_global,
            &globals,
            &skin.skin.inverse_bind_matrices,
            &mut expected,
        )
        .unwrap();
        let (mut scratch, mut from_world) = (Vec::new(), [Mat4::ZERO; 5]);
        joint_matrices_in_world(&world, &skin, mesh_global, &mut scratch, &mut from_world).unwrap();
        let mut from_view = [Mat4::ZERO; 5];
        let view = world.view::<&GlobalTransform>();
        joint_matrices_in_view(&view, &skin, mesh_global, &mut from_view).unwrap();
        let bits = |m: &[Mat4; 5]| m.map(|m| m.to_cols_array().map(f32::to_bits));
        assert_eq!(bits(&from_view), bits(&expected));
        assert_eq!(bits(&from_world), bits(&expected));

        // Wrong lengths: refused, nothing written.
        let mut short = [Mat4::ZERO; 4];
        assert!(matches!(
            joint_matrices_in_view(&view, &skin, mesh_global, &mut short),
            Err(SkinningError::LengthMismatch { .. })
        ));
        assert_eq!(short, [Mat4::ZERO; 4]);
    }
    let mut bad = skin(ibms[..3].to_vec());
    let view = world.view::<&GlobalTransform>();
    let mut out = [Mat4::ZERO; 5];
    assert!(matches!(
        joint_matrices_in_view(&view, &bad, mesh_global, &mut out),
        Err(SkinningError::LengthMismatch {
            stream: "inverse bind matrices",
            ..
        })
    ));
    assert_eq!(out, [Mat4::ZERO; 5]);
    drop(view);
    // A joint without a GlobalTransform is named by its index in the skin.
    bad = skin(ibms);
    world.remove_one::<GlobalTransform>(joints[3]).unwrap();
    let view = world.view::<&GlobalTransform>();
    assert_eq!(
        joint_matrices_in_view(&view, &bad, mesh_global, &mut out),
        Err(SkinningError::MissingJointTransform(3))
    );
}

/// With [`MorphBlocks`] (targets moving only some blocks), the job skips the other blocks'
/// morph step and gives the same bits as without, on both loops; masks made for other
/// targets are refused.
#[test]
fn morph_blocks_skip_unmoved_blocks_with_the_same_bits() {
    let mut rng = Rng(41);
    let mats: Vec<Mat4> = (0..8).map(|_| rng.mat()).collect();
    let mut prim = random_primitive(&mut rng, 1000, 8, 1, 2);
    // Target 0 moves vertices 100..200 only, target 1 vertices 900.. only.
    for (k, keep) in [(0, 100..200), (1, 900..1000)] {
        let t = &mut prim.targets[k];
        for v in (0..1000).filter(|v| !keep.contains(v)) {
            t.positions.as_mut().unwrap()[v] = [0.0; 3];
            t.normals.as_mut().unwrap()[v] = [0.0; 3];
            t.tangents.as_mut().unwrap()[v] = [0.0; 3];
        }
    }
    let blocks = MorphBlocks::new(&prim.targets, 1000);
    assert_eq!(blocks.moved_blocks(), 3 + 2);
    let inf = Influences::from_primitive(&prim, 8).unwrap().unwrap();
    let run = |blocks: Option<&MorphBlocks>| {
        let mut o = [vec![[0.0f32; 3]; 1000], vec![[0.0f32; 3]; 1000]];
        let mut t = vec![[0.0f32; 4]; 1000];
        let [po, no] = &mut o;
        let mut job = SkinningJob::new(&prim.positions, po)
            .normals(prim.normals.as_ref().unwrap(), no)
            .tangents(prim.tangents.as_ref().unwrap(), &mut t)
            .skin(&mats, &inf)
            .morph(&prim.targets, &[0.6, -0.3]);
        if let Some(b) = blocks {
            job = job.morph_blocks(b);
        }
        job.run().map(|()| (o, t))
    };
    for portable in [false, true] {
        crate::kernel::FORCE_PORTABLE.with(|f| f.set(portable));
        assert_eq!(run(Some(&blocks)).unwrap(), run(None).unwrap());
    }
    crate::kernel::FORCE_PORTABLE.with(|f| f.set(false));
    let other = MorphBlocks::new(&prim.targets[..1], 1000);
    assert!(matches!(
        run(Some(&other)),
        Err(SkinningError::LengthMismatch {
            stream: "morph blocks",
            ..
        })
    ));
}

/// `SkinningJob::run_all` over several instances of one mesh gives each the bits of its own
/// `run`: groups of four and the instances left over, every stream combination, each
/// influence layout, one and two influence sets, morph weights that move no block, one block
/// (for every instance, or some) and every block, ranges with and without the joint table,
/// skins that fit the instances' table side by side (24 joints) and skins that do not (80),
/// and a job of another mesh in the middle of a crowd. Outputs start at 9, so an unwritten
/// vertex fails.
#[test]
fn instances_together_match_one_by_one_to_the_bit() {
    let mut rng = Rng(59);
    let layouts = [
        InfluenceOptions::default(),
        InfluenceOptions {
            encoding: InfluenceEncoding::Compact,
            sort_by_count: true,
        },
        InfluenceOptions {
            encoding: InfluenceEncoding::Wide,
            sort_by_count: false,
        },
    ];
    // Morph weights per instance: none, target 0 (which moves only vertices 64..128) the
    // same for all, target 0 for some instances only, and target 1 (which moves every
    // block) for all, each with its own weight.
    type WeightsOf = fn(usize) -> [f32; 2];
    let morphs: [(&str, WeightsOf); 4] = [
        ("none", |_| [0.0, 0.0]),
        ("one block, shared", |_| [0.7, 0.0]),
        ("one block, some", |i| [[0.0, 0.5, 0.3][i % 3], 0.0]),
        ("every block, each its own", |i| {
            [0.1, 0.05 * i as f32 + 0.1]
        }),
    ];
    for (vertices, joints, sets) in [(300, 24, 1), (1000, 24, 2), (77, 24, 1), (700, 80, 1)] {
        let mut prim = random_primitive(&mut rng, vertices, joints, sets, 2);
        for v in (0..vertices).filter(|v| !(64..128).contains(v)) {
            let t = &mut prim.targets[0];
            t.positions.as_mut().unwrap()[v] = [0.0; 3];
            t.normals.as_mut().unwrap()[v] = [0.0; 3];
            t.tangents.as_mut().unwrap()[v] = [0.0; 3];
        }
        let blocks = MorphBlocks::new(&prim.targets, vertices);
        let other = random_primitive(&mut rng, vertices, joints, sets, 2);
        let other_blocks = MorphBlocks::new(&other.targets, vertices);
        for (morph, weight_of) in morphs {
            let weights: Vec<[f32; 2]> = (0..9).map(weight_of).collect();
            for options in layouts {
                let inf =
                    Influences::with_options(&prim.joints, &prim.weights, joints, options).unwrap();
                let other_inf =
                    Influences::with_options(&other.joints, &other.weights, joints, options)
                        .unwrap();
                for (normals, tangents) in
                    [(false, false), (true, false), (false, true), (true, true)]
                {
                    for count in [1, 2, 4, 5, 9] {
                        let poses: Vec<Vec<Mat4>> = (0..count)
                            .map(|_| (0..joints).map(|_| rng.mat()).collect())
                            .collect();
                        // The odd one out: another mesh, at position 2 of the crowd.
                        let odd = count > 4;
                        let new_out = || Out {
                            p: vec![[9.0; 3]; vertices],
                            n: vec![[9.0; 3]; if normals { vertices } else { 0 }],
                            t: vec![[9.0; 4]; if tangents { vertices } else { 0 }],
                        };
                        let pick = |i: usize| {
                            if odd && i == 2 {
                                (&other, &other_inf, &other_blocks)
                            } else {
                                (&prim, &inf, &blocks)
                            }
                        };
                        let make_job = |i: usize, o| {
                            let (m, f, b) = pick(i);
                            crowd_job(m, f, &poses[i], &weights[i], o, normals, tangents)
                                .morph_blocks(b)
                        };
                        let mut alone: Vec<Out> = (0..count).map(|_| new_out()).collect();
                        for (i, o) in alone.iter_mut().enumerate() {
                            make_job(i, o).run().unwrap();
                        }
                        let mut together: Vec<Out> = (0..count).map(|_| new_out()).collect();
                        let mut jobs: Vec<SkinningJob> = together
                            .iter_mut()
                            .enumerate()
                            .map(|(i, o)| make_job(i, o))
                            .collect();
                        SkinningJob::run_all(&mut jobs).unwrap();
                        drop(jobs);
                        for (i, (a, b)) in alone.iter().zip(&together).enumerate() {
                            assert!(
                                bits(a) == bits(b),
                                "instance {i} of {count}: {vertices} vertices, {joints} \
                                 joints, {sets} sets, morph: {morph}, {options:?}, normals \
                                 {normals}, tangents {tangents}"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// A job of `m` with its own pose, morph weights and outputs (normals and tangents when
/// asked), as an instance of a crowd.
fn crowd_job<'a>(
    m: &'a Primitive,
    inf: &'a Influences,
    pose: &'a [Mat4],
    weights: &'a [f32],
    o: &'a mut Out,
    normals: bool,
    tangents: bool,
) -> SkinningJob<'a> {
    let mut job = SkinningJob::new(&m.positions, &mut o.p)
        .skin(pose, inf)
        .morph(&m.targets, weights);
    if normals {
        job = job.normals(m.normals.as_ref().unwrap(), &mut o.n);
    }
    if tangents {
        job = job.tangents(m.tangents.as_ref().unwrap(), &mut o.t);
    }
    job
}

/// The instances' loop is taken where it should be (else the test above would compare the
/// one-by-one loop with itself): skins of up to 64 joints, ranges of at least 4 vertices a
/// joint, no tangents, with AVX2.
#[test]
fn instances_loop_taken_for_small_skins() {
    if kernel::selected_target() == "portable" {
        return;
    }
    let mut rng = Rng(61);
    for (joints, vertices, tangents, taken) in [
        (24, 96, false, true),
        (64, 256, false, true),
        (24, 95, false, false),
        (65, 300, false, false),
        (24, 96, true, false),
    ] {
        let prim = random_primitive(&mut rng, vertices, joints, 1, 0);
        let inf = Influences::new(&prim.joints, &prim.weights, joints).unwrap();
        let mats: Vec<Mat4> = (0..joints).map(|_| rng.mat()).collect();
        let rest_tangents = prim.tangents.as_deref().filter(|_| tangents);
        let src = crate::job::source(
            Some((&mats, &inf)),
            None,
            None,
            &prim.positions,
            None,
            rest_tangents,
        );
        let mut outs: Vec<Vec<[f32; 3]>> = (0..2).map(|_| vec![[0.0; 3]; vertices]).collect();
        let mut tangent_outs = vec![vec![[0.0; 4]; if tangents { vertices } else { 0 }]; 2];
        let ([a, b], [ta, tb]) = (&mut outs[..], &mut tangent_outs[..]) else {
            unreachable!()
        };
        let mut da = crate::block::Dst {
            positions: a,
            normals: &mut [],
            tangents: ta,
        };
        let mut db = crate::block::Dst {
            positions: b,
            normals: &mut [],
            tangents: tb,
        };
        let ran = kernel::run_instances([&src, &src], 0, [&mut da, &mut db]);
        assert_eq!(
            ran, taken,
            "{joints} joints, {vertices} vertices, tangents {tangents}"
        );
    }
}

/// `run_all` validates every job before deforming any: one bad job leaves every output as it
/// was.
#[test]
fn run_all_with_a_bad_job_writes_nothing() {
    let mut rng = Rng(67);
    let prim = random_primitive(&mut rng, 200, 10, 1, 0);
    let inf = Influences::new(&prim.joints, &prim.weights, 10).unwrap();
    let mats: Vec<Mat4> = (0..10).map(|_| rng.mat()).collect();
    let short = &mats[..9];
    let mut outs = vec![vec![[9.0f32; 3]; 200]; 6];
    let mut jobs: Vec<SkinningJob> = outs
        .iter_mut()
        .enumerate()
        .map(|(i, o)| {
            SkinningJob::new(&prim.positions, o).skin(if i == 5 { short } else { &mats }, &inf)
        })
        .collect();
    assert!(matches!(
        SkinningJob::run_all(&mut jobs),
        Err(SkinningError::LengthMismatch {
            stream: "joint matrices",
            ..
        })
    ));
    drop(jobs);
    assert!(outs.iter().flatten().all(|v| *v == [9.0; 3]));
}

/// A crowd of one mesh through the system, skinned a few at a time: each node gets the bits
/// of its own job with its own joint matrices, and a node whose joint is gone (in the middle of
/// a group) is reported alone while the others of its group are deformed. Crowds of 11 nodes
/// (one group a task) and of 150 on one and two threads (tasks of several groups, each
/// group's buffers prefetched while the one before is deformed, and a group of two at the
/// end), with lost joints in the first group of a task and in later ones.
#[test]
fn system_crowd_matches_each_node_alone() {
    check_crowd(11, &[5], 2);
    check_crowd(150, &[5, 77, 149], 1);
    check_crowd(150, &[5, 77, 149], 2);
}

/// [`crowd_frames`] on a pool of `threads` threads.
fn check_crowd(count: usize, lost_at: &[usize], threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| crowd_frames(count, lost_at));
}

/// Two frames of `count` nodes of one mesh, each with its own joints; before the second, one
/// joint of each node in `lost_at` is despawned and every joint moves.
fn crowd_frames(count: usize, lost_at: &[usize]) {
    let mut rng = Rng(71);
    let joints = 6;
    let prim = random_primitive(&mut rng, 300, joints, 1, 0);
    let mesh = Arc::new(Mesh {
        name: None,
        primitives: vec![prim.clone()],
        weights: vec![],
    });
    let skin = Arc::new(Skin {
        name: None,
        joints: (1..=joints).collect(),
        inverse_bind_matrices: (0..joints).map(|_| rng.mat().inverse()).collect(),
        skeleton: None,
    });
    let mut world = hecs::World::new();
    let mut nodes = Vec::new();
    let mut lost = Vec::new();
    for i in 0..count {
        let joint_entities: Vec<_> = (0..joints)
            .map(|_| world.spawn((GlobalTransform::from_mat4(rng.mat()),)))
            .collect();
        if lost_at.contains(&i) {
            lost.push(joint_entities[3]);
        }
        nodes.push(world.spawn((
            MeshBinding {
                mesh: mesh.clone(),
                mesh_index: 0,
                materials: vec![None],
            },
            SkinBinding {
                skin: skin.clone(),
                skin_index: 0,
                joints: joint_entities,
                skeleton: None,
            },
            GlobalTransform::from_mat4(rng.mat()),
        )));
    }
    let mut system = SkinningSystem::new();
    assert!(system.run(&mut world).errors.is_empty());
    for &joint in &lost {
        world.despawn(joint).unwrap();
    }
    // Move every joint, so that every node's vertices change this frame.
    for global in world.query_mut::<&mut GlobalTransform>() {
        *global = GlobalTransform::from_mat4(global.0.to_mat4() * Mat4::from_rotation_y(0.3));
    }
    let report = system.run(&mut world);
    let mut failed: Vec<hecs::Entity> = report
        .errors
        .iter()
        .map(|(e, why)| {
            assert!(
                matches!(why, SkinningError::MissingJointTransform(3)),
                "{why:?}"
            );
            *e
        })
        .collect();
    failed.sort();
    let mut expected_failed: Vec<hecs::Entity> = lost_at.iter().map(|&i| nodes[i]).collect();
    expected_failed.sort();
    assert_eq!(failed, expected_failed);
    assert_eq!(report.deformed, count - lost_at.len());
    let inf = Influences::new(&prim.joints, &prim.weights, joints).unwrap();
    for (i, &node) in nodes.iter().enumerate() {
        if lost_at.contains(&i) {
            continue;
        }
        let skinned = world.get::<&SkinnedMesh>(node).unwrap();
        let mut alone = Out {
            p: vec![[0.0; 3]; 300],
            n: vec![[0.0; 3]; 300],
            t: vec![[0.0; 4]; 300],
        };
        let mats = skinned.joint_matrices();
        SkinningJob::new(&prim.positions, &mut alone.p)
            .normals(prim.normals.as_ref().unwrap(), &mut alone.n)
            .tangents(prim.tangents.as_ref().unwrap(), &mut alone.t)
            .skin(mats, &inf)
            .run()
            .unwrap();
        let own = &skinned.primitives[0];
        let got = Out {
            p: own.positions.clone(),
            n: own.normals.clone().unwrap(),
            t: own.tangents.clone().unwrap(),
        };
        assert!(bits(&got) == bits(&alone), "node {i}");
        // This frame's joint matrices, not last frame's.
        let globals: Vec<Mat4> = world
            .get::<&SkinBinding>(node)
            .unwrap()
            .joints
            .iter()
            .map(|&j| world.get::<&GlobalTransform>(j).unwrap().0.to_mat4())
            .collect();
        let mut expected = vec![Mat4::IDENTITY; joints];
        let mesh_global = world.get::<&GlobalTransform>(node).unwrap().0.to_mat4();
        compute_joint_matrices(
            mesh_global,
            &globals,
            &skin.inverse_bind_matrices,
            &mut expected,
        )
        .unwrap();
        assert_eq!(mats, &expected[..], "node {i}");
    }
}
