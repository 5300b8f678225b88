//! `dashpot tune MODEL --at NODE:DIR --mass KG --band LO:HI [--topology
//! relative|grounded] [--modes N] [--response NODE:DIR] [-o CTRL.toml]
//! [--json FILE]`: tunes a one-DOF virtual vibration absorber (paper
//! Example 1, Case 3; `dashpot_frequency::absorber`) hung on plant DOF
//! `--at`, to minimise the peak of `|X/F|` over the band (Hz), for the
//! force on `--at` and the displacement of `--response` (default `--at`).
//!
//! The plant's receptances come from its undamped modes
//! (`dashpot-modal`, rigid-body modes included, with a residual
//! correction: `UndampedModalReceptance`) or, for models of at most
//! [`EXACT_MAX_DOF`] DOF when `--modes` is not given, exactly
//! (`DenseReceptance`). The tuned design is then checked by an independent
//! computation: a direct sparse FRF (`frf::direct`) of the assembled
//! `(n+1)`-DOF closed loop (`Absorber::close_loop`) on a grid over the band
//! and a fine grid around the tuned peak. The controller is written in the
//! physical form of `models/controllers/*.toml`, so `dashpot certify` and
//! `dashpot report` read it.
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use dashpot_core::{Direction, NodeId, SecondOrderSystem};
use dashpot_fem::Mesh;
use dashpot_frequency::absorber::{
    band_peak, closed_loop_magnitude, dense_undamped_modes, tune, Absorber, DenHartog,
    DenseReceptance, Receptance, Topology, TuneParams, TuneResult, UndampedModalReceptance,
};
use dashpot_frequency::frf::{direct, FrfParams, Input, Output, Quantity};
use dashpot_modal::ModalParams;
use serde_json::json;

/// Models up to this many DOF get exact receptances (dense `2n × 2n`
/// Hessenberg form) unless `--modes` is given.
pub const EXACT_MAX_DOF: usize = 32;

/// Most frequencies of each grid of the direct check (as `report --frf-points`).
const MAX_CHECK_POINTS: usize = 100_000;

/// Default number of modes of the modal receptance model.
const DEFAULT_MODES: usize = 20;

/// Where the absorber's dashpot connects.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum TopologyArg {
    /// Between the plant DOF and the virtual mass (classical tuned mass
    /// damper, needs velocity sensing; Den Hartog's optimum applies).
    Relative,
    /// From the virtual mass to virtual ground (Eq. 32, displacement
    /// sensing only).
    Grounded,
}

impl From<TopologyArg> for Topology {
    fn from(t: TopologyArg) -> Topology {
        match t {
            TopologyArg::Relative => Topology::Relative,
            TopologyArg::Grounded => Topology::Grounded,
        }
    }
}

/// Arguments of `dashpot tune`.
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// The plant: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// Attachment (and excitation) DOF: a node number or a one-node set
    /// name (`dashpot info` lists the sets) and a direction, e.g. `12:uz`
    /// or `lab_end:uz`.
    #[arg(long, value_name = "NODE:DIR")]
    pub at: String,
    /// Absorber (virtual) mass budget mc in kg: positive and at most the
    /// plant's total mass (as `dashpot info` reports it); usual absorbers
    /// are a few percent of the targeted mode's effective mass.
    #[arg(long, value_name = "KG")]
    pub mass: f64,
    /// Frequency band LO:HI in Hz over which the peak is minimised (HI at most 1e15).
    #[arg(long, value_name = "LO:HI")]
    pub band: String,
    /// Where the absorber's dashpot connects.
    #[arg(long, value_enum, default_value_t = TopologyArg::Relative)]
    pub topology: TopologyArg,
    /// Undamped modes in the modal receptance model (default 20; models
    /// of at most 32 DOF use exact receptances unless this is given).
    #[arg(long, value_name = "N")]
    pub modes: Option<usize>,
    /// Response DOF (displacement, same form as `--at`), default the
    /// attachment DOF.
    #[arg(long, value_name = "NODE:DIR")]
    pub response: Option<String>,
    /// Write the tuned controller (physical form) to this TOML file.
    #[arg(short, long, value_name = "CTRL.toml")]
    pub output: Option<PathBuf>,
    /// Write the tuning result and the direct check as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Frequencies of the direct check, per grid (one over the band, one
    /// fine grid within ±2 % of the tuned peak): 3 to 100000.
    #[arg(long, value_name = "N", default_value_t = 60)]
    pub check_points: usize,
}

/// A resolved `NODE:DIR`.
#[derive(Clone, Copy, Debug)]
struct Location {
    node: NodeId,
    dir: Direction,
    index: usize,
}

/// Parses and resolves `NODE:DIR` against the mesh and the DOF map.
fn locate(
    text: &str,
    flag: &str,
    model: &Path,
    mesh: &Mesh,
    sys: &SecondOrderSystem,
) -> anyhow::Result<Location> {
    let Some((node, dir)) = text.split_once(':') else {
        bail!("{flag} {text:?}: expected NODE:DIR, e.g. 12:uz or lab_end:uz");
    };
    let (node, dir, index) = crate::model::node_dof(mesh, sys, node, dir)
        .with_context(|| format!("{flag} {text:?} ({})", model.display()))?;
    Ok(Location { node, dir, index })
}

/// `LO:HI` in Hz, `0 < LO < HI ≤ 10¹⁵` ([`crate::hz::MAX_HZ`]: above it
/// `--band 0.1:1e300` was refused as "the closed-loop receptance of every
/// design tried is not finite", blaming `--mass`).
fn parse_band(text: &str) -> anyhow::Result<(f64, f64)> {
    let parsed = text
        .split_once(':')
        .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)));
    match parsed {
        Some((lo, hi)) if lo > 0.0 && hi > lo && hi.is_finite() => {
            crate::hz::check_max("--band", text.trim(), hi)?;
            Ok((lo, hi))
        }
        _ => bail!("--band {text:?}: expected LO:HI in Hz with 0 < LO < HI, e.g. 0.1:0.3"),
    }
}

/// One undamped mode `K φ = ω² M φ`, `φᵀMφ = 1`.
#[derive(Clone, Debug)]
struct PlantMode {
    /// 1-based.
    index: usize,
    eigenvalue: f64,
    omega: f64,
    rigid_body: bool,
    vector: Vec<f64>,
}

/// The plant's undamped modes and whether they are all of them.
struct PlantModes {
    modes: Vec<PlantMode>,
    /// Every finite eigenvalue is in `modes`.
    complete: bool,
    source: &'static str,
}

impl PlantModes {
    /// All modes of a small plant, dense (`M > 0`).
    fn dense(plant: &SecondOrderSystem) -> anyhow::Result<PlantModes> {
        let (lam, vecs) = dense_undamped_modes(plant, EXACT_MAX_DOF)?;
        let top = lam.iter().copied().fold(0.0, f64::max);
        let modes = lam
            .into_iter()
            .zip(vecs)
            .enumerate()
            .map(|(j, (l, v))| PlantMode {
                index: j + 1,
                eigenvalue: l,
                omega: l.max(0.0).sqrt(),
                // rounding level of a zero eigenvalue of the dense problem
                rigid_body: l.abs() <= 1e-10 * top,
                vector: v,
            })
            .collect();
        Ok(PlantModes {
            modes,
            complete: true,
            source: "dense",
        })
    }

    /// The `count` lowest modes by shift-invert Lanczos (`dashpot-modal`,
    /// with its Sturm-count proof).
    fn sparse(plant: &SecondOrderSystem, count: usize, model: &Path) -> anyhow::Result<PlantModes> {
        // finite eigenvalues: at most n minus the massless (zero-diagonal) DOFs
        let finite = plant.n()
            - dashpot_core::sparse::diagonal(&plant.M)
                .iter()
                .filter(|&&d| d == 0.0)
                .count();
        let r = dashpot_modal::solve(&plant.K, &plant.M, &ModalParams::lowest(count.min(finite)))
            .with_context(|| format!("{}: modal solve failed", model.display()))?;
        let complete = r.modes.len() >= finite;
        let modes = r
            .modes
            .into_iter()
            .map(|m| PlantMode {
                index: m.index,
                // a zero mode's computed λ is rounding (dashpot-modal's test:
                // |λ| at the level of its own vector); physically it is 0
                eigenvalue: if m.rigid_body { 0.0 } else { m.eigenvalue },
                omega: m.omega_rad_s,
                rigid_body: m.rigid_body,
                vector: m.vector,
            })
            .collect();
        Ok(PlantModes {
            modes,
            complete,
            source: "dashpot-modal",
        })
    }

    fn rigid_body_modes(&self) -> usize {
        self.modes.iter().filter(|m| m.rigid_body).count()
    }
}

/// The mode an absorber is tuned to: a flexible mode of the plant and its
/// effective mass at the attachment, `m_eff = 1/φ(b)²` (M-normalised φ):
/// the mass of the SDOF whose receptance at `b` is that mode's term.
#[derive(Clone, Copy, Debug)]
struct Target {
    index: usize,
    omega: f64,
    m_eff: f64,
}

/// Runs `dashpot tune`.
pub fn run(args: &TuneArgs) -> anyhow::Result<()> {
    crate::output::reads([Some(args.model.as_path())]);
    crate::output::check_files([
        ("-o", args.output.as_deref()),
        ("--json", args.json.as_deref()),
    ])?;
    crate::output::check_format_opt(
        "-o",
        args.output.as_deref(),
        "a controller spec (TOML)",
        &["toml"],
    )?;
    crate::output::check_format_opt("--json", args.json.as_deref(), "JSON", &["json"])?;
    if !(args.mass > 0.0 && args.mass.is_finite()) {
        bail!(
            "--mass {}: the absorber mass must be positive (kg)",
            crate::given::shown("mass", args.mass)
        );
    }
    let band_hz = parse_band(&args.band)?;
    let band = (2.0 * PI * band_hz.0, 2.0 * PI * band_hz.1);
    if !(3..=MAX_CHECK_POINTS).contains(&args.check_points) {
        bail!(
            "--check-points {}: must be 3 to {MAX_CHECK_POINTS} (one sparse factorization per point and grid)",
            crate::given::shown("check_points", args.check_points)
        );
    }
    if args.modes == Some(0) {
        bail!("--modes must be at least 1");
    }
    let (mesh, plant) = crate::model::load_system(&args.model, None)?;
    plant
        .validate_structure()
        .with_context(|| format!("{}: invalid system", args.model.display()))?;
    // an absorber heavier than the whole structure is not an absorber (and
    // 1e30 kg only makes the closed loop's numbers meaningless)
    let (total_mass, _) = dashpot_fem::summary::mass_properties(&mesh);
    if total_mass > 0.0 && args.mass > total_mass {
        bail!(
            "--mass {} kg exceeds the total mass of {} ({total_mass:.6e} kg): \
             an absorber is a fraction of the structure it damps \
             (usually a few percent of the targeted mode's effective mass)",
            crate::given::shown("mass", args.mass),
            args.model.display()
        );
    }
    let at = locate(&args.at, "--at", &args.model, &mesh, &plant)?;
    let resp = match &args.response {
        Some(r) => locate(r, "--response", &args.model, &mesh, &plant)?,
        None => at,
    };
    drop(mesh);
    let n = plant.n();
    let exact = args.modes.is_none() && n <= EXACT_MAX_DOF;
    let modes = if exact {
        PlantModes::dense(&plant)?
    } else {
        PlantModes::sparse(&plant, args.modes.unwrap_or(DEFAULT_MODES), &args.model)?
    };
    let top = modes.modes.last().map_or(0.0, |m| m.omega);
    if !modes.complete && band.1 > top {
        bail!(
            "--band {} Hz reaches above the {} modes computed (highest {:.6} Hz): \
             modes in the band would be missing; raise --modes",
            // as typed: `{}` of 1e-320 is a 320-digit decimal
            args.band.trim(),
            modes.modes.len(),
            top / (2.0 * PI)
        );
    }
    let dofs = [at.index, at.index, resp.index];
    let receptance: Box<dyn Receptance> = if exact {
        Box::new(DenseReceptance::new(&plant, dofs, EXACT_MAX_DOF)?)
    } else {
        let lam: Vec<f64> = modes.modes.iter().map(|m| m.eigenvalue).collect();
        let vecs: Vec<&[f64]> = modes.modes.iter().map(|m| &m.vector[..]).collect();
        // the classical static correction for a supported plant; below
        // zero (at −ω_lo²) when rigid-body modes make K singular
        let sigma = if modes.rigid_body_modes() == 0 {
            0.0
        } else {
            -band.0 * band.0
        };
        Box::new(UndampedModalReceptance::new(
            &plant, &lam, &vecs, sigma, dofs,
        )?)
    };
    let untreated = band_peak(
        &|w| receptance.receptances(num_complex::Complex64::new(0.0, w))[3].norm(),
        band,
        800,
    );
    let target = target_mode(&modes, at.index, band, untreated.1).with_context(|| {
        format!(
            "--band {} Hz contains none of the {} flexible modes computed ({})",
            args.band.trim(),
            modes.modes.iter().filter(|m| !m.rigid_body).count(),
            mode_list(&modes)
        )
    })?;
    let topology: Topology = args.topology.into();
    let dh = DenHartog::new(args.mass / target.m_eff);
    let start = dh.absorber(args.mass, target.omega, topology);
    let t0 = std::time::Instant::now();
    let tuned = tune(
        receptance.as_ref(),
        &TuneParams {
            mass: args.mass,
            band,
            topology,
            initial: Some((start.kc, start.dc)),
            ..Default::default()
        },
    )?;
    let tune_seconds = t0.elapsed().as_secs_f64();
    let check = direct_check(
        &plant,
        receptance.as_ref(),
        &tuned,
        dofs,
        band,
        args.check_points,
    )?;

    let summary = Summary {
        args,
        at,
        resp,
        n,
        exact,
        modes: &modes,
        target,
        dh,
        start,
        tuned: &tuned,
        check: &check,
        tune_seconds,
    };
    summary.print();
    // nothing is written before every computation has succeeded
    if let Some(path) = &args.output {
        let text = controller_toml(&summary);
        dashpot_core::atomic::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
            .with_context(|| format!("{}: cannot write the controller", path.display()))?;
        println!("controller written to {}", path.display());
    }
    if let Some(path) = &args.json {
        let doc = summary.json();
        dashpot_core::atomic::write_atomic(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &doc)?;
            std::io::Write::write_all(w, b"\n")
        })
        .with_context(|| format!("{}: cannot write JSON", path.display()))?;
    }
    if !tuned.converged {
        tracing::warn!(
            "the Nelder-Mead search stopped at its budget of {} evaluations before converging",
            tuned.evaluations
        );
    }
    Ok(())
}

/// The flexible mode in the band nearest to the untreated band peak at
/// `omega_peak`.
fn target_mode(modes: &PlantModes, at: usize, band: (f64, f64), omega_peak: f64) -> Option<Target> {
    modes
        .modes
        .iter()
        .filter(|m| !m.rigid_body && m.omega >= band.0 && m.omega <= band.1)
        .filter(|m| m.vector[at] != 0.0)
        .min_by(|a, b| {
            (a.omega - omega_peak)
                .abs()
                .total_cmp(&(b.omega - omega_peak).abs())
        })
        .map(|m| Target {
            index: m.index,
            omega: m.omega,
            m_eff: 1.0 / (m.vector[at] * m.vector[at]),
        })
}

fn mode_list(modes: &PlantModes) -> String {
    let list: Vec<String> = modes
        .modes
        .iter()
        .filter(|m| !m.rigid_body)
        .take(8)
        .map(|m| format!("{:.6}", m.omega / (2.0 * PI)))
        .collect();
    format!("{} Hz", list.join(", "))
}

/// The tuned design against a direct FRF of the assembled closed loop.
struct Check {
    points: usize,
    /// `max |H_direct|` over both grids and where.
    direct_peak: f64,
    direct_peak_omega: f64,
    /// `(max_grid |H_direct| − tuned peak) / tuned peak`.
    peak_relative_difference: f64,
    /// `max |H_model − H_direct| / |H_direct|` on the grids.
    max_pointwise_relative: f64,
    seconds: f64,
}

fn direct_check(
    plant: &SecondOrderSystem,
    model: &dyn Receptance,
    tuned: &TuneResult,
    [at, excite, respond]: [usize; 3],
    band: (f64, f64),
    points: usize,
) -> anyhow::Result<Check> {
    let t0 = std::time::Instant::now();
    let closed = tuned.absorber.close_loop(plant, at)?;
    let (lo, hi) = (band.0.ln(), band.1.ln());
    let mut omegas: Vec<f64> = (0..points)
        .map(|i| (lo + (hi - lo) * i as f64 / (points - 1) as f64).exp())
        .collect();
    let (a, b) = (
        (tuned.peak_omega * 0.98).max(band.0),
        (tuned.peak_omega * 1.02).min(band.1),
    );
    omegas.extend((0..points).map(|i| a + (b - a) * i as f64 / (points - 1) as f64));
    let h = direct(
        &closed,
        &FrfParams {
            inputs: vec![Input::Dof(excite)],
            outputs: vec![Output::Dof(respond, Quantity::Displacement)],
            omegas: omegas.clone(),
        },
    )
    .context("direct FRF of the closed loop")?;
    let mut out = Check {
        points: omegas.len(),
        direct_peak: 0.0,
        direct_peak_omega: f64::NAN,
        peak_relative_difference: 0.0,
        max_pointwise_relative: 0.0,
        seconds: 0.0,
    };
    for (f, &w) in omegas.iter().enumerate() {
        let d = h.get(f, 0, 0).norm();
        let m = closed_loop_magnitude(model, &tuned.absorber, w);
        out.max_pointwise_relative = out.max_pointwise_relative.max((m - d).abs() / d);
        if d > out.direct_peak {
            out.direct_peak = d;
            out.direct_peak_omega = w;
        }
    }
    out.peak_relative_difference = (out.direct_peak - tuned.peak) / tuned.peak;
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// Everything `dashpot tune` reports.
struct Summary<'a> {
    args: &'a TuneArgs,
    at: Location,
    resp: Location,
    n: usize,
    exact: bool,
    modes: &'a PlantModes,
    target: Target,
    dh: DenHartog,
    start: Absorber,
    tuned: &'a TuneResult,
    check: &'a Check,
    tune_seconds: f64,
}

impl Summary<'_> {
    fn method(&self) -> String {
        if self.exact {
            format!("exact (dense Hessenberg form of all {} DOF)", self.n)
        } else {
            format!(
                "{} undamped modes ({} rigid-body; {}) + residual correction, modal damping phi^T D phi",
                self.modes.modes.len(),
                self.modes.rigid_body_modes(),
                self.modes.source
            )
        }
    }

    /// `k_eff = ω² m_eff` of the targeted mode.
    fn k_eff(&self) -> f64 {
        self.target.omega * self.target.omega * self.target.m_eff
    }

    /// `(ω_a/ω_p, dc/(2 mc ω_p))` of an absorber against the target.
    fn ratios(&self, a: &Absorber) -> (f64, f64) {
        let wp = self.target.omega;
        ((a.kc / a.mc).sqrt() / wp, a.dc / (2.0 * a.mc * wp))
    }

    fn print(&self) {
        let t = &self.target;
        let a = &self.tuned.absorber;
        let hz = |w: f64| w / (2.0 * PI);
        println!(
            "plant {} DOF; absorber at node {} {}, force at node {} {}, response node {} {}",
            self.n,
            self.at.node,
            self.at.dir,
            self.at.node,
            self.at.dir,
            self.resp.node,
            self.resp.dir
        );
        println!("receptances: {}", self.method());
        println!(
            "targeted mode {}: {:.6} Hz, effective mass at node {} {} m_eff = 1/phi^2 = {:.6e} kg \
             (k_eff = {:.6e} N/m), mass ratio mu = mc/m_eff = {:.6}",
            t.index,
            hz(t.omega),
            self.at.node,
            self.at.dir,
            t.m_eff,
            self.k_eff(),
            self.dh.mass_ratio
        );
        let (f, z) = self.ratios(a);
        println!(
            "tuned ({:?}): mc = {:.6e} kg, kc = {:.6e} N/m, dc = {:.6e} N s/m",
            a.topology, a.mc, a.kc, a.dc
        );
        println!(
            "  frequency ratio sqrt(kc/mc)/omega_p = {f:.6}, damping ratio dc/(2 mc omega_p) = {z:.6}"
        );
        println!(
            "band {:.6}..{:.6} Hz peak |X/F|: before {:.6e} m/N, after {:.6e} m/N at {:.6} Hz ({})",
            self.args_band().0,
            self.args_band().1,
            self.tuned.untreated_peak,
            self.tuned.peak,
            hz(self.tuned.peak_omega),
            if self.tuned.untreated_peak > 1e6 * self.tuned.peak {
                "the untreated peak is an undamped resonance, bounded only by rounding".to_string()
            } else {
                format!("{:.2}x lower", self.tuned.untreated_peak / self.tuned.peak)
            }
        );
        println!(
            "  {} objective evaluations, {}, {:.2} s",
            self.tuned.evaluations,
            if self.tuned.converged {
                "converged"
            } else {
                "NOT converged"
            },
            self.tune_seconds
        );
        let (fs, zs) = self.ratios(&self.start);
        println!(
            "Den Hartog reference (relative dashpot, undamped SDOF of mass m_eff and frequency of mode {}): \
             frequency ratio 1/(1+mu) = {:.6}, damping ratio sqrt(3mu/(8(1+mu)^3)) = {:.6}, \
             peak sqrt(1+2/mu)/k_eff = {:.6e} m/N",
            t.index,
            fs,
            zs,
            self.dh.peak_ratio / self.k_eff()
        );
        println!(
            "  tuned/reference: frequency ratio {:.6}, damping ratio {:.6}, peak {:.6} \
             (Den Hartog's own design: peak {:.6e} m/N)",
            f / self.dh.frequency_ratio,
            z / self.dh.damping_ratio,
            self.tuned.peak * self.k_eff() / self.dh.peak_ratio,
            self.tuned.initial_peak
        );
        if self.tuned.absorber.topology == Topology::Grounded {
            println!(
                "  note: with the dashpot to virtual ground the band peak has no positive lower bound \
                 (kc, dc -> infinity approach a skyhook damper on m + mc), so the design is the local \
                 optimum reached from Den Hartog's start; Den Hartog's optimum is for the relative dashpot"
            );
        }
        // a peak on the band's edge is not the targeted mode's: the
        // response there is set by what lies outside the band (the
        // rigid-body mass line of a free-floating plant, a neighbouring
        // mode), which no absorber on this mode lowers, so "x lower" and
        // the design say little about the mode
        let (lo, hi) = self.args_band();
        let f_peak = hz(self.tuned.peak_omega);
        if let Some(edge) = [("lower", lo), ("upper", hi)]
            .into_iter()
            .find(|(_, e)| (f_peak - e).abs() <= 1e-3 * e)
            .map(|(name, _)| name)
        {
            println!(
                "  note: the band peak lies on the band's {edge} edge ({f_peak:.6} Hz), not at the targeted mode: \
                 the response there comes from outside the band (rigid-body motion, a neighbouring mode) and the \
                 absorber cannot lower it; narrow --band around the mode ({:.6} Hz) to tune against the mode's own peak",
                hz(t.omega)
            );
        }
        if self.resp.index != self.at.index {
            println!(
                "  note: Den Hartog's reference is for the collocated response; this one is not"
            );
        }
        let c = self.check;
        println!(
            "check by direct FRF of the assembled {}-DOF closed loop at {} frequencies ({:.2} s): \
             peak {:.6e} m/N at {:.6} Hz, {:+.3e} relative to the tuned peak; \
             model vs direct max pointwise difference {:.3e}",
            self.n + 1,
            c.points,
            c.seconds,
            c.direct_peak,
            hz(c.direct_peak_omega),
            c.peak_relative_difference,
            c.max_pointwise_relative
        );
    }

    fn args_band(&self) -> (f64, f64) {
        parse_band(&self.args.band).unwrap_or((f64::NAN, f64::NAN))
    }

    fn json(&self) -> serde_json::Value {
        let a = &self.tuned.absorber;
        let (f, z) = self.ratios(a);
        let (fs, zs) = self.ratios(&self.start);
        let c = self.check;
        json!({
            "model": self.args.model.display().to_string(),
            "dof": self.n,
            "attachment": {"node": self.at.node, "dir": self.at.dir.to_string()},
            "response": {"node": self.resp.node, "dir": self.resp.dir.to_string()},
            "band_hz": [self.args_band().0, self.args_band().1],
            "receptances": self.method(),
            "exact": self.exact,
            "targeted_mode": {
                "index": self.target.index,
                "frequency_hz": self.target.omega / (2.0 * PI),
                "effective_mass": self.target.m_eff,
                "effective_stiffness": self.k_eff(),
            },
            "tuned": {
                "topology": a.topology,
                "mc": a.mc, "kc": a.kc, "dc": a.dc,
                "frequency_ratio": f,
                "damping_ratio": z,
                "peak": self.tuned.peak,
                "peak_frequency_hz": self.tuned.peak_omega / (2.0 * PI),
                "untreated_peak": self.tuned.untreated_peak,
                "evaluations": self.tuned.evaluations,
                "converged": self.tuned.converged,
                "seconds": self.tune_seconds,
            },
            "den_hartog": {
                "mass_ratio": self.dh.mass_ratio,
                "frequency_ratio": fs,
                "damping_ratio": zs,
                "peak": self.dh.peak_ratio / self.k_eff(),
                "kc": self.start.kc,
                "dc": self.start.dc,
                "design_peak": self.tuned.initial_peak,
            },
            "check": {
                "method": "frf::direct on Absorber::close_loop",
                "frequencies": c.points,
                "direct_peak": c.direct_peak,
                "direct_peak_frequency_hz": c.direct_peak_omega / (2.0 * PI),
                "peak_relative_difference": c.peak_relative_difference,
                "max_pointwise_relative": c.max_pointwise_relative,
                "seconds": c.seconds,
            },
        })
    }
}

/// The tuned absorber in the physical form of `models/controllers/*.toml`
/// (`crates/control/src/spec.rs`). `{:?}` keeps every f64 a TOML float
/// that round-trips exactly.
fn controller_toml(s: &Summary<'_>) -> String {
    let a = &s.tuned.absorber;
    let (lo, hi) = s.args_band();
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Virtual vibration absorber (paper Example 1, Case 3) tuned by `dashpot tune`"
    );
    let _ = writeln!(
        t,
        "# for {} at node {} {}, band {lo}..{hi} Hz.",
        s.args.model.display(),
        s.at.node,
        s.at.dir
    );
    let _ = writeln!(
        t,
        "# Band peak |X/F| {:.6e} -> {:.6e} m/N (direct check of the closed loop: {:.6e} m/N).",
        s.tuned.untreated_peak, s.tuned.peak, s.check.direct_peak
    );
    let _ = writeln!(
        t,
        "# Dashpot {}.",
        match a.topology {
            Topology::Relative => "between the port and the virtual mass (velocity sensing)",
            Topology::Grounded => "from the virtual mass to virtual ground (Eq. 32)",
        }
    );
    let _ = writeln!(
        t,
        "\n[[port]]\nname = \"at\"\nnode = {}\ndir = \"{}\"",
        s.at.node, s.at.dir
    );
    let _ = writeln!(t, "\n[[mass]]\nname = \"mc\"\nmass = {:?}", a.mc);
    let _ = writeln!(
        t,
        "\n[[spring]]\nbetween = [\"at\", \"mc\"]\nk = {:?}",
        a.kc
    );
    let ends = match a.topology {
        Topology::Relative => "[\"at\", \"mc\"]",
        Topology::Grounded => "[\"mc\", \"ground\"]",
    };
    let _ = writeln!(t, "\n[[dashpot]]\nbetween = {ends}\nc = {:?}", a.dc);
    t
}
