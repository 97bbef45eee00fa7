//! Configuration files: TOML under `config/`, strict keys, and `--set key=value` overrides.
//!
//! Programs deserialize into structs marked `#[serde(deny_unknown_fields)]`, so a misspelled key,
//! in the file or in an override, is an error that names it.

use anyhow::{Context, Result, bail};

use crate::exit::UsageContext;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// `true`, for `#[serde(default = "lhd_app::config::yes")]` on keys that default to true.
pub fn yes() -> bool {
    true
}

/// Where a default configuration file is looked for, in order: `$LHD_CONFIG_DIR`, `./config`,
/// and the `config/` folder of the source tree this crate was built in.
pub fn search_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(d) = std::env::var("LHD_CONFIG_DIR")
        && !d.is_empty()
    {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("config"));
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config"));
    dirs
}

/// The first existing `name` in [`search_dirs`]. Not found is a usage error (exit status 2).
pub fn default_path(name: &str) -> Result<PathBuf> {
    find_default(name).usage()
}

fn find_default(name: &str) -> Result<PathBuf> {
    let dirs = search_dirs();
    for d in &dirs {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "configuration file `{name}` not found in {}; pass --config FILE or set LHD_CONFIG_DIR",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// Reads `path`, applies the overrides and deserializes. Every error is a usage error (exit
/// status 2).
pub fn load<T: DeserializeOwned>(path: &Path, overrides: &[String]) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read configuration file {}", path.display()))
        .usage()?;
    load_str(&text, &path.display().to_string(), overrides)
}

/// Parses TOML text (named `source` in errors), applies the overrides and deserializes. Every
/// error is a usage error (exit status 2).
pub fn load_str<T: DeserializeOwned>(text: &str, source: &str, overrides: &[String]) -> Result<T> {
    parse_str(text, source, overrides).usage()
}

fn parse_str<T: DeserializeOwned>(text: &str, source: &str, overrides: &[String]) -> Result<T> {
    let mut table: toml::Table =
        toml::from_str(text).with_context(|| format!("{source}: not valid TOML"))?;
    for o in overrides {
        apply_override(&mut table, o).with_context(|| format!("--set {o}"))?;
    }
    T::deserialize(toml::Value::Table(table))
        .map_err(|e| anyhow::anyhow!("{source}: {}", e.to_string().trim_end()))
        .with_context(|| {
            if overrides.is_empty() {
                "invalid configuration".to_string()
            } else {
                format!(
                    "invalid configuration (after overrides {})",
                    overrides.join(" ")
                )
            }
        })
}

/// Applies one `a.b.c=value` override to a table. The value is parsed as a TOML value; when that
/// fails it is taken as a string. Missing intermediate tables are created; the struct's
/// `deny_unknown_fields` then rejects a key that does not exist.
pub fn apply_override(table: &mut toml::Table, spec: &str) -> Result<()> {
    let Some((key, raw)) = spec.split_once('=') else {
        bail!("expected SECTION.KEY=VALUE, a key of the configuration file");
    };
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        bail!("empty key in `{key}`");
    }
    let value = parse_value(raw.trim());
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let (last, parents) = parts.split_last().expect("non-empty");
    let mut cur = table;
    let mut walked = String::new();
    for p in parents {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(p);
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            other => bail!("`{walked}` is a {}, not a table", other.type_str()),
        };
    }
    if let Some(old) = cur.get(*last) {
        if old.is_table() && !value.is_table() {
            bail!("`{key}` is a table; set one of its keys instead");
        }
        // Keep floats floats: `--set x=1` on a float key means 1.0.
        if old.is_float()
            && let toml::Value::Integer(i) = value
        {
            cur.insert(last.to_string(), toml::Value::Float(i as f64));
            return Ok(());
        }
    }
    cur.insert(last.to_string(), value);
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    // Parse as the right-hand side of a TOML assignment.
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Detector {
        threshold: f64,
        name: String,
        enabled: bool,
        #[serde(default)]
        extra: Option<i64>,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        detector: Detector,
        channels: Vec<String>,
    }

    const TEXT: &str = r#"
channels = ["A", "B"]
[detector]
threshold = 0.15
name = "tunnel"
enabled = true
"#;

    fn load_with(overrides: &[&str]) -> Result<Cfg> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        load_str(TEXT, "test.toml", &o)
    }

    #[test]
    fn loads_without_overrides() {
        let c = load_with(&[]).unwrap();
        assert_eq!(c.detector.threshold, 0.15);
        assert_eq!(c.channels, vec!["A", "B"]);
    }

    #[test]
    fn overrides_numbers_strings_booleans_arrays_and_optional_keys() {
        let c = load_with(&[
            "detector.threshold=0.12",
            "detector.name=truck",
            "detector.enabled=false",
            "channels=[\"X\"]",
            "detector.extra=7",
        ])
        .unwrap();
        assert_eq!(c.detector.threshold, 0.12);
        assert_eq!(c.detector.name, "truck");
        assert!(!c.detector.enabled);
        assert_eq!(c.channels, vec!["X"]);
        assert_eq!(c.detector.extra, Some(7));
    }

    #[test]
    fn integer_override_of_a_float_key_stays_a_float() {
        let c = load_with(&["detector.threshold=1"]).unwrap();
        assert_eq!(c.detector.threshold, 1.0);
    }

    #[test]
    fn misspelled_keys_are_errors_that_name_them() {
        let e = load_with(&["detector.treshold=0.1"]).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("treshold"), "{msg}");
        let e = load_str::<Cfg>(
            "channels=[]\n[detector]\nthreshold=0.1\nname='a'\nenabled=true\nbogus=1\n",
            "f.toml",
            &[],
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("bogus"));
    }

    #[test]
    fn malformed_overrides_are_rejected() {
        assert!(load_with(&["detector.threshold"]).is_err());
        assert!(load_with(&["=3"]).is_err());
        assert!(load_with(&["detector..x=3"]).is_err());
        assert!(load_with(&["detector=3"]).is_err());
        assert!(load_with(&["detector.threshold.x=3"]).is_err());
        assert!(load_with(&["detector.threshold=\"high\""]).is_err());
    }

    #[test]
    fn wrong_types_and_bad_toml_are_errors() {
        assert!(load_str::<Cfg>("channels = [", "f.toml", &[]).is_err());
        let e = load_str::<Cfg>(&TEXT.replace("0.15", "\"x\""), "f.toml", &[]).unwrap_err();
        assert!(format!("{e:#}").contains("f.toml"));
    }

    #[test]
    fn files_are_found_and_missing_ones_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, TEXT).unwrap();
        let c: Cfg = load(&p, &[]).unwrap();
        assert_eq!(c.detector.name, "tunnel");
        let e = load::<Cfg>(&dir.path().join("nope.toml"), &[]).unwrap_err();
        assert!(format!("{e:#}").contains("nope.toml"));
        assert!(default_path("surely-not-a-config-file.toml").is_err());
    }
}
