//! Which controller a spec names: [`build_policy`] builds the learned controller of a spec's mode,
//! preset and precision (its configuration adjusted for the spec's fault and overrides), or a
//! baseline; [`simulate`] and [`summarize_run`] run a spec with it. The layer above the loop, the
//! trace, the metrics, the baselines and the learner's policy, and below the experiments and the
//! command line.

use anyhow::{Result, bail};
use nalgebra::RealField;

use flexwing::presets::{self, WingConfig, WingController};

use crate::faults::{FaultKind, PLAUSIBLE_LOWER, PLAUSIBLE_REFERENCE, SATURATION_LIMIT};
use crate::plant::ContinuousWing;
use crate::policy::Policy;
use crate::run::{RunSpec, drive, timing};
use crate::scenario::{ModeName, Precision, PresetName, Reference};
use crate::trace::{Record, Trace, nominal_at, simulate_with};

/// Applies the spec's fault settings to a learned controller's input checks and actuator (the
/// overrides come after them).
fn apply_fault<T: RealField + Copy>(
    spec: &RunSpec,
    safety: &mut adaptrack::safety::SafetyConfig<T, 5, 1>,
    actuator: &mut adaptrack::safety::ActuatorConfig<T, 1>,
) {
    if let Some(fault) = spec.fault {
        let c = |v: f64| -> T { nalgebra::convert(v) };
        safety.measurement_lower = nalgebra::SVector::<T, 5>::from_fn(|i, _| c(PLAUSIBLE_LOWER[i]));
        safety.measurement_upper = nalgebra::SVector::<T, 5>::from_fn(|i, _| c(-PLAUSIBLE_LOWER[i]));
        safety.reference_lower = c(-PLAUSIBLE_REFERENCE);
        safety.reference_upper = c(PLAUSIBLE_REFERENCE);
        if fault == FaultKind::Saturation {
            actuator.limits = Some(adaptrack::safety::CommandRange {
                lower: nalgebra::SVector::<T, 1>::new(c(-SATURATION_LIMIT)),
                upper: nalgebra::SVector::<T, 1>::new(c(SATURATION_LIMIT)),
            });
        }
    }
}

/// The core's mode and algorithm of the spec's learned mode.
fn learned_mode(spec: &RunSpec) -> Result<(adaptrack::Mode, adaptrack::Algorithm)> {
    match spec.mode.learned() {
        Some(m) => Ok(m),
        None => bail!("{} is a baseline, not a learned mode", spec.mode.label()),
    }
}

/// The learned controller's configuration for a spec with the `robust` or `paper` preset.
pub fn learned_config<T: RealField + Copy>(spec: &RunSpec) -> Result<WingConfig<T>> {
    let (mode, algorithm) = learned_mode(spec)?;
    let mut cfg = match spec.preset {
        PresetName::Paper => presets::wing_paper::<T>(mode, algorithm),
        _ => presets::wing_robust::<T>(mode, algorithm),
    };
    apply_fault(spec, &mut cfg.safety, &mut cfg.actuator);
    spec.overrides.apply(&mut cfg)?;
    Ok(cfg)
}

/// The learned controller's configuration for a spec with the `rls` preset (the mode's
/// algorithm number is ignored: both critics learn by recursive least squares).
pub fn rls_config<T: RealField + Copy>(spec: &RunSpec) -> Result<presets::WingRlsConfig<T>> {
    let (mode, _) = learned_mode(spec)?;
    let mut cfg = presets::wing_rls::<T>(mode);
    apply_fault(spec, &mut cfg.safety, &mut cfg.actuator);
    spec.overrides.apply(&mut cfg)?;
    Ok(cfg)
}

fn invalid(e: adaptrack::ConfigError) -> anyhow::Error {
    anyhow::anyhow!("invalid configuration: {e}")
}

/// The learned controller of a spec's preset in `T`: the one place that chooses between the two
/// controller types (gradient critics, [`WingController`]; recursive least squares,
/// `WingRlsController`), from the configuration the preset's builder makes.
fn build_learned<T: adaptrack::Scalar>(
    spec: &RunSpec,
    gradient: impl FnOnce() -> Result<WingConfig<T>>,
    rls: impl FnOnce() -> Result<presets::WingRlsConfig<T>>,
) -> Result<Box<dyn Policy>> {
    Ok(match spec.preset {
        PresetName::Rls => Box::new(presets::WingRlsController::<T>::try_new(rls()?).map_err(invalid)?),
        PresetName::Paper | PresetName::Robust => {
            Box::new(WingController::<T>::try_new(gradient()?).map_err(invalid)?)
        }
    })
}

/// [`build_learned`] from configurations built in `T`.
fn build_native<T: RealField + Copy>(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    build_learned::<T>(spec, || learned_config(spec), || rls_config(spec))
}

/// [`build_learned`] in fixed point: the configuration is built (and overridden) in `f64`, then
/// converted value by value ([`adaptrack::ControllerConfig::cast`]).
fn build_fixed<T: adaptrack::Scalar>(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    build_learned::<T>(
        spec,
        || Ok(learned_config::<f64>(spec)?.cast()),
        || Ok(rls_config::<f64>(spec)?.cast()),
    )
}

fn build_qlqt<T: RealField + Copy + adaptrack::SnapshotScalar>(
    spec: &RunSpec,
    ts: f64,
    reference: &Reference,
) -> Result<Box<dyn Policy>> {
    let nr = crate::qlqt::learner_reference_order(spec);
    let with_tracker = spec.mode == ModeName::QlqtOta;
    let mut policy = crate::qlqt::wing_policy::<T>(
        nr,
        ts,
        reference,
        spec.initial_gain.as_deref(),
        with_tracker,
        spec.seed,
    )?;
    if let Some(image) = &spec.restore {
        policy.restore(image)?;
    }
    Ok(policy)
}

/// The controller of a spec: a learned mode in the spec's precision, or a baseline (always f64).
pub fn build_policy(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    if spec.mode.is_qlqt() {
        let (_, ts, _, _, reference) = timing(spec)?;
        return match spec.precision {
            Precision::F64 => build_qlqt::<f64>(spec, ts, &reference),
            Precision::F32 => build_qlqt::<f32>(spec, ts, &reference),
            _ => bail!("the Q-learning LQT modes run in f64 or f32"),
        };
    }
    if spec.mode.learned().is_some() {
        return match spec.precision {
            Precision::F64 => build_native::<f64>(spec),
            Precision::F32 => build_native::<f32>(spec),
            Precision::I32F32 => build_fixed::<adaptrack::fixed_point::Fix64>(spec),
            Precision::I16F16 => build_fixed::<adaptrack::fixed_point::Fix32>(spec),
        };
    }
    let (_, ts, _, _, reference) = timing(spec)?;
    let (pid, fixed3) = crate::baselines::tuning::tuned();
    Ok(match spec.mode {
        ModeName::Lqt => {
            let (a, b) = ContinuousWing::paper().discretize(ts);
            Box::new(crate::baselines::lqt::Lqt::design(&a, &b, ts, &reference)?)
        }
        ModeName::Pid => Box::new(crate::baselines::pid::Pid::new(pid.gains, ts)),
        ModeName::Fixed3 => Box::new(crate::baselines::pid::FixedTaps::new(fixed3.gains)),
        _ => Box::new(crate::baselines::pi_ls::PolicyIterationLs::default()),
    })
}

/// Runs a spec and records its trace.
pub fn simulate(spec: &RunSpec, record: Record) -> Result<Trace> {
    let mut policy = build_policy(spec)?;
    simulate_with(spec, policy.as_mut(), record)
}

/// Runs a spec and returns only its summary: the same as [`simulate`] with [`Record::METRICS`]
/// followed by [`crate::metrics::summarize`], bit for bit, without recording the trace (what
/// sweeps and comparisons run).
pub fn summarize_run(spec: &RunSpec) -> Result<crate::metrics::Summary> {
    let mut policy = build_policy(spec)?;
    let (_, ts, steps, _, _) = timing(spec)?;
    let (open_loop, model) = nominal_at(ts);
    let mut metrics = crate::metrics::RunMetrics::new(ts, steps as f64 * ts, spec.fault, open_loop, model);
    metrics.reserve(steps + 1);
    let mut gain = Vec::new();
    drive(spec, policy.as_mut(), |s, policy, _| {
        gain.clear();
        policy.tracker_gain_into(&mut gain);
        metrics.push(&crate::metrics::Row {
            t: s.t,
            x: &s.x,
            error_deg: s.error_deg,
            out: &s.out,
            injected: s.injected,
            tracker_gain: &gain,
            optimizer_gain: policy.optimizer_gain(),
        });
    })?;
    Ok(metrics.summary(spec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summarised_run_is_the_summary_of_its_trace_bit_for_bit() {
        use crate::metrics::{Summary, summarize};
        use crate::scenario::ScenarioName;
        let spec = |mode, scenario, fault, duration| RunSpec {
            seed: 3,
            fault,
            duration: Some(duration),
            ..RunSpec::new(mode, scenario)
        };
        let mut specs = vec![
            spec(ModeName::Ota2, ScenarioName::Nominal, None, 6.0),
            spec(ModeName::Sta1, ScenarioName::Uncertain, None, 6.0),
            spec(ModeName::Pid, ScenarioName::Uncertain, None, 3.0),
            spec(ModeName::Lqt, ScenarioName::Nominal, None, 1.0),
        ];
        for fault in [FaultKind::Dropout, FaultKind::Stuck, FaultKind::Spike, FaultKind::Saturation] {
            specs.push(spec(ModeName::Ota2, ScenarioName::Uncertain, Some(fault), 10.0));
        }
        for s in &specs {
            let trace = simulate(s, Record::METRICS).unwrap();
            let whole = summarize(&trace, s.mode, s.scenario, s.preset, s.precision, s.seed);
            let streamed = summarize_run(s).unwrap();
            let json = |v: &Summary| serde_json::to_string(v).unwrap();
            assert_eq!(json(&streamed), json(&whole), "{s:?}");
        }
    }
}
