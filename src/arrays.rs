//! Small numpy arguments into fixed-size Rust arrays, with one error wording for all bindings.

use numpy::{PyReadonlyArray1, PyReadonlyArray2};

use crate::errors::NativeError;

/// An (N, M) float64 array (any strides).
pub fn fixed<const N: usize, const M: usize>(a: &PyReadonlyArray2<'_, f64>, what: &str) -> Result<[[f64; M]; N], NativeError> {
    let v = a.as_array();
    if v.shape() != [N, M] {
        return Err(NativeError::Value(format!("{what} must be ({N}, {M}) float64, got {:?}", v.shape())));
    }
    Ok(std::array::from_fn(|i| std::array::from_fn(|j| v[[i, j]])))
}

/// N flags.
pub fn flags<const N: usize>(a: &PyReadonlyArray1<'_, bool>, what: &str) -> Result<[bool; N], NativeError> {
    let v = a.as_array();
    if v.len() != N {
        return Err(NativeError::Value(format!("{what} must have {N} flags, got {}", v.len())));
    }
    Ok(std::array::from_fn(|i| v[i]))
}

/// A 3-vector given as OpenCV gives it, (3, 1), or as (1, 3).
pub fn vec3(a: &PyReadonlyArray2<'_, f64>, what: &str) -> Result<[f64; 3], NativeError> {
    let v = a.as_array();
    if v.len() != 3 {
        return Err(NativeError::Value(format!("{what} must have 3 values, got shape {:?}", v.shape())));
    }
    let mut it = v.iter();
    Ok(std::array::from_fn(|_| *it.next().unwrap_or(&f64::NAN)))
}

/// Bit i set where flag i is.
pub fn bits<const N: usize>(flags: &[bool; N]) -> u32 {
    flags.iter().enumerate().map(|(i, &f)| (f as u32) << i).sum()
}

/// A camera's lens as Python hands it over, `FisheyeCamera.lens`: (fx, fy, cx, cy, k) with k the
/// four Kannala-Brandt coefficients. One argument for every binding that projects.
pub type Lens = (f64, f64, f64, f64, [f64; 4]);

/// The lens model of rust/fisheye.
pub fn fisheye((fx, fy, cx, cy, k): Lens) -> ::fisheye::Fisheye {
    ::fisheye::Fisheye { fx, fy, cx, cy, k }
}
