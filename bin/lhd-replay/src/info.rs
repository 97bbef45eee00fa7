//! `lhd-replay info`: what a log holds.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;
use lcm_log::LogItem;
use lhd_app::exit::Exit;
use lhd_app::log_input::LogInput;
use serde::Serialize;

use crate::types;

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The log file.
    log: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Statistics of one channel.
#[derive(Debug, Default, Serialize)]
struct ChannelInfo {
    count: u64,
    bytes: u64,
    min_size: u64,
    max_size: u64,
    mean_size: f64,
    first_us: i64,
    last_us: i64,
    /// Messages per second between the channel's first and last message.
    rate_hz: f64,
    /// The type name of our types, by fingerprint; "unknown 0x..." otherwise.
    types: Vec<String>,
    #[serde(skip)]
    fingerprints: BTreeMap<u64, u64>,
}

#[derive(Debug, Default, Serialize)]
struct SkipInfo {
    offset: u64,
    bytes: u64,
    reason: String,
}

#[derive(Debug, Default, Serialize)]
struct LogInfo {
    path: String,
    file_bytes: u64,
    events: u64,
    first_us: i64,
    last_us: i64,
    duration_s: f64,
    /// Events whose timestamp is earlier than the previous event's.
    backwards_timestamps: u64,
    /// Events whose number is not the previous one's + 1.
    event_number_jumps: u64,
    channels: BTreeMap<String, ChannelInfo>,
    skipped: Vec<SkipInfo>,
    skipped_bytes: u64,
}

pub fn run(a: InfoArgs) -> Result<Exit> {
    let mut log = LogInput::open(&a.log)?;
    let mut info = LogInfo {
        path: a.log.display().to_string(),
        file_bytes: log.stats().file_bytes,
        ..LogInfo::default()
    };
    let mut prev: Option<(i64, i64)> = None;
    while let Some(item) = log.next_item()? {
        let e = match item {
            LogItem::Event(e) => e,
            LogItem::Skipped(s) => {
                info.skipped.push(SkipInfo {
                    offset: s.offset,
                    bytes: s.bytes,
                    reason: s.reason.to_string(),
                });
                info.skipped_bytes += s.bytes;
                continue;
            }
        };
        if info.events == 0 {
            info.first_us = e.timestamp_us;
        }
        info.events += 1;
        info.first_us = info.first_us.min(e.timestamp_us);
        info.last_us = info.last_us.max(e.timestamp_us);
        if let Some((pn, pt)) = prev {
            if e.timestamp_us < pt {
                info.backwards_timestamps += 1;
            }
            if e.event_number != pn.wrapping_add(1) {
                info.event_number_jumps += 1;
            }
        }
        prev = Some((e.event_number, e.timestamp_us));
        let size = e.data.len() as u64;
        let c = info.channels.entry(e.channel.clone()).or_default();
        if c.count == 0 {
            c.first_us = e.timestamp_us;
            c.last_us = e.timestamp_us;
            c.min_size = size;
        }
        c.count += 1;
        c.bytes += size;
        c.min_size = c.min_size.min(size);
        c.max_size = c.max_size.max(size);
        c.first_us = c.first_us.min(e.timestamp_us);
        c.last_us = c.last_us.max(e.timestamp_us);
        if let Some(fp) = types::fingerprint(&e.data) {
            *c.fingerprints.entry(fp).or_default() += 1;
        }
    }
    info.duration_s = (info.last_us - info.first_us) as f64 * 1e-6;
    for c in info.channels.values_mut() {
        c.mean_size = c.bytes as f64 / c.count as f64;
        let span = (c.last_us - c.first_us) as f64 * 1e-6;
        c.rate_hz = if c.count > 1 && span > 0.0 {
            (c.count - 1) as f64 / span
        } else {
            0.0
        };
        // Our types first; unknown fingerprints only if they are most of the channel.
        let mut known: Vec<String> = Vec::new();
        let mut unknown = 0u64;
        for (&fp, &n) in &c.fingerprints {
            match lhd_msgs::type_name_for_fingerprint(fp) {
                Some(t) => known.push(t.to_owned()),
                None => unknown += n,
            }
        }
        if unknown * 2 > c.count || known.is_empty() {
            known.push("unknown".to_owned());
        }
        c.types = known;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print_table(&info);
    }
    log.finish()?;
    Ok(Exit::Ok)
}

fn print_table(info: &LogInfo) {
    println!("log       {}", info.path);
    println!(
        "size      {} bytes, {} events, {} channels",
        info.file_bytes,
        info.events,
        info.channels.len()
    );
    if info.events > 0 {
        println!(
            "time      {} .. {} ({:.3} s)",
            fmt_utime(info.first_us),
            fmt_utime(info.last_us),
            info.duration_s
        );
    }
    if info.backwards_timestamps > 0 {
        println!(
            "warning   {} timestamps go backwards",
            info.backwards_timestamps
        );
    }
    if info.event_number_jumps > 0 {
        println!(
            "note      event numbers jump {} times (a merged, filtered or repaired log)",
            info.event_number_jumps
        );
    }
    let w = info
        .channels
        .keys()
        .map(String::len)
        .max()
        .unwrap_or(7)
        .max(7);
    println!();
    println!(
        "{:<w$} {:>9} {:>9} {:>12} {:>12} {:>12}  type",
        "channel", "count", "rate Hz", "mean bytes", "max bytes", "total bytes"
    );
    for (name, c) in &info.channels {
        println!(
            "{:<w$} {:>9} {:>9.2} {:>12.0} {:>12} {:>12}  {}",
            name,
            c.count,
            c.rate_hz,
            c.mean_size,
            c.max_size,
            c.bytes,
            c.types.join(", ")
        );
    }
    if !info.skipped.is_empty() {
        println!();
        println!(
            "damaged   {} regions, {} bytes skipped (`lhd-replay repair` writes a clean copy):",
            info.skipped.len(),
            info.skipped_bytes
        );
        for s in &info.skipped {
            println!("  {} bytes at offset {}: {}", s.bytes, s.offset, s.reason);
        }
    }
}

/// A microsecond Unix time as `YYYY-MM-DD HH:MM:SS.mmm UTC`.
pub fn fmt_utime(us: i64) -> String {
    let secs = us.div_euclid(1_000_000);
    let ms = us.rem_euclid(1_000_000) / 1000;
    let days = secs.div_euclid(86_400);
    let tod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}.{ms:03} UTC",
        tod / 3600,
        tod / 60 % 60,
        tod % 60
    )
}

/// Days since 1970-01-01 to (year, month, day) in the proleptic Gregorian calendar
/// (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod tests {
    #[test]
    fn formats_unix_times() {
        assert_eq!(super::fmt_utime(0), "1970-01-01 00:00:00.000 UTC");
        assert_eq!(
            super::fmt_utime(1_700_000_000_123_456),
            "2023-11-14 22:13:20.123 UTC"
        );
        assert_eq!(
            super::fmt_utime(951_825_600_000_000),
            "2000-02-29 12:00:00.000 UTC"
        );
    }
}
