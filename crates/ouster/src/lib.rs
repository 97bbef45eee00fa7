//! Ouster LiDAR packets to point clouds, as the sensor's firmware user manual ("Lidar Data
//! Format", "Lidar Range to XYZ") specifies them.
//!
//! Pure: bytes in, points out. Nothing here reads a file, a socket or a clock; the
//! `ouster-publisher` program does, and hands this crate the metadata JSON's text and each UDP
//! payload with the host time it arrived.
//!
//! - [`metadata`]: the sensor's metadata JSON (both the flat layout of firmware 2.0-2.3 and the
//!   nested one of later firmware) -> [`SensorInfo`];
//! - [`profile`]: the lidar packet profiles (`LEGACY`, `RNG19_RFL8_SIG16_NIR16_DUAL`,
//!   `RNG19_RFL8_SIG16_NIR16`, `RNG15_RFL8_NIR8`) and their byte layouts;
//! - [`packet`]: one lidar packet, checked, as columns of pixels;
//! - [`xyz`]: the range -> xyz look-up table (beam angles, beam-to-lidar and lidar-to-sensor
//!   transforms), points in the sensor frame in metres;
//! - [`frame`]: whole frames from packets (frame-id boundaries, lost, late, duplicated and
//!   out-of-order columns), with counters.
//!
//! # Example
//! ```
//! use lhd_ouster::{FrameAssembler, AssemblerConfig, SensorInfo};
//! # let json = lhd_ouster::metadata::example_json();
//! let info = SensorInfo::from_json(&json).unwrap();
//! let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
//! // For every UDP payload from the sensor's lidar port:
//! let frames = asm.push_packet(&[0u8; 10], 0); // garbage: counted, no frame
//! assert!(frames.is_empty());
//! assert_eq!(asm.stats().bad_packets, 1);
//! ```
#![warn(missing_docs)]

pub mod frame;
pub mod metadata;
pub mod packet;
pub mod profile;
pub mod xyz;

pub use frame::{
    AssemblerConfig, AssemblerError, AssemblerStats, Frame, FrameAssembler, IntensityField,
    TimeSource,
};
pub use metadata::{MetadataError, SensorInfo};
pub use packet::{LidarPacket, PacketError};
pub use profile::{PacketLayout, Profile};
pub use xyz::XyzLut;
