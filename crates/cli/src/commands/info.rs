//! `dashpot info MODEL [--mass consistent|lumped] [--json FILE]`: nodes,
//! elements by kind, DOF, nnz, total mass, centre of mass, supports and
//! the time the assembly took.
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::generate::MassArg;

/// Arguments of `dashpot info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The model: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// Override the model's mass formulation.
    #[arg(long, value_enum)]
    pub mass: Option<MassArg>,
    /// Also write the summary as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Runs `dashpot info`.
pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    crate::output::reads([Some(args.model.as_path())]);
    crate::output::check_file_opt("--json", args.json.as_deref())?;
    let t0 = Instant::now();
    let mut mesh = crate::model::load_mesh(&args.model)?;
    if let Some(m) = args.mass {
        mesh.mass = m.into();
    }
    let t_read = t0.elapsed();
    let sys = dashpot_fem::assembly::assemble(&mesh)
        .with_context(|| format!("{}: assembly failed", args.model.display()))?;
    let t_assemble = t0.elapsed() - t_read;
    let summary = dashpot_fem::summary::ModelSummary::of(&mesh, &sys);
    println!("model            {}", args.model.display());
    print!("{summary}");
    println!(
        "time             read/generate {:.3} s, assemble {:.3} s",
        t_read.as_secs_f64(),
        t_assemble.as_secs_f64()
    );
    if let Some(path) = &args.json {
        let value = json!({
            "model": args.model.display().to_string(),
            "summary": summary,
            "read_seconds": t_read.as_secs_f64(),
            "assemble_seconds": t_assemble.as_secs_f64(),
        });
        let text = serde_json::to_string_pretty(&value)?;
        dashpot_core::atomic::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}
