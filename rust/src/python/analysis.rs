use super::convert::{check_shape, floats_f64, real};
use crate::analysis::{self, Matrix};
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{Complex64, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyDict};

/// A 2-D float matrix from Python, widened to float64.
fn matrix_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, usize, usize)> {
    let (data, shape) = floats_f64(obj, name)?;
    check_shape(name, &shape, &[None, None])?;
    Ok((data, shape[0], shape[1]))
}

fn to_array2<'py>(py: Python<'py>, data: Vec<f64>, rows: usize, cols: usize) -> PyResult<Bound<'py, PyAny>> {
    let a = Array2::from_shape_vec((rows, cols), data)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// Eigenvalues of the square matrix A, complex128[n].
#[pyfunction]
fn eigvals<'py>(py: Python<'py>, a: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<Complex64>>> {
    let (data, r, c) = matrix_arg(a, "A")?;
    let ev = py.detach(|| analysis::eigvals(&Matrix::new(&data, r, c)?))?;
    Ok(PyArray1::from_vec(py, ev))
}

/// max |lambda(A)|.
#[pyfunction]
fn spectral_radius(py: Python<'_>, a: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (data, r, c) = matrix_arg(a, "A")?;
    Ok(py.detach(|| analysis::spectral_radius(&Matrix::new(&data, r, c)?))?)
}

/// Controllability of z' = A z + B u: dict(matrix = [B, AB, ..., A^{n-1}B],
/// singular_values, rank, tol, cond). Blocks come from repeated products
/// A (A^{j-1} B) in float64. A singular value counts towards the rank when it
/// exceeds tol = rtol * sigma_max, or by default numpy.linalg.matrix_rank's
/// tol = sigma_max * max(n, n m) * eps. cond = sigma_max / sigma_min.
#[pyfunction]
#[pyo3(signature = (a, b, rtol=None))]
fn controllability<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    rtol: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let rtol = rtol.map(|r| real("rtol", r)).transpose()?;
    let (ad, ar, ac) = matrix_arg(a, "A")?;
    let (bd, br, bc) = matrix_arg(b, "B")?;
    let res = py.detach(|| {
        analysis::controllability(&Matrix::new(&ad, ar, ac)?, &Matrix::new(&bd, br, bc)?, rtol)
    })?;
    let d = PyDict::new(py);
    d.set_item("matrix", to_array2(py, res.matrix, res.rows, res.cols)?)?;
    d.set_item("singular_values", PyArray1::from_vec(py, res.singular_values))?;
    d.set_item("rank", res.rank)?;
    d.set_item("tol", res.tol)?;
    d.set_item("cond", res.cond)?;
    Ok(d)
}

/// The eigenvalue of A closest to |lambda| = 1 and A split around it:
/// dict(index, eigenvalue, partner (index of the conjugate, or None), only
/// (A restricted to that mode, with its conjugate), removed (A minus it),
/// eigvec_cond). `index` refers to the order of `eigvals(A)`.
#[pyfunction]
fn invariant_mode<'py>(py: Python<'py>, a: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let (data, r, c) = matrix_arg(a, "A")?;
    let res = py.detach(|| analysis::invariant_mode(&Matrix::new(&data, r, c)?))?;
    let d = PyDict::new(py);
    d.set_item("index", res.index)?;
    d.set_item("eigenvalue", PyComplex::from_doubles(py, res.eigenvalue.re, res.eigenvalue.im))?;
    d.set_item("partner", res.partner)?;
    d.set_item("only", to_array2(py, res.only, r, r)?)?;
    d.set_item("removed", to_array2(py, res.removed, r, r)?)?;
    d.set_item("eigvec_cond", res.eigvec_cond)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(eigvals, m)?)?;
    m.add_function(wrap_pyfunction!(spectral_radius, m)?)?;
    m.add_function(wrap_pyfunction!(controllability, m)?)?;
    m.add_function(wrap_pyfunction!(invariant_mode, m)?)?;
    Ok(())
}
