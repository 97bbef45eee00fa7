//! `lhd-eval`: both detectors measured against the simulator's ground truth.
//!
//! - `lhd-eval [SCENARIO...]`: runs scenarios in-process through the detectors' drivers (the
//!   simulated publishers' messages as a detector receives them, `lhd_sim_wire::Feed`; every
//!   configured variant on the same messages) and reports per scenario and in total; no argument
//!   runs the shipped suite.
//! - `lhd-eval sweep --param P --values A,B,C [SCENARIO...]`: one parameter over values.
//! - `lhd-eval sensitivity [FILE...]`: generator files with `[[sweep]]` tables (by default the
//!   realistic suite's two), each factor of the world swept alone: a table and a PNG.
//! - `lhd-eval tooth-tip [--profile NAME...] [SCENARIO...]`: kinematics against the true tooth tip
//!   under inclinometer profiles (ideal, shipped, realistic).
//! - `lhd-eval log FILE`: scores the detector statuses recorded in an LCM log against the
//!   `SIM_TRUTH` recorded with them.
//! - `lhd-eval crosscheck [SCENARIO...]`: the real programs on a private bus against the
//!   in-process path, frame by frame.
//! - `lhd-eval delays FILE`: per channel, how late the messages of a recorded log arrived.
//!
//! The definitions of missed, false alarm and latency are in `config/eval.toml`.

mod config;
mod crosscheck;
mod delays;
mod deploy;
mod engine;
mod logeval;
mod metrics;
mod plot;
mod report;
mod sensitivity;
mod suite;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::PathBuf;
use std::process::ExitCode;

use lhd_app::exit::{Exit, UsageContext};

use crate::config::{Detector, EvalConfig, Overrides, Sources, Target, split_target};
use crate::deploy::Deployments;
use crate::engine::{RunOut, Variant, Work};
use crate::suite::RunSpec;

const EXAMPLES: &str = "\
Examples:
  lhd-eval tooth-tip config/scenarios/wall_left.toml     # the kinematics' tooth-tip error under each inclinometer profile
  lhd-eval --set run.seed=7 tooth-tip --json --out tooth.json config/scenarios/truck_loading.toml
  lhd-eval explain --t 2.0 config/scenarios/wall_left.toml   # one instant: the truth and each variant's closest pair
  lhd-eval delays run.lcmlog                             # how late each channel's messages arrived in a recorded log
(The whole suite, `lhd-eval --fail-on-miss` with the release build, is in the README.)

Exit status: 0 done, 1 failure while working (or a missed alarm with --fail-on-miss), 2 usage or configuration error.";

/// Measure the collision detectors against the simulator's ground truth.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about = None,
    subcommand_negates_reqs = true,
    after_help = EXAMPLES
)]
struct Cli {
    #[command(flatten)]
    common: lhd_app::cli::CommonArgs,

    #[command(subcommand)]
    command: Option<Command>,

    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run scenarios (the default command).
    Run(RunArgs),
    /// Sweep one parameter over values and compare misses, false alarms and errors.
    Sweep(SweepArgs),
    /// Each factor of the world swept alone (generator files with `[[sweep]]` tables; default:
    /// the realistic suite's sensitivity files): missed, false alarms and FAULT per level, as a
    /// table (and `sensitivity.png` with --plots DIR).
    Sensitivity(RunArgs),
    /// Tooth-tip error of the kinematics under inclinometer profiles.
    ToothTip(ToothArgs),
    /// Score the detector statuses recorded in an LCM log against its SIM_TRUTH.
    Log(LogArgs),
    /// Explain one instant of a scenario: truth and every tunnel variant's closest pair, in B.
    Explain(ExplainArgs),
    /// Run the real programs on a private bus and compare their statuses with the in-process
    /// verdicts on the same frames.
    Crosscheck(CrosscheckArgs),
    /// How late each channel's messages arrived in a log recorded on the bus (receive time
    /// minus the message's utime): what `[transport]` models.
    Delays(LogArgs),
}

#[derive(Debug, Clone, Args)]
struct CrosscheckArgs {
    /// Seconds between starting the programs and the scenario's time 0.
    #[arg(long, default_value_t = 3.0)]
    lead: f64,
    /// Largest clearance difference accepted, metres.
    #[arg(long, default_value_t = 0.001)]
    tolerance: f64,
    /// Also write the JSON report to this file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Scenario files (named scenarios, one run each). Default: the suite's named scenarios.
    #[arg(value_name = "SCENARIO")]
    scenarios: Vec<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct ExplainArgs {
    /// Scenario time, s.
    #[arg(long)]
    t: f64,
    /// Which run of a Monte Carlo or suite file (default: the first).
    #[arg(long)]
    run: Option<String>,
    /// The scenario file.
    scenario: PathBuf,
}

#[derive(Debug, Clone, Args, Default)]
struct OutArgs {
    /// Print JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,

    /// Also write the JSON report to this file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,

    /// Write PNG plots into this folder.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,

    /// Use only the first N runs of each Monte Carlo set.
    #[arg(long, value_name = "N")]
    mc_runs: Option<usize>,

    /// Only the run of this name (e.g. `--run two_lidars` of a suite, with the detector
    /// overrides the suite gives it); repeatable.
    #[arg(long = "run", value_name = "NAME")]
    runs: Vec<String>,

    /// Exit with status 1 when the default configuration misses a truth alarm.
    #[arg(long)]
    fail_on_miss: bool,

    /// Override a simulator value (config/sim.toml) in every run, e.g.
    /// `--sim-set lidar.dust_density=0`; repeatable.
    #[arg(long = "sim-set", value_name = "KEY=VALUE")]
    sim_set: Vec<String>,
}

#[derive(Debug, Clone, Args, Default)]
struct RunArgs {
    #[command(flatten)]
    out: OutArgs,

    /// Scenario, Monte Carlo or suite files (TOML). Default: the suite of config/eval.toml.
    #[arg(value_name = "SCENARIO")]
    scenarios: Vec<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct SweepArgs {
    /// Parameter: voxel_size, eps, min_pts, threshold, mode, truck_model, or FILE:KEY with FILE one
    /// of sim, machine, tunnel, truck (e.g. tunnel:tunnel.max_range, sim:lidar.dust_density).
    #[arg(long)]
    param: String,

    /// Comma-separated values (TOML values; bare words are strings).
    #[arg(long, value_delimiter = ',', required = true)]
    values: Vec<String>,

    #[command(flatten)]
    out: OutArgs,

    /// Scenario, Monte Carlo or suite files. Default: the suite of config/eval.toml.
    #[arg(value_name = "SCENARIO")]
    scenarios: Vec<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct ToothArgs {
    /// Inclinometer profiles of config/eval.toml [sensor_profiles] (repeatable). Default: all.
    #[arg(long)]
    profile: Vec<String>,

    #[command(flatten)]
    out: OutArgs,

    /// Scenario files. Default: the suite's named scenarios.
    #[arg(value_name = "SCENARIO")]
    scenarios: Vec<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct LogArgs {
    /// The LCM log file.
    file: PathBuf,

    #[command(flatten)]
    out: OutArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    lhd_app::exit::report("lhd-eval", real_main(cli))
}

/// Everything loaded once.
struct Ctx {
    cfg: EvalConfig,
    src: Sources,
}

fn real_main(cli: Cli) -> Result<Exit> {
    let (cfg, path): (EvalConfig, PathBuf) = cli.common.load_config("eval.toml")?;
    cfg.validate()?;
    let src = Sources::load(&path, &cfg.files)?;
    if cfg.run.threads > 0 {
        // Ignore the error when a pool exists already (tests in one process).
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.run.threads)
            .build_global();
    }
    let ctx = Ctx { cfg, src };
    match cli.command {
        None => cmd_run(&ctx, &cli.run),
        Some(Command::Run(a)) => cmd_run(&ctx, &a),
        Some(Command::Sweep(a)) => cmd_sweep(&ctx, &a),
        Some(Command::Sensitivity(a)) => cmd_sensitivity(&ctx, &a),
        Some(Command::ToothTip(a)) => cmd_tooth(&ctx, &a),
        Some(Command::Explain(a)) => {
            let specs = suite::load_any(&a.scenario, ctx.cfg.run.seed).usage()?;
            let deployed = deployments(&specs, std::slice::from_ref(&a.scenario))?;
            let spec = match &a.run {
                Some(n) => specs
                    .iter()
                    .find(|s| &s.name == n)
                    .with_context(|| format!("no run {n}"))?,
                None => specs.first().context("no run in the file")?,
            };
            let variants = build_variants(&ctx)?;
            let variants = deploy::variants_for(&spec.name, &variants, &deployed, &ctx.src)?;
            engine::explain(spec, &ctx.src, &variants, &ctx.cfg, a.t)?;
            Ok(Exit::Ok)
        }
        Some(Command::Crosscheck(a)) => cmd_crosscheck(&ctx, &a),
        Some(Command::Delays(a)) => {
            let rows = delays::delays(&a.file)?;
            emit(&a.out, &serde_json::to_value(&rows)?, || {
                delays::print(&rows)
            })?;
            Ok(Exit::Ok)
        }
        Some(Command::Log(a)) => {
            logeval::cmd_log(&ctx.cfg, &a.file, a.out.json, a.out.out.as_deref())
        }
    }
}

/// The detector overrides the suites among `files` give their runs (`[detectors]`); each must
/// name one of `specs`.
fn deployments(specs: &[RunSpec], files: &[PathBuf]) -> Result<Deployments> {
    let mut out = Deployments::new();
    for f in files {
        for (run, sets) in suite::detector_sets(f).usage()? {
            if !specs.iter().any(|s| s.name == run) {
                return Err(lhd_app::exit::usage(format!(
                    "{}: [detectors] {run}: no run of that name",
                    f.display()
                )));
            }
            out.insert(run, Overrides::parse(&sets).usage()?);
        }
    }
    Ok(out)
}

/// The runs of `files` (default: the suite of `config/eval.toml`), the first `o.mc_runs` of each
/// Monte Carlo set, only those named by `o.runs` when given; and their detector overrides.
fn load_specs(ctx: &Ctx, files: &[PathBuf], o: &OutArgs) -> Result<(Vec<RunSpec>, Deployments)> {
    let files: Vec<PathBuf> = if files.is_empty() {
        vec![ctx.src.suite_path(&ctx.cfg.files)]
    } else {
        files.to_vec()
    };
    let mut specs = Vec::new();
    for f in &files {
        specs.extend(suite::load_any(f, ctx.cfg.run.seed).usage()?);
    }
    let deployed = deployments(&specs, &files)?;
    if !o.runs.is_empty() {
        for n in &o.runs {
            if !specs.iter().any(|s| &s.name == n) {
                return Err(lhd_app::exit::usage(format!(
                    "--run {n}: no run of that name"
                )));
            }
        }
        specs.retain(|s| o.runs.contains(&s.name));
    }
    if let Some(n) = o.mc_runs {
        let mut seen: std::collections::BTreeMap<String, usize> = Default::default();
        specs.retain(|s| {
            if s.group == "scenario" {
                return true;
            }
            let c = seen.entry(s.group.clone()).or_default();
            *c += 1;
            *c <= n
        });
    }
    if specs.is_empty() {
        bail!("no runs to evaluate");
    }
    let mut names = std::collections::BTreeSet::new();
    for s in &specs {
        if !names.insert(s.name.clone()) {
            bail!(
                "two runs are named `{}`: scenario names must be unique",
                s.name
            );
        }
    }
    Ok((specs, deployed))
}

fn build_variants(ctx: &Ctx) -> Result<Vec<Variant>> {
    ctx.cfg
        .variants
        .iter()
        .map(|v| {
            let o = Overrides::parse(&v.set)?;
            if !o.sim.is_empty() {
                bail!(
                    "variant {}: sim overrides belong in scenarios or sweeps, not variants",
                    v.name
                );
            }
            Variant::build(&v.name, &v.detectors, &o, &ctx.src)
                .with_context(|| format!("variant {}", v.name))
        })
        .collect()
}

/// Runs every (spec, extra sim overrides) pair in parallel, with a progress bar; a run with
/// detector overrides in `deployed` is judged by the variants built again over them.
fn execute(
    ctx: &Ctx,
    jobs: &[(RunSpec, Vec<String>)],
    variants: &[Variant],
    deployed: &Deployments,
    work: Work,
    what: &str,
) -> Result<Vec<RunOut>> {
    let pb = ProgressBar::new(jobs.len() as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} runs, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    let done = std::sync::atomic::AtomicUsize::new(0);
    let step = (jobs.len() / 20).max(1);
    let out: Vec<Result<RunOut>> = jobs
        .par_iter()
        .map(|(spec, extra)| {
            let r = deploy::variants_for(&spec.name, variants, deployed, &ctx.src)
                .and_then(|vs| engine::run(spec, &ctx.src, extra, &vs, &ctx.cfg, work));
            pb.inc(1);
            if pb.is_hidden() {
                // No terminal: a plain progress line every 5 %.
                let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if k.is_multiple_of(step) || k == jobs.len() {
                    eprintln!("{what}: {k}/{} runs", jobs.len());
                }
            }
            pb.set_message(spec.name.clone());
            r
        })
        .collect();
    pb.finish_and_clear();
    out.into_iter().collect()
}

fn cmd_run(ctx: &Ctx, a: &RunArgs) -> Result<Exit> {
    let (specs, deployed) = load_specs(ctx, &a.scenarios, &a.out)?;
    let variants = build_variants(ctx)?;
    let jobs: Vec<(RunSpec, Vec<String>)> = specs
        .into_iter()
        .map(|s| (s, a.out.sim_set.clone()))
        .collect();
    let t0 = std::time::Instant::now();
    let work = Work {
        tunnel: true,
        truck: true,
        tooth: true,
    };
    let runs = execute(ctx, &jobs, &variants, &deployed, work, "evaluating")?;
    let rep = report::Report::new(
        &ctx.cfg,
        &ctx.src,
        &variants,
        &runs,
        t0.elapsed().as_secs_f64(),
    );
    emit(&a.out, &rep.to_json()?, || rep.print_table())?;
    if let Some(dir) = &a.out.plots {
        let font = plot::prepare(dir, &ctx.cfg.plots)?;
        for r in runs.iter().filter(|r| r.group == "scenario") {
            let p = dir.join(format!("clearance_{}.png", r.name.replace('/', "_")));
            plot::clearance_over_time(&p, r, &variants, &ctx.cfg.plots, font)?;
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(if a.out.fail_on_miss && rep.default_missed() > 0 {
        Exit::Failure
    } else {
        Exit::Ok
    })
}

/// The sensitivity files shipped with the realistic suite (relative to eval.toml's folder).
const SENSITIVITY_FILES: [&str; 2] = [
    "scenarios/realistic/sensitivity.toml",
    "scenarios/realistic/sensitivity_truck.toml",
];

fn cmd_sensitivity(ctx: &Ctx, a: &RunArgs) -> Result<Exit> {
    let files: Vec<PathBuf> = if a.scenarios.is_empty() {
        SENSITIVITY_FILES
            .iter()
            .map(|f| ctx.src.dir.join(f))
            .collect()
    } else {
        a.scenarios.clone()
    };
    // --mc-runs counts the draws of every level here, not of every group.
    let all = OutArgs {
        mc_runs: None,
        ..a.out.clone()
    };
    let (mut specs, deployed) = load_specs(ctx, &files, &all)?;
    if let Some(n) = a.out.mc_runs {
        // The first N draws of every level.
        let mut seen: std::collections::BTreeMap<(String, String), usize> = Default::default();
        specs.retain(|s| {
            s.sweep.as_ref().is_some_and(|w| {
                let c = seen.entry((s.group.clone(), w.level.clone())).or_default();
                *c += 1;
                *c <= n
            })
        });
    }
    let base = ctx.cfg.variants.first().context("no default variant")?;
    let o = Overrides::parse(&base.set)?;
    let v = Variant::build(
        &base.name,
        &[Detector::Tunnel, Detector::Truck],
        &o,
        &ctx.src,
    )?;
    let jobs: Vec<(RunSpec, Vec<String>)> = specs
        .iter()
        .filter(|s| s.sweep.is_some())
        .map(|s| (s.clone(), a.out.sim_set.clone()))
        .collect();
    let t0 = std::time::Instant::now();
    let runs = execute(
        ctx,
        &jobs,
        std::slice::from_ref(&v),
        &deployed,
        work_all(),
        "sensitivity",
    )?;
    let swept: Vec<RunSpec> = jobs.into_iter().map(|j| j.0).collect();
    let rep = sensitivity::Sensitivity::new(
        &swept,
        &runs,
        &base.name,
        &ctx.cfg,
        t0.elapsed().as_secs_f64(),
    )
    .usage()?;
    emit(&a.out, &serde_json::to_value(&rep)?, || rep.print_table())?;
    if let Some(dir) = &a.out.plots {
        let font = plot::prepare(dir, &ctx.cfg.plots)?;
        let p = dir.join("sensitivity.png");
        plot::sensitivity(&p, &rep, &ctx.cfg.plots, font)?;
        eprintln!("wrote {}", p.display());
    }
    Ok(Exit::Ok)
}

fn emit(o: &OutArgs, json: &serde_json::Value, table: impl FnOnce()) -> Result<()> {
    let text = serde_json::to_string_pretty(json)?;
    if let Some(p) = &o.out {
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
        }
        std::fs::write(p, format!("{text}\n"))
            .with_context(|| format!("cannot write {}", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    if o.json {
        println!("{text}");
    } else {
        table();
    }
    Ok(())
}

/// `alias` -> `FILE:KEY`.
fn resolve_param(p: &str) -> String {
    match p {
        "voxel_size" | "voxel_leaf" => "tunnel:tunnel.voxel_leaf",
        "eps" => "tunnel:tunnel.dbscan.eps",
        "min_pts" => "tunnel:tunnel.dbscan.min_pts",
        "threshold" => "tunnel:tunnel.thresholds.collision",
        "mode" | "segmentation" => "tunnel:tunnel.mode",
        "truck_model" => "machine:truck.model",
        other => other,
    }
    .to_string()
}

fn cmd_sweep(ctx: &Ctx, a: &SweepArgs) -> Result<Exit> {
    let param = resolve_param(&a.param);
    let (target, _) = split_target(&format!("{param}=0")).context("--param")?;
    let (specs, deployed) = load_specs(ctx, &a.scenarios, &a.out)?;
    let base = ctx.cfg.variants.first().context("no default variant")?;
    let base_o = Overrides::parse(&base.set)?;
    let detectors: Vec<Detector> = match target {
        Target::Tunnel => vec![Detector::Tunnel],
        Target::Truck => vec![Detector::Truck],
        Target::Machine | Target::Sim => vec![Detector::Tunnel, Detector::Truck],
    };
    let t0 = std::time::Instant::now();
    let mut points = Vec::new();
    if target == Target::Sim {
        // Each value changes the world: separate runs, the default detectors.
        let v = Variant::build("default", &detectors, &base_o, &ctx.src)?;
        let key = param
            .split_once(':')
            .map(|x| x.1)
            .unwrap_or(&param)
            .to_string();
        for val in &a.values {
            let jobs: Vec<(RunSpec, Vec<String>)> = specs
                .iter()
                .map(|s| {
                    let mut set = a.out.sim_set.clone();
                    set.push(format!("{key}={val}"));
                    (s.clone(), set)
                })
                .collect();
            let runs = execute(
                ctx,
                &jobs,
                std::slice::from_ref(&v),
                &deployed,
                work_all(),
                &format!("{param}={val}"),
            )?;
            points.push(report::SweepPoint::new(val, &runs, 0, &ctx.cfg));
        }
    } else {
        let mut variants = Vec::new();
        for val in &a.values {
            let mut o = base_o.clone();
            let (t, kv) = split_target(&format!("{param}={val}"))?;
            o.push(t, kv);
            variants.push(
                Variant::build(&format!("{param}={val}"), &detectors, &o, &ctx.src)
                    .with_context(|| format!("{param}={val}"))?,
            );
        }
        let jobs: Vec<(RunSpec, Vec<String>)> = specs
            .iter()
            .map(|s| (s.clone(), a.out.sim_set.clone()))
            .collect();
        let runs = execute(
            ctx,
            &jobs,
            &variants,
            &deployed,
            work_all(),
            &format!("sweep {param}"),
        )?;
        for (i, val) in a.values.iter().enumerate() {
            points.push(report::SweepPoint::new(val, &runs, i, &ctx.cfg));
        }
    }
    let sweep = report::Sweep {
        param: param.clone(),
        points,
        runs: specs.len(),
        wall_s: t0.elapsed().as_secs_f64(),
    };
    emit(&a.out, &serde_json::to_value(&sweep)?, || {
        sweep.print_table()
    })?;
    if let Some(dir) = &a.out.plots {
        let font = plot::prepare(dir, &ctx.cfg.plots)?;
        let name = param.replace([':', '.'], "_");
        let p = dir.join(format!("sweep_{name}.png"));
        plot::sweep(&p, &sweep, &ctx.cfg.plots, font)?;
        eprintln!("wrote {}", p.display());
    }
    Ok(Exit::Ok)
}

fn work_all() -> Work {
    Work {
        tunnel: true,
        truck: true,
        tooth: false,
    }
}

fn cmd_tooth(ctx: &Ctx, a: &ToothArgs) -> Result<Exit> {
    let only_named = OutArgs {
        mc_runs: Some(0),
        ..a.out.clone()
    };
    let (mut specs, deployed) = load_specs(ctx, &a.scenarios, &only_named)?;
    if a.scenarios.is_empty() {
        specs.retain(|s| s.group == "scenario");
    }
    let profiles: Vec<String> = if a.profile.is_empty() {
        ["ideal", "shipped", "realistic"]
            .iter()
            .filter(|p| ctx.cfg.sensor_profiles.contains_key(**p))
            .map(|p| p.to_string())
            .collect()
    } else {
        a.profile.clone()
    };
    let base = ctx.cfg.variants.first().context("no default variant")?;
    let mut rows = Vec::new();
    for p in &profiles {
        let set = ctx
            .cfg
            .sensor_profiles
            .get(p)
            .with_context(|| format!("no sensor profile `{p}` in [sensor_profiles]"))?;
        let o = Overrides::parse(set)?;
        // The profile's machine/tunnel/truck overrides (e.g. the lag the detector compensates)
        // apply to the detector's model, its sim overrides to the simulated sensors.
        let mut vset = base.set.clone();
        vset.extend(set.iter().filter(|s| !s.starts_with("sim:")).cloned());
        // The tooth tip is the truck detector's: from the same lag-compensated inclinations.
        let v = Variant::build(
            "default",
            &[Detector::Truck],
            &Overrides::parse(&vset)?,
            &ctx.src,
        )?;
        let jobs: Vec<(RunSpec, Vec<String>)> = specs
            .iter()
            .map(|s| {
                let mut set = a.out.sim_set.clone();
                set.extend(o.sim.iter().cloned());
                (s.clone(), set)
            })
            .collect();
        let work = Work {
            tunnel: false,
            truck: false,
            tooth: true,
        };
        let runs = execute(ctx, &jobs, std::slice::from_ref(&v), &deployed, work, p)?;
        rows.push(report::ToothProfile::new(p, set, &runs));
    }
    let out = serde_json::json!({ "tool": "lhd-eval tooth-tip", "profiles": rows,
        "paper": { "mean_cm": 1.41, "min_cm": 0.0, "max_cm": 2.52 } });
    emit(&a.out, &out, || report::print_tooth(&rows))?;
    Ok(Exit::Ok)
}

fn cmd_crosscheck(ctx: &Ctx, a: &CrosscheckArgs) -> Result<Exit> {
    let files: Vec<PathBuf> = if a.scenarios.is_empty() {
        #[derive(serde::Deserialize)]
        struct SuiteFile {
            #[serde(default)]
            scenarios: Vec<PathBuf>,
        }
        let suite = ctx.src.suite_path(&ctx.cfg.files);
        let text = std::fs::read_to_string(&suite)
            .with_context(|| format!("cannot read {}", suite.display()))?;
        let s: SuiteFile =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", suite.display()))?;
        let dir = suite.parent().map(PathBuf::from).unwrap_or_default();
        s.scenarios.into_iter().map(|p| dir.join(p)).collect()
    } else {
        a.scenarios.clone()
    };
    let mut checks = Vec::new();
    for f in &files {
        let specs = suite::load_any(f, ctx.cfg.run.seed).usage()?;
        if specs.len() != 1 || specs[0].group != "scenario" {
            bail!(
                "{}: the cross-check takes named scenarios, one run each",
                f.display()
            );
        }
        checks.push(crosscheck::check(
            &specs[0],
            f,
            &ctx.src,
            &ctx.cfg,
            a.lead,
            a.tolerance,
        )?);
    }
    crosscheck::print(&checks);
    if let Some(p) = &a.out {
        std::fs::write(p, serde_json::to_string_pretty(&checks)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let passed = checks
        .iter()
        .all(|c| c.detectors.iter().all(|d| d.passed()));
    Ok(if passed { Exit::Ok } else { Exit::Failure })
}
