//! The learning report of a Q-learning LQT run ([`report`], the `qlqt` part of summary.json): its
//! gains against the model-based LQT gain, convergence times, and its final policy frozen and
//! rerun against the LQT baseline. Above [`crate::registry`] (it runs those reruns), apart from
//! the learner's policy in [`crate::qlqt`].

use anyhow::Result;

use crate::metrics::QlqtSummary;
use crate::plant::ContinuousWing;
use crate::qlqt::{FrozenPolicy, converged_time, lqt_gain, relative_error};

/// The learning report of a learner run (`trace` of `spec`): gains against the model-based LQT,
/// convergence times, and the final policy frozen and rerun from t = 0 against the LQT baseline.
pub fn report(spec: &crate::run::RunSpec, trace: &crate::trace::Trace) -> Result<QlqtSummary> {
    use crate::registry::simulate;
    use crate::run::timing;
    use crate::trace::{Record, simulate_with};
    let (_, ts, _, _, reference) = timing(spec)?;
    let paper = ContinuousWing::paper();
    let nr = crate::qlqt::learner_reference_order(spec);
    let before = lqt_gain(&paper, ts, &reference, nr)?;
    let after = match spec.change {
        Some(change) => lqt_gain(&change.apply(&paper), ts, &reference, nr)?,
        None => before.clone(),
    };
    let policy_gain = trace.tracker_gain.last().cloned().unwrap_or_default();
    let until = spec.change.map_or(f64::INFINITY, |c| c.at_s);
    let (t_before, g_before): (Vec<f64>, Vec<Vec<f64>>) = trace
        .t
        .iter()
        .zip(&trace.tracker_gain)
        .filter(|(t, _)| **t < until)
        .map(|(t, g)| (*t, g.clone()))
        .unzip();
    let converged_s = before.as_ref().and_then(|k| converged_time(&t_before, &g_before, k, 0.05, 0.0));
    let reconverged_s = match (spec.change, after.as_ref()) {
        (Some(change), Some(k)) => {
            converged_time(&trace.t, &trace.tracker_gain, k, 0.05, change.at_s).map(|t| t - change.at_s)
        }
        _ => None,
    };
    let mut frozen = FrozenPolicy::new(&policy_gain, ts, &reference)?;
    let frozen_trace = simulate_with(spec, &mut frozen, Record::METRICS)?;
    let lqt_spec = crate::run::RunSpec { mode: crate::scenario::ModeName::Lqt, ..spec.clone() };
    let lqt_trace = simulate(&lqt_spec, Record::METRICS)?;
    let frozen_jtrk_ratio = crate::metrics::jtrk(&frozen_trace) / crate::metrics::jtrk(&lqt_trace);
    let count = |flag: adaptrack::Status| trace.out.iter().filter(|o| o.status & flag.bits() != 0).count();
    Ok(QlqtSummary {
        gain_error_rel: after.as_ref().map(|k| relative_error(&policy_gain, k)),
        policy_gain,
        lqt_gain: after,
        converged_s,
        frozen_jtrk_ratio: Some(frozen_jtrk_ratio),
        reconverged_s,
        adopted: count(adaptrack::Status::GAIN_ADOPTED),
        reverted: count(adaptrack::Status::GAIN_REVERTED),
    })
}
