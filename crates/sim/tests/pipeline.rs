//! Pipeline tests of the orbital plant (issue #4): sparse vs dense KKT, primary-position
//! hold, constraint drift, step responses with textbook signs, determinism, workspace
//! reuse, time-step convergence, pulleys and trochlea, and errors for bad input.
//!
//! Each test compiles the default model (`datasets/orbit/human_right.toml`); the
//! invariant it checks is stated in its doc comment with why a bug would break it.

use std::path::Path;

use nalgebra::Vector3;
use sim::frame::to_fick;
use sim::insertion::InsertionForces;
use sim::model::Model;
use sim::spec::{ModelSpec, MuscleName};
use sim::spline;
use sim::state::State;
use sim::step::{StepInput, StepReport, constraint_errors, step};
use sim::strand::StrandForces;
use sim::workspace::Workspace;

fn model() -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/orbit/human_right.toml");
    Model::compile(&ModelSpec::load(&path).unwrap()).unwrap()
}

/// Runs `n` steps with constant activations; returns the final state and the reports.
fn run(m: &Model, a: [f64; 6], n: usize) -> (State, Vec<StepReport>) {
    let mut s = State::primary(m);
    let mut ws = Workspace::new(m).unwrap();
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    let reports = (0..n)
        .map(|_| step(m, &mut s, &mut ws, &input).unwrap())
        .collect();
    (s, reports)
}

/// Arc length of a strand's current shape, by dense sampling.
fn strand_length(m: &Model, s: &State, strand: usize) -> f64 {
    let q = s.strand_q(m, strand);
    let pts: Vec<_> = (0..=400)
        .map(|k| spline::point(q, k as f64 / 400.0).unwrap())
        .collect();
    pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The sparse LDLᵀ solve of the step's KKT system equals a refined dense LU solve of the
/// same matrix (velocities, relative 1e-9) and has a residual at rounding level: a wrong
/// slot, a missing diagonal or a bad ordering would not.
#[test]
fn sparse_and_dense_kkt_agree() {
    let m = model();
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m).unwrap();
    let mut a = m.primary_activation;
    a[MuscleName::LR.index()] = 0.3;
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    for _ in 0..5 {
        step(&m, &mut s, &mut ws, &input).unwrap();
    }
    // re-solve the last system both ways
    let mut rhs = ws.rhs.clone();
    for (mi, ai) in a.iter().enumerate() {
        for (r, d) in rhs.iter_mut().zip(&ws.rhs_active[mi]) {
            *r += ai * d;
        }
    }
    // dense LU with iterative refinement on the same matrix (the system is badly scaled:
    // strand masses of 1e-5 kg beside unit constraint rows, so plain dense LU alone is
    // only accurate to about 1e-2 here, while the sparse solve's residual is ~1e-17)
    let n = m.n_dof + m.n_rows;
    let mut k = nalgebra::DMatrix::<f64>::zeros(n, n);
    for (&(i, j), &v) in ws.kkt.entries().iter().zip(ws.kkt.values()) {
        k[(i, j)] += v;
        if i != j {
            k[(j, i)] += v;
        }
    }
    let b = nalgebra::DVector::from_column_slice(&rhs);
    let lu = k.clone().lu();
    let mut xd = lu.solve(&b).unwrap();
    for _ in 0..5 {
        let r = &b - &k * &xd;
        xd += lu.solve(&r).unwrap();
    }
    let dense: Vec<f64> = xd.iter().copied().collect();
    let mut sparse = rhs.clone();
    ws.kkt.solve_in_place(&mut sparse).unwrap();
    assert!(
        ws.kkt.residual_inf(&sparse, &rhs)
            <= 1e-12 * rhs.iter().fold(0.0_f64, |x, v| x.max(v.abs()))
    );
    let n_p = m.n_dof;
    let scale = dense[..n_p].iter().fold(0.0_f64, |x, v| x.max(v.abs()));
    let err = dense[..n_p]
        .iter()
        .zip(&sparse[..n_p])
        .fold(0.0_f64, |x, (d, s)| x.max((d - s).abs()));
    assert!(
        err <= 1e-9 * scale,
        "sparse vs dense velocities: {err:e} (scale {scale:e})"
    );
}

/// With the primary-position activations the eye stays within 0.1° of primary for 1 s,
/// and every constraint stays satisfied to 1e-3 mm after the first step: the settling
/// in `Model::compile` and the Baumgarte-stabilised step must both be right for this.
#[test]
fn primary_hold_stays_in_place_and_constraints_do_not_drift() {
    let m = model();
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m).unwrap();
    let input = StepInput {
        activation: m.primary_activation,
        lock_globe: false,
    };
    let mut max_angle = 0.0_f64;
    for k in 0..1000 {
        let r = step(&m, &mut s, &mut ws, &input).unwrap();
        max_angle = max_angle.max(s.globe_q.angle().to_degrees());
        if k > 0 {
            assert!(
                r.max_violation < 1e-6,
                "step {k}: {} violated by {:.2e} mm",
                r.worst_constraint,
                r.max_violation * 1e3
            );
        }
    }
    assert!(max_angle < 0.1, "drifted {max_angle:.3} deg from primary");
}

/// A step increase of one muscle's activation rotates the eye in its textbook
/// direction and the antagonist's belly lengthens by more than 0.1 mm (paper §2.1;
/// reference axes in the model README). Checked after 0.5 s; the SO has its own test (`so_step_depresses_and_intorts`).
#[test]
fn step_increases_rotate_the_eye_in_the_textbook_directions() {
    let m = model();
    // (muscle, antagonist, expected signs of Fick (h, v, t): +1, -1 or 0 for "not checked")
    let cases = [
        (MuscleName::LR, MuscleName::MR, [1, 0, 0]),
        (MuscleName::MR, MuscleName::LR, [-1, 0, 0]),
        (MuscleName::SR, MuscleName::IR, [-1, 1, -1]),
        (MuscleName::IR, MuscleName::SR, [-1, -1, 1]),
        (MuscleName::IO, MuscleName::SO, [1, 1, 1]),
    ];
    let s0 = State::primary(&m);
    for (agonist, antagonist, signs) in cases {
        let mut a = m.primary_activation;
        a[agonist.index()] = 0.3;
        let (s, _) = run(&m, a, 500);
        let f = to_fick(&s.globe_q);
        let got = [f.h_deg, f.v_deg, f.t_deg];
        for k in 0..3 {
            if signs[k] != 0 {
                assert!(
                    got[k] * signs[k] as f64 > 0.5,
                    "{agonist}: component {k} = {:.2} deg, expected sign {}",
                    got[k],
                    signs[k]
                );
            }
        }
        let ant = m.muscles[antagonist.index()].bellies[0];
        let l0 = strand_length(&m, &s0, ant);
        let l1 = strand_length(&m, &s, ant);
        // (the SO's belly too: its tendon slides through the trochlea, the junction
        // moving towards it by about as much as the belly lengthens, 1.2 mm here)
        assert!(
            l1 > l0 + 1e-4,
            "{agonist} step: {antagonist} did not lengthen ({l0} -> {l1})"
        );
    }
}

/// An SO step depresses, intorts and abducts the eye: the SO tendon must slide through
/// the trochlea for its tension to reach the insertion (a locked tendon barely moves the
/// eye, which is how the single-spline trochlea failed).
#[test]
fn so_step_depresses_and_intorts() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::SO.index()] = 0.3;
    let (s, _) = run(&m, a, 500);
    let f = to_fick(&s.globe_q);
    assert!(f.v_deg < -0.5 && f.t_deg < -0.5 && f.h_deg > 0.5, "{f:?}");
    assert!(
        s.trochlea_slide.abs() > 1e-5,
        "the tendon did not slide ({} m)",
        s.trochlea_slide
    );
}

/// Same inputs twice give bit-identical states, and a fresh workspace gives the same
/// numbers as one reused from another run (the workspace is scratch only).
#[test]
fn deterministic_and_workspace_is_scratch_only() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::MR.index()] = 0.2;
    let (s1, _) = run(&m, a, 200);
    let (s2, _) = run(&m, a, 200);
    assert_eq!(s1, s2);
    // reuse a workspace that has already run something else
    let mut ws = Workspace::new(&m).unwrap();
    let mut other = State::primary(&m);
    let mut b = m.primary_activation;
    b[MuscleName::SR.index()] = 0.4;
    for _ in 0..50 {
        step(
            &m,
            &mut other,
            &mut ws,
            &StepInput {
                activation: b,
                lock_globe: false,
            },
        )
        .unwrap();
    }
    let mut s3 = State::primary(&m);
    let mut before_last = s3.clone();
    for i in 0..200 {
        if i == 199 {
            before_last = s3.clone();
        }
        step(
            &m,
            &mut s3,
            &mut ws,
            &StepInput {
                activation: a,
                lock_globe: false,
            },
        )
        .unwrap();
    }
    assert_eq!(s1, s3);
    // a configuration edited between steps is evaluated afresh (the workspace reuses the
    // constraint rows of the last evaluation only for the very same configuration)
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    // (the default model's SO slides through the trochlea as a coordinate: no tracked
    // trochlea parameter to edit here)
    let edits: [&dyn Fn(&mut State); 2] = [&|s| s.q[5].x += 1e-9, &|s| {
        s.globe_q =
            nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::z() * 1e-9) * s.globe_q
    }];
    for edit in edits {
        // the workspace's last evaluation is at s3 (the measurement after the step
        // that reached it), so only the edit differs from it
        let mut edited = before_last.clone();
        step(&m, &mut edited, &mut ws, &input).unwrap();
        assert_eq!(edited, s3);
        edit(&mut edited);
        let mut fresh = edited.clone();
        step(&m, &mut edited, &mut ws, &input).unwrap();
        step(&m, &mut fresh, &mut Workspace::new(&m).unwrap(), &input).unwrap();
        assert_eq!(edited, fresh);
    }
}

/// The band write's fast path for plain blocks (no point on the globe: the six
/// distinct values of the strand's symmetric block straight to their slots) gives the
/// general path's numbers bit for bit: with every block sent through the general path
/// (a 3×3 matrix, nine slot checks), 100 steps of an MR step response end in the same
/// state. A wrong or swapped slot in the fast path would not.
#[test]
fn plain_band_blocks_write_what_the_general_path_writes() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::MR.index()] = 0.2;
    let mut fast = Workspace::new(&m).unwrap();
    let mut general = Workspace::new(&m).unwrap();
    let plain: usize = general
        .strand_slots
        .iter_mut()
        .flatten()
        .map(|blk| std::mem::replace(&mut blk.plain, false) as usize)
        .sum();
    let blocks: usize = general.strand_slots.iter().map(Vec::len).sum();
    assert!(
        plain > blocks / 2,
        "{plain} of {blocks} blocks take the fast path"
    );
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    let (mut s_fast, mut s_general) = (State::primary(&m), State::primary(&m));
    for _ in 0..100 {
        step(&m, &mut s_fast, &mut fast, &input).unwrap();
        step(&m, &mut s_general, &mut general, &input).unwrap();
    }
    assert_eq!(s_fast, s_general);
}

/// Halving h changes a 200 ms MR step response by less than 0.05° and the error
/// shrinks roughly linearly (first-order linearly implicit Euler).
#[test]
fn halving_the_time_step_converges() {
    let base = model();
    let mut a = base.primary_activation;
    a[MuscleName::MR.index()] = 0.3;
    let final_angle = |h: f64| {
        let m = base.clone().with_time_step(h).unwrap();
        let (s, _) = run(&m, a, (0.2 / h).round() as usize);
        let f = to_fick(&s.globe_q);
        Vector3::new(f.h_deg, f.v_deg, f.t_deg)
    };
    let e1 = (final_angle(1e-3) - final_angle(0.5e-3)).norm();
    let e2 = (final_angle(0.5e-3) - final_angle(0.25e-3)).norm();
    assert!(e1 < 0.05, "h vs h/2 differ by {e1:.4} deg");
    // first order: the error halves with h (measured: ratio 1.98); a second-order
    // scheme would give about 4, an inconsistent one about 1
    let ratio = e1 / e2;
    assert!(
        (1.5..3.0).contains(&ratio),
        "not first-order convergence: {e1:.2e} then {e2:.2e} (ratio {ratio:.2})"
    );
}

/// The constrained material point of every rectus pulley stays on its axis (the
/// prismatic joint), and the SO tendon passes through the trochlea at the tracked u*.
#[test]
fn pulleys_stay_on_their_axes_and_the_so_passes_the_trochlea() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::LR.index()] = 0.3;
    let (s, _) = run(&m, a, 300);
    let mut moved = 0.0_f64;
    for mi in &m.muscles[..4] {
        let p = mi.pulley.as_ref().unwrap();
        for &(strand, u) in &p.points {
            let x = spline::point(s.strand_q(&m, strand), u).unwrap() - p.point;
            let off_axis = (x - p.axis * x.dot(&p.axis)).norm();
            assert!(
                off_axis < 1e-6,
                "{} pulley point {:.3e} mm off its axis",
                mi.name,
                off_axis * 1e3
            );
            moved = moved.max(x.dot(&p.axis).abs());
        }
    }
    assert!(moved > 1e-5, "no pulley moved along its axis ({moved:e} m)");
    // both SO tendon strands end on the trochlea
    let so = &m.muscles[MuscleName::SO.index()];
    let t = m.trochlea_slide.unwrap();
    assert_eq!(
        (so.proximal_tendon, so.tendon),
        (Some(t.proximal), Some(t.distal))
    );
    let prox = s.strand_q(&m, t.proximal);
    let dist = s.strand_q(&m, t.distal);
    assert!(
        (prox[prox.len() - 1] - dist[0]).norm() < 1e-6,
        "the SO tendon is not continuous at the trochlea"
    );
    let mut ws = Workspace::new(&m).unwrap();
    let worst = constraint_errors(&m, &s, &mut ws)
        .into_iter()
        .fold(0.0_f64, |w, (_, e)| w.max(e));
    assert!(
        worst < 1e-4,
        "worst constraint error {:.2e} mm",
        worst * 1e3
    );
}

/// Bad input is an error naming the step and the muscle, never a panic.
#[test]
fn bad_activation_is_an_error() {
    let m = model();
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m).unwrap();
    let mut a = m.primary_activation;
    a[MuscleName::IR.index()] = f64::NAN;
    let e = step(
        &m,
        &mut s,
        &mut ws,
        &StepInput {
            activation: a,
            lock_globe: false,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("step 0") && e.contains("IR activation"), "{e}");
    a[MuscleName::IR.index()] = 1.5;
    let e = step(
        &m,
        &mut s,
        &mut ws,
        &StepInput {
            activation: a,
            lock_globe: false,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("IR activation"), "{e}");
    assert!(m.clone().with_time_step(-1.0).is_err());
}

/// Total mechanical energy (kinetic + stored passive + orbital tissue) never increases
/// with all activations zero: the passive viscosity, the tissue damping and implicit
/// Euler dissipate; a sign error in a force or its linearisation would pump energy in.
#[test]
fn energy_never_increases_without_activation() {
    let m = model();
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m).unwrap();
    let energy = |s: &State| -> f64 {
        let mut e = m.globe.kinetic_energy(&s.omega) + m.globe.tissue_energy(&s.globe_q);
        // the SO slide coordinate's kinetic energy
        e += m.trochlea_slide.map_or(0.0, |t| {
            0.5 * t.mass * s.trochlea_slide_dot * s.trochlea_slide_dot
        });
        for (k, info) in m.strands.iter().enumerate() {
            let q = s.strand_q(&m, k);
            e += match info.strand.kind() {
                sim::strand::StrandKind::Elastic { .. } => {
                    info.strand.energy_scaled(q, m.rest_scale(s, k)).unwrap()
                }
                _ => info.strand.passive_energy(q, m.strand_law(k)).unwrap(),
            };
            // kinetic: ½ q̇ᵀ M q̇ with the banded scalar mass
            let qd = &s.q_dot[info.ctrl_offset..info.ctrl_offset + info.strand.n_ctrl()];
            let mut mv = vec![Vector3::zeros(); qd.len()];
            info.strand.mass().mul_vec3_into(qd, &mut mv);
            e += 0.5 * qd.iter().zip(&mv).map(|(a, b)| a.dot(b)).sum::<f64>();
        }
        e
    };
    let input = StepInput {
        activation: [0.0; 6],
        lock_globe: false,
    };
    let mut e_prev = energy(&s);
    let e0 = e_prev;
    let mut worst_rise = 0.0_f64;
    for _ in 0..400 {
        step(&m, &mut s, &mut ws, &input).unwrap();
        let e = energy(&s);
        worst_rise = worst_rise.max(e - e_prev);
        e_prev = e;
    }
    assert!(e_prev < e0, "energy did not decrease: {e0:e} -> {e_prev:e}");
    // allow rounding-level rises only (relative to the stored energy)
    assert!(
        worst_rise <= 1e-9 * e0,
        "energy rose by {worst_rise:e} J in one step (E0 = {e0:e} J)"
    );
}

/// A corrupted state (NaN control point) and an absurd time step are reported as errors
/// naming the step and the strand or constraint, or run on with finite numbers; never a
/// panic and never a silently non-finite state.
#[test]
fn diverging_or_corrupt_states_are_errors() {
    let m = model();
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m).unwrap();
    s.q[5].x = f64::NAN;
    let input = StepInput {
        activation: m.primary_activation,
        lock_globe: false,
    };
    let e = step(&m, &mut s, &mut ws, &input).unwrap_err().to_string();
    assert!(e.contains("step 0") && e.contains("strand"), "{e}");
    // a 100 ms step with a large activation change
    let big = m.clone().with_time_step(0.1).unwrap();
    let mut s = State::primary(&big);
    let mut ws = Workspace::new(&big).unwrap();
    let mut a = big.primary_activation;
    a[MuscleName::LR.index()] = 1.0;
    for _ in 0..20 {
        match step(
            &big,
            &mut s,
            &mut ws,
            &StepInput {
                activation: a,
                lock_globe: false,
            },
        ) {
            Ok(_) => assert!(
                s.q.iter().all(|p| p.iter().all(|x| x.is_finite()))
                    && s.omega.iter().all(|x| x.is_finite())
            ),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("step "), "{msg}");
                break;
            }
        }
    }
}

/// One step driven by a chooser that returns `a`, linearised at `input.activation`:
/// the distance between ω⁺ and the chooser's affine prediction v_f + H_x·a \[rad/s\].
fn driven_prediction_error(
    m: &Model,
    s: &mut State,
    ws: &mut Workspace,
    input: &StepInput,
    a: [f64; 6],
) -> f64 {
    let mut predicted = Vector3::zeros();
    let mut choose = |sens: &sim::step::Sensitivity, _: &State| {
        predicted = sens.v_f + sens.h_x * nalgebra::Vector6::from_column_slice(&a);
        Ok(a)
    };
    sim::step::step_driven(m, s, ws, input, Some(&mut choose)).unwrap();
    (predicted - s.omega).norm()
}

/// The new velocities are affine in the activations (paper Eq. 4): the step driven by a
/// chooser, which gets v_f and the columns of H_x from the adjoint rows of K⁻¹, lands where
/// the plain step with the same activations lands, and ω⁺ = v_f + H_x·a.
#[test]
fn velocities_are_affine_in_the_activations() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::SR.index()] = 0.35;
    a[MuscleName::LR.index()] = 0.2;
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    let mut s1 = State::primary(&m);
    let mut ws1 = Workspace::new(&m).unwrap();
    let mut s2 = s1.clone();
    let mut ws2 = Workspace::new(&m).unwrap();
    for _ in 0..20 {
        step(&m, &mut s1, &mut ws1, &input).unwrap();
        let err = driven_prediction_error(&m, &mut s2, &mut ws2, &input, a);
        let scale = s1.omega.norm().max(1e-6);
        assert!(
            (s1.omega - s2.omega).norm() < 1e-9 * scale,
            "{} vs {}",
            s1.omega,
            s2.omega
        );
        // the prediction uses the unrefined adjoint rows of K⁻¹ (measured 2.7e-8
        // relative), the velocity the refined solve
        assert!(
            err < 1e-7 * scale.max(1.0),
            "affine prediction error {err:e}"
        );
        // keep the two runs on the same trajectory
        s2 = s1.clone();
    }
    // linearised above the applied activations (as `track` does, at the top of the QP's
    // box) the velocities are still affine in the applied ones
    let above = StepInput {
        activation: a.map(|x| (x + 0.3).min(1.0)),
        lock_globe: false,
    };
    for _ in 0..5 {
        let err = driven_prediction_error(&m, &mut s2, &mut ws2, &above, a);
        let scale = s2.omega.norm().max(1e-6);
        assert!(
            err < 1e-7 * scale.max(1.0),
            "affine prediction error {err:e} linearised above"
        );
        assert_eq!(s2.activation, a);
    }
}

/// A plain step linearises the active force at its own activations, not at the previous
/// step's: from the same configuration, a step that switches LR (and SR) on lands where
/// a step holding those activations lands, bit for bit, whatever the state's previous
/// activations were, and the step after it too. Lagging the active stiffness and damping
/// by a step (as before 2026-12-21) makes the first step of the switch explicit in the
/// jump, and the two differ (measured: by 15 % of ω after the first step).
#[test]
fn a_plain_step_does_not_depend_on_the_previous_activations() {
    let m = model();
    let mut a = m.primary_activation;
    a[MuscleName::LR.index()] = 0.9;
    a[MuscleName::SR.index()] = 0.6;
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    let (mut held, _) = run(&m, m.primary_activation, 50);
    let mut switched = held.clone();
    held.activation = a;
    let (mut ws1, mut ws2) = (Workspace::new(&m).unwrap(), Workspace::new(&m).unwrap());
    for _ in 0..2 {
        step(&m, &mut held, &mut ws1, &input).unwrap();
        step(&m, &mut switched, &mut ws2, &input).unwrap();
        assert_eq!(held.omega, switched.omega);
        assert_eq!(held.q, switched.q);
    }
    assert!(
        held.omega.norm() > 1e-3,
        "the switch moves the eye: {}",
        held.omega
    );
    // and the linearisation is at the applied activations, not at some fixed value
    let lr = &m.muscles[MuscleName::LR.index()];
    for &s in &lr.bellies {
        assert_eq!(ws2.forces[s].folded_activation, Some(0.9));
    }
}

/// The attachments met by the numbering of the unknowns (the default: fixed control
/// points without unknowns, joined ones sharing theirs, inserted ones moving with the
/// globe through ω) are the same physics as the paper's constraint rows: an LR step and
/// an SO step move the eye of both models alike (within 3e-5 of the movement; measured
/// 1.2e-6 for LR, 3.3e-6 for SO: the two differ only by the rows' Baumgarte correction
/// and regularisation, and by the rest shapes the compile projects), and the default
/// keeps the joined points together, the fixed ones in place and the inserted ones at
/// R·r bit for bit. A wrong shared row (a missing strand's force at a junction), a
/// dropped fixed-point coupling, a moved origin, or a band block, force, slide coupling
/// or sliding-point row not carried onto ω through the insertion's J (each tried) would
/// break one of these.
#[test]
fn exact_attachments_match_constraint_rows() {
    let exact = model();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/orbit/human_right.toml");
    let mut spec = ModelSpec::load(&path).unwrap();
    spec.numerics.exact_attachments = false;
    let rows = Model::compile(&spec).unwrap();
    // the paper's formulation: every attachment a constraint with 3 rows, every control
    // point with its own unknowns
    assert!(rows.exact.is_empty());
    assert_eq!(rows.n_dof, 3 + 3 * rows.n_ctrl + 1);
    assert_eq!(rows.n_rows, exact.n_rows + 3 * exact.exact.len());
    assert!(exact.n_dof + exact.n_rows < rows.n_dof + rows.n_rows);
    for muscle in [MuscleName::LR, MuscleName::SO] {
        let mut a = exact.primary_activation;
        a[muscle.index()] = 0.3;
        let (se, _) = run(&exact, a, 300);
        let mut a = rows.primary_activation;
        a[muscle.index()] = 0.3;
        let (sr, _) = run(&rows, a, 300);
        let (fe, fr) = (to_fick(&se.globe_q), to_fick(&sr.globe_q));
        let moved = se.globe_q.angle().to_degrees();
        assert!(moved > 1.0, "{muscle}: the eye moved only {moved} deg");
        for (e, r) in [
            (fe.h_deg, fr.h_deg),
            (fe.v_deg, fr.v_deg),
            (fe.t_deg, fr.t_deg),
        ] {
            assert!(
                (e - r).abs() < 3e-5 * moved,
                "{muscle}: exact {fe:?} vs rows {fr:?}"
            );
        }
        // every attachment holds exactly in the default model
        let s0 = State::primary(&exact);
        let mut snapped = se.q.clone();
        exact.exact_groups.snap(&mut snapped, &se.globe_q);
        assert_eq!(snapped, se.q, "{muscle}: an attachment came apart");
        for (i, d) in exact.ctrl_dof.iter().enumerate() {
            if *d == sim::dofs::CtrlDof::Fixed {
                assert_eq!(se.q[i], s0.q[i], "{muscle}: fixed control point {i} moved");
            }
        }
    }
    let mut ws = Workspace::new(&exact).unwrap();
    let errors = constraint_errors(&exact, &State::primary(&exact), &mut ws);
    let origin = errors.iter().find(|(n, _)| n == "LR orbital layer origin");
    assert_eq!(origin.map(|o| o.1), Some(0.0), "{errors:?}");
    // a state made elsewhere that breaks an attachment is reported, not hidden: the
    // step keeps the junction's points moving together but cannot rejoin them
    let mut broken = State::primary(&exact);
    let tendon = exact.muscles[MuscleName::LR.index()].tendon.unwrap();
    broken.q[exact.strands[tendon].ctrl_offset].x += 1e-4;
    let errors = constraint_errors(&exact, &broken, &mut ws);
    let junction = errors
        .iter()
        .find(|(n, _)| n == "LR orbital layer junction");
    assert!(
        junction.is_some_and(|j| (j.1 - 1e-4).abs() < 1e-12),
        "{junction:?}"
    );
    let input = StepInput {
        activation: exact.primary_activation,
        lock_globe: false,
    };
    let r = step(&exact, &mut broken, &mut ws, &input).unwrap();
    assert!(
        (r.max_violation - 1e-4).abs() < 1e-12 && r.worst_constraint.contains("junction"),
        "{r:?}"
    );
}

/// A row that touches an inserted control point axis by axis (a joint at a material
/// point next to an insertion: its three rows each hold one axis of the point, which
/// cannot be carried onto ω row by row) is refused with an error naming it, not
/// assembled wrong; the sliding points next to the insertions (one row with the point's
/// whole (x, y, z)) are what the default model has and what works.
#[test]
fn rows_touching_an_insertion_axis_by_axis_are_refused() {
    use sim::constraint::{Constraint, ConstraintKind, StrandPoint};
    let mut m = model();
    let tendon = m.muscles[MuscleName::LR.index()].tendon.unwrap();
    let coupling = m.strands.len() - 1;
    let a = StrandPoint::material(&m.knots[tendon], tendon, 0.99);
    m.push_constraint(Constraint {
        name: "test joint near the LR insertion".into(),
        kind: ConstraintKind::Joint {
            a,
            b: StrandPoint::Ctrl {
                strand: coupling,
                ctrl: 1,
            },
        },
    });
    let e = Workspace::new(&m).err().map(|e| e.to_string());
    assert!(
        e.as_deref().is_some_and(
            |e| e.contains("test joint near the LR insertion") && e.contains("axis by axis")
        ),
        "{e:?}"
    );
}

/// A material point carries its basis, evaluated once when it is built: one whose basis
/// is not its strand's at its u (a hand-made point, or a u edited afterwards), a u
/// outside [0, 1], a strand the model lacks or a control point beyond its strand's is
/// refused by the workspace with an error naming the constraint (not a panic), and the
/// point built by `StrandPoint::material` is accepted.
#[test]
fn material_points_with_a_wrong_basis_or_parameter_are_refused() {
    use sim::constraint::{Constraint, ConstraintKind, PointBasis, StrandPoint};
    let base = model();
    let belly = base.muscles[MuscleName::MR.index()].bellies[0];
    let knots = base.knots[belly];
    let with_kind = |kind: ConstraintKind| {
        let mut m = base.clone();
        m.push_constraint(Constraint {
            name: "test contact".into(),
            kind,
        });
        Workspace::new(&m).err().map(|e| e.to_string())
    };
    let with = |at: StrandPoint| with_kind(ConstraintKind::Contact { at });
    let refused = |e: Option<String>, what: &str| {
        assert!(
            e.as_deref()
                .is_some_and(|e| e.contains("test contact") && e.contains(what)),
            "{e:?}"
        );
    };
    assert_eq!(with(StrandPoint::material(&knots, belly, 0.9)), None);
    let stale = StrandPoint::Material {
        strand: belly,
        u: 0.9,
        basis: PointBasis::at(&knots, 0.5),
    };
    refused(with(stale), "another parameter's basis");
    let outside = StrandPoint::Material {
        strand: belly,
        u: f64::NAN,
        basis: PointBasis::at(&knots, 0.5),
    };
    refused(with(outside), "not in [0, 1]");
    let missing = StrandPoint::Material {
        strand: base.strands.len(),
        u: 0.9,
        basis: PointBasis::at(&knots, 0.9),
    };
    refused(with(missing), "does not exist");
    let beyond = StrandPoint::Ctrl {
        strand: belly,
        ctrl: knots.n_ctrl(),
    };
    refused(with(beyond), "control point");
    // a trochlea names a strand and one of the model's trochlea parameters
    let trochlea = |strand: usize, slot: usize| {
        with_kind(ConstraintKind::Trochlea {
            strand,
            point: nalgebra::Vector3::zeros(),
            slot,
        })
    };
    refused(trochlea(base.strands.len(), 0), "does not exist");
    refused(trochlea(belly, base.trochlea_u0.len()), "trochlea slot");
}

/// The default model's KKT pivots every dual row after one of its primal neighbours (the
/// planned factorisations' order; a bare −δ pivot first would put 1/δ-sized entries
/// into L and slow the refinement down), and each row of a constraint on a strand point
/// after the unknowns of the control point that carries that point most (the one with
/// the largest basis weight at a material point's u), where those are free.
#[test]
fn the_plant_pivots_every_dual_row_after_a_primal_neighbour() {
    use sim::constraint::StrandPoint;
    use sim::dofs::CtrlDof;
    let m = model();
    let ws = Workspace::new(&m).unwrap();
    assert_eq!(ws.kkt.duals_follow_a_neighbour(), Some(true));
    let mut named_rows = 0;
    for (ci, c) in m.constraints.iter().enumerate() {
        for r in 0..c.n_rows() {
            let row = m.n_dof + m.row_offset[ci] + r;
            let named = ws.kkt.named_predecessors(row);
            for p in c.strand_points() {
                let free = |s: usize, k: usize| matches!(m.ctrl(s, k), CtrlDof::Free(_));
                let (s, k) = match *p {
                    StrandPoint::Ctrl { strand, ctrl } => (strand, ctrl),
                    // the free control point with the largest weight (the first of equal)
                    StrandPoint::Material { strand, basis, .. } => {
                        let w = basis.n;
                        let k = (0..4)
                            .filter(|&k| free(strand, basis.first + k))
                            .max_by(|&a, &b| w[a].total_cmp(&w[b]).then(b.cmp(&a)));
                        let Some(k) = k else { continue };
                        (strand, basis.first + k)
                    }
                };
                // (a row names only the columns of that point it has)
                if let CtrlDof::Free(d) = m.ctrl(s, k) {
                    assert!(
                        (d..d + 3).any(|i| named.contains(&i)),
                        "{} row {r}: {named:?} lacks control point {k} of strand {s}",
                        c.name
                    );
                }
            }
            named_rows += usize::from(!named.is_empty());
        }
    }
    assert!(named_rows > 40, "{named_rows} rows named");
}

/// A row whose two strand points share an unknown (a joint between material points on
/// either side of a belly–tendon junction, whose joined control point both spans
/// touch) sums its two coefficients into that unknown's one KKT entry: the first entry
/// sets the value, the second adds to it.
#[test]
fn row_entries_on_a_shared_unknown_add_up() {
    use sim::constraint::{Constraint, ConstraintKind, PointBasis, StrandPoint};
    let mut m = model();
    // a junction met by the numbering: the last control point of one strand and the
    // first of the next are one unknown
    let (sa, ca, sb) = m
        .exact
        .iter()
        .find_map(|c| match c.kind {
            ConstraintKind::Joint {
                a:
                    StrandPoint::Ctrl {
                        strand: sa,
                        ctrl: ca,
                    },
                b:
                    StrandPoint::Ctrl {
                        strand: sb,
                        ctrl: 0,
                    },
            } if ca + 1 == m.strands[sa].strand.n_ctrl() => Some((sa, ca, sb)),
            _ => None,
        })
        .expect("a belly–tendon junction");
    let (a, b) = (
        StrandPoint::material(&m.knots[sa], sa, 0.98),
        StrandPoint::material(&m.knots[sb], sb, 0.02),
    );
    let row0 = m.push_constraint(Constraint {
        name: "test joint across a junction".into(),
        kind: ConstraintKind::Joint { a, b },
    });
    let mut ws = Workspace::new(&m).unwrap();
    let writes = ws.g_writes.last().unwrap();
    assert_eq!(
        writes.iter().filter(|w| !w.first).count(),
        3,
        "one shared unknown, 3 axes"
    );
    for w in writes {
        let firsts = writes
            .iter()
            .filter(|v| v.slot == w.slot && v.first)
            .count();
        assert_eq!(firsts, 1, "slot {} is set once", w.slot);
    }
    let mut s = State::primary(&m);
    let input = StepInput {
        activation: m.primary_activation,
        lock_globe: false,
    };
    step(&m, &mut s, &mut ws, &input).unwrap();
    // the step's rows were written at the primary state: N_a(0.98) at the last control
    // point minus N_b(0.02) at the first, per axis, times the row scale
    let (PointBasis { first: fa, n: na }, PointBasis { first: fb, n: nb }) = (
        PointBasis::at(&m.knots[sa], 0.98),
        PointBasis::at(&m.knots[sb], 0.02),
    );
    assert_eq!((fa + 3, fb), (ca, 0));
    let dof = m.dof(sa, ca).unwrap();
    assert_eq!(Some(dof), m.dof(sb, 0));
    for axis in 0..3 {
        let row = m.n_dof + row0 + axis;
        let slot = ws.kkt.slot(row, dof + axis).unwrap();
        let want = (na[3] - nb[0]) * m.opt.row_scale;
        // (the step adds the two entries, na·s + (−nb·s): a few roundings of the
        // summands' size, which the difference's cancellation can make larger than 1e-15
        // of the result)
        let tol = 4.0 * f64::EPSILON * (na[3].abs() + nb[0].abs()) * m.opt.row_scale;
        assert!(
            (ws.kkt.values()[slot] - want).abs() <= tol,
            "axis {axis}: {} vs {want}",
            ws.kkt.values()[slot]
        );
    }
}

/// The length-weighted mean tension of strand `s` in `state` at activation `a` \[N\].
fn mean_tension(m: &Model, state: &State, s: usize, a: f64) -> f64 {
    let info = &m.strands[s];
    let strand = &info.strand;
    let range = info.ctrl_offset..info.ctrl_offset + strand.n_ctrl();
    let mut f = StrandForces::new(strand);
    f.rest_scale = m.rest_scale(state, s);
    strand
        .forces_into(
            &state.q[range.clone()],
            &state.q_dot[range],
            a,
            m.strand_law(s),
            &mut f,
        )
        .unwrap();
    let dl = strand.rest_length_density();
    let (mut w, mut wt) = (0.0, 0.0);
    for (k, p) in strand.quadrature().points().iter().enumerate() {
        w += p.weight * dl[k];
        wt += p.weight * dl[k] * f.tension[k];
    }
    wt / w
}

/// The force each muscle exerts at its insertion is the tension its distal strand
/// carries (its length-weighted mean, from the strand's overall stretch), and it rises
/// with the muscle's activation. The tension at the tendon's last quadrature point, which
/// `sim simulate` reported before, is neither: it fell as the SO's activation rose and was
/// −0.05 N at a = 0.7, against 0.16 N.
#[test]
fn insertion_force_is_what_the_distal_strand_carries() {
    let m = model();
    for (i, mi) in m.muscles.iter().enumerate() {
        let distal = mi.tendon.unwrap_or(mi.bellies[0]);
        // a tendon's tension is elastic, a belly's holds fl, fp and the coupling's pull
        let tol = if mi.tendon.is_some() { 0.01 } else { 0.03 };
        let mut last = 0.0;
        for act in [0.1, 0.4, 0.7] {
            let mut a = m.primary_activation;
            a[i] = act;
            let (s, _) = run(&m, a, 300);
            let f = InsertionForces::new(&m).eval(&m, &s).unwrap()[i];
            let carried = mean_tension(&m, &s, distal, act);
            assert!(
                (f - carried).abs() < tol * carried,
                "{} at a = {act}: insertion force {f} N, distal strand {carried} N",
                mi.name
            );
            assert!(
                f > last,
                "{} at a = {act}: {f} N, not above {last} N",
                mi.name
            );
            last = f;
        }
    }
}

/// The rest shapes meet at the belly–tendon junction without a corner and keep it on
/// the globe, and the LR tendon, wrapped on the globe, carries one tension along its
/// length at a hold. Before the bellies were fitted through their pulleys, moving the
/// fitted shapes onto the pulleys left a 74° corner at the LR junction, 0.38 mm inside
/// the globe; the settled tendon ran from −0.18 to 1.14 N at a = 0.7 (mean 0.43 N).
#[test]
fn tendons_leave_their_bellies_smoothly_and_stay_on_the_globe() {
    let m = model();
    let s = State::primary(&m);
    let r = m.globe.radius;
    for mi in m.muscles.iter().filter(|mi| mi.name.is_rectus()) {
        let t = mi.tendon.unwrap();
        for &b in &mi.bellies {
            let belly_end = spline::tangent(m.strands[b].strand.rest(), 1.0).unwrap();
            let tendon_start = spline::tangent(m.strands[t].strand.rest(), 0.0).unwrap();
            let corner = belly_end.angle(&tendon_start).to_degrees();
            assert!(corner < 10.0, "{}: {corner:.1}° at the junction", mi.name);
        }
        let q = s.strand_q(&m, t);
        for k in 0..=100 {
            let depth = r - spline::point(q, k as f64 / 100.0).unwrap().norm();
            assert!(
                depth < 10e-6,
                "{}: tendon {:.0} µm inside the globe",
                mi.name,
                depth * 1e6
            );
        }
    }
    let lr = MuscleName::LR.index();
    let t = m.muscles[lr].tendon.unwrap();
    for act in [0.1, 0.4, 0.7] {
        let mut a = m.primary_activation;
        a[lr] = act;
        let (s, _) = run(&m, a, 300);
        let info = &m.strands[t];
        let range = info.ctrl_offset..info.ctrl_offset + info.strand.n_ctrl();
        let mut f = StrandForces::new(&info.strand);
        info.strand
            .forces_into(
                &s.q[range.clone()],
                &s.q_dot[range],
                0.0,
                m.strand_law(t),
                &mut f,
            )
            .unwrap();
        let (lo, hi) = f
            .tension
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            });
        assert!(
            hi - lo < 0.02 * hi,
            "LR tendon at a = {act}: {lo} .. {hi} N"
        );
    }
}
