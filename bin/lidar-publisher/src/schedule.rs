//! When to compute a scan: the scheduling policy of the live loop (`[publishers]` keys
//! `lidar_schedule`, `lidar_lead_percentile`, `lidar_lead_factor`, `lidar_lead_margin_ms`,
//! `lidar_lead_window`, `lidar_quiet_ms`).
//!
//! A scan stamped `stamp` is published at the instant `stamp`; its computation starts at
//! `stamp - lead`:
//!
//! - `ahead` (the old behaviour): `lead` = one period, i.e. the next scan is computed right after
//!   the previous one is published. On a real machine the simulator is a stand-in for a LiDAR that
//!   costs the host nothing, but here it takes both cores for ~20 ms exactly while a detector
//!   processes the scan just published, and the detector's latency suffers.
//! - `just_in_time` (default): an adaptive `lead` = `factor` x (the `percentile`-th percentile
//!   of the last `window` compute times; 100 = the longest) + `margin`, so the scan is ready
//!   shortly before its instant and the cores are free right after a publication; but at least
//!   `period - quiet`: the computation starts `quiet` after the previous instant (the consumers'
//!   time with the frame just published) unless the adaptive lead says earlier, and the rest of
//!   the period is slack for slow computations (on this shared 2-core machine a 20 ms scan
//!   sometimes takes 60-180 ms when other programs run). `quiet` >= one period gives the pure
//!   adaptive lead, `quiet` = 0 the old behaviour. The lead is at most one period, and one
//!   period before the first scan is measured.
//!
//! A scan that is nevertheless ready only after its instant is published at once (its stamp is
//! still the instant the scene was in that state), counted as late, and its compute time raises
//! the next leads; the loop's skip logic is unchanged.

use std::collections::VecDeque;

use anyhow::{Result, bail};

use crate::sim_setup::LIDAR_ONLY_KEYS;

/// When to compute a scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// Right after the previous scan is published (one period ahead).
    Ahead,
    /// Shortly before its instant, with a lead adapted to the recent compute times.
    JustInTime,
}

/// The scheduling settings (defaults documented in `config/sim.toml`, `[publishers]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduleConfig {
    /// `lidar_schedule`: `ahead` or `just_in_time`.
    pub policy: Policy,
    /// `lidar_lead_percentile`: which of the recent compute times the lead is based on, in
    /// (0, 100]; 100 = the longest.
    pub percentile: f64,
    /// `lidar_lead_factor`: safety factor on that compute time (>= 1).
    pub factor: f64,
    /// `lidar_lead_margin_ms`: added to the lead, ms (>= 0).
    pub margin_ms: f64,
    /// `lidar_lead_window`: how many recent compute times the lead looks at (>= 1).
    pub window: usize,
    /// `lidar_quiet_ms`: after a scan's instant, the next one is not computed for this long
    /// unless the adaptive lead needs it, ms (>= 0; at least a period: no floor on the lead).
    pub quiet_ms: f64,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            policy: Policy::JustInTime,
            percentile: 90.0,
            factor: 2.0,
            margin_ms: 5.0,
            window: 50,
            quiet_ms: 30.0,
        }
    }
}

impl ScheduleConfig {
    /// Takes the [`LIDAR_ONLY_KEYS`] out of the `publishers` table of a loaded configuration (after the
    /// `--set` overrides), so that the rest can be deserialised by `lhd-sim`, and reads them.
    pub fn take_from(config: &mut toml::Table) -> Result<Self> {
        let mut c = Self::default();
        let Some(toml::Value::Table(p)) = config.get_mut("publishers") else {
            return Ok(c);
        };
        for k in LIDAR_ONLY_KEYS {
            let Some(v) = p.remove(k) else { continue };
            match k {
                "lidar_schedule" => {
                    c.policy = match v.as_str() {
                        Some("ahead") => Policy::Ahead,
                        Some("just_in_time") => Policy::JustInTime,
                        _ => bail!(
                            "publishers.lidar_schedule must be \"ahead\" or \"just_in_time\", not {v}"
                        ),
                    }
                }
                "lidar_lead_window" => {
                    c.window = match v.as_integer().map(usize::try_from) {
                        Some(Ok(n)) => n,
                        _ => bail!("publishers.lidar_lead_window must be a whole number, not {v}"),
                    }
                }
                _ => {
                    let x = match v {
                        toml::Value::Float(x) => x,
                        toml::Value::Integer(i) => i as f64,
                        _ => bail!("publishers.{k} must be a number, not {v}"),
                    };
                    match k {
                        "lidar_lead_percentile" => c.percentile = x,
                        "lidar_lead_factor" => c.factor = x,
                        "lidar_lead_margin_ms" => c.margin_ms = x,
                        "lidar_quiet_ms" => c.quiet_ms = x,
                        other => bail!("publishers.{other}: not a scheduling key"),
                    }
                }
            }
        }
        c.validate()?;
        Ok(c)
    }

    fn validate(&self) -> Result<()> {
        if !(self.percentile > 0.0 && self.percentile <= 100.0) {
            bail!(
                "publishers.lidar_lead_percentile must be in (0, 100], not {}",
                self.percentile
            );
        }
        if !(self.factor.is_finite() && self.factor >= 1.0) {
            bail!(
                "publishers.lidar_lead_factor must be at least 1, not {}",
                self.factor
            );
        }
        if !(self.margin_ms.is_finite() && self.margin_ms >= 0.0) {
            bail!(
                "publishers.lidar_lead_margin_ms must be >= 0, not {}",
                self.margin_ms
            );
        }
        if !(self.quiet_ms.is_finite() && self.quiet_ms >= 0.0) {
            bail!(
                "publishers.lidar_quiet_ms must be >= 0, not {}",
                self.quiet_ms
            );
        }
        if self.window == 0 {
            bail!("publishers.lidar_lead_window must be at least 1");
        }
        Ok(())
    }
}

/// The `p`-th percentile (nearest rank, `p` in (0, 100]; 100 = the largest) of `values`, None
/// when there are none.
pub fn percentile(values: &[i64], p: f64) -> Option<i64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_unstable();
    let rank = (p.clamp(0.0, 100.0) / 100.0 * v.len() as f64).ceil() as usize;
    Some(v[rank.clamp(1, v.len()) - 1])
}

/// How long before its instant a scan's computation starts, µs, for scans every `period_us`
/// after the compute times `recent_us`: one period for [`Policy::Ahead`] or when no compute time
/// is known yet; otherwise `factor * percentile(recent_us) + margin` rounded up, raised to at
/// least `period - quiet`, and clamped to `[0, period_us]`.
pub fn lead_us(c: &ScheduleConfig, recent_us: &[i64], period_us: i64) -> i64 {
    let period = period_us.max(0) as f64;
    match (c.policy, percentile(recent_us, c.percentile)) {
        (Policy::Ahead, _) | (Policy::JustInTime, None) => period_us.max(0),
        (Policy::JustInTime, Some(t)) => {
            let adaptive =
                (t.max(0) as f64 * c.factor).ceil() + (c.margin_ms * 1e3).round().max(0.0);
            let floor = period - (c.quiet_ms * 1e3).round().max(0.0);
            let lead = adaptive.max(floor);
            if lead.is_nan() {
                period_us.max(0)
            } else {
                lead.clamp(0.0, period) as i64
            }
        }
    }
}

/// The live loop's scheduler: remembers the last compute times and gives each scan's start.
#[derive(Debug)]
pub struct Scheduler {
    config: ScheduleConfig,
    period_us: i64,
    recent: VecDeque<i64>,
    /// Scans ready only after their instant.
    pub late: i64,
    /// The largest lateness of those, µs.
    pub worst_late_us: i64,
}

impl Scheduler {
    /// A scheduler for scans every `period_us`.
    pub fn new(config: ScheduleConfig, period_us: i64) -> Self {
        Self {
            config,
            period_us,
            recent: VecDeque::with_capacity(config.window),
            late: 0,
            worst_late_us: 0,
        }
    }

    /// The current lead, µs.
    pub fn lead_us(&self) -> i64 {
        let recent: Vec<i64> = self.recent.iter().copied().collect();
        lead_us(&self.config, &recent, self.period_us)
    }

    /// When to start computing the scan stamped `stamp`, µs.
    pub fn start_of(&self, stamp: i64) -> i64 {
        stamp - self.lead_us()
    }

    /// Records one computation (`compute_us` long) of the scan stamped `stamp`, finished at
    /// `ready` (clock µs); counts it late when `ready` is after `stamp`.
    pub fn computed(&mut self, compute_us: i64, stamp: i64, ready: i64) {
        if self.recent.len() == self.config.window {
            self.recent.pop_front();
        }
        self.recent.push_back(compute_us.max(0));
        if ready > stamp {
            self.late += 1;
            self.worst_late_us = self.worst_late_us.max(ready - stamp);
        }
    }

    /// The policy.
    pub fn policy(&self) -> Policy {
        self.config.policy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: i64 = 100_000;

    /// The lead without a quiet time (pure adaptive), margin in µs.
    fn lead(policy: Policy, recent: &[i64], pct: f64, factor: f64, margin_us: i64, p: i64) -> i64 {
        let c = ScheduleConfig {
            policy,
            percentile: pct,
            factor,
            margin_ms: margin_us as f64 / 1e3,
            window: 50,
            quiet_ms: 1e3,
        };
        lead_us(&c, recent, p)
    }

    #[test]
    fn a_quiet_time_raises_the_lead_to_start_right_after_it() {
        let c = |quiet_ms: f64| ScheduleConfig {
            quiet_ms,
            ..ScheduleConfig::default()
        };
        // 30 ms quiet: start 30 ms after the previous instant (lead 70 ms) although
        // 2 x 20 + 5 = 45 ms would do ...
        assert_eq!(lead_us(&c(30.0), &[20_000], P), 70_000);
        // ... unless the adaptive lead is longer: 2 x 40 + 5 = 85 ms.
        assert_eq!(lead_us(&c(30.0), &[40_000], P), 85_000);
        // No quiet time: at once after the previous instant, like `ahead`.
        assert_eq!(lead_us(&c(0.0), &[20_000], P), P);
        // A quiet time of a period or more: the pure adaptive lead.
        assert_eq!(lead_us(&c(100.0), &[20_000], P), 45_000);
        // No history yet: one period.
        assert_eq!(lead_us(&c(30.0), &[], P), P);
    }

    #[test]
    fn ahead_is_one_period_whatever_the_history() {
        assert_eq!(lead(Policy::Ahead, &[], 100.0, 2.0, 5_000, P), P);
        assert_eq!(
            lead(Policy::Ahead, &[10_000, 20_000], 100.0, 2.0, 5_000, P),
            P
        );
    }

    #[test]
    fn just_in_time_without_history_is_one_period() {
        assert_eq!(lead(Policy::JustInTime, &[], 100.0, 2.0, 5_000, P), P);
    }

    #[test]
    fn just_in_time_uses_the_longest_recent_time_times_the_factor_plus_the_margin() {
        // max 22 ms -> 2 x 22 + 5 = 49 ms.
        let recent = [18_000, 22_000, 20_500];
        assert_eq!(
            lead(Policy::JustInTime, &recent, 100.0, 2.0, 5_000, P),
            49_000
        );
        // Rounded up to the microsecond.
        assert_eq!(lead(Policy::JustInTime, &[1_001], 100.0, 1.5, 0, P), 1_502);
        // Factor 1 and no margin: exactly the longest time.
        assert_eq!(
            lead(Policy::JustInTime, &[7_000, 3_000], 100.0, 1.0, 0, P),
            7_000
        );
    }

    #[test]
    fn percentile_is_nearest_rank() {
        assert_eq!(percentile(&[], 50.0), None);
        let v: Vec<i64> = (1..=10).rev().collect(); // unsorted on purpose
        assert_eq!(percentile(&v, 100.0), Some(10));
        assert_eq!(percentile(&v, 90.0), Some(9));
        assert_eq!(percentile(&v, 91.0), Some(10));
        assert_eq!(percentile(&v, 50.0), Some(5));
        assert_eq!(percentile(&v, 1.0), Some(1));
        assert_eq!(percentile(&[42], 0.5), Some(42));
    }

    #[test]
    fn a_lower_percentile_ignores_rare_slow_scans() {
        // Nine 20 ms scans and one 90 ms outlier (another program took the cores).
        let mut recent = vec![20_000; 9];
        recent.push(90_000);
        // The longest: 2 x 90 + 5 > one period.
        assert_eq!(lead(Policy::JustInTime, &recent, 100.0, 2.0, 5_000, P), P);
        // The 90th percentile: 2 x 20 + 5.
        assert_eq!(
            lead(Policy::JustInTime, &recent, 90.0, 2.0, 5_000, P),
            45_000
        );
    }

    #[test]
    fn just_in_time_is_clamped_to_one_period() {
        assert_eq!(lead(Policy::JustInTime, &[60_000], 100.0, 2.0, 5_000, P), P);
        assert_eq!(
            lead(
                Policy::JustInTime,
                &[i64::MAX],
                100.0,
                f64::MAX,
                i64::MAX,
                P
            ),
            P
        );
    }

    #[test]
    fn negative_inputs_do_not_give_a_negative_lead() {
        assert_eq!(lead(Policy::JustInTime, &[-5_000], 100.0, 2.0, -1, P), 0);
        assert_eq!(lead(Policy::JustInTime, &[1_000], 100.0, 2.0, 0, -3), 0);
    }

    fn config(window: usize) -> ScheduleConfig {
        ScheduleConfig {
            policy: Policy::JustInTime,
            percentile: 100.0,
            factor: 2.0,
            margin_ms: 5.0,
            window,
            quiet_ms: 1e3,
        }
    }

    #[test]
    fn scheduler_forgets_times_older_than_its_window() {
        let mut s = Scheduler::new(config(3), P);
        assert_eq!(s.start_of(1_000_000), 1_000_000 - P);
        s.computed(40_000, 0, -1); // a slow scan: 2 x 40 + 5 = 85 ms
        s.computed(10_000, 0, -1);
        s.computed(10_000, 0, -1);
        assert_eq!(s.lead_us(), 85_000);
        s.computed(10_000, 0, -1); // the slow one drops out: 2 x 10 + 5
        assert_eq!(s.lead_us(), 25_000);
        assert_eq!(s.start_of(1_000_000), 975_000);
        assert_eq!(s.late, 0);
    }

    #[test]
    fn scheduler_counts_late_scans_and_their_worst_lateness() {
        let mut s = Scheduler::new(config(10), P);
        s.computed(20_000, 500_000, 500_000); // ready exactly at its instant: not late
        s.computed(20_000, 600_000, 603_000);
        s.computed(20_000, 700_000, 701_000);
        assert_eq!(s.late, 2);
        assert_eq!(s.worst_late_us, 3_000);
    }

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).expect("test TOML")
    }

    #[test]
    fn keys_are_taken_out_of_publishers_and_read() {
        let mut t = table(
            "[publishers]\nseed = 1\nlidar_schedule = \"ahead\"\nlidar_lead_factor = 1.5\n\
             lidar_lead_margin_ms = 2.0\nlidar_lead_window = 7\nlidar_lead_percentile = 90.0\n\
             lidar_quiet_ms = 25\n\
             [lidar]\nrate_hz = 10.0\n",
        );
        let c = ScheduleConfig::take_from(&mut t).expect("valid");
        assert_eq!(
            c,
            ScheduleConfig {
                policy: Policy::Ahead,
                percentile: 90.0,
                factor: 1.5,
                margin_ms: 2.0,
                window: 7,
                quiet_ms: 25.0,
            }
        );
        let p = t["publishers"].as_table().expect("publishers");
        assert_eq!(p.len(), 1, "only seed stays: {p:?}");
        assert!(p.contains_key("seed"));
        assert!(t.contains_key("lidar"));
    }

    #[test]
    fn missing_keys_take_the_defaults() {
        let mut t = table("[publishers]\nseed = 1\n");
        assert_eq!(
            ScheduleConfig::take_from(&mut t).expect("valid"),
            ScheduleConfig::default()
        );
        let mut none = toml::Table::new();
        assert_eq!(
            ScheduleConfig::take_from(&mut none).expect("valid"),
            ScheduleConfig::default()
        );
    }

    #[test]
    fn bad_values_are_errors() {
        for bad in [
            "lidar_schedule = \"sometimes\"",
            "lidar_lead_factor = 0.5",
            "lidar_lead_factor = nan",
            "lidar_lead_margin_ms = -1.0",
            "lidar_lead_window = 0",
            "lidar_lead_window = -2",
            "lidar_schedule = 3",
            "lidar_lead_factor = \"2\"",
            "lidar_lead_window = 2.5",
            "lidar_lead_percentile = 0.0",
            "lidar_lead_percentile = 101.0",
            "lidar_quiet_ms = -5",
            "lidar_quiet_ms = inf",
        ] {
            let mut t = table(&format!("[publishers]\n{bad}\n"));
            assert!(
                ScheduleConfig::take_from(&mut t).is_err(),
                "{bad} was accepted"
            );
        }
    }
}
