//! The array helpers of the bindings: rows of a numpy array as vectors and back, numpy
//! arrays of real numbers only, and the Newton matrix as a full CSR matrix in user order.

use hpm_core::Vector;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLike2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A symmetric matrix stored as its lower triangle over the fluid particles in internal
/// order, as a full CSR matrix whose row `r` is the `r`-th fluid particle in user order.
pub(crate) fn full_csr_user_order(
    a: &hpm_core::linalg::SymmetricMatrix,
    order: &[usize],
    n_fluid: usize,
) -> (Vec<i64>, Vec<i64>, Vec<f64>) {
    // Internal fluid index → rank among the fluid particles in user order.
    let mut users: Vec<(usize, usize)> = order[..n_fluid]
        .iter()
        .enumerate()
        .map(|(k, &u)| (u, k))
        .collect();
    users.sort_unstable();
    let mut rank = vec![0usize; n_fluid];
    for (r, &(_, k)) in users.iter().enumerate() {
        rank[k] = r;
    }
    let mut rows: Vec<Vec<(i64, f64)>> = vec![Vec::new(); n_fluid];
    for col in 0..a.n {
        for s in a.col_ptr[col]..a.col_ptr[col + 1] {
            let row = a.row_idx[s];
            let v = a.values[s];
            let (rr, rc) = (rank[row], rank[col]);
            rows[rr].push((rc as i64, v));
            if row != col {
                rows[rc].push((rr as i64, v));
            }
        }
    }
    let mut indptr = Vec::with_capacity(n_fluid + 1);
    let mut indices = Vec::with_capacity(2 * a.nnz());
    let mut data = Vec::with_capacity(2 * a.nnz());
    indptr.push(0i64);
    for mut r in rows {
        r.sort_unstable_by_key(|&(c, _)| c);
        for (c, v) in r {
            indices.push(c);
            data.push(v);
        }
        indptr.push(indices.len() as i64);
    }
    (indptr, indices, data)
}

pub(crate) fn rows<const D: usize>(
    a: &PyArrayLike2<'_, f64, AllowTypeChange>,
    name: &str,
    n: Option<usize>,
) -> PyResult<Vec<Vector<D>>> {
    let v = a.as_array();
    let shape = v.shape();
    if shape[1] != D || n.is_some_and(|n| shape[0] != n) {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({}, {D}), got {:?}",
            n.map(|n| n.to_string()).unwrap_or_else(|| "N".into()),
            shape
        )));
    }
    Ok(v.outer_iter()
        .map(|r| {
            let mut x = Vector::<D>::zeros();
            for a in 0..D {
                x[a] = r[a];
            }
            x
        })
        .collect())
}

/// `obj` as a numpy array of real numbers (bool, integer or float dtype): complex, string
/// and object arrays are refused instead of being cast (which would drop imaginary parts
/// or parse text). With `integral`, float entries must be whole numbers.
pub(crate) fn real_numbers<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    integral: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let py = obj.py();
    let np = PyModule::import(py, "numpy")?;
    let arr = np
        .getattr("asarray")?
        .call1((obj,))
        .map_err(|e| PyValueError::new_err(format!("{name} must be an array of numbers: {e}")))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        let dtype = arr.getattr("dtype")?.str()?.to_string();
        return Err(PyValueError::new_err(format!(
            "{name} must hold real numbers, got an array of dtype {dtype}"
        )));
    }
    if integral && kind == "f" {
        let whole: bool = np
            .getattr("all")?
            .call1((np
                .getattr("equal")?
                .call1((&arr, np.getattr("round")?.call1((&arr,))?))?,))?
            .is_truthy()?;
        if !whole {
            return Err(PyValueError::new_err(format!(
                "{name} must hold whole numbers"
            )));
        }
    }
    Ok(arr)
}

pub(crate) fn vec2d<'py, const D: usize>(
    py: Python<'py>,
    v: &[Vector<D>],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flat_map(|x| x.iter().copied()).collect();
    flat.into_pyarray(py).reshape([v.len(), D])
}
