//! `dashpot simulate MODEL [--controller CTRL.toml] --scenario SCEN.toml
//! -o run.mcap [--csv DIR]`: time integration of the plant or the closed
//! loop (assembled, or the controller in digital form) with the loads,
//! initial conditions and outputs of a scenario file (see
//! `models/scenarios/`). Writes an MCAP file for Foxglove (JSON channels,
//! `foxglove.SceneUpdate` drawing) and optionally the same histories as
//! CSV; prints the run summary and the energy balance.
use std::collections::BTreeMap;
use std::ops::{ControlFlow, Range};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use clap::Args;
use dashpot_core::{sparse, Direction, SecondOrderSystem, SparseMat};
use dashpot_fem::Mesh;
use dashpot_integrate::output::{CsvRecorder, McapRecorder};
use dashpot_integrate::run::Stepper;
use dashpot_integrate::{
    modes, ActuatorLoad, DampingPart, DigitalLoop, IntegrateError, Integrator, LoadCase, NodalLoad,
    OutputGroup, Params, Recorder, SceneGeometry, Scheme, TimeFunction,
};
use serde::Deserialize;
use toml::Spanned;

/// Arguments of `dashpot simulate`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
SCENARIO
  The scenario file (models/scenarios/) sets the scheme (Newmark, HHT-α,
  generalised-α, central difference), dt, the duration, the load cases
  (loads, initial conditions) and the node sets recorded. Each case is
  integrated in second-order form, with the controller in the loop when
  --controller is given, and its energy audit is printed: kinetic, strain,
  dissipated and input energy and the balance error (a check of the run).
  The MCAP file opens in Foxglove (plots, and the deformed structure in 3D).

OUTPUT (SI units: s, m, rad, N, J)
  stdout   per case the energy at the end: kinetic, strain, dissipated (the
           damping's work; with --controller the controller's share in
           parentheses), numerical (the scheme's algorithmic dissipation,
           and in digital form the energy the sample-and-hold exchanges),
           input (work of the loads; in digital form also of the
           actuators), balance error (round-off size: a check of the run).
  -o       MCAP, one topic per group: /nodes (ux, uy, uz of the recorded
           nodes, m), /sensors, /actuators (N), /controller (controller
           DOFs), /energy (J), /scene (the deformed structure, scaled by
           scene_scale); with several cases /<case>/nodes, … .
  --csv    the same histories as DIR/nodes.csv, DIR/energy.csv, … (with
           several cases DIR/<case>_nodes.csv, …): a column t, then one per
           label; the case and label names with other characters than
           letters, digits and _ written with _ (sensor m.d: column m_d).
  A run that fails or is interrupted (Ctrl-C, SIGTERM) leaves none of these
  files, nor the folders it made.

EXAMPLES
  dashpot simulate models/station_small.toml --controller models/controllers/station.toml \\
      --scenario models/scenarios/station_wing_impulse.toml -o run.mcap --csv histories")]
pub struct SimulateArgs {
    /// The plant: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// A virtual passive controller (see models/controllers/).
    #[arg(long, value_name = "CTRL.toml")]
    pub controller: Option<PathBuf>,
    /// The scenario: scheme, dt, duration, loads, initial conditions, outputs.
    #[arg(long, value_name = "SCEN.toml")]
    pub scenario: PathBuf,
    /// The MCAP file to write.
    #[arg(short, long, value_name = "run.mcap")]
    pub output: PathBuf,
    /// Also write the histories as CSV files into DIR.
    #[arg(long, value_name = "DIR")]
    pub csv: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    time: TimeSpec,
    #[serde(default)]
    output: OutputSpec,
    #[serde(default, rename = "case")]
    cases: Vec<CaseSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimeSpec {
    /// average_acceleration | linear_acceleration | newmark | hht | generalized_alpha | central_difference
    #[serde(default = "default_scheme")]
    scheme: Spanned<String>,
    dt: Spanned<f64>,
    duration: Spanned<f64>,
    alpha: Option<Spanned<f64>>,
    rho_inf: Option<Spanned<f64>>,
    beta: Option<Spanned<f64>>,
    gamma: Option<Spanned<f64>>,
    /// "assembled" (default) or "digital"
    #[serde(default)]
    controller: Option<Spanned<String>>,
    #[serde(default = "yes")]
    energy_audit: bool,
}

fn default_scheme() -> Spanned<String> {
    Spanned::new(0..0, "average_acceleration".into())
}
fn yes() -> bool {
    true
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputSpec {
    /// Record every N steps.
    every: Option<Spanned<usize>>,
    /// A scene message every N records (0 = no scene).
    scene_every: Option<usize>,
    /// Displacement magnification in the scene.
    scene_scale: Option<Spanned<f64>>,
    /// At most this many line segments per scene message (default 20000):
    /// elements are grouped into members and decimated beyond it.
    scene_max_segments: Option<Spanned<usize>>,
    /// Node ids whose translations are recorded.
    #[serde(default)]
    nodes: Vec<Spanned<u64>>,
    /// Node sets whose translations are recorded.
    #[serde(default)]
    node_sets: Vec<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseSpec {
    name: Spanned<String>,
    #[serde(default, rename = "force")]
    forces: Vec<ForceSpec>,
    #[serde(default, rename = "actuator")]
    actuators: Vec<ForceSpec>,
    #[serde(default)]
    initial: Option<InitialSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ForceSpec {
    node: Option<Spanned<u64>>,
    node_set: Option<Spanned<String>>,
    dof: Option<Spanned<String>>,
    dir: Option<Spanned<String>>,
    /// actuator label (for [[case.actuator]])
    name: Option<Spanned<String>>,
    scale: Option<Spanned<f64>>,
    function: Spanned<String>,
    start: Option<Spanned<f64>>,
    duration: Option<Spanned<f64>>,
    frequency: Option<Spanned<f64>>,
    phase: Option<Spanned<f64>>,
    f0: Option<Spanned<f64>>,
    f1: Option<Spanned<f64>>,
    file: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialSpec {
    /// Start in mode k (1-based) of the simulated system.
    mode: Option<Spanned<usize>>,
    amplitude: Option<Spanned<f64>>,
    #[serde(default)]
    displacement: Vec<ValueSpec>,
    #[serde(default)]
    velocity: Vec<ValueSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ValueSpec {
    node: Option<Spanned<u64>>,
    node_set: Option<Spanned<String>>,
    dof: Option<Spanned<String>>,
    dir: Option<Spanned<String>>,
    value: Spanned<f64>,
}

struct Ctx<'a> {
    file: String,
    text: &'a str,
}

impl Ctx<'_> {
    /// The 1-based line of a span's start.
    fn line(&self, span: &Range<usize>) -> usize {
        self.text[..span.start.min(self.text.len())]
            .matches('\n')
            .count()
            + 1
    }

    fn at(&self, span: Range<usize>, msg: impl std::fmt::Display) -> anyhow::Error {
        anyhow!("{}:{}: {msg}", self.file, self.line(&span))
    }
}

/// The largest magnitude accepted for a number of the scenario: beyond it
/// products with the system's entries overflow.
const MAX_ABS: f64 = 1e300;

/// The most time steps a scenario may ask for (duration / dt).
const MAX_STEPS: f64 = 1e9;

/// `v`, checked finite and at most [`MAX_ABS`] in magnitude.
fn number(ctx: &Ctx, key: &str, v: &Spanned<f64>) -> anyhow::Result<f64> {
    let x = *v.get_ref();
    if !x.is_finite() || x.abs() > MAX_ABS {
        // 1e305, not its 306 digits
        let shown = if x.is_finite() {
            format!("{x:e}")
        } else {
            format!("{x}")
        };
        return Err(ctx.at(
            v.span(),
            format!("{key} = {shown}: must be a finite number with |{key}| <= 1e300"),
        ));
    }
    Ok(x)
}

/// [`number`] of an optional key.
fn opt_number(ctx: &Ctx, key: &str, v: &Option<Spanned<f64>>) -> anyhow::Result<Option<f64>> {
    v.as_ref().map(|v| number(ctx, key, v)).transpose()
}

/// Resolves `node`/`node_set`/`dof` + `dir` to global DOF indices; `at`
/// is the line blamed when no locator is given.
#[allow(clippy::too_many_arguments)]
fn resolve(
    ctx: &Ctx,
    sys: &SecondOrderSystem,
    mesh: &Mesh,
    at: Range<usize>,
    node: &Option<Spanned<u64>>,
    node_set: &Option<Spanned<String>>,
    dof: &Option<Spanned<String>>,
    dir: &Option<Spanned<String>>,
) -> anyhow::Result<Vec<usize>> {
    let given: Vec<Range<usize>> = [
        node.as_ref().map(|s| s.span()),
        node_set.as_ref().map(|s| s.span()),
        dof.as_ref().map(|s| s.span()),
    ]
    .into_iter()
    .flatten()
    .collect();
    if given.len() != 1 {
        // blame the second locator, or the entry when there is none
        let span = given.get(1).cloned().unwrap_or(at);
        return Err(ctx.at(span, "give exactly one of `node`, `node_set`, `dof`"));
    }
    if let Some(d) = dof {
        if let Some(dir) = dir {
            return Err(ctx.at(dir.span(), "`dof` takes no `dir`"));
        }
        let i = (0..sys.n()).find(|&i| sys.dofs.label(i) == *d.get_ref());
        return i
            .map(|i| vec![i])
            .ok_or_else(|| ctx.at(d.span(), format!("unknown DOF `{}`", d.get_ref())));
    }
    let dir = dir.as_ref().ok_or_else(|| {
        ctx.at(
            given[0].clone(),
            "a load or initial value needs `dir` with `node`/`node_set`",
        )
    })?;
    let direction = Direction::parse(dir.get_ref()).ok_or_else(|| {
        ctx.at(
            dir.span(),
            format!(
                "unknown direction `{}` (ux, uy, uz, rx, ry, rz)",
                dir.get_ref()
            ),
        )
    })?;
    let mut ids: Vec<(u64, Range<usize>)> = Vec::new();
    if let Some(n) = node {
        ids.push((*n.get_ref(), n.span()));
    }
    if let Some(s) = node_set {
        let set = mesh
            .node_sets
            .get(s.get_ref())
            .ok_or_else(|| ctx.at(s.span(), unknown_set(mesh, s.get_ref())))?;
        ids.extend(set.iter().map(|&i| (mesh.nodes[i].id, s.span())));
    }
    ids.into_iter()
        .map(|(id, span)| {
            sys.dofs.index_of(id, direction).ok_or_else(|| {
                let msg = if mesh.node_index(id).is_none() {
                    format!("node {id} does not exist in the model")
                } else {
                    format!(
                        "node {id} has no free DOF {direction} (fixed, or its elements have none)"
                    )
                };
                ctx.at(span, msg)
            })
        })
        .collect()
}

/// The message of a node set the model does not define, with the ones it
/// does (the scenario's author cannot guess the generator's names).
fn unknown_set(mesh: &Mesh, name: &str) -> String {
    let sets: Vec<&str> = mesh.node_sets.keys().map(String::as_str).collect();
    if sets.is_empty() {
        format!("unknown node set `{name}` (the model has no node sets)")
    } else {
        format!("unknown node set `{name}` (node sets: {})", sets.join(", "))
    }
}

/// Refuses the first key given (`Some` span) that `owner` does not take,
/// at its line, listing the ones it takes (as its `noun`).
fn only_keys<const N: usize>(
    ctx: &Ctx,
    owner: &str,
    noun: &str,
    takes: &[&str],
    given: [(&str, Option<Range<usize>>); N],
) -> anyhow::Result<()> {
    for (key, span) in given {
        if let Some(span) = span.filter(|_| !takes.contains(&key)) {
            let taken = if takes.is_empty() {
                "it has no parameters".to_string()
            } else {
                format!("its {noun}: {}", takes.join(", "))
            };
            return Err(ctx.at(span, format!("{owner} takes no `{key}` ({taken})")));
        }
    }
    Ok(())
}

/// The time function of a force or actuator command; every number is
/// checked here, with the line of its key.
fn time_function(ctx: &Ctx, f: &ForceSpec, dt: f64, base: &Path) -> anyhow::Result<TimeFunction> {
    let name = f.function.get_ref().as_str();
    let takes: &[&str] = match name {
        "constant" => &[],
        "step" => &["start"],
        "impulse" => &["start", "duration"],
        "harmonic" => &["frequency", "phase", "start"],
        "sine_sweep" => &["f0", "f1", "start", "duration"],
        "table" => &["file"],
        other => {
            return Err(ctx.at(
                f.function.span(),
                format!(
                "unknown function `{other}` (constant, step, impulse, harmonic, sine_sweep, table)"
            ),
            ))
        }
    };
    let keys = [
        ("start", f.start.as_ref().map(|v| v.span())),
        ("duration", f.duration.as_ref().map(|v| v.span())),
        ("frequency", f.frequency.as_ref().map(|v| v.span())),
        ("phase", f.phase.as_ref().map(|v| v.span())),
        ("f0", f.f0.as_ref().map(|v| v.span())),
        ("f1", f.f1.as_ref().map(|v| v.span())),
        ("file", f.file.as_ref().map(|v| v.span())),
    ];
    only_keys(ctx, &format!("function `{name}`"), "keys", takes, keys)?;
    let need = |v: &Option<Spanned<f64>>, key: &str| -> anyhow::Result<f64> {
        let s = v.as_ref().ok_or_else(|| {
            ctx.at(
                f.function.span(),
                format!("function `{name}` needs `{key}`"),
            )
        })?;
        number(ctx, key, s)
    };
    // a positive key: a frequency or a duration
    let positive = |v: &Option<Spanned<f64>>, key: &str| -> anyhow::Result<f64> {
        let x = need(v, key)?;
        if x <= 0.0 {
            let span = v.as_ref().map_or(f.function.span(), |s| s.span());
            return Err(ctx.at(
                span,
                format!("{key} = {x}: function `{name}` needs {key} > 0"),
            ));
        }
        Ok(x)
    };
    // a frequency above the Nyquist frequency of dt: the load is sampled
    // at fewer than two points per period, so the run sees an aliased,
    // lower frequency (a warning: the run itself is well defined)
    let sampled = |v: &Option<Spanned<f64>>, key: &str| -> anyhow::Result<f64> {
        let x = positive(v, key)?;
        let nyquist = 0.5 / dt;
        if x > nyquist {
            let span = v.as_ref().map_or(f.function.span(), |s| s.span());
            tracing::warn!(
                "{}",
                ctx.at(
                    span,
                    format!(
                        "{key} = {x} Hz is above the Nyquist frequency 1/(2 dt) = {nyquist} Hz of \
                         dt = {dt} s: the load is sampled at fewer than two points per period and \
                         the run sees an aliased, lower frequency (dt <= 1/(20 {key}) resolves it)"
                    )
                )
            );
        }
        Ok(x)
    };
    // a pulse or sweep starts at t >= 0 (before it would be cut off)
    let start = |cut: bool| -> anyhow::Result<f64> {
        let x = opt_number(ctx, "start", &f.start)?.unwrap_or(0.0);
        if cut && x < 0.0 {
            let span = f.start.as_ref().map_or(f.function.span(), |s| s.span());
            return Err(ctx.at(
                span,
                format!(
                    "start = {x}: function `{name}` needs start >= 0 (the run starts at t = 0)"
                ),
            ));
        }
        Ok(x)
    };
    Ok(match name {
        "constant" => TimeFunction::Constant,
        "step" => TimeFunction::Step {
            start: start(false)?,
        },
        "impulse" => TimeFunction::Impulse {
            start: start(true)?,
            duration: if f.duration.is_some() {
                positive(&f.duration, "duration")?
            } else {
                10.0 * dt
            },
        },
        "harmonic" => TimeFunction::Harmonic {
            frequency: sampled(&f.frequency, "frequency")?,
            phase: opt_number(ctx, "phase", &f.phase)?.unwrap_or(0.0),
            start: start(false)?,
        },
        "sine_sweep" => TimeFunction::SineSweep {
            f0: sampled(&f.f0, "f0")?,
            f1: sampled(&f.f1, "f1")?,
            start: start(true)?,
            duration: positive(&f.duration, "duration")?,
        },
        _ => {
            let file = f.file.as_ref().ok_or_else(|| {
                ctx.at(
                    f.function.span(),
                    "function `table` needs `file` (a CSV of t, value)",
                )
            })?;
            // errors at the `file` key's line: a missing table named only
            // the CSV, not the scenario that asks for it
            let path = base.join(file.get_ref());
            let text = std::fs::read_to_string(&path).map_err(|e| {
                ctx.at(
                    file.span(),
                    format!(
                        "file = {:?}: cannot read {}: {e}",
                        file.get_ref(),
                        path.display()
                    ),
                )
            })?;
            TimeFunction::table_from_csv(&text, &path.display().to_string())
                .map_err(|e| ctx.at(file.span(), e))?
        }
    })
}

/// The scheme with its parameters; a parameter the scheme does not take,
/// or one out of its range, is an error at the parameter's line.
fn scheme(ctx: &Ctx, t: &TimeSpec) -> anyhow::Result<Scheme> {
    let name = t.scheme.get_ref().as_str();
    let takes: &[&str] = match name {
        "average_acceleration" | "linear_acceleration" | "central_difference" => &[],
        "newmark" => &["beta", "gamma"],
        "hht" => &["alpha"],
        "generalized_alpha" => &["rho_inf"],
        other => {
            return Err(ctx.at(
                t.scheme.span(),
                format!("unknown scheme `{other}` (average_acceleration, linear_acceleration, newmark, hht, generalized_alpha, central_difference)"),
            ))
        }
    };
    let params = [
        ("alpha", &t.alpha),
        ("rho_inf", &t.rho_inf),
        ("beta", &t.beta),
        ("gamma", &t.gamma),
    ];
    let owner = format!("scheme `{name}`");
    for (key, v) in params {
        if let Some(v) = v {
            only_keys(ctx, &owner, "parameters", takes, [(key, Some(v.span()))])?;
            number(ctx, key, v)?;
        }
    }
    let val = |v: &Option<Spanned<f64>>, default: f64| v.as_ref().map_or(default, |s| *s.get_ref());
    let s = match name {
        "average_acceleration" => Scheme::AverageAcceleration,
        "linear_acceleration" => Scheme::LinearAcceleration,
        "newmark" => Scheme::Newmark {
            beta: val(&t.beta, 0.25),
            gamma: val(&t.gamma, 0.5),
        },
        "hht" => Scheme::Hht {
            alpha: val(&t.alpha, -0.05),
        },
        "generalized_alpha" => Scheme::GeneralizedAlpha {
            rho_inf: val(&t.rho_inf, 0.8),
        },
        _ => Scheme::CentralDifference,
    };
    if let Err(e) = s.coefficients() {
        let span = match &e {
            IntegrateError::Parameter { name, .. } => params
                .iter()
                .find(|(k, _)| k == name)
                .and_then(|(_, v)| v.as_ref())
                .map(|v| v.span()),
            _ => None,
        };
        return Err(ctx.at(span.unwrap_or(t.scheme.span()), e));
    }
    Ok(s)
}

/// What the scenario file says before a model is loaded: the file-wide
/// checks (at least one case, unique case names, the output keys, the
/// scheme and the step count).
struct Parsed {
    scen: ScenarioFile,
    scheme: Scheme,
    dt: f64,
    steps: usize,
}

/// The checks of a scenario that need no model (as [`run`] makes them
/// first), on `text` named `origin` in errors: for `batch --list`.
pub(crate) fn check_scenario(text: &str, origin: &str) -> anyhow::Result<()> {
    parse(&Ctx {
        file: origin.to_string(),
        text,
    })
    .map(|_| ())
}

fn parse(ctx: &Ctx) -> anyhow::Result<Parsed> {
    let scen: ScenarioFile = toml::from_str(ctx.text).map_err(|e| anyhow!("{}: {e}", ctx.file))?;
    let t = &scen.time;
    let dt = *t.dt.get_ref();
    let duration = *t.duration.get_ref();
    if !dt.is_finite() || dt <= 0.0 {
        return Err(ctx.at(t.dt.span(), "dt must be positive"));
    }
    if !duration.is_finite() {
        return Err(ctx.at(t.duration.span(), "duration must be finite"));
    }
    if duration < dt {
        return Err(ctx.at(t.duration.span(), "duration must be at least dt"));
    }
    let steps = (duration / dt).round();
    if steps > MAX_STEPS {
        return Err(ctx.at(
            t.dt.span(),
            format!(
                "dt = {dt:e} over duration = {duration} s is {steps:.3e} steps, more than the limit of 1e9 steps"
            ),
        ));
    }
    let scheme = scheme(ctx, t)?;
    if scen.cases.is_empty() {
        bail!(
            "{}: no load case: give at least one [[case]] (with a `name`)",
            ctx.file
        );
    }
    let mut names: BTreeMap<&str, &Range<usize>> = BTreeMap::new();
    let mut files: BTreeMap<String, &Spanned<String>> = BTreeMap::new();
    let spans: Vec<Range<usize>> = scen.cases.iter().map(|c| c.name.span()).collect();
    for (c, span) in scen.cases.iter().zip(&spans) {
        let name = c.name.get_ref();
        if let Some(first) = names.get(name.as_str()) {
            return Err(ctx.at(
                span.clone(),
                format!(
                    "case name \"{name}\" used twice (first at line {})",
                    ctx.line(first)
                ),
            ));
        }
        names.insert(name, span);
        // output topics and CSV files are named after the sanitised name
        let key = dashpot_integrate::output::sanitize(name);
        if let Some(first) = files.get(&key) {
            return Err(ctx.at(
                span.clone(),
                format!(
                    "case names \"{name}\" and \"{}\" (line {}) both become `{key}` in the output topics and CSV file names",
                    first.get_ref(),
                    ctx.line(&first.span())
                ),
            ));
        }
        files.insert(key, &c.name);
    }
    if let Some(e) = &scen.output.every {
        if *e.get_ref() == 0 {
            return Err(ctx.at(e.span(), "every must be at least 1 (record every N steps)"));
        }
    }
    if let Some(s) = &scen.output.scene_scale {
        let x = number(ctx, "scene_scale", s)?;
        if x < 0.0 {
            return Err(ctx.at(
                s.span(),
                format!("scene_scale = {x}: the displacement magnification must be >= 0"),
            ));
        }
    }
    // no scene is written with scene_every = 0: its other keys did nothing
    if scen.output.scene_every == Some(0) {
        let keys = [
            (
                "scene_scale",
                scen.output.scene_scale.as_ref().map(|v| v.span()),
            ),
            (
                "scene_max_segments",
                scen.output.scene_max_segments.as_ref().map(|v| v.span()),
            ),
        ];
        if let Some((key, span)) = keys.into_iter().find_map(|(k, s)| Some((k, s?))) {
            return Err(ctx.at(
                span,
                format!(
                    "{key} applies to the MCAP file's 3D scene, and scene_every = 0 writes none (remove {key}, or set scene_every >= 1)"
                ),
            ));
        }
    }
    Ok(Parsed {
        scen,
        scheme,
        dt,
        steps: steps as usize,
    })
}

/// Refuses, before anything is computed or created, output paths that can
/// only fail at the end of the run: `-o` naming a directory, `--csv`
/// naming a file, the two naming the same path, a missing parent folder.
fn check_outputs(args: &SimulateArgs) -> anyhow::Result<()> {
    let out = &args.output;
    crate::output::check_file("-o", out)?;
    crate::output::check_format("-o", out, "an MCAP file", &["mcap"])?;
    if let Some(dir) = &args.csv {
        if crate::output::identity(out) == crate::output::identity(dir) {
            bail!(
                "-o {} and --csv {}: the MCAP file and the CSV folder must be different paths",
                out.display(),
                dir.display()
            );
        }
        if dir.exists() && !dir.is_dir() {
            bail!("--csv {}: is a file, not a folder", dir.display());
        }
        // a folder below a file cannot be made: `--csv out.txt/h` failed,
        // once the model was built, with "out.txt/h: Not a directory"
        crate::output::check_dir("--csv", dir)?;
    }
    Ok(())
}

/// The entries of `a` scaled by `scale`, columns shifted by `offset`.
fn place(a: &SparseMat, offset: usize, scale: f64) -> Vec<(usize, usize, f64)> {
    sparse::entries(a)
        .map(|(i, j, v)| (i, j + offset, scale * v))
        .collect()
}

/// Runs `dashpot simulate`.
pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    crate::output::reads([
        Some(args.model.as_path()),
        args.controller.as_deref(),
        Some(args.scenario.as_path()),
    ]);
    check_outputs(args)?;
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("{}: cannot read", args.scenario.display()))?;
    let ctx = Ctx {
        file: args.scenario.display().to_string(),
        text: &text,
    };
    let Parsed {
        scen,
        scheme,
        dt,
        steps,
    } = parse(&ctx)?;
    let base = args.scenario.parent().unwrap_or(Path::new("."));
    let t = &scen.time;
    let digital = match &t.controller {
        None => false,
        Some(s) if s.get_ref() == "assembled" => false,
        Some(s) if s.get_ref() == "digital" => true,
        Some(s) => {
            return Err(ctx.at(
                s.span(),
                format!(
                    "controller form `{}`: expected assembled or digital",
                    s.get_ref()
                ),
            ))
        }
    };
    // before the model is loaded: the digital form samples a controller
    if digital && args.controller.is_none() {
        return Err(ctx.at(
            t.controller.as_ref().unwrap().span(),
            "digital controller form needs --controller",
        ));
    }
    let (mesh, plant) = crate::model::load_system(&args.model, None)?;
    let sets: dashpot_control::spec::NodeSets = crate::model::node_sets(&mesh);
    // the simulated system, the plant (for digital form) and the outputs
    let mut damping_parts = Vec::new();
    let mut extra_groups = Vec::new();
    let (sys, ctrl) = match &args.controller {
        None => (plant, None),
        Some(cpath) => {
            let spec = dashpot_control::spec::load_controller_file(cpath, &sets)?;
            let (plant, c) = spec.build(plant).with_context(|| {
                format!(
                    "{}: controller does not fit {}",
                    cpath.display(),
                    args.model.display()
                )
            })?;
            if digital {
                // the same topics and labels as the assembled form below,
                // taken from the sampled u_n and the controller's own state
                let labels: Vec<String> = plant.actuators.iter().map(|a| a.label.clone()).collect();
                extra_groups.push(OutputGroup::actuator_forces("actuators", &labels));
                let nc = c.Mc.nrows();
                if nc > 0 {
                    let cl_labels: Vec<String> = (0..nc).map(|i| c.dofs.label(i)).collect();
                    extra_groups.push(OutputGroup::controller_states("controller", &cl_labels));
                }
                (plant, Some(c))
            } else {
                let cl = dashpot_control::close_loop(&plant, &c)?;
                let (n, nt, p) = (plant.n(), cl.n(), plant.p());
                let pd: Vec<_> = sparse::entries(&plant.D).collect();
                let ctrl_d = sparse::linear_combination(&[
                    (1.0, &cl.D),
                    (-1.0, &sparse::from_triplets(nt, nt, &pd)),
                ]);
                damping_parts.push(DampingPart {
                    name: "controller".into(),
                    matrix: ctrl_d,
                });
                // u = Hac xc'' + Hvc xc' + Hdc xc − G y, y = H x
                let mut mats = Vec::new();
                for (h, hc) in [
                    (&plant.Ha, &c.Hac),
                    (&plant.Hv, &c.Hvc),
                    (&plant.Hd, &c.Hdc),
                ] {
                    let mut tr = place(&sparse::matmul(&c.G, h), 0, -1.0);
                    tr.extend(place(hc, n, 1.0));
                    mats.push(sparse::from_triplets(p, nt, &tr));
                }
                let labels: Vec<String> = plant.actuators.iter().map(|a| a.label.clone()).collect();
                extra_groups.push(OutputGroup::linear(
                    "actuators",
                    &labels,
                    nt,
                    Some(&mats[0]),
                    Some(&mats[1]),
                    Some(&mats[2]),
                )?);
                let cl_labels: Vec<String> = (n..nt).map(|i| cl.dofs.label(i)).collect();
                let idx: Vec<usize> = (n..nt).collect();
                if !idx.is_empty() {
                    extra_groups.push(OutputGroup::dofs("controller", &cl_labels, &idx, nt)?);
                }
                (cl, None)
            }
        }
    };
    let n = sys.n();
    // load cases
    let mut cases = Vec::new();
    for cs in &scen.cases {
        let mut case = LoadCase::named(cs.name.get_ref().clone());
        for f in &cs.forces {
            let g = time_function(&ctx, f, dt, base)?;
            let scale = opt_number(&ctx, "scale", &f.scale)?.unwrap_or(1.0);
            if let Some(name) = &f.name {
                return Err(ctx.at(
                    name.span(),
                    "[[case.force]] takes no `name` (that is [[case.actuator]])",
                ));
            }
            for dof in resolve(
                &ctx,
                &sys,
                &mesh,
                f.function.span(),
                &f.node,
                &f.node_set,
                &f.dof,
                &f.dir,
            )? {
                case.forces.push(NodalLoad {
                    dof,
                    scale,
                    function: g.clone(),
                });
            }
        }
        for a in &cs.actuators {
            let g = time_function(&ctx, a, dt, base)?;
            let scale = opt_number(&ctx, "scale", &a.scale)?.unwrap_or(1.0);
            for (key, span) in [
                ("node", a.node.as_ref().map(|v| v.span())),
                ("node_set", a.node_set.as_ref().map(|v| v.span())),
                ("dof", a.dof.as_ref().map(|v| v.span())),
                ("dir", a.dir.as_ref().map(|v| v.span())),
            ] {
                if let Some(span) = span {
                    return Err(ctx.at(
                        span,
                        format!("[[case.actuator]] takes no `{key}` (it acts through the actuator `name`)"),
                    ));
                }
            }
            let name = a.name.as_ref().ok_or_else(|| {
                ctx.at(
                    a.function.span(),
                    "[[case.actuator]] needs `name` (an actuator label)",
                )
            })?;
            let j = sys
                .actuators
                .iter()
                .position(|c| c.label == *name.get_ref())
                .ok_or_else(|| {
                    let known: Vec<&str> = sys.actuators.iter().map(|c| c.label.as_str()).collect();
                    let list = if known.is_empty() {
                        "the model has none; actuators come with --controller".to_string()
                    } else {
                        format!("actuators: {}", known.join(", "))
                    };
                    ctx.at(
                        name.span(),
                        format!("unknown actuator `{}` ({list})", name.get_ref()),
                    )
                })?;
            case.actuators.push(ActuatorLoad {
                actuator: j,
                scale,
                function: g,
            });
        }
        if let Some(init) = &cs.initial {
            let mut x0 = vec![0.0; n];
            let mut v0 = vec![0.0; n];
            let amplitude = opt_number(&ctx, "amplitude", &init.amplitude)?;
            if let (None, Some(a)) = (&init.mode, &init.amplitude) {
                return Err(ctx.at(
                    a.span(),
                    "`amplitude` needs `mode` (it scales the mode shape)",
                ));
            }
            if let Some(k) = &init.mode {
                let (lambda, phi) = modes::mode_shape(&sys, *k.get_ref(), amplitude.unwrap_or(1.0))
                    .map_err(|e| ctx.at(k.span(), e))?;
                tracing::info!(
                    "case {}: start in mode {} (f = {:.4} Hz)",
                    cs.name.get_ref(),
                    k.get_ref(),
                    lambda.max(0.0).sqrt() / (2.0 * std::f64::consts::PI)
                );
                x0 = phi;
            }
            for (vals, target) in [(&init.displacement, &mut x0), (&init.velocity, &mut v0)] {
                for v in vals {
                    let value = number(&ctx, "value", &v.value)?;
                    for dof in resolve(
                        &ctx,
                        &sys,
                        &mesh,
                        v.value.span(),
                        &v.node,
                        &v.node_set,
                        &v.dof,
                        &v.dir,
                    )? {
                        target[dof] = value;
                    }
                }
            }
            case.x0 = Some(x0);
            case.v0 = Some(v0);
        }
        cases.push(case);
    }
    let params = Params {
        scheme,
        dt,
        energy_audit: t.energy_audit,
        parallel: true,
        damping_parts,
    };
    let mut stepper: Box<dyn Stepper> = match &ctrl {
        Some(c) => Box::new(DigitalLoop::new(&sys, c, &params, &cases)?),
        None => Box::new(Integrator::new(&sys, &params, &cases)?),
    };
    // outputs
    let mut groups = Vec::new();
    if sys.m() > 0 {
        groups.push(OutputGroup::sensors(&sys)?);
    }
    groups.extend(extra_groups);
    let mut node_ids: Vec<(u64, Range<usize>)> = scen
        .output
        .nodes
        .iter()
        .map(|s| (*s.get_ref(), s.span()))
        .collect();
    for s in &scen.output.node_sets {
        let set = mesh
            .node_sets
            .get(s.get_ref())
            .ok_or_else(|| ctx.at(s.span(), unknown_set(&mesh, s.get_ref())))?;
        node_ids.extend(set.iter().map(|&i| (mesh.nodes[i].id, s.span())));
    }
    let (mut labels, mut idx) = (Vec::new(), Vec::new());
    for (id, span) in &node_ids {
        let mut any = false;
        for d in [Direction::Ux, Direction::Uy, Direction::Uz] {
            if let Some(i) = sys.dofs.index_of(*id, d) {
                labels.push(format!("n{id}_{d}"));
                idx.push(i);
                any = true;
            }
        }
        if !any {
            let why = if mesh.node_index(*id).is_none() {
                "does not exist in the model"
            } else {
                "has no free translation (ux, uy, uz all fixed, or none)"
            };
            return Err(ctx.at(span.clone(), format!("node {id} {why}")));
        }
    }
    if !idx.is_empty() {
        groups.push(OutputGroup::dofs("nodes", &labels, &idx, n)?);
    }
    let scene_every = scen.output.scene_every.unwrap_or(1);
    let max_segments = match &scen.output.scene_max_segments {
        Some(m) if *m.get_ref() == 0 => {
            return Err(ctx.at(
                m.span(),
                "scene_max_segments must be at least 1 (use scene_every = 0 for no scene)",
            ))
        }
        Some(m) => *m.get_ref(),
        None => 20_000,
    };
    let scene = (scene_every > 0 && !mesh.elements.is_empty()).then(|| {
        let translations = mesh
            .nodes
            .iter()
            .map(|nd| {
                [Direction::Ux, Direction::Uy, Direction::Uz].map(|d| sys.dofs.index_of(nd.id, d))
            })
            .collect();
        let elements: Vec<[usize; 2]> = mesh.elements.iter().map(|e| e.nodes).collect();
        let (geom, info) = SceneGeometry::from_elements(
            mesh.nodes.iter().map(|nd| nd.x).collect(),
            translations,
            &elements,
            max_segments,
            scen.output
                .scene_scale
                .as_ref()
                .map_or(1.0, |s| *s.get_ref()),
            scene_every,
            "world",
        );
        if info.segments < info.elements || !info.reference {
            tracing::warn!("{}", info.summary());
        } else {
            tracing::info!("{}", info.summary());
        }
        geom
    });
    let every = scen
        .output
        .every
        .as_ref()
        .map_or_else(|| (steps / 1000).max(1), |e| *e.get_ref());
    let part_names: Vec<String> = params
        .damping_parts
        .iter()
        .map(|p| p.name.clone())
        .collect();
    let mut meta = BTreeMap::new();
    meta.insert("model".into(), args.model.display().to_string());
    meta.insert("scenario".into(), args.scenario.display().to_string());
    meta.insert("scheme".into(), params.scheme.name().into());
    meta.insert("dt".into(), format!("{dt:e}"));
    meta.insert(
        "controller".into(),
        args.controller
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
    );
    // from here on outputs stream into temporary files: Ctrl-C stops the
    // run between steps, the recorders remove them, and `main` ends the
    // process by the signal (crate::signals)
    let _catch = crate::signals::catch();
    let mut mcap_rec = McapRecorder::create(
        &args.output,
        stepper.as_ref(),
        groups.clone(),
        &part_names,
        scene,
        &meta,
    )?;
    let mut csv_rec = match &args.csv {
        Some(dir) => Some(CsvRecorder::create(
            dir,
            stepper.as_ref(),
            groups,
            &part_names,
        )?),
        None => None,
    };
    let mut recorders: Vec<&mut dyn Recorder> = vec![&mut mcap_rec];
    if let Some(c) = csv_rec.as_mut() {
        recorders.push(c);
    }
    let bar = crate::progress::bar(steps, "steps");
    // not a terminal: a log line at every 10 % and at least every 10 s
    let mut tenths = crate::progress::Tenths::new();
    let mut progress = |done: usize, total: usize| {
        if crate::signals::received().is_some() {
            return ControlFlow::Break(());
        }
        if let Some(b) = &bar {
            b.set_position(done as u64);
            return ControlFlow::Continue(());
        }
        if let Some((el, eta)) = tenths.due(done, total, done.is_multiple_of(64)) {
            tracing::info!(
                "step {done}/{total} ({:.0} %), {el:.1} s elapsed, ~{eta:.0} s to go",
                100.0 * done as f64 / total.max(1) as f64
            );
        }
        ControlFlow::Continue(())
    };
    tracing::info!(
        "simulating {} DOF x {} case(s), {} steps of {dt:e} s ({})",
        n,
        stepper.cases(),
        steps,
        params.scheme.name()
    );
    let info = dashpot_integrate::run(
        stepper.as_mut(),
        steps,
        every,
        &mut recorders,
        &mut progress,
    );
    if let Err(e @ IntegrateError::Interrupted { .. }) = &info {
        if let Some(b) = &bar {
            b.abandon();
        }
        bail!(
            "{e}: nothing written (the partial {}{} removed)",
            args.output.display(),
            if args.csv.is_some() {
                " and CSV files"
            } else {
                ""
            }
        );
    }
    // the case by its name, not its index in the block
    let info = info.map_err(|e| match e {
        IntegrateError::Diverged { step, time, case } => anyhow!(
            "the response became non-finite at step {step} (t = {time:e} s) in case `{}`",
            stepper.case_name(case)
        ),
        e => e.into(),
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    println!(
        "{} DOF x {} case(s): {} steps of {dt:e} s in {:.2} s ({:.3e} s/step, {:.3e} DOF*steps/s); {} records",
        n,
        stepper.cases(),
        info.steps,
        info.step_seconds,
        info.seconds_per_step,
        info.dof_steps_per_second,
        info.records
    );
    for c in 0..stepper.cases() {
        let e = stepper.energy(c);
        print!(
            "case {}: kinetic {:.4e} strain {:.4e} dissipated {:.4e} numerical {:.4e} input {:.4e} balance error {:.3e}",
            stepper.case_name(c),
            e.kinetic,
            e.strain,
            e.dissipated,
            e.numerical,
            e.input,
            e.balance_error
        );
        for (name, d) in part_names.iter().zip(&e.dissipated_parts) {
            print!(" ({name} {d:.4e})");
        }
        println!();
    }
    println!("wrote {}", args.output.display());
    if let Some(dir) = &args.csv {
        println!("wrote CSV into {}", dir.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `parse` of `text` as the file `s.toml`: the error message.
    fn parse_err(text: &str) -> String {
        let ctx = Ctx {
            file: "s.toml".into(),
            text,
        };
        match parse(&ctx) {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    const CASE: &str = "[[case]]\nname = \"f\"\n";

    #[test]
    fn file_wide_checks_name_the_line() {
        let t = "[time]\ndt = 0.01\nduration = 0.1\n";
        assert_eq!(
            parse_err(t),
            "s.toml: no load case: give at least one [[case]] (with a `name`)"
        );
        assert_eq!(
            parse_err(&format!("{t}{CASE}{CASE}")),
            "s.toml:7: case name \"f\" used twice (first at line 5)"
        );
        assert!(
            parse_err(&format!("{t}[output]\nevery = 0\n{CASE}")).starts_with("s.toml:5: every")
        );
        assert!(parse_err("[time]\ndt = 1e-12\nduration = 1e3\n")
            .starts_with("s.toml:2: dt = 1e-12 over duration = 1000 s is 1.000e15 steps"));
        assert!(parse_err(&format!(
            "[time]\ndt = 0.01\nduration = 0.1\nalpha = -0.1\n{CASE}"
        ))
        .starts_with("s.toml:4: scheme `average_acceleration` takes no `alpha`"));
        assert!(parse_err(&format!(
            "[time]\nscheme = \"generalized_alpha\"\ndt = 0.01\nduration = 0.1\nrho_inf = 2.0\n{CASE}"
        ))
        .starts_with("s.toml:5: invalid parameter rho_inf = 2"));
    }

    #[test]
    fn time_functions_check_their_keys() {
        let f = |keys: &str| {
            let text = format!("node = 1\ndir = \"ux\"\n{keys}");
            let spec: ForceSpec = toml::from_str(&text).unwrap();
            let ctx = Ctx {
                file: "s.toml".into(),
                text: &text,
            };
            time_function(&ctx, &spec, 0.01, Path::new(".")).map_err(|e| e.to_string())
        };
        assert_eq!(
            f("function = \"harmonic\"\nfrequency = -1.0\n").unwrap_err(),
            "s.toml:4: frequency = -1: function `harmonic` needs frequency > 0"
        );
        assert!(
            f("function = \"sine_sweep\"\nf0 = 1.0\nf1 = 0.0\nduration = 1.0\n")
                .unwrap_err()
                .starts_with("s.toml:5: f1 = 0")
        );
        assert!(f("function = \"step\"\nphase = 1.0\n")
            .unwrap_err()
            .starts_with("s.toml:4: function `step` takes no `phase`"));
        assert_eq!(
            f("function = \"impulse\"\nstart = 0.5\n").unwrap(),
            TimeFunction::Impulse {
                start: 0.5,
                duration: 0.1
            }
        );
    }
}
