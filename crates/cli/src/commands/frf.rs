//! `dashpot frf MODEL [--controller C] --input … --output … [--from HZ --to HZ
//! --points N] [--method direct|krylov|fast|both] [--tol T] [--compare]
//! [--csv F] [--json F]`: frequency
//! responses `H(jω) = H_out(jω) (K − ω²M + jωD)⁻¹ B_in` of the plant, or
//! of the closed loop `(Mt, Dt, Kt)` with a controller, between the chosen
//! physical channels, on a log grid (`dashpot_frequency::frf`,
//! `dashpot_frequency::krylov`, `dashpot_frequency::projected`).
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use dashpot_core::SecondOrderSystem;
use dashpot_fem::Mesh;
use dashpot_frequency::frf::{self, Frf, FrfComparison, FrfParams, Input, Output, Quantity};
use dashpot_frequency::krylov::{krylov_with_progress, KrylovFrf, KrylovParams, KrylovStatus};
use dashpot_frequency::projected::{
    expansion_point, ProjectedFrf, ProjectionInfo, ProjectionParams,
};
use dashpot_modal::ModalParams;
use serde_json::json;

use crate::given::shown;

/// Which method(s) compute the response.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// One sparse complex-symmetric LDLᵀ of P(jω) per frequency, with a per-point error estimate.
    Direct,
    /// Modal superposition with residual correction (second-order Galerkin projection).
    Fast,
    /// EXPERIMENTAL adaptive multipoint Krylov projection with a residual check (--tol).
    Krylov,
    /// Direct and fast, and the fast method's error against the direct one.
    Both,
}

/// Most frequencies of the grid, and most Krylov expansion points (as
/// `report --frf-points` and `tune --check-points`).
const MAX_POINTS: usize = 100_000;

/// Arguments of `dashpot frf`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
CHANNELS
  --input  NODE:DIR            unit force (moment) on a node's DOF, DIR = ux uy uz rx ry rz
  --input  actuator:J | LABEL  column J (0-based) of the controller's B, or its label
  --output NODE:DIR[:disp|vel|acc]  displacement (default), velocity or acceleration
  --output sensor:J | LABEL    row J (0-based) of s²Ha + sHv + Hd, or its label
  NODE is a node number of the model file, or the name of a node set that
  holds one node (`dashpot info` lists the sets). Repeat --input/--output for a
  matrix of responses; every output is computed for every input.

METHODS
  direct  P(jω) = K − ω²M + jωD factored per frequency (complex-symmetric
          LDLᵀ without pivoting on the AMD ordering; a frequency that fails
          its pivot or backward-error check is redone by a pivoting LU and
          counted). Backward stable; cost ∝ points. One refinement step
          per frequency estimates each point's relative error, and the
          summary line says where it exceeds 1e-3 (narrow resonances of an
          ill-conditioned model are determined to fewer digits).
  fast    the lowest --modes undamped modes of (K, M) (rigid-body modes
          included), plus the static residual vectors P(s0)⁻¹[B, Hᵀ] and, with
          a controller, its virtual DOFs: V; then (VᵀMV, VᵀDV, VᵀKV) is solved
          densely per frequency. One modal solve, then each point is nearly
          free. Accurate well below the highest kept mode: check with both.
  krylov  adaptive multipoint Krylov: at a few grid frequencies ω_i (the expansion
          points, one LDLᵀ each) X_i = P(jω_i)⁻¹B; Re/Im X_i span a real basis V
          (plus the geometric rigid-body motions of a free-floating model); the
          reduced system is solved at every grid point and its residual
          ‖P(jω)Vy − b‖/‖b‖ is computed; the worst frequency becomes the next
          point until every residual is ≤ --tol. Exact at the points; x̂ is the
          exact response to a load within --tol of the true one. Progress on
          stderr; the residuals go to --json. EXPERIMENTAL: on the bundled
          medium station it stops at the point cap without reaching --tol and
          is slower than direct (benches/results/frf.md); it warns when it
          stops uncertified. Use direct or fast for production numbers.
  both    direct and fast; prints max |H_fast − H_direct| / max |H_direct|.
  --compare (with krylov or fast) also runs direct and prints the error; with
          direct (the default method) there is nothing to compare and it is
          refused; both already prints the comparison.

EXAMPLES
  dashpot frf models/station_small.toml --input 101:uz --output 101:uz --output 205:uy:acc
  dashpot frf models/station_medium.toml --controller models/controllers/station.toml \\
      --input actuator:0 --output sensor:0 --from 0.02 --to 2 --points 300 --method both --csv h.csv")]
pub struct FrfArgs {
    /// The plant (.toml spec or .inp deck).
    pub model: PathBuf,
    /// Close the loop with this controller spec; the channels stay the plant's.
    #[arg(long, value_name = "CTRL.toml")]
    pub controller: Option<PathBuf>,
    /// An excitation: NODE:DIR (NODE a number or a one-node set such as lab_end), actuator:J, or an actuator label (repeatable).
    #[arg(long = "input", value_name = "CHANNEL", required = true)]
    pub inputs: Vec<String>,
    /// A response: NODE:DIR[:disp|vel|acc], sensor:J, or a sensor label (repeatable).
    #[arg(long = "output", value_name = "CHANNEL", required = true)]
    pub outputs: Vec<String>,
    /// Lowest frequency of the log grid (Hz).
    #[arg(long, value_name = "HZ", default_value_t = 0.01)]
    pub from: f64,
    /// Highest frequency of the log grid (Hz), at most 1e15.
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    pub to: f64,
    /// Number of frequencies, 1 to 100000 (1: --from alone).
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub points: usize,
    /// How to compute the response.
    #[arg(long, value_enum, default_value_t = Method::Direct)]
    pub method: Method,
    /// With --method fast or both: the undamped modes in the fast method's
    /// basis (rigid-body modes count).
    #[arg(long, value_name = "N", default_value_t = 40)]
    pub modes: usize,
    /// With --method krylov: stop when every relative residual ‖P(jω)x̂ − b‖/‖b‖ is at most this.
    #[arg(long, value_name = "T", default_value_t = 1e-6)]
    pub tol: f64,
    /// With --method krylov: cap on the number of expansion points (factorizations), 1 to
    /// 100000.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub max_points: usize,
    /// With --method fast or krylov: also run the direct method and print the
    /// approximate method's error against it (refused with direct, the
    /// reference itself; both compares already).
    #[arg(long)]
    pub compare: bool,
    /// Write the response as CSV: f, ω, then re/im/abs per method and channel pair.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the response and run information as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// The fast method's model and how it was built.
pub struct FastResult {
    pub frf: Frf,
    pub projection: ProjectionInfo,
    pub modal_seconds: f64,
    pub highest_mode_hz: f64,
    /// The basis holds every finite mode of `(K, M)` (a model with fewer
    /// DOF than `--modes`): the result is exact at every frequency, not
    /// only below the highest mode.
    pub all_modes: bool,
}

/// The fast FRF of `sys` on `params`: the `modes` lowest undamped modes
/// of `(K, M)`, residual vectors at `s₀` from the modal shift, and the
/// DOFs `keep_dofs` (a controller's virtual DOFs) as unit vectors.
pub fn fast_response(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    modes: usize,
    keep_dofs: Vec<usize>,
) -> anyhow::Result<FastResult> {
    let t = Instant::now();
    let modal = dashpot_modal::solve(&sys.K, &sys.M, &ModalParams::lowest(modes))
        .context("undamped modal solve for the fast FRF")?;
    let modal_seconds = t.elapsed().as_secs_f64();
    let vectors: Vec<&[f64]> = modal.modes.iter().map(|m| &m.vector[..]).collect();
    let first_flexible = modal
        .modes
        .iter()
        .find(|m| !m.rigid_body)
        .map_or(0.0, |m| m.omega_rad_s);
    let shift = modal.info.shifts.last().copied().unwrap_or(0.0);
    let model = ProjectedFrf::new(
        sys,
        &vectors,
        &params.inputs,
        &params.outputs,
        &ProjectionParams {
            expansion: expansion_point(shift, first_flexible),
            keep_dofs,
            ..Default::default()
        },
    )
    .context("building the projected (fast) model")?;
    let frf = model.response(&params.omegas)?;
    Ok(FastResult {
        frf,
        projection: model.info.clone(),
        modal_seconds,
        highest_mode_hz: modal.modes.last().map_or(0.0, |m| m.frequency_hz),
        all_modes: modal.modes.len() >= modal.info.rank_bound,
    })
}

/// The Krylov FRF of `sys` on `params` to relative residual `tol`, with
/// the rigid-body motions `rigid` (of the plant's first DOFs, padded with
/// zeros) that `K` annihilates as extra basis vectors; progress on stderr.
pub fn krylov_response(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    rigid: &[Vec<f64>],
    kp: &KrylovParams,
) -> anyhow::Result<KrylovFrf> {
    let n = sys.n();
    let norm_k = dashpot_frequency::pencil::max_column_norm(&sys.K).max(f64::MIN_POSITIVE);
    let extra: Vec<Vec<f64>> = rigid
        .iter()
        .map(|r| {
            let mut v = r.clone();
            v.resize(n, 0.0);
            v
        })
        .filter(|v| {
            // keep a motion only where K annihilates it (free-floating)
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let mut kv = vec![0.0; n];
            dashpot_core::sparse::sym_matvec(sys.K.as_ref(), v, &mut kv);
            let knorm = kv.iter().map(|x| x * x).sum::<f64>().sqrt();
            norm > 0.0 && knorm <= 1e-8 * norm_k * norm
        })
        .collect();
    let extra_refs: Vec<&[f64]> = extra.iter().map(|v| &v[..]).collect();
    krylov_with_progress(sys, params, &extra_refs, kp, |st| {
        tracing::info!(
            "frf: krylov {} points, basis r = {}, worst residual {:.3e} at {:.5} Hz{}",
            st.points,
            st.dimension,
            st.worst_residual,
            st.worst_omega / (2.0 * std::f64::consts::PI),
            if st.explicit > 0 {
                format!(" ({} checked explicitly)", st.explicit)
            } else {
                String::new()
            }
        );
    })
    .context("Krylov frequency response")
}

/// What the direct method's one-step refinement estimate says about the
/// accuracy of its points, in one line (also used by the report).
pub fn direct_accuracy_line(h: &Frf) -> String {
    const DIGITS3: f64 = 1e-3;
    let Some((k, worst)) = h.info.worst_error_estimate() else {
        return "direct: no finite refinement estimate (a response exactly zero at every frequency?)".into();
    };
    let f = h.omegas[k] / (2.0 * std::f64::consts::PI);
    let above = h
        .info
        .error_estimate
        .iter()
        .filter(|e| **e > DIGITS3)
        .count();
    if above == 0 {
        format!(
            "direct: estimated relative error (one refinement step) at most {worst:.1e} (at {f:.5} Hz)"
        )
    } else {
        format!(
            "direct: estimated relative error above {DIGITS3:.0e} at {above} of {} frequencies (worst {worst:.1e} at {f:.5} Hz): \
             there the response is determined to fewer than 3 digits in double precision (the model's own \
             rounding: the rigid-body floor at low frequency, resonances narrower than it, antiresonances)",
            h.omegas.len()
        )
    }
}

/// A node's DOF from `NODE:DIR` ([`crate::model::node_dof`]), its errors
/// prefixed with the flag.
fn node_dof(
    mesh: &Mesh,
    sys: &SecondOrderSystem,
    node: &str,
    dir: &str,
    what: &str,
) -> anyhow::Result<usize> {
    let (_, _, index) =
        crate::model::node_dof(mesh, sys, node, dir).with_context(|| what.to_string())?;
    Ok(index)
}

/// Channel `j` of `count` (numbered from 0), or what is wrong with it:
/// without `--controller` there are no channels at all.
fn channel_index(what: &str, kind: &str, j: usize, count: usize) -> anyhow::Result<usize> {
    match count {
        0 => bail!("{what}: the model has no {kind}s (they come with --controller)"),
        _ if j >= count => bail!(
            "{what}: {kind} {j} does not exist (the controller has {count}, numbered 0 to {})",
            count - 1
        ),
        _ => Ok(j),
    }
}

/// The channel labels a user can give, for an error message: `2
/// sensors: m.d, m.v` (the first 12), or that there are none. Only the
/// count was shown, and `simulate` writes the labels with `.` as `_`
/// (`m_d`), so the label to type could not be found.
fn labels_of<'a>(kind: &str, labels: impl ExactSizeIterator<Item = &'a str>) -> String {
    let count = labels.len();
    if count == 0 {
        return format!("the model has no {kind}s; they come with --controller");
    }
    let shown: Vec<&str> = labels.take(12).collect();
    format!(
        "{count} {kind}{}: {}{}",
        if count == 1 { "" } else { "s" },
        shown.join(", "),
        if count > shown.len() { ", …" } else { "" }
    )
}

fn parse_input(spec: &str, mesh: &Mesh, sys: &SecondOrderSystem) -> anyhow::Result<Input> {
    let what = format!("--input {spec}");
    let parts: Vec<&str> = spec.split(':').collect();
    match parts.as_slice() {
        ["actuator", j] => {
            let j: usize = j
                .parse()
                .with_context(|| format!("{what}: '{j}' is not an index"))?;
            Ok(Input::Actuator(channel_index(
                &what,
                "actuator",
                j,
                sys.p(),
            )?))
        }
        [node, dir] => Ok(Input::Dof(node_dof(mesh, sys, node, dir, &what)?)),
        [label] => match sys.actuators.iter().position(|a| a.label == *label) {
            Some(j) => Ok(Input::Actuator(j)),
            None => bail!(
                "{what}: no actuator is labelled '{label}' (write NODE:DIR for a unit force; {})",
                labels_of("actuator", sys.actuators.iter().map(|a| a.label.as_str()))
            ),
        },
        _ => bail!("{what}: expected NODE:DIR, actuator:J or an actuator label"),
    }
}

fn parse_output(spec: &str, mesh: &Mesh, sys: &SecondOrderSystem) -> anyhow::Result<Output> {
    let what = format!("--output {spec}");
    let parts: Vec<&str> = spec.split(':').collect();
    let quantity = |q: &str| -> anyhow::Result<Quantity> {
        match q {
            "disp" | "d" | "displacement" => Ok(Quantity::Displacement),
            "vel" | "v" | "velocity" => Ok(Quantity::Velocity),
            "acc" | "a" | "acceleration" => Ok(Quantity::Acceleration),
            _ => bail!("{what}: '{q}' is not a quantity (disp, vel, acc)"),
        }
    };
    match parts.as_slice() {
        ["sensor", j] => {
            let j: usize = j.parse().with_context(|| format!("{what}: '{j}' is not an index"))?;
            Ok(Output::Sensor(channel_index(&what, "sensor", j, sys.m())?))
        }
        [node, dir] => Ok(Output::Dof(
            node_dof(mesh, sys, node, dir, &what)?,
            Quantity::Displacement,
        )),
        [node, dir, q] => Ok(Output::Dof(node_dof(mesh, sys, node, dir, &what)?, quantity(q)?)),
        [label] => match sys.sensors.iter().position(|s| s.label == *label) {
            Some(j) => Ok(Output::Sensor(j)),
            None => bail!(
                "{what}: no sensor is labelled '{label}' (write NODE:DIR[:disp|vel|acc] for a DOF; {})",
                labels_of("sensor", sys.sensors.iter().map(|s| s.label.as_str()))
            ),
        },
        _ => bail!("{what}: expected NODE:DIR[:disp|vel|acc], sensor:J or a sensor label"),
    }
}

/// Refuses an option given on the command line that the chosen method
/// does not use (it was ignored silently: `--tol 1e-9` with the default
/// direct method looked like a tighter result); defaults are not options
/// given.
fn refuse_unused_options(args: &FrfArgs) -> anyhow::Result<()> {
    use crate::given::given;
    let name = args.method.to_possible_value().map_or_else(
        || format!("{:?}", args.method),
        |v| v.get_name().to_string(),
    );
    let chosen = if given("method") {
        format!("--method {name}")
    } else {
        format!("--method {name} (the default)")
    };
    let does = match args.method {
        Method::Direct => "factors P(jω) at each frequency: no tolerance, expansion points or modal basis",
        Method::Fast => "projects on a fixed basis of --modes modes and residual vectors: no tolerance or expansion points",
        Method::Both => "runs direct and fast: no tolerance or expansion points",
        Method::Krylov => "builds its basis from expansion points, not from modes",
    };
    let krylov = args.method == Method::Krylov;
    let modal = matches!(args.method, Method::Fast | Method::Both);
    for (id, flag, value, applies, used) in [
        (
            "tol",
            "--tol",
            shown("tol", args.tol),
            "--method krylov (its residual target)",
            krylov,
        ),
        (
            "max_points",
            "--max-points",
            shown("max_points", args.max_points),
            "--method krylov (its cap on expansion points)",
            krylov,
        ),
        (
            "modes",
            "--modes",
            shown("modes", args.modes),
            "--method fast and both (the modes in the basis)",
            modal,
        ),
    ] {
        if given(id) && !used {
            bail!("{flag} {value}: applies to {applies}; {chosen} {does}");
        }
    }
    Ok(())
}

/// Runs `dashpot frf`.
pub fn run(args: &FrfArgs) -> anyhow::Result<()> {
    crate::output::reads([Some(args.model.as_path()), args.controller.as_deref()]);
    crate::output::check_files([
        ("--csv", args.csv.as_deref()),
        ("--json", args.json.as_deref()),
    ])?;
    crate::output::check_format_opt("--csv", args.csv.as_deref(), "CSV", &["csv"])?;
    crate::output::check_format_opt("--json", args.json.as_deref(), "JSON", &["json"])?;
    // values quoted back as typed (`--tol 1e-3`, not `--tol 0.001`)
    let from = shown("from", args.from);
    // one frequency is --from alone (its help says so): --to, whose
    // default is 10 Hz, refused `--from 20 --points 1`
    let to = if args.points == 1 { args.from } else { args.to };
    if args.points == 1 {
        if !(args.from > 0.0 && args.from.is_finite()) {
            bail!("--from {from}: need 0 < from (Hz)");
        }
    } else if !(args.from > 0.0 && args.to > args.from && args.to.is_finite()) {
        bail!(
            "--from {from} --to {}: need 0 < from < to (Hz)",
            shown("to", args.to)
        );
    }
    // the grid's top (--from alone with one point), checked before the model
    // is read, by the option that set it
    if args.points == 1 {
        crate::hz::check_max("--from", &from, args.from)?;
    } else {
        crate::hz::check_max("--to", &shown("to", args.to), args.to)?;
    }
    if !(1..=MAX_POINTS).contains(&args.points) {
        bail!(
            "--points {}: must be 1 to {MAX_POINTS} (the direct method factors once per frequency)",
            shown("points", args.points)
        );
    }
    if args.modes == 0 {
        bail!("--modes must be at least 1");
    }
    if !(args.tol > 0.0 && args.tol < 1.0) {
        bail!("--tol {}: need 0 < tol < 1", shown("tol", args.tol));
    }
    if !(1..=MAX_POINTS).contains(&args.max_points) {
        bail!(
            "--max-points {}: must be 1 to {MAX_POINTS} (one factorization per expansion point)",
            shown("max_points", args.max_points)
        );
    }
    refuse_unused_options(args)?;
    if args.compare && args.method == Method::Direct {
        bail!(
            "--compare with --method direct: --compare checks an approximate method \
             (fast or krylov) against direct, and direct is the reference itself; \
             use --method fast --compare, --method krylov --compare or --method both"
        );
    }
    let t = Instant::now();
    let (mesh, plant) = crate::model::load_system(&args.model, None)?;
    plant
        .validate_structure()
        .with_context(|| format!("{}: invalid system", args.model.display()))?;
    let rigid: Vec<Vec<f64>> = if args.method == Method::Krylov {
        dashpot_fem::rigid::rigid_body_vectors(&mesh, &plant.dofs).into()
    } else {
        Vec::new()
    };
    let (plant, sys, keep_dofs) = match &args.controller {
        None => {
            let sys = plant.clone();
            (plant, sys, Vec::new())
        }
        Some(path) => {
            let (plant, _, closed) =
                crate::model::close_with_controller_file(&mesh, plant, path, &args.model)?;
            let closed = super::report::with_plant_channels(&closed, &plant);
            let keep: Vec<usize> = (plant.n()..closed.n()).collect();
            (plant, closed, keep)
        }
    };
    let inputs = args
        .inputs
        .iter()
        .map(|s| parse_input(s, &mesh, &plant))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let outputs = args
        .outputs
        .iter()
        .map(|s| parse_output(s, &mesh, &plant))
        .collect::<anyhow::Result<Vec<_>>>()?;
    drop(mesh);
    tracing::info!(
        "frf: {} DOF{}, {} inputs x {} outputs, {} frequencies {}–{} Hz; model in {:.2} s",
        sys.n(),
        if keep_dofs.is_empty() {
            ""
        } else {
            " (closed loop)"
        },
        inputs.len(),
        outputs.len(),
        args.points,
        args.from,
        to,
        t.elapsed().as_secs_f64()
    );
    let params = FrfParams {
        inputs,
        outputs,
        omegas: frf::log_grid_hz(args.from, to, args.points),
    };
    let direct = if matches!(args.method, Method::Direct | Method::Both) || args.compare {
        tracing::info!(
            "frf: direct, one LDLᵀ of P(jω) per frequency on {} threads…",
            rayon::current_num_threads()
        );
        let h = frf::direct_with_progress(
            &sys,
            &params,
            frf::DirectSolver::Ldlt,
            &direct_progress(params.omegas.len()),
        )
        .context("direct frequency response")?;
        tracing::info!(
            "frf: direct done in {:.2} s (nnz(L) = {}, {} frequencies redone by LU)",
            h.info.seconds,
            h.info.nnz_l,
            h.info.lu_fallbacks
        );
        Some(h)
    } else {
        None
    };
    let fast = if matches!(args.method, Method::Fast | Method::Both) {
        tracing::info!(
            "frf: fast, {} undamped modes + residual vectors…",
            args.modes
        );
        let f = fast_response(&sys, &params, args.modes, keep_dofs)?;
        tracing::info!(
            "frf: fast done: modal solve {:.2} s (highest mode {:.4} Hz), basis r = {}, projection {:.2} s",
            f.modal_seconds,
            f.highest_mode_hz,
            f.projection.dimension,
            f.projection.seconds
        );
        if to > f.highest_mode_hz && !f.all_modes {
            tracing::warn!(
                "frf: the grid reaches {} Hz, above the highest kept mode ({:.4} Hz): the fast result is not accurate there (raise --modes, or check with --method both)",
                to,
                f.highest_mode_hz
            );
        }
        Some(f)
    } else {
        None
    };
    let kry = if args.method == Method::Krylov {
        let kp = KrylovParams {
            tol: args.tol,
            max_points: args.max_points,
            ..Default::default()
        };
        let k = krylov_response(&sys, &params, &rigid, &kp)?;
        tracing::info!(
            "frf: krylov done in {:.2} s: {} expansion points, basis r = {}, max residual {:.3e} (tol {:e}; {} frequencies checked explicitly)",
            k.info.seconds,
            k.info.points.len(),
            k.info.dimension,
            k.info.max_residual,
            k.info.tol,
            k.info.explicit_checks
        );
        if k.info.status == KrylovStatus::PointLimit {
            tracing::warn!(
                "frf: krylov stopped at --max-points {} with max residual {:.3e} > --tol {}: the result is not certified to the tolerance",
                shown("max_points", args.max_points),
                k.info.max_residual,
                shown("tol", format_args!("{:e}", args.tol))
            );
        }
        Some(k)
    } else {
        None
    };
    let comparison = match (&direct, &fast) {
        (Some(d), Some(f)) => Some(frf::compare(&f.frf, d)?),
        _ => None,
    };
    let krylov_comparison = match (&direct, &kry) {
        (Some(d), Some(k)) => Some(frf::compare(&k.frf, d)?),
        _ => None,
    };
    print_summary(
        &args.inputs,
        &args.outputs,
        direct
            .as_ref()
            .or(fast.as_ref().map(|f| &f.frf))
            .or(kry.as_ref().map(|k| &k.frf)),
    );
    if let Some(h) = &direct {
        println!("{}", direct_accuracy_line(h));
    }
    if let Some(k) = &kry {
        println!(
            "krylov: {} expansion points, basis r = {}, max relative residual ‖P x − b‖/‖b‖ = {:.3e} (tol {:e}, {})",
            k.info.points.len(),
            k.info.dimension,
            k.info.max_residual,
            k.info.tol,
            match k.info.status {
                KrylovStatus::Converged => "certified",
                KrylovStatus::PointLimit => "NOT certified: point cap reached",
            }
        );
    }
    for (name, c) in [("fast", &comparison), ("krylov", &krylov_comparison)] {
        if let Some(c) = c {
            println!(
                "{name} vs direct: max |H_{name} − H_direct| / max |H_direct| = {:.3e}; worst pointwise relative error {:.3e} at {:.5} Hz",
                c.max_relative_to_peak,
                c.max_pointwise_relative,
                c.worst_omega / (2.0 * std::f64::consts::PI)
            );
        }
    }
    let labels = |specs: &[String]| specs.to_vec();
    let runs: Vec<(&str, &Frf)> = [
        ("direct", direct.as_ref()),
        ("fast", fast.as_ref().map(|f| &f.frf)),
        ("krylov", kry.as_ref().map(|k| &k.frf)),
    ]
    .into_iter()
    .filter_map(|(n, h)| h.map(|h| (n, h)))
    .collect();
    if let Some(path) = &args.csv {
        write_csv(path, &args.inputs, &args.outputs, &params.omegas, &runs)?;
    }
    if let Some(path) = &args.json {
        let mut doc = json!({
            "model": args.model.display().to_string(),
            "controller": args.controller.as_ref().map(|p| p.display().to_string()),
            "dof": sys.n(),
            "inputs": labels(&args.inputs),
            "outputs": labels(&args.outputs),
            "frequency_hz": params.omegas.iter().map(|w| w / (2.0 * std::f64::consts::PI)).collect::<Vec<_>>(),
        });
        for (name, h) in &runs {
            doc[name] = json!({
                "info": h.info,
                // [frequency][output][input] = [re, im]
                "values": (0..h.omegas.len()).map(|f| {
                    (0..h.outputs.len()).map(|o| {
                        (0..h.inputs.len()).map(|i| { let z = h.get(f, o, i); [z.re, z.im] }).collect::<Vec<_>>()
                    }).collect::<Vec<_>>()
                }).collect::<Vec<_>>(),
            });
        }
        if let Some(f) = &fast {
            doc["fast"]["projection"] = json!(f.projection);
            doc["fast"]["modal_seconds"] = json!(f.modal_seconds);
            doc["fast"]["highest_mode_hz"] = json!(f.highest_mode_hz);
        }
        if let Some(c) = &comparison {
            doc["fast_vs_direct"] = json!(c as &FrfComparison);
        }
        if let Some(k) = &kry {
            doc["krylov"]["krylov"] = json!(k.info);
            // [frequency][input] relative residuals, and whether explicit
            doc["krylov"]["residuals"] = json!((0..k.frf.omegas.len())
                .map(|f| (0..k.frf.inputs.len())
                    .map(|i| k.residual(f, i))
                    .collect::<Vec<_>>())
                .collect::<Vec<_>>());
            doc["krylov"]["explicit"] = json!(k.explicit);
        }
        if let Some(c) = &krylov_comparison {
            doc["krylov_vs_direct"] = json!(c as &FrfComparison);
        }
        dashpot_core::atomic::write_atomic(path, |w| {
            serde_json::to_writer_pretty(w, &doc).map_err(std::io::Error::other)
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

/// The progress of the direct method's `total` frequencies on stderr: a
/// bar on a terminal, otherwise a log line at every 10 % and at least
/// every 10 s (as `simulate` does for its steps).
fn direct_progress(total: usize) -> impl Fn(usize, usize) + Sync {
    let bar = crate::progress::bar(total, "frequencies");
    let tenths = Mutex::new(crate::progress::Tenths::new());
    move |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
            if done == total {
                b.finish_and_clear();
            }
            return;
        }
        let due = tenths
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .due(done, total, true);
        if let Some((el, eta)) = due {
            tracing::info!(
                "frf: direct {done}/{total} frequencies ({:.0} %), {el:.1} s elapsed, ~{eta:.0} s to go",
                100.0 * done as f64 / total.max(1) as f64
            );
        }
    }
}

/// Peak `|H|` and where, per channel pair.
fn print_summary(inputs: &[String], outputs: &[String], h: Option<&Frf>) {
    let Some(h) = h else { return };
    println!(
        "{:<28} {:<28} {:>14} {:>12}",
        "output", "input", "peak |H|", "at f [Hz]"
    );
    for (o, out) in outputs.iter().enumerate() {
        for (i, inp) in inputs.iter().enumerate() {
            let mag = h.magnitude(o, i);
            let (k, peak) =
                mag.iter().enumerate().fold(
                    (0, 0.0f64),
                    |(bk, bv), (k, v)| if *v > bv { (k, *v) } else { (bk, bv) },
                );
            println!(
                "{:<28} {:<28} {:>14.6e} {:>12.6}",
                out,
                inp,
                peak,
                h.omegas[k] / (2.0 * std::f64::consts::PI)
            );
        }
    }
}

fn write_csv(
    path: &Path,
    inputs: &[String],
    outputs: &[String],
    omegas: &[f64],
    runs: &[(&str, &Frf)],
) -> anyhow::Result<()> {
    let mut text = String::from("frequency_hz,omega_rad_s");
    for (name, _) in runs {
        for out in outputs {
            for inp in inputs {
                for part in ["re", "im", "abs"] {
                    let _ = write!(text, ",{name} {out} / {inp} {part}");
                }
            }
        }
    }
    text.push('\n');
    for (f, w) in omegas.iter().enumerate() {
        let _ = write!(text, "{:.12e},{:.12e}", w / (2.0 * std::f64::consts::PI), w);
        for (_, h) in runs {
            for o in 0..outputs.len() {
                for i in 0..inputs.len() {
                    let z = h.get(f, o, i);
                    let _ = write!(text, ",{:.12e},{:.12e},{:.12e}", z.re, z.im, z.norm());
                }
            }
        }
        text.push('\n');
    }
    dashpot_core::atomic::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
        .with_context(|| format!("{}: cannot write", path.display()))
}
