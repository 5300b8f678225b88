//! `dashpot certify MODEL --controller CTRL.toml [--json FILE]`: closes the
//! loop of a virtual passive controller on a model and certifies its
//! stability from sparse LDLᵀ inertia (see `dashpot_control::certify`).
//! Exits non-zero when the verdict is `not certified`.
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use dashpot_control::certify::{
    certify_design_with_rigid_body, not_certified, stiffness_null_space,
    uncoupled_eigenvalue_bound, CertifyParams, Verdict,
};
use dashpot_control::spec::{load_controller_file, NodeSets};
use dashpot_control::ControlError;
use dashpot_core::SecondOrderSystem;

/// Arguments of `dashpot certify`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
VERDICT
  The closed loop (Mt, Dt, Kt) of a virtual passive controller is certified from
  sparse LDLᵀ inertia counts (no eigenvalue problem, no 2n×2n matrix):
  asymptotically stable  Mt > 0, Kt > 0 and every mode damped (Dt > 0, or
                         Dt ≥ 0 and no undamped mode of (Kt, Mt));
  stable                 energy never grows; the model's rigid-body motions,
                         null vectors of Kt, are deflated exactly and reported
                         (a free-floating structure drifts but never diverges);
  not certified          with the reason (a negative pivot of Mt, Kt or Dt, or
                         a zero mode the deflation cannot explain); exit code 1.
  The inertia of each matrix (positive, zero, negative pivots) is printed.

EXAMPLES
  dashpot certify models/station_small.toml --controller models/controllers/station.toml
  dashpot certify models/paper_example1.toml --controller models/controllers/paper_example1.toml --json cert.json")]
pub struct CertifyArgs {
    /// The plant: a generator spec (.toml) or an input deck (.inp).
    pub model: PathBuf,
    /// The controller spec (physical or matrix form, see models/controllers/).
    #[arg(long, value_name = "CTRL.toml")]
    pub controller: PathBuf,
    /// Also write the certificate as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Flexible modes of (Kt, Mt) below this frequency count as zero
    /// modes (the model's rigid-body motions are deflated exactly). A
    /// positive frequency below the plant's first flexible mode: a value at
    /// or above sqrt(max K_ii/M_ii)/2π over r + 1 mutually uncoupled DOFs
    /// (r = the plant's rigid-body motions) is refused, since at least
    /// r + 1 natural frequencies lie below it.
    #[arg(long, value_name = "HZ", default_value_t = CertifyParams::default().zero_frequency_hz)]
    pub zero_frequency: f64,
}

/// Runs `dashpot certify`.
pub fn run(args: &CertifyArgs) -> anyhow::Result<()> {
    crate::output::reads([Some(args.model.as_path()), Some(args.controller.as_path())]);
    crate::output::check_file_opt("--json", args.json.as_deref())?;
    let f0 = args.zero_frequency;
    if !(f0.is_finite() && f0 > 0.0) {
        bail!(
            "--zero-frequency {}: must be a positive, finite frequency (Hz)",
            hz(f0)
        );
    }
    let (mesh, plant) = crate::model::load_system(&args.model, None)?;
    let sets: NodeSets = crate::model::node_sets(&mesh);
    // the geometry's rigid-body motions, deflated exactly from the counts
    // (the certificate checks which of them the closed loop leaves free)
    let rigid: Vec<Vec<f64>> = dashpot_fem::rigid::rigid_body_vectors(&mesh, &plant.dofs).into();
    drop(mesh);
    check_zero_frequency(f0, &plant, &rigid)?;
    let spec = load_controller_file(&args.controller, &sets)?;
    let params = CertifyParams {
        zero_frequency_hz: args.zero_frequency,
        ..CertifyParams::default()
    };
    let n_plant = plant.n();
    // a design that is not passive (violated placement, Eq. 5/15; a
    // controller block that is not positive definite; a non-reciprocal
    // coupling) is a verdict, not a usage error
    let (cert, plant) = match spec.build(plant) {
        Ok((plant, controller)) => (
            certify_design_with_rigid_body(&plant, &controller, Some(&rigid), &params)?.0,
            Some(plant),
        ),
        Err(
            e @ (ControlError::Placement { .. }
            | ControlError::NotPositive { .. }
            | ControlError::Asymmetric { .. }),
        ) => (
            not_certified(
                format!("not passive: {}: {e}", args.controller.display()),
                0,
            ),
            None,
        ),
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!(
                "{}: controller does not fit {}",
                args.controller.display(),
                args.model.display()
            )))
        }
    };
    println!("verdict: {}", cert.verdict);
    println!("reason:  {}", cert.reason);
    match &plant {
        Some(p) => println!(
            "plant {} DOF, {} actuators, {} sensors; controller {} DOF",
            p.n(),
            p.p(),
            p.m(),
            cert.controller_dof
        ),
        None => println!("plant {n_plant} DOF; the loop was not closed"),
    }
    for (name, c) in [
        ("Mt", cert.mass),
        ("Kt", cert.stiffness),
        ("Dt", cert.damping),
    ] {
        println!(
            "{name}: {} positive, {} zero, {} negative",
            c.positive, c.zero, c.negative
        );
    }
    println!(
        "uncontrolled rigid-body modes: {}; {} factorizations, {:.2} s of {:.2} s",
        cert.uncontrolled_rigid_body_modes,
        cert.info.factorizations,
        cert.info.factor_seconds,
        cert.info.seconds
    );
    if let Some(path) = &args.json {
        let json = serde_json::to_string_pretty(&cert)?;
        dashpot_core::atomic::write_atomic(path, |w| {
            use std::io::Write;
            w.write_all(json.as_bytes())?;
            w.write_all(b"\n")
        })
        .with_context(|| format!("{}: cannot write the certificate", path.display()))?;
    }
    if cert.verdict == Verdict::NotCertified {
        bail!("not certified: {}", cert.reason);
    }
    Ok(())
}

/// A frequency in a message: plain from 10⁻⁴ to below 10¹⁶ Hz, else in
/// exponent form (`--zero-frequency 1e300` was echoed with 301 digits).
fn hz(f: f64) -> String {
    if f == 0.0 || !f.is_finite() || (1e-4..1e16).contains(&f.abs()) {
        format!("{f}")
    } else {
        format!("{f:e}")
    }
}

/// Refuses a zero threshold `f0` that reaches into the plant's flexible
/// spectrum. With `r` rigid-body motions (the candidates that are null
/// vectors of K), `r + 1` mutually uncoupled DOFs bound `λ_{r+1}` from
/// above (`uncoupled_eigenvalue_bound`): at or above that frequency at
/// least one mode that is not a rigid-body motion would count as zero, and
/// a negative eigenvalue within the threshold would go undetected.
fn check_zero_frequency(
    f0: f64,
    plant: &SecondOrderSystem,
    rigid: &[Vec<f64>],
) -> anyhow::Result<()> {
    let r = if rigid.is_empty() {
        0
    } else {
        // on a failure, every candidate may be free (a looser bound)
        stiffness_null_space(&plant.K, &plant.M, rigid, &CertifyParams::default())
            .map_or(rigid.len(), |ns| ns.vectors.len())
    };
    let Some(lambda) = uncoupled_eigenvalue_bound(&plant.K, &plant.M, r + 1) else {
        return Ok(());
    };
    let cap = lambda.sqrt() / (2.0 * std::f64::consts::PI);
    if f0 >= cap {
        bail!(
            "--zero-frequency {}: not below the plant's first flexible mode: the plant has \
             {r} rigid-body motion(s) and at least {} natural frequencies at or below \
             {cap:.4e} Hz (Rayleigh bound on {} uncoupled DOFs), so a mode that is not a \
             rigid-body motion would count as zero; give a threshold below {cap:.4e} Hz \
             (default {} Hz)",
            hz(f0),
            r + 1,
            r + 1,
            CertifyParams::default().zero_frequency_hz
        );
    }
    Ok(())
}
