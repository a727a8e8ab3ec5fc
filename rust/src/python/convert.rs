//! Argument checking shared by the bindings: every message names the argument
//! and what was expected, so a caller never has to guess what was wrong.

use numpy::prelude::*;
use numpy::{Element, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyMemoryError, PyOverflowError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};
use std::borrow::Cow;

/// A borrowed numpy array of exactly element type `T` (checkpoint fields,
/// which `state_dict` wrote with that type).
pub fn typed<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<T>>() {
        return read(a, name);
    }
    Err(wrong_type(obj, name, dtype, None))
}

/// A large per-step array, borrowed without a copy: only a numpy array of
/// exactly `dtype` is taken (converting a list each step would cost more than
/// the work), and the message says how to make one.
pub fn zero_copy<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<T>>() {
        return read(a, name);
    }
    Err(wrong_type(obj, name, dtype, Some(&asarray_hint(name, dtype))))
}

/// How to make the array `name` of `dtype`: `np.asarray(name, np.dtype)`.
pub fn asarray_hint(name: &str, dtype: &str) -> String {
    let scalar = if dtype == "bool" { "bool_" } else { dtype };
    format!("np.asarray({name}, np.{scalar})")
}

/// A bool array's values and shape. Read through a uint8 view: numpy lets a
/// bool array hold any byte (`np.array([2], np.uint8).view(bool)`), and a Rust
/// bool that is neither 0 nor 1 is undefined behaviour. With `hint`, a refusal
/// says how to make the array (for per-step input rather than checkpoints).
pub fn bools(obj: &Bound<'_, PyAny>, name: &str, hint: bool) -> PyResult<(Vec<bool>, Vec<usize>)> {
    let refuse = || wrong_type(obj, name, "bool", hint.then(|| asarray_hint(name, "bool")).as_deref());
    if obj.cast::<PyArrayDyn<bool>>().is_err() {
        return Err(refuse());
    }
    let bytes = obj.call_method1("view", ("uint8",))?;
    let a = bytes.cast::<PyArrayDyn<u8>>().map_err(|_| refuse())?;
    let a = read(a, name)?;
    let mut v = reserve(a.len(), name, "bool")?;
    v.extend(a.as_array().iter().map(|&b| b != 0));
    Ok((v, a.shape().to_vec()))
}

/// An empty Vec with room for `n` values, or a MemoryError naming the argument:
/// a zero-stride view can present more elements than memory holds, and a
/// failed allocation in Rust aborts the interpreter. (The core's
/// `try_with_capacity` does the same for its own buffers, as a ValueError;
/// here the input itself is too large, which Python calls a MemoryError.)
pub fn reserve<U>(n: usize, name: &str, what: &str) -> PyResult<Vec<U>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| PyMemoryError::new_err(format!("{name}: cannot allocate {n} {what} values")))?;
    Ok(v)
}

/// A read borrow, refused (not a panic) while another thread writes the array.
pub fn read<'py, T: Element>(a: &Bound<'py, PyArrayDyn<T>>, name: &str) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    a.try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name} cannot be read: {e} (is another thread writing it?)")))
}

/// "{name} must be a numpy array of dtype {dtype} ({hint}), got ...".
fn wrong_type(obj: &Bound<'_, PyAny>, name: &str, dtype: &str, hint: Option<&str>) -> PyErr {
    let hint = hint.map(|h| format!(" ({h})")).unwrap_or_default();
    PyTypeError::new_err(format!("{name} must be a numpy array of dtype {dtype}{hint}, got {}", got(obj)))
}

/// What `obj` is, for messages: "dtype float64" for an array, else its type.
pub fn got(obj: &Bound<'_, PyAny>) -> String {
    match obj.cast::<PyUntypedArray>() {
        Ok(a) => format!("dtype {}", a.dtype()),
        Err(_) => type_name(obj),
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
}

// Small inputs (permutations, signs, indices, ids, losses, matrices) accept
// anything numpy turns into an array, as long as no value changes on the way
// to int64 or float64. The rule is checked on the values, not with
// `numpy.can_cast(..., casting="safe")`: numpy calls int64 -> float64 safe
// although integers beyond 2**53 round, and uint64 -> int64 unsafe although
// small values fit. So:
// - integers of any width and byte order are taken when every value fits the
//   target exactly (int64 for indices; float64 holds every integer up to
//   2**53 and some beyond);
// - floats are never taken as integers, even whole ones: numpy's own indexing
//   refuses them too, and reading 1.5 as 1 would be a silent guess;
// - floats are widened to float64 when the value stays the same (float16 and
//   float32 always; longdouble only when float64 holds it exactly);
// - bools are not numbers here: numpy reads a bool array given as indices as
//   a mask, and a flag given where a loss or a matrix entry is meant is
//   almost certainly a mix-up; complex, string and object arrays are refused.
// Values are copied (with a MemoryError, not an abort, when they do not fit:
// a zero-stride view can present billions of elements) in C order.

/// `obj` as a numpy array in native byte order: an array (or subclass) as it
/// is, anything else through `numpy.asarray`.
fn as_ndarray<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let py = obj.py();
    let arr = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => py
            .import("numpy")?
            .getattr("asarray")?
            .call1((obj,))
            .map_err(|e| not_convertible(py, e, name))?
            .cast_into::<PyUntypedArray>()?,
    };
    if arr.dtype().is_native_byteorder() == Some(false) {
        // the same values in native order, so that the typed views below match
        let native = arr.dtype().call_method1("newbyteorder", ("=",))?;
        return Ok(arr.call_method1("astype", (native,))?.cast_into::<PyUntypedArray>()?);
    }
    Ok(arr)
}

/// numpy's TypeError or ValueError (a ragged list, say), named; other errors
/// (MemoryError, KeyboardInterrupt) as they are.
fn not_convertible(py: Python<'_>, e: PyErr, name: &str) -> PyErr {
    let msg = format!("{name} cannot be converted to a numpy array: {}", e.value(py));
    let named = if e.is_instance_of::<PyTypeError>(py) {
        PyTypeError::new_err(msg)
    } else if e.is_instance_of::<PyValueError>(py) {
        PyValueError::new_err(msg)
    } else {
        return e;
    };
    named.set_cause(py, Some(e));
    named
}

/// The values of `a` in C order through `f`, which gives `None` for a value
/// the target cannot hold exactly; that is a ValueError naming the element.
fn copy_exact<T, U>(
    a: &PyReadonlyArrayDyn<'_, T>,
    name: &str,
    target: &str,
    f: impl Fn(T) -> Option<U>,
) -> PyResult<Vec<U>>
where
    T: Element + Copy + std::fmt::Display,
{
    let mut v = reserve(a.len(), name, target)?;
    for (i, &x) in a.as_array().iter().enumerate() {
        match f(x) {
            Some(y) => v.push(y),
            None => {
                return Err(PyValueError::new_err(format!(
                    "{name} element {i} = {x} does not fit exactly in {target}"
                )))
            }
        }
    }
    Ok(v)
}

/// The refusal of a dtype, saying what was expected and why this one is not.
fn refused(obj: &Bound<'_, PyAny>, arr: &Bound<'_, PyUntypedArray>, name: &str, integers: bool) -> PyErr {
    let dtype = arr.dtype();
    let want = if integers {
        "integers that fit in int64 (an integer numpy array, or a list or tuple of ints)"
    } else {
        "real numbers that convert exactly to float64 (a float or integer numpy array, or a list or tuple of numbers)"
    };
    let got = if obj.cast::<PyUntypedArray>().is_ok() {
        format!("a numpy array of dtype {dtype}")
    } else {
        format!("{} (which numpy reads as dtype {dtype})", type_name(obj))
    };
    let why = match dtype.kind() {
        b'b' if integers => {
            "; booleans are not taken as indices (numpy would read a bool array as a mask): pass \
             np.flatnonzero(mask), or mask.astype(np.int64) for 0 and 1"
        }
        b'b' => "; booleans are not taken as numbers: pass flags.astype(np.float64) for 0.0 and 1.0",
        b'f' if integers => "; floats are not taken as integers, even whole ones (numpy's indexing refuses them too)",
        b'c' => "; complex values are not taken as real ones",
        b'O' => "; dtype object comes from missing or mixed values, or from integers too large for 64 bits",
        _ => "",
    };
    PyTypeError::new_err(format!("{name} must be {want}, got {got}{why}"))
}

/// Integer values as int64, with their shape: any integer dtype whose values
/// all fit. Floats, bools and everything else are refused (see above).
pub fn ints_i64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<i64>, Vec<usize>)> {
    let arr = as_ndarray(obj, name)?;
    macro_rules! from {
        ($($t:ty),*) => {$(
            if let Ok(a) = arr.as_any().cast::<PyArrayDyn<$t>>() {
                let a = read(a, name)?;
                return Ok((copy_exact(&a, name, "int64", |x| i64::try_from(x).ok())?, a.shape().to_vec()));
            }
        )*};
    }
    from!(i64, i32, i16, i8, u64, u32, u16, u8);
    if arr.len() == 0 && obj.cast::<PyUntypedArray>().is_err() {
        // numpy reads `[]` as float64; as in numpy's indexing, an empty list
        // is an empty set of indices
        return Ok((Vec::new(), arr.shape().to_vec()));
    }
    Err(refused(obj, &arr, name, true))
}

/// Real values as float64, with their shape: floats and integers whose values
/// float64 holds exactly. Bools and everything else are refused (see above).
pub fn floats_f64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let arr = as_ndarray(obj, name)?;
    macro_rules! from {
        ($($t:ty => $f:expr),* $(,)?) => {$(
            if let Ok(a) = arr.as_any().cast::<PyArrayDyn<$t>>() {
                let a = read(a, name)?;
                return Ok((copy_exact(&a, name, "float64", $f)?, a.shape().to_vec()));
            }
        )*};
    }
    // `as` rounds an integer to the nearest float64; comparing back in 128
    // bits (where 2**63 and 2**64 fit) tells whether it rounded.
    from!(
        f64 => Some,
        f32 => |x: f32| Some(f64::from(x)),
        i64 => |x: i64| { let f = x as f64; (f as i128 == i128::from(x)).then_some(f) },
        u64 => |x: u64| { let f = x as f64; (f as u128 == u128::from(x)).then_some(f) },
        i32 => |x: i32| Some(f64::from(x)),
        u32 => |x: u32| Some(f64::from(x)),
        i16 => |x: i16| Some(f64::from(x)),
        u16 => |x: u16| Some(f64::from(x)),
        i8 => |x: i8| Some(f64::from(x)),
        u8 => |x: u8| Some(f64::from(x)),
    );
    if arr.dtype().kind() == b'f' {
        return other_floats(&arr, name);
    }
    Err(refused(obj, &arr, name, false))
}

/// float16 or longdouble (no Rust type here): numpy casts to float64 and the
/// cast is checked by comparing back in the wider type, so a longdouble that
/// float64 would round, flush to zero or overflow to inf is refused.
fn other_floats(arr: &Bound<'_, PyUntypedArray>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = arr.py();
    let np = py.import("numpy")?;
    let quiet = PyDict::new(py);
    quiet.set_item("all", "ignore")?; // the overflow warning is our error below
    let state = np.call_method("errstate", (), Some(&quiet))?;
    state.call_method0("__enter__")?;
    let wide = arr.call_method1("astype", ("float64",));
    state.call_method1("__exit__", (py.None(), py.None(), py.None()))?;
    let wide = wide?;
    let equal_nan = PyDict::new(py);
    equal_nan.set_item("equal_nan", true)?; // NaN stays NaN; the callers refuse it by name
    if !np.call_method("array_equal", (&wide, arr), Some(&equal_nan))?.is_truthy()? {
        return Err(PyValueError::new_err(format!(
            "{name} does not convert exactly to float64 (dtype {} values that float64 rounds or overflows)",
            arr.dtype()
        )));
    }
    let a = wide.cast::<PyArrayDyn<f64>>()?;
    let a = read(a, name)?;
    Ok((copy_exact(&a, name, "float64", Some)?, a.shape().to_vec()))
}

/// The array's values in C order, borrowed when the array is C-contiguous.
/// (`as_slice` alone also accepts Fortran order, which would scramble rows.)
pub fn contiguous<'a, T: Element + Clone>(a: &'a PyReadonlyArrayDyn<'_, T>, name: &str) -> PyResult<Cow<'a, [T]>> {
    if a.is_c_contiguous() {
        if let Ok(s) = a.as_slice() {
            return Ok(Cow::Borrowed(s));
        }
    }
    let mut v = reserve(a.len(), name, "copied")?;
    v.extend(a.as_array().iter().cloned());
    Ok(Cow::Owned(v))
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

/// An integer scalar from Python: an int or a numpy integer, never a bool or a
/// float (the same rule as for arrays). pyo3's own conversion would take a
/// bool and answer an out-of-range int with an OverflowError that does not
/// say which argument it was.
pub fn integer(name: &str, v: &Bound<'_, PyAny>) -> PyResult<i128> {
    if v.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!("{name} must be an integer, got a bool")));
    }
    match v.extract::<i128>() {
        Ok(n) => Ok(n),
        Err(e) if e.is_instance_of::<PyOverflowError>(v.py()) => {
            Err(PyValueError::new_err(format!("{name} = {v} is out of range")))
        }
        Err(_) => Err(PyTypeError::new_err(format!("{name} must be an integer, got {}", type_name(v)))),
    }
}

/// A count from Python, at least `min`, with a message naming it.
pub fn count(name: &str, v: &Bound<'_, PyAny>, min: usize) -> PyResult<usize> {
    let n = integer(name, v)?;
    if n < min as i128 {
        return Err(PyValueError::new_err(format!("{name} must be at least {min}, got {n}")));
    }
    usize::try_from(n).map_err(|_| PyValueError::new_err(format!("{name} = {n} is too large")))
}

/// A seed: any integer in [0, 2**64), as the generator takes.
pub fn parse_seed(v: &Bound<'_, PyAny>) -> PyResult<u64> {
    let n = integer("seed", v)?;
    u64::try_from(n).map_err(|_| PyValueError::new_err(format!("seed must be in [0, 2**64), got {n}")))
}

/// A real scalar: an int, a float or a numpy number, not a bool.
pub fn real(name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if v.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!("{name} must be a number, got a bool")));
    }
    v.extract::<f64>().map_err(|e| {
        if e.is_instance_of::<PyOverflowError>(v.py()) {
            PyValueError::new_err(format!("{name} = {v} is too large for a float64"))
        } else {
            PyTypeError::new_err(format!("{name} must be a number, got {}", type_name(v)))
        }
    })
}
