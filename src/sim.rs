//! `sim`: a thin, deterministic wrapper over one rapier3d world.
//!
//! Everything physical in the crate steps through [`Sim::step`], so the time base, the solver
//! settings and the contact tuning live in exactly one place (docs/design.md §2). The world is
//! Z-up; the table top is the plane z = 0 and the Panda base sits at the origin on it.

use rapier3d::prelude::*;

/// Physics settings. The defaults are the measured ones of `docs/experiments/physics.md`.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Physics step in seconds. 1/240 keeps grasp slip under 0.2 mm; policies run at 10 Hz.
    pub dt: f32,
    /// TGS-soft substeps per step. 4 is the measured sweet spot of slip against speed.
    pub solver_iterations: usize,
    /// Contact stiffness as a natural frequency (Hz). rapier's 30 Hz default lets 15 g fingers
    /// sink centimetres into an object; 120 Hz brings that to a fraction of a millimetre.
    pub contact_hz: f32,
    /// Contact damping ratio. 1 = critically damped contacts.
    pub contact_damping_ratio: f32,
    /// Gravity along -z, m/s².
    pub gravity: f32,
    /// Add the table (and the floor below it).
    pub table: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 240.0,
            solver_iterations: 4,
            contact_hz: 120.0,
            contact_damping_ratio: 1.0,
            gravity: 9.81,
            table: true,
        }
    }
}

/// Friction coefficients of docs/design.md §2.
pub mod friction {
    /// Finger pads and manipulated objects (MuJoCo's default).
    pub const GRIP: f32 = 1.0;
    /// The table top. Combined with `Min`, so an object slides on the table at 0.5.
    pub const TABLE: f32 = 0.5;
}

/// Table geometry: a slab whose top face is z = 0.
pub mod table {
    /// Half extents of the table slab (m).
    pub const HALF_EXTENTS: [f32; 3] = [0.65, 0.75, 0.02];
    /// Centre of the slab in x: it spans x ∈ [-0.3, 1.0] in front of the robot base.
    pub const CENTER_X: f32 = 0.35;
    /// Height of the floor below the table top (m).
    pub const FLOOR_Z: f32 = -0.75;
}

/// Collision groups. Only one pair is filtered: the Panda's base links overlap the table at the
/// mount (as the real arm sits on it) and cannot reach it otherwise.
pub mod groups {
    use rapier3d::prelude::{Group, InteractionGroups, InteractionTestMode};

    pub const TABLE: Group = Group::GROUP_1;
    pub const ROBOT_BASE: Group = Group::GROUP_2;
    pub const ROBOT: Group = Group::GROUP_3;
    pub const OBJECT: Group = Group::GROUP_4;
    pub const HAND: Group = Group::GROUP_5;

    const fn make(member: Group, filter: Group) -> InteractionGroups {
        InteractionGroups::new(member, filter, InteractionTestMode::And)
    }
    pub const fn table() -> InteractionGroups {
        make(TABLE, Group::ALL.difference(ROBOT_BASE))
    }
    pub const fn robot_base() -> InteractionGroups {
        make(ROBOT_BASE, Group::ALL.difference(TABLE))
    }
    pub const fn robot() -> InteractionGroups {
        make(ROBOT, Group::ALL)
    }
    pub const fn object() -> InteractionGroups {
        make(OBJECT, Group::ALL)
    }
    pub const fn hand() -> InteractionGroups {
        make(HAND, Group::ALL)
    }
}

/// The hook flag that exempts a collider's pairs from contact recycling (see
/// [`Sim::exact_multibody_contacts`]); a no-op under the hooks `()` that `Sim` steps with.
const EXACT_CONTACTS: ActiveHooks = ActiveHooks::MODIFY_SOLVER_CONTACTS;

/// One rapier world plus the step counter that defines sim time.
pub struct Sim {
    /// The rapier state. Public so that embodiments and tasks can add bodies and read poses;
    /// only [`Sim::step`] advances it.
    pub world: PhysicsWorld,
    steps: u64,
    config: SimConfig,
}

/// The full dynamic state of a [`Sim`]: bodies, colliders, joints, islands, the broad and narrow
/// phases (which hold contact warm-start impulses). Restoring it makes the following steps
/// bit-identical to those after the moment it was taken.
#[derive(Clone)]
pub struct Snapshot {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    steps: u64,
}

impl Sim {
    /// A world with the configured solver, contacts and gravity, and (optionally) the table.
    pub fn new(config: SimConfig) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -config.gravity);
        let params = &mut world.integration_parameters;
        params.dt = config.dt;
        params.num_solver_iterations = config.solver_iterations;
        params.contact_softness =
            SpringCoefficients::new(config.contact_hz, config.contact_damping_ratio);
        let mut sim = Self {
            world,
            steps: 0,
            config,
        };
        if sim.config.table {
            sim.add_table();
        }
        sim
    }

    fn add_table(&mut self) {
        let [hx, hy, hz] = table::HALF_EXTENTS;
        self.world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(table::CENTER_X, 0.0, -hz)),
            ColliderBuilder::cuboid(hx, hy, hz)
                .friction(friction::TABLE)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(groups::table()),
        );
        self.world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, table::FLOOR_Z - 0.05)),
            ColliderBuilder::cuboid(5.0, 5.0, 0.05)
                .friction(friction::TABLE)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(groups::table()),
        );
    }

    /// The one place that advances physics.
    pub fn step(&mut self) {
        self.exact_multibody_contacts();
        self.world.step();
        self.steps += 1;
    }

    /// Exempt every multibody link's colliders (the Panda's fingers, the hand's phalanges) from
    /// rapier's contact recycling, once per collider.
    ///
    /// rapier 0.36 keeps a touching pair's contact points until the pair's relative pose has
    /// drifted by `contact_recycle_distance`, 5 cm at our length unit. On mug-on-rack the
    /// closing pads kept the manifolds made while they passed the rim ~10 mm from the walls,
    /// stalled on them and "held" the mug through them (docs/experiments/physics.md has the
    /// figures). rapier never recycles a pair
    /// with physics hooks, and `Sim` steps with the no-op hooks `()`, so the flag costs one
    /// no-op call per manifold. Recycling stays on for the other pairs (objects resting on
    /// the table), which every expert was measured with; turning it off altogether dropped the
    /// hand's egg pinch (`tests/physics/hand_grasp.rs`).
    fn exact_multibody_contacts(&mut self) {
        let w = &mut self.world;
        for mb in w.multibody_joints.multibodies() {
            for link in mb.links() {
                let Some(body) = w.bodies.get(link.rigid_body_handle()) else {
                    continue;
                };
                for &c in body.colliders() {
                    let exempt = w
                        .colliders
                        .get(c)
                        .is_none_or(|col| col.active_hooks().contains(EXACT_CONTACTS));
                    if !exempt && let Some(col) = w.colliders.get_mut(c) {
                        col.set_active_hooks(col.active_hooks() | EXACT_CONTACTS);
                    }
                }
            }
        }
    }

    /// Physics steps taken since creation (or since the restored snapshot was taken).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Sim time in seconds: steps × dt, never wall time.
    pub fn time(&self) -> f64 {
        self.time_ns() as f64 * 1e-9
    }

    /// Sim time in nanoseconds, for timestamps. Exact when 1/dt is a whole rate (240 Hz):
    /// an f32 dt summed 240 times is not exactly one second.
    pub fn time_ns(&self) -> u64 {
        let rate = 1.0 / self.config.dt as f64;
        if (rate - rate.round()).abs() < 1e-3 {
            self.steps * 1_000_000_000 / rate.round() as u64
        } else {
            (self.steps as f64 * self.config.dt as f64 * 1e9).round() as u64
        }
    }

    pub fn dt(&self) -> f32 {
        self.config.dt
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Copy the full dynamic state.
    pub fn snapshot(&self) -> Snapshot {
        let w = &self.world;
        Snapshot {
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            steps: self.steps,
        }
    }

    /// Return to a snapshot taken from this sim (or one built the same way).
    pub fn restore(&mut self, s: &Snapshot) {
        let w = &mut self.world;
        w.bodies = s.bodies.clone();
        w.colliders = s.colliders.clone();
        w.impulse_joints = s.impulse_joints.clone();
        w.multibody_joints = s.multibody_joints.clone();
        w.islands = s.islands.clone();
        w.broad_phase = s.broad_phase.clone();
        w.narrow_phase = s.narrow_phase.clone();
        // Solver and CCD workspaces carry no state between steps that changes results,
        // but fresh ones make that independent of rapier internals.
        w.physics_pipeline = PhysicsPipeline::new();
        w.ccd_solver = CCDSolver::new();
        self.steps = s.steps;
    }

    /// Bit patterns of every rigid-body pose, in handle order: the determinism fingerprint
    /// that tests compare with `==`.
    pub fn pose_bits(&self) -> Vec<u32> {
        let mut out = Vec::new();
        for (_, b) in self.world.bodies.iter() {
            let p = b.position();
            out.extend(p.translation.to_array().map(f32::to_bits));
            out.extend(p.rotation.to_array().map(f32::to_bits));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drop_box(sim: &mut Sim) -> RigidBodyHandle {
        sim.world
            .insert(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(0.4, 0.05, 0.2))
                    .rotation(Vector::new(0.3, 0.2, 0.1)),
                ColliderBuilder::cuboid(0.025, 0.025, 0.025)
                    .mass(0.1)
                    .friction(friction::GRIP),
            )
            .0
    }

    #[test]
    fn box_comes_to_rest_on_the_table_top() {
        let mut sim = Sim::new(SimConfig::default());
        let b = drop_box(&mut sim);
        for _ in 0..480 {
            sim.step();
        }
        let z = sim.world.bodies[b].translation().z;
        assert!((z - 0.025).abs() < 1e-3, "box centre at z = {z}");
        assert!((sim.time() - 2.0).abs() < 1e-9);
    }

    #[test]
    fn restore_replays_bit_identically() {
        let mut sim = Sim::new(SimConfig::default());
        drop_box(&mut sim);
        for _ in 0..30 {
            sim.step();
        }
        let snap = sim.snapshot();
        for _ in 0..100 {
            sim.step();
        }
        let first = sim.pose_bits();
        sim.restore(&snap);
        assert_eq!(sim.steps(), 30);
        for _ in 0..100 {
            sim.step();
        }
        assert_eq!(first, sim.pose_bits());
    }
}
