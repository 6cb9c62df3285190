//! The Python front's options objects and the core's typed parameters: every field of
//! `hpm_rs.options.FluidOptions` is named once, in [`fluid_fields`], and every field of
//! `hpm_rs.options.ElasticOptions` once, in [`elastic_fields`]. The same function reads an
//! options object into the core's structs ([`config_from_options`],
//! [`solver_from_options`]) and writes the core's defaults out under the fields' names
//! ([`fluid_defaults`], [`elastic_defaults`], which the Python dataclasses take theirs
//! from), so a default is written once, in the core (`Config::new`, `FluidPhysics::new`,
//! `SolverOptions::default`), and the names of `solve_precision`, `projection` and
//! `core_shape` are mapped to the core's booleans here and nowhere else.

use hpm_core::{
    Config, FactorOptions, FactorOrdering, FreeSurface, HpmError, Integrator, KernelKind,
    LinearSolverKind, SolverOptions, StepOptions,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::to_py;

/// A field's value as the options object holds it.
pub(crate) trait Value: Sized {
    fn read(obj: &Bound<'_, PyAny>) -> PyResult<Self>;
    fn write<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
}

macro_rules! plain {
    ($($t:ty),*) => {$(
        impl Value for $t {
            fn read(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
                obj.extract()
            }
            fn write<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok((*self).into_pyobject(py)?.into_any())
            }
        }
    )*};
}
plain!(f64, usize, u32, u64, Option<f64>);

/// A field held as a name (`parse` of the name, `name` of the value).
macro_rules! named {
    ($($t:ty),*) => {$(
        impl Value for $t {
            fn read(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
                let name: String = obj.extract()?;
                <$t>::parse(&name).map_err(to_py)
            }
            fn write<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(PyString::new(py, self.name()).into_any())
            }
        }
    )*};
}

/// The profile of the core repulsion: `FluidPhysics::core_smooth` by name.
#[derive(Clone, Copy, PartialEq)]
enum CoreShape {
    Cusp,
    Smooth,
}

impl CoreShape {
    fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "cusp" => Ok(Self::Cusp),
            "smooth" => Ok(Self::Smooth),
            other => Err(HpmError::InvalidInput(format!(
                "must be 'cusp' or 'smooth', got {other:?}"
            ))),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Self::Cusp => "cusp",
            Self::Smooth => "smooth",
        }
    }
}

/// The momentum projection's form: `StepOptions::defer_projection` by name.
#[derive(Clone, Copy, PartialEq)]
enum Projection {
    Deferred,
    EveryStep,
}

impl Projection {
    fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "deferred" => Ok(Self::Deferred),
            "every-step" => Ok(Self::EveryStep),
            other => Err(HpmError::InvalidInput(format!(
                "must be 'deferred' or 'every-step', got {other:?}"
            ))),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Self::Deferred => "deferred",
            Self::EveryStep => "every-step",
        }
    }
}

/// The Cholesky solver's precision: `FactorOptions::single_precision_solves` and
/// `single_precision_factor` by one name.
#[derive(Clone, Copy, PartialEq)]
enum Precision {
    Double,
    Single,
    SingleFactor,
}

impl Precision {
    fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "double" => Ok(Self::Double),
            "single" => Ok(Self::Single),
            "single-factor" => Ok(Self::SingleFactor),
            other => Err(HpmError::InvalidInput(format!(
                "must be 'double', 'single' or 'single-factor', got {other:?}"
            ))),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Self::Double => "double",
            Self::Single => "single",
            Self::SingleFactor => "single-factor",
        }
    }
    fn of(f: &FactorOptions) -> Self {
        match (f.single_precision_solves, f.single_precision_factor) {
            (false, _) => Self::Double,
            (true, false) => Self::Single,
            (true, true) => Self::SingleFactor,
        }
    }
    fn set(self, f: &mut FactorOptions) {
        f.single_precision_solves = self != Self::Double;
        f.single_precision_factor = self == Self::SingleFactor;
    }
}

named!(
    KernelKind,
    FreeSurface,
    LinearSolverKind,
    FactorOrdering,
    Integrator,
    CoreShape,
    Projection,
    Precision
);

/// What a list of fields is walked with: reading an object into the values, or writing
/// the values out.
pub(crate) trait Fields {
    fn field<T: Value>(&mut self, name: &'static str, value: &mut T) -> PyResult<()>;
}

/// Reads each field from the attribute of its name; an error names the field
/// (`options.<field>: ...`, of the type the reading raised).
struct Read<'a, 'py>(&'a Bound<'py, PyAny>);

impl Fields for Read<'_, '_> {
    fn field<T: Value>(&mut self, name: &'static str, value: &mut T) -> PyResult<()> {
        let py = self.0.py();
        let named =
            |e: PyErr| PyErr::from_type(e.get_type(py), format!("options.{name}: {}", e.value(py)));
        *value = T::read(&self.0.getattr(name).map_err(named)?).map_err(named)?;
        Ok(())
    }
}

/// Writes each field into a dict under its name.
struct Write<'a, 'py>(&'a Bound<'py, PyDict>);

impl Fields for Write<'_, '_> {
    fn field<T: Value>(&mut self, name: &'static str, value: &mut T) -> PyResult<()> {
        self.0.set_item(name, value.write(self.0.py())?)
    }
}

/// The integrator's fields both options objects hold.
fn step_fields(f: &mut impl Fields, s: &mut StepOptions) -> PyResult<()> {
    f.field("integrator", &mut s.integrator)?;
    f.field("tolerance", &mut s.tolerance)?;
    f.field("max_newton", &mut s.max_newton)?;
    let mut projection = if s.defer_projection {
        Projection::Deferred
    } else {
        Projection::EveryStep
    };
    f.field("projection", &mut projection)?;
    s.defer_projection = projection == Projection::Deferred;
    Ok(())
}

/// The fields of `hpm_rs.options.FluidOptions` and where each lives in the core's
/// [`Config`].
pub(crate) fn fluid_fields<const D: usize>(
    f: &mut impl Fields,
    cfg: &mut Config<D>,
) -> PyResult<()> {
    let p = &mut cfg.physics;
    f.field("free_surface", &mut p.free_surface)?;
    f.field("kernel", &mut p.kernel)?;
    f.field("support", &mut p.support)?;
    f.field("rest_density", &mut p.rest_density)?;
    f.field("core_radius", &mut p.core_radius)?;
    f.field("core_pressure", &mut p.core_pressure)?;
    let mut shape = if p.core_smooth {
        CoreShape::Smooth
    } else {
        CoreShape::Cusp
    };
    f.field("core_shape", &mut shape)?;
    p.core_smooth = shape == CoreShape::Smooth;
    let k = &mut cfg.solver.factor;
    f.field("linear_solver", &mut k.linear_solver)?;
    f.field("ordering", &mut k.ordering)?;
    f.field("symbolic_reuse", &mut k.symbolic_reuse)?;
    let mut precision = Precision::of(k);
    f.field("solve_precision", &mut precision)?;
    precision.set(k);
    f.field("refactor_newton", &mut k.refactor_newton)?;
    step_fields(f, &mut cfg.solver.step)?;
    f.field("skin", &mut cfg.skin)?;
    Ok(())
}

/// The fields of `hpm_rs.options.ElasticOptions`: the elastic simulation's integrator
/// and Newton iteration.
pub(crate) fn elastic_fields(f: &mut impl Fields, o: &mut SolverOptions) -> PyResult<()> {
    step_fields(f, &mut o.step)?;
    f.field("exact_newton_after", &mut o.step.exact_newton_after)?;
    f.field("anderson", &mut o.step.anderson)?;
    Ok(())
}

/// The fluid options object `options` (a `FluidOptions`) read into `cfg`.
pub(crate) fn config_from_options<const D: usize>(
    options: &Bound<'_, PyAny>,
    cfg: &mut Config<D>,
) -> PyResult<()> {
    fluid_fields(&mut Read(options), cfg)
}

/// The elastic options object `options` (an `ElasticOptions`) read into `solver`.
pub(crate) fn solver_from_options(
    options: &Bound<'_, PyAny>,
    solver: &mut SolverOptions,
) -> PyResult<()> {
    elastic_fields(&mut Read(options), solver)
}

/// `cfg` in the terms of `FluidOptions`, added to `d`.
pub(crate) fn write_fluid<const D: usize>(d: &Bound<'_, PyDict>, cfg: &Config<D>) -> PyResult<()> {
    fluid_fields(&mut Write(d), &mut cfg.clone())
}

/// `solver` in the terms of `ElasticOptions`, added to `d`.
pub(crate) fn write_elastic(d: &Bound<'_, PyDict>, solver: &SolverOptions) -> PyResult<()> {
    elastic_fields(&mut Write(d), &mut solver.clone())
}

/// The defaults of `hpm_rs.options.FluidOptions`: a fluid simulation's physics, solver and
/// skin when no options are given (`Config::new`).
#[pyfunction]
pub(crate) fn fluid_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    write_fluid(&d, &Config::<2>::new(1.0, 1.0))?;
    Ok(d)
}

/// The defaults of `hpm_rs.options.ElasticOptions`: an elastic simulation's integrator and
/// Newton iteration when no options are given (`SolverOptions::default`).
#[pyfunction]
pub(crate) fn elastic_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    write_elastic(&d, &SolverOptions::default())?;
    Ok(d)
}
