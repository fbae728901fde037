//! Fit configs: `datasets/fit/<target>.toml` (shipped defaults) or `--config <file>`.
//!
//! Paths in a config are relative to the config file. The base model is the config's
//! `model`; the experiments supply the protocol, the data and the time step (their own
//! `model` field is not used by the fit, so one config fits one model).
//!
//! A config gives only settings its fit uses; one it would accept and ignore is refused,
//! naming the field and what would use it:
//! - by target ([`FitConfig::load`]): `experiments.pursuit` and `weights.pursuit` belong
//!   to the `pursuit` and `all` targets; `experiments.saccade`, `weights.saccade` and
//!   `[saccade]` to `saccade` and `all`; `experiments.coupling`, `weights.coupling` and
//!   `[coupling]` to `coupling` and `all` (a `pursuit` config's
//!   `saccade = ["does_not_exist.toml"]` was taken without a look at the path);
//! - by solver ([`FitConfig::check_solver_settings`], when the fit starts and its solver
//!   is known): `ftol` and `xtol` belong to `lm`, `particles` to `particle_swarm`
//!   (`particles = 5` with `solver = "lm"` gave the same fit as without it). `max_iters`,
//!   `max_evals` and `fd_step` (the Jacobian at the optimum) are used by every solver.
//!   `--solver` may replace the config's solver: the config's settings of its own solver
//!   that the one given does not use (a shipped config's `ftol` under
//!   `--solver nelder-mead`) are then said on stderr and listed in the manifest
//!   (`settings_not_used`), as the command line chose another solver; any other
//!   setting the run's solver does not use is refused.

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
    /// The name, as a config writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::Lm => "lm",
            SolverKind::NelderMead => "nelder_mead",
            SolverKind::ParticleSwarm => "particle_swarm",
        }
    }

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

/// Weights of the parts in `all`: each part's residuals are multiplied by √weight. Each
/// defaults to 1; a config may give only the weights of the parts its target fits (a
/// weight of a part it does not fit is refused, [`FitConfig::load`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Pursuit weight, default 1.
    #[serde(default = "unit_weight")]
    pub pursuit: f64,
    /// Saccade weight, default 1.
    #[serde(default = "unit_weight")]
    pub saccade: f64,
    /// Coupling weight, default 1.
    #[serde(default = "unit_weight")]
    pub coupling: f64,
}

fn unit_weight() -> f64 {
    1.0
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

/// Normalisation of the saccade residuals (the desired traces have no SD). A key the
/// `[saccade]` table leaves out takes its default, as the whole table does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaccadeNorm {
    /// Position residuals are divided by this \[deg\]. Default 1.
    pub position_scale_deg: f64,
    /// Velocity residuals are divided by this \[deg/s\]. Default 20.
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

/// The coupling target (paper §2.2.2 after Demer et al. 2003). A key the `[coupling]`
/// table leaves out takes its default, as the whole table does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CouplingTarget {
    /// Vertical fixations (Fick, elevation +) between which the shifts are taken \[deg\].
    /// Default \[−20, 20\].
    #[serde(deserialize_with = "sim::spec::exact::value")]
    pub elevations_deg: [f64; 2],
    /// Target ratio IO anteroposterior shift / IR insertion anteroposterior travel; by
    /// default (left out) the model's `ir_io_coupling.io_over_ir_ap_shift`, which
    /// states it with its source (given here, it replaces the model's for this fit).
    pub target_ratio: Option<f64>,
    /// Tolerance: the residual is (ratio − target) / tolerance. Default 0.05.
    pub tolerance: f64,
    /// Fixation settle time \[s\], at most [`MAX_COUPLING_SETTLE_S`]. Default 0.5.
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
    /// The stop says how many ran ("evaluation budget 1 reached after 20 evaluations"
    /// on the shipped pursuit config).
    #[serde(default = "default_max_evals")]
    pub max_evals: usize,
    /// Maximum optimiser iterations per start.
    #[serde(default = "default_max_iters")]
    pub max_iters: u64,
    /// Finite-difference step in internal coordinates.
    #[serde(default = "default_fd_step")]
    pub fd_step: f64,
    /// Stop when the relative cost decrease of an accepted step is below this (`lm`
    /// only: refused with another solver), default 1e-4.
    #[serde(default = "default_ftol")]
    pub ftol: f64,
    /// Stop when the step norm (internal coordinates) is below this (`lm` only: refused
    /// with another solver), default 1e-4.
    #[serde(default = "default_xtol")]
    pub xtol: f64,
    /// Particle swarm: number of particles (each iteration costs this many evaluations,
    /// run in parallel on `--threads`), default 12; refused with another solver.
    #[serde(default = "default_particles")]
    pub particles: usize,
    /// Experiment files.
    #[serde(default)]
    pub experiments: Experiments,
    /// Weights.
    #[serde(default)]
    pub weights: Weights,
    /// Saccade residual normalisation (the `saccade` and `all` targets only).
    #[serde(default)]
    pub saccade: SaccadeNorm,
    /// Coupling target (the `coupling` and `all` targets only).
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
    /// [`FitError::Config`] naming the field for a bad value, a missing file, or a
    /// setting of a part the target does not fit (module docs).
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
        // first: a section the target does not fit is refused whole, before its values
        // are checked (a pursuit config was told to mend its [coupling] elevations, and
        // then that the section must go)
        self.check_used_by_target()?;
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

    /// The config's top-level table as written (what it gives, not what defaults fill
    /// in); empty for a config not read from text.
    fn written(&self) -> toml::Table {
        toml::from_str(&self.text).unwrap_or_default()
    }

    /// Refuses a setting of a part the target does not fit (an experiment, a weight, the
    /// `[saccade]` or `[coupling]` section): it would be read and ignored.
    fn check_used_by_target(&self) -> Result<()> {
        let written = self.written();
        let given = |section: &str, key: Option<&str>| match (written.get(section), key) {
            (Some(v), None) => Some(v),
            (Some(toml::Value::Table(t)), Some(k)) => t.get(k),
            _ => None,
        };
        for part in [Target::Pursuit, Target::Saccade, Target::Coupling] {
            if self.target.includes(part) {
                continue;
            }
            let name = part.as_str();
            let fields = [
                ("experiments", Some(name)),
                ("weights", Some(name)),
                // (the pursuit part has no section of its own)
                (name, None),
            ];
            for (section, key) in fields {
                if part == Target::Pursuit && key.is_none() {
                    continue;
                }
                if given(section, key).is_some() {
                    let field = match key {
                        Some(k) => format!("{section}.{k}"),
                        None => format!("[{section}]"),
                    };
                    return Err(FitError::Config {
                        field,
                        message: format!(
                            "given, but the `{}` target does not fit the {name} part (the \
                             `{name}` and `all` targets do): remove it, or set `target` to \
                             one of those",
                            self.target.as_str()
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Checks the config's solver settings against the solver the fit runs,
    /// `self.solver` (the config's, `--solver`'s or, resumed, the run's), where
    /// `configured` is the config's own (`solver`, default `lm`): `ftol` and `xtol` are
    /// `lm`'s, `particles` is `particle_swarm`'s. Returns the settings that `self.solver`
    /// does not use but `configured` does (the command line replaced the config's solver),
    /// for the run to say and record.
    ///
    /// # Errors
    /// [`FitError::Config`] naming a setting the config gives that neither uses, and the
    /// solver that would use it.
    pub fn check_solver_settings(&self, configured: SolverKind) -> Result<Vec<&'static str>> {
        const SETTINGS: [(&str, SolverKind); 3] = [
            ("ftol", SolverKind::Lm),
            ("xtol", SolverKind::Lm),
            ("particles", SolverKind::ParticleSwarm),
        ];
        let written = self.written();
        let mut not_used = Vec::new();
        for (field, user) in SETTINGS {
            if !written.contains_key(field) || user == self.solver {
                continue;
            }
            if user == configured {
                not_used.push(field);
                continue;
            }
            return Err(FitError::Config {
                field: field.into(),
                message: format!(
                    "given, but the {} solver does not use it (only {} does): remove it, or \
                     set solver = \"{}\"",
                    self.solver.as_str(),
                    user.as_str(),
                    user.as_str()
                ),
            });
        }
        Ok(not_used)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped data folder, absolute, so that a config written elsewhere names it.
    fn datasets() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets")
            .canonicalize()
            .unwrap()
    }

    /// A config of `target` naming the shipped model and `experiments` (lines of its
    /// `[experiments]` table), with `top` lines at the top and `rest` after the
    /// experiments, written to a scratch file and loaded.
    fn load(
        name: &str,
        target: &str,
        top: &str,
        experiments: &str,
        rest: &str,
    ) -> Result<FitConfig> {
        let d = datasets();
        let text = format!(
            "target = \"{target}\"\nmodel = {:?}\n{top}\n[experiments]\n{experiments}\n{rest}\n\
             [[parameter]]\nname = \"coupling_stiffness\"\ntransform = \"log\"\n",
            d.join("orbit/human_right.toml").display().to_string()
        );
        let dir = std::env::temp_dir().join(format!("fit-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let c = FitConfig::load(&path);
        std::fs::remove_file(&path).unwrap();
        c
    }

    fn experiment(kind: &str, file: &str) -> String {
        format!(
            "{kind} = {:?}",
            datasets()
                .join("experiments")
                .join(file)
                .display()
                .to_string()
        )
    }

    fn message(r: Result<FitConfig>) -> String {
        match r {
            Ok(_) => "loaded".into(),
            Err(e) => e.to_string(),
        }
    }

    /// A `[saccade]` table that gives one key takes the others' defaults (they were
    /// documented as defaults but required once the table was there).
    #[test]
    fn a_partial_saccade_table_takes_the_other_defaults() {
        let saccade = format!(
            "saccade = [{:?}]",
            datasets()
                .join("experiments/saccade_10.toml")
                .display()
                .to_string()
        );
        let c = load(
            "partial-saccade",
            "saccade",
            "",
            &saccade,
            "[saccade]\nposition_scale_deg = 2.0\n",
        )
        .unwrap();
        let default = SaccadeNorm::default();
        assert_eq!(
            c.saccade,
            SaccadeNorm {
                position_scale_deg: 2.0,
                ..default
            }
        );
        assert_eq!(
            (default.velocity_scale_deg_s, default.sample_interval_s),
            (20.0, 0.005)
        );
    }

    /// So does a `[coupling]` table (every key was required once the table was there).
    #[test]
    fn a_partial_coupling_table_takes_the_other_defaults() {
        let coupling = format!(
            "coupling = {:?}",
            datasets()
                .join("experiments/innervation_maps.toml")
                .display()
                .to_string()
        );
        let c = load(
            "partial-coupling",
            "coupling",
            "",
            &coupling,
            "[coupling]\ntolerance = 0.1\n",
        )
        .unwrap();
        let default = CouplingTarget::default();
        assert_eq!(
            c.coupling,
            CouplingTarget {
                tolerance: 0.1,
                ..default.clone()
            }
        );
        assert_eq!(
            (
                default.elevations_deg,
                default.target_ratio,
                default.settle_s
            ),
            ([-20.0, 20.0], None, 0.5)
        );
    }

    /// A setting of a part the target does not fit is refused, naming the field and the
    /// targets that fit the part (a pursuit config's saccades, a file that does not exist
    /// among them, `[saccade]`, `[coupling]` and the other parts' weights were read and
    /// ignored); the weight of the part the target fits may be given alone.
    #[test]
    fn settings_of_a_part_the_target_does_not_fit_are_refused() {
        let pursuit = experiment("pursuit", "pursuit.toml");
        let cases = [
            (
                format!("{pursuit}\nsaccade = [\"../experiments/does_not_exist.toml\"]"),
                String::new(),
                "field `experiments.saccade`: given, but the `pursuit` target does not fit the \
                 saccade part (the `saccade` and `all` targets do)",
            ),
            (
                format!(
                    "{pursuit}\n{}",
                    experiment("coupling", "innervation_maps.toml")
                ),
                String::new(),
                "field `experiments.coupling`: given, but the `pursuit` target does not fit \
                 the coupling part (the `coupling` and `all` targets do)",
            ),
            (
                pursuit.clone(),
                "[saccade]\nposition_scale_deg = 1.0\nvelocity_scale_deg_s = 20.0\n\
                 sample_interval_s = 0.005\n"
                    .into(),
                "field `[saccade]`: given, but the `pursuit` target",
            ),
            (
                pursuit.clone(),
                "[coupling]\nelevations_deg = [-20.0, 20.0]\ntolerance = 0.05\nsettle_s = 0.5\n"
                    .into(),
                "field `[coupling]`: given, but the `pursuit` target",
            ),
            (
                pursuit.clone(),
                "[weights]\npursuit = 1.0\ncoupling = 2.0\n".into(),
                "field `weights.coupling`: given, but the `pursuit` target",
            ),
        ];
        for (i, (experiments, rest, needle)) in cases.iter().enumerate() {
            let m = message(load(&format!("part{i}"), "pursuit", "", experiments, rest));
            assert!(m.contains(needle), "case {i}: `{needle}` not in: {m}");
            assert!(m.contains(&format!("part{i}.toml")), "case {i}: {m}");
        }
        // a coupling config's pursuit experiment, too
        let m = message(load(
            "coupling-pursuit",
            "coupling",
            "",
            &format!(
                "{}\n{pursuit}",
                experiment("coupling", "innervation_maps.toml")
            ),
            "",
        ));
        assert!(
            m.contains("field `experiments.pursuit`: given, but the `coupling` target"),
            "{m}"
        );
        // the fitted part's weight alone (the others default to 1, unused)
        let c = load(
            "weight",
            "pursuit",
            "",
            &pursuit,
            "[weights]\npursuit = 2.0\n",
        )
        .unwrap();
        assert_eq!(c.weights.pursuit, 2.0);
    }

    /// A solver setting the run's solver does not use is refused, naming it and the
    /// solver that would use it (`particles = 5` with lm gave the same fit as without);
    /// the config's settings of its own solver, when `--solver` replaced it, are returned
    /// to be said, and a setting of the solver given is taken.
    #[test]
    fn solver_settings_the_solver_does_not_use_are_refused() {
        let coupling = experiment("coupling", "innervation_maps.toml");
        let with = |name: &str, top: &str| load(name, "coupling", top, &coupling, "").unwrap();
        let lm = SolverKind::Lm;
        let c = with("lm-particles", "solver = \"lm\"\nparticles = 5");
        let m = c.check_solver_settings(lm).unwrap_err().to_string();
        assert!(
            m.contains(
                "`particles`: given, but the lm solver does not use it (only \
                        particle_swarm does)"
            ),
            "{m}"
        );
        let mut c = with("nm-ftol", "solver = \"nelder_mead\"\nftol = 1e-3");
        let m = c.check_solver_settings(c.solver).unwrap_err().to_string();
        assert!(
            m.contains("`ftol`: given, but the nelder_mead solver"),
            "{m}"
        );
        // --solver lm on it: ftol is the run's solver's
        c.solver = lm;
        assert_eq!(
            c.check_solver_settings(SolverKind::NelderMead).unwrap(),
            Vec::<&str>::new()
        );
        // --solver nelder-mead on an lm config: its ftol and xtol are said
        let mut c = with("lm-tols", "solver = \"lm\"\nftol = 1e-3\nxtol = 1e-3");
        c.solver = SolverKind::NelderMead;
        assert_eq!(c.check_solver_settings(lm).unwrap(), vec!["ftol", "xtol"]);
        // --solver particle-swarm on a config (of the default lm) that sets particles
        let mut c = with("pso", "particles = 4");
        c.solver = SolverKind::ParticleSwarm;
        assert_eq!(c.check_solver_settings(lm).unwrap(), Vec::<&str>::new());
        // ... but particles and lm's tolerances under nelder-mead: particles is no one's here
        let mut c = with("pso-nm", "particles = 4\nftol = 1e-3");
        c.solver = SolverKind::NelderMead;
        let m = c.check_solver_settings(lm).unwrap_err().to_string();
        assert!(m.contains("`particles`"), "{m}");
    }

    /// Every shipped config loads and gives only settings its target and solver use.
    #[test]
    fn shipped_configs_give_only_settings_they_use() {
        let mut n = 0;
        for e in std::fs::read_dir(datasets().join("fit")).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let c = FitConfig::load(&p).unwrap_or_else(|e| panic!("{e}"));
                // nothing its own solver does not use (an error otherwise)
                c.check_solver_settings(c.solver)
                    .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                // under another solver (--solver, as the README runs them), only its own
                // solver's settings go unused, and they are said, not refused
                for other in [
                    SolverKind::Lm,
                    SolverKind::NelderMead,
                    SolverKind::ParticleSwarm,
                ] {
                    if other == c.solver {
                        continue;
                    }
                    let mut o = c.clone();
                    o.solver = other;
                    let not_used = o
                        .check_solver_settings(c.solver)
                        .unwrap_or_else(|e| panic!("{} under {other:?}: {e}", p.display()));
                    assert!(
                        not_used.iter().all(|f| matches!(
                            (c.solver, *f),
                            (SolverKind::Lm, "ftol" | "xtol")
                                | (SolverKind::ParticleSwarm, "particles")
                        )),
                        "{} under {other:?}: {not_used:?}",
                        p.display()
                    );
                }
                n += 1;
            }
        }
        assert!(n >= 5);
    }
}
