//! The window: winit's event loop, the wgpu surface, egui, input, and one frame of
//! update → draw → panel → present per redraw.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sinew::skinning::gpu::wgpu;
use sinew::skinning::gpu::wgpu_backend::WgpuSkinner;
use sinew::skinning::gpu::GpuSkinningSystem;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, KeyCode, NamedKey, PhysicalKey};
use winit::window::{Window, WindowId};

use crate::camera::OrbitCamera;
use crate::draw::{Overlays, SceneRenderer};
use crate::panel::{self, Action, PanelState};
use crate::scene::{load, Scene, Skinning};
use crate::stats::{FrameTimes, Stats};
use crate::{Options, Summary};

/// The longest step a frame advances the animation by: after a stall (a file loading, the
/// window dragged) playback resumes instead of jumping.
const MAX_DT: f32 = 0.1;

/// The statistics leave out the frames of the first seconds: shader compilation and the
/// first uploads would weigh on the means of a short run.
const WARM_UP: Duration = Duration::from_secs(2);

/// Runs the viewer until the window closes (or `--exit-after` passes).
pub fn run(options: Options) -> Result<Summary, String> {
    let event_loop = EventLoop::new().map_err(|e| format!("cannot open a window: {e}"))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App::new(options)?;
    event_loop
        .run_app(&mut app)
        .map_err(|e| format!("window: {e}"))?;
    app.finish()
}

/// The device side: surface, device, queue, and the two renderers drawing into it.
struct Graphics {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    /// The first error wgpu reported outside a call's result (its default handler panics).
    error: Arc<Mutex<Option<String>>>,
    scene_renderer: SceneRenderer,
    egui: egui_wgpu::Renderer,
    egui_state: egui_winit::State,
}

struct App {
    options: Options,
    graphics: Option<Graphics>,
    egui: egui::Context,
    scene: Scene,
    panel: PanelState,
    camera: OrbitCamera,
    stats: Stats,
    /// Actions of the last frame's panel and of input since, applied at the next frame's start.
    pending: Vec<Action>,
    /// Where the cursor is, and whether the left button drags the camera.
    cursor: Option<(f64, f64)>,
    dragging: bool,
    started: Instant,
    /// Whether the warm-up (the first frames: pipelines compiled, buffers made) has been
    /// left out of the statistics.
    warmed_up: bool,
    /// Frame the camera on the scene after this frame's update (the first frame, a new
    /// file, a new crowd): only then are its nodes placed and its bounds skinned.
    reframe: bool,
    last_frame: Option<Instant>,
    /// Why the loop stopped early, if it did.
    failure: Option<String>,
}

impl App {
    fn new(options: Options) -> Result<Self, String> {
        let (label, asset) = load(options.file.as_deref())?;
        let scene = Scene::new(label, asset, options.instances)?;
        let panel = PanelState {
            skeleton: false,
            bounds: false,
            camera: None,
            instances: scene.instances(),
            error: None,
            adapter: String::new(),
            visible: true,
        };
        let mut pending = Vec::new();
        if options.skinning == Skinning::Gpu {
            pending.push(Action::Skinning(Skinning::Gpu));
        }
        Ok(Self {
            options,
            graphics: None,
            egui: egui::Context::default(),
            scene,
            panel,
            camera: OrbitCamera::default(),
            stats: Stats::default(),
            pending,
            cursor: None,
            dragging: false,
            started: Instant::now(),
            warmed_up: false,
            reframe: true,
            last_frame: None,
            failure: None,
        })
    }

    fn finish(self) -> Result<Summary, String> {
        if let Some(failure) = self.failure {
            return Err(failure);
        }
        let size = self
            .graphics
            .as_ref()
            .map_or(self.options.size, |g| (g.config.width, g.config.height));
        Ok(Summary {
            means: self.stats.total(),
            adapter: self.panel.adapter,
            size,
            instances: self.scene.instances(),
            skinning: self.scene.skinning,
            label: self.scene.label,
        })
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, message: String) {
        self.failure.get_or_insert(message);
        event_loop.exit();
    }

    /// Creates the window, the device and the renderers.
    fn start(&mut self, event_loop: &ActiveEventLoop) -> Result<(), String> {
        let (width, height) = self.options.size;
        let attributes = Window::default_attributes()
            .with_title(format!("sinew view — {}", self.scene.label))
            .with_inner_size(winit::dpi::PhysicalSize::new(width, height));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| format!("cannot open a window: {e}"))?,
        );
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| format!("cannot draw into the window: {e}"))?;
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            compatible_surface: Some(&surface),
            ..Default::default()
        }))
        .map_err(|e| {
            format!("no GPU adapter ({e}); install a Vulkan driver (e.g. Mesa's lavapipe: mesa-vulkan-drivers)")
        })?;
        self.panel.adapter = adapter.get_info().name;
        let limits = wgpu::Limits::default().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sinew view"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| format!("GPU device: {e}"))?;
        let error = Arc::new(Mutex::new(None));
        let slot = error.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = slot.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));

        // egui expects a target without sRGB encoding (its colours are already encoded); the
        // scene is shaded in linear light and written through an sRGB view of the same
        // texture.
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or("the window's surface offers no format")?;
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: Default::default(),
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: wgpu::CompositeAlphaMode::Auto,
            view_formats: vec![format.add_srgb_suffix()],
        };
        surface.configure(&device, &config);
        let srgb = format.add_srgb_suffix();
        // Multisampled where it is cheap: not on a CPU adapter such as lavapipe, where 4×
        // MSAA costs tens of milliseconds a 1280×720 frame.
        let samples = sinew_render::Renderer::sample_count_for(&adapter, srgb);
        let (scene_renderer, warnings) =
            SceneRenderer::new(&device, &queue, &self.scene, srgb, samples);
        self.warn(warnings);
        let egui_renderer = egui_wgpu::Renderer::new(&device, format, Default::default());
        let egui_state = egui_winit::State::new(
            self.egui.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(limits.max_texture_dimension_2d as usize),
        );
        self.graphics = Some(Graphics {
            window,
            surface,
            device,
            queue,
            config,
            error,
            scene_renderer,
            egui: egui_renderer,
            egui_state,
        });
        Ok(())
    }

    /// Points the orbit camera at the whole crowd.
    fn frame_camera(&mut self) {
        let aspect = self.viewport_aspect();
        let (lo, hi) = self.scene.bounds();
        self.camera.frame(lo, hi, aspect);
        self.panel.camera = None;
    }

    /// Width / height of the part of the window the scene is drawn in (left of the panel).
    fn viewport_aspect(&self) -> f32 {
        let (w, h) = self.viewport_size();
        w as f32 / h.max(1) as f32
    }

    /// The scene's part of the window, in pixels: all of it but the panel.
    fn viewport_size(&self) -> (u32, u32) {
        let Some(g) = &self.graphics else {
            return self.options.size;
        };
        let panel = if self.panel.visible {
            (panel::WIDTH * g.window.scale_factor() as f32) as u32
        } else {
            0
        };
        (g.config.width.saturating_sub(panel).max(1), g.config.height)
    }

    /// Loads `path` in place of the current asset (a drop on the window); on failure the
    /// current scene stays and the error is shown in the panel.
    fn open(&mut self, path: &Path) {
        let gltf = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"));
        let loaded = if gltf {
            load(Some(path))
                .and_then(|(label, asset)| Scene::new(label, asset, self.scene.instances()))
        } else {
            Err(format!("{}: not a .gltf or .glb file", path.display()))
        };
        let mut scene = match loaded {
            Ok(scene) => scene,
            Err(e) => {
                eprintln!("sinew view: {e}");
                self.panel.error = Some(e);
                return;
            }
        };
        if self.scene.skinning == Skinning::Gpu {
            if let Err(e) = self.enable_gpu(&mut scene) {
                self.panel.error = Some(e);
            }
        }
        self.panel.error = None;
        if let Some(g) = &mut self.graphics {
            let warnings = g.scene_renderer.set_scene(&scene);
            g.window.set_title(&format!("sinew view — {}", scene.label));
            self.warn(warnings);
        }
        self.scene = scene;
        self.stats.clear();
        self.reframe = true;
    }

    /// Prints the asset's warnings and shows the first in the panel.
    fn warn(&mut self, warnings: Vec<String>) {
        for w in &warnings {
            eprintln!("sinew view: warning: {w}");
        }
        if let Some(first) = warnings.into_iter().next() {
            self.panel.error.get_or_insert(format!("warning: {first}"));
        }
    }

    /// Switches `scene` to GPU skinning on the window's device.
    fn enable_gpu(&self, scene: &mut Scene) -> Result<(), String> {
        let g = self
            .graphics
            .as_ref()
            .ok_or("GPU skinning: no device yet")?;
        scene.set_gpu(|| gpu_system(g))
    }

    fn apply(&mut self, action: Action) {
        let scene = &mut self.scene;
        let result = match action {
            Action::Play(clip) => scene.play(clip),
            Action::Crossfade(seconds) => {
                scene.crossfade = seconds;
                Ok(())
            }
            Action::Pause(paused) => {
                scene.set_paused(paused);
                Ok(())
            }
            Action::Step(frames) => {
                scene.step(frames);
                Ok(())
            }
            Action::Seek(time) => {
                scene.seek(time);
                Ok(())
            }
            Action::Speed(speed) => {
                scene.set_speed(speed);
                Ok(())
            }
            Action::LoopMode(mode) => {
                scene.set_loop_mode(mode);
                Ok(())
            }
            Action::Weight(clip, weight) => {
                scene.set_weight(clip, weight);
                Ok(())
            }
            Action::Skinning(Skinning::Cpu) => {
                scene.skinning = Skinning::Cpu;
                self.stats.clear();
                Ok(())
            }
            Action::Skinning(Skinning::Gpu) => {
                self.stats.clear();
                match &self.graphics {
                    Some(g) => self.scene.set_gpu(|| gpu_system(g)),
                    None => Err("GPU skinning: no device yet".to_owned()),
                }
            }
            Action::Instances(count) => {
                self.reframe = true;
                let result = scene.set_instances(count);
                self.panel.instances = self.scene.instances();
                self.stats.clear();
                result
            }
            Action::Frame => {
                self.frame_camera();
                Ok(())
            }
            Action::Camera(camera) => {
                self.panel.camera = camera;
                Ok(())
            }
            Action::Open(path) => {
                self.open(&path);
                Ok(())
            }
        };
        if let Err(e) = result {
            self.panel.error = Some(e);
        }
    }

    /// The keyboard: space pauses, the arrows step a frame, 1 to 9 pick clips, F frames the
    /// model, G switches CPU / GPU skinning, S and B toggle the skeleton lines and bounds, H
    /// hides the panel, Escape and Q quit.
    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key, code: PhysicalKey) {
        let digit = match code {
            PhysicalKey::Code(c) => [
                KeyCode::Digit1,
                KeyCode::Digit2,
                KeyCode::Digit3,
                KeyCode::Digit4,
                KeyCode::Digit5,
                KeyCode::Digit6,
                KeyCode::Digit7,
                KeyCode::Digit8,
                KeyCode::Digit9,
            ]
            .iter()
            .position(|&d| d == c),
            PhysicalKey::Unidentified(_) => None,
        };
        if let Some(clip) = digit {
            if clip < self.scene.asset.animations.len() {
                self.pending.push(Action::Play(clip));
            }
            return;
        }
        match key {
            Key::Named(NamedKey::Space) => {
                self.pending.push(Action::Pause(!self.scene.is_paused()));
            }
            Key::Named(NamedKey::ArrowRight) => self.pending.push(Action::Step(1)),
            Key::Named(NamedKey::ArrowLeft) => self.pending.push(Action::Step(-1)),
            Key::Named(NamedKey::Escape) => event_loop.exit(),
            Key::Character(c) => match c.as_str() {
                "f" | "F" => self.pending.push(Action::Frame),
                "h" | "H" => self.panel.visible = !self.panel.visible,
                "g" | "G" => self
                    .pending
                    .push(Action::Skinning(match self.scene.skinning {
                        Skinning::Cpu => Skinning::Gpu,
                        Skinning::Gpu => Skinning::Cpu,
                    })),
                "s" | "S" => self.panel.skeleton = !self.panel.skeleton,
                "b" | "B" => self.panel.bounds = !self.panel.bounds,
                "q" | "Q" => event_loop.exit(),
                _ => {}
            },
            _ => {}
        }
    }

    /// One frame: pending actions, the library's stages, the scene drawn, the panel over
    /// it, presented.
    fn redraw(&mut self) -> Result<(), String> {
        let now = Instant::now();
        let dt = self
            .last_frame
            .map_or(0.0, |last| (now - last).as_secs_f32().min(MAX_DT));
        let frame = self.last_frame.map_or(Duration::ZERO, |last| now - last);
        self.last_frame = Some(now);
        if !self.warmed_up && self.started.elapsed() >= WARM_UP {
            self.stats.clear();
            self.warmed_up = true;
        }
        for action in std::mem::take(&mut self.pending) {
            self.apply(action);
        }
        let (stages, problem) = match self.scene.update(dt) {
            Ok(done) => done,
            Err(e) => {
                // A GPU device error: back to the CPU, saying why.
                self.scene.skinning = Skinning::Cpu;
                self.panel.error = Some(e);
                return Ok(());
            }
        };
        if let Some(problem) = problem {
            self.panel.error.get_or_insert(problem);
        }
        if std::mem::take(&mut self.reframe) {
            self.frame_camera();
        }
        let draw_start = Instant::now();
        let viewport = self.viewport_size();
        let view = self.view(viewport);
        let overlays = Overlays {
            skeleton: self.panel.skeleton,
            bounds: self.panel.bounds,
        };
        let Some(g) = &mut self.graphics else {
            return Ok(());
        };
        let texture = match g.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(());
            }
            _ => {
                g.surface.configure(&g.device, &g.config);
                return Ok(());
            }
        };
        let srgb = texture.texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(g.config.format.add_srgb_suffix()),
            ..Default::default()
        });
        let plain = texture.texture.create_view(&Default::default());
        let mut encoder = g.device.create_command_encoder(&Default::default());
        g.scene_renderer.draw(
            &mut encoder,
            &srgb,
            (g.config.width, g.config.height),
            viewport,
            &self.scene,
            view,
            overlays,
        )?;

        let scene_drawn = Instant::now();

        // The panel, over the scene.
        let means = self.stats.recent();
        let (actions, extra) = record_panel(
            g,
            &self.egui,
            &mut encoder,
            &plain,
            (&self.scene, &mut self.panel, &means),
        );
        self.pending.extend(actions);
        let panel_drawn = Instant::now();
        g.queue.submit(extra.into_iter().chain([encoder.finish()]));
        g.window.pre_present_notify();
        g.queue.present(texture);
        if let Some(e) = g.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(format!("wgpu: {e}"));
        }
        self.stats.push(FrameTimes::new(
            stages,
            [
                scene_drawn - draw_start,
                panel_drawn - scene_drawn,
                panel_drawn.elapsed(),
            ],
            frame,
        ));
        Ok(())
    }

    /// The camera of this frame: the orbit camera, or the chosen glTF camera.
    fn view(&self, (width, height): (u32, u32)) -> sinew_render::View {
        let aspect = width as f32 / height.max(1) as f32;
        let chosen = self.panel.camera.and_then(|c| self.scene.camera(c));
        crate::draw::view(&self.camera, chosen, self.scene.bounds(), aspect)
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.graphics.is_some() {
            return;
        }
        if let Err(e) = self.start(event_loop) {
            self.fail(event_loop, e);
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(g) = &mut self.graphics else {
            return;
        };
        let consumed = g.egui_state.on_window_event(&g.window, &event).consumed;
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                g.config.width = size.width.max(1);
                g.config.height = size.height.max(1);
                g.surface.configure(&g.device, &g.config);
            }
            WindowEvent::DroppedFile(path) => self.pending.push(Action::Open(path)),
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.fail(event_loop, e);
                }
            }
            WindowEvent::KeyboardInput { event, .. }
                if !consumed && event.state == ElementState::Pressed =>
            {
                self.key(event_loop, &event.logical_key, event.physical_key);
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed
                    && !consumed
                    && !self.egui.is_pointer_over_egui();
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (self.dragging, self.cursor) {
                    self.camera
                        .drag((position.x - x) as f32, (position.y - y) as f32);
                    self.panel.camera = None;
                }
                self.cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. }
                if !consumed && !self.egui.is_pointer_over_egui() =>
            {
                let notches = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.camera.zoom(notches);
                self.panel.camera = None;
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(seconds) = self.options.exit_after {
            if self.started.elapsed().as_secs_f64() >= seconds {
                event_loop.exit();
                return;
            }
        }
        if let Some(g) = &self.graphics {
            g.window.request_redraw();
        }
    }
}

/// Lays out the panel for `scene`, and records its textures' updates, its buffers and its
/// render pass (over what the target holds) into `encoder`; returns the actions it asked for
/// and egui's own command buffers, to submit before `encoder`.
fn record_panel(
    g: &mut Graphics,
    egui: &egui::Context,
    encoder: &mut wgpu::CommandEncoder,
    target: &wgpu::TextureView,
    (scene, state, means): (&Scene, &mut PanelState, &crate::stats::Means),
) -> (Vec<Action>, Vec<wgpu::CommandBuffer>) {
    let input = g.egui_state.take_egui_input(&g.window);
    let mut actions = Vec::new();
    let output = egui.run_ui(input, |ui| {
        actions = panel::show(ui, scene, state, means);
    });
    g.egui_state
        .handle_platform_output(&g.window, output.platform_output);
    let jobs = egui.tessellate(output.shapes, output.pixels_per_point);
    let mut textures = output.textures_delta;
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: [g.config.width, g.config.height],
        pixels_per_point: output.pixels_per_point,
    };
    for (id, deltas) in textures.set.drain() {
        for delta in &deltas {
            g.egui.update_texture(&g.device, &g.queue, id, delta);
        }
    }
    let extra = g
        .egui
        .update_buffers(&g.device, &g.queue, encoder, &jobs, &screen);
    {
        let mut pass = encoder
            .begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("panel"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            })
            .forget_lifetime();
        g.egui.render(&mut pass, &jobs, &screen);
    }
    for id in textures.free.drain() {
        g.egui.free_texture(&id);
    }
    (actions, extra)
}

/// The GPU skinning system on the window's device and queue, so that its output buffers can
/// be drawn in place.
fn gpu_system(g: &Graphics) -> Result<GpuSkinningSystem<WgpuSkinner>, String> {
    WgpuSkinner::new(&g.device, &g.queue)
        .map(GpuSkinningSystem::new)
        .map_err(|e| format!("GPU skinning: {e}"))
}
