//! Criterion group `factor`: the two stages every solver in dashpot pays
//! for — the fill-reducing ordering + symbolic analysis of `K − σM` (once
//! per model) and the numeric LDLᵀ (once per shift or step size) — on
//! stations from about 10³ to 10⁶ DOF ([`common::station_ladder`]).
//! nnz(L), the factorization's flop count and the achieved rate are printed
//! to stderr beside criterion's times.
//!
//! `cargo bench --bench factor -- --sample-size 10`
mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::linear_combination;
use dashpot_fem::{assembly::assemble, spec::parse_spec};

fn bench_factor(c: &mut Criterion) {
    let mut group = c.benchmark_group("factor");
    for (name, text) in common::station_ladder() {
        let sys = assemble(&parse_spec(&text, "bench.toml").unwrap()).unwrap();
        let n = sys.n();
        // the shifted stiffness a free-floating modal solve factors
        let scale = dashpot_core::sparse::diagonal(&sys.K).iter().sum::<f64>()
            / dashpot_core::sparse::diagonal(&sys.M).iter().sum::<f64>();
        let a = linear_combination(&[(1.0, &sys.K), (1e-12 * scale, &sys.M)]);
        drop(sys);
        let symbolic = SymbolicFactor::analyze(&a).unwrap();
        let t = std::time::Instant::now();
        let f = SymmetricFactor::ldlt(&symbolic, &a).unwrap();
        let secs = t.elapsed().as_secs_f64();
        eprintln!(
            "factor {name}: n = {n}, nnz(A) = {}, nnz(L) = {}, {:.3e} flops, one LDLᵀ {secs:.3} s ({:.2} GFlop/s), {} negative pivots",
            a.val().len(),
            symbolic.nnz_l(),
            symbolic.flops(),
            symbolic.flops() / secs / 1e9,
            f.inertia(1e-14).negative
        );
        drop(f);
        if n > 200_000 {
            group.sample_size(10);
        }
        group.bench_with_input(
            BenchmarkId::new(format!("ordering/{name}"), n),
            &a,
            |b, a| b.iter(|| std::hint::black_box(SymbolicFactor::analyze(a).unwrap().nnz_l())),
        );
        let mut f = SymmetricFactor::ldlt(&symbolic, &a).unwrap();
        group.bench_with_input(BenchmarkId::new(format!("ldlt/{name}"), n), &a, |b, a| {
            b.iter(|| {
                f.refactor(a).unwrap();
                std::hint::black_box(f.pivots()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_factor);
criterion_main!(benches);
