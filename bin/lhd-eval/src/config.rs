//! `config/eval.toml` and the files it names, loaded with `FILE:KEY=VALUE` overrides.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use lhd_sim::scene::Class;

/// `config/eval.toml`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    pub files: Files,
    pub run: RunConfig,
    pub transport: lhd_sim_wire::Transport,
    pub variants: Vec<VariantConfig>,
    pub sensor_profiles: std::collections::BTreeMap<String, Vec<String>>,
    pub plots: PlotConfig,
    #[serde(default)]
    pub scoring: Scoring,
}

/// `[scoring]`: which classes of the truth the alarm is for.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scoring {
    /// Hazard classes (names of [`Class`]); the others watched are working surfaces.
    pub hazards: Vec<String>,
}

impl Default for Scoring {
    fn default() -> Self {
        Scoring {
            hazards: ["walls", "roof", "truck"].map(String::from).to_vec(),
        }
    }
}

/// The classes of the truth each detector watches: the tunnel detector every surface of the
/// drift, the truck detector the truck. (The machine's own frames are watched by neither.)
pub const WATCHED: [(Detector, &[Class]); 2] = [
    (
        Detector::Tunnel,
        &[Class::Walls, Class::Roof, Class::Floor, Class::Pile],
    ),
    (Detector::Truck, &[Class::Truck]),
];

impl Scoring {
    /// The hazard classes, checked: known, watched by a detector, each once.
    pub fn hazard_classes(&self) -> Result<Vec<Class>> {
        let mut out = Vec::new();
        for h in &self.hazards {
            let Some(c) = Class::ALL.into_iter().find(|c| c.name() == h.as_str()) else {
                let names: Vec<&str> = Class::ALL.iter().map(|c| c.name()).collect();
                bail!(
                    "scoring.hazards: unknown class `{h}` (one of {})",
                    names.join(", ")
                );
            };
            if !WATCHED.iter().any(|(_, w)| w.contains(&c)) {
                bail!("scoring.hazards: no detector watches `{h}`");
            }
            if out.contains(&c) {
                bail!("scoring.hazards: `{h}` is listed twice");
            }
            out.push(c);
        }
        Ok(out)
    }

    /// What `detector` is scored on: each class it watches, with whether it is a hazard.
    pub fn classes_of(&self, detector: Detector) -> Vec<(Class, bool)> {
        let hazards = self.hazard_classes().unwrap_or_default();
        WATCHED
            .iter()
            .filter(|(d, _)| *d == detector)
            .flat_map(|(_, w)| w.iter().map(|&c| (c, hazards.contains(&c))))
            .collect()
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Files {
    pub sim: PathBuf,
    pub tunnel_detector: PathBuf,
    pub truck_detector: PathBuf,
    pub suite: PathBuf,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub seed: u64,
    pub threads: usize,
    pub start_utime: i64,
    pub error_below: f64,
    pub moving_speed: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VariantConfig {
    pub name: String,
    #[serde(default = "both")]
    pub detectors: Vec<Detector>,
    #[serde(default)]
    pub set: Vec<String>,
}

fn both() -> Vec<Detector> {
    vec![Detector::Tunnel, Detector::Truck]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Detector {
    Tunnel,
    Truck,
}

impl Detector {
    pub fn name(self) -> &'static str {
        match self {
            Detector::Tunnel => "tunnel",
            Detector::Truck => "truck",
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlotConfig {
    pub width: u32,
    pub height: u32,
    pub font: PathBuf,
}

impl EvalConfig {
    pub fn validate(&self) -> Result<()> {
        let r = &self.run;
        if r.start_utime <= 0 {
            bail!("run.start_utime must be a clock time in microseconds since the Unix epoch");
        }
        self.transport.validate()?;
        self.scoring.hazard_classes()?;
        if !(r.error_below.is_finite() && r.error_below > 0.0) {
            bail!("run.error_below must be a positive distance");
        }
        if !(r.moving_speed.is_finite() && r.moving_speed >= 0.0) {
            bail!("run.moving_speed must be >= 0 rad/s");
        }
        if self.variants.is_empty() {
            bail!(
                "at least one [[variants]] entry is needed (the first is the default configuration)"
            );
        }
        for v in &self.variants {
            for s in &v.set {
                split_target(s).with_context(|| format!("variant {}", v.name))?;
            }
        }
        Ok(())
    }
}

/// Which file an override targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    Sim,
    Machine,
    Tunnel,
    Truck,
}

/// Splits `FILE:KEY=VALUE` into the target file and `KEY=VALUE`.
pub fn split_target(spec: &str) -> Result<(Target, String)> {
    let Some((file, rest)) = spec.split_once(':') else {
        bail!(
            "override `{spec}` must be FILE:KEY=VALUE with FILE one of sim, machine, tunnel, truck"
        );
    };
    let t = match file.trim() {
        "sim" => Target::Sim,
        "machine" => Target::Machine,
        "tunnel" => Target::Tunnel,
        "truck" => Target::Truck,
        other => bail!("unknown file `{other}` in `{spec}`: use sim, machine, tunnel or truck"),
    };
    if !rest.contains('=') {
        bail!("override `{spec}` has no `=`");
    }
    Ok((t, rest.to_string()))
}

/// Overrides grouped by target file.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Overrides {
    pub sim: Vec<String>,
    pub machine: Vec<String>,
    pub tunnel: Vec<String>,
    pub truck: Vec<String>,
}

impl Overrides {
    pub fn parse(specs: &[String]) -> Result<Self> {
        let mut o = Overrides::default();
        for s in specs {
            let (t, kv) = split_target(s)?;
            o.push(t, kv);
        }
        Ok(o)
    }

    pub fn push(&mut self, t: Target, kv: String) {
        match t {
            Target::Sim => self.sim.push(kv),
            Target::Machine => self.machine.push(kv),
            Target::Tunnel => self.tunnel.push(kv),
            Target::Truck => self.truck.push(kv),
        }
    }
}

/// The files a run reads: the simulator's text (read once; each run parses it with its own
/// overrides) and the two detector files (loaded per variant by the programs' own loader, with
/// the machine description each names).
#[derive(Debug, Clone)]
pub struct Sources {
    pub dir: PathBuf,
    pub sim: (PathBuf, String),
    pub tunnel: PathBuf,
    pub truck: PathBuf,
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

impl Sources {
    pub fn load(eval_path: &Path, files: &Files) -> Result<Self> {
        let dir = eval_path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let p = |f: &Path| {
            if f.is_absolute() {
                f.to_path_buf()
            } else {
                dir.join(f)
            }
        };
        let sim = p(&files.sim);
        Ok(Sources {
            sim: (sim.clone(), read(&sim)?),
            tunnel: p(&files.tunnel_detector),
            truck: p(&files.truck_detector),
            dir,
        })
    }

    pub fn suite_path(&self, files: &Files) -> PathBuf {
        if files.suite.is_absolute() {
            files.suite.clone()
        } else {
            self.dir.join(&files.suite)
        }
    }
}
