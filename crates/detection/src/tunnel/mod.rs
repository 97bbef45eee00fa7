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

mod config;
mod detector;
mod machine;
mod model_distance;
mod result;
mod segment;
#[cfg(test)]
mod tests;

pub use crate::fault::FaultReason;
pub use config::{ConfigError, DistanceConfig, KinematicConfig, Mode, TunnelConfig};
pub use detector::TunnelDetector;
pub use machine::{BucketPose, LidarMount, MachineError, MachineModel, Prediction};
pub use result::{Basis, Role, StageCounts, StageTimes, TunnelResult};
