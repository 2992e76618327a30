//! The Q-learning LQT learner on the wing, closed loop: it converges to the model-based
//! augmented LQT gain, its frozen policy costs what the LQT costs, the combined mode stays
//! bounded, and a snapshot carries the learned gain into a second run.

use host_sim::qlqt_report::report;
use host_sim::registry::{build_policy, simulate};
use host_sim::run::{ChangedMatrix, PlantChange, RunSpec};
use host_sim::scenario::{ModeName, Precision, ScenarioName};
use host_sim::trace::{Record, simulate_with};

fn spec(mode: ModeName) -> RunSpec {
    RunSpec::new(mode, ScenarioName::Nominal)
}

#[test]
fn the_learner_alone_reaches_the_lqt_gain_within_ten_seconds() {
    let s = spec(ModeName::Qlqt);
    let trace = simulate(&s, Record::METRICS).unwrap();
    let q = report(&s, &trace).unwrap();
    // Measured: converged from 3.7 s (annealed from a 0.25 s horizon, the window growing with it
    // from 0.25 s), gain error 4e-5 (the gain settled at 6.7 s), frozen policy 1.00001 x the LQT's.
    let converged = q.converged_s.expect("never within 5 % of the LQT gain");
    assert!(converged <= 7.5, "converged at {converged} s");
    assert!(q.gain_error_rel.unwrap() < 1e-4, "{:?}", q.gain_error_rel);
    assert!(q.frozen_jtrk_ratio.unwrap() < 1.00003, "{:?}", q.frozen_jtrk_ratio);
    assert_eq!(q.reverted, 0);
}

#[test]
fn the_timing_firmwares_copy_of_the_lqt_gain_is_host_sims() {
    // firmware-timing starts its `qlqt` run at the model-based LQT gain (`QLQT_INITIAL_GAIN`,
    // copied to 4 decimals from `host-sim run --mode qlqt`): the copy must stay that gain.
    let s = spec(ModeName::Qlqt);
    let trace = simulate(&s, Record::METRICS).unwrap();
    let lqt = report(&s, &trace).unwrap().lqt_gain.expect("the nominal wing has an LQT gain");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware-template/rigs/timing/src/lib.rs");
    let source = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let copy: Vec<f64> = source
        .split_once("pub const QLQT_INITIAL_GAIN: [f64; 7] = [")
        .and_then(|(_, rest)| rest.split_once("];"))
        .unwrap_or_else(|| panic!("{path}: no `QLQT_INITIAL_GAIN` array"))
        .0
        .split(',')
        .map(|x| x.trim().parse().unwrap_or_else(|e| panic!("{path}: {x:?}: {e}")))
        .collect();
    assert_eq!(copy.len(), lqt.len());
    for (i, (c, h)) in copy.iter().zip(&lqt).enumerate() {
        // Four decimals: within half a unit of the last, 5e-5, and twice that.
        assert!((c - h).abs() <= 1e-4, "QLQT_INITIAL_GAIN[{i}] = {c}, host-sim's lqt_gain {h}");
    }
}

#[test]
fn the_combined_mode_hands_over_once_converged_and_stays_bounded() {
    let s = spec(ModeName::QlqtOta);
    let trace = simulate(&s, Record::METRICS).unwrap();
    assert!(host_sim::metrics::bounded(&trace));
    let q = report(&s, &trace).unwrap();
    // Measured: converged from 5.0 s (the tracker acts until then), gain error 3e-6.
    assert!(q.converged_s.unwrap() <= 8.0, "{:?}", q.converged_s);
    // Its tracking cost is the paper's tracker's within 0.15 % (measured +0.07 %: the probing
    // behind the tracker, at half the floor, until the handover; +0.24 % with the floor and no
    // settled state).
    let sta2 = simulate(&spec(ModeName::Sta2), Record::METRICS).unwrap();
    let ratio = host_sim::metrics::jtrk(&trace) / host_sim::metrics::jtrk(&sta2);
    assert!(ratio < 1.0015, "combined / STA2 jtrk = {ratio}");
}

#[test]
fn in_f32_the_learner_does_not_adopt_what_it_cannot_resolve() {
    // f32 cannot resolve the command's weights at this excitation (f64 measures about 2e-18 in
    // the first 0.25 s window and 1e-13 to 1e-11 in full 1 s windows; f32 reads rounding noise,
    // 1e-12 to 2e-11 in its windows here, below its threshold of 1e-6, and at 2, 5 and 10 ms
    // too): the learner keeps its initial gain rather than adopt garbage.
    let s = RunSpec { precision: Precision::F32, ..spec(ModeName::Qlqt) };
    let trace = simulate(&s, Record::METRICS).unwrap();
    assert!(host_sim::metrics::bounded(&trace));
    let adopted = trace.out.iter().filter(|o| o.status & adaptrack::Status::GAIN_ADOPTED.bits() != 0).count();
    assert_eq!(adopted, 0);
}

#[test]
fn a_second_run_restored_from_the_first_starts_at_the_learned_gain() {
    let s = spec(ModeName::Qlqt);
    let mut first = build_policy(&s).unwrap();
    simulate_with(&s, first.as_mut(), Record::METRICS).unwrap();
    let image = first.snapshot().unwrap();
    let second = RunSpec { restore: Some(image.clone()), ..spec(ModeName::Qlqt) };
    let trace = simulate(&second, Record::METRICS).unwrap();
    let q = report(&second, &trace).unwrap();
    assert_eq!(q.converged_s, Some(0.0), "the restored gain is within 5 % from the first tick");
    // A corrupted image is refused with an error, not used.
    let mut bad = image;
    bad[30] ^= 4;
    let broken = RunSpec { restore: Some(bad), ..spec(ModeName::Qlqt) };
    assert!(build_policy(&broken).is_err());
}

#[test]
fn where_its_model_does_not_fit_the_learner_proposes_no_gain() {
    // The uncertain scenario: A and B perturbed every tick, two damped sinusoids (not a reference
    // of order 2): every window's misfit is above the 1e-6 allowed (1e-5 to 1e-2 when measured
    // once), so the learner keeps its (zero) gain and stays bounded instead of adopting what it
    // cannot explain.
    for seed in 0..3 {
        let s = RunSpec { seed, ..RunSpec::new(ModeName::Qlqt, ScenarioName::Uncertain) };
        let trace = simulate(&s, Record::METRICS).unwrap();
        assert!(host_sim::metrics::bounded(&trace), "seed {seed}");
        let count = |f: adaptrack::Status| trace.out.iter().filter(|o| o.status & f.bits() != 0).count();
        assert_eq!(count(adaptrack::Status::GAIN_ADOPTED), 0, "seed {seed}");
        assert!(count(adaptrack::Status::GAIN_REFUSED) >= 5, "seed {seed}");
    }
}

#[test]
fn with_a_reference_of_another_order_the_learner_alone_stays_bounded() {
    // The calm wing tracking the uncertain scenario's two damped sinusoids (not a reference of
    // order NR = 2, yet every window's misfit passes: docs/REPRODUCTION.md), 30 s, at 1 ms and
    // 5 ms. Until the window grew with the annealed horizon a gain that passed its trial on a
    // window still dominated by an earlier transient destabilised the loop: both runs passed the
    // 1e3 bound (at 5.05 and 21.9 s) and were saved, late, by the reset. Measured now: bounded
    // throughout, no reset, last-5 s RMS error 0.094 and 0.16 deg (held to about twice that).
    for (ts, most) in [(0.001, 0.19), (0.005, 0.33)] {
        let s = RunSpec {
            ts: Some(ts),
            reference: Some(host_sim::scenario::Reference::Uncertain),
            duration: Some(30.0),
            ..spec(ModeName::Qlqt)
        };
        let trace = simulate(&s, Record::METRICS).unwrap();
        assert!(host_sim::metrics::bounded(&trace), "{ts}");
        assert!(times_of(&trace, adaptrack::Status::GAIN_RESET).is_empty(), "{ts}");
        let rms = last_5s_rms(&trace);
        assert!(rms <= most, "{ts}: last-5 s RMS {rms} deg");
    }
}

#[test]
fn a_good_gain_that_destabilises_the_loop_is_dropped_for_the_initial_gain() {
    // The actuator reversed at 15 s (b times -1) under the settled gain: the window holding the
    // change releases it (15.75 s), the next fails too and the learner is reset to its initial
    // (zero) gain at its end (16.75 s). Measured: so, at those ticks. It does not save this loop:
    // the reversed loop leaves host-sim's 1e3 bound 0.43 s after the change, within the window
    // that holds it (a gain learned from the diverging data later resets again, at 28.7 s).
    let change = PlantChange { matrix: ChangedMatrix::B, factor: -1.0, at_s: 15.0 };
    let trace = simulate(&over_30_s(ModeName::Qlqt, Some(change)), Record::METRICS).unwrap();
    let left = times_of(&trace, adaptrack::Status::SETTLE_LEFT);
    let resets = times_of(&trace, adaptrack::Status::GAIN_RESET);
    assert!(left.len() == 1 && (15.0..16.0).contains(&left[0]), "left at {left:?}");
    assert!(resets.first().is_some_and(|r| (left[0]..=left[0] + 1.01).contains(r)), "reset at {resets:?}");
    let after = trace.t.iter().position(|t| *t > resets[0]).unwrap();
    let gain = &trace.tracker_gain[after];
    assert!(!gain.is_empty() && gain.iter().all(|k| *k == 0.0), "{gain:?}");
}

/// The calm wing tracking the uncertain scenario's reference at its 5 ms with four reference
/// states (two damped sinusoids, exactly represented), 30 s: the first flight of
/// [`a_first_flights_snapshot_starts_the_second_in_rough_air`].
fn first_flight() -> RunSpec {
    RunSpec {
        ts: Some(0.005),
        reference: Some(host_sim::scenario::Reference::Uncertain),
        reference_order: Some(4),
        duration: Some(30.0),
        ..spec(ModeName::Qlqt)
    }
}

#[test]
fn with_the_references_order_the_learner_converges_on_two_sinusoids() {
    // The reference that defeats NR = 2 above, with NR = 4 (a 10 x 10 critic). Measured at 5 ms:
    // converged from 6.0 s, gain error 4e-4, frozen policy 1.0001 x the LQT's, no revert; at
    // 1 ms: bounded throughout, frozen 1.0041 x (the third difference's weights
    // are poorly excited by a reference that decays: gain error 6.8 % at 30 s).
    let s = first_flight();
    let trace = simulate(&s, Record::METRICS).unwrap();
    assert!(host_sim::metrics::bounded(&trace));
    let q = report(&s, &trace).unwrap();
    assert_eq!(q.lqt_gain.as_ref().map(Vec::len), Some(9), "an LQT gain over [x; w], w of 4");
    assert!(q.converged_s.is_some_and(|c| c <= 10.0), "{:?}", q.converged_s);
    assert!(q.gain_error_rel.unwrap() < 1e-3, "{:?}", q.gain_error_rel);
    assert!(q.frozen_jtrk_ratio.unwrap() < 1.0003, "{:?}", q.frozen_jtrk_ratio);
    assert_eq!(q.reverted, 0);
    let fast = RunSpec { ts: Some(0.001), ..first_flight() };
    let trace = simulate(&fast, Record::METRICS).unwrap();
    assert!(host_sim::metrics::bounded(&trace));
    let frozen = report(&fast, &trace).unwrap().frozen_jtrk_ratio.unwrap();
    assert!(frozen < 1.01, "frozen / LQT {frozen}");
}

#[test]
fn a_first_flights_snapshot_starts_the_second_in_rough_air() {
    // The uncertain scenario (A and B perturbed every tick) from the first flight's snapshot,
    // seeds 0..20 (the generated table has 1000): every run bounded and within 0.3 % of the LQT's
    // cost on the same seed. Measured: 100 % bounded, median 1.000 x the LQT's over 1000 seeds;
    // over these 20 the costliest is 1.0011 x.
    let first = first_flight();
    let mut policy = build_policy(&first).unwrap();
    simulate_with(&first, policy.as_mut(), Record::METRICS).unwrap();
    let image = policy.snapshot().expect("the learner has a snapshot");
    let mut worst: f64 = 0.0;
    for seed in 0..20 {
        let rough = |mode| RunSpec { seed, ..RunSpec::new(mode, ScenarioName::Uncertain) };
        let second =
            RunSpec { restore: Some(image.clone()), reference_order: Some(4), ..rough(ModeName::Qlqt) };
        let trace = simulate(&second, Record::METRICS).unwrap();
        assert!(host_sim::metrics::bounded(&trace), "seed {seed}");
        let lqt = simulate(&rough(ModeName::Lqt), Record::METRICS).unwrap();
        worst = worst.max(host_sim::metrics::jtrk(&trace) / host_sim::metrics::jtrk(&lqt));
    }
    assert!(worst < 1.003, "restored / LQT jtrk {worst}");
    // A learner of the other order refuses the snapshot.
    let other = RunSpec { restore: Some(image), ..RunSpec::new(ModeName::Qlqt, ScenarioName::Uncertain) };
    assert!(build_policy(&other).is_err());
}

/// Ticks whose status has `flag`, with their times.
fn times_of(trace: &host_sim::trace::Trace, flag: adaptrack::Status) -> Vec<f64> {
    trace.t.iter().zip(&trace.out).filter(|(_, o)| o.status & flag.bits() != 0).map(|(t, _)| *t).collect()
}

/// RMS of the tracking error over the last 5 s, degrees.
fn last_5s_rms(trace: &host_sim::trace::Trace) -> f64 {
    let end = trace.t.last().copied().unwrap_or(0.0);
    host_sim::metrics::rms(
        trace.t.iter().zip(&trace.error_deg).filter(|(t, _)| **t > end - 5.0).map(|(_, e)| *e),
    )
}

fn over_30_s(mode: ModeName, change: Option<PlantChange>) -> RunSpec {
    RunSpec { duration: Some(30.0), change, ..spec(mode) }
}

#[test]
fn a_settled_gain_stops_probing_and_tracks_as_the_lqt_over_30_s() {
    let lqt = simulate(&over_30_s(ModeName::Lqt, None), Record::METRICS).unwrap();
    for mode in [ModeName::Qlqt, ModeName::QlqtOta] {
        let trace = simulate(&over_30_s(mode, None), Record::METRICS).unwrap();
        assert!(host_sim::metrics::bounded(&trace), "{mode:?}");
        // Settled by 12 s (measured: at 6.7 s and 8.0 s), held to the end, nothing adopted after it.
        let settled = times_of(&trace, adaptrack::Status::GAIN_SETTLED);
        assert!(settled.first().is_some_and(|t| *t <= 12.0) && settled.len() >= 18, "{mode:?}: {settled:?}");
        let last_adopted = times_of(&trace, adaptrack::Status::GAIN_ADOPTED).last().copied().unwrap();
        assert!(last_adopted <= settled[0], "{mode:?}: adopted at {last_adopted} s");
        assert!(times_of(&trace, adaptrack::Status::SETTLE_LEFT).is_empty(), "{mode:?}");
        // Issue 13's target: the last 5 s within 3 x the LQT's RMS error. Measured 1.03 x
        // (learner) and 1.00 x (combined); with the floor's probing never stopping, 93 x and 94 x.
        let ratio = last_5s_rms(&trace) / last_5s_rms(&lqt);
        assert!(ratio <= 2.0, "{mode:?}: last-5 s RMS {ratio} x the LQT's");
    }
}

#[test]
fn a_change_after_settling_releases_the_gain_and_it_settles_again() {
    // b halved at 15 s, after the gain settled (6.7 s): the window that holds the change costs
    // more than 3 x the settled cost, the gain is released at its end (15.7 s), learning resumes
    // with the probing at its floor and the new gain settles again (measured 19.7 s).
    let change = PlantChange { matrix: ChangedMatrix::B, factor: 0.5, at_s: 15.0 };
    let trace = simulate(&over_30_s(ModeName::Qlqt, Some(change)), Record::METRICS).unwrap();
    assert!(host_sim::metrics::bounded(&trace));
    let left = times_of(&trace, adaptrack::Status::SETTLE_LEFT);
    assert!(left.len() == 1 && left[0] > 15.0 && left[0] <= 17.0, "left at {left:?}");
    let settled_again = times_of(&trace, adaptrack::Status::GAIN_SETTLED).into_iter().find(|t| *t > left[0]);
    assert!(settled_again.is_some_and(|t| t <= 24.0), "settled again at {settled_again:?}");
    let adopted_between =
        times_of(&trace, adaptrack::Status::GAIN_ADOPTED).iter().filter(|t| **t > left[0]).count();
    assert!(adopted_between >= 2, "{adopted_between}");
    // Measured 0.0022 deg over the last 5 s (the nominal gain held: 0.10 deg).
    let rms = last_5s_rms(&trace);
    assert!(rms < 0.0045, "last-5 s RMS {rms} deg");
}

#[test]
fn the_learner_alone_stays_bounded_and_reconverges_after_a_change_before_it_settles() {
    // Issue 13's `--change b=0.5@5` and `--change a=1.5@5` over 30 s, from the zero gain. The
    // first gain comes at 0.25 s (the window grows with the annealed horizon), before the error
    // has grown. Measured: bounded in both (largest command 808, at the first gain; it was 1e3 and
    // more at 1.0 s with a 1 s first window), gain within 5 % of the changed plant's LQT gain from
    // the change on (`reconverged_s` 0.0: the LQT gain moves by less than 5 % here), settled again
    // by 9.7 and 8.7 s, gain error 7e-4 and 1.3e-5 at 30 s.
    for (matrix, factor) in [(ChangedMatrix::B, 0.5), (ChangedMatrix::A, 1.5)] {
        let s = over_30_s(ModeName::Qlqt, Some(PlantChange { matrix, factor, at_s: 5.0 }));
        let trace = simulate(&s, Record::METRICS).unwrap();
        assert!(host_sim::metrics::bounded(&trace), "{matrix:?}");
        let q = report(&s, &trace).unwrap();
        assert!(q.reconverged_s.is_some_and(|r| r <= 10.0), "{matrix:?}: {:?}", q.reconverged_s);
        assert!(q.gain_error_rel.unwrap() < 1.5e-3, "{matrix:?}: {:?}", q.gain_error_rel);
        let settled = times_of(&trace, adaptrack::Status::GAIN_SETTLED);
        assert!(settled.first().is_some_and(|t| (5.0..=20.0).contains(t)), "{matrix:?}: {settled:?}");
    }
}
