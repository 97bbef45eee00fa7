//! Time stamps from the network are hostile: what a detector lets into its state.
//!
//! Every input stream passes a [`StreamGate`]. A sample is rejected, counted and never stored
//! when its stamp is further than the clock tolerance in the future of the receiving clock,
//! older than the stream's stale limit on arrival (it could never be used), not newer than the
//! newest sample the stream admitted (a duplicate or out of order), or when its values are not
//! finite. A stored sample therefore lies at most the clock tolerance in the future, so one bad
//! message can hold a stream's good samples off for at most that long: the detector is back in
//! service within its stale period after any single bad message.

/// Why an input was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// Stamped further in the future than the clock tolerance.
    Future {
        /// How far ahead of the receiving clock, milliseconds.
        ahead_ms: i64,
    },
    /// Already stale on arrival.
    TooOld {
        /// Age on arrival, milliseconds.
        age_ms: i64,
    },
    /// The same stamp as the newest admitted sample.
    Duplicate,
    /// Older than the newest admitted sample.
    OutOfOrder {
        /// How far behind the newest, milliseconds.
        behind_ms: i64,
    },
    /// A value is NaN or infinite, or otherwise impossible (a pose that is not a rotation).
    Invalid,
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::Future { ahead_ms } => write!(f, "stamped {ahead_ms} ms in the future"),
            Rejection::TooOld { age_ms } => write!(f, "{age_ms} ms old on arrival"),
            Rejection::Duplicate => f.write_str("duplicate time stamp"),
            Rejection::OutOfOrder { behind_ms } => {
                write!(f, "out of order ({behind_ms} ms behind the newest)")
            }
            Rejection::Invalid => f.write_str("values not finite or impossible"),
        }
    }
}

/// What a stream let in and kept out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct StreamCounters {
    /// Admitted samples.
    pub accepted: u64,
    /// Rejected: stamped in the future beyond the clock tolerance.
    pub future: u64,
    /// Rejected: stale on arrival.
    pub too_old: u64,
    /// Rejected: same stamp as the newest.
    pub duplicate: u64,
    /// Rejected: older than the newest.
    pub out_of_order: u64,
    /// Rejected: values not finite or impossible.
    pub invalid: u64,
    /// Messages that could not be decoded (counted by the caller through the session).
    pub undecodable: u64,
}

impl StreamCounters {
    /// Everything rejected or undecodable.
    pub fn rejected(&self) -> u64 {
        self.future
            + self.too_old
            + self.duplicate
            + self.out_of_order
            + self.invalid
            + self.undecodable
    }

    /// Counts a rejection.
    pub fn count(&mut self, r: Rejection) {
        match r {
            Rejection::Future { .. } => self.future += 1,
            Rejection::TooOld { .. } => self.too_old += 1,
            Rejection::Duplicate => self.duplicate += 1,
            Rejection::OutOfOrder { .. } => self.out_of_order += 1,
            Rejection::Invalid => self.invalid += 1,
        }
    }
}

/// The time-stamp check of one input stream.
#[derive(Debug, Clone)]
pub struct StreamGate {
    tolerance_us: i64,
    max_age_us: i64,
    newest: Option<i64>,
    counters: StreamCounters,
}

impl StreamGate {
    /// A gate that admits stamps at most `tolerance_us` in the future of the receiving clock
    /// and at most `max_age_us` in its past, each newer than the last admitted one.
    pub fn new(tolerance_us: i64, max_age_us: i64) -> Self {
        StreamGate {
            tolerance_us: tolerance_us.max(0),
            max_age_us: max_age_us.max(0),
            newest: None,
            counters: StreamCounters::default(),
        }
    }

    /// Checks `utime` (in the receiver's time base) received at `now`; on success it becomes
    /// the newest stamp. `valid` = false rejects the sample as [`Rejection::Invalid`] (checked
    /// first: an invalid sample never moves the newest stamp). Counts either way.
    pub fn admit(&mut self, utime: i64, now: i64, valid: bool) -> Result<(), Rejection> {
        let r = self.check(utime, now, valid);
        match r {
            Ok(()) => {
                self.newest = Some(utime);
                self.counters.accepted += 1;
            }
            Err(e) => self.counters.count(e),
        }
        r
    }

    fn check(&self, utime: i64, now: i64, valid: bool) -> Result<(), Rejection> {
        if !valid {
            return Err(Rejection::Invalid);
        }
        let ahead = utime.saturating_sub(now);
        if ahead > self.tolerance_us {
            return Err(Rejection::Future {
                ahead_ms: ahead / 1000,
            });
        }
        let age = now.saturating_sub(utime);
        if age > self.max_age_us {
            return Err(Rejection::TooOld { age_ms: age / 1000 });
        }
        match self.newest {
            Some(n) if utime == n => Err(Rejection::Duplicate),
            Some(n) if utime < n => Err(Rejection::OutOfOrder {
                behind_ms: n.saturating_sub(utime) / 1000,
            }),
            _ => Ok(()),
        }
    }

    /// Counts a message that could not be decoded.
    pub fn count_undecodable(&mut self) {
        self.counters.undecodable += 1;
    }

    /// The newest admitted stamp.
    pub fn newest(&self) -> Option<i64> {
        self.newest
    }

    /// What was admitted and rejected.
    pub fn counters(&self) -> &StreamCounters {
        &self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gate_admits_only_plausible_new_stamps() {
        let mut g = StreamGate::new(20_000, 60_000);
        let now = 1_000_000_000;
        assert_eq!(g.admit(now, now, true), Ok(()));
        assert_eq!(g.admit(now, now, true), Err(Rejection::Duplicate));
        assert_eq!(
            g.admit(now - 20_000, now, true),
            Err(Rejection::OutOfOrder { behind_ms: 20 })
        );
        assert_eq!(
            g.admit(now + 20_001, now, true),
            Err(Rejection::Future { ahead_ms: 20 })
        );
        assert_eq!(g.admit(now + 20_000, now, true), Ok(()));
        assert_eq!(
            g.admit(now - 60_001, now + 1, true),
            Err(Rejection::TooOld { age_ms: 60 })
        );
        assert_eq!(
            g.admit(now + 40_000, now + 30_000, false),
            Err(Rejection::Invalid)
        );
        // Stamps anywhere in i64 never overflow.
        assert!(matches!(
            g.admit(i64::MAX, now, true),
            Err(Rejection::Future { .. })
        ));
        assert!(matches!(
            g.admit(i64::MIN, now, true),
            Err(Rejection::TooOld { .. })
        ));
        assert!(matches!(
            g.admit(i64::MIN, i64::MAX, true),
            Err(Rejection::TooOld { .. })
        ));
        let c = g.counters();
        assert_eq!(
            (
                c.accepted,
                c.duplicate,
                c.out_of_order,
                c.future,
                c.too_old,
                c.invalid
            ),
            (2, 1, 1, 2, 3, 1)
        );
        assert_eq!(c.rejected(), 8);
        assert_eq!(g.newest(), Some(now + 20_000));
    }

    #[test]
    fn after_a_bad_stamp_good_samples_return_within_the_tolerance() {
        // A hostile sample dated at the edge of the tolerance holds good ones off for at most
        // that long.
        let mut g = StreamGate::new(20_000, 60_000);
        let t0 = 5_000_000;
        assert!(g.admit(t0 + 20_000, t0, true).is_ok());
        let mut first_good = None;
        for k in 1..10 {
            let t = t0 + k * 10_000;
            if g.admit(t, t, true).is_ok() && first_good.is_none() {
                first_good = Some(t);
            }
        }
        assert_eq!(first_good, Some(t0 + 30_000));
    }
}
