//! Bodies acting in task scenes at 10 Hz: the shared loop behind experts, replays and policy
//! rollouts. It observes the unified state, sends one target per control step, and records.

use crate::embodiment::Proprio;
use crate::embodiment::gap::Gap;
use crate::embodiment::hand::{Hand, HandController, HandSpec, Synergy};
use crate::embodiment::keypoints::HandKeypoints;
use crate::embodiment::panda::{
    CartesianController, CartesianTarget, ControllerConfig, Panda, PandaModel,
};
use crate::expert::Script;
use crate::record::{self, NamedBodies};
use crate::sim::{Sim, SimConfig};
use crate::task::{self, SceneInstance, StartState, Task};
use rand::SeedableRng;
use std::sync::Arc;

/// Control rate of demonstrations and policies (Hz).
pub const CONTROL_HZ: f64 = 10.0;

/// The unified observation of docs/design.md §3 at one control step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observation {
    pub proprio: Proprio,
    pub keypoints: Vec<[f32; 3]>,
}

impl Observation {
    /// `proprio ⊕ keypoints`, flattened: the state vector s.
    pub fn state(&self) -> Vec<f32> {
        let mut v = self.proprio.to_vec().to_vec();
        v.extend(self.keypoints.iter().flatten());
        v
    }
}

/// The Panda in a task scene.
pub struct PandaScene {
    pub sim: Sim,
    pub panda: Panda,
    pub ctrl: CartesianController,
    pub inst: SceneInstance,
}

impl PandaScene {
    /// Build the scene at `start` with the Panda at home, gripper open.
    pub fn new(task: &dyn Task, model: Arc<PandaModel>, start: &StartState) -> Self {
        let mut sim = Sim::new(SimConfig::default());
        let panda = Panda::insert(&mut sim, model, &PandaModel::home(), 0.08);
        let inst = task::scene::build(task.scene(), start, &mut sim);
        let ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
        Self {
            sim,
            panda,
            ctrl,
            inst,
        }
    }

    /// The Panda's own keypoints: both fingertip pads and the TCP.
    pub fn gripper_keypoints(&self) -> Vec<[f32; 3]> {
        let [l, r] = self.panda.fingertips(&self.sim);
        let t = self.panda.tcp_pose(&self.sim).translation.vector;
        [l, r, t]
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32])
            .collect()
    }

    /// The Panda's links and the scene's objects, by name.
    pub fn named_bodies(&self) -> NamedBodies {
        let mut v = self.panda.links.clone();
        v.extend(self.inst.objects.iter().map(|(n, h)| (n.clone(), *h)));
        v
    }

    pub fn observe(&self, task: &dyn Task) -> Observation {
        Observation {
            proprio: self.panda.proprio(&self.sim),
            keypoints: task::keypoints(task, &self.sim, &self.inst),
        }
    }

    /// Run a waypoint script from the current pose at 10 Hz (at most `max_steps` control steps),
    /// calling `each` after every control step.
    pub fn run_script(
        &mut self,
        plan: &[crate::expert::Waypoint],
        max_steps: usize,
        mut each: impl FnMut(&Self),
    ) {
        let script = Script::new(
            self.panda.tcp_pose(&self.sim),
            self.panda.width(&self.sim),
            plan,
        );
        for (tcp, width) in script.targets(CONTROL_HZ).into_iter().take(max_steps) {
            self.act(CartesianTarget { tcp, width });
            each(self);
        }
    }

    /// Every Panda link that touches `body` now (2 mm contact distance).
    pub fn links_touching(&self, body: rapier3d::prelude::RigidBodyHandle) -> Vec<String> {
        self.panda
            .links
            .iter()
            .filter(|(_, link)| task::contact::touching(&self.sim, *link, body))
            .map(|(n, _)| n.clone())
            .collect()
    }

    /// One 10 Hz control step towards `target`.
    pub fn act(&mut self, target: CartesianTarget) -> StepFlags {
        let mut flags = StepFlags::default();
        let panda = &self.panda;
        self.ctrl
            .run_control_step(panda, &mut self.sim, target, |_, c| {
                let s = c.status();
                flags.unreachable |= !s.reachable;
                flags.velocity_limited |= s.velocity_limited;
                flags.max_pos_error = flags.max_pos_error.max(s.pos_error);
            });
        flags
    }
}

/// What the controller met during one control step.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepFlags {
    pub unreachable: bool,
    pub velocity_limited: bool,
    pub max_pos_error: f64,
}

/// A recorded episode: T+1 observations (the action at t is the proprio at t+1).
#[derive(Clone, Debug)]
pub struct Recording {
    pub task: String,
    pub embodiment: Embodiment,
    pub seed: u64,
    pub start: StartState,
    pub observations: Vec<Observation>,
    /// The body's own keypoints at each step, as a pose estimator would see them: the 21 MANO
    /// hand keypoints (noised as the gap says), or the Panda's fingertips and TCP.
    pub body_keypoints: Vec<Vec<[f32; 3]>>,
    /// Every body's pose at each step (raw sim state, for visualisation).
    pub frames: Vec<Vec<crate::data::FramePose>>,
    /// What to draw: the primitives of every recorded body.
    pub scene: Vec<crate::data::Primitive>,
    pub success: bool,
}

pub use crate::data::Embodiment;

/// RNG streams of an episode seed: independent for the start state and the expert's noise.
pub fn episode_rng(seed: u64, stream: u64) -> chacha20::ChaCha8Rng {
    let mut r = chacha20::ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Run the robot expert of `task` from the start drawn for `seed`.
pub fn run_robot_expert(task: &dyn Task, model: Arc<PandaModel>, seed: u64) -> Recording {
    let start = task.scene().draw_start(&mut episode_rng(seed, 0));
    let mut scene = PandaScene::new(task, model, &start);
    let plan = task.robot_plan(&scene.inst, &mut episode_rng(seed, 1));
    let named = scene.named_bodies();
    let mut observations = vec![scene.observe(task)];
    let mut body_keypoints = vec![scene.gripper_keypoints()];
    let mut frames = vec![record::frames(&scene.sim, &named)];
    let max_steps = (task.scene().max_seconds * CONTROL_HZ) as usize;
    scene.run_script(&plan, max_steps, |s| {
        observations.push(s.observe(task));
        body_keypoints.push(s.gripper_keypoints());
        frames.push(record::frames(&s.sim, &named));
    });
    let scene_prims = record::primitives(&scene.sim, &named, |n| color_of(task, n));
    let success = task.success(&scene.sim, &scene.inst);
    Recording {
        task: task.name().to_string(),
        embodiment: Embodiment::Robot,
        seed,
        start,
        observations,
        body_keypoints,
        frames,
        scene: scene_prims,
        success,
    }
}

/// Run the human expert of `task` under `gap` from the start drawn for `seed`: the same start
/// distribution as the robot's, so that the data differ only by the body.
pub fn run_human_expert(
    task: &dyn Task,
    gap: &Gap,
    seed: u64,
) -> Result<Recording, crate::embodiment::hand::HandError> {
    use crate::expert::human::{
        HumanDriver, apply_gap, closure_for_gap, hand_control_config, mimic, wrist_for_grasp,
    };
    let start = task.scene().draw_start(&mut episode_rng(seed, 0));
    let mut sim = Sim::new(SimConfig::default());
    let inst = task::scene::build(task.scene(), &start, &mut sim);
    let spec = HandSpec::default();
    // The hand starts where the Panda's TCP starts: the same grasp pose, a pinch open as wide
    // as the Panda's jaw.
    let home = PandaModel::embedded().chain.fk(&PandaModel::home());
    let width0 = crate::embodiment::proprio::MAX_WIDTH as f64;
    let c0 = closure_for_gap(&spec, Synergy::Pinch, width0);
    let q0 = spec
        .synergy_targets(Synergy::Pinch.name(), c0 as f32)
        .unwrap_or_default();
    let wrist0 = wrist_for_grasp(&spec, &home, Synergy::Pinch, c0);
    let hand = Hand::build(&mut sim, &spec, &wrist0, Some(&q0))?;
    let ctrl = HandController::new(&hand, &sim, hand_control_config());
    let robot_plan = task.robot_plan(&inst, &mut episode_rng(seed, 1));
    let plan = task.human_variant(task::HumanPlan {
        inst: &inst,
        gap,
        rng: &mut episode_rng(seed, 2),
        plan: mimic(&robot_plan),
    });
    let plan = apply_gap(&plan, gap, &mut episode_rng(seed, 3));
    let mut driver = HumanDriver::new(
        hand,
        ctrl,
        spec,
        (home, width0),
        &plan,
        gap,
        &mut episode_rng(seed, 4),
    );
    let mut noise = episode_rng(seed, 5);
    let sigma = gap.observation.keypoint_noise_mm;
    let mut observe = |sim: &Sim, d: &HumanDriver| {
        let truth = HandKeypoints::from_sim(&d.hand, sim);
        let seen = if sigma > 0.0 {
            truth.with_noise(sigma, &mut noise)
        } else {
            truth
        };
        // A noisy palm can only fail the fit if its points collapse; then the estimator is
        // taken to have returned the previous-quality estimate, i.e. the truth.
        let proprio = d
            .retarget
            .retarget(&seen)
            .or_else(|_| d.retarget.retarget(&truth))
            .expect("a simulated hand's keypoints retarget");
        let kp: Vec<[f32; 3]> = seen.0.iter().map(|v| [v.x, v.y, v.z]).collect();
        (
            Observation {
                proprio,
                keypoints: task::keypoints(task, sim, &inst),
            },
            kp,
        )
    };
    let mut named: NamedBodies = vec![("hand/palm".into(), driver.hand.palm_body())];
    for (i, f) in driver.spec().fingers.iter().enumerate() {
        for (k, b) in driver.hand.finger_bodies(i).iter().enumerate() {
            named.push((format!("hand/{}/{k}", f.name), *b));
        }
    }
    named.extend(inst.objects.iter().map(|(n, h)| (n.clone(), *h)));
    let (o, k) = observe(&sim, &driver);
    let (mut observations, mut body_keypoints) = (vec![o], vec![k]);
    let mut frames = vec![record::frames(&sim, &named)];
    let max_steps = (task.scene().max_seconds * CONTROL_HZ * 2.0) as usize;
    let per_tick = (CONTROL_HZ.recip() / sim.dt() as f64).round() as usize;
    while observations.len() <= max_steps && driver.command(&sim) {
        for _ in 0..per_tick {
            driver.physics_step(&mut sim);
        }
        let (o, k) = observe(&sim, &driver);
        observations.push(o);
        body_keypoints.push(k);
        frames.push(record::frames(&sim, &named));
    }
    let scene_prims = record::primitives(&sim, &named, |n| color_of(task, n));
    // Smoothing undoes detection noise; without noise there is none to undo, and the robot's
    // proprio is never smoothed either.
    if sigma > 0.0 {
        smooth_proprio(&mut observations, HUMAN_SMOOTHING_HALF_WINDOW);
    }
    let success = task.success(&sim, &inst);
    Ok(Recording {
        task: task.name().to_string(),
        embodiment: Embodiment::Human,
        seed,
        start,
        observations,
        body_keypoints,
        frames,
        scene: scene_prims,
        success,
    })
}

/// Display colour: the scene file's for objects, Franka white for the robot, skin for the hand.
pub(crate) fn color_of(task: &dyn Task, name: &str) -> [f32; 4] {
    if let Some(o) = task.scene().objects.iter().find(|o| o.name == name) {
        o.color
    } else if name.starts_with("hand/") {
        [0.87, 0.72, 0.6, 1.0]
    } else {
        [0.92, 0.92, 0.92, 1.0]
    }
}

/// Half-width of the centred moving average applied to retargeted human trajectories.
///
/// Hand-video pipelines smooth pose estimates over time before retargeting (a HaMeR track is
/// jittery frame to frame); without it, 5 mm of keypoint noise turns into ≈ 7° of wrist
/// jitter per step, which no arm would be asked to follow. What survives the smoothing is the
/// observation gap. ±2 steps = a 0.5 s window at 10 Hz.
pub const HUMAN_SMOOTHING_HALF_WINDOW: usize = 2;

/// Centred moving average of the proprio over ±`half` steps (shrinking at the ends), with the
/// rotation re-projected onto a valid 6D rotation.
pub fn smooth_proprio(obs: &mut [Observation], half: usize) {
    if half == 0 || obs.len() < 2 {
        return;
    }
    let raw: Vec<[f32; 10]> = obs.iter().map(|o| o.proprio.to_vec()).collect();
    for (i, o) in obs.iter_mut().enumerate() {
        let (lo, hi) = (i.saturating_sub(half), (i + half).min(raw.len() - 1));
        let mut m = [0.0f32; 10];
        for r in &raw[lo..=hi] {
            for k in 0..10 {
                m[k] += r[k];
            }
        }
        let n = (hi - lo + 1) as f32;
        m.iter_mut().for_each(|v| *v /= n);
        let p = Proprio::from_slice(&m).expect("finite mean of finite proprios");
        o.proprio = Proprio::new(p.position(), &p.rotation(), p.width);
    }
}
