//! Bad robot descriptions give typed errors that name the file and the element, in the library
//! and on the CLI (non-zero exit, no panic).

use std::process::Command;
use xdiffusion::embodiment::panda::{ModelError, PandaModel, model::EMBEDDED_URDF};

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("xdiff-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn the_embedded_description_is_valid_and_matches_the_datasheet() {
    let m = PandaModel::embedded();
    assert_eq!(
        m.limits.velocity,
        [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
    );
    assert_eq!(m.limits.effort, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    assert_eq!(
        m.limits.acceleration,
        [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    );
    assert_eq!(m.limits.upper[5], 3.7525);
    assert_eq!(m.finger_stroke, 0.04);
}

#[test]
fn malformed_xml_names_the_file() {
    let p = write("malformed.urdf", "<robot name=\"panda\"><link name=\"a\">");
    let e = PandaModel::from_file(&p).unwrap_err();
    assert!(matches!(e, ModelError::Malformed { .. }), "{e}");
    assert!(e.to_string().contains("malformed.urdf"), "{e}");
}

#[test]
fn a_missing_joint_names_the_file_and_the_joint() {
    let text = EMBEDDED_URDF.replace("name=\"panda_joint4\"", "name=\"elbow\"");
    let p = write("missing.urdf", &text);
    let e = PandaModel::from_file(&p).unwrap_err();
    assert!(
        matches!(e, ModelError::MissingJoint { ref joint, .. } if joint == "panda_joint4"),
        "{e}"
    );
    assert!(e.to_string().contains("missing.urdf") && e.to_string().contains("panda_joint4"));
}

#[test]
fn an_inverted_limit_names_the_file_and_the_joint() {
    let text = EMBEDDED_URDF.replace(
        "lower=\"-3.0718\" upper=\"-0.0698\"",
        "lower=\"-0.0698\" upper=\"-3.0718\"",
    );
    let p = write("inverted.urdf", &text);
    let e = PandaModel::from_file(&p).unwrap_err();
    assert!(
        matches!(e, ModelError::InvertedLimit { ref joint, .. } if joint == "panda_joint4"),
        "{e}"
    );
    assert!(e.to_string().contains("inverted.urdf"));
}

#[test]
fn a_missing_file_is_an_io_error_naming_it() {
    let e = PandaModel::from_file(std::path::Path::new("/nonexistent/panda.urdf")).unwrap_err();
    assert!(
        matches!(e, ModelError::Io { .. }) && e.to_string().contains("/nonexistent/panda.urdf")
    );
}

#[test]
fn the_cli_exits_non_zero_with_the_message_and_does_not_panic() {
    let text = EMBEDDED_URDF.replace("name=\"panda_joint2\"", "name=\"shoulder\"");
    let p = write("cli_missing.urdf", &text);
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(["robot", "fk", "--q", "0,0,0,-1.5,0,1.5,0", "--urdf"])
        .arg(&p)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cli_missing.urdf") && err.contains("panda_joint2"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn cli_fk_prints_the_tcp_pose_as_json() {
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args([
            "robot",
            "fk",
            "--q",
            "0,0,0,-1.5707963,0,1.5707963,0.7853982",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Reference values from the Craig-DH chain (tests/physics/panda_fk.rs) at this
    // configuration, where the TCP points straight down: quaternion ±[0, 1, 0, 0].
    let pos = v["pos"].as_array().unwrap();
    assert_eq!(pos.len(), 3);
    assert!((pos[0].as_f64().unwrap() - 0.5545).abs() < 1e-3);
    assert!((pos[2].as_f64().unwrap() - 0.5211).abs() < 1e-3);
    let q = v["quat"].as_array().unwrap();
    assert!((q[1].as_f64().unwrap().abs() - 1.0).abs() < 1e-5);
}

#[test]
fn cli_ik_reports_unreachable_with_a_non_zero_exit() {
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(["robot", "ik", "--pos", "1.2,0,0.1", "--quat", "0,1,0,0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unreachable"));
}

#[test]
fn cli_ik_solution_is_within_limits_and_reproduces_the_pose() {
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args([
            "robot",
            "ik",
            "--pos",
            "0.5,0.1,0.2",
            "--quat",
            "0,1,0,0",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let q: Vec<f64> = v["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let q: [f64; 7] = q.try_into().unwrap();
    let m = PandaModel::embedded();
    assert!(m.limits.contains(&q));
    let t = m.chain.fk(&q);
    assert!((t.translation.vector - nalgebra::Vector3::new(0.5, 0.1, 0.2)).norm() < 1e-4);
}
