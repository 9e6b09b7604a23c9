//! The orbit camera: a point it looks at, a distance, and two angles, driven by the mouse.
//!
//! glTF's frame is right-handed with +Y up and the asset's front facing +Z (glTF 2.0 §3.4), so
//! the camera orbits about +Y and starts in front of the model, a little to its right and
//! above, as `sinew render`'s automatic camera does.

use sinew::glam::{Mat4, Vec3};

/// Radians a pixel of mouse drag turns the camera.
const RADIANS_PER_PIXEL: f32 = 0.008;
/// How far one notch of the wheel moves the camera towards its target (a factor).
const ZOOM_PER_NOTCH: f32 = 0.88;
/// The camera stays this far below straight up or down, so its up vector stays defined.
const MAX_PITCH: f32 = 1.55;

/// An orbit camera: `target` seen from `distance` away, turned `yaw` about +Y (0 looks at
/// the model's front, from +Z) and `pitch` above the horizon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at, in world space.
    pub target: Vec3,
    /// From the camera to the target.
    pub distance: f32,
    /// About +Y, radians; positive turns the camera to the model's left (its right as seen).
    pub yaw: f32,
    /// Above the horizon, radians.
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub yfov: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: Vec3::ZERO,
            distance: 3.0,
            yaw: 25f32.to_radians(),
            pitch: 15f32.to_radians(),
            yfov: 40f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// The unit vector from the target to the camera.
    pub fn direction(&self) -> Vec3 {
        Vec3::new(
            self.yaw.sin() * self.pitch.cos(),
            self.pitch.sin(),
            self.yaw.cos() * self.pitch.cos(),
        )
    }

    /// Where the camera is.
    pub fn eye(&self) -> Vec3 {
        self.target + self.direction() * self.distance
    }

    /// The camera's world matrix: it looks down its −Z at the target with +Y up (the glTF
    /// camera convention, §3.10.1); its inverse is the view matrix.
    pub fn world_matrix(&self) -> Mat4 {
        let back = self.direction();
        // |pitch| < π/2, so `back` is never parallel to +Y.
        let right = Vec3::Y.cross(back).normalize_or(Vec3::X);
        let up = back.cross(right);
        Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            back.extend(0.0),
            self.eye().extend(1.0),
        )
    }

    /// Turns the camera by a mouse drag of `dx`, `dy` pixels (right and down positive): the
    /// model follows the mouse.
    pub fn drag(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * RADIANS_PER_PIXEL;
        self.pitch = (self.pitch + dy * RADIANS_PER_PIXEL).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Moves the camera towards its target by `notches` of the wheel (positive: closer).
    pub fn zoom(&mut self, notches: f32) {
        let factor = ZOOM_PER_NOTCH.powf(notches.clamp(-20.0, 20.0));
        self.distance = (self.distance * factor).clamp(1e-4, 1e7);
    }

    /// Looks at the box `lo..hi` from the current angles, from the nearest distance at which
    /// its bounding sphere fits both fields of view (`aspect` is width / height), plus a
    /// margin. An empty or non-finite box frames the unit cube.
    pub fn frame(&mut self, lo: Vec3, hi: Vec3, aspect: f32) {
        let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo.cmple(hi).all() {
            (lo, hi)
        } else {
            (Vec3::splat(-1.0), Vec3::splat(1.0))
        };
        self.target = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-4);
        // A sphere of radius r fits a field of view φ from r / sin(φ / 2) away.
        let half_y = 0.5 * self.yfov;
        let half_x = (half_y.tan() * aspect.max(1e-3)).atan();
        self.distance = radius / half_y.min(half_x).sin() * 1.05;
    }

    /// The near and far planes for a model of `radius` about the target: everything within
    /// it is between them, and the near plane is as far out as that allows (depth precision).
    pub fn clip_planes(&self, radius: f32) -> (f32, f32) {
        let near = (self.distance - radius * 1.5).max(self.distance * 1e-3);
        let far = self.distance + radius * 1.5;
        (near, far)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `p` through `projection · view`, as normalized device coordinates.
    fn project(camera: &OrbitCamera, aspect: f32, radius: f32, p: Vec3) -> Vec3 {
        let (near, far) = camera.clip_planes(radius);
        // glTF 2.0 §3.10.3's finite perspective projection, its depth mapped to 0..1.
        let f = 1.0 / (0.5 * camera.yfov).tan();
        let projection = Mat4::from_cols_array(&[
            f / aspect,
            0.0,
            0.0,
            0.0,
            0.0,
            f,
            0.0,
            0.0,
            0.0,
            0.0,
            far / (near - far),
            -1.0,
            0.0,
            0.0,
            near * far / (near - far),
            0.0,
        ]);
        let clip = projection * camera.world_matrix().inverse() * p.extend(1.0);
        clip.truncate() / clip.w
    }

    #[test]
    fn framing_puts_the_whole_box_on_screen() {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, -3.0), Vec3::new(5.0, 2.0, 1.0));
        let radius = (hi - lo).length() * 0.5;
        for aspect in [0.5, 1.0, 16.0 / 9.0] {
            let mut camera = OrbitCamera::default();
            camera.frame(lo, hi, aspect);
            assert_eq!(camera.target, (lo + hi) * 0.5);
            let mut widest: f32 = 0.0;
            for corner in 0..8 {
                let pick = |bit, a: f32, b: f32| if corner & bit == 0 { a } else { b };
                let p = Vec3::new(
                    pick(1, lo.x, hi.x),
                    pick(2, lo.y, hi.y),
                    pick(4, lo.z, hi.z),
                );
                let ndc = project(&camera, aspect, radius, p);
                assert!(ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0, "{aspect}: {ndc}");
                assert!((0.0..=1.0).contains(&ndc.z), "{aspect}: depth {}", ndc.z);
                widest = widest.max(ndc.x.abs()).max(ndc.y.abs());
            }
            assert!(widest > 0.5, "{aspect}: the box fills {widest} of the view");
        }
    }

    #[test]
    fn the_default_view_is_from_the_front_right_and_above() {
        let camera = OrbitCamera::default();
        let eye = camera.eye();
        assert!(eye.z > 0.0 && eye.x > 0.0 && eye.y > 0.0, "{eye}");
        assert!((eye.length() - camera.distance).abs() < 1e-5);
        // The world matrix looks down −Z at the target.
        let forward = -camera.world_matrix().z_axis.truncate();
        assert!((forward - (camera.target - eye).normalize()).length() < 1e-5);
    }

    #[test]
    fn dragging_orbits_and_zooming_keeps_the_target() {
        let mut camera = OrbitCamera::default();
        let before = camera;
        camera.drag(100.0, 0.0);
        assert!(camera.yaw < before.yaw);
        assert_eq!(camera.distance, before.distance);
        camera.drag(0.0, 1e6);
        assert_eq!(camera.pitch, MAX_PITCH, "never over the pole");
        camera.zoom(2.0);
        assert!((camera.distance - before.distance * ZOOM_PER_NOTCH.powi(2)).abs() < 1e-5);
        camera.zoom(-2.0);
        assert!((camera.distance - before.distance).abs() < 1e-5);
        assert_eq!(camera.target, before.target);
        camera.frame(Vec3::NAN, Vec3::ONE, 1.0);
        assert!(camera.distance.is_finite() && camera.target == Vec3::ZERO);
    }
}
