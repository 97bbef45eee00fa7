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
//! Voxel ids: a direct-mapped cache of voxels (the packed key and its id, 4,096 entries indexed
//! by a multiplicative hash of the key) in front of a two-level table. LiDAR points arrive in scan
//! order: a voxel's points come in short runs (2.1 points on average on the default frames) and
//! again from the next scan lines, so the cache holds nearly every voxel still in use and the
//! only unpredictable branch is the cache miss, taken about once per voxel (its first point, plus
//! some evictions). A cache entry is a hint checked against the full key, so the ids are those of
//! the table whatever the cache holds. The table, consulted on a miss only: blocks of 4 x 4 x 4
//! voxels found through a hash map, each block a dense array of 64 ids (new voxels arrive next to
//! recent ones, so their block is in the cache). The memory of the blocks is bounded by
//! `n / 4 + 64` blocks (a sparser cloud goes to the general path); the cache is fixed (48 KB).
//!
//! Sums are accumulated per voxel in input order in `f64`, exactly as the reference does, so the
//! centroids are bit for bit the reference's. Each point also records how many points of its
//! voxel came before it. The voxels are then sorted by a radix sort of their keys, packed densely
//! over the voxels' extent; one more pass over the points renumbers `voxel_of_point` and places
//! every point at `offsets[voxel] + (points of its voxel before it)` in the members (the
//! counting sort of the points by voxel, with no dependency from one point to the next).

use super::{VoxelError, VoxelGrid, VoxelMembers};
use crate::Point;
use crate::keys::{KeyMap, floor_i64, radix_order};

/// Offset making an index in `[-2^20, 2^20)` non-negative.
const OFFSET: i64 = 1 << 20;
/// Bits per axis in a key.
const BITS: u32 = 21;
const MASK: u64 = (1 << BITS) - 1;

/// Points per chunk of the vectorised floor.
const CHUNK: usize = 256;
/// `2^CACHE_BITS` entries in the voxel cache.
const CACHE_BITS: u32 = 12;
const CACHE: usize = 1 << CACHE_BITS;
/// `key >> 2` masked: the key of a voxel's 4 x 4 x 4 block (each axis without its 2 low bits).
const BLOCK_MASK: u64 = !((3 << (2 * BITS - 2)) | (3 << (BITS - 2)));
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
    // The voxel cache: packed keys (`u64::MAX`, never a key, when empty) and their ids.
    let mut cache_keys = Box::new([u64::MAX; CACHE]);
    let mut cache_ids = Box::new([0u32; CACHE]);
    // The table: blocks found through a hash map, each 64 ids (0 = empty, else id + 1).
    let mut blocks = KeyMap::with_capacity(points.len() / 64 + 64);
    let mut slots: Vec<u32> = Vec::with_capacity(points.len() / 32 * 64 + 64);
    // More blocks than this (a sparse cloud) would cost more memory than the general path.
    let max_blocks = points.len() / 4 + 64;
    // Capacities for a LiDAR frame at the paper's leaf (about 10 points per voxel): no
    // reallocation and copy while the voxels arrive, only address space reserved.
    // Per voxel: the sums of its points' coordinates and their count.
    let mut acc: Vec<([f64; 3], u32)> = Vec::with_capacity(points.len() / 4 + 16);
    let mut keys: Vec<u64> = Vec::with_capacity(points.len() / 4 + 16);
    // Per point: its voxel (first-seen id, renumbered below) and how many points of that voxel
    // came before it.
    let mut voxel_of_point = vec![0u32; points.len()];
    let mut before = vec![0u32; points.len()];
    let inv32 = (1.0 / leaf) as f32;
    let mut idx = [0i32; 3 * CHUNK];
    for (((coords, pts), vop), bef) in points
        .as_flattened()
        .chunks(3 * CHUNK)
        .zip(points.chunks(CHUNK))
        .zip(voxel_of_point.chunks_mut(CHUNK))
        .zip(before.chunks_mut(CHUNK))
    {
        // Every coordinate's floor at once (a flat loop the compiler vectorises).
        for (o, &x) in idx.iter_mut().zip(coords) {
            *o = floor32(x, inv32);
        }
        for (((c, p), v_out), b_out) in idx
            .chunks_exact(3)
            .zip(pts)
            .zip(vop.iter_mut())
            .zip(bef.iter_mut())
        {
            let key = if (c[0] | c[1] | c[2]) < 0 {
                key_of(index_by_division(p, leaf)?)
            } else {
                key_of([c[0] as i64, c[1] as i64, c[2] as i64])
            };
            let slot = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - CACHE_BITS)) as usize;
            let id = if cache_keys[slot] == key {
                cache_ids[slot]
            } else {
                let (b, new) = blocks.get_or_insert((key >> 2) & BLOCK_MASK);
                if new {
                    if b as usize >= max_blocks {
                        return None;
                    }
                    slots.resize(slots.len() + 64, 0);
                }
                // The voxel within its block: 2 low bits of x, y, z.
                let in_block = (key >> (2 * BITS - 4)) & 0x30 | (key >> (BITS - 2)) & 0xc | key & 3;
                let s = b as usize * 64 + in_block as usize;
                if slots[s] == 0 {
                    acc.push(([0.0; 3], 0));
                    keys.push(key);
                    slots[s] = acc.len() as u32;
                }
                let id = slots[s] - 1;
                cache_keys[slot] = key;
                cache_ids[slot] = id;
                id
            };
            let (s, n) = &mut acc[id as usize];
            s[0] += p[0] as f64;
            s[1] += p[1] as f64;
            s[2] += p[2] as f64;
            *b_out = *n;
            *n += 1;
            *v_out = id;
        }
    }
    drop((cache_keys, cache_ids, blocks, slots));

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
    drop(dense);
    // Per first-seen id: its rank (the final voxel number) and where its members start.
    let mut place = vec![(0u32, 0u32); order.len()];
    let mut offsets = Vec::with_capacity(order.len() + 1);
    offsets.push(0u32);
    let mut grid = VoxelGrid {
        leaf,
        centroids: Vec::with_capacity(order.len()),
        indices: Vec::with_capacity(order.len()),
        counts: Vec::with_capacity(order.len()),
        voxel_of_point,
        members: VoxelMembers::default(),
    };
    let mut end = 0u32;
    for (r, &id) in order.iter().enumerate() {
        let id = id as usize;
        let (s, n) = acc[id];
        place[id] = (r as u32, end);
        let nf = n as f64;
        grid.centroids
            .push([(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32]);
        grid.counts.push(n);
        grid.indices.push(index_of(keys[id]));
        end += n;
        offsets.push(end);
    }
    // Renumber, and put every point in its place among its voxel's members (input order).
    let mut members = vec![0u32; points.len()];
    for (i, (v, &b)) in grid.voxel_of_point.iter_mut().zip(&before).enumerate() {
        let (r, start) = place[*v as usize];
        *v = r;
        members[(start + b) as usize] = i as u32;
    }
    grid.members = VoxelMembers {
        offsets,
        points: members,
    };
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
