//! `dashpot export MODEL --format petsc|mtx -o DIR [--controller CTRL.toml]
//! [--mass consistent|lumped] [--index64]`: writes the assembled K, M, D
//! (and B) of `M x'' + D x' + K x = B u` (Eq. 1) — of the plant, or of the
//! closed loop `(Mt, Dt, Kt)` with a controller — for other tools: PETSc
//! binary matrices for SLEPc across MPI ranks, or Matrix Market for scipy.
//!
//! The SLEPc generalized eigenproblem `K φ = λ M φ` on the export:
//!
//! ```text
//! mpiexec -n 8 ./ex7 -f1 DIR/K.petsc -f2 DIR/M.petsc -eps_nev 20 \
//!     -st_type sinvert -eps_target -1e-3 -st_ksp_type preonly \
//!     -st_pc_type cholesky -st_pc_factor_mat_solver_type mumps
//! ```
use std::path::PathBuf;

use anyhow::bail;
use clap::{Args, ValueEnum};
use dashpot_core::SecondOrderSystem;
use dashpot_io::petsc::{IndexWidth, PetscOptions};

use super::generate::MassArg;

/// The file format of `dashpot export`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// PETSc binary matrices K.petsc, M.petsc, D.petsc (and B.petsc).
    Petsc,
    /// Matrix Market K.mtx, M.mtx, D.mtx, B.mtx (and Ha.mtx, Hv.mtx, Hd.mtx
    /// with a controller's sensors), dofs.csv and channels.csv.
    Mtx,
}

/// Arguments of `dashpot export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The model: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "petsc")]
    pub format: ExportFormat,
    /// Output directory (created if missing). The files are written beside
    /// it and moved in only when all are complete: a failure or Ctrl-C
    /// leaves DIR as it was.
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Export the closed loop (Mt, Dt, Kt) with this controller instead of the plant.
    #[arg(long, value_name = "CTRL.toml")]
    pub controller: Option<PathBuf>,
    /// Override the model's mass formulation.
    #[arg(long, value_enum)]
    pub mass: Option<MassArg>,
    /// PETSc files with 64-bit indices (a PETSc built --with-64-bit-indices);
    /// with --format petsc only.
    #[arg(long)]
    pub index64: bool,
}

/// Runs `dashpot export`.
pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    crate::output::check_dir("-o", &args.output)?;
    if args.index64 && args.format != ExportFormat::Petsc {
        bail!(
            "--index64 applies to --format petsc only (Matrix Market files carry no index width)"
        );
    }
    let t = std::time::Instant::now();
    let (mesh, plant) = crate::model::load_system(&args.model, args.mass.map(Into::into))?;
    let sys = match &args.controller {
        None => plant,
        Some(ctrl) => crate::model::close_with_controller_file(&mesh, plant, ctrl, &args.model)?.2,
    };
    drop(mesh);
    // the large station takes seconds to build and as many to write
    tracing::info!(
        "{} DOF built in {:.2} s; writing the {} files into {}",
        sys.n(),
        t.elapsed().as_secs_f64(),
        match args.format {
            ExportFormat::Petsc => "PETSc",
            ExportFormat::Mtx => "Matrix Market",
        },
        args.output.display()
    );
    let (n, nnz) = (sys.n(), sys.K.as_ref().row_idx().len());
    let t = std::time::Instant::now();
    let files = write_interruptibly(sys, args)?;
    tracing::info!("written in {:.2} s", t.elapsed().as_secs_f64());
    println!(
        "{n} DOF, nnz(K) = {nnz}: wrote {}",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Writes the export on a thread of its own while this one watches for
/// Ctrl-C, `kill` or a closed terminal (the writers have no stopping
/// point inside a file: the large station's `K` alone takes seconds). On
/// a signal the staging directory is removed, with every export's
/// commit held off ([`dashpot_io::stage::hold`]), so the target is left
/// as it was, and the command fails; `main` then ends the process by the
/// signal.
fn write_interruptibly(sys: SecondOrderSystem, args: &ExportArgs) -> anyhow::Result<Vec<PathBuf>> {
    let _catch = crate::signals::catch();
    let (dir, format, index64) = (args.output.clone(), args.format, args.index64);
    let writer = std::thread::spawn(move || match format {
        ExportFormat::Petsc => {
            let opts = PetscOptions {
                index_width: if index64 {
                    IndexWidth::I64
                } else {
                    IndexWidth::I32
                },
            };
            dashpot_io::petsc::write_system_dir(&sys, &dir, opts).map_err(anyhow::Error::from)
        }
        ExportFormat::Mtx => {
            dashpot_io::mtx::write_system_dir(&sys, &dir).map_err(anyhow::Error::from)
        }
    });
    while !writer.is_finished() {
        if let Some(sig) = crate::signals::received() {
            // held until the process ends: no export commits after this
            std::mem::forget(dashpot_io::stage::hold());
            let removed = dashpot_io::stage::remove_staging(&args.output);
            let what = match removed {
                Ok(()) => "nothing written".to_string(),
                Err(e) => format!(
                    "its staging folder {} could not be removed: {e}",
                    dashpot_core::atomic::temp_path(&args.output).display()
                ),
            };
            bail!(
                "export interrupted by signal {sig}: {what}; {} is as it was",
                args.output.display()
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    writer
        .join()
        .map_err(|_| anyhow::anyhow!("the export's writer thread panicked"))?
}
