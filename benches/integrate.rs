//! Criterion group `integrate`: time per step of the implicit integrator
//! on the medium (~1e5 DOF) and large (~1e6 DOF) stations, DOF·steps/s, the
//! ratio of the step time to a memory-bandwidth bound, and the block
//! speed-up per load case at 8 and 32 cases.
//!
//! Bandwidth bound per step: the factor L is streamed twice (forward and
//! backward solve, 8 bytes per stored value, indices not counted), the
//! fused right-hand-side pass reads the pattern once (8-byte row index +
//! 8 bytes per value array of M, D, K) and the update/audit passes stream
//! the state vectors; divided by the stream bandwidth measured here with a
//! large parallel triad. A ratio of 1 would mean the step runs at the
//! memory speed of the machine.
//!
//! Models: by default the stage ladder of `benches/common`
//! (1,002 / 17,748 / 99,534 / 1,003,506 DOF);
//! `DASHPOT_BENCH_LARGE=0` skips the 1e6-DOF station;
//! `DASHPOT_BENCH_MODELS=station_large` (a comma list of ladder or bundled
//! model names) picks the models.
//! The tables (medians of single steps) are printed to stderr at the end,
//! with the load average.
mod common;

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_core::SecondOrderSystem;
use dashpot_integrate::{Integrator, LoadCase, NodalLoad, Params, Scheme, TimeFunction};
use rayon::prelude::*;

fn station(name: &str) -> SecondOrderSystem {
    let mesh = dashpot_fem::spec::parse_spec(&common::spec_text(name), &format!("{name}.toml"))
        .expect("station spec");
    dashpot_fem::assembly::assemble(&mesh).expect("assembly")
}

/// Stream bandwidth (bytes/s) of `a = b + s c` over 3 × 128 MiB arrays.
fn stream_bandwidth() -> f64 {
    let n = 16 << 20;
    let b = vec![1.0f64; n];
    let c = vec![2.0f64; n];
    let mut a = vec![0.0f64; n];
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        a.par_chunks_mut(1 << 16)
            .zip(b.par_chunks(1 << 16).zip(c.par_chunks(1 << 16)))
            .for_each(|(a, (b, c))| {
                for i in 0..a.len() {
                    a[i] = b[i] + 0.5 * c[i];
                }
            });
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(&a);
    (3 * 8 * n) as f64 / best
}

fn cases(sys: &SecondOrderSystem, k: usize) -> Vec<LoadCase> {
    let n = sys.n();
    (0..k)
        .map(|c| LoadCase {
            forces: vec![NodalLoad {
                dof: (n / 3 + 101 * c) % n,
                scale: 1.0,
                function: TimeFunction::Harmonic {
                    frequency: 0.5 + c as f64,
                    phase: 0.0,
                    start: 0.0,
                },
            }],
            ..LoadCase::named(format!("c{c}"))
        })
        .collect()
}

/// Median wall time of one step over `reps` single steps (after one
/// warm-up step).
fn step_time(integ: &mut Integrator, reps: usize) -> f64 {
    integ.step().unwrap();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            integ.step().unwrap();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

/// Bytes a step must move at least: L streamed twice (forward and backward
/// solve; 8-byte values, indices not counted), `passes` reads of the
/// fused pattern (8-byte row index + 8 bytes per value array of M, D, K),
/// and `vectors` streams of n-vectors per load case.
fn bound_bytes(
    nnz_l: usize,
    nnz: usize,
    nvals: usize,
    passes: f64,
    n: usize,
    k: usize,
    vectors: f64,
) -> f64 {
    2.0 * 8.0 * nnz_l as f64
        + passes * nnz as f64 * (8.0 + 8.0 * nvals as f64)
        + 8.0 * (n * k) as f64 * vectors
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn bench(c: &mut Criterion) {
    let bw = stream_bandwidth();
    eprintln!(
        "measured triad bandwidth (a = b + s c, 3 x 128 MiB, best of 5): {:.2} GB/s ({} threads); load average {}",
        bw / 1e9,
        rayon::current_num_threads(),
        load_average()
    );
    // DASHPOT_BENCH_MODELS=station_large runs one model (comma list)
    let mut models: Vec<String> = match std::env::var("DASHPOT_BENCH_MODELS") {
        Ok(list) => list.split(',').map(|s| s.trim().to_string()).collect(),
        Err(_) => common::STAGE_LADDER.iter().map(|s| s.to_string()).collect(),
    };
    if std::env::var("DASHPOT_BENCH_LARGE").is_ok_and(|v| v == "0") {
        models.retain(|m| m != "station_large");
    }
    let mut group = c.benchmark_group("integrate");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    let mut table = Vec::new();
    let mut blocks = Vec::new();
    for name in &models {
        let t = Instant::now();
        let sys = station(name);
        let assemble_s = t.elapsed().as_secs_f64();
        let n = sys.n();
        let nvals = 2 + usize::from(sys.D.val().iter().any(|v| *v != 0.0));
        let large = n > 200_000;
        let reps = if large { 10 } else { 20 };
        for (scheme, audit) in [
            (Scheme::AverageAcceleration, false),
            (Scheme::AverageAcceleration, true),
            (Scheme::GeneralizedAlpha { rho_inf: 0.8 }, true),
        ] {
            let params = Params {
                scheme,
                dt: 1e-2,
                energy_audit: audit,
                ..Default::default()
            };
            let mut integ = Integrator::new(&sys, &params, &cases(&sys, 1)).unwrap();
            let info = integ.info().clone();
            let id = format!("{name}/{}/audit={audit}", scheme.name());
            group.bench_function(BenchmarkId::new("step", &id), |b| {
                b.iter(|| integ.step().unwrap())
            });
            let s = step_time(&mut integ, reps);
            // passes over the pattern: right-hand side, energy forms, and
            // the algorithmic-dissipation forms (not for average acceleration)
            let numerical = audit && scheme != Scheme::AverageAcceleration;
            let passes = 1.0 + f64::from(u8::from(audit)) + f64::from(u8::from(numerical));
            // vectors: rhs pass reads x v a, writes rhs (4); update reads
            // x v a rhs, writes x v a v̄ (8); audit reads x v v̄ (3); the
            // numerical pass reads x v̄ a a_old (4) and copies a (2)
            let vectors = 12.0 + if audit { 3.0 } else { 0.0 } + if numerical { 6.0 } else { 0.0 };
            let bytes = bound_bytes(info.nnz_l, info.nnz, nvals, passes, n, 1, vectors);
            table.push(format!(
                "| {name} | {n} | {} | {} | {} | {audit} | {:.3e} | {:.3e} | {:.2} | {:.1} | {assemble_s:.1} |",
                scheme.name(),
                info.nnz,
                info.nnz_l,
                s,
                n as f64 / s,
                s / (bytes / bw),
                info.factor_seconds
            ));
        }
        // block speed-up per load case (no audit: the solve and mat-vec only)
        let mut per_case = Vec::new();
        for k in [1usize, 8, 32] {
            let params = Params {
                scheme: Scheme::AverageAcceleration,
                dt: 1e-2,
                energy_audit: false,
                ..Default::default()
            };
            let mut integ = Integrator::new(&sys, &params, &cases(&sys, k)).unwrap();
            let info = integ.info().clone();
            if k > 1 && !large {
                group.bench_function(BenchmarkId::new("block", format!("{name}/k={k}")), |b| {
                    b.iter(|| integ.step().unwrap())
                });
            }
            let s = step_time(&mut integ, if large { 5 } else { 10 });
            let bytes = bound_bytes(info.nnz_l, info.nnz, nvals, 1.0, n, k, 12.0);
            per_case.push((k, s, s / (bytes / bw)));
        }
        let base = per_case[0].1;
        for (k, s, ratio) in &per_case {
            blocks.push(format!(
                "| {name} | {k} | {s:.3e} | {:.3e} | {:.2} | {:.3e} | {ratio:.2} |",
                s / *k as f64,
                base / (s / *k as f64),
                (n * k) as f64 / s,
            ));
        }
    }
    group.finish();
    eprintln!("\nload average at the end: {}", load_average());
    eprintln!("\n| model | n | scheme | nnz(M,D,K) | nnz(L) | audit | s/step (median) | DOF·steps/s | step / bandwidth bound | factor s | assemble s |");
    eprintln!("|---|---|---|---|---|---|---|---|---|---|---|");
    for row in table {
        eprintln!("{row}");
    }
    eprintln!("\n| model | cases k | s/step (block) | s/step per case | speed-up per case vs k = 1 | DOF·steps/s | step / bandwidth bound |");
    eprintln!("|---|---|---|---|---|---|---|");
    for row in blocks {
        eprintln!("{row}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
