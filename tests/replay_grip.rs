//! The gripper command of a replayed action width: named after what broke. The robot's own
//! bottle demos slipped out on the lift at 13–14 N (self-replay 5/10) because a held width
//! commanded too little squeeze; a steeper map then kept a human's release from opening past
//! the object.

use xdiffusion::replay::{GRIP_HELD_MAX, GRIP_SQUEEZE, grip_command};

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

#[test]
fn a_human_release_two_centimetres_past_the_held_width_opens_past_the_egg() {
    // The egg is 4.4 cm wide; a human pinch holds it at 5.1 cm and opens to 7.1 cm to let go.
    let open = grip_command(0.051 + 0.02);
    assert!(
        open > 0.044 + 0.004,
        "the jaw opens to {open} on a 4.4 cm egg"
    );
}
