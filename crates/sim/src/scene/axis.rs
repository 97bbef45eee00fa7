//! The drift's centre line (straight, or straight - circular arc - straight) and the floor's
//! plane over it: stations and lateral offsets, and the terrain's height and slope.

use nalgebra::{Point2, Vector2};

use crate::config::{BendConfig, SceneConfig};

/// The drift's centre line in the world's x-y plane, parameterised by station `s` (arc length;
/// `s = x` before any bend).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    bend: Option<BendConfig>,
}

/// A station on the centre line: its point and heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Station {
    /// Point on the centre line (world x, y), m.
    pub point: Point2<f64>,
    /// Heading of the centre line, rad.
    pub heading: f64,
}

impl Station {
    /// The unit lateral direction (to the drift's left).
    pub fn left(&self) -> Vector2<f64> {
        Vector2::new(-self.heading.sin(), self.heading.cos())
    }

    /// The unit tangent.
    pub fn tangent(&self) -> Vector2<f64> {
        Vector2::new(self.heading.cos(), self.heading.sin())
    }
}

impl Axis {
    /// The centre line of a scene (straight unless it has a bend of non-zero curvature).
    pub fn new(c: &SceneConfig) -> Self {
        Self {
            bend: c.bend.filter(|b| b.curvature != 0.0 && b.length > 0.0),
        }
    }

    /// Whether the centre line is the world's x axis.
    pub fn is_straight(&self) -> bool {
        self.bend.is_none()
    }

    /// The centre line's point and heading at station `s`.
    pub fn station(&self, s: f64) -> Station {
        let Some(b) = self.bend else {
            return Station {
                point: Point2::new(s, 0.0),
                heading: 0.0,
            };
        };
        let k = b.curvature;
        let r = 1.0 / k;
        if s <= b.start {
            return Station {
                point: Point2::new(s, 0.0),
                heading: 0.0,
            };
        }
        let arc = |th: f64| Point2::new(b.start + r * th.sin(), r * (1.0 - th.cos()));
        if s <= b.start + b.length {
            let th = k * (s - b.start);
            return Station {
                point: arc(th),
                heading: th,
            };
        }
        let th = k * b.length;
        let end = arc(th);
        let d = s - b.start - b.length;
        Station {
            point: end + Vector2::new(th.cos(), th.sin()) * d,
            heading: th,
        }
    }

    /// World (x, y) of the point at station `s`, lateral offset `lateral` (positive left).
    pub fn to_world(&self, s: f64, lateral: f64) -> Point2<f64> {
        let st = self.station(s);
        st.point + st.left() * lateral
    }

    /// Station and lateral offset of a world point (its nearest point on the centre line).
    pub fn project(&self, x: f64, y: f64) -> (f64, f64) {
        let Some(b) = self.bend else {
            return (x, y);
        };
        let p = Point2::new(x, y);
        let k = b.curvature;
        let r = 1.0 / k;
        let mut cands: Vec<(bool, f64, f64)> = Vec::with_capacity(3);
        // Straight before the bend.
        cands.push((x <= b.start, x, y));
        // The arc about its centre.
        let c = Point2::new(b.start, r);
        let v = p - c;
        let dist = v.norm();
        if dist > 0.0 {
            // p - c = (lateral - r) N(theta), N = (-sin, cos).
            let n = if k > 0.0 { -v / dist } else { v / dist };
            let th = (-n.x).atan2(n.y);
            let s = b.start + th / k;
            let lat = if k > 0.0 { r - dist } else { r + dist };
            cands.push((s >= b.start && s <= b.start + b.length, s, lat));
        }
        // Straight after the bend.
        let end = self.station(b.start + b.length);
        let d = p - end.point;
        let s = b.start + b.length + d.dot(&end.tangent());
        cands.push((s >= b.start + b.length, s, d.dot(&end.left())));
        let best = |valid_only: bool| {
            cands
                .iter()
                .filter(|c| c.0 || !valid_only)
                .min_by(|a, b| a.2.abs().total_cmp(&b.2.abs()))
                .map(|c| (c.1, c.2))
        };
        best(true).or_else(|| best(false)).unwrap_or((x, y))
    }
}

/// The floor's plane over the centre line: height `grade * s + cross_fall * lateral`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Terrain {
    axis: Axis,
    grade: f64,
    cross_fall: f64,
}

impl Terrain {
    /// The terrain of a scene.
    pub fn new(c: &SceneConfig) -> Self {
        Self {
            axis: Axis::new(c),
            grade: c.grade,
            cross_fall: c.cross_fall,
        }
    }

    /// Whether the floor is level (no grade, no cross-fall).
    pub fn is_level(&self) -> bool {
        self.grade == 0.0 && self.cross_fall == 0.0
    }

    /// Floor height (before the floor's roughness) at station `s`, lateral offset `lateral`.
    pub fn height_at_station(&self, s: f64, lateral: f64) -> f64 {
        self.grade * s + self.cross_fall * lateral
    }

    /// Floor height (before roughness) under the world point (x, y), m.
    pub fn height(&self, x: f64, y: f64) -> f64 {
        if self.is_level() {
            return 0.0;
        }
        let (s, lat) = self.axis.project(x, y);
        self.height_at_station(s, lat)
    }

    /// The floor's gradient (dz/dx, dz/dy) at the world point (x, y).
    pub fn gradient(&self, x: f64, y: f64) -> Vector2<f64> {
        if self.is_level() {
            return Vector2::zeros();
        }
        let (s, _) = self.axis.project(x, y);
        let st = self.axis.station(s);
        st.tangent() * self.grade + st.left() * self.cross_fall
    }

    /// Pitch (nose up) and roll (left side up) of a body standing on the floor at (x, y) with
    /// heading `yaw`, in the attitude convention `Rz(yaw) Ry(-pitch) Rx(roll)`: its z axis is the
    /// floor's normal.
    pub fn attitude(&self, x: f64, y: f64, yaw: f64) -> (f64, f64) {
        if self.is_level() {
            return (0.0, 0.0);
        }
        let g = self.gradient(x, y);
        let a = g.dot(&Vector2::new(yaw.cos(), yaw.sin()));
        let b = g.dot(&Vector2::new(-yaw.sin(), yaw.cos()));
        (a.atan(), (b / (1.0 + a * a + b * b).sqrt()).asin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_config;

    #[test]
    fn projection_inverts_the_stations_through_a_bend() {
        for k in [0.05, -0.08] {
            let mut c = test_config().scene;
            c.bend = Some(BendConfig {
                start: 2.0,
                length: 12.0,
                curvature: k,
            });
            let axis = Axis::new(&c);
            for i in 0..200 {
                let s = -10.0 + 0.15 * i as f64;
                for lat in [-2.4, -0.7, 0.0, 1.3, 2.4] {
                    let p = axis.to_world(s, lat);
                    let (s2, lat2) = axis.project(p.x, p.y);
                    assert!(
                        (s2 - s).abs() < 1e-9 && (lat2 - lat).abs() < 1e-9,
                        "{s} {lat}: {s2} {lat2}"
                    );
                }
            }
            // The heading turns by k * length and the arc has radius 1 / k.
            let end = axis.station(14.0);
            assert!((end.heading - 12.0 * k).abs() < 1e-12);
            let mid = axis.station(8.0);
            let centre = Point2::new(2.0, 1.0 / k);
            assert!(((mid.point - centre).norm() - 1.0 / k.abs()).abs() < 1e-9);
        }
    }

    #[test]
    fn terrain_attitude_makes_the_body_z_axis_the_floor_normal() {
        let mut c = test_config().scene;
        c.grade = 0.1;
        c.cross_fall = -0.04;
        let t = Terrain::new(&c);
        let g = t.gradient(3.0, 0.5);
        let n = nalgebra::Vector3::new(-g.x, -g.y, 1.0).normalize();
        for yaw in [0.0, 0.7, -2.0] {
            let (pitch, roll) = t.attitude(3.0, 0.5, yaw);
            let r = crate::lhd::attitude(yaw, pitch, roll);
            assert!((r * nalgebra::Vector3::z() - n).norm() < 1e-12, "yaw {yaw}");
        }
        let (pitch, roll) = t.attitude(0.0, 0.0, 0.0);
        assert!((pitch - 0.1f64.atan()).abs() < 1e-12);
        assert!(roll < 0.0);
        assert_eq!(t.height(10.0, 1.0), 0.1 * 10.0 - 0.04);
    }
}
