//! Bindings of the logrows crate: sample rows to MCAP message records for the flight log.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::errors::NativeError;

/// RowLayout(fields, width): how rows of `width` numbers become JSON objects. `fields` are
/// (key, first column, kind, count) with kind "number", "array" (count numbers) or "bool".
#[pyclass(name = "RowLayout", module = "racer._native", frozen)]
pub struct PyRowLayout {
    inner: ::logrows::Layout,
}

#[pymethods]
impl PyRowLayout {
    #[new]
    fn new(fields: Vec<(String, usize, String, usize)>, width: usize) -> Result<Self, NativeError> {
        let fields = fields
            .into_iter()
            .map(|(key, column, kind, count)| {
                let kind = match kind.as_str() {
                    "number" => ::logrows::Kind::Number,
                    "bool" => ::logrows::Kind::Bool,
                    "array" => ::logrows::Kind::Array(count),
                    other => return Err(NativeError::Value(format!("field {key}: kind {other:?}, expected number, array or bool"))),
                };
                Ok(::logrows::Field { key, column, kind })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let inner = ::logrows::Layout::new(fields, width).map_err(|e| NativeError::Value(e.to_string()))?;
        Ok(PyRowLayout { inner })
    }

    #[getter]
    fn width(&self) -> usize {
        self.inner.width()
    }
}

/// mcap_row_records(layout, rows, channel_id, first_sequence) -> (records, index)
///
/// The MCAP message records (bytes) of every row of `rows` ((N, layout.width) float64), one
/// JSON object each, and `index` ((N, 2) uint64): each record's log time (ns) and offset in
/// `records`. Releases the GIL while encoding.
#[pyfunction]
pub fn mcap_row_records<'py>(
    py: Python<'py>,
    layout: &PyRowLayout,
    rows: PyReadonlyArray2<'py, f64>,
    channel_id: u16,
    first_sequence: u32,
) -> Result<(Bound<'py, PyBytes>, Bound<'py, PyArray2<u64>>), NativeError> {
    if rows.shape()[1] != layout.inner.width() {
        return Err(NativeError::Value(format!("rows must be (N, {}) float64, got {:?}", layout.inner.width(), rows.shape())));
    }
    let data = rows.as_slice().map_err(|_| NativeError::Value("rows must be C-contiguous".into()))?;
    let (records, index) = py.detach(|| {
        let mut out = Vec::with_capacity(data.len() * 24 + 64);
        let index = ::logrows::message_records(&layout.inner, data, channel_id, first_sequence, &mut out);
        (out, index)
    });
    let n = index.len();
    let flat: Vec<u64> = index.into_iter().flat_map(|(t, o)| [t, o]).collect();
    let index = Array2::from_shape_vec((n, 2), flat).unwrap_or_else(|_| Array2::zeros((0, 2)));
    Ok((PyBytes::new(py, &records), index.into_pyarray(py)))
}

/// base64(data) -> bytes: standard base64 with padding, the GIL released (a logged camera
/// frame's 80 kB in ~0.05 ms; the standard library's holds the GIL ~1 ms, which the control
/// thread would wait for).
#[pyfunction]
pub fn base64<'py>(py: Python<'py>, data: &[u8]) -> Bound<'py, PyBytes> {
    let out = py.detach(|| ::logrows::base64(data));
    PyBytes::new(py, &out)
}
