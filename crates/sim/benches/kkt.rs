//! Benches of the sparse KKT solver (`sim::kkt`): numeric factorisation plus one solve
//! with iterative refinement, on random strand-like systems (block-tridiagonal SPD M̃
//! with 3×3 blocks, G with 3 nonzeros per row), LDLᵀ and LU. Run with
//! `cargo bench -p sim --bench kkt`.

use sim::kkt::KktMethod;
use sim::kkt::reference::RandomKkt;

fn main() {
    divan::main();
}

/// (n_p, n_d) of the benchmarked systems.
const SIZES: [(usize, usize); 2] = [(300, 150), (300, 180)];

/// Numeric factorisation + one refined solve (the per-step cost without the extra RHS).
fn factor_and_solve(bencher: divan::Bencher, method: KktMethod, n_p: usize, n_d: usize) {
    let sys = RandomKkt::new(n_p, n_d, 1);
    let (mut solver, slots) = sys.build(method).expect("symbolic analysis");
    let values = sys.values();
    let mut x = sys.rhs.clone();
    bencher.bench_local(|| {
        RandomKkt::load(&mut solver, &slots, &values);
        solver.factor().expect("factor");
        x.copy_from_slice(&sys.rhs);
        solver.solve_in_place(&mut x).expect("solve");
        divan::black_box(x[0])
    });
}

/// One refined solve on an existing factorisation (the cost of each extra RHS).
fn solve_only(bencher: divan::Bencher, method: KktMethod, n_p: usize, n_d: usize) {
    let sys = RandomKkt::new(n_p, n_d, 1);
    let (mut solver, slots) = sys.build(method).expect("symbolic analysis");
    RandomKkt::load(&mut solver, &slots, &sys.values());
    solver.factor().expect("factor");
    let mut x = sys.rhs.clone();
    bencher.bench_local(|| {
        x.copy_from_slice(&sys.rhs);
        solver.solve_in_place(&mut x).expect("solve");
        divan::black_box(x[0])
    });
}

#[divan::bench(args = SIZES)]
fn factor_solve_ldlt(bencher: divan::Bencher, (n_p, n_d): (usize, usize)) {
    factor_and_solve(bencher, KktMethod::Ldlt, n_p, n_d);
}

#[divan::bench(args = SIZES)]
fn factor_solve_lu(bencher: divan::Bencher, (n_p, n_d): (usize, usize)) {
    factor_and_solve(bencher, KktMethod::Lu, n_p, n_d);
}

#[divan::bench(args = SIZES)]
fn solve_ldlt(bencher: divan::Bencher, (n_p, n_d): (usize, usize)) {
    solve_only(bencher, KktMethod::Ldlt, n_p, n_d);
}

#[divan::bench(args = SIZES)]
fn solve_lu(bencher: divan::Bencher, (n_p, n_d): (usize, usize)) {
    solve_only(bencher, KktMethod::Lu, n_p, n_d);
}
