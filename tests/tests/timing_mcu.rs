//! Deterministic per-tick budget on the Cortex-M4F: every tick's instructions, counted exactly.
//!
//! Builds the timing firmware (`firmware-timing/`, its own workspace, `thumbv7em-none-eabihf`,
//! release profile: opt-level 3, fat LTO, as the shipped firmware) and the instruction-counting
//! QEMU plugin (`tools/icount-plugin/`, a cdylib on crates.io's `qemu-plugin-sys`, plugin API v1),
//! runs the firmware on QEMU's `mps2-an386` with the plugin, and matches the count of every tick
//! (the instructions between the firmware's `adaptrack_tick_begin` and `adaptrack_tick_end`
//! markers, minus the markers' own cost measured on empty regions) with the status bits the
//! firmware printed for that tick.
//!
//! The runs (see `firmware-timing/src/lib.rs`): STA1, STA2, OTA1 and OTA2 on the flexible wing, an
//! 8 x 8 state critic on a chain of integrators, and the `rls` preset (recursive-least-squares
//! critics) on the wing, tracker only and tracker plus optimizer; each is three segments of 1000
//! ticks (steady learning, saturation, the H_cc guard firing), every segment with NaN / +-inf
//! measurements, a NaN burst that goes from holding to neutral, and a NaN reference.
//!
//! The tests assert, for each run: the worst tick is at or below its budget in [`BUDGETS`]; the
//! spread between the cheapest and the dearest tick is at most [`MAX_SPREAD`] of the dearest; and
//! every condition actually happened (so neither check is vacuous). A further test feeds the
//! measured counts to the same checks with a budget one instruction below the worst tick and a
//! spread limit below the measured spread, and requires both to fail.
//!
//! Counts are instructions, not cycles: QEMU models no pipeline, flash wait states or FPU
//! latencies. They repeat exactly from run to run. As a cross-check independent of the plugin,
//! the firmware also reads SysTick around each tick: with `-icount shift=0` one count of the
//! 25 MHz SysTick is 40 instructions, and the two measures must agree.
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/ci-timing.sh`
//! installs both). Fails with a clear message when QEMU is missing, unless
//! `ADAPTRACK_SKIP_QEMU=1`.

use adaptrack_tests::inner::{cargo, describe, repo, run};
use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Instant;

/// Instruction budget of one tick on the Cortex-M4F, per run: the worst tick measured (net of
/// the markers) plus 2 %, rounded up. Update this table after a core change (the test prints the
/// measured figures); docs/BENCHMARKS.md quotes them. Measured at opt-level 3 on the core with the
/// `Scalar` trait, contiguous-slice folds and entry-wise commits (opaque for the RLS covariances), the
/// gradient step's factor divided last,
/// all seven runs in one firmware:
///
/// | run | cheapest | worst measured | spread | budget |
/// | --- | ---: | ---: | ---: | ---: |
/// | sta1 | 854 | 871 | 1.95 % | 889 |
/// | sta2 | 853 | 870 | 1.95 % | 888 |
/// | ota1 | 1 800 | 1 836 | 1.96 % | 1 873 |
/// | ota2 | 1 799 | 1 835 | 1.96 % | 1 872 |
/// | critic8x8 | 3 514 | 3 565 | 1.43 % | 3 637 |
/// | rls-sta | 4 783 | 4 818 | 0.73 % | 4 915 |
/// | rls-ota | 29 221 | 29 294 | 0.25 % | 29 880 |
///
/// (OTA2 meets issue 6's 4 000 with room; `rls-ota` is 17 % of a 1 ms tick at 168 MHz counted as
/// one cycle per instruction.)
const BUDGETS: [(&str, u64); 7] = [
    ("sta1", 889),
    ("sta2", 888),
    ("ota1", 1_873),
    ("ota2", 1_872),
    ("critic8x8", 3_637),
    ("rls-sta", 4_915),
    ("rls-ota", 29_880),
];

/// The runs without an optimizer (no state critic, so no optimizer guard to fire).
const TRACKER_ONLY: [&str; 3] = ["sta1", "sta2", "rls-sta"];

/// Largest allowed spread, `(dearest - cheapest) / dearest`, over all the ticks of a run.
const MAX_SPREAD: f64 = 0.05;

/// SysTick cross-check: `40 * systick_counts` may differ from the plugin's count of the region by
/// one SysTick count (the reads' phase) plus the few instructions of the SysTick reads and calls
/// around the markers.
const SYSTICK_TOLERANCE: i64 = 40 + 80;

/// Upper bound for building the firmware or the plugin (a cold release build with fat LTO takes
/// about half a minute).
const BUILD_TIMEOUT_S: u32 = 1200;
/// Upper bound for the QEMU run (it takes about 10 s, most of it the rls-ota run).
const RUN_TIMEOUT_S: u32 = 300;

/// Status bits, as in `adaptrack::Status` (checked against it below).
mod bits {
    pub const MEASUREMENT_FAULT: u16 = 1 << 0;
    pub const REFERENCE_FAULT: u16 = 1 << 1;
    pub const HOLDING: u16 = 1 << 4;
    pub const NEUTRAL: u16 = 1 << 5;
    pub const LEARNING_SKIPPED: u16 = 1 << 6;
    pub const TRACKER_GUARD: u16 = 1 << 7;
    pub const OPTIMIZER_GUARD: u16 = 1 << 8;
    pub const SATURATED: u16 = 1 << 13;
}

/// One measured tick.
#[derive(Clone, Copy, Debug)]
struct Tick {
    segment: usize,
    status: u16,
    /// Instructions of the tick, net of the markers.
    instructions: u64,
    /// The same region's raw count and the SysTick counts around it (cross-check).
    raw: u64,
    systick: u64,
}

/// Everything one QEMU run measured: the markers' own cost and, per run, its ticks in order.
#[derive(Debug)]
struct Measurement {
    calibration: u64,
    segments: Vec<String>,
    runs: BTreeMap<String, Vec<Tick>>,
}

/// Builds the plugin and the firmware, runs QEMU once, and parses both outputs. Cached: every test
/// of this file shares one run. `None` when skipped.
fn measurement() -> Option<&'static Measurement> {
    static CELL: OnceLock<Option<Measurement>> = OnceLock::new();
    CELL.get_or_init(|| {
        if std::env::var("ADAPTRACK_SKIP_QEMU").is_ok_and(|v| v == "1") {
            eprintln!("timing_mcu: skipped (ADAPTRACK_SKIP_QEMU=1)");
            return None;
        }
        Some(measure())
    })
    .as_ref()
}

fn measure() -> Measurement {
    let qemu_ok = Command::new("qemu-system-arm")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        qemu_ok,
        "qemu-system-arm is not installed (or does not run). Install it with \
         `apt-get update && apt-get install -y --no-install-recommends qemu-system-arm` \
         (scripts/ci-timing.sh does this), or set ADAPTRACK_SKIP_QEMU=1 to skip this test."
    );
    let started = Instant::now();
    let plugin_dir = repo().join("tools").join("icount-plugin");
    let build = run(&plugin_dir, BUILD_TIMEOUT_S, cargo(), &["build", "--release"]);
    assert!(
        build.status.success(),
        "{}",
        describe("`cargo build --release` in tools/icount-plugin/", &build)
    );
    let plugin = plugin_dir.join("target/release/libadaptrack_icount_plugin.so");

    let firmware_dir = repo().join("firmware-timing");
    let build = run(&firmware_dir, BUILD_TIMEOUT_S, cargo(), &["build", "--release"]);
    assert!(
        build.status.success(),
        "{}\n(is the target installed? `rustup target add thumbv7em-none-eabihf`)",
        describe("`cargo build --release` in firmware-timing/", &build)
    );
    let elf = firmware_dir.join("target/thumbv7em-none-eabihf/release/adaptrack-timing");
    let built = started.elapsed();

    let counts_path =
        std::env::temp_dir().join(format!("adaptrack-timing-counts-{}.txt", std::process::id()));
    let plugin_arg = format!("file={},elf={},out={}", plugin.display(), elf.display(), counts_path.display());
    let elf_arg = elf.display().to_string();
    let args = [
        "-cpu",
        "cortex-m4",
        "-machine",
        "mps2-an386",
        "-nographic",
        "-semihosting-config",
        "enable=on,target=native",
        "-icount",
        "shift=0,align=off,sleep=off",
        "-plugin",
        plugin_arg.as_str(),
        "-kernel",
        elf_arg.as_str(),
    ];
    let qemu = run(&repo(), RUN_TIMEOUT_S, "qemu-system-arm", &args);
    assert!(qemu.status.success(), "{}", describe("the timing firmware on QEMU", &qemu));
    let ran = started.elapsed() - built;
    eprintln!("timing_mcu: builds {:.1} s, QEMU run {:.1} s", built.as_secs_f64(), ran.as_secs_f64());

    let counts_text = std::fs::read_to_string(&counts_path)
        .unwrap_or_else(|e| panic!("the plugin wrote no counts to {}: {e}", counts_path.display()));
    let _ = std::fs::remove_file(&counts_path);
    let errors: Vec<&str> = counts_text.lines().filter(|l| l.starts_with("# error")).collect();
    assert!(errors.is_empty(), "the plugin saw unbalanced markers: {errors:?}");
    let counts: Vec<u64> = counts_text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().parse().unwrap_or_else(|e| panic!("bad count line {l:?}: {e}")))
        .collect();
    parse(&String::from_utf8_lossy(&qemu.stdout), &counts)
}

/// Matches the firmware's records with the plugin's counts, in order.
fn parse(stdout: &str, counts: &[u64]) -> Measurement {
    let mut lines = stdout.lines();
    assert_eq!(lines.next(), Some("adaptrack-timing 1"), "unexpected firmware output:\n{stdout}");
    let calibration_regions: usize = lines
        .next()
        .and_then(|l| l.strip_prefix("calibration "))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no calibration line:\n{stdout}"));
    let calibration = &counts[..calibration_regions];
    assert!(
        calibration.iter().all(|c| *c == calibration[0]),
        "the markers' own cost varies: {calibration:?}"
    );
    let calibration = calibration[0];
    let mut next = calibration_regions;
    let mut segments = Vec::new();
    let mut runs: BTreeMap<String, Vec<Tick>> = BTreeMap::new();
    let mut current: Option<(String, usize)> = None;
    let mut done = false;
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["segment", run, segment, _ticks] => {
                segments.push(format!("{run}/{segment}"));
                current = Some(((*run).to_owned(), segments.len() - 1));
            }
            ["t", _first, records @ ..] => {
                let (run, segment) = current.clone().unwrap_or_else(|| panic!("records before a segment"));
                for record in records {
                    let (status, systick) =
                        record.split_once(':').unwrap_or_else(|| panic!("bad record {record:?}"));
                    let raw = *counts.get(next).unwrap_or_else(|| {
                        panic!("the firmware printed more ticks than the plugin counted ({})", counts.len())
                    });
                    next += 1;
                    runs.entry(run.clone()).or_default().push(Tick {
                        segment,
                        status: u16::from_str_radix(status, 16).unwrap_or_else(|e| panic!("{status}: {e}")),
                        instructions: raw - calibration,
                        raw,
                        systick: systick.parse().unwrap_or_else(|e| panic!("{systick}: {e}")),
                    });
                }
            }
            ["done"] => done = true,
            _ => {}
        }
    }
    assert!(done, "the firmware did not finish:\n{stdout}");
    assert_eq!(
        next,
        counts.len(),
        "the plugin counted {} regions, the firmware printed {next}",
        counts.len()
    );
    Measurement { calibration, segments, runs }
}

/// Worst and cheapest tick of a run.
fn extremes(ticks: &[Tick]) -> (u64, u64) {
    let min = ticks.iter().map(|t| t.instructions).min().unwrap_or(0);
    let max = ticks.iter().map(|t| t.instructions).max().unwrap_or(0);
    (min, max)
}

/// The budget and spread checks of one run (shared by the real test and the test of the test).
fn check_run(name: &str, ticks: &[Tick], budget: u64, max_spread: f64) -> Result<(), String> {
    let (min, max) = extremes(ticks);
    let spread = (max - min) as f64 / max as f64;
    let mut problems = Vec::new();
    if max > budget {
        let k = ticks.iter().position(|t| t.instructions == max).unwrap_or(0);
        problems.push(format!(
            "{name}: the dearest tick (#{k}, status {:#06x}) took {max} instructions, over the budget of {budget}",
            ticks[k].status
        ));
    }
    if spread > max_spread {
        let cheap = ticks.iter().find(|t| t.instructions == min).map_or(0, |t| t.status);
        let dear = ticks.iter().find(|t| t.instructions == max).map_or(0, |t| t.status);
        problems.push(format!(
            "{name}: spread {:.2} % (cheapest {min}, status {cheap:#06x}; dearest {max}, status {dear:#06x}) \
             is over {:.2} %: make the tick's work independent of the data (selects, not branches)",
            spread * 100.0,
            max_spread * 100.0
        ));
    }
    if problems.is_empty() { Ok(()) } else { Err(problems.join("\n")) }
}

/// A readable table of a run: overall, then the worst tick of each kind.
fn describe_run(name: &str, ticks: &[Tick], budget: u64) -> String {
    let (min, max) = extremes(ticks);
    let mut by_status: BTreeMap<u16, (usize, u64, u64)> = BTreeMap::new();
    for t in ticks {
        let e = by_status.entry(t.status).or_insert((0, u64::MAX, 0));
        e.0 += 1;
        e.1 = e.1.min(t.instructions);
        e.2 = e.2.max(t.instructions);
    }
    let mut s = format!(
        "{name}: {} ticks, min {min}, max {max}, spread {:.2} %, budget {budget} ({:.1} % used)\n",
        ticks.len(),
        (max - min) as f64 / max as f64 * 100.0,
        max as f64 / budget as f64 * 100.0
    );
    for (status, (n, lo, hi)) in by_status {
        let label = adaptrack::Status::from_bits(u32::from(status)).to_string();
        s += &format!("    {n:>5} ticks {label:<60} {lo}..{hi}\n");
    }
    s
}

fn budget(name: &str) -> u64 {
    BUDGETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, b)| *b)
        .unwrap_or_else(|| panic!("no budget for {name}"))
}

#[test]
fn every_tick_fits_its_budget_and_the_spread_is_at_most_5_percent() {
    let Some(m) = measurement() else { return };
    assert_eq!(m.runs.len(), BUDGETS.len(), "runs: {:?}", m.runs.keys().collect::<Vec<_>>());
    let mut problems = Vec::new();
    eprintln!("timing_mcu: markers cost {} instructions (subtracted)", m.calibration);
    for (name, _) in BUDGETS {
        let ticks = m.runs.get(name).unwrap_or_else(|| panic!("the firmware ran no {name}"));
        eprint!("{}", describe_run(name, ticks, budget(name)));
        if let Err(e) = check_run(name, ticks, budget(name), MAX_SPREAD) {
            problems.push(e);
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_run_passes_through_steady_state_saturation_the_guard_and_bad_input() {
    let Some(m) = measurement() else { return };
    // The bit numbers used here are the core's.
    for (bit, flag) in [
        (bits::MEASUREMENT_FAULT, adaptrack::Status::MEASUREMENT_FAULT),
        (bits::REFERENCE_FAULT, adaptrack::Status::REFERENCE_FAULT),
        (bits::HOLDING, adaptrack::Status::HOLDING),
        (bits::NEUTRAL, adaptrack::Status::NEUTRAL),
        (bits::LEARNING_SKIPPED, adaptrack::Status::LEARNING_SKIPPED),
        (bits::TRACKER_GUARD, adaptrack::Status::TRACKER_GUARD),
        (bits::OPTIMIZER_GUARD, adaptrack::Status::OPTIMIZER_GUARD),
        (bits::SATURATED, adaptrack::Status::SATURATED),
    ] {
        assert_eq!(u32::from(bit), flag.bits(), "status bit of {flag} moved");
    }
    let mut problems = Vec::new();
    for (name, ticks) in &m.runs {
        let count = |flag: u16| ticks.iter().filter(|t| t.status & flag != 0).count();
        let steady = ticks.iter().filter(|t| t.status == 0).count();
        let mut required = vec![
            ("steady (no flag)", steady),
            ("saturated", count(bits::SATURATED)),
            ("unsaturated", ticks.len() - count(bits::SATURATED)),
            ("tracker guard", count(bits::TRACKER_GUARD)),
            ("measurement fault (NaN, +-inf)", count(bits::MEASUREMENT_FAULT)),
            ("reference fault (NaN)", count(bits::REFERENCE_FAULT)),
            ("holding", count(bits::HOLDING)),
            ("neutral", count(bits::NEUTRAL)),
            ("learning skipped", count(bits::LEARNING_SKIPPED)),
        ];
        if !TRACKER_ONLY.contains(&name.as_str()) {
            required.push(("optimizer guard", count(bits::OPTIMIZER_GUARD)));
        }
        eprintln!(
            "timing_mcu {name}: {}",
            required.iter().map(|(what, n)| format!("{what} {n}")).collect::<Vec<_>>().join(", ")
        );
        for (what, n) in required {
            if n == 0 {
                problems.push(format!("{name}: no tick was {what}: the measurement would be vacuous"));
            }
        }
    }
    assert_eq!(m.segments.len(), 3 * BUDGETS.len(), "segments: {:?}", m.segments);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_checks_fail_when_the_budget_or_the_spread_limit_is_below_the_measurement() {
    let Some(m) = measurement() else { return };
    for (name, ticks) in &m.runs {
        let (min, max) = extremes(ticks);
        assert!(check_run(name, ticks, max, 1.0).is_ok(), "{name}: a budget equal to the worst tick passes");
        let too_low = check_run(name, ticks, max - 1, 1.0);
        assert!(too_low.is_err(), "{name}: a budget of {} (worst {max}) did not fail", max - 1);
        eprintln!("timing_mcu {name}: budget {} -> {}", max - 1, too_low.unwrap_err());
        let spread = (max - min) as f64 / max as f64;
        if spread > 0.0 {
            assert!(check_run(name, ticks, u64::MAX, spread * 0.99).is_err(), "{name}: spread check");
        }
    }
    // And on made-up ticks: a 6 % spread fails the 5 % limit.
    let tick = |n| Tick { segment: 0, status: 0, instructions: n, raw: n, systick: 0 };
    let made_up = [tick(940), tick(1000)];
    assert!(check_run("made-up", &made_up, 1000, MAX_SPREAD).unwrap_err().contains("spread"));
    assert!(check_run("made-up", &made_up[1..], 999, MAX_SPREAD).unwrap_err().contains("budget"));
}

#[test]
fn the_plugin_agrees_with_systick_under_icount() {
    let Some(m) = measurement() else { return };
    let mut worst = 0i64;
    for (name, ticks) in &m.runs {
        for (k, t) in ticks.iter().enumerate() {
            let diff = 40 * t.systick as i64 - t.raw as i64;
            worst = worst.max(diff.abs());
            assert!(
                diff.abs() <= SYSTICK_TOLERANCE,
                "{name} tick {k}: plugin {} instructions, SysTick {} counts (= {} instructions): they disagree",
                t.raw,
                t.systick,
                40 * t.systick
            );
        }
        assert!(ticks.iter().all(|t| t.segment < m.segments.len()));
    }
    eprintln!("timing_mcu: plugin and 40 x SysTick agree within {worst} instructions on every tick");
}
