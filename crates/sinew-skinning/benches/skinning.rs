//! CPU skinning throughput (vertices per second), the SIMD job next to the straightforward
//! scalar reference in the same run.
//!
//! * `mesh100k/*`: a 100,000-vertex mesh, 4 influences per vertex, 64 joints; positions +
//!   normals (`pn`) and + tangents (`pnt`); one thread (a rayon pool of 1) and all threads.
//!   `simd-*` uses the default influences (`u16` joints, `f32` weights), `compact-*` those of
//!   `InfluenceEncoding::Compact` (`u8` joints, 16-bit weights).
//! * `fox1000/*`: 1,000 instances of the Fox mesh (`khronos/Fox/glTF-Binary/Fox.glb` from
//!   `SINEW_ASSETS` or `../shared/assets`: 1,728 vertices, 24 joints, 4 influences, positions
//!   only since the Fox has no normals), each with its own pose, instances in parallel. Without
//!   the assets folder, a synthetic mesh of the same size with positions + normals.
//!   `simd-*`: the default influences (each block of 64 vertices sorted by influence count);
//!   `unsorted-*`: each block run with its busiest vertex's count; `compact-*`: sorted, with
//!   `InfluenceEncoding::Compact`; `together-*`: the default influences, four instances at a
//!   time through `SkinningJob::run_all` (each vertex read once for four instances).
//!
//! `cargo bench -p sinew-skinning --bench skinning -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::{Mat4, Quat, Vec3};
use rayon::prelude::*;
use sinew_skinning::reference::{self, ReferenceInput, ReferenceOutput};
use sinew_skinning::{
    InfluenceEncoding, InfluenceOptions, Influences, SkinningJob, INSTANCES_AT_ONCE,
};
use std::time::{Duration, Instant};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn v3(&mut self) -> [f32; 3] {
        [self.f() - 0.5, self.f() - 0.5, self.f() - 0.5]
    }
}

struct Mesh {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    tangents: Vec<[f32; 4]>,
    joints: Vec<Vec<[u16; 4]>>,
    weights: Vec<Vec<[f32; 4]>>,
    influences: Influences,
}

/// Vertices with four non-zero influences on nearby joints (as in a real character: runs
/// of vertices share joints).
fn mesh(vertices: usize, joints: usize, seed: u64) -> Mesh {
    let mut rng = Rng(seed);
    let positions: Vec<[f32; 3]> = (0..vertices).map(|_| rng.v3()).collect();
    let normals = (0..vertices)
        .map(|_| Vec3::from(rng.v3()).normalize_or(Vec3::Y).to_array())
        .collect();
    let tangents = (0..vertices)
        .map(|_| {
            Vec3::from(rng.v3())
                .normalize_or(Vec3::X)
                .extend(1.0)
                .to_array()
        })
        .collect();
    let j: Vec<[u16; 4]> = (0..vertices)
        .map(|v| {
            let base = v * joints / vertices;
            [0, 1, 2, 3].map(|k| ((base + k * (1 + rng.f() as usize * 2)) % joints) as u16)
        })
        .collect();
    let w: Vec<[f32; 4]> = (0..vertices)
        .map(|_| {
            let w = [0.1 + rng.f(), 0.1 + rng.f(), 0.1 + rng.f(), 0.1 + rng.f()];
            let s: f32 = w.iter().sum();
            w.map(|x| x / s)
        })
        .collect();
    let influences =
        Influences::new(std::slice::from_ref(&j), std::slice::from_ref(&w), joints).unwrap();
    assert_eq!(influences.groups(), 1);
    Mesh {
        positions,
        normals,
        tangents,
        joints: vec![j],
        weights: vec![w],
        influences,
    }
}

fn pose(joints: usize, seed: u64) -> Vec<Mat4> {
    let mut rng = Rng(seed);
    (0..joints)
        .map(|_| {
            Mat4::from_rotation_translation(
                Quat::from_euler(glam::EulerRot::XYZ, rng.f(), rng.f(), rng.f()),
                Vec3::from(rng.v3()),
            )
        })
        .collect()
}

struct Buffers {
    p: Vec<[f32; 3]>,
    n: Vec<[f32; 3]>,
    t: Vec<[f32; 4]>,
}

impl Buffers {
    fn new(n: usize) -> Self {
        Self {
            p: vec![[0.0; 3]; n],
            n: vec![[0.0; 3]; n],
            t: vec![[0.0; 4]; n],
        }
    }
}

fn skin(m: &Mesh, mats: &[Mat4], out: &mut Buffers, tangents: bool, chunk: Option<usize>) {
    skin_with(m, mats, out, true, tangents, chunk)
}

fn skin_with(
    m: &Mesh,
    mats: &[Mat4],
    out: &mut Buffers,
    normals: bool,
    tangents: bool,
    chunk: Option<usize>,
) {
    skin_influences(m, &m.influences, mats, out, normals, tangents, chunk)
}

fn skin_influences(
    m: &Mesh,
    influences: &Influences,
    mats: &[Mat4],
    out: &mut Buffers,
    normals: bool,
    tangents: bool,
    chunk: Option<usize>,
) {
    let mut job = job(m, influences, mats, out, normals, tangents);
    match chunk {
        Some(c) => job.run_parallel(c).unwrap(),
        None => job.run().unwrap(),
    }
}

fn job<'a>(
    m: &'a Mesh,
    influences: &'a Influences,
    mats: &'a [Mat4],
    out: &'a mut Buffers,
    normals: bool,
    tangents: bool,
) -> SkinningJob<'a> {
    let mut job = SkinningJob::new(&m.positions, &mut out.p).skin(mats, influences);
    if normals {
        job = job.normals(&m.normals, &mut out.n);
    }
    if tangents {
        job = job.tangents(&m.tangents, &mut out.t);
    }
    job
}

fn scalar(m: &Mesh, mats: &[Mat4], out: &mut ReferenceOutput, tangents: bool) {
    scalar_with(m, mats, out, true, tangents)
}

fn scalar_with(m: &Mesh, mats: &[Mat4], out: &mut ReferenceOutput, normals: bool, tangents: bool) {
    let input = ReferenceInput {
        positions: &m.positions,
        normals: normals.then_some(&m.normals[..]),
        tangents: tangents.then_some(&m.tangents[..]),
        joints: &m.joints,
        weights: &m.weights,
        targets: &[],
        morph_weights: &[],
    };
    reference::deform_into(&input, mats, out);
}

/// The mesh's influences prepared with `encoding`, sorted by count or not.
fn options(m: &Mesh, encoding: InfluenceEncoding, sort_by_count: bool) -> Influences {
    let options = InfluenceOptions {
        encoding,
        sort_by_count,
    };
    Influences::with_options(&m.joints, &m.weights, m.influences.joint_count(), options).unwrap()
}

/// Runs `f` `iters` times on `pool` and times it: by the CPU time of the thread that ran it
/// when the pool has one thread (on a shared machine wall-clock time would also count other
/// processes' turns on the core; ozz-animation's figures are thread CPU time too), else by the
/// wall clock.
fn timed(pool: &rayon::ThreadPool, iters: u64, mut f: impl FnMut() + Send) -> Duration {
    pool.install(|| {
        let single = pool.current_num_threads() == 1;
        let (cpu, wall) = (thread_cpu_time(), Instant::now());
        for _ in 0..iters {
            f();
        }
        match (single, cpu, thread_cpu_time()) {
            (true, Some(a), Some(b)) => b - a,
            _ => wall.elapsed(),
        }
    })
}

/// This thread's CPU time, where the OS tells it.
fn thread_cpu_time() -> Option<Duration> {
    #[cfg(target_os = "linux")]
    {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
        Some(Duration::new(t.tv_sec as u64, t.tv_nsec as u32))
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// A one-thread rayon pool and one with every thread, to time both.
fn pools() -> (rayon::ThreadPool, rayon::ThreadPool) {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    (one, rayon::ThreadPoolBuilder::new().build().unwrap())
}

fn mesh100k(c: &mut Criterion) {
    const N: usize = 100_000;
    let m = mesh(N, 64, 1);
    let mats = pose(64, 2);
    let (one, all) = pools();
    let threads = all.current_num_threads();
    eprintln!(
        "kernel: {}, all threads = {threads}",
        sinew_skinning::selected_target()
    );
    let mut g = c.benchmark_group("mesh100k");
    g.throughput(Throughput::Elements(N as u64));
    for (name, tangents) in [("pn", false), ("pnt", true)] {
        let mut out = Buffers::new(N);
        g.bench_function(BenchmarkId::new(name, "simd-1thread"), |b| {
            b.iter_custom(|iters| {
                timed(&one, iters, || {
                    skin(&m, &mats, &mut out, tangents, Some(4096))
                })
            })
        });
        g.bench_function(
            BenchmarkId::new(name, format!("simd-{threads}threads")),
            |b| {
                b.iter_custom(|iters| {
                    timed(&all, iters, || {
                        skin(&m, &mats, &mut out, tangents, Some(4096))
                    })
                })
            },
        );
        let compact = options(&m, InfluenceEncoding::Compact, true);
        g.bench_function(BenchmarkId::new(name, "compact-1thread"), |b| {
            b.iter_custom(|iters| {
                timed(&one, iters, || {
                    skin_influences(&m, &compact, &mats, &mut out, true, tangents, Some(4096))
                })
            })
        });
        g.bench_function(
            BenchmarkId::new(name, format!("compact-{threads}threads")),
            |b| {
                b.iter_custom(|iters| {
                    timed(&all, iters, || {
                        skin_influences(&m, &compact, &mats, &mut out, true, tangents, Some(4096))
                    })
                })
            },
        );
        let mut r = ReferenceOutput::default();
        g.bench_function(BenchmarkId::new(name, "scalar-1thread"), |b| {
            b.iter(|| scalar(&m, &mats, &mut r, tangents))
        });
    }
    g.finish();
}

/// The Fox's real streams, or `None` without the assets folder.
fn fox() -> Option<(Mesh, bool)> {
    let dir = std::env::var_os("SINEW_ASSETS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets")
        });
    let path = dir.join("khronos/Fox/glTF-Binary/Fox.glb");
    let asset = sinew_gltf::GltfAsset::from_path(&path).ok()?;
    let p = &asset.meshes[0].primitives[0];
    let joints = asset.skins[0].joints.len();
    let influences = Influences::from_primitive(p, joints).ok()??;
    let n = p.vertex_count;
    Some((
        Mesh {
            positions: p.positions.clone(),
            normals: p
                .normals
                .clone()
                .unwrap_or_else(|| vec![[0.0, 1.0, 0.0]; n]),
            tangents: vec![[1.0, 0.0, 0.0, 1.0]; n],
            joints: p.joints.clone(),
            weights: p.weights.clone(),
            influences,
        },
        p.normals.is_some(),
    ))
}

fn fox1000(c: &mut Criterion) {
    const I: usize = 1000;
    let (m, normals, label) = match fox() {
        Some((m, normals)) => (m, normals, if normals { "fox-pn" } else { "fox-p" }),
        None => (mesh(1728, 24, 3), true, "synthetic-pn"),
    };
    let v = m.positions.len();
    eprintln!(
        "fox1000: {label}, {v} vertices, {} influence groups",
        m.influences.groups()
    );
    let poses: Vec<Vec<Mat4>> = (0..I).map(|i| pose(24, 100 + i as u64)).collect();
    let (one, all) = pools();
    let threads = all.current_num_threads();
    let mut outs: Vec<Buffers> = (0..I).map(|_| Buffers::new(v)).collect();
    let mut g = c.benchmark_group("fox1000");
    g.throughput(Throughput::Elements((v * I) as u64));
    eprintln!(
        "fox1000: vertices with 1, 2, 3, 4, more influences: {:?}",
        m.influences.influence_counts()
    );
    let unsorted = options(&m, InfluenceEncoding::Wide, false);
    let compact = options(&m, InfluenceEncoding::Compact, true);
    for (layout, influences) in [
        ("simd", &m.influences),
        ("unsorted", &unsorted),
        ("compact", &compact),
    ] {
        for (pool_label, pool) in [
            (format!("{layout}-1thread"), &one),
            (format!("{layout}-{threads}threads"), &all),
        ] {
            g.bench_function(BenchmarkId::new(label, pool_label), |b| {
                b.iter_custom(|iters| {
                    timed(pool, iters, || {
                        outs.par_iter_mut().zip(&poses).for_each(|(o, p)| {
                            skin_influences(&m, influences, p, o, normals, false, None)
                        })
                    })
                })
            });
        }
    }
    // The default influences, four instances at a time through `SkinningJob::run_all`.
    for (pool_label, pool) in [
        ("together-1thread".to_string(), &one),
        (format!("together-{threads}threads"), &all),
    ] {
        g.bench_function(BenchmarkId::new(label, pool_label), |b| {
            b.iter_custom(|iters| {
                timed(pool, iters, || {
                    outs.par_chunks_mut(INSTANCES_AT_ONCE)
                        .zip(poses.par_chunks(INSTANCES_AT_ONCE))
                        .for_each(|(outs, poses)| {
                            let mut jobs: Vec<SkinningJob> = outs
                                .iter_mut()
                                .zip(poses)
                                .map(|(o, p)| job(&m, &m.influences, p, o, normals, false))
                                .collect();
                            SkinningJob::run_all(&mut jobs).unwrap();
                        })
                })
            })
        });
    }
    let mut refs: Vec<ReferenceOutput> = (0..I).map(|_| ReferenceOutput::default()).collect();
    g.bench_function(BenchmarkId::new(label, "scalar-1thread"), |b| {
        b.iter(|| {
            for (o, p) in refs.iter_mut().zip(&poses) {
                scalar_with(&m, p, o, normals, false);
            }
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = mesh100k, fox1000
}
criterion_main!(benches);
