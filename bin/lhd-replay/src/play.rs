//! `lhd-replay play`: publishes a log with its original timing.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lcm_log::LogItem;
use lhd_app::cli::CommonArgs;
use lhd_app::exit::{Exit, UsageContext, usage};
use lhd_app::log_input::{LogInput, LogStats, check_not_empty, skip_line, summary_line};
use lhd_app::shutdown::Shutdown;
use regex::Regex;
use serde::Deserialize;

use crate::info::fmt_utime;

#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The log file (ours or lcm-logger's).
    log: PathBuf,
    /// Playback speed factor (2 = twice as fast). Default: `replay.speed` of the configuration.
    #[arg(long, short)]
    speed: Option<f64>,
    /// Publish as fast as possible, ignoring the timing.
    #[arg(long, conflicts_with = "speed")]
    fast: bool,
    /// Start again from the beginning (or --start) when the end is reached, until interrupted.
    #[arg(long = "loop")]
    looping: bool,
    /// Skip the first SECONDS of the log (from its first event).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    start: f64,
    /// Stop SECONDS after the log's first event.
    #[arg(long, value_name = "SECONDS")]
    end: Option<f64>,
    /// Only channels matching this regular expression (anchored, as LCM's).
    #[arg(long, default_value = ".*")]
    channels: String,
    /// Publish channels matching REGEX (anchored) under a new name; `$1` etc. refer to groups.
    /// Repeatable; the first matching rule applies. Example: `--rename 'LIDAR_POINTS=REPLAY_POINTS'`.
    #[arg(long, value_name = "REGEX=NEW")]
    rename: Vec<String>,
    /// No progress bar (it is shown only on a terminal anyway).
    #[arg(long)]
    no_progress: bool,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// The `[replay]` section of `config/logger.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReplayConfig {
    lcm_url: String,
    speed: f64,
    wait_slice_ms: u64,
    pause_poll_ms: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    replay: ReplayConfig,
    #[serde(default)]
    #[allow(dead_code)] // the logger's section: checked by lhd-logger
    logger: Option<serde::de::IgnoredAny>,
}

/// Prints a line above the progress bar, or on stderr when there is no bar.
fn say(pb: &ProgressBar, msg: impl AsRef<str>) {
    if pb.is_hidden() {
        eprintln!("{}", msg.as_ref());
    } else {
        pb.println(msg);
    }
}

struct Rename {
    re: Regex,
    to: String,
}

fn anchored(re: &str, what: &str) -> Result<Regex> {
    Regex::new(&format!("^(?:{re})$"))
        .with_context(|| format!("{what} {re:?} is not a regular expression"))
}

fn parse_renames(specs: &[String]) -> Result<Vec<Rename>> {
    specs
        .iter()
        .map(|s| {
            let Some((from, to)) = s.split_once('=') else {
                bail!("--rename {s:?}: expected REGEX=NEW");
            };
            if to.is_empty() {
                bail!("--rename {s:?}: the new name is empty");
            }
            Ok(Rename {
                re: anchored(from, "--rename")?,
                to: to.to_owned(),
            })
        })
        .collect()
}

fn renamed<'a>(rules: &[Rename], channel: &'a str) -> std::borrow::Cow<'a, str> {
    for r in rules {
        if r.re.is_match(channel) {
            return r.re.replace(channel, r.to.as_str());
        }
    }
    std::borrow::Cow::Borrowed(channel)
}

/// Puts the terminal in non-canonical, no-echo mode while alive (signals still work), so single
/// key presses reach us; restores it on drop.
struct KeyboardGuard {
    saved: nix::sys::termios::Termios,
}

impl KeyboardGuard {
    fn start(paused: Arc<AtomicBool>, shutdown: Shutdown) -> Option<Self> {
        use nix::sys::termios::{
            LocalFlags, SetArg, SpecialCharacterIndices, tcgetattr, tcsetattr,
        };
        let stdin = std::io::stdin();
        if !stdin.is_terminal() {
            return None;
        }
        let saved = tcgetattr(&stdin).ok()?;
        let mut raw = saved.clone();
        raw.local_flags
            .remove(LocalFlags::ICANON | LocalFlags::ECHO);
        raw.control_chars[SpecialCharacterIndices::VMIN as usize] = 1;
        raw.control_chars[SpecialCharacterIndices::VTIME as usize] = 0;
        tcsetattr(&stdin, SetArg::TCSANOW, &raw).ok()?;
        std::thread::spawn(move || {
            use std::io::Read;
            let mut b = [0u8; 1];
            let mut input = std::io::stdin();
            while let Ok(1) = input.read(&mut b) {
                match b[0] {
                    b' ' | b'p' => {
                        paused.fetch_xor(true, Ordering::SeqCst);
                    }
                    b'q' => {
                        shutdown.request();
                        break;
                    }
                    _ => {}
                }
            }
        });
        Some(Self { saved })
    }
}

impl Drop for KeyboardGuard {
    fn drop(&mut self) {
        let _ = nix::sys::termios::tcsetattr(
            std::io::stdin(),
            nix::sys::termios::SetArg::TCSANOW,
            &self.saved,
        );
    }
}

#[derive(Default)]
struct Counts {
    published: u64,
    per_channel: BTreeMap<String, u64>,
    publish_errors: u64,
    /// What the first pass read (the others read the same file again).
    first_pass: Option<LogStats>,
    passes: u64,
}

pub fn run(a: PlayArgs) -> Result<Exit> {
    let (cfg, _path): (FileConfig, _) = a.common.load_config("logger.toml")?;
    let cfg = cfg.replay;
    let speed = a.speed.unwrap_or(cfg.speed);
    let speed_ok = speed.is_finite() && speed > 0.0;
    if !a.fast && !speed_ok {
        return Err(usage(format!(
            "speed must be a positive number, got {speed}"
        )));
    }
    if !(a.start.is_finite() && a.start >= 0.0) {
        return Err(usage("--start must be a non-negative number of seconds"));
    }
    if let Some(end) = a.end
        && !(end.is_finite() && end > a.start)
    {
        return Err(usage("--end must be after --start"));
    }
    let filter = anchored(&a.channels, "--channels").usage()?;
    let renames = parse_renames(&a.rename).usage()?;
    // The log first: a missing file is reported before the bus is touched.
    drop(LogInput::open(&a.log)?);
    let url = a.common.resolve_lcm_url(Some(&cfg.lcm_url));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot create the LCM instance")?;
    let shutdown = Shutdown::install()?;
    let paused = Arc::new(AtomicBool::new(false));
    let slice = Duration::from_millis(cfg.wait_slice_ms.max(1));
    let pause_poll = Duration::from_millis(cfg.pause_poll_ms.max(1));

    let show_progress = !a.no_progress && std::io::stderr().is_terminal();
    let pb = if show_progress {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    pb.set_style(
        ProgressStyle::with_template("{bar:30.cyan/blue} {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let _keys = if show_progress {
        let k = KeyboardGuard::start(paused.clone(), shutdown.clone());
        if k.is_some() {
            say(&pb, "space: pause/resume, q: quit");
        }
        k
    } else {
        None
    };

    let mut n = Counts::default();
    'passes: loop {
        n.passes += 1;
        let mut log = LogInput::open(&a.log)?.quiet();
        pb.set_length(log.stats().file_bytes);
        let mut first_ts: Option<i64> = None;
        // Playback origin: wall-clock instant and log time of the first published event.
        let mut origin: Option<(Instant, i64)> = None;
        while let Some(item) = log.next_item()? {
            if n.passes == 1 {
                n.first_pass = Some(log.stats());
            }
            if shutdown.requested() {
                break 'passes;
            }
            let e = match item {
                LogItem::Event(e) => e,
                LogItem::Skipped(s) => {
                    if n.passes == 1 {
                        say(&pb, skip_line(&a.log, &s));
                    }
                    continue;
                }
            };
            let first = *first_ts.get_or_insert(e.timestamp_us);
            let rel_s = (e.timestamp_us - first) as f64 * 1e-6;
            if rel_s < a.start {
                continue;
            }
            if a.end.is_some_and(|end| rel_s > end) {
                break;
            }
            if !filter.is_match(&e.channel) {
                continue;
            }
            // Wait until the event is due (or while paused).
            loop {
                if shutdown.requested() {
                    break 'passes;
                }
                if paused.load(Ordering::SeqCst) {
                    pb.set_message(format!("PAUSED at log t+{rel_s:.2} s (space resumes)"));
                    let p0 = Instant::now();
                    while paused.load(Ordering::SeqCst) && !shutdown.requested() {
                        std::thread::sleep(pause_poll);
                    }
                    if let Some((w0, _)) = &mut origin {
                        *w0 += p0.elapsed();
                    }
                    continue;
                }
                if a.fast {
                    break;
                }
                let (w0, l0) = *origin.get_or_insert((Instant::now(), e.timestamp_us));
                let dt_us = (e.timestamp_us - l0).max(0) as f64 / speed;
                let due = w0 + Duration::from_secs_f64(dt_us * 1e-6);
                let now = Instant::now();
                if now >= due {
                    break;
                }
                std::thread::sleep((due - now).min(slice));
            }
            let channel = renamed(&renames, &e.channel);
            match lcm.publish(&channel, &e.data) {
                Ok(()) => {
                    n.published += 1;
                    *n.per_channel.entry(channel.into_owned()).or_default() += 1;
                }
                Err(err) => {
                    n.publish_errors += 1;
                    if n.publish_errors <= 10 {
                        say(&pb, format!("publish on {channel} failed: {err}"));
                    }
                }
            }
            pb.set_position(log.reader().offset());
            pb.set_message(format!(
                "log t+{rel_s:.2} s  {}  {} published{}",
                fmt_utime(e.timestamp_us),
                n.published,
                if n.passes > 1 {
                    format!("  pass {}", n.passes)
                } else {
                    String::new()
                }
            ));
        }
        if n.passes == 1 {
            let stats = log.stats();
            n.first_pass = Some(stats);
            if a.end.is_none() {
                // The whole file was read: one valid event at least, or it is an error.
                if stats.skipped_regions > 0 {
                    say(&pb, summary_line(&a.log, &stats));
                }
                check_not_empty(&a.log, &stats)?;
            }
        }
        if !a.looping {
            break;
        }
    }
    pb.finish_and_clear();
    drop(_keys);
    let interrupted = shutdown.requested();
    eprintln!(
        "played {}: {} messages published ({} passes){}",
        a.log.display(),
        n.published,
        n.passes,
        if interrupted { ", interrupted" } else { "" }
    );
    for (ch, c) in &n.per_channel {
        eprintln!("  {ch}: {c}");
    }
    if let Some(stats) = n.first_pass
        && stats.skipped_regions > 0
        && (interrupted || a.end.is_some())
    {
        eprintln!("{} (until where it stopped)", summary_line(&a.log, &stats));
    }
    if n.publish_errors > 0 {
        eprintln!("{} publish errors", n.publish_errors);
        return Ok(Exit::Failure);
    }
    Ok(Exit::Ok)
}
