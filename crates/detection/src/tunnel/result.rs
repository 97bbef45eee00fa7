//! What the tunnel detector says about one frame, with what explains it.

use lhd_pointcloud::Point;

use crate::fault::FaultReason;
use crate::shadow::HiddenSurface;
use crate::state::State;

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
