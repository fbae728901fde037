//! Trajectory tracking with the innervation solver: the one driver every experiment runs
//! on (DESIGN §5–6).
//!
//! A [`Plan`] gives, as functions of the simulation time, the desired globe orientation
//! and any prescribed activations. Each step [`track`] asks the step for its
//! [`Sensitivity`], builds the target velocity
//!
//! ```text
//! v_x = ω_d + K · log(R_d(t + h) · R⁻¹)      ω_d = log(R_d(t + h) · R_d(t)⁻¹) / h
//! ```
//!
//! (ω_d is the exact angular velocity that carries the desired orientation over the step;
//! K the experiment's `feedback_gain_per_s`), solves the QP with the paper's lower bounds
//! and the prescribed muscles fixed, and lets the step combine the velocities. The step
//! linearises the active force at the top of the QP's box (the reachable upper bound of
//! [`activation_bounds`], 1 without activation dynamics) so that a jump in activation
//! only adds numerical damping instead of explicit stiffness (`step_driven`). A plan with
//! a constant orientation is a fixation ([`crate::fixation`]); pursuit and saccades pass
//! their trajectories; the saccade's second run prescribes LR.

use std::array::from_fn;

use nalgebra::{UnitQuaternion, Vector3};

use crate::error::Result;
use crate::experiment::InnervationSettings;
use crate::innervation::{InnervationQp, activation_bounds, lower_bounds_at, target_velocity};
use crate::model::Model;
use crate::state::State;
use crate::step::{Sensitivity, StepInput, StepReport, step_driven};
use crate::workspace::Workspace;

/// What the innervation solver is asked to follow.
pub trait Plan {
    /// Desired globe orientation at simulation time `t_s` \[s\].
    fn orientation(&self, t_s: f64) -> UnitQuaternion<f64>;

    /// Activations fixed at time `t_s` (the step's start), [`crate::spec::MuscleName::ALL`]
    /// order; `None` lets the QP choose. Default: none prescribed.
    fn prescribed(&self, _t_s: f64) -> [Option<f64>; 6] {
        [None; 6]
    }
}

/// Holds one orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The orientation to hold.
    pub orientation: UnitQuaternion<f64>,
    /// Prescribed activations.
    pub prescribed: [Option<f64>; 6],
}

impl Plan for Hold {
    fn orientation(&self, _t_s: f64) -> UnitQuaternion<f64> {
        self.orientation
    }

    fn prescribed(&self, _t_s: f64) -> [Option<f64>; 6] {
        self.prescribed
    }
}

/// The target velocity of one step of a plan starting at the state's time.
fn step_target(
    plan: &dyn Plan,
    state: &State,
    h: f64,
    gain_per_s: f64,
) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let now = plan.orientation(state.t);
    let next = plan.orientation(state.t + h);
    let omega_d = (next * now.inverse()).scaled_axis() / h;
    (
        target_velocity(&state.globe_q, &next, &omega_d, gain_per_s),
        next,
    )
}

/// Advances `state` by `n_steps` steps following `plan`; after each step `observe` sees
/// the new state and the step's report (return an error to stop).
///
/// # Errors
/// As [`step_driven`] and [`InnervationQp`], and whatever `observe` returns.
pub fn track(
    model: &Model,
    ws: &mut Workspace,
    settings: &InnervationSettings,
    state: &mut State,
    plan: &dyn Plan,
    n_steps: usize,
    mut observe: impl FnMut(&State, &StepReport) -> Result<()>,
) -> Result<()> {
    let mut qp = InnervationQp::new(settings)?;
    let mut warm = state.activation;
    let h = model.opt.h;
    let gain = settings.feedback_gain_per_s;
    for _ in 0..n_steps {
        let prescribed = plan.prescribed(state.t);
        // the box the QP may choose from this step; the step linearises the active
        // force at its top (and at a prescribed muscle's value), above every activation
        // it can apply (`step_driven`)
        let tonic = lower_bounds_at(settings, &state.globe_q, &state.omega);
        let (lower, upper) = activation_bounds(settings, &tonic, &state.activation, h);
        let input = StepInput {
            activation: from_fn(|i| prescribed[i].unwrap_or(upper[i])),
            lock_globe: false,
        };
        let mut choose = |sens: &Sensitivity, s: &State| -> Result<[f64; 6]> {
            let (v_x, _) = step_target(plan, s, h, gain);
            qp.solve(
                &sens.h_x,
                &sens.v_f,
                &v_x,
                &lower,
                &upper,
                &prescribed,
                &mut warm,
            )?;
            Ok(warm)
        };
        let report = step_driven(model, state, ws, &input, Some(&mut choose))?;
        observe(state, &report)?;
    }
    Ok(())
}

/// Advances `state` by `n_steps` steps with constant activations (no solver), observing
/// each step as [`track`] does. Used to hold a static innervation for a fixed time;
/// [`hold_until_rest`] holds until the eye is at rest (the palsy runs).
///
/// # Errors
/// As [`crate::step::step`], and whatever `observe` returns.
pub fn hold_activations(
    model: &Model,
    ws: &mut Workspace,
    state: &mut State,
    activation: [f64; 6],
    n_steps: usize,
    mut observe: impl FnMut(&State, &StepReport) -> Result<()>,
) -> Result<()> {
    let input = StepInput {
        activation,
        lock_globe: false,
    };
    for _ in 0..n_steps {
        let report = crate::step::step(model, state, ws, &input)?;
        observe(state, &report)?;
    }
    Ok(())
}

/// How long the angular speed must stay below the rest threshold for
/// [`hold_until_rest`] to call the eye at rest \[s\].
pub const REST_WINDOW_S: f64 = 0.05;

/// How a [`hold_until_rest`] run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled {
    /// Time simulated \[s\].
    pub duration_s: f64,
    /// Whether the speed stayed below the threshold for the last [`REST_WINDOW_S`].
    pub at_rest: bool,
}

/// Holds constant activations, as [`hold_activations`], for at least `min_s` and until
/// the angular speed has stayed below `rest_speed_deg_s` for [`REST_WINDOW_S`], or at
/// most `max_s` seconds (a `max_s` below `min_s` counts as `min_s`; experiment files
/// refuse it).
///
/// # Errors
/// As [`crate::step::step`].
pub fn hold_until_rest(
    model: &Model,
    ws: &mut Workspace,
    state: &mut State,
    activation: [f64; 6],
    (min_s, max_s): (f64, f64),
    rest_speed_deg_s: f64,
) -> Result<Settled> {
    let input = StepInput {
        activation,
        lock_globe: false,
    };
    let (min_steps, window) = (steps_for(model, min_s), steps_for(model, REST_WINDOW_S));
    let max_steps = steps_for(model, max_s).max(min_steps);
    let (mut n, mut quiet) = (0, 0);
    while n < max_steps && !(n >= min_steps && quiet >= window) {
        crate::step::step(model, state, ws, &input)?;
        n += 1;
        quiet = if state.omega.norm().to_degrees() < rest_speed_deg_s {
            quiet + 1
        } else {
            0
        };
    }
    Ok(Settled {
        duration_s: n as f64 * model.opt.h,
        at_rest: quiet >= window,
    })
}

/// Most steps one command may take (`sim simulate`, and one experiment in all its
/// parts): 10⁸ steps, about 28 hours of eye movement at 1 ms and 1.5 to 2 hours of
/// computing. A larger count is a mistyped duration or time step, refused by name rather
/// than run for days.
pub const MAX_STEPS: f64 = 1e8;

/// The largest time step an experiment or `sim simulate` may take (`dt_s`, `--dt`)
/// \[s\]: the 1 ms the plant is validated at (the saccades run at 0.5 ms). The library's
/// [`Model::with_time_step`] takes any, for tests of larger steps.
///
/// Larger steps were accepted up to 10 ms until 2026-12-24, and their forces were
/// wrong without any error: the eye position stayed within about 0.1° of a 1 ms run,
/// and no constraint was violated, but with an activation ramp (0.05 → 0.4 over 0.1 s)
/// the insertion forces alternated from step to step, up to 7239 gf for an SO whose
/// F_max is 61.5 gf at 5 ms and 17 983 gf at 10 ms (peak 31.4 gf at 1 ms, 31.7 gf at 2
/// ms); a step change of the activations took even 2 ms to 1691 gf, and a 10 ms pursuit
/// moved the LR middle segment's `mpd_percent` from 0.335 to 0.529. The linearly
/// implicit step linearises the active force once per step, and the muscles' force
/// and stiffness change by more than that linearisation holds over a few milliseconds.
pub const MAX_TIME_STEP_S: f64 = 0.001;

/// Number of steps of `model` covering `duration_s` (at least one), rounded to the
/// nearest whole step: an experiment's settling and movement times need not be whole
/// multiples of its `dt_s` (at 0.7 ms a 0.5 s settle runs 714 steps, 0.4998 s), whereas
/// `sim simulate` refuses such a duration so that its trajectory ends at the time asked,
/// and a pursuit a frame interval that is not (its frames are reported at their times).
pub fn steps_for(model: &Model, duration_s: f64) -> usize {
    (duration_s / model.opt.h).round().max(1.0) as usize
}

/// Orientation error of `state` against `desired` \[deg\].
pub fn orientation_error_deg(state: &State, desired: &UnitQuaternion<f64>) -> f64 {
    (desired * state.globe_q.inverse()).angle().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{EyeAngles, from_fick};

    struct Ramp;
    impl Plan for Ramp {
        fn orientation(&self, t_s: f64) -> UnitQuaternion<f64> {
            from_fick(EyeAngles {
                h_deg: 10.0 * t_s,
                v_deg: 0.0,
                t_deg: 0.0,
            })
        }
    }

    #[test]
    fn desired_velocity_carries_the_orientation_over_the_step() {
        // with zero feedback gain the target is exactly the ramp's rate: 10 deg/s about -z
        let state = State {
            t: 0.3,
            globe_q: Ramp.orientation(0.3),
            ..blank_state()
        };
        let (v, next) = step_target(&Ramp, &state, 1e-3, 0.0);
        assert!((v - Vector3::new(0.0, 0.0, -10f64.to_radians())).norm() < 1e-9);
        assert!((next.angle_to(&Ramp.orientation(0.301))) < 1e-12);
        // a lagging eye gets a feedback term towards the plan
        let behind = State {
            globe_q: Ramp.orientation(0.2),
            ..state
        };
        let (v, _) = step_target(&Ramp, &behind, 1e-3, 50.0);
        assert!(
            v.z < -10f64.to_radians(),
            "feedback must speed the eye up: {v:?}"
        );
    }

    /// Each tracking step linearises the active force at the top of the QP's reachable
    /// box, computed from the state at the step's start (and a prescribed muscle at its
    /// value), never at the previous or the chosen activations: with the activation bound
    /// the top differs from both for MR, which falls as the eye abducts to 10°.
    #[test]
    fn tracking_steps_linearise_at_the_top_of_the_box() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        let model = Model::compile(&crate::spec::ModelSpec::load(&path).unwrap()).unwrap();
        let mut ws = Workspace::new(&model).unwrap();
        let mut state = State::primary(&model);
        // the shipped innervation settings (τ_a = 5 ms, instant deactivation)
        let settings = crate::experiment::ExperimentDef::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../datasets/experiments/sop.toml"),
        )
        .unwrap()
        .innervation;
        assert!(settings.activation_time_constant_s.is_some());
        let mut prescribed = [None; 6];
        prescribed[crate::spec::MuscleName::SO.index()] = Some(0.2);
        let plan = Hold {
            orientation: crate::frame::listing_orientation(&crate::frame::gaze_from_fick(
                10.0, 0.0,
            )),
            prescribed,
        };
        let strand_of = |i: usize| model.muscles[i].bellies[0];
        for _ in 0..5 {
            let before = state.clone();
            let tonic = lower_bounds_at(&settings, &before.globe_q, &before.omega);
            let (_, upper) = activation_bounds(&settings, &tonic, &before.activation, model.opt.h);
            track(&model, &mut ws, &settings, &mut state, &plan, 1, |_, _| {
                Ok(())
            })
            .unwrap();
            for i in 0..6 {
                let want = prescribed[i].unwrap_or(upper[i]);
                assert_eq!(
                    ws.forces[strand_of(i)].folded_activation,
                    Some(want),
                    "muscle {i}"
                );
            }
            // (the antagonist falls while its top rises above the previous activation)
            let mr = crate::spec::MuscleName::MR.index();
            assert!(upper[mr] > state.activation[mr] && upper[mr] > before.activation[mr]);
        }
    }

    fn blank_state() -> State {
        State {
            t: 0.0,
            step: 0,
            globe_q: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            q: vec![],
            q_dot: vec![],
            activation: [0.0; 6],
            contact_active: vec![],
            trochlea_u: vec![],
            trochlea_slide: 0.0,
            trochlea_slide_dot: 0.0,
        }
    }
}
