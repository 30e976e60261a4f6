//! A MuJoCo-style articulated robot on a rapier3d multibody: the model description (bodies, hinges,
//! geoms, all given in world coordinates of the rest pose, as MuJoCo's `<body pos>` chain resolves
//! them) and the runtime that builds it, applies motor torques and reads generalized coordinates.
//!
//! Every body frame sits at its MuJoCo body origin and is world-aligned at rest, so a hinge angle of
//! zero is MuJoCo's `qpos0` and the joint-local axis equals the rest-pose world axis.

use rapier3d::prelude::*;

/// Contact group of the robot's colliders.
const ROBOT: Group = Group::GROUP_1;
/// Contact group of the floor.
const FLOOR: Group = Group::GROUP_2;

/// A collision shape in world coordinates of the rest pose.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Shape {
    /// MuJoCo `capsule` with `fromto`.
    Capsule { a: Vector, b: Vector, radius: f32 },
    /// MuJoCo `sphere` at a position.
    Sphere { center: Vector, radius: f32 },
}

/// A MuJoCo hinge joint (`type="hinge"`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hinge {
    /// Axis in the rest pose (normalised when built).
    pub axis: Vector,
    /// Joint position in world coordinates of the rest pose.
    pub anchor: Vector,
    /// `range` in radians.
    pub range: [f32; 2],
    /// MuJoCo `armature` (kg·m²), added to the DoF's diagonal of the mass matrix.
    pub armature: f32,
    /// MuJoCo `damping` (N·m·s/rad), implicit.
    pub damping: f32,
    /// MuJoCo `stiffness` (N·m/rad) towards angle 0, implicit.
    pub stiffness: f32,
}

/// How a body is attached to its parent.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Attach {
    /// The root: a free joint.
    Free,
    /// A hinge (one DoF).
    Hinge(Hinge),
    /// No joint: MuJoCo welds the body to its parent (e.g. the humanoid's feet).
    Weld,
}

/// One rapier body of the robot.
#[derive(Debug, Clone)]
pub(crate) struct Link {
    /// Index of the parent link (`None` for the root only).
    pub parent: Option<usize>,
    /// Body origin in world coordinates of the rest pose.
    pub origin: Vector,
    /// The joint to the parent.
    pub attach: Attach,
    /// The geoms (none for the massless links of multi-hinge bodies).
    pub shapes: Vec<Shape>,
}

/// Physics settings of a model.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Physics {
    /// Physics time step (MuJoCo `timestep`).
    pub dt: f32,
    /// Rapier substeps per physics step. Each substep rebuilds and factorises the multibody's mass
    /// matrix, which is most of the cost of a step.
    pub solver_iterations: usize,
    /// PGS iterations on the contact and limit constraints inside each substep (rapier's
    /// `num_internal_pgs_iterations`, default 1). They reuse the substep's factorised mass matrix, so
    /// they are cheap; with one substep, 4 of them keep contacts about as shallow as 2 substeps did.
    pub pgs_iterations: usize,
    /// Unbiased ("relax") sweeps after the position update in each substep (rapier's
    /// `num_internal_stabilization_iterations`, default 1). Rapier solves friction in these sweeps
    /// only, so this is also the number of friction sweeps per substep.
    pub stabilization_iterations: usize,
    /// Geom density (kg/m³).
    pub density: f32,
    /// Sliding friction of robot–floor contacts (MuJoCo takes the maximum of the pair).
    pub floor_friction: f32,
    /// Rapier's contact prediction distance (m).
    pub prediction_distance: f32,
    /// MuJoCo's soft contact model for the robot–floor contacts (the vendored rapier's
    /// `IntegrationParameters::mujoco_contacts`: the XML's `solref`, `solimp`, summed `margin` and
    /// `condim 3` pyramid), or `None` for rapier's own contacts.
    pub mujoco_contacts: Option<MujocoContacts>,
    /// MuJoCo's `body_invweight0[0]` of each link, in link order (empty: the world's
    /// `MujocoContacts::invweight` for every link). Only read with [`Self::mujoco_contacts`].
    pub body_invweight: &'static [f32],
    /// MuJoCo's soft joint limits (the vendored rapier's `IntegrationParameters::mujoco_limits`:
    /// `solreflimit`, `solimplimit`), or `None` for rapier's (speculative) limits.
    pub mujoco_limits: Option<MujocoContacts>,
    /// MuJoCo's `dof_invweight0` of each hinge, in model order. Only read with
    /// [`Self::mujoco_limits`].
    pub dof_invweight: &'static [f32],
    /// Whether the robot collides with itself (MuJoCo `contype`/`conaffinity` 1 on every geom), except
    /// between a body and its parent body as MuJoCo excludes them. Self contacts are frictionless, as
    /// with the Humanoid's `condim 1`.
    pub self_collision: bool,
    /// MuJoCo's semi-implicit Euler integration of the multibody (the vendored rapier's
    /// `IntegrationParameters::multibody_explicit_coriolis` and `multibody_root_about_com`):
    /// Coriolis, centrifugal and gyroscopic forces explicit instead of rapier's linearly implicit
    /// term, and the free root turned about its centre of mass instead of its origin (a root whose
    /// COM is off its origin, the Humanoid's torso, otherwise drifts whenever it turns).
    pub mujoco_euler: bool,
    /// Each of MuJoCo's soft contact and limit rows advanced by the exact solution of its own
    /// dynamics over the step (the vendored rapier's `IntegrationParameters::mujoco_exact_rows`),
    /// as MuJoCo's RK4 resolves them, instead of its Euler step: for a model MuJoCo integrates with
    /// RK4 at a timestep where `dt·b` is near 1 (the Ant).
    pub mujoco_exact_rows: bool,
}

/// Separation (m) beyond which a solver contact of a self-colliding robot (the Humanoid) is dropped,
/// robot–robot and robot–floor alike. The contacts are recomputed every physics step, and a speculative
/// contact at separation `d` only pushes when the two bodies close faster than `d / dt`: 0.05 m at the
/// Humanoid's dt 0.003 s is 16.7 m/s, above every body speed measured under random and bang-bang actions
/// (11 m/s), so the dropped constraints are ones that could not act (the 100k-step stress runs give the
/// same figures to the last digit with and without the cut). Each cost a multibody mass-matrix solve: 5
/// of the 6 self-contacts per step, and the floor contacts of limbs hanging above it. The Ant (dt 0.01 s,
/// feet up to 15 m/s) keeps the whole 0.1 m prediction distance.
const CONTACT_REACH: f32 = 0.05;

/// Contact filter for self-collisions: MuJoCo never lets a body touch its parent body. Rapier's own
/// parent/child rule cannot see across the massless links of multi-hinge bodies, so the excluded
/// pairs are listed here, by rigid-body handle. It also drops contacts farther apart than
/// [`CONTACT_REACH`].
struct SelfCollision {
    /// `(handle index, handle index)` of each excluded body pair, smaller index first, sorted.
    excluded: Vec<(u32, u32)>,
}

impl PhysicsHooks for SelfCollision {
    fn filter_contact_pair(&self, c: &PairFilterContext) -> Option<SolverFlags> {
        if let (Some(a), Some(b)) = (c.rigid_body1, c.rigid_body2) {
            let (a, b) = (a.into_raw_parts().0, b.into_raw_parts().0);
            if self.excluded.binary_search(&(a.min(b), a.max(b))).is_ok() {
                return None;
            }
        }
        Some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }

    fn modify_solver_contacts(&self, c: &mut ContactModificationContext) {
        if let ModifiableContacts::Rigid(m) = &mut c.contacts {
            m.solver_contacts.retain(|sc| sc.dist <= CONTACT_REACH);
        }
    }
}

/// A body's inertia tensor about its centre of mass, in world axes.
pub(crate) fn world_inertia(rb: &RigidBody) -> rapier3d::glamx::Mat3 {
    let r = rapier3d::glamx::Mat3::from_quat(*rb.rotation());
    r * rb.mass_properties().local_mprops.reconstruct_inertia_matrix() * r.transpose()
}

/// The built world and the handles needed to drive and read it.
pub(crate) struct Rig {
    /// The rapier world: floor and robot.
    pub world: PhysicsWorld,
    /// Rigid body of each [`Link`], same order.
    pub bodies: Vec<RigidBodyHandle>,
    /// Index of each link's first DoF in the multibody's generalized vectors (root: 0..6).
    pub dof: Vec<usize>,
    /// Multibody link id of each link.
    link_ids: Vec<usize>,
    /// Any joint handle of the multibody, to look it up.
    handle: MultibodyJointHandle,
    /// The hinge links in model order, with their rest-pose axis.
    hinges: Vec<(usize, Vector)>,
    /// The self-collision filter, when the model collides with itself.
    hooks: Option<SelfCollision>,
    /// Motor work since the build (J): `Σ τ·Δq` over every physics step.
    work: f64,
}

/// Errors building a robot; only a malformed model description can cause them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BuildError {
    /// A link other than the first has no parent, or a parent after itself.
    Topology,
    /// Rapier refused a joint.
    Joint,
}

impl Rig {
    /// Builds the robot with its root at `root_pose` (the pose of link 0's origin).
    pub(crate) fn build(links: &[Link], physics: Physics, root_pose: Pose) -> Result<Self, BuildError> {
        let mut world = PhysicsWorld::new();
        // A robot has at most 20 colliders: the broad-phase tree's quality never matters, and its
        // incremental re-optimisation cost 5% of a HalfCheetah step. Same pairs either way.
        world.broad_phase = BroadPhaseBvh::with_optimization_strategy(BvhOptimizationStrategy::None);
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = physics.dt;
        world.integration_parameters.num_solver_iterations = physics.solver_iterations;
        world.integration_parameters.num_internal_pgs_iterations = physics.pgs_iterations;
        // Contacts are found once per step; a wide prediction distance creates them before a fast
        // leg (5–7 m/s, 5 cm per step) reaches the floor, which otherwise lets it sink 7 cm deep.
        world.integration_parameters.normalized_prediction_distance = physics.prediction_distance;
        world.integration_parameters.num_internal_stabilization_iterations = physics.stabilization_iterations;
        // A joint limit acts as soon as the joint would reach it within the step (the vendored rapier's
        // opt-in `speculative_joint_limits`, `../vendor/rapier/README.md`), not only once it is past it:
        // upstream's rule releases a joint that a motor holds against its limit on every other step,
        // and that 50 Hz chatter made the Ant walk off under a constant action.
        world.integration_parameters.speculative_joint_limits = true;
        world.integration_parameters.mujoco_contacts = physics.mujoco_contacts;
        world.integration_parameters.mujoco_limits = physics.mujoco_limits;
        world.integration_parameters.multibody_explicit_coriolis = physics.mujoco_euler;
        world.integration_parameters.mujoco_exact_rows = physics.mujoco_exact_rows;
        world.integration_parameters.multibody_root_about_com = physics.mujoco_euler;

        let floor = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(
            ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
                .friction(physics.floor_friction)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(InteractionGroups::new(FLOOR, ROBOT, InteractionTestMode::And)),
            Some(floor),
        );

        let root_origin = links.first().ok_or(BuildError::Topology)?.origin;
        // The rest pose is placed relative to the root; forward kinematics then moves every link.
        let place = |p: Vector| root_pose.transform_point(p - root_origin);
        let (robot_filter, hooks) = if physics.self_collision {
            (ROBOT | FLOOR, ActiveHooks::FILTER_CONTACT_PAIRS | ActiveHooks::MODIFY_SOLVER_CONTACTS)
        } else {
            (FLOOR, ActiveHooks::empty())
        };
        let mut bodies = Vec::with_capacity(links.len());
        for link in links {
            let mut rb = RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(place(link.origin), root_pose.rotation))
                .can_sleep(false);
            if physics.mujoco_contacts.is_some()
                && let Some(&w) = physics.body_invweight.get(bodies.len())
            {
                rb = rb.mujoco_invweight(w);
            }
            let h = world.insert_body(rb);
            // MuJoCo orients a capsule's contact pyramid along its axis; a body of one capsule
            // gets that axis (body frames are world-aligned at rest, so it is the rest-pose one).
            if physics.mujoco_contacts.is_some()
                && let [Shape::Capsule { a, b, .. }] = link.shapes[..]
                && let Some(body) = world.bodies.get_mut(h)
            {
                body.set_mujoco_contact_axis(Some((b - a).normalize()));
            }
            for shape in &link.shapes {
                let co = match *shape {
                    Shape::Capsule { a, b, radius } => {
                        ColliderBuilder::capsule_from_endpoints(a - link.origin, b - link.origin, radius)
                    }
                    Shape::Sphere { center, radius } => ColliderBuilder::ball(radius).translation(center - link.origin),
                };
                world.insert_collider(
                    co.density(physics.density)
                        // Robot friction 0 under the `Max` rule: the floor's value decides.
                        .friction(0.0)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .collision_groups(InteractionGroups::new(ROBOT, robot_filter, InteractionTestMode::And))
                        .active_hooks(hooks),
                    Some(h),
                );
            }
            bodies.push(h);
        }

        let mut handle = None;
        let mut hinges = Vec::new();
        for (i, link) in links.iter().enumerate().skip(1) {
            let p = link.parent.filter(|&p| p < i).ok_or(BuildError::Topology)?;
            let parent_origin = links[p].origin;
            let joint: GenericJoint = match link.attach {
                Attach::Free => return Err(BuildError::Topology),
                Attach::Hinge(h) => {
                    let axis = h.axis.normalize();
                    let mut joint: GenericJoint = RevoluteJointBuilder::new(axis)
                        .local_anchor1(h.anchor - parent_origin)
                        .local_anchor2(h.anchor - link.origin)
                        .limits(h.range)
                        .contacts_enabled(false)
                        .into();
                    if physics.mujoco_limits.is_some() {
                        joint.mujoco_limit_invweight = physics.dof_invweight.get(hinges.len()).copied();
                    }
                    hinges.push((i, axis));
                    joint
                }
                Attach::Weld => FixedJointBuilder::new()
                    .local_anchor1(link.origin - parent_origin)
                    .local_anchor2(Vector::ZERO)
                    .contacts_enabled(false)
                    .into(),
            };
            let jh = world.insert_multibody_joint(bodies[p], bodies[i], joint).ok_or(BuildError::Joint)?;
            handle.get_or_insert(jh);
        }
        let handle = handle.ok_or(BuildError::Topology)?;

        let mut link_ids = Vec::with_capacity(links.len());
        let mut dof = Vec::with_capacity(links.len());
        {
            let mbs = &mut world.multibody_joints;
            for &b in &bodies {
                link_ids.push(mbs.rigid_body_link(b).ok_or(BuildError::Joint)?.id);
            }
            let (mb, _) = mbs.get_mut(handle).ok_or(BuildError::Joint)?;
            for &id in &link_ids {
                dof.push(mb.link(id).ok_or(BuildError::Joint)?.assembly_id());
            }
            // Rapier gives every angular DoF (the free root's too) a default damping of 0.1; MuJoCo's
            // root has none, so every entry is overwritten.
            mb.damping_mut().fill(0.0);
            mb.armature_mut().fill(0.0);
            for (link, &d) in links.iter().zip(&dof) {
                if let Attach::Hinge(h) = link.attach {
                    mb.damping_mut()[d] = h.damping;
                    mb.armature_mut()[d] = h.armature;
                }
            }
            for (link, &id) in links.iter().zip(&link_ids) {
                if let Attach::Hinge(h) = link.attach
                    && h.stiffness != 0.0
                {
                    // Spring reference 0 is MuJoCo's `springref` default.
                    mb.link_mut(id).ok_or(BuildError::Joint)?.joint.set_spring(3, h.stiffness, 0.0);
                }
            }
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
        let hooks = physics.self_collision.then(|| {
            let mut excluded = Vec::new();
            for (i, link) in links.iter().enumerate() {
                // MuJoCo's parent body: the nearest ancestor with geoms (massless links have none).
                let mut p = link.parent;
                while let Some(k) = p.filter(|&k| links[k].shapes.is_empty()) {
                    p = links[k].parent;
                }
                if let Some(p) = p {
                    let (a, b) = (bodies[i].into_raw_parts().0, bodies[p].into_raw_parts().0);
                    excluded.push((a.min(b), a.max(b)));
                }
            }
            excluded.sort_unstable();
            SelfCollision { excluded }
        });
        Ok(Self { world, bodies, dof, link_ids, handle, hinges, hooks, work: 0.0 })
    }

    fn multibody(&self) -> &Multibody {
        // The handle was validated in `build` and joints are never removed.
        match self.world.multibody_joints.get(self.handle) {
            Some((mb, _)) => mb,
            None => unreachable!("robot multibody vanished"),
        }
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        match self.world.multibody_joints.get_mut(self.handle) {
            Some((mb, _)) => mb,
            None => unreachable!("robot multibody vanished"),
        }
    }

    /// Number of hinges.
    pub(crate) fn num_hinges(&self) -> usize {
        self.hinges.len()
    }

    /// Angle of hinge `k` (model order), radians, MuJoCo's sign convention.
    pub(crate) fn hinge_angle(&self, k: usize) -> f32 {
        let (i, _) = self.hinges[k];
        self.multibody().link(self.link_ids[i]).map_or(f32::NAN, |l| l.joint().coords()[3])
    }

    /// Angular rate of hinge `k` (model order), rad/s.
    pub(crate) fn hinge_rate(&self, k: usize) -> f32 {
        let (i, _) = self.hinges[k];
        self.multibody().generalized_velocity()[self.dof[i]]
    }

    /// Sets the motor torque of every hinge (model order) for the coming physics steps.
    pub(crate) fn step_with_torques(&mut self, links: &[Link], torques: &[f32]) {
        for &b in &self.bodies {
            if let Some(rb) = self.world.bodies.get_mut(b) {
                rb.reset_forces(false);
                rb.reset_torques(false);
            }
        }
        for (k, &tau) in torques.iter().enumerate() {
            let (i, axis) = self.hinges[k];
            let Some(p) = links[i].parent else { continue };
            // Equal and opposite torques about the hinge's current world axis project (through Jᵀ)
            // onto exactly this DoF's generalized force.
            let Some(parent_rot) = self.world.bodies.get(self.bodies[p]).map(|rb| *rb.rotation()) else {
                continue;
            };
            let t = parent_rot * axis * tau;
            if let Some(rb) = self.world.bodies.get_mut(self.bodies[i]) {
                rb.add_torque(t, false);
            }
            if let Some(rb) = self.world.bodies.get_mut(self.bodies[p]) {
                rb.add_torque(-t, false);
            }
        }
        // The torques are constant over the step, so their work is `Σ τ·Δq`.
        let power = |rig: &Self| -> f64 {
            torques.iter().enumerate().map(|(k, &t)| f64::from(t) * f64::from(rig.hinge_angle(k))).sum()
        };
        let before = power(self);
        match &self.hooks {
            Some(h) => self.world.step_with_events(h, &()),
            None => self.world.step(),
        }
        self.work += power(self) - before;
    }

    /// Kinetic and potential energy of the robot and the motor work since the build.
    pub(crate) fn energy(&self, links: &[Link]) -> crate::Energy {
        let g = self.world.gravity;
        let (mut kinetic, mut potential) = (0.0f64, 0.0f64);
        for (i, rb) in self.bodies.iter().enumerate().filter_map(|(i, &b)| Some((i, self.world.bodies.get(b)?))) {
            let (v, w) = self.body_velocity(i);
            kinetic += 0.5 * f64::from(rb.mass() * v.length_squared() + w.dot(world_inertia(rb) * w));
            potential -= f64::from(rb.mass() * g.dot(rb.center_of_mass()));
        }
        for (k, &(i, _)) in self.hinges.iter().enumerate() {
            if let Attach::Hinge(h) = links[i].attach {
                let (q, qd) = (f64::from(self.hinge_angle(k)), f64::from(self.hinge_rate(k)));
                kinetic += 0.5 * f64::from(h.armature) * qd * qd;
                potential += 0.5 * f64::from(h.stiffness) * q * q;
            }
        }
        crate::Energy { kinetic, potential, actuator_work: self.work }
    }

    /// Sets the initial joint displacements (one per hinge, model order) and the generalized
    /// velocity vector (root linear velocity of its origin and world angular velocity, then hinges),
    /// then recomputes every link pose.
    pub(crate) fn set_state(&mut self, hinge_q: &[f32], qvel: &[f32]) {
        let hinge_dofs: Vec<usize> = self.hinges.iter().map(|&(i, _)| self.dof[i]).collect();
        let mb = self.multibody_mut();
        let mut disp = vec![0.0; mb.ndofs()];
        for (&d, &q) in hinge_dofs.iter().zip(hinge_q) {
            disp[d] = q;
        }
        mb.apply_displacements(&disp);
        {
            let mut v = mb.generalized_velocity_mut();
            for (k, &x) in qvel.iter().enumerate().take(6) {
                v[k] = x;
            }
        }
        // Hinge velocities are given in model order, after the 6 root entries.
        if qvel.len() > 6 {
            let mut v = mb.generalized_velocity_mut();
            for (&d, &x) in hinge_dofs.iter().zip(&qvel[6..]) {
                v[d] = x;
            }
        }
        let Rig { world, handle, .. } = self;
        if let Some((mb, _)) = world.multibody_joints.get_mut(*handle) {
            mb.forward_kinematics(&world.bodies, false);
            mb.update_rigid_bodies(&mut world.bodies, false);
        }
    }

    /// The rigid body of link `i`.
    pub(crate) fn body(&self, i: usize) -> Option<&RigidBody> {
        self.world.bodies.get(self.bodies[i])
    }

    /// The centre-of-mass velocity and angular velocity (world axes) of link `i` now, from the
    /// multibody's generalized velocities. Rapier writes a link's `RigidBody` velocities only when
    /// a step begins, so after a step `RigidBody::linvel`/`angvel` are the step's start velocities
    /// (one physics step stale), and after `set_state` they are not set at all.
    pub(crate) fn body_velocity(&self, i: usize) -> (Vector, Vector) {
        let mb = self.multibody();
        let v = mb.body_jacobian(self.link_ids[i]) * mb.generalized_velocity();
        (Vector::new(v[0], v[1], v[2]), Vector::new(v[3], v[4], v[5]))
    }

    /// The MuJoCo-style `qpos` (origin position, quaternion w x y z) and `qvel` (origin velocity in
    /// world axes, angular velocity in body axes) of link `i` (the root, for a free robot).
    pub(crate) fn root_state(&self, i: usize) -> Option<([f32; 7], [f32; 6])> {
        let rb = self.body(i)?;
        let (v, w) = self.body_velocity(i);
        Some(super::root_state(rb, v, w))
    }
}

#[cfg(test)]
impl Rig {
    /// The lowest point of any robot collider (bottom of its bounding box), metres.
    pub(crate) fn lowest_point(&self) -> f32 {
        self.world
            .colliders
            .iter()
            .filter(|(_, co)| co.parent().is_some_and(|p| self.bodies.contains(&p)))
            .map(|(_, co)| co.compute_aabb().mins.z)
            .fold(f32::INFINITY, f32::min)
    }

    /// The largest centre-of-mass speed and angular speed over the robot's bodies.
    pub(crate) fn max_speeds(&self) -> (f32, f32) {
        (0..self.bodies.len())
            .map(|i| self.body_velocity(i))
            .fold((0.0, 0.0), |(v, w), (lin, ang)| (f32::max(v, lin.length()), f32::max(w, ang.length())))
    }

    /// Link pairs (smaller index first) of the robot that touch each other now.
    pub(crate) fn self_contacts(&self) -> Vec<(usize, usize)> {
        let link_of = |c: ColliderHandle| {
            let parent = self.world.colliders.get(c)?.parent()?;
            self.bodies.iter().position(|&b| b == parent)
        };
        self.world
            .contact_pairs()
            .filter(|p| p.has_any_active_contact())
            .filter_map(|p| Some((link_of(p.collider1)?, link_of(p.collider2)?)))
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect()
    }

    /// Adds `v` to the root's linear velocity (a push of the whole robot).
    pub(crate) fn push(&mut self, v: Vector) {
        let mb = self.multibody_mut();
        let mut g = mb.generalized_velocity_mut();
        for k in 0..3 {
            g[k] += v[k];
        }
    }

    /// The hinges' ranges and current angles, model order.
    pub(crate) fn limit_violation(&self, links: &[Link]) -> f32 {
        let mut worst = 0.0f32;
        for (k, &(i, _)) in self.hinges.iter().enumerate() {
            if let Attach::Hinge(h) = links[i].attach {
                let q = self.hinge_angle(k);
                worst = worst.max(h.range[0] - q).max(q - h.range[1]);
            }
        }
        worst
    }
}
