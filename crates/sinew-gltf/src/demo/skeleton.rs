//! The skeleton: the 24 joints, their rest pose (`Rig`) and the root and body transforms.

use glam::{EulerRot, Mat4, Quat, Vec3};

use super::{BODY_EULER_XYZ, ROOT_TRANSLATION, ROOT_YAW};

/// One joint of the skeleton, in the creature's own space (the `Critter` node's frame).
pub(super) struct JointDef {
    pub(super) name: String,
    pub(super) parent: Option<usize>,
    /// Where the joint sits.
    pub(super) head: Vec3,
    /// Where its bone ends (the next joint of its chain, or the tip of a limb).
    pub(super) tail: Vec3,
}

/// Joint indices used by the animations and the body parts.
pub(super) mod joint {
    pub const HIPS: usize = 0;
    pub const SPINE: usize = 1;
    pub const CHEST: usize = 2;
    pub const NECK: usize = 3;
    pub const HEAD: usize = 4;
    /// First joint of the left arm (`Shoulder.L`); the right arm starts 4 later.
    pub const ARM_L: usize = 5;
    pub const ARM_R: usize = 9;
    /// First joint of the left leg (`UpperLeg.L`); the right leg starts 4 later.
    pub const LEG_L: usize = 13;
    pub const LEG_R: usize = 17;
    pub const TAIL: usize = 21;
    pub const COUNT: usize = 24;
    /// Offsets inside an arm chain.
    pub const SHOULDER: usize = 0;
    pub const UPPER_ARM: usize = 1;
    pub const LOWER_ARM: usize = 2;
    pub const HAND: usize = 3;
    /// Offsets inside a leg chain.
    pub const UPPER_LEG: usize = 0;
    pub const LOWER_LEG: usize = 1;
    pub const FOOT: usize = 2;
    pub const TOE: usize = 3;
}

/// The 24 joints, parents before children, in skin order.
pub(super) fn skeleton() -> Vec<JointDef> {
    let def = |name: &str, parent: Option<usize>, head: [f32; 3], tail: [f32; 3]| JointDef {
        name: name.to_owned(),
        parent,
        head: Vec3::from(head),
        tail: Vec3::from(tail),
    };
    let mut joints = vec![
        def("Hips", None, [0.0, 0.98, 0.0], [0.0, 1.12, 0.0]),
        def("Spine", Some(0), [0.0, 1.12, 0.0], [0.0, 1.32, 0.01]),
        def("Chest", Some(1), [0.0, 1.32, 0.01], [0.0, 1.52, 0.0]),
        def("Neck", Some(2), [0.0, 1.52, 0.0], [0.0, 1.62, 0.02]),
        def("Head", Some(3), [0.0, 1.62, 0.02], [0.0, 1.86, 0.02]),
    ];
    let arm = [
        ("Shoulder", [0.04, 1.47, 0.0], [0.18, 1.47, -0.01]),
        ("UpperArm", [0.18, 1.47, -0.01], [0.42, 1.28, -0.02]),
        ("LowerArm", [0.42, 1.28, -0.02], [0.64, 1.10, 0.02]),
        ("Hand", [0.64, 1.10, 0.02], [0.76, 1.01, 0.03]),
    ];
    let leg = [
        ("UpperLeg", [0.10, 0.93, 0.0], [0.11, 0.52, 0.01]),
        ("LowerLeg", [0.11, 0.52, 0.01], [0.11, 0.10, -0.02]),
        ("Foot", [0.11, 0.10, -0.02], [0.11, 0.045, 0.12]),
        ("Toe", [0.11, 0.045, 0.12], [0.11, 0.035, 0.22]),
    ];
    // Left arm, right arm, left leg, right leg: each a chain from its root, mirrored in x.
    for (root, limb) in [(joint::CHEST, arm), (joint::HIPS, leg)] {
        for side in ["L", "R"] {
            let x = if side == "L" { 1.0 } else { -1.0 };
            let mirror = |p: [f32; 3]| [p[0] * x, p[1], p[2]];
            let base = joints.len();
            for (i, (name, head, tail)) in limb.into_iter().enumerate() {
                let parent = if i == 0 { root } else { base + i - 1 };
                joints.push(def(
                    &format!("{name}.{side}"),
                    Some(parent),
                    mirror(head),
                    mirror(tail),
                ));
            }
        }
    }
    let tail = [
        ("Tail.1", [0.0, 0.95, -0.10], [0.0, 0.86, -0.30]),
        ("Tail.2", [0.0, 0.86, -0.30], [0.0, 0.80, -0.50]),
        ("Tail.3", [0.0, 0.80, -0.50], [0.0, 0.79, -0.68]),
    ];
    for (i, (name, head, end)) in tail.into_iter().enumerate() {
        let parent = if i == 0 {
            joint::HIPS
        } else {
            joint::TAIL + i - 1
        };
        joints.push(def(name, Some(parent), head, end));
    }
    debug_assert_eq!(joints.len(), joint::COUNT);
    joints
}

/// Rest pose of the skeleton: local TRS of every joint node and the global matrices.
pub(super) struct Rig {
    pub(super) joints: Vec<JointDef>,
    /// Rest rotation of each joint in the creature's space (+Y along the bone).
    pub(super) global_rotation: Vec<Quat>,
    pub(super) local_translation: Vec<Vec3>,
    pub(super) local_rotation: Vec<Quat>,
    /// Rest global matrices in world space (including the `Critter` node).
    pub(super) world: Vec<Mat4>,
}

impl Rig {
    pub(super) fn new() -> Self {
        let joints = skeleton();
        let global_rotation: Vec<Quat> = joints
            .iter()
            .map(|j| Quat::from_rotation_arc(Vec3::Y, (j.tail - j.head).normalize()))
            .collect();
        let mut local_translation = Vec::with_capacity(joints.len());
        let mut local_rotation = Vec::with_capacity(joints.len());
        for (j, def) in joints.iter().enumerate() {
            let (parent_head, parent_rotation) = match def.parent {
                Some(p) => (joints[p].head, global_rotation[p]),
                None => (Vec3::ZERO, Quat::IDENTITY),
            };
            let inverse_parent = parent_rotation.inverse();
            local_translation.push(inverse_parent * (def.head - parent_head));
            local_rotation.push((inverse_parent * global_rotation[j]).normalize());
        }
        // Globals from the locals exactly as a player composes them (§3.5.3 "Transformations"),
        // so the inverse bind matrices match the rest pose to f32 precision.
        let mut world: Vec<Mat4> = Vec::with_capacity(joints.len());
        for (j, def) in joints.iter().enumerate() {
            let local = Mat4::from_rotation_translation(local_rotation[j], local_translation[j]);
            let parent = def.parent.map_or_else(root_matrix, |p| world[p]);
            world.push(parent * local);
        }
        Rig {
            joints,
            global_rotation,
            local_translation,
            local_rotation,
            world,
        }
    }

    /// Local rotation of joint `j` after turning its bone by `angle` about `axis`, an axis of
    /// the creature's space: `R_local · R(G⁻¹·axis, angle)` with `G` the rest global rotation.
    pub(super) fn turned(&self, j: usize, axis: Vec3, angle: f32) -> Quat {
        let local_axis = self.global_rotation[j].inverse() * axis;
        (self.local_rotation[j] * Quat::from_axis_angle(local_axis, angle)).normalize()
    }
}

pub(super) fn root_rotation() -> Quat {
    Quat::from_rotation_y(ROOT_YAW)
}

pub(super) fn root_matrix() -> Mat4 {
    Mat4::from_rotation_translation(root_rotation(), ROOT_TRANSLATION)
}

pub(super) fn body_rotation() -> Quat {
    Quat::from_euler(
        EulerRot::XYZ,
        BODY_EULER_XYZ.x,
        BODY_EULER_XYZ.y,
        BODY_EULER_XYZ.z,
    )
}

// ---------------------------------------------------------------------------------------------
// Body surface: tubes swept along Catmull-Rom curves through control points.
