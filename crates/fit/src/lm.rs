//! Bounded Levenberg–Marquardt as an argmin [`Solver`] (argmin has none), with the
//! finite-difference Jacobian of the black-box objective.
//!
//! In internal coordinates x (see [`crate::params`]) with box bounds l ≤ x ≤ u, each
//! iteration solves the damped Gauss–Newton step as a small QP with clarabel,
//!
//! ```text
//! min_p ½ pᵀ(JᵀJ + μI)p + (Jᵀr)ᵀp    s.t.  l − x ≤ p ≤ u − x,
//! ```
//!
//! evaluates the trial point x + p, and accepts it if the gain ratio
//! ρ = (c(x) − c(x + p)) / (predicted decrease) exceeds 1e-4 (then μ ← μ·max(1/3,
//! 1 − (2ρ − 1)³), Nielsen's update), otherwise rejects it and μ ← 4μ. A trial point where
//! the simulation fails is a rejected step: it is counted, logged in the KV (`failed`,
//! and `fd_failed` for the Jacobian's sides, by parameter), and the run goes on. Stops:
//! evaluation budget, iteration limit, relative cost decrease of an accepted step below
//! `ftol`, step norm below `xtol`, projected gradient below 1e-10, or μ above 1e12 (no
//! descent possible), and, when a wall-time budget is set, the first iteration that ends
//! past it (the one non-deterministic stop, for nightly jobs).
//!
//! Jacobian: central differences with step `fd_step` in x (one-sided where one side
//! fails, and at a bound: a side the bound leaves less than half a step away is not
//! evaluated); columns evaluated in parallel on the run's rayon pool, each
//! simulation single-threaded, collected in column order, so J — and the whole run — does
//! not depend on the thread count.
//!
//! Everything the next iteration needs is (x, μ): a checkpoint of those two after each
//! iteration resumes a run exactly.

use std::sync::Arc;

use argmin::core::{
    Error, IterState, KV, Problem, Solver, State, TerminationReason, TerminationStatus,
};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use rayon::prelude::*;

use crate::objective::Objective;

/// The argmin state of this solver: param x, gradient Jᵀr, Jacobian (rows), residuals.
pub type LmState = IterState<Vec<f64>, Vec<f64>, Vec<Vec<f64>>, (), Vec<f64>, f64>;

/// What argmin's problem wraps: the objective and the pool its Jacobian runs on.
pub struct FitProblem {
    /// The objective.
    pub objective: Arc<Objective>,
    /// Pool for Jacobian columns (`None`: sequential).
    pub pool: Option<Arc<rayon::ThreadPool>>,
    /// Finite-difference step in x.
    pub fd_step: f64,
}

impl FitProblem {
    /// Residuals at x.
    ///
    /// # Errors
    /// As [`Objective::residuals`], as an argmin error.
    pub fn residuals(&self, x: &[f64]) -> Result<Vec<f64>, Error> {
        self.objective.residuals(x).map_err(Error::from)
    }

    /// Central-difference Jacobian at x with residuals `r0` there (rows = residuals), and
    /// what each failed side's simulation said (`<parameter> +h: <error>`, in parameter
    /// order, so the same whatever the thread count).
    ///
    /// # Errors
    /// If a column cannot be formed at all (both sides and the centre fail).
    pub fn jacobian(&self, x: &[f64], r0: &[f64]) -> Result<(Vec<Vec<f64>>, Vec<String>), Error> {
        let (lo, hi): (Vec<f64>, Vec<f64>) = self
            .objective
            .params
            .iter()
            .map(|p| p.internal_bounds())
            .unzip();
        // the 2n trial points are independent jobs (not n columns of two): with 2 threads
        // and an odd n, columns would leave one thread idle for a whole simulation
        let h = self.fd_step;
        let n = x.len();
        // a side not evaluated is None, a failed one Some(Err)
        type Side = (f64, Option<Result<Vec<f64>, String>>);
        let side = |k: usize| -> Side {
            let j = k / 2;
            let Some(v) = fd_side(x[j], h, lo[j], hi[j], k.is_multiple_of(2)) else {
                return (x[j], None);
            };
            let mut y = x.to_vec();
            y[j] = v;
            (
                v,
                Some(self.objective.residuals(&y).map_err(|e| e.to_string())),
            )
        };
        let trials: Vec<Side> = match &self.pool {
            Some(pool) => pool.install(|| (0..2 * n).into_par_iter().map(side).collect()),
            None => (0..2 * n).map(side).collect(),
        };
        let failed: Vec<String> = trials
            .iter()
            .enumerate()
            .filter_map(|(k, (_, t))| match t {
                Some(Err(e)) => Some(format!(
                    "{} {}h: {e}",
                    self.objective.params[k / 2].name,
                    if k.is_multiple_of(2) { '+' } else { '-' }
                )),
                _ => None,
            })
            .collect();
        let usable = |(v, t): &Side| (*v, t.as_ref().and_then(|r| r.as_ref().ok()).cloned());
        let cols: Vec<Vec<f64>> = trials
            .chunks(2)
            .enumerate()
            .map(|(j, pair)| fd_column(x[j], h, &usable(&pair[0]), &usable(&pair[1]), r0))
            .collect();
        let rows = (0..r0.len())
            .map(|i| cols.iter().map(|c| c[i]).collect())
            .collect();
        Ok((rows, failed))
    }
}

/// Where the `plus` (or minus) side of coordinate `xj` is evaluated: a step `h` away,
/// clamped to the bounds, or not at all (`None`) when the clamp leaves it less than half
/// a step away. Such a side is never used on its own ([`fd_column`]): evaluating it
/// would spend a simulation of a parameter on its bound on its own point.
fn fd_side(xj: f64, h: f64, lo: f64, hi: f64, plus: bool) -> Option<f64> {
    let v = if plus {
        (xj + h).min(hi)
    } else {
        (xj - h).max(lo)
    };
    ((v - xj).abs() >= 0.5 * h).then_some(v)
}

/// One finite-difference column from the trial points (x_j + , x_j −), each with its
/// residuals or `None` where the simulation failed: central where both exist, one-sided
/// against r0 where only one does, zero where neither gives a usable difference.
///
/// A one-sided fallback needs at least half a step between its points: at a bound the
/// clamped side sits on x_j itself, and dividing by that spacing (zero, or rounding-sized)
/// would put an absurd slope into J.
fn fd_column(
    xj: f64,
    h: f64,
    (xp, rp): &(f64, Option<Vec<f64>>),
    (xm, rm): &(f64, Option<Vec<f64>>),
    r0: &[f64],
) -> Vec<f64> {
    let (up, down) = (xp - xj, xj - xm);
    match (rp, rm) {
        (Some(a), Some(b)) if xp > xm => diff(a, b, xp - xm),
        (Some(a), None) if up >= 0.5 * h => diff(a, r0, up),
        (None, Some(b)) if down >= 0.5 * h => diff(r0, b, down),
        // no usable difference: the column carries no information (identifiability
        // flags a zero column)
        _ => vec![0.0; r0.len()],
    }
}

fn diff(a: &[f64], b: &[f64], h: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(a, b)| (a - b) / h).collect()
}

fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// JᵀJ (n×n, row-major) and Jᵀr.
pub fn normal_equations(j: &[Vec<f64>], r: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut a = vec![0.0; n * n];
    let mut g = vec![0.0; n];
    for (row, ri) in j.iter().zip(r) {
        for p in 0..n {
            g[p] += row[p] * ri;
            for q in 0..n {
                a[p * n + q] += row[p] * row[q];
            }
        }
    }
    (a, g)
}

/// Solves the box-constrained damped step with clarabel.
fn box_step(a: &[f64], g: &[f64], mu: f64, lo: &[f64], hi: &[f64]) -> Result<Vec<f64>, Error> {
    let n = g.len();
    // upper triangle of A + μI, column-major CSC
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..n {
        for r in 0..=c {
            rowval.push(r);
            nzval.push(a[r * n + c] + if r == c { mu } else { 0.0 });
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    // p ≤ hi and −p ≤ −lo
    let ac = CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|l| -l)).collect();
    let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .map_err(|e| Error::msg(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&p, g, &ac, &b, &cones, settings)
        .map_err(|e| Error::msg(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    let x = &solver.solution.x;
    if x.len() != n || x.iter().any(|v| !v.is_finite()) {
        return Err(Error::msg(format!(
            "clarabel step failed: {:?}",
            solver.solution.status
        )));
    }
    // interior-point answers sit 1e-9 inside the box; clamp onto it
    Ok((0..n).map(|i| x[i].clamp(lo[i], hi[i])).collect())
}

/// One row of the convergence trace (`trace.csv`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TraceRow {
    /// Iteration, 1-based.
    pub iteration: u64,
    /// Cost ½‖r‖² at the current point after the iteration.
    pub cost: f64,
    /// Norm of the trial step (internal coordinates).
    pub step_norm: f64,
    /// Damping μ used for the step; the trust radius is ~1/√μ.
    pub mu: f64,
    /// Whether the step was accepted.
    pub accepted: bool,
    /// Simulator runs so far.
    pub evaluations: usize,
    /// Failed simulator runs so far.
    pub failures: usize,
    /// Wall time since the start (of this process) \[s\].
    pub wall_s: f64,
    /// The current point after the iteration (internal coordinates).
    pub x: Vec<f64>,
    /// What the iteration's failed simulations said: the trial point (`trial: …`) and
    /// the Jacobian's sides (`<parameter> ±h: …`, in parameter order); the start
    /// point's Jacobian's go with iteration 1.
    #[serde(default)]
    pub failed: Vec<String>,
}

/// Bounded Levenberg–Marquardt.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct BoundedLm {
    /// Damping μ (None: 1e-3 · max diag JᵀJ at the first iteration).
    pub mu: Option<f64>,
    /// Stop on a relative cost decrease below this.
    pub ftol: f64,
    /// Stop on a step norm below this.
    pub xtol: f64,
    /// Evaluation budget (counted by the objective, Jacobians included).
    pub max_evals: usize,
    /// Residuals and Jacobian at the current point.
    cache: Option<(Vec<f64>, Vec<Vec<f64>>)>,
    /// Why the solver itself stopped.
    pub stop: Option<String>,
    /// The convergence trace so far.
    pub trace: Vec<TraceRow>,
    /// Simulator runs and failures so far (restored on resume).
    pub counts: (usize, usize),
    /// Cost at the start point.
    pub cost_start: Option<f64>,
    /// Failures of the start point's Jacobian, for the first trace row.
    #[serde(default)]
    pending_failed: Vec<String>,
    #[serde(skip)]
    started: Option<std::time::Instant>,
    /// Stop after the first iteration that ends past this wall-clock time (nightly jobs;
    /// not part of the deterministic state, so it is not checkpointed).
    #[serde(skip)]
    pub deadline: Option<std::time::Instant>,
}

impl BoundedLm {
    /// Checks a solver restored from a checkpoint for `n` parameters: a finite μ > 0 if
    /// set, finite tolerances > 0, a cached Jacobian of `n` columns and one row per
    /// residual, all finite, no more failures than evaluations, and a start cost that
    /// is finite and not negative. (A hand-edited or damaged checkpoint indexed out of
    /// bounds, or ran on with a negative damping.)
    ///
    /// # Errors
    /// What is wrong, in words.
    pub fn check_restored(&self, n: usize) -> Result<(), String> {
        if let Some(mu) = self.mu
            && !(mu.is_finite() && mu > 0.0)
        {
            return Err(format!("solver.mu = {mu:?}: expected a finite damping > 0"));
        }
        for (name, v) in [("ftol", self.ftol), ("xtol", self.xtol)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "solver.{name} = {v:?}: expected a finite value > 0"
                ));
            }
        }
        if let Some((r, j)) = &self.cache {
            if r.len() != j.len() || j.iter().any(|row| row.len() != n) {
                return Err(format!(
                    "solver.cache: {} residuals and a Jacobian of {} rows, expected as many \
                     rows of {n} columns",
                    r.len(),
                    j.len()
                ));
            }
            if r.iter().chain(j.iter().flatten()).any(|v| !v.is_finite()) {
                return Err("solver.cache holds a number that is not finite".into());
            }
        }
        if self.counts.1 > self.counts.0 {
            return Err(format!(
                "solver.counts: {} failures of {} evaluations",
                self.counts.1, self.counts.0
            ));
        }
        if let Some(c) = self.cost_start
            && !(c.is_finite() && c >= 0.0)
        {
            return Err(format!(
                "solver.cost_start = {c:?}: expected a finite cost >= 0"
            ));
        }
        Ok(())
    }

    /// A solver with the given tolerances and budget, μ chosen at the first iteration or
    /// restored from a checkpoint.
    pub fn new(mu: Option<f64>, ftol: f64, xtol: f64, max_evals: usize) -> Self {
        BoundedLm {
            mu,
            ftol,
            xtol,
            max_evals,
            cache: None,
            stop: None,
            trace: Vec::new(),
            counts: (0, 0),
            cost_start: None,
            pending_failed: Vec::new(),
            started: None,
            deadline: None,
        }
    }
}

impl Solver<FitProblem, LmState> for BoundedLm {
    fn name(&self) -> &str {
        "bounded Levenberg-Marquardt (clarabel box step)"
    }

    fn init(
        &mut self,
        problem: &mut Problem<FitProblem>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), Error> {
        let x = state
            .get_param()
            .cloned()
            .ok_or_else(|| Error::msg("no start point"))?;
        self.started = Some(std::time::Instant::now());
        if let Some((r, _)) = &self.cache {
            // resumed from a checkpoint: the point's residuals and Jacobian are restored
            let (evals, failures) = self.counts;
            problem.problem("counts", |p| {
                p.objective.set_counts(evals, failures);
                Ok(())
            })?;
            let r = r.clone();
            return Ok((state.cost(cost(&r)).residuals(r), None));
        }
        let r = problem
            .problem("residuals", |p| p.residuals(&x))
            .map_err(|e| Error::msg(format!("no successful evaluation at the start point: {e}")))?;
        let (j, failed) = problem.problem("jacobian", |p| p.jacobian(&x, &r))?;
        let c = cost(&r);
        self.cost_start = Some(c);
        self.cache = Some((r.clone(), j));
        self.counts = problem.problem("counts", |p| Ok(p.objective.counts()))?;
        let mut kv = KV::new();
        if !failed.is_empty() {
            kv.insert("fd_failed", argmin::core::KvValue::Str(failed.join("; ")));
        }
        self.pending_failed = failed;
        Ok((state.cost(c).residuals(r), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<FitProblem>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), Error> {
        let x = state
            .get_param()
            .cloned()
            .ok_or_else(|| Error::msg("no current point"))?;
        let (r, j) = self
            .cache
            .clone()
            .ok_or_else(|| Error::msg("init did not run"))?;
        let n = x.len();
        let c = cost(&r);
        let (a, g) = normal_equations(&j, &r, n);
        let bounds: Vec<(f64, f64)> = problem.problem("bounds", |p| {
            Ok(p.objective
                .params
                .iter()
                .map(|q| q.internal_bounds())
                .collect())
        })?;
        let lo: Vec<f64> = bounds.iter().zip(&x).map(|(b, x)| b.0 - x).collect();
        let hi: Vec<f64> = bounds.iter().zip(&x).map(|(b, x)| b.1 - x).collect();
        // projected gradient: zero components that push against an active bound
        let pg = (0..n)
            .map(|i| {
                if (g[i] > 0.0 && lo[i] >= 0.0) || (g[i] < 0.0 && hi[i] <= 0.0) {
                    0.0
                } else {
                    g[i].abs()
                }
            })
            .fold(0.0, f64::max);
        if pg < 1e-10 {
            self.stop = Some("projected gradient below 1e-10".into());
        }
        let max_diag = (0..n).map(|i| a[i * n + i]).fold(0.0, f64::max).max(1e-12);
        let mu = *self.mu.get_or_insert(1e-3 * max_diag);

        let p = box_step(&a, &g, mu, &lo, &hi)?;
        let ap: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|k| a[i * n + k] * p[k]).sum())
            .collect();
        let predicted = -(g.iter().zip(&p).map(|(g, p)| g * p).sum::<f64>()
            + 0.5 * p.iter().zip(&ap).map(|(p, q)| p * q).sum::<f64>());
        let step_norm = p.iter().map(|v| v * v).sum::<f64>().sqrt();
        let trial: Vec<f64> = x
            .iter()
            .zip(&p)
            .zip(&bounds)
            .map(|((x, p), b)| (x + p).clamp(b.0, b.1))
            .collect();

        let mut kv = KV::new();
        kv.insert("mu", argmin::core::KvValue::Float(mu));
        kv.insert("step_norm", argmin::core::KvValue::Float(step_norm));
        let outcome = problem.problem("residuals", |pr| Ok(pr.residuals(&trial)))?;
        let mut failed_now = std::mem::take(&mut self.pending_failed);
        let (state, accepted) = match outcome {
            Ok(r_new) => {
                let c_new = cost(&r_new);
                let rho = if predicted > 0.0 {
                    (c - c_new) / predicted
                } else {
                    -1.0
                };
                kv.insert("rho", argmin::core::KvValue::Float(rho));
                if rho > 1e-4 {
                    let (j_new, failed) =
                        problem.problem("jacobian", |pr| pr.jacobian(&trial, &r_new))?;
                    if !failed.is_empty() {
                        kv.insert("fd_failed", argmin::core::KvValue::Str(failed.join("; ")));
                    }
                    failed_now.extend(failed);
                    self.mu = Some(mu * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3)));
                    if (c - c_new) <= self.ftol * c {
                        self.stop =
                            Some(format!("relative cost decrease below ftol {}", self.ftol));
                    }
                    if step_norm < self.xtol {
                        self.stop = Some(format!("step norm below xtol {}", self.xtol));
                    }
                    self.cache = Some((r_new.clone(), j_new));
                    (state.param(trial).cost(c_new).residuals(r_new), true)
                } else {
                    self.mu = Some(4.0 * mu);
                    (state.param(x).cost(c), false)
                }
            }
            Err(e) => {
                kv.insert("failed", argmin::core::KvValue::Str(e.to_string()));
                failed_now.push(format!("trial: {e}"));
                self.mu = Some(4.0 * mu);
                (state.param(x).cost(c), false)
            }
        };
        kv.insert("accepted", argmin::core::KvValue::Bool(accepted));
        let mu_next = self.mu.unwrap_or(mu);
        kv.insert("mu_next", argmin::core::KvValue::Float(mu_next));
        if mu_next > 1e12 {
            self.stop = Some("damping above 1e12: no descent direction found".into());
        }
        self.counts = problem.problem("counts", |pr| Ok(pr.objective.counts()))?;
        let evals = self.counts.0;
        self.trace.push(TraceRow {
            iteration: self.trace.len() as u64 + 1,
            cost: state.get_cost(),
            step_norm,
            mu,
            accepted,
            evaluations: evals,
            failures: self.counts.1,
            wall_s: self.started.map_or(0.0, |t| t.elapsed().as_secs_f64()),
            x: state.get_param().cloned().unwrap_or_default(),
            failed: failed_now,
        });
        if evals >= self.max_evals {
            self.stop = Some(budget_reached(self.max_evals, evals));
        }
        if self
            .deadline
            .is_some_and(|d| std::time::Instant::now() >= d)
        {
            self.stop = Some("wall-time budget reached".into());
        }
        Ok((state, Some(kv)))
    }

    fn terminate(&mut self, _state: &LmState) -> TerminationStatus {
        match &self.stop {
            Some(why) => TerminationStatus::Terminated(TerminationReason::SolverExit(why.clone())),
            None => TerminationStatus::NotTerminated,
        }
    }
}

/// Why a start stopped at its evaluation budget, with the runs it made: the budget is
/// checked after each iteration, so the start point's Jacobian and the iteration that
/// reaches the budget may take a start past it (`--max-evals 1` made 18 runs of the
/// five-parameter pursuit fit and said only "evaluation budget 1 reached").
pub fn budget_reached(max_evals: usize, evaluations: usize) -> String {
    format!(
        "evaluation budget {max_evals} reached after {evaluations} evaluations (checked after \
         each iteration)"
    )
}

/// The current point's Jacobian of a finished solver (for the identifiability analysis).
impl BoundedLm {
    /// Residuals and Jacobian at the last accepted point.
    pub fn last(&self) -> Option<&(Vec<f64>, Vec<Vec<f64>>)> {
        self.cache.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// r(x) = (2x, x²) around x = 1 with h = 0.1: central and one-sided columns are the
    /// difference quotients; at a bound (the clamped side on x itself) with the other side
    /// failed the column is zero, never a quotient over a rounding-sized spacing.
    #[test]
    fn fd_columns_use_only_usable_spacings() {
        let r = |x: f64| Some(vec![2.0 * x, x * x]);
        let (x, h) = (1.0, 0.1);
        let r0 = r(x).unwrap();
        let c = fd_column(x, h, &(x + h, r(x + h)), &(x - h, r(x - h)), &r0);
        assert!(
            (c[0] - 2.0).abs() < 1e-12 && (c[1] - 2.0).abs() < 1e-12,
            "{c:?}"
        );
        let c = fd_column(x, h, &(x + h, r(x + h)), &(x - h, None), &r0);
        assert!((c[1] - 2.1).abs() < 1e-12, "{c:?}");
        let c = fd_column(x, h, &(x + h, None), &(x - h, r(x - h)), &r0);
        assert!((c[1] - 1.9).abs() < 1e-12, "{c:?}");
        // x on its lower bound up to rounding: the minus side is clamped onto it
        let xm = x - 2e-16;
        let c = fd_column(x, h, &(x + h, None), &(xm, r(xm)), &r0);
        assert_eq!(c, vec![0.0, 0.0]);
        let c = fd_column(x, h, &(x + h, None), &(x - h, None), &r0);
        assert_eq!(c, vec![0.0, 0.0]);
    }

    /// Sides a step away inside the box; clamped to a bound while that leaves half a
    /// step; not evaluated closer to a bound than that.
    #[test]
    fn fd_sides_skip_a_bound_within_half_a_step() {
        let (h, lo, hi) = (0.1, 0.0, 1.0);
        assert_eq!(fd_side(0.5, h, lo, hi, true), Some(0.5 + h));
        assert_eq!(fd_side(0.5, h, lo, hi, false), Some(0.5 - h));
        assert_eq!(fd_side(0.94, h, lo, hi, true), Some(1.0));
        assert_eq!(fd_side(0.97, h, lo, hi, true), None);
        assert_eq!(fd_side(1.0, h, lo, hi, true), None);
        assert_eq!(fd_side(1.0, h, lo, hi, false), Some(1.0 - h));
        assert_eq!(fd_side(2e-17, h, lo, hi, false), None);
    }

    /// The box step is the exact minimiser: unconstrained it solves (A + μI)p = −g; with a
    /// bound active it sits on the bound and the free component is optimal.
    #[test]
    fn box_step_matches_the_closed_form() {
        let a = [4.0, 1.0, 1.0, 3.0];
        let g = [1.0, 2.0];
        let p = box_step(&a, &g, 0.0, &[-10.0, -10.0], &[10.0, 10.0]).unwrap();
        // (A)p = −g → p = −A⁻¹g, A⁻¹ = [3 −1; −1 4]/11
        let want = [-(3.0 - 2.0) / 11.0, -(-1.0 + 8.0) / 11.0];
        for i in 0..2 {
            assert!((p[i] - want[i]).abs() < 1e-8, "{p:?} vs {want:?}");
        }
        // bound p1 ≥ −0.1: p1 = −0.1, p0 = −(1 + 1·(−0.1))/4
        let p = box_step(&a, &g, 0.0, &[-10.0, -0.1], &[10.0, 10.0]).unwrap();
        assert!((p[1] + 0.1).abs() < 1e-9);
        assert!((p[0] + 0.9 / 4.0).abs() < 1e-8, "{p:?}");
        // damped, μ = 2: (A + 2I)p = −g, (A + 2I)⁻¹ = [5 −1; −1 6]/29 (the cases above,
        // at μ = 0, passed with the damping left out)
        let p = box_step(&a, &g, 2.0, &[-10.0, -10.0], &[10.0, 10.0]).unwrap();
        let want = [-3.0 / 29.0, -11.0 / 29.0];
        for i in 0..2 {
            assert!((p[i] - want[i]).abs() < 1e-8, "{p:?} vs {want:?}");
        }
        // and with p1 ≥ −0.1 active: p0 = −(1 + 1·(−0.1))/(4 + 2)
        let p = box_step(&a, &g, 2.0, &[-10.0, -0.1], &[10.0, 10.0]).unwrap();
        assert!((p[1] + 0.1).abs() < 1e-9);
        assert!((p[0] + 0.9 / 6.0).abs() < 1e-8, "{p:?}");
    }

    #[test]
    fn normal_equations_by_hand() {
        let j = vec![vec![1.0, 2.0], vec![3.0, 4.0]];
        let (a, g) = normal_equations(&j, &[1.0, -1.0], 2);
        assert_eq!(a, vec![10.0, 14.0, 14.0, 20.0]);
        assert_eq!(g, vec![-2.0, -2.0]);
    }
}
