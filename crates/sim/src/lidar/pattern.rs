//! Ray patterns: the directions a LiDAR's rays take in its frame `L`, and when each fires.

use nalgebra::Vector3;

use super::grid::{Layout, Rows};
use super::presets;
use crate::config::{LidarConfig, PatternKind, RosetteConfig};

/// A unit direction at azimuth `az` (about z, from x towards y) and elevation `el`, rad.
pub(crate) fn direction(az: f64, el: f64) -> Vector3<f64> {
    Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
}

/// The rays of a pattern.
#[derive(Clone, Debug)]
pub(crate) enum Rays {
    /// The same rays every scan, in rows and columns (row-major).
    Fixed {
        /// Directions in `L`.
        dirs: Vec<Vector3<f64>>,
        /// The grid they form.
        layout: Layout,
        /// Firing time of each column after the scan's instant, s.
        column_times: Vec<f64>,
        /// Firing time of each ray (its column's), s.
        ray_times: Vec<f64>,
    },
    /// A rosette: the directions depend on the scan's instant.
    Rosette {
        /// Its configuration.
        config: RosetteConfig,
        /// Time over which its points fire, s.
        scan_time: f64,
        /// Time slices.
        slices: usize,
    },
}

/// Elevations, azimuth offsets (deg) and columns per revolution of a multi-beam configuration,
/// from its preset and explicit keys.
pub(crate) fn multibeam_beams(c: &LidarConfig) -> Result<(Vec<f64>, Vec<f64>, usize), String> {
    let m = c.multibeam.clone().unwrap_or_default();
    let p = match &m.preset {
        Some(name) => Some(presets::preset(name).ok_or_else(|| {
            format!(
                "unknown preset `{name}` (known: {})",
                presets::presets()
                    .iter()
                    .map(|p| p.name.clone())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?),
        None => None,
    };
    let els = m
        .elevations_deg
        .or_else(|| p.as_ref().map(|p| p.elevations_deg.clone()))
        .ok_or("needs a preset or elevations_deg")?;
    let offs = m
        .azimuth_offsets_deg
        .or_else(|| p.as_ref().map(|p| p.azimuth_offsets_deg.clone()))
        .unwrap_or_else(|| vec![0.0; els.len()]);
    let cols = m
        .columns
        .or_else(|| p.as_ref().map(|p| p.columns))
        .ok_or("needs a preset or columns")?;
    Ok((els, offs, cols))
}

impl Rays {
    /// Fixed rays, each firing at its column's time.
    pub(crate) fn fixed(dirs: Vec<Vector3<f64>>, layout: Layout, column_times: Vec<f64>) -> Self {
        let n_az = layout.n_az.max(1);
        let ray_times = (0..dirs.len()).map(|k| column_times[k % n_az]).collect();
        Rays::Fixed {
            dirs,
            layout,
            column_times,
            ray_times,
        }
    }

    /// The pattern of a (validated) configuration.
    pub(crate) fn new(c: &LidarConfig) -> Result<Self, String> {
        let firing = c.scan_time_s > 0.0;
        let slices = if firing { c.motion_slices.max(1) } else { 1 };
        match c.pattern {
            PatternKind::Grid => {
                let n_az = (c.azimuth_fov_deg / c.azimuth_resolution_deg)
                    .round()
                    .max(1.0) as usize;
                let n_el = (c.elevation_fov_deg / c.elevation_resolution_deg)
                    .round()
                    .max(1.0) as usize;
                let mut dirs = Vec::with_capacity(n_az * n_el);
                for j in 0..n_el {
                    let el = (-c.elevation_fov_deg / 2.0
                        + (j as f64 + 0.5) * c.elevation_resolution_deg)
                        .to_radians();
                    for i in 0..n_az {
                        let az = (-c.azimuth_fov_deg / 2.0
                            + (i as f64 + 0.5) * c.azimuth_resolution_deg)
                            .to_radians();
                        dirs.push(direction(az, el));
                    }
                }
                let layout = Layout {
                    n_az,
                    az: (
                        (-c.azimuth_fov_deg / 2.0).to_radians(),
                        c.azimuth_resolution_deg.to_radians(),
                    ),
                    rows: Rows::Uniform {
                        n: n_el,
                        el0: (-c.elevation_fov_deg / 2.0).to_radians(),
                        el_step: c.elevation_resolution_deg.to_radians(),
                    },
                    shifts: Vec::new(),
                    slices,
                };
                let column_times: Vec<f64> = (0..n_az)
                    .map(|i| (i as f64 + 0.5) / n_az as f64 * c.scan_time_s)
                    .collect();
                Ok(Rays::fixed(dirs, layout, column_times))
            }
            PatternKind::Multibeam => {
                let (els, offs, cols) = multibeam_beams(c)?;
                // Rows by ascending elevation.
                let mut beams: Vec<(f64, f64)> = els.iter().copied().zip(offs).collect();
                beams.sort_by(|a, b| a.0.total_cmp(&b.0));
                let step = 360.0 / cols as f64;
                let n_az = ((c.azimuth_fov_deg / step).round() as usize).clamp(1, cols);
                let az0 = -(n_az as f64) * step / 2.0;
                let mut dirs = Vec::with_capacity(n_az * beams.len());
                for &(el, off) in &beams {
                    for i in 0..n_az {
                        let az = az0 + (i as f64 + 0.5) * step - off;
                        dirs.push(direction(az.to_radians(), el.to_radians()));
                    }
                }
                let has_offsets = beams.iter().any(|b| b.1 != 0.0);
                let layout = Layout {
                    n_az,
                    az: (az0.to_radians(), step.to_radians()),
                    rows: Rows::Table(beams.iter().map(|b| b.0.to_radians()).collect()),
                    shifts: if has_offsets {
                        beams.iter().map(|b| -b.1 / step).collect()
                    } else {
                        Vec::new()
                    },
                    slices,
                };
                let column_times: Vec<f64> = (0..n_az)
                    .map(|i| i as f64 / cols as f64 * c.scan_time_s)
                    .collect();
                Ok(Rays::fixed(dirs, layout, column_times))
            }
            PatternKind::Rosette => Ok(Rays::Rosette {
                config: c.rosette.ok_or("pattern = \"rosette\" needs [rosette]")?,
                scan_time: c.scan_time_s,
                slices,
            }),
        }
    }
}

/// The rosette's directions and firing offsets for a scan at absolute instant `stamp` (s): two
/// prisms at `rotor_hz` deflect the beam by half the radius each, so the pattern never repeats
/// and fills the circle over successive scans.
pub(crate) fn rosette(
    c: &RosetteConfig,
    scan_time: f64,
    period: f64,
    stamp: f64,
) -> (Vec<Vector3<f64>>, Vec<f64>) {
    let n = c.points.max(1);
    let half = (c.radius_deg / 2.0).to_radians();
    // The prisms turn continuously; their phase at a scan's rays runs over the scan's period
    // (the rays fire over `scan_time`, or are spread over one scan period of phase when the scan
    // is taken at one instant).
    let span = if scan_time > 0.0 { scan_time } else { period };
    let mut dirs = Vec::with_capacity(n);
    let mut times = Vec::with_capacity(n);
    for k in 0..n {
        let dt = (k as f64 + 0.5) / n as f64 * span;
        let tau = stamp + dt;
        let (a1, a2) = (
            std::f64::consts::TAU * c.rotor_hz[0] * tau,
            std::f64::consts::TAU * c.rotor_hz[1] * tau,
        );
        let az = half * (a1.cos() + a2.cos());
        let el = half * (a1.sin() + a2.sin());
        dirs.push(direction(az, el));
        times.push(if scan_time > 0.0 { dt } else { 0.0 });
    }
    (dirs, times)
}
