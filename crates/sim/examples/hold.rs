//! Holds the primary-position activations for 1 s (optionally with one muscle's
//! activation changed: `hold <muscle index> <activation>`) and prints the eye position.
use sim::model::Model;
use sim::spec::ModelSpec;
use sim::state::State;
use sim::step::{StepInput, step};
use sim::workspace::Workspace;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let m = Model::compile(&ModelSpec::load(std::path::Path::new(
        "datasets/orbit/human_right.toml",
    ))?)?;
    let mut s = State::primary(&m);
    let mut ws = Workspace::new(&m)?;
    let mut a = m.primary_activation;
    if args.len() > 2 {
        a[args[1].parse::<usize>()?] = args[2].parse()?;
    }
    let input = StepInput {
        activation: a,
        lock_globe: false,
    };
    let t = std::time::Instant::now();
    for k in 0..1000 {
        let r = step(&m, &mut s, &mut ws, &input)?;
        if k % 100 == 99 {
            let f = sim::frame::to_fick(&s.globe_q);
            println!(
                "t = {:.2} s: Fick h {:+.3} v {:+.3} t {:+.3} deg, |w| {:.2e} rad/s, max violation {:.1e} mm ({}), contacts {}",
                s.t,
                f.h_deg,
                f.v_deg,
                f.t_deg,
                s.omega.norm(),
                r.max_violation * 1e3,
                r.worst_constraint,
                r.active_contacts
            );
        }
    }
    println!("1000 steps in {:.3} s", t.elapsed().as_secs_f64());
    Ok(())
}
