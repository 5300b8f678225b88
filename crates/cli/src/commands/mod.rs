//! One module per verb. Each owns a clap `Args` struct and a `run`.
use clap::{Args, Parser, Subcommand};

pub mod batch;
pub mod certify;
pub mod damped;
pub mod export;
pub mod frf;
pub mod generate;
pub mod info;
pub mod modes;
pub mod report;
pub mod simulate;
pub mod tune;

/// dashpot — sparse second-order structural dynamics and virtual passive
/// control.
///
/// Models are given as a generator spec (`.toml`, see `models/`) or an
/// Abaqus/CalculiX input deck (`.inp`). Every command that takes MODEL
/// accepts either.
#[derive(Debug, Parser)]
#[command(name = "dashpot", version, propagate_version = true, after_long_help = ENVIRONMENT)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalArgs,
    #[command(subcommand)]
    pub command: Command,
}

/// The environment variables dashpot reads (`dashpot --help`).
const ENVIRONMENT: &str = "\
Environment:
  DASHPOT_LOG        Log filter in tracing's EnvFilter syntax (e.g. `dashpot=debug,warn`);
                     replaces the level -v and -q choose
  DASHPOT_MEMORY_GB  The memory, in GB, dashpot may count on (default: the kernel's
                     MemAvailable, or less under a cgroup limit such as a container's or a
                     Slurm job's). A model whose measured need (bytes per DOF of the command)
                     exceeds it gets a warning before it is assembled; the run goes on
  NO_COLOR           No colour codes in log lines (they are only written to a terminal)";

/// Options every command takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// More log output on stderr. The dashpot crates' info lines show by
    /// default; -v adds their debug lines (per-restart Lanczos residuals,
    /// each Sturm count, batch's line per case), -vv debug lines of every
    /// crate, -vvv trace.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors on stderr (no progress bars).
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// Worker threads, 1 to 256 (default: all cores). More threads than
    /// cores only slows these compute-bound runs down.
    #[arg(long, global = true, value_name = "N",
          value_parser = clap::value_parser!(u16).range(1..=256))]
    pub threads: Option<u16>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Parameter study: sweep generated models and controllers, run analyses per case (parallel, resumable, shardable).
    Batch(batch::BatchArgs),
    /// Close the loop of a virtual passive controller and certify its stability.
    Certify(certify::CertifyArgs),
    /// Write K, M, D (and B) as PETSc binary matrices (for SLEPc) or Matrix Market.
    Export(export::ExportArgs),
    /// Frequency response H(jω) between chosen inputs and outputs, direct (sparse LDLᵀ per frequency) or fast (modes + residual vectors).
    Frf(frf::FrfArgs),
    /// Build a model and write it as .inp, .vtu or a directory of .mtx files.
    Generate(generate::GenerateArgs),
    /// Nodes, elements, DOF, nnz, mass, centre of mass, supports of a model.
    Info(info::InfoArgs),
    /// Natural modes K φ = λ M φ with a Sturm-count proof of completeness.
    Modes(modes::ModesArgs),
    /// The modal stability report (HTML): certificate, open/closed-loop modes, poles, FRFs, mode shapes. No arguments: the bundled medium station.
    Report(report::ReportArgs),
    /// Time integration (Newmark, HHT, generalised-α, central difference) with MCAP/CSV output.
    Simulate(simulate::SimulateArgs),
    /// Tune a virtual vibration absorber (mc, kc, dc) on a DOF to minimise the peak |X/F| over a band (Example 1, Case 3).
    Tune(tune::TuneArgs),
}

/// Runs one command.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    use crate::memory::{set_need, Need};
    set_need(match &command {
        Command::Batch(_) => Need::unmeasured("batch"),
        Command::Certify(_) => Need::CERTIFY,
        Command::Export(_) => Need::unmeasured("export"),
        Command::Frf(_) => Need::unmeasured("frf"),
        Command::Generate(_) => Need::unmeasured("generate"),
        Command::Info(_) => Need::INFO,
        Command::Modes(a) if a.damped => Need::DAMPED,
        Command::Modes(_) => Need::MODES,
        Command::Report(_) => Need::unmeasured("report"),
        Command::Simulate(_) => Need::SIMULATE,
        Command::Tune(_) => Need::unmeasured("tune"),
    });
    match command {
        Command::Batch(a) => batch::run(&a),
        Command::Certify(a) => certify::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Frf(a) => frf::run(&a),
        Command::Generate(a) => generate::run(&a),
        Command::Info(a) => info::run(&a),
        Command::Modes(a) => modes::run(&a),
        Command::Report(a) => report::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::Tune(a) => tune::run(&a),
    }
}
