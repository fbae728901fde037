//! `ModelSpec`: the serde mirror of a model file, `datasets/orbit/*.toml` (STYLE §6.2).
//!
//! Field names carry their units (`radius_mm`, `max_isometric_force_gf`); conversion
//! to SI happens only when a `Model` is compiled, through [`crate::units`]. Every
//! number is a [`Quantity`]: a value, an optional `\[min, max\]` range (fitter bounds,
//! where the reference gives one) and the key of its source in the file's `\[sources\]`
//! table, so a model file documents its own provenance.
//!
//! [`ModelSpec::load`] parses and validates: unknown fields, missing fields, NaN or
//! infinite numbers, negative lengths or stiffnesses, `min > max`, values outside their
//! range, unknown source keys and unknown muscle names are all errors that name the file
//! and the dotted field path.
//!
//! A fit parameter edits a `ModelSpec` (which is then recompiled); nothing else does.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};

/// The six extraocular muscles, in the order used everywhere (tables, vectors, plots).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum MuscleName {
    /// Lateral rectus (abducens nerve, VI).
    LR,
    /// Medial rectus (III).
    MR,
    /// Superior rectus (III).
    SR,
    /// Inferior rectus (III).
    IR,
    /// Superior oblique (trochlear nerve, IV).
    SO,
    /// Inferior oblique (III).
    IO,
}

impl MuscleName {
    /// All six, in canonical order.
    pub const ALL: [MuscleName; 6] = [
        MuscleName::LR,
        MuscleName::MR,
        MuscleName::SR,
        MuscleName::IR,
        MuscleName::SO,
        MuscleName::IO,
    ];

    /// The abbreviation, e.g. `"LR"`.
    pub fn as_str(self) -> &'static str {
        match self {
            MuscleName::LR => "LR",
            MuscleName::MR => "MR",
            MuscleName::SR => "SR",
            MuscleName::IR => "IR",
            MuscleName::SO => "SO",
            MuscleName::IO => "IO",
        }
    }

    /// Parses an abbreviation.
    ///
    /// # Errors
    /// A message listing the valid names.
    pub fn parse(s: &str) -> std::result::Result<MuscleName, String> {
        MuscleName::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| format!("unknown muscle `{s}`; expected one of LR, MR, SR, IR, SO, IO"))
    }

    /// Index in [`MuscleName::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// True for the four recti.
    pub fn is_rectus(self) -> bool {
        matches!(
            self,
            MuscleName::LR | MuscleName::MR | MuscleName::SR | MuscleName::IR
        )
    }
}

impl std::fmt::Display for MuscleName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Serde readers of numbers and fixed-size arrays of numbers that take an array only
/// when the file gives exactly its length. With serde's own `[f64; N]`, the toml crate
/// (1.2) handed over the first N numbers of a longer array and dropped the rest, in a
/// model's inline tables and a fit config's tables alike: a comma typo in a point,
/// `value = [-13.0, -34, 0, -1.0]`, gave the point `[-13, -34, 0]` without a word. Used
/// for every fixed-size array of the model, experiment and fit files.
pub mod exact {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer};

    /// A value a file gives as a number or as an array of exactly `N` numbers.
    pub trait Exact: Sized {
        /// Reads the value, refusing an array of another length.
        ///
        /// # Errors
        /// The deserialiser's error, or `invalid length` naming both lengths.
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
    }

    impl Exact for f64 {
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            f64::deserialize(d)
        }
    }

    impl<const N: usize> Exact for [f64; N] {
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = Vec::<f64>::deserialize(d)?;
            let n = v.len();
            v.try_into().map_err(|_| {
                D::Error::invalid_length(n, &format!("an array of {N} numbers").as_str())
            })
        }
    }

    struct Read<T>(T);

    impl<'de, T: Exact> Deserialize<'de> for Read<T> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            T::read(d).map(Read)
        }
    }

    /// `deserialize_with` for a value.
    ///
    /// # Errors
    /// As [`Exact::read`].
    pub fn value<'de, D: Deserializer<'de>, T: Exact>(d: D) -> Result<T, D::Error> {
        T::read(d)
    }

    /// `deserialize_with` for an optional value (with `#[serde(default)]`).
    ///
    /// # Errors
    /// As [`Exact::read`].
    pub fn option<'de, D: Deserializer<'de>, T: Exact>(d: D) -> Result<Option<T>, D::Error> {
        Ok(Option::<Read<T>>::deserialize(d)?.map(|r| r.0))
    }

    /// `deserialize_with` for a list of values.
    ///
    /// # Errors
    /// As [`Exact::read`].
    pub fn list<'de, D: Deserializer<'de>, T: Exact>(d: D) -> Result<Vec<T>, D::Error> {
        Ok(Vec::<Read<T>>::deserialize(d)?
            .into_iter()
            .map(|r| r.0)
            .collect())
    }
}

/// A number (or a fixed-size array of numbers) with its range and source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound(deserialize = "T: exact::Exact"))]
pub struct Quantity<T> {
    /// The default value, in the unit named by the field.
    #[serde(deserialize_with = "exact::value")]
    pub value: T,
    /// Lower bound of the plausible range (fitter bound), where a source gives one.
    #[serde(
        default,
        deserialize_with = "exact::option",
        skip_serializing_if = "Option::is_none"
    )]
    pub min: Option<T>,
    /// Upper bound of the plausible range (fitter bound), where a source gives one.
    #[serde(
        default,
        deserialize_with = "exact::option",
        skip_serializing_if = "Option::is_none"
    )]
    pub max: Option<T>,
    /// Key into the file's `\[sources\]` table, optionally followed by a free-text note
    /// after `;` (e.g. `"S1a; projected radially onto the globe"`).
    pub source: String,
}

/// A scalar quantity.
pub type Scalar = Quantity<f64>;
/// A 3-vector quantity (a point in the orbit frame, or a direction).
pub type Vec3 = Quantity<[f64; 3]>;

/// Access to the components of a quantity's value, for validation.
pub trait Components {
    /// The components, in order.
    fn components(&self) -> Vec<f64>;
}

impl Components for f64 {
    fn components(&self) -> Vec<f64> {
        vec![*self]
    }
}

impl<const N: usize> Components for [f64; N] {
    fn components(&self) -> Vec<f64> {
        self.to_vec()
    }
}

impl Vec3 {
    /// The value as a nalgebra vector (edge units).
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::from(self.value)
    }
}

/// Sign constraint checked for a scalar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sign {
    /// Any finite value.
    Any,
    /// Strictly positive (lengths, masses, stiffnesses that must act).
    Positive,
    /// Zero or positive (lengths that may vanish, optional stiffnesses).
    NonNegative,
}

/// Farthest a muscle's origin, pulley or trochlea may lie from the globe centre \[mm\]:
/// three times the depth of a human orbit, so only a mistyped value is refused.
pub const MAX_ORBIT_POINT_MM: f64 = 150.0;

/// Smallest distance between two muscles' insertions \[mm\] (the default orbit's closest
/// pair lie 11 mm apart).
pub const MIN_INSERTION_SEPARATION_MM: f64 = 2.0;

/// Largest magnitude of a model value in its field's unit (mm, g, gf, MPa, s, deg, ...):
/// the default orbit's lie between 10⁻³ and 10⁴. A value beyond is a mistyped one, which
/// passed when the field had no `{min, max}` and failed later, naming no field (a
/// tendon modulus of 10³⁰⁰ as a KKT residual of 10¹⁴², 10⁻³⁰⁰ as a NaN in the matrix).
pub const MAX_MAGNITUDE: f64 = 1e6;

/// Physical limits of `materials.muscle_density_kg_m3` \[kg/m³\]: muscle is about 1060.
pub const MUSCLE_DENSITY_LIMITS_KG_M3: (f64, f64) = (100.0, 10_000.0);

/// Physical limits of `materials.tendon_youngs_modulus_mpa`, and of each muscle's tendon
/// modulus (times its `factors.tendon_youngs_modulus`) \[MPa\]: tendon is of the order of
/// 10² to 10³ MPa, cortical bone about 2·10⁴; below 1 MPa is a modulus written in GPa.
pub const TENDON_MODULUS_LIMITS_MPA: (f64, f64) = (1.0, 30_000.0);

/// The `[sources]` key of a value a fit set, which starts its `source` (`fit` writes it,
/// [`ModelSpec::fitted_fields`] reads it).
pub const FITTED_KEY: &str = "FITTED";

/// Largest angle between a rectus pulley's axis and the line of the muscle's posterior
/// path, from its origin to its pulley \[deg\] (ASSUMED plausibility bound; an axis
/// either way along the line is the same joint): the pulley, a sleeve in the connective
/// tissue, slides along the muscle (the default axes lie along the path, their sources
/// give none); beyond 45° it would move more across the path than along it.
pub const MAX_PULLEY_AXIS_ANGLE_DEG: f64 = 45.0;

/// Smallest value of a field that must be positive, in its unit (see [`MAX_MAGNITUDE`]).
pub const MIN_POSITIVE: f64 = 1e-6;

/// Whether `x` is of a magnitude a model field can hold ([`MAX_MAGNITUDE`], and
/// [`MIN_POSITIVE`] for a positive field); the message says why not.
fn plausible(x: f64, sign: Sign) -> std::result::Result<(), String> {
    if x.abs() > MAX_MAGNITUDE {
        Err(format!(
            "{x:e}: larger in magnitude than {MAX_MAGNITUDE:e} in the field's unit (a mistyped \
             value or unit?)"
        ))
    } else if sign == Sign::Positive && x < MIN_POSITIVE {
        Err(format!(
            "{x:e}: smaller than {MIN_POSITIVE:e} in the field's unit (a mistyped value or unit?)"
        ))
    } else {
        Ok(())
    }
}

/// Provenance and file-level metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Schema version of the model file format; this crate reads version 1.
    pub schema_version: u32,
    /// Short model name.
    pub name: String,
    /// `"right"` (the left eye is the mirror image x → −x).
    pub eye: String,
    /// Free-text description of the frame (must be the globe-centred orbit frame).
    pub frame: String,
    /// Free-text description.
    pub description: String,
}

/// The globe (paper §2.2.2): a rigid sphere with a ball-and-socket joint at its centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlobeSpec {
    /// Globe radius \[mm\].
    pub radius_mm: Scalar,
    /// Globe mass \[g\]; the inertia is that of a solid sphere, 2/5·m·r².
    pub mass_g: Scalar,
}

/// Orbital (non-muscular) tissue as a rotational viscoelastic suspension (DESIGN §3):
/// τ = −k·θ − k₃·θ³ − b·ω per rotation axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitalTissueSpec {
    /// Linear rotational stiffness k \[gf·mm/deg\].
    pub k_linear_gf_mm_per_deg: Scalar,
    /// Cubic rotational stiffness k₃ \[gf·mm/deg³\].
    pub k_cubic_gf_mm_per_deg3: Scalar,
    /// Rotational viscosity b \[gf·mm·s/deg\].
    pub damping_gf_mm_s_per_deg: Scalar,
}

/// Material constants shared by all muscles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialsSpec {
    /// Muscle density ρ \[kg/m³\].
    pub muscle_density_kg_m3: Scalar,
    /// Tendon longitudinal Young's modulus E \[MPa\].
    pub tendon_youngs_modulus_mpa: Scalar,
}

/// The two rectus layers (paper §2.2.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayersSpec {
    /// Fraction of rectus fibres (and of F_max and area) in the orbital layer \[1\].
    pub orbital_layer_fraction: Scalar,
    /// Active-pulley hypothesis: the orbital layer inserts on its pulley instead of
    /// the globe (default false, as in Wei 2010).
    pub orbital_layer_inserts_on_pulley: bool,
}

/// Most control points a strand's belly or tendon may have (`numerics`): the default
/// model uses 7 and 6; a strand's set-up fits its rest shape with dense matrices of this
/// size squared, so a mistyped 100000 is refused instead of exhausting memory.
pub const MAX_CONTROL_POINTS: usize = 200;

/// Force–length and force–velocity model (paper Eq. 3, DESIGN §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceModelSpec {
    /// Force–length points file, relative to the model file.
    pub curves_file: String,
    /// Name of the active curve in that file.
    pub active_curve: String,
    /// Name of the passive curve in that file.
    pub passive_curve: String,
    /// Optimal fibre length over the belly (SEE++ slack) length, l_opt / L0 \[1\]:
    /// converts the model's belly length to the curves' normalisation.
    pub lopt_over_belly_length: Scalar,
    /// FL scaling: force scale of the active curve \[1\].
    pub fl_active_force_scale: Scalar,
    /// FL scaling: length scale of the active curve \[1\].
    pub fl_active_length_scale: Scalar,
    /// FL scaling: force scale of the passive curve \[1\].
    pub fl_passive_force_scale: Scalar,
    /// Force–velocity curvature constant b \[m/s\] (lengthening branch, paper: 0.18).
    pub fv_curvature_m_per_s: Scalar,
    /// Force–velocity shortening branch a/F0 \[1\] (ESTIMATED Hill placeholder).
    pub fv_shortening_a_over_f0: Scalar,
    /// Passive viscosity of the bellies η \[s/m\]: viscous stress σ_max·η·V.
    pub passive_viscosity_s_per_m: Scalar,
}

/// The elastic IR–IO coupling strand (paper §2.2.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// Axial stiffness of the coupling strand \[gf/mm\]; to be fitted.
    pub stiffness_gf_per_mm: Scalar,
    /// Target ratio of the IO anteroposterior shift to the IR insertion's \[1\]: the
    /// target of `fit --target coupling` (its config's `coupling.target_ratio` replaces
    /// it when given); the simulator itself does not read it.
    pub io_over_ir_ap_shift: Scalar,
}

/// The superior oblique's trochlea.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrochleaSpec {
    /// Reflection angle of the SO path at the trochlea \[deg\], the literature's: a check
    /// on the geometry, which the path follows. `sim validate` shows it beside the angle
    /// the points make ([`ModelSpec::so_reflection_angle_deg`]) and flags a geometry
    /// outside its range; it is not an error (a study of a displaced trochlea needs such
    /// geometry, and the points' own ranges give 35 to 69°).
    pub reflection_angle_deg: Scalar,
}

/// Numerical discretisation choices (ASSUMED; not physical parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NumericsSpec {
    /// Control points of each muscle-belly strand (≥ 4).
    pub belly_control_points: usize,
    /// Control points of each tendon strand (≥ 4).
    pub tendon_control_points: usize,
    /// Gauss–Legendre points per knot span (4 or 5).
    pub gauss_points_per_span: usize,
    /// Baumgarte stabilisation weight β \[1\] (constraint error corrected as −β/h·g).
    pub baumgarte_beta: f64,
    /// Whether fixed, joined and inserted control points (the origins, the SO tendon ends
    /// at the trochlea, the belly–tendon junctions, the insertions on the globe) are met by
    /// the numbering of the unknowns (`true`, the default: no rows, the points fixed,
    /// shared or carried by the globe exactly) or by Baumgarte-stabilised constraint rows
    /// as in the paper (`false`, for comparison); see `sim::dofs`.
    #[serde(default = "exact_attachments_default")]
    pub exact_attachments: bool,
}

fn exact_attachments_default() -> bool {
    true
}

/// A cross-section profile: `\[s, A/A_max\]` pairs, s from 0 (origin) to 1
/// (muscle–tendon junction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// The `\[s, A/A_max\]` points, s strictly increasing from 0 to 1.
    #[serde(deserialize_with = "exact::list")]
    pub points: Vec<[f64; 2]>,
    /// Source key.
    pub source: String,
}

/// One extraocular muscle, in primary position (orbit frame, mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleSpec {
    /// Innervating cranial nerve (documentation only).
    pub innervation: String,
    /// Anatomical origin \[mm\].
    pub origin_mm: Vec3,
    /// Pulley (functional origin) \[mm\]: required for the recti, optional for the IO.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulley_mm: Option<Vec3>,
    /// Whether the pulley is part of the path (recti: true; IO default false, as Wei).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub use_pulley: Option<bool>,
    /// Prismatic pulley axis (unit vector, dimensionless) \[1\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulley_axis: Option<Vec3>,
    /// Limits of prismatic pulley travel along its axis \[mm\], `\[lower, upper\]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulley_travel_mm: Option<Quantity<[f64; 2]>>,
    /// Trochlea (SO only) \[mm\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trochlea_mm: Option<Vec3>,
    /// Scleral insertion, on the globe sphere \[mm\].
    pub insertion_mm: Vec3,
    /// Tendon width at the insertion \[mm\]. Recorded with its source and validated,
    /// but not simulated: each layer's strand inserts at one point (`insertion_mm`), as
    /// in Wei 2010; a model that spreads the insertion would read it.
    pub insertion_width_mm: Scalar,
    /// Belly length L0 (relaxed, denervated, without tendon) \[mm\].
    pub belly_length_mm: Scalar,
    /// Tendon length \[mm\] (0: no tendon strand, as the IO in Wei 2010).
    pub tendon_length_mm: Scalar,
    /// Maximum isometric force F_max \[gf\].
    pub max_isometric_force_gf: Scalar,
    /// Largest cross-sectional area of the belly \[mm²\].
    pub csa_max_mm2: Scalar,
    /// Cross-section profile along the belly.
    pub csa_profile: ProfileSpec,
    /// Tendon cross-sectional area \[mm²\] (absent when there is no tendon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tendon_csa_mm2: Option<Scalar>,
    /// This muscle's factors on the shared FL scalings and tendon modulus (default 1,
    /// i.e. the shared values). They let a fit scale one muscle's curves or tendon.
    #[serde(default, skip_serializing_if = "MuscleFactors::is_identity")]
    pub factors: MuscleFactors,
}

/// Per-muscle multiplicative factors \[1\] on the shared `force_model` FL scalings and
/// `materials.tendon_youngs_modulus_mpa`; each defaults to 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MuscleFactors {
    /// Factor on `fl_active_force_scale` \[1\].
    pub fl_active_force: f64,
    /// Factor on `fl_active_length_scale` \[1\].
    pub fl_active_length: f64,
    /// Factor on `fl_passive_force_scale` \[1\].
    pub fl_passive_force: f64,
    /// Factor on the tendon Young's modulus \[1\].
    pub tendon_youngs_modulus: f64,
}

impl Default for MuscleFactors {
    fn default() -> Self {
        MuscleFactors {
            fl_active_force: 1.0,
            fl_active_length: 1.0,
            fl_passive_force: 1.0,
            tendon_youngs_modulus: 1.0,
        }
    }
}

impl MuscleFactors {
    /// All factors 1.
    pub fn is_identity(&self) -> bool {
        *self == MuscleFactors::default()
    }

    /// (field name, value) of every factor.
    pub fn fields(&self) -> [(&'static str, f64); 4] {
        [
            ("fl_active_force", self.fl_active_force),
            ("fl_active_length", self.fl_active_length),
            ("fl_passive_force", self.fl_passive_force),
            ("tendon_youngs_modulus", self.tendon_youngs_modulus),
        ]
    }
}

impl MuscleSpec {
    /// Whether the path runs through the pulley.
    pub fn pulley_in_path(&self) -> bool {
        self.pulley_mm.is_some() && self.use_pulley.unwrap_or(true)
    }

    /// The point the muscle pulls its insertion towards in primary position \[mm\]:
    /// the trochlea for the SO, the pulley where it is in the path, else the origin.
    pub fn functional_origin_mm(&self) -> Vector3<f64> {
        if let Some(t) = &self.trochlea_mm {
            t.vector()
        } else if self.pulley_in_path() {
            self.pulley_mm
                .as_ref()
                .map(Vec3::vector)
                .unwrap_or_else(|| self.origin_mm.vector())
        } else {
            self.origin_mm.vector()
        }
    }

    /// Primary-position pulling direction as a unit torque axis (insertion × functional
    /// origin, normalised), in the orbit frame: +x elevation, +y extorsion, +z adduction
    /// (right eye).
    pub fn primary_torque_axis(&self) -> Vector3<f64> {
        let r = self.insertion_mm.vector();
        r.cross(&self.functional_origin_mm()).normalize()
    }

    /// Straight-segment path length origin → (pulley or trochlea) → insertion \[mm\],
    /// a primary-position estimate for summaries (the strand path also wraps the globe).
    pub fn polyline_length_mm(&self) -> f64 {
        let o = self.origin_mm.vector();
        let f = self.functional_origin_mm();
        let i = self.insertion_mm.vector();
        if f == o {
            (i - o).norm()
        } else {
            (f - o).norm() + (i - f).norm()
        }
    }
}

/// The six muscles; each is required and no other name is accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct MusclesSpec {
    /// Lateral rectus.
    pub LR: MuscleSpec,
    /// Medial rectus.
    pub MR: MuscleSpec,
    /// Superior rectus.
    pub SR: MuscleSpec,
    /// Inferior rectus.
    pub IR: MuscleSpec,
    /// Superior oblique.
    pub SO: MuscleSpec,
    /// Inferior oblique.
    pub IO: MuscleSpec,
}

impl MusclesSpec {
    /// The spec of one muscle.
    pub fn get(&self, m: MuscleName) -> &MuscleSpec {
        match m {
            MuscleName::LR => &self.LR,
            MuscleName::MR => &self.MR,
            MuscleName::SR => &self.SR,
            MuscleName::IR => &self.IR,
            MuscleName::SO => &self.SO,
            MuscleName::IO => &self.IO,
        }
    }

    /// Mutable access (used only by the fitter's parameter map).
    pub fn get_mut(&mut self, m: MuscleName) -> &mut MuscleSpec {
        match m {
            MuscleName::LR => &mut self.LR,
            MuscleName::MR => &mut self.MR,
            MuscleName::SR => &mut self.SR,
            MuscleName::IR => &mut self.IR,
            MuscleName::SO => &mut self.SO,
            MuscleName::IO => &mut self.IO,
        }
    }
}

/// A complete model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// File metadata.
    pub meta: Meta,
    /// Source registry: key → citation. Every `source` field refers to a key here.
    pub sources: BTreeMap<String, String>,
    /// The globe.
    pub globe: GlobeSpec,
    /// Orbital tissue suspension.
    pub orbital_tissue: OrbitalTissueSpec,
    /// Materials.
    pub materials: MaterialsSpec,
    /// Rectus layers.
    pub layers: LayersSpec,
    /// Force model.
    pub force_model: ForceModelSpec,
    /// IR–IO coupling.
    pub ir_io_coupling: CouplingSpec,
    /// SO trochlea.
    pub so_trochlea: TrochleaSpec,
    /// Discretisation.
    pub numerics: NumericsSpec,
    /// The six muscles.
    pub muscle: MusclesSpec,
    /// Where the spec was read from (not part of the file).
    #[serde(skip)]
    pub path: PathBuf,
}

/// What is wrong with a model's or an experiment's name, if anything: it is printed in
/// CSV banners, logs and report titles, so it must be one line of printable text.
pub(crate) fn name_problem(name: &str) -> Option<String> {
    // line and paragraph separators, zero-width and direction marks, embeddings and
    // overrides, isolates, the byte-order mark: invisible, or they reorder what follows
    let invisible = |c: char| matches!(c, '\u{200B}'..='\u{200F}' | '\u{2028}'..='\u{202E}' | '\u{2060}'..='\u{2069}' | '\u{FEFF}');
    if name.trim().is_empty() {
        Some("must not be empty".into())
    } else if name.chars().any(char::is_control) {
        Some(format!(
            "{name:?} holds a control character (a line break, a tab, ...): a name is one line of text"
        ))
    } else if name.chars().any(invisible) {
        Some(format!(
            "{name:?} holds an invisible formatting character (a line separator, a direction mark, ...): a name is one line of printable text"
        ))
    } else {
        None
    }
}

/// What is wrong with a name that also names a directory (an experiment's: a fit writes
/// its predicted run to `predicted/<name>/`), if anything: it must be one line of
/// printable text, as any name, and one path component, neither `.` nor `..`.
pub fn dir_name_problem(name: &str) -> Option<String> {
    name_problem(name).or_else(|| {
        (name.contains(['/', '\\']) || name == "." || name == "..").then(|| {
            format!(
                "{name:?} is not a plain name: it names a directory (predicted/<name>), so it may not hold / or \\ or be . or .."
            )
        })
    })
}

impl ModelSpec {
    /// Reads and validates a model file.
    ///
    /// # Errors
    /// [`SimError::Io`], [`SimError::Parse`] (with line and column) or
    /// [`SimError::Invalid`] naming the field.
    pub fn load(path: &Path) -> Result<ModelSpec> {
        let text = crate::table::read_text(path).map_err(SimError::io(path))?;
        Self::parse(path, &text)
    }

    /// The model file at `path` with the `--set` `assignments` applied (`sim validate`,
    /// `sim simulate`; [`add_assignment`]); the plain file without any.
    ///
    /// # Errors
    /// As [`assignments_table`] and [`load_with_overrides`](Self::load_with_overrides),
    /// an error of the changed model saying the values came with `--set`.
    pub fn load_with_set(path: &Path, assignments: &[String]) -> Result<ModelSpec> {
        if assignments.is_empty() {
            return Self::load(path);
        }
        let set = assignments_table(path, None, assignments)?;
        Self::load_merged(path, &set, &set_note(assignments))
    }

    /// Reads a model file, merges `overrides` into it (tables key by key, other values
    /// replaced), then parses and validates the result; without overrides, [`load`](Self::load).
    /// `from` is the file the overrides come from (an experiment or a fit config), named
    /// in every message about the merged model.
    ///
    /// # Errors
    /// As [`ModelSpec::load`]; an override that names an unknown field or gives a bad
    /// value fails the parse or the validation, naming the model file and the field and
    /// saying that the overrides of `from` were applied (the model file alone may be
    /// fine).
    pub fn load_with_overrides(
        path: &Path,
        overrides: Option<&toml::Table>,
        from: &Path,
    ) -> Result<ModelSpec> {
        match overrides {
            Some(o) => Self::load_merged(path, o, &overrides_note(from)),
            None => Self::load(path),
        }
    }

    /// [`load_with_overrides`](Self::load_with_overrides) with `overrides`, every message
    /// about the merged model ending with `applied`, which says where the overrides came
    /// from ([`overrides_note`], [`set_note`], or both).
    pub(crate) fn load_merged(
        path: &Path,
        overrides: &toml::Table,
        applied: &str,
    ) -> Result<ModelSpec> {
        let text = crate::table::read_text(path).map_err(SimError::io(path))?;
        // the merged table has no source spans, so this path cannot share `parse`'s
        // line-numbered messages; it names the overrides instead
        let parse_err = |message: String| SimError::Parse {
            path: path.to_path_buf(),
            message: format!("{message} {applied}"),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| parse_err(e.to_string()))?;
        merge_tables(&mut table, overrides);
        let mut spec: ModelSpec = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| parse_err(e.to_string()))?;
        spec.path = path.to_path_buf();
        spec.validate()
            .map_err(|e| e.with_message(|message| format!("{message} {applied}")))?;
        // the curves file is read when the model is compiled, whose message cannot say
        // that an override named it: an overridden path is taken from the model file's
        // folder, not from the folder of the file with the overrides
        let curves = spec.curves_path();
        let overridden = overrides
            .get("force_model")
            .and_then(|f| f.as_table())
            .is_some_and(|f| f.contains_key("curves_file"));
        if overridden && let Some(problem) = crate::table::not_a_file(&curves) {
            return Err(SimError::Invalid {
                path: path.to_path_buf(),
                field: "force_model.curves_file".into(),
                message: format!(
                    "{problem} (a relative path is taken from the model file's folder) {applied}"
                ),
            });
        }
        Ok(spec)
    }

    /// Parses and validates model text as if read from `path`.
    ///
    /// # Errors
    /// As [`ModelSpec::load`].
    pub fn parse(path: &Path, text: &str) -> Result<ModelSpec> {
        let mut spec: ModelSpec = toml::from_str(text).map_err(|e| SimError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        spec.path = path.to_path_buf();
        spec.validate()?;
        Ok(spec)
    }

    /// The text of a model file at `path` that reads back as this spec: `header`
    /// (comment lines, each starting with `#`, or empty) and the spec as TOML, with the
    /// relative paths in it (`force_model.curves_file`) rewritten to name, from `path`'s
    /// directory, the files they name from this spec's. The text is parsed back from
    /// `path` and compared with the spec before it is returned; write it with
    /// [`crate::table::write_atomic`].
    ///
    /// # Errors
    /// [`SimError::Io`] if the curves file or `path`'s directory does not exist;
    /// [`SimError::Parse`] naming `path` if the spec does not serialise or the text does
    /// not read back as this spec.
    pub fn to_file_text(&self, path: &Path, header: &str) -> Result<String> {
        let canon = |p: &Path| p.canonicalize().map_err(SimError::io(p));
        let bad = |message: String| SimError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let mut out = self.clone();
        out.force_model.curves_file = relative_to(&canon(dir)?, &canon(&self.curves_path())?)
            .to_string_lossy()
            .into_owned();
        let body = toml::to_string(&out).map_err(|e| bad(format!("cannot write: {e}")))?;
        let text = if header.is_empty() {
            body
        } else {
            format!("{}\n\n{body}", header.trim_end())
        };
        let mut back =
            ModelSpec::parse(path, &text).map_err(|e| bad(format!("does not read back: {e}")))?;
        back.path.clone_from(&self.path);
        back.force_model
            .curves_file
            .clone_from(&self.force_model.curves_file);
        if back != *self {
            return Err(bad("reads back as a different model".into()));
        }
        Ok(text)
    }

    /// Directory against which relative paths in the file are resolved.
    pub fn base_dir(&self) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    /// The fields a fit set, by their `source` (`FITTED; <parameter> by <fit> against
    /// <status> data ...`, written by `fit::params::mark_fitted`): (dotted field path,
    /// source), in the file's order of tables. Empty for a model no fit wrote; a model
    /// whose `[sources]` has [`FITTED_KEY`] but no such field (only the per-muscle
    /// factors, which carry no source, were fitted) gives one entry, `factors`.
    pub fn fitted_fields(&self) -> Vec<(String, String)> {
        fn walk(v: &toml::Value, path: &str, out: &mut Vec<(String, String)>) {
            let toml::Value::Table(t) = v else {
                return;
            };
            if let Some(toml::Value::String(src)) = t.get("source")
                && src.starts_with(&format!("{FITTED_KEY};"))
            {
                out.push((path.to_string(), src.clone()));
            }
            for (k, child) in t {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                walk(child, &p, out);
            }
        }
        let mut out = Vec::new();
        if let Ok(v) = toml::Value::try_from(self) {
            walk(&v, "", &mut out);
        }
        if out.is_empty() && self.sources.contains_key(FITTED_KEY) {
            out.push((
                "factors".into(),
                format!("{FITTED_KEY}: per-muscle factors (see the file's header)"),
            ));
        }
        out
    }

    /// Absolute (or working-directory-relative) path of the force–length curves file.
    pub fn curves_path(&self) -> PathBuf {
        self.base_dir().join(&self.force_model.curves_file)
    }

    /// Checks every value; called by [`ModelSpec::load`] and again after a fit
    /// parameter edits the spec.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let v = Validator { spec: self };
        if self.meta.schema_version != 1 {
            return Err(v.err(
                "meta.schema_version",
                format!(
                    "unsupported version {}, expected 1",
                    self.meta.schema_version
                ),
            ));
        }
        if let Some(problem) = name_problem(&self.meta.name) {
            return Err(v.err("meta.name", problem));
        }
        if self.meta.eye != "right" {
            return Err(v.err(
                "meta.eye",
                format!(
                    "`{}`: only \"right\" is supported (mirror x for a left eye)",
                    self.meta.eye
                ),
            ));
        }
        // globe
        v.scalar("globe.radius_mm", &self.globe.radius_mm, Sign::Positive)?;
        v.scalar("globe.mass_g", &self.globe.mass_g, Sign::Positive)?;
        // orbital tissue
        let t = &self.orbital_tissue;
        v.scalar(
            "orbital_tissue.k_linear_gf_mm_per_deg",
            &t.k_linear_gf_mm_per_deg,
            Sign::NonNegative,
        )?;
        v.scalar(
            "orbital_tissue.k_cubic_gf_mm_per_deg3",
            &t.k_cubic_gf_mm_per_deg3,
            Sign::NonNegative,
        )?;
        v.scalar(
            "orbital_tissue.damping_gf_mm_s_per_deg",
            &t.damping_gf_mm_s_per_deg,
            Sign::NonNegative,
        )?;
        // materials, layers
        v.scalar(
            "materials.muscle_density_kg_m3",
            &self.materials.muscle_density_kg_m3,
            Sign::Positive,
        )?;
        v.scalar(
            "materials.tendon_youngs_modulus_mpa",
            &self.materials.tendon_youngs_modulus_mpa,
            Sign::Positive,
        )?;
        // physical limits of the two materials, far outside any tissue's: a value within
        // MAX_MAGNITUDE but beyond them failed at the first step as a KKT residual or a
        // strand that cannot carry its tension, naming no field
        v.within_limits(
            "materials.muscle_density_kg_m3.value",
            self.materials.muscle_density_kg_m3.value,
            (MUSCLE_DENSITY_LIMITS_KG_M3, "kg/m³"),
            "from a foam to a metal; muscle lies well inside",
        )?;
        v.within_limits(
            "materials.tendon_youngs_modulus_mpa.value",
            self.materials.tendon_youngs_modulus_mpa.value,
            (TENDON_MODULUS_LIMITS_MPA, "MPa"),
            "from a soft gel to cortical bone; tendon lies well inside",
        )?;
        v.scalar(
            "layers.orbital_layer_fraction",
            &self.layers.orbital_layer_fraction,
            Sign::Positive,
        )?;
        if self.layers.orbital_layer_fraction.value >= 1.0 {
            return Err(v.err(
                "layers.orbital_layer_fraction.value",
                "must be < 1 (the global layer needs fibres too)",
            ));
        }
        // force model
        let f = &self.force_model;
        for (name, q) in [
            (
                "force_model.lopt_over_belly_length",
                &f.lopt_over_belly_length,
            ),
            (
                "force_model.fl_active_force_scale",
                &f.fl_active_force_scale,
            ),
            (
                "force_model.fl_active_length_scale",
                &f.fl_active_length_scale,
            ),
            (
                "force_model.fl_passive_force_scale",
                &f.fl_passive_force_scale,
            ),
            ("force_model.fv_curvature_m_per_s", &f.fv_curvature_m_per_s),
            (
                "force_model.fv_shortening_a_over_f0",
                &f.fv_shortening_a_over_f0,
            ),
        ] {
            v.scalar(name, q, Sign::Positive)?;
        }
        // (this one was checked only when the strands were built, naming no field)
        v.scalar(
            "force_model.passive_viscosity_s_per_m",
            &f.passive_viscosity_s_per_m,
            Sign::NonNegative,
        )?;
        if f.curves_file.trim().is_empty() {
            return Err(v.err("force_model.curves_file", "must name the force-length CSV"));
        }
        for (field, name) in [
            ("force_model.active_curve", &f.active_curve),
            ("force_model.passive_curve", &f.passive_curve),
        ] {
            if !crate::curves::CURVE_NAMES.contains(&name.as_str()) {
                return Err(v.err(
                    field,
                    format!(
                        "`{name}` is not a curve of the force-length CSV format (known: {})",
                        crate::curves::CURVE_NAMES.join(", ")
                    ),
                ));
            }
        }
        // coupling, trochlea
        v.scalar(
            "ir_io_coupling.stiffness_gf_per_mm",
            &self.ir_io_coupling.stiffness_gf_per_mm,
            Sign::Positive,
        )?;
        v.scalar(
            "ir_io_coupling.io_over_ir_ap_shift",
            &self.ir_io_coupling.io_over_ir_ap_shift,
            Sign::Positive,
        )?;
        v.scalar(
            "so_trochlea.reflection_angle_deg",
            &self.so_trochlea.reflection_angle_deg,
            Sign::Positive,
        )?;
        // numerics
        let n = &self.numerics;
        for (field, count) in [
            ("numerics.belly_control_points", n.belly_control_points),
            ("numerics.tendon_control_points", n.tendon_control_points),
        ] {
            if count < 4 {
                return Err(v.err(
                    field,
                    format!("{count} < 4: a cubic B-spline needs at least 4 control points"),
                ));
            }
            if count > MAX_CONTROL_POINTS {
                return Err(v.err(
                    field,
                    format!(
                        "{count} > {MAX_CONTROL_POINTS}: far finer than the muscle geometry is \
                         known, and the strands' set-up uses dense matrices of that size squared"
                    ),
                ));
            }
        }
        if !(4..=5).contains(&n.gauss_points_per_span) {
            return Err(v.err(
                "numerics.gauss_points_per_span",
                format!("{}: expected 4 or 5", n.gauss_points_per_span),
            ));
        }
        if !(n.baumgarte_beta.is_finite() && n.baumgarte_beta > 0.0 && n.baumgarte_beta <= 1.0) {
            return Err(v.err(
                "numerics.baumgarte_beta",
                format!("{:?}: expected 0 < beta <= 1", n.baumgarte_beta),
            ));
        }
        // muscles
        let radius = self.globe.radius_mm.value;
        for m in MuscleName::ALL {
            v.muscle(m, self.muscle.get(m), radius)?;
        }
        v.distinct_insertions()
    }

    /// The angle at the trochlea between the SO path's straight segments trochlea →
    /// origin and trochlea → insertion \[deg\], the geometry's counterpart of
    /// `so_trochlea.reflection_angle_deg` (`None` without a trochlea). `sim validate`
    /// shows the two side by side ([`crate::validate::model_summary`]).
    pub fn so_reflection_angle_deg(&self) -> Option<f64> {
        let so = self.muscle.get(MuscleName::SO);
        let t = nalgebra::Vector3::from(so.trochlea_mm.as_ref()?.value);
        let to_origin = nalgebra::Vector3::from(so.origin_mm.value) - t;
        let to_insertion = nalgebra::Vector3::from(so.insertion_mm.value) - t;
        Some(to_origin.angle(&to_insertion).to_degrees())
    }
}

/// Field-by-field checks with error messages that name the file and field.
struct Validator<'a> {
    spec: &'a ModelSpec,
}

impl Validator<'_> {
    fn err(&self, field: &str, message: impl Into<String>) -> SimError {
        SimError::invalid(&self.spec.path, field, message)
    }

    fn source(&self, field: &str, source: &str) -> Result<()> {
        let key = source.split(';').next().unwrap_or("").trim();
        if key.is_empty() {
            return Err(self.err(&format!("{field}.source"), "missing source key"));
        }
        if !self.spec.sources.contains_key(key) {
            return Err(self.err(
                &format!("{field}.source"),
                format!("unknown source key `{key}`; add it to [sources]"),
            ));
        }
        Ok(())
    }

    fn quantity<T: Components>(&self, field: &str, q: &Quantity<T>) -> Result<()> {
        self.source(field, &q.source)?;
        let value = q.value.components();
        let check_finite = |part: &str, xs: &[f64]| -> Result<()> {
            if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                return Err(self.err(
                    &format!("{field}.{part}"),
                    format!("{x:?} is not a finite number"),
                ));
            }
            Ok(())
        };
        check_finite("value", &value)?;
        let min = q.min.as_ref().map(Components::components);
        let max = q.max.as_ref().map(Components::components);
        if let Some(lo) = &min {
            check_finite("min", lo)?;
        }
        if let Some(hi) = &max {
            check_finite("max", hi)?;
        }
        // (a scalar's one component is not named as one)
        let component = |k: usize, prefix: &str, suffix: &str| {
            if value.len() == 1 {
                String::new()
            } else {
                format!("{prefix}component {k}{suffix}")
            }
        };
        if let (Some(lo), Some(hi)) = (&min, &max) {
            for (k, (a, b)) in lo.iter().zip(hi).enumerate() {
                if a > b {
                    return Err(self.err(
                        &format!("{field}.min"),
                        format!("min > max {}({a:?} > {b:?})", component(k, "in ", " ")),
                    ));
                }
            }
        }
        for (k, x) in value.iter().enumerate() {
            if let Some(lo) = min.as_ref().filter(|lo| *x < lo[k]) {
                return Err(self.err(
                    &format!("{field}.value"),
                    format!("{}{x:?} is below min {:?}", component(k, "", " = "), lo[k]),
                ));
            }
            if let Some(hi) = max.as_ref().filter(|hi| *x > hi[k]) {
                return Err(self.err(
                    &format!("{field}.value"),
                    format!("{}{x:?} is above max {:?}", component(k, "", " = "), hi[k]),
                ));
            }
        }
        Ok(())
    }

    fn scalar(&self, field: &str, q: &Scalar, sign: Sign) -> Result<()> {
        if !q.value.is_finite() {
            return Err(self.err(
                &format!("{field}.value"),
                format!("{:?} is not a finite number", q.value),
            ));
        }
        let (ok, what): (fn(f64) -> bool, _) = match sign {
            Sign::Any => (|_| true, ""),
            Sign::Positive => (|x| x > 0.0, "> 0"),
            Sign::NonNegative => (|x| x >= 0.0, ">= 0"),
        };
        // the value, then its lower bound (a range reaching below the sign is wrong too)
        let parts = [("value", Some(q.value)), ("min", q.min)];
        if let Some((part, Some(x))) = parts.into_iter().find(|(_, x)| x.is_some_and(|x| !ok(x))) {
            return Err(self.err(&format!("{field}.{part}"), format!("{x:?}: must be {what}")));
        }
        // (after the range, whose message says more where the file gives one)
        self.quantity(field, q)?;
        plausible(q.value, sign).map_err(|m| self.err(&format!("{field}.value"), m))
    }

    /// `value` (of `field`, or what `field` makes it) within the physical limits, in
    /// their unit, with `note` saying what they are.
    fn within_limits(
        &self,
        field: &str,
        value: f64,
        ((lo, hi), unit): ((f64, f64), &str),
        note: &str,
    ) -> Result<()> {
        if (lo..=hi).contains(&value) {
            return Ok(());
        }
        Err(self.err(
            field,
            format!(
                "{} {unit}: outside [{lo}, {hi}] {unit} ({note})",
                crate::table::readable(value)
            ),
        ))
    }

    /// No two muscles insert within [`MIN_INSERTION_SEPARATION_MM`] of each other (an MR
    /// given the LR's insertion failed at compile time as the LR's strand being unable to
    /// carry its tension, naming its force and area fields).
    fn distinct_insertions(&self) -> Result<()> {
        let at =
            |m: MuscleName| nalgebra::Vector3::from(self.spec.muscle.get(m).insertion_mm.value);
        for (i, &a) in MuscleName::ALL.iter().enumerate() {
            for &b in &MuscleName::ALL[i + 1..] {
                let d = (at(a) - at(b)).norm();
                if d < MIN_INSERTION_SEPARATION_MM {
                    return Err(self.err(
                        &format!("muscle.{b}.insertion_mm"),
                        format!(
                            "{d:.2} mm from muscle.{a}.insertion_mm: two muscles cannot insert \
                             within {MIN_INSERTION_SEPARATION_MM} mm of each other (the \
                             rectus insertions lie about 5 to 8 mm behind the limbus, a \
                             quarter turn apart)"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn muscle(&self, m: MuscleName, s: &MuscleSpec, radius_mm: f64) -> Result<()> {
        let p = |f: &str| format!("muscle.{m}.{f}");
        self.quantity(&p("origin_mm"), &s.origin_mm)?;
        self.quantity(&p("insertion_mm"), &s.insertion_mm)?;
        self.scalar(
            &p("insertion_width_mm"),
            &s.insertion_width_mm,
            Sign::Positive,
        )?;
        self.scalar(&p("belly_length_mm"), &s.belly_length_mm, Sign::Positive)?;
        self.scalar(
            &p("tendon_length_mm"),
            &s.tendon_length_mm,
            Sign::NonNegative,
        )?;
        self.scalar(
            &p("max_isometric_force_gf"),
            &s.max_isometric_force_gf,
            Sign::Positive,
        )?;
        self.scalar(&p("csa_max_mm2"), &s.csa_max_mm2, Sign::Positive)?;
        for (f, v) in s.factors.fields() {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.err(
                    &p(&format!("factors.{f}")),
                    format!("must be a finite number > 0, got {v:?}"),
                ));
            }
            plausible(v, Sign::Positive).map_err(|m| self.err(&p(&format!("factors.{f}")), m))?;
        }
        // the modulus this muscle's tendon gets, within the material's limits too (a
        // factor of 1e6 gave 5e8 MPa, past the shared value's check)
        self.within_limits(
            &p("factors.tendon_youngs_modulus"),
            self.spec.materials.tendon_youngs_modulus_mpa.value * s.factors.tendon_youngs_modulus,
            (TENDON_MODULUS_LIMITS_MPA, "MPa"),
            "this tendon's modulus: materials.tendon_youngs_modulus_mpa times the factor",
        )?;
        // the origin lies outside the globe, the insertion on it
        let o = s.origin_mm.vector().norm();
        if o <= radius_mm {
            return Err(self.err(&p("origin_mm.value"), format!("origin is {o:.2} mm from the globe centre, inside the globe (radius {radius_mm} mm)")));
        }
        let r = s.insertion_mm.vector().norm();
        if (r - radius_mm).abs() > 0.15 * radius_mm {
            return Err(self.err(&p("insertion_mm.value"), format!("insertion is {r:.2} mm from the globe centre; expected it on the globe surface (radius {radius_mm} mm, 15 % tolerance)")));
        }
        // pulleys: required for the recti, with axis and travel
        match (&s.pulley_mm, m.is_rectus()) {
            (None, true) => {
                return Err(self.err(&p("pulley_mm"), "missing: every rectus needs a pulley"));
            }
            (Some(q), _) => self.quantity(&p("pulley_mm"), q)?,
            (None, false) => {}
        }
        if !m.is_rectus() {
            // only the recti have (prismatic) pulleys in the model: an oblique's pulley
            // fields would be read by nothing, so they are refused rather than ignored
            // (the IO may record its pulley with use_pulley = false, as Wei's straight
            // IO path; the SO runs through the trochlea)
            for (field, given) in [
                ("pulley_axis", s.pulley_axis.is_some()),
                ("pulley_travel_mm", s.pulley_travel_mm.is_some()),
            ] {
                if given {
                    return Err(self.err(
                        &p(field),
                        "only the recti have prismatic pulleys in this model; the field \
                         would not be used",
                    ));
                }
            }
            if m == MuscleName::SO && (s.pulley_mm.is_some() || s.use_pulley.is_some()) {
                let field = if s.pulley_mm.is_some() {
                    "pulley_mm"
                } else {
                    "use_pulley"
                };
                return Err(self.err(
                    &p(field),
                    "the SO runs through the trochlea (trochlea_mm) and has no pulley in \
                     this model; the field would not be used",
                ));
            }
            if s.pulley_mm.is_some() && s.use_pulley != Some(false) {
                return Err(self.err(
                    &p("use_pulley"),
                    "must be false where an oblique muscle gives pulley_mm: only the recti \
                     have pulleys in this model (a path bent at an unconstrained point would \
                     straighten); the IO runs straight, as in Wei 2010",
                ));
            }
            if s.pulley_mm.is_none() && s.use_pulley == Some(true) {
                return Err(self.err(
                    &p("use_pulley"),
                    "true, but only the recti have pulleys in this model",
                ));
            }
        }
        if m.is_rectus() {
            if s.use_pulley == Some(false) {
                return Err(self.err(
                    &p("use_pulley"),
                    "a rectus path must run through its pulley",
                ));
            }
            let axis = s.pulley_axis.as_ref().ok_or_else(|| {
                self.err(
                    &p("pulley_axis"),
                    "missing: every rectus pulley needs a prismatic axis",
                )
            })?;
            self.quantity(&p("pulley_axis"), axis)?;
            let n = axis.vector().norm();
            if (n - 1.0).abs() > 1e-2 {
                return Err(self.err(
                    &p("pulley_axis.value"),
                    format!("norm {n:.4}: expected a unit vector (within 1e-2)"),
                ));
            }
            // the pulley slides along the muscle's posterior path (origin -> pulley): an
            // axis across it moves the pulley sideways (one perpendicular to the LR's path
            // validated, and the LR step reached 12.8 deg instead of 27.7 deg)
            // (a pulley at the origin is refused below, by its distance)
            if let Some(q) = &s.pulley_mm
                && let path = q.vector() - s.origin_mm.vector()
                && path.norm() > 0.0
            {
                // (to the path's line: an axis pointing the other way along it is the same
                // prismatic joint, its travel read the other way)
                let cos = axis.vector().dot(&path).abs() / (n * path.norm());
                let angle = cos.clamp(-1.0, 1.0).acos().to_degrees();
                if angle > MAX_PULLEY_AXIS_ANGLE_DEG {
                    return Err(self.err(
                        &p("pulley_axis.value"),
                        format!(
                            "{angle:.1} deg from the line of the muscle's path from origin_mm \
                             to pulley_mm, more than {MAX_PULLEY_AXIS_ANGLE_DEG} deg: the pulley \
                             slides along the path (the default axis is along it)"
                        ),
                    ));
                }
            }
            let travel = s.pulley_travel_mm.as_ref().ok_or_else(|| {
                self.err(
                    &p("pulley_travel_mm"),
                    "missing: every rectus pulley needs travel limits",
                )
            })?;
            self.quantity(&p("pulley_travel_mm"), travel)?;
            let [lo, hi] = travel.value;
            if !(lo <= 0.0 && hi >= 0.0 && lo < hi) {
                return Err(self.err(
                    &p("pulley_travel_mm.value"),
                    format!("[{lo:?}, {hi:?}]: expected lower <= 0 <= upper, lower < upper"),
                ));
            }
        }
        // trochlea: the SO and only the SO
        match (&s.trochlea_mm, m == MuscleName::SO) {
            (None, true) => {
                return Err(self.err(
                    &p("trochlea_mm"),
                    "missing: the SO runs through the trochlea",
                ));
            }
            (Some(_), false) => {
                return Err(self.err(&p("trochlea_mm"), "only the SO has a trochlea"));
            }
            (Some(q), true) => self.quantity(&p("trochlea_mm"), q)?,
            (None, false) => {}
        }
        // the path's points: within MAX_ORBIT_POINT_MM of the globe centre (an origin
        // 10¹² mm away was cut into 0.25 mm pieces until the memory ran out), and the
        // pulley and trochlea off the origin (a pulley may lie within the globe's radius:
        // the file's range for the LR's reaches 11.1 mm from the centre of the 12 mm
        // globe, and the path does not run through it there)
        let origin = s.origin_mm.vector();
        let points = [
            ("origin_mm", Some(origin)),
            ("pulley_mm", s.pulley_mm.as_ref().map(|q| q.vector())),
            ("trochlea_mm", s.trochlea_mm.as_ref().map(|q| q.vector())),
        ];
        for (field, point) in points {
            let Some(x) = point else { continue };
            let (d, from_origin) = (x.norm(), (x - origin).norm());
            let problem = if d > MAX_ORBIT_POINT_MM {
                format!(
                    "{} mm from the globe centre: more than {MAX_ORBIT_POINT_MM} mm (the orbit \
                     is about 50 mm deep; check the value and its unit)",
                    crate::table::readable(d)
                )
            } else if field != "origin_mm" && from_origin < 1.0 {
                format!("{from_origin:.3} mm from the origin: the path needs at least 1 mm")
            } else {
                continue;
            };
            return Err(self.err(&p(&format!("{field}.value")), problem));
        }
        // tendon cross-section: required where there is a tendon, and checked wherever
        // it is given (an IO without tendon took NaN or a negative area unread)
        match &s.tendon_csa_mm2 {
            Some(a) => self.scalar(&p("tendon_csa_mm2"), a, Sign::Positive)?,
            None if s.tendon_length_mm.value > 0.0 => {
                return Err(self.err(
                    &p("tendon_csa_mm2"),
                    "missing: required when tendon_length_mm > 0",
                ));
            }
            None => {}
        }
        // cross-section profile
        self.source(&p("csa_profile"), &s.csa_profile.source)?;
        let pts = &s.csa_profile.points;
        if pts.len() < 2 {
            return Err(self.err(&p("csa_profile.points"), "needs at least 2 points"));
        }
        for (k, [sv, a]) in pts.iter().enumerate() {
            if !(sv.is_finite() && a.is_finite() && *a > 0.0 && *a <= 1.0) {
                return Err(self.err(
                    &p("csa_profile.points"),
                    format!(
                        "point {k} = [{sv:?}, {a:?}]: expected finite s and 0 < A/A_max <= 1 \
                         (the profile scales csa_max_mm2, the largest cross-section)"
                    ),
                ));
            }
            if k > 0 && *sv <= pts[k - 1][0] {
                return Err(self.err(
                    &p("csa_profile.points"),
                    format!("point {k}: s = {sv:?} is not increasing"),
                ));
            }
        }
        if pts[0][0] != 0.0 || pts[pts.len() - 1][0] != 1.0 {
            return Err(self.err(
                &p("csa_profile.points"),
                "s must run from 0 (origin) to 1 (muscle-tendon junction)",
            ));
        }
        // (to 1 %: a measured profile rounded to three decimals may peak at 0.999)
        let largest = pts.iter().map(|p| p[1]).fold(0.0, f64::max);
        if largest < 0.99 {
            return Err(self.err(
                &p("csa_profile.points"),
                format!(
                    "the largest A/A_max is {largest:?}: the profile is relative to \
                     csa_max_mm2, the largest cross-section, so it must reach 1 (to 1 %)"
                ),
            ));
        }
        Ok(())
    }
}

/// The textbook actions implied by a torque axis (orbit frame, right eye): the sign
/// of each component, largest first. +x elevation, +y extorsion, +z adduction.
pub fn actions_of_axis(axis: &Vector3<f64>) -> String {
    let words = [
        (axis.x, "elevates", "depresses"),
        (axis.y, "extorts", "intorts"),
        (axis.z, "adducts", "abducts"),
    ];
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&a, &b| words[b].0.abs().total_cmp(&words[a].0.abs()));
    order
        .into_iter()
        .filter(|&k| words[k].0.abs() >= 0.05)
        .map(|k| {
            if words[k].0 > 0.0 {
                words[k].1
            } else {
                words[k].2
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl ModelSpec {
    /// A one-screen summary: globe, tissue, and per muscle the lengths, strength,
    /// cross-section and primary-position pulling direction (torque axis).
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "model `{}` ({} eye): {}",
            self.meta.name,
            self.meta.eye,
            self.path.display()
        );
        let _ = writeln!(
            s,
            "globe: radius {} mm, mass {} g; orbital tissue k = {} gf mm/deg, b = {} gf mm s/deg",
            self.globe.radius_mm.value,
            self.globe.mass_g.value,
            self.orbital_tissue.k_linear_gf_mm_per_deg.value,
            self.orbital_tissue.damping_gf_mm_s_per_deg.value
        );
        let _ = writeln!(
            s,
            "layers: orbital fraction {}, orbital layer inserts on pulley: {}",
            self.layers.orbital_layer_fraction.value, self.layers.orbital_layer_inserts_on_pulley
        );
        let _ = writeln!(
            s,
            "{:<4}{:>9}{:>10}{:>10}{:>8}{:>8}   {:<26}primary actions",
            "", "belly mm", "tendon mm", "path* mm", "Fmax gf", "CSA mm2", "torque axis (x, y, z)"
        );
        for m in MuscleName::ALL {
            let ms = self.muscle.get(m);
            let a = ms.primary_torque_axis();
            let _ = writeln!(
                s,
                "{:<4}{:>9.2}{:>10.2}{:>10.2}{:>8.1}{:>8.1}   ({:+.3}, {:+.3}, {:+.3})    {}",
                m.as_str(),
                ms.belly_length_mm.value,
                ms.tendon_length_mm.value,
                ms.polyline_length_mm(),
                ms.max_isometric_force_gf.value,
                ms.csa_max_mm2.value,
                a.x,
                a.y,
                a.z,
                actions_of_axis(&a)
            );
        }
        let _ = writeln!(
            s,
            "* path: straight segments origin -> pulley/trochlea -> insertion (no globe wrap)"
        );
        let _ = writeln!(
            s,
            "axes: +x elevation, +y extorsion, +z adduction (right eye, orbit frame)"
        );
        s
    }
}

/// Adds one `FIELD=VALUE` assignment (`sim run --set`) to `overrides`, a table of model
/// overrides in the form of an experiment's `model_overrides`. FIELD is a dotted path of
/// the model file's keys (`orbital_tissue.k_cubic_gf_mm_per_deg3`,
/// `muscle.SO.tendon_length_mm`, `layers.orbital_layer_inserts_on_pulley`) and VALUE a
/// TOML value (`0`, `1.5`, `true`, `[1.0, 2.0, 3.0]`, `"text"`). Where `model` (the model
/// file's table) holds a sourced field there, a table with a `value`, VALUE replaces that
/// `value`: the field keeps its range and source, so the range check applies as to the
/// file. A key the model file does not have is passed on for the model's own schema to
/// accept or refuse.
///
/// # Errors
/// [`SimError::Model`] naming the assignment: no `=`, an empty key, a VALUE that is not
/// a TOML value, or a FIELD that is a whole table of the model file (its fields are
/// listed).
pub fn add_assignment(
    overrides: &mut toml::Table,
    model: &toml::Table,
    assignment: &str,
) -> Result<()> {
    let bad = |message: String| SimError::model(format!("--set {assignment}"), message);
    let (field, value) = assignment
        .split_once('=')
        .ok_or_else(|| bad("expected FIELD=VALUE".into()))?;
    let mut keys: Vec<String> = field.trim().split('.').map(str::to_string).collect();
    if keys.iter().any(|k| k.trim().is_empty() || k.trim() != k) {
        return Err(bad(format!(
            "`{}`: expected a dotted path of the model file's keys, e.g. \
             orbital_tissue.k_cubic_gf_mm_per_deg3",
            field.trim()
        )));
    }
    // one value on one line (a second line was parsed as another key and dropped), not
    // a table (an inline table rewrote a sourced field's range and source)
    let not_a_value = || {
        bad(format!(
            "`{}` is not a TOML value (a number, true/false, an array, or text in double \
             quotes)",
            value.trim()
        ))
    };
    if value.contains(['\n', '\r']) {
        return Err(not_a_value());
    }
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {}", value.trim()))
        .ok()
        .filter(|t| t.len() == 1)
        .and_then(|mut t| t.remove("v"))
        .ok_or_else(not_a_value)?;
    if value.is_table() {
        return Err(bad(
            "a table is not a value (a sourced field's range and source stay the model \
             file's; the plain fields of a table are set one by one)"
                .into(),
        ));
    }
    // where the model file has the field: a sourced one takes the value into `value`
    // (its range and source are not for the command line to change: the range is what
    // the value is checked against), a whole table is refused
    let mut node = Some(model);
    for (i, k) in keys.iter().enumerate() {
        node = node.and_then(|t| t.get(k)).and_then(toml::Value::as_table);
        if let Some(t) = node
            && t.contains_key("value")
            && i + 1 < keys.len()
            && !(i + 2 == keys.len() && keys[i + 1] == "value")
        {
            return Err(bad(format!(
                "`{}` is a sourced field: --set changes its value ({}), not its {}",
                keys[..=i].join("."),
                keys[..=i].join("."),
                keys[i + 1]
            )));
        }
    }
    if let Some(t) = node {
        if t.contains_key("value") {
            keys.push("value".into());
        } else {
            let fields: Vec<&str> = t.keys().map(String::as_str).collect();
            return Err(bad(format!(
                "`{}` is a table of the model file; set one of its fields: {}",
                field.trim(),
                fields.join(", ")
            )));
        }
    }
    let (last, path) = keys.split_last().expect("a field has at least one key");
    let mut table = overrides;
    for k in path {
        let entry = table
            .entry(k.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            // (an earlier --set gave this key a value: this one goes below it)
            *entry = toml::Value::Table(toml::Table::new());
        }
        table = entry.as_table_mut().expect("made a table above");
    }
    table.insert(last.clone(), value);
    Ok(())
}

/// What an error of a model loaded with overrides from `from` says of them.
pub(crate) fn overrides_note(from: &Path) -> String {
    format!("(with the model_overrides of {} applied)", from.display())
}

/// The table of model overrides the `--set` `assignments` make on the model file at
/// `model_path` as `overrides` (an experiment's `model_overrides`, if any) change it
/// ([`add_assignment`] for each: they are looked up in that changed model).
///
/// # Errors
/// The model file's read and parse errors, and [`add_assignment`]'s.
pub fn assignments_table(
    model_path: &Path,
    overrides: Option<&toml::Table>,
    assignments: &[String],
) -> Result<toml::Table> {
    let text = crate::table::read_text(model_path).map_err(SimError::io(model_path))?;
    let mut model: toml::Table = toml::from_str(&text).map_err(|e| SimError::Parse {
        path: model_path.to_path_buf(),
        message: e.to_string(),
    })?;
    if let Some(o) = overrides {
        merge_tables(&mut model, o);
    }
    let mut set = toml::Table::new();
    for a in assignments {
        add_assignment(&mut set, &model, a)?;
    }
    Ok(set)
}

/// What an error of a model changed by the `--set` `assignments` says of them.
pub(crate) fn set_note(assignments: &[String]) -> String {
    format!("(set with --set {})", assignments.join(" "))
}

/// Merges `over` into `base`: tables recursively, every other value replaced.
pub(crate) fn merge_tables(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// `target` relative to the directory `base`, both absolute and canonical.
fn relative_to(base: &Path, target: &Path) -> PathBuf {
    let (b, t): (Vec<_>, Vec<_>) = (base.components().collect(), target.components().collect());
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    let mut rel: PathBuf = (common..b.len()).map(|_| "..").collect();
    rel.extend(&t[common..]);
    rel
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODEL: &str = include_str!("../../../datasets/orbit/human_right.toml");

    fn parse(text: &str) -> Result<ModelSpec> {
        ModelSpec::parse(Path::new("human_right.toml"), text)
    }

    /// A spec written by `to_file_text` into another directory (the temporary one)
    /// reads back as the same model, its curves file found from there
    /// through `..`; a missing directory is an I/O error naming it.
    #[test]
    fn file_text_reads_back_from_another_directory() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let spec = ModelSpec::load(&root.join("datasets/orbit/human_right.toml")).unwrap();
        let dir = std::env::temp_dir().join(format!("spec-file-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.toml");
        let text = spec.to_file_text(&path, "# a header").unwrap();
        assert!(text.starts_with("# a header\n\n[meta]"), "{}", &text[..40]);
        std::fs::write(&path, &text).unwrap();
        let mut back = ModelSpec::load(&path).unwrap();
        assert!(back.force_model.curves_file.starts_with(".."));
        assert_eq!(
            back.curves_path().canonicalize().unwrap(),
            spec.curves_path().canonicalize().unwrap()
        );
        back.path.clone_from(&spec.path);
        back.force_model
            .curves_file
            .clone_from(&spec.force_model.curves_file);
        assert_eq!(back, spec);
        std::fs::remove_dir_all(&dir).unwrap();
        let e = spec
            .to_file_text(&dir.join("m.toml"), "")
            .unwrap_err()
            .to_string();
        assert!(e.contains("spec-file-text-"), "{e}");
    }

    /// An array of the wrong length is refused, naming the field and both lengths: the
    /// toml crate handed serde's `[f64; N]` the first N numbers of a longer array and
    /// dropped the rest (a comma typo in a point changed the model silently), and a
    /// shorter one must not be padded either.
    #[test]
    fn arrays_of_the_wrong_length_are_refused() {
        for (from, to) in [
            // value, min and max of a point; a pulley's travel; a profile point
            (
                "value = [-13.0, -34.0, -1.0]",
                "value = [-13.0, -34, 0, -1.0]",
            ),
            (
                "min = [-14.0, -35.0, -2.0]",
                "min = [-14.0, -35.0, -2.0, 0.0]",
            ),
            ("max = [-12.0, -33.0, 1.6]", "max = [-12.0, -33.0]"),
            (
                "pulley_travel_mm = { value = [-6.0, 6.0]",
                "pulley_travel_mm = { value = [-6.0, 6.0, 1.0]",
            ),
            (
                "points = [[0.0, 0.3], [0.2, 0.65]",
                "points = [[0.0, 0.3, 0.1], [0.2, 0.65]",
            ),
        ] {
            let text = MODEL.replacen(from, to, 1);
            assert_ne!(text, MODEL, "{from}");
            let e = parse(&text).unwrap_err().to_string();
            assert!(
                e.contains("human_right.toml")
                    && e.contains("invalid length")
                    && e.contains("numbers"),
                "{to}: {e}"
            );
        }
    }

    #[test]
    fn default_model_validates() {
        let s = parse(MODEL).unwrap();
        assert_eq!(s.muscle.get(MuscleName::LR).belly_length_mm.value, 37.5);
    }

    /// Primary-position pulling directions have the textbook signs and match the
    /// reference dossier (`datasets/orbit/notes-model-parameters.md` §3.3, S1a) to ±0.05; the IO runs
    /// without its pulley (Wei 2010), so it is compared to the origin-based axis ±0.1.
    #[test]
    fn pulling_directions_have_textbook_signs() {
        let s = parse(MODEL).unwrap();
        // (+x elevation, +y extorsion, +z adduction) signs per muscle
        let signs: [(MuscleName, [i8; 3]); 6] = [
            (MuscleName::LR, [0, 0, -1]),
            (MuscleName::MR, [0, 0, 1]),
            (MuscleName::SR, [1, -1, 1]),
            (MuscleName::IR, [-1, 1, 1]),
            (MuscleName::SO, [-1, -1, -1]),
            (MuscleName::IO, [1, 1, -1]),
        ];
        let reference: [[f64; 3]; 6] = [
            [-0.012, 0.019, -1.000],
            [-0.017, -0.019, 1.000],
            [0.881, -0.469, 0.058],
            [-0.902, 0.414, 0.122],
            [-0.644, -0.660, -0.387],
            [0.600, 0.781, -0.173],
        ];
        for ((m, sg), r) in signs.iter().zip(reference) {
            let a = s.muscle.get(*m).primary_torque_axis();
            for k in 0..3 {
                if sg[k] != 0 {
                    assert_eq!(a[k].signum() as i8, sg[k], "{m} component {k}: {a:?}");
                }
                let tol = if *m == MuscleName::IO { 0.1 } else { 0.05 };
                assert!(
                    (a[k] - r[k]).abs() < tol,
                    "{m} component {k}: {} vs {}",
                    a[k],
                    r[k]
                );
            }
        }
        // the words follow the signs
        let lr = actions_of_axis(&s.muscle.get(MuscleName::LR).primary_torque_axis());
        assert_eq!(lr, "abducts");
        let so = actions_of_axis(&s.muscle.get(MuscleName::SO).primary_torque_axis());
        assert!(
            so.contains("depresses") && so.contains("intorts") && so.contains("abducts"),
            "{so}"
        );
    }

    fn broken(from: &str, to: &str) -> String {
        assert!(
            MODEL.contains(from),
            "test setup: `{from}` not in the model file"
        );
        MODEL.replacen(from, to, 1)
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            (
                "belly_length_mm = { value = 37.5,",
                "belly_length_mm = { value = -37.5,",
                "muscle.LR.belly_length_mm.value",
            ),
            (
                "radius_mm = { value = 12.0,",
                "radius_mm = { value = nan,",
                "globe.radius_mm.value",
            ),
            (
                "min = 11.5, max = 12.5",
                "min = 12.9, max = 12.5",
                "globe.radius_mm.min",
            ),
            (
                "belly_length_mm = { value = 31.92,",
                "belly_length_mm = { value = 50.0,",
                "muscle.MR.belly_length_mm.value",
            ),
            (
                "source = \"S14; range ESTIMATED\"",
                "source = \"S99\"",
                "materials.muscle_density_kg_m3.source",
            ),
            (
                "baumgarte_beta = 0.2",
                "baumgarte_beta = 2.0",
                "numerics.baumgarte_beta",
            ),
            (
                "belly_control_points = 7",
                "belly_control_points = 3",
                "numerics.belly_control_points",
            ),
            (
                "belly_control_points = 7",
                "belly_control_points = 100000",
                "numerics.belly_control_points",
            ),
            (
                "active_curve = \"active_fl_upat\"",
                "active_curve = \"active_fl_nope\"",
                "force_model.active_curve",
            ),
        ];
        for (from, to, field) in cases {
            let e = parse(&broken(from, to)).unwrap_err().to_string();
            assert!(
                e.contains("human_right.toml") && e.contains(field),
                "{field}: {e}"
            );
        }
        // accepted unread before 2026-12-24: a cross-section profile above its maximum
        // or short of it, and a bad tendon area of a muscle without tendon
        for (from, to, field, needle) in [
            (
                "[0.6, 1.0], [0.8, 0.8]",
                "[0.6, 5.0], [0.8, 0.8]",
                "muscle.LR.csa_profile.points",
                "0 < A/A_max <= 1",
            ),
            (
                "[0.6, 1.0], [0.8, 0.8]",
                "[0.6, 0.97], [0.8, 0.8]",
                "muscle.LR.csa_profile.points",
                "the largest A/A_max is 0.97",
            ),
        ] {
            let e = parse(&broken(from, to)).unwrap_err().to_string();
            assert!(e.contains(field) && e.contains(needle), "{field}: {e}");
        }
        for (from, to, field) in [
            (
                "muscle_density_kg_m3 = { value = 1060.0, min = 1040.0, max = 1110.0,",
                "muscle_density_kg_m3 = { value = 1e-6,",
                "materials.muscle_density_kg_m3.value",
            ),
            (
                "tendon_youngs_modulus_mpa = { value = 500.0, min = 60.0, max = 1500.0,",
                "tendon_youngs_modulus_mpa = { value = 1e6,",
                "materials.tendon_youngs_modulus_mpa.value",
            ),
        ] {
            let e = parse(&broken(from, to)).unwrap_err().to_string();
            assert!(
                e.contains(field) && e.contains("outside [") && e.contains("well inside"),
                "{field}: {e}"
            );
        }
        // the MR inserting where the LR does (the error blamed the LR's force fields)
        let e = parse(&broken(
            "insertion_mm = { value = [-8.849, 8.106, 0.0], min = [-10.65, 7.427, -1.0], max = [-8.151, 9.84, 1.0],",
            "insertion_mm = { value = [10.085, 6.503, 0.0],",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("muscle.MR.insertion_mm")
                && e.contains("0.00 mm from muscle.LR.insertion_mm"),
            "{e}"
        );
        // a profile peaking at 0.995 (rounded) is taken
        assert!(
            parse(&broken(
                "[0.6, 1.0], [0.8, 0.8]",
                "[0.6, 0.995], [0.8, 0.8]"
            ))
            .is_ok()
        );
        // a per-muscle factor past the limits (1e6: 5e8 MPa ran), and a modulus in GPa
        let lr = "[muscle.LR]\n";
        let text = MODEL.replacen(
            lr,
            &format!("{lr}factors = {{ tendon_youngs_modulus = 1e6 }}\n"),
            1,
        );
        assert_ne!(text, MODEL);
        let e = parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("muscle.LR.factors.tendon_youngs_modulus") && e.contains("5.0000e8 MPa"),
            "{e}"
        );
        let e = parse(&broken(
            "tendon_youngs_modulus_mpa = { value = 500.0, min = 60.0, max = 1500.0,",
            "tendon_youngs_modulus_mpa = { value = 0.5,",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("materials.tendon_youngs_modulus_mpa.value") && e.contains("outside [1,"),
            "{e}"
        );
        let io = "[muscle.IO]\n";
        for bad in ["nan", "-5.0"] {
            let text = MODEL.replacen(
                io,
                &format!("{io}tendon_csa_mm2 = {{ value = {bad}, source = \"S3\" }}\n"),
                1,
            );
            assert_ne!(text, MODEL);
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains("muscle.IO.tendon_csa_mm2.value"), "{bad}: {e}");
        }
        // negative stiffness
        let e = parse(&broken(
            "k_linear_gf_mm_per_deg = { value = 3.96, min = 1.78,",
            "k_linear_gf_mm_per_deg = { value = -3.96, min = -1.78,",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("orbital_tissue.k_linear_gf_mm_per_deg") && e.contains(">= 0"),
            "{e}"
        );
        // a range reaching below zero is named by its bound, not by the value
        let e = parse(&broken(
            "k_linear_gf_mm_per_deg = { value = 3.96, min = 1.78,",
            "k_linear_gf_mm_per_deg = { value = 3.96, min = -1.78,",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("k_linear_gf_mm_per_deg.min") && e.contains("-1.78: must be >= 0"),
            "{e}"
        );
        // an extreme value is quoted as written, not as its 309-digit expansion
        let e = parse(&broken(
            "mass_g = { value = 7.5,",
            "mass_g = { value = 1e308,",
        ))
        .unwrap_err()
        .to_string();
        // (a scalar is not called component 0 of itself; a vector's component is named)
        assert!(
            e.contains("globe.mass_g.value`: 1e308 is above max 8.5"),
            "{e}"
        );
        assert!(e.len() < 200, "{} characters: {e}", e.len());
        let e = parse(&broken(
            "origin_mm = { value = [-13.0, -34.0, -1.0]",
            "origin_mm = { value = [-13.0, -34.0, 9.0]",
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("component 2 = 9.0 is above max 1.6"), "{e}");
        // without a range, a mistyped magnitude is refused by its field (10³⁰⁰ failed
        // as a KKT residual of 10¹⁴², 10⁻³⁰⁰ as a NaN in the matrix)
        for (to, needle) in [
            (
                "tendon_youngs_modulus_mpa = { value = 1e300,",
                "1e300: larger in magnitude than 1e6",
            ),
            (
                "tendon_youngs_modulus_mpa = { value = 1e-300,",
                "1e-300: smaller than 1e-6",
            ),
        ] {
            let text = MODEL;
            let line = text
                .lines()
                .find(|l| l.starts_with("tendon_youngs_modulus_mpa = { value = "))
                .unwrap();
            let source = &line[line.find("source").unwrap()..];
            let e = parse(&text.replacen(line, &format!("{to} {source}"), 1))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("materials.tendon_youngs_modulus_mpa.value") && e.contains(needle),
                "{e}"
            );
        }
    }

    #[test]
    fn schema_errors_name_the_key() {
        // unknown muscle name
        let e = parse(&broken("[muscle.IO]", "[muscle.XX]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("XX") || e.contains("IO"), "{e}");
        // unknown field
        let e = parse(&broken("mass_g = {", "mass_kg = {"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("mass_kg"), "{e}");
        // missing field
        let e = parse(&broken("innervation = \"III\"\n", ""))
            .unwrap_err()
            .to_string();
        assert!(e.contains("innervation"), "{e}");
    }

    #[test]
    fn geometry_errors_name_the_muscle() {
        // a rectus without pulley axis
        let lr_axis = "pulley_axis = { value = [0.679, 0.734, 0.021]";
        let e = parse(&broken(
            lr_axis,
            "pulley_axis = { value = [0.679, 0.734, 0.5]",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("muscle.LR.pulley_axis.value") && e.contains("unit vector"),
            "{e}"
        );
        // an axis across the muscle's path (perpendicular to it validated, and the LR
        // then turned the eye half as far); 40° from it is taken, 50° is not
        // the axis turned about z, pointing along (+1) or against (−1) it
        let turned_along = |deg: f64, sign: f64| {
            let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
            let (x, y) = (0.679 * c - 0.734 * s, 0.679 * s + 0.734 * c);
            format!(
                "pulley_axis = {{ value = [{}, {}, {}]",
                sign * x,
                sign * y,
                sign * 0.021
            )
        };
        let turned = |deg: f64| turned_along(deg, 1.0);
        assert!(parse(&broken(lr_axis, &turned(40.0))).is_ok());
        // the same joint pointing the other way along the path (its travel read the
        // other way: the shipped one is symmetric) is taken
        assert!(
            parse(&broken(
                lr_axis,
                "pulley_axis = { value = [-0.679, -0.734, -0.021]"
            ))
            .is_ok()
        );
        for (axis, angle) in [
            (
                "pulley_axis = { value = [0.0, 0.0, 1.0]".to_string(),
                "88.8 deg",
            ),
            (turned(50.0), "50.0 deg"),
            // (the other way along the line of one 50° from it)
            (turned_along(50.0, -1.0), "50.0 deg"),
        ] {
            let e = parse(&broken(lr_axis, &axis)).unwrap_err().to_string();
            assert!(
                e.contains("muscle.LR.pulley_axis.value")
                    && e.contains(&format!("{angle} from the line of the muscle's path")),
                "{e}"
            );
        }
        // an insertion off the globe surface
        let lr_ins =
            "value = [10.085, 6.503, 0.0], min = [9.08, 5.5, -1.0], max = [11.445, 7.756, 1.0]";
        let e = parse(&broken(lr_ins, "value = [5.0, 3.0, 0.0]"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("muscle.LR.insertion_mm.value") && e.contains("globe surface"),
            "{e}"
        );
        // an SO without trochlea
        let e = parse(&broken("trochlea_mm = {", "trochlea_xx = {"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("trochlea"), "{e}");
        // pulley fields of an oblique muscle, which nothing would read, are refused
        let so = "innervation = \"IV (trochlear)\"\n";
        let io = "use_pulley = false   # Wei 2010";
        for (from, to, field) in [
            (so, format!("{so}use_pulley = true\n"), "muscle.SO.use_pulley"),
            (
                so,
                format!("{so}pulley_mm = {{ value = [-10.0, 0.0, 10.0], source = \"ASSUMED\" }}\n"),
                "muscle.SO.pulley_mm",
            ),
            (
                so,
                format!("{so}pulley_axis = {{ value = [0.0, 1.0, 0.0], source = \"ASSUMED\" }}\n"),
                "muscle.SO.pulley_axis",
            ),
            (io, "use_pulley = true   # Wei 2010".to_string(), "muscle.IO.use_pulley"),
            (io, "# Wei 2010".to_string(), "muscle.IO.use_pulley"),
            (
                "IR-IO coupling strand\n",
                "IR-IO coupling strand\npulley_travel_mm = { value = [-1.0, 1.0], source = \"ASSUMED\" }\n".to_string(),
                "muscle.IO.pulley_travel_mm",
            ),
        ] {
            let e = parse(&broken(from, &to)).unwrap_err().to_string();
            assert!(
                e.contains(field) && (e.contains("would") || e.contains("recti")),
                "{to}: {e}"
            );
        }
    }
}
