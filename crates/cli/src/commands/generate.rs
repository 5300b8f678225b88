//! `dashpot generate MODEL -o OUT [--mass consistent|lumped]
//! [--flavour abaqus|calculix]`: builds a
//! model (a `.toml` generator spec or an `.inp` deck), assembles it (which
//! validates it) and writes it as an Abaqus/CalculiX deck (`OUT.inp`), a
//! VTK grid (`OUT.vtu`) or a directory of Matrix Market files (`OUT` with
//! no extension, or ending in `/`; an existing directory named `*.inp` or
//! `*.vtu` is an error). A deck is written for Abaqus (the
//! default, read back exactly by dashpot) or for CalculiX 2.20
//! (`--flavour calculix`: B32R beams, DASHPOTA, rotary inertia on
//! satellite masses; what it cannot carry is a warning; see
//! `dashpot_io::inp`). Every writer is atomic: a failed run
//! leaves nothing at OUT.
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use dashpot_fem::MassFormulation;
use dashpot_io::inp::{InpFlavour, InpWriteOptions};

/// Mass formulation of bars and beams.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum MassArg {
    Consistent,
    Lumped,
}

impl From<MassArg> for MassFormulation {
    fn from(m: MassArg) -> Self {
        match m {
            MassArg::Consistent => MassFormulation::Consistent,
            MassArg::Lumped => MassFormulation::Lumped,
        }
    }
}

/// Arguments of `dashpot generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The model: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// Output: FILE.inp (deck), FILE.vtu (VTK), or a directory (no
    /// extension or trailing '/') for K.mtx, M.mtx, D.mtx, B.mtx, dofs.csv,
    /// channels.csv.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Override the model's mass formulation.
    #[arg(long, value_enum)]
    pub mass: Option<MassArg>,
    /// Target tool of an .inp deck: abaqus (read back exactly by dashpot)
    /// or calculix (what CalculiX 2.20 runs; differences are printed as
    /// warnings).
    #[arg(long, value_enum, default_value = "abaqus")]
    pub flavour: FlavourArg,
    /// With --flavour calculix: B32R elements per frame element, at least 1 (one
    /// quadratic B32R is far stiffer than a Hermite frame in double
    /// curvature).
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub beam_divisions: usize,
}

/// Target tool of an `.inp` deck.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum FlavourArg {
    Abaqus,
    Calculix,
}

impl From<FlavourArg> for InpFlavour {
    fn from(f: FlavourArg) -> Self {
        match f {
            FlavourArg::Abaqus => InpFlavour::Abaqus,
            FlavourArg::Calculix => InpFlavour::Calculix,
        }
    }
}

/// What OUT asks for.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Format {
    Inp,
    Vtu,
    MtxDir,
}

fn format_of(out: &Path) -> anyhow::Result<Format> {
    let s = out.to_string_lossy();
    if s.ends_with('/') || s.ends_with(std::path::MAIN_SEPARATOR) {
        return Ok(Format::MtxDir);
    }
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    if out.is_dir() {
        // an existing directory takes the matrices, unless its name asks
        // for a file (writing .mtx files into `b.inp/` is not what was meant)
        return match ext.as_deref() {
            Some(e @ ("inp" | "vtu")) => bail!(
                "{}: is an existing directory, but the .{e} extension asks for a file; remove it or choose another name",
                out.display()
            ),
            _ => Ok(Format::MtxDir),
        };
    }
    match ext {
        None => Ok(Format::MtxDir),
        Some(e) if e == "inp" => Ok(Format::Inp),
        Some(e) if e == "vtu" => Ok(Format::Vtu),
        Some(e) => bail!(
            "{}: unknown output format '.{e}' (expected .inp, .vtu, or a directory for .mtx files)",
            out.display()
        ),
    }
}

/// Runs `dashpot generate`.
pub fn run(args: &GenerateArgs) -> anyhow::Result<()> {
    crate::output::reads([Some(args.model.as_path())]);
    let format = format_of(&args.output)?;
    if args.beam_divisions == 0 {
        bail!("--beam-divisions 0: a frame element needs at least 1 B32R element (default 4)");
    }
    if args.flavour != FlavourArg::Abaqus && format != Format::Inp {
        bail!(
            "{}: --flavour applies to an .inp deck only",
            args.output.display()
        );
    }
    // a deck or grid in a missing folder, or matrices into a file, fail
    // here, not after the model is generated and assembled
    if format == Format::MtxDir {
        crate::output::check_dir("-o", &args.output)?;
    } else {
        crate::output::check_file("-o", &args.output)?;
    }
    let (mesh, sys) = crate::model::load_system(&args.model, args.mass.map(Into::into))?;
    let out = &args.output;
    let what = match format {
        Format::Inp => {
            let opts = InpWriteOptions {
                flavour: args.flavour.into(),
                calculix_beam_divisions: args.beam_divisions,
                ..Default::default()
            };
            dashpot_io::inp::write_inp_file_with(&mesh, out, &opts)
                .with_context(|| format!("{}: export failed", out.display()))?;
            "deck"
        }
        Format::Vtu => {
            dashpot_io::vtu::write_vtu_file(&mesh, &[], out)
                .with_context(|| format!("{}: export failed", out.display()))?;
            "VTK grid"
        }
        Format::MtxDir => {
            dashpot_io::mtx::write_system_dir(&sys, out)
                .with_context(|| format!("{}: export failed", out.display()))?;
            "Matrix Market K, M, D, B"
        }
    };
    println!(
        "{}: {} nodes, {} elements, {} DOF -> {} ({what})",
        args.model.display(),
        mesh.nodes.len(),
        mesh.elements.len(),
        sys.n(),
        out.display()
    );
    Ok(())
}
