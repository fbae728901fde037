//! Experiment definitions: `datasets/experiments/*.toml` (DESIGN §6, STYLE §6.6).
//!
//! An experiment is data, not a code path: a TOML file naming the model, the data to
//! compare with, the time step, the target trajectory, the prescribed activations, the
//! measurement points and the metrics. [`ExperimentDef`] is tagged by `kind`; each kind
//! gets one runner (issue #5), and the time step has no experiment-specific branches.
//!
//! [`ExperimentDef::load`] parses, validates every number (finite, positive where it
//! must be, ordered grids), resolves the referenced files relative to the experiment
//! file and checks that they exist, so a typo fails at load time with the field named.

pub mod maps;
pub mod pursuit;
pub mod runner;
pub mod saccade;
pub mod sop;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};
use crate::spec::MuscleName;
use crate::stretch::Segment;
use crate::track::{MAX_STEPS, MAX_TIME_STEP_S};

/// Longest activation or deactivation time constant an experiment may give \[s\]:
/// muscle activation takes milliseconds (the UPAT eye model's 5 ms; limb muscles' are
/// 10–50 ms), so a second is a value typed in ms (5.0 ran, and the fixation failed with
/// a message about the feedback gain).
pub const MAX_ACTIVATION_TIME_CONSTANT_S: f64 = 1.0;

/// Settings of the innervation QP (paper Eq. 4–6, DESIGN §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InnervationSettings {
    /// Weight of the velocity-tracking term w_x \[1\] (the shipped experiments: 1).
    pub w_velocity: f64,
    /// Weight of the activation term w_a \[1\] (the shipped experiments: 1e-3).
    pub w_activation: f64,
    /// Minimal activation a0_i of every muscle in its ON range \[1\] (the shipped
    /// experiments: 0.05).
    pub a0: f64,
    /// OFF-direction velocity at which the lower bound vanishes, v_max \[deg/s\] (the
    /// shipped experiments: 20).
    pub v_max_deg_s: f64,
    /// OFF-direction position at which the lower bound vanishes, p_max \[deg\] (the
    /// shipped experiments: 30).
    pub p_max_deg: f64,
    /// Gain of the orientation-error feedback added to the target velocity \[1/s\].
    pub feedback_gain_per_s: f64,
    /// Activation time constant τ_a of first-order activation dynamics \[s\], or none
    /// (absent from the file): how fast a muscle the QP solves can be switched on. Without
    /// it, and without [`deactivation_time_constant_s`](Self::deactivation_time_constant_s),
    /// the QP sets each step's activations freely in their bounds, as paper Eq. 4–6 do.
    /// With them the QP chooses the neural excitation u ∈ \[0, 1\] of every muscle it
    /// solves and the activation follows ȧ = (u − a)/τ, τ = τ_a when rising and τ_d when
    /// falling, exactly over the step: the step's activation is bounded to what the
    /// previous one can reach ([`crate::innervation::activation_bounds`]). The shipped
    /// experiments set τ_a = 5 ms, the UPAT OpenSim eye model's (Filip et al. 2018).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation_time_constant_s: Option<f64>,
    /// Deactivation time constant τ_d \[s\], or none: a muscle can then be switched off
    /// within one step, as in the paper (an antagonist drops to zero at saccade onset,
    /// Fig. 8(c)). The shipped experiments leave it out; the UPAT model uses 5 ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deactivation_time_constant_s: Option<f64>,
}

/// What the simulation is compared with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Compare {
    /// Data file, relative to the experiment file.
    pub data: String,
    /// The metrics the run is compared by, among [`ExperimentKind::compared_metrics`]:
    /// the runner writes every metric of its kind into `metrics.json`, with this list as
    /// `compare_metrics`, and `report --compare-with` (the nightly regression check)
    /// compares the listed ones only.
    pub metrics: Vec<String>,
}

/// Smooth pursuit with LR/MR segment strain (paper §3.1, Piccirelli et al. 2007).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PursuitDef {
    /// Horizontal excursion: the eye moves from +amplitude (abduction) to −amplitude \[deg\].
    pub amplitude_deg: f64,
    /// Duration of the movement, half a sinusoid period \[s\].
    pub duration_s: f64,
    /// Interval between MRI frames \[s\] (70 ms, DERIVED from Piccirelli 2007).
    pub frame_interval_s: f64,
    /// Number of MRI frames (15).
    pub n_frames: usize,
    /// Time the eye holds the start position before the movement \[s\].
    pub settle_s: f64,
    /// Muscles whose segments are tracked.
    pub muscles: Vec<MuscleName>,
    /// Segment names, anterior to posterior; equal lengths split in primary position.
    pub segments: Vec<String>,
    /// Reference state of the stretch ratio: `"frame1"`, the start of the movement, the
    /// only one supported. The paper's text does not say which state the ratios are
    /// relative to; frame 1 is ASSUMED (`datasets/piccirelli2007/README.md`).
    pub stretch_reference: String,
    /// The path that is split into the segments: `"belly_and_tendon"` (default), the
    /// global-layer belly and its tendon from the origin to the insertion, the paper's
    /// "EOM path" (§3.1: "the anterior part contains more tendinous tissue"), or
    /// `"belly"`, the belly alone, origin to belly–tendon junction (closer to an MRI path
    /// whose insertional end lies posterior to the insertion, as the paper says of
    /// Piccirelli's). See [`crate::experiment::pursuit`].
    #[serde(default = "default_segment_path")]
    pub segment_path: String,
}

/// The pursuit's default [`PursuitDef::segment_path`].
fn default_segment_path() -> String {
    "belly_and_tendon".into()
}

/// The values [`PursuitDef::segment_path`] takes.
pub const SEGMENT_PATHS: [&str; 2] = ["belly", "belly_and_tendon"];

/// An abducting saccade driven by abducens firing (paper §3.2, Sylvestre & Cullen 1999).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaccadeDef {
    /// Saccade amplitude (abduction) \[deg\].
    pub amplitude_deg: f64,
    /// Start horizontal position \[deg\].
    pub start_h_deg: f64,
    /// Elevation held during the saccade \[deg\].
    pub elevation_deg: f64,
    /// Dai et al. (2016) waveform peak-velocity parameter η \[deg/s\] (MODELLED stand-in).
    pub eta_deg_s: f64,
    /// Dai et al. (2016) waveform curvature parameter c \[deg\].
    pub c_deg: f64,
    /// Velocity threshold that defines onset and offset \[deg/s\].
    pub onset_threshold_deg_s: f64,
    /// First sample relative to onset \[ms\].
    pub t_start_ms: f64,
    /// Last sample relative to onset \[ms\].
    pub t_end_ms: f64,
    /// Abducens firing-rate model FR = b + kE + rĖ: b \[spikes/s\].
    pub fr_b: f64,
    /// k \[(spikes/s)/deg\].
    pub fr_k: f64,
    /// r \[(spikes/s)/(deg/s)\].
    pub fr_r: f64,
    /// The muscle driven by the scaled firing rate in the second run: the LR, which the
    /// abducens motoneurons innervate (any other is refused; the field records it).
    pub prescribed: MuscleName,
    /// Metric window relative to onset, `\[start, end\]` \[ms\].
    #[serde(deserialize_with = "crate::spec::exact::value")]
    pub metric_window_ms: [f64; 2],
    /// Time the eye fixates the trace's first sample before the saccade \[s\].
    pub settle_s: f64,
}

/// A gaze grid (degrees, Fick: horizontal abduction +, vertical elevation +).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeGrid {
    /// Horizontal positions \[deg\], strictly increasing.
    pub h_deg: Vec<f64>,
    /// Vertical positions \[deg\], strictly increasing.
    pub v_deg: Vec<f64>,
}

impl GazeGrid {
    /// The grid's gazes (h, v) \[deg\], vertical-major: every horizontal position of the
    /// lowest row first (the order of every grid runner's output).
    pub fn gazes(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.v_deg
            .iter()
            .flat_map(|&v| self.h_deg.iter().map(move |&h| (h, v)))
    }

    /// Number of gazes.
    pub fn len(&self) -> usize {
        self.h_deg.len() * self.v_deg.len()
    }

    /// Whether the grid has no gaze.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Superior oblique palsy (paper §3.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SopDef {
    /// Fixation grid.
    pub grid: GazeGrid,
    /// The palsied muscle, whose activation is set to zero.
    pub palsied: MuscleName,
    /// Time to let the fixation settle before the palsy, and the shortest palsy run \[s\].
    pub settle_s: f64,
    /// The palsy run ends once the eye's angular speed has stayed below this for
    /// [`crate::track::REST_WINDOW_S`] \[deg/s\] (default 0.01).
    #[serde(default = "default_rest_speed_deg_s")]
    pub rest_speed_deg_s: f64,
    /// ... or after this long, and the gaze is then reported as not at rest \[s\]
    /// (default 10).
    #[serde(default = "default_max_settle_s")]
    pub max_settle_s: f64,
}

fn default_rest_speed_deg_s() -> f64 {
    0.01
}

fn default_max_settle_s() -> f64 {
    10.0
}

/// Static innervation maps (paper Fig. 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapsDef {
    /// Fixation grid.
    pub grid: GazeGrid,
    /// Time to let each fixation settle \[s\].
    pub settle_s: f64,
}

/// The oculomotor range every gaze of an experiment must lie in, ±45° in each Fick
/// angle \[deg\] (grids, pursuit excursions, saccade start and end, elevations).
pub const OCULOMOTOR_RANGE_DEG: f64 = 45.0;

/// The metrics a pursuit's `compare.metrics` may name
/// ([`ExperimentKind::compared_metrics`]).
pub const PURSUIT_COMPARED_METRICS: [&str; 5] = [
    "mpd_percent",
    "rms_sd_residual",
    "max_tracking_error_deg",
    "max_vertical_error_deg",
    "max_listing_torsion_deg",
];

/// The metrics a saccade's `compare.metrics` may name
/// ([`ExperimentKind::compared_metrics`]).
pub const SACCADE_COMPARED_METRICS: [&str; 5] = [
    "position_rmse_deg",
    "vertical_rmse_deg",
    "velocity_rmse_deg_s",
    "peak_velocity_diff_deg_s",
    "max_torsion_error_deg",
];

/// The experiment-specific part, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExperimentKind {
    /// Smooth pursuit (§3.1).
    Pursuit(PursuitDef),
    /// Saccade (§3.2).
    Saccade(SaccadeDef),
    /// Superior oblique palsy (§3.3).
    Sop(SopDef),
    /// Innervation maps (Fig. 5).
    InnervationMaps(MapsDef),
}

impl ExperimentKind {
    /// The metrics of `metrics.json` that compare the run with its data, by kind (what
    /// `compare.metrics` may name); none for the kinds that compare with no data.
    pub fn compared_metrics(&self) -> &'static [&'static str] {
        match self {
            ExperimentKind::Pursuit(_) => &PURSUIT_COMPARED_METRICS,
            ExperimentKind::Saccade(_) => &SACCADE_COMPARED_METRICS,
            ExperimentKind::Sop(_) | ExperimentKind::InnervationMaps(_) => &[],
        }
    }
}

/// A complete experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentDef {
    /// Experiment name (used for output folders).
    pub name: String,
    /// One-paragraph description, with the paper section.
    pub description: String,
    /// Model file, relative to the experiment file.
    pub model: String,
    /// Changes to the model file for this experiment (a model hypothesis, e.g.
    /// `layers.orbital_layer_inserts_on_pulley = true`): merged key by key into the model
    /// file's tables before it is parsed and validated, so an unknown key or a bad value
    /// is an error naming it. See [`ExperimentDef::model_spec`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_overrides: Option<toml::Table>,
    /// Time step h \[s\].
    pub dt_s: f64,
    /// Innervation solver settings.
    pub innervation: InnervationSettings,
    /// Data to compare with, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compare: Option<Compare>,
    /// The experiment itself.
    pub experiment: ExperimentKind,
    /// Where the definition was read from (not part of the file).
    #[serde(skip)]
    pub path: PathBuf,
    /// The model fields changed from the command line (`sim run --set FIELD=VALUE`, see
    /// [`ExperimentDef::set_model_fields`]), as given; already merged into
    /// [`model_overrides`](Self::model_overrides). Not part of the file, so the runs
    /// record them (`metrics.json` `model_set`, and every table's inputs line).
    #[serde(skip)]
    pub model_set: Vec<String>,
}

impl ExperimentDef {
    /// Reads and validates an experiment file.
    ///
    /// # Errors
    /// [`SimError::Io`], [`SimError::Parse`] or [`SimError::Invalid`] naming the field.
    pub fn load(path: &Path) -> Result<ExperimentDef> {
        let text = crate::table::read_text(path).map_err(SimError::io(path))?;
        Self::parse(path, &text)
    }

    /// Parses and validates experiment text as if read from `path`.
    ///
    /// # Errors
    /// As [`ExperimentDef::load`].
    pub fn parse(path: &Path, text: &str) -> Result<ExperimentDef> {
        let mut def: ExperimentDef = toml::from_str(text).map_err(|e| SimError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        def.path = path.to_path_buf();
        def.validate()?;
        Ok(def)
    }

    /// Changes model fields for this run, `FIELD=VALUE` each
    /// ([`crate::spec::add_assignment`]: a dotted path of the model file's keys and a
    /// TOML value, which replaces a sourced field's `value` and keeps its range): merged
    /// into [`model_overrides`](Self::model_overrides) after the file's own, and kept as
    /// given in [`model_set`](Self::model_set). The changed model is validated here, so a
    /// value outside its field's range is refused before anything runs.
    ///
    /// # Errors
    /// As [`crate::spec::add_assignment`]; the model file's read and parse errors; and
    /// the changed model's validation error, which names the field and says it came with
    /// `--set`.
    pub fn set_model_fields(&mut self, assignments: &[String]) -> Result<()> {
        if assignments.is_empty() {
            return Ok(());
        }
        let model_path = self.model_path();
        let set = crate::spec::assignments_table(
            &model_path,
            self.model_overrides.as_ref(),
            assignments,
        )?;
        self.model_set.extend(assignments.iter().cloned());
        // (an error then says the values came with --set, and names the experiment's
        // model_overrides only if it has its own)
        let set_note = crate::spec::set_note(&self.model_set);
        let applied = match &self.model_overrides {
            Some(_) => format!("{} {set_note}", crate::spec::overrides_note(&self.path)),
            None => set_note,
        };
        let overrides = self.model_overrides.get_or_insert_default();
        crate::spec::merge_tables(overrides, &set);
        crate::spec::ModelSpec::load_merged(&model_path, overrides, &applied).map(|_| ())
    }

    /// Path of the model file.
    pub fn model_path(&self) -> PathBuf {
        self.resolve(&self.model)
    }

    /// The experiment's model: the model file with [`model_overrides`](Self::model_overrides)
    /// applied, validated.
    ///
    /// # Errors
    /// As [`crate::spec::ModelSpec::load_with_overrides`].
    pub fn model_spec(&self) -> Result<crate::spec::ModelSpec> {
        crate::spec::ModelSpec::load_with_overrides(
            &self.model_path(),
            self.model_overrides.as_ref(),
            &self.path,
        )
    }

    /// Path of the comparison data file, if any.
    pub fn data_path(&self) -> Option<PathBuf> {
        self.compare.as_ref().map(|c| self.resolve(&c.data))
    }

    fn resolve(&self, rel: &str) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
            .join(rel)
    }

    /// A short name of the kind, e.g. `"pursuit"`.
    pub fn kind_name(&self) -> &'static str {
        match self.experiment {
            ExperimentKind::Pursuit(_) => "pursuit",
            ExperimentKind::Saccade(_) => "saccade",
            ExperimentKind::Sop(_) => "sop",
            ExperimentKind::InnervationMaps(_) => "innervation_maps",
        }
    }

    fn validate(&self) -> Result<()> {
        let err = |field: &str, msg: String| SimError::invalid(&self.path, field, msg);
        let positive = |field: &str, x: f64| -> Result<()> {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(err(field, format!("{x:?}: expected a finite value > 0")))
            }
        };
        let non_negative = |field: &str, x: f64| -> Result<()> {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(err(field, format!("{x:?}: expected a finite value >= 0")))
            }
        };
        let finite = |field: &str, x: f64| -> Result<()> {
            if x.is_finite() {
                Ok(())
            } else {
                Err(err(field, format!("{x:?} is not a finite number")))
            }
        };
        if let Some(problem) = crate::spec::dir_name_problem(&self.name) {
            return Err(err("name", problem));
        }
        positive("dt_s", self.dt_s)?;
        if self.dt_s > MAX_TIME_STEP_S {
            return Err(err(
                "dt_s",
                format!(
                    "{:?} s: larger than {:?} s, the step the plant is validated at (larger steps give wrong forces: sim::track::MAX_TIME_STEP_S)",
                    self.dt_s, MAX_TIME_STEP_S
                ),
            ));
        }
        if let Some(m) = crate::table::not_a_file(&self.model_path()) {
            return Err(err("model", m));
        }
        if let Some(c) = &self.compare {
            if let Some(m) = crate::table::not_a_file(&self.resolve(&c.data)) {
                return Err(err("compare.data", m));
            }
            if c.metrics.is_empty() {
                return Err(err("compare.metrics", "name at least one metric".into()));
            }
        }
        let i = &self.innervation;
        positive("innervation.w_velocity", i.w_velocity)?;
        // (the QP's Hessian is w_velocity·HᵀH + w_activation·I: without the second term
        // it is singular wherever H has fewer rows than muscles, i.e. always)
        positive("innervation.w_activation", i.w_activation)?;
        non_negative("innervation.a0", i.a0)?;
        if i.a0 >= 1.0 {
            return Err(err(
                "innervation.a0",
                format!(
                    "{:?}: expected < 1 (upper bound of every activation is 1)",
                    i.a0
                ),
            ));
        }
        positive("innervation.v_max_deg_s", i.v_max_deg_s)?;
        positive("innervation.p_max_deg", i.p_max_deg)?;
        non_negative("innervation.feedback_gain_per_s", i.feedback_gain_per_s)?;
        // (the feedback adds gain × error to the target velocity: beyond 1/dt it asks
        // each step for more than the whole error, and the loop overshoots; 1e9 ran)
        if i.feedback_gain_per_s * self.dt_s > 1.0 {
            return Err(err(
                "innervation.feedback_gain_per_s",
                format!(
                    "{:?} /s: more than 1/dt_s = {} /s, so each step would be asked to \
                     correct more than the whole orientation error",
                    i.feedback_gain_per_s,
                    crate::table::readable(1.0 / self.dt_s)
                ),
            ));
        }
        for (field, tau) in [
            (
                "innervation.activation_time_constant_s",
                i.activation_time_constant_s,
            ),
            (
                "innervation.deactivation_time_constant_s",
                i.deactivation_time_constant_s,
            ),
        ] {
            if let Some(tau) = tau {
                positive(field, tau)?;
                if tau > MAX_ACTIVATION_TIME_CONSTANT_S {
                    return Err(err(
                        field,
                        format!(
                            "{tau:?} s: longer than {MAX_ACTIVATION_TIME_CONSTANT_S} s (muscle \
                             activation takes milliseconds, the UPAT model's 5 ms: a value in \
                             ms?)"
                        ),
                    ));
                }
            }
        }
        let grid = |field: &str, g: &GazeGrid| -> Result<()> {
            for (name, xs) in [("h_deg", &g.h_deg), ("v_deg", &g.v_deg)] {
                if xs.is_empty() {
                    return Err(err(&format!("{field}.{name}"), "must not be empty".into()));
                }
                for (k, x) in xs.iter().enumerate() {
                    finite(&format!("{field}.{name}"), *x)?;
                    if x.abs() > OCULOMOTOR_RANGE_DEG {
                        return Err(err(
                            &format!("{field}.{name}"),
                            format!(
                                "{x:?} deg: outside the +/-{OCULOMOTOR_RANGE_DEG} deg oculomotor range"
                            ),
                        ));
                    }
                    if k > 0 && *x <= xs[k - 1] {
                        return Err(err(
                            &format!("{field}.{name}"),
                            format!("not strictly increasing at index {k}"),
                        ));
                    }
                }
            }
            Ok(())
        };
        match &self.experiment {
            ExperimentKind::Pursuit(p) => {
                positive("experiment.amplitude_deg", p.amplitude_deg)?;
                if p.amplitude_deg > OCULOMOTOR_RANGE_DEG {
                    return Err(err(
                        "experiment.amplitude_deg",
                        format!(
                            "{:?} deg: beyond the +/-{OCULOMOTOR_RANGE_DEG} deg oculomotor range",
                            p.amplitude_deg
                        ),
                    ));
                }
                positive("experiment.duration_s", p.duration_s)?;
                positive("experiment.frame_interval_s", p.frame_interval_s)?;
                non_negative("experiment.settle_s", p.settle_s)?;
                if p.n_frames < 2 {
                    return Err(err(
                        "experiment.n_frames",
                        format!("{}: need at least 2 frames", p.n_frames),
                    ));
                }
                // the frames are recorded at step boundaries and reported at the
                // protocol's times: they must be the same (dt_s = 0.009 recorded frame 2
                // at 72 ms and called it 70 ms)
                let steps = p.frame_interval_s / self.dt_s;
                if (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
                    return Err(err(
                        "dt_s",
                        format!(
                            "{:?} s: the frame interval experiment.frame_interval_s = {:?} s is \
                             {steps:.3} steps of it, not a whole number, so the frames would \
                             be recorded off their times",
                            self.dt_s, p.frame_interval_s
                        ),
                    ));
                }
                if p.frame_interval_s * (p.n_frames - 1) as f64 > p.duration_s + 1e-12 {
                    return Err(err(
                        "experiment.n_frames",
                        format!(
                            "{} frames every {} s run past the {} s movement",
                            p.n_frames, p.frame_interval_s, p.duration_s
                        ),
                    ));
                }
                if p.muscles.is_empty() {
                    return Err(err("experiment.muscles", "name at least one muscle".into()));
                }
                if let Some(m) = crate::table::first_repeated(&p.muscles) {
                    return Err(err("experiment.muscles", format!("{m} is listed twice")));
                }
                if let Some(m) = p.muscles.iter().find(|m| !m.is_rectus()) {
                    return Err(err(
                        "experiment.muscles",
                        format!("{m}: only the recti have a global-layer belly to split"),
                    ));
                }
                // the thirds of the paper and of the stretch tables, anterior to posterior
                let thirds: Vec<&str> = Segment::ALL.iter().map(|s| s.as_str()).collect();
                if p.segments != thirds {
                    return Err(err(
                        "experiment.segments",
                        format!(
                            "{:?}: expected {thirds:?}, the three equal thirds of the path in \
                             primary position that the stretch tables and the paper's metric use",
                            p.segments
                        ),
                    ));
                }
                if !SEGMENT_PATHS.contains(&p.segment_path.as_str()) {
                    return Err(err(
                        "experiment.segment_path",
                        format!(
                            "`{}`: expected one of {}",
                            p.segment_path,
                            SEGMENT_PATHS.map(|s| format!("\"{s}\"")).join(", ")
                        ),
                    ));
                }
                if p.stretch_reference != "frame1" {
                    return Err(err(
                        "experiment.stretch_reference",
                        format!("`{}`: only \"frame1\" is supported", p.stretch_reference),
                    ));
                }
            }
            ExperimentKind::Saccade(s) => {
                // the abducens motoneurons innervate the LR, the agonist of an abducting
                // saccade: their firing rate prescribed to another muscle (accepted
                // before 2026-12-24) drives it with a signal it does not receive
                if s.prescribed != MuscleName::LR {
                    return Err(err(
                        "experiment.prescribed",
                        format!(
                            "{}: the abducens firing rate drives the LR (an abducting \
                             saccade's agonist, Wei 2010 §3.2); another muscle does not \
                             receive it",
                            s.prescribed
                        ),
                    ));
                }
                positive("experiment.amplitude_deg", s.amplitude_deg)?;
                finite("experiment.start_h_deg", s.start_h_deg)?;
                finite("experiment.elevation_deg", s.elevation_deg)?;
                positive("experiment.eta_deg_s", s.eta_deg_s)?;
                positive("experiment.c_deg", s.c_deg)?;
                positive("experiment.onset_threshold_deg_s", s.onset_threshold_deg_s)?;
                for (field, gaze) in [
                    ("experiment.start_h_deg", s.start_h_deg),
                    ("experiment.amplitude_deg", s.start_h_deg + s.amplitude_deg),
                    ("experiment.elevation_deg", s.elevation_deg),
                ] {
                    if gaze.abs() > OCULOMOTOR_RANGE_DEG {
                        return Err(err(
                            field,
                            format!(
                                "the saccade reaches {gaze:?} deg, outside the \
                                 +/-{OCULOMOTOR_RANGE_DEG} deg oculomotor range"
                            ),
                        ));
                    }
                }
                finite("experiment.t_start_ms", s.t_start_ms)?;
                finite("experiment.t_end_ms", s.t_end_ms)?;
                if s.t_end_ms <= s.t_start_ms {
                    return Err(err(
                        "experiment.t_end_ms",
                        format!("{:?} <= t_start_ms {:?}", s.t_end_ms, s.t_start_ms),
                    ));
                }
                for (name, x) in [("fr_b", s.fr_b), ("fr_k", s.fr_k), ("fr_r", s.fr_r)] {
                    finite(&format!("experiment.{name}"), x)?;
                }
                if s.fr_k == 0.0 {
                    return Err(err(
                        "experiment.fr_k",
                        "must not be 0: the affine scaling divides by k times the amplitude".into(),
                    ));
                }
                positive("experiment.settle_s", s.settle_s)?;
                let [a, b] = s.metric_window_ms;
                if !(a.is_finite() && b.is_finite() && a < b) {
                    return Err(err(
                        "experiment.metric_window_ms",
                        format!("[{a:?}, {b:?}]: expected finite start < end"),
                    ));
                }
                // (a window without two samples gives no metric: [10.1, 10.4] ms at 0.5 ms
                // steps held none, and the RMSEs of nothing, -0, read as a perfect run)
                if (b - a) * 1e-3 < 2.0 * self.dt_s {
                    return Err(err(
                        "experiment.metric_window_ms",
                        format!(
                            "[{a:?}, {b:?}] ms is shorter than two time steps of dt_s = {:?} s: \
                             too few samples for its metrics",
                            self.dt_s
                        ),
                    ));
                }
                if a < s.t_start_ms || b > s.t_end_ms {
                    return Err(err(
                        "experiment.metric_window_ms",
                        format!(
                            "[{a:?}, {b:?}] reaches outside the trace's [t_start_ms, t_end_ms] = \
                             [{:?}, {:?}]",
                            s.t_start_ms, s.t_end_ms
                        ),
                    ));
                }
            }
            ExperimentKind::Sop(s) => {
                grid("experiment.grid", &s.grid)?;
                positive("experiment.settle_s", s.settle_s)?;
                positive("experiment.rest_speed_deg_s", s.rest_speed_deg_s)?;
                positive("experiment.max_settle_s", s.max_settle_s)?;
                if s.max_settle_s < s.settle_s {
                    return Err(err(
                        "experiment.max_settle_s",
                        format!("{} < settle_s {}", s.max_settle_s, s.settle_s),
                    ));
                }
            }
            ExperimentKind::InnervationMaps(m) => {
                grid("experiment.grid", &m.grid)?;
                positive("experiment.settle_s", m.settle_s)?;
            }
        }
        // the comparison: only for a kind that compares, with metrics its runner writes
        if let Some(c) = &self.compare {
            let known = self.experiment.compared_metrics();
            if known.is_empty() {
                return Err(err(
                    "compare",
                    format!("a {} experiment compares with no data", self.kind_name()),
                ));
            }
            if let Some(m) = crate::table::first_repeated(&c.metrics) {
                return Err(err("compare.metrics", format!("`{m}` is listed twice")));
            }
            if let Some(m) = c.metrics.iter().find(|m| !known.contains(&m.as_str())) {
                return Err(err(
                    "compare.metrics",
                    format!(
                        "`{m}` is not a metric of a {} run (it writes: {})",
                        self.kind_name(),
                        known.join(", ")
                    ),
                ));
            }
        }
        // the whole run, all its parts: at most MAX_STEPS steps
        let steps = self.simulated_s() / self.dt_s;
        if steps.is_nan() || steps > MAX_STEPS {
            return Err(err(
                "experiment",
                format!(
                    "{steps:.3e} steps of dt_s = {:?} s in all ({:.3e} s simulated): more than \
                     {MAX_STEPS:e}; check the durations, the grid and dt_s",
                    self.dt_s,
                    self.simulated_s()
                ),
            ));
        }
        Ok(())
    }

    /// The simulated time of the whole experiment at most \[s\]: the settling and the
    /// movement of a pursuit, the fixation and both runs of a saccade, each grid point's
    /// fixation (and, for the SOP, its palsy run to rest at most).
    pub fn simulated_s(&self) -> f64 {
        match &self.experiment {
            ExperimentKind::Pursuit(p) => p.settle_s + p.duration_s,
            ExperimentKind::Saccade(s) => s.settle_s + 2.0 * (s.t_end_ms - s.t_start_ms) * 1e-3,
            ExperimentKind::Sop(s) => s.grid.len() as f64 * (s.settle_s + s.max_settle_s),
            ExperimentKind::InnervationMaps(m) => m.grid.len() as f64 * m.settle_s,
        }
    }
}
