//! Prints the compiled default model's sizes and primary-position state.
use sim::model::Model;
use sim::spec::ModelSpec;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "datasets/orbit/human_right.toml".into());
    let m = Model::compile(&ModelSpec::load(std::path::Path::new(&path))?)?;
    println!(
        "strands {}, control points {}, dof {}, constraints {}, rows {}",
        m.strands.len(),
        m.n_ctrl,
        m.n_dof,
        m.constraints.len(),
        m.n_rows
    );
    for mi in &m.muscles {
        println!(
            "{}: a0 = {:.4}, tension = {:.2} gf, path = {:.2} mm, l_opt = {:.2} mm",
            mi.name,
            m.primary_activation[mi.name.index()],
            sim::units::GF.from_si(mi.primary_tension),
            mi.path.length() * 1e3,
            mi.l_opt * 1e3
        );
    }
    for s in &m.strands {
        println!(
            "  {:<24} n = {}, rest length {:.2} mm, mass {:.4} g",
            s.strand.name(),
            s.strand.n_ctrl(),
            s.strand.rest_length() * 1e3,
            s.strand.total_mass() * 1e3
        );
    }
    if std::env::var("ROWS").is_ok() {
        for (c, r) in m.constraints.iter().zip(&m.row_offset) {
            println!("row {r:>4} (KKT {:>4}): {}", r + m.n_dof, c.name);
        }
    }
    Ok(())
}
