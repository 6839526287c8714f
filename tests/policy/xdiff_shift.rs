//! The classifier's planar shift augmentation (`classifier.shift_m`) on synthetic windows in
//! the unified layout, where the bodies differ only in *where* their episodes start.
//!
//! Data: T_o = 2, T_p = 16, one keypoint (S = 13, A = 10). Each episode has an object at p
//! and a grasp point that runs straight at it from a random offset, with a random speed. Robot
//! and human episodes follow the same motion model. Only their starts differ: the robot's
//! object y lies in [−0.15, −0.05] m and the human's in [0.05, 0.15] m. Absolute position is
//! then the only thing that tells them apart, and the shift must blur it.
//!
//! (Robot starts in one strip and human starts across the table, with the same motion, do
//! *not* fool the cross-fitted classifier: the humans far from every robot start read median
//! k* 0, as the null does. Neither does the robots-only probe, `xdiff-tools clf-bias`. What
//! the shift fixed on the real close-drawer needs the human demos:
//! docs/experiments/instrument.md, "Session 18".)

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use xdiffusion::diffusion::{BetaSchedule, K, NoiseSchedule, Normalizer, ObsActNormalizer, Window};
use xdiffusion::policy_data::{HUMAN_TAG, ROBOT_TAG, planar_position_dims};
use xdiffusion::xdiff::classifier::{ClassifierArch, ClassifierConfig};
use xdiffusion::xdiff::crossfit;
use xdiffusion::xdiff::kstar::KstarConfig;

const TO: usize = 2;
const TP: usize = 16;
const S: usize = 13;
const A: usize = 10;
const PER_EPISODE: usize = 30;

/// Windows of `episodes` episodes of one body, objects at y ∈ `y` (m).
fn synth(tag: u32, episodes: usize, first: usize, y: (f32, f32), seed: u64) -> Vec<Window> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for e in 0..episodes {
        let p = [r.random_range(0.4..0.6), r.random_range(y.0..y.1), 0.1f32];
        let from = [r.random_range(-0.1..0.1), r.random_range(-0.1..0.1), 0.3f32];
        let speed: f32 = r.random_range(0.015..0.03);
        let steps = (1.0 / speed).ceil() as usize + TP;
        // The grasp point at frame t: `from` shrinks towards the object, then rests on it.
        let at = |t: usize, r: &mut ChaCha8Rng| -> [f32; A] {
            let s = (1.0 - speed * t as f32).max(0.0);
            let mut v = [0.0; A];
            for d in 0..3 {
                v[d] = p[d] + from[d] * s + r.random_range(-0.003..0.003);
            }
            v[3..9].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
            v[9] = 0.08 * s;
            v
        };
        for w in 0..PER_EPISODE {
            let t0 = w * (steps - TP) / PER_EPISODE;
            let mut obs = Vec::with_capacity(TO * S);
            for t in t0..t0 + TO {
                obs.extend(at(t, &mut r));
                obs.extend(p);
            }
            let actions = (t0 + TO..t0 + TO + TP)
                .flat_map(|t| at(t, &mut r))
                .collect();
            out.push(Window {
                obs,
                actions,
                episode: first + e,
                tag,
                current: t0 + TO - 1,
            });
        }
    }
    out
}

fn normalizer(all: &[Window]) -> ObsActNormalizer {
    let obs = Normalizer::fit(all.iter().flat_map(|w| w.obs.chunks(S)), S, "obs").unwrap();
    let action = Normalizer::fit(all.iter().flat_map(|w| w.actions.chunks(A)), A, "act").unwrap();
    ObsActNormalizer { obs, action }
}

/// The held-out robot windows' mean P(robot) at k = 0 less the human windows', cross-fitted
/// with shift half-width `shift_m`.
fn confidence_gap(shift_m: f32) -> f64 {
    let robot = synth(ROBOT_TAG, 6, 0, (-0.15, -0.05), 1);
    let human = synth(HUMAN_TAG, 30, 6, (0.05, 0.15), 2);
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let cls = ClassifierConfig {
        arch: ClassifierArch::Mlp {
            hidden: 64,
            blocks: 2,
        },
        steps: 800,
        batch_size: 128,
        seed: 4,
        shift_m,
        ..ClassifierConfig::quick()
    };
    let k = KstarConfig {
        draws: 4,
        k_stride: 25,
        ..KstarConfig::default()
    };
    let schedule = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let c = crossfit::cross_fit(&cls, &k, &robot, &human, &normalizer(&all), &schedule).unwrap();
    c.summary.mean_p_robot_by_k[0] - c.summary.mean_p_human_by_k[0]
}

#[test]
fn the_shift_blurs_what_absolute_position_tells() {
    // The bodies differ only in where they start, so without the shift the classifier is
    // sure of each window. With it, a shifted robot start can land where humans start, and
    // the classifier's confidence from position alone must fall. (It still ranks the
    // two strips correctly: a blur of 0.3 m leaves the robot's density higher on its side.)
    let (g0, g3) = (confidence_gap(0.0), confidence_gap(0.3));
    eprintln!(
        "mean P(robot) robot − human at k = 0: {g0:.2} without the shift, {g3:.2} with 0.3 m"
    );
    assert!(g0 > 0.8, "position alone should separate the bodies: {g0}");
    assert!(g3 < g0 - 0.2, "{g3} with the shift, {g0} without");
}

#[test]
fn the_shift_needs_the_unified_layout_and_a_sane_radius() {
    assert_eq!(planar_position_dims(13, true), Some(vec![[0, 1], [10, 11]]));
    assert_eq!(planar_position_dims(10, false), Some(vec![[0, 1]]));
    assert_eq!(planar_position_dims(12, true), None);
    assert_eq!(planar_position_dims(13, false), None);
    assert_eq!(planar_position_dims(4, true), None);
    let robot = synth(ROBOT_TAG, 3, 0, (-0.1, 0.1), 1);
    let human = synth(HUMAN_TAG, 3, 3, (-0.1, 0.1), 2);
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let schedule = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let k = KstarConfig {
        draws: 1,
        k_stride: 50,
        ..KstarConfig::default()
    };
    for bad in [-0.1, f32::NAN, f32::INFINITY] {
        let cls = ClassifierConfig {
            steps: 2,
            shift_m: bad,
            ..ClassifierConfig::quick()
        };
        let e = crossfit::cross_fit(&cls, &k, &robot, &human, &normalizer(&all), &schedule)
            .unwrap_err();
        assert!(e.to_string().contains("classifier.shift_m"), "{e}");
    }
    // Windows of another layout: the shift cannot tell positions from the rest.
    let cut = |w: &Window| Window {
        obs: w.obs.chunks(S).flat_map(|f| f[..12].to_vec()).collect(),
        ..w.clone()
    };
    let (robot, human): (Vec<Window>, Vec<Window>) = (
        robot.iter().map(cut).collect(),
        human.iter().map(cut).collect(),
    );
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let obs = Normalizer::fit(all.iter().flat_map(|w| w.obs.chunks(12)), 12, "obs").unwrap();
    let action = Normalizer::fit(all.iter().flat_map(|w| w.actions.chunks(A)), A, "act").unwrap();
    let cls = ClassifierConfig {
        steps: 2,
        ..ClassifierConfig::quick()
    };
    let e = crossfit::cross_fit(
        &cls,
        &k,
        &robot,
        &human,
        &ObsActNormalizer { obs, action },
        &schedule,
    )
    .unwrap_err();
    assert!(e.to_string().contains("unified state layout"), "{e}");
}
