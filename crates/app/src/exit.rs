//! One exit-code table for every program, and one way to print a fatal error.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | done: the program did what was asked (a live program stopped by Ctrl-C or SIGTERM too) |
//! | 1 | failure while working: an I/O error, the bus lost, a log with no valid event, a program of a launch that died, alarms the truth says were missed |
//! | 2 | usage or configuration error, found before any work: a bad flag, configuration file, key or value, LCM URL, or an input or output path that cannot be used |
//!
//! `main` is then a few lines:
//!
//! ```no_run
//! fn run() -> anyhow::Result<lhd_app::exit::Exit> {
//!     Ok(lhd_app::exit::Exit::Ok)
//! }
//! fn main() -> std::process::ExitCode {
//!     lhd_app::exit::report("my-program", run())
//! }
//! ```
//!
//! Errors are failures (1) unless marked as usage errors: [`usage`] makes one,
//! [`UsageContext::usage`] marks an existing one. Configuration errors of [`crate::config`], URL
//! errors of [`lcm::url`] (also inside [`lcm::Error`]) and clap's errors count as usage errors
//! without marking.

use std::fmt;
use std::process::ExitCode;

/// The exit status of a program (see the module's table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Exit {
    /// 0: done.
    Ok,
    /// 1: failure while working.
    Failure,
    /// 2: usage or configuration error.
    Usage,
}

impl Exit {
    /// The table, as the README and `--help` texts show it.
    pub const TABLE: &'static str =
        "Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

    /// The numeric code.
    pub fn code(self) -> u8 {
        match self {
            Exit::Ok => 0,
            Exit::Failure => 1,
            Exit::Usage => 2,
        }
    }

    /// [`Exit::Failure`] when `failed`, else [`Exit::Ok`].
    pub fn failure_if(failed: bool) -> Exit {
        if failed { Exit::Failure } else { Exit::Ok }
    }
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> ExitCode {
        ExitCode::from(e.code())
    }
}

/// An error that is the user's to fix before running again (exit status 2). Its text is the
/// whole chain of the error it wraps.
#[derive(Debug)]
pub struct UsageError(anyhow::Error);

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", chain_text(&self.0))
    }
}

impl std::error::Error for UsageError {}

/// A usage error with this message.
pub fn usage(msg: impl fmt::Display) -> anyhow::Error {
    anyhow::Error::new(UsageError(anyhow::anyhow!("{msg}")))
}

/// Marks the error of a `Result` as a usage error (exit status 2).
pub trait UsageContext<T> {
    /// The same result, its error marked as a usage error.
    fn usage(self) -> anyhow::Result<T>;
}

impl<T, E: Into<anyhow::Error>> UsageContext<T> for Result<T, E> {
    fn usage(self) -> anyhow::Result<T> {
        self.map_err(|e| {
            let e: anyhow::Error = e.into();
            if e.downcast_ref::<UsageError>().is_some() {
                e
            } else {
                anyhow::Error::new(UsageError(e))
            }
        })
    }
}

/// Which exit status an error means.
pub fn classify(e: &anyhow::Error) -> Exit {
    let usage = e.downcast_ref::<UsageError>().is_some()
        || e.downcast_ref::<lcm::url::UrlError>().is_some()
        || matches!(
            e.downcast_ref::<lcm::Error>(),
            Some(lcm::Error::InvalidUrl(_))
        )
        || e.downcast_ref::<clap::Error>().is_some();
    if usage { Exit::Usage } else { Exit::Failure }
}

/// The error's chain on one line, `outer: cause: cause`, each part said once (a cause whose
/// text the part before it already ends with is left out).
pub fn chain_text(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in e.chain() {
        let t = cause.to_string();
        let t = t.trim();
        if t.is_empty() || parts.last().is_some_and(|p| p.ends_with(t)) {
            continue;
        }
        parts.push(t.to_owned());
    }
    parts.join(": ")
}

/// Ends `main`: on `Ok`, its status; on `Err`, prints `PROGRAM: error: ...` once on stderr and
/// returns 1 or 2 as [`classify`] says.
pub fn report(program: &str, result: anyhow::Result<Exit>) -> ExitCode {
    match result {
        Ok(exit) => exit.into(),
        Err(e) => {
            eprintln!("{program}: error: {}", chain_text(&e));
            classify(&e).into()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn codes_are_the_table() {
        assert_eq!(
            [Exit::Ok, Exit::Failure, Exit::Usage].map(Exit::code),
            [0, 1, 2]
        );
        assert!(Exit::TABLE.contains("0 done") && Exit::TABLE.contains("2 usage"));
        assert_eq!(Exit::failure_if(true), Exit::Failure);
        assert_eq!(Exit::failure_if(false), Exit::Ok);
    }

    #[test]
    fn usage_errors_survive_context_and_others_are_failures() {
        let e = usage("no such scenario").context("loading the launch file");
        assert_eq!(classify(&e), Exit::Usage);
        assert_eq!(chain_text(&e), "loading the launch file: no such scenario");
        let io: anyhow::Result<()> =
            Err(std::io::Error::other("disk full")).context("writing run.lcmlog");
        let io = io.unwrap_err();
        assert_eq!(classify(&io), Exit::Failure);
        let marked: anyhow::Result<()> = Err(io).usage();
        let marked = marked.unwrap_err().context("at start");
        assert_eq!(classify(&marked), Exit::Usage);
        assert_eq!(
            chain_text(&marked),
            "at start: writing run.lcmlog: disk full"
        );
    }

    #[test]
    fn lcm_url_errors_are_usage_errors() {
        let e = lcm::Lcm::new(Some("udpm://239.255.76.67:1?tll=0")).unwrap_err();
        let e = anyhow::Error::new(e).context("cannot open LCM");
        assert_eq!(classify(&e), Exit::Usage);
        let text = chain_text(&e);
        assert!(text.contains("unknown option `tll`"), "{text}");
        assert!(!text.contains('\n'), "{text}");
    }

    #[test]
    fn a_cause_repeated_by_its_context_is_said_once() {
        let inner = anyhow::anyhow!("cannot open log x.lcmlog");
        let e = inner.context("cannot open log x.lcmlog");
        assert_eq!(chain_text(&e), "cannot open log x.lcmlog");
    }
}
