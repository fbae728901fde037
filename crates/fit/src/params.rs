//! Fit parameters and the one mapping θ → [`ModelSpec`] (nothing else edits models).
//!
//! A parameter is named from a fixed catalogue; each name is one place in the model file:
//!
//! | name | unit | model field |
//! |---|---|---|
//! | `coupling_stiffness` | gf/mm | `ir_io_coupling.stiffness_gf_per_mm` |
//! | `tendon_youngs_modulus` | MPa | `materials.tendon_youngs_modulus_mpa` (shared by every tendon) |
//! | `fl_active_force_scale` | 1 | `force_model.fl_active_force_scale` (shared) |
//! | `fl_active_length_scale` | 1 | `force_model.fl_active_length_scale` (shared) |
//! | `fl_passive_force_scale` | 1 | `force_model.fl_passive_force_scale` (shared) |
//! | `passive_viscosity` | s/m | `force_model.passive_viscosity_s_per_m` |
//! | `orbital_stiffness` | gf·mm/deg | `orbital_tissue.k_linear_gf_mm_per_deg` |
//! | `orbital_damping` | gf·mm·s/deg | `orbital_tissue.damping_gf_mm_s_per_deg` |
//! | `pulley_ap_offset.<M>` | mm | `muscle.<M>.pulley_mm` y (anterior +), relative to the file |
//! | `pulley_azimuth.<M>` | deg | `muscle.<M>.pulley_axis` turned about the orbit's z axis |
//! | `pulley_elevation.<M>` | deg | `muscle.<M>.pulley_axis` tilted towards +z |
//! | `fl_active_force_factor.<N>` | 1 | `muscle.<N>.factors.fl_active_force`, on top of the shared scale |
//! | `fl_active_length_factor.<N>` | 1 | `muscle.<N>.factors.fl_active_length` |
//! | `fl_passive_force_factor.<N>` | 1 | `muscle.<N>.factors.fl_passive_force` |
//! | `tendon_stiffness_factor.<N>` | 1 | `muscle.<N>.factors.tendon_youngs_modulus`, on top of the shared modulus |
//!
//! `<M>` is a rectus (LR, MR, SR, IR); `<N>` any of the six muscles (a muscle with a
//! tendon, every one but the IO, for the tendon factor). The factors default to 1. Defaults and bounds come from the model file's
//! `{value, min, max}` unless the fit config overrides them; the pulley offsets default
//! to 0 with bounds from the file's `pulley_mm` range (y) and the angles to 0 ± 10°
//! (ESTIMATED: the file gives no range for the axis). Bounds a config gives may narrow
//! the model's range but not go beyond it (the model after the config's
//! `model_overrides`: widen the range there to fit beyond it): a point outside makes a
//! model the simulator refuses, so [`Param::resolve_against`] refuses such bounds when
//! the config is read, naming the parameter, the range and the model's field. A
//! parameter whose field has no range in the file (the pulley angles, the per-muscle
//! factors) takes any bounds at which the model validates (a factor > 0, a pulley axis
//! within `sim::spec::MAX_PULLEY_AXIS_ANGLE_DEG` of its muscle's path). Each bound is
//! checked with the other parameters at their defaults, not at the box's corners: a
//! muscle's azimuth and elevation of ±40° each pass, and the trial points at (40°, 40°),
//! 54° from the path, fail as simulations, named in the log. At the default ±10° (and
//! the pulley offsets' ranges) every corner is within 21° of the path. The FL scales are
//! shared by all muscles; a muscle's own factor multiplies its share.
//!
//! The optimiser works in internal coordinates x = T(θ) / s, T the identity or ln, s the
//! parameter's `scale` (default: a quarter of the bound range for the identity, 1 for
//! ln), so that unit steps in x are comparable across parameters.

use nalgebra::{Rotation3, Unit, Vector3};
use serde::{Deserialize, Serialize};
use sim::spec::{ModelSpec, MuscleName, Scalar};

use crate::error::{FitError, Result};

/// How a parameter is mapped to the optimiser's coordinate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Transform {
    /// x = θ / s.
    Identity,
    /// x = ln θ / s (θ > 0).
    Log,
}

/// A parameter as written in a fit config (`[[parameter]]`); omitted fields default from
/// the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamConfig {
    /// Catalogue name.
    pub name: String,
    /// Start value (default: the model file's value).
    #[serde(default)]
    pub default: Option<f64>,
    /// Lower bound (default: the model file's `min`).
    #[serde(default)]
    pub lower: Option<f64>,
    /// Upper bound (default: the model file's `max`).
    #[serde(default)]
    pub upper: Option<f64>,
    /// Scale s of the internal coordinate.
    #[serde(default)]
    pub scale: Option<f64>,
    /// Transform (default identity).
    #[serde(default)]
    pub transform: Option<Transform>,
}

/// Accessor of one scalar field of a model spec.
type ScalarField = fn(&mut ModelSpec) -> &mut Scalar;

/// What a catalogue name points at.
#[derive(Debug, Clone, Copy)]
enum Slot {
    /// A scalar field, with its name in the model file (`force_model.fl_active_length_scale`).
    Scalar(ScalarField, &'static str),
    /// One of the muscle's `factors` (FL scalings, tendon modulus).
    MuscleFactor(MuscleName, FactorField),
    PulleyOffset(MuscleName),
    PulleyAzimuth(MuscleName),
    PulleyElevation(MuscleName),
}

/// A resolved parameter.
#[derive(Debug, Clone, Serialize)]
pub struct Param {
    /// Catalogue name.
    pub name: String,
    /// Unit.
    pub unit: &'static str,
    /// Start value.
    pub default: f64,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Scale s.
    pub scale: f64,
    /// Transform.
    pub transform: Transform,
    #[serde(skip)]
    slot: Slot,
}

/// Access to one field of a muscle's `factors`.
type FactorField = fn(&mut sim::spec::MuscleFactors) -> &mut f64;

/// Per-muscle factor parameters: `<name>.<MUSCLE>`, dimensionless, default 1, on top of
/// the shared value of the same curve or modulus.
fn factor_slot(kind: &str) -> Option<FactorField> {
    let f: FactorField = match kind {
        "fl_active_force_factor" => |f| &mut f.fl_active_force,
        "fl_active_length_factor" => |f| &mut f.fl_active_length,
        "fl_passive_force_factor" => |f| &mut f.fl_passive_force,
        "tendon_stiffness_factor" => |f| &mut f.tendon_youngs_modulus,
        _ => return None,
    };
    Some(f)
}

/// Default bounds of a per-muscle factor when the config gives none (the model file has
/// no range for them): a factor of two either way (ASSUMED, the tool's choice).
const FACTOR_BOUNDS: (f64, f64) = (0.5, 2.0);

/// The accessor, the unit and the model file's name of a scalar parameter's field.
fn scalar_slot(name: &str) -> Option<(ScalarField, &'static str, &'static str)> {
    let s: (ScalarField, &'static str, &'static str) = match name {
        "coupling_stiffness" => (
            |m| &mut m.ir_io_coupling.stiffness_gf_per_mm,
            "gf/mm",
            "ir_io_coupling.stiffness_gf_per_mm",
        ),
        "tendon_youngs_modulus" => (
            |m| &mut m.materials.tendon_youngs_modulus_mpa,
            "MPa",
            "materials.tendon_youngs_modulus_mpa",
        ),
        "fl_active_force_scale" => (
            |m| &mut m.force_model.fl_active_force_scale,
            "1",
            "force_model.fl_active_force_scale",
        ),
        "fl_active_length_scale" => (
            |m| &mut m.force_model.fl_active_length_scale,
            "1",
            "force_model.fl_active_length_scale",
        ),
        "fl_passive_force_scale" => (
            |m| &mut m.force_model.fl_passive_force_scale,
            "1",
            "force_model.fl_passive_force_scale",
        ),
        "passive_viscosity" => (
            |m| &mut m.force_model.passive_viscosity_s_per_m,
            "s/m",
            "force_model.passive_viscosity_s_per_m",
        ),
        "orbital_stiffness" => (
            |m| &mut m.orbital_tissue.k_linear_gf_mm_per_deg,
            "gf mm/deg",
            "orbital_tissue.k_linear_gf_mm_per_deg",
        ),
        "orbital_damping" => (
            |m| &mut m.orbital_tissue.damping_gf_mm_s_per_deg,
            "gf mm s/deg",
            "orbital_tissue.damping_gf_mm_s_per_deg",
        ),
        _ => return None,
    };
    Some(s)
}

/// Every catalogue name (for error messages and docs).
pub fn catalogue() -> Vec<String> {
    let mut v: Vec<String> = [
        "coupling_stiffness",
        "tendon_youngs_modulus",
        "fl_active_force_scale",
        "fl_active_length_scale",
        "fl_passive_force_scale",
        "passive_viscosity",
        "orbital_stiffness",
        "orbital_damping",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for kind in ["pulley_ap_offset", "pulley_azimuth", "pulley_elevation"] {
        for m in ["LR", "MR", "SR", "IR"] {
            v.push(format!("{kind}.{m}"));
        }
    }
    for kind in [
        "fl_active_force_factor",
        "fl_active_length_factor",
        "fl_passive_force_factor",
    ] {
        for m in MuscleName::ALL {
            v.push(format!("{kind}.{m}"));
        }
    }
    for m in MuscleName::ALL.into_iter().filter(|m| *m != MuscleName::IO) {
        v.push(format!("tendon_stiffness_factor.{m}"));
    }
    v
}

impl Param {
    /// Resolves a config entry against the base model; `field` names it in errors
    /// (`parameter[3]`). As [`Param::resolve_against`], the model named by its path.
    ///
    /// # Errors
    /// As [`Param::resolve_against`].
    pub fn resolve(cfg: &ParamConfig, base: &ModelSpec, field: &str) -> Result<Param> {
        let model = base.path.display().to_string();
        Self::resolve_against(cfg, base, field, &model)
    }

    /// Resolves a config entry against the base model (the model the fit simulates, its
    /// overrides applied); `field` names the entry in errors (`parameter[3]`) and `model`
    /// the model (its file, and the overrides applied to it).
    ///
    /// The bounds must lie within the range the model gives the field the parameter
    /// writes (its `{min, max}`, for a pulley offset the file's range of the coordinate
    /// less its value): every point outside it makes a model the simulator refuses, so a
    /// wider box would only hold trial points that fail. And the model must validate
    /// with the parameter at either bound (a per-muscle factor must be > 0).
    ///
    /// # Errors
    /// [`FitError::Config`] for an unknown name, a non-finite number, lower ≥ upper, a
    /// default outside the bounds, a non-positive scale, a log transform with a
    /// non-positive lower bound, bounds beyond the model's range, or a bound at which the
    /// model does not validate.
    pub fn resolve_against(
        cfg: &ParamConfig,
        base: &ModelSpec,
        field: &str,
        model: &str,
    ) -> Result<Param> {
        let bad = |m: String| FitError::Config {
            field: format!("{field} ({})", cfg.name),
            message: m,
        };
        let (slot, unit, value, min, max) = if let Some((f, unit, field)) = scalar_slot(&cfg.name) {
            let mut spec = base.clone();
            let q = f(&mut spec).clone();
            (Slot::Scalar(f, field), unit, q.value, q.min, q.max)
        } else {
            let (kind, m) = cfg.name.split_once('.').ok_or_else(|| {
                bad(format!(
                    "unknown parameter; known: {}",
                    catalogue().join(", ")
                ))
            })?;
            let muscle = MuscleName::parse(m).map_err(bad)?;
            let spec = base.muscle.get(muscle);
            if let Some(f) = factor_slot(kind) {
                if kind == "tendon_stiffness_factor" && spec.tendon_length_mm.value <= 0.0 {
                    return Err(bad(format!("{muscle} has no tendon")));
                }
                let mut factors = spec.factors;
                let v = *f(&mut factors);
                (
                    Slot::MuscleFactor(muscle, f),
                    "1",
                    v,
                    Some(FACTOR_BOUNDS.0),
                    Some(FACTOR_BOUNDS.1),
                )
            } else if !muscle.is_rectus() {
                return Err(bad(format!("{muscle} has no pulley")));
            } else {
                match kind {
                    "pulley_ap_offset" => {
                        let p = spec
                            .pulley_mm
                            .as_ref()
                            .ok_or_else(|| bad(format!("{muscle} has no pulley_mm")))?;
                        let y = p.value[1];
                        (
                            Slot::PulleyOffset(muscle),
                            "mm",
                            0.0,
                            p.min.map(|v| v[1] - y),
                            p.max.map(|v| v[1] - y),
                        )
                    }
                    "pulley_azimuth" => (
                        Slot::PulleyAzimuth(muscle),
                        "deg",
                        0.0,
                        Some(-10.0),
                        Some(10.0),
                    ),
                    "pulley_elevation" => (
                        Slot::PulleyElevation(muscle),
                        "deg",
                        0.0,
                        Some(-10.0),
                        Some(10.0),
                    ),
                    _ => {
                        return Err(bad(format!(
                            "unknown parameter; known: {}",
                            catalogue().join(", ")
                        )));
                    }
                }
            }
        };
        let lower = cfg
            .lower
            .or(min)
            .ok_or_else(|| bad("no lower bound in the config or the model file".into()))?;
        let upper = cfg
            .upper
            .or(max)
            .ok_or_else(|| bad("no upper bound in the config or the model file".into()))?;
        let default = cfg.default.unwrap_or(value);
        let transform = cfg.transform.unwrap_or(Transform::Identity);
        for (what, x) in [("lower", lower), ("upper", upper), ("default", default)] {
            if !x.is_finite() {
                return Err(bad(format!("{what} = {x:?} is not finite")));
            }
        }
        if lower >= upper {
            return Err(bad(format!("lower {lower:?} >= upper {upper:?}")));
        }
        if !(lower..=upper).contains(&default) {
            return Err(bad(format!(
                "default {default:?} outside [{lower:?}, {upper:?}]"
            )));
        }
        if transform == Transform::Log && lower <= 0.0 {
            return Err(bad(format!(
                "a log transform needs lower > 0, got {lower:?}"
            )));
        }
        let scale = cfg.scale.unwrap_or(match transform {
            Transform::Identity => (upper - lower) / 4.0,
            Transform::Log => 1.0,
        });
        if !(scale.is_finite() && scale > 0.0) {
            return Err(bad(format!("scale {scale:?} must be finite and > 0")));
        }
        let param = Param {
            name: cfg.name.clone(),
            unit,
            default,
            lower,
            upper,
            scale,
            transform,
            slot,
        };
        param
            .check_within_model(base, (min, max), model)
            .map_err(bad)?;
        Ok(param)
    }

    /// Refuses bounds the model cannot take: beyond the range the model gives the field
    /// this parameter writes (`range`, in θ's coordinate), or a bound at which the model
    /// does not validate. Each bound is written into a copy of `base` as a fit writes it
    /// ([`Param::apply`], with its rounding), so a bound that apply puts on the range is
    /// taken.
    fn check_within_model(
        &self,
        base: &ModelSpec,
        range: (Option<f64>, Option<f64>),
        model: &str,
    ) -> std::result::Result<(), String> {
        // (the range's ends to 12 significant digits: an offset's are differences, and
        // -11.7 - -9.0 prints as -2.6999999999999993)
        let short = |x: f64| format!("{x:.11e}").parse::<f64>().unwrap_or(x).to_string();
        let end = |x: Option<f64>, inf: &str| x.map_or(inf.to_string(), short);
        for (which, theta) in [("lower", self.lower), ("upper", self.upper)] {
            let mut spec = base.clone();
            self.apply(theta, &mut spec).map_err(|e| e.to_string())?;
            if let Some((name, v, min, max)) = self.model_field(&mut spec)
                && (min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m))
            {
                let unit = match self.unit {
                    "1" => String::new(),
                    u => format!(" {u}"),
                };
                let field = match self.slot {
                    Slot::PulleyOffset(_) => {
                        let y = self
                            .model_field(&mut base.clone())
                            .map_or(f64::NAN, |f| f.1);
                        format!(
                            "{name} y: [{}, {}] mm less its value {} mm",
                            end(min, "-inf"),
                            end(max, "inf"),
                            short(y)
                        )
                    }
                    _ => name,
                };
                return Err(format!(
                    "bounds [{}, {}]{unit} go beyond the model's range [{}, {}]{unit} ({model} \
                     {field}); narrow them or widen the model's min/max",
                    self.lower,
                    self.upper,
                    end(range.0, "-inf"),
                    end(range.1, "inf"),
                ));
            }
            spec.validate().map_err(|e| {
                format!("at its {which} bound {theta} the model does not validate: {e}")
            })?;
        }
        Ok(())
    }

    /// The model field this parameter writes where the model gives it a range: its name,
    /// value, min and max (for a pulley offset, the pulley's y coordinate). `None` for a
    /// parameter whose field has no range in the model file (the per-muscle factors, the
    /// pulley angles).
    fn model_field(&self, spec: &mut ModelSpec) -> Option<(String, f64, Option<f64>, Option<f64>)> {
        match self.slot {
            Slot::Scalar(f, name) => {
                let q = f(spec);
                Some((name.to_string(), q.value, q.min, q.max))
            }
            Slot::PulleyOffset(m) => spec.muscle.get(m).pulley_mm.as_ref().map(|p| {
                (
                    format!("muscle.{m}.pulley_mm"),
                    p.value[1],
                    p.min.map(|v| v[1]),
                    p.max.map(|v| v[1]),
                )
            }),
            Slot::MuscleFactor(..) | Slot::PulleyAzimuth(_) | Slot::PulleyElevation(_) => None,
        }
    }

    /// θ → x.
    pub fn to_internal(&self, theta: f64) -> f64 {
        match self.transform {
            Transform::Identity => theta / self.scale,
            Transform::Log => theta.ln() / self.scale,
        }
    }

    /// x → θ. The internal box maps onto [lower, upper] exactly: a point within the
    /// internal bounds whose θ falls outside by the transform's rounding (exp(ln 60) =
    /// 59.999999999999986) is put on the bound, so a fit that steps onto a bound does not
    /// make a model the file's range refuses.
    pub fn to_external(&self, x: f64) -> f64 {
        let theta = match self.transform {
            Transform::Identity => x * self.scale,
            Transform::Log => (x * self.scale).exp(),
        };
        let (lo, hi) = self.internal_bounds();
        if x >= lo && theta < self.lower {
            self.lower
        } else if x <= hi && theta > self.upper {
            self.upper
        } else {
            theta
        }
    }

    /// dθ/dx at x.
    pub fn dtheta_dx(&self, x: f64) -> f64 {
        match self.transform {
            Transform::Identity => self.scale,
            Transform::Log => self.scale * self.to_external(x),
        }
    }

    /// Bounds in x.
    pub fn internal_bounds(&self) -> (f64, f64) {
        (self.to_internal(self.lower), self.to_internal(self.upper))
    }

    /// Writes θ into `spec`.
    fn apply(&self, theta: f64, spec: &mut ModelSpec) -> Result<()> {
        match self.slot {
            Slot::Scalar(f, _) => f(spec).value = theta,
            Slot::MuscleFactor(m, f) => *f(&mut spec.muscle.get_mut(m).factors) = theta,
            Slot::PulleyOffset(m) => {
                if let Some(p) = spec.muscle.get_mut(m).pulley_mm.as_mut() {
                    // the bounds are the file's range less the coordinate, y + (min − y)
                    // can miss min by rounding: a coordinate within a few ulps outside
                    // the range is put on it (further out, validation names it)
                    let v = p.value[1] + theta;
                    let near =
                        |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs());
                    p.value[1] = match (p.min, p.max) {
                        (Some(mn), _) if v < mn[1] && near(v, mn[1]) => mn[1],
                        (_, Some(mx)) if v > mx[1] && near(v, mx[1]) => mx[1],
                        _ => v,
                    };
                }
            }
            Slot::PulleyAzimuth(m) | Slot::PulleyElevation(m) => {
                let ms = spec.muscle.get_mut(m);
                let axis = ms.pulley_axis.as_mut().ok_or_else(|| FitError::Config {
                    field: self.name.clone(),
                    message: format!("{m} has no pulley_axis"),
                })?;
                let a = Vector3::from(axis.value);
                let turn = if let Slot::PulleyAzimuth(_) = self.slot {
                    Vector3::z()
                } else {
                    // tilt towards +z: about the horizontal axis perpendicular to a
                    let h = a.cross(&Vector3::z());
                    if h.norm() < 1e-9 { Vector3::x() } else { -h }
                };
                let r = Rotation3::from_axis_angle(&Unit::new_normalize(turn), theta.to_radians());
                axis.value = (r * a).into();
            }
        }
        Ok(())
    }
}

/// The `[sources]` key of a value a fit set ([`mark_fitted`]), and what it means.
pub const FITTED_SOURCE: (&str, &str) = (
    sim::spec::FITTED_KEY,
    "a value set by `fit` (this file's header names the fit, its data and their status); \
     after ';' the parameter, the fit, its start value and the base model's source",
);

/// Marks the fields θ set in `spec` as fitted, so that the written model does not pass
/// a fitted value off as the base model's sourced one: each field's `source` becomes
/// `FITTED; <parameter> by <how> (start <start value>); base: <its source>` (a field that
/// two parameters set, a pulley axis's azimuth and elevation, names both, each with its
/// start value), and
/// [`FITTED_SOURCE`] joins the spec's `[sources]`. The muscles' `factors` carry no source;
/// the file's header lists them with every other fitted value.
pub fn mark_fitted(params: &[Param], spec: &mut ModelSpec, how: &str) {
    spec.sources
        .insert(FITTED_SOURCE.0.into(), FITTED_SOURCE.1.into());
    // the one field two parameters share: a pulley axis (azimuth and elevation); a
    // field marked by an earlier fit (a fitted model fitted again) is marked anew, with
    // that fit's source after `base:`
    let mut axes_marked: Vec<MuscleName> = Vec::new();
    for p in params {
        let shared = match p.slot {
            Slot::PulleyAzimuth(m) | Slot::PulleyElevation(m) => {
                let seen = axes_marked.contains(&m);
                axes_marked.push(m);
                seen
            }
            _ => false,
        };
        let source = match p.slot {
            Slot::Scalar(f, _) => Some(&mut f(spec).source),
            Slot::MuscleFactor(..) => None,
            Slot::PulleyOffset(m) => spec
                .muscle
                .get_mut(m)
                .pulley_mm
                .as_mut()
                .map(|v| &mut v.source),
            Slot::PulleyAzimuth(m) | Slot::PulleyElevation(m) => spec
                .muscle
                .get_mut(m)
                .pulley_axis
                .as_mut()
                .map(|v| &mut v.source),
        };
        if let Some(source) = source {
            let prefix = format!("{}; ", FITTED_SOURCE.0);
            *source = match source.strip_prefix(&prefix).filter(|_| shared) {
                Some(rest) => format!("{prefix}{} (start {}) and {rest}", p.name, p.default),
                None => format!(
                    "{prefix}{} by {how} (start {}); base: {source}",
                    p.name, p.default
                ),
            };
        }
    }
}

/// Applies θ (one value per parameter, in order) to a copy of `base`, validates it and
/// returns it. This is the only place a fit changes a model.
///
/// # Errors
/// [`FitError::Sim`] if the modified model does not validate.
pub fn apply(params: &[Param], theta: &[f64], base: &ModelSpec) -> Result<ModelSpec> {
    let mut spec = base.clone();
    for (p, &t) in params.iter().zip(theta) {
        p.apply(t, &mut spec)?;
    }
    spec.validate()?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> ModelSpec {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        ModelSpec::load(&root.join("datasets/orbit/human_right.toml")).unwrap()
    }

    fn cfg(name: &str) -> ParamConfig {
        ParamConfig {
            name: name.into(),
            default: None,
            lower: None,
            upper: None,
            scale: None,
            transform: None,
        }
    }

    #[test]
    fn defaults_come_from_the_model_file() {
        let b = base();
        let p = Param::resolve(&cfg("tendon_youngs_modulus"), &b, "parameter[0]").unwrap();
        assert_eq!((p.default, p.lower, p.upper), (500.0, 60.0, 1500.0));
        let q = Param::resolve(&cfg("pulley_ap_offset.LR"), &b, "parameter[1]").unwrap();
        assert_eq!(q.default, 0.0);
        assert!(q.lower < 0.0 && q.upper > 0.0);
    }

    #[test]
    fn per_muscle_factors_resolve_and_apply() {
        let b = base();
        let p = Param::resolve(&cfg("fl_active_force_factor.LR"), &b, "p").unwrap();
        assert_eq!((p.default, p.lower, p.upper, p.unit), (1.0, 0.5, 2.0, "1"));
        let q = Param::resolve(&cfg("tendon_stiffness_factor.SO"), &b, "p").unwrap();
        let s = apply(&[p, q], &[1.3, 0.7], &b).unwrap();
        assert_eq!(s.muscle.LR.factors.fl_active_force, 1.3);
        assert_eq!(s.muscle.SO.factors.tendon_youngs_modulus, 0.7);
        assert_eq!(s.muscle.MR.factors, b.muscle.MR.factors);
        let e = Param::resolve(&cfg("tendon_stiffness_factor.IO"), &b, "p").unwrap_err();
        assert!(e.to_string().contains("no tendon"), "{e}");
        assert!(catalogue().contains(&"fl_passive_force_factor.IO".to_string()));
    }

    /// The fields θ set say so: FITTED with the parameter, the fit and its start value,
    /// the base model's source kept after `base:`; a pulley axis that two parameters set
    /// names both, once; a fitted model fitted again keeps the first fit after `base:`;
    /// the marked spec still validates (FITTED is a key of its sources).
    #[test]
    fn fitted_fields_are_marked_as_fitted() {
        let b = base();
        let names = [
            "tendon_youngs_modulus",
            "pulley_azimuth.LR",
            "pulley_elevation.LR",
            "fl_passive_force_factor.IO",
        ];
        let ps: Vec<Param> = names
            .iter()
            .map(|n| Param::resolve(&cfg(n), &b, "p").unwrap())
            .collect();
        let mut s = apply(&ps, &[800.0, 5.0, 2.0, 1.2], &b).unwrap();
        mark_fitted(&ps, &mut s, "fit A");
        let tendon = |s: &ModelSpec| s.materials.tendon_youngs_modulus_mpa.source.clone();
        let axis = |s: &ModelSpec| s.muscle.LR.pulley_axis.as_ref().unwrap().source.clone();
        let (t0, a0) = (tendon(&b), axis(&b));
        let start = ps[0].default;
        assert_eq!(
            tendon(&s),
            format!("FITTED; tendon_youngs_modulus by fit A (start {start}); base: {t0}")
        );
        assert_eq!(
            axis(&s),
            format!(
                "FITTED; pulley_elevation.LR (start 0) and pulley_azimuth.LR by fit A \
                 (start 0); base: {a0}"
            )
        );
        assert!(s.sources.contains_key("FITTED"));
        s.validate().unwrap();
        // only the fitted fields changed their source (the factor has none)
        let mut back = s.clone();
        back.materials.tendon_youngs_modulus_mpa = b.materials.tendon_youngs_modulus_mpa.clone();
        back.muscle.LR.pulley_axis = b.muscle.LR.pulley_axis.clone();
        back.muscle.IO.factors = b.muscle.IO.factors;
        back.sources = b.sources.clone();
        assert_eq!(back, b);
        // fitted again: the new fit, then the first one after `base:`
        let once = tendon(&s);
        mark_fitted(&ps, &mut s, "fit B");
        assert_eq!(
            tendon(&s),
            format!("FITTED; tendon_youngs_modulus by fit B (start {start}); base: {once}")
        );
        assert!(
            axis(&s).starts_with(
                "FITTED; pulley_elevation.LR (start 0) and pulley_azimuth.LR by fit B"
            )
        );
        s.validate().unwrap();
    }

    #[test]
    fn apply_changes_exactly_the_named_field() {
        let b = base();
        let names = [
            "tendon_youngs_modulus",
            "pulley_ap_offset.MR",
            "pulley_azimuth.LR",
        ];
        let ps: Vec<Param> = names
            .iter()
            .map(|n| Param::resolve(&cfg(n), &b, "p").unwrap())
            .collect();
        let s = apply(&ps, &[800.0, 1.5, 5.0], &b).unwrap();
        assert_eq!(s.materials.tendon_youngs_modulus_mpa.value, 800.0);
        let (y0, y1) = (
            b.muscle.MR.pulley_mm.as_ref().unwrap().value[1],
            s.muscle.MR.pulley_mm.as_ref().unwrap().value[1],
        );
        assert!((y1 - y0 - 1.5).abs() < 1e-12);
        let a0 = Vector3::from(b.muscle.LR.pulley_axis.as_ref().unwrap().value);
        let a1 = Vector3::from(s.muscle.LR.pulley_axis.as_ref().unwrap().value);
        let az = |a: &Vector3<f64>| a.y.atan2(a.x).to_degrees();
        assert!((az(&a1) - az(&a0) - 5.0).abs() < 1e-9);
        assert!((a0.z - a1.z).abs() < 1e-12, "azimuth turns about z");
        // everything else is untouched
        let mut back = s.clone();
        back.materials.tendon_youngs_modulus_mpa.value = 500.0;
        back.muscle.MR.pulley_mm = b.muscle.MR.pulley_mm.clone();
        back.muscle.LR.pulley_axis = b.muscle.LR.pulley_axis.clone();
        assert_eq!(back, b);
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let b = base();
        let e = Param::resolve(&cfg("tendon_stiffnes"), &b, "parameter[2]").unwrap_err();
        assert!(e.to_string().contains("parameter[2]") && e.to_string().contains("unknown"));
        let mut c = cfg("coupling_stiffness");
        c.lower = Some(10.0);
        c.upper = Some(1.0);
        let e = Param::resolve(&c, &b, "parameter[0]").unwrap_err();
        assert!(e.to_string().contains("lower"), "{e}");
        let mut c = cfg("coupling_stiffness");
        c.default = Some(1000.0);
        let e = Param::resolve(&c, &b, "parameter[0]").unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
        let e = Param::resolve(&cfg("pulley_azimuth.SO"), &b, "parameter[0]").unwrap_err();
        assert!(e.to_string().contains("no pulley"), "{e}");
    }

    /// Bounds wider than the model's range of the field a parameter writes are refused
    /// when the parameter is resolved, naming the parameter, the model's range, the model
    /// file and its field (they were taken, and every trial point outside the range
    /// failed: a start at 1.3 ended the fit with "no start had a successful evaluation").
    /// Bounds on the range are taken; so are wide bounds of a parameter whose field has
    /// no range in the file (a pulley angle), while a factor's bound must still make a
    /// model that validates (> 0).
    #[test]
    fn bounds_beyond_the_models_range_are_refused() {
        let b = base();
        let model = b.path.display().to_string();
        let bounded = |name: &str, lower: f64, upper: f64| {
            let mut c = cfg(name);
            (c.lower, c.upper) = (Some(lower), Some(upper));
            c.default = Some(0.5 * (lower + upper));
            Param::resolve(&c, &b, "parameter[2]")
        };
        let mut c = cfg("fl_active_length_scale");
        (c.lower, c.upper, c.default) = (Some(0.5), Some(2.0), Some(1.3));
        let e = Param::resolve(&c, &b, "parameter[2]")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!(
                "fit config: `parameter[2] (fl_active_length_scale)`: bounds [0.5, 2] go beyond \
                 the model's range [0.8, 1.25] ({model} force_model.fl_active_length_scale); \
                 narrow them or widen the model's min/max"
            )
        );
        // one side beyond is enough, either side; the unit is named
        let e = bounded("tendon_youngs_modulus", 100.0, 1600.0).unwrap_err();
        assert!(
            e.to_string()
                .contains("bounds [100, 1600] MPa go beyond the model's range [60, 1500] MPa"),
            "{e}"
        );
        assert!(bounded("orbital_damping", -1.0, 0.1).is_err());
        // the pulley offsets: the file's range of the coordinate less its value
        let e = bounded("pulley_ap_offset.LR", -15.0, 3.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bounds [-15, 3] mm go beyond the model's range [-2.7, 4.5] mm")
                && e.contains("muscle.LR.pulley_mm y: [-11.7, -4.5] mm less its value -9 mm"),
            "{e}"
        );
        // on the range, as written by hand or taken from the file, is inside
        assert!(bounded("pulley_ap_offset.LR", -2.7, 4.5).is_ok());
        assert!(bounded("fl_active_length_scale", 0.8, 1.25).is_ok());
        assert!(bounded("passive_viscosity", 0.01, 5.0).is_ok());
        // no range in the file: not held to one, only to an axis the model takes (within
        // sim::spec::MAX_PULLEY_AXIS_ANGLE_DEG of the muscle's path, which the default
        // LR axis lies along)
        assert!(bounded("pulley_azimuth.LR", -40.0, 40.0).is_ok());
        let e = bounded("pulley_azimuth.LR", -40.0, 90.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("at its upper bound 90 the model does not validate")
                && e.contains("muscle.LR.pulley_axis.value")
                && e.contains("deg from the line of the muscle's path"),
            "{e}"
        );
        assert!(bounded("fl_active_force_factor.MR", 0.1, 10.0).is_ok());
        // but a bound must make a model the simulator takes
        let e = bounded("fl_active_force_factor.MR", 0.0, 2.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("at its lower bound 0 the model does not validate")
                && e.contains("factors.fl_active_force"),
            "{e}"
        );
        // the model's range is the model's as given: a range widened there is taken
        let mut wide = b.clone();
        wide.force_model.fl_active_length_scale.max = Some(2.5);
        wide.force_model.fl_active_length_scale.min = Some(0.4);
        assert!(Param::resolve(&c, &wide, "parameter[2]").is_ok());
    }

    /// Every catalogue parameter at either of its bounds, reached from the internal
    /// bounds as a fit reaches them, gives a model the file's ranges accept: without the
    /// snapping in `to_external`, the tendon modulus at its lower bound was
    /// exp(ln 60) = 59.999999999999986, below the file's minimum.
    #[test]
    fn every_parameter_at_its_bounds_makes_a_valid_model() {
        let b = base();
        let mut checked = 0;
        for name in catalogue() {
            for transform in [Transform::Identity, Transform::Log] {
                let mut c = cfg(&name);
                c.transform = Some(transform);
                let Ok(p) = Param::resolve(&c, &b, "p") else {
                    continue;
                };
                let (lo, hi) = p.internal_bounds();
                for x in [lo, hi] {
                    let theta = p.to_external(x);
                    assert!((p.lower..=p.upper).contains(&theta), "{name}: {theta}");
                    if let Err(e) = apply(std::slice::from_ref(&p), &[theta], &b) {
                        panic!("{name} ({transform:?}) at {theta}: {e}");
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 40, "{checked}");
        // a point outside the internal bounds is not moved onto them
        let p = Param::resolve(&cfg("tendon_youngs_modulus"), &b, "p").unwrap();
        assert!(p.to_external(p.internal_bounds().0 - 1e-3) < p.lower);
    }

    /// A pulley offset at its bound puts the coordinate on the file's range even where
    /// y + (min − y) misses min by rounding. That happens for about one coordinate and
    /// range in five drawn across zero (none of the shipped ones): the LR pulley's AP
    /// coordinate moved to 3.581 mm with the range [−0.08, 5.53] mm, where
    /// y + (min − y) = −0.08000000000000007.
    #[test]
    fn pulley_offset_at_its_bound_stays_in_the_range() {
        let mut b = base();
        let p = b.muscle.LR.pulley_mm.as_mut().unwrap();
        let (y, min, max) = (3.581, -0.08, 5.53);
        assert_ne!(y + (min - y), min, "the case rounds");
        p.value[1] = y;
        p.min.as_mut().unwrap()[1] = min;
        p.max.as_mut().unwrap()[1] = max;
        b.validate().unwrap();
        let q = Param::resolve(&cfg("pulley_ap_offset.LR"), &b, "p").unwrap();
        for x in [q.internal_bounds().0, q.internal_bounds().1] {
            let s = apply(std::slice::from_ref(&q), &[q.to_external(x)], &b).unwrap();
            let v = s.muscle.LR.pulley_mm.unwrap().value[1];
            assert!((min..=max).contains(&v), "{v}");
        }
    }

    #[test]
    fn transforms_round_trip() {
        let b = base();
        let mut c = cfg("fl_passive_force_scale");
        c.transform = Some(Transform::Log);
        let p = Param::resolve(&c, &b, "p").unwrap();
        for t in [0.3, 1.0, 3.7] {
            assert!((p.to_external(p.to_internal(t)) - t).abs() < 1e-12);
        }
        let x = p.to_internal(2.0);
        let h = 1e-6;
        let fd = (p.to_external(x + h) - p.to_external(x - h)) / (2.0 * h);
        assert!((fd - p.dtheta_dx(x)).abs() < 1e-6);
    }
}
