//! Reading an LCM log the same way in every program: every skipped region reported on stderr in
//! one format, a summary of the damage at the end, and a log without one valid event an error.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! let mut log = lhd_app::log_input::LogInput::open("run.lcmlog")?;
//! while let Some(event) = log.next_event()? {
//!     println!("{} {}", event.channel, event.data.len());
//! }
//! let stats = log.finish()?; // errors when the file held no valid event
//! # Ok(()) }
//! ```
//!
//! What it prints (stderr), for each damaged region and at the end when there was damage:
//!
//! ```text
//! run.lcmlog: skipped 4096 bytes at offset 1000: no sync word where an event should start
//! run.lcmlog: 118 events read, 4096 bytes skipped in 1 damaged region
//! ```

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use lcm_log::{Event, LogError, LogItem, LogReader, Skipped};

use crate::exit::UsageContext;

/// One line for one skipped region: `PATH: skipped N bytes at offset O: REASON`.
pub fn skip_line(path: &Path, s: &Skipped) -> String {
    format!("{}: {s}", path.display())
}

/// The end-of-reading line: `PATH: N events read, M bytes skipped in K damaged region(s)`.
pub fn summary_line(path: &Path, stats: &LogStats) -> String {
    format!(
        "{}: {} events read, {} bytes skipped in {} damaged region{}",
        path.display(),
        stats.events,
        stats.skipped_bytes,
        stats.skipped_regions,
        if stats.skipped_regions == 1 { "" } else { "s" }
    )
}

/// What reading a log found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LogStats {
    /// Intact events read.
    pub events: u64,
    /// Damaged regions skipped.
    pub skipped_regions: u64,
    /// Bytes in them.
    pub skipped_bytes: u64,
    /// The file's length.
    pub file_bytes: u64,
}

/// A log being read; see the module docs.
#[derive(Debug)]
pub struct LogInput {
    path: PathBuf,
    reader: LogReader<File>,
    stats: LogStats,
    quiet: bool,
}

impl LogInput {
    /// Opens `path`. A file that cannot be opened is a usage error (exit status 2) whose text
    /// names the file once, with the cause.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let reader = match LogReader::open(&path) {
            Ok(r) => r,
            Err(LogError::Open { source, .. }) => {
                return Err(anyhow::anyhow!(
                    "cannot open log {}: {source}",
                    path.display()
                ))
                .usage();
            }
            Err(e) => return Err(e.into()),
        };
        let stats = LogStats {
            file_bytes: reader.total_len().unwrap_or(0),
            ..LogStats::default()
        };
        Ok(Self {
            path,
            reader,
            stats,
            quiet: false,
        })
    }

    /// Reports nothing on stderr (a second pass over a log already reported).
    pub fn quiet(mut self) -> Self {
        self.quiet = true;
        self
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The reader (offsets, lengths for progress).
    pub fn reader(&self) -> &LogReader<File> {
        &self.reader
    }

    /// What was read so far.
    pub fn stats(&self) -> LogStats {
        self.stats
    }

    /// The next intact event, reporting the damage before it; `None` at the end.
    ///
    /// # Errors
    /// An I/O error reading the file (damage is not an error).
    pub fn next_event(&mut self) -> Result<Option<Event>> {
        while let Some(item) = self.next_item()? {
            if let LogItem::Event(e) = item {
                return Ok(Some(e));
            }
        }
        Ok(None)
    }

    /// The next event or skipped region (already reported), for callers that keep the regions.
    ///
    /// # Errors
    /// As [`LogInput::next_event`].
    pub fn next_item(&mut self) -> Result<Option<LogItem>> {
        let item = self.reader.next_item().map_err(|e| {
            anyhow::Error::new(e).context(format!("reading {}", self.path.display()))
        })?;
        match &item {
            Some(LogItem::Event(_)) => self.stats.events += 1,
            Some(LogItem::Skipped(s)) => {
                self.stats.skipped_regions += 1;
                self.stats.skipped_bytes += s.bytes;
                if !self.quiet {
                    eprintln!("{}", skip_line(&self.path, s));
                }
            }
            None => {}
        }
        Ok(item)
    }

    /// Ends the reading: prints the summary line when there was damage, and fails (exit status
    /// 1) when the log held no valid event.
    ///
    /// # Errors
    /// No valid event in the file.
    pub fn finish(self) -> Result<LogStats> {
        let s = self.stats;
        if s.skipped_regions > 0 && !self.quiet {
            eprintln!("{}", summary_line(&self.path, &s));
        }
        check_not_empty(&self.path, &s)?;
        Ok(s)
    }
}

/// Fails when `stats` has no event: `PATH: no valid event (N bytes, M of them skipped as damaged)`.
///
/// # Errors
/// No valid event.
pub fn check_not_empty(path: &Path, stats: &LogStats) -> Result<()> {
    if stats.events == 0 {
        if stats.file_bytes == 0 {
            bail!("{}: no valid event (the file is empty)", path.display());
        }
        bail!(
            "{}: no valid event ({} bytes, {} of them skipped as damaged)",
            path.display(),
            stats.file_bytes,
            stats.skipped_bytes
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exit::{Exit, classify};

    fn log_with_garbage(dir: &Path) -> PathBuf {
        let mut w = lcm_log::LogWriter::from_writer(Vec::new());
        w.write(1, "A", b"one").unwrap();
        let mut bytes = w.into_inner().unwrap();
        bytes.extend_from_slice(&[0x55; 100]);
        let mut w = lcm_log::LogWriter::from_writer(Vec::new());
        w.write(2, "A", b"two").unwrap();
        bytes.extend(w.into_inner().unwrap());
        let p = dir.join("damaged.lcmlog");
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn damage_is_counted_and_intact_events_read() {
        let d = tempfile::tempdir().unwrap();
        let p = log_with_garbage(d.path());
        let mut log = LogInput::open(&p).unwrap().quiet();
        let mut n = 0;
        while log.next_event().unwrap().is_some() {
            n += 1;
        }
        let s = log.finish().unwrap();
        assert_eq!(
            (n, s.events, s.skipped_regions, s.skipped_bytes),
            (2, 2, 1, 100)
        );
        assert_eq!(
            summary_line(&p, &s),
            format!(
                "{}: 2 events read, 100 bytes skipped in 1 damaged region",
                p.display()
            )
        );
    }

    #[test]
    fn no_valid_event_is_a_failure_and_a_missing_file_a_usage_error() {
        let d = tempfile::tempdir().unwrap();
        for (name, bytes) in [("empty", vec![]), ("random", vec![0xa5u8; 5000])] {
            let p = d.path().join(name);
            std::fs::write(&p, &bytes).unwrap();
            let mut log = LogInput::open(&p).unwrap().quiet();
            while log.next_event().unwrap().is_some() {}
            let e = log.finish().unwrap_err();
            assert_eq!(classify(&e), Exit::Failure);
            assert!(e.to_string().contains("no valid event"), "{e}");
        }
        let e = LogInput::open(d.path().join("nope.lcmlog")).unwrap_err();
        assert_eq!(classify(&e), Exit::Usage);
        let text = crate::exit::chain_text(&e);
        assert_eq!(text.matches("nope.lcmlog").count(), 1, "{text}");
    }
}
