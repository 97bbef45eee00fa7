//! `lidar-publisher`: LiDAR scans (`point_cloud_t`) on `LIDAR_POINTS`, from the simulated mine
//! (default) or from a folder of recorded PCD/PLY scans (`--scans DIR`).
//!
//! Simulated scans follow the shared time model of `sim_setup.rs`: a scan is stamped at an
//! epoch-aligned instant (k / rate), shows the scene as it is at that instant, is computed and
//! encoded before that instant and published when it comes. By default the computation starts
//! just in time (`schedule.rs`: a lead adapted to the recent compute times), not right after the
//! previous publication, so the simulator does not take the cores while a detector processes
//! the scan just published; `publishers.lidar_schedule = "ahead"` restores the old behaviour.
//! When computing falls behind, the late instants are skipped (counted, warned about, the
//! heartbeat turns DEGRADED) rather than published late.
//! `--out FILE` writes the scans into an LCM log instead, as fast as they can be computed.
//!
//! Several simulated LiDARs (`[[lidars]]` in `config/sim.toml`): each sensor's scans are published
//! on its own `channel` with `frame` = its `id` and `utime` = the scan's instant plus the
//! sensor's clock offset, each at its own rate on the shared epoch-aligned grid
//! (`lhd_sim_wire::LidarStream`, which `lhd-eval`'s in-process feed streams the same way). Scans
//! due at the same instant are computed together before it and published together at it, in
//! sensor order.

mod scans;
mod schedule;
mod sim_setup;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_app::shutdown::Shutdown;
use lhd_msgs::PointCloud;
use lhd_msgs::channels::LIDAR_POINTS;
use lhd_sim_wire::LidarStream;
use lhd_sim_wire::messages;

use crate::schedule::{ScheduleConfig, Scheduler};
use crate::sim_setup::{LogOut, SimArgs, next_slot, sleep_until};

const PROGRAM: &str = "lidar-publisher";

const EXAMPLES: &str = "\
Examples:
  lidar-publisher                                              # simulated scans at 10 Hz, until Ctrl-C
  lidar-publisher --scenario config/scenarios/wall_left.toml --duration 3
  lidar-publisher --out scans.lcmlog --duration 2 --overwrite  # 2 s of scans into a log, faster than real time
  lidar-publisher --duration 2 --set lidar.rate_hz=5

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Publish LiDAR scans from the simulated mine or from PCD/PLY files",
    after_help = EXAMPLES
)]
struct Cli {
    /// Publish the PCD/PLY files of this folder (sorted by name) instead of simulating.
    #[arg(long, value_name = "DIR")]
    scans: Option<PathBuf>,
    /// With `--scans`: start again after the last file.
    #[arg(long = "loop")]
    loop_scans: bool,
    /// Scan rate, Hz. Default: `lidar.rate_hz` (simulated) or `publishers.scans_rate_hz` (files).
    #[arg(long)]
    rate: Option<f64>,
    /// Add the simulator's ground-truth role of every point (environment, bucket, machine,
    /// other) to the messages. Off by default: a real LiDAR does not know.
    #[arg(long)]
    with_roles: bool,
    /// The LCM channel (of the first simulated LiDAR; default: its `channel` in the
    /// configuration, LIDAR_POINTS; the others publish on theirs).
    #[arg(long, default_value = LIDAR_POINTS)]
    channel: String,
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

/// A recorded scan's message (its `frame` the first LiDAR's default id).
fn cloud(points: &[[f32; 3]], utime: i64, seq: i64) -> PointCloud {
    messages::cloud(points, messages::LIDAR_ID, utime, seq)
}

fn run(cli: Cli) -> Result<()> {
    if let Some(r) = cli.rate
        && !(r > 0.0 && r <= 1000.0)
    {
        return Err(lhd_app::exit::usage("--rate must be in (0, 1000] Hz"));
    }
    let extra: Vec<String> = cli
        .rate
        .map(|r| format!("lidar.rate_hz={r}"))
        .into_iter()
        .collect();
    let (mut table, path) = sim_setup::config_table(&cli.common, &extra)?;
    let schedule =
        ScheduleConfig::take_from(&mut table).with_context(|| format!("{}", path.display()))?;
    if let Some(dir) = cli.scans.clone() {
        return run_scans(&cli, &dir, schedule);
    }
    let setup = sim_setup::load(&cli.common, &cli.sim, &extra)?;
    for s in sensors(&cli, &setup.sim) {
        tracing::info!(
            "LiDAR `{}`: {} rays per scan at {} Hz on {}{}",
            s.id,
            setup.sim.lidars()[s.index].num_rays(),
            1e6 / s.period_us as f64,
            s.channel,
            if s.offset_us != 0 {
                format!(", clock {:+} µs", s.offset_us)
            } else {
                String::new()
            }
        );
    }
    match &cli.sim.out {
        Some(out) => offline(&cli, &setup, out),
        None => live(&cli, &setup, schedule),
    }
}

fn lcm_for(cli: &Cli, from_config: &str) -> Result<lcm::Lcm> {
    let url = cli.common.resolve_lcm_url(Some(from_config));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot open LCM")?;
    tracing::info!("LCM {}", lcm.url());
    Ok(lcm)
}

/// The simulated LiDARs as the publisher streams them (`--channel` moves the first).
fn sensors(cli: &Cli, sim: &lhd_sim::Simulation) -> Vec<LidarStream> {
    let mut s = LidarStream::all(sim);
    if let Some(first) = s.first_mut()
        && cli.channel != LIDAR_POINTS
    {
        first.channel = cli.channel.clone();
    }
    s
}

/// Every sensor's scan instants in `[begin, end)`, in time order (ties in sensor order).
fn instants(sensors: &[LidarStream], begin: i64, end: i64) -> Vec<(i64, usize)> {
    let mut out = Vec::new();
    for (j, s) in sensors.iter().enumerate() {
        let p = s.period_us;
        let first = -((-begin).div_euclid(p)); // ceil(begin / period)
        let last = (end - 1).div_euclid(p);
        out.extend((first..=last).map(|k| (k * p, j)));
    }
    out.sort();
    out
}

fn offline(cli: &Cli, setup: &sim_setup::Setup, out: &std::path::Path) -> Result<()> {
    let sim = &setup.sim;
    let sensors = sensors(cli, sim);
    let (begin, end) = sim_setup::offline_span(&cli.sim, setup);
    let events = instants(&sensors, begin, end);
    let mut log = LogOut::create(out, cli.sim.overwrite)?;
    let pb = sim_setup::progress(events.len() as u64, "scans");
    let t0 = Instant::now();
    let mut seqs = vec![0i64; sensors.len()];
    for (stamp, j) in events {
        let s = &sensors[j];
        let t = setup.timeline.scenario_time(stamp);
        log.write(
            stamp,
            &s.channel,
            &s.scan(sim, t, stamp, seqs[j], cli.with_roles),
        )?;
        seqs[j] += 1;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let n = log.finish()?;
    let secs = t0.elapsed().as_secs_f64();
    eprintln!(
        "{PROGRAM}: wrote {n} scans ({:.1} s of scenario time) to {} in {secs:.1} s ({:.1} scans/s)",
        (end - begin) as f64 / 1e6,
        out.display(),
        n as f64 / secs.max(1e-9)
    );
    Ok(())
}

/// Publishing statistics and their reporting.
struct Stats {
    hb: Heartbeat,
    rate: RateMeter,
    target_hz: f64,
    warn_fraction: f64,
    skipped: i64,
    errors: i64,
    compute_sum: Duration,
    computed: u64,
    /// Scans ready only after their instant, the worst lateness (µs), the current lead (µs).
    late: i64,
    worst_late_us: i64,
    lead_us: i64,
    last_report: Instant,
    last_warn: Option<Instant>,
}

impl Stats {
    fn new(period_s: f64, target_hz: f64, warn_fraction: f64) -> Self {
        Self {
            hb: Heartbeat::new(PROGRAM, Duration::from_secs_f64(period_s)),
            rate: RateMeter::new(Duration::from_secs(5)),
            target_hz,
            warn_fraction,
            skipped: 0,
            errors: 0,
            compute_sum: Duration::ZERO,
            computed: 0,
            late: 0,
            worst_late_us: 0,
            lead_us: 0,
            last_report: Instant::now(),
            last_warn: None,
        }
    }

    fn behind(&mut self) -> bool {
        let warmed_up = self.rate.total() as f64 > self.target_hz * 3.0;
        warmed_up && self.rate.rate_hz() < self.warn_fraction * self.target_hz
    }

    fn schedule(&mut self, s: &Scheduler) {
        self.late = s.late;
        self.worst_late_us = s.worst_late_us;
        self.lead_us = s.lead_us();
    }

    fn after_publish(&mut self, lcm: &lcm::Lcm, points: usize) {
        let behind = self.behind();
        let rate = self.rate.rate_hz();
        let mean_ms = self.compute_sum.as_secs_f64() * 1e3 / self.computed.max(1) as f64;
        self.hb.set_counter("skipped_scans", self.skipped);
        self.hb.set_counter("publish_errors", self.errors);
        self.hb.set_counter("points_last_scan", points as i64);
        self.hb
            .set_counter("compute_us_mean", (mean_ms * 1e3) as i64);
        self.hb.set_counter("late_scans", self.late);
        self.hb.set_counter("lead_us", self.lead_us);
        let (health, detail) = if behind {
            (
                Health::Degraded,
                format!(
                    "behind: {rate:.1} Hz of {:.1} Hz, {mean_ms:.0} ms per scan",
                    self.target_hz
                ),
            )
        } else {
            (
                Health::Ok,
                format!("{rate:.1} Hz, {mean_ms:.0} ms per scan"),
            )
        };
        if let Err(e) = self.hb.publish_if_due(lcm, health, &detail, rate) {
            tracing::warn!("heartbeat not published: {e}");
        }
        if behind
            && self
                .last_warn
                .is_none_or(|t| t.elapsed() > Duration::from_secs(5))
        {
            tracing::warn!(
                "falling behind: {rate:.1} Hz achieved of {:.1} Hz ({} scans skipped, {mean_ms:.0} ms per scan)",
                self.target_hz,
                self.skipped
            );
            self.last_warn = Some(Instant::now());
        }
        if self.last_report.elapsed() > Duration::from_secs(10) {
            tracing::info!(
                "{} scans published, {rate:.2} Hz (target {:.1}), {mean_ms:.1} ms per scan, lead {:.1} ms, {} late, {} skipped, {} errors",
                self.hb.published,
                self.target_hz,
                self.lead_us as f64 / 1e3,
                self.late,
                self.skipped,
                self.errors
            );
            self.last_report = Instant::now();
        }
    }

    fn summary(&mut self) {
        let mean_ms = self.compute_sum.as_secs_f64() * 1e3 / self.computed.max(1) as f64;
        eprintln!(
            "{PROGRAM}: {} scans published, {:.2} Hz at the end, {mean_ms:.1} ms per scan, lead {:.1} ms, {} ready late (worst {:.1} ms), {} skipped, {} publish errors",
            self.hb.published,
            self.rate.rate_hz(),
            self.lead_us as f64 / 1e3,
            self.late,
            self.worst_late_us as f64 / 1e3,
            self.skipped,
            self.errors
        );
    }
}

/// Encodes a message before its instant, so that publishing it is only the sending.
fn encode(msg: &PointCloud, stats: &mut Stats, seq: i64) -> Option<Vec<u8>> {
    match lcm::Message::encode(msg) {
        Ok(d) => Some(d),
        Err(e) => {
            stats.errors += 1;
            tracing::warn!("scan {seq} not encoded: {e}");
            None
        }
    }
}

/// Publishes encoded bytes (if any), counting successes and errors.
fn publish(lcm: &lcm::Lcm, channel: &str, data: Option<&[u8]>, stats: &mut Stats, what: &str) {
    let Some(data) = data else { return };
    match lcm.publish(channel, data) {
        Ok(()) => {
            stats.hb.published += 1;
            stats.rate.tick();
        }
        Err(e) => {
            stats.errors += 1;
            tracing::warn!("{what} not published: {e}");
        }
    }
}

/// The elapsed time in whole microseconds.
fn micros(d: Duration) -> i64 {
    d.as_micros().min(i64::MAX as u128) as i64
}

fn live(cli: &Cli, setup: &sim_setup::Setup, schedule: ScheduleConfig) -> Result<()> {
    let sim = &setup.sim;
    let sensors = sensors(cli, sim);
    let lcm = lcm_for(cli, &setup.publishers.lcm_url)?;
    let shutdown = Shutdown::install()?;
    let fastest = sensors.iter().map(|s| s.period_us).min().unwrap_or(1);
    let start = lhd_app::clock::now_utime();
    let stop_at = cli.sim.duration.map(|d| start + (d * 1e6) as i64);
    let scenario_end =
        (!setup.timeline.looped).then(|| setup.timeline.start_utime + setup.timeline.duration_us);
    let mut stats = Stats::new(
        setup.publishers.heartbeat_period_s,
        sensors.iter().map(|s| 1e6 / s.period_us as f64).sum(),
        setup.publishers.behind_warning_fraction,
    );
    let mut sched = Scheduler::new(schedule, fastest);
    tracing::info!("scan computation scheduled {:?}", sched.policy());
    // The first scan's compute time is not known yet (and it is the slowest, caches are cold):
    // it gets at least a whole period, so it is not published late.
    let mut next: Vec<i64> = sensors
        .iter()
        .map(|s| next_slot(start + fastest.max(s.period_us), s.period_us))
        .collect();
    let mut seqs = vec![0i64; sensors.len()];
    loop {
        // The next instant, and every sensor due at it.
        let stamp = sensors
            .iter()
            .zip(&next)
            .map(|(s, k)| k * s.period_us)
            .min()
            .unwrap_or(i64::MAX);
        if stop_at.is_some_and(|e| stamp > e) || scenario_end.is_some_and(|e| stamp > e) {
            break;
        }
        let due: Vec<usize> = (0..sensors.len())
            .filter(|&j| next[j] * sensors[j].period_us == stamp)
            .collect();
        // Start computing `lead` before the instant (at once when that is already past).
        if !sleep_until(sched.start_of(stamp), &shutdown) {
            break;
        }
        let c0 = Instant::now();
        let started = lhd_app::clock::now_utime();
        let t = setup.timeline.scenario_time(stamp);
        let mut ready_scans = Vec::with_capacity(due.len());
        for &j in &due {
            let msg = sensors[j].scan(sim, t, stamp, seqs[j], cli.with_roles);
            ready_scans.push((j, encode(&msg, &mut stats, seqs[j]), msg.x.len()));
        }
        let compute = c0.elapsed();
        stats.compute_sum += compute;
        stats.computed += 1;
        let ready = lhd_app::clock::now_utime();
        tracing::debug!(
            "{} scan(s) at {stamp}: lead {} µs, started {} µs before the instant, computed in {} µs, ready {} µs before its instant",
            due.len(),
            sched.lead_us(),
            stamp - started,
            micros(compute),
            stamp - ready
        );
        sched.computed(micros(compute), stamp, ready);
        if !sleep_until(stamp, &shutdown) {
            break;
        }
        for (j, data, points) in ready_scans {
            let s = &sensors[j];
            publish(
                &lcm,
                &s.channel,
                data.as_deref(),
                &mut stats,
                &format!("scan {} of `{}`", seqs[j], s.id),
            );
            seqs[j] += 1;
            stats.schedule(&sched);
            stats.after_publish(&lcm, points);
        }
        let now = lhd_app::clock::now_utime();
        for &j in &due {
            let p = sensors[j].period_us;
            let n = next[j] + 1;
            if now >= n * p {
                // Too late for its next instant: skip to the first one still ahead.
                let nk = next_slot(now, p);
                stats.skipped += nk - n;
                next[j] = nk;
            } else {
                next[j] = n;
            }
        }
    }
    stats.summary();
    Ok(())
}

/// Reads scan files, counting the unreadable ones and the dropped NaN points. A file that
/// failed once is not read again (so `--loop` never spins on unreadable files).
#[derive(Debug, Default)]
struct ScanReader {
    bad: u64,
    nan: u64,
    failed: std::collections::BTreeSet<PathBuf>,
}

impl ScanReader {
    fn read(&mut self, f: &std::path::Path) -> Option<scans::Scan> {
        if self.failed.contains(f) {
            return None;
        }
        match scans::read(f) {
            Ok(s) => {
                if s.dropped_nan > 0 {
                    self.nan += s.dropped_nan as u64;
                    tracing::debug!(
                        "{}: {} non-finite points dropped",
                        f.display(),
                        s.dropped_nan
                    );
                }
                Some(s)
            }
            Err(e) => {
                self.bad += 1;
                self.failed.insert(f.to_path_buf());
                tracing::warn!("skipping scan (and in later loops): {e}");
                None
            }
        }
    }
}

fn run_scans(cli: &Cli, dir: &std::path::Path, schedule: ScheduleConfig) -> Result<()> {
    // The configuration is still read for the [publishers] settings.
    let (mut config, path) = sim_setup::load_sim_config(&cli.common, &[])?;
    let publishers = config
        .publishers
        .take()
        .with_context(|| format!("{}: no [publishers] section", path.display()))?;
    // At least one file must read, or this is an error naming each file's reason.
    let files = scans::ScanFolder::open(dir)?.files;
    let rate = cli.rate.unwrap_or(publishers.scans_rate_hz);
    let period = ((1e6 / rate).round() as i64).max(1);
    tracing::info!(
        "{} scan files in {} at {rate} Hz",
        files.len(),
        dir.display()
    );
    let mut reader = ScanReader::default();
    if let Some(out) = &cli.sim.out {
        let mut log = LogOut::create(out, cli.sim.overwrite)?;
        let begin = cli
            .sim
            .start_utime
            .unwrap_or_else(lhd_app::clock::now_utime);
        let pb = sim_setup::progress(files.len() as u64, "scans");
        let mut seq = 0i64;
        for f in &files {
            if let Some(s) = reader.read(f) {
                let stamp = begin + seq * period;
                let mut m = cloud(&s.points, stamp, seq);
                if let Some(i) = s.intensity {
                    m.num_intensity = i.len() as i32;
                    m.intensity = i;
                }
                log.write(stamp, &cli.channel, &m)?;
                seq += 1;
            }
            pb.inc(1);
        }
        pb.finish_and_clear();
        let n = log.finish()?;
        if n == 0 {
            bail!("no scan of {} could be read", dir.display());
        }
        eprintln!(
            "{PROGRAM}: wrote {n} scans to {} ({} unreadable files, {} NaN points dropped)",
            out.display(),
            reader.bad,
            reader.nan
        );
        return Ok(());
    }
    let lcm = lcm_for(cli, &publishers.lcm_url)?;
    let shutdown = Shutdown::install()?;
    let start = lhd_app::clock::now_utime();
    let stop_at = cli.sim.duration.map(|d| start + (d * 1e6) as i64);
    let mut stats = Stats::new(
        publishers.heartbeat_period_s,
        rate,
        publishers.behind_warning_fraction,
    );
    let mut sched = Scheduler::new(schedule, period);
    let mut k = next_slot(start, period);
    let mut seq = 0i64;
    'outer: loop {
        for f in &files {
            let stamp = k * period;
            if stop_at.is_some_and(|e| stamp > e) {
                break 'outer;
            }
            if !sleep_until(sched.start_of(stamp), &shutdown) {
                break 'outer;
            }
            let c0 = Instant::now();
            let Some(s) = reader.read(f) else { continue };
            let mut m = cloud(&s.points, stamp, seq);
            if let Some(i) = s.intensity {
                m.num_intensity = i.len() as i32;
                m.intensity = i;
            }
            let data = encode(&m, &mut stats, seq);
            let compute = c0.elapsed();
            stats.compute_sum += compute;
            stats.computed += 1;
            sched.computed(micros(compute), stamp, lhd_app::clock::now_utime());
            if !sleep_until(stamp, &shutdown) {
                break 'outer;
            }
            publish(
                &lcm,
                &cli.channel,
                data.as_deref(),
                &mut stats,
                &format!("scan {}", f.display()),
            );
            seq += 1;
            stats.hb.set_counter("unreadable_files", reader.bad as i64);
            stats
                .hb
                .set_counter("nan_points_dropped", reader.nan as i64);
            stats.schedule(&sched);
            stats.after_publish(&lcm, m.x.len());
            let now = lhd_app::clock::now_utime();
            k = if now >= (k + 1) * period {
                let nk = next_slot(now, period);
                stats.skipped += nk - (k + 1);
                nk
            } else {
                k + 1
            };
        }
        if !cli.loop_scans {
            break;
        }
        if reader.failed.len() == files.len() {
            bail!(
                "every scan file of {} became unreadable ({} files)",
                dir.display(),
                files.len()
            );
        }
    }
    stats.summary();
    eprintln!(
        "{PROGRAM}: {} unreadable files, {} NaN points dropped",
        reader.bad, reader.nan
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(period: i64) -> LidarStream {
        LidarStream {
            index: 0,
            id: "s".into(),
            channel: LIDAR_POINTS.into(),
            period_us: period,
            offset_us: 0,
        }
    }

    #[test]
    fn instants_of_several_rates_merge_in_time_order() {
        let s = [sensor(100_000), sensor(50_000), sensor(30_000)];
        let ev = instants(&s, 1_000_000, 1_200_000);
        let want = [
            (1_000_000, 0),
            (1_000_000, 1),
            (1_020_000, 2),
            (1_050_000, 1),
            (1_050_000, 2),
            (1_080_000, 2),
            (1_100_000, 0),
            (1_100_000, 1),
            (1_110_000, 2),
            (1_140_000, 2),
            (1_150_000, 1),
            (1_170_000, 2),
        ];
        assert_eq!(ev, want);
        // One sensor: its instants as before (k * period in [begin, end)).
        let one = instants(&[sensor(100_000)], 950_000, 1_250_000);
        assert_eq!(
            one.iter().map(|e| e.0).collect::<Vec<_>>(),
            [1_000_000, 1_100_000, 1_200_000]
        );
    }
}
