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
//!
//! The same trick serves the spinning multi-beam patterns: their rows (beams) are at arbitrary
//! elevations (found by bisection instead of by division) and each row's rays may be turned by
//! its own azimuth offset (a shift of the row's column coordinates, applied per row). And scans
//! whose rays fire over time: the columns are split into time slices, each slice a sector cast
//! from the sensor and bodies posed at its own instant ([`View`] per slice). A slice is narrow
//! (12 degrees for 10 slices of 120) and sees a tenth of each mesh, so instead of projecting
//! every vertex it walks the mesh's BVH (parry's, in the mesh frame) to the triangles whose
//! boxes are not wholly outside one of its view planes or beyond the range, and projects those
//! alone, in index order: the same records as the full projection, in the same order.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::partitioning::TraversalAction;
use parry3d_f64::shape::TriMesh;
use rayon::prelude::*;

use super::{Hit, Target};

/// The sensor and the bodies at one instant, as one time slice of a scan sees them.
#[derive(Clone, Debug)]
pub struct View<'a> {
    /// `T_WL` at the slice's instant.
    pub lidar_in_world: Isometry3<f64>,
    /// The bodies at that instant (the same bodies in the same order in every view of a scan).
    pub targets: Vec<Target<'a>>,
}

/// What a ray's nearest hit was, besides its range: the incidence and the triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RayHit {
    /// |cos| of the incidence angle.
    pub cos: f64,
    /// Index of the target in the views' target lists ([`RayHit::NONE`]: not from a target).
    pub target: u32,
    /// Index of the triangle in that target's mesh.
    pub tri: u32,
}

impl RayHit {
    /// No target's triangle (nothing hit, or a body rigid with the sensor).
    pub const NONE: u32 = u32::MAX;

    /// A ray without a target's hit.
    pub const fn none() -> Self {
        Self {
            cos: 1.0,
            target: Self::NONE,
            tri: 0,
        }
    }
}

/// The rows of a grid: uniform elevations, or a table of them (ascending).
#[derive(Clone, Debug)]
pub(crate) enum Rows {
    /// `n` rows at `el0 + (j + 0.5) el_step`.
    Uniform { n: usize, el0: f64, el_step: f64 },
    /// Rows at these elevations (ascending), rad.
    Table(Vec<f64>),
}

impl Rows {
    fn len(&self) -> usize {
        match self {
            Rows::Uniform { n, .. } => *n,
            Rows::Table(t) => t.len(),
        }
    }

    fn elevation(&self, j: usize) -> f64 {
        match self {
            Rows::Uniform { el0, el_step, .. } => el0 + (j as f64 + 0.5) * el_step,
            Rows::Table(t) => t[j],
        }
    }

    /// Rows (inclusive) whose elevations lie in `[lo, hi]` (rad), or `None`.
    fn between(&self, lo: f64, hi: f64) -> Option<(usize, usize)> {
        match self {
            Rows::Uniform { n, el0, el_step } => {
                let row = |el: f64| (el - el0) / el_step - 0.5;
                let j0 = ceil_in(row(lo), 0, n - 1);
                let j1 = floor_in(row(hi), 0, n - 1);
                (j0 <= j1).then_some((j0 as usize, j1 as usize))
            }
            Rows::Table(t) => {
                let j0 = t.partition_point(|&e| e < lo);
                let j1 = t.partition_point(|&e| e <= hi);
                (j0 < j1).then(|| (j0, j1 - 1))
            }
        }
    }
}

/// What a grid looks like: columns, rows, per-row column shifts, time slices.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// Number of columns.
    pub n_az: usize,
    /// Azimuth of column 0's lower edge and the column width, rad.
    pub az: (f64, f64),
    /// The rows.
    pub rows: Rows,
    /// Per-row azimuth offsets in columns (ray `(i, j)` is at column coordinate `i + shift[j]`);
    /// empty for none.
    pub shifts: Vec<f64>,
    /// Number of time slices the columns are split into (1: one instant for the whole scan).
    pub slices: usize,
}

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
    /// The time slice (view) its columns belong to.
    slice: usize,
    /// `R_SL`: the LiDAR frame into the sector frame (rotation about z by minus `az_c`).
    to_sector: nalgebra::UnitQuaternion<f64>,
    /// Sector's middle azimuth in `L`, rad.
    az_c: f64,
    /// `tan(phi)` of the sector's first and last column, widened.
    u_range: (f64, f64),
    /// Widened bounds of `w = z / x` over the sector's rays: with `u_range` they make four planes
    /// through the optical centre that enclose every ray of the sector.
    w_range: (f64, f64),
    /// Column coordinates of `u_range`'s ends (the clamped column of every vertex beyond them).
    col_edges: (f64, f64),
}

/// The ray grid's geometry, precomputed by [`super::Lidar::new`].
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    n_az: usize,
    n_el: usize,
    /// Azimuth of column 0's lower edge and column width, rad.
    az0: f64,
    az_step: f64,
    rows: Rows,
    /// Per-row column shifts (empty: none), and their extremes.
    shifts: Vec<f64>,
    shift_range: (f64, f64),
    sectors: Vec<Sector>,
    /// Split in time slices.
    sliced: bool,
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
struct Seen {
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

/// A triangle's candidate rays: columns `i0..=i1`, rows `j0..=j1` (with per-row shifts, row
/// `j`'s columns are those whose coordinate `i + shift[j]` lies in `[c0, c1]`).
#[derive(Clone, Copy, Debug)]
struct Record {
    /// Index into the (target, sector) pairs.
    mesh: u32,
    tri: u32,
    i0: u32,
    i1: u32,
    j0: u32,
    j1: u32,
    c0: f64,
    c1: f64,
}

/// One (target, sector) pair whose triangles have records: what a hit on them reports.
struct Projected {
    hit: Hit,
    /// The sector's columns.
    cols: (usize, usize),
    /// The target's index in the views.
    target: u32,
}

/// A triangle's corners in its sector's frame (the one its record's rays are tested in).
type Corners = [Point3<f64>; 3];

/// A vertex is outside a side plane of the view only beyond this, m (rounding stays on the safe
/// side); the BVH's node culling adds [`NODE_MARGIN`] to it.
const SIDE_TOL: f64 = 1e-12;

/// Margin of the BVH's node culling beyond the vertex tests' own tolerance, m: a node is dropped
/// only when every point of its box is farther than this outside a plane of the view, so no
/// triangle the per-vertex tests would keep is ever dropped by rounding.
const NODE_MARGIN: f64 = 1e-9;

impl Grid {
    /// The grid of a layout, with its rays' directions in `L` (row-major: row `j`'s column `i` is
    /// at `j * n_az + i`).
    pub(crate) fn new(layout: &Layout, dirs_l: &[Vector3<f64>]) -> Self {
        let n_az = layout.n_az;
        let n_el = layout.rows.len();
        let (az0, az_step) = layout.az;
        let plain = layout.shifts.is_empty() && matches!(layout.rows, Rows::Uniform { .. });
        let slices = layout.slices.clamp(1, n_az);
        let slice_cols = n_az.div_ceil(slices);
        let az = |i: usize| az0 + (i as f64 + 0.5) * az_step;
        let widen = |u: f64| u + PAD * (1.0 + u.abs());
        let mut sectors = Vec::new();
        for slice in 0..slices {
            let (s0, s1) = (slice * slice_cols, ((slice + 1) * slice_cols).min(n_az));
            if s0 >= s1 {
                break;
            }
            let span = ((s1 - s0) as f64 * az_step).to_degrees();
            let n_sec = ((span / 120.0).ceil() as usize).clamp(1, s1 - s0);
            let per = (s1 - s0).div_ceil(n_sec);
            let mut first = s0;
            while first < s1 {
                let last = (first + per - 1).min(s1 - 1);
                let az_c = 0.5 * (az(first) + az(last));
                let to_sector =
                    nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -az_c);
                let (u_range, w_range) = if plain {
                    let (u_lo, u_hi) = ((az(first) - az_c).tan(), (az(last) - az_c).tan());
                    let (u0, u1) = (-widen(-u_lo), widen(u_hi));
                    // w = tan(el) / cos(phi): largest in magnitude at the widest column when
                    // el != 0.
                    let stretch = (1.0 + u0.abs().max(u1.abs()).powi(2)).sqrt();
                    let (el_lo, el_hi) =
                        (layout.rows.elevation(0), layout.rows.elevation(n_el - 1));
                    let w1 = el_hi.tan() * if el_hi > 0.0 { stretch } else { 1.0 };
                    let w0 = el_lo.tan() * if el_lo < 0.0 { stretch } else { 1.0 };
                    ((u0, u1), (-widen(-w0), widen(w1)))
                } else {
                    // Bounds from the sector's rays themselves (shifted rows, tabled elevations).
                    let (mut u0, mut u1, mut w0, mut w1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                    for j in 0..n_el {
                        for i in first..=last {
                            let d = to_sector * dirs_l[j * n_az + i];
                            let (u, w) = (d.y / d.x, d.z / d.x);
                            (u0, u1, w0, w1) = (u0.min(u), u1.max(u), w0.min(w), w1.max(w));
                        }
                    }
                    ((-widen(-u0), widen(u1)), (-widen(-w0), widen(w1)))
                };
                let col = |phi: f64| (az_c + phi - az0) / az_step - 0.5;
                sectors.push(Sector {
                    cols: (first, last),
                    slice,
                    to_sector,
                    az_c,
                    u_range,
                    w_range,
                    col_edges: (col(fast_atan(u_range.0)), col(fast_atan(u_range.1))),
                });
                first = last + 1;
            }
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
        let shift_range = layout
            .shifts
            .iter()
            .fold((0.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        Self {
            n_az,
            n_el,
            az0,
            az_step,
            rows: layout.rows.clone(),
            shifts: layout.shifts.clone(),
            shift_range,
            sectors,
            sliced: slices > 1,
            dirs,
        }
    }

    /// Nearest hit of every ray (row-major) among the views' targets (each sector cast in the
    /// view of its time slice; one view: the whole scan at one instant), into `best` and
    /// `label`, and with `cos` the cosine of the incidence angle of the hit: they come in holding
    /// each ray's current range (e.g. `max_range`) and label, and a ray's entry is replaced only
    /// by a strictly nearer surface. Triangles farther than `max_range` are culled. With `hits`,
    /// each replaced ray also gets its incidence and triangle.
    pub(crate) fn cast(
        &self,
        views: &[View<'_>],
        max_range: f64,
        best: &mut [f64],
        label: &mut [Option<Hit>],
        hits: Option<&mut [RayHit]>,
    ) {
        let world_to_l: Vec<Isometry3<f64>> =
            views.iter().map(|v| v.lidar_in_world.inverse()).collect();
        let world_to_l = &world_to_l;
        let n_targets = views.first().map_or(0, |v| v.targets.len());
        // Every (target, sector) pair, in (target, sector) order: its target's mesh in the
        // sector's frame, the view of its time slice.
        let jobs: Vec<(usize, &Sector, &Target<'_>, Isometry3<f64>)> = (0..n_targets)
            .flat_map(|ti| {
                self.sectors.iter().map(move |s| {
                    let v = s.slice.min(views.len() - 1);
                    let t = &views[v].targets[ti];
                    let to_l = world_to_l[v] * t.pose;
                    let to_s = Isometry3::from_parts(
                        (s.to_sector * to_l.translation.vector).into(),
                        s.to_sector * to_l.rotation,
                    );
                    (ti, s, t, to_s)
                })
            })
            .collect();
        // Candidate rays of every triangle with the triangle's corners, per pair.
        let per_job: Vec<Vec<(Vec<Record>, Vec<Corners>)>> = if self.sliced {
            // Many narrow sectors, most of every mesh outside each: the pairs side by side, each
            // walking its mesh's BVH to the triangles the sector's view can hold.
            jobs.par_iter()
                .enumerate()
                .map(|(m, (_, s, t, to_s))| {
                    vec![self.sliced_records(s, t.mesh, to_s, m as u32, max_range)]
                })
                .collect()
        } else {
            jobs.iter()
                .enumerate()
                .map(|(m, (_, s, t, to_s))| {
                    self.whole_records(s, t.mesh, to_s, m as u32, max_range)
                })
                .collect()
        };
        let projected: Vec<Projected> = jobs
            .iter()
            .map(|(ti, s, t, _)| Projected {
                hit: t.hit,
                cols: s.cols,
                target: *ti as u32,
            })
            .collect();
        let per_job: Vec<(Vec<Record>, Vec<Corners>)> = per_job.into_iter().flatten().collect();
        let total = per_job.iter().map(|p| p.0.len()).sum();
        let mut records: Vec<Record> = Vec::with_capacity(total);
        let mut corners: Vec<Corners> = Vec::with_capacity(total);
        for (r, c) in per_job {
            records.extend(r);
            corners.extend(c);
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
        let band =
            |b: usize, best: &mut [f64], label: &mut [Option<Hit>], hits: Option<&mut [RayHit]>| {
                match hits {
                    Some(h) => self
                        .band::<true>(b, &bins[b], &records, &corners, &projected, best, label, h),
                    None => self.band::<false>(
                        b,
                        &bins[b],
                        &records,
                        &corners,
                        &projected,
                        best,
                        label,
                        &mut [],
                    ),
                }
            };
        match hits {
            Some(hits) => best
                .par_chunks_mut(band_len)
                .zip(label.par_chunks_mut(band_len))
                .zip(hits.par_chunks_mut(band_len))
                .enumerate()
                .for_each(|(b, ((best, label), hits))| band(b, best, label, Some(hits))),
            None => best
                .par_chunks_mut(band_len)
                .zip(label.par_chunks_mut(band_len))
                .enumerate()
                .for_each(|(b, (best, label))| band(b, best, label, None)),
        }
    }

    /// Records of one target's triangles in one sector of an unsliced grid (a wide sector that
    /// sees much of every mesh): every vertex projected once, each triangle from its corners'.
    fn whole_records(
        &self,
        s: &Sector,
        mesh: &TriMesh,
        to_s: &Isometry3<f64>,
        m: u32,
        max_range: f64,
    ) -> Vec<(Vec<Record>, Vec<Corners>)> {
        let (verts, seen): (Vec<Point3<f64>>, Vec<Seen>) = mesh
            .vertices()
            .par_iter()
            .with_min_len(4096)
            .map(|v| {
                let p = to_s * v;
                (p, self.seen(s, &p))
            })
            .unzip();
        mesh.indices()
            .par_chunks(4096)
            .enumerate()
            .map(|(c, tris)| {
                let (mut recs, mut corners) = (Vec::new(), Vec::new());
                for (n, t) in tris.iter().enumerate() {
                    let v = t.map(|k| &seen[k as usize]);
                    if v[0].code & v[1].code & v[2].code != 0 {
                        // All three corners outside one plane of the view.
                        continue;
                    }
                    let tri = t.map(|k| verts[k as usize]);
                    let n = (c * 4096 + n) as u32;
                    if let Some(rec) = self.record(s, m, n, &tri, v, max_range) {
                        recs.push(rec);
                        corners.push(tri);
                    }
                }
                (recs, corners)
            })
            .collect()
    }

    /// Records of one target's triangles in one narrow sector (a time slice): the mesh's BVH
    /// walked to the triangles whose boxes the sector's view and range can reach, those in index
    /// order (the order [`whole_records`](Self::whole_records) gives, so ties break alike),
    /// each projected from its own corners.
    fn sliced_records(
        &self,
        s: &Sector,
        mesh: &TriMesh,
        to_s: &Isometry3<f64>,
        m: u32,
        max_range: f64,
    ) -> (Vec<Record>, Vec<Corners>) {
        let r = to_s.rotation.to_rotation_matrix();
        let tr = to_s.translation.vector;
        // The view's five planes as `n . p > bound` outside (in `S`), with `n` in the mesh frame
        // and the translation's share of `n . p` (see `code`).
        let ((u0, u1), (w0, w1)) = (s.u_range, s.w_range);
        let planes = [
            (Vector3::new(-1.0, 0.0, 0.0), -DELTA),
            (Vector3::new(u0, -1.0, 0.0), SIDE_TOL),
            (Vector3::new(-u1, 1.0, 0.0), SIDE_TOL),
            (Vector3::new(w0, 0.0, -1.0), SIDE_TOL),
            (Vector3::new(-w1, 0.0, 1.0), SIDE_TOL),
        ]
        .map(|(n, bound)| {
            let nm = r.inverse() * n;
            (nm, nm.abs(), bound + NODE_MARGIN - n.dot(&tr))
        });
        let reach = max_range + NODE_MARGIN;
        let mut visible: Vec<u32> = Vec::new();
        mesh.bvh().traverse(|node| {
            let (lo, hi) = (node.mins(), node.maxs());
            let c = nalgebra::center(&lo, &hi).coords;
            let h = (hi - lo) * 0.5;
            let outside = planes
                .iter()
                .any(|(n, n_abs, bound)| n.dot(&c) - n_abs.dot(&h) > *bound);
            if outside || (r * c + tr).norm() - h.norm() > reach {
                return TraversalAction::Prune;
            }
            if let Some(t) = node.leaf_data() {
                visible.push(t);
            }
            TraversalAction::Continue
        });
        visible.sort_unstable();
        let (vertices, indices) = (mesh.vertices(), mesh.indices());
        let (mut recs, mut corners) = (Vec::new(), Vec::new());
        for n in visible {
            let tri =
                indices[n as usize].map(|k| Point3::from(r * vertices[k as usize].coords + tr));
            let seen = tri.map(|p| self.seen(s, &p));
            if seen[0].code & seen[1].code & seen[2].code != 0 {
                continue;
            }
            if let Some(rec) = self.record(s, m, n, &tri, [&seen[0], &seen[1], &seen[2]], max_range)
            {
                recs.push(rec);
                corners.push(tri);
            }
        }
        (recs, corners)
    }

    /// A triangle's record (its candidate rays), or `None` when no ray of the sector can meet it.
    fn record(
        &self,
        s: &Sector,
        m: u32,
        tri_index: u32,
        tri: &Corners,
        seen: [&Seen; 3],
        max_range: f64,
    ) -> Option<Record> {
        self.footprint(s, tri, seen, max_range)
            .map(|(i0, i1, j0, j1, c0, c1)| Record {
                mesh: m,
                tri: tri_index,
                i0,
                i1,
                j0,
                j1,
                c0,
                c1,
            })
    }

    /// The rays of band `b` against its triangles, in order.
    #[allow(clippy::too_many_arguments)]
    fn band<const HITS: bool>(
        &self,
        b: usize,
        bin: &[u32],
        records: &[Record],
        corners: &[Corners],
        projected: &[Projected],
        best: &mut [f64],
        label: &mut [Option<Hit>],
        hits: &mut [RayHit],
    ) {
        let r0 = b * BAND_ROWS;
        let r1 = (r0 + BAND_ROWS).min(self.n_el) - 1;
        let shifted = !self.shifts.is_empty();
        let pad = PAD / self.az_step;
        for &r in bin {
            let rec = records[r as usize];
            let p = &projected[rec.mesh as usize];
            let p_hit = p.hit;
            let [a, b, c] = corners[r as usize];
            let e1 = b - a;
            let e2 = c - a;
            // Moller-Trumbore with the origin at the optical centre: s = -a.
            let s = -a.coords;
            let q = s.cross(&e1);
            let e2q = e2.dot(&q);
            let inv_area = if HITS {
                1.0 / e1.cross(&e2).norm()
            } else {
                0.0
            };
            let (target, tri) = (p.target, rec.tri);
            let (e1, e2, s, q) = (e1.data.0[0], e2.data.0[0], s.data.0[0], q.data.0[0]);
            for j in (rec.j0 as usize).max(r0)..=(rec.j1 as usize).min(r1) {
                let row = j * self.n_az;
                let local = (j - r0) * self.n_az;
                let (i0, i1) = if shifted {
                    let sh = self.shifts[j];
                    let (lo, hi) = p.cols;
                    let i0 = ceil_in(rec.c0 - pad - sh, lo, hi);
                    let i1 = floor_in(rec.c1 + pad - sh, lo, hi);
                    if i0 > i1 {
                        continue;
                    }
                    (i0 as usize, i1 as usize)
                } else {
                    (rec.i0 as usize, rec.i1 as usize)
                };
                let dirs = &self.dirs[row + i0..=row + i1];
                let best = &mut best[local + i0..=local + i1];
                let label = &mut label[local + i0..=local + i1];
                // Moller-Trumbore of one ray against the triangle: `Some(toi)` of a hit nearer
                // than `best`, with its |det|.
                let test = |d: &Vector3<f64>, best: f64| -> Option<(f64, f64)> {
                    let d = &d.data.0[0];
                    // p = d x e2
                    let p = [
                        d[1] * e2[2] - d[2] * e2[1],
                        d[2] * e2[0] - d[0] * e2[2],
                        d[0] * e2[1] - d[1] * e2[0],
                    ];
                    let det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
                    if det.abs() < 1e-300 {
                        return None;
                    }
                    let inv_det = 1.0 / det;
                    let u = (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]) * inv_det;
                    if !(0.0..=1.0).contains(&u) {
                        return None;
                    }
                    let v = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) * inv_det;
                    if v < 0.0 || u + v > 1.0 {
                        return None;
                    }
                    let toi = e2q * inv_det;
                    (toi >= 0.0 && toi < best).then_some((toi, det.abs()))
                };
                if HITS {
                    let hits = &mut hits[local + i0..=local + i1];
                    for (((d, best), label), hit) in dirs.iter().zip(best).zip(label).zip(hits) {
                        if let Some((toi, det)) = test(d, *best) {
                            *best = toi;
                            *label = Some(p_hit);
                            // |det| = |d . (e1 x e2)|: the cosine times the doubled area.
                            *hit = RayHit {
                                cos: det * inv_area,
                                target,
                                tri,
                            };
                        }
                    }
                } else {
                    for ((d, best), label) in dirs.iter().zip(best).zip(label) {
                        if let Some((toi, _)) = test(d, *best) {
                            *best = toi;
                            *label = Some(p_hit);
                        }
                    }
                }
            }
        }
    }

    /// Column coordinate (column index + fraction) of sector azimuth `phi`.
    fn col(&self, s: &Sector, phi: f64) -> f64 {
        (s.az_c + phi - self.az0) / self.az_step - 0.5
    }

    /// Which planes of the sector's view a vertex (in the sector frame) is outside: all of a
    /// triangle's corners outside one plane through the origin means no ray of the sector
    /// reaches it (the tolerance only keeps rounding on the safe side).
    #[inline]
    fn code(&self, s: &Sector, p: &Point3<f64>) -> u8 {
        if p.x < DELTA {
            return BEHIND;
        }
        let ((u0, u1), (w0, w1)) = (s.u_range, s.w_range);
        let mut code = 0;
        if u0 * p.x - p.y > SIDE_TOL {
            code |= LEFT;
        }
        if p.y - u1 * p.x > SIDE_TOL {
            code |= RIGHT;
        }
        if w0 * p.x - p.z > SIDE_TOL {
            code |= BELOW;
        }
        if p.z - w1 * p.x > SIDE_TOL {
            code |= ABOVE;
        }
        code
    }

    /// A vertex (in the sector frame) against the sector's view.
    fn seen(&self, s: &Sector, p: &Point3<f64>) -> Seen {
        let code = self.code(s, p);
        if code == BEHIND {
            return Seen {
                code,
                ..Seen::default()
            };
        }
        let (u0, u1) = s.u_range;
        let (u, w) = (p.y / p.x, p.z / p.x);
        // Beyond a side plane the column is that side's (the same clamp, without its arc
        // tangent: most vertices of a narrow time slice are there).
        let col = if code & LEFT != 0 {
            s.col_edges.0
        } else if code & RIGHT != 0 {
            s.col_edges.1
        } else {
            self.col(s, fast_atan(mx(mn(u, u1), u0)))
        };
        Seen { code, u, w, col }
    }

    /// Columns and rows (inclusive) whose rays may meet the triangle (vertices in the sector
    /// frame, and their views), and its column coordinates' range, or `None` when none can
    /// within `max_range`.
    fn footprint(
        &self,
        s: &Sector,
        tri: &[Point3<f64>; 3],
        views: [&Seen; 3],
        max_range: f64,
    ) -> Option<(u32, u32, u32, u32, f64, f64)> {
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
        // Columns (the arc tangent is monotonic: the corners' extremes bound the triangle's);
        // with shifted rows, the columns of every row's shift.
        let pad = PAD / self.az_step;
        let (sh0, sh1) = self.shift_range;
        let i0 = ceil_in(c0 - pad - sh1, s.cols.0, s.cols.1);
        let i1 = floor_in(c1 + pad - sh0, s.cols.0, s.cols.1);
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
        let (j0, j1) = self
            .rows
            .between(fast_atan(t0) - PAD, fast_atan(t1) + PAD)?;
        Some((i0 as u32, i1 as u32, j0 as u32, j1 as u32, c0, c1))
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
