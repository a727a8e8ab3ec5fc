//! A group element's representation matrix rho (d x d), applied to batches of
//! row vectors: out[r] = rho @ x[r].
//!
//! The reflections of legged robots are signed permutations,
//! (rho x)_i = signs[i] * x[perm[i]]. Those are detected (entries exactly 0 or
//! +-1, one non-zero per row and column) and applied as a gather with a sign,
//! split over threads for large batches; any other matrix uses faer's matmul.

use crate::error::{checked_product, invalid, try_vec, Error, Result};
use std::borrow::Cow;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows below this many elements are mirrored on the calling thread.
const PARALLEL_MIN_ELEMENTS: usize = 1 << 16;

#[derive(Debug, Clone, PartialEq)]
pub struct SignedPerm {
    pub perm: Vec<usize>,
    pub signs: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Signed(SignedPerm),
    /// row-major d x d
    Dense(Vec<f64>),
}

/// rho as a signed permutation (stored as one, its dense matrix formed only
/// on request) or as a dense matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Representation {
    dim: usize,
    kind: Kind,
}

/// The floating-point types a batch may hold.
pub trait Element: faer::traits::RealField + Copy + Send + Sync + 'static {
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
}

impl Element for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Element for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

impl Representation {
    /// From a row-major d x d matrix.
    pub fn from_matrix(dim: usize, matrix: Vec<f64>) -> Result<Self> {
        if dim == 0 {
            return Err(invalid("representation dimension must be at least 1"));
        }
        if matrix.len() != dim * dim {
            return Err(invalid(format!(
                "representation matrix must be square: {} entries for dimension {dim}",
                matrix.len()
            )));
        }
        crate::error::ensure_finite(&matrix, "representation matrix")?;
        Ok(Self::from_dense(dim, matrix))
    }

    fn from_dense(dim: usize, matrix: Vec<f64>) -> Self {
        let kind = match detect_signed_perm(dim, &matrix) {
            Some(sp) => Kind::Signed(sp),
            None => Kind::Dense(matrix),
        };
        Self { dim, kind }
    }

    /// (rho x)_i = signs[i] * x[perm[i]]; `perm` must be a permutation of
    /// 0..d and every sign +1 or -1.
    pub fn signed_perm(perm: &[i64], signs: &[f64]) -> Result<Self> {
        let dim = perm.len();
        if dim == 0 {
            return Err(invalid("perm must not be empty"));
        }
        if signs.len() != dim {
            return Err(invalid(format!(
                "perm and signs differ in length ({dim} vs {})",
                signs.len()
            )));
        }
        let mut seen = vec![false; dim];
        let mut p = Vec::with_capacity(dim);
        for (i, &j) in perm.iter().enumerate() {
            if j < 0 || j as u64 >= dim as u64 {
                return Err(Error::IndexOutOfRange(format!(
                    "perm[{i}] = {j} is outside 0..{dim}"
                )));
            }
            if std::mem::replace(&mut seen[j as usize], true) {
                return Err(invalid(format!("perm is not a permutation: {j} appears twice")));
            }
            p.push(j as usize);
        }
        if let Some((i, s)) = signs.iter().enumerate().find(|(_, s)| **s != 1.0 && **s != -1.0) {
            return Err(invalid(format!("signs[{i}] = {s}; every sign must be +1 or -1")));
        }
        Ok(Self::from_signed(SignedPerm { perm: p, signs: signs.to_vec() }))
    }

    fn from_signed(sp: SignedPerm) -> Self {
        Self { dim: sp.perm.len(), kind: Kind::Signed(sp) }
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The dense row-major matrix (formed on request for a signed
    /// permutation; an error rather than an abort if it cannot be allocated).
    pub fn matrix(&self) -> Result<Cow<'_, [f64]>> {
        match &self.kind {
            Kind::Dense(m) => Ok(Cow::Borrowed(m)),
            Kind::Signed(sp) => {
                let d = self.dim;
                let mut m = try_vec(checked_product(&[d, d], "representation matrix")?, 0.0, "representation matrix")?;
                for i in 0..d {
                    m[i * d + sp.perm[i]] = sp.signs[i];
                }
                Ok(Cow::Owned(m))
            }
        }
    }

    pub fn as_signed_perm(&self) -> Option<&SignedPerm> {
        match &self.kind {
            Kind::Signed(sp) => Some(sp),
            Kind::Dense(_) => None,
        }
    }

    /// max |rho rho^T - I| <= atol
    pub fn is_orthogonal(&self, atol: f64) -> bool {
        let Kind::Dense(m) = &self.kind else { return true };
        let d = self.dim;
        let m = MatRef::from_row_major_slice(m, d, d);
        let gram = m * m.transpose();
        (0..d).all(|i| (0..d).all(|j| (gram[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() <= atol))
    }

    /// self o other: the matrix product self.matrix @ other.matrix.
    pub fn compose(&self, other: &Self) -> Result<Self> {
        if self.dim != other.dim {
            return Err(invalid(format!(
                "cannot compose representations of dimension {} and {}",
                self.dim, other.dim
            )));
        }
        if let (Some(a), Some(b)) = (self.as_signed_perm(), other.as_signed_perm()) {
            let perm = a.perm.iter().map(|&j| b.perm[j]).collect();
            let signs = a.perm.iter().zip(&a.signs).map(|(&j, s)| s * b.signs[j]).collect();
            return Ok(Self::from_signed(SignedPerm { perm, signs }));
        }
        let d = self.dim;
        let (ma, mb) = (self.matrix()?, other.matrix()?);
        let c = MatRef::from_row_major_slice(&ma, d, d) * MatRef::from_row_major_slice(&mb, d, d);
        let flat = (0..d).flat_map(|i| (0..d).map(move |j| (i, j))).map(|(i, j)| c[(i, j)]).collect();
        Self::from_matrix(d, flat)
    }

    /// Block-diagonal [[self, 0], [0, other]].
    pub fn direct_sum(&self, other: &Self) -> Result<Self> {
        if let (Some(a), Some(b)) = (self.as_signed_perm(), other.as_signed_perm()) {
            let perm = a.perm.iter().copied().chain(b.perm.iter().map(|j| j + self.dim)).collect();
            let signs = a.signs.iter().chain(&b.signs).copied().collect();
            return Ok(Self::from_signed(SignedPerm { perm, signs }));
        }
        let d = self.dim + other.dim;
        let mut matrix = try_vec(checked_product(&[d, d], "direct sum")?, 0.0, "direct sum")?;
        for (rep, off) in [(self, 0), (other, self.dim)] {
            let (m, n) = (rep.matrix()?, rep.dim);
            for i in 0..n {
                matrix[(off + i) * d + off..(off + i) * d + off + n].copy_from_slice(&m[i * n..(i + 1) * n]);
            }
        }
        Ok(Self::from_dense(d, matrix))
    }

    /// out[r] = rho @ x[r] for every row r of the row-major `x` (rows x d).
    /// Fails if `x` holds NaN or infinity (then `out` is left partly written).
    pub fn apply<T: Element>(&self, x: &[T], out: &mut [T]) -> Result<()> {
        let d = self.dim;
        if x.len() != out.len() {
            return Err(invalid(format!("input has {} values but output has {}", x.len(), out.len())));
        }
        if x.len() % d != 0 {
            return Err(invalid(format!(
                "input of {} values is not a whole number of rows of dimension {d}",
                x.len()
            )));
        }
        if x.is_empty() {
            return Ok(());
        }
        let finite = match &self.kind {
            Kind::Signed(sp) => apply_signed(sp, x, out),
            Kind::Dense(m) => self.apply_dense(m, x, out),
        };
        if finite {
            Ok(())
        } else {
            Err(Error::NonFinite(
                "input contains NaN or infinity (or the product overflowed)".into(),
            ))
        }
    }

    fn apply_dense<T: Element>(&self, matrix: &[f64], x: &[T], out: &mut [T]) -> bool {
        let d = self.dim;
        let rows = x.len() / d;
        let m: Vec<T> = matrix.iter().map(|&v| T::from_f64(v)).collect();
        let rho_t = MatRef::from_row_major_slice(&m, d, d).transpose();
        let xs = MatRef::from_row_major_slice(x, rows, d);
        let par = if x.len() >= PARALLEL_MIN_ELEMENTS { Par::rayon(0) } else { Par::Seq };
        faer::linalg::matmul::matmul(
            MatMut::from_row_major_slice_mut(out, rows, d),
            Accum::Replace,
            xs,
            rho_t,
            T::from_f64(1.0),
            par,
        );
        let check = |c: &[T]| c.iter().all(|v| v.to_f64().is_finite());
        if x.len() >= PARALLEL_MIN_ELEMENTS {
            out.par_chunks(PARALLEL_MIN_ELEMENTS).all(check)
        } else {
            check(out)
        }
    }
}

/// Gather with sign; returns whether every value was finite. The finiteness
/// test rides along as a running sum of v * 0, which stays 0 unless some v is
/// NaN or infinite, so it costs no extra pass over memory.
fn apply_signed<T: Element>(sp: &SignedPerm, x: &[T], out: &mut [T]) -> bool {
    let d = sp.perm.len();
    let signs: Vec<T> = sp.signs.iter().map(|&s| T::from_f64(s)).collect();
    let zero = T::from_f64(0.0);
    let rows_kernel = |xc: &[T], oc: &mut [T]| -> bool {
        let mut probe = zero;
        for (xr, or) in xc.chunks_exact(d).zip(oc.chunks_exact_mut(d)) {
            for ((o, &j), &s) in or.iter_mut().zip(&sp.perm).zip(&signs) {
                let v = xr[j];
                *o = v * s;
                probe = probe + v * zero;
            }
        }
        probe == zero
    };
    if x.len() < PARALLEL_MIN_ELEMENTS {
        return rows_kernel(x, out);
    }
    let rows_per_chunk = (PARALLEL_MIN_ELEMENTS / d).max(1);
    let chunk = rows_per_chunk * d;
    x.par_chunks(chunk)
        .zip(out.par_chunks_mut(chunk))
        .map(|(xc, oc)| rows_kernel(xc, oc))
        .reduce(|| true, |a, b| a && b)
}

fn detect_signed_perm(dim: usize, matrix: &[f64]) -> Option<SignedPerm> {
    let mut perm = Vec::with_capacity(dim);
    let mut signs = Vec::with_capacity(dim);
    let mut col_used = vec![false; dim];
    for row in matrix.chunks_exact(dim) {
        let mut hit = None;
        for (j, &v) in row.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            if (v != 1.0 && v != -1.0) || hit.is_some() || col_used[j] {
                return None;
            }
            hit = Some((j, v));
        }
        let (j, v) = hit?;
        col_used[j] = true;
        perm.push(j);
        signs.push(v);
    }
    Some(SignedPerm { perm, signs })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense_reference(m: &[f64], d: usize, x: &[f64]) -> Vec<f64> {
        x.chunks(d)
            .flat_map(|r| (0..d).map(move |i| (0..d).map(|j| m[i * d + j] * r[j]).sum::<f64>()))
            .collect()
    }

    fn quadruped_joints() -> Representation {
        let perm = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8];
        let signs = [-1.0, 1.0, 1.0].repeat(4);
        Representation::signed_perm(&perm, &signs).unwrap()
    }

    #[test]
    fn signed_perm_matches_its_matrix_and_is_an_involution() {
        let rho = quadruped_joints();
        let x: Vec<f64> = (0..12 * 7).map(|v| v as f64 * 0.37 - 3.0).collect();
        let mut out = vec![0.0; x.len()];
        rho.apply(&x, &mut out).unwrap();
        assert_eq!(out, dense_reference(&rho.matrix().unwrap(), 12, &x));
        let twice = rho.compose(&rho).unwrap();
        let id = Representation::signed_perm(&(0..12).collect::<Vec<_>>(), &[1.0; 12]).unwrap();
        assert_eq!(twice, id);
        assert!(rho.is_orthogonal(0.0));
    }

    #[test]
    fn detection_from_a_matrix() {
        let rho = quadruped_joints();
        let again = Representation::from_matrix(12, rho.matrix().unwrap().to_vec()).unwrap();
        assert_eq!(again.as_signed_perm(), rho.as_signed_perm());
        let mut m = rho.matrix().unwrap().to_vec();
        m[1] = 0.5; // row 0 gains a second entry
        assert!(Representation::from_matrix(12, m).unwrap().as_signed_perm().is_none());
    }

    #[test]
    fn dense_path_matches_reference_in_parallel_and_serial() {
        let d = 5;
        let m: Vec<f64> = (0..d * d).map(|v| ((v * 7) % 11) as f64 / 11.0 - 0.4).collect();
        let rho = Representation::from_matrix(d, m.clone()).unwrap();
        assert!(rho.as_signed_perm().is_none());
        for rows in [3usize, 40_000] {
            let x: Vec<f64> = (0..rows * d).map(|v| ((v * 13) % 17) as f64 - 8.0).collect();
            let mut out = vec![0.0; x.len()];
            rho.apply(&x, &mut out).unwrap();
            let want = dense_reference(&m, d, &x);
            assert!(out.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-12));
        }
    }

    #[test]
    fn nan_is_reported_on_both_paths() {
        let signed = quadruped_joints();
        let dense = Representation::from_matrix(2, vec![0.6, 0.8, -0.8, 0.6]).unwrap();
        for (rho, n) in [(&signed, 12usize), (&dense, 2)] {
            for rows in [2usize, 20_000] {
                let mut x = vec![1.0f32; rows * n];
                x[rows * n - 1] = f32::NAN;
                let mut out = vec![0.0; x.len()];
                assert!(matches!(rho.apply(&x, &mut out), Err(Error::NonFinite(_))));
                x[rows * n - 1] = f32::INFINITY;
                assert!(rho.apply(&x, &mut out).is_err());
            }
        }
        assert!(dense.is_orthogonal(1e-12));
    }

    #[test]
    fn a_huge_signed_permutation_needs_no_dense_matrix() {
        let d = 1 << 20;
        let perm: Vec<i64> = (0..d as i64).rev().collect();
        let rho = Representation::signed_perm(&perm, &vec![1.0; d]).unwrap();
        let twice = rho.compose(&rho).unwrap().direct_sum(&rho).unwrap();
        assert_eq!(twice.dim(), 2 * d);
        assert!(matches!(twice.matrix(), Err(Error::InvalidArgument(_))), "2^50 entries cannot be allocated");
    }

    #[test]
    fn bad_inputs() {
        assert!(Representation::signed_perm(&[0, 0], &[1.0, 1.0]).is_err());
        assert!(Representation::signed_perm(&[0, 2], &[1.0, 1.0]).is_err());
        assert!(Representation::signed_perm(&[0, 1], &[1.0, 0.5]).is_err());
        assert!(Representation::signed_perm(&[0, 1], &[1.0]).is_err());
        assert!(Representation::from_matrix(2, vec![1.0; 3]).is_err());
        assert!(Representation::from_matrix(1, vec![f64::NAN]).is_err());
        let rho = quadruped_joints();
        assert!(rho.apply(&[0.0f64; 13], &mut [0.0; 13]).is_err());
        assert!(rho.apply(&[0.0f64; 12], &mut [0.0; 24]).is_err());
        assert!(rho.compose(&Representation::from_matrix(1, vec![1.0]).unwrap()).is_err());
    }

    #[test]
    fn direct_sum_is_block_diagonal() {
        let a = quadruped_joints();
        let b = Representation::from_matrix(2, vec![0.0, 1.0, 1.0, 0.0]).unwrap();
        let c = Representation::from_matrix(2, vec![0.6, 0.8, -0.8, 0.6]).unwrap();
        let ab = a.direct_sum(&b).unwrap();
        assert!(ab.as_signed_perm().is_some());
        assert_eq!(ab.dim(), 14);
        let ac = a.direct_sum(&c).unwrap();
        assert!(ac.as_signed_perm().is_none());
        let m = ac.matrix().unwrap();
        assert_eq!(m[12 * 14 + 12], 0.6);
        assert_eq!(m[13 * 14 + 12], -0.8);
        assert_eq!(m[12], 0.0);
        assert_eq!(m[14 + 1], 1.0 * a.matrix().unwrap()[12 + 1]);
    }
}
