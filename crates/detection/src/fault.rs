//! Why a detector says FAULT: one enum for both detectors, each reason typed.
//!
//! Its `Display` text is what `collision_status_t.fault_reason` carries.

use lhd_geometry::GeometryError;
use lhd_kinematics::KinematicsError;

use crate::admission::Rejection;
use crate::inputs::{Inclinometer, SensorStatus, Stream};

/// Why a verdict is FAULT: the detector does not know.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultReason {
    /// A LiDAR sent no frame for longer than its stale limit.
    #[error("no LiDAR frame from {sensor} for {age_ms} ms")]
    NoFrame {
        /// The sensor's id.
        sensor: String,
        /// Time since its last frame (or since the detector started).
        age_ms: i64,
    },
    /// A message on an input stream could not be decoded.
    #[error("undecodable {} message: {error}", stream.name())]
    Undecodable {
        /// Which stream.
        stream: Stream,
        /// The decoder's error.
        error: String,
    },
    /// A frame whose time stamp could not be used.
    #[error("frame from {sensor} rejected: {why}")]
    FrameRejected {
        /// The sensor's id.
        sensor: String,
        /// Why.
        why: Rejection,
    },
    /// A frame from a sensor the machine description does not list.
    #[error("frame from unknown LiDAR {sensor:?} (not in the machine description's [[lidars]])")]
    UnknownLidar {
        /// The id it carried.
        sensor: String,
    },
    /// No inclinometer sample has arrived yet.
    #[error("no inclination samples")]
    NoAngles,
    /// The inclinometer samples around the time needed are too old (or too far apart).
    #[error("inclinations stale: {age_ms} ms from the time judged, limit {limit_ms} ms")]
    StaleAngles {
        /// Distance in time from the instant judged to the sample used.
        age_ms: i64,
        /// The limit.
        limit_ms: i64,
    },
    /// An inclinometer reported a status that may not be used.
    #[error("{} status {}", sensor.name(), status.describe("DEGRADED"))]
    SensorStatus {
        /// Which sensor.
        sensor: Inclinometer,
        /// What it said.
        status: SensorStatus,
    },
    /// The inclinations have no valid joint solution (or a tilt beyond the limit).
    #[error("kinematics: {0}")]
    Kinematics(#[from] KinematicsError),
    /// No truck pose has arrived yet.
    #[error("no truck pose received")]
    NoTruckPose,
    /// The latest truck pose is too old.
    #[error("truck pose stale: age {age_ms} ms, limit {limit_ms} ms")]
    StaleTruckPose {
        /// Its age.
        age_ms: i64,
        /// The limit.
        limit_ms: i64,
    },
    /// The truck pose's estimator reported a status that may not be used.
    #[error("truck pose status {}", .0.describe("UNCERTAIN"))]
    TruckPoseStatus(SensorStatus),
    /// No pose of the LHD itself has arrived, and the truck pose needs it.
    #[error("no LHD pose received (needed to place a truck pose given in the world frame)")]
    NoLhdPose,
    /// The LHD's poses around the time needed are too old.
    #[error("LHD pose stale: {age_ms} ms from the time judged, limit {limit_ms} ms")]
    StaleLhdPose {
        /// Distance in time from the instant judged to the pose used.
        age_ms: i64,
        /// The limit.
        limit_ms: i64,
    },
    /// The LHD pose's estimator reported a status that may not be used.
    #[error("LHD pose status {}", .0.describe("UNCERTAIN"))]
    LhdPoseStatus(SensorStatus),
    /// Too few LiDAR points in range (blinded or broken sensor).
    #[error("too few points in range: {in_range} < {min}")]
    TooFewPoints {
        /// Points in range.
        in_range: usize,
        /// The minimum.
        min: usize,
    },
    /// A point-cloud stage rejected the input (voxel or DBSCAN error).
    #[error("point cloud stage failed: {0}")]
    Stage(String),
    /// Paper mode: fewer than two clusters.
    #[error("segmentation failed: {clusters} cluster(s), need tunnel and bucket")]
    TooFewClusters {
        /// Clusters found.
        clusters: usize,
    },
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
    /// The inclinations allowed no joint-angle solution to judge.
    #[error("no joint-angle solution")]
    NoJointSolution,
    /// An exact distance query failed (degenerate shapes).
    #[error("exact distance failed: {0}")]
    Geometry(#[from] GeometryError),
}
