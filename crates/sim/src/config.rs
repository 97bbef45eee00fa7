//! Configuration of the simulated world (deserialised from `config/sim.toml` by the binaries).
//!
//! Every field is documented, with its shipped default, in `config/sim.toml`; this module only
//! gives the shapes and the validation. `#[serde(deny_unknown_fields)]` everywhere, so a typo in a
//! file or in a `--set` override is an error, not a silently ignored key.

use serde::Deserialize;

use crate::SimError;
use crate::key::KeyPath;

mod validate;

impl SimConfig {
    /// Every LiDAR: `[lidar]` first, then each `[[lidars]]` table merged over it (its keys
    /// replace `[lidar]`'s, nested tables key by key).
    pub fn sensors(&self) -> Result<Vec<LidarConfig>, SimError> {
        let mut out = vec![self.lidar.clone()];
        let base = toml::Value::try_from(&self.lidar).map_err(|e| SimError::ConfigValue {
            key: KeyPath::dotted("lidar"),
            message: e.to_string(),
        })?;
        for (i, extra) in self.lidars.iter().enumerate() {
            let mut merged = base.clone();
            merge(&mut merged, &toml::Value::Table(extra.clone()));
            let c = LidarConfig::deserialize(merged).map_err(|e| SimError::ConfigValue {
                key: KeyPath::default().key("lidars").index(i),
                message: e.to_string().trim_end().to_string(),
            })?;
            out.push(c);
        }
        Ok(out)
    }
}

/// `over`'s keys replace `into`'s; tables merge key by key.
fn merge(into: &mut toml::Value, over: &toml::Value) {
    match (into, over) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            for (k, v) in b {
                match a.get_mut(k) {
                    Some(old) if old.is_table() && v.is_table() => merge(old, v),
                    _ => {
                        a.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (a, b) => *a = b.clone(),
    }
}

/// The whole simulator configuration: scene, LHD, truck, LiDAR and inclinometers.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// The mine: drift, loading bay, ore pile and the truck's default parking pose.
    pub scene: SceneConfig,
    /// The true geometry of the LHD (which may differ from the detector's `machine.toml`).
    pub lhd: LhdConfig,
    /// The true geometry of the truck.
    pub truck: TruckConfig,
    /// The LiDAR model (the first sensor).
    pub lidar: LidarConfig,
    /// More LiDARs: each table holds the keys that differ from `[lidar]` (at least `id`,
    /// usually `channel`, `position`, `rpy`); see [`SimConfig::sensors`].
    #[serde(default)]
    pub lidars: Vec<toml::Table>,
    /// The inclinometer models.
    pub inclinometers: InclinometersConfig,
    /// Settings of the publisher programs (`lidar-publisher`, `angle-publisher`); the library
    /// only carries them, so that one file describes a simulated run.
    #[serde(default)]
    pub publishers: Option<PublishersConfig>,
    /// The truck pose's publisher: delay and error (absent: exact and immediate).
    #[serde(default)]
    pub truck_pose_source: Option<TruckPoseSourceConfig>,
}

/// How the publisher programs stream the simulation (the library does not use these).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PublishersConfig {
    /// LCM URL; empty for `$LCM_DEFAULT_URL` or LCM's default.
    pub lcm_url: String,
    /// Default scenario file, relative to the configuration folder.
    pub scenario: String,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Heartbeat period, s.
    pub heartbeat_period_s: f64,
    /// Rate of `SIM_TRUTH` and `TRUCK_POSE`, Hz.
    pub truth_rate_hz: f64,
    /// Rate at which recorded scans (`--scans`) are published, Hz.
    pub scans_rate_hz: f64,
    /// Warn when the achieved rate falls below this fraction of the target.
    pub behind_warning_fraction: f64,
    /// lidar-publisher's scan scheduling (`"just_in_time"` or `"ahead"`); read and validated by
    /// lidar-publisher, which also holds the defaults. The six `lidar_*` keys are optional.
    #[serde(default)]
    pub lidar_schedule: Option<String>,
    /// See `lidar_schedule`.
    #[serde(default)]
    pub lidar_lead_percentile: Option<f64>,
    /// See `lidar_schedule`.
    #[serde(default)]
    pub lidar_lead_factor: Option<f64>,
    /// See `lidar_schedule`.
    #[serde(default)]
    pub lidar_lead_margin_ms: Option<f64>,
    /// See `lidar_schedule`.
    #[serde(default)]
    pub lidar_lead_window: Option<u64>,
    /// See `lidar_schedule`.
    #[serde(default)]
    pub lidar_quiet_ms: Option<f64>,
}

/// The drift, its loading bay and the ore pile (world frame `W`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Seed of the wall and roof roughness: the shape of the mine, independent of sensor noise.
    pub seed: u64,
    /// Start of the drift along x (an end face closes it), m.
    pub x_min: f64,
    /// End of the drift along x (an end face closes it), m.
    pub x_max: f64,
    /// Drift width, m.
    pub drift_width: f64,
    /// Height of the vertical walls in the drift, m.
    pub wall_height: f64,
    /// Height of the arched roof at the drift's centre line, m.
    pub crown_height: f64,
    /// Where the loading bay starts along x (start of its full section), m.
    pub bay_x_start: f64,
    /// Length of the loading bay's full section along x, m.
    pub bay_length: f64,
    /// Width of the loading bay (centred on the drift's centre line), m.
    pub bay_width: f64,
    /// Wall height in the loading bay, m.
    pub bay_wall_height: f64,
    /// Crown height in the loading bay, m.
    pub bay_crown_height: f64,
    /// Length over which the section blends from drift to bay (each end), m.
    pub bay_transition: f64,
    /// Amplitude of the wall and roof roughness (peak displacement), m.
    pub roughness: f64,
    /// Longest wavelength of the roughness noise, m.
    pub roughness_wavelength: f64,
    /// Amplitude of the floor roughness, m.
    pub floor_roughness: f64,
    /// Mesh spacing along the drift and around its section, m.
    pub mesh_spacing: f64,
    /// The ore pile.
    pub pile: PileConfig,
    /// Where the truck is parked unless a scenario moves it.
    pub truck_pose: PlanarPose,
    /// Floor grade along the drift: rise per metre of station (0.1 = 10 % uphill towards +x).
    #[serde(default)]
    pub grade: f64,
    /// Cross-fall: rise per metre towards the drift's left (+y) side.
    #[serde(default)]
    pub cross_fall: f64,
    /// A bend of the drift (absent: straight along +x).
    #[serde(default)]
    pub bend: Option<BendConfig>,
    /// A narrower section of the drift (absent: none).
    #[serde(default)]
    pub narrowing: Option<NarrowingConfig>,
    /// Blocky overbreak of blasted rock on the walls and roof (absent: none).
    #[serde(default)]
    pub blocky: Option<BlockyConfig>,
    /// Stretches of smooth shotcrete (absent: none).
    #[serde(default)]
    pub shotcrete: Option<ShotcreteConfig>,
    /// Rock pillars standing in the drift or the bay.
    #[serde(default)]
    pub pillars: Vec<PillarConfig>,
    /// More ore piles besides `pile`.
    #[serde(default)]
    pub piles: Vec<PileConfig>,
}

/// A circular bend of the drift's centre line.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BendConfig {
    /// Station (distance along the centre line from x = 0) where the bend starts, m.
    pub start: f64,
    /// Length of the curved part along the centre line, m.
    pub length: f64,
    /// Curvature, 1/m (1 / radius), positive turning left.
    pub curvature: f64,
}

/// A section where the drift is narrower (smoothstep blends at both ends); `length = 0`: none.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NarrowingConfig {
    /// Station where the narrow section's full width starts, m.
    pub start: f64,
    /// Length of the narrow section, m.
    pub length: f64,
    /// Its width, m.
    pub width: f64,
    /// Length of each blend, m.
    pub transition: f64,
}

/// Blasted rock: the walls and roof broken into blocks (facets) whose surfaces step against each
/// other.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BlockyConfig {
    /// Largest step between two neighbouring blocks, m: each block's face is offset from the
    /// nominal surface by a value uniform in [-step/2, +step/2] (0 with `facet_slope = 0`: no
    /// blocks).
    pub step_height: f64,
    /// Mean block size along the surface, m (blocks are 0.6 to 1.4 times this).
    pub block_size: f64,
    /// Largest slope of a block's face against the nominal surface (0 = faces parallel to it).
    #[serde(default)]
    pub facet_slope: f64,
    /// Blocks on the roof too (otherwise only on the walls).
    #[serde(default = "yes")]
    pub roof: bool,
}

fn yes() -> bool {
    true
}

/// Stretches of the drift sprayed with shotcrete: the blocks gone, the roughness reduced.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShotcreteConfig {
    /// Station ranges `[from, to]`, m.
    pub zones: Vec<[f64; 2]>,
    /// Roughness amplitude of the sprayed surface, m.
    pub roughness: f64,
    /// Length of the blend from rock to shotcrete at each end of a zone, m.
    pub blend: f64,
}

/// A rock pillar: a rounded box from the floor into the roof.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PillarConfig {
    /// Centre, world x, m.
    pub x: f64,
    /// Centre, world y, m.
    pub y: f64,
    /// Half length along its own x, m.
    pub half_length: f64,
    /// Half width along its own y, m.
    pub half_width: f64,
    /// Heading of its x axis, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Roughness amplitude of its faces, m.
    #[serde(default)]
    pub roughness: f64,
}

/// Shape of an ore pile's surface over its elliptical footprint.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PileShape {
    /// A rounded mound, `(1 - r^2)^0.7` (the default).
    #[default]
    Mound,
    /// A cone at the angle of repose, `1 - r`.
    Cone,
    /// A ridge along x (a windrow), falling linearly across y.
    Ridge,
    /// A flattened mound with a plateau, `min(1, 2 (1 - r^2))`.
    Plateau,
    /// A slope against a face: full height at the footprint's -x edge, falling to +x.
    Face,
}

/// A mound of broken ore on the floor.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PileConfig {
    /// Centre of the pile's footprint, world x, m.
    pub x: f64,
    /// Centre of the pile's footprint, world y, m.
    pub y: f64,
    /// Half length of the footprint along x, m.
    pub half_length: f64,
    /// Half width of the footprint along y, m.
    pub half_width: f64,
    /// Peak height, m.
    pub height: f64,
    /// Roughness amplitude of the pile's surface, m.
    pub roughness: f64,
    /// Shape of its surface.
    #[serde(default)]
    pub shape: PileShape,
}

/// A pose on the floor: position (x, y) and heading about z.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanarPose {
    /// World x, m.
    pub x: f64,
    /// World y, m.
    pub y: f64,
    /// Heading about world z, rad.
    pub yaw: f64,
}

/// An axis-aligned box given by its corners.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// Minimum corner, m.
    pub min: [f64; 3],
    /// Maximum corner, m.
    pub max: [f64; 3],
}

/// The true LHD geometry. All numbers in the frames of ARCHITECTURE.md.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LhdConfig {
    /// Boom pivot in the base frame `B`, m.
    pub boom_pivot: [f64; 3],
    /// Boom length, pivot to bucket hinge, m.
    pub boom_length: f64,
    /// Lateral position of the two boom arms (y = +-boom_arm_y), m.
    pub boom_arm_y: f64,
    /// Width (y) of each boom arm, m.
    pub boom_arm_width: f64,
    /// Thickness of each boom arm (perpendicular to the boom line, in the machine's plane), m.
    pub boom_arm_thickness: f64,
    /// Bucket width along the pin (y in [-w/2, w/2] of frame `K`), m.
    pub bucket_width: f64,
    /// Bucket side profile in the x-z plane of `K`: a convex polygon (x, z), m.
    pub bucket_profile: Vec<[f64; 2]>,
    /// Tooth tip in `K`, m. The teeth are a bar from the cutting edge to this x.
    pub tooth_tip: [f64; 3],
    /// Thickness (z) of the tooth bar, m.
    pub tooth_thickness: f64,
    /// Front frame box in `B`.
    pub front_frame: BoxConfig,
    /// Rear frame box in `B`.
    pub rear_frame: BoxConfig,
    /// Joint limits of the boom, rad: scenarios outside them are rejected.
    pub q1_range: [f64; 2],
    /// Joint limits of the bucket, rad.
    pub q2_range: [f64; 2],
    /// The articulation joint (vertical axis) in `B`, (x, y), m; absent: at the front frame's
    /// rear end on the centre line (`front_frame.min[0]`, 0).
    #[serde(default)]
    pub articulation_joint: Option<[f64; 2]>,
}

impl LhdConfig {
    /// The articulation joint in `B`, (x, y), m.
    pub fn joint(&self) -> [f64; 2] {
        self.articulation_joint
            .unwrap_or([self.front_frame.min[0], 0.0])
    }
}

/// One named box of the truck, in the truck frame `T`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruckPartConfig {
    /// Part name (`floor`, `left_wall`, ...), reported as the nearest truck part.
    pub name: String,
    /// Minimum corner in `T`, m.
    pub min: [f64; 3],
    /// Maximum corner in `T`, m.
    pub max: [f64; 3],
}

/// The true truck geometry.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruckConfig {
    /// Its parts as boxes in `T`: the nominal truck (the one the detectors' `machine.toml`
    /// describes when the two files agree).
    pub parts: Vec<TruckPartConfig>,
    /// How the world's truck differs from those nominal parts (absent: it does not).
    #[serde(default)]
    pub variation: Option<TruckVariation>,
    /// Ore heaped in the bed (absent: empty).
    #[serde(default)]
    pub payload: Option<PayloadConfig>,
}

/// The world's truck against its nominal parts: another model, payload on the springs,
/// spillage under the wheels. Parts are found by name (`floor`, `left_wall`, `right_wall`,
/// `front_wall`, `tail`); every other part only moves with `raise` and `scale`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruckVariation {
    /// Every part raised by this much, m.
    #[serde(default)]
    pub raise: f64,
    /// Every part scaled about the truck frame's origin by these factors (x, y, z).
    #[serde(default = "unit_scale")]
    pub scale: [f64; 3],
    /// The bed's side walls moved outwards (left +y, right -y), m.
    #[serde(default)]
    pub side_walls_out: f64,
    /// The bed's front wall moved towards the cab (+x), m.
    #[serde(default)]
    pub front_wall_shift: f64,
    /// The tail moved towards the cab (+x), m.
    #[serde(default)]
    pub tail_shift: f64,
    /// The tops of the bed's walls (side, front and tail) raised by this much, m.
    #[serde(default)]
    pub wall_height: f64,
}

fn unit_scale() -> [f64; 3] {
    [1.0, 1.0, 1.0]
}

impl TruckVariation {
    /// Whether it changes nothing (all shifts 0, scale 1).
    pub fn is_none(&self) -> bool {
        self.raise == 0.0
            && self.scale == [1.0, 1.0, 1.0]
            && self.side_walls_out == 0.0
            && self.front_wall_shift == 0.0
            && self.tail_shift == 0.0
            && self.wall_height == 0.0
    }
}

/// A heap of ore in the truck's bed, between its walls (`fill = heap = 0`: empty).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// Height of the level fill against the walls, above the bed floor, m.
    pub fill: f64,
    /// Height of the heap's peak above the fill, m.
    pub heap: f64,
    /// Roughness amplitude of the heap's surface, m.
    #[serde(default)]
    pub roughness: f64,
}

/// What publishes the truck's pose (`TRUCK_POSE`): its delay and its error.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruckPoseSourceConfig {
    /// The pose published at `t` describes the truck (relative to the LHD) at `t - delay`, s.
    #[serde(default)]
    pub delay_s: f64,
    /// Whether the stamp names the instant the pose describes (`measured`, `t - delay`) or the
    /// instant it is published (`published`, `t`: a delay the detector cannot see).
    #[serde(default)]
    pub stamp: PoseStamp,
    /// Standard deviation of the white position error on each axis, m.
    #[serde(default)]
    pub position_noise: f64,
    /// Standard deviation of the white heading error, rad.
    #[serde(default)]
    pub yaw_noise: f64,
    /// Constant position error (x, y, z in the truck frame `T`), m.
    #[serde(default)]
    pub position_bias: [f64; 3],
    /// Constant heading error, rad.
    #[serde(default)]
    pub yaw_bias: f64,
}

/// Which instant a published truck pose is stamped with.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PoseStamp {
    /// The instant the pose describes.
    #[default]
    Measured,
    /// The instant it is published.
    Published,
}

/// The LiDAR model.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// The sensor's id: the `frame` of its `point_cloud_t` messages.
    #[serde(default = "lidar_id")]
    pub id: String,
    /// The LCM channel its scans are published on (the library only carries it).
    #[serde(default = "lidar_channel")]
    pub channel: String,
    /// The sensor's clock minus the true time, s: its scans are stamped this much late.
    #[serde(default)]
    pub clock_offset_s: f64,
    /// The body it is mounted on (`front`, the default, or `rear`); `position` and `rpy` are in
    /// that body's frame (`B`, or the rear frame's reference, which is `B` at zero articulation).
    #[serde(default)]
    pub body: Body,
    /// The ray pattern: `grid` (azimuth x elevation at the resolutions below, the default),
    /// `multibeam` (a spinning sensor's beams, `[lidar.multibeam]`), `rosette` (a non-repetitive
    /// scan, `[lidar.rosette]`).
    #[serde(default)]
    pub pattern: PatternKind,
    /// The multi-beam pattern (with `pattern = "multibeam"`).
    #[serde(default)]
    pub multibeam: Option<MultiBeamConfig>,
    /// The rosette pattern (with `pattern = "rosette"`).
    #[serde(default)]
    pub rosette: Option<RosetteConfig>,
    /// Time over which the rays of one scan fire, s (0: all at the scan's instant). Grid: its
    /// columns in order over this time; multibeam: one revolution (a window of the columns fires
    /// in its share of it); rosette: its points in order.
    #[serde(default)]
    pub scan_time_s: f64,
    /// Number of time slices a firing scan is cast in: each slice's rays see the sensor and the
    /// bodies as they are at the slice's middle instant (and report their own firing times).
    #[serde(default = "ten")]
    pub motion_slices: usize,
    /// Full beam divergence, mrad (0: a beam is a ray). Rays at a range discontinuity are cast
    /// again at the beam's edges and return the energy-weighted mean range (mixed pixels).
    #[serde(default)]
    pub beam_divergence_mrad: f64,
    /// Range jump to a neighbouring ray on another body (or of a fifth of the range on the same
    /// body) that makes a ray an edge ray (for the divergence), m.
    #[serde(default = "tenth")]
    pub mixed_pixel_min_jump: f64,
    /// Range at which half of the returns from a surface seen head-on are lost, m (0: no loss
    /// with range or incidence). At incidence `a` that range shrinks to `r50 sqrt(cos a)`.
    #[serde(default)]
    pub dropout_range_50: f64,
    /// Steepness of that loss: detection probability `1 / (1 + (r / r50_a)^k)`.
    #[serde(default = "eight")]
    pub dropout_sharpness: f64,
    /// Which return a ray reports through dust: `first` (the default), `last` (the surface behind
    /// the dust when there is one), `dual` (both, two points).
    #[serde(default)]
    pub return_mode: ReturnMode,
    /// How rays are cast: `auto` (the footprint grid for grid and multibeam patterns, one BVH
    /// walk per ray for the rosette), `grid` or `bvh`.
    #[serde(default)]
    pub caster: Caster,
    /// Optical centre in the base frame `B` (`T_BL` translation), m.
    pub position: [f64; 3],
    /// Mount attitude (roll, pitch, yaw) of `L` in `B`, rad; `R_BL = Rz(yaw) Ry(pitch) Rx(roll)`
    /// (positive pitch tips the optical axis down), as `[[lidars]] rpy` in `machine.toml`.
    pub rpy: [f64; 3],
    /// Horizontal field of view, degrees, centred on the optical axis.
    pub azimuth_fov_deg: f64,
    /// Vertical field of view, degrees, centred on the optical axis.
    pub elevation_fov_deg: f64,
    /// Horizontal angular step, degrees.
    pub azimuth_resolution_deg: f64,
    /// Vertical angular step, degrees.
    pub elevation_resolution_deg: f64,
    /// Scan rate, Hz.
    pub rate_hz: f64,
    /// Returns closer than this are dropped, m.
    pub min_range: f64,
    /// Returns farther than this are dropped, m.
    pub max_range: f64,
    /// Standard deviation of the Gaussian range noise, m.
    pub range_noise: f64,
    /// Probability that a ray which hit something returns nothing.
    pub dropout: f64,
    /// Dust: probability per metre of path that a ray returns from a dust particle.
    pub dust_density: f64,
    /// Dust only exists within this range of the sensor, m.
    pub dust_max_range: f64,
}

fn lidar_id() -> String {
    "lidar".into()
}

fn lidar_channel() -> String {
    "LIDAR_POINTS".into()
}

fn ten() -> usize {
    10
}

fn tenth() -> f64 {
    0.1
}

fn eight() -> f64 {
    8.0
}

/// The body a LiDAR is mounted on.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Body {
    /// The front frame (with the boom).
    #[default]
    Front,
    /// The rear frame.
    Rear,
}

/// A LiDAR's ray pattern.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PatternKind {
    /// Azimuth x elevation at uniform resolutions.
    #[default]
    Grid,
    /// A spinning multi-beam sensor.
    Multibeam,
    /// A non-repetitive rosette (two counter-rotating prisms).
    Rosette,
}

/// Which returns a ray reports.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ReturnMode {
    /// The first (nearest) return.
    #[default]
    First,
    /// The last return.
    Last,
    /// First and last, as two points when they differ.
    Dual,
}

/// How the rays of a scan are cast.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Caster {
    /// The footprint grid where the pattern has rows and columns, else per-ray BVH walks.
    #[default]
    Auto,
    /// Each triangle against the rays of its footprint (grid and multibeam patterns only).
    Grid,
    /// One BVH walk per ray.
    Bvh,
}

/// A spinning multi-beam sensor: beams at fixed elevations (rows) fired at every column of a
/// revolution; the columns within `azimuth_fov_deg` are kept.
#[derive(Clone, Debug, Default, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MultiBeamConfig {
    /// A preset's beam angles and columns (`ouster-os0-32`, `ouster-os1-32`, `ouster-os2-32`;
    /// `config/lidar-presets/`); the keys below override it.
    #[serde(default)]
    pub preset: Option<String>,
    /// Columns per revolution.
    #[serde(default)]
    pub columns: Option<usize>,
    /// The beams' elevations, deg.
    #[serde(default)]
    pub elevations_deg: Option<Vec<f64>>,
    /// The beams' azimuth offsets, deg (a beam's azimuth is its column's minus its offset, as in
    /// Ouster's metadata); absent: none.
    #[serde(default)]
    pub azimuth_offsets_deg: Option<Vec<f64>>,
}

/// A non-repetitive rosette: two prisms turning at different rates each deflect the beam by half
/// the radius; the pattern continues from scan to scan.
#[derive(Clone, Copy, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RosetteConfig {
    /// Points per scan.
    pub points: usize,
    /// Radius of the circular field of view about the optical axis, deg.
    pub radius_deg: f64,
    /// The two prisms' rotation rates, Hz (opposite signs for a rosette).
    pub rotor_hz: [f64; 2],
}

/// One inclinometer channel.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Standard deviation of the white noise, rad.
    pub noise_std: f64,
    /// Constant bias (mounting offset), rad.
    pub bias: f64,
    /// Output quantum, rad (0 = none).
    pub quantum: f64,
    /// First-order low-pass time constant, s (0 = none).
    pub time_constant: f64,
}

/// The inclinometers on boom, bucket and chassis.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InclinometersConfig {
    /// Sample rate of all sensors, Hz.
    pub rate_hz: f64,
    /// Boom sensor (axis along the boom line).
    pub boom: SensorConfig,
    /// Bucket sensor (axis along `K`'s x axis).
    pub bucket: SensorConfig,
    /// Chassis pitch channel.
    pub chassis_pitch: SensorConfig,
    /// Chassis roll channel.
    pub chassis_roll: SensorConfig,
}
