//! The log reader: intact events out, damaged regions skipped and reported.

use std::fmt;
use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

use crate::{Event, HEADER_LEN, LogError, MAX_CHANNEL_LEN, MAX_DATA_LEN, SYNC_WORD};

const SYNC_BYTES: [u8; 4] = SYNC_WORD.to_be_bytes();
/// Smallest read from the underlying reader.
pub(crate) const READ_CHUNK: usize = 64 * 1024;
/// Largest single read (a plausible but false header must not make us zero huge buffers at once).
const MAX_READ_CHUNK: usize = 4 * 1024 * 1024;

/// Plausibility limits the reader applies to event headers. A header outside them is treated as
/// damage and the reader resynchronises on the next sync word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReaderOptions {
    /// Longest channel name accepted (default [`MAX_CHANNEL_LEN`]).
    pub max_channel_len: usize,
    /// Largest data length accepted (default [`MAX_DATA_LEN`]).
    pub max_data_len: usize,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        Self {
            max_channel_len: MAX_CHANNEL_LEN,
            max_data_len: MAX_DATA_LEN,
        }
    }
}

/// Why a region of a log was skipped (the cause found at the region's start).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SkipReason {
    /// No sync word where an event should start (garbage between events).
    NoSyncWord,
    /// A sync word followed by lengths that cannot be right (zero or too long a channel, more
    /// data than any LCM message).
    ImplausibleHeader {
        /// The channel length in the header.
        channel_len: u32,
        /// The data length in the header.
        data_len: u32,
    },
    /// The channel name is not UTF-8.
    BadChannel,
    /// The file ends before the event does (a log cut off mid-event, or damaged lengths that
    /// claim more than the rest of the file).
    Truncated {
        /// Bytes the event needs (header, channel and data).
        needed: u64,
        /// Bytes that were left in the file.
        available: u64,
    },
    /// Another header starts inside the event: either the event is not followed by a sync word
    /// (its lengths were damaged, or bytes spliced into it), or the headers inside chain up to
    /// exactly its end (a damaged header or a spliced piece of log claiming the events after
    /// it). The inner events are read instead.
    Overlapped {
        /// Offset (from the skipped region's start) of the header found inside.
        inner_header_at: u64,
    },
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoSyncWord => write!(f, "no sync word where an event should start"),
            Self::ImplausibleHeader {
                channel_len,
                data_len,
            } => write!(
                f,
                "implausible event header (channel length {channel_len}, data length {data_len})"
            ),
            Self::BadChannel => write!(f, "channel name is not UTF-8"),
            Self::Truncated { needed, available } => write!(
                f,
                "event cut off: it needs {needed} bytes, the file has {available} left"
            ),
            Self::Overlapped { inner_header_at } => write!(
                f,
                "damaged event: not followed by a sync word, another header starts {inner_header_at} bytes in"
            ),
        }
    }
}

/// A region of the log the reader could not read as events.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// Byte offset of the region in the file.
    pub offset: u64,
    /// Length of the region in bytes.
    pub bytes: u64,
    /// Why the region's first bytes could not be read (adjacent damage is merged into one region).
    pub reason: SkipReason,
}

impl fmt::Display for Skipped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "skipped {} bytes at offset {}: {}",
            self.bytes, self.offset, self.reason
        )
    }
}

/// What [`LogReader::next_item`] yields: an intact event or a skipped region, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogItem {
    /// An intact event.
    Event(Event),
    /// A region that was skipped.
    Skipped(Skipped),
}

enum Step {
    Event(Event),
    Skip(Skipped),
    Eof,
}

/// Reads events from an LCM log. Iterating yields the intact events (`Err` only for I/O errors,
/// after which iteration ends); [`skipped`](Self::skipped) reports the damaged regions.
///
/// Works on any [`Read`]; a log opened with [`open`](Self::open) also knows the file length and
/// rejects headers that claim more than the rest of the file. Memory use is bounded by the largest
/// plausible event: a damaged header never makes the reader allocate what the input cannot hold.
#[derive(Debug)]
pub struct LogReader<R> {
    inner: R,
    buf: Vec<u8>,
    /// Index in `buf` of the first unconsumed byte.
    start: usize,
    /// File offset of `buf[start]`.
    offset: u64,
    inner_eof: bool,
    total_len: Option<u64>,
    opts: ReaderOptions,
    skipped: Vec<Skipped>,
    pending_skip: Option<Skipped>,
    queued: Option<Event>,
    done: bool,
    events: u64,
}

impl LogReader<File> {
    /// Opens a log file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        let open_err = |source| LogError::Open {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(open_err)?;
        let len = file.metadata().map_err(open_err)?.len();
        let mut r = Self::new(file);
        r.total_len = Some(len);
        Ok(r)
    }
}

impl<R: Read> LogReader<R> {
    /// Reads a log from any reader (length unknown).
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            buf: Vec::new(),
            start: 0,
            offset: 0,
            inner_eof: false,
            total_len: None,
            opts: ReaderOptions::default(),
            skipped: Vec::new(),
            pending_skip: None,
            queued: None,
            done: false,
            events: 0,
        }
    }

    /// Replaces the plausibility limits.
    pub fn with_options(mut self, opts: ReaderOptions) -> Self {
        self.opts = opts;
        self
    }

    /// Tells the reader the total input length (as [`open`](Self::open) does for files), so it
    /// can reject headers that claim more than the rest.
    pub fn with_total_len(mut self, len: u64) -> Self {
        self.total_len = Some(len);
        self
    }

    /// The input's total length, when known.
    pub fn total_len(&self) -> Option<u64> {
        self.total_len
    }

    /// Byte offset of the next unread byte (for progress reports).
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// Number of intact events returned so far.
    pub fn events_read(&self) -> u64 {
        self.events
    }

    /// The regions skipped so far (all of them once iteration has ended).
    pub fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }

    /// Total bytes skipped so far.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped.iter().map(|s| s.bytes).sum()
    }

    /// The next event or skipped region, in file order; `Ok(None)` at the end.
    pub fn next_item(&mut self) -> Result<Option<LogItem>, LogError> {
        loop {
            if let Some(e) = self.queued.take() {
                self.events += 1;
                return Ok(Some(LogItem::Event(e)));
            }
            if self.done {
                return Ok(self.pending_skip.take().map(|s| {
                    self.skipped.push(s.clone());
                    LogItem::Skipped(s)
                }));
            }
            match self.step() {
                Ok(Step::Eof) => self.done = true,
                Ok(Step::Skip(s)) => match &mut self.pending_skip {
                    Some(p) if p.offset + p.bytes == s.offset => p.bytes += s.bytes,
                    Some(_) => {
                        // Not contiguous (cannot happen: skips and events alternate), keep both.
                        let old = self.pending_skip.replace(s);
                        if let Some(old) = old {
                            self.skipped.push(old.clone());
                            return Ok(Some(LogItem::Skipped(old)));
                        }
                    }
                    None => self.pending_skip = Some(s),
                },
                Ok(Step::Event(e)) => match self.pending_skip.take() {
                    Some(s) => {
                        self.queued = Some(e);
                        self.skipped.push(s.clone());
                        return Ok(Some(LogItem::Skipped(s)));
                    }
                    None => {
                        self.events += 1;
                        return Ok(Some(LogItem::Event(e)));
                    }
                },
                Err(source) => {
                    self.done = true;
                    self.pending_skip = None;
                    return Err(LogError::Read {
                        offset: self.offset,
                        source,
                    });
                }
            }
        }
    }

    fn avail(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Makes at least `n` unconsumed bytes available, unless the input ends first.
    /// Returns the number available.
    fn fill(&mut self, n: usize) -> io::Result<usize> {
        while self.avail() < n && !self.inner_eof {
            if self.start > 0 && (self.start >= self.buf.len() / 2 || self.start > READ_CHUNK) {
                self.buf.drain(..self.start);
                self.start = 0;
            }
            let want = (n - self.avail()).clamp(READ_CHUNK, MAX_READ_CHUNK);
            let old = self.buf.len();
            self.buf.resize(old + want, 0);
            let got = loop {
                match self.inner.read(&mut self.buf[old..]) {
                    Ok(k) => break Ok(k),
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => break Err(e),
                }
            };
            match got {
                Ok(k) => {
                    self.buf.truncate(old + k);
                    if k == 0 {
                        self.inner_eof = true;
                    }
                }
                Err(e) => {
                    self.buf.truncate(old);
                    return Err(e);
                }
            }
        }
        Ok(self.avail())
    }

    fn consume(&mut self, n: usize) {
        debug_assert!(n <= self.avail());
        self.start += n;
        self.offset += n as u64;
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
    }

    /// Bytes left in the input from `rel` bytes past the current offset, when the length is known.
    fn remaining_from(&self, rel: usize) -> Option<u64> {
        self.total_len
            .map(|t| t.saturating_sub(self.offset + rel as u64))
    }

    /// Checks the header at `rel` (which must be available): `Ok(total event length)` or why not.
    fn check_header(&self, rel: usize) -> Result<usize, SkipReason> {
        let h = &self.buf[self.start + rel..self.start + rel + HEADER_LEN];
        if h[0..4] != SYNC_BYTES {
            return Err(SkipReason::NoSyncWord);
        }
        let channel_len = u32::from_be_bytes([h[20], h[21], h[22], h[23]]);
        let data_len = u32::from_be_bytes([h[24], h[25], h[26], h[27]]);
        let cl = channel_len as usize;
        let dl = data_len as usize;
        let total = HEADER_LEN + cl + dl;
        if cl == 0 || cl > self.opts.max_channel_len || dl > self.opts.max_data_len {
            return Err(SkipReason::ImplausibleHeader {
                channel_len,
                data_len,
            });
        }
        match self.remaining_from(rel) {
            Some(rem) if total as u64 > rem => Err(SkipReason::Truncated {
                needed: total as u64,
                available: rem,
            }),
            _ => Ok(total),
        }
    }

    fn step(&mut self) -> io::Result<Step> {
        let offset = self.offset;
        let avail = self.fill(HEADER_LEN)?;
        if avail == 0 {
            return Ok(Step::Eof);
        }
        if avail < HEADER_LEN {
            self.consume(avail);
            return Ok(Step::Skip(Skipped {
                offset,
                bytes: avail as u64,
                reason: SkipReason::Truncated {
                    needed: HEADER_LEN as u64,
                    available: avail as u64,
                },
            }));
        }
        let total = match self.check_header(0) {
            Ok(t) => t,
            Err(reason) => return self.resync(reason),
        };
        let avail = self.fill(total + 4)?;
        if avail < total {
            return self.resync(SkipReason::Truncated {
                needed: total as u64,
                available: avail as u64,
            });
        }
        let b = &self.buf[self.start..self.start + total];
        let be64 = |s: &[u8]| {
            let mut a = [0u8; 8];
            a.copy_from_slice(s);
            i64::from_be_bytes(a)
        };
        let event_number = be64(&b[4..12]);
        let timestamp_us = be64(&b[12..20]);
        let cl = u32::from_be_bytes([b[20], b[21], b[22], b[23]]) as usize;
        let Ok(channel) = std::str::from_utf8(&b[HEADER_LEN..HEADER_LEN + cl]) else {
            return self.resync(SkipReason::BadChannel);
        };
        let channel = channel.to_owned();
        let followed_by_sync = avail >= total + 4
            && self.buf[self.start + total..self.start + total + 4] == SYNC_BYTES;
        let at_eof = avail == total;
        let inner = if followed_by_sync || at_eof {
            // The event looks fine, but a damaged header (or a piece of log spliced in) can
            // claim exactly the length of the events after it. If a chain of valid events
            // starts inside it and ends exactly where it ends, those events are what the file
            // holds: read them, and report this header's bytes as skipped.
            self.inner_chain(total)
        } else {
            // Damage follows. If another plausible header starts inside this event, its lengths
            // were probably damaged (or bytes spliced into it): prefer the inner event.
            self.inner_header(total)?
        };
        if let Some(rel) = inner {
            self.consume(rel);
            return Ok(Step::Skip(Skipped {
                offset,
                bytes: rel as u64,
                reason: SkipReason::Overlapped {
                    inner_header_at: rel as u64,
                },
            }));
        }
        let data = self.buf[self.start + HEADER_LEN + cl..self.start + total].to_vec();
        self.consume(total);
        Ok(Step::Event(Event {
            event_number,
            timestamp_us,
            channel,
            data,
        }))
    }

    /// Offsets in `1..total` of sync words (which may run past `total`) at the current offset.
    fn inner_syncs(&self, total: usize) -> Vec<usize> {
        let end = (total + 3).min(self.avail());
        let body = &self.buf[self.start + 1..self.start + end];
        memchr::memmem::find_iter(body, &SYNC_BYTES)
            .map(|p| p + 1)
            .collect()
    }

    /// The first offset inside the event of `total` bytes where a chain of plausible headers
    /// starts that ends exactly at `total`.
    fn inner_chain(&self, total: usize) -> Option<usize> {
        self.inner_syncs(total).into_iter().find(|&rel| {
            let mut q = rel;
            while q + HEADER_LEN <= total {
                match self.check_header(q) {
                    Ok(len) => q += len,
                    Err(_) => return false,
                }
            }
            q == total
        })
    }

    /// The first offset inside the event of `total` bytes where a plausible header starts.
    fn inner_header(&mut self, total: usize) -> io::Result<Option<usize>> {
        for rel in self.inner_syncs(total) {
            if self.fill(rel + HEADER_LEN)? >= rel + HEADER_LEN && self.check_header(rel).is_ok() {
                return Ok(Some(rel));
            }
        }
        Ok(None)
    }

    /// Skips from the current offset to the next sync word (at least one byte), or to the end.
    fn resync(&mut self, reason: SkipReason) -> io::Result<Step> {
        let offset = self.offset;
        let mut skipped = 1u64;
        self.consume(1);
        loop {
            let avail = self.fill(READ_CHUNK)?;
            let window = &self.buf[self.start..self.start + avail];
            if let Some(p) = window.windows(4).position(|w| w == SYNC_BYTES) {
                self.consume(p);
                skipped += p as u64;
                break;
            }
            if self.inner_eof {
                self.consume(avail);
                skipped += avail as u64;
                break;
            }
            // Keep the last 3 bytes: a sync word may straddle the next read.
            // (`fill` returned at least READ_CHUNK bytes, as the input has not ended.)
            let drop = avail.saturating_sub(3);
            self.consume(drop);
            skipped += drop as u64;
        }
        Ok(Step::Skip(Skipped {
            offset,
            bytes: skipped,
            reason,
        }))
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<Event, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_item() {
                Ok(Some(LogItem::Event(e))) => return Some(Ok(e)),
                Ok(Some(LogItem::Skipped(_))) => continue,
                Ok(None) => return None,
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
