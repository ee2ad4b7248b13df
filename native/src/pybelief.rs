//! The Python functions `dronerange_native.bucket_rows` (a belief's bucket vectors) and
//! `dronerange_native.learn_leg` (one flown leg into its per-edge arrays).
//!
//! Every input is checked before it is used (lengths, NaN, negative variances, measured
//! edge ids); a bad one raises `ValueError`, a wrong dtype `TypeError`.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::belief::{self, Bucket, Terms};
use crate::dijkstra::first_bad;
use crate::learn::{self, Learned};

/// A bucket's terms as Python passes them: `(wl, wl_cos, a, b)` (the paper fold) or
/// `(one_minus_w, w, model_mean)` (the plain blend); `None` is the prior alone.
#[derive(FromPyObject)]
pub(crate) enum TermArrays<'py> {
    Fold(PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, f64, f64),
    Blend(PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>),
}

type Rows<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn err(message: String) -> PyErr {
    PyValueError::new_err(message)
}

/// The slice of `array` with `e` entries and no NaN, else why not.
fn numbers<'a>(array: &'a PyReadonlyArray1<'_, f64>, e: usize, name: &str) -> PyResult<&'a [f64]> {
    let s = array.as_slice().map_err(|_| err(format!("{name} must be a contiguous 1-d array")))?;
    if s.len() != e {
        return Err(err(format!("{name} has {} entries, the map {e} edges", s.len())));
    }
    if let Some(i) = first_bad(s, f64::is_nan) {
        return Err(err(format!("{name}: entry {i} is NaN")));
    }
    Ok(s)
}

/// Means and variances of a belief's buckets, one row each, as `Belief._fill` computes them
/// (`native/src/belief.rs`): `priors[i]` the prior's ratios of bucket `i`, `terms[i]` its
/// model terms, `known_total[i]` and `known_count[i]` its measured joules' sums and counts
/// per edge; `scale`, `shared_var` and `min_mu` per edge.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub(crate) fn bucket_rows<'py>(
    py: Python<'py>,
    priors: Vec<PyReadonlyArray1<'py, f64>>,
    terms: Vec<Option<TermArrays<'py>>>,
    known_total: Vec<PyReadonlyArray1<'py, f64>>,
    known_count: Vec<PyReadonlyArray1<'py, i64>>,
    scale: PyReadonlyArray1<'py, f64>,
    shared_var: PyReadonlyArray1<'py, f64>,
    min_mu: PyReadonlyArray1<'py, f64>,
) -> PyResult<Rows<'py>> {
    let k = priors.len();
    if terms.len() != k || known_total.len() != k || known_count.len() != k {
        return Err(err("bucket_rows needs as many priors, terms, known totals and counts".into()));
    }
    let e = scale.as_slice().map_err(|_| err("scale must be a contiguous 1-d array".into()))?.len();
    let scale = numbers(&scale, e, "scale")?;
    let shared_var = numbers(&shared_var, e, "shared_var")?;
    if let Some(i) = shared_var.iter().position(|&v| v < 0.0) {
        return Err(err(format!("shared_var: entry {i} is negative")));
    }
    let min_mu = numbers(&min_mu, e, "min_mu")?;
    let mut buckets = Vec::with_capacity(k);
    for i in 0..k {
        let prior = numbers(&priors[i], e, &format!("prior of bucket {i}"))?;
        let terms = match &terms[i] {
            None => Terms::Prior,
            Some(TermArrays::Fold(wl, wl_cos, a, b)) => {
                if a.is_nan() || b.is_nan() {
                    return Err(err(format!("bucket {i}: the line's a and b must not be NaN")));
                }
                Terms::Fold { wl: numbers(wl, e, "wl")?, wl_cos: numbers(wl_cos, e, "wl_cos")?, a: *a, b: *b }
            }
            Some(TermArrays::Blend(one_minus_w, w, model)) => Terms::Blend {
                one_minus_w: numbers(one_minus_w, e, "one_minus_w")?,
                w: numbers(w, e, "w")?,
                model: numbers(model, e, "model")?,
            },
        };
        let total = numbers(&known_total[i], e, &format!("known total of bucket {i}"))?;
        let count = known_count[i].as_slice().map_err(|_| err("known counts must be a contiguous 1-d array".into()))?;
        if count.len() != e {
            return Err(err(format!("known count of bucket {i} has {} entries, the map {e} edges", count.len())));
        }
        if let Some(j) = count.iter().position(|&c| c < 0) {
            return Err(err(format!("known count of bucket {i}: entry {j} is negative")));
        }
        buckets.push(Bucket { prior, terms, known_total: total, known_count: count });
    }
    let (mu, var) = py.detach(|| belief::bucket_rows(&buckets, scale, shared_var, min_mu));
    let shape = (k, e);
    let as_array = |v: Vec<f64>| Array2::from_shape_vec(shape, v).map_err(|x| err(x.to_string()));
    Ok((as_array(mu)?.into_pyarray(py), as_array(var)?.into_pyarray(py)))
}

/// A writable contiguous 1-d array's slice of `e` entries, else why not.
fn writable<'a, T: numpy::Element>(array: &'a mut PyReadwriteArray1<'_, T>, e: usize, name: &str) -> PyResult<&'a mut [T]> {
    let s = array.as_slice_mut().map_err(|_| err(format!("{name} must be a contiguous 1-d array")))?;
    if s.len() != e {
        return Err(err(format!("{name} has {} entries, the map {e} edges", s.len())));
    }
    Ok(s)
}

/// One flown leg into a belief's arrays (`Belief.update` on small maps, `native/src/learn.rs`):
/// the bucket's `total` and `count` rows, the `flown` mask and `nearest` flown distances are
/// changed in place; returns the edges flown for the first time (ascending). The edge ids,
/// energies (finite, non-negative) and lengths are checked before anything changes.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub(crate) fn learn_leg<'py>(
    py: Python<'py>,
    mut total: PyReadwriteArray1<'py, f64>,
    mut count: PyReadwriteArray1<'py, i64>,
    mut flown: PyReadwriteArray1<'py, bool>,
    mut nearest: PyReadwriteArray1<'py, f64>,
    mid_x: PyReadonlyArray1<'py, f64>,
    mid_y: PyReadonlyArray1<'py, f64>,
    edges: PyReadonlyArray1<'py, i64>,
    energy: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let mid_x = mid_x.as_slice().map_err(|_| err("mid_x must be a contiguous 1-d array".into()))?;
    let e = mid_x.len();
    let mid_y = numbers(&mid_y, e, "mid_y")?;
    let edges = edges.as_slice().map_err(|_| err("edges must be a contiguous 1-d array".into()))?;
    let energy = energy.as_slice().map_err(|_| err("energy must be a contiguous 1-d array".into()))?;
    if edges.len() != energy.len() {
        return Err(err("edges and energy_j must have the same length".into()));
    }
    if let Some(&bad) = edges.iter().find(|&&x| x < 0 || x as usize >= e) {
        return Err(err(format!("edge ids must be in [0, {e}), got {bad}")));
    }
    if first_bad(energy, |x| !x.is_finite() || x < 0.0).is_some() {
        return Err(err("energies must be finite and non-negative".into()));
    }
    if first_bad(mid_x, |x| !x.is_finite()).is_some() || first_bad(mid_y, |x| !x.is_finite()).is_some() {
        return Err(err("midpoints must be finite".into()));
    }
    let edges: Vec<usize> = edges.iter().map(|&x| x as usize).collect();
    let arrays = Learned {
        total: writable(&mut total, e, "total")?,
        count: writable(&mut count, e, "count")?,
        flown: writable(&mut flown, e, "flown")?,
        nearest: writable(&mut nearest, e, "nearest")?,
    };
    let new = learn::learn_leg(arrays, mid_x, mid_y, &edges, energy);
    Ok(new.into_iter().map(|x| x as i64).collect::<Vec<_>>().into_pyarray(py))
}
