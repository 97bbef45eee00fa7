//! Reader and writer for LCM log files, the format `lcm-logger` writes and `lcm-logplayer` plays
//! (LCM's `log_file_format.html`). Pure Rust: no C, no `unsafe`.
//!
//! A log is a sequence of events. Each event is a 28-byte big-endian header — the sync word
//! [`SYNC_WORD`], the event number (i64), the timestamp in microseconds (i64), the channel length
//! (u32) and the data length (u32) — followed by the channel name (UTF-8, no NUL) and the data.
//!
//! [`LogReader`] never panics on a damaged file and never allocates more than the file can hold:
//! a log cut off mid-event, or with garbage between (or inside) events, yields every intact event;
//! what it could not read is reported as [`Skipped`] regions (inline with
//! [`LogReader::next_item`], or all together with [`LogReader::skipped`] after iterating).
//!
//! [`LogWriter`] writes whole events only: when the disk fills up, a file created with
//! [`LogWriter::create`] is cut back to its last complete event, so what was written stays valid.
//!
//! # Example
//! ```
//! use lcm_log::{LogReader, LogWriter};
//! let mut w = LogWriter::from_writer(Vec::new());
//! w.write(1_000_000, "LHD_ANGLES", b"abc").unwrap();
//! w.write(1_020_000, "LHD_ANGLES", b"def").unwrap();
//! let bytes = w.into_inner().unwrap();
//! let events: Vec<_> = LogReader::new(&bytes[..]).collect::<Result<_, _>>().unwrap();
//! assert_eq!(events.len(), 2);
//! assert_eq!(events[1].event_number, 1);
//! assert_eq!(events[1].data, b"def");
//! ```
#![warn(missing_docs)]

mod reader;
mod writer;

pub use reader::{LogItem, LogReader, ReaderOptions, Skipped};
pub use writer::LogWriter;

/// The word that starts every event header (big-endian on disk).
pub const SYNC_WORD: u32 = 0xEDA1_DA01;
/// Length of an event header in bytes.
pub const HEADER_LEN: usize = 28;
/// Longest channel name the writer accepts and the reader's default plausibility limit
/// (LCM itself limits channel names to 63 bytes; we accept a little more from other tools).
pub const MAX_CHANNEL_LEN: usize = 256;
/// Largest message the writer accepts and the reader's default plausibility limit
/// (LCM's `LCM_MAX_MESSAGE_SIZE`, 256 MiB).
pub const MAX_DATA_LEN: usize = 1 << 28;

/// One event of a log: a message as received on a channel, with its receive time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Event {
    /// The event's number in its file (0, 1, 2, ... when written by one logger).
    pub event_number: i64,
    /// Receive time, microseconds since the Unix epoch.
    pub timestamp_us: i64,
    /// The channel the message arrived on.
    pub channel: String,
    /// The message bytes, exactly as received.
    pub data: Vec<u8>,
}

impl Event {
    /// Bytes this event occupies in a log file (header, channel and data).
    pub fn encoded_len(&self) -> usize {
        HEADER_LEN + self.channel.len() + self.data.len()
    }
}

/// Errors of reading or writing a log. The I/O cause is the error's `source()` (print the chain,
/// e.g. with anyhow's `{:#}`, to see it).
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The log file could not be opened.
    #[error("cannot open log {path}")]
    Open {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The log file exists and overwriting was not asked for.
    #[error("log {path} already exists (refusing to overwrite it)")]
    Exists {
        /// The file.
        path: std::path::PathBuf,
    },
    /// Reading failed (not a damaged file, which the reader skips, but an I/O error).
    #[error("reading the log at byte {offset}")]
    Read {
        /// Byte offset where the read was attempted.
        offset: u64,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing failed (disk full, file removed, ...). `valid_len` bytes of complete events were
    /// written before; for files made by [`LogWriter::create`] the file was cut back to them.
    #[error("writing the log failed after {valid_len} bytes of complete events")]
    Write {
        /// Bytes of complete events in the file.
        valid_len: u64,
        /// Whether the file could be cut back to `valid_len` (false: the file may end with a
        /// partial event, which readers skip).
        truncated: bool,
        /// The cause.
        source: std::io::Error,
    },
    /// The writer failed before and refuses further events.
    #[error("the log writer failed earlier and accepts no more events")]
    Failed,
    /// An event cannot be written: empty or too long channel, data too long.
    #[error("invalid event: {0}")]
    InvalidEvent(String),
}

#[cfg(test)]
mod tests;
