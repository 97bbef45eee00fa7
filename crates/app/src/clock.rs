//! Wall-clock time stamps in microseconds since the Unix epoch, as LCM messages carry them.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Now, in microseconds since the Unix epoch.
pub fn now_utime() -> i64 {
    match SystemTime::now().duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_micros() as i64,
        Err(e) => -(e.duration().as_micros() as i64),
    }
}

/// A duration in microseconds (saturating).
pub fn micros(d: Duration) -> i64 {
    i64::try_from(d.as_micros()).unwrap_or(i64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn now_is_after_2020_and_monotone_enough() {
        let a = now_utime();
        let b = now_utime();
        assert!(a > 1_577_836_800_000_000, "{a}");
        assert!(b >= a);
        assert_eq!(micros(Duration::from_millis(3)), 3000);
    }
}
