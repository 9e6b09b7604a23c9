//! Per-frame bounding boxes of skinned meshes, for culling: [`JointBounds`] (prepared once per
//! mesh and skin) and the [`SkinnedBounds`] component both skinning systems write.

use glam::{Mat4, Vec3, Vec3A};
use sinew_scene::Mesh;

use crate::influences::vertex_influences;

/// An axis-aligned box in a mesh node's space (the space skinned vertices are in): component
/// written every frame by [`SkinningSystem`](crate::SkinningSystem) and the GPU skinning
/// system on each mesh node they deform. It contains every deformed vertex of every
/// primitive of the node's mesh; draw-time culling transforms it by the node's
/// `GlobalTransform`.
///
/// By default it comes from [`JointBounds`] (conservative, a few dozen matrix-box products a
/// node); `SkinningSystem::with_exact_bounds` makes the CPU system take the box of the
/// skinned vertices themselves instead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinnedBounds {
    /// Smallest x, y, z.
    pub min: Vec3,
    /// Largest x, y, z.
    pub max: Vec3,
}

impl SkinnedBounds {
    /// The point box at the origin: what a mesh without positions gets.
    pub const ZERO: Self = Self {
        min: Vec3::ZERO,
        max: Vec3::ZERO,
    };

    /// The box around `points`, `None` when there are none.
    pub fn around(points: impl IntoIterator<Item = Vec3>) -> Option<Self> {
        points.into_iter().fold(None, |b, p| {
            Some(match b {
                None => Self { min: p, max: p },
                Some(b) => Self {
                    min: b.min.min(p),
                    max: b.max.max(p),
                },
            })
        })
    }

    /// Whether `p` is inside (boundary included), with a tolerance `eps`.
    pub fn contains(&self, p: Vec3, eps: f32) -> bool {
        p.cmpge(self.min - eps).all() && p.cmple(self.max + eps).all()
    }

    /// The length of the diagonal.
    pub fn diagonal(&self) -> f32 {
        (self.max - self.min).length()
    }

    fn union(self, other: Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }
}

/// One joint's box of [`JointBounds`]: the rest positions' box as centre and half extent
/// (what each frame's transform needs), and as min and max (what morph targets widen).
#[derive(Clone, Copy, Debug, PartialEq)]
struct JointBox {
    centre: Vec3A,
    half: Vec3A,
    min: Vec3A,
    max: Vec3A,
}

impl JointBox {
    fn new(b: SkinnedBounds) -> Self {
        let (min, max) = (Vec3A::from(b.min), Vec3A::from(b.max));
        Self {
            centre: 0.5 * (min + max),
            half: 0.5 * (max - min),
            min,
            max,
        }
    }
}

/// Boxes prepared once per mesh and skin, from which each frame's [`SkinnedBounds`] follows
/// from the joint matrices and morph weights alone.
///
/// A skinned vertex is `Σ_i w_i · J_i · p` with weights summing to 1 (glTF 2.0 §3.7.3), a
/// convex combination of the points `J_i · p`; each such point lies in `J_i` applied to the
/// box of the (morphed) bind-pose positions joint `i` influences. So the union of the joints'
/// transformed boxes holds every vertex: the bound is conservative, and tight when joints are
/// rigid bodies. Morph targets (§3.7.2.2) widen each joint's box by `Σ_k w_k · [min Δ_k, max
/// Δ_k]` over the vertices it influences, per axis, with this frame's weights. A mesh without
/// a skin has one box, moved by the identity.
///
/// A box moves as centre and half extent: `centre' = M · c` and `half' = |M₃| · h`, with
/// `|M₃|` the absolute values of the matrix's upper 3×3 (the box around the eight moved
/// corners, from two matrix-vector products instead of eight), in SIMD registers (`Vec3A`).
/// Joints that influence no vertex have no box.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointBounds {
    /// Per joint, then one entry for vertices no joint moves (a mesh without a skin, or a
    /// primitive without JOINTS_n): the index of its box in `boxes`, [`NO_BOX`] when no
    /// vertex is there.
    slots: Vec<u32>,
    boxes: Vec<JointBox>,
    /// Morph targets of the mesh.
    targets: usize,
    /// Per box, per morph target (box-major): the box `[min, max]` of the POSITION deltas of
    /// the box's vertices.
    deltas: Vec<[Vec3A; 2]>,
}

/// A slot of [`JointBounds`] without vertices.
const NO_BOX: u32 = u32::MAX;

/// A box being built as the union of moved joint boxes (see [`JointBounds::add_joint`]).
#[derive(Clone, Copy, Debug)]
struct BoundsAccumulator {
    min: Vec3A,
    max: Vec3A,
}

impl BoundsAccumulator {
    /// No box yet.
    const EMPTY: Self = Self {
        min: Vec3A::INFINITY,
        max: Vec3A::NEG_INFINITY,
    };
}

impl JointBounds {
    /// Prepares the boxes of `mesh` for a skin of `joint_count` joints (0: not skinned, only
    /// morphed). Influences are read by the skinning rule (weights of all sets renormalized,
    /// a zero-weight vertex bound to its first JOINTS_0 joint); a joint index out of range is
    /// left out (the skinning systems refuse such a primitive anyway).
    pub fn new(mesh: &Mesh, joint_count: usize) -> Self {
        // The last slot is for vertices that are only morphed.
        let slots = joint_count + 1;
        let targets = mesh.morph_target_count();
        let mut joints: Vec<Option<(SkinnedBounds, Vec<SkinnedBounds>)>> = vec![None; slots];
        let mut entries = Vec::new();
        let mut touched: Vec<usize> = Vec::new();
        for p in &mesh.primitives {
            let sets = p.joints.len().min(p.weights.len());
            let skinned = joint_count > 0 && sets > 0;
            for (v, &position) in p.positions.iter().enumerate() {
                touched.clear();
                if skinned {
                    let ok = vertex_influences(
                        &p.joints[..sets],
                        &p.weights[..sets],
                        v,
                        joint_count,
                        &mut entries,
                    );
                    if ok.is_err() {
                        continue;
                    }
                    touched.extend(entries.iter().map(|&(j, _)| usize::from(j)));
                } else {
                    touched.push(joint_count);
                }
                let position = Vec3::from(position);
                for &j in &touched {
                    let slot = &mut joints[j];
                    let (b, deltas) = slot.get_or_insert_with(|| {
                        let point = SkinnedBounds {
                            min: position,
                            max: position,
                        };
                        (point, vec![SkinnedBounds::ZERO; targets])
                    });
                    *b = b.union(SkinnedBounds {
                        min: position,
                        max: position,
                    });
                    for (k, t) in p.targets.iter().enumerate().take(targets) {
                        if let Some(d) = t.positions.as_ref().and_then(|d| d.get(v)) {
                            let d = Vec3::from(*d);
                            deltas[k] = deltas[k].union(SkinnedBounds { min: d, max: d });
                        }
                    }
                }
            }
        }
        let mut out = Self {
            slots: Vec::with_capacity(slots),
            boxes: Vec::new(),
            targets,
            deltas: Vec::new(),
        };
        for slot in joints {
            match slot {
                None => out.slots.push(NO_BOX),
                Some((rest, deltas)) => {
                    out.slots.push(out.boxes.len() as u32);
                    out.boxes.push(JointBox::new(rest));
                    out.deltas.extend(
                        deltas
                            .iter()
                            .map(|d| [Vec3A::from(d.min), Vec3A::from(d.max)]),
                    );
                }
            }
        }
        out
    }

    /// The box of the rest pose with the mesh's default morph `weights` (what a node gets
    /// before its first frame is skinned); [`SkinnedBounds::ZERO`] without positions.
    pub fn rest(&self, weights: &[f32]) -> SkinnedBounds {
        self.bounds(&[], weights).unwrap_or(SkinnedBounds::ZERO)
    }

    /// This frame's box in the mesh node's space, from the skin's `joint_matrices` (one per
    /// joint, `inverse(mesh node global) · joint global · inverseBindMatrix`; empty without a
    /// skin) and the morph `weights`; `None` when the mesh has no positions. Vertices that
    /// are only morphed stay where they are (identity), and so do those of joints past the
    /// end of `joint_matrices`.
    pub fn bounds(&self, joint_matrices: &[Mat4], weights: &[f32]) -> Option<SkinnedBounds> {
        let mut acc = BoundsAccumulator::EMPTY;
        let joints = self.slots.len().saturating_sub(1);
        for (j, m) in joint_matrices.iter().enumerate().take(joints) {
            self.add_joint(j, m, weights, &mut acc);
        }
        for j in joint_matrices.len().min(joints)..self.slots.len() {
            self.add_joint(j, &Mat4::IDENTITY, weights, &mut acc);
        }
        self.finish(acc)
    }

    /// Adds to `acc` the box of the vertices joint `joint` influences (or, for `joint` = the
    /// skin's joint count, of the vertices no joint moves), widened by morph `weights` and
    /// moved by `m`. Nothing for a joint without vertices or out of range.
    #[inline]
    fn add_joint(&self, joint: usize, m: &Mat4, weights: &[f32], acc: &mut BoundsAccumulator) {
        let Some(&slot) = self.slots.get(joint) else {
            return;
        };
        let Some(b) = self.boxes.get(slot as usize) else {
            return;
        };
        let (centre, half) = if self.targets == 0 {
            (b.centre, b.half)
        } else {
            let deltas = &self.deltas[slot as usize * self.targets..][..self.targets];
            let (mut min, mut max) = (b.min, b.max);
            for (&[lo, hi], &w) in deltas.iter().zip(weights) {
                // w · [lo, hi] per axis, whatever the sign of w.
                let (lo, hi) = (lo * w, hi * w);
                min += lo.min(hi);
                max += lo.max(hi);
            }
            (0.5 * (min + max), 0.5 * (max - min))
        };
        let centre = m.transform_point3a(centre);
        let half = Vec3A::from_vec4(m.x_axis).abs() * half.x
            + Vec3A::from_vec4(m.y_axis).abs() * half.y
            + Vec3A::from_vec4(m.z_axis).abs() * half.z;
        acc.min = acc.min.min(centre - half);
        acc.max = acc.max.max(centre + half);
    }

    /// The box `acc` holds; `None` when the mesh has no positions.
    fn finish(&self, acc: BoundsAccumulator) -> Option<SkinnedBounds> {
        (!self.boxes.is_empty()).then(|| SkinnedBounds {
            min: acc.min.into(),
            max: acc.max.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;
    use sinew_scene::{MorphTarget, Primitive};

    fn two_joint_bar() -> Mesh {
        Mesh {
            name: None,
            primitives: vec![Primitive {
                vertex_count: 3,
                positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
                joints: vec![vec![[0, 0, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]]],
                weights: vec![vec![
                    [1.0, 0.0, 0.0, 0.0],
                    [0.5, 0.5, 0.0, 0.0],
                    [1.0, 0.0, 0.0, 0.0],
                ]],
                targets: vec![MorphTarget {
                    positions: Some(vec![[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]),
                    ..Default::default()
                }],
                ..Default::default()
            }],
            weights: vec![0.0],
        }
    }

    #[test]
    fn rest_pose_box_is_the_mesh_box() {
        let b = JointBounds::new(&two_joint_bar(), 2);
        let got = b.bounds(&[Mat4::IDENTITY; 2], &[0.0]).unwrap();
        assert_eq!((got.min, got.max), (Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0)));
    }

    #[test]
    fn moved_joint_moves_its_vertices_box_and_morphs_widen_it() {
        let b = JointBounds::new(&two_joint_bar(), 2);
        // Joint 1 up by 3: its vertices (1 and 2, x in 1..2) go to y = 3.
        let joints = [Mat4::IDENTITY, Mat4::from_translation(Vec3::Y * 3.0)];
        let got = b.bounds(&joints, &[0.0]).unwrap();
        assert_eq!(got.min, Vec3::ZERO);
        assert_eq!(got.max, Vec3::new(2.0, 3.0, 0.0));
        // Weight -2 on a target whose y delta is 0..1 over both joints' vertices: y - 2.
        let got = b.bounds(&joints, &[-2.0]).unwrap();
        assert_eq!(got.min, Vec3::new(0.0, -2.0, 0.0));
        // A rotated joint: the box is rotated, then boxed again.
        let r = Mat4::from_quat(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2));
        let got = b.bounds(&[Mat4::IDENTITY, r], &[0.0]).unwrap();
        assert!((got.max.y - 2.0).abs() < 1e-6, "{got:?}");
    }

    #[test]
    fn joints_without_vertices_add_nothing() {
        // Joint 2 of a three-joint skin influences no vertex: moving it far away changes
        // nothing, and joint matrices past the slice's end count as identity.
        let b = JointBounds::new(&two_joint_bar(), 3);
        let far = Mat4::from_translation(Vec3::splat(100.0));
        let got = b
            .bounds(&[Mat4::IDENTITY, Mat4::IDENTITY, far], &[0.0])
            .unwrap();
        assert_eq!((got.min, got.max), (Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0)));
        assert_eq!(b.bounds(&[Mat4::IDENTITY], &[0.0]), Some(got));
        assert_eq!(JointBounds::new(&Mesh::default(), 2).bounds(&[], &[]), None);
    }

    #[test]
    fn skinned_vertices_lie_inside() {
        let mesh = two_joint_bar();
        let b = JointBounds::new(&mesh, 2);
        let joints = [
            Mat4::from_rotation_translation(Quat::from_rotation_y(0.7), Vec3::X),
            Mat4::from_rotation_translation(Quat::from_rotation_x(-1.1), Vec3::Z),
        ];
        let box_ = b.bounds(&joints, &[0.5]).unwrap();
        let p = &mesh.primitives[0];
        for v in 0..3 {
            let morphed = Vec3::from(p.positions[v])
                + 0.5 * Vec3::from(p.targets[0].positions.as_ref().unwrap()[v]);
            let mut skinned = Vec3::ZERO;
            for c in 0..4 {
                let (j, w) = (p.joints[0][v][c] as usize, p.weights[0][v][c]);
                skinned += w * joints[j].transform_point3(morphed);
            }
            assert!(box_.contains(skinned, 1e-5), "{skinned} outside {box_:?}");
        }
    }
}
