//! Unit conversions: the only place where edge units meet SI (DESIGN §1, STYLE §6.5).
//!
//! Inside the simulator everything is SI (m, kg, s, N, rad). Model files, datasets,
//! CLI arguments and plots use the field's units: millimetres, grams-force, degrees,
//! deg/s. Each edge unit is a constant giving its size in SI, with `to_si`/`from_si`
//! helpers; a field named `x_mm` is converted with [`MM`], `x_gf` with [`GF`], and so on.

/// Size of an edge unit in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    /// Symbol used in field names and column headers, e.g. `mm`.
    pub symbol: &'static str,
    /// Value of one edge unit in SI.
    pub si: f64,
}

impl Unit {
    /// Converts a value in this unit to SI.
    #[inline]
    pub const fn to_si(self, x: f64) -> f64 {
        x * self.si
    }
    /// Converts an SI value to this unit.
    #[inline]
    pub const fn from_si(self, x: f64) -> f64 {
        x / self.si
    }
}

/// Standard gravity, used by the gram-force \[m/s²\] (CGPM 1901).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Millimetre \[m\].
pub const MM: Unit = Unit {
    symbol: "mm",
    si: 1e-3,
};
/// Square millimetre \[m²\].
pub const MM2: Unit = Unit {
    symbol: "mm2",
    si: 1e-6,
};
/// Gram-force \[N\]: 1 gf = 9.80665 mN.
pub const GF: Unit = Unit {
    symbol: "gf",
    si: 1e-3 * STANDARD_GRAVITY,
};
/// Gram \[kg\].
pub const G: Unit = Unit {
    symbol: "g",
    si: 1e-3,
};
/// Degree \[rad\].
pub const DEG: Unit = Unit {
    symbol: "deg",
    si: std::f64::consts::PI / 180.0,
};
/// Degree per second \[rad/s\].
pub const DEG_S: Unit = Unit {
    symbol: "deg_s",
    si: std::f64::consts::PI / 180.0,
};
/// Millisecond \[s\].
pub const MS: Unit = Unit {
    symbol: "ms",
    si: 1e-3,
};
/// Megapascal \[Pa\].
pub const MPA: Unit = Unit {
    symbol: "mpa",
    si: 1e6,
};
/// Gram-force per millimetre \[N/m\] (spring stiffness).
pub const GF_PER_MM: Unit = Unit {
    symbol: "gf_per_mm",
    si: 1e-3 * STANDARD_GRAVITY / 1e-3,
};
/// Gram-force millimetre per degree \[N·m/rad\] (rotational stiffness).
pub const GF_MM_PER_DEG: Unit = Unit {
    symbol: "gf_mm_per_deg",
    si: 1e-3 * STANDARD_GRAVITY * 1e-3 / (std::f64::consts::PI / 180.0),
};
/// Gram-force millimetre per cubic degree \[N·m/rad³\] (cubic rotational stiffness).
pub const GF_MM_PER_DEG3: Unit = Unit {
    symbol: "gf_mm_per_deg3",
    si: 1e-3 * STANDARD_GRAVITY * 1e-3
        / ((std::f64::consts::PI / 180.0)
            * (std::f64::consts::PI / 180.0)
            * (std::f64::consts::PI / 180.0)),
};
/// Gram-force millimetre second per degree \[N·m·s/rad\] (rotational viscosity).
pub const GF_MM_S_PER_DEG: Unit = Unit {
    symbol: "gf_mm_s_per_deg",
    si: 1e-3 * STANDARD_GRAVITY * 1e-3 / (std::f64::consts::PI / 180.0),
};
/// Kilogram per cubic metre (already SI; listed so every spec field has a unit).
pub const KG_M3: Unit = Unit {
    symbol: "kg_m3",
    si: 1.0,
};
/// Dimensionless quantity.
pub const ONE: Unit = Unit {
    symbol: "1",
    si: 1.0,
};

/// Every edge unit, for round-trip tests and for reporting.
pub const ALL: [Unit; 14] = [
    MM,
    MM2,
    GF,
    G,
    DEG,
    DEG_S,
    MS,
    MPA,
    GF_PER_MM,
    GF_MM_PER_DEG,
    GF_MM_PER_DEG3,
    GF_MM_S_PER_DEG,
    KG_M3,
    ONE,
];

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn round_trips_are_exact_to_rounding() {
        for u in ALL {
            for x in [-123.456, -1.0, 0.0, 1e-9, 0.5, 12.0, 1e6] {
                assert_relative_eq!(u.from_si(u.to_si(x)), x, max_relative = 1e-15);
                assert_relative_eq!(u.to_si(u.from_si(x)), x, max_relative = 1e-15);
            }
        }
    }

    #[test]
    fn known_values() {
        // 150 gf is the LR maximum isometric force quoted as 1.471 N (S2)
        assert_relative_eq!(GF.to_si(150.0), 1.4709975, max_relative = 1e-12);
        assert_relative_eq!(DEG.to_si(180.0), std::f64::consts::PI, max_relative = 1e-15);
        assert_relative_eq!(MM.to_si(12.0), 0.012, max_relative = 1e-15);
        // 0.33 gf/deg at a 12 mm lever is 2.225e-3 N m/rad (S2 orbital tissue)
        assert_relative_eq!(
            GF_MM_PER_DEG.to_si(0.33 * 12.0),
            2.225e-3,
            max_relative = 2e-3
        );
        // 1.56e-3 gf/deg^3 at 12 mm is 3.453e-2 N m/rad^3 (S2)
        assert_relative_eq!(
            GF_MM_PER_DEG3.to_si(1.56e-3 * 12.0),
            3.453e-2,
            max_relative = 2e-3
        );
    }

    #[test]
    fn symbols_are_unique() {
        for (i, a) in ALL.iter().enumerate() {
            for b in &ALL[i + 1..] {
                assert_ne!(a.symbol, b.symbol);
            }
        }
    }
}
