//! Range and consistency checks of a [`SimConfig`]: every failure names its key, so a program
//! can name the file and line that set it (`lhd_sim::key::locate`).

use crate::SimError;
use crate::config::{
    BoxConfig, Caster, LidarConfig, PatternKind, PileConfig, SceneConfig, SimConfig,
};
use crate::key::KeyPath;

/// `Ok` when `ok`, else an error naming `key`.
fn need(ok: bool, key: &KeyPath, message: impl Into<String>) -> Result<(), SimError> {
    if ok {
        Ok(())
    } else {
        Err(SimError::ConfigValue {
            key: key.clone(),
            message: message.into(),
        })
    }
}

/// `v` in `[lo, hi]` (and finite).
fn within(v: f64, lo: f64, hi: f64, key: &KeyPath, unit: &str) -> Result<(), SimError> {
    need(
        v.is_finite() && v >= lo && v <= hi,
        key,
        format!("{v} is outside [{lo}, {hi}]{unit}"),
    )
}

fn check_box(b: &BoxConfig, key: &KeyPath) -> Result<(), SimError> {
    need(
        (0..3).all(|i| b.min[i].is_finite() && b.max[i].is_finite() && b.min[i] < b.max[i]),
        key,
        "min must be below max on every axis",
    )
}

fn inside(b: &BoxConfig, p: &[f64; 3]) -> bool {
    (0..3).all(|i| p[i] > b.min[i] && p[i] < b.max[i])
}

fn check_pile(p: &PileConfig, at: &KeyPath) -> Result<(), SimError> {
    within(p.half_length, 0.1, 50.0, &at.key("half_length"), " m")?;
    within(p.half_width, 0.1, 50.0, &at.key("half_width"), " m")?;
    within(p.height, 0.05, 20.0, &at.key("height"), " m")?;
    within(p.roughness, 0.0, 1.0, &at.key("roughness"), " m")?;
    need(
        p.x.is_finite() && p.y.is_finite(),
        &at.key("x"),
        "must be finite",
    )
}

fn check_scene(s: &SceneConfig) -> Result<(), SimError> {
    let k = |name: &str| KeyPath::dotted("scene").key(name);
    need(s.x_min < s.x_max, &k("x_max"), "must be above scene.x_min")?;
    need(s.drift_width > 0.0, &k("drift_width"), "must be positive")?;
    need(
        s.wall_height > 0.0 && s.crown_height > s.wall_height,
        &k("crown_height"),
        "0 < wall_height < crown_height",
    )?;
    need(
        s.crown_height - s.wall_height <= s.drift_width / 2.0,
        &k("crown_height"),
        "the roof's rise (crown - wall height) must not exceed half the drift width",
    )?;
    need(
        s.bay_width >= s.drift_width
            && s.bay_wall_height >= s.wall_height
            && s.bay_crown_height > s.bay_wall_height
            && s.bay_crown_height - s.bay_wall_height <= s.bay_width / 2.0,
        &k("bay_width"),
        "the bay must be at least as wide and high as the drift, with a rise <= half its width",
    )?;
    need(
        s.bay_length > 0.0
            && s.bay_transition > 0.0
            && s.bay_x_start - s.bay_transition > s.x_min
            && s.bay_x_start + s.bay_length + s.bay_transition < s.x_max,
        &k("bay_x_start"),
        "the bay (with its transitions) must lie inside [x_min, x_max]",
    )?;
    within(s.roughness, 0.0, 0.5, &k("roughness"), " m")?;
    within(s.floor_roughness, 0.0, 0.2, &k("floor_roughness"), " m")?;
    need(
        s.roughness_wavelength > 0.0,
        &k("roughness_wavelength"),
        "must be positive",
    )?;
    within(s.mesh_spacing, 0.02, 1.0, &k("mesh_spacing"), " m")?;
    check_pile(&s.pile, &k("pile"))?;
    for (i, p) in s.piles.iter().enumerate() {
        check_pile(p, &k("piles").index(i))?;
    }
    within(s.grade, -0.25, 0.25, &k("grade"), " (rise per metre)")?;
    within(
        s.cross_fall,
        -0.15,
        0.15,
        &k("cross_fall"),
        " (rise per metre)",
    )?;
    let blocks = match &s.blocky {
        Some(b) => {
            let at = k("blocky");
            within(b.step_height, 0.0, 0.5, &at.key("step_height"), " m")?;
            within(b.block_size, 0.1, 5.0, &at.key("block_size"), " m")?;
            within(b.facet_slope, 0.0, 0.5, &at.key("facet_slope"), "")?;
            b.step_height / 2.0 + b.facet_slope * b.block_size
        }
        None => 0.0,
    };
    if let Some(b) = &s.bend {
        let at = k("bend");
        need(b.start.is_finite(), &at.key("start"), "must be finite")?;
        within(b.length, 0.0, 1000.0, &at.key("length"), " m")?;
        let half = s.drift_width.max(s.bay_width) / 2.0 + s.roughness + blocks;
        need(
            b.curvature.is_finite() && b.curvature.abs() * half < 0.9,
            &at.key("curvature"),
            format!(
                "{} 1/m: the inner wall would fold (|curvature| x {half:.2} m must stay below 0.9)",
                b.curvature
            ),
        )?;
        need(
            (b.curvature * b.length).abs() <= std::f64::consts::PI,
            &at.key("length"),
            "the bend may turn by at most 180 degrees (|curvature x length| <= pi)",
        )?;
    }
    if let Some(n) = s.narrowing.as_ref().filter(|n| n.length != 0.0) {
        let at = k("narrowing");
        within(
            n.width,
            0.5,
            s.drift_width,
            &at.key("width"),
            " m (at most drift_width)",
        )?;
        need(
            s.crown_height - s.wall_height <= n.width / 2.0,
            &at.key("width"),
            "the roof's rise (crown - wall height) must not exceed half the narrow width",
        )?;
        within(n.length, 0.0, 1000.0, &at.key("length"), " m")?;
        within(n.transition, 0.01, 100.0, &at.key("transition"), " m")?;
        let (a, b) = (n.start - n.transition, n.start + n.length + n.transition);
        let (ba, bb) = (
            s.bay_x_start - s.bay_transition,
            s.bay_x_start + s.bay_length + s.bay_transition,
        );
        need(
            b < ba || a > bb,
            &at.key("start"),
            "the narrowing (with its transitions) must not overlap the bay",
        )?;
    }
    if let Some(sc) = &s.shotcrete {
        let at = k("shotcrete");
        within(sc.roughness, 0.0, 0.1, &at.key("roughness"), " m")?;
        within(sc.blend, 0.0, 20.0, &at.key("blend"), " m")?;
        for (i, z) in sc.zones.iter().enumerate() {
            need(
                z[0].is_finite() && z[1].is_finite() && z[0] < z[1],
                &at.key("zones").index(i),
                "a zone is [from, to] with from < to",
            )?;
        }
    }
    for (i, p) in s.pillars.iter().enumerate() {
        let at = k("pillars").index(i);
        within(p.half_length, 0.2, 50.0, &at.key("half_length"), " m")?;
        within(p.half_width, 0.2, 50.0, &at.key("half_width"), " m")?;
        within(p.roughness, 0.0, 0.3, &at.key("roughness"), " m")?;
        need(
            p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite(),
            &at.key("x"),
            "must be finite",
        )?;
    }
    Ok(())
}

fn check_lidar(
    d: &LidarConfig,
    at: &KeyPath,
    lhd: &crate::config::LhdConfig,
) -> Result<(), SimError> {
    let k = |name: &str| at.key(name);
    need(!d.id.trim().is_empty(), &k("id"), "must not be empty")?;
    need(
        !d.channel.trim().is_empty(),
        &k("channel"),
        "must not be empty",
    )?;
    need(
        d.position.iter().chain(&d.rpy).all(|v| v.is_finite()),
        &k("position"),
        "position and rpy must be finite",
    )?;
    for (b, what) in [(&lhd.front_frame, "front"), (&lhd.rear_frame, "rear")] {
        need(
            !inside(b, &d.position),
            &k("position"),
            format!(
                "{:?} is inside the machine's {what} frame (min {:?}, max {:?})",
                d.position, b.min, b.max
            ),
        )?;
    }
    need(
        d.azimuth_fov_deg > 0.0
            && d.azimuth_fov_deg <= 360.0
            && d.elevation_fov_deg > 0.0
            && d.elevation_fov_deg < 180.0,
        &k("azimuth_fov_deg"),
        "fields of view must be in (0, 360] and (0, 180) degrees",
    )?;
    need(
        d.azimuth_resolution_deg > 0.0 && d.elevation_resolution_deg > 0.0,
        &k("azimuth_resolution_deg"),
        "resolutions must be positive",
    )?;
    let rays = match d.pattern {
        PatternKind::Grid => {
            (d.azimuth_fov_deg / d.azimuth_resolution_deg).round()
                * (d.elevation_fov_deg / d.elevation_resolution_deg).round()
        }
        PatternKind::Multibeam => {
            let (els, offs, cols) =
                crate::lidar::pattern_beams(d).map_err(|m| SimError::ConfigValue {
                    key: k("multibeam"),
                    message: m,
                })?;
            let mk = k("multibeam");
            need(
                !els.is_empty(),
                &mk.key("elevations_deg"),
                "needs at least one beam",
            )?;
            need(
                els.iter().all(|e| e.is_finite() && e.abs() < 90.0),
                &mk.key("elevations_deg"),
                "elevations must be in (-90, 90) degrees",
            )?;
            need(
                offs.len() == els.len() && offs.iter().all(|o| o.is_finite() && o.abs() < 45.0),
                &mk.key("azimuth_offsets_deg"),
                format!(
                    "needs one offset in (-45, 45) degrees per beam ({})",
                    els.len()
                ),
            )?;
            need(
                (1..=65_536).contains(&cols),
                &mk.key("columns"),
                "columns per revolution in [1, 65536]",
            )?;
            (d.azimuth_fov_deg / (360.0 / cols as f64)).round().max(1.0) * els.len() as f64
        }
        PatternKind::Rosette => {
            let rk = k("rosette");
            let r = d.rosette.ok_or_else(|| SimError::ConfigValue {
                key: rk.clone(),
                message: "pattern = \"rosette\" needs a [rosette] table".into(),
            })?;
            within(r.radius_deg, 0.1, 85.0, &rk.key("radius_deg"), " deg")?;
            need(
                r.rotor_hz
                    .iter()
                    .all(|f| f.is_finite() && *f != 0.0 && f.abs() <= 1e5),
                &rk.key("rotor_hz"),
                "two non-zero rates, Hz",
            )?;
            need(
                d.caster != Caster::Grid,
                &k("caster"),
                "the rosette's rays form no grid: use \"auto\" or \"bvh\"",
            )?;
            r.points as f64
        }
    };
    need(
        (1.0..=4.0e6).contains(&rays),
        &k("pattern"),
        format!("between 1 and 4 million rays per scan ({rays})"),
    )?;
    within(d.rate_hz, 0.01, 1000.0, &k("rate_hz"), " Hz")?;
    need(
        d.min_range >= 0.0 && d.max_range > d.min_range,
        &k("max_range"),
        "0 <= min_range < max_range",
    )?;
    within(d.range_noise, 0.0, 1.0, &k("range_noise"), " m")?;
    within(d.dropout, 0.0, 1.0, &k("dropout"), " (a probability)")?;
    need(
        d.dust_density >= 0.0 && d.dust_max_range >= 0.0,
        &k("dust_density"),
        "dust_density and dust_max_range must not be negative",
    )?;
    within(d.clock_offset_s, -10.0, 10.0, &k("clock_offset_s"), " s")?;
    within(d.scan_time_s, 0.0, 1.0, &k("scan_time_s"), " s")?;
    need(
        (1..=256).contains(&d.motion_slices),
        &k("motion_slices"),
        "in [1, 256]",
    )?;
    within(
        d.beam_divergence_mrad,
        0.0,
        50.0,
        &k("beam_divergence_mrad"),
        " mrad",
    )?;
    within(
        d.mixed_pixel_min_jump,
        0.001,
        100.0,
        &k("mixed_pixel_min_jump"),
        " m",
    )?;
    within(
        d.dropout_range_50,
        0.0,
        10_000.0,
        &k("dropout_range_50"),
        " m",
    )?;
    within(d.dropout_sharpness, 0.1, 64.0, &k("dropout_sharpness"), "")?;
    Ok(())
}

impl SimConfig {
    /// Checks ranges and consistency; every simulator constructor calls it. An error names the
    /// key (`SimError::ConfigValue`).
    pub fn validate(&self) -> Result<(), SimError> {
        check_scene(&self.scene)?;

        let l = &self.lhd;
        let k = |name: &str| KeyPath::dotted("lhd").key(name);
        need(l.boom_length > 0.0, &k("boom_length"), "must be positive")?;
        need(
            l.boom_arm_width > 0.0 && l.boom_arm_thickness > 0.0 && l.bucket_width > 0.0,
            &k("bucket_width"),
            "boom arm sizes and bucket width must be positive",
        )?;
        need(
            l.bucket_profile.len() >= 3,
            &k("bucket_profile"),
            "needs at least 3 vertices",
        )?;
        need(
            l.tooth_thickness > 0.0,
            &k("tooth_thickness"),
            "must be positive",
        )?;
        check_box(&l.front_frame, &k("front_frame"))?;
        check_box(&l.rear_frame, &k("rear_frame"))?;
        need(
            l.q1_range[0] < l.q1_range[1] && l.q2_range[0] < l.q2_range[1],
            &k("q1_range"),
            "joint ranges must be [low, high] with low < high",
        )?;
        need(
            l.joint().iter().all(|v| v.is_finite()),
            &k("articulation_joint"),
            "must be finite",
        )?;

        let t = &self.truck;
        need(
            !t.parts.is_empty(),
            &KeyPath::dotted("truck.parts"),
            "must not be empty",
        )?;
        for (i, p) in t.parts.iter().enumerate() {
            check_box(
                &BoxConfig {
                    min: p.min,
                    max: p.max,
                },
                &KeyPath::dotted("truck.parts").index(i),
            )?;
        }
        if let Some(v) = &t.variation {
            let at = KeyPath::dotted("truck.variation");
            within(v.raise, -0.5, 1.0, &at.key("raise"), " m")?;
            need(
                v.scale
                    .iter()
                    .all(|s| s.is_finite() && (0.5..=2.0).contains(s)),
                &at.key("scale"),
                "each factor in [0.5, 2]",
            )?;
            within(v.side_walls_out, -0.5, 0.5, &at.key("side_walls_out"), " m")?;
            within(
                v.front_wall_shift,
                -1.0,
                1.0,
                &at.key("front_wall_shift"),
                " m",
            )?;
            within(v.tail_shift, -1.0, 1.0, &at.key("tail_shift"), " m")?;
            within(v.wall_height, -0.5, 1.0, &at.key("wall_height"), " m")?;
        }
        if let Some(p) = &t.payload {
            let at = KeyPath::dotted("truck.payload");
            within(p.fill, 0.0, 3.0, &at.key("fill"), " m")?;
            within(p.heap, 0.0, 3.0, &at.key("heap"), " m")?;
            within(p.roughness, 0.0, 0.5, &at.key("roughness"), " m")?;
        }
        if let Some(src) = &self.truck_pose_source {
            let at = KeyPath::dotted("truck_pose_source");
            within(src.delay_s, 0.0, 5.0, &at.key("delay_s"), " s")?;
            within(
                src.position_noise,
                0.0,
                5.0,
                &at.key("position_noise"),
                " m",
            )?;
            within(src.yaw_noise, 0.0, 1.0, &at.key("yaw_noise"), " rad")?;
            need(
                src.position_bias
                    .iter()
                    .all(|b| b.is_finite() && b.abs() <= 5.0),
                &at.key("position_bias"),
                "each in [-5, 5] m",
            )?;
            within(src.yaw_bias, -1.0, 1.0, &at.key("yaw_bias"), " rad")?;
        }

        let sensors = self.sensors()?;
        for (i, d) in sensors.iter().enumerate() {
            let at = if i == 0 {
                KeyPath::dotted("lidar")
            } else {
                KeyPath::default().key("lidars").index(i - 1)
            };
            check_lidar(d, &at, &self.lhd)?;
            if let Some(j) = sensors[..i].iter().position(|o| o.id == d.id) {
                return Err(SimError::ConfigValue {
                    key: at.key("id"),
                    message: format!("`{}` is already the id of sensor {j}", d.id),
                });
            }
        }

        let i = &self.inclinometers;
        within(
            i.rate_hz,
            1e-9,
            10_000.0,
            &KeyPath::dotted("inclinometers.rate_hz"),
            " Hz",
        )?;
        for (name, c) in [
            ("boom", &i.boom),
            ("bucket", &i.bucket),
            ("chassis_pitch", &i.chassis_pitch),
            ("chassis_roll", &i.chassis_roll),
        ] {
            let at = KeyPath::dotted("inclinometers").key(name);
            need(
                c.noise_std >= 0.0,
                &at.key("noise_std"),
                "must not be negative",
            )?;
            need(c.quantum >= 0.0, &at.key("quantum"), "must not be negative")?;
            need(c.bias.is_finite(), &at.key("bias"), "must be finite")?;
            within(c.time_constant, 0.0, 10.0, &at.key("time_constant"), " s")?;
        }
        Ok(())
    }
}
