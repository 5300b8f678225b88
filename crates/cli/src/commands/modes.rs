//! `dashpot modes MODEL [--count N] [--min-freq HZ] [--max-freq HZ]
//! [--mass consistent|lumped] [--json FILE] [--vtu FILE]`: the lowest (or
//! a band of) natural modes `K φ = λ M φ` by block shift-invert Lanczos,
//! with the Sturm-count proof of completeness, rigid-body / mechanism
//! check, effective masses, and ParaView mode shapes.
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use dashpot_core::{Dof, DofMap};
use dashpot_modal::{
    ModalEvent, ModalParams, ModalResult, ParamField, Participation, Progress, RigidBodyCheck,
    DIRECTIONS,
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
    /// Lower band edge (Hz), at most 1e15.
    #[arg(long, value_name = "HZ")]
    pub min_freq: Option<f64>,
    /// Upper band edge (Hz), at most 1e15: every mode up to it.
    #[arg(long, value_name = "HZ")]
    pub max_freq: Option<f64>,
    /// Override the model's mass formulation.
    #[arg(long, value_enum)]
    pub mass: Option<MassArg>,
    /// Write the modes as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write mode shapes: FILE-001.vtu, FILE-002.vtu, … and FILE.pvd
    /// (FILE is a name prefix: for a folder `out`, give `out/mode`). A
    /// missing folder of FILE is made (after the solve); a path that
    /// cannot be written is refused before the solve.
    #[arg(long, value_name = "FILE")]
    pub vtu: Option<PathBuf>,
    /// Lanczos block size (undamped modes; not with --damped).
    #[arg(long, value_name = "B", default_value_t = ModalParams::default().block)]
    pub block: usize,
    /// Restart budget of the solver (default 100 per Lanczos run; 200 with
    /// --damped): a solve that has not converged within it fails, and
    /// writes no file.
    #[arg(long, value_name = "N")]
    pub max_restarts: Option<usize>,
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
    crate::output::reads([Some(args.model.as_path()), args.controller.as_deref()]);
    crate::output::check_file_opt("--json", args.json.as_deref())?;
    crate::output::check_format_opt("--json", args.json.as_deref(), "JSON", &["json"])?;
    if args.damped {
        if crate::given::given("block") {
            bail!(
                "--block {}: applies to the undamped Lanczos solver (its block size); --damped uses TOAR, one vector per step",
                args.block
            );
        }
        return super::damped::run(args);
    }
    let mut params = ModalParams {
        count: args.count.or(if args.max_freq.is_none() {
            Some(10)
        } else {
            None
        }),
        min_freq: args.min_freq,
        max_freq: args.max_freq,
        block: args.block,
        max_restarts: args
            .max_restarts
            .unwrap_or(ModalParams::default().max_restarts),
        ..Default::default()
    };
    check_request(args, &params)?;
    // an unwritable --vtu fails here, not after the solve
    let shapes = args.vtu.as_deref().map(ShapeOutput::check).transpose()?;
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
    params.progress = spinner.as_ref().map(spinner_progress);
    let solved = dashpot_modal::solve(&sys.K, &sys.M, &params);
    if let Some(b) = &spinner {
        b.finish_and_clear();
    }
    let result = solved.map_err(|e| {
        // the budget is the user's: say which option raises it
        let hint = matches!(e, dashpot_modal::ModalError::NoConvergence { .. })
            .then_some(" (raise --max-restarts)")
            .unwrap_or_default();
        anyhow::Error::new(e).context(format!(
            "{}: modal solve failed{hint}",
            args.model.display()
        ))
    })?;
    let rigid = dashpot_fem::rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let part = dashpot_modal::participation(&sys.M, &result.modes, &rigid);
    let check =
        dashpot_modal::rigid_body_check(&sys.K, &sys.M, &result, &rigid, params.rigid_tol, 12);
    print_table(&result, &part);
    report_mechanisms(
        &check,
        &sys.dofs,
        result.completeness.above_eigenvalue > 0.0,
    );
    // from here on Ctrl-C (or SIGTERM, SIGHUP) stops the writes between
    // two files (crate::signals). Every file goes to a temporary name
    // first (the shapes, the .pvd, the JSON) and only when all are
    // complete, with no signal caught, are they renamed into place: an
    // interrupted or failed run removes its temporaries and leaves the
    // files of an earlier run as they were (it used to replace them one by
    // one and then remove the replacements, losing the old set).
    let _catch = crate::signals::catch();
    let mut staged = Staged::default();
    let prepared = (|| {
        let mut shape_count = None;
        if let Some(out) = &shapes {
            out.stage(&mesh, &sys.dofs, &result, &mut staged)?;
            shape_count = Some(result.modes.len());
        }
        if let Some(path) = &args.json {
            write_json(&mut staged.files, path, &result, &part, &check, &sys.dofs)?;
        }
        if let Some(sig) = crate::signals::received() {
            bail!(
                "interrupted by signal {sig} before the output was complete: nothing written (the files of an earlier run are as they were)"
            );
        }
        Ok(shape_count)
    })();
    let shape_count = match prepared {
        Ok(n) => n,
        Err(e) => {
            staged.discard();
            return Err(e);
        }
    };
    staged.commit()?;
    if let (Some(out), Some(n)) = (&shapes, shape_count) {
        eprintln!(
            "wrote {n} mode shape(s) and {}",
            out.path.with_extension("pvd").display()
        );
        out.note_stale_shapes(&result);
    }
    Ok(())
}

/// The output of a run: its files under temporary names
/// ([`dashpot_core::atomic::Staged`]) and the folders made for them.
#[derive(Default)]
struct Staged {
    files: dashpot_core::atomic::Staged,
    /// Folders made, outermost first.
    made: Vec<PathBuf>,
}

impl Staged {
    /// Removes the temporaries and the folders made (innermost first;
    /// `remove_dir` leaves a folder someone filled).
    fn discard(self) {
        self.files.discard();
        for d in self.made.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }

    /// Renames every temporary into place (signals are not checked any
    /// more: the output is complete).
    fn commit(self) -> anyhow::Result<()> {
        self.files
            .commit()
            .map_err(|(path, e)| anyhow::anyhow!("{}: cannot write: {e}", path.display()))
    }
}

/// Refuses, by its option and before the model is read, a request the
/// modal solver would refuse after assembly ("MODEL: modal solve failed:
/// invalid modal request: count must be at least 1", as if the model were
/// at fault): the solver's own check, its field named as the option.
fn check_request(args: &ModesArgs, params: &ModalParams) -> anyhow::Result<()> {
    // values quoted back as typed (`--min-freq -1e-3`, not `-0.001`)
    let shown = |id: &str, v: Option<f64>| {
        crate::given::shown(id, v.map_or_else(String::new, |f| f.to_string()))
    };
    let (min, max) = (
        shown("min_freq", args.min_freq),
        shown("max_freq", args.max_freq),
    );
    let Err(e) = dashpot_modal::check_params(params) else {
        // finite and ordered: not above the frequencies K − ω²M resolves
        if let Some(f) = args.min_freq {
            crate::hz::check_max("--min-freq", &min, f)?;
        }
        if let Some(f) = args.max_freq {
            crate::hz::check_max("--max-freq", &max, f)?;
        }
        return Ok(());
    };
    let option = match e.field {
        ParamField::Count => format!(
            "--count {}",
            crate::given::shown("count", args.count.unwrap_or(0))
        ),
        ParamField::MinFreq => format!("--min-freq {min}"),
        ParamField::MaxFreq => format!("--max-freq {max}"),
        ParamField::Band => format!("--min-freq {min} --max-freq {max}"),
        ParamField::Block => format!("--block {}", crate::given::shown("block", args.block)),
        // no option sets the others: the solver's own words
        _ => bail!("invalid modal request: {e}"),
    };
    bail!("{option}: {}", e.reason)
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

/// Mechanisms (more zero modes than free rigid motions) as a warning; too
/// few zero modes as a note, unless `above_zero` (a band whose lower edge
/// lies above zero leaves the zero modes out by request).
fn report_mechanisms(check: &RigidBodyCheck, map: &DofMap, above_zero: bool) {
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
    } else if check.found < check.expected && !above_zero {
        eprintln!(
            "note: {} rigid-body motion(s) are free but only {} zero-frequency mode(s) were requested/found",
            check.expected, check.found
        );
    }
}

/// Writes the modal JSON to `path`'s temporary name in `staged`.
fn write_json(
    staged: &mut dashpot_core::atomic::Staged,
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
    staged
        .write(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &doc)?;
            std::io::Write::write_all(w, b"\n")
        })
        .with_context(|| format!("{}: cannot write JSON", path.display()))?;
    Ok(())
}

/// Where `--vtu FILE` writes: `FILE-001.vtu`, … beside `FILE.pvd`, in
/// FILE's folder, made if missing (`--vtu shapes/mode`, as the example
/// shows).
struct ShapeOutput {
    /// `--vtu` as given.
    path: PathBuf,
    stem: String,
    dir: PathBuf,
}

impl ShapeOutput {
    /// Refuses, before anything is computed or created, a path whose
    /// files cannot be written: a folder (the prefix goes inside one), no
    /// file name, a folder (or one of its
    /// ancestors) that is a file, a `.pvd` that is a folder, a folder in
    /// which no file can be created.
    fn check(path: &Path) -> anyhow::Result<ShapeOutput> {
        let flag = format!("--vtu {}", path.display());
        // a folder (existing, or written with a trailing separator) would
        // otherwise be taken as a name prefix: `--vtu out` writing
        // out-001.vtu, … and out.pvd beside the folder, not in it
        let trailing = path
            .as_os_str()
            .to_string_lossy()
            .ends_with(std::path::is_separator);
        if path.is_dir() || trailing {
            let inside = path.join("mode");
            bail!(
                "{flag}: is a folder; give a file name in it, e.g. --vtu {} (writes {}-001.vtu, … and {}.pvd)",
                inside.display(),
                inside.display(),
                inside.display()
            );
        }
        let Some(stem) = path
            .file_stem()
            .filter(|_| path.file_name().is_some())
            .map(|s| s.to_string_lossy().into_owned())
        else {
            bail!("{flag}: expected a file name (mode shapes go to FILE-001.vtu, … and FILE.pvd)");
        };
        let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
        // the nearest existing folder: the files' folder, or where it is made
        let mut existing = dir.as_path();
        while !existing.as_os_str().is_empty() && !existing.exists() {
            existing = existing.parent().unwrap_or(Path::new(""));
        }
        let shown = if existing.as_os_str().is_empty() {
            Path::new(".")
        } else {
            existing
        };
        if !shown.is_dir() {
            bail!(
                "{flag}: {} is not a folder, so the mode shapes cannot be written below it",
                shown.display()
            );
        }
        let pvd = path.with_extension("pvd");
        if pvd.is_dir() {
            bail!(
                "{flag}: {} is a folder, not the collection file to write",
                pvd.display()
            );
        }
        // a folder that takes no new file (read-only, no permission)
        let probe = dashpot_core::atomic::temp_path(&shown.join(format!("{stem}.pvd")));
        std::fs::File::create(&probe)
            .with_context(|| format!("{flag}: cannot create files in {}", shown.display()))?;
        let _ = std::fs::remove_file(&probe);
        Ok(ShapeOutput {
            path: path.to_path_buf(),
            stem,
            dir,
        })
    }

    /// Makes the missing folders and writes the shapes and the `.pvd`
    /// under temporary names, recorded in `staged` (the caller renames
    /// them into place, or removes them and the folders made).
    fn stage(
        &self,
        mesh: &dashpot_fem::Mesh,
        map: &DofMap,
        r: &ModalResult,
        staged: &mut Staged,
    ) -> anyhow::Result<()> {
        let missing: Vec<&Path> = self
            .dir
            .ancestors()
            .take_while(|d| !d.as_os_str().is_empty() && !d.exists())
            .collect();
        for d in missing.into_iter().rev() {
            std::fs::create_dir(d).with_context(|| {
                format!(
                    "--vtu {}: cannot create the folder {}",
                    self.path.display(),
                    d.display()
                )
            })?;
            staged.made.push(d.to_path_buf());
        }
        let mut entries = Vec::with_capacity(r.modes.len());
        for m in &r.modes {
            self.interrupted(entries.len(), r.modes.len())?;
            let file = self.dir.join(format!("{}-{:03}.vtu", self.stem, m.index));
            let fields = [(
                "mode_shape",
                dashpot_io::vtu::nodal_field(mesh, map, &m.vector),
            )];
            dashpot_io::vtu::check_point_fields(mesh, &fields, &file)?;
            staged
                .files
                .write(&file, |w| dashpot_io::vtu::write_vtu(w, mesh, &fields))
                .with_context(|| format!("{}: cannot write a mode shape", file.display()))?;
            entries.push((m.index as f64, file));
        }
        self.interrupted(entries.len(), r.modes.len())?;
        // the collection names the final files (relative to its folder,
        // which its temporary shares)
        let pvd = self.path.with_extension("pvd");
        staged
            .files
            .write(&pvd, |w| dashpot_io::vtu::write_pvd(w, &entries, &pvd))
            .with_context(|| {
                format!("{}: cannot write the mode-shape collection", pvd.display())
            })?;
        Ok(())
    }

    /// Warns about the shapes of an earlier run with this prefix that the
    /// new set did not replace (`PREFIX-NNN.vtu` of modes it does not
    /// hold): the `.pvd` names only the new ones, but a folder opened in
    /// ParaView shows them all. They are left as they are (the user's
    /// files; removing them is not what `--vtu` asks for).
    fn note_stale_shapes(&self, r: &ModalResult) {
        let dir = if self.dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            self.dir.as_path()
        };
        let ours: std::collections::HashSet<String> = r
            .modes
            .iter()
            .map(|m| format!("{}-{:03}.vtu", self.stem, m.index))
            .collect();
        let prefix = format!("{}-", self.stem);
        let mut stale: Vec<String> = std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|name| {
                name.strip_prefix(&prefix)
                    .and_then(|rest| rest.strip_suffix(".vtu"))
                    .is_some_and(|k| k.len() >= 3 && k.bytes().all(|b| b.is_ascii_digit()))
                    && !ours.contains(name)
            })
            .collect();
        if stale.is_empty() {
            return;
        }
        stale.sort();
        let shown = match stale.len() {
            1..=3 => stale.join(", "),
            _ => format!("{}, … {}", stale[..2].join(", "), stale[stale.len() - 1]),
        };
        tracing::warn!(
            "{} mode shape(s) of an earlier run remain in {} ({shown}): {} lists only this run's {}; remove them or use another prefix",
            stale.len(),
            dir.display(),
            self.path.with_extension("pvd").display(),
            r.modes.len()
        );
    }

    /// The error that stops the writes once a signal was caught, after
    /// `done` of `total` shapes.
    fn interrupted(&self, done: usize, total: usize) -> anyhow::Result<()> {
        match crate::signals::received() {
            Some(sig) => bail!(
                "--vtu {}: interrupted by signal {sig} after {done} of {total} mode shapes: nothing written (the shapes written so far and the folders made are removed; the files of an earlier run are as they were)",
                self.path.display()
            ),
            None => Ok(()),
        }
    }
}
