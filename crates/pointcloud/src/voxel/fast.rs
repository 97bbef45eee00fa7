//! The voxel grid's fast path.
//!
//! Indices: every coordinate's quotient `q = x * fl32(1 / leaf)` in single precision, rounded to
//! the nearest integer by the `1.5 * 2^23` addition and floored from that, in a flat branch-free
//! loop over the coordinates that the compiler vectorises (4 lanes on baseline x86-64; no libm
//! `floor`, no saturating float-to-int conversion). `q` is within `2^-23 |q|` of the quotient
//! `x / leaf` of the definition (a little more: `fl32(1 / leaf)` and the product are each
//! rounded once), so the two floors can differ only when `q` lies within `2^-22 |q|` of an
//! integer (`2e-5` at 8.5 m with 0.1 m leaves); such coordinates (a zero quotient, and larger
//! than `4096` or non-finite ones) are flagged and take the exact division. A nonzero `q` below
//! 1 in magnitude has the sign of `x / leaf` even after underflow, so its floor (0 or -1) is
//! right. Indices in `[-2^20, 2^20)` pack into one 63-bit key with
//! 21 bits per axis; anything else (non-finite points, far points with tiny leaves) leaves the
//! fast path (`None`) for the general one, which reports the errors.
//!
//! Voxel ids: a two-level table. Blocks of 4 x 4 x 4 voxels are found through a hash map, looked
//! up only when the block changes from the previous point's; a block is a dense array of 64 ids.
//! LiDAR points arrive in scan order, so consecutive points hit the same block: the lookups stay
//! in the L1 cache and their branches are predictable (a last-key cache over a hash of voxels
//! mispredicts at every voxel change: runs of equal voxels average 2.4 points on the default
//! frame). The memory of the blocks is bounded by `n / 4 + 64` blocks (a sparser cloud goes to
//! the general path).
//!
//! Sums are accumulated per voxel in input order in `f64`, exactly as the reference does, so the
//! centroids are bit for bit the reference's. The voxels are then sorted by a radix sort of
//! their keys, packed densely over the voxels' extent.

use super::{VoxelError, VoxelGrid};
use crate::Point;
use crate::keys::{KeyMap, floor_i64, radix_order};

/// Offset making an index in `[-2^20, 2^20)` non-negative.
const OFFSET: i64 = 1 << 20;
/// Bits per axis in a key.
const BITS: u32 = 21;
const MASK: u64 = (1 << BITS) - 1;

/// Points per chunk of the vectorised floor.
const CHUNK: usize = 256;
/// `|q|` below this takes the single-precision floor.
const Q_LIMIT: f32 = 4096.0;
/// `q + MAGIC - MAGIC` is `q` rounded to the nearest integer for `|q| < 2^22`, and the low bits
/// of `q + MAGIC` hold that integer.
const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
/// The single-precision quotient `q = x * fl(1 / leaf)` is within `2^-23 (1 + 1e-6) |q|` of
/// the quotient `x / leaf` of the definition: only a quotient within `NEAR_REL |q|` of an
/// integer (strictly more than that bound) can floor differently.
const NEAR_REL: f32 = 1.0 / 4_194_304.0; // 2^-22

/// `floor(x * inv) + 2^20` for one coordinate (in `[1, 2^21)`), or `-1` when the quotient is
/// not finite, not below [`Q_LIMIT`], or within `NEAR_REL |q|` of an integer (zero included):
/// then the division decides.
/// Branch-free, so that a loop over coordinates vectorises.
#[inline(always)]
fn floor32(x: f32, inv: f32) -> i32 {
    let q = x * inv;
    let y = q + MAGIC;
    let r = y - MAGIC;
    // Both comparisons are false for NaN.
    // `q - r` is exact (|q| < 2^22, r the nearest integer), and so is `|q| * 2^-22`.
    let ok = (q.abs() < Q_LIMIT) & ((q - r).abs() > q.abs() * NEAR_REL);
    let n = (y.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    let f = n.wrapping_sub((q < r) as i32).wrapping_add(OFFSET as i32);
    if ok { f } else { -1 }
}

#[inline(always)]
fn key_of(i: [i64; 3]) -> u64 {
    ((i[0] as u64) << (2 * BITS)) | ((i[1] as u64) << BITS) | i[2] as u64
}

#[inline(always)]
fn index_of(key: u64) -> [i64; 3] {
    [
        ((key >> (2 * BITS)) & MASK) as i64 - OFFSET,
        ((key >> BITS) & MASK) as i64 - OFFSET,
        (key & MASK) as i64 - OFFSET,
    ]
}

/// `floor(p / leaf) + 2^20` per axis by division, or `None` when a floor leaves the fast path's
/// range (or is not finite).
#[cold]
fn index_by_division(p: &Point, leaf: f64) -> Option<[i64; 3]> {
    let mut i = [0i64; 3];
    for k in 0..3 {
        let f = floor_i64(p[k] as f64 / leaf)?;
        if !(-OFFSET..OFFSET).contains(&f) {
            return None;
        }
        i[k] = f + OFFSET;
    }
    Some(i)
}

/// The voxel grid, or `None` when the cloud needs the general path (empty, a non-finite point,
/// or a quotient `|p / leaf|` of `2^20 - 1` or more).
pub(super) fn voxel_grid(points: &[Point], leaf: f64) -> Option<Result<VoxelGrid, VoxelError>> {
    if points.is_empty() {
        return None;
    }
    // Voxel ids by a two-level table: blocks of 4 x 4 x 4 voxels found through a hash map
    // (looked up only when the block changes from the previous point's), each block a dense
    // array of 64 voxel ids (0 = empty, else id + 1). Neighbouring points hit the same block, so
    // the lookups stay in the L1 cache and their branches are predictable.
    let mut blocks = KeyMap::with_capacity(points.len() / 64 + 64);
    // Capacities for a LiDAR frame at the paper's leaf (about 10 points per voxel, 4 voxels per
    // block): no reallocation and copy while the voxels arrive, only address space reserved.
    let mut slots: Vec<u32> = Vec::with_capacity(points.len() / 32 * 64 + 64);
    let mut sums: Vec<[f64; 3]> = Vec::with_capacity(points.len() / 4 + 16);
    let mut counts: Vec<u32> = Vec::with_capacity(points.len() / 4 + 16);
    let mut keys: Vec<u64> = Vec::with_capacity(points.len() / 4 + 16);
    let mut voxel_of_point: Vec<u32> = Vec::with_capacity(points.len());
    let mut cur_block = u64::MAX; // never a block key
    let mut base = 0usize;
    // More blocks than this (a sparse cloud) would cost more memory than the general path.
    let max_blocks = points.len() / 4 + 64;
    let inv32 = (1.0 / leaf) as f32;
    let mut idx = [0i32; 3 * CHUNK];
    for (chunk, pts) in points
        .as_flattened()
        .chunks(3 * CHUNK)
        .zip(points.chunks(CHUNK))
    {
        // Every coordinate's floor at once (a flat loop the compiler vectorises).
        for (o, &x) in idx.iter_mut().zip(chunk) {
            *o = floor32(x, inv32);
        }
        for (p, c) in pts.iter().zip(idx.chunks_exact(3)) {
            let mut i = [c[0] as i64, c[1] as i64, c[2] as i64];
            if (c[0] | c[1] | c[2]) < 0 {
                i = index_by_division(p, leaf)?;
            }
            let block = key_of([i[0] >> 2, i[1] >> 2, i[2] >> 2]);
            if block != cur_block {
                let (b, new) = blocks.get_or_insert(block);
                if new {
                    if b as usize >= max_blocks {
                        return None;
                    }
                    slots.resize(slots.len() + 64, 0);
                }
                base = b as usize * 64;
                cur_block = block;
            }
            let slot =
                base + ((i[0] as usize & 3) << 4 | (i[1] as usize & 3) << 2 | (i[2] as usize & 3));
            let mut id = slots[slot];
            if id == 0 {
                sums.push([0.0; 3]);
                counts.push(0);
                keys.push(key_of(i));
                id = sums.len() as u32;
                slots[slot] = id;
            }
            let v = id as usize - 1;
            let s = &mut sums[v];
            s[0] += p[0] as f64;
            s[1] += p[1] as f64;
            s[2] += p[2] as f64;
            counts[v] += 1;
            voxel_of_point.push(v as u32);
        }
    }
    drop(slots);

    // Dense keys over the voxels' extent, for a short radix sort.
    let mut lo = [u64::MAX; 3];
    let mut hi = [0u64; 3];
    for &k in &keys {
        for (a, shift) in [2 * BITS, BITS, 0].into_iter().enumerate() {
            let f = (k >> shift) & MASK;
            lo[a] = lo[a].min(f);
            hi[a] = hi[a].max(f);
        }
    }
    let bits = |a: usize| 64 - (hi[a] - lo[a]).leading_zeros();
    let (bx, by, bz) = (bits(0), bits(1), bits(2));
    let dense: Vec<u64> = keys
        .iter()
        .map(|&k| {
            ((((k >> (2 * BITS)) & MASK) - lo[0]) << (by + bz))
                | ((((k >> BITS) & MASK) - lo[1]) << bz)
                | ((k & MASK) - lo[2])
        })
        .collect();
    let order = radix_order(&dense, bx + by + bz);
    let mut rank = vec![0u32; order.len()];
    let mut grid = VoxelGrid {
        leaf,
        centroids: Vec::with_capacity(order.len()),
        indices: Vec::with_capacity(order.len()),
        counts: Vec::with_capacity(order.len()),
        voxel_of_point,
    };
    for (r, &id) in order.iter().enumerate() {
        let id = id as usize;
        rank[id] = r as u32;
        let (s, n) = (sums[id], counts[id]);
        let nf = n as f64;
        grid.centroids
            .push([(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32]);
        grid.counts.push(n);
        grid.indices.push(index_of(keys[id]));
    }
    for v in &mut grid.voxel_of_point {
        *v = rank[*v as usize];
    }
    Some(Ok(grid))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The single-precision floor is either flagged or exactly the division's floor, on the
    /// coordinates where they are most likely to differ: the f32 neighbours of every voxel
    /// boundary `m * leaf` up to the fast path's limit.
    #[test]
    fn floor32_is_exact_or_flagged_next_to_every_boundary() {
        let mut flagged = 0usize;
        let mut checked = 0usize;
        for leaf in [
            0.1f64,
            0.05,
            0.3,
            0.0137,
            1.0 / 3.0,
            0.125,
            0.07,
            0.173,
            0.0911,
        ] {
            let inv = (1.0 / leaf) as f32;
            for m in (-4100i64..4100).step_by(7) {
                let mut x = (m as f64 * leaf) as f32;
                for _ in 0..40 {
                    x = x.next_down();
                }
                for _ in 0..80 {
                    let got = floor32(x, inv);
                    checked += 1;
                    if got < 0 {
                        flagged += 1;
                    } else {
                        let want = floor_i64(x as f64 / leaf).unwrap() + OFFSET;
                        assert_eq!(got as i64, want, "x {x} leaf {leaf}");
                    }
                    x = x.next_up();
                }
            }
        }
        // Some points next to a boundary are flagged (the few whose single-precision quotient
        // is within its error bound of the integer), most are not.
        assert!(
            flagged > 0 && flagged < checked / 4,
            "{flagged} of {checked}"
        );
        // Quotients of zero, and tiny ones of either sign (their floor is their sign's).
        assert!(floor32(0.0, 10.0) < 0 && floor32(-0.0, 10.0) < 0);
        assert_eq!(floor32(1e-30, 10.0) as i64, OFFSET);
        assert_eq!(floor32(-1e-30, 10.0) as i64, OFFSET - 1);
        // A product that underflows to zero is flagged: the division decides.
        assert!(floor32(-1e-44, 1e-3) < 0);
        assert!(floor32(f32::NAN, 10.0) < 0 && floor32(f32::INFINITY, 10.0) < 0);
        assert!(floor32(500.0, 10.0) < 0, "beyond the limit");
        assert_eq!(floor32(-0.05, 10.0) as i64, OFFSET - 1);
    }
}
