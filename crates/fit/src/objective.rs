//! The objective: θ → residuals r(θ), the simulator as a black box (DESIGN §7).
//!
//! - pursuit: (S_s − mean) / sd at every frame after the reference and every segment
//!   ([`sim::experiment::pursuit::PursuitResult::residuals`]);
//! - saccade: for each saccade, run 2's horizontal position and velocity errors over the
//!   metric window, divided by `saccade.position_scale_deg` and
//!   `saccade.velocity_scale_deg_s`, one sample every `saccade.sample_interval_s` (the
//!   desired traces have no SD, so these scales are the stated normalisation);
//! - coupling: (ratio − target) / tolerance, ratio = the IO's anteroposterior (y) shift
//!   at the coupling strand's IO end divided by the IR insertion's y travel between the
//!   two vertical fixations;
//! - all: the concatenation, each part multiplied by √weight.
//!
//! The cost is ½‖r‖². A failed simulation is an `Err` naming the part; the optimiser
//! treats it as a rejected trial point and counts it.

use std::sync::atomic::{AtomicUsize, Ordering};

use sim::curves::ForceLengthCurves;
use sim::experiment::runner::ExperimentData;
use sim::experiment::{ExperimentDef, ExperimentKind, pursuit, saccade};
use sim::fixation::{Fixation, fixate};
use sim::model::{Model, Role};
use sim::spec::{ModelSpec, MuscleName};
use sim::state::State;
use sim::workspace::Workspace;

use crate::config::{FitConfig, Target};
use crate::error::{FitError, Result};
use crate::params::{Param, apply};

/// One part of the objective.
#[derive(Debug, Clone)]
enum Part {
    Pursuit(ExperimentDef),
    Saccade(ExperimentDef),
    Coupling(ExperimentDef),
}

impl Part {
    /// The experiment the part runs (the coupling fixations' is the maps experiment).
    fn def(&self) -> &ExperimentDef {
        match self {
            Part::Pursuit(d) | Part::Saccade(d) | Part::Coupling(d) => d,
        }
    }
}

/// How many samples (one per step of `def`) apart the saccade residuals are:
/// `interval_s` / dt, which must be a whole number of at least 1.
///
/// # Errors
/// [`FitError::Config`] naming `saccade.sample_interval_s` and the experiment otherwise.
/// Fewest residual samples of a saccade's metric window the fit may use.
pub const MIN_SACCADE_SAMPLES: usize = 10;

fn sample_stride(interval_s: f64, def: &ExperimentDef) -> Result<usize> {
    // at least MIN_SACCADE_SAMPLES samples in the metric window (1e300 s was taken, and
    // the saccade fitted to about one sample)
    if let ExperimentKind::Saccade(s) = &def.experiment {
        let window_s = (s.metric_window_ms[1] - s.metric_window_ms[0]) * 1e-3;
        if interval_s > window_s / MIN_SACCADE_SAMPLES as f64 {
            return Err(FitError::Config {
                field: "saccade.sample_interval_s".into(),
                message: format!(
                    "{interval_s:?} s leaves fewer than {MIN_SACCADE_SAMPLES} samples in {}'s \
                     {} ms metric window",
                    def.name,
                    window_s * 1e3
                ),
            });
        }
    }
    let k = interval_s / def.dt_s;
    if k.is_finite() && k.round() >= 1.0 && (k - k.round()).abs() <= 1e-9 * k {
        Ok(k.round() as usize)
    } else {
        Err(FitError::Config {
            field: "saccade.sample_interval_s".into(),
            message: format!(
                "{interval_s:?} s is not a whole multiple of {}'s time step {:?} s",
                def.name, def.dt_s
            ),
        })
    }
}

/// The objective of one fit.
#[derive(Debug)]
pub struct Objective {
    /// The parameters, in θ order.
    pub params: Vec<Param>,
    /// The base model.
    pub base: ModelSpec,
    /// The base model's force–length curves, read once (no parameter changes which
    /// curves a spec names).
    curves: ForceLengthCurves,
    /// The curves file's text as it was read for `curves` (the run folder's copy).
    curves_text: std::sync::Arc<str>,
    config: FitConfig,
    /// Each part with its data, read once in [`Objective::new`], and its weight.
    parts: Vec<(Part, ExperimentData, f64)>,
    evals: AtomicUsize,
    failures: AtomicUsize,
    /// Saccade start fixations computed, over every evaluation (a shared one once).
    start_fixations: AtomicUsize,
    /// (part name, residual count) of the last successful evaluation (the same for
    /// every evaluation of one config).
    part_lengths: std::sync::Mutex<Vec<(String, usize)>>,
}

impl Objective {
    /// A copy for another start of the same fit: the same parameters, model, curves and
    /// data, with its own counters (a start's budget counts its own runs).
    pub fn for_start(&self) -> Objective {
        Objective {
            params: self.params.clone(),
            base: self.base.clone(),
            curves: self.curves.clone(),
            curves_text: self.curves_text.clone(),
            config: self.config.clone(),
            parts: self.parts.clone(),
            evals: AtomicUsize::new(0),
            failures: AtomicUsize::new(0),
            start_fixations: AtomicUsize::new(0),
            part_lengths: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The model at an internal point, compiled with the curves read at construction.
    ///
    /// # Errors
    /// As [`Objective::spec_at`] and [`Model::compile_with_curves`].
    pub fn model_at(&self, x: &[f64]) -> Result<Model> {
        Ok(Model::compile_with_curves(&self.spec_at(x)?, &self.curves)?)
    }

    /// Builds the objective of a config: resolves the parameters against the base model
    /// and loads the experiments.
    ///
    /// # Errors
    /// [`FitError`] naming the config file and its field, or the file at fault.
    pub fn new(config: &FitConfig) -> Result<Objective> {
        Self::build(config).map_err(|e| e.in_config(&config.path))
    }

    fn build(config: &FitConfig) -> Result<Objective> {
        let base = ModelSpec::load_with_overrides(
            &config.resolve(&config.model),
            config.model_overrides.as_ref(),
            &config.path,
        )?;
        // (the parameters' bounds are held to the model's ranges after the overrides)
        let model = match &config.model_overrides {
            Some(_) => format!(
                "{} with the model_overrides of {}",
                base.path.display(),
                config.path.display()
            ),
            None => base.path.display().to_string(),
        };
        let params = config
            .parameters
            .iter()
            .enumerate()
            .map(|(i, p)| Param::resolve_against(p, &base, &format!("parameter[{i}]"), &model))
            .collect::<Result<Vec<_>>>()?;
        // a fit simulates the config's model with θ applied: an experiment that changes
        // its model itself would be silently ignored, so it is refused
        let load = |rel: &str| -> Result<ExperimentDef> {
            let def = ExperimentDef::load(&config.resolve(rel))?;
            if def.model_overrides.is_some() {
                return Err(FitError::Config {
                    field: format!("experiments ({rel})"),
                    message: "the experiment has model_overrides; a fit simulates the config's \
                              `model`: put them in the fit config's model_overrides"
                        .into(),
                });
            }
            Ok(def)
        };
        let t = config.target;
        let w = &config.weights;
        let mut listed = Vec::new();
        if t.includes(Target::Pursuit)
            && let Some(p) = &config.experiments.pursuit
        {
            listed.push((Part::Pursuit(load(p)?), w.pursuit));
        }
        if t.includes(Target::Saccade) {
            for p in &config.experiments.saccade {
                listed.push((Part::Saccade(load(p)?), w.saccade));
            }
        }
        if t.includes(Target::Coupling)
            && let Some(p) = &config.experiments.coupling
        {
            listed.push((Part::Coupling(load(p)?), w.coupling));
        }
        // what `sim validate` checks (runner::check_inputs), with the base model compiled
        // and its curves read once for all parts (an experiment's time step was checked
        // when it loaded): the model compiles, and each part's data read through the
        // runner's loader (a NaN in the data is refused here, not at the first
        // evaluation); every evaluation runs against these curves and data
        let (curves, curves_text) = Model::load_curves_with_text(&base)?;
        Model::compile_with_curves(&base, &curves)?;
        let mut parts = Vec::new();
        for (part, weight) in listed {
            let (def, ok) = match &part {
                Part::Pursuit(d) => (d, matches!(d.experiment, ExperimentKind::Pursuit(_))),
                Part::Saccade(d) => (d, matches!(d.experiment, ExperimentKind::Saccade(_))),
                // (the coupling part fixates with an innervation-maps experiment's
                // settings and time step)
                Part::Coupling(d) => (
                    d,
                    matches!(d.experiment, ExperimentKind::InnervationMaps(_)),
                ),
            };
            if !ok {
                return Err(FitError::Config {
                    field: "experiments".into(),
                    message: format!(
                        "{} is a `{}` experiment, listed under the wrong part",
                        def.path.display(),
                        def.kind_name()
                    ),
                });
            }
            if let Part::Saccade(d) = &part {
                sample_stride(config.saccade.sample_interval_s, d)?;
            }
            let data = sim::experiment::runner::load_data(def)?;
            parts.push((part, data, weight));
        }
        Ok(Objective {
            params,
            base,
            curves,
            curves_text: curves_text.into(),
            config: config.clone(),
            parts,
            evals: AtomicUsize::new(0),
            failures: AtomicUsize::new(0),
            start_fixations: AtomicUsize::new(0),
            part_lengths: std::sync::Mutex::new(Vec::new()),
        })
    }

    /// The coupling part's target ratio: the config's `coupling.target_ratio`, or the
    /// base model's `ir_io_coupling.io_over_ir_ap_shift`.
    pub fn coupling_target(&self) -> f64 {
        self.config
            .coupling
            .target_ratio
            .unwrap_or(self.base.ir_io_coupling.io_over_ir_ap_shift.value)
    }

    /// Where the force–length curves every evaluation uses were read from, and the
    /// status of their rows (MODELLED as shipped).
    pub fn curves_source(&self) -> Option<&sim::curves::CurvesSource> {
        self.curves.source.as_ref()
    }

    /// The text of the curves file as it was read for every evaluation's curves.
    pub fn curves_text(&self) -> &str {
        &self.curves_text
    }

    /// Start point in internal coordinates.
    pub fn x0(&self) -> Vec<f64> {
        self.params
            .iter()
            .map(|p| p.to_internal(p.default))
            .collect()
    }

    /// θ of an internal point.
    pub fn theta(&self, x: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(x)
            .map(|(p, &x)| p.to_external(x))
            .collect()
    }

    /// The model spec at an internal point.
    ///
    /// # Errors
    /// As [`apply`].
    pub fn spec_at(&self, x: &[f64]) -> Result<ModelSpec> {
        apply(&self.params, &self.theta(x), &self.base)
    }

    /// Simulator runs so far, and how many of them failed.
    pub fn counts(&self) -> (usize, usize) {
        (
            self.evals.load(Ordering::Relaxed),
            self.failures.load(Ordering::Relaxed),
        )
    }

    /// Saccade start fixations computed so far (one per distinct start in each
    /// evaluation).
    #[cfg(test)]
    fn start_fixations(&self) -> usize {
        self.start_fixations.load(Ordering::Relaxed)
    }

    /// Sets the counters (resuming a run).
    pub fn set_counts(&self, evals: usize, failures: usize) {
        self.evals.store(evals, Ordering::Relaxed);
        self.failures.store(failures, Ordering::Relaxed);
    }

    /// The part (experiment name or `coupling`) of each of `n` residuals, from the last
    /// successful evaluation; `?` if that evaluation had a different length.
    pub fn residual_parts(&self, n: usize) -> Vec<String> {
        let lengths = self
            .part_lengths
            .lock()
            .map(|l| l.clone())
            .unwrap_or_default();
        let labels: Vec<String> = lengths
            .iter()
            .flat_map(|(name, k)| std::iter::repeat_n(name.clone(), *k))
            .collect();
        if labels.len() == n {
            labels
        } else {
            vec!["?".to_string(); n]
        }
    }

    /// Every experiment file the objective simulates, the coupling part's fixation
    /// experiment included (for the run's record: [`experiments`](Self::experiments)
    /// leaves it out).
    pub fn experiment_defs(&self) -> Vec<&ExperimentDef> {
        self.parts.iter().map(|(p, _, _)| p.def()).collect()
    }

    /// The experiments of the objective, with the data it fits them to (for the
    /// predicted curves).
    pub fn experiments(&self) -> Vec<(&ExperimentDef, &ExperimentData)> {
        self.parts
            .iter()
            .filter_map(|(p, data, _)| match p {
                Part::Pursuit(d) | Part::Saccade(d) => Some((d, data)),
                Part::Coupling(_) => None,
            })
            .collect()
    }

    /// Residuals at internal point `x`; one simulation per part, single-threaded.
    ///
    /// # Errors
    /// [`FitError`] if the model does not validate or compile, or a simulation fails.
    pub fn residuals(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.evals.fetch_add(1, Ordering::Relaxed);
        let out = self.residuals_inner(x);
        if out.is_err() {
            self.failures.fetch_add(1, Ordering::Relaxed);
        }
        out
    }

    fn residuals_inner(&self, x: &[f64]) -> Result<Vec<f64>> {
        let compiled = self.model_at(x)?;
        let mut r = Vec::new();
        let mut lengths = Vec::new();
        // the saccades' start fixations, each computed once for the parts that start
        // alike (the shipped three: the same gaze, settings, settling time and step;
        // fixating was 40 % of a saccade evaluation, two thirds of it repeating the first)
        let mut starts: Vec<(StartKey, Fixation)> = Vec::new();
        for (part, data, weight) in &self.parts {
            let w = weight.sqrt();
            let name = match part {
                Part::Pursuit(d) | Part::Saccade(d) => d.name.clone(),
                Part::Coupling(_) => "coupling".to_string(),
            };
            let mut run = || -> Result<Vec<f64>> {
                let model = compiled.clone().with_time_step(part.def().dt_s)?;
                Ok(match part {
                    Part::Pursuit(def) => {
                        let (ExperimentKind::Pursuit(p), ExperimentData::Pursuit(table)) =
                            (&def.experiment, data)
                        else {
                            unreachable!("checked in new")
                        };
                        pursuit::run_with_data(&model, def, p, table.as_ref())?.residuals()
                    }
                    Part::Saccade(def) => {
                        let (ExperimentKind::Saccade(s), ExperimentData::Saccade(desired)) =
                            (&def.experiment, data)
                        else {
                            unreachable!("checked in new")
                        };
                        let n = &self.config.saccade;
                        let stride = sample_stride(n.sample_interval_s, def)?;
                        let key = StartKey {
                            dt_s: def.dt_s,
                            innervation: def.innervation.clone(),
                            gaze: (desired.h_deg[0], desired.v_deg[0]),
                            settle_s: s.settle_s,
                        };
                        let mut ws = Workspace::new(&model)?;
                        let i = match starts.iter().position(|(k, _)| *k == key) {
                            Some(i) => i,
                            None => {
                                let f = saccade::start_fixation(&model, &mut ws, def, s, desired)?;
                                self.start_fixations.fetch_add(1, Ordering::Relaxed);
                                starts.push((key, f));
                                starts.len() - 1
                            }
                        };
                        let fix = &starts[i].1;
                        let res = saccade::run_from_fixation(
                            &model,
                            &mut ws,
                            def,
                            s,
                            desired.clone(),
                            fix,
                        )?
                        .residuals(n.position_scale_deg, n.velocity_scale_deg_s);
                        res.chunks(2).step_by(stride).flatten().copied().collect()
                    }
                    Part::Coupling(def) => {
                        let c = &self.config.coupling;
                        let ratio = coupling_ratio(&model, def, c.elevations_deg, c.settle_s)?;
                        vec![(ratio - self.coupling_target()) / c.tolerance]
                    }
                })
            };
            let part_r = run().map_err(|e| FitError::Part {
                part: name.clone(),
                source: Box::new(e),
            })?;
            lengths.push((name, part_r.len()));
            r.extend(part_r.into_iter().map(|v| v * w));
        }
        if let Some(i) = r.iter().position(|v| !v.is_finite()) {
            return Err(FitError::Solver(format!(
                "residual {i} is not finite at θ = {:?}",
                self.theta(x)
            )));
        }
        // finite residuals whose cost ½‖r‖² overflows (a tolerance or scale of 1e-300):
        // the fit would report an infinite cost, written as `null`
        if !r.iter().map(|v| v * v).sum::<f64>().is_finite() {
            let (i, v) = r.iter().enumerate().fold((0, 0.0_f64), |m, (i, v)| {
                if v.abs() > m.1 { (i, v.abs()) } else { m }
            });
            return Err(FitError::Solver(format!(
                "the residuals' sum of squares overflows (residual {i} is {v:e}); check the \
                 config's weights, scales and tolerances"
            )));
        }
        if let Ok(mut l) = self.part_lengths.lock() {
            *l = lengths;
        }
        Ok(r)
    }
}

/// What a saccade's start fixation depends on besides the model
/// ([`saccade::start_fixation`]).
#[derive(Debug, PartialEq)]
struct StartKey {
    dt_s: f64,
    innervation: sim::experiment::InnervationSettings,
    gaze: (f64, f64),
    settle_s: f64,
}

/// IO anteroposterior shift over IR insertion anteroposterior travel between two
/// vertical fixations (paper §2.2.2, Demer et al. 2003: about 0.5).
///
/// # Errors
/// [`FitError`] if a fixation fails or the IR does not move anteroposteriorly.
pub fn coupling_ratio(
    model: &Model,
    def: &ExperimentDef,
    elevations_deg: [f64; 2],
    settle_s: f64,
) -> Result<f64> {
    let cpl = model
        .strands
        .iter()
        .position(|s| s.role == Role::Coupling)
        .ok_or_else(|| FitError::Solver("the model has no IR-IO coupling strand".into()))?;
    let mut ws = Workspace::new(model)?;
    let ir = &model.muscles[MuscleName::IR.index()];
    let mut y = Vec::new();
    for v in elevations_deg {
        let f = fixate(
            model,
            &mut ws,
            &def.innervation,
            &State::primary(model),
            (0.0, v),
            settle_s,
            &[None; 6],
        )?;
        let q = f.state.strand_q(model, cpl);
        // the IO end is the strand's last control point (the clamped spline's end point)
        let io_end = q[q.len() - 1];
        let ir_ins = f.state.globe_q * ir.insertion_body;
        y.push((io_end.y, ir_ins.y));
    }
    let (d_io, d_ir) = (y[1].0 - y[0].0, y[1].1 - y[0].1);
    if d_ir.abs() < 1e-6 {
        return Err(FitError::Solver(format!(
            "IR insertion moved {d_ir:?} m anteroposteriorly: the ratio is undefined"
        )));
    }
    Ok(d_io / d_ir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shipped fit config loads and resolves (parameters, experiments, overrides),
    /// and the active-pulley one changes the model it fits.
    #[test]
    fn shipped_configs_resolve() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let c = FitConfig::load(&p).unwrap();
                let obj = Objective::new(&c).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                let active = obj.base.layers.orbital_layer_inserts_on_pulley;
                assert_eq!(
                    active,
                    p.ends_with("pursuit_active_pulley.toml"),
                    "{}",
                    p.display()
                );
                n += 1;
            }
        }
        assert!(n >= 5);
    }

    /// A parameter's bounds are held to the model's range when the objective is built,
    /// before any simulation, and the range is the model's after the config's
    /// `model_overrides`: the error names the config file, the parameter and the model
    /// with its overrides; a range the overrides widen takes bounds the file's refuses.
    #[test]
    fn bounds_are_held_to_the_models_range_after_its_overrides() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/fit/pursuit.toml");
        let mut c = FitConfig::load(&path).unwrap();
        let p = &mut c.parameters[2];
        assert_eq!(p.name, "fl_active_length_scale");
        (p.lower, p.upper, p.default) = (Some(0.5), Some(2.0), Some(1.3));
        let e = Objective::new(&c).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!(
                "{}: field `parameter[2] (fl_active_length_scale)`",
                path.display()
            )) && e.contains("go beyond the model's range [0.8, 1.25]")
                && e.contains("human_right.toml force_model.fl_active_length_scale"),
            "{e}"
        );
        let overrides = |text: &str| Some(toml::from_str::<toml::Table>(text).unwrap());
        c.model_overrides =
            overrides("[force_model.fl_active_length_scale]\nmin = 0.4\nmax = 2.5\n");
        let obj = Objective::new(&c).unwrap();
        assert_eq!((obj.params[2].lower, obj.params[2].upper), (0.5, 2.0));
        // narrowed by the overrides: the file's own range is refused
        c.model_overrides = overrides("[force_model.fl_active_length_scale]\nmax = 1.2\n");
        let p = &mut c.parameters[2];
        (p.lower, p.upper, p.default) = (Some(0.8), Some(1.25), Some(1.0));
        let e = Objective::new(&c).unwrap_err().to_string();
        assert!(
            e.contains("go beyond the model's range [0.8, 1.2]")
                && e.contains(&format!("with the model_overrides of {}", path.display())),
            "{e}"
        );
    }

    /// The saccade residuals are sampled in time: the same number at the shipped 0.5 ms
    /// step and at 1 ms, and an interval that is not a whole number of steps is refused,
    /// naming the field and the experiment.
    #[test]
    fn saccade_residuals_are_sampled_in_time() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let mut c = FitConfig::load(&dir.join("saccade.toml")).unwrap();
        c.experiments.saccade.truncate(1);
        let mut obj = Objective::new(&c).unwrap();
        let x = obj.x0();
        let n_half = obj.residuals(&x).unwrap().len();
        let (Part::Saccade(def), _, _) = &mut obj.parts[0] else {
            panic!("the saccade config's first part is a saccade")
        };
        assert_eq!(def.dt_s, 0.5e-3);
        def.dt_s = 1e-3;
        assert_eq!(obj.residuals(&x).unwrap().len(), n_half);
        c.saccade.sample_interval_s = 0.0007;
        let e = Objective::new(&c).unwrap_err().to_string();
        assert!(
            e.contains("saccade.sample_interval_s") && e.contains("saccade_10"),
            "{e}"
        );
        // a whole multiple, but too few samples for the window (1e300 s was taken)
        for interval in [0.025, 1e300] {
            c.saccade.sample_interval_s = interval;
            let e = Objective::new(&c).unwrap_err().to_string();
            assert!(e.contains("fewer than 10 samples in saccade_10"), "{e}");
        }
        c.saccade.sample_interval_s = 0.022;
        assert!(Objective::new(&c).is_ok());
    }

    /// The saccade parts share a start fixation only where it is the same: the shipped
    /// three (one start gaze, settings, settling time and step) fixate once per
    /// evaluation and give the residuals of each saccade evaluated alone, bit for bit;
    /// with one part's settling time changed it fixates on its own (two fixations), and
    /// all three still match their lone evaluations.
    #[test]
    fn saccades_share_only_the_same_start_fixation() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let c = FitConfig::load(&dir.join("saccade.toml")).unwrap();
        assert_eq!(c.experiments.saccade.len(), 3);
        let settle = |obj: &mut Objective, part: usize, settle_s: f64| {
            let (Part::Saccade(def), _, _) = &mut obj.parts[part] else {
                panic!("part {part} of the saccade config is a saccade")
            };
            let ExperimentKind::Saccade(s) = &mut def.experiment else {
                panic!("a saccade part runs a saccade")
            };
            s.settle_s = settle_s;
        };
        let mut obj = Objective::new(&c).unwrap();
        let x = obj.x0();
        for changed in [None, Some(0.3)] {
            if let Some(t) = changed {
                settle(&mut obj, 1, t);
            }
            let before = obj.start_fixations();
            let together = obj.residuals(&x).unwrap();
            let fixations = obj.start_fixations() - before;
            assert_eq!(fixations, 1 + usize::from(changed.is_some()), "{changed:?}");
            let mut alone = Vec::new();
            for k in 0..3 {
                let mut ck = c.clone();
                ck.experiments.saccade = vec![c.experiments.saccade[k].clone()];
                let mut one = Objective::new(&ck).unwrap();
                if let (1, Some(t)) = (k, changed) {
                    settle(&mut one, 0, t);
                }
                alone.extend(one.residuals(&x).unwrap());
            }
            assert_eq!(together, alone, "settle_s of part 1 changed to {changed:?}");
        }
    }

    /// The coupling target is the model's `ir_io_coupling.io_over_ir_ap_shift` unless
    /// the config gives one (the model's field was validated and never read): changing
    /// it in the model moves the residual by the change over the tolerance.
    #[test]
    fn the_coupling_target_is_the_models_unless_the_config_gives_one() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let mut c = FitConfig::load(&dir.join("coupling.toml")).unwrap();
        assert_eq!(c.coupling.target_ratio, None);
        let obj = Objective::new(&c).unwrap();
        assert_eq!(obj.coupling_target(), 0.5);
        let r = obj.residuals(&obj.x0()).unwrap();
        let overrides: toml::Table =
            toml::from_str("[ir_io_coupling.io_over_ir_ap_shift]\nvalue = 0.6\n").unwrap();
        c.model_overrides = Some(overrides);
        let moved = Objective::new(&c).unwrap();
        assert_eq!(moved.coupling_target(), 0.6);
        let r6 = moved.residuals(&moved.x0()).unwrap();
        let tol = c.coupling.tolerance;
        assert!((r[0] - r6[0] - 0.1 / tol).abs() < 1e-9, "{r:?} {r6:?}");
        c.coupling.target_ratio = Some(0.4);
        assert_eq!(Objective::new(&c).unwrap().coupling_target(), 0.4);
    }

    /// A part that fails is named in the error (the experiment, before the simulator's
    /// step, time and constraint), and the evaluation is counted as failed.
    #[test]
    fn a_failed_part_is_named() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let c = FitConfig::load(&dir.join("pursuit.toml")).unwrap();
        let mut obj = Objective::new(&c).unwrap();
        let (Part::Pursuit(def), _, _) = &mut obj.parts[0] else {
            panic!("the pursuit config's part is the pursuit")
        };
        def.dt_s = -1.0;
        let e = obj.residuals(&obj.x0()).unwrap_err().to_string();
        assert!(e.starts_with("pursuit: ") && e.contains("time step"), "{e}");
        assert_eq!(obj.counts(), (1, 1));
    }

    /// Every evaluation runs against the data and curves the objective read when it was
    /// built (the files the run's manifest hashes), not the files as they are at that
    /// moment, and so does each start's copy: with the data file's and the curves file's
    /// paths pointing nowhere, the residuals are the same to the bit. (The data were read
    /// again at each evaluation, the curves at each compile, and each start built its
    /// own objective: a file rewritten during a nightly fit would have changed the
    /// objective under the fitter.)
    #[test]
    fn evaluations_use_the_data_read_at_construction() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit");
        let c = FitConfig::load(&dir.join("pursuit.toml")).unwrap();
        let mut obj = Objective::new(&c).unwrap();
        let x = obj.x0();
        let before = obj.residuals(&x).unwrap();
        let (Part::Pursuit(def), _, _) = &mut obj.parts[0] else {
            panic!("the pursuit config's part is the pursuit")
        };
        let compare = def
            .compare
            .as_mut()
            .expect("the pursuit compares with data");
        compare.data = "no/such/stretch.csv".into();
        assert!(!def.data_path().unwrap().exists());
        obj.base.force_model.curves_file = "no/such/force_length.csv".into();
        assert!(!obj.base.curves_path().exists());
        assert_eq!(obj.residuals(&x).unwrap(), before);
        let start = obj.for_start();
        assert_eq!(start.counts(), (0, 0));
        assert_eq!(start.residuals(&x).unwrap(), before);
    }

    /// The shipped pursuit objective is smooth at the scale the fitter differentiates it:
    /// for every parameter, the central differences at the config's `fd_step` and at half
    /// of it agree to 3 %. Measured: at most 1.2 % (the tendon modulus, whose column is
    /// the smallest), the others 0.03 to 0.1 %. When the rest shapes were fitted through
    /// the path's vertices, the compiled model jumped as a pulley shift changed a vertex
    /// count (`spline::fit_polyline`), and the LR pulley's column differed by 11 % (34 %
    /// at a quarter of the step).
    #[test]
    fn pursuit_jacobian_agrees_at_half_the_step() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/fit/pursuit.toml");
        let config = FitConfig::load(&path).unwrap();
        let obj = Objective::new(&config).unwrap();
        let x0 = obj.x0();
        let column = |j: usize, h: f64| -> Vec<f64> {
            let at = |d: f64| {
                let mut x = x0.clone();
                x[j] += d;
                obj.residuals(&x).unwrap()
            };
            let (rp, rm) = (at(h), at(-h));
            rp.iter()
                .zip(&rm)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect()
        };
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (j, p) in obj.params.iter().enumerate() {
            let (full, half) = (column(j, config.fd_step), column(j, 0.5 * config.fd_step));
            let diff: Vec<f64> = full.iter().zip(&half).map(|(a, b)| a - b).collect();
            let rel = norm(&diff) / norm(&half);
            assert!(
                rel < 3e-2,
                "{}: the columns at h and h/2 differ by {rel:.3e}",
                p.name
            );
        }
    }

    /// A point the `all` fit reached (fl_passive_force_scale and the MR offset on their
    /// bounds) where single-step refinement of an ill-conditioned KKT solve used to fail
    /// the residual check: it must evaluate.
    #[test]
    fn ill_conditioned_point_of_the_all_fit_evaluates() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit/all.toml");
        let mut config = FitConfig::load(&path).unwrap();
        config.experiments.saccade.clear();
        config.experiments.coupling = None;
        config.target = crate::config::Target::Pursuit;
        let obj = Objective::new(&config).unwrap();
        let theta = [
            0.16455680987293042,
            253.0729146411724,
            3.9999999999547704,
            1.9999999999999842,
            0.17800000000002525,
            2.250218594748226,
            1.4999999999990976,
        ];
        let x: Vec<f64> = obj
            .params
            .iter()
            .zip(theta)
            .map(|(p, t)| p.to_internal(t))
            .collect();
        let r = obj.residuals(&x);
        assert!(r.is_ok(), "{:?}", r.err());
    }

    /// Runs the `all` config's 30° saccade, as `adjust` changes its definition, at each
    /// θ: both runs must go through and track the desired trace to within 0.5° RMS.
    fn saccade_30_runs_through_at(
        thetas: &[[f64; 7]],
        adjust: impl Fn(&mut sim::experiment::ExperimentDef),
    ) {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/fit/all.toml");
        let config = FitConfig::load(&path).unwrap();
        let obj = Objective::new(&config).unwrap();
        let Some((Part::Saccade(def), _, _)) = obj
            .parts
            .iter()
            .find(|(p, _, _)| matches!(p, Part::Saccade(d) if d.name == "saccade_30"))
        else {
            panic!("the all config has saccade_30")
        };
        let mut def = def.clone();
        adjust(&mut def);
        let ExperimentKind::Saccade(sac) = &def.experiment else {
            unreachable!()
        };
        for theta in thetas {
            let spec = apply(&obj.params, theta, &obj.base).unwrap();
            let model = Model::compile(&spec)
                .unwrap()
                .with_time_step(def.dt_s)
                .unwrap();
            let r =
                saccade::run(&model, &def, sac).unwrap_or_else(|e| panic!("θ = {theta:?}: {e}"));
            for run in [&r.qp, &r.driven] {
                let m = r.metrics_of(run);
                assert!(m.position_rmse_deg < 0.5, "θ = {theta:?}: {m:?}");
            }
        }
    }

    /// Points of the `all` fit's box where the 30° saccade diverged (the SO trochlea
    /// slide ran away) before the shipped saccades bounded the activation rise (τ_a =
    /// 5 ms) and took 0.5 ms steps: strong muscles (fl_active_force_scale near its bound
    /// 2), low orbital damping. The first is a finite-difference neighbour the nightly
    /// fit reached (the QP jumped SO from 0.05 to 0.64 in one 1 ms step once LR
    /// saturated); it and the last diverged at 1 ms without the bound. The others are
    /// from a random sample of that corner: the second diverges without the bound even at
    /// 0.5 ms, the third with the bound at 1 ms (measured; these are knife edges, and
    /// rounding θ can move a point across). Each must run through at the shipped
    /// settings.
    #[test]
    fn the_30_degree_saccade_runs_through_at_strong_stiff_corners() {
        let thetas = [
            [0.72917, 1197.727, 2.16788, 2.0, 0.25556, -1.83499, -0.13639],
            [
                82.677052, 568.83706, 1.1751879, 1.9531346, 0.24381454, 0.28012222, -4.2843491,
            ],
            [
                3.1743789,
                1029.1823,
                1.1499345,
                1.7837425,
                0.17935296,
                -0.23383936,
                -2.4733248,
            ],
            [72.7218, 131.7395, 0.3251, 1.9995, 0.2432, 1.6436, -1.3020],
        ];
        saccade_30_runs_through_at(&thetas, |def| {
            assert!(def.innervation.activation_time_constant_s.is_some());
            assert_eq!(def.dt_s, 0.5e-3);
        });
    }

    /// Without activation dynamics (a muscle may reach any activation within a step) and
    /// at 1 ms steps, points of the same corner where the 30° saccade diverged while the
    /// step lagged the active stiffness and damping by one step. From a random sample of
    /// the corner (a local probe, not in the repository; the same draws both ways): 14 of
    /// 137 valid points diverged then, 4 with the step linearised at the top of the QP's
    /// box; in a second sample, 3 of 140. These three still diverge with the lag after
    /// rounding θ to 8 digits. With the linearisation at the top they and 28 neighbours of
    /// each (every parameter moved by ±1e-4 and by ±1e-3 in the fit's internal
    /// coordinates) run through; of the 14 neighbours at ±1e-4 of each of four such points,
    /// 37 of 56 diverged with the lag and 4 with the top of the box. Each must run through
    /// (the lag fails the first).
    #[test]
    fn the_30_degree_saccade_without_activation_dynamics_runs_through_at_1_ms() {
        let thetas = [
            [
                0.99839821, 144.72722, 0.40192692, 1.9664941, 0.28568357, 0.12275056, -4.431132,
            ],
            [
                42.679852, 297.86446, 0.47422659, 1.7978088, 0.18858235, 1.4605192, -3.405808,
            ],
            [
                5.5763932,
                338.74018,
                0.48838336,
                1.9872595,
                0.23810302,
                -0.68470349,
                -3.824205,
            ],
        ];
        saccade_30_runs_through_at(&thetas, |def| {
            def.innervation.activation_time_constant_s = None;
            def.innervation.deactivation_time_constant_s = None;
            def.dt_s = 1e-3;
        });
    }
}
