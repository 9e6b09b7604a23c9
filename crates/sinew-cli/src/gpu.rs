//! `--backend wgpu|vulkan` for `sinew bench`, `sinew sample` and `sinew render`: the library's
//! [`GpuSkinningSystem`] on a standalone device of the chosen back end, timed and read back.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use sinew_scene::hecs::{Entity, World};
use sinew_skinning::gpu::{GpuSkinningBackend, GpuSkinningSystem};

/// Where one GPU skinning frame's time went.
#[derive(Clone, Copy, Debug, Default)]
pub struct SkinTimes {
    /// Batches brought up to date, every instance's joint matrices and morph weights.
    pub poses: Duration,
    /// Written to the back end's buffers.
    pub upload: Duration,
    /// From the submission until the GPU finished.
    pub gpu: Duration,
}

/// One primitive's vertices read back from the GPU: positions and normals, in the mesh
/// node's space.
pub type Deformed = (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>);

/// The GPU skinning system on the back end named on the command line.
pub enum GpuCrowd {
    /// `--backend wgpu`.
    #[cfg(feature = "wgpu")]
    Wgpu(Box<GpuSkinningSystem<sinew_skinning::gpu::wgpu_backend::WgpuSkinner>>),
    /// `--backend vulkan`.
    #[cfg(feature = "vulkan")]
    Vulkan(Box<GpuSkinningSystem<sinew_skinning::gpu::vulkan::VulkanSkinner>>),
}

fn gpu_error(e: impl std::fmt::Display) -> String {
    format!("GPU skinning: {e}")
}

/// Runs `$body` with `$system` bound to the crowd's system, whatever its back end.
macro_rules! with_system {
    ($crowd:expr, $system:ident => $body:expr) => {
        match $crowd {
            #[cfg(feature = "wgpu")]
            GpuCrowd::Wgpu($system) => $body,
            #[cfg(feature = "vulkan")]
            GpuCrowd::Vulkan($system) => $body,
        }
    };
}

impl GpuCrowd {
    /// Starts the back end `name` (`wgpu` or `vulkan`) on its own device. The world's meshes
    /// are uploaded on the first [`skin`](Self::skin).
    pub fn new(name: &str, _world: &mut World) -> Result<Self, String> {
        match name {
            #[cfg(feature = "wgpu")]
            "wgpu" => {
                let skinner = sinew_skinning::gpu::wgpu_backend::WgpuSkinner::standalone()
                    .map_err(gpu_error)?;
                Ok(Self::Wgpu(Box::new(GpuSkinningSystem::new(skinner))))
            }
            #[cfg(feature = "vulkan")]
            "vulkan" => {
                let skinner =
                    sinew_skinning::gpu::vulkan::VulkanSkinner::standalone().map_err(gpu_error)?;
                Ok(Self::Vulkan(Box::new(GpuSkinningSystem::new(skinner))))
            }
            other => Err(format!(
                "--backend {other}: this sinew was built without that back end \
                 (rebuild with `--features {other}`)"
            )),
        }
    }

    /// `wgpu (device name)`.
    pub fn describe(&self) -> String {
        with_system!(self, s => s.backend().describe())
    }

    /// Skins every mesh node of `world` (one submission) and waits for the GPU; returns how
    /// long each part took.
    pub fn skin(&mut self, world: &mut World) -> Result<SkinTimes, String> {
        with_system!(self, s => skin(s, world))
    }

    /// The vertices of the last [`skin`](Self::skin), per mesh node entity and primitive index
    /// (for tools and tests: this copies every output buffer back to the CPU).
    pub fn read_back(&mut self) -> Result<HashMap<(Entity, usize), Deformed>, String> {
        with_system!(self, s => read_back(s))
    }
}

fn skin<B: GpuSkinningBackend>(
    system: &mut GpuSkinningSystem<B>,
    world: &mut World,
) -> Result<SkinTimes, String> {
    let report = system.prepare(world).map_err(gpu_error)?;
    if let Some((entity, error)) = report.errors.first() {
        return Err(format!("skinning {entity:?}: {error}"));
    }
    let submitted = Instant::now();
    system.submit().map_err(gpu_error)?;
    system.backend_mut().wait().map_err(gpu_error)?;
    let times = system.times();
    Ok(SkinTimes {
        poses: times.poses,
        upload: times.upload,
        gpu: submitted.elapsed(),
    })
}

fn read_back<B: GpuSkinningBackend>(
    system: &mut GpuSkinningSystem<B>,
) -> Result<HashMap<(Entity, usize), Deformed>, String> {
    Ok(system
        .read_back_all()
        .map_err(gpu_error)?
        .into_iter()
        .map(|(node, primitive, read)| ((node, primitive), (read.positions, read.normals)))
        .collect())
}
