//! Starting, watching and stopping the programs of a launch.

use crate::config::LaunchConfig;
use anyhow::{Context, Result};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A program ready to start.
#[derive(Debug, Clone)]
pub struct Planned {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub start_delay: Duration,
    pub log: PathBuf,
}

impl Planned {
    /// The command as a shell line.
    pub fn command_line(&self) -> String {
        let mut s = self.program.display().to_string();
        for a in &self.args {
            if a.contains([' ', '?', '&', '*', '(', ')']) {
                s.push_str(&format!(" '{a}'"));
            } else {
                s.push(' ');
                s.push_str(a);
            }
        }
        s
    }
}

/// Finds a program: a path as given, else beside this executable, else on `PATH`.
fn resolve(program: &str) -> Result<PathBuf> {
    let p = Path::new(program);
    if p.components().count() > 1 {
        return Ok(p.to_path_buf());
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let c = dir.join(program);
        if c.is_file() {
            return Ok(c);
        }
    }
    if let Some(paths) = std::env::var_os("PATH") {
        for d in std::env::split_paths(&paths) {
            let c = d.join(program);
            if c.is_file() {
                return Ok(c);
            }
        }
    }
    anyhow::bail!(
        "program `{program}` not found beside lhd-launch or on PATH (run scripts/setup.sh)"
    )
}

/// Resolves the launch file into commands.
pub fn plan(cfg: &LaunchConfig, url: &str, run_dir: &Path) -> Result<Vec<Planned>> {
    let out = run_dir.display().to_string();
    let mut plan = Vec::new();
    for p in cfg.processes.iter().filter(|p| p.enabled) {
        let program = resolve(&p.program).with_context(|| format!("process `{}`", p.name))?;
        let mut args: Vec<String> = p
            .args
            .iter()
            .map(|a| {
                a.replace("{scenario}", &cfg.scenario)
                    .replace("{out}", &out)
                    .replace("{url}", url)
                    .replace("{dir}", &cfg.dir.display().to_string())
            })
            .collect();
        if p.pass_url {
            args.push("--lcm-url".into());
            args.push(url.to_string());
        }
        plan.push(Planned {
            name: p.name.clone(),
            program,
            args,
            start_delay: Duration::from_secs_f64(p.start_delay_s.max(0.0)),
            log: run_dir.join(format!("{}.log", p.name)),
        });
    }
    Ok(plan)
}

struct Running {
    planned: Planned,
    child: Child,
    exited: Option<std::process::ExitStatus>,
}

/// A program that exited, and how.
#[derive(Debug, Clone)]
pub struct Exited {
    /// Its name in the launch file.
    pub name: String,
    /// Its exit status.
    pub status: std::process::ExitStatus,
    /// Its log file.
    pub log: PathBuf,
    /// It was killed because it did not stop in time.
    pub killed: bool,
}

impl Exited {
    /// It ended with an error: a non-zero status, a signal, or killed for not stopping.
    pub fn failed(&self) -> bool {
        self.killed || !self.status.success()
    }

    /// The last `n` lines of its log.
    pub fn last_lines(&self, n: usize) -> Vec<String> {
        let text = std::fs::read(&self.log)
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .unwrap_or_default();
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        lines[lines.len().saturating_sub(n)..]
            .iter()
            .map(|l| l.to_string())
            .collect()
    }
}

/// The started programs.
pub struct Group {
    procs: Vec<Running>,
}

impl std::fmt::Debug for Group {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list()
            .entries(self.procs.iter().map(|p| &p.planned.name))
            .finish()
    }
}

impl Group {
    /// Starts every program in order; on a failure, stops those already started.
    pub fn start(plan: Vec<Planned>) -> Result<Group> {
        let mut group = Group { procs: Vec::new() };
        for p in plan {
            std::thread::sleep(p.start_delay);
            let log = File::create(&p.log)
                .with_context(|| format!("cannot create {}", p.log.display()))?;
            let err = log.try_clone()?;
            let spawned = Command::new(&p.program)
                .args(&p.args)
                .stdin(Stdio::null())
                .stdout(log)
                .stderr(err)
                .spawn();
            match spawned {
                Ok(child) => {
                    println!(
                        "lhd-launch: started {:<16} pid {:>7}  ({})",
                        p.name,
                        child.id(),
                        p.log.display()
                    );
                    group.procs.push(Running {
                        planned: p,
                        child,
                        exited: None,
                    });
                }
                Err(e) => {
                    group.stop(Duration::from_secs(2));
                    return Err(anyhow::anyhow!("cannot start {}: {e}", p.command_line()));
                }
            }
        }
        Ok(group)
    }

    /// The programs that exited since the last call.
    pub fn check_exits(&mut self) -> Vec<Exited> {
        let mut out = Vec::new();
        for r in &mut self.procs {
            if r.exited.is_none()
                && let Ok(Some(status)) = r.child.try_wait()
            {
                r.exited = Some(status);
                out.push(Exited {
                    name: r.planned.name.clone(),
                    status,
                    log: r.planned.log.clone(),
                    killed: false,
                });
            }
        }
        out
    }

    /// True when no program is left running.
    pub fn all_exited(&self) -> bool {
        self.procs.iter().all(|r| r.exited.is_some())
    }

    /// SIGINT to every program (last started first), then SIGKILL to those still running after
    /// `timeout`. Returns how those still running ended.
    pub fn stop(&mut self, timeout: Duration) -> Vec<Exited> {
        let running: Vec<bool> = self.procs.iter().map(|r| r.exited.is_none()).collect();
        let mut killed = vec![false; self.procs.len()];
        for r in self.procs.iter().rev() {
            if r.exited.is_none() {
                let _ = kill(Pid::from_raw(r.child.id() as i32), Signal::SIGINT);
            }
        }
        let deadline = Instant::now() + timeout;
        loop {
            let mut running = 0;
            for r in &mut self.procs {
                if r.exited.is_none() {
                    match r.child.try_wait() {
                        Ok(Some(s)) => r.exited = Some(s),
                        Ok(None) => running += 1,
                        Err(_) => r.exited = Some(std::process::ExitStatus::default()),
                    }
                }
            }
            if running == 0 || Instant::now() >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        for (i, r) in self.procs.iter_mut().enumerate() {
            if r.exited.is_none() {
                println!(
                    "lhd-launch: {} did not stop in time: killed",
                    r.planned.name
                );
                let _ = r.child.kill();
                r.exited = r.child.wait().ok();
                killed[i] = true;
            }
        }
        for r in &self.procs {
            if let Some(s) = r.exited {
                println!("lhd-launch: {:<16} {s}", r.planned.name);
            }
        }
        self.procs
            .iter()
            .zip(running.iter().zip(&killed))
            .filter(|(_, (was_running, _))| **was_running)
            .filter_map(|(r, (_, &killed))| {
                Some(Exited {
                    name: r.planned.name.clone(),
                    status: r.exited?,
                    log: r.planned.log.clone(),
                    killed,
                })
            })
            .collect()
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        for r in &mut self.procs {
            if r.exited.is_none() {
                let _ = r.child.kill();
                let _ = r.child.wait();
            }
        }
    }
}
