//! Fit configs: `datasets/fit/<target>.toml` (shipped defaults) or `--config <file>`.
//!
//! Paths in a config are relative to the config file. The base model is the config's
//! `model`; the experiments supply the protocol, the data and the time step (their own
//! `model` field is not used by the fit, so one config fits one model).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{FitError, Result};
use crate::params::ParamConfig;

/// Fit targets (DESIGN §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// Pursuit strain.
    Pursuit,
    /// The three saccades.
    Saccade,
    /// IR–IO coupling ratio.
    Coupling,
    /// All of the above, weighted.
    All,
}

impl Target {
    /// Parses a target name.
    ///
    /// # Errors
    /// A message listing the valid names.
    pub fn parse(s: &str) -> std::result::Result<Target, String> {
        match s {
            "pursuit" => Ok(Target::Pursuit),
            "saccade" => Ok(Target::Saccade),
            "coupling" => Ok(Target::Coupling),
            "all" => Ok(Target::All),
            _ => Err(format!(
                "unknown target `{s}`; expected pursuit, saccade, coupling or all"
            )),
        }
    }

    /// The name.
    pub fn as_str(self) -> &'static str {
        match self {
            Target::Pursuit => "pursuit",
            Target::Saccade => "saccade",
            Target::Coupling => "coupling",
            Target::All => "all",
        }
    }

    /// Whether the target includes a part.
    pub fn includes(self, part: Target) -> bool {
        self == part || self == Target::All
    }
}

/// The optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Bounded Levenberg–Marquardt (default).
    Lm,
    /// Nelder–Mead on the internal coordinates (argmin).
    NelderMead,
    /// Particle swarm on the internal box (argmin), seeded; one particle starts at the
    /// start point, the others at Latin-hypercube points.
    ParticleSwarm,
}

impl SolverKind {
    /// Parses a solver name.
    ///
    /// # Errors
    /// A message listing the valid names.
    pub fn parse(s: &str) -> std::result::Result<SolverKind, String> {
        match s {
            "lm" => Ok(SolverKind::Lm),
            "nelder-mead" | "nelder_mead" => Ok(SolverKind::NelderMead),
            "pso" | "particle-swarm" | "particle_swarm" => Ok(SolverKind::ParticleSwarm),
            _ => Err(format!(
                "unknown solver `{s}`; expected lm, nelder-mead or particle-swarm"
            )),
        }
    }
}

/// Experiment files per part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Experiments {
    /// Pursuit experiment.
    #[serde(default)]
    pub pursuit: Option<String>,
    /// Saccade experiments.
    #[serde(default)]
    pub saccade: Vec<String>,
    /// Experiment whose innervation settings and time step the coupling fixations use.
    #[serde(default)]
    pub coupling: Option<String>,
}

/// Weights of the parts in `all`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Pursuit weight.
    pub pursuit: f64,
    /// Saccade weight.
    pub saccade: f64,
    /// Coupling weight.
    pub coupling: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Weights {
            pursuit: 1.0,
            saccade: 1.0,
            coupling: 1.0,
        }
    }
}

/// Normalisation of the saccade residuals (the desired traces have no SD).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaccadeNorm {
    /// Position residuals are divided by this \[deg\].
    pub position_scale_deg: f64,
    /// Velocity residuals are divided by this \[deg/s\].
    pub velocity_scale_deg_s: f64,
    /// Spacing of the residual samples in the metric window \[s\]: a whole multiple of
    /// the experiment's time step (one sample per step, its first kept, then every
    /// interval/dt-th), so that the residuals sit at the same times, and the saccade
    /// part keeps its weight, whatever time step the experiment file sets. Default
    /// 0.005.
    pub sample_interval_s: f64,
}

impl Default for SaccadeNorm {
    fn default() -> Self {
        SaccadeNorm {
            position_scale_deg: 1.0,
            velocity_scale_deg_s: 20.0,
            sample_interval_s: 0.005,
        }
    }
}

/// The coupling target (paper §2.2.2 after Demer et al. 2003).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingTarget {
    /// Vertical fixations (Fick, elevation +) between which the shifts are taken \[deg\].
    #[serde(deserialize_with = "sim::spec::exact::value")]
    pub elevations_deg: [f64; 2],
    /// Target ratio IO anteroposterior shift / IR insertion anteroposterior travel; by
    /// default (left out) the model's `ir_io_coupling.io_over_ir_ap_shift`, which
    /// states it with its source (given here, it replaces the model's for this fit).
    #[serde(default)]
    pub target_ratio: Option<f64>,
    /// Tolerance: the residual is (ratio − target) / tolerance.
    pub tolerance: f64,
    /// Fixation settle time \[s\], at most [`MAX_COUPLING_SETTLE_S`].
    pub settle_s: f64,
}

/// Longest `coupling.settle_s` a config may give \[s\]: a fixation settles within about
/// a second, and every evaluation of the coupling part simulates two of them, so a
/// longer time is a mistyped value (1e4 s made each evaluation 2·10⁷ steps: the fit
/// seemed to hang) and is refused when the config is read.
pub const MAX_COUPLING_SETTLE_S: f64 = 10.0;

impl Default for CouplingTarget {
    fn default() -> Self {
        CouplingTarget {
            elevations_deg: [-20.0, 20.0],
            target_ratio: None,
            tolerance: 0.05,
            settle_s: 0.5,
        }
    }
}

/// A fit config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitConfig {
    /// Target.
    pub target: Target,
    /// Base model file.
    pub model: String,
    /// Changes to the model file for this fit (a model hypothesis), merged key by key
    /// before validation, as an experiment's `model_overrides` (`sim`'s
    /// `ModelSpec::load_with_overrides`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_overrides: Option<toml::Table>,
    /// Optimiser.
    #[serde(default = "default_solver")]
    pub solver: SolverKind,
    /// Evaluation budget (simulator runs, all starts together). A start stops after the
    /// iteration that reaches it, so it may end a little past it: by an LM iteration's
    /// trial point and Jacobian (up to 2n + 1 runs for n parameters; the start point and
    /// its Jacobian come before the first iteration), or a Nelder–Mead shrink (n runs).
    /// The stop says how many ran ("evaluation budget 1 reached after 18 evaluations").
    #[serde(default = "default_max_evals")]
    pub max_evals: usize,
    /// Maximum optimiser iterations per start.
    #[serde(default = "default_max_iters")]
    pub max_iters: u64,
    /// Finite-difference step in internal coordinates.
    #[serde(default = "default_fd_step")]
    pub fd_step: f64,
    /// Stop when the relative cost decrease of an accepted step is below this.
    #[serde(default = "default_ftol")]
    pub ftol: f64,
    /// Stop when the step norm (internal coordinates) is below this.
    #[serde(default = "default_xtol")]
    pub xtol: f64,
    /// Particle swarm: number of particles (each iteration costs this many evaluations,
    /// run in parallel on `--threads`).
    #[serde(default = "default_particles")]
    pub particles: usize,
    /// Experiment files.
    #[serde(default)]
    pub experiments: Experiments,
    /// Weights.
    #[serde(default)]
    pub weights: Weights,
    /// Saccade residual normalisation.
    #[serde(default)]
    pub saccade: SaccadeNorm,
    /// Coupling target.
    #[serde(default)]
    pub coupling: CouplingTarget,
    /// Parameters.
    #[serde(rename = "parameter")]
    pub parameters: Vec<ParamConfig>,
    /// Where the config was read from.
    #[serde(skip)]
    pub path: PathBuf,
    /// The text it was read from (the run's manifest records it).
    #[serde(skip)]
    pub text: String,
}

fn default_solver() -> SolverKind {
    SolverKind::Lm
}
fn default_max_evals() -> usize {
    400
}
fn default_max_iters() -> u64 {
    30
}
fn default_fd_step() -> f64 {
    1e-2
}
fn default_particles() -> usize {
    12
}
fn default_ftol() -> f64 {
    1e-4
}
fn default_xtol() -> f64 {
    1e-4
}

impl FitConfig {
    /// Reads and checks a config.
    ///
    /// # Errors
    /// [`FitError::File`] for unreadable or malformed TOML (unknown keys included);
    /// [`FitError::Config`] naming the field for a bad value or a missing file.
    pub fn load(path: &Path) -> Result<FitConfig> {
        let text = sim::table::read_text(path)
            .map_err(|e| FitError::file(path, format!("cannot read: {e}")))?;
        Self::from_text(path, text, None)
    }

    /// Reads and checks a config for `target` (`fit --target`). A config of another
    /// target is refused as such before anything else in it is checked: a `saccade`
    /// config that named no saccades, given with `--target pursuit`, said only
    /// "`experiments.saccade`: required by the target".
    ///
    /// # Errors
    /// [`FitError::TargetMismatch`] for a config whose `target` is another; otherwise as
    /// [`FitConfig::load`].
    pub fn load_for(path: &Path, target: Target) -> Result<FitConfig> {
        let text = sim::table::read_text(path)
            .map_err(|e| FitError::file(path, format!("cannot read: {e}")))?;
        Self::from_text(path, text, Some(target))
    }

    /// Parses and checks config text read from `path`; with `target`, a config of another
    /// target is refused as such between the parse and the checks of its fields.
    fn from_text(path: &Path, text: String, target: Option<Target>) -> Result<FitConfig> {
        let mut c: FitConfig =
            toml::from_str(&text).map_err(|e| FitError::file(path, e.to_string()))?;
        if let Some(given) = target
            && c.target != given
        {
            return Err(FitError::TargetMismatch {
                path: path.to_path_buf(),
                config: c.target,
                given,
            });
        }
        c.path = path.to_path_buf();
        c.text = text;
        c.check().map_err(|e| e.in_config(path))?;
        Ok(c)
    }

    /// A path of the config, resolved against the config's folder.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
            .join(rel)
    }

    fn check(&self) -> Result<()> {
        let bad = |field: &str, message: String| FitError::Config {
            field: field.into(),
            message,
        };
        let exists = |field: &str, rel: &str| -> Result<()> {
            match sim::table::not_a_file(&self.resolve(rel)) {
                None => Ok(()),
                Some(m) => Err(bad(field, m)),
            }
        };
        exists("model", &self.model)?;
        if self.parameters.is_empty() {
            return Err(bad("parameter", "name at least one [[parameter]]".into()));
        }
        for (i, p) in self.parameters.iter().enumerate() {
            if self.parameters[..i].iter().any(|q| q.name == p.name) {
                return Err(bad(
                    &format!("parameter[{i}]"),
                    format!("`{}` is listed twice", p.name),
                ));
            }
        }
        if self.particles < 2 {
            return Err(bad(
                "particles",
                format!("must be at least 2, got {}", self.particles),
            ));
        }
        if self.max_evals == 0 {
            return Err(bad("max_evals", "must be at least 1".into()));
        }
        if self.max_iters == 0 {
            return Err(bad("max_iters", "must be at least 1".into()));
        }
        for (f, x) in [
            ("fd_step", self.fd_step),
            ("ftol", self.ftol),
            ("xtol", self.xtol),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(bad(f, format!("{x:?}: expected a finite value > 0")));
            }
        }
        let w = &self.weights;
        for (f, x) in [
            ("weights.pursuit", w.pursuit),
            ("weights.saccade", w.saccade),
            ("weights.coupling", w.coupling),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(bad(f, format!("{x:?}: expected a finite value >= 0")));
            }
        }
        // the weight of every part the target fits must leave something to fit (a
        // coupling fit at weight 0 'converged' at cost 0)
        let parts = [
            (Target::Pursuit, w.pursuit, "weights.pursuit"),
            (Target::Saccade, w.saccade, "weights.saccade"),
            (Target::Coupling, w.coupling, "weights.coupling"),
        ];
        if parts
            .iter()
            .filter(|(t, ..)| self.target.includes(*t))
            .all(|(_, x, _)| *x == 0.0)
        {
            let fields: Vec<&str> = parts
                .iter()
                .filter(|(t, ..)| self.target.includes(*t))
                .map(|(.., f)| *f)
                .collect();
            return Err(bad(
                fields[0],
                format!(
                    "every part of the `{}` target has weight 0 ({}): nothing to fit",
                    self.target.as_str(),
                    fields.join(", ")
                ),
            ));
        }
        let s = &self.saccade;
        let c = &self.coupling;
        for (f, x) in [
            ("saccade.position_scale_deg", s.position_scale_deg),
            ("saccade.velocity_scale_deg_s", s.velocity_scale_deg_s),
            ("saccade.sample_interval_s", s.sample_interval_s),
            ("coupling.tolerance", c.tolerance),
            ("coupling.settle_s", c.settle_s),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(bad(f, format!("{x:?}: expected a finite value > 0")));
            }
        }
        if c.settle_s > MAX_COUPLING_SETTLE_S {
            return Err(bad(
                "coupling.settle_s",
                format!(
                    "{} s: more than {MAX_COUPLING_SETTLE_S} s per fixation (each evaluation \
                     simulates two)",
                    c.settle_s
                ),
            ));
        }
        if let Some(r) = c.target_ratio
            && !r.is_finite()
        {
            return Err(bad(
                "coupling.target_ratio",
                format!("{r:?} is not a finite number"),
            ));
        }
        let [lo, hi] = c.elevations_deg;
        if !(lo.is_finite() && hi.is_finite() && lo < hi && lo >= -45.0 && hi <= 45.0) {
            return Err(bad(
                "coupling.elevations_deg",
                format!("[{lo:?}, {hi:?}]: expected increasing elevations within +/-45 deg"),
            ));
        }
        let t = self.target;
        if t.includes(Target::Pursuit) {
            match &self.experiments.pursuit {
                Some(p) => exists("experiments.pursuit", p)?,
                None => return Err(bad("experiments.pursuit", "required by the target".into())),
            }
        }
        if t.includes(Target::Saccade) {
            if self.experiments.saccade.is_empty() {
                return Err(bad("experiments.saccade", "required by the target".into()));
            }
            // (the same file under two spellings is the same file)
            let files: Vec<PathBuf> = self
                .experiments
                .saccade
                .iter()
                .map(|p| {
                    let p = self.resolve(p);
                    p.canonicalize().unwrap_or(p)
                })
                .collect();
            if let Some(f) = sim::table::first_repeated(&files) {
                return Err(bad(
                    "experiments.saccade",
                    format!(
                        "{} is listed twice (its residuals would count twice)",
                        f.display()
                    ),
                ));
            }
            for p in &self.experiments.saccade {
                exists("experiments.saccade", p)?;
            }
        }
        if t.includes(Target::Coupling) {
            match &self.experiments.coupling {
                Some(p) => exists("experiments.coupling", p)?,
                None => {
                    return Err(bad("experiments.coupling", "required by the target".into()));
                }
            }
        }
        Ok(())
    }
}
