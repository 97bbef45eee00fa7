//! The verdict states and the rules that map a clearance (or its absence) to a state.

use serde::Deserialize;

/// A detector's verdict. The integer values are those of `collision_status_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Clearance at or above the warning distance.
    Clear,
    /// Clearance below the warning distance but at or above the collision threshold.
    Warning,
    /// Clearance below the collision threshold, or penetration.
    Collision,
    /// The detector does not know: no, stale or bad data, or a failed segmentation.
    Fault,
}

impl State {
    /// The wire value (`collision_status_t::CLEAR` = 0 ... `FAULT` = 3).
    pub fn as_i8(self) -> i8 {
        match self {
            State::Clear => 0,
            State::Warning => 1,
            State::Collision => 2,
            State::Fault => 3,
        }
    }

    /// The state for a wire value, `None` for an unknown one.
    pub fn from_i8(v: i8) -> Option<State> {
        match v {
            0 => Some(State::Clear),
            1 => Some(State::Warning),
            2 => Some(State::Collision),
            3 => Some(State::Fault),
            _ => None,
        }
    }

    /// Upper-case name, as shown to people.
    pub fn name(self) -> &'static str {
        match self {
            State::Clear => "CLEAR",
            State::Warning => "WARNING",
            State::Collision => "COLLISION",
            State::Fault => "FAULT",
        }
    }

    /// True for states that must stop the machine or alert the operator.
    pub fn is_alarm(self) -> bool {
        matches!(self, State::Collision)
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a pair of thresholds was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ThresholdsError {
    /// A threshold is NaN, infinite or negative.
    #[error("{name} must be a finite distance >= 0 m, got {value}")]
    NotADistance {
        /// Which threshold.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The warning distance is below the collision threshold.
    #[error("warning distance {warning} m is below the collision threshold {collision} m")]
    WarningBelowCollision {
        /// The collision threshold.
        collision: f64,
        /// The warning distance.
        warning: f64,
    },
}

/// The two distances that split clearance into states (metres).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thresholds {
    /// Below this clearance: COLLISION. The paper's 0.15 m.
    pub collision: f64,
    /// Below this clearance (and not below `collision`): WARNING.
    pub warning: f64,
}

impl Thresholds {
    /// Checked constructor.
    pub fn new(collision: f64, warning: f64) -> Result<Self, ThresholdsError> {
        let t = Thresholds { collision, warning };
        t.validate()?;
        Ok(t)
    }

    /// Checks that both are distances and `warning >= collision`.
    pub fn validate(&self) -> Result<(), ThresholdsError> {
        for (name, value) in [
            ("collision threshold", self.collision),
            ("warning distance", self.warning),
        ] {
            if !value.is_finite() || value < 0.0 {
                return Err(ThresholdsError::NotADistance { name, value });
            }
        }
        if self.warning < self.collision {
            return Err(ThresholdsError::WarningBelowCollision {
                collision: self.collision,
                warning: self.warning,
            });
        }
        Ok(())
    }

    /// The state for a signed clearance (negative = penetration). NaN is FAULT, never CLEAR.
    pub fn classify(&self, clearance: f64) -> State {
        if clearance.is_nan() {
            State::Fault
        } else if clearance < self.collision {
            State::Collision
        } else if clearance < self.warning {
            State::Warning
        } else {
            State::Clear
        }
    }
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            collision: 0.15,
            warning: 0.5,
        }
    }
}

/// Whether an input stamped at `stamp_us` is still usable at `now_us`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Freshness {
    /// Inputs older than this are stale (microseconds).
    pub max_age_us: i64,
}

impl Freshness {
    /// `max_age = periods * expected period`: the issues use three periods.
    pub fn from_periods(expected_period_s: f64, periods: f64) -> Self {
        Freshness {
            max_age_us: (expected_period_s * periods * 1e6).round() as i64,
        }
    }

    /// True when the input is fresh. An input from the future by more than `max_age_us`
    /// (clock trouble) is not fresh either.
    pub fn is_fresh(&self, stamp_us: i64, now_us: i64) -> bool {
        let age = now_us.saturating_sub(stamp_us);
        age <= self.max_age_us && age >= -self.max_age_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(clearance: f64, expected: State) {
        let t = Thresholds::new(0.15, 0.5).unwrap();
        assert_eq!(t.classify(clearance), expected, "clearance {clearance}");
    }

    #[test]
    fn classify_splits_at_the_thresholds() {
        check(-0.3, State::Collision);
        check(0.0, State::Collision);
        check(0.149, State::Collision);
        check(0.15, State::Warning);
        check(0.499, State::Warning);
        check(0.5, State::Clear);
        check(f64::INFINITY, State::Clear);
        check(f64::NAN, State::Fault);
    }

    #[test]
    fn thresholds_are_validated() {
        assert!(Thresholds::new(0.15, 0.1).is_err());
        assert!(Thresholds::new(-0.1, 0.5).is_err());
        assert!(Thresholds::new(f64::NAN, 0.5).is_err());
        assert!(Thresholds::new(0.15, 0.15).is_ok());
    }

    #[test]
    fn wire_values_round_trip() {
        for s in [State::Clear, State::Warning, State::Collision, State::Fault] {
            assert_eq!(State::from_i8(s.as_i8()), Some(s));
        }
        assert_eq!(State::from_i8(7), None);
    }

    #[test]
    fn freshness_rejects_old_and_future_stamps() {
        let f = Freshness::from_periods(0.1, 3.0);
        assert_eq!(f.max_age_us, 300_000);
        assert!(f.is_fresh(1_000_000, 1_300_000));
        assert!(!f.is_fresh(1_000_000, 1_300_001));
        assert!(!f.is_fresh(2_000_000, 1_000_000));
    }
}
