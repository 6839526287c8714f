//! Planar rigid motion of the classifier's training samples: a random turn about the vertical
//! and a random shift of each sample's whole scene.
//!
//! Why: the scenes spread their start poses wide on purpose (docs/design.md §4), so 5 robot
//! demos, 3 per cross-fitting fold, leave most starts unseen. A classifier that can read where
//! a scene stands, or which way it faces, can then lean on *where* the robot demos were rather
//! than *how* the robot moves. On some data seeds the g = 0 humans read "human" by where their
//! drawer stood, on others by which way the cabinet faced. The held-out robot null cannot see
//! that when all the robot demos lie on one side (docs/experiments/instrument.md, sessions 18
//! and 19).
//!
//! The remedy turns each training sample by one uniform angle θ ∈ [−φ, φ] about the vertical
//! through its current grasp point, then moves it by one uniform (dx, dy) ∈ [−r, r]². Points
//! (the grasp point, keypoints in the base frame, absolute action positions) turn and move;
//! vectors (rotation columns, keypoints seen from the grasp point, relative actions) only
//! turn; heights and widths stay. So every relative quantity (speeds, the grasp frame against
//! the objects, widths, offsets) is unchanged and the embodiment signal stays. The motion acts
//! on the clean sample, before it is noised. Only training samples move: checkpoint selection
//! and every reported curve use the recorded windows.

use super::classifier::{Result, XdiffError};
use crate::diffusion::{ActionFrame, Normalizer, ObsActNormalizer, ObsFrame};
use crate::policy_data::{PlanarDims, action_planar_dims, state_planar_dims};
use chacha20::ChaCha8Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// The frames the classifier's windows are in, which say which dims are points and which
/// vectors. Set by the method from its trainer (`method::compute_kstar`); the default is the
/// windows as recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WindowFrames {
    pub obs: ObsFrame,
    pub action: ActionFrame,
}

impl Default for WindowFrames {
    fn default() -> Self {
        Self {
            obs: ObsFrame::Absolute,
            action: ActionFrame::Absolute,
        }
    }
}

/// One sample's motion: the turn's cosine and sine, and the shift (m).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Draw {
    cos: f32,
    sin: f32,
    shift: [f32; 2],
}

/// The augmentation of one classifier run, in normalized units.
#[derive(Clone, Debug)]
pub(crate) struct PlanarMotion {
    shift_m: f32,
    turn_rad: f32,
    obs: (Normalizer, PlanarDims),
    act: (Normalizer, PlanarDims),
}

impl PlanarMotion {
    /// `None` when both half-widths are 0. Otherwise `norm`'s dims in `frames` must be the
    /// unified layout (proprio ⊕ keypoints), since that says which dims are points.
    pub(crate) fn new(
        shift_m: f32,
        turn_deg: f32,
        norm: &ObsActNormalizer,
        frames: WindowFrames,
    ) -> Result<Option<Self>> {
        if shift_m == 0.0 && turn_deg == 0.0 {
            return Ok(None);
        }
        let field = if shift_m != 0.0 {
            "classifier.shift_m"
        } else {
            "classifier.turn_deg"
        };
        let layout = |what: &str, dims: Option<PlanarDims>| {
            dims.ok_or_else(|| {
                XdiffError::config(
                    field,
                    format!(
                        "needs the unified {what} layout (proprio ⊕ keypoints) to know which \
                         dims are positions; set classifier.shift_m and classifier.turn_deg \
                         to 0 for other data"
                    ),
                )
            })
        };
        let s = layout("state", state_planar_dims(norm.obs.dim(), frames.obs))?;
        let a = layout(
            "action",
            action_planar_dims(norm.action.dim(), frames.action),
        )?;
        Ok(Some(Self {
            shift_m,
            turn_rad: turn_deg.to_radians(),
            obs: (norm.obs.clone(), s),
            act: (norm.action.clone(), a),
        }))
    }

    /// One sample's motion, drawn from `rng` (a half-width of 0 draws nothing).
    pub(crate) fn draw(&self, rng: &mut ChaCha8Rng) -> Draw {
        let r = self.shift_m;
        let shift = if r > 0.0 {
            [rng.random_range(-r..=r), rng.random_range(-r..=r)]
        } else {
            [0.0; 2]
        };
        let phi = self.turn_rad;
        let theta: f32 = if phi > 0.0 {
            rng.random_range(-phi..=phi)
        } else {
            0.0
        };
        Draw {
            cos: theta.cos(),
            sin: theta.sin(),
            shift,
        }
    }

    /// Moves one clean normalized sample in place: its observation stack `[T_o · S]` and its
    /// chunk `[T_p · A]`. The turn is about the grasp point of the stack's last frame.
    pub(crate) fn apply(&self, obs: &mut [f32], chunk: &mut [f32], d: Draw) {
        let (on, od) = &self.obs;
        let s = on.dim();
        let last = &obs[obs.len() - s..];
        let centre = [on.unnormalize_at(0, last[0]), on.unnormalize_at(1, last[1])];
        for frame in obs.chunks_mut(s) {
            move_frame(frame, on, od, centre, d);
        }
        let (an, ad) = &self.act;
        for frame in chunk.chunks_mut(an.dim()) {
            move_frame(frame, an, ad, centre, d);
        }
    }
}

fn move_frame(f: &mut [f32], n: &Normalizer, dims: &PlanarDims, c: [f32; 2], d: Draw) {
    let turn = |x: f32, y: f32| [d.cos * x - d.sin * y, d.sin * x + d.cos * y];
    for &[i, j] in &dims.points {
        let [x, y] = turn(
            n.unnormalize_at(i, f[i]) - c[0],
            n.unnormalize_at(j, f[j]) - c[1],
        );
        put(f, n, [i, j], [c[0] + x + d.shift[0], c[1] + y + d.shift[1]]);
    }
    for &[i, j] in &dims.vectors {
        let v = turn(n.unnormalize_at(i, f[i]), n.unnormalize_at(j, f[j]));
        put(f, n, [i, j], v);
    }
}

/// Writes raw values `v` into dims `[i, j]` of a normalized frame.
fn put(f: &mut [f32], n: &Normalizer, [i, j]: [usize; 2], v: [f32; 2]) {
    f[i] = n.normalize_at(i, v[0]);
    f[j] = n.normalize_at(j, v[1]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diffusion::Normalizer;
    use rand::SeedableRng;

    /// A normalizer with distinct per-dim scales and offsets, so that a motion applied in the
    /// wrong units shows.
    fn norm(dim: usize) -> Normalizer {
        let scale: Vec<f32> = (0..dim).map(|i| 1.5 + 0.25 * i as f32).collect();
        let offset: Vec<f32> = (0..dim).map(|i| 0.1 * i as f32 - 0.3).collect();
        Normalizer {
            min: vec![0.0; dim],
            max: vec![1.0; dim],
            scale,
            offset,
        }
    }

    fn raw_of(n: &Normalizer, v: &[f32]) -> Vec<f32> {
        v.iter()
            .enumerate()
            .map(|(i, x)| n.unnormalize_at(i % n.dim(), *x))
            .collect()
    }

    const KEYPOINTS: [[f32; 3]; 2] = [[0.6, 0.05, 0.1], [0.45, -0.2, 0.12]];

    /// A proprio: grasp point `g`, the grasp frame turned by `yaw` about z, width 0.04.
    fn proprio(g: [f32; 3], yaw: f32) -> Vec<f32> {
        let (c, s) = (yaw.cos(), yaw.sin());
        vec![g[0], g[1], g[2], c, s, 0.0, -s, c, 0.0, 0.04]
    }

    /// One `AlsoFromGrasp` state frame: the proprio, the two keypoints, then the keypoints
    /// less the grasp point.
    fn state(g: [f32; 3], yaw: f32) -> Vec<f32> {
        let mut v = proprio(g, yaw);
        KEYPOINTS.iter().for_each(|p| v.extend(p));
        for p in KEYPOINTS {
            v.extend([p[0] - g[0], p[1] - g[1], p[2] - g[2]]);
        }
        v
    }

    #[test]
    fn a_turn_and_shift_are_one_rigid_motion_about_the_current_grasp_point() {
        let frames = WindowFrames {
            obs: ObsFrame::AlsoFromGrasp { skip: 10 },
            action: ActionFrame::Absolute,
        };
        let s_dim = 22;
        let (on, an) = (norm(s_dim), norm(10));
        let motion = PlanarMotion::new(
            0.3,
            90.0,
            &ObsActNormalizer {
                obs: on.clone(),
                action: an.clone(),
            },
            frames,
        )
        .unwrap()
        .unwrap();
        // Two frames at different grasp points; the centre is the last one's.
        let grasp = [[0.5f32, -0.1, 0.3], [0.52, -0.06, 0.29]];
        let raw_obs: Vec<f32> = [state(grasp[0], 0.2), state(grasp[1], 0.25)].concat();
        let actions: Vec<([f32; 3], f32)> = (0..4)
            .map(|j| {
                (
                    [0.55 + 0.02 * j as f32, 0.1 * j as f32 - 0.2, 0.28],
                    0.1 * j as f32,
                )
            })
            .collect();
        let raw_act: Vec<f32> = actions.iter().flat_map(|&(g, y)| proprio(g, y)).collect();
        let (mut obs, mut act) = (raw_obs.clone(), raw_act.clone());
        on.normalize(&mut obs);
        an.normalize(&mut act);
        let d = motion.draw(&mut ChaCha8Rng::seed_from_u64(3));
        motion.apply(&mut obs, &mut act, d);
        let (o, a) = (raw_of(&on, &obs), raw_of(&an, &act));
        let theta = d.sin.atan2(d.cos);
        assert!(theta.abs() > 0.05, "the draw should turn: {theta}");
        let c = [grasp[1][0], grasp[1][1]];
        // Where R(p − c) + c + t puts a point, and R v a vector.
        let point = |p: &[f32]| {
            let (x, y) = (p[0] - c[0], p[1] - c[1]);
            [
                c[0] + d.cos * x - d.sin * y + d.shift[0],
                c[1] + d.sin * x + d.cos * y + d.shift[1],
            ]
        };
        let vector = |v: &[f32]| [d.cos * v[0] - d.sin * v[1], d.sin * v[0] + d.cos * v[1]];
        let close = |got: &[f32], want: [f32; 2], what: &str| {
            assert!(
                (got[0] - want[0]).abs() < 1e-4 && (got[1] - want[1]).abs() < 1e-4,
                "{what}: {got:?} vs {want:?}"
            );
        };
        for f in 0..2 {
            let (fo, fr) = (
                &o[f * s_dim..(f + 1) * s_dim],
                &raw_obs[f * s_dim..(f + 1) * s_dim],
            );
            close(&fo[0..2], point(&fr[0..2]), "grasp point");
            close(&fo[3..5], vector(&fr[3..5]), "first rotation column");
            close(&fo[6..8], vector(&fr[6..8]), "second rotation column");
            for j in 0..2 {
                let (ab, rel) = (10 + 3 * j, 16 + 3 * j);
                close(&fo[ab..ab + 2], point(&fr[ab..ab + 2]), "keypoint");
                close(
                    &fo[rel..rel + 2],
                    vector(&fr[rel..rel + 2]),
                    "keypoint from grasp",
                );
            }
            // Heights, widths and the columns' z stay.
            for i in [2, 5, 8, 9, 12, 15, 18, 21] {
                assert!(
                    (fo[i] - fr[i]).abs() < 1e-4,
                    "dim {i}: {} vs {}",
                    fo[i],
                    fr[i]
                );
            }
        }
        for (fa, fr) in a.chunks(10).zip(raw_act.chunks(10)) {
            close(&fa[0..2], point(&fr[0..2]), "action position");
            close(&fa[3..5], vector(&fr[3..5]), "action rotation");
            assert!((fa[2] - fr[2]).abs() < 1e-4 && (fa[9] - fr[9]).abs() < 1e-4);
        }
    }

    #[test]
    fn nothing_to_do_is_none_and_other_layouts_are_errors() {
        let n = ObsActNormalizer {
            obs: norm(16),
            action: norm(10),
        };
        let f = WindowFrames::default();
        assert!(PlanarMotion::new(0.0, 0.0, &n, f).unwrap().is_none());
        assert!(PlanarMotion::new(0.0, 30.0, &n, f).unwrap().is_some());
        let bad = ObsActNormalizer {
            obs: norm(15),
            action: norm(10),
        };
        let e = PlanarMotion::new(0.0, 30.0, &bad, f).unwrap_err();
        assert!(e.to_string().contains("`classifier.turn_deg`:"), "{e}");
        let e = PlanarMotion::new(0.3, 0.0, &bad, f).unwrap_err();
        assert!(e.to_string().contains("`classifier.shift_m`:"), "{e}");
    }
}
