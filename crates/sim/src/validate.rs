//! One-screen summaries for `sim validate` (issue #2).
//!
//! Reads a validated [`ModelSpec`] or [`ExperimentDef`], loads what they reference
//! (curves, data files) so that a broken reference fails here rather than in a run,
//! and formats what a researcher checks first: lengths, strengths, pulling directions,
//! time step, data file and its status (MODELLED / DIGITISED / ...).

use std::fmt::Write;

use crate::error::Result;
use crate::experiment::runner::check_inputs;
use crate::experiment::{ExperimentDef, ExperimentKind};
use crate::model::Model;
use crate::spec::ModelSpec;
use crate::table::Table;

/// Adds the line that says a model is fitted, with the fields and what they were fitted
/// against, if a fit set any of its fields (the rest of a summary reads as the base
/// model's).
fn fitted_line(s: &mut String, spec: &ModelSpec) {
    let fitted = spec.fitted_fields();
    if fitted.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "FITTED model: {} field(s) set by a fit ({}); {}",
        fitted.len(),
        fitted
            .iter()
            .map(|(f, _)| f.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        if fitted.iter().any(|(_, src)| src.contains("MODELLED")) {
            "fitted against MODELLED data: its values show the machinery, not eyes"
        } else {
            "see each field's source for the fit and its data"
        }
    );
}

/// Summary of a model file, after compiling it as a run does (its curves file read, the
/// named curves built, the geometry checked), so that a broken curves file or a curve
/// name the file lacks fails here rather than in `sim simulate` or `sim run`.
///
/// # Errors
/// Any error from [`Model::compile`]: the curves file or a curve, named.
pub fn model_summary(spec: &ModelSpec) -> Result<String> {
    Model::compile(spec)?;
    let mut s = spec.summary();
    let curves = spec.curves_path();
    let t = Table::read_any(&curves)?;
    let status = t.distinct("status")?;
    let _ = writeln!(
        s,
        "curves: {} ({} points; active `{}`, passive `{}`; status {})",
        curves.display(),
        t.len(),
        spec.force_model.active_curve,
        spec.force_model.passive_curve,
        status.join("/")
    );
    fitted_line(&mut s, spec);
    if let Some(angle) = spec.so_reflection_angle_deg() {
        let q = &spec.so_trochlea.reflection_angle_deg;
        let flag = match (q.min, q.max) {
            (Some(lo), Some(hi)) if !(lo..=hi).contains(&angle) => format!(
                "; OUTSIDE the file's range [{lo}, {hi}] deg: check the SO origin, trochlea \
                 and insertion, or the angle"
            ),
            (Some(lo), Some(hi)) => format!(", within the file's range [{lo}, {hi}] deg"),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "SO at the trochlea: the segments to the origin and the insertion meet at \
             {angle:.1} deg; so_trochlea.reflection_angle_deg = {} deg{flag}",
            q.value
        );
    }
    Ok(s)
}

/// Summary of an experiment file and its model, after reading everything the run reads
/// ([`check_inputs`]: the compiled model with its curves, the data through the kind's
/// loader); the data file's `status` column is reported so a MODELLED stand-in is visible
/// from the first command.
///
/// # Errors
/// As [`check_inputs`]: the model, its curves or the data file, each named.
pub fn experiment_summary(def: &ExperimentDef, model: &ModelSpec) -> Result<String> {
    check_inputs(def, model)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "experiment `{}` (kind {}): {}",
        def.name,
        def.kind_name(),
        def.path.display()
    );
    let _ = writeln!(s, "{}", def.description);
    let _ = writeln!(
        s,
        "model: {} (`{}`), dt = {} ms",
        def.model_path().display(),
        model.meta.name,
        def.dt_s * 1e3
    );
    // (an experiment on a model a fit wrote says so, as the model's own summary does)
    fitted_line(&mut s, model);
    if let Some(o) = &def.model_overrides {
        let text = toml::to_string(o).unwrap_or_default();
        let _ = writeln!(
            s,
            "model overrides (merged into the model file): {}",
            text.trim().replace('\n', "; ")
        );
    }
    let i = &def.innervation;
    let time_constant =
        |tau: Option<f64>| tau.map_or("none (instant)".to_string(), |t| format!("{} ms", t * 1e3));
    let _ = writeln!(
        s,
        "innervation QP: w_x = {}, w_a = {}, a0 = {}, v_max = {} deg/s, p_max = {} deg, feedback {} /s, \
         activation time constant {}, deactivation time constant {}",
        i.w_velocity,
        i.w_activation,
        i.a0,
        i.v_max_deg_s,
        i.p_max_deg,
        i.feedback_gain_per_s,
        time_constant(i.activation_time_constant_s),
        time_constant(i.deactivation_time_constant_s),
    );
    match &def.experiment {
        ExperimentKind::Pursuit(p) => {
            let _ = writeln!(
                s,
                "pursuit: +{a} -> -{a} deg in {} s, {} frames every {} ms, muscles {:?}, segments {:?}",
                p.duration_s,
                p.n_frames,
                p.frame_interval_s * 1e3,
                p.muscles,
                p.segments,
                a = p.amplitude_deg
            );
        }
        ExperimentKind::Saccade(sc) => {
            let _ = writeln!(
                s,
                "saccade: {} deg abduction from {} deg at {} deg elevation; waveform eta = {} deg/s, c = {} deg; FR = {} + {} E + {} dE/dt drives {}",
                sc.amplitude_deg,
                sc.start_h_deg,
                sc.elevation_deg,
                sc.eta_deg_s,
                sc.c_deg,
                sc.fr_b,
                sc.fr_k,
                sc.fr_r,
                sc.prescribed
            );
        }
        ExperimentKind::Sop(sop) => {
            let _ = writeln!(
                s,
                "sop: {} palsied, grid of {} x {} gazes (h {:?}, v {:?} deg); fixation {} s, palsy run \
                 to rest (|omega| < {} deg/s for {} s), {} to {} s",
                sop.palsied,
                sop.grid.h_deg.len(),
                sop.grid.v_deg.len(),
                sop.grid.h_deg,
                sop.grid.v_deg,
                sop.settle_s,
                sop.rest_speed_deg_s,
                crate::track::REST_WINDOW_S,
                sop.settle_s,
                sop.max_settle_s
            );
        }
        ExperimentKind::InnervationMaps(m) => {
            let _ = writeln!(
                s,
                "innervation maps: grid of {} x {} gazes (h {} to {}, v {} to {} deg)",
                m.grid.h_deg.len(),
                m.grid.v_deg.len(),
                m.grid.h_deg.first().copied().unwrap_or(f64::NAN),
                m.grid.h_deg.last().copied().unwrap_or(f64::NAN),
                m.grid.v_deg.first().copied().unwrap_or(f64::NAN),
                m.grid.v_deg.last().copied().unwrap_or(f64::NAN)
            );
        }
    }
    if let (Some(c), Some(path)) = (&def.compare, def.data_path()) {
        let t = Table::read_any(&path)?;
        let status_col = t
            .headers()
            .iter()
            .find(|h| h.starts_with("status"))
            .cloned();
        let status = match status_col {
            Some(col) => t.distinct(&col)?.join("/"),
            None => "unknown (no status column)".into(),
        };
        let _ = writeln!(
            s,
            "data: {} ({} rows, status {}), metrics {:?}",
            path.display(),
            t.len(),
            status,
            c.metrics
        );
        if status.contains("MODELLED") {
            let _ = writeln!(
                s,
                "NOTE: the comparison data are a MODELLED stand-in, not measurements (see the data folder's README)"
            );
        }
    }
    Ok(s)
}
