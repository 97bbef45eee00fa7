//! The wall the bucket hides: the visible surface near the bucket continued into the bucket's
//! own shadow.
//!
//! A LiDAR on the machine's centre line cannot see the rock beside the bucket's outer side plates:
//! the bucket is between them. When the bucket's front corner swings towards the wall, the
//! nearest rock is exactly there, and a detector that measures only what it sees reports the
//! nearest *visible* rock, 10 to 20 cm too far (the misses of `near_contact` and `wall_strike`).
//!
//! This module makes the assumption a human operator makes: rock surfaces continue. For every
//! sample on the predicted bucket hull (its vertices and points every `edge_step` along its
//! edges):
//! 1. the environment voxels within `fit_radius` (or, when the whole neighbourhood is in the
//!    shadow, the `nearest_fit_points` nearest within `surround_radius`) are fitted with a plane
//!    (least squares: the smallest eigenvector of their covariance); the fit must be a surface
//!    (at least `min_fit_points` voxels, RMS residual at most `max_fit_rms`, spread in its plane
//!    at least `min_extent`);
//! 2. the sample's foot on that plane must be hidden from the sensor by the bucket itself (the
//!    ray from the sensor to the foot enters the bucket's hull first): where the sensor can see,
//!    the measurement decides;
//! 3. the surface must be *interpolated*: its voxels (those within `inlier_distance` of the plane,
//!    out to `surround_radius`) leave no empty sector wider than `max_gap_deg` around the foot.
//!    A surface seen on one side only is still continued, but only up to contact (its plane must
//!    not cut the bucket: past a wall's edge, such as a truck's side wall under the bucket, the
//!    plane goes on through the air the bucket is in), at most `max_extrapolation` from its
//!    nearest voxel, and not where the sensor saw through the plane (`pierce_count` voxels behind
//!    it on rays crossing it within `pierce_radius` of the foot).
//!
//! The sample's signed distance to the plane (negative = beyond the surface, inside the rock)
//! minus `margin + rms_factor * rms` (how far rock may stand out of its plane unseen) minus
//! `roughness_factor * roughness * (e / fit_radius)^2` (at most `max_roughness_allowance`) is a
//! *hidden clearance*: `e` is the
//! distance from the foot to the nearest seen point of the surface and `roughness` the RMS
//! distance of the surface's seen voxels (within `surround_radius`) from the plane. A plane fits
//! a rough wall well over a small patch, but the wall's undulation returns the farther the plane
//! is carried into the shadow; how much it returns is read from how much the wall undulates
//! where it is seen. The detector reports the smallest of the observed, model and hidden
//! clearances; the hidden one is an inference, not a measurement, and the result says which one
//! decided (`Basis::Hidden`, status part `tunnel_hidden`).
//!
//! What it cannot do: a rough wall's undulation (5 cm over 1.5 m tilts a 1 m patch by up to
//! 0.2 rad) continued from one side reads the hidden rock up to ~10 cm too close or too far; the
//! margin covers the first part of that, false alarms pay for the rest (measured in
//! `lhd-eval`). Only a sensor that sees beside the bucket removes it.

use lhd_pointcloud::Point;
use lhd_pointcloud::nearest::NearestIndex;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::ConvexPolyhedron;
use serde::Deserialize;

/// Settings of the hidden-surface continuation (section `[tunnel.shadow]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShadowConfig {
    /// Continue the visible surface into the bucket's shadow. Default true.
    pub enabled: bool,
    /// Environment voxels within this distance of a hull sample fit its local plane (metres).
    /// Default 1.0.
    pub fit_radius: f64,
    /// Fewer voxels than this within `fit_radius`: no plane. Default 12.
    pub min_fit_points: usize,
    /// A fit whose RMS residual exceeds this is not a surface (a corner, the pile): no plane
    /// (metres). Default 0.025.
    pub max_fit_rms: f64,
    /// The fitted points must spread at least this far (standard deviation along the plane's
    /// second axis, metres): a thin strip of points does not define a plane. Default 0.1.
    pub min_extent: f64,
    /// Subtracted from a hidden clearance: how far rock may stand out of its fitted plane
    /// unseen (metres). Default 0.03.
    pub margin: f64,
    /// Spacing of the samples along the hull's edges (metres). Default 0.5.
    pub edge_step: f64,
    /// Interpolate, never extrapolate: seen from the foot, in the fitted plane, the fitted points
    /// must leave no empty sector wider than this (degrees). At most 180 puts the foot inside
    /// their convex hull, so a surface is never continued past its edge (the top of a truck's
    /// side wall, the end of a pillar). Default 150.
    pub max_gap_deg: f64,
    /// The sector test looks this far from the bucket point (metres), at environment voxels
    /// within `inlier_distance` of the fitted plane: the local fit may lean on one side of the
    /// shadow, but the surface must be seen on its other sides too. Default 2.0.
    pub surround_radius: f64,
    /// Voxels this close to the fitted plane count for the sector test (metres). Default 0.1.
    pub inlier_distance: f64,
    /// When fewer than `min_fit_points` voxels lie within `fit_radius` (the whole neighbourhood
    /// of a bucket corner can be in its shadow), the nearest this many within
    /// `surround_radius` fit the plane instead. Default 48.
    pub nearest_fit_points: usize,
    /// The clearance is lowered by `margin + rms_factor * rms`: a rougher fit, a wider margin.
    /// Default 1.0.
    pub rms_factor: f64,
    /// A plane that the seen points do not surround at its hidden foot (see `max_gap_deg`) is
    /// still continued there unless the sensor saw through it: at least `pierce_count` seen
    /// points behind the plane whose rays cross it within `pierce_radius` of the foot (the
    /// top of a truck's side wall under the bucket, seen past). Default 1.5 m, 3 points.
    pub pierce_radius: f64,
    /// See `pierce_radius`. Default 3.
    pub pierce_count: usize,
    /// The clearance is also lowered by `roughness_factor * roughness * (e / fit_radius)^2`,
    /// `e` the distance from the foot to the nearest seen voxel of its surface, `roughness` the
    /// RMS distance of the surface's seen voxels within `surround_radius` from its plane: the
    /// farther a rough surface is carried into the shadow, the more it may bulge there unseen.
    /// Default 2.5.
    #[serde(default = "default_roughness_factor")]
    pub roughness_factor: f64,
    /// The roughness allowance is at most this (metres): a surface that undulates so much is
    /// hardly one plane, and the reading should not go far below the truth. Default 0.1.
    #[serde(default = "default_max_roughness_allowance")]
    pub max_roughness_allowance: f64,
    /// A surface continued from one side only reaches at most this far from its nearest seen
    /// point (metres). Default 1.25.
    pub max_extrapolation: f64,
}

fn default_roughness_factor() -> f64 {
    ShadowConfig::default().roughness_factor
}

fn default_max_roughness_allowance() -> f64 {
    ShadowConfig::default().max_roughness_allowance
}

impl ShadowConfig {
    /// How much a hidden clearance is lowered for a surface of this `roughness` carried
    /// `carried` metres from its nearest seen voxel (see `roughness_factor`; the distance counts
    /// up to `max_extrapolation`, the allowance up to `max_roughness_allowance`).
    pub fn roughness_allowance(&self, roughness: f64, carried: f64) -> f64 {
        let e = carried.min(self.max_extrapolation);
        (self.roughness_factor * roughness * (e / self.fit_radius).powi(2))
            .min(self.max_roughness_allowance)
    }
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig {
            enabled: true,
            fit_radius: 1.0,
            min_fit_points: 12,
            max_fit_rms: 0.025,
            min_extent: 0.1,
            margin: 0.03,
            edge_step: 0.5,
            max_gap_deg: 150.0,
            surround_radius: 2.0,
            inlier_distance: 0.1,
            nearest_fit_points: 48,
            rms_factor: 1.0,
            pierce_radius: 1.5,
            pierce_count: 3,
            max_extrapolation: 1.25,
            roughness_factor: 2.5,
            max_roughness_allowance: 0.1,
        }
    }
}

/// The nearest hidden surface found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HiddenSurface {
    /// Signed distance from the bucket sample to the fitted plane, minus the margin (metres).
    pub clearance: f64,
    /// The bucket sample (on the hull), sensor frame.
    pub sample: Point3<f64>,
    /// Its foot on the fitted plane (hidden from the sensor), sensor frame.
    pub foot: Point3<f64>,
    /// RMS residual of the fit (metres).
    pub rms: f64,
    /// Voxels in the fit.
    pub points: usize,
    /// Distance from the foot to the nearest seen voxel of the surface (metres).
    pub carried: f64,
    /// RMS distance of the surface's seen voxels within `surround_radius` from the plane
    /// (metres).
    pub roughness: f64,
}

/// Samples on the hull's surface: its vertices and points every `step` along its edges.
pub fn hull_samples(hull: &ConvexPolyhedron, step: f64) -> Vec<Point3<f64>> {
    let pts = hull.points();
    let mut out = pts.to_vec();
    for e in hull.edges() {
        let (a, b) = (pts[e.vertices.x as usize], pts[e.vertices.y as usize]);
        let n = ((b - a).norm() / step).ceil() as usize;
        for i in 1..n {
            out.push(a + (b - a) * (i as f64 / n as f64));
        }
    }
    out
}

/// The smallest hidden clearance of the hull against the environment voxels `env` (sensor
/// frame: the sensor at the origin), or `None` when no sample has a trusted hidden plane.
/// `env` should already be restricted to the hull's neighbourhood (it is searched linearly for
/// each sample).
pub fn hidden_clearance(
    hull: &ConvexPolyhedron,
    env: &[Point],
    seen: &[Point],
    cfg: &ShadowConfig,
) -> Option<HiddenSurface> {
    if !cfg.enabled || env.len() < cfg.min_fit_points {
        return None;
    }
    let env_f32 = env;
    let env: Vec<Vector3<f64>> = env
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let r2 = cfg.fit_radius * cfg.fit_radius;
    let s2 = cfg.surround_radius.max(cfg.fit_radius).powi(2);
    let max_gap = cfg.max_gap_deg.to_radians();
    let x2 = cfg.max_extrapolation * cfg.max_extrapolation;
    let mut best: Option<HiddenSurface> = None;
    let mut near: Vec<Vector3<f64>> = Vec::new();
    let mut around: Vec<Vector3<f64>> = Vec::new();
    let index = NearestIndex::with_cell(env_f32, cfg.surround_radius.max(cfg.fit_radius) / 2.0);
    let reach = s2.sqrt();
    for s in hull_samples(hull, cfg.edge_step) {
        near.clear();
        around.clear();
        let sf = [s.x as f32, s.y as f32, s.z as f32];
        index.for_each_within(&sf, reach, |i, _| {
            let q = env[i];
            let d2 = (q - s.coords).norm_squared();
            if d2 <= r2 {
                near.push(q);
            }
            if d2 <= s2 {
                around.push(q);
            }
        });
        if near.len() < cfg.min_fit_points && around.len() >= cfg.min_fit_points {
            let k = cfg
                .nearest_fit_points
                .max(cfg.min_fit_points)
                .min(around.len());
            let key = |q: &Vector3<f64>| (q - s.coords).norm_squared();
            around.select_nth_unstable_by(k - 1, |a, b| key(a).total_cmp(&key(b)));
            near.clear();
            near.extend_from_slice(&around[..k]);
        }
        let Some((c, n, rms)) = fit_plane(&near, cfg) else {
            continue;
        };
        let n = towards_sensor(n, &c);
        let d = n.dot(&(s.coords - c));
        let foot = Point3::from(s.coords - n * d);
        if !hidden_by(hull, &foot) {
            continue;
        }
        // How far the surface is carried from where it was seen: its nearest inlier to the foot.
        around.retain(|q| n.dot(&(q - c)).abs() <= cfg.inlier_distance);
        let reach_seen = around
            .iter()
            .map(|q| (q - foot.coords).norm_squared())
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        let roughness = if around.is_empty() {
            0.0
        } else {
            (around.iter().map(|q| n.dot(&(q - c)).powi(2)).sum::<f64>() / around.len() as f64)
                .sqrt()
        };
        let clearance =
            d - cfg.margin - cfg.rms_factor * rms - cfg.roughness_allowance(roughness, reach_seen);
        if best.is_some_and(|b| clearance >= b.clearance) {
            continue;
        }
        // Interpolated (the same surface seen all around the foot), or continued from one side.
        if largest_gap(&around, &foot.coords, &n) > max_gap {
            // From one side only, the surface is trusted up to contact, not through the bucket
            // (past a wall's edge, a truck's side wall under the bucket, its plane goes on
            // through the air where the bucket is), not far, and not where the sensor saw
            // through it.
            if hull.points().iter().any(|v| n.dot(&(v.coords - c)) < 0.0)
                || reach_seen * reach_seen > x2
                || pierced(seen, &c, &n, &foot.coords, cfg) >= cfg.pierce_count
            {
                continue;
            }
        }
        if best.is_none_or(|b| clearance < b.clearance) {
            best = Some(HiddenSurface {
                clearance,
                sample: s,
                foot,
                rms,
                points: near.len(),
                carried: reach_seen,
                roughness,
            });
        }
    }
    best
}

/// Least-squares plane through `pts`: centroid, unit normal, RMS residual; `None` when the
/// points are too few, too rough or too thin to be a surface.
fn fit_plane(
    pts: &[Vector3<f64>],
    cfg: &ShadowConfig,
) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    if pts.len() < cfg.min_fit_points {
        return None;
    }
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in pts {
        let d = p - c;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let rms = eig.eigenvalues[order[0]].max(0.0).sqrt();
    let extent = eig.eigenvalues[order[1]].max(0.0).sqrt();
    if rms > cfg.max_fit_rms || extent < cfg.min_extent {
        return None;
    }
    let normal = eig.eigenvectors.column(order[0]).into_owned();
    Some((c, normal.normalize(), rms))
}

/// How many of the `seen` points lie behind the plane (`c`, `n`; `n` towards the sensor at the
/// origin) on rays that cross it within `pierce_radius` of `foot`: the sensor saw through the
/// plane there, so the surface does not go on that way.
fn pierced(
    seen: &[Point],
    c: &Vector3<f64>,
    n: &Vector3<f64>,
    foot: &Vector3<f64>,
    cfg: &ShadowConfig,
) -> usize {
    let nc = n.dot(c);
    let r2 = cfg.pierce_radius * cfg.pierce_radius;
    seen.iter()
        .filter(|p| {
            let q = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let nq = n.dot(&q);
            // Behind the plane by more than the inlier band, and the ray from the origin
            // crosses the plane (at t = nc / nq in (0, 1)) near the foot.
            nq - nc < -cfg.inlier_distance && nq.abs() > 1e-12 && {
                let t = nc / nq;
                t > 0.0 && t < 1.0 && (q * t - foot).norm_squared() <= r2
            }
        })
        .count()
}

/// `n` or `-n`, whichever points from the plane through `c` towards the sensor at the origin:
/// free space is on the sensor's side of a surface the sensor saw.
fn towards_sensor(n: Vector3<f64>, c: &Vector3<f64>) -> Vector3<f64> {
    if n.dot(&(-c)) < 0.0 { -n } else { n }
}

/// The widest empty sector (radians) around `foot` of `pts` projected onto the plane through
/// `foot` with normal `n`: below pi exactly when the foot is inside their convex hull.
fn largest_gap(pts: &[Vector3<f64>], foot: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    let u = n
        .cross(&if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        })
        .normalize();
    let v = n.cross(&u);
    let mut angles: Vec<f64> = pts
        .iter()
        .filter_map(|p| {
            let d = p - foot;
            let (a, b) = (d.dot(&u), d.dot(&v));
            (a * a + b * b > 1e-12).then(|| b.atan2(a))
        })
        .collect();
    if angles.is_empty() {
        return std::f64::consts::TAU;
    }
    angles.sort_by(f64::total_cmp);
    let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
    angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max)
}

/// True when the segment from the sensor (origin) to `p` enters the hull before reaching `p`:
/// the sensor cannot see `p` past the bucket.
fn hidden_by(hull: &ConvexPolyhedron, p: &Point3<f64>) -> bool {
    let len = p.coords.norm();
    if len <= 0.0 {
        return false;
    }
    let ray = Ray::new(Point3::origin(), p.coords / len);
    hull.cast_local_ray(&ray, len, true)
        .is_some_and(|toi| toi < len - 1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 m cube centred at (4, 0, 0) seen from the origin, and a wall plane y = w.
    fn cube() -> ConvexPolyhedron {
        let mut v = Vec::new();
        for x in [3.5, 4.5] {
            for y in [-0.5, 0.5] {
                for z in [-0.5, 0.5] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        ConvexPolyhedron::from_convex_hull(&v).unwrap()
    }

    /// Wall points y = w on a 0.1 m grid, x in `xs`, z in [-1, 1], minus what the cube hides.
    fn wall(w: f64, xs: std::ops::Range<f64>, hull: &ConvexPolyhedron) -> Vec<Point> {
        let mut out = Vec::new();
        let mut x = xs.start;
        while x < xs.end {
            let mut z = -1.0;
            while z <= 1.0 {
                let p = Point3::new(x, w, z);
                if !hidden_by(hull, &p) {
                    out.push([x as f32, w as f32, z as f32]);
                }
                z += 0.1;
            }
            x += 0.1;
        }
        out
    }

    #[test]
    fn a_hidden_wall_beside_the_box_is_continued_from_what_is_seen() {
        let hull = cube();
        let cfg = ShadowConfig {
            margin: 0.0,
            roughness_factor: 0.0,
            ..Default::default()
        };
        // The wall 0.05 m beside the cube's side y = 0.5: the part beside the cube is hidden.
        let pts = wall(0.55, 2.0..6.0, &hull);
        assert!(pts.len() < 40 * 21 - 50, "the test wall must have its hole");
        let h = hidden_clearance(&hull, &pts, &pts, &cfg).expect("a hidden plane");
        assert!(
            (h.clearance - 0.05).abs() < 1e-3,
            "clearance {} (sample {:?})",
            h.clearance,
            h.sample
        );
        assert!(h.rms < 1e-6);
        // The margin is subtracted.
        let straight = ShadowConfig {
            roughness_factor: 0.0,
            ..Default::default()
        };
        let m = hidden_clearance(&hull, &pts, &pts, &straight).unwrap();
        assert!((m.clearance - (0.05 - ShadowConfig::default().margin)).abs() < 1e-3);
    }

    #[test]
    fn the_farther_a_rough_surface_is_carried_the_lower_the_clearance() {
        let hull = cube();
        let base = ShadowConfig {
            margin: 0.0,
            roughness_factor: 0.0,
            ..Default::default()
        };
        // The wall 0.05 m beside the cube, corrugated by +-1 cm in a checkerboard: RMS 1 cm.
        let pts: Vec<Point> = wall(0.55, 2.0..6.0, &hull)
            .into_iter()
            .map(|p| {
                let k = (p[0] * 10.0).round() as i64 + (p[2] * 10.0).round() as i64;
                [p[0], p[1] + if k % 2 == 0 { 0.01 } else { -0.01 }, p[2]]
            })
            .collect();
        let flat = hidden_clearance(&hull, &pts, &pts, &base).unwrap();
        let k = 2.0;
        let cfg = ShadowConfig {
            roughness_factor: k,
            ..base
        };
        let h = hidden_clearance(&hull, &pts, &pts, &cfg).unwrap();
        // What the result says it used: the foot's distance to the nearest seen voxel (every
        // voxel is within the inlier band) and the wall's roughness.
        let e = pts
            .iter()
            .map(|q| (Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - h.foot.coords).norm())
            .fold(f64::INFINITY, f64::min);
        assert!((h.carried - e).abs() < 1e-9, "{} vs {e}", h.carried);
        assert!(e > 0.1, "the winning foot is deep in the shadow ({e} m)");
        assert!(
            (h.roughness - 0.01).abs() < 0.002,
            "roughness {}",
            h.roughness
        );
        let want = 0.05 - h.rms - k * h.roughness * e * e;
        assert!(
            (h.clearance - want).abs() < 3e-3,
            "clearance {} want {want} (e = {e})",
            h.clearance
        );
        assert!(h.clearance < flat.clearance - 0.005);
    }

    #[test]
    fn a_visible_surface_is_left_to_the_measurement() {
        let hull = cube();
        // A wall in front of the cube (x = 3.3, between the sensor and the cube) is seen, and a
        // wall far behind it (x = 9) is farther than the fit radius: no hidden plane either way.
        let mut front = Vec::new();
        for y in -10..=10 {
            for z in -10..=10 {
                front.push([3.3f32, y as f32 * 0.1, z as f32 * 0.1]);
            }
        }
        assert_eq!(
            hidden_clearance(&hull, &front, &front, &ShadowConfig::default()),
            None
        );
    }

    #[test]
    fn rough_or_thin_point_sets_are_not_planes() {
        let hull = cube();
        // Scattered points around the cube's corner: no surface.
        let mut rough = Vec::new();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        for _ in 0..200 {
            rough.push([
                (4.5 + rnd()) as f32,
                (0.8 + rnd()) as f32,
                (0.5 + rnd()) as f32,
            ]);
        }
        assert_eq!(
            hidden_clearance(&hull, &rough, &rough, &ShadowConfig::default()),
            None
        );
        // A single line of points beside the cube: too thin.
        let line: Vec<Point> = (0..40).map(|i| [2.0 + 0.1 * i as f32, 0.6, 0.9]).collect();
        assert_eq!(
            hidden_clearance(&hull, &line, &line, &ShadowConfig::default()),
            None
        );
    }

    #[test]
    fn a_sample_beyond_the_surface_reads_negative() {
        let hull = cube();
        // The wall at y = 0.45 cuts 5 cm into the cube; the part of the wall inside and
        // behind the cube is not seen.
        let pts = wall(0.45, 2.0..6.0, &hull);
        let cfg = ShadowConfig {
            margin: 0.0,
            roughness_factor: 0.0,
            ..Default::default()
        };
        let h = hidden_clearance(&hull, &pts, &pts, &cfg).expect("a hidden plane");
        assert!((h.clearance + 0.05).abs() < 1e-3, "{}", h.clearance);
    }

    #[test]
    fn a_surface_is_not_continued_past_its_edge() {
        let hull = cube();
        let cfg = ShadowConfig {
            margin: 0.0,
            roughness_factor: 0.0,
            ..Default::default()
        };
        // A low wall beside the cube, only below z = -0.3 (a truck's side wall under the
        // bucket): its plane y = 0.55 would pass 5 cm from the cube.
        let low: Vec<Point> = wall(0.55, 2.0..6.0, &hull)
            .into_iter()
            .filter(|p| p[2] < -0.3)
            .collect();
        assert!(low.len() > 100);
        // Nothing says where it ends: continued (no evidence against it).
        let h = hidden_clearance(&hull, &low, &low, &cfg).expect("continued");
        assert!((h.clearance - 0.05).abs() < 1e-3);
        // The sensor sees a wall behind it (y = 1) through the plane's continuation above the
        // low wall: the surface does not go on up there.
        let mut seen = low.clone();
        for i in 0..60 {
            for k in 0..30 {
                let (x, z) = (4.0 + 0.1 * i as f64, -0.5 + 0.1 * k as f64);
                let far = Point3::new(x, 1.0, z);
                let cross = far.coords * 0.55;
                if cross.z > -0.3 && !hidden_by(&hull, &far) {
                    seen.push([x as f32, 1.0, z as f32]);
                }
            }
        }
        assert!(seen.len() > low.len() + 100);
        assert_eq!(hidden_clearance(&hull, &low, &seen, &cfg), None);
        // The angular test itself: a foot inside a ring of points, and one beside a half-plane.
        let ring: Vec<Vector3<f64>> = (0..12)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 12.0;
                Vector3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let z = Vector3::z();
        assert!(
            (largest_gap(&ring, &Vector3::zeros(), &z) - std::f64::consts::TAU / 12.0).abs() < 1e-9
        );
        assert!(largest_gap(&ring, &Vector3::new(2.0, 0.0, 0.0), &z) > std::f64::consts::PI);
    }

    /// The default bucket (its profile prism with the tooth tips), turned and moved.
    #[test]
    fn disabled() {
        let hull = cube();
        let pts = wall(0.55, 2.0..6.0, &hull);
        let off = ShadowConfig {
            enabled: false,
            ..Default::default()
        };
        assert_eq!(hidden_clearance(&hull, &pts, &pts, &off), None);
    }
}
