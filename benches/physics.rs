//! Physics speed, single thread: steps/s of (a) the Panda alone, (b) the Panda with a table and
//! three objects, and (c) whole scripted pick episodes.
//!
//! ```text
//! cargo bench --bench physics            # divan table; steps/s = 240 / time of
//!                                        # `panda_*_240_steps` (one simulated second)
//! XDIFF_BENCH_JSON=/tmp/rust_phys.json cargo bench --bench physics
//!     # the joint-trajectory figure as JSON for benches/reference/mujoco_ref.py (skips divan)
//! ```

use rapier3d::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{CartesianController, ControllerConfig, Panda, PandaModel};
use xdiffusion::expert::pick::{PickConfig, run_pick};
use xdiffusion::sim::{Sim, SimConfig, friction, groups};

#[path = "common/cpu.rs"]
mod cpu;
use cpu::cpu_s;

fn main() {
    if let Ok(path) = std::env::var("XDIFF_BENCH_JSON") {
        write_json(&path);
        return;
    }
    divan::main();
}

fn scene(table_and_objects: bool) -> (Sim, Panda, CartesianController) {
    let mut sim = Sim::new(SimConfig {
        table: table_and_objects,
        ..Default::default()
    });
    let panda = Panda::insert(
        &mut sim,
        Arc::new(PandaModel::embedded()),
        &PandaModel::home(),
        0.08,
    );
    if table_and_objects {
        for k in 0..3 {
            sim.world.insert(
                RigidBodyBuilder::dynamic().translation(Vector::new(
                    0.45 + 0.1 * k as f32,
                    0.2,
                    0.025,
                )),
                ColliderBuilder::cuboid(0.025, 0.025, 0.025)
                    .mass(0.1)
                    .friction(friction::GRIP)
                    .collision_groups(groups::object()),
            );
        }
    }
    let ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
    (sim, panda, ctrl)
}

/// One simulated second (240 steps) with the Cartesian controller running every step.
fn second(bencher: divan::Bencher, table_and_objects: bool) {
    bencher
        .with_inputs(|| scene(table_and_objects))
        .bench_local_values(|(mut sim, panda, mut ctrl)| {
            for _ in 0..240 {
                ctrl.update(&panda, &mut sim);
                sim.step();
            }
            sim.steps()
        });
}

#[divan::bench(sample_count = 30)]
fn panda_alone_240_steps(bencher: divan::Bencher) {
    second(bencher, false);
}

#[divan::bench(sample_count = 30)]
fn panda_table_3_objects_240_steps(bencher: divan::Bencher) {
    second(bencher, true);
}

/// A whole scripted pick-and-place episode (9.6 s of sim time, 2304 steps).
#[divan::bench(sample_count = 10)]
fn scripted_pick_episode() -> bool {
    run_pick(&PickConfig::default()).success
}

/// Steps of the JSON measurement: 10 simulated seconds at dt = 1/240.
const TRAJ_STEPS: usize = 2400;
/// Timed repetitions (each on a freshly built scene); best and median are reported.
const TRAJ_REPS: usize = 7;
/// Joint trajectory of the JSON measurement, `q_i(t) = home_i + A sin(2π f_i t)`, `i` = 0…6,
/// `f_i = 0.3 + 0.05 i` Hz: every joint swings ±0.3 rad, each at its own rate, well inside its
/// limits and clear of the table and the boxes; it starts at the home pose `scene` inserts.
const TRAJ_AMPLITUDE: f64 = 0.3;
fn traj_hz(i: usize) -> f64 {
    0.3 + 0.05 * i as f64
}
/// The formula, as the JSON records it (`mujoco_ref.py` runs the same one).
const TRAJ_FORMULA: &str = "q_i(t) = home_i + 0.3 sin(2π (0.3 + 0.05 i) t) rad, i = 0..6, \
    qd_i its derivative as velocity feed-forward, no torque feed-forward; fingers held at \
    0.04 m; set through Panda::set_arm_motors before every physics step k, t = k dt";

/// Joint targets (rad) and their derivative (rad/s) at sim time `t`.
fn traj(t: f64) -> ([f64; 7], [f64; 7]) {
    let home = PandaModel::home();
    let w = |i: usize| 2.0 * std::f64::consts::PI * traj_hz(i);
    (
        std::array::from_fn(|i| home[i] + TRAJ_AMPLITUDE * (w(i) * t).sin()),
        std::array::from_fn(|i| TRAJ_AMPLITUDE * w(i) * (w(i) * t).cos()),
    )
}

/// What one run of the trajectory did, besides taking time: a sanity check that both
/// simulators ran the same motion (`mujoco_ref.py` reports the same quantities).
struct TrajRun {
    wall_s: f64,
    cpu_s: f64,
    /// RMS over steps and joints of measured minus target angle, after each step (rad).
    rms_err: f64,
    max_err: f64,
    /// Largest distance any of the 3 boxes moved from its start (m): 0 means the arm never
    /// touched them.
    box_drift: f64,
    /// How many of the boxes rapier had put to sleep by the end (the robot never sleeps).
    boxes_asleep: usize,
}

/// The `scene(true)` world driven through [`traj`] for `TRAJ_STEPS` steps, timed.
fn traj_run() -> TrajRun {
    let (mut sim, panda, _ctrl) = scene(true);
    let boxes: Vec<(RigidBodyHandle, Vector)> = sim
        .world
        .bodies
        .iter()
        .filter(|(h, b)| b.is_dynamic() && !panda.links.iter().any(|(_, l)| l == h))
        .map(|(h, b)| (h, b.translation()))
        .collect();
    assert_eq!(boxes.len(), 3, "scene(true) has 3 boxes");
    let dt = sim.dt() as f64;
    let zero = [0.0; 7];
    let (mut sq, mut max_err) = (0.0f64, 0.0f64);
    let (start, cpu0) = (std::time::Instant::now(), cpu_s());
    for k in 0..TRAJ_STEPS {
        let (q, qd) = traj(k as f64 * dt);
        panda.set_arm_motors(&mut sim, &q, &qd, &zero);
        sim.step();
        // Tracking error against the target of the step just taken (cheap: 7 reads).
        let q_meas = panda.q(&sim);
        for i in 0..7 {
            let e = q_meas[i] - q[i];
            sq += e * e;
            max_err = max_err.max(e.abs());
        }
    }
    let (wall_s, cpu_s) = (start.elapsed().as_secs_f64(), cpu_s() - cpu0);
    let box_drift = boxes
        .iter()
        .map(|(h, p0)| (sim.world.bodies[*h].translation() - *p0).length() as f64)
        .fold(0.0, f64::max);
    let boxes_asleep = boxes
        .iter()
        .filter(|(h, _)| sim.world.bodies[*h].is_sleeping())
        .count();
    TrajRun {
        boxes_asleep,
        wall_s,
        cpu_s,
        rms_err: (sq / (7 * TRAJ_STEPS) as f64).sqrt(),
        max_err,
        box_drift,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Best and median steps/s of the joint trajectory, in the format `mujoco_ref.py --rust-json`
/// reads. One warm-up run, then `TRAJ_REPS` timed runs, each on a fresh scene (construction
/// untimed). Single thread: rapier is built without its `parallel` feature.
fn write_json(path: &str) {
    traj_run();
    let runs: Vec<TrajRun> = (0..TRAJ_REPS).map(|_| traj_run()).collect();
    let n = TRAJ_STEPS as f64;
    let wall: Vec<f64> = runs.iter().map(|r| n / r.wall_s).collect();
    let cpu: Vec<f64> = runs.iter().map(|r| n / r.cpu_s).collect();
    let last = runs.last().expect("reps > 0");
    let out = serde_json::json!({
        "rust_steps_s": median(wall.clone()),
        "rust_steps_s_best": wall.iter().copied().fold(0.0, f64::max),
        "rust_cpu_steps_s": median(cpu),
        "rust_steps_s_all": wall,
        "steps": TRAJ_STEPS,
        "reps": TRAJ_REPS,
        "dt": 1.0 / 240.0,
        "scene": "panda+table+3 boxes",
        "trajectory": TRAJ_FORMULA,
        "rapier": "rapier3d 0.36.1, TGS-soft, 4 solver iterations (substeps), 1 internal PGS \
            iteration, contacts 120 Hz / damping ratio 1 (SimConfig::default())",
        "rms_err_rad": last.rms_err,
        "max_err_rad": last.max_err,
        "box_drift_m": last.box_drift,
        "boxes_asleep_at_end": last.boxes_asleep,
    });
    let json = serde_json::to_string_pretty(&out).expect("json");
    std::fs::write(path, &json).expect("write json");
    println!("{json}");
}
