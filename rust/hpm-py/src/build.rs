//! The fluid simulation's constructor arguments: the particle arrays and the parameters
//! checked and turned into the core's `ParticleInput`, `Domain` and `Config`.

use hpm_core::{
    Config, Domain, FactorOrdering, FreeSurface, Integrator, KernelKind, Kind, LinearSolverKind,
    ParticleInput, Vector,
};
use numpy::{AllowTypeChange, PyArrayLike2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{rows, to_py};

fn vector<const D: usize>(
    v: &Option<Vec<f64>>,
    name: &str,
    default: Vector<D>,
) -> PyResult<Vector<D>> {
    match v {
        None => Ok(default),
        Some(v) if v.len() == D => Ok(Vector::<D>::from_column_slice(v)),
        Some(v) => Err(PyValueError::new_err(format!(
            "{name} must have {D} components, got {}",
            v.len()
        ))),
    }
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn build<const D: usize>(
    positions: &PyArrayLike2<'_, f64, AllowTypeChange>,
    velocities: &PyArrayLike2<'_, f64, AllowTypeChange>,
    masses: Vec<f64>,
    kinds: Vec<Kind>,
    volumes: Option<Vec<f64>>,
    box_lo: Option<Vec<f64>>,
    box_hi: Option<Vec<f64>>,
    periodic: Option<Vec<bool>>,
    gravity: Option<Vec<f64>>,
    walls: Vec<(usize, f64, i32, usize)>,
    config: ConfigArgs,
) -> PyResult<hpm_core::Simulation<D>> {
    let n = masses.len();
    let q = rows::<D>(positions, "positions", Some(n))?;
    let v = rows::<D>(velocities, "velocities", Some(n))?;
    let periodic_v = periodic.unwrap_or_else(|| vec![false; D]);
    if periodic_v.len() != D {
        return Err(PyValueError::new_err(format!(
            "periodic must have {D} entries, got {}",
            periodic_v.len()
        )));
    }
    let mut per = [false; D];
    per.copy_from_slice(&periodic_v);
    if per.iter().any(|&p| p) && (box_lo.is_none() || box_hi.is_none()) {
        return Err(PyValueError::new_err(
            "periodic axes need box_lo and box_hi",
        ));
    }
    let lo = vector::<D>(&box_lo, "box_lo", Vector::<D>::zeros())?;
    let hi = vector::<D>(&box_hi, "box_hi", Vector::<D>::zeros())?;
    let domain = Domain::new(lo, hi, per).map_err(to_py)?;
    let mut cfg = Config::<D>::new(config.spacing, config.dt);
    cfg.physics.gravity = vector::<D>(&gravity, "gravity", Vector::<D>::zeros())?;
    cfg.physics.kernel = KernelKind::parse(&config.kernel).map_err(to_py)?;
    cfg.physics.support = config.support;
    cfg.physics.free_surface = FreeSurface::parse(&config.free_surface).map_err(to_py)?;
    cfg.physics.rest_density = config.rest_density;
    cfg.skin = config.skin;
    cfg.threads = config.threads;
    cfg.physics.core_radius = config.core_radius;
    cfg.physics.core_pressure = config.core_pressure;
    cfg.physics.core_smooth = match config.core_shape.as_str() {
        "cusp" => false,
        "smooth" => true,
        other => {
            return Err(PyValueError::new_err(format!(
                "core_shape must be 'cusp' or 'smooth', got {other:?}"
            )))
        }
    };
    // Solver options left out keep the core's one set of defaults (`SolverOptions`).
    let o = &mut cfg.solver;
    if let Some(v) = config.tolerance {
        o.step.tolerance = v;
    }
    if let Some(v) = config.max_newton {
        o.step.max_newton = v;
    }
    if let Some(v) = &config.linear_solver {
        o.factor.linear_solver = LinearSolverKind::parse(v).map_err(to_py)?;
    }
    if let Some(v) = &config.ordering {
        o.factor.ordering = FactorOrdering::parse(v).map_err(to_py)?;
    }
    if let Some(v) = &config.integrator {
        o.step.integrator = Integrator::parse(v).map_err(to_py)?;
    }
    if let Some(v) = config.symbolic_reuse {
        o.factor.symbolic_reuse = v;
    }
    if let Some(v) = config.single_precision_solves {
        o.factor.single_precision_solves = v;
    }
    if let Some(v) = config.single_precision_factor {
        o.factor.single_precision_factor = v;
    }
    if let Some(v) = config.refactor_newton {
        o.factor.refactor_newton = v;
    }
    if let Some(v) = config.defer_projection {
        o.step.defer_projection = v;
    }
    let input = ParticleInput {
        positions: q,
        velocities: v,
        masses,
        kinds,
        volumes,
    };
    hpm_core::Simulation::with_planar_walls(input, domain, cfg, walls).map_err(to_py)
}

pub(crate) struct ConfigArgs {
    pub(crate) dt: f64,
    pub(crate) spacing: f64,
    pub(crate) kernel: String,
    pub(crate) support: f64,
    pub(crate) tolerance: Option<f64>,
    pub(crate) max_newton: Option<usize>,
    pub(crate) free_surface: String,
    pub(crate) rest_density: Option<f64>,
    pub(crate) linear_solver: Option<String>,
    pub(crate) ordering: Option<String>,
    pub(crate) skin: f64,
    pub(crate) threads: usize,
    pub(crate) integrator: Option<String>,
    pub(crate) core_radius: f64,
    pub(crate) core_pressure: f64,
    pub(crate) core_shape: String,
    pub(crate) symbolic_reuse: Option<u64>,
    pub(crate) single_precision_solves: Option<bool>,
    pub(crate) single_precision_factor: Option<bool>,
    pub(crate) refactor_newton: Option<u32>,
    pub(crate) defer_projection: Option<bool>,
}
