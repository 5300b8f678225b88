//! Criterion group `assembly`: spec text → mesh → assembled
//! `SecondOrderSystem` (M, D, K on one pattern) for the space-station
//! family at about 10³, 10⁴, 10⁵ and 10⁶ DOF (the bundled medium and
//! large stations are the last two).
//!
//! `cargo bench --bench assembly -- --sample-size 10`
mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_fem::{assembly::assemble, spec::parse_spec};

fn spec(refine: usize) -> String {
    common::bundled_spec_with(
        "station_medium.toml",
        "refine",
        &format!("refine = {refine}"),
    )
}

fn bench_assembly(c: &mut Criterion) {
    let mut group = c.benchmark_group("assembly");
    // refine 1, 5, 43, 427 → 1,002 / 10,386 / 99,534 / 1,000,398 DOF
    for refine in [1usize, 5, 43, 427] {
        let text = spec(refine);
        let n = assemble(&parse_spec(&text, "bench.toml").unwrap())
            .unwrap()
            .n();
        if n > 200_000 {
            group.sample_size(10);
        }
        group.bench_with_input(BenchmarkId::new("station_dof", n), &text, |b, text| {
            b.iter(|| {
                let mesh = parse_spec(text, "bench.toml").unwrap();
                let sys = assemble(&mesh).unwrap();
                std::hint::black_box(sys.K.val().len())
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_assembly);
criterion_main!(benches);
