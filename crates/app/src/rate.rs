//! A rate meter over a sliding window of event times.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Counts events and reports their rate over the last `window`.
#[derive(Debug, Clone)]
pub struct RateMeter {
    window: Duration,
    stamps: VecDeque<Instant>,
    total: u64,
}

impl RateMeter {
    /// A meter over the given window (e.g. 2 s).
    pub fn new(window: Duration) -> Self {
        RateMeter {
            window,
            stamps: VecDeque::new(),
            total: 0,
        }
    }

    /// Records one event now.
    pub fn tick(&mut self) {
        self.tick_at(Instant::now());
    }

    /// Records one event at `t` (events must come in time order).
    pub fn tick_at(&mut self, t: Instant) {
        self.total += 1;
        self.stamps.push_back(t);
        self.expire(t);
    }

    fn expire(&mut self, now: Instant) {
        while let Some(&first) = self.stamps.front() {
            if now.saturating_duration_since(first) > self.window {
                self.stamps.pop_front();
            } else {
                break;
            }
        }
    }

    /// Events per second over the window ending now.
    pub fn rate_hz(&mut self) -> f64 {
        self.rate_hz_at(Instant::now())
    }

    /// Events per second over the window ending at `now`: (n - 1) intervals over the time they span,
    /// 0 with fewer than two events.
    pub fn rate_hz_at(&mut self, now: Instant) -> f64 {
        self.expire(now);
        match (self.stamps.front(), self.stamps.back()) {
            (Some(&a), Some(&b)) if self.stamps.len() >= 2 && b > a => {
                (self.stamps.len() - 1) as f64 / (b - a).as_secs_f64()
            }
            _ => 0.0,
        }
    }

    /// Events since the meter was made.
    pub fn total(&self) -> u64 {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ten_hz_reads_ten_hz() {
        let mut m = RateMeter::new(Duration::from_secs(2));
        let t0 = Instant::now();
        for i in 0..15 {
            m.tick_at(t0 + Duration::from_millis(100 * i));
        }
        let r = m.rate_hz_at(t0 + Duration::from_millis(1400));
        assert!((r - 10.0).abs() < 1e-9, "{r}");
        assert_eq!(m.total(), 15);
        // Old events leave the window.
        let r = m.rate_hz_at(t0 + Duration::from_secs(10));
        assert_eq!(r, 0.0);
    }
}
