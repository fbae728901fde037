//! A small dense box-constrained QP: min ½xᵀPx + qᵀx subject to l ≤ x ≤ u, P symmetric
//! positive definite (DESIGN §5).
//!
//! Projected Newton with an active set: at each iteration the variables at a bound whose
//! gradient pushes outward are held, a Newton step is taken on the free ones (Cholesky of
//! P_FF); a full step that stays in the box is taken as it is (it minimises the quadratic
//! on the free set), otherwise a projected backtracking line search keeps the iterate
//! feasible. All work arrays are on the stack (at most [`MAX_VARIABLES`]). For a
//! strictly convex problem it ends at the exact KKT point (up to rounding), which is what
//! finite-difference gradients of a fit objective need; an interior-point solver would
//! leave a 1e-5-level wobble at active bounds (rust-stack.md §4.1). Used for the
//! primary-position activations and by the innervation solver; clarabel is its test
//! oracle there.
//!
//! The work is generic over the number of variables ([`solve_fixed`]; [`solve`] takes
//! nalgebra's dynamic types and picks the instance of its size). With the size a
//! constant and P in fixed arrays, the innervation QP took 6.8k instead of 15.3k
//! instructions per step of the bench's 10° hold (callgrind, 2026-12-25; the same
//! operations in the same order, so the same numbers bit for bit: the shipped runs'
//! tables compared).

use std::array::from_fn;

use nalgebra::{DMatrix, DVector};

use crate::error::{Result, SimError};

/// Solver report.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxQpReport {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Largest KKT violation at the end: max over free variables of |gradient|.
    pub kkt_residual: f64,
}

/// The most variables [`solve`] takes: its work lives on the stack (the innervation QP
/// has 6).
pub const MAX_VARIABLES: usize = 16;

/// Solves the QP, warm-started from `x` (clamped into the box first); the solution is
/// written to `x`. Allocates nothing: the work arrays are on the stack. The sizes are
/// checked here; the work is [`solve_fixed`]'s, with the size a constant (every size
/// up to [`MAX_VARIABLES`] has its instance), so that its loops unroll.
///
/// # Errors
/// [`SimError::Model`] for mismatched sizes, more than [`MAX_VARIABLES`] variables,
/// l > u, non-finite data, or a P that is not positive definite on the free set.
pub fn solve(
    p: &DMatrix<f64>,
    q: &DVector<f64>,
    l: &DVector<f64>,
    u: &DVector<f64>,
    x: &mut DVector<f64>,
) -> Result<BoxQpReport> {
    let n = q.len();
    let err = |m: String| SimError::model("box QP", m);
    if p.nrows() != n || p.ncols() != n || l.len() != n || u.len() != n || x.len() != n {
        return Err(err("size mismatch".into()));
    }
    fn sized<const N: usize>(
        p: &DMatrix<f64>,
        q: &DVector<f64>,
        l: &DVector<f64>,
        u: &DVector<f64>,
        x: &mut DVector<f64>,
    ) -> Result<BoxQpReport> {
        let cols: [[f64; N]; N] = from_fn(|j| from_fn(|i| p[(i, j)]));
        let mut xs: [f64; N] = from_fn(|i| x[i]);
        let rep = solve_fixed(
            &cols,
            &from_fn(|i| q[i]),
            &from_fn(|i| l[i]),
            &from_fn(|i| u[i]),
            &mut xs,
        )?;
        x.as_mut_slice().copy_from_slice(&xs);
        Ok(rep)
    }
    macro_rules! by_size {
        ($($n:literal)*) => {
            match n {
                $($n => sized::<$n>(p, q, l, u, x),)*
                _ => Err(err(format!("{n} variables, at most {MAX_VARIABLES}"))),
            }
        };
    }
    by_size!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// [`solve`] for N variables, P given by columns (`p[j][i]` = P_ij): the same
/// arithmetic, with no size to check.
///
/// # Errors
/// As [`solve`], except the sizes.
pub fn solve_fixed<const N: usize>(
    p: &[[f64; N]; N],
    q: &[f64; N],
    l: &[f64; N],
    u: &[f64; N],
    x: &mut [f64; N],
) -> Result<BoxQpReport> {
    let err = |m: String| SimError::model("box QP", m);
    if !(p.iter().flatten().chain(q).all(|v| v.is_finite())) {
        return Err(err("non-finite P or q".into()));
    }
    for i in 0..N {
        if l[i].is_nan() || u[i].is_nan() || l[i] > u[i] {
            return Err(err(format!("bounds of variable {i}: {} > {}", l[i], u[i])));
        }
        x[i] = if x[i].is_finite() {
            x[i].clamp(l[i], u[i])
        } else {
            l[i]
        };
    }
    let all: [usize; N] = from_fn(|i| i);
    let mut chol = [[0.0; N]; N];
    if !cholesky(p, &all, &mut chol) {
        return Err(err("P is not symmetric positive definite".into()));
    }
    // the objective: Σ_j x_j (½ (P x)_j + q_j)
    let f = |x: &[f64; N]| -> f64 {
        (0..N)
            .map(|j| {
                let pj: f64 = (0..N).map(|i| p[j][i] * x[i]).sum();
                x[j] * (0.5 * pj + q[j])
            })
            .sum()
    };
    let amax = |v: &mut dyn Iterator<Item = &f64>| v.fold(0.0, |m: f64, x| m.max(x.abs()));
    let mut chol_is_full = true;
    let tol = 1e-13 * (1.0 + amax(&mut p.iter().flatten())) * (1.0 + amax(&mut q.iter()));
    let mut iterations = 0;
    let mut xs = *x;
    let (mut g, mut d) = ([0.0; N], [0.0; N]);
    let mut free = [0usize; N];
    loop {
        for (i, gi) in g.iter_mut().enumerate() {
            *gi = q[i] + (0..N).map(|j| p[j][i] * xs[j]).sum::<f64>();
        }
        // free set: not held at a bound by an outward gradient
        let mut m = 0;
        for i in 0..N {
            if !((xs[i] <= l[i] && g[i] > 0.0) || (xs[i] >= u[i] && g[i] < 0.0)) {
                free[m] = i;
                m += 1;
            }
        }
        let free = &free[..m];
        let kkt = free.iter().map(|&i| g[i].abs()).fold(0.0, f64::max);
        if kkt <= tol || iterations >= 100 {
            *x = xs;
            return Ok(BoxQpReport {
                iterations,
                kkt_residual: kkt,
            });
        }
        iterations += 1;
        // newton step on the free variables: P_FF d = −g_F (a free set of every variable
        // reuses the factor already held for it: the check above leaves P's)
        if m < N || !chol_is_full {
            if !cholesky(p, free, &mut chol) {
                return Err(err("P is not positive definite on the free set".into()));
            }
            chol_is_full = m == N;
        }
        for (a, &i) in free.iter().enumerate() {
            d[a] = -g[i];
        }
        cholesky_solve(&chol, &mut d[..m]);
        // the full step, if it stays inside the box, minimises the quadratic on the
        // free set exactly: take it (a sufficient-decrease test at rounding level, near
        // the solution, would only backtrack for nothing)
        if free
            .iter()
            .enumerate()
            .all(|(a, &i)| (l[i]..=u[i]).contains(&(xs[i] + d[a])))
        {
            for (a, &i) in free.iter().enumerate() {
                xs[i] += d[a];
            }
            continue;
        }
        // otherwise a projected backtracking line search
        let f0 = f(&xs);
        let mut t = 1.0;
        loop {
            let mut trial = xs;
            for (a, &i) in free.iter().enumerate() {
                trial[i] = (xs[i] + t * d[a]).clamp(l[i], u[i]);
            }
            let decrease: f64 = (0..N).map(|i| g[i] * (xs[i] - trial[i])).sum();
            if f(&trial) <= f0 - 1e-4 * decrease || t < 1e-12 {
                xs = trial;
                break;
            }
            t *= 0.5;
        }
    }
}

/// Cholesky factor L (lower, row-major in `c`) of P (by columns) restricted to the
/// variables `idx`; `false` if that submatrix is not positive definite.
fn cholesky<const N: usize>(p: &[[f64; N]; N], idx: &[usize], c: &mut [[f64; N]; N]) -> bool {
    for (a, &i) in idx.iter().enumerate() {
        for b in 0..=a {
            let s = p[idx[b]][i] - (0..b).map(|k| c[a][k] * c[b][k]).sum::<f64>();
            if a == b {
                if s.is_nan() || s <= 0.0 {
                    return false;
                }
                c[a][a] = s.sqrt();
            } else {
                c[a][b] = s / c[b][b];
            }
        }
    }
    true
}

/// Solves L Lᵀ z = r in place for the factor of [`cholesky`].
fn cholesky_solve<const N: usize>(c: &[[f64; N]; N], r: &mut [f64]) {
    let m = r.len();
    for a in 0..m {
        r[a] = (r[a] - (0..a).map(|k| c[a][k] * r[k]).sum::<f64>()) / c[a][a];
    }
    for a in (0..m).rev() {
        r[a] = (r[a] - (a + 1..m).map(|k| c[k][a] * r[k]).sum::<f64>()) / c[a][a];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// The solution satisfies the KKT conditions of the box QP and is no worse than every
    /// vertex-face candidate found by brute force over the 3^n active sets.
    #[test]
    fn matches_brute_force_on_random_problems() {
        let mut r = Lcg(7);
        for _ in 0..50 {
            let n = 6;
            let a = DMatrix::from_fn(3, n, |_, _| r.next());
            let p = a.transpose() * &a * 2.0 + DMatrix::identity(n, n) * 1e-2;
            let q = DVector::from_fn(n, |_, _| r.next());
            let l = DVector::from_fn(n, |_, _| 0.05 * (r.next() + 1.0));
            let u = DVector::from_element(n, 1.0);
            let mut x = DVector::zeros(n);
            solve(&p, &q, &l, &u, &mut x).unwrap();
            let g = &p * &x + &q;
            for i in 0..n {
                assert!(x[i] >= l[i] && x[i] <= u[i]);
                if x[i] > l[i] + 1e-12 && x[i] < u[i] - 1e-12 {
                    assert!(g[i].abs() < 1e-9, "free gradient {}", g[i]);
                } else if x[i] <= l[i] + 1e-12 {
                    assert!(g[i] >= -1e-9);
                } else {
                    assert!(g[i] <= 1e-9);
                }
            }
            // brute force over active sets
            let f = |x: &DVector<f64>| 0.5 * x.dot(&(&p * x)) + q.dot(x);
            let fx = f(&x);
            for code in 0..3usize.pow(n as u32) {
                let mut c = code;
                let mut y = DVector::zeros(n);
                let mut fr = Vec::new();
                for i in 0..n {
                    match c % 3 {
                        0 => y[i] = l[i],
                        1 => y[i] = u[i],
                        _ => fr.push(i),
                    }
                    c /= 3;
                }
                if !fr.is_empty() {
                    let pff = DMatrix::from_fn(fr.len(), fr.len(), |a, b| p[(fr[a], fr[b])]);
                    let rhs = DVector::from_fn(fr.len(), |a, _| {
                        -q[fr[a]]
                            - (0..n)
                                .filter(|j| !fr.contains(j))
                                .map(|j| p[(fr[a], j)] * y[j])
                                .sum::<f64>()
                    });
                    let z = pff.cholesky().unwrap().solve(&rhs);
                    for (a, &i) in fr.iter().enumerate() {
                        y[i] = z[a];
                    }
                }
                if (0..n).all(|i| y[i] >= l[i] - 1e-12 && y[i] <= u[i] + 1e-12) {
                    assert!(fx <= f(&y) + 1e-10, "brute force found a better point");
                }
            }
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let p = DMatrix::identity(2, 2);
        let q = DVector::from_vec(vec![1.0, f64::NAN]);
        let mut x = DVector::zeros(2);
        assert!(
            solve(
                &p,
                &q,
                &DVector::zeros(2),
                &DVector::from_element(2, 1.0),
                &mut x
            )
            .is_err()
        );
        let q = DVector::zeros(2);
        assert!(
            solve(
                &p,
                &q,
                &DVector::from_element(2, 2.0),
                &DVector::from_element(2, 1.0),
                &mut x
            )
            .is_err()
        );
        // more variables than the stack work arrays hold: an error, not a panic
        let big = MAX_VARIABLES + 1;
        assert!(
            solve(
                &DMatrix::identity(big, big),
                &DVector::zeros(big),
                &DVector::zeros(big),
                &DVector::from_element(big, 1.0),
                &mut DVector::zeros(big)
            )
            .is_err()
        );
        let neg = -DMatrix::<f64>::identity(2, 2);
        assert!(
            solve(
                &neg,
                &q,
                &DVector::from_element(2, -1.0),
                &DVector::from_element(2, 1.0),
                &mut x
            )
            .is_err()
        );
    }
}
