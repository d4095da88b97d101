//! Bindings of the referee crate: the screen of a batch of truth samples (racer/sim/referee.py).

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::errors::NativeError;

/// One gate as (centre (3,), world_from_gate (3, 3), box centres (6, 3), box halves (6, 3), reach along x).
type GateArgs = ([f64; 3], [[f64; 3]; 3], [[f64; 3]; ::referee::BOXES], [[f64; 3]; ::referee::BOXES], f64);
/// (podium height, airborne height, floor clearance, ceiling, hall north-east lo (2,), hi (2,), collision radius), metres.
type LimitArgs = (f64, f64, f64, f64, [f64; 2], [f64; 2], f64);
/// (q (N, G, 3) in each gate's frame, airborne (N,), odd (N,)).
type ScreenArrays<'py> = (Bound<'py, PyArray3<f64>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>);

/// RefereeScreen(gates, limits): a track's gates and hall as the referee screens samples
/// against them; built once a run.
#[pyclass(name = "RefereeScreen", module = "racer._native", frozen)]
pub struct PyRefereeScreen {
    gates: Vec<::referee::Gate>,
    limits: ::referee::Limits,
}

#[pymethods]
impl PyRefereeScreen {
    #[new]
    fn new(gates: Vec<GateArgs>, limits: LimitArgs) -> Self {
        let gates = gates
            .into_iter()
            .map(|(centre_ned_m, world_from_gate, box_centres_m, box_halves_m, reach_x_m)| ::referee::Gate { centre_ned_m, world_from_gate, box_centres_m, box_halves_m, reach_x_m })
            .collect();
        let (podium_height_m, airborne_height_m, floor_clearance_m, ceiling_m, lo_ne_m, hi_ne_m, collision_radius_m) = limits;
        let limits = ::referee::Limits { podium_height_m, airborne_height_m, floor_clearance_m, ceiling_m, lo_ne_m, hi_ne_m, collision_radius_m };
        PyRefereeScreen { gates, limits }
    }

    /// screen(positions_ned_m (N, 3), airborne, last_x_m (G,) or None) -> (q (N, G, 3), airborne (N,), odd (N,))
    ///
    /// Keeps the GIL: a control period's handful of samples takes microseconds.
    #[pyo3(signature = (positions_ned_m, airborne, last_x_m=None))]
    fn screen<'py>(&self, py: Python<'py>, positions_ned_m: PyReadonlyArray2<'py, f64>, airborne: bool, last_x_m: Option<PyReadonlyArray1<'py, f64>>) -> Result<ScreenArrays<'py>, NativeError> {
        let p = positions_ned_m.as_array();
        if p.shape()[1] != 3 {
            return Err(NativeError::Value(format!("positions_ned_m must be (N, 3) float64, got {:?}", p.shape())));
        }
        let rows: Vec<[f64; 3]> = p.outer_iter().map(|r| [r[0], r[1], r[2]]).collect();
        let last: Option<Vec<f64>> = last_x_m.map(|x| x.as_array().to_vec());
        if let Some(x) = &last {
            if x.len() != self.gates.len() {
                return Err(NativeError::Value(format!("last_x_m must have one value a gate ({}), got {}", self.gates.len(), x.len())));
            }
        }
        let s = ::referee::screen(&self.gates, &self.limits, &rows, airborne, last.as_deref());
        let q = Array3::from_shape_vec((rows.len(), self.gates.len(), 3), s.q_gate_m).map_err(|e| NativeError::Value(e.to_string()))?;
        Ok((q.into_pyarray(py), s.airborne.into_pyarray(py), s.odd.into_pyarray(py)))
    }
}
