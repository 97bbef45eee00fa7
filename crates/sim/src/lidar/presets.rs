//! Beam-angle presets of real sensors, compiled in from `config/lidar-presets/`.

use serde::Deserialize;

/// A preset's beams.
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct Preset {
    /// Its name (`ouster-os1-32`).
    pub name: String,
    /// The product line.
    pub product: String,
    /// The sensor mode it was recorded in (`1024x10`).
    pub lidar_mode: String,
    /// Columns per revolution.
    pub columns: usize,
    /// Rotation rate, Hz.
    pub rate_hz: f64,
    /// Beam elevations, deg.
    pub elevations_deg: Vec<f64>,
    /// Beam azimuth offsets, deg (subtracted from the column's azimuth).
    pub azimuth_offsets_deg: Vec<f64>,
}

const FILES: [&str; 3] = [
    include_str!("../../../../config/lidar-presets/ouster-os0-32.toml"),
    include_str!("../../../../config/lidar-presets/ouster-os1-32.toml"),
    include_str!("../../../../config/lidar-presets/ouster-os2-32.toml"),
];

/// Every preset.
pub fn presets() -> Vec<Preset> {
    FILES
        .iter()
        .filter_map(|t| toml::from_str(t).ok())
        .collect()
}

/// The preset named `name`.
pub fn preset(name: &str) -> Option<Preset> {
    presets().into_iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_ouster_presets_parse_with_32_beams() {
        let all = presets();
        assert_eq!(all.len(), FILES.len());
        for p in &all {
            assert_eq!(p.elevations_deg.len(), 32, "{}", p.name);
            assert_eq!(p.azimuth_offsets_deg.len(), 32, "{}", p.name);
            assert_eq!(p.columns, 1024);
        }
        let os1 = preset("ouster-os1-32").unwrap();
        assert_eq!(os1.elevations_deg[0], 12.75);
        assert_eq!(os1.azimuth_offsets_deg[8], 4.27);
        assert_eq!(preset("ouster-os2-32").unwrap().rate_hz, 20.0);
        assert!(preset("nope").is_none());
    }
}
