//! The tunnel detector's configuration (`[tunnel]` of `config/tunnel-detector.toml`).

use lhd_pointcloud::DbscanParams;
use serde::Deserialize;

use crate::shadow::ShadowConfig;
use crate::state::{Thresholds, ThresholdsError};

/// How bucket and environment points are told apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Largest cluster = tunnel, second largest = bucket (the paper).
    Paper,
    /// Bucket volume predicted from the inclinometers and the machine model.
    Kinematic,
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
