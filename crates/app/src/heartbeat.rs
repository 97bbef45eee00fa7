//! The heartbeat every program publishes about once a second on `HEARTBEAT_<PROGRAM>`.

use std::time::{Duration, Instant};

pub use lhd_msgs::Heartbeat as HeartbeatMsg;

/// The program's health, as the heartbeat reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// Working normally.
    Ok,
    /// Working, but something is off (falling behind, input gaps).
    Degraded,
    /// Not doing its job (no input, failed output).
    Fault,
}

impl Health {
    fn wire(self) -> i8 {
        match self {
            Health::Ok => HeartbeatMsg::OK,
            Health::Degraded => HeartbeatMsg::DEGRADED,
            Health::Fault => HeartbeatMsg::FAULT,
        }
    }
}

/// Counts what a program did and publishes it as `heartbeat_t` once per period.
#[derive(Debug)]
pub struct Heartbeat {
    program: String,
    channel: String,
    period: Duration,
    last: Option<Instant>,
    seq: i64,
    /// Messages received since start.
    pub received: i64,
    /// Messages published since start.
    pub published: i64,
    /// Messages lost or rejected since start (sequence gaps, undecodable).
    pub dropped: i64,
    counters: Vec<(String, i64)>,
}

impl Heartbeat {
    /// A heartbeat for `program` (e.g. `tunnel-detector`), published every `period`.
    pub fn new(program: &str, period: Duration) -> Self {
        Heartbeat {
            program: program.to_string(),
            channel: lhd_msgs::channels::heartbeat(program),
            period,
            last: None,
            seq: 0,
            received: 0,
            published: 0,
            dropped: 0,
            counters: Vec::new(),
        }
    }

    /// A heartbeat for one of several instances of `program` on a bus: on
    /// `HEARTBEAT_<PROGRAM>_<INSTANCE>` (the instance upper-cased, anything but letters and digits
    /// replaced by `_`), so that two instances never share a channel.
    pub fn for_instance(program: &str, instance: &str, period: Duration) -> Self {
        let mut hb = Heartbeat::new(program, period);
        let suffix: String = instance
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() {
                    c.to_ascii_uppercase()
                } else {
                    '_'
                }
            })
            .collect();
        hb.channel = format!("{}_{suffix}", hb.channel);
        hb
    }

    /// The channel it publishes on.
    pub fn channel(&self) -> &str {
        &self.channel
    }

    /// Sets a program-specific counter (created on first use, reported in insertion order).
    pub fn set_counter(&mut self, name: &str, value: i64) {
        match self.counters.iter_mut().find(|(n, _)| n == name) {
            Some((_, v)) => *v = value,
            None => self.counters.push((name.to_string(), value)),
        }
    }

    /// Adds to a program-specific counter.
    pub fn add_counter(&mut self, name: &str, delta: i64) {
        let cur = self.counter(name).unwrap_or(0);
        self.set_counter(name, cur.saturating_add(delta));
    }

    /// A counter's value.
    pub fn counter(&self, name: &str) -> Option<i64> {
        self.counters
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
    }

    /// True when a heartbeat is due at `now`.
    pub fn due(&self, now: Instant) -> bool {
        self.last
            .is_none_or(|t| now.saturating_duration_since(t) >= self.period)
    }

    /// Builds the next message (and advances the sequence number).
    pub fn message(
        &mut self,
        health: Health,
        detail: &str,
        rate_hz: f64,
        utime: i64,
    ) -> HeartbeatMsg {
        self.seq += 1;
        HeartbeatMsg {
            utime,
            seq: self.seq,
            program: self.program.clone(),
            pid: std::process::id() as i32,
            state: health.wire(),
            detail: detail.to_string(),
            received: self.received,
            published: self.published,
            dropped: self.dropped,
            rate_hz,
            num_counters: self.counters.len() as i32,
            counter_names: self.counters.iter().map(|(n, _)| n.clone()).collect(),
            counter_values: self.counters.iter().map(|(_, v)| *v).collect(),
        }
    }

    /// Publishes a heartbeat when one is due. Returns whether it published.
    pub fn publish_if_due(
        &mut self,
        lcm: &lcm::Lcm,
        health: Health,
        detail: &str,
        rate_hz: f64,
    ) -> Result<bool, lcm::Error> {
        let now = Instant::now();
        if !self.due(now) {
            return Ok(false);
        }
        self.last = Some(now);
        let msg = self.message(health, detail, rate_hz, crate::clock::now_utime());
        lcm.publish_msg(&self.channel, &msg)?;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lcm_codec_check::roundtrip;

    mod lcm_codec_check {
        use lcm::Message;
        pub fn roundtrip(m: &super::HeartbeatMsg) -> super::HeartbeatMsg {
            super::HeartbeatMsg::decode(&m.encode().expect("encodes")).expect("decodes")
        }
    }

    #[test]
    fn message_carries_counters_and_encodes() {
        let mut hb = Heartbeat::new("tunnel-detector", Duration::from_secs(1));
        assert_eq!(hb.channel(), "HEARTBEAT_TUNNEL_DETECTOR");
        hb.received = 10;
        hb.set_counter("frames", 3);
        hb.add_counter("undecodable", 2);
        hb.add_counter("undecodable", 1);
        let m = hb.message(Health::Degraded, "behind", 9.5, 42);
        assert_eq!(m.seq, 1);
        assert_eq!(m.state, HeartbeatMsg::DEGRADED);
        assert_eq!(m.counter_names, vec!["frames", "undecodable"]);
        assert_eq!(m.counter_values, vec![3, 3]);
        assert_eq!(roundtrip(&m), m);
        assert_eq!(hb.message(Health::Ok, "", 0.0, 43).seq, 2);
    }

    #[test]
    fn instances_have_their_own_channels() {
        let a = Heartbeat::for_instance("logger", "4242", Duration::from_secs(1));
        let b = Heartbeat::for_instance("logger", "front lidar", Duration::from_secs(1));
        assert_eq!(a.channel(), "HEARTBEAT_LOGGER_4242");
        assert_eq!(b.channel(), "HEARTBEAT_LOGGER_FRONT_LIDAR");
    }

    #[test]
    fn due_once_per_period_over_memq() {
        let lcm = lcm::Lcm::new(Some("memq://")).expect("memq");
        let mut hb = Heartbeat::new("x", Duration::from_secs(3600));
        assert!(hb.publish_if_due(&lcm, Health::Ok, "", 0.0).unwrap());
        assert!(!hb.publish_if_due(&lcm, Health::Ok, "", 0.0).unwrap());
    }
}
