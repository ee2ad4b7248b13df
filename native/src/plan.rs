//! A strategy's trips on the belief's mean trees, in the operation order of the reference.
//!
//! The reference (`dronerange.strategies`) walks a tree path from the destination to the
//! base (`Tree.edges_to`: flight order, so the outbound path is reversed) and sums a trip's
//! means and variances with numpy (`lm[out].sum() + em[ret].sum()`): numpy's pairwise
//! summation of the gathered values (eight accumulators, blocks of 128). [`pairwise_sum`]
//! performs the same additions in the same order, so every sum is the reference's bit for bit.

use crate::dijkstra::{self, Csr, Tree};

/// numpy's `add.reduce` of `values[edges]` (a fresh contiguous gather), in its order:
/// under 8 values one running sum; up to 128, eight interleaved accumulators combined
/// `((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))` and the rest added in turn; beyond, the
/// two halves (the first a multiple of 8) summed apart and added. Starts from numpy's 0.0.
pub fn pairwise_sum(values: &[f64], edges: &[usize]) -> f64 {
    0.0 + pairwise(values, edges)
}

fn pairwise(values: &[f64], edges: &[usize]) -> f64 {
    let n = edges.len();
    if n < 8 {
        let mut res = 0.0;
        for &e in edges {
            res += values[e];
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        for (j, acc) in r.iter_mut().enumerate() {
            *acc = values[edges[j]];
        }
        let full = n - n % 8;
        let mut i = 8;
        while i < full {
            for (j, acc) in r.iter_mut().enumerate() {
                *acc += values[edges[i + j]];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &e in &edges[full..] {
            res += values[e];
        }
        res
    } else {
        let mut half = n / 2;
        half -= half % 8;
        pairwise(values, &edges[..half]) + pairwise(values, &edges[half..])
    }
}

/// A trip's mean and variance: `lm[out].sum() + em[back].sum()` and the same of variances.
pub fn trip_sums(lm: &[f64], lv: &[f64], em: &[f64], ev: &[f64], out: &[usize], back: &[usize]) -> (f64, f64) {
    (pairwise_sum(lm, out) + pairwise_sum(em, back), pairwise_sum(lv, out) + pairwise_sum(ev, back))
}

/// The belief's two mean trees of one request (loaded outbound, empty return).
pub struct MeanTrees {
    pub out: Tree,
    pub back: Tree,
}

impl MeanTrees {
    /// The trees of `loaded` (outbound, `forward`) and `empty` (return, `reverse`) from `base`.
    pub fn solve(forward: &Csr, reverse: &Csr, loaded: &[f64], empty: &[f64], base: usize, limit: f64) -> Self {
        MeanTrees {
            out: dijkstra::solve(forward, loaded, base, limit),
            back: dijkstra::solve(reverse, empty, base, limit),
        }
    }

    /// Whether the outbound tree reaches `out_node` and the return tree `back_node`.
    pub fn reaches(&self, out_node: usize, back_node: usize) -> bool {
        self.out.dist[out_node] != f64::INFINITY && self.back.dist[back_node] != f64::INFINITY
    }

    /// The tree path's edges in flight order (`Tree.edges_to`): base -> `node` outbound,
    /// `node` -> base on the return tree.
    pub fn path(&self, outbound: bool, node: usize) -> Vec<usize> {
        let tree = if outbound { &self.out } else { &self.back };
        let mut edges = Vec::new();
        let mut v = node;
        while tree.pred[v] >= 0 {
            edges.push(tree.parent_edge[v] as usize);
            v = tree.pred[v] as usize;
        }
        if outbound {
            edges.reverse();
        }
        edges
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same sum written out for the sizes the branches take.
    #[test]
    fn pairwise_sums_bracket_as_numpy() {
        let values: Vec<f64> = (0..300).map(|i| 1.0 / f64::from(i + 3)).collect();
        let idx: Vec<usize> = (0..300).rev().collect();
        let seq = |e: &[usize]| e.iter().fold(0.0, |acc, &i| acc + values[i]);
        assert_eq!(pairwise_sum(&values, &idx[..5]), seq(&idx[..5]));
        assert_eq!(pairwise_sum(&values, &[]), 0.0);
        let e = &idx[..19];
        let mut r: Vec<f64> = (0..8).map(|j| values[e[j]] + values[e[8 + j]]).collect();
        r.truncate(8);
        let head = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        assert_eq!(pairwise_sum(&values, e), (head + values[e[16]]) + values[e[17]] + values[e[18]]);
        // 300 values: halves of 144 (a multiple of 8) and 156, each split again at 72 / 72, 72 / 84.
        let whole = pairwise_sum(&values, &idx);
        let parts = (pairwise(&values, &idx[..72]) + pairwise(&values, &idx[72..144]))
            + (pairwise(&values, &idx[144..216]) + pairwise(&values, &idx[216..]));
        assert_eq!(whole, parts);
    }

    #[test]
    fn paths_come_in_flight_order() {
        // 0 -> 1 -> 2 and back 2 -> 0 (edge ids 0, 1, 2).
        let rows = [0i64, 1, 2];
        let cols = [1i64, 2, 0];
        let forward = Csr::build(3, &rows, &cols).unwrap();
        let reverse = Csr::build(3, &cols, &rows).unwrap();
        let w = [1.0, 1.0, 1.0];
        let trees = MeanTrees::solve(&forward, &reverse, &w, &w, 0, f64::INFINITY);
        assert_eq!(trees.path(true, 2), vec![0, 1]);
        assert_eq!(trees.path(false, 1), vec![1, 2]);
        assert!(trees.reaches(2, 1));
        let bounded = MeanTrees::solve(&forward, &reverse, &w, &w, 0, 1.0);
        assert!(!bounded.reaches(2, 2) && bounded.reaches(1, 2));
        assert_eq!(trip_sums(&w, &w, &w, &w, &[0, 1], &[2]), (3.0, 3.0));
    }
}
