//! Python bindings of `hpm-core`: the extension module `hpm_rs._core`.
//!
//! Thin: arrays are checked and converted here, every numeric step runs in Rust with the
//! GIL released, and core errors become Python exceptions.

mod arrays;
mod build;
mod checkpoint;
mod elastic;
mod engine;
mod options;

use arrays::{full_csr_user_order, real_numbers, rows, vec2d};
use build::build;
use checkpoint::{checkpoint_from, state_dict};
use engine::{with_dim, Dims};

use hpm_core::{HpmError, Kind};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2,
    PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

create_exception!(
    _core,
    SimulationError,
    PyRuntimeError,
    "A step failed; the simulation stays at its last good state."
);
create_exception!(
    _core,
    ConvergenceError,
    SimulationError,
    "Newton-Raphson for the position constraints did not converge."
);
create_exception!(
    _core,
    SolverError,
    SimulationError,
    "A sparse factorisation or iterative solve failed."
);
create_exception!(
    _core,
    NonFiniteError,
    SimulationError,
    "The state became NaN or infinite."
);

fn to_py(e: HpmError) -> PyErr {
    let msg = e.to_string();
    match e {
        HpmError::InvalidInput(_) => PyValueError::new_err(msg),
        HpmError::NewtonNotConverged { .. } | HpmError::ActiveSetNotSettled { .. } => {
            ConvergenceError::new_err(msg)
        }
        HpmError::LinearSolver { .. } => SolverError::new_err(msg),
        HpmError::NonFinite { .. } => NonFiniteError::new_err(msg),
        HpmError::Geometry(_) => SimulationError::new_err(msg),
    }
}

type Inner = Dims<hpm_core::Simulation<2>, hpm_core::Simulation<3>>;

/// An incompressible Hamiltonian particle fluid advanced by RATTLE.
#[pyclass(module = "hpm_rs._core")]
struct Simulation {
    inner: Inner,
}

crate::engine::engine_class!(Simulation {
    #[new]
    #[pyo3(signature = (
        positions, velocities, masses, kinds, *, dt, spacing, box_lo=None, box_hi=None,
        periodic=None, gravity=None, volumes=None, planar_walls=None, threads=0, options=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        velocities: &Bound<'_, PyAny>,
        masses: &Bound<'_, PyAny>,
        kinds: &Bound<'_, PyAny>,
        dt: f64,
        spacing: f64,
        box_lo: Option<Vec<f64>>,
        box_hi: Option<Vec<f64>>,
        periodic: Option<Vec<bool>>,
        gravity: Option<Vec<f64>>,
        volumes: Option<&Bound<'_, PyAny>>,
        planar_walls: Option<Vec<(usize, f64, i32, usize)>>,
        threads: usize,
        options: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (positions, velocities, masses) = engine::particles(positions, velocities, masses)?;
        let kinds: PyArrayLike1<'_, i64, AllowTypeChange> =
            real_numbers(kinds, "kinds", true)?.extract()?;
        let volumes: Option<PyArrayLike1<'_, f64, AllowTypeChange>> = match volumes {
            Some(v) => Some(real_numbers(v, "volumes", false)?.extract()?),
            None => None,
        };
        let n = masses.len();
        let kinds_arr = kinds.as_array();
        if kinds_arr.len() != n {
            return Err(PyValueError::new_err(format!(
                "kinds has {} entries for {n} masses",
                kinds_arr.len()
            )));
        }
        let mut kinds_v = Vec::with_capacity(n);
        for (i, &k) in kinds_arr.iter().enumerate() {
            kinds_v.push(match k {
                0 => Kind::Fluid,
                1 => Kind::Wall,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "kinds[{i}] = {other}: expected 0 (fluid) or 1 (wall)"
                    )))
                }
            });
        }
        let volumes: Option<Vec<f64>> = volumes.map(|v| v.as_array().iter().copied().collect());
        let shape = positions.shape().to_vec();
        if shape.len() != 2 {
            return Err(PyValueError::new_err(format!(
                "positions must be a 2-D array, got shape {shape:?}"
            )));
        }
        let dim = shape[1];
        let walls = planar_walls.unwrap_or_default();
        macro_rules! build_dim {
            ($d:literal, $variant:ident) => {
                Inner::$variant(Box::new(build::<$d>(
                    &positions,
                    &velocities,
                    masses,
                    kinds_v,
                    volumes,
                    box_lo,
                    box_hi,
                    periodic,
                    gravity,
                    walls,
                    dt,
                    spacing,
                    threads,
                    options,
                )?))
            };
        }
        let inner = match dim {
            2 => build_dim!(2, D2),
            3 => build_dim!(3, D3),
            other => {
                return Err(PyValueError::new_err(format!(
                    "positions must have 2 or 3 columns (the dimension), got {other}"
                )))
            }
        };
        let _ = py;
        Ok(Self { inner })
    }

    #[getter]
    fn n_particles(&self) -> usize {
        with_dim!(&self.inner, s => s.n_particles())
    }
    #[getter]
    fn n_fluid(&self) -> usize {
        with_dim!(&self.inner, s => s.n_fluid())
    }
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_dim!(&self.inner, s => vec2d(py, &s.positions()))
    }
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_dim!(&self.inner, s => vec2d(py, &s.velocities()))
    }
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => {
            let mut out = vec![0.0; s.n_particles()];
            for (k, &u) in s.order().iter().enumerate() {
                out[u] = s.masses_internal()[k];
            }
            out.into_pyarray(py)
        })
    }
    #[getter]
    fn kinds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i8>> {
        with_dim!(&self.inner, s => {
            let ones = vec![0i8; s.n_fluid()];
            s.gather_user(&ones, 1i8).into_pyarray(py)
        })
    }
    /// Pressure: the raw multipliers λ (Pa; fluid, walls 0), exact and what the dynamics
    /// uses, speckled by their force-free (checkerboard) component; `pressure_smoothed`
    /// is the field to look at.
    #[getter]
    fn pressure<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.gather_user(s.pressure_internal(), 0.0).into_pyarray(py))
    }
    /// Kernel-smoothed pressure for viewing (Pa; fluid, walls 0): the Shepard-normalised
    /// kernel average of `pressure` over the fluid neighbours within the support at the
    /// current positions, which damps the force-free checkerboard of the raw multipliers.
    /// Post-processing only: reading it changes nothing.
    #[getter]
    fn pressure_smoothed<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        with_dim!(&self.inner, s => {
            let p = py.detach(|| s.pressure_smoothed_internal()).map_err(to_py)?;
            Ok(s.gather_user(&p, 0.0).into_pyarray(py))
        })
    }
    /// Density ρ (fluid; walls NaN).
    #[getter]
    fn density<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.gather_user(s.density_internal(), f64::NAN).into_pyarray(py))
    }
    #[getter]
    fn rest_density<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.gather_user(s.rest_density_internal(), f64::NAN).into_pyarray(py))
    }

    /// The full dynamic state as a dict of numpy arrays and scalars (for checkpoints).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_dim!(&self.inner, s => state_dict(py, &s.checkpoint()))
    }

    /// Restore a state from `state()` of a simulation of the same scene and parameters;
    /// the run then continues bit for bit. Raises ValueError if it does not fit.
    fn load_state(&mut self, py: Python<'_>, state: &Bound<'_, PyAny>) -> PyResult<()> {
        match &mut self.inner {
            Dims::D2(s) => {
                let c = checkpoint_from::<2>(state)?;
                py.detach(|| s.restore(&c)).map_err(to_py)
            }
            Dims::D3(s) => {
                let c = checkpoint_from::<3>(state)?;
                py.detach(|| s.restore(&c)).map_err(to_py)
            }
        }
    }

    /// Kernel-smoothed fluid volume fraction at points (M, D).
    fn colour<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let points: PyArrayLike2<'py, f64, AllowTypeChange> =
            real_numbers(points, "points", false)?.extract()?;
        match &self.inner {
            Dims::D2(s) => {
                let p = rows::<2>(&points, "points", None)?;
                Ok(py.detach(|| s.colour(&p)).map_err(to_py)?.into_pyarray(py))
            }
            Dims::D3(s) => {
                let p = rows::<3>(&points, "points", None)?;
                Ok(py.detach(|| s.colour(&p)).map_err(to_py)?.into_pyarray(py))
            }
        }
    }

    /// The Newton matrix `A = G M⁻¹ Gᵀ` at the current configuration as the three arrays
    /// `(indptr, indices, data)` of a full symmetric CSR matrix; row `r` is the `r`-th
    /// fluid particle in the order of the arrays given to the constructor.
    fn newton_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (indptr, indices, data) = with_dim!(&self.inner, s => {
            py.detach(|| full_csr_user_order(&s.newton_matrix(), s.order(), s.n_fluid()))
        });
        (
            indptr.into_pyarray(py),
            indices.into_pyarray(py),
            data.into_pyarray(py),
        )
            .into_pyobject(py)
    }

    /// The last record as a dict of scalars (empty before any).
    fn last_diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_dim!(&self.inner, s => match s.history().last() {
            Some(x) => engine::record_dict(py, x),
            None => Ok(PyDict::new(py)),
        })
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("dim", self.dim())?;
        with_dim!(&self.inner, s => {
            let c = s.config();
            // The options in the terms of `FluidOptions`, and the solver's in the core's.
            options::write_fluid(&d, c)?;
            engine::set_solver_options(&d, &c.solver)?;
            d.set_item("spacing", c.physics.spacing)?;
            d.set_item("support_radius", s.kernel().radius())?;
            d.set_item("dt", c.dt)?;
            d.set_item("threads", c.threads)?;
            d.set_item("gravity", c.physics.gravity.as_slice().to_vec())?;
            d.set_item("n_particles", s.n_particles())?;
            d.set_item("n_fluid", s.n_fluid())?;
            d.set_item("neighbor_rebuilds", s.rebuilds())?;
            d.set_item("factorizations", s.factorizations())?;
            d.set_item("single_factorizations", s.single_factorizations())?;
            d.set_item("single_factor_fallbacks", s.single_factor_fallbacks())?;
            d.set_item("double_factor_retries", s.double_factor_retries())?;
            d.set_item("symbolic_analyses", s.symbolic_analyses())?;
            let (rows, nnz, lnnz) = s.matrix_stats();
            d.set_item("matrix_rows", rows)?;
            d.set_item("matrix_nnz", nnz)?;
            d.set_item("factor_nnz", lnnz)?;
            let dom = s.domain();
            d.set_item("box_lo", dom.lo.as_slice().to_vec())?;
            d.set_item("box_hi", dom.hi.as_slice().to_vec())?;
            d.set_item("periodic", dom.periodic.to_vec())?;
            let (lo, hi) = (dom.lo.as_slice(), dom.hi.as_slice());
            if dom.periodic.get(2).copied().unwrap_or(false) {
                d.set_item("slab_thickness", hi[2] - lo[2])?;
            }
        });
        Ok(d)
    }
});

/// The solver options' defaults of the core (`SolverOptions`): the one set every
/// simulation, the command line and the Python helpers take when an option is left out.
#[pyfunction]
fn solver_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    engine::set_solver_options(&d, &hpm_core::SolverOptions::default())?;
    Ok(d)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(solver_defaults, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Simulation>()?;
    m.add_function(wrap_pyfunction!(options::fluid_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(options::elastic_defaults, m)?)?;
    elastic::register(m)?;
    let py = m.py();
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    Ok(())
}
