//! The LiDAR: a grid of rays cast against the posed scene, in parallel, with range noise,
//! dropouts and dust.
//!
//! A scan finds every ray's nearest hit triangle by triangle (module `grid`: each triangle in
//! range is tested against the rays of its projected footprint), which is exact and about five
//! times faster than one BVH walk per ray; [`cast_exact`](Lidar::cast_exact) and
//! [`cast_ray_mesh`] are the per-ray casts on the meshes' parry BVHs, kept for single rays and as
//! the reference the scans are tested against.
//!
//! Determinism: the rays of one scan are split into rows (one elevation each); every row draws
//! from its own ChaCha8 generator seeded from (seed, scan key, row). The scan key is the scan's
//! time stamp in microseconds, so a scan does not depend on which scans were generated before it
//! nor on how rayon schedules the rows.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::config::LidarConfig;
use crate::noise::hash;

mod grid;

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
                let (a, b, c) = (
                    verts[t[0] as usize],
                    verts[t[1] as usize],
                    verts[t[2] as usize],
                );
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
                (toi >= 0.0 && toi < best).then_some(toi)
            },
        )
        .map(|(_, toi)| toi)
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
    /// Capture time, s of scenario time.
    pub stamp: f64,
    /// Points in the LiDAR frame `L`, m.
    pub points: Vec<[f32; 3]>,
    /// What each point hit (same order as `points`).
    pub hits: Vec<Hit>,
    /// Rays cast.
    pub rays: usize,
    /// Rays that returned nothing (no surface within range, dropout, or outside the range limits).
    pub no_return: usize,
}

/// The LiDAR model: its mount and its ray pattern.
#[derive(Clone, Debug)]
pub struct Lidar {
    config: LidarConfig,
    /// `T_BL`.
    mount: Isometry3<f64>,
    /// Unit ray directions in `L`, row (elevation) major.
    dirs: Vec<Vector3<f64>>,
    n_az: usize,
    /// Range of every ray to the bodies rigid with the sensor, and their label.
    rigid: Option<(Vec<f64>, Hit)>,
    /// The ray grid's projection, for whole-scan casts.
    grid: grid::Grid,
}

impl Lidar {
    /// Builds the ray pattern. The config must have been validated.
    pub fn new(config: &LidarConfig) -> Self {
        let n_az = (config.azimuth_fov_deg / config.azimuth_resolution_deg)
            .round()
            .max(1.0) as usize;
        let n_el = (config.elevation_fov_deg / config.elevation_resolution_deg)
            .round()
            .max(1.0) as usize;
        let mut dirs = Vec::with_capacity(n_az * n_el);
        for j in 0..n_el {
            let el = (-config.elevation_fov_deg / 2.0
                + (j as f64 + 0.5) * config.elevation_resolution_deg)
                .to_radians();
            for i in 0..n_az {
                let az = (-config.azimuth_fov_deg / 2.0
                    + (i as f64 + 0.5) * config.azimuth_resolution_deg)
                    .to_radians();
                dirs.push(Vector3::new(
                    el.cos() * az.cos(),
                    el.cos() * az.sin(),
                    el.sin(),
                ));
            }
        }
        let p = config.position;
        let mount = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            mount_rotation(config.rpy),
        );
        let grid = grid::Grid::new(
            n_az,
            n_el,
            (
                (-config.azimuth_fov_deg / 2.0).to_radians(),
                config.azimuth_resolution_deg.to_radians(),
            ),
            (
                (-config.elevation_fov_deg / 2.0).to_radians(),
                config.elevation_resolution_deg.to_radians(),
            ),
            &dirs,
        );
        Self {
            config: config.clone(),
            mount,
            dirs,
            n_az,
            rigid: None,
            grid,
        }
    }

    /// Attaches a body that is rigid with the sensor (the machine's frame, given in `B` like the
    /// mount): its range along every ray is computed once here, and scans start from it instead
    /// of casting against it again.
    pub fn attach_rigid(&mut self, mesh_in_base: &TriMesh, hit: Hit) {
        let o = Point3::from(self.mount.translation.vector);
        let ranges = self
            .dirs
            .iter()
            .map(|d| {
                let dir = self.mount.rotation * d;
                cast_ray_mesh(mesh_in_base, &o, &dir, self.config.max_range)
                    .unwrap_or(f64::INFINITY)
            })
            .collect();
        self.rigid = Some((ranges, hit));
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
        self.dirs.len()
    }

    /// Ray directions in `L` (row-major: elevation rows of azimuth samples).
    pub fn directions(&self) -> &[Vector3<f64>] {
        &self.dirs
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
    }

    /// As [`cast_exact`](Self::cast_exact), starting from a known hit (range and label) that only
    /// a nearer surface can replace.
    fn cast_from(
        &self,
        lidar_in_world: &Isometry3<f64>,
        dir_l: &Vector3<f64>,
        targets: &[Prepared<'_>],
        (mut best, mut label): (f64, Option<Hit>),
    ) -> Option<(f64, Hit)> {
        let origin = Point3::from(lidar_in_world.translation.vector);
        let dir = lidar_in_world.rotation * dir_l;
        let inv_dir = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        for t in targets {
            // World bounding box first: most rays miss most bodies.
            if !slab_hit(&t.lo, &t.hi, &origin, &dir, &inv_dir, best) {
                continue;
            }
            let hit = if t.identity {
                cast_ray_mesh(t.target.mesh, &origin, &dir, best)
            } else {
                let o = t.inverse * origin;
                cast_ray_mesh(t.target.mesh, &o, &(t.inverse.rotation * dir), best)
            };
            if let Some(toi) = hit
                && toi < best
            {
                best = toi;
                label = Some(t.target.hit);
            }
        }
        label.map(|h| (best, h))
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
        let (best, label) = self.cast_buffers(lidar_in_world, targets);
        best.into_iter()
            .zip(label)
            .map(|(r, h)| h.map(|h| (r, h)))
            .collect()
    }

    fn cast_buffers(
        &self,
        lidar_in_world: &Isometry3<f64>,
        targets: &[Target<'_>],
    ) -> (Vec<f64>, Vec<Option<Hit>>) {
        let max = self.config.max_range;
        let (mut best, mut label) = match &self.rigid {
            Some((r, h)) => r
                .iter()
                .map(|&r| if r < max { (r, Some(*h)) } else { (max, None) })
                .unzip(),
            None => (vec![max; self.dirs.len()], vec![None; self.dirs.len()]),
        };
        self.grid
            .cast(lidar_in_world, targets, max, &mut best, &mut label);
        (best, label)
    }

    /// One scan of the targets from the LiDAR at `lidar_in_world` (`T_WL`), with the sensor's
    /// noise drawn from `(seed, key)`.
    pub fn scan(
        &self,
        lidar_in_world: &Isometry3<f64>,
        targets: &[Target<'_>],
        seed: u64,
        key: i64,
        stamp: f64,
    ) -> Frame {
        let c = &self.config;
        let (best, label) = self.cast_buffers(lidar_in_world, targets);
        let no_dust_below = (-c.dust_density * c.dust_max_range).exp() * (1.0 - 1e-9);
        let rows: Vec<(Vec<[f32; 3]>, Vec<Hit>, usize)> = self
            .dirs
            .par_chunks(self.n_az)
            .zip(best.par_chunks(self.n_az))
            .zip(label.par_chunks(self.n_az))
            .enumerate()
            .map(|(row, ((dirs, best), label))| {
                let mut rng = ChaCha8Rng::seed_from_u64(hash(&[seed, key as u64, row as u64]));
                let mut pts = Vec::with_capacity(dirs.len());
                let mut hits = Vec::with_capacity(dirs.len());
                let mut none = 0;
                for ((d, &r), &h) in dirs.iter().zip(best).zip(label) {
                    // Fixed number of draws per ray keeps rays independent of each other's outcome.
                    let u_drop: f64 = rng.random();
                    let u_dust: f64 = rng.random();
                    let n: f64 = StandardNormal.sample(&mut rng);
                    let surface = h.map(|h| (r, h));
                    let reach = surface.map_or(c.max_range, |(r, _)| r);
                    let mut ret = surface;
                    // Distance to the first dust particle: exponential with rate dust_density,
                    // dd = -ln(1 - u) / density. It is beyond dust_max_range whenever 1 - u is
                    // below exp(-density dust_max_range) (with a margin far above rounding), so
                    // the logarithm is only taken for the few rays that may see dust.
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
                            } else {
                                none += 1;
                            }
                        }
                        _ => none += 1,
                    }
                }
                (pts, hits, none)
            })
            .collect();
        let mut frame = Frame {
            stamp,
            points: Vec::with_capacity(self.dirs.len()),
            hits: Vec::with_capacity(self.dirs.len()),
            rays: self.dirs.len(),
            no_return: 0,
        };
        for (p, h, n) in rows {
            frame.points.extend(p);
            frame.hits.extend(h);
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
