//! One error type for the whole core. Every fallible entry point returns it, so
//! the Python bindings can turn it into the matching Python exception instead
//! of panicking across the FFI boundary.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A value, shape or size that the operation cannot accept.
    InvalidArgument(String),
    /// An index outside the valid range.
    IndexOutOfRange(String),
    /// NaN or infinity where finite numbers are required.
    NonFinite(String),
    /// A numerical routine failed (no convergence, overflow, ill-conditioning).
    Numerical(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidArgument(m)
            | Error::IndexOutOfRange(m)
            | Error::NonFinite(m)
            | Error::Numerical(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

pub(crate) fn invalid(msg: impl Into<String>) -> Error {
    Error::InvalidArgument(msg.into())
}

/// Fails with a message naming `what` if any value is NaN or infinite.
pub(crate) fn ensure_finite<T: Into<f64> + Copy>(values: &[T], what: &str) -> Result<()> {
    // Branch-free per chunk so the compiler vectorises it; locate the culprit
    // only once a chunk is known to hold one.
    let chunk_ok = |c: &[T]| c.iter().fold(true, |ok, v| ok & (*v).into().is_finite());
    if values.chunks(4096).all(chunk_ok) {
        return Ok(());
    }
    let i = values.iter().position(|v| !(*v).into().is_finite()).unwrap_or(0);
    Err(Error::NonFinite(format!(
        "{what} contains a non-finite value ({}) at flat index {i}",
        values[i].into()
    )))
}

/// An empty vector with room for `len` elements, or an error instead of
/// aborting the process when the memory cannot be reserved.
pub(crate) fn try_with_capacity<T>(len: usize, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        invalid(format!(
            "{what}: cannot allocate {len} elements of {} bytes",
            std::mem::size_of::<T>()
        ))
    })?;
    Ok(v)
}

/// The iterator's items, allocated as in [`try_with_capacity`].
pub(crate) fn try_collect<T>(items: impl ExactSizeIterator<Item = T>, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(items.len(), what)?;
    v.extend(items);
    Ok(v)
}

/// `len` copies of `value`, allocated as in [`try_with_capacity`].
pub(crate) fn try_vec<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(len, what)?;
    v.resize(len, value);
    Ok(v)
}

/// `a * b * ...` or an error naming `what` on overflow.
pub(crate) fn checked_product(factors: &[usize], what: &str) -> Result<usize> {
    factors
        .iter()
        .try_fold(1usize, |acc, &f| acc.checked_mul(f))
        .ok_or_else(|| invalid(format!("{what}: size {factors:?} overflows")))
}
