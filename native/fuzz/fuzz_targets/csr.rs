//! `Csr::build` on any edge list: an error or a well-formed CSR, never a panic.
#![no_main]

use dronerange_native::dijkstra::Csr;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&n, rest)) = data.split_first() else { return };
    let n = usize::from(n) % 40; // 0 is a valid input too: it must be refused
    // Ids as signed bytes, so negative and out-of-range ends are fuzzed as well as good ones.
    let ends: Vec<i64> = rest.iter().map(|&b| i64::from(b as i8)).collect();
    let (rows, cols) = ends.split_at(ends.len() / 2);
    let cols = &cols[..rows.len().min(cols.len())];
    let rows = &rows[..cols.len()];
    let Ok(csr) = Csr::build(n, rows, cols) else { return };
    assert_eq!(csr.n_nodes(), n);
    assert_eq!(csr.indptr[n], rows.len());
    let mut seen = vec![false; rows.len()];
    for u in 0..n {
        let row = &csr.indices[csr.indptr[u]..csr.indptr[u + 1]];
        assert!(row.windows(2).all(|p| p[0] < p[1]), "row {u} not strictly ascending");
        for j in csr.indptr[u]..csr.indptr[u + 1] {
            let e = csr.edge[j] as usize;
            assert!(!seen[e], "edge {e} twice");
            seen[e] = true;
            assert_eq!((rows[e], cols[e]), (u as i64, i64::from(csr.indices[j])));
        }
    }
    assert!(seen.iter().all(|&s| s));
});
