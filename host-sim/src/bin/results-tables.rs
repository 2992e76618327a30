//! `results-tables`: writes the tables and sentences of README.md, docs/REPRODUCTION.md and
//! docs/BENCHMARKS.md that come straight from host-sim's seeded runs, between the markers
//! `<!-- results:NAME begin -->` and `<!-- results:NAME end -->`, from the JSON (and text) that
//! `scripts/results.sh` leaves in a directory, and checks the claims the text around them makes
//! about them. Wall-clock numbers are never generated (they vary from run to run).
//!
//! Usage: `results-tables DIR FILE... [--skip NAME]...`: rewrites every marked block of each FILE in
//! place (a block named by `--skip` is left as it is, e.g. the 1000-seed sweep in the CI check).
//! `scripts/results.sh` runs it; `scripts/results.sh --check` runs it on copies and fails with a
//! diff when the committed files differ.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow, bail, ensure};
use serde_json::Value;

/// The inputs' directory (file names as scripts/results.sh writes them).
struct Inputs {
    dir: PathBuf,
}

impl Inputs {
    fn text(&self, name: &str) -> Result<String> {
        let path = self.dir.join(name);
        fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))
    }

    fn json(&self, name: &str) -> Result<Value> {
        let path = self.dir.join(name);
        serde_json::from_str(&self.text(name)?).with_context(|| format!("parsing {}", path.display()))
    }

    /// `host-sim compare` (robust preset, seed 0) on a scenario: one object per mode.
    fn compare(&self, scenario: &str) -> Result<Vec<Value>> {
        rows(&self.json(&format!("compare_robust_{scenario}.json"))?)
    }

    /// `host-sim sweep --seeds 1000` (uncertain, robust preset).
    fn sweep(&self) -> Result<Value> {
        self.json("sweep_robust_1000.json")
    }
}

fn rows(v: &Value) -> Result<Vec<Value>> {
    v.as_array().cloned().ok_or_else(|| anyhow!("expected a JSON array of per-mode rows"))
}

fn mode_row<'a>(rows: &'a [Value], mode: &str) -> Result<&'a Value> {
    rows.iter().find(|r| r["mode"] == mode).ok_or_else(|| anyhow!("no row for mode {mode}"))
}

fn num(v: &Value, key: &str) -> Result<f64> {
    v[key].as_f64().ok_or_else(|| anyhow!("`{key}` is not a number in {}", short(v)))
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 120 { format!("{}...", &s[..120]) } else { s }
}

/// `x` to `n` significant digits in fixed notation, trailing zeros kept (0.006590).
fn sig(x: f64, n: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    // The exponent after rounding to n digits (0.0099996 to 4 digits is 0.01000).
    let e: i32 = format!("{:.*e}", n - 1, x).rsplit('e').next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let decimals = (n as i32 - 1 - e).max(0) as usize;
    format!("{x:.decimals$}")
}

fn fixed(x: f64, decimals: usize) -> String {
    format!("{x:.decimals$}")
}

/// A gain vector as `[0.3937, 0.3946, 0.3951]`, or `0` when every entry is zero.
fn gains(v: &Value, key: &str) -> Result<String> {
    let g: Vec<f64> = v[key]
        .as_array()
        .ok_or_else(|| anyhow!("`{key}` is not an array"))?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| anyhow!("`{key}` has a non-number")))
        .collect::<Result<_>>()?;
    if g.iter().all(|&x| x == 0.0) {
        return Ok("0".into());
    }
    Ok(format!("[{}]", g.iter().map(|&x| fixed(x, 4)).collect::<Vec<_>>().join(", ")))
}

/// Whether two per-mode rows are the same run in all but the mode's name (STA = OTA in `robust`).
fn same_run(a: &Value, b: &Value) -> bool {
    let strip = |v: &Value| {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            o.remove("mode");
        }
        v
    };
    strip(a) == strip(b)
}

/// The learned modes' rows as `(label, sta row)`: `STA1 = OTA1` when the two runs are identical,
/// else one row each (the check then shows that the documented equality no longer holds).
fn learned_pairs(rows: &[&[Value]]) -> Result<Vec<(String, Vec<Value>)>> {
    let mut out = Vec::new();
    for alg in ["1", "2"] {
        let (sta, ota) = (format!("sta{alg}"), format!("ota{alg}"));
        let pick =
            |mode: &str| -> Result<Vec<Value>> { rows.iter().map(|r| mode_row(r, mode).cloned()).collect() };
        let (s, o) = (pick(&sta)?, pick(&ota)?);
        if s.iter().zip(&o).all(|(a, b)| same_run(a, b)) {
            out.push((format!("STA{alg} = OTA{alg}"), s));
        } else {
            out.push((format!("STA{alg}"), s));
            out.push((format!("OTA{alg}"), o));
        }
    }
    Ok(out)
}

fn table_row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

/// A pole as docs/REPRODUCTION.md writes it: 4 decimals, `0` for a pole at the origin.
fn pole(x: &str) -> String {
    if x == "-0.0000" || x == "0.0000" { "0".into() } else { x.into() }
}

/// The poles `host-sim poles` prints on its line starting with `which`, in the table's order
/// (decreasing real part: the reverse of host-sim's).
fn printed_poles(text: &str, which: &str) -> Result<String> {
    let line = text
        .lines()
        .find(|l| l.starts_with(which))
        .ok_or_else(|| anyhow!("no `{which}` line in host-sim poles' output"))?;
    let (_, list) = line.split_once("): ").ok_or_else(|| anyhow!("unreadable poles line `{line}`"))?;
    let mut poles: Vec<String> = list.trim().split(", ").map(pole).collect();
    poles.reverse();
    Ok(poles.join(", "))
}

/// A run's `closed_loop_poles` ([re, im] pairs) in the table's order, conjugate pairs as `a +- bi`.
fn json_poles(v: &Value) -> Result<String> {
    let mut poles: Vec<(f64, f64)> = v["closed_loop_poles"]
        .as_array()
        .ok_or_else(|| anyhow!("no closed_loop_poles in {}", short(v)))?
        .iter()
        .map(|p| Some((p.get(0)?.as_f64()?, p.get(1)?.as_f64()?)))
        .collect::<Option<_>>()
        .ok_or_else(|| anyhow!("unreadable closed_loop_poles"))?;
    poles.sort_by(|a, b| b.0.total_cmp(&a.0));
    Ok(poles
        .iter()
        .filter(|p| p.1 >= 0.0)
        .map(
            |&(re, im)| {
                if im > 0.0 { format!("{} +- {}i", fixed(re, 4), fixed(im, 4)) } else { pole(&fixed(re, 4)) }
            },
        )
        .collect::<Vec<_>>()
        .join(", "))
}

/// docs/REPRODUCTION.md, "Closed-loop poles": `host-sim poles` with the paper's printed gains
/// (scripts/results.sh's poles_paper_ota{1,2}.txt), the robust and rls runs of `compare`; the
/// paper's column is quoted.
fn poles(inp: &Inputs) -> Result<String> {
    let ota1 = inp.text("poles_paper_ota1.txt")?;
    let ota2 = inp.text("poles_paper_ota2.txt")?;
    let open = printed_poles(&ota1, "open-loop")?;
    ensure!(open == printed_poles(&ota2, "open-loop")?, "the two poles runs disagree on the open loop");
    let robust = inp.compare("nominal")?;
    for mode in ["ota1", "ota2"] {
        ensure!(
            gains(mode_row(&robust, mode)?, "optimizer_gains")? == "0",
            "robust {mode}'s optimizer moved"
        );
    }
    let rls = rows(&inp.json("compare_rls_nominal.json")?)?;
    let mut s = String::from("| | paper | ours |\n| --- | --- | --- |\n");
    s += &table_row(&["open loop".into(), "0, -0.2752 +- 0.8834i, -0.5088, -22.5902".into(), open]);
    s += &table_row(&[
        "paper's OTA1 gains, closed loop".into(),
        "-0.0169 +- 0.9393i, -0.3771, -0.8736, -22.7489".into(),
        printed_poles(&ota1, "closed-loop")?,
    ]);
    s += &table_row(&[
        "paper's OTA2 gains, closed loop".into(),
        "-0.0768 +- 0.9409i, -0.1152, -1.2600, -22.8079".into(),
        printed_poles(&ota2, "closed-loop")?,
    ]);
    s += "| our OTA1/OTA2 (robust) | | = open loop (optimizer gain 0) |\n";
    s += &table_row(&["our OTA2 (rls preset)".into(), String::new(), json_poles(mode_row(&rls, "ota2")?)?]);
    Ok(s.replace(" |  |", " | |"))
}

/// docs/REPRODUCTION.md, "Final control laws": ours from `compare` (nominal); the paper's printed
/// gains are quoted, not measured.
fn control_laws(inp: &Inputs) -> Result<String> {
    let nominal = inp.compare("nominal")?;
    let paper = [
        ("STA1", "[57.50, -1.15, -26.12]", ""),
        ("STA2", "[95.35, -47.61, 3.56]", ""),
        ("OTA1", "[81.21, 13.22, 16.68]", "[-0.0535, -0.0897, -0.1386, -0.3704, -0.3545]"),
        ("OTA2", "[70.88, 23.90, 3.01]", "[-0.0422, -0.1487, -0.3479, -0.4356, -0.1217]"),
    ];
    let mut s = String::from(
        "| mode | paper Omega_a / Lambda_a | ours (robust, per degree) | paper Upsilon_a / Delta_a | ours |\n\
         | --- | --- | --- | --- | --- |\n",
    );
    for (mode, tracker, optimizer) in paper {
        let r = mode_row(&nominal, &mode.to_lowercase())?;
        s += &table_row(&[
            mode.into(),
            tracker.into(),
            gains(r, "tracker_gains")?,
            optimizer.into(),
            gains(r, "optimizer_gains")?,
        ]);
    }
    Ok(s.replace(" |  |", " | |"))
}

/// docs/REPRODUCTION.md, "Tracking error and NACI": the four learned modes, nominal and uncertain
/// (`host-sim reproduce` runs the same seeded simulations as `compare`).
fn tracking(inp: &Inputs) -> Result<String> {
    let (nominal, uncertain) = (inp.compare("nominal")?, inp.compare("uncertain")?);
    // The text below the table: Algorithm 2 tracks better, Algorithm 1 has the lower NACI.
    algorithm2_tracks_better(&nominal, &uncertain)?;
    let naci = |mode: &str| num(mode_row(&nominal, mode)?, "naci");
    ensure!(naci("sta1")? < naci("sta2")?, "NACI is no longer lower for Algorithm 1");
    let mut s = String::from(
        "| mode | RMS e (deg) | last 5 s | NACI | jtrk | uncertain RMS | uncertain last 5 s | uncertain NACI |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for mode in ["sta1", "sta2", "ota1", "ota2"] {
        let (n, u) = (mode_row(&nominal, mode)?, mode_row(&uncertain, mode)?);
        s += &table_row(&[
            mode.to_uppercase(),
            fixed(num(n, "rms_error_deg")?, 4),
            fixed(num(n, "rms_error_last5s_deg")?, 4),
            fixed(num(n, "naci")?, 4),
            sig(num(n, "jtrk")?, 4),
            fixed(num(u, "rms_error_deg")?, 4),
            fixed(num(u, "rms_error_last5s_deg")?, 4),
            fixed(num(u, "naci")?, 4),
        ]);
    }
    Ok(s)
}

/// The sweep's per-mode entries.
fn sweep_modes(sweep: &Value) -> Result<Vec<Value>> {
    sweep["modes"].as_array().cloned().ok_or_else(|| anyhow!("the sweep JSON has no `modes`"))
}

fn stat(m: &Value, metric: &str, which: &str) -> Result<f64> {
    m[metric][which].as_f64().ok_or_else(|| anyhow!("no {metric}.{which} in {}", short(m)))
}

/// docs/REPRODUCTION.md, "Uncertain environment": `host-sim sweep --seeds 1000`.
fn sweep(inp: &Inputs) -> Result<String> {
    let sw = inp.sweep()?;
    ensure!(sw["scenario"] == "uncertain" && sw["preset"] == "robust", "unexpected sweep {}", short(&sw));
    let modes = sweep_modes(&sw)?;
    // The text below the table: every seed bounded, Algorithm 2 tracks better there.
    ensure!(all_learned_bounded(&modes)?, "a learned mode left the bounds");
    for metric in ["rms_error_deg", "rms_error_last5s_deg"] {
        let median = |m: &str| stat(mode_row(&modes, m)?, metric, "median");
        ensure!(median("sta2")? < median("sta1")?, "uncertain {metric}: Algorithm 2 no longer tracks better");
    }
    let mut s = String::from(
        "| mode | bounded | RMS med / p90 / worst | last 5 s med / p90 / worst | NACI median | jtrk median |\n\
         | --- | ---: | --- | --- | ---: | ---: |\n",
    );
    let three = |m: &Value, metric: &str| -> Result<String> {
        Ok(["median", "p90", "worst"]
            .iter()
            .map(|w| stat(m, metric, w).map(|x| fixed(x, 3)))
            .collect::<Result<Vec<_>>>()?
            .join(" / "))
    };
    let row = |label: String, m: &Value| -> Result<String> {
        let bounded = num(m, "fraction_bounded")?;
        let bounded =
            if bounded == 1.0 { "100%".to_string() } else { format!("{}%", fixed(100.0 * bounded, 1)) };
        Ok(table_row(&[
            label,
            bounded,
            three(m, "rms_error_deg")?,
            three(m, "rms_error_last5s_deg")?,
            fixed(stat(m, "naci", "median")?, 3),
            sig(stat(m, "jtrk", "median")?, 4),
        ]))
    };
    for (label, r) in learned_pairs(&[&modes])? {
        s += &row(label, &r[0])?;
    }
    for mode in ["lqt", "pid"] {
        s += &row(mode.into(), mode_row(&modes, mode)?)?;
    }
    Ok(s)
}

/// docs/REPRODUCTION.md, "Against what an engineer would use instead": `host-sim compare`, nominal
/// and uncertain (seed 0).
fn compare(inp: &Inputs) -> Result<String> {
    let (nominal, uncertain) = (inp.compare("nominal")?, inp.compare("uncertain")?);
    let mut s = String::from(
        "| mode | nominal jtrk | / lqt | RMS / lqt | last 5 s / lqt | uncertain jtrk (seed 0) | / lqt |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    let cells = |n: &Value, u: &Value, lqt: bool| -> Result<Vec<String>> {
        let ratio = |v: &Value, key: &str, f: &dyn Fn(f64) -> String| -> Result<String> {
            Ok(if lqt { "1".into() } else { f(num(v, key)?) })
        };
        Ok(vec![
            sig(num(n, "jtrk")?, 4),
            ratio(n, "jtrk_ratio_to_lqt", &|x| fixed(x, 3))?,
            ratio(n, "rms_ratio_to_lqt", &|x| fixed(x, 3))?,
            ratio(n, "rms_last5s_ratio_to_lqt", &|x| sig(x, 3))?,
            sig(num(u, "jtrk")?, 4),
            ratio(u, "jtrk_ratio_to_lqt", &|x| fixed(x, 3))?,
        ])
    };
    for (label, r) in learned_pairs(&[&nominal, &uncertain])? {
        s += &table_row(&[[label].as_slice(), &cells(&r[0], &r[1], false)?].concat());
    }
    for (mode, label) in
        [("lqt", "lqt"), ("pid", "pid (tuned, frozen)"), ("fixed3", "fixed3 (tuned, frozen)")]
    {
        let (n, u) = (mode_row(&nominal, mode)?, mode_row(&uncertain, mode)?);
        ensure!(n["bounded"] == true && u["bounded"] == true, "{mode} is not bounded");
        s += &table_row(&[[label.to_string()].as_slice(), &cells(n, u, mode == "lqt")?].concat());
    }
    let diverges = |v: &Value| -> Result<String> {
        ensure!(v["bounded"] == false, "pi-ls stays bounded");
        Ok(format!("diverges at {} s", fixed(num(v, "first_unbounded_s")?, 2)))
    };
    let (n, u) = (mode_row(&nominal, "pi-ls")?, mode_row(&uncertain, "pi-ls")?);
    s += &format!("| pi-ls | {} | | | | {} | |\n", diverges(n)?, diverges(u)?);
    Ok(s)
}

/// docs/REPRODUCTION.md, below the comparison: the medians of the 1000-seed sweep.
fn compare_median(inp: &Inputs) -> Result<String> {
    let sw = inp.sweep()?;
    let modes = sweep_modes(&sw)?;
    let median = |mode: &str| -> Result<f64> { stat(mode_row(&modes, mode)?, "jtrk", "median") };
    let (sta2, lqt, pid) = (median("sta2")?, median("lqt")?, median("pid")?);
    Ok(format!(
        "Median over {} uncertain seeds: STA2 / lqt = {} / {} = {}; pid {}.\n",
        sw["seeds"],
        sig(sta2, 4),
        sig(lqt, 4),
        fixed(sta2 / lqt, 3),
        fixed(pid / lqt, 3)
    ))
}

/// The shipped plant files of docs/REPRODUCTION.md's last table, with the units of their tracked
/// output and command (the files give them only in comments).
const PLANTS: [(&str, &str, &str); 4] = [
    ("wing", "rad", "control bar"),
    ("dc-motor-speed", "rad/s", "V"),
    ("mass-spring-damper", "m", "N"),
    ("aircraft-pitch", "rad", "rad"),
];

/// docs/REPRODUCTION.md, "Any plant": `host-sim compare --plant docs/plants/NAME.toml` and
/// `host-sim run --plant ... --mode qlqt` (summary.json), seed 0.
fn plants(inp: &Inputs) -> Result<String> {
    let mut s = String::from(
        "| plant | learner jtrk (/ lqt), the run with its learning | learner's final policy frozen / lqt | lqt jtrk | pid jtrk (/ lqt) | steady-state error, last step: learner (lqt) | `converged_s` (gain within 5 % of the LQT's) | final gain error |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for (name, unit, command_unit) in PLANTS {
        let file: toml::Value = toml::from_str(&fs::read_to_string(format!("docs/plants/{name}.toml"))?)
            .with_context(|| format!("parsing docs/plants/{name}.toml"))?;
        let compare = rows(&inp.json(&format!("plant_{name}.json"))?)?;
        let run = inp.json(&format!("plant_{name}_qlqt/summary.json"))?;
        let (q, l, p) = (mode_row(&compare, "qlqt")?, mode_row(&compare, "lqt")?, mode_row(&compare, "pid")?);
        ensure!(
            [q, l, p].iter().all(|r| r["bounded"] == true) && run["bounded"] == true,
            "{name}: a run is not bounded"
        );
        ensure!(num(&run, "jtrk")? == num(q, "jtrk")?, "{name}: `run` and `compare` disagree on qlqt's jtrk");
        // The target below the table: the frozen final policy within 1.10 x the plant's LQT.
        ensure!(
            num(q, "frozen_jtrk_ratio")? <= 1.10,
            "{name}: the frozen final policy misses 1.10 x the LQT"
        );

        let kind = file.get("reference").and_then(|r| r.get("kind")).and_then(|k| k.as_str()).unwrap_or("?");
        let ts_ms = fixed(num(&run, "ts")? * 1e3, 0);
        let mut plant = format!("{name} ({}, {ts_ms} ms", if kind == "sine" { "sine" } else { kind });
        let nr = run["learner"]["nr"].as_u64().unwrap_or(1);
        if nr > 1 {
            let states = run["learner"]["state_scales"].as_array().map_or(0, Vec::len);
            let _ = write!(plant, ", {states} states, NR = {nr}");
        }
        if let Some(limits) = file.get("command_limits").and_then(|l| l.as_array()) {
            let f = |i: usize| limits.get(i).and_then(|x| x.as_float().or(x.as_integer().map(|i| i as f64)));
            match (f(0), f(1)) {
                (Some(lo), Some(hi)) if lo == -hi => {
                    let _ = write!(plant, ", limits +-{hi} {command_unit}");
                }
                (Some(lo), Some(hi)) => {
                    let _ = write!(plant, ", limits {lo} to {hi} {command_unit}");
                }
                _ => bail!("{name}: unreadable command_limits"),
            }
        }
        plant.push(')');

        let steady = if kind == "steps" {
            let last = run["steady_state_errors"]
                .as_array()
                .and_then(|e| e.last())
                .and_then(Value::as_f64)
                .ok_or_else(|| anyhow!("{name}: no steady-state errors"))?;
            format!("{:.1e} {unit} ({:.1e})", last.abs(), num(l, "max_steady_state_error")?.abs())
        } else {
            format!("- (a {kind})")
        };
        s += &table_row(&[
            plant,
            format!("{} ({})", sig(num(q, "jtrk")?, 4), sig(num(q, "jtrk_ratio")?, 3)),
            fixed(num(q, "frozen_jtrk_ratio")?, 6),
            sig(num(l, "jtrk")?, 4),
            format!("{} ({})", sig(num(p, "jtrk")?, 4), fixed(num(p, "jtrk_ratio")?, 3)),
            steady,
            format!("{} s", fixed(num(&run, "converged_s")?, 1)),
            format!("{:.1e}", num(&run, "gain_error_rel")?),
        ]);
    }
    Ok(s)
}

/// The injected faults of docs/REPRODUCTION.md's "Faults" table, with what each injects (the
/// scenario's fault plan, host-sim/src/faults.rs).
const FAULTS: [(&str, &str); 4] = [
    ("dropout", "dropout (4 x 50 ms NaN on phi)"),
    ("spike", "spike (10 outliers of +-10 rad)"),
    ("stuck", "stuck (phi frozen 0.5 s)"),
    ("saturation", "saturation (+-5, the transient asks for 30)"),
];

/// docs/REPRODUCTION.md, "Faults": `host-sim run --mode ota2 --fault KIND` (summary.json).
fn faults(inp: &Inputs) -> Result<String> {
    let mut s = String::from(
        "| fault | corrupted samples | flagged | RMS during | RMS after | recovered |\n\
         | --- | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for (kind, label) in FAULTS {
        let run = inp.json(&format!("fault_{kind}/summary.json"))?;
        let f = &run["fault"];
        ensure!(f["kind"] == kind && run["mode"] == "ota2", "fault_{kind}: unexpected run {}", short(f));
        let injected = num(f, "injected_ticks")?;
        let flagged = num(f, "ticks_in_fault")?;
        let (corrupted, flagged) = if kind == "saturation" {
            ensure!(
                num(&run, "limited_ticks")? == injected,
                "saturation: limited ticks differ from injected"
            );
            (format!("{injected} saturated"), String::new())
        } else if flagged == 0.0 {
            (format!("{injected}"), "0 (undetectable by range checks)".into())
        } else {
            (format!("{injected}"), format!("{flagged}"))
        };
        let recovery = num(f, "recovery_s")?;
        s += &table_row(&[
            label.into(),
            corrupted,
            flagged,
            sig(num(f, "rms_during_deg")?, 3),
            fixed(num(f, "rms_after_deg")?, 3),
            if recovery == 0.0 { "at once".into() } else { format!("{} s", fixed(recovery, 2)) },
        ]);
    }
    Ok(s.replace(" |  |", " | |"))
}

/// README.md, "Results": what `cargo run -p host-sim --release` prints (its table's rows, without
/// the borders), from `host-sim reproduce`'s output as scripts/results.sh saves it.
fn readme_reproduce(inp: &Inputs) -> Result<String> {
    let text = inp.text("reproduce_nominal.txt")?;
    let mut s = String::from("```\n");
    for line in text.lines() {
        if line.starts_with("== ") || line.starts_with(['┌', '╞', '└']) {
            continue;
        }
        if line.starts_with("wrote time series") {
            s += "wrote time series, summaries and figures to out\n";
        } else {
            s += line;
            s.push('\n');
        }
    }
    s += "```\n";
    Ok(s)
}

/// `host-sim run --mode qlqt ...` summaries of docs/REPRODUCTION.md's Q-learning targets, by the
/// folder scripts/results.sh writes each into.
fn summary(inp: &Inputs, run: &str) -> Result<Value> {
    inp.json(&format!("{run}/summary.json"))
}

/// `yes` or `no`.
fn met(ok: bool) -> String {
    if ok { "yes".into() } else { "no".into() }
}

/// A relative difference as a signed percentage, `+0.24 %`.
/// A fraction of runs as a percentage: `100 %` exactly, else to one decimal.
fn percent(fraction: f64) -> String {
    if fraction == 1.0 { "100 %".to_string() } else { format!("{} %", fixed(100.0 * fraction, 1)) }
}

fn percent_change(x: f64, of: f64) -> String {
    format!("{:+.2} %", 100.0 * (x / of - 1.0))
}

/// The gain of a summary as numbers.
fn gain_vector(v: &Value, key: &str) -> Result<Vec<f64>> {
    v[key]
        .as_array()
        .ok_or_else(|| anyhow!("`{key}` is not an array in {}", short(v)))?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| anyhow!("`{key}` has a non-number")))
        .collect()
}

/// `bounded`, or when the run was not, when it first left the bound.
fn boundedness(v: &Value) -> Result<String> {
    if v["bounded"] == true {
        Ok("bounded".into())
    } else {
        Ok(format!("a state or the command beyond 1e3 at {} s", fixed(num(v, "first_unbounded_s")?, 1)))
    }
}

/// The initial gains of the `--initial-gain` row (besides the zero gain), as scripts/results.sh
/// passes them.
const QLQT_INITIAL_GAINS: [&str; 2] = ["[0,0,0,-20,0,20,0]", "[0.2,-2,-1,-50,0,50,3]"];

/// docs/REPRODUCTION.md, "A learner that converges": the targets measured on the nominal wing
/// (seed 0), `host-sim run --mode qlqt|qlqt-ota|sta2|lqt|pid [--duration 30] [--precision f32]
/// [--initial-gain ...] [--save F | --restore F] [--change ...]`.
fn qlqt(inp: &Inputs) -> Result<String> {
    let (q10, q30, f32_run) = (summary(inp, "qlqt_10")?, summary(inp, "qlqt_30")?, summary(inp, "qlqt_f32")?);
    let (c10, c30) = (summary(inp, "qlqt_ota_10")?, summary(inp, "qlqt_ota_30")?);
    let (sta10, sta30, lqt30) = (summary(inp, "sta2_10")?, summary(inp, "sta2_30")?, summary(inp, "lqt_30")?);
    ensure!(f32_run["precision"] == "f32" && q30["ticks"] == 30001, "unexpected qlqt runs");
    let mut s = String::from("| target | measured | met |\n| --- | --- | --- |\n");
    let converged = num(&q10, "converged_s")?;
    s += &table_row(&[
        "nominal f64: `converged_s` <= 10".into(),
        format!(
            "{} s; gain error {:.0e} at 10 s, {:.0e} at 30 s",
            fixed(converged, 1),
            num(&q10, "gain_error_rel")?,
            num(&q30, "gain_error_rel")?
        ),
        met(converged <= 10.0),
    ]);
    let f32_adopted = num(&f32_run, "adopted")?;
    s += &table_row(&if f32_adopted == 0.0 {
        ["nominal f32: `converged_s` <= 10".into(), "adopts no gain (see below)".into(), met(false)]
    } else {
        let c = f32_run["converged_s"].as_f64();
        [
            "nominal f32: `converged_s` <= 10".into(),
            format!(
                "{f32_adopted} gains adopted, `converged_s` {}",
                c.map_or("none".into(), |c| fixed(c, 1))
            ),
            met(c.is_some_and(|c| c <= 10.0)),
        ]
    });
    let (fr10, fr30) = (num(&q10, "frozen_jtrk_ratio")?, num(&q30, "frozen_jtrk_ratio")?);
    s += &table_row(&[
        "nominal `frozen_jtrk_ratio` <= 1.02".into(),
        format!("{} (10 s), {} (30 s)", fixed(fr10, 5), fixed(fr30, 5)),
        met(fr10.max(fr30) <= 1.02),
    ]);
    let rms = |v: &Value| num(v, "rms_error_last5s_deg");
    let (rl, rc, rq) = (rms(&q30)?, rms(&c30)?, rms(&lqt30)?);
    s += &table_row(&[
        "last-5 s RMS <= 3 x the LQT's (30 s)".into(),
        format!(
            "learner {} deg, combined {} deg, LQT {} deg: {} x and {} x (the gain settled: probing decayed toward zero)",
            sig(rl, 3),
            sig(rc, 3),
            sig(rq, 3),
            sig(rl / rq, 2),
            sig(rc / rq, 2)
        ),
        met(rl.max(rc) <= 3.0 * rq),
    ]);
    s += &table_row(&[
        "combined mode: converged".into(),
        format!(
            "`converged_s` {} s, gain error {:.0e} at 10 s; frozen ratio {}",
            fixed(num(&c10, "converged_s")?, 1),
            num(&c10, "gain_error_rel")?,
            fixed(num(&c10, "frozen_jtrk_ratio")?, 5)
        ),
        "-".into(),
    ]);
    let (jc10, js10, jc30, js30) =
        (num(&c10, "jtrk")?, num(&sta10, "jtrk")?, num(&c30, "jtrk")?, num(&sta30, "jtrk")?);
    s += &table_row(&[
        "combined, nominal 10 s: jtrk no worse than STA2's".into(),
        format!(
            "{} vs {} ({}); over 30 s {} vs {} ({})",
            sig(jc10, 4),
            sig(js10, 4),
            percent_change(jc10, js10),
            sig(jc30, 4),
            sig(js30, 4),
            percent_change(jc30, js30)
        ),
        met(jc10 <= js10),
    ]);
    let starts = [summary(inp, "qlqt_gain_1")?, summary(inp, "qlqt_gain_2")?];
    let finals: Vec<Vec<f64>> = [&q10, &starts[0], &starts[1]]
        .iter()
        .map(|v| gain_vector(v, "policy_gain"))
        .collect::<Result<_>>()?;
    let norm = |g: &[f64]| g.iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut spread = 0.0_f64;
    for a in &finals {
        for b in &finals {
            let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
            spread = spread.max(norm(&diff) / norm(b));
        }
    }
    s += &table_row(&[
        "three `--initial-gain` end within 5 %".into(),
        format!(
            "zero, `{}`, `{}`: final gains within {} % of each other; converged at {} / {} / {} s (a given gain starts at the full horizon: no annealing)",
            QLQT_INITIAL_GAINS[0],
            QLQT_INITIAL_GAINS[1],
            sig(100.0 * spread, 1),
            fixed(converged, 1),
            fixed(num(&starts[0], "converged_s")?, 1),
            fixed(num(&starts[1], "converged_s")?, 1)
        ),
        met(spread <= 0.05),
    ]);
    let restored = summary(inp, "qlqt_restored")?;
    let ratio = num(&restored, "jtrk")? / num(&lqt30, "jtrk")?;
    s += &table_row(&[
        "nominal second run from `--restore`: jtrk <= 1.03 x LQT".into(),
        format!(
            "{} x over 30 s (`converged_s` {})",
            fixed(ratio, 4),
            fixed(num(&restored, "converged_s")?, 1)
        ),
        met(ratio <= 1.03),
    ]);
    let calm = |mode: &str| summary(inp, &format!("calm_uncertain_{mode}"));
    let (calm_alone, calm_combined) = (calm("qlqt")?, calm("qlqt-ota")?);
    for run in [&calm_alone, &calm_combined] {
        let order_4 = gain_vector(run, "tracker_gains")?.len() == 9;
        ensure!(
            run["ts"] == 0.005 && run["ticks"] == 6001 && order_4,
            "unexpected first-flight run {}",
            short(run)
        );
    }
    let first_flight = |v: &Value| -> Result<String> {
        Ok(format!(
            "{}, `converged_s` {}, frozen ratio {}",
            boundedness(v)?,
            v["converged_s"].as_f64().map_or("none".into(), |c| format!("{} s", fixed(c, 1))),
            fixed(num(v, "frozen_jtrk_ratio")?, 4)
        ))
    };
    s += &table_row(&[
        "first flight for the restore below (not an issue target): the calm wing tracking the uncertain scenario's reference (two damped sinusoids) at its 5 ms, `--reference-order 4` (a 10 x 10 critic), 30 s".into(),
        format!(
            "learner alone: {}; combined: {}",
            first_flight(&calm_alone)?,
            first_flight(&calm_combined)?
        ),
        "-".into(),
    ]);
    for change in ["b=0.5@5", "a=1.5@5"] {
        let key = &change[..1];
        let run = |mode: &str| summary(inp, &format!("change_{key}_{mode}"));
        let (alone, combined, pid, lqt) = (run("qlqt")?, run("qlqt-ota")?, run("pid")?, run("lqt")?);
        let reconverged = |v: &Value| v["reconverged_s"].as_f64();
        let ok = |v: &Value| v["bounded"] == true && reconverged(v).is_some_and(|r| r <= 10.0);
        let describe = |v: &Value| -> Result<String> {
            let reverts = num(v, "reverted")?;
            Ok(format!(
                "{}, reconverged {}{}, jtrk {}",
                boundedness(v)?,
                reconverged(v).map_or("never".into(), |r| format!("{} s", fixed(r, 1))),
                match reverts as u64 {
                    0 => String::new(),
                    1 => " (one revert)".into(),
                    n => format!(" ({n} reverts)"),
                },
                sig(num(v, "jtrk")?, 3)
            ))
        };
        s += &table_row(&[
            format!("`--change {change}`, 30 s: bounded, `reconverged_s` <= 10"),
            format!(
                "learner alone: {}; combined: {}; frozen PID {}, nominal-designed LQT {}",
                describe(&alone)?,
                describe(&combined)?,
                sig(num(&pid, "jtrk")?, 3),
                sig(num(&lqt, "jtrk")?, 3)
            ),
            match (ok(&alone), ok(&combined)) {
                (true, true) => "yes".into(),
                (false, true) => "combined yes, alone no".into(),
                (true, false) => "alone yes, combined no".into(),
                (false, false) => "no".into(),
            },
        ]);
    }
    Ok(s)
}

/// docs/REPRODUCTION.md, "A learner that converges": the nominal wing over 1000 probing seeds
/// (`host-sim sweep --scenario nominal --seeds 1000 --mode qlqt --mode qlqt-ota`, 10 s;
/// the plant, the reference and STA2 do not depend on the seed, so STA2's cost is seed 0's run).
fn qlqt_probe_seeds(inp: &Inputs) -> Result<String> {
    let sw = inp.json("sweep_qlqt_nominal_1000.json")?;
    let ten_seconds = num(&sw, "duration_s").is_ok_and(|d| (d - 10.0).abs() < 1e-6);
    let robust_f64 = sw["preset"] == "robust" && sw["precision"] == "f64";
    ensure!(
        sw["scenario"] == "nominal" && sw["seeds"] == 1000 && ten_seconds && robust_f64,
        "unexpected probing-seed sweep {}",
        short(&sw)
    );
    let modes = sweep_modes(&sw)?;
    ensure!(modes.iter().all(|m| m["seeds"] == 1000), "a mode of the probing-seed sweep ran fewer seeds");
    let sta2 = summary(inp, "sta2_10")?;
    ensure!(sta2["scenario"] == "nominal" && sta2["ticks"] == 10_001, "unexpected STA2 run {}", short(&sta2));
    let sta10 = num(&sta2, "jtrk")?;
    let (alone, combined) = (mode_row(&modes, "qlqt")?, mode_row(&modes, "qlqt-ota")?);
    let mut s = String::from(
        "| over 1000 probing seeds (nominal wing, 10 s, `--seed 0..999`) | measured | met |\n| --- | --- | --- |\n",
    );
    let (ba, bc) = (num(alone, "fraction_bounded")?, num(combined, "fraction_bounded")?);
    s += &table_row(&[
        "bounded, learner alone and combined".into(),
        format!(
            "learner alone {} (jtrk median {}, p90 {}, worst {}); combined {}",
            percent(ba),
            sig(stat(alone, "jtrk", "median")?, 3),
            sig(stat(alone, "jtrk", "p90")?, 3),
            sig(stat(alone, "jtrk", "worst")?, 3),
            percent(bc)
        ),
        met(ba == 1.0 && bc == 1.0),
    ]);
    let (m10, p10, w10) =
        (stat(combined, "jtrk", "median")?, stat(combined, "jtrk", "p90")?, stat(combined, "jtrk", "worst")?);
    s += &table_row(&[
        "combined: jtrk no worse than STA2's".into(),
        format!(
            "median {} ({}), p90 {}, worst {}, against STA2's {}",
            sig(m10, 4),
            percent_change(m10, sta10),
            percent_change(p10, sta10),
            percent_change(w10, sta10),
            sig(sta10, 4)
        ),
        met(w10 <= sta10),
    ]);
    Ok(s)
}

/// docs/REPRODUCTION.md, "A learner that converges": the uncertain scenario over 1000 seeds,
/// `host-sim sweep --seeds 1000 --mode qlqt --mode qlqt-ota` beside the robust sweep's STA2, LQT
/// and PID.
fn qlqt_sweep(inp: &Inputs) -> Result<String> {
    let sw = inp.json("sweep_qlqt_1000.json")?;
    let robust = sweep_modes(&inp.sweep()?)?;
    let modes = sweep_modes(&sw)?;
    ensure!(sw["scenario"] == "uncertain" && sw["seeds"] == 1000, "unexpected qlqt sweep {}", short(&sw));
    let median =
        |rows: &[Value], mode: &str| -> Result<f64> { stat(mode_row(rows, mode)?, "jtrk", "median") };
    let bounded =
        |mode: &str| -> Result<String> { Ok(percent(num(mode_row(&modes, mode)?, "fraction_bounded")?)) };
    let (combined, sta2) = (median(&modes, "qlqt-ota")?, median(&robust, "sta2")?);
    let mut s = String::from("| target (uncertain scenario) | measured | met |\n| --- | --- | --- |\n");
    s += &table_row(&[
        "combined, uncertain median (1000 seeds): no worse than STA2".into(),
        format!(
            "{} vs {} ({}); LQT {}, PID {}",
            sig(combined, 4),
            sig(sta2, 4),
            percent_change(combined, sta2),
            sig(median(&robust, "lqt")?, 4),
            sig(median(&robust, "pid")?, 4)
        ),
        met(combined <= sta2),
    ]);
    let all = bounded("qlqt")? == "100 %" && bounded("qlqt-ota")? == "100 %";
    s += &table_row(&[
        "uncertain, 1000 seeds, 100 % bounded".into(),
        format!(
            "learner alone {} (but it adopts no gain there: jtrk median {}, see below); combined {}",
            bounded("qlqt")?,
            sig(median(&modes, "qlqt")?, 3),
            bounded("qlqt-ota")?
        ),
        if all { "yes (alone: bounded, not learning)".into() } else { met(false) },
    ]);
    let restored = |mode: &str| -> Result<(f64, f64)> {
        let sw = inp.json(&format!("sweep_{mode}_restored_1000.json"))?;
        ensure!(
            sw["scenario"] == "uncertain" && sw["seeds"] == 1000,
            "unexpected restored sweep {}",
            short(&sw)
        );
        let row = mode_row(sweep_modes(&sw)?.as_slice(), mode)?.clone();
        Ok((num(&row, "fraction_bounded")?, stat(&row, "jtrk", "median")?))
    };
    let (lqt, pid) = (median(&robust, "lqt")?, median(&robust, "pid")?);
    let ((ba, ja), (bc, jc)) = (restored("qlqt")?, restored("qlqt-ota")?);
    s += &table_row(&[
        "uncertain, 1000 seeds from `--restore` of a first flight (the calm wing, same reference and sample time, `--reference-order 4`): 100 % bounded, median jtrk <= 1.10 x the LQT's".into(),
        format!(
            "learner alone {} bounded, median {} ({} x the LQT's); combined {}, {} ({} x); LQT {}, PID {}, STA2 {} (cold)",
            percent(ba),
            sig(ja, 4),
            fixed(ja / lqt, 3),
            percent(bc),
            sig(jc, 4),
            fixed(jc / lqt, 3),
            sig(lqt, 4),
            sig(pid, 4),
            sig(sta2, 4)
        ),
        met(ba == 1.0 && bc == 1.0 && ja.max(jc) <= 1.10 * lqt),
    ]);
    Ok(s)
}

/// The tracker's final tap sum (STA2) of a `host-sim compare` run.
fn tap_sum(rows: &[Value]) -> Result<f64> {
    Ok(gain_vector(mode_row(rows, "sta2")?, "tracker_gains")?.iter().sum())
}

/// The row "OTA beats STA on jtrk and NACI" of the rls targets: `(ota, sta)` pairs.
fn ota_against_sta(
    case: &str,
    jtrk: (f64, f64),
    naci: (f64, f64),
    naci_decimals: usize,
    command: &str,
) -> String {
    let ((jo, js), (no, ns)) = (jtrk, naci);
    let by = |ota: f64, sta: f64| fixed(100.0 * (1.0 - ota / sta), 2);
    table_row(&[
        format!("OTA beats STA on jtrk and NACI, {case}"),
        format!(
            "jtrk {} vs {}, NACI {} vs {} (`{command}`)",
            sig(jo, 4),
            sig(js, 4),
            fixed(no, naci_decimals),
            fixed(ns, naci_decimals)
        ),
        if jo < js && no < ns {
            format!("yes, by {}% and {}%", by(jo, js), by(no, ns))
        } else {
            format!("**no** (OTA {}% worse)", fixed(100.0 * (jo / js - 1.0).max(no / ns - 1.0), 1))
        },
    ])
}

/// docs/REPRODUCTION.md, "Beyond the paper", its targets: `host-sim regulator`, `compare` and
/// `sweep --seeds 100` with the `rls` preset, beside `robust`, and `compare --config
/// docs/configs/initial_gain_*.toml` for the sensitivity to the initial gain.
fn rls_targets(inp: &Inputs) -> Result<String> {
    let regulator = inp.json("regulator_rls.json")?;
    let errors =
        regulator["relative_error"].as_array().ok_or_else(|| anyhow!("regulator: no relative_error"))?;
    let error_at = |t: f64| -> Result<String> {
        errors
            .iter()
            .find(|e| e[0].as_f64() == Some(t))
            .and_then(|e| e[1].as_f64())
            .map(|e| format!("{}%", fixed(100.0 * e, 1)))
            .ok_or_else(|| anyhow!("regulator: no error at {t} s"))
    };
    let within = regulator["within_10pct_from_s"].as_f64();
    let robust_regulator = inp.json("regulator_robust.json")?;
    let robust_final = robust_regulator["relative_error"]
        .as_array()
        .and_then(|e| e.last())
        .and_then(|e| e[1].as_f64())
        .ok_or_else(|| anyhow!("regulator_robust: no relative_error"))?;
    let mut s = String::from("| target | measured | met? |\n| --- | --- | --- |\n");
    s += &table_row(&[
        "Regulator (tracker off, reference 0): learned gain within 10% of the discounted DARE gain within 10 s".into(),
        format!(
            "{} at 1 s, {} at 2 s, {} at 10 s; within 10% from {} on (`host-sim regulator --preset rls`). `robust`: {}% (gain stays 0)",
            error_at(1.0)?,
            error_at(2.0)?,
            error_at(10.0)?,
            within.map_or("never".into(), |t| format!("{} s", fixed(t, 2))),
            fixed(100.0 * robust_final, 0)
        ),
        if within.is_some_and(|t| t <= 10.0) { "**yes**".into() } else { "**no**".into() },
    ]);
    let rls = rows(&inp.json("compare_rls_nominal.json")?)?;
    let robust = inp.compare("nominal")?;
    let (ota, sta) = (mode_row(&rls, "ota2")?, mode_row(&rls, "sta2")?);
    s += &ota_against_sta(
        "nominal",
        (num(ota, "jtrk")?, num(sta, "jtrk")?),
        (num(ota, "naci")?, num(sta, "naci")?),
        4,
        "host-sim compare --preset rls",
    );
    let sweep = inp.json("sweep_rls_100.json")?;
    ensure!(sweep["preset"] == "rls" && sweep["seeds"] == 100, "unexpected rls sweep {}", short(&sweep));
    let modes = sweep_modes(&sweep)?;
    let median = |mode: &str, metric: &str| stat(mode_row(&modes, mode)?, metric, "median");
    let js = median("sta2", "jtrk")?;
    s += &ota_against_sta(
        "uncertain median (100 seeds)",
        (median("ota2", "jtrk")?, js),
        (median("ota2", "naci")?, median("sta2", "naci")?),
        3,
        "host-sim sweep --preset rls --seeds 100",
    );
    let ratio = |rows: &[Value]| -> Result<f64> {
        Ok(num(mode_row(rows, "sta2")?, "jtrk")? / num(mode_row(rows, "lqt")?, "jtrk")?)
    };
    let (r_rls, r_robust) = (ratio(&rls)?, ratio(&robust)?);
    s += &table_row(&[
        "Tracker jtrk within 1.05 x lqt, nominal".into(),
        format!("{} (robust: {})", fixed(r_rls, 3), fixed(r_robust, 3)),
        if r_rls <= 1.05 { "**yes**".into() } else { "**no**".into() },
    ]);
    let robust_sweep = sweep_modes(&inp.sweep()?)?;
    let lqt = stat(mode_row(&robust_sweep, "lqt")?, "jtrk", "median")?;
    let robust_sta2 = stat(mode_row(&robust_sweep, "sta2")?, "jtrk", "median")?;
    s += &table_row(&[
        "Tracker jtrk within 1.15 x lqt, uncertain median".into(),
        format!(
            "{} / {} = {} (robust: {})",
            sig(js, 4),
            sig(lqt, 4),
            fixed(js / lqt, 3),
            fixed(robust_sta2 / lqt, 3)
        ),
        if js / lqt <= 1.15 { "**yes**".into() } else { "**no**".into() },
    ]);
    let sums = |preset: &str, default: &[Value]| -> Result<Vec<f64>> {
        Ok(vec![
            tap_sum(&rows(&inp.json(&format!("sensitivity_{preset}_g0.5.json"))?)?)?,
            tap_sum(default)?,
            tap_sum(&rows(&inp.json(&format!("sensitivity_{preset}_g2.json"))?)?)?,
        ])
    };
    let (t_rls, t_robust) = (sums("rls", &rls)?, sums("robust", &robust)?);
    let show = |t: &[f64]| t.iter().map(|x| fixed(*x, 2)).collect::<Vec<_>>().join(" / ");
    let spread =
        t_rls.iter().copied().fold(f64::MIN, f64::max) / t_rls.iter().copied().fold(f64::MAX, f64::min);
    s += &table_row(&[
        "Tracker no longer strongly dependent on the initial gain g (final tap sums within 10 % of each other)".into(),
        format!(
            "final taps sum {} for g = 0.5 / 1 / 2 (robust: {}) (`--config docs/configs/initial_gain_*.toml`)",
            show(&t_rls),
            show(&t_robust)
        ),
        if spread <= 1.1 { "**yes**".into() } else { "**no**".into() },
    ]);
    let learned = ["sta1", "sta2", "ota1", "ota2"];
    let all_bounded =
        learned.iter().map(|m| num(mode_row(&modes, m)?, "fraction_bounded")).collect::<Result<Vec<_>>>()?;
    let worst = learned
        .iter()
        .map(|m| stat(mode_row(&modes, m)?, "rms_error_last5s_deg", "worst"))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .fold(0.0, f64::max);
    let fewest = all_bounded.iter().copied().fold(1.0, f64::min);
    s += &table_row(&[
        "Every mode bounded, uncertain".into(),
        format!(
            "{} of {} seeds, all four modes; worst last-5 s RMS {} deg",
            (fewest * 100.0).round(),
            sweep["seeds"],
            fixed(worst, 2)
        ),
        met(fewest == 1.0),
    ]);
    Ok(s)
}

/// The nominal `compare` row of a mode's last-5 s RMS error, and whether STA2 tracks better than
/// STA1 in each error column of `tracking` (the claim of docs/REPRODUCTION.md and README.md).
fn algorithm2_tracks_better(nominal: &[Value], uncertain: &[Value]) -> Result<()> {
    for (rows, scenario) in [(nominal, "nominal"), (uncertain, "uncertain")] {
        for key in ["rms_error_deg", "rms_error_last5s_deg"] {
            let (one, two) = (num(mode_row(rows, "sta1")?, key)?, num(mode_row(rows, "sta2")?, key)?);
            ensure!(two < one, "{scenario} {key}: STA2 {two} is not below STA1 {one}");
        }
    }
    Ok(())
}

/// `host-sim tune`'s two result lines: `(gains, runs)` of the PID and of the 3-tap tracker.
fn tuned(inp: &Inputs) -> Result<[([f64; 3], u64); 2]> {
    let text = inp.text("tune.txt")?;
    let parse = |prefix: &str| -> Result<([f64; 3], u64)> {
        let line = text
            .lines()
            .find(|l| l.starts_with(prefix))
            .ok_or_else(|| anyhow!("no `{prefix}` line in host-sim tune's output"))?;
        let inside = |open: &str, close: char| -> Option<&str> {
            let from = line.find(open)? + open.len();
            Some(&line[from..from + line[from..].find(close)?])
        };
        let gains: Vec<f64> = inside("= [", ']')
            .ok_or_else(|| anyhow!("no gains in `{line}`"))?
            .split(", ")
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("unreadable gains in `{line}`"))?;
        let runs = inside("(", ' ')
            .and_then(|r| r.parse().ok())
            .ok_or_else(|| anyhow!("no run count in `{line}`"))?;
        let gains: [f64; 3] = gains.try_into().map_err(|_| anyhow!("not three gains in `{line}`"))?;
        Ok((gains, runs))
    };
    Ok([parse("pid ")?, parse("fixed3 ")?])
}

/// `[a, b, c]`, each entry by `entry`, a zero as `0`.
fn vector_by(g: &[f64], entry: impl Fn(f64) -> String) -> String {
    let entry = |x: f64| if x == 0.0 { "0".to_string() } else { entry(x) };
    format!("[{}]", g.iter().map(|&x| entry(x)).collect::<Vec<_>>().join(", "))
}

/// `[a, b, c]` with `decimals` decimals each, a zero as `0`.
fn vector(g: &[f64], decimals: usize) -> String {
    vector_by(g, |x| fixed(x, decimals))
}

/// docs/REPRODUCTION.md, "Against what an engineer would use instead": `host-sim tune` (the
/// baselines' gains and the runs their search took) and the compare tables' claims about them.
fn tune(inp: &Inputs) -> Result<String> {
    let [(pid, pid_runs), (taps, taps_runs)] = tuned(inp)?;
    let ts = flexwing::TS_PAPER;
    let pd = [pid[0] + pid[2] / ts, -pid[2] / ts, 0.0];
    ensure!(
        pid[1] == 0.0 && taps.iter().zip(&pd).all(|(a, b)| (a - b).abs() <= 1e-3 * b.abs().max(1.0)),
        "the 3-tap law {taps:?} is not the PD law {pd:?} of the PID {pid:?}"
    );
    let uncertain = inp.compare("uncertain")?;
    let ratio = |mode: &str| num(mode_row(&uncertain, mode)?, "jtrk_ratio_to_lqt");
    ensure!(ratio("fixed3")? > ratio("pid")?, "the frozen 3-tap law no longer loses to the PID, uncertain");
    Ok(format!(
        "- The PID and the 3-tap tracker are tuned once by the documented search of\n  \
         `host-sim/src/baselines/tuning.rs` (`host-sim tune`: {pid_runs} and {taps_runs} runs): PID\n  \
         {}, 3-tap {}, i.e. the same PD law. Frozen, the 3-tap law is\n  \
         tuned for Ts = 1 ms and loses in the uncertain scenario (Ts = 5 ms), where the PID (defined in\n  \
         continuous-time units) holds (the table's uncertain column).\n",
        vector_by(&pid, |x| sig(x, 4)),
        vector_by(&taps, |x| sig(x, 4)),
    ))
}

/// docs/REPRODUCTION.md, "Read literally, nothing learns": `host-sim compare --preset paper`
/// (nominal), after checking that no learned mode moved a gain and that the four track alike.
fn paper_preset(inp: &Inputs) -> Result<String> {
    let rows = rows(&inp.json("compare_paper_nominal.json")?)?;
    let sta1 = mode_row(&rows, "sta1")?;
    for mode in ["sta1", "sta2", "ota1", "ota2"] {
        let r = mode_row(&rows, mode)?;
        ensure!(
            gains(r, "tracker_gains")? == "0" && gains(r, "optimizer_gains")? == "0",
            "paper preset: {mode}'s gains moved"
        );
        // (Algorithm 1's critic diverges and its updates are refused, so the runs differ in that.)
        for key in ["rms_error_deg", "rms_error_last5s_deg", "naci", "jtrk"] {
            ensure!(r[key] == sta1[key], "paper preset: {mode}'s {key} differs from sta1's");
        }
    }
    Ok(format!(
        "- **Read literally, nothing learns.** With identity critics and zero actors (the paper's\n  \
         initialisation), every basis term containing C or U is zero, so the critics' cross terms, the\n  \
         greedy gains and the actors stay exactly zero: `paper` preset, all four modes, final gains 0, RMS\n  \
         error {} deg, last-5 s {} deg (the aircraft is not steered; `host-sim compare --preset paper`,\n  \
         ![](figures/paper_preset_roll.png)). Test:\n  \
         `tests/tests/closed_loop/paper_behaviour.rs::paper_preset_learns_nothing`.\n",
        fixed(num(sta1, "rms_error_deg")?, 1),
        fixed(num(sta1, "rms_error_last5s_deg")?, 1),
    ))
}

/// docs/REPRODUCTION.md, below "Final control laws": the tap sums and settling times of the robust
/// trackers (`compare`, nominal), and the verdict on the paper's "less than 0.1 s".
fn control_laws_note(inp: &Inputs) -> Result<String> {
    let nominal = inp.compare("nominal")?;
    let (mut sums, mut settles) = (Vec::new(), Vec::new());
    for mode in ["sta1", "sta2"] {
        let r = mode_row(&nominal, mode)?;
        let taps = gain_vector(r, "tracker_gains")?;
        let (lo, hi) = taps.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &t| (lo.min(t), hi.max(t)));
        ensure!(lo > 0.0 && hi / lo < 1.05, "{mode}'s taps {taps:?} are not nearly equal");
        sums.push(taps.iter().sum::<f64>());
        settles.push(num(r, "tracker_settle_s")?);
    }
    let fast = settles.iter().filter(|&&s| s <= 0.1).count();
    let verdict = match fast {
        2 => "reproduced",
        1 => "partly reproduced",
        _ => "not reproduced",
    };
    Ok(format!(
        "**Not reproduced.** Our tracker gains are nearly equal taps (a proportional action of {} and\n\
         {} per degree in total); the optimizer never moves in `robust` (see above). The tracker gains\n\
         converge fast (5% band after {} s for STA1 and {} s for STA2; the paper: \"less than 0.1 s\"),\n\
         so the convergence claim is **{verdict}**.\n",
        fixed(sums[0], 2),
        fixed(sums[1], 2),
        fixed(settles[0], 3),
        fixed(settles[1], 3),
    ))
}

/// The learned modes' JSON rows of a sweep all bounded.
fn all_learned_bounded(modes: &[Value]) -> Result<bool> {
    Ok(["sta1", "sta2", "ota1", "ota2"]
        .iter()
        .map(|m| num(mode_row(modes, m)?, "fraction_bounded"))
        .collect::<Result<Vec<_>>>()?
        .iter()
        .all(|&b| b == 1.0))
}

/// The regulator check's DARE gain (`host-sim regulator --preset rls`: the paper's R = 907, the
/// rls preset's discount).
fn dare_gain(inp: &Inputs) -> Result<Vec<f64>> {
    gain_vector(&inp.json("regulator_rls.json")?, "dare_gain")
}

/// The optimizer frozen at `scale` times the DARE gain (`host-sim run --mode ota2 --config
/// docs/configs/NAME.toml`): checks the file's gain against the regulator check's and that the
/// run kept it; returns the run's summary.
fn frozen_optimizer_run(inp: &Inputs, name: &str, scale: f64) -> Result<Value> {
    let path = format!("docs/configs/{name}.toml");
    let file: toml::Value =
        toml::from_str(&fs::read_to_string(&path).with_context(|| format!("reading {path}"))?)?;
    let written: Vec<f64> = file
        .get("optimizer")
        .and_then(|o| o.get("initial_gain"))
        .and_then(|g| g.as_array())
        .ok_or_else(|| anyhow!("{path}: no optimizer.initial_gain"))?
        .iter()
        .map(|x| x.as_float().ok_or_else(|| anyhow!("{path}: a gain that is not a float")))
        .collect::<Result<_>>()?;
    let dare = dare_gain(inp)?;
    ensure!(
        written.len() == dare.len()
            && written.iter().zip(&dare).all(|(w, d)| (w - scale * d).abs() <= 1e-12 * (scale * d).abs()),
        "{path}: its gain {written:?} is not {scale} x the DARE gain {dare:?} (host-sim regulator --preset rls)"
    );
    let run = summary(inp, name)?;
    ensure!(run["mode"] == "ota2" && run["bounded"] == true, "{name}: unexpected run");
    // (To JSON's precision: serde_json's float parsing may differ from TOML's in the last bit.)
    let kept = gain_vector(&run, "optimizer_gains")?;
    ensure!(
        kept.iter().zip(&written).all(|(k, w)| (k - w).abs() <= 1e-12 * w.abs()),
        "{name}: the optimizer gain moved from {written:?} to {kept:?}"
    );
    Ok(run)
}

/// docs/REPRODUCTION.md, "Why the tracker and OTA targets are not met": the DARE gain, the
/// regulator's error at 10 s, and what that gain, frozen into the robust STA2, changes.
fn optimizer_optimum(inp: &Inputs) -> Result<String> {
    let sta2 = mode_row(&inp.compare("nominal")?, "sta2")?.clone();
    let (once, ten) = (
        frozen_optimizer_run(inp, "optimizer_dare_gain", 1.0)?,
        frozen_optimizer_run(inp, "optimizer_dare_gain_x10", 10.0)?,
    );
    let change = |run: &Value, key: &str| -> Result<String> {
        Ok(format!("{:+.2}%", 100.0 * (num(run, key)? / num(&sta2, key)? - 1.0)))
    };
    let regulator = inp.json("regulator_rls.json")?;
    let at_10 = regulator["relative_error"]
        .as_array()
        .and_then(|e| e.iter().find(|e| e[0].as_f64() == Some(10.0)))
        .and_then(|e| e[1].as_f64())
        .ok_or_else(|| anyhow!("regulator: no error at 10 s"))?;
    Ok(format!(
        "- **The optimizer's own optimum is tiny.** With the paper's R = 907 the discounted DARE gain is\n  \
         {}: the learned regulator finds it ({}% at 10 s), but\n  \
         adding even the exact model-based gain to the robust STA2 changes NACI by {} and the last-5 s\n  \
         RMS by {} (the optimizer frozen at that gain: `host-sim run --mode ota2 --config\n  \
         docs/configs/optimizer_dare_gain.toml`; ten times that gain, `optimizer_dare_gain_x10.toml`:\n  \
         NACI {}). OTA can beat STA only by that much, and in the uncertain scenario the probing noise\n  \
         it needs costs about as much as it gains.\n",
        vector(&dare_gain(inp)?, 4),
        fixed(100.0 * at_10, 1),
        change(&once, "naci")?,
        change(&once, "rms_error_last5s_deg")?,
        change(&ten, "naci")?,
    ))
}

/// `--example jtrk_transient`'s run of the policy `name`.
fn transient<'a>(runs: &'a [Value], name: &str) -> Result<&'a Value> {
    runs.iter().find(|r| r["name"] == name).ok_or_else(|| anyhow!("jtrk_transient: no run `{name}`"))
}

/// docs/REPRODUCTION.md, "Why the tracker and OTA targets are not met": how much of jtrk the
/// initial transient holds (`cargo run -p host-sim --example jtrk_transient -- --json FILE`).
fn jtrk_transient(inp: &Inputs) -> Result<String> {
    let runs = rows(&inp.json("jtrk_transient.json")?)?;
    let (lqt, sta2) = (transient(&runs, "lqt")?, transient(&runs, "sta2")?);
    let lqt_jtrk = num(lqt, "jtrk")?;
    let frozen =
        |name: &str| -> Result<String> { Ok(fixed(num(transient(&runs, name)?, "jtrk")? / lqt_jtrk, 2)) };
    let share = |r: &Value| -> Result<String> { Ok(fixed(100.0 * num(r, "share_first_0_3_s")?, 1)) };
    Ok(format!(
        "- **jtrk is a transient metric here.** {}% of the LQT's jtrk, and {}% of STA2's, accrue in the\n  \
         first 0.3 s, while the {}-degree initial error is removed (`cargo run -p host-sim --release\n  \
         --example jtrk_transient`). A learner that starts from g = [1, 0, 0] per degree has {} x lqt\n  \
         frozen; even robust's final gain, frozen from t = 0, gives {} x. Reaching 1.05 x needs the\n  \
         near-optimal PD law (the tuned 3-tap above) almost from the first tick, i.e. a\n  \
         well-identified Q-function from the first samples of one transient, which, 1 ms apart, are\n  \
         nearly collinear.\n",
        share(lqt)?,
        share(sta2)?,
        fixed(num(lqt, "initial_error_deg")?, 1),
        frozen("frozen g")?,
        frozen("frozen final")?,
    ))
}

/// docs/REPRODUCTION.md, "Faults": the tracker gain learned from saturated samples
/// (`host-sim run --mode sta1 --fault saturation --config docs/configs/learn_applied.toml`).
fn learn_applied(inp: &Inputs) -> Result<String> {
    let run = summary(inp, "learn_applied")?;
    ensure!(run["mode"] == "sta1" && run["fault"]["kind"] == "saturation", "learn_applied: unexpected run");
    let taps = gain_vector(&run, "tracker_gains")?;
    let mean = taps.iter().sum::<f64>() / taps.len() as f64;
    Ok(format!(
        "Learning from saturated samples (`LimitedLearning::LearnApplied`, `host-sim run --mode sta1\n\
         --fault saturation --config docs/configs/learn_applied.toml`) drove STA1's tracker gain to\n\
         about {:.1e} per degree on each tap under the same limit; the default `LimitedLearning::Freeze`\n\
         learns nothing from them.\n",
        mean
    ))
}

/// docs/REPRODUCTION.md, "A learner that converges": the model-based gain the learner converges to
/// (`lqt_gain` of `host-sim run --mode qlqt`'s summary).
fn qlqt_lqt_gain(inp: &Inputs) -> Result<String> {
    Ok(format!(
        "`lqt_gain` is the model-based discounted DARE gain over the same augmented state (host-sim, for\n\
         comparison only; `host-sim/tests/qlqt.rs` checks firmware-timing's copy of it):\n\
         `{}`.\n",
        vector(&gain_vector(&summary(inp, "qlqt_10")?, "lqt_gain")?, 4)
    ))
}

/// README.md, "Results": the summary of what is and is not reproduced, from the same runs as
/// docs/REPRODUCTION.md's tables (`compare`, `sweep`, `regulator`, the frozen DARE gain, the
/// Q-learning runs), checking each qualitative claim it makes.
fn readme_summary(inp: &Inputs) -> Result<String> {
    let (nominal, uncertain) = (inp.compare("nominal")?, inp.compare("uncertain")?);
    algorithm2_tracks_better(&nominal, &uncertain)?;
    let pairs = learned_pairs(&[&nominal, &uncertain])?;
    ensure!(pairs.len() == 2, "OTA no longer equals STA in robust");
    let row = |mode: &str| mode_row(&nominal, mode);
    let settle: Vec<f64> =
        ["sta1", "sta2"].iter().map(|m| num(row(m)?, "tracker_settle_s")).collect::<Result<_>>()?;
    let sweep = inp.sweep()?;
    let modes = sweep_modes(&sweep)?;
    ensure!(all_learned_bounded(&modes)?, "a learned mode left the bounds in the 1000-seed sweep");
    let pi_ls = row("pi-ls")?;
    ensure!(pi_ls["bounded"] == false, "pi-ls stays bounded");
    let dare = dare_gain(inp)?;
    let largest = dare.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    let frozen = frozen_optimizer_run(inp, "optimizer_dare_gain", 1.0)?;
    let naci_change = 100.0 * (num(&frozen, "naci")? / num(row("sta2")?, "naci")? - 1.0);
    let median = |rows: &[Value], mode: &str| stat(mode_row(rows, mode)?, "jtrk", "median");
    let lqt_median = median(&modes, "lqt")?;
    let rls = rows(&inp.json("compare_rls_nominal.json")?)?;
    let (ota, sta) = (mode_row(&rls, "ota2")?, mode_row(&rls, "sta2")?);
    let by = |key: &str| -> Result<f64> { Ok(100.0 * (1.0 - num(ota, key)? / num(sta, key)?)) };
    let (by_jtrk, by_naci) = (by("jtrk")?, by("naci")?);
    ensure!(by_jtrk > 0.0 && by_naci > 0.0, "rls: OTA no longer beats STA on the nominal run");
    let rls_nominal = num(sta, "jtrk")? / num(mode_row(&rls, "lqt")?, "jtrk")?;
    let rls_sweep = inp.json("sweep_rls_100.json")?;
    let rls_uncertain = median(&sweep_modes(&rls_sweep)?, "sta2")? / lqt_median;
    ensure!(
        rls_nominal > 1.05 && rls_uncertain > 1.15,
        "the rls preset now meets the 1.05 x / 1.15 x targets"
    );
    let within = inp.json("regulator_rls.json")?["within_10pct_from_s"]
        .as_f64()
        .ok_or_else(|| anyhow!("the learned regulator never comes within 10 %"))?;
    let (q10, f32_run, c10, sta10) = (
        summary(inp, "qlqt_10")?,
        summary(inp, "qlqt_f32")?,
        summary(inp, "qlqt_ota_10")?,
        summary(inp, "sta2_10")?,
    );
    ensure!(num(&f32_run, "adopted")? == 0.0, "in f32 the learner now adopts a gain on the wing");
    let rms = |run: &str| -> Result<f64> { num(&summary(inp, run)?, "rms_error_last5s_deg") };
    ensure!(
        rms("qlqt_30")?.max(rms("qlqt_ota_30")?) <= 3.0 * rms("lqt_30")?,
        "the learner's last-5 s RMS error is no longer within 3 x the LQT's"
    );
    ensure!(
        q10["converged_s"].is_number() && c10["converged_s"].is_number(),
        "a qlqt mode does not converge"
    );
    let combined = 100.0 * (num(&c10, "jtrk")? / num(&sta10, "jtrk")? - 1.0);
    ensure!(combined > 0.0, "the combined mode no longer costs more than STA2 over the nominal 10 s");
    let qlqt_sweep = sweep_modes(&inp.json("sweep_qlqt_1000.json")?)?;
    let combined_median = 100.0 * (median(&qlqt_sweep, "qlqt-ota")? / median(&modes, "sta2")? - 1.0);
    let more_or_less = |x: f64| {
        if x >= 0.0 { format!("{} % more", fixed(x, 2)) } else { format!("{} % less", fixed(-x, 2)) }
    };
    let restored = sweep_modes(&inp.json("sweep_qlqt_restored_1000.json")?)?;
    let restored_row = mode_row(&restored, "qlqt")?;
    let restored_bounded = num(restored_row, "fraction_bounded")?;
    let restored_ratio = stat(restored_row, "jtrk", "median")? / lqt_median;
    Ok(format!(
        "- **Reproduced:** the trackers converge within {} to {} s and track (last-5 s RMS {} deg for\n  \
         Algorithm 2, {} deg for Algorithm 1); Algorithm 2 tracks better than Algorithm 1; every one of\n  \
         {} seeds of the uncertain scenario (A, B perturbed up to +-50% every tick, random learning\n  \
         rates) stays bounded (`host-sim sweep --seeds 1000`); the paper's pole table follows from its\n  \
         printed gains; the \"standard policy iteration\" it compares against diverges (after {} s).\n\
         - **Not reproduced:** that OTA beats STA. The optimizer as specified never moves from a zero actor\n  \
         (OTA = STA exactly), and even the exact model-based optimum of its cost (R = 907 makes its\n  \
         largest gain entry {}), frozen into STA2, changes NACI by {} %.\n\
         - **Against the model-based LQT** (`host-sim compare`), STA2's tracker cost is {} x the LQT's on\n  \
         the nominal scenario and {} x in the uncertain median; a tuned frozen PID gets {} and {}.\n\
         - **Beyond the paper** (`--preset rls`): recursive-least-squares critics, a tracker state with its\n  \
         last command, probing noise and bounded lagging actors. The learned regulator reaches the\n  \
         discounted DARE gain (within 10% from {} s on), OTA beats STA on the nominal run by {} %\n  \
         (jtrk) and {} % (NACI), the tracker cost improves to {} x / {} x the LQT's; the issue's\n  \
         targets of 1.05 x / 1.15 x are not met, and why is shown with numbers.\n\
         - **A learner that converges** (`--mode qlqt`, `adaptrack::qlqt`): Q-learning of the discounted\n  \
         LQT on `[x; w; u]` (the 8 x 8 critic), policies evaluated by square-root least squares and\n  \
         adopted or reverted by a supervisor, the discount annealed from a short horizon so that the\n  \
         first gains are gentle. On the nominal wing in f64 it reaches the model-based LQT gain within\n  \
         5 % from {} s and its frozen policy costs {} x the LQT's; behind the paper's tracker\n  \
         (`--mode qlqt-ota`) it takes over once converged. Not yet: f32 on the wing (it refuses to adopt\n  \
         what it cannot resolve), the uncertain scenario from a cold start (its quadratic model does not\n  \
         fit there, so it proposes no gain: bounded, but it does not learn; a second flight started from\n  \
         the snapshot of a calm first flight, with four reference states, is {} bounded at {} x the\n  \
         LQT's median), and the combined mode costs {} than\n  \
         STA2 over the nominal 10 s ({} in the uncertain median). Once its gains agree it settles: it\n  \
         holds the gain and stops probing (last 5 s within 3 x the LQT's RMS error).\n",
        fixed(settle[1], 2),
        fixed(settle[0], 2),
        fixed(num(row("sta2")?, "rms_error_last5s_deg")?, 2),
        fixed(num(row("sta1")?, "rms_error_last5s_deg")?, 2),
        sweep["seeds"],
        fixed(num(pi_ls, "first_unbounded_s")?, 2),
        fixed(largest, 4),
        fixed(naci_change, 2),
        fixed(num(row("sta2")?, "jtrk_ratio_to_lqt")?, 3),
        fixed(median(&modes, "sta2")? / lqt_median, 3),
        fixed(num(row("pid")?, "jtrk_ratio_to_lqt")?, 3),
        fixed(median(&modes, "pid")? / lqt_median, 3),
        fixed(within, 1),
        fixed(by_jtrk, 2),
        fixed(by_naci, 2),
        fixed(rls_nominal, 3),
        fixed(rls_uncertain, 3),
        fixed(num(&q10, "converged_s")?, 1),
        fixed(num(&q10, "frozen_jtrk_ratio")?, 4),
        percent(restored_bounded),
        fixed(restored_ratio, 3),
        more_or_less(combined),
        more_or_less(combined_median),
    ))
}

/// docs/BENCHMARKS.md, "Fixed point": the RMS tracking error in each scalar type (`host-sim run
/// --mode sta2|sta1 --precision P [--scenario uncertain]`), with the updates fixed point refused.
fn precision(inp: &Inputs) -> Result<String> {
    const PRECISIONS: [&str; 4] = ["f64", "f32", "i32f32", "i16f16"];
    let mut s = String::from("| run | f64 | f32 | I32F32 | I16F16 |\n| --- | --- | --- | --- | --- |\n");
    for (mode, scenario, label) in [
        ("sta2", "nominal", "STA2, nominal"),
        ("sta2", "uncertain", "STA2, uncertain"),
        ("sta1", "nominal", "STA1, nominal"),
    ] {
        let mut cells = vec![label.to_string()];
        for p in PRECISIONS {
            if mode == "sta1" && p == "f32" {
                cells.push(String::new());
                continue;
            }
            let run = summary(inp, &format!("precision_{mode}_{scenario}_{p}"))?;
            ensure!(
                run["precision"] == p && run["mode"] == mode && run["bounded"] == true,
                "unexpected run {}",
                short(&run)
            );
            // I16F16 to 4 decimals: it differs from f64 in the third.
            let decimals = if p == "i16f16" { 4 } else { 6 };
            let mut cell = format!(
                "{} / {}",
                fixed(num(&run, "rms_error_deg")?, decimals),
                fixed(num(&run, "rms_error_last5s_deg")?, decimals)
            );
            let refused = num(&run, "rejected_update_ticks")?;
            if refused > 0.0 {
                let _ = write!(cell, " ({refused} updates refused)");
            }
            cells.push(cell);
        }
        s += &table_row(&cells);
    }
    Ok(s.replace(" |  |", " | |"))
}

/// docs/BENCHMARKS.md, R3: how often the `rls` preset refuses an update in `f32` and in `f64`
/// (`host-sim run --preset rls --mode ota2 --precision P`, nominal).
fn rls_f32(inp: &Inputs) -> Result<String> {
    let (f32_run, f64_run) = (summary(inp, "rls_ota2_f32")?, summary(inp, "rls_ota2_f64")?);
    for (run, p) in [(&f32_run, "f32"), (&f64_run, "f64")] {
        ensure!(run["preset"] == "rls" && run["precision"] == p, "unexpected run {}", short(run));
    }
    Ok(format!(
        "  On the nominal wing the preset refuses an update on {} of {} ticks in `f32` and on {} in\n  \
         `f64` (`host-sim run --preset rls --mode ota2 --precision f32`).\n",
        num(&f32_run, "rejected_update_ticks")?,
        num(&f32_run, "ticks")?,
        num(&f64_run, "rejected_update_ticks")?
    ))
}

type Generator = fn(&Inputs) -> Result<String>;

const BLOCKS: [(&str, Generator); 23] = [
    ("readme-reproduce", readme_reproduce),
    ("readme-summary", readme_summary),
    ("paper-preset", paper_preset),
    ("poles", poles),
    ("control-laws", control_laws),
    ("control-laws-note", control_laws_note),
    ("tracking", tracking),
    ("sweep", sweep),
    ("compare", compare),
    ("compare-median", compare_median),
    ("tune", tune),
    ("jtrk-transient", jtrk_transient),
    ("optimizer-optimum", optimizer_optimum),
    ("faults", faults),
    ("learn-applied", learn_applied),
    ("plants", plants),
    ("qlqt", qlqt),
    ("qlqt-lqt-gain", qlqt_lqt_gain),
    ("qlqt-sweep", qlqt_sweep),
    ("qlqt-probe-seeds", qlqt_probe_seeds),
    ("rls-targets", rls_targets),
    ("precision", precision),
    ("rls-f32", rls_f32),
];

/// Rewrites every marked block of `text`; returns the new text and the names it found.
fn rewrite(text: &str, inp: &Inputs, skip: &BTreeSet<String>, file: &Path) -> Result<(String, Vec<String>)> {
    let mut out = String::new();
    let mut found = Vec::new();
    let mut lines = text.split_inclusive('\n').enumerate();
    while let Some((i, line)) = lines.next() {
        out += line;
        let Some(name) = marker(line, "begin") else {
            ensure!(
                !line.contains("<!-- results:"),
                "{}:{}: a results marker that is not a begin or end line of its own",
                file.display(),
                i + 1
            );
            continue;
        };
        let generator = BLOCKS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, g)| g)
            .ok_or_else(|| anyhow!("{}:{}: unknown block `{name}`", file.display(), i + 1))?;
        let mut old = String::new();
        let end = loop {
            let (j, l) = lines
                .next()
                .ok_or_else(|| anyhow!("{}:{}: block `{name}` has no end marker", file.display(), i + 1))?;
            if let Some(n) = marker(l, "end") {
                ensure!(n == name, "{}:{}: end of `{n}` inside `{name}`", file.display(), j + 1);
                break l;
            }
            ensure!(!l.contains("<!-- results:"), "{}:{}: a marker inside `{name}`", file.display(), j + 1);
            old += l;
        };
        if skip.contains(name) {
            out += &old;
        } else {
            out += &generator(inp)
                .with_context(|| format!("generating block `{name}` of {}", file.display()))?;
        }
        out += end;
        found.push(name.to_string());
    }
    Ok((out, found))
}

fn marker<'a>(line: &'a str, which: &str) -> Option<&'a str> {
    line.trim()
        .strip_prefix("<!-- results:")?
        .strip_suffix(" -->")?
        .strip_suffix(which)?
        .strip_suffix(' ')
        .filter(|n| !n.is_empty() && !n.contains(' '))
}

fn run(args: Vec<String>) -> Result<()> {
    let mut skip = BTreeSet::new();
    let mut positional = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        if a == "--skip" {
            let name = it.next().ok_or_else(|| anyhow!("--skip needs a block name"))?;
            ensure!(BLOCKS.iter().any(|(n, _)| *n == name), "--skip: unknown block `{name}`");
            skip.insert(name);
        } else if a.starts_with('-') {
            bail!("unknown option {a}");
        } else {
            positional.push(a);
        }
    }
    ensure!(positional.len() >= 2, "usage: results-tables DIR FILE... [--skip NAME]...");
    let inp = Inputs { dir: PathBuf::from(positional.remove(0)) };
    let mut all = BTreeSet::new();
    for file in positional {
        let path = PathBuf::from(&file);
        let text = fs::read_to_string(&path).with_context(|| format!("reading {file}"))?;
        let (new, found) = rewrite(&text, &inp, &skip, &path)?;
        for name in &found {
            ensure!(all.insert(name.clone()), "block `{name}` appears twice");
        }
        if new != text {
            fs::write(&path, new).with_context(|| format!("writing {file}"))?;
        }
        let generated: Vec<_> = found.iter().filter(|n| !skip.contains(*n)).cloned().collect();
        println!(
            "{file}: generated {}",
            if generated.is_empty() { "nothing".into() } else { generated.join(", ") }
        );
    }
    for (name, _) in BLOCKS {
        ensure!(all.contains(name), "block `{name}` is in none of the files");
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(std::env::args().skip(1).collect()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("results-tables: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits_keep_trailing_zeros_and_carry() {
        assert_eq!(sig(0.006590, 4), "0.006590");
        assert_eq!(sig(0.0099996, 4), "0.01000");
        assert_eq!(sig(122.9507, 3), "123");
        assert_eq!(sig(2.2060, 3), "2.21");
        assert_eq!(sig(195.0472, 3), "195");
        assert_eq!(fixed(4.908483460017484, 3), "4.908");
    }

    #[test]
    fn markers_are_whole_lines_with_one_name() {
        assert_eq!(marker("<!-- results:sweep begin -->\n", "begin"), Some("sweep"));
        assert_eq!(marker("<!-- results:sweep end -->", "end"), Some("sweep"));
        assert_eq!(marker("<!-- results:sweep end -->", "begin"), None);
        assert_eq!(marker("<!-- results: begin -->", "begin"), None);
        assert_eq!(marker("text <!-- results:sweep begin -->", "begin"), None);
    }

    #[test]
    fn a_skipped_block_is_kept_and_bad_markers_are_errors() {
        let inp = Inputs { dir: PathBuf::from("/nonexistent") };
        let skip: BTreeSet<String> = ["sweep".to_string()].into();
        let text = "a\n<!-- results:sweep begin -->\nold\n<!-- results:sweep end -->\nb\n";
        let (out, found) = rewrite(text, &inp, &skip, Path::new("x.md")).unwrap();
        assert_eq!((out.as_str(), found), (text, vec!["sweep".to_string()]));
        for bad in [
            "<!-- results:sweep begin -->\nold\n",
            "<!-- results:sweep begin -->\n<!-- results:plants end -->\n",
            "<!-- results:nosuch begin -->\n<!-- results:nosuch end -->\n",
            "x <!-- results:sweep end -->\n",
        ] {
            assert!(rewrite(bad, &inp, &skip, Path::new("x.md")).is_err(), "{bad:?}");
        }
        // Not skipped, the block needs its input, and says which.
        let err = rewrite(text, &inp, &BTreeSet::new(), Path::new("x.md")).unwrap_err();
        assert!(format!("{err:#}").contains("sweep_robust_1000.json"), "{err:#}");
    }
}
