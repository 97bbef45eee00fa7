//! Seeded, repeatable randomness: a hash for deriving RNG seeds and smooth value noise for rock.

/// SplitMix64 finaliser: a good 64-bit mixing function.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a sequence of words (order matters).
pub(crate) fn hash(words: &[u64]) -> u64 {
    words
        .iter()
        .fold(0x6a09_e667_f3bc_c909_u64, |h, &w| mix64(h ^ mix64(w)))
}

/// A uniform value in [-1, 1] for a lattice point.
fn lattice(seed: u64, ix: i64, iy: i64) -> f64 {
    let h = hash(&[seed, ix as u64, iy as u64]);
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Smooth 2-D value noise in [-1, 1] with unit lattice spacing.
fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let v00 = lattice(seed, ix, iy);
    let v10 = lattice(seed, ix + 1, iy);
    let v01 = lattice(seed, ix, iy + 1);
    let v11 = lattice(seed, ix + 1, iy + 1);
    let a = v00 + (v10 - v00) * tx;
    let b = v01 + (v11 - v01) * tx;
    a + (b - a) * ty
}

/// Fractal (3-octave) value noise in [-1, 1]: the longest wavelength is `wavelength`, each octave
/// halves the wavelength and the amplitude.
pub(crate) fn rock_noise(seed: u64, wavelength: f64, u: f64, v: f64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut f = 1.0 / wavelength;
    for octave in 0..3u64 {
        sum += amp * value_noise(hash(&[seed, octave]), u * f, v * f);
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rock_noise_is_bounded_repeatable_and_seed_dependent() {
        let mut differs = false;
        for i in 0..1000 {
            let (u, v) = (i as f64 * 0.137, i as f64 * 0.071 - 20.0);
            let a = rock_noise(3, 1.0, u, v);
            assert!((-1.0..=1.0).contains(&a));
            assert_eq!(a, rock_noise(3, 1.0, u, v));
            differs |= a != rock_noise(4, 1.0, u, v);
        }
        assert!(differs);
    }

    #[test]
    fn rock_noise_is_continuous() {
        let a = rock_noise(1, 1.0, 0.5, 0.5);
        let b = rock_noise(1, 1.0, 0.5 + 1e-6, 0.5);
        assert!((a - b).abs() < 1e-4);
    }
}
