//! Python class `ElasticSimulation`: hyperelastic Hamiltonian particle solids
//! (`hpm_core::system::elastic`), 2D (plane strain) and 3D.

use crate::engine::{particles, per_particle, with_dim, Dims};
use crate::options::solver_from_options;
use crate::{rows, to_py, vec2d};
use hpm_core::system::elastic::{BodyInput, ElasticState, Material, MaterialKind, Wall};
use hpm_core::{ElasticConfig, ElasticSimulation as Core, KernelKind, Vector};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayLike1, PyArrayLike2,
    PyArrayMethods, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

type Inner = Dims<Core<2>, Core<3>>;

/// Hyperelastic particle bodies (Störmer–Verlet; RATTLE for the incompressible material).
#[pyclass(module = "hpm_rs._core")]
pub struct ElasticSimulation {
    inner: Inner,
}

struct Args {
    masses: Vec<f64>,
    body: Vec<u32>,
    prescribed: Vec<bool>,
    material: Material,
    dt: f64,
    spacing: f64,
    support: f64,
    kernel: KernelKind,
    hourglass: f64,
    gravity: Option<Vec<f64>>,
    contact_stiffness: Option<f64>,
    contact_distance: f64,
    walls: Vec<(Vec<f64>, f64)>,
    threads: usize,
}

fn build<const D: usize>(
    positions: &PyArrayLike2<'_, f64, AllowTypeChange>,
    velocities: &PyArrayLike2<'_, f64, AllowTypeChange>,
    a: Args,
    options: Option<&Bound<'_, PyAny>>,
) -> PyResult<Core<D>> {
    let n = a.masses.len();
    let q = rows::<D>(positions, "positions", Some(n))?;
    let v = rows::<D>(velocities, "velocities", Some(n))?;
    let mut cfg = ElasticConfig::<D>::new(a.spacing, a.dt);
    if let Some(g) = a.gravity {
        if g.len() != D {
            return Err(PyValueError::new_err(format!(
                "gravity must have {D} components, got {}",
                g.len()
            )));
        }
        cfg.physics.gravity = Vector::<D>::from_column_slice(&g);
    }
    cfg.physics.support = a.support;
    cfg.physics.kernel = a.kernel;
    cfg.physics.hourglass = a.hourglass;
    cfg.physics.contact_stiffness = a.contact_stiffness;
    cfg.physics.contact_distance = a.contact_distance;
    // Without an options object the solver keeps the core's one set of defaults.
    if let Some(options) = options {
        solver_from_options(options, &mut cfg.solver)?;
    }
    cfg.threads = a.threads;
    for (w, (normal, offset)) in a.walls.into_iter().enumerate() {
        if normal.len() != D {
            return Err(PyValueError::new_err(format!(
                "wall {w}: the normal must have {D} components, got {}",
                normal.len()
            )));
        }
        cfg.physics.walls.push(Wall {
            normal: Vector::<D>::from_column_slice(&normal),
            offset,
        });
    }
    let input = BodyInput {
        positions: q,
        velocities: v,
        masses: a.masses,
        body: a.body,
        prescribed: a.prescribed,
    };
    Core::new(input, a.material, cfg).map_err(to_py)
}

/// What a state must match to be loaded: particle count, dimension, dt, spacing, the
/// material constants and the hourglass stiffness.
fn fingerprint<const D: usize>(sim: &Core<D>) -> Vec<f64> {
    let c = sim.config();
    let m = sim.material();
    vec![
        sim.n_particles() as f64,
        D as f64,
        c.dt,
        c.physics.spacing,
        c.physics.support,
        c.physics.hourglass,
        m.density,
        m.youngs_modulus,
        m.poisson_ratio,
        sim.multipliers().len() as f64,
    ]
}

fn state_dict<'py, const D: usize>(py: Python<'py>, sim: &Core<D>) -> PyResult<Bound<'py, PyDict>> {
    let s = sim.state();
    let d = PyDict::new(py);
    d.set_item("fingerprint", fingerprint(sim).into_pyarray(py))?;
    d.set_item("positions", vec2d(py, &s.q)?)?;
    d.set_item("momenta", vec2d(py, &s.p)?)?;
    d.set_item("multipliers", s.lambda_half.clone().into_pyarray(py))?;
    d.set_item(
        "multipliers_prev",
        s.lambda_half_prev.clone().into_pyarray(py),
    )?;
    d.set_item("pressure", s.pressure.clone().into_pyarray(py))?;
    d.set_item("pressure_prev", s.pressure_prev.clone().into_pyarray(py))?;
    d.set_item("step_count", s.step)?;
    d.set_item("time", s.time)?;
    d.set_item("deferred_dt", sim.deferred_dt().unwrap_or(0.0))?;
    Ok(d)
}

fn load<const D: usize>(sim: &mut Core<D>, d: &Bound<'_, PyDict>) -> PyResult<()> {
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(k)?
            .ok_or_else(|| PyValueError::new_err(format!("state lacks '{k}'")))
    };
    // Required, as for the fluid: a state without it could belong to anything.
    let fp: PyArrayLike1<'_, f64, AllowTypeChange> = get("fingerprint")?.extract()?;
    let given: Vec<f64> = fp.as_array().iter().copied().collect();
    if given != fingerprint(sim) {
        return Err(PyValueError::new_err(
            "the state belongs to another simulation (fingerprint mismatch: particle \
             count, dimension, dt, spacing, support, hourglass or material differ)",
        ));
    }
    let n = sim.n_particles();
    let q: PyArrayLike2<'_, f64, AllowTypeChange> = get("positions")?.extract()?;
    let p: PyArrayLike2<'_, f64, AllowTypeChange> = get("momenta")?.extract()?;
    let vector = |k: &str| -> PyResult<Vec<f64>> {
        let v: PyArrayLike1<'_, f64, AllowTypeChange> = get(k)?.extract()?;
        Ok(v.as_array().iter().copied().collect())
    };
    let lambda = vector("multipliers")?;
    // States written before the multipliers' history was kept start it from the last one.
    let or_last = |k: &str| -> PyResult<Vec<f64>> {
        match d.get_item(k)? {
            Some(_) => vector(k),
            None => Ok(lambda.clone()),
        }
    };
    let state = ElasticState {
        q: rows::<D>(&q, "state positions", Some(n))?,
        p: rows::<D>(&p, "state momenta", Some(n))?,
        lambda_half_prev: or_last("multipliers_prev")?,
        pressure: or_last("pressure")?,
        pressure_prev: or_last("pressure_prev")?,
        active: vec![true; lambda.len()],
        lambda_half: lambda,
        step: get("step_count")?.extract()?,
        time: get("time")?.extract()?,
    };
    sim.load_state(state).map_err(to_py)?;
    // A deferred projection (0: none) is restored with the state it belongs to.
    let deferred: f64 = match d.get_item("deferred_dt")? {
        Some(v) => v.extract()?,
        None => 0.0,
    };
    sim.set_deferred_dt(Some(deferred));
    Ok(())
}

crate::engine::engine_class!(ElasticSimulation {
    #[new]
    #[pyo3(signature = (
        positions, velocities, masses, *, dt, spacing, material="neo_hookean".to_string(),
        density, youngs_modulus, poisson_ratio, body=None, prescribed=None, gravity=None,
        support=2.5, kernel="wendland_c2".to_string(), hourglass=0.1, contact_stiffness=None,
        contact_distance=1.0, walls=None, threads=0, options=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        positions: &Bound<'_, PyAny>,
        velocities: &Bound<'_, PyAny>,
        masses: &Bound<'_, PyAny>,
        dt: f64,
        spacing: f64,
        material: String,
        density: f64,
        youngs_modulus: f64,
        poisson_ratio: f64,
        body: Option<&Bound<'_, PyAny>>,
        prescribed: Option<&Bound<'_, PyAny>>,
        gravity: Option<Vec<f64>>,
        support: f64,
        kernel: String,
        hourglass: f64,
        contact_stiffness: Option<f64>,
        contact_distance: f64,
        walls: Option<Vec<(Vec<f64>, f64)>>,
        threads: usize,
        options: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (positions, velocities, masses) = particles(positions, velocities, masses)?;
        let n = masses.len();
        let body: Vec<u32> = match per_particle::<i64>(body, "body", n, true)? {
            None => vec![0; n],
            Some(b) => {
                let mut out = Vec::with_capacity(n);
                for (i, &x) in b.iter().enumerate() {
                    if !(0..=u32::MAX as i64).contains(&x) {
                        return Err(PyValueError::new_err(format!(
                            "body[{i}] = {x}: body ids must be non-negative"
                        )));
                    }
                    out.push(x as u32);
                }
                out
            }
        };
        let prescribed: Vec<bool> =
            per_particle(prescribed, "prescribed", n, true)?.unwrap_or_else(|| vec![false; n]);
        let kind = MaterialKind::parse(&material).map_err(to_py)?;
        let material =
            Material::new(kind, density, youngs_modulus, poisson_ratio).map_err(to_py)?;
        let shape = positions.shape().to_vec();
        let args = Args {
            masses,
            body,
            prescribed,
            material,
            dt,
            spacing,
            support,
            kernel: KernelKind::parse(&kernel).map_err(to_py)?,
            hourglass,
            gravity,
            contact_stiffness,
            contact_distance,
            walls: walls.unwrap_or_default(),
            threads,
        };
        let inner = match shape.get(1) {
            Some(2) => Dims::D2(Box::new(build::<2>(&positions, &velocities, args, options)?)),
            Some(3) => Dims::D3(Box::new(build::<3>(&positions, &velocities, args, options)?)),
            _ => {
                return Err(PyValueError::new_err(format!(
                    "positions must have shape (N, 2) or (N, 3), got {shape:?}"
                )))
            }
        };
        Ok(Self { inner })
    }

    #[getter]
    fn n_particles(&self) -> usize {
        with_dim!(&self.inner, s => s.n_particles())
    }
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_dim!(&self.inner, s => vec2d(py, s.positions()))
    }
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_dim!(&self.inner, s => vec2d(py, &s.velocities()))
    }
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.masses().to_vec().into_pyarray(py))
    }
    #[getter]
    fn volumes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.volumes().to_vec().into_pyarray(py))
    }
    #[getter]
    fn body<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        with_dim!(&self.inner, s => s.bodies().iter().map(|&b| b as i64).collect::<Vec<_>>().into_pyarray(py))
    }
    #[getter]
    fn prescribed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        with_dim!(&self.inner, s => s.prescribed().into_pyarray(py))
    }
    /// Multipliers of `J_i − 1 = 0` (one per free particle; empty without constraints).
    #[getter]
    fn multipliers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.multipliers().to_vec().into_pyarray(py))
    }
    /// `J_i = det F_i` at the current positions.
    #[getter]
    fn jacobians<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_dim!(&self.inner, s => s.jacobians().into_pyarray(py))
    }
    /// `F_i`, shape (N, D, D).
    #[getter]
    fn deformation_gradients<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let d = self.dim();
        with_dim!(&self.inner, s => {
            let f = s.deformation_gradients();
            let mut flat = Vec::with_capacity(f.len() * d * d);
            for m in &f {
                for a in 0..d {
                    for b in 0..d {
                        flat.push(m[(a, b)]);
                    }
                }
            }
            flat.into_pyarray(py).reshape([f.len(), d, d])
        })
    }

    /// `(U, ∂U/∂q)` at arbitrary positions (strain + hourglass + gravity + contact/walls).
    fn potential_and_gradient<'py>(
        &self,
        py: Python<'py>,
        positions: PyArrayLike2<'py, f64, AllowTypeChange>,
    ) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
        let n = self.n_particles();
        match &self.inner {
            Dims::D2(s) => {
                let q = rows::<2>(&positions, "positions", Some(n))?;
                let (u, g) = py.detach(|| s.potential_at(&q)).map_err(to_py)?;
                Ok((u, vec2d(py, &g)?))
            }
            Dims::D3(s) => {
                let q = rows::<3>(&positions, "positions", Some(n))?;
                let (u, g) = py.detach(|| s.potential_at(&q)).map_err(to_py)?;
                Ok((u, vec2d(py, &g)?))
            }
        }
    }

    /// The dynamic state (positions, momenta, multipliers, step_count, time): restoring it
    /// with `load_state` continues bitwise identically.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_dim!(&self.inner, s => state_dict(py, s))
    }

    fn load_state(&mut self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        with_dim!(&mut self.inner, s => load(s, state))
    }

    /// The diagnostics of the current state as a dict of scalars.
    fn last_diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_dim!(&self.inner, s => crate::engine::record_dict(py, &s.measure()))
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("dim", self.dim())?;
        with_dim!(&self.inner, s => {
            let c = s.config();
            let m = s.material();
            d.set_item("material", m.kind.name())?;
            d.set_item("density", m.density)?;
            d.set_item("youngs_modulus", m.youngs_modulus)?;
            d.set_item("poisson_ratio", m.poisson_ratio)?;
            d.set_item("lame_lambda", m.lambda)?;
            d.set_item("shear_modulus", m.mu)?;
            d.set_item("bulk_modulus", m.bulk_modulus())?;
            d.set_item("wave_speed", m.wave_speed())?;
            d.set_item("spacing", c.physics.spacing)?;
            d.set_item("support", c.physics.support)?;
            d.set_item("support_radius", s.kernel().radius())?;
            d.set_item("kernel", c.physics.kernel.name())?;
            d.set_item("dt", c.dt)?;
            d.set_item("hourglass", c.physics.hourglass)?;
            d.set_item("gravity", c.physics.gravity.as_slice().to_vec())?;
            d.set_item("contact_distance", c.physics.contact_distance)?;
            d.set_item("contact_stiffness", c.physics.contact_stiffness.unwrap_or(m.youngs_modulus))?;
            d.set_item("n_walls", c.physics.walls.len())?;
            // The options in the terms of `ElasticOptions`, and the solver's in the core's.
            crate::options::write_elastic(&d, &c.solver)?;
            crate::engine::set_solver_options(&d, &c.solver)?;
            d.set_item("threads", c.threads)?;
            d.set_item("n_particles", s.n_particles())?;
            d.set_item("reference_pairs", s.reference_pairs())?;
            d.set_item("constrained", s.has_constraints())?;
            let (rows, nnz, lnnz) = s.matrix_stats();
            d.set_item("matrix_rows", rows)?;
            d.set_item("matrix_nnz", nnz)?;
            d.set_item("factor_nnz", lnnz)?;
            d.set_item("factorizations", s.factorizations())?;
        });
        Ok(d)
    }
});

/// Registers the class in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ElasticSimulation>()
}
