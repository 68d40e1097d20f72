//! A uniform grid of image points for radius queries: the points sorted by cell, row-major,
//! so that the cells of one grid row within a query's reach are one contiguous range found by
//! two binary searches. Building is O(n log n), a query O(log n) plus the points it visits.
//!
//! Written here rather than taken from a crate: the queries are all "every point within r of
//! p" with r about the cell size, which a uniform grid answers in a few lines with no tree
//! balancing; the kd-tree crates add an index type and a float-ordering wrapper for nothing.

/// Image points bucketed by a square cell.
#[derive(Debug, Clone, Default)]
pub(crate) struct Grid {
    cell: f64,
    /// `(row, column, index)` of every finite point, sorted.
    entries: Vec<(i32, i32, u32)>,
    points: Vec<(f64, f64)>,
    /// The first and last occupied rows and columns.
    rows: (i32, i32),
    columns: (i32, i32),
}

impl Grid {
    /// The grid of `points` with square cells of side `cell` pixels (clamped to at least
    /// 1e-6). Points that are not finite are left out: no query finds them.
    pub(crate) fn new(points: &[(f64, f64)], cell: f64) -> Self {
        let cell = if cell.is_finite() {
            cell.max(1e-6)
        } else {
            1e6
        };
        let mut grid = Grid {
            cell,
            entries: Vec::with_capacity(points.len()),
            points: points.to_vec(),
            rows: (i32::MAX, i32::MIN),
            columns: (i32::MAX, i32::MIN),
        };
        for (k, &(x, y)) in points.iter().enumerate() {
            if x.is_finite() && y.is_finite() {
                let (r, c) = (grid.key(y), grid.key(x));
                grid.rows = (grid.rows.0.min(r), grid.rows.1.max(r));
                grid.columns = (grid.columns.0.min(c), grid.columns.1.max(c));
                grid.entries.push((r, c, k as u32));
            }
        }
        grid.entries.sort_unstable();
        grid
    }

    /// The cell coordinate of `v` (saturated far outside any image).
    fn key(&self, v: f64) -> i32 {
        (v / self.cell).floor().clamp(-1e9, 1e9) as i32
    }

    /// Calls `visit(index, squared distance)` for every point within `radius` of `p`
    /// (nothing if `p` or `radius` is not finite or `radius` is negative). The rows and
    /// columns scanned are clamped to the occupied ones, so a huge radius costs at most
    /// one pass over the points.
    pub(crate) fn within(&self, p: (f64, f64), radius: f64, mut visit: impl FnMut(usize, f64)) {
        if self.entries.is_empty()
            || !(p.0.is_finite() && p.1.is_finite() && radius.is_finite() && radius >= 0.0)
        {
            return;
        }
        let r2 = radius * radius;
        let (r0, r1) = (
            self.key(p.1 - radius).max(self.rows.0),
            self.key(p.1 + radius).min(self.rows.1),
        );
        let (c0, c1) = (
            self.key(p.0 - radius).max(self.columns.0),
            self.key(p.0 + radius).min(self.columns.1),
        );
        if r0 > r1 || c0 > c1 {
            return;
        }
        for row in r0..=r1 {
            let start = self.entries.partition_point(|e| (e.0, e.1) < (row, c0));
            for &(r, c, k) in &self.entries[start..] {
                if r != row || c > c1 {
                    break;
                }
                let q = self.points[k as usize];
                let d2 = (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2);
                if d2 <= r2 {
                    visit(k as usize, d2);
                }
            }
        }
    }

    /// Point `k` as given.
    pub(crate) fn point(&self, k: usize) -> (f64, f64) {
        self.points[k]
    }

    /// The nearest point within `radius` of `p` and its distance, if any.
    pub(crate) fn nearest(&self, p: (f64, f64), radius: f64) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        self.within(p, radius, |k, d2| {
            if best.is_none_or(|b| d2 < b.1) {
                best = Some((k, d2));
            }
        });
        best.map(|(k, d2)| (k, d2.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn radius_queries_match_brute_force() {
        let mut s = Xoshiro256PlusPlus::seed_from_u64(0x1234_5678_9abc_def1);
        let mut next = || s.random_range(0..100_000) as f64 / 100.0 - 500.0;
        let points: Vec<(f64, f64)> = (0..400).map(|_| (next(), next())).collect();
        for cell in [3.0, 15.0, 400.0] {
            let grid = Grid::new(&points, cell);
            for _ in 0..200 {
                let (p, radius) = ((next(), next()), next().abs() / 10.0);
                let mut got = Vec::new();
                grid.within(p, radius, |k, _| got.push(k));
                got.sort_unstable();
                let want: Vec<usize> = (0..points.len())
                    .filter(|&k| {
                        (points[k].0 - p.0).hypot(points[k].1 - p.1) <= radius * (1.0 + 1e-12)
                    })
                    .collect();
                assert_eq!(got, want, "cell {cell}, p {p:?}, r {radius}");
            }
        }
        // A huge radius finds everything; a point that is not a number finds nothing.
        let grid = Grid::new(&points, 15.0);
        let mut all = 0;
        grid.within((0.0, 0.0), 1e12, |_, _| all += 1);
        assert_eq!(all, points.len());
        grid.within((f64::NAN, 0.0), 10.0, |_, _| panic!("found from NaN"));
    }
}
