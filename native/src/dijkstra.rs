//! Shortest-path trees in exactly the order of scipy 1.17's `csgraph.dijkstra`.
//!
//! scipy 1.17 runs Dijkstra on a priority queue of `(distance, node)` pairs with lazy
//! deletion: the node with the smallest distance is scanned next, ties going to the *larger*
//! node id (measured on scipy 1.17.1); a node's distance and predecessor change only on a
//! strictly smaller distance than the one it has (`inf` at first, so an edge of weight `inf`
//! never reaches a node); a neighbour enters the queue only when `distance + weight <= limit`. The settling order is
//! therefore fixed by the pairs alone, and so are the predecessors among ties: the first
//! node in that order that reaches the minimum. This module does the same with a binary
//! heap of the same pairs, so its distances and predecessors are scipy's bit for bit (the
//! Python tests compare them on tie-heavy graphs).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::heap::IndexedHeap;

/// The "no predecessor" mark of scipy's predecessor arrays.
pub const NO_PRED: i32 = -9999;

/// One direction of a graph in CSR form: row `u`'s neighbours `indices[indptr[u]..indptr[u+1]]`,
/// ascending, and the edge id of each CSR position (weights are indexed by edge id).
#[derive(Debug, Clone)]
pub struct Csr {
    pub indptr: Vec<usize>,
    pub indices: Vec<u32>,
    pub edge: Vec<u32>,
}

impl Csr {
    /// Nodes of the graph.
    pub fn n_nodes(&self) -> usize {
        self.indptr.len() - 1
    }

    /// The CSR of edges `rows[e] -> cols[e]`, rows then columns ascending, or why it cannot be.
    ///
    /// Every id must be below `n`, and no (row, column) pair may repeat: a tree edge is then
    /// named by its two ends, as the Python reference assumes.
    pub fn build(n: usize, rows: &[i64], cols: &[i64]) -> Result<Csr, String> {
        if rows.len() != cols.len() {
            return Err(format!("{} edge tails but {} heads", rows.len(), cols.len()));
        }
        if n == 0 || n > u32::MAX as usize / 2 || rows.len() > u32::MAX as usize {
            return Err(format!("a graph of {n} nodes and {} edges is out of range", rows.len()));
        }
        for (e, (&r, &c)) in rows.iter().zip(cols).enumerate() {
            if r < 0 || c < 0 || r as usize >= n || c as usize >= n {
                return Err(format!("edge {e} ({r} -> {c}) names a node outside 0..{n}"));
            }
        }
        let mut order: Vec<u32> = (0..rows.len() as u32).collect();
        order.sort_by_key(|&e| (rows[e as usize], cols[e as usize]));
        let mut indptr = vec![0usize; n + 1];
        for &r in rows {
            indptr[r as usize + 1] += 1;
        }
        for u in 0..n {
            indptr[u + 1] += indptr[u];
        }
        let indices: Vec<u32> = order.iter().map(|&e| cols[e as usize] as u32).collect();
        for u in 0..n {
            let row = &indices[indptr[u]..indptr[u + 1]];
            if let Some(pair) = row.windows(2).find(|p| p[0] == p[1]) {
                return Err(format!("two edges {u} -> {}: parallel edges are not allowed", pair[0]));
            }
        }
        Ok(Csr { indptr, indices, edge: order })
    }
}

/// A solved tree: distances (`inf` beyond the limit), predecessors (`NO_PRED` at the root and
/// unreached nodes) and the edge id of each node's tree edge (-1 where none).
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub dist: Vec<f64>,
    pub pred: Vec<i32>,
    pub parent_edge: Vec<i64>,
}

#[derive(Clone, Copy)]
struct Entry {
    dist: f64,
    node: u32,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    /// Reversed on the distance, so that the max-heap pops the smallest distance first, and
    /// among equal distances the larger node id (as scipy 1.17 does). Distances
    /// are never NaN (weights are checked at the boundary), so `partial_cmp` is total here and,
    /// like C++'s `<` on doubles, takes -0.0 and 0.0 as equal.
    fn cmp(&self, other: &Self) -> Ordering {
        let by_dist = other.dist.partial_cmp(&self.dist).unwrap_or(Ordering::Equal);
        by_dist.then_with(|| self.node.cmp(&other.node))
    }
}

/// The first index where `bad` holds, by a branch-free pass first (the checks at the
/// boundary run on every array of every call; the scan for the index only on bad input).
pub fn first_bad(values: &[f64], bad: impl Fn(f64) -> bool) -> Option<usize> {
    let any = values.chunks(8).fold(false, |acc, chunk| chunk.iter().fold(acc, |a, &x| a | bad(x)));
    if any {
        values.iter().position(|&x| bad(x))
    } else {
        None
    }
}

/// NaN or below 0 (both tests evaluated: no branch).
pub fn negative_or_nan(x: f64) -> bool {
    x.is_nan() | (x < 0.0)
}

/// Whether every weight is a non-negative number (`inf` allowed), else the first bad one.
pub fn check_weights(weights: &[f64]) -> Result<(), String> {
    match first_bad(weights, negative_or_nan) {
        None => Ok(()),
        Some(e) => Err(format!("weight of edge {e} is {} (weights must be >= 0, not NaN)", weights[e])),
    }
}

/// The tree from `source` over `csr` with `weights` (by edge id), stopping at `limit`.
///
/// The caller has checked `weights` (length, [`check_weights`]) and `source`. An indexed
/// 4-ary heap ([`IndexedHeap`]) settles the nodes in the order of scipy's queue of pairs,
/// so the tree is [`solve_lazy`]'s (and scipy's) bit for bit.
pub fn solve(csr: &Csr, weights: &[f64], source: usize, limit: f64) -> Tree {
    let n = csr.n_nodes();
    let mut dist = vec![f64::INFINITY; n];
    let mut pred = vec![NO_PRED; n];
    let mut parent_edge = vec![-1i64; n];
    let mut heap = IndexedHeap::new(n);
    dist[source] = 0.0;
    heap.push_or_decrease(&dist, source);
    while let Some(v) = heap.pop(&dist) {
        let d = dist[v];
        for j in csr.indptr[v]..csr.indptr[v + 1] {
            let w = csr.indices[j] as usize;
            let next = d + weights[csr.edge[j] as usize];
            // A scanned neighbour never passes: its distance is at most d <= next (weights are
            // >= 0), so scipy's "not scanned" test is implied. Both comparisons are evaluated
            // (`&`, not `&&`): one branch per edge instead of two hard-to-predict ones.
            if (next <= limit) & (dist[w] > next) {
                dist[w] = next;
                pred[w] = v as i32;
                parent_edge[w] = i64::from(csr.edge[j]);
                heap.push_or_decrease(&dist, w);
            }
        }
    }
    Tree { dist, pred, parent_edge }
}

/// The same tree by the textbook lazy binary heap of `(distance, node)` pairs, scipy's own
/// scheme: the floor `benchmarks/bench_requests.py` measures requests against (issue 21's
/// "binary-heap Dijkstra"), and the reference [`solve`] is tested against.
pub fn solve_lazy(csr: &Csr, weights: &[f64], source: usize, limit: f64) -> Tree {
    let n = csr.n_nodes();
    let mut dist = vec![f64::INFINITY; n];
    let mut pred = vec![NO_PRED; n];
    let mut parent_edge = vec![-1i64; n];
    let mut scanned = vec![false; n];
    let mut heap = BinaryHeap::with_capacity(64);
    dist[source] = 0.0;
    heap.push(Entry { dist: 0.0, node: source as u32 });
    while let Some(Entry { dist: d, node }) = heap.pop() {
        let v = node as usize;
        if scanned[v] {
            continue; // a stale pair: v was scanned at a smaller distance
        }
        scanned[v] = true;
        for j in csr.indptr[v]..csr.indptr[v + 1] {
            let w = csr.indices[j] as usize;
            if scanned[w] {
                continue;
            }
            let next = d + weights[csr.edge[j] as usize];
            if next <= limit && dist[w] > next {
                dist[w] = next;
                pred[w] = v as i32;
                parent_edge[w] = i64::from(csr.edge[j]);
                heap.push(Entry { dist: next, node: w as u32 });
            }
        }
    }
    // Every queued pair is popped, so every finite distance is a scanned node's, as in scipy.
    Tree { dist, pred, parent_edge }
}

/// Nodes reachable from any of `sources` over the edges with `mask[e]` (by edge id).
pub fn reachable(csr: &Csr, mask: &[bool], sources: &[usize]) -> Vec<bool> {
    let mut seen = vec![false; csr.n_nodes()];
    let mut stack: Vec<usize> = Vec::new();
    for &s in sources {
        if !seen[s] {
            seen[s] = true;
            stack.push(s);
        }
    }
    while let Some(v) = stack.pop() {
        for j in csr.indptr[v]..csr.indptr[v + 1] {
            let w = csr.indices[j] as usize;
            if mask[csr.edge[j] as usize] && !seen[w] {
                seen[w] = true;
                stack.push(w);
            }
        }
    }
    seen
}

/// Whether edge `start -> end` closes its distance gap: `|start + weight - end| <= rtol
/// max(end, 1)` and `end` finite, in the operation order of the reference's `tight_edges`.
fn tight(start: f64, weight: f64, end: f64, rtol: f64) -> bool {
    end.is_finite() && ((start + weight) - end).abs() <= end.max(1.0) * rtol
}

/// The inputs of [`optimal_edges`]: per node distances and the reachable destinations,
/// per edge (by id) the two legs' weights and ends.
pub struct OptimalInput<'a> {
    pub tail: &'a [u32],
    pub head: &'a [u32],
    pub loaded: &'a [f64],
    pub empty: &'a [f64],
    pub out_dist: &'a [f64],
    pub back_dist: &'a [f64],
    pub reachable: &'a [bool],
    pub rtol: f64,
}

/// Edges on some optimal outbound or return walk to a reachable destination (ties count),
/// as the reference's `planning.optimal_edges`: tight edges that lead to (outbound) or come
/// from (return) a reachable destination through tight edges. `forward` and `reverse` are
/// the graph's two CSRs. A set, so the search order does not matter.
pub fn optimal_edges(forward: &Csr, reverse: &Csr, x: &OptimalInput) -> Vec<bool> {
    let m = x.tail.len();
    let targets: Vec<usize> = (0..x.reachable.len()).filter(|&v| x.reachable[v]).collect();
    if targets.is_empty() {
        return vec![false; m];
    }
    let (mut tight_out, mut tight_back) = (vec![false; m], vec![false; m]);
    for e in 0..m {
        let (u, v) = (x.tail[e] as usize, x.head[e] as usize);
        tight_out[e] = tight(x.out_dist[u], x.loaded[e], x.out_dist[v], x.rtol);
        tight_back[e] = tight(x.back_dist[v], x.empty[e], x.back_dist[u], x.rtol);
    }
    let leads = reachable(reverse, &tight_out, &targets); // nodes that reach a target
    let comes = reachable(forward, &tight_back, &targets); // nodes a target reaches
    (0..m)
        .map(|e| {
            (tight_out[e] && leads[x.head[e] as usize]) || (tight_back[e] && comes[x.tail[e] as usize])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The O(n^2) textbook Dijkstra with the same order spelled out: scan the unscanned
    /// node of smallest finite distance, the larger id among ties; relax on strictly smaller
    /// distances within the limit.
    fn slow(n: usize, edges: &[(usize, usize, f64)], source: usize, limit: f64) -> (Vec<f64>, Vec<i32>) {
        let mut dist = vec![f64::INFINITY; n];
        let mut scanned = vec![false; n];
        let mut pred = vec![NO_PRED; n];
        dist[source] = 0.0;
        loop {
            let next = (0..n)
                .filter(|&v| dist[v].is_finite() && !scanned[v])
                .min_by(|&a, &b| dist[a].partial_cmp(&dist[b]).unwrap().then(b.cmp(&a)));
            let Some(v) = next else { break };
            scanned[v] = true;
            let mut out: Vec<_> = edges.iter().filter(|e| e.0 == v).collect();
            out.sort_by_key(|e| e.1);
            for &&(_, w, wt) in &out {
                let nd = dist[v] + wt;
                if !scanned[w] && nd <= limit && dist[w] > nd {
                    dist[w] = nd;
                    pred[w] = v as i32;
                }
            }
        }
        (dist, pred)
    }

    fn graph(edges: &[(usize, usize, f64)], n: usize) -> (Csr, Vec<f64>) {
        let rows: Vec<i64> = edges.iter().map(|e| e.0 as i64).collect();
        let cols: Vec<i64> = edges.iter().map(|e| e.1 as i64).collect();
        let csr = Csr::build(n, &rows, &cols).unwrap();
        (csr, edges.iter().map(|e| e.2).collect())
    }

    #[test]
    fn ties_go_to_the_larger_node_id() {
        // 0 -> {1, 2} -> 3 with equal weights: 2 is scanned first and is 3's predecessor
        // (scipy 1.17.1 gives the same on this graph).
        let edges = [(0, 2, 1.0), (0, 1, 1.0), (2, 3, 1.0), (1, 3, 1.0)];
        let (csr, w) = graph(&edges, 4);
        let tree = solve(&csr, &w, 0, f64::INFINITY);
        assert_eq!(tree.dist, vec![0.0, 1.0, 1.0, 2.0]);
        assert_eq!(tree.pred, vec![NO_PRED, 0, 0, 2]);
        // Edge ids are input positions: 0 -> 1 is edge 1, 2 -> 3 is edge 2.
        assert_eq!(tree.parent_edge, vec![-1, 1, 0, 2]);
    }

    #[test]
    fn an_infinite_weight_reaches_nothing() {
        let edges = [(0, 1, f64::INFINITY), (0, 2, 1.0), (2, 1, f64::INFINITY)];
        let (csr, w) = graph(&edges, 3);
        let tree = solve(&csr, &w, 0, f64::INFINITY);
        assert_eq!(tree.dist, vec![0.0, f64::INFINITY, 1.0]);
        assert_eq!(tree.pred, vec![NO_PRED, NO_PRED, 0]);
    }

    #[test]
    fn the_limit_keeps_nodes_beyond_it_out() {
        let edges = [(0, 1, 1.0), (1, 2, 1.0), (2, 0, 1.0)];
        let (csr, w) = graph(&edges, 3);
        let tree = solve(&csr, &w, 0, 1.0);
        assert_eq!(tree.dist, vec![0.0, 1.0, f64::INFINITY]);
        assert_eq!(tree.pred, vec![NO_PRED, 0, NO_PRED]);
    }

    #[test]
    fn equals_the_slow_dijkstra_on_pseudo_random_tie_heavy_graphs() {
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..3000 {
            let n = 2 + (next() % if case < 300 { 12 } else { 60 }) as usize;
            let mut edges = Vec::new();
            for u in 0..n {
                for v in 0..n {
                    if u != v && next() % 3 == 0 {
                        edges.push((u, v, (next() % 4) as f64 * 0.5));
                    }
                }
            }
            let source = (next() % n as u64) as usize;
            let limit = if case % 2 == 0 { f64::INFINITY } else { (next() % 6) as f64 * 0.5 };
            let (csr, w) = graph(&edges, n);
            let tree = solve(&csr, &w, source, limit);
            assert_eq!(tree, solve_lazy(&csr, &w, source, limit), "case {case}");
            let (dist, pred) = slow(n, &edges, source, limit);
            assert_eq!(tree.pred, pred, "case {case}");
            assert_eq!(tree.dist, dist, "case {case}");
            for v in 0..n {
                if tree.pred[v] >= 0 {
                    let e = tree.parent_edge[v] as usize;
                    assert_eq!((edges[e].0, edges[e].1), (tree.pred[v] as usize, v));
                }
            }
        }
    }

    #[test]
    fn bad_graphs_and_weights_are_refused() {
        assert!(Csr::build(3, &[0, 0], &[1, 1]).unwrap_err().contains("parallel"));
        assert!(Csr::build(3, &[0], &[3]).unwrap_err().contains("outside"));
        assert!(Csr::build(3, &[0, 1], &[1]).is_err());
        assert!(check_weights(&[1.0, f64::NAN]).unwrap_err().contains("edge 1"));
        assert!(check_weights(&[-1.0]).is_err());
        assert!(check_weights(&[0.0, f64::INFINITY]).is_ok());
    }

    #[test]
    fn optimal_edges_keep_both_tied_walks() {
        // 0 -> 1 -> 3 and 0 -> 2 -> 3 tie (base 0); 3 -> 0 returns; 1 -> 2 is a detour.
        let tail = [0u32, 0, 1, 1, 2, 3];
        let head = [1u32, 2, 2, 3, 3, 0];
        let rows: Vec<i64> = tail.iter().map(|&t| i64::from(t)).collect();
        let cols: Vec<i64> = head.iter().map(|&h| i64::from(h)).collect();
        let forward = Csr::build(4, &rows, &cols).unwrap();
        let reverse = Csr::build(4, &cols, &rows).unwrap();
        let loaded = [1.0, 1.0, 5.0, 1.0, 1.0, 1.0];
        let input = OptimalInput {
            tail: &tail,
            head: &head,
            loaded: &loaded,
            empty: &loaded,
            out_dist: &[0.0, 1.0, 1.0, 2.0],
            back_dist: &[0.0, 2.0, 2.0, 1.0],
            reachable: &[false, false, false, true],
            rtol: 1e-9,
        };
        let edges = optimal_edges(&forward, &reverse, &input);
        assert_eq!(edges, vec![true, true, false, true, true, true]);
        let none = OptimalInput { reachable: &[false; 4], ..input };
        assert_eq!(optimal_edges(&forward, &reverse, &none), vec![false; 6]);
    }

    #[test]
    fn reachable_follows_masked_edges_only() {
        let (csr, _) = graph(&[(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)], 4);
        assert_eq!(reachable(&csr, &[true, false, true], &[0]), vec![true, true, false, false]);
        assert_eq!(reachable(&csr, &[true, true, true], &[2]), vec![false, false, true, true]);
    }
}
