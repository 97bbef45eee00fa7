//! The LiDAR: a pattern of rays (a uniform grid, a spinning sensor's beams, or a non-repetitive
//! rosette) cast against the posed scene, in parallel, with range noise, dropouts (constant, and
//! by range and incidence), dust with first and last returns, beam divergence (mixed pixels at
//! edges), and rays that fire over time while the machine moves (motion distortion).
//!
//! A grid or multi-beam scan finds every ray's nearest hit triangle by triangle (module `grid`:
//! each triangle in range is tested against the rays of its projected footprint), which is exact
//! and about five times faster than one BVH walk per ray; [`cast_exact`](Lidar::cast_exact) and
//! [`cast_ray_mesh`] are the per-ray casts on the meshes' parry BVHs, used for the rosette (whose
//! rays form no grid), for the rays at a beam's edges, and as the reference the scans are tested
//! against.
//!
//! A scan whose rays fire over `scan_time_s` is cast in `motion_slices` time slices: each slice
//! sees the sensor and the bodies where they are at its middle instant ([`View`]), and every point
//! carries its own firing time.
//!
//! Determinism: the rays of one scan are split into rows (one elevation each; chunks of the
//! rosette); every row draws from its own ChaCha8 generator seeded from (seed, scan key, row). The
//! scan key is the scan's time stamp in microseconds, so a scan does not depend on which scans
//! were generated before it nor on how rayon schedules the rows. Features that need more draws
//! (incidence dropout, dual returns) take them from a second generator per row, so the default
//! sensor's draws are unchanged.

use std::borrow::Cow;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::config::{Caster, LidarConfig, ReturnMode};
use crate::noise::hash;

mod grid;
mod pattern;
pub mod presets;

use grid::RayHit;
pub use grid::View;
use pattern::Rays;
pub(crate) use pattern::multibeam_beams as pattern_beams;

/// What a LiDAR return came from (the simulator's ground-truth label of each point).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Hit {
    /// Drift walls, roof, floor or end faces.
    Tunnel,
    /// The ore pile.
    Pile,
    /// The truck.
    Truck,
    /// The LHD's front or rear frame.
    Chassis,
    /// The boom arms.
    Boom,
    /// The bucket (or its teeth).
    Bucket,
    /// A spurious return from airborne dust.
    Dust,
}

/// `R_BL` of a mount given as `[roll, pitch, yaw]`: `Rz(yaw) * Ry(pitch) * Rx(roll)`, the
/// URDF / ROS convention, the same as the detectors' machine model (`[[lidars]] rpy` in
/// `config/machine.toml`), so one calibration is written the same in both files. A positive
/// pitch tips the optical axis down (unlike the machine's attitude, where pitch is nose up).
pub fn mount_rotation(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// Nearest intersection of a ray (`origin + t dir`, `t` in `[0, max_toi)`) with a triangle mesh,
/// using the mesh's parry BVH with a slab test on precomputed inverse directions and a two-sided
/// Moller-Trumbore triangle test (about twice as fast as parry's generic `cast_local_ray` in f64,
/// with the same result).
pub fn cast_ray_mesh(
    mesh: &TriMesh,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    max_toi: f64,
) -> Option<f64> {
    cast_ray_mesh_triangle(mesh, origin, dir, max_toi).map(|(toi, _)| toi)
}

/// As [`cast_ray_mesh`], with the index of the triangle hit.
pub fn cast_ray_mesh_triangle(
    mesh: &TriMesh,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    max_toi: f64,
) -> Option<(f64, u32)> {
    let inv = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
    let verts = mesh.vertices();
    let idx = mesh.indices();
    mesh.bvh()
        .find_best(
            max_toi,
            |node, best| {
                let (lo, hi) = (node.mins(), node.maxs());
                let mut tmin = 0.0_f64;
                let mut tmax = best;
                for a in 0..3 {
                    if dir[a] == 0.0 {
                        // Parallel to this slab: inside it or never.
                        if origin[a] < lo[a] || origin[a] > hi[a] {
                            return f64::MAX;
                        }
                        continue;
                    }
                    let t1 = (lo[a] - origin[a]) * inv[a];
                    let t2 = (hi[a] - origin[a]) * inv[a];
                    tmin = tmin.max(t1.min(t2));
                    tmax = tmax.min(t1.max(t2));
                }
                if tmin <= tmax { tmin } else { f64::MAX }
            },
            |prim, best| {
                let t = idx[prim as usize];
                let [a, b, c] = t.map(|k| verts[k as usize]);
                ray_triangle(origin, dir, &a, &b, &c).filter(|&toi| toi < best)
            },
        )
        .map(|(prim, toi)| (toi, prim))
}

/// Two-sided Moller-Trumbore: the range of the ray `origin + t dir` to the triangle, if it meets
/// it at `t >= 0`.
#[inline]
fn ray_triangle(
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = origin - a;
    let u = s.dot(&p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let toi = e2.dot(&q) * inv_det;
    (toi >= 0.0).then_some(toi)
}

/// |cos| of the angle between a unit direction and triangle `tri`'s normal.
fn incidence(mesh: &TriMesh, tri: u32, dir: &Vector3<f64>) -> f64 {
    let t = mesh.indices()[tri as usize];
    let v = mesh.vertices();
    let n = (v[t[1] as usize] - v[t[0] as usize]).cross(&(v[t[2] as usize] - v[t[0] as usize]));
    let len = n.norm();
    if len > 0.0 {
        (dir.dot(&n) / len).abs()
    } else {
        1.0
    }
}

/// Whether the ray `origin + t dir`, `t` in `[0, tmax]`, meets the box `[lo, hi]`.
fn slab_hit(
    lo: &Point3<f64>,
    hi: &Point3<f64>,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    inv: &Vector3<f64>,
    tmax: f64,
) -> bool {
    let mut t0 = 0.0_f64;
    let mut t1 = tmax;
    for a in 0..3 {
        if dir[a] == 0.0 {
            if origin[a] < lo[a] || origin[a] > hi[a] {
                return false;
            }
            continue;
        }
        let ta = (lo[a] - origin[a]) * inv[a];
        let tb = (hi[a] - origin[a]) * inv[a];
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    t0 <= t1
}

/// A target with what the rays need precomputed.
#[derive(Clone, Copy, Debug)]
pub struct Prepared<'a> {
    target: Target<'a>,
    inverse: Isometry3<f64>,
    identity: bool,
    lo: Point3<f64>,
    hi: Point3<f64>,
}

/// One mesh at a pose, as seen by the rays.
#[derive(Clone, Copy, Debug)]
pub struct Target<'a> {
    /// The mesh, in its body frame.
    pub mesh: &'a TriMesh,
    /// Body frame in the world.
    pub pose: Isometry3<f64>,
    /// Label of its returns.
    pub hit: Hit,
}

/// One scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The sensor's id (its `point_cloud_t`'s `frame`).
    pub sensor: String,
    /// Capture time (the scan's instant; its first rays fire then), s of scenario time.
    pub stamp: f64,
    /// The stamp the sensor puts on it: `stamp` plus its clock offset, s.
    pub sensor_stamp: f64,
    /// Points in the LiDAR frame `L` at their own firing instant, m.
    pub points: Vec<[f32; 3]>,
    /// What each point hit (same order as `points`).
    pub hits: Vec<Hit>,
    /// Each point's firing time after `stamp`, s (all 0 for a scan taken at one instant).
    pub times: Vec<f32>,
    /// Rays cast.
    pub rays: usize,
    /// Rays that returned nothing (no surface within range, dropout, or outside the range limits).
    pub no_return: usize,
}

/// The LiDAR model: its mount and its ray pattern.
#[derive(Clone, Debug)]
pub struct Lidar {
    config: LidarConfig,
    /// `T_BL` (or the mount in the rear frame's reference for a rear-mounted sensor).
    mount: Isometry3<f64>,
    rays: Rays,
    /// Range of every (fixed) ray to the bodies rigid with the sensor, and their label.
    rigid: Option<(Vec<f64>, Hit)>,
    /// Those bodies, in the mount's body frame (for the rays at a beam's edges).
    rigid_mesh: Option<(TriMesh, Hit)>,
    /// The ray grid's projection, for whole-scan casts (fixed patterns).
    grid: Option<grid::Grid>,
}

/// One row's points, labels, firing times and rays without a return.
type RowOut = (Vec<[f32; 3]>, Vec<Hit>, Vec<f32>, usize);

/// Columns (or rosette points) per time slice, and the number of slices.
fn slicing(n: usize, slices: usize) -> (usize, usize) {
    let slices = slices.clamp(1, n.max(1));
    let per = n.max(1).div_ceil(slices);
    (per, n.max(1).div_ceil(per))
}

impl Lidar {
    /// Builds the ray pattern. The configuration must have been validated (`SimConfig::validate`);
    /// one whose pattern cannot be built gives a LiDAR without rays (see [`try_new`](Self::try_new)).
    pub fn new(config: &LidarConfig) -> Self {
        Self::try_new(config).unwrap_or_else(|_| Self::build(config, None))
    }

    /// Builds the ray pattern, or says why it cannot (an unknown preset, a missing table).
    pub fn try_new(config: &LidarConfig) -> Result<Self, String> {
        Ok(Self::build(config, Some(Rays::new(config)?)))
    }

    fn build(config: &LidarConfig, rays: Option<Rays>) -> Self {
        let p = config.position;
        let mount = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            mount_rotation(config.rpy),
        );
        let rays = rays.unwrap_or_else(|| {
            Rays::fixed(
                Vec::new(),
                grid::Layout {
                    n_az: 0,
                    az: (0.0, 1.0),
                    rows: grid::Rows::Table(Vec::new()),
                    shifts: Vec::new(),
                    slices: 1,
                },
                Vec::new(),
            )
        });
        let grid = match &rays {
            Rays::Fixed { dirs, layout, .. }
                if !dirs.is_empty() && config.caster != Caster::Bvh =>
            {
                Some(grid::Grid::new(layout, dirs))
            }
            _ => None,
        };
        Self {
            config: config.clone(),
            mount,
            rays,
            rigid: None,
            rigid_mesh: None,
            grid,
        }
    }

    /// Attaches a body that is rigid with the sensor (the machine's frame, given in the mount's
    /// body frame like the mount): its range along every ray is computed once here, and scans
    /// start from it instead of casting against it again. Only fixed patterns can: returns
    /// false for the rosette, whose rays change every scan (cast the body as a target instead).
    pub fn attach_rigid(&mut self, mesh_in_base: &TriMesh, hit: Hit) -> bool {
        let Rays::Fixed { dirs, .. } = &self.rays else {
            return false;
        };
        let o = Point3::from(self.mount.translation.vector);
        let ranges = dirs
            .iter()
            .map(|d| {
                let dir = self.mount.rotation * d;
                cast_ray_mesh(mesh_in_base, &o, &dir, self.config.max_range)
                    .unwrap_or(f64::INFINITY)
            })
            .collect();
        self.rigid = Some((ranges, hit));
        self.rigid_mesh = Some((mesh_in_base.clone(), hit));
        true
    }

    /// `T_BL`.
    pub fn mount(&self) -> Isometry3<f64> {
        self.mount
    }

    /// The model's configuration.
    pub fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// Number of rays per scan.
    pub fn num_rays(&self) -> usize {
        match &self.rays {
            Rays::Fixed { dirs, .. } => dirs.len(),
            Rays::Rosette { config, .. } => config.points.max(1),
        }
    }

    /// Ray directions in `L` (row-major: elevation rows of azimuth samples); for the rosette, its
    /// rays in the scan at scenario time 0.
    pub fn directions(&self) -> Cow<'_, [Vector3<f64>]> {
        match &self.rays {
            Rays::Fixed { dirs, .. } => Cow::Borrowed(dirs),
            Rays::Rosette { .. } => self.rays_at(0.0).0,
        }
    }

    /// The rays of the scan at `stamp` (s) and each one's firing time after it.
    pub fn rays_at(&self, stamp: f64) -> (Cow<'_, [Vector3<f64>]>, Cow<'_, [f64]>) {
        match &self.rays {
            Rays::Fixed {
                dirs, ray_times, ..
            } => (Cow::Borrowed(dirs), Cow::Borrowed(ray_times)),
            Rays::Rosette {
                config, scan_time, ..
            } => {
                let (d, t) = pattern::rosette(config, *scan_time, 1.0 / self.config.rate_hz, stamp);
                (Cow::Owned(d), Cow::Owned(t))
            }
        }
    }

    /// The time slices of a scan: each slice's instant after the scan's (s). One slice at 0 for
    /// a scan taken at one instant.
    pub fn slice_times(&self) -> Vec<f64> {
        match &self.rays {
            Rays::Fixed {
                layout,
                column_times,
                ..
            } => {
                let (per, n) = slicing(layout.n_az, layout.slices);
                (0..n)
                    .map(|s| {
                        let cols = &column_times[(s * per).min(column_times.len())
                            ..((s + 1) * per).min(column_times.len())];
                        if cols.is_empty() {
                            0.0
                        } else {
                            cols.iter().sum::<f64>() / cols.len() as f64
                        }
                    })
                    .collect()
            }
            Rays::Rosette {
                config,
                scan_time,
                slices,
            } => {
                let (per, n) = slicing(config.points, *slices);
                (0..n)
                    .map(|s| {
                        let mid =
                            (s * per) as f64 + (per.min(config.points - s * per)) as f64 / 2.0;
                        mid / config.points as f64 * scan_time
                    })
                    .collect()
            }
        }
    }

    /// The time slice of ray `k`.
    fn slice_of_ray(&self, k: usize) -> usize {
        match &self.rays {
            Rays::Fixed { layout, .. } => {
                let n_az = layout.n_az.max(1);
                (k % n_az) / slicing(n_az, layout.slices).0
            }
            Rays::Rosette { config, slices, .. } => k / slicing(config.points, *slices).0,
        }
    }

    /// Exact range of one ray (in `L`) against prepared targets, without any noise: the nearest
    /// hit within `max_range` and its label.
    pub fn cast_exact(
        &self,
        lidar_in_world: &Isometry3<f64>,
        dir_l: &Vector3<f64>,
        targets: &[Prepared<'_>],
    ) -> Option<(f64, Hit)> {
        self.cast_from(
            lidar_in_world,
            dir_l,
            targets,
            (self.config.max_range, None),
        )
        .map(|(r, h, _)| (r, h))
    }

    /// As [`cast_exact`](Self::cast_exact), starting from a known hit (range and label) that only
    /// a nearer surface can replace; also returns the incidence and the triangle of a new hit
    /// ([`RayHit::none`] when the start stands).
    fn cast_from(
        &self,
        lidar_in_world: &Isometry3<f64>,
        dir_l: &Vector3<f64>,
        targets: &[Prepared<'_>],
        (mut best, mut label): (f64, Option<Hit>),
    ) -> Option<(f64, Hit, RayHit)> {
        let origin = Point3::from(lidar_in_world.translation.vector);
        let dir = lidar_in_world.rotation * dir_l;
        let inv_dir = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut found = RayHit::none();
        for (ti, t) in targets.iter().enumerate() {
            // World bounding box first: most rays miss most bodies.
            if !slab_hit(&t.lo, &t.hi, &origin, &dir, &inv_dir, best) {
                continue;
            }
            let (local_dir, hit) = if t.identity {
                (
                    dir,
                    cast_ray_mesh_triangle(t.target.mesh, &origin, &dir, best),
                )
            } else {
                let o = t.inverse * origin;
                let d = t.inverse.rotation * dir;
                (d, cast_ray_mesh_triangle(t.target.mesh, &o, &d, best))
            };
            if let Some((toi, tri)) = hit
                && toi < best
            {
                best = toi;
                label = Some(t.target.hit);
                found = RayHit {
                    cos: incidence(t.target.mesh, tri, &local_dir),
                    target: ti as u32,
                    tri,
                };
            }
        }
        label.map(|h| (best, h, found))
    }

    /// Precomputes what every ray needs of the targets (inverse poses, world boxes).
    pub fn prepare<'a>(targets: &[Target<'a>]) -> Vec<Prepared<'a>> {
        targets
            .iter()
            .map(|t| {
                let aabb = t.mesh.aabb(&t.pose);
                Prepared {
                    target: *t,
                    inverse: t.pose.inverse(),
                    identity: t.pose == Isometry3::identity(),
                    lo: aabb.mins,
                    hi: aabb.maxs,
                }
            })
            .collect()
    }

    /// Exact nearest hit (range and label) of every ray of the scan, row-major, without noise:
    /// the bodies rigid with the sensor, then `targets` in order (a later target replaces a hit
    /// only when strictly nearer). Same result as [`cast_exact`](Self::cast_exact) ray by ray.
    pub fn cast_scan(
        &self,
        lidar_in_world: &Isometry3<f64>,
        targets: &[Target<'_>],
    ) -> Vec<Option<(f64, Hit)>> {
        let views = [View {
            lidar_in_world: *lidar_in_world,
            targets: targets.to_vec(),
        }];
        let (dirs, _) = self.rays_at(0.0);
        let (best, label, _) = self.cast_buffers(&views, &dirs, false);
        best.into_iter()
            .zip(label)
            .map(|(r, h)| h.map(|h| (r, h)))
            .collect()
    }

    /// Nearest hits of the rays `dirs` in the views (each ray in its slice's view), from the
    /// rigid bodies' ranges; with `want_hits` also their incidence and triangles.
    fn cast_buffers(
        &self,
        views: &[View<'_>],
        dirs: &[Vector3<f64>],
        want_hits: bool,
    ) -> (Vec<f64>, Vec<Option<Hit>>, Vec<RayHit>) {
        let max = self.config.max_range;
        let n = dirs.len();
        let (mut best, mut label) = match &self.rigid {
            Some((r, h)) if r.len() == n => r
                .iter()
                .map(|&r| if r < max { (r, Some(*h)) } else { (max, None) })
                .unzip(),
            _ => (vec![max; n], vec![None; n]),
        };
        let mut hits = if want_hits {
            vec![RayHit::none(); n]
        } else {
            Vec::new()
        };
        match &self.grid {
            Some(g) => g.cast(
                views,
                max,
                &mut best,
                &mut label,
                want_hits.then_some(hits.as_mut_slice()),
            ),
            None => {
                let prepared: Vec<Vec<Prepared<'_>>> =
                    views.iter().map(|v| Self::prepare(&v.targets)).collect();
                let out: Vec<(f64, Option<Hit>, RayHit)> = dirs
                    .par_iter()
                    .enumerate()
                    .with_min_len(256)
                    .map(|(k, d)| {
                        let v = self.slice_of_ray(k).min(views.len() - 1);
                        match self.cast_from(
                            &views[v].lidar_in_world,
                            d,
                            &prepared[v],
                            (best[k], label[k]),
                        ) {
                            Some((r, h, x)) => (r, Some(h), x),
                            None => (max, None, RayHit::none()),
                        }
                    })
                    .collect();
                for (k, (r, h, x)) in out.into_iter().enumerate() {
                    best[k] = r;
                    label[k] = h;
                    if want_hits {
                        hits[k] = x;
                    }
                }
            }
        }
        (best, label, hits)
    }

    /// Neighbours of ray `k` in the pattern (left, right, below, above; or the previous and next
    /// rosette points).
    fn neighbours(&self, k: usize, n: usize) -> [Option<usize>; 4] {
        match &self.rays {
            Rays::Fixed { layout, .. } => {
                let n_az = layout.n_az.max(1);
                let (i, j) = (k % n_az, k / n_az);
                let rows = n / n_az;
                [
                    (i > 0).then(|| k - 1),
                    (i + 1 < n_az).then_some(k + 1),
                    (j > 0).then(|| k - n_az),
                    (j + 1 < rows).then_some(k + n_az),
                ]
            }
            Rays::Rosette { .. } => [
                (k > 0).then(|| k - 1),
                (k + 1 < n).then_some(k + 1),
                None,
                None,
            ],
        }
    }

    /// Beam divergence: rays at an edge are cast again at the beam's edges (half the divergence
    /// off the axis, across the edge: in azimuth against a left or right neighbour, in elevation
    /// against one below or above) and return the mean of the hit ranges weighted by 1 / r^2
    /// (the centre counting twice): points between an edge and what is behind it, and objects
    /// that look wider than they are. An edge is a range jump of more than
    /// `mixed_pixel_min_jump` to a neighbour that hit another body (or nothing), or of more than
    /// a fifth of the range on the same body (a surface seen edge-on is not an edge).
    fn mix_edges(
        &self,
        views: &[View<'_>],
        dirs: &[Vector3<f64>],
        best: &mut [f64],
        label: &mut [Option<Hit>],
        hits: &[RayHit],
    ) {
        let c = &self.config;
        let half = c.beam_divergence_mrad * 1e-3 / 2.0;
        let max = c.max_range;
        let n = dirs.len();
        let range = |k: usize| if label[k].is_some() { best[k] } else { max };
        let jump = |k: usize, m: usize| {
            let (a, b) = (range(k), range(m));
            let d = (a - b).abs();
            d > c.mixed_pixel_min_jump && (label[k] != label[m] || d > 0.2 * a.min(b))
        };
        // Edge rays with the directions to probe: bit 1 across columns, bit 2 across rows (the
        // rosette's neighbours are the previous and next points: both).
        let mut mask = vec![0u8; n];
        match &self.rays {
            Rays::Fixed { layout, .. } => {
                let n_az = layout.n_az.max(1);
                for k in 0..n {
                    if (k + 1) % n_az != 0 && k + 1 < n && jump(k, k + 1) {
                        mask[k] |= 1;
                        mask[k + 1] |= 1;
                    }
                    if k + n_az < n && jump(k, k + n_az) {
                        mask[k] |= 2;
                        mask[k + n_az] |= 2;
                    }
                }
            }
            Rays::Rosette { .. } => {
                for k in 0..n.saturating_sub(1) {
                    if jump(k, k + 1) {
                        mask[k] = 3;
                        mask[k + 1] = 3;
                    }
                }
            }
        }
        let edges: Vec<(usize, u8)> = mask
            .iter()
            .enumerate()
            .filter(|(_, m)| **m != 0)
            .map(|(k, m)| (k, *m))
            .collect();
        if edges.is_empty() {
            return;
        }
        let prepared: Vec<Vec<Prepared<'_>>> =
            views.iter().map(|v| Self::prepare(&v.targets)).collect();
        let mixed: Vec<(usize, Option<(f64, Hit)>)> = edges
            .par_iter()
            .map(|&(k, mask)| {
                let d = dirs[k];
                // A beam's edge lies between its ray and the neighbours': nothing it meets is
                // farther than the farthest of them (a margin for the slope between), so the
                // casts stop there.
                let reach = self
                    .neighbours(k, n)
                    .iter()
                    .flatten()
                    .map(|&m| range(m))
                    .fold(range(k), f64::max);
                let bound = (reach * 1.1 + 0.5).min(max);
                let v = self.slice_of_ray(k).min(views.len() - 1);
                let side = Vector3::z().cross(&d);
                let side = if side.norm() > 1e-9 {
                    side.normalize()
                } else {
                    Vector3::y()
                };
                let up = d.cross(&side);
                let mut sum_w = 0.0;
                let mut sum_wr = 0.0;
                let mut strongest: Option<(f64, Hit)> = None;
                let mut add = |r: f64, h: Hit, weight: f64| {
                    let w = weight / (r * r).max(1e-6);
                    sum_w += w;
                    sum_wr += w * r;
                    if strongest.is_none_or(|s| w > s.0) {
                        strongest = Some((w, h));
                    }
                };
                if let Some(h) = label[k] {
                    add(best[k], h, 2.0);
                }
                let offsets = [
                    (1, side * half),
                    (1, -side * half),
                    (2, up * half),
                    (2, -up * half),
                ];
                // The triangles the ray and its neighbours hit: a sub-ray between them meets one
                // of them, or else is cast in full.
                let mut candidates: Vec<(u32, u32)> = std::iter::once(k)
                    .chain(self.neighbours(k, n).into_iter().flatten())
                    .filter(|&m| hits[m].target != RayHit::NONE)
                    .map(|m| (hits[m].target, hits[m].tri))
                    .collect();
                candidates.sort_unstable();
                candidates.dedup();
                let open = std::iter::once(k)
                    .chain(self.neighbours(k, n).into_iter().flatten())
                    .any(|m| label[m].is_none());
                let view = &views[v];
                let origin = Point3::from(view.lidar_in_world.translation.vector);
                for (_, off) in offsets.iter().filter(|(bit, _)| mask & bit != 0) {
                    let sub = (d + off).normalize();
                    let rigid = self.rigid_mesh.as_ref().and_then(|(m, h)| {
                        let o = Point3::from(self.mount.translation.vector);
                        cast_ray_mesh(m, &o, &(self.mount.rotation * sub), max)
                            .map(|r| (r, Some(*h)))
                    });
                    let mut met = rigid.is_some();
                    let (mut r_best, mut h_best) = rigid.unwrap_or((bound, None));
                    let dir = view.lidar_in_world.rotation * sub;
                    for &(ti, tri) in &candidates {
                        let t = &view.targets[ti as usize];
                        let idx = t.mesh.indices()[tri as usize];
                        let vs = t.mesh.vertices();
                        let [a, b, c] = idx.map(|i| t.pose * vs[i as usize]);
                        if let Some(toi) = ray_triangle(&origin, &dir, &a, &b, &c)
                            && toi < r_best
                        {
                            r_best = toi;
                            h_best = Some(t.hit);
                            met = true;
                        }
                    }
                    let found = if met {
                        h_best.map(|h| (r_best, h))
                    } else if open {
                        // Between a ray that met nothing and one that met a surface the
                        // sub-ray met none of them: nothing.
                        None
                    } else {
                        self.cast_from(&view.lidar_in_world, &sub, &prepared[v], (r_best, h_best))
                            .map(|(r, h, _)| (r, h))
                    };
                    if let Some((r, h)) = found {
                        add(r, h, 1.0);
                    }
                }
                (k, strongest.map(|(_, h)| (sum_wr / sum_w, h)))
            })
            .collect();
        for (k, m) in mixed {
            if let Some((r, h)) = m {
                best[k] = r;
                label[k] = Some(h);
            }
        }
    }

    /// One scan of the targets from the LiDAR at `lidar_in_world` (`T_WL`), all rays at one
    /// instant, with the sensor's noise drawn from `(seed, key)`.
    pub fn scan(
        &self,
        lidar_in_world: &Isometry3<f64>,
        targets: &[Target<'_>],
        seed: u64,
        key: i64,
        stamp: f64,
    ) -> Frame {
        let views = [View {
            lidar_in_world: *lidar_in_world,
            targets: targets.to_vec(),
        }];
        self.scan_views(&views, seed, key, stamp)
    }

    /// One scan whose time slices see the views (one per [`slice_times`](Self::slice_times)
    /// entry, or one for the whole scan), with the sensor's noise drawn from `(seed, key)`.
    pub fn scan_views(&self, views: &[View<'_>], seed: u64, key: i64, stamp: f64) -> Frame {
        let c = &self.config;
        let (dirs, times) = self.rays_at(stamp);
        let want_cos = c.dropout_range_50 > 0.0;
        let divergence = c.beam_divergence_mrad > 0.0;
        let (mut best, mut label, ray_hits) =
            self.cast_buffers(views, &dirs, want_cos || divergence);
        if divergence {
            self.mix_edges(views, &dirs, &mut best, &mut label, &ray_hits);
        }
        let row_len = match &self.rays {
            Rays::Fixed { layout, .. } => layout.n_az.max(1),
            Rays::Rosette { .. } => 1024,
        };
        let no_dust_below = (-c.dust_density * c.dust_max_range).exp() * (1.0 - 1e-9);
        let extra = want_cos || c.return_mode == ReturnMode::Dual;
        let rows: Vec<RowOut> = dirs
            .par_chunks(row_len)
            .zip(best.par_chunks(row_len))
            .zip(label.par_chunks(row_len))
            .zip(times.par_chunks(row_len))
            .enumerate()
            .map(|(row, (((dirs, best), label), times))| {
                let mut rng = ChaCha8Rng::seed_from_u64(hash(&[seed, key as u64, row as u64]));
                // Draws of the optional features, apart so the default's stay as they were.
                let mut rng2 = extra
                    .then(|| ChaCha8Rng::seed_from_u64(hash(&[seed, key as u64, row as u64, 2])));
                let mut pts = Vec::with_capacity(dirs.len());
                let mut hits = Vec::with_capacity(dirs.len());
                let mut ts = Vec::with_capacity(dirs.len());
                let mut none = 0;
                if !extra && c.return_mode == ReturnMode::First {
                    // The plain sensor (first returns, no incidence dropout): one return a ray.
                    for (((d, &r), &h), &t) in dirs.iter().zip(best).zip(label).zip(times) {
                        // Fixed number of draws per ray keeps rays independent of each other's
                        // outcome.
                        let u_drop: f64 = rng.random();
                        let u_dust: f64 = rng.random();
                        let n: f64 = StandardNormal.sample(&mut rng);
                        let surface = h.map(|h| (r, h));
                        let reach = surface.map_or(c.max_range, |(r, _)| r);
                        let mut ret = surface;
                        // Distance to the first dust particle: exponential with rate
                        // dust_density, dd = -ln(1 - u) / density. It is beyond dust_max_range
                        // whenever 1 - u is below exp(-density dust_max_range) (with a margin far
                        // above rounding), so the logarithm is only taken for the few rays that
                        // may see dust.
                        if c.dust_density > 0.0 && 1.0 - u_dust >= no_dust_below {
                            let dd = -(1.0 - u_dust).ln() / c.dust_density;
                            if dd < reach.min(c.dust_max_range) {
                                ret = Some((dd, Hit::Dust));
                            }
                        }
                        match ret {
                            Some((r, h)) if u_drop >= c.dropout => {
                                let r = r + c.range_noise * n;
                                if r >= c.min_range && r <= c.max_range {
                                    let p = d * r;
                                    pts.push([p.x as f32, p.y as f32, p.z as f32]);
                                    hits.push(h);
                                    ts.push(t as f32);
                                } else {
                                    none += 1;
                                }
                            }
                            _ => none += 1,
                        }
                    }
                    return (pts, hits, ts, none);
                }
                // Every feature: the same draws first, then the optional ones from `rng2`.
                for (k, (((d, &r), &h), &t)) in
                    dirs.iter().zip(best).zip(label).zip(times).enumerate()
                {
                    let u_drop: f64 = rng.random();
                    let u_dust: f64 = rng.random();
                    let n: f64 = StandardNormal.sample(&mut rng);
                    let mut surface = h.map(|h| (r, h));
                    let reach = surface.map_or(c.max_range, |(r, _)| r);
                    let mut dust = None;
                    if c.dust_density > 0.0 && 1.0 - u_dust >= no_dust_below {
                        let dd = -(1.0 - u_dust).ln() / c.dust_density;
                        if dd < reach.min(c.dust_max_range) {
                            dust = Some((dd, Hit::Dust));
                        }
                    }
                    if let Some(g) = rng2.as_mut() {
                        let u_energy: f64 = g.random();
                        if want_cos && let Some((r, _)) = surface {
                            let r50 = c.dropout_range_50 * ray_hits[row * row_len + k].cos.sqrt();
                            let x = r / r50.max(1e-9);
                            let k = c.dropout_sharpness;
                            let xk = if k == k.round() && k.abs() < 64.0 {
                                x.powi(k as i32)
                            } else {
                                x.powf(k)
                            };
                            let p = 1.0 / (1.0 + xk);
                            if u_energy >= p {
                                surface = None;
                            }
                        }
                    }
                    let (first, second) = match c.return_mode {
                        ReturnMode::First => (dust.or(surface), None),
                        ReturnMode::Last => (surface.or(dust), None),
                        ReturnMode::Dual => match (dust, surface) {
                            (Some(a), Some(b)) => (Some(a), Some(b)),
                            (a, b) => (a.or(b), None),
                        },
                    };
                    let mut emitted = false;
                    if u_drop >= c.dropout {
                        let mut emit = |r: f64, h: Hit| {
                            if r >= c.min_range && r <= c.max_range {
                                let p = d * r;
                                pts.push([p.x as f32, p.y as f32, p.z as f32]);
                                hits.push(h);
                                ts.push(t as f32);
                                emitted = true;
                            }
                        };
                        if let Some((r, h)) = first {
                            emit(r + c.range_noise * n, h);
                        }
                        if let Some((r, h)) = second {
                            let n2: f64 = rng2.as_mut().map_or(0.0, |g| StandardNormal.sample(g));
                            emit(r + c.range_noise * n2, h);
                        }
                    }
                    if !emitted {
                        none += 1;
                    }
                }
                (pts, hits, ts, none)
            })
            .collect();
        let mut frame = Frame {
            sensor: c.id.clone(),
            stamp,
            sensor_stamp: stamp + c.clock_offset_s,
            points: Vec::with_capacity(dirs.len()),
            hits: Vec::with_capacity(dirs.len()),
            times: Vec::with_capacity(dirs.len()),
            rays: dirs.len(),
            no_return: 0,
        };
        for (p, h, t, n) in rows {
            frame.points.extend(p);
            frame.hits.extend(h);
            frame.times.extend(t);
            frame.no_return += n;
        }
        frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mount_rotation_is_yaw_then_pitch_then_roll_with_pitch_tipping_the_axis_down() {
        let x = Vector3::x();
        // Pitch alone tips the optical axis down, yaw alone turns it left.
        assert!((mount_rotation([0.0, 0.2, 0.0]) * x).z < -0.19);
        assert!((mount_rotation([0.0, 0.0, 0.2]) * x).y > 0.19);
        // Roll alone raises the left (y) axis: a right-handed turn about x.
        assert!((mount_rotation([0.2, 0.0, 0.0]) * Vector3::y()).z > 0.19);
        // The order: Rz(yaw) * Ry(pitch) * Rx(roll).
        let (r, p, y) = (0.1, -0.25, 0.7);
        let composed = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
        assert!(mount_rotation([r, p, y]).angle_to(&composed) < 1e-12);
    }
}
