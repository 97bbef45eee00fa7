//! PNG plots with plotters' bitmap backend and a TTF font (ab_glyph, no fontconfig).

use anyhow::{Context, Result, anyhow};
use lhd_detection::State;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;

use crate::config::{Detector, PlotConfig};
use crate::engine::{RunOut, Variant};
use crate::report::Sweep;
use crate::sensitivity::Sensitivity;

/// Registered font family name.
const FAMILY: &str = "lhd-sans";

/// A token proving the font is registered.
#[derive(Debug, Clone, Copy)]
pub struct Font;

/// Reads the TTF and registers it (once per process).
pub fn load_font(path: &Path) -> Result<Font> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let r = DONE.get_or_init(|| {
        let bytes = std::fs::read(path).map_err(|e| {
            format!(
                "cannot read the plot font {} ({e}); install Debian's fonts-dejavu-core or set plots.font",
                path.display()
            )
        })?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font(FAMILY, FontStyle::Normal, bytes)
            .map_err(|_| format!("{} is not a usable TTF font", path.display()))
    });
    r.clone().map(|_| Font).map_err(|e| anyhow!(e))
}

/// Creates the plots' folder and loads the configured font: what every plotting command does
/// first.
pub fn prepare(dir: &Path, cfg: &PlotConfig) -> Result<Font> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    load_font(&cfg.font)
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// The label of the category at `x` on an axis of categories 0, 1, ... (none between them).
fn category(labels: &[String], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
        labels[i as usize].clone()
    } else {
        String::new()
    }
}

fn e<E: std::fmt::Debug>(x: E) -> anyhow::Error {
    anyhow!("plot: {x:?}")
}

/// Clearance over time, detected against true, one panel per detector.
pub fn clearance_over_time(
    path: &Path,
    run: &RunOut,
    variants: &[Variant],
    cfg: &PlotConfig,
    _f: Font,
) -> Result<()> {
    let root = BitMapBackend::new(path, (cfg.width, cfg.height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let dets: Vec<Detector> = [Detector::Tunnel, Detector::Truck]
        .into_iter()
        .filter(|d| run.series.iter().any(|s| s.detector == *d))
        .collect();
    let title = format!("{}: clearance, detected vs true", run.name);
    let root = root.titled(&title, (FAMILY, 26)).map_err(e)?;
    let panels = root.split_evenly((dets.len().max(1), 1));
    for (det, area) in dets.iter().zip(panels.iter()) {
        let series: Vec<_> = run.series.iter().filter(|s| s.detector == *det).collect();
        let Some(first) = series.first() else {
            continue;
        };
        let thr = first.thresholds.collision;
        // The y range: everything drawn, capped at 3 m (far values carry no information here).
        let top = series
            .iter()
            .flat_map(|s| s.recs.iter().flat_map(|r| [r.truth, r.clearance]))
            .filter(|v| v.is_finite())
            .fold(0.0_f64, f64::max);
        let cap = (top * 1.1).clamp(0.5, 3.0);
        let clamp = |v: f64| v.clamp(-0.3, cap);
        let ymin = series
            .iter()
            .flat_map(|s| {
                s.recs.iter().map(|r| {
                    r.truth.min(if r.clearance.is_finite() {
                        r.clearance
                    } else {
                        cap
                    })
                })
            })
            .fold(0.0_f64, f64::min)
            .max(-0.3)
            - 0.05;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{} detector (dots: COLLISION, crosses: FAULT; values above {cap:.1} m drawn at {cap:.1} m)",
                    det.name()
                ),
                (FAMILY, 20),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..run.duration, ymin..cap + 0.05)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("scenario time (s)")
            .y_desc("clearance (m)")
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                first.recs.iter().map(|r| (r.t, clamp(r.truth))),
                BLACK.stroke_width(3),
            ))
            .map_err(e)?
            .label("true (meshes)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        chart
            .draw_series(LineSeries::new(
                [(0.0, thr), (run.duration, thr)],
                RED.stroke_width(1),
            ))
            .map_err(e)?
            .label(format!("collision threshold {thr} m"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED));
        for (i, s) in series.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            let v = &variants[s.variant];
            // Break the line at FAULT frames.
            let mut seg: Vec<(f64, f64)> = Vec::new();
            let mut segs = Vec::new();
            for r in &s.recs {
                if r.clearance.is_finite() {
                    seg.push((r.t, clamp(r.clearance)));
                } else if !seg.is_empty() {
                    segs.push(std::mem::take(&mut seg));
                }
            }
            segs.push(seg);
            let label = format!("{} ({})", v.name, v.label);
            for (k, sg) in segs.into_iter().enumerate() {
                let a = chart
                    .draw_series(LineSeries::new(sg, c.stroke_width(2)))
                    .map_err(e)?;
                if k == 0 {
                    a.label(label.clone()).legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
            }
            // COLLISION verdicts as dots, FAULT as crosses at the bottom.
            chart
                .draw_series(
                    s.recs
                        .iter()
                        .filter(|r| r.state == State::Collision && r.clearance.is_finite())
                        .map(|r| Circle::new((r.t, clamp(r.clearance)), 3, c.filled())),
                )
                .map_err(e)?;
            chart
                .draw_series(
                    s.recs
                        .iter()
                        .filter(|r| r.state == State::Fault)
                        .map(|r| Cross::new((r.t, ymin + 0.02), 4, c.stroke_width(2))),
                )
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
    }
    root.present()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Misses and false-alarm rate against the swept values.
pub fn sweep(path: &Path, s: &Sweep, cfg: &PlotConfig, _f: Font) -> Result<()> {
    let root = BitMapBackend::new(path, (cfg.width, cfg.height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(
            &format!("sweep of {} over {} runs", s.param, s.runs),
            (FAMILY, 26),
        )
        .map_err(e)?;
    let panels = root.split_evenly((1, 2));
    let n = s.points.len();
    let labels: Vec<String> = s.points.iter().map(|p| p.value.clone()).collect();
    let dets: Vec<Detector> = [Detector::Tunnel, Detector::Truck]
        .into_iter()
        .filter(|d| {
            s.points
                .iter()
                .any(|p| p.detectors.iter().any(|r| r.detector == *d))
        })
        .collect();
    type Getter = fn(&crate::report::DetRow) -> f64;
    let metrics: [(&str, &str, Getter); 2] = [
        ("missed frames", "missed truth-alarm frames", |r| {
            r.stats.missed as f64
        }),
        (
            "false alarms per frame",
            "false-alarm rate (per frame)",
            |r| r.stats.false_alarm_rate,
        ),
    ];
    for ((caption, ydesc, get), area) in metrics.iter().zip(panels.iter()) {
        let ymax = s
            .points
            .iter()
            .flat_map(|p| p.detectors.iter().map(get))
            .fold(0.0_f64, f64::max);
        let ymax = if ymax <= 0.0 { 1.0 } else { ymax * 1.15 };
        let lbl = labels.clone();
        let mut chart = ChartBuilder::on(area)
            .caption(*caption, (FAMILY, 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..ymax)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&move |x: &f64| category(&lbl, *x))
            .x_desc(s.param.as_str())
            .y_desc(*ydesc)
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(e)?;
        for (k, d) in dets.iter().enumerate() {
            let c = COLOURS[k % COLOURS.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    p.detectors
                        .iter()
                        .find(|r| r.detector == *d)
                        .map(|r| (i as f64, get(r)))
                })
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(e)?
                .label(format!("{} detector", d.name()))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 5, c.filled())))
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    root.present()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// The sensitivity report: one panel per factor, each level's missed fraction of the
/// truth-alarm frames, false alarms per clear frame and FAULT per frame, per detector that had
/// anything to say in the factor.
pub fn sensitivity(path: &Path, s: &Sensitivity, cfg: &PlotConfig, _f: Font) -> Result<()> {
    const COLS: usize = 4;
    let rows = s.factors.len().div_ceil(COLS).max(1);
    let height = (cfg.height / 2).max(300) * rows as u32 + 60;
    let root = BitMapBackend::new(path, (cfg.width.max(1600), height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let title = format!(
        "sensitivity of the {} configuration, each factor alone",
        s.variant
    );
    let root = root.titled(&title, (FAMILY, 26)).map_err(e)?;
    let panels = root.split_evenly((rows, COLS));
    type Getter = fn(&crate::report::DetRow) -> Option<f64>;
    // Colours: tunnel detector (missed, FA, FAULT), then truck detector.
    let colours = [
        [
            RGBColor(214, 39, 40),
            RGBColor(31, 119, 180),
            RGBColor(127, 127, 127),
        ],
        [
            RGBColor(255, 127, 14),
            RGBColor(44, 160, 44),
            RGBColor(148, 103, 189),
        ],
    ];
    let metrics: [(&str, Getter); 3] = [
        ("missed", |r| {
            (r.stats.truth_alarm_frames > 0)
                .then(|| r.stats.missed as f64 / r.stats.truth_alarm_frames as f64)
        }),
        ("FA/clear", |r| Some(r.stats.false_alarm_rate)),
        ("FAULT/frame", |r| {
            Some(r.stats.faults as f64 / r.stats.frames.max(1) as f64)
        }),
    ];
    for (f, area) in s.factors.iter().zip(panels.iter()) {
        let n = f.levels.len();
        let labels: Vec<String> = f.levels.iter().map(|l| l.value.clone()).collect();
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{} ({} runs)", f.factor, f.runs), (FAMILY, 17))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..1.05)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&move |x: &f64| category(&labels, *x))
            .label_style((FAMILY, 12))
            .draw()
            .map_err(e)?;
        let mut drawn = false;
        for (k, det) in [Detector::Tunnel, Detector::Truck].into_iter().enumerate() {
            let Some(rows) = f.rows_of(det) else { continue };
            for ((name, get), colour) in metrics.iter().zip(&colours[k]) {
                let pts: Vec<(f64, f64)> = rows
                    .iter()
                    .enumerate()
                    .filter_map(|(i, (_, r))| get(r).map(|v| (i as f64, v)))
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                drawn = true;
                let c = *colour;
                let width = 2;
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(width)))
                    .map_err(e)?
                    .label(format!("{} {name}", det.name()))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 16, y)], c.stroke_width(width))
                    });
                chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                    .map_err(e)?;
            }
        }
        if !drawn {
            chart
                .draw_series(std::iter::once(Text::new(
                    "no alarm, false alarm or FAULT at any level",
                    (-0.4, 0.55),
                    (FAMILY, 13),
                )))
                .map_err(e)?;
            continue;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FAMILY, 11))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    root.present()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
