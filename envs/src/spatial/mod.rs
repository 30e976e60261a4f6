//! 3D robots on `rapier3d`: Ant and Humanoid.
//!
//! Both are reduced-coordinate multibodies (rapier's `MultibodyJointSet`), which carry MuJoCo's joint
//! armature and implicit damping; see `README-3d.md` for every deviation from MuJoCo.

mod ant;
mod humanoid;
mod rig;
#[cfg(test)]
mod sanity;

use crate::MoEnv;
use rapier3d::prelude::*;

/// Builds a 3D environment by registry name, or `None` when the name is not a 3D robot.
pub(crate) fn make(name: &str) -> Option<Box<dyn MoEnv>> {
    match name {
        "ant" => Some(Box::new(ant::Ant::new())),
        "ant-rapier-contacts" => Some(Box::new(ant::Ant::with_rapier_contacts())),
        "humanoid" => Some(Box::new(humanoid::Humanoid::new())),
        "humanoid-rapier-contacts" => Some(Box::new(humanoid::Humanoid::with_rapier_contacts())),
        _ => None,
    }
}

/// The half-width `MoEnv::set_position_noise` keeps: `|scale|`, or 0 (no noise) if not finite.
fn noise_half_width(scale: f32) -> f32 {
    if scale.is_finite() { scale.abs() } else { 0.0 }
}

/// Whether every value is finite.
fn finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// MuJoCo's free-joint `qpos` (origin position, quaternion w x y z) and `qvel` (origin velocity in
/// world axes, angular velocity in body axes) of a root body whose centre of mass moves at `linvel`
/// and which turns at `angvel` (world axes; `Rig::body_velocity`).
fn root_state(rb: &RigidBody, linvel: Vector, angvel: Vector) -> ([f32; 7], [f32; 6]) {
    let p = rb.translation();
    let q = *rb.rotation();
    let w = angvel;
    // `linvel` is the centre-of-mass velocity; MuJoCo reports the body origin's.
    let v = linvel + w.cross(p - rb.center_of_mass());
    let wl = q.inverse() * w;
    ([p.x, p.y, p.z, q.w, q.x, q.y, q.z], [v.x, v.y, v.z, wl.x, wl.y, wl.z])
}
