//! Force + passive-stiffness assembly of one strand (`Strand::forces_into`): a 7-control-
//! point contractile belly with 4 Gauss points per span (16 quadrature points). Target
//! median < 5 µs. Run with `cargo bench -p sim --bench strand`.

use std::path::PathBuf;

use nalgebra::Vector3;
use sim::curves::MuscleLaw;
use sim::quadrature::GaussRule;
use sim::strand::{Strand, StrandForces, StrandKind};

fn main() {
    divan::main();
}

#[divan::bench]
fn forces_into_contractile_7(bencher: divan::Bencher) {
    // a gently curved 35 mm belly, thick in the middle, stretched to λ ≈ 0.95
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets/curves/force_length.csv");
    let law = MuscleLaw::load_default(&path).expect("force_length.csv");
    let rest: Vec<Vector3<f64>> = (0..7)
        .map(|i| {
            let t = i as f64 / 6.0;
            Vector3::new(0.035 * t, 0.003 * (std::f64::consts::PI * t).sin(), 0.0)
        })
        .collect();
    let radii = vec![1.0e-3, 1.5e-3, 2.2e-3, 2.5e-3, 2.2e-3, 1.5e-3, 1.0e-3];
    let kind = StrandKind::Contractile {
        sigma_max: 1.0e5,
        l_ratio: 0.88,
        muscle_rest_length: 0.035,
    };
    let strand =
        Strand::new("LR global", rest, radii, 1060.0, kind, GaussRule::Four).expect("strand");
    let q: Vec<Vector3<f64>> = strand.rest().iter().map(|p| p * 1.08).collect();
    let q_dot: Vec<Vector3<f64>> = (0..7)
        .map(|i| Vector3::new(0.002 * i as f64, 0.0, 0.0))
        .collect();
    let mut out = StrandForces::new(&strand);
    bencher.bench_local(|| {
        strand
            .forces_into(
                divan::black_box(&q),
                divan::black_box(&q_dot),
                divan::black_box(0.3),
                &law,
                &mut out,
            )
            .expect("forces");
        divan::black_box(&out.total);
    });
}
