//! `--set key=value` overrides of any serde configuration.
//!
//! A key is a dotted path into the configuration's JSON form, exactly as it is saved beside a
//! checkpoint (`config.net.hidden` there is `--set net.hidden=512` here). A value is read as
//! JSON (`512`, `0.5`, `true`, `[2, 16, 6]`, `"x"`) and, failing that, as a bare string
//! (`--set action_frame.type=absolute`). Only keys that already exist can be set, so a typo is
//! an error that names the keys it could have meant, never a silently ignored setting.

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    #[error("--set {0:?}: expected KEY=VALUE")]
    Syntax(String),
    #[error("--set {key}: no such key{}; known here: {known}", at.as_ref().map(|p| format!(" under {p:?}")).unwrap_or_default())]
    UnknownKey {
        key: String,
        at: Option<String>,
        known: String,
    },
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("--set {key}: {source}")]
    Invalid {
        key: String,
        source: serde_json::Error,
    },
}

/// `base` with every `key=value` of `sets` applied, in order (a later one wins).
pub fn apply<T: Serialize + DeserializeOwned>(
    base: &T,
    sets: &[String],
) -> Result<T, OverrideError> {
    let mut json = serde_json::to_value(base).map_err(|source| OverrideError::Invalid {
        key: "(the base configuration)".into(),
        source,
    })?;
    for set in sets {
        let (key, raw) = set
            .split_once('=')
            .filter(|(k, _)| !k.trim().is_empty())
            .ok_or_else(|| OverrideError::Syntax(set.clone()))?;
        let key = key.trim();
        let value = serde_json::from_str(raw.trim()).unwrap_or_else(|_| Value::String(raw.into()));
        *slot(&mut json, key)? = value;
        // Checked after each one, so that the error names the key that broke it.
        serde_json::from_value::<T>(json.clone()).map_err(|source| OverrideError::Invalid {
            key: key.into(),
            source,
        })?;
    }
    serde_json::from_value(json).map_err(|source| OverrideError::Invalid {
        key: sets.join(" "),
        source,
    })
}

/// `base` with the keys of a configuration file merged in: TOML when the name ends in `.toml`,
/// else JSON. The file holds any subset of the saved form (a table is merged key by key; an
/// enum's table, such as `net = { unet = { … } }`, replaces the variant whole), and, as with
/// [`apply`], a key that does not exist is an error naming it.
pub fn apply_file<T: Serialize + DeserializeOwned>(
    base: &T,
    path: &std::path::Path,
) -> Result<T, OverrideError> {
    let file = |message: String| OverrideError::File {
        path: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| file(e.to_string()))?;
    let given: Value = if path.extension().is_some_and(|e| e == "toml") {
        toml::from_str(&text).map_err(|e| file(e.to_string()))?
    } else {
        serde_json::from_str(&text).map_err(|e| file(e.to_string()))?
    };
    let mut json = serde_json::to_value(base).map_err(|e| file(e.to_string()))?;
    merge(&mut json, given, "").map_err(|e| file(e.to_string()))?;
    serde_json::from_value(json).map_err(|e| file(e.to_string()))
}

/// Merges `given` into `at` (at dotted path `path`), table by table.
fn merge(at: &mut Value, given: Value, path: &str) -> Result<(), OverrideError> {
    let (Value::Object(base), Value::Object(given)) = (&mut *at, &given) else {
        *at = given;
        return Ok(());
    };
    if let Some(unknown) = given.keys().find(|k| !base.contains_key(*k)) {
        // An externally tagged enum (one key, the variant) takes another variant whole.
        if base.len() == 1 && given.len() == 1 {
            *at = Value::Object(given.clone());
            return Ok(());
        }
        let key = if path.is_empty() {
            unknown.clone()
        } else {
            format!("{path}.{unknown}")
        };
        return Err(OverrideError::UnknownKey {
            key,
            at: (!path.is_empty()).then(|| path.to_string()),
            known: base.keys().cloned().collect::<Vec<_>>().join(", "),
        });
    }
    for (k, v) in given.clone() {
        let sub = if path.is_empty() {
            k.clone()
        } else {
            format!("{path}.{k}")
        };
        merge(base.get_mut(&k).expect("checked above"), v, &sub)?;
    }
    Ok(())
}

/// The existing value at dotted path `key`.
fn slot<'a>(json: &'a mut Value, key: &str) -> Result<&'a mut Value, OverrideError> {
    let mut at = json;
    let mut path: Option<String> = None;
    for part in key.split('.') {
        let index = part.parse::<usize>().ok();
        let found = match &*at {
            Value::Object(m) => m.contains_key(part),
            Value::Array(a) => index.is_some_and(|i| i < a.len()),
            _ => false,
        };
        if !found {
            return Err(OverrideError::UnknownKey {
                key: key.into(),
                at: path,
                known: match &*at {
                    Value::Object(m) => m.keys().cloned().collect::<Vec<_>>().join(", "),
                    Value::Array(a) => format!("indices 0..{}", a.len()),
                    _ => "none (not a table)".into(),
                },
            });
        }
        at = match at {
            Value::Object(m) => &mut m[part],
            // `found`: an array here has the index.
            other => &mut other[index.unwrap_or_default()],
        };
        path = Some(path.map_or(part.to_string(), |p| format!("{p}.{part}")));
    }
    Ok(at)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Net {
        hidden: usize,
        kind: String,
    }
    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Cfg {
        lr: f64,
        net: Net,
        horizons: [usize; 3],
    }

    fn base() -> Cfg {
        Cfg {
            lr: 1e-3,
            net: Net {
                hidden: 256,
                kind: "mlp".into(),
            },
            horizons: [2, 16, 6],
        }
    }

    #[test]
    fn sets_nested_keys_numbers_strings_and_array_items() {
        let sets = [
            "net.hidden=512",
            "lr = 5e-4",
            "net.kind=unet",
            "horizons.2=8",
            "net.hidden=1024",
        ]
        .map(String::from);
        let c = apply(&base(), &sets).unwrap();
        assert_eq!(c.net.hidden, 1024);
        assert_eq!(c.lr, 5e-4);
        assert_eq!(c.net.kind, "unet");
        assert_eq!(c.horizons, [2, 16, 8]);
        assert_eq!(apply(&base(), &[]).unwrap(), base());
    }

    #[test]
    fn a_typo_or_a_wrong_type_is_an_error_naming_the_key() {
        let err = |s: &str| apply(&base(), &[s.to_string()]).unwrap_err().to_string();
        let e = err("net.hiden=512");
        assert!(e.contains("net.hiden") && e.contains("hidden, kind"), "{e}");
        let e = err("net.hidden=many");
        assert!(e.contains("net.hidden"), "{e}");
        assert!(err("lr").contains("KEY=VALUE"));
        assert!(err("=3").contains("KEY=VALUE"));
        assert!(err("horizons.7=1").contains("indices 0..3"));
        assert!(err("lr.x=1").contains("not a table"));
    }

    #[test]
    fn a_file_merges_table_by_table_and_names_an_unknown_key() {
        let dir = std::env::temp_dir().join(format!("xdiff-overrides-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let toml = dir.join("c.toml");
        std::fs::write(&toml, "lr = 0.01\n[net]\nhidden = 64\n").unwrap();
        let c = apply_file(&base(), &toml).unwrap();
        assert_eq!((c.lr, c.net.hidden, c.net.kind.as_str()), (0.01, 64, "mlp"));
        let json = dir.join("c.json");
        std::fs::write(&json, r#"{"net": {"hiden": 64}}"#).unwrap();
        let e = apply_file(&base(), &json).unwrap_err().to_string();
        assert!(e.contains("net.hiden") && e.contains("c.json"), "{e}");
        std::fs::write(&json, r#"{"horizons": [1, 2]}"#).unwrap();
        assert!(
            apply_file(&base(), &json).is_err(),
            "two horizons for three"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
