//! Debug lines drawn over the model: the skeleton (a line from each joint to its parent) and
//! the skinned bounds boxes the skinning systems write ([`SkinnedBounds`]).

use std::collections::HashSet;

use sinew_scene::glam::Vec3;
use sinew_scene::hecs::{Entity, World};
use sinew_scene::{GlobalTransform, Parent, SkinBinding};
use sinew_skinning::SkinnedBounds;

use crate::cpu_source::Vertex;

/// One line segment in world space, drawn unlit in its colour over everything.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// One end.
    pub start: Vec3,
    /// The other end.
    pub end: Vec3,
    /// Linear RGBA.
    pub color: [f32; 4],
}

/// The skeleton's colour: a light yellow.
pub const SKELETON_COLOR: [f32; 4] = [1.0, 0.85, 0.2, 1.0];
/// The bounds boxes' colour: a light green.
pub const BOUNDS_COLOR: [f32; 4] = [0.3, 1.0, 0.4, 1.0];

/// A line from each joint of every skin in `world` to its parent node (joints shared by
/// several skinned meshes once), from the joints' `GlobalTransform`s.
pub fn skeleton_lines(world: &World) -> Vec<Line> {
    let mut seen: HashSet<Entity> = HashSet::new();
    let mut lines = Vec::new();
    let position = |e: Entity| {
        world
            .get::<&GlobalTransform>(e)
            .ok()
            .map(|g| g.0.transform_point3(Vec3::ZERO))
    };
    for binding in world.query::<&SkinBinding>().iter() {
        for &joint in &binding.joints {
            if !seen.insert(joint) {
                continue;
            }
            let Some(parent) = world.get::<&Parent>(joint).ok().map(|p| p.0) else {
                continue;
            };
            if let (Some(start), Some(end)) = (position(parent), position(joint)) {
                lines.push(Line {
                    start,
                    end,
                    color: SKELETON_COLOR,
                });
            }
        }
    }
    lines
}

/// The 12 edges of every mesh node's [`SkinnedBounds`] box, in world space (the box is in the
/// node's space: its corners go through the node's `GlobalTransform`).
pub fn bounds_lines(world: &World) -> Vec<Line> {
    let mut lines = Vec::new();
    for (bounds, global) in world.query::<(&SkinnedBounds, &GlobalTransform)>().iter() {
        let corner = |k: usize| {
            let pick = |bit: usize, lo: f32, hi: f32| if k & bit == 0 { lo } else { hi };
            global.0.transform_point3(Vec3::new(
                pick(1, bounds.min.x, bounds.max.x),
                pick(2, bounds.min.y, bounds.max.y),
                pick(4, bounds.min.z, bounds.max.z),
            ))
        };
        // Corners k and k | bit share an edge for each bit k lacks.
        for k in 0..8 {
            for bit in [1, 2, 4] {
                if k & bit == 0 {
                    lines.push(Line {
                        start: corner(k),
                        end: corner(k | bit),
                        color: BOUNDS_COLOR,
                    });
                }
            }
        }
    }
    lines
}

/// The line list's vertices for the overlay pipeline.
pub(crate) fn line_vertices(lines: &[Line]) -> Vec<Vertex> {
    lines
        .iter()
        .flat_map(|l| {
            [l.start, l.end].map(|p| Vertex {
                position: p.to_array(),
                normal: [0.0; 3],
                color: l.color,
                uv: [0.0; 2],
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_scene::glam::Mat4;

    #[test]
    fn a_box_has_twelve_edges_of_its_sides() {
        let mut world = World::new();
        world.spawn((
            SkinnedBounds {
                min: Vec3::ZERO,
                max: Vec3::new(1.0, 2.0, 3.0),
            },
            GlobalTransform::from_mat4(Mat4::from_translation(Vec3::X * 10.0)),
        ));
        let lines = bounds_lines(&world);
        assert_eq!(lines.len(), 12);
        let mut lengths: Vec<f32> = lines.iter().map(|l| (l.end - l.start).length()).collect();
        lengths.sort_by(f32::total_cmp);
        assert_eq!(
            lengths,
            [1.0; 4]
                .iter()
                .chain(&[2.0; 4])
                .chain(&[3.0; 4])
                .copied()
                .collect::<Vec<_>>()
        );
        assert!(lines.iter().all(|l| l.start.x >= 10.0 && l.end.x <= 11.0));
        assert_eq!(line_vertices(&lines).len(), 24);
    }

    #[test]
    fn the_demo_skeleton_joins_each_joint_to_its_parent() {
        let demo = sinew_gltf::GltfAsset::demo();
        let mut world = World::new();
        demo.spawn(&mut world).unwrap();
        sinew_transform::TransformPropagation::new()
            .run(&mut world)
            .unwrap();
        let lines = skeleton_lines(&world);
        let joints = demo.skins[0].joints.len();
        // Every joint but the skeleton's root has a parent.
        assert!(
            lines.len() >= joints - 1 && lines.len() <= joints,
            "{} lines for {joints} joints",
            lines.len()
        );
        assert!(lines.iter().any(|l| (l.end - l.start).length() > 1e-3));
    }
}
