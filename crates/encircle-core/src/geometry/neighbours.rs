//! The nearest colliding pursuer (the paper's Algorithm 1) and the neighbour search behind it.
//!
//! For pursuer i, the colliding neighbours are
//! `N_i = { j != i : r_ij <= r_s, d_ij > 0, psi_ij < 0 }`: pursuers within sensing range on a
//! smaller loiter circle and behind in the clockwise sense, which will catch up with P_i. The
//! nearest colliding pursuer C_i is the one of smallest d_ij, and among those the largest
//! psi_ij. The paper argues a remaining tie cannot happen (a pair (d, psi) is a position); in
//! floating point it can, and we then take the **smallest index j**, so the choice is a total
//! order and never depends on the order in which candidates are visited.
//!
//! Candidates come from either a brute-force scan over all pursuers or a uniform grid whose
//! cells are at least r_s wide, so that every pursuer within sensing range lies in the 3 x 3
//! block of cells around P_i. Both apply the same tests to the same numbers, hence give identical
//! answers; the grid makes a step cost O(n) instead of O(n^2) in large swarms.

use crate::geometry::{angular_spacing, distance_squared, radial_separation, Relative};

/// How candidates are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SearchMethod {
    /// Brute force up to [`GRID_THRESHOLD`] pursuers, the grid beyond (default).
    #[default]
    Auto,
    /// Every pursuer against every other: O(n^2) per step.
    BruteForce,
    /// Uniform grid with cells at least r_s wide: O(n) per step.
    Grid,
}

/// Above this many pursuers [`SearchMethod::Auto`] uses the grid. Below it the brute-force
/// scan's pair tests are cheaper than filling the grid (measured in `BENCHMARKS.md`: the whole
/// step is 1.2-2.1x faster on the grid from about 12-16 pursuers up).
pub const GRID_THRESHOLD: usize = 16;

/// The colliding-neighbour test of Algorithm 1, line 5. Returns `(d_ij, psi_ij)` when P_j
/// belongs to N_i. `dist_sq` gives r_ij^2 [m^2]; it is called only for a pursuer that is
/// nearer the target than P_i (the three conditions are independent, so testing the cheapest
/// first changes no result, and it rejects about half the candidates).
#[inline]
pub fn colliding(
    rel_i: &Relative,
    rel_j: &Relative,
    dist_sq: impl FnOnce() -> f64,
    sensing_range_sq: f64,
) -> Option<(f64, f64)> {
    let d = radial_separation(rel_i, rel_j);
    if d <= 0.0 || dist_sq() > sensing_range_sq {
        return None;
    }
    let psi = angular_spacing(rel_i, rel_j);
    (psi < 0.0).then_some((d, psi))
}

/// The better of two colliding neighbours under Algorithm 1's order with the index tie-break.
#[inline]
pub(crate) fn precedes(a: (f64, f64, usize), b: (f64, f64, usize)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && (a.1 > b.1 || (a.1 == b.1 && a.2 < b.2)))
}

/// Positions of one environment's pursuers, borrowed from the struct-of-arrays buffers.
#[derive(Debug, Clone, Copy)]
pub struct Positions<'a> {
    /// x [m] of each pursuer.
    pub x: &'a [f64],
    /// y [m] of each pursuer.
    pub y: &'a [f64],
    /// Pursuers taking part; inactive ones are neither neighbours nor queried.
    pub active: &'a [bool],
}

/// A reusable neighbour search over one environment. Its buffers are sized once for `n`
/// pursuers, so rebuilding it every step allocates nothing. The default is the brute-force
/// search, which holds nothing.
#[derive(Debug, Clone, Default)]
pub struct NeighbourSearch {
    grid: Option<Grid>,
}

impl NeighbourSearch {
    /// A search for `n` pursuers with the given method.
    pub fn new(method: SearchMethod, n: usize) -> Self {
        let use_grid = match method {
            SearchMethod::Auto => n > GRID_THRESHOLD,
            SearchMethod::BruteForce => false,
            SearchMethod::Grid => true,
        };
        Self {
            grid: use_grid.then(|| Grid::with_capacity(n)),
        }
    }

    /// Prepares the search for the current positions; `cell` [m] is the smallest cell width
    /// (the largest distance a query must find).
    pub fn rebuild(&mut self, pos: Positions<'_>, cell: f64) {
        if let Some(grid) = &mut self.grid {
            grid.rebuild(pos, cell);
        }
    }

    /// Calls `f(j)` for every active pursuer `j != i` that may lie within `cell` of P_i (all
    /// of them for the brute-force search).
    #[inline]
    pub fn for_each_candidate(&self, pos: Positions<'_>, i: usize, mut f: impl FnMut(usize)) {
        for j in self.candidates(pos, i) {
            f(j);
        }
    }

    /// The candidates of [`NeighbourSearch::for_each_candidate`] as an iterator, in the same
    /// order. A loop over it runs its body from one place, which LLVM inlines (a closure called
    /// from a brute-force arm and a grid arm was kept out of line: a call per candidate); the
    /// price is a per-element state, so Algorithm 1's scan keeps explicit arms.
    #[inline]
    pub fn candidates<'a>(&'a self, pos: Positions<'a>, i: usize) -> Candidates<'a> {
        match &self.grid {
            Some(grid) => Candidates {
                rows: grid.rows_near(pos, i),
                ..Candidates::among(&[], i)
            },
            None => Candidates::among(pos.active, i),
        }
    }

    /// As [`NeighbourSearch::for_each_candidate`], only the candidates `j > i`, in the same
    /// order: every pair once (the brute-force scan starts past `i`).
    #[inline]
    pub fn for_each_later_candidate(&self, pos: Positions<'_>, i: usize, mut f: impl FnMut(usize)) {
        match &self.grid {
            Some(grid) => grid.for_each_near(pos, i, |j| {
                if j > i {
                    f(j);
                }
            }),
            None => {
                for (j, &alive) in pos.active.iter().enumerate().skip(i + 1) {
                    if alive {
                        f(j);
                    }
                }
            }
        }
    }

    /// The nearest colliding pursuer of every pursuer, written into `out` (`None` where N_i is
    /// empty or P_i is inactive). Call [`NeighbourSearch::rebuild`] with a cell of at least
    /// `sensing_range` first.
    pub fn nearest_colliding(
        &self,
        pos: Positions<'_>,
        rel: &[Relative],
        sensing_range: f64,
        out: &mut [Option<u32>],
    ) {
        let range_sq = sensing_range * sensing_range;
        for (i, slot) in out.iter_mut().enumerate() {
            *slot = None;
            if !pos.active[i] {
                continue;
            }
            let mut best = None;
            // The scan written out, each search with its own inlined copy of the test: a
            // closure called from both arms was kept out of line (a call per candidate), and
            // the `candidates` iterator's per-element state costs more still in this loop
            // (measured: +16% instructions at n = 100 brute force, +57% on the grid at 1000).
            match &self.grid {
                Some(grid) => grid.for_each_near(pos, i, |j| {
                    if j != i {
                        consider(&mut best, pos, rel, range_sq, i, j);
                    }
                }),
                None => {
                    for (j, &alive) in pos.active.iter().enumerate() {
                        if alive && j != i {
                            consider(&mut best, pos, rel, range_sq, i, j);
                        }
                    }
                }
            }
            *slot = best.map(|(_, _, j)| j as u32);
        }
    }
}

/// Algorithm 1's test of candidate P_j for P_i: P_j becomes `best` = (d_ij, psi_ij, j) if it
/// collides and precedes the best so far.
#[inline(always)]
fn consider(
    best: &mut Option<(f64, f64, usize)>,
    pos: Positions<'_>,
    rel: &[Relative],
    range_sq: f64,
    i: usize,
    j: usize,
) {
    let dist_sq = || distance_squared(pos.x[i], pos.y[i], pos.x[j], pos.y[j]);
    if let Some((d, psi)) = colliding(&rel[i], &rel[j], dist_sq, range_sq) {
        let cand = (d, psi, j);
        if best.is_none_or(|b| precedes(cand, b)) {
            *best = Some(cand);
        }
    }
}

/// The candidates j != i of P_i, in increasing order ([`NeighbourSearch::candidates`]): the
/// indices whose flag is set in a mask (brute force: the active pursuers), then those in up to
/// three index slices (the grid's rows of cells around P_i, which hold active pursuers only).
#[derive(Debug, Clone)]
pub struct Candidates<'a> {
    mask: &'a [bool],
    next: usize,
    rows: [&'a [u32]; 3],
    row: usize,
    i: usize,
}

impl<'a> Candidates<'a> {
    /// Every j != i with `mask[j]` set.
    #[inline]
    pub fn among(mask: &'a [bool], i: usize) -> Self {
        Self {
            mask,
            next: 0,
            rows: [&[], &[], &[]],
            row: 0,
            i,
        }
    }
}

impl Iterator for Candidates<'_> {
    type Item = usize;

    #[inline]
    fn next(&mut self) -> Option<usize> {
        while let Some(&set) = self.mask.get(self.next) {
            let j = self.next;
            self.next += 1;
            if set && j != self.i {
                return Some(j);
            }
        }
        while let Some(row) = self.rows.get_mut(self.row) {
            match row.split_first() {
                Some((&j, rest)) => {
                    *row = rest;
                    if j as usize != self.i {
                        return Some(j as usize);
                    }
                }
                None => self.row += 1,
            }
        }
        None
    }
}

/// A uniform grid filled by counting sort into flat buffers.
#[derive(Debug, Clone)]
struct Grid {
    origin: (f64, f64),
    cell: f64,
    cols: usize,
    rows: usize,
    /// `starts[c]..starts[c + 1]` indexes `items` for cell c.
    starts: Vec<u32>,
    items: Vec<u32>,
    cell_of: Vec<u32>,
}

impl Grid {
    /// Cells are capped at a few per pursuer: widely spread swarms get wider cells (still at
    /// least the query distance) instead of a huge mostly empty grid, so memory stays O(n).
    fn max_cells(n: usize) -> usize {
        4 * n + 16
    }

    fn with_capacity(n: usize) -> Self {
        Self {
            origin: (0.0, 0.0),
            cell: 1.0,
            cols: 1,
            rows: 1,
            starts: Vec::with_capacity(Self::max_cells(n) + 1),
            items: Vec::with_capacity(n),
            cell_of: Vec::with_capacity(n),
        }
    }

    fn rebuild(&mut self, pos: Positions<'_>, min_cell: f64) {
        let n = pos.x.len();
        let (mut lo_x, mut lo_y, mut hi_x, mut hi_y) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for i in (0..n).filter(|&i| pos.active[i]) {
            lo_x = lo_x.min(pos.x[i]);
            lo_y = lo_y.min(pos.y[i]);
            hi_x = hi_x.max(pos.x[i]);
            hi_y = hi_y.max(pos.y[i]);
        }
        if lo_x > hi_x {
            (lo_x, lo_y, hi_x, hi_y) = (0.0, 0.0, 0.0, 0.0);
        }
        let (w, h) = (hi_x - lo_x, hi_y - lo_y);
        let mut cell = min_cell;
        let max_cells = Self::max_cells(n) as f64;
        if (w / cell + 1.0) * (h / cell + 1.0) > max_cells {
            // Smallest cell for which the grid fits: (w/c + 1)(h/c + 1) <= max_cells.
            let (a, b, c) = (max_cells - 1.0, -(w + h), -(w * h));
            cell = cell.max((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a) * 1.000_001);
        }
        self.origin = (lo_x, lo_y);
        self.cell = cell;
        self.cols = ((w / cell) as usize + 1).max(1);
        self.rows = ((h / cell) as usize + 1).max(1);
        let cells = self.cols * self.rows;

        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        self.cell_of.clear();
        for i in 0..n {
            let c = if pos.active[i] {
                self.cell_index(pos.x[i], pos.y[i])
            } else {
                u32::MAX
            };
            self.cell_of.push(c);
            if c != u32::MAX {
                self.starts[c as usize + 1] += 1;
            }
        }
        for c in 0..cells {
            self.starts[c + 1] += self.starts[c];
        }
        self.items.clear();
        self.items.resize(self.starts[cells] as usize, 0);
        // Fill back to front so that each cell lists its pursuers in increasing index order.
        for i in (0..n).rev() {
            let c = self.cell_of[i];
            if c != u32::MAX {
                self.starts[c as usize + 1] -= 1;
                self.items[self.starts[c as usize + 1] as usize] = i as u32;
            }
        }
        // The decrements above moved each `starts[c + 1]` down to the start of cell c; shift back.
        self.starts.rotate_left(1);
        self.starts[cells] = self.items.len() as u32;
    }

    #[inline]
    fn coords(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = (((x - self.origin.0) / self.cell) as usize).min(self.cols - 1);
        let cy = (((y - self.origin.1) / self.cell) as usize).min(self.rows - 1);
        (cx, cy)
    }

    #[inline]
    fn cell_index(&self, x: f64, y: f64) -> u32 {
        let (cx, cy) = self.coords(x, y);
        (cy * self.cols + cx) as u32
    }

    /// The pursuers in the (up to) three rows of three cells around P_i, each row in
    /// increasing index order (rows beyond the grid's edge are empty).
    #[inline]
    fn rows_near(&self, pos: Positions<'_>, i: usize) -> [&[u32]; 3] {
        let (cx, cy) = self.coords(pos.x[i], pos.y[i]);
        let mut rows: [&[u32]; 3] = [&[], &[], &[]];
        for (k, row) in (cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1)).enumerate() {
            let first = row * self.cols + cx.saturating_sub(1);
            let last = row * self.cols + (cx + 1).min(self.cols - 1);
            rows[k] = &self.items[self.starts[first] as usize..self.starts[last + 1] as usize];
        }
        rows
    }

    #[inline]
    fn for_each_near(&self, pos: Positions<'_>, i: usize, mut f: impl FnMut(usize)) {
        let (cx, cy) = self.coords(pos.x[i], pos.y[i]);
        for row in cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1) {
            let first = row * self.cols + cx.saturating_sub(1);
            let last = row * self.cols + (cx + 1).min(self.cols - 1);
            for &j in &self.items[self.starts[first] as usize..self.starts[last + 1] as usize] {
                f(j as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::kinematics::{PursuerState, TargetState};
    use std::f64::consts::PI;

    /// Pursuers placed by (range [m], polar angle about the target [rad]); heading is irrelevant
    /// to Algorithm 1.
    fn setup(polar: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>, Vec<Relative>) {
        let target = TargetState::at(0.0, 0.0);
        let (mut xs, mut ys, mut rel) = (vec![], vec![], vec![]);
        for &(r, phi) in polar {
            let p = PursuerState {
                x: r * phi.cos(),
                y: r * phi.sin(),
                heading: 0.0,
            };
            xs.push(p.x);
            ys.push(p.y);
            rel.push(Relative::new(&p, &target));
        }
        (xs, ys, rel)
    }

    fn nearest(polar: &[(f64, f64)], r_s: f64, method: SearchMethod) -> Vec<Option<u32>> {
        let (xs, ys, rel) = setup(polar);
        let active = vec![true; xs.len()];
        let pos = Positions {
            x: &xs,
            y: &ys,
            active: &active,
        };
        let mut search = NeighbourSearch::new(method, xs.len());
        search.rebuild(pos, r_s);
        let mut out = vec![None; xs.len()];
        search.nearest_colliding(pos, &rel, r_s, &mut out);
        out
    }

    #[test]
    fn colliding_neighbour_is_inside_and_behind() {
        // P0 at 110 m, angle 0. P1 at 100 m, angle +0.1 rad: d_01 = 10 > 0, and P1's polar
        // angle is larger, so psi_01 = -0.1 < 0 (P1 trails P0 clockwise and will catch up).
        // P1 sees P0 with d_10 < 0: not colliding. r_01 ~= 14.8 m < r_s.
        let out = nearest(
            &[(110.0, 0.0), (100.0, 0.1)],
            50.0,
            SearchMethod::BruteForce,
        );
        assert_eq!(out, vec![Some(1), None]);
        // Out of sensing range: nothing.
        let out = nearest(
            &[(110.0, 0.0), (100.0, 0.1)],
            10.0,
            SearchMethod::BruteForce,
        );
        assert_eq!(out, vec![None, None]);
        // Ahead instead of behind (psi > 0): nothing.
        let out = nearest(
            &[(110.0, 0.0), (100.0, -0.1)],
            50.0,
            SearchMethod::BruteForce,
        );
        assert_eq!(out, vec![None, None]);
        // Same loiter circle (d = 0) is not colliding.
        let out = nearest(
            &[(100.0, 0.0), (100.0, 0.1)],
            50.0,
            SearchMethod::BruteForce,
        );
        assert_eq!(out, vec![None, None]);
    }

    #[test]
    fn smallest_separation_then_largest_spacing_then_smallest_index() {
        // P0 at 120 m. Candidates behind it: P1 (d = 10), P2 (d = 5, psi = -0.2),
        // P3 (d = 5, psi = -0.1). Smallest d: P2, P3; largest psi: P3.
        let polar = [(120.0, 0.0), (110.0, 0.05), (115.0, 0.2), (115.0, 0.1)];
        assert_eq!(nearest(&polar, 50.0, SearchMethod::BruteForce)[0], Some(3));
        // An exact tie in (d, psi): P1 and P2 at the same point; the smaller index wins.
        let polar = [(120.0, 0.0), (115.0, 0.1), (115.0, 0.1)];
        assert_eq!(nearest(&polar, 50.0, SearchMethod::BruteForce)[0], Some(1));
        assert_eq!(nearest(&polar, 50.0, SearchMethod::Grid)[0], Some(1));
    }

    #[test]
    fn spacing_wraps_across_the_negative_x_axis() {
        // Polar angles just either side of the -x axis: the LOS angles (polar + pi) are then
        // either side of 0 while the polar angles differ by almost 2 pi.
        // P0 (outer) at -pi + 0.05, P1 (inner) at pi - 0.05: psi_01 = wrap(0.05 - (-0.05)) = 0.1,
        // P1 is ahead of P0 clockwise, so not colliding; and d_10 < 0.
        let polar = [(110.0, -PI + 0.05), (100.0, PI - 0.05)];
        assert_eq!(
            nearest(&polar, 50.0, SearchMethod::BruteForce),
            vec![None, None]
        );
        // Swapped: P1 trails P0 across the axis, psi_01 = -0.1 < 0.
        let polar = [(110.0, PI - 0.05), (100.0, -PI + 0.05)];
        assert_eq!(
            nearest(&polar, 50.0, SearchMethod::BruteForce),
            vec![Some(1), None]
        );
    }

    #[test]
    fn grid_equals_brute_force_on_a_dense_random_swarm() {
        // A deterministic pseudo-random swarm (LCG) dense enough that most pursuers have
        // several candidates, spread enough that the grid has many cells.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let polar: Vec<(f64, f64)> = (0..500)
            .map(|_| (80.0 + 400.0 * next(), 2.0 * PI * next()))
            .collect();
        let brute = nearest(&polar, 50.0, SearchMethod::BruteForce);
        let grid = nearest(&polar, 50.0, SearchMethod::Grid);
        assert_eq!(brute, grid);
        assert!(brute.iter().filter(|c| c.is_some()).count() > 100);
    }

    /// Every scan gives the candidates in increasing index order within each grid row: brute
    /// force every active j != i, the grid a superset of those within the cell, the later scan
    /// those above i, and a mask only its set indices.
    #[test]
    fn candidate_scans_agree() {
        let polar: Vec<(f64, f64)> = (0..40)
            .map(|k| (100.0 + 7.0 * k as f64, 0.37 * k as f64))
            .collect();
        let (xs, ys, _) = setup(&polar);
        let mut active = vec![true; xs.len()];
        active[5] = false;
        let pos = Positions {
            x: &xs,
            y: &ys,
            active: &active,
        };
        let cell = 60.0;
        let brute = NeighbourSearch::new(SearchMethod::BruteForce, xs.len());
        let mut grid = NeighbourSearch::new(SearchMethod::Grid, xs.len());
        grid.rebuild(pos, cell);
        for i in 0..xs.len() {
            let all: Vec<usize> = brute.candidates(pos, i).collect();
            let expected: Vec<usize> = (0..xs.len()).filter(|&j| j != i && active[j]).collect();
            assert_eq!(all, expected);
            let mut visited = Vec::new();
            brute.for_each_candidate(pos, i, |j| visited.push(j));
            assert_eq!(visited, expected);
            let near: Vec<usize> = grid.candidates(pos, i).collect();
            assert!(!near.contains(&i) && !near.contains(&5));
            for &j in &expected {
                let d_sq = distance_squared(xs[i], ys[i], xs[j], ys[j]);
                assert!(d_sq > cell * cell || near.contains(&j), "{i} misses {j}");
            }
            for search in [&brute, &grid] {
                let mut later = Vec::new();
                search.for_each_later_candidate(pos, i, |j| later.push(j));
                let mut above: Vec<usize> = search.candidates(pos, i).filter(|&j| j > i).collect();
                above.sort_unstable();
                later.sort_unstable();
                assert_eq!(later, above);
            }
        }
        let mask = [true, false, true, true];
        assert_eq!(Candidates::among(&mask, 2).collect::<Vec<_>>(), vec![0, 3]);
    }
}
