//! One fit run: starts, the optimiser on argmin's Executor, checkpoints, the
//! identifiability analysis and the run directory.
//!
//! Run directory (`--out`, default `runs/<target>-<UTC timestamp>/`, with `runs/latest`
//! pointing at it):
//! - `manifest.json`: command line (of the run's start; each `--resume`'s follows in
//!   `resumes`), config path (as given at the start; absolute with its links kept,
//!   `config_path`, which a resume without `--config` reads; and canonical,
//!   `config_absolute`, which says which `datasets/` a default config came from) and
//!   text, content hashes
//!   (FNV-1a 64, enough to notice a changed file) of the config, model, curves,
//!   experiment and data files and their data status, each by its absolute path (so
//!   that `--resume` from any working directory finds the config and compares the
//!   files; runs before 2026-12-25 recorded them as given), code version, threads,
//!   starts, seed, and
//!   `settings_not_used`: the config's settings of its own solver that a `--solver`
//!   given instead does not use ([`crate::config`]). The
//!   text and the hashes are of what the fit read (`sim::provenance::file_hash`), not of
//!   the files read again when the manifest is written;
//! - `checkpoint-<start>.json`: the solver (x, μ, residuals and Jacobian at x, counters,
//!   trace) after every iteration; `--resume <dir>` continues from them and ends at the
//!   same θ as an uninterrupted run (the iteration is a deterministic function of them);
//! - `trace.csv`: iteration, cost, step norm, μ (trust radius ~ 1/√μ), evaluations,
//!   failures, wall time, per start (Nelder–Mead and the swarm: the best cost and point
//!   after each iteration, step norm and μ NaN);
//! - `result.json`: per parameter name, unit, value, bounds, standard error and 95 %
//!   interval (clipped to the bounds, flagged "interval reaches a bound" when it was),
//!   the correlation matrix, cost at start and end, evaluations, iterations,
//!   termination reason, identifiability (JᵀJ eigenvalues, poorly determined directions,
//!   flags), per-start results (with each LM iteration's trace row, including what its
//!   failed simulations said, `failed`), and `predicted_experiments`, the folders of
//!   `predicted/` (empty for the coupling target, which simulates no experiment);
//! - `residuals.csv`: every residual at the optimum (`index`, `part`, `residual`, the
//!   weighted, normalised values the cost sums), which `report` draws;
//! - `predicted/<experiment>/`: the experiment tables and metrics at the optimum, the
//!   metrics naming the model that made them (`fitted_parameters`, `model_overrides`);
//! - `model.toml`: the fitted model, a model file `sim` reads like any other (point an
//!   experiment's `model` at it): the base model with θ and the config's model overrides
//!   applied, its header naming each fitted field with its value and its start value,
//!   written by [`sim::spec::ModelSpec::to_file_text`] (read back and compared with the
//!   model the fit simulated). Its `force_model.curves_file` names
//!   `force_length.csv` ([`CURVES_COPY`]) beside it: the text of the curves file the fit
//!   read when it started, which every evaluation used, copied (a byte-order mark
//!   dropped), so that the run folder holds the whole fitted model and can be moved or
//!   archived as it is; a copy of `model.toml` alone in another folder must name the
//!   curves file again, as its header says;
//! - `manifest.json` also records the config's `model_overrides`.
//!
//! Every file is written atomically (a temporary file beside it, then renamed), so none
//! is ever half-written; `result.json` last.
//!
//! A run that fails is cleaned up by [`run`]: before it has written a checkpoint (a bad
//! config, a start that cannot be simulated) it removes what it wrote, the directory
//! itself if it made it, so that no manifest is left that looks like a run. Once a
//! checkpoint is written (a disk that fills up at the final writes, or at a later
//! checkpoint, a failure at the optimum), it keeps `manifest.json` and the
//! checkpoints, removes the other files it wrote (a directory holds a whole run's
//! results or none), and its error ends with "the run can be resumed with
//! `--resume <dir>`" ([`FitError::Resumable`]). A resumed run that fails removes what it
//! added to the directory, and keeps what was there (its manifest and checkpoints, which
//! it updates; a resume refused with nothing to go on from, a damaged checkpoint say,
//! puts back the manifest as it found it). A new run's `--out` holds no other files: a folder holding files but no
//! run is refused (`sim::provenance::other_files`), since the run would be written
//! among them (a user's `model.toml` replaced).
//!
//! Threads: with one start the Jacobian columns run in parallel; with several starts the
//! starts run in parallel and each Jacobian is sequential. Each start has its own
//! evaluation budget (`max_evals / starts`) and counters, so results do not depend on the
//! thread count or on scheduling.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use argmin::core::checkpointing::{Checkpoint, CheckpointingFrequency};
use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{
    CostFunction, Error, Executor, IterState, KV, PopulationState, Problem, Solver, State,
    TerminationReason, TerminationStatus,
};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use argmin_math::ArgminRandom;
use nalgebra::{DMatrix, SymmetricEigen};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use sim::table::write_atomic;

use crate::config::{FitConfig, SolverKind};
use crate::error::{FitError, Result};
use crate::lm::{BoundedLm, FitProblem, LmState, TraceRow, normal_equations};
use crate::objective::Objective;

/// Options from the command line.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Config file.
    pub config: PathBuf,
    /// Run directory.
    pub out: PathBuf,
    /// Worker threads.
    pub threads: usize,
    /// Number of starts (start 0 is the config's defaults, the others Latin-hypercube).
    pub starts: usize,
    /// Seed of the Latin-hypercube starts.
    pub seed: u64,
    /// Override of the config's evaluation budget.
    pub max_evals: Option<usize>,
    /// Override of the config's solver.
    pub solver: Option<SolverKind>,
    /// One log line per iteration on stderr unless quiet.
    pub quiet: bool,
    /// Continue the run in `out` from its checkpoints.
    pub resume: bool,
    /// The command line, for the manifest.
    pub command_line: String,
    /// Wall-time budget \[s\]: each start stops after the iteration that ends past it.
    pub max_wall_s: Option<f64>,
}

/// The outcome of one start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartResult {
    /// Start index.
    pub start: usize,
    /// Start point θ.
    pub theta_start: Vec<f64>,
    /// Final θ.
    pub theta: Vec<f64>,
    /// Final internal point.
    pub x: Vec<f64>,
    /// Cost at the start and at the end.
    pub cost_start: f64,
    /// Cost at the end.
    pub cost: f64,
    /// Iterations.
    pub iterations: u64,
    /// Simulator runs and failed runs.
    pub evaluations: usize,
    /// Failed simulator runs.
    pub failures: usize,
    /// Why it stopped.
    pub termination: String,
    /// Trace.
    pub trace: Vec<TraceRow>,
    /// Residuals at the end.
    #[serde(skip)]
    pub residuals: Vec<f64>,
    /// Jacobian at the end (rows = residuals; LM only).
    #[serde(skip)]
    pub jacobian: Option<Vec<Vec<f64>>>,
    /// The part each residual belongs to.
    #[serde(skip)]
    pub parts: Vec<String>,
}

/// The content hash of a file for the manifest ([`sim::provenance::file_hash`]).
///
/// # Errors
/// [`FitError::Sim`] naming the file.
pub fn file_hash(path: &Path) -> Result<String> {
    Ok(sim::provenance::file_hash(path)?)
}

/// A small deterministic generator (xorshift64*), for the Latin-hypercube starts.
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Latin-hypercube points in the internal box, seeded; `n` points, one per stratum per
/// dimension.
pub fn latin_hypercube(bounds: &[(f64, f64)], n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for &(lo, hi) in bounds {
        let mut strata: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = (rng.next_f64() * (i + 1) as f64) as usize;
            strata.swap(i, j.min(i));
        }
        cols.push(
            strata
                .iter()
                .map(|&k| lo + (hi - lo) * (k as f64 + rng.next_f64()) / n as f64)
                .collect(),
        );
    }
    (0..n)
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

/// Saves the LM solver after every iteration (argmin's checkpoint hook).
struct JsonCheckpoint {
    path: PathBuf,
}

#[derive(Serialize, Deserialize)]
struct CheckpointFile {
    x: Vec<f64>,
    solver: BoundedLm,
}

impl Checkpoint<BoundedLm, LmState> for JsonCheckpoint {
    fn save(&self, solver: &BoundedLm, state: &LmState) -> std::result::Result<(), Error> {
        let x = state.get_param().cloned().unwrap_or_default();
        let text = serde_json::to_string(&CheckpointFile {
            x,
            solver: solver.clone(),
        })?;
        write_atomic(&self.path, text.as_bytes())?;
        Ok(())
    }

    fn load(&self) -> std::result::Result<Option<(BoundedLm, LmState)>, Error> {
        // resuming is done by `run_start` (it restores x, μ and the cached Jacobian)
        Ok(None)
    }

    fn frequency(&self) -> CheckpointingFrequency {
        CheckpointingFrequency::Always
    }
}

/// Progress: an indicatif bar on a terminal, one plain log line per iteration otherwise
/// (nightly jobs), and in both a line with what the iteration's failed simulations said;
/// nothing with `--quiet`.
struct LogLines {
    start: usize,
    quiet: bool,
    bar: Option<indicatif::ProgressBar>,
}

impl LogLines {
    fn new(start: usize, quiet: bool, max_iters: u64) -> Self {
        use std::io::IsTerminal;
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(max_iters);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} iterations  {msg}  ({elapsed})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_prefix(format!("start {start}"));
            b
        });
        LogLines { start, quiet, bar }
    }

    /// What the iteration's failed simulations said (the trial point, the
    /// finite-difference sides), unless quiet.
    fn failures(&self, kv: &KV) {
        if self.quiet {
            return;
        }
        for (key, what) in [
            ("failed", "trial point failed"),
            ("fd_failed", "finite-difference sides failed"),
        ] {
            if let Some(msg) = kv.get(key).and_then(|v| v.get_string()) {
                let line = format!("start {}   {what}: {msg}", self.start);
                match &self.bar {
                    Some(bar) => bar.println(line),
                    None => eprintln!("{line}"),
                }
            }
        }
    }
}

impl Observe<LmState> for LogLines {
    fn observe_iter(&mut self, state: &LmState, kv: &KV) -> std::result::Result<(), Error> {
        if let Some(bar) = &self.bar {
            bar.inc(1);
            bar.set_message(format!("cost {:.5e}", state.get_cost()));
            return Ok(());
        }
        if !self.quiet {
            let f = |k: &str| kv.get(k).and_then(|v| v.get_float()).unwrap_or(f64::NAN);
            let acc = kv
                .get("accepted")
                .and_then(|v| v.get_bool())
                .unwrap_or(false);
            eprintln!(
                "start {} iter {:>3}  cost {:.6e}  step {:.3e}  mu {:.3e}  {}",
                self.start,
                state.get_iter() + 1,
                state.get_cost(),
                f("step_norm"),
                f("mu"),
                if acc { "accepted" } else { "rejected" }
            );
        }
        self.failures(kv);
        Ok(())
    }

    fn observe_init(
        &mut self,
        _name: &str,
        _state: &LmState,
        kv: &KV,
    ) -> std::result::Result<(), Error> {
        self.failures(kv);
        Ok(())
    }

    fn observe_final(&mut self, _state: &LmState) -> std::result::Result<(), Error> {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
        Ok(())
    }
}

/// The cost ½‖r‖² for the derivative-free solvers, at the point clamped into the box; a
/// failed simulation costs +∞ (rejected, counted, never fatal). Bulk evaluations (the
/// particle swarm's) run on the fit's thread pool and come back in input order, so the
/// result does not depend on the thread count.
struct CostProblem(FitProblem);

impl CostFunction for CostProblem {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> std::result::Result<f64, Error> {
        let xc = clamp(&self.0.objective, x);
        Ok(match self.0.objective.residuals(&xc) {
            Ok(r) => 0.5 * r.iter().map(|v| v * v).sum::<f64>(),
            Err(_) => f64::INFINITY,
        })
    }

    fn bulk_cost<P>(&self, params: &[P]) -> std::result::Result<Vec<f64>, Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + Sync,
    {
        let all = || -> std::result::Result<Vec<f64>, Error> {
            params.par_iter().map(|x| self.cost(x.borrow())).collect()
        };
        match &self.0.pool {
            Some(pool) => pool.install(all),
            None => params.iter().map(|x| self.cost(x.borrow())).collect(),
        }
    }
}

fn clamp(obj: &Objective, x: &[f64]) -> Vec<f64> {
    obj.params
        .iter()
        .zip(x)
        .map(|(p, &v)| {
            let (lo, hi) = p.internal_bounds();
            v.clamp(lo, hi)
        })
        .collect()
}

/// Why a start stopped, in words: the solver's own reason, or argmin's text, which for
/// the iteration limit says that the fit did not converge.
fn reason(r: Option<&TerminationReason>) -> String {
    match r {
        Some(TerminationReason::SolverExit(s)) => s.clone(),
        Some(TerminationReason::MaxItersReached) => {
            "iteration limit reached (max_iters): not converged".into()
        }
        Some(other) => other.text().to_lowercase(),
        None => "not terminated".into(),
    }
}

#[allow(clippy::too_many_arguments)]
fn run_start(
    config: &FitConfig,
    probe: &Objective,
    opts: &RunOptions,
    start: usize,
    x0: Vec<f64>,
    max_evals: usize,
    pool: Option<Arc<rayon::ThreadPool>>,
) -> Result<StartResult> {
    // (every start runs against the data and curves the probe read, which the manifest
    // hashed; each counts its own runs)
    let objective = Arc::new(probe.for_start());
    let theta_start = objective.theta(&x0);
    let problem = FitProblem {
        objective: objective.clone(),
        pool,
        fd_step: config.fd_step,
    };
    let solver_kind = config.solver;
    match solver_kind {
        SolverKind::Lm => {
            let ck_path = opts.out.join(format!("checkpoint-{start}.json"));
            let mut solver = BoundedLm::new(None, config.ftol, config.xtol, max_evals);
            let mut x = x0;
            if opts.resume && ck_path.is_file() {
                let text = sim::table::read_text(&ck_path)
                    .map_err(|e| FitError::file(&ck_path, format!("cannot read: {e}")))?;
                let ck: CheckpointFile = serde_json::from_str(&text)
                    .map_err(|e| FitError::file(&ck_path, format!("not a checkpoint: {e}")))?;
                let n = objective.params.len();
                if ck.x.len() != n || ck.x.iter().any(|v| !v.is_finite()) {
                    return Err(FitError::file(
                        &ck_path,
                        format!(
                            "damaged checkpoint: x must be {n} finite numbers (one per parameter), got {:?}",
                            ck.x
                        ),
                    ));
                }
                for (p, theta) in objective.params.iter().zip(objective.theta(&ck.x)) {
                    if !(theta >= p.lower && theta <= p.upper) {
                        return Err(FitError::file(
                            &ck_path,
                            format!(
                                "damaged checkpoint: x puts {} at {theta:?}, outside its bounds [{:?}, {:?}]",
                                p.name, p.lower, p.upper
                            ),
                        ));
                    }
                }
                ck.solver
                    .check_restored(n)
                    .map_err(|m| FitError::file(&ck_path, format!("damaged checkpoint: {m}")))?;
                // the run's settings are the manifest's and the config's (checked by
                // resume_as_started and the file hashes), not the checkpoint's: an edited
                // ftol or budget there changed where the fit stopped without a word
                for (what, was, now) in [
                    ("ftol", json!(ck.solver.ftol), json!(solver.ftol)),
                    ("xtol", json!(ck.solver.xtol), json!(solver.xtol)),
                    (
                        "max_evals",
                        json!(ck.solver.max_evals),
                        json!(solver.max_evals),
                    ),
                ] {
                    if was != now {
                        return Err(FitError::file(
                            &ck_path,
                            format!(
                                "damaged checkpoint: its {what} {was} is not the run's {now} \
                                 (the config and manifest.json); start a new run"
                            ),
                        ));
                    }
                }
                solver = ck.solver;
                x = ck.x;
            }
            solver.deadline = opts.max_wall_s.map(|s| {
                std::time::Instant::now() + std::time::Duration::from_secs_f64(s.max(0.0))
            });
            let done = solver.trace.len() as u64;
            let finished = solver.stop.is_some() || done >= config.max_iters;
            let (solver, state) = if finished {
                // the checkpoint is of a start that had already stopped: its residuals
                // are simulated once more, which labels them by part (no evaluation has
                // run in this process) and checks them against the checkpoint's
                let r = solver.last().map(|c| c.0.clone()).unwrap_or_default();
                let again = objective.residuals(&x)?;
                if again != r {
                    return Err(FitError::file(
                        &ck_path,
                        "the checkpoint's residuals are not what its point simulates to: \
                         a damaged checkpoint, or the model or data changed; start a new run",
                    ));
                }
                let c = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
                let state = LmState::new().param(x).cost(c).residuals(r);
                (solver, state)
            } else {
                let res = Executor::new(problem, solver)
                    .configure(|s| s.param(x).max_iters(config.max_iters - done))
                    .add_observer(
                        LogLines::new(start, opts.quiet, config.max_iters - done),
                        ObserverMode::Always,
                    )
                    .checkpointing(JsonCheckpoint { path: ck_path })
                    .run()
                    .map_err(|e| match e.downcast::<sim::SimError>() {
                        // a checkpoint that cannot be written (a full disk) is the run's
                        // failure, named by its file, not a start's outcome
                        Ok(io @ sim::SimError::Io { .. }) => FitError::Sim(io),
                        Ok(other) => FitError::Solver(format!("start {start}: {other}")),
                        Err(e) => FitError::Solver(format!("start {start}: {e}")),
                    })?;
                (res.solver, res.state)
            };
            let (r, j) = solver
                .last()
                .cloned()
                .ok_or_else(|| FitError::Solver("no successful evaluation".into()))?;
            let x = state
                .get_param()
                .cloned()
                .ok_or_else(|| FitError::Solver("no final point".into()))?;
            let cost = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
            let termination = solver
                .stop
                .clone()
                .unwrap_or_else(|| reason(state.get_termination_reason()));
            Ok(StartResult {
                start,
                theta_start,
                theta: objective.theta(&x),
                x,
                cost_start: solver.cost_start.unwrap_or(f64::NAN),
                cost,
                iterations: solver.trace.len() as u64,
                evaluations: solver.counts.0,
                failures: solver.counts.1,
                termination,
                trace: solver.trace.clone(),
                parts: objective.residual_parts(r.len()),
                residuals: r,
                jacobian: Some(j),
            })
        }
        SolverKind::NelderMead => {
            let n = x0.len();
            let mut simplex = vec![x0.clone()];
            for k in 0..n {
                let mut v = x0.clone();
                v[k] += 0.5;
                simplex.push(clamp(&objective, &v));
            }
            let nm = NelderMead::new(simplex)
                .with_sd_tolerance(1e-6)
                .map_err(|e| FitError::Solver(e.to_string()))?;
            let cost_problem = CostProblem(problem);
            let cost_start = cost_problem
                .cost(&x0)
                .map_err(|e| FitError::Solver(e.to_string()))?;
            let nm = Budgeted::new(nm, objective.clone(), max_evals);
            let exec = Executor::new(cost_problem, nm)
                .configure(|s| s.max_iters(config.max_iters.max(max_evals as u64 / 2)));
            let res = run_within(exec, opts.max_wall_s, start)?;
            let best = res
                .state
                .get_best_param()
                .ok_or_else(|| FitError::Solver("Nelder-Mead returned no point".into()))?;
            let (iters, why) = (res.state.get_iter(), res.state.get_termination_reason());
            derivative_free_result(
                &objective,
                start,
                theta_start,
                best,
                cost_start,
                iters,
                why,
                res.solver.trace.clone(),
            )
        }
        SolverKind::ParticleSwarm => {
            // particle 0 at the start point, the others at Latin-hypercube points of the
            // internal box, velocities from the seeded generator (as argmin draws them)
            let bounds: Vec<(f64, f64)> = objective
                .params
                .iter()
                .map(|p| p.internal_bounds())
                .collect();
            let (lo, hi): (Vec<f64>, Vec<f64>) = bounds.iter().copied().unzip();
            let n_particles = config.particles;
            let seed = opts.seed ^ (start as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut positions = vec![x0.clone()];
            positions.extend(latin_hypercube(&bounds, n_particles - 1, seed));
            let span: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| h - l).collect();
            let neg: Vec<f64> = span.iter().map(|d| -d).collect();
            let cost_problem = CostProblem(problem);
            let costs = cost_problem
                .bulk_cost(&positions)
                .map_err(|e| FitError::Solver(e.to_string()))?;
            let cost_start = costs[0];
            let population: Vec<Particle<Vec<f64>, f64>> = positions
                .into_iter()
                .zip(costs)
                .map(|(x, c)| {
                    Particle::new(x, c, Vec::<f64>::rand_from_range(&neg, &span, &mut rng))
                })
                .collect();
            let pso = ParticleSwarm::new((lo, hi), n_particles).with_rng_generator(rng);
            // the iterations: the config's, or fewer if this start's budget has room for
            // fewer swarms after the first (it ignored max_iters, and ran one swarm past
            // a budget the first had used up)
            let budget_iters = (max_evals.saturating_sub(n_particles) / n_particles) as u64;
            let iters = budget_iters.min(config.max_iters);
            let pso = Budgeted::new(pso, objective.clone(), max_evals);
            let exec = Executor::new(cost_problem, pso)
                .configure(|s| s.population(population).max_iters(iters));
            let res = run_within(exec, opts.max_wall_s, start)?;
            // (stopped at an iteration count the budget set: say so, not max_iters)
            let budget_stop = TerminationReason::SolverExit(format!(
                "evaluation budget {max_evals} reached (no room for another swarm of \
                 {n_particles})"
            ));
            let best = res
                .state
                .get_best_param()
                .map(|p| p.position.clone())
                .ok_or_else(|| FitError::Solver("particle swarm returned no point".into()))?;
            let (iters, why) = (res.state.get_iter(), res.state.get_termination_reason());
            let why = match why {
                Some(TerminationReason::MaxItersReached) if budget_iters < config.max_iters => {
                    Some(&budget_stop)
                }
                other => other,
            };
            derivative_free_result(
                &objective,
                start,
                theta_start,
                &best,
                cost_start,
                iters,
                why,
                res.solver.trace.clone(),
            )
        }
    }
}

/// Runs an argmin executor of start `start`, stopped after `max_wall_s` if given.
fn run_within<O, S, I>(
    exec: Executor<O, S, I>,
    max_wall_s: Option<f64>,
    start: usize,
) -> Result<argmin::core::OptimizationResult<O, S, I>>
where
    S: argmin::core::Solver<O, I>,
    I: State,
{
    let exec = match max_wall_s {
        Some(s) => exec.timeout(std::time::Duration::from_secs_f64(s.max(0.0))),
        None => exec,
    };
    exec.run()
        .map_err(|e| FitError::Solver(format!("start {start}: {e}")))
}

/// The best point of a derivative-free solver's state (internal coordinates).
trait BestPoint {
    fn best_x(&self) -> Option<Vec<f64>>;
}

impl BestPoint for IterState<Vec<f64>, (), (), (), (), f64> {
    fn best_x(&self) -> Option<Vec<f64>> {
        self.get_best_param().cloned()
    }
}

impl BestPoint for PopulationState<argmin::solver::particleswarm::Particle<Vec<f64>, f64>, f64> {
    fn best_x(&self) -> Option<Vec<f64>> {
        self.get_best_param().map(|p| p.position.clone())
    }
}

/// A derivative-free argmin solver that stops once the start has used its evaluation
/// budget (argmin counts iterations, not simulator runs: Nelder–Mead ran 125
/// evaluations on a budget of 8), after the iteration that reaches it, and that records
/// a convergence trace row per iteration: the best cost and point so far, the runs
/// so far (step norm and μ are an LM's and are NaN here).
struct Budgeted<S> {
    inner: S,
    objective: Arc<Objective>,
    max_evals: usize,
    started: std::time::Instant,
    trace: Vec<TraceRow>,
}

impl<S> Budgeted<S> {
    fn new(inner: S, objective: Arc<Objective>, max_evals: usize) -> Self {
        Budgeted {
            inner,
            objective,
            max_evals,
            started: std::time::Instant::now(),
            trace: Vec::new(),
        }
    }
}

impl<O, I, S> Solver<O, I> for Budgeted<S>
where
    I: State<Float = f64> + BestPoint,
    S: Solver<O, I>,
{
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        state: I,
    ) -> std::result::Result<(I, Option<KV>), Error> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        state: I,
    ) -> std::result::Result<(I, Option<KV>), Error> {
        let (mut state, kv) = self.inner.next_iter(problem, state)?;
        // the executor updates the best point after the iteration; the row needs it now
        // (the update keeps the better of the two, so doing it twice changes nothing)
        state.update();
        let (evaluations, failures) = self.objective.counts();
        self.trace.push(TraceRow {
            iteration: state.get_iter() + 1,
            cost: state.get_best_cost(),
            step_norm: f64::NAN,
            mu: f64::NAN,
            accepted: true,
            evaluations,
            failures,
            wall_s: self.started.elapsed().as_secs_f64(),
            x: state.best_x().unwrap_or_default(),
            failed: Vec::new(),
        });
        Ok((state, kv))
    }

    fn terminate(&mut self, state: &I) -> TerminationStatus {
        let evaluations = self.objective.counts().0;
        if evaluations >= self.max_evals {
            return TerminationStatus::Terminated(TerminationReason::SolverExit(
                crate::lm::budget_reached(self.max_evals, evaluations),
            ));
        }
        self.inner.terminate(state)
    }
}

/// The start's result for a derivative-free solver: the residuals re-evaluated at its
/// best point (clamped into the box; not counted in its evaluations), no Jacobian, and
/// the solver's trace.
#[allow(clippy::too_many_arguments)]
fn derivative_free_result(
    objective: &Objective,
    start: usize,
    theta_start: Vec<f64>,
    best: &[f64],
    cost_start: f64,
    iterations: u64,
    why: Option<&TerminationReason>,
    trace: Vec<TraceRow>,
) -> Result<StartResult> {
    let x = clamp(objective, best);
    // (the solver's runs: the re-evaluation at its best point is not counted, as an LM's
    // Jacobian at the optimum is not; counted, a budget of 3 reported "4 evaluations"
    // beside "budget 3 reached after 3")
    let (evaluations, failures) = objective.counts();
    let r = objective.residuals(&x)?;
    Ok(StartResult {
        start,
        theta_start,
        theta: objective.theta(&x),
        x,
        cost_start,
        cost: 0.5 * r.iter().map(|v| v * v).sum::<f64>(),
        iterations,
        evaluations,
        failures,
        termination: reason(why),
        trace,
        parts: objective.residual_parts(r.len()),
        residuals: r,
        jacobian: None,
    })
}

/// Standard errors, intervals, correlations and poorly determined directions at the
/// optimum, from JᵀJ in internal coordinates (residuals are SD-normalised, so the
/// covariance is (JᵀJ)⁻¹; a pseudo-inverse drops directions with eigenvalue below
/// 1e-10 · the largest, which are then reported as unidentifiable).
pub fn identifiability(obj: &Objective, x: &[f64], j: &[Vec<f64>], r: &[f64]) -> Value {
    let n = x.len();
    let (a, _) = normal_equations(j, r, n);
    let a = DMatrix::from_row_slice(n, n, &a);
    let eig = SymmetricEigen::new(a);
    let lmax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let mut cov = DMatrix::<f64>::zeros(n, n);
    let mut weak = Vec::new();
    for k in 0..n {
        let l = eig.eigenvalues[k];
        let v = eig.eigenvectors.column(k);
        if l > 1e-10 * lmax && l > 0.0 {
            cov += (v * v.transpose()) / l;
        }
        // a direction is poorly determined if moving 1 unit along it changes the cost by
        // less than 1 (a 68 % change of χ²), i.e. eigenvalue below 1
        if l < 1.0 {
            let mut comp: Vec<(usize, f64)> = (0..n).map(|i| (i, v[i])).collect();
            comp.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
            weak.push(json!({
                "eigenvalue": l,
                "direction": comp.iter().take(3).filter(|c| c.1.abs() > 0.2)
                    .map(|(i, c)| json!({"parameter": obj.params[*i].name, "component": c}))
                    .collect::<Vec<_>>(),
            }));
        }
    }
    let se_x: Vec<f64> = (0..n).map(|i| cov[(i, i)].max(0.0).sqrt()).collect();
    let mut params = Vec::new();
    for (i, p) in obj.params.iter().enumerate() {
        let theta = p.to_external(x[i]);
        let se = p.dtheta_dx(x[i]).abs() * se_x[i];
        let (lo, hi) = (
            p.to_external(x[i] - 1.96 * se_x[i]),
            p.to_external(x[i] + 1.96 * se_x[i]),
        );
        let unidentified = se_x[i] == 0.0;
        let mut flags = Vec::new();
        // a column that is exactly zero carries no information at all: both trial
        // simulations of its finite difference failed, or no residual depends on it
        if j.iter().all(|row| row[i] == 0.0) {
            flags.push(
                "zero Jacobian column (both finite-difference simulations failed, \
                 or no residual depends on it)",
            );
        }
        if lo <= p.lower || hi >= p.upper {
            flags.push("interval reaches a bound");
        }
        if (theta - p.lower).abs() < 1e-9 * p.scale || (p.upper - theta).abs() < 1e-9 * p.scale {
            flags.push("at a bound");
        }
        if unidentified {
            flags.push("not identifiable (null direction of JᵀJ)");
        }
        if weak.iter().any(|w| {
            w["direction"]
                .as_array()
                .is_some_and(|d| d.iter().any(|c| c["parameter"] == p.name.as_str()))
        }) {
            flags.push("in a poorly determined direction");
        }
        // an unidentified parameter has no standard error (not 0): the data bound it
        // only by the box
        let (se, ci) = if unidentified {
            (Value::Null, json!([p.lower, p.upper]))
        } else {
            // (clipped to the box, which bounds the parameter whatever the data say: the
            // Gaussian interval of a log-transformed parameter that the data hardly
            // determine ran to 1e-133 and 1e138 MPa; the flag says it was clipped)
            (
                json!(se),
                json!([lo.min(hi).max(p.lower), lo.max(hi).min(p.upper)]),
            )
        };
        params.push(json!({
            "name": p.name, "unit": p.unit, "value": theta, "lower": p.lower, "upper": p.upper,
            "transform": p.transform, "standard_error": se, "ci95": ci, "flags": flags,
        }));
    }
    let corr: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|k| {
                    let d = se_x[i] * se_x[k];
                    if d > 0.0 { cov[(i, k)] / d } else { f64::NAN }
                })
                .collect()
        })
        .collect();
    json!({
        "parameters": params,
        "correlation": corr,
        "jtj_eigenvalues": eig.eigenvalues.iter().collect::<Vec<_>>(),
        "poorly_determined_directions": weak,
        "covariance": "inverse of JᵀJ in internal coordinates (residuals normalised by the data SD); intervals are x ± 1.96 se mapped through the transform",
    })
}

fn trace_csv(obj: &Objective, starts: &[StartResult]) -> String {
    let mut header: Vec<String> = [
        "start",
        "iteration",
        "cost",
        "step_norm",
        "trust_radius",
        "mu",
        "accepted",
        "evaluations",
        "failures",
        "wall_s",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    // the parameter values after each iteration, in their own units
    header.extend(obj.params.iter().map(|p| format!("theta.{}", p.name)));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut w = sim::table::CsvText::new(
        &[
            "fit convergence trace: cost = ½‖r‖², step norm and mu in internal coordinates (trust radius ~ 1/sqrt(mu)); theta.<name> = the parameter after the iteration",
            "an empty cell has no finite value: the best cost while every point tried so far failed, or a step norm and mu a direct-search solver does not have",
        ],
        &header,
    );
    // (non-finite values as empty cells, as every table of a run: the report refuses an
    // explicit NaN or inf as damage)
    let sci = |x: f64, digits: usize| {
        if x.is_finite() {
            format!("{x:.digits$e}")
        } else {
            String::new()
        }
    };
    for s in starts {
        for t in &s.trace {
            w.row(
                &[
                    s.start.to_string(),
                    t.iteration.to_string(),
                    sci(t.cost, 9),
                    sci(t.step_norm, 6),
                    sci(1.0 / t.mu.sqrt(), 6),
                    sci(t.mu, 6),
                    t.accepted.to_string(),
                    t.evaluations.to_string(),
                    t.failures.to_string(),
                    format!("{:.3}", t.wall_s),
                ]
                .into_iter()
                .chain(obj.theta(&t.x).iter().map(|v| format!("{v:.9e}")))
                .collect::<Vec<_>>(),
            );
        }
    }
    w.into_string()
}

/// The files each fitted experiment read (its own file, and its data file with the
/// status of the data the objective holds; the experiment file has none).
fn data_files(obj: &Objective) -> Vec<(PathBuf, Option<String>)> {
    // every experiment file, the coupling part's included (it was not hashed, so a
    // resume did not notice it changed), then each fitted experiment's data file
    let experiments = obj
        .experiment_defs()
        .into_iter()
        .map(|d| (d.path.clone(), None));
    let data = obj.experiments().into_iter().filter_map(|(d, data)| {
        d.data_path()
            .map(|p| (p, data.status().map(str::to_string)))
    });
    experiments.chain(data).collect()
}

fn write_json(path: &Path, v: &Value) -> Result<()> {
    let text = serde_json::to_string_pretty(v)
        .map_err(|e| FitError::file(path, format!("cannot serialise: {e}")))?;
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// The fit: what `fit` writes, returned for the caller.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The best start.
    pub best: StartResult,
    /// All starts.
    pub starts: Vec<StartResult>,
    /// `result.json` content.
    pub result: Value,
}

/// The file name of the run folder's copy of the force–length curves the fit read,
/// which the fitted `model.toml` names.
pub const CURVES_COPY: &str = "force_length.csv";

/// The distinct statuses of a fit's data files, joined by `/` (`no` without data).
fn fitted_data_status(probe: &Objective) -> String {
    let files = data_files(probe);
    let status = sim::provenance::join_distinct(files.iter().filter_map(|(_, s)| s.as_deref()));
    if status.is_empty() {
        "no".into()
    } else {
        status
    }
}

/// What a fit was fitted against: each data file with its status, and the force–length
/// curves with theirs (for the headers of `model.toml` and `residuals.csv`).
fn fitted_against(probe: &Objective) -> String {
    let mut parts: Vec<String> = data_files(probe)
        .into_iter()
        .filter_map(|(p, s)| {
            s.map(|s| format!("{} ({s})", sim::provenance::absolute(&p).display()))
        })
        .collect();
    if parts.is_empty() {
        parts.push(
            "no data file (the target's reference values are in its config and the model)".into(),
        );
    }
    if let Some(c) = probe.curves_source() {
        parts.push(format!(
            "force-length curves {} ({})",
            sim::provenance::absolute(&c.path).display(),
            c.status
        ));
    }
    let mut text = parts.join("; ");
    if text.contains("MODELLED") {
        text.push_str(
            "; MODELLED inputs are stand-ins from stated formulas or a published model, not \
             measurements, so the fitted values show the machinery working, not facts about eyes",
        );
    }
    text
}

/// The header of a run's `model.toml`: which fit wrote it, from which base model,
/// against which data (with their status), and each fitted parameter's value with its
/// start value.
fn fitted_model_header(probe: &Objective, x: &[f64], target: &str) -> String {
    let mut text = format!(
        "FITTED model, written by `fit --target {target}` ({}): the base model {}\n\
         with the config's model overrides and these fitted values (start value in brackets);\n\
         every other number is the base model's. A fitted field's `source` is FITTED (the\n\
         base model's source after `base:`).\n\
         Fitted against: {}\n\
         force_model.curves_file names {CURVES_COPY} beside this file: the text of the\n\
         curves file the fit read, {}, copied, so that this folder holds\n\
         the whole fitted model; a copy of this file alone elsewhere must name the curves\n\
         again from there.",
        env!("CARGO_PKG_VERSION"),
        sim::provenance::absolute(&probe.base.path).display(),
        fitted_against(probe),
        // (absolute: relative to where the fit was started, it named the wrong file)
        sim::provenance::absolute(&probe.base.curves_path()).display()
    );
    for (p, v) in probe.params.iter().zip(probe.theta(x)) {
        text.push_str(&format!(
            "\n  {} = {v:.9e} {} [{}]",
            p.name, p.unit, p.default
        ));
    }
    // (every line a comment, whatever the base model's path holds)
    sim::table::comment(&text)
}

/// Runs a fit into `opts.out`.
///
/// # Errors
/// [`FitError`] for a bad config, unreadable data, or no successful evaluation at any
/// start. What a failed run wrote is removed again: the run directory if the run created
/// it, else the files and folders it added to the existing one (for a resumed run, to
/// the directory as the resume found it), so that a failed run leaves no manifest or
/// checkpoint that looks like a run;
/// except that a run that fails once it has written checkpoints (a full disk at the
/// final writes, a failure at the optimum) keeps its manifest and checkpoints, removes
/// the rest, and says so with [`FitError::Resumable`]: `--resume` goes on from them.
/// Every result file is written atomically, so none is left half-written either way.
pub fn run(opts: &RunOptions) -> Result<FitOutcome> {
    // the paths the directory held before, at any depth (None: no directory): a failed
    // run removes only what it added (a resumed run's manifest and checkpoints were
    // there, and stay)
    let before = opts.out.is_dir().then(|| tree(&opts.out));
    // (the folders making the run directory creates, its new parents too)
    let made = sim::provenance::first_missing(&opts.out);
    // the manifest a resume found: a resume that fails with nothing to resume from puts
    // it back (its own, written when the starts began, said it had resumed)
    let manifest_path = opts.out.join("manifest.json");
    let found_manifest = if opts.resume {
        std::fs::read(&manifest_path).ok()
    } else {
        None
    };
    let mut fitting = false;
    let error = match run_in(opts, &mut fitting) {
        Ok(outcome) => return Ok(outcome),
        Err(e) => e,
    };
    // resumable: the manifest and a checkpoint this run wrote (a new run's checkpoints
    // are those the directory did not hold before; a resumed run updates its own)
    // (not when the failure is a checkpoint's: a damaged one, refused by --resume)
    let checkpoint_failed =
        matches!(&error, FitError::File { path, .. } if is_checkpoint(&opts.out, path));
    let resumable = fitting
        && !checkpoint_failed
        && opts.out.join("manifest.json").is_file()
        && tree(&opts.out).iter().any(|p| {
            is_checkpoint(&opts.out, p)
                && (opts.resume || before.as_ref().is_none_or(|b| !b.contains(p)))
        });
    let keep = |p: &Path| {
        resumable && (p == opts.out.join("manifest.json") || is_checkpoint(&opts.out, p))
    };
    // (a resumed run that failed at its final writes left the model, trace and predicted
    // curves it had written: a directory holds a whole run's results or none)
    match &before {
        // a directory this run made, with nothing to resume: removed whole, with the
        // parents it made (`--out new/deeper/run` left `new/deeper`)
        None if !resumable && !opts.resume => {
            let _ = std::fs::remove_dir_all(made.as_deref().unwrap_or(&opts.out));
        }
        None => remove_added(&opts.out, &Default::default(), keep),
        Some(before) => remove_added(&opts.out, before, keep),
    }
    if let Some(bytes) = found_manifest.filter(|_| !resumable) {
        let _ = write_atomic(&manifest_path, &bytes);
    }
    Err(if resumable {
        FitError::Resumable {
            dir: opts.out.clone(),
            source: Box::new(error),
        }
    } else {
        error
    })
}

/// Whether `path` is a start's checkpoint in the run directory `dir`
/// (`checkpoint-<start>.json`, which `--resume` reads).
fn is_checkpoint(dir: &Path, path: &Path) -> bool {
    path.parent() == Some(dir)
        && path.is_file()
        && path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("checkpoint-"))
            .and_then(|n| n.strip_suffix(".json"))
            .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
}

/// Removes what is under `dir` now and not in `before` (its [`tree`] then), deepest
/// first, so that a folder made since is empty when it is reached; a folder that was
/// there keeps what it held, and so does a path `keep` accepts (a folder that holds one
/// stays too: it is not empty).
fn remove_added(
    dir: &Path,
    before: &std::collections::BTreeSet<PathBuf>,
    keep: impl Fn(&Path) -> bool,
) {
    for path in tree(dir).iter().rev() {
        if !before.contains(path) && !keep(path) {
            let _ = if path.is_dir() {
                std::fs::remove_dir(path)
            } else {
                std::fs::remove_file(path)
            };
        }
    }
}

/// Every path under `dir` (not following links), sorted: a folder before what it holds.
fn tree(dir: &Path) -> std::collections::BTreeSet<PathBuf> {
    let mut paths = std::collections::BTreeSet::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let path = e.path();
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                pending.push(path.clone());
            }
            paths.insert(path);
        }
    }
    paths
}

/// Refuses a run whose first iterations alone would spend far more than the evaluation
/// budget (all starts together): every start makes at least one iteration, and a
/// particle swarm's first iteration evaluates every particle. Checked before anything
/// is written or allocated for them.
fn check_budget(config: &FitConfig, opts: &RunOptions) -> Result<()> {
    let max_evals = config.max_evals;
    if opts.starts > max_evals {
        return Err(FitError::Option {
            option: "--starts".into(),
            message: format!(
                "{} starts need at least as many evaluations, but the budget (max_evals) \
                 is {max_evals}",
                opts.starts
            ),
        });
    }
    let swarm = config.solver == SolverKind::ParticleSwarm;
    if swarm && config.particles.saturating_mul(opts.starts) > max_evals {
        return Err(FitError::Config {
            field: "particles".into(),
            message: format!(
                "{} particles (the config's `particles`, default 12) × {} start(s) \
                 evaluations in the first iteration exceed the budget of {max_evals} ({})",
                config.particles,
                opts.starts,
                if opts.max_evals.is_some() {
                    "--max-evals"
                } else {
                    "the config's max_evals"
                }
            ),
        }
        .in_config(&opts.config));
    }
    Ok(())
}

/// Refuses a finite-difference step that does not fit the parameters' boxes: at half a
/// box's width in internal coordinates or more, a central difference no longer fits
/// inside the bounds on either side and the Jacobian column is empty (the fit then
/// "converged" at its start); below 10⁻⁸ of it, the difference is rounding.
fn check_fd_step(config: &FitConfig, probe: &Objective) -> Result<()> {
    for (i, p) in probe.params.iter().enumerate() {
        let (lo, hi) = p.internal_bounds();
        let width = hi - lo;
        let h = config.fd_step;
        if !(h < 0.5 * width && h >= 1e-8 * width) {
            return Err(FitError::Config {
                field: "fd_step".into(),
                message: format!(
                    "{h:e} against parameter[{i}] ({})'s box of width {width:e} in internal \
                     coordinates (bounds / scale): expected between 1e-8 and 0.5 of it; \
                     change fd_step or the parameter's scale",
                    p.name
                ),
            });
        }
    }
    Ok(())
}

/// A resumed run goes on as it started: the solver and budget its manifest records
/// unless they are given, and the starts and seed (which `fit` takes from the manifest
/// unless given) the same. A different one is refused: `--max-evals 40` on a run of 1
/// said the budget was reached and recorded 40; another solver or more starts re-fitted
/// from scratch into the run's directory.
fn resume_as_started(
    config: &mut FitConfig,
    opts: &RunOptions,
    old: &Value,
    manifest_path: &Path,
) -> Result<()> {
    let recorded = |key: &str| -> Result<&Value> {
        match &old[key] {
            Value::Null => Err(FitError::file(
                manifest_path,
                format!("no `{key}` recorded"),
            )),
            v => Ok(v),
        }
    };
    let was_solver: SolverKind = serde_json::from_value(recorded("solver")?.clone())
        .map_err(|e| FitError::file(manifest_path, format!("`solver`: {e}")))?;
    let was_evals = recorded("max_evals")?.as_u64().map(|v| v as usize);
    if opts.solver.is_none() {
        config.solver = was_solver;
    }
    if opts.max_evals.is_none()
        && let Some(m) = was_evals
    {
        config.max_evals = m;
    }
    let now = [
        ("--solver", json!(config.solver)),
        ("--max-evals", json!(config.max_evals)),
        ("--starts", json!(opts.starts)),
        ("--seed", json!(opts.seed)),
    ];
    for ((option, now), key) in now.iter().zip(["solver", "max_evals", "starts", "seed"]) {
        let was = recorded(key)?;
        if was != now {
            return Err(FitError::Option {
                option: (*option).into(),
                message: format!(
                    "{now} differs from the run's {was} ({}): --resume continues a run as it \
                     started; leave the option out, or start a new run",
                    manifest_path.display()
                ),
            });
        }
    }
    Ok(())
}

/// The absolute path an older manifest's file key names. Runs since 2026-12-25 record
/// absolute keys; earlier ones recorded each file as given where the run started: the
/// config as given (`config`), and the files it names as its folder as given joined with
/// their paths from it. Those are placed beside `config`, the config this resume reads
/// (the same text, checked), as the config places them now; a key under no such folder
/// is read from the working directory, as before.
fn recorded_file(key: &str, old: &Value, config: &Path) -> PathBuf {
    let path = Path::new(key);
    if path.is_absolute() {
        return sim::provenance::absolute(path);
    }
    let placed = old["config"].as_str().and_then(|given| {
        let given = Path::new(given);
        if path == given {
            return Some(config.to_path_buf());
        }
        let rest = path.strip_prefix(given.parent()?).ok()?;
        Some(config.parent()?.join(rest))
    });
    sim::provenance::absolute(&placed.unwrap_or_else(|| path.to_path_buf()))
}

/// A resumed fit goes on against the files it started with: a model, curves, experiment
/// or data file that changed since, or one it did not read (another config's data), would
/// be fitted from the middle of another fit. `hashes` are this session's, by absolute
/// path; the old manifest's keys are placed by [`recorded_file`] beside `config`, the
/// config this resume reads. A recorded file that no path of this session's matches is
/// one moved if a file of this session's has its hash (each recorded file vouches for
/// one). The curves file (`curves_key`) is not required to be listed by a manifest
/// without `curves_status` (written before 2026-12-24; those before 2026-12-22 did not
/// list the curves file).
fn check_same_files(
    old: &Value,
    hashes: &serde_json::Map<String, Value>,
    curves_key: &str,
    config: &Path,
) -> Result<()> {
    let recorded: Vec<(PathBuf, &Value)> = old["file_hashes"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(k, h)| (recorded_file(k, old, config), h))
        .collect();
    let listed = |path: &str| recorded.iter().position(|(p, _)| p == Path::new(path));
    // the recorded files no path of this session's names: moved ones, by their hash
    let mut unmatched: Vec<usize> = (0..recorded.len())
        .filter(|&i| !hashes.keys().any(|k| listed(k) == Some(i)))
        .collect();
    for (path, hash) in hashes {
        let problem = match listed(path) {
            Some(i) if recorded[i].1 != hash => {
                "changed since the run started (its hash in manifest.json differs)"
            }
            Some(_) => continue,
            None => match unmatched.iter().position(|&i| recorded[i].1 == hash) {
                Some(j) => {
                    unmatched.remove(j);
                    continue;
                }
                None if path == curves_key && old.get("curves_status").is_none() => continue,
                None => {
                    "changed since the run started, or not a file it started with \
                     (manifest.json lists no file at this path, nor one of this content \
                     elsewhere)"
                }
            },
        };
        return Err(FitError::file(
            Path::new(path),
            format!("{problem}; start a new run"),
        ));
    }
    Ok(())
}

/// Runs the fit; `fitting` is set once the manifest is written and the starts begin
/// (from then on the checkpoints in the run directory are this run's).
fn run_in(opts: &RunOptions, fitting: &mut bool) -> Result<FitOutcome> {
    // a new fit goes to a directory that holds no other run, nor another fit (which
    // --resume continues): its checkpoints and tables would mix with the old ones
    if !opts.resume
        && let Some(held) = sim::provenance::run_dir(&opts.out)
    {
        let hint = if matches!(held, sim::provenance::RunDir::Fit { .. }) {
            " (or continue it with --resume)"
        } else {
            ""
        };
        return Err(FitError::file(
            &opts.out,
            format!("--out holds {held}: choose another directory or remove it{hint}"),
        ));
    }
    if !opts.resume
        && let Some(problem) = sim::provenance::other_files(&opts.out)
    {
        return Err(FitError::file(&opts.out, format!("--out: {problem}")));
    }
    let mut config = FitConfig::load(&opts.config)?;
    // (the config's own solver, before --solver or the resumed run's replaces it)
    let configured_solver = config.solver;
    if let Some(m) = opts.max_evals {
        config.max_evals = m;
    }
    if let Some(s) = opts.solver {
        config.solver = s;
    }
    let config_hash = file_hash(&opts.config)?;
    let manifest_path = opts.out.join("manifest.json");
    let old_manifest = if opts.resume {
        let text = sim::table::read_text(&manifest_path)
            .map_err(|e| FitError::file(&manifest_path, format!("nothing to resume: {e}")))?;
        let old: Value = serde_json::from_str(&text)
            .map_err(|e| FitError::file(&manifest_path, e.to_string()))?;
        if old["config_hash"] != config_hash.as_str() {
            // (another config given with --config is not a changed one: it said so)
            let started = old["config"].as_str().unwrap_or("?");
            let same_file = match (opts.config.canonicalize(), old["config_absolute"].as_str()) {
                (Ok(now), Some(then)) => now == Path::new(then),
                _ => Path::new(started) == opts.config.as_path(),
            };
            return Err(FitError::file(
                &opts.config,
                if same_file {
                    "the config changed since the run started; start a new run".to_string()
                } else {
                    format!(
                        "not the config the run started with ({started}, by its manifest): \
                         resume without --config, or start a new run"
                    )
                },
            ));
        }
        resume_as_started(&mut config, opts, &old, &manifest_path)?;
        Some(old)
    } else {
        None
    };
    // a setting the solver that runs does not use is refused; the config's settings of
    // its own solver, which --solver replaced, are said and recorded
    let settings_not_used = config
        .check_solver_settings(configured_solver)
        .map_err(|e| e.in_config(&opts.config))?;
    if !settings_not_used.is_empty() {
        eprintln!(
            "fit: note: {} of {} not used: settings of the config's solver, {}, where this \
             run's is {} ({})",
            settings_not_used.join(", "),
            opts.config.display(),
            configured_solver.as_str(),
            config.solver.as_str(),
            if opts.resume {
                "the resumed run's"
            } else {
                "--solver"
            }
        );
    }
    check_budget(&config, opts)?;
    sim::provenance::prepare_out_dir(&opts.out)?;
    let probe = Objective::new(&config)?;
    check_fd_step(&config, &probe).map_err(|e| e.in_config(&opts.config))?;
    // (every file by its absolute path, so that the record names the same files
    // wherever it is read and a resume from another working directory compares them)
    let key = |p: &Path| sim::provenance::absolute(p).display().to_string();
    let mut hashes = serde_json::Map::new();
    hashes.insert(key(&opts.config), json!(config_hash.clone()));
    let model_path = config.resolve(&config.model);
    hashes.insert(key(&model_path), json!(file_hash(&model_path)?));
    // the force-length curves file the model names (read once, by the probe)
    let curves_path = probe.base.curves_path();
    let curves_key = key(&curves_path);
    hashes.insert(curves_key.clone(), json!(file_hash(&curves_path)?));
    let mut status = serde_json::Map::new();
    for (p, s) in data_files(&probe) {
        hashes.insert(key(&p), json!(file_hash(&p)?));
        if let Some(s) = s {
            status.insert(key(&p), json!(s));
        }
    }
    if let Some(old) = &old_manifest {
        check_same_files(old, &hashes, &curves_key, &opts.config)?;
    }
    // a resumed run keeps the command line that started it and adds its own to the
    // resumes' (it replaced the first, so the record of how the run started was lost)
    let (command_line, resumes) = match &old_manifest {
        Some(old) => {
            let mut resumes = old["resumes"].as_array().cloned().unwrap_or_default();
            resumes.push(json!(opts.command_line));
            (old["command_line"].clone(), resumes)
        }
        None => (json!(opts.command_line), Vec::new()),
    };
    let manifest = json!({
        "command_line": command_line,
        "resumes": resumes,
        // (as given when the run started: a resume keeps it, whatever --config said)
        "config": old_manifest.as_ref().map_or_else(
            || json!(opts.config.display().to_string()),
            |old| old["config"].clone()
        ),
        // (the config by absolute path with its links kept, which a resume without
        // --config reads from any working directory: the files the config names are
        // beside it as given, not beside a link's target)
        "config_path": std::path::absolute(&opts.config)
            .unwrap_or_else(|_| opts.config.clone())
            .display()
            .to_string(),
        // (canonical: where the config and so the default datasets/ were, links
        // resolved, wherever the run was started; `config` is as given at the start)
        "config_absolute": sim::provenance::absolute(&opts.config).display().to_string(),
        "config_hash": config_hash,
        "config_text": config.text,
        "model_overrides": config.model_overrides,
        "target": config.target.as_str(),
        "solver": config.solver,
        "settings_not_used": settings_not_used,
        "file_hashes": hashes,
        "data_status": status,
        "curves_status": probe.curves_source().map_or("none", |c| c.status.as_str()),
        "code_version": env!("CARGO_PKG_VERSION"),
        "threads": opts.threads,
        "starts": opts.starts,
        "seed": opts.seed,
        "max_evals": config.max_evals,
        "max_wall_s": opts.max_wall_s,
    });
    write_json(&manifest_path, &manifest)?;
    *fitting = true;

    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads.max(1))
            .build()
            .map_err(|e| FitError::Solver(format!("thread pool: {e}")))?,
    );
    let bounds: Vec<(f64, f64)> = probe.params.iter().map(|p| p.internal_bounds()).collect();
    let mut x_starts = vec![probe.x0()];
    if opts.starts > 1 {
        x_starts.extend(latin_hypercube(&bounds, opts.starts - 1, opts.seed));
    }
    let per_start = (config.max_evals / x_starts.len()).max(1);
    let starts: Vec<Result<StartResult>> = if x_starts.len() > 1 {
        pool.install(|| {
            x_starts
                .par_iter()
                .enumerate()
                .map(|(k, x)| run_start(&config, &probe, opts, k, x.clone(), per_start, None))
                .collect()
        })
    } else {
        vec![run_start(
            &config,
            &probe,
            opts,
            0,
            x_starts[0].clone(),
            per_start,
            Some(pool.clone()),
        )]
    };
    let mut ok = Vec::new();
    let mut errors = Vec::new();
    for s in starts {
        match s {
            Ok(s) => ok.push(s),
            // a file that cannot be read or written (a damaged checkpoint, a full disk)
            // is the run's failure, not a start's outcome: it was reported as "no start
            // had a successful evaluation", or dropped when another start succeeded
            Err(e @ (FitError::File { .. } | FitError::Sim(sim::SimError::Io { .. }))) => {
                return Err(e);
            }
            Err(e) => errors.push(e.to_string()),
        }
    }
    let best = ok
        .iter()
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .cloned()
        .ok_or_else(|| {
            FitError::Solver(format!(
                "no start had a successful evaluation: {}",
                errors.join("; ")
            ))
        })?;
    // the derivative-free solvers get one finite-difference Jacobian at their optimum,
    // so every solver reports standard errors and correlations the same way
    let jacobian = match &best.jacobian {
        Some(j) => j.clone(),
        None => FitProblem {
            objective: Arc::new(probe.for_start()),
            pool: Some(pool.clone()),
            fd_step: config.fd_step,
        }
        .jacobian(&best.x, &best.residuals)
        .map(|(j, _)| j)
        .map_err(|e| FitError::Solver(format!("Jacobian at the optimum: {e}")))?,
    };
    let mut ident = identifiability(&probe, &best.x, &jacobian, &best.residuals);
    ident["jacobian"] = json!(if best.jacobian.is_some() {
        "the solver's last finite-difference Jacobian"
    } else {
        "one finite-difference Jacobian at the optimum, after the solver (2 evaluations per parameter, not counted in `evaluations`)"
    });

    // predicted curves at the optimum
    // (simulated on the fitted model: its metrics say so, with θ and the model overrides)
    let mut spec = probe.spec_at(&best.x)?;
    crate::params::mark_fitted(
        &probe.params,
        &mut spec,
        &format!(
            "`fit --target {}` against {} data",
            config.target.as_str(),
            fitted_data_status(&probe)
        ),
    );
    // the curves the fit read, beside the model that names them (the run folder holds
    // the whole fitted model, whatever becomes of the original file)
    let curves_copy = opts.out.join(CURVES_COPY);
    write_atomic(&curves_copy, probe.curves_text().as_bytes())?;
    spec.force_model.curves_file = curves_copy
        .canonicalize()
        .map_err(sim::SimError::io(&curves_copy))?
        .to_string_lossy()
        .into_owned();
    let model_path = opts.out.join("model.toml");
    let header = fitted_model_header(&probe, &best.x, config.target.as_str());
    write_atomic(
        &model_path,
        spec.to_file_text(&model_path, &header)?.as_bytes(),
    )?;
    let fitted = probe.model_at(&best.x)?;
    let mut annotations = serde_json::Map::new();
    annotations.insert(
        "fitted_parameters".into(),
        Value::Object(
            probe
                .params
                .iter()
                .zip(probe.theta(&best.x))
                .map(|(p, v)| (p.name.clone(), json!(v)))
                .collect(),
        ),
    );
    annotations.insert("model_overrides".into(), json!(config.model_overrides));
    for (def, data) in probe.experiments() {
        let model = fitted.clone().with_time_step(def.dt_s)?;
        let t0 = std::time::Instant::now();
        let output = sim::experiment::runner::run_with_data(&model, def, data)?;
        sim::experiment::runner::write_annotated(
            &opts.out.join("predicted").join(&def.name),
            def,
            &output,
            t0.elapsed().as_secs_f64(),
            &annotations,
            // (the runs are of the fitted model, not the experiment's own: their metrics
            // and tables name it, with its FITTED fields)
            Some(&model_path),
        )?;
    }
    write_atomic(
        &opts.out.join("trace.csv"),
        trace_csv(&probe, &ok).as_bytes(),
    )?;
    let mut res = sim::table::CsvText::new(
        &[
            "residuals r_i of the best start at the optimum (normalised: by the data SD, or by the stated scales)",
            &format!("fitted against: {}", fitted_against(&probe)),
        ],
        &["index", "part", "residual"],
    );
    for (i, (r, part)) in best.residuals.iter().zip(&best.parts).enumerate() {
        res.row(&[i.to_string(), part.clone(), format!("{r:.9e}")]);
    }
    write_atomic(
        &opts.out.join("residuals.csv"),
        res.into_string().as_bytes(),
    )?;
    let result = json!({
        "target": config.target.as_str(),
        "parameters": ident["parameters"],
        "correlation": ident["correlation"],
        "identifiability": ident,
        "cost_start": best.cost_start,
        "cost": best.cost,
        "residual_count": best.residuals.len(),
        // χ²/(n − p): none without degrees of freedom (it divided by max(n − p, 1))
        "degrees_of_freedom": best.residuals.len() as i64 - best.x.len() as i64,
        "reduced_chi2": (best.residuals.len() > best.x.len())
            .then(|| 2.0 * best.cost / (best.residuals.len() - best.x.len()) as f64),
        "evaluations": ok.iter().map(|s| s.evaluations).sum::<usize>(),
        "failed_evaluations": ok.iter().map(|s| s.failures).sum::<usize>(),
        "iterations": best.iterations,
        "termination": best.termination,
        "best_start": best.start,
        "starts": ok,
        "failed_starts": errors,
        "data_status": manifest["data_status"],
        // what `predicted/` holds, one folder each (none for the coupling target)
        "predicted_experiments": probe.experiments().iter().map(|(d, _)| d.name.clone()).collect::<Vec<_>>(),
    });
    write_json(&opts.out.join("result.json"), &result)?;
    Ok(FitOutcome {
        best,
        starts: ok,
        result,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A failed fit into a directory that was there removes what it added at any depth
    /// (a `predicted/` folder that existed kept the run's stretch.csv and metrics.json,
    /// which made it look like a complete experiment run) and nothing else.
    #[test]
    fn remove_added_leaves_what_was_there() {
        let dir = std::env::temp_dir().join(format!("fit-remove-added-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("predicted/old")).unwrap();
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        std::fs::write(dir.join("predicted/old/a.csv"), "mine").unwrap();
        let before = tree(&dir);
        std::fs::create_dir_all(dir.join("predicted/pursuit/deep")).unwrap();
        for f in [
            "manifest.json",
            "predicted/metrics.json",
            "predicted/pursuit/stretch.csv",
            "predicted/pursuit/deep/x",
            "predicted/old/b.csv",
        ] {
            std::fs::write(dir.join(f), "run").unwrap();
        }
        remove_added(&dir, &before, |_| false);
        assert_eq!(tree(&dir), before);
        assert_eq!(before.len(), 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
