//! The one place where Rust errors become Python exceptions. Every class derives from
//! `RacerError`, which racer/errors.py re-exports as the base of all of racer's errors.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(_native, RacerError, PyException, "Base class of every racer error.");
create_exception!(_native, ParameterError, RacerError, "A parameter is missing or out of range.");
create_exception!(_native, GeometryError, RacerError, "A geometric solve (PnP) has no answer for this input.");
create_exception!(_native, EstimationError, RacerError, "The state estimator cannot fit its buffers (too few usable samples).");

/// Errors of the crates under rust/, wrapped so that the conversion lives here only.
pub enum NativeError {
    Param(quadsim::ParamError),
    Missing { field: String },
    Raster(raster::RasterError),
    Pnp(pnp::PnpError),
    Mhe(mhe::MheError),
    Profile(pointmass::ProfileError),
    Value(String),
}

impl From<quadsim::ParamError> for NativeError {
    fn from(e: quadsim::ParamError) -> Self {
        NativeError::Param(e)
    }
}

impl From<NativeError> for PyErr {
    fn from(e: NativeError) -> PyErr {
        match e {
            NativeError::Param(p) => ParameterError::new_err(p.to_string()),
            NativeError::Missing { field } => {
                ParameterError::new_err(format!("{field}: missing or not a number"))
            }
            NativeError::Raster(r) => ParameterError::new_err(r.to_string()),
            NativeError::Pnp(e @ pnp::PnpError::BadSetting(_)) => ParameterError::new_err(e.to_string()),
            NativeError::Pnp(e) => GeometryError::new_err(e.to_string()),
            NativeError::Mhe(e @ (mhe::MheError::TooFewSamples { .. } | mhe::MheError::NoFit)) => EstimationError::new_err(e.to_string()),
            NativeError::Mhe(e) => ParameterError::new_err(e.to_string()),
            NativeError::Profile(e) => ParameterError::new_err(e.to_string()),
            NativeError::Value(msg) => ParameterError::new_err(msg),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("RacerError", py.get_type::<RacerError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("GeometryError", py.get_type::<GeometryError>())?;
    m.add("EstimationError", py.get_type::<EstimationError>())?;
    Ok(())
}
