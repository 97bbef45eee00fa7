//! `angle-publisher`: the simulated inclinometers (`inclination_t` on `LHD_ANGLES`, 50 Hz by
//! default) with the LHD's own pose in the world at the same instants (`lhd_pose_t` on
//! `LHD_POSE`, the machine's localisation), the truck's pose in the world (`truck_pose_t` on
//! `TRUCK_POSE`) and the simulator's ground truth (`sim_truth_t` on `SIM_TRUTH`), both at
//! `publishers.truth_rate_hz`. The messages are built by `lhd_sim_wire::messages`, which the
//! evaluation's feed uses too.
//!
//! It shares the time model of `lidar-publisher` (see `sim_setup.rs`): started separately, the two
//! put the machine in the same state at the same instant. `--out FILE` writes the messages into
//! an LCM log instead, faster than real time.
//!
//! Live, every message due at an instant is computed before the wait for that instant, and only
//! published there (the LHD's pose and the truck's, then the angle sample, then the truth): the
//! truth (about
//! 1 ms) falls on the LiDAR's instants (both 10 Hz on one clock) and is computed right after the
//! previous angle sample (20 ms earlier at 50 Hz), not after the angle sample sent at the frame's
//! instant, when the detector starts on the frame.

#[path = "../../lidar-publisher/src/sim_setup.rs"]
mod sim_setup;

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_app::shutdown::Shutdown;
use lhd_msgs::channels::{LHD_ANGLES, LHD_POSE, SIM_TRUTH, TRUCK_POSE};

use crate::sim_setup::{LogOut, SimArgs, next_slot, sleep_until};

const PROGRAM: &str = "angle-publisher";

const EXAMPLES: &str = "\
Examples:
  angle-publisher                                                  # 50 Hz angles, poses and truth, until Ctrl-C
  angle-publisher --scenario config/scenarios/truck_loading.toml --duration 3
  angle-publisher --once --out angles.lcmlog --overwrite           # the whole scenario into a log, faster than real time
  angle-publisher --duration 2 --rate 100 --no-truth
  angle-publisher --duration 2 --set inclinometers.boom.noise_std=0.002   # a noisier boom sensor (rad)

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Publish the simulated inclinometers, the truck pose and the ground truth",
    after_help = EXAMPLES
)]
struct Cli {
    /// Inclinometer rate, Hz. Default: `inclinometers.rate_hz`.
    #[arg(long)]
    rate: Option<f64>,
    /// Do not publish SIM_TRUTH (a run that a detector must not be able to peek at).
    #[arg(long)]
    no_truth: bool,
    #[command(flatten)]
    sim: SimArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    lhd_app::exit::report(PROGRAM, run(cli).map(|()| lhd_app::exit::Exit::Ok))
}

use lhd_sim_wire::messages::{inclination as inclination_msg, lhd_pose as lhd_pose_msg};
use lhd_sim_wire::messages::{truck_pose as truck_msg, truth as truth_msg};

/// The two message streams, merged in time order: inclinometer samples and truth/truck poses.
struct Streams {
    angle_period: i64,
    truth_period: i64,
    next_angle: i64,
    next_truth: i64,
}

/// Everything due at one instant: the messages of one instant are computed together before the
/// wait for it, and published together at it (the angle sample first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Due {
    /// The instant (clock time, µs).
    stamp: i64,
    /// The inclinometer slot due then (`slot * angle_period == stamp`), if one is.
    angle: Option<i64>,
    /// Whether the truck pose and the truth are due then.
    truth: bool,
}

impl Streams {
    fn new(after: i64, angle_period: i64, truth_period: i64) -> Self {
        Self {
            angle_period,
            truth_period,
            next_angle: next_slot(after, angle_period),
            next_truth: next_slot(after, truth_period),
        }
    }

    /// The earliest instant still to publish and every message due at it. With the default rates
    /// (50 Hz angles, 10 Hz truth, 10 Hz LiDAR on the same clock) every truth instant is also an
    /// angle instant and a LiDAR frame's: computing the truth (about 1 ms) before the wait, 20 ms
    /// earlier, keeps that work off the frame's instant, when the detector starts on the frame.
    fn peek(&self) -> Due {
        let ta = self.next_angle * self.angle_period;
        let tt = self.next_truth * self.truth_period;
        let stamp = ta.min(tt);
        Due {
            stamp,
            angle: (ta == stamp).then_some(self.next_angle),
            truth: tt == stamp,
        }
    }

    /// Moves past the instant `peek` returned.
    fn advance(&mut self, d: &Due) {
        if d.angle.is_some() {
            self.next_angle += 1;
        }
        if d.truth {
            self.next_truth += 1;
        }
    }

    /// Skips every instant missed by a whole period or more at `now` (the program fell behind);
    /// returns how many.
    fn skip_past(&mut self, now: i64) -> i64 {
        let mut skipped = 0;
        // The first slot whose instant is later than `now - period`.
        let na = next_slot(now - self.angle_period, self.angle_period).max(self.next_angle);
        skipped += na - self.next_angle;
        self.next_angle = na;
        let nt = next_slot(now - self.truth_period, self.truth_period).max(self.next_truth);
        skipped += nt - self.next_truth;
        self.next_truth = nt;
        skipped
    }
}

fn run(cli: Cli) -> Result<()> {
    if let Some(r) = cli.rate
        && !(r > 0.0 && r <= 10_000.0)
    {
        return Err(lhd_app::exit::usage("--rate must be in (0, 10000] Hz"));
    }
    let extra: Vec<String> = cli
        .rate
        .map(|r| format!("inclinometers.rate_hz={r}"))
        .into_iter()
        .collect();
    let setup = sim_setup::load(&cli.common, &cli.sim, &extra)?;
    let truth_period = ((1e6 / setup.publishers.truth_rate_hz).round() as i64).max(1);
    tracing::info!(
        "angles at {} Hz, truck pose{} at {} Hz",
        setup.sim.config().inclinometers.rate_hz,
        if cli.no_truth { "" } else { " and truth" },
        setup.publishers.truth_rate_hz
    );
    match &cli.sim.out {
        Some(out) => offline(&cli, &setup, truth_period, out),
        None => live(&cli, &setup, truth_period),
    }
}

fn offline(
    cli: &Cli,
    setup: &sim_setup::Setup,
    truth_period: i64,
    out: &std::path::Path,
) -> Result<()> {
    let sim = &setup.sim;
    let (begin, end) = sim_setup::offline_span(&cli.sim, setup);
    let ap = sim.inclination_period_us();
    let total = ((end - begin) / ap + (end - begin) / truth_period).max(0) as u64;
    let mut streams = Streams::new(begin - 1, ap, truth_period);
    let mut log = LogOut::create(out, cli.sim.overwrite)?;
    let pb = sim_setup::progress(total, "messages");
    let (mut seq_a, mut seq_t) = (0i64, 0i64);
    let t0 = Instant::now();
    loop {
        let due = streams.peek();
        let stamp = due.stamp;
        if stamp >= end {
            break;
        }
        // The poses first (the LHD's, and the truck's when due), then the sample they place,
        // then the truth: the truck detector judges the sample with both poses of its instant.
        let t = setup.timeline.scenario_time(stamp);
        if due.angle.is_some() {
            log.write(stamp, LHD_POSE, &lhd_pose_msg(sim, t, stamp, seq_a))?;
        }
        if due.truth {
            log.write(stamp, TRUCK_POSE, &truck_msg(sim, t, stamp, seq_t))?;
        }
        if let Some(k) = due.angle {
            let s = sim.inclination_sample_on(&setup.timeline, k);
            log.write(stamp, LHD_ANGLES, &inclination_msg(&s, stamp, seq_a))?;
            seq_a += 1;
            pb.inc(1);
        }
        if due.truth {
            if !cli.no_truth {
                log.write(stamp, SIM_TRUTH, &truth_msg(sim, t, stamp, seq_t))?;
            }
            seq_t += 1;
            pb.inc(1);
        }
        streams.advance(&due);
    }
    pb.finish_and_clear();
    let n = log.finish()?;
    eprintln!(
        "{PROGRAM}: wrote {n} messages ({seq_a} angle samples, {seq_t} truth/truck poses) to {} in {:.1} s",
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn live(cli: &Cli, setup: &sim_setup::Setup, truth_period: i64) -> Result<()> {
    let sim = &setup.sim;
    let url = cli
        .common
        .resolve_lcm_url(Some(setup.publishers.lcm_url.as_str()));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot open LCM")?;
    tracing::info!("LCM {}", lcm.url());
    let shutdown = Shutdown::install()?;
    let start = lhd_app::clock::now_utime();
    let stop_at = cli.sim.duration.map(|d| start + (d * 1e6) as i64);
    let scenario_end =
        (!setup.timeline.looped).then(|| setup.timeline.start_utime + setup.timeline.duration_us);
    let ap = sim.inclination_period_us();
    let target = 1e6 / ap as f64;
    let mut streams = Streams::new(start, ap, truth_period);
    let mut hb = Heartbeat::new(
        PROGRAM,
        Duration::from_secs_f64(setup.publishers.heartbeat_period_s),
    );
    let mut rate = RateMeter::new(Duration::from_secs(5));
    let (mut seq_a, mut seq_t, mut skipped, mut errors) = (0i64, 0i64, 0i64, 0i64);
    let mut last_warn: Option<Instant> = None;
    let mut last_report = Instant::now();
    let publish =
        |r: Result<(), lcm::Error>, what: &str, hb: &mut Heartbeat, errors: &mut i64| match r {
            Ok(()) => hb.published += 1,
            Err(e) => {
                *errors += 1;
                tracing::warn!("{what} not published: {e}");
            }
        };
    loop {
        let due = streams.peek();
        let stamp = due.stamp;
        if stop_at.is_some_and(|e| stamp > e) || scenario_end.is_some_and(|e| stamp > e) {
            break;
        }
        // Compute everything due at the instant first, then wait for it and only publish there.
        let angle = due.angle.map(|k| {
            let t = setup.timeline.scenario_time(stamp);
            (
                lhd_pose_msg(sim, t, stamp, seq_a),
                inclination_msg(&sim.inclination_sample_on(&setup.timeline, k), stamp, seq_a),
            )
        });
        let poses = due.truth.then(|| {
            let t = setup.timeline.scenario_time(stamp);
            let truck = truck_msg(sim, t, stamp, seq_t);
            let truth = (!cli.no_truth).then(|| truth_msg(sim, t, stamp, seq_t));
            (truck, truth)
        });
        if !sleep_until(stamp, &shutdown) {
            break;
        }
        // The poses first (the LHD's, and the truck's when due), then the sample they place,
        // then the truth: the truck detector judges the sample with both poses of its instant.
        if let Some((pose, _)) = &angle {
            publish(
                lcm.publish_msg(LHD_POSE, pose),
                "LHD pose",
                &mut hb,
                &mut errors,
            );
        }
        if let Some((truck, _)) = &poses {
            publish(
                lcm.publish_msg(TRUCK_POSE, truck),
                "truck pose",
                &mut hb,
                &mut errors,
            );
        }
        if let Some((_, msg)) = angle {
            publish(
                lcm.publish_msg(LHD_ANGLES, &msg),
                "angle sample",
                &mut hb,
                &mut errors,
            );
            rate.tick();
            seq_a += 1;
        }
        if let Some((_, truth)) = poses {
            if let Some(truth) = truth {
                publish(
                    lcm.publish_msg(SIM_TRUTH, &truth),
                    "truth",
                    &mut hb,
                    &mut errors,
                );
            }
            seq_t += 1;
        }
        streams.advance(&due);
        let now = lhd_app::clock::now_utime();
        skipped += streams.skip_past(now);
        let hz = rate.rate_hz();
        let behind = rate.total() as f64 > 3.0 * target
            && hz < setup.publishers.behind_warning_fraction * target;
        hb.set_counter("skipped_samples", skipped);
        hb.set_counter("publish_errors", errors);
        let (health, detail) = if behind {
            (
                Health::Degraded,
                format!("behind: {hz:.1} Hz of {target:.1} Hz"),
            )
        } else {
            (Health::Ok, format!("{hz:.1} Hz"))
        };
        if let Err(e) = hb.publish_if_due(&lcm, health, &detail, hz) {
            tracing::warn!("heartbeat not published: {e}");
        }
        if behind && last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
            tracing::warn!(
                "falling behind: {hz:.1} Hz of {target:.1} Hz, {skipped} instants skipped"
            );
            last_warn = Some(Instant::now());
        }
        if last_report.elapsed() > Duration::from_secs(10) {
            tracing::info!(
                "{seq_a} angle samples ({hz:.1} Hz), {seq_t} truth/truck poses, {skipped} skipped, {errors} errors"
            );
            last_report = Instant::now();
        }
    }
    eprintln!(
        "{PROGRAM}: {seq_a} angle samples and {seq_t} truth/truck poses published, {:.1} Hz at the end, {skipped} skipped, {errors} publish errors",
        rate.rate_hz()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The old order: the two arithmetic sequences merged by time, angles first on a tie.
    fn merged(after: i64, ap: i64, tp: i64, until: i64) -> Vec<(i64, bool)> {
        let mut v: Vec<(i64, bool)> = Vec::new();
        let mut k = next_slot(after, ap);
        while k * ap < until {
            v.push((k * ap, false));
            k += 1;
        }
        let mut k = next_slot(after, tp);
        while k * tp < until {
            v.push((k * tp, true));
            k += 1;
        }
        v.sort(); // (t, false) before (t, true): the angle sample first
        v
    }

    fn flattened(after: i64, ap: i64, tp: i64, until: i64) -> (Vec<(i64, bool)>, Vec<Due>) {
        let mut s = Streams::new(after, ap, tp);
        let (mut flat, mut batches) = (Vec::new(), Vec::new());
        loop {
            let d = s.peek();
            if d.stamp >= until {
                break;
            }
            if let Some(k) = d.angle {
                assert_eq!(k * ap, d.stamp, "angle slot off its instant");
                flat.push((d.stamp, false));
            }
            if d.truth {
                flat.push((d.stamp, true));
            }
            batches.push(d);
            s.advance(&d);
        }
        (flat, batches)
    }

    #[test]
    fn default_rates_put_every_truth_with_the_angle_sample_of_its_instant() {
        // 50 Hz angles, 10 Hz truth, starting mid-period.
        let after = 1_700_000_000_012_345;
        let until = after + 2_000_000;
        let (flat, batches) = flattened(after, 20_000, 100_000, until);
        assert_eq!(flat, merged(after, 20_000, 100_000, until));
        assert_eq!(batches.len(), 100);
        assert!(batches.windows(2).all(|w| w[0].stamp < w[1].stamp));
        let with_truth: Vec<&Due> = batches.iter().filter(|d| d.truth).collect();
        assert_eq!(with_truth.len(), 20);
        // A truth instant is never a batch of its own: computed with the angle sample, before
        // the wait, not after the angle sample is sent at the frame's instant.
        assert!(
            with_truth
                .iter()
                .all(|d| d.angle.is_some() && d.stamp % 100_000 == 0)
        );
    }

    #[test]
    fn rates_that_do_not_divide_give_the_same_messages_in_the_same_order() {
        for (ap, tp) in [
            (30_000, 100_000),
            (7_000, 3_000),
            (100_000, 100_000),
            (1, 1),
        ] {
            let after = 999_999;
            let until = after + 1_000_000;
            let (flat, batches) = flattened(after, ap, tp, until);
            assert_eq!(flat, merged(after, ap, tp, until), "periods {ap} / {tp}");
            assert!(batches.windows(2).all(|w| w[0].stamp < w[1].stamp));
            assert!(batches.iter().all(|d| d.angle.is_some() || d.truth));
        }
    }

    #[test]
    fn skip_past_drops_whole_missed_periods_of_both_streams() {
        let mut s = Streams::new(0, 20_000, 100_000);
        assert_eq!(s.peek().stamp, 20_000);
        // At 250 ms the instants at or before 230 ms (angles) and 150 ms (truth) are a whole
        // period late: angles 20..=220 (11) and truth 100 (1) are skipped.
        assert_eq!(s.skip_past(250_000), 12);
        let d = s.peek();
        assert_eq!(
            d,
            Due {
                stamp: 200_000,
                angle: None,
                truth: true
            }
        );
        s.advance(&d);
        assert_eq!(s.peek().stamp, 240_000);
    }
}
