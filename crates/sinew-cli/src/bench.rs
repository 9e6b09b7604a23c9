//! `sinew bench [FILE] [--instances N] [--frames F] [--threads T] [--backend cpu|wgpu|vulkan]`:
//! the whole per-frame pipeline on a crowd, timed per stage.
//!
//! Spawns `N` instances of the asset (the built-in demo character by default), gives each an
//! [`AnimationPlayer`] playing its first clip on repeat at its own phase, then runs `F` frames
//! of `animate` → [`TransformPropagation`] → skinning (the CPU [`SkinningSystem`], or a GPU
//! back end fed with every instance's joint matrices in one upload and one dispatch) and
//! prints the median time of each stage with per-item rates. This is sinew's main job; the
//! criterion benches in `benches/` and the crates' `benches/` measure each stage alone.

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use sinew_animation::{animate, AnimationPlayer, LoopMode};
use sinew_gltf::GltfAsset;
use sinew_scene::hecs::World;
use sinew_scene::{MeshBinding, SceneInstance, SkinBinding};
use sinew_skinning::SkinningSystem;
use sinew_transform::{Prefetch, TransformPropagation};

/// Settings of one `sinew bench` run.
pub struct Settings<'a> {
    /// The asset; `None` for the demo.
    pub file: Option<&'a Path>,
    /// Instances spawned.
    pub instances: usize,
    /// Frames timed (after one untimed warm-up frame).
    pub frames: usize,
    /// Worker threads (`None`: rayon's default, one per core).
    pub threads: Option<usize>,
    /// `cpu`, `wgpu` or `vulkan`.
    pub backend: &'a str,
    /// Print JSON instead of text.
    pub json: bool,
}

/// Seconds of one frame step in the benchmark (60 Hz).
const FRAME_DT: f32 = 1.0 / 60.0;

/// Runs the benchmark and prints its report.
pub fn run(settings: &Settings<'_>) -> Result<(), String> {
    if settings.instances == 0 || settings.frames == 0 {
        return Err("--instances and --frames must be at least 1".into());
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(threads) = settings.threads {
        pool = pool.num_threads(threads.max(1));
    }
    let pool = pool.build().map_err(|e| format!("thread pool: {e}"))?;
    let report = pool.install(|| measure(settings, pool.current_num_threads()))?;
    print!(
        "{}",
        if settings.json {
            report.json()
        } else {
            report.text()
        }
    );
    Ok(())
}

/// The per-frame stage timings, one entry per frame.
#[derive(Default)]
struct Timings {
    animate: Vec<Duration>,
    propagate: Vec<Duration>,
    skin: Vec<Duration>,
    /// GPU back ends: poses, upload, GPU (see `Backend::skin`).
    gpu: [Vec<Duration>; 3],
}

fn median(samples: &[Duration]) -> Duration {
    let mut sorted = samples.to_vec();
    sorted.sort();
    sorted[sorted.len() / 2]
}

/// Runs the frames on the current pool and returns the medians.
fn measure(settings: &Settings<'_>, threads: usize) -> Result<Report, String> {
    let (label, asset) = crate::load(settings.file)?;

    let mut world = World::new();
    let mut instances = Vec::with_capacity(settings.instances);
    for i in 0..settings.instances {
        let instance = asset.spawn(&mut world).map_err(|e| e.to_string())?;
        attach_player(&mut world, &instance, i, settings.instances)?;
        instances.push(instance);
    }
    let counts = Counts::of(&world, &asset, &instances);

    // Skinning streams through the caches between two propagations: prefetch the rows.
    let mut propagation = TransformPropagation::new().with_prefetch(Prefetch::Always);
    let mut backend = Backend::new(settings.backend, &mut world)?;
    let mut timings = Timings::default();
    // Frame 0 is a warm-up: it binds the players, builds the propagation order and prepares
    // (or uploads) the meshes, which later frames reuse.
    let bar = crate::progress::bar(settings.frames as u64 + 1, "bench: frames");
    for frame in 0..=settings.frames {
        bar.inc(1);
        let t0 = Instant::now();
        animate(&mut world, FRAME_DT);
        let t1 = Instant::now();
        propagation.run(&mut world).map_err(|e| e.to_string())?;
        let t2 = Instant::now();
        let split = backend.skin(&mut world)?;
        let t3 = Instant::now();
        if frame > 0 {
            timings.animate.push(t1 - t0);
            timings.propagate.push(t2 - t1);
            timings.skin.push(t3 - t2);
            if let Some(split) = split {
                for (stage, t) in timings.gpu.iter_mut().zip(split) {
                    stage.push(t);
                }
            }
        }
    }
    bar.finish_and_clear();
    let report = Report {
        label,
        backend: backend.describe(),
        threads,
        instances: settings.instances,
        frames: settings.frames,
        counts,
        animate: median(&timings.animate),
        propagate: median(&timings.propagate),
        skin: median(&timings.skin),
        gpu_split: (!timings.gpu[0].is_empty()).then(|| timings.gpu.each_ref().map(|t| median(t))),
    };
    Ok(report)
}

/// Gives instance `i` of `n` a player on its first root, playing clip 0 on repeat, started at
/// phase `i / n` of the clip so the crowd does not move in lockstep.
fn attach_player(
    world: &mut World,
    instance: &SceneInstance,
    i: usize,
    n: usize,
) -> Result<(), String> {
    let (Some(&root), Some(clip)) = (instance.roots.first(), instance.animations.first()) else {
        return Ok(());
    };
    let mut player = AnimationPlayer::new(instance).map_err(|e| e.to_string())?;
    let playing = player.play(0).map_err(|e| e.to_string())?;
    playing.set_loop_mode(LoopMode::Repeat);
    playing.seek(clip.duration * i as f32 / n as f32);
    world
        .insert_one(root, player)
        .map_err(|e| format!("attach player: {e}"))
}

/// What one frame processes.
struct Counts {
    nodes: usize,
    channels: usize,
    vertices: usize,
}

impl Counts {
    fn of(world: &World, asset: &GltfAsset, instances: &[SceneInstance]) -> Self {
        let nodes = instances.iter().map(|i| i.entities().count()).sum();
        let channels = match asset.animations.first() {
            Some(clip) => clip.channels.len() * instances.len(),
            None => 0,
        };
        let vertices = world
            .query::<(&MeshBinding, Option<&SkinBinding>)>()
            .iter()
            .map(|(binding, skin)| {
                let mesh = &binding.mesh;
                if !mesh.is_deformed(skin.is_some()) {
                    return 0;
                }
                mesh.primitives
                    .iter()
                    .map(|p| p.vertex_count)
                    .sum::<usize>()
            })
            .sum();
        Self {
            nodes,
            channels,
            vertices,
        }
    }
}

struct Report {
    label: String,
    backend: String,
    threads: usize,
    instances: usize,
    frames: usize,
    counts: Counts,
    animate: Duration,
    propagate: Duration,
    skin: Duration,
    /// GPU back ends: median poses, upload and GPU times within `skin`.
    gpu_split: Option<[Duration; 3]>,
}

fn per_item_ns(time: Duration, items: usize) -> f64 {
    if items == 0 {
        0.0
    } else {
        time.as_secs_f64() * 1e9 / items as f64
    }
}

fn per_second_millions(time: Duration, items: usize) -> f64 {
    if time.is_zero() {
        0.0
    } else {
        items as f64 / time.as_secs_f64() / 1e6
    }
}

impl Report {
    fn frame(&self) -> Duration {
        self.animate + self.propagate + self.skin
    }

    fn text(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let c = &self.counts;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{}: {} instances, {} nodes, {} channels, {} skinned vertices per frame",
            self.label, self.instances, c.nodes, c.channels, c.vertices
        );
        let _ = writeln!(
            out,
            "{} threads, skinning on {}, median of {} frames:",
            self.threads, self.backend, self.frames
        );
        let _ = writeln!(
            out,
            "  animate    {:8.3} ms  ({:.1} ns per channel sample)",
            ms(self.animate),
            per_item_ns(self.animate, c.channels)
        );
        let _ = writeln!(
            out,
            "  propagate  {:8.3} ms  ({:.1} ns per node)",
            ms(self.propagate),
            per_item_ns(self.propagate, c.nodes)
        );
        let _ = writeln!(
            out,
            "  skin       {:8.3} ms  ({:.1} M vertices/s)",
            ms(self.skin),
            per_second_millions(self.skin, c.vertices)
        );
        if let Some([poses, upload, gpu]) = self.gpu_split {
            let _ = writeln!(
                out,
                "    poses    {:8.3} ms  (joint matrices and morph weights, on the CPU)",
                ms(poses)
            );
            let _ = writeln!(out, "    upload   {:8.3} ms", ms(upload));
            let _ = writeln!(
                out,
                "    gpu      {:8.3} ms  ({:.1} M vertices/s, submission to completion)",
                ms(gpu),
                per_second_millions(gpu, c.vertices)
            );
        }
        let _ = writeln!(
            out,
            "  frame      {:8.3} ms  ({:.0} instances per 16.7 ms frame)",
            ms(self.frame()),
            self.instances as f64 * (1.0 / 60.0) / self.frame().as_secs_f64().max(1e-12)
        );
        out
    }

    fn json(&self) -> String {
        let c = &self.counts;
        serde_json::json!({
            "asset": self.label,
            "backend": self.backend,
            "threads": self.threads,
            "instances": self.instances,
            "frames": self.frames,
            "nodes": c.nodes,
            "channels": c.channels,
            "skinnedVertices": c.vertices,
            "medianMs": {
                "animate": self.animate.as_secs_f64() * 1e3,
                "propagate": self.propagate.as_secs_f64() * 1e3,
                "skin": self.skin.as_secs_f64() * 1e3,
                "frame": self.frame().as_secs_f64() * 1e3,
            },
            "nsPerChannelSample": per_item_ns(self.animate, c.channels),
            "nsPerNode": per_item_ns(self.propagate, c.nodes),
            "skinnedVerticesPerSecond": per_second_millions(self.skin, c.vertices) * 1e6,
            "gpuSkinMs": self.gpu_split.map(|[poses, upload, gpu]| serde_json::json!({
                "poses": poses.as_secs_f64() * 1e3,
                "upload": upload.as_secs_f64() * 1e3,
                "gpu": gpu.as_secs_f64() * 1e3,
            })),
        })
        .to_string()
            + "\n"
    }
}

/// The skinning stage: the CPU system, or a GPU back end.
enum Backend {
    Cpu(SkinningSystem),
    #[cfg(any(feature = "wgpu", feature = "vulkan"))]
    Gpu(Box<crate::gpu::GpuCrowd>),
}

impl Backend {
    fn new(name: &str, world: &mut World) -> Result<Self, String> {
        match name {
            "cpu" => Ok(Self::Cpu(SkinningSystem::new())),
            #[cfg(any(feature = "wgpu", feature = "vulkan"))]
            "wgpu" | "vulkan" => Ok(Self::Gpu(Box::new(crate::gpu::GpuCrowd::new(name, world)?))),
            #[cfg(not(any(feature = "wgpu", feature = "vulkan")))]
            "wgpu" | "vulkan" => {
                let _ = world;
                Err(format!(
                    "--backend {name}: this sinew was built without GPU back ends \
                     (rebuild with `--features {name}`)"
                ))
            }
            other => Err(format!("--backend {other:?}: expected cpu, wgpu or vulkan")),
        }
    }

    fn describe(&self) -> String {
        match self {
            Self::Cpu(_) => format!("cpu ({})", sinew_skinning::selected_target()),
            #[cfg(any(feature = "wgpu", feature = "vulkan"))]
            Self::Gpu(crowd) => crowd.describe(),
        }
    }

    /// Skins every mesh node; for a GPU back end also returns where the time went: poses
    /// computed on the CPU, their upload, and the GPU's work from submission to completion.
    fn skin(&mut self, world: &mut World) -> Result<Option<[Duration; 3]>, String> {
        match self {
            Self::Cpu(system) => {
                let report = system.run(world);
                match report.errors.first() {
                    Some((entity, error)) => Err(format!("skinning {entity:?}: {error}")),
                    None => Ok(None),
                }
            }
            #[cfg(any(feature = "wgpu", feature = "vulkan"))]
            Self::Gpu(crowd) => {
                let t = crowd.skin(world)?;
                Ok(Some([t.poses, t.upload, t.gpu]))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_crowd_runs_every_stage() {
        let settings = Settings {
            file: None,
            instances: 3,
            frames: 2,
            threads: Some(1),
            backend: "cpu",
            json: true,
        };
        run(&settings).unwrap();
    }

    #[test]
    fn counts_cover_every_instance() {
        let asset = GltfAsset::demo();
        let mut world = World::new();
        let instances: Vec<_> = (0..4).map(|_| asset.spawn(&mut world).unwrap()).collect();
        let counts = Counts::of(&world, &asset, &instances);
        let vertices: usize = asset.meshes[0]
            .primitives
            .iter()
            .map(|p| p.vertex_count)
            .sum();
        assert_eq!(counts.vertices, 4 * vertices);
        assert_eq!(counts.nodes, 4 * asset.nodes.len());
        assert_eq!(counts.channels, 4 * asset.animations[0].channels.len());
    }

    /// A GPU back end reports where its skinning time went: poses, upload and GPU work
    /// within the stage; the CPU one does not. Skips without a GPU adapter unless
    /// `SINEW_REQUIRE_GPU=1`.
    #[test]
    fn gpu_back_ends_split_the_skinning_time() {
        let settings = |backend| Settings {
            file: None,
            instances: 4,
            frames: 3,
            threads: Some(2),
            backend,
            json: false,
        };
        assert!(measure(&settings("cpu"), 2).unwrap().gpu_split.is_none());
        for &backend in crate::GPU_BACKENDS {
            let Some(report) = crate::unless_no_gpu(backend, measure(&settings(backend), 2)) else {
                continue;
            };
            let [poses, upload, gpu] = report.gpu_split.expect("a GPU back end splits");
            // Each part is within its frame's skinning stage, so each median is within the
            // stage's median (the sum of the medians need not be); the GPU's work is never free.
            for part in [poses, upload, gpu] {
                assert!(
                    part <= report.skin,
                    "{backend}: {part:?} > {:?}",
                    report.skin
                );
            }
            assert!(!gpu.is_zero(), "{backend}");
            let text = report.text();
            assert!(
                text.contains("    gpu ") && text.contains("    poses "),
                "{text}"
            );
            let json: serde_json::Value = serde_json::from_str(&report.json()).unwrap();
            assert!(json["gpuSkinMs"]["gpu"].as_f64().unwrap() > 0.0);
        }
    }

    #[test]
    fn bad_settings_are_errors() {
        let mut settings = Settings {
            file: None,
            instances: 0,
            frames: 1,
            threads: Some(1),
            backend: "cpu",
            json: false,
        };
        assert!(run(&settings).is_err());
        settings.instances = 1;
        settings.backend = "metal";
        assert!(run(&settings).unwrap_err().contains("expected cpu"));
    }
}
