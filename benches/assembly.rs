//! Criterion group `assembly`: spec text → mesh → assembled
//! `SecondOrderSystem` (M, D, K on one pattern) for the stage ladder of
//! `benches/common`: 1,002 / 17,748 / 99,534 / 1,003,506 DOF (the bundled
//! medium and large stations are the last two).
//!
//! `cargo bench --bench assembly -- --sample-size 10`
mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dashpot_fem::{assembly::assemble, spec::parse_spec};

fn bench_assembly(c: &mut Criterion) {
    let mut group = c.benchmark_group("assembly");
    for name in common::STAGE_LADDER {
        let text = common::spec_text(name);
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
