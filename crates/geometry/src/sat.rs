//! The separating axis test for two oriented boxes, with the paper's signed result.

use nalgebra::Vector3;

use crate::{Obb, Real};

/// Edge-edge axes `A_i x B_j` whose length (the sine of the angle between the edges) is below
/// this are skipped: the edges are (nearly) parallel and the axis is undefined. Skipping an axis
/// can only fail to find a separation, never invent one; for exactly parallel edges the face
/// axes already contain every separating direction.
pub const EDGE_PARALLEL_TOLERANCE: Real = 1e-6;

/// Which of the 15 candidate axes gave the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SatAxis {
    /// Face normal `i` of the first box.
    FaceA(u8),
    /// Face normal `j` of the second box.
    FaceB(u8),
    /// Cross product of edge `i` of the first box and edge `j` of the second.
    EdgeEdge(u8, u8),
}

impl SatAxis {
    /// True for a face normal (face-vertex or face-face contact).
    pub fn is_face(self) -> bool {
        !matches!(self, SatAxis::EdgeEdge(..))
    }
}

/// The signed SAT result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatResult {
    /// The largest `|c . L| - r_a(L) - r_b(L)` over the (unit) candidate axes `L`.
    /// Positive: the boxes are separated, and this is the largest separation found, a lower
    /// bound of their distance. Zero or negative: they overlap (or touch), and `-value` is the
    /// smallest overlap over the axes, the penetration depth when no axis was skipped.
    pub value: Real,
    /// The unit axis that gave `value`, in the boxes' reference frame, pointing from the first
    /// box's centre side towards the second's.
    pub axis: Vector3<Real>,
    /// Which candidate it was.
    pub kind: SatAxis,
    /// How many edge-edge axes were skipped as (nearly) parallel.
    pub skipped: u8,
}

impl SatResult {
    /// True when the boxes overlap or touch (`value <= 0`), and for a NaN value (boxes with
    /// NaN coordinates): unknown is never reported as separated.
    pub fn intersects(&self) -> bool {
        self.value.is_nan() || self.value <= 0.0
    }
}

/// SAT between two oriented boxes in the same frame, with [`EDGE_PARALLEL_TOLERANCE`].
///
/// # Example
/// ```
/// use lhd_geometry::{sat_obb_obb, Obb};
/// use nalgebra::Point3;
/// let a = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
/// let b = Obb::from_min_max(Point3::new(1.5, 0.0, 0.0), Point3::new(2.0, 1.0, 1.0));
/// assert!((sat_obb_obb(&a, &b).value - 0.5).abs() < 1e-12);
/// let c = Obb::from_min_max(Point3::new(0.8, 0.2, 0.2), Point3::new(2.0, 0.8, 0.8));
/// assert!((sat_obb_obb(&a, &c).value + 0.2).abs() < 1e-12);
/// ```
#[inline]
pub fn sat_obb_obb(a: &Obb, b: &Obb) -> SatResult {
    sat_obb_obb_with_tolerance(a, b, EDGE_PARALLEL_TOLERANCE)
}

/// SAT between two oriented boxes; edge-edge axes shorter than `parallel_tolerance` (before
/// normalisation) are skipped.
pub fn sat_obb_obb_with_tolerance(a: &Obb, b: &Obb, parallel_tolerance: Real) -> SatResult {
    SatFrame::new(a, &b.axes, parallel_tolerance).eval(a, b)
}

/// The part of the SAT that depends only on the two boxes' orientations: the rotation between
/// them and the edge-edge axes' lengths. One frame serves every second box with the same axes
/// (all parts of one truck), so each further box costs only the projections.
#[derive(Debug, Clone, Copy)]
pub struct SatFrame {
    r: [[Real; 3]; 3],
    abs: [[Real; 3]; 3],
    /// 1 / |A_i x B_j|, or 0 for a skipped (nearly parallel) pair.
    inv_norm: [[Real; 3]; 3],
    skipped: u8,
}

// Index loops over i and j read like the formulas (i1, i2, j1, j2 are cyclic successors).
#[allow(clippy::needless_range_loop)]
impl SatFrame {
    /// The frame for box `a` against boxes with axes `b_axes`.
    #[inline]
    pub fn new(a: &Obb, b_axes: &nalgebra::Matrix3<Real>, parallel_tolerance: Real) -> SatFrame {
        let am = &a.axes;
        let mut r = [[0.0; 3]; 3];
        let mut abs = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let v = am[(0, i)] * b_axes[(0, j)]
                    + am[(1, i)] * b_axes[(1, j)]
                    + am[(2, i)] * b_axes[(2, j)];
                r[i][j] = v;
                abs[i][j] = v.abs();
            }
        }
        let mut inv_norm = [[0.0; 3]; 3];
        let mut skipped = 0;
        for i in 0..3 {
            let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
            for j in 0..3 {
                let norm = (r[i2][j] * r[i2][j] + r[i1][j] * r[i1][j]).sqrt();
                if norm < parallel_tolerance {
                    skipped += 1;
                } else {
                    inv_norm[i][j] = 1.0 / norm;
                }
            }
        }
        SatFrame {
            r,
            abs,
            inv_norm,
            skipped,
        }
    }

    /// The SAT of `a` (the box the frame was made for) against `b` (with the frame's axes).
    #[inline]
    pub fn eval(&self, a: &Obb, b: &Obb) -> SatResult {
        let (r, abs) = (&self.r, &self.abs);
        let ea = [a.half_extents.x, a.half_extents.y, a.half_extents.z];
        let eb = [b.half_extents.x, b.half_extents.y, b.half_extents.z];
        let am = &a.axes;
        let d = b.centre - a.centre;
        let mut t = [0.0; 3];
        for (i, ti) in t.iter_mut().enumerate() {
            *ti = am[(0, i)] * d.x + am[(1, i)] * d.y + am[(2, i)] * d.z;
        }
        let mut s = [0.0; 15];
        for i in 0..3 {
            let rb = eb[0] * abs[i][0] + eb[1] * abs[i][1] + eb[2] * abs[i][2];
            s[i] = t[i].abs() - (ea[i] + rb);
        }
        let mut tb = [0.0; 3];
        for j in 0..3 {
            tb[j] = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
            let ra = ea[0] * abs[0][j] + ea[1] * abs[1][j] + ea[2] * abs[2][j];
            s[3 + j] = tb[j].abs() - (ra + eb[j]);
        }
        for i in 0..3 {
            let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
            for j in 0..3 {
                let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
                // L = A_i x B_j; in A's frame L[i] = 0, L[i1] = -r[i2][j], L[i2] = r[i1][j].
                let dist = t[i2] * r[i1][j] - t[i1] * r[i2][j];
                let ra = ea[i1] * abs[i2][j] + ea[i2] * abs[i1][j];
                let rb = eb[j1] * abs[i][j2] + eb[j2] * abs[i][j1];
                let inv = self.inv_norm[i][j];
                s[6 + 3 * i + j] = if inv == 0.0 {
                    Real::NEG_INFINITY
                } else {
                    (dist.abs() - ra - rb) * inv
                };
            }
        }
        let mut best = 0;
        for k in 1..15 {
            if s[k] > s[best] {
                best = k;
            }
        }
        let sign = |v: Real| if v < 0.0 { -1.0 } else { 1.0 };
        let (axis, kind) = if best < 3 {
            (am.column(best) * sign(t[best]), SatAxis::FaceA(best as u8))
        } else if best < 6 {
            let j = best - 3;
            (b.axes.column(j) * sign(tb[j]), SatAxis::FaceB(j as u8))
        } else {
            let (i, j) = ((best - 6) / 3, (best - 6) % 3);
            let l = am.column(i).cross(&b.axes.column(j)).normalize();
            (l * sign(l.dot(&d)), SatAxis::EdgeEdge(i as u8, j as u8))
        };
        SatResult {
            value: s[best],
            axis,
            kind,
            skipped: self.skipped,
        }
    }
}

#[cfg(test)]
mod tests;
