//! Range -> xyz, as the firmware user manual's "Lidar Range to XYZ" specifies it.
//!
//! For the pixel of beam `i` in the column with measurement id `m` (of `W` per frame) and a
//! range `r` (mm):
//!
//! ```text
//! θ_encoder = 2π (1 - m / W)
//! θ_azimuth = -2π beam_azimuth_angles[i] / 360
//! φ         =  2π beam_altitude_angles[i] / 360
//! n         = sqrt(beam_to_lidar[0][3]² + beam_to_lidar[2][3]²)   (the beam origin's offset)
//! x = (r - n) cos(θ_encoder + θ_azimuth) cos(φ) + beam_to_lidar[0][3] cos(θ_encoder)
//! y = (r - n) sin(θ_encoder + θ_azimuth) cos(φ) + beam_to_lidar[0][3] sin(θ_encoder)
//! z = (r - n) sin(φ) + beam_to_lidar[2][3]
//! ```
//!
//! That point is in the lidar frame; `lidar_to_sensor_transform` (rotation, translation in mm)
//! takes it to the sensor frame (x forward, away from the connector; y left; z up, origin on
//! the base's centre). Firmware that gives only `lidar_origin_to_beam_origin_mm` has
//! `beam_to_lidar[0][3]` = that value and `beam_to_lidar[2][3]` = 0, which reduces the formula to
//! the older manuals' `(r - n) ... + n cos(θ_encoder)`.
//!
//! The formula is linear in `r`: each pixel has a unit direction `d` and an offset `o` (both in
//! the sensor frame), and its point is `o + r d`. [`XyzLut`] holds them, in metres.

use crate::metadata::SensorInfo;

/// The direction and offset of every pixel of a frame, sensor frame, metres per mm of range
/// and metres. Indexed by `measurement_id * pixels_per_column + row`.
#[derive(Debug, Clone)]
pub struct XyzLut {
    columns: usize,
    rows: usize,
    direction: Vec<[f64; 3]>,
    offset: Vec<[f64; 3]>,
}

impl XyzLut {
    /// The table of one sensor.
    pub fn new(info: &SensorInfo) -> XyzLut {
        let w = info.columns_per_frame;
        let h = info.pixels_per_column;
        let b = &info.beam_to_lidar;
        let n = (b[0][3] * b[0][3] + b[2][3] * b[2][3]).sqrt();
        let t = &info.lidar_to_sensor;
        let rotate = |v: [f64; 3]| -> [f64; 3] {
            [0, 1, 2].map(|r| t[r][0] * v[0] + t[r][1] * v[1] + t[r][2] * v[2])
        };
        let mut direction = Vec::with_capacity(w * h);
        let mut offset = Vec::with_capacity(w * h);
        for m in 0..w {
            let enc = 2.0 * std::f64::consts::PI * (1.0 - m as f64 / w as f64);
            for i in 0..h {
                let az = -info.beam_azimuth_deg[i].to_radians();
                let phi = info.beam_altitude_deg[i].to_radians();
                let d = [
                    (enc + az).cos() * phi.cos(),
                    (enc + az).sin() * phi.cos(),
                    phi.sin(),
                ];
                let o = [
                    b[0][3] * enc.cos() - n * d[0],
                    b[0][3] * enc.sin() - n * d[1],
                    b[2][3] - n * d[2],
                ];
                let ds = rotate(d);
                let os = rotate(o);
                // mm -> m.
                direction.push(ds.map(|v| v * 1e-3));
                offset.push([0, 1, 2].map(|k| (os[k] + t[k][3]) * 1e-3));
            }
        }
        XyzLut {
            columns: w,
            rows: h,
            direction,
            offset,
        }
    }

    /// The point (sensor frame, metres) of the pixel of beam `row` in column `measurement_id`
    /// at `range_mm`. `None` when the column or row is outside the table.
    pub fn point(&self, measurement_id: usize, row: usize, range_mm: u32) -> Option<[f64; 3]> {
        if measurement_id >= self.columns || row >= self.rows {
            return None;
        }
        let k = measurement_id * self.rows + row;
        let (d, o) = (self.direction[k], self.offset[k]);
        let r = f64::from(range_mm);
        Some([o[0] + r * d[0], o[1] + r * d[1], o[2] + r * d[2]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(alt: f64, azi: f64, origin_mm: f64, l2s_z_mm: f64) -> SensorInfo {
        let json = format!(
            r#"{{"lidar_mode": "4x10",
                "data_format": {{"columns_per_frame": 4, "columns_per_packet": 4, "pixels_per_column": 1}},
                "beam_altitude_angles": [{alt}], "beam_azimuth_angles": [{azi}],
                "lidar_origin_to_beam_origin_mm": {origin_mm},
                "lidar_to_sensor_transform": [-1,0,0,0, 0,-1,0,0, 0,0,1,{l2s_z_mm}, 0,0,0,1]}}"#
        );
        SensorInfo::from_json(&json).unwrap()
    }

    fn close(a: [f64; 3], b: [f64; 3]) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn simple_geometries() {
        // Beam level, no offsets: column 0 looks along the lidar's +x, i.e. the sensor's -x;
        // column 1 of 4 (θ_encoder = 3π/2) along the lidar's -y, the sensor's +y.
        let lut = XyzLut::new(&info(0.0, 0.0, 0.0, 0.0));
        close(lut.point(0, 0, 1000).unwrap(), [-1.0, 0.0, 0.0]);
        close(lut.point(1, 0, 1000).unwrap(), [0.0, 1.0, 0.0]);
        // 30 degrees up, the lidar origin 36.18 mm above the sensor's.
        let lut = XyzLut::new(&info(30.0, 0.0, 0.0, 36.18));
        let c = 30f64.to_radians().cos();
        close(
            lut.point(0, 0, 2000).unwrap(),
            [-2.0 * c, 0.0, 1.0 + 0.03618],
        );
        // A 15.806 mm beam offset: at range r the point is (r - n) along the beam from the beam
        // origin, n along x from the lidar origin (level beam: x = r exactly).
        let lut = XyzLut::new(&info(0.0, 0.0, 15.806, 0.0));
        close(lut.point(0, 0, 5000).unwrap(), [-5.0, 0.0, 0.0]);
        // Out of the table.
        assert!(lut.point(4, 0, 1).is_none());
        assert!(lut.point(0, 1, 1).is_none());
    }
}
