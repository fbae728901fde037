//! Consistency checks of a built-in test strand, printed as one JSON object: mass vs an
//! independent integral, force vs −∇energy and stiffness vs the Jacobian by finite
//! differences, and the static extension under an end load vs F·L/(E·A).
//!
//! `cargo run --release -p sim --example strand_check`

use std::path::PathBuf;

use nalgebra::Vector3;
use sim::curves::MuscleLaw;
use sim::quadrature::GaussRule;
use sim::strand::check::{
    NewtonOptions, force_fd_rel_err, mass_rel_err, solve_end_load, stiffness_fd_rel_err,
    stretched_rest,
};
use sim::strand::{Strand, StrandKind};
use sim::units::MM;

fn main() -> anyhow::Result<()> {
    let law = MuscleLaw::load_default(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets/curves/force_length.csv"),
    )?;

    // a curved 30 mm tendon-like strand, thicker in the middle, for mass / FD checks
    let curved: Vec<Vector3<f64>> = (0..7)
        .map(|i| {
            let t = i as f64 / 6.0;
            Vector3::new(
                MM.to_si(30.0) * t,
                MM.to_si(4.0) * (3.0 * t).sin(),
                MM.to_si(2.0) * t * t,
            )
        })
        .collect();
    let radii: Vec<f64> = [1.0, 1.3, 1.7, 2.0, 1.7, 1.3, 1.0]
        .iter()
        .map(|&r| MM.to_si(r))
        .collect();
    let e = 2.0e6;
    let s = Strand::new(
        "check tendon",
        curved,
        radii.clone(),
        1100.0,
        StrandKind::elastic(e),
        GaussRule::Four,
    )?;
    let q: Vec<Vector3<f64>> = stretched_rest(&s, 1.04)
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p + Vector3::new((1.3 * i as f64).sin(), (0.7 * i as f64).cos(), 0.5) * MM.to_si(0.2)
        })
        .collect();
    let mass_err = mass_rel_err(&s, 400)?;
    let force_err = force_fd_rel_err(&s, &q, &law, 1e-8)?;
    let stiff_err = stiffness_fd_rel_err(&s, &q, &law, 1e-8)?;

    // passive part of a contractile strand at λ ≈ 1
    let kind = StrandKind::Contractile {
        sigma_max: 1.0e5,
        l_ratio: 0.9,
        muscle_rest_length: MM.to_si(30.0),
    };
    let c = Strand::new(
        "check belly",
        s.rest().to_vec(),
        radii,
        1060.0,
        kind,
        GaussRule::Four,
    )?;
    let stiff_err_contractile = stiffness_fd_rel_err(&c, &stretched_rest(&c, 1.11), &law, 1e-8)?;

    // uniform straight strand under an end load
    let (len, r, force) = (MM.to_si(30.0), MM.to_si(1.5), 0.05);
    let straight: Vec<Vector3<f64>> = (0..7)
        .map(|i| Vector3::new(len * i as f64 / 6.0, 0.0, 0.0))
        .collect();
    let u = Strand::new(
        "check straight",
        straight,
        vec![r; 7],
        1100.0,
        StrandKind::elastic(e),
        GaussRule::Four,
    )?;
    let sol = solve_end_load(
        &u,
        &law,
        0.0,
        Vector3::new(force, 0.0, 0.0),
        &stretched_rest(&u, 1.001),
        NewtonOptions::default(),
    )?;
    let extension = (sol.q[6] - sol.q[0]).norm() - len;
    let analytic = force * len / (e * std::f64::consts::PI * r * r);

    let out = serde_json::json!({
        "mass_rel_err": mass_err,
        "force_fd_rel_err": force_err,
        "stiffness_fd_rel_err": stiff_err,
        "stiffness_fd_rel_err_contractile_passive": stiff_err_contractile,
        "elastic_extension_mm": MM.from_si(extension),
        "analytic_extension_mm": MM.from_si(analytic),
        "newton_iterations": sol.iterations,
        "newton_residual_N": sol.residual,
        "total_mass_kg": s.total_mass(),
    });
    println!("{out}");
    Ok(())
}
