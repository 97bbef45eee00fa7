//! The simulated LiDARs as `lidar-publisher` streams them, and the [`Feed`] after it: each sensor
//! of `config/sim.toml` (`[lidar]`, then every `[[lidars]]`) on its own `channel`, its clouds'
//! `frame` its `id`, at its own rate on the shared epoch-aligned grid (every `k * period`
//! microseconds of the clock), each scan showing the scene at its grid instant, its noise keyed
//! by that instant, and stamped (`utime`) with the instant plus the sensor's clock offset (a
//! sensor whose clock runs late stamps late; it still sends at the instant).
//!
//! [`Feed`]: crate::Feed

use lhd_msgs::PointCloud;
use lhd_sim::Simulation;

use crate::messages;

/// One simulated LiDAR on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LidarStream {
    /// Its index in the simulation ([`Simulation::lidars`]).
    pub index: usize,
    /// Its id, the `frame` of its clouds.
    pub id: String,
    /// The LCM channel of its scans.
    pub channel: String,
    /// Its scan period, whole microseconds (at least 1).
    pub period_us: i64,
    /// Its clock minus the true time, whole microseconds (added to every stamp).
    pub offset_us: i64,
}

impl LidarStream {
    /// Every LiDAR of the simulation, in its order.
    pub fn all(sim: &Simulation) -> Vec<LidarStream> {
        sim.lidars()
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let c = l.config();
                LidarStream {
                    index: i,
                    id: c.id.clone(),
                    channel: c.channel.clone(),
                    period_us: sim.sensor_period_us(i),
                    offset_us: (c.clock_offset_s * 1e6).round() as i64,
                }
            })
            .collect()
    }

    /// The `utime` of its scan of the grid instant `instant` (clock microseconds).
    pub fn utime(&self, instant: i64) -> i64 {
        instant.saturating_add(self.offset_us)
    }

    /// Its scan of the grid instant `instant`, scenario time `t`, as `lidar-publisher` sends it
    /// (with each point's role when `with_roles`).
    pub fn scan(
        &self,
        sim: &Simulation,
        t: f64,
        instant: i64,
        seq: i64,
        with_roles: bool,
    ) -> PointCloud {
        let frame = sim.sensor_frame_keyed(self.index, t, instant);
        messages::scan(&frame, &self.id, self.utime(instant), seq, with_roles)
    }
}
