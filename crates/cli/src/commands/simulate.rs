//! `dashpot simulate MODEL [--controller CTRL.toml] --scenario SCEN.toml
//! -o run.mcap [--csv DIR]`: time integration of the plant or the closed
//! loop (assembled, or the controller in digital form) with the loads,
//! initial conditions and outputs of a scenario file (see
//! `models/scenarios/`). Writes an MCAP file for Foxglove (JSON channels,
//! `foxglove.SceneUpdate` drawing) and optionally the same histories as
//! CSV; prints the run summary and the energy balance.
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use clap::Args;
use dashpot_core::{sparse, Direction, SecondOrderSystem, SparseMat};
use dashpot_fem::Mesh;
use dashpot_integrate::output::{CsvRecorder, McapRecorder};
use dashpot_integrate::run::Stepper;
use dashpot_integrate::{
    modes, ActuatorLoad, DampingPart, DigitalLoop, Integrator, LoadCase, NodalLoad, OutputGroup,
    Params, Recorder, SceneGeometry, Scheme, TimeFunction,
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
    alpha: Option<f64>,
    rho_inf: Option<f64>,
    beta: Option<f64>,
    gamma: Option<f64>,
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
    every: Option<usize>,
    /// A scene message every N records (0 = no scene).
    scene_every: Option<usize>,
    /// Displacement magnification in the scene.
    scene_scale: Option<f64>,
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
    name: String,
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
    #[serde(default = "one")]
    scale: f64,
    function: Spanned<String>,
    #[serde(default)]
    start: f64,
    duration: Option<f64>,
    frequency: Option<f64>,
    #[serde(default)]
    phase: f64,
    f0: Option<f64>,
    f1: Option<f64>,
    file: Option<String>,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialSpec {
    /// Start in mode k (1-based) of the simulated system.
    mode: Option<Spanned<usize>>,
    #[serde(default = "one")]
    amplitude: f64,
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
    value: f64,
}

struct Ctx<'a> {
    file: String,
    text: &'a str,
}

impl Ctx<'_> {
    fn at(&self, span: Range<usize>, msg: impl std::fmt::Display) -> anyhow::Error {
        let line = self.text[..span.start.min(self.text.len())]
            .matches('\n')
            .count()
            + 1;
        anyhow!("{}:{line}: {msg}", self.file)
    }
}

/// Resolves `node`/`node_set`/`dof` + `dir` to global DOF indices.
fn resolve(
    ctx: &Ctx,
    sys: &SecondOrderSystem,
    mesh: &Mesh,
    node: &Option<Spanned<u64>>,
    node_set: &Option<Spanned<String>>,
    dof: &Option<Spanned<String>>,
    dir: &Option<Spanned<String>>,
) -> anyhow::Result<Vec<usize>> {
    if let Some(d) = dof {
        let i = (0..sys.n()).find(|&i| sys.dofs.label(i) == *d.get_ref());
        return i
            .map(|i| vec![i])
            .ok_or_else(|| ctx.at(d.span(), format!("unknown DOF `{}`", d.get_ref())));
    }
    let dir = dir.as_ref().ok_or_else(|| {
        anyhow!(
            "{}: a load or initial value needs `dir` with `node`/`node_set`",
            ctx.file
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
            .ok_or_else(|| ctx.at(s.span(), format!("unknown node set `{}`", s.get_ref())))?;
        ids.extend(set.iter().map(|&i| (mesh.nodes[i].id, s.span())));
    }
    if ids.is_empty() {
        bail!("{}: give `node`, `node_set` or `dof`", ctx.file);
    }
    ids.into_iter()
        .map(|(id, span)| {
            sys.dofs.index_of(id, direction).ok_or_else(|| {
                ctx.at(
                    span,
                    format!("node {id} has no free DOF {direction} (unknown or fixed)"),
                )
            })
        })
        .collect()
}

fn time_function(ctx: &Ctx, f: &ForceSpec, dt: f64, base: &Path) -> anyhow::Result<TimeFunction> {
    let need = |v: Option<f64>, key: &str| {
        v.ok_or_else(|| {
            ctx.at(
                f.function.span(),
                format!("function `{}` needs `{key}`", f.function.get_ref()),
            )
        })
    };
    Ok(match f.function.get_ref().as_str() {
        "constant" => TimeFunction::Constant,
        "step" => TimeFunction::Step { start: f.start },
        "impulse" => TimeFunction::Impulse {
            start: f.start,
            duration: f.duration.unwrap_or(10.0 * dt),
        },
        "harmonic" => TimeFunction::Harmonic {
            frequency: need(f.frequency, "frequency")?,
            phase: f.phase,
            start: f.start,
        },
        "sine_sweep" => TimeFunction::SineSweep {
            f0: need(f.f0, "f0")?,
            f1: need(f.f1, "f1")?,
            start: f.start,
            duration: need(f.duration, "duration")?,
        },
        "table" => {
            let file = f.file.as_ref().ok_or_else(|| {
                ctx.at(
                    f.function.span(),
                    "function `table` needs `file` (a CSV of t, value)",
                )
            })?;
            let path = base.join(file);
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("{}: cannot read", path.display()))?;
            TimeFunction::table_from_csv(&text, &path.display().to_string())?
        }
        other => {
            return Err(ctx.at(
                f.function.span(),
                format!(
                "unknown function `{other}` (constant, step, impulse, harmonic, sine_sweep, table)"
            ),
            ))
        }
    })
}

fn scheme(ctx: &Ctx, t: &TimeSpec) -> anyhow::Result<Scheme> {
    Ok(match t.scheme.get_ref().as_str() {
        "average_acceleration" => Scheme::AverageAcceleration,
        "linear_acceleration" => Scheme::LinearAcceleration,
        "newmark" => Scheme::Newmark { beta: t.beta.unwrap_or(0.25), gamma: t.gamma.unwrap_or(0.5) },
        "hht" => Scheme::Hht { alpha: t.alpha.unwrap_or(-0.05) },
        "generalized_alpha" => Scheme::GeneralizedAlpha { rho_inf: t.rho_inf.unwrap_or(0.8) },
        "central_difference" => Scheme::CentralDifference,
        other => {
            return Err(ctx.at(
                t.scheme.span(),
                format!("unknown scheme `{other}` (average_acceleration, linear_acceleration, newmark, hht, generalized_alpha, central_difference)"),
            ))
        }
    })
}

/// The entries of `a` scaled by `scale`, columns shifted by `offset`.
fn place(a: &SparseMat, offset: usize, scale: f64) -> Vec<(usize, usize, f64)> {
    sparse::entries(a)
        .map(|(i, j, v)| (i, j + offset, scale * v))
        .collect()
}

/// Runs `dashpot simulate`.
pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("{}: cannot read", args.scenario.display()))?;
    let ctx = Ctx {
        file: args.scenario.display().to_string(),
        text: &text,
    };
    let scen: ScenarioFile = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", ctx.file))?;
    let base = args.scenario.parent().unwrap_or(Path::new("."));
    let (mesh, plant) = crate::model::load_system(&args.model, None)?;
    let t = &scen.time;
    let dt = *t.dt.get_ref();
    let duration = *t.duration.get_ref();
    if dt.is_nan() || dt <= 0.0 {
        return Err(ctx.at(t.dt.span(), "dt must be positive"));
    }
    if duration.is_nan() || duration < dt {
        return Err(ctx.at(t.duration.span(), "duration must be at least dt"));
    }
    let steps = (duration / dt).round() as usize;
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
    if digital && ctrl.is_none() {
        return Err(ctx.at(
            t.controller.as_ref().unwrap().span(),
            "digital controller form needs --controller",
        ));
    }
    let n = sys.n();
    // load cases
    let mut cases = Vec::new();
    for cs in &scen.cases {
        let mut case = LoadCase::named(cs.name.clone());
        for f in &cs.forces {
            let g = time_function(&ctx, f, dt, base)?;
            for dof in resolve(&ctx, &sys, &mesh, &f.node, &f.node_set, &f.dof, &f.dir)? {
                case.forces.push(NodalLoad {
                    dof,
                    scale: f.scale,
                    function: g.clone(),
                });
            }
        }
        for a in &cs.actuators {
            let g = time_function(&ctx, a, dt, base)?;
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
                    ctx.at(
                        name.span(),
                        format!("unknown actuator `{}`", name.get_ref()),
                    )
                })?;
            case.actuators.push(ActuatorLoad {
                actuator: j,
                scale: a.scale,
                function: g,
            });
        }
        if let Some(init) = &cs.initial {
            let mut x0 = vec![0.0; n];
            let mut v0 = vec![0.0; n];
            if let Some(k) = &init.mode {
                let (lambda, phi) = modes::mode_shape(&sys, *k.get_ref(), init.amplitude)
                    .map_err(|e| ctx.at(k.span(), e))?;
                tracing::info!(
                    "case {}: start in mode {} (f = {:.4} Hz)",
                    cs.name,
                    k.get_ref(),
                    lambda.max(0.0).sqrt() / (2.0 * std::f64::consts::PI)
                );
                x0 = phi;
            }
            for (vals, target) in [(&init.displacement, &mut x0), (&init.velocity, &mut v0)] {
                for v in vals {
                    for dof in resolve(&ctx, &sys, &mesh, &v.node, &v.node_set, &v.dof, &v.dir)? {
                        target[dof] = v.value;
                    }
                }
            }
            case.x0 = Some(x0);
            case.v0 = Some(v0);
        }
        cases.push(case);
    }
    let params = Params {
        scheme: scheme(&ctx, t)?,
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
            .ok_or_else(|| ctx.at(s.span(), format!("unknown node set `{}`", s.get_ref())))?;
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
            return Err(ctx.at(span.clone(), format!("node {id} has no free translation")));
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
            scen.output.scene_scale.unwrap_or(1.0),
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
    let every = scen.output.every.unwrap_or_else(|| (steps / 1000).max(1));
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
    let bar =
        (std::io::stderr().is_terminal() && tracing::enabled!(tracing::Level::WARN)).then(|| {
            let b = indicatif::ProgressBar::new(steps as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} steps  {elapsed} < {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
    // not a terminal: a log line at every 10 % and at least every 10 s
    let (mut last_tenth, mut last_time) = (0usize, std::time::Instant::now());
    let started = last_time;
    let mut progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
            return;
        }
        let tenth = done * 10 / total.max(1);
        if tenth > last_tenth || (done.is_multiple_of(64) && last_time.elapsed().as_secs() >= 10) {
            last_tenth = tenth;
            last_time = std::time::Instant::now();
            let el = started.elapsed().as_secs_f64();
            let eta = el / done.max(1) as f64 * (total - done) as f64;
            tracing::info!(
                "step {done}/{total} ({:.0} %), {el:.1} s elapsed, ~{eta:.0} s to go",
                100.0 * done as f64 / total.max(1) as f64
            );
        }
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
    )?;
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
