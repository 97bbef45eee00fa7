//! `lhd-logger`: records LCM traffic into LCM log files that `lcm-logplayer` plays.
//!
//! Every channel (or those matching `--channels`, anchored as LCM does) goes into the file, with
//! LCM's receive time. Files rotate by size and time; an existing file is never overwritten
//! unless `--overwrite`; buffered events reach the OS every `flush_interval_s` and on
//! SIGINT/SIGTERM, so a stopped logger leaves a valid file. Sequence numbers of our message types
//! reveal lost messages per channel: counted, warned about, reported in the heartbeat and at the
//! end, per publisher (`seq.rs`: two loggers, or a replay beside the live system, are separate
//! streams). Each instance has its own heartbeat channel, `HEARTBEAT_LOGGER_<INSTANCE>`. By
//! default the files of a run rotate at `rotate_size_mib` and the oldest are deleted to keep the
//! run under `max_total_gib`. A full disk or unwritable file stops the logger with a clear error;
//! what was written stays valid (the file is cut back to its last complete event).
//!
//! Threads: the main thread receives (LCM handler: count, check sequence, queue); a writer
//! thread writes, flushes and rotates, so a slow disk does not stall reception.

mod naming;
mod seq;
mod writer;

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::exit::{Exit, UsageContext, usage};
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_app::shutdown::Shutdown;
use serde::Deserialize;

use crate::naming::{Names, Naming};
use crate::seq::{SeqEvent, Tracker};
use crate::writer::{Msg, WriterConfig, WriterShared};

const EXAMPLES: &str = "\
Examples:
  lhd-logger rec.lcmlog                                        # every channel into rec.lcmlog, until Ctrl-C
  lhd-logger rec.lcmlog --overwrite --duration 2               # replace rec.lcmlog; stop after 2 s
  lhd-logger --channels 'LIDAR_POINTS|LHD_ANGLES' --duration 2 # automatically named files in logs/
  lhd-logger big.lcmlog --duration 2 --set logger.rotate_size_mib=256 --set logger.max_total_gib=2

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(version, about = "Record LCM traffic into LCM log files", after_help = EXAMPLES)]
struct Cli {
    /// The log file (rotation continues with FILE.01, FILE.02, ...). Default: automatically
    /// named files in `logger.output_dir` (see `logger.naming`).
    file: Option<PathBuf>,
    /// Replace existing files instead of refusing to start.
    #[arg(long)]
    overwrite: bool,
    /// Channels to record (regular expression, anchored). Default: `logger.channels`.
    #[arg(long)]
    channels: Option<String>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// At the end, print the counts as one JSON object on stdout (for scripts).
    #[arg(long)]
    json_summary: bool,
    #[command(flatten)]
    common: CommonArgs,
}

/// The `[logger]` section of `config/logger.toml` (documented there).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoggerConfig {
    lcm_url: String,
    channels: String,
    output_dir: PathBuf,
    prefix: String,
    naming: Naming,
    instance: String,
    rotate_size_mib: f64,
    max_total_gib: f64,
    rotate_interval_s: f64,
    flush_interval_s: f64,
    fsync: bool,
    max_backlog_mib: f64,
    queue_capacity: usize,
    heartbeat_period_s: f64,
    max_gap_warnings: u64,
    seq_gap_limit: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    logger: LoggerConfig,
    #[serde(default)]
    #[allow(dead_code)] // lhd-replay's section: checked by lhd-replay
    replay: Option<serde::de::IgnoredAny>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    lhd_app::exit::report("lhd-logger", run(cli))
}

/// Consecutive failures of LCM's dispatch before the logger gives up (a single one is usually a
/// signal interrupting the wait).
const MAX_HANDLE_ERRORS: u32 = 20;

fn check_non_negative(name: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(usage(format!(
            "logger.{name} must be a non-negative number, got {v}"
        )));
    }
    Ok(())
}

/// Checks the configuration values serde cannot.
fn validate(cfg: &LoggerConfig) -> Result<()> {
    for (name, v) in [
        ("rotate_size_mib", cfg.rotate_size_mib),
        ("max_total_gib", cfg.max_total_gib),
        ("rotate_interval_s", cfg.rotate_interval_s),
        ("flush_interval_s", cfg.flush_interval_s),
        ("max_backlog_mib", cfg.max_backlog_mib),
        ("heartbeat_period_s", cfg.heartbeat_period_s),
    ] {
        check_non_negative(name, v)?;
    }
    if cfg.queue_capacity == 0 {
        return Err(usage("logger.queue_capacity must be at least 1"));
    }
    if cfg.max_total_gib > 0.0 {
        if cfg.rotate_size_mib <= 0.0 {
            return Err(usage(
                "logger.max_total_gib needs rotation by size: set logger.rotate_size_mib > 0 \
                 (or logger.max_total_gib = 0 to keep every file)",
            ));
        }
        if cfg.max_total_gib * 1024.0 < 2.0 * cfg.rotate_size_mib {
            return Err(usage(format!(
                "logger.max_total_gib = {} holds less than two files of logger.rotate_size_mib = {}",
                cfg.max_total_gib, cfg.rotate_size_mib
            )));
        }
    }
    // Validate the regex the way LCM will use it (anchored).
    regex::Regex::new(&format!("^(?:{})$", cfg.channels))
        .with_context(|| format!("channels {:?} is not a regular expression", cfg.channels))
        .usage()?;
    Ok(())
}

/// The folder a log file goes into (`.` for a bare file name).
fn folder_of(file: &Path) -> &Path {
    match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The URL to listen on, with a large receive buffer asked for when a udpm URL has none.
fn listen_url(url: Option<String>) -> Option<String> {
    let url = url?;
    match url.parse::<lcm::udpm::UdpmUrl>() {
        Ok(u) if u.recv_buf_size.is_none() => {
            let u = u.with_recv_buf_size(lcm::udpm::LARGE_RECV_BUF);
            tracing::info!(
                "asking for a {} byte receive buffer: {u}",
                lcm::udpm::LARGE_RECV_BUF
            );
            Some(u.to_string())
        }
        _ => Some(url),
    }
}

fn run(cli: Cli) -> Result<Exit> {
    let (cfg, _): (FileConfig, _) = cli.common.load_config("logger.toml")?;
    let mut cfg = cfg.logger;
    if let Some(c) = &cli.channels {
        cfg.channels = c.clone();
    }
    validate(&cfg)?;
    if let Some(d) = cli.duration
        && !(d.is_finite() && d >= 0.0)
    {
        return Err(usage(format!(
            "--duration must be a non-negative number of seconds, got {d}"
        )));
    }

    // A file-size limit (ulimit -f) must give a write error, not kill us mid-event.
    let xfsz = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGXFSZ, xfsz.clone())
        .context("cannot install the SIGXFSZ handler")?;
    let shutdown = Shutdown::install()?;

    // The bus first: a URL that cannot be used stops the logger before it creates anything.
    let url = listen_url(cli.common.resolve_lcm_url(Some(&cfg.lcm_url)));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot create the LCM instance")?;

    let names = match &cli.file {
        Some(f) => {
            lhd_app::output::writable_dir(folder_of(f))?;
            Names::explicit(f, cli.overwrite)
        }
        None => {
            lhd_app::output::writable_dir(&cfg.output_dir)?;
            Names::automatic(&cfg.output_dir, &cfg.prefix, cfg.naming, cli.overwrite)
        }
    };

    // The first file is opened before anything is received: a bad path fails at once.
    let shared = Arc::new(WriterShared::default());
    let (tx, rx) = crossbeam_channel::unbounded::<Msg>();
    let wcfg = WriterConfig {
        rotate_size: (cfg.rotate_size_mib * 1024.0 * 1024.0) as u64,
        rotate_interval: Duration::from_secs_f64(cfg.rotate_interval_s),
        flush_interval: Duration::from_secs_f64(cfg.flush_interval_s),
        fsync: cfg.fsync,
        max_total: (cfg.max_total_gib * 1024.0 * 1024.0 * 1024.0) as u64,
    };
    // A file that cannot be created (it exists, the folder is missing) is the user's to fix.
    let writer = writer::Writer::start(names, wcfg, shared.clone()).usage()?;
    tracing::info!(
        "recording channels {:?} from {} into {}",
        cfg.channels,
        lcm.url(),
        writer.first_path().display()
    );
    let writer_thread = std::thread::Builder::new()
        .name("log-writer".into())
        .spawn(move || writer.run(rx))
        .context("cannot start the writer thread")?;

    // Reception: count, check sequence numbers, queue for the writer.
    let tracker = Rc::new(RefCell::new(Tracker::new(cfg.seq_gap_limit)));
    let rate = Rc::new(RefCell::new(RateMeter::new(Duration::from_secs(2))));
    let backlog_limit = (cfg.max_backlog_mib * 1024.0 * 1024.0) as u64;
    let dropped = Rc::new(RefCell::new(0u64));
    let sub = {
        let tracker = tracker.clone();
        let rate = rate.clone();
        let dropped = dropped.clone();
        let shared = shared.clone();
        let max_warn = cfg.max_gap_warnings;
        let mut warned: std::collections::HashMap<String, u64> = Default::default();
        lcm.subscribe(&cfg.channels, move |m| {
            rate.borrow_mut().tick();
            let ev = tracker.borrow_mut().record(m.channel, m.data);
            if let Some(ev) = ev {
                let n = warned.entry(m.channel.to_owned()).or_default();
                *n += 1;
                if *n <= max_warn {
                    match ev {
                        SeqEvent::Gap {
                            after,
                            next,
                            missing,
                        } => tracing::warn!(
                            "{}: {missing} messages lost (seq {after} then {next})",
                            m.channel
                        ),
                        SeqEvent::NewStream {
                            first,
                            publisher,
                            streams,
                        } => tracing::warn!(
                            "{}: another sequence starts at {first}{} ({streams} streams on this \
                             channel: a second publisher, or one that restarted); gaps are \
                             counted per stream",
                            m.channel,
                            publisher.map(|p| format!(" from {p}")).unwrap_or_default()
                        ),
                    }
                    if *n == max_warn {
                        tracing::warn!("{}: further sequence warnings suppressed", m.channel);
                    }
                }
            }
            let len = m.data.len() as u64;
            if shared.backlog.load(Ordering::Relaxed) + len > backlog_limit {
                let mut d = dropped.borrow_mut();
                *d += 1;
                if *d <= 10 || d.is_power_of_two() {
                    tracing::error!(
                        "writer is {} bytes behind (limit {backlog_limit}): message on {} dropped ({} so far)",
                        shared.backlog.load(Ordering::Relaxed),
                        m.channel,
                        *d
                    );
                }
                return;
            }
            shared.backlog.fetch_add(len, Ordering::Relaxed);
            // The writer only hangs up after a failure, which the main loop notices.
            let _ = tx.send(Msg {
                recv_utime: m.recv_utime,
                channel: m.channel.to_owned(),
                data: m.data.to_vec(),
            });
        })
        .context("cannot subscribe")?
    };
    sub.set_queue_capacity(cfg.queue_capacity)
        .context("cannot set the subscription's queue capacity")?;

    let instance = if cfg.instance.is_empty() {
        std::process::id().to_string()
    } else {
        cfg.instance.clone()
    };
    let mut hb = (cfg.heartbeat_period_s > 0.0).then(|| {
        Heartbeat::for_instance(
            "logger",
            &instance,
            Duration::from_secs_f64(cfg.heartbeat_period_s),
        )
    });
    if let Some(hb) = &hb {
        tracing::info!("heartbeat on {}", hb.channel());
    }
    let started = Instant::now();
    let deadline = cli.duration.map(|d| started + Duration::from_secs_f64(d));
    let mut lost_at_last_hb = 0u64;
    let mut lcm_error = None;
    let mut handle_errors = 0u32;
    while !shutdown.requested() && !shared.failed.load(Ordering::SeqCst) {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        match lcm.handle_timeout(Duration::from_millis(100)) {
            Ok(_) => handle_errors = 0,
            // A signal interrupts the wait (liblcm returns -1 on EINTR): not a failure.
            Err(_) if shutdown.requested() => break,
            Err(e) => {
                handle_errors += 1;
                if handle_errors >= MAX_HANDLE_ERRORS {
                    lcm_error = Some(e);
                    break;
                }
                tracing::debug!("lcm_handle_timeout: {e} (retrying)");
            }
        }
        if let Some(hb) = &mut hb
            && hb.due(Instant::now())
        {
            let t = tracker.borrow();
            hb.received = t.received() as i64;
            hb.dropped = (t.lost() + *dropped.borrow()) as i64;
            for (ch, c) in &t.channels {
                hb.set_counter(&format!("{ch}.received"), c.received as i64);
                hb.set_counter(&format!("{ch}.lost"), c.lost as i64);
            }
            hb.set_counter("written", shared.written.load(Ordering::Relaxed) as i64);
            hb.set_counter("files", shared.files.load(Ordering::Relaxed) as i64);
            hb.set_counter("dropped_backlog", *dropped.borrow() as i64);
            let lost = t.lost() + *dropped.borrow();
            let (health, detail) = if lost > lost_at_last_hb {
                (
                    Health::Degraded,
                    format!(
                        "{} messages lost since the last heartbeat",
                        lost - lost_at_last_hb
                    ),
                )
            } else {
                (
                    Health::Ok,
                    format!(
                        "{} messages written",
                        shared.written.load(Ordering::Relaxed)
                    ),
                )
            };
            lost_at_last_hb = lost;
            // The heartbeat's rate is the rate of recorded messages (the logger's "loop").
            let r = rate.borrow_mut().rate_hz();
            drop(t);
            if let Err(e) = hb.publish_if_due(&lcm, health, &detail, r) {
                tracing::warn!("heartbeat not published: {e}");
            }
        }
    }
    // Stop receiving, let the writer drain its queue and flush.
    drop(sub);
    let written = writer_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let t = tracker.borrow();
    let dropped = *dropped.borrow();
    eprintln!(
        "lhd-logger: {} messages received, {} written to {} file(s), {} lost (sequence gaps), {} dropped (writer behind)",
        t.received(),
        written.events,
        written.files.len(),
        t.lost(),
        dropped
    );
    for (ch, c) in &t.channels {
        eprintln!(
            "  {ch}: {} received, {} written, {} lost in {} gaps{}",
            c.received,
            written.per_channel.get(ch).copied().unwrap_or(0),
            c.lost,
            c.gaps,
            if c.streams > 1 {
                format!(", {} sequence streams (publishers, or restarts)", c.streams)
            } else {
                String::new()
            }
        );
    }
    for f in &written.files {
        if written.deleted.contains(f) {
            eprintln!("  file {} (deleted: logger.max_total_gib)", f.display());
        } else {
            eprintln!("  file {}", f.display());
        }
    }
    if cli.json_summary {
        let summary = serde_json::json!({
            "received": t.received(),
            "written": written.events,
            "lost": t.lost(),
            "dropped": dropped,
            "files": written.files,
            "deleted": written.deleted,
            "channels": t.channels,
            "written_per_channel": written.per_channel,
            "error": written.error,
        });
        println!("{summary}");
    }
    if let Some(e) = written.error {
        bail!("{e}");
    }
    if let Some(e) = lcm_error {
        return Err(e).context("receiving failed");
    }
    Ok(Exit::Ok)
}
