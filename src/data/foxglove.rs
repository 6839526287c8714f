//! Foxglove well-known schemas in protobuf, so a dataset opens in Foxglove's 3D panel:
//! `foxglove.FrameTransforms` (every link and object, each step) and `foxglove.SceneUpdate`
//! (the scene primitives, locked to their frames). Rerun's MCAP importer reads the transforms
//! too.
//!
//! The schema descriptors are built from Foxglove's published `.proto` definitions (field names
//! and numbers are the interface; Foxglove matches types by the schema *name*).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::episode::{FramePose, Primitive, Shape};
use super::proto::{
    Dec, Enc, EnumDesc, FileDesc, Kind::*, MessageDesc, ProtoError, file_descriptor_set,
};

const TIMESTAMP: FileDesc = FileDesc {
    name: "google/protobuf/timestamp.proto",
    package: "google.protobuf",
    deps: &[],
    message: MessageDesc {
        name: "Timestamp",
        fields: &[("seconds", 1, Int64, false), ("nanos", 2, Int32, false)],
        enums: &[],
    },
};

const DURATION: FileDesc = FileDesc {
    name: "google/protobuf/duration.proto",
    package: "google.protobuf",
    deps: &[],
    message: MessageDesc {
        name: "Duration",
        fields: &[("seconds", 1, Int64, false), ("nanos", 2, Int32, false)],
        enums: &[],
    },
};

const fn xyz(name: &'static str, file: &'static str) -> FileDesc {
    FileDesc {
        name: file,
        package: "foxglove",
        deps: &[],
        message: MessageDesc {
            name,
            fields: &[
                ("x", 1, Double, false),
                ("y", 2, Double, false),
                ("z", 3, Double, false),
            ],
            enums: &[],
        },
    }
}

const VECTOR3: FileDesc = xyz("Vector3", "foxglove/Vector3.proto");
const POINT3: FileDesc = xyz("Point3", "foxglove/Point3.proto");

const QUATERNION: FileDesc = FileDesc {
    name: "foxglove/Quaternion.proto",
    package: "foxglove",
    deps: &[],
    message: MessageDesc {
        name: "Quaternion",
        fields: &[
            ("x", 1, Double, false),
            ("y", 2, Double, false),
            ("z", 3, Double, false),
            ("w", 4, Double, false),
        ],
        enums: &[],
    },
};

const COLOR: FileDesc = FileDesc {
    name: "foxglove/Color.proto",
    package: "foxglove",
    deps: &[],
    message: MessageDesc {
        name: "Color",
        fields: &[
            ("r", 1, Double, false),
            ("g", 2, Double, false),
            ("b", 3, Double, false),
            ("a", 4, Double, false),
        ],
        enums: &[],
    },
};

const KEY_VALUE_PAIR: FileDesc = FileDesc {
    name: "foxglove/KeyValuePair.proto",
    package: "foxglove",
    deps: &[],
    message: MessageDesc {
        name: "KeyValuePair",
        fields: &[("key", 1, Str, false), ("value", 2, Str, false)],
        enums: &[],
    },
};

const POSE: FileDesc = FileDesc {
    name: "foxglove/Pose.proto",
    package: "foxglove",
    deps: &["foxglove/Quaternion.proto", "foxglove/Vector3.proto"],
    message: MessageDesc {
        name: "Pose",
        fields: &[
            ("position", 1, Message(".foxglove.Vector3"), false),
            ("orientation", 2, Message(".foxglove.Quaternion"), false),
        ],
        enums: &[],
    },
};

const FRAME_TRANSFORM: FileDesc = FileDesc {
    name: "foxglove/FrameTransform.proto",
    package: "foxglove",
    deps: &[
        "foxglove/Quaternion.proto",
        "foxglove/Vector3.proto",
        "google/protobuf/timestamp.proto",
    ],
    message: MessageDesc {
        name: "FrameTransform",
        fields: &[
            ("timestamp", 1, Message(".google.protobuf.Timestamp"), false),
            ("parent_frame_id", 2, Str, false),
            ("child_frame_id", 3, Str, false),
            ("translation", 4, Message(".foxglove.Vector3"), false),
            ("rotation", 5, Message(".foxglove.Quaternion"), false),
        ],
        enums: &[],
    },
};

const FRAME_TRANSFORMS: FileDesc = FileDesc {
    name: "foxglove/FrameTransforms.proto",
    package: "foxglove",
    deps: &["foxglove/FrameTransform.proto"],
    message: MessageDesc {
        name: "FrameTransforms",
        fields: &[("transforms", 1, Message(".foxglove.FrameTransform"), true)],
        enums: &[],
    },
};

const POSE_COLOR_DEPS: &[&str] = &["foxglove/Color.proto", "foxglove/Pose.proto"];
const SIZED_DEPS: &[&str] = &[
    "foxglove/Color.proto",
    "foxglove/Pose.proto",
    "foxglove/Vector3.proto",
];
const POINTS_DEPS: &[&str] = &[
    "foxglove/Color.proto",
    "foxglove/Point3.proto",
    "foxglove/Pose.proto",
];

const fn sized(name: &'static str, file: &'static str) -> FileDesc {
    FileDesc {
        name: file,
        package: "foxglove",
        deps: SIZED_DEPS,
        message: MessageDesc {
            name,
            fields: &[
                ("pose", 1, Message(".foxglove.Pose"), false),
                ("size", 2, Message(".foxglove.Vector3"), false),
                ("color", 3, Message(".foxglove.Color"), false),
            ],
            enums: &[],
        },
    }
}

const CUBE: FileDesc = sized("CubePrimitive", "foxglove/CubePrimitive.proto");
const SPHERE: FileDesc = sized("SpherePrimitive", "foxglove/SpherePrimitive.proto");

const CYLINDER: FileDesc = FileDesc {
    name: "foxglove/CylinderPrimitive.proto",
    package: "foxglove",
    deps: SIZED_DEPS,
    message: MessageDesc {
        name: "CylinderPrimitive",
        fields: &[
            ("pose", 1, Message(".foxglove.Pose"), false),
            ("size", 2, Message(".foxglove.Vector3"), false),
            ("bottom_scale", 3, Double, false),
            ("top_scale", 4, Double, false),
            ("color", 5, Message(".foxglove.Color"), false),
        ],
        enums: &[],
    },
};

const ARROW: FileDesc = FileDesc {
    name: "foxglove/ArrowPrimitive.proto",
    package: "foxglove",
    deps: POSE_COLOR_DEPS,
    message: MessageDesc {
        name: "ArrowPrimitive",
        fields: &[
            ("pose", 1, Message(".foxglove.Pose"), false),
            ("shaft_length", 2, Double, false),
            ("shaft_diameter", 3, Double, false),
            ("head_length", 4, Double, false),
            ("head_diameter", 5, Double, false),
            ("color", 6, Message(".foxglove.Color"), false),
        ],
        enums: &[],
    },
};

const LINE: FileDesc = FileDesc {
    name: "foxglove/LinePrimitive.proto",
    package: "foxglove",
    deps: POINTS_DEPS,
    message: MessageDesc {
        name: "LinePrimitive",
        fields: &[
            ("type", 1, Enum(".foxglove.LinePrimitive.Type"), false),
            ("pose", 2, Message(".foxglove.Pose"), false),
            ("thickness", 3, Double, false),
            ("scale_invariant", 4, Bool, false),
            ("points", 5, Message(".foxglove.Point3"), true),
            ("color", 6, Message(".foxglove.Color"), false),
            ("colors", 7, Message(".foxglove.Color"), true),
            ("indices", 8, Fixed32, true),
        ],
        enums: &[EnumDesc {
            name: "Type",
            values: &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
        }],
    },
};

const TRIANGLES: FileDesc = FileDesc {
    name: "foxglove/TriangleListPrimitive.proto",
    package: "foxglove",
    deps: POINTS_DEPS,
    message: MessageDesc {
        name: "TriangleListPrimitive",
        fields: &[
            ("pose", 1, Message(".foxglove.Pose"), false),
            ("points", 2, Message(".foxglove.Point3"), true),
            ("color", 3, Message(".foxglove.Color"), false),
            ("colors", 4, Message(".foxglove.Color"), true),
            ("indices", 5, Fixed32, true),
        ],
        enums: &[],
    },
};

const TEXT: FileDesc = FileDesc {
    name: "foxglove/TextPrimitive.proto",
    package: "foxglove",
    deps: POSE_COLOR_DEPS,
    message: MessageDesc {
        name: "TextPrimitive",
        fields: &[
            ("pose", 1, Message(".foxglove.Pose"), false),
            ("billboard", 2, Bool, false),
            ("font_size", 3, Double, false),
            ("scale_invariant", 4, Bool, false),
            ("color", 5, Message(".foxglove.Color"), false),
            ("text", 6, Str, false),
        ],
        enums: &[],
    },
};

const MODEL: FileDesc = FileDesc {
    name: "foxglove/ModelPrimitive.proto",
    package: "foxglove",
    deps: SIZED_DEPS,
    message: MessageDesc {
        name: "ModelPrimitive",
        fields: &[
            ("pose", 1, Message(".foxglove.Pose"), false),
            ("scale", 2, Message(".foxglove.Vector3"), false),
            ("color", 3, Message(".foxglove.Color"), false),
            ("override_color", 4, Bool, false),
            ("url", 5, Str, false),
            ("media_type", 6, Str, false),
            ("data", 7, Bytes, false),
        ],
        enums: &[],
    },
};

const SCENE_ENTITY: FileDesc = FileDesc {
    name: "foxglove/SceneEntity.proto",
    package: "foxglove",
    deps: &[
        "foxglove/ArrowPrimitive.proto",
        "foxglove/CubePrimitive.proto",
        "foxglove/CylinderPrimitive.proto",
        "foxglove/KeyValuePair.proto",
        "foxglove/LinePrimitive.proto",
        "foxglove/ModelPrimitive.proto",
        "foxglove/SpherePrimitive.proto",
        "foxglove/TextPrimitive.proto",
        "foxglove/TriangleListPrimitive.proto",
        "google/protobuf/duration.proto",
        "google/protobuf/timestamp.proto",
    ],
    message: MessageDesc {
        name: "SceneEntity",
        fields: &[
            ("timestamp", 1, Message(".google.protobuf.Timestamp"), false),
            ("frame_id", 2, Str, false),
            ("id", 3, Str, false),
            ("lifetime", 4, Message(".google.protobuf.Duration"), false),
            ("frame_locked", 5, Bool, false),
            ("metadata", 6, Message(".foxglove.KeyValuePair"), true),
            ("arrows", 7, Message(".foxglove.ArrowPrimitive"), true),
            ("cubes", 8, Message(".foxglove.CubePrimitive"), true),
            ("spheres", 9, Message(".foxglove.SpherePrimitive"), true),
            (
                "cylinders",
                10,
                Message(".foxglove.CylinderPrimitive"),
                true,
            ),
            ("lines", 11, Message(".foxglove.LinePrimitive"), true),
            (
                "triangles",
                12,
                Message(".foxglove.TriangleListPrimitive"),
                true,
            ),
            ("texts", 13, Message(".foxglove.TextPrimitive"), true),
            ("models", 14, Message(".foxglove.ModelPrimitive"), true),
        ],
        enums: &[],
    },
};

const SCENE_ENTITY_DELETION: FileDesc = FileDesc {
    name: "foxglove/SceneEntityDeletion.proto",
    package: "foxglove",
    deps: &["google/protobuf/timestamp.proto"],
    message: MessageDesc {
        name: "SceneEntityDeletion",
        fields: &[
            ("timestamp", 1, Message(".google.protobuf.Timestamp"), false),
            ("type", 2, Enum(".foxglove.SceneEntityDeletion.Type"), false),
            ("id", 3, Str, false),
        ],
        enums: &[EnumDesc {
            name: "Type",
            values: &[("MATCHING_ID", 0), ("ALL", 1)],
        }],
    },
};

const SCENE_UPDATE: FileDesc = FileDesc {
    name: "foxglove/SceneUpdate.proto",
    package: "foxglove",
    deps: &[
        "foxglove/SceneEntity.proto",
        "foxglove/SceneEntityDeletion.proto",
    ],
    message: MessageDesc {
        name: "SceneUpdate",
        fields: &[
            (
                "deletions",
                1,
                Message(".foxglove.SceneEntityDeletion"),
                true,
            ),
            ("entities", 2, Message(".foxglove.SceneEntity"), true),
        ],
        enums: &[],
    },
};

pub const FRAME_TRANSFORMS_SCHEMA: &str = "foxglove.FrameTransforms";
pub const SCENE_UPDATE_SCHEMA: &str = "foxglove.SceneUpdate";

/// `FileDescriptorSet` for `foxglove.FrameTransforms`, imports first.
pub fn frame_transforms_descriptor() -> Vec<u8> {
    file_descriptor_set(&[
        &TIMESTAMP,
        &VECTOR3,
        &QUATERNION,
        &FRAME_TRANSFORM,
        &FRAME_TRANSFORMS,
    ])
}

/// `FileDescriptorSet` for `foxglove.SceneUpdate`, imports first.
pub fn scene_update_descriptor() -> Vec<u8> {
    file_descriptor_set(&[
        &TIMESTAMP,
        &DURATION,
        &VECTOR3,
        &POINT3,
        &QUATERNION,
        &COLOR,
        &KEY_VALUE_PAIR,
        &POSE,
        &ARROW,
        &CUBE,
        &SPHERE,
        &CYLINDER,
        &LINE,
        &TRIANGLES,
        &TEXT,
        &MODEL,
        &SCENE_ENTITY,
        &SCENE_ENTITY_DELETION,
        &SCENE_UPDATE,
    ])
}

fn timestamp(e: &mut Enc, field: u32, t_ns: u64) {
    e.message(field, |t| {
        t.int64(1, (t_ns / 1_000_000_000) as i64);
        t.int64(2, (t_ns % 1_000_000_000) as i64);
    });
}

fn vector3(e: &mut Enc, field: u32, v: [f64; 3]) {
    e.message(field, |m| {
        m.double(1, v[0]);
        m.double(2, v[1]);
        m.double(3, v[2]);
    });
}

fn quaternion(e: &mut Enc, field: u32, q: [f32; 4]) {
    e.message(field, |m| {
        for (i, x) in q.iter().enumerate() {
            m.double(i as u32 + 1, f64::from(*x));
        }
    });
}

fn widen(v: [f32; 3]) -> [f64; 3] {
    v.map(f64::from)
}

/// `foxglove.FrameTransforms` for one step, all stamped `t_ns` (log time).
pub fn encode_frame_transforms(frames: &[FramePose], t_ns: u64) -> Vec<u8> {
    let mut e = Enc::new();
    for f in frames {
        e.message(1, |m| {
            timestamp(m, 1, t_ns);
            m.string(2, &f.parent);
            m.string(3, &f.name);
            vector3(m, 4, widen(f.translation));
            quaternion(m, 5, f.rotation);
        });
    }
    e.into_bytes()
}

fn decode_f64s<const N: usize>(bytes: &[u8], name: &'static str) -> Result<[f64; N], ProtoError> {
    let mut out = [0.0; N];
    let mut d = Dec::new(bytes);
    while let Some((field, v)) = d.next_field()? {
        if (1..=N as u32).contains(&field) {
            out[field as usize - 1] = v.as_f64(field, name)?;
        }
    }
    Ok(out)
}

/// Inverse of [`encode_frame_transforms`]. The doubles were widened from `f32`, so narrowing
/// them back is exact.
pub fn decode_frame_transforms(bytes: &[u8]) -> Result<Vec<FramePose>, ProtoError> {
    let mut frames = Vec::new();
    let mut d = Dec::new(bytes);
    while let Some((field, v)) = d.next_field()? {
        if field != 1 {
            continue;
        }
        let mut f = FramePose {
            name: String::new(),
            parent: String::new(),
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        let mut m = Dec::new(v.as_bytes(1, "transforms")?);
        while let Some((field, v)) = m.next_field()? {
            match field {
                2 => f.parent = v.as_str(2, "parent_frame_id")?.to_string(),
                3 => f.name = v.as_str(3, "child_frame_id")?.to_string(),
                4 => {
                    let t = decode_f64s::<3>(v.as_bytes(4, "translation")?, "translation")?;
                    f.translation = t.map(|x| x as f32);
                }
                5 => {
                    let q = decode_f64s::<4>(v.as_bytes(5, "rotation")?, "rotation")?;
                    f.rotation = q.map(|x| x as f32);
                }
                _ => {}
            }
        }
        frames.push(f);
    }
    Ok(frames)
}

/// The pose of `p` composed with a local offset along its z axis.
fn offset_pose(p: &Primitive, dz: f32) -> ([f64; 3], [f32; 4]) {
    let [x, y, z, w] = p.rotation;
    let q = UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z));
    let off = q * Vector3::new(0.0, 0.0, dz);
    let t = Vector3::from(p.translation) + off;
    (widen(t.into()), p.rotation)
}

fn pose(e: &mut Enc, field: u32, position: [f64; 3], rotation: [f32; 4]) {
    e.message(field, |m| {
        vector3(m, 1, position);
        quaternion(m, 2, rotation);
    });
}

fn color(e: &mut Enc, field: u32, c: [f32; 4]) {
    e.message(field, |m| {
        for (i, x) in c.iter().enumerate() {
            m.double(i as u32 + 1, f64::from(*x));
        }
    });
}

/// `foxglove.SceneUpdate` that clears the previous episode's entities and adds one entity per
/// primitive, locked to its frame so it follows the transforms. Foxglove has no capsule, so a
/// capsule becomes a cylinder and two spheres.
pub fn encode_scene_update(scene: &[Primitive], t_ns: u64) -> Vec<u8> {
    let mut e = Enc::new();
    e.message(1, |d| {
        timestamp(d, 1, t_ns);
        d.int64(2, 1); // Type.ALL
        d.string(3, "");
    });
    for p in scene {
        e.message(2, |m| {
            timestamp(m, 1, t_ns);
            m.string(2, &p.frame);
            m.string(3, &p.name);
            m.bool(5, true);
            let here = widen(p.translation);
            let sphere = |m: &mut Enc, position: [f64; 3], r: f32| {
                m.message(9, |s| {
                    pose(s, 1, position, p.rotation);
                    let d = 2.0 * f64::from(r);
                    vector3(s, 2, [d, d, d]);
                    color(s, 3, p.color);
                });
            };
            let cylinder = |m: &mut Enc, r: f32, hh: f32| {
                m.message(10, |c| {
                    pose(c, 1, here, p.rotation);
                    let d = 2.0 * f64::from(r);
                    vector3(c, 2, [d, d, 2.0 * f64::from(hh)]);
                    c.double(3, 1.0);
                    c.double(4, 1.0);
                    color(c, 5, p.color);
                });
            };
            match p.shape {
                Shape::Box { half_extents } => m.message(8, |c| {
                    pose(c, 1, here, p.rotation);
                    vector3(c, 2, widen(half_extents).map(|h| 2.0 * h));
                    color(c, 3, p.color);
                }),
                Shape::Sphere { radius } => sphere(m, here, radius),
                Shape::Cylinder {
                    radius,
                    half_height,
                } => cylinder(m, radius, half_height),
                Shape::Capsule {
                    radius,
                    half_height,
                } => {
                    for dz in [-half_height, half_height] {
                        sphere(m, offset_pose(p, dz).0, radius);
                    }
                    cylinder(m, radius, half_height);
                }
            }
        });
    }
    e.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    /// `(file name, deps, defined type names, referenced type names)` of each file in a set,
    /// decoded with our own decoder.
    type FileInfo = (String, Vec<String>, Vec<String>, Vec<String>);

    fn files(set: &[u8]) -> Vec<FileInfo> {
        let mut out = Vec::new();
        let mut d = Dec::new(set);
        while let Some((1, v)) = d.next_field().unwrap() {
            let mut f = Dec::new(v.as_bytes(1, "file").unwrap());
            let (mut name, mut package, mut deps, mut defs, mut refs) =
                (String::new(), String::new(), vec![], vec![], vec![]);
            let mut messages = vec![];
            while let Some((n, v)) = f.next_field().unwrap() {
                match n {
                    1 => name = v.as_str(1, "name").unwrap().to_string(),
                    2 => package = v.as_str(2, "package").unwrap().to_string(),
                    3 => deps.push(v.as_str(3, "dependency").unwrap().to_string()),
                    4 => messages.push(v.as_bytes(4, "message_type").unwrap()),
                    _ => {}
                }
            }
            for m in messages {
                let mut md = Dec::new(m);
                let mut mname = String::new();
                let mut enums = vec![];
                while let Some((n, v)) = md.next_field().unwrap() {
                    match n {
                        1 => mname = v.as_str(1, "name").unwrap().to_string(),
                        2 => {
                            let mut fd = Dec::new(v.as_bytes(2, "field").unwrap());
                            while let Some((n, v)) = fd.next_field().unwrap() {
                                if n == 6 {
                                    refs.push(v.as_str(6, "type_name").unwrap().to_string());
                                }
                            }
                        }
                        4 => {
                            let mut ed = Dec::new(v.as_bytes(4, "enum_type").unwrap());
                            while let Some((n, v)) = ed.next_field().unwrap() {
                                if n == 1 {
                                    enums.push(v.as_str(1, "name").unwrap().to_string());
                                }
                            }
                        }
                        _ => {}
                    }
                }
                let full = format!(".{package}.{mname}");
                defs.extend(enums.iter().map(|e| format!("{full}.{e}")));
                defs.push(full);
            }
            out.push((name, deps, defs, refs));
        }
        out
    }

    fn check_closed_and_ordered(set: &[u8], root: &str) {
        let files = files(set);
        let mut seen_files = BTreeSet::new();
        let mut defined = BTreeSet::new();
        for (name, deps, defs, _) in &files {
            for d in deps {
                assert!(
                    seen_files.contains(d),
                    "{name} imports {d} before it is defined"
                );
            }
            seen_files.insert(name.clone());
            defined.extend(defs.iter().cloned());
        }
        for (name, _, _, refs) in &files {
            for r in refs {
                assert!(defined.contains(r), "{name} refers to undefined {r}");
            }
        }
        assert!(defined.contains(&format!(".{root}")), "{root} not defined");
    }

    #[test]
    fn descriptor_sets_are_closed_and_in_dependency_order() {
        check_closed_and_ordered(&frame_transforms_descriptor(), FRAME_TRANSFORMS_SCHEMA);
        check_closed_and_ordered(&scene_update_descriptor(), SCENE_UPDATE_SCHEMA);
    }

    #[test]
    fn frame_transforms_round_trip() {
        let frames = vec![
            FramePose {
                name: "a".into(),
                parent: "world".into(),
                translation: [-0.0, 1.5, f32::MIN_POSITIVE],
                rotation: [0.0, 0.0, 0.38268343, 0.9238795],
            },
            FramePose {
                name: String::new(),
                parent: "a".into(),
                translation: [0.0; 3],
                rotation: [0.0; 4],
            },
        ];
        let back =
            decode_frame_transforms(&encode_frame_transforms(&frames, 1_500_000_000)).unwrap();
        assert_eq!(format!("{frames:?}"), format!("{back:?}"));
    }

    /// Counts `(cubes, spheres, cylinders)` per entity of an encoded `SceneUpdate`.
    fn shapes(update: &[u8]) -> Vec<(String, [usize; 3])> {
        let mut out = vec![];
        let mut d = Dec::new(update);
        while let Some((n, v)) = d.next_field().unwrap() {
            if n != 2 {
                continue;
            }
            let mut e = Dec::new(v.as_bytes(2, "entities").unwrap());
            let mut id = String::new();
            let mut c = [0; 3];
            while let Some((n, v)) = e.next_field().unwrap() {
                match n {
                    3 => id = v.as_str(3, "id").unwrap().to_string(),
                    8..=10 => c[n as usize - 8] += 1,
                    _ => {}
                }
            }
            out.push((id, c));
        }
        out
    }

    #[test]
    fn a_capsule_is_drawn_as_a_cylinder_and_two_spheres() {
        let p = |name: &str, shape| Primitive {
            name: name.into(),
            frame: "world".into(),
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
            shape,
            color: [1.0; 4],
        };
        let scene = [
            p(
                "b",
                Shape::Box {
                    half_extents: [1.0; 3],
                },
            ),
            p("s", Shape::Sphere { radius: 1.0 }),
            p(
                "c",
                Shape::Cylinder {
                    radius: 1.0,
                    half_height: 1.0,
                },
            ),
            p(
                "k",
                Shape::Capsule {
                    radius: 1.0,
                    half_height: 1.0,
                },
            ),
        ];
        assert_eq!(
            shapes(&encode_scene_update(&scene, 0)),
            vec![
                ("b".to_string(), [1, 0, 0]),
                ("s".to_string(), [0, 1, 0]),
                ("c".to_string(), [0, 0, 1]),
                ("k".to_string(), [0, 2, 1]),
            ]
        );
    }
}
