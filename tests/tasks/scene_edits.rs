//! Bad scene input: a shipped scene with one edit must fail to build, with an error that names
//! the file and the field.

use xdiffusion::task::{embedded_scene, from_scene_text};

/// Builds `task` from its shipped scene with `from` replaced by `to` (saved as `edited.toml`)
/// and asserts that it is rejected with an error naming the file and `field`. The shipped
/// scene must contain `from`, so that an edit that matches nothing cannot pass.
pub fn assert_edit_rejected(task: &str, from: &str, to: &str, field: &str) {
    let shipped = embedded_scene(task).expect("registered task");
    assert!(shipped.contains(from), "{task}'s scene has no {from:?}");
    let text = shipped.replace(from, to);
    let err = from_scene_text(task, &text, "edited.toml")
        .err()
        .unwrap_or_else(|| panic!("{task} accepted {to:?}"))
        .to_string();
    assert!(
        err.contains("edited.toml") && err.contains(field),
        "{task}, {to:?}: {err}"
    );
}
