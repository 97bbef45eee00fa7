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
        bail!(
            "expected KEY=VALUE, a key of the configuration file, e.g. tunnel.thresholds.collision=0.12"
        );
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
    let mut rest = parents.iter().peekable();
    while let Some(p) = rest.next() {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(p);
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        // An array of tables is entered by index: `lidars.0.position=...`.
        let entry = match entry {
            toml::Value::Array(items) => {
                let Some(ix) = rest.next() else {
                    bail!("`{walked}` is an array; give an index, e.g. `{walked}.0.KEY`");
                };
                let len = items.len();
                let i: usize = ix.parse().map_err(|_| {
                    anyhow::anyhow!("`{walked}` is an array: `{ix}` is not an index")
                })?;
                walked.push('.');
                walked.push_str(ix);
                items.get_mut(i).ok_or_else(|| {
                    anyhow::anyhow!("`{walked}`: index {i} beyond the {len} element(s)")
                })?
            }
            other => other,
        };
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

/// Checks a documented TOML file: wherever the comment lines directly above a `key = value`
/// line (or the comment after it on the same line) say `default X`, `X` must be that value (one
/// of them, when the block documents several keys).
/// Returns the first disagreement as "line N: key = V, documented default X".
pub fn check_documented_defaults(text: &str) -> std::result::Result<(), String> {
    let mut comments = String::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(c) = t.strip_prefix('#') {
            comments.push_str(c);
            comments.push(' ');
            continue;
        }
        if t.is_empty() || t.starts_with('[') {
            comments.clear();
            continue;
        }
        let Some((key, rhs)) = t.split_once('=') else {
            comments.clear();
            continue;
        };
        let key = key.trim();
        // The value is what parses as TOML before an inline comment.
        let (value, trailing) = split_value_comment(rhs);
        let doc = format!("{comments} {trailing}");
        comments.clear();
        let Some(value) = value else { continue };
        // A block that documents several keys at once names several defaults: the value must
        // be one of them.
        let documented = documented_defaults(&doc);
        if !documented.is_empty() && !documented.iter().any(|d| same_value(d, &value)) {
            let list: Vec<String> = documented.iter().map(|d| d.to_string()).collect();
            return Err(format!(
                "line {}: {key} = {value}, documented default {}",
                n + 1,
                list.join(" or ")
            ));
        }
    }
    Ok(())
}

fn split_value_comment(rhs: &str) -> (Option<toml::Value>, &str) {
    // The longest prefix that is a TOML value, the rest after a '#' as the comment.
    for (i, _) in rhs
        .match_indices('#')
        .chain(std::iter::once((rhs.len(), "")))
    {
        if let Ok(mut t) = toml::from_str::<toml::Table>(&format!("v = {}", &rhs[..i]))
            && let Some(v) = t.remove("v")
        {
            return (Some(v), rhs.get(i + 1..).unwrap_or(""));
        }
    }
    (None, "")
}

fn documented_defaults(doc: &str) -> Vec<toml::Value> {
    let lower = doc.to_ascii_lowercase();
    let mut out = Vec::new();
    for (at, _) in lower.match_indices("default ") {
        let after = &doc[at + "default ".len()..];
        // The longest prefix that is a TOML value followed by a separator.
        let mut best = None;
        for (end, c) in after.char_indices() {
            if matches!(c, ')' | ',' | ';' | ':' | '.' | ' ') {
                let cand = after[..end].trim();
                if cand.is_empty() {
                    continue;
                }
                if let Ok(mut t) = toml::from_str::<toml::Table>(&format!("v = {cand}"))
                    && let Some(v) = t.remove("v")
                {
                    let next = after[end..].chars().next().unwrap_or(' ');
                    // A '.' right after digits may be a decimal point: the longer parse wins.
                    if !(next == '.' && after[end + 1..].starts_with(|d: char| d.is_ascii_digit()))
                    {
                        best = Some(v);
                    }
                }
            }
        }
        if let Some(v) = best {
            out.push(v);
        }
    }
    out
}

fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value::{Array, Float, Integer};
    match (a, b) {
        (Integer(x), Float(y)) | (Float(y), Integer(x)) => (*x as f64) == *y,
        (Float(x), Float(y)) => x == y,
        (Array(x), Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_value(p, q))
        }
        _ => a == b,
    }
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

    #[test]
    fn documented_defaults_are_checked() {
        let ok = "# Range (paper: 7.0; default 8.5: the bucket's front).\nmax_range = 8.5\n\
                  # Mode (default \"kinematic\").\nmode = \"kinematic\"\n\
                  x = 0.1  # step (default 0.1, i.e. 10 Hz)\n\
                  # Arms: width (default 0.3), thickness (default 0.35).\nwidth = 0.3\n\
                  # Corner (default [-2.0, 0.0, 2.6]).\np = [-2, 0.0, 2.6]\n";
        assert_eq!(check_documented_defaults(ok), Ok(()));
        let bad = "[tunnel]\n# Range filter (paper: 7.0; default 7.0).\nmax_range = 8.5\n";
        let e = check_documented_defaults(bad).unwrap_err();
        assert!(e.starts_with("line 3: max_range = 8.5"), "{e}");
        let bad_trailing = "eps = 0.2 # radius (default 0.11)\n";
        assert!(check_documented_defaults(bad_trailing).is_err());
    }

    #[test]
    fn arrays_of_tables_are_overridden_by_index() {
        let mut t: toml::Table =
            toml::from_str("[[lidars]]\nid = \"a\"\nx = 1.0\n[[lidars]]\nid = \"b\"\nx = 2.0\n")
                .unwrap();
        apply_override(&mut t, "lidars.1.x=3").unwrap();
        assert_eq!(t["lidars"][1]["x"].as_float(), Some(3.0));
        assert!(apply_override(&mut t, "lidars.2.x=3").is_err());
        assert!(apply_override(&mut t, "lidars.x=3").is_err());
    }
}
