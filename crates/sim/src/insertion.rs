//! The force each muscle exerts on the globe at its insertion.
//!
//! The distal strand of a muscle (its tendon; the IO's belly) ends in a control point
//! on the globe. The force the strand applies there is that control point's generalised
//! force, f_end = −∫ T(u) t(u) N'_end(u) du (DESIGN §2), a weighted mean of the tension
//! over the last knot span. Its component back along the strand, F = −f_end · t(1), is
//! the muscle force this module reports (positive in tension) \[N\]. It is the force
//! that turns the globe, through the insertion.
//!
//! It is not the tension at the strand's last quadrature point, which `sim simulate`
//! reported until 2026-12-22. Where a stiff tendon leaves the globe (the straight path
//! meeting the wrap), the cubic spline cannot follow the path's change of curvature at
//! one uniform stretch, and the point tension ripples about the transmitted force,
//! compressive in places; the integrated forces are what the dynamics uses, and they
//! balance. Measured on the default model, a muscle held at a = 0.4 or 0.7 for 0.3 s:
//!
//! | tendon | a | point tension \[N\] | length-weighted mean \[N\] | F \[N\] |
//! | --- | --- | --- | --- | --- |
//! | LR (wrapped) | 0.7 | 0.4435 .. 0.4451 | 0.4443 | 0.4430 |
//! | MR (leaves the globe mid-tendon) | 0.4 | −0.13 .. 0.71 | 0.2647 | 0.2655 |
//! | SR | 0.7 | −0.05 .. 0.65 | 0.3491 | 0.3477 |
//!
//! F agrees with the distal strand's mean tension to 1 % for the tendons (measured: at
//! most 0.6 %), and to 3 % for the IO, whose distal strand is its belly (measured: 2.5
//! to 2.7 % below at a = 0.1, 0.4 and 0.7) (test
//! `insertion_force_is_what_the_distal_strand_carries`). Before the bellies were fitted
//! through their pulleys (`spline::fit_polyline_pinned`), every rectus tendon rippled,
//! the LR's from −0.18 to 1.14 N at a = 0.7, and the SO's last point read −0.05 N
//! against 0.16 N carried.

use nalgebra::Vector3;

use crate::error::{Result, SimError};
use crate::model::Model;
use crate::spec::MuscleName;
use crate::spline;
use crate::state::State;
use crate::strand::StrandForces;

/// Buffers for [`InsertionForces::eval`]; build once per model.
#[derive(Debug, Clone)]
pub struct InsertionForces {
    /// The distal strand of each muscle, [`MuscleName::ALL`] order.
    distal: Vec<usize>,
    /// One force buffer per distal strand.
    bufs: Vec<StrandForces>,
}

impl InsertionForces {
    /// Buffers for `model`'s six distal strands.
    pub fn new(model: &Model) -> Self {
        let distal: Vec<usize> = model
            .muscles
            .iter()
            .map(|m| m.tendon.unwrap_or(m.bellies[0]))
            .collect();
        let bufs = distal
            .iter()
            .map(|&s| StrandForces::new(&model.strands[s].strand))
            .collect();
        InsertionForces { distal, bufs }
    }

    /// The force each muscle exerts at its insertion in `state`, at the state's
    /// activations, [`MuscleName::ALL`] order \[N\] (positive in tension).
    ///
    /// # Errors
    /// [`SimError::Numerical`] naming the muscle if its distal strand cannot be
    /// evaluated (a non-finite state, a zero-length end tangent).
    pub fn eval(&mut self, model: &Model, state: &State) -> Result<[f64; 6]> {
        let mut out = [0.0; 6];
        for (i, (&s, buf)) in self.distal.iter().zip(&mut self.bufs).enumerate() {
            let name = MuscleName::ALL[i];
            let fail = |message: String| SimError::Numerical {
                step: state.step,
                t_s: state.t,
                what: format!("{name} insertion force"),
                message,
            };
            let info = &model.strands[s];
            let range = info.ctrl_offset..info.ctrl_offset + info.strand.n_ctrl();
            let a = model
                .strand_activation_index(s)
                .map_or(0.0, |k| state.activation[k]);
            buf.rest_scale = model.rest_scale(state, s);
            let q = &state.q[range.clone()];
            info.strand
                .forces_into(q, &state.q_dot[range], a, model.strand_law(s), buf)
                .map_err(|e| fail(e.to_string()))?;
            let t: Vector3<f64> = spline::tangent(q, 1.0).map_err(|e| fail(e.to_string()))?;
            let norm = t.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(fail(
                    "the distal strand has no tangent at its insertion".into(),
                ));
            }
            let f_end = buf.total.last().copied().unwrap_or_else(Vector3::zeros);
            out[i] = -f_end.dot(&t) / norm;
        }
        Ok(out)
    }
}
