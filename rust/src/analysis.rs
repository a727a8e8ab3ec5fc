//! Spectral and controllability analysis of a learned linear model
//! z_{k+1} = A z_k + B u_k (METHOD.md section 5), on faer.

use crate::error::{ensure_finite, invalid, Error, Result};
use faer::linalg::solvers::DenseSolveCore;
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{c64, Mat, MatRef};

/// A row-major matrix borrowed from a caller.
#[derive(Debug, Clone, Copy)]
pub struct Matrix<'a> {
    pub data: &'a [f64],
    pub rows: usize,
    pub cols: usize,
}

impl<'a> Matrix<'a> {
    pub fn new(data: &'a [f64], rows: usize, cols: usize) -> Result<Self> {
        if data.len() != rows * cols {
            return Err(invalid(format!("matrix data has {} values, not {rows} x {cols}", data.len())));
        }
        Ok(Self { data, rows, cols })
    }

    fn view(&self) -> MatRef<'a, f64> {
        MatRef::from_row_major_slice(self.data, self.rows, self.cols)
    }
}

/// Dense work arrays above this many float64 entries (2 GiB) are refused
/// rather than risking an allocation that aborts the process.
const MAX_ENTRIES: usize = 1 << 28;

fn check_size(entries: Option<usize>, what: &str) -> Result<()> {
    match entries {
        Some(e) if e <= MAX_ENTRIES => Ok(()),
        _ => Err(invalid(format!(
            "{what} is too large for dense analysis (more than {MAX_ENTRIES} entries)"
        ))),
    }
}

fn check_square(a: &Matrix, name: &str) -> Result<()> {
    if a.rows == 0 || a.rows != a.cols {
        return Err(invalid(format!(
            "{name} must be a non-empty square matrix, got shape ({}, {})",
            a.rows, a.cols
        )));
    }
    check_size(a.rows.checked_mul(a.rows), name)?;
    ensure_finite(a.data, name)
}

fn to_row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)])).collect()
}

fn evd_failed(e: impl std::fmt::Debug) -> Error {
    Error::Numerical(format!("eigenvalue decomposition did not converge ({e:?})"))
}

/// A power of two near 1 / max|a_ij|: scaling by it is exact, and keeps the
/// eigensolver away from under- and overflow for extreme magnitudes.
fn balancing_scale(a: &Matrix) -> f64 {
    power_of_two_scale(a.data.iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

fn power_of_two_scale(m: f64) -> f64 {
    if m > 0.0 {
        // at most 2^1000: for a subnormal m, 1 / m itself would overflow
        (-m.log2().round()).min(1000.0).exp2()
    } else {
        1.0
    }
}

fn scaled(a: &Matrix, scale: f64) -> Mat<f64> {
    Mat::from_fn(a.rows, a.cols, |i, j| a.data[i * a.cols + j] * scale)
}

/// Eigenvalues of A, in the order the solver returns them.
pub fn eigvals(a: &Matrix) -> Result<Vec<c64>> {
    check_square(a, "A")?;
    let scale = balancing_scale(a);
    let ev = scaled(a, scale).eigenvalues().map_err(evd_failed)?;
    finite_eigenvalues(ev.into_iter().map(|l| l / scale).collect())
}

/// Eigenvalues within a rounding of f64::MAX may overflow when unscaled: an
/// error then, not an infinity passed off as an eigenvalue.
fn finite_eigenvalues(ev: Vec<c64>) -> Result<Vec<c64>> {
    if ev.iter().all(|l| l.re.is_finite() && l.im.is_finite()) {
        Ok(ev)
    } else {
        Err(Error::Numerical("an eigenvalue of A exceeds float64's range".into()))
    }
}

/// max |lambda(A)|
pub fn spectral_radius(a: &Matrix) -> Result<f64> {
    let rho = eigvals(a)?.iter().map(|l| l.norm()).fold(0.0, f64::max);
    if rho.is_finite() {
        Ok(rho)
    } else {
        Err(Error::Numerical("the spectral radius of A exceeds float64's range".into()))
    }
}

#[derive(Debug, Clone)]
pub struct Controllability {
    /// C = [B, AB, ..., A^{n-1} B], row-major n x (n m)
    pub matrix: Vec<f64>,
    pub rows: usize,
    pub cols: usize,
    /// non-increasing, min(n, n m) = n of them
    pub singular_values: Vec<f64>,
    pub rank: usize,
    /// singular values above this count towards the rank
    pub tol: f64,
    /// sigma_max / sigma_min (infinite when sigma_min = 0)
    pub cond: f64,
}

/// The controllability matrix of (A, B) and its rank.
///
/// Blocks are formed by repeated multiplication, A^j B = A (A^{j-1} B), in
/// float64: one rounding per product, never a matrix power by squaring. If a
/// block overflows (spectral radius far above 1) this fails and names j.
///
/// Rank rule: singular values strictly above `tol` count, where
/// tol = rtol * sigma_max if `rtol` is given, else
/// tol = sigma_max * max(n, n m) * eps (numpy.linalg.matrix_rank's default).
pub fn controllability(a: &Matrix, b: &Matrix, rtol: Option<f64>) -> Result<Controllability> {
    check_square(a, "A")?;
    let n = a.rows;
    if b.rows != n || b.cols == 0 {
        return Err(invalid(format!(
            "B must have shape ({n}, m) with m >= 1 to match A of shape ({n}, {n}); got ({}, {})",
            b.rows, b.cols
        )));
    }
    ensure_finite(b.data, "B")?;
    if let Some(r) = rtol {
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid(format!("rtol must be finite and >= 0, got {r}")));
        }
    }
    let m = b.cols;
    check_size(n.checked_mul(n).and_then(|e| e.checked_mul(m)), "the controllability matrix")?;
    let av = a.view();
    let mut c = Mat::<f64>::zeros(n, n * m);
    c.as_mut().subcols_mut(0, m).copy_from(b.view());
    for j in 1..n {
        let (done, mut rest) = c.as_mut().split_at_col_mut(j * m);
        let prev = done.rb().subcols((j - 1) * m, m);
        faer::linalg::matmul::matmul(
            rest.rb_mut().subcols_mut(0, m),
            faer::Accum::Replace,
            av,
            prev,
            1.0,
            faer::Par::Seq,
        );
        let block = rest.rb().subcols(0, m);
        let finite = (0..m).all(|col| block.col(col).iter().all(|v| v.is_finite()));
        if !finite {
            return Err(Error::Numerical(format!(
                "A^{j} B overflowed float64; the spectral radius of A is too far above 1 \
                 for an n = {n} controllability matrix"
            )));
        }
    }
    // the SVD of a scaled copy (exact: a power of two), so that subnormal or huge
    // entries keep their singular values instead of flushing them to 0
    let scale = power_of_two_scale((0..n * m).fold(0.0f64, |acc, j| c.col(j).iter().fold(acc, |a, v| a.max(v.abs()))));
    let sv: Vec<f64> = (&c * faer::Scale(scale))
        .singular_values()
        .map_err(|e| Error::Numerical(format!("SVD of the controllability matrix failed ({e:?})")))?
        .into_iter()
        .map(|s| s / scale)
        .collect();
    if sv.iter().any(|s| !s.is_finite()) {
        return Err(Error::Numerical(
            "the largest singular value of the controllability matrix exceeds float64's range".into(),
        ));
    }
    let smax = sv.first().copied().unwrap_or(0.0);
    let smin = sv.last().copied().unwrap_or(0.0);
    let tol = match rtol {
        Some(r) => r * smax,
        // eps first: smax * n alone overflows for smax near f64::MAX
        None => smax * ((n.max(n * m) as f64) * f64::EPSILON),
    };
    Ok(Controllability {
        matrix: to_row_major(c.as_ref()),
        rows: n,
        cols: n * m,
        rank: sv.iter().filter(|&&s| s > tol).count(),
        tol,
        cond: if smin > 0.0 { smax / smin } else { f64::INFINITY },
        singular_values: sv,
    })
}

#[derive(Debug, Clone)]
pub struct InvariantMode {
    /// position of the chosen eigenvalue in `eigvals(A)`'s order
    pub index: usize,
    pub eigenvalue: c64,
    /// position of its complex-conjugate partner, if the eigenvalue is complex
    pub partner: Option<usize>,
    /// A with the mode (and its partner) removed, row-major n x n
    pub removed: Vec<f64>,
    /// A with only that mode kept, row-major n x n
    pub only: Vec<f64>,
    /// condition number of the eigenvector matrix: how far to trust the split
    pub eigvec_cond: f64,
}

/// The eigenvalue closest to |lambda| = 1 and A split around it.
///
/// With A = V diag(lambda) V^-1, the mode's part is P = lambda v w^T (v its
/// column of V, w^T its row of V^-1), plus the conjugate partner's for a
/// complex eigenvalue so that P is real. `only` = P, `removed` = A - P.
/// Fails if V is numerically singular (A defective), where no such split exists.
pub fn invariant_mode(a: &Matrix) -> Result<InvariantMode> {
    check_square(a, "A")?;
    let n = a.rows;
    let scale = balancing_scale(a);
    let evd = scaled(a, scale).eigen().map_err(evd_failed)?;
    let lambdas = finite_eigenvalues((0..n).map(|i| evd.S()[i] / scale).collect())?;
    let v = evd.U();

    let distance = |l: &c64| (l.norm() - 1.0).abs();
    let index = (0..n)
        .min_by(|&i, &j| distance(&lambdas[i]).total_cmp(&distance(&lambdas[j])))
        .expect("n >= 1");
    let lam = lambdas[index];
    // the conjugate, where it is nearer to conj(lambda) than lambda itself: a
    // pair 1e-13 off the real axis needs it as much as any other pair
    let partner = if lam.im != 0.0 {
        (0..n)
            .filter(|&j| j != index)
            .min_by(|&i, &j| (lambdas[i] - lam.conj()).norm().total_cmp(&(lambdas[j] - lam.conj()).norm()))
            .filter(|&j| (lambdas[j] - lam.conj()).norm() < 2.0 * lam.im.abs())
    } else {
        None
    };

    let sv = v
        .singular_values()
        .map_err(|e| Error::Numerical(format!("SVD of the eigenvector matrix failed ({e:?})")))?;
    let eigvec_cond = sv[0] / sv[n - 1];
    if !(eigvec_cond < 1e12) {
        return Err(Error::Numerical(format!(
            "A is numerically defective (eigenvector condition number {eigvec_cond:.3e}); \
             its modes cannot be separated"
        )));
    }
    let w = v.partial_piv_lu().inverse();

    let mut p = Mat::<c64>::zeros(n, n);
    for k in std::iter::once(index).chain(partner) {
        let l = lambdas[k];
        for r in 0..n {
            let vr = v[(r, k)] * l;
            for c in 0..n {
                p[(r, c)] += vr * w[(k, c)];
            }
        }
    }
    let p_norm = (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| p[(r, c)].norm()).fold(0.0, f64::max);
    let max_im = (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| p[(r, c)].im.abs()).fold(0.0, f64::max);
    if max_im > 1e-8 * (1.0 + p_norm) {
        return Err(Error::Numerical(format!(
            "the mode's projection is not real (imaginary part {max_im:.3e}); its conjugate \
             partner could not be matched"
        )));
    }
    let only: Vec<f64> = (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| p[(r, c)].re).collect();
    let removed = a.data.iter().zip(&only).map(|(x, y)| x - y).collect();
    Ok(InvariantMode { index, eigenvalue: lam, partner, removed, only, eigvec_cond })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(data: &[f64], rows: usize, cols: usize) -> Matrix<'_> {
        Matrix::new(data, rows, cols).unwrap()
    }

    #[test]
    fn eigenvalues_of_a_rotation_and_scaling() {
        // 0.9 * rotation by 0.3 rad, plus a real eigenvalue 0.5
        let (c, s) = (0.9 * 0.3f64.cos(), 0.9 * 0.3f64.sin());
        let a = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.5];
        let mut ev = eigvals(&m(&a, 3, 3)).unwrap();
        ev.sort_by(|x, y| x.im.total_cmp(&y.im));
        assert!((ev[0] - c64::new(c, -s)).norm() < 1e-12);
        assert!((ev[1] - c64::new(0.5, 0.0)).norm() < 1e-12);
        assert!((spectral_radius(&m(&a, 3, 3)).unwrap() - 0.9).abs() < 1e-12);
    }

    #[test]
    fn controllability_of_a_chain_and_an_uncontrollable_pair() {
        // shift chain x1 <- x2 <- x3 <- u: controllable, C is a permutation
        let a = [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let b = [0.0, 0.0, 1.0];
        let r = controllability(&m(&a, 3, 3), &m(&b, 3, 1), None).unwrap();
        assert_eq!(r.rank, 3);
        assert!((r.cond - 1.0).abs() < 1e-12);
        assert_eq!(r.matrix, vec![0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0]);
        // diagonal A with one state the input never reaches
        let a = [0.5, 0.0, 0.0, 0.7];
        let b = [1.0, 0.0];
        let r = controllability(&m(&a, 2, 2), &m(&b, 2, 1), None).unwrap();
        assert_eq!(r.rank, 1);
        assert!(r.cond.is_infinite());
    }

    #[test]
    fn controllability_reports_overflow_and_bad_shapes() {
        let n = 200;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            a[i * n + i] = 1e4;
        }
        let b = vec![1.0; n];
        let e = controllability(&m(&a, n, n), &m(&b, n, 1), None).unwrap_err();
        assert!(matches!(e, Error::Numerical(_)), "{e}");
        assert!(controllability(&m(&a, n, n), &m(&b[..n - 1], n - 1, 1), None).is_err());
        assert!(controllability(&m(&[1.0], 1, 1), &m(&[1.0], 1, 1), Some(-1.0)).is_err());
    }

    #[test]
    fn invariant_mode_split_sums_to_a() {
        let (c, s) = (0.99 * 0.2f64.cos(), 0.99 * 0.2f64.sin());
        // similarity transform of blockdiag(rot, 0.3) to make it non-normal
        let d = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.3];
        let t = [1.0, 0.5, 0.2, 0.0, 1.0, 0.3, 0.1, 0.0, 1.0];
        let tv = MatRef::from_row_major_slice(&t, 3, 3);
        let a = tv * MatRef::from_row_major_slice(&d, 3, 3) * tv.partial_piv_lu().inverse();
        let a = to_row_major(a.as_ref());
        let mode = invariant_mode(&m(&a, 3, 3)).unwrap();
        assert!((mode.eigenvalue.norm() - 0.99).abs() < 1e-10);
        assert!(mode.partner.is_some());
        // removing the rotation pair leaves the 0.3 mode alone
        let rem = eigvals(&m(&mode.removed, 3, 3)).unwrap();
        let mut mags: Vec<f64> = rem.iter().map(|l| l.norm()).collect();
        mags.sort_by(f64::total_cmp);
        assert!(mags[0] < 1e-10 && mags[1] < 1e-10 && (mags[2] - 0.3).abs() < 1e-10, "{mags:?}");
        for (x, (y, z)) in a.iter().zip(mode.only.iter().zip(&mode.removed)) {
            assert!((x - y - z).abs() < 1e-12);
        }
    }

    #[test]
    fn eigenvalues_at_extreme_scales() {
        for scale in [1e-300, 1e300, 1.0] {
            let a = [scale, scale, -scale, scale]; // scale * (1 +- i)
            let mut ev = eigvals(&m(&a, 2, 2)).unwrap();
            ev.sort_by(|x, y| x.im.total_cmp(&y.im));
            assert!((ev[1] - c64::new(scale, scale)).norm() < 1e-12 * scale, "{scale}: {ev:?}");
        }
    }

    #[test]
    fn oversized_problems_are_refused_before_allocating() {
        let huge = Matrix { data: &[], rows: 1 << 15, cols: 1 << 15 };
        assert!(matches!(eigvals(&huge), Err(Error::InvalidArgument(_))));
        let a = vec![0.0; 1 << 20];
        let b = vec![0.0; 1 << 20];
        let e = controllability(&m(&a, 1 << 10, 1 << 10), &m(&b, 1 << 10, 1 << 10), None).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
    }

    #[test]
    fn invariant_mode_rejects_defective_matrices() {
        let a = [1.0, 1.0, 0.0, 1.0]; // Jordan block
        assert!(matches!(invariant_mode(&m(&a, 2, 2)), Err(Error::Numerical(_))));
        assert!(invariant_mode(&m(&[f64::NAN], 1, 1)).is_err());
    }
}
