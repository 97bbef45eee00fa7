//! `lcm-example`: publishes numbered test messages, or listens and prints channel, size and rate.
//!
//! ```text
//! lcm-example listen  --channel-regex '.*' [--count N] [--lcm-url URL]
//! lcm-example publish --channel EXAMPLE --rate 10 --count 30 --size 1400000 [--lcm-url URL]
//! ```
//!
//! Payload: a big-endian `u32` sequence number, then filler bytes `(seq + i) as u8`, so the
//! listener can count missed and corrupt messages.

use std::collections::BTreeMap;
use std::collections::VecDeque;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use lcm::Lcm;
use lhd_app::exit::{Exit, UsageContext};

const EXAMPLES: &str = "\
Examples:
  lcm-example publish --channel EXAMPLE --rate 10 --count 20
  lcm-example publish --size 1400000 --rate 10 --count 10      # messages the size of a point cloud
  lcm-example listen --channel-regex 'EXAMPLE.*'               # until Ctrl-C

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(version, about = "Publish/subscribe example over LCM", after_help = EXAMPLES)]
struct Cli {
    /// LCM URL, e.g. udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304 (default:
    /// $LCM_DEFAULT_URL, else LCM's default). A listener of messages over about 100 kB needs
    /// `recv_buf_size=4194304` (or the system's default receive buffer raised, as
    /// scripts/setup.sh does), or the kernel drops them.
    #[arg(long, global = true, value_parser = lhd_app::cli::parse_lcm_url)]
    lcm_url: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Publish numbered messages at a fixed rate.
    Publish(PublishArgs),
    /// Print channel, size and rate of every message received.
    Listen(ListenArgs),
}

#[derive(Debug, clap::Args)]
struct PublishArgs {
    /// Channel to publish on.
    #[arg(long, default_value = "EXAMPLE")]
    channel: String,
    /// Messages per second.
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Number of messages (default: until interrupted).
    #[arg(long)]
    count: Option<u64>,
    /// Message size in bytes (at least 4: the sequence number).
    #[arg(long, default_value_t = 1000)]
    size: usize,
}

#[derive(Debug, clap::Args)]
struct ListenArgs {
    /// POSIX regex of the channels to listen to (whole name).
    #[arg(long, default_value = ".*")]
    channel_regex: String,
    /// Exit after this many messages (default: run until interrupted).
    #[arg(long)]
    count: Option<u64>,
    /// Fail when no message arrives for this many seconds (default: wait forever).
    #[arg(long)]
    idle_timeout: Option<f64>,
}

fn main() -> ExitCode {
    lhd_app::init_tracing(0);
    let cli = Cli::parse();
    lhd_app::exit::report("lcm-example", run(cli).map(|()| Exit::Ok))
}

fn run(cli: Cli) -> Result<()> {
    // Check the arguments before touching the network.
    match &cli.command {
        Command::Publish(args) => validate_publish(args).usage()?,
        Command::Listen(args) => {
            idle_timeout(args).usage()?;
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let lcm = Lcm::new(cli.lcm_url.as_deref()).context("creating the LCM instance")?;
    match cli.command {
        Command::Publish(args) => publish(&lcm, &args, &stop),
        Command::Listen(args) => listen(&lcm, &args, &stop),
    }
}

/// The payload of message `seq`: the sequence number, then a pattern derived from it.
fn payload(seq: u32, size: usize) -> Vec<u8> {
    let mut data: Vec<u8> = (0..size)
        .map(|i| seq.wrapping_add(i as u32) as u8)
        .collect();
    data[..4].copy_from_slice(&seq.to_be_bytes());
    data
}

/// The sequence number of a payload, and whether its filler is intact.
fn check_payload(data: &[u8]) -> Option<(u32, bool)> {
    let seq = u32::from_be_bytes(data.get(..4)?.try_into().ok()?);
    let intact = data
        .iter()
        .enumerate()
        .skip(4)
        .all(|(i, &b)| b == seq.wrapping_add(i as u32) as u8);
    Some((seq, intact))
}

fn validate_publish(args: &PublishArgs) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!(
            "--rate must be a positive number of messages per second, got {}",
            args.rate
        );
    }
    if args.size < 4 {
        bail!(
            "--size must be at least 4 bytes (the sequence number), got {}",
            args.size
        );
    }
    Ok(())
}

fn idle_timeout(args: &ListenArgs) -> Result<Option<Duration>> {
    args.idle_timeout
        .map(|s| {
            if s.is_finite() && s > 0.0 {
                Ok(Duration::from_secs_f64(s))
            } else {
                Err(anyhow::anyhow!(
                    "--idle-timeout must be positive seconds, got {s}"
                ))
            }
        })
        .transpose()
}

fn publish(lcm: &Lcm, args: &PublishArgs, stop: &AtomicBool) -> Result<()> {
    validate_publish(args)?;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    println!(
        "publishing {} messages of {} bytes on {} at {} Hz via {}",
        args.count.map_or("unlimited".to_owned(), |n| n.to_string()),
        args.size,
        args.channel,
        args.rate,
        lcm.url()
    );
    let start = Instant::now();
    let mut seq: u64 = 0;
    while args.count.is_none_or(|n| seq < n) && !stop.load(Ordering::Relaxed) {
        let due = start + period.mul_f64(seq as f64);
        // Sleep in short steps so Ctrl-C is seen at low rates too.
        while let Some(wait) = due.checked_duration_since(Instant::now()) {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(wait.min(Duration::from_millis(100)));
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let data = payload(seq as u32, args.size);
        lcm.publish(&args.channel, &data)
            .with_context(|| format!("publishing message {seq}"))?;
        seq += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    println!("published {seq} messages in {secs:.2} s");
    Ok(())
}

/// What the listener knows about one channel.
#[derive(Debug, Default)]
struct ChannelStats {
    received: u64,
    missed: u64,
    corrupt: u64,
    last_seq: Option<u32>,
    /// Arrival times of the last messages, for the rate.
    arrivals: VecDeque<Instant>,
}

impl ChannelStats {
    const RATE_WINDOW: usize = 10;

    /// Records one message; returns the sequence number and the current rate in Hz.
    fn record(&mut self, data: &[u8], now: Instant) -> (Option<u32>, Option<f64>) {
        self.received += 1;
        let seq = match check_payload(data) {
            Some((seq, intact)) => {
                if !intact {
                    self.corrupt += 1;
                }
                if let Some(last) = self.last_seq
                    && seq > last
                {
                    self.missed += u64::from(seq - last - 1);
                }
                self.last_seq = Some(seq);
                Some(seq)
            }
            None => {
                self.corrupt += 1;
                None
            }
        };
        self.arrivals.push_back(now);
        if self.arrivals.len() > Self::RATE_WINDOW {
            self.arrivals.pop_front();
        }
        let rate = match (self.arrivals.front(), self.arrivals.back()) {
            (Some(first), Some(last)) if self.arrivals.len() >= 2 && last > first => {
                Some((self.arrivals.len() - 1) as f64 / last.duration_since(*first).as_secs_f64())
            }
            _ => None,
        };
        (seq, rate)
    }
}

fn listen(lcm: &Lcm, args: &ListenArgs, stop: &AtomicBool) -> Result<()> {
    use std::cell::RefCell;
    use std::rc::Rc;

    let stats: Rc<RefCell<BTreeMap<String, ChannelStats>>> = Rc::default();
    let total = Rc::new(std::cell::Cell::new(0_u64));
    let (s, t) = (stats.clone(), total.clone());
    let _sub = lcm
        .subscribe(&args.channel_regex, move |m| {
            let mut stats = s.borrow_mut();
            let ch = stats.entry(m.channel.to_owned()).or_default();
            let (seq, rate) = ch.record(m.data, Instant::now());
            t.set(t.get() + 1);
            let seq = seq.map_or("-".to_owned(), |n| n.to_string());
            let rate = rate.map_or("-".to_owned(), |r| format!("{r:.1} Hz"));
            println!(
                "{}  {} bytes  seq {}  rate {}",
                m.channel,
                m.data.len(),
                seq,
                rate
            );
        })
        .context("subscribing")?;
    println!("listening to /{}/ via {}", args.channel_regex, lcm.url());

    let idle = idle_timeout(args)?;
    let mut last_message = Instant::now();
    while args.count.is_none_or(|n| total.get() < n) && !stop.load(Ordering::Relaxed) {
        if lcm.handle_timeout(Duration::from_millis(200))? {
            last_message = Instant::now();
        } else if let Some(idle) = idle
            && last_message.elapsed() >= idle
        {
            summary(&stats.borrow());
            bail!(
                "no message for {:.1} s after receiving {} (wanted {})",
                idle.as_secs_f64(),
                total.get(),
                args.count.map_or("any".to_owned(), |n| n.to_string())
            );
        }
    }
    summary(&stats.borrow());
    Ok(())
}

fn summary(stats: &BTreeMap<String, ChannelStats>) {
    for (channel, s) in stats {
        println!(
            "summary {channel}: received {} missed {} corrupt {}",
            s.received, s.missed, s.corrupt
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_check_out_and_damage_is_seen() {
        for (seq, size) in [(0, 4), (7, 5), (300, 1000)] {
            let mut p = payload(seq, size);
            assert_eq!(p.len(), size);
            assert_eq!(check_payload(&p), Some((seq, true)));
            if size > 4 {
                p[size - 1] ^= 1;
                assert_eq!(check_payload(&p), Some((seq, false)));
            }
        }
        assert_eq!(check_payload(&[1, 2, 3]), None);
    }

    #[test]
    fn stats_count_gaps_and_rate() {
        let mut s = ChannelStats::default();
        let t0 = Instant::now();
        assert_eq!(s.record(&payload(0, 8), t0), (Some(0), None));
        let (_, rate) = s.record(&payload(1, 8), t0 + Duration::from_millis(100));
        assert!((rate.unwrap() - 10.0).abs() < 1e-9);
        s.record(&payload(4, 8), t0 + Duration::from_millis(200));
        s.record(&[9], t0 + Duration::from_millis(300));
        assert_eq!((s.received, s.missed, s.corrupt), (4, 2, 1));
    }
}
