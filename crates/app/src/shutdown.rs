//! A flag raised by Ctrl-C (SIGINT) or SIGTERM, polled by the programs' main loops.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Raised once a shutdown was requested.
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Installs the SIGINT/SIGTERM handler (once per process) and returns the flag.
    pub fn install() -> anyhow::Result<Shutdown> {
        let flag = Shutdown::default();
        let f = flag.clone();
        ctrlc::set_handler(move || {
            if f.0.swap(true, Ordering::SeqCst) {
                // Second signal: the user insists.
                eprintln!("second interrupt: exiting now");
                std::process::exit(130);
            }
        })
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C/SIGTERM handler: {e}"))?;
        Ok(flag)
    }

    /// A flag that no signal raises (tests, offline runs).
    pub fn never() -> Shutdown {
        Shutdown::default()
    }

    /// True once a shutdown was requested.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// Requests a shutdown (e.g. when a `--duration` ran out).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}
