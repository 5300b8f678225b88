//! Criterion group `qep`: the 20 lowest damped modes of the bundled medium
//! station (99,534 DOF, Rayleigh D = βK) closed with its bundled controller
//! (`models/controllers/station.toml`: 24 virtual absorbers + 24 grounded
//! velocity-feedback dashpots at the wing roots; 99,558 DOF closed), by
//! TOAR shift-invert on the n×n P(σ) — the same problem as
//! `dashpot modes models/station_medium.toml --controller
//! models/controllers/station.toml --damped --count 20`; and, in the same
//! run, the undamped modal solve of the plant (dashpot-modal, 20 lowest)
//! for the "within 3×" comparison. Figures (counters, completeness, time
//! split) are printed once on stderr.
//!
//! `cargo bench --bench qep`
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use dashpot_core::SecondOrderSystem;
use dashpot_frequency::qep::{damped_modes, QepParams};

/// The medium station (plant) and its closed loop with the bundled
/// controller.
pub fn closed_station() -> (SecondOrderSystem, SecondOrderSystem) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mesh = dashpot_fem::spec::load_spec_file(&root.join("models/station_medium.toml"))
        .expect("bundled model");
    let plant = dashpot_fem::assembly::assemble(&mesh).expect("assembly");
    let sets: dashpot_control::spec::NodeSets = mesh
        .node_sets
        .iter()
        .map(|(name, idx)| {
            (
                name.clone(),
                idx.iter().map(|&i| mesh.nodes[i].id).collect(),
            )
        })
        .collect();
    let spec = dashpot_control::spec::load_controller_file(
        &root.join("models/controllers/station.toml"),
        &sets,
    )
    .expect("bundled controller");
    let (plant, controller) = spec.build(plant).expect("controller fits");
    let closed = dashpot_control::close_loop(&plant, &controller).expect("closed loop");
    (plant, closed)
}

fn bench_qep(c: &mut Criterion) {
    let (plant, closed) = closed_station();
    let params = QepParams {
        n_modes: 20,
        ..Default::default()
    };
    let r = damped_modes(&closed, &params).expect("qep");
    let i = &r.info;
    eprintln!(
        "\nqep/station_medium: n = {}, status {:?}, {} modes, shift {:.3e}, scale {:.3e}, {} restarts, \
         {} operator applications, max rank {} (max dim {}), nnz(L) = {}, factor {:.2} s, iteration {:.2} s \
         (solves {:.2}, orthogonalization {:.2}, projected {:.2}, restarts {:.2}), vectors and check {:.2} s",
        i.n, i.status, r.modes.len(), i.shift, i.scale, i.restarts, i.operator_applications, i.max_rank,
        i.max_dim, i.factor_nnz, i.factor_seconds, i.iteration_seconds, i.solve_seconds,
        i.orthogonalization_seconds, i.projected_seconds, i.restart_seconds, i.postprocess_seconds
    );
    for m in &r.modes {
        eprintln!(
            "  lambda = {:.6e} {:+.6e} i  f = {:.6} Hz  zeta = {:.3e}  backward error {:.1e}  |dlambda| est {:.1e}",
            m.real, m.imag, m.frequency_hz, m.damping_ratio, m.backward_error, m.error_estimate
        );
    }
    eprintln!("  {}", i.completeness.statement);
    let mut g = c.benchmark_group("qep");
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.measurement_time(Duration::from_secs(60));
    g.bench_function("station_medium/20_lowest_damped_closed_loop", |b| {
        b.iter(|| damped_modes(&closed, &params).expect("qep"))
    });
    g.bench_function("station_medium/20_lowest_undamped_modal", |b| {
        b.iter(|| {
            dashpot_modal::solve(&plant.K, &plant.M, &dashpot_modal::ModalParams::lowest(20))
                .expect("modal")
        })
    });
    g.finish();
}

criterion_group!(benches, bench_qep);
criterion_main!(benches);
