//! A muscle: its named strands (orbital-layer belly, global-layer belly, tendon) and the
//! split of its maximum force between the layers (paper §2.2.2, DESIGN §2).
//!
//! Strength scales with cross-section: each belly strand gets σ_max = F_layer / A_max(layer)
//! ([`layer_sigma_max`]), so the layer's maximal isometric force at its thickest section is
//! F_layer = F_max · (orbital fraction, or 1 − orbital fraction). Activation is an input of
//! the force evaluation ([`crate::strand::Strand::forces_into`]), not stored here. The plant
//! (next issue) assembles muscles; this type only groups and validates.

use crate::error::{Result, SimError};
use crate::strand::{Strand, StrandKind};

pub use crate::spec::MuscleName;

/// The part of a muscle a strand models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StrandRole {
    /// Belly of the orbital layer (inserts on the pulley); contractile.
    OrbitalBelly,
    /// Belly of the global layer (inserts on the globe via the tendon); contractile.
    GlobalBelly,
    /// Tendon; elastic.
    Tendon,
}

impl StrandRole {
    /// True for the two belly roles, which must be contractile.
    pub fn is_belly(self) -> bool {
        matches!(self, StrandRole::OrbitalBelly | StrandRole::GlobalBelly)
    }
}

/// A strand with its role in the muscle.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleStrand {
    /// What the strand models.
    pub role: StrandRole,
    /// The strand.
    pub strand: Strand,
}

/// One extraocular muscle.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    name: MuscleName,
    f_max: f64,
    orbital_fraction: f64,
    strands: Vec<MuscleStrand>,
}

/// σ_max = F_layer / A_max for a layer whose thickest section has area `a_max` (strength
/// scales with area, paper §2.2.2).
///
/// # Units
/// `f_layer` \[N\], `a_max` \[m²\]; returns \[Pa\].
///
/// # Errors
/// [`SimError::Model`] unless both are finite and > 0.
pub fn layer_sigma_max(f_layer: f64, a_max: f64) -> Result<f64> {
    if !(f_layer.is_finite() && f_layer > 0.0 && a_max.is_finite() && a_max > 0.0) {
        return Err(SimError::model(
            "layer strength",
            format!("F_layer = {f_layer} N and A_max = {a_max} m² must be finite and > 0"),
        ));
    }
    Ok(f_layer / a_max)
}

/// Largest cross-section π r² over per-control-point radii \[m²\] (the B-spline interpolated
/// radius never exceeds the largest control radius, and equals it at the clamped ends).
pub fn max_area_of_radii(radii: &[f64]) -> f64 {
    let r = radii.iter().copied().fold(0.0, f64::max);
    std::f64::consts::PI * r * r
}

impl Muscle {
    /// Groups validated strands into a muscle.
    ///
    /// # Units
    /// `f_max` \[N\]; `orbital_fraction` \[1\], the share of F_max carried by the orbital layer.
    ///
    /// # Errors
    /// [`SimError::Model`] naming the muscle for a non-positive F_max, a fraction outside
    /// \[0, 1\], no strands, two strands with the same role, or a belly that is not
    /// contractile (or a tendon that is not elastic).
    pub fn new(
        name: MuscleName,
        f_max: f64,
        orbital_fraction: f64,
        strands: Vec<MuscleStrand>,
    ) -> Result<Self> {
        let what = format!("muscle {name}");
        if !(f_max.is_finite() && f_max > 0.0) {
            return Err(SimError::model(
                what,
                format!("F_max must be finite and > 0 N, got {f_max:?}"),
            ));
        }
        if !(orbital_fraction.is_finite() && (0.0..=1.0).contains(&orbital_fraction)) {
            return Err(SimError::model(
                what,
                format!("orbital fraction must be in [0, 1], got {orbital_fraction:?}"),
            ));
        }
        if strands.is_empty() {
            return Err(SimError::model(what, "has no strands"));
        }
        for (i, s) in strands.iter().enumerate() {
            if strands[..i].iter().any(|o| o.role == s.role) {
                return Err(SimError::model(
                    what,
                    format!("two strands with role {:?}", s.role),
                ));
            }
            let contractile = matches!(s.strand.kind(), StrandKind::Contractile { .. });
            if s.role.is_belly() != contractile {
                return Err(SimError::model(
                    what,
                    format!(
                        "strand `{}` ({:?}) has the wrong kind",
                        s.strand.name(),
                        s.role
                    ),
                ));
            }
        }
        Ok(Muscle {
            name,
            f_max,
            orbital_fraction,
            strands,
        })
    }

    /// The muscle's name.
    pub fn name(&self) -> MuscleName {
        self.name
    }

    /// Maximum isometric force of the whole muscle \[N\].
    pub fn f_max(&self) -> f64 {
        self.f_max
    }

    /// Share of F_max carried by the orbital layer \[1\].
    pub fn orbital_fraction(&self) -> f64 {
        self.orbital_fraction
    }

    /// Maximum isometric force of a layer \[N\]; zero for the tendon.
    pub fn layer_force(&self, role: StrandRole) -> f64 {
        match role {
            StrandRole::OrbitalBelly => self.f_max * self.orbital_fraction,
            StrandRole::GlobalBelly => self.f_max * (1.0 - self.orbital_fraction),
            StrandRole::Tendon => 0.0,
        }
    }

    /// σ_max for a belly strand of this muscle with the given radii (F_layer / A_max).
    ///
    /// # Errors
    /// As [`layer_sigma_max`] (also for the tendon role, whose layer force is zero).
    pub fn sigma_max_for(
        f_max: f64,
        orbital_fraction: f64,
        role: StrandRole,
        radii: &[f64],
    ) -> Result<f64> {
        let f_layer = match role {
            StrandRole::OrbitalBelly => f_max * orbital_fraction,
            StrandRole::GlobalBelly => f_max * (1.0 - orbital_fraction),
            StrandRole::Tendon => 0.0,
        };
        layer_sigma_max(f_layer, max_area_of_radii(radii))
    }

    /// All strands with their roles.
    pub fn strands(&self) -> &[MuscleStrand] {
        &self.strands
    }

    /// The strand with `role`, if the muscle has one.
    pub fn strand(&self, role: StrandRole) -> Option<&Strand> {
        self.strands
            .iter()
            .find(|s| s.role == role)
            .map(|s| &s.strand)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrature::GaussRule;
    use approx::assert_relative_eq;
    use nalgebra::Vector3;

    fn line(n: usize, len: f64) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| Vector3::new(len * i as f64 / (n - 1) as f64, 0.0, 0.0))
            .collect()
    }

    #[test]
    fn layers_split_f_max_and_strength_scales_with_area() {
        let f_max = 1.471;
        let radii = vec![1e-3, 2e-3, 3e-3, 2e-3, 1e-3];
        let sigma = Muscle::sigma_max_for(f_max, 0.4, StrandRole::OrbitalBelly, &radii).unwrap();
        assert_relative_eq!(
            sigma * std::f64::consts::PI * 9e-6,
            0.4 * f_max,
            max_relative = 1e-12
        );
        let kind = StrandKind::Contractile {
            sigma_max: sigma,
            l_ratio: 0.88,
            muscle_rest_length: 0.04,
        };
        let belly = Strand::new(
            "LR orbital",
            line(5, 0.04),
            radii,
            1060.0,
            kind,
            GaussRule::Four,
        )
        .unwrap();
        let tendon = Strand::new(
            "LR tendon",
            line(4, 0.008),
            vec![0.5e-3; 4],
            1100.0,
            StrandKind::elastic(5e7),
            GaussRule::Four,
        )
        .unwrap();
        let m = Muscle::new(
            MuscleName::parse("LR").unwrap(),
            f_max,
            0.4,
            vec![
                MuscleStrand {
                    role: StrandRole::OrbitalBelly,
                    strand: belly.clone(),
                },
                MuscleStrand {
                    role: StrandRole::Tendon,
                    strand: tendon.clone(),
                },
            ],
        )
        .unwrap();
        assert_relative_eq!(
            m.layer_force(StrandRole::OrbitalBelly) + m.layer_force(StrandRole::GlobalBelly),
            f_max
        );
        assert!(
            m.strand(StrandRole::Tendon).is_some() && m.strand(StrandRole::GlobalBelly).is_none()
        );
        // errors: wrong kind, duplicate role, bad fraction, unknown name
        let wrong = vec![MuscleStrand {
            role: StrandRole::GlobalBelly,
            strand: tendon.clone(),
        }];
        assert!(Muscle::new(MuscleName::LR, f_max, 0.4, wrong).is_err());
        let dup = vec![
            MuscleStrand {
                role: StrandRole::Tendon,
                strand: tendon.clone(),
            },
            MuscleStrand {
                role: StrandRole::Tendon,
                strand: tendon,
            },
        ];
        assert!(Muscle::new(MuscleName::LR, f_max, 0.4, dup).is_err());
        let one = vec![MuscleStrand {
            role: StrandRole::OrbitalBelly,
            strand: belly,
        }];
        assert!(Muscle::new(MuscleName::LR, f_max, 1.2, one).is_err());
        assert!(MuscleName::parse("XX").is_err());
        assert!(Muscle::sigma_max_for(f_max, 0.4, StrandRole::Tendon, &[1e-3]).is_err());
    }
}
