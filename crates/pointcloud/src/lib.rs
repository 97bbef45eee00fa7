//! Range filter, voxel-grid centroids, exact DBSCAN and nearest-neighbour search for LiDAR frames.
#![warn(missing_docs)]
