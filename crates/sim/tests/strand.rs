//! Static equilibria of single strands under an end load (DESIGN §2).
//!
//! Invariants: an elastic strand fixed at one end settles at the analytic extension
//! F·L/(E·A) (exact for T = E A ε on a uniform straight strand, so a wrong force, stiffness
//! sign or strain measure shows up at once); a contractile strand at constant activation
//! settles where its tension A σ_max (a fl(λ) + fp(λ)) balances the load.

use std::path::PathBuf;

use nalgebra::Vector3;
use sim::curves::MuscleLaw;
use sim::quadrature::GaussRule;
use sim::strand::check::{NewtonOptions, solve_end_load, stretched_rest};
use sim::strand::{Strand, StrandKind};

fn law() -> MuscleLaw {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets/curves/force_length.csv");
    MuscleLaw::load_default(&p).unwrap()
}

fn straight(n: usize, len: f64, dir: Vector3<f64>) -> Vec<Vector3<f64>> {
    let d = dir.normalize();
    (0..n)
        .map(|i| Vector3::new(0.01, -0.02, 0.003) + d * (len * i as f64 / (n - 1) as f64))
        .collect()
}

#[test]
fn elastic_strand_settles_at_the_analytic_extension() {
    let law = law();
    let (len, r, e) = (0.03, 1.5e-3, 3e6);
    let dir = Vector3::new(1.0, 0.5, -0.2);
    let s = Strand::new(
        "tendon",
        straight(7, len, dir),
        vec![r; 7],
        1100.0,
        StrandKind::elastic(e),
        GaussRule::Four,
    )
    .unwrap();
    let area = std::f64::consts::PI * r * r;
    for force in [0.005, 0.05] {
        let load = dir.normalize() * force;
        let sol = solve_end_load(
            &s,
            &law,
            0.0,
            load,
            &stretched_rest(&s, 1.001),
            NewtonOptions::default(),
        )
        .unwrap();
        let extension = (sol.q[6] - sol.q[0]).norm() - len;
        let analytic = force * len / (e * area);
        assert!(
            ((extension - analytic) / analytic).abs() < 1e-6,
            "F = {force}: {extension} vs {analytic}"
        );
        // the fixed end did not move and the strain is uniform
        assert_eq!(sol.q[0], s.rest()[0]);
        for eps in &sol.forces.strain {
            assert!((eps - force / (e * area)).abs() < 1e-9);
        }
        assert!(sol.iterations < 20);
    }
}

#[test]
fn contractile_strand_balances_the_load_with_a_fl_plus_fp() {
    let law = law();
    let (len, r, sigma_max, l_ratio) = (0.035, 2e-3, 2.0e5, 0.9);
    let area = std::f64::consts::PI * r * r;
    let kind = StrandKind::Contractile {
        sigma_max,
        l_ratio,
        muscle_rest_length: len,
    };
    let dir = Vector3::new(0.0, 1.0, 0.0);
    let s = Strand::new(
        "LR global",
        straight(7, len, dir),
        vec![r; 7],
        1060.0,
        kind,
        GaussRule::Four,
    )
    .unwrap();
    let tension =
        |a: f64, lambda: f64| area * sigma_max * (a * law.fl(lambda).0 + law.fp(lambda).0);
    for (a, lambda_target) in [(0.3, 0.95), (0.0, 1.1), (1.0, 0.93)] {
        let force = tension(a, lambda_target);
        let sol = solve_end_load(
            &s,
            &law,
            a,
            dir * force,
            &stretched_rest(&s, lambda_target / l_ratio * 0.99),
            NewtonOptions::default(),
        )
        .unwrap();
        for eps in &sol.forces.strain {
            let lambda = (1.0 + eps) * l_ratio;
            assert!(
                (tension(a, lambda) - force).abs() < 1e-9 * force,
                "a = {a}: T(λ = {lambda}) = {} vs F = {force}",
                tension(a, lambda)
            );
            assert!(
                (lambda - lambda_target).abs() < 1e-6,
                "λ = {lambda} vs {lambda_target}"
            );
        }
        for t in &sol.forces.tension {
            assert!((t - force).abs() < 1e-9 * force);
        }
    }
}
