//! `dashpot report [MODEL --controller CTRL.toml] [-o report.html] [--json FILE] [--md FILE]`:
//! the modal stability report — model summary, certificate, open- and
//! closed-loop modes with damping ratios, poles, FRFs, mode shapes, the
//! controller matrices and run times — as one self-contained HTML file.
//!
//! With no MODEL it runs the bundled medium station
//! (`models/station_medium.toml`, 99,534 DOF) with its bundled controller
//! (`models/controllers/station.toml`, 24 ports, 24 controller DOF); both
//! are embedded in the binary, so the command works from any folder.
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use dashpot_control::certify::{certify_design_with_rigid_body, CertifyParams};
use dashpot_control::spec::{load_controller_file, parse_controller, NodeSets};
use dashpot_control::Controller;
use dashpot_core::sparse::{self, SparseMat};
use dashpot_core::SecondOrderSystem;
use dashpot_fem::summary::ModelSummary;
use dashpot_fem::Mesh;
use dashpot_frequency::frf::{self, FrfParams, Input, Output};
use dashpot_frequency::qep::{damped_modes, ModeKind as QepModeKind, QepParams};
use dashpot_modal::ModalParams;
use dashpot_report::{
    CertificateSection, FrfCurve, ModeKind, ModeRow, ModeShape, ModeTable, ModelSection,
    NamedMatrix, ReportData,
};

const DEFAULT_MODEL: &str = include_str!("../../../../models/station_medium.toml");
const DEFAULT_MODEL_NAME: &str = "models/station_medium.toml (embedded)";
const DEFAULT_CONTROLLER: &str = include_str!("../../../../models/controllers/station.toml");
/// Below this frequency a closed-loop mode is a rigid-body motion (the
/// threshold of `dashpot modes --damped`; the certificate's
/// `--zero-frequency` default is 0.01 Hz).
const RIGID_HZ: f64 = 1e-3;
const DEFAULT_CONTROLLER_NAME: &str = "models/controllers/station.toml (embedded)";

/// Arguments of `dashpot report`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
CONTENTS
  One self-contained HTML file (inline SVG, no network needed to read it):
  the model summary, the stability certificate, open- and closed-loop mode
  tables (f, ζ and the change of ζ) with their completeness statements, the
  s-plane plot of open and closed poles, FRF magnitudes open versus closed
  (with the direct method's per-point error estimate), line drawings of the
  first mode shapes, the controller matrices needed to implement it, and the
  run times and problem sizes.

EXIT STATUS
  0 once the report is written, whatever its verdict: the verdict is in
  its certificate section and in the `certificate:` line on stderr (for a
  pass/fail status in a script, use `dashpot certify`, which exits 1 when
  not certified). 1 on an error, and when the controller gives no closed
  loop to report on (nothing is written then).

EXAMPLES
  dashpot report                       (the bundled medium station, 99,534 DOF)
  dashpot report models/station_small.toml --controller models/controllers/station.toml \\
      -o small.html --md small.md --json small.json")]
pub struct ReportArgs {
    /// The plant (.toml spec or .inp deck). Omit it, and --controller, to
    /// report on the bundled medium station with its bundled controller.
    pub model: Option<PathBuf>,
    /// The controller spec (see models/controllers/). Required with MODEL.
    #[arg(long, value_name = "CTRL.toml")]
    pub controller: Option<PathBuf>,
    /// Where to write the HTML report.
    #[arg(short, long, value_name = "FILE", default_value = "report.html")]
    pub output: PathBuf,
    /// Also write the report data as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also write the report as Markdown.
    #[arg(long, value_name = "FILE")]
    pub md: Option<PathBuf>,
    /// Number of flexible (non-rigid-body) modes to tabulate, open and closed loop.
    #[arg(long, value_name = "N", default_value_t = 12)]
    pub modes: usize,
    /// Number of frequencies of each FRF curve (log grid around the
    /// tabulated modes), 2 to 100000.
    #[arg(long, value_name = "N", default_value_t = 120,
          value_parser = clap::value_parser!(u32).range(2..=100_000))]
    pub frf_points: u32,
    /// Number of open-loop mode shapes to draw.
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub shapes: usize,
}

/// Runs `dashpot report`.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    crate::output::reads([args.model.as_deref(), args.controller.as_deref()]);
    crate::output::check_files([
        ("-o", Some(args.output.as_path())),
        ("--json", args.json.as_deref()),
        ("--md", args.md.as_deref()),
    ])?;
    crate::output::check_format("-o", &args.output, "an HTML report", &["html", "htm"])?;
    crate::output::check_format_opt("--json", args.json.as_deref(), "JSON", &["json"])?;
    crate::output::check_format_opt(
        "--md",
        args.md.as_deref(),
        "a Markdown report",
        &["md", "markdown"],
    )?;
    if args.modes == 0 {
        bail!("--modes must be at least 1");
    }
    let mut timings: Vec<(String, f64)> = Vec::new();
    let t = Instant::now();
    let (source, mesh, plant) = match (&args.model, &args.controller) {
        (None, None) => {
            let mesh = dashpot_fem::spec::parse_spec(DEFAULT_MODEL, DEFAULT_MODEL_NAME)?;
            let sys = dashpot_fem::assembly::assemble(&mesh)?;
            (DEFAULT_MODEL_NAME.to_string(), mesh, sys)
        }
        (Some(model), Some(_)) => {
            let (mesh, sys) = crate::model::load_system(model, None)?;
            (model.display().to_string(), mesh, sys)
        }
        (Some(_), None) => bail!("a MODEL needs its --controller CTRL.toml"),
        (None, Some(_)) => bail!("--controller needs a MODEL"),
    };
    timings.push(("model and assembly".into(), t.elapsed().as_secs_f64()));
    let summary = ModelSummary::of(&mesh, &plant);

    let t = Instant::now();
    let sets: NodeSets = crate::model::node_sets(&mesh);
    let spec = match &args.controller {
        Some(path) => load_controller_file(path, &sets)?,
        None => parse_controller(DEFAULT_CONTROLLER, DEFAULT_CONTROLLER_NAME, &sets)?,
    };
    // the geometry's rigid-body motions, deflated exactly from the
    // certificate's counts (as `dashpot certify` does)
    let rigid: Vec<Vec<f64>> = dashpot_fem::rigid::rigid_body_vectors(&mesh, &plant.dofs).into();
    let (plant, controller) = spec
        .build(plant)
        .context("the controller does not fit the model")?;
    let (cert, closed) = certify_design_with_rigid_body(
        &plant,
        &controller,
        Some(&rigid),
        &CertifyParams::default(),
    )?;
    timings.push((
        "closed loop and certificate".into(),
        t.elapsed().as_secs_f64(),
    ));
    tracing::info!("certificate: {} ({})", cert.verdict, cert.reason);
    let Some(closed) = closed else {
        bail!(
            "not certified, no closed loop to report on: {}",
            cert.reason
        );
    };

    // open loop: undamped modes K φ = λ M φ with the Sturm proof; modal
    // damping ratios ζ = φᵀDφ / (2ω) (exact for proportional damping)
    let t = Instant::now();
    // --modes counts flexible modes, so the solve asks for them plus the
    // model's zero-frequency modes: the geometric rigid motions its
    // stiffness annihilates (none when clamped, six for a free body), and,
    // when the solve finds more zero modes than those (a mechanism), once
    // more with the count it found. A fixed six (the free body's) put six
    // flexible modes too many in the tables of a clamped model.
    let free_motions = super::damped::rigid_null_vectors(&mesh, &plant.dofs, &plant)?.len();
    let open = open_loop_modes(&plant, args.modes, free_motions)?;
    timings.push(("open-loop modes".into(), t.elapsed().as_secs_f64()));
    let mut dphi = vec![0.0; plant.n()];
    let open_rows: Vec<ModeRow> = open
        .modes
        .iter()
        .map(|m| {
            let zeta = if m.rigid_body || m.omega_rad_s <= 0.0 {
                0.0
            } else {
                sparse::sym_matvec(plant.D.as_ref(), &m.vector, &mut dphi);
                let e: f64 = dphi.iter().zip(&m.vector).map(|(a, b)| a * b).sum();
                e / (2.0 * m.omega_rad_s)
            };
            ModeRow {
                index: m.index,
                frequency_hz: m.frequency_hz,
                damping_ratio: zeta,
                open_loop_damping_ratio: None,
                kind: if m.rigid_body {
                    ModeKind::RigidBody
                } else {
                    ModeKind::Elastic
                },
            }
        })
        .collect();
    let open_table = ModeTable {
        completeness: format!(
            "undamped modes by shift-invert Lanczos; Sturm count: found {} of {} eigenvalues below λ = {:.6e} (rad/s)²; {} rigid-body modes; ζ = φᵀDφ/(2ω)",
            open.completeness.found,
            open.completeness.expected,
            open.completeness.below_eigenvalue,
            open.rigid_body_modes
        ),
        rows: open_rows,
        overdamped: Vec::new(),
    };

    // closed loop: damped modes of (Mt, Dt, Kt) in second-order form
    let t = Instant::now();
    // the rigid motions the controller leaves free, deflated exactly (as
    // `dashpot modes --damped` does): their poles come out at λ = 0
    let rigid_body = super::damped::rigid_null_vectors(&mesh, &plant.dofs, &closed)?;
    let qep = closed_loop_modes(&closed, args.modes, rigid_body)?;
    timings.push(("closed-loop damped modes".into(), t.elapsed().as_secs_f64()));
    let flexible_open: Vec<&ModeRow> = open_table
        .rows
        .iter()
        .filter(|r| r.kind == ModeKind::Elastic)
        .collect();
    let mut closed_rows = Vec::new();
    let mut overdamped_rows = Vec::new();
    let mut closed_poles = Vec::new();
    for m in &qep.modes {
        if m.imag >= 0.0 {
            closed_poles.push((m.real, m.imag));
        }
        // |λ| below 1 mHz, or within the mode's error bound of λ = 0 (not
        // resolved in double precision), is a rigid-body motion the
        // controller does not hold; a real pole is an overdamped
        // (controller) mode, listed apart from the table's rows
        let kind = if is_rigid_pole(m) {
            ModeKind::RigidBody
        } else if m.kind == QepModeKind::Real {
            ModeKind::Overdamped
        } else {
            ModeKind::Elastic
        };
        // an oscillating closed-loop mode is paired with the nearest open-loop
        // mode within 10 % in frequency; otherwise it is new (a controller mode)
        let paired = (kind == ModeKind::Elastic)
            .then(|| {
                flexible_open
                    .iter()
                    .filter(|r| (r.frequency_hz - m.frequency_hz).abs() <= 0.1 * r.frequency_hz)
                    .min_by(|a, b| {
                        (a.frequency_hz - m.frequency_hz)
                            .abs()
                            .total_cmp(&(b.frequency_hz - m.frequency_hz).abs())
                    })
            })
            .flatten();
        let list = if kind == ModeKind::Overdamped {
            &mut overdamped_rows
        } else {
            &mut closed_rows
        };
        list.push(ModeRow {
            index: list.len() + 1,
            frequency_hz: m.frequency_hz,
            damping_ratio: m.damping_ratio,
            open_loop_damping_ratio: paired.map(|r| r.damping_ratio),
            kind,
        });
    }
    let closed_table = ModeTable {
        completeness: qep.info.completeness.statement.clone(),
        rows: closed_rows,
        overdamped: overdamped_rows,
    };
    let open_poles: Vec<(f64, f64)> = open_table
        .rows
        .iter()
        .map(|r| {
            let w = 2.0 * std::f64::consts::PI * r.frequency_hz;
            let z = r.damping_ratio.min(1.0);
            (-z * w, w * (1.0 - z * z).sqrt())
        })
        .collect();

    // FRF between the first actuator and the first sensor, open vs closed,
    // by the direct method (one complex-symmetric LDLᵀ of P(jω) per
    // frequency, guarded LU fallback): no modal truncation to state; the
    // refinement estimate says how many digits each curve holds
    let t = Instant::now();
    let mut frf_curves = Vec::new();
    let mut frf_label = "frequency responses".to_string();
    if plant.p() > 0 && plant.m() > 0 && !flexible_open.is_empty() {
        let f_lo = flexible_open.first().map_or(0.01, |r| r.frequency_hz) * 0.5;
        let f_hi = flexible_open.last().map_or(1.0, |r| r.frequency_hz) * 2.0;
        let omegas = frf::log_grid_hz(
            f_lo,
            f_hi,
            usize::try_from(args.frf_points).unwrap_or(usize::MAX),
        );
        let params = FrfParams {
            inputs: vec![Input::Actuator(0)],
            outputs: vec![Output::Sensor(0)],
            omegas,
        };
        let open_frf = frf::direct(&plant, &params).context("open-loop FRF")?;
        // the closed loop keeps the plant's B and H in its first n rows
        let closed_io = with_plant_channels(&closed, &plant);
        let closed_frf = frf::direct(&closed_io, &params).context("closed-loop FRF")?;
        frf_curves.push(FrfCurve {
            label: format!("{} → {}", plant.actuators[0].label, plant.sensors[0].label),
            frequency_hz: params
                .omegas
                .iter()
                .map(|w| w / (2.0 * std::f64::consts::PI))
                .collect(),
            open: open_frf.magnitude(0, 0),
            closed: closed_frf.magnitude(0, 0),
        });
        frf_label = format!(
            "frequency responses (2 × {} points, direct complex-symmetric LDLᵀ per frequency; nnz(L) = {} / {}; {} + {} frequencies redone by LU)",
            params.omegas.len(),
            open_frf.info.nnz_l,
            closed_frf.info.nnz_l,
            open_frf.info.lu_fallbacks,
            closed_frf.info.lu_fallbacks
        );
        for (which, h) in [("open", &open_frf), ("closed", &closed_frf)] {
            frf_label.push_str(&format!(
                "; {which} loop: {}",
                crate::commands::frf::direct_accuracy_line(h).trim_start_matches("direct: ")
            ));
        }
    }
    timings.push((frf_label, t.elapsed().as_secs_f64()));

    let mode_shapes = open
        .modes
        .iter()
        .filter(|m| !m.rigid_body)
        .take(args.shapes)
        .map(|m| mode_shape(&mesh, &plant, &m.vector, m.index, m.frequency_hz))
        .collect();

    let data = ReportData {
        title: format!("dashpot modal stability report — {source}"),
        model: ModelSection {
            source: source.clone(),
            nodes: summary.nodes,
            elements: summary.truss_elements + summary.frame_elements,
            dof: plant.n(),
            nnz: summary.nnz,
            total_mass: summary.total_mass,
            centre_of_mass: summary.centre_of_mass,
            controller_dof: controller.nc(),
            actuators: plant.actuators.iter().map(|c| c.label.clone()).collect(),
            sensors: plant.sensors.iter().map(|c| c.label.clone()).collect(),
        },
        certificate: Some(CertificateSection {
            verdict: cert.verdict.to_string(),
            reason: cert.reason.clone(),
            inertia: [
                ("Mt", cert.mass),
                ("Kt", cert.stiffness),
                ("Dt", cert.damping),
            ]
            .into_iter()
            .map(|(n, c)| (n.to_string(), c.positive, c.zero, c.negative))
            .collect(),
            uncontrolled_rigid_body_modes: cert.uncontrolled_rigid_body_modes,
        }),
        open_loop: open_table,
        closed_loop: closed_table,
        open_poles,
        closed_poles,
        frf: frf_curves,
        mode_shapes,
        controller_matrices: controller_matrices(&controller),
        timings,
    };

    // the HTML, JSON and Markdown go out together or not at all
    let html = dashpot_report::html::render(&data);
    let json = args
        .json
        .as_ref()
        .map(|_| serde_json::to_string_pretty(&data))
        .transpose()?;
    let md = args
        .md
        .as_ref()
        .map(|_| dashpot_report::markdown::render(&data));
    let mut files: Vec<(&std::path::Path, &[u8])> = vec![(&args.output, html.as_bytes())];
    for (path, text) in [(&args.json, &json), (&args.md, &md)] {
        if let (Some(p), Some(t)) = (path, text) {
            files.push((p, t.as_bytes()));
        }
    }
    dashpot_core::atomic::write_files_atomic(&files).map_err(|(path, e)| {
        anyhow::anyhow!(
            "{}: cannot write: {e} (no report file was written)",
            path.display()
        )
    })?;
    println!(
        "{}: {} — {} plant DOF + {} controller DOF, {} open / {} closed modes + {} real (overdamped) closed-loop pole(s); wrote {}",
        source,
        cert.verdict,
        plant.n(),
        controller.nc(),
        data.open_loop.rows.len(),
        data.closed_loop.rows.len(),
        data.closed_loop.overdamped.len(),
        args.output.display()
    );
    Ok(())
}

/// The lowest `flexible` flexible modes of the plant and every zero mode
/// below them: `flexible + zero` modes, `zero` the zero-frequency modes
/// expected (`free_motions`), raised to the count the solve finds when
/// that is more (a mechanism).
fn open_loop_modes(
    plant: &SecondOrderSystem,
    flexible: usize,
    free_motions: usize,
) -> anyhow::Result<dashpot_modal::ModalResult> {
    let mut zero = free_motions;
    loop {
        let open = dashpot_modal::solve(&plant.K, &plant.M, &ModalParams::lowest(flexible + zero))
            .context("open-loop modal solve")?;
        // the wanted flexible modes, or every mode of the model; otherwise
        // `rigid_body_modes > zero` (a mechanism): ask again for more
        let found = open.modes.len();
        if found - open.rigid_body_modes >= flexible
            || found < flexible + zero
            || found >= open.info.rank_bound
        {
            return Ok(open);
        }
        zero = open.rigid_body_modes;
    }
}

/// A closed-loop pole at λ = 0: a deflated rigid motion, `|λ|` below
/// 1 mHz, or within its error estimate of 0 (not resolved in double
/// precision): a rigid-body motion the controller does not hold.
fn is_rigid_pole(m: &dashpot_frequency::DampedMode) -> bool {
    m.rigid_body || m.frequency_hz < RIGID_HZ || m.omega <= m.error_estimate
}

/// The lowest `flexible` oscillatory closed-loop modes that are not
/// rigid-body poles ([`is_rigid_pole`]), with the rigid-body poles and
/// the real (overdamped) poles below the highest of them. The deflated
/// rigid motions `rigid_body` come out as that many poles at λ = 0; the
/// solve counts a real pole as a mode, so when the lowest modes hold
/// more rigid-body poles (a mechanism the controller leaves free) or real
/// poles (a virtual mass on a strong dashpot) than asked for, it is
/// repeated for that many more, until `flexible` oscillatory modes are
/// found or the solve has no more. Before, the real poles were counted
/// among the `flexible`, and the closed-loop table held fewer structural
/// modes than the open-loop one.
fn closed_loop_modes(
    closed: &SecondOrderSystem,
    flexible: usize,
    rigid_body: Vec<Vec<f64>>,
) -> anyhow::Result<dashpot_frequency::qep::QepResult> {
    let is_real =
        |m: &dashpot_frequency::DampedMode| !is_rigid_pole(m) && m.kind == QepModeKind::Real;
    let (mut zero, mut real) = (rigid_body.len(), 0);
    loop {
        let asked = flexible + zero + real;
        let mut qep = damped_modes(
            closed,
            &QepParams {
                n_modes: asked,
                rigid_body: rigid_body.clone(),
                ..Default::default()
            },
        )
        .context("closed-loop damped modes")?;
        let rigid_found = qep.modes.iter().filter(|m| is_rigid_pole(m)).count();
        let real_found = qep.modes.iter().filter(|m| is_real(m)).count();
        let oscillatory = qep.modes.len() - rigid_found - real_found;
        // enough oscillatory modes, no more to be had (fewer than asked),
        // or nothing to ask more for; otherwise ask again with the rigid
        // and real poles found counted in (at least one count grows, as
        // `oscillatory < flexible` with `asked` modes found)
        if oscillatory >= flexible
            || qep.modes.len() < asked
            || (rigid_found <= zero && real_found <= real)
        {
            // the lowest `flexible` oscillatory modes (a conjugate pair
            // counts once already), every rigid-body pole, and the real
            // poles up to the highest oscillatory mode kept (above it the
            // search is not complete); sorted by ω
            let top = qep
                .modes
                .iter()
                .filter(|m| !is_rigid_pole(m) && !is_real(m))
                .take(flexible)
                .last()
                .map(|m| m.omega);
            let mut kept = 0;
            qep.modes.retain(|m| {
                if is_rigid_pole(m) {
                    return true;
                }
                if is_real(m) {
                    return oscillatory < flexible || top.is_some_and(|t| m.omega <= t);
                }
                kept += 1;
                kept <= flexible
            });
            return Ok(qep);
        }
        zero = zero.max(rigid_found);
        real = real.max(real_found);
    }
}

/// The closed loop with the plant's actuator and sensor matrices padded by
/// zero rows/columns for the controller DOFs, so an FRF of the closed loop
/// is taken between the same physical channels.
pub(crate) fn with_plant_channels(
    closed: &SecondOrderSystem,
    plant: &SecondOrderSystem,
) -> SecondOrderSystem {
    let n = closed.n();
    let pad_b = |b: &SparseMat| -> SparseMat {
        let t: Vec<_> = sparse::entries(b).collect();
        sparse::from_triplets(n, b.ncols(), &t)
    };
    let pad_h = |h: &SparseMat| -> SparseMat {
        let t: Vec<_> = sparse::entries(h).collect();
        sparse::from_triplets(h.nrows(), n, &t)
    };
    let mut out = closed.clone();
    out.B = pad_b(&plant.B);
    out.Ha = pad_h(&plant.Ha);
    out.Hv = pad_h(&plant.Hv);
    out.Hd = pad_h(&plant.Hd);
    out.actuators = plant.actuators.clone();
    out.sensors = plant.sensors.clone();
    out
}

/// Line drawing of one mode: every element as a segment, displaced by the
/// mode's nodal translations scaled to 8 % of the model's extent.
fn mode_shape(
    mesh: &Mesh,
    plant: &SecondOrderSystem,
    phi: &[f64],
    index: usize,
    f: f64,
) -> ModeShape {
    let u = dashpot_io::vtu::nodal_field(mesh, &plant.dofs, phi);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for n in &mesh.nodes {
        for c in 0..3 {
            lo[c] = lo[c].min(n.x[c]);
            hi[c] = hi[c].max(n.x[c]);
        }
    }
    let extent = (0..3).map(|c| hi[c] - lo[c]).fold(0.0f64, f64::max);
    let umax = u
        .iter()
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .fold(0.0f64, f64::max);
    let scale = if umax > 0.0 {
        0.08 * extent / umax
    } else {
        0.0
    };
    let at = |i: usize, s: f64| -> [f64; 3] {
        let x = mesh.nodes[i].x;
        [x[0] + s * u[i][0], x[1] + s * u[i][1], x[2] + s * u[i][2]]
    };
    ModeShape {
        title: format!("mode {index}: {f:.4} Hz"),
        undeformed: mesh
            .elements
            .iter()
            .map(|e| [at(e.nodes[0], 0.0), at(e.nodes[1], 0.0)])
            .collect(),
        deformed: mesh
            .elements
            .iter()
            .map(|e| [at(e.nodes[0], scale), at(e.nodes[1], scale)])
            .collect(),
    }
}

fn controller_matrices(c: &Controller) -> Vec<NamedMatrix> {
    [
        ("Mc", &c.Mc),
        ("Dc", &c.Dc),
        ("Kc", &c.Kc),
        ("Bc", &c.Bc),
        ("Hdc", &c.Hdc),
        ("Hvc", &c.Hvc),
        ("Hac", &c.Hac),
        ("G", &c.G),
    ]
    .into_iter()
    .filter(|(_, m)| m.nrows() > 0 && m.ncols() > 0)
    .map(|(name, m)| NamedMatrix {
        name: name.to_string(),
        rows: m.nrows(),
        cols: m.ncols(),
        entries: sparse::entries(m).filter(|e| e.2 != 0.0).collect(),
    })
    .collect()
}
