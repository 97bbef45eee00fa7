//! The whole detector (range filter, voxel grid, DBSCAN, segmentation, distance, refinement) on
//! simulated frames, in both segmentation modes.
//!
//! # The frames
//!
//! - The reference frame (the one `BENCHMARKS.md` quotes): `config/sim.toml`, scenario
//!   `wall_left` at t = 0, sensor seed 7 (480 x 240 rays, 115,200 rays cast). An easy frame: the
//!   bucket is near the wall, so the closest-pair search ends at once.
//! - The frame set (what the running system judges): the default scenario of `config/sim.toml`
//!   (`publishers.scenario`, read from the file, not hard-coded), sensor seed `publishers.seed`,
//!   sampled at [`SET_FRAMES`] evenly spaced instants `t_k = k * duration / SET_FRAMES` over the
//!   scenario's whole duration (the publishers loop over `[0, duration)`). Each frame with the
//!   machine predicted from the simulated inclinations at its time (`config/machine.toml`).
//!
//! With `DETECTOR_FRAME_CACHE=FILE` the reference frame and the set (points, inclinations, time,
//! scenario name and seed of every frame) are read from `FILE`, else simulated (a while: progress
//! on stderr) and written there. The file is self-describing (magic `LHDFRSET`, a version, a hash
//! of the simulator's configuration and scenario files, the frame count, per frame its
//! description and point count); a file that does not parse exactly, or describes other frames,
//! is ignored and rewritten.
//!
//! # Criterion groups
//!
//! - `detector_default_sim_frame/{paper,kinematic}/{wall,cpu}`: the reference frame over and over
//!   with `TunnelConfig::default()`. `wall` is criterion's usual wall-clock time, `cpu` this
//!   thread's CPU time from `CLOCK_THREAD_CPUTIME_ID` (on a shared 2-core machine the wall time
//!   includes waiting for the CPU; `getrusage`, used before, scaled coarse ticks and read more
//!   than the wall time). Stage times (µs) of one run are printed to stderr.
//! - `stages_default_sim_frame/*`: each stage alone on the reference frame, including the exact
//!   refinement `lhd_pointcloud::refine::closest_original_pair`.
//! - `judge_frames/{paper,kinematic}`: the frame set judged in turn (each iteration the next frame,
//!   cycling), so no branch predictor or cache trains on one input; wall time per judge, i.e. the
//!   mean over the set. Before each judge (untimed) the frame is copied into a fresh vector, as
//!   the program's message decoder does: the points are in the cache as in the running system
//!   (without the copy the range filter reads a frame last touched 30 frames ago: ~0.5 ms instead
//!   of ~0.25 ms on this machine). The detector's configuration is the `[tunnel]` section of
//!   `config/tunnel-detector.toml` (the running system's), with the mode set per group.
//!   `judge_frames/{paper,kinematic}/cpu`: the same in this thread's CPU time.
//!
//! - `driver_stream/{paper,kinematic}`: the program's own path on a stream: the messages the
//!   simulated publishers send over [`STREAM_SECONDS`] of the default scenario (scans and
//!   inclinometer samples, encoded, stamped and delayed as `config/eval.toml [transport]` says,
//!   prepared untimed) fed in order to a `TunnelDriver` built from `config/tunnel-detector.toml`:
//!   each iteration the next scan with the samples before it, decoded, admitted, waited for its
//!   sample, judged, its status built. Time per scan; the frames follow each other as in the
//!   program (each new data, the previous one's memory reused). The mean of `times_us.total`
//!   over the stream (the judge alone, as `tunnel-detector --json` reports it) is printed beside.
//!
//! `cargo bench -p tunnel-detector --bench detector` (e.g. `-- judge_frames` for the set only).
//!
//! # Without criterion
//!
//! `DETECTOR_REPEAT=N` skips criterion and runs `N` times whatever `DETECTOR_ONLY` names (default
//! all): `stages`, `paper`, `kinematic` (the reference frame), `frames` (the set in both modes),
//! `frames_paper`, `frames_kinematic`. Over the set, every frame is judged `N` times in turn
//! (frame 0, 1, ..., last, then again); printed: one line per frame (its state, the median of its
//! wall time and of each stage time, its counts), then over the frames min / median / p90 / max of
//! those per-frame medians (and which frame is the slowest), the counts (min / median / max) and
//! the states. For instruction counts (repeatable on a loaded machine), e.g.
//! `DETECTOR_REPEAT=5 DETECTOR_ONLY=kinematic valgrind --tool=callgrind --trace-children=yes target/release/deps/detector-*`,
//! then `callgrind_annotate --inclusive=yes` and divide by `N` (by `N x frames` for the set).
//! (`--trace-children=yes` because the bench, like the program, first executes itself again with
//! glibc's tunables set, `lhd_app::memory::retain_heap`; without it valgrind records nothing.)
//! `DETECTOR_CHECK=K` compares the stages with the brute-force references on K frames (see
//! [`check`]).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use lhd_detection::tunnel::{
    BucketPose, FaultReason, MachineModel, Mode, Prediction, StageTimes, TunnelConfig,
    TunnelDetector,
};
use lhd_kinematics::{Inclinations, MachineConfig};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

/// Frames of the default scenario in the set.
const SET_FRAMES: usize = 30;
/// Seconds of the default scenario in the driver's stream (10 Hz scans).
const STREAM_SECONDS: f64 = 6.0;
/// The reference frame: scenario, time, sensor seed.
const REFERENCE: (&str, f64, u64) = ("scenarios/wall_left.toml", 0.0, 7);
/// The frame cache's first bytes and format version.
const CACHE_MAGIC: &[u8; 8] = b"LHDFRSET";
const CACHE_VERSION: u32 = 1;

fn config_path(name: &str) -> std::path::PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config")).join(name)
}

fn read_text(name: &str) -> String {
    let p = config_path(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn read<T: serde::de::DeserializeOwned>(name: &str) -> T {
    toml::from_str(&read_text(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn thread_cpu() -> Duration {
    use nix::time::{ClockId, clock_gettime};
    let t = clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).expect("thread CPU clock");
    Duration::new(t.tv_sec() as u64, t.tv_nsec() as u32)
}

/// Which frame: scenario name, sensor seed, scenario time (s).
#[derive(Debug, Clone, PartialEq)]
struct FrameId {
    scenario: String,
    seed: u64,
    t: f64,
}

/// A simulated frame as cached: its points and the inclinations at its time.
struct RawFrame {
    id: FrameId,
    incl: Inclinations,
    points: Vec<[f32; 3]>,
}

/// A frame ready to judge: its points and the machine predicted at its time (or why not).
struct Frame {
    id: FrameId,
    points: Vec<[f32; 3]>,
    prediction: Result<Prediction, FaultReason>,
}

impl Frame {
    fn pose(&self, mode: Mode) -> BucketPose<'_> {
        match (mode, &self.prediction) {
            (Mode::Paper, _) => BucketPose::NotUsed,
            (Mode::Kinematic, Ok(p)) => BucketPose::Predicted(p),
            (Mode::Kinematic, Err(e)) => BucketPose::Unavailable(e),
        }
    }
}

/// The reference frame and the frame set.
struct FrameSet {
    reference: Frame,
    frames: Vec<Frame>,
}

/// FNV-1a over the texts the frames are simulated from (a changed file invalidates the cache).
fn fnv1a(texts: &[&str]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for t in texts {
        for b in t.bytes().chain([0xff]) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

fn encode_cache(source: u64, frames: &[RawFrame]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(CACHE_MAGIC);
    b.extend_from_slice(&CACHE_VERSION.to_le_bytes());
    b.extend_from_slice(&source.to_le_bytes());
    b.extend_from_slice(&(frames.len() as u32).to_le_bytes());
    for f in frames {
        b.extend_from_slice(&(f.id.scenario.len() as u32).to_le_bytes());
        b.extend_from_slice(f.id.scenario.as_bytes());
        b.extend_from_slice(&f.id.seed.to_le_bytes());
        for x in [
            f.id.t,
            f.incl.boom,
            f.incl.bucket,
            f.incl.chassis_pitch,
            f.incl.chassis_roll,
        ] {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.extend_from_slice(&(f.points.len() as u64).to_le_bytes());
        for q in &f.points {
            for x in q {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    b
}

/// Reads a cache written by [`encode_cache`]: `None` unless the whole file parses exactly.
fn decode_cache(b: &[u8]) -> Option<(u64, Vec<RawFrame>)> {
    struct Reader<'a>(&'a [u8]);
    impl<'a> Reader<'a> {
        fn take(&mut self, n: usize) -> Option<&'a [u8]> {
            if self.0.len() < n {
                return None;
            }
            let (h, t) = self.0.split_at(n);
            self.0 = t;
            Some(h)
        }
        fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
            self.take(N)?.try_into().ok()
        }
        fn u32(&mut self) -> Option<u32> {
            Some(u32::from_le_bytes(self.array()?))
        }
        fn u64(&mut self) -> Option<u64> {
            Some(u64::from_le_bytes(self.array()?))
        }
        fn f64(&mut self) -> Option<f64> {
            Some(f64::from_le_bytes(self.array()?))
        }
    }
    let mut r = Reader(b);
    if r.take(CACHE_MAGIC.len())? != CACHE_MAGIC || r.u32()? != CACHE_VERSION {
        return None;
    }
    let source = r.u64()?;
    let count = r.u32()? as usize;
    let mut frames = Vec::new();
    for _ in 0..count {
        let len = r.u32()? as usize;
        let scenario = String::from_utf8(r.take(len)?.to_vec()).ok()?;
        let seed = r.u64()?;
        let [t, boom, bucket, chassis_pitch, chassis_roll] = [(); 5].map(|()| r.f64());
        let id = FrameId {
            scenario,
            seed,
            t: t?,
        };
        let incl = Inclinations {
            boom: boom?,
            bucket: bucket?,
            chassis_pitch: chassis_pitch?,
            chassis_roll: chassis_roll?,
        };
        let n = usize::try_from(r.u64()?).ok()?;
        let bytes = r.take(n.checked_mul(12)?)?;
        let points = bytes
            .chunks_exact(12)
            .map(|c| {
                [0, 1, 2].map(|k| {
                    f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                })
            })
            .collect();
        frames.push(RawFrame { id, incl, points });
    }
    r.0.is_empty().then_some((source, frames))
}

/// Simulates the frame `id` of `sim`.
fn simulate(sim: &Simulation, id: &FrameId) -> RawFrame {
    let frame = sim.lidar_frame(id.t);
    let s = sim.inclinations(id.t);
    RawFrame {
        id: id.clone(),
        incl: Inclinations {
            boom: s.boom,
            bucket: s.bucket,
            chassis_pitch: s.pitch,
            chassis_roll: s.roll,
        },
        points: frame.points,
    }
}

/// The reference frame and the frame set (see the module documentation), from
/// `DETECTOR_FRAME_CACHE` when it holds exactly these frames, else simulated (and cached).
fn load_frames() -> FrameSet {
    let sim_text = read_text("sim.toml");
    let cfg: SimConfig = read("sim.toml");
    let publishers = cfg
        .publishers
        .clone()
        .expect("config/sim.toml has no [publishers] section");
    let (ref_path, ref_t, ref_seed) = REFERENCE;
    let ref_text = read_text(ref_path);
    let set_text = read_text(&publishers.scenario);
    let scenario = |text: &str, path: &str| {
        let file: ScenarioFile = toml::from_str(text).unwrap_or_else(|e| panic!("{path}: {e}"));
        Scenario::new(file, cfg.scene.truck_pose).unwrap_or_else(|e| panic!("{path}: {e}"))
    };
    let ref_sc = scenario(&ref_text, ref_path);
    let set_sc = scenario(&set_text, &publishers.scenario);
    let duration = set_sc.duration();
    let mut wanted = vec![FrameId {
        scenario: ref_sc.name().to_string(),
        seed: ref_seed,
        t: ref_t,
    }];
    wanted.extend((0..SET_FRAMES).map(|k| FrameId {
        scenario: set_sc.name().to_string(),
        seed: publishers.seed,
        t: duration * k as f64 / SET_FRAMES as f64,
    }));
    let source = fnv1a(&[&sim_text, &ref_text, &set_text]);

    let cache = std::env::var("DETECTOR_FRAME_CACHE").ok();
    let cached = cache.as_ref().and_then(|p| match std::fs::read(p) {
        Err(e) => {
            eprintln!("frame cache {p}: {e}; simulating the frames");
            None
        }
        Ok(b) => match decode_cache(&b) {
            None => {
                eprintln!("frame cache {p}: not a frame set of this version; simulating the frames");
                None
            }
            Some((s, frames)) => {
                let ids: Vec<&FrameId> = frames.iter().map(|f| &f.id).collect();
                if s == source && ids == wanted.iter().collect::<Vec<_>>() {
                    eprintln!("frame cache {p}: {} frames", frames.len());
                    Some(frames)
                } else {
                    eprintln!(
                        "frame cache {p}: other frames or other configuration; simulating the frames"
                    );
                    None
                }
            }
        },
    });
    let raw = match cached {
        Some(frames) => frames,
        None => {
            let t0 = Instant::now();
            let ref_sim = Simulation::new(cfg.clone(), ref_sc, ref_seed).unwrap();
            let mut frames = vec![simulate(&ref_sim, &wanted[0])];
            drop(ref_sim);
            let set_sim = Simulation::new(cfg, set_sc, publishers.seed).unwrap();
            for (k, id) in wanted[1..].iter().enumerate() {
                let f = simulate(&set_sim, id);
                eprintln!(
                    "simulated frame {}/{SET_FRAMES}: {} t {:.2} s, {} returns ({:.1} s so far)",
                    k + 1,
                    id.scenario,
                    id.t,
                    f.points.len(),
                    t0.elapsed().as_secs_f64()
                );
                frames.push(f);
            }
            if let Some(p) = &cache {
                match std::fs::write(p, encode_cache(source, &frames)) {
                    Ok(()) => eprintln!("frame cache {p}: wrote {} frames", frames.len()),
                    Err(e) => eprintln!("frame cache {p}: cannot write: {e}"),
                }
            }
            frames
        }
    };
    let model = MachineModel::from_config(&read::<MachineConfig>("machine.toml")).unwrap();
    let mut frames: Vec<Frame> = raw
        .into_iter()
        .map(|f| Frame {
            prediction: model
                .predict(&f.incl, &model.lidars[0].t_bl)
                .map_err(FaultReason::Kinematics),
            id: f.id,
            points: f.points,
        })
        .collect();
    let reference = frames.remove(0);
    eprintln!(
        "reference frame: {} t {} s seed {}, {} returns; frame set: {} frames of {} ({:.1} s, every {:.3} s) seed {}",
        reference.id.scenario,
        reference.id.t,
        reference.id.seed,
        reference.points.len(),
        frames.len(),
        frames[0].id.scenario,
        duration,
        duration / SET_FRAMES as f64,
        frames[0].id.seed
    );
    FrameSet { reference, frames }
}

/// The running system's detector configuration: `[tunnel]` of `config/tunnel-detector.toml`.
fn running_config() -> TunnelConfig {
    #[derive(serde::Deserialize)]
    struct File {
        tunnel: TunnelConfig,
    }
    let c = read::<File>("tunnel-detector.toml").tunnel;
    eprintln!(
        "frame set judged with [tunnel] of config/tunnel-detector.toml ({} TunnelConfig::default())",
        if c == TunnelConfig::default() {
            "equal to"
        } else {
            "differs from"
        }
    );
    c
}

/// The frame as the program holds it when it judges: a vector just written by the message
/// decoder (`output::points_of`), so in the cache, not 30 frames (40 MB) ago. Not timed.
fn decoded(points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    std::hint::black_box(points.to_vec())
}

fn mode_name(mode: Mode) -> String {
    format!("{mode:?}").to_lowercase()
}

fn bench(c: &mut Criterion) {
    let set = load_frames();
    let reference = &set.reference;
    let points = &reference.points;
    stages(c, points);

    let mut grp = c.benchmark_group("detector_default_sim_frame");
    for mode in [Mode::Paper, Mode::Kinematic] {
        let det = TunnelDetector::new(TunnelConfig {
            mode,
            ..TunnelConfig::default()
        })
        .unwrap();
        let pose = reference.pose(mode);
        let r = det.judge(points, pose);
        eprintln!(
            "{mode:?}: {} clearance {:.3}; counts {:?}; stage times {:?}",
            r.state, r.clearance, r.counts, r.times
        );
        let name = mode_name(mode);
        grp.bench_function(format!("{name}/wall"), |b| {
            b.iter(|| det.judge(points, pose))
        });
        grp.bench_function(format!("{name}/cpu"), |b| {
            b.iter_custom(|iters| {
                let t0 = thread_cpu();
                let w0 = Instant::now();
                for _ in 0..iters {
                    std::hint::black_box(det.judge(points, pose));
                }
                let cpu = thread_cpu() - t0;
                // A clock that did not advance (none seen here): never report less than nothing.
                if cpu.is_zero() { w0.elapsed() } else { cpu }
            })
        });
    }
    grp.finish();

    let config = running_config();
    let mut grp = c.benchmark_group("judge_frames");
    for mode in [Mode::Paper, Mode::Kinematic] {
        let det = TunnelDetector::new(TunnelConfig { mode, ..config }).unwrap();
        let work: Vec<(&[[f32; 3]], BucketPose<'_>)> = set
            .frames
            .iter()
            .map(|f| (f.points.as_slice(), f.pose(mode)))
            .collect();
        // Wall time, and this thread's CPU time (without the time the host or the other process
        // kept the CPU).
        let base = Instant::now();
        let clocks: [(String, &dyn Fn() -> Duration); 2] = [
            (mode_name(mode), &|| base.elapsed()),
            (format!("{}/cpu", mode_name(mode)), &thread_cpu),
        ];
        for (name, now) in clocks {
            let mut next = 0;
            grp.bench_function(name, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let (points, pose) = work[next];
                        next = (next + 1) % work.len();
                        let decoded = decoded(points);
                        let t0 = now();
                        std::hint::black_box(det.judge(&decoded, pose));
                        total += now() - t0;
                    }
                    total
                })
            });
        }
    }
    grp.finish();
    driver_stream(c);
}

/// One message as a detector receives it: (channel, bytes, arrival).
type Arrival = (String, Vec<u8>, i64);

/// The messages of the first [`STREAM_SECONDS`] of the default scenario as a detector receives
/// them, and the scans' indices in it.
fn stream() -> (Vec<Arrival>, Vec<usize>) {
    let cfg: SimConfig = read("sim.toml");
    let publishers = cfg.publishers.clone().expect("[publishers] in sim.toml");
    let file: ScenarioFile = read(&publishers.scenario);
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, publishers.seed).unwrap();
    #[derive(serde::Deserialize)]
    struct Eval {
        transport: lhd_sim_wire::Transport,
    }
    let transport = read::<Eval>("eval.toml").transport;
    let start = 1_700_000_000_000_000;
    let tl = lhd_sim::Timeline::new(start, STREAM_SECONDS, false);
    let streams = lhd_sim_wire::Streams {
        clouds: true,
        cloud_window: None,
        angles: true,
        poses: false,
        truth: false,
    };
    eprintln!("driver stream: simulating {STREAM_SECONDS} s of the default scenario");
    let feed = lhd_sim_wire::Feed::new(&sim, tl, streams, transport, 100_000).unwrap();
    let mut msgs = Vec::new();
    let mut scans = Vec::new();
    for ev in feed {
        if ev.channel == "LIDAR_POINTS" {
            scans.push(msgs.len());
        }
        msgs.push((ev.channel.to_string(), ev.data, ev.arrival));
    }
    (msgs, scans)
}

fn driver_stream(c: &mut Criterion) {
    use lhd_app::detectors::{DetectorConfig, TunnelDriver, TunnelFile, load_detector};
    let (msgs, scans) = stream();
    let mut grp = c.benchmark_group("driver_stream");
    for mode in ["paper", "kinematic"] {
        let cfg: DetectorConfig<TunnelFile> = load_detector(
            &config_path("tunnel-detector.toml"),
            &[format!("tunnel.mode={mode}")],
            None,
        )
        .unwrap();
        let fresh = || TunnelDriver::new(&cfg.file, &cfg.machine).unwrap();
        // One pass untimed: the judge's own times, as --json reports them.
        let mut d = fresh();
        let mut totals = Vec::new();
        for (ch, data, at) in &msgs {
            for j in d.message(ch, data, *at) {
                if j.verdict.source_utime != 0 {
                    totals.push(j.verdict.result.times.total_us);
                }
            }
        }
        totals.sort_unstable();
        eprintln!(
            "driver_stream/{mode}: {} scans; the judge's times_us.total median {} us, mean {:.0} us",
            totals.len(),
            totals.get(totals.len() / 2).copied().unwrap_or(0),
            totals.iter().sum::<u64>() as f64 / totals.len().max(1) as f64
        );
        grp.bench_function(mode, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut driver = fresh();
                let mut scan = 0usize;
                let mut at = 0usize;
                for _ in 0..iters {
                    if scan == scans.len() {
                        // A new driver for the next pass: the stamps start again.
                        driver = fresh();
                        scan = 0;
                        at = 0;
                    }
                    let upto = scans[scan];
                    let t0 = Instant::now();
                    while at <= upto {
                        let (ch, data, arr) = &msgs[at];
                        std::hint::black_box(driver.message(ch, data, *arr));
                        at += 1;
                    }
                    total += t0.elapsed();
                    scan += 1;
                }
                total
            })
        });
    }
    grp.finish();
}

/// Each stage of the paper mode alone on the same frame, with the detector's default parameters
/// (`TunnelConfig::default()`: range 8.5 m, leaf 0.1 m, eps 0.11 m, min_pts 4), and the exact
/// refinement on original points
/// by `lhd_pointcloud::refine::closest_original_pair` (largest cluster = tunnel, second = bucket).
fn stages(c: &mut Criterion, raw: &[[f32; 3]]) {
    use lhd_pointcloud::nearest::closest_pair_indexed;
    use lhd_pointcloud::refine::closest_original_pair;
    use lhd_pointcloud::{DbscanParams, NearestIndex, dbscan, range_filter, voxel_grid};
    let d = TunnelConfig::default();
    let params: DbscanParams = d.dbscan;
    let f = range_filter(raw, d.max_range).unwrap();
    let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
    let members = g.members();
    let cl = dbscan(&g.centroids, &params).unwrap();
    let ids = |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| cl.labels()[v] == k).collect() };
    let (tunnel, bucket) = (ids(0), ids(1));
    let tc: Vec<[f32; 3]> = tunnel.iter().map(|&v| g.centroids[v]).collect();
    let bc: Vec<[f32; 3]> = bucket.iter().map(|&v| g.centroids[v]).collect();
    let index = NearestIndex::new(&tc);
    let pair = closest_pair_indexed(&bc, &index).unwrap();
    let seed = Some((pair.query_index, pair.target_index));
    let refined =
        closest_original_pair(&g, members, &f.points, &bucket, &tunnel, &index, seed).unwrap();
    eprintln!(
        "stages: {} in range, {} voxels, clusters {:?}, voxel-level clearance {:.4} m, on original points {:.4} m ({} voxel pairs, {} point pairs)",
        f.points.len(),
        g.len(),
        &cl.sizes()[..cl.num_clusters().min(3)],
        pair.distance,
        refined.distance,
        refined.voxel_pairs,
        refined.point_pairs
    );
    let mut grp = c.benchmark_group("stages_default_sim_frame");
    grp.bench_function("range_filter", |b| {
        b.iter(|| range_filter(raw, d.max_range))
    });
    grp.bench_function("voxel_grid", |b| {
        b.iter(|| voxel_grid(&f.points, d.voxel_leaf))
    });
    grp.bench_function("voxel_members", |b| b.iter(|| g.members()));
    grp.bench_function("dbscan", |b| b.iter(|| dbscan(&g.centroids, &params)));
    grp.bench_function("voxel_closest_pair", |b| {
        b.iter(|| closest_pair_indexed(&bc, &NearestIndex::new(&tc)))
    });
    grp.bench_function("closest_original_pair", |b| {
        b.iter(|| closest_original_pair(&g, members, &f.points, &bucket, &tunnel, &index, seed))
    });
    grp.finish();
}

/// `DETECTOR_REPEAT=N`: every stage and the whole detector `N` times on the reference frame,
/// and the whole detector `N` times on every frame of the set ([`repeat_frames`]); no criterion.
fn repeat(n: usize) {
    let only = std::env::var("DETECTOR_ONLY").unwrap_or_default();
    let known = [
        "",
        "stages",
        "paper",
        "kinematic",
        "frames",
        "frames_paper",
        "frames_kinematic",
    ];
    if n == 0 {
        eprintln!("DETECTOR_REPEAT=0: nothing to run");
        return;
    }
    if !known.contains(&only.as_str()) {
        eprintln!(
            "DETECTOR_ONLY={only}: unknown, expected one of {:?}",
            &known[1..]
        );
        return;
    }
    let set = load_frames();
    let pts = &set.reference.points;
    if only.is_empty() || only == "stages" {
        use lhd_pointcloud::nearest::closest_pair_indexed;
        use lhd_pointcloud::refine::closest_original_pair;
        use lhd_pointcloud::{NearestIndex, dbscan, range_filter, voxel_grid};
        let d = TunnelConfig::default();
        let names = [
            "range_filter",
            "voxel_grid",
            "voxel_members",
            "dbscan",
            "voxel_closest_pair",
            "closest_original_pair",
        ];
        let mut times: Vec<Vec<Duration>> = vec![Vec::new(); names.len()];
        for _ in 0..n {
            let mut lap = {
                let mut t = Instant::now();
                let times = &mut times;
                move |k: usize| {
                    times[k].push(t.elapsed());
                    t = Instant::now();
                }
            };
            let f = range_filter(pts, d.max_range).unwrap();
            lap(0);
            let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
            lap(1);
            let members = g.members();
            lap(2);
            let cl = dbscan(&g.centroids, &d.dbscan).unwrap();
            lap(3);
            let ids =
                |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| cl.labels()[v] == k).collect() };
            let (tunnel, bucket) = (ids(0), ids(1));
            let tc: Vec<[f32; 3]> = tunnel.iter().map(|&v| g.centroids[v]).collect();
            let bc: Vec<[f32; 3]> = bucket.iter().map(|&v| g.centroids[v]).collect();
            lap(4);
            let index = NearestIndex::new(&tc);
            let pair = closest_pair_indexed(&bc, &index).unwrap();
            lap(4);
            let seed = Some((pair.query_index, pair.target_index));
            std::hint::black_box(closest_original_pair(
                &g, members, &f.points, &bucket, &tunnel, &index, seed,
            ));
            lap(5);
        }
        for (name, t) in names.iter().zip(&mut times) {
            if name == &"voxel_closest_pair" {
                // Two laps per run: the cluster gathering (not a stage), then the pair.
                *t = t.iter().skip(1).step_by(2).copied().collect();
            }
            t.sort();
            eprintln!(
                "{name}: min {:.1} us, median {:.1} us",
                t[0].as_secs_f64() * 1e6,
                t[t.len() / 2].as_secs_f64() * 1e6
            );
        }
    }
    for mode in [Mode::Paper, Mode::Kinematic] {
        let name = mode_name(mode);
        if !(only.is_empty() || only == name) {
            continue;
        }
        let det = TunnelDetector::new(TunnelConfig {
            mode,
            ..TunnelConfig::default()
        })
        .unwrap();
        let pose = set.reference.pose(mode);
        let mut t = Vec::new();
        for _ in 0..n {
            let t0 = Instant::now();
            let r = std::hint::black_box(det.judge(pts, pose));
            t.push(t0.elapsed());
            if t.len() == 1 {
                eprintln!(
                    "{name}: {} {:.9} closest {:?} counts {:?}",
                    r.state, r.clearance, r.closest, r.counts
                );
                eprintln!("{name}: {:?}", r.times);
            }
        }
        t.sort();
        eprintln!(
            "{name} judge: min {:.1} us, median {:.1} us",
            t[0].as_secs_f64() * 1e6,
            t[t.len() / 2].as_secs_f64() * 1e6
        );
    }
    if only.is_empty() || only.starts_with("frames") {
        let config = running_config();
        for mode in [Mode::Paper, Mode::Kinematic] {
            let name = mode_name(mode);
            if only.is_empty() || only == "frames" || only == format!("frames_{name}") {
                repeat_frames(n, &set.frames, TunnelConfig { mode, ..config });
            }
        }
    }
}

/// Names of the stage times of [`StageTimes`], in the order of [`stage_us`].
const STAGE_NAMES: [&str; 9] = [
    "filter", "voxel", "dbscan", "segment", "distance", "refine", "model", "hidden", "total",
];

fn stage_us(t: &StageTimes) -> [u64; 9] {
    [
        t.filter_us,
        t.voxel_us,
        t.dbscan_us,
        t.segment_us,
        t.distance_us,
        t.refine_us,
        t.model_us,
        t.hidden_us,
        t.total_us,
    ]
}

/// The upper median of `v` (sorted in place).
fn median<T: PartialOrd + Copy>(v: &mut [T]) -> T {
    v.sort_by(|a, b| a.partial_cmp(b).expect("no NaN"));
    v[v.len() / 2]
}

/// Over the frames: min, median, p90 (nearest rank), max of `v`, and the frame of the max.
fn spread(v: &[f64]) -> (f64, f64, f64, f64, usize) {
    let mut s = v.to_vec();
    let med = median(&mut s);
    let p90 = s[(0.9 * s.len() as f64).ceil() as usize - 1];
    let arg = (0..v.len()).fold(0, |a, k| if v[k] > v[a] { k } else { a });
    (s[0], med, p90, s[s.len() - 1], arg)
}

/// What one frame gave (the same on every repetition: the detector is deterministic).
struct Outcome {
    state: String,
    fault: Option<String>,
    clearance: f64,
    voxels: usize,
    bucket: usize,
    environment: usize,
    clusters: usize,
    /// The refinement's work: voxel pairs, original point pairs.
    refined: (usize, usize),
}

/// `DETECTOR_REPEAT=N` over the frame set: every frame judged `N` times in turn (frame 0, 1,
/// ..., last, then again), per frame the median wall time and the median of each stage time,
/// then their spread over the frames, the counts and the states.
fn repeat_frames(n: usize, frames: &[Frame], config: TunnelConfig) {
    let name = mode_name(config.mode);
    let det = TunnelDetector::new(config).unwrap();
    let mut wall: Vec<Vec<f64>> = vec![Vec::with_capacity(n); frames.len()];
    let mut stages: Vec<Vec<[u64; 9]>> = vec![Vec::with_capacity(n); frames.len()];
    let mut outcomes: Vec<Outcome> = Vec::new();
    for rep in 0..n {
        for (k, f) in frames.iter().enumerate() {
            let decoded = decoded(&f.points);
            let t0 = Instant::now();
            let r = std::hint::black_box(det.judge(&decoded, f.pose(config.mode)));
            wall[k].push(t0.elapsed().as_secs_f64() * 1e6);
            stages[k].push(stage_us(&r.times));
            if rep == 0 {
                outcomes.push(Outcome {
                    state: r.state.to_string(),
                    fault: r.fault.as_ref().map(|e| e.to_string()),
                    clearance: r.clearance,
                    voxels: r.counts.voxels,
                    bucket: r.counts.bucket,
                    environment: r.counts.environment,
                    clusters: r.counts.clusters,
                    refined: r.counts.refined,
                });
            }
        }
    }
    // Per frame: the median wall time, the median of each stage time.
    let wall_med: Vec<f64> = wall.iter_mut().map(|w| median(w)).collect();
    let stage_med: Vec<[f64; 9]> = stages
        .iter()
        .map(|s| {
            std::array::from_fn(|j| median(&mut s.iter().map(|t| t[j]).collect::<Vec<_>>()) as f64)
        })
        .collect();
    eprintln!(
        "{name} frames ({} frames x {n} runs in turn), per frame: median wall time and median stage times (us), counts",
        frames.len()
    );
    for (k, f) in frames.iter().enumerate() {
        let o = &outcomes[k];
        let st: Vec<String> = STAGE_NAMES[..8]
            .iter()
            .zip(&stage_med[k])
            .map(|(s, v)| format!("{s} {v:.0}"))
            .collect();
        eprintln!(
            "{name} frame {k:2} t {:6.3}: {} {:.3} m; wall {:.0} | {} | voxels {} bucket {} env {} clusters {} refined pairs {}/{}{}",
            f.id.t,
            o.state,
            o.clearance,
            wall_med[k],
            st.join(" "),
            o.voxels,
            o.bucket,
            o.environment,
            o.clusters,
            o.refined.0,
            o.refined.1,
            o.fault
                .as_ref()
                .map(|e| format!(" ({e})"))
                .unwrap_or_default()
        );
    }
    eprintln!(
        "{name} frames: over the {} frames, min / median / p90 / max of the per-frame medians (us)",
        frames.len()
    );
    let line = |label: &str, v: &[f64]| {
        let (lo, med, p90, hi, arg) = spread(v);
        eprintln!(
            "{name} frames {label:>8}: min {lo:8.1} median {med:8.1} p90 {p90:8.1} max {hi:8.1}  (max: frame {arg}, t {:.3} s)",
            frames[arg].id.t
        );
    };
    line("wall", &wall_med);
    for (j, s) in STAGE_NAMES.iter().enumerate() {
        line(s, &stage_med.iter().map(|m| m[j]).collect::<Vec<_>>());
    }
    let summary: Vec<String> = [
        "voxels",
        "bucket",
        "env",
        "clusters",
        "refined voxel pairs",
        "refined point pairs",
    ]
    .iter()
    .enumerate()
    .map(|(j, label)| {
        let mut v: Vec<usize> = outcomes
            .iter()
            .map(|o| {
                [
                    o.voxels,
                    o.bucket,
                    o.environment,
                    o.clusters,
                    o.refined.0,
                    o.refined.1,
                ][j]
            })
            .collect();
        let med = median(&mut v);
        format!("{label} {}/{med}/{}", v[0], v[v.len() - 1])
    })
    .collect();
    eprintln!(
        "{name} frames counts (min/median/max): {}",
        summary.join(", ")
    );
    let mut states: BTreeMap<&str, usize> = BTreeMap::new();
    for o in &outcomes {
        *states.entry(o.state.as_str()).or_default() += 1;
    }
    eprintln!("{name} frames states: {states:?}");
}

criterion_group!(benches, bench);

/// `DETECTOR_CHECK=K`: the stages against the brute-force references on K frames of the default
/// scenario (every 0.5 s from t = 0): voxel centroids, DBSCAN labels and core flags, and the
/// voxel-level closest pair (distance, both points) against brute force over all pairs.
fn check(frames: usize) {
    use lhd_pointcloud::{dbscan, range_filter, reference, voxel_grid};
    let cfg: SimConfig = read("sim.toml");
    let file: ScenarioFile = read("scenarios/wall_left.toml");
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, 7).unwrap();
    let d = TunnelConfig::default();
    for k in 0..frames {
        let t = 0.5 * k as f64;
        let frame = sim.lidar_frame(t);
        let f = range_filter(&frame.points, d.max_range).unwrap();
        let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
        let want = reference::voxel_centroids(&f.points, d.voxel_leaf);
        assert_eq!(g.len(), want.len(), "t {t}: voxels");
        for (v, (idx, c, n)) in want.iter().enumerate() {
            assert_eq!(
                (g.indices[v], g.centroids[v], g.counts[v]),
                (*idx, *c, *n),
                "t {t}"
            );
        }
        let cl = dbscan(&g.centroids, &d.dbscan).unwrap();
        let r = reference::dbscan(&g.centroids, &d.dbscan);
        assert_eq!(cl.labels(), r.labels(), "t {t}: labels");
        assert_eq!(cl.core(), r.core(), "t {t}: core flags");
        let ids = |l: i32| -> Vec<[f32; 3]> {
            (0..g.len())
                .filter(|&v| cl.labels()[v] == l)
                .map(|v| g.centroids[v])
                .collect()
        };
        let (tunnel, bucket) = (ids(0), ids(1));
        let pair = lhd_pointcloud::closest_pair(&bucket, &tunnel);
        let brute = reference::closest_pair(&bucket, &tunnel);
        match (pair, brute) {
            (Some(p), Some((dist, i, j))) => {
                assert_eq!(p.distance, dist, "t {t}: closest pair distance");
                assert_eq!(
                    lhd_pointcloud::dist2(&bucket[i], &tunnel[j]),
                    lhd_pointcloud::dist2(&p.query, &p.target)
                );
            }
            (None, None) => {}
            (p, b) => panic!("t {t}: {p:?} vs {b:?}"),
        }
        eprintln!(
            "t {t:4.1}: {} in range, {} voxels, {} clusters: voxel grid, DBSCAN and closest pair equal the references",
            f.points.len(),
            g.len(),
            cl.num_clusters()
        );
    }
}

fn main() {
    // As the program does (`timing.retain_heap`): without it this process returned each judge's
    // memory to the kernel and faulted it in again (580 page faults, 1.2-1.9 ms per judge here).
    if let Err(e) = lhd_app::memory::retain_heap() {
        eprintln!("cannot execute the bench again with glibc's tunables set: {e}");
    }
    if let Some(k) = std::env::var("DETECTOR_CHECK")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        check(k);
        return;
    }
    if let Some(n) = std::env::var("DETECTOR_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        repeat(n);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
