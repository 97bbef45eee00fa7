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
    /// True when the boxes overlap or touch (`value <= 0`).
    pub fn intersects(&self) -> bool {
        self.value <= 0.0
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
    let ea = a.half_extents;
    let eb = b.half_extents;
    // r[(i, j)] = A_i . B_j; everything below is in A's frame.
    let r = a.axes.tr_mul(&b.axes);
    let t = a.axes.tr_mul(&(b.centre - a.centre));
    let abs = r.abs();

    let mut best = Real::NEG_INFINITY;
    let mut best_axis = Vector3::x(); // in A's frame, unit, sign applied
    let mut best_kind = SatAxis::FaceA(0);
    let mut skipped = 0u8;

    for i in 0..3 {
        let rb = eb.x * abs[(i, 0)] + eb.y * abs[(i, 1)] + eb.z * abs[(i, 2)];
        let s = t[i].abs() - (ea[i] + rb);
        if s > best {
            best = s;
            let mut l = Vector3::zeros();
            l[i] = if t[i] < 0.0 { -1.0 } else { 1.0 };
            best_axis = l;
            best_kind = SatAxis::FaceA(i as u8);
        }
    }
    for j in 0..3 {
        let tj = t.x * r[(0, j)] + t.y * r[(1, j)] + t.z * r[(2, j)];
        let ra = ea.x * abs[(0, j)] + ea.y * abs[(1, j)] + ea.z * abs[(2, j)];
        let s = tj.abs() - (ra + eb[j]);
        if s > best {
            best = s;
            let c = r.column(j);
            best_axis = if tj < 0.0 {
                -c.into_owned()
            } else {
                c.into_owned()
            };
            best_kind = SatAxis::FaceB(j as u8);
        }
    }
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            // L = A_i x B_j; in A's frame L[i] = 0, L[i1] = -r[i2][j], L[i2] = r[i1][j].
            let l1 = -r[(i2, j)];
            let l2 = r[(i1, j)];
            let norm = (l1 * l1 + l2 * l2).sqrt();
            if norm < parallel_tolerance {
                skipped += 1;
                continue;
            }
            let dist = t[i1] * l1 + t[i2] * l2;
            let ra = ea[i1] * abs[(i2, j)] + ea[i2] * abs[(i1, j)];
            let rb = eb[j1] * abs[(i, j2)] + eb[j2] * abs[(i, j1)];
            let s = (dist.abs() - ra - rb) / norm;
            if s > best {
                best = s;
                let sign = if dist < 0.0 { -1.0 } else { 1.0 } / norm;
                let mut l = Vector3::zeros();
                l[i1] = l1 * sign;
                l[i2] = l2 * sign;
                best_axis = l;
                best_kind = SatAxis::EdgeEdge(i as u8, j as u8);
            }
        }
    }
    SatResult {
        value: best,
        axis: a.axes * best_axis,
        kind: best_kind,
        skipped,
    }
}

#[cfg(test)]
mod tests;
