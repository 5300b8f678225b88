//! Criterion group `qep`: the 20 lowest damped modes of the closed loop of
//! stations from about 10³ to 10⁶ DOF ([`common::STAGE_LADDER`]: the medium
//! layout with one element per member, the large layout with 2 m elements,
//! the bundled medium station, the bundled large station), each closed
//! with the bundled controller (`models/controllers/station.toml`: 24
//! virtual absorbers + 24 velocity-feedback dashpots to virtual ground at
//! the wing roots, which every ladder station has), by TOAR shift-invert
//! on the n×n P(σ), with the geometry's rigid-body motions deflated — the
//! same problem as `dashpot modes MODEL --controller
//! models/controllers/station.toml --damped --count 20`. Below 2·10⁵ DOF
//! the undamped modal solve of the plant (dashpot-modal, 20 lowest) runs in
//! the same group, for the issue's "within 3×" ratio. Figures (counters,
//! completeness, time split) are printed once per size on stderr.
//!
//! ```text
//! cargo bench --bench qep                                   # every size
//! QEP_SIZES=medium_layout_r1,station_medium cargo bench --bench qep
//! QEP_SIZES=station_large flock /tmp/dashpot-big.lock cargo bench --bench qep
//! ```
mod common;

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_core::SecondOrderSystem;
use dashpot_frequency::qep::{damped_modes, QepParams};

/// A ladder station (plant), its closed loop with the bundled controller,
/// and the rigid-body motions `dashpot modes --damped` deflates.
pub fn closed_station(name: &str) -> (SecondOrderSystem, SecondOrderSystem, Vec<Vec<f64>>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mesh = dashpot_fem::spec::parse_spec(&common::spec_text(name), &format!("{name}.toml"))
        .expect("bench model");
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
    let rigid = dashpot_cli::commands::damped::rigid_null_vectors(&mesh, &plant.dofs, &closed)
        .expect("rigid-body motions");
    (plant, closed, rigid)
}

fn bench_qep(c: &mut Criterion) {
    let sizes: Vec<String> = match std::env::var("QEP_SIZES") {
        Ok(list) => list.split(',').map(|s| s.trim().to_string()).collect(),
        Err(_) => common::STAGE_LADDER.iter().map(|s| s.to_string()).collect(),
    };
    let mut g = c.benchmark_group("qep");
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    for name in &sizes {
        let (plant, closed, rigid) = closed_station(name);
        let n = closed.n();
        let params = QepParams {
            n_modes: 20,
            rigid_body: rigid,
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let r = damped_modes(&closed, &params).expect("qep");
        let wall = t.elapsed().as_secs_f64();
        let i = &r.info;
        eprintln!(
            "\nqep/{name}: n = {}, one run {wall:.2} s, status {:?}, {} modes, shift {:.3e}, scale {:.3e}, {} restarts, \
             {} operator applications, max rank {} (max dim {}), nnz(L) = {}, factor {:.2} s, iteration {:.2} s \
             (solves {:.2}, orthogonalization {:.2}, projected {:.2}, restarts {:.2}), vectors and check {:.2} s, \
             deflation {:?}",
            i.n, i.status, r.modes.len(), i.shift, i.scale, i.restarts, i.operator_applications, i.max_rank,
            i.max_dim, i.factor_nnz, i.factor_seconds, i.iteration_seconds, i.solve_seconds,
            i.orthogonalization_seconds, i.projected_seconds, i.restart_seconds, i.postprocess_seconds,
            i.deflation
        );
        for m in &r.modes {
            eprintln!(
                "  lambda = {:.6e} {:+.6e} i  f = {:.6} Hz  zeta = {:.3e}  backward error {:.1e}  |dlambda| est {:.1e}{}",
                m.real, m.imag, m.frequency_hz, m.damping_ratio, m.backward_error, m.error_estimate,
                if m.rigid_body { "  rigid body" } else { "" }
            );
        }
        eprintln!("  {}", i.completeness.statement);
        // about 10 samples of the one-run time
        g.measurement_time(Duration::from_secs_f64((10.0 * wall).clamp(5.0, 900.0)));
        g.bench_with_input(
            BenchmarkId::new(format!("damped_closed_loop_20/{name}"), n),
            &closed,
            |b, sys| b.iter(|| damped_modes(sys, &params).expect("qep")),
        );
        if n < 200_000 {
            g.bench_with_input(
                BenchmarkId::new(format!("undamped_modal_20/{name}"), plant.n()),
                &plant,
                |b, p| {
                    b.iter(|| {
                        dashpot_modal::solve(&p.K, &p.M, &dashpot_modal::ModalParams::lowest(20))
                            .expect("modal")
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench_qep);
criterion_main!(benches);
