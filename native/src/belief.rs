//! A belief's bucket vectors, in the operation order of `dronerange.belief`.
//!
//! A bucket's means are the prior's ratios times a per-edge scale, plus (once the
//! regression is active) the folded model terms of the `paper` belief, `w L a + w L cos d b`;
//! then the measured edges take their mean energies (the sum over the count, variance 0) and
//! every mean is raised to
//! the floor `min_mu`. Each element is the reference's numpy expression on the same operands
//! in the same order (`((prior * scale) + wl * a) + wl_cos * b`, no fused multiply-add), so
//! the vectors are the reference's bit for bit.

/// How a bucket's means come from its prior ratios `r` and the per-edge `scale`.
pub enum Terms<'a> {
    /// Before the regression: `r * scale`.
    Prior,
    /// The `paper` belief's fold: `((r * scale) + wl * a) + wl_cos * b` (`scale = (1 - w) k L`,
    /// `wl = w L`, `wl_cos = w L cos d`, the bucket's line `a + b cos d`).
    Fold { wl: &'a [f64], wl_cos: &'a [f64], a: f64, b: f64 },
    /// The plain blend of `Belief.blended`: `(1 - w) * (r * scale) + w * model` (`scale = k L`).
    Blend { one_minus_w: &'a [f64], w: &'a [f64], model: &'a [f64] },
}

/// One bucket's inputs: the prior's ratios, its terms, and per edge the measured joules'
/// sum and count (an edge with a count above 0 is known).
pub struct Bucket<'a> {
    pub prior: &'a [f64],
    pub terms: Terms<'a>,
    pub known_total: &'a [f64],
    pub known_count: &'a [i64],
}

/// numpy's `maximum` of two numbers without NaN handling differences: NaN propagates from `x`.
fn maximum(x: f64, floor: f64) -> f64 {
    if x >= floor || x.is_nan() {
        x
    } else {
        floor
    }
}

/// Means and variances of each bucket, as `Belief._fill` leaves them: rows of `scale.len()`.
///
/// `scale` multiplies the prior's ratios (see [`Terms`]), `shared_var` is every bucket's
/// variance before the measured edges, `min_mu` the floor. All slices have `scale.len()`
/// entries (checked by the caller).
pub fn bucket_rows(buckets: &[Bucket], scale: &[f64], shared_var: &[f64], min_mu: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let e = scale.len();
    let mut mu = Vec::with_capacity(buckets.len() * e);
    let mut var = Vec::with_capacity(buckets.len() * e);
    for bucket in buckets {
        let start = mu.len();
        let r = bucket.prior;
        match bucket.terms {
            Terms::Prior => mu.extend((0..e).map(|i| r[i] * scale[i])),
            Terms::Fold { wl, wl_cos, a, b } => {
                mu.extend((0..e).map(|i| ((r[i] * scale[i]) + wl[i] * a) + wl_cos[i] * b));
            }
            Terms::Blend { one_minus_w, w, model } => {
                mu.extend((0..e).map(|i| one_minus_w[i] * (r[i] * scale[i]) + w[i] * model[i]));
            }
        }
        var.extend_from_slice(shared_var);
        for (i, (&total, &count)) in bucket.known_total.iter().zip(bucket.known_count).enumerate() {
            if count > 0 {
                mu[start + i] = total / count as f64; // numpy: float64 / int64 as float64
                var[start + i] = 0.0;
            }
        }
        for (m, &floor) in mu[start..].iter_mut().zip(min_mu) {
            *m = maximum(*m, floor);
        }
    }
    (mu, var)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_fold_overlay_and_floor_in_order() {
        let prior = [1.0, 0.5, 1.5];
        let scale = [10.0, 10.0, 10.0];
        let wl = [0.0, 2.0, 4.0];
        let wl_cos = [0.0, 1.0, -1.0];
        let (half, model) = ([0.5; 3], [2.0, 4.0, 6.0]);
        let buckets = [
            Bucket { prior: &prior, terms: Terms::Prior, known_total: &[0.0, 0.0, 1.0], known_count: &[0, 0, 2] },
            Bucket {
                prior: &prior,
                terms: Terms::Fold { wl: &wl, wl_cos: &wl_cos, a: 3.0, b: 2.0 },
                known_total: &[0.0; 3],
                known_count: &[0; 3],
            },
            Bucket {
                prior: &prior,
                terms: Terms::Blend { one_minus_w: &half, w: &half, model: &model },
                known_total: &[21.0, 0.0, 0.0],
                known_count: &[3, 0, 0],
            },
        ];
        let (mu, var) = bucket_rows(&buckets, &scale, &[4.0, 4.0, 4.0], &[1.0, 1.0, 1.0]);
        // Row 0: prior * scale, edge 2 known at 1 / 2 = 0.5, raised to the floor 1.
        // Row 1: 10 + 0 + 0; 5 + 6 + 2 = 13; 15 + 12 - 2 = 25.
        // Row 2: edge 0 known (21 / 3 = 7, variance 0); 2.5 + 2 = 4.5; 7.5 + 3 = 10.5.
        assert_eq!(mu, vec![10.0, 5.0, 1.0, 10.0, 13.0, 25.0, 7.0, 4.5, 10.5]);
        assert_eq!(var, vec![4.0, 4.0, 0.0, 4.0, 4.0, 4.0, 0.0, 4.0, 4.0]);
    }

    #[test]
    fn maximum_keeps_nan_as_numpy_does() {
        assert!(maximum(f64::NAN, 1.0).is_nan());
        assert_eq!(maximum(0.5, 1.0), 1.0);
        assert_eq!(maximum(2.0, 1.0), 2.0);
    }
}
