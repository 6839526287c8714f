//! The gripper command of a replayed action width: named after what broke. The robot's own
//! bottle demos slipped out on the lift at 13–14 N (self-replay 5/10) because a held width
//! commanded too little squeeze; a steeper map then kept a human's release from opening past
//! the object, and the constant squeeze kept the human's release (1.8 cm past the egg's free
//! gap) from opening at all until the latch told a release from a hold. On the peg, the mug
//! levered the robot's fingers open and the latch read that as a release.

use xdiffusion::replay::{
    GRIP_HELD_MAX, GRIP_SQUEEZE, GRIP_TURN, GripLatch, PRY_LOOKAHEAD, grip_command, widths_ahead,
};

/// 2 · 20 N / 2000 N/m: the gripper's force limit over its finger gain (embodiment::panda).
const FORCE_LIMIT_ERROR: f64 = 2.0 * 20.0 / 2000.0;

#[test]
fn every_held_width_commands_the_full_grip_force() {
    assert!((GRIP_SQUEEZE - FORCE_LIMIT_ERROR).abs() < 1e-12);
    // Robot on the egg, the mug, the bottle's corners; a human pinch on the egg and the mug.
    for held in [0.041, 0.0567, 0.0634, 0.051, 0.072] {
        assert!(held <= GRIP_HELD_MAX);
        let cmd = grip_command(held);
        assert!(
            held - cmd >= FORCE_LIMIT_ERROR - 1e-12,
            "held {held}: command {cmd} squeezes with less than the force limit"
        );
    }
}

#[test]
fn open_stays_open_shut_stays_shut_and_the_map_is_monotone() {
    // The stroke's open end (0.08 m as an f32), to the last bits of the linear segment.
    let open = xdiffusion::embodiment::proprio::MAX_WIDTH as f64;
    assert!((grip_command(open) - open).abs() < 1e-15);
    assert!((grip_command(0.2) - open).abs() < 1e-15);
    assert_eq!(grip_command(0.0), 0.0);
    assert_eq!(grip_command(-1.0), 0.0);
    let mut prev = -1.0;
    for k in 0..=800 {
        let c = grip_command(k as f64 * 1e-4);
        assert!(c >= prev, "not monotone at {}", k as f64 * 1e-4);
        prev = c;
    }
}

/// Widths of a g = 0 human serve (`cargo run --release -p xdiffusion-tools -- seeds
/// serve-egg --gap 0 --trace 0`): open, closing on the 4.4 cm egg, held at 4.12–4.40 cm
/// through the carry, then the release, which opens only to 6.0 cm.
const HUMAN_EGG_SERVE: [f64; 12] = [
    0.08, 0.08, 0.0674, 0.0435, 0.0412, 0.0422, 0.0440, 0.0431, 0.0499, 0.0595, 0.0602, 0.0602,
];

#[test]
fn a_human_release_just_past_the_egg_opens_the_jaw_past_the_egg() {
    // The width map alone squeezes it shut on the egg: the regression.
    assert!(grip_command(0.0602) < 0.044);
    let mut latch = GripLatch::new();
    let cmds: Vec<f64> = HUMAN_EGG_SERVE.iter().map(|&w| latch.command(w)).collect();
    // Approach and close: the width map's commands; the hold squeezes with the full force.
    for (i, (&w, &c)) in HUMAN_EGG_SERVE.iter().zip(&cmds).enumerate().take(8) {
        assert_eq!(c, grip_command(w), "step {i}");
    }
    // The release: 5.95 cm is the first width ≥ GRIP_TURN above the held 4.12 cm.
    const { assert!(0.0499 - 0.0412 < GRIP_TURN && 0.0595 - 0.0412 > GRIP_TURN) };
    assert_eq!(cmds[8], grip_command(0.0499));
    for (i, &c) in cmds.iter().enumerate().skip(9) {
        assert!(
            c > 0.044 + 0.01,
            "step {i}: the jaw opens to {c} on a 4.4 cm egg"
        );
    }
}

#[test]
fn tremor_on_a_held_width_keeps_the_squeeze_and_a_new_close_squeezes_again() {
    let mut latch = GripLatch::new();
    // The Panda on the bottle's corners with ±3 mm of tremor: held all along.
    for k in 0..40 {
        let w = 0.0634 + 0.003 * ((k as f64) * 0.7).sin();
        let c = latch.command(w);
        assert!(
            w - c >= FORCE_LIMIT_ERROR - 1e-12,
            "step {k}: command {c} for {w}"
        );
    }
    // Open to 7.5 cm, then close again on the egg.
    assert_eq!(latch.command(0.075), 0.075);
    assert_eq!(latch.command(0.068), 0.068);
    assert_eq!(latch.command(0.045), grip_command(0.045));
    assert_eq!(latch.command(0.043), grip_command(0.043));
}

#[test]
fn a_fresh_latch_commands_the_width_map() {
    for k in 0..=80 {
        let w = k as f64 * 1e-3;
        assert_eq!(GripLatch::new().command(w), grip_command(w));
    }
}

/// Widths of the mug robot expert's hang and release, seed 0 (steps 103–147; the replay of
/// `cargo run --release -p xdiffusion-tools -- mug-replay --seeds 0..1`): held at 5.7 cm,
/// levered open to the full 8 cm by the slide along the peg while the gripper squeezes, back
/// to 5.9–6.5 cm, then the release.
const MUG_HANG: [f64; 45] = [
    0.057, 0.057, 0.057, 0.057, 0.057, 0.057, 0.057, 0.061, 0.070, 0.080, 0.080, 0.080, 0.062,
    0.062, 0.062, 0.062, 0.062, 0.063, 0.064, 0.064, 0.064, 0.065, 0.065, 0.064, 0.061, 0.060,
    0.059, 0.059, 0.059, 0.059, 0.059, 0.059, 0.059, 0.059, 0.059, 0.059, 0.060, 0.069, 0.079,
    0.080, 0.080, 0.080, 0.080, 0.080, 0.080,
];

/// The replay's commands for `widths`, each knowing the next [`PRY_LOOKAHEAD`] widths.
fn replayed(widths: &[f64]) -> Vec<f64> {
    let mut latch = GripLatch::new();
    (0..widths.len())
        .map(|t| latch.command_ahead(widths[t], widths_ahead(widths, t)))
        .collect()
}

#[test]
fn a_jaw_levered_open_that_closes_back_keeps_squeezing_and_the_release_still_opens() {
    let release = MUG_HANG.iter().position(|&w| w == 0.069).unwrap();
    // Without looking ahead the latch lets go on the peg: the regression.
    let mut blind = GripLatch::new();
    let blind: Vec<f64> = MUG_HANG.iter().map(|&w| blind.command(w)).collect();
    assert_eq!(blind[8], 0.070);
    let cmds = replayed(&MUG_HANG);
    for (t, &c) in cmds.iter().enumerate().take(release) {
        assert!(
            MUG_HANG[t] - c >= FORCE_LIMIT_ERROR - 1e-12,
            "step {t}: command {c} for width {} lets the mug go",
            MUG_HANG[t]
        );
    }
    assert_eq!(cmds[release], 0.069);
    assert!(cmds[release + 1..].iter().all(|&c| c >= 0.079));
}

#[test]
fn a_release_is_read_at_once_when_the_jaw_stays_open() {
    // The g = 0 human's egg release: open to 6.0 cm and stay there.
    let mut w = HUMAN_EGG_SERVE.to_vec();
    w.extend([0.0602; 20]);
    let cmds = replayed(&w);
    assert_eq!(cmds[9], 0.0595);
    // A jaw that stays open past the look-ahead was released, and its close is a new grasp.
    let mut w = vec![0.05; 5];
    w.extend(vec![0.075; PRY_LOOKAHEAD + 1]);
    w.extend([0.05; 5]);
    let cmds = replayed(&w);
    assert_eq!(cmds[5], 0.075);
    assert_eq!(cmds[6 + PRY_LOOKAHEAD], grip_command(0.05));
}

/// The mug's hang as recorded actions: the widths of [`MUG_HANG`], the pose fixed.
fn mug_hang_actions() -> Vec<xdiffusion::embodiment::Proprio> {
    let mut p = xdiffusion::embodiment::Proprio::from_slice(&[
        0.5, 0.1, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.08,
    ])
    .unwrap();
    MUG_HANG
        .iter()
        .map(|&w| {
            p.width = w as f32;
            p
        })
        .collect()
}

#[test]
fn a_command_policy_learns_the_look_ahead_replays_squeeze_through_the_pry() {
    use xdiffusion::diffusion::EpisodeData;
    let actions = mug_hang_actions();
    let widths: Vec<f64> = actions.iter().map(|a| a.width as f64).collect();
    let cmds = xdiffusion::replay::grip_commands(&actions);
    let expected = replayed(&widths);
    assert_eq!(cmds.len(), expected.len());
    for (t, (c, e)) in cmds.iter().zip(&expected).enumerate() {
        assert!((c - e).abs() < 1e-6, "step {t}: {c} vs the replay's {e}");
    }
    let ep = EpisodeData {
        states: vec![vec![0.0; 3]; actions.len()],
        actions: actions.iter().map(|a| a.to_vec().to_vec()).collect(),
        tag: 0,
    };
    let rewritten = xdiffusion::policy_data::with_grip_commands(ep.clone());
    for (t, (new, old)) in rewritten.actions.iter().zip(&ep.actions).enumerate() {
        assert_eq!(new[..9], old[..9], "step {t}: only the width changes");
        assert!((new[9] as f64 - cmds[t]).abs() < 1e-6, "step {t}");
    }
    // The training target squeezes through the pry, where the measured width reads 8 cm.
    let pried = MUG_HANG.iter().position(|&w| w == 0.080).unwrap();
    assert!(
        rewritten.actions[pried][9] < 0.06,
        "{}",
        rewritten.actions[pried][9]
    );
    // A commanded width goes to the jaw as it is, within the stroke.
    let mut a = actions[pried];
    a.width = 0.031;
    assert!((xdiffusion::replay::action_target_commanded(&a).width - 0.031).abs() < 1e-6);
    a.width = 0.2;
    assert!((xdiffusion::replay::action_target_commanded(&a).width - 0.08).abs() < 1e-6);
}
