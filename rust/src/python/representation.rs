use super::convert::{asarray_hint, check_shape, contiguous, floats_f64, got, ints_i64, read, real};
use crate::representation::{Element as RepElement, Representation};
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{Element, PyArray1, PyArray2, PyArrayDyn};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// A representation matrix rho (d x d) of one group element, applied to
/// batches of vectors x (..., d): out = x @ rho.T. Signed permutations
/// ((rho x)_i = signs[i] * x[perm[i]]) are detected and applied as a gather.
#[pyclass(name = "Representation", module = "skoop._native", frozen)]
pub struct PyRepresentation {
    rep: Representation,
}

#[pymethods]
impl PyRepresentation {
    /// From a square real matrix: any array-like whose values float64 holds
    /// exactly (float64/32/16 or integer arrays, nested lists or tuples).
    #[new]
    fn new(matrix: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (m, shape) = floats_f64(matrix, "matrix")?;
        check_shape("matrix", &shape, &[None, None])?;
        if shape[0] != shape[1] {
            return Err(PyValueError::new_err(format!("matrix must be square, got shape {shape:?}")));
        }
        Ok(Self { rep: Representation::from_matrix(shape[0], m)? })
    }

    /// (rho x)_i = signs[i] * x[perm[i]]; perm integers[d] (any integer dtype,
    /// list or tuple), signs reals[d] of +-1 (anything float64 holds exactly).
    #[staticmethod]
    fn signed_perm(perm: &Bound<'_, PyAny>, signs: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (p, p_shape) = ints_i64(perm, "perm")?;
        check_shape("perm", &p_shape, &[None])?;
        let (s, shape) = floats_f64(signs, "signs")?;
        check_shape("signs", &shape, &[Some(p.len())])?;
        Ok(Self { rep: Representation::signed_perm(&p, &s)? })
    }

    #[getter]
    fn dim(&self) -> usize {
        self.rep.dim()
    }

    #[getter]
    fn is_signed_permutation(&self) -> bool {
        self.rep.as_signed_perm().is_some()
    }

    /// int64[d] for a signed permutation, else None.
    #[getter]
    fn perm<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<i64>>> {
        self.rep
            .as_signed_perm()
            .map(|sp| PyArray1::from_vec(py, sp.perm.iter().map(|&j| j as i64).collect()))
    }

    /// float64[d] of +-1 for a signed permutation, else None.
    #[getter]
    fn signs<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.rep.as_signed_perm().map(|sp| PyArray1::from_slice(py, &sp.signs))
    }

    /// The dense matrix, float64[d, d].
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let d = self.rep.dim();
        let m = Array2::from_shape_vec((d, d), self.rep.matrix()?.into_owned())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(m.into_pyarray(py))
    }

    #[pyo3(signature = (atol=None))]
    #[pyo3(text_signature = "(self, atol=1e-10)")]
    fn is_orthogonal(&self, atol: Option<&Bound<'_, PyAny>>) -> PyResult<bool> {
        let atol = atol.map_or(Ok(1e-10), |v| real("atol", v))?;
        // a NaN or negative tolerance would make every comparison vacuous or impossible
        if !(atol.is_finite() && atol >= 0.0) {
            return Err(PyValueError::new_err(format!("atol must be a finite number >= 0, got {atol}")));
        }
        Ok(self.rep.is_orthogonal(atol))
    }

    /// self o other (matrix product self @ other).
    fn compose(&self, other: &PyRepresentation) -> PyResult<Self> {
        Ok(Self { rep: self.rep.compose(&other.rep)? })
    }

    /// Block-diagonal sum [[self, 0], [0, other]].
    fn direct_sum(&self, other: &PyRepresentation) -> PyResult<Self> {
        Ok(Self { rep: self.rep.direct_sum(&other.rep)? })
    }

    /// rho applied to every vector of x (..., d), a float32 or float64 numpy
    /// array (borrowed, not converted); returns a new array of the same shape
    /// and dtype.
    fn apply<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        if let Ok(a) = x.cast::<PyArrayDyn<f32>>() {
            return Ok(self.apply_new::<f32>(py, a)?.into_any());
        }
        if let Ok(a) = x.cast::<PyArrayDyn<f64>>() {
            return Ok(self.apply_new::<f64>(py, a)?.into_any());
        }
        Err(x_error(x))
    }

    /// Writes rho applied to x into `out` (numpy arrays, float32 or float64;
    /// out C-contiguous, of the shape and dtype of x, not overlapping x).
    fn apply_into(&self, py: Python<'_>, x: &Bound<'_, PyAny>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        if let Ok(a) = x.cast::<PyArrayDyn<f32>>() {
            return self.apply_existing::<f32>(py, a, out_arg(out, "float32")?);
        }
        if let Ok(a) = x.cast::<PyArrayDyn<f64>>() {
            return self.apply_existing::<f64>(py, a, out_arg(out, "float64")?);
        }
        Err(x_error(x))
    }

    /// Pickling (and so deepcopy and torch.save): a signed permutation is
    /// rebuilt from (perm, signs), anything else from its matrix.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let this = slf.borrow();
        match (this.perm(py), this.signs(py)) {
            (Some(perm), Some(signs)) => Ok((slf.get_type().getattr("signed_perm")?, PyTuple::new(py, [perm.into_any(), signs.into_any()])?)),
            _ => Ok((slf.get_type().into_any(), PyTuple::new(py, [this.matrix(py)?.into_any()])?)),
        }
    }

    fn __repr__(&self) -> String {
        let kind = if self.rep.as_signed_perm().is_some() { "signed permutation" } else { "dense" };
        format!("Representation(dim={}, {kind})", self.rep.dim())
    }
}

impl PyRepresentation {
    fn check_last_dim(&self, name: &str, shape: &[usize]) -> PyResult<()> {
        if shape.last() != Some(&self.rep.dim()) {
            return Err(PyValueError::new_err(format!(
                "{name} must have shape (..., {}), got {shape:?}",
                self.rep.dim()
            )));
        }
        Ok(())
    }

    fn apply_new<'py, T: RepElement + Element>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyArrayDyn<T>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
        let xr = read(x, "x")?;
        self.check_last_dim("x", xr.shape())?;
        // numpy.empty rather than a Vec: numpy asks for huge pages on large
        // arrays, which halves the cost of first touching a fresh output, and
        // a failed allocation comes back as MemoryError. (Not empty_like: a
        // subclass such as a masked array would keep x's mask.)
        let kwargs = PyDict::new(py);
        kwargs.set_item("dtype", x.dtype())?;
        let out = py
            .import("numpy")?
            .getattr("empty")?
            .call((xr.shape().to_vec(),), Some(&kwargs))?
            .cast_into::<PyArrayDyn<T>>()?;
        let mut ow = out
            .try_readwrite()
            .map_err(|e| PyValueError::new_err(format!("fresh output cannot be written: {e}")))?;
        let os = ow.as_slice_mut().map_err(|e| PyValueError::new_err(e.to_string()))?;
        let xs = contiguous(&xr, "x")?;
        let rep = &self.rep;
        py.detach(|| rep.apply(&xs, os))?;
        drop(ow);
        Ok(out)
    }

    fn apply_existing<T: RepElement + Element>(
        &self,
        py: Python<'_>,
        x: &Bound<'_, PyArrayDyn<T>>,
        out: &Bound<'_, PyArrayDyn<T>>,
    ) -> PyResult<()> {
        // numpy's bounds check, which also sees two views of one buffer
        // (`x.is(out)` and the borrow tracker do not)
        if py.import("numpy")?.getattr("may_share_memory")?.call1((x, out))?.is_truthy()? {
            return Err(PyValueError::new_err("out must not overlap x"));
        }
        let xr = read(x, "x")?;
        self.check_last_dim("x", xr.shape())?;
        if out.shape() != xr.shape() {
            return Err(PyValueError::new_err(format!(
                "out must have the shape of x {:?}, got {:?}",
                xr.shape(),
                out.shape()
            )));
        }
        if !out.is_c_contiguous() {
            return Err(PyValueError::new_err("out must be C-contiguous"));
        }
        let mut ow = out
            .try_readwrite()
            .map_err(|e| PyValueError::new_err(format!("out cannot be written: {e}")))?;
        let os = ow
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("out must be C-contiguous"))?;
        let xs = contiguous(&xr, "x")?;
        let rep = &self.rep;
        py.detach(|| rep.apply(&xs, os))?;
        Ok(())
    }
}

/// x is borrowed as it is: a per-step batch is too large to convert quietly.
fn x_error(x: &Bound<'_, PyAny>) -> PyErr {
    PyTypeError::new_err(format!(
        "x must be a numpy array of dtype float32 or float64 ({}), got {}",
        asarray_hint("x", "float32"),
        got(x)
    ))
}

/// `out` as an array of the dtype of x, or a message saying how to make one.
fn out_arg<'a, 'py, T: Element>(out: &'a Bound<'py, PyAny>, dtype: &str) -> PyResult<&'a Bound<'py, PyArrayDyn<T>>> {
    out.cast::<PyArrayDyn<T>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "out must be a numpy array of dtype {dtype} like x (np.empty_like(x)), got {}",
            got(out)
        ))
    })
}
