//! The evaluation's metrics in one pass, in the operation order of `dronerange.evaluation`.
//!
//! One evaluation solves four trees (the belief's loaded outbound and empty return trees
//! with their variance sums, the true energies' two trees), takes the learned and the true
//! reachable sets and the edges on optimal walks, and scores them: recall, precision and
//! edge coverage. Each elementwise step is the reference's numpy expression on the same
//! operands in the same order (no fused multiply-add), so every mask, and with it every
//! metric, is the reference's bit for bit.
//!
//! One step stays with the caller: the normal CDF `Phi` (scipy's `ndtr`) of the few nodes
//! whose `z` lies within the reference's margin of `Phi^-1(phi)` (every node when `phi` is
//! outside that shortcut's range). [`learned_mask`] returns those nodes and their `z`; the
//! caller decides them and [`settle`] completes the mask.

use crate::dijkstra::{self, Csr, OptimalInput, Tree};
use crate::jumping;

/// One edge graph in both directions, rooted at its base.
pub struct Rooted<'a> {
    pub forward: &'a Csr,
    pub reverse: &'a Csr,
    pub tail: &'a [u32],
    pub head: &'a [u32],
    pub base: usize,
}

/// A trip's moments under a belief: loaded mean and variance, empty mean and variance.
#[derive(Clone, Copy)]
pub struct TripMoments<'a> {
    pub loaded_mean: &'a [f64],
    pub loaded_var: &'a [f64],
    pub empty_mean: &'a [f64],
    pub empty_var: &'a [f64],
}

/// How `P >= phi` is decided (the reference's `probabilistic_reachable`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// `0 < phi < 1` within the shortcut's range: `z > t + margin` passes, and only nodes
    /// with `|z - t| <= margin` need `Phi` (`t = Phi^-1(phi)`).
    Near { t: f64, margin: f64 },
    /// Every node with a positive variance needs `Phi`; the others pass with
    /// `(mean <= B ? 1 : 0) >= phi`.
    Full,
}

/// A learned mask before `Phi` of the nodes in `ask` (their `z` beside them).
pub struct Pending {
    pub mask: Vec<bool>,
    pub ask: Vec<usize>,
    pub z: Vec<f64>,
    /// The node `argmin(outbound distance)` (the base; numpy's first minimum).
    pub root: usize,
}

/// The belief's two trees at `limit` with their variance sums.
pub fn belief_trees(g: &Rooted, m: &TripMoments, limit: f64) -> [(Tree, Vec<f64>); 2] {
    let out = dijkstra::solve(g.forward, m.loaded_mean, g.base, limit);
    let back = dijkstra::solve(g.reverse, m.empty_mean, g.base, limit);
    let (out_var, back_var) = variance_sums(&out, &back, m);
    [(out, out_var), (back, back_var)]
}

/// The variance sums of the belief's two trees (one call of the reference's `path_sums`).
pub fn variance_sums(out: &Tree, back: &Tree, m: &TripMoments) -> (Vec<f64>, Vec<f64>) {
    let n = out.dist.len();
    let sums = jumping::path_sums(
        &[&out.pred, &back.pred],
        &[&out.parent_edge, &back.parent_edge],
        &[m.loaded_var, m.empty_var],
        n,
    );
    let mut sums = sums.into_iter();
    (sums.next().unwrap_or_default(), sums.next().unwrap_or_default())
}

/// The reference's `probabilistic_reachable` up to `Phi` of the nodes it leaves in `ask`.
///
/// `mean = out + back`, `variance = out_var + back_var`, `z = (B - mean) / sqrt(variance)`.
pub fn learned_mask(out: &[f64], out_var: &[f64], back: &[f64], back_var: &[f64], budget: f64,
                    phi: f64, rule: Rule) -> Pending {
    let n = out.len();
    let mut mask = vec![false; n];
    let (mut ask, mut zs) = (Vec::new(), Vec::new());
    for v in 0..n {
        let mean = out[v] + back[v];
        let var = out_var[v] + back_var[v];
        let z = (budget - mean) / var.sqrt();
        let positive = var > 0.0;
        match rule {
            Rule::Near { t, margin } => {
                if positive {
                    mask[v] = z > t + margin;
                    if (z - t).abs() <= margin {
                        ask.push(v);
                        zs.push(z);
                    }
                } else {
                    mask[v] = mean <= budget;
                }
            }
            Rule::Full => {
                if positive {
                    ask.push(v);
                    zs.push(z);
                } else {
                    mask[v] = (if mean <= budget { 1.0 } else { 0.0 }) >= phi;
                }
            }
        }
    }
    Pending { mask, ask, z: zs, root: first_minimum(out) }
}

/// The mask of [`learned_mask`] with `passes[i]` (`Phi(z_i) >= phi`) for each asked node,
/// the root (no destination) left out.
pub fn settle(pending: Pending, passes: &[bool]) -> Vec<bool> {
    let Pending { mut mask, ask, root, .. } = pending;
    for (&v, &pass) in ask.iter().zip(passes) {
        mask[v] = pass;
    }
    if root < mask.len() {
        mask[root] = false;
    }
    mask
}

/// numpy's `argmin` of an array without NaN: the first index of the minimum (0 when empty).
fn first_minimum(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in values.iter().enumerate() {
        if x < values[best] {
            best = i;
        }
    }
    best
}

/// The true reachable destinations and the edges on optimal walks to them, from the true
/// energies' trees at `limit` (the reference's `evaluation._truth`).
pub fn truth(g: &Rooted, loaded: &[f64], empty: &[f64], budget: f64, limit: f64, rtol: f64
             ) -> (Vec<bool>, Vec<bool>) {
    let out = dijkstra::solve(g.forward, loaded, g.base, limit);
    let back = dijkstra::solve(g.reverse, empty, g.base, limit);
    let mut reach: Vec<bool> = out.dist.iter().zip(&back.dist).map(|(a, b)| a + b <= budget).collect();
    reach[g.base] = false;
    let input = OptimalInput {
        tail: g.tail,
        head: g.head,
        loaded,
        empty,
        out_dist: &out.dist,
        back_dist: &back.dist,
        reachable: &reach,
        rtol,
    };
    let optimal = dijkstra::optimal_edges(g.forward, g.reverse, &input);
    (reach, optimal)
}

/// Recall, precision and edge coverage of `learned` against the truth (the reference's
/// `evaluation.score`: a ratio of counts, 1 where the denominator is 0).
pub fn score(reach: &[bool], optimal: &[bool], learned: &[bool], flown: &[bool]) -> [f64; 3] {
    let count = |it: &mut dyn Iterator<Item = bool>| it.filter(|&x| x).count();
    let hit = count(&mut learned.iter().zip(reach).map(|(&a, &b)| a && b));
    let n_true = count(&mut reach.iter().copied());
    let n_learned = count(&mut learned.iter().copied());
    let n_opt = count(&mut optimal.iter().copied());
    let covered = count(&mut optimal.iter().zip(flown).map(|(&a, &b)| a && b));
    let ratio = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { 1.0 };
    [ratio(hit, n_true), ratio(hit, n_learned), ratio(covered, n_opt)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_near_rule_asks_only_near_nodes_and_keeps_the_known_rule() {
        // Node 0 is the base; 1 passes clearly, 2 is near t, 3 fails, 4 is known (var 0).
        let out = [0.0, 10.0, 50.0, 90.0, 60.0];
        let back = [0.0, 10.0, 50.0, 90.0, 40.0];
        let var = [0.0, 1.0, 100.0, 1.0, 0.0];
        let zero = [0.0; 5];
        // B = 100: z = (80, 0, -80, ., .) / sigma; t = 0 (phi = 0.5).
        let p = learned_mask(&out, &var, &back, &zero, 100.0, 0.5, Rule::Near { t: 0.0, margin: 1e-6 });
        assert_eq!(p.ask, vec![2]);
        assert_eq!(p.z, vec![0.0]);
        assert_eq!(p.root, 0);
        assert_eq!(settle(p, &[true]), vec![false, true, true, false, true]);
    }

    #[test]
    fn the_full_rule_asks_every_uncertain_node() {
        let out = [0.0, 200.0];
        let var = [0.0, 4.0];
        let zero = [0.0; 2];
        // phi = 0: a known node over the budget still passes, (0 >= 0).
        let p = learned_mask(&out, &var, &zero, &zero, 100.0, 0.0, Rule::Full);
        assert_eq!((p.ask.clone(), p.z.clone()), (vec![1], vec![-50.0]));
        assert_eq!(settle(p, &[false]), vec![false, false]);
        let p = learned_mask(&[0.0, 200.0], &zero, &zero, &zero, 100.0, 0.0, Rule::Full);
        assert_eq!(settle(p, &[]), vec![false, true]);
    }

    #[test]
    fn score_counts_as_the_reference() {
        let reach = [false, true, true, false];
        let learned = [false, true, false, true];
        let optimal = [true, true, false];
        let flown = [true, false, true];
        assert_eq!(score(&reach, &optimal, &learned, &flown), [0.5, 0.5, 0.5]);
        assert_eq!(score(&[false; 2], &[false], &[false; 2], &[true]), [1.0, 1.0, 1.0]);
    }

    #[test]
    fn truth_of_a_cycle() {
        // 0 -> 1 -> 2 -> 0, base 0, each edge 1 J: 1 needs 1 + 2 = 3, 2 needs 2 + 1 = 3.
        let rows = [0i64, 1, 2];
        let cols = [1i64, 2, 0];
        let forward = Csr::build(3, &rows, &cols).unwrap();
        let reverse = Csr::build(3, &cols, &rows).unwrap();
        let (tail, head) = ([0u32, 1, 2], [1u32, 2, 0]);
        let g = Rooted { forward: &forward, reverse: &reverse, tail: &tail, head: &head, base: 0 };
        let w = [1.0; 3];
        assert_eq!(truth(&g, &w, &w, 3.0, f64::INFINITY, 1e-9), (vec![false, true, true], vec![true; 3]));
        assert_eq!(truth(&g, &w, &w, 2.5, f64::INFINITY, 1e-9), (vec![false; 3], vec![false; 3]));
    }
}
