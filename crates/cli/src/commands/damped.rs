//! `dashpot modes MODEL [--controller CTRL.toml] --damped [--count N]
//! [--json FILE]`: the lowest damped modes `(λ²M + λD + K) φ = 0` of the
//! plant, or of the closed loop `(Mt, Dt, Kt)` (Eq. 12) when a controller is
//! given, by TOAR shift-invert in second-order form
//! (`dashpot_frequency::qep`). The JSON is the modal JSON with, per mode,
//! `"real"`, `"imag"` (`λ = real + i·imag`, rad/s, `imag ≥ 0`: a conjugate
//! pair is one mode) and `"damping_ratio"` (`ζ = −Re λ / |λ|`).
use std::path::Path;

use anyhow::{bail, Context};
use dashpot_frequency::qep::{damped_modes, ModeKind, QepParams, QepResult, QepStatus};
use serde_json::json;

use super::modes::ModesArgs;

/// Below this `|λ|/2π` a damped mode is reported as a rigid-body motion
/// (the same threshold as `dashpot report`).
const RIGID_HZ: f64 = 1e-3;

/// A rigid-body pole: from the deflated rigid motions (or a real mode
/// mostly in their span, [`dashpot_frequency::DampedMode::rigid_body`]);
/// without deflated motions, `|λ|` below 1 mHz or not resolved from
/// `λ = 0` in double precision (`|λ|` within the mode's error estimate).
fn is_rigid(m: &dashpot_frequency::DampedMode, deflated: bool) -> bool {
    m.rigid_body || (!deflated && (m.frequency_hz < RIGID_HZ || m.omega <= m.error_estimate))
}

/// The geometry's rigid-body motions that are null vectors of `sys.K` to
/// rounding, extended over the controller DOFs (`v_c = −A_cc⁺ A_cp v_p`),
/// with the acceptance test of `dashpot certify` (same parameters): the
/// vectors `dashpot modes --damped` deflates (`QepParams::rigid_body`).
pub fn rigid_null_vectors(
    mesh: &dashpot_fem::Mesh,
    plant_dofs: &dashpot_core::DofMap,
    sys: &dashpot_core::SecondOrderSystem,
) -> anyhow::Result<Vec<Vec<f64>>> {
    let candidates: Vec<Vec<f64>> = dashpot_fem::rigid::rigid_body_vectors(mesh, plant_dofs).into();
    if candidates.is_empty() {
        return Ok(candidates);
    }
    let ns = dashpot_control::certify::stiffness_null_space(
        &sys.K,
        &sys.M,
        &candidates,
        &dashpot_control::certify::CertifyParams::default(),
    )
    .context("rigid-body motions: null-space test")?;
    Ok(ns.vectors)
}

/// Runs `dashpot modes --damped`.
pub fn run(args: &ModesArgs) -> anyhow::Result<()> {
    if args.min_freq.is_some() || args.max_freq.is_some() {
        bail!("--damped takes --count N (the N lowest damped modes), not a frequency band");
    }
    if args.vtu.is_some() {
        bail!("--vtu writes real mode shapes; it is not available with --damped (complex modes)");
    }
    let count = args.count.unwrap_or(10);
    if count == 0 {
        bail!("--count must be at least 1");
    }
    let (mesh, plant) = crate::model::load_system(&args.model, args.mass.map(Into::into))?;
    plant
        .validate_structure()
        .with_context(|| format!("{}: invalid system", args.model.display()))?;
    let plant_dofs = plant.dofs.clone();
    let (sys, controller_dof) = match &args.controller {
        None => (plant, 0),
        Some(path) => {
            let (_, controller, closed) =
                crate::model::close_with_controller_file(&mesh, plant, path, &args.model)?;
            (closed, controller.nc())
        }
    };
    let rigid_body = rigid_null_vectors(&mesh, &plant_dofs, &sys)?;
    drop((mesh, plant_dofs));
    let result = damped_modes(
        &sys,
        &QepParams {
            n_modes: count,
            rigid_body,
            max_restarts: args
                .max_restarts
                .unwrap_or(QepParams::default().max_restarts),
            ..Default::default()
        },
    )
    .with_context(|| format!("{}: damped-mode solve failed", args.model.display()))?;
    print_table(&result);
    // a solve that ran out of restarts is a failure: no JSON at all (a
    // document of the modes that did converge replaced the last good one
    // and looked like a result to whoever read it without the exit code)
    if result.info.status == QepStatus::MaxRestarts {
        bail!(
            "{}: the damped-mode solve did not converge within {} restarts (--max-restarts): only {} of {} modes met the tolerance{}",
            args.model.display(),
            result.info.restarts,
            result.modes.len(),
            count,
            match &args.json {
                Some(path) => format!("; {} not written", path.display()),
                None => String::new(),
            }
        );
    }
    if let Some(path) = &args.json {
        write_json(path, &result, controller_dof)?;
    }
    Ok(())
}

fn kind_name(m: &dashpot_frequency::DampedMode, deflated: bool) -> &'static str {
    if is_rigid(m, deflated) {
        "rigid body"
    } else if m.kind == ModeKind::Real {
        "real"
    } else {
        "oscillatory"
    }
}

fn print_table(r: &QepResult) {
    println!(
        "{:>5} {:>14} {:>14} {:>14} {:>14} {:>11} {:>10} {:>10}  kind",
        "mode", "f [Hz]", "ω [rad/s]", "Re λ", "Im λ", "ζ", "bwd err", "|δλ| est"
    );
    for (i, m) in r.modes.iter().enumerate() {
        println!(
            "{:>5} {:>14.6} {:>14.6} {:>14.6e} {:>14.6e} {:>11.4e} {:>10.1e} {:>10.1e}  {}",
            i + 1,
            m.frequency_hz,
            m.omega,
            m.real,
            m.imag,
            m.damping_ratio,
            m.backward_error,
            m.error_estimate,
            kind_name(m, r.info.deflation.is_some())
        );
    }
    let i = &r.info;
    println!("completeness: {}", i.completeness.statement);
    println!(
        "{} DOF, {:?}, shift {:.4e} rad/s, scale {:.4e} rad/s, nnz(L) = {}, {} solves, {} restarts; \
         time {:.2} s (factorization {:.2}, iteration {:.2}: solves {:.2}, orthogonalization {:.2}, \
         projected {:.2}, restarts {:.2}; vectors and check {:.2})",
        i.n,
        i.status,
        i.shift,
        i.scale,
        i.factor_nnz,
        i.operator_applications,
        i.restarts,
        i.factor_seconds + i.iteration_seconds + i.postprocess_seconds,
        i.factor_seconds,
        i.iteration_seconds,
        i.solve_seconds,
        i.orthogonalization_seconds,
        i.projected_seconds,
        i.restart_seconds,
        i.postprocess_seconds
    );
}

fn write_json(path: &Path, r: &QepResult, controller_dof: usize) -> anyhow::Result<()> {
    let deflated = r.info.deflation.is_some();
    let modes: Vec<_> = r
        .modes
        .iter()
        .enumerate()
        .map(|(i, m)| {
            json!({
                "index": i + 1,
                "real": m.real,
                "imag": m.imag,
                "damping_ratio": m.damping_ratio,
                "omega_rad_s": m.omega,
                "frequency_hz": m.frequency_hz,
                "rigid_body": is_rigid(m, deflated),
                "rigid_fraction": m.rigid_fraction,
                "kind": kind_name(m, deflated),
                "residual": m.residual_norm,
                "backward_error": m.backward_error,
                "error_estimate": m.error_estimate,
            })
        })
        .collect();
    let c = &r.info.completeness;
    let doc = json!({
        "dof": r.info.n,
        "controller_dof": controller_dof,
        "damped": true,
        "rigid_body_modes": r.modes.iter().filter(|m| is_rigid(m, deflated)).count(),
        "rigid_body_deflation": &r.info.deflation,
        "modes": modes,
        "completeness": {
            "statement": c.statement,
            "search_radius": c.search_radius,
            "cut": c.cut,
            "eigenvalues_below": c.eigenvalues_below,
            "real_below": c.real_below,
            "undamped_below": c.undamped_below,
            "consistent": c.consistent,
        },
        "info": {
            "solver": &r.info,
        },
    });
    dashpot_core::atomic::write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &doc)?;
        std::io::Write::write_all(w, b"\n")
    })
    .with_context(|| format!("{}: cannot write JSON", path.display()))?;
    Ok(())
}
