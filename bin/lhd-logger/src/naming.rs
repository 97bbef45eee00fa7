//! Names of the log files: the one given, numbered, or timestamped; never an existing file
//! unless overwriting was asked for.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use lcm_log::{LogError, LogWriter};

/// How files are named.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Naming {
    /// `BASE-YYYYMMDD-HHMMSS.lcmlog` (UTC, when the file is started).
    Timestamp,
    /// `BASE.00`, `BASE.01`, ...
    Numbered,
}

/// Hands out file names and opens the files.
#[derive(Debug)]
pub struct Names {
    base: PathBuf,
    naming: Naming,
    next_index: u32,
    /// The user named the file: the first file has exactly that name, and an existing file of
    /// that name is an error, not a reason to pick another.
    explicit: bool,
    overwrite: bool,
}

/// `YYYYMMDD-HHMMSS` of a Unix time in microseconds (UTC).
pub fn stamp(utime: i64) -> String {
    let secs = utime.div_euclid(1_000_000);
    let (days, tod) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // H. Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        tod / 3600,
        tod / 60 % 60,
        tod % 60
    )
}

impl Names {
    /// Files named from `file` (given by the user): the first is exactly `file`; rotation
    /// continues with `file.01`, `file.02`, ...
    pub fn explicit(file: &Path, overwrite: bool) -> Self {
        Self {
            base: file.to_path_buf(),
            naming: Naming::Numbered,
            next_index: 1,
            explicit: true,
            overwrite,
        }
    }

    /// Automatically named files `dir/prefix...`.
    pub fn automatic(dir: &Path, prefix: &str, naming: Naming, overwrite: bool) -> Self {
        Self {
            base: dir.join(prefix),
            naming,
            next_index: 0,
            explicit: false,
            overwrite,
        }
    }

    fn candidate(&self, index: u32, utime: i64, attempt: u32) -> PathBuf {
        let b = self.base.display();
        PathBuf::from(match self.naming {
            Naming::Numbered => format!("{b}.{index:02}"),
            Naming::Timestamp if attempt == 0 => format!("{b}-{}.lcmlog", stamp(utime)),
            Naming::Timestamp => format!("{b}-{}-{attempt}.lcmlog", stamp(utime)),
        })
    }

    /// Creates the next file. `first` is true for the first file of the run.
    pub fn open_next(&mut self, utime: i64, first: bool) -> Result<(PathBuf, LogWriter)> {
        if self.explicit && first {
            let w = LogWriter::create(&self.base, self.overwrite)?;
            return Ok((self.base.clone(), w));
        }
        for attempt in 0..10_000u32 {
            let (index, k) = match self.naming {
                Naming::Numbered => (self.next_index + attempt, 0),
                Naming::Timestamp => (0, attempt),
            };
            let path = self.candidate(index, utime, k);
            match LogWriter::create(&path, self.overwrite) {
                Ok(w) => {
                    if self.naming == Naming::Numbered {
                        self.next_index = index + 1;
                    }
                    return Ok((path, w));
                }
                Err(LogError::Exists { path }) if !first || !self.explicit => {
                    tracing::debug!("{} exists, trying the next name", path.display());
                }
                Err(e) => return Err(e.into()),
            }
        }
        bail!("no free file name for {}", self.base.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_utc() {
        assert_eq!(stamp(1_700_000_000_999_999), "20231114-221320");
        assert_eq!(stamp(951_825_600_000_000), "20000229-120000");
    }

    #[test]
    fn numbered_names_skip_existing_files_but_an_existing_given_file_is_refused() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("lhd.00"), b"keep").unwrap();
        let mut n = Names::automatic(d.path(), "lhd", Naming::Numbered, false);
        let (p, _) = n.open_next(0, true).unwrap();
        assert_eq!(p, d.path().join("lhd.01"));
        let (p, _) = n.open_next(0, false).unwrap();
        assert_eq!(p, d.path().join("lhd.02"));
        assert_eq!(std::fs::read(d.path().join("lhd.00")).unwrap(), b"keep");

        std::fs::write(d.path().join("run.01"), b"keep").unwrap();
        let mut e = Names::explicit(&d.path().join("run"), false);
        assert_eq!(e.open_next(0, true).unwrap().0, d.path().join("run"));
        assert_eq!(e.open_next(0, false).unwrap().0, d.path().join("run.02"));
        let mut e = Names::explicit(&d.path().join("run"), false);
        let err = e.open_next(0, true).unwrap_err();
        assert!(
            format!("{err:#}").contains("refusing to overwrite"),
            "{err:#}"
        );
        let mut e = Names::explicit(&d.path().join("run"), true);
        assert_eq!(e.open_next(0, true).unwrap().0, d.path().join("run"));
    }

    #[test]
    fn timestamped_names() {
        let d = tempfile::tempdir().unwrap();
        let mut t = Names::automatic(d.path(), "lhd", Naming::Timestamp, false);
        let ts = 1_700_000_000_000_000;
        let (a, _) = t.open_next(ts, true).unwrap();
        let (b, _) = t.open_next(ts, false).unwrap();
        assert_eq!(a, d.path().join("lhd-20231114-221320.lcmlog"));
        assert_eq!(b, d.path().join("lhd-20231114-221320-1.lcmlog"));
    }
}
