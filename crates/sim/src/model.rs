//! `Model`: the compiled, immutable, SI plant built from a [`ModelSpec`] (DESIGN §3,
//! STYLE §6.2).
//!
//! `Model::compile` validates the spec and builds, once:
//! - the globe and tissue constants ([`Globe`]) and the muscle law ([`MuscleLaw`]);
//! - each muscle's primary-position path ([`PrimaryPath`]: origin → pulley or trochlea →
//!   tangent point → arc on the globe → insertion) and its strands fitted to it: each
//!   rectus has an orbital-layer and a global-layer belly in parallel and a tendon in
//!   series; the SO a belly and a tendon through the trochlea; the IO one belly; plus the
//!   elastic IR–IO coupling strand between the closest points of the IR and IO paths;
//! - the primary-position activations, from the torque balance of the primary-position
//!   tensions (a small bounded minimum-norm problem), and pre-strained rest lengths so that
//!   at primary position with those activations every belly carries one uniform tension
//!   and every tendon carries its belly's tension (the plant starts near equilibrium);
//! - every constraint, with its fixed sparsity pattern, and the flat index tables: by
//!   default the origins, the SO tendon ends at the trochlea, the belly–tendon junctions
//!   and the insertions are met by the numbering of the unknowns (fixed control points
//!   have none, joined ones share theirs, inserted ones move with the globe;
//!   [`crate::dofs`]), the other constraints take KKT rows.
//!
//! Choices written down here (the paper is silent):
//! - insertions are projected radially onto the single globe sphere;
//! - both rectus layers share the path; each gets the layer fraction of F_max and of the
//!   cross-section, so σ_max is the same in both;
//! - the normalised fibre length is λ·(belly path length / l_opt), l_opt =
//!   `lopt_over_belly_length` × `belly_length_mm`;
//! - the belly's rest shape passes through its pulley (`spline::fit_polyline_pinned`);
//! - sliding points: up to 3 material points of each tendon (and of the IO's distal part)
//!   whose rest position lies on the globe; contact candidates: 4 points on a distal strand
//!   without sliding points, else points 0.2 apart from its start (the belly–tendon
//!   junction) to 0.2 before the first sliding point, where the rest shape is within 1 mm
//!   of the globe; and 2 on the distal belly of each muscle with a tendon;
//! - the IR–IO coupling strand is a straight elastic strand of axial stiffness k, attached to
//!   the nearest IR strand (global belly or tendon) and to the IO at their closest points.

use nalgebra::Vector3;

use crate::constraint::{Constraint, ConstraintKind, StrandPoint, perpendiculars};
use crate::curves::{FlScaling, ForceLengthCurves, ForceVelocity, MuscleLaw};
use crate::dofs::{CtrlDof, ExactGroups};
use crate::error::{Result, SimError};
use crate::globe::Globe;
use crate::path::PrimaryPath;
use crate::quadrature::GaussRule;
use crate::spec::{ModelSpec, MuscleName, MuscleSpec};
use crate::spline::{self, UniformKnots};
use crate::state::State;
use crate::step::{StepInput, project_positions, step};
use crate::strand::{Strand, StrandKind};
use crate::units::{GF, GF_PER_MM, MM, MM2, MPA};
use crate::workspace::Workspace;

/// Radius of the coupling strand's cross-section \[m\] (its E is chosen to give the
/// stiffness k, so only E·A matters), 0.5 mm.
const COUPLING_RADIUS: f64 = 0.5e-3;
/// Pre-tension of the IR–IO coupling strand in primary position \[N\], 0.5 gf (ASSUMED).
const COUPLING_PRETENSION: f64 = 0.5 * 9.80665e-3;
/// Lower bound of every primary-position activation \[1\], 0.05 (all EOMs are innervated
/// in primary position, Collins 1975; the innervation solver's default a0).
pub const PRIMARY_MIN_ACTIVATION: f64 = 0.05;
/// Control points of the SO tendon, which must bend by about 54° at the trochlea and
/// slide through it: a coarse spline cannot carry a uniform tension around that corner.
const SO_TENDON_CONTROL_POINTS: usize = 16;
/// Polyline spacing of the primary paths' straight pieces \[m\], 0.25 mm (their arc on
/// the globe has [`crate::path::ARC_SEGMENTS`] chords).
const PATH_SPACING: f64 = 0.25e-3;

/// Step options (the `mjOption` of this model).
#[derive(Debug, Clone, PartialEq)]
pub struct StepOptions {
    /// Time step h \[s\], default 1 ms.
    pub h: f64,
    /// Baumgarte weight β \[1\] (from the model file).
    pub beta: f64,
    /// Contact rows activate when a candidate point is closer than this to the globe \[m\].
    pub contact_margin: f64,
    /// Maximum active-set passes per step (each pass refactors), default 3.
    pub max_active_set_passes: usize,
    /// Scale of the constraint rows in the KKT matrix \[√kg\]: rows of G and their
    /// right-hand sides are multiplied by it (the multipliers divide by it), which
    /// balances G against the tiny strand masses. Changes conditioning, not the solution.
    pub row_scale: f64,
}

/// What part of a muscle a strand is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Rectus orbital-layer belly (contractile).
    OrbitalBelly,
    /// Rectus global-layer belly (contractile).
    GlobalBelly,
    /// Oblique belly (contractile).
    Belly,
    /// Tendon (elastic).
    Tendon,
    /// IR–IO coupling strand (elastic).
    Coupling,
}

/// How a strand is pre-strained in primary position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prestrain {
    /// Contractile: rest lengths giving one uniform tension at an activation.
    UniformTension {
        /// Activation \[1\].
        activation: f64,
        /// Tension \[N\].
        tension: f64,
    },
    /// Elastic: a uniform strain.
    Strain(f64),
}

/// One strand of the plant.
#[derive(Debug, Clone, PartialEq)]
pub struct StrandInfo {
    /// The strand.
    pub strand: Strand,
    /// Owning muscle (`None` for the coupling strand).
    pub muscle: Option<MuscleName>,
    /// Its role.
    pub role: Role,
    /// Offset of its first control point in the flat control-point arrays.
    pub ctrl_offset: usize,
    /// Its knot vector.
    pub knots: UniformKnots,
    /// Its primary-position pre-strain.
    pub prestrain: Prestrain,
}

/// The SO tendon sliding through the trochlea (a frictionless pulley).
///
/// A single spline tendon that keeps a ~54° corner at the trochlea while its material
/// slides through it locks: its tension stops being uniform and the closest-point
/// parameter barely moves (measured; [`ConstraintKind::Trochlea`] remains available). So
/// the SO tendon is two elastic strands attached to the trochlea, one on each side, and the
/// sliding is a generalised coordinate s of the plant: the rest lengths are L_p + s and
/// L_d − s (factors c_p = (L_p + s)/L_p, c_d = (L_d − s)/L_d), its inertia is the tendon
/// mass, its force is −∂V/∂s = F_c,p/L_p − F_c,d/L_d (the tension difference across the
/// trochlea) and its stiffness couplings with both strands enter M̃ like any other
/// stiffness, so the sliding is linearly implicit too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrochleaSlide {
    /// Strand from the junction to the trochlea.
    pub proximal: usize,
    /// Strand from the trochlea to the insertion.
    pub distal: usize,
    /// Rest length of the proximal strand at s = 0 \[m\].
    pub l_proximal: f64,
    /// Rest length of the distal strand at s = 0 \[m\].
    pub l_distal: f64,
    /// Inertia of the sliding coordinate: the tendon's mass \[kg\].
    pub mass: f64,
    /// Index of ṡ among the velocity unknowns.
    pub dof: usize,
}

impl TrochleaSlide {
    /// Rest-length factors (proximal, distal) at slide `s` \[m\].
    pub fn scales(&self, s: f64) -> (f64, f64) {
        (
            (self.l_proximal + s) / self.l_proximal,
            (self.l_distal - s) / self.l_distal,
        )
    }

    /// dc/ds for (proximal, distal) \[1/m\].
    pub fn dscale(&self) -> (f64, f64) {
        (1.0 / self.l_proximal, -1.0 / self.l_distal)
    }
}

/// A rectus pulley (prismatic joint).
#[derive(Debug, Clone, PartialEq)]
pub struct PulleyInfo {
    /// Axis point (the pulley location in primary position) \[m\].
    pub point: Vector3<f64>,
    /// Unit axis.
    pub axis: Vector3<f64>,
    /// Travel limits along the axis \[m\]: not enforced; every run reports the pulley's
    /// extremes against them ([`crate::pulley_travel`]).
    pub travel: [f64; 2],
    /// The constrained material points: (strand index, u).
    pub points: Vec<(usize, f64)>,
}

/// One muscle of the plant.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleInfo {
    /// Name.
    pub name: MuscleName,
    /// Maximum isometric force F_max \[N\].
    pub f_max: f64,
    /// Optimal fibre length l_opt \[m\].
    pub l_opt: f64,
    /// Primary path.
    pub path: PrimaryPath,
    /// Indices of its contractile strands.
    pub bellies: Vec<usize>,
    /// Index of its tendon strand, if any.
    pub tendon: Option<usize>,
    /// The pulley, for the recti.
    pub pulley: Option<PulleyInfo>,
    /// The SO's tendon strand from the junction to the trochlea (the other one, `tendon`,
    /// runs from the trochlea to the insertion).
    pub proximal_tendon: Option<usize>,
    /// Insertion in the globe body frame \[m\].
    pub insertion_body: Vector3<f64>,
    /// Primary-position tension (all layers) at the primary activation \[N\].
    pub primary_tension: f64,
}

/// The compiled plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Globe and tissue.
    pub globe: Globe,
    /// Curves, FL scaling and force–velocity of each muscle, [`MuscleName::ALL`] order:
    /// the shared `force_model` scalings times the muscle's `factors`.
    pub laws: Vec<MuscleLaw>,
    /// All strands; muscles' strands first, in muscle order, then the coupling strand.
    pub strands: Vec<StrandInfo>,
    /// The six muscles, in [`MuscleName::ALL`] order.
    pub muscles: Vec<MuscleInfo>,
    /// The constraints with KKT rows.
    pub constraints: Vec<Constraint>,
    /// The constraints met by the numbering of the unknowns instead (fixed, joined and
    /// inserted control points, `dofs.rs`; empty with `numerics.exact_attachments =
    /// false`).
    pub exact: Vec<Constraint>,
    /// The control-point groups of `exact` (which points share unknowns, which are fixed,
    /// which move with the globe).
    pub exact_groups: ExactGroups,
    /// Total number of control points.
    pub n_ctrl: usize,
    /// What carries each control point's velocity, flat order: its first scalar
    /// unknown (x; y and z follow), nothing (fixed), or the globe (inserted); ω takes
    /// 0..3. See [`Model::dof`].
    pub ctrl_dof: Vec<CtrlDof>,
    /// Knot vector of each strand (a copy of `strands[s].knots`, for the constraints).
    pub knots: Vec<UniformKnots>,
    /// Number of scalar velocity unknowns: 3 for ω, 3 per free control point (joined
    /// points counted once, fixed ones not at all), + 1 for the SO trochlea slide.
    pub n_dof: usize,
    /// Number of constraint rows.
    pub n_rows: usize,
    /// First row of each constraint.
    pub row_offset: Vec<usize>,
    /// The SO's sliding through the trochlea (a generalised coordinate).
    pub trochlea_slide: Option<TrochleaSlide>,
    /// Number of tracked trochlea parameters.
    pub n_trochlea: usize,
    /// Initial trochlea parameters (closest point on the rest shape).
    pub trochlea_u0: Vec<f64>,
    /// Primary-position activations, [`MuscleName::ALL`] order \[1\]: they hold the
    /// globe in primary position once the strands have settled.
    pub primary_activation: [f64; 6],
    /// Settled primary-position control points (the start of [`State::primary`]) \[m\].
    pub primary_q: Vec<Vector3<f64>>,
    /// Contact active set of the settled primary position.
    pub primary_contact_active: Vec<bool>,
    /// SO trochlea slide of the settled primary position \[m\].
    pub primary_trochlea_slide: f64,
    /// Net torque the settled plant still exerts on the globe at primary position with the
    /// primary activations \[N·m\] (what the settling could not remove).
    pub primary_residual_torque: Vector3<f64>,
    /// Step options.
    pub opt: StepOptions,
    /// Length scale for tolerances: the globe radius \[m\].
    pub length_scale: f64,
    /// Model name (from the file).
    pub name: String,
}

/// Everything a muscle needs before strands are built.
struct MuscleGeometry {
    path: PrimaryPath,
    s_junction: f64,
    l_ratio: f64,
    l_opt: f64,
    f_max: f64,
    torque_dir: Vector3<f64>,
}

impl Model {
    /// Compiles a validated spec (its curves file is read here).
    ///
    /// # Errors
    /// [`SimError`] from validation, the curves file, or an inconsistent geometry.
    pub fn compile(spec: &ModelSpec) -> Result<Model> {
        spec.validate()?;
        // an inconsistency found while building names its strand or muscle; the file is
        // said too (a LR force of 5000 gf read "MR orbital layer: cannot carry ...")
        Self::compile_validated(spec, &Self::load_curves(spec)?).map_err(|e| match e {
            SimError::Model { what, message } if !spec.path.as_os_str().is_empty() => {
                SimError::Model {
                    what: format!("{}: {what}", spec.path.display()),
                    message,
                }
            }
            other => other,
        })
    }

    /// The force–length curves a spec names (`force_model.curves_file`, `active_curve`,
    /// `passive_curve`), read from its curves file.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming `force_model.curves_file` for a file that cannot be
    /// read; as [`ForceLengthCurves::load_named`].
    pub fn load_curves(spec: &ModelSpec) -> Result<ForceLengthCurves> {
        Ok(Self::load_curves_with_text(spec)?.0)
    }

    /// As [`Model::load_curves`], also returning the curves file's text as it was read
    /// ([`ForceLengthCurves::load_named_with_text`]).
    ///
    /// # Errors
    /// As [`Model::load_curves`].
    pub fn load_curves_with_text(spec: &ModelSpec) -> Result<(ForceLengthCurves, String)> {
        let fm = &spec.force_model;
        // (a curves file that cannot be read is named with the model field naming it)
        ForceLengthCurves::load_named_with_text(
            &spec.curves_path(),
            &fm.active_curve,
            &fm.passive_curve,
        )
        .map_err(|e| match e {
            SimError::Io { path, error } => SimError::invalid(
                &spec.path,
                "force_model.curves_file",
                format!("{}: {error}", path.display()),
            ),
            other => other,
        })
    }

    /// Where the force–length curves of the model came from (every muscle's law shares
    /// them), for the provenance of its outputs.
    pub fn curves_source(&self) -> Option<&crate::curves::CurvesSource> {
        self.laws.first().and_then(|l| l.curves().source.as_ref())
    }

    /// Compiles a validated spec with `curves`, the ones [`Model::load_curves`] read for
    /// it (a fit reads them once and compiles a spec per evaluation).
    ///
    /// # Errors
    /// [`SimError`] from validation or an inconsistent geometry.
    pub fn compile_with_curves(spec: &ModelSpec, curves: &ForceLengthCurves) -> Result<Model> {
        spec.validate()?;
        Self::compile_validated(spec, curves)
    }

    fn compile_validated(spec: &ModelSpec, curves: &ForceLengthCurves) -> Result<Model> {
        let globe = Globe::from_spec(spec)?;
        let radius = globe.radius;
        let fm = &spec.force_model;
        let laws = MuscleName::ALL
            .into_iter()
            .map(|m| {
                let f = &spec.muscle.get(m).factors;
                MuscleLaw::new(
                    curves.clone(),
                    FlScaling {
                        active_force: fm.fl_active_force_scale.value * f.fl_active_force,
                        active_length: fm.fl_active_length_scale.value * f.fl_active_length,
                        passive_force: fm.fl_passive_force_scale.value * f.fl_passive_force,
                    },
                    ForceVelocity {
                        b: fm.fv_curvature_m_per_s.value,
                        a_over_f0: fm.fv_shortening_a_over_f0.value,
                    },
                )?
                .with_passive_viscosity(fm.passive_viscosity_s_per_m.value)
            })
            .collect::<Result<Vec<_>>>()?;
        let rule = if spec.numerics.gauss_points_per_span == 5 {
            GaussRule::Five
        } else {
            GaussRule::Four
        };

        // paths, normalisation and pulling directions of the six muscles
        let mut geo = Vec::with_capacity(6);
        for m in MuscleName::ALL {
            geo.push(muscle_geometry(spec, m, radius)?);
        }

        // primary-position activations from the torque balance
        let a0 =
            primary_activations(&laws, &geo).map_err(|e| SimError::model("primary position", e))?;

        // strands
        let frac = spec.layers.orbital_layer_fraction.value;
        let rho = spec.materials.muscle_density_kg_m3.value;
        let e_tendon = MPA.to_si(spec.materials.tendon_youngs_modulus_mpa.value);
        let n_belly = spec.numerics.belly_control_points;
        let n_tendon = spec.numerics.tendon_control_points;
        let active_pulley = spec.layers.orbital_layer_inserts_on_pulley;
        let mut strands: Vec<StrandInfo> = Vec::new();
        let mut muscles = Vec::with_capacity(6);
        let mut ctrl_offset = 0;
        let mut push = |strands: &mut Vec<StrandInfo>,
                        strand: Strand,
                        muscle: Option<MuscleName>,
                        role: Role,
                        prestrain: Prestrain|
         -> Result<usize> {
            let knots = UniformKnots::new(strand.n_ctrl())?;
            let n = strand.n_ctrl();
            // strands without a muscle (the coupling) are elastic: no law is read
            let law = &laws[muscle.map_or(0, MuscleName::index)];
            let strand = apply_prestrain(strand, law, prestrain)?;
            strands.push(StrandInfo {
                strand,
                muscle,
                role,
                ctrl_offset,
                knots,
                prestrain,
            });
            ctrl_offset += n;
            Ok(strands.len() - 1)
        };
        for (mi, m) in MuscleName::ALL.into_iter().enumerate() {
            let ms = spec.muscle.get(m);
            let g = &geo[mi];
            let a = a0[mi];
            let law = &laws[mi];
            let t_total = g.f_max * (a * law.fl(g.l_ratio).0 + law.fp(g.l_ratio).0);
            let e_tendon = e_tendon * ms.factors.tendon_youngs_modulus;
            let belly_path = g.path.sub_path(0.0, g.s_junction);
            let layers: Vec<(Role, f64)> = if m.is_rectus() {
                vec![(Role::OrbitalBelly, frac), (Role::GlobalBelly, 1.0 - frac)]
            } else {
                vec![(Role::Belly, 1.0)]
            };
            let mut bellies = Vec::new();
            for (role, f) in &layers {
                let name = format!("{m} {}", role_name(*role));
                // the orbital layer ends on its pulley under the active-pulley hypothesis
                let (path_pts, pins) = if active_pulley && *role == Role::OrbitalBelly {
                    let s_via = g
                        .path
                        .s_via
                        .ok_or_else(|| SimError::model(&name, "active pulley needs a pulley"))?;
                    (g.path.sub_path(0.0, s_via), Vec::new())
                } else {
                    // through the pulley, where the path has its corner (fit_polyline_pinned)
                    let pins = g.path.s_via.filter(|&sv| sv < g.s_junction);
                    (belly_path.clone(), pins.into_iter().collect())
                };
                let radii = belly_radii(ms, *f, n_belly);
                let a_max = MM2.to_si(ms.csa_max_mm2.value) * f;
                let sigma_max = g.f_max * f / a_max;
                let kind = StrandKind::Contractile {
                    sigma_max,
                    l_ratio: g.l_ratio,
                    muscle_rest_length: g.s_junction,
                };
                let strand = Strand::from_polyline(
                    &name, &path_pts, &pins, n_belly, radii, rho, kind, rule,
                )?;
                // pre-strain: one uniform tension f·T along the belly at the primary activation
                let pre = Prestrain::UniformTension {
                    activation: a,
                    tension: t_total * f,
                };
                bellies.push(push(&mut strands, strand, Some(m), *role, pre)?);
            }
            let mut proximal_tendon = None;
            let tendon = if ms.tendon_length_mm.value > 0.0 {
                let name = format!("{m} tendon");
                let area = MM2.to_si(ms.tendon_csa_mm2.as_ref().map(|q| q.value).unwrap_or(1.0));
                let r = (area / std::f64::consts::PI).sqrt();
                let pre = Prestrain::Strain(t_total / (e_tendon * area));
                let kind = StrandKind::elastic(e_tendon);
                // the SO tendon is two strands meeting at the trochlea (see TrochleaSlide)
                let s_start = match (m, g.path.s_via) {
                    (MuscleName::SO, Some(s_t)) => {
                        let pts = g.path.sub_path(g.s_junction, s_t);
                        let prox = Strand::from_polyline(
                            "SO tendon (to trochlea)",
                            &pts,
                            &[],
                            4,
                            vec![r; 4],
                            rho,
                            kind,
                            rule,
                        )?;
                        proximal_tendon =
                            Some(push(&mut strands, prox, Some(m), Role::Tendon, pre)?);
                        s_t
                    }
                    _ => g.s_junction,
                };
                let pts = g.path.sub_path(s_start, g.path.length());
                let n = if m == MuscleName::SO {
                    SO_TENDON_CONTROL_POINTS
                } else {
                    n_tendon
                };
                let strand =
                    Strand::from_polyline(&name, &pts, &[], n, vec![r; n], rho, kind, rule)?;
                Some(push(&mut strands, strand, Some(m), Role::Tendon, pre)?)
            } else {
                None
            };
            let insertion = *g.path.points.last().unwrap_or(&Vector3::zeros());
            muscles.push(MuscleInfo {
                name: m,
                f_max: g.f_max,
                l_opt: g.l_opt,
                path: g.path.clone(),
                bellies,
                tendon,
                pulley: None,
                proximal_tendon,
                insertion_body: insertion,
                primary_tension: t_total,
            });
        }

        // ir–io coupling strand between the closest points of the two muscles
        let coupling = coupling_strand(spec, &strands, &muscles, rho, rule)?;
        let (cpl_strand, ir_at, io_at, cpl_pre) = coupling;
        let cpl = push(&mut strands, cpl_strand, None, Role::Coupling, cpl_pre)?;
        let n_ctrl = ctrl_offset;

        // constraints
        let mut constraints = Vec::new();
        let n_trochlea = 0;
        let mut trochlea_slide: Option<TrochleaSlide> = None;
        let trochlea_u0 = Vec::new();
        let ctrl = |s: usize, c: usize| StrandPoint::Ctrl { strand: s, ctrl: c };
        let last = |strands: &[StrandInfo], s: usize| strands[s].strand.n_ctrl() - 1;
        for (mi, m) in MuscleName::ALL.into_iter().enumerate() {
            let ms = spec.muscle.get(m);
            let info = muscles[mi].clone();
            let origin = info.path.points[0];
            // origins
            for &b in &info.bellies {
                constraints.push(Constraint {
                    name: format!("{} origin", strands[b].strand.name()),
                    kind: ConstraintKind::Fixed {
                        at: ctrl(b, 0),
                        point: origin,
                    },
                });
            }
            // belly–tendon junctions (the orbital layer joins its pulley point instead under the active-pulley hypothesis)
            if let Some(t) = info.proximal_tendon.or(info.tendon) {
                for &b in &info.bellies {
                    if active_pulley && strands[b].role == Role::OrbitalBelly {
                        continue;
                    }
                    constraints.push(Constraint {
                        name: format!("{} junction", strands[b].strand.name()),
                        kind: ConstraintKind::Joint {
                            a: ctrl(b, last(&strands, b)),
                            b: ctrl(t, 0),
                        },
                    });
                }
            }
            // insertion
            let distal = info.tendon.unwrap_or(info.bellies[0]);
            constraints.push(Constraint {
                name: format!("{m} insertion"),
                kind: ConstraintKind::Insertion {
                    at: ctrl(distal, last(&strands, distal)),
                    r_body: info.insertion_body,
                },
            });
            // pulleys
            if m.is_rectus() {
                let p = ms
                    .pulley_mm
                    .as_ref()
                    .map(|q| q.vector() * MM.to_si(1.0))
                    .unwrap_or_default();
                let axis = ms
                    .pulley_axis
                    .as_ref()
                    .map(|q| q.vector().normalize())
                    .unwrap_or_else(Vector3::y);
                let (e1, e2) = perpendiculars(&axis);
                let travel = ms
                    .pulley_travel_mm
                    .as_ref()
                    .map(|q| [MM.to_si(q.value[0]), MM.to_si(q.value[1])])
                    .unwrap_or([0.0, 0.0]);
                let mut points = Vec::new();
                for &b in &info.bellies {
                    let rest = strands[b].strand.rest();
                    let u = spline::closest_point(rest, &p, 0.8)?.u;
                    if active_pulley && strands[b].role == Role::OrbitalBelly {
                        // the orbital layer's end pulls the global layer's pulley point
                        let gl = info.bellies[1];
                        let ug = spline::closest_point(strands[gl].strand.rest(), &p, 0.8)?.u;
                        constraints.push(Constraint {
                            name: format!("{} on pulley", strands[b].strand.name()),
                            kind: ConstraintKind::Joint {
                                a: ctrl(b, last(&strands, b)),
                                b: StrandPoint::material(&strands[gl].knots, gl, ug),
                            },
                        });
                        continue;
                    }
                    constraints.push(Constraint {
                        name: format!("{} pulley", strands[b].strand.name()),
                        kind: ConstraintKind::Pulley {
                            at: StrandPoint::material(&strands[b].knots, b, u),
                            point: p,
                            axis,
                            normals: [e1, e2],
                        },
                    });
                    points.push((b, u));
                }
                muscles[mi].pulley = Some(PulleyInfo {
                    point: p,
                    axis,
                    travel,
                    points,
                });
            }
            // trochlea: both SO tendon strands are attached to it; rest length moves
            // between them through the sliding coordinate (TrochleaSlide)
            if m == MuscleName::SO {
                let (Some(prox), Some(dist)) = (info.proximal_tendon, info.tendon) else {
                    return Err(SimError::model(
                        "SO",
                        "the SO needs a tendon through the trochlea",
                    ));
                };
                let p = ms
                    .trochlea_mm
                    .as_ref()
                    .map(|q| q.vector() * MM.to_si(1.0))
                    .unwrap_or_default();
                constraints.push(Constraint {
                    name: "SO trochlea (tendon to trochlea)".into(),
                    kind: ConstraintKind::Fixed {
                        at: ctrl(prox, last(&strands, prox)),
                        point: p,
                    },
                });
                constraints.push(Constraint {
                    name: "SO trochlea (tendon from trochlea)".into(),
                    kind: ConstraintKind::Fixed {
                        at: ctrl(dist, 0),
                        point: p,
                    },
                });
                trochlea_slide = Some(TrochleaSlide {
                    proximal: prox,
                    distal: dist,
                    l_proximal: strands[prox].strand.rest_length(),
                    l_distal: strands[dist].strand.rest_length(),
                    mass: strands[prox].strand.total_mass() + strands[dist].strand.total_mass(),
                    dof: 0,
                });
            }
            // sliding points and contact candidates on the distal strand; its start is a
            // belly-tendon junction (free) for a tendon that is not the SO's (which starts
            // at the trochlea), and fixed otherwise (the IO's origin)
            let starts_free = info.tendon.is_some() && info.proximal_tendon.is_none();
            let (slides, contacts) = surface_points(&strands[distal].strand, radius, starts_free);
            for u in slides {
                constraints.push(Constraint {
                    name: format!("{m} slide u={u:.2}"),
                    kind: ConstraintKind::Slide {
                        at: StrandPoint::material(&strands[distal].knots, distal, u),
                    },
                });
            }
            for u in contacts {
                constraints.push(Constraint {
                    name: format!("{m} contact u={u:.2}"),
                    kind: ConstraintKind::Contact {
                        at: StrandPoint::material(&strands[distal].knots, distal, u),
                    },
                });
            }
            // contact candidates on the distal belly of muscles with a tendon
            if info.tendon.is_some() {
                for &b in &info.bellies {
                    for u in [0.85, 0.95] {
                        constraints.push(Constraint {
                            name: format!("{} contact u={u:.2}", strands[b].strand.name()),
                            kind: ConstraintKind::Contact {
                                at: StrandPoint::material(&strands[b].knots, b, u),
                            },
                        });
                    }
                }
            }
        }
        // coupling strand ends
        let lc = last(&strands, cpl);
        constraints.push(Constraint {
            name: "IR-IO coupling (IR end)".into(),
            kind: ConstraintKind::Joint {
                a: ctrl(cpl, 0),
                b: ir_at,
            },
        });
        constraints.push(Constraint {
            name: "IR-IO coupling (IO end)".into(),
            kind: ConstraintKind::Joint {
                a: ctrl(cpl, lc),
                b: io_at,
            },
        });
        constraints.push(Constraint {
            name: "globe lock".into(),
            kind: ConstraintKind::GlobeLock,
        });

        // the attachments met by the numbering of the unknowns, and the numbering
        let (exact, constraints): (Vec<Constraint>, Vec<Constraint>) =
            if spec.numerics.exact_attachments {
                constraints
                    .into_iter()
                    .partition(Constraint::met_by_numbering)
            } else {
                (Vec::new(), constraints)
            };
        let offsets: Vec<usize> = strands.iter().map(|s| s.ctrl_offset).collect();
        let exact_groups = ExactGroups::new(n_ctrl, &offsets, &exact)?;
        let (ctrl_dof, n_free) = exact_groups.numbering(3);
        // index tables
        let mut row_offset = Vec::with_capacity(constraints.len());
        let mut n_rows = 0;
        for c in &constraints {
            row_offset.push(n_rows);
            n_rows += c.n_rows();
        }
        // typical mass per control point sets the constraint-row scale
        let mass_total: f64 = strands.iter().map(|s| s.strand.total_mass()).sum();
        let row_scale = (mass_total / n_ctrl as f64).sqrt();
        let mut primary_activation = [0.0; 6];
        primary_activation.copy_from_slice(&a0);
        let knots = strands.iter().map(|s| s.knots).collect();
        if let Some(t) = trochlea_slide.as_mut() {
            t.dof = 3 + n_free;
        }
        let mut model = Model {
            globe,
            laws,
            strands,
            muscles,
            constraints,
            exact,
            exact_groups,
            n_ctrl,
            knots,
            ctrl_dof,
            n_dof: 3 + n_free + usize::from(trochlea_slide.is_some()),
            n_rows,
            row_offset,
            n_trochlea,
            trochlea_u0,
            trochlea_slide,
            primary_activation,
            primary_q: Vec::new(),
            primary_contact_active: Vec::new(),
            primary_trochlea_slide: 0.0,
            primary_residual_torque: Vector3::zeros(),
            opt: StepOptions {
                h: 1e-3,
                beta: spec.numerics.baumgarte_beta,
                contact_margin: 0.0,
                max_active_set_passes: 3,
                row_scale,
            },
            length_scale: radius,
            name: spec.meta.name.clone(),
        };
        model.make_consistent(rule)?;
        model.settle_primary(&geo)?;
        Ok(model)
    }

    /// Projects the fitted rest shapes onto the constraints (pulleys, trochlea, sliding
    /// points, joints; the fitted splines round the corners of the primary path) and
    /// rebuilds every strand on the projected shape with its pre-strain, so that the
    /// primary state satisfies every constraint.
    fn make_consistent(&mut self, rule: GaussRule) -> Result<()> {
        let mut state = State::primary(self);
        // the projection moves joined points together and fixed ones not at all: start
        // them where their constraints want them
        self.exact_groups.snap(&mut state.q, &state.globe_q);
        let mut ws = Workspace::new(self)?;
        let violation = project_positions(self, &mut state, &mut ws, 10)?;
        if violation > 1e-9 {
            return Err(SimError::model(
                "primary position",
                format!(
                    "the constraints cannot all be met: {:.3e} mm left after projection",
                    violation * 1e3
                ),
            ));
        }
        for info in &mut self.strands {
            let n = info.strand.n_ctrl();
            let rest = state.q[info.ctrl_offset..info.ctrl_offset + n].to_vec();
            let s = &info.strand;
            let rebuilt = Strand::new(
                s.name(),
                rest,
                s.radii().to_vec(),
                s.density(),
                *s.kind(),
                rule,
            )?;
            let law = &self.laws[info.muscle.map_or(0, MuscleName::index)];
            info.strand = apply_prestrain(rebuilt, law, info.prestrain)?;
        }
        self.trochlea_u0 = state.trochlea_u;
        self.primary_q = self
            .strands
            .iter()
            .flat_map(|s| s.strand.rest().to_vec())
            .collect();
        Ok(())
    }

    /// Settles the strands with the globe held at primary position and corrects the
    /// activations until the plant holds the globe by itself: each round runs
    /// `SETTLE_STEPS` steps with the globe locked, reads the torque the lock supplies, and
    /// changes the activations by the smallest amount that cancels it (box QP with the
    /// approximate torque-per-activation F_i·fl_i·d_i of the compile-time balance).
    /// Every round runs, however small the torque already is: a stop at a threshold
    /// would make the number of rounds, and with it the primary activations, jump as a
    /// model parameter moves, which the fitter's finite differences would see.
    ///
    /// The settling steps use [`SETTLE_H_S`] instead of the model's step: the end state is
    /// the static equilibrium (rest, constraints satisfied), which does not depend on h,
    /// and the linearly implicit step damps towards it faster with a longer step. Measured
    /// on the default model: 12 rounds × 60 steps of 5 ms leave max |q̇| at 5e-11 m/s
    /// against 1.7e-8 m/s for the former 12 × 150 steps of 1 ms, and change the saccade_20
    /// metrics only in the tenth digit, at 40 % of the steps (compile ≈ 2.5× faster).
    fn settle_primary(&mut self, geo: &[MuscleGeometry]) -> Result<()> {
        let h = self.opt.h;
        self.opt.h = SETTLE_H_S;
        let settled = self.settle_rounds(geo);
        self.opt.h = h;
        settled
    }

    fn settle_rounds(&mut self, geo: &[MuscleGeometry]) -> Result<()> {
        use nalgebra::{DMatrix, DVector};
        const SETTLE_ROUNDS: usize = 12;
        const SETTLE_STEPS: usize = 60;
        let mut b = DMatrix::zeros(3, 6);
        for (i, g) in geo.iter().enumerate() {
            b.set_column(
                i,
                &(g.torque_dir * (g.f_max * self.laws[i].fl(g.l_ratio).0)),
            );
        }
        let lock = self
            .constraint_index("globe lock")
            .ok_or_else(|| SimError::model("primary position", "no globe lock"))?;
        let lock_row = self.n_dof + self.row_offset[lock];
        let mut state = State::primary(self);
        let mut ws = Workspace::new(self)?;
        let mut a = DVector::from_column_slice(&self.primary_activation);
        let mut tau = Vector3::zeros();
        let scale = b.amax().max(1e-12);
        for _ in 0..SETTLE_ROUNDS {
            let mut act = [0.0; 6];
            act.copy_from_slice(a.as_slice());
            let input = StepInput {
                activation: act,
                lock_globe: true,
            };
            for _ in 0..SETTLE_STEPS {
                step(self, &mut state, &mut ws, &input)?;
            }
            // the lock's impulse per step, as a torque on the globe
            tau = Vector3::from_fn(|k, _| -ws.x[lock_row + k] * self.opt.row_scale / self.opt.h);
            // smallest activation change whose torque replaces the lock, B·Δa = τ_lock in
            // the least-squares sense with a small penalty λ‖Δa‖² (λ = 1e-8·scale², so the
            // torque dominates), written at the scale of BᵀB: boxqp's tolerance is relative
            // to its data, and with the objective multiplied by 1/λ (as it was) it took
            // a gradient of 0.3 % of the data for converged, so the rounds stopped moving
            // the activations once the torque was down to 3.4e-9 N·m, 260 times the
            // 1.3e-11 N·m the loop used to stop at (now about 6e-12 N·m is left)
            let lambda = 1e-8 * scale * scale;
            let target = &b * &a + DVector::from_column_slice(tau.as_slice());
            let p = (b.transpose() * &b + DMatrix::identity(6, 6) * lambda) * 2.0;
            let q = -(b.transpose() * target + &a * lambda) * 2.0;
            let lo = DVector::from_element(6, PRIMARY_MIN_ACTIVATION);
            let hi = DVector::from_element(6, 1.0);
            crate::boxqp::solve(&p, &q, &lo, &hi, &mut a)?;
        }
        self.primary_activation.copy_from_slice(a.as_slice());
        self.primary_q = state.q.clone();
        self.primary_contact_active = state.contact_active.clone();
        self.primary_trochlea_slide = state.trochlea_slide;
        self.trochlea_u0 = state.trochlea_u.clone();
        self.primary_residual_torque = tau;
        Ok(())
    }

    /// The model with a different time step.
    ///
    /// # Errors
    /// [`SimError::Model`] if `h` is not finite and positive.
    pub fn with_time_step(mut self, h: f64) -> Result<Model> {
        if !(h.is_finite() && h > 0.0) {
            return Err(SimError::model(
                "time step",
                format!("h = {h:?} s must be finite and > 0"),
            ));
        }
        self.opt.h = h;
        Ok(self)
    }

    /// Rest-length factor of strand `s` in `state` (1 except for the SO tendon strands).
    pub fn rest_scale(&self, state: &State, s: usize) -> f64 {
        match self.trochlea_slide {
            Some(t) if t.proximal == s => t.scales(state.trochlea_slide).0,
            Some(t) if t.distal == s => t.scales(state.trochlea_slide).1,
            _ => 1.0,
        }
    }

    /// The first column control point `k` of strand `s` has its velocity in (its x; y
    /// and z follow): its own unknowns, ω's (0) for a point on the globe, `None` for a
    /// fixed control point. See [`Model::ctrl`].
    pub fn dof(&self, s: usize, k: usize) -> Option<usize> {
        self.ctrl(s, k).column()
    }

    /// What carries the velocity of control point `k` of strand `s`.
    pub fn ctrl(&self, s: usize, k: usize) -> CtrlDof {
        self.ctrl_dof[self.strands[s].ctrl_offset + k]
    }

    /// Index of the constraint named `name`.
    pub fn constraint_index(&self, name: &str) -> Option<usize> {
        self.constraints.iter().position(|c| c.name == name)
    }

    /// Appends constraint `c` after the existing ones, with its rows numbered after
    /// theirs ([`Model::row_offset`], [`Model::n_rows`]), and returns its first row.
    /// Build the workspace afterwards: it checks the constraint against the model.
    pub fn push_constraint(&mut self, c: Constraint) -> usize {
        let first = self.n_rows;
        self.row_offset.push(first);
        self.n_rows += c.n_rows();
        self.constraints.push(c);
        first
    }

    /// The muscle law strand `s` reads: its muscle's; strands without a muscle (the
    /// coupling strand) are elastic and read none, they get the first.
    pub fn strand_law(&self, s: usize) -> &MuscleLaw {
        &self.laws[self.strands[s].muscle.map_or(0, MuscleName::index)]
    }

    /// The muscle of a strand's activation (`None` for elastic strands).
    pub fn strand_activation_index(&self, s: usize) -> Option<usize> {
        let info = &self.strands[s];
        match info.role {
            Role::OrbitalBelly | Role::GlobalBelly | Role::Belly => {
                info.muscle.map(MuscleName::index)
            }
            Role::Tendon | Role::Coupling => None,
        }
    }
}

/// Human-readable role name.
pub fn role_name(r: Role) -> &'static str {
    match r {
        Role::OrbitalBelly => "orbital layer",
        Role::GlobalBelly => "global layer",
        Role::Belly => "belly",
        Role::Tendon => "tendon",
        Role::Coupling => "coupling",
    }
}

fn muscle_geometry(spec: &ModelSpec, m: MuscleName, radius: f64) -> Result<MuscleGeometry> {
    let ms = spec.muscle.get(m);
    let mm = MM.to_si(1.0);
    let origin = ms.origin_mm.vector() * mm;
    let insertion = ms.insertion_mm.vector().normalize() * radius;
    let via = if let Some(t) = &ms.trochlea_mm {
        Some(t.vector() * mm)
    } else if ms.pulley_in_path() {
        ms.pulley_mm.as_ref().map(|p| p.vector() * mm)
    } else {
        None
    };
    let path = PrimaryPath::new(m.as_str(), origin, via, insertion, radius, PATH_SPACING)?;
    let tendon = MM.to_si(ms.tendon_length_mm.value);
    let s_junction = path.length() - tendon;
    let min_belly = 0.3 * path.length();
    if s_junction < min_belly || s_junction < path.s_via.unwrap_or(0.0) - 1e-9 && m.is_rectus() {
        return Err(SimError::invalid(
            &spec.path,
            format!("muscle.{m}.tendon_length_mm"),
            format!(
                "{} mm leaves too short a belly on the {:.2} mm primary path",
                ms.tendon_length_mm.value,
                path.length() * 1e3
            ),
        ));
    }
    let l_opt = spec.force_model.lopt_over_belly_length.value * MM.to_si(ms.belly_length_mm.value);
    let l_ratio = s_junction / l_opt;
    // tension pulls the insertion back along the path
    let n = path.points.len();
    let t = (path.points[n - 2] - path.points[n - 1]).normalize();
    Ok(MuscleGeometry {
        torque_dir: insertion.cross(&t),
        path,
        s_junction,
        l_ratio,
        l_opt,
        f_max: GF.to_si(ms.max_isometric_force_gf.value),
    })
}

/// Radii of a belly's control points: A(s) = A_max·profile(s)·fraction, r = √(A/π).
fn belly_radii(ms: &MuscleSpec, fraction: f64, n: usize) -> Vec<f64> {
    let a_max = MM2.to_si(ms.csa_max_mm2.value) * fraction;
    let pts = &ms.csa_profile.points;
    (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            let k = pts.partition_point(|p| p[0] < s).clamp(1, pts.len() - 1);
            let (s0, s1) = (pts[k - 1][0], pts[k][0]);
            let w = if s1 > s0 {
                ((s - s0) / (s1 - s0)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let frac = pts[k - 1][1] * (1.0 - w) + pts[k][1] * w;
            (a_max * frac / std::f64::consts::PI).sqrt()
        })
        .collect()
}

/// Time step of the primary-position settling \[s\] (numerics, see `settle_primary`).
pub const SETTLE_H_S: f64 = 5e-3;

/// Primary-position activations: the activations closest to a_min (least squares) whose
/// primary-position tensions balance the globe, τ_i = F_i·(a_i·fl(λ_i) + fp(λ_i))·d_i with
/// d_i the unit-tension torque at the insertion, a_min ≤ a_i ≤ 1. Solved as a box QP with a
/// heavy weight on the torque balance: min ‖Σ τ_i‖² + λ‖a − a_min‖², λ = 1e-8·scale²
/// (scale the largest |B| entry), written at the scale of the torques so that boxqp's
/// relative tolerance is far below them (see `settle_rounds`).
fn primary_activations(
    laws: &[MuscleLaw],
    geo: &[MuscleGeometry],
) -> std::result::Result<Vec<f64>, String> {
    use nalgebra::{DMatrix, DVector};
    let n = geo.len();
    let mut tau_p = Vector3::zeros();
    let mut b = DMatrix::zeros(3, n);
    for (i, (g, law)) in geo.iter().zip(laws).enumerate() {
        tau_p += g.torque_dir * (g.f_max * law.fp(g.l_ratio).0);
        b.set_column(i, &(g.torque_dir * (g.f_max * law.fl(g.l_ratio).0)));
    }
    // the penalty relative to the balance's own scale, so that it is dimensionless
    let scale = b.amax().max(1e-12);
    let lambda = 1e-8 * scale * scale;
    let tau_p = DVector::from_column_slice(tau_p.as_slice());
    let p = (b.transpose() * &b + DMatrix::identity(n, n) * lambda) * 2.0;
    let q =
        (b.transpose() * tau_p - DVector::from_element(n, lambda * PRIMARY_MIN_ACTIVATION)) * 2.0;
    let lo = DVector::from_element(n, PRIMARY_MIN_ACTIVATION);
    let hi = DVector::from_element(n, 1.0);
    let mut a = lo.clone();
    crate::boxqp::solve(&p, &q, &lo, &hi, &mut a).map_err(|e| e.to_string())?;
    Ok(a.iter().copied().collect())
}

/// Applies a pre-strain to a freshly built strand.
fn apply_prestrain(strand: Strand, law: &MuscleLaw, pre: Prestrain) -> Result<Strand> {
    match pre {
        Prestrain::UniformTension {
            activation,
            tension,
        } => uniform_tension_rest(strand, law, activation, tension),
        Prestrain::Strain(eps0) => {
            let rest: Vec<f64> = strand
                .rest_length_density()
                .iter()
                .map(|l| l / (1.0 + eps0))
                .collect();
            strand.with_rest_length_density(rest)
        }
    }
}

/// Rest length density giving one uniform tension `t` along a contractile strand at
/// activation `a` in its rest shape: at each quadrature point solve
/// A·σ_max·(a·fl(λ·l_r) + fp(λ·l_r)) = t for λ by bisection, then L = |p̄'|/λ.
fn uniform_tension_rest(strand: Strand, law: &MuscleLaw, a: f64, t: f64) -> Result<Strand> {
    let StrandKind::Contractile {
        sigma_max, l_ratio, ..
    } = *strand.kind()
    else {
        return Ok(strand);
    };
    let tension = |area: f64, lambda: f64| {
        area * sigma_max * (a * law.fl(lambda * l_ratio).0 + law.fp(lambda * l_ratio).0)
    };
    let mut rest = Vec::with_capacity(strand.areas().len());
    for (area, l) in strand.areas().iter().zip(strand.rest_length_density()) {
        let (mut lo, mut hi) = (0.7, 1.8);
        if tension(*area, hi) < t {
            return Err(SimError::model(
                strand.name(),
                format!(
                    "cannot carry the primary tension {} gf at its thinnest section (it \
                     carries at most {} gf at 1.8 times its rest length); check the muscle's \
                     force, area and l_opt fields, and its antagonists' (the primary tensions \
                     balance the eye at primary position, so a much stronger antagonist asks \
                     more of this muscle)",
                    crate::table::readable(GF.from_si(t)),
                    crate::table::readable(GF.from_si(tension(*area, hi)))
                ),
            ));
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if tension(*area, mid) < t {
                lo = mid
            } else {
                hi = mid
            }
        }
        rest.push(l / (0.5 * (lo + hi)));
    }
    strand.with_rest_length_density(rest)
}

/// How far from the globe a point of a rest shape may be and still be made a contact
/// candidate before the first sliding point \[m\].
const CONTACT_CANDIDATE_REACH_M: f64 = 1e-3;

/// Sliding points (up to 3, on the globe in the rest shape, away from the ends, at least
/// 0.2 apart in u) and contact candidates: 4 on a distal strand without sliding points;
/// otherwise every 0.2 in u from the start (from 0.2 if the start is fixed, `starts_free`
/// false) up to 0.2 before the first sliding point, where the rest shape is within
/// [`CONTACT_CANDIDATE_REACH_M`] of the globe.
fn surface_points(strand: &Strand, radius: f64, starts_free: bool) -> (Vec<f64>, Vec<f64>) {
    let rest = strand.rest();
    // on-sphere samples away from the ends, picked from the insertion end backwards at
    // least 0.2 apart in u (closer rows would be nearly parallel: an ill-conditioned G)
    let on: Vec<f64> = (2..=18)
        .rev()
        .map(|k| k as f64 / 20.0)
        .filter(|&u| {
            spline::point(rest, u)
                .map(|p| (p.norm() - radius).abs() < 0.1e-3)
                .unwrap_or(false)
        })
        .collect();
    // at most n − 3 rows: more normal rows than free control points make G rank-deficient
    let max_slides = 3.min(strand.n_ctrl().saturating_sub(3));
    let mut slides: Vec<f64> = Vec::new();
    for u in on {
        if slides.len() < max_slides && slides.iter().all(|s| (s - u).abs() >= 0.2 - 1e-9) {
            slides.push(u);
        }
    }
    slides.reverse();
    // contact candidates only where no sliding point already holds the strand on the globe
    // (more normal rows than the strand's free control points would make G rank-deficient)
    let contacts = if slides.is_empty() {
        (1..=4).map(|k| k as f64 / 5.0).collect()
    } else {
        // the part before the first sliding point, from the start (a belly–tendon
        // junction) on, 0.2 apart, where the rest shape is near the globe: without them
        // a tense tendon cut the globe's chord there, with its junction 0.2 mm inside
        // (not at a fixed start, whose row would have no free coefficient)
        let first = slides[0];
        (usize::from(!starts_free)..=4)
            .map(|k| k as f64 * 0.2)
            .filter(|&u| u <= first - 0.2 + 1e-9)
            .filter(|&u| {
                spline::point(rest, u)
                    .map(|p| p.norm() - radius < CONTACT_CANDIDATE_REACH_M)
                    .unwrap_or(false)
            })
            .collect()
    };
    (slides, contacts)
}

/// The IR–IO coupling strand and its two attachment points.
fn coupling_strand(
    spec: &ModelSpec,
    strands: &[StrandInfo],
    muscles: &[MuscleInfo],
    rho: f64,
    rule: GaussRule,
) -> Result<(Strand, StrandPoint, StrandPoint, Prestrain)> {
    let ir = &muscles[MuscleName::IR.index()];
    let io = &muscles[MuscleName::IO.index()];
    let mut candidates: Vec<usize> = ir
        .bellies
        .iter()
        .copied()
        .filter(|&b| strands[b].role == Role::GlobalBelly)
        .collect();
    candidates.extend(ir.tendon);
    let io_s = io.bellies[0];
    let mut best = (f64::INFINITY, 0, 0.0, 0.0);
    let samples = 200;
    let at = |i: usize| i as f64 / samples as f64;
    // the closest pair of the sampled points (each strand's points evaluated once: the
    // search ran at 5 % of a pursuit fit's time when the IO points were evaluated again
    // for every IR point)
    let sampled = |s: usize| -> Result<Vec<Vector3<f64>>> {
        (0..=samples)
            .map(|i| spline::point(strands[s].strand.rest(), at(i)))
            .collect()
    };
    let io_points = sampled(io_s)?;
    for &s in &candidates {
        for (i, p) in sampled(s)?.iter().enumerate() {
            for (j, q) in io_points.iter().enumerate() {
                let d = (p - q).norm();
                if d < best.0 {
                    best = (d, s, at(i), at(j));
                }
            }
        }
    }
    let (d, s, u, v) = best;
    if d < 0.2e-3 {
        return Err(SimError::model(
            "IR-IO coupling",
            format!(
                "the IR and IO paths are only {:.3} mm apart: no room for a coupling strand",
                d * 1e3
            ),
        ));
    }
    let p = spline::point(strands[s].strand.rest(), u)?;
    let q = spline::point(strands[io_s].strand.rest(), v)?;
    // a straight elastic strand with E·A/L = k
    let k = GF_PER_MM.to_si(spec.ir_io_coupling.stiffness_gf_per_mm.value);
    let area = std::f64::consts::PI * COUPLING_RADIUS * COUPLING_RADIUS;
    let e = k * d / area;
    let pts: Vec<Vector3<f64>> = (0..=8).map(|i| p + (q - p) * (i as f64 / 8.0)).collect();
    let strand = Strand::from_polyline(
        "IR-IO coupling",
        &pts,
        &[],
        4,
        vec![COUPLING_RADIUS; 4],
        rho,
        StrandKind::elastic(e),
        rule,
    )?;
    // a small pre-tension keeps the strand off its slack kink, where the linearly implicit
    // step would otherwise rattle between the tension and compression stiffness
    let pre = Prestrain::Strain(COUPLING_PRETENSION / (e * area));
    Ok((
        strand,
        StrandPoint::material(&strands[s].knots, s, u),
        StrandPoint::material(&strands[io_s].knots, io_s, v),
        pre,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strand that lies on the globe from end to end gets three sliding points near its
    /// insertion and contact candidates before them: from u = 0 when its start is free
    /// (a belly-tendon junction), from u = 0.2 when it is fixed (a row at a fixed point
    /// has no free coefficient).
    #[test]
    fn contact_candidates_start_after_a_fixed_start() {
        let r = 0.012;
        let pts: Vec<Vector3<f64>> = (0..=40)
            .map(|i| {
                let a = 1.2 * i as f64 / 40.0;
                Vector3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect();
        let strand = Strand::from_polyline(
            "arc",
            &pts,
            &[],
            10,
            vec![1e-3; 10],
            1000.0,
            StrandKind::elastic(1e8),
            GaussRule::Four,
        )
        .unwrap();
        let (slides, free) = surface_points(&strand, r, true);
        assert_eq!(slides.len(), 3, "{slides:?}");
        let first = slides[0];
        assert!(free.len() >= 2 && free[0] == 0.0, "{free:?}");
        assert!(
            free.iter().all(|&u| u <= first - 0.2 + 1e-9),
            "{free:?} {first}"
        );
        let (slides_fixed, fixed) = surface_points(&strand, r, false);
        assert_eq!(slides_fixed, slides);
        assert_eq!(fixed, free[1..].to_vec());
    }

    pub(crate) fn default_model() -> Model {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        Model::compile(&ModelSpec::load(&path).unwrap()).unwrap()
    }

    /// A muscle's factors scale only that muscle's law and tendon; a bad factor is an
    /// error naming the field.
    #[test]
    fn muscle_factors_scale_one_muscle() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        let base = ModelSpec::load(&path).unwrap();
        let m0 = Model::compile(&base).unwrap();
        let mut spec = base.clone();
        spec.muscle.get_mut(MuscleName::LR).factors.fl_passive_force = 1.5;
        spec.muscle
            .get_mut(MuscleName::LR)
            .factors
            .tendon_youngs_modulus = 2.0;
        let m1 = Model::compile(&spec).unwrap();
        let (lr, mr) = (MuscleName::LR.index(), MuscleName::MR.index());
        for x in [1.0, 1.1, 1.2] {
            let (p0, p1) = (m0.laws[lr].fp(x).0, m1.laws[lr].fp(x).0);
            assert!(
                (p1 - 1.5 * p0).abs() <= 1e-12 * p0.abs().max(1.0),
                "{p1} vs 1.5·{p0}"
            );
            assert_eq!(m1.laws[mr].fp(x), m0.laws[mr].fp(x));
        }
        let tendon_e = |m: &Model, muscle: MuscleName| {
            let s = m.muscles[muscle.index()].tendon.unwrap();
            match m.strands[s].strand.kind() {
                crate::strand::StrandKind::Elastic { youngs_modulus, .. } => *youngs_modulus,
                k => panic!("tendon is {k:?}"),
            }
        };
        assert_eq!(
            tendon_e(&m1, MuscleName::LR),
            2.0 * tendon_e(&m0, MuscleName::LR)
        );
        assert_eq!(tendon_e(&m1, MuscleName::MR), tendon_e(&m0, MuscleName::MR));

        spec.muscle.get_mut(MuscleName::SR).factors.fl_active_force = -1.0;
        let e = Model::compile(&spec).unwrap_err().to_string();
        assert!(e.contains("muscle.SR.factors.fl_active_force"), "{e}");
    }

    #[test]
    fn default_model_compiles_with_sane_tables() {
        let m = default_model();
        assert_eq!(m.muscles.len(), 6);
        // 3 strands per rectus, SO belly + 2 tendon strands, IO belly, coupling
        assert_eq!(m.strands.len(), 4 * 3 + 3 + 1 + 1);
        // ω, the free control points, the SO slide: the 10 origins and the 2 SO tendon
        // ends at the trochlea are fixed, the 9 belly–tendon junctions shared (two layers
        // on each rectus tendon, the SO belly on its tendon), the 6 insertions move with
        // the globe
        assert_eq!(m.exact.len(), 10 + 2 + 9 + 6);
        let fixed = m.ctrl_dof.iter().filter(|d| **d == CtrlDof::Fixed).count();
        assert_eq!(fixed, 12);
        let on_globe = m.ctrl_dof.iter().filter(|d| d.globe().is_some()).count();
        assert_eq!(on_globe, 6);
        assert_eq!(m.exact_groups.globe_points().len(), 6);
        assert_eq!(m.n_dof, 3 + 3 * (m.n_ctrl - 12 - 9 - 6) + 1);
        assert!(m.constraints.iter().all(|c| !c.met_by_numbering()));
        // (the paper's formulation, every attachment with rows, is compiled and its
        // tables checked in the pipeline test `exact_attachments_match_constraint_rows`)
        // primary activations within bounds
        for a in m.primary_activation {
            assert!((PRIMARY_MIN_ACTIVATION - 1e-12..=1.0).contains(&a), "{a}");
        }
        // torque balance of the primary tensions (the activations' defining property)
        let mut tau = Vector3::zeros();
        for mi in &m.muscles {
            let n = mi.path.points.len();
            let t = (mi.path.points[n - 2] - mi.path.points[n - 1]).normalize();
            tau += mi.insertion_body.cross(&t) * mi.primary_tension;
        }
        assert!(tau.norm() < 1e-6 * 0.012 * 1.5, "{tau:?}"); // < 1e-6 of F_max x radius
        // every rectus has a pulley on both layers, the SO a trochlea
        for mi in &m.muscles[..4] {
            assert_eq!(mi.pulley.as_ref().unwrap().points.len(), 2);
        }
        assert!(m.trochlea_slide.is_some());
        // the settled primary position needs (almost) no torque from outside
        assert!(
            m.primary_residual_torque.norm() < 1e-10,
            "{:?}",
            m.primary_residual_torque
        );
        let e = m.strands.iter().find(|s| s.role == Role::Coupling).unwrap();
        assert!(e.strand.rest_length() > 0.2e-3);
    }
}
