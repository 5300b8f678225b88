//! Criterion group `control`: instrument a free-free space station with 50
//! collocated actuators, close the loop with 50 virtual absorbers plus
//! direct velocity feedback (physical form), and certify it with the
//! geometry's rigid-body motions deflated exactly — on the stage ladder of
//! `benches/common` (1,002 / 17,748 / 99,534 / 1,003,506 DOF: the same
//! layout, so the same 50 ports). `DASHPOT_BENCH_STATIONS=a,b` (ladder or
//! bundled model names, e.g. `station_medium`) overrides the list. Each certificate's verdict and time split (numeric
//! factorizations + bordered solves vs the rest: rigid-body null test,
//! shifted sums, traces) are printed to stderr.
//! Run the 1e6 case alone under `flock /tmp/dashpot-big.lock`.
#![allow(non_snake_case)]

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_control::certify::{certify, certify_with_rigid_body, CertifyParams};
use dashpot_control::close_loop;
use dashpot_control::instrument::{instrument, DofRef};
use dashpot_control::network::Network;
use dashpot_core::Direction;

/// 50 ports: wing roots (8 nodes × ux, uy, uz = 24), backbone middle
/// (4 × 3 = 12), radiator roots (4 × 3 = 12), lab and hab roots (uz).
fn network(mesh: &dashpot_fem::Mesh) -> Network {
    let mut net = Network::default();
    let mut add = |set: &str, dirs: &[Direction]| {
        for &i in &mesh.node_sets[set] {
            for &d in dirs {
                let name = format!("{set}.{}.{d}", mesh.nodes[i].id);
                let dof = DofRef::node(mesh.nodes[i].id, d);
                net.add_absorber_port(&name, dof, 100.0, 355.0, 56.0, 200.0);
            }
        }
    };
    let xyz = [Direction::Ux, Direction::Uy, Direction::Uz];
    for s in [
        "wing1_root",
        "wing2_root",
        "wing3_root",
        "wing4_root",
        "backbone_mid",
        "radiator1_root",
        "radiator2_root",
    ] {
        add(s, &xyz);
    }
    add("lab_root", &[Direction::Uz]);
    add("hab_root", &[Direction::Uz]);
    net
}

fn bench_control(c: &mut Criterion) {
    let list =
        std::env::var("DASHPOT_BENCH_STATIONS").unwrap_or_else(|_| common::STAGE_LADDER.join(","));
    let mut group = c.benchmark_group("control");
    group.sample_size(10);
    for path in list.split(',') {
        let mesh = dashpot_fem::spec::parse_spec(&common::spec_text(path), &format!("{path}.toml"))
            .expect("station spec");
        let plant = dashpot_fem::assembly::assemble(&mesh).expect("assembly");
        let n = plant.n();
        let rigid: Vec<Vec<f64>> =
            dashpot_fem::rigid::rigid_body_vectors(&mesh, &plant.dofs).into();
        let r = network(&mesh).realize().expect("network");
        assert_eq!(r.actuators.len(), 50, "50 actuators");
        drop(mesh);
        let inst = instrument(&plant, &r.sensors, &r.actuators).expect("instrument");
        group.bench_with_input(BenchmarkId::new("instrument", n), &n, |b, _| {
            b.iter(|| {
                dashpot_control::instrument::channels(&plant, &r.sensors, &r.actuators).unwrap()
            })
        });
        group.bench_with_input(BenchmarkId::new("close_loop", n), &n, |b, _| {
            b.iter(|| close_loop(&inst, &r.controller).unwrap())
        });
        let closed = close_loop(&inst, &r.controller).unwrap();
        let params = CertifyParams::default();
        let run = || {
            certify_with_rigid_body(&closed, Some(&r.controller), Some(&rigid), &params).unwrap()
        };
        let cert = run();
        eprintln!(
            "{path}: n = {n}, nt = {}, verdict {} ({}); Kt {:?}, Dt {:?}; {} factorizations {:.2} s of {:.2} s; Kt floor {:.2e}, deflation {:?}",
            closed.n(),
            cert.verdict,
            cert.reason,
            cert.stiffness,
            cert.damping,
            cert.info.factorizations,
            cert.info.factor_seconds,
            cert.info.seconds,
            cert.info.stiffness_floor,
            cert.info.stiffness_deflation
        );
        // for comparison, once: the two-shift count without the geometry
        let t = std::time::Instant::now();
        let plain = certify(&closed, Some(&r.controller), &params).unwrap();
        eprintln!(
            "{path}: without rigid-body vectors: verdict {} ({}); Kt {:?}; {:.2} s",
            plain.verdict,
            plain.reason,
            plain.stiffness,
            t.elapsed().as_secs_f64()
        );
        group.bench_with_input(BenchmarkId::new("certify", n), &n, |b, _| b.iter(run));
    }
    group.finish();
}

criterion_group!(benches, bench_control);
criterion_main!(benches);
