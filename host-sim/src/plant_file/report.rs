//! What a plant-file run writes and prints: timeseries.csv, summary.json, a figure, and the
//! terminal tables of `run`, `compare` and `sweep`.

use std::path::Path;

use anyhow::{Context, Result};
use comfy_table::presets::UTF8_FULL_CONDENSED;
use comfy_table::{ContentArrangement, Table};

use crate::output::{ensure_dir, write_json};
use crate::plots::{Panel, Series, color, figure, thin};
use crate::table::num;

use super::run::{PlantComparisonRow, PlantSummary, PlantSweepRow, PlantTrace};
use super::suite::{SuiteResult, SuiteRow};

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), num)
}

fn share(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

/// Writes `t, reference, output, error, command, x0..x{n-1}, status` and, when recorded, the
/// gain `k0..`, one row per sample.
pub fn write_timeseries(trace: &PlantTrace, path: &Path) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    let n = trace.states.first().map_or(0, Vec::len);
    let per_sample_gains = trace.gains.len() == trace.t.len();
    let g = if per_sample_gains { trace.gains.first().map_or(0, Vec::len) } else { 0 };
    let mut header: Vec<String> = ["t", "reference", "output", "error", "command"].map(String::from).to_vec();
    header.extend((0..n).map(|i| format!("x{i}")));
    header.push("status".into());
    header.extend((0..g).map(|i| format!("k{i}")));
    w.write_record(&header)?;
    for k in 0..trace.t.len() {
        let mut row: Vec<String> =
            [trace.t[k], trace.reference[k], trace.output[k], trace.error[k], trace.command[k]]
                .iter()
                .map(|v| v.to_string())
                .collect();
        row.extend(trace.states[k].iter().map(|v| v.to_string()));
        row.push(trace.status[k].to_string());
        if per_sample_gains {
            row.extend(trace.gains[k].iter().map(|v| v.to_string()));
        }
        w.write_record(&row)?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Writes timeseries.csv, summary.json and tracking.png into `dir`.
pub fn write_run(trace: &PlantTrace, summary: &PlantSummary, dir: &Path) -> Result<()> {
    ensure_dir(dir)?;
    write_timeseries(trace, &dir.join("timeseries.csv"))?;
    write_json(summary, &dir.join("summary.json"))?;
    let points = |v: &[f64]| thin(trace.t.iter().copied().zip(v.iter().copied()).collect(), 2000);
    let title = format!("{} on {}", summary.mode, summary.scenario);
    figure(
        &dir.join("tracking.png"),
        2,
        1,
        &[
            Panel {
                title: title.clone(),
                x_label: "t (s)".into(),
                y_label: "output".into(),
                series: vec![
                    Series::line("reference", points(&trace.reference), color(0)),
                    Series::line("output", points(&trace.output), color(1)),
                ],
            },
            Panel {
                title: format!("{title}: command"),
                x_label: "t (s)".into(),
                y_label: "command".into(),
                series: vec![Series::line("command", points(&trace.command), color(2))],
            },
        ],
    )
}

fn table(header: Vec<&str>) -> Table {
    let mut t = Table::new();
    t.load_preset(UTF8_FULL_CONDENSED).set_content_arrangement(ContentArrangement::Dynamic);
    t.set_header(header);
    t
}

/// The table of one run.
pub fn run_table(s: &PlantSummary) -> Table {
    let mut t = table(vec![
        "mode",
        "plant",
        "jtrk",
        "RMS e",
        "RMS e, 2nd half",
        "max |steady-state e|",
        "bounded",
        "at limit",
        "held at limit",
        "adoptions / unbounded / > 1.5x",
    ]);
    t.add_row(vec![
        s.mode.clone(),
        s.scenario.clone(),
        num(s.jtrk),
        num(s.rms_error),
        num(s.rms_error_second_half),
        opt(s.max_steady_state_error),
        s.bounded.to_string(),
        share(s.limit_share),
        s.held_at_limit.to_string(),
        s.adoption_audit
            .as_ref()
            .map_or("-".into(), |a| format!("{} / {} / {}", a.adoptions, a.unbounded, a.costly)),
    ]);
    t
}

/// The table of `compare --plant`.
pub fn compare_table(rows: &[PlantComparisonRow]) -> Table {
    let mut t = table(vec![
        "mode",
        "jtrk",
        "/ lqt",
        "frozen final / lqt",
        "RMS e",
        "RMS e, 2nd half",
        "max |steady-state e|",
        "converged (s)",
        "bounded",
        "at limit",
        "held at limit",
        "adoptions / unbounded / > 1.5x",
    ]);
    for r in rows {
        t.add_row(vec![
            r.mode.clone(),
            num(r.jtrk),
            num(r.jtrk_ratio),
            opt(r.frozen_jtrk_ratio),
            num(r.rms_error),
            num(r.rms_error_second_half),
            opt(r.max_steady_state_error),
            opt(r.converged_s),
            r.bounded.to_string(),
            share(r.limit_share),
            r.held_at_limit.to_string(),
            r.adoptions.map_or("-".into(), |[a, u, c]| format!("{a} / {u} / {c}")),
        ]);
    }
    t
}

/// The table of `sweep --plant`.
pub fn sweep_table(rows: &[PlantSweepRow]) -> Table {
    let mut t = table(vec![
        "mode",
        "seeds",
        "bounded",
        "held at limit",
        "jtrk median / p90 / worst",
        "frozen / lqt median / p90 / worst",
        "max |steady-state e|",
    ]);
    for r in rows {
        let spread =
            |s: &crate::experiments::Spread| format!("{} / {} / {}", num(s.median), num(s.p90), num(s.worst));
        t.add_row(vec![
            r.mode.clone(),
            r.seeds.to_string(),
            format!("{:.1} %", 100.0 * r.fraction_bounded),
            r.held_at_limit.to_string(),
            spread(&r.jtrk),
            r.frozen_jtrk_ratio.as_ref().map_or("-".into(), spread),
            opt(r.max_steady_state_error),
        ]);
    }
    t
}

/// The table of `suite`: one row per plant (learner unless said; `b l/q/p` and `held l/q/p`:
/// the learner, the LQT, the PID).
pub fn suite_table(rows: &[SuiteRow]) -> Table {
    let mut t = table(vec![
        "seed",
        "n",
        "sections",
        "Ts",
        "delay",
        "lim",
        "ref",
        "bounded l/q/p",
        "held l/q/p",
        "at limit",
        "adopt / unb / >1.5x",
        "|K - K_lqt| / |K_lqt|",
        "frozen / lqt",
        "converged (s)",
        "last third / pid",
        "jtrk / lqt",
    ]);
    let flags = |f: [bool; 3]| f.map(|b| if b { "y" } else { "n" }).join("/");
    for r in rows {
        if let Some(e) = &r.error {
            t.add_row(vec![r.seed.to_string(), "-".into(), r.sections.clone(), format!("error: {e}")]);
            continue;
        }
        t.add_row(vec![
            r.seed.to_string(),
            r.n.to_string(),
            r.sections.clone(),
            num(r.ts),
            r.delay_samples.to_string(),
            if r.limited { "y" } else { "n" }.into(),
            r.reference.clone(),
            flags(r.bounded),
            flags(r.held_at_limit),
            share(r.limit_share),
            format!("{} / {} / {}", r.adoptions[0], r.adoptions[1], r.adoptions[2]),
            opt(r.gain_error_rel),
            opt(r.frozen_jtrk_ratio),
            opt(r.converged_s),
            num(r.last_third_vs_pid),
            num(r.jtrk_vs_lqt),
        ]);
    }
    t
}

/// The summary lines of `suite`.
pub fn suite_summary(result: &SuiteResult) -> String {
    let s = &result.summary;
    let o = &result.options;
    let spread =
        |x: &crate::experiments::Spread| format!("{} / {} / {}", num(x.median), num(x.p90), num(x.worst));
    let mut lines = vec![format!(
        "suite: {} plants (seeds 0..{}), noise {}, quantisation {}, drift {}, {}: {:.1} s on {} threads",
        o.seeds,
        o.seeds,
        o.noise.map_or("none".into(), |v| v.to_string()),
        o.quantisation.map_or("none".into(), |v| v.to_string()),
        o.drift.map_or("none".into(), |v| v.to_string()),
        o.precision.label(),
        result.elapsed_s,
        rayon::current_num_threads()
    )];
    if s.errors > 0 {
        lines.push(format!("errors: {} plants could not be run", s.errors));
    }
    lines.push(format!(
        "bounded: learner {:.1} %, lqt {:.1} %, pid {:.1} %; held at limit: learner {}, lqt {}, pid {}",
        100.0 * s.bounded[0],
        100.0 * s.bounded[1],
        100.0 * s.bounded[2],
        s.held_at_limit[0],
        s.held_at_limit[1],
        s.held_at_limit[2]
    ));
    lines.push(format!(
        "adoptions {}, unbounded {} (on {} plants), > 1.5x the replaced gain {}",
        s.adoptions[0], s.adoptions[1], s.plants_with_unbounded_adoption, s.adoptions[2]
    ));
    lines.push(format!("final |K - K_lqt| / |K_lqt| median / p90 / worst: {}", spread(&s.gain_error_rel)));
    lines.push(format!("frozen_jtrk_ratio median / p90 / worst: {}", spread(&s.frozen_jtrk_ratio)));
    lines.push(format!(
        "converged on {} of {} plants, converged_s median / p90 / worst: {}",
        s.converged,
        s.plants,
        spread(&s.converged_s)
    ));
    lines.push(format!(
        "last-third jtrk learner / pid median / p90 / worst: {} (learner better on {} plants)",
        spread(&s.last_third_vs_pid),
        s.last_third_better_than_pid
    ));
    lines.push(format!("whole-run jtrk learner / lqt median / p90 / worst: {}", spread(&s.jtrk_vs_lqt)));
    lines.join("\n")
}
