//! `dashpot modes MODEL [--count N] [--min-freq HZ] [--max-freq HZ]
//! [--mass consistent|lumped] [--json FILE] [--vtu FILE]`: the lowest (or
//! a band of) natural modes `K φ = λ M φ` by block shift-invert Lanczos,
//! with the Sturm-count proof of completeness, rigid-body / mechanism
//! check, effective masses, and ParaView mode shapes.
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use dashpot_core::{Dof, DofMap};
use dashpot_modal::{
    ModalEvent, ModalParams, ModalResult, Participation, Progress, RigidBodyCheck, DIRECTIONS,
};
use serde_json::json;

use super::generate::MassArg;

/// Arguments of `dashpot modes` (a plain struct: other analyses extend it).
#[derive(Debug, Args)]
#[command(after_long_help = "\
OUTPUT
  A table per mode: f [Hz], ω [rad/s], generalised mass (1: the vectors are
  M-normalised), effective mass % in Tx Ty Tz Rx Ry Rz and their cumulative
  sums; rigid-body modes (zero to the model's rounding) are flagged, and more
  of them than a free body has is reported as a mechanism with its nodes.
  The completeness line `found k of k eigenvalues below λ` is a proof: the
  Sturm count (inertia of LDLᵀ(K − λM)) says how many eigenvalues lie below λ,
  and the solver keeps searching until it has found all of them.

METHOD
  Block shift-invert Lanczos on one sparse LDLᵀ of K − σM, σ placed below the
  spectrum from Sturm counts (negative for a free-floating model), spectrum
  slicing for long requests and bands. On a model of at most 2,000 DOF a
  request for at least half of its modes is solved as a dense pencil instead,
  with the same Sturm-count proof.

EXAMPLES
  dashpot modes models/station_small.toml --count 20
  dashpot modes models/station_medium.toml --max-freq 0.5 --json modes.json --vtu shapes/mode
  dashpot modes models/station_small.toml --controller models/controllers/station.toml --damped")]
pub struct ModesArgs {
    /// The model: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// The N lowest modes, rigid-body modes included (default 10 when no
    /// band is given). A cluster of equal eigenvalues at N is returned whole.
    #[arg(long, value_name = "N")]
    pub count: Option<usize>,
    /// Lower band edge (Hz).
    #[arg(long, value_name = "HZ")]
    pub min_freq: Option<f64>,
    /// Upper band edge (Hz): every mode up to it.
    #[arg(long, value_name = "HZ")]
    pub max_freq: Option<f64>,
    /// Override the model's mass formulation.
    #[arg(long, value_enum)]
    pub mass: Option<MassArg>,
    /// Write the modes as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write mode shapes: FILE-001.vtu, FILE-002.vtu, … and FILE.pvd.
    #[arg(long, value_name = "FILE")]
    pub vtu: Option<PathBuf>,
    /// Lanczos block size.
    #[arg(long, value_name = "B", default_value_t = ModalParams::default().block)]
    pub block: usize,
    /// Close the loop with this controller spec (needs --damped).
    #[arg(long, value_name = "CTRL.toml", requires = "damped")]
    pub controller: Option<PathBuf>,
    /// Damped modes (λ²M + λD + K) φ = 0 instead (TOAR shift-invert in
    /// second-order form): adds "real", "imag", "damping_ratio" per mode.
    #[arg(long)]
    pub damped: bool,
}

/// Runs `dashpot modes`.
pub fn run(args: &ModesArgs) -> anyhow::Result<()> {
    if args.damped {
        return super::damped::run(args);
    }
    let (mesh, sys) = crate::model::load_system(&args.model, args.mass.map(Into::into))?;
    sys.validate_structure()
        .with_context(|| format!("{}: invalid system", args.model.display()))?;
    // a spinner on a terminal (not with -q); log lines otherwise
    let spinner = (std::io::stderr().is_terminal() && tracing::enabled!(tracing::Level::WARN))
        .then(|| {
            let b = indicatif::ProgressBar::new_spinner();
            b.set_style(
                indicatif::ProgressStyle::with_template("{spinner} {elapsed:>4} {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
            );
            b.enable_steady_tick(std::time::Duration::from_millis(120));
            b
        });
    let params = ModalParams {
        count: args.count.or(if args.max_freq.is_none() {
            Some(10)
        } else {
            None
        }),
        min_freq: args.min_freq,
        max_freq: args.max_freq,
        block: args.block,
        progress: spinner.as_ref().map(spinner_progress),
        ..Default::default()
    };
    let solved = dashpot_modal::solve(&sys.K, &sys.M, &params);
    if let Some(b) = &spinner {
        b.finish_and_clear();
    }
    let result = solved.with_context(|| format!("{}: modal solve failed", args.model.display()))?;
    let rigid = dashpot_fem::rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let part = dashpot_modal::participation(&sys.M, &result.modes, &rigid);
    let check =
        dashpot_modal::rigid_body_check(&sys.K, &sys.M, &result, &rigid, params.rigid_tol, 12);
    print_table(&result, &part);
    report_mechanisms(&check, &sys.dofs);
    if let Some(path) = &args.json {
        write_json(path, &result, &part, &check, &sys.dofs)?;
    }
    if let Some(path) = &args.vtu {
        write_shapes(path, &mesh, &sys.dofs, &result)?;
    }
    Ok(())
}

/// Spinner updates from the solver's events: milestones are printed
/// above the spinner, Lanczos cycles only change its message.
fn spinner_progress(bar: &indicatif::ProgressBar) -> Progress {
    let bar = bar.clone();
    Progress::new(move |e| {
        match e {
        ModalEvent::Iteration {
            sigma,
            basis,
            converged,
            wanted,
            worst_residual,
            ..
        } => bar.set_message(format!(
            "Lanczos σ={sigma:.2e} basis {basis}: {converged}/{wanted} converged, residual {worst_residual:.0e}"
        )),
        ModalEvent::Ordering { dof } => bar.set_message(format!("{dof} DOF: ordering")),
        ModalEvent::Done { .. } => {}
        other => {
            bar.println(format!("modal: {other}"));
            bar.set_message(match other {
                ModalEvent::Factored { .. } | ModalEvent::Reshift { .. } => "Lanczos".to_string(),
                _ => "factoring".to_string(),
            });
        }
    }
    })
}

fn print_table(r: &ModalResult, part: &Participation) {
    println!(
        "{:>5} {:>14} {:>14} {:>10}  {:^41}  {:^41}",
        "mode", "f [Hz]", "ω [rad/s]", "gen. mass", "effective mass %", "cumulative %"
    );
    let dirs: String = DIRECTIONS.iter().map(|d| format!("{d:>7}")).collect();
    println!("{:>5} {:>14} {:>14} {:>10}  {dirs}  {dirs}", "", "", "", "");
    for (i, m) in r.modes.iter().enumerate() {
        let f: String = part.fractions[i]
            .iter()
            .map(|x| format!("{:>7.2}", 100.0 * x))
            .collect();
        let c: String = part.cumulative[i]
            .iter()
            .map(|x| format!("{:>7.2}", 100.0 * x))
            .collect();
        println!(
            "{:>5} {:>14.6} {:>14.6} {:>10.4}  {f}  {c}{}",
            m.index,
            m.frequency_hz,
            m.omega_rad_s,
            m.generalized_mass,
            if m.rigid_body { "  rigid body" } else { "" }
        );
    }
    println!(
        "rigid-body modes: {}; completeness: found {} of {} eigenvalues below λ = {:.6e}",
        r.rigid_body_modes,
        r.completeness.found,
        r.completeness.expected,
        r.completeness.below_eigenvalue
    );
    let i = &r.info;
    println!(
        "{} DOF, nnz(L) = {}, {} factorizations, {} solves ({} blocks), {} restarts; time {:.2} s (ordering {:.2}, factorization {:.2}, solves {:.2}, orthogonalization {:.2})",
        i.dof,
        i.nnz_l,
        i.factorizations,
        i.solves,
        i.block_solves,
        i.restarts,
        i.time.total,
        i.time.ordering,
        i.time.factorization,
        i.time.solves,
        i.time.orthogonalization
    );
    if i.dense {
        println!(
            "solved as a dense pencil (at least half of a small model's spectrum requested; its time is under orthogonalization), proven by the same Sturm count"
        );
    }
    if let Some(c) = &i.conditioning {
        println!(
            "zero-mode rounding floor {:.3e} (largest zero eigenvalue {:.3e}); first flexible eigenvalue {:.6e}: ratio {:.3e}{}",
            c.rounding_floor,
            c.largest_zero_eigenvalue,
            c.first_flexible_eigenvalue,
            c.ratio,
            if c.ill_conditioned {
                "  ILL-CONDITIONED (rigid-body and flexible modes are not separable)"
            } else {
                ""
            }
        );
    }
}

/// Groups the listed DOFs of a mechanism by node: `node 12 (ux, uy)`.
fn describe(dofs: &[(usize, f64)], map: &DofMap) -> String {
    let mut nodes: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut order = Vec::new();
    for &(i, _) in dofs {
        let (key, dir) = match map.dof(i) {
            Dof::Node { node, dir } => (format!("node {node}"), dir.to_string()),
            Dof::Internal { label } => (label.clone(), String::new()),
        };
        if !nodes.contains_key(&key) {
            order.push(key.clone());
        }
        nodes.entry(key).or_default().push(dir);
    }
    order
        .iter()
        .map(|k| {
            let d: Vec<&String> = nodes[k].iter().filter(|s| !s.is_empty()).collect();
            if d.is_empty() {
                k.clone()
            } else {
                format!(
                    "{k} ({})",
                    d.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
                )
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn report_mechanisms(check: &RigidBodyCheck, map: &DofMap) {
    if check.found > check.expected {
        eprintln!(
            "warning: mechanism: {} zero-frequency mode(s) but the supports leave only {} rigid-body motion(s) free",
            check.found, check.expected
        );
        for (k, m) in check.mechanisms.iter().enumerate() {
            eprintln!(
                "  mechanism {}: largest motion at {}",
                k + 1,
                describe(&m.dofs, map)
            );
        }
    } else if check.found < check.expected {
        eprintln!(
            "note: {} rigid-body motion(s) are free but only {} zero-frequency mode(s) were requested/found",
            check.expected, check.found
        );
    }
}

fn write_json(
    path: &Path,
    r: &ModalResult,
    part: &Participation,
    check: &RigidBodyCheck,
    map: &DofMap,
) -> anyhow::Result<()> {
    let modes: Vec<_> = r
        .modes
        .iter()
        .zip(&part.fractions)
        .map(|(m, f)| {
            json!({
                "index": m.index,
                "eigenvalue": m.eigenvalue,
                "omega_rad_s": m.omega_rad_s,
                "frequency_hz": m.frequency_hz,
                "rigid_body": m.rigid_body,
                "generalized_mass": m.generalized_mass,
                "residual": m.residual,
                "effective_mass_fraction": f,
            })
        })
        .collect();
    let mechanisms: Vec<_> = check
        .mechanisms
        .iter()
        .map(|m| {
            json!({
                "dofs": m.dofs.iter().map(|&(i, a)| json!({"dof": map.label(i), "amplitude": a})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let doc = json!({
        "dof": r.info.dof,
        "rigid_body_modes": r.rigid_body_modes,
        "modes": modes,
        "completeness": {
            "below_eigenvalue": r.completeness.below_eigenvalue,
            "expected": r.completeness.expected,
            "found": r.completeness.found,
        },
        "info": {
            "above_eigenvalue": r.completeness.above_eigenvalue,
            "solver": &r.info,
            "participation_factors": &part.factors,
            "cumulative_effective_mass_fraction": &part.cumulative,
            "total_mass": &part.total,
            "rigid_body_expected": check.expected,
            "mechanisms": mechanisms,
        },
    });
    dashpot_core::atomic::write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &doc)?;
        std::io::Write::write_all(w, b"\n")
    })
    .with_context(|| format!("{}: cannot write JSON", path.display()))?;
    Ok(())
}

/// `out.vtu` → `out-001.vtu`, … (beside it) and `out.pvd`.
fn write_shapes(
    path: &Path,
    mesh: &dashpot_fem::Mesh,
    map: &DofMap,
    r: &ModalResult,
) -> anyhow::Result<()> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "modes".into());
    let dir = path.parent().unwrap_or(Path::new(""));
    if !dir.as_os_str().is_empty() {
        // `--vtu shapes/mode`: the folder is made, as the example shows
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    let mut entries = Vec::with_capacity(r.modes.len());
    for m in &r.modes {
        let file = dir.join(format!("{stem}-{:03}.vtu", m.index));
        let field = dashpot_io::vtu::nodal_field(mesh, map, &m.vector);
        dashpot_io::vtu::write_vtu_file(mesh, &[("mode_shape", field)], &file)
            .context("cannot write a mode shape")?;
        entries.push((m.index as f64, file));
    }
    let pvd = path.with_extension("pvd");
    dashpot_io::vtu::write_pvd_file(&entries, &pvd)
        .context("cannot write the mode-shape collection")?;
    eprintln!(
        "wrote {} mode shape(s) and {}",
        entries.len(),
        pvd.display()
    );
    Ok(())
}
