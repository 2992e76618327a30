//! The learner's tests: the exact update of one tick by hand, convergence to the DARE gain on
//! small plants, the supervisor's revert in a closed loop, faults and snapshots.

use super::*;
use nalgebra::{SMatrix, SVector};

type Lag = crate::learner_type!(f64, 1, 1, 0);

/// The discounted LQT gain of `x+ = a x + b u`, `y = x`, constant reference (`r+ = r`), stage
/// cost `S (r - x)^2 + M u^2`, over `s = [x; r]`, by iterating the Riccati equation.
fn lag_lqt_gain(a: f64, b: f64, s: f64, m: f64, gamma: f64) -> [f64; 2] {
    let t = SMatrix::<f64, 2, 2>::new(a, 0.0, 0.0, 1.0);
    let b1 = SMatrix::<f64, 2, 1>::new(b, 0.0);
    let q = SMatrix::<f64, 2, 2>::new(s, -s, -s, s);
    let mut p = q;
    for _ in 0..200_000 {
        let g = m + gamma * (b1.transpose() * p * b1)[(0, 0)];
        let k = -(gamma * b1.transpose() * p * t) / g;
        let next = q + gamma * t.transpose() * p * t
            - gamma * gamma * t.transpose() * p * b1 * b1.transpose() * p * t / g;
        if (next - p).abs().max() < 1e-13 {
            return [k[(0, 0)], k[(0, 1)]];
        }
        p = next;
    }
    panic!("the Riccati iteration did not converge");
}

fn lag_config(ts: f64) -> LearnerConfig<f64, 1, 1, 0> {
    LearnerConfig::<f64, 1, 1, 0>::builder(ts, 0).weights(1.0, 0.05).window(2.0).horizon(5.0).build().unwrap()
}

/// Levels that change every `hold` seconds (a seeded sequence in [-1, 1]).
fn level(k: usize, ts: f64, hold: f64) -> f64 {
    let segment = (k as f64 * ts / hold) as u32;
    let h = segment.wrapping_mul(2_654_435_761).rotate_left(7) ^ 0x9E37_79B9;
    (h % 2001) as f64 / 1000.0 - 1.0
}

#[test]
fn the_first_tick_learns_nothing_and_the_second_rotates_the_hand_computed_row() {
    let config = lag_config(0.01);
    let mut learner = Lag::try_new(config).unwrap();
    let r0 = learner.tick(&SVector::<f64, 1>::new(0.5), 1.0);
    assert!(r0.status.contains(Status::LEARNING_SKIPPED));
    assert_eq!(learner.evaluator.rows(), 0);
    // Tick 0: s_0 = [0.5 / 1, 1 / 1] (scales 1), u_0 = the probing noise alone (zero gain);
    // cost_0 = (S e^2 + M u^2) / (S r_scale^2) with e = 0.5.
    let u0 = r0.command;
    assert!(u0.abs() <= 0.2 && u0 != 0.0);
    let z0 = SVector::<f64, 3>::new(0.5, 1.0, u0);
    let cost0 = (0.25 + 0.05 * u0 * u0) / 1.0;
    assert!((learner.last_cost - cost0).abs() < 1e-15);
    // Tick 1: z'_1 = [s_1; K s_1] with K = 0, so phi = basis(z_0) - gamma basis([0.4, 1, 0]),
    // with the discount at its start: from the zero gain the horizon starts at a quarter of the
    // 2 s window, 0.5 s.
    let r1 = learner.tick(&SVector::<f64, 1>::new(0.4), 1.0);
    assert!(!r1.status.contains(Status::LEARNING_SKIPPED));
    assert_eq!(config.horizon_start, 0.5);
    let gamma = 1.0 - 0.01 / 0.5;
    let z1 = SVector::<f64, 3>::new(0.4, 1.0, 0.0);
    // The learner's order: (0,0), (0,1), (1,1), (0,2), (1,2), (2,2).
    let basis = |z: &SVector<f64, 3>| {
        SVector::<f64, 6>::from([
            z[0] * z[0],
            2.0 * z[0] * z[1],
            z[1] * z[1],
            2.0 * z[0] * z[2],
            2.0 * z[1] * z[2],
            z[2] * z[2],
        ])
    };
    let phi = basis(&z0) - basis(&z1) * gamma;
    let mut want = QrEvaluator::<f64, 6>::new(config.prior);
    want.add_row(&phi, cost0, true, false, config.prior);
    // The learner forms the same row from z - z' (no cancellation): equal to rounding.
    let (got, expected) = (learner.evaluator.solve(), want.solve());
    assert!((got - expected).abs().max() <= 1e-9 * expected.abs().max(), "{got} vs {expected}");
    assert_eq!(learner.evaluator.rows(), 1);
    // Its TD error: one row and six unknowns are fitted exactly (up to the prior).
    assert!(r1.td_error.abs() < 1e-6 * cost0, "{}", r1.td_error);
}

fn converge_on_lag(a_cont: f64, b_cont: f64, ts: f64, seconds: f64) -> ([f64; 2], [f64; 2], u32) {
    let config = lag_config(ts);
    let mut learner = Lag::try_new(config).unwrap();
    let a = (a_cont * ts).exp();
    let b = b_cont * (a - 1.0) / a_cont;
    let mut x = 0.0;
    let mut adopted = 0;
    let steps = (seconds / ts) as usize;
    for k in 0..steps {
        let report = learner.tick(&SVector::<f64, 1>::new(x), level(k, ts, 0.7));
        adopted += u32::from(report.status.contains(Status::GAIN_ADOPTED));
        x = a * x + b * report.command;
    }
    let gain = learner.gain();
    let want = lag_lqt_gain(a, b, 1.0, 0.05, config.discount());
    ([gain.state[0], gain.reference[0]], want, adopted)
}

fn relative_error(got: [f64; 2], want: [f64; 2]) -> f64 {
    let d = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
    d / (want[0].powi(2) + want[1].powi(2)).sqrt()
}

#[test]
fn converges_to_the_discounted_lqt_gain_of_a_stable_lag() {
    // x' = -2 x + 3 u at 10 ms, from a zero gain.
    let (got, want, adopted) = converge_on_lag(-2.0, 3.0, 0.01, 40.0);
    let err = relative_error(got, want);
    // Exact data: measured 1e-14.
    assert!(err < 1e-9, "learned {got:?}, DARE {want:?}, relative error {err:.2e}");
    assert!(adopted >= 5, "adopted {adopted}");
}

#[test]
fn converges_on_a_marginally_stable_integrator_at_another_sample_time() {
    // x' = 0.5 u (an integrator) at 2 ms: the same settings in seconds.
    let (got, want, _) = converge_on_lag(-1e-9, 0.5, 0.002, 40.0);
    let err = relative_error(got, want);
    // Measured 1.0e-9: its gain settles (two successive gains within the convergence
    // tolerance) one policy-iteration step earlier since the window grows with the annealed
    // horizon (3e-14 before).
    assert!(err < 2e-9, "learned {got:?}, DARE {want:?}, relative error {err:.2e}");
}

#[test]
fn the_supervisor_reverts_a_gain_that_does_worse() {
    let config = lag_config(0.01);
    let mut learner = Lag::try_new(config).unwrap();
    let (a, b) = ((-0.02f64).exp(), 1.5 * (1.0 - (-0.02f64).exp()));
    let mut x = 0.0;
    let mut k = 0usize;
    let mut run = |learner: &mut Lag, ticks: usize| {
        let mut status = Status::NONE;
        for _ in 0..ticks {
            let report = learner.tick(&SVector::<f64, 1>::new(x), level(k, 0.01, 0.7));
            status |= report.status;
            x = a * x + b * report.command;
            k += 1;
        }
        status
    };
    run(&mut learner, 3000);
    let good = learner.good_gain();
    assert!(learner.engaged());
    // Put a poor gain on trial (it ignores the reference and pushes the state away), as a
    // window's candidate would be.
    let window = learner.window_length as usize;
    let pending = window - learner.window_tick as usize;
    run(&mut learner, pending); // the current window's end
    let good_now = *learner.supervisor.gain();
    learner.supervisor.in_force = SMatrix::<f64, 1, 2>::new(3.0, 0.0);
    learner.supervisor.on_trial = true;
    learner.supervisor.good = good_now;
    let mut reverted_after = None;
    for tick in 0..window {
        if run(&mut learner, 1).contains(Status::GAIN_REVERTED) {
            reverted_after = Some(tick);
            assert_eq!(*learner.supervisor.gain(), good_now);
            break;
        }
    }
    // The destabilising gain spends its window's budget long before the window ends.
    let reverted_after = reverted_after.expect("the poor gain was not reverted");
    assert!(reverted_after < window / 2, "reverted after {reverted_after} ticks");
    // The good gain before the trial is still the good one (what a snapshot would persist).
    assert_eq!(*learner.supervisor.good_gain(), good_now);
    assert!(good.is_finite());
}

#[test]
fn bad_input_holds_then_goes_neutral_and_learns_nothing_from_it() {
    let mut config = lag_config(0.01);
    config.safety.hold_ticks = 2;
    config.safety.neutral_command = SVector::<f64, 1>::new(0.25);
    let mut learner = Lag::try_new(config).unwrap();
    let mut x = 0.0;
    let mut last = 0.0;
    for k in 0..500 {
        let r = learner.tick(&SVector::<f64, 1>::new(x), level(k, 0.01, 0.7));
        last = r.command;
        x = 0.98 * x + 0.03 * last;
    }
    let rows = learner.evaluator.rows();
    let supervisor = learner.supervisor;
    for k in 0..4 {
        let r = learner.tick(&SVector::<f64, 1>::new(f64::NAN), 0.3);
        assert!(r.status.contains(Status::MEASUREMENT_FAULT | Status::LEARNING_SKIPPED));
        let want = if k < 2 { last } else { 0.25 };
        assert_eq!(r.command, want, "tick {k}");
        assert!(r.status.contains(if k < 2 { Status::HOLDING } else { Status::NEUTRAL }));
    }
    let r = learner.tick(&SVector::<f64, 1>::new(x), f64::INFINITY);
    assert!(r.status.contains(Status::REFERENCE_FAULT));
    assert_eq!(learner.evaluator.rows(), rows);
    assert_eq!(learner.supervisor.gain(), supervisor.gain());
    // The first good sample learns nothing (its predecessor was bad), the second does.
    let r = learner.tick(&SVector::<f64, 1>::new(x), 0.3);
    assert!(r.status.contains(Status::LEARNING_SKIPPED) && !r.status.is_fault());
    learner.tick(&SVector::<f64, 1>::new(x), 0.3);
    assert_eq!(learner.evaluator.rows(), rows + 1);
}

#[test]
fn saturation_freezes_learning_and_an_integral_that_cannot_unwind() {
    type WithIntegral = crate::learner_type!(f64, 1, 1, 1);
    let config = LearnerConfig::<f64, 1, 1, 1>::builder(0.01, 0)
        .weights(1.0, 0.05)
        .command_limits(-0.1, 0.1)
        .initial_gain(PolicyGain {
            state: SMatrix::<f64, 1, 1>::new(-5.0),
            reference: SMatrix::<f64, 1, 1>::new(5.0),
            integral: SMatrix::<f64, 1, 1>::new(0.0),
        })
        .build()
        .unwrap();
    // Without limits the integral moves: e = 1 for two ticks of 10 ms.
    let mut free_config = config;
    free_config.actuator.limits = None;
    let mut free = WithIntegral::try_new(free_config).unwrap();
    free.tick(&SVector::<f64, 1>::new(0.0), 1.0);
    free.tick(&SVector::<f64, 1>::new(0.0), 1.0);
    assert!((free.integral() - 0.02).abs() < 1e-15, "{}", free.integral());
    // With them, both ticks saturate (5 x (1 - 0) > 0.1) and the integral stays at zero.
    let mut learner = WithIntegral::try_new(config).unwrap();
    learner.tick(&SVector::<f64, 1>::new(0.0), 1.0);
    let r = learner.tick(&SVector::<f64, 1>::new(0.0), 1.0);
    assert!(r.status.contains(Status::SATURATED));
    assert_eq!(r.command, 0.1);
    assert_eq!(learner.integral(), 0.0);
    let r = learner.tick(&SVector::<f64, 1>::new(0.0), 1.0);
    assert!(r.status.contains(Status::LEARNING_SKIPPED));
    assert_eq!(learner.evaluator.rows(), 0);
}

#[test]
fn snapshot_round_trip_and_every_bit_flip_is_refused() {
    let config = lag_config(0.01);
    let mut learner = Lag::try_new(config).unwrap();
    let mut x = 0.0;
    for k in 0..3000 {
        let r = learner.tick(&SVector::<f64, 1>::new(x), level(k, 0.01, 0.7));
        x = 0.98 * x + 0.03 * r.command;
    }
    let mut image = [0u8; Lag::SNAPSHOT_LEN];
    learner.snapshot(&mut image).unwrap();
    let mut restored = Lag::try_new(config).unwrap();
    restored.restore(&image).unwrap();
    assert_eq!(restored.gain(), learner.gain());
    assert_eq!(restored.good_gain(), learner.good_gain());
    assert_eq!(restored.engaged(), learner.engaged());
    assert_eq!(restored.probing_amplitude(), learner.probing_amplitude());
    let fresh = Lag::try_new(config).unwrap();
    for bit in 0..image.len() * 8 {
        let mut bad = image;
        bad[bit / 8] ^= 1 << (bit % 8);
        let mut target = fresh;
        assert!(target.restore(&bad).is_err(), "bit {bit}");
        assert_eq!(target.gain(), fresh.gain());
    }
    // Another configuration's image is refused.
    let other = LearnerConfig::<f64, 1, 1, 0>::builder(0.01, 0).weights(2.0, 0.05).build().unwrap();
    let mut target = Lag::try_new(other).unwrap();
    assert_eq!(target.restore(&image), Err(crate::SnapshotError::ConfigurationMismatch));
}

#[test]
fn builder_validation_names_the_field() {
    let b = || LearnerConfig::<f64, 2, 1, 0>::builder(0.01, 0);
    assert_eq!(
        LearnerConfig::<f64, 2, 1, 0>::builder(0.0, 0).build(),
        Err(ConfigError::NotPositive("sample_time"))
    );
    assert_eq!(
        LearnerConfig::<f64, 2, 1, 0>::builder(0.01, 2).build(),
        Err(ConfigError::OutOfRange("tracked_state"))
    );
    assert_eq!(b().state_scales([1.0, f64::NAN]).build(), Err(ConfigError::NonFinite("state_scale")));
    assert_eq!(b().weights(1.0, 0.0).build(), Err(ConfigError::NotPositive("command_weight")));
    assert_eq!(b().horizon(0.005).build(), Err(ConfigError::OutOfRange("horizon (must exceed sample_time)")));
    assert!(matches!(b().window(0.1).build(), Err(ConfigError::OutOfRange(f)) if f.starts_with("window")));
    let start_error =
        Err(ConfigError::OutOfRange("horizon_start (must exceed sample_time, at most horizon)"));
    assert_eq!(b().horizon(5.0).horizon_start(6.0).build(), start_error);
    assert_eq!(b().horizon_start(0.01).build(), start_error);
    assert_eq!(b().command_limits(1.0, -1.0).build(), Err(ConfigError::InvalidRange("actuator.limits")));
    assert_eq!(
        b().probing(0.1, 0.2, 1).build(),
        Err(ConfigError::InvalidRange("probing.floor (above probing.amplitude)"))
    );
    let mut bad = b().build().unwrap();
    bad.supervisor.settle_windows = 0;
    assert_eq!(bad.validate(), Err(ConfigError::NotPositive("supervisor.settle_windows")));
    bad.supervisor.settle_windows = 2;
    bad.supervisor.leave_factor = 1.0;
    assert_eq!(bad.validate(), Err(ConfigError::OutOfRange("supervisor.leave_factor (must exceed 1)")));
    bad.supervisor.leave_factor = 3.0;
    bad.probing.settled_floor = bad.probing.floor * 2.0;
    assert_eq!(bad.validate(), Err(ConfigError::InvalidRange("probing.settled_floor (above probing.floor)")));
    bad.probing.settled_floor = 0.0;
    // The square roots of the rotations are exact for normal arguments, the prior the least.
    bad.prior = 1e-38;
    assert_eq!(bad.validate(), Err(ConfigError::OutOfRange("prior (at least 1e-37)")));
    bad.prior = 1e-37;
    assert_eq!(bad.validate(), Ok(()));
    bad.probing.behind_fallback = bad.probing.amplitude * 2.0;
    assert_eq!(
        bad.validate(),
        Err(ConfigError::InvalidRange("probing.behind_fallback (above probing.amplitude)"))
    );
    // The builder's defaults: settle after 2 converged windows, release at 3 x, no probing once
    // settled, half the floor behind a fallback.
    let d = b().build().unwrap();
    assert_eq!((d.supervisor.settle_windows, d.supervisor.leave_factor), (2, 3.0));
    assert_eq!((d.probing.settled_floor, d.probing.behind_fallback), (0.0, d.probing.floor * 0.5));
    let ok = b().command_limits(-2.0, 4.0).build().unwrap();
    assert_eq!(ok.safety.neutral_command[0], 1.0);
    let mut outside = ok;
    outside.safety.neutral_command[0] = 5.0;
    assert_eq!(outside.validate(), Err(ConfigError::NeutralOutsideLimits("safety.neutral_command")));
    assert_eq!(ok.window_ticks(), 200);
    assert!((ok.discount() - 0.999).abs() < 1e-15);
}

#[test]
fn the_discount_anneals_by_halving_one_minus_gamma_after_each_adopted_gain() {
    // Ts = 10 ms, horizon 5 s from 0.5 s: 1 - gamma = 0.02, 0.01, 0.005, 0.0025, then 0.002.
    // The window (2 s, 200 ticks) grows with the horizon: 50 ticks (the start horizon's 0.5 s,
    // above 4 P = 24), then 100, then 200 from the horizon of 2 s on.
    let ts = 0.01;
    let config = lag_config(ts);
    let mut learner = Lag::try_new(config).unwrap();
    let (a, b) = ((-ts).exp(), 1.0 - (-ts).exp());
    let mut x = 0.0;
    let mut seen = vec![(learner.forgetting, learner.window_length)];
    let mut ends = vec![];
    let mut adopted = 0;
    for k in 0..(40.0 / ts) as usize {
        let report = learner.tick(&SVector::<f64, 1>::new(x), level(k, ts, 0.7));
        x = a * x + b * report.command;
        if report.status.contains(Status::GAIN_ADOPTED) {
            adopted += 1;
            seen.push((learner.forgetting, learner.window_length));
            ends.push(k);
        }
    }
    assert!(adopted >= 5, "adopted {adopted}");
    let want = [(0.02, 50), (0.01, 100), (0.005, 200), (0.0025, 200), (0.002, 200), (0.002, 200)];
    for (got, want) in seen.iter().zip(want) {
        assert!((got.0 - want.0).abs() < 1e-15 && got.1 == want.1, "{seen:?}");
    }
    // The first windows end after 50 and 100 more ticks (the tick of a window's end is its last).
    assert_eq!(ends.get(..2), Some(&[49, 149][..]), "{ends:?}");
    // A snapshot taken mid-annealing restores the window of its horizon.
    let mut fresh = Lag::try_new(config).unwrap();
    let mut young = Lag::try_new(config).unwrap();
    young.forgetting = 0.01;
    let mut image = [0u8; Lag::SNAPSHOT_LEN];
    young.snapshot(&mut image).unwrap();
    fresh.restore(&image).unwrap();
    assert_eq!((fresh.forgetting, fresh.window_length), (0.01, 100));
    // Behind a fallback controller the windows are full from the start.
    assert_eq!(Lag::try_new_behind_fallback(config).unwrap().window_length, 200);
    // With 4 P above the start horizon's ticks (P = 15: 60 > 50) the window starts at 60 and
    // doubles: 120 after one halving, then the full 200; a restore replays the same doublings.
    type Wide = crate::learner_type!(f64, 2, 1, 1);
    let wide_config = LearnerConfig::<f64, 2, 1, 1>::builder(ts, 0).window(2.0).horizon(5.0).build().unwrap();
    let mut wide = Wide::try_new(wide_config).unwrap();
    assert_eq!(wide.window_length, 60);
    let mut young = Wide::try_new(wide_config).unwrap();
    young.forgetting = 0.01;
    let mut image = [0u8; Wide::SNAPSHOT_LEN];
    young.snapshot(&mut image).unwrap();
    wide.restore(&image).unwrap();
    assert_eq!(wide.window_length, 120);
    young.forgetting = 0.005;
    young.snapshot(&mut image).unwrap();
    wide.restore(&image).unwrap();
    assert_eq!(wide.window_length, 200);
    // With an initial gain the builder does not anneal (the horizon starts at its target).
    let warm = LearnerConfig::<f64, 1, 1, 0>::builder(ts, 0)
        .horizon(5.0)
        .initial_gain(PolicyGain {
            state: [-0.5].into(),
            reference: [0.5].into(),
            integral: Default::default(),
        })
        .build()
        .unwrap();
    assert_eq!(warm.horizon_start, 5.0);
    let warm = Lag::try_new(warm).unwrap();
    assert_eq!((warm.forgetting, warm.window_length), (ts / 5.0, 200));
}

#[test]
fn anti_windup_lets_the_integral_unwind_but_not_wind_further() {
    // u = 10 xi, limits [-1, 1], no probing: xi grows by Ts e = 0.01 a tick while the request is
    // inside the limits, freezes once it is clipped and the error would push it further out,
    // and moves again (down) as soon as the error changes sign.
    let config = LearnerConfig::<f64, 1, 1, 1>::builder(0.01, 0)
        .command_limits(-1.0, 1.0)
        .probing(0.0, 0.0, 1)
        .initial_gain(PolicyGain { state: [0.0].into(), reference: [0.0].into(), integral: [10.0].into() })
        .build()
        .unwrap();
    let mut learner = <crate::learner_type!(f64, 1, 1, 1)>::try_new(config).unwrap();
    let x = |v: f64| SVector::<f64, 1>::new(v);
    for k in 0..12 {
        let report = learner.tick(&x(0.0), 1.0);
        let xi = 0.01 * (k as f64 + 1.0);
        let want = if k < 11 { xi.min(0.11) } else { 0.11 };
        assert!((learner.integral() - want).abs() < 1e-12, "tick {k}: {} vs {want}", learner.integral());
        // The request 10 xi_k is clipped from tick 11 on (xi_11 = 0.11).
        assert_eq!(report.status.contains(Status::SATURATED), k >= 11, "tick {k}");
    }
    // Still clipped, the error now negative: the integral unwinds by 0.01 a tick.
    learner.tick(&x(2.0), 1.0);
    assert!((learner.integral() - 0.10).abs() < 1e-12, "{}", learner.integral());
}

#[test]
fn a_settled_learner_stops_probing_and_a_changed_plant_releases_it() {
    // The lag of `lag_config`, a square wave of +-0.5 and period 1.4 s (every window costs about
    // the same: random levels, whose windows' costs differ by more than the leave factor, release
    // the gain now and then, and it settles again): the gain settles, no gain is adopted after it
    // and the probing decays far below its floor; then the actuator reverses (b -> -b) and the
    // first window's cost releases the gain, with the probing back at its floor. (A tenth of b
    // does not: the held gain's window cost, dominated by the steps, stays below 3 x the settled
    // cost; a change the cost does not show is not detected.)
    let ts = 0.01;
    let config = lag_config(ts);
    let mut learner = Lag::try_new(config).unwrap();
    let (a, mut b) = ((-ts).exp(), 1.0 - (-ts).exp());
    let mut x = 0.0;
    let (mut settled_at, mut left_at, mut adopted_while_settled) = (None, None, 0);
    for k in 0..(80.0 / ts) as usize {
        if k == (50.0 / ts) as usize {
            assert!(learner.supervisor.settled());
            assert!(
                learner.probing_amplitude() < config.probing.floor * 1e-3,
                "{}",
                learner.probing_amplitude()
            );
            b = -b;
        }
        let reference = if (k / 70) % 2 == 0 { 0.5 } else { -0.5 };
        let report = learner.tick(&SVector::<f64, 1>::new(x), reference);
        x = a * x + b * report.command;
        let s = report.status;
        // After the window that settled it and before a release, nothing is adopted.
        let held = settled_at.is_some() && left_at.is_none();
        adopted_while_settled += usize::from(held && s.contains(Status::GAIN_ADOPTED));
        if s.contains(Status::GAIN_SETTLED) && settled_at.is_none() {
            settled_at = Some(k);
        }
        if s.contains(Status::SETTLE_LEFT) && left_at.is_none() {
            left_at = Some(k);
            assert!(learner.probing_amplitude() >= config.probing.floor);
            assert!(!learner.supervisor.settled());
        }
    }
    let settled_at = settled_at.expect("never settled");
    assert!(settled_at as f64 * ts <= 40.0, "settled at {} s", settled_at as f64 * ts);
    assert_eq!(adopted_while_settled, 0);
    let left_at = left_at.expect("the changed plant did not release the gain");
    assert!(
        (left_at as f64 * ts) > 50.0 && (left_at as f64 * ts) <= 54.0,
        "left at {} s",
        left_at as f64 * ts
    );
}

/// A seeded standard normal sample (Box-Muller on xorshift32), for measurement noise.
fn normal(rng: &mut u32) -> f64 {
    let mut uniform = || {
        *rng ^= *rng << 13;
        *rng ^= *rng >> 17;
        *rng ^= *rng << 5;
        (f64::from(*rng) + 1.0) / (f64::from(u32::MAX) + 2.0)
    };
    let (u, v) = (uniform(), uniform());
    (-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * v).cos()
}

/// The model learner in `T` on `x' = a x + b u` at `ts`, its measurement carrying white noise of
/// standard deviation `noise` (the state's scale is 1), from a zero gain: its final gain, the
/// DARE gain of the discount in force, and how many gains it adopted.
fn model_on_noisy_lag<T: Scalar>(
    a_cont: f64,
    b_cont: f64,
    ts: f64,
    noise: f64,
    seed: u32,
) -> ([f64; 2], [f64; 2], u32) {
    type ModelLag<T> = crate::model_learner_type!(T, 1, 1, 0);
    let config = lag_config(ts);
    let cast = LearnerConfig::<T, 1, 1, 0>::builder(T::from_f64(ts), 0)
        .weights(T::one(), T::from_f64(0.05))
        .window(T::from_f64(2.0))
        .horizon(T::from_f64(5.0))
        .build()
        .unwrap();
    let mut learner = ModelLag::<T>::try_new(cast).unwrap();
    let a = (a_cont * ts).exp();
    let b = b_cont / a_cont * (a - 1.0);
    let (mut x, mut rng, mut adopted) = (0.0f64, seed.max(1), 0);
    for k in 0..(40.0 / ts) as usize {
        let measured = x + noise * normal(&mut rng);
        let report =
            learner.tick(&SVector::<T, 1>::new(T::from_f64(measured)), T::from_f64(level(k, ts, 2.0)));
        adopted += u32::from(report.status.contains(Status::GAIN_ADOPTED));
        x = a * x + b * report.command.to_f64();
    }
    let gain = learner.gain();
    let want = lag_lqt_gain(a, b, 1.0, 0.05, config.discount());
    ([gain.state[0].to_f64(), gain.reference[0].to_f64()], want, adopted)
}

#[test]
fn the_model_learner_reaches_the_lqt_gain_through_noise_in_both_precisions() {
    // x' = -2 x + 3 u at 10 ms and x' = -0.5 x + u at 1 ms, white noise of 0, 0.1 % and 1 % of
    // the state's scale, three seeds. Measured (relative gain error, the largest over the seeds
    // and plants): exact data 1.7e-14 (f64) and 6.4e-7 (f32); 0.1 %: 3.9e-5; 1 %: 3.4e-4 (f64
    // and f32 agree to two digits); held to about twice that.
    for (a, b, ts) in [(-2.0, 3.0, 0.01), (-0.5, 1.0, 0.001)] {
        for (noise, bound64, bound32) in [(0.0, 4e-14, 1.5e-6), (1e-3, 8e-5, 8e-5), (1e-2, 7e-4, 7e-4)] {
            for seed in 1..=3 {
                let (got64, want, adopted) = model_on_noisy_lag::<f64>(a, b, ts, noise, seed);
                let (got32, _, _) = model_on_noisy_lag::<f32>(a, b, ts, noise, seed);
                let (e64, e32) = (relative_error(got64, want), relative_error(got32, want));
                println!(
                    "a {a} ts {ts} noise {noise} seed {seed}: f64 {e64:.2e} f32 {e32:.2e} adopted {adopted}"
                );
                assert!(e64 < bound64 && e32 < bound32, "{got64:?} {got32:?} vs {want:?}");
                assert!(adopted >= 3);
            }
        }
    }
}
