//! One flown leg into a belief's per-edge arrays, in the operation order of `Belief.update`.
//!
//! The leg's energies are added to the bucket's sums and counts in flight order (as
//! `np.add.at` does), its edges not flown before are marked flown, and every edge's distance
//! to the nearest flown edge is lowered by the new ones: the squared midpoint distance
//! `dx * dx + dy * dy` (no fused multiply-add), its minimum over the new edges, one square
//! root, then the minimum with the old distance. Minima of numbers without NaN (nor negative
//! zeros: squares and distances) do not depend on their order, so this is
//! `Belief._note_flown_everywhere` bit for bit.

/// The per-edge arrays a leg changes (all `mid_x.len()` long, checked by the caller).
pub struct Learned<'a> {
    pub total: &'a mut [f64],
    pub count: &'a mut [i64],
    pub flown: &'a mut [bool],
    pub nearest: &'a mut [f64],
}

/// Learn one leg: `edges` (ids below `mid_x.len()`, checked by the caller) with `energy`.
///
/// Returns the edges flown for the first time, ascending and without repeats.
pub fn learn_leg(arrays: Learned, mid_x: &[f64], mid_y: &[f64], edges: &[usize], energy: &[f64]) -> Vec<usize> {
    for (&edge, &joules) in edges.iter().zip(energy) {
        arrays.total[edge] += joules;
        arrays.count[edge] += 1;
    }
    let mut new: Vec<usize> = edges.iter().copied().filter(|&edge| !arrays.flown[edge]).collect();
    new.sort_unstable();
    new.dedup();
    for &edge in &new {
        arrays.flown[edge] = true;
    }
    if !new.is_empty() {
        // New edges outside, every edge inside: contiguous loops that LLVM vectorises.
        let mut best = vec![f64::INFINITY; mid_x.len()];
        for &b in &new {
            let (bx, by) = (mid_x[b], mid_y[b]);
            for ((d2, &x), &y) in best.iter_mut().zip(mid_x).zip(mid_y) {
                let (dx, dy) = (x - bx, y - by);
                *d2 = d2.min(dx * dx + dy * dy);
            }
        }
        for (nearest, d2) in arrays.nearest.iter_mut().zip(best) {
            *nearest = nearest.min(d2.sqrt());
        }
    }
    new
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_counts_flown_and_nearest_by_hand() {
        // Three edges with midpoints on a line at x = 0, 3, 10.
        let (mid_x, mid_y) = ([0.0, 3.0, 10.0], [0.0, 4.0, 0.0]);
        let (mut total, mut count) = ([0.0; 3], [0i64; 3]);
        let (mut flown, mut nearest) = ([false, false, true], [f64::INFINITY, f64::INFINITY, 0.0]);
        let arrays = Learned { total: &mut total, count: &mut count, flown: &mut flown, nearest: &mut nearest };
        // Edge 0 twice and edge 2 (flown already).
        let new = learn_leg(arrays, &mid_x, &mid_y, &[0, 2, 0], &[1.5, 2.0, 0.25]);
        assert_eq!(new, vec![0]);
        assert_eq!(total, [1.75, 0.0, 2.0]);
        assert_eq!(count, [2, 0, 1]);
        assert_eq!(flown, [true, false, true]);
        // Edge 1 is 5 m from edge 0 (3-4-5); edge 2 keeps its 0.
        assert_eq!(nearest, [0.0, 5.0, 0.0]);
    }

    #[test]
    fn a_leg_of_flown_edges_leaves_the_distances() {
        let (mut total, mut count) = ([0.0; 2], [0i64; 2]);
        let (mut flown, mut nearest) = ([true, true], [0.0, 0.0]);
        let arrays = Learned { total: &mut total, count: &mut count, flown: &mut flown, nearest: &mut nearest };
        assert!(learn_leg(arrays, &[0.0, 1.0], &[0.0, 0.0], &[1], &[3.0]).is_empty());
        assert_eq!(total, [0.0, 3.0]);
    }
}
