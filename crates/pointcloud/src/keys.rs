//! Integer grid cells of a cloud, dense `u64` keys and a stable radix sort over them. Shared by
//! the voxel grid and DBSCAN's neighbour grid.

use crate::Point;

/// Bits per axis of a packed key: at most 2^21 cells along each axis of one cloud's extent.
pub(crate) const AXIS_BITS: u32 = 21;
/// Cells per axis a packed key can hold.
pub(crate) const AXIS_CELLS: i64 = 1 << AXIS_BITS;

/// `floor(p / cell)` per axis, or `None` when it is not a finite number that fits an `i64`
/// with room to spare (far points with tiny cells). `inv` is `1 / cell`: the quotient is taken by
/// multiplication and recomputed by division only when it lies within rounding distance of an
/// integer, so the result is exactly `floor(p / cell)` of the division.
#[inline]
pub(crate) fn cell_of(p: &Point, cell: f64, inv: f64) -> Option<[i64; 3]> {
    let mut out = [0i64; 3];
    for k in 0..3 {
        let x = p[k] as f64;
        let q = x * inv;
        let f = q.floor_fast();
        // |q - x / cell| is a few ulps of q; only a quotient that close to an integer can floor
        // differently.
        let tol = 1e-9 * q.abs().max(1.0);
        out[k] = if q - f < tol || f + 1.0 - q < tol {
            floor_i64(x / cell)?
        } else {
            floor_i64(q)?
        };
    }
    Some(out)
}

/// `floor` without the libm call (inputs beyond `i64` come back unchanged, and are then rejected
/// by [`floor_i64`]).
trait FloorFast {
    fn floor_fast(self) -> f64;
}

impl FloorFast for f64 {
    #[inline]
    fn floor_fast(self) -> f64 {
        if self.is_nan() || self.abs() >= 4.6e18 {
            return self;
        }
        let t = self as i64 as f64;
        if t > self { t - 1.0 } else { t }
    }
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

/// The cells of a cloud and their extent.
#[derive(Debug)]
pub(crate) struct Cells {
    /// Absolute cell of every point (`floor(p / cell)`).
    pub abs: Vec<[i64; 3]>,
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
    let inv = 1.0 / cell;
    let mut abs = Vec::with_capacity(points.len());
    let mut min = [i64::MAX; 3];
    let mut max = [i64::MIN; 3];
    for (index, p) in points.iter().enumerate() {
        let c = cell_of(p, cell, inv).ok_or(CellsError::NotRepresentable { index })?;
        for k in 0..3 {
            min[k] = min[k].min(c[k]);
            max[k] = max[k].max(c[k]);
        }
        abs.push(c);
    }
    if points.is_empty() {
        return Ok(Cells {
            abs,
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
    Ok(Cells { abs, min, extent })
}

/// Bits needed to hold values `0..extent`.
fn bits_for(extent: i64) -> u32 {
    64 - ((extent.max(1) - 1) as u64).leading_zeros()
}

impl Cells {
    /// The cell of point `i` relative to the minimum (each `< 2^21`).
    #[inline]
    pub fn rel(&self, i: usize) -> [u32; 3] {
        let a = self.abs[i];
        [
            (a[0] - self.min[0]) as u32,
            (a[1] - self.min[1]) as u32,
            (a[2] - self.min[2]) as u32,
        ]
    }

    /// A dense key for a relative cell: as few bits as the extents need, x-major order.
    #[inline]
    pub fn dense_key(&self, c: [u32; 3]) -> u64 {
        let by = bits_for(self.extent[1]);
        let bz = bits_for(self.extent[2]);
        ((c[0] as u64) << (by + bz)) | ((c[1] as u64) << bz) | c[2] as u64
    }
}

/// Stable LSD radix sort of `0..keys.len()` by `keys` (each `< 2^bits`). When the key and the
/// index fit one `u64` together, one sort of `key << index_bits | index` (8-byte elements);
/// otherwise of `(key, index)` pairs, in as few passes of at most 12 bits as the key needs.
pub(crate) fn radix_order(keys: &[u64], bits: u32) -> Vec<u32> {
    let n = keys.len();
    let idx_bits = 64 - (n as u64).leading_zeros();
    if bits + idx_bits <= 64 {
        let mut packed: Vec<u64> = keys
            .iter()
            .enumerate()
            .map(|(i, &k)| (k << idx_bits) | i as u64)
            .collect();
        radix_sort_bits(&mut packed, idx_bits, idx_bits + bits);
        let mask = (1u64 << idx_bits) - 1;
        return packed.iter().map(|&k| (k & mask) as u32).collect();
    }
    let passes = bits.div_ceil(12).max(1);
    let digit = bits.div_ceil(passes).max(1);
    let mut cur: Vec<(u64, u32)> = keys
        .iter()
        .enumerate()
        .map(|(i, &k)| (k, i as u32))
        .collect();
    let mut tmp = vec![(0u64, 0u32); n];
    let mut shift = 0;
    while shift < bits {
        let mut count = vec![0usize; 1 << digit];
        for &(k, _) in &cur {
            count[((k >> shift) as usize) & ((1 << digit) - 1)] += 1;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let v = *c;
            *c = sum;
            sum += v;
        }
        for &e in &cur {
            let d = ((e.0 >> shift) as usize) & ((1 << digit) - 1);
            tmp[count[d]] = e;
            count[d] += 1;
        }
        std::mem::swap(&mut cur, &mut tmp);
        shift += digit;
    }
    cur.into_iter().map(|(_, i)| i).collect()
}

/// Stable LSD radix sort of `v` by bits `lo..hi`, in as few passes of at most 11 bits as that
/// takes (two for the default frame's 22 key bits).
pub(crate) fn radix_sort_bits(v: &mut Vec<u64>, lo: u32, hi: u32) {
    let bits = hi.saturating_sub(lo);
    let passes = bits.div_ceil(11).max(1);
    let digit = bits.div_ceil(passes).max(1);
    let mask = (1u64 << digit) - 1;
    let mut tmp = vec![0u64; v.len()];
    let mut count = vec![0usize; (1 << digit) + 1];
    let mut shift = lo;
    while shift < hi {
        count.fill(0);
        for &x in v.iter() {
            count[((x >> shift) & mask) as usize + 1] += 1;
        }
        for d in 0..(1 << digit) {
            count[d + 1] += count[d];
        }
        for &x in v.iter() {
            let d = ((x >> shift) & mask) as usize;
            tmp[count[d]] = x;
            count[d] += 1;
        }
        std::mem::swap(v, &mut tmp);
        shift += digit;
    }
}

const EMPTY: u64 = u64::MAX;

/// Open-addressing hash map from packed keys to dense ids `0..len`, in insertion order.
#[derive(Debug)]
pub(crate) struct KeyMap {
    keys: Vec<u64>,
    ids: Vec<u32>,
    mask: usize,
    shift: u32,
    len: usize,
}

impl KeyMap {
    /// A map that holds `expected` keys without growing.
    pub fn with_capacity(expected: usize) -> Self {
        let cap = (expected.max(8) * 2).next_power_of_two();
        KeyMap {
            keys: vec![EMPTY; cap],
            ids: vec![0; cap],
            mask: cap - 1,
            shift: 64 - cap.trailing_zeros(),
            len: 0,
        }
    }

    #[inline]
    fn slot(&self, key: u64) -> usize {
        // Fibonacci hashing: the top bits of the product depend on every bit of the key.
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize
    }

    /// The id of `key`, inserting it with the next id when new. Returns `(id, inserted)`.
    #[inline]
    pub fn get_or_insert(&mut self, key: u64) -> (u32, bool) {
        if 2 * (self.len + 1) > self.keys.len() {
            self.grow();
        }
        let mut s = self.slot(key);
        loop {
            let k = self.keys[s];
            if k == key {
                return (self.ids[s], false);
            }
            if k == EMPTY {
                self.keys[s] = key;
                let id = self.len as u32;
                self.ids[s] = id;
                self.len += 1;
                return (id, true);
            }
            s = (s + 1) & self.mask;
        }
    }

    fn grow(&mut self) {
        let old_keys = std::mem::take(&mut self.keys);
        let old_ids = std::mem::take(&mut self.ids);
        let cap = old_keys.len() * 2;
        self.keys = vec![EMPTY; cap];
        self.ids = vec![0; cap];
        self.mask = cap - 1;
        self.shift = 64 - cap.trailing_zeros();
        for (k, id) in old_keys.into_iter().zip(old_ids) {
            if k != EMPTY {
                let mut s = self.slot(k);
                while self.keys[s] != EMPTY {
                    s = (s + 1) & self.mask;
                }
                self.keys[s] = k;
                self.ids[s] = id;
            }
        }
    }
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
    fn map_assigns_dense_ids_and_grows() {
        let mut m = KeyMap::with_capacity(1);
        for k in 0..1000u64 {
            assert_eq!(m.get_or_insert(k << 42), (k as u32, true));
        }
        for k in 0..1000u64 {
            assert_eq!(m.get_or_insert(k << 42), (k as u32, false));
        }
    }

    #[test]
    fn radix_order_is_a_stable_sort() {
        let keys = [5u64, 1, 5, 0, 4095, 1, 2048];
        assert_eq!(radix_order(&keys, 12), vec![3, 1, 5, 0, 2, 6, 4]);
        assert_eq!(radix_order(&[], 0), Vec::<u32>::new());
        assert_eq!(radix_order(&[0, 0], 0), vec![0, 1]);
        // Keys too wide to share a u64 with the index take the pair sort.
        let wide = [u64::MAX >> 1, 3, u64::MAX >> 1, 0];
        assert_eq!(radix_order(&wide, 63), vec![3, 1, 0, 2]);
        // Both paths agree on random keys.
        let mut s = 7u64;
        let keys: Vec<u64> = (0..5000)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                (s >> 40) & 0x3ff
            })
            .collect();
        let mut want: Vec<u32> = (0..keys.len() as u32).collect();
        want.sort_by_key(|&i| keys[i as usize]);
        assert_eq!(radix_order(&keys, 10), want);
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
        assert_eq!((c.rel(0), c.rel(1)), ([0, 0, 2], [2, 0, 0]));
    }
}
