//! Golden traces: the first 200 ticks of OTA2 and OTA1 on the nominal scenario (robust preset,
//! f64) are stored under `tests/fixtures/` and replayed, so that any change to the learning math
//! shows up here. Tolerance: 1e-9 relative (plus 1e-12 absolute) per value; the runs are
//! deterministic, so the only slack needed is for a different libm or compiler rounding the last
//! bit differently.
//!
//! To regenerate after an intended change: `ADAPTRACK_BLESS=1 cargo test -p adaptrack-tests --test golden`
//! (and say why in the commit).

use std::path::PathBuf;

use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::sim::{Record, RunSpec, simulate};

const TICKS: usize = 200;

fn rows(mode: ModeName) -> Vec<Vec<f64>> {
    let spec = RunSpec { duration: Some(0.2), ..RunSpec::new(mode, ScenarioName::Nominal) };
    let trace = simulate(&spec, Record::ALL).unwrap();
    (0..TICKS)
        .map(|k| {
            let o = &trace.out[k];
            let mut row = vec![
                trace.t[k],
                o.command,
                o.optimizer,
                o.tracker,
                trace.error_deg[k],
                o.tracker_td,
                o.optimizer_td,
            ];
            row.extend(&trace.tracker_gain[k]);
            row.extend(&trace.optimizer_gain[k]);
            row.extend(&trace.tracker_critic[k]);
            row.extend(&trace.state_critic[k]);
            row
        })
        .collect()
}

fn fixture(mode: ModeName) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("fixtures/golden_{}_nominal_f64.csv", mode.label()))
}

fn check(mode: ModeName) {
    let got = rows(mode);
    let path = fixture(mode);
    if std::env::var_os("ADAPTRACK_BLESS").is_some() {
        let mut w = csv::Writer::from_path(&path).unwrap();
        for row in &got {
            w.write_record(row.iter().map(|v| format!("{v:e}"))).unwrap();
        }
        w.flush().unwrap();
        return;
    }
    let mut reader = csv::ReaderBuilder::new().has_headers(false).from_path(&path).unwrap();
    let want: Vec<Vec<f64>> =
        reader.records().map(|r| r.unwrap().iter().map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    assert_eq!(want.len(), TICKS, "fixture {} has {} rows", path.display(), want.len());
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g.len(), w.len(), "tick {k}: column count");
        for (c, (a, b)) in g.iter().zip(w).enumerate() {
            let tol = 1e-12 + 1e-9 * b.abs();
            assert!((a - b).abs() <= tol, "{mode:?} tick {k} column {c}: got {a:e}, golden {b:e}");
        }
    }
}

#[test]
fn ota2_nominal_matches_the_golden_trace() {
    check(ModeName::Ota2);
}

#[test]
fn ota1_nominal_matches_the_golden_trace() {
    check(ModeName::Ota1);
}
