//! What the viewer plays: one glTF asset spawned as a crowd of instances in a `hecs::World`,
//! each with its own `AnimationPlayer`, and the library's systems that advance them.
//!
//! Every control of the panel and the keyboard ends here as a call on each instance's
//! [`AnimationPlayer`] (crossfade, pause, seek, speed, loop mode, weights), and every frame
//! runs the library's stages in the order `sinew::Runtime::update` runs them, one at a time so
//! that each can be timed: [`animate`], [`TransformPropagation::run`] then [`solve_ik`], then
//! the CPU [`SkinningSystem`] or the GPU [`GpuSkinningSystem`]. The viewer has no animation
//! logic of its own.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use sinew::animation::ik::solve_ik;
use sinew::animation::{animate, AnimationPlayer, LoopMode};
use sinew::glam::Vec3;
use sinew::gltf::GltfAsset;
use sinew::hecs::{Entity, World};
use sinew::scene::{Camera, GlobalTransform, MeshBinding, SceneInstance, Transform};
use sinew::skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew::skinning::gpu::GpuSkinningSystem;
use sinew::skinning::{SkinnedBounds, SkinningSystem};
use sinew::transform::{Prefetch, TransformPropagation};
use sinew_render::Bounds;

/// The asset at `file`, or the built-in demo; the error names the file. A panic inside the
/// loader (a bug: it is written to return errors) is turned into an error too, so that a
/// dropped file can never take the window down.
///
/// # Errors
/// The loader's error, naming the file and the glTF element.
pub fn load(file: Option<&Path>) -> Result<(String, GltfAsset), String> {
    let Some(path) = file else {
        return Ok(("built-in demo".to_owned(), GltfAsset::demo()));
    };
    let path: PathBuf = path.to_owned();
    let loaded = std::panic::catch_unwind(|| GltfAsset::from_path(&path));
    match loaded {
        Ok(Ok(asset)) => Ok((path.display().to_string(), asset)),
        Ok(Err(e)) => Err(format!("{}: {e}", path.display())),
        Err(_) => Err(format!(
            "{}: the loader failed (a bug in sinew)",
            path.display()
        )),
    }
}

/// The most instances the crowd may have (a 100 × 100 grid).
pub const MAX_INSTANCES: usize = 10_000;

/// Who deforms the vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skinning {
    /// [`SkinningSystem`] on the CPU; the renderer uploads its `SkinnedMesh` output.
    Cpu,
    /// [`GpuSkinningSystem`] with the wgpu back end on the window's device; the renderer draws
    /// its output buffers in place.
    Gpu,
}

/// How long each stage of the last frame took (CPU time on the calling thread).
#[derive(Clone, Copy, Debug, Default)]
pub struct StageTimes {
    /// [`animate`]: sampling and blending every player's clips.
    pub animate: Duration,
    /// [`TransformPropagation::run`] and [`solve_ik`].
    pub propagate: Duration,
    /// The CPU skinning system, or the GPU one's poses, upload and submission (the GPU's own
    /// work runs after, overlapping the draw).
    pub skin: Duration,
}

/// One node of the glTF scene tree as the panel lists it.
#[derive(Clone, Debug)]
pub struct TreeNode {
    /// `nodes[i]`'s name, or `nodes[i]` when it has none.
    pub label: String,
    /// Its children's indices in [`Scene::tree`].
    pub children: Vec<usize>,
    /// Whether some skin uses it as a joint.
    pub joint: bool,
    /// What else it carries: `mesh 0`, `skin 1`, `camera 0`.
    pub carries: Vec<String>,
}

/// A glTF camera the view can be switched to: the first instance's node that uses it.
#[derive(Clone, Debug)]
pub struct SceneCamera {
    /// `cameras[i]` and the node's name.
    pub label: String,
    /// The node's entity in the first instance.
    pub node: Entity,
}

/// One spawned copy of the asset and the entity holding its player.
struct Placed {
    instance: SceneInstance,
    player: Entity,
}

/// The asset, its crowd and the systems that animate and skin it.
pub struct Scene {
    /// What was loaded: a path, or `built-in demo`.
    pub label: String,
    /// The decoded asset (shared with the renderer's materials).
    pub asset: Arc<GltfAsset>,
    /// The world every instance lives in.
    pub world: World,
    crowd: Vec<Placed>,
    /// The distance between neighbours of the crowd's grid.
    spacing: f32,
    propagation: TransformPropagation,
    cpu: SkinningSystem,
    /// Made on the first switch to GPU skinning (it needs the window's device).
    gpu: Option<GpuSkinningSystem<WgpuSkinner>>,
    /// Who skins now.
    pub skinning: Skinning,
    /// The clip picked last (`None`: the rest pose, for assets without animations).
    pub clip: Option<usize>,
    /// The loop mode given to every clip started.
    pub loop_mode: LoopMode,
    /// The speed given to every clip (negative plays backwards).
    pub speed: f32,
    /// Seconds a clip change crossfades over (0: switch at once).
    pub crossfade: f32,
    paused: bool,
    /// The scene tree, every node of the asset; `roots` are the default scene's.
    pub tree: Vec<TreeNode>,
    /// Indices in [`Self::tree`] of the default scene's roots.
    pub roots: Vec<usize>,
    /// The glTF cameras of the first instance.
    pub cameras: Vec<SceneCamera>,
}

/// The time a `step` moves the play heads by: one frame at 60 frames a second.
pub const STEP: f32 = 1.0 / 60.0;

impl Scene {
    /// Spawns `instances` copies of `asset` (at least 1) and starts its first clip on each,
    /// looping, at phases spread over the clip.
    ///
    /// # Errors
    /// The asset's spawn or player errors (a file sinew loaded but cannot play), as text
    /// starting with `label`.
    pub fn new(label: String, asset: GltfAsset, instances: usize) -> Result<Self, String> {
        let asset = Arc::new(asset);
        let (tree, roots) = scene_tree(&asset);
        let mut scene = Self {
            label,
            clip: (!asset.animations.is_empty()).then_some(0),
            asset,
            world: World::new(),
            crowd: Vec::new(),
            spacing: 1.0,
            propagation: TransformPropagation::new().with_prefetch(Prefetch::Always),
            cpu: SkinningSystem::new(),
            gpu: None,
            skinning: Skinning::Cpu,
            loop_mode: LoopMode::Repeat,
            speed: 1.0,
            crossfade: 0.3,
            paused: false,
            tree,
            roots,
            cameras: Vec::new(),
        };
        let name = scene.label.clone();
        let named = |e: String| format!("{name}: {e}");
        scene.spacing = scene.measure_spacing().map_err(named)?;
        scene.set_instances(instances).map_err(named)?;
        Ok(scene)
    }

    /// The grid spacing: the width of one instance in its rest pose, plus a third.
    fn measure_spacing(&mut self) -> Result<f32, String> {
        let mut world = World::new();
        self.asset.spawn(&mut world).map_err(|e| e.to_string())?;
        TransformPropagation::new()
            .run(&mut world)
            .map_err(|e| e.to_string())?;
        let (lo, hi) = world_box(&world, false);
        let size = if lo.cmple(hi).all() {
            (hi - lo).max_element()
        } else {
            1.0
        };
        Ok((size * 1.3).max(1e-3))
    }

    /// How many instances there are.
    pub fn instances(&self) -> usize {
        self.crowd.len()
    }

    /// Respawns the crowd with `count` instances (1 to [`MAX_INSTANCES`]) on a square grid
    /// in the XZ plane around the origin, each playing the current clip at its own phase.
    ///
    /// # Errors
    /// The asset's spawn or player errors, as text.
    pub fn set_instances(&mut self, count: usize) -> Result<(), String> {
        let count = count.clamp(1, MAX_INSTANCES);
        for placed in self.crowd.drain(..) {
            placed.instance.despawn(&mut self.world);
            let _ = self.world.despawn(placed.player);
        }
        let columns = (count as f32).sqrt().ceil() as usize;
        let rows = count.div_ceil(columns);
        for i in 0..count {
            let (column, row) = ((i % columns) as f32, (i / columns) as f32);
            let at = Vec3::new(
                (column - 0.5 * (columns - 1) as f32) * self.spacing,
                0.0,
                (row - 0.5 * (rows - 1) as f32) * self.spacing,
            );
            let instance = self
                .asset
                .spawn_with_transform(&mut self.world, Transform::from_translation(at))
                .map_err(|e| e.to_string())?;
            let player = AnimationPlayer::new(&instance).map_err(|e| e.to_string())?;
            let player = self.world.spawn((player,));
            self.crowd.push(Placed { instance, player });
        }
        self.cameras = self.find_cameras();
        if let Some(clip) = self.clip {
            self.start(clip, 0.0)?;
        }
        let duration = self.clip_duration();
        for (i, placed) in self.crowd.iter().enumerate() {
            if let Ok(mut player) = self.world.get::<&mut AnimationPlayer>(placed.player) {
                // Steps of the golden ratio spread neighbours' phases apart for any count.
                player.seek((i as f32 * 0.618_034).fract() * duration);
                if self.paused {
                    player.pause();
                }
            }
        }
        Ok(())
    }

    fn find_cameras(&self) -> Vec<SceneCamera> {
        let Some(first) = self.crowd.first() else {
            return Vec::new();
        };
        let mut cameras = Vec::new();
        for (n, node) in self.asset.nodes.iter().enumerate() {
            let (Some(camera), Some(entity)) = (node.camera, first.instance.entity(n)) else {
                continue;
            };
            let name = node.name.as_deref().unwrap_or("unnamed");
            cameras.push(SceneCamera {
                label: format!("cameras[{camera}] on nodes[{n}] ({name})"),
                node: entity,
            });
        }
        cameras
    }

    /// The first instance's glTF camera `index` (into [`Self::cameras`]): its world matrix
    /// and projection, after this frame's propagation.
    pub fn camera(&self, index: usize) -> Option<(sinew::glam::Mat4, Camera)> {
        let node = self.cameras.get(index)?.node;
        let global = self.world.get::<&GlobalTransform>(node).ok()?;
        let camera = self.world.get::<&Camera>(node).ok()?;
        Some((global.0.to_mat4(), (*camera).clone()))
    }

    fn players(&self) -> impl Iterator<Item = Entity> + '_ {
        self.crowd.iter().map(|p| p.player)
    }

    /// Runs `change` on every instance's player.
    fn each_player(&mut self, mut change: impl FnMut(&mut AnimationPlayer)) {
        let players: Vec<Entity> = self.players().collect();
        for entity in players {
            if let Ok(mut player) = self.world.get::<&mut AnimationPlayer>(entity) {
                change(&mut player);
            }
        }
    }

    /// Crossfades every instance to clip `clip` over `fade` seconds (`0`: at once), keeping
    /// the loop mode and speed.
    fn start(&mut self, clip: usize, fade: f32) -> Result<(), String> {
        let (mode, speed, paused) = (self.loop_mode, self.speed, self.paused);
        let mut error = None;
        self.each_player(|player| match player.crossfade(clip, fade) {
            Ok(playing) => {
                playing.set_loop_mode(mode);
                playing.set_speed(speed);
                if paused {
                    player.pause();
                }
            }
            Err(e) => error = Some(e.to_string()),
        });
        error.map_or(Ok(()), Err)
    }

    /// Plays clip `clip` (an index into the asset's animations), crossfading over
    /// [`Self::crossfade`] seconds.
    ///
    /// # Errors
    /// A clip index the asset does not have.
    pub fn play(&mut self, clip: usize) -> Result<(), String> {
        if clip >= self.asset.animations.len() {
            return Err(format!(
                "no animations[{clip}]: the asset has {}",
                self.asset.animations.len()
            ));
        }
        self.start(clip, self.crossfade)?;
        self.clip = Some(clip);
        Ok(())
    }

    /// Whether playback is paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Pauses or resumes every player.
    pub fn set_paused(&mut self, paused: bool) {
        self.paused = paused;
        self.each_player(|p| if paused { p.pause() } else { p.resume() });
    }

    /// Sets the speed of every playing clip.
    pub fn set_speed(&mut self, speed: f32) {
        self.speed = speed;
        self.each_player(|p| p.set_speed(speed));
    }

    /// Sets the loop mode of every playing clip.
    pub fn set_loop_mode(&mut self, mode: LoopMode) {
        self.loop_mode = mode;
        self.each_player(|p| p.set_loop_mode(mode));
    }

    /// Sets the blend weight of clip `clip` on every player that plays it.
    pub fn set_weight(&mut self, clip: usize, weight: f32) {
        self.each_player(|p| {
            if let Some(playing) = p.playing_mut(clip) {
                playing.set_weight(weight);
            }
        });
    }

    /// Moves every instance's play heads to `time`, keeping each instance's phase.
    pub fn seek(&mut self, time: f32) {
        let Some(now) = self.time() else { return };
        let delta = time - now;
        let mut targets = Vec::new();
        for entity in self.players() {
            if let Ok(player) = self.world.get::<&AnimationPlayer>(entity) {
                let times: Vec<(usize, f32)> = player
                    .playing()
                    .iter()
                    .map(|c| (c.clip(), c.sample_time() + delta))
                    .collect();
                targets.push((entity, times));
            }
        }
        for (entity, times) in targets {
            if let Ok(mut player) = self.world.get::<&mut AnimationPlayer>(entity) {
                for (clip, t) in times {
                    if let Some(playing) = player.playing_mut(clip) {
                        playing.seek(t);
                    }
                }
            }
        }
    }

    /// Steps every play head by `frames` × [`STEP`] (negative: back) through [`animate`],
    /// then pauses: the arrow keys.
    pub fn step(&mut self, frames: i32) {
        self.set_paused(false);
        animate(&mut self.world, frames as f32 * STEP);
        self.set_paused(true);
    }

    /// The first instance's clips playing now: clip index, sample time, duration, blend
    /// weight (before the crossfade factor) and effective weight.
    pub fn playing(&self) -> Vec<(usize, f32, f32, f32, f32)> {
        let Some(first) = self.crowd.first() else {
            return Vec::new();
        };
        let Ok(player) = self.world.get::<&AnimationPlayer>(first.player) else {
            return Vec::new();
        };
        player
            .playing()
            .iter()
            .map(|c| {
                (
                    c.clip(),
                    c.sample_time(),
                    c.duration(),
                    c.weight(),
                    c.effective_weight(),
                )
            })
            .collect()
    }

    /// The first instance's sample time of the picked clip, if it plays.
    pub fn time(&self) -> Option<f32> {
        let clip = self.clip?;
        self.playing()
            .into_iter()
            .find(|p| p.0 == clip)
            .map(|p| p.1)
    }

    /// The picked clip's duration (0 without one).
    pub fn clip_duration(&self) -> f32 {
        self.clip
            .and_then(|c| self.asset.animations.get(c))
            .map_or(0.0, |c| c.duration)
    }

    /// A clip's name for lists: its glTF name, or `animations[i]`.
    pub fn clip_name(&self, clip: usize) -> String {
        match self
            .asset
            .animations
            .get(clip)
            .and_then(|c| c.name.as_ref())
        {
            Some(name) => name.clone(),
            None => format!("animations[{clip}]"),
        }
    }

    /// The GPU skinning system, once made by [`Self::set_gpu`].
    pub fn gpu(&self) -> Option<&GpuSkinningSystem<WgpuSkinner>> {
        self.gpu.as_ref()
    }

    /// Skins on the GPU from now on, with the system made by `make` the first time (on the
    /// window's device, so that the renderer can draw its output buffers in place).
    ///
    /// # Errors
    /// `make`'s error (the device lacks what the shader needs).
    pub fn set_gpu(
        &mut self,
        make: impl FnOnce() -> Result<GpuSkinningSystem<WgpuSkinner>, String>,
    ) -> Result<(), String> {
        if self.gpu.is_none() {
            self.gpu = Some(make()?);
        }
        self.skinning = Skinning::Gpu;
        Ok(())
    }

    /// Runs one frame of the library's stages: players advanced by `dt` seconds, transforms
    /// propagated and IK solved, vertices skinned by the current back end. Returns how long
    /// each stage took, and the first node the skinning system had to skip, if any.
    ///
    /// # Errors
    /// A hierarchy cycle, or a device error of the GPU system.
    pub fn update(&mut self, dt: f32) -> Result<(StageTimes, Option<String>), String> {
        let start = Instant::now();
        animate(&mut self.world, dt);
        let animated = Instant::now();
        self.propagation
            .run(&mut self.world)
            .map_err(|e| e.to_string())?;
        let _ = solve_ik(&mut self.world);
        let propagated = Instant::now();
        let report = match (self.skinning, &mut self.gpu) {
            (Skinning::Gpu, Some(gpu)) => gpu
                .run(&mut self.world)
                .map_err(|e| format!("GPU skinning: {e}"))?,
            _ => self.cpu.run(&mut self.world),
        };
        let skinned = Instant::now();
        let problem = report
            .errors
            .first()
            .map(|(entity, e)| format!("skinning {entity:?}: {e}"));
        Ok((
            StageTimes {
                animate: animated - start,
                propagate: propagated - animated,
                skin: skinned - propagated,
            },
            problem,
        ))
    }

    /// The box around every mesh node this frame, in world space: the skinned bounds the
    /// skinning systems write, else the rest positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        world_box(&self.world, true)
    }
}

/// The box around every mesh node of `world`, in world space: each node's box (its
/// `SkinnedBounds` when `skinned` and it has one, else its mesh's rest positions) moved by
/// its `GlobalTransform`, corner by corner.
fn world_box(world: &World, skinned: bool) -> (Vec3, Vec3) {
    let mut bounds = Bounds::default();
    let mut query = world.query::<(&MeshBinding, &GlobalTransform, Option<&SkinnedBounds>)>();
    for (binding, global, skinned_bounds) in query.iter() {
        let local = match skinned_bounds.filter(|_| skinned) {
            Some(b) => Some((b.min, b.max)),
            None => mesh_bounds(binding),
        };
        let Some((lo, hi)) = local else { continue };
        let matrix = global.0.to_mat4();
        for corner in 0..8 {
            let pick = |bit: usize, a: f32, b: f32| if corner & bit == 0 { a } else { b };
            bounds.add_point(matrix.transform_point3(Vec3::new(
                pick(1, lo.x, hi.x),
                pick(2, lo.y, hi.y),
                pick(4, lo.z, hi.z),
            )));
        }
    }
    (bounds.min, bounds.max)
}

/// The box of a mesh's rest positions, in the mesh node's space.
fn mesh_bounds(binding: &MeshBinding) -> Option<(Vec3, Vec3)> {
    binding
        .mesh
        .primitives
        .iter()
        .filter_map(|p| p.bounds())
        .map(|(a, b)| (Vec3::from(a), Vec3::from(b)))
        .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
}

/// Every node of `asset` as a tree entry, and the default scene's roots (or, without a
/// scene, the nodes without a parent).
fn scene_tree(asset: &GltfAsset) -> (Vec<TreeNode>, Vec<usize>) {
    let joints: std::collections::HashSet<usize> = asset
        .skins
        .iter()
        .flat_map(|s| s.joints.iter().copied())
        .collect();
    let tree = asset
        .nodes
        .iter()
        .enumerate()
        .map(|(n, node)| {
            let mut carries = Vec::new();
            if let Some(m) = node.mesh {
                carries.push(format!("mesh {m}"));
            }
            if let Some(s) = node.skin {
                carries.push(format!("skin {s}"));
            }
            if let Some(c) = node.camera {
                carries.push(format!("camera {c}"));
            }
            TreeNode {
                label: node.name.clone().unwrap_or_else(|| format!("nodes[{n}]")),
                children: node
                    .children
                    .iter()
                    .copied()
                    .filter(|&c| c < asset.nodes.len())
                    .collect(),
                joint: joints.contains(&n),
                carries,
            }
        })
        .collect();
    let roots = match asset
        .default_scene
        .or((!asset.scenes.is_empty()).then_some(0))
    {
        Some(s) => asset.scenes[s].nodes.clone(),
        None => (0..asset.nodes.len())
            .filter(|&n| asset.nodes[n].parent.is_none())
            .collect(),
    };
    (tree, roots)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo(instances: usize) -> Scene {
        Scene::new("built-in demo".into(), GltfAsset::demo(), instances).unwrap()
    }

    /// The pose of every node of the first instance: the world matrices after a frame.
    fn pose(scene: &Scene) -> Vec<[f32; 12]> {
        scene.crowd[0]
            .instance
            .entities()
            .map(|e| {
                let g = scene.world.get::<&GlobalTransform>(e).unwrap();
                let m = g.0.to_mat4().to_cols_array();
                std::array::from_fn(|i| m[i])
            })
            .collect()
    }

    #[test]
    fn a_crowd_is_a_grid_of_instances_at_different_phases() {
        let mut scene = demo(9);
        assert_eq!(scene.instances(), 9);
        scene.update(0.0).unwrap();
        let times: Vec<f32> = scene
            .players()
            .map(|e| {
                let p = scene.world.get::<&AnimationPlayer>(e).unwrap();
                p.playing()[0].sample_time()
            })
            .collect();
        let mut distinct = times.clone();
        distinct.sort_by(f32::total_cmp);
        distinct.dedup();
        assert_eq!(distinct.len(), 9, "phases {times:?}");
        // The crowd spreads over about three instance widths each way.
        let (lo, hi) = scene.bounds();
        assert!(hi.x - lo.x > 2.0 * scene.spacing, "{lo} {hi}");
        assert!(hi.z - lo.z > 2.0 * scene.spacing, "{lo} {hi}");
        scene.set_instances(2).unwrap();
        assert_eq!(scene.instances(), 2);
        assert_eq!(scene.world.query::<&AnimationPlayer>().iter().count(), 2);
        scene.set_instances(0).unwrap();
        assert_eq!(scene.instances(), 1, "at least one");
    }

    #[test]
    fn pausing_holds_the_pose_and_stepping_moves_it() {
        let mut scene = demo(1);
        scene.update(0.1).unwrap();
        let moving = pose(&scene);
        scene.update(0.1).unwrap();
        assert_ne!(pose(&scene), moving, "it animates");
        scene.set_paused(true);
        scene.update(0.1).unwrap();
        let held = pose(&scene);
        scene.update(0.5).unwrap();
        assert_eq!(pose(&scene), held, "paused");
        let before = scene.time().unwrap();
        scene.step(1);
        assert!(scene.is_paused());
        assert!((scene.time().unwrap() - before - STEP).abs() < 1e-5);
        scene.step(-1);
        assert!((scene.time().unwrap() - before).abs() < 1e-5);
        scene.update(0.0).unwrap();
        assert_eq!(pose(&scene), held, "a step back returns to the held pose");
    }

    #[test]
    fn controls_reach_every_player() {
        let mut scene = demo(4);
        let clips = scene.asset.animations.len();
        assert!(clips >= 2, "the demo has several clips");
        scene.set_speed(-0.5);
        scene.set_loop_mode(LoopMode::PingPong);
        scene.crossfade = 0.25;
        scene.play(1).unwrap();
        assert_eq!(scene.clip, Some(1));
        for entity in scene.players() {
            let player = scene.world.get::<&AnimationPlayer>(entity).unwrap();
            assert!(player.is_crossfading());
            let new = player.playing().iter().find(|c| c.clip() == 1).unwrap();
            assert_eq!(new.speed(), -0.5);
            assert_eq!(new.loop_mode(), LoopMode::PingPong);
        }
        scene.update(0.3).unwrap();
        assert_eq!(scene.playing().len(), 1, "the crossfade is over");
        scene.set_weight(1, 0.5);
        assert_eq!(scene.playing()[0].3, 0.5);
        scene.set_speed(1.0);
        scene.seek(0.2);
        assert!((scene.time().unwrap() - 0.2).abs() < 1e-5);
        assert!(scene.play(clips).unwrap_err().contains("no animations"));
    }

    #[test]
    fn the_tree_names_nodes_and_marks_joints() {
        let scene = demo(1);
        assert!(!scene.roots.is_empty());
        let joints = scene.tree.iter().filter(|n| n.joint).count();
        assert_eq!(joints, scene.asset.skins[0].joints.len());
        assert!(scene
            .tree
            .iter()
            .any(|n| n.carries.iter().any(|c| c.starts_with("mesh"))));
        // Every node is reached once from the roots.
        let mut seen = vec![0; scene.tree.len()];
        let mut stack = scene.roots.clone();
        while let Some(n) = stack.pop() {
            seen[n] += 1;
            stack.extend(&scene.tree[n].children);
        }
        assert!(seen.iter().all(|&s| s == 1), "{seen:?}");
    }
}
