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
use crate::jumping;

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
    forward: Csr,
    reverse: Csr,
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

    fn check_node(&self, node: i64, name: &str) -> PyResult<usize> {
        if node < 0 || node as usize >= self.n_nodes {
            return Err(value_error(format!("{name} {node} is not a node id in 0..{}", self.n_nodes)));
        }
        Ok(node as usize)
    }

    fn check_weights<'a>(&self, weights: &'a PyReadonlyArray1<'_, f64>, name: &str) -> PyResult<&'a [f64]> {
        let w = slice(weights, name)?;
        if w.len() != self.n_edges {
            return Err(value_error(format!("{name} has {} entries, the graph {} edges", w.len(), self.n_edges)));
        }
        dijkstra::check_weights(w).map_err(|m| value_error(format!("{name}: {m}")))?;
        Ok(w)
    }
}

fn check_limit(limit: f64) -> PyResult<f64> {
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
            if let Some(bad) = v.iter().position(|x| x.is_nan()) {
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

    /// Seconds per tree of `reps` trees from `source`, cycling through `weights` (fresh weights
    /// each call): the binary-heap floor `benchmarks/bench_requests.py` sets requests beside,
    /// timed inside Rust so that no Python call is counted.
    fn time_trees(
        &self,
        py: Python<'_>,
        weights: Vec<PyReadonlyArray1<'_, f64>>,
        outbound: bool,
        source: i64,
        reps: usize,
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
        Ok(py.detach(|| {
            let started = std::time::Instant::now();
            for i in 0..reps {
                let tree = dijkstra::solve(csr, checked[i % checked.len()], source, f64::INFINITY);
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
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
