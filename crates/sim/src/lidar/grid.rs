//! The scan's exact nearest hits, found triangle by triangle instead of ray by ray.
//!
//! Every ray of a scan starts at the optical centre and the rays form a regular azimuth x
//! elevation grid, so instead of walking a BVH once per ray (about 0.7 µs per ray against the
//! 169,000-triangle default drift, most of it in cache-missing f64 node tests), each triangle
//! within range is projected once into the grid and tested, with the same two-sided
//! Moller-Trumbore test, against the rays whose directions can meet it: those inside the bounding
//! box of its central (gnomonic) projection. Triangles whose three corners are behind the sensor
//! or outside one of the four planes that enclose a sector's rays are dropped before that. A ray-triangle pair outside that box cannot intersect, so
//! the result is the nearest hit of every ray, as a per-ray BVH cast finds it (test:
//! `grid_caster_agrees_with_parry_on_random_rays`).
//!
//! Projection. The azimuth range is split into sectors of at most 120 degrees; in a sector's
//! frame `S` (the LiDAR frame turned about z to the sector's middle) every ray of the sector has
//! `x > 0`, and the point `(u, w) = (y / x, z / x)` of a direction maps lines to lines, so a
//! triangle (clipped to `x >= DELTA`) projects to the convex hull of its projected vertices. A
//! ray at sector azimuth `phi` and elevation `el` has `u = tan(phi)`, `w = tan(el) / cos(phi)`,
//! so the box `[u0, u1] x [w0, w1]` gives a column range and, through the bounds of `cos(phi)`
//! over the columns, a row range. Index bounds are widened by `PAD` radians, far more than the
//! rounding of these few operations and the error of the polynomial arc tangent.
//!
//! Determinism: triangles are binned to bands of rows in a fixed order (target, sector,
//! triangle), each band is processed by one task in that order, and a hit replaces the current
//! one only when strictly nearer, so the result does not depend on the thread count.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::{Hit, Target};

/// Triangles are clipped to `x >= DELTA` in the sector frame before projection, m. Only a surface
/// within ~DELTA / cos(60 deg) / cos(el) of the optical centre could be missed.
const DELTA: f64 = 1e-9;

/// Widening of every angular bound, rad (the arc tangent errs by < 2e-8 rad).
const PAD: f64 = 1e-6;

/// Rows per band (one rayon task each).
const BAND_ROWS: usize = 4;

/// A contiguous set of columns projected in one frame.
#[derive(Clone, Debug)]
pub(crate) struct Sector {
    /// First and last column.
    cols: (usize, usize),
    /// `R_SL`: the LiDAR frame into the sector frame (rotation about z by minus `az_c`).
    to_sector: nalgebra::UnitQuaternion<f64>,
    /// Sector's middle azimuth in `L`, rad.
    az_c: f64,
    /// `tan(phi)` of the sector's first and last column, widened.
    u_range: (f64, f64),
    /// Widened bounds of `w = z / x` over the sector's rays: with `u_range` they make four planes
    /// through the optical centre that enclose every ray of the sector.
    w_range: (f64, f64),
}

/// The ray grid's geometry, precomputed by [`super::Lidar::new`].
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    n_az: usize,
    n_el: usize,
    /// Azimuth of column 0's lower edge and column width, rad.
    az0: f64,
    az_step: f64,
    /// Elevation of row 0's lower edge and row height, rad.
    el0: f64,
    el_step: f64,
    sectors: Vec<Sector>,
    /// Ray directions in their sector's frame, row-major like the LiDAR's.
    dirs: Vec<Vector3<f64>>,
}

/// Arc tangent, |error| < 2e-8 rad (Abramowitz & Stegun 4.4.49 on [0, 1], reflected outside).
pub(crate) fn fast_atan(x: f64) -> f64 {
    let a = x.abs();
    let (t, flip) = if a > 1.0 { (1.0 / a, true) } else { (a, false) };
    let t2 = t * t;
    let p = 1.0
        + t2 * (-0.333_331_452_8
            + t2 * (0.199_935_508_5
                + t2 * (-0.142_088_994_4
                    + t2 * (0.106_562_639_3
                        + t2 * (-0.075_289_640_0
                            + t2 * (0.042_909_613_8
                                + t2 * (-0.016_165_736_7 + t2 * 0.002_866_225_7)))))));
    let r = t * p;
    let r = if flip {
        std::f64::consts::FRAC_PI_2 - r
    } else {
        r
    };
    if x < 0.0 { -r } else { r }
}

/// Minimum of two finite numbers (one `minsd`; `f64::min`'s NaN rule costs several
/// instructions on this target).
#[inline(always)]
fn mn(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// Maximum of two finite numbers.
#[inline(always)]
fn mx(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The least integer >= x, clamped to `[lo - 1, hi + 1]` (no libm call: without SSE4.1,
/// `f64::ceil` is a software routine).
fn ceil_in(x: f64, lo: usize, hi: usize) -> isize {
    let x = mx(mn(x, hi as f64 + 1.0), lo as f64 - 1.0);
    let i = x as isize;
    let c = if (i as f64) < x { i + 1 } else { i };
    c.clamp(lo as isize, hi as isize + 1)
}

/// The greatest integer <= x, clamped to `[lo - 1, hi]`.
fn floor_in(x: f64, lo: usize, hi: usize) -> isize {
    let x = mx(mn(x, hi as f64 + 1.0), lo as f64 - 1.0);
    let i = x as isize;
    let f = if (i as f64) > x { i - 1 } else { i };
    f.clamp(lo as isize - 1, hi as isize)
}

/// A vertex as the view sees it: which planes of the sector's view it is outside (bits
/// `BEHIND`, `LEFT`, `RIGHT`, `BELOW`, `ABOVE`), and in front of the sensor its projection
/// `(u, w)` and the column coordinate of `u`.
#[derive(Clone, Copy, Debug, Default)]
struct View {
    code: u8,
    u: f64,
    w: f64,
    col: f64,
}

const BEHIND: u8 = 1;
const LEFT: u8 = 2;
const RIGHT: u8 = 4;
const BELOW: u8 = 8;
const ABOVE: u8 = 16;

/// A triangle's candidate rays: columns `i0..=i1`, rows `j0..=j1`.
#[derive(Clone, Copy, Debug)]
struct Record {
    /// Index into the projected meshes.
    mesh: u32,
    tri: u32,
    i0: u32,
    i1: u32,
    j0: u32,
    j1: u32,
}

/// One target's vertices in one sector's frame.
struct Projected<'a> {
    indices: &'a [[u32; 3]],
    /// Vertices in `S`.
    verts: Vec<Point3<f64>>,
    hit: Hit,
}

impl Grid {
    /// The grid of `n_az x n_el` rays at azimuths `az0 + (i + 0.5) az_step` and elevations
    /// `el0 + (j + 0.5) el_step` (rad), with their directions in `L` (row-major).
    pub(crate) fn new(
        n_az: usize,
        n_el: usize,
        (az0, az_step): (f64, f64),
        (el0, el_step): (f64, f64),
        dirs_l: &[Vector3<f64>],
    ) -> Self {
        let span = (n_az as f64 * az_step).to_degrees();
        let n_sec = ((span / 120.0).ceil() as usize).clamp(1, n_az);
        let per = n_az.div_ceil(n_sec);
        let mut sectors = Vec::new();
        let az = |i: usize| az0 + (i as f64 + 0.5) * az_step;
        let mut first = 0;
        while first < n_az {
            let last = (first + per - 1).min(n_az - 1);
            let az_c = 0.5 * (az(first) + az(last));
            let widen = |u: f64| u + PAD * (1.0 + u.abs());
            let (u_lo, u_hi) = ((az(first) - az_c).tan(), (az(last) - az_c).tan());
            let (u0, u1) = (-widen(-u_lo), widen(u_hi));
            // w = tan(el) / cos(phi): largest in magnitude at the widest column when el != 0.
            let stretch = (1.0 + u0.abs().max(u1.abs()).powi(2)).sqrt();
            let (el_lo, el_hi) = (el0 + 0.5 * el_step, el0 + (n_el as f64 - 0.5) * el_step);
            let w1 = el_hi.tan() * if el_hi > 0.0 { stretch } else { 1.0 };
            let w0 = el_lo.tan() * if el_lo < 0.0 { stretch } else { 1.0 };
            sectors.push(Sector {
                cols: (first, last),
                to_sector: nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -az_c),
                az_c,
                u_range: (u0, u1),
                w_range: (-widen(-w0), widen(w1)),
            });
            first = last + 1;
        }
        let mut dirs = dirs_l.to_vec();
        for s in &sectors {
            for j in 0..n_el {
                for i in s.cols.0..=s.cols.1 {
                    let d = &mut dirs[j * n_az + i];
                    *d = s.to_sector * *d;
                }
            }
        }
        Self {
            n_az,
            n_el,
            az0,
            az_step,
            el0,
            el_step,
            sectors,
            dirs,
        }
    }

    /// Nearest hit of every ray (row-major) among `targets`, into `best` and `label`: they come in
    /// holding each ray's current range (e.g. `max_range`) and label, and a ray's entry is
    /// replaced only by a strictly nearer surface. Triangles farther than `max_range` are culled.
    pub(crate) fn cast(
        &self,
        lidar_in_world: &Isometry3<f64>,
        targets: &[Target<'_>],
        max_range: f64,
        best: &mut [f64],
        label: &mut [Option<Hit>],
    ) {
        let world_to_l = lidar_in_world.inverse();
        let mut projected = Vec::new();
        // Candidate rays of every triangle, in (target, sector, triangle) order.
        let mut records: Vec<Record> = Vec::new();
        for t in targets {
            let to_l = world_to_l * t.pose;
            for s in &self.sectors {
                let to_s = Isometry3::from_parts(
                    (s.to_sector * to_l.translation.vector).into(),
                    s.to_sector * to_l.rotation,
                );
                let (verts, views): (Vec<Point3<f64>>, Vec<View>) = t
                    .mesh
                    .vertices()
                    .par_iter()
                    .with_min_len(4096)
                    .map(|v| {
                        let p = to_s * v;
                        (p, self.view(s, &p))
                    })
                    .unzip();
                let m = projected.len() as u32;
                let indices = t.mesh.indices();
                let chunks: Vec<Vec<Record>> = indices
                    .par_chunks(4096)
                    .enumerate()
                    .map(|(c, tris)| {
                        let mut out = Vec::new();
                        for (n, t) in tris.iter().enumerate() {
                            let n = (c * 4096 + n) as u32;
                            let v = t.map(|k| &views[k as usize]);
                            if v[0].code & v[1].code & v[2].code != 0 {
                                // All three corners outside one plane of the view.
                                continue;
                            }
                            let tri = t.map(|k| verts[k as usize]);
                            if let Some((i0, i1, j0, j1)) = self.footprint(s, &tri, v, max_range) {
                                out.push(Record {
                                    mesh: m,
                                    tri: n,
                                    i0,
                                    i1,
                                    j0,
                                    j1,
                                });
                            }
                        }
                        out
                    })
                    .collect();
                records.extend(chunks.into_iter().flatten());
                projected.push(Projected {
                    indices,
                    verts,
                    hit: t.hit,
                });
            }
        }
        let n_bands = self.n_el.div_ceil(BAND_ROWS);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
        for (r, rec) in records.iter().enumerate() {
            let bands = rec.j0 as usize / BAND_ROWS..=rec.j1 as usize / BAND_ROWS;
            for bin in &mut bins[bands] {
                bin.push(r as u32);
            }
        }
        let band_len = BAND_ROWS * self.n_az;
        best.par_chunks_mut(band_len)
            .zip(label.par_chunks_mut(band_len))
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(b, ((best, label), bin))| {
                let r0 = b * BAND_ROWS;
                let r1 = (r0 + BAND_ROWS).min(self.n_el) - 1;
                for &r in bin {
                    let rec = records[r as usize];
                    let p = &projected[rec.mesh as usize];
                    let p_hit = p.hit;
                    let t = p.indices[rec.tri as usize];
                    let a = p.verts[t[0] as usize];
                    let e1 = p.verts[t[1] as usize] - a;
                    let e2 = p.verts[t[2] as usize] - a;
                    // Moller-Trumbore with the origin at the optical centre: s = -a.
                    let s = -a.coords;
                    let q = s.cross(&e1);
                    let e2q = e2.dot(&q);
                    let (e1, e2, s, q) = (e1.data.0[0], e2.data.0[0], s.data.0[0], q.data.0[0]);
                    for j in (rec.j0 as usize).max(r0)..=(rec.j1 as usize).min(r1) {
                        let row = j * self.n_az;
                        let local = (j - r0) * self.n_az;
                        let i0 = rec.i0 as usize;
                        let i1 = rec.i1 as usize;
                        let dirs = &self.dirs[row + i0..=row + i1];
                        let best = &mut best[local + i0..=local + i1];
                        let label = &mut label[local + i0..=local + i1];
                        for ((d, best), label) in dirs.iter().zip(best).zip(label) {
                            let d = &d.data.0[0];
                            // p = d x e2
                            let p = [
                                d[1] * e2[2] - d[2] * e2[1],
                                d[2] * e2[0] - d[0] * e2[2],
                                d[0] * e2[1] - d[1] * e2[0],
                            ];
                            let det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
                            if det.abs() < 1e-300 {
                                continue;
                            }
                            let inv_det = 1.0 / det;
                            let u = (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]) * inv_det;
                            if !(0.0..=1.0).contains(&u) {
                                continue;
                            }
                            let v = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) * inv_det;
                            if v < 0.0 || u + v > 1.0 {
                                continue;
                            }
                            let toi = e2q * inv_det;
                            if toi >= 0.0 && toi < *best {
                                *best = toi;
                                *label = Some(p_hit);
                            }
                        }
                    }
                }
            });
    }

    /// Column coordinate (column index + fraction) of sector azimuth `phi`.
    fn col(&self, s: &Sector, phi: f64) -> f64 {
        (s.az_c + phi - self.az0) / self.az_step - 0.5
    }

    /// A vertex (in the sector frame) against the sector's view.
    fn view(&self, s: &Sector, p: &Point3<f64>) -> View {
        if p.x < DELTA {
            return View {
                code: BEHIND,
                ..View::default()
            };
        }
        // Outside a plane through the origin: all of the triangle's corners there means no ray
        // of the sector reaches it (the tolerance only keeps rounding on the safe side).
        const TOL: f64 = 1e-12;
        let ((u0, u1), (w0, w1)) = (s.u_range, s.w_range);
        let mut code = 0;
        if u0 * p.x - p.y > TOL {
            code |= LEFT;
        }
        if p.y - u1 * p.x > TOL {
            code |= RIGHT;
        }
        if w0 * p.x - p.z > TOL {
            code |= BELOW;
        }
        if p.z - w1 * p.x > TOL {
            code |= ABOVE;
        }
        let (u, w) = (p.y / p.x, p.z / p.x);
        View {
            code,
            u,
            w,
            col: self.col(s, fast_atan(mx(mn(u, u1), u0))),
        }
    }

    /// Columns and rows (inclusive) whose rays may meet the triangle (vertices in the sector
    /// frame, and their views), or `None` when none can within `max_range`.
    fn footprint(
        &self,
        s: &Sector,
        tri: &[Point3<f64>; 3],
        views: [&View; 3],
        max_range: f64,
    ) -> Option<(u32, u32, u32, u32)> {
        // Nearest point of the triangle's box to the origin: beyond the range, no hit.
        let [a, b, c] = tri.map(|p| p.coords.data.0[0]);
        let mut d2 = 0.0;
        for ((a, b), c) in a.iter().zip(&b).zip(&c) {
            let lo = mn(mn(*a, *b), *c);
            let hi = mx(mx(*a, *b), *c);
            let g = mx(mx(-hi, lo), 0.0);
            d2 += g * g;
        }
        if d2 >= max_range * max_range {
            return None;
        }
        // Projected box, clipping to x >= DELTA when needed.
        let (ur0, ur1) = s.u_range;
        let (mut u0, mut u1, mut w0, mut w1);
        let (c0, c1);
        if views.iter().all(|v| v.code & BEHIND == 0) {
            let [a, b, c] = views;
            u0 = mn(mn(a.u, b.u), c.u);
            u1 = mx(mx(a.u, b.u), c.u);
            w0 = mn(mn(a.w, b.w), c.w);
            w1 = mx(mx(a.w, b.w), c.w);
            c0 = mn(mn(a.col, b.col), c.col);
            c1 = mx(mx(a.col, b.col), c.col);
        } else {
            (u0, u1, w0, w1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            let mut add = |p: &Point3<f64>| {
                let (u, w) = (p.y / p.x, p.z / p.x);
                u0 = mn(u0, u);
                u1 = mx(u1, u);
                w0 = mn(w0, w);
                w1 = mx(w1, w);
            };
            for k in 0..3 {
                let (a, b) = (&tri[k], &tri[(k + 1) % 3]);
                if a.x >= DELTA {
                    add(a);
                }
                if (a.x >= DELTA) != (b.x >= DELTA) {
                    let f = (DELTA - a.x) / (b.x - a.x);
                    let mut c = a + (b - a) * f;
                    c.x = DELTA;
                    add(&c);
                }
            }
            if u1 < ur0 || u0 > ur1 {
                return None;
            }
            c0 = self.col(s, fast_atan(mx(u0, ur0)));
            c1 = self.col(s, fast_atan(mn(u1, ur1)));
        }
        // Columns (the arc tangent is monotonic: the corners' extremes bound the triangle's).
        let pad = PAD / self.az_step;
        let i0 = ceil_in(c0 - pad, s.cols.0, s.cols.1);
        let i1 = floor_in(c1 + pad, s.cols.0, s.cols.1);
        if i0 > i1 {
            return None;
        }
        let (u0, u1) = (mx(u0, ur0), mn(u1, ur1));
        // Rows: tan(el) = w cos(phi), cos(phi) = 1 / sqrt(1 + u^2) over the columns' u.
        let c_at = |u: f64| 1.0 / (1.0 + u * u).sqrt();
        let c_min = c_at(mx(u0.abs(), u1.abs()));
        let c_max = if u0 <= 0.0 && u1 >= 0.0 {
            1.0
        } else {
            c_at(mn(u0.abs(), u1.abs()))
        };
        let t0 = mn(w0 * c_min, w0 * c_max);
        let t1 = mx(w1 * c_min, w1 * c_max);
        let row = |el: f64| (el - self.el0) / self.el_step - 0.5;
        let j0 = ceil_in(row(fast_atan(t0) - PAD), 0, self.n_el - 1);
        let j1 = floor_in(row(fast_atan(t1) + PAD), 0, self.n_el - 1);
        if j0 > j1 {
            return None;
        }
        Some((i0 as u32, i1 as u32, j0 as u32, j1 as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan_is_within_its_error_bound() {
        let mut worst = 0.0_f64;
        for k in -200_000..=200_000 {
            let x = k as f64 * 1e-4;
            worst = worst.max((fast_atan(x) - x.atan()).abs());
            let y = x * x * x * 1e3;
            worst = worst.max((fast_atan(y) - y.atan()).abs());
        }
        assert!(worst < 2e-8, "worst error {worst}");
        assert!(worst * 10.0 < PAD);
    }
}
