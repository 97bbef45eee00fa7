//! The pipeline on one frame: range filter, voxels, DBSCAN, segmentation, distances, state.

use std::time::Instant;

use lhd_pointcloud::nearest::{NearestIndex, closest_pair_indexed};
use lhd_pointcloud::{Point, dbscan, range_filter, voxel_grid};
use nalgebra::Point3;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};

use super::config::{ConfigError, Mode, TunnelConfig};
use super::machine::BucketPose;
use super::result::{Basis, Role, TunnelResult};
use super::segment::segment_paper;
use crate::fault::FaultReason;
use crate::state::State;

pub(super) fn to_p3(q: &Point) -> Point3<f64> {
    Point3::new(q[0] as f64, q[1] as f64, q[2] as f64)
}

fn us(t: Instant) -> u64 {
    t.elapsed().as_micros() as u64
}

/// A frame as given to the detector: points, or one array per coordinate (the wire layout).
#[derive(Clone, Copy)]
enum Input<'a> {
    Points(&'a [Point]),
    Xyz(&'a [f32], &'a [f32], &'a [f32]),
}

/// The detector: a validated configuration.
#[derive(Debug, Clone)]
pub struct TunnelDetector {
    pub(super) cfg: TunnelConfig,
}

impl TunnelDetector {
    /// Validates `cfg`.
    pub fn new(cfg: TunnelConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(TunnelDetector { cfg })
    }

    /// The configuration.
    pub fn config(&self) -> &TunnelConfig {
        &self.cfg
    }

    /// Judges one frame (points in the LiDAR frame). In kinematic mode `pose` must be
    /// [`BucketPose::Predicted`]; anything else is FAULT. Paper mode ignores `pose`.
    pub fn judge(&self, points: &[Point], pose: BucketPose<'_>) -> TunnelResult {
        self.judge_input(Input::Points(points), pose)
    }

    /// [`TunnelDetector::judge`] on a frame as the wire carries it (`point_cloud_t`: one array
    /// per coordinate), without first gathering the points: the range filter reads the arrays.
    /// Arrays of different lengths are FAULT.
    pub fn judge_xyz(&self, x: &[f32], y: &[f32], z: &[f32], pose: BucketPose<'_>) -> TunnelResult {
        self.judge_input(Input::Xyz(x, y, z), pose)
    }

    fn judge_input(&self, input: Input<'_>, pose: BucketPose<'_>) -> TunnelResult {
        let t_all = Instant::now();
        let mut r = TunnelResult::fault(FaultReason::NoEnvironment);
        r.counts.raw = match input {
            Input::Points(p) => p.len(),
            Input::Xyz(x, _, _) => x.len(),
        };
        let outcome = self.run(input, pose, &mut r);
        r.times.total_us = us(t_all);
        match outcome {
            Ok(()) => {
                r.fault = None;
                r.state = self.cfg.thresholds.classify(r.clearance);
            }
            Err(reason) => {
                r.state = State::Fault;
                r.fault = Some(reason);
                r.clearance = f64::NAN;
            }
        }
        r
    }

    fn run(
        &self,
        input: Input<'_>,
        pose: BucketPose<'_>,
        r: &mut TunnelResult,
    ) -> Result<(), FaultReason> {
        let cfg = &self.cfg;
        let t = Instant::now();
        let f = match input {
            Input::Points(p) => range_filter(p, cfg.max_range),
            Input::Xyz(x, y, z) => lhd_pointcloud::range_filter_xyz(x, y, z, cfg.max_range),
        }
        .map_err(|e| FaultReason::Stage(e.to_string()))?;
        r.times.filter_us = us(t);
        r.counts.non_finite = f.non_finite;
        r.counts.in_range = f.points.len();
        if f.points.len() < cfg.min_points {
            return Err(FaultReason::TooFewPoints {
                in_range: f.points.len(),
                min: cfg.min_points,
            });
        }

        let t = Instant::now();
        let grid =
            voxel_grid(&f.points, cfg.voxel_leaf).map_err(|e| FaultReason::Stage(e.to_string()))?;
        r.times.voxel_us = us(t);
        r.counts.voxels = grid.len();

        let t = Instant::now();
        let clusters =
            dbscan(&grid.centroids, &cfg.dbscan).map_err(|e| FaultReason::Stage(e.to_string()))?;
        r.times.dbscan_us = us(t);
        r.counts.clusters = clusters.num_clusters();
        r.counts.largest = clusters.sizes().iter().take(3).copied().collect();
        r.counts.noise = clusters.noise();
        r.labels = clusters.labels().to_vec();

        let t = Instant::now();
        let segmented = match cfg.mode {
            Mode::Paper => segment_paper(&clusters),
            Mode::Kinematic => match pose {
                BucketPose::Predicted(p) => self.segment_kinematic(&grid.centroids, &clusters, p),
                BucketPose::Unavailable(reason) => Err(reason.clone()),
                BucketPose::NotUsed => Err(FaultReason::NoAngles),
            },
        };
        r.voxels = grid.centroids.clone();
        let roles = match segmented {
            Ok(roles) => roles,
            Err(e) => {
                r.roles = vec![Role::Other; grid.len()];
                r.times.segment_us = us(t);
                return Err(e);
            }
        };
        r.times.segment_us = us(t);
        let mut bucket = Vec::with_capacity(grid.len());
        let mut env = Vec::with_capacity(grid.len());
        let mut bucket_ids = Vec::with_capacity(grid.len());
        let mut env_ids = Vec::with_capacity(grid.len());
        for (v, (p, role)) in grid.centroids.iter().zip(&roles).enumerate() {
            match role {
                Role::Bucket => {
                    bucket.push(*p);
                    bucket_ids.push(v);
                }
                Role::Environment => {
                    env.push(*p);
                    env_ids.push(v);
                }
                Role::Machine => r.counts.machine += 1,
                Role::Other => {}
            }
        }
        r.counts.bucket = bucket.len();
        r.counts.environment = env.len();
        r.roles = roles;
        if env.is_empty() {
            return Err(FaultReason::NoEnvironment);
        }

        // Voxel-level closest pair, over all bucket voxels.
        let t = Instant::now();
        let index = NearestIndex::new(&env);
        let pair = closest_pair_indexed(&bucket, &index).ok_or(FaultReason::BucketNotSeen {
            voxels: bucket.len(),
            min: 1,
        })?;
        let d_v = pair.distance;
        r.voxel_clearance = d_v;
        let mut clearance = d_v;
        r.closest = Some((pair.query, pair.target));
        r.times.distance_us = us(t);

        let members = grid.members();
        if cfg.distance.refine && d_v < cfg.distance.refine_below {
            let t = Instant::now();
            // The exact minimum over the original points of the bucket and environment voxels,
            // started from the voxel-level closest pair.
            if let Some(p) = lhd_pointcloud::refine::closest_original_pair(
                &grid,
                members,
                &f.points,
                &bucket_ids,
                &env_ids,
                &index,
                Some((pair.query_index, pair.target_index)),
            ) {
                clearance = p.distance;
                r.closest = Some((p.a, p.b));
                r.counts.refined = (p.voxel_pairs, p.point_pairs);
            }
            r.times.refine_us = us(t);
        }
        r.observed_clearance = clearance;
        r.decided_by = Basis::Observed;
        if let BucketPose::Predicted(p) = pose
            && cfg.mode == Mode::Kinematic
        {
            let t = Instant::now();
            let hull = parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&p.bucket_vertices);
            match hull
                .as_ref()
                .and_then(|h| self.model_distance(h, &grid, &f.points, &env, &env_ids))
            {
                Some((d, b, e)) => {
                    r.model_clearance = d;
                    if d < clearance {
                        clearance = d;
                        r.closest = Some((b, e));
                        r.decided_by = Basis::Model;
                    }
                }
                None => r.model_clearance = f64::INFINITY,
            }
            r.times.model_us = us(t);
            let t = Instant::now();
            if let Some(hull) = &hull {
                let reach = cfg.shadow.fit_radius.max(cfg.shadow.surround_radius);
                let grown = Aabb::from_points_ref(hull.points()).loosened(reach);
                let near: Vec<Point> = env
                    .iter()
                    .filter(|q| grown.contains_local_point(&to_p3(q)))
                    .copied()
                    .collect();
                r.hidden = crate::shadow::hidden_clearance(hull, &near, &env, &cfg.shadow);
                if let Some(h) = r.hidden
                    && h.clearance < clearance
                {
                    clearance = h.clearance;
                    let f32p = |q: &Point3<f64>| [q.x as f32, q.y as f32, q.z as f32];
                    r.closest = Some((f32p(&h.sample), f32p(&h.foot)));
                    r.decided_by = Basis::Hidden;
                }
            }
            r.times.hidden_us = us(t);
        }
        r.clearance = clearance - cfg.distance.margin;
        Ok(())
    }
}
