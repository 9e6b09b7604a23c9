//! The egui side panel: it shows the scene's state and turns clicks into [`Action`]s, which
//! the application applies before the next frame (so that the panel never changes the world
//! while a frame uses it).

use sinew::animation::LoopMode;

use crate::scene::{Scene, Skinning, MAX_INSTANCES};
use crate::stats::Means;

/// A change asked for by the panel or the keyboard.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Crossfade to this clip.
    Play(usize),
    /// Seconds the next clip change crossfades over.
    Crossfade(f32),
    /// Pause (true) or resume.
    Pause(bool),
    /// Step the play heads by this many frames and pause.
    Step(i32),
    /// Move the play heads here (seconds).
    Seek(f32),
    /// Playback speed.
    Speed(f32),
    /// Loop mode of every clip.
    LoopMode(LoopMode),
    /// Blend weight of a playing clip.
    Weight(usize, f32),
    /// Who skins.
    Skinning(Skinning),
    /// Respawn the crowd with this many instances.
    Instances(usize),
    /// Frame the model with the orbit camera.
    Frame,
    /// Look through this glTF camera (an index into `Scene::cameras`), or orbit (`None`).
    Camera(Option<usize>),
    /// Load this file (a drop on the window).
    Open(std::path::PathBuf),
}

/// What the panel shows that is not the scene's: toggles, the camera, messages.
#[derive(Debug)]
pub struct PanelState {
    /// Draw lines from each joint to its parent.
    pub skeleton: bool,
    /// Draw the skinned bounds boxes.
    pub bounds: bool,
    /// The glTF camera looked through (`None`: the orbit camera).
    pub camera: Option<usize>,
    /// The instance count being edited (applied when the edit ends).
    pub instances: usize,
    /// The last error (a file that failed to load, a GPU back end that failed), shown in
    /// red until the next successful load.
    pub error: Option<String>,
    /// The adapter's name.
    pub adapter: String,
    /// Whether the panel is shown (H toggles it).
    pub visible: bool,
}

/// Width of the panel in points.
pub const WIDTH: f32 = 270.0;

/// Draws the panel into `ui` and returns what was asked for.
pub fn show(
    ui: &mut egui::Ui,
    scene: &Scene,
    state: &mut PanelState,
    times: &Means,
) -> Vec<Action> {
    let mut actions = Vec::new();
    if !state.visible {
        return actions;
    }
    egui::Panel::right("sinew view panel")
        .resizable(false)
        .exact_size(WIDTH)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                header(ui, scene, state);
                clips(ui, scene, &mut actions);
                playback(ui, scene, &mut actions);
                rendering(ui, scene, state, &mut actions);
                frame_times(ui, times, scene.instances());
                tree(ui, scene);
            });
        });
    actions
}

fn header(ui: &mut egui::Ui, scene: &Scene, state: &PanelState) {
    ui.heading("sinew view");
    ui.label(&scene.label);
    if !state.adapter.is_empty() {
        ui.small(format!("drawn on {}", state.adapter));
    }
    ui.small("Drop a .gltf or .glb file on the window to open it.");
    if let Some(error) = &state.error {
        ui.colored_label(egui::Color32::from_rgb(255, 110, 100), error);
    }
    ui.separator();
}

fn clips(ui: &mut egui::Ui, scene: &Scene, actions: &mut Vec<Action>) {
    ui.strong("Clips");
    if scene.asset.animations.is_empty() {
        ui.label("(no animations: the rest pose)");
    }
    for clip in 0..scene.asset.animations.len() {
        let key = if clip < 9 {
            format!("{} ", clip + 1)
        } else {
            "  ".to_owned()
        };
        let duration = scene.asset.animations[clip].duration;
        let text = format!("{key}{} ({duration:.2} s)", scene.clip_name(clip));
        if ui
            .selectable_label(scene.clip == Some(clip), text)
            .clicked()
        {
            actions.push(Action::Play(clip));
        }
    }
    let mut fade = scene.crossfade;
    ui.add(egui::Slider::new(&mut fade, 0.0..=2.0).text("crossfade s"));
    if fade != scene.crossfade {
        actions.push(Action::Crossfade(fade));
    }
    ui.separator();
}

fn playback(ui: &mut egui::Ui, scene: &Scene, actions: &mut Vec<Action>) {
    ui.horizontal(|ui| {
        let label = if scene.is_paused() { "Play" } else { "Pause" };
        if ui.button(label).clicked() {
            actions.push(Action::Pause(!scene.is_paused()));
        }
        if ui.button("<").on_hover_text("a frame back").clicked() {
            actions.push(Action::Step(-1));
        }
        if ui.button(">").on_hover_text("a frame on").clicked() {
            actions.push(Action::Step(1));
        }
    });
    let mut speed = scene.speed;
    ui.add(egui::Slider::new(&mut speed, -2.0..=2.0).text("speed"));
    if speed != scene.speed {
        actions.push(Action::Speed(speed));
    }
    let mut mode = scene.loop_mode;
    egui::ComboBox::from_label("loop")
        .selected_text(format!("{mode:?}"))
        .show_ui(ui, |ui| {
            for m in [LoopMode::Once, LoopMode::Repeat, LoopMode::PingPong] {
                ui.selectable_value(&mut mode, m, format!("{m:?}"));
            }
        });
    if mode != scene.loop_mode {
        actions.push(Action::LoopMode(mode));
    }
    if let Some(now) = scene.time() {
        let mut time = now;
        let duration = scene.clip_duration().max(1e-3);
        let response = ui.add(egui::Slider::new(&mut time, 0.0..=duration).text("time s"));
        if response.changed() && time != now {
            actions.push(Action::Seek(time));
        }
    }
    let playing = scene.playing();
    if !playing.is_empty() {
        ui.label("Blend weights (weight × fade):");
    }
    for (clip, _, _, weight, effective) in playing {
        let mut w = weight;
        let text = format!("{} ({effective:.2})", scene.clip_name(clip));
        ui.add(egui::Slider::new(&mut w, 0.0..=1.0).text(text));
        if w != weight {
            actions.push(Action::Weight(clip, w));
        }
    }
    ui.separator();
}

fn rendering(ui: &mut egui::Ui, scene: &Scene, state: &mut PanelState, actions: &mut Vec<Action>) {
    ui.horizontal(|ui| {
        ui.label("Skinning:");
        let mut skinning = scene.skinning;
        ui.radio_value(&mut skinning, Skinning::Cpu, "CPU");
        ui.radio_value(&mut skinning, Skinning::Gpu, "GPU");
        if skinning != scene.skinning {
            actions.push(Action::Skinning(skinning));
        }
    });
    ui.horizontal(|ui| {
        ui.label("Instances:");
        let response = ui.add(egui::DragValue::new(&mut state.instances).range(1..=MAX_INSTANCES));
        // A respawn per dragged pixel would be slow for big crowds: apply when it ends.
        if state.instances != scene.instances() && !response.dragged() && !response.has_focus() {
            actions.push(Action::Instances(state.instances));
        }
        for n in [1, 100] {
            if ui.small_button(n.to_string()).clicked() {
                state.instances = n;
                actions.push(Action::Instances(n));
            }
        }
    });
    ui.checkbox(&mut state.skeleton, "skeleton lines");
    ui.checkbox(&mut state.bounds, "skinned bounds");
    ui.horizontal(|ui| {
        let mut camera = state.camera;
        let name = |c: Option<usize>| match c {
            None => "orbit".to_owned(),
            Some(i) => scene.cameras.get(i).map_or("?".into(), |c| c.label.clone()),
        };
        egui::ComboBox::from_label("camera")
            .selected_text(name(camera))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut camera, None, name(None));
                for i in 0..scene.cameras.len() {
                    ui.selectable_value(&mut camera, Some(i), name(Some(i)));
                }
            });
        if camera != state.camera {
            actions.push(Action::Camera(camera));
        }
        if ui.button("Frame").on_hover_text("F").clicked() {
            actions.push(Action::Frame);
        }
    });
    ui.separator();
}

fn frame_times(ui: &mut egui::Ui, times: &Means, instances: usize) {
    ui.strong(format!("Frame times ({instances} instances)"));
    egui::Grid::new("frame times")
        .num_columns(2)
        .show(ui, |ui| {
            let names = ["animate", "propagate", "skin"];
            for (name, ms) in names.iter().zip(times.stages) {
                ui.label(*name);
                ui.label(format!("{ms:.2} ms"));
                ui.end_row();
            }
            let parts = ["draw: scene", "draw: panel", "submit, present"];
            for (name, ms) in parts.iter().zip(times.draw) {
                ui.label(*name);
                ui.label(format!("{ms:.2} ms"));
                ui.end_row();
            }
            ui.label("frame");
            ui.label(format!("{:.2} ms, {:.1} FPS", times.frame, times.fps));
            ui.end_row();
        });
    ui.separator();
}

fn tree(ui: &mut egui::Ui, scene: &Scene) {
    egui::CollapsingHeader::new("Scene tree")
        .default_open(false)
        .show(ui, |ui| {
            for &root in &scene.roots {
                node(ui, scene, root, 0);
            }
        });
}

/// Nested deeper than this, the tree shows a note instead (a hostile file's chain of
/// thousands of nodes would overflow the stack).
const MAX_DEPTH: usize = 64;

fn node(ui: &mut egui::Ui, scene: &Scene, index: usize, depth: usize) {
    let Some(n) = scene.tree.get(index) else {
        return;
    };
    if depth > MAX_DEPTH {
        ui.label("… (nested deeper)");
        return;
    }
    let mut text = n.label.clone();
    if n.joint {
        text.push_str(" (joint)");
    }
    for c in &n.carries {
        text.push_str(&format!(" [{c}]"));
    }
    if n.children.is_empty() {
        ui.label(text);
    } else {
        egui::CollapsingHeader::new(text)
            .id_salt(("node", index))
            .show(ui, |ui| {
                for &child in &n.children {
                    node(ui, scene, child, depth + 1);
                }
            });
    }
}
