//! The tracker variants measured for `docs/REPRODUCTION.md` ("Beyond the paper"): the `rls`
//! preset with another tracker state (NE errors, NC past commands) and other learning settings.
//!
//! `cargo run -p host-sim --release --example tracker_variants -- NE NC SCENARIO MODE GAMMA LAMBDA P0 ACTOR AMP TICKS DECAY [G0]`
//! with SCENARIO `n` (nominal, seed 0) or `u` (uncertain, seeds 0..20, medians), MODE `sta` or
//! `ota`, the tracker's discount, RLS forgetting, initial covariance, actor rate, probing
//! amplitude, ticks and decay, and optionally the first entry of the initial gain g. Environment
//! variables `APPLIED`, `OPT_AMP`, `OPT_LIMIT`, `OPT_ACTOR`, `OPT_LAMBDA` change the optimizer.
//! Prints the jtrk, NACI and last-5 s RMS (medians over the seeds), the bounded count and the
//! final gains.
use adaptrack::{ControllerConfig, Mode, RlsSettings};
use flexwing::presets;
use host_sim::metrics::summarize;
use host_sim::policy::Policy;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, Precision, PresetName, ScenarioName};
use host_sim::trace::{Record, simulate_with};

fn tweak<const NE: usize, const NC: usize, const NS: usize, const DE: usize>(
    mode: Mode,
    a: &[f64],
) -> ControllerConfig<f64, 5, 1, 6, NE, NC, NS, DE, RlsSettings<f64>, RlsSettings<f64>> {
    let mut c = presets::wing_rls_sized::<f64, NE, NC, NS, DE>(mode);
    if std::env::var("APPLIED").is_ok() {
        c.optimizer.critic_action = adaptrack::optimizer::CriticAction::AppliedCommand;
    }
    if let Ok(v) = std::env::var("OPT_AMP") {
        let v: f64 = v.parse().unwrap();
        if v == 0.0 {
            c.optimizer.probing = None
        } else if let Some(p) = c.optimizer.probing.as_mut() {
            p.amplitude = v;
        }
    }
    if let Ok(v) = std::env::var("OPT_LIMIT") {
        c.optimizer.learning.gain_limit = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("OPT_ACTOR") {
        c.optimizer.learning.actor_rate = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("OPT_LAMBDA") {
        c.optimizer.learning.critic.forgetting = v.parse().unwrap();
    }
    let t = &mut c.tracker;
    t.learning.critic.discount = a[0];
    t.learning.critic.forgetting = a[1];
    t.learning.critic.initial_covariance = a[2];
    t.learning.critic.max_covariance_trace = a[2] * 1e8;
    t.learning.actor_rate = a[3];
    if let Some(p) = t.probing.as_mut() {
        p.amplitude = a[4];
        p.duration_ticks = a[5] as u32;
        p.decay = a[6];
    }
    if a[4] == 0.0 {
        t.probing = None;
    }
    if a.len() > 7 {
        t.initial_gain[0] = a[7];
        t.initial_critic = adaptrack::presets::robust_tracker_critic(&t.initial_gain);
    }
    c
}

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let ne: usize = argv[0].parse().unwrap();
    let nc: usize = argv[1].parse().unwrap();
    let scen = if argv[2] == "u" { ScenarioName::Uncertain } else { ScenarioName::Nominal };
    let ota = argv[3] == "ota";
    let a: Vec<f64> = argv[4..].iter().map(|s| s.parse().unwrap()).collect();
    let mode = if ota { Mode::TrackerAndOptimizer } else { Mode::TrackerOnly };
    let seeds: Vec<u64> = if scen == ScenarioName::Uncertain { (0..20).collect() } else { vec![0] };
    let mut jt = Vec::new();
    let mut na = Vec::new();
    let mut r5 = Vec::new();
    let mut gains = Vec::new();
    let mut bounded = 0;
    for seed in &seeds {
        let mut p: Box<dyn Policy> = match (ne, nc) {
            (2, 1) => Box::new(
                <adaptrack::controller_type!(f64, 5, 1, 2, 1, rls)>::try_new(tweak(mode, &a)).unwrap(),
            ),
            (3, 2) => Box::new(
                <adaptrack::controller_type!(f64, 5, 1, 3, 2, rls)>::try_new(tweak(mode, &a)).unwrap(),
            ),
            (3, 0) => Box::new(
                <adaptrack::controller_type!(f64, 5, 1, 3, 0, rls)>::try_new(tweak(mode, &a)).unwrap(),
            ),
            (2, 2) => Box::new(
                <adaptrack::controller_type!(f64, 5, 1, 2, 2, rls)>::try_new(tweak(mode, &a)).unwrap(),
            ),
            (3, 1) => Box::new(
                <adaptrack::controller_type!(f64, 5, 1, 3, 1, rls)>::try_new(tweak(mode, &a)).unwrap(),
            ),
            _ => panic!(),
        };
        let spec = RunSpec { seed: *seed, preset: PresetName::Rls, ..RunSpec::new(ModeName::Sta2, scen) };
        let tr = simulate_with(&spec, p.as_mut(), Record::METRICS).unwrap();
        let s = summarize(&tr, ModeName::Sta2, scen, PresetName::Rls, Precision::F64, *seed);
        jt.push(s.jtrk);
        na.push(s.naci);
        r5.push(s.rms_error_last5s_deg);
        if s.bounded {
            bounded += 1;
        }
        gains = s
            .tracker_gains
            .iter()
            .chain(s.optimizer_gains.iter())
            .map(|g| (g * 10000.0).round() / 10000.0)
            .collect();
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "jtrk {:.6} naci {:.4} rms5 {:.4} bounded {}/{} gains {:?}",
        med(&mut jt),
        med(&mut na),
        med(&mut r5),
        bounded,
        seeds.len(),
        gains
    );
}
