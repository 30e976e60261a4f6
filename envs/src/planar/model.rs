//! Static descriptions of the planar robots, transcribed from the PGMORL MuJoCo models.
//!
//! Coordinates are MuJoCo's x–z plane mapped to rapier2d's x–y plane (x forward, y up); for the
//! Swimmer, MuJoCo's x–y plane maps to itself. Every point is given in world coordinates at the
//! rest pose (all body rotations zero), which is how the Hopper and Walker2d XMLs are written
//! (`coordinate="global"`); HalfCheetah and Swimmer positions were accumulated from their local XMLs.

use rapier2d::dynamics::MujocoContacts;
use std::f32::consts::PI;

/// A capsule geom between two points with a radius (rest world coordinates).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geom {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub radius: f32,
    /// MuJoCo's sliding friction of this geom.
    pub friction: f32,
}

/// A hinge to the parent body with its MuJoCo parameters.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hinge {
    /// Joint position in rest world coordinates.
    pub anchor: [f32; 2],
    /// Limits in MuJoCo's sign convention (radians); `None` = unlimited.
    pub range: Option<[f32; 2]>,
    pub armature: f32,
    pub damping: f32,
    pub stiffness: f32,
    /// Motor gear: torque = gear · ctrl.
    pub gear: f32,
    /// ctrl = ctrl_scale · action (the action is in `[-1, 1]`; PGMORL's Hopper uses ctrl ranges ±2/±4).
    pub ctrl_scale: f32,
}

/// One rigid link.
#[derive(Debug, Clone)]
pub(crate) struct BodyDef {
    pub name: &'static str,
    /// Index of the parent in [`Model::bodies`] (always smaller than this body's index); `None` for the root.
    pub parent: Option<usize>,
    pub geoms: Vec<Geom>,
    pub hinge: Option<Hinge>,
}

/// The MuJoCo inertia-box fluid model parameters (`<option density viscosity>`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fluid {
    pub density: f32,
    pub viscosity: f32,
}

/// A whole planar robot and its simulation settings.
#[derive(Debug, Clone)]
pub(crate) struct Model {
    pub bodies: Vec<BodyDef>,
    /// Geom density (kg/m³, MuJoCo's 3D density).
    pub density: f32,
    /// MuJoCo `settotalmass`: rescales every mass and inertia so that they sum to this.
    pub total_mass: Option<f32>,
    /// Rest position of the root body's MuJoCo frame, which the root slide joints measure.
    pub root_origin: [f32; 2],
    /// `qpos[1]` at rest minus the origin's height: `0` for `rootz ref=1.25` models (qpos\[1\] is the
    /// absolute height), `-0.7` for HalfCheetah (qpos\[1\] = z − 0.7).
    pub qpos1_offset: f32,
    /// MuJoCo angle = `hinge_sign` × rapier angle: −1 for hinges about +y (MuJoCo's y axis points into
    /// the x–z plane seen from the camera), +1 for hinges about −y and for the Swimmer's z axis.
    pub root_sign: f32,
    /// Same as `root_sign`, for every non-root hinge.
    pub hinge_sign: f32,
    /// Physics step (s).
    pub dt: f32,
    /// Physics steps per control step.
    pub frame_skip: usize,
    /// Rapier sub-steps per physics step.
    pub solver_iterations: usize,
    /// Gauss–Seidel sweeps per sub-step over MuJoCo's soft contacts and limits (rapier's
    /// `num_internal_pgs_iterations`, with [`Model::mujoco_contacts`]; rapier's own contacts keep
    /// its default 1): enough that the agreement suite's rows barely move with more, as MuJoCo
    /// solves its constraints to convergence (`envs/README.md`, "Solver sweeps").
    pub pgs_iterations: usize,
    /// MuJoCo's Euler integration of joint damping, with [`Model::mujoco_contacts`] (rapier's
    /// `mujoco_euler_damping`, and no unbiased solver pass after the positions: MuJoCo integrates
    /// them with the substep's final velocities): for a model whose XML uses MuJoCo's default Euler
    /// integrator (the HalfCheetah; the Hopper's and Walker2d's use RK4, whose damping is explicit).
    pub euler_damping: bool,
    pub gravity: bool,
    /// Floor friction, or `None` for no floor (Swimmer).
    pub floor_friction: Option<f32>,
    /// Reduced-coordinate (multibody) joints; `false` uses impulse joints.
    pub multibody: bool,
    pub fluid: Option<Fluid>,
    /// MuJoCo's soft contact parameters of the robot–floor contacts (`solref`, `solimp`, `margin`
    /// of the XML after MuJoCo's combination of the two geoms, and the feet's `body_invweight0`, for a
    /// body without its own in [`Model::body_invweight`]),
    /// `None` for a robot without contacts.
    pub contacts: Option<MujocoContacts>,
    /// Simulate the contacts with `contacts` (MuJoCo's soft model) and the limits with `limits`
    /// instead of rapier's contacts and limits.
    pub mujoco_contacts: bool,
    /// MuJoCo's `body_invweight0` of each body, in [`Model::bodies`] order (read from MuJoCo on
    /// PGMORL's XML): the regularisation of that body's contacts with MuJoCo's model; empty for a
    /// robot without contacts.
    pub body_invweight: Vec<f32>,
    /// MuJoCo's soft joint limits (`solreflimit`, `solimplimit`, the joints' `margin`; `invweight`
    /// only for a hinge without its own in [`Model::dof_invweight`]), applied with
    /// [`Model::mujoco_contacts`] to the multibody robots' limited hinges; `None` for a robot
    /// without limits.
    pub limits: Option<MujocoContacts>,
    /// MuJoCo's `dof_invweight0` of each body's hinge, in [`Model::bodies`] order (the root's entry
    /// unused; read from MuJoCo on PGMORL's XML); empty for a robot without limits.
    pub dof_invweight: Vec<f32>,
}

/// Mass, centre of mass and inertia about the hinge axis of one body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MassProps {
    pub mass: f32,
    pub com: [f32; 2],
    pub inertia: f32,
}

/// MuJoCo's capsule mass and inertia perpendicular to its axis (cylinder plus two hemispheres).
pub(crate) fn capsule_mass_inertia(radius: f64, half_len: f64, density: f64) -> (f64, f64) {
    let h = 2.0 * half_len;
    let r = radius;
    let sphere_mass = density * 4.0 * std::f64::consts::PI * r * r * r / 3.0;
    let cyl_mass = density * std::f64::consts::PI * r * r * h;
    let cyl_i = cyl_mass * (3.0 * r * r + h * h) / 12.0;
    let sphere_i = sphere_mass * (0.4 * r * r + h * h / 4.0 + 3.0 * h * r / 8.0);
    (sphere_mass + cyl_mass, cyl_i + sphere_i)
}

impl Model {
    /// Mass properties of every body, combining its geoms (parallel-axis theorem) and applying
    /// `settotalmass`.
    pub(crate) fn mass_props(&self) -> Vec<MassProps> {
        let mut out: Vec<(f64, [f64; 2], f64)> = self
            .bodies
            .iter()
            .map(|b| {
                let parts: Vec<(f64, [f64; 2], f64)> = b
                    .geoms
                    .iter()
                    .map(|g| {
                        let (dx, dy) = (f64::from(g.b[0] - g.a[0]), f64::from(g.b[1] - g.a[1]));
                        let half = 0.5 * (dx * dx + dy * dy).sqrt();
                        let (m, i) = capsule_mass_inertia(f64::from(g.radius), half, f64::from(self.density));
                        let c = [0.5 * f64::from(g.a[0] + g.b[0]), 0.5 * f64::from(g.a[1] + g.b[1])];
                        (m, c, i)
                    })
                    .collect();
                let m: f64 = parts.iter().map(|p| p.0).sum();
                let cx = parts.iter().map(|p| p.0 * p.1[0]).sum::<f64>() / m;
                let cy = parts.iter().map(|p| p.0 * p.1[1]).sum::<f64>() / m;
                let i: f64 = parts.iter().map(|p| p.2 + p.0 * ((p.1[0] - cx).powi(2) + (p.1[1] - cy).powi(2))).sum();
                (m, [cx, cy], i)
            })
            .collect();
        if let Some(total) = self.total_mass {
            let sum: f64 = out.iter().map(|p| p.0).sum();
            let s = f64::from(total) / sum;
            for p in &mut out {
                p.0 *= s;
                p.2 *= s;
            }
        }
        out.into_iter()
            .map(|(m, c, i)| MassProps { mass: m as f32, com: [c[0] as f32, c[1] as f32], inertia: i as f32 })
            .collect()
    }

    /// Number of hinges (= actuators for every planar robot).
    pub(crate) fn num_hinges(&self) -> usize {
        self.bodies.iter().filter(|b| b.hinge.is_some()).count()
    }
}

fn deg(d: f32) -> f32 {
    d * PI / 180.0
}

fn capsule(a: [f32; 2], b: [f32; 2], radius: f32, friction: f32) -> Geom {
    Geom { a, b, radius, friction }
}

/// A capsule given MuJoCo-style by its centre, half-length and `axisangle="0 1 0 angle"`: the capsule
/// axis (MuJoCo's z) rotated about y by `angle` points along (sin, cos) in the x–z plane.
fn capsule_axisangle(centre: [f32; 2], half: f32, angle: f32, radius: f32, friction: f32) -> Geom {
    let d = [half * angle.sin(), half * angle.cos()];
    capsule([centre[0] - d[0], centre[1] - d[1]], [centre[0] + d[0], centre[1] + d[1]], radius, friction)
}

/// PGMORL `hopper.xml`: damping 40, armature 1, unlimited joints, ctrl ±2/±2/±4, foot gear 300,
/// RK4 at dt 0.002 with frame_skip 5.
pub(crate) fn hopper() -> Model {
    let hinge = |anchor, gear, ctrl_scale| Hinge {
        anchor,
        range: None,
        armature: 1.0,
        damping: 40.0,
        stiffness: 0.0,
        gear,
        ctrl_scale,
    };
    Model {
        bodies: vec![
            BodyDef {
                name: "torso",
                parent: None,
                geoms: vec![capsule([0.0, 1.45], [0.0, 1.05], 0.05, 0.9)],
                hinge: None,
            },
            BodyDef {
                name: "thigh",
                parent: Some(0),
                geoms: vec![capsule([0.0, 1.05], [0.0, 0.6], 0.05, 0.9)],
                hinge: Some(hinge([0.0, 1.05], 200.0, 2.0)),
            },
            BodyDef {
                name: "leg",
                parent: Some(1),
                geoms: vec![capsule([0.0, 0.6], [0.0, 0.1], 0.04, 0.9)],
                hinge: Some(hinge([0.0, 0.6], 200.0, 2.0)),
            },
            BodyDef {
                name: "foot",
                parent: Some(2),
                geoms: vec![capsule([-0.13, 0.1], [0.26, 0.1], 0.06, 2.0)],
                hinge: Some(hinge([0.0, 0.1], 300.0, 4.0)),
            },
        ],
        density: 1000.0,
        total_mass: None,
        root_origin: [0.0, 1.25],
        qpos1_offset: 0.0,
        root_sign: -1.0,
        hinge_sign: 1.0,
        dt: 0.002,
        frame_skip: 5,
        solver_iterations: 2,
        // Only the foot touches before it falls: 1 sweep is converged (the suite's rows unchanged up to 32).
        pgs_iterations: 1,
        euler_damping: false,
        gravity: true,
        // The floor geom has MuJoCo's default friction 1; contacts take the max of the two geoms.
        floor_friction: Some(1.0),
        multibody: true,
        // Every geom, the floor included, has the default class's solref .02 1, solimp .8 .8 .01
        // and margin 0.001.
        contacts: Some(MujocoContacts {
            solimp: [0.8, 0.8, 0.01, 0.5, 2.0],
            margin: 0.002,
            invweight: 0.067,
            ..MujocoContacts::MUJOCO_DEFAULTS
        }),
        mujoco_contacts: true,
        // torso, thigh, leg, foot.
        body_invweight: vec![0.0849, 0.0519, 0.0496, 0.0669],
        // PGMORL's Hopper joints are unlimited.
        limits: None,
        dof_invweight: Vec::new(),
        fluid: None,
    }
}

/// PGMORL `walker2d.xml`: damping 3, armature 0.01, density 1500, limited joints, gear 100,
/// dt 0.002 with frame_skip 4.
pub(crate) fn walker2d() -> Model {
    let hinge = |anchor, range: [f32; 2]| Hinge {
        anchor,
        range: Some([deg(range[0]), deg(range[1])]),
        armature: 0.01,
        damping: 3.0,
        stiffness: 0.0,
        gear: 100.0,
        ctrl_scale: 1.0,
    };
    let leg = |side: &'static [&'static str; 3], foot_friction: f32, first: usize| {
        vec![
            BodyDef {
                name: side[0],
                parent: Some(0),
                geoms: vec![capsule([0.0, 1.05], [0.0, 0.6], 0.05, 0.9)],
                hinge: Some(hinge([0.0, 1.05], [-150.0, 0.0])),
            },
            BodyDef {
                name: side[1],
                parent: Some(first),
                geoms: vec![capsule([0.0, 0.6], [0.0, 0.1], 0.04, 0.9)],
                hinge: Some(hinge([0.0, 0.6], [-150.0, 0.0])),
            },
            BodyDef {
                name: side[2],
                parent: Some(first + 1),
                geoms: vec![capsule([0.0, 0.1], [0.2, 0.1], 0.06, foot_friction)],
                hinge: Some(hinge([0.0, 0.1], [-45.0, 45.0])),
            },
        ]
    };
    let mut bodies = vec![BodyDef {
        name: "torso",
        parent: None,
        geoms: vec![capsule([0.0, 1.45], [0.0, 1.05], 0.05, 0.9)],
        hinge: None,
    }];
    bodies.extend(leg(&["thigh", "leg", "foot"], 0.9, 1));
    bodies.extend(leg(&["thigh_left", "leg_left", "foot_left"], 1.9, 4));
    // MuJoCo's defaults: solref .02 1, solimp .9 .95 .001 .5 2, margin 0.
    let contacts = MujocoContacts { invweight: 0.092, ..MujocoContacts::MUJOCO_DEFAULTS };
    Model {
        bodies,
        density: 1500.0,
        total_mass: None,
        root_origin: [0.0, 1.25],
        qpos1_offset: 0.0,
        root_sign: -1.0,
        hinge_sign: 1.0,
        dt: 0.002,
        frame_skip: 4,
        solver_iterations: 2,
        // Feet pressed by hinges held on their limits converge slowly: with 1 sweep per sub-step `half`
        // fell at 159 (MuJoCo 168), 16 gave 165, 24 166; `limit` fell at 201, 16 at 314, 24 at 265
        // (MuJoCo 254–258, chaotic from 162).
        pgs_iterations: 24,
        euler_damping: false,
        gravity: true,
        floor_friction: Some(0.7),
        multibody: true,
        contacts: Some(contacts),
        mujoco_contacts: true,
        // torso, then thigh, leg, foot of the right and of the left leg.
        body_invweight: vec![0.0573, 0.041, 0.0425, 0.0917, 0.041, 0.0425, 0.0917],
        // The same defaults for the limits (solreflimit, solimplimit; joint margin 0).
        limits: Some(MujocoContacts { invweight: 8.82332, ..contacts }),
        dof_invweight: vec![0.0, 8.82332, 6.78664, 12.97445, 8.82332, 6.78664, 12.97445],
        fluid: None,
    }
}

/// PGMORL `half_cheetah.xml` (identical to gym's): per-joint stiffness/damping, armature 0.1,
/// `settotalmass 14`, friction 0.4, dt 0.01 with frame_skip 5.
pub(crate) fn halfcheetah() -> Model {
    let r = 0.046;
    let f = 0.4;
    let hinge = |anchor, lo: f32, hi: f32, stiffness, damping, gear| Hinge {
        anchor,
        range: Some([lo, hi]),
        armature: 0.1,
        damping,
        stiffness,
        gear,
        ctrl_scale: 1.0,
    };
    // Body origins accumulated from the XML's local `pos` attributes.
    let torso = [0.0, 0.7];
    let bthigh = [torso[0] - 0.5, torso[1]];
    let bshin = [bthigh[0] + 0.16, bthigh[1] - 0.25];
    let bfoot = [bshin[0] - 0.28, bshin[1] - 0.14];
    let fthigh = [torso[0] + 0.5, torso[1]];
    let fshin = [fthigh[0] - 0.14, fthigh[1] - 0.24];
    let ffoot = [fshin[0] + 0.13, fshin[1] - 0.18];
    let at = |o: [f32; 2], d: [f32; 2]| [o[0] + d[0], o[1] + d[1]];
    // The default class (floor included): solref .02 1, solimp 0 .8 .01; τ = 0.02 is also MuJoCo's
    // floor of 2·timestep.
    let contacts =
        MujocoContacts { solimp: [0.0, 0.8, 0.01, 0.5, 2.0], invweight: 0.255, ..MujocoContacts::MUJOCO_DEFAULTS };
    Model {
        bodies: vec![
            BodyDef {
                name: "torso",
                parent: None,
                geoms: vec![
                    capsule([-0.5, 0.7], [0.5, 0.7], r, f),
                    capsule_axisangle(at(torso, [0.6, 0.1]), 0.15, 0.87, r, f),
                ],
                hinge: None,
            },
            BodyDef {
                name: "bthigh",
                parent: Some(0),
                geoms: vec![capsule_axisangle(at(bthigh, [0.1, -0.13]), 0.145, -3.8, r, f)],
                hinge: Some(hinge(bthigh, -0.52, 1.05, 240.0, 6.0, 120.0)),
            },
            BodyDef {
                name: "bshin",
                parent: Some(1),
                geoms: vec![capsule_axisangle(at(bshin, [-0.14, -0.07]), 0.15, -2.03, r, f)],
                hinge: Some(hinge(bshin, -0.785, 0.785, 180.0, 4.5, 90.0)),
            },
            BodyDef {
                name: "bfoot",
                parent: Some(2),
                geoms: vec![capsule_axisangle(at(bfoot, [0.03, -0.097]), 0.094, -0.27, r, f)],
                hinge: Some(hinge(bfoot, -0.4, 0.785, 120.0, 3.0, 60.0)),
            },
            BodyDef {
                name: "fthigh",
                parent: Some(0),
                geoms: vec![capsule_axisangle(at(fthigh, [-0.07, -0.12]), 0.133, 0.52, r, f)],
                hinge: Some(hinge(fthigh, -1.0, 0.7, 180.0, 4.5, 120.0)),
            },
            BodyDef {
                name: "fshin",
                parent: Some(4),
                geoms: vec![capsule_axisangle(at(fshin, [0.065, -0.09]), 0.106, -0.6, r, f)],
                hinge: Some(hinge(fshin, -1.2, 0.87, 120.0, 3.0, 60.0)),
            },
            BodyDef {
                name: "ffoot",
                parent: Some(5),
                geoms: vec![capsule_axisangle(at(ffoot, [0.045, -0.07]), 0.07, -0.6, r, f)],
                hinge: Some(hinge(ffoot, -0.5, 0.5, 60.0, 1.5, 30.0)),
            },
        ],
        density: 1000.0,
        total_mass: Some(14.0),
        root_origin: torso,
        qpos1_offset: -0.7,
        root_sign: -1.0,
        hinge_sign: -1.0,
        dt: 0.01,
        frame_skip: 5,
        solver_iterations: 1,
        // One sub-step of 10 ms. Each point's friction pyramid is solved exactly (2D), so 2 sweeps
        // converge the contacts (the `sine`'s x at step 36 as with 32 sweeps, to 1 mm; edge by
        // edge, 4 sweeps were 25 mm off); 4 converge the limits too (`limit` torso Δ 0.007 m
        // with 2, 0.001 m with 4).
        pgs_iterations: 4,
        // MuJoCo's Euler step: the contacts and limits see the undamped mass matrix, damping is
        // implicit only in the integration. With rapier's damped mass throughout, ours backed up
        // faster under the `sine` program from the first contact on (x at step 40 −0.258 m
        // against MuJoCo's −0.200; now −0.198) and travelled half as far before flipping.
        euler_damping: true,
        gravity: true,
        floor_friction: Some(0.4),
        multibody: true,
        contacts: Some(contacts),
        mujoco_contacts: true,
        // torso, bthigh, bshin, bfoot, fthigh, fshin, ffoot.
        body_invweight: vec![0.0642, 0.0969, 0.1272, 0.2437, 0.0815, 0.132, 0.2661],
        // The joints' default class: solreflimit .02 1, solimplimit 0 .8 .03, margin 0.
        limits: Some(MujocoContacts { solimp: [0.0, 0.8, 0.03, 0.5, 2.0], invweight: 2.72979, ..contacts }),
        dof_invweight: vec![0.0, 2.72979, 5.89325, 8.89488, 3.08139, 6.8828, 9.46813],
        fluid: None,
    }
}

/// PGMORL `swimmer.xml`: three 1 m capsules, gear 300, ±100° limits, fluid density 4000 and
/// viscosity 0.1, no contacts, dt 0.01 with frame_skip 4. Impulse joints (see rapier.md §5.3).
pub(crate) fn swimmer() -> Model {
    let hinge = |anchor| Hinge {
        anchor,
        range: Some([deg(-100.0), deg(100.0)]),
        armature: 0.1,
        damping: 0.0,
        stiffness: 0.0,
        gear: 300.0,
        ctrl_scale: 1.0,
    };
    Model {
        bodies: vec![
            BodyDef {
                name: "torso",
                parent: None,
                geoms: vec![capsule([1.5, 0.0], [0.5, 0.0], 0.1, 1.0)],
                hinge: None,
            },
            BodyDef {
                name: "mid",
                parent: Some(0),
                geoms: vec![capsule([0.5, 0.0], [-0.5, 0.0], 0.1, 1.0)],
                hinge: Some(hinge([0.5, 0.0])),
            },
            BodyDef {
                name: "back",
                parent: Some(1),
                geoms: vec![capsule([-0.5, 0.0], [-1.5, 0.0], 0.1, 1.0)],
                hinge: Some(hinge([-0.5, 0.0])),
            },
        ],
        density: 1000.0,
        total_mass: None,
        root_origin: [0.0, 0.0],
        qpos1_offset: 0.0,
        root_sign: 1.0,
        hinge_sign: 1.0,
        dt: 0.01,
        frame_skip: 4,
        solver_iterations: 4,
        pgs_iterations: 1,
        euler_damping: false,
        gravity: false,
        floor_friction: None,
        multibody: false,
        fluid: Some(Fluid { density: 4000.0, viscosity: 0.1 }),
        contacts: None,
        mujoco_contacts: false,
        body_invweight: Vec::new(),
        // Impulse joints: rapier's limits (MuJoCo's soft ones are for multibodies here).
        limits: None,
        dof_invweight: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hopper_masses_match_mujoco() {
        let m = hopper().mass_props();
        let masses: Vec<f32> = m.iter().map(|p| p.mass).collect();
        for (got, want) in masses.iter().zip([3.665, 4.058, 2.781, 5.316]) {
            assert!((got - want).abs() < 2e-3, "{masses:?}");
        }
        // Foot COM at the capsule centre.
        assert!((m[3].com[0] - 0.065).abs() < 1e-6 && (m[3].com[1] - 0.1).abs() < 1e-6);
    }

    #[test]
    fn swimmer_link_inertia_matches_rapier_md() {
        let (m, i) = capsule_mass_inertia(0.1, 0.5, 1000.0);
        assert!((m - 35.6).abs() < 0.05 && (i - 3.92).abs() < 0.01, "{m} {i}");
    }

    #[test]
    fn halfcheetah_total_mass_is_14() {
        let total: f32 = halfcheetah().mass_props().iter().map(|p| p.mass).sum();
        assert!((total - 14.0).abs() < 1e-3);
        let walker: f32 = walker2d().mass_props().iter().map(|p| p.mass).sum();
        // 23.68 kg at density 1000, times 1.5.
        assert!((walker - 1.5 * 23.68).abs() < 0.05, "{walker}");
    }
}
