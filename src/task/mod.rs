//! `task`: one trait, one registry, and per task only what differs from the others.
//!
//! A task is its scene file (`scenes/<name>.toml`: objects, ranges, tolerances, keypoints) plus
//! a small value implementing [`Task`]: the success test and the expert's plan. Building the
//! world, randomizing the start, reading keypoints and running episodes are shared.

pub mod bottle_upright;
pub mod close_drawer;
pub mod contact;
pub mod mug_on_rack;
pub mod phase;
pub mod push_plate;
pub mod scene;
pub mod serve_egg;
pub mod support;

use crate::embodiment::gap::Gap;
use crate::expert::Waypoint;
use crate::expert::human::HumanWaypoint;
use crate::sim::Sim;
use nalgebra::{Isometry3, Point3, Vector3};
pub use scene::{Scene, SceneError, SceneInstance, StartState};

/// A manipulation task.
pub trait Task: Send + Sync {
    /// The parsed scene file.
    fn scene(&self) -> &Scene;
    /// The CLI name, e.g. `push-plate` (the scene's name, checked against the registry).
    fn name(&self) -> &str {
        &self.scene().name
    }
    /// Whether the task is achieved in the current state.
    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool;
    /// The task's phases, for failure breakdowns ([`phase::PICK`] or [`phase::PUSH`]).
    fn phases(&self) -> &'static phase::Phases;
    /// Which of [`Task::phases`] the current state is in, and whether the object is held or
    /// upset: read after every control step of a rollout.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress;
    /// The robot expert's TCP waypoints from this start, with operator noise drawn from `rng`.
    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint>;
    /// The task's own human mismatches (side grasps, flat-hand pushes, in-hand rolls), applied
    /// to the robot plan re-expressed for the hand. The generic knobs of the gap (speed, wrist
    /// roll, reach, style, observation noise) are applied afterwards by the shared mechanism.
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        h.plan
    }
    /// How a policy sees and acts on this task ([`PolicyView`]); the training profile takes
    /// its observation frame and execution horizon from it.
    fn policy_view(&self) -> PolicyView {
        PolicyView::default()
    }
}

/// How a policy sees a task and how long it commits to a chunk: per task family, chosen on
/// validation seeds (docs/experiments/policy.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct PolicyView {
    /// The frame of the task's keypoints.
    pub keypoints: KeypointView,
    /// Actions executed per predicted chunk (T_a); `None` keeps the profile's.
    pub execute: Option<usize>,
}

impl PolicyView {
    /// A pick-and-place task: chunks of 8 steps carry a grasp or a release through its dwell
    /// instead of re-planning halfway, where two frames cannot tell a dwell from a stall.
    pub const fn pick(keypoints: KeypointView) -> Self {
        Self {
            keypoints,
            execute: Some(8),
        }
    }
}

/// The frame in which a policy sees a task's keypoints, chosen per task family on validation
/// seeds (docs/experiments/policy.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum KeypointView {
    /// As recorded, in the world frame: what must be precise is fixed in the world (a push's
    /// target zone, a drawer's stop), so the end of every demo is one constant absolute action.
    #[default]
    World,
    /// Seen from the grasp point: what must be precise is where the gripper closes on an object
    /// it picks up, which is a small offset in this frame wherever the object lies.
    FromGrasp,
    /// Both: as recorded, then seen from the grasp point. For a task where the gripper must
    /// meet two things in turn, one it picks up and one fixed in the world that it puts the
    /// first on (the mug's handle onto the rack's peg).
    Both,
}

/// What [`Task::human_variant`] works from: the start, the gap, the episode's random stream
/// and the robot plan re-expressed for the hand.
pub struct HumanPlan<'a> {
    pub inst: &'a SceneInstance,
    pub gap: &'a Gap,
    pub rng: &'a mut dyn rand::Rng,
    pub plan: Vec<HumanWaypoint>,
}

/// The parts of a [`HumanPlan`], to take apart in one line.
type HumanPlanParts<'a> = (
    &'a SceneInstance,
    &'a Gap,
    &'a mut dyn rand::Rng,
    Vec<HumanWaypoint>,
);

impl<'a> HumanPlan<'a> {
    /// (start, gap, random stream, plan).
    pub fn parts(self) -> HumanPlanParts<'a> {
        (self.inst, self.gap, self.rng, self.plan)
    }
}

/// A task's constructor: its parameters checked from a parsed scene (`file` names it in
/// errors).
type Build = fn(Scene, &str) -> Result<Box<dyn Task>, SceneError>;

/// One registered task: its name, its scene file (embedded in the binary) and its constructor.
pub struct Entry {
    pub name: &'static str,
    pub scene: &'static str,
    build: Build,
}

fn boxed<T: Task + 'static>(t: Result<T, SceneError>) -> Result<Box<dyn Task>, SceneError> {
    t.map(|t| Box::new(t) as Box<dyn Task>)
}

/// The task registry, in the paper's order: adding a task is its file, its scene and a line.
#[rustfmt::skip]
pub const REGISTRY: &[Entry] = &[
    Entry { name: "close-drawer", scene: include_str!("../../scenes/close-drawer.toml"), build: |s, f| boxed(close_drawer::CloseDrawer::new(s, f)) },
    Entry { name: "serve-egg", scene: include_str!("../../scenes/serve-egg.toml"), build: |s, f| boxed(serve_egg::ServeEgg::new(s, f)) },
    Entry { name: "push-plate", scene: include_str!("../../scenes/push-plate.toml"), build: |s, f| boxed(push_plate::PushPlate::new(s, f)) },
    Entry { name: "mug-on-rack", scene: include_str!("../../scenes/mug-on-rack.toml"), build: |s, f| boxed(mug_on_rack::MugOnRack::new(s, f)) },
    Entry { name: "bottle-upright", scene: include_str!("../../scenes/bottle-upright.toml"), build: |s, f| boxed(bottle_upright::BottleUpright::new(s, f)) },
];

/// Task names, in the registry's order.
pub const NAMES: [&str; REGISTRY.len()] = {
    let mut names = [""; REGISTRY.len()];
    let mut i = 0;
    while i < REGISTRY.len() {
        names[i] = REGISTRY[i].name;
        i += 1;
    }
    names
};

fn entry(name: &str) -> Option<&'static Entry> {
    REGISTRY.iter().find(|e| e.name == name)
}

/// The scene files shipped with the crate.
pub fn embedded_scene(name: &str) -> Option<&'static str> {
    entry(name).map(|e| e.scene)
}

/// Errors of the task layer.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("unknown task {0:?}; known tasks: {known}", known = NAMES.join(", "))]
    Unknown(String),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("cannot read scene file {file}: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
}

/// A task from an edited copy of its scene file when `scene` names one, else from the embedded
/// scene (the dev tools' `SCENE=<file>`).
pub fn by_name_or_file(name: &str, scene: Option<&str>) -> Result<Box<dyn Task>, TaskError> {
    match scene {
        Some(f) => {
            let text = std::fs::read_to_string(f).map_err(|source| TaskError::Read {
                file: f.to_string(),
                source,
            })?;
            from_scene_text(name, &text, f)
        }
        None => by_name(name),
    }
}

/// Build a task from its embedded scene file.
pub fn by_name(name: &str) -> Result<Box<dyn Task>, TaskError> {
    let text = embedded_scene(name).ok_or_else(|| TaskError::Unknown(name.to_string()))?;
    from_scene_text(name, text, &format!("scenes/{name}.toml (embedded)"))
}

/// Build a task from scene text (e.g. a user's edited copy); `file` names it in errors.
pub fn from_scene_text(name: &str, text: &str, file: &str) -> Result<Box<dyn Task>, TaskError> {
    let scene = Scene::from_toml(text, file)?;
    if scene.name != name {
        return Err(SceneError::Invalid {
            file: file.into(),
            field: "name".into(),
            problem: format!("is {:?}, expected {name:?}", scene.name),
        }
        .into());
    }
    let e = entry(name).ok_or_else(|| TaskError::Unknown(name.to_string()))?;
    Ok((e.build)(scene, file)?)
}

/// All tasks, from the embedded scenes.
pub fn all() -> Vec<Box<dyn Task>> {
    NAMES
        .iter()
        .map(|n| by_name(n).expect("embedded scenes are valid (tested)"))
        .collect()
}

/// World pose of an object.
pub fn object_pose(sim: &Sim, inst: &SceneInstance, name: &str) -> Isometry3<f64> {
    crate::embodiment::panda::robot::isometry(sim.world.bodies[inst.body(name)].position())
}

/// The task keypoints of docs/design.md §3, in the scene file's order.
pub fn keypoints(task: &dyn Task, sim: &Sim, inst: &SceneInstance) -> Vec<[f32; 3]> {
    task.scene()
        .keypoints
        .iter()
        .map(|k| {
            let p = object_pose(sim, inst, &k.object) * Point3::from(Vector3::from(k.local));
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect()
}
