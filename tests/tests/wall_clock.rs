//! Host wall-clock bound on one controller tick.
//!
//! The paper's OTA2 controller (robust preset, Algorithm 2, both loops, `f32` as on the MCU and
//! `f64` as in host-sim) ticks the nominal wing for 100,000 ticks (100 s at 1 kHz). Each tick is
//! timed on its own with `Instant`; the test requires the worst tick to take under
//! [`BOUND_NS`] = 50 microseconds, a twentieth of the 1 ms period.
//!
//! Margin, stated: a tick takes about 0.4 microseconds (median; worst about 0.7) in the test (dev)
//! profile on the 2-core CI host (`opt-level = 1` in the workspace's dev profile; 0.21 us in release,
//! see docs/BENCHMARKS.md), so the bound sits about 70 times above the worst tick and 20 times under
//! the budget. It assumes an optimised test profile: at `opt-level = 0` a tick took about 37 us
//! (before the upper-triangle critic updates).
//!
//! Why it cannot flake on a loaded 2-core machine: the one thing that can make a single tick take
//! milliseconds of wall-clock time is the thread being preempted in the middle of it. So the same
//! deterministic 100,000-tick sequence is run [`REPEATS`] times, and the bound applies, for each
//! tick index, to the fastest of its repetitions: a tick index fails only if it is slow in every
//! repetition, which preemption (random, a few times a second) does not do, while a tick whose own
//! work is too slow is slow every time. The per-repetition worst (preemption included) is printed
//! for information only.
//!
//! It is not an instruction count (tests/tests/timing_mcu.rs counts those, exactly, on the
//! Cortex-M4F under QEMU): wall-clock time on a shared host is only good for a wide bound.

use std::hint::black_box;
use std::time::Instant;

use adaptrack::{Algorithm, Mode};
use flexwing::presets::{self, WingController};
use nalgebra::{RealField, SVector};

/// Ticks per repetition (100 s of the 1 kHz loop).
const TICKS: usize = 100_000;
/// Repetitions of the same deterministic sequence.
const REPEATS: usize = 3;
/// The bound on the worst tick, nanoseconds: 50 microseconds, 1/20 of the 1 ms period.
const BOUND_NS: u64 = 50_000;

/// Per-tick wall-clock nanoseconds of one run of the sequence.
fn run_once<T: RealField + Copy>(narrow: impl Fn(f64) -> T, widen: impl Fn(T) -> f64) -> Vec<u64> {
    let config = presets::wing_robust::<T>(Mode::TrackerAndOptimizer, Algorithm::Modified);
    let mut controller = WingController::<T>::try_new(config).expect("the robust preset is valid");
    let mut wing = flexwing::Wing::nominal();
    let mut times = Vec::with_capacity(TICKS);
    for k in 0..TICKS {
        let t = k as f64 * flexwing::TS_PAPER;
        let reference = narrow(flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG);
        let x = SVector::<T, 5>::from_fn(|i, _| narrow(wing.state()[i]));
        let start = Instant::now();
        let report = controller.tick(black_box(&x), black_box(reference));
        let elapsed = start.elapsed();
        black_box(&report);
        times.push(u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX));
        wing.step(widen(report.command[0]));
    }
    times
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn check<T: RealField + Copy>(name: &str, narrow: impl Fn(f64) -> T + Copy, widen: impl Fn(T) -> f64 + Copy) {
    let runs: Vec<Vec<u64>> = (0..REPEATS).map(|_| run_once(narrow, widen)).collect();
    let best: Vec<u64> = (0..TICKS).map(|k| runs.iter().map(|r| r[k]).min().unwrap_or(u64::MAX)).collect();
    let mut sorted = best.clone();
    sorted.sort_unstable();
    let worst = *sorted.last().expect("ticks were run");
    let worst_k = best.iter().position(|t| *t == worst).unwrap_or(0);
    let raw_worst: Vec<u64> = runs.iter().map(|r| r.iter().copied().max().unwrap_or(0)).collect();
    eprintln!(
        "timing_host {name}: {TICKS} ticks x {REPEATS}: median {} ns, p99 {} ns, p99.9 {} ns, worst {} ns \
         (tick {worst_k}; fastest of {REPEATS} repetitions); worst per repetition incl. preemption {:?} ns; \
         bound {BOUND_NS} ns",
        percentile(&sorted, 0.5),
        percentile(&sorted, 0.99),
        percentile(&sorted, 0.999),
        worst,
        raw_worst,
    );
    assert!(
        worst < BOUND_NS,
        "{name}: tick {worst_k} took {worst} ns in each of {REPEATS} repetitions, over the {BOUND_NS} ns bound \
         (1/20 of the 1 ms period); median {} ns. (A median of tens of microseconds means an unoptimised \
         test profile: the bound assumes the workspace's dev profile, opt-level 1, where a tick takes \
         about 0.4 us; at opt-level 0 it took about 37 us.)",
        percentile(&sorted, 0.5)
    );
}

#[test]
fn ota2_f32_worst_tick_is_under_50_microseconds() {
    check::<f32>("ota2 f32", |v| v as f32, f64::from);
}

#[test]
fn ota2_f64_worst_tick_is_under_50_microseconds() {
    check::<f64>("ota2 f64", |v| v, |v| v);
}
