//! `--help` examples that are known to work: every program lists its examples after its options
//! under `Examples:`, and a test runs each one ([`run_examples`]).
//!
//! The format (clap's `after_help`): a line `Examples:`, then one example per line, indented,
//! starting with the program's name; a trailing `# comment` explains it. An example whose comment
//! contains `until Ctrl-C` runs until interrupted: the test interrupts it with SIGINT, as a
//! person would, and it must then exit 0 too.
//!
//! ```
//! let help = "Usage: x\n\nExamples:\n  x --a 1            # one\n  x b   # runs until Ctrl-C\n\nExit status: ...\n";
//! let ex = lhd_app::help::examples(help, "x");
//! assert_eq!(ex.len(), 2);
//! assert_eq!(ex[0].command, "x --a 1");
//! assert!(ex[1].until_interrupted);
//! ```

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The heading of the examples block.
pub const HEADING: &str = "Examples:";

/// One example of a help text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Example {
    /// The command line, without its comment.
    pub command: String,
    /// The comment says it runs until Ctrl-C.
    pub until_interrupted: bool,
}

/// The examples of `program` in a help text (lines of the `Examples:` block that start with the
/// program's name).
pub fn examples(help: &str, program: &str) -> Vec<Example> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line.trim() == HEADING {
            inside = true;
            continue;
        }
        if !inside {
            continue;
        }
        if !line.starts_with(' ') && !line.trim().is_empty() {
            break; // the next block
        }
        let text = line.trim();
        if !(text == program || text.starts_with(&format!("{program} "))) {
            continue;
        }
        let (command, comment) = match text.split_once(" #") {
            Some((c, k)) => (c.trim_end(), k),
            None => (text, ""),
        };
        out.push(Example {
            command: command.to_owned(),
            until_interrupted: comment.contains("until Ctrl-C"),
        });
    }
    out
}

/// How [`run_examples`] runs them.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// How long an example that runs until Ctrl-C runs before it is interrupted.
    pub interrupt_after: Duration,
    /// How long any example may take (after the interrupt, for those interrupted).
    pub timeout: Duration,
    /// Extra environment, e.g. `LCM_DEFAULT_URL` for a test's own bus.
    pub env: Vec<(String, String)>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            interrupt_after: Duration::from_secs(3),
            timeout: Duration::from_secs(60),
            env: Vec::new(),
        }
    }
}

/// What one example did.
#[derive(Debug, Clone)]
pub struct ExampleRun {
    /// The example.
    pub example: Example,
    /// Its exit code (`None`: killed by a signal or timed out).
    pub code: Option<i32>,
    /// It was interrupted with SIGINT as planned.
    pub interrupted: bool,
    /// Its stdout and stderr.
    pub output: String,
}

impl ExampleRun {
    /// It exited 0.
    pub fn ok(&self) -> bool {
        self.code == Some(0)
    }
}

/// Gets `program --help` from `bin_dir` and runs each of its examples with `sh -c` in `workdir`,
/// with `bin_dir` first on `PATH`. Returns the help text's examples and what each did; a test
/// asserts that there are examples and that every one [`ExampleRun::ok`].
///
/// # Errors
/// The program cannot be started, or a shell cannot be.
pub fn run_examples(
    bin_dir: &Path,
    program: &str,
    workdir: &Path,
    opts: &RunOptions,
) -> std::io::Result<Vec<ExampleRun>> {
    let help = Command::new(bin_dir.join(program)).arg("--help").output()?;
    let help = String::from_utf8_lossy(&help.stdout).into_owned();
    let path = match std::env::var_os("PATH") {
        Some(p) => {
            let mut dirs = vec![bin_dir.to_path_buf()];
            dirs.extend(std::env::split_paths(&p));
            std::env::join_paths(dirs).map_err(std::io::Error::other)?
        }
        None => bin_dir.as_os_str().to_owned(),
    };
    let mut runs = Vec::new();
    for example in examples(&help, program) {
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(format!("exec {}", example.command))
            .current_dir(workdir)
            .env("PATH", &path)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        for (k, v) in &opts.env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn()?;
        let mut out = child.stdout.take();
        let mut err = child.stderr.take();
        let readers = [
            std::thread::spawn(move || read_all(out.as_mut())),
            std::thread::spawn(move || read_all(err.as_mut())),
        ];
        let started = Instant::now();
        let mut interrupted = false;
        let code = loop {
            if let Some(status) = child.try_wait()? {
                break status.code();
            }
            if example.until_interrupted
                && !interrupted
                && started.elapsed() >= opts.interrupt_after
            {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(child.id() as i32),
                    nix::sys::signal::Signal::SIGINT,
                );
                interrupted = true;
            }
            let limit = opts.timeout
                + if example.until_interrupted {
                    opts.interrupt_after
                } else {
                    Duration::ZERO
                };
            if started.elapsed() > limit {
                // SIGINT first: a launcher then stops the programs it started.
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(child.id() as i32),
                    nix::sys::signal::Signal::SIGINT,
                );
                std::thread::sleep(Duration::from_secs(5));
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let output = readers
            .into_iter()
            .map(|r| r.join().unwrap_or_default())
            .collect::<Vec<_>>()
            .join("");
        runs.push(ExampleRun {
            example,
            code,
            interrupted,
            output,
        });
    }
    Ok(runs)
}

fn read_all(r: Option<&mut impl Read>) -> String {
    let mut s = String::new();
    if let Some(r) = r {
        let mut bytes = Vec::new();
        let _ = r.read_to_end(&mut bytes);
        s = String::from_utf8_lossy(&bytes).into_owned();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn examples_are_read_from_their_block_only() {
        let help = "Usage: prog [OPTIONS]\n\nOptions:\n  --x   prog x is not an example\n\n\
                    Examples:\n  prog a.lcmlog                 # reads it\n  prog --loop   # until Ctrl-C\n  \
                    other b\n\nExit status: 0 done\n  prog c\n";
        let ex = examples(help, "prog");
        assert_eq!(
            ex,
            vec![
                Example {
                    command: "prog a.lcmlog".into(),
                    until_interrupted: false
                },
                Example {
                    command: "prog --loop".into(),
                    until_interrupted: true
                },
            ]
        );
        assert!(examples("no examples here", "prog").is_empty());
    }

    #[test]
    fn examples_run_and_report_their_status() {
        let d = tempfile::tempdir().unwrap();
        let bin = d.path().join("bin");
        std::fs::create_dir(&bin).unwrap();
        let prog = bin.join("prog");
        std::fs::write(
            &prog,
            "#!/bin/sh\nif [ \"$1\" = --help ]; then printf 'Examples:\\n  prog ok\\n  prog fail\\n  prog wait   # until Ctrl-C\\n'; exit 0; fi\n\
             case \"$1\" in ok) echo fine; exit 0;; fail) exit 3;; wait) trap 'exit 0' INT; while :; do sleep 0.05; done;; esac\n",
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&prog, std::fs::Permissions::from_mode(0o755)).unwrap();
        let opts = RunOptions {
            interrupt_after: Duration::from_millis(300),
            timeout: Duration::from_secs(10),
            env: vec![],
        };
        let runs = run_examples(&bin, "prog", d.path(), &opts).unwrap();
        let got: Vec<(String, Option<i32>, bool)> = runs
            .iter()
            .map(|r| (r.example.command.clone(), r.code, r.interrupted))
            .collect();
        assert_eq!(
            got,
            vec![
                ("prog ok".into(), Some(0), false),
                ("prog fail".into(), Some(3), false),
                ("prog wait".into(), Some(0), true),
            ]
        );
        assert!(runs[0].output.contains("fine"));
    }
}
