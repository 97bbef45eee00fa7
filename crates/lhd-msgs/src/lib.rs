//! The Rust types of the LCM messages in `lcmtypes/` (package `lhd`), generated at build time
//! by our `lcm-gen` back end, with the fingerprints and encoding of upstream `lcm-gen`.
//!
//! Every type is in the module of its package and re-exported here:
//! `lhd_msgs::lhd::PointCloud` is `lhd_msgs::PointCloud`. Each implements
//! [`lcm_codec::Message`]:
//!
//! ```
//! use lcm_codec::Message;
//! use lhd_msgs::PointCloud;
//!
//! let cloud = PointCloud {
//!     frame: "lidar".into(),
//!     num_points: 2,
//!     x: vec![1.0, 2.0],
//!     y: vec![0.0, 0.5],
//!     z: vec![-1.0, 0.0],
//!     ..PointCloud::default()
//! };
//! let bytes = cloud.encode().unwrap();
//! assert_eq!(PointCloud::decode(&bytes).unwrap(), cloud);
//!
//! // A length member that disagrees with its array cannot produce a message.
//! let bad = PointCloud { num_points: 3, ..cloud };
//! assert!(bad.encode().is_err());
//! ```
#![warn(missing_docs)]

include!(concat!(env!("OUT_DIR"), "/lhd_msgs.rs"));

pub mod channels;

/// The conformance corpus (`crates/lcm-gen/tests/corpus`), for the tests only.
#[cfg(test)]
#[allow(missing_docs, unreachable_pub, dead_code)]
pub(crate) mod corpus {
    include!(concat!(env!("OUT_DIR"), "/corpus.rs"));
}

#[cfg(test)]
mod bindings;
#[cfg(test)]
mod conformance;
#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod java;
#[cfg(test)]
mod spy;

/// The LCM type name (`lhd.point_cloud_t`) of the type with this fingerprint, if it is one of
/// ours. The log tools use it to name the type of each channel.
pub fn type_name_for_fingerprint(fingerprint: u64) -> Option<&'static str> {
    TYPES
        .iter()
        .find(|(_, fp)| *fp == fingerprint)
        .map(|(name, _)| *name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lcm_codec::Message;

    #[test]
    fn fingerprints_name_our_types() {
        assert_eq!(
            type_name_for_fingerprint(PointCloud::FINGERPRINT),
            Some("lhd.point_cloud_t")
        );
        assert_eq!(
            type_name_for_fingerprint(Heartbeat::FINGERPRINT),
            Some("lhd.heartbeat_t")
        );
        assert_eq!(type_name_for_fingerprint(0), None);
        assert_eq!(TYPES.len(), 7);
    }
}
