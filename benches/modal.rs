//! Criterion group `modal`: the 20 lowest modes (rigid-body modes
//! included) of stations from about 10³ to 10⁶ DOF
//! ([`common::station_ladder`]: 1,002 / 17,748 / 92,592 / 1,003,506 DOF)
//! and of the bundled medium station (99,534 DOF), plus the figures the
//! issue asks for, printed once per station on stderr: nnz(L),
//! factorization flops, the time split (ordering, factorization, solves,
//! orthogonalization) and the solve time against the memory-bandwidth
//! bound of the triangular solves (2 · 8 · nnz(L) bytes per block solve
//! over a measured triad bandwidth).
//!
//! `cargo bench --bench modal -- station_medium` runs only the medium
//! station (a station is assembled only when its id matches the filter);
//! the 10⁶ point is `-- station_large` (run it under
//! `flock /tmp/dashpot-big.lock`).
mod common;

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_core::SecondOrderSystem;
use dashpot_fem::{assembly::assemble, spec::parse_spec};
use dashpot_modal::{solve, ModalParams};

/// Sustained memory bandwidth (bytes/s) of a STREAM-style triad
/// `a = b + s·c` over three 256 MiB arrays (24 bytes moved per element,
/// write-allocate traffic not counted), best of 5, on all threads.
fn triad_bandwidth() -> f64 {
    use rayon::prelude::*;
    let n = 32 << 20; // 32 Mi f64 = 256 MiB per array
    let b = vec![1.0f64; n];
    let c = vec![2.0f64; n];
    let mut a = vec![0.0f64; n];
    let s = std::hint::black_box(3.0);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        a.par_chunks_mut(1 << 16)
            .zip(b.par_chunks(1 << 16).zip(c.par_chunks(1 << 16)))
            .for_each(|(a, (b, c))| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + s * c;
                }
            });
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(&a);
    3.0 * 8.0 * n as f64 / best
}

fn report(name: &str, sys: &SecondOrderSystem, bandwidth: f64) {
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(20)).expect("modal solve");
    let i = &r.info;
    let bytes = 2.0 * 8.0 * i.nnz_l as f64;
    let bound = i.block_solves as f64 * bytes / bandwidth;
    eprintln!(
        "\nmodal/{name}: n = {}, nnz(L) = {}, flops/factorization = {:.3e}, {} factorizations, \
         {} solves in {} blocks, {} restarts; found {} of {} below λ = {:.6e}\n  \
         time: total {:.2} s = ordering {:.2} + factorization {:.2} + solves {:.2} + orthogonalization {:.2}\n  \
         triad bandwidth {:.2} GB/s; solve bound {:.3} s ({:.3} s per block), measured/bound = {:.2}\n  \
         shifts {:?} ({} placement moves), zero-mode conditioning {:?}",
        i.dof,
        i.nnz_l,
        i.flops,
        i.factorizations,
        i.solves,
        i.block_solves,
        i.restarts,
        r.completeness.found,
        r.completeness.expected,
        r.completeness.below_eigenvalue,
        i.time.total,
        i.time.ordering,
        i.time.factorization,
        i.time.solves,
        i.time.orthogonalization,
        bandwidth / 1e9,
        bound,
        bytes / bandwidth,
        i.time.solves / bound,
        i.shifts,
        i.reshifts,
        i.conditioning
    );
}

/// Does the benchmark id pass the command line's name filters?
fn selected(id: &str) -> bool {
    std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .all(|f| id.contains(&f))
}

fn modal(c: &mut Criterion) {
    let bandwidth = triad_bandwidth();
    let mut g = c.benchmark_group("modal");
    let mut stations: Vec<(&str, String)> = common::station_ladder();
    // the bundled medium station beside the ladder's 92,592-DOF point
    stations.insert(3, ("station_medium", common::spec_text("station_medium")));
    for (name, text) in stations {
        if !selected(&format!("modal/20_lowest/{name}/")) {
            continue;
        }
        let sys =
            assemble(&parse_spec(&text, &format!("{name}.toml")).expect("spec")).expect("assembly");
        let n = sys.n();
        report(name, &sys, bandwidth);
        // ten samples everywhere; the 10⁶ point (~1 min per solve on the
        // loaded 2-core box) gets criterion's minimal measurement time
        g.sample_size(10);
        g.warm_up_time(Duration::from_secs(if n > 200_000 { 1 } else { 3 }));
        g.measurement_time(Duration::from_secs(match n {
            0..=20_000 => 5,
            20_001..=200_000 => 30,
            _ => 1,
        }));
        g.bench_with_input(
            BenchmarkId::new(format!("20_lowest/{name}"), n),
            &sys,
            |b, sys| {
                b.iter(|| solve(&sys.K, &sys.M, &ModalParams::lowest(20)).expect("modal solve"))
            },
        );
    }
    g.finish();
}

criterion_group!(benches, modal);
criterion_main!(benches);
