//! How much of the tracker cost jtrk accrues in the initial transient (nominal scenario), for
//! frozen gains, the LQT, the PID and the robust STA2: `cargo run -p host-sim --release --example
//! jtrk_transient [-- --json FILE]`. `scripts/results.sh` writes the JSON, from which
//! `results-tables` generates the block `jtrk-transient` of `docs/REPRODUCTION.md` ("Beyond the
//! paper").
use host_sim::baselines::pid::FixedTaps;
use host_sim::metrics::{JTRK_M, JTRK_S, summarize};
use host_sim::registry::build_policy;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::trace::{Record, simulate_with};

/// Ticks of the first 0.3 s and the first 1 s at Ts = 1 ms.
const FIRST_0_3_S: usize = 300;
const FIRST_1_S: usize = 1000;

/// One policy's run: its jtrk, the shares of it in the first 0.3 s and 1 s, the largest command,
/// the initial tracking error and the final tracker gains.
#[derive(serde::Serialize)]
struct Parts {
    name: String,
    jtrk: f64,
    share_first_0_3_s: f64,
    share_first_1_s: f64,
    max_abs_command: f64,
    initial_error_deg: f64,
    final_tracker_gains: Vec<f64>,
}

fn parts(name: &str, p: &mut dyn host_sim::policy::Policy) -> Parts {
    let spec = RunSpec::new(ModeName::Sta2, ScenarioName::Nominal);
    let tr = simulate_with(&spec, p, Record::METRICS).unwrap();
    let c: Vec<f64> = tr
        .error_deg
        .iter()
        .zip(&tr.out)
        .map(|(e, o)| 0.5 * (3.0 * JTRK_S * e * e + JTRK_M * o.command * o.command))
        .collect();
    let total: f64 = c.iter().sum();
    let summary = summarize(&tr, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
    let out = Parts {
        name: name.into(),
        jtrk: total / c.len() as f64,
        share_first_0_3_s: c[..FIRST_0_3_S].iter().sum::<f64>() / total,
        share_first_1_s: c[..FIRST_1_S].iter().sum::<f64>() / total,
        max_abs_command: tr.out.iter().fold(0.0f64, |m, o| m.max(o.command.abs())),
        initial_error_deg: tr.error_deg[0],
        final_tracker_gains: summary.tracker_gains,
    };
    println!(
        "{name:>12}: jtrk {:.6}  share of the first 0.3 s {:.1}%, first 1 s {:.1}%, max |u| {:.1}",
        out.jtrk,
        100.0 * out.share_first_0_3_s,
        100.0 * out.share_first_1_s,
        out.max_abs_command
    );
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json = match args.as_slice() {
        [] => None,
        [flag, path] if flag == "--json" => Some(path.clone()),
        _ => {
            eprintln!("usage: jtrk_transient [--json FILE]");
            std::process::exit(2);
        }
    };
    let mut runs = Vec::new();
    for m in [ModeName::Lqt, ModeName::Pid, ModeName::Sta2] {
        let spec = RunSpec::new(m, ScenarioName::Nominal);
        let mut p = build_policy(&spec).unwrap();
        runs.push(parts(m.label(), p.as_mut()));
    }
    // The robust STA2's final gain, frozen from the first tick, and the learner's initial g.
    let g = &runs[2].final_tracker_gains;
    let frozen_final = [g[0], g[1], g[2]];
    runs.push(parts("frozen final", &mut FixedTaps::new(frozen_final)));
    runs.push(parts("frozen g", &mut FixedTaps::new([1.0, 0.0, 0.0])));
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&runs).unwrap();
        std::fs::write(&path, text + "\n").unwrap_or_else(|e| panic!("writing {path}: {e}"));
    }
}
