//! Default channel names of the system.

/// Raw LiDAR scans (`point_cloud_t`).
pub const LIDAR_POINTS: &str = "LIDAR_POINTS";
/// Inclinometer samples (`inclination_t`).
pub const LHD_ANGLES: &str = "LHD_ANGLES";
/// The truck's pose (`truck_pose_t`, in the world or the LHD base frame).
pub const TRUCK_POSE: &str = "TRUCK_POSE";
/// The LHD's own pose in the world (`lhd_pose_t`).
pub const LHD_POSE: &str = "LHD_POSE";
/// The simulator's ground truth (`sim_truth_t`).
pub const SIM_TRUTH: &str = "SIM_TRUTH";
/// The tunnel detector's verdicts (`collision_status_t`).
pub const TUNNEL_COLLISION: &str = "TUNNEL_COLLISION";
/// The truck detector's verdicts (`collision_status_t`).
pub const TRUCK_COLLISION: &str = "TRUCK_COLLISION";
/// The tunnel detector's labelled cloud (`point_cloud_t`).
pub const TUNNEL_LABELS: &str = "TUNNEL_LABELS";

/// The heartbeat channel of a program: `HEARTBEAT_` and the program name upper-cased with
/// `-` replaced by `_` (`tunnel-detector` -> `HEARTBEAT_TUNNEL_DETECTOR`).
pub fn heartbeat(program: &str) -> String {
    let mut s = String::with_capacity(10 + program.len());
    s.push_str("HEARTBEAT_");
    s.extend(program.chars().map(|c| {
        if c == '-' {
            '_'
        } else {
            c.to_ascii_uppercase()
        }
    }));
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn heartbeat_channel_names() {
        assert_eq!(
            super::heartbeat("tunnel-detector"),
            "HEARTBEAT_TUNNEL_DETECTOR"
        );
        assert_eq!(super::heartbeat("sim"), "HEARTBEAT_SIM");
    }
}
