//! How much of the tracker cost jtrk accrues in the initial transient (nominal scenario), for
//! frozen gains, the LQT, the PID and the robust STA2: `cargo run -p host-sim --release --example
//! jtrk_transient`. Quoted in `docs/REPRODUCTION.md` ("Beyond the paper").
use host_sim::baselines::pid::FixedTaps;
use host_sim::metrics::{JTRK_M, JTRK_S};
use host_sim::registry::build_policy;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::trace::{Record, simulate_with};

fn parts(name: &str, p: &mut dyn host_sim::policy::Policy) {
    let spec = RunSpec::new(ModeName::Sta2, ScenarioName::Nominal);
    let tr = simulate_with(&spec, p, Record::METRICS).unwrap();
    let c: Vec<f64> = tr
        .error_deg
        .iter()
        .zip(&tr.out)
        .map(|(e, o)| 0.5 * (3.0 * JTRK_S * e * e + JTRK_M * o.command * o.command))
        .collect();
    let total: f64 = c.iter().sum();
    let first: f64 = c[..300].iter().sum();
    let first1: f64 = c[..1000].iter().sum();
    println!(
        "{name:>12}: jtrk {:.6}  share of the first 0.3 s {:.1}%, first 1 s {:.1}%, max |u| {:.1}",
        total / c.len() as f64,
        100.0 * first / total,
        100.0 * first1 / total,
        tr.out.iter().fold(0.0f64, |m, o| m.max(o.command.abs()))
    );
}

fn main() {
    parts("frozen g", &mut FixedTaps::new([1.0, 0.0, 0.0]));
    parts("frozen 1.75", &mut FixedTaps::new([0.5844, 0.5859, 0.5870]));
    for m in [ModeName::Lqt, ModeName::Pid, ModeName::Sta2] {
        let spec = RunSpec::new(m, ScenarioName::Nominal);
        let mut p = build_policy(&spec).unwrap();
        parts(m.label(), p.as_mut());
    }
}
