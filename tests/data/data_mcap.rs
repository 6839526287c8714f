//! The dataset file format: exact round trip, determinism, typed errors on bad input, and the
//! `inspect` summary.

use std::collections::BTreeMap;
use std::io::Cursor;

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use xdiffusion::data::episode::{Embodiment, Episode, EpisodeMeta, FramePose, Primitive, Shape};
use xdiffusion::data::mcap::{EPISODE_TOPIC, SCENE_TOPIC, STEP_TOPIC, TF_TOPIC};
use xdiffusion::data::synthetic::{self, SyntheticConfig};
use xdiffusion::data::{
    DataError, Dataset, DatasetSummary, DatasetWriter, decode_dataset, encode_dataset,
    read_dataset, write_dataset,
};

fn small_cfg() -> SyntheticConfig {
    SyntheticConfig {
        steps: 12,
        keypoints: 3,
        frames: 4,
    }
}

/// Bit-exact comparison: `{:?}` prints every float with the shortest digits that identify it,
/// so `-0.0` and `0.0` (equal under `==`) print differently.
fn assert_identical(a: &Dataset, b: &Dataset) {
    assert_eq!(a, b);
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
}

/// Values chosen to break lossy encodings: signed zeros, subnormals, extreme magnitudes,
/// f64s that need 17 digits, u64::MAX, Unicode, empty and absent options.
fn awkward_dataset() -> Dataset {
    let cfg = small_cfg();
    let mut human = synthetic::episode(7, Embodiment::Human, &cfg);
    let s = &mut human.steps[3];
    s.proprio[0] = -0.0;
    s.proprio[1] = f32::from_bits(1); // smallest subnormal
    s.proprio[2] = f32::MAX;
    s.action[9] = 1.0e-30;
    s.keypoints[0] = [f32::MIN_POSITIVE, -f32::MAX, 3.0e38];
    s.frames[0].translation = [-0.0, 1.0e-42, 0.1];
    s.frames[1].name = "lïnk ☃".into();
    human.meta.seed = u64::MAX;
    human.meta.gap_level = 0.1;
    human.meta.gap = serde_json::json!({
        "speed": { "ratio": 0.1f32 as f64, "tiny": 1.2345678901234567e-300 },
        "grasp_offset_deg": 2.0f64.sqrt(),
        "big": u64::MAX,
        "neg": i64::MIN,
        "list": [1, -2.5, null, true, "x"],
    });
    human
        .meta
        .extra
        .insert("π".into(), serde_json::json!(std::f64::consts::PI));
    human.meta.robot_feasible = Some(false);
    human.meta.replay_failure = Some("velocity lag at step 40".into());
    human.meta.kstar = Some(vec![Some(0), None, Some(u16::MAX), None]);

    let mut robot = synthetic::episode(8, Embodiment::Robot, &cfg);
    robot.meta.kstar = Some(vec![]);
    robot.scene.clear();
    for s in &mut robot.steps {
        s.frames.clear();
        s.t_ns += 1; // not starting at 0
    }

    let empty = Episode {
        meta: EpisodeMeta::new("close-drawer", Embodiment::Robot, 1.0, 0),
        steps: vec![],
        scene: vec![],
    };
    let mut no_kp = synthetic::episode(
        9,
        Embodiment::Human,
        &SyntheticConfig {
            steps: 3,
            keypoints: 0,
            frames: 1,
        },
    );
    no_kp.meta.task = "bottle-upright".into();
    Dataset::new(vec![human, robot, empty, no_kp])
}

#[test]
fn round_trip_preserves_every_field_bit_for_bit() {
    let ds = awkward_dataset();
    let bytes = encode_dataset(&ds).unwrap();
    let back = decode_dataset(&bytes).unwrap();
    assert_identical(&ds, &back);
}

#[test]
fn round_trip_through_a_file() {
    let dir = tempdir("roundtrip");
    let path = dir.join("ds.mcap");
    let ds = synthetic::dataset(6, 100, &small_cfg());
    write_dataset(&path, &ds).unwrap();
    assert_identical(&ds, &read_dataset(&path).unwrap());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "temp file left behind"
    );
}

#[test]
fn identical_input_gives_identical_bytes() {
    let ds = synthetic::dataset(5, 1, &small_cfg());
    let a = encode_dataset(&ds).unwrap();
    let b = encode_dataset(&ds.clone()).unwrap();
    assert!(a == b, "two encodings differ");
    // Streaming episode by episode gives the same file as the one-shot helper.
    let mut w = DatasetWriter::new(Cursor::new(Vec::new())).unwrap();
    for e in &ds.episodes {
        w.write_episode(e).unwrap();
    }
    assert!(w.finish().unwrap().into_inner() == a);
    // And a file written from a different rayon pool size is the same too.
    let c = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| encode_dataset(&ds).unwrap());
    assert!(a == c);
}

#[test]
fn different_input_gives_different_bytes() {
    let mut ds = synthetic::dataset(2, 1, &small_cfg());
    let a = encode_dataset(&ds).unwrap();
    ds.episodes[1].steps[5].proprio[4] =
        f32::from_bits(ds.episodes[1].steps[5].proprio[4].to_bits() ^ 1);
    assert!(a != encode_dataset(&ds).unwrap());
}

#[test]
fn truncated_files_are_typed_errors_at_every_cut() {
    let ds = synthetic::dataset(3, 5, &small_cfg());
    let bytes = encode_dataset(&ds).unwrap();
    let n = bytes.len();
    let mut cuts: Vec<usize> = vec![0, 1, 7, 8, 9, 20, n - 8, n - 7, n - 1];
    cuts.extend((1..60).map(|i| i * n / 60));
    for cut in cuts {
        match decode_dataset(&bytes[..cut]) {
            Ok(_) => panic!("a file cut to {cut} of {n} bytes decoded"),
            Err(
                DataError::Truncated(_)
                | DataError::NotMcap
                | DataError::Mcap(_)
                | DataError::Corrupt(_),
            ) => {}
            Err(e) => panic!("cut at {cut}: unexpected error kind {e:?}"),
        }
    }
}

#[test]
fn a_small_file_cut_at_every_byte_is_an_error() {
    let cfg = SyntheticConfig {
        steps: 3,
        keypoints: 1,
        frames: 2,
    };
    let bytes = encode_dataset(&synthetic::dataset(2, 9, &cfg)).unwrap();
    for cut in 0..bytes.len() {
        assert!(
            decode_dataset(&bytes[..cut]).is_err(),
            "cut at {cut} of {} decoded",
            bytes.len()
        );
    }
}

#[test]
fn garbage_is_a_typed_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for len in [0usize, 1, 8, 64, 5000] {
        let junk: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        assert!(matches!(
            decode_dataset(&junk),
            Err(DataError::NotMcap | DataError::Truncated(_))
        ));
        // Valid magic, then garbage.
        let mut j = b"\x89MCAP0\r\n".to_vec();
        j.extend(&junk);
        assert!(
            decode_dataset(&j).is_err(),
            "magic + {len} random bytes decoded"
        );
    }
}

#[test]
fn flipped_bytes_never_panic_and_never_change_the_data_silently() {
    let ds = synthetic::dataset(2, 11, &small_cfg());
    let bytes = encode_dataset(&ds).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..200 {
        let mut b = bytes.clone();
        let i = rng.random_range(0..b.len());
        b[i] ^= 1 << rng.random_range(0..8);
        if let Ok(back) = decode_dataset(&b) {
            // Only bytes the reader does not use (indexes, statistics) may flip unnoticed.
            assert_identical(&ds, &back);
        }
    }
}

/// A minimal MCAP written by hand, with the given `(topic, schema name)` channels.
fn custom_file(channels: &[(&str, &str)]) -> Vec<u8> {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    for (topic, schema) in channels {
        let s = w.add_schema(schema, "protobuf", b"").unwrap();
        w.add_channel(s, topic, "protobuf", &BTreeMap::new())
            .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn a_wrong_schema_is_named() {
    let bytes = custom_file(&[
        (EPISODE_TOPIC, "xdiffusion.Episode"),
        (STEP_TOPIC, "foxglove.Log"),
    ]);
    match decode_dataset(&bytes) {
        Err(DataError::WrongSchema {
            topic,
            expected,
            found,
            ..
        }) => {
            assert_eq!(topic, STEP_TOPIC);
            assert_eq!(expected, "xdiffusion.Step");
            assert_eq!(found, "foxglove.Log");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_missing_channel_is_named() {
    let bytes = custom_file(&[
        (EPISODE_TOPIC, "xdiffusion.Episode"),
        (STEP_TOPIC, "xdiffusion.Step"),
        (SCENE_TOPIC, "foxglove.SceneUpdate"),
    ]);
    match decode_dataset(&bytes) {
        Err(DataError::MissingChannel { topic }) => assert_eq!(topic, TF_TOPIC),
        other => panic!("{other:?}"),
    }
    // An MCAP from another tool, with no channels at all.
    assert!(matches!(
        decode_dataset(&custom_file(&[])),
        Err(DataError::MissingChannel {
            topic: EPISODE_TOPIC
        })
    ));
}

#[test]
fn file_errors_name_the_path() {
    let dir = tempdir("path");
    let path = dir.join("junk.mcap");
    std::fs::write(&path, b"not an mcap").unwrap();
    let msg = read_dataset(&path).unwrap_err().to_string();
    assert!(
        msg.contains("junk.mcap") && msg.contains("not an MCAP"),
        "{msg}"
    );
    let msg = read_dataset(dir.join("absent.mcap"))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("absent.mcap"), "{msg}");
}

fn expect_invalid(ep: Episode, field_part: &str) {
    let ds = Dataset::new(vec![
        synthetic::episode(1, Embodiment::Robot, &small_cfg()),
        ep,
    ]);
    match encode_dataset(&ds) {
        Err(DataError::Invalid { episode, field, .. }) => {
            assert_eq!(episode, 1);
            assert!(field.contains(field_part), "{field}");
        }
        other => panic!("expected Invalid({field_part}), got {other:?}"),
    }
}

#[test]
fn invalid_episodes_are_rejected_with_the_field_named() {
    let base = synthetic::episode(2, Embodiment::Human, &small_cfg());
    let mut e = base.clone();
    e.steps[4].proprio[3] = f32::NAN;
    expect_invalid(e, "steps[4].proprio");
    let mut e = base.clone();
    e.steps[2].action[0] = f32::INFINITY;
    expect_invalid(e, "steps[2].action");
    let mut e = base.clone();
    e.steps[5].t_ns = e.steps[4].t_ns;
    expect_invalid(e, "steps[5].t_ns");
    let mut e = base.clone();
    e.steps[6].keypoints.pop();
    expect_invalid(e, "steps[6].keypoints");
    let mut e = base.clone();
    e.steps[1].hand_keypoints = Some(vec![[0.0; 3]; 5]);
    expect_invalid(e, "steps[1].hand_keypoints");
    let mut e = base.clone();
    e.steps[0].frames.push(FramePose {
        name: "x".into(),
        parent: "world".into(),
        translation: [0.0, f32::NAN, 0.0],
        rotation: [0.0, 0.0, 0.0, 1.0],
    });
    expect_invalid(e, "steps[0].frames");
    let mut e = base.clone();
    let dup = e.scene[0].clone();
    e.scene.push(dup);
    expect_invalid(e, "scene[4].name");
    let mut e = base.clone();
    e.scene.push(Primitive {
        name: "bad".into(),
        frame: "world".into(),
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
        shape: Shape::Sphere { radius: -1.0 },
        color: [1.0; 4],
    });
    expect_invalid(e, "scene[4].shape");
    let mut e = base;
    e.meta.gap_level = f32::NAN;
    expect_invalid(e, "gap_level");
}

#[test]
fn summary_reports_the_inspect_keys() {
    let cfg = small_cfg();
    let mut ds = synthetic::dataset(4, 20, &cfg);
    for (i, e) in ds.episodes.iter_mut().enumerate() {
        e.meta.success = i != 3;
        e.meta.robot_feasible = None;
        e.meta.replay_failure = None;
        e.meta.kstar = None;
    }
    // Never replayed: the feasible share is null, not 0.
    let s = DatasetSummary::new(&ds);
    let v = serde_json::to_value(&s).unwrap();
    assert_eq!(v["episodes"], 4);
    assert_eq!(v["success_rate"], 0.75);
    assert!(v["robot_feasible_share"].is_null());
    assert!(v["kstar"].is_null());
    assert_eq!(v["per_episode"].as_array().unwrap().len(), 4);
    for key in [
        "seed",
        "steps",
        "success",
        "feasible",
        "failure",
        "path_length_m",
        "peak_speed_mps",
    ] {
        assert!(
            v["per_episode"][0].get(key).is_some(),
            "per_episode lacks {key}"
        );
    }

    ds.episodes[1].meta.robot_feasible = Some(true);
    ds.episodes[3].meta.robot_feasible = Some(false);
    ds.episodes[3].meta.replay_failure = Some("unreachable".into());
    ds.episodes[1].meta.kstar = Some(vec![Some(10), None, Some(30)]);
    ds.episodes[3].meta.kstar = Some(vec![Some(20), None]);
    let s = DatasetSummary::new(&ds);
    assert_eq!(s.robot_feasible_share, Some(0.5));
    assert_eq!(s.replayed, 2);
    assert_eq!(s.failures.get("unreachable"), Some(&1));
    let k = s.kstar.unwrap();
    // 10, 20, 30 and two that never cross, ranked last: the median is the third, 30.
    assert_eq!((k.samples, k.never_share, k.p50), (5, 0.4, Some(30.0)));
    assert!(!s.per_episode[0].peak_speed_mps.is_nan());
}

#[test]
fn path_length_and_peak_speed_of_a_straight_line() {
    // 0.1 m per 0.1 s along x: 1 m/s, path 0.1 m per step.
    let mut ep = synthetic::episode(3, Embodiment::Robot, &small_cfg());
    for (i, s) in ep.steps.iter_mut().enumerate() {
        s.proprio[..3].copy_from_slice(&[0.1 * i as f32, 0.0, 0.0]);
    }
    let n = ep.steps.len() as f64;
    assert!((ep.path_length() - 0.1 * (n - 1.0)).abs() < 1e-5);
    assert!((ep.peak_speed() - 1.0).abs() < 1e-4);
    assert!((ep.duration_s() - 0.1 * (n - 1.0)).abs() < 1e-9);
}

fn tempdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("xdiff-data-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes a sample dataset for checks with other tools (the official `mcap` Python reader and
/// protobuf's strict descriptor pool; or open it in Foxglove):
/// `XDIFF_SAMPLE_MCAP=/tmp/sample.mcap cargo test --release --test data -- --ignored
/// data_mcap::write_sample`
#[test]
#[ignore = "writes a file for external tools; needs XDIFF_SAMPLE_MCAP"]
fn write_sample_file_for_external_tools() {
    let path = std::env::var("XDIFF_SAMPLE_MCAP").expect("set XDIFF_SAMPLE_MCAP");
    let ds = synthetic::dataset(4, 42, &SyntheticConfig::default());
    write_dataset(&path, &ds).unwrap();
    assert_eq!(read_dataset(&path).unwrap(), ds);
}

#[test]
fn update_meta_rewrites_labels_and_keeps_the_steps() {
    let dir = tempdir("update");
    let path = dir.join("ds.mcap");
    let ds = synthetic::dataset(3, 50, &small_cfg());
    write_dataset(&path, &ds).unwrap();
    xdiffusion::data::update_meta(&path, |i, m| {
        m.robot_feasible = Some(i == 1);
        m.kstar = Some(vec![Some(i as u16)]);
    })
    .unwrap();
    let back = read_dataset(&path).unwrap();
    for (i, (a, b)) in ds.episodes.iter().zip(&back.episodes).enumerate() {
        assert_eq!(a.steps, b.steps);
        assert_eq!(b.meta.robot_feasible, Some(i == 1));
        assert_eq!(b.meta.kstar, Some(vec![Some(i as u16)]));
    }
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
}

#[test]
fn flat_states_and_actions_have_the_documented_shapes() {
    let ep = synthetic::episode(5, Embodiment::Robot, &small_cfg());
    let d = ep.state_dim().unwrap();
    assert_eq!(d, 10 + 3 * 3);
    let s = ep.states_flat();
    assert_eq!(s.len(), ep.steps.len() * d);
    assert_eq!(&s[d..2 * d], ep.steps[1].state_vec().as_slice());
    let a = ep.actions_flat();
    assert_eq!(&a[10..20], &ep.steps[1].action);
}

mod property {
    use super::*;
    use proptest::prelude::*;

    /// Any finite f32, drawn from raw bit patterns so subnormals, signed zeros and extremes
    /// come up, not just "nice" numbers.
    fn finite() -> impl Strategy<Value = f32> {
        any::<u32>().prop_map(|b| {
            let x = f32::from_bits(b);
            if x.is_finite() {
                x
            } else {
                f32::from_bits(b & 0x807f_ffff)
            }
        })
    }

    fn step(p: usize, hand: bool, t_ns: u64) -> impl Strategy<Value = xdiffusion::data::Step> {
        (
            prop::array::uniform10(finite()),
            prop::collection::vec(prop::array::uniform3(finite()), p),
            prop::array::uniform10(finite()),
            prop::collection::vec(
                (
                    "[a-z_0-9é]{0,8}",
                    prop::array::uniform3(finite()),
                    prop::array::uniform4(finite()),
                ),
                0..4,
            ),
            prop::collection::vec(prop::array::uniform3(finite()), 21),
        )
            .prop_map(move |(proprio, keypoints, action, frames, h)| {
                xdiffusion::data::Step {
                    t_ns,
                    proprio,
                    keypoints,
                    action,
                    frames: frames
                        .into_iter()
                        .map(|(name, translation, rotation)| FramePose {
                            parent: format!("{name}_parent"),
                            name,
                            translation,
                            rotation,
                        })
                        .collect(),
                    hand_keypoints: hand.then_some(h),
                }
            })
    }

    fn episode() -> impl Strategy<Value = Episode> {
        (
            0usize..4,
            any::<bool>(),
            0usize..5,
            any::<u64>(),
            any::<f64>(),
            finite(),
        )
            .prop_flat_map(|(p, hand, n, seed, g, level)| {
                let steps: Vec<_> = (0..n)
                    .map(|i| step(p, hand, 7 + 100_000_000 * i as u64))
                    .collect();
                (steps, Just((seed, g, level)))
            })
            .prop_map(|(steps, (seed, g, level))| {
                let mut meta = EpisodeMeta::new("push-plate", Embodiment::Human, level, seed);
                if g.is_finite() {
                    meta.gap = serde_json::json!({ "knob": g });
                }
                meta.kstar = Some(vec![Some(seed as u16), None]);
                Episode {
                    meta,
                    steps,
                    scene: vec![],
                }
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        #[test]
        fn any_valid_dataset_round_trips_bit_for_bit(eps in prop::collection::vec(episode(), 0..4)) {
            let ds = Dataset::new(eps);
            let back = decode_dataset(&encode_dataset(&ds).unwrap()).unwrap();
            prop_assert_eq!(format!("{ds:?}"), format!("{back:?}"));
        }
    }
}
