//! Time of one frame of the default scenario with each LiDAR factor on alone, and all together:
//! `cargo run -p lhd-sim --release --example frame_factors -- [N] [NAME]` (NAME: only that row)
use lhd_sim::config::{MultiBeamConfig, PatternKind, ReturnMode};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("N"))
        .unwrap_or(10);
    let base: SimConfig =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config"))
            .expect("config");
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string("config/scenarios/truck_loading.toml").expect("s"))
            .expect("s");
    let only = std::env::args().nth(2);
    type Edit = fn(&mut SimConfig);
    let edits: [(&str, Edit); 8] = [
        ("default", |_| {}),
        ("blocky", |c| {
            let b = c.scene.blocky.as_mut().unwrap();
            b.step_height = 0.15;
            b.facet_slope = 0.05;
        }),
        ("slices", |c| {
            c.lidar.scan_time_s = 0.1;
        }),
        ("divergence", |c| c.lidar.beam_divergence_mrad = 3.0),
        ("dropout_range", |c| c.lidar.dropout_range_50 = 40.0),
        ("dual_dust", |c| {
            c.lidar.return_mode = ReturnMode::Dual;
            c.lidar.dust_density = 0.02;
        }),
        ("multibeam", |c| {
            c.lidar.pattern = PatternKind::Multibeam;
            c.lidar.multibeam = Some(MultiBeamConfig {
                preset: Some("ouster-os1-32".into()),
                ..Default::default()
            });
            c.lidar.azimuth_fov_deg = 360.0;
        }),
        ("all", |c| {
            let b = c.scene.blocky.as_mut().unwrap();
            b.step_height = 0.15;
            b.facet_slope = 0.05;
            c.lidar.scan_time_s = 0.1;
            c.lidar.beam_divergence_mrad = 3.0;
            c.lidar.dropout_range_50 = 40.0;
            c.lidar.return_mode = ReturnMode::Dual;
            c.lidar.dust_density = 0.02;
        }),
    ];
    for (name, edit) in edits {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let mut c = base.clone();
        edit(&mut c);
        let sim = Simulation::new(
            c.clone(),
            Scenario::new(file.clone(), c.scene.truck_pose).expect("s"),
            1,
        )
        .expect("sim");
        sim.lidar_frame(0.0);
        let t0 = std::time::Instant::now();
        let mut pts = 0;
        for k in 0..n {
            pts += sim
                .lidar_frame(k as f64 * 0.7 % sim.duration())
                .points
                .len();
        }
        println!(
            "{name:14} {:7.1} ms per frame, {} points",
            t0.elapsed().as_secs_f64() * 1e3 / n as f64,
            pts / n
        );
    }
}
