//! What the detectors take in, as plain values: inclinometer samples, poses and point clouds,
//! each with the time stamp its sender gave it. One type per concept for both detectors.

use lhd_kinematics::Inclinations;
use nalgebra::Isometry3;

/// A sensor's self-reported status (`inclination_t::STATUS_*`, `truck_pose_t::STATUS_*`,
/// `lhd_pose_t::STATUS_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorStatus {
    /// Good.
    Ok,
    /// Usable, out of spec (inclinometer DEGRADED, pose UNCERTAIN).
    Degraded,
    /// Do not use (FAILED, LOST).
    Failed,
    /// Silent.
    NoData,
    /// A value this program does not know.
    Unknown(i8),
}

impl SensorStatus {
    /// Whether a reading with this status may be used; `accept_degraded` admits
    /// [`SensorStatus::Degraded`].
    pub fn usable(self, accept_degraded: bool) -> bool {
        match self {
            SensorStatus::Ok => true,
            SensorStatus::Degraded => accept_degraded,
            SensorStatus::Failed | SensorStatus::NoData | SensorStatus::Unknown(_) => false,
        }
    }

    /// The name people read (`DEGRADED`, `unknown (7)`, ...); `degraded` names the usable but
    /// out-of-spec status of this kind of sensor (`DEGRADED`, `UNCERTAIN`).
    pub fn describe(self, degraded: &str) -> String {
        match self {
            SensorStatus::Ok => "OK".into(),
            SensorStatus::Degraded => degraded.into(),
            SensorStatus::Failed => "FAILED".into(),
            SensorStatus::NoData => "NO_DATA".into(),
            SensorStatus::Unknown(v) => format!("unknown ({v})"),
        }
    }
}

/// Which inclinometer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inclinometer {
    /// On the boom.
    Boom,
    /// On the bucket.
    Bucket,
    /// On the front frame (pitch and roll).
    Chassis,
}

impl Inclinometer {
    /// A short name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Inclinometer::Boom => "boom inclinometer",
            Inclinometer::Bucket => "bucket inclinometer",
            Inclinometer::Chassis => "chassis inclinometer",
        }
    }
}

/// One inclinometer sample (`inclination_t`): what the sensors read, offsets included.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleSample {
    /// Sample time, microseconds (the sender's clock).
    pub utime: i64,
    /// The four inclinations.
    pub inclinations: Inclinations,
    /// Boom sensor status.
    pub boom_status: SensorStatus,
    /// Bucket sensor status.
    pub bucket_status: SensorStatus,
    /// Chassis sensor status.
    pub chassis_status: SensorStatus,
}

impl AngleSample {
    /// A sample whose three sensors report OK.
    pub fn ok(utime: i64, inclinations: Inclinations) -> Self {
        AngleSample {
            utime,
            inclinations,
            boom_status: SensorStatus::Ok,
            bucket_status: SensorStatus::Ok,
            chassis_status: SensorStatus::Ok,
        }
    }

    /// The first sensor whose status may not be used, with that status.
    pub fn unusable_sensor(&self, accept_degraded: bool) -> Option<(Inclinometer, SensorStatus)> {
        [
            (Inclinometer::Boom, self.boom_status),
            (Inclinometer::Bucket, self.bucket_status),
            (Inclinometer::Chassis, self.chassis_status),
        ]
        .into_iter()
        .find(|(_, s)| !s.usable(accept_degraded))
    }

    /// True when every inclination is finite.
    pub fn is_finite(&self) -> bool {
        let i = &self.inclinations;
        [i.boom, i.bucket, i.chassis_pitch, i.chassis_roll]
            .iter()
            .all(|v| v.is_finite())
    }
}

/// In which frame a truck pose is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFrame {
    /// `T_WT`: the truck in the world (a frame that does not move with the LHD). The detector
    /// needs the LHD's own pose (`T_WB`) to use it.
    World,
    /// `T_BT`: the truck in the LHD base frame at the pose's time stamp. When the LHD's pose
    /// is known, the detector carries the LHD's motion since then forward.
    Base,
}

/// One pose estimate (`truck_pose_t`, `lhd_pose_t`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Estimate time, microseconds (the sender's clock).
    pub utime: i64,
    /// The pose (`T_WT` or `T_BT` for the truck, `T_WB` for the LHD).
    pub pose: Isometry3<f64>,
    /// The estimator's status.
    pub status: SensorStatus,
}

impl PoseSample {
    /// True when translation and rotation are finite.
    pub fn is_finite(&self) -> bool {
        self.pose.translation.vector.iter().all(|v| v.is_finite())
            && self.pose.rotation.coords.iter().all(|v| v.is_finite())
    }
}

/// A truck pose and the frame it is given in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruckPoseSample {
    /// The estimate.
    pub sample: PoseSample,
    /// Its frame.
    pub frame: PoseFrame,
}

/// One LiDAR scan (`point_cloud_t`): the points in the frame of the sensor `sensor`, one array
/// per coordinate (the wire's layout), stamped with the scan's capture time in that sensor's
/// clock.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cloud {
    /// The sensor's id (`point_cloud_t.frame`), one of `config/machine.toml`'s `[[lidars]]`.
    pub sensor: String,
    /// Capture time, microseconds (the sensor's clock).
    pub utime: i64,
    /// The sender's scan counter.
    pub seq: i64,
    /// x coordinates, metres.
    pub x: Vec<f32>,
    /// y coordinates, metres.
    pub y: Vec<f32>,
    /// z coordinates, metres.
    pub z: Vec<f32>,
}

/// The input streams of the detectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stream {
    /// Point clouds (any LiDAR).
    Clouds,
    /// Inclinometer samples.
    Angles,
    /// Truck poses.
    TruckPose,
    /// The LHD's own pose.
    LhdPose,
}

impl Stream {
    /// The name used in counters and messages.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Clouds => "clouds",
            Stream::Angles => "angles",
            Stream::TruckPose => "truck_pose",
            Stream::LhdPose => "lhd_pose",
        }
    }
}
