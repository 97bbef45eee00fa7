//! Oriented bounding boxes.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion, Vector3,
};
use serde::Deserialize;

use crate::{GeometryError, Real};

/// An axis-aligned box in some frame, as written in configuration: `min` and `max` corners.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AabbConfig {
    /// Minimum corner (x, y, z).
    pub min: [f64; 3],
    /// Maximum corner (x, y, z).
    pub max: [f64; 3],
}

/// An oriented box: centre, orthonormal right-handed axes (the columns of `axes`) and half
/// extents along them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    /// Centre.
    pub centre: Point3<Real>,
    /// Axes as columns (a rotation matrix: box frame to reference frame).
    pub axes: Matrix3<Real>,
    /// Half extents along the axes (>= 0).
    pub half_extents: Vector3<Real>,
}

impl Obb {
    /// The box centred at `pose` (box frame in the reference frame) with `half_extents`.
    ///
    /// # Example
    /// ```
    /// use lhd_geometry::Obb;
    /// use nalgebra::{Isometry3, Vector3};
    /// let b = Obb::new(&Isometry3::translation(1.0, 0.0, 0.0), Vector3::new(1.0, 2.0, 3.0));
    /// assert_eq!(b.volume(), 48.0);
    /// ```
    pub fn new(pose: &Isometry3<Real>, half_extents: Vector3<Real>) -> Obb {
        Obb {
            centre: Point3::from(pose.translation.vector),
            axes: pose.rotation.to_rotation_matrix().into_inner(),
            half_extents,
        }
    }

    /// The axis-aligned box between `min` and `max`.
    pub fn from_min_max(min: Point3<Real>, max: Point3<Real>) -> Obb {
        Obb {
            centre: nalgebra::center(&min, &max),
            axes: Matrix3::identity(),
            half_extents: (max - min) / 2.0,
        }
    }

    /// The checked box of a configuration entry.
    pub fn from_config(name: &str, c: &AabbConfig) -> Result<Obb, GeometryError> {
        let ok =
            (0..3).all(|i| c.min[i].is_finite() && c.max[i].is_finite() && c.min[i] < c.max[i]);
        if !ok {
            return Err(GeometryError::BadBox {
                name: name.to_string(),
                min: c.min,
                max: c.max,
            });
        }
        Ok(Obb::from_min_max(Point3::from(c.min), Point3::from(c.max)))
    }

    /// The tightest box along the principal axes of `points` (PCA, as in the paper): the axes
    /// are the eigenvectors of the points' covariance, the extents the min / max of the points
    /// projected on them. Deviation from the paper: the centre is the middle of those extents,
    /// not the mean of the points (the mean does not centre the box unless the points are
    /// symmetric, and then the box would not contain them).
    ///
    /// # Example
    /// ```
    /// use lhd_geometry::Obb;
    /// use nalgebra::Point3;
    /// let pts: Vec<_> = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 2.0, 0.0], [4.0, 2.0, 0.0],
    ///     [0.0, 0.0, 1.0], [4.0, 0.0, 1.0], [0.0, 2.0, 1.0], [4.0, 2.0, 1.0]]
    ///     .iter().map(|p| Point3::from(*p)).collect();
    /// let b = Obb::from_points_pca(&pts).unwrap();
    /// assert!((b.volume() - 8.0).abs() < 1e-9);
    /// ```
    pub fn from_points_pca(points: &[Point3<Real>]) -> Result<Obb, GeometryError> {
        if points.is_empty() {
            return Err(GeometryError::TooFewPoints { needed: 1, got: 0 });
        }
        if points
            .iter()
            .any(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(GeometryError::NotFinite { what: "point" });
        }
        let n = points.len() as Real;
        let mean = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
        let mut cov = Matrix3::zeros();
        for p in points {
            let d = p.coords - mean;
            cov += d * d.transpose();
        }
        cov /= n;
        let eig = SymmetricEigen::new(cov);
        // Sort the axes by decreasing variance; make them right-handed.
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let e0: Vector3<Real> = eig.eigenvectors.column(order[0]).normalize();
        let e1: Vector3<Real> = eig.eigenvectors.column(order[1]).into_owned();
        let e1 = (e1 - e0 * e0.dot(&e1)).normalize();
        let e2 = e0.cross(&e1);
        let axes = Matrix3::from_columns(&[e0, e1, e2]);
        Ok(Self::fit_on_axes(points, axes))
    }

    /// The tightest box with the given orthonormal axes around `points` (not empty).
    pub fn fit_on_axes(points: &[Point3<Real>], axes: Matrix3<Real>) -> Obb {
        let mut lo = Vector3::repeat(Real::INFINITY);
        let mut hi = Vector3::repeat(Real::NEG_INFINITY);
        let at = axes.transpose();
        for p in points {
            let q = at * p.coords;
            lo = lo.inf(&q);
            hi = hi.sup(&q);
        }
        Obb {
            centre: Point3::from(axes * ((lo + hi) / 2.0)),
            axes,
            half_extents: (hi - lo) / 2.0,
        }
    }

    /// This box moved by `iso` (box given in frame F, `iso` = F in G: result in G).
    #[inline]
    pub fn transformed(&self, iso: &Isometry3<Real>) -> Obb {
        let r = iso.rotation.to_rotation_matrix();
        Obb {
            centre: iso * self.centre,
            axes: r.matrix() * self.axes,
            half_extents: self.half_extents,
        }
    }

    /// The box's pose (box frame in the reference frame).
    pub fn pose(&self) -> Isometry3<Real> {
        let rot = Rotation3::from_matrix_unchecked(self.axes);
        Isometry3::from_parts(
            Translation3::from(self.centre.coords),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    /// Volume.
    pub fn volume(&self) -> Real {
        8.0 * self.half_extents.x * self.half_extents.y * self.half_extents.z
    }

    /// The eight corners.
    pub fn vertices(&self) -> [Point3<Real>; 8] {
        let mut out = [Point3::origin(); 8];
        for (k, v) in out.iter_mut().enumerate() {
            let s = Vector3::new(
                if k & 1 == 0 { -1.0 } else { 1.0 },
                if k & 2 == 0 { -1.0 } else { 1.0 },
                if k & 4 == 0 { -1.0 } else { 1.0 },
            );
            *v = self.centre + self.axes * s.component_mul(&self.half_extents);
        }
        out
    }

    /// True when `p` is inside or on the box (within `tol`).
    pub fn contains_point(&self, p: &Point3<Real>, tol: Real) -> bool {
        let q = self.axes.transpose() * (p - self.centre);
        (0..3).all(|i| q[i].abs() <= self.half_extents[i] + tol)
    }

    /// [`Obb::contains_point`] for many points with one tolerance: the transposed axes and the
    /// axis-aligned box around the grown box computed once.
    pub fn containment(&self, tol: Real) -> Containment {
        // The grown box's reach along each world axis, and a slack far above the rounding of
        // the exact test, so that the quick rejection never rejects a point the test accepts.
        let reach = Vector3::from_fn(|k, _| {
            (0..3)
                .map(|i| self.axes[(k, i)].abs() * (self.half_extents[i] + tol))
                .sum::<Real>()
        });
        let slack = 1e-9 * (1.0 + self.centre.coords.amax() + reach.amax());
        Containment {
            centre: self.centre,
            to_box: self.axes.transpose(),
            half_extents: self.half_extents,
            tol,
            lo: self.centre - reach.add_scalar(slack),
            hi: self.centre + reach.add_scalar(slack),
        }
    }

    /// The parry shape of this box (centred at [`Self::pose`]).
    pub fn cuboid(&self) -> parry3d_f64::shape::Cuboid {
        parry3d_f64::shape::Cuboid::new(self.half_extents)
    }
}

/// The point-in-box test of an [`Obb`] grown by a tolerance, prepared once for many points
/// ([`Obb::containment`]): a point outside the axis-aligned box around it is rejected at once,
/// any other gets the same arithmetic as [`Obb::contains_point`], so the answers are the same.
#[derive(Debug, Clone, Copy)]
pub struct Containment {
    centre: Point3<Real>,
    to_box: Matrix3<Real>,
    half_extents: Vector3<Real>,
    tol: Real,
    lo: Point3<Real>,
    hi: Point3<Real>,
}

impl Containment {
    /// [`Obb::contains_point`]`(p, tol)`.
    #[inline]
    pub fn contains(&self, p: &Point3<Real>) -> bool {
        if (0..3).any(|k| p[k] < self.lo[k] || p[k] > self.hi[k]) {
            return false;
        }
        let q = self.to_box * (p - self.centre);
        (0..3).all(|i| q[i].abs() <= self.half_extents[i] + self.tol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn containment_answers_as_contains_point_also_on_the_boundary() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut inside = 0;
        for _ in 0..300 {
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let h = Vector3::new(
                rng.random_range(0.0..2.0),
                rng.random_range(0.0..2.0),
                rng.random_range(0.0..2.0),
            );
            let c = Point3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-5.0..5.0),
            );
            let b = Obb {
                centre: c,
                axes: *rot.to_rotation_matrix().matrix(),
                half_extents: h,
            };
            let tol = [0.0, 0.1, rng.random_range(0.0..0.3)][rng.random_range(0..3)];
            let t = b.containment(tol);
            for k in 0..400 {
                // Uniform around the box, or on a face or corner of the grown box (in box
                // coordinates, a hair inside or outside).
                let local = if k % 2 == 0 {
                    Vector3::from_fn(|i, _| rng.random_range(-1.5..1.5) * (h[i] + tol + 0.1))
                } else {
                    let f = 1.0 + rng.random_range(-1e-12..1e-12);
                    Vector3::from_fn(|i, _| {
                        let e = h[i] + tol;
                        match rng.random_range(0..3) {
                            0 => e * f,
                            1 => -e * f,
                            _ => rng.random_range(-e..=e),
                        }
                    })
                };
                let p = c + b.axes * local;
                let want = b.contains_point(&p, tol);
                inside += want as usize;
                assert_eq!(t.contains(&p), want, "{p:?} in {b:?} tol {tol}");
            }
        }
        assert!(inside > 10_000, "{inside}");
    }

    #[test]
    fn pca_box_contains_its_points_and_recovers_a_rotated_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let pose = Isometry3::from_parts(Translation3::new(1.0, -2.0, 0.5), rot);
            let half = Vector3::new(3.0, 1.5, 0.5);
            let truth = Obb::new(&pose, half);
            let pts = truth.vertices();
            let b = Obb::from_points_pca(&pts).unwrap();
            assert!((b.volume() - truth.volume()).abs() < 1e-6 * truth.volume());
            for p in &pts {
                assert!(b.contains_point(p, 1e-9));
            }
            assert!((b.axes.determinant() - 1.0).abs() < 1e-9);
        }
        // Random clouds: the PCA box always contains the points.
        for _ in 0..200 {
            let pts: Vec<_> = (0..20)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-1.0..5.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(0.0..0.3),
                    )
                })
                .collect();
            let b = Obb::from_points_pca(&pts).unwrap();
            assert!(pts.iter().all(|p| b.contains_point(p, 1e-9)));
        }
    }

    #[test]
    fn pca_rejects_bad_input() {
        assert!(Obb::from_points_pca(&[]).is_err());
        assert!(Obb::from_points_pca(&[Point3::new(f64::NAN, 0.0, 0.0)]).is_err());
        // One point: a degenerate but valid box.
        let b = Obb::from_points_pca(&[Point3::new(1.0, 2.0, 3.0)]).unwrap();
        assert_eq!(b.volume(), 0.0);
    }

    #[test]
    fn transform_and_pose_round_trip() {
        let iso = Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.3, -0.2, 1.0));
        let b = Obb::new(
            &Isometry3::translation(0.5, 0.0, 0.0),
            Vector3::new(1.0, 2.0, 0.5),
        );
        let moved = b.transformed(&iso);
        let v0 = b.vertices();
        let v1 = moved.vertices();
        for (a, c) in v0.iter().zip(&v1) {
            assert!((iso * a - c).norm() < 1e-12);
        }
        let again = Obb::new(&moved.pose(), moved.half_extents);
        assert!((again.axes - moved.axes).norm() < 1e-12);
    }

    #[test]
    fn config_boxes_are_checked() {
        assert!(
            Obb::from_config(
                "x",
                &AabbConfig {
                    min: [0.0; 3],
                    max: [1.0, 1.0, 0.0]
                }
            )
            .is_err()
        );
        assert!(
            Obb::from_config(
                "x",
                &AabbConfig {
                    min: [0.0; 3],
                    max: [1.0, f64::NAN, 1.0]
                }
            )
            .is_err()
        );
        let b = Obb::from_config(
            "x",
            &AabbConfig {
                min: [0.0; 3],
                max: [1.0, 2.0, 3.0],
            },
        )
        .unwrap();
        assert_eq!(b.volume(), 6.0);
    }
}
