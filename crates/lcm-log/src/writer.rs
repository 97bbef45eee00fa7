//! The log writer: whole events only, and a valid file after a write error.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::Path;

use crate::{Event, HEADER_LEN, LogError, MAX_CHANNEL_LEN, MAX_DATA_LEN, SYNC_WORD};

/// Events are collected up to this many bytes before they are handed to the OS.
const DEFAULT_BUFFER: usize = 256 * 1024;

type TruncateFn<W> = fn(&mut W, u64) -> io::Result<()>;

/// Writes events in LCM's log format.
///
/// Events are buffered (256 KiB by default) and handed to the underlying writer whole, on
/// [`flush`](Self::flush), when the buffer is full, and on drop. When a write fails (disk full,
/// file gone), the writer cuts a file made by [`create`](Self::create) back to its last complete
/// event, returns [`LogError::Write`] and refuses further events ([`LogError::Failed`]).
#[derive(Debug)]
pub struct LogWriter<W: Write = File> {
    inner: Option<W>,
    buf: Vec<u8>,
    buf_limit: usize,
    next_event_number: i64,
    valid_len: u64,
    events: u64,
    /// Events in the buffer (not yet handed to the writer).
    buffered_events: u64,
    truncate: Option<TruncateFn<W>>,
    failed: bool,
}

fn truncate_file(f: &mut File, len: u64) -> io::Result<()> {
    f.set_len(len)
}

impl LogWriter<File> {
    /// Creates a log file. Fails with [`LogError::Exists`] when the file exists and `overwrite`
    /// is false.
    pub fn create(path: impl AsRef<Path>, overwrite: bool) -> Result<Self, LogError> {
        let path = path.as_ref();
        let mut oo = OpenOptions::new();
        oo.write(true);
        if overwrite {
            oo.create(true).truncate(true);
        } else {
            oo.create_new(true);
        }
        let file = oo.open(path).map_err(|source| {
            if source.kind() == io::ErrorKind::AlreadyExists {
                LogError::Exists {
                    path: path.to_path_buf(),
                }
            } else {
                LogError::Open {
                    path: path.to_path_buf(),
                    source,
                }
            }
        })?;
        let mut w = Self::from_writer(file);
        w.truncate = Some(truncate_file);
        Ok(w)
    }

    /// Flushes and asks the OS to put the file's data on disk (`fsync`).
    pub fn sync(&mut self) -> Result<(), LogError> {
        self.flush()?;
        if let Some(f) = &mut self.inner {
            f.sync_data().map_err(|source| {
                self.failed = true;
                LogError::Write {
                    valid_len: self.valid_len,
                    truncated: false,
                    source,
                }
            })?;
        }
        Ok(())
    }
}

impl<W: Write> LogWriter<W> {
    /// Writes a log to any writer, starting at event number 0.
    pub fn from_writer(inner: W) -> Self {
        Self {
            inner: Some(inner),
            buf: Vec::new(),
            buf_limit: DEFAULT_BUFFER,
            next_event_number: 0,
            valid_len: 0,
            events: 0,
            buffered_events: 0,
            truncate: None,
            failed: false,
        }
    }

    /// Sets how many bytes of events are collected before they are written (0: every event is
    /// written at once).
    pub fn with_buffer_size(mut self, bytes: usize) -> Self {
        self.buf_limit = bytes;
        self
    }

    /// Appends a message, numbering it with the next event number, which is returned.
    pub fn write(
        &mut self,
        timestamp_us: i64,
        channel: &str,
        data: &[u8],
    ) -> Result<i64, LogError> {
        let n = self.next_event_number;
        self.append(n, timestamp_us, channel, data)?;
        Ok(n)
    }

    /// Appends an event with its own event number (the next [`write`](Self::write) continues
    /// from it), e.g. to copy a log.
    pub fn write_event(&mut self, event: &Event) -> Result<(), LogError> {
        self.append(
            event.event_number,
            event.timestamp_us,
            &event.channel,
            &event.data,
        )
    }

    fn append(&mut self, number: i64, ts: i64, channel: &str, data: &[u8]) -> Result<(), LogError> {
        if self.failed {
            return Err(LogError::Failed);
        }
        if channel.is_empty() || channel.len() > MAX_CHANNEL_LEN {
            return Err(LogError::InvalidEvent(format!(
                "channel name must have 1 to {MAX_CHANNEL_LEN} bytes, {:?} has {}",
                channel,
                channel.len()
            )));
        }
        if data.len() > MAX_DATA_LEN {
            return Err(LogError::InvalidEvent(format!(
                "data of {} bytes on {channel} exceeds the maximum of {MAX_DATA_LEN}",
                data.len()
            )));
        }
        self.buf.reserve(HEADER_LEN + channel.len() + data.len());
        self.buf.extend_from_slice(&SYNC_WORD.to_be_bytes());
        self.buf.extend_from_slice(&number.to_be_bytes());
        self.buf.extend_from_slice(&ts.to_be_bytes());
        self.buf
            .extend_from_slice(&(channel.len() as u32).to_be_bytes());
        self.buf
            .extend_from_slice(&(data.len() as u32).to_be_bytes());
        self.buf.extend_from_slice(channel.as_bytes());
        self.buf.extend_from_slice(data);
        self.next_event_number = number.wrapping_add(1);
        self.events += 1;
        self.buffered_events += 1;
        if self.buf.len() >= self.buf_limit {
            self.write_buf()?;
        }
        Ok(())
    }

    /// Hands the buffered events to the underlying writer.
    fn write_buf(&mut self) -> Result<(), LogError> {
        if self.failed {
            return Err(LogError::Failed);
        }
        if self.buf.is_empty() {
            return Ok(());
        }
        let Some(inner) = &mut self.inner else {
            return Err(LogError::Failed);
        };
        match inner.write_all(&self.buf) {
            Ok(()) => {
                self.valid_len += self.buf.len() as u64;
                self.buf.clear();
                self.buffered_events = 0;
                Ok(())
            }
            Err(source) => Err(self.fail(source)),
        }
    }

    fn fail(&mut self, source: io::Error) -> LogError {
        self.failed = true;
        self.buf.clear();
        self.events -= self.buffered_events;
        self.buffered_events = 0;
        let truncated = match (&mut self.inner, self.truncate) {
            (Some(inner), Some(t)) => t(inner, self.valid_len).is_ok(),
            _ => false,
        };
        LogError::Write {
            valid_len: self.valid_len,
            truncated,
            source,
        }
    }

    /// Writes the buffered events and flushes the underlying writer.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.write_buf()?;
        if let Some(inner) = &mut self.inner
            && let Err(source) = inner.flush()
        {
            return Err(self.fail(source));
        }
        Ok(())
    }

    /// The event number the next [`write`](Self::write) uses.
    pub fn next_event_number(&self) -> i64 {
        self.next_event_number
    }

    /// Events appended so far (after a write error: the events in the valid part of the file).
    pub fn events_written(&self) -> u64 {
        self.events
    }

    /// Events handed to the underlying writer (the rest are buffered).
    pub fn events_flushed(&self) -> u64 {
        self.events - self.buffered_events
    }

    /// Bytes of the log so far, buffered events included (for size-based rotation).
    pub fn len(&self) -> u64 {
        self.valid_len + self.buf.len() as u64
    }

    /// Whether no event has been appended.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes of complete events handed to the underlying writer.
    pub fn valid_len(&self) -> u64 {
        self.valid_len
    }

    /// Whether a write failed (the writer then refuses further events).
    pub fn has_failed(&self) -> bool {
        self.failed
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(mut self) -> Result<W, LogError> {
        self.flush()?;
        self.inner.take().ok_or(LogError::Failed)
    }
}

impl<W: Write> Drop for LogWriter<W> {
    fn drop(&mut self) {
        if self.inner.is_some() && !self.failed {
            let _ = self.flush();
        }
    }
}
