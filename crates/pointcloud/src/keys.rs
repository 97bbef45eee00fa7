//! Integer grid cells of a cloud, dense `u64` keys and a stable radix sort over them. Shared by
//! the voxel grid and DBSCAN's neighbour grid.

use crate::Point;

/// Bits per axis of a packed key: at most 2^21 cells along each axis of one cloud's extent.
pub(crate) const AXIS_BITS: u32 = 21;
/// Cells per axis a packed key can hold.
pub(crate) const AXIS_CELLS: i64 = 1 << AXIS_BITS;

/// `floor(p / cell)` per axis, or `None` when it is not a finite number that fits an `i64`
/// with room to spare (far points with tiny cells).
#[inline]
pub(crate) fn cell_of(p: &Point, cell: f64) -> Option<[i64; 3]> {
    let mut out = [0i64; 3];
    for k in 0..3 {
        out[k] = floor_i64(p[k] as f64 / cell)?;
    }
    Some(out)
}

/// `floor(x)` as an `i64`, or `None` for NaN or beyond +-4.6e18 (room for neighbour offsets and
/// differences without overflow). Inline truncation: `f64::floor` is a libm call on baseline
/// x86-64 (no SSE4.1), which dominated the voxel grid's time.
#[inline]
pub(crate) fn floor_i64(x: f64) -> Option<i64> {
    if x.is_nan() || x.abs() >= 4.6e18 {
        return None;
    }
    let t = x as i64;
    Some(if (t as f64) > x { t - 1 } else { t })
}

/// The cells of a cloud, relative to their minimum, ready to pack.
#[derive(Debug)]
pub(crate) struct Cells {
    /// Cell of every point, relative to `min`.
    pub rel: Vec<[u32; 3]>,
    /// Minimum absolute cell index per axis.
    pub min: [i64; 3],
    /// Number of cells spanned per axis (`max - min + 1`), each `<= AXIS_CELLS`.
    pub extent: [i64; 3],
}

/// Why points could not be put on a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum CellsError {
    /// Point `index` has a cell index that is not finite or does not fit an `i64`.
    NotRepresentable { index: usize },
    /// The cloud spans `cells` cells along `axis`, more than a packed key holds.
    ExtentTooLarge { axis: usize, cells: i128 },
}

/// Cell of every point, with overflow and extent checks.
pub(crate) fn cells(points: &[Point], cell: f64) -> Result<Cells, CellsError> {
    let mut abs = Vec::with_capacity(points.len());
    let mut min = [i64::MAX; 3];
    let mut max = [i64::MIN; 3];
    for (index, p) in points.iter().enumerate() {
        let c = cell_of(p, cell).ok_or(CellsError::NotRepresentable { index })?;
        for k in 0..3 {
            min[k] = min[k].min(c[k]);
            max[k] = max[k].max(c[k]);
        }
        abs.push(c);
    }
    if points.is_empty() {
        return Ok(Cells {
            rel: Vec::new(),
            min: [0; 3],
            extent: [0; 3],
        });
    }
    let mut extent = [0i64; 3];
    for k in 0..3 {
        let cells = max[k] as i128 - min[k] as i128 + 1;
        if cells > AXIS_CELLS as i128 {
            return Err(CellsError::ExtentTooLarge { axis: k, cells });
        }
        extent[k] = cells as i64;
    }
    let rel = abs
        .iter()
        .map(|c| {
            [
                (c[0] - min[0]) as u32,
                (c[1] - min[1]) as u32,
                (c[2] - min[2]) as u32,
            ]
        })
        .collect();
    Ok(Cells { rel, min, extent })
}

/// Bits needed to hold values `0..extent`.
fn bits_for(extent: i64) -> u32 {
    64 - ((extent.max(1) - 1) as u64).leading_zeros()
}

impl Cells {
    /// A dense key for a relative cell: as few bits as the extents need, same order as [`pack`].
    #[inline]
    pub fn dense_key(&self, c: [u32; 3]) -> u64 {
        let by = bits_for(self.extent[1]);
        let bz = bits_for(self.extent[2]);
        ((c[0] as u64) << (by + bz)) | ((c[1] as u64) << bz) | c[2] as u64
    }

    /// Total bits of [`Cells::dense_key`].
    pub fn dense_bits(&self) -> u32 {
        self.extent.iter().map(|&e| bits_for(e)).sum()
    }
}

/// Stable LSD radix sort of `0..keys.len()` by `keys` (each `< 2^bits`), 11 bits per pass.
pub(crate) fn radix_order(keys: &[u64], bits: u32) -> Vec<u32> {
    const DIGIT: u32 = 11;
    let n = keys.len();
    let mut cur: Vec<(u64, u32)> = keys
        .iter()
        .enumerate()
        .map(|(i, &k)| (k, i as u32))
        .collect();
    let mut tmp = vec![(0u64, 0u32); n];
    let mut shift = 0;
    while shift < bits {
        let mut count = vec![0usize; 1 << DIGIT];
        for &(k, _) in &cur {
            count[((k >> shift) as usize) & ((1 << DIGIT) - 1)] += 1;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let v = *c;
            *c = sum;
            sum += v;
        }
        for &e in &cur {
            let d = ((e.0 >> shift) as usize) & ((1 << DIGIT) - 1);
            tmp[count[d]] = e;
            count[d] += 1;
        }
        std::mem::swap(&mut cur, &mut tmp);
        shift += DIGIT;
    }
    cur.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_matches_std() {
        for x in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.7,
            3.0,
            1e15 + 0.5,
            -1e15 - 0.5,
            4.5e18,
            -4.5e18,
        ] {
            assert_eq!(floor_i64(x), Some(x.floor() as i64), "{x}");
        }
        assert_eq!(floor_i64(f64::NAN), None);
        assert_eq!(floor_i64(5e18), None);
        assert_eq!(floor_i64(f64::NEG_INFINITY), None);
    }

    #[test]
    fn radix_order_is_a_stable_sort() {
        let keys = [5u64, 1, 5, 0, 4095, 1, 2048];
        assert_eq!(radix_order(&keys, 12), vec![3, 1, 5, 0, 2, 6, 4]);
        assert_eq!(radix_order(&[], 0), Vec::<u32>::new());
        assert_eq!(radix_order(&[0, 0], 0), vec![0, 1]);
    }

    #[test]
    fn cells_reject_overflow_and_huge_extents() {
        assert_eq!(
            cells(&[[1e30, 0.0, 0.0]], 1e-6).unwrap_err(),
            CellsError::NotRepresentable { index: 0 }
        );
        assert!(matches!(
            cells(&[[0.0, 0.0, 0.0], [0.0, 1000.0, 0.0]], 1e-4).unwrap_err(),
            CellsError::ExtentTooLarge { axis: 1, .. }
        ));
        let c = cells(&[[-0.05, 0.0, 0.25], [0.15, 0.0, 0.0]], 0.1).unwrap();
        assert_eq!(c.min, [-1, 0, 0]);
        assert_eq!(c.extent, [3, 1, 3]);
        assert_eq!(c.rel, vec![[0, 0, 2], [2, 0, 0]]);
    }
}
