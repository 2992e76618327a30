//! Writing a run to disk: `timeseries.csv` (one row per sample) and `summary.json`.

use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::trace::Trace;

/// Creates `dir` (and parents) or explains why it cannot.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir).with_context(|| format!("cannot create output folder {}", dir.display()))?;
    let probe = dir.join(".write-test");
    fs::write(&probe, b"").with_context(|| format!("output folder {} is not writable", dir.display()))?;
    let _ = fs::remove_file(probe);
    Ok(())
}

/// Names of the upper-triangle weights of a D x D critic, `prefix_ij`.
fn triangle_names(prefix: &str, len: usize) -> Vec<String> {
    let d = ((((8 * len + 1) as f64).sqrt() - 1.0) / 2.0).round() as usize;
    let mut names = Vec::with_capacity(len);
    for i in 0..d {
        for j in i..d {
            names.push(format!("{prefix}_{i}{j}"));
        }
    }
    names
}

/// Writes the time series: t, reference, roll, error, U, C, U_T, every state, TD errors, status,
/// the state critic's value, every actor gain and (when recorded) every critic weight.
pub fn write_timeseries(trace: &Trace, path: &Path) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    let tracker_len = trace.tracker_gain.first().map_or(0, Vec::len);
    let tc_len = trace.tracker_critic.first().map_or(0, Vec::len);
    let sc_len = trace.state_critic.first().map_or(0, Vec::len);
    let mut header: Vec<String> = [
        "t_s",
        "reference_deg",
        "roll_deg",
        "error_deg",
        "u",
        "c",
        "u_t",
        "v_l",
        "p",
        "r",
        "phi",
        "psi",
        "tracker_td",
        "optimizer_td",
        "status",
        "state_value",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend((0..tracker_len).map(|i| format!("tracker_gain_{i}")));
    header.extend((0..5).map(|i| format!("optimizer_gain_{i}")));
    header.extend(triangle_names("tracker_critic", tc_len));
    header.extend(triangle_names("state_critic", sc_len));
    w.write_record(&header)?;
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for k in 0..trace.t.len() {
        row.clear();
        let x = &trace.x[k];
        let o = &trace.out[k];
        for v in [
            trace.t[k],
            trace.reference_deg[k],
            x[3] * flexwing::DEG_PER_RAD,
            trace.error_deg[k],
            o.optimizer,
            o.tracker,
            o.command,
            x[0],
            x[1],
            x[2],
            x[3],
            x[4],
            o.tracker_td,
            o.optimizer_td,
        ] {
            row.push(v.to_string());
        }
        row.push(o.status.to_string());
        row.push(trace.state_value[k].to_string());
        row.extend(trace.tracker_gain[k].iter().map(f64::to_string));
        row.extend(trace.optimizer_gain[k].iter().map(f64::to_string));
        if let Some(c) = trace.tracker_critic.get(k) {
            row.extend(c.iter().map(f64::to_string));
        }
        if let Some(c) = trace.state_critic.get(k) {
            row.extend(c.iter().map(f64::to_string));
        }
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes any serialisable value as pretty JSON.
pub fn write_json<T: Serialize>(value: &T, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_names_for_4x4() {
        let names = triangle_names("c", 10);
        assert_eq!(names.first().unwrap(), "c_00");
        assert_eq!(names.last().unwrap(), "c_33");
        assert_eq!(names.len(), 10);
    }
}
