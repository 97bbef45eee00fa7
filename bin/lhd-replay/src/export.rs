//! `lhd-replay export`: point clouds as PLY or PCD files, other channels as CSV or JSON lines.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lcm_codec::Message;
use lcm_log::Event;
use lhd_app::exit::{Exit, UsageContext};
use lhd_app::log_input::LogInput;
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, LhdPose, PointCloud, SimTruth, TruckPose};

use crate::cloud_files::{self, CloudFormat};
use crate::types;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TableFormat {
    /// One CSV file per channel, a header line, one row per message.
    Csv,
    /// One JSON object per line per message.
    Jsonl,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The log file.
    log: PathBuf,
    /// Output folder (created if missing; existing files in it are not overwritten unless
    /// --overwrite).
    #[arg(long, short, required_unless_present = "mcap", conflicts_with = "mcap")]
    out: Option<PathBuf>,
    /// Write one MCAP file for Foxglove Studio instead of a folder: clouds as
    /// foxglove.PointCloud, the other messages as plottable JSON, the bucket, the truck and the
    /// closest pair as scene entities, the frames as transforms.
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// With --mcap: the machine description the scene and transforms come from. Default: the
    /// config folder's machine.toml (no scene when there is none).
    #[arg(long, value_name = "FILE", requires = "mcap")]
    machine: Option<PathBuf>,
    /// Only channels matching this regular expression (anchored, as LCM's).
    #[arg(long, default_value = ".*")]
    channels: String,
    /// File format of point clouds (x y z, then intensity, label and role when present):
    /// `ply` (ASCII), `ply-binary`, `pcd` (ASCII), `pcd-binary`, `pcd-compressed` (PCL's
    /// `binary_compressed`).
    #[arg(long, value_enum, default_value = "ply")]
    cloud_format: CloudFormat,
    /// File format of the other channels.
    #[arg(long, value_enum, default_value = "csv")]
    format: TableFormat,
    /// Overwrite existing output files.
    #[arg(long)]
    overwrite: bool,
}

/// One value of a flattened message.
#[derive(Debug, Clone)]
pub(crate) enum Cell {
    I(i64),
    F(f64),
    S(String),
    /// A fixed-size array: one CSV column per element (`name_0`, `name_1`, ...).
    Fixed(Vec<f64>),
    /// A variable-length array: one CSV cell with the elements separated by `;`.
    Var(Vec<Cell>),
}

pub(crate) type Row = Vec<(&'static str, Cell)>;

fn s(v: &str) -> Cell {
    Cell::S(v.to_owned())
}

pub(crate) fn fields(data: &[u8]) -> Option<Result<Row, lcm_codec::DecodeError>> {
    let fp = types::fingerprint(data)?;
    let row = if fp == Inclination::FINGERPRINT {
        Inclination::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("seq", Cell::I(m.seq)),
                ("boom_inclination", Cell::F(m.boom_inclination)),
                ("bucket_inclination", Cell::F(m.bucket_inclination)),
                ("chassis_pitch", Cell::F(m.chassis_pitch)),
                ("chassis_roll", Cell::F(m.chassis_roll)),
                ("boom_status", Cell::I(m.boom_status.into())),
                ("bucket_status", Cell::I(m.bucket_status.into())),
                ("chassis_status", Cell::I(m.chassis_status.into())),
            ]
        })
    } else if fp == CollisionStatus::FINGERPRINT {
        CollisionStatus::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("source_utime", Cell::I(m.source_utime)),
                ("seq", Cell::I(m.seq)),
                ("detector", s(&m.detector)),
                ("state", Cell::I(m.state.into())),
                ("clearance", Cell::F(m.clearance)),
                ("threshold", Cell::F(m.threshold)),
                ("warning_distance", Cell::F(m.warning_distance)),
                ("sat_value", Cell::F(m.sat_value)),
                ("closest_bucket", Cell::Fixed(m.closest_bucket.to_vec())),
                ("closest_other", Cell::Fixed(m.closest_other.to_vec())),
                ("frame", s(&m.frame)),
                ("part", s(&m.part)),
                ("tooth_tip", Cell::Fixed(m.tooth_tip.to_vec())),
                ("fault_reason", s(&m.fault_reason)),
                ("processing_us", Cell::I(m.processing_us.into())),
            ]
        })
    } else if fp == TruckPose::FINGERPRINT {
        TruckPose::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("seq", Cell::I(m.seq)),
                ("position", Cell::Fixed(m.position.to_vec())),
                ("orientation", Cell::Fixed(m.orientation.to_vec())),
                ("status", Cell::I(m.status.into())),
                ("frame", Cell::I(m.frame.into())),
            ]
        })
    } else if fp == LhdPose::FINGERPRINT {
        LhdPose::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("seq", Cell::I(m.seq)),
                ("position", Cell::Fixed(m.position.to_vec())),
                ("orientation", Cell::Fixed(m.orientation.to_vec())),
                ("status", Cell::I(m.status.into())),
            ]
        })
    } else if fp == SimTruth::FINGERPRINT {
        SimTruth::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("seq", Cell::I(m.seq)),
                ("scenario", s(&m.scenario)),
                ("boom_angle", Cell::F(m.boom_angle)),
                ("bucket_angle", Cell::F(m.bucket_angle)),
                ("chassis_pitch", Cell::F(m.chassis_pitch)),
                ("chassis_roll", Cell::F(m.chassis_roll)),
                ("lhd_position", Cell::Fixed(m.lhd_position.to_vec())),
                ("lhd_yaw", Cell::F(m.lhd_yaw)),
                ("tooth_tip_base", Cell::Fixed(m.tooth_tip_base.to_vec())),
                ("tooth_tip_world", Cell::Fixed(m.tooth_tip_world.to_vec())),
                (
                    "bucket_orientation",
                    Cell::Fixed(m.bucket_orientation.to_vec()),
                ),
                ("tunnel_distance", Cell::F(m.tunnel_distance)),
                ("truck_distance", Cell::F(m.truck_distance)),
                ("truck_part", s(&m.truck_part)),
            ]
        })
    } else if fp == Heartbeat::FINGERPRINT {
        Heartbeat::decode(data).map(|m| {
            vec![
                ("utime", Cell::I(m.utime)),
                ("seq", Cell::I(m.seq)),
                ("program", s(&m.program)),
                ("pid", Cell::I(m.pid.into())),
                ("state", Cell::I(m.state.into())),
                ("detail", s(&m.detail)),
                ("received", Cell::I(m.received)),
                ("published", Cell::I(m.published)),
                ("dropped", Cell::I(m.dropped)),
                ("rate_hz", Cell::F(m.rate_hz)),
                ("num_counters", Cell::I(m.num_counters.into())),
                (
                    "counter_names",
                    Cell::Var(m.counter_names.iter().map(|n| s(n)).collect()),
                ),
                (
                    "counter_values",
                    Cell::Var(m.counter_values.iter().map(|&v| Cell::I(v)).collect()),
                ),
            ]
        })
    } else {
        return None;
    };
    Some(row)
}

fn csv_quote(v: &str) -> String {
    if v.contains([',', '"', '\n', '\r', ';']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_owned()
    }
}

fn fmt_f(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        // Shortest representation that reads back to the same f64.
        format!("{v:?}")
    }
}

fn cell_csv(c: &Cell) -> String {
    match c {
        Cell::I(v) => v.to_string(),
        Cell::F(v) => fmt_f(*v),
        Cell::S(v) => csv_quote(v),
        Cell::Fixed(v) => v.iter().map(|x| fmt_f(*x)).collect::<Vec<_>>().join(","),
        Cell::Var(v) => csv_quote(
            &v.iter()
                .map(|c| match c {
                    Cell::S(s) => s.clone(),
                    other => cell_csv(other),
                })
                .collect::<Vec<_>>()
                .join(";"),
        ),
    }
}

pub(crate) fn cell_json(c: &Cell) -> serde_json::Value {
    use serde_json::Value;
    match c {
        Cell::I(v) => Value::from(*v),
        // NaN and infinities are not JSON numbers: null.
        Cell::F(v) => Value::from(*v),
        Cell::S(v) => Value::from(v.as_str()),
        Cell::Fixed(v) => Value::Array(v.iter().map(|&x| Value::from(x)).collect()),
        Cell::Var(v) => Value::Array(v.iter().map(cell_json).collect()),
    }
}

fn header(row: &Row) -> String {
    let mut cols = vec!["event_number".to_owned(), "log_timestamp_us".to_owned()];
    for (name, c) in row {
        match c {
            Cell::Fixed(v) => cols.extend((0..v.len()).map(|i| format!("{name}_{i}"))),
            _ => cols.push((*name).to_owned()),
        }
    }
    cols.join(",")
}

/// Per-channel output file (CSV or JSON lines).
struct Table {
    out: BufWriter<File>,
    rows: u64,
}

struct Exporter {
    dir: PathBuf,
    cloud_format: CloudFormat,
    format: TableFormat,
    overwrite: bool,
    tables: BTreeMap<String, Table>,
    clouds: BTreeMap<String, (BufWriter<File>, u64)>,
    undecodable: BTreeMap<String, u64>,
    unknown: BTreeMap<String, u64>,
}

fn create(path: &Path, overwrite: bool) -> Result<BufWriter<File>> {
    let mut oo = std::fs::OpenOptions::new();
    oo.write(true);
    if overwrite {
        oo.create(true).truncate(true);
    } else {
        oo.create_new(true);
    }
    let f = oo.open(path).with_context(|| {
        if path.exists() && !overwrite {
            format!("{} exists (pass --overwrite to replace it)", path.display())
        } else {
            format!("cannot create {}", path.display())
        }
    })?;
    Ok(BufWriter::new(f))
}

/// A channel name made safe as part of a file name.
fn file_stem(channel: &str) -> String {
    channel
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Exporter {
    fn table(&mut self, channel: &str, first: &Row) -> Result<&mut Table> {
        if !self.tables.contains_key(channel) {
            let ext = match self.format {
                TableFormat::Csv => "csv",
                TableFormat::Jsonl => "jsonl",
            };
            let path = self.dir.join(format!("{}.{ext}", file_stem(channel)));
            let mut out = create(&path, self.overwrite)?;
            if self.format == TableFormat::Csv {
                writeln!(out, "{}", header(first))?;
            }
            self.tables
                .insert(channel.to_owned(), Table { out, rows: 0 });
        }
        self.tables.get_mut(channel).context("table just inserted")
    }

    fn row(&mut self, e: &Event, row: Row) -> Result<()> {
        let format = self.format;
        let t = self.table(&e.channel, &row)?;
        match format {
            TableFormat::Csv => {
                let mut cells = vec![e.event_number.to_string(), e.timestamp_us.to_string()];
                cells.extend(row.iter().map(|(_, c)| cell_csv(c)));
                writeln!(t.out, "{}", cells.join(","))?;
            }
            TableFormat::Jsonl => {
                let mut obj = serde_json::Map::new();
                obj.insert("event_number".into(), e.event_number.into());
                obj.insert("log_timestamp_us".into(), e.timestamp_us.into());
                obj.insert("channel".into(), e.channel.as_str().into());
                for (name, c) in &row {
                    obj.insert((*name).to_owned(), cell_json(c));
                }
                writeln!(t.out, "{}", serde_json::Value::Object(obj))?;
            }
        }
        t.rows += 1;
        Ok(())
    }

    fn cloud(&mut self, e: &Event, m: &PointCloud) -> Result<()> {
        let stem = file_stem(&e.channel);
        if !self.clouds.contains_key(&e.channel) {
            let path = self.dir.join(format!("{stem}_clouds.csv"));
            let mut idx = create(&path, self.overwrite)?;
            writeln!(
                idx,
                "file,event_number,log_timestamp_us,utime,seq,frame,num_points"
            )?;
            self.clouds.insert(e.channel.clone(), (idx, 0));
        }
        let (idx, n) = self
            .clouds
            .get_mut(&e.channel)
            .context("cloud index just inserted")?;
        let name = format!("{stem}_{:06}.{}", *n, self.cloud_format.extension());
        let path = self.dir.join(&name);
        let mut out = create(&path, self.overwrite)?;
        cloud_files::write(&mut out, m, self.cloud_format)
            .and_then(|()| out.flush().map_err(Into::into))
            .with_context(|| format!("writing {}", path.display()))?;
        writeln!(
            idx,
            "{name},{},{},{},{},{},{}",
            e.event_number,
            e.timestamp_us,
            m.utime,
            m.seq,
            csv_quote(&m.frame),
            m.num_points
        )?;
        *n += 1;
        Ok(())
    }

    fn event(&mut self, e: &Event) -> Result<()> {
        if types::fingerprint(&e.data) == Some(PointCloud::FINGERPRINT) {
            match PointCloud::decode(&e.data) {
                Ok(m) => return self.cloud(e, &m),
                Err(err) => {
                    tracing::warn!("event {} on {}: {err}", e.event_number, e.channel);
                    *self.undecodable.entry(e.channel.clone()).or_default() += 1;
                    return Ok(());
                }
            }
        }
        match fields(&e.data) {
            Some(Ok(row)) => self.row(e, row),
            Some(Err(err)) => {
                tracing::warn!("event {} on {}: {err}", e.event_number, e.channel);
                *self.undecodable.entry(e.channel.clone()).or_default() += 1;
                Ok(())
            }
            None => {
                // Not one of our types: keep the raw bytes (hex), so nothing is silently lost.
                *self.unknown.entry(e.channel.clone()).or_default() += 1;
                let hex: String = e.data.iter().map(|b| format!("{b:02x}")).collect();
                let row = vec![
                    ("size", Cell::I(e.data.len() as i64)),
                    ("data_hex", Cell::S(hex)),
                ];
                self.row(e, row)
            }
        }
    }
}

pub fn run(a: ExportArgs) -> Result<Exit> {
    let re = regex::Regex::new(&format!("^(?:{})$", a.channels))
        .with_context(|| format!("--channels {:?} is not a regular expression", a.channels))
        .usage()?;
    let Some(out) = a.out.clone() else {
        return mcap(&a, &re);
    };
    let mut log = LogInput::open(&a.log)?;
    lhd_app::output::writable_dir(&out)?;
    let mut ex = Exporter {
        dir: out.clone(),
        cloud_format: a.cloud_format,
        format: a.format,
        overwrite: a.overwrite,
        tables: BTreeMap::new(),
        clouds: BTreeMap::new(),
        undecodable: BTreeMap::new(),
        unknown: BTreeMap::new(),
    };
    while let Some(e) = log.next_event()? {
        if re.is_match(&e.channel) {
            ex.event(&e)?;
        }
    }
    for t in ex.tables.values_mut() {
        t.out.flush()?;
    }
    for (idx, _) in ex.clouds.values_mut() {
        idx.flush()?;
    }
    for (ch, t) in &ex.tables {
        println!("{ch}: {} rows", t.rows);
    }
    for (ch, (_, n)) in &ex.clouds {
        println!("{ch}: {n} clouds");
    }
    for (ch, n) in &ex.unknown {
        println!("{ch}: {n} messages of unknown type exported as hex");
    }
    let bad: u64 = ex.undecodable.values().sum();
    for (ch, n) in &ex.undecodable {
        println!("{ch}: {n} undecodable messages skipped");
    }
    log.finish()?;
    println!("exported to {}", out.display());
    // Messages that could not be exported are a failure of the export (1), not a usage error.
    Ok(Exit::failure_if(bad > 0))
}

/// `--mcap`: the whole log as one MCAP file.
fn mcap(a: &ExportArgs, re: &regex::Regex) -> Result<Exit> {
    let path = a.mcap.as_deref().context("--out or --mcap")?;
    let machine_path = match &a.machine {
        Some(p) => Some(p.clone()),
        None => lhd_app::config::default_path("machine.toml").ok(),
    };
    let scene = match &machine_path {
        Some(p) => {
            let m: lhd_kinematics::MachineConfig = lhd_app::config::load(p, &[])?;
            println!("scene and transforms from {}", p.display());
            Some(crate::mcap_export::Scene::new(&m).with_context(|| format!("{}", p.display()))?)
        }
        None => {
            eprintln!("no machine.toml found: no scene and no transforms (pass --machine FILE)");
            None
        }
    };
    let s = crate::mcap_export::export(&a.log, path, a.overwrite, re, scene.as_ref())?;
    for (topic, n) in &s.topics {
        println!("{topic}: {n} messages");
    }
    for (ch, n) in &s.unknown {
        println!("{ch}: {n} messages of a type not exported");
    }
    if s.no_bucket_pose > 0 {
        println!(
            "{} angle samples without a bucket pose (no kinematic solution)",
            s.no_bucket_pose
        );
    }
    for (ch, n) in &s.undecodable {
        println!("{ch}: {n} undecodable messages skipped");
    }
    println!("exported to {}", path.display());
    Ok(Exit::failure_if(!s.undecodable.is_empty()))
}
