//! Forward simulation with prescribed activations: what `sim simulate` runs (issue #4).
//!
//! Reads a compiled [`Model`] and an [`ActivationSchedule`] (piecewise-linear in time,
//! from a CSV with `t_s` and one column per muscle, or the model's primary-position
//! activations), steps the plant, and records a tidy trajectory: time, eye position in
//! Fick coordinates, angular velocity, each muscle's force at its insertion, each
//! rectus's pulley displacement along its axis and the largest constraint violation.

use std::path::Path;
use std::time::Instant;

use crate::error::{Result, SimError};
use crate::frame::to_fick;
use crate::insertion::InsertionForces;
use crate::model::Model;
use crate::pulley_travel::PulleyTravel;
use crate::spec::MuscleName;
use crate::state::State;
use crate::step::{StepInput, step};
use crate::table::{CsvText, Table};
use crate::track::{MAX_STEPS, MAX_TIME_STEP_S};
use crate::units::{DEG, GF, MM};
use crate::workspace::Workspace;

/// Activations over time, linear between samples and held beyond the ends.
#[derive(Debug, Clone, PartialEq)]
pub struct ActivationSchedule {
    /// Sample times \[s\], strictly increasing.
    pub t_s: Vec<f64>,
    /// Activations at each sample, [`MuscleName::ALL`] order \[1\].
    pub a: Vec<[f64; 6]>,
}

impl ActivationSchedule {
    /// A constant schedule.
    pub fn constant(a: [f64; 6]) -> Self {
        ActivationSchedule {
            t_s: vec![0.0],
            a: vec![a],
        }
    }

    /// Reads a CSV with columns `t_s, LR, MR, SR, IR, SO, IO`.
    ///
    /// # Errors
    /// [`SimError::Table`] naming the file, row and column for a missing or extra column,
    /// a non-finite value, an activation outside \[0, 1\] or non-increasing times.
    pub fn load(path: &Path) -> Result<Self> {
        let mut cols = vec!["t_s"];
        cols.extend(MuscleName::ALL.iter().map(|m| m.as_str()));
        let t = Table::read(path, &cols, &[])?;
        if t.is_empty() {
            return Err(SimError::Table {
                path: path.to_path_buf(),
                location: "row 1".into(),
                message: "no data rows".into(),
            });
        }
        let mut out = ActivationSchedule {
            t_s: Vec::new(),
            a: Vec::new(),
        };
        for r in 0..t.len() {
            let ts = t.f64(r, "t_s")?;
            if let Some(&prev) = out.t_s.last().filter(|&&prev| ts <= prev) {
                return Err(SimError::Table {
                    path: path.to_path_buf(),
                    location: format!("row {}, column `t_s`", r + 1),
                    message: format!("{ts:?} is not after the previous time {prev:?}"),
                });
            }
            let mut a = [0.0; 6];
            for m in MuscleName::ALL {
                let v = t.f64(r, m.as_str())?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(SimError::Table {
                        path: path.to_path_buf(),
                        location: format!("row {}, column `{m}`", r + 1),
                        message: format!("activation {v:?} is not in [0, 1]"),
                    });
                }
                a[m.index()] = v;
            }
            out.t_s.push(ts);
            out.a.push(a);
        }
        Ok(out)
    }

    /// Activations at time `t`: linear between the rows, held at the first row before
    /// it and at the last row after it (a run longer than the schedule holds its end).
    pub fn at(&self, t: f64) -> [f64; 6] {
        let k = self.t_s.partition_point(|&x| x <= t);
        if k == 0 {
            return self.a[0];
        }
        if k >= self.t_s.len() {
            return self.a[self.a.len() - 1];
        }
        let w = (t - self.t_s[k - 1]) / (self.t_s[k] - self.t_s[k - 1]);
        let mut out = [0.0; 6];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.a[k - 1][i] * (1.0 - w) + self.a[k][i] * w;
        }
        out
    }
}

/// What a simulation produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The trajectory table as CSV text.
    pub csv: String,
    /// Steps taken.
    pub steps: usize,
    /// Wall time of the stepping \[s\].
    pub wall_s: f64,
    /// Largest constraint violation over the run \[m\].
    pub max_violation: f64,
    /// The pulleys' extremes over every step ([`PulleyTravel`]).
    pub pulley_travel: PulleyTravel,
    /// Each muscle's largest insertion force over every step \[N\], [`MuscleName::ALL`]
    /// order.
    pub max_force: [f64; 6],
}

/// A muscle force beyond this many times the muscle's F_max is warned of by `sim
/// simulate` (ASSUMED plausibility bound: the active curve peaks at F_max, the passive
/// one reaches 1.7 F_max at 1.6 l_opt, and the eccentric force–velocity branch adds less
/// than a factor of 2). Activations switched between 0 and 1 at every step drove the
/// LR's to 87 F_max with a smooth-looking eye trace, every second step to 160 F_max:
/// the linearly implicit step does not resolve such jumps (every fifth step it does, 0.6
/// F_max). The innervation experiments bound the activations' rise
/// (`activation_time_constant_s`); a prescribed schedule is the user's.
pub const FORCE_WARNING_OVER_F_MAX: f64 = 5.0;

impl Trajectory {
    /// The muscles whose largest force exceeded [`FORCE_WARNING_OVER_F_MAX`] × F_max:
    /// (muscle, largest force, F_max) \[N\].
    pub fn implausible_forces(&self, model: &Model) -> Vec<(MuscleName, f64, f64)> {
        MuscleName::ALL
            .iter()
            .zip(&self.max_force)
            .filter_map(|(&m, &f)| {
                let f_max = model.muscles[m.index()].f_max;
                (f > FORCE_WARNING_OVER_F_MAX * f_max).then_some((m, f, f_max))
            })
            .collect()
    }
}

/// Decimals of the recorded times at time step `h` \[s\]: three digits below the
/// step's leading one, at least to the ns (more for a step under 1 µs), so that
/// consecutive rows never print the same time.
fn time_decimals(h: f64) -> usize {
    // (a step is finite and > 0, `Model::with_time_step`, so the logarithm is finite)
    let step_digit = (-h.log10()).ceil().clamp(0.0, 330.0) as usize;
    (step_digit + 3).max(9)
}

/// Simulates `duration_s` from the primary state, recording every `record_every` steps.
///
/// # Errors
/// As [`step`] (non-finite state, failed factorisation, divergence), naming the step.
pub fn simulate(
    model: &Model,
    schedule: &ActivationSchedule,
    duration_s: f64,
    record_every: usize,
) -> Result<Trajectory> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(SimError::model(
            "simulate",
            format!("duration {duration_s:?} s must be finite and > 0"),
        ));
    }
    let h = model.opt.h;
    if h > MAX_TIME_STEP_S {
        return Err(SimError::model(
            "simulate",
            format!(
                "time step {h:?} s is larger than {MAX_TIME_STEP_S:?} s, the step the plant is validated at (larger steps give wrong forces: sim::track::MAX_TIME_STEP_S)"
            ),
        ));
    }
    // a whole number of steps, at least one, so that the run ends at the duration asked
    // (too many steps first: a duration of 1e308 s, infinitely many steps of 1 ms, was
    // called not a whole number of them)
    let steps = (duration_s / h).round();
    if steps > MAX_STEPS {
        return Err(SimError::model(
            "simulate",
            format!(
                "duration {duration_s:?} s is {steps:.3e} steps of {h:?} s, more than {MAX_STEPS:e}"
            ),
        ));
    }
    if steps < 1.0 || (steps * h - duration_s).abs() > 1e-9 * duration_s.max(h) {
        return Err(SimError::model(
            "simulate",
            format!("duration {duration_s:?} s is not a whole number of time steps of {h:?} s"),
        ));
    }
    if record_every == 0 {
        return Err(SimError::model(
            "simulate",
            "recording every 0 steps: expected every N >= 1 steps",
        ));
    }
    let mut state = State::primary(model);
    let mut ws = Workspace::new(model)?;
    let mut header = vec![
        "t_s".to_string(),
        "h_fick_deg".into(),
        "v_fick_deg".into(),
        "t_fick_deg".into(),
        "omega_x_deg_s".into(),
        "omega_y_deg_s".into(),
        "omega_z_deg_s".into(),
    ];
    for m in MuscleName::ALL {
        header.push(format!("force_{m}_gf"));
    }
    for m in &model.muscles {
        if m.pulley.is_some() {
            header.push(format!("pulley_{}_mm", m.name));
        }
    }
    header.push("max_violation_mm".into());
    for m in MuscleName::ALL {
        header.push(format!("a_{m}"));
    }
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let banner = [format!(
        "sim simulate: model `{}`, h = {} s; eye position in Fick coordinates (abduction, elevation, extorsion +); omega in the orbit frame; force = what each muscle pulls on the globe with at its insertion (sim::insertion); pulley = displacement along its axis from primary; a_<muscle> = the activation applied over the step that ends at the row: the schedule's value at the step's start, held over the step (finer detail of the schedule is not seen)",
        model.name, model.opt.h
    )];
    let banner_refs: Vec<&str> = banner.iter().map(String::as_str).collect();
    let mut csv = CsvText::new(&banner_refs, &header_refs);
    let n = steps as usize;
    let every = record_every;
    let t0 = Instant::now();
    let mut max_violation = 0.0_f64;
    // pulley positions along their axes from the primary state's (every step, against
    // the travel limits; the recorded rows print them)
    let mut travel = PulleyTravel::new(model)?;
    let mut insertion = InsertionForces::new(model);
    let mut max_force = [0.0_f64; 6];
    let time_decimals = time_decimals(model.opt.h);
    let mut record = |state: &State,
                      violation: f64,
                      pulleys: &[f64],
                      forces: &[f64; 6],
                      applied: &[f64; 6]|
     -> Result<()> {
        let f = to_fick(&state.globe_q);
        let mut row = vec![
            // (trimmed, to the ns or finer: 4 decimals repeated times at steps under
            // 0.1 ms, and the ns at steps under 1 ns)
            crate::table::trimmed(state.t, time_decimals),
            format!("{:.5}", f.h_deg),
            format!("{:.5}", f.v_deg),
            format!("{:.5}", f.t_deg),
        ];
        for k in 0..3 {
            row.push(format!("{:.4}", DEG.from_si(state.omega[k])));
        }
        for force in forces {
            row.push(format!("{:.4}", GF.from_si(*force)));
        }
        for d in pulleys {
            row.push(format!("{:.5}", MM.from_si(*d)));
        }
        row.push(format!("{:.3e}", MM.from_si(violation)));
        for a in applied {
            row.push(format!("{a:.6}"));
        }
        csv.row(&row);
        Ok(())
    };
    for k in 0..n {
        let input = StepInput {
            activation: schedule.at(state.t),
            lock_globe: false,
        };
        let r = step(model, &mut state, &mut ws, &input)?;
        max_violation = max_violation.max(r.max_violation);
        let pulleys = travel.displacements(model, &state)?;
        travel.take(&pulleys);
        // (every step: a force spike between recorded rows is still seen)
        let forces = insertion.eval(model, &state)?;
        for (m, f) in max_force.iter_mut().zip(&forces) {
            *m = m.max(*f);
        }
        if (k + 1) % every == 0 || k + 1 == n {
            record(
                &state,
                r.max_violation,
                &pulleys,
                &forces,
                &input.activation,
            )?;
        }
    }
    let wall_s = t0.elapsed().as_secs_f64();
    Ok(Trajectory {
        csv: csv.into_string(),
        steps: n,
        wall_s,
        max_violation,
        pulley_travel: travel,
        max_force,
    })
}
