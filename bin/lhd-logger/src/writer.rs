//! The writing thread: events to files, flushing at an interval, rotation by size and time.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, RecvTimeoutError};
use lcm_log::{HEADER_LEN, LogWriter};

use crate::naming::Names;

/// One received message on its way to the file.
#[derive(Debug)]
pub struct Msg {
    /// LCM's receive time, microseconds since the Unix epoch.
    pub recv_utime: i64,
    /// The channel.
    pub channel: String,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// What the receiving thread reads of the writer's progress.
#[derive(Debug, Default)]
pub struct WriterShared {
    /// Bytes queued and not yet written.
    pub backlog: AtomicU64,
    /// Events written.
    pub written: AtomicU64,
    /// Files started.
    pub files: AtomicU64,
    /// The writer failed (disk full, file unwritable) and stopped.
    pub failed: AtomicBool,
}

/// Rotation and flushing.
#[derive(Debug, Clone)]
pub struct WriterConfig {
    /// Start a new file when the current one would exceed this many bytes (0: never).
    pub rotate_size: u64,
    /// Start a new file after this long (zero: never).
    pub rotate_interval: Duration,
    /// Hand buffered events to the OS at least this often.
    pub flush_interval: Duration,
    /// fsync at each flush.
    pub fsync: bool,
    /// Keep at most this many bytes of this run's files on disk (0: no limit): at each rotation
    /// the oldest files are deleted until the others and a full current file fit.
    pub max_total: u64,
}

/// What the writer did, returned when it ends.
#[derive(Debug, Default)]
pub struct Written {
    /// Events written.
    pub events: u64,
    /// Events per channel.
    pub per_channel: BTreeMap<String, u64>,
    /// Files, in order (those deleted to keep under the total too).
    pub files: Vec<PathBuf>,
    /// Files deleted to keep under `max_total`, oldest first.
    pub deleted: Vec<PathBuf>,
    /// Why it stopped early, if it did.
    pub error: Option<String>,
}

/// The writer: owns the current file.
pub struct Writer {
    names: Names,
    cfg: WriterConfig,
    shared: Arc<WriterShared>,
    path: PathBuf,
    log: LogWriter,
    started: Instant,
    last_flush: Instant,
    /// Channels of the events appended to the current file but not yet handed to the OS.
    pending: std::collections::VecDeque<String>,
    /// Events of the current file handed to the OS.
    committed: u64,
    /// Finished files still on disk and their sizes, oldest first.
    closed: std::collections::VecDeque<(PathBuf, u64)>,
    out: Written,
}

impl Writer {
    /// Opens the first file (so a bad path fails before anything is received).
    pub fn start(mut names: Names, cfg: WriterConfig, shared: Arc<WriterShared>) -> Result<Self> {
        let (path, log) = names.open_next(lhd_app::clock::now_utime(), true)?;
        shared.files.fetch_add(1, Ordering::Relaxed);
        let now = Instant::now();
        Ok(Self {
            names,
            cfg,
            shared,
            out: Written {
                files: vec![path.clone()],
                ..Written::default()
            },
            path,
            log,
            started: now,
            last_flush: now,
            pending: Default::default(),
            committed: 0,
            closed: Default::default(),
        })
    }

    /// The first file's path.
    pub fn first_path(&self) -> &Path {
        &self.path
    }

    /// Counts the events the file writer has handed to the OS (they are in the file).
    fn commit(&mut self) {
        let flushed = self.log.events_flushed();
        while self.committed < flushed {
            let Some(ch) = self.pending.pop_front() else {
                break;
            };
            self.committed += 1;
            self.out.events += 1;
            *self.out.per_channel.entry(ch).or_default() += 1;
            self.shared.written.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn flush(&mut self) -> Result<()> {
        let r = if self.cfg.fsync {
            self.log.sync()
        } else {
            self.log.flush()
        };
        self.last_flush = Instant::now();
        self.commit();
        r.with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn rotate(&mut self, utime: i64) -> Result<()> {
        let r = self.log.sync();
        self.commit();
        r.with_context(|| format!("cannot write {}", self.path.display()))?;
        let (path, log) = self.names.open_next(utime, false)?;
        tracing::info!("rotating: {} -> {}", self.path.display(), path.display());
        self.closed.push_back((self.path.clone(), self.log.len()));
        self.log = log; // the old writer is flushed already; dropping it closes the file
        self.path = path.clone();
        self.keep_under_total();
        self.out.files.push(path);
        self.shared.files.fetch_add(1, Ordering::Relaxed);
        self.started = Instant::now();
        self.committed = 0;
        Ok(())
    }

    /// Deletes the oldest finished files until they and a current file of the rotation size fit
    /// in `max_total`.
    fn keep_under_total(&mut self) {
        if self.cfg.max_total == 0 {
            return;
        }
        let room = self.cfg.max_total.saturating_sub(self.cfg.rotate_size);
        while self.closed.iter().map(|(_, n)| n).sum::<u64>() > room {
            let Some((old, bytes)) = self.closed.pop_front() else {
                break;
            };
            match std::fs::remove_file(&old) {
                Ok(()) => {
                    tracing::info!(
                        "deleted {} ({bytes} bytes): this run keeps at most {} bytes (logger.max_total_gib)",
                        old.display(),
                        self.cfg.max_total
                    );
                    self.out.deleted.push(old);
                }
                Err(e) => tracing::warn!("cannot delete {}: {e}", old.display()),
            }
        }
    }

    fn write(&mut self, m: &Msg) -> Result<()> {
        let len = (HEADER_LEN + m.channel.len() + m.data.len()) as u64;
        let by_size = self.cfg.rotate_size > 0 && self.log.len() + len > self.cfg.rotate_size;
        let by_time = !self.cfg.rotate_interval.is_zero()
            && self.started.elapsed() >= self.cfg.rotate_interval;
        if (by_size || by_time) && !self.log.is_empty() {
            self.rotate(m.recv_utime)?;
        }
        let r = self.log.write(m.recv_utime, &m.channel, &m.data);
        if r.is_ok() {
            self.pending.push_back(m.channel.clone());
        }
        self.commit();
        r.map(|_| ())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn step(&mut self, rx: &Receiver<Msg>) -> Result<bool> {
        let wait = self
            .cfg
            .flush_interval
            .saturating_sub(self.last_flush.elapsed());
        match rx.recv_timeout(wait) {
            Ok(m) => {
                self.shared
                    .backlog
                    .fetch_sub(m.data.len() as u64, Ordering::Relaxed);
                self.write(&m)?;
                if self.last_flush.elapsed() >= self.cfg.flush_interval {
                    self.flush()?;
                }
                Ok(true)
            }
            Err(RecvTimeoutError::Timeout) => {
                self.flush()?;
                Ok(true)
            }
            Err(RecvTimeoutError::Disconnected) => Ok(false),
        }
    }

    /// Writes until the sending side hangs up (then drains and flushes) or a write fails.
    pub fn run(mut self, rx: Receiver<Msg>) -> Written {
        let r = (|| -> Result<()> {
            while self.step(&rx)? {}
            let r = self.log.sync();
            self.commit();
            r.with_context(|| format!("cannot write {}", self.path.display()))
        })();
        if let Err(e) = r {
            self.shared.failed.store(true, Ordering::SeqCst);
            let msg = format!("{e:#} ({} stays a valid log)", self.path.display());
            tracing::error!("{msg}");
            self.out.error = Some(msg);
        }
        self.out
    }
}
