//! A real contact grasp: pick a 0.1 kg, 5 cm box, lift 0.2 m, carry 0.3 m at 0.3 m/s, set down.

use xdiffusion::expert::pick::{PickConfig, run_pick};

#[test]
fn panda_picks_carries_and_places_a_box_by_contact_with_under_2_mm_slip() {
    let r = run_pick(&PickConfig::default());
    println!("{r:?}");
    assert!(
        r.slip_mm <= 2.0,
        "box slipped {:.2} mm in the grasp",
        r.slip_mm
    );
    assert!(
        r.place_error_mm <= 10.0,
        "box placed {:.1} mm off",
        r.place_error_mm
    );
    assert!(r.success);
    assert!(r.peak_velocity_ratio <= 1.01);
}

#[test]
fn the_same_scripted_episode_twice_gives_bit_identical_poses() {
    let a = run_pick(&PickConfig::default());
    let b = run_pick(&PickConfig::default());
    assert_eq!(a.fingerprint, b.fingerprint);
}

#[test]
fn a_box_too_heavy_for_the_grip_force_is_not_lifted() {
    // 2 × 20 N × µ 1.0 holds ~4 kg; 6 kg must slip out: the grasp is friction, not a weld.
    let r = run_pick(&PickConfig {
        box_mass: 6.0,
        ..Default::default()
    });
    assert!(!r.success, "{r:?}");
}
