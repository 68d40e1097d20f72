//! The sparse optimal assignment: only the gated pairs, split into the connected components
//! of the bipartite gate graph, each solved optimally on its own.
//!
//! Each component is solved by [`pathfinding`]'s Kuhn–Munkres (Hungarian) algorithm, a
//! maintained crate with a test suite of its own. It maximizes an integer weight over a
//! rectangular matrix with every row assigned; the gated problem with "none" allowed on both
//! sides is that form exactly: leaving a row and a column unassigned costs the gate `g` each,
//! so a pair of cost `c ≤ g` saves `2g − c`, and with the weight `2g − c` on gated pairs and
//! `0` elsewhere the maximum-weight assignment, its zero-weight pairs dropped, is the
//! minimum-cost one. The weights are scaled to integers with a resolution of `g / 10⁹`.

use pathfinding::prelude::{Matrix, kuhn_munkres};

/// The largest component (predictions plus detections) solved: Kuhn–Munkres is cubic in
/// it. A larger crowd of mutually gated points is left unassigned (counted): its pairs are
/// ambiguous by construction.
pub const MAX_COMPONENT: usize = 400;

/// A gated pair: prediction, detection, cost (at most the gate).
pub(crate) type Edge = (usize, usize, f64);

/// The outcome of [`assign_sparse`].
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Assigned {
    /// For each detection, the prediction it was given.
    pub(crate) of_detection: Vec<Option<usize>>,
    /// Pairs of the optimal assignment dropped by the ratio test.
    pub(crate) ambiguous: usize,
    /// Detections left unassigned because their component exceeded [`MAX_COMPONENT`].
    pub(crate) crowded: usize,
}

/// A union-find over `n` nodes (path halving, union by size).
struct Components {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl Components {
    fn new(n: usize) -> Self {
        Components {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn root(&mut self, mut a: usize) -> usize {
        while self.parent[a] != a {
            self.parent[a] = self.parent[self.parent[a]];
            a = self.parent[a];
        }
        a
    }

    fn join(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.root(a), self.root(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a;
        self.size[a] += self.size[b];
    }
}

/// The optimal assignment of `m` detections to `n` predictions over the gated pairs
/// `edges` (each of cost at most `gate`, "none" costing `gate` on either side), then the
/// ratio test: an assigned pair of cost `c` is dropped if another gated detection of its
/// prediction, or another gated prediction of its detection, costs less than `c / ratio`
/// (`ratio ≥ 1` keeps every pair).
pub(crate) fn assign_sparse(n: usize, m: usize, edges: &[Edge], gate: f64, ratio: f64) -> Assigned {
    let mut out = Assigned {
        of_detection: vec![None; m],
        ..Assigned::default()
    };
    if edges.is_empty() {
        return out;
    }
    let mut components = Components::new(n + m);
    for &(i, j, _) in edges {
        components.join(i, n + j);
    }
    // The edges grouped by component: sorted by root.
    let mut order: Vec<(usize, usize)> = edges
        .iter()
        .enumerate()
        .map(|(k, &(i, _, _))| (components.root(i), k))
        .collect();
    order.sort_unstable();
    let mut start = 0;
    while start < order.len() {
        let root = order[start].0;
        let end = start + order[start..].partition_point(|e| e.0 == root);
        let group: Vec<Edge> = order[start..end].iter().map(|&(_, k)| edges[k]).collect();
        solve_component(&group, gate, &mut out);
        start = end;
    }
    ratio_test(n, edges, ratio, &mut out);
    out
}

/// Solves one component (its edges) into `out`.
fn solve_component(group: &[Edge], gate: f64, out: &mut Assigned) {
    let mut rows: Vec<usize> = group.iter().map(|e| e.0).collect();
    let mut columns: Vec<usize> = group.iter().map(|e| e.1).collect();
    rows.sort_unstable();
    rows.dedup();
    columns.sort_unstable();
    columns.dedup();
    if rows.len() + columns.len() > MAX_COMPONENT {
        out.crowded += columns.len();
        return;
    }
    // Kuhn–Munkres wants no more rows than columns: transpose if needed.
    let transpose = rows.len() > columns.len();
    let (r, c) = if transpose {
        (columns.len(), rows.len())
    } else {
        (rows.len(), columns.len())
    };
    let scale = 1e9 / gate.max(1e-300);
    let mut weights = Matrix::new(r, c, 0i64);
    for &(i, j, cost) in group {
        let (a, b) = (
            rows.binary_search(&i).unwrap_or(0),
            columns.binary_search(&j).unwrap_or(0),
        );
        let w = ((2.0 * gate - cost.clamp(0.0, gate)) * scale).round() as i64;
        let cell = if transpose { (b, a) } else { (a, b) };
        weights[cell] = weights[cell].max(w);
    }
    let (_, assignment) = kuhn_munkres(&weights);
    for (a, &b) in assignment.iter().enumerate() {
        if weights[(a, b)] > 0 {
            let (row, column) = if transpose { (b, a) } else { (a, b) };
            out.of_detection[columns[column]] = Some(rows[row]);
        }
    }
}

/// Drops the assigned pairs that have a competitor (see [`assign_sparse`]).
fn ratio_test(n: usize, edges: &[Edge], ratio: f64, out: &mut Assigned) {
    if ratio >= 1.0 {
        return;
    }
    // The assigned cost of each prediction and of each detection.
    let mut of_prediction: Vec<Option<(usize, f64)>> = vec![None; n];
    for &(i, j, c) in edges {
        if out.of_detection[j] == Some(i) {
            of_prediction[i] = Some((j, c));
        }
    }
    let mut ambiguous = vec![false; out.of_detection.len()];
    for &(i, j, c) in edges {
        // Edge (i, j) competes with the pair assigned to i and with the one assigned to j.
        if let Some((jj, cc)) = of_prediction[i]
            && jj != j
            && cc > ratio * c
        {
            ambiguous[jj] = true;
        }
        if let Some(ii) = out.of_detection[j]
            && ii != i
            && let Some((_, cc)) = of_prediction[ii]
            && cc > ratio * c
        {
            ambiguous[j] = true;
        }
    }
    for (j, a) in ambiguous.iter().enumerate() {
        if *a && out.of_detection[j].is_some() {
            out.of_detection[j] = None;
            out.ambiguous += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// The least total cost of every assignment of the rows (each to a column or none,
    /// columns used once), by brute force: a pair within the gate, "none" costing the gate
    /// on both sides.
    fn brute(n: usize, m: usize, gate: f64, cost: &dyn Fn(usize, usize) -> f64) -> f64 {
        fn go(
            i: usize,
            n: usize,
            used: &mut Vec<bool>,
            gate: f64,
            cost: &dyn Fn(usize, usize) -> f64,
        ) -> f64 {
            if i == n {
                return gate * used.iter().filter(|u| !**u).count() as f64;
            }
            let mut best = gate + go(i + 1, n, used, gate, cost);
            for j in 0..used.len() {
                if !used[j] && cost(i, j) <= gate {
                    used[j] = true;
                    best = best.min(cost(i, j) + go(i + 1, n, used, gate, cost));
                    used[j] = false;
                }
            }
            best
        }
        go(0, n, &mut vec![false; m], gate, cost)
    }

    #[test]
    fn the_sparse_assignment_is_optimal() {
        let mut s = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut below = |k: u64| s.random_range(0..k);
        for case in 0..300 {
            let (n, m) = (1 + case % 6, 1 + (case / 6) % 7);
            // Costs up to twice the gate: about half the pairs are gated, so the gate graph
            // falls into several components.
            let costs: Vec<f64> = (0..n * m).map(|_| below(1000) as f64 / 60.0).collect();
            let cost = |i: usize, j: usize| costs[i * m + j];
            let gate = 8.0;
            let edges: Vec<Edge> = (0..n)
                .flat_map(|i| (0..m).map(move |j| (i, j)))
                .filter(|&(i, j)| cost(i, j) <= gate)
                .map(|(i, j)| (i, j, cost(i, j)))
                .collect();
            let out = assign_sparse(n, m, &edges, gate, 1.0);
            let mut used = vec![false; n];
            let mut total = 0.0;
            for (j, i) in out.of_detection.iter().enumerate() {
                match i {
                    Some(i) => {
                        assert!(!used[*i] && cost(*i, j) <= gate);
                        used[*i] = true;
                        total += cost(*i, j);
                    }
                    None => total += gate,
                }
            }
            total += gate * used.iter().filter(|u| !**u).count() as f64;
            let best = brute(n, m, gate, &cost);
            assert!(
                (total - best).abs() < 1e-6,
                "case {case}: {total} vs {best}"
            );
        }
    }

    #[test]
    fn ambiguous_pairs_are_left_unassigned() {
        // Prediction 0 has detections 0 (cost 1) and 1 (cost 1.1): ambiguous. Prediction 1
        // has detection 2 alone (cost 2), and detection 3 is far: clear.
        let edges = [(0, 0, 1.0), (0, 1, 1.1), (1, 2, 2.0), (1, 3, 9.0)];
        let out = assign_sparse(2, 4, &edges, 10.0, 0.8);
        assert_eq!(out.of_detection, vec![None, None, Some(1), None]);
        assert_eq!(out.ambiguous, 1);
        // Two predictions for one detection at similar cost: ambiguous too.
        let edges = [(0, 0, 1.0), (1, 0, 1.2)];
        let out = assign_sparse(2, 1, &edges, 10.0, 0.8);
        assert_eq!(out.of_detection, vec![None]);
        // Without the ratio test the optimal pair is kept.
        let out = assign_sparse(2, 1, &edges, 10.0, 1.0);
        assert_eq!(out.of_detection, vec![Some(0)]);
    }

    #[test]
    fn a_crowd_larger_than_the_cap_is_left_unassigned() {
        let k = MAX_COMPONENT / 2 + 1;
        let edges: Vec<Edge> = (0..k)
            .flat_map(|i| [(i, i, 0.5), (i, (i + 1) % k, 0.9)])
            .collect();
        let out = assign_sparse(k, k, &edges, 1.0, 1.0);
        assert!(out.of_detection.iter().all(Option::is_none));
        assert_eq!(out.crowded, k);
    }
}
