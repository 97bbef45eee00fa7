//! Why a detector says FAULT.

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
