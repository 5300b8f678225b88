//! Criterion group `frf`.
//!
//! - `frf/station_medium/200_direct`: 200 log-spaced frequencies
//!   (0.01–10 Hz) of the bundled medium station (99,534 DOF, D = 1e-4 K +
//!   1e-3 M) between 3 inputs and 3 outputs by the direct method — one
//!   complex-symmetric LDLᵀ of `P(jω)` per frequency on one AMD symbolic
//!   analysis, frequencies parallel over the rayon threads;
//! - `frf/station_medium/200_fast`: the same 200 frequencies by the
//!   second-order Galerkin projection (`dashpot_frequency::projected`):
//!   the undamped modal solve (rigid-body modes included), the residual
//!   vectors and the reduced matrices, and 200 small dense solves — the
//!   whole pipeline a user pays for;
//! - `frf/station_medium/200_krylov`: the same 200 frequencies by the
//!   adaptive multipoint Krylov projection (`dashpot_frequency::krylov`,
//!   default tolerance 1e-6 on ‖P(jω)x̂ − b‖/‖b‖, the geometric rigid-body
//!   motions as extra basis vectors), as `dashpot frf --method krylov`
//!   runs it: every expansion point's LDLᵀ, the basis, the greedy residual
//!   loop;
//! - `frf/point/<model>`: one direct frequency point (ordering + one
//!   LDLᵀ + solve) on [`common::station_ladder`], 1,002 to 1,003,506 DOF
//!   (run it under `flock /tmp/dashpot-big.lock`).
//!
//! Setup prints, beside criterion's times: nnz(L) of the LDLᵀ, LU
//! fallbacks, the time per frequency of the LU (COLAMD, partial pivoting)
//! on 20 of the frequencies for comparison, and the fast method's error
//! against the direct result, and the Krylov run's expansion points, basis
//! size, residual and error against direct (`FRF_SKIP_LU=1` skips the LU
//! comparison).
//!
//! `cargo bench --bench frf -- station_medium` and
//! `flock /tmp/dashpot-big.lock cargo bench --bench frf -- frf/point`
mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_cli::commands::frf::{fast_response, krylov_response, FastResult};
use dashpot_core::{Direction, SecondOrderSystem};
use dashpot_frequency::frf::{
    compare, direct, direct_with, log_grid_hz, DirectSolver, FrfParams, Input, Output, Quantity,
};
use dashpot_frequency::krylov::KrylovParams;

/// Modes of the fast method on the medium station: 60 reach 1.64 Hz. By
/// Sturm counts of K − ω²M (2026-12-14) the station has 169 modes below
/// the grid's top (10 Hz, the 6 rigid-body ones included) and 375 below
/// twice that.
const FAST_MODES: usize = 60;

/// The fast pipeline exactly as `dashpot frf --method fast` runs it
/// (modal solve, residual vectors, projection, evaluation).
fn fast(sys: &SecondOrderSystem, params: &FrfParams) -> FastResult {
    fast_response(sys, params, FAST_MODES, Vec::new()).expect("fast FRF")
}

fn bench_medium(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/station_medium.toml");
    let mesh = dashpot_fem::spec::load_spec_file(&path).expect("bundled model");
    let mut sys = dashpot_fem::assembly::assemble(&mesh).expect("assembly");
    // a little mass-proportional damping too, so rigid-body modes are damped
    // and P(jω) is regular at every grid point
    sys.D = dashpot_core::sparse::linear_combination(&[(1.0, &sys.D), (1e-3, &sys.M)]);
    let dof = |set: &str, d| {
        let i = mesh.node_sets[set][0];
        sys.dofs.index_of(mesh.nodes[i].id, d).expect("DOF")
    };
    let picks = [
        dof("wing1_root", Direction::Uz),
        dof("backbone_mid", Direction::Uy),
        dof("lab_root", Direction::Uz),
    ];
    let params = FrfParams {
        inputs: picks.iter().map(|&d| Input::Dof(d)).collect(),
        outputs: picks
            .iter()
            .map(|&d| Output::Dof(d, Quantity::Displacement))
            .collect(),
        omegas: log_grid_hz(0.01, 10.0, 200),
    };
    let h = direct(&sys, &params).expect("frf");
    eprintln!(
        "\nfrf/station_medium: n = {}, {} frequencies x {} inputs x {} outputs, complex-symmetric LDLᵀ: \
         {:.2} s on {} threads ({:.3} s per frequency per thread), nnz(L) = {}, {} LU fallbacks",
        h.info.n,
        h.info.frequencies,
        h.info.inputs,
        h.info.outputs,
        h.info.seconds,
        h.info.threads,
        h.info.seconds * h.info.threads as f64 / h.info.frequencies as f64,
        h.info.nnz_l,
        h.info.lu_fallbacks
    );
    let rigid: Vec<Vec<f64>> = dashpot_fem::rigid::rigid_body_vectors(&mesh, &sys.dofs).into();
    let kp = KrylovParams::default();
    let t = Instant::now();
    let kry = krylov_response(&sys, &params, &rigid, &kp).expect("krylov");
    let kcmp = compare(&kry.frf, &h).expect("compare");
    // the error above 0.05 Hz, where the direct solve itself is determined
    // (below it the rigid-body floor of K makes LDLᵀ and LU differ)
    let lo = params
        .omegas
        .iter()
        .position(|w| *w >= 2.0 * std::f64::consts::PI * 0.05)
        .unwrap_or(0);
    let band = |f: &dashpot_frequency::frf::Frf| dashpot_frequency::frf::Frf {
        omegas: f.omegas[lo..].to_vec(),
        values: f.values[lo * f.inputs.len() * f.outputs.len()..].to_vec(),
        ..f.clone()
    };
    let kband = compare(&band(&kry.frf), &band(&h)).expect("compare");
    eprintln!(
        "  krylov (tol {:e}): {:.2} s in all ({:.2} s points, {:.2} s basis, {:.2} s grid); {} expansion points, \
         basis r = {} ({} candidates, {} dropped), max residual {:.3e}, {} explicit, {:?}; \
         vs direct: max error / peak {:.3e} (>= 0.05 Hz: {:.3e}), worst pointwise {:.3e} at {:.4} Hz",
        kp.tol,
        t.elapsed().as_secs_f64(),
        kry.info.seconds_points,
        kry.info.seconds_basis,
        kry.info.seconds_grid,
        kry.info.points.len(),
        kry.info.dimension,
        kry.info.candidates,
        kry.info.dropped,
        kry.info.max_residual,
        kry.info.explicit_checks,
        kry.info.status,
        kcmp.max_relative_to_peak,
        kband.max_relative_to_peak,
        kcmp.max_pointwise_relative,
        kcmp.worst_omega / (2.0 * std::f64::consts::PI),
    );
    let sub = FrfParams {
        omegas: params.omegas.iter().step_by(10).copied().collect(),
        ..params.clone()
    };
    let skip_lu = std::env::var_os("FRF_SKIP_LU").is_some();
    let lu = if skip_lu {
        direct_with(&sys, &sub, DirectSolver::Ldlt).expect("ldlt")
    } else {
        direct_with(&sys, &sub, DirectSolver::Lu).expect("lu")
    };
    let ld = direct_with(&sys, &sub, DirectSolver::Ldlt).expect("ldlt");
    let diff = compare(&ld, &lu).expect("compare");
    eprintln!(
        "  same {} frequencies: LU {:.2} s ({:.3} s per frequency per thread), LDLᵀ {:.2} s ({:.3}); \
         LDLᵀ vs LU: max difference / peak {:.2e}, max pointwise relative {:.2e} at {:.4} Hz",
        sub.omegas.len(),
        lu.info.seconds,
        lu.info.seconds * lu.info.threads as f64 / sub.omegas.len() as f64,
        ld.info.seconds,
        ld.info.seconds * ld.info.threads as f64 / sub.omegas.len() as f64,
        diff.max_relative_to_peak,
        diff.max_pointwise_relative,
        diff.worst_omega / (2.0 * std::f64::consts::PI)
    );
    let t = Instant::now();
    let fast_run = fast(&sys, &params);
    let (approx, model) = (&fast_run.frf, &fast_run.projection);
    let cmp = compare(approx, &h).expect("compare");
    eprintln!(
        "  fast ({} modes requested, basis r = {}: {} modes + {} residual vectors, s0 = {:.3e} rad/s): \
         {:.2} s in all (projection {:.2} s); max error / peak = {:.3e}, worst pointwise {:.3e} at {:.4} Hz",
        FAST_MODES,
        model.dimension,
        model.modes_kept,
        model.residual_kept,
        model.expansion,
        t.elapsed().as_secs_f64(),
        model.seconds,
        cmp.max_relative_to_peak,
        cmp.max_pointwise_relative,
        cmp.worst_omega / (2.0 * std::f64::consts::PI),
    );
    let mut g = c.benchmark_group("frf");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("station_medium/200_direct", |b| {
        b.iter(|| direct(&sys, &params).expect("frf"))
    });
    g.bench_function("station_medium/200_fast", |b| {
        b.iter(|| fast(&sys, &params).frf)
    });
    g.bench_function("station_medium/200_krylov", |b| {
        b.iter(|| {
            krylov_response(&sys, &params, &rigid, &kp)
                .expect("krylov")
                .frf
        })
    });
    g.finish();
}

fn bench_point(c: &mut Criterion) {
    let mut g = c.benchmark_group("frf");
    g.sample_size(10);
    for (name, text) in common::station_ladder() {
        // FRF_POINT_SKIP_LARGE=1 runs the ladder below the big-job lock's
        // threshold (the 10⁶ point needs `flock /tmp/dashpot-big.lock`)
        if name == "station_large" && std::env::var_os("FRF_POINT_SKIP_LARGE").is_some() {
            continue;
        }
        let sys = dashpot_fem::assembly::assemble(
            &dashpot_fem::spec::parse_spec(&text, "bench.toml").expect("spec"),
        )
        .expect("assembly");
        let n = sys.n();
        // first actuator-like input: a unit force on DOF 0; f = 0.1 Hz
        let params = FrfParams {
            inputs: vec![Input::Dof(0)],
            outputs: vec![Output::Dof(0, Quantity::Displacement)],
            omegas: vec![2.0 * std::f64::consts::PI * 0.1],
        };
        let h = direct(&sys, &params).expect("frf point");
        eprintln!(
            "frf/point/{name}: n = {n}, nnz(L) = {}, {:.3} s, {} LU fallbacks",
            h.info.nnz_l, h.info.seconds, h.info.lu_fallbacks
        );
        g.bench_with_input(
            BenchmarkId::new(format!("point/{name}"), n),
            &sys,
            |b, sys| b.iter(|| direct(sys, &params).expect("frf point")),
        );
    }
    g.finish();
}

fn selected(filter: &str) -> bool {
    // criterion's positional filter; no filter runs everything
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    args.is_empty()
        || args.iter().any(|a| {
            let a = a.strip_prefix("frf/").unwrap_or(a);
            filter.contains(a) || a.contains(filter.strip_prefix("frf/").unwrap_or(filter))
        })
}

fn benches(c: &mut Criterion) {
    // the setups are expensive (10⁶ DOF for the ladder): run only the
    // selected part's
    if selected("frf/station_medium") {
        bench_medium(c);
    }
    if selected("frf/point") {
        bench_point(c);
    }
}

criterion_group!(frf, benches);
criterion_main!(frf);
