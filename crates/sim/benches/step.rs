//! Bench `step`: one full step of the default model at h = 1 ms, one thread (issue #4),
//! with the stages reported by `StepReport` printed once beside the divan timings. The
//! plain steps are timed after 1 s of settling with LR at 0.2 (before, they started
//! from primary position, so which part of the movement the samples caught depended on
//! divan's warm-up, which depends on the machine's speed at the time).
//! `cargo bench -p sim --bench step`

use std::path::Path;

use sim::model::Model;
use sim::spec::{ModelSpec, MuscleName};
use sim::state::State;
use sim::step::{StepInput, step};
use sim::workspace::Workspace;

fn main() {
    divan::main();
}

fn setup_with(method: sim::kkt::KktMethod) -> (Model, State, Workspace, StepInput) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/orbit/human_right.toml");
    let m = Model::compile(&ModelSpec::load(&path).unwrap()).unwrap();
    let s = State::primary(&m);
    let ws = Workspace::with_method(&m, method).unwrap();
    let mut a = m.primary_activation;
    a[MuscleName::LR.index()] = 0.2;
    (
        m,
        s,
        ws,
        StepInput {
            activation: a,
            lock_globe: false,
        },
    )
}

/// [`setup_with`] after [`SETTLE_STEPS`] steps: the eye has moved towards the new LR
/// activation and the step's work (active-set passes, refinement steps) no longer
/// depends on how many steps divan's warm-up took.
fn settled_with(method: sim::kkt::KktMethod) -> (Model, State, Workspace, StepInput) {
    let (m, mut s, mut ws, input) = setup_with(method);
    for _ in 0..SETTLE_STEPS {
        step(&m, &mut s, &mut ws, &input).unwrap();
    }
    (m, s, ws, input)
}

/// Steps of settling before the stage print (whose 500 steps follow; the bench then
/// starts after both, 1 s in all).
const SETTLE_STEPS: usize = 500;

/// Prints the stage split of 500 steps after the settling, then returns the state
/// after them for the bench.
fn print_stages(method: sim::kkt::KktMethod) -> (Model, State, Workspace, StepInput) {
    let (m, mut s, mut ws, input) = settled_with(method);
    let mut sums = [0.0; 3];
    let mut passes = 0;
    for _ in 0..500 {
        let r = step(&m, &mut s, &mut ws, &input).unwrap();
        sums[0] += r.assembly_s;
        sums[1] += r.factor_s;
        sums[2] += r.solve_s;
        passes += r.passes;
    }
    eprintln!(
        "{method:?}: dof {}, constraint rows {}, KKT {n}x{n}, stored L {}: mean per step \
         assembly {:.1} us, factorisation {:.1} us, solve {:.1} us, {:.2} passes",
        m.n_dof,
        m.n_rows,
        ws.kkt.ldlt_factor_len().unwrap_or(0),
        sums[0] / 500.0 * 1e6,
        sums[1] / 500.0 * 1e6,
        sums[2] / 500.0 * 1e6,
        passes as f64 / 500.0,
        n = m.n_dof + m.n_rows,
    );
    (m, s, ws, input)
}

/// One plain step (the activations given) after the settling and the stage print.
fn bench_step(bencher: divan::Bencher, method: sim::kkt::KktMethod) {
    let (m, mut s, mut ws, input) = print_stages(method);
    bencher.bench_local(|| step(&m, &mut s, &mut ws, &input).unwrap());
}

/// The default: supernodal sparse LDLᵀ with the elimination planned once.
#[divan::bench(sample_count = 200)]
fn full_step(bencher: divan::Bencher) {
    bench_step(bencher, sim::kkt::KktMethod::Supernodal);
}

/// The same step with the scalar (non-supernodal) planned LDLᵀ, the supernodal one's
/// reference.
#[divan::bench(sample_count = 200)]
fn full_step_scheduled(bencher: divan::Bencher) {
    bench_step(bencher, sim::kkt::KktMethod::Scheduled);
}

/// The same step with faer's generic sparse LDLᵀ (AMD), the tested reference.
#[divan::bench(sample_count = 200)]
fn full_step_faer_ldlt(bencher: divan::Bencher) {
    bench_step(bencher, sim::kkt::KktMethod::Ldlt);
}

/// The same step with faer's sparse LU.
#[divan::bench(sample_count = 100)]
fn full_step_lu(bencher: divan::Bencher) {
    bench_step(bencher, sim::kkt::KktMethod::Lu);
}

/// Steps per sample of [`step_with_innervation`]: one `track` call of this many steps (as
/// an experiment makes), so the per-step time is the median divided by this.
const TRACK_STEPS: usize = 20;

/// Issue #5 `step_with_innervation`: steps holding 10° abduction, each with the three
/// adjoint solves for v_f and H_x and the guess at the previous activations (one pass
/// over L), the innervation QP choosing the activations and the refined velocity solve;
/// after 500 steps of settling onto the hold (steady state, where the guess is best; a
/// second refinement step is needed in 1.5 % of the hold's velocity solves, 2 to 6 % in
/// pursuit, saccades, SOP and the maps). One sample is [`TRACK_STEPS`] steps: divide the median by 20. Target
/// ≤ 50 µs per step.
#[divan::bench(sample_count = 100)]
fn step_with_innervation(bencher: divan::Bencher) {
    let (m, mut s, mut ws, _) = setup_with(sim::kkt::KktMethod::default());
    let settings = sim::experiment::InnervationSettings {
        w_velocity: 1.0,
        w_activation: 1e-3,
        a0: 0.05,
        v_max_deg_s: 20.0,
        p_max_deg: 30.0,
        feedback_gain_per_s: 50.0,
        activation_time_constant_s: Some(0.005),
        deactivation_time_constant_s: None,
    };
    let plan = sim::track::Hold {
        orientation: sim::frame::listing_orientation(&sim::frame::gaze_from_fick(10.0, 0.0)),
        prescribed: [None; 6],
    };
    let mut passes = 0;
    sim::track::track(&m, &mut ws, &settings, &mut s, &plan, 500, |_, r| {
        passes += r.passes;
        Ok(())
    })
    .unwrap();
    eprintln!(
        "step_with_innervation: {:.2} active-set passes per step while settling",
        passes as f64 / 500.0
    );
    bencher.bench_local(|| {
        sim::track::track(
            &m,
            &mut ws,
            &settings,
            &mut s,
            &plan,
            TRACK_STEPS,
            |_, _| Ok(()),
        )
        .unwrap()
    });
}
