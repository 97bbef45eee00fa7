//! Range filter, voxel-grid centroids, exact DBSCAN and nearest-neighbour search for LiDAR frames.
//!
//! Everything here is a pure function of plain slices of points (`[f32; 3]`, metres, in the
//! sensor frame): no I/O, no clocks, no threads. Distances are computed in `f64` from the `f32`
//! coordinates by one function, [`dist2`], which the brute-force references in [`reference`]
//! share, so exactness claims ("the same partition as brute force") hold bit for bit.
//!
//! The pipeline of the paper (Algorithms 1 and 2) is
//! [`range_filter`] -> [`voxel_grid`] -> [`dbscan`] -> [`closest_pair`]; [`naive`] holds the
//! obvious implementation of the same steps as a benchmark baseline, and [`synthetic`] an analytic
//! drift frame for tests and benchmarks.
#![warn(missing_docs)]

mod keys;

pub mod dbscan;
pub mod filter;
pub mod naive;
pub mod nearest;
pub mod reference;
pub mod refine;
pub mod synthetic;
pub mod voxel;

pub use dbscan::{Clustering, DbscanError, DbscanParams, NOISE, dbscan};
pub use filter::{RangeFiltered, range_filter, range_filter_xyz};
pub use nearest::{ClosestPair, NearestIndex, Neighbour, closest_pair};
pub use voxel::{VoxelError, VoxelGrid, voxel_grid};

/// A point in metres (the LiDAR frame unless stated otherwise).
pub type Point = [f32; 3];

/// Squared Euclidean distance between two points, computed in `f64`.
///
/// Every distance comparison in this crate (DBSCAN's `<= eps`, the nearest neighbour, the
/// references) goes through this one function.
///
/// # Example
/// ```
/// assert_eq!(lhd_pointcloud::dist2(&[0.0, 0.0, 0.0], &[3.0, 4.0, 0.0]), 25.0);
/// ```
#[inline]
pub fn dist2(a: &Point, b: &Point) -> f64 {
    let dx = a[0] as f64 - b[0] as f64;
    let dy = a[1] as f64 - b[1] as f64;
    let dz = a[2] as f64 - b[2] as f64;
    dx * dx + dy * dy + dz * dz
}
