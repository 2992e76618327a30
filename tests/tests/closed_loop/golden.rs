//! Golden traces: the first 200 ticks of OTA2 and OTA1 on the nominal scenario (robust preset,
//! f64) are stored under `tests/fixtures/` and replayed, so that any change to the learning math
//! shows up here. Tolerance: 1e-9 relative (plus 1e-12 absolute) per value; the runs are
//! deterministic, so the only slack needed is for a different libm or compiler rounding the last
//! bit differently.
//!
//! To regenerate after an intended change:
//! `ADAPTRACK_BLESS=1 cargo test -p adaptrack-tests --test closed_loop golden::` (and say why in
//! the commit). Only the value `1` blesses (any other value compares, as unset), and never when the
//! environment variable `CI` is set: there `ADAPTRACK_BLESS=1` fails the test, so that CI cannot
//! rewrite the traces it is meant to check.

use std::ffi::OsStr;
use std::path::PathBuf;

use adaptrack_tests::inner::in_ci;

use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::trace::Record;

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

/// Whether to rewrite the traces, from `ADAPTRACK_BLESS` and whether `CI` is set: only for
/// exactly `1`, and an error (a failed test) for `1` in CI.
fn bless(value: Option<&OsStr>, ci: bool) -> Result<bool, String> {
    match value {
        Some(v) if v == "1" && ci => {
            Err("ADAPTRACK_BLESS=1 but CI is set: CI never rewrites the golden traces".to_owned())
        }
        Some(v) => Ok(v == "1"),
        None => Ok(false),
    }
}

fn check(mode: ModeName) {
    let got = rows(mode);
    let path = fixture(mode);
    let blessing =
        bless(std::env::var_os("ADAPTRACK_BLESS").as_deref(), in_ci()).unwrap_or_else(|e| panic!("{e}"));
    if blessing {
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

#[test]
fn only_adaptrack_bless_1_outside_ci_rewrites_the_traces() {
    let v = |s: &'static str| Some(OsStr::new(s));
    assert_eq!(bless(None, false), Ok(false));
    assert_eq!(bless(v("1"), false), Ok(true));
    for other in ["", "0", "true", "yes", "1 "] {
        assert_eq!(bless(v(other), false), Ok(false), "{other:?}");
        assert_eq!(bless(v(other), true), Ok(false), "{other:?}");
    }
    assert!(bless(v("1"), true).is_err());
    assert_eq!(bless(None, true), Ok(false));
}
