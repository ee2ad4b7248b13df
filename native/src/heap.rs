//! The indexed 4-ary heap behind [`crate::dijkstra::solve`]: one entry per queued node, its
//! key lowered in place (decrease-key) instead of queueing a second pair.
//!
//! Keys are `(dist[v], v)` ordered by distance, then the **larger** node id first: the
//! order of scipy 1.17's queue of `(distance, node)` pairs. Every node appears once, so the
//! keys are distinct and any exact priority queue pops them in one order: the node the lazy
//! binary heap of pairs would settle next is the unscanned one of smallest key, which is this
//! heap's top (a stale pair of the lazy heap is larger than its node's current one). Trees
//! are therefore the same bits; `cargo test` checks it against the lazy heap.

const ABSENT: u32 = u32::MAX;
const ARITY: usize = 4;

/// A min-heap of nodes keyed by `dist`, with each node's position for decrease-key.
pub struct IndexedHeap {
    nodes: Vec<u32>,
    pos: Vec<u32>,
}

/// Whether `a` comes before `b`: smaller distance, then larger id (distances are never NaN).
#[inline]
fn before(dist: &[f64], a: u32, b: u32) -> bool {
    let (da, db) = (dist[a as usize], dist[b as usize]);
    (da < db) | ((da == db) & (a > b)) // no short-circuit: fewer mispredicted branches
}

impl IndexedHeap {
    /// An empty heap for nodes `0..n`.
    pub fn new(n: usize) -> Self {
        IndexedHeap { nodes: Vec::with_capacity(64), pos: vec![ABSENT; n] }
    }

    /// Queue `v` at `dist[v]`, or move it up after its distance was lowered.
    pub fn push_or_decrease(&mut self, dist: &[f64], v: usize) {
        let at = self.pos[v];
        let i = if at == ABSENT {
            self.nodes.push(v as u32);
            self.nodes.len() - 1
        } else {
            at as usize
        };
        self.sift_up(dist, i, v as u32);
    }

    /// The node of smallest key, removed.
    pub fn pop(&mut self, dist: &[f64]) -> Option<usize> {
        let top = *self.nodes.first()?;
        let last = self.nodes.pop()?;
        self.pos[top as usize] = ABSENT;
        if !self.nodes.is_empty() {
            self.sift_down(dist, last);
        }
        Some(top as usize)
    }

    fn sift_up(&mut self, dist: &[f64], mut i: usize, v: u32) {
        while i > 0 {
            let parent = (i - 1) / ARITY;
            let p = self.nodes[parent];
            if !before(dist, v, p) {
                break;
            }
            self.nodes[i] = p;
            self.pos[p as usize] = i as u32;
            i = parent;
        }
        self.nodes[i] = v;
        self.pos[v as usize] = i as u32;
    }

    /// Put `v` at the root and move it down to its place.
    fn sift_down(&mut self, dist: &[f64], v: u32) {
        let len = self.nodes.len();
        let mut i = 0;
        loop {
            let first = ARITY * i + 1;
            if first >= len {
                break;
            }
            let mut best = first;
            for c in first + 1..(first + ARITY).min(len) {
                // A select, not a jump: which child wins is a coin toss for the predictor.
                best = if before(dist, self.nodes[c], self.nodes[best]) { c } else { best };
            }
            let b = self.nodes[best];
            if !before(dist, b, v) {
                break;
            }
            self.nodes[i] = b;
            self.pos[b as usize] = i as u32;
            i = best;
        }
        self.nodes[i] = v;
        self.pos[v as usize] = i as u32;
    }
}
