//! The Python function `dronerange_native.paper_energies`: eq. 3's two legs per edge.
//!
//! Every array is checked (length, NaN) and every scalar (finite) before use; a bad input
//! raises `ValueError`, a wrong dtype `TypeError`.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::dijkstra::first_bad;
use crate::physics::{self, Wind};

type Legs<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// Loaded and empty energies of every edge under one configuration (`PaperModel.edge_energies`):
/// `trig` the cached `(cos h, sin h)`, `shelter` and `length` per edge; `wind` is `(cos, sin)`
/// of the direction the wind blows toward and its speed; `model` is `(airspeed, B_c, C_c)`;
/// `legs` is `(A_c D_c (m0 + l), A_c D_c (m0 + 0), E_c)`.
#[pyfunction]
pub(crate) fn paper_energies<'py>(
    py: Python<'py>,
    trig: (PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>),
    shelter: PyReadonlyArray1<'py, f64>,
    length: PyReadonlyArray1<'py, f64>,
    wind: (f64, f64, f64),
    model: (f64, f64, f64),
    legs: (f64, f64, f64),
) -> PyResult<Legs<'py>> {
    let err = |m: String| PyValueError::new_err(m);
    let length = length.as_slice().map_err(|_| err("length must be a contiguous 1-d array".into()))?;
    let n = length.len();
    let arrays = [("cos_h", &trig.0), ("sin_h", &trig.1), ("shelter", &shelter)];
    let mut checked = Vec::with_capacity(3);
    for (name, array) in arrays {
        let s = array.as_slice().map_err(|_| err(format!("{name} must be a contiguous 1-d array")))?;
        if s.len() != n {
            return Err(err(format!("{name} has {} entries, length {n}", s.len())));
        }
        checked.push(s);
    }
    for (name, s) in [("cos_h", checked[0]), ("sin_h", checked[1]), ("shelter", checked[2]), ("length", length)] {
        if let Some(i) = first_bad(s, |x| !x.is_finite()) {
            return Err(err(format!("{name}: entry {i} is {} (must be finite)", s[i])));
        }
    }
    let scalars = [wind.0, wind.1, wind.2, model.0, model.1, model.2, legs.0, legs.1, legs.2];
    if scalars.iter().any(|x| !x.is_finite()) {
        return Err(err(format!("the model's scalars must be finite, got {scalars:?}")));
    }
    let w = Wind {
        cos_h: checked[0],
        sin_h: checked[1],
        shelter: checked[2],
        length,
        cos_toward: wind.0,
        sin_toward: wind.1,
        speed: wind.2,
        airspeed: model.0,
        b: model.1,
        c: model.2,
    };
    let (loaded, empty) = py.detach(|| physics::energies(&w, legs.0, legs.1, legs.2));
    Ok((loaded.into_pyarray(py), empty.into_pyarray(py)))
}
