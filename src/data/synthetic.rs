//! Synthetic episodes with the shape of real ones, for tests and benches of everything
//! downstream of the sim (MCAP, windows, training) before or without the physics.
//!
//! A smooth reach-and-push path (minimum-jerk in time), `keypoints` points that follow it,
//! `frames` link/object frames, and a scene with one primitive of each shape. Everything is
//! drawn from `ChaCha8Rng::seed_from_u64(seed)`, so the same seed gives the same episode.

use std::collections::BTreeMap;
use std::f32::consts::FRAC_1_SQRT_2;

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use super::episode::{
    Dataset, Embodiment, Episode, EpisodeMeta, FramePose, HAND_KEYPOINTS, PROPRIO_DIM, Primitive,
    Shape, Step,
};

/// Size of a synthetic episode.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticConfig {
    /// Control steps (10 Hz): 120 = a 12 s demo.
    pub steps: usize,
    /// Task keypoints P.
    pub keypoints: usize,
    /// Frames per step: about a Panda's links plus fingers and objects.
    pub frames: usize,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            steps: 120,
            keypoints: 4,
            frames: 14,
        }
    }
}

/// 10 Hz in nanoseconds.
pub const CONTROL_PERIOD_NS: u64 = 100_000_000;

fn min_jerk(s: f32) -> f32 {
    crate::trajectory::min_jerk(f64::from(s)).0 as f32
}

/// One synthetic episode; human episodes carry hand keypoints and k* labels.
pub fn episode(seed: u64, embodiment: Embodiment, cfg: &SyntheticConfig) -> Episode {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start: [f32; 3] = [
        rng.random_range(0.3..0.6),
        rng.random_range(-0.2..0.2),
        rng.random_range(0.1..0.3),
    ];
    let goal: [f32; 3] = [
        rng.random_range(0.3..0.6),
        rng.random_range(-0.2..0.2),
        rng.random_range(0.02..0.1),
    ];
    let yaw0: f32 = rng.random_range(-1.0..1.0);
    let noise = if embodiment == Embodiment::Human {
        2e-3
    } else {
        5e-4
    };
    let kp_offsets: Vec<[f32; 3]> = (0..cfg.keypoints)
        .map(|_| [0.0, 0.0, 0.0].map(|_: f32| rng.random_range(-0.05..0.05)))
        .collect();

    let pose_at = |i: usize, rng: &mut ChaCha8Rng| -> ([f32; PROPRIO_DIM], f32) {
        let s = min_jerk(i as f32 / (cfg.steps.max(2) - 1) as f32);
        let mut p = [0.0; PROPRIO_DIM];
        for a in 0..3 {
            p[a] = start[a] + (goal[a] - start[a]) * s + rng.random_range(-noise..noise);
        }
        let yaw = yaw0 * (1.0 - s);
        let (sy, cy) = yaw.sin_cos();
        // 6D rotation of a top-down grasp rotated by `yaw` about z: columns x and y of R.
        p[3..9].copy_from_slice(&[cy, sy, 0.0, sy, -cy, 0.0]);
        p[9] = 0.08 * (1.0 - s);
        (p, yaw)
    };

    let mut steps = Vec::with_capacity(cfg.steps);
    let (mut cur, mut yaw) = pose_at(0, &mut rng);
    for i in 0..cfg.steps {
        let (next, next_yaw) = pose_at(i + 1, &mut rng);
        let keypoints = kp_offsets
            .iter()
            .map(|o| [goal[0] + o[0], goal[1] + o[1], o[2].abs() + 0.01])
            .collect();
        let frames = (0..cfg.frames)
            .map(|f| {
                let (s, c) = (0.5 * yaw * (f as f32 + 1.0) / cfg.frames as f32).sin_cos();
                FramePose {
                    name: format!("link{f}"),
                    parent: if f == 0 {
                        "world".into()
                    } else {
                        format!("link{}", f - 1)
                    },
                    translation: [0.0, 0.0, 0.1 + 0.01 * f as f32],
                    rotation: [0.0, 0.0, s, c],
                }
            })
            .collect();
        let hand_keypoints = (embodiment == Embodiment::Human).then(|| {
            (0..HAND_KEYPOINTS)
                .map(|k| {
                    let r = 0.01 * k as f32;
                    [
                        cur[0] + r,
                        cur[1] - r,
                        cur[2] + rng.random_range(-noise..noise),
                    ]
                })
                .collect()
        });
        steps.push(Step {
            t_ns: i as u64 * CONTROL_PERIOD_NS,
            proprio: cur,
            keypoints,
            action: next,
            frames,
            hand_keypoints,
        });
        cur = next;
        yaw = next_yaw;
    }

    let mut gap = serde_json::Map::new();
    gap.insert(
        "speed_ratio".into(),
        serde_json::json!(1.0 + f64::from(noise) * 100.0),
    );
    gap.insert("keypoint_noise_mm".into(), serde_json::json!(0.1f32));
    let mut extra = BTreeMap::new();
    extra.insert("generator".into(), serde_json::json!("synthetic"));
    let human = embodiment == Embodiment::Human;
    let meta = EpisodeMeta {
        task: "push-plate".into(),
        embodiment,
        gap_level: if human { 0.5 } else { 0.0 },
        gap: serde_json::Value::Object(gap),
        seed,
        success: rng.random_bool(0.9),
        robot_feasible: human.then(|| rng.random_bool(0.6)),
        replay_failure: None,
        kstar: human.then(|| {
            (0..cfg.steps / 8)
                .map(|_| rng.random_bool(0.8).then(|| rng.random_range(0..100u16)))
                .collect()
        }),
        extra,
    };
    let meta = EpisodeMeta {
        replay_failure: (meta.robot_feasible == Some(false)).then(|| "unreachable".to_string()),
        ..meta
    };
    let color = [0.8, 0.3, 0.2, 1.0];
    let ident = [0.0, 0.0, 0.0, 1.0];
    let scene = vec![
        Primitive {
            name: "table".into(),
            frame: "world".into(),
            translation: [0.5, 0.0, -0.02],
            rotation: ident,
            shape: Shape::Box {
                half_extents: [0.6, 0.8, 0.02],
            },
            color: [0.6, 0.5, 0.4, 1.0],
        },
        Primitive {
            name: "plate".into(),
            frame: "link0".into(),
            translation: goal,
            rotation: ident,
            shape: Shape::Cylinder {
                radius: 0.1,
                half_height: 0.01,
            },
            color,
        },
        Primitive {
            name: "egg".into(),
            frame: "world".into(),
            translation: start,
            rotation: ident,
            shape: Shape::Sphere { radius: 0.025 },
            color: [1.0, 1.0, 0.9, 1.0],
        },
        Primitive {
            name: "finger".into(),
            frame: format!("link{}", cfg.frames.saturating_sub(1)),
            translation: [0.0, 0.0, 0.05],
            rotation: [0.0, FRAC_1_SQRT_2, 0.0, FRAC_1_SQRT_2],
            shape: Shape::Capsule {
                radius: 0.01,
                half_height: 0.02,
            },
            color,
        },
    ];
    Episode { meta, steps, scene }
}

/// `n` episodes alternating robot and human, seeds `seed, seed + 1, ...`.
pub fn dataset(n: usize, seed: u64, cfg: &SyntheticConfig) -> Dataset {
    let episodes = (0..n)
        .map(|i| {
            let body = if i % 2 == 0 {
                Embodiment::Robot
            } else {
                Embodiment::Human
            };
            episode(seed + i as u64, body, cfg)
        })
        .collect();
    Dataset { episodes }
}
