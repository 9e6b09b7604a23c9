//! The skinned mesh: tubes swept along the bones, capped, their skin weights and the
//! `Breathe` morph target.

use std::f32::consts::{FRAC_PI_2, TAU};

use glam::{Vec2, Vec3, Vec4};

use super::skeleton::{root_matrix, root_rotation};
use super::{joint, Rig};

// ---------------------------------------------------------------------------------------------
// The creature's shape.

/// Vertices around each ring of a tube (one more is emitted to close the UV seam).
pub(super) const RING_SEGMENTS: usize = 16;
/// Rings of each hemispherical end cap, not counting the pole vertex.
pub(super) const CAP_RINGS: usize = 3;
/// Distance over which a bone's influence fades, relative to the nearest bone (metres).
pub(super) const INFLUENCE_FALLOFF: f32 = 0.05;
/// Relative influences below this are dropped before normalising.
pub(super) const MIN_INFLUENCE: f32 = 0.02;
/// JOINTS_0/WEIGHTS_0 plus JOINTS_1/WEIGHTS_1 (§3.7.3.3 "Skinned Mesh Attributes").
pub(super) const MAX_INFLUENCES: usize = 8;
/// How far the `Breathe` morph target pushes the chest out at its centre (metres).
pub(super) const BREATHE_AMPLITUDE: f32 = 0.025;
/// Height and half-extent of the chest region the `Breathe` target moves (metres).
pub(super) const BREATHE_CENTRE_Y: f32 = 1.33;
pub(super) const BREATHE_HALF_HEIGHT: f32 = 0.22;

/// One body part: a tube through `points` (creature space) with a radius at each point, and
/// the joints allowed to influence its vertices.
pub(super) struct PartDef {
    pub(super) points: Vec<(Vec3, f32)>,
    pub(super) rings: usize,
    pub(super) influences: Vec<usize>,
    pub(super) breathes: bool,
}

pub(super) fn body_parts(rig: &Rig) -> Vec<PartDef> {
    let head = |j: usize| rig.joints[j].head;
    let tail = |j: usize| rig.joints[j].tail;
    let mut parts = vec![PartDef {
        points: vec![
            (Vec3::new(0.0, 0.86, 0.0), 0.12),
            (head(joint::HIPS), 0.16),
            (head(joint::SPINE), 0.14),
            (head(joint::CHEST), 0.17),
            (Vec3::new(0.0, 1.46, 0.0), 0.15),
            (head(joint::NECK), 0.06),
            (head(joint::HEAD) + Vec3::new(0.0, 0.04, 0.0), 0.09),
            (Vec3::new(0.0, 1.74, 0.04), 0.12),
            (tail(joint::HEAD), 0.07),
        ],
        rings: 52,
        influences: vec![
            joint::HIPS,
            joint::SPINE,
            joint::CHEST,
            joint::NECK,
            joint::HEAD,
            joint::ARM_L + joint::SHOULDER,
            joint::ARM_R + joint::SHOULDER,
            joint::ARM_L + joint::UPPER_ARM,
            joint::ARM_R + joint::UPPER_ARM,
            joint::LEG_L + joint::UPPER_LEG,
            joint::LEG_R + joint::UPPER_LEG,
            joint::TAIL,
        ],
        breathes: true,
    }];
    for arm in [joint::ARM_L, joint::ARM_R] {
        let hand = arm + joint::HAND;
        parts.push(PartDef {
            points: vec![
                (head(arm + joint::SHOULDER), 0.06),
                (head(arm + joint::UPPER_ARM), 0.065),
                (head(arm + joint::LOWER_ARM), 0.045),
                (head(hand), 0.035),
                (head(hand).lerp(tail(hand), 0.5), 0.045),
                (tail(hand), 0.03),
            ],
            rings: 30,
            influences: vec![joint::CHEST, arm, arm + 1, arm + 2, arm + 3],
            breathes: false,
        });
    }
    for leg in [joint::LEG_L, joint::LEG_R] {
        let foot = leg + joint::FOOT;
        parts.push(PartDef {
            points: vec![
                (head(leg) + Vec3::new(0.0, 0.03, 0.0), 0.095),
                (head(leg + joint::LOWER_LEG), 0.06),
                (head(foot), 0.045),
            ],
            rings: 30,
            influences: vec![joint::HIPS, leg, leg + 1, foot],
            breathes: false,
        });
        parts.push(PartDef {
            points: vec![
                (head(foot) + Vec3::new(0.0, -0.04, -0.05), 0.045),
                (head(leg + joint::TOE), 0.04),
                (tail(leg + joint::TOE), 0.03),
            ],
            rings: 12,
            influences: vec![leg + joint::LOWER_LEG, foot, leg + joint::TOE],
            breathes: false,
        });
    }
    parts.push(PartDef {
        points: vec![
            (head(joint::TAIL), 0.05),
            (head(joint::TAIL + 1), 0.04),
            (head(joint::TAIL + 2), 0.025),
            (tail(joint::TAIL + 2), 0.012),
        ],
        rings: 24,
        influences: vec![joint::HIPS, joint::TAIL, joint::TAIL + 1, joint::TAIL + 2],
        breathes: false,
    });
    parts
}

/// Uniform Catmull-Rom interpolation through `p` at parameter `t ∈ [0, len-1]`, with the end
/// points mirrored so the curve starts and ends at the first and last point.
pub(super) fn catmull_rom(p: &[Vec3], t: f32) -> Vec3 {
    let last = p.len() - 1;
    let i = (t.floor() as usize).min(last - 1);
    let u = t - i as f32;
    let at = |k: isize| -> Vec3 {
        if k < 0 {
            2.0 * p[0] - p[1]
        } else if k as usize > last {
            2.0 * p[last] - p[last - 1]
        } else {
            p[k as usize]
        }
    };
    let i = i as isize;
    let (p0, p1, p2, p3) = (at(i - 1), at(i), at(i + 1), at(i + 2));
    let (u2, u3) = (u * u, u * u * u);
    0.5 * ((2.0 * p1)
        + (p2 - p0) * u
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * u3)
}

/// Radius at `t`, smoothstep-blended between control points (never overshoots).
pub(super) fn radius_at(radii: &[f32], t: f32) -> f32 {
    let i = (t.floor() as usize).min(radii.len() - 2);
    let u = t - i as f32;
    let s = u * u * (3.0 - 2.0 * u);
    radii[i] + (radii[i + 1] - radii[i]) * s
}

/// Extra radius of the `Breathe` target at height `y`: a smooth bump over the chest.
pub(super) fn breathe_bump(y: f32) -> f32 {
    let x = (y - BREATHE_CENTRE_Y) / BREATHE_HALF_HEIGHT;
    let bell = (1.0 - x * x).max(0.0);
    BREATHE_AMPLITUDE * bell * bell
}

/// One ring of vertices: a circle of `radius` around `centre` in the plane spanned by
/// `normal_axis` and `binormal`; vertex normals are `normalize(a·radial + b·axis)`.
#[derive(Clone, Copy)]
pub(super) struct Ring {
    pub(super) centre: Vec3,
    pub(super) axis: Vec3,
    pub(super) normal_axis: Vec3,
    pub(super) binormal: Vec3,
    pub(super) radius: f32,
    pub(super) normal_mix: Vec2,
}

/// The `u16` index of the next vertex; the body is far below 65,536 vertices by design.
pub(super) fn vertex_index(len: usize) -> u16 {
    u16::try_from(len).expect("the demo mesh fits 16-bit indices")
}

/// Vertex streams of the whole body in creature space, before skinning data.
#[derive(Default)]
pub(super) struct Surface {
    pub(super) positions: Vec<Vec3>,
    pub(super) normals: Vec<Vec3>,
    pub(super) tangents: Vec<Vec4>,
    pub(super) uvs: Vec<Vec2>,
    pub(super) indices: Vec<u16>,
    /// Index into the part list of each vertex (for its candidate joints).
    pub(super) part: Vec<usize>,
}

impl Surface {
    pub(super) fn push(
        &mut self,
        part: usize,
        position: Vec3,
        normal: Vec3,
        tangent: Vec3,
        uv: Vec2,
    ) {
        self.positions.push(position);
        self.normals.push(normal.normalize());
        // w = +1: bitangent = cross(normal, tangent) runs along the tube, the +V direction
        // (§3.7.2.1 "Overview", TANGENT).
        self.tangents.push(tangent.normalize().extend(1.0));
        self.uvs.push(uv);
        self.part.push(part);
    }

    pub(super) fn push_ring(&mut self, part: usize, ring: &Ring, v: f32) -> u16 {
        let first = vertex_index(self.positions.len());
        for k in 0..=RING_SEGMENTS {
            let theta = TAU * k as f32 / RING_SEGMENTS as f32;
            let (sin, cos) = theta.sin_cos();
            let radial = cos * ring.normal_axis + sin * ring.binormal;
            let normal = ring.normal_mix.x * radial + ring.normal_mix.y * ring.axis;
            let tangent = -sin * ring.normal_axis + cos * ring.binormal;
            let uv = Vec2::new(k as f32 / RING_SEGMENTS as f32, v);
            self.push(
                part,
                ring.centre + ring.radius * radial,
                normal,
                tangent,
                uv,
            );
        }
        first
    }

    /// Two counter-clockwise triangles per quad between consecutive rings (outward faces).
    pub(super) fn stitch(&mut self, a: u16, b: u16) {
        for k in 0..RING_SEGMENTS as u16 {
            let (a0, a1, b0, b1) = (a + k, a + k + 1, b + k, b + k + 1);
            self.indices.extend_from_slice(&[a0, a1, b0, a1, b1, b0]);
        }
    }

    /// Triangle fan from a pole vertex to a ring; `before` when the pole precedes the ring.
    pub(super) fn fan(&mut self, pole: u16, ring: u16, before: bool) {
        for k in 0..RING_SEGMENTS as u16 {
            let (r0, r1) = (ring + k, ring + k + 1);
            if before {
                self.indices.extend_from_slice(&[pole, r1, r0]);
            } else {
                self.indices.extend_from_slice(&[r0, r1, pole]);
            }
        }
    }
}

/// The rings of a part's tube body, parallel-transporting the frame along the curve.
pub(super) fn body_rings(def: &PartDef, breath: f32) -> Vec<Ring> {
    let points: Vec<Vec3> = def.points.iter().map(|p| p.0).collect();
    let radii: Vec<f32> = def.points.iter().map(|p| p.1).collect();
    let span = (points.len() - 1) as f32;
    let radius = |t: f32| {
        let bump = if def.breathes {
            breathe_bump(catmull_rom(&points, t).y)
        } else {
            0.0
        };
        radius_at(&radii, t) + breath * bump
    };
    let mut rings: Vec<Ring> = Vec::with_capacity(def.rings);
    for i in 0..def.rings {
        let t = span * i as f32 / (def.rings - 1) as f32;
        let h = (span / def.rings as f32) * 0.5;
        let (t0, t1) = ((t - h).max(0.0), (t + h).min(span));
        let (c0, c1) = (catmull_rom(&points, t0), catmull_rom(&points, t1));
        let axis = (c1 - c0).normalize();
        // dr/ds tilts the normal towards the thinner end of a cone (surface of revolution).
        let slope = (radius(t1) - radius(t0)) / c0.distance(c1);
        let reference = rings
            .last()
            .map_or_else(|| axis.any_orthonormal_vector(), |r| r.normal_axis);
        let normal_axis = (reference - axis * reference.dot(axis)).normalize();
        rings.push(Ring {
            centre: catmull_rom(&points, t),
            axis,
            normal_axis,
            binormal: axis.cross(normal_axis),
            radius: radius(t),
            normal_mix: Vec2::new(1.0, -slope),
        });
    }
    rings
}

/// A hemispherical cap ring at latitude `phi` beyond the end ring `end` (`sign` = -1 before
/// the first ring, +1 after the last).
pub(super) fn cap_ring(end: &Ring, phi: f32, sign: f32) -> Ring {
    let (sin, cos) = phi.sin_cos();
    Ring {
        centre: end.centre + end.axis * (sign * end.radius * sin),
        radius: end.radius * cos,
        normal_mix: Vec2::new(cos, sign * sin),
        ..*end
    }
}

/// Emits one part: start pole, start cap, body, end cap, end pole.
pub(super) fn emit_part(surface: &mut Surface, index: usize, def: &PartDef, breath: f32) {
    let body = body_rings(def, breath);
    let (first, last) = (body[0], body[body.len() - 1]);
    let latitude = |m: usize| FRAC_PI_2 * (1.0 - m as f32 / (CAP_RINGS + 1) as f32);
    let mut rings: Vec<Ring> = (1..=CAP_RINGS)
        .map(|m| cap_ring(&first, latitude(m), -1.0))
        .collect();
    rings.extend(body);
    rings.extend(
        (1..=CAP_RINGS)
            .rev()
            .map(|m| cap_ring(&last, latitude(m), 1.0)),
    );

    let v_step = 1.0 / (rings.len() + 1) as f32;
    let pole = |surface: &mut Surface, end: &Ring, sign: f32, v: f32| {
        let position = end.centre + end.axis * (sign * end.radius);
        let at = vertex_index(surface.positions.len());
        surface.push(
            index,
            position,
            sign * end.axis,
            end.normal_axis,
            Vec2::new(0.5, v),
        );
        at
    };
    let start_pole = pole(surface, &first, -1.0, 0.0);
    let mut previous = None;
    for (i, ring) in rings.iter().enumerate() {
        let at = surface.push_ring(index, ring, v_step * (i + 1) as f32);
        match previous {
            None => surface.fan(start_pole, at, true),
            Some(p) => surface.stitch(p, at),
        }
        previous = Some(at);
    }
    let end_pole = pole(surface, &last, 1.0, 1.0);
    surface.fan(end_pole, previous.expect("a part has rings"), false);
}

pub(super) fn build_surface(parts: &[PartDef], breath: f32) -> Surface {
    let mut surface = Surface::default();
    for (index, def) in parts.iter().enumerate() {
        emit_part(&mut surface, index, def, breath);
    }
    surface
}

/// Distance from `p` to the bone segment of joint `j`.
pub(super) fn bone_distance(rig: &Rig, j: usize, p: Vec3) -> f32 {
    let (a, b) = (rig.joints[j].head, rig.joints[j].tail);
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

/// Up to [`MAX_INFLUENCES`] (joint, weight) pairs for a vertex, heaviest first, summing to 1:
/// each candidate bone weighs `exp(-((d - d_min) / falloff)²)` with `d` its distance.
pub(super) fn influences(rig: &Rig, candidates: &[usize], p: Vec3) -> Vec<(usize, f32)> {
    let distances: Vec<(usize, f32)> = candidates
        .iter()
        .map(|&j| (j, bone_distance(rig, j, p)))
        .collect();
    let nearest = distances.iter().map(|d| d.1).fold(f32::INFINITY, f32::min);
    let mut weights: Vec<(usize, f32)> = distances
        .into_iter()
        .map(|(j, d)| (j, (-((d - nearest) / INFLUENCE_FALLOFF).powi(2)).exp()))
        .filter(|&(_, w)| w >= MIN_INFLUENCE)
        .collect();
    weights.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    weights.truncate(MAX_INFLUENCES);
    let total: f32 = weights.iter().map(|w| w.1).sum();
    for w in &mut weights {
        w.1 /= total;
    }
    // Put the rounding residue on the heaviest weight so the f32 sum is 1 (§3.7.3.3).
    let rest: f32 = weights[1..].iter().map(|w| w.1).sum();
    weights[0].1 = 1.0 - rest;
    weights
}

/// Everything the mesh primitive stores, in world space (the rest pose).
pub(super) struct MeshData {
    pub(super) positions: Vec<Vec3>,
    pub(super) normals: Vec<Vec3>,
    pub(super) tangents: Vec<Vec4>,
    pub(super) uvs: Vec<Vec2>,
    pub(super) indices: Vec<u16>,
    pub(super) joints: [Vec<[u8; 4]>; 2],
    pub(super) weights: [Vec<[f32; 4]>; 2],
    pub(super) breathe_positions: Vec<Vec3>,
    pub(super) breathe_normals: Vec<Vec3>,
}

pub(super) fn build_mesh(rig: &Rig) -> MeshData {
    let parts = body_parts(rig);
    let rest = build_surface(&parts, 0.0);
    let breathing = build_surface(&parts, 1.0);
    let to_world = root_matrix();
    let rotate = root_rotation();
    let mut joints = [Vec::new(), Vec::new()];
    let mut weights = [Vec::new(), Vec::new()];
    for (p, &part) in rest.positions.iter().zip(&rest.part) {
        let mut slots = [[0u8; 4]; 2];
        let mut values = [[0f32; 4]; 2];
        for (i, (j, w)) in influences(rig, &parts[part].influences, *p)
            .into_iter()
            .enumerate()
        {
            slots[i / 4][i % 4] = j as u8;
            values[i / 4][i % 4] = w;
        }
        for set in 0..2 {
            joints[set].push(slots[set]);
            weights[set].push(values[set]);
        }
    }
    let delta = |a: &[Vec3], b: &[Vec3]| -> Vec<Vec3> {
        a.iter()
            .zip(b)
            .map(|(after, before)| rotate * (*after - *before))
            .collect()
    };
    MeshData {
        positions: rest
            .positions
            .iter()
            .map(|&p| to_world.transform_point3(p))
            .collect(),
        normals: rest
            .normals
            .iter()
            .map(|&n| (rotate * n).normalize())
            .collect(),
        tangents: rest
            .tangents
            .iter()
            .map(|t| (rotate * t.truncate()).normalize().extend(t.w))
            .collect(),
        uvs: rest.uvs,
        indices: rest.indices,
        joints,
        weights,
        breathe_positions: delta(&breathing.positions, &rest.positions),
        breathe_normals: delta(&breathing.normals, &rest.normals),
    }
}

// ---------------------------------------------------------------------------------------------
// Binary buffer and accessors.
