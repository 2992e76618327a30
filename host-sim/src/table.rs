//! The comparison table printed in the terminal.

use comfy_table::presets::UTF8_FULL_CONDENSED;
use comfy_table::{Cell, CellAlignment, ContentArrangement, Table};

use crate::metrics::Summary;

fn gains(g: &[f64]) -> String {
    if g.iter().all(|v| *v == 0.0) {
        return "0".into();
    }
    let parts: Vec<String> = g.iter().map(|v| format!("{v:.4}")).collect();
    format!("[{}]", parts.join(", "))
}

/// Formats a number for the table (scientific when very large or small).
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) { format!("{v:.3e}") } else { format!("{v:.4}") }
}

/// One row per run: final gains, RMS error, last-5 s RMS, NACI, jtrk, settle time, boundedness.
pub fn comparison(summaries: &[Summary]) -> Table {
    let mut table = Table::new();
    table.load_preset(UTF8_FULL_CONDENSED).set_content_arrangement(ContentArrangement::Dynamic);
    table.set_header(vec![
        "mode",
        "tracker gain Omega_a (per deg)",
        "optimizer gain Upsilon_a",
        "RMS e (deg)",
        "RMS e, last 5 s",
        "NACI",
        "jtrk",
        "settle (s)",
        "bounded",
    ]);
    for s in summaries {
        table.add_row(vec![
            Cell::new(&s.mode),
            Cell::new(gains(&s.tracker_gains)),
            Cell::new(gains(&s.optimizer_gains)),
            Cell::new(num(s.rms_error_deg)).set_alignment(CellAlignment::Right),
            Cell::new(num(s.rms_error_last5s_deg)).set_alignment(CellAlignment::Right),
            Cell::new(num(s.naci)).set_alignment(CellAlignment::Right),
            Cell::new(num(s.jtrk)).set_alignment(CellAlignment::Right),
            Cell::new(s.tracker_settle_s.map_or("never".into(), |t| format!("{t:.3}")))
                .set_alignment(CellAlignment::Right),
            Cell::new(if s.bounded { "yes" } else { "NO" }),
        ]);
    }
    table
}

/// The `compare` table: the comparison columns plus ratios to the LQT.
pub fn compare(rows: &[crate::experiments::ComparisonRow]) -> Table {
    let mut table = Table::new();
    table.load_preset(UTF8_FULL_CONDENSED).set_content_arrangement(ContentArrangement::Dynamic);
    table.set_header(vec![
        "mode",
        "tracker gain",
        "optimizer gain",
        "RMS e (deg)",
        "last 5 s",
        "NACI",
        "jtrk",
        "settle (s)",
        "bounded",
        "RMS / lqt",
        "last 5 s / lqt",
        "jtrk / lqt",
    ]);
    for r in rows {
        let s = &r.summary;
        let right = |v: String| Cell::new(v).set_alignment(CellAlignment::Right);
        table.add_row(vec![
            Cell::new(&s.mode),
            Cell::new(gains(&s.tracker_gains)),
            Cell::new(gains(&s.optimizer_gains)),
            right(num(s.rms_error_deg)),
            right(num(s.rms_error_last5s_deg)),
            right(num(s.naci)),
            right(num(s.jtrk)),
            right(s.tracker_settle_s.map_or("never".into(), |t| format!("{t:.3}"))),
            Cell::new(match s.first_unbounded_s {
                None => "yes".to_string(),
                Some(t) => format!("NO (t = {t:.3} s)"),
            }),
            right(num(r.rms_ratio_to_lqt)),
            right(num(r.rms_last5s_ratio_to_lqt)),
            right(num(r.jtrk_ratio_to_lqt)),
        ]);
    }
    table
}

/// The `sweep` table: per mode, fraction bounded and median / p90 / worst of each metric.
pub fn sweep(result: &crate::experiments::Sweep) -> Table {
    let mut table = Table::new();
    table.load_preset(UTF8_FULL_CONDENSED).set_content_arrangement(ContentArrangement::Dynamic);
    table.set_header(vec![
        "mode",
        "seeds",
        "bounded",
        "RMS e med / p90 / worst (deg)",
        "last 5 s med / p90 / worst",
        "NACI med / p90 / worst",
        "jtrk median",
    ]);
    let spread =
        |s: &crate::experiments::Spread| format!("{} / {} / {}", num(s.median), num(s.p90), num(s.worst));
    for r in &result.modes {
        table.add_row(vec![
            Cell::new(&r.mode),
            Cell::new(r.seeds),
            Cell::new(format!("{:.1}%", 100.0 * r.fraction_bounded)).set_alignment(CellAlignment::Right),
            Cell::new(spread(&r.rms_error_deg)),
            Cell::new(spread(&r.rms_error_last5s_deg)),
            Cell::new(spread(&r.naci)),
            Cell::new(num(r.jtrk.median)).set_alignment(CellAlignment::Right),
        ]);
    }
    table
}
