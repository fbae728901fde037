//! `State`: the least a restart needs (STYLE §6.2).
//!
//! Time, globe orientation and angular velocity, every control point and its velocity,
//! the activations applied at the last step, the contact active set and the tracked
//! trochlea parameters. No derived quantities: forces, Jacobians and factorisations live
//! in the `Workspace` and are recomputed every step.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::constraint::ConstraintKind;
use crate::model::Model;

/// The simulation state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Simulated time \[s\].
    pub t: f64,
    /// Steps taken.
    pub step: usize,
    /// Globe orientation (globe body → orbit).
    pub globe_q: UnitQuaternion<f64>,
    /// Globe angular velocity, orbit frame \[rad/s\].
    pub omega: Vector3<f64>,
    /// All control points, strand after strand \[m\].
    pub q: Vec<Vector3<f64>>,
    /// Their velocities \[m/s\].
    pub q_dot: Vec<Vector3<f64>>,
    /// Activations of the last step, [`crate::spec::MuscleName::ALL`] order \[1\].
    pub activation: [f64; 6],
    /// Contact active set, one flag per constraint (false for non-contact constraints).
    pub contact_active: Vec<bool>,
    /// Tracked trochlea parameters u*.
    pub trochlea_u: Vec<f64>,
    /// SO tendon slide through the trochlea s \[m\] ([`crate::model::TrochleaSlide`]).
    #[serde(default)]
    pub trochlea_slide: f64,
    /// Its rate ṡ \[m/s\].
    #[serde(default)]
    pub trochlea_slide_dot: f64,
}

impl State {
    /// Primary position at rest: the model's settled primary-position control points
    /// (the rest shapes before settling), identity orientation, zero velocities, the
    /// primary-position activations and the settled contact set.
    pub fn primary(model: &Model) -> State {
        let q: Vec<Vector3<f64>> = if model.primary_q.len() == model.n_ctrl {
            model.primary_q.clone()
        } else {
            model
                .strands
                .iter()
                .flat_map(|s| s.strand.rest().to_vec())
                .collect()
        };
        State {
            t: 0.0,
            step: 0,
            globe_q: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            q_dot: vec![Vector3::zeros(); q.len()],
            q,
            activation: model.primary_activation,
            contact_active: if model.primary_contact_active.len() == model.constraints.len() {
                model.primary_contact_active.clone()
            } else {
                vec![false; model.constraints.len()]
            },
            trochlea_u: model.trochlea_u0.clone(),
            trochlea_slide: model.primary_trochlea_slide,
            trochlea_slide_dot: 0.0,
        }
    }

    /// Control points of strand `s`.
    pub fn strand_q<'a>(&'a self, model: &Model, s: usize) -> &'a [Vector3<f64>] {
        let info = &model.strands[s];
        &self.q[info.ctrl_offset..info.ctrl_offset + info.strand.n_ctrl()]
    }

    /// Number of active contact rows.
    pub fn n_active_contacts(&self, model: &Model) -> usize {
        model
            .constraints
            .iter()
            .zip(&self.contact_active)
            .filter(|(c, a)| **a && matches!(c.kind, ConstraintKind::Contact { .. }))
            .count()
    }
}
