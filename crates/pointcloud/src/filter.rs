//! The range filter of the paper's Algorithm 1: keep points strictly closer than `d_max` to the
//! sensor origin, drop (and count) points with a NaN or infinite coordinate.

use crate::Point;

/// Why a range filter could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// `d_max` is NaN or not positive.
    #[error("maximum range must be > 0 m (or +inf), got {0}")]
    BadRange(f64),
    /// The coordinate arrays of a structure-of-arrays cloud differ in length.
    #[error("coordinate arrays differ in length: x {x}, y {y}, z {z}")]
    LengthMismatch {
        /// Length of `x`.
        x: usize,
        /// Length of `y`.
        y: usize,
        /// Length of `z`.
        z: usize,
    },
}

/// The points that passed, and how many did not (and why).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RangeFiltered {
    /// The kept points, in input order.
    pub points: Vec<Point>,
    /// Points dropped because a coordinate was NaN or infinite.
    pub non_finite: usize,
    /// Finite points dropped because they were at `d_max` or farther.
    pub out_of_range: usize,
}

/// One point: kept when its squared range (`dist2` to the origin: `x - 0 = x`, so the same
/// value) is below `d2max`. A NaN or infinite coordinate makes that NaN or infinite, never
/// below `d2max` (finite or `+inf`), so the finiteness test is needed only for the points
/// that are not kept.
#[inline(always)]
fn keep(p: &Point, d2max: f64, out: &mut RangeFiltered) {
    let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
    if x * x + y * y + z * z < d2max {
        out.points.push(*p);
    } else if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
        out.non_finite += 1;
    } else {
        out.out_of_range += 1;
    }
}

fn check_range(d_max: f64) -> Result<f64, FilterError> {
    if d_max.is_nan() || d_max <= 0.0 {
        return Err(FilterError::BadRange(d_max));
    }
    Ok(d_max * d_max)
}

/// Keeps the finite points with `|p| < d_max` (strictly), in input order.
///
/// # Example
/// ```
/// use lhd_pointcloud::range_filter;
/// let f = range_filter(&[[1.0, 0.0, 0.0], [7.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0]], 7.0).unwrap();
/// assert_eq!(f.points, vec![[1.0, 0.0, 0.0]]);
/// assert_eq!((f.out_of_range, f.non_finite), (1, 1));
/// ```
pub fn range_filter(points: &[Point], d_max: f64) -> Result<RangeFiltered, FilterError> {
    let d2max = check_range(d_max)?;
    let mut out = RangeFiltered {
        points: Vec::with_capacity(points.len()),
        ..Default::default()
    };
    for p in points {
        keep(p, d2max, &mut out);
    }
    Ok(out)
}

/// [`range_filter`] on a structure-of-arrays cloud (the wire layout of `point_cloud_t`).
pub fn range_filter_xyz(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    d_max: f64,
) -> Result<RangeFiltered, FilterError> {
    if x.len() != y.len() || x.len() != z.len() {
        return Err(FilterError::LengthMismatch {
            x: x.len(),
            y: y.len(),
            z: z.len(),
        });
    }
    let d2max = check_range(d_max)?;
    let mut out = RangeFiltered {
        points: Vec::with_capacity(x.len()),
        ..Default::default()
    };
    for ((&a, &b), &c) in x.iter().zip(y).zip(z) {
        keep(&[a, b, c], d2max, &mut out);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_is_excluded_and_non_finite_counted() {
        let pts = [
            [3.0, 4.0, 0.0], // exactly 5
            [2.9, 4.0, 0.0], // inside
            [f32::INFINITY, 0.0, 0.0],
            [0.0, f32::NAN, 0.0],
            [0.0, 0.0, -4.99],
        ];
        let f = range_filter(&pts, 5.0).unwrap();
        assert_eq!(f.points, vec![[2.9, 4.0, 0.0], [0.0, 0.0, -4.99]]);
        assert_eq!(f.out_of_range, 1);
        assert_eq!(f.non_finite, 2);
    }

    #[test]
    fn soa_matches_aos_and_rejects_bad_input() {
        let x = [1.0, 8.0, f32::NAN];
        let y = [0.0, 0.0, 0.0];
        let z = [0.5, 0.0, 0.0];
        let a = range_filter_xyz(&x, &y, &z, 7.0).unwrap();
        let b = range_filter(
            &[[1.0, 0.0, 0.5], [8.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0]],
            7.0,
        )
        .unwrap();
        assert_eq!(a, b);
        assert!(range_filter_xyz(&x, &y[..2], &z, 7.0).is_err());
        assert!(range_filter(&[], f64::NAN).is_err());
        assert!(range_filter(&[], 0.0).is_err());
        assert_eq!(
            range_filter(&[[1e30, 0.0, 0.0]], f64::INFINITY)
                .unwrap()
                .points
                .len(),
            1
        );
        // With no range limit, non-finite points are still dropped and counted (their squared
        // range is NaN or infinite, never below +inf) and every finite one is kept (an f32's
        // square cannot overflow an f64).
        let f = range_filter(
            &[
                [f32::INFINITY, 0.0, 0.0],
                [f32::NAN, 1.0, 1.0],
                [1.0, f32::NEG_INFINITY, 0.0],
                [3e38, 3e38, 0.0],
                [2.0, 0.0, 0.0],
            ],
            f64::INFINITY,
        )
        .unwrap();
        assert_eq!(f.points, vec![[3e38, 3e38, 0.0], [2.0, 0.0, 0.0]]);
        assert_eq!((f.non_finite, f.out_of_range), (3, 0));
    }
}
