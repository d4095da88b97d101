//! racer._native: thin pyo3 bindings over the pure crates in rust/. No algorithm lives here.

use pyo3::prelude::*;

mod arrays;
mod errors;
mod logrows;
mod referee;
mod mhe;
mod plan;
mod pnp;
mod prior;
mod raster;
mod sim;
mod snake;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<sim::PyQuadSimulator>()?;
    m.add("TRUTH_COLUMNS", sim::TRUTH_COLUMNS)?;
    m.add_function(wrap_pyfunction!(raster::fill_polygons, m)?)?;
    m.add_function(wrap_pyfunction!(raster::fill_textured, m)?)?;
    m.add_function(wrap_pyfunction!(raster::project_quads, m)?)?;
    m.add_function(wrap_pyfunction!(raster::blur_passes, m)?)?;
    m.add_function(wrap_pyfunction!(raster::vignette_and_noise, m)?)?;
    m.add_class::<logrows::PyRowLayout>()?;
    m.add_class::<referee::PyRefereeScreen>()?;
    m.add_function(wrap_pyfunction!(logrows::mcap_row_records, m)?)?;
    m.add_function(wrap_pyfunction!(logrows::base64, m)?)?;
    m.add_class::<snake::PyDetection>()?;
    m.add_function(wrap_pyfunction!(snake::snake_gate, m)?)?;
    m.add_function(wrap_pyfunction!(pnp::gate_fix, m)?)?;
    m.add_function(wrap_pyfunction!(pnp::pnp_inputs, m)?)?;
    m.add_function(wrap_pyfunction!(prior::judge_gate_corners, m)?)?;
    m.add_function(wrap_pyfunction!(prior::judge_gate_in_image, m)?)?;
    m.add_function(wrap_pyfunction!(prior::project_fisheye, m)?)?;
    m.add_function(wrap_pyfunction!(prior::normalize_fisheye, m)?)?;
    m.add_function(wrap_pyfunction!(mhe::mhe_fit, m)?)?;
    m.add_function(wrap_pyfunction!(prior::frame_silhouette_px, m)?)?;
    m.add_function(wrap_pyfunction!(plan::speed_profile, m)?)?;
    Ok(())
}
