//! The firmware on an emulated MCU agrees with the host bit for bit.
//!
//! Builds `firmware-template/` (its own workspace, `thumbv7em-none-eabihf`), runs the nominal OTA2
//! scenario on QEMU's `mps2-an386` (Cortex-M4F) with the wing simulated on the MCU, parses the
//! machine-readable lines it prints, runs the same scenario in host-sim (`--precision f32`: f32
//! controller, f64 plant), and requires the final tracker and optimizer gains and the RMS tracking
//! error (the plant's roll against the reference, both in f64) to be equal.
//!
//! Tolerance: none. Both sides do IEEE-754 binary32/binary64 arithmetic in the same order with
//! round-to-nearest (the M4F's single-precision FPU, soft-float f64 on the target; SSE on the
//! host; Rust never contracts to FMA or reassociates), and every transcendental function (the
//! reference's `sin`, the RMS's `sqrt`) comes from `libm` on both sides, so the bit patterns must
//! match exactly. A mismatch is reported with its size in ulps and as a relative difference.
//!
//! Deadline: the firmware's SysTick period is the task's budget, 1 ms of a 168 MHz Cortex-M4F,
//! [`M4F_1MS`] instructions: under `-icount shift=0` (1 instruction = 1 ns) that is 168 us of
//! virtual time, 4 200 counts of QEMU's 25 MHz SysTick. A tick that runs over the budget finds
//! SysTick pending at its end and is counted in `overruns`, so `overruns 0` holds every one of
//! the 10 001 ticks (controller tick, simulated plant and logging) to the budget. The test also
//! checks that the period the firmware reports is that budget (so it cannot be loosened without
//! failing here) and that the worst task (`max_tick_counts`) fits it ([`check_deadline`]).
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/ci.sh` installs
//! both). Fails with a clear message when QEMU is missing; `ADAPTRACK_SKIP_QEMU=1` skips it (with a
//! `SKIPPED` line) except when `CI` is set, where a skip fails.

use adaptrack_tests::goals::M4F_1MS;
use adaptrack_tests::inner::{cargo, describe, firmware_workspace, qemu_available, run, skip_qemu};
use std::collections::BTreeMap;
use std::process::Output;
use std::time::Instant;

use host_sim::metrics::summarize;
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, Precision, ScenarioName};
use host_sim::trace::Record;

/// Upper bound for building the firmware (a cold release build with fat LTO takes about a minute).
const BUILD_TIMEOUT_S: u32 = 1200;
/// Upper bound for the QEMU run (it takes about a second with `-icount`).
const RUN_TIMEOUT_S: u32 = 120;

/// `timeout <secs> cargo <args>` in `firmware-template/`, with the outer build's variables removed.
fn firmware_cargo(secs: u32, args: &[&str]) -> Output {
    run(&firmware_workspace(), secs, cargo(), args)
}

/// `key -> [value, bits...]` for every `key value [0xbits]` line.
fn parse(stdout: &str) -> BTreeMap<String, Vec<String>> {
    stdout
        .lines()
        .filter_map(|line| {
            let mut words = line.split_whitespace();
            let key = words.next()?;
            let rest: Vec<String> = words.map(str::to_owned).collect();
            let machine = key.chars().all(|c| c.is_ascii_alphanumeric() || "_[]".contains(c));
            (machine && !rest.is_empty()).then(|| (key.to_owned(), rest))
        })
        .collect()
}

fn hex_bits(s: &str) -> u64 {
    let digits = s.strip_prefix("0x").unwrap_or_else(|| panic!("{s:?} is not 0x-prefixed hex"));
    u64::from_str_radix(digits, 16).unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

fn lookup<'a>(values: &'a BTreeMap<String, Vec<String>>, key: &str, stdout: &str) -> &'a [String] {
    values.get(key).unwrap_or_else(|| panic!("the firmware printed no `{key}` line:\n{stdout}"))
}

/// A float line's value, checking that its decimal and its hex agree.
fn f32_value(values: &BTreeMap<String, Vec<String>>, key: &str, stdout: &str) -> f32 {
    let v = lookup(values, key, stdout);
    assert_eq!(v.len(), 2, "`{key}` line should be `{key} value 0xbits`: {v:?}");
    let bits = hex_bits(&v[1]);
    let value = f32::from_bits(u32::try_from(bits).unwrap_or_else(|_| panic!("{key}: f32 bits too wide")));
    assert_eq!(
        v[0].parse::<f32>().ok().map(f32::to_bits),
        Some(value.to_bits()),
        "{key}: decimal and hex disagree"
    );
    value
}

fn f64_value(values: &BTreeMap<String, Vec<String>>, key: &str, stdout: &str) -> f64 {
    let v = lookup(values, key, stdout);
    assert_eq!(v.len(), 2, "`{key}` line should be `{key} value 0xbits`: {v:?}");
    let value = f64::from_bits(hex_bits(&v[1]));
    assert_eq!(
        v[0].parse::<f64>().ok().map(f64::to_bits),
        Some(value.to_bits()),
        "{key}: decimal and hex disagree"
    );
    value
}

fn count(values: &BTreeMap<String, Vec<String>>, key: &str, stdout: &str) -> u64 {
    let v = lookup(values, key, stdout);
    v[0].parse().unwrap_or_else(|e| panic!("{key}: {:?} is not a count: {e}", v[0]))
}

/// host-sim's own run of the nominal OTA2 scenario in f32 (robust preset, f64 plant, 10 s at
/// Ts = 1 ms): the final gains and the RMS tracking error its summary reports.
fn host_run() -> ([f32; 3], [f32; 5], f64) {
    let spec = RunSpec { precision: Precision::F32, ..RunSpec::new(ModeName::Ota2, ScenarioName::Nominal) };
    let trace = simulate(&spec, Record::METRICS).expect("host-sim runs the nominal scenario");
    let summary = summarize(&trace, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
    assert_eq!(summary.ticks, 10_001);
    // The gains are f32 in the controller; host-sim widens them to f64 exactly, so narrowing back
    // is exact too.
    let mut tracker = [0.0f32; 3];
    tracker.iter_mut().zip(&summary.tracker_gains).for_each(|(o, g)| *o = *g as f32);
    let mut optimizer = [0.0f32; 5];
    optimizer.iter_mut().zip(&summary.optimizer_gains).for_each(|(o, g)| *o = *g as f32);
    (tracker, optimizer, summary.rms_error_deg)
}

/// Distance in ulps between two finite floats of the same sign convention (via ordered bits).
fn ulps_f32(a: f32, b: f32) -> u64 {
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        i64::from(if i < 0 { i32::MIN - i } else { i })
    };
    key(a).abs_diff(key(b))
}

fn ulps_f64(a: f64, b: f64) -> u64 {
    let key = |x: f64| {
        let i = x.to_bits() as i64;
        i128::from(if i < 0 { i64::MIN - i } else { i })
    };
    u64::try_from(key(a).abs_diff(key(b))).unwrap_or(u64::MAX)
}

/// Instructions per second of virtual time under the runner's `-icount shift=0`.
const ICOUNT_INSTRUCTIONS_PER_S: u64 = 1_000_000_000;

/// Ratchets on the firmware's whole 1 kHz task and its stack (the measured figures plus 2 %,
/// rounded up; update them with the measured numbers in the commit message), beside the
/// deadline: measured worst task 516 SysTick counts (20 640 instructions), mean 414 counts,
/// stack high-water mark 9 208 bytes (opt-level 3, default features).
const WORST_TASK_BUDGET_COUNTS: u64 = 527;
const MEAN_TASK_BUDGET_COUNTS: u64 = 423;
const STACK_BUDGET_BYTES: u64 = 9_384;
/// The stack's absolute goal: 16 KiB, so that with the static RAM's goal (48 KiB,
/// tests/tests/on_target/firmware_sizes.rs) the template fits 64 KiB of SRAM.
const STACK_GOAL_BYTES: u64 = 16 * 1024;

/// The deadline check, from the firmware's `period_counts`, `timer_hz` and `max_tick_counts`: its
/// SysTick period (the deadline an overrun is counted against) must be [`M4F_1MS`] instructions
/// exactly (`10^9 / timer_hz` instructions a count), and the worst task must fit it. Returns the
/// worst task in instructions.
fn check_deadline(max_tick_counts: u64, period_counts: u64, timer_hz: u64) -> Result<u64, String> {
    if timer_hz == 0 || !ICOUNT_INSTRUCTIONS_PER_S.is_multiple_of(timer_hz) {
        return Err(format!("timer_hz {timer_hz}: not a whole number of instructions a count"));
    }
    let per_count = ICOUNT_INSTRUCTIONS_PER_S / timer_hz;
    let deadline = period_counts * per_count;
    if deadline != M4F_1MS {
        return Err(format!(
            "the firmware's deadline (its SysTick period) is {period_counts} counts, {deadline} instructions, \
             not the tick budget of 1 ms at 168 MHz ({M4F_1MS} instructions)"
        ));
    }
    let worst = max_tick_counts * per_count;
    if worst > M4F_1MS {
        return Err(format!(
            "the firmware's worst task took {max_tick_counts} of {period_counts} SysTick counts, {worst} \
             instructions: over the tick budget of 1 ms at 168 MHz ({M4F_1MS} instructions)"
        ));
    }
    Ok(worst)
}

#[test]
fn the_deadline_check_fails_over_1_ms_at_168_mhz() {
    // 40 instructions a count: 4 200 counts is the budget exactly, 4 201 is over.
    assert_eq!(check_deadline(518, 4_200, 25_000_000), Ok(20_720));
    assert_eq!(check_deadline(4_200, 4_200, 25_000_000), Ok(168_000));
    assert!(check_deadline(4_201, 4_200, 25_000_000).unwrap_err().contains("over the tick budget"));
    // A period other than the budget: the old 1 kHz period of the 25 MHz clock (1 000 000
    // instructions), or one a count short.
    assert!(check_deadline(518, 25_000, 25_000_000).unwrap_err().contains("not the tick budget"));
    assert!(check_deadline(518, 4_199, 25_000_000).unwrap_err().contains("not the tick budget"));
    assert!(check_deadline(1, 4_200, 0).is_err());
    assert!(check_deadline(1, 4_200, 24_000_000).is_err());
}

#[test]
fn firmware_on_qemu_matches_the_host_bit_for_bit() {
    if skip_qemu("firmware_qemu") {
        return;
    }
    assert!(
        qemu_available(),
        "qemu-system-arm is not installed (or does not run). Install it with \
         `apt-get update && apt-get install -y --no-install-recommends qemu-system-arm` \
         (scripts/ci.sh does this), or set ADAPTRACK_SKIP_QEMU=1 to skip this test (outside CI)."
    );

    let started = Instant::now();
    let build = firmware_cargo(BUILD_TIMEOUT_S, &["build", "--release"]);
    assert!(
        build.status.success(),
        "{}\n(is the target installed? `rustup target add thumbv7em-none-eabihf`)",
        describe("`cargo build --release` in firmware-template/", &build)
    );
    let built = started.elapsed();
    let run = firmware_cargo(RUN_TIMEOUT_S, &["run", "--release"]);
    assert!(run.status.success(), "{}", describe("`cargo run --release` (QEMU) in firmware-template/", &run));
    let ran = started.elapsed() - built;
    eprintln!("firmware_qemu: build {:.1} s, QEMU run {:.1} s", built.as_secs_f64(), ran.as_secs_f64());

    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let values = parse(&stdout);
    let fw_tracker: [f32; 3] =
        std::array::from_fn(|i| f32_value(&values, &format!("tracker_gain[{i}]"), &stdout));
    let fw_optimizer: [f32; 5] =
        std::array::from_fn(|i| f32_value(&values, &format!("optimizer_gain[{i}]"), &stdout));
    let fw_rms = f64_value(&values, "rms_error_deg", &stdout);
    assert_eq!(count(&values, "ticks", &stdout), 10_001, "the firmware ran the wrong number of ticks");
    assert_eq!(
        count(&values, "overruns", &stdout),
        0,
        "ticks over the budget of 1 ms at 168 MHz ({M4F_1MS} instructions, the firmware's SysTick period) \
         on the emulated MCU:\n{stdout}"
    );
    let worst = check_deadline(
        count(&values, "max_tick_counts", &stdout),
        count(&values, "period_counts", &stdout),
        count(&values, "timer_hz", &stdout),
    )
    .unwrap_or_else(|e| panic!("{e}\n{stdout}"));
    eprintln!("firmware_qemu: worst task {worst} instructions of the {M4F_1MS}-instruction deadline");
    for (key, budget) in [
        ("max_tick_counts", WORST_TASK_BUDGET_COUNTS),
        ("mean_tick_counts", MEAN_TASK_BUDGET_COUNTS),
        ("stack_bytes", STACK_BUDGET_BYTES.min(STACK_GOAL_BYTES)),
    ] {
        let measured = count(&values, key, &stdout);
        eprintln!("firmware_qemu: {key} {measured} (budget {budget})");
        assert!(
            0 < measured && measured <= budget,
            "{key} {measured}, budget {budget} (0: not measured):\n{stdout}"
        );
    }
    assert_eq!(count(&values, "fault_ticks", &stdout), 0, "the controller flagged faults:\n{stdout}");
    // The weight store: a snapshot every second plus one on shutdown, and the last one restores.
    assert_eq!(count(&values, "snapshots_saved", &stdout), 11, "snapshots stored:\n{stdout}");
    assert_eq!(
        count(&values, "restore_check_ok", &stdout),
        1,
        "the stored snapshot did not restore:\n{stdout}"
    );

    let (host_tracker, host_optimizer, host_rms) = host_run();
    let mut mismatches = Vec::new();
    for (name, fw, host) in fw_tracker
        .iter()
        .zip(&host_tracker)
        .enumerate()
        .map(|(i, (f, h))| (format!("tracker_gain[{i}]"), *f, *h))
        .chain(
            fw_optimizer
                .iter()
                .zip(&host_optimizer)
                .enumerate()
                .map(|(i, (f, h))| (format!("optimizer_gain[{i}]"), *f, *h)),
        )
    {
        if fw.to_bits() != host.to_bits() {
            let rel = f64::from((fw - host).abs()) / f64::from(host.abs()).max(f64::MIN_POSITIVE);
            mismatches
                .push(format!("{name}: firmware {fw} host {host} ({} ulp, rel {rel:e})", ulps_f32(fw, host)));
        }
    }
    if fw_rms.to_bits() != host_rms.to_bits() {
        let rel = (fw_rms - host_rms).abs() / host_rms.abs();
        mismatches.push(format!(
            "rms_error_deg: firmware {fw_rms} host {host_rms} ({} ulp, rel {rel:e})",
            ulps_f64(fw_rms, host_rms)
        ));
    }
    assert!(
        mismatches.is_empty(),
        "firmware (QEMU) and host differ; they must be bit-identical:\n  {}\nfirmware output:\n{stdout}",
        mismatches.join("\n  ")
    );
    assert!(
        host_tracker.iter().any(|g| *g != 0.0),
        "the tracker learned nothing: the comparison would be vacuous"
    );
}
