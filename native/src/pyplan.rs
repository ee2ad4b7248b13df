//! The Python class `dronerange_native.Plan`: a request's mean trees and the trips on them.
//!
//! Built by `Plan(kernel, loaded_mean, empty_mean, base, limit)` (checked as the kernel's
//! trees are); `trip` and `expansion` check their moments (lengths, NaN, negative
//! variances) and node ids, and raise `ValueError` on bad input, never a crash.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use numpy::PyReadonlyArray1;

use crate::evaluate::TripMoments;
use crate::plan::{trip_sums, MeanTrees};
use crate::python::{check_limit, Kernel, MomentArrays};

/// A trip as it goes back to Python: outbound and return edges (flight order), mean, variance.
type TripOut = (Vec<usize>, Vec<usize>, f64, f64);

/// The belief's two mean trees of one request and the trips a strategy tests on them.
#[pyclass(frozen, module = "dronerange_native")]
pub struct Plan {
    kernel: Py<Kernel>,
    base: usize,
    trees: MeanTrees,
}

impl Plan {
    /// The two mean trees (for the evaluation of the same request).
    pub(crate) fn trees(&self) -> &MeanTrees {
        &self.trees
    }

    /// Whether this plan was solved on `kernel` from `base`.
    pub(crate) fn is_of(&self, kernel: &Kernel, base: usize) -> bool {
        std::ptr::eq(self.kernel.get(), kernel) && self.base == base
    }

    fn sums(m: &TripMoments, out: &[usize], back: &[usize]) -> (f64, f64) {
        trip_sums(m.loaded_mean, m.loaded_var, m.empty_mean, m.empty_var, out, back)
    }
}

#[pymethods]
impl Plan {
    /// The mean trees of `loaded_mean` (outbound) and `empty_mean` (return) from `base`.
    #[new]
    fn new(
        py: Python<'_>,
        kernel: Bound<'_, Kernel>,
        loaded_mean: PyReadonlyArray1<'_, f64>,
        empty_mean: PyReadonlyArray1<'_, f64>,
        base: i64,
        limit: f64,
    ) -> PyResult<Self> {
        let k = kernel.get();
        let loaded = k.check_weights(&loaded_mean, "loaded_mean")?;
        let empty = k.check_weights(&empty_mean, "empty_mean")?;
        let base = k.check_node(base, "base")?;
        let limit = check_limit(limit)?;
        let trees = py.detach(|| MeanTrees::solve(&k.forward, &k.reverse, loaded, empty, base, limit));
        Ok(Plan { kernel: kernel.unbind(), base, trees })
    }

    /// Whether the outbound tree reaches `out_node` and the return tree `back_node`.
    fn reaches(&self, out_node: i64, back_node: i64) -> PyResult<bool> {
        let k = self.kernel.get();
        let (a, b) = (k.check_node(out_node, "out_node")?, k.check_node(back_node, "back_node")?);
        Ok(self.trees.reaches(a, b))
    }

    /// The two tree paths of `destination` in flight order (`Tree.edges_to` on both trees;
    /// empty where a tree does not reach it).
    fn paths(&self, destination: i64) -> PyResult<(Vec<usize>, Vec<usize>)> {
        let d = self.kernel.get().check_node(destination, "destination")?;
        Ok((self.trees.path(true, d), self.trees.path(false, d)))
    }

    /// `out.dist[destination] + back.dist[destination]`: the trip's tree distance.
    fn distance(&self, destination: i64) -> PyResult<f64> {
        let d = self.kernel.get().check_node(destination, "destination")?;
        Ok(self.trees.out.dist[d] + self.trees.back.dist[d])
    }

    /// The mean-shortest trip to `destination` with its mean and variance under `moments`
    /// (`Tree.edges_to` on both trees, then `PlanningContext.moments`), or None where a
    /// tree does not reach it.
    fn trip(&self, moments: MomentArrays<'_>, destination: i64) -> PyResult<Option<TripOut>> {
        let k = self.kernel.get();
        let m = k.check_moments(&moments, "moments")?;
        let d = k.check_node(destination, "destination")?;
        if !self.trees.reaches(d, d) {
            return Ok(None);
        }
        let (out, back) = (self.trees.path(true, d), self.trees.path(false, d));
        let (mean, var) = Plan::sums(&m, &out, &back);
        Ok(Some((out, back, mean, var)))
    }

    /// Frontier's expansion via `via_in -> destination -> via_out`: the mean and variance of
    /// `rho1 + rho2` (the paths to `via_in` and from `via_out`), then the whole trip's edges,
    /// mean and variance; None where a tree does not reach `via_in` or `via_out`.
    fn expansion(&self, moments: MomentArrays<'_>, destination: i64, via_in: i64, via_out: i64
                 ) -> PyResult<Option<(f64, f64, TripOut)>> {
        let k = self.kernel.get();
        let m = k.check_moments(&moments, "moments")?;
        let d = k.check_node(destination, "destination")?;
        let (a, b) = (k.check_node(via_in, "via_in")?, k.check_node(via_out, "via_out")?);
        if !self.trees.reaches(a, b) {
            return Ok(None);
        }
        let edge = |u: usize, v: usize| -> PyResult<usize> {
            let row = k.forward.indptr[u]..k.forward.indptr[u + 1];
            row.into_iter()
                .find(|&j| k.forward.indices[j] as usize == v)
                .map(|j| k.forward.edge[j] as usize)
                .ok_or_else(|| PyValueError::new_err(format!("no edge {u} -> {v}")))
        };
        let (into, out_of) = (edge(a, d)?, edge(d, b)?);
        let (mut out, rho2) = (self.trees.path(true, a), self.trees.path(false, b));
        let (mean, var) = Plan::sums(&m, &out, &rho2);
        out.push(into);
        let mut back = Vec::with_capacity(rho2.len() + 1);
        back.push(out_of);
        back.extend_from_slice(&rho2);
        let (full_mean, full_var) = Plan::sums(&m, &out, &back);
        Ok(Some((mean, var, (out, back, full_mean, full_var))))
    }
}
