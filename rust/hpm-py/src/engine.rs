//! What every simulation class shares: an engine of the core in 2D or 3D, stepping with
//! the GIL released, diagnostics as columns, timers. A class is declared with
//! [`engine_class!`], which adds these methods to its own.

use hpm_core::system::ConstrainedSystem;
use hpm_core::Engine;
use hpm_core::{PhaseTimers, SolverOptions, StepDiagnostics};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike1, PyArrayLike2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{real_numbers, to_py};
use pyo3::exceptions::PyValueError;

/// A 2D or a 3D engine.
pub(crate) enum Dims<A, B> {
    D2(Box<A>),
    D3(Box<B>),
}

impl<A, B> Dims<A, B> {
    pub fn dim(&self) -> usize {
        match self {
            Dims::D2(_) => 2,
            Dims::D3(_) => 3,
        }
    }
}

/// `body` with `s` bound to the 2D or the 3D engine of `inner`.
macro_rules! with_dim {
    ($inner:expr, $s:ident => $body:expr) => {
        match $inner {
            $crate::engine::Dims::D2($s) => $body,
            $crate::engine::Dims::D3($s) => $body,
        }
    };
}
pub(crate) use with_dim;

/// Rows of an (N, D) array of a constructor.
pub(crate) type Rows<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;

/// A constructor's positions and velocities (N, D) and masses, each checked to hold real
/// numbers.
pub(crate) fn particles<'py>(
    positions: &Bound<'py, PyAny>,
    velocities: &Bound<'py, PyAny>,
    masses: &Bound<'py, PyAny>,
) -> PyResult<(Rows<'py>, Rows<'py>, Vec<f64>)> {
    let positions = real_numbers(positions, "positions", false)?.extract()?;
    let velocities = real_numbers(velocities, "velocities", false)?.extract()?;
    let masses: PyArrayLike1<'py, f64, AllowTypeChange> =
        real_numbers(masses, "masses", false)?.extract()?;
    Ok((
        positions,
        velocities,
        masses.as_array().iter().copied().collect(),
    ))
}

/// An optional per-particle array (`None` when not given), `n` entries of whole numbers or
/// booleans when `integral`.
pub(crate) fn per_particle<
    'py,
    T: numpy::Element + Copy + pyo3::conversion::FromPyObjectOwned<'py> + 'py,
>(
    obj: Option<&Bound<'py, PyAny>>,
    name: &str,
    n: usize,
    integral: bool,
) -> PyResult<Option<Vec<T>>> {
    let Some(obj) = obj else { return Ok(None) };
    let a: PyArrayLike1<'py, T, AllowTypeChange> = real_numbers(obj, name, integral)?.extract()?;
    let a = a.as_array();
    if a.len() != n {
        return Err(PyValueError::new_err(format!(
            "{name} has {} entries for {n} masses",
            a.len()
        )));
    }
    Ok(Some(a.iter().copied().collect()))
}

/// The named columns of a diagnostics record (integers marked, for the scalar form).
pub(crate) trait Record {
    fn columns(&self) -> Vec<(&'static str, f64, bool)>;
    fn momentum(&self) -> [f64; 3];
    fn angular_momentum(&self) -> [f64; 3];
}

impl Record for StepDiagnostics {
    fn columns(&self) -> Vec<(&'static str, f64, bool)> {
        vec![
            ("step", self.step as f64, true),
            ("time", self.time, false),
            ("e_kinetic", self.e_kinetic, false),
            ("e_potential", self.e_potential, false),
            ("e_total", self.e_total, false),
            ("residual_max", self.residual_max, false),
            ("residual_rms", self.residual_rms, false),
            ("constraint_energy", self.constraint_energy, false),
            ("newton_iterations", self.newton_iterations as f64, true),
            ("solver_iterations", self.solver_iterations as f64, true),
            ("active_set_sweeps", self.active_set_sweeps as f64, true),
            ("active_constraints", self.active_constraints as f64, true),
            ("rebuilt", if self.rebuilt { 1.0 } else { 0.0 }, true),
        ]
    }
    fn momentum(&self) -> [f64; 3] {
        self.momentum
    }
    fn angular_momentum(&self) -> [f64; 3] {
        self.angular_momentum
    }
}

impl Record for hpm_core::system::elastic::ElasticDiagnostics {
    fn columns(&self) -> Vec<(&'static str, f64, bool)> {
        vec![
            ("step", self.step as f64, true),
            ("time", self.time, false),
            ("e_kinetic", self.e_kinetic, false),
            ("e_strain", self.e_strain, false),
            ("e_hourglass", self.e_hourglass, false),
            ("e_potential", self.e_potential, false),
            ("e_total", self.e_total, false),
            ("residual_max", self.residual_max, false),
            ("newton_iterations", self.newton_iterations as f64, true),
            ("contact_pairs", self.contact_pairs as f64, true),
            ("min_jacobian", self.min_jacobian, false),
        ]
    }
    fn momentum(&self) -> [f64; 3] {
        self.momentum
    }
    fn angular_momentum(&self) -> [f64; 3] {
        self.angular_momentum
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// The history as a dict of columns: one float array per quantity, the momenta as (n, 3)
/// arrays and per component.
pub(crate) fn history_dict<'py, T: Record>(
    py: Python<'py>,
    h: &[T],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let names: Vec<&'static str> = match h.first() {
        Some(x) => x.columns().iter().map(|c| c.0).collect(),
        None => Vec::new(),
    };
    let rows: Vec<Vec<(&'static str, f64, bool)>> = h.iter().map(|x| x.columns()).collect();
    for (k, name) in names.iter().enumerate() {
        let col: Vec<f64> = rows.iter().map(|r| r[k].1).collect();
        d.set_item(*name, col.into_pyarray(py))?;
    }
    for (k, axis) in AXES.iter().enumerate() {
        let m: Vec<f64> = h.iter().map(|x| x.momentum()[k]).collect();
        d.set_item(format!("momentum_{axis}"), m.into_pyarray(py))?;
        let l: Vec<f64> = h.iter().map(|x| x.angular_momentum()[k]).collect();
        d.set_item(format!("angular_momentum_{axis}"), l.into_pyarray(py))?;
    }
    let m: Vec<f64> = h.iter().flat_map(|x| x.momentum()).collect();
    d.set_item("momentum", m.into_pyarray(py).reshape([h.len(), 3])?)?;
    let l: Vec<f64> = h.iter().flat_map(|x| x.angular_momentum()).collect();
    d.set_item(
        "angular_momentum",
        l.into_pyarray(py).reshape([h.len(), 3])?,
    )?;
    Ok(d)
}

/// One record as a dict of scalars (counts as ints).
pub(crate) fn record_dict<'py, T: Record>(py: Python<'py>, x: &T) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, v, int) in x.columns() {
        if int {
            d.set_item(name, v as u64)?;
        } else {
            d.set_item(name, v)?;
        }
    }
    for (k, axis) in AXES.iter().enumerate() {
        d.set_item(format!("momentum_{axis}"), x.momentum()[k])?;
        d.set_item(format!("angular_momentum_{axis}"), x.angular_momentum()[k])?;
    }
    Ok(d)
}

pub(crate) fn timers_dict<'py>(py: Python<'py>, t: &PhaseTimers) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in t.entries() {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// Every solver option into `d` (the names of the Python constructors' arguments).
pub(crate) fn set_solver_options(d: &Bound<'_, PyDict>, o: &SolverOptions) -> PyResult<()> {
    d.set_item("tolerance", o.step.tolerance)?;
    d.set_item("max_newton", o.step.max_newton)?;
    d.set_item("linear_solver", o.factor.linear_solver.name())?;
    d.set_item("ordering", o.factor.ordering.name())?;
    d.set_item("projection_tolerance", o.factor.projection_tolerance)?;
    d.set_item("newton_cg_tolerance", o.factor.newton_cg_tolerance)?;
    d.set_item("cg_max_iterations", o.factor.cg_max_iterations)?;
    d.set_item("refactor_newton", o.factor.refactor_newton)?;
    d.set_item("refactor_cg", o.factor.refactor_cg)?;
    d.set_item("refactor_max_age", o.factor.refactor_max_age)?;
    d.set_item("symbolic_reuse", o.factor.symbolic_reuse)?;
    d.set_item("single_precision_solves", o.factor.single_precision_solves)?;
    d.set_item("single_precision_factor", o.factor.single_precision_factor)?;
    d.set_item("integrator", o.step.integrator.name())?;
    d.set_item("anderson", o.step.anderson)?;
    d.set_item("exact_newton_after", o.step.exact_newton_after)?;
    d.set_item("defer_projection", o.step.defer_projection)?;
    Ok(())
}

/// `n` steps with the GIL released; Ctrl-C stops between steps.
pub(crate) fn step<S: ConstrainedSystem<D>, const D: usize>(
    py: Python<'_>,
    s: &mut Engine<S, D>,
    n: u64,
) -> PyResult<()> {
    for k in 0..n {
        py.detach(|| s.advance_one(k + 1 == n)).map_err(to_py)?;
        // Interrupted between steps, a deferred projection stays deferred: the state (and a
        // checkpoint of it) then continues exactly as the uninterrupted run.
        py.check_signals()?;
    }
    Ok(())
}

/// Relaxation by kinetic damping over `steps` steps (GIL released); returns the resets.
pub(crate) fn relax<S: ConstrainedSystem<D>, const D: usize>(
    py: Python<'_>,
    s: &mut Engine<S, D>,
    steps: u64,
) -> PyResult<u64> {
    let mut previous = s.kinetic_energy();
    let mut resets = 0;
    for _ in 0..steps {
        let (ke, reset) = py.detach(|| s.relax_step(previous)).map_err(to_py)?;
        previous = ke;
        resets += reset as u64;
        py.check_signals()?;
    }
    Ok(resets)
}

/// A `#[pymethods]` block for a class with an `inner: Dims<..>` field: the methods every
/// simulation has, then the class's own (`$($own)*`).
macro_rules! engine_class {
    ($cls:ident { $($own:tt)* }) => {
        #[pymethods]
        impl $cls {
            #[getter]
            fn dim(&self) -> usize {
                self.inner.dim()
            }
            #[getter]
            fn time(&self) -> f64 {
                $crate::engine::with_dim!(&self.inner, s => s.time())
            }
            #[getter]
            fn step_count(&self) -> u64 {
                $crate::engine::with_dim!(&self.inner, s => s.step_count())
            }
            #[getter]
            fn dt(&self) -> f64 {
                $crate::engine::with_dim!(&self.inner, s => s.dt())
            }
            /// Advance `n` steps with the GIL released; Ctrl-C stops between steps.
            #[pyo3(signature = (n=1))]
            fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
                $crate::engine::with_dim!(&mut self.inner, s => $crate::engine::step(py, s, n))
            }
            /// Negate every momentum (time reversal: stepping on retraces the trajectory).
            fn reverse_momenta(&mut self) {
                $crate::engine::with_dim!(&mut self.inner, s => s.reverse_momenta())
            }
            /// Set every momentum to zero.
            fn zero_momenta(&mut self) {
                $crate::engine::with_dim!(&mut self.inner, s => s.zero_momenta())
            }
            /// Kinetic energy of the mobile particles.
            fn kinetic_energy(&self) -> f64 {
                $crate::engine::with_dim!(&self.inner, s => s.kinetic_energy())
            }
            /// Relaxation by kinetic damping over `steps` steps (GIL released): the
            /// momenta are zeroed whenever the kinetic energy has passed a maximum.
            /// Returns the number of resets.
            fn relax(&mut self, py: Python<'_>, steps: u64) -> PyResult<u64> {
                $crate::engine::with_dim!(&mut self.inner, s => $crate::engine::relax(py, s, steps))
            }
            /// The per-step records as a dict of columns.
            fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                $crate::engine::with_dim!(&self.inner, s => $crate::engine::history_dict(py, s.history()))
            }
            fn clear_diagnostics(&mut self) {
                $crate::engine::with_dim!(&mut self.inner, s => s.clear_history())
            }
            /// Accumulated wall time per phase, in seconds.
            fn timers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                $crate::engine::with_dim!(&self.inner, s => $crate::engine::timers_dict(py, s.timers()))
            }
            $($own)*
        }
    };
}
pub(crate) use engine_class;
