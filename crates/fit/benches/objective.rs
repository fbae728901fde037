//! Benches of the fit objective (issue #6): one evaluation per target at the shipped
//! defaults, and one central finite-difference Jacobian of the pursuit target on 1 and 2
//! threads (the speedup target is ≥ 1.8×). Each sample is one evaluation or one
//! Jacobian; quote the medians. `cargo bench -p fit --bench objective`

use std::path::{Path, PathBuf};
use std::sync::Arc;

use fit::FitConfig;
use fit::lm::FitProblem;
use fit::objective::Objective;

fn main() {
    divan::main();
}

fn config(target: &str) -> FitConfig {
    let path: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../datasets/fit")
        .join(format!("{target}.toml"));
    FitConfig::load(&path).expect("shipped config")
}

#[divan::bench(args = ["pursuit", "saccade", "coupling"], sample_count = 3, sample_size = 1)]
fn evaluation(bencher: divan::Bencher, target: &str) {
    let obj = Objective::new(&config(target)).expect("objective");
    let x = obj.x0();
    bencher.bench_local(|| obj.residuals(&x).expect("evaluation"));
}

#[divan::bench(args = [1, 2], sample_count = 3, sample_size = 1)]
fn jacobian_pursuit(bencher: divan::Bencher, threads: usize) {
    let cfg = config("pursuit");
    let obj = Arc::new(Objective::new(&cfg).expect("objective"));
    let x = obj.x0();
    let r0 = obj.residuals(&x).expect("evaluation");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let problem = FitProblem {
        objective: obj,
        pool: Some(Arc::new(pool)),
        fd_step: cfg.fd_step,
    };
    bencher.bench_local(|| problem.jacobian(&x, &r0).expect("jacobian"));
}
