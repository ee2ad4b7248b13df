//! The Python module `dronerange_native`: the tree kernel behind `dronerange.engines`.
//!
//! Every input is checked here, before any index is used: array lengths against the graph,
//! weights for NaN and negative values, node ids against the node count, limits for NaN and
//! negative values. A bad input raises `ValueError` (a wrong dtype `TypeError`, from the
//! conversion); nothing here can panic on user data. The module holds no `unsafe` code.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::dijkstra::{self, Csr, OptimalInput};
use crate::evaluate::{self, Rooted, Rule, TripMoments};
use crate::jumping;
use crate::plan::MeanTrees;
use crate::pyplan::Plan;

fn value_error(message: String) -> PyErr {
    PyValueError::new_err(message)
}

fn slice<'a, T: numpy::Element>(array: &'a PyReadonlyArray1<'_, T>, name: &str) -> PyResult<&'a [T]> {
    array
        .as_slice()
        .map_err(|_| value_error(format!("{name} must be a contiguous 1-d array")))
}

/// The shortest-path trees of one graph (both directions), as the Python reference solves them.
#[pyclass(frozen, module = "dronerange_native")]
pub struct Kernel {
    pub(crate) forward: Csr,
    pub(crate) reverse: Csr,
    tail: Vec<u32>,
    head: Vec<u32>,
    n_nodes: usize,
    n_edges: usize,
}

/// One solved tree as it goes back to Python: distances, int32 predecessors, parent edges.
type TreeArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<i64>>);

impl Kernel {
    fn csr(&self, outbound: bool) -> &Csr {
        if outbound {
            &self.forward
        } else {
            &self.reverse
        }
    }

    pub(crate) fn check_node(&self, node: i64, name: &str) -> PyResult<usize> {
        if node < 0 || node as usize >= self.n_nodes {
            return Err(value_error(format!("{name} {node} is not a node id in 0..{}", self.n_nodes)));
        }
        Ok(node as usize)
    }

    pub(crate) fn check_weights<'a>(&self, weights: &'a PyReadonlyArray1<'_, f64>, name: &str) -> PyResult<&'a [f64]> {
        let w = slice(weights, name)?;
        if w.len() != self.n_edges {
            return Err(value_error(format!("{name} has {} entries, the graph {} edges", w.len(), self.n_edges)));
        }
        dijkstra::check_weights(w).map_err(|m| value_error(format!("{name}: {m}")))?;
        Ok(w)
    }
}

/// `Kernel(n_nodes, tail, head)`'s arguments, for pickling.
type KernelArgs<'py> = (i64, Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>);

/// Two boolean arrays (a node mask and an edge mask) as they go back to Python.
type MaskPair<'py> = (Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>);

/// The four arrays of a trip's moments as Python passes them (loaded mean, variance, empty
/// mean, variance).
pub(crate) type MomentArrays<'py> = (
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
);

impl Kernel {
    fn rooted(&self, base: usize) -> Rooted<'_> {
        Rooted { forward: &self.forward, reverse: &self.reverse, tail: &self.tail, head: &self.head, base }
    }

    fn check_edges<'a, T: numpy::Element>(&self, array: &'a PyReadonlyArray1<'_, T>, name: &str) -> PyResult<&'a [T]> {
        let s = slice(array, name)?;
        if s.len() != self.n_edges {
            return Err(value_error(format!("{name} has {} entries, the graph {} edges", s.len(), self.n_edges)));
        }
        Ok(s)
    }

    fn check_variance<'a>(&self, array: &'a PyReadonlyArray1<'_, f64>, name: &str) -> PyResult<&'a [f64]> {
        let v = self.check_edges(array, name)?;
        if let Some(e) = dijkstra::first_bad(v, dijkstra::negative_or_nan) {
            return Err(value_error(format!("{name}: variance of edge {e} is {} (must be >= 0, not NaN)", v[e])));
        }
        Ok(v)
    }

    pub(crate) fn check_moments<'a>(&self, m: &'a MomentArrays<'_>, name: &str) -> PyResult<TripMoments<'a>> {
        Ok(TripMoments {
            loaded_mean: self.check_weights(&m.0, &format!("{name} loaded mean"))?,
            loaded_var: self.check_variance(&m.1, &format!("{name} loaded variance"))?,
            empty_mean: self.check_weights(&m.2, &format!("{name} empty mean"))?,
            empty_var: self.check_variance(&m.3, &format!("{name} empty variance"))?,
        })
    }

    /// The learned mask of a trip's moments, `Phi` of the asked nodes from `ndtr`.
    #[allow(clippy::too_many_arguments)]
    fn learned_of(&self, py: Python<'_>, m: &TripMoments, base: usize, budget: f64, phi: f64,
                  rule: Rule, limit: f64, ndtr: &Bound<'_, PyAny>) -> PyResult<Vec<bool>> {
        self.learned_on(py, m, None, (base, budget, phi, rule, limit), ndtr)
    }

    /// [`Kernel::learned_of`] on the mean trees of `solved` when given (the same weights'
    /// trees, solved whole: a plan of this request under the same belief version).
    fn learned_on(&self, py: Python<'_>, m: &TripMoments, solved: Option<&MeanTrees>,
                  (base, budget, phi, rule, limit): (usize, f64, f64, Rule, f64),
                  ndtr: &Bound<'_, PyAny>) -> PyResult<Vec<bool>> {
        let g = self.rooted(base);
        let pending = py.detach(|| match solved {
            Some(trees) => {
                let (out_var, back_var) = evaluate::variance_sums(&trees.out, &trees.back, m);
                evaluate::learned_mask(&trees.out.dist, &out_var, &trees.back.dist, &back_var, budget, phi, rule)
            }
            None => {
                let [(out, out_var), (back, back_var)] = evaluate::belief_trees(&g, m, limit);
                evaluate::learned_mask(&out.dist, &out_var, &back.dist, &back_var, budget, phi, rule)
            }
        });
        let passes = if pending.ask.is_empty() {
            Vec::new()
        } else {
            let p = ndtr.call1((pending.z.clone().into_pyarray(py),))?;
            let p: PyReadonlyArray1<'_, f64> = p.extract()?;
            let p = slice(&p, "ndtr's result")?;
            if p.len() != pending.ask.len() {
                return Err(value_error(format!("ndtr returned {} values for {}", p.len(), pending.ask.len())));
            }
            p.iter().map(|&x| x >= phi).collect()
        };
        Ok(evaluate::settle(pending, &passes))
    }
}

fn check_budget(budget: f64) -> PyResult<f64> {
    if budget.is_nan() {
        return Err(value_error("budget_j must be a number, got NaN".into()));
    }
    Ok(budget)
}

/// The decision rule of `phi` and the shortcut's `(t, margin)` (None: every node needs Phi).
fn check_rule(phi: f64, near: Option<(f64, f64)>) -> PyResult<Rule> {
    if !(0.0..=1.0).contains(&phi) {
        return Err(value_error(format!("phi must be in [0, 1], got {phi}")));
    }
    match near {
        None => Ok(Rule::Full),
        Some((t, margin)) if t.is_finite() && margin.is_finite() && margin >= 0.0 => Ok(Rule::Near { t, margin }),
        Some((t, margin)) => Err(value_error(format!("near must be a finite t and margin >= 0, got ({t}, {margin})"))),
    }
}

fn check_rtol(rtol: f64) -> PyResult<f64> {
    if !(rtol.is_finite() && rtol >= 0.0) {
        return Err(value_error(format!("rtol must be a finite number >= 0, got {rtol}")));
    }
    Ok(rtol)
}

pub(crate) fn check_limit(limit: f64) -> PyResult<f64> {
    if limit.is_nan() || limit < 0.0 {
        return Err(value_error(format!("limit must be >= 0, got {limit}")));
    }
    Ok(limit)
}

#[pymethods]
impl Kernel {
    /// The kernel of a graph with `n_nodes` nodes and edges `tail[e] -> head[e]` (edge id `e`).
    #[new]
    fn new(n_nodes: i64, tail: PyReadonlyArray1<'_, i64>, head: PyReadonlyArray1<'_, i64>) -> PyResult<Self> {
        let (tail, head) = (slice(&tail, "tail")?, slice(&head, "head")?);
        if n_nodes < 1 {
            return Err(value_error(format!("a graph needs at least one node, got {n_nodes}")));
        }
        let n = n_nodes as usize;
        let forward = Csr::build(n, tail, head).map_err(value_error)?;
        let reverse = Csr::build(n, head, tail).map_err(value_error)?;
        let ids = |v: &[i64]| v.iter().map(|&x| x as u32).collect(); // checked by build
        Ok(Kernel { forward, reverse, tail: ids(tail), head: ids(head), n_nodes: n, n_edges: tail.len() })
    }

    /// Nodes of the graph.
    #[getter]
    fn n_nodes(&self) -> usize {
        self.n_nodes
    }

    /// Pickling: the kernel is rebuilt from its graph (`Kernel(n_nodes, tail, head)`), so
    /// copies of an environment or a world (SuperSuit's vector envs, sweep workers) carry it.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, KernelArgs<'py>)> {
        let py = slf.py();
        let k = slf.get();
        let ids = |v: &[u32]| v.iter().map(|&x| i64::from(x)).collect::<Vec<i64>>().into_pyarray(py);
        Ok((slf.get_type().into_any(), (k.n_nodes as i64, ids(&k.tail), ids(&k.head))))
    }

    /// The trees from `source` of each `(weights, outbound)` job, each stopped at its limit.
    ///
    /// Returns `(dist, pred32, parent_edge)` per job: scipy's distances and predecessors
    /// (`-9999` where none) and the tree edge at each node (-1 where none).
    fn solve<'py>(
        &self,
        py: Python<'py>,
        jobs: Vec<(PyReadonlyArray1<'py, f64>, bool)>,
        source: i64,
        limits: Vec<f64>,
    ) -> PyResult<Vec<TreeArrays<'py>>> {
        let source = self.check_node(source, "source")?;
        if limits.len() != jobs.len() {
            return Err(value_error(format!("{} jobs but {} limits", jobs.len(), limits.len())));
        }
        let mut work: Vec<(&[f64], bool, f64)> = Vec::with_capacity(jobs.len());
        for (i, (weights, outbound)) in jobs.iter().enumerate() {
            let w = self.check_weights(weights, &format!("weights of job {i}"))?;
            work.push((w, *outbound, check_limit(limits[i])?));
        }
        let trees: Vec<dijkstra::Tree> = py.detach(|| {
            work.iter()
                .map(|&(w, outbound, limit)| dijkstra::solve(self.csr(outbound), w, source, limit))
                .collect()
        });
        Ok(trees
            .into_iter()
            .map(|t| (t.dist.into_pyarray(py), t.pred.into_pyarray(py), t.parent_edge.into_pyarray(py)))
            .collect())
    }

    /// Each `values[i]` (by edge id) summed along every path of tree `i`, the trees sharing
    /// the pointer-jumping rounds (as one call of the reference's `path_sums`).
    fn path_sums<'py>(
        &self,
        py: Python<'py>,
        parents: Vec<PyReadonlyArray1<'py, i32>>,
        edges: Vec<PyReadonlyArray1<'py, i64>>,
        values: Vec<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Vec<Bound<'py, PyArray1<f64>>>> {
        if parents.len() != edges.len() || parents.len() != values.len() {
            return Err(value_error("path_sums needs as many parents, edges and values".into()));
        }
        let n = self.n_nodes;
        let (mut ps, mut es, mut vs) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..parents.len() {
            let p = slice(&parents[i], "parents")?;
            let e = slice(&edges[i], "edges")?;
            let v = slice(&values[i], "values")?;
            if p.len() != n || e.len() != n || v.len() != self.n_edges {
                return Err(value_error(format!(
                    "tree {i}: parents and edges need {n} entries and values {}", self.n_edges)));
            }
            if let Some(bad) = p.iter().position(|&u| u >= 0 && u as usize >= n) {
                return Err(value_error(format!("tree {i}: parent of node {bad} is out of range")));
            }
            if let Some(bad) = e.iter().position(|&x| x >= 0 && x as usize >= self.n_edges) {
                return Err(value_error(format!("tree {i}: edge of node {bad} is out of range")));
            }
            if let Some(bad) = (0..n).find(|&v| (p[v] >= 0) != (e[v] >= 0)) {
                return Err(value_error(format!("tree {i}: node {bad} has a parent without an edge or one without the other")));
            }
            if let Some(bad) = dijkstra::first_bad(v, f64::is_nan) {
                return Err(value_error(format!("tree {i}: value of edge {bad} is NaN")));
            }
            ps.push(p);
            es.push(e);
            vs.push(v);
        }
        let sums = py.detach(|| jumping::path_sums(&ps, &es, &vs, n));
        Ok(sums.into_iter().map(|s| s.into_pyarray(py)).collect())
    }

    /// Edges on some optimal walk to a reachable destination (the reference's
    /// `planning.optimal_edges`, ties within `rtol` included), as a boolean array.
    #[allow(clippy::too_many_arguments)]
    fn optimal_edges<'py>(
        &self,
        py: Python<'py>,
        loaded: PyReadonlyArray1<'py, f64>,
        empty: PyReadonlyArray1<'py, f64>,
        reachable: PyReadonlyArray1<'py, bool>,
        out_dist: PyReadonlyArray1<'py, f64>,
        back_dist: PyReadonlyArray1<'py, f64>,
        rtol: f64,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let loaded = self.check_weights(&loaded, "loaded")?;
        let empty = self.check_weights(&empty, "empty")?;
        let reachable = slice(&reachable, "reachable")?;
        let (out_dist, back_dist) = (slice(&out_dist, "out_dist")?, slice(&back_dist, "back_dist")?);
        for (name, len) in [("reachable", reachable.len()), ("out_dist", out_dist.len()), ("back_dist", back_dist.len())] {
            if len != self.n_nodes {
                return Err(value_error(format!("{name} has {len} entries, the graph {} nodes", self.n_nodes)));
            }
        }
        if out_dist.iter().chain(back_dist).any(|d| d.is_nan()) {
            return Err(value_error("distances must not be NaN".into()));
        }
        if !(rtol.is_finite() && rtol >= 0.0) {
            return Err(value_error(format!("rtol must be a finite number >= 0, got {rtol}")));
        }
        let input = OptimalInput {
            tail: &self.tail,
            head: &self.head,
            loaded,
            empty,
            out_dist,
            back_dist,
            reachable,
            rtol,
        };
        let edges = py.detach(|| dijkstra::optimal_edges(&self.forward, &self.reverse, &input));
        Ok(edges.into_pyarray(py))
    }

    /// Recall, precision and edge coverage of one evaluation (`evaluation.metrics_at`): the
    /// belief's trees of `moments` at `belief_limit`, the true trees of `loaded` and `empty`
    /// at `truth_limit`, both reachable sets, the optimal edges, scored against `flown`.
    ///
    /// `near` is the shortcut's `(Phi^-1(phi), margin)` (None: `Phi` of every uncertain
    /// node); `ndtr` computes `Phi` of the few nodes that need it (scipy's `ndtr`).
    #[allow(clippy::too_many_arguments)]
    ///
    /// `plan` (a `Plan` of the same moments' means, solved whole) gives the belief's trees
    /// instead of solving them again (a rejected request's evaluation: the belief unchanged).
    #[pyo3(signature = (moments, loaded, empty, flown, base, budget_j, phi, near, belief_limit, truth_limit, rtol, ndtr, plan = None))]
    fn metrics<'py>(
        &self,
        py: Python<'py>,
        moments: MomentArrays<'py>,
        loaded: PyReadonlyArray1<'py, f64>,
        empty: PyReadonlyArray1<'py, f64>,
        flown: PyReadonlyArray1<'py, bool>,
        base: i64,
        budget_j: f64,
        phi: f64,
        near: Option<(f64, f64)>,
        belief_limit: f64,
        truth_limit: f64,
        rtol: f64,
        ndtr: Bound<'py, PyAny>,
        plan: Option<PyRef<'py, Plan>>,
    ) -> PyResult<(f64, f64, f64)> {
        let m = self.check_moments(&moments, "moments")?;
        let loaded = self.check_weights(&loaded, "loaded")?;
        let empty = self.check_weights(&empty, "empty")?;
        let flown = self.check_edges(&flown, "flown")?;
        let base = self.check_node(base, "base")?;
        let budget = check_budget(budget_j)?;
        let rule = check_rule(phi, near)?;
        let (belief_limit, truth_limit) = (check_limit(belief_limit)?, check_limit(truth_limit)?);
        let rtol = check_rtol(rtol)?;
        if plan.is_some() && belief_limit != f64::INFINITY {
            return Err(value_error("a plan's trees are whole: belief_limit must be inf with a plan".into()));
        }
        if plan.as_ref().is_some_and(|p| !p.is_of(self, base)) {
            return Err(value_error("the plan was solved on another kernel or from another base".into()));
        }
        let solved = plan.as_ref().map(|p| p.trees());
        let learned = self.learned_on(py, &m, solved, (base, budget, phi, rule, belief_limit), &ndtr)?;
        let g = self.rooted(base);
        let [recall, precision, coverage] = py.detach(|| {
            let (reach, optimal) = evaluate::truth(&g, loaded, empty, budget, truth_limit, rtol);
            evaluate::score(&reach, &optimal, &learned, flown)
        });
        Ok((recall, precision, coverage))
    }

    /// The learned reachable set of one trip's moments (`evaluation.learned_reachable`), as
    /// a boolean array; the arguments as in [`Kernel::metrics`].
    #[allow(clippy::too_many_arguments)]
    fn learned<'py>(
        &self,
        py: Python<'py>,
        moments: MomentArrays<'py>,
        base: i64,
        budget_j: f64,
        phi: f64,
        near: Option<(f64, f64)>,
        limit: f64,
        ndtr: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let m = self.check_moments(&moments, "moments")?;
        let base = self.check_node(base, "base")?;
        let (budget, rule, limit) = (check_budget(budget_j)?, check_rule(phi, near)?, check_limit(limit)?);
        Ok(self.learned_of(py, &m, base, budget, phi, rule, limit, &ndtr)?.into_pyarray(py))
    }

    /// The true reachable destinations and the optimal-walk edges (`evaluation.truth_at`)
    /// from the true energies' trees at `limit`, as two boolean arrays.
    #[allow(clippy::too_many_arguments)]
    fn truth<'py>(
        &self,
        py: Python<'py>,
        loaded: PyReadonlyArray1<'py, f64>,
        empty: PyReadonlyArray1<'py, f64>,
        base: i64,
        budget_j: f64,
        limit: f64,
        rtol: f64,
    ) -> PyResult<MaskPair<'py>> {
        let loaded = self.check_weights(&loaded, "loaded")?;
        let empty = self.check_weights(&empty, "empty")?;
        let base = self.check_node(base, "base")?;
        let (budget, limit, rtol) = (check_budget(budget_j)?, check_limit(limit)?, check_rtol(rtol)?);
        let g = self.rooted(base);
        let (reach, optimal) = py.detach(|| evaluate::truth(&g, loaded, empty, budget, limit, rtol));
        Ok((reach.into_pyarray(py), optimal.into_pyarray(py)))
    }

    /// The metrics of each panel configuration (`RunState.evaluate_panel`): configuration
    /// `i`'s trip `moments[i]`, budget and tree limit, scored against its cached truth
    /// (`reach[i]`, `optimal[i]`) and `flown`. Returns one `(recall, precision, coverage)`
    /// per configuration; the caller averages them as the reference does.
    #[allow(clippy::too_many_arguments)]
    fn panel_metrics<'py>(
        &self,
        py: Python<'py>,
        moments: Vec<MomentArrays<'py>>,
        budgets: Vec<f64>,
        limits: Vec<f64>,
        reach: Vec<PyReadonlyArray1<'py, bool>>,
        optimal: Vec<PyReadonlyArray1<'py, bool>>,
        flown: PyReadonlyArray1<'py, bool>,
        base: i64,
        phi: f64,
        near: Option<(f64, f64)>,
        ndtr: Bound<'py, PyAny>,
    ) -> PyResult<Vec<(f64, f64, f64)>> {
        let count = moments.len();
        if [budgets.len(), limits.len(), reach.len(), optimal.len()].iter().any(|&l| l != count) {
            return Err(value_error("panel_metrics needs as many moments, budgets, limits and truths".into()));
        }
        let flown = self.check_edges(&flown, "flown")?;
        let base = self.check_node(base, "base")?;
        let rule = check_rule(phi, near)?;
        let mut scores = Vec::with_capacity(count);
        for i in 0..count {
            let m = self.check_moments(&moments[i], &format!("configuration {i}:"))?;
            let (budget, limit) = (check_budget(budgets[i])?, check_limit(limits[i])?);
            let r = slice(&reach[i], "reach")?;
            if r.len() != self.n_nodes {
                return Err(value_error(format!("reach {i} has {} entries, the graph {} nodes", r.len(), self.n_nodes)));
            }
            let o = self.check_edges(&optimal[i], "optimal")?;
            let learned = self.learned_of(py, &m, base, budget, phi, rule, limit, &ndtr)?;
            let [a, b, c] = evaluate::score(r, o, &learned, flown);
            scores.push((a, b, c));
        }
        Ok(scores)
    }

    /// Seconds per tree of `reps` trees from `source`, cycling through `weights` (fresh weights
    /// each call): the binary-heap floor `benchmarks/bench_requests.py` sets requests beside,
    /// timed inside Rust so that no Python call is counted. `lazy` (the default) times the
    /// textbook lazy binary heap (the floor), `lazy=False` the engine's own indexed heap.
    #[pyo3(signature = (weights, outbound, source, reps, lazy = true))]
    fn time_trees(
        &self,
        py: Python<'_>,
        weights: Vec<PyReadonlyArray1<'_, f64>>,
        outbound: bool,
        source: i64,
        reps: usize,
        lazy: bool,
    ) -> PyResult<f64> {
        let source = self.check_node(source, "source")?;
        if weights.is_empty() || reps == 0 {
            return Err(value_error("time_trees needs weights and reps >= 1".into()));
        }
        let checked = weights
            .iter()
            .map(|w| self.check_weights(w, "weights"))
            .collect::<PyResult<Vec<&[f64]>>>()?;
        let csr = self.csr(outbound);
        let solve = if lazy { dijkstra::solve_lazy } else { dijkstra::solve };
        Ok(py.detach(|| {
            let started = std::time::Instant::now();
            for i in 0..reps {
                let tree = solve(csr, checked[i % checked.len()], source, f64::INFINITY);
                std::hint::black_box(&tree);
            }
            started.elapsed().as_secs_f64() / reps as f64
        }))
    }

    /// Nodes reachable from any of `sources` over the edges in `mask` (edges backwards when
    /// not `forward`), as a boolean array.
    fn reachable<'py>(
        &self,
        py: Python<'py>,
        mask: PyReadonlyArray1<'py, bool>,
        sources: PyReadonlyArray1<'py, i64>,
        forward: bool,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let mask = slice(&mask, "mask")?;
        if mask.len() != self.n_edges {
            return Err(value_error(format!("mask has {} entries, the graph {} edges", mask.len(), self.n_edges)));
        }
        let sources = slice(&sources, "sources")?
            .iter()
            .map(|&s| self.check_node(s, "source"))
            .collect::<PyResult<Vec<usize>>>()?;
        let seen = py.detach(|| dijkstra::reachable(self.csr(forward), mask, &sources));
        Ok(seen.into_pyarray(py))
    }
}

/// The native engine of dronerange (see `dronerange.engines`).
#[pymodule]
fn dronerange_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Kernel>()?;
    m.add_function(wrap_pyfunction!(crate::pybelief::bucket_rows, m)?)?;
    m.add_function(wrap_pyfunction!(crate::pybelief::learn_leg, m)?)?;
    m.add_class::<crate::pyplan::Plan>()?;
    m.add_function(wrap_pyfunction!(crate::pyphysics::paper_energies, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
