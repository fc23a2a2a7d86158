//! A uniform spatial hash grid over points (agents' or obstacles' centres): the
//! neighbourhood queries that make the exact margins of large worlds, their sensing and
//! their local views cost O(N) per substep instead of O(N²).
//!
//! Cells are cubes of width `cell`, keyed by `floor(x / cell)` per axis; an array over the
//! occupied keys' bounding box (or, when that box is sparse, a hash map) gives each cell's
//! range in one array of item indices. Each cell's items are
//! in increasing index order, so every query visits items in an order that depends on the
//! data only (the map is looked up, never iterated: no hash order reaches a result).
//!
//! Rounding: for points with |x / cell| ≤ [`MAX_CELLS`], two points at most
//! `cell · (1 − 2·SLACK)` apart on an axis fall into the same or adjacent cells, and two
//! points whose cells differ by k ≥ 1 on an axis are more than `(k − 1 − SLACK) · cell`
//! apart. Beyond `MAX_CELLS` (agents flown kilometres away of a millimetre cell), the
//! grid reports itself unusable ([`Grid::usable`]) and callers fall back to the all-pairs
//! evaluation, which is exact for any input.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hash, Hasher};

/// Largest |coordinate / cell| the grid accepts: the quotients' rounding then stays
/// below `2⁻²³` cells, far inside [`SLACK`].
pub const MAX_CELLS: f64 = (1u64 << 30) as f64;

/// Relative slack that covers the rounding of `x / cell` (see the module doc).
pub const SLACK: f64 = 1e-6;

/// The cell width that guarantees every two points within `reach` of each other to lie
/// in the same or adjacent cells.
pub fn cell_for_reach(reach: f64) -> f64 {
    reach * (1.0 + 4.0 * SLACK)
}

/// A cell key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Key(pub [i64; 3]);

impl Hash for Key {
    fn hash<H: Hasher>(&self, state: &mut H) {
        // one multiply-xor mix of the three coordinates: cheap and well spread for the
        // small, dense keys a swarm occupies
        let [x, y, z] = self.0.map(|v| v as u64);
        let h = (x.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
            .wrapping_add(z.wrapping_mul(0x1656_67B1_9E37_79F9));
        state.write_u64(h ^ (h >> 29));
    }
}

/// The identity hasher for the pre-mixed [`Key`] hash.
#[derive(Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(b);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

/// The grid: occupied cells and their items, rebuilt in O(N) by [`Grid::build`].
///
/// Cells are indexed densely (an array over the occupied keys' bounding box) when that
/// box holds at most [`DENSE_CELLS_PER_POINT`] cells per point, as a swarm's does, and
/// through a hash map otherwise (a few points far out).
#[derive(Clone, Debug, Default)]
pub struct Grid {
    cell: f64,
    usable: bool,
    dense: bool,
    /// Hash mode: occupied cell → its index in `starts`.
    cells: HashMap<Key, u32, BuildHasherDefault<KeyHasher>>,
    /// Dense mode: the bounding box's extent per axis.
    dims: [i64; 3],
    /// `items[starts[c]..starts[c + 1]]`: cell c's items, increasing (c: the hash map's
    /// cell index, or the box's linear index).
    starts: Vec<u32>,
    items: Vec<u32>,
    occupied: usize,
    /// Each point's key and cell index (scratch of the build).
    keys: Vec<Key>,
    cell_of: Vec<u32>,
    /// Occupied key bounds (inclusive).
    lo: [i64; 3],
    hi: [i64; 3],
}

/// Largest bounding box of the dense mode, in cells per point (plus a fixed 4096).
pub const DENSE_CELLS_PER_POINT: usize = 8;

impl Grid {
    /// Rebuild over `points` with cells of width `cell` (> 0), reusing the buffers.
    pub fn build(&mut self, points: impl ExactSizeIterator<Item = [f64; 3]> + Clone, cell: f64) {
        self.cell = cell;
        self.cells.clear();
        self.starts.clear();
        self.items.clear();
        self.keys.clear();
        self.cell_of.clear();
        self.occupied = 0;
        self.lo = [i64::MAX; 3];
        self.hi = [i64::MIN; 3];
        self.usable = cell > 0.0 && cell.is_finite();
        if !self.usable {
            return;
        }
        let n = points.len();
        for p in points {
            let Some(key) = self.key(p) else {
                self.usable = false;
                return;
            };
            for a in 0..3 {
                self.lo[a] = self.lo[a].min(key.0[a]);
                self.hi[a] = self.hi[a].max(key.0[a]);
            }
            self.keys.push(key);
        }
        let dims = [0, 1, 2].map(|a| if n == 0 { 0 } else { self.hi[a] - self.lo[a] + 1 });
        let volume = dims.iter().try_fold(1u64, |v, &d| v.checked_mul(d.max(0) as u64));
        self.dense = volume.is_some_and(|v| v <= (DENSE_CELLS_PER_POINT * n + 4096) as u64);
        self.dims = dims;
        // pass 1: cell of each point (dense: the linear index; hash: numbered in order of
        // first occurrence) and the counts
        let mut counts: Vec<u32> = std::mem::take(&mut self.starts);
        if self.dense {
            counts.resize(volume.unwrap_or(0) as usize, 0);
        }
        for k in 0..self.keys.len() {
            let key = self.keys[k];
            let c = if self.dense {
                self.linear(key) as u32
            } else {
                let next = self.cells.len() as u32;
                let c = *self.cells.entry(key).or_insert(next);
                if c == next {
                    counts.push(0);
                }
                c
            };
            if counts[c as usize] == 0 {
                self.occupied += 1;
            }
            counts[c as usize] += 1;
            self.cell_of.push(c);
        }
        // pass 2: prefix sums, then the items in index order
        let mut acc = 0u32;
        for c in counts.iter_mut() {
            let k = *c;
            *c = acc;
            acc += k;
        }
        counts.push(acc);
        self.items.resize(n, 0);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut counts[c as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        // the fill advanced each start to the next cell's: shift back by one cell
        for c in (1..counts.len()).rev() {
            counts[c] = counts[c - 1];
        }
        counts[0] = 0;
        self.starts = counts;
    }

    /// A key's linear index in the dense box (the key inside the bounds).
    #[inline]
    fn linear(&self, key: Key) -> usize {
        let [x, y, z] = [0, 1, 2].map(|a| key.0[a] - self.lo[a]);
        ((x * self.dims[1] + y) * self.dims[2] + z) as usize
    }

    /// False when some point was too far out for the cell width (see the module doc) or
    /// the width is not a positive finite number: then no query may be used.
    pub fn usable(&self) -> bool {
        self.usable
    }

    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// The key of a point, `None` beyond [`MAX_CELLS`].
    pub fn key(&self, p: [f64; 3]) -> Option<Key> {
        let q = p.map(|x| x / self.cell);
        if q.iter().all(|v| v.abs() <= MAX_CELLS) {
            Some(Key(q.map(|v| v.floor() as i64)))
        } else {
            None
        }
    }

    /// The items of one cell (empty when it is not occupied).
    #[inline]
    pub fn items(&self, key: Key) -> &[u32] {
        let c = if self.dense {
            if (0..3).any(|a| key.0[a] < self.lo[a] || key.0[a] > self.hi[a]) {
                return &[];
            }
            self.linear(key)
        } else {
            match self.cells.get(&key) {
                Some(&c) => c as usize,
                None => return &[],
            }
        };
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }

    /// Calls `f` with the items of every occupied cell whose key differs from `c` by at
    /// most 1 on each axis (the 27 cells around c), cell by cell.
    ///
    /// Offsets that leave the occupied keys' bounds are skipped (their cells are empty):
    /// a planar grid looks at 9 cells, not 27.
    #[inline]
    pub fn for_each_adjacent(&self, c: Key, mut f: impl FnMut(&[u32])) {
        let [rx, ry, rz] = self.offsets(c, -1);
        for dx in rx.0..=rx.1 {
            for dy in ry.0..=ry.1 {
                for dz in rz.0..=rz.1 {
                    let items = self.items(Key([c.0[0] + dx, c.0[1] + dy, c.0[2] + dz]));
                    if !items.is_empty() {
                        f(items);
                    }
                }
            }
        }
    }

    /// Per axis, the offsets from `lo_offset` (−1 or 0) to 1 that keep c's key within the
    /// occupied bounds (an empty range when none does).
    #[inline]
    fn offsets(&self, c: Key, lo_offset: i64) -> [(i64, i64); 3] {
        [0, 1, 2].map(|a| ((self.lo[a] - c.0[a]).max(lo_offset), (self.hi[a] - c.0[a]).min(1)))
    }

    /// Calls `f` with the items of the 13 occupied cells around `c` whose key offset is
    /// lexicographically after (0, 0, 0): with c's own cell, each pair of adjacent cells
    /// once.
    #[inline]
    pub fn for_each_forward(&self, c: Key, mut f: impl FnMut(&[u32])) {
        let [rx, ry, rz] = self.offsets(c, -1);
        for dx in rx.0.max(0)..=rx.1 {
            for dy in ry.0..=ry.1 {
                for dz in rz.0..=rz.1 {
                    if (dx, dy, dz) <= (0, 0, 0) {
                        continue;
                    }
                    let items = self.items(Key([c.0[0] + dx, c.0[1] + dy, c.0[2] + dz]));
                    if !items.is_empty() {
                        f(items);
                    }
                }
            }
        }
    }

    /// Calls `f` with the items of every occupied cell at Chebyshev key distance exactly
    /// `k` from `c`, cell by cell; returns the work done (cell positions looked up and
    /// columns passed).
    pub fn for_each_in_shell(&self, c: Key, k: i64, mut f: impl FnMut(&[u32])) -> usize {
        let range = |a: usize| ((self.lo[a] - c.0[a]).max(-k), (self.hi[a] - c.0[a]).min(k));
        let (rx, ry, rz) = (range(0), range(1), range(2));
        let mut looked = 0;
        for dx in rx.0..=rx.1 {
            for dy in ry.0..=ry.1 {
                let edge = dx.abs() == k || dy.abs() == k;
                looked += 1;
                let mut dz = rz.0;
                while dz <= rz.1 {
                    if edge || dz.abs() == k {
                        looked += 1;
                        let items = self.items(Key([c.0[0] + dx, c.0[1] + dy, c.0[2] + dz]));
                        if !items.is_empty() {
                            f(items);
                        }
                        dz += 1;
                    } else {
                        // inside the shell: jump to its far face
                        dz = k;
                    }
                }
            }
        }
        looked
    }

    /// Whether the shells 0..=k around c cover every occupied cell.
    pub fn covers(&self, c: Key, k: i64) -> bool {
        (0..3).all(|a| c.0[a] - k <= self.lo[a] && c.0[a] + k >= self.hi[a])
    }

    /// The first shell around c that can hold an occupied cell.
    pub fn first_shell(&self, c: Key) -> i64 {
        (0..3).map(|a| (self.lo[a] - c.0[a]).max(c.0[a] - self.hi[a]).max(0)).max().unwrap_or(0)
    }

    /// The exact minimum of `best` and `margin(j)` over every item j, for margins with
    /// `margin(j) ≥ ‖p_j − p‖ − pad` (p the query point, in cell c; `pad` ≥ 0). Shells are
    /// searched outwards until no farther item can go below the minimum; when that
    /// would look up more cells than the grid holds, every item is evaluated instead
    /// (items `0..n_items`). `margin` may be called for an item more than once.
    pub fn min_over_all(
        &self,
        c: Key,
        pad: f64,
        n_items: usize,
        mut best: f64,
        mut margin: impl FnMut(u32) -> f64,
    ) -> f64 {
        let budget = 2 * self.occupied() + 64;
        let mut looked = 0;
        let mut k = self.first_shell(c);
        loop {
            looked += self.for_each_in_shell(c, k, |items| {
                for &j in items {
                    let m = margin(j);
                    if m < best {
                        best = m;
                    }
                }
            });
            if self.covers(c, k) || best <= self.beyond_shell(k) - pad {
                return best;
            }
            if looked > budget {
                for j in 0..n_items as u32 {
                    let m = margin(j);
                    if m < best {
                        best = m;
                    }
                }
                return best;
            }
            k += 1;
        }
    }

    /// Number of occupied cells.
    pub fn occupied(&self) -> usize {
        self.occupied
    }

    /// A lower bound on the distance between a point in cell c and any point in a cell at
    /// Chebyshev key distance k + 1 or more from c.
    pub fn beyond_shell(&self, k: i64) -> f64 {
        (k as f64 - SLACK) * self.cell
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Every occupied cell within the shells is visited once, in the item order promised.
    #[test]
    fn shells_partition_the_occupied_cells() {
        let mut rng = Rng::new(4);
        let pts: Vec<[f64; 3]> =
            (0..400).map(|_| [rng.range(-9.0, 9.0), rng.range(-9.0, 9.0), rng.range(-2.0, 2.0)]).collect();
        let mut g = Grid::default();
        g.build(pts.iter().copied(), 1.3);
        assert!(g.usable() && g.dense);
        let mut far = pts.clone();
        far.push([300.0, 0.0, 0.0]); // a sparse box: the hash map
        let mut h = Grid::default();
        h.build(far.iter().copied(), 1.3);
        assert!(h.usable() && !h.dense);
        for (g, pts) in [(&g, &pts), (&h, &far)] {
            let c = g.key([0.2, -0.7, 0.1]).unwrap();
            let mut seen = vec![0u32; pts.len()];
            let mut k = 0;
            loop {
                g.for_each_in_shell(c, k, |items| {
                    assert!(items.windows(2).all(|w| w[0] < w[1]));
                    for &i in items {
                        seen[i as usize] += 1;
                        let key = g.key(pts[i as usize]).unwrap();
                        let cheb = (0..3).map(|a| (key.0[a] - c.0[a]).abs()).max().unwrap();
                        assert_eq!(cheb, k, "item {i} in shell {k}");
                    }
                });
                if g.covers(c, k) {
                    break;
                }
                k += 1;
            }
            assert!(seen.iter().all(|&s| s == 1), "every item exactly once");
        }
    }

    /// The own cell (j > i) and the 13 forward cells give every pair of points in
    /// adjacent cells exactly once, and the adjacent cells every point around a key.
    #[test]
    fn forward_cells_give_each_adjacent_pair_once() {
        let mut rng = Rng::new(5);
        for planar in [true, false] {
            let pts: Vec<[f64; 3]> = (0..300)
                .map(|_| [rng.range(-6.0, 6.0), rng.range(-6.0, 6.0), if planar { 0.0 } else { rng.range(-3.0, 3.0) }])
                .collect();
            let mut g = Grid::default();
            g.build(pts.iter().copied(), 1.1);
            let n = pts.len();
            let mut seen = vec![0u8; n * n];
            for i in 0..n {
                let key = g.key(pts[i]).unwrap();
                let mut mark = |j: usize| {
                    let (a, b) = (i.min(j), i.max(j));
                    seen[a * n + b] += 1;
                };
                g.items(key).iter().filter(|&&j| j as usize > i).for_each(|&j| mark(j as usize));
                g.for_each_forward(key, |items| items.iter().for_each(|&j| mark(j as usize)));
            }
            for a in 0..n {
                for b in a + 1..n {
                    let (ka, kb) = (g.key(pts[a]).unwrap(), g.key(pts[b]).unwrap());
                    let adjacent = (0..3).all(|x| (ka.0[x] - kb.0[x]).abs() <= 1);
                    assert_eq!(seen[a * n + b], adjacent as u8, "pair ({a}, {b})");
                }
            }
            // the 27 cells around any key, inside the bounds, on their edge or far out
            for q in [[0.0, 0.0, 0.0], [6.5, -6.6, 0.0], [7.5, 0.0, 3.2], [40.0, 40.0, -9.0], [-6.9, 6.9, -3.9]] {
                let key = g.key(q).unwrap();
                let mut got = Vec::new();
                g.for_each_adjacent(key, |items| got.extend_from_slice(items));
                got.sort_unstable();
                let want: Vec<u32> = (0..n as u32)
                    .filter(|&j| (0..3).all(|x| (g.key(pts[j as usize]).unwrap().0[x] - key.0[x]).abs() <= 1))
                    .collect();
                assert_eq!(got, want, "around {q:?}");
            }
        }
    }

    /// Points exactly `reach` apart, at cell edges, are in adjacent cells.
    #[test]
    fn points_within_reach_are_in_adjacent_cells() {
        let reach = 0.7;
        let cell = cell_for_reach(reach);
        let mut g = Grid::default();
        let mut rng = Rng::new(8);
        for _ in 0..2000 {
            let scale = [1.0, 1e3, 1e5][((rng.uniform() * 3.0) as usize).min(2)];
            let a = [rng.range(-scale, scale), rng.range(-scale, scale), 0.0];
            let t = rng.range(0.0, 1.0);
            let b = [a[0] + reach * t, a[1] + reach * (1.0 - t * t).sqrt(), 0.0];
            // the cell edge: a point on a multiple of the cell width and one reach away
            let e = [(a[0] / cell).round() * cell, a[1], 0.0];
            let f = [e[0] - reach, e[1], 0.0];
            for (p, q) in [(a, b), (e, f)] {
                g.build([p, q].into_iter(), cell);
                let (kp, kq) = (g.key(p).unwrap(), g.key(q).unwrap());
                assert!((0..3).all(|x| (kp.0[x] - kq.0[x]).abs() <= 1), "{p:?} {q:?}");
            }
        }
        g.build([[1e300, 0.0, 0.0], [0.0; 3]].into_iter(), cell);
        assert!(!g.usable(), "a point beyond MAX_CELLS makes the grid unusable");
    }
}
