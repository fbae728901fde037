//! One time step: the pipeline, top to bottom (paper Eq. 2, DESIGN §4).
//!
//! Reads the `Model` and the `State`, writes the `Workspace`, then advances the state.
//! Passive and elastic forces (strand passive stress, tendons, coupling, orbital tissue)
//! are linearly implicit, M̃ = M − h·∂f/∂v − h²·∂f/∂q; the active force a·f_a enters
//! with its stiffness and damping at the input's activations (the applied ones in a plain
//! step, an upper bound of the chooser's in a driven one, [`step_driven`]) and its force
//! at the applied ones, so the new velocities are affine in the activations (the
//! innervation solver relies on that). The KKT system
//!
//! ```text
//! [ M̃  Gᵀ ] [ Φ⁺ ]   [ (M − h·∂f/∂v)·Φ + h·f ]
//! [ G   0 ] [ −λ ] = [ −(β/h)·g               ]
//! ```
//!
//! is assembled into the fixed pattern of the workspace and factored by the workspace's
//! sparse LDLᵀ (planned once per model, `kkt.rs`); contact rows follow an active set
//! (on when a candidate point reaches the globe, off when its multiplier would pull),
//! refactoring at most `StepOptions::max_active_set_passes` times. Then the orientation
//! is advanced by Rodrigues' formula, the free control points by q⁺ = q + h·q̇⁺ (the
//! inserted ones are placed at R⁺·r, `dofs.rs`), and the trochlea contact parameter by a
//! Newton closest-point search.

use std::time::Instant;

use nalgebra::{Matrix3, Matrix3x6, Vector3};

use crate::constraint::{ConstraintContext, ConstraintKind, RowsOut};
use crate::dofs::{CtrlDof, globe_point};
use crate::error::{Result, SimError, any_non_finite, first_non_finite};
use crate::globe::integrate_orientation;
use crate::model::Model;
use crate::spec::MuscleName;
use crate::spline;
use crate::state::State;
use crate::strand::sym3_matrix;
use crate::workspace::{NO_SLOT, WINDOW, Workspace};

/// What drives one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInput {
    /// Activation of each muscle, [`MuscleName::ALL`] order, in \[0, 1\]: the applied
    /// activations of a plain step, and in either kind of step the activations at which
    /// the active force's stiffness and damping enter M̃ (see [`step_driven`]).
    pub activation: [f64; 6],
    /// Hold the globe still (ω = 0): used to settle fixations.
    pub lock_globe: bool,
}

/// What one step did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Wall time of force and matrix assembly \[s\].
    pub assembly_s: f64,
    /// Wall time of the numeric factorisations \[s\].
    pub factor_s: f64,
    /// Wall time of the solves \[s\].
    pub solve_s: f64,
    /// Active-set passes (factorisations) taken.
    pub passes: usize,
    /// Active contact rows at the end of the step.
    pub active_contacts: usize,
    /// Largest constraint violation after the step \[m\].
    pub max_violation: f64,
    /// The constraint with the largest violation.
    pub worst_constraint: String,
}

/// The step's velocities as an affine function of the activations, at the globe:
/// ω⁺ = v_f + H_x·a (paper Eq. 4), from the step's one factorisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensitivity {
    /// Globe angular velocity after the step with all activations zero \[rad/s\].
    pub v_f: Vector3<f64>,
    /// Column i: the change of ω⁺ per unit activation of muscle i \[rad/s\].
    pub h_x: Matrix3x6<f64>,
}

/// Chooses the step's activations from its [`Sensitivity`] and the state at the start
/// of the step (the innervation solver).
pub type ActivationChooser<'a> = dyn FnMut(&Sensitivity, &State) -> Result<[f64; 6]> + 'a;

/// Advances `state` by one step of `model.opt.h`.
///
/// # Errors
/// [`SimError::Numerical`] naming the step, the time and the muscle, strand or
/// constraint concerned, for a non-finite or out-of-range activation, a non-finite state,
/// a failed factorisation, or a constraint violation larger than half the globe radius
/// (divergence).
pub fn step(
    model: &Model,
    state: &mut State,
    ws: &mut Workspace,
    input: &StepInput,
) -> Result<StepReport> {
    step_driven(model, state, ws, input, None)
}

/// As [`step`], but when `chooser` is given the activations are not taken from `input`:
/// after the factorisation, three adjoint solves (the globe rows of K⁻¹) give v_f and the
/// six columns of H_x, the chooser returns the activations, and the velocities at those
/// activations are refined from a fourth solve, made in the same pass as the adjoint
/// ones, at the previous step's activations (no further factorisation; the refined
/// velocities are checked as every solve's are).
///
/// `input.activation` is where the active force a·f_a is linearised: its stiffness and
/// damping enter M̃ at those activations, and the force itself at the applied ones (the
/// chooser's), so that the new velocities stay affine in them. In a plain step the two
/// are the same and the active force is linearly implicit like the passive ones. In a
/// driven step M̃ is a W-method's approximate Jacobian (the step stays first-order
/// consistent whatever it is): where the active stiffness is restoring (the ascending
/// limb of the force–length curve, where the default model works, and the geometric term
/// of a tense strand), linearising above the applied activations only adds numerical
/// damping, and below them the excess stiffness is explicit and a large enough jump makes
/// the step unstable. So pass the largest activations the chooser may return
/// ([`crate::track::track`] passes the reachable upper bounds of
/// [`crate::innervation::activation_bounds`], and a prescribed muscle's value). On the
/// descending limb (dfl/dλ < 0) the over-estimate adds negative stiffness instead. The
/// force buffers' tensions (`ws.forces[s].tension`) are reported at `input.activation`,
/// in a driven step the linearisation point, not the applied activations.
///
/// # Errors
/// As [`step`], plus whatever the chooser returns, and an activation outside \[0, 1\]
/// returned by it.
pub fn step_driven(
    model: &Model,
    state: &mut State,
    ws: &mut Workspace,
    input: &StepInput,
    mut chooser: Option<&mut ActivationChooser<'_>>,
) -> Result<StepReport> {
    let mut report = StepReport::default();
    let h = model.opt.h;
    let (step0, t0_s) = (state.step, state.t);
    let numerical = move |what: String, message: String| SimError::Numerical {
        step: step0,
        t_s: t0_s,
        what,
        message,
    };
    for (i, a) in input.activation.iter().enumerate() {
        if !(a.is_finite() && (0.0..=1.0).contains(a)) {
            return Err(numerical(
                format!("{} activation", MuscleName::ALL[i]),
                format!("{a:?} is not in [0, 1]"),
            ));
        }
    }

    // assemble_forces: strand passive and active forces, passive stiffness, tissue torque
    // (measured and not kept, 2026-12-24: the strands' forces on the rayon pool, two
    // threads, 9 + 8 strands; the same numbers, but the innervation step took 58.8–60.9
    // µs against 58.8–60.2 µs in alternating runs of the probe loop: waking the pool's
    // sleeping worker for about 7 µs of work each step costs what it saves. A second
    // core would need a worker that spins between steps)
    let t0 = Instant::now();
    // every strand's state checked finite in one pass; the strands' own checks, which
    // name the strand and point, only if it finds something
    let finite =
        !any_non_finite((state.q.iter().chain(&state.q_dot)).flat_map(|x| [x.x, x.y, x.z]));
    for (s, info) in model.strands.iter().enumerate() {
        let range = info.ctrl_offset..info.ctrl_offset + info.strand.n_ctrl();
        let a = model
            .strand_activation_index(s)
            .map_or(0.0, |i| input.activation[i]);
        ws.forces[s].rest_scale = model.rest_scale(state, s);
        // the active stiffness and damping enter M̃ at the input's activation (the
        // applied one in a plain step, the caller's upper bound in a driven one)
        ws.forces[s].folded_activation = Some(a);
        // one band for h²·∂f/∂q + h·∂f/∂q̇, and ∂f/∂q̇·q̇ for the right-hand side
        ws.forces[s].implicit_weights = Some((h * h, h));
        let (q, q_dot) = (&state.q[range.clone()], &state.q_dot[range]);
        let (law, out) = (model.strand_law(s), &mut ws.forces[s]);
        if finite {
            info.strand.forces_into_finite(q, q_dot, a, law, out)
        } else {
            info.strand.forces_into(q, q_dot, a, law, out)
        }
        .map_err(|e| numerical(info.strand.name().to_string(), e.to_string()))?;
    }
    let tissue = model.globe.tissue_torque(&state.globe_q, &state.omega);
    set_arms(model, state, ws);

    // assemble_mass: M̃ = M − h ∂f/∂v − h² ∂f/∂q into the fixed pattern
    // (measured and not kept, 2026-12-25: clearing only the slots the assembly adds
    // into, the blocks first to reach their slots setting them to 0 + x instead, and
    // the same for the right-hand sides' rows, planned in the workspace by replaying
    // the writes' order. Bit for bit the same; callgrind counted 577.6k instead of
    // 603.4k instructions per innervation step, but it counts a memset's `rep stos` by
    // the byte, and the clear of these 28 kB is a few hundred cycles: the probe's hold
    // took 55.1–58.6 µs against 55.6–57.9 µs at its fastest in five alternating runs.
    // Not kept for a plan of about 100 lines that must mirror this function's order.
    // Measured again later that day, with the constraint rows' first entries and the
    // dual diagonal also left uncleared (they are set): 3360 → 223 slots cleared,
    // 554.6k → 537.2k instructions by callgrind, and the probe's hold in six
    // alternating runs at a median of 49.95–53.16 µs against 50.35–53.18 µs without)
    ws.kkt.set_zero();
    let inertia = model.globe.inertia;
    let k_rot = 0.5 * (tissue.d_rotation + tissue.d_rotation.transpose());
    for &(i, j, slot) in &ws.globe_slots {
        let m = if i == j { inertia } else { 0.0 };
        ws.kkt
            .add_value(slot, m - h * tissue.d_omega[(i, j)] - h * h * k_rot[(i, j)]);
    }
    // the active force's damping (force–velocity slope) and stiffness (length slope and
    // geometric term) use the input's activation (folded into the strand forces'
    // stiffness and damping), so that the new velocities stay affine in the applied
    // activation
    let values = ws.kkt.values_mut();
    for (s, info) in model.strands.iter().enumerate() {
        let mass = info.strand.mass().bands();
        // the strand forces hold h²·∂f/∂q + h·∂f/∂q̇ in `stiffness` (implicit_weights)
        let k = ws.forces[s].stiffness.blocks();
        // (block (a, a + k) at 4a + k of the flattened bands; the mass cut to the
        // stiffness' length, so that one bounds check covers both)
        let k_flat = k.as_flattened();
        let mass_flat = &mass.as_flattened()[..k_flat.len()];
        for blk in &ws.strand_slots[s] {
            // B = m·I − K, symmetric: its six distinct values straight to the slots,
            // unless a point is on the globe (q̇ = J·ω, J = −[p]×, dofs.rs): then it goes
            // in as Jᵀ·B for its row point, B·J for its column point
            if blk.plain {
                let band = 4 * blk.a + blk.k;
                let (kk, m, sl) = (&k_flat[band], mass_flat[band], &blk.slots);
                // (0 − x, not −x: the same values as the general path below)
                let [xx, yy, zz] = [m - kk[0], m - kk[1], m - kk[2]];
                let [xy, xz, yz] = [0.0 - kk[3], 0.0 - kk[4], 0.0 - kk[5]];
                // (its columns in consecutive slots of one window: a slice per column,
                // without bounds checks, instead of one check per slot)
                if let Some((base, [c0, c1, c2])) = blk.columns
                    && let Some(w) = values[base..].first_chunk_mut::<WINDOW>()
                {
                    if blk.k > 0 {
                        add_column(w, c0, [xx, xy, xz]);
                        add_column(w, c1, [xy, yy, yz]);
                    } else {
                        add_column(w, c0, [xx]);
                        add_column(w, c1, [xy, yy]);
                    }
                    add_column(w, c2, [xz, yz, zz]);
                    continue;
                }
                values[sl[0]] += xx;
                values[sl[1]] += xy;
                values[sl[2]] += xz;
                values[sl[4]] += yy;
                values[sl[5]] += yz;
                values[sl[8]] += zz;
                if blk.k > 0 {
                    values[sl[3]] += xy;
                    values[sl[6]] += xz;
                    values[sl[7]] += yz;
                }
                continue;
            }
            let mut b =
                Matrix3::from_diagonal_element(mass[blk.a][blk.k]) - sym3_matrix(&k[blk.a][blk.k]);
            if let Some(g) = blk.globe[0] {
                b = ws.arms[g].cross_matrix() * b;
            }
            if let Some(g) = blk.globe[1] {
                b = -(b * ws.arms[g].cross_matrix());
            }
            // (bᵀ column-major is b row-major, the order of the slots)
            for (&slot, x) in blk.slots.iter().zip(b.transpose().iter()) {
                if slot != NO_SLOT {
                    values[slot] += x;
                }
            }
        }
    }

    // the SO slide coordinate: its inertia, stiffness and couplings (TrochleaSlide)
    let mut slide_force = 0.0;
    if let (Some(t), Some((diag, cpl))) = (model.trochlea_slide, &ws.slide_slots) {
        let (dp, dd) = t.dscale();
        let (fp, fd) = (&ws.forces[t.proximal], &ws.forces[t.distal]);
        slide_force = dp * fp.rest_force + dd * fd.rest_force;
        let k_ss = dp * dp * fp.rest_force_dc + dd * dd * fd.rest_force_dc;
        ws.kkt.add_value(*diag, t.mass - h * h * k_ss);
        let values = ws.kkt.values_mut();
        for &(s, a, slots) in cpl {
            let dc = if s == t.proximal { dp } else { dd };
            let f_dc = &ws.forces[s].force_dc[a];
            // (a point on the globe couples through Jᵀ: p × ∂f/∂c)
            let col = match model.ctrl(s, a) {
                CtrlDof::Globe(g) => ws.arms[g].cross(f_dc),
                _ => *f_dc,
            };
            for (slot, c) in slots.into_iter().zip(col.iter()) {
                values[slot] += -h * h * dc * c;
            }
        }
    }

    // assemble_rhs: (M − h ∂f/∂v)Φ + h f without activation, and per muscle ∂/∂a_i
    let n_p = model.n_dof;
    // (the globe's three rows and the constraint rows are set below, not added into)
    ws.rhs[3..n_p].fill(0.0);
    // rhs_active is cleared on its `active_ranges` only: the loop below adds into them
    // (a joined control point takes the terms of every strand it ends) and nothing else,
    // so the entries outside them stay zero from the workspace's start
    for (col, ranges) in ws.rhs_active.iter_mut().zip(&ws.active_ranges) {
        for r in ranges {
            col[r.clone()].fill(0.0);
        }
    }
    let tau_el = tissue.torque - tissue.d_omega * state.omega;
    for i in 0..3 {
        ws.rhs[i] = inertia * state.omega[i] + h * tau_el[i];
    }
    for (s, info) in model.strands.iter().enumerate() {
        let n = info.strand.n_ctrl();
        let qd = &state.q_dot[info.ctrl_offset..info.ctrl_offset + n];
        let f = &ws.forces[s];
        // (M − h·C)·q̇, C the damping with the folded active part (C·q̇ = damping_force)
        let mv = &mut ws.band_product[..n];
        info.strand.mass().mul_vec3_into(qd, mv);
        // (the muscle's column looked up once a strand, a point's three rows as one slice)
        let mut active_col = model
            .strand_activation_index(s)
            .map(|mi| ws.rhs_active[mi].as_mut_slice());
        let dofs = &model.ctrl_dof[info.ctrl_offset..info.ctrl_offset + n];
        let forces = f.damping_force.iter().zip(&f.passive);
        let points = mv.iter().zip(forces).zip(&f.active_per_unit_a);
        for (((m, (cv, fp)), fa), dof) in points.zip(dofs) {
            let (v, va) = ((m - cv * h) + fp * h, fa * h);
            let (r, v, va) = match *dof {
                // a fixed control point has no rows
                CtrlDof::Fixed => continue,
                CtrlDof::Free(r) => (r, v, va),
                // a point on the globe acts on ω's rows through Jᵀ = [p]×: p × f
                CtrlDof::Globe(g) => (0, ws.arms[g].cross(&v), ws.arms[g].cross(&va)),
            };
            add_into(&mut ws.rhs[r..r + 3], v.as_slice());
            if let Some(col) = active_col.as_deref_mut() {
                add_into(&mut col[r..r + 3], va.as_slice());
            }
        }
    }
    if let Some(t) = model.trochlea_slide {
        ws.rhs[t.dof] = t.mass * state.trochlea_slide_dot + h * slide_force;
    }
    report.assembly_s += t0.elapsed().as_secs_f64();

    // assemble_constraints, factor_kkt, solve_velocities: repeat while the active set changes
    let mut applied = input.activation;
    loop {
        let t1 = Instant::now();
        assemble_constraints(model, state, ws, input);
        let values = ws.kkt.values_mut();
        let rows = ws.row_active.iter().zip(&ws.dual_diag_slots).zip(&ws.g);
        for (((active, &slot), g), rhs) in rows.zip(ws.rhs[n_p..].iter_mut()) {
            values[slot] = if *active { 0.0 } else { -1.0 };
            *rhs = if *active {
                -(model.opt.beta / h) * g * model.opt.row_scale
            } else {
                0.0
            };
        }
        report.assembly_s += t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        ws.kkt.factor().map_err(|e| renamed(e, model, state))?;
        report.factor_s += t2.elapsed().as_secs_f64();
        report.passes += 1;
        let t3 = Instant::now();
        let guessed = if let Some(choose) = chooser.as_deref_mut() {
            // solve_innervation: K is symmetric, so the globe rows of K⁻¹ (three adjoint
            // solves, y_k = K⁻¹ e_k) give v_f and every column of H_x as dot products with
            // the right-hand sides; the velocities are then refined from a fourth solve
            // at the previous step's activations (the same as the new ones in a steady
            // hold, close to them in smooth tracking), which saves one solve
            let mut sens = Sensitivity {
                v_f: Vector3::zeros(),
                h_x: Matrix3x6::zeros(),
            };
            let guess = &mut ws.adjoint[3];
            with_activation(
                &mut ws.guess_rhs,
                &ws.rhs,
                &state.activation,
                &ws.active_ranges,
                &ws.rhs_active,
            );
            guess.copy_from_slice(&ws.guess_rhs);
            // the rows only steer the QP's choice: unrefined, in one pass over the
            // factor (the velocity solve below is refined and checked)
            ws.kkt
                .solve_unrefined_many_units([0, 1, 2], &mut ws.adjoint, &mut ws.adjoint_work)
                .map_err(|e| renamed(e, model, state))?;
            for (k, y) in ws.adjoint[..3].iter().enumerate() {
                sens.v_f[k] = dot(y, &ws.rhs);
                for mi in 0..6 {
                    sens.h_x[(k, mi)] = ws.active_ranges[mi]
                        .iter()
                        .map(|r| dot(&y[r.clone()], &ws.rhs_active[mi][r.clone()]))
                        .sum();
                }
            }
            // (an error of the chooser, e.g. a QP that cannot be factored, is named
            // with the step and time like the step's own)
            let a = choose(&sens, state).map_err(|e| match e {
                e @ SimError::Numerical { .. } => e,
                e => numerical("innervation solver".into(), e.to_string()),
            })?;
            for (i, ai) in a.iter().enumerate() {
                if !(ai.is_finite() && (0.0..=1.0).contains(ai)) {
                    return Err(numerical(
                        format!("{} activation", MuscleName::ALL[i]),
                        format!("the innervation solver returned {ai}, not in [0, 1]"),
                    ));
                }
            }
            applied = a;
            true
        } else {
            false
        };
        // solve_velocities with the applied activations
        with_activation(
            &mut ws.x,
            &ws.rhs,
            &applied,
            &ws.active_ranges,
            &ws.rhs_active,
        );
        let solved = if guessed {
            ws.kkt
                .solve_from_guess(&mut ws.x, &ws.adjoint[3], &ws.guess_rhs)
        } else {
            ws.kkt.solve_in_place(&mut ws.x)
        };
        solved.map_err(|e| renamed(e, model, state))?;
        report.solve_s += t3.elapsed().as_secs_f64();
        // release contacts whose multiplier pulls (x holds −λ)
        let mut changed = false;
        for (ci, c) in model.constraints.iter().enumerate() {
            if matches!(c.kind, ConstraintKind::Contact { .. }) && state.contact_active[ci] {
                let lambda = -ws.x[n_p + model.row_offset[ci]];
                if lambda < 0.0 {
                    state.contact_active[ci] = false;
                    changed = true;
                }
            }
        }
        if !changed || report.passes >= model.opt.max_active_set_passes {
            break;
        }
    }

    // integrate: Rodrigues for the globe, explicit positions for the strands
    if let Some(k) = first_non_finite(&ws.x[..n_p]) {
        return Err(numerical(
            dof_name(model, k),
            "non-finite velocity after the solve".into(),
        ));
    }
    state.omega = Vector3::new(ws.x[0], ws.x[1], ws.x[2]);
    state.globe_q = integrate_orientation(&state.globe_q, &state.omega, h);
    // (a fixed control point stays where it is; joined ones move by the same velocity,
    // so they stay together bit for bit; a point on the globe moves with it, ω⁺ × p, and
    // is placed at R⁺·r by the formula its constraint measures)
    let globe_points = model.exact_groups.globe_points();
    let points = state.q.iter_mut().zip(state.q_dot.iter_mut());
    for ((q, q_dot), d) in points.zip(&model.ctrl_dof) {
        match *d {
            CtrlDof::Fixed => *q_dot = Vector3::zeros(),
            CtrlDof::Free(d) => {
                let v = Vector3::from_column_slice(&ws.x[d..d + 3]);
                *q_dot = v;
                *q += v * h;
            }
            CtrlDof::Globe(g) => {
                *q_dot = state.omega.cross(&ws.arms[g]);
                *q = globe_point(&state.globe_q, &globe_points[g]);
            }
        }
    }
    if let Some(t) = model.trochlea_slide {
        state.trochlea_slide_dot = ws.x[t.dof];
        state.trochlea_slide += h * state.trochlea_slide_dot;
        let (cp, cd) = t.scales(state.trochlea_slide);
        if !(cp > 0.1 && cd > 0.1) {
            return Err(numerical(
                "SO trochlea".into(),
                format!(
                    "tendon slide {} mm leaves almost no tendon on one side: the simulation \
                     diverged (a smaller time step or smoother activations may hold it)",
                    crate::table::readable(state.trochlea_slide * 1e3)
                ),
            ));
        }
    }
    state.activation = applied;
    state.t += h;
    state.step += 1;

    // track the trochlea contact parameter
    track_trochlea(model, state).map_err(|e| numerical("SO trochlea".into(), e.to_string()))?;

    // measure the constraint error after the step (the kkt values stay as factored)
    evaluate_constraints(model, state, ws, input, false);
    let (worst, violation) = worst_violation(model, ws);
    report.max_violation = violation;
    report.worst_constraint = worst;
    report.active_contacts = state.n_active_contacts(model);
    if !(violation.is_finite() && violation < 0.5 * model.length_scale) {
        return Err(SimError::Numerical {
            step: state.step - 1,
            t_s: state.t - h,
            what: report.worst_constraint.clone(),
            message: format!(
                "constraint violation {:.3} mm: the simulation diverged",
                violation * 1e3
            ),
        });
    }
    Ok(report)
}

/// The right-hand side at activations `a`: `rhs` + Σ a_i·∂rhs/∂a_i, the columns
/// visited only on their muscle's `ranges`.
fn with_activation(
    out: &mut [f64],
    rhs: &[f64],
    a: &[f64; 6],
    ranges: &[Vec<std::ops::Range<usize>>; 6],
    columns: &[Vec<f64>],
) {
    out.copy_from_slice(rhs);
    for ((ai, rs), col) in a.iter().zip(ranges).zip(columns) {
        for r in rs {
            for (x, d) in out[r.clone()].iter_mut().zip(&col[r.clone()]) {
                *x += ai * d;
            }
        }
    }
}

/// dst += src, element by element.
fn add_into(dst: &mut [f64], src: &[f64]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

/// w\[o..o + N\] += col: a column of a plain strand block into its window (a u8 offset
/// and N ≤ 3 stay within it, so the slice needs no bounds check).
fn add_column<const N: usize>(w: &mut [f64; WINDOW], o: u8, col: [f64; N]) {
    add_into(&mut w[usize::from(o)..][..N], &col);
}

/// Moves the control points to satisfy every bilateral constraint (globe held still):
/// Gauss–Newton on the mass-weighted least change, min ‖Δq‖_M s.t. G·Δq = −g, repeated
/// `iterations` times. Used by `Model::compile` to make the fitted rest shapes consistent
/// with the pulleys, the trochlea and the sliding points before the strands are rebuilt on
/// them. Returns the largest remaining violation \[m\].
///
/// # Errors
/// As [`step`] for a failed factorisation.
pub fn project_positions(
    model: &Model,
    state: &mut State,
    ws: &mut Workspace,
    iterations: usize,
) -> Result<f64> {
    let n_p = model.n_dof;
    let input = StepInput {
        activation: state.activation,
        lock_globe: true,
    };
    for _ in 0..iterations {
        // stop once converged: a solve with a right-hand side at rounding level is noise
        assemble_constraints(model, state, ws, &input);
        if worst_violation(model, ws).1 < 1e-12 {
            break;
        }
        // mass-only primal block
        ws.kkt.set_zero();
        for &(i, j, slot) in &ws.globe_slots {
            ws.kkt
                .add_value(slot, if i == j { model.globe.inertia } else { 0.0 });
        }
        // (a point on the globe does not move: the globe is locked)
        for (s, info) in model.strands.iter().enumerate() {
            let mass = info.strand.mass();
            for blk in ws.strand_slots[s]
                .iter()
                .filter(|b| b.globe == [None, None])
            {
                for i in 0..3 {
                    let slot = blk.slots[4 * i];
                    if slot != NO_SLOT {
                        ws.kkt.add_value(slot, mass.bands()[blk.a][blk.k]);
                    }
                }
            }
        }
        if let (Some(t), Some((diag, _))) = (model.trochlea_slide, &ws.slide_slots) {
            ws.kkt.add_value(*diag, t.mass);
        }
        assemble_constraints(model, state, ws, &input);
        ws.rhs.iter_mut().for_each(|v| *v = 0.0);
        for (r, active) in ws.row_active.iter().enumerate() {
            let slot = ws.dual_diag_slots[r];
            ws.kkt.values_mut()[slot] = if *active { 0.0 } else { -1.0 };
            ws.rhs[n_p + r] = if *active {
                -ws.g[r] * model.opt.row_scale
            } else {
                0.0
            };
        }
        ws.kkt.factor().map_err(|e| renamed(e, model, state))?;
        ws.x.copy_from_slice(&ws.rhs);
        ws.kkt
            .solve_in_place(&mut ws.x)
            .map_err(|e| renamed(e, model, state))?;
        for (i, d) in model.ctrl_dof.iter().enumerate() {
            if let Some(d) = d.own() {
                state.q[i] += Vector3::new(ws.x[d], ws.x[d + 1], ws.x[d + 2]);
            }
        }
        track_trochlea(model, state)?;
    }
    assemble_constraints(model, state, ws, &input);
    let (_, worst) = worst_violation(model, ws);
    Ok(worst)
}

/// Moves every tracked trochlea parameter u* to the closest point of its strand to the
/// trochlea (Newton–Raphson from the previous u*).
fn track_trochlea(model: &Model, state: &mut State) -> Result<()> {
    for c in &model.constraints {
        if let ConstraintKind::Trochlea {
            strand,
            point,
            slot,
        } = &c.kind
        {
            let q = state.strand_q(model, *strand);
            state.trochlea_u[*slot] = spline::closest_point(q, point, state.trochlea_u[*slot])?.u;
        }
    }
    Ok(())
}

/// The error of every constraint in the current state (largest row, \[m\]); contact
/// candidates report their penetration (0 when outside the globe). The constraints met
/// by the numbering of the unknowns ([`Model::exact`]) follow those with rows: they are
/// exact (0) in any state the step made from a consistent one.
pub fn constraint_errors(model: &Model, state: &State, ws: &mut Workspace) -> Vec<(String, f64)> {
    let mut s = state.clone();
    assemble_constraints(
        model,
        &mut s,
        ws,
        &StepInput {
            activation: state.activation,
            lock_globe: false,
        },
    );
    let mut errors: Vec<(String, f64)> = model
        .constraints
        .iter()
        .enumerate()
        .map(|(ci, c)| (c.name.clone(), constraint_error(model, ws, ci)))
        .collect();
    for (c, e) in model.exact.iter().zip(&ws.g_exact) {
        errors.push((c.name.clone(), *e));
    }
    errors
}

/// p = R·r of every globe point at `state`'s orientation, into `ws.arms`.
fn set_arms(model: &Model, state: &State, ws: &mut Workspace) {
    for (p, r) in ws.arms.iter_mut().zip(model.exact_groups.globe_points()) {
        *p = globe_point(&state.globe_q, r);
    }
}

/// The geometry the constraints read from `state`.
fn constraint_context<'a>(model: &'a Model, state: &'a State) -> ConstraintContext<'a> {
    ConstraintContext {
        q: (0..model.strands.len())
            .map(|s| state.strand_q(model, s))
            .collect(),
        knots: &model.knots,
        globe_q: state.globe_q,
        radius: model.globe.radius,
        trochlea_u: &state.trochlea_u,
    }
}

/// Evaluates every constraint row (coefficients into the KKT values, errors into `ws.g`)
/// and decides which rows are active this step.
fn assemble_constraints(model: &Model, state: &mut State, ws: &mut Workspace, input: &StepInput) {
    evaluate_constraints(model, state, ws, input, true);
}

/// Evaluates the constraint rows and errors; with `write_kkt` also writes the active
/// rows' coefficients into the KKT values (a measurement after the step does not).
///
/// The rows and errors depend only on the configuration (control points, orientation,
/// trochlea parameters), so when it is bit for bit the one of the last evaluation (the
/// measurement after the previous step, read again by the next step's assembly) they are
/// reused; the activity of each row is decided afresh.
fn evaluate_constraints(
    model: &Model,
    state: &mut State,
    ws: &mut Workspace,
    input: &StepInput,
    write_kkt: bool,
) {
    if !ws.constraints_at.matches(state) {
        set_arms(model, state, ws);
        let ctx = constraint_context(model, state);
        for (ci, c) in model.constraints.iter().enumerate() {
            let r0 = model.row_offset[ci];
            c.eval_into(
                &ctx,
                RowsOut {
                    values: &mut ws.row_values[ci],
                    g: &mut ws.g[r0..r0 + c.n_rows()],
                },
            );
            // coefficients c on a point on the globe act on ω: c·(ω × p) = (p × c)·ω
            for &(e, g) in &ws.globe_triples[ci] {
                let v = &mut ws.row_values[ci][e..e + 3];
                let moved = ws.arms[g].cross(&Vector3::new(v[0], v[1], v[2]));
                v.copy_from_slice(moved.as_slice());
            }
        }
        // the constraints met by the numbering: exact in the step's own states, measured
        // so that a state made elsewhere that breaks them is reported, not hidden (their
        // errors alone: nothing reads their coefficients)
        for (e, c) in ws.g_exact.iter_mut().zip(&model.exact) {
            let mut g = [0.0; 3];
            c.errors_into(&ctx, &mut g[..c.n_rows()]);
            *e = g.iter().map(|x| x.abs()).fold(0.0, f64::max);
        }
        ws.constraints_at.record(state);
    }
    let plans = ws.g_runs.iter().zip(&ws.row_values);
    let constraints = model.constraints.iter().zip(&model.row_offset);
    for (ci, ((c, &r0), ((runs, adds), row))) in constraints.zip(plans).enumerate() {
        let active = match c.kind {
            ConstraintKind::Contact { .. } => {
                // a candidate that comes within the margin turns on (its activity
                // depends on its own flag and row only)
                let on = state.contact_active[ci] || ws.g[r0] < model.opt.contact_margin;
                state.contact_active[ci] = on;
                on
            }
            ConstraintKind::GlobeLock => input.lock_globe,
            _ => true,
        };
        // (the rows of a constraint share its flag; written only when it changes, since
        // a fill of one to three flags is a call to memset, 139 per step)
        if ws.row_active[r0] != active {
            ws.row_active[r0..r0 + c.n_rows()].fill(active);
        }
        if write_kkt {
            let values = ws.kkt.values_mut();
            let scale = model.opt.row_scale;
            // entries that share a slot (two strand points of a row on a joined control
            // point) add up: the first sets it, the others add (0 + c, then + c', as a
            // cleared slot that every entry adds into); the first ones go in runs of
            // consecutive slots (one bounds check a run), the others after them
            for r in runs {
                let dst = &mut values[r.slot..r.slot + r.len];
                let src = &row[r.entry..r.entry + r.len];
                for (v, c) in dst.iter_mut().zip(src) {
                    *v = 0.0 + if active { c * scale } else { 0.0 };
                }
            }
            for w in adds {
                values[w.slot] += if active { row[w.entry] * scale } else { 0.0 };
            }
        }
    }
}

/// The error of constraint `ci` from the evaluated rows in `ws.g` \[m\]: the largest
/// row for a bilateral constraint, the penetration for a contact candidate, 0 for the lock.
fn constraint_error(model: &Model, ws: &Workspace, ci: usize) -> f64 {
    let (c, r0) = (&model.constraints[ci], model.row_offset[ci]);
    error_of(c, &ws.g[r0..r0 + c.n_rows()])
}

/// The error of constraint `c` from its rows `g` (as [`constraint_error`]).
fn error_of(c: &crate::constraint::Constraint, g: &[f64]) -> f64 {
    match c.kind {
        ConstraintKind::GlobeLock => 0.0,
        ConstraintKind::Contact { .. } => (-g[0]).max(0.0),
        _ => g.iter().map(|g| g.abs()).fold(0.0, f64::max),
    }
}

/// The constraint with the largest error (active bilateral rows, penetrating contacts
/// and the constraints met by the numbering).
fn worst_violation(model: &Model, ws: &Workspace) -> (String, f64) {
    let errors = model
        .constraints
        .iter()
        .zip(&model.row_offset)
        .map(|(c, &r0)| error_of(c, &ws.g[r0..r0 + c.n_rows()]))
        .chain(ws.g_exact.iter().copied());
    let mut worst = (None, 0.0);
    for (k, e) in errors.enumerate() {
        if e > worst.1 || !e.is_finite() {
            worst = (Some(k), e);
        }
    }
    let name = worst
        .0
        .and_then(|k| model.constraints.iter().chain(&model.exact).nth(k));
    (name.map_or_else(String::new, |c| c.name.clone()), worst.1)
}

/// Σ aᵢ·bᵢ in four interleaved partial sums (element i into sum i mod 4), then
/// (s₀ + s₁) + (s₂ + s₃): a fixed order, so the same value on every machine, without
/// one long chain of dependent additions.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    for (sk, (x, y)) in s.iter_mut().zip(ca.remainder().iter().zip(cb.remainder())) {
        *sk = x * y;
    }
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    (s[0] + s[1]) + (s[2] + s[3])
}

/// Names a scalar unknown: `globe ω` or `<strand> control point k`.
fn dof_name(model: &Model, k: usize) -> String {
    if k < 3 {
        return "globe angular velocity".into();
    }
    if model.trochlea_slide.is_some_and(|t| t.dof == k) {
        return "SO trochlea slide".into();
    }
    for (s, info) in model.strands.iter().enumerate() {
        for a in 0..info.strand.n_ctrl() {
            if model
                .ctrl(s, a)
                .own()
                .is_some_and(|d| (d..d + 3).contains(&k))
            {
                return format!("{} control point {a}", info.strand.name());
            }
        }
    }
    format!("unknown {k}")
}

/// Names a KKT row: an unknown, or a constraint.
fn row_name(model: &Model, row: usize) -> String {
    if row < model.n_dof {
        return dof_name(model, row);
    }
    let r = row - model.n_dof;
    let ci = model
        .row_offset
        .partition_point(|&o| o <= r)
        .saturating_sub(1);
    model
        .constraints
        .get(ci)
        .map_or_else(|| format!("row {row}"), |c| c.name.clone())
}

/// Fills the step, time and names into an error from the KKT solver.
fn renamed(e: SimError, model: &Model, state: &State) -> SimError {
    match e {
        SimError::Numerical { what, message, .. } => {
            let named = what
                .split_whitespace()
                .find_map(|w| {
                    w.trim_matches(|c: char| !c.is_ascii_digit())
                        .parse::<usize>()
                        .ok()
                })
                .map(|row| row_name(model, row))
                .unwrap_or(what);
            SimError::Numerical {
                step: state.step,
                t_s: state.t,
                what: named,
                message,
            }
        }
        other => SimError::Numerical {
            step: state.step,
            t_s: state.t,
            what: "KKT".into(),
            message: other.to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    /// The four-lane dot product is exact where the serial one is (integers) for every
    /// length and remainder, and its order is fixed: lane k sums the elements i ≡ k mod 4.
    #[test]
    fn dot_sums_every_element_in_its_lane() {
        for n in 0..13 {
            let a: Vec<f64> = (0..n).map(|i| (i % 7) as f64 - 3.0).collect();
            let b: Vec<f64> = (0..n).map(|i| (i % 5) as f64 + 1.0).collect();
            let serial: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert_eq!(super::dot(&a, &b), serial, "n = {n}");
        }
        // 1e16 + 1 − 1e16 loses the 1 in a serial sum; lanes 0 and 1 keep it apart
        let a = [1e16, 1.0, 0.0, 0.0, -1e16];
        let b = [1.0; 5];
        assert_eq!(super::dot(&a, &b), (-1e16 + 1e16) + 1.0);
    }
}
