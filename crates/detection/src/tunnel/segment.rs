//! Telling bucket, machine and environment voxels apart: the paper's two largest clusters, or
//! the volumes predicted from the kinematics.

use lhd_pointcloud::{NOISE, Point};
use nalgebra::Point3;

use super::detector::TunnelDetector;
use super::machine::Prediction;
use super::result::Role;
use crate::fault::FaultReason;

impl TunnelDetector {
    pub(super) fn segment_kinematic(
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

/// Paper mode: cluster 0 (largest) = tunnel, cluster 1 = bucket.
pub(super) fn segment_paper(
    clusters: &lhd_pointcloud::Clustering,
) -> Result<Vec<Role>, FaultReason> {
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
