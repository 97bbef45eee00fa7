//! The rock surface's displacement from the nominal section: fractal roughness, the blocks of
//! blasted rock, and smooth stretches of shotcrete.

use crate::config::{BlockyConfig, SceneConfig, ShotcreteConfig};
use crate::noise::{hash, rock_noise};

/// Displacement of the walls and roof along their outward (into the rock) normal.
#[derive(Clone, Debug)]
pub(crate) struct Rock {
    roughness: f64,
    wavelength: f64,
    wall_seed: u64,
    blocky: Option<(BlockyConfig, u64)>,
    shotcrete: Option<ShotcreteConfig>,
}

/// A uniform value in [0, 1) from a hash.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

impl Rock {
    pub(crate) fn new(c: &SceneConfig) -> Self {
        Self {
            roughness: c.roughness,
            wavelength: c.roughness_wavelength,
            wall_seed: hash(&[c.seed, 1]),
            blocky: c
                .blocky
                .filter(|b| b.step_height > 0.0 || b.facet_slope > 0.0)
                .map(|b| (b, hash(&[c.seed, 4]))),
            shotcrete: c.shotcrete.clone().filter(|s| !s.zones.is_empty()),
        }
    }

    /// Displacement (m, positive into the rock) at station `s`, perimeter coordinate `arc`, on the
    /// walls (`roof = false`) or the roof.
    pub(crate) fn displacement(&self, s: f64, arc: f64, roof: bool) -> f64 {
        let rough = self.roughness * rock_noise(self.wall_seed, self.wavelength, s, arc);
        if self.blocky.is_none() && self.shotcrete.is_none() {
            // Exactly the displacement of the smooth-noise rock (the default world).
            return rough;
        }
        let blocks = match &self.blocky {
            Some((b, seed)) if b.roof || !roof => blocky(b, *seed, s, arc),
            _ => 0.0,
        };
        let rock = rough + blocks;
        match &self.shotcrete {
            Some(sc) => {
                let w = sprayed(sc, s);
                if w == 0.0 {
                    rock
                } else {
                    let smooth =
                        sc.roughness * rock_noise(self.wall_seed ^ 0x5bc7, self.wavelength, s, arc);
                    (1.0 - w) * rock + w * smooth
                }
            }
            None => rock,
        }
    }
}

/// How much of the surface at station `s` is shotcrete (0 = bare rock, 1 = sprayed).
pub(crate) fn sprayed(sc: &ShotcreteConfig, s: f64) -> f64 {
    let ss = |e0: f64, e1: f64, x: f64| {
        if e1 <= e0 {
            return if x >= e1 { 1.0 } else { 0.0 };
        }
        let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    sc.zones
        .iter()
        .map(|&[a, b]| ss(a - sc.blend, a, s) * (1.0 - ss(b, b + sc.blend, s)))
        .fold(0.0, f64::max)
}

/// The blocks: a Voronoi tessellation of the surface (station, perimeter) around jittered lattice
/// points `block_size` apart; each block a plane offset by U(-step/2, step/2) with a slope up to
/// `facet_slope` in each direction. Neighbouring blocks step against each other by up to
/// `step_height` (plus the slopes' share).
pub(crate) fn blocky(b: &BlockyConfig, seed: u64, s: f64, arc: f64) -> f64 {
    let size = b.block_size;
    let (u, v) = (s / size, arc / size);
    let (iu, iv) = (u.floor() as i64, v.floor() as i64);
    let mut best = (f64::INFINITY, 0i64, 0i64, 0.0, 0.0);
    for du in -1..=1 {
        for dv in -1..=1 {
            let (cu, cv) = (iu + du, iv + dv);
            let h = hash(&[seed, cu as u64, cv as u64]);
            // Jitter of the site within its cell: blocks of 0.6 to 1.4 x size.
            let pu = cu as f64 + 0.5 + 0.8 * (unit(hash(&[h, 1])) - 0.5);
            let pv = cv as f64 + 0.5 + 0.8 * (unit(hash(&[h, 2])) - 0.5);
            let d2 = (u - pu).powi(2) + (v - pv).powi(2);
            if d2 < best.0 {
                best = (d2, cu, cv, pu, pv);
            }
        }
    }
    let (_, cu, cv, pu, pv) = best;
    let h = hash(&[seed, cu as u64, cv as u64]);
    let offset = b.step_height * (unit(hash(&[h, 3])) - 0.5);
    let gs = b.facet_slope * (2.0 * unit(hash(&[h, 4])) - 1.0);
    let ga = b.facet_slope * (2.0 * unit(hash(&[h, 5])) - 1.0);
    offset + gs * (s - pu * size) + ga * (arc - pv * size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_flat_inside_and_step_at_their_edges_by_at_most_the_step() {
        let b = BlockyConfig {
            step_height: 0.2,
            block_size: 0.6,
            facet_slope: 0.0,
            roof: true,
        };
        let mut steps = Vec::new();
        let h = 0.01;
        for i in 0..4000 {
            let s = i as f64 * h;
            let a = blocky(&b, 3, s, 1.3);
            let c = blocky(&b, 3, s + h, 1.3);
            assert!(a.abs() <= 0.1 + 1e-12);
            if a != c {
                steps.push((a - c).abs());
            }
        }
        // Over 40 m at 0.6 m blocks: dozens of edges, none higher than the step, some near it.
        assert!(steps.len() > 30, "{} edges", steps.len());
        assert!(steps.iter().all(|&d| d <= 0.2 + 1e-12));
        assert!(steps.iter().any(|&d| d > 0.16));
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!((0.04..0.1).contains(&mean), "mean step {mean}");
    }

    #[test]
    fn shotcrete_blends_in_and_out() {
        let sc = ShotcreteConfig {
            zones: vec![[2.0, 5.0]],
            roughness: 0.01,
            blend: 0.5,
        };
        assert_eq!(sprayed(&sc, 0.0), 0.0);
        assert_eq!(sprayed(&sc, 3.0), 1.0);
        assert!((sprayed(&sc, 1.75) - 0.5).abs() < 1e-12);
        assert_eq!(sprayed(&sc, 6.0), 0.0);
    }
}
