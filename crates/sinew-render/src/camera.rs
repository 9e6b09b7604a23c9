//! Where the camera is and how it projects: [`View`] (what the shader gets), made from a glTF
//! camera ([`View::from_camera`]), from orbit-style parameters ([`LookAt`]) or by framing a
//! box ([`Bounds::view`]).

use sinew_scene::glam::{Mat4, Vec3, Vec4};
use sinew_scene::{Camera, Projection};

use crate::Draw;

/// The camera of one frame: its view-projection matrix (wgpu's clip space, depth 0..1), the
/// eye, and the direction towards the light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// World space to clip space.
    pub view_projection: Mat4,
    /// The camera's position in world space.
    pub eye: Vec3,
    /// Towards the light, in world space (unit length).
    pub light: Vec3,
}

impl View {
    /// The view of a glTF camera whose node has the global matrix `global`: it looks down
    /// its local −Z (glTF 2.0 §3.10.1); the spec's projection (§3.10.3) is OpenGL's (z in
    /// −w..w), mapped here to wgpu's 0..w. `aspect` is the viewport's width / height, used
    /// when the camera gives no aspect ratio.
    ///
    /// ```
    /// use sinew_render::View;
    /// use sinew_scene::glam::{Mat4, Vec3};
    /// use sinew_scene::{Camera, Projection};
    ///
    /// let camera = Camera {
    ///     name: None,
    ///     projection: Projection::Perspective { yfov: 1.0, aspect_ratio: None, znear: 0.5, zfar: Some(10.0) },
    /// };
    /// let view = View::from_camera(&Mat4::from_translation(Vec3::new(0.0, 0.0, 5.0)), &camera, 1.0);
    /// let near = view.view_projection * Vec3::new(0.0, 0.0, 4.5).extend(1.0);
    /// assert!((near.z / near.w).abs() < 1e-6); // the near plane at depth 0
    /// ```
    pub fn from_camera(global: &Mat4, camera: &Camera, aspect: f32) -> Self {
        let to_zero_one = Mat4::from_cols(
            Vec4::X,
            Vec4::Y,
            Vec4::Z * 0.5,
            Vec4::new(0.0, 0.0, 0.5, 1.0),
        );
        Self::new(to_zero_one * camera.projection(aspect), *global)
    }

    /// With the camera's world matrix `camera` (its inverse is the view matrix) and a
    /// projection to wgpu's clip space.
    pub fn new(projection: Mat4, camera: Mat4) -> Self {
        let eye = camera.w_axis.truncate();
        // From above and to the left of the camera, a little towards the model.
        let light = (camera.x_axis.truncate() * -0.4
            + camera.y_axis.truncate() * 0.8
            + camera.z_axis.truncate() * 0.6)
            .normalize_or(Vec3::Y);
        Self {
            view_projection: projection * camera.inverse(),
            eye,
            light,
        }
    }
}

/// Orbit-style camera parameters a viewer drives: a perspective camera at `eye` looking at
/// `target`, `up` giving the roll.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LookAt {
    /// Where the camera is.
    pub eye: Vec3,
    /// The point at the centre of the picture.
    pub target: Vec3,
    /// Which way is up (need not be perpendicular to the line of sight).
    pub up: Vec3,
    /// Vertical field of view, radians.
    pub yfov: f32,
    /// Near clipping plane distance (> 0).
    pub znear: f32,
    /// Far clipping plane distance (> `znear`).
    pub zfar: f32,
}

impl LookAt {
    /// The camera's world matrix: it looks down its −Z at the target, +Y towards `up`
    /// (glTF 2.0 §3.10.1's camera convention).
    pub fn world(&self) -> Mat4 {
        let forward = (self.target - self.eye).normalize_or(Vec3::NEG_Z);
        let right = forward.cross(self.up).normalize_or(Vec3::X);
        let up = right.cross(forward);
        Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            (-forward).extend(0.0),
            self.eye.extend(1.0),
        )
    }

    /// The [`View`] for a viewport of width / height `aspect`.
    ///
    /// ```
    /// use sinew_render::LookAt;
    /// use sinew_scene::glam::Vec3;
    ///
    /// let look = LookAt { eye: Vec3::new(0.0, 0.0, 5.0), target: Vec3::ZERO, up: Vec3::Y,
    ///                     yfov: 0.8, znear: 0.1, zfar: 100.0 };
    /// let view = look.view(16.0 / 9.0);
    /// let centre = view.view_projection * Vec3::ZERO.extend(1.0);
    /// assert!(centre.x.abs() < 1e-6 && centre.y.abs() < 1e-6);
    /// ```
    pub fn view(&self, aspect: f32) -> View {
        let camera = Camera {
            name: None,
            projection: Projection::Perspective {
                yfov: self.yfov,
                aspect_ratio: Some(aspect),
                znear: self.znear,
                zfar: Some(self.zfar),
            },
        };
        View::from_camera(&self.world(), &camera, aspect)
    }
}

/// The box around the finite vertex positions seen so far: what the automatic camera
/// frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Smallest x, y, z (`+∞` while empty).
    pub min: Vec3,
    /// Largest x, y, z (`−∞` while empty).
    pub max: Vec3,
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            min: Vec3::splat(f32::INFINITY),
            max: Vec3::splat(f32::NEG_INFINITY),
        }
    }
}

/// The automatic camera's placement: how [`Bounds::view`] and [`Bounds::look_at`] see a box.
struct Fit {
    center: Vec3,
    /// From the centre towards the eye (unit length).
    direction: Vec3,
    right: Vec3,
    up: Vec3,
    distance: f32,
    near: f32,
    far: f32,
}

/// The automatic camera's vertical field of view.
const FIT_YFOV_DEGREES: f32 = 40.0;

impl Bounds {
    /// Adds every finite vertex position of `draws`.
    pub fn add(&mut self, draws: &[Draw]) {
        for v in draws.iter().flat_map(|d| &d.vertices) {
            self.add_point(Vec3::from(v.position));
        }
    }

    /// Adds `p` when it is finite.
    pub fn add_point(&mut self, p: Vec3) {
        if p.is_finite() {
            self.min = self.min.min(p);
            self.max = self.max.max(p);
        }
    }

    /// Whether nothing was added.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }

    /// A camera that sees the whole box: looking at it from the front (+Z, glTF 2.0 §3.4),
    /// 25° to the right and 15° above, with a 40° vertical field of view, as close as its
    /// corners allow; a box around the origin when empty.
    pub fn view(self, aspect: f32) -> View {
        let fit = self.fit(aspect);
        // The camera's world matrix: it looks down its −Z at the centre, +Y up.
        let world = Mat4::from_cols(
            fit.right.extend(0.0),
            fit.up.extend(0.0),
            fit.direction.extend(0.0),
            (fit.center + fit.direction * fit.distance).extend(1.0),
        );
        let camera = Camera {
            name: None,
            projection: Projection::Perspective {
                yfov: FIT_YFOV_DEGREES.to_radians(),
                aspect_ratio: Some(aspect),
                znear: fit.near,
                zfar: Some(fit.far),
            },
        };
        View::from_camera(&world, &camera, aspect)
    }

    /// The camera of [`view`](Self::view) as orbit parameters, for a viewer to start from.
    pub fn look_at(self, aspect: f32) -> LookAt {
        let fit = self.fit(aspect);
        LookAt {
            eye: fit.center + fit.direction * fit.distance,
            target: fit.center,
            up: Vec3::Y,
            yfov: FIT_YFOV_DEGREES.to_radians(),
            znear: fit.near,
            zfar: fit.far,
        }
    }

    fn fit(self, aspect: f32) -> Fit {
        let (lo, hi) = if self.is_empty() {
            (Vec3::splat(-1.0), Vec3::splat(1.0)) // nothing to see
        } else {
            (self.min, self.max)
        };
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-4);
        let yfov = FIT_YFOV_DEGREES.to_radians();
        let (azimuth, elevation) = (25f32.to_radians(), 15f32.to_radians());
        let direction = Vec3::new(
            azimuth.sin() * elevation.cos(),
            elevation.sin(),
            azimuth.cos() * elevation.cos(),
        );
        let forward = -direction;
        let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(forward);
        // The nearest distance from the centre at which every corner of the box is inside both
        // fields of view: a corner at (x, y) across and z towards the camera needs
        // |x| <= tan(half horizontal fov) · (distance − z), and so for y.
        let (tan_y, tan_x) = ((0.5 * yfov).tan(), (0.5 * yfov).tan() * aspect);
        let mut distance: f32 = radius * 1e-3;
        for corner in 0..8 {
            let pick = |bit: usize, a: f32, b: f32| if corner & bit == 0 { a } else { b };
            let p = Vec3::new(
                pick(1, lo.x, hi.x),
                pick(2, lo.y, hi.y),
                pick(4, lo.z, hi.z),
            ) - center;
            let z = p.dot(direction);
            distance = distance
                .max(p.dot(right).abs() / tan_x + z)
                .max(p.dot(up).abs() / tan_y + z);
        }
        let distance = distance * 1.08; // a margin
        Fit {
            center,
            direction: -forward,
            right,
            up,
            distance,
            near: (distance - radius * 1.5).max(distance * 1e-3),
            far: distance + radius * 1.5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Topology, Vertex};

    /// Clip-space position of `p` as x/w, y/w, z/w.
    fn project(view: &View, p: Vec3) -> Vec3 {
        let c = view.view_projection * p.extend(1.0);
        c.truncate() / c.w
    }

    #[test]
    fn the_automatic_camera_sees_every_vertex() {
        let points = [
            [0.0, 0.0, 0.0],
            [4.0, 1.0, -2.0],
            [-1.0, 7.0, 3.0],
            [2.0, -3.0, 0.5],
        ];
        let draw = Draw {
            material: None,
            topology: Topology::Points,
            vertices: points
                .iter()
                .map(|&position| Vertex {
                    position,
                    normal: [0.0; 3],
                    color: [1.0; 4],
                    uv: [0.0; 2],
                })
                .collect(),
            indices: vec![0, 1, 2, 3],
        };
        for aspect in [0.5, 1.0, 3.0] {
            let mut bounds = Bounds::default();
            bounds.add(std::slice::from_ref(&draw));
            let view = bounds.view(aspect);
            let mut widest: f32 = 0.0;
            for p in points {
                let ndc = project(&view, Vec3::from(p));
                assert!(ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0, "{aspect}: {ndc}");
                assert!(ndc.z > 0.0 && ndc.z < 1.0, "{aspect}: depth {}", ndc.z);
                widest = widest.max(ndc.x.abs()).max(ndc.y.abs());
            }
            // Framed closely: the box's corners may stick out further than the points.
            assert!(
                widest > 0.5,
                "{aspect}: the model fills {widest} of the frame"
            );
            // Looking at the front (+Z) from above.
            assert!(view.eye.z > 0.0 && view.eye.y > 2.0);
            // The orbit parameters describe the same camera.
            let orbit = bounds.look_at(aspect).view(aspect);
            for p in points {
                let (a, b) = (
                    project(&view, Vec3::from(p)),
                    project(&orbit, Vec3::from(p)),
                );
                assert!((a - b).length() < 1e-4, "{aspect}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn a_gltf_camera_maps_its_depth_range_to_zero_one() {
        let camera = Camera {
            name: None,
            projection: Projection::Perspective {
                yfov: 1.0,
                aspect_ratio: None,
                znear: 0.5,
                zfar: Some(10.0),
            },
        };
        // The camera at (0, 0, 5), looking down −Z (§3.10.1).
        let global = Mat4::from_translation(Vec3::new(0.0, 0.0, 5.0));
        let view = View::from_camera(&global, &camera, 1.0);
        assert!(project(&view, Vec3::new(0.0, 0.0, 4.5)).z.abs() < 1e-6);
        assert!((project(&view, Vec3::new(0.0, 0.0, -5.0)).z - 1.0).abs() < 1e-5);
        assert_eq!(view.eye, Vec3::new(0.0, 0.0, 5.0));
        let orthographic = Camera {
            name: None,
            projection: Projection::Orthographic {
                xmag: 2.0,
                ymag: 2.0,
                znear: 1.0,
                zfar: 3.0,
            },
        };
        let view = View::from_camera(&global, &orthographic, 1.0);
        let p = project(&view, Vec3::new(2.0, -2.0, 3.0));
        assert!((p - Vec3::new(1.0, -1.0, 0.5)).length() < 1e-5, "{p}");
    }

    #[test]
    fn look_at_puts_the_target_in_the_middle_and_up_on_top() {
        let look = LookAt {
            eye: Vec3::new(3.0, 2.0, 4.0),
            target: Vec3::new(0.0, 1.0, 0.0),
            up: Vec3::Y,
            yfov: 0.9,
            znear: 0.1,
            zfar: 50.0,
        };
        let view = look.view(1.5);
        let centre = project(&view, look.target);
        assert!(centre.x.abs() < 1e-5 && centre.y.abs() < 1e-5, "{centre}");
        assert!(centre.z > 0.0 && centre.z < 1.0);
        let above = project(&view, look.target + Vec3::Y * 0.1);
        assert!(above.y > 0.0, "{above}");
        assert_eq!(view.eye, look.eye);
    }
}
