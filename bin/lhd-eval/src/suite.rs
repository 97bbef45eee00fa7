//! The runs to evaluate: named scenario files, suite files listing them, and Monte Carlo sets
//! generated deterministically from a seed.

use anyhow::{Context, Result, bail};
use lhd_sim::ScenarioFile;
use lhd_sim::scenario::{Interpolation, Keyframe};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One simulation run: a scenario in a (possibly modified) world with a sensor-noise seed.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Unique name (`wall_left`, `monte_carlo/017`).
    pub name: String,
    /// `scenario` for a named file, the Monte Carlo set's name otherwise.
    pub group: String,
    pub scenario: ScenarioFile,
    /// `KEY=VALUE` overrides of the simulator configuration.
    pub sim_set: Vec<String>,
    pub seed: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    #[serde(default)]
    scenarios: Vec<PathBuf>,
    #[serde(default)]
    monte_carlo: Vec<PathBuf>,
}

/// A value in a Monte Carlo file.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Value {
    Number(f64),
    Expr(String),
    Dist(Dist),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
enum Dist {
    Uniform([f64; 2]),
    Normal([f64; 2]),
    Integer([i64; 2]),
    Choice(Vec<f64>),
}

#[derive(Debug, Deserialize)]
struct McKeyframe {
    t: f64,
    #[serde(flatten)]
    fields: BTreeMap<String, Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct McFile {
    name: String,
    #[serde(default)]
    description: String,
    runs: usize,
    seed: u64,
    #[serde(default)]
    interpolation: Interpolation,
    duration: Option<f64>,
    /// Variables in file order (toml keeps the order with `preserve_order`; we sort by
    /// dependency instead, see `resolve_vars`).
    #[serde(default)]
    vars: toml::Table,
    keyframes: Vec<McKeyframe>,
    #[serde(default)]
    sim: BTreeMap<String, Value>,
}

/// What a file on the command line (or in a suite) is.
pub fn load_any(path: &Path, default_seed: u64) -> Result<Vec<RunSpec>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not valid TOML", path.display()))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    if table.contains_key("scenarios") || table.contains_key("monte_carlo") {
        let s: SuiteFile = toml::from_str(&text)
            .with_context(|| format!("{}: not a suite file", path.display()))?;
        let mut out = Vec::new();
        for f in s.scenarios.iter().chain(&s.monte_carlo) {
            out.extend(load_any(&dir.join(f), default_seed)?);
        }
        Ok(out)
    } else if table.contains_key("runs") {
        let mc: McFile = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.to_string().trim_end()))?;
        generate(&mc).with_context(|| format!("Monte Carlo file {}", path.display()))
    } else {
        let file: ScenarioFile = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.to_string().trim_end()))?;
        Ok(vec![RunSpec {
            name: file.name.clone(),
            group: "scenario".into(),
            scenario: file,
            sim_set: Vec::new(),
            seed: default_seed,
        }])
    }
}

fn draw(d: &Dist, rng: &mut ChaCha8Rng) -> Result<f64> {
    Ok(match d {
        Dist::Uniform([lo, hi]) => {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                bail!("uniform [{lo}, {hi}]: lo must not exceed hi");
            }
            if lo == hi {
                *lo
            } else {
                rng.random_range(*lo..*hi)
            }
        }
        Dist::Normal([m, sd]) => {
            // Box-Muller: no extra dependency, deterministic for the stream.
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random::<f64>();
            m + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
        Dist::Integer([lo, hi]) => {
            if lo > hi {
                bail!("integer [{lo}, {hi}]: lo must not exceed hi");
            }
            rng.random_range(*lo..=*hi) as f64
        }
        Dist::Choice(v) => {
            if v.is_empty() {
                bail!("choice needs at least one value");
            }
            v[rng.random_range(0..v.len())]
        }
    })
}

/// Evaluates `expr`: terms joined by `+`/`-`, each a product of factors joined by `*`/`/`,
/// a factor a number or a variable.
pub fn eval_expr(expr: &str, vars: &BTreeMap<String, f64>) -> Result<f64> {
    let mut total = 0.0;
    let mut term = 1.0;
    let mut sign = 1.0;
    let mut op = '*';
    let mut expect_factor = true;
    let mut tokens = Vec::new();
    let mut cur = String::new();
    for c in expr.chars() {
        if "+-*/".contains(c) {
            if !cur.trim().is_empty() {
                tokens.push(cur.trim().to_string());
            }
            cur.clear();
            tokens.push(c.to_string());
        } else if c == '(' || c == ')' {
            bail!("`{expr}`: brackets are not supported");
        } else {
            cur.push(c);
        }
    }
    if !cur.trim().is_empty() {
        tokens.push(cur.trim().to_string());
    }
    for tok in tokens {
        match tok.as_str() {
            "+" | "-" if expect_factor => {
                // Unary sign.
                if tok == "-" {
                    sign = -sign;
                }
            }
            "+" | "-" => {
                total += sign * term;
                sign = if tok == "-" { -1.0 } else { 1.0 };
                term = 1.0;
                op = '*';
                expect_factor = true;
            }
            "*" | "/" if !expect_factor => {
                op = tok.chars().next().unwrap_or('*');
                expect_factor = true;
            }
            "*" | "/" => bail!("`{expr}`: operator without a left operand"),
            f => {
                if !expect_factor {
                    bail!("`{expr}`: missing operator before `{f}`");
                }
                let v = match f.parse::<f64>() {
                    Ok(v) => v,
                    Err(_) => *vars
                        .get(f)
                        .ok_or_else(|| anyhow::anyhow!("`{expr}`: unknown variable `{f}`"))?,
                };
                term = if op == '/' { term / v } else { term * v };
                expect_factor = false;
            }
        }
    }
    if expect_factor {
        bail!("`{expr}`: ends with an operator or is empty");
    }
    total += sign * term;
    if !total.is_finite() {
        bail!("`{expr}` is not finite");
    }
    Ok(total)
}

fn value(v: &Value, vars: &BTreeMap<String, f64>, rng: &mut ChaCha8Rng) -> Result<f64> {
    match v {
        Value::Number(x) => Ok(*x),
        Value::Expr(e) => eval_expr(e, vars),
        Value::Dist(d) => draw(d, rng),
    }
}

fn generate(mc: &McFile) -> Result<Vec<RunSpec>> {
    if mc.runs == 0 {
        bail!("runs must be at least 1");
    }
    // Variables in file order: toml::Table is a BTreeMap unless `preserve_order`, so keep the
    // order by resolving repeatedly until every variable's inputs are known.
    let mut var_defs: Vec<(String, Value)> = Vec::new();
    for (k, v) in &mc.vars {
        let val: Value =
            Value::deserialize(v.clone()).map_err(|e| anyhow::anyhow!("vars.{k}: {e}"))?;
        var_defs.push((k.clone(), val));
    }
    let mut out = Vec::with_capacity(mc.runs);
    for i in 0..mc.runs {
        let mut rng = ChaCha8Rng::seed_from_u64(mc.seed);
        rng.set_stream(i as u64 + 1);
        let mut vars = BTreeMap::new();
        // Draw every distribution first (in name order), then evaluate expressions until fixed.
        for (k, v) in &var_defs {
            if let Value::Dist(_) | Value::Number(_) = v {
                vars.insert(k.clone(), value(v, &vars, &mut rng)?);
            }
        }
        let mut pending: Vec<&(String, Value)> = var_defs
            .iter()
            .filter(|(k, _)| !vars.contains_key(k))
            .collect();
        while !pending.is_empty() {
            let before = pending.len();
            let mut still = Vec::new();
            for d in pending {
                match value(&d.1, &vars, &mut rng) {
                    Ok(x) => {
                        vars.insert(d.0.clone(), x);
                    }
                    Err(_) => still.push(d),
                }
            }
            if still.len() == before {
                let (k, v) = still[0];
                value(v, &vars, &mut rng).with_context(|| format!("vars.{k}"))?;
            }
            pending = still;
        }
        let mut keyframes = Vec::new();
        for (j, kf) in mc.keyframes.iter().enumerate() {
            let mut k = Keyframe {
                t: kf.t,
                ..Default::default()
            };
            for (name, v) in &kf.fields {
                let x =
                    value(v, &vars, &mut rng).with_context(|| format!("keyframe {j}: {name}"))?;
                let slot = match name.as_str() {
                    "x" => &mut k.x,
                    "y" => &mut k.y,
                    "yaw" => &mut k.yaw,
                    "pitch" => &mut k.pitch,
                    "roll" => &mut k.roll,
                    "q1" => &mut k.q1,
                    "q2" => &mut k.q2,
                    "truck_x" => &mut k.truck_x,
                    "truck_y" => &mut k.truck_y,
                    "truck_yaw" => &mut k.truck_yaw,
                    other => bail!("keyframe {j}: unknown field `{other}`"),
                };
                *slot = Some(x);
            }
            keyframes.push(k);
        }
        let mut sim_set = Vec::new();
        for (key, v) in &mc.sim {
            let x = value(v, &vars, &mut rng).with_context(|| format!("sim.{key}"))?;
            let is_int = matches!(v, Value::Dist(Dist::Integer(_)));
            sim_set.push(if is_int {
                format!("{key}={}", x as i64)
            } else {
                format!("{key}={x:?}")
            });
        }
        let seed = rng.random::<u64>();
        out.push(RunSpec {
            name: format!("{}/{i:03}", mc.name),
            group: mc.name.clone(),
            scenario: ScenarioFile {
                name: format!("{}/{i:03}", mc.name),
                description: mc.description.clone(),
                interpolation: mc.interpolation,
                duration: mc.duration,
                keyframes,
            },
            sim_set,
            seed,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expressions() {
        let mut v = BTreeMap::new();
        v.insert("a".to_string(), 2.0);
        v.insert("b".to_string(), 0.5);
        assert_eq!(eval_expr("a + 1", &v).unwrap(), 3.0);
        assert_eq!(eval_expr("-a * b + 3 / a", &v).unwrap(), -1.0 + 1.5);
        assert_eq!(eval_expr("a - b - b", &v).unwrap(), 1.0);
        assert!(eval_expr("a +", &v).is_err());
        assert!(eval_expr("c", &v).is_err());
        assert!(eval_expr("(a)", &v).is_err());
    }

    #[test]
    fn monte_carlo_file_is_deterministic_and_varied() {
        let p =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios/monte_carlo.toml");
        let a = load_any(&p, 1).unwrap();
        let b = load_any(&p, 1).unwrap();
        assert!(a.len() >= 200);
        assert_eq!(a[17].scenario, b[17].scenario);
        assert_eq!(a[17].sim_set, b[17].sim_set);
        assert_ne!(a[17].scenario, a[18].scenario);
        assert_ne!(a[17].seed, a[18].seed);
    }
}
