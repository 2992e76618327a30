//! The fixed-point rig (`firmware-template/rigs/fixed/`) on FPU-less cores under QEMU (issue 9).
//!
//! Builds it for `thumbv6m-none-eabi` (Cortex-M0, QEMU `microbit`) and `thumbv7m-none-eabi`
//! (Cortex-M3, `lm3s6965evb`), runs it, and requires its nominal STA2 scenario in I32F32 (the wing
//! simulated on the MCU in f64) to end with the same final tracker gains and RMS error as host-sim's
//! `--precision i32f32` run, bit for bit: I32F32 arithmetic is integer arithmetic, the plant's f64
//! arithmetic is IEEE-754 on both sides (soft float on the MCU), and `sin` comes from libm on both.
//!
//! With the instruction-counting plugin (`firmware-template/rigs/icount-plugin/`, which the test builds as
//! `timing_mcu.rs` does) it also counts every tick's instructions and checks each run's dearest
//! tick against its budget and its absolute goal ([`BUDGETS`]) and every run's spread against its
//! own limit, about twice the measured ([`SPREAD_LIMITS`]), and every I32F32 run's against 5 %
//! ([`MAX_FIXED_SPREAD`]), the stress runs (saturation, the guards firing, bad input) included. If the plugin does not build, the counts are skipped with a `SKIPPED` line, except
//! when the environment variable `CI` is set (CI sets `CI=true`): there the skip fails. That each
//! stress condition occurred ([`STRESS_CONDITIONS`]) is checked with or without the plugin.
//!
//! Needs `qemu-system-arm` and the two targets (`scripts/ci.sh` installs them). Fails with a clear
//! message when QEMU is missing; `ADAPTRACK_SKIP_QEMU=1` skips it (with a `SKIPPED` line) except
//! when `CI` is set, where a skip fails.

use adaptrack_tests::goals::{M0_OTA2_1MS, M0_STA2_1MS, M3_OTA2_1MS, M3_STA2_1MS};
use adaptrack_tests::inner::{
    build_icount_plugin, cargo, describe, qemu_available, rig, run, skip, skip_qemu, target_dir,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use host_sim::metrics::summarize;
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, Precision, ScenarioName};
use host_sim::trace::Record;

const BUILD_TIMEOUT_S: u32 = 1200;
const RUN_TIMEOUT_S: u32 = 300;
/// The firmware workspace's profile the rig builds with (release at opt-level "s": at 3 it does not
/// fit the micro:bit's flash).
const PROFILE: &str = "release-small";

/// The boards: Rust target, QEMU CPU and machine.
const BOARDS: [(&str, &str, &str); 2] =
    [("thumbv6m-none-eabi", "cortex-m0", "microbit"), ("thumbv7m-none-eabi", "cortex-m3", "lm3s6965evb")];

/// Budgets and goals: the dearest tick of each run may take at most `budget` instructions (the
/// markers' own cost subtracted), per core, and at most `goal`. The budget (the ratchet) is the
/// measured worst plus 2 %, rounded up, for I32F32 (its work does not depend on the data, see
/// [`MAX_FIXED_SPREAD`]) and for soft-float `f32` alike (compiler-builtins' soft-float routines
/// take data-dependent paths, but the runs' data are fixed: measured worst M0 29 451 and 73 802,
/// M3 17 035 and 44 308). Measured figures: firmware-template/rigs/fixed/README.md. The goal is
/// fixed (issue 17): 1 ms at the clock README.md quotes for the controller on that core (STA2 and
/// OTA2: M3 28 and 74 MHz, M0 154 and 444 MHz; [`adaptrack_tests::goals`]), for every run of it
/// (soft-float and stress runs included); where it is below the budget, it is the binding check.
/// One row per run: `(cpu, run, budget, goal)`.
const BUDGETS: [(&str, &str, u64, u64); 12] = [
    ("cortex-m0", "sta2-i32f32", 156_825, M0_STA2_1MS),
    ("cortex-m0", "ota2-i32f32", 451_663, M0_OTA2_1MS),
    ("cortex-m0", "sta2-f32", 30_041, M0_STA2_1MS),
    ("cortex-m0", "ota2-f32", 75_279, M0_OTA2_1MS),
    ("cortex-m0", "sta2-i32f32-stress", 156_917, M0_STA2_1MS),
    ("cortex-m0", "ota2-i32f32-stress", 451_769, M0_OTA2_1MS),
    ("cortex-m3", "sta2-i32f32", 28_109, M3_STA2_1MS),
    ("cortex-m3", "ota2-i32f32", 74_417, M3_OTA2_1MS),
    ("cortex-m3", "sta2-f32", 17_376, M3_STA2_1MS),
    ("cortex-m3", "ota2-f32", 45_195, M3_OTA2_1MS),
    ("cortex-m3", "sta2-i32f32-stress", 28_179, M3_STA2_1MS),
    ("cortex-m3", "ota2-i32f32-stress", 74_487, M3_OTA2_1MS),
];

/// The stress runs (`firmware-template/rigs/fixed/src/stress.rs`: saturation, the guards, bad input) and the
/// conditions each must show on some of its ticks and not on all, as the `stress` line counts them.
const STRESS_CONDITIONS: [(&str, &[&str]); 2] = [
    (
        "sta2-i32f32-stress",
        &["saturated", "tracker-guard", "measurement-fault", "reference-fault", "holding", "neutral"],
    ),
    (
        "ota2-i32f32-stress",
        &[
            "saturated",
            "tracker-guard",
            "optimizer-guard",
            "measurement-fault",
            "reference-fault",
            "holding",
            "neutral",
        ],
    ),
];

/// Checks that every stress run printed its counts and that each condition occurred.
fn check_stress_conditions(cpu: &str, stdout: &str) -> Result<(), String> {
    for (name, conditions) in STRESS_CONDITIONS {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("stress {name} ")))
            .ok_or_else(|| format!("{cpu}: no `stress {name}` line"))?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let count = |key: &str| -> Option<u64> {
            words.iter().position(|w| *w == key).and_then(|i| words.get(i + 1)).and_then(|v| v.parse().ok())
        };
        let ticks = count("ticks").ok_or_else(|| format!("{cpu}: no tick count in `{line}`"))?;
        for condition in conditions.iter() {
            match count(condition) {
                Some(n) if n > 0 && n < ticks => {}
                other => return Err(format!("{cpu} {name}: {condition} on {other:?} of {ticks} ticks")),
            }
        }
    }
    Ok(())
}

/// Largest allowed spread `(dearest - cheapest) / dearest` over every tick of an I32F32 run, as
/// for the Cortex-M4F runs of `timing_mcu.rs` (measured: at most 0.31 %, since the fixed-point
/// division does the same work for every operand): the goal.
const MAX_FIXED_SPREAD: f64 = 0.05;

/// Each run's own spread limit, about twice its measured spread (I32F32: M0 0.30, 0.13, 0.31 and
/// 0.23 %, M3 0.09, 0.03, 0.15 and 0.06 %; soft-float f32, whose routines take data-dependent
/// paths: M0 30.0 and 20.3 %, M3 22.2 and 14.4 %): `(cpu, run, limit)`.
const SPREAD_LIMITS: [(&str, &str, f64); 12] = [
    ("cortex-m0", "sta2-i32f32", 0.0061),
    ("cortex-m0", "ota2-i32f32", 0.0026),
    ("cortex-m0", "sta2-f32", 0.61),
    ("cortex-m0", "ota2-f32", 0.41),
    ("cortex-m0", "sta2-i32f32-stress", 0.0062),
    ("cortex-m0", "ota2-i32f32-stress", 0.0047),
    ("cortex-m3", "sta2-i32f32", 0.0018),
    ("cortex-m3", "ota2-i32f32", 0.00066),
    ("cortex-m3", "sta2-f32", 0.45),
    ("cortex-m3", "ota2-f32", 0.29),
    ("cortex-m3", "sta2-i32f32-stress", 0.003),
    ("cortex-m3", "ota2-i32f32-stress", 0.0012),
];

/// The budget, goal and spread checks of one run.
fn check_counts(cpu: &str, name: &str, ticks: &[u64]) -> Result<(), String> {
    let (Some(&lo), Some(&hi)) = (ticks.iter().min(), ticks.iter().max()) else {
        return Err(format!("{cpu} {name}: no ticks counted"));
    };
    let (budget, goal) = BUDGETS
        .iter()
        .find(|(c, n, _, _)| *c == cpu && *n == name)
        .map(|b| (b.2, b.3))
        .ok_or_else(|| format!("no budget for {cpu} {name}"))?;
    if hi > goal {
        return Err(format!(
            "{cpu} {name}: dearest tick {hi} instructions, over the absolute goal of {goal} (1 ms at {} MHz; \
             issue 17)",
            goal / 1000
        ));
    }
    if hi > budget {
        return Err(format!("{cpu} {name}: dearest tick {hi} instructions, over the budget of {budget}"));
    }
    let spread = (hi - lo) as f64 / hi as f64;
    let own = SPREAD_LIMITS
        .iter()
        .find(|(c, n, _)| *c == cpu && *n == name)
        .map(|l| l.2)
        .ok_or_else(|| format!("no spread limit for {cpu} {name}"))?;
    let limit = if name.contains("i32f32") { own.min(MAX_FIXED_SPREAD) } else { own };
    if spread > limit {
        return Err(format!(
            "{cpu} {name}: spread {:.3} % (ticks {lo} to {hi}), over {:.3} %",
            100.0 * spread,
            100.0 * limit
        ));
    }
    Ok(())
}

fn firmware_dir() -> PathBuf {
    rig("fixed")
}

/// One `result NAME ticks N gains A B C rms R saturated S faults F` line.
#[derive(Debug)]
struct RunLine {
    ticks: u64,
    gains: [f64; 3],
    rms: f64,
    saturated: u64,
    faults: u64,
}

fn results(stdout: &str) -> BTreeMap<String, RunLine> {
    let mut out = BTreeMap::new();
    for line in stdout.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() == 14 && w[0] == "result" {
            let f = |s: &str| s.parse::<f64>().unwrap_or_else(|e| panic!("{line}: {s}: {e}"));
            let n = |s: &str| s.parse::<u64>().unwrap_or_else(|e| panic!("{line}: {s}: {e}"));
            out.insert(
                w[1].to_string(),
                RunLine {
                    ticks: n(w[3]),
                    gains: [f(w[5]), f(w[6]), f(w[7])],
                    rms: f(w[9]),
                    saturated: n(w[11]),
                    faults: n(w[13]),
                },
            );
        }
    }
    out
}

/// host-sim's nominal STA2 run in I32F32: final tracker gains and RMS error.
fn host_sta2() -> ([f64; 3], f64) {
    let spec =
        RunSpec { precision: Precision::I32F32, ..RunSpec::new(ModeName::Sta2, ScenarioName::Nominal) };
    let trace = simulate(&spec, Record::METRICS).unwrap();
    let s = summarize(&trace, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
    assert_eq!(s.ticks, 10_001);
    ([s.tracker_gains[0], s.tracker_gains[1], s.tracker_gains[2]], s.rms_error_deg)
}

fn elf(target: &str) -> PathBuf {
    target_dir().join(target).join(format!("{PROFILE}/adaptrack-fixed"))
}

fn build(target: &str) {
    let out =
        run(&firmware_dir(), BUILD_TIMEOUT_S, cargo(), &["build", "--profile", PROFILE, "--target", target]);
    assert!(
        out.status.success(),
        "{}",
        describe(&format!("building the fixed-point rig for {target}"), &out)
    );
}

/// Runs the ELF on QEMU (with the counting plugin at `plugin`, writing to `counts`, if given);
/// returns stdout.
fn qemu(target: &str, cpu: &str, machine: &str, counting: Option<(&Path, &Path)>) -> String {
    let elf = elf(target);
    let elf_s = elf.to_string_lossy().into_owned();
    let plugin_arg = counting
        .map(|(plugin, counts)| format!("file={},elf={elf_s},out={}", plugin.display(), counts.display()));
    let mut args = vec![
        "-cpu",
        cpu,
        "-machine",
        machine,
        "-nographic",
        "-semihosting-config",
        "enable=on,target=native",
        "-icount",
        "shift=0,align=off,sleep=off",
    ];
    if let Some(p) = &plugin_arg {
        args.extend(["-plugin", p.as_str()]);
    }
    args.extend(["-kernel", elf_s.as_str()]);
    let out = run(&firmware_dir(), RUN_TIMEOUT_S, "qemu-system-arm", &args);
    assert!(out.status.success(), "{}", describe(&format!("the fixed-point rig on QEMU {machine}"), &out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Per-run instruction counts: `run NAME TICKS` lines give the order of the regions in `counts`.
fn per_run_counts(stdout: &str, counts: &Path) -> Vec<(String, Vec<u64>)> {
    let text = std::fs::read_to_string(counts).unwrap_or_else(|e| panic!("{}: {e}", counts.display()));
    assert!(!text.lines().any(|l| l.starts_with("# error")), "plugin reported an error:\n{text}");
    let all: Vec<u64> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().parse().unwrap())
        .collect();
    let mut lines = stdout.lines();
    let calibration: usize = lines
        .find_map(|l| l.strip_prefix("calibration "))
        .expect("no calibration line")
        .trim()
        .parse()
        .unwrap();
    let marker_cost = *all[..calibration].iter().min().unwrap();
    let mut at = calibration;
    let mut runs = Vec::new();
    for line in stdout.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() == 3 && w[0] == "run" {
            let n: usize = w[2].parse().unwrap();
            let ticks = all[at..at + n].iter().map(|c| c - marker_cost).collect();
            runs.push((w[1].to_string(), ticks));
            at += n;
        }
    }
    assert_eq!(at, all.len(), "regions and runs disagree");
    runs
}

#[test]
fn fixed_point_firmware_on_m0_and_m3_matches_the_host_bit_for_bit_fits_its_budgets_and_spread() {
    if skip_qemu("fixed_firmware") {
        return;
    }
    assert!(
        qemu_available(),
        "qemu-system-arm is not installed. Install it with `apt-get update && apt-get install -y \
         --no-install-recommends qemu-system-arm` (scripts/ci.sh does this), or set \
         ADAPTRACK_SKIP_QEMU=1 to skip this test (outside CI)."
    );
    let (host_gains, host_rms) = host_sta2();
    let plugin = match build_icount_plugin() {
        Ok(plugin) if plugin.exists() => Some(plugin),
        Ok(plugin) => {
            skip("fixed_firmware", "the instruction counts", &format!("{} was not built", plugin.display()));
            None
        }
        Err(e) => {
            skip(
                "fixed_firmware",
                "the instruction counts",
                &format!("the icount plugin did not build: {e}"),
            );
            None
        }
    };
    let mut problems = Vec::new();
    for (target, cpu, machine) in BOARDS {
        build(target);
        let counts = std::env::temp_dir().join(format!("adaptrack-fixed-{cpu}-{}.txt", std::process::id()));
        let stdout = qemu(target, cpu, machine, plugin.as_deref().map(|p| (p, counts.as_path())));
        let runs = results(&stdout);
        let sta2 =
            runs.get("sta2-i32f32").unwrap_or_else(|| panic!("no STA2 result on {machine}:\n{stdout}"));
        println!("{cpu}: STA2 I32F32 {sta2:?}; host {host_gains:?} rms {host_rms:?}");
        assert_eq!(sta2.ticks, 10_001);
        assert_eq!((sta2.saturated, sta2.faults), (0, 0));
        for (a, b) in sta2.gains.iter().zip(&host_gains) {
            assert_eq!(a.to_bits(), b.to_bits(), "{cpu}: tracker gain {a} vs host {b}");
        }
        assert_eq!(sta2.rms.to_bits(), host_rms.to_bits(), "{cpu}: RMS {} vs host {host_rms}", sta2.rms);
        for name in ["ota2-i32f32", "sta2-f32", "ota2-f32"] {
            let r = runs.get(name).unwrap_or_else(|| panic!("no {name} result on {machine}:\n{stdout}"));
            assert_eq!((r.saturated, r.faults), (0, 0), "{cpu} {name}: {r:?}");
        }
        if let Err(e) = check_stress_conditions(cpu, &stdout) {
            problems.push(e);
        }
        if plugin.is_some() {
            for (name, ticks) in per_run_counts(&stdout, &counts) {
                let (lo, hi) = (*ticks.iter().min().unwrap(), *ticks.iter().max().unwrap());
                // The mean over the ticks after the first (which learns nothing), as the docs quote it.
                let after_first = ticks.get(1..).unwrap_or(&[]);
                let mean = after_first.iter().sum::<u64>() as f64 / after_first.len().max(1) as f64;
                let spread = (hi - lo) as f64 / hi as f64;
                println!(
                    "{cpu} {name:<12} ticks {:>5}: min {lo:>7} mean {mean:>9.0} max {hi:>7} spread {:.2}%",
                    ticks.len(),
                    100.0 * spread
                );
                if let Err(e) = check_counts(cpu, &name, &ticks) {
                    problems.push(e);
                }
            }
            let _ = std::fs::remove_file(&counts);
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The checks are not vacuous: a budget or an absolute goal below the worst tick, a run whose
/// ticks differ by more than its spread limit (an I32F32 run by more than 5 % whatever its own
/// limit), or a stress run in which a condition never (or always) occurred, fails.
#[test]
fn the_fixed_point_checks_fail_over_the_budget_the_goal_or_the_spread() {
    assert!(check_counts("cortex-m3", "sta2-i32f32", &[27_960, 28_000]).is_ok());
    assert!(check_counts("cortex-m3", "sta2-i32f32", &[27_900, 28_000]).unwrap_err().contains("spread"));
    // The ratchet: the budget (28 109) is above the goal (28 000) here, so check it with a budget
    // row below its goal.
    assert!(check_counts("cortex-m3", "sta2-f32", &[18_000, 19_001]).unwrap_err().contains("budget"));
    // The absolute goals: one instruction over 1 ms at the quoted clock fails, for every row.
    for (cpu, name, _, goal) in BUDGETS {
        let e = check_counts(cpu, name, &[goal, goal + 1]).unwrap_err();
        assert!(e.contains("absolute goal"), "{cpu} {name}: {e}");
    }
    assert!(check_counts("cortex-m3", "sta2-i32f32", &[26_000, 28_000]).unwrap_err().contains("spread"));
    assert!(check_counts("cortex-m3", "sta2-f32", &[12_000, 17_000]).is_ok());
    assert!(check_counts("cortex-m3", "sta2-f32", &[8_000, 17_000]).unwrap_err().contains("spread"));
    assert!(check_counts("cortex-m9", "sta2-f32", &[1]).unwrap_err().contains("no budget"));
    assert!(
        check_counts("cortex-m0", "ota2-i32f32-stress", &[400_000, 443_000]).unwrap_err().contains("spread")
    );
    let all = "ticks 3000 saturated 852 tracker-guard 749 optimizer-guard 744 measurement-fault 99 \
               reference-fault 3 holding 72 neutral 30";
    let good = format!("stress sta2-i32f32-stress {all}\nstress ota2-i32f32-stress {all}\n");
    assert!(check_stress_conditions("cortex-m3", &good).is_ok());
    let no_guard = good.replace("optimizer-guard 744", "optimizer-guard 0");
    assert!(check_stress_conditions("cortex-m3", &no_guard).unwrap_err().contains("optimizer-guard"));
    let always = good.replacen("saturated 852", "saturated 3000", 1);
    assert!(check_stress_conditions("cortex-m3", &always).unwrap_err().contains("saturated"));
}
