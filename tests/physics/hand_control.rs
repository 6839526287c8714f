//! Hand control: minimum-jerk wrist tracking at human speed, wrist rotation, synergy fingers.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use xdiffusion::embodiment::hand::*;
use xdiffusion::sim::{Sim, SimConfig};
use xdiffusion::trajectory::MIN_JERK_PEAK_RATE;

fn top_down(p: [f32; 3]) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), palm_rest_rotation())
}

struct Track {
    max_err_mm: f32,
    max_ang_err_deg: f32,
    peak_speed: f32,
    final_err_mm: f32,
}

fn track(from: Isometry3<f32>, to: Isometry3<f32>, peak_speed: f32) -> (Track, MinJerkSegment) {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &from, None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    ctl.command(
        sim.time(),
        WristCommand::MoveTo {
            pose: to,
            peak_speed,
        },
        Synergy::Open,
        0.0,
    );
    let seg = *ctl.segment();
    let mut t = Track {
        max_err_mm: 0.0,
        max_ang_err_deg: 0.0,
        peak_speed: 0.0,
        final_err_mm: 0.0,
    };
    let mut prev = hand.wrist_pose(&sim).translation.vector;
    let steps = ((seg.duration + 0.5) / sim.dt() as f64) as usize;
    for _ in 0..steps {
        ctl.apply(&mut sim, &hand);
        sim.step();
        let w = hand.wrist_pose(&sim);
        let want = seg.pose_at(sim.time());
        t.max_err_mm = t
            .max_err_mm
            .max((w.translation.vector - want.translation.vector).norm() * 1e3);
        t.max_ang_err_deg = t
            .max_ang_err_deg
            .max(w.rotation.angle_to(&want.rotation).to_degrees());
        t.peak_speed = t
            .peak_speed
            .max((w.translation.vector - prev).norm() / sim.dt());
        prev = w.translation.vector;
    }
    t.final_err_mm =
        (hand.wrist_pose(&sim).translation.vector - to.translation.vector).norm() * 1e3;
    (t, seg)
}

#[test]
fn segment_with_peak_speed_peaks_at_that_speed() {
    let s = MinJerkSegment::with_peak_speed(
        top_down([0.3, 0.0, 0.2]),
        top_down([0.6, 0.0, 0.2]),
        0.0,
        1.0,
        3.0,
    );
    assert!((s.duration - MIN_JERK_PEAK_RATE * 0.3).abs() < 1e-6);
    assert!((s.peak_speed() - 1.0).abs() < 1e-5);
    let mid = s.velocity_at(s.start + s.duration / 2.0).norm();
    assert!((mid - 1.0).abs() < 1e-4, "speed at mid-segment {mid}");
    assert_eq!(s.pose_at(-1.0), s.from);
    assert_eq!(s.pose_at(s.end() + 1.0), s.to);
}

#[test]
fn wrist_tracks_a_1_m_per_s_min_jerk_reach_within_a_few_mm() {
    let (t, seg) = track(top_down([0.3, -0.15, 0.2]), top_down([0.6, 0.1, 0.3]), 1.0);
    println!(
        "1 m/s reach over {:.3} m in {:.3} s: max tracking error {:.2} mm, measured peak speed {:.3} m/s, final error {:.2} mm",
        (seg.to.translation.vector - seg.from.translation.vector).norm(),
        seg.duration,
        t.max_err_mm,
        t.peak_speed,
        t.final_err_mm
    );
    assert!(t.max_err_mm < 5.0, "tracking error {} mm", t.max_err_mm);
    assert!(
        (t.peak_speed - 1.0).abs() < 0.05,
        "measured peak speed {} m/s",
        t.peak_speed
    );
    assert!(t.final_err_mm < 1.0);
}

#[test]
fn wrist_turns_to_a_side_grasp_orientation() {
    // Roll 90° (palm vertical) and yaw 60° at once: past what a top-down gripper does.
    let from = top_down([0.4, 0.0, 0.25]);
    let rot = UnitQuaternion::from_euler_angles(std::f32::consts::FRAC_PI_2, 0.0, 1.0)
        * palm_rest_rotation();
    let to = Isometry3::from_parts(Translation3::new(0.45, 0.05, 0.25), rot);
    let (t, seg) = track(from, to, 1.0);
    println!(
        "wrist turn {:.1}° in {:.3} s: max angular tracking error {:.2}°, max position error {:.2} mm",
        from.rotation.angle_to(&to.rotation).to_degrees(),
        seg.duration,
        t.max_ang_err_deg,
        t.max_err_mm
    );
    assert!(
        t.max_ang_err_deg < 3.0,
        "angular error {}°",
        t.max_ang_err_deg
    );
    assert!(t.max_err_mm < 5.0);
}

#[test]
fn fingers_reach_their_synergy_targets_in_free_air() {
    let spec = HandSpec::default();
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &spec, &top_down([0.4, 0.0, 0.3]), None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    for (syn, c) in [
        (Synergy::Pinch, 0.5),
        (Synergy::Power, 1.0),
        (Synergy::Flat, 0.0),
    ] {
        ctl.command(sim.time(), WristCommand::Keep, syn, c);
        for _ in 0..240 {
            ctl.apply(&mut sim, &hand);
            sim.step();
        }
        let want = spec.synergy_targets(syn.name(), c).unwrap();
        let got = hand.finger_angles(&sim);
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| (a - b).abs().to_degrees())
            .fold(0.0f32, f32::max);
        println!(
            "{}: worst finger joint error after 1 s {worst:.2}°",
            syn.name()
        );
        // Gravity on the phalanges against a 3 N·m/rad servo leaves ≲ 1° of droop.
        assert!(worst < 2.5, "{}: finger joint error {worst}°", syn.name());
    }
}

#[test]
fn commands_with_nan_closure_or_offset_are_harmless() {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(
        &mut sim,
        &HandSpec::default(),
        &top_down([0.4, 0.0, 0.3]),
        None,
    )
    .unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    ctl.command(sim.time(), WristCommand::Keep, Synergy::Pinch, f32::NAN);
    ctl.set_offset(Vector3::new(f32::NAN, 0.0, 0.0));
    for _ in 0..48 {
        ctl.apply(&mut sim, &hand);
        sim.step();
    }
    assert!(
        hand.wrist_pose(&sim)
            .translation
            .vector
            .iter()
            .all(|x| x.is_finite())
    );
}

#[test]
fn tremor_has_the_requested_rms_and_band() {
    use rand::SeedableRng;
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(4);
    let tr = Tremor::new(3.0, &mut rng);
    let n = 24_000;
    let ms: f64 = (0..n)
        .map(|i| tr.offset_at(i as f64 / 2400.0).norm_squared() as f64)
        .sum::<f64>()
        / n as f64;
    let rms_mm = ms.sqrt() * 1e3;
    println!("tremor: requested 3 mm rms, measured {rms_mm:.3} mm over 10 s");
    assert!((rms_mm - 3.0).abs() < 0.15, "tremor rms {rms_mm} mm");
    // Same seed, same tremor; zero amplitude, no tremor.
    let again = Tremor::new(3.0, &mut chacha20::ChaCha8Rng::seed_from_u64(4));
    assert_eq!(tr, again);
    let none = Tremor::new(0.0, &mut rng);
    assert_eq!(none.offset_at(0.37), Vector3::zeros());
}

#[test]
fn overshoot_plan_passes_the_target_and_comes_back() {
    let from = top_down([0.3, 0.0, 0.2]);
    let to = top_down([0.5, 0.0, 0.2]);
    let plan = MinJerkSegment::overshoot(from, to, 0.0, 0.03, 1.0, 3.0);
    assert_eq!(plan.len(), 2);
    assert!((plan[0].to.translation.x - 0.53).abs() < 1e-6);
    assert_eq!(plan[1].start, plan[0].end());
    assert_eq!(plan[1].to, to);

    // The controller follows the plan: the wrist passes x = 0.52 and ends at the target.
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &from, None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    ctl.follow(plan);
    let mut max_x: f32 = 0.0;
    while !ctl.segment_done(sim.time() - 0.3) {
        ctl.apply(&mut sim, &hand);
        sim.step();
        max_x = max_x.max(hand.wrist_pose(&sim).translation.x);
    }
    let end = hand.wrist_pose(&sim).translation.vector;
    println!(
        "overshoot 3 cm: wrist peaked at x = {max_x:.4}, ended at {:.4}",
        end.x
    );
    assert!(max_x > 0.525, "peak x {max_x}");
    assert!((end - to.translation.vector).norm() < 1e-3);
}

#[test]
fn chained_plan_with_a_hesitation_holds_in_between() {
    let a = top_down([0.3, 0.0, 0.2]);
    let b = top_down([0.4, 0.1, 0.2]);
    let c = top_down([0.5, 0.0, 0.25]);
    let mut plan = MinJerkSegment::chain(a, 0.0, &[(b, 1.0)], 3.0);
    let pause = MinJerkSegment::hold_for(b, plan[0].end(), 0.4);
    plan.push(pause);
    plan.extend(MinJerkSegment::chain(b, pause.end(), &[(c, 1.0)], 3.0));
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &a, None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    ctl.follow(plan.clone());
    let mid_pause = pause.start + 0.3;
    let mut at_pause = None;
    while !ctl.segment_done(sim.time() - 0.2) {
        ctl.apply(&mut sim, &hand);
        sim.step();
        if at_pause.is_none() && sim.time() >= mid_pause {
            at_pause = Some(hand.wrist_pose(&sim).translation.vector);
        }
    }
    let p = at_pause.unwrap();
    assert!(
        (p - b.translation.vector).norm() < 1e-3,
        "during the pause the wrist is at b: {p:?}"
    );
    assert!((hand.wrist_pose(&sim).translation.vector - c.translation.vector).norm() < 1e-3);
}
