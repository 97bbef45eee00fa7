//! Every new factor of the simulator defaults to "off": the shipped `config/sim.toml` and the
//! existing scenarios give the same frames, inclinometer samples and truth, bit for bit, as before
//! the factors existed. The digests below were computed on main 65deeab (before issue 16).

use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

/// FNV-1a, 64 bits.
#[derive(Debug)]
struct Digest(u64);

impl Digest {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64(&mut self, v: f64) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
    fn point(&mut self, p: &nalgebra::Point3<f64>) {
        self.f64(p.x);
        self.f64(p.y);
        self.f64(p.z);
    }
}

fn sim(name: &str) -> Simulation {
    let config: SimConfig =
        toml::from_str(include_str!("../../../config/sim.toml")).expect("config/sim.toml");
    let path = format!(
        "{}/../../config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string(path).expect("scenario")).expect("scenario");
    let scenario = Scenario::new(file, config.scene.truck_pose).expect("scenario");
    Simulation::new(config, scenario, 1).expect("simulation")
}

/// Frames (points and labels), inclinometer samples and truth at a few instants.
fn digests(sim: &Simulation, times: &[f64]) -> (u64, u64, u64) {
    let (mut frames, mut angles, mut truth) = (Digest::new(), Digest::new(), Digest::new());
    for &t in times {
        let f = sim.lidar_frame(t);
        for (p, h) in f.points.iter().zip(&f.hits) {
            p.iter().for_each(|&c| frames.f32(c));
            frames.bytes(format!("{h:?}").as_bytes());
        }
        frames.bytes(&(f.rays as u64).to_le_bytes());
        frames.bytes(&(f.no_return as u64).to_le_bytes());
        frames.f64(f.stamp);
        let i = sim.inclination_index(t);
        for k in i - 3..=i {
            let s = sim.inclination_sample(k);
            for v in [s.stamp, s.boom, s.bucket, s.pitch, s.roll] {
                angles.f64(v);
            }
        }
        let tr = sim.truth(t);
        for c in [&tr.tunnel, &tr.truck_clearance] {
            truth.f64(c.distance);
            truth.point(&c.bucket_point);
            truth.point(&c.other_point);
            truth.bytes(c.part.as_bytes());
        }
        truth.point(&tr.tooth_tip_world);
        truth.point(&tr.tooth_tip_base);
        let m = tr.machine;
        for v in [
            m.x,
            m.y,
            m.yaw,
            m.pitch,
            m.roll,
            m.q1,
            m.q2,
            tr.truck.x,
            tr.truck.y,
            tr.truck.yaw,
        ] {
            truth.f64(v);
        }
        let p = sim.truck_pose_in_base(t);
        for v in p.to_homogeneous().iter() {
            truth.f64(*v);
        }
    }
    (frames.0, angles.0, truth.0)
}

#[test]
fn shipped_configuration_and_scenarios_are_bit_identical_to_before_the_new_factors() {
    let got = [
        digests(&sim("wall_left"), &[0.0, 6.3, 12.0]),
        digests(&sim("truck_loading"), &[2.5, 14.0, 19.7]),
    ];
    let want: [(u64, u64, u64); 2] = [
        (
            0xa2a7_2f2f_a740_5816,
            0xe547_3b82_0627_8f2b,
            0x730c_e0aa_5814_87e8,
        ),
        (
            0xfa21_03f4_7cfe_efe3,
            0x04e9_9911_c059_29e7,
            0xbf05_71a8_4796_6e6f,
        ),
    ];
    assert_eq!(got, want, "digests {got:#018x?}");
}
