//! Variance sums along tree paths in the Python reference's summation order.
//!
//! The reference (`dronerange.planning.jumping.path_sums`) sums by pointer jumping: each
//! round adds to every node's partial sum the partial sum of its current ancestor and jumps
//! that ancestor twice as far, until every ancestor is the sentinel (sum 0) past the root;
//! trees summed in one call share the rounds. The floating-point result depends on that
//! bracketing, so this module performs the same rounds on the same pairs: the sums are the
//! reference's bit for bit.

/// Each `values` (by edge id) summed along every path of each tree, in the reference's order.
///
/// `parents[i][v]` is node `v`'s tree parent (negative at the root and unreached nodes),
/// `edges[i][v]` its tree edge (-1 where none). All trees have `n` nodes and share the rounds.
/// The caller has checked the lengths and that every edge id is below `values[i].len()`.
pub fn path_sums(parents: &[&[i32]], edges: &[&[i64]], values: &[&[f64]], n: usize) -> Vec<Vec<f64>> {
    let sentinel = n;
    let mut acc: Vec<Vec<f64>> = Vec::with_capacity(parents.len());
    let mut anc: Vec<Vec<usize>> = Vec::with_capacity(parents.len());
    for ((parent, edge), value) in parents.iter().zip(edges).zip(values) {
        let mut a = vec![0.0; n + 1];
        let mut p = vec![sentinel; n + 1];
        for v in 0..n {
            if edge[v] >= 0 {
                a[v] = value[edge[v] as usize];
            }
            if parent[v] >= 0 {
                p[v] = parent[v] as usize;
            }
        }
        acc.push(a);
        anc.push(p);
    }
    let mut next_acc = vec![0.0; n + 1];
    let mut next_anc = vec![sentinel; n + 1];
    while anc.iter().any(|p| p.iter().any(|&u| u != sentinel)) {
        for (a, p) in acc.iter_mut().zip(anc.iter_mut()) {
            // `acc += acc[anc]; anc = anc[anc]`, both gathers read the old round.
            for v in 0..=n {
                next_acc[v] = a[v] + a[p[v]];
                next_anc[v] = p[p[v]];
            }
            std::mem::swap(a, &mut next_acc);
            std::mem::swap(p, &mut next_anc);
        }
    }
    acc.into_iter()
        .map(|mut a| {
            a.truncate(n);
            a
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_a_chain_with_the_doubling_brackets() {
        // 0 <- 1 <- 2 <- 3 (root 0), edge v-1 into v carries 10^-(v) style values.
        let parent = [-1, 0, 1, 2];
        let edge = [-1, 0, 1, 2];
        let values = [0.1, 0.2, 0.3];
        let sums = path_sums(&[&parent], &[&edge], &[&values], 4);
        // Round 1: [0, .1, .2, .3] + [0, 0, .1, .2]; round 2 adds the partial sums two up.
        let r1 = [0.0, 0.1, 0.2 + 0.1, 0.3 + 0.2];
        let expected = [0.0, r1[1], r1[2] + 0.0, r1[3] + r1[1]];
        assert_eq!(sums[0], expected);
    }

    #[test]
    fn unreached_nodes_sum_to_zero_and_trees_share_rounds() {
        let deep = [-1, 0, 1, 2, 3];
        let deep_edge = [-1, 0, 1, 2, 3];
        let flat = [-9999, 0, 0, -9999, 0];
        let flat_edge = [-1, 0, 1, -1, 3];
        let values = [1.0, 2.0, 4.0, 8.0];
        let sums = path_sums(&[&deep, &flat], &[&deep_edge, &flat_edge], &[&values, &values], 5);
        assert_eq!(sums[0], vec![0.0, 1.0, 3.0, 7.0, 15.0]);
        assert_eq!(sums[1], vec![0.0, 1.0, 2.0, 0.0, 8.0]);
    }
}
