//! The engine's tree against the textbook lazy heap, and the tree's own invariants.
//!
//! `dijkstra::solve` (an indexed 4-ary heap) claims the tree of `solve_lazy` (scipy's
//! scheme) bit for bit, ties included; weights come from a small palette (ties, zeros,
//! `inf`, NaN, negatives) or raw bits. Bad weights must be refused by `check_weights`.
#![no_main]

use dronerange_native::dijkstra::{check_weights, solve, solve_lazy, Csr, NO_PRED};
use dronerange_native::plan::MeanTrees;
use libfuzzer_sys::fuzz_target;

const PALETTE: [f64; 12] =
    [0.0, 0.5, 1.0, 1.0, 2.0, 3.0, 0.1, 0.2, 0.30000000000000004, f64::INFINITY, f64::NAN, -1.0];

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let n = usize::from(data[0]) % 24 + 1;
    let source = usize::from(data[1]) % n;
    let limit = match data[2] % 4 {
        0 => f64::INFINITY,
        k => f64::from(k) * 1.5,
    };
    let raw = data[3] % 5 == 0;
    let mut rows = Vec::new();
    let mut cols = Vec::new();
    let mut weights = Vec::new();
    let mut used = std::collections::HashSet::new();
    let mut rest = &data[4..];
    while rest.len() >= 3 && rows.len() < 96 {
        let (u, v) = (usize::from(rest[0]) % n, usize::from(rest[1]) % n);
        let w = if raw && rest.len() >= 10 {
            let bits = u64::from_le_bytes(rest[2..10].try_into().unwrap());
            rest = &rest[10..];
            f64::from_bits(bits)
        } else {
            let w = PALETTE[usize::from(rest[2]) % PALETTE.len()];
            rest = &rest[3..];
            w
        };
        if u != v && used.insert((u, v)) {
            rows.push(u as i64);
            cols.push(v as i64);
            weights.push(w);
        }
    }
    let csr = Csr::build(n, &rows, &cols).expect("distinct in-range edges build");
    if check_weights(&weights).is_err() {
        assert!(weights.iter().any(|w| w.is_nan() || *w < 0.0), "a good weight refused");
        return;
    }
    let tree = solve(&csr, &weights, source, limit);
    let lazy = solve_lazy(&csr, &weights, source, limit);
    let bits = |d: &[f64]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&tree.dist), bits(&lazy.dist), "distances differ");
    assert_eq!(tree.pred, lazy.pred, "predecessors differ");
    assert_eq!(tree.parent_edge, lazy.parent_edge, "tree edges differ");
    assert_eq!(tree.dist[source], 0.0);
    for v in 0..n {
        let d = tree.dist[v];
        assert!(d <= limit || d == f64::INFINITY, "node {v} beyond the limit: {d}");
        if v == source || tree.pred[v] == NO_PRED {
            continue;
        }
        let (p, e) = (tree.pred[v] as usize, tree.parent_edge[v] as usize);
        assert_eq!((rows[e], cols[e]), (p as i64, v as i64), "tree edge of {v} is not p -> v");
        assert_eq!(d.to_bits(), (tree.dist[p] + weights[e]).to_bits());
    }
    // No edge improves a settled distance (within the limit).
    for (e, (&u, &v)) in rows.iter().zip(&cols).enumerate() {
        let through = tree.dist[u as usize] + weights[e];
        if through <= limit {
            assert!(tree.dist[v as usize] <= through, "edge {e} relaxes {v}");
        }
    }
    // A path walked back from a reached node ends at the base, one edge per step.
    let trees = MeanTrees { out: tree.clone(), back: tree };
    for v in (0..n).filter(|&v| trees.out.dist[v] != f64::INFINITY) {
        let path = trees.path(true, v);
        let mut at = source;
        for &e in &path {
            assert_eq!(rows[e], at as i64);
            at = cols[e] as usize;
        }
        assert_eq!(at, v);
    }
});
