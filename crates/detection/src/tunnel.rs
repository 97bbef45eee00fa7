//! The bucket-vs-tunnel detector on one LiDAR frame (the paper's Algorithms 1 and 2, exact), with
//! two segmentations, a distance refined on the original points, and the state logic.
//!
//! Pipeline: range filter (strictly `< max_range`; NaN/inf dropped and counted) -> voxel-grid
//! centroids -> exact DBSCAN -> segmentation -> closest pair bucket/environment -> refinement ->
//! state.
//!
//! Segmentation modes ([`Mode`]):
//! - `paper`: the largest cluster is the tunnel, the second largest the bucket. Fewer than two
//!   clusters is FAULT. Below about 0.05 m gap the bucket merges into the tunnel's cluster and the
//!   "second largest" is some fragment: the paper's method then measures the wrong thing
//!   (`paper-notes.md` point 2; the tests show it).
//! - `kinematic`: the bucket's pose from the inclinometers predicts the bucket box in the LiDAR
//!   frame ([`Prediction`], built by [`MachineModel::predict`]); voxels inside it (plus
//!   `bucket_margin`) are the bucket, voxels inside the LHD's own boom and chassis boxes are
//!   removed, clustered voxels elsewhere are the environment. Works at any gap, including contact.
//!   A predicted bucket with fewer than `min_bucket_voxels` voxels inside is FAULT (occluded or
//!   the model is wrong).
//!
//! Distance refinement (`paper-notes.md` point 1: voxel centroids bias the distance upward by
//! 1-3.5 cm near the threshold, so a bucket 0.14 m from the wall reads 0.155 m and is missed).
//! Every original point lies within `delta = leaf * sqrt(3)` of its voxel's centroid, so the true
//! minimum `d_o` between the original points of the two segments satisfies
//! `d_v - 2 delta <= d_o <= d_v + 2 delta` for the voxel-level minimum `d_v`, and any pair that
//! achieves `d_o` joins voxels whose centroids are within `R = d_v + 4 delta`. With
//! `refine = true` (default) and `d_v < refine_below`, the detector takes every bucket voxel whose
//! nearest environment centroid is within `R`, every environment voxel within `R` of those
//! (by bounding box), and returns the exact minimum over their original points: the clearance is
//! then exactly the minimum distance between the original points of the bucket voxels and the
//! environment voxels. Above `refine_below` the voxel value is reported; config validation
//! requires `refine_below >= warning + 2 delta`, so the state is exact either way.
//! `margin` (default 0) is subtracted from the clearance in addition, for whoever disables the
//! refinement (a derived margin of `2 delta` bounds the bias; the probe measured at most 3.5 cm).

use std::time::Instant;

use lhd_geometry::Obb;
use lhd_kinematics::{Inclinations, KinematicsError, MachineConfig, WorkingDevice};
use lhd_pointcloud::nearest::{NearestIndex, closest_pair_indexed};
use lhd_pointcloud::{DbscanParams, NOISE, Point, dbscan, range_filter, voxel_grid};
use nalgebra::{Isometry3, Point3};
use serde::Deserialize;

use crate::shadow::{HiddenSurface, ShadowConfig};
use crate::state::{Freshness, State, Thresholds, ThresholdsError};

/// How bucket and environment points are told apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Largest cluster = tunnel, second largest = bucket (the paper).
    Paper,
    /// Bucket volume predicted from the inclinometers and the machine model.
    Kinematic,
}

/// Role of a point in a labelled cloud. Values are `point_cloud_t`'s `ROLE_*`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Neither bucket nor environment (noise, small clusters, other objects).
    Other,
    /// The tunnel / environment.
    Environment,
    /// The bucket.
    Bucket,
    /// The LHD's own boom or chassis (kinematic mode).
    Machine,
}

impl Role {
    /// The wire value.
    pub fn as_i8(self) -> i8 {
        match self {
            Role::Other => 0,
            Role::Environment => 1,
            Role::Bucket => 2,
            Role::Machine => 3,
        }
    }
}

/// Settings of the kinematic segmentation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KinematicConfig {
    /// Voxels within this distance outside the predicted bucket box are bucket (model and
    /// LiDAR error, the bucket moving while the inclinometers lag). Must be below the collision
    /// threshold. Default 0.1 m.
    pub bucket_margin: f64,
    /// Voxels within this distance outside a boom or chassis box are the machine. Default 0.1 m.
    pub machine_margin: f64,
    /// Fewer bucket voxels than this: the bucket is not seen, FAULT. Default 10.
    pub min_bucket_voxels: usize,
    /// Environment = the voxels outside the LHD's volumes of DBSCAN clusters with at least this
    /// many voxels outside those volumes. Dust stuck to the bucket's cluster, and dust clusters,
    /// stay below it; a wall (even one the bucket merged with) is far above. Default 10.
    pub min_environment_cluster: usize,
}

impl Default for KinematicConfig {
    fn default() -> Self {
        KinematicConfig {
            bucket_margin: 0.1,
            machine_margin: 0.1,
            min_bucket_voxels: 10,
            min_environment_cluster: 10,
        }
    }
}

/// Settings of the final distance.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistanceConfig {
    /// Refine the voxel-level clearance on the original points (see the module docs). Default true.
    pub refine: bool,
    /// Refine only when the voxel-level clearance is below this (metres). Must be at least
    /// `warning + 2 * leaf * sqrt(3)`. Default 1.0.
    pub refine_below: f64,
    /// Subtracted from the reported clearance (metres). Default 0.0.
    pub margin: f64,
}

impl Default for DistanceConfig {
    fn default() -> Self {
        DistanceConfig {
            refine: true,
            refine_below: 1.0,
            margin: 0.0,
        }
    }
}

/// The detector's configuration (section `[tunnel]` of `config/tunnel-detector.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelConfig {
    /// Segmentation mode. Default `kinematic`.
    pub mode: Mode,
    /// Range filter: keep points strictly closer than this to the sensor (metres). Paper: 7;
    /// default 8.5, because on our machine the bucket's front reaches 7.3 m from the LiDAR and
    /// the rock around it must be in range.
    pub max_range: f64,
    /// Voxel leaf size (metres). Paper: 0.1.
    pub voxel_leaf: f64,
    /// DBSCAN parameters. Paper: eps 0.11, min_pts 4.
    pub dbscan: DbscanParams,
    /// Collision threshold (paper: 0.15) and warning distance (default 0.5).
    pub thresholds: Thresholds,
    /// Fewer points in range than this: FAULT (blinded or broken sensor). Default 200.
    pub min_points: usize,
    /// Distance refinement.
    pub distance: DistanceConfig,
    /// Kinematic segmentation.
    pub kinematic: KinematicConfig,
    /// Kinematic mode: the visible surface continued into the bucket's shadow.
    #[serde(default)]
    pub shadow: ShadowConfig,
}

impl Default for TunnelConfig {
    fn default() -> Self {
        TunnelConfig {
            mode: Mode::Kinematic,
            max_range: 8.5,
            voxel_leaf: 0.1,
            dbscan: DbscanParams::default(),
            thresholds: Thresholds::default(),
            min_points: 200,
            distance: DistanceConfig::default(),
            kinematic: KinematicConfig::default(),
            shadow: ShadowConfig::default(),
        }
    }
}

/// Why a configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Bad thresholds.
    #[error(transparent)]
    Thresholds(#[from] ThresholdsError),
    /// A length that must be positive and finite is not.
    #[error("{name} must be a finite length > 0 m, got {value}")]
    NotPositive {
        /// Which setting.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A margin that must be finite and non-negative is not.
    #[error("{name} must be a finite distance >= 0 m, got {value}")]
    NotAMargin {
        /// Which setting.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// `min_pts` is zero.
    #[error("dbscan.min_pts must be at least 1")]
    MinPts,
    /// The bucket margin would swallow the wall before the collision threshold is reached.
    #[error(
        "kinematic.bucket_margin {margin} m must be below the collision threshold {collision} m"
    )]
    BucketMargin {
        /// The margin.
        margin: f64,
        /// The threshold.
        collision: f64,
    },
    /// Refinement would leave states inexact.
    #[error(
        "distance.refine_below {below} m must be at least warning + 2 * leaf * sqrt(3) = {need} m"
    )]
    RefineBelow {
        /// The setting.
        below: f64,
        /// The minimum.
        need: f64,
    },
}

impl TunnelConfig {
    /// Checks every number.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.thresholds.validate()?;
        for (name, value) in [
            ("max_range", self.max_range),
            ("voxel_leaf", self.voxel_leaf),
            ("dbscan.eps", self.dbscan.eps),
            ("shadow.fit_radius", self.shadow.fit_radius),
            ("shadow.edge_step", self.shadow.edge_step),
            ("shadow.surround_radius", self.shadow.surround_radius),
            ("shadow.inlier_distance", self.shadow.inlier_distance),
            ("shadow.pierce_radius", self.shadow.pierce_radius),
            ("shadow.max_extrapolation", self.shadow.max_extrapolation),
        ] {
            if !value.is_finite() || value <= 0.0 {
                return Err(ConfigError::NotPositive { name, value });
            }
        }
        for (name, value) in [
            ("kinematic.bucket_margin", self.kinematic.bucket_margin),
            ("kinematic.machine_margin", self.kinematic.machine_margin),
            ("distance.margin", self.distance.margin),
            ("shadow.max_fit_rms", self.shadow.max_fit_rms),
            ("shadow.min_extent", self.shadow.min_extent),
            ("shadow.margin", self.shadow.margin),
            ("shadow.rms_factor", self.shadow.rms_factor),
            ("shadow.roughness_factor", self.shadow.roughness_factor),
            (
                "shadow.max_roughness_allowance",
                self.shadow.max_roughness_allowance,
            ),
        ] {
            if !value.is_finite() || value < 0.0 {
                return Err(ConfigError::NotAMargin { name, value });
            }
        }
        if self.dbscan.min_pts == 0 {
            return Err(ConfigError::MinPts);
        }
        if self.kinematic.bucket_margin >= self.thresholds.collision {
            return Err(ConfigError::BucketMargin {
                margin: self.kinematic.bucket_margin,
                collision: self.thresholds.collision,
            });
        }
        let need = self.thresholds.warning + 2.0 * self.delta();
        if self.distance.refine
            && (self.distance.refine_below.is_nan() || self.distance.refine_below < need)
        {
            return Err(ConfigError::RefineBelow {
                below: self.distance.refine_below,
                need,
            });
        }
        Ok(())
    }

    /// Largest distance from an original point to its voxel's centroid: `leaf * sqrt(3)`.
    pub fn delta(&self) -> f64 {
        self.voxel_leaf * 3f64.sqrt()
    }
}

/// Why a frame was judged FAULT.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultReason {
    /// No frame for longer than allowed (set by the program's timer).
    #[error("no LiDAR frame for {age_ms} ms")]
    NoFrame {
        /// Time since the last frame.
        age_ms: i64,
    },
    /// The frame could not be decoded (set by the program).
    #[error("undecodable frame: {0}")]
    Undecodable(String),
    /// Too few points in range.
    #[error("too few points in range: {in_range} < {min}")]
    TooFewPoints {
        /// Points in range.
        in_range: usize,
        /// The minimum.
        min: usize,
    },
    /// A stage rejected the input (voxel or DBSCAN error).
    #[error("point cloud stage failed: {0}")]
    Stage(String),
    /// Paper mode: fewer than two clusters.
    #[error("segmentation failed: {clusters} cluster(s), need tunnel and bucket")]
    TooFewClusters {
        /// Clusters found.
        clusters: usize,
    },
    /// Kinematic mode: no inclination samples yet.
    #[error("no inclination samples")]
    NoAngles,
    /// Kinematic mode: the samples around the frame time are too old or too far apart.
    #[error("inclinations stale: nearest sample {age_ms} ms from the frame time")]
    StaleAngles {
        /// Distance in time from the frame to the sample used.
        age_ms: i64,
    },
    /// Kinematic mode: a sensor reported failure or no data.
    #[error("inclinometer status not usable around the frame time")]
    SensorStatus,
    /// Kinematic mode: the inclinations have no valid joint solution.
    #[error("kinematics: {0}")]
    Kinematics(String),
    /// Kinematic mode: the predicted bucket is not seen.
    #[error("predicted bucket not seen: {voxels} voxel(s) inside, need {min}")]
    BucketNotSeen {
        /// Voxels inside the predicted volume.
        voxels: usize,
        /// The minimum.
        min: usize,
    },
    /// No environment points to measure against.
    #[error("no environment points")]
    NoEnvironment,
}

/// The predicted volumes of the LHD in the LiDAR frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The bucket's box.
    pub bucket: Obb,
    /// Boom arms and chassis.
    pub machine: Vec<Obb>,
    /// The tooth tip in the LHD base frame B, when known.
    pub tooth_tip_base: Option<Point3<f64>>,
    /// Vertices whose convex hull is the bucket (its key points), in the LiDAR frame: the
    /// model the kinematic mode also measures against, seen or not.
    pub bucket_vertices: Vec<Point3<f64>>,
}

/// What the detector knows about the bucket's pose for this frame.
#[derive(Debug, Clone, Copy)]
pub enum BucketPose<'a> {
    /// Paper mode: nothing needed.
    NotUsed,
    /// The predicted volumes.
    Predicted(&'a Prediction),
    /// No usable prediction, and why (kinematic mode: FAULT).
    Unavailable(&'a FaultReason),
}

/// Counts after each stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageCounts {
    /// Points in the frame.
    pub raw: usize,
    /// Dropped: NaN or infinite.
    pub non_finite: usize,
    /// Kept by the range filter.
    pub in_range: usize,
    /// Voxels.
    pub voxels: usize,
    /// DBSCAN clusters.
    pub clusters: usize,
    /// Sizes of the (up to) three largest clusters.
    pub largest: Vec<usize>,
    /// Noise voxels.
    pub noise: usize,
    /// Bucket voxels.
    pub bucket: usize,
    /// Environment (tunnel) voxels.
    pub environment: usize,
    /// Machine voxels (kinematic mode).
    pub machine: usize,
    /// The refinement's work: voxel pairs and original point pairs compared.
    pub refined: (usize, usize),
}

/// Time of each stage, microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Range filter.
    pub filter_us: u64,
    /// Voxel grid.
    pub voxel_us: u64,
    /// DBSCAN.
    pub dbscan_us: u64,
    /// Segmentation.
    pub segment_us: u64,
    /// Closest pair on voxels.
    pub distance_us: u64,
    /// Refinement on original points.
    pub refine_us: u64,
    /// Kinematic mode: the predicted bucket hull to the environment.
    pub model_us: u64,
    /// Kinematic mode: the rock hidden behind the bucket ([`crate::shadow`]).
    pub hidden_us: u64,
    /// Everything.
    pub total_us: u64,
}

/// Which clearance the reported one is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Basis {
    /// Nothing was measured (FAULT).
    #[default]
    None,
    /// Observed bucket points to observed environment points.
    Observed,
    /// The predicted bucket hull to observed environment points.
    Model,
    /// The predicted bucket hull to a surface hidden behind the bucket (an inference).
    Hidden,
}

impl Basis {
    /// A short name for messages and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Basis::None => "",
            Basis::Observed => "observed",
            Basis::Model => "model",
            Basis::Hidden => "hidden",
        }
    }
}

/// The verdict on one frame, with everything needed to explain it.
#[derive(Debug, Clone, PartialEq)]
pub struct TunnelResult {
    /// CLEAR, WARNING, COLLISION or FAULT.
    pub state: State,
    /// Why FAULT (`None` otherwise).
    pub fault: Option<FaultReason>,
    /// Clearance (metres), after refinement and margin; NaN in FAULT.
    pub clearance: f64,
    /// The voxel-level clearance between observed bucket and environment, before refinement;
    /// NaN when not computed.
    pub voxel_clearance: f64,
    /// The observed clearance after refinement (bucket points to environment points).
    pub observed_clearance: f64,
    /// Kinematic mode: the clearance between the predicted bucket (convex hull of its key
    /// points) and the environment points, refined on original points; NaN otherwise, +inf
    /// when no environment point is within `refine_below`.
    pub model_clearance: f64,
    /// Kinematic mode: the nearest surface hidden behind the bucket, continued from the visible
    /// one ([`crate::shadow`]); `None` when there is none (or in paper mode).
    pub hidden: Option<HiddenSurface>,
    /// Which of the clearances decided the reported one.
    pub decided_by: Basis,
    /// Closest bucket point and environment point (LiDAR frame).
    pub closest: Option<(Point, Point)>,
    /// Counts after each stage.
    pub counts: StageCounts,
    /// Stage times.
    pub times: StageTimes,
    /// The voxel centroids.
    pub voxels: Vec<Point>,
    /// DBSCAN label per voxel (ranked: 0 = largest; -1 = noise).
    pub labels: Vec<i32>,
    /// Role per voxel.
    pub roles: Vec<Role>,
}

impl TunnelResult {
    /// A FAULT result with nothing computed (e.g. no frame).
    pub fn fault(reason: FaultReason) -> Self {
        TunnelResult {
            state: State::Fault,
            fault: Some(reason),
            clearance: f64::NAN,
            voxel_clearance: f64::NAN,
            observed_clearance: f64::NAN,
            model_clearance: f64::NAN,
            hidden: None,
            decided_by: Basis::None,
            closest: None,
            counts: StageCounts::default(),
            times: StageTimes::default(),
            voxels: Vec::new(),
            labels: Vec::new(),
            roles: Vec::new(),
        }
    }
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
    cfg: TunnelConfig,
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
                let inside = grown_box(hull.points(), reach);
                let near: Vec<Point> = env.iter().filter(|q| inside(q)).copied().collect();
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

    /// Distance from the predicted bucket (convex hull of its vertices) to the environment:
    /// voxels within `refine_below` of the hull's bounding box first, then the original points
    /// of the voxels that can hold the minimum (an original lies within `delta` of its voxel's
    /// centroid, so voxels farther than `d_voxel + 2 delta` cannot). Returns the distance, the
    /// closest point on the hull and the environment point, or `None` when no environment voxel
    /// is that close.
    fn model_distance(
        &self,
        hull: &parry3d_f64::shape::ConvexPolyhedron,
        grid: &lhd_pointcloud::VoxelGrid,
        originals: &[Point],
        env: &[Point],
        env_ids: &[usize],
    ) -> Option<(f64, Point, Point)> {
        let members = grid.members();
        // Exact point-to-hull distances (parry's GJK agrees to 1e-9 m, at twice the cost).
        let hd = crate::shadow::HullDistance::new(hull);
        let delta = self.cfg.delta();
        let reach = self.cfg.distance.refine_below + delta;
        let inside = grown_box(hull.points(), reach);
        let to_p3 = |q: &Point| Point3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        // The hull lies in the box of its vertices, so the distance to that box is a lower bound
        // of the distance to the hull (and costs a few operations, not a hull query). Candidates
        // by that bound, nearest first: (bound, position in env, hull distance once computed).
        let bounds = vertex_box(hull.points());
        let mut cand: Vec<(f64, usize, f64)> = env
            .iter()
            .enumerate()
            .filter(|(_, q)| inside(q))
            .map(|(j, q)| (bounds.distance(q), j, f64::NAN))
            .collect();
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The voxel level: the least hull distance of a candidate centroid (those within `reach`
        // count), exact once the bound of the next candidate exceeds it.
        let slack = 1e-9;
        let mut d_v = f64::INFINITY;
        for c in cand.iter_mut() {
            if c.0 - slack > d_v {
                break;
            }
            // Only a centroid that can be nearer than the least so far needs its distance.
            if let Some(d) = hd.distance_within(&to_p3(&env[c.1]), d_v.min(reach) + slack) {
                c.2 = d;
                if d <= reach {
                    d_v = d_v.min(d);
                }
            }
        }
        if !d_v.is_finite() {
            return None;
        }
        // The originals of the voxels whose centroid is within `cut` (and `reach`) of the hull.
        // The distance to the hull changes by at most the distance moved, and an original is
        // within `delta` (within its voxel's own radius) of its centroid: a voxel whose bound,
        // less `delta`, exceeds the best original so far ends the search (the bounds ascend), one
        // whose centroid is more than its own radius beyond it is skipped. The minimum is over
        // `(distance, voxel, original)`: the same original whatever the order of the search.
        let cut = d_v + 2.0 * delta;
        let mut best: Option<(f64, usize, u32, Point)> = None;
        for c in cand.iter_mut() {
            let (lb, j) = (c.0, c.1);
            if lb - slack > cut || best.is_some_and(|b| lb - delta - slack > b.0) {
                break;
            }
            if c.2.is_nan() {
                // Beyond `cut`, `reach`, or more than `delta` beyond the best original: skipped
                // below whatever its exact distance.
                let limit = best.map_or(f64::INFINITY, |b| b.0 + delta + slack);
                match hd.distance_within(&to_p3(&env[j]), limit.min(cut).min(reach) + slack) {
                    Some(d) => c.2 = d,
                    None => continue,
                }
            }
            let d = c.2;
            if d > cut || d > reach {
                continue;
            }
            if let Some(b) = best {
                if d - delta - slack > b.0 {
                    continue;
                }
                let rho =
                    lhd_pointcloud::refine::member_radius(grid, members, originals, env_ids[j]);
                if d - rho - slack > b.0 {
                    continue;
                }
            }
            for &i in members.of(env_ids[j]) {
                let q = originals[i as usize];
                // An original whose planes put it beyond the best so far can neither beat nor
                // tie it.
                let di = match best {
                    None => hd.distance(&to_p3(&q)),
                    Some(b) => match hd.distance_within(&to_p3(&q), b.0 + slack) {
                        Some(d) => d,
                        None => continue,
                    },
                };
                if best.is_none_or(|b| di < b.0 || (di == b.0 && (j, i) < (b.1, b.2))) {
                    best = Some((di, j, i, q));
                }
            }
        }
        let (d, _, _, q) = best?;
        let proj = hd.closest(&to_p3(&q)).1;
        Some((d, [proj.x as f32, proj.y as f32, proj.z as f32], q))
    }

    fn segment_kinematic(
        &self,
        voxels: &[Point],
        clusters: &lhd_pointcloud::Clustering,
        p: &Prediction,
    ) -> Result<Vec<Role>, FaultReason> {
        let k = &self.cfg.kinematic;
        let mut n_bucket = 0;
        let bucket = p.bucket.containment(k.bucket_margin);
        let machine: Vec<_> = p
            .machine
            .iter()
            .map(|m| m.containment(k.machine_margin))
            .collect();
        // First the volumes; `Other` for now for everything outside them.
        let mut roles: Vec<Role> = voxels
            .iter()
            .map(|v| {
                let q = Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
                if bucket.contains(&q) {
                    n_bucket += 1;
                    Role::Bucket
                } else if machine.iter().any(|m| m.contains(&q)) {
                    Role::Machine
                } else {
                    Role::Other
                }
            })
            .collect();
        // A cluster is environment when enough of it lies outside the LHD's volumes: dust and
        // stray bucket returns stuck to the bucket's own cluster are not (they would read as an
        // obstacle at a few centimetres), while a wall the bucket has merged with is.
        let mut outside = vec![0usize; clusters.num_clusters()];
        for (role, &l) in roles.iter().zip(clusters.labels()) {
            if *role == Role::Other && l != NOISE {
                outside[l as usize] += 1;
            }
        }
        for (role, &l) in roles.iter_mut().zip(clusters.labels()) {
            if *role == Role::Other
                && l != NOISE
                && outside[l as usize] >= k.min_environment_cluster
            {
                *role = Role::Environment;
            }
        }
        if n_bucket < k.min_bucket_voxels {
            return Err(FaultReason::BucketNotSeen {
                voxels: n_bucket,
                min: k.min_bucket_voxels,
            });
        }
        Ok(roles)
    }
}

/// A test for "inside the bounding box of `vertices` grown by `reach`".
/// The axis-aligned box of a hull's vertices.
struct VertexBox {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl VertexBox {
    /// Distance from `q` to the box (0 inside), at most the distance to anything in the box.
    fn distance(&self, q: &Point) -> f64 {
        let mut s = 0.0;
        for ((&x, lo), hi) in q.iter().zip(self.lo).zip(self.hi) {
            let x = x as f64;
            let d = (lo - x).max(x - hi).max(0.0);
            s += d * d;
        }
        s.sqrt()
    }
}

fn vertex_box(vertices: &[Point3<f64>]) -> VertexBox {
    let mut b = VertexBox {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };
    for v in vertices {
        for k in 0..3 {
            b.lo[k] = b.lo[k].min(v[k]);
            b.hi[k] = b.hi[k].max(v[k]);
        }
    }
    b
}

fn grown_box(vertices: &[Point3<f64>], reach: f64) -> impl Fn(&Point) -> bool {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k] - reach);
            hi[k] = hi[k].max(v[k] + reach);
        }
    }
    move |q: &Point| (0..3).all(|k| (q[k] as f64) >= lo[k] && (q[k] as f64) <= hi[k])
}

/// Paper mode: cluster 0 (largest) = tunnel, cluster 1 = bucket.
fn segment_paper(clusters: &lhd_pointcloud::Clustering) -> Result<Vec<Role>, FaultReason> {
    if clusters.num_clusters() < 2 {
        return Err(FaultReason::TooFewClusters {
            clusters: clusters.num_clusters(),
        });
    }
    Ok(clusters
        .labels()
        .iter()
        .map(|&l| match l {
            0 => Role::Environment,
            1 => Role::Bucket,
            _ => Role::Other,
        })
        .collect())
}

/// The LHD's geometry as the tunnel detector needs it: the working device, the LiDAR mount and
/// the chassis boxes.
#[derive(Debug, Clone)]
pub struct MachineModel {
    /// The working device (kinematics).
    pub device: WorkingDevice,
    /// LiDAR frame L in base frame B.
    pub t_bl: Isometry3<f64>,
    /// Chassis boxes in B (front and rear frame).
    pub chassis: Vec<Obb>,
}

/// Why a machine model could not be built from `config/machine.toml`.
#[derive(Debug, thiserror::Error)]
pub enum MachineError {
    /// Bad working device or LiDAR mount.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A bad chassis box.
    #[error("chassis box: {0}")]
    Chassis(#[from] lhd_geometry::GeometryError),
}

impl MachineModel {
    /// The model of `config/machine.toml`: working device, LiDAR mount, chassis boxes.
    pub fn from_config(cfg: &MachineConfig) -> Result<Self, MachineError> {
        Ok(MachineModel {
            device: WorkingDevice::new(cfg.working_device.clone())?,
            t_bl: cfg.lidar_mount.t_bl()?,
            chassis: cfg
                .chassis
                .iter()
                .map(|c| c.obb())
                .collect::<Result<_, _>>()?,
        })
    }

    /// The bucket box, boom arm boxes and chassis boxes in the LiDAR frame for `incl`.
    pub fn predict(&self, incl: &Inclinations) -> Result<Prediction, KinematicsError> {
        let q = self.device.joint_angles(incl)?;
        let pose = self.device.pose(&q);
        let t_lb = self.t_bl.inverse();
        let (box_k, half) = self.device.bucket_box_local();
        let bucket = Obb::new(&(t_lb * pose.bucket * box_k), half);
        let mut machine: Vec<Obb> = self
            .device
            .boom_boxes(&pose)
            .into_iter()
            .map(|(iso, h)| Obb::new(&(t_lb * iso), h))
            .collect();
        machine.extend(self.chassis.iter().map(|c| c.transformed(&t_lb)));
        Ok(Prediction {
            bucket,
            machine,
            tooth_tip_base: Some(pose.tooth_tip),
            bucket_vertices: pose.key_points.iter().map(|k| t_lb * k).collect(),
        })
    }
}

/// One inclinometer sample, as the detector keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleSample {
    /// Sample time (microseconds).
    pub utime: i64,
    /// The four inclinations.
    pub inclinations: Inclinations,
    /// False when a sensor reported FAILED or NO_DATA.
    pub usable: bool,
}

/// The latest inclinometer samples, to interpolate to a frame's time.
#[derive(Debug, Clone)]
pub struct AngleHistory {
    samples: std::collections::VecDeque<AngleSample>,
    capacity: usize,
}

impl AngleHistory {
    /// Keeps the last `capacity` samples (at least 2).
    pub fn new(capacity: usize) -> Self {
        AngleHistory {
            samples: std::collections::VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
        }
    }

    /// Adds a sample. Samples older than the newest are inserted in order; duplicates of a time
    /// stamp replace the earlier sample.
    pub fn push(&mut self, s: AngleSample) {
        let pos = self.samples.partition_point(|x| x.utime < s.utime);
        if pos < self.samples.len() && self.samples[pos].utime == s.utime {
            self.samples[pos] = s;
        } else {
            self.samples.insert(pos, s);
        }
        while self.samples.len() > self.capacity {
            self.samples.pop_front();
        }
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The inclinations at time `t`: linear interpolation between the samples around `t` (which
    /// must be usable and within `fresh.max_age_us` of `t`), or the nearest sample when `t` is
    /// outside the held span but within `fresh.max_age_us` of it. No extrapolation.
    pub fn at(&self, t: i64, fresh: &Freshness) -> Result<Inclinations, FaultReason> {
        let (first, last) = match (self.samples.front(), self.samples.back()) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(FaultReason::NoAngles),
        };
        let age = |s: &AngleSample| (t - s.utime).abs() / 1000;
        let single = |s: &AngleSample| {
            if !fresh.is_fresh(s.utime, t) {
                Err(FaultReason::StaleAngles { age_ms: age(s) })
            } else if !s.usable {
                Err(FaultReason::SensorStatus)
            } else {
                Ok(s.inclinations)
            }
        };
        if t >= last.utime {
            return single(last);
        }
        if t <= first.utime {
            return single(first);
        }
        let i = self.samples.partition_point(|x| x.utime <= t);
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        if !fresh.is_fresh(a.utime, t) || !fresh.is_fresh(t, b.utime) {
            return Err(FaultReason::StaleAngles {
                age_ms: age(a).max(age(b)),
            });
        }
        if !a.usable || !b.usable {
            return Err(FaultReason::SensorStatus);
        }
        let w = (t - a.utime) as f64 / (b.utime - a.utime) as f64;
        let lerp = |x: f64, y: f64| x + (y - x) * w;
        let (x, y) = (&a.inclinations, &b.inclinations);
        Ok(Inclinations {
            boom: lerp(x.boom, y.boom),
            bucket: lerp(x.bucket, y.bucket),
            chassis_pitch: lerp(x.chassis_pitch, y.chassis_pitch),
            chassis_roll: lerp(x.chassis_roll, y.chassis_roll),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lhd_pointcloud::synthetic::{Frame, Hit, Lidar, Scene, SceneBox};
    use lhd_pointcloud::{reference, voxel_grid};
    use nalgebra::Vector3;

    fn detector(mode: Mode, refine: bool) -> TunnelDetector {
        TunnelDetector::new(TunnelConfig {
            mode,
            distance: DistanceConfig {
                refine,
                ..DistanceConfig::default()
            },
            ..TunnelConfig::default()
        })
        .unwrap()
    }

    fn frame(scene: &Scene, lidar: &Lidar) -> Frame {
        scene.scan(lidar, 11)
    }

    fn prediction(b: &SceneBox) -> Prediction {
        let bucket = Obb::new(&b.pose, b.half);
        Prediction {
            bucket,
            machine: Vec::new(),
            tooth_tip_base: None,
            bucket_vertices: bucket.vertices().to_vec(),
        }
    }

    /// Per voxel of the detector's grid: true when most of its points hit the bucket (box 0).
    fn bucket_truth(cfg: &TunnelConfig, f: &Frame) -> Vec<bool> {
        let kept: Vec<(Point, Hit)> = f
            .points
            .iter()
            .zip(&f.hits)
            .filter(|(p, _)| lhd_pointcloud::dist2(p, &[0.0; 3]) < cfg.max_range * cfg.max_range)
            .map(|(p, h)| (*p, *h))
            .collect();
        let pts: Vec<Point> = kept.iter().map(|k| k.0).collect();
        let g = voxel_grid(&pts, cfg.voxel_leaf).unwrap();
        let mut votes = vec![(0usize, 0usize); g.len()];
        for (i, &v) in g.voxel_of_point.iter().enumerate() {
            let e = &mut votes[v as usize];
            if kept[i].1 == Hit::Box(0) {
                e.0 += 1;
            }
            e.1 += 1;
        }
        votes.iter().map(|&(b, n)| 2 * b > n).collect()
    }

    /// (share of bucket-labelled voxels that are truly bucket, share of true bucket voxels found).
    fn bucket_precision_recall(r: &TunnelResult, truth: &[bool]) -> (f64, f64) {
        assert_eq!(r.roles.len(), truth.len());
        let labelled = r.roles.iter().filter(|&&x| x == Role::Bucket).count();
        let hits = r
            .roles
            .iter()
            .zip(truth)
            .filter(|&(&x, &t)| x == Role::Bucket && t)
            .count();
        let real = truth.iter().filter(|&&t| t).count();
        (
            hits as f64 / labelled.max(1) as f64,
            hits as f64 / real.max(1) as f64,
        )
    }

    #[test]
    fn paper_mode_is_right_at_half_and_fifth_metre_gaps() {
        for (gap, want) in [
            (0.5, None),
            (0.2, Some(State::Warning)),
            (0.8, Some(State::Clear)),
        ] {
            let d = detector(Mode::Paper, true);
            let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
            let r = d.judge(&f.points, BucketPose::NotUsed);
            assert_ne!(r.state, State::Fault, "gap {gap}: {:?}", r.fault);
            assert!(
                (r.clearance - gap).abs() < 0.03,
                "gap {gap}: clearance {}",
                r.clearance
            );
            if let Some(s) = want {
                assert_eq!(r.state, s, "gap {gap}");
            }
            let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
            assert!(
                precision > 0.99 && recall > 0.95,
                "gap {gap}: {precision} {recall}"
            );
        }
    }

    #[test]
    fn refinement_removes_the_voxel_centroid_bias() {
        // paper-notes.md point 1: at 0.13-0.14 m the voxel distance reads above 0.15 m.
        for gap in [0.12, 0.13, 0.14] {
            let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
            let raw = detector(Mode::Paper, false).judge(&f.points, BucketPose::NotUsed);
            let refined = detector(Mode::Paper, true).judge(&f.points, BucketPose::NotUsed);
            assert!(
                raw.voxel_clearance > gap + 0.01,
                "gap {gap}: voxel clearance {} shows no bias",
                raw.voxel_clearance
            );
            assert!(
                (refined.clearance - gap).abs() < 0.03 && refined.clearance < raw.clearance,
                "gap {gap}: refined {} raw {}",
                refined.clearance,
                raw.clearance
            );
            assert_eq!(
                refined.state,
                State::Collision,
                "gap {gap}: {}",
                refined.clearance
            );
        }
    }

    #[test]
    fn refined_clearance_is_the_exact_minimum_over_original_points() {
        let lidar = Lidar {
            columns: 160,
            rows: 80,
            ..Lidar::default()
        };
        for gap in [0.05, 0.3, 0.6] {
            let d = detector(Mode::Kinematic, true);
            let scene = Scene::drift_with_bucket(gap);
            let f = frame(&scene, &lidar);
            let r = d.judge(
                &f.points,
                BucketPose::Predicted(&prediction(&scene.boxes[0])),
            );
            assert_ne!(r.state, State::Fault, "{:?}", r.fault);
            let kept = lhd_pointcloud::range_filter(&f.points, d.config().max_range).unwrap();
            let g = voxel_grid(&kept.points, d.config().voxel_leaf).unwrap();
            let of = |role: Role| -> Vec<Point> {
                kept.points
                    .iter()
                    .zip(&g.voxel_of_point)
                    .filter(|(_, v)| r.roles[**v as usize] == role)
                    .map(|(p, _)| *p)
                    .collect()
            };
            let (want, _, _) =
                reference::closest_pair(&of(Role::Bucket), &of(Role::Environment)).unwrap();
            assert!(r.clearance <= r.observed_clearance);
            assert!(
                (r.observed_clearance - want).abs() < 1e-12,
                "gap {gap}: {} vs {want}",
                r.observed_clearance
            );
        }
    }

    #[test]
    fn judging_the_wire_arrays_is_judging_the_points() {
        let scene = Scene::drift_with_bucket(0.2);
        let f = frame(&scene, &Lidar::default());
        let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
            f.points.iter().map(|p| p[0]).collect(),
            f.points.iter().map(|p| p[1]).collect(),
            f.points.iter().map(|p| p[2]).collect(),
        );
        let pred = prediction(&scene.boxes[0]);
        for (mode, pose) in [
            (Mode::Paper, BucketPose::NotUsed),
            (Mode::Kinematic, BucketPose::Predicted(&pred)),
        ] {
            let d = detector(mode, true);
            let mut a = d.judge(&f.points, pose);
            let mut b = d.judge_xyz(&x, &y, &z, pose);
            assert_ne!(a.state, State::Fault, "{:?}", a.fault);
            (a.times, b.times) = (StageTimes::default(), StageTimes::default());
            // (Debug text: a NaN clearance, as paper mode's model clearance, equals itself.)
            assert!(
                format!("{a:?}") == format!("{b:?}"),
                "{mode:?}: results differ"
            );
            // Arrays of different lengths are FAULT, never a guess.
            let r = d.judge_xyz(&x, &y[1..], &z, pose);
            assert_eq!(r.state, State::Fault);
            assert!(r.fault.unwrap().to_string().contains("differ in length"));
        }
    }

    #[test]
    fn model_clearance_is_the_exact_minimum_over_original_points() {
        // The model distance skips voxels by their centroids and radii: it must still be the
        // minimum of the hull distance over every original point of the environment.
        let lidar = Lidar {
            columns: 160,
            rows: 80,
            ..Lidar::default()
        };
        for gap in [0.05, 0.3, 0.6, 0.9] {
            let d = detector(Mode::Kinematic, true);
            let scene = Scene::drift_with_bucket(gap);
            let f = frame(&scene, &lidar);
            let pred = prediction(&scene.boxes[0]);
            let r = d.judge(&f.points, BucketPose::Predicted(&pred));
            assert_ne!(r.state, State::Fault, "{:?}", r.fault);
            let kept = lhd_pointcloud::range_filter(&f.points, d.config().max_range).unwrap();
            let g = voxel_grid(&kept.points, d.config().voxel_leaf).unwrap();
            let hull =
                parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&pred.bucket_vertices)
                    .unwrap();
            let hd = crate::shadow::HullDistance::new(&hull);
            let want = kept
                .points
                .iter()
                .zip(&g.voxel_of_point)
                .filter(|(_, v)| r.roles[**v as usize] == Role::Environment)
                .map(|(p, _)| hd.distance(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
                .fold(f64::INFINITY, f64::min);
            assert!(want.is_finite() && want > 0.0, "gap {gap}: {want}");
            assert_eq!(r.model_clearance, want, "gap {gap}");
        }
    }

    #[test]
    fn paper_mode_merges_the_bucket_into_the_tunnel_below_five_centimetres() {
        let d = detector(Mode::Paper, true);
        for gap in [0.02, 0.03] {
            let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
            let r = d.judge(&f.points, BucketPose::NotUsed);
            let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
            // What happens: the bucket joins the tunnel's cluster, and the "second largest
            // cluster" is a fragment elsewhere (or there is none: FAULT). Either way, the paper's
            // bucket segment is not the bucket.
            assert!(
                r.state == State::Fault || recall < 0.1,
                "gap {gap}: {:?} sizes {:?} precision {precision} recall {recall}",
                r.state,
                r.counts.largest
            );
        }
    }

    #[test]
    fn kinematic_mode_is_right_down_to_contact() {
        let d = detector(Mode::Kinematic, true);
        for (gap, want) in [
            (0.0, State::Collision),
            (0.02, State::Collision),
            (0.05, State::Collision),
            (0.1, State::Collision),
            (0.25, State::Warning),
            (0.8, State::Clear),
        ] {
            let scene = Scene::drift_with_bucket(gap);
            let f = frame(&scene, &Lidar::default());
            let r = d.judge(
                &f.points,
                BucketPose::Predicted(&prediction(&scene.boxes[0])),
            );
            assert_eq!(
                r.state, want,
                "gap {gap}: clearance {} {:?}",
                r.clearance, r.fault
            );
            // Beyond the bucket margin plus a voxel, the clearance is the true one: the gap, or
            // the floor 0.7 m under the bucket (hidden behind the bucket from the LiDAR, but
            // the model's distance sees the floor around it).
            if gap >= 0.15 {
                let measured = r.observed_clearance.min(r.model_clearance);
                assert!(
                    (measured - gap.min(0.7)).abs() < 0.03,
                    "gap {gap}: {measured}"
                );
                // The wall beside the bucket (or the floor under it) is hidden behind it; its
                // plane, continued, is at the true distance, reported minus the margin and at
                // most the allowance for carrying a surface that rough that far into the shadow.
                if let Some(h) = r.hidden {
                    let sh = d.config().shadow;
                    let most = sh.roughness_allowance(h.roughness, h.carried);
                    let below = gap.min(0.7) - sh.margin - h.clearance;
                    assert!(
                        below > -0.01 && below < most + 0.01,
                        "gap {gap}: hidden {h:?}"
                    );
                }
                assert!(r.clearance <= measured);
            } else {
                assert!(r.clearance < d.config().thresholds.collision, "gap {gap}");
            }
            let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
            assert!(
                recall > 0.95 && (gap < 0.1 || precision > 0.95),
                "gap {gap}: {precision} {recall}"
            );
        }
    }

    #[test]
    fn kinematic_mode_removes_the_machine_and_faults_without_a_bucket() {
        let d = detector(Mode::Kinematic, true);
        let mut scene = Scene::drift_with_bucket(0.3);
        // The front frame's top under the LiDAR and a boom arm, both in view.
        let chassis = SceneBox::aabb([-0.6, -1.5, -2.1], [2.3, 1.5, -0.6]);
        let arm = SceneBox::aabb([2.0, 0.85, -1.0], [3.7, 1.15, -0.65]);
        scene.boxes.push(chassis);
        scene.boxes.push(arm);
        let f = frame(&scene, &Lidar::default());
        let mut p = prediction(&scene.boxes[0]);
        p.machine = vec![
            Obb::new(&chassis.pose, chassis.half),
            Obb::new(&arm.pose, arm.half),
        ];
        let r = d.judge(&f.points, BucketPose::Predicted(&p));
        assert!(r.counts.machine > 100, "{:?}", r.counts);
        let measured = r.observed_clearance.min(r.model_clearance);
        assert!((measured - 0.3).abs() < 0.03, "{measured}");
        // The wall beside the bucket is hidden: its continuation, minus the margin and the
        // allowance for how far a surface that rough is carried, is reported.
        let sh = d.config().shadow;
        let most = sh.margin
            + r.hidden
                .map_or(0.0, |h| sh.roughness_allowance(h.roughness, h.carried));
        assert!(
            r.clearance > 0.3 - most - 0.02 && r.clearance <= measured,
            "{}",
            r.clearance
        );
        // Without the machine boxes the arm (0.35 m from the bucket) becomes environment.
        let bare = d.judge(
            &f.points,
            BucketPose::Predicted(&prediction(&scene.boxes[0])),
        );
        assert!(bare.clearance < 0.3, "{}", bare.clearance);

        // Predicted bucket 10 m ahead of where it is (out of range): not seen.
        let mut wrong = prediction(&scene.boxes[0]);
        wrong.bucket.centre.x += 10.0;
        let r = d.judge(&f.points, BucketPose::Predicted(&wrong));
        assert_eq!(r.state, State::Fault);
        assert!(
            matches!(r.fault, Some(FaultReason::BucketNotSeen { .. })),
            "{:?}",
            r.fault
        );
        assert!(r.clearance.is_nan());

        let stale = FaultReason::StaleAngles { age_ms: 400 };
        let r = d.judge(&f.points, BucketPose::Unavailable(&stale));
        assert_eq!((r.state, r.fault), (State::Fault, Some(stale)));
        assert_eq!(
            d.judge(&f.points, BucketPose::NotUsed).fault,
            Some(FaultReason::NoAngles)
        );
    }

    #[test]
    fn too_few_points_or_clusters_is_fault_and_nan_is_counted() {
        let d = detector(Mode::Paper, true);
        let mut pts = vec![[f32::NAN, 0.0, 0.0]; 50];
        pts.extend((0..100).map(|i| [1.0, i as f32 * 0.01, 0.0]));
        let r = d.judge(&pts, BucketPose::NotUsed);
        assert_eq!(r.state, State::Fault);
        assert_eq!(
            r.fault,
            Some(FaultReason::TooFewPoints {
                in_range: 100,
                min: 200
            })
        );
        assert_eq!(
            (r.counts.raw, r.counts.non_finite, r.counts.in_range),
            (150, 50, 100)
        );
        // One plane: one cluster, no bucket.
        let plane: Vec<Point> = (0..2500)
            .map(|i| {
                [
                    2.05,
                    (i % 50) as f32 * 0.05 - 1.175,
                    (i / 50) as f32 * 0.05 - 1.175,
                ]
            })
            .collect();
        let r = d.judge(&plane, BucketPose::NotUsed);
        assert_eq!(
            r.fault,
            Some(FaultReason::TooFewClusters { clusters: 1 }),
            "{:?} {}",
            r.counts,
            r.clearance
        );
        assert_eq!(d.judge(&[], BucketPose::NotUsed).state, State::Fault);
    }

    #[test]
    fn config_is_validated() {
        let ok = TunnelConfig::default();
        assert!(ok.validate().is_ok());
        let mut c = ok;
        c.kinematic.bucket_margin = 0.2;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::BucketMargin { .. })
        ));
        let mut c = ok;
        c.distance.refine_below = 0.6;
        assert!(matches!(c.validate(), Err(ConfigError::RefineBelow { .. })));
        let mut c = ok;
        c.voxel_leaf = 0.0;
        assert!(c.validate().is_err());
        let mut c = ok;
        c.dbscan.min_pts = 0;
        assert!(c.validate().is_err());
        let mut c = ok;
        c.thresholds.warning = 0.1;
        assert!(c.validate().is_err());
    }

    #[test]
    fn machine_model_puts_the_bucket_ahead_of_the_lidar() {
        // The shared default geometry (config/machine.toml).
        let device = WorkingDevice::new(crate::truck::tests::device_cfg()).unwrap();
        let m = MachineModel {
            device,
            t_bl: Isometry3::translation(-2.0, 0.0, 2.6),
            chassis: vec![
                Obb::from_min_max(Point3::new(-2.6, -1.5, 0.5), Point3::new(0.3, 1.5, 2.0)),
                Obb::from_min_max(Point3::new(-7.0, -1.5, 0.5), Point3::new(-2.6, 1.5, 2.3)),
            ],
        };
        // Boom level, bucket level: the hinge is at B (3.2, 0, 1.9), i.e. L (5.2, 0, -0.7).
        let q = lhd_kinematics::JointAngles {
            boom: 0.0,
            bucket: 0.0,
        };
        let incl = m.device.inclinations(&q, 0.0, 0.0);
        let p = m.predict(&incl).unwrap();
        let v = p.bucket.vertices();
        let (xmin, xmax) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.x), a.1.max(p.x))
        });
        let (ymin, ymax) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.y), a.1.max(p.y))
        });
        assert!(
            (xmin - 5.05).abs() < 0.01 && xmax > 6.75 && xmax < 7.0,
            "{xmin} {xmax}"
        );
        assert!((ymin + 1.5).abs() < 1e-9 && (ymax - 1.5).abs() < 1e-9);
        let hinge = Point3::new(5.2, 0.0, -0.7);
        assert!(
            p.bucket
                .contains_point(&(hinge + Vector3::new(0.1, 0.0, 0.0)), 0.0)
        );
        // Two boom arms and two chassis boxes; the front frame lies under the LiDAR.
        assert_eq!(p.machine.len(), 4);
        assert!(
            p.machine
                .iter()
                .any(|b| b.contains_point(&Point3::new(1.0, 0.0, -1.0), 0.0))
        );
    }

    fn sample(utime: i64, boom: f64, usable: bool) -> AngleSample {
        AngleSample {
            utime,
            inclinations: Inclinations {
                boom,
                bucket: -boom,
                chassis_pitch: 0.0,
                chassis_roll: 0.0,
            },
            usable,
        }
    }

    #[test]
    fn angles_are_interpolated_to_the_frame_time_and_checked() {
        let fresh = Freshness { max_age_us: 60_000 };
        let mut h = AngleHistory::new(8);
        assert_eq!(h.at(0, &fresh), Err(FaultReason::NoAngles));
        h.push(sample(1_000_000, 0.1, true));
        h.push(sample(1_040_000, 0.3, true)); // out of order is fine
        h.push(sample(1_020_000, 0.2, true));
        let a = h.at(1_030_000, &fresh).unwrap();
        assert!((a.boom - 0.25).abs() < 1e-12 && (a.bucket + 0.25).abs() < 1e-12);
        // After the newest: the newest, while fresh; then stale.
        assert!((h.at(1_090_000, &fresh).unwrap().boom - 0.3).abs() < 1e-12);
        assert!(matches!(
            h.at(1_200_000, &fresh),
            Err(FaultReason::StaleAngles { .. })
        ));
        // A failed sensor around the frame time.
        h.push(sample(1_060_000, 0.4, false));
        assert_eq!(h.at(1_050_000, &fresh), Err(FaultReason::SensorStatus));
        // A gap between samples longer than allowed.
        let mut g = AngleHistory::new(8);
        g.push(sample(0, 0.0, true));
        g.push(sample(500_000, 0.0, true));
        assert!(matches!(
            g.at(250_000, &fresh),
            Err(FaultReason::StaleAngles { .. })
        ));
        // Capacity.
        for i in 0..20 {
            g.push(sample(1_000_000 + i, 0.0, true));
        }
        assert_eq!(g.len(), 8);
    }
}
