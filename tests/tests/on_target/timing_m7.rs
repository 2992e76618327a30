//! The Q-learning LQT learner in double precision on a Cortex-M7 with a double-precision FPU:
//! every tick's instructions, counted exactly, and the host's bits.
//!
//! In `f32` (the Cortex-M4F's precision) the learner adopts no gain on the wing; in `f64` it
//! converges (docs/REPRODUCTION.md). On an MCU whose FPU computes in double precision (the
//! Cortex-M7's FPv5-D16) the `f64` learner is within the 8 x 8 learner's goal of issue 13 (15 000
//! instructions per tick). This test builds the timing rig's `adaptrack-qlqt-f64`
//! (`firmware-template/rigs/timing/src/bin/qlqt_f64.rs`; `-C target-cpu=cortex-m7` and the rig's
//! `fpu-f64` feature, into its own target directory), runs it on QEMU's `mps2-an500` (a Cortex-M7)
//! with the instruction-counting plugin, and checks, with the M4F test's parser and checks
//! ([`super::timing_mcu`]):
//! - every tick within the ratchet [`BUDGET`] (the worst measured plus 2 %) and the goal, and the
//!   spread within [`SPREAD_LIMIT`] (about twice the measured), over a run that converges and then
//!   passes through bad input, holding and the neutral command;
//! - the commands' digest and the learned gain's bits equal the host's (the rig's library ticked
//!   without markers): the FPU's `vsqrt.f64` and double arithmetic give the host's bits;
//! - the learned gain is within 8e-5 of the model-based LQT gain (measured 4.05e-5, the host's).
//!
//! Measured (2026-12-22): cheapest tick 12 634, worst 12 932 instructions, spread 2.30 %; with
//! libm's software root instead of `vsqrt.f64`, 15 792 / 16 091 (the same bits).
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target, as the M4F test;
//! `ADAPTRACK_SKIP_QEMU=1` skips it (with a `SKIPPED` line) except when `CI` is set.

use super::timing_mcu::{
    BUILD_TIMEOUT_S, MAX_SPREAD, Measurement, QLQT_GOAL, Tick, check_run, describe_run, extremes, parse,
    run_counted,
};
use adaptrack_tests::inner::{build_icount_plugin, cargo, describe, rig, run, skip_qemu, target_dir};
use std::sync::OnceLock;

/// The run's name in the firmware's output.
const RUN: &str = "qlqt-f64";

/// The ratchet: the worst tick measured (12 932, net of the markers) plus 2 %, rounded up.
const BUDGET: u64 = 13_191;

/// About twice the measured spread (2.30 %).
const SPREAD_LIMIT: f64 = 0.046;

/// The learned gain's largest distance from the LQT gain, relative (measured 4.05e-5).
const GAIN_TOLERANCE: f64 = 8e-5;

/// What one QEMU run printed and counted.
struct Output {
    /// The ticks' counts and status bits, and the commands' digest (the M4F test's parser).
    measurement: Measurement,
    /// The learned gain `[K_x; K_w]` at the end of the run, as bit patterns.
    gain_bits: Vec<u64>,
}

/// Builds and runs the firmware once for every test of this module (cached); `None` when skipped.
fn output() -> Option<&'static Output> {
    static CELL: OnceLock<Option<Output>> = OnceLock::new();
    CELL.get_or_init(|| {
        if skip_qemu("timing_m7") {
            return None;
        }
        Some(measure())
    })
    .as_ref()
}

/// Builds the plugin and the Cortex-M7 firmware, runs it on QEMU and parses what it printed.
fn measure() -> Output {
    let plugin = build_icount_plugin().unwrap_or_else(|e| panic!("{e}"));
    // Its own target directory: the M4F's builds of the same rig have other flags.
    let dir = target_dir().join("cortex-m7");
    let dir_arg = dir.display().to_string();
    let build = run(
        &rig("timing"),
        BUILD_TIMEOUT_S,
        cargo(),
        &[
            "build",
            "--release",
            "--bin",
            "adaptrack-qlqt-f64",
            "--features",
            "fpu-f64",
            "--config",
            "build.rustflags = [\"-C\", \"target-cpu=cortex-m7\"]",
            "--target-dir",
            dir_arg.as_str(),
        ],
    );
    assert!(
        build.status.success(),
        "{}",
        describe(
            "`cargo build` of adaptrack-qlqt-f64 for the Cortex-M7 in firmware-template/rigs/timing/",
            &build
        )
    );
    let elf = dir.join("thumbv7em-none-eabihf/release/adaptrack-qlqt-f64");
    let (stdout, counts) = run_counted(&plugin, "cortex-m7", "mps2-an500", &elf, "adaptrack-qlqt-f64");
    let gain_bits = stdout
        .lines()
        .find_map(|l| l.strip_prefix("gain "))
        .unwrap_or_else(|| panic!("no gain line:\n{stdout}"))
        .split_whitespace()
        .map(|h| u64::from_str_radix(h, 16).unwrap_or_else(|e| panic!("gain {h}: {e}")))
        .collect();
    Output { measurement: parse(&stdout, &counts), gain_bits }
}

/// The run's measured ticks, in order.
fn ticks(out: &Output) -> &[Tick] {
    out.measurement.runs.get(RUN).unwrap_or_else(|| panic!("the firmware ran no {RUN}"))
}

#[test]
fn the_f64_learner_on_the_cortex_m7_fits_its_budget_the_goal_and_its_spread() {
    let Some(out) = output() else { return };
    let ticks = ticks(out);
    assert_eq!(ticks.len(), adaptrack_timing::qlqt_f64::TICKS as usize);
    eprintln!("timing_m7: markers cost {} instructions (subtracted)", out.measurement.calibration);
    eprint!("{}", describe_run(RUN, ticks, BUDGET));
    eprintln!(
        "    absolute goal {QLQT_GOAL} ({:.1} % used)",
        extremes(ticks).1 as f64 / QLQT_GOAL as f64 * 100.0
    );
    check_run(RUN, ticks, BUDGET, QLQT_GOAL, SPREAD_LIMIT.min(MAX_SPREAD)).unwrap_or_else(|e| panic!("{e}"));
    // Not vacuous: the measured ticks include learning, bad input, holding and the neutral command.
    for flag in [
        adaptrack::Status::NONE,
        adaptrack::Status::MEASUREMENT_FAULT,
        adaptrack::Status::REFERENCE_FAULT,
        adaptrack::Status::HOLDING,
        adaptrack::Status::NEUTRAL,
        adaptrack::Status::LEARNING_SKIPPED,
    ] {
        let bits = flag.bits() as u16;
        let n = ticks.iter().filter(|t| if bits == 0 { t.status == 0 } else { t.status & bits != 0 }).count();
        assert!(n > 0, "no tick was {flag}: the measurement would be vacuous");
    }
    // And the checks can fail: one instruction below the worst tick, as budget or as goal, and a
    // spread limit just below the measured spread.
    let (min, max) = extremes(ticks);
    assert!(check_run(RUN, ticks, max - 1, u64::MAX, 1.0).is_err());
    assert!(check_run(RUN, ticks, u64::MAX, max - 1, 1.0).is_err_and(|e| e.contains("absolute goal")));
    let spread = (max - min) as f64 / max as f64;
    assert!(check_run(RUN, ticks, u64::MAX, u64::MAX, spread * 0.99).is_err_and(|e| e.contains("spread")));
}

#[test]
fn the_f64_learner_on_the_cortex_m7_computes_the_hosts_bits_and_converges() {
    let Some(out) = output() else { return };
    let (digest, gain_bits) = adaptrack_timing::qlqt_f64::host_run().unwrap_or_else(|e| panic!("{e}"));
    let target_digest = out.measurement.digests.get(&format!("{RUN}/nominal")).copied();
    assert_eq!(
        target_digest,
        Some(digest),
        "the commands' digest: M7 {target_digest:08x?}, host {digest:08x}"
    );
    assert_eq!(out.gain_bits, gain_bits.to_vec(), "the learned gain's bits: M7 against host");
    let gain: Vec<f64> = out.gain_bits.iter().map(|b| f64::from_bits(*b)).collect();
    let lqt = adaptrack_timing::QLQT_INITIAL_GAIN;
    let distance = gain.iter().zip(lqt).map(|(g, l)| (g - l) * (g - l)).sum::<f64>().sqrt();
    let error = distance / lqt.iter().map(|l| l * l).sum::<f64>().sqrt();
    eprintln!("timing_m7: learned gain {gain:?}, relative error {error:.3e} against the LQT gain");
    assert!(error < GAIN_TOLERANCE, "the M7's learned gain is {error:.3e} from the LQT gain: {gain:?}");
}
