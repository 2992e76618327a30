//! `results-tables`: writes the tables of README.md and docs/REPRODUCTION.md that come straight from
//! host-sim's seeded runs, between the markers `<!-- results:NAME begin -->` and
//! `<!-- results:NAME end -->`, from the JSON (and text) that `scripts/results.sh` leaves in a
//! directory. Wall-clock numbers are never generated (they vary from run to run).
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

type Generator = fn(&Inputs) -> Result<String>;

const BLOCKS: [(&str, Generator); 9] = [
    ("readme-reproduce", readme_reproduce),
    ("poles", poles),
    ("control-laws", control_laws),
    ("tracking", tracking),
    ("sweep", sweep),
    ("compare", compare),
    ("compare-median", compare_median),
    ("faults", faults),
    ("plants", plants),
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
