//! The classifier's planar rigid motion augmentation (`classifier.shift_m`, `classifier.turn_deg`)
//! on synthetic windows in the unified layout, where the bodies differ only in *where* their
//! episodes start, or only in *which way* their scenes face.
//!
//! Data: T_o = 2, T_p = 16, two keypoints (S = 16, A = 10). Each episode has an object at p,
//! a second keypoint 0.1 m from it along the scene's heading h, and a grasp point, turned to
//! h, that runs straight at the object from a random offset with a random speed. Robot and
//! human episodes follow the same motion model; only the ranges of p's y or of h differ. That
//! range is then the only thing that tells them apart, and the motion must blur it.
//!
//! (Robot starts in one strip and human starts across the table, with the same motion, do
//! *not* fool the cross-fitted classifier: the humans far from every robot start read median
//! k* 0, as the null does. What the motion fixed on the real close-drawer needs the human
//! demos: docs/experiments/instrument.md, sessions 18 and 19.)

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use xdiffusion::diffusion::{ActionFrame, Horizons, ObsFrame, Profile, TrainConfig};
use xdiffusion::diffusion::{BetaSchedule, K, NoiseSchedule, Normalizer, ObsActNormalizer, Window};
use xdiffusion::method::{self, MethodConfig};
use xdiffusion::policy_data::{
    HUMAN_TAG, PlanarDims, ROBOT_TAG, action_planar_dims, state_planar_dims,
};
use xdiffusion::xdiff::classifier::ClassifierConfig;
use xdiffusion::xdiff::crossfit;
use xdiffusion::xdiff::kstar::KstarConfig;

const TO: usize = 2;
const TP: usize = 16;
const S: usize = 16;
const A: usize = 10;
const PER_EPISODE: usize = 30;

/// Windows of `episodes` episodes of one body: objects at y ∈ `y` (m), headings h ∈ `h` (rad).
fn synth(
    tag: u32,
    episodes: usize,
    first: usize,
    y: (f32, f32),
    h: (f32, f32),
    seed: u64,
) -> Vec<Window> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for e in 0..episodes {
        let p = [r.random_range(0.4..0.6), r.random_range(y.0..y.1), 0.1f32];
        let heading: f32 = if h.0 < h.1 {
            r.random_range(h.0..h.1)
        } else {
            h.0
        };
        let (c, s) = (heading.cos(), heading.sin());
        let ahead = [p[0] + 0.1 * c, p[1] + 0.1 * s, p[2]];
        let from = [r.random_range(-0.1..0.1), r.random_range(-0.1..0.1), 0.3f32];
        let speed: f32 = r.random_range(0.015..0.03);
        let steps = (1.0 / speed).ceil() as usize + TP;
        // The grasp point at frame t: `from` shrinks towards the object, then rests on it.
        let at = |t: usize, r: &mut ChaCha8Rng| -> [f32; A] {
            let s_t = (1.0 - speed * t as f32).max(0.0);
            let mut v = [0.0; A];
            for d in 0..3 {
                v[d] = p[d] + from[d] * s_t + r.random_range(-0.003..0.003);
            }
            v[3..9].copy_from_slice(&[c, s, 0.0, -s, c, 0.0]);
            v[9] = 0.08 * s_t;
            v
        };
        for w in 0..PER_EPISODE {
            let t0 = w * (steps - TP) / PER_EPISODE;
            let mut obs = Vec::with_capacity(TO * S);
            for t in t0..t0 + TO {
                obs.extend(at(t, &mut r));
                obs.extend(p);
                obs.extend(ahead);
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
    super::xdiff_kstar::fit_normalizer(all, S, A)
}

/// A classifier small enough for the suite that still fits these windows: the k* tests' one,
/// with the default shift back (their toy windows have no positions, so they turn it off).
fn small_classifier() -> ClassifierConfig {
    ClassifierConfig {
        shift_m: ClassifierConfig::quick().shift_m,
        ..super::xdiff_kstar::test_cfg(4)
    }
}

/// Curves on a coarse grid with few draws: enough for a mean at k = 0.
fn small_kstar() -> KstarConfig {
    KstarConfig {
        draws: 4,
        k_stride: 25,
        ..KstarConfig::default()
    }
}

/// Where each body's episodes start, and which way they face: (y range, heading range).
type Starts = ((f32, f32), (f32, f32));

/// The held-out robot windows' mean P(robot) at k = 0 less the human windows', cross-fitted
/// with shift half-width `shift_m` and turn half-width `turn_deg`.
fn confidence_gap([robot, human]: [Starts; 2], shift_m: f32, turn_deg: f32) -> f64 {
    let robot = synth(ROBOT_TAG, 6, 0, robot.0, robot.1, 1);
    let human = synth(HUMAN_TAG, 30, 6, human.0, human.1, 2);
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let cls = ClassifierConfig {
        shift_m,
        turn_deg,
        ..small_classifier()
    };
    let k = small_kstar();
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
    let same = (0.0, 0.0);
    let starts = [((-0.15, -0.05), same), ((0.05, 0.15), same)];
    let (g0, g3) = (
        confidence_gap(starts, 0.0, 0.0),
        confidence_gap(starts, 0.3, 0.0),
    );
    eprintln!(
        "mean P(robot) robot − human at k = 0: {g0:.2} without the shift, {g3:.2} with 0.3 m"
    );
    assert!(g0 > 0.8, "position alone should separate the bodies: {g0}");
    assert!(g3 < g0 - 0.2, "{g3} with the shift, {g0} without");
}

#[test]
fn the_turn_blurs_which_way_the_scene_faces() {
    // The bodies differ only in their scenes' headings (as close-drawer's cabinet yaw), which
    // neither the shift nor any relative quantity hides. A turn of up to 180° makes every
    // heading equally likely for both bodies.
    let y = (-0.1, 0.1);
    let starts = [(y, (-0.35, -0.1)), (y, (0.1, 0.35))];
    let (g0, g180) = (
        confidence_gap(starts, 0.3, 0.0),
        confidence_gap(starts, 0.3, 180.0),
    );
    eprintln!(
        "mean P(robot) robot − human at k = 0: {g0:.2} without the turn, {g180:.2} with 180°"
    );
    assert!(
        g0 > 0.8,
        "the heading alone should separate the bodies: {g0}"
    );
    assert!(g180 < 0.3, "{g180} with the turn, {g0} without");
}

#[test]
fn the_motion_knows_points_from_vectors_and_needs_the_unified_layout() {
    let rot = vec![[3, 4], [6, 7]];
    let d =
        |points: Vec<[usize; 2]>, vectors: Vec<[usize; 2]>| Some(PlanarDims { points, vectors });
    assert_eq!(
        state_planar_dims(16, ObsFrame::Absolute),
        d(vec![[0, 1], [10, 11], [13, 14]], rot.clone())
    );
    // Keypoints seen from the grasp point are vectors: they turn but do not shift.
    assert_eq!(
        state_planar_dims(16, ObsFrame::PointsFromGrasp { skip: 10 }),
        d(vec![[0, 1]], vec![[3, 4], [6, 7], [10, 11], [13, 14]])
    );
    assert_eq!(
        state_planar_dims(22, ObsFrame::AlsoFromGrasp { skip: 10 }),
        d(
            vec![[0, 1], [10, 11], [13, 14]],
            vec![[3, 4], [6, 7], [16, 17], [19, 20]]
        )
    );
    assert_eq!(
        action_planar_dims(10, ActionFrame::Absolute),
        d(vec![[0, 1]], rot.clone())
    );
    assert_eq!(
        action_planar_dims(10, ActionFrame::RelativePosition),
        d(vec![], vec![[0, 1], [3, 4], [6, 7]])
    );
    assert_eq!(state_planar_dims(15, ObsFrame::Absolute), None);
    assert_eq!(
        state_planar_dims(19, ObsFrame::AlsoFromGrasp { skip: 10 }),
        None
    );
    assert_eq!(
        state_planar_dims(16, ObsFrame::PointsFromGrasp { skip: 9 }),
        None
    );
    assert_eq!(state_planar_dims(4, ObsFrame::Absolute), None);
    assert_eq!(action_planar_dims(13, ActionFrame::Absolute), None);
    assert_eq!(
        action_planar_dims(10, ActionFrame::Relative { dims: 4 }),
        None
    );
    let robot = synth(ROBOT_TAG, 3, 0, (-0.1, 0.1), (0.0, 0.0), 1);
    let human = synth(HUMAN_TAG, 3, 3, (-0.1, 0.1), (0.0, 0.0), 2);
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let schedule = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let k = KstarConfig {
        draws: 1,
        k_stride: 50,
        ..KstarConfig::default()
    };
    let bad_values: [(&str, f32); 6] = [
        ("shift_m", -0.1),
        ("shift_m", f32::NAN),
        ("shift_m", f32::INFINITY),
        ("turn_deg", -1.0),
        ("turn_deg", 181.0),
        ("turn_deg", f32::NAN),
    ];
    for (field, bad) in bad_values {
        let mut cls = ClassifierConfig {
            steps: 2,
            ..ClassifierConfig::quick()
        };
        match field {
            "shift_m" => cls.shift_m = bad,
            _ => cls.turn_deg = bad,
        }
        let e = crossfit::cross_fit(&cls, &k, &robot, &human, &normalizer(&all), &schedule)
            .unwrap_err();
        assert!(
            e.to_string().contains(&format!("classifier.{field}")),
            "{e}"
        );
    }
    // Windows of another layout: the motion cannot tell positions from the rest.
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

#[test]
fn without_keypoints_the_classifier_cannot_read_the_scene() {
    // The bodies differ only in their scenes' shape: the human's second keypoint stands twice
    // as far from the object. No rigid motion hides that, and the classifier reading the
    // keypoints tells the bodies apart by it. Cut to the proprio, it reads the same motion
    // for both and sits at chance.
    let y = (-0.1, 0.1);
    let robot = synth(ROBOT_TAG, 6, 0, y, (0.0, 0.0), 1);
    let mut human = synth(HUMAN_TAG, 30, 6, y, (0.0, 0.0), 2);
    for w in &mut human {
        for f in w.obs.chunks_mut(S) {
            for d in 0..3 {
                f[13 + d] = 2.0 * f[13 + d] - f[10 + d];
            }
        }
    }
    let all: Vec<Window> = robot.iter().chain(&human).cloned().collect();
    let gap = |keypoints: bool| {
        let mut cfg = MethodConfig::new(TrainConfig {
            horizons: Horizons {
                t_o: TO,
                t_p: TP,
                t_a: 8,
            },
            ..TrainConfig::profile(Profile::Quick)
        });
        cfg.classifier = ClassifierConfig {
            keypoints,
            ..small_classifier()
        };
        cfg.kstar = small_kstar();
        let r = method::compute_kstar(&cfg, &robot, &human, &normalizer(&all)).unwrap();
        r.classifier.mean_p_robot_by_k[0] - r.classifier.mean_p_human_by_k[0]
    };
    let (with, without) = (gap(true), gap(false));
    eprintln!(
        "mean P(robot) robot − human at k = 0: {with:.2} with keypoints, {without:.2} without"
    );
    assert!(
        with > 0.5,
        "the scene's shape should separate the bodies: {with}"
    );
    assert!(
        without.abs() < 0.15,
        "{without} without keypoints, {with} with"
    );
}
