//! `ouster-publisher`: an Ouster LiDAR's frames as `point_cloud_t` on `LIDAR_POINTS`.
//!
//! Live: receives the sensor's UDP lidar packets (`[ouster]` of `config/ouster-publisher.toml`:
//! port, multicast group, receive buffer), assembles whole frames with `lhd-ouster` and
//! publishes each one when its last column arrives, so at the sensor's rate.
//! `--pcap FILE` plays a capture through the same packet path: at its recorded pace (scaled by
//! `--speed`), or as fast as possible with `--fast`. `--out FILE` writes the frames into an LCM
//! log instead of publishing them (a capture then goes as fast as possible, stamped with its
//! recorded times).
//!
//! ```text
//! ouster-publisher --metadata sensor.json                      # live, on LCM
//! ouster-publisher --metadata sensor.json --pcap run.pcap      # replay on LCM
//! ouster-publisher --metadata sensor.json --pcap run.pcap --out run.lcmlog
//! ```

mod config;
mod pcap;
mod pipeline;
mod udp;

#[cfg(test)]
mod fixtures;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::shutdown::Shutdown;
use lhd_ouster::{FrameAssembler, SensorInfo};

use crate::config::Config;
use crate::pipeline::{Pipeline, Sink, Stamping};

/// Name of the program (heartbeat channel, config file).
pub const PROGRAM: &str = "ouster-publisher";

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Publish an Ouster LiDAR's frames (point_cloud_t) from its UDP packets or a pcap capture"
)]
struct Cli {
    /// The sensor's metadata JSON. Default: `ouster.metadata` of the configuration.
    #[arg(long, value_name = "FILE")]
    metadata: Option<PathBuf>,
    /// Play this capture (pcap or pcapng) instead of listening to the sensor.
    #[arg(long, value_name = "FILE")]
    pcap: Option<PathBuf>,
    /// With `--pcap`: playback speed factor of the recorded pace.
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    speed: f64,
    /// With `--pcap`: as fast as possible.
    #[arg(long)]
    fast: bool,
    /// Write the frames into this LCM log instead of publishing them.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Replace an existing `--out` file.
    #[arg(long)]
    overwrite: bool,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{PROGRAM}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn load_metadata(path: &Path) -> Result<SensorInfo> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the sensor metadata {}", path.display()))?;
    let info = SensorInfo::from_json(&text)
        .with_context(|| format!("sensor metadata {}", path.display()))?;
    tracing::info!(
        "{} {} firmware {}: {} x {} at {} Hz, profile {}, column window {:?}",
        info.prod_line,
        info.prod_sn,
        info.firmware,
        info.columns_per_frame,
        info.pixels_per_column,
        info.fps,
        info.profile.name(),
        info.column_window
    );
    Ok(info)
}

fn run(cli: Cli) -> Result<()> {
    if !(cli.speed > 0.0 && cli.speed.is_finite()) {
        bail!("--speed must be positive");
    }
    if let Some(d) = cli.duration
        && !(d >= 0.0 && d.is_finite())
    {
        bail!("--duration must be a number of seconds");
    }
    let (cfg, cfg_path): (Config, PathBuf) = cli.common.load_config("ouster-publisher.toml")?;
    cfg.validate()
        .with_context(|| format!("{}", cfg_path.display()))?;
    let meta_path = cfg.metadata_path(cli.metadata.as_deref(), &cfg_path)?;
    let info = load_metadata(&meta_path)?;
    let port = cfg.lidar_port(info.udp_port_lidar);
    let asm = FrameAssembler::new(&info, cfg.assembler()).context("frame assembler")?;
    let sink = match &cli.out {
        Some(p) => Sink::log(p, cli.overwrite)?,
        None => {
            let url = cli.common.resolve_lcm_url(Some(&cfg.output.lcm_url));
            let lcm = lcm::Lcm::new(url.as_deref()).context("cannot open LCM")?;
            tracing::info!("LCM {}", lcm.url());
            Sink::Lcm(lcm)
        }
    };
    let to_log = cli.out.is_some();
    let stamping = Stamping {
        source: cfg.time_source(),
        sensor_offset_us: (cfg.ouster.sensor_time_offset_s * 1e6).round() as i64,
        sensor_id: cfg.output.sensor_id.clone(),
        channel: cfg.output.channel.clone(),
    };
    let mut pipe = Pipeline::new(
        asm,
        sink,
        stamping,
        Duration::from_secs_f64(cfg.output.heartbeat_period_s),
        Duration::from_secs_f64(cfg.ouster.stale_after_s),
    );
    let shutdown = if to_log && cli.pcap.is_some() {
        Shutdown::never()
    } else {
        Shutdown::install()?
    };
    let stop_at = cli
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    let timeout = Duration::from_millis(cfg.ouster.frame_timeout_ms);
    match &cli.pcap {
        Some(path) => {
            let pace = if to_log || cli.fast {
                None
            } else {
                Some(cli.speed)
            };
            replay(&mut pipe, path, port, pace, &shutdown, stop_at)?;
        }
        None => {
            tracing::info!(
                "listening for lidar packets on {}:{port}{}",
                cfg.ouster.bind_address,
                if cfg.ouster.multicast_group.is_empty() {
                    String::new()
                } else {
                    format!(" (group {})", cfg.ouster.multicast_group)
                }
            );
            let sock = udp::bind(
                &cfg.ouster.bind_address,
                port,
                &cfg.ouster.multicast_group,
                cfg.ouster.recv_buffer_bytes,
                Duration::from_millis(20),
            )?;
            live(&mut pipe, &sock, timeout, &shutdown, stop_at)?;
        }
    }
    pipe.flush(None)?;
    let frames = pipe.frames_out();
    let summary = pipe.finish()?;
    match &cli.out {
        Some(p) => eprintln!("{PROGRAM}: wrote {} ({summary})", p.display()),
        None => eprintln!("{PROGRAM}: {summary}"),
    }
    if frames == 0 {
        bail!(
            "no whole frame was assembled (wrong metadata for these packets? see the counts above)"
        );
    }
    Ok(())
}

/// Plays a capture's packets to `port` through the pipeline, at `pace` times the recorded
/// pace (or as fast as possible), each stamped with its capture time (`pace` = None, i.e. into
/// a log) or with the time it is replayed.
fn replay(
    pipe: &mut Pipeline,
    path: &Path,
    port: u16,
    pace: Option<f64>,
    shutdown: &Shutdown,
    stop_at: Option<Instant>,
) -> Result<()> {
    let mut src = pcap::PcapSource::open(path)?;
    let mut other_port = 0u64;
    let mut first: Option<(i64, Instant)> = None;
    while let Some(d) = src.next_datagram() {
        if shutdown.requested() || stop_at.is_some_and(|t| Instant::now() >= t) {
            break;
        }
        if d.dst_port != port {
            other_port += 1;
            continue;
        }
        let host_utime = match pace {
            None => d.utime,
            Some(speed) => {
                let (t0, w0) = *first.get_or_insert((d.utime, Instant::now()));
                let due = w0 + Duration::from_secs_f64((d.utime - t0).max(0) as f64 / 1e6 / speed);
                while Instant::now() < due {
                    if shutdown.requested() {
                        return Ok(());
                    }
                    pipe.heartbeat();
                    std::thread::sleep((due - Instant::now()).min(Duration::from_millis(20)));
                }
                lhd_app::clock::now_utime()
            }
        };
        pipe.packet(&d.payload, host_utime)?;
        pipe.heartbeat();
    }
    let s = src.stats();
    tracing::info!(
        "{}: {} records, {other_port} datagrams to other ports skipped, {} not UDP, {} IP fragments ({} datagrams reassembled, {} bad){}",
        path.display(),
        s.records,
        s.not_udp,
        s.fragments,
        s.reassembled,
        s.bad_fragments,
        if s.truncated {
            "; the file is cut off"
        } else {
            ""
        }
    );
    Ok(())
}

/// Receives packets until Ctrl-C or `stop_at`.
fn live(
    pipe: &mut Pipeline,
    sock: &std::net::UdpSocket,
    timeout: Duration,
    shutdown: &Shutdown,
    stop_at: Option<Instant>,
) -> Result<()> {
    let mut buf = vec![0u8; 65_536];
    let mut recv_errors = 0u64;
    while !shutdown.requested() && stop_at.is_none_or(|t| Instant::now() < t) {
        match sock.recv(&mut buf) {
            Ok(n) => pipe.packet(&buf[..n], lhd_app::clock::now_utime())?,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                recv_errors += 1;
                if recv_errors <= 5 {
                    tracing::warn!("receiving a lidar packet failed: {e}");
                }
            }
        }
        pipe.flush(Some(timeout))?;
        pipe.heartbeat();
    }
    if recv_errors > 0 {
        tracing::warn!("{recv_errors} receive errors");
    }
    Ok(())
}
