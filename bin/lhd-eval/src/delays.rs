//! `lhd-eval delays FILE`: how late each channel's messages arrived, from a log recorded on the
//! bus (`lhd-logger`, `lcm-logger`): the event's receive time minus the message's own `utime`
//! (the first field of every one of our types), per channel. This is what `config/eval.toml`
//! `[transport]` models.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Result, bail};
use lhd_app::log_input::LogInput;
use serde::Serialize;

/// The delays of one channel, microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelDelays {
    pub channel: String,
    pub messages: usize,
    pub min_us: i64,
    pub p50_us: i64,
    pub p90_us: i64,
    pub p99_us: i64,
    pub max_us: i64,
}

fn pct(v: &[i64], p: f64) -> i64 {
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Reads the log and gives the delays per channel of our types.
pub fn delays(file: &Path) -> Result<Vec<ChannelDelays>> {
    // Its errors name the file; damaged regions are reported as they are skipped.
    let mut log = LogInput::open(file)?;
    let mut per: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    while let Some(ev) = log.next_event()? {
        let Some(fp) = ev.data.get(..8) else { continue };
        let fp = u64::from_be_bytes(fp.try_into().expect("8 bytes"));
        if lhd_msgs::type_name_for_fingerprint(fp).is_none() {
            continue;
        }
        let Some(u) = ev.data.get(8..16) else {
            continue;
        };
        let utime = i64::from_be_bytes(u.try_into().expect("8 bytes"));
        per.entry(ev.channel.clone())
            .or_default()
            .push(ev.timestamp_us.saturating_sub(utime));
    }
    log.finish()?;
    if per.is_empty() {
        bail!("{} holds no message of our types", file.display());
    }
    Ok(per
        .into_iter()
        .map(|(channel, mut v)| {
            v.sort_unstable();
            ChannelDelays {
                channel,
                messages: v.len(),
                min_us: v[0],
                p50_us: pct(&v, 0.5),
                p90_us: pct(&v, 0.9),
                p99_us: pct(&v, 0.99),
                max_us: v[v.len() - 1],
            }
        })
        .collect())
}

/// Prints the table.
pub fn print(rows: &[ChannelDelays]) {
    println!(
        "{:<28} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "channel", "messages", "min us", "p50 us", "p90 us", "p99 us", "max us"
    );
    for r in rows {
        println!(
            "{:<28} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
            r.channel, r.messages, r.min_us, r.p50_us, r.p90_us, r.p99_us, r.max_us
        );
    }
}
