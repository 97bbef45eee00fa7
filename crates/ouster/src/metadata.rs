//! The sensor's metadata JSON (`GET /api/v1/sensor/metadata`, or the `.json` saved beside a
//! capture): beam angles, transforms, column layout and packet profile.
//!
//! Two layouts exist. Firmware 2.0-2.3 writes a flat object (`beam_altitude_angles`,
//! `data_format`, `lidar_mode`, ... at the top level); later firmware nests the same values in
//! `beam_intrinsics`, `lidar_intrinsics`, `lidar_data_format`, `config_params` and `sensor_info`.
//! Both are read; every value the conversion needs must be present (nothing is guessed from the
//! product line), and an inconsistent file is an error that names the key.

use crate::profile::Profile;
use serde_json::Value;

/// Why a metadata JSON was refused.
#[derive(Debug, thiserror::Error)]
pub enum MetadataError {
    /// Not JSON at all.
    #[error("not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A required key is absent (the names tried are listed).
    #[error("missing `{0}`")]
    Missing(String),
    /// A key has the wrong type or an impossible value.
    #[error("`{key}`: {reason}")]
    Invalid {
        /// The key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The lidar packet profile is one this crate does not decode.
    #[error(
        "udp_profile_lidar `{0}` is not supported (LEGACY, RNG19_RFL8_SIG16_NIR16_DUAL, RNG19_RFL8_SIG16_NIR16 and RNG15_RFL8_NIR8 are)"
    )]
    UnsupportedProfile(String),
}

/// A 4x4 homogeneous transform, row-major, translation in millimetres (as the JSON has it).
pub type Mat4 = [[f64; 4]; 4];

/// What the conversion from packets to points needs to know about one sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorInfo {
    /// Product line, e.g. `OS-1-32-G`.
    pub prod_line: String,
    /// Serial number (text, as in the JSON).
    pub prod_sn: String,
    /// Firmware revision (`build_rev`), e.g. `v2.1.1`.
    pub firmware: String,
    /// The initialization id the sensor puts in every non-legacy packet header, when known.
    pub initialization_id: Option<u32>,
    /// `lidar_mode`, e.g. `1024x10`.
    pub lidar_mode: String,
    /// Frames per second (from `lidar_mode`, or `lidar_data_format.fps`).
    pub fps: f64,
    /// Columns of a whole rotation (the measurement ids run 0..columns_per_frame).
    pub columns_per_frame: usize,
    /// Columns in one lidar packet.
    pub columns_per_packet: usize,
    /// Pixels (beams) per column.
    pub pixels_per_column: usize,
    /// First and last measurement id the sensor sends (inclusive; may wrap past the end).
    pub column_window: (usize, usize),
    /// The staggering of each beam (only needed to make images; points do not use it).
    pub pixel_shift_by_row: Vec<i64>,
    /// The lidar packet profile.
    pub profile: Profile,
    /// Elevation of each beam, degrees.
    pub beam_altitude_deg: Vec<f64>,
    /// Azimuth offset of each beam, degrees.
    pub beam_azimuth_deg: Vec<f64>,
    /// Beam origin in the lidar frame (`beam_to_lidar_transform`; built from
    /// `lidar_origin_to_beam_origin_mm` on firmware that has only that), mm.
    pub beam_to_lidar: Mat4,
    /// Lidar frame -> sensor frame (`lidar_to_sensor_transform`), mm.
    pub lidar_to_sensor: Mat4,
    /// UDP port of the lidar packets, when the metadata says.
    pub udp_port_lidar: Option<u16>,
}

/// The first of `paths` (each a list of nested keys) present in `root`.
fn find<'a>(root: &'a Value, paths: &[&[&str]]) -> Option<&'a Value> {
    paths.iter().find_map(|p| {
        p.iter()
            .try_fold(root, |v, k| v.get(*k))
            .filter(|v| !v.is_null())
    })
}

fn name(paths: &[&[&str]]) -> String {
    paths
        .iter()
        .map(|p| p.join("."))
        .collect::<Vec<_>>()
        .join(" or ")
}

fn required<'a>(root: &'a Value, paths: &[&[&str]]) -> Result<&'a Value, MetadataError> {
    find(root, paths).ok_or_else(|| MetadataError::Missing(name(paths)))
}

fn invalid(paths: &[&[&str]], reason: impl Into<String>) -> MetadataError {
    MetadataError::Invalid {
        key: name(paths),
        reason: reason.into(),
    }
}

fn number(root: &Value, paths: &[&[&str]]) -> Result<f64, MetadataError> {
    required(root, paths)?
        .as_f64()
        .filter(|v| v.is_finite())
        .ok_or_else(|| invalid(paths, "not a number"))
}

fn count(root: &Value, paths: &[&[&str]]) -> Result<usize, MetadataError> {
    let v = required(root, paths)?;
    v.as_u64()
        .filter(|&n| n > 0 && n <= 65_536)
        .map(|n| n as usize)
        .ok_or_else(|| invalid(paths, format!("`{v}` is not a count in 1..=65536")))
}

fn numbers(root: &Value, paths: &[&[&str]]) -> Result<Vec<f64>, MetadataError> {
    let v = required(root, paths)?;
    let arr = v.as_array().ok_or_else(|| invalid(paths, "not an array"))?;
    arr.iter()
        .map(|x| x.as_f64().filter(|v| v.is_finite()))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| invalid(paths, "not an array of numbers"))
}

fn text_of(root: &Value, paths: &[&[&str]]) -> String {
    match find(root, paths) {
        Some(Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
        None => String::new(),
    }
}

fn mat4(root: &Value, paths: &[&[&str]]) -> Result<Mat4, MetadataError> {
    let v = numbers(root, paths)?;
    if v.len() != 16 {
        return Err(invalid(paths, format!("{} numbers, 16 expected", v.len())));
    }
    let mut m = [[0.0; 4]; 4];
    for (i, x) in v.iter().enumerate() {
        m[i / 4][i % 4] = *x;
    }
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(invalid(paths, "the last row must be 0 0 0 1"));
    }
    // The rotation must be one: R R^T = I (to the JSON's printed precision).
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| m[i][k] * m[j][k]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if (dot - want).abs() > 1e-3 {
                return Err(invalid(paths, "the upper-left 3x3 block is not a rotation"));
            }
        }
    }
    Ok(m)
}

/// `"1024x10"` -> (1024, 10).
fn parse_mode(mode: &str) -> Option<(usize, f64)> {
    let (w, f) = mode.split_once('x')?;
    let w: usize = w.parse().ok()?;
    let f: f64 = f.parse().ok()?;
    (w > 0 && f > 0.0).then_some((w, f))
}

const ALT: &[&[&str]] = &[
    &["beam_intrinsics", "beam_altitude_angles"],
    &["beam_altitude_angles"],
];
const AZI: &[&[&str]] = &[
    &["beam_intrinsics", "beam_azimuth_angles"],
    &["beam_azimuth_angles"],
];
const B2L: &[&[&str]] = &[
    &["beam_intrinsics", "beam_to_lidar_transform"],
    &["beam_to_lidar_transform"],
];
const ORIGIN: &[&[&str]] = &[
    &["beam_intrinsics", "lidar_origin_to_beam_origin_mm"],
    &["lidar_origin_to_beam_origin_mm"],
];
const L2S: &[&[&str]] = &[
    &["lidar_intrinsics", "lidar_to_sensor_transform"],
    &["lidar_to_sensor_transform"],
];
const MODE: &[&[&str]] = &[&["config_params", "lidar_mode"], &["lidar_mode"]];
const PORT: &[&[&str]] = &[&["config_params", "udp_port_lidar"], &["udp_port_lidar"]];
const INIT_ID: &[&[&str]] = &[
    &["sensor_info", "initialization_id"],
    &["initialization_id"],
];
const PROD_LINE: &[&[&str]] = &[&["sensor_info", "prod_line"], &["prod_line"]];
const PROD_SN: &[&[&str]] = &[&["sensor_info", "prod_sn"], &["prod_sn"]];
const FIRMWARE: &[&[&str]] = &[&["sensor_info", "build_rev"], &["build_rev"]];
const FMT: &[&str] = &["lidar_data_format"];
const FMT_OLD: &[&str] = &["data_format"];

fn fmt_key(key: &'static str) -> [Vec<&'static str>; 2] {
    [
        FMT.iter().copied().chain([key]).collect(),
        FMT_OLD.iter().copied().chain([key]).collect(),
    ]
}

/// Calls `f` with the two places a data-format key can be.
fn with_fmt<T>(key: &'static str, f: impl FnOnce(&[&[&str]]) -> T) -> T {
    let [a, b] = fmt_key(key);
    f(&[a.as_slice(), b.as_slice()])
}

impl SensorInfo {
    /// Reads a metadata JSON.
    pub fn from_json(text: &str) -> Result<SensorInfo, MetadataError> {
        let root: Value = serde_json::from_str(text)?;
        if !root.is_object() {
            return Err(MetadataError::Invalid {
                key: "(top level)".into(),
                reason: "not a JSON object".into(),
            });
        }
        let columns_per_frame = with_fmt("columns_per_frame", |p| count(&root, p))?;
        let columns_per_packet = with_fmt("columns_per_packet", |p| count(&root, p))?;
        let pixels_per_column = with_fmt("pixels_per_column", |p| count(&root, p))?;
        if columns_per_packet > columns_per_frame {
            return Err(with_fmt("columns_per_packet", |p| {
                invalid(p, "more columns per packet than per frame")
            }));
        }
        let column_window = match with_fmt("column_window", |p| find(&root, p).cloned()) {
            None => (0, columns_per_frame - 1),
            Some(_) => {
                let w = with_fmt("column_window", |p| numbers(&root, p))?;
                let ok = w.len() == 2
                    && w.iter()
                        .all(|&c| c >= 0.0 && c.fract() == 0.0 && c < columns_per_frame as f64);
                if !ok {
                    return Err(with_fmt("column_window", |p| {
                        invalid(
                            p,
                            format!("two measurement ids below {columns_per_frame} expected"),
                        )
                    }));
                }
                (w[0] as usize, w[1] as usize)
            }
        };
        let pixel_shift_by_row = match with_fmt("pixel_shift_by_row", |p| find(&root, p).cloned()) {
            None => vec![0; pixels_per_column],
            Some(_) => with_fmt("pixel_shift_by_row", |p| numbers(&root, p))?
                .into_iter()
                .map(|v| v as i64)
                .collect(),
        };
        if pixel_shift_by_row.len() != pixels_per_column {
            return Err(with_fmt("pixel_shift_by_row", |p| {
                invalid(p, format!("{pixels_per_column} values expected"))
            }));
        }
        let profile_paths: [Vec<&str>; 3] = [
            vec!["config_params", "udp_profile_lidar"],
            vec!["lidar_data_format", "udp_profile_lidar"],
            vec!["data_format", "udp_profile_lidar"],
        ];
        let pp: Vec<&[&str]> = profile_paths.iter().map(|v| v.as_slice()).collect();
        // Firmware before 2.2 has no profile key: its packets are LEGACY.
        let profile = match find(&root, &pp) {
            None => Profile::Legacy,
            Some(Value::String(s)) => {
                Profile::from_name(s).ok_or_else(|| MetadataError::UnsupportedProfile(s.clone()))?
            }
            Some(v) => return Err(invalid(&pp, format!("`{v}` is not a profile name"))),
        };
        let lidar_mode = match required(&root, MODE)? {
            Value::String(s) => s.clone(),
            v => return Err(invalid(MODE, format!("`{v}` is not a mode like 1024x10"))),
        };
        let (mode_columns, mode_fps) = parse_mode(&lidar_mode)
            .ok_or_else(|| invalid(MODE, format!("`{lidar_mode}` is not a mode like 1024x10")))?;
        if mode_columns != columns_per_frame {
            return Err(invalid(
                MODE,
                format!("`{lidar_mode}` disagrees with columns_per_frame {columns_per_frame}"),
            ));
        }
        let fps = match with_fmt("fps", |p| find(&root, p).and_then(Value::as_f64)) {
            Some(f) if f > 0.0 => f,
            _ => mode_fps,
        };
        let beam_altitude_deg = numbers(&root, ALT)?;
        let beam_azimuth_deg = numbers(&root, AZI)?;
        for (paths, v) in [(ALT, &beam_altitude_deg), (AZI, &beam_azimuth_deg)] {
            if v.len() != pixels_per_column {
                return Err(invalid(
                    paths,
                    format!("{} angles, {pixels_per_column} beams", v.len()),
                ));
            }
            if v.iter().any(|a| a.abs() > 90.0) {
                return Err(invalid(paths, "an angle beyond 90 degrees"));
            }
        }
        let beam_to_lidar = match find(&root, B2L) {
            Some(_) => mat4(&root, B2L)?,
            None => {
                let n = number(&root, ORIGIN).map_err(|e| match e {
                    MetadataError::Missing(_) => {
                        MetadataError::Missing(format!("{} or {}", name(B2L), name(ORIGIN)))
                    }
                    e => e,
                })?;
                let mut m = [[0.0; 4]; 4];
                for (i, row) in m.iter_mut().enumerate() {
                    row[i] = 1.0;
                }
                m[0][3] = n;
                m
            }
        };
        let lidar_to_sensor = mat4(&root, L2S)?;
        let udp_port_lidar = find(&root, PORT)
            .and_then(Value::as_u64)
            .and_then(|p| u16::try_from(p).ok())
            .filter(|&p| p != 0);
        let initialization_id = find(&root, INIT_ID)
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok());
        Ok(SensorInfo {
            prod_line: text_of(&root, PROD_LINE),
            prod_sn: text_of(&root, PROD_SN),
            firmware: text_of(&root, FIRMWARE),
            initialization_id,
            lidar_mode,
            fps,
            columns_per_frame,
            columns_per_packet,
            pixels_per_column,
            column_window,
            pixel_shift_by_row,
            profile,
            beam_altitude_deg,
            beam_azimuth_deg,
            beam_to_lidar,
            lidar_to_sensor,
            udp_port_lidar,
        })
    }

    /// The measurement ids the sensor sends, in rotation order (the column window, which may
    /// wrap past the last column).
    pub fn window_columns(&self) -> impl Iterator<Item = usize> + '_ {
        let (a, b) = self.column_window;
        let w = self.columns_per_frame;
        let n = if a <= b { b - a + 1 } else { w - a + b + 1 };
        (0..n).map(move |i| (a + i) % w)
    }

    /// How many columns a whole frame has (the column window's width).
    pub fn columns_in_window(&self) -> usize {
        let (a, b) = self.column_window;
        if a <= b {
            b - a + 1
        } else {
            self.columns_per_frame - a + b + 1
        }
    }
}

/// A small valid metadata JSON (one beam, 16 columns, LEGACY), for examples and tests.
#[doc(hidden)]
pub fn example_json() -> String {
    r#"{
        "prod_line": "OS-EXAMPLE",
        "lidar_mode": "16x10",
        "data_format": {"columns_per_frame": 16, "columns_per_packet": 16, "pixels_per_column": 1},
        "beam_altitude_angles": [0.0],
        "beam_azimuth_angles": [0.0],
        "lidar_origin_to_beam_origin_mm": 0.0,
        "lidar_to_sensor_transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]
    }"#
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(edit: impl FnOnce(&mut Value)) -> Result<SensorInfo, MetadataError> {
        let mut v: Value = serde_json::from_str(&example_json()).unwrap();
        edit(&mut v);
        SensorInfo::from_json(&v.to_string())
    }

    #[test]
    fn the_example_reads() {
        let s = SensorInfo::from_json(&example_json()).unwrap();
        assert_eq!(s.columns_per_frame, 16);
        assert_eq!(s.profile, Profile::Legacy);
        assert_eq!(s.fps, 10.0);
        assert_eq!(s.column_window, (0, 15));
        assert_eq!(s.columns_in_window(), 16);
        assert_eq!(s.beam_to_lidar[0][3], 0.0);
    }

    #[test]
    fn missing_and_wrong_keys_are_named() {
        let e = with(|v| {
            v.as_object_mut().unwrap().remove("beam_altitude_angles");
        })
        .unwrap_err();
        assert!(e.to_string().contains("beam_altitude_angles"), "{e}");
        let e = with(|v| v["beam_azimuth_angles"] = serde_json::json!([1.0, 2.0])).unwrap_err();
        assert!(e.to_string().contains("2 angles, 1 beams"), "{e}");
        let e = with(|v| v["lidar_mode"] = "2048x10".into()).unwrap_err();
        assert!(e.to_string().contains("disagrees"), "{e}");
        let e = with(|v| v["lidar_to_sensor_transform"][0] = 2.0.into()).unwrap_err();
        assert!(e.to_string().contains("rotation"), "{e}");
        let e =
            with(|v| v["data_format"]["udp_profile_lidar"] = "FUTURE_PROFILE".into()).unwrap_err();
        assert!(matches!(e, MetadataError::UnsupportedProfile(_)), "{e}");
        let e = with(|v| {
            v.as_object_mut()
                .unwrap()
                .remove("lidar_origin_to_beam_origin_mm");
        })
        .unwrap_err();
        assert!(e.to_string().contains("beam_to_lidar_transform"), "{e}");
        let e =
            with(|v| v["data_format"]["column_window"] = serde_json::json!([0, 16])).unwrap_err();
        assert!(e.to_string().contains("column_window"), "{e}");
        assert!(SensorInfo::from_json("[1, 2]").is_err());
        assert!(SensorInfo::from_json("{").is_err());
    }

    #[test]
    fn a_wrapping_column_window() {
        let s = with(|v| v["data_format"]["column_window"] = serde_json::json!([14, 1])).unwrap();
        assert_eq!(s.columns_in_window(), 4);
        assert_eq!(s.window_columns().collect::<Vec<_>>(), vec![14, 15, 0, 1]);
    }

    #[test]
    fn beam_to_lidar_transform_wins_over_the_origin_distance() {
        let s = with(|v| {
            v["beam_to_lidar_transform"] =
                serde_json::json!([1, 0, 0, 15.8, 0, 1, 0, 0, 0, 0, 1, 2.5, 0, 0, 0, 1])
        })
        .unwrap();
        assert_eq!(s.beam_to_lidar[0][3], 15.8);
        assert_eq!(s.beam_to_lidar[2][3], 2.5);
    }
}
