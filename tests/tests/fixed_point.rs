//! Fixed-point controllers (issue 9) against the f64 reference, and the measured ranges the formats
//! were chosen from.
//!
//! - STA2 and OTA2 in I32F32 (`--precision i32f32`) stay bounded, never saturate, and their RMS
//!   errors, last-5 s RMS errors and final gains are within about twice the measured difference
//!   of f64's on the nominal and the uncertain scenario (RMS measured 5.1e-8 nominal, 1.7e-7
//!   uncertain; 4e-7 and 1.4e-5 before the step was divided last).
//! - The ranges of every signal and weight in f64 runs (`cargo test --test closed_loop
//!   fixed_point:: -- --nocapture` prints them) fit I32F32 with a margin; they do not all fit
//!   I16F16 (`|phi|^2` exceeds its range, and its ulp is above the smallest step).
//! - What fixed point can and cannot carry, with numbers: the exact state Q-function at Ts = 1 ms
//!   (entries 2.9e5) fits I32F32 but not I16F16; the `rls` preset's state critic does not fit
//!   I32F32 (its covariance starts at 1e10, beyond 2.1e9, and scaled down to 1e8 its update
//!   `phi^T P phi` overflows on about one tick in five), while the RLS tracker fits.

use adaptrack::fixed_point::{Fix32, Fix64};
use adaptrack::{Algorithm, ConfigError, Mode, Scalar, Status};
use flexwing::presets::{self, WingController};
use host_sim::metrics::summarize;
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, Precision, PresetName, ScenarioName};
use host_sim::trace::{Record, Trace, simulate_with};
use nalgebra::{DMatrix, SMatrix};

fn run(mode: ModeName, scenario: ScenarioName, precision: Precision) -> Trace {
    let spec = RunSpec { precision, ..RunSpec::new(mode, scenario) };
    simulate(&spec, Record::ALL).unwrap()
}

fn rms(mode: ModeName, scenario: ScenarioName, trace: &Trace, precision: Precision) -> (f64, f64, bool) {
    let s = summarize(trace, mode, scenario, PresetName::Robust, precision, 0);
    (s.rms_error_deg, s.rms_error_last5s_deg, s.bounded)
}

fn saturated_ticks(trace: &Trace) -> usize {
    trace.out.iter().filter(|o| o.status & Status::FIXED_NAR.bits() != 0).count()
}

/// Tolerances of I32F32 against f64 (relative), about twice what each scenario measures (STA2 and
/// OTA2 alike): the RMS error (measured 5.1e-8 nominal, 1.7e-7 uncertain), the last-5 s RMS error
/// (8.8e-7, 5.8e-9) and the final tracker gains (1.6e-6, 1.9e-7). The runs are deterministic: a
/// change to the fixed-point arithmetic or to the order of operations shows here.
fn tolerances(scenario: ScenarioName) -> (f64, f64, f64) {
    match scenario {
        ScenarioName::Nominal => (1e-7, 1.8e-6, 3.2e-6),
        _ => (3.5e-7, 1.2e-8, 4e-7),
    }
}

#[test]
fn fixed_point_sta2_and_ota2_track_within_tolerance_of_f64_on_both_scenarios() {
    for scenario in [ScenarioName::Nominal, ScenarioName::Uncertain] {
        for mode in [ModeName::Sta2, ModeName::Ota2] {
            let reference = run(mode, scenario, Precision::F64);
            let fixed = run(mode, scenario, Precision::I32F32);
            let (rms64, last64, bounded64) = rms(mode, scenario, &reference, Precision::F64);
            let (rms_fx, last_fx, bounded_fx) = rms(mode, scenario, &fixed, Precision::I32F32);
            let (rms_tolerance, last_tolerance, gain_tolerance) = tolerances(scenario);
            println!(
                "{} {}: RMS f64 {rms64:.6} i32f32 {rms_fx:.6} (rel {:.1e}); last 5 s f64 {last64:.6} \
                 i32f32 {last_fx:.6} (rel {:.1e})",
                scenario.label(),
                mode.label(),
                (rms_fx - rms64).abs() / rms64,
                (last_fx - last64).abs() / last64
            );
            assert!(bounded64 && bounded_fx, "{} {}: unbounded", scenario.label(), mode.label());
            assert_eq!(saturated_ticks(&fixed), 0, "{} {}: saturated", scenario.label(), mode.label());
            assert!((rms_fx - rms64).abs() <= rms_tolerance * rms64, "RMS {rms_fx} vs {rms64}");
            assert!((last_fx - last64).abs() <= last_tolerance * last64, "last 5 s {last_fx} vs {last64}");
            let g64 = reference.tracker_gain.last().unwrap();
            let gfx = fixed.tracker_gain.last().unwrap();
            for (a, b) in g64.iter().zip(gfx) {
                assert!((a - b).abs() <= gain_tolerance * a.abs(), "gain {b} vs {a}");
            }
        }
    }
}

/// Largest magnitude of a quantity over a run.
fn max_abs<'a>(values: impl IntoIterator<Item = &'a f64>) -> f64 {
    values.into_iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// `basis(z)` as the core uses it: z_i^2 on the diagonal, 2 z_i z_j off it.
fn basis(z: &[f64]) -> Vec<f64> {
    let mut phi = Vec::new();
    for i in 0..z.len() {
        for j in i..z.len() {
            phi.push(if i == j { z[i] * z[j] } else { 2.0 * z[i] * z[j] });
        }
    }
    phi
}

/// The ranges of a run's signals and of the tracker's normalised Algorithm 2 step, recomputed from
/// the trace: `|phi|^2` of `phi = basis(z_{k-1}) - basis(z'_k)` and the step `0.1 / (1 + |phi|^2)`.
struct Ranges {
    error: f64,
    state: f64,
    command: f64,
    tracker_critic: f64,
    state_critic: f64,
    tracker_gain: f64,
    tracker_td: f64,
    state_td: f64,
    tracker_phi2: f64,
    tracker_step_min: f64,
    state_phi2: f64,
    state_step_min: f64,
}

fn ranges(trace: &Trace) -> Ranges {
    let e = &trace.error_deg;
    let memory = |k: usize| {
        let at = |j: usize| e[k.saturating_sub(j)];
        [at(0), at(1), at(2)]
    };
    let (mut tracker_phi2, mut tracker_step_min) = (0.0f64, f64::INFINITY);
    let (mut state_phi2, mut state_step_min) = (0.0f64, f64::INFINITY);
    for k in 1..trace.t.len() {
        let prev = memory(k - 1);
        let now = memory(k);
        let z: Vec<f64> = prev.iter().copied().chain([trace.out[k - 1].tracker]).collect();
        let gain = &trace.tracker_gain[k - 1];
        let next_c: f64 = gain.iter().zip(&now).map(|(g, s)| g * s).sum();
        let zn: Vec<f64> = now.iter().copied().chain([next_c]).collect();
        let phi2: f64 = basis(&z).iter().zip(basis(&zn)).map(|(a, b)| (a - b).powi(2)).sum();
        tracker_phi2 = tracker_phi2.max(phi2);
        tracker_step_min = tracker_step_min.min(0.1 / (1.0 + phi2));
        let xs: Vec<f64> = trace.x[k - 1].iter().copied().chain([trace.out[k - 1].optimizer]).collect();
        let xn: Vec<f64> = trace.x[k].iter().copied().chain([0.0]).collect();
        let phi2: f64 = basis(&xs).iter().zip(basis(&xn)).map(|(a, b)| (a - b).powi(2)).sum();
        state_phi2 = state_phi2.max(phi2);
        state_step_min = state_step_min.min(0.1 / (1.0 + phi2));
    }
    Ranges {
        error: max_abs(e),
        state: max_abs(trace.x.iter().flat_map(|x| x.iter())),
        command: max_abs(trace.out.iter().map(|o| &o.command)),
        tracker_critic: max_abs(trace.tracker_critic.iter().flatten()),
        state_critic: max_abs(trace.state_critic.iter().flatten()),
        tracker_gain: max_abs(trace.tracker_gain.iter().flatten()),
        tracker_td: max_abs(trace.out.iter().map(|o| &o.tracker_td)),
        state_td: max_abs(trace.out.iter().map(|o| &o.optimizer_td)),
        tracker_phi2,
        tracker_step_min,
        state_phi2,
        state_step_min,
    }
}

#[test]
fn measured_ranges_fit_i32f32_with_margin_and_not_i16f16() {
    let max64 = Fix64::MAX.to_f64();
    let ulp64 = Fix64::DELTA.to_f64();
    let max32 = Fix32::MAX.to_f64();
    let ulp32 = Fix32::DELTA.to_f64();
    println!("I32F32: max {max64:.3e}, ulp {ulp64:.3e}; I16F16: max {max32:.3e}, ulp {ulp32:.3e}");
    println!(
        "{:<16} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "run",
        "|e|deg",
        "|x|",
        "|U_T|",
        "|Omega_c|",
        "|Ups_c|",
        "|K|",
        "|td_E|",
        "|td_X|",
        "|phi_E|^2",
        "step_E",
        "|phi_X|^2",
        "step_X"
    );
    let mut widest_phi2 = 0.0f64;
    let mut all = Vec::new();
    for scenario in [ScenarioName::Nominal, ScenarioName::Uncertain] {
        for mode in [ModeName::Sta2, ModeName::Ota2] {
            let r = ranges(&run(mode, scenario, Precision::F64));
            println!(
                "{:<16} {:>8.2} {:>8.2} {:>8.2} {:>9.3} {:>9.3e} {:>8.3} {:>9.3e} {:>9.3e} {:>9.3e} {:>9.3e} {:>9.3e} {:>9.3e}",
                format!("{} {}", scenario.label(), mode.label()),
                r.error,
                r.state,
                r.command,
                r.tracker_critic,
                r.state_critic,
                r.tracker_gain,
                r.tracker_td,
                r.state_td,
                r.tracker_phi2,
                r.tracker_step_min,
                r.state_phi2,
                r.state_step_min
            );
            // I32F32 holds every quantity with at least a factor 100 of head room, and resolves the
            // smallest normalised step to better than 1%.
            for v in [r.error, r.state, r.command, r.tracker_critic, r.state_critic, r.tracker_td, r.state_td]
            {
                assert!(v * 100.0 < max64, "{v} too close to I32F32's range");
            }
            assert!(r.tracker_phi2 * 100.0 < max64 && r.state_phi2 * 100.0 < max64);
            assert!(r.tracker_step_min > 100.0 * ulp64, "step {} vs ulp {ulp64}", r.tracker_step_min);
            // I16F16's ulp (1.5e-5) is above the smallest normalised step of every run (measured
            // 3.3e-6 nominal, 6.8e-8 uncertain): it would round those steps to zero.
            assert!(r.tracker_step_min < ulp32, "step {} vs I16F16 ulp {ulp32}", r.tracker_step_min);
            widest_phi2 = widest_phi2.max(r.tracker_phi2);
            all.push(r);
        }
    }
    // The extremes over the four runs that docs/BENCHMARKS.md quotes (section 6), each within a
    // factor of 2 either way: |e| 61 deg, |U_T| 95, |Omega_c| 2.0, |Upsilon_c| 5.0e3, TD errors
    // 2.1e3, |phi_E|^2 1.5e6, the smallest normalised step 6.8e-8.
    let largest = |f: fn(&Ranges) -> f64| all.iter().map(f).fold(0.0, f64::max);
    let smallest_step = all.iter().map(|r| r.tracker_step_min).fold(f64::INFINITY, f64::min);
    for (name, value, quoted) in [
        ("|e| (deg)", largest(|r| r.error), 61.0),
        ("|U_T|", largest(|r| r.command), 95.0),
        ("|Omega_c|", largest(|r| r.tracker_critic), 2.0),
        ("|Upsilon_c|", largest(|r| r.state_critic), 5.0e3),
        ("|td|", largest(|r| r.tracker_td.max(r.state_td)), 2.1e3),
        ("|phi_E|^2", largest(|r| r.tracker_phi2), 1.5e6),
        ("smallest step", smallest_step, 6.8e-8),
    ] {
        assert!(
            (quoted / 2.0..=quoted * 2.0).contains(&value),
            "{name}: {value:.3e}, docs quote {quoted:.1e}"
        );
    }
    // And it cannot hold |phi|^2 of the transient: 1.46e6 on the uncertain scenario (3.06e4 on
    // the nominal one), beyond I16F16's 3.3e4.
    assert!(widest_phi2 > max32, "largest |phi_E|^2 {widest_phi2} fits I16F16 ({max32})");
}

#[test]
fn the_exact_state_q_function_at_1_ms_fits_i32f32_but_not_i16f16() {
    // The exact Q-function of the optimizer's cost 1/2 (x^T Q x + u^T R u) on the paper's model at
    // Ts = 1 ms: H* = [[Q + A^T P A, A^T P B], [B^T P A, R + B^T P B]], P from the DARE (discount
    // 1 - Ts / 10 s, as the LQT; undiscounted the wing's pure yaw integrator gives no finite P).
    let (a, b) = host_sim::plant::paper_matrices();
    let ad = DMatrix::from_fn(5, 5, |i, j| a[(i, j)]);
    let bd = DMatrix::from_fn(5, 1, |i, _| b[i]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.0625, 25.0, 25.0, 100.0, 100.0]));
    let r = DMatrix::from_element(1, 1, 907.0);
    let gamma = host_sim::baselines::lqt::discount(flexwing::TS_PAPER);
    let p = host_sim::linalg::dare(&ad, &bd, &q, &r, gamma).expect("DARE");
    let h_xx = &q + ad.transpose() * &p * &ad * gamma;
    let h_xu = ad.transpose() * &p * &bd * gamma;
    let h_uu = &r + bd.transpose() * &p * &bd * gamma;
    let h = SMatrix::<f64, 6, 6>::from_fn(|i, j| match (i < 5, j < 5) {
        (true, true) => h_xx[(i, j)],
        (true, false) => h_xu[(i, 0)],
        (false, true) => h_xu[(j, 0)],
        (false, false) => h_uu[(0, 0)],
    });
    let largest = h.abs().max();
    let x0 = host_sim::plant::paper_initial_state();
    let z = SMatrix::<f64, 6, 1>::from_fn(|i, _| if i < 5 { x0[i] } else { 0.0 });
    let value = 0.5 * (z.transpose() * h * z)[(0, 0)];
    // The Algorithm 2 regressor at x0 for one step of the open-loop plant.
    let x1 = ad.clone() * DMatrix::from_fn(5, 1, |i, _| x0[i]);
    let zn: Vec<f64> = (0..5).map(|i| x1[i]).chain([0.0]).collect();
    let zv: Vec<f64> = z.iter().copied().collect();
    let phi2: f64 = basis(&zv).iter().zip(basis(&zn)).map(|(a, b)| (a - b).powi(2)).sum();
    let weighted: f64 = {
        let w: Vec<f64> = (0..6).flat_map(|i| (i..6).map(move |j| (i, j))).map(|(i, j)| h[(i, j)]).collect();
        let phi: Vec<f64> = basis(&zv).iter().zip(basis(&zn)).map(|(a, b)| a - b).collect();
        w.iter().zip(&phi).map(|(w, p)| (w * p).abs()).sum()
    };
    let max64 = Fix64::MAX.to_f64();
    println!(
        "exact Q-function at Ts = 1 ms: largest entry {largest:.3e}, H*_uu {:.3e}; 1/2 z0^T H* z0 = {value:.3e} \
         (I32F32 max {max64:.3e}); |phi|^2 at x0 {phi2:.3e}; sum |w_i phi_i| {weighted:.3e}",
        h[(5, 5)]
    );
    // Measured 2.9e5 (docs/REPRODUCTION.md, docs/BENCHMARKS.md), held within a factor of 2.
    assert!((1.45e5..5.8e5).contains(&largest), "the exact critic's largest entry {largest:.3e}");
    assert!(value < max64);

    // Magnitudes: H*'s entries (2.9e5) and the largest single term of its value at x0,
    // |H_ij z_i z_j| = 1.2e6 (v_l = 40 m/s), fit I32F32 with a head room of 1756; the entries do not
    // fit I16F16 (range 32768), whose configuration is refused.
    let largest_term = (0..6)
        .flat_map(|i| (0..6).map(move |j| (i, j)))
        .map(|(i, j)| (h[(i, j)] * z[i] * z[j]).abs())
        .fold(0.0f64, f64::max);
    println!("largest term |H*_ij z_i z_j| at x0: {largest_term:.3e}, head room {:.1}", max64 / largest_term);
    assert!(largest > Fix32::MAX.to_f64() && largest * 100.0 < max64);
    assert!(largest_term * 1000.0 < max64, "head room above 1000");
    assert!((0.6e6..2.4e6).contains(&largest_term), "largest term {largest_term:.3e}, quoted 1.2e6");
    assert!(WingController::<Fix32>::try_new(config_with(h).cast::<Fix32>()).is_err());
}

fn config_with(h: SMatrix<f64, 6, 6>) -> presets::WingConfig<f64> {
    let mut config = presets::wing_robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
    config.optimizer.initial_critic = h;
    config
}

#[test]
fn an_rls_state_critic_overflows_i32f32_while_the_rls_tracker_fits() {
    // The rls preset with the state covariance scaled into I32F32's range (P_0 = 1e8 I instead of
    // 1e10, trace bound 2e9): phi^T P phi reaches 1e8 |phi|^2, so the RLS update overflows.
    let mut config = presets::wing_rls::<f64>(Mode::TrackerAndOptimizer);
    config.optimizer.learning.critic.initial_covariance = 1e8;
    config.optimizer.learning.critic.max_covariance_trace = 2e9;
    let count =
        |trace: &Trace, flag: Status| trace.out.iter().filter(|o| o.status & flag.bits() != 0).count();
    for mode in [Mode::TrackerOnly, Mode::TrackerAndOptimizer] {
        let config = adaptrack::ControllerConfig { mode, ..config };
        let name = if mode == Mode::TrackerOnly { ModeName::Sta2 } else { ModeName::Ota2 };
        let spec = RunSpec { preset: PresetName::Rls, ..RunSpec::new(name, ScenarioName::Nominal) };
        let mut c64 = presets::WingRlsController::<f64>::try_new(config).unwrap();
        let t64 = simulate_with(&spec, &mut c64, Record::METRICS).unwrap();
        let mut cfx = presets::WingRlsController::<Fix64>::try_new(config.cast::<Fix64>()).unwrap();
        let tfx = simulate_with(&spec, &mut cfx, Record::METRICS).unwrap();
        let s64 = summarize(&t64, name, ScenarioName::Nominal, PresetName::Rls, Precision::F64, 0);
        let sfx = summarize(&tfx, name, ScenarioName::Nominal, PresetName::Rls, Precision::I32F32, 0);
        let (sat, refused, reset) = (
            count(&tfx, Status::FIXED_NAR),
            count(&tfx, Status::OPTIMIZER_CRITIC_REJECTED),
            count(&tfx, Status::OPTIMIZER_COVARIANCE_RESET),
        );
        println!(
            "rls {} (state P_0 = 1e8): RMS f64 {:.4} i32f32 {:.4}; optimizer gain f64 {:?} i32f32 {:?}; \
             i32f32: {sat} ticks saturated, {refused} state-critic updates refused, {reset} covariance resets",
            name.label(),
            s64.rms_error_deg,
            sfx.rms_error_deg,
            s64.optimizer_gains,
            sfx.optimizer_gains
        );
        if mode == Mode::TrackerOnly {
            assert_eq!(sat, 0, "the RLS tracker fits I32F32");
            assert!((sfx.rms_error_deg - s64.rms_error_deg).abs() < 1e-3 * s64.rms_error_deg);
        } else {
            assert!(sat > 1000, "the RLS state critic overflows I32F32 on about one tick in five");
        }
    }
}

#[test]
fn the_rls_presets_state_covariance_does_not_fit_i32f32() {
    // P_0 = 1e10 I saturates to 2.1e9 and its trace bound (1e16) too, so the configuration is
    // refused rather than run with a wrong covariance.
    let config = presets::wing_rls::<f64>(Mode::TrackerAndOptimizer).cast::<Fix64>();
    assert_eq!(
        config.validate(),
        Err(ConfigError::OutOfRange("optimizer.learning.critic.max_covariance_trace"))
    );
    assert!(
        presets::wing_rls::<f64>(Mode::TrackerAndOptimizer).optimizer.learning.critic.initial_covariance
            > Fix64::MAX.to_f64()
    );
}
