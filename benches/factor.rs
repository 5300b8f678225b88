//! Criterion group `factor`: the two stages every solver in dashpot pays
//! for — the fill-reducing ordering + symbolic analysis of `K − σM` (once
//! per model) and the numeric LDLᵀ (once per shift or step size) — on
//! stations from about 10³ to 10⁶ DOF ([`common::station_ladder`]).
//! nnz(L), the factorization's flop count and the achieved rate are printed
//! to stderr beside criterion's times.
//!
//! Also the block solve of the supernodal factor the modal solver and the
//! integrators use, for 6 right-hand sides (the Lanczos block): on the
//! subtrees of the elimination tree in parallel (`solve6/split`, what
//! `solve_block_in_place` does) and on one thread (`solve6/one-thread`,
//! a factor made `sequential()`), side by side in one run.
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
        drop(f);
        let supernodal = SymbolicFactor::analyze_supernodal(&a).unwrap();
        let rhs: Vec<f64> = (0..6 * n)
            .map(|i| ((i * 7919) % 1013) as f64 - 506.0)
            .collect();
        for (label, mut f) in [
            ("split", SymmetricFactor::ldlt(&supernodal, &a).unwrap()),
            (
                "one-thread",
                SymmetricFactor::ldlt(&supernodal, &a).unwrap().sequential(),
            ),
        ] {
            let mut x = rhs.clone();
            group.bench_function(BenchmarkId::new(format!("solve6/{label}/{name}"), n), |b| {
                b.iter(|| {
                    x.copy_from_slice(&rhs);
                    f.solve_block_in_place(&mut x, 6);
                    std::hint::black_box(x[0])
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_factor);
criterion_main!(benches);
