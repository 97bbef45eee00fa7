//! Integer grid cells packed into one `u64` key, and a small open-addressing map from keys to
//! dense ids. Shared by the voxel grid and DBSCAN's neighbour grid.

use crate::Point;

/// Bits per axis of a packed key: at most 2^21 cells along each axis of one cloud's extent.
pub(crate) const AXIS_BITS: u32 = 21;
/// Cells per axis a packed key can hold.
pub(crate) const AXIS_CELLS: i64 = 1 << AXIS_BITS;
const EMPTY: u64 = u64::MAX;

/// `floor(p / cell)` per axis, or `None` when it is not a finite number that fits an `i64`
/// with room to spare (far points with tiny cells).
#[inline]
pub(crate) fn cell_of(p: &Point, cell: f64) -> Option<[i64; 3]> {
    let mut out = [0i64; 3];
    for k in 0..3 {
        let f = (p[k] as f64 / cell).floor();
        // 2^62: leaves room for +-1 neighbour offsets and for max - min without overflow.
        if f.is_nan() || f.abs() >= 4.6e18 {
            return None;
        }
        out[k] = f as i64;
    }
    Some(out)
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

/// Packs relative cell indices (each `< 2^21`) into one key; keys sort x-major, then y, then z.
#[inline]
pub(crate) fn pack(c: [u32; 3]) -> u64 {
    ((c[0] as u64) << (2 * AXIS_BITS)) | ((c[1] as u64) << AXIS_BITS) | c[2] as u64
}

/// Open-addressing hash map from packed keys to dense ids `0..len`, in insertion order.
#[derive(Debug)]
pub(crate) struct KeyMap {
    keys: Vec<u64>,
    ids: Vec<u32>,
    mask: usize,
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
            len: 0,
        }
    }

    #[inline]
    fn slot(&self, key: u64) -> usize {
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 20) as usize & self.mask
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

    /// The id of `key`, if present.
    #[inline]
    pub fn get(&self, key: u64) -> Option<u32> {
        let mut s = self.slot(key);
        loop {
            let k = self.keys[s];
            if k == key {
                return Some(self.ids[s]);
            }
            if k == EMPTY {
                return None;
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

    /// Bytes held by the table.
    pub fn heap_bytes(&self) -> usize {
        self.keys.capacity() * 8 + self.ids.capacity() * 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_assigns_dense_ids_and_grows() {
        let mut m = KeyMap::with_capacity(1);
        for k in 0..1000u64 {
            assert_eq!(m.get_or_insert(k * 7919), (k as u32, true));
        }
        for k in 0..1000u64 {
            assert_eq!(m.get_or_insert(k * 7919), (k as u32, false));
            assert_eq!(m.get(k * 7919), Some(k as u32));
        }
        assert_eq!(m.get(3), None);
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
