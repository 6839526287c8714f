//! The keypoint-space baselines (`point-policy`, `motion-tracks`): both representations round
//! trip on real robot and human demos, the cameras triangulate what they project, bad input
//! gives typed errors, and both methods train, save, load and roll out through the one
//! trainer and the unified actor interface.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use nalgebra::Vector3;
use xdiffusion::data::synthetic::{SyntheticConfig, episode};
use xdiffusion::data::{Embodiment, Episode};
use xdiffusion::diffusion::{DenoiserConfig, MlpConfig, TrainConfig};
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::hand::HandSpec;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::embodiment::proprio::MAX_WIDTH;
use xdiffusion::embodiment::retarget::Retargeter;
use xdiffusion::eval::{ChunkActor, FIRST_TEST_SEED, evaluate};
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::geometry::KabschError;
use xdiffusion::keyspace::points::{self, BODY_POINTS};
use xdiffusion::keyspace::tracks::{self, rig};
use xdiffusion::keyspace::{Codec, KeyspaceError, Representation};
use xdiffusion::method::{self, Method, MethodConfig, MethodError, TrainedActor};
use xdiffusion::policy_data::from_episode;
use xdiffusion::task;

const REPRS: [Representation; 2] = [Representation::Points, Representation::Tracks];

/// One robot and one human push-plate demo at g = 0.5 (generated once per test binary).
fn real() -> &'static (Episode, Episode) {
    static DEMOS: OnceLock<(Episode, Episode)> = OnceLock::new();
    DEMOS.get_or_init(|| {
        let t = task::by_name("push-plate").unwrap();
        let spec = DemoSpec {
            task: "push-plate".into(),
            gap_level: 0.5,
            robot: 1,
            human: 1,
            seed: 3,
            replay: false,
        };
        let (r, h) = demos(t.as_ref(), Arc::new(PandaModel::embedded()), &spec, false).unwrap();
        (r.episodes[0].clone(), h.episodes[0].clone())
    })
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn robot_demo_round_trips_to_its_proprio_in_both_representations() {
    let (robot, _) = real();
    for repr in REPRS {
        let codec = Codec::new(repr);
        let data = codec.episode_data(robot).unwrap();
        assert_eq!(data.states.len(), robot.steps.len());
        let b = repr.body_dim();
        let (mut worst_state, mut worst_action) = (0.0f32, 0.0f32);
        for (t, s) in robot.steps.iter().enumerate() {
            assert_eq!(
                data.states[t].len(),
                b + repr.point_dim() * s.keypoints.len()
            );
            let p = codec.action_to_proprio(&data.states[t][..b]).unwrap();
            worst_state = worst_state.max(max_diff(&p.to_vec(), &s.proprio));
            let a = codec.action_to_proprio(&data.actions[t]).unwrap();
            worst_action = worst_action.max(max_diff(&a.to_vec(), &s.action));
            // The task keypoints decode to themselves too.
            let task = codec.decode(&data.states[t][b..]).unwrap();
            for (k, q) in s.keypoints.iter().zip(&task) {
                assert!((Vector3::from(*k) - q).norm() <= 1e-4, "{repr:?} step {t}");
            }
        }
        assert!(
            worst_state <= 1e-4 && worst_action <= 1e-4,
            "{repr:?}: state {worst_state:e}, action {worst_action:e} (m / 6D / m)"
        );
    }
}

#[test]
fn human_demo_round_trips_and_keeps_the_body_difference() {
    let (_, human) = real();
    let spec = HandSpec::default();
    let retarget = Retargeter::new(&spec);
    // The larger of the thumb's and the index's distal radii: how far back from its tip a pad
    // lies, and so the most that the two midpoints can differ.
    let pad_radius = spec
        .phalanx_radius("thumb", 0)
        .max(spec.phalanx_radius("index", 0));
    let tracks = Codec::new(Representation::Tracks);
    let mut angles = Vec::new();
    for (t, s) in human.steps.iter().enumerate() {
        let kp = s
            .hand_keypoints
            .as_ref()
            .expect("human steps carry hand keypoints");
        let set = points::hand_points(kp).unwrap();
        // Tracks: project and triangulate the hand's own points back.
        let mut enc = Vec::new();
        tracks.encode(&set, &mut enc).unwrap();
        for (p, q) in set.iter().zip(tracks.decode(&enc).unwrap()) {
            assert!((p - q).norm() <= 1e-4, "step {t}: {p:?} vs {q:?}");
        }
        // Kabsch of the hand set: the grasp point is the tips' midpoint, within a fingertip
        // radius of the retargeting's pad-centred one (docs/design.md §3); the opening is the
        // hand's own tip distance (the retargeting's width is the free gap between the finger
        // surfaces), and the rotation is the hand's own, off the retargeted frame: the body
        // difference stays in the keypoints, as in Point Policy.
        let hk = xdiffusion::embodiment::keypoints::HandKeypoints(std::array::from_fn(|i| {
            Vector3::from(kp[i])
        }));
        let want = retarget.retarget(&hk).unwrap();
        let got = points::to_proprio(&set).unwrap();
        let (index_tip, thumb_tip) = (Vector3::from(kp[8]), Vector3::from(kp[4]));
        let mid = (index_tip + thumb_tip) / 2.0;
        assert!((got.position() - mid).norm() <= 1e-4, "step {t}");
        let off = (got.position() - want.position()).norm();
        assert!(
            off <= pad_radius + 1e-4,
            "step {t}: tips' midpoint {off} m from the pads' (radius {pad_radius} m)"
        );
        let tips = (thumb_tip - index_tip).norm();
        assert!((got.width - tips.min(MAX_WIDTH)).abs() <= 1e-4, "step {t}");
        // The roles, in the retargeted grasp frame: the hand and hand-side points behind the
        // grasp point (−z), the hand-side point on +x of the hand point. (The tips' side is
        // not asserted: the simulated thumb tip passes the index tip when the hand closes.)
        let g = retarget.grasp_frame(&hk).unwrap();
        let local: Vec<Vector3<f32>> = set
            .iter()
            .map(|p| g.inverse_transform_point(&(*p).into()).coords)
            .collect();
        assert!(local[3].z < 0.0, "step {t}: hand point {:?}", local[3]);
        assert!(local[4].z < 0.0, "step {t}: hand-side point {:?}", local[4]);
        assert!(
            local[4].x > local[3].x,
            "step {t}: {:?} {:?}",
            local[4],
            local[3]
        );
        angles.push(got.rotation().angle_to(&want.rotation()).to_degrees());
    }
    // A body difference, not a different frame: the hand set's Kabsch frame stays within
    // well under a right angle of the retargeted one on most steps (measured median ≈ 40°).
    angles.sort_by(f32::total_cmp);
    let median = angles[angles.len() / 2];
    eprintln!(
        "hand-set Kabsch frame vs retargeted grasp frame over {} steps: median {median:.1}°, max {:.1}°",
        angles.len(),
        angles[angles.len() - 1]
    );
    assert!(median < 60.0, "median {median}°");
}

#[test]
fn tracks_triangulate_what_they_project_over_the_workspace() {
    let cams = rig();
    let mut worst = 0.0f32;
    for x in [0.2f32, 0.45, 0.7] {
        for y in [-0.35f32, 0.0, 0.35] {
            for z in [0.0f32, 0.25, 0.6] {
                let p = Vector3::new(x, y, z);
                let q = tracks::triangulate(&cams, &tracks::project(&cams, &p).unwrap()).unwrap();
                worst = worst.max((p - q).norm());
            }
        }
    }
    assert!(worst <= 1e-4, "round trip error {worst:e} m");
}

#[test]
fn a_point_behind_a_camera_is_a_typed_error() {
    let cams = rig();
    // Behind camera A (eye at (1.3, −0.6, 0.8), looking back towards the table).
    let behind = Vector3::new(2.0, -1.0, 1.2);
    assert!(matches!(
        tracks::project(&cams, &behind),
        Err(KeyspaceError::BehindCamera { camera: 0, .. })
    ));
    // Tracks whose rays meet behind both cameras (the pinhole image of a point behind them)
    // are refused as well, instead of triangulating to a point no camera sees.
    let back = Vector3::new(2.5f64, 0.0, 1.5);
    let px: Vec<f32> = cams
        .iter()
        .flat_map(|c| {
            let q = c.to_camera(&back);
            assert!(q.z < 0.0);
            [
                (c.fx * q.x / q.z + c.cx) as f32,
                (c.fy * q.y / q.z + c.cy) as f32,
            ]
        })
        .collect();
    assert!(matches!(
        tracks::triangulate(&cams, &[px[0], px[1], px[2], px[3]]),
        Err(KeyspaceError::BehindCamera { .. })
    ));
    assert!(matches!(
        tracks::triangulate(&cams, &[f32::NAN, 0.0, 0.0, 0.0]),
        Err(KeyspaceError::Triangulation { .. })
    ));
}

#[test]
fn collapsed_keypoints_are_a_typed_error() {
    let p = Vector3::new(0.5, 0.0, 0.1);
    assert!(matches!(
        points::to_proprio(&[p; BODY_POINTS]),
        Err(KabschError::Degenerate { .. })
    ));
    let codec = Codec::new(Representation::Points);
    let flat = points::flatten(&[p; BODY_POINTS]);
    assert!(matches!(
        codec.action_to_proprio(&flat),
        Err(KeyspaceError::Degenerate(_))
    ));
    assert!(matches!(
        codec.action_to_proprio(&flat[..14]),
        Err(KeyspaceError::Shape { .. })
    ));
    // A closed gripper (width 0: both tips on the TCP) still has a pose.
    let closed = Proprio::from_slice(&[0.5, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0]).unwrap();
    let back = points::to_proprio(&points::robot_points(&closed)).unwrap();
    assert!(max_diff(&back.to_vec(), &closed.to_vec()) <= 1e-5);
}

fn synthetic(n: usize, embodiment: Embodiment, seed0: u64) -> Vec<Episode> {
    let cfg = SyntheticConfig {
        steps: 30,
        keypoints: 2,
        frames: 2,
    };
    (0..n as u64)
        .map(|i| episode(seed0 + i, embodiment, &cfg))
        .collect()
}

fn cfg() -> MethodConfig {
    MethodConfig::new(TrainConfig {
        net: DenoiserConfig::Mlp(MlpConfig {
            hidden: 32,
            blocks: 1,
            step_embed_dim: 16,
        }),
        steps: 25,
        batch_size: 16,
        warmup_steps: 2,
        lr: 1e-3,
        checkpoint_every: 0,
        seed: 5,
        ..TrainConfig::quick()
    })
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xdiff_keypoints_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn keypoint_methods_train_save_and_load_back_to_identical_chunks() {
    let (r, h) = (
        synthetic(2, Embodiment::Robot, 0),
        synthetic(3, Embodiment::Human, 100),
    );
    let (rr, hr): (Vec<&Episode>, Vec<&Episode>) = (r.iter().collect(), h.iter().collect());
    let c = cfg();
    // Unified observation stacks of the robot demos, as a rollout would feed them.
    let windows = c.train.windows(&[from_episode(&r[0])]).unwrap();
    let obs: Vec<f32> = windows[..3].iter().flat_map(|w| w.obs.clone()).collect();
    for m in [Method::PointPolicy, Method::MotionTracks] {
        let repr = m.representation().unwrap();
        let dir = tmp(m.name());
        let (actor, report) =
            method::train(m, &rr, &hr, &c, None, "synthetic", 0.5, Some(&dir), false).unwrap();
        assert_eq!(report.human_episodes_used, 3);
        assert_eq!(
            report.human_admitted_share, 1.0,
            "naive co-training: every k"
        );
        assert_eq!(report.train_steps, 25);
        // The unified interface: 10 + 3·2 state dims in, 10 proprio dims out; the noise is the
        // keypoint chunk.
        let s = actor.shape();
        assert_eq!((s.cond_dim, s.action_dim), (2 * 16, 10));
        assert_eq!(actor.noise_len(), 16 * repr.body_dim());
        let (loaded, meta) = TrainedActor::load(&dir).unwrap();
        assert_eq!(meta.method, m);
        assert_eq!(meta.representation, Some(repr));
        assert!(matches!(loaded, TrainedActor::Keyspace(_)));
        let noise: Vec<f32> = (0..3 * actor.noise_len())
            .map(|i| ((i as f32) * 0.37).sin())
            .collect();
        let a = actor.chunks(&obs, noise.clone(), 3).unwrap();
        let b = loaded.chunks(&obs, noise, 3).unwrap();
        assert_eq!(a.len(), 3 * 16 * 10);
        assert!(a.iter().all(|v| v.is_finite()), "{m}: a chunk has no pose");
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{m}: loaded actor differs"
        );
        // Every action is a valid pose: a unit 6D rotation and an opening in [0, 0.08].
        for p in a.chunks(10) {
            let p = Proprio::from_slice(p).unwrap();
            assert!((0.0..=0.08).contains(&p.width));
            assert!((p.rotation().norm() - 1.0).abs() < 1e-4);
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn keypoint_methods_need_human_episodes_with_hand_keypoints() {
    let r = synthetic(1, Embodiment::Robot, 0);
    let mut h = synthetic(1, Embodiment::Human, 100);
    let rr: Vec<&Episode> = r.iter().collect();
    for m in [Method::PointPolicy, Method::MotionTracks] {
        let err = method::train(m, &rr, &[], &cfg(), None, "synthetic", 0.5, None, false)
            .err()
            .unwrap();
        assert!(
            matches!(
                err,
                MethodError::NoEpisodes {
                    embodiment: "human",
                    ..
                }
            ),
            "{err}"
        );
    }
    h[0].steps[7].hand_keypoints = None;
    let hr: Vec<&Episode> = h.iter().collect();
    let err = method::train(
        Method::MotionTracks,
        &rr,
        &hr,
        &cfg(),
        None,
        "synthetic",
        0.5,
        None,
        false,
    )
    .err()
    .unwrap();
    assert!(
        matches!(
            err,
            MethodError::Keyspace(KeyspaceError::MissingHandKeypoints { seed: 100, step: 7 })
        ),
        "{err}"
    );
    assert!(err.to_string().contains("hand_keypoints"), "{err}");
    h[0].steps[7].hand_keypoints = Some(vec![[0.0; 3]; 20]);
    let hr: Vec<&Episode> = h.iter().collect();
    let err = method::train(
        Method::PointPolicy,
        &rr,
        &hr,
        &cfg(),
        None,
        "synthetic",
        0.5,
        None,
        false,
    )
    .err()
    .unwrap();
    assert!(
        matches!(
            err,
            MethodError::Keyspace(KeyspaceError::HandKeypointCount { found: 20, .. })
        ),
        "{err}"
    );
}

#[test]
fn a_keypoint_policy_rolls_out_on_the_panda() {
    let (robot, human) = real();
    let t = task::by_name("push-plate").unwrap();
    for m in [Method::PointPolicy, Method::MotionTracks] {
        let (actor, _) = method::train(
            m,
            &[robot],
            &[human],
            &cfg(),
            None,
            "push-plate",
            0.5,
            None,
            false,
        )
        .unwrap();
        let ev = evaluate(
            t.as_ref(),
            Arc::new(PandaModel::embedded()),
            &actor,
            2,
            FIRST_TEST_SEED,
            None,
        )
        .unwrap();
        assert_eq!(ev.rollouts, 2);
        assert!(ev.steps.iter().all(|&s| s > 0), "{m}: {:?}", ev.steps);
    }
}
