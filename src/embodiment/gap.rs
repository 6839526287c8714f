//! `Gap`: the procedural embodiment gap of docs/design.md §5, the x-axis of every study.
//!
//! Five knob groups, each field with a physical unit and a validated range. [`Gap::level`] moves
//! all of them together from "the human behaves like the robot" (g = 0) to "large mismatch"
//! (g = 1); [`Gap::knob_level`] moves one group alone, for ablations. Presets live in
//! `embodiments/gaps.toml` (`none`, `mild`, `paper`, `extreme`).
//!
//! The gap only says *how* the human demonstrator departs from the robot; the human expert
//! scripts turn it into motion, and replay on the Panda *measures* whether a demo stays
//! robot-feasible (docs/design.md §5).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The embedded presets, so that the crate works without its data directory.
const PRESETS_TOML: &str = include_str!("../../embodiments/gaps.toml");

/// Why a gap is not usable. Messages name the knob (as in the TOML) and its range.
#[derive(Debug, thiserror::Error)]
pub enum GapError {
    #[error("gap knob {knob} = {value} {unit} is outside its range [{min}, {max}] {unit}")]
    OutOfRange {
        knob: &'static str,
        value: f32,
        min: f32,
        max: f32,
        unit: &'static str,
    },
    #[error("gap knob {knob} is {value}, it must be a finite number in [{min}, {max}] {unit}")]
    NotFinite {
        knob: &'static str,
        value: f32,
        min: f32,
        max: f32,
        unit: &'static str,
    },
    #[error("gap level g = {0} is outside [0, 1]")]
    Level(f32),
    #[error("unknown gap preset {name:?}; known presets: {known}")]
    UnknownPreset { name: String, known: String },
    #[error("cannot write gap file: {0}")]
    Write(#[from] crate::fsutil::FsError),
    #[error("cannot read gap file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot parse gap file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("gap file {path}: {source}")]
    InFile {
        path: String,
        #[source]
        source: Box<GapError>,
    },
    #[error("gap file {path}, preset [{preset}]: {source}")]
    InPreset {
        path: String,
        preset: String,
        #[source]
        source: Box<GapError>,
    },
}

/// How much faster the human moves than the robot can follow.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedGap {
    /// How much faster than the robot's plan the human moves (ratio, range [1, 6]): every
    /// free-space move `ratio`× faster, moves in contact √ratio× (humans slow down near
    /// things). The robot plans at ≤ 0.25 m/s, inside the Panda controller's 0.3 m/s operating
    /// TCP limit (`panda::limits::OPERATING_TCP_SPEED`), so on a reach planned at that limit
    /// the human's peak wrist speed is `ratio`× what the Panda follows when it replays the
    /// path: 0.90 m/s against ≤ 0.30 m/s at 3, measured at physics rate in
    /// `tests/physics/hand_speed_gap.rs`. 1 = the human moves as the robot does; 4 at g = 1
    /// turns the robot's 0.25 m/s moves into 1 m/s human reaches, the top of human reaching
    /// speeds.
    pub ratio: f32,
}

/// How the human grasps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspGap {
    /// Share of demonstrations that grasp from the side (palm vertical, lateral synergy) or
    /// with a multi-finger pinch, instead of a robot-like top-down two-finger grasp (share,
    /// range [0, 1]). 0 = always robot-like; 0.8 at g = 1 leaves a few robot-like grasps.
    pub side_share: f32,
    /// Largest wrist rotation about the approach axis away from the robot's grasp orientation
    /// (deg, range [0, 180]). 90° at g = 1 reaches past the Panda's joint-7 comfort zone.
    pub wrist_offset_deg: f32,
}

/// Where the human may put things.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachGap {
    /// How far targets may lie beyond the Panda's comfortable workspace (m, range [0, 0.4]).
    /// 0.15 m at g = 1: an arm's length more than the robot would choose, still on the table.
    pub beyond_m: f32,
}

/// Human motion style.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StyleGap {
    /// Mean pause before a grasp or a release (s, range [0, 3]). 0.6 s at g = 1: a visible
    /// hesitation that a 10 Hz policy with T_o = 2 cannot explain from its observation.
    pub hesitation_s: f32,
    /// Overshoot past a waypoint before correcting (m, range [0, 0.1]). 3 cm at g = 1, the size
    /// of fast human reaches that are corrected late.
    pub overshoot_m: f32,
    /// Wrist tremor, RMS displacement at 8–12 Hz (mm, range [0, 10]; see
    /// `hand::Tremor`). Physiological tremor is ≲ 1 mm; 3 mm at g = 1 stands for a fatigued or
    /// hurried demonstrator.
    pub tremor_mm: f32,
    /// How narrowly the hand lets go of what it holds (share, range [0, 1]): 0 opens to the
    /// jaw's full opening, as the robot does; 1 opens only
    /// [`crate::expert::human::RELEASE_CLEARANCE`] past the held object, as people let go of
    /// something standing or hanging, and keeps that opening while it withdraws. Missing in
    /// files written before it existed: 0.
    #[serde(default)]
    pub narrow_release: f32,
}

/// What the observer (a hand-pose estimator) adds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationGap {
    /// Per-axis Gaussian noise on each hand keypoint (mm, range [0, 30]). 3D hand-pose
    /// estimators such as HaMeR are ≈ 5–10 mm off; 10 mm at g = 1.
    pub keypoint_noise_mm: f32,
}

/// The embodiment gap: every knob of docs/design.md §5 in one validated value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gap {
    pub speed: SpeedGap,
    pub grasp: GraspGap,
    pub reach: ReachGap,
    pub style: StyleGap,
    pub observation: ObservationGap,
}

/// One knob group, for single-knob ablations ([`Gap::knob_level`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Knob {
    Speed,
    Grasp,
    Reach,
    Style,
    Observation,
}

impl Knob {
    pub const ALL: [Knob; 5] = [
        Knob::Speed,
        Knob::Grasp,
        Knob::Reach,
        Knob::Style,
        Knob::Observation,
    ];
}

/// One scalar knob: its TOML name, its value, range and unit.
struct KnobValue {
    name: &'static str,
    value: f32,
    min: f32,
    max: f32,
    unit: &'static str,
}

impl Gap {
    /// g = 0: the human behaves like the robot.
    pub const NONE: Gap = Gap {
        speed: SpeedGap { ratio: 1.0 },
        grasp: GraspGap {
            side_share: 0.0,
            wrist_offset_deg: 0.0,
        },
        reach: ReachGap { beyond_m: 0.0 },
        style: StyleGap {
            hesitation_s: 0.0,
            overshoot_m: 0.0,
            tremor_mm: 0.0,
            narrow_release: 0.0,
        },
        observation: ObservationGap {
            keypoint_noise_mm: 0.0,
        },
    };

    /// g = 1: the large mismatch that the studies sweep towards.
    pub const FULL: Gap = Gap {
        speed: SpeedGap { ratio: 4.0 },
        grasp: GraspGap {
            side_share: 0.8,
            wrist_offset_deg: 90.0,
        },
        reach: ReachGap { beyond_m: 0.15 },
        style: StyleGap {
            hesitation_s: 0.6,
            overshoot_m: 0.03,
            tremor_mm: 3.0,
            narrow_release: 1.0,
        },
        observation: ObservationGap {
            keypoint_noise_mm: 10.0,
        },
    };

    fn knobs(&self) -> [KnobValue; 9] {
        let k = |name, value, min, max, unit| KnobValue {
            name,
            value,
            min,
            max,
            unit,
        };
        [
            k("speed.ratio", self.speed.ratio, 1.0, 6.0, "ratio"),
            k("grasp.side_share", self.grasp.side_share, 0.0, 1.0, "share"),
            k(
                "grasp.wrist_offset_deg",
                self.grasp.wrist_offset_deg,
                0.0,
                180.0,
                "deg",
            ),
            k("reach.beyond_m", self.reach.beyond_m, 0.0, 0.4, "m"),
            k("style.hesitation_s", self.style.hesitation_s, 0.0, 3.0, "s"),
            k("style.overshoot_m", self.style.overshoot_m, 0.0, 0.1, "m"),
            k("style.tremor_mm", self.style.tremor_mm, 0.0, 10.0, "mm"),
            k(
                "style.narrow_release",
                self.style.narrow_release,
                0.0,
                1.0,
                "share",
            ),
            k(
                "observation.keypoint_noise_mm",
                self.observation.keypoint_noise_mm,
                0.0,
                30.0,
                "mm",
            ),
        ]
    }

    /// Every knob finite and inside its range; the error names the first knob that is not.
    pub fn validate(&self) -> Result<(), GapError> {
        for k in self.knobs() {
            if !k.value.is_finite() {
                return Err(GapError::NotFinite {
                    knob: k.name,
                    value: k.value,
                    min: k.min,
                    max: k.max,
                    unit: k.unit,
                });
            }
            if k.value < k.min || k.value > k.max {
                return Err(GapError::OutOfRange {
                    knob: k.name,
                    value: k.value,
                    min: k.min,
                    max: k.max,
                    unit: k.unit,
                });
            }
        }
        Ok(())
    }

    /// All knobs together at level `g` ∈ [0, 1]: linear from [`Gap::NONE`] to [`Gap::FULL`].
    pub fn level(g: f32) -> Result<Gap, GapError> {
        check_level(g)?;
        let (a, b) = (Gap::NONE, Gap::FULL);
        let l = |x: f32, y: f32| x + g * (y - x);
        let gap = Gap {
            speed: SpeedGap {
                ratio: l(a.speed.ratio, b.speed.ratio),
            },
            grasp: GraspGap {
                side_share: l(a.grasp.side_share, b.grasp.side_share),
                wrist_offset_deg: l(a.grasp.wrist_offset_deg, b.grasp.wrist_offset_deg),
            },
            reach: ReachGap {
                beyond_m: l(a.reach.beyond_m, b.reach.beyond_m),
            },
            style: StyleGap {
                hesitation_s: l(a.style.hesitation_s, b.style.hesitation_s),
                overshoot_m: l(a.style.overshoot_m, b.style.overshoot_m),
                tremor_mm: l(a.style.tremor_mm, b.style.tremor_mm),
                narrow_release: l(a.style.narrow_release, b.style.narrow_release),
            },
            observation: ObservationGap {
                keypoint_noise_mm: l(
                    a.observation.keypoint_noise_mm,
                    b.observation.keypoint_noise_mm,
                ),
            },
        };
        gap.validate()?;
        Ok(gap)
    }

    /// Only `knob` at level `g`, every other knob at g = 0 (ablations).
    pub fn knob_level(knob: Knob, g: f32) -> Result<Gap, GapError> {
        let full = Gap::level(g)?;
        let mut gap = Gap::NONE;
        match knob {
            Knob::Speed => gap.speed = full.speed,
            Knob::Grasp => gap.grasp = full.grasp,
            Knob::Reach => gap.reach = full.reach,
            Knob::Style => gap.style = full.style,
            Knob::Observation => gap.observation = full.observation,
        }
        Ok(gap)
    }

    /// One gap from TOML text (the five `[speed]`, `[grasp]`, … tables); `origin` names the
    /// source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Gap, GapError> {
        let gap: Gap = toml::from_str(text).map_err(|e| GapError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        gap.validate().map_err(|e| GapError::InFile {
            path: origin.to_string(),
            source: Box::new(e),
        })?;
        Ok(gap)
    }

    /// A named preset from the embedded `embodiments/gaps.toml`.
    pub fn preset(name: &str) -> Result<Gap, GapError> {
        let all = GapPresets::embedded()?;
        all.get(name)
    }

    /// Write this gap as TOML, atomically.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), GapError> {
        let path = path.as_ref();
        let text = toml::to_string_pretty(self).map_err(|e| GapError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(crate::fsutil::write_atomic(path, text.as_bytes())?)
    }

    /// Read one gap file written by [`Gap::save`] (or by hand).
    pub fn load(path: impl AsRef<Path>) -> Result<Gap, GapError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GapError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Gap::from_toml_str(&text, &path.display().to_string())
    }
}

impl Default for Gap {
    fn default() -> Self {
        Gap::NONE
    }
}

fn check_level(g: f32) -> Result<(), GapError> {
    if !(g.is_finite() && (0.0..=1.0).contains(&g)) {
        return Err(GapError::Level(g));
    }
    Ok(())
}

/// Named presets: a TOML file whose top-level tables are preset names, each holding a [`Gap`].
#[derive(Clone, Debug, PartialEq)]
pub struct GapPresets {
    presets: BTreeMap<String, Gap>,
}

impl GapPresets {
    /// The presets shipped in `embodiments/gaps.toml`.
    pub fn embedded() -> Result<Self, GapError> {
        Self::from_toml_str(PRESETS_TOML, "embodiments/gaps.toml (embedded)")
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Self, GapError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GapError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate every preset; errors name the file, the preset and the knob.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, GapError> {
        let presets: BTreeMap<String, Gap> = toml::from_str(text).map_err(|e| GapError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        for (name, gap) in &presets {
            gap.validate().map_err(|e| GapError::InPreset {
                path: origin.to_string(),
                preset: name.clone(),
                source: Box::new(e),
            })?;
        }
        Ok(Self { presets })
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.presets.keys().map(String::as_str)
    }

    pub fn get(&self, name: &str) -> Result<Gap, GapError> {
        self.presets
            .get(name)
            .copied()
            .ok_or_else(|| GapError::UnknownPreset {
                name: name.to_string(),
                known: self.names().collect::<Vec<_>>().join(", "),
            })
    }
}
