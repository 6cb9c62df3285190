//! The fluid simulation's constructor arguments: the particle arrays, the box and the
//! options object checked and turned into the core's `ParticleInput`, `Domain` and
//! `Config`.

use hpm_core::{Config, Domain, Kind, ParticleInput, Vector};
use numpy::{AllowTypeChange, PyArrayLike2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::options::config_from_options;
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

/// The fluid simulation of the particle arrays, the box and walls, and the parameters:
/// `Config::new(spacing, dt)` with the gravity and threads given and, when given, the
/// fields of the options object (`FluidOptions`, [`config_from_options`]).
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
    dt: f64,
    spacing: f64,
    threads: usize,
    options: Option<&Bound<'_, PyAny>>,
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
    let mut cfg = Config::<D>::new(spacing, dt);
    cfg.physics.gravity = vector::<D>(&gravity, "gravity", Vector::<D>::zeros())?;
    cfg.threads = threads;
    if let Some(options) = options {
        config_from_options(options, &mut cfg)?;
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
