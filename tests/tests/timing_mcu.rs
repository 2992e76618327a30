//! Deterministic per-tick budget on the Cortex-M4F: every tick's instructions, counted exactly.
//!
//! Builds the timing rig (`firmware-template/rigs/timing/`, `thumbv7em-none-eabihf`, release
//! profile: opt-level 3, fat LTO, as the shipped firmware) and the instruction-counting QEMU plugin
//! (`firmware-template/rigs/icount-plugin/`, a cdylib on crates.io's `qemu-plugin-sys`, plugin API
//! v1), runs the firmware on QEMU's `mps2-an386` with the plugin, and matches the count of every tick
//! (the instructions between the firmware's `adaptrack_tick_begin` and `adaptrack_tick_end`
//! markers, minus the markers' own cost measured on empty regions) with the status bits the
//! firmware printed for that tick.
//!
//! The runs (see `firmware-template/rigs/timing/src/lib.rs`): STA1, STA2, OTA1 and OTA2 on the
//! flexible wing, an 8 x 8 state critic on a chain of integrators, and the `rls` preset
//! (recursive-least-squares critics) on the wing, tracker only and tracker plus optimizer; each is
//! three segments of 1000 ticks (steady learning, saturation, the H_cc guard firing), every
//! segment with NaN / +-inf measurements, a NaN burst that goes from holding to neutral, and a NaN
//! reference.
//!
//! The tests assert, for each run: the worst tick is at or below its budget in [`BUDGETS`] (the
//! ratchet: measured worst plus 2 %) and at or below its absolute goal there (issue 17: the OTA2
//! tick within [`OTA2_GOAL`] instructions, every run within [`M4F_1MS`], 1 ms at 168 MHz at one
//! instruction a cycle); the spread between the cheapest and the dearest tick is at most its own
//! limit in [`SPREAD_LIMITS`] (about twice the measured spread) and at most [`MAX_SPREAD`] of the
//! dearest; and every condition actually happened (so neither check is
//! vacuous). Further tests feed the measured counts to the same checks with a budget, and a goal,
//! one instruction below the worst tick and a spread limit below the measured spread, and made-up
//! ticks over each goal, and require every one to fail.
//!
//! The firmware also prints a digest of each segment's commands (their bit patterns, FNV-1a), and
//! the host computes the same segments' digests (the rig's library, ticked without markers): they
//! must be equal, so that every run, the Q-learning learner's included, computes on the M4F the
//! bits it computes on the host (measured: all 24 equal; with the learner's rotations' roots left
//! to a plain Newton iteration on the target, `qlqt/steady` differed).
//!
//! Counts are instructions, not cycles: QEMU models no pipeline, flash wait states or FPU
//! latencies. They repeat exactly from run to run. As a cross-check independent of the plugin,
//! the firmware also reads SysTick around each tick: with `-icount shift=0` one count of the
//! 25 MHz SysTick is 40 instructions, and the two measures must agree.
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/ci.sh` installs
//! both). Fails with a clear message when QEMU is missing; `ADAPTRACK_SKIP_QEMU=1` skips it (with a
//! `SKIPPED` line) except when `CI` is set, where a skip fails.

use adaptrack_tests::goals::{M4F_1MS, OTA2_GOAL};
use adaptrack_tests::inner::{build_icount_plugin, cargo, describe, repo, rig, run, skip_qemu, target_dir};
use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Instant;

/// Instruction budget of one tick on the Cortex-M4F, per run, and its absolute goal. The budget
/// (the ratchet) is the worst tick measured (net of the markers) plus 2 %, rounded up: update it
/// after a core change (the test prints the measured figures); docs/BENCHMARKS.md quotes them. The
/// goal is fixed (issue 17): [`OTA2_GOAL`] for OTA2, [`M4F_1MS`] for every run; a run over its goal
/// fails however the budget is set. One row per run: `(run, budget, goal)`. Measured at opt-level 3
/// on the core with the `Scalar` trait, contiguous-slice folds and entry-wise commits (opaque for
/// the RLS covariances), the gradient step's factor divided last, the critic updates as types (no
/// covariance placeholder in the gradient loops; the RLS reset to `P_0` without building it), the
/// paper controller's tick as named phases (19 to 39 instructions dearer than in one function,
/// the Q-learning learner's unchanged), then the faulty ticks' measurement, the probing noise and
/// the Q-learning learner's jump count selected without a branch (`linalg::pick_by_ref`,
/// `linalg::pick_branch_free`: a faulty tick had run 5 instructions more in the sanitize phase and
/// 14 fewer in the probing), all eight runs in one firmware. Where the worst tick rose (by 2 to
/// 12), the budget was kept, not raised (it is then the worst plus 1.7 to 2.0 %):
///
/// | run | cheapest | worst measured | spread | budget | goal |
/// | --- | ---: | ---: | ---: | ---: | ---: |
/// | sta1 | 803 | 821 | 2.19 % | 838 | 168 000 |
/// | sta2 | 803 | 821 | 2.19 % | 838 | 168 000 |
/// | ota1 | 1 694 | 1 703 | 0.53 % | 1 738 | 168 000 |
/// | ota2 | 1 699 | 1 708 | 0.53 % | 1 741 | 2 000 |
/// | critic8x8 | 3 421 | 3 429 | 0.23 % | 3 494 | 168 000 |
/// | rls-sta | 3 626 | 3 637 | 0.30 % | 3 698 | 168 000 |
/// | rls-ota | 28 751 | 28 760 | 0.03 % | 29 324 | 168 000 |
/// | qlqt | 13 122 | 13 682 | 4.09 % | 14 027 | 15 000 |
/// | qlqt-model | 16 928 | 17 635 | 4.01 % | 17 988 | 20 000 |
///
/// (The tracker-only runs' spread is 18 instructions, 17 before the gradient loops lost their
/// covariance placeholder: the ticks that learn commit the critic through a branch around a copy
/// that the others skip; the tick being 79 instructions cheaper, the same difference was 2.27 %
/// of it instead of 1.95 %, and 2.19 % with the tick as named phases.)
///
/// (The OTA runs' spread is the optimizer's commits, which LLVM unswitches into branches: a tick
/// that learns nothing (a faulty one among them) reloads the old 6 x 6 critic, 61 instructions
/// against the commit's 52, and one whose guard fails skips the gain's select, 8. It was 8
/// instructions before the tick was split into phases, 13 with the sanitize phase's branch on
/// faulty ticks, 9 now, the commit having become 2 instructions cheaper.)
///
/// (The `qlqt` row rose from 12 220 (budget 12 359) when the rotations' norms became correctly
/// rounded square roots, three Newton steps and an exact integer rounding instead of five Newton
/// steps: about 42 instructions more per rotation, 36 rotations, but two divisions (14 cycles
/// each on the M4F) fewer, so about the same in cycles; the host's roots became its `sqrtss`, the
/// same bits, and its tick 37 % faster. The budget is the new worst plus 2 %. Then 13 751 ->
/// 13 777 (cheapest 13 331 -> 13 335) when the evaluation window began to grow with the annealed
/// horizon (the window's length a field doubled at a window's end instead of a constant), and
/// 13 800 (cheapest 13 358) when the good cost's forgetting became that of the window in progress
/// (a conversion and a product on every tick); the budget was kept. Its cheapest tick fell to
/// 13 122 and its worst to 13 682 when the evaluation moved behind the `Evaluation` trait and the
/// supervisor began counting limited ticks: a spread of 4.09 %, its limit 4.5 %.)
///
/// (OTA2 meets issue 6's 4 000 with room; `rls-ota` is 17 % of a 1 ms tick at 168 MHz counted as
/// one cycle per instruction.)
const BUDGETS: [(&str, u64, u64); 9] = [
    ("sta1", 838, M4F_1MS),
    ("sta2", 838, M4F_1MS),
    ("ota1", 1_738, M4F_1MS),
    ("ota2", 1_741, OTA2_GOAL),
    ("critic8x8", 3_494, M4F_1MS),
    ("rls-sta", 3_698, M4F_1MS),
    ("rls-ota", 29_324, M4F_1MS),
    ("qlqt", 14_027, QLQT_GOAL),
    ("qlqt-model", 17_988, QLQT_MODEL_GOAL),
];

/// The Q-learning LQT learner's absolute goal (issue 13): its worst tick, on the M4F in `f32` and
/// on the Cortex-M7 in `f64` (`timing_m7`).
pub(crate) const QLQT_GOAL: u64 = 15_000;

/// The model learner's goal for now: its worst tick (17 635, measured) is over [`QLQT_GOAL`],
/// which it is to meet (the per-tick inverse of the identification's factor and the start of
/// each policy-iteration cycle, done on every tick, are where to win it back); this goal keeps
/// it within a tenth of the 1 ms tick at 168 MHz meanwhile.
pub(crate) const QLQT_MODEL_GOAL: u64 = 20_000;

/// The runs with no per-tick guard at all (the Q-learning LQT learner: its guard segment refuses
/// window gains instead, checked by the timing rig's host test).
const NO_GUARDS: [&str; 2] = ["qlqt", "qlqt-model"];

/// The runs without an optimizer (no state critic, so no optimizer guard to fire).
const TRACKER_ONLY: [&str; 3] = ["sta1", "sta2", "rls-sta"];

/// Largest allowed spread, `(dearest - cheapest) / dearest`, over all the ticks of a run: the
/// goal (issue 17), for every run.
pub(crate) const MAX_SPREAD: f64 = 0.05;

/// Each run's own spread limit, about twice its measured spread (the table above), so that a
/// spread that grows is caught well before [`MAX_SPREAD`]: `(run, limit)`.
const SPREAD_LIMITS: [(&str, f64); 9] = [
    ("sta1", 0.039),
    ("sta2", 0.039),
    ("ota1", 0.010),
    ("ota2", 0.010),
    ("critic8x8", 0.005),
    ("rls-sta", 0.011),
    ("rls-ota", 0.0007),
    ("qlqt", 0.045),
    ("qlqt-model", 0.05),
];

/// The spread limit of run `name`: its own, within the goal.
fn spread_limit(name: &str) -> f64 {
    let own = SPREAD_LIMITS
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no spread limit for {name}"));
    own.1.min(MAX_SPREAD)
}

/// SysTick cross-check: `40 * systick_counts` may differ from the plugin's count of the region by
/// one SysTick count (the reads' phase) plus the few instructions of the SysTick reads and calls
/// around the markers.
const SYSTICK_TOLERANCE: i64 = 40 + 80;

/// Upper bound for building the firmware or the plugin (a cold release build with fat LTO takes
/// about half a minute).
pub(crate) const BUILD_TIMEOUT_S: u32 = 1200;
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
pub(crate) struct Tick {
    pub(crate) segment: usize,
    pub(crate) status: u16,
    /// Instructions of the tick, net of the markers.
    pub(crate) instructions: u64,
    /// The same region's raw count and the SysTick counts around it (cross-check).
    pub(crate) raw: u64,
    pub(crate) systick: u64,
}

/// Everything one QEMU run measured: the markers' own cost and, per run, its ticks in order.
#[derive(Debug)]
pub(crate) struct Measurement {
    pub(crate) calibration: u64,
    pub(crate) segments: Vec<String>,
    pub(crate) runs: BTreeMap<String, Vec<Tick>>,
    /// The digest of each segment's commands (`adaptrack_timing::digest`), by `run/segment`.
    pub(crate) digests: BTreeMap<String, u32>,
}

/// Builds the plugin and the firmware, runs QEMU once, and parses both outputs. Cached: every test
/// of this file shares one run. `None` when skipped.
fn measurement() -> Option<&'static Measurement> {
    static CELL: OnceLock<Option<Measurement>> = OnceLock::new();
    CELL.get_or_init(|| {
        if skip_qemu("timing_mcu") {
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
         (scripts/ci.sh does this), or set ADAPTRACK_SKIP_QEMU=1 to skip this test (outside CI)."
    );
    let started = Instant::now();
    let plugin = build_icount_plugin().unwrap_or_else(|e| panic!("{e}"));

    let firmware_dir = rig("timing");
    let build = run(&firmware_dir, BUILD_TIMEOUT_S, cargo(), &["build", "--release"]);
    assert!(
        build.status.success(),
        "{}\n(is the target installed? `rustup target add thumbv7em-none-eabihf`)",
        describe("`cargo build --release` in firmware-template/rigs/timing/", &build)
    );
    let elf = target_dir().join("thumbv7em-none-eabihf/release/adaptrack-timing");
    let built = started.elapsed();

    let (stdout, counts) = run_counted(&plugin, "cortex-m4", "mps2-an386", &elf, "the timing firmware");
    let ran = started.elapsed() - built;
    eprintln!("timing_mcu: builds {:.1} s, QEMU run {:.1} s", built.as_secs_f64(), ran.as_secs_f64());
    parse(&stdout, &counts)
}

/// Runs `elf` on QEMU's `machine` with CPU `cpu` and the instruction-counting `plugin`; returns
/// the firmware's stdout and the plugin's count of each marked region, in order (shared with the
/// Cortex-M7's test, `timing_m7`). Panics, naming `what`, when QEMU fails or the markers are
/// unbalanced.
pub(crate) fn run_counted(
    plugin: &std::path::Path,
    cpu: &str,
    machine: &str,
    elf: &std::path::Path,
    what: &str,
) -> (String, Vec<u64>) {
    let counts_path = std::env::temp_dir().join(format!("adaptrack-{cpu}-counts-{}.txt", std::process::id()));
    let plugin_arg = format!("file={},elf={},out={}", plugin.display(), elf.display(), counts_path.display());
    let elf_arg = elf.display().to_string();
    let args = [
        "-cpu",
        cpu,
        "-machine",
        machine,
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
    assert!(qemu.status.success(), "{}", describe(&format!("{what} on QEMU {machine}"), &qemu));
    let counts_text = std::fs::read_to_string(&counts_path)
        .unwrap_or_else(|e| panic!("the plugin wrote no counts to {}: {e}", counts_path.display()));
    let _ = std::fs::remove_file(&counts_path);
    let errors: Vec<&str> = counts_text.lines().filter(|l| l.starts_with("# error")).collect();
    assert!(errors.is_empty(), "the plugin saw unbalanced markers: {errors:?}");
    let counts = counts_text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().parse().unwrap_or_else(|e| panic!("bad count line {l:?}: {e}")))
        .collect();
    (String::from_utf8_lossy(&qemu.stdout).into_owned(), counts)
}

/// Matches the firmware's records with the plugin's counts, in order.
pub(crate) fn parse(stdout: &str, counts: &[u64]) -> Measurement {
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
    let mut digests = BTreeMap::new();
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
            ["digest", hex] => {
                let segment = segments.last().cloned().unwrap_or_else(|| panic!("a digest before a segment"));
                let value = u32::from_str_radix(hex, 16).unwrap_or_else(|e| panic!("digest {hex}: {e}"));
                digests.insert(segment, value);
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
    Measurement { calibration, segments, runs, digests }
}

/// Worst and cheapest tick of a run.
pub(crate) fn extremes(ticks: &[Tick]) -> (u64, u64) {
    let min = ticks.iter().map(|t| t.instructions).min().unwrap_or(0);
    let max = ticks.iter().map(|t| t.instructions).max().unwrap_or(0);
    (min, max)
}

/// The budget, goal and spread checks of one run (shared by the real test and the tests of the
/// test).
pub(crate) fn check_run(
    name: &str,
    ticks: &[Tick],
    budget: u64,
    goal: u64,
    max_spread: f64,
) -> Result<(), String> {
    let (min, max) = extremes(ticks);
    let spread = (max - min) as f64 / max as f64;
    let mut problems = Vec::new();
    let k = ticks.iter().position(|t| t.instructions == max).unwrap_or(0);
    let status = ticks.get(k).map_or(0, |t| t.status);
    if max > budget {
        problems.push(format!(
            "{name}: the dearest tick (#{k}, status {status:#06x}) took {max} instructions, over the budget of {budget}"
        ));
    }
    if max > goal {
        problems.push(format!(
            "{name}: the dearest tick (#{k}, status {status:#06x}) took {max} instructions, over the absolute \
             goal of {goal} (issue 17; raising the budget does not help)"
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
pub(crate) fn describe_run(name: &str, ticks: &[Tick], budget: u64) -> String {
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

#[test]
fn every_tick_fits_its_budget_and_the_spread_is_at_most_5_percent() {
    let Some(m) = measurement() else { return };
    assert_eq!(m.runs.len(), BUDGETS.len(), "runs: {:?}", m.runs.keys().collect::<Vec<_>>());
    let mut problems = Vec::new();
    eprintln!("timing_mcu: markers cost {} instructions (subtracted)", m.calibration);
    for (name, budget, goal) in BUDGETS {
        let ticks = m.runs.get(name).unwrap_or_else(|| panic!("the firmware ran no {name}"));
        eprint!("{}", describe_run(name, ticks, budget));
        eprintln!("    absolute goal {goal} ({:.1} % used)", extremes(ticks).1 as f64 / goal as f64 * 100.0);
        if let Err(e) = check_run(name, ticks, budget, goal, spread_limit(name)) {
            problems.push(e);
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_run_computes_on_the_m4f_the_commands_it_computes_on_the_host() {
    // Each segment's digest of its commands' bit patterns, on QEMU and on the host (the same
    // controllers, plants and fault schedule, ticked without markers): equal, so that the M4F's
    // single-precision arithmetic (and the Q-learning learner's fixed-work correctly rounded
    // square roots, against the host's `sqrtss`) gives the host's bits in every run.
    let Some(m) = measurement() else { return };
    let mut mismatches = Vec::new();
    for run in adaptrack_timing::Run::ALL {
        for segment in adaptrack_timing::Segment::ALL {
            let name = format!("{}/{}", run.label(), segment.label());
            let host =
                adaptrack_timing::segment_digest(run, segment).unwrap_or_else(|e| panic!("{name}: {e}"));
            let target = m.digests.get(&name).copied();
            if target != Some(host) {
                mismatches.push(format!("{name}: M4F {target:08x?}, host {host:08x}"));
            }
        }
    }
    eprintln!("timing_mcu: {} segment digests compared", m.digests.len());
    assert_eq!(m.digests.len(), 3 * BUDGETS.len());
    assert!(
        mismatches.is_empty(),
        "the target's commands differ from the host's:\n{}",
        mismatches.join("\n")
    );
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
            ("measurement fault (NaN, +-inf)", count(bits::MEASUREMENT_FAULT)),
            ("reference fault (NaN)", count(bits::REFERENCE_FAULT)),
            ("holding", count(bits::HOLDING)),
            ("neutral", count(bits::NEUTRAL)),
            ("learning skipped", count(bits::LEARNING_SKIPPED)),
        ];
        if !NO_GUARDS.contains(&name.as_str()) {
            required.push(("tracker guard", count(bits::TRACKER_GUARD)));
            if !TRACKER_ONLY.contains(&name.as_str()) {
                required.push(("optimizer guard", count(bits::OPTIMIZER_GUARD)));
            }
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
fn the_checks_fail_when_the_budget_the_goal_or_the_spread_limit_is_below_the_measurement() {
    let Some(m) = measurement() else { return };
    for (name, ticks) in &m.runs {
        let (min, max) = extremes(ticks);
        assert!(
            check_run(name, ticks, max, max, 1.0).is_ok(),
            "{name}: a budget and a goal equal to the worst tick pass"
        );
        let too_low = check_run(name, ticks, max - 1, u64::MAX, 1.0);
        assert!(too_low.is_err(), "{name}: a budget of {} (worst {max}) did not fail", max - 1);
        eprintln!("timing_mcu {name}: budget {} -> {}", max - 1, too_low.unwrap_err());
        let goal_too_low = check_run(name, ticks, u64::MAX, max - 1, 1.0);
        assert!(
            goal_too_low.as_ref().is_err_and(|e| e.contains("absolute goal")),
            "{name}: a goal of {} (worst {max}) did not fail: {goal_too_low:?}",
            max - 1
        );
        let spread = (max - min) as f64 / max as f64;
        if spread > 0.0 {
            assert!(
                check_run(name, ticks, u64::MAX, u64::MAX, spread * 0.99).is_err(),
                "{name}: spread check"
            );
        }
    }
}

/// On made-up ticks (no QEMU needed): a 6 % spread fails the 5 % limit, a tick over its budget
/// fails, and a tick over its absolute goal fails even with the budget raised to match it.
#[test]
fn the_checks_fail_on_made_up_ticks_over_the_spread_the_budget_or_the_goal() {
    let tick = |n| Tick { segment: 0, status: 0, instructions: n, raw: n, systick: 0 };
    let made_up = [tick(940), tick(1000)];
    assert!(check_run("made-up", &made_up, 1000, M4F_1MS, MAX_SPREAD).unwrap_err().contains("spread"));
    assert!(check_run("made-up", &made_up[1..], 999, M4F_1MS, MAX_SPREAD).unwrap_err().contains("budget"));
    for (name, _, goal) in BUDGETS {
        let at_goal = [tick(goal)];
        assert!(
            check_run(name, &at_goal, goal, goal, MAX_SPREAD).is_ok(),
            "{name}: a tick at the goal passes"
        );
        let over = [tick(goal + 1)];
        let e = check_run(name, &over, goal + 1, goal, MAX_SPREAD).unwrap_err();
        assert!(e.contains("absolute goal") && !e.contains("budget of"), "{name}: {e}");
    }
    // The goals are issue 17's: OTA2 within 2 000 instructions, every run within 1 ms at 168 MHz.
    assert_eq!(BUDGETS.iter().find(|r| r.0 == "ota2").map(|r| r.2), Some(2_000));
    assert!(BUDGETS.iter().all(|r| r.2 <= 168_000), "{BUDGETS:?}");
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
