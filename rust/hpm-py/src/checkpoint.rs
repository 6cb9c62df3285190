//! The fluid simulation's checkpoints as Python dicts of numpy arrays and scalars, and
//! back (every entry checked, absent counters of older layouts taken as zero).

use crate::{real_numbers, rows, vec2d};
use hpm_core::Vector;
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) fn state_dict<'py, const D: usize>(
    py: Python<'py>,
    c: &hpm_core::Checkpoint<D>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dim", D)?;
    d.set_item("format", c.format)?;
    d.set_item("fingerprint", c.fingerprint)?;
    d.set_item("step", c.step)?;
    d.set_item("time", c.time)?;
    d.set_item("positions", vec2d(py, &c.positions)?)?;
    d.set_item("momenta", vec2d(py, &c.momenta)?)?;
    d.set_item("lambda_half", c.lambda_half.clone().into_pyarray(py))?;
    d.set_item(
        "lambda_half_prev",
        c.lambda_half_prev.clone().into_pyarray(py),
    )?;
    d.set_item("pressure", c.pressure.clone().into_pyarray(py))?;
    d.set_item("pressure_prev", c.pressure_prev.clone().into_pyarray(py))?;
    d.set_item("active", c.active.clone().into_pyarray(py))?;
    d.set_item("rest_density", c.rest_density.clone().into_pyarray(py))?;
    d.set_item("geometry_positions", vec2d(py, &c.geometry_positions)?)?;
    d.set_item("list_positions", vec2d(py, &c.list_positions)?)?;
    d.set_item("rebuilds", c.rebuilds)?;
    d.set_item("factorizations", c.factorizations)?;
    d.set_item("single_factorizations", c.single_factorizations)?;
    d.set_item("single_factor_fallbacks", c.single_factor_fallbacks)?;
    d.set_item("double_factor_retries", c.double_factor_retries)?;
    d.set_item("symbolic_analyses", c.symbolic_analyses)?;
    d.set_item("refactor_due", c.refactor_due)?;
    // 0: the momenta are RATTLE's at this step; otherwise the step whose projection is
    // still deferred.
    d.set_item("deferred_dt", c.deferred_dt.unwrap_or(0.0))?;
    if let Some(f) = &c.factor {
        d.set_item("factor_pattern_positions", vec2d(py, &f.pattern_positions)?)?;
        d.set_item("factor_positions", vec2d(py, &f.factor_positions)?)?;
        d.set_item("factor_active", f.factor_active.clone().into_pyarray(py))?;
        d.set_item("factor_age", f.age)?;
        d.set_item("factor_rebuilds_since_analysis", f.rebuilds_since_analysis)?;
    }
    Ok(d)
}

fn state_item<'py>(state: &Bound<'py, PyAny>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)
        .map_err(|_| PyValueError::new_err(format!("the checkpoint state lacks '{key}'")))
}

fn has_item(state: &Bound<'_, PyAny>, key: &str) -> bool {
    state.contains(key).unwrap_or(false)
}

fn state_scalar<'py, T: for<'a> FromPyObject<'a, 'py>>(
    state: &Bound<'py, PyAny>,
    key: &str,
    conv: &str,
) -> PyResult<T> {
    let v = state_item(state, key)?;
    let builtins = PyModule::import(state.py(), "builtins")?;
    builtins
        .getattr(conv)?
        .call1((v,))
        .and_then(|x| x.extract::<T>().map_err(Into::into))
        .map_err(|e| {
            PyValueError::new_err(format!("checkpoint entry '{key}' is not a {conv}: {e}"))
        })
}

/// A counter of the checkpoint, 0 where the entry is absent.
fn optional_count(state: &Bound<'_, PyAny>, key: &str) -> PyResult<u64> {
    if has_item(state, key) {
        state_scalar(state, key, "int")
    } else {
        Ok(0)
    }
}

fn state_rows<const D: usize>(state: &Bound<'_, PyAny>, key: &str) -> PyResult<Vec<Vector<D>>> {
    let v = state_item(state, key)?;
    let a: PyArrayLike2<'_, f64, AllowTypeChange> = real_numbers(&v, key, false)?
        .extract()
        .map_err(|e| PyValueError::new_err(format!("checkpoint entry '{key}': {e}")))?;
    rows::<D>(&a, key, None)
}

fn state_vec<'py, T: numpy::Element + Copy>(
    state: &Bound<'py, PyAny>,
    key: &str,
) -> PyResult<Vec<T>> {
    let v = state_item(state, key)?;
    let np = PyModule::import(state.py(), "numpy")?;
    let arr = np
        .getattr("ascontiguousarray")?
        .call1((v, numpy::dtype::<T>(state.py())))
        .map_err(|e| PyValueError::new_err(format!("checkpoint entry '{key}': {e}")))?;
    let arr = arr
        .cast_into::<numpy::PyArrayDyn<T>>()
        .map_err(|e| PyValueError::new_err(format!("checkpoint entry '{key}': {e}")))?;
    if arr.ndim() != 1 {
        return Err(PyValueError::new_err(format!(
            "checkpoint entry '{key}' must be one-dimensional"
        )));
    }
    Ok(arr.readonly().as_slice()?.to_vec())
}

pub(crate) fn checkpoint_from<const D: usize>(
    state: &Bound<'_, PyAny>,
) -> PyResult<hpm_core::Checkpoint<D>> {
    let dim: usize = state_scalar(state, "dim", "int")?;
    if dim != D {
        return Err(PyValueError::new_err(format!(
            "the checkpoint is {dim}-dimensional, the simulation {D}-dimensional"
        )));
    }
    let factor = if has_item(state, "factor_positions") {
        Some(hpm_core::FactorCheckpoint {
            pattern_positions: state_rows(state, "factor_pattern_positions")?,
            factor_positions: state_rows(state, "factor_positions")?,
            factor_active: state_vec(state, "factor_active")?,
            age: state_scalar(state, "factor_age", "int")?,
            rebuilds_since_analysis: state_scalar(state, "factor_rebuilds_since_analysis", "int")?,
        })
    } else {
        None
    };
    Ok(hpm_core::Checkpoint {
        // (Absent from checkpoints of format 1, which the core refuses by name.)
        format: if has_item(state, "format") {
            state_scalar(state, "format", "int")?
        } else {
            1
        },
        fingerprint: state_scalar(state, "fingerprint", "int")?,
        step: state_scalar(state, "step", "int")?,
        time: state_scalar(state, "time", "float")?,
        positions: state_rows(state, "positions")?,
        momenta: state_rows(state, "momenta")?,
        lambda_half: state_vec(state, "lambda_half")?,
        lambda_half_prev: state_vec(state, "lambda_half_prev")?,
        pressure: state_vec(state, "pressure")?,
        pressure_prev: state_vec(state, "pressure_prev")?,
        active: state_vec(state, "active")?,
        rest_density: state_vec(state, "rest_density")?,
        geometry_positions: state_rows(state, "geometry_positions")?,
        list_positions: state_rows(state, "list_positions")?,
        rebuilds: state_scalar(state, "rebuilds", "int")?,
        factorizations: state_scalar(state, "factorizations", "int")?,
        // (Absent from checkpoints written before single-precision factorisations.)
        single_factorizations: optional_count(state, "single_factorizations")?,
        single_factor_fallbacks: optional_count(state, "single_factor_fallbacks")?,
        double_factor_retries: optional_count(state, "double_factor_retries")?,
        symbolic_analyses: state_scalar(state, "symbolic_analyses", "int")?,
        refactor_due: state_scalar(state, "refactor_due", "bool")?,
        factor,
        deferred_dt: if has_item(state, "deferred_dt") {
            Some(state_scalar::<f64>(state, "deferred_dt", "float")?).filter(|h| *h != 0.0)
        } else {
            None
        },
    })
}
