//! `Gap`: presets, levels and bad input (issue 3 must-show "Bad input").

use xdiffusion::embodiment::gap::{Gap, GapError, GapPresets, Knob};

#[test]
fn embedded_presets_load_and_validate() {
    let p = GapPresets::embedded().expect("embodiments/gaps.toml parses");
    let names: Vec<&str> = p.names().collect();
    for want in ["none", "mild", "paper", "extreme"] {
        assert!(names.contains(&want), "preset {want} missing: {names:?}");
    }
}

#[test]
fn presets_sit_on_the_level_line() {
    // gaps.toml says none, mild, paper, extreme are g = 0, 0.25, 0.5, 1.
    for (name, g) in [
        ("none", 0.0),
        ("mild", 0.25),
        ("paper", 0.5),
        ("extreme", 1.0),
    ] {
        let p = Gap::preset(name).unwrap();
        let l = Gap::level(g).unwrap();
        let (a, b) = (toml::to_string(&p).unwrap(), toml::to_string(&l).unwrap());
        let close = |x: f32, y: f32| (x - y).abs() <= 1e-5 * (1.0 + y.abs());
        assert!(
            close(p.speed.ratio, l.speed.ratio)
                && close(p.grasp.side_share, l.grasp.side_share)
                && close(p.grasp.wrist_offset_deg, l.grasp.wrist_offset_deg)
                && close(p.reach.beyond_m, l.reach.beyond_m)
                && close(p.style.hesitation_s, l.style.hesitation_s)
                && close(p.style.overshoot_m, l.style.overshoot_m)
                && close(p.style.tremor_mm, l.style.tremor_mm)
                && close(p.style.narrow_release, l.style.narrow_release)
                && close(
                    p.observation.keypoint_noise_mm,
                    l.observation.keypoint_noise_mm
                ),
            "preset {name} is not level({g}):\n{a}\nvs\n{b}"
        );
    }
}

#[test]
fn level_is_monotone_in_every_knob() {
    let mut prev = Gap::level(0.0).unwrap();
    assert_eq!(prev, Gap::NONE);
    for i in 1..=10 {
        let g = Gap::level(i as f32 / 10.0).unwrap();
        assert!(g.speed.ratio > prev.speed.ratio);
        assert!(g.grasp.side_share > prev.grasp.side_share);
        assert!(g.grasp.wrist_offset_deg > prev.grasp.wrist_offset_deg);
        assert!(g.reach.beyond_m > prev.reach.beyond_m);
        assert!(g.style.hesitation_s > prev.style.hesitation_s);
        assert!(g.style.overshoot_m > prev.style.overshoot_m);
        assert!(g.style.tremor_mm > prev.style.tremor_mm);
        assert!(g.style.narrow_release > prev.style.narrow_release);
        assert!(g.observation.keypoint_noise_mm > prev.observation.keypoint_noise_mm);
        prev = g;
    }
    assert_eq!(prev, Gap::FULL);
}

#[test]
fn knob_level_moves_one_knob_only() {
    let g = Gap::knob_level(Knob::Speed, 1.0).unwrap();
    assert_eq!(g.speed, Gap::FULL.speed);
    assert_eq!(g.grasp, Gap::NONE.grasp);
    assert_eq!(g.observation, Gap::NONE.observation);
    for k in Knob::ALL {
        assert!(Gap::knob_level(k, 0.5).unwrap().validate().is_ok());
        assert!(Gap::knob_level(k, 1.5).is_err());
    }
}

#[test]
fn toml_round_trip_is_exact() {
    let g = Gap::level(0.37).unwrap();
    let dir = std::env::temp_dir().join(format!("xdiff-gap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gap.toml");
    g.save(&path).unwrap();
    assert_eq!(Gap::load(&path).unwrap(), g);
    std::fs::remove_dir_all(&dir).ok();
}

fn message(e: &GapError) -> String {
    let mut s = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(x) = src {
        s.push_str(" / ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}

#[test]
fn speed_ratio_below_one_names_the_knob_and_range() {
    let mut g = Gap::NONE;
    g.speed.ratio = 0.5;
    let e = g.validate().unwrap_err();
    assert!(
        matches!(
            e,
            GapError::OutOfRange {
                knob: "speed.ratio",
                ..
            }
        ),
        "{e:?}"
    );
    let m = message(&e);
    assert!(m.contains("speed.ratio") && m.contains("[1, 6]"), "{m}");
}

#[test]
fn negative_noise_names_the_knob_and_range() {
    let mut g = Gap::NONE;
    g.observation.keypoint_noise_mm = -1.0;
    let e = g.validate().unwrap_err();
    assert!(
        matches!(
            e,
            GapError::OutOfRange {
                knob: "observation.keypoint_noise_mm",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(message(&e).contains("[0, 30] mm"), "{}", message(&e));
}

#[test]
fn level_outside_unit_interval_is_rejected() {
    for g in [-0.1, 1.01, f32::NAN, f32::INFINITY] {
        let e = Gap::level(g).unwrap_err();
        assert!(matches!(e, GapError::Level(_)), "g = {g}: {e:?}");
        assert!(message(&e).contains("[0, 1]"));
    }
}

#[test]
fn nan_in_any_knob_is_rejected_by_name() {
    type Setter = (&'static str, fn(&mut Gap));
    let setters: [Setter; 9] = [
        ("speed.ratio", |g| g.speed.ratio = f32::NAN),
        ("grasp.side_share", |g| g.grasp.side_share = f32::NAN),
        ("grasp.wrist_offset_deg", |g| {
            g.grasp.wrist_offset_deg = f32::NAN
        }),
        ("reach.beyond_m", |g| g.reach.beyond_m = f32::NAN),
        ("style.hesitation_s", |g| g.style.hesitation_s = f32::NAN),
        ("style.overshoot_m", |g| g.style.overshoot_m = f32::NAN),
        ("style.tremor_mm", |g| g.style.tremor_mm = f32::NAN),
        ("style.narrow_release", |g| {
            g.style.narrow_release = f32::NAN
        }),
        ("observation.keypoint_noise_mm", |g| {
            g.observation.keypoint_noise_mm = f32::NAN
        }),
    ];
    for (name, set) in setters {
        let mut g = Gap::level(0.5).unwrap();
        set(&mut g);
        match g.validate() {
            Err(GapError::NotFinite { knob, .. }) => assert_eq!(knob, name),
            other => panic!("{name}: expected NotFinite, got {other:?}"),
        }
    }
}

#[test]
fn bad_preset_file_names_file_preset_and_knob() {
    let text = "[fast.speed]\nratio = 0.9\n[fast.grasp]\nside_share = 0.0\nwrist_offset_deg = 0.0\n\
                [fast.reach]\nbeyond_m = 0.0\n[fast.style]\nhesitation_s = 0.0\novershoot_m = 0.0\n\
                tremor_mm = 0.0\n[fast.observation]\nkeypoint_noise_mm = 0.0\n";
    let e = GapPresets::from_toml_str(text, "my_gaps.toml").unwrap_err();
    let m = message(&e);
    assert!(
        m.contains("my_gaps.toml") && m.contains("fast") && m.contains("speed.ratio"),
        "{m}"
    );
}

#[test]
fn unknown_field_and_unknown_preset_are_errors() {
    let e = Gap::from_toml_str("[speed]\nratio = 2.0\nturbo = 1\n", "x.toml").unwrap_err();
    assert!(matches!(e, GapError::Parse { .. }), "{e:?}");
    let e = Gap::preset("nope").unwrap_err();
    assert!(message(&e).contains("extreme"), "{}", message(&e));
}
