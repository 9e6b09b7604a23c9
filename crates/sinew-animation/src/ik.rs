//! Inverse kinematics in model space: [`TwoBoneIk`] (hip–knee–ankle, shoulder–elbow–wrist)
//! and [`AimIk`] (a chain of joints turning toward a target), and [`solve_ik`], the ECS step
//! that runs them between transform propagation and skinning.
//!
//! The jobs work like the others: plain values in (joint positions and orientations in one
//! space, the "model space" — for the ECS step, world space), [`TwoBoneIk::validate`] /
//! [`AimIk::validate`], then `run`, which returns **corrections**: model-space rotations, each
//! about a joint's position, that turn that joint and everything below it. A correction is
//! applied to a joint's subtree by left-multiplying each global matrix by
//! `T(p) · R · T(−p)` ([`apply_correction`]), which is exact for any hierarchy because the
//! correction is rigid; so after a solve only the chain's subtree is updated, not the whole
//! hierarchy propagated again.

use glam::{Mat4, Quat, Vec3, Vec3A, Vec4};
use hecs::{Entity, World};
use sinew_scene::{Affine3x4, Children, GlobalTransform};

/// Why an IK solve was refused (the pose is then left as it was).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target, pole or a joint position or orientation is NaN or infinite.
    #[error("IK input is not finite: {0}")]
    NotFinite(&'static str),
    /// Two consecutive joints are at the same place: the bone has no direction.
    #[error("IK chain bone {0} has zero length")]
    ZeroLengthBone(usize),
    /// An aim axis is zero.
    #[error("IK {0} axis is zero")]
    ZeroAxis(&'static str),
    /// A joint entity of a constraint has no `GlobalTransform` (or does not exist).
    #[error("IK joint entity has no GlobalTransform")]
    MissingJoint,
}

/// Bones shorter than this (in model-space units) count as zero length.
const MIN_BONE: f32 = 1e-6;

/// Two-bone IK: turns the start joint (hip, shoulder) and the middle joint (knee, elbow) so
/// that the end joint (ankle, wrist) reaches `target`, bending in the plane that contains
/// `pole`.
///
/// ```
/// use glam::{Quat, Vec3};
/// use sinew_animation::ik::TwoBoneIk;
///
/// // A straight arm along +X, 1 + 1 long; reach for (1, 1, 0) bending the elbow toward +Y.
/// let ik = TwoBoneIk {
///     start: Vec3::ZERO,
///     mid: Vec3::X,
///     end: Vec3::new(2.0, 0.0, 0.0),
///     target: Vec3::new(1.0, 1.0, 0.0),
///     pole: Vec3::Y,
///     weight: 1.0,
///     soften: 1.0,
/// };
/// let out = ik.run()?;
/// assert!(out.reached);
/// assert!(out.end.abs_diff_eq(Vec3::new(1.0, 1.0, 0.0), 1e-5));
/// assert!(out.mid.abs_diff_eq(Vec3::Y, 1e-5));
/// # Ok::<(), sinew_animation::ik::IkError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBoneIk {
    /// Model-space position of the start joint.
    pub start: Vec3,
    /// Model-space position of the middle joint.
    pub mid: Vec3,
    /// Model-space position of the end joint.
    pub end: Vec3,
    /// Where the end joint should be.
    pub target: Vec3,
    /// A model-space direction the middle joint should bend toward (for a knee: forward).
    /// When it is parallel to the start→target line, the current bend direction is kept.
    pub pole: Vec3,
    /// How much of the correction to apply, 0..1.
    pub weight: f32,
    /// 0..1: at full extension the chain approaches the target softly from this fraction of
    /// its length on (soft IK, which avoids the snap of a knee locking straight); 1 is off.
    pub soften: f32,
}

/// What [`TwoBoneIk::run`] computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBoneIkOutput {
    /// Model-space rotation about the start joint's position: turns the start joint's subtree.
    pub start_correction: Quat,
    /// Model-space rotation about the middle joint's new position, applied after
    /// `start_correction`: turns the middle joint's subtree.
    pub mid_correction: Quat,
    /// The middle joint's new position.
    pub mid: Vec3,
    /// The end joint's new position.
    pub end: Vec3,
    /// Whether the (unweighted, unsoftened) target is within reach.
    pub reached: bool,
}

/// The shortest rotation taking direction `from` to direction `to` (both non-zero); for
/// opposite directions, a half turn about an axis perpendicular to `from`.
fn arc(from: Vec3, to: Vec3) -> Quat {
    Quat::from_rotation_arc(from.normalize(), to.normalize())
}

/// `q` scaled by `weight` from the identity: normalized lerp on the shorter arc (exact at
/// 0 and 1, monotonic between, and far cheaper than slerp's trigonometry).
fn weighted(q: Quat, weight: f32) -> Quat {
    if weight >= 1.0 {
        return q;
    }
    // glam's `Quat::lerp` takes the shorter arc and normalizes.
    Quat::IDENTITY.lerp(q, weight.max(0.0))
}

/// The shortest arc turning direction `from` toward direction `to`, neither of them
/// normalized, as a quaternion of arbitrary length: `(from × to, |from| |to| + from · to)`,
/// which is `2 |from| |to| cos(θ/2)` times the unit `(sin(θ/2) n, cos(θ/2))` by the
/// half-angle identities, so it needs no normalization of its inputs and none here (one
/// normalization of whatever it ends up multiplied into is enough). For opposite directions,
/// a half turn about an axis perpendicular to `from`; `None` where either is zero (or the
/// product of their lengths is not a normal number: below about 1e-38, or infinite).
fn arc_unnormalized(from: Vec3A, to: Vec3A) -> Option<Quat> {
    // Two square roots rather than one of the product: they run side by side, and the
    // product of the squares would overflow an order of magnitude sooner.
    let lengths = from.length() * to.length();
    if !lengths.is_normal() {
        return None;
    }
    let w = lengths + from.dot(to);
    // The threshold of glam's `Quat::from_rotation_arc`: `1 + cos θ` within two ulps of 0.
    if w <= 2.0 * f32::EPSILON * lengths {
        return Some(Quat::from_vec4(from.any_orthogonal_vector().extend(0.0)));
    }
    Some(Quat::from_vec4(from.cross(to).extend(w)))
}

/// The rotation about `axis` that turns `from` onto `to`, all three non-normalized and `from`,
/// `to` perpendicular to `axis`, as a quaternion of arbitrary length: the shortest arc between
/// them (whose axis is `±axis`), or a half turn about `axis` itself where they are opposite
/// (where the shortest arc's axis is any perpendicular); `None` where `from` or `to` is zero
/// (or, as in [`arc_unnormalized`], the product of their lengths is not a normal number).
/// No trigonometry: the half-angle form of [`arc_unnormalized`].
fn twist_unnormalized(axis: Vec3A, from: Vec3A, to: Vec3A) -> Option<Quat> {
    let lengths = from.length() * to.length();
    if !lengths.is_normal() {
        return None;
    }
    let w = lengths + from.dot(to);
    if w <= 1e-6 * lengths {
        return Some(Quat::from_vec4(axis.extend(0.0)));
    }
    Some(Quat::from_vec4(from.cross(to).extend(w)))
}

/// `q v q*` for a quaternion `q` of any length: `|q|²` times `v` turned by `q`'s rotation (the
/// Hamilton product expanded, `u` the vector part: `(w² − u·u) v + 2 (u·v) u + 2 w (u × v)`).
fn sandwich(q: Quat, v: Vec3A) -> Vec3A {
    let u = Vec3A::from_vec4(Vec4::from(q));
    let w = q.w;
    v * (w * w - u.dot(u)) + u * (2.0 * u.dot(v)) + u.cross(v) * (2.0 * w)
}

/// `v`, scaled to unit length where its length lies outside `1e-4..=1e4`. Only the directions
/// of the aim's vectors matter; the last joint's unnormalized turn is a product of four of
/// these lengths and its normalization squares it, which stays far from overflow and underflow
/// with them in this range, and the usual unit axes and targets at up to 10 km (or 100 m in
/// centimetres) skip the division.
fn moderate(v: Vec3A) -> Vec3A {
    let squared = v.length_squared();
    if (1e-8..=1e8).contains(&squared) {
        v
    } else {
        v.normalize_or_zero()
    }
}

/// A unit vector perpendicular to `v` (non-zero).
fn perpendicular(v: Vec3) -> Vec3 {
    v.any_orthonormal_vector()
}

impl TwoBoneIk {
    /// Checks the inputs: all finite, neither bone of zero length.
    pub fn validate(&self) -> Result<(), IkError> {
        if !self.target.is_finite() {
            return Err(IkError::NotFinite("target"));
        }
        if !self.pole.is_finite() || !self.weight.is_finite() || !self.soften.is_finite() {
            return Err(IkError::NotFinite("pole, weight or soften"));
        }
        if !(self.start.is_finite() && self.mid.is_finite() && self.end.is_finite()) {
            return Err(IkError::NotFinite("joint position"));
        }
        if self.start.distance(self.mid) < MIN_BONE {
            return Err(IkError::ZeroLengthBone(0));
        }
        if self.mid.distance(self.end) < MIN_BONE {
            return Err(IkError::ZeroLengthBone(1));
        }
        Ok(())
    }

    /// Solves. An unreachable target gives the fully extended chain pointing at it.
    pub fn run(&self) -> Result<TwoBoneIkOutput, IkError> {
        self.validate()?;
        let (a, b, c) = (self.start, self.mid, self.end);
        let l1 = a.distance(b);
        let l2 = b.distance(c);
        let to_target = self.target - a;
        let mut d = to_target.length();
        // Direction to the target; a target on the start joint keeps the current direction.
        let u = if d > MIN_BONE {
            to_target / d
        } else {
            (c - a).try_normalize().unwrap_or((b - a) / l1)
        };
        let reached = d <= l1 + l2 && d >= (l1 - l2).abs();
        let total = l1 + l2;
        // Soft IK: past `soften · total` the reach approaches `total` exponentially.
        let soft_start = self.soften.clamp(0.0, 1.0) * total;
        let soft_range = total - soft_start;
        if soft_range > 0.0 && d > soft_start {
            d = soft_start + soft_range * (1.0 - (-(d - soft_start) / soft_range).exp());
        }
        let d = d.clamp((l1 - l2).abs(), total);
        // The bend plane: spanned by u and the pole's part perpendicular to u (else the
        // current middle joint's, else any).
        let off_axis = |v: Vec3| (v - u * v.dot(u)).try_normalize();
        let v = off_axis(self.pole)
            .or_else(|| off_axis(b - a))
            .unwrap_or_else(|| perpendicular(u));
        // Law of cosines: the angle at the start joint between u and the upper bone.
        let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d.max(MIN_BONE))).clamp(-1.0, 1.0);
        let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
        let new_mid = a + l1 * (cos_a * u + sin_a * v);
        let new_end = a + d * u;
        let start_full = arc(b - a, new_mid - a);
        let start_correction = weighted(start_full, self.weight);
        // After the start correction, the lower bone turns about the middle joint.
        let mid_moved = a + start_correction * (b - a);
        let end_moved = a + start_correction * (c - a);
        let mid_full = arc(end_moved - mid_moved, new_end - new_mid);
        let mid_correction = weighted(mid_full, self.weight);
        let end = mid_moved + mid_correction * (end_moved - mid_moved);
        Ok(TwoBoneIkOutput {
            start_correction,
            mid_correction,
            mid: mid_moved,
            end,
            reached,
        })
    }
}

/// One joint of an [`AimIk`] chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AimJoint {
    /// Model-space position.
    pub position: Vec3,
    /// Model-space orientation.
    pub rotation: Quat,
    /// How much of its turn this joint takes, 0..1 (e.g. 0.3 for the spine, 1 for the head).
    pub weight: f32,
}

/// Aim (look-at) IK: joints from the base of a chain to its end (spine, neck, head) each
/// turn, by its weight, so that the end joint's `forward` axis points at `target`; the end
/// joint is then twisted about it so that its `up` axis leans toward `pole`.
///
/// Each joint in turn rotates about its own position by the shortest arc that brings the
/// point ahead of the end joint, at the target's distance, onto the target (for the end joint
/// itself this is exactly "forward points at the target"); its weight scales that rotation,
/// and the joints after it move with it. With the last weight 1, the end aims exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct AimIk {
    /// The aim target, model space.
    pub target: Vec3,
    /// The end joint's aiming axis in its own space (e.g. `Vec3::Z` for a head looking +Z).
    pub forward: Vec3,
    /// The end joint's up axis in its own space.
    pub up: Vec3,
    /// Model-space direction the end joint's up axis should lean toward (e.g. `Vec3::Y`);
    /// zero: no twist.
    pub pole: Vec3,
}

impl AimIk {
    /// Checks the inputs: finite, non-zero axes, at least one joint.
    pub fn validate(&self, chain: &[AimJoint]) -> Result<(), IkError> {
        // A sum of finite numbers is finite unless it overflows, and NaN and ±∞ carry through
        // addition; so one test of the sum of all inputs passes the usual case, and only
        // where it fails do the checks below name the culprit (or find the sum overflowed).
        let axes = (self.target + self.forward + self.up + self.pole).extend(0.0);
        let sum = chain.iter().fold(axes, |sum, j| {
            sum + Vec4::from(j.rotation) + j.position.extend(j.weight)
        });
        if !sum.is_finite() {
            self.find_not_finite(chain)?;
        }
        if self.forward.length_squared() == 0.0 {
            return Err(IkError::ZeroAxis("forward"));
        }
        if self.up.length_squared() == 0.0 {
            return Err(IkError::ZeroAxis("up"));
        }
        Ok(())
    }

    /// The input that is not finite, if any.
    #[cold]
    fn find_not_finite(&self, chain: &[AimJoint]) -> Result<(), IkError> {
        if !self.target.is_finite() {
            return Err(IkError::NotFinite("target"));
        }
        if !(self.forward.is_finite() && self.up.is_finite() && self.pole.is_finite()) {
            return Err(IkError::NotFinite("axis or pole"));
        }
        if chain
            .iter()
            .any(|j| !j.position.is_finite() || !j.rotation.is_finite() || !j.weight.is_finite())
        {
            return Err(IkError::NotFinite("joint"));
        }
        Ok(())
    }

    /// Solves: writes each joint's model-space correction (about its position at the time it
    /// turns; apply them in chain order, see [`apply_correction`]) into `corrections`, which
    /// must be as long as `chain`. `chain` is updated to the corrected positions and
    /// orientations.
    pub fn run(&self, chain: &mut [AimJoint], corrections: &mut [Quat]) -> Result<(), IkError> {
        self.validate(chain)?;
        if corrections.len() < chain.len() {
            return Err(IkError::NotFinite(
                "corrections slice shorter than the chain",
            ));
        }
        let Some(last) = chain.len().checked_sub(1) else {
            return Ok(());
        };
        let target = Vec3A::from(self.target);
        if last > 0 {
            // The joints above the last turn the point `reach` ahead of it, which needs the
            // forward axis of unit length.
            let forward = Vec3A::from(self.forward).normalize();
            for k in 0..last {
                let end = chain[last];
                let end_position = Vec3A::from(end.position);
                let reach = end_position.distance(target).max(MIN_BONE);
                let position = Vec3A::from(chain[k].position);
                let ahead = end_position + (end.rotation * forward) * reach - position;
                let turn = arc_unnormalized(ahead, target - position)
                    .map_or(Quat::IDENTITY, Quat::normalize);
                let turn = weighted(turn, chain[k].weight.clamp(0.0, 1.0));
                corrections[k] = turn;
                // The joint turns about itself; the joints below it about it. The products of
                // unit quaternions stay unit to rounding, so they are not normalized again.
                chain[k].rotation = turn * chain[k].rotation;
                for j in &mut chain[k + 1..] {
                    let offset = Vec3A::from(j.position) - position;
                    j.position = Vec3::from(position + turn * offset);
                    j.rotation = turn * j.rotation;
                }
            }
        }
        // The last joint turns its own forward axis onto the target, then twists about the
        // target direction so that its up axis leans toward the pole. Both turns are kept
        // unnormalized (see `arc_unnormalized`) and their product is normalized once; only
        // directions enter them, so the vectors are first brought to a moderate length.
        let joint = chain[last];
        let forward = moderate(Vec3A::from(self.forward));
        let to_target = moderate(target - Vec3A::from(joint.position));
        let forward_now = joint.rotation * forward;
        let arc = arc_unnormalized(forward_now, to_target);
        let mut turn = arc.unwrap_or(Quat::IDENTITY);
        let pole = moderate(Vec3A::from(self.pole));
        if pole.length_squared() > 0.0 {
            // The turned forward axis: along the target, or where it was if it did not turn.
            let axis = if arc.is_some() {
                to_target
            } else {
                forward_now
            };
            // The turned up axis, of the length of `up` (the division runs beside the product).
            let up = sandwich(turn, joint.rotation * moderate(Vec3A::from(self.up)))
                * (1.0 / turn.length_squared());
            // The parts of the turned up axis and of the pole perpendicular to that axis.
            let inverse = 1.0 / axis.length_squared();
            let flat = |v: Vec3A| v - axis * (v.dot(axis) * inverse);
            if let Some(twist) = twist_unnormalized(axis, flat(up), flat(pole)) {
                turn = twist * turn;
            }
        }
        let turn = weighted(turn.normalize(), joint.weight.clamp(0.0, 1.0));
        corrections[last] = turn;
        chain[last].rotation = turn * joint.rotation;
        Ok(())
    }
}

/// Turns `global` (a model-space matrix) by the model-space rotation `correction` about
/// `pivot`: `T(pivot) · R · T(−pivot) · global`.
pub fn apply_correction(global: &Affine3x4, correction: Quat, pivot: Vec3) -> Affine3x4 {
    let delta = Mat4::from_translation(pivot)
        * Mat4::from_quat(correction)
        * Mat4::from_translation(-pivot);
    Affine3x4::from_mat4(delta * global.to_mat4())
}

/// A two-bone IK constraint for [`solve_ik`], on any entity: joints, target and pole in world
/// space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBoneIkConstraint {
    /// Start joint entity (hip, shoulder).
    pub start: Entity,
    /// Middle joint entity (knee, elbow).
    pub mid: Entity,
    /// End joint entity (ankle, wrist).
    pub end: Entity,
    /// World-space target of the end joint.
    pub target: Vec3,
    /// World-space direction to bend the middle joint toward.
    pub pole: Vec3,
    /// 0..1.
    pub weight: f32,
    /// See [`TwoBoneIk::soften`].
    pub soften: f32,
}

/// An aim IK constraint for [`solve_ik`]: joints from the chain's base to its end, each with
/// its weight; target and pole in world space, axes in the end joint's space.
#[derive(Clone, Debug, PartialEq)]
pub struct AimIkConstraint {
    /// (joint entity, weight), base first.
    pub chain: Vec<(Entity, f32)>,
    /// See [`AimIk`].
    pub aim: AimIk,
}

/// The result of the last [`solve_ik`] for a constraint's entity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IkStatus {
    /// The last solve's error, if it was refused (the pose was left as it was).
    pub error: Option<IkError>,
    /// Two-bone: whether the target was within reach.
    pub reached: bool,
}

/// The IK step: runs every [`TwoBoneIkConstraint`] and [`AimIkConstraint`] in `world` on the
/// joints' `GlobalTransform`s and writes the corrected `GlobalTransform`s of the joints and
/// all their descendants (through `Children`). Returns the constraints refused and why (their
/// joints are left as they were).
///
/// * **Reads**: the constraints; `GlobalTransform` and `Children` of the joints and below.
/// * **Writes**: `GlobalTransform` of the chains' joints and their descendants; the
///   [`IkStatus`] of a constraint entity that has one. Not `Transform`: the next frame's
///   animation sets the local pose again.
///
/// Run it **after transform propagation and before skinning**: it needs the frame's world
/// matrices and skinning reads its result. Constraints run in the world's query order; a
/// chain below another's joints sees the other's correction if it runs later.
pub fn solve_ik(world: &mut World) -> Vec<(Entity, IkError)> {
    let mut refused = Vec::new();
    let two_bone: Vec<(Entity, TwoBoneIkConstraint)> = world
        .query::<(Entity, &TwoBoneIkConstraint)>()
        .iter()
        .map(|(e, c)| (e, *c))
        .collect();
    let aims: Vec<(Entity, AimIkConstraint)> = world
        .query::<(Entity, &AimIkConstraint)>()
        .iter()
        .map(|(e, c)| (e, c.clone()))
        .collect();
    let global = |world: &World, e: Entity| world.get::<&GlobalTransform>(e).ok().map(|g| g.0);
    let mut stack = Vec::new();
    for (owner, c) in two_bone {
        let result = (|| {
            let (Some(s), Some(m), Some(e)) = (
                global(world, c.start),
                global(world, c.mid),
                global(world, c.end),
            ) else {
                return Err(IkError::MissingJoint);
            };
            let ik = TwoBoneIk {
                start: s.translation(),
                mid: m.translation(),
                end: e.translation(),
                target: c.target,
                pole: c.pole,
                weight: c.weight,
                soften: c.soften,
            };
            let out = ik.run()?;
            turn_subtree(world, c.start, out.start_correction, ik.start, &mut stack);
            turn_subtree(world, c.mid, out.mid_correction, out.mid, &mut stack);
            Ok(out.reached)
        })();
        report(world, owner, &result, &mut refused);
    }
    let mut joints = Vec::new();
    let mut corrections = Vec::new();
    for (owner, c) in aims {
        let result = (|| {
            joints.clear();
            for &(e, weight) in &c.chain {
                let g = global(world, e).ok_or(IkError::MissingJoint)?;
                let (_, rotation, position) = g.to_mat4().to_scale_rotation_translation();
                joints.push(AimJoint {
                    position,
                    rotation,
                    weight,
                });
            }
            let before: Vec<Vec3> = joints.iter().map(|j| j.position).collect();
            corrections.clear();
            corrections.resize(joints.len(), Quat::IDENTITY);
            c.aim.run(&mut joints, &mut corrections)?;
            // Each correction turned the joints at and after it about the joint's position at
            // that moment: replay them in order on the world matrices.
            let mut pivots = before;
            for k in 0..joints.len() {
                let (turn, pivot) = (corrections[k], pivots[k]);
                turn_subtree(world, c.chain[k].0, turn, pivot, &mut stack);
                for p in &mut pivots[k..] {
                    *p = pivot + turn * (*p - pivot);
                }
            }
            Ok(true)
        })();
        report(world, owner, &result, &mut refused);
    }
    refused
}

fn report(
    world: &mut World,
    owner: Entity,
    result: &Result<bool, IkError>,
    refused: &mut Vec<(Entity, IkError)>,
) {
    let status = match *result {
        Ok(reached) => IkStatus {
            error: None,
            reached,
        },
        Err(e) => {
            refused.push((owner, e));
            IkStatus {
                error: Some(e),
                reached: false,
            }
        }
    };
    if let Ok(mut s) = world.get::<&mut IkStatus>(owner) {
        *s = status;
    }
}

/// Applies `correction` about `pivot` to `root`'s `GlobalTransform` and every descendant's.
fn turn_subtree(
    world: &mut World,
    root: Entity,
    correction: Quat,
    pivot: Vec3,
    stack: &mut Vec<Entity>,
) {
    if correction == Quat::IDENTITY {
        return;
    }
    stack.clear();
    stack.push(root);
    // A malformed hierarchy (a cycle through `Children`) must not loop forever.
    let mut budget = world.len() as usize + 1;
    while let Some(e) = stack.pop() {
        if budget == 0 {
            break;
        }
        budget -= 1;
        if let Ok(mut g) = world.get::<&mut GlobalTransform>(e) {
            g.0 = apply_correction(&g.0, correction, pivot);
        }
        if let Ok(children) = world.get::<&Children>(e) {
            stack.extend(children.0.iter().copied());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm(target: Vec3) -> TwoBoneIk {
        TwoBoneIk {
            start: Vec3::ZERO,
            mid: Vec3::new(0.0, -2.0, 0.0),
            end: Vec3::new(0.0, -3.0, 0.0),
            target,
            pole: Vec3::Z,
            weight: 1.0,
            soften: 1.0,
        }
    }

    #[test]
    fn the_twist_between_two_perpendiculars_is_the_turn_about_the_axis() {
        // Against the angle form: atan2 of the turn, then an axis-angle rotation; half turns
        // (opposite vectors) included.
        let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
        let from = axis.any_orthonormal_vector();
        for step in 0..=16 {
            let angle = -std::f32::consts::PI + step as f32 * std::f32::consts::TAU / 16.0;
            let to = Quat::from_axis_angle(axis, angle) * from;
            // Lengths of no consequence: the turn is the normalized quaternion.
            let q = twist_unnormalized((axis * 3.0).into(), (from * 0.5).into(), (to * 2.0).into())
                .unwrap()
                .normalize();
            assert!((q * from).distance(to) < 1e-5, "{angle}: {q:?}");
            assert!((q * axis).distance(axis) < 1e-5, "{angle}: about the axis");
            let want = Quat::from_axis_angle(axis, angle);
            assert!(q.dot(want).abs() > 1.0 - 1e-5, "{angle}: {q:?} {want:?}");
        }
    }

    #[test]
    fn reachable_target_is_reached_with_bones_kept_and_bend_toward_the_pole() {
        // Upper bone 2, lower bone 1; target at distance 2.5 straight down-forward.
        let target = Vec3::new(0.0, -1.5, 2.0);
        let ik = arm(target);
        let out = ik.run().unwrap();
        assert!(out.reached);
        assert!(out.end.abs_diff_eq(target, 1e-5), "{}", out.end);
        assert!((out.mid.length() - 2.0).abs() < 1e-5);
        assert!((out.mid.distance(out.end) - 1.0).abs() < 1e-5);
        // Law of cosines at the start: cos α = (4 + 6.25 − 1) / (2 · 2 · 2.5) = 0.925.
        let u = target.normalize();
        let cos_a = out.mid.normalize().dot(u);
        assert!((cos_a - 0.925).abs() < 1e-5, "{cos_a}");
        // The knee bends toward +Z (the pole side of the start→target line).
        let off = out.mid - u * out.mid.dot(u);
        assert!(off.dot(Vec3::Z) > 0.0, "{off}");
        // The corrections reproduce the positions.
        let mid = out.start_correction * ik.mid;
        assert!(mid.abs_diff_eq(out.mid, 1e-5));
        let end = out.mid + out.mid_correction * (out.start_correction * ik.end - mid);
        assert!(end.abs_diff_eq(out.end, 1e-5));
    }

    #[test]
    fn unreachable_target_gives_the_extended_chain_pointing_at_it() {
        let target = Vec3::new(10.0, 0.0, 0.0);
        let out = arm(target).run().unwrap();
        assert!(!out.reached);
        assert!(
            out.end.abs_diff_eq(Vec3::new(3.0, 0.0, 0.0), 1e-5),
            "{}",
            out.end
        );
        assert!(
            out.mid.abs_diff_eq(Vec3::new(2.0, 0.0, 0.0), 1e-4),
            "{}",
            out.mid
        );
        // Too close (inside |l1 − l2| = 1): as folded as the bones allow, toward the target.
        let out = arm(Vec3::new(0.0, 0.0, 0.5)).run().unwrap();
        assert!(!out.reached);
        assert!(
            out.end.abs_diff_eq(Vec3::new(0.0, 0.0, 1.0), 1e-4),
            "{}",
            out.end
        );
    }

    #[test]
    fn weight_and_soften() {
        let target = Vec3::new(0.0, -1.5, 2.0);
        let none = TwoBoneIk {
            weight: 0.0,
            ..arm(target)
        };
        let out = none.run().unwrap();
        assert_eq!(out.start_correction, Quat::IDENTITY);
        assert!(out.end.abs_diff_eq(Vec3::new(0.0, -3.0, 0.0), 1e-6));
        // Soft from half the length (1.5): a target at exactly full reach (3) lands at
        // 1.5 + 1.5 · (1 − e^-1).
        let soft = TwoBoneIk {
            soften: 0.5,
            ..arm(Vec3::new(3.0, 0.0, 0.0))
        };
        let out = soft.run().unwrap();
        let want = 1.5 + 1.5 * (1.0 - (-1.0f32).exp());
        assert!((out.end.length() - want).abs() < 1e-4, "{}", out.end);
    }

    #[test]
    fn bad_input_is_refused() {
        assert_eq!(
            arm(Vec3::new(f32::NAN, 0.0, 0.0)).run(),
            Err(IkError::NotFinite("target"))
        );
        let zero = TwoBoneIk {
            mid: Vec3::ZERO,
            ..arm(Vec3::X)
        };
        assert_eq!(zero.run(), Err(IkError::ZeroLengthBone(0)));
        let zero = TwoBoneIk {
            end: Vec3::new(0.0, -2.0, 0.0),
            ..arm(Vec3::X)
        };
        assert_eq!(zero.run(), Err(IkError::ZeroLengthBone(1)));
        let aim = AimIk {
            target: Vec3::NAN,
            forward: Vec3::Z,
            up: Vec3::Y,
            pole: Vec3::Y,
        };
        let mut chain = [AimJoint {
            position: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            weight: 1.0,
        }];
        let before = chain;
        assert!(aim.run(&mut chain, &mut [Quat::IDENTITY]).is_err());
        assert_eq!(chain, before);
    }

    #[test]
    fn aim_points_the_end_joint_at_the_target_with_weights_spread() {
        // A neck at the origin and a head 1 above, both looking +Z; target to the right.
        let mut chain = [
            AimJoint {
                position: Vec3::ZERO,
                rotation: Quat::IDENTITY,
                weight: 0.5,
            },
            AimJoint {
                position: Vec3::Y,
                rotation: Quat::IDENTITY,
                weight: 1.0,
            },
        ];
        let aim = AimIk {
            target: Vec3::new(5.0, 1.0, 0.0),
            forward: Vec3::Z,
            up: Vec3::Y,
            pole: Vec3::Y,
        };
        let mut corrections = [Quat::IDENTITY; 2];
        aim.run(&mut chain, &mut corrections).unwrap();
        let head = chain[1];
        let looking = head.rotation * Vec3::Z;
        let want = (aim.target - head.position).normalize();
        assert!(looking.abs_diff_eq(want, 1e-5), "{looking} vs {want}");
        // Up leans toward the pole as far as the aim allows: it lies in the plane of the
        // forward axis and the pole, on the pole's side.
        let up = head.rotation * Vec3::Y;
        assert!(up.dot(looking.cross(Vec3::Y)).abs() < 1e-4, "{up}");
        assert!(up.dot(Vec3::Y) > 0.99, "{up}");
        // The neck took a share: it turned, but less than the full 90°.
        let neck_angle = corrections[0].angle_between(Quat::IDENTITY);
        assert!(neck_angle > 0.1 && neck_angle < std::f32::consts::FRAC_PI_2);
        // The head stays 1 from the neck.
        assert!((head.position.distance(chain[0].position) - 1.0).abs() < 1e-5);
    }

    /// One joint at `position` with orientation `rotation`, aimed by `aim`: its correction.
    fn aim_one(aim: &AimIk, position: Vec3, rotation: Quat) -> (Quat, AimJoint) {
        let mut chain = [AimJoint {
            position,
            rotation,
            weight: 1.0,
        }];
        let mut correction = [Quat::IDENTITY];
        aim.run(&mut chain, &mut correction).unwrap();
        (correction[0], chain[0])
    }

    #[test]
    fn the_aim_depends_on_directions_only_at_any_length_and_distance() {
        // The last joint's turns are products of unnormalized vectors: axes of any length and
        // targets from a micrometre to 10^15 away must give the rotation of unit axes.
        let position = Vec3::new(0.2, 1.6, -0.1);
        let rotation = Quat::from_euler(glam::EulerRot::YXZ, 0.7, -0.3, 0.2);
        let direction = Vec3::new(0.6, 0.3, -0.74).normalize();
        let unit = AimIk {
            target: position + direction,
            forward: Vec3::Z,
            up: Vec3::Y,
            pole: Vec3::new(0.1, 1.0, 0.2).normalize(),
        };
        for distance in [1e-6, 1e-4, 1e-3, 1.0, 1e3, 1e4, 2e4, 1e6, 1e9, 1e15] {
            let target = position + direction * distance;
            let unit = AimIk { target, ..unit };
            let (want, joint) = aim_one(&unit, position, rotation);
            // Forward points at the target (as rounded to f32); up lies in the plane of
            // forward and the pole, on the pole's side.
            let looking = joint.rotation * Vec3::Z;
            let direction = (target - position).normalize();
            assert!(
                looking.abs_diff_eq(direction, 1e-6),
                "{distance}: {looking}"
            );
            let up = joint.rotation * Vec3::Y;
            assert!(
                up.dot(looking.cross(unit.pole)).abs() < 1e-6,
                "{distance}: {up}"
            );
            assert!(up.dot(unit.pole) > 0.0, "{distance}: {up}");
            for scale in [1e-5, 2e-4, 0.5, 1.0, 40.0, 1e4, 1e7] {
                let aim = AimIk {
                    target,
                    forward: unit.forward * scale,
                    up: unit.up / scale,
                    pole: unit.pole * scale * 3.0,
                };
                let (got, _) = aim_one(&aim, position, rotation);
                assert!(
                    got.dot(want).abs() > 1.0 - 1e-6,
                    "distance {distance}, scale {scale}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn aim_at_a_target_behind_turns_half_way_round_and_at_the_joint_not_at_all() {
        let aim = AimIk {
            target: Vec3::new(0.0, 1.0, -4.0),
            forward: Vec3::Z,
            up: Vec3::Y,
            pole: Vec3::Y,
        };
        let (turn, joint) = aim_one(&aim, Vec3::Y, Quat::IDENTITY);
        assert!((turn * Vec3::Z).abs_diff_eq(-Vec3::Z, 1e-6), "{turn}");
        // The half turn is about an axis that keeps up toward the pole.
        assert!(
            (joint.rotation * Vec3::Y).abs_diff_eq(Vec3::Y, 1e-6),
            "{turn}"
        );
        // A target on the joint: no direction to aim at, so only the twist toward the pole.
        let on = AimIk {
            target: Vec3::Y,
            pole: Vec3::X,
            ..aim
        };
        let (turn, _) = aim_one(&on, Vec3::Y, Quat::IDENTITY);
        assert!((turn * Vec3::Z).abs_diff_eq(Vec3::Z, 1e-6), "{turn}");
        assert!((turn * Vec3::Y).abs_diff_eq(Vec3::X, 1e-6), "{turn}");
        // No pole: no twist.
        let free = AimIk {
            target: Vec3::new(3.0, 1.0, 0.0),
            pole: Vec3::ZERO,
            ..aim
        };
        let (turn, _) = aim_one(&free, Vec3::Y, Quat::IDENTITY);
        assert!(turn.abs_diff_eq(Quat::from_rotation_y(std::f32::consts::FRAC_PI_2), 1e-6));
    }

    #[test]
    fn aim_validation_names_each_input_that_is_not_finite() {
        let aim = AimIk {
            target: Vec3::new(1.0, 2.0, 3.0),
            forward: Vec3::Z,
            up: Vec3::Y,
            pole: Vec3::Y,
        };
        let chain = [AimJoint {
            position: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            weight: 1.0,
        }; 2];
        assert_eq!(aim.validate(&chain), Ok(()));
        // Inputs whose sum overflows, all finite: valid.
        let huge = AimIk {
            target: Vec3::splat(f32::MAX),
            pole: Vec3::splat(f32::MAX),
            ..aim
        };
        let mut big = chain;
        big[1].position = Vec3::splat(f32::MAX);
        big[1].weight = f32::MAX;
        assert_eq!(huge.validate(&big), Ok(()));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let target = AimIk {
                target: Vec3::new(0.0, bad, 0.0),
                ..aim
            };
            assert_eq!(target.validate(&chain), Err(IkError::NotFinite("target")));
            let up = AimIk {
                up: Vec3::new(0.0, 0.0, bad),
                ..aim
            };
            assert_eq!(up.validate(&chain), Err(IkError::NotFinite("axis or pole")));
            let mut joints = chain;
            joints[1].rotation.w = bad;
            assert_eq!(aim.validate(&joints), Err(IkError::NotFinite("joint")));
            let mut joints = chain;
            joints[0].weight = bad;
            assert_eq!(aim.validate(&joints), Err(IkError::NotFinite("joint")));
        }
        // +∞ and −∞ in two inputs sum to NaN; still the first is named.
        let both = AimIk {
            target: Vec3::new(f32::INFINITY, 0.0, 0.0),
            pole: Vec3::new(f32::NEG_INFINITY, 0.0, 0.0),
            ..aim
        };
        assert_eq!(both.validate(&chain), Err(IkError::NotFinite("target")));
        let zero = AimIk {
            forward: Vec3::ZERO,
            ..aim
        };
        assert_eq!(zero.validate(&chain), Err(IkError::ZeroAxis("forward")));
    }

    #[test]
    fn solve_ik_updates_the_chain_and_its_descendants_only() {
        let mut world = World::new();
        let at = |p: Vec3| GlobalTransform(Affine3x4::from_mat4(Mat4::from_translation(p)));
        let toe = world.spawn((at(Vec3::new(0.0, -3.0, 1.0)),));
        let ankle = world.spawn((at(Vec3::new(0.0, -3.0, 0.0)), Children(vec![toe])));
        let knee = world.spawn((at(Vec3::new(0.0, -2.0, 0.0)), Children(vec![ankle])));
        let hip = world.spawn((at(Vec3::ZERO), Children(vec![knee])));
        let other = world.spawn((at(Vec3::new(7.0, 0.0, 0.0)),));
        let target = Vec3::new(0.0, -1.5, 2.0);
        let constraint = TwoBoneIkConstraint {
            start: hip,
            mid: knee,
            end: ankle,
            target,
            pole: Vec3::Z,
            weight: 1.0,
            soften: 1.0,
        };
        let owner = world.spawn((constraint, IkStatus::default()));
        assert!(solve_ik(&mut world).is_empty());
        let pos_in = |world: &World, e| world.get::<&GlobalTransform>(e).unwrap().0.translation();
        let pos = |e| pos_in(&world, e);
        assert!(pos(ankle).abs_diff_eq(target, 1e-5), "{}", pos(ankle));
        // The toe moved rigidly with the ankle: still 1 away.
        assert!((pos(toe).distance(pos(ankle)) - 1.0).abs() < 1e-5);
        assert_eq!(pos(other), Vec3::new(7.0, 0.0, 0.0));
        assert!(world.get::<&IkStatus>(owner).unwrap().reached);
        // A NaN target: refused, the pose left as it was.
        let before = [hip, knee, ankle, toe].map(pos);
        world.get::<&mut TwoBoneIkConstraint>(owner).unwrap().target = Vec3::NAN;
        let refused = solve_ik(&mut world);
        assert_eq!(refused, [(owner, IkError::NotFinite("target"))]);
        assert_eq!([hip, knee, ankle, toe].map(|e| pos_in(&world, e)), before);
        assert_eq!(
            world.get::<&IkStatus>(owner).unwrap().error,
            Some(IkError::NotFinite("target"))
        );
    }
}
