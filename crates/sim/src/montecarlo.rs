//! Monte Carlo sets and sensitivity sweeps: many runs drawn deterministically from a seed.
//!
//! A generator file (parsed TOML in, [`RunSpec`]s out; this module reads no file) holds a base
//! scenario whose keyframe values, and the world's and sensors' settings (`[sim]`, overrides of
//! `config/sim.toml`), are numbers, distributions drawn once per run, or expressions over drawn
//! variables (`[vars]`). `config/scenarios/monte_carlo.toml` documents the format.
//!
//! Values:
//! - a number (integer or float), or a string: an expression over `[vars]` (terms joined by `+`
//!   and `-`, each a product of numbers and variable names joined by `*` and `/`, no brackets);
//! - a distribution, a table with one key: `{ uniform = [lo, hi] }`, `{ normal = [mean, sd] }`,
//!   `{ integer = [lo, hi] }` (inclusive), `{ choice = [a, b, ...] }` (any TOML values, taken as
//!   written), `{ literal = <any TOML value> }`;
//! - in `[sim]` only: an array of values (`[{ uniform = [-2.1, -1.9] }, 0.0, 2.6]` for a mount
//!   position) or a table of values (an inline table such as one extra LiDAR), to any depth, and
//!   booleans (taken as written).
//!
//! Determinism: run `i` draws from ChaCha8 seeded with `seed`, stream `i + 1`: first the
//! distributions of `[vars]` in key order, then the keyframes' values in order (each keyframe's
//! fields in key order), then `[sim]` in key order, then the run's sensor-noise seed. A sweep
//! (`[[sweep]]`) repeats the same `runs` draws at each of its levels with one key set to the level,
//! so the levels of a factor are compared on the same runs.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::SimError;
use crate::key::KeyPath;
use crate::scenario::{Interpolation, Keyframe, PoseFrame, ScenarioFile};

/// One simulation run: a scenario in a (possibly modified) world with a sensor-noise seed.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Unique name (`wall_left`, `monte_carlo/017`, `sensitivity/blocky=0.1/003`).
    pub name: String,
    /// `scenario` for a named file, the Monte Carlo set's name otherwise (with the factor for a
    /// sweep: `sensitivity/blocky`).
    pub group: String,
    /// The scenario (keyframes).
    pub scenario: ScenarioFile,
    /// `KEY=VALUE` overrides of the simulator configuration, applied in order.
    pub sim_set: Vec<String>,
    /// Sensor-noise seed.
    pub seed: u64,
    /// The factor and level of a sensitivity sweep (`None` for other runs).
    pub sweep: Option<SweepLevel>,
}

/// Which level of which swept factor a run belongs to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SweepLevel {
    /// The factor's name (`blocky_step`).
    pub factor: String,
    /// The override key the factor sets (`scene.blocky.step_height`).
    pub key: String,
    /// The level as written (`0.1`, `"multibeam"`).
    pub level: String,
}

/// Whether a parsed TOML file is a Monte Carlo generator (it has `runs`).
pub fn is_generator(file: &toml::Table) -> bool {
    file.contains_key("runs")
}

/// A distribution.
#[derive(Clone, Debug, PartialEq)]
enum Dist {
    Uniform(f64, f64),
    Normal(f64, f64),
    Integer(i64, i64),
    Choice(Vec<toml::Value>),
}

/// A value of a generator file.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Float(f64),
    Integer(i64),
    Expr(String),
    Dist(Dist),
    Literal(toml::Value),
    Array(Vec<Value>),
    Table(Vec<(String, Value)>),
}

const DISTS: [&str; 5] = ["uniform", "normal", "integer", "choice", "literal"];

fn bad(key: &KeyPath, message: impl Into<String>) -> SimError {
    SimError::Generator {
        key: key.clone(),
        message: message.into(),
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn pair(v: &toml::Value, key: &KeyPath, what: &str) -> Result<(f64, f64), SimError> {
    match v.as_array().map(|a| a.as_slice()) {
        Some([a, b]) => match (number(a), number(b)) {
            (Some(a), Some(b)) => Ok((a, b)),
            _ => Err(bad(key, format!("{what} takes two numbers"))),
        },
        _ => Err(bad(key, format!("{what} takes two numbers [a, b]"))),
    }
}

/// Parses a value; `nested` allows arrays and tables of values (in `[sim]`).
fn parse(v: &toml::Value, key: &KeyPath, nested: bool) -> Result<Value, SimError> {
    Ok(match v {
        toml::Value::Float(x) => Value::Float(*x),
        toml::Value::Integer(i) => Value::Integer(*i),
        toml::Value::String(s) => Value::Expr(s.clone()),
        toml::Value::Table(t) if t.len() == 1 && DISTS.iter().any(|d| t.contains_key(*d)) => {
            let (name, arg) = t.iter().next().expect("one entry");
            let key = key.key(name);
            Value::Dist(match name.as_str() {
                "uniform" => {
                    let (lo, hi) = pair(arg, &key, "uniform")?;
                    if lo.is_nan() || hi.is_nan() || lo > hi {
                        return Err(bad(
                            &key,
                            format!("uniform [{lo}, {hi}]: lo must not exceed hi"),
                        ));
                    }
                    Dist::Uniform(lo, hi)
                }
                "normal" => {
                    let (m, sd) = pair(arg, &key, "normal")?;
                    if !(m.is_finite() && sd.is_finite() && sd >= 0.0) {
                        return Err(bad(
                            &key,
                            "normal [mean, sd] needs finite values and sd >= 0",
                        ));
                    }
                    Dist::Normal(m, sd)
                }
                "integer" => match arg.as_array().map(|a| a.as_slice()) {
                    Some([toml::Value::Integer(lo), toml::Value::Integer(hi)]) => {
                        if lo > hi {
                            return Err(bad(
                                &key,
                                format!("integer [{lo}, {hi}]: lo must not exceed hi"),
                            ));
                        }
                        Dist::Integer(*lo, *hi)
                    }
                    _ => return Err(bad(&key, "integer takes two integers [lo, hi]")),
                },
                "choice" => match arg.as_array() {
                    Some(a) if !a.is_empty() => Dist::Choice(a.clone()),
                    _ => return Err(bad(&key, "choice needs a non-empty array of values")),
                },
                _ => return Ok(Value::Literal(arg.clone())),
            })
        }
        toml::Value::Table(t) if t.keys().any(|k| DISTS.contains(&k.as_str())) => {
            return Err(bad(
                key,
                "a distribution is a table with exactly one key (uniform, normal, integer, choice or literal)",
            ));
        }
        toml::Value::Boolean(_) | toml::Value::Datetime(_) if nested => Value::Literal(v.clone()),
        toml::Value::Array(a) if nested => Value::Array(
            a.iter()
                .enumerate()
                .map(|(i, v)| parse(v, &key.index(i), true))
                .collect::<Result<_, _>>()?,
        ),
        toml::Value::Table(t) if nested => {
            let mut entries: Vec<(&String, &toml::Value)> = t.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            Value::Table(
                entries
                    .into_iter()
                    .map(|(k, v)| Ok((k.clone(), parse(v, &key.key(k), true)?)))
                    .collect::<Result<_, SimError>>()?,
            )
        }
        other => {
            return Err(bad(
                key,
                format!(
                    "expected a number, an expression or a distribution, found a {}",
                    other.type_str()
                ),
            ));
        }
    })
}

fn draw(d: &Dist, rng: &mut ChaCha8Rng) -> toml::Value {
    match d {
        Dist::Uniform(lo, hi) => toml::Value::Float(if lo == hi {
            *lo
        } else {
            rng.random_range(*lo..*hi)
        }),
        Dist::Normal(m, sd) => {
            // Box-Muller: deterministic for the stream, no extra dependency.
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random::<f64>();
            toml::Value::Float(
                m + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos(),
            )
        }
        Dist::Integer(lo, hi) => toml::Value::Integer(rng.random_range(*lo..=*hi)),
        Dist::Choice(v) => v[rng.random_range(0..v.len())].clone(),
    }
}

/// Evaluates `expr`: terms joined by `+`/`-`, each a product of factors joined by `*`/`/`, a
/// factor a number or a variable. The error is a message (the caller names the key).
pub fn eval_expr(expr: &str, vars: &BTreeMap<String, f64>) -> Result<f64, String> {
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
            return Err(format!("`{expr}`: brackets are not supported"));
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
            "*" | "/" => return Err(format!("`{expr}`: operator without a left operand")),
            f => {
                if !expect_factor {
                    return Err(format!("`{expr}`: missing operator before `{f}`"));
                }
                let v = match f.parse::<f64>() {
                    Ok(v) => v,
                    Err(_) => *vars
                        .get(f)
                        .ok_or_else(|| format!("`{expr}`: unknown variable `{f}`"))?,
                };
                term = if op == '/' { term / v } else { term * v };
                expect_factor = false;
            }
        }
    }
    if expect_factor {
        return Err(format!("`{expr}`: ends with an operator or is empty"));
    }
    total += sign * term;
    if !total.is_finite() {
        return Err(format!("`{expr}` is not finite"));
    }
    Ok(total)
}

/// Evaluates a value to TOML (drawing its distributions).
fn eval(
    v: &Value,
    vars: &BTreeMap<String, f64>,
    rng: &mut ChaCha8Rng,
    key: &KeyPath,
) -> Result<toml::Value, SimError> {
    Ok(match v {
        Value::Float(x) => toml::Value::Float(*x),
        Value::Integer(i) => toml::Value::Integer(*i),
        Value::Expr(e) => toml::Value::Float(eval_expr(e, vars).map_err(|m| bad(key, m))?),
        Value::Dist(d) => draw(d, rng),
        Value::Literal(l) => l.clone(),
        Value::Array(a) => toml::Value::Array(
            a.iter()
                .enumerate()
                .map(|(i, v)| eval(v, vars, rng, &key.index(i)))
                .collect::<Result<_, _>>()?,
        ),
        Value::Table(t) => toml::Value::Table(
            t.iter()
                .map(|(k, v)| Ok((k.clone(), eval(v, vars, rng, &key.key(k))?)))
                .collect::<Result<_, SimError>>()?,
        ),
    })
}

fn as_f64(v: &toml::Value, key: &KeyPath) -> Result<f64, SimError> {
    number(v).ok_or_else(|| bad(key, format!("must be a number, drew a {}", v.type_str())))
}

/// TOML text of a drawn value, as a `--set` takes it: floats in Rust's shortest round-trip form.
pub fn format_value(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => format!("{x:?}"),
        toml::Value::Integer(i) => format!("{i}"),
        toml::Value::Array(a) => format!(
            "[{}]",
            a.iter().map(format_value).collect::<Vec<_>>().join(", ")
        ),
        toml::Value::Table(t) => {
            let mut entries: Vec<(&String, &toml::Value)> = t.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            format!(
                "{{ {} }}",
                entries
                    .iter()
                    .map(|(k, v)| format!("{} = {}", bare_or_quoted(k), format_value(v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
        other => other.to_string(),
    }
}

fn bare_or_quoted(k: &str) -> String {
    if !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        k.to_string()
    } else {
        toml::Value::String(k.to_string()).to_string()
    }
}

/// A parsed generator file.
#[derive(Debug)]
struct Generator {
    name: String,
    description: String,
    runs: usize,
    seed: u64,
    interpolation: Interpolation,
    pose_frame: PoseFrame,
    duration: Option<f64>,
    /// Variables, sorted by name.
    vars: Vec<(String, Value)>,
    /// Keyframes: time and fields sorted by name.
    keyframes: Vec<(f64, Vec<(String, Value)>)>,
    /// `[sim]`, sorted by key.
    sim: Vec<(String, Value)>,
    sweeps: Vec<Sweep>,
}

/// One run's draws: keyframes, `[sim]` values (key, value) and the sensor-noise seed.
type Draw = (Vec<Keyframe>, Vec<(String, toml::Value)>, u64);

#[derive(Debug)]
struct Sweep {
    factor: String,
    key: String,
    levels: Vec<toml::Value>,
}

const TOP_KEYS: [&str; 11] = [
    "name",
    "description",
    "runs",
    "seed",
    "interpolation",
    "pose_frame",
    "duration",
    "vars",
    "keyframes",
    "sim",
    "sweep",
];

fn sorted(t: &toml::Table) -> Vec<(&String, &toml::Value)> {
    let mut v: Vec<_> = t.iter().collect();
    v.sort_by(|a, b| a.0.cmp(b.0));
    v
}

fn typed<T: serde::de::DeserializeOwned>(
    file: &toml::Table,
    key: &str,
) -> Result<Option<T>, SimError> {
    file.get(key)
        .map(|v| {
            T::deserialize(v.clone())
                .map_err(|e| bad(&KeyPath::dotted(key), e.to_string().trim_end()))
        })
        .transpose()
}

impl Generator {
    fn parse(file: &toml::Table) -> Result<Self, SimError> {
        let root = KeyPath::default();
        for k in file.keys() {
            if !TOP_KEYS.contains(&k.as_str()) {
                return Err(bad(
                    &root.key(k),
                    format!("unknown key, expected one of {}", TOP_KEYS.join(", ")),
                ));
            }
        }
        let need = |k: &str| bad(&root.key(k), "missing");
        let name: String = typed(file, "name")?.ok_or_else(|| need("name"))?;
        let runs: usize = typed(file, "runs")?.ok_or_else(|| need("runs"))?;
        if runs == 0 {
            return Err(bad(&root.key("runs"), "runs must be at least 1"));
        }
        let seed: u64 = typed(file, "seed")?.ok_or_else(|| need("seed"))?;
        let vars = match file.get("vars") {
            None => Vec::new(),
            Some(toml::Value::Table(t)) => sorted(t)
                .into_iter()
                .map(|(k, v)| Ok((k.clone(), parse(v, &root.key("vars").key(k), false)?)))
                .collect::<Result<_, SimError>>()?,
            Some(_) => return Err(bad(&root.key("vars"), "must be a table")),
        };
        let kf_path = root.key("keyframes");
        let mut keyframes = Vec::new();
        match file.get("keyframes") {
            Some(toml::Value::Array(a)) => {
                for (j, k) in a.iter().enumerate() {
                    let at = kf_path.index(j);
                    let toml::Value::Table(t) = k else {
                        return Err(bad(&at, "a keyframe is a table"));
                    };
                    let time = t
                        .get("t")
                        .and_then(number)
                        .ok_or_else(|| bad(&at.key("t"), "every keyframe needs a time t (s)"))?;
                    let mut fields = Vec::new();
                    for (name, v) in sorted(t) {
                        if name == "t" {
                            continue;
                        }
                        if Keyframe::default().field_mut(name).is_none() {
                            return Err(bad(
                                &at.key(name),
                                format!(
                                    "unknown keyframe field, expected one of {}",
                                    Keyframe::FIELDS.join(", ")
                                ),
                            ));
                        }
                        fields.push((name.clone(), parse(v, &at.key(name), false)?));
                    }
                    keyframes.push((time, fields));
                }
            }
            _ => {
                return Err(bad(
                    &kf_path,
                    "an array of keyframes ([[keyframes]]) is needed",
                ));
            }
        }
        let sim = match file.get("sim") {
            None => Vec::new(),
            Some(toml::Value::Table(t)) => sorted(t)
                .into_iter()
                .map(|(k, v)| Ok((k.clone(), parse(v, &root.key("sim").key(k), true)?)))
                .collect::<Result<_, SimError>>()?,
            Some(_) => return Err(bad(&root.key("sim"), "must be a table of KEY = value")),
        };
        let mut sweeps = Vec::new();
        if let Some(s) = file.get("sweep") {
            let toml::Value::Array(a) = s else {
                return Err(bad(&root.key("sweep"), "an array of tables ([[sweep]])"));
            };
            for (i, s) in a.iter().enumerate() {
                let at = root.key("sweep").index(i);
                let t = s.as_table().ok_or_else(|| bad(&at, "a table"))?;
                for k in t.keys() {
                    if !["factor", "key", "levels"].contains(&k.as_str()) {
                        return Err(bad(&at.key(k), "unknown key (factor, key, levels)"));
                    }
                }
                let text = |k: &str| {
                    t.get(k)
                        .and_then(|v| v.as_str())
                        .map(str::to_string)
                        .ok_or_else(|| bad(&at.key(k), "a string is needed"))
                };
                let levels = match t.get("levels") {
                    Some(toml::Value::Array(l)) if !l.is_empty() => l.clone(),
                    _ => return Err(bad(&at.key("levels"), "a non-empty array of values")),
                };
                sweeps.push(Sweep {
                    factor: text("factor")?,
                    key: text("key")?,
                    levels,
                });
            }
        }
        Ok(Self {
            name,
            description: typed(file, "description")?.unwrap_or_default(),
            runs,
            seed,
            interpolation: typed(file, "interpolation")?.unwrap_or_default(),
            pose_frame: typed(file, "pose_frame")?.unwrap_or_default(),
            duration: typed(file, "duration")?,
            vars,
            keyframes,
            sim,
            sweeps,
        })
    }

    /// Run `i`'s draws: the scenario's keyframes, the `[sim]` values and the noise seed.
    fn draw_run(&self, i: usize) -> Result<Draw, SimError> {
        let root = KeyPath::default();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(i as u64 + 1);
        let mut vars = BTreeMap::new();
        // Every distribution (and number) first, in name order; then the expressions until every
        // variable's inputs are known.
        for (k, v) in &self.vars {
            if !matches!(v, Value::Expr(_)) {
                let x = eval(v, &vars, &mut rng, &root.key("vars").key(k))?;
                vars.insert(k.clone(), as_f64(&x, &root.key("vars").key(k))?);
            }
        }
        let mut pending: Vec<&(String, Value)> = self
            .vars
            .iter()
            .filter(|(k, _)| !vars.contains_key(k))
            .collect();
        while !pending.is_empty() {
            let before = pending.len();
            let mut still = Vec::new();
            for d in pending {
                let at = root.key("vars").key(&d.0);
                match eval(&d.1, &vars, &mut rng, &at) {
                    Ok(x) => {
                        vars.insert(d.0.clone(), as_f64(&x, &at)?);
                    }
                    Err(_) => still.push(d),
                }
            }
            if still.len() == before {
                let (k, v) = still[0];
                eval(v, &vars, &mut rng, &root.key("vars").key(k))?;
            }
            pending = still;
        }
        let mut keyframes = Vec::with_capacity(self.keyframes.len());
        for (j, (t, fields)) in self.keyframes.iter().enumerate() {
            let mut k = Keyframe {
                t: *t,
                ..Default::default()
            };
            for (name, v) in fields {
                let at = root.key("keyframes").index(j).key(name);
                let x = as_f64(&eval(v, &vars, &mut rng, &at)?, &at)?;
                *k.field_mut(name).expect("checked when parsed") = Some(x);
            }
            keyframes.push(k);
        }
        let mut sim = Vec::with_capacity(self.sim.len());
        for (key, v) in &self.sim {
            sim.push((
                key.clone(),
                eval(v, &vars, &mut rng, &root.key("sim").key(key))?,
            ));
        }
        let seed = rng.random::<u64>();
        Ok((keyframes, sim, seed))
    }

    fn spec(
        &self,
        name: String,
        group: String,
        keyframes: Vec<Keyframe>,
        sim_set: Vec<String>,
        seed: u64,
        sweep: Option<SweepLevel>,
    ) -> RunSpec {
        RunSpec {
            name: name.clone(),
            group,
            scenario: ScenarioFile {
                name,
                description: self.description.clone(),
                interpolation: self.interpolation,
                pose_frame: self.pose_frame,
                duration: self.duration,
                keyframes,
                sim: toml::Table::new(),
            },
            sim_set,
            seed,
            sweep,
        }
    }
}

/// The runs of a generator file (parsed TOML). Without `[[sweep]]`: `runs` runs named
/// `NAME/000`...; with sweeps: for every factor and level, the same `runs` draws with the
/// factor's key set to the level, named `NAME/FACTOR=LEVEL/000`.
pub fn generate(file: &toml::Table) -> Result<Vec<RunSpec>, SimError> {
    let g = Generator::parse(file)?;
    let draws = (0..g.runs)
        .map(|i| g.draw_run(i))
        .collect::<Result<Vec<_>, _>>()?;
    let set = |sim: &[(String, toml::Value)]| -> Vec<String> {
        sim.iter()
            .map(|(k, v)| format!("{k}={}", format_value(v)))
            .collect()
    };
    let mut out = Vec::new();
    if g.sweeps.is_empty() {
        for (i, (kf, sim, seed)) in draws.into_iter().enumerate() {
            out.push(g.spec(
                format!("{}/{i:03}", g.name),
                g.name.clone(),
                kf,
                set(&sim),
                seed,
                None,
            ));
        }
        return Ok(out);
    }
    for s in &g.sweeps {
        for level in &s.levels {
            let label = format_value(level);
            for (i, (kf, sim, seed)) in draws.iter().enumerate() {
                // The swept key replaces a drawn value of the same key, and is applied last.
                let mut sim_set: Vec<String> = set(sim)
                    .into_iter()
                    .filter(|e| e.split_once('=').map(|(k, _)| k) != Some(s.key.as_str()))
                    .collect();
                sim_set.push(format!("{}={label}", s.key));
                let group = format!("{}/{}", g.name, s.factor);
                out.push(g.spec(
                    format!("{group}={label}/{i:03}"),
                    group,
                    kf.clone(),
                    sim_set,
                    *seed,
                    Some(SweepLevel {
                        factor: s.factor.clone(),
                        key: s.key.clone(),
                        level: label.clone(),
                    }),
                ));
            }
        }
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
        assert!(eval_expr("a / 0", &v).is_err());
    }

    #[test]
    fn values_format_as_toml_that_reads_back() {
        let v: toml::Table = toml::from_str(
            "a = [1.5, 2, -0.1]\nb = { id = \"left\", position = [0.1, 0.2, 0.3], \"odd key\" = true }",
        )
        .unwrap();
        for (_, x) in v.iter() {
            let back: toml::Table = toml::from_str(&format!("v = {}", format_value(x))).unwrap();
            assert_eq!(&back["v"], x);
        }
        assert_eq!(format_value(&toml::Value::Float(0.1)), "0.1");
        assert_eq!(format_value(&toml::Value::Integer(7)), "7");
    }
}
