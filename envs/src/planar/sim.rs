//! A planar articulated robot in a rapier2d world, built from a [`Model`].
//!
//! The state is exposed in MuJoCo's generalized coordinates (`qpos`, `qvel`) so that observations and
//! rewards can be written exactly as in the reference code.

use rapier2d::prelude::*;

use super::model::{Fluid, MassProps, Model};
use crate::rng::SplitMix64;

/// How a link hangs on its parent.
#[derive(Debug, Clone, Copy)]
enum JointHandle {
    Multibody(MultibodyJointHandle),
    Impulse,
}

/// Per-link runtime data.
#[derive(Debug, Clone, Copy)]
struct Link {
    body: RigidBodyHandle,
    parent: Option<usize>,
    joint: Option<JointHandle>,
    /// Unwrapped absolute angle (rapier sign), accumulated from wrapped per-step deltas so that
    /// unlimited hinges report MuJoCo-like unbounded angles.
    angle: f32,
    /// Fluid-model box coefficients: (axial quadratic, lateral quadratic, yaw quadratic, linear viscous,
    /// angular viscous), in the body's principal frame.
    drag: [f32; 5],
    mass: f32,
    inertia: f32,
}

/// A robot, its world and its floor.
pub(crate) struct Sim {
    model: Model,
    world: PhysicsWorld,
    links: Vec<Link>,
    /// Root-body-local position of MuJoCo's root frame (where the slide joints measure).
    root_origin_local: Vector,
    mass_props: Vec<MassProps>,
    /// Torques (rapier sign) of the current control step, one per hinge in body order.
    torques: Vec<f32>,
    /// Motor work since the build (J): `Σ τ·Δθ` (relative hinge angles) over every physics step.
    work: f64,
    /// The robot's multibody and each link's id in it (`None` for impulse joints, the Swimmer).
    multibody: Option<(MultibodyJointHandle, Vec<usize>)>,
}

/// Wraps an angle difference to `(-π, π]`.
fn wrap(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let mut a = a % two_pi;
    if a > std::f32::consts::PI {
        a -= two_pi;
    } else if a <= -std::f32::consts::PI {
        a += two_pi;
    }
    a
}

fn v2(p: [f32; 2]) -> Vector {
    Vector::new(p[0], p[1])
}

/// 2D cross product ω × r.
fn cross(w: f32, r: Vector) -> Vector {
    Vector::new(-w * r.y, w * r.x)
}

/// Inertia-box fluid coefficients (rapier.md §5.1; MuJoCo `fluid.rst`) for a planar body whose principal
/// axes are local x (along the capsule), local y (in-plane lateral) and z (out of plane).
fn drag_coefficients(fluid: Fluid, mass: f32, i_axial: f32, i_perp: f32) -> [f32; 5] {
    // Inertia about local x (axial), y and z (both perpendicular).
    let (ixx, iyy, izz) = (i_axial, i_perp, i_perp);
    let k = 3.0 / (2.0 * mass);
    let rx = (k * (iyy + izz - ixx)).max(0.0).sqrt();
    let ry = (k * (ixx + izz - iyy)).max(0.0).sqrt();
    let rz = (k * (ixx + iyy - izz)).max(0.0).sqrt();
    let rho = fluid.density;
    let beta = fluid.viscosity;
    let req = (rx + ry + rz) / 3.0;
    let pi = std::f32::consts::PI;
    [
        2.0 * rho * ry * rz,
        2.0 * rho * rx * rz,
        0.5 * rho * rz * (rx.powi(4) + ry.powi(4)),
        6.0 * beta * pi * req,
        8.0 * beta * pi * req.powi(3),
    ]
}

/// Drag force along one axis, capped so that one step cannot reverse that velocity component: an
/// implicit-like guard for the explicit quadratic term (rapier.md §5.2).
fn drag_1d(v: f32, quad: f32, lin: f32, inv_inertia_dt: f32) -> f32 {
    let f = -quad * v.abs() * v - lin * v;
    let cap = v.abs() / inv_inertia_dt;
    f.clamp(-cap, cap)
}

impl Sim {
    /// Builds the robot at its rest pose, then perturbs `qpos`/`qvel` with uniform noise of half-width
    /// `pos_noise`/`vel_noise` (Gymnasium's reset), drawn from `rng`. `vel_normal` draws the velocity
    /// noise from a normal distribution instead (Gymnasium's HalfCheetah).
    pub(crate) fn new(model: &Model, rng: &mut SplitMix64, pos_noise: f32, vel_noise: f32, vel_normal: bool) -> Self {
        let mass_props = model.mass_props();
        let n = model.bodies.len();
        let mut qpos_noise = vec![0.0f32; n + 2];
        let mut qvel_noise = vec![0.0f32; n + 2];
        for q in &mut qpos_noise {
            *q = rng.uniform(-pos_noise, pos_noise);
        }
        for q in &mut qvel_noise {
            *q = if vel_normal { vel_noise * rng.normal() } else { rng.uniform(-vel_noise, vel_noise) };
        }

        let mut world = PhysicsWorld::new();
        // A robot has at most 20 colliders: the broad-phase tree's quality never matters, and its
        // incremental re-optimisation cost 5% of a HalfCheetah step. Same pairs either way.
        world.broad_phase = BroadPhaseBvh::with_optimization_strategy(BvhOptimizationStrategy::None);
        world.gravity = if model.gravity { Vector::new(0.0, -9.81) } else { Vector::ZERO };
        world.integration_parameters.dt = model.dt;
        world.integration_parameters.num_solver_iterations = model.solver_iterations;
        // Rapier's default CCD sweeps every fast body against the floor after each step. Against the
        // floor (then a 10 km box) with speculative contacts it changes nothing measurable (HalfCheetah
        // bang-bang, 100k steps: max depth 0.12–0.13 m without, 0.13–0.17 m with; 0.6 % of steps
        // deeper than 4 cm either way) and cost 4 % of a HalfCheetah step.
        world.integration_parameters.max_ccd_substeps = 0;
        // MuJoCo's soft contacts come with its soft joint limits (the multibody robots' hinges).
        if model.mujoco_contacts {
            world.integration_parameters.mujoco_contacts = model.contacts;
            world.integration_parameters.mujoco_limits = model.limits;
            world.integration_parameters.num_internal_pgs_iterations = model.pgs_iterations;
            // Coriolis and centrifugal forces explicit, as MuJoCo's Euler (the HalfCheetah) and RK4
            // (the Hopper, Walker2d) evaluate them, not rapier's linearly implicit term (issue 12).
            world.integration_parameters.multibody_explicit_coriolis = model.multibody;
            if model.euler_damping {
                world.integration_parameters.mujoco_euler_damping = true;
                world.integration_parameters.num_internal_stabilization_iterations = 0;
            }
        }
        let robot_groups = InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        if let Some(friction) = model.floor_friction {
            let floor = world.insert_body(RigidBodyBuilder::fixed());
            world.insert_collider(
                // A half-space, not a large box. Against the 10 km box the Hopper's flat-landing foot
                // was found only 2 cm deep (its first landing dipped to 1.1855 m, MuJoCo's to 1.1995
                // m; issue 12): rapier's contact recycling kept the foot's empty manifold while the
                // foot fell, and parry's f32 GJK against a box that size is millimetres off. Against a
                // half-space parry computes the contact in closed form, and the landing is MuJoCo's.
                ColliderBuilder::halfspace(rapier2d::na::Unit::new_unchecked(Vector::Y))
                    .friction(friction)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And)),
                Some(floor),
            );
        }

        // Impulse joints keep whatever poses the bodies are created with, so the initial noise is baked
        // into the poses by forward kinematics; multibodies get it through their coordinates below.
        let poses =
            if model.multibody { vec![(0.0, Vector::ZERO); n] } else { rest_fk(model, &mass_props, &qpos_noise) };

        let mut links = Vec::with_capacity(n);
        for (i, (def, mp)) in model.bodies.iter().zip(&mass_props).enumerate() {
            let com = v2(mp.com);
            let (angle, shift) = poses[i];
            let mut rb = RigidBodyBuilder::dynamic()
                .translation(com + shift)
                .rotation(angle)
                .can_sleep(false)
                .additional_mass_properties(MassProperties::new(Vector::ZERO, mp.mass, mp.inertia));
            // MuJoCo regularises each body's contacts with that body's own inverse weight.
            if let Some(&invweight) = model.body_invweight.get(i) {
                rb = rb.mujoco_invweight(invweight);
            }
            let handle = world.insert_body(rb);
            if model.floor_friction.is_some() {
                for g in &def.geoms {
                    world.insert_collider(
                        ColliderBuilder::capsule_from_endpoints(v2(g.a) - com, v2(g.b) - com, g.radius)
                            .density(0.0)
                            .friction(g.friction)
                            .friction_combine_rule(CoefficientCombineRule::Max)
                            .collision_groups(robot_groups),
                        Some(handle),
                    );
                }
            }
            let drag = match model.fluid {
                Some(fluid) => {
                    let g = def.geoms[0];
                    let half = 0.5 * (v2(g.b) - v2(g.a)).length();
                    let (m, _) = super::model::capsule_mass_inertia(
                        f64::from(g.radius),
                        f64::from(half),
                        f64::from(model.density),
                    );
                    // Axial inertia of the capsule: cylinder r²/2 plus two hemispheres 2r²/5.
                    let r = f64::from(g.radius);
                    let cyl = f64::from(model.density) * std::f64::consts::PI * r * r * 2.0 * f64::from(half);
                    let sph = m - cyl;
                    let i_axial = (cyl * r * r / 2.0 + sph * 0.4 * r * r) as f32;
                    drag_coefficients(fluid, mp.mass, i_axial, mp.inertia)
                }
                None => [0.0; 5],
            };
            links.push(Link {
                body: handle,
                parent: def.parent,
                joint: None,
                angle,
                drag,
                mass: mp.mass,
                inertia: mp.inertia,
            });
        }

        for (i, def) in model.bodies.iter().enumerate() {
            let (Some(p), Some(h)) = (def.parent, def.hinge) else { continue };
            let anchor = v2(h.anchor);
            let mut jb = RevoluteJointBuilder::new()
                .local_anchor1(anchor - v2(mass_props[p].com))
                .local_anchor2(anchor - v2(mass_props[i].com))
                .contacts_enabled(false);
            if let Some([lo, hi]) = h.range {
                // MuJoCo angle = sign × rapier angle.
                let (a, b) = (model.hinge_sign * lo, model.hinge_sign * hi);
                jb = jb.limits([a.min(b), a.max(b)]);
            }
            let mut jb: GenericJoint = jb.into();
            jb.mujoco_limit_invweight = model.dof_invweight.get(i).copied();
            let (pb, cb) = (links[p].body, links[i].body);
            links[i].joint = Some(if model.multibody {
                match world.insert_multibody_joint(pb, cb, jb) {
                    Some(handle) => JointHandle::Multibody(handle),
                    // The models are trees by construction; a failure here is a bug in the tables.
                    None => unreachable!("planar model {} is not a tree", def.name),
                }
            } else {
                world.insert_impulse_joint(pb, cb, jb);
                JointHandle::Impulse
            });
        }

        let root_origin_local = v2(model.root_origin) - v2(mass_props[0].com);
        let mut sim = Sim {
            model: model.clone(),
            world,
            links,
            root_origin_local,
            mass_props,
            torques: vec![0.0; model.num_hinges()],
            work: 0.0,
            multibody: None,
        };
        if model.multibody {
            sim.init_multibody(&qpos_noise, &qvel_noise);
        } else {
            sim.set_chain_velocities(&qvel_noise);
        }
        for l in &mut sim.links {
            l.angle = sim.world.bodies[l.body].rotation().angle();
        }
        sim
    }

    /// Sets MuJoCo parameters on the multibody DoFs and applies the initial-state noise.
    fn init_multibody(&mut self, qpos_noise: &[f32], qvel_noise: &[f32]) {
        let Some(JointHandle::Multibody(h)) = self.links.iter().find_map(|l| l.joint) else { return };
        // Each link's id in the multibody; the root is its link 0.
        let mut link_ids = vec![0; self.links.len()];
        for (id, l) in link_ids.iter_mut().zip(&self.links).skip(1) {
            if let Some(JointHandle::Multibody(jh)) = l.joint
                && let Some((_, link_id)) = self.world.multibody_joints.get(jh)
            {
                *id = link_id;
            }
        }
        let Some((mb, _)) = self.world.multibody_joints.get_mut(h) else { return };
        // A new multibody's root only becomes a free joint (3 extra DoFs, taking the body pose) at its
        // first forward kinematics; do it now so the DoF indices below are final.
        mb.forward_kinematics(&self.world.bodies, true);
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0f32; ndofs];
        let mut vel = vec![0.0f32; ndofs];
        // Root: 3 free DoFs (x, y, θ). Rapier's default angular damping of 0.1 must go (MuJoCo's root has none).
        for k in 0..3.min(ndofs) {
            mb.damping_mut()[k] = 0.0;
            mb.armature_mut()[k] = 0.0;
            disp[k] = qpos_noise[k];
            vel[k] = qvel_noise[k];
        }
        for (i, def) in self.model.bodies.iter().enumerate().skip(1) {
            let (Some(hinge), Some(JointHandle::Multibody(_))) = (def.hinge, self.links[i].joint) else { continue };
            let Some(link) = mb.link(link_ids[i]) else { continue };
            let dof = link.assembly_id();
            mb.damping_mut()[dof] = hinge.damping;
            mb.armature_mut()[dof] = hinge.armature;
            // Joint springs (HalfCheetah) are not rapier's implicit multibody springs but explicit torques
            // (`apply_torques`), as MuJoCo integrates them (issue 12).
            disp[dof] = qpos_noise[i + 2];
            vel[dof] = qvel_noise[i + 2];
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().copy_from_slice(&vel);
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
        self.multibody = Some((h, link_ids));
    }

    /// Sets every body's velocity from generalized velocities in rapier sign: root (vx, vy, ω) of its
    /// COM, then one hinge rate per non-root body.
    fn set_chain_velocities(&mut self, q_dot: &[f32]) {
        let n = self.links.len();
        let mut vels: Vec<(Vector, f32)> = Vec::with_capacity(n);
        vels.push((Vector::new(q_dot[0], q_dot[1]), q_dot[2]));
        for i in 1..n {
            let l = self.links[i];
            let p = l.parent.unwrap_or(0);
            let (vp, wp) = vels[p];
            let rb_p = &self.world.bodies[self.links[p].body];
            let rb_c = &self.world.bodies[l.body];
            let cp = rb_p.center_of_mass();
            let cc = rb_c.center_of_mass();
            let anchor = match self.model.bodies[i].hinge {
                Some(h) => rb_c.position().transform_point(v2(h.anchor) - v2(self.mass_props[i].com)),
                None => cc,
            };
            let qd = q_dot[i + 2];
            let wc = wp + qd;
            let vc = vp + cross(wp, cc - cp) + cross(qd, cc - anchor);
            vels.push((vc, wc));
        }
        for (l, (v, w)) in self.links.iter().zip(vels) {
            let rb = &mut self.world.bodies[l.body];
            rb.set_linvel(v, true);
            rb.set_angvel(w, true);
        }
    }

    /// Simulates one control step with hinge controls `ctrl` (MuJoCo's `data.ctrl`, already scaled).
    pub(crate) fn step(&mut self, ctrl: &[f32]) {
        let sign = self.model.hinge_sign;
        let mut k = 0;
        for def in &self.model.bodies {
            if let Some(h) = def.hinge {
                self.torques[k] = sign * h.gear * ctrl[k];
                k += 1;
            }
        }
        for _ in 0..self.model.frame_skip {
            // User forces persist across steps, so they are rebuilt from scratch each time.
            for l in &self.links {
                let rb = &mut self.world.bodies[l.body];
                rb.reset_torques(false);
                rb.reset_forces(false);
            }
            self.apply_torques();
            if self.model.fluid.is_some() {
                self.apply_drag();
            }
            let before = self.torque_angle_sum();
            self.world.step();
            for l in &mut self.links {
                let a = self.world.bodies[l.body].rotation().angle();
                l.angle += wrap(a - wrap(l.angle));
            }
            // The torques are constant over the step, so their work is `Σ τ·Δθ`.
            self.work += self.torque_angle_sum() - before;
        }
    }

    /// `Σ τ·θ` over the hinges (rapier sign, relative to the parent body, unwrapped).
    fn torque_angle_sum(&self) -> f64 {
        let mut k = 0;
        let mut sum = 0.0;
        for (i, l) in self.links.iter().enumerate() {
            if self.model.bodies[i].hinge.is_none() {
                continue;
            }
            let p = l.parent.unwrap_or(0);
            sum += f64::from(self.torques[k]) * f64::from(l.angle - self.links[p].angle);
            k += 1;
        }
        sum
    }

    /// Kinetic and potential energy of the robot (armature and joint springs included) and the motor
    /// work since the build.
    pub(crate) fn energy(&self) -> crate::Energy {
        let g = self.world.gravity;
        let (mut kinetic, mut potential) = (0.0f64, 0.0f64);
        let vels = self.body_velocities();
        for (i, (l, &(v, w))) in self.links.iter().zip(&vels).enumerate() {
            let rb = &self.world.bodies[l.body];
            let inertia = rb.mass_properties().local_mprops.principal_inertia();
            kinetic += 0.5 * f64::from(rb.mass() * v.length_squared() + inertia * w * w);
            potential -= f64::from(rb.mass() * g.dot(rb.center_of_mass()));
            if let Some(h) = self.model.bodies[i].hinge {
                let p = l.parent.unwrap_or(0);
                let w = f64::from(w - vels[p].1);
                let q = f64::from(l.angle - self.links[p].angle);
                // The Swimmer's impulse joints carry no armature (see the README's deviations).
                let armature = if self.model.multibody { f64::from(h.armature) } else { 0.0 };
                kinetic += 0.5 * armature * w * w;
                potential += 0.5 * f64::from(h.stiffness) * q * q;
            }
        }
        crate::Energy { kinetic, potential, actuator_work: self.work }
    }

    /// Equal and opposite hinge torques (motor and joint spring): a pure generalized force on each joint DoF.
    fn apply_torques(&mut self) {
        let mut k = 0;
        for i in 0..self.links.len() {
            let Some(hinge) = self.model.bodies[i].hinge else { continue };
            let l = self.links[i];
            let p = l.parent.unwrap_or(0);
            // Motor torque plus the joint spring `−k·q` (rest angle 0 as in the XML), evaluated at the
            // start of the physics step: MuJoCo's passive spring force is explicit in every
            // integrator (only damping is implicit in its Euler). Rapier's implicit multibody spring
            // adds `dt²·k` to the DoF's inertia instead, which at the HalfCheetah's dt 0.01 s is 0.024
            // kg·m² on bthigh against an armature of 0.1, and made every joint respond 10–15 % slower
            // than MuJoCo's in the first control step (issue 12).
            let tau = self.torques[k] - hinge.stiffness * (l.angle - self.links[p].angle);
            k += 1;
            self.world.bodies[l.body].add_torque(tau, false);
            self.world.bodies[self.links[p].body].add_torque(-tau, false);
        }
    }

    /// MuJoCo's inertia-box fluid forces, applied at each body's COM in its local frame.
    fn apply_drag(&mut self) {
        let dt = self.model.dt;
        for l in &self.links {
            let rb = &mut self.world.bodies[l.body];
            let rot = *rb.rotation();
            let v = rot.inverse_transform_vector(rb.linvel());
            let w = rb.angvel();
            let [ax, lat, yaw, lin, ang] = l.drag;
            let inv_m = dt / l.mass;
            let fx = drag_1d(v.x, ax, lin, inv_m);
            let fy = drag_1d(v.y, lat, lin, inv_m);
            let tz = drag_1d(w, yaw, ang, dt / l.inertia);
            rb.add_force(rot.transform_vector(Vector::new(fx, fy)), false);
            rb.add_torque(tz, false);
        }
    }

    /// MuJoCo-style `qpos`: root x, root z (or y), root angle, then one angle per hinge.
    pub(crate) fn qpos(&self) -> Vec<f32> {
        let root = &self.world.bodies[self.links[0].body];
        let o = root.position().transform_point(self.root_origin_local);
        let mut q = Vec::with_capacity(self.links.len() + 2);
        q.push(o.x - self.model.root_origin[0]);
        q.push(o.y + self.model.qpos1_offset);
        q.push(self.model.root_sign * self.links[0].angle);
        for l in &self.links[1..] {
            let p = l.parent.unwrap_or(0);
            q.push(self.model.hinge_sign * (l.angle - self.links[p].angle));
        }
        q
    }

    /// MuJoCo-style `qvel`: velocity of the root frame origin, root angular rate, hinge rates.
    pub(crate) fn qvel(&self) -> Vec<f32> {
        let root = &self.world.bodies[self.links[0].body];
        let vels = self.body_velocities();
        let (v0, w0) = vels[0];
        let r = root.rotation().transform_vector(self.root_origin_local);
        let v = v0 + cross(w0, r);
        let mut q = Vec::with_capacity(self.links.len() + 2);
        q.push(v.x);
        q.push(v.y);
        q.push(self.model.root_sign * w0);
        for (i, l) in self.links.iter().enumerate().skip(1) {
            let p = l.parent.unwrap_or(0);
            q.push(self.model.hinge_sign * (vels[i].1 - vels[p].1));
        }
        q
    }

    /// Linear velocity of each link's centre of mass and its angular rate, as the last step ended.
    ///
    /// Rapier writes a multibody link's `RigidBody` velocities only when a substep begins, so after
    /// a step they are those its last substep started with (half a physics step stale on the Hopper
    /// and Walker2d, the whole 10 ms step on the HalfCheetah); the multibody's own generalized
    /// velocities are current, and `J·q̇` maps them to the link. Impulse-jointed bodies (the
    /// Swimmer) are integrated as rigid bodies, whose velocities are current.
    fn body_velocities(&self) -> Vec<(Vector, f32)> {
        if let Some((h, ids)) = &self.multibody
            && let Some((mb, _)) = self.world.multibody_joints.get(*h)
        {
            return ids
                .iter()
                .map(|&id| {
                    let v = mb.body_jacobian(id) * mb.generalized_velocity();
                    (Vector::new(v[0], v[1]), v[2])
                })
                .collect();
        }
        self.links.iter().map(|l| (self.world.bodies[l.body].linvel(), self.world.bodies[l.body].angvel())).collect()
    }

    /// x of MuJoCo's root frame origin (`qpos[0]` before subtracting the rest position).
    pub(crate) fn root_x(&self) -> f32 {
        let root = &self.world.bodies[self.links[0].body];
        root.position().transform_point(self.root_origin_local).x
    }

    /// World-space capsule endpoints and radius of every geom, for rendering and ground checks.
    pub(crate) fn capsules(&self) -> Vec<([f32; 2], [f32; 2], f32)> {
        let mut out = Vec::new();
        for (i, def) in self.model.bodies.iter().enumerate() {
            let pose = self.world.bodies[self.links[i].body].position();
            let com = v2(self.mass_props[i].com);
            for g in &def.geoms {
                let a = pose.transform_point(v2(g.a) - com);
                let b = pose.transform_point(v2(g.b) - com);
                out.push(([a.x, a.y], [b.x, b.y], g.radius));
            }
        }
        out
    }

    /// Largest linear (m/s) and angular (rad/s) body speed.
    pub(crate) fn max_speeds(&self) -> (f32, f32) {
        let mut lin = 0.0f32;
        let mut ang = 0.0f32;
        for (v, w) in self.body_velocities() {
            lin = lin.max(v.length());
            ang = ang.max(w.abs());
        }
        (lin, ang)
    }

    /// Whether every body state is finite.
    pub(crate) fn is_finite(&self) -> bool {
        self.links.iter().all(|l| {
            let rb = &self.world.bodies[l.body];
            rb.translation().is_finite() && rb.linvel().is_finite() && rb.angvel().is_finite() && l.angle.is_finite()
        })
    }

    /// Total linear momentum (kg·m/s), for conservation checks.
    #[cfg(test)]
    pub(crate) fn momentum(&self) -> Vector {
        self.links.iter().zip(self.body_velocities()).map(|(l, (v, _))| v * l.mass).fold(Vector::ZERO, |a, b| a + b)
    }

    /// Mass properties of every body.
    #[cfg(test)]
    pub(crate) fn mass_props(&self) -> &[MassProps] {
        &self.mass_props
    }
}

/// Forward kinematics of the rest pose perturbed by `qpos` noise (rapier sign is irrelevant for symmetric
/// noise): returns, per body, its angle and the shift of its COM from the rest COM.
fn rest_fk(model: &Model, mp: &[MassProps], qpos: &[f32]) -> Vec<(f32, Vector)> {
    // Each body's transform maps rest world points to current world points: x ↦ R(φ)x + t.
    let n = model.bodies.len();
    let mut tf: Vec<(f32, Vector)> = Vec::with_capacity(n);
    let rot = |phi: f32, p: Vector| Vector::new(phi.cos() * p.x - phi.sin() * p.y, phi.sin() * p.x + phi.cos() * p.y);
    let c0 = v2(mp[0].com);
    let phi0 = qpos[2];
    tf.push((phi0, c0 + Vector::new(qpos[0], qpos[1]) - rot(phi0, c0)));
    for (i, def) in model.bodies.iter().enumerate().skip(1) {
        let p = def.parent.unwrap_or(0);
        let (phi_p, t_p) = tf[p];
        let a = def.hinge.map_or(v2(mp[i].com), |h| v2(h.anchor));
        let phi = phi_p + qpos[i + 2];
        tf.push((phi, t_p + rot(phi_p, a) - rot(phi, a)));
    }
    tf.iter()
        .zip(mp)
        .map(|(&(phi, t), m)| {
            let c = v2(m.com);
            (phi, rot(phi, c) + t - c)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planar::model;

    #[test]
    fn wrap_stays_in_range() {
        for a in [-10.0f32, -3.2, -1.0, 0.0, 1.0, 3.2, 10.0] {
            let w = wrap(a);
            assert!(w > -std::f32::consts::PI - 1e-6 && w <= std::f32::consts::PI + 1e-6);
            assert!(
                ((a - w) / std::f32::consts::TAU).fract().abs() < 1e-4
                    || ((a - w) / std::f32::consts::TAU).fract().abs() > 1.0 - 1e-4
            );
        }
    }

    #[test]
    fn swimmer_drag_matches_rapier_md() {
        let (m, i_perp) = model::capsule_mass_inertia(0.1, 0.5, 1000.0);
        let c = drag_coefficients(Fluid { density: 4000.0, viscosity: 0.1 }, m as f32, 0.1738, i_perp as f32);
        assert!((c[0] - 58.6).abs() < 0.5, "{c:?}");
        assert!((c[1] - 389.0).abs() < 2.0, "{c:?}");
        assert!((c[2] - 17.8).abs() < 0.2, "{c:?}");
        assert!((c[3] - 0.46).abs() < 0.01, "{c:?}");
        assert!((c[4] - 0.038).abs() < 0.002, "{c:?}");
    }

    #[test]
    fn drag_never_reverses_velocity() {
        assert_eq!(drag_1d(0.0, 100.0, 1.0, 0.1), 0.0);
        let f = drag_1d(50.0, 1e6, 0.0, 0.01);
        assert!(f < 0.0 && (f.abs() * 0.01) <= 50.0 + 1e-3);
        assert!(drag_1d(-2.0, 10.0, 1.0, 1e-3) > 0.0);
    }

    #[test]
    fn rest_qpos_matches_mujoco() {
        let mut rng = SplitMix64::new(0);
        let sim = Sim::new(&model::hopper(), &mut rng, 0.0, 0.0, false);
        let q = sim.qpos();
        assert_eq!(q.len(), 6);
        assert!(q[0].abs() < 1e-6 && (q[1] - 1.25).abs() < 1e-6, "{q:?}");
        assert!(q[2..].iter().all(|a| a.abs() < 1e-6));
        let sim = Sim::new(&model::halfcheetah(), &mut rng, 0.0, 0.0, false);
        let q = sim.qpos();
        assert!(q[0].abs() < 1e-5 && q[1].abs() < 1e-5, "{q:?}");
    }

    /// Rapier's free multibody does not conserve linear momentum under internal torques; the error is first
    /// order in the substep (rapier.md §5.3). Floating (no gravity, no floor) robots flailing with
    /// `ctrl_k = sin(0.3 t + k)` for 5 s drift by (measured, session 14, explicit Coriolis forces):
    /// Hopper 0.006 m, HalfCheetah 0.107 m, Walker2d 0.019 m (with rapier's linearly implicit term,
    /// until then: 0.38, 0.47, 1.6 m). On the floor, friction absorbs it; this guards against regressions.
    #[test]
    fn floating_multibody_com_drift_stays_bounded() {
        for (mut m, bound) in [(model::hopper(), 0.02), (model::halfcheetah(), 0.25), (model::walker2d(), 0.05)] {
            m.gravity = false;
            m.floor_friction = None;
            let mut rng = SplitMix64::new(1);
            let mut sim = Sim::new(&m, &mut rng, 0.0, 0.0, false);
            let com = |s: &Sim| {
                let total: f32 = s.mass_props().iter().map(|p| p.mass).sum();
                s.links
                    .iter()
                    .map(|l| s.world.bodies[l.body].center_of_mass() * l.mass)
                    .fold(Vector::ZERO, |a, b| a + b)
                    / total
            };
            let c0 = com(&sim);
            let steps = (5.0 / (m.dt * m.frame_skip as f32)) as usize;
            let n = m.num_hinges();
            for t in 0..steps {
                let ctrl: Vec<f32> = (0..n).map(|k| (t as f32 * 0.3 + k as f32).sin()).collect();
                sim.step(&ctrl);
            }
            let drift = (com(&sim) - c0).length();
            assert!(drift < bound, "{} links: COM drifted {drift} m in 5 s", m.bodies.len());
        }
    }

    /// The observed `qvel` is the velocity the last step ended with: with one physics step per control
    /// step, one solver substep and no contact or limit (whose position correction moves the bodies by
    /// more than their velocity), `Δqpos/dt` over that step (semi-implicit Euler moves by the new
    /// velocity). Rapier's multibody `RigidBody` velocities are the substep's start velocities. (The
    /// Swimmer's impulse joints correct positions too, so its `Δqpos/dt` is not its velocity.)
    #[test]
    fn qvel_is_the_end_of_step_velocity() {
        for m in [model::hopper(), model::walker2d(), model::halfcheetah()] {
            let mut m = m;
            m.frame_skip = 1;
            m.solver_iterations = 1;
            m.gravity = false;
            m.floor_friction = None;
            for b in &mut m.bodies {
                if let Some(h) = &mut b.hinge {
                    h.range = None;
                }
            }
            let mut rng = SplitMix64::new(2);
            let mut sim = Sim::new(&m, &mut rng, 0.0, 0.0, false);
            let n = m.num_hinges();
            let ctrl: Vec<f32> = (0..n).map(|k| if k % 2 == 0 { 0.5 } else { -0.4 }).collect();
            for _ in 0..5 {
                sim.step(&ctrl);
            }
            let q0 = sim.qpos();
            sim.step(&ctrl);
            let moved: Vec<f32> = sim.qpos().iter().zip(&q0).map(|(a, b)| (a - b) / m.dt).collect();
            let qvel = sim.qvel();
            let norm = qvel.iter().map(|v| v * v).sum::<f32>().sqrt();
            let err = moved.iter().zip(&qvel).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt() / norm;
            assert!(err < 1e-4, "{}: Δqpos/dt {moved:?}, qvel {qvel:?} ({err:.1e})", m.bodies[0].name);
        }
    }

    #[test]
    fn free_swimmer_conserves_momentum() {
        // No fluid, no gravity, only internal torques: impulse joints must keep the momentum at zero.
        let mut m = model::swimmer();
        m.fluid = None;
        let mut rng = SplitMix64::new(1);
        let mut sim = Sim::new(&m, &mut rng, 0.0, 0.0, false);
        for t in 0..500 {
            let s = (t as f32 * 0.1).sin();
            sim.step(&[s, -s]);
        }
        let p = sim.momentum();
        let total: f32 = sim.mass_props().iter().map(|m| m.mass).sum();
        assert!(p.length() / total < 1e-3, "momentum {p:?}");
    }
}
