//! Host benchmarks of whole simulations (criterion): the paper's 10 s nominal scenario (10 001
//! ticks at 1 kHz, plant and metrics included) for each learned mode, in `f64` and (OTA2) `f32`,
//! and the uncertain scenario (Ts = 5 ms, 2 001 ticks, the plant perturbed and re-discretised
//! every tick, learning rates drawn every tick).
//!
//! Run: `cargo bench -p host-sim --bench simulate` (about a minute); docs/BENCHMARKS.md has the
//! medians.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, Precision, ScenarioName};
use host_sim::trace::Record;

fn run(spec: &RunSpec) -> usize {
    let trace = simulate(spec, Record::METRICS).expect("the scenario runs");
    trace.t.len()
}

fn nominal(c: &mut Criterion) {
    for mode in ModeName::LEARNED {
        let spec = RunSpec::new(mode, ScenarioName::Nominal);
        assert_eq!(run(&spec), 10_001);
        c.bench_function(&format!("simulate/nominal/{}/f64", mode.label()), |b| {
            b.iter(|| black_box(run(black_box(&spec))))
        });
    }
    let spec = RunSpec { precision: Precision::F32, ..RunSpec::new(ModeName::Ota2, ScenarioName::Nominal) };
    c.bench_function("simulate/nominal/ota2/f32", |b| b.iter(|| black_box(run(black_box(&spec)))));
}

fn uncertain(c: &mut Criterion) {
    let spec = RunSpec::new(ModeName::Ota2, ScenarioName::Uncertain);
    assert_eq!(run(&spec), 2_001);
    c.bench_function("simulate/uncertain/ota2/f64", |b| b.iter(|| black_box(run(black_box(&spec)))));
}

criterion_group! {
    name = simulations;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    targets = nominal, uncertain
}
criterion_main!(simulations);
