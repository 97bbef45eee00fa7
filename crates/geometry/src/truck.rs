//! The truck as named boxes in its own frame T (origin on the ground at the centre of the bed's
//! rear edge, x towards the cab, y left, z up), and the bucket-against-truck box queries.
//!
//! The open-top bed is five boxes (floor, left and right side walls, front wall, tail lip) with
//! the wall thickness from configuration, plus the cab and the chassis. The naive model, one
//! solid box around the bed, is kept as an option: it raises a false alarm whenever the bucket
//! is over the bed.

use nalgebra::Isometry3;
use serde::Deserialize;

use crate::{
    AabbConfig, EDGE_PARALLEL_TOLERANCE, GeometryError, Obb, SatFrame, SatResult, sat_obb_obb,
};

/// Which truck model to test against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TruckModelKind {
    /// The open-top bed as separate boxes, plus cab and chassis.
    Parts,
    /// One solid box (`naive`).
    Naive,
}

/// The open-top bed, parametrised (metres, in T).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BedConfig {
    /// Floor length from the rear edge (x = 0) to the front wall's inner face.
    pub length: f64,
    /// Outer width (y from -width/2 to +width/2).
    pub width: f64,
    /// Height of the floor's underside above the ground.
    pub floor_bottom: f64,
    /// Floor thickness.
    pub floor_thickness: f64,
    /// Thickness of the side walls, the front wall and the tail lip.
    pub wall_thickness: f64,
    /// Top of the side walls above the ground.
    pub side_wall_top: f64,
    /// Top of the front wall above the ground.
    pub front_wall_top: f64,
    /// Top of the tail lip above the ground.
    pub tail_top: f64,
}

/// The truck, as read from `config/machine.toml` `[truck]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckConfig {
    /// `"parts"` (default) or `"naive"`.
    pub model: TruckModelKind,
    /// The open-top bed.
    pub bed: BedConfig,
    /// The cab (canopy), in T.
    pub cab: AabbConfig,
    /// Chassis and wheels below the bed, in T.
    pub chassis: AabbConfig,
    /// The naive single solid box, in T.
    pub naive: AabbConfig,
}

/// One named box of the truck.
#[derive(Debug, Clone, PartialEq)]
pub struct TruckPart {
    /// "floor", "left_wall", "right_wall", "front_wall", "tail", "cab", "chassis" or "truck".
    pub name: &'static str,
    /// The box in T.
    pub local: Obb,
}

/// The truck's boxes, in T.
#[derive(Debug, Clone, PartialEq)]
pub struct TruckModel {
    parts: Vec<TruckPart>,
}

impl TruckModel {
    /// Builds the model of the configured kind.
    pub fn from_config(cfg: &TruckConfig) -> Result<TruckModel, GeometryError> {
        match cfg.model {
            TruckModelKind::Parts => Self::parts_model(cfg),
            TruckModelKind::Naive => Self::naive_model(cfg),
        }
    }

    /// The naive single solid box, whatever `cfg.model` says.
    pub fn naive_model(cfg: &TruckConfig) -> Result<TruckModel, GeometryError> {
        Ok(TruckModel {
            parts: vec![TruckPart {
                name: "truck",
                local: Obb::from_config("naive", &cfg.naive)?,
            }],
        })
    }

    /// The open-top bed as separate boxes plus cab and chassis, whatever `cfg.model` says.
    pub fn parts_model(cfg: &TruckConfig) -> Result<TruckModel, GeometryError> {
        let b = &cfg.bed;
        let vals = [
            ("length", b.length),
            ("width", b.width),
            ("floor_bottom", b.floor_bottom),
            ("floor_thickness", b.floor_thickness),
            ("wall_thickness", b.wall_thickness),
            ("side_wall_top", b.side_wall_top),
            ("front_wall_top", b.front_wall_top),
            ("tail_top", b.tail_top),
        ];
        for (name, v) in vals {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GeometryError::Config(format!(
                    "bed.{name} must be a finite distance >= 0, got {v}"
                )));
            }
        }
        let floor_top = b.floor_bottom + b.floor_thickness;
        let checks = [
            (b.floor_thickness > 0.0, "bed.floor_thickness must be > 0"),
            (b.wall_thickness > 0.0, "bed.wall_thickness must be > 0"),
            (
                2.0 * b.wall_thickness < b.width,
                "two side walls must fit in bed.width",
            ),
            (
                b.wall_thickness < b.length,
                "the tail lip must fit in bed.length",
            ),
            (
                b.side_wall_top > floor_top,
                "bed.side_wall_top must be above the floor",
            ),
            (
                b.front_wall_top > floor_top,
                "bed.front_wall_top must be above the floor",
            ),
            (
                b.tail_top > floor_top,
                "bed.tail_top must be above the floor",
            ),
        ];
        for (ok, msg) in checks {
            if !ok {
                return Err(GeometryError::Config(msg.to_string()));
            }
        }
        let hw = b.width / 2.0;
        let t = b.wall_thickness;
        let outer = b.length + t;
        let aabb = |min: [f64; 3], max: [f64; 3]| AabbConfig { min, max };
        let boxes = [
            (
                "floor",
                aabb([0.0, -hw, b.floor_bottom], [b.length, hw, floor_top]),
            ),
            (
                "left_wall",
                aabb([0.0, hw - t, b.floor_bottom], [outer, hw, b.side_wall_top]),
            ),
            (
                "right_wall",
                aabb(
                    [0.0, -hw, b.floor_bottom],
                    [outer, -hw + t, b.side_wall_top],
                ),
            ),
            (
                "front_wall",
                aabb(
                    [b.length, -hw, b.floor_bottom],
                    [outer, hw, b.front_wall_top],
                ),
            ),
            (
                "tail",
                aabb([0.0, -hw, b.floor_bottom], [t, hw, b.tail_top]),
            ),
        ];
        let mut parts = Vec::with_capacity(7);
        for (name, c) in boxes {
            parts.push(TruckPart {
                name,
                local: Obb::from_config(name, &c)?,
            });
        }
        parts.push(TruckPart {
            name: "cab",
            local: Obb::from_config("cab", &cfg.cab)?,
        });
        parts.push(TruckPart {
            name: "chassis",
            local: Obb::from_config("chassis", &cfg.chassis)?,
        });
        Ok(TruckModel { parts })
    }

    /// The parts, in T.
    pub fn parts(&self) -> &[TruckPart] {
        &self.parts
    }

    /// The parts' boxes moved into B by `t_bt` (truck frame in the LHD base frame), written
    /// into `out` (cleared first).
    pub fn boxes_in(&self, t_bt: &Isometry3<f64>, out: &mut Vec<Obb>) {
        out.clear();
        out.extend(self.parts.iter().map(|p| p.local.transformed(t_bt)));
    }
}

/// The SAT result of `bucket` against each of `parts`, and the index of the closest (or
/// deepest) one: the smallest SAT value. `None` when `parts` is empty.
///
/// # Example
/// ```
/// use lhd_geometry::{truck::sat_against_parts, Obb};
/// use nalgebra::Point3;
/// let bucket = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
/// let parts = [
///     Obb::from_min_max(Point3::new(3.0, 0.0, 0.0), Point3::new(4.0, 1.0, 1.0)),
///     Obb::from_min_max(Point3::new(1.5, 0.0, 0.0), Point3::new(2.0, 1.0, 1.0)),
/// ];
/// let (i, r) = sat_against_parts(&bucket, &parts).unwrap();
/// assert_eq!(i, 1);
/// assert!((r.value - 0.5).abs() < 1e-12);
/// ```
///
/// Parts that share the first part's axes (every part of one truck does: they are axis aligned
/// in T) share one [`SatFrame`]: the rotation between the boxes is computed once.
#[inline]
pub fn sat_against_parts(bucket: &Obb, parts: &[Obb]) -> Option<(usize, SatResult)> {
    let first = parts.first()?;
    let frame = SatFrame::new(bucket, &first.axes, EDGE_PARALLEL_TOLERANCE);
    let mut best: Option<(usize, SatResult)> = None;
    for (i, p) in parts.iter().enumerate() {
        let r = if p.axes == first.axes {
            frame.eval(bucket, p)
        } else {
            sat_obb_obb(bucket, p)
        };
        if best.is_none_or(|(_, b)| r.value < b.value) {
            best = Some((i, r));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    pub(crate) fn default_config() -> TruckConfig {
        // The shared default geometry (config/machine.toml [truck]).
        TruckConfig {
            model: TruckModelKind::Parts,
            bed: BedConfig {
                length: 5.6,
                width: 3.0,
                floor_bottom: 1.4,
                floor_thickness: 0.1,
                wall_thickness: 0.1,
                side_wall_top: 2.9,
                front_wall_top: 3.1,
                tail_top: 1.9,
            },
            cab: AabbConfig {
                min: [5.8, -1.5, 0.6],
                max: [7.6, -0.3, 2.6],
            },
            chassis: AabbConfig {
                min: [0.0, -1.5, 0.4],
                max: [7.6, 1.5, 1.4],
            },
            naive: AabbConfig {
                min: [0.0, -1.5, 0.4],
                max: [5.7, 1.5, 3.1],
            },
        }
    }

    fn corners(o: &Obb) -> ([f64; 3], [f64; 3]) {
        let lo = o.centre - o.half_extents;
        let hi = o.centre + o.half_extents;
        let r = |v: f64| (v * 1e9).round() / 1e9;
        ([r(lo.x), r(lo.y), r(lo.z)], [r(hi.x), r(hi.y), r(hi.z)])
    }

    #[test]
    fn parts_are_the_shared_default_boxes() {
        let m = TruckModel::from_config(&default_config()).unwrap();
        let names: Vec<_> = m.parts().iter().map(|p| p.name).collect();
        assert_eq!(
            names,
            [
                "floor",
                "left_wall",
                "right_wall",
                "front_wall",
                "tail",
                "cab",
                "chassis"
            ]
        );
        let expect = [
            ([0.0, -1.5, 1.4], [5.6, 1.5, 1.5]),
            ([0.0, 1.4, 1.4], [5.7, 1.5, 2.9]),
            ([0.0, -1.5, 1.4], [5.7, -1.4, 2.9]),
            ([5.6, -1.5, 1.4], [5.7, 1.5, 3.1]),
            ([0.0, -1.5, 1.4], [0.1, 1.5, 1.9]),
            ([5.8, -1.5, 0.6], [7.6, -0.3, 2.6]),
            ([0.0, -1.5, 0.4], [7.6, 1.5, 1.4]),
        ];
        for (p, e) in m.parts().iter().zip(expect) {
            assert_eq!(corners(&p.local), e, "{}", p.name);
        }
        let naive = TruckModel::naive_model(&default_config()).unwrap();
        assert_eq!(naive.parts().len(), 1);
        assert_eq!(
            corners(&naive.parts()[0].local),
            ([0.0, -1.5, 0.4], [5.7, 1.5, 3.1])
        );
    }

    #[test]
    fn shared_frame_equals_per_pair_sat() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let m = TruckModel::from_config(&default_config()).unwrap();
        let mut boxes = Vec::new();
        for _ in 0..2000 {
            let t = Isometry3::new(
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-2.0..2.0),
                ),
                Vector3::new(
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-3.2..3.2),
                ),
            );
            m.boxes_in(&t, &mut boxes);
            let bucket = Obb::new(
                &Isometry3::new(
                    Vector3::new(
                        rng.random_range(0.0..4.0),
                        rng.random_range(-2.0..2.0),
                        rng.random_range(1.0..4.0),
                    ),
                    Vector3::y() * rng.random_range(-2.0..2.0),
                ),
                Vector3::new(0.95, 1.5, 0.675),
            );
            let (i, r) = sat_against_parts(&bucket, &boxes).unwrap();
            let mut best = f64::INFINITY;
            let mut bi = 0;
            for (k, b) in boxes.iter().enumerate() {
                let v = crate::sat_obb_obb(&bucket, b).value;
                if v < best {
                    best = v;
                    bi = k;
                }
            }
            assert_eq!(i, bi);
            assert_eq!(r.value, best);
        }
    }

    #[test]
    fn bad_beds_are_rejected() {
        let mut c = default_config();
        c.bed.wall_thickness = 2.0;
        assert!(TruckModel::from_config(&c).is_err());
        let mut c = default_config();
        c.bed.side_wall_top = 1.0;
        assert!(TruckModel::from_config(&c).is_err());
        let mut c = default_config();
        c.cab.max[0] = f64::NAN;
        assert!(TruckModel::from_config(&c).is_err());
    }

    #[test]
    fn box_inside_the_open_bed_is_clear_of_parts_but_hits_the_naive_box() {
        let c = default_config();
        let parts = TruckModel::from_config(&c).unwrap();
        let naive = TruckModel::naive_model(&c).unwrap();
        let pose = Isometry3::translation(4.0, 0.5, 0.0);
        let mut pb = Vec::new();
        let mut nb = Vec::new();
        parts.boxes_in(&pose, &mut pb);
        naive.boxes_in(&pose, &mut nb);
        // A 1 m cube over the bed's middle, 0.3 m above the floor, 0.4 m from the walls.
        let centre = Point3::new(4.0 + 2.8, 0.5, 1.5 + 0.3 + 0.5);
        let cube = Obb::from_min_max(centre - Vector3::repeat(0.5), centre + Vector3::repeat(0.5));
        let (i, r) = sat_against_parts(&cube, &pb).unwrap();
        assert!(r.value > 0.29, "{} {:?}", parts.parts()[i].name, r);
        assert_eq!(parts.parts()[i].name, "floor");
        let (_, r) = sat_against_parts(&cube, &nb).unwrap();
        assert!(r.value < 0.0);
    }
}
