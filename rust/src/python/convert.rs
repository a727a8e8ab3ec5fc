//! Argument checking shared by the bindings: every message names the argument
//! and what was expected, so a caller never has to guess what was wrong.

use numpy::prelude::*;
use numpy::{Element, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyMemoryError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::borrow::Cow;

/// A borrowed numpy array of exactly element type `T`.
pub fn typed<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<T>>() {
        return read(a, name);
    }
    Err(wrong_type(obj, name, dtype))
}

/// A bool array's values and shape. Read through a uint8 view: numpy lets a
/// bool array hold any byte (`np.array([2], np.uint8).view(bool)`), and a Rust
/// bool that is neither 0 nor 1 is undefined behaviour.
pub fn bools(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<bool>, Vec<usize>)> {
    if obj.cast::<PyArrayDyn<bool>>().is_err() {
        return Err(wrong_type(obj, name, "bool"));
    }
    let bytes = obj.call_method1("view", ("uint8",))?;
    let a = bytes.cast::<PyArrayDyn<u8>>().map_err(|_| wrong_type(obj, name, "bool"))?;
    let a = read(a, name)?;
    Ok((contiguous(&a).iter().map(|&b| b != 0).collect(), a.shape().to_vec()))
}

/// A read borrow, refused (not a panic) while another thread writes the array.
pub fn read<'py, T: Element>(a: &Bound<'py, PyArrayDyn<T>>, name: &str) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    a.try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name} cannot be read: {e} (is another thread writing it?)")))
}

fn wrong_type(obj: &Bound<'_, PyAny>, name: &str, dtype: &str) -> PyErr {
    match obj.cast::<PyUntypedArray>() {
        Ok(a) => PyTypeError::new_err(format!(
            "{name} must be a numpy array of dtype {dtype}, got dtype {}",
            a.dtype()
        )),
        Err(_) => PyTypeError::new_err(format!(
            "{name} must be a numpy array of dtype {dtype}, got {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
        )),
    }
}

/// Float values widened to f64 (exact for float32), with their shape. Other
/// dtypes are refused rather than silently converted.
pub fn floats_f64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let a = read(a, name)?;
        return Ok((copy_f64(&a, name)?, a.shape().to_vec()));
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let a = read(a, name)?;
        return Ok((copy_f64(&a, name)?, a.shape().to_vec()));
    }
    Err(wrong_type(obj, name, "float64 (or float32)"))
}

/// The values in C order as f64, or a MemoryError (not an abort) when they
/// do not fit: a zero-stride view can present billions of elements.
fn copy_f64<T: Element + Copy + Into<f64>>(a: &PyReadonlyArrayDyn<'_, T>, name: &str) -> PyResult<Vec<f64>> {
    let mut v = Vec::new();
    v.try_reserve_exact(a.len())
        .map_err(|_| PyMemoryError::new_err(format!("{name}: cannot allocate {} float64 values", a.len())))?;
    v.extend(a.as_array().iter().map(|&x| x.into()));
    Ok(v)
}

/// The array's values in C order, borrowed when the array is C-contiguous.
/// (`as_slice` alone also accepts Fortran order, which would scramble rows.)
pub fn contiguous<'a, T: Element + Clone>(a: &'a PyReadonlyArrayDyn<'_, T>) -> Cow<'a, [T]> {
    if a.is_c_contiguous() {
        if let Ok(s) = a.as_slice() {
            return Cow::Borrowed(s);
        }
    }
    Cow::Owned(a.as_array().iter().cloned().collect())
}

/// Checks `shape` against `expected`, where `None` accepts any length.
pub fn check_shape(name: &str, shape: &[usize], expected: &[Option<usize>]) -> PyResult<()> {
    let ok = shape.len() == expected.len()
        && shape.iter().zip(expected).all(|(s, e)| e.is_none_or(|e| *s == e));
    if ok {
        return Ok(());
    }
    let want: Vec<String> = expected
        .iter()
        .map(|e| e.map_or_else(|| "k".to_string(), |v| v.to_string()))
        .collect();
    Err(PyValueError::new_err(format!(
        "{name} must have shape ({}{}), got {shape:?}",
        want.join(", "),
        if want.len() == 1 { "," } else { "" }
    )))
}

/// A count from Python, refusing negatives with a message naming it.
pub fn count(name: &str, v: i64, min: i64) -> PyResult<usize> {
    if v < min {
        return Err(PyValueError::new_err(format!("{name} must be at least {min}, got {v}")));
    }
    usize::try_from(v).map_err(|_| PyValueError::new_err(format!("{name} = {v} is too large")))
}

pub fn parse_seed(v: i64) -> PyResult<u64> {
    u64::try_from(v).map_err(|_| PyValueError::new_err(format!("seed must be non-negative, got {v}")))
}
