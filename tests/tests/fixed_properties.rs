//! Overflow properties of the fixed-point controller (issue 9): inputs at the edges of I32F32's
//! range produce the `FIXED_NAR` status, never a panic or a wrapped value.
//!
//! Each case warms an f64 and an I32F32 controller up on the same 50 ticks of the wing (they then
//! agree to about 1e-6), then gives both the same edge tick: measurement entries and reference drawn
//! from the format's edges (`+-MAX` and a few units inside), large values (1e3 to 2.1e9), NaN and
//! infinities (NaR in fixed point), and ordinary values. Then:
//! - the fixed tick never panics and its command is never NaR;
//! - if the fixed tick reports no saturation, its command equals f64's (no silent wrap: a wrapped
//!   value would be off by about 2^32), to 1e-2 relative plus 1e-2 absolute (after the warm-up the
//!   two differ by about 2e-6 relative; an input jump, e.g. the roll angle from -45 deg to 0,
//!   makes `|phi|^2` large and the normalised step small, which I32F32 rounds to about 1e-3: the
//!   commands then differ by up to about 2e-4 relative);
//! - whenever f64's result leaves I32F32's range (a command or error beyond 2.1e9), the fixed tick
//!   reports `FIXED_NAR`;
//! - every NaR in the fixed report comes with `FIXED_NAR` or an input fault, and the learned
//!   weights never hold a NaR.
//!
//! A second property runs 20 arbitrary edge ticks in a row and checks the same invariants on every
//! one. 256 and 64 cases. A third runs the shipped configuration in I32F32 in closed loop on the
//! wing with sparse wild sensor values (the harness of tests/tests/properties/wild_inputs.rs, 48
//! cases of 2 s). Each asserts its own coverage from the status flags of its ticks (fixed-saturated, faults,
//! rejected updates, learned; [`adaptrack_tests::coverage`]).
//!
//! Last, the I32F32 multiply on operands drawn mostly in range: exact to one unit in the last
//! place, or NaR exactly when out of range, each branch reached.

use adaptrack::fixed_point::Fix64;
use adaptrack::{Algorithm, Mode, Scalar, Status, TickReport};
use adaptrack_tests::coverage::{Coverage, Path, run_cases};
use adaptrack_tests::wild::{CONTROLLER_MINIMUM, CONTROLLER_TICKS, controller_cases, controller_loop};
use fixed::types::I32F32;
use flexwing::presets::{self, WingController};
use nalgebra::SVector;
use proptest::prelude::*;

const WARM_UP: usize = 50;

fn controllers(mode: Mode) -> (WingController<f64>, WingController<Fix64>) {
    let config = presets::wing_robust::<f64>(mode, Algorithm::Modified);
    (WingController::try_new(config).unwrap(), WingController::try_new(config.cast()).unwrap())
}

fn to_fixed(x: &SVector<f64, 5>) -> SVector<Fix64, 5> {
    x.map(Fix64::from_f64)
}

/// Both controllers on the same 50 ticks of the nominal wing.
fn warm_up(mode: Mode) -> (WingController<f64>, WingController<Fix64>, SVector<f64, 5>) {
    let (mut a, mut b) = controllers(mode);
    let mut wing = flexwing::Wing::nominal();
    for k in 0..WARM_UP {
        let t = k as f64 * flexwing::TS_PAPER;
        let reference = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
        let x = SVector::<f64, 5>::from(wing.state());
        a.tick(&x, reference);
        let r = b.tick(&to_fixed(&x), Fix64::from_f64(reference));
        wing.step(r.command[0].to_f64());
    }
    (a, b, SVector::from(wing.state()))
}

/// An input value: the format's edges, large, special or ordinary.
fn edge_value() -> impl Strategy<Value = f64> {
    let max = Fix64::MAX.to_f64();
    let ulp = Fix64::DELTA.to_f64();
    prop_oneof![
        (0u32..4, any::<bool>()).prop_map(move |(k, neg)| {
            let v = max - f64::from(k) * ulp * 2048.0;
            if neg { -v } else { v }
        }),
        (3.0f64..9.33, any::<bool>()).prop_map(|(e, neg)| if neg { -(10f64.powf(e)) } else { 10f64.powf(e) }),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        -2.0f64..2.0,
        -50.0f64..50.0,
    ]
}

fn input() -> impl Strategy<Value = ([Option<f64>; 5], Option<f64>)> {
    // Each entry is either replaced by an edge value or kept from the plant.
    let entry = prop_oneof![3 => Just(None), 2 => edge_value().prop_map(Some)];
    ([entry.clone(), entry.clone(), entry.clone(), entry.clone(), entry.clone()], entry)
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![Just(Mode::TrackerOnly), Just(Mode::TrackerAndOptimizer)]
}

fn report_values(r: &TickReport<Fix64, 1>) -> [Fix64; 5] {
    [r.command[0], r.tracker_command, r.tracking_error, r.tracker_td_error, r.optimizer_td_error]
}

fn weights_are_real(c: &WingController<Fix64>) -> bool {
    let all = |m: &[Fix64]| m.iter().all(|v| !v.is_nar());
    all(c.tracker().critic_matrix().as_slice())
        && all(c.tracker_gain().as_slice())
        && all(c.optimizer().critic_matrix().as_slice())
        && all(c.optimizer_gain().as_slice())
}

/// The invariants every fixed-point tick keeps, whatever its input.
fn check_tick(r: &TickReport<Fix64, 1>, c: &WingController<Fix64>) -> Result<(), TestCaseError> {
    prop_assert!(!r.command[0].is_nar(), "NaR command, status {}", r.status);
    let excused = r.status.intersects(Status::FIXED_NAR | Status::FAULTS);
    for v in report_values(r) {
        prop_assert!(!v.is_nar() || excused, "NaR in the report without a flag: {}", r.status);
    }
    prop_assert!(weights_are_real(c), "a learned weight is NaR");
    Ok(())
}

/// One edge tick after the warm-up, checked as the module docs say. Coverage of the 256 edge
/// ticks, asserted at about half of what it measures: fixed-saturated 15.6 %, faults 71.5 %,
/// rejected 15.6 %, learned 32.4 %.
#[test]
fn an_edge_tick_saturates_visibly_and_never_wraps() {
    let coverage =
        run_cases(256, 3, (mode(), input()), |(mode, (entries, reference)), coverage: &mut Coverage| {
            let (mut a, mut b, x) = warm_up(mode);
            let held = *b.last_command();
            let x = SVector::<f64, 5>::from_fn(|i, _| entries[i].unwrap_or(x[i]));
            let reference = reference.unwrap_or(0.1);
            // f64 sees the values the fixed controller sees (rounded to I32F32, clamped to its range).
            let xf = to_fixed(&x);
            let x64 = xf.map(|v| if v.is_nar() { f64::NAN } else { v.to_f64() });
            let x64 =
                SVector::<f64, 5>::from_fn(
                    |i, _| if x[i].is_nan() || x[i].is_infinite() { x[i] } else { x64[i] },
                );
            let rf = Fix64::from_f64(reference);
            let r64 = if reference.is_finite() { rf.to_f64() } else { reference };
            let ra = a.tick(&x64, r64);
            let rb = b.tick(&xf, rf);
            check_tick(&rb, &b)?;
            coverage.record(rb.status);
            let saturated = rb.status.contains(Status::FIXED_NAR);
            let max = Fix64::MAX.to_f64();
            let f64_out_of_range = ra.tracking_error.abs() > max
                || ra.tracker_command.abs() > max
                || ra.optimizer_command[0].abs() > max;
            if f64_out_of_range && !rb.status.is_fault() {
                prop_assert!(
                    saturated,
                    "f64 left the range ({ra:?}) and fixed point said nothing: {}",
                    rb.status
                );
            }
            if !saturated {
                let (u64_, ufx) = (ra.command[0], rb.command[0].to_f64());
                prop_assert!(
                    (u64_ - ufx).abs() <= 1e-2 * (1.0 + u64_.abs()),
                    "f64 {u64_} vs i32f32 {ufx}, status {}",
                    rb.status
                );
            }
            if saturated && rb.status.contains(Status::COMMAND_FAULT) {
                prop_assert_eq!(rb.command, held, "a saturated command must give the held command");
            }
            Ok(())
        });
    coverage.require(
        "edge ticks",
        &[(Path::FixedSaturated, 0.075), (Path::Fault, 0.35), (Path::Rejected, 0.075), (Path::Learned, 0.15)],
    );
}

/// 20 edge ticks in a row after the warm-up. Coverage asserted at about half of what it
/// measures: fixed-saturated 53.9 %, faults 75.7 %, rejected 6.2 %, learned 8.8 %.
#[test]
fn runs_of_edge_ticks_keep_every_invariant() {
    let strategy = (mode(), proptest::collection::vec(input(), 20));
    let coverage = run_cases(64, 4, strategy, |(mode, inputs), coverage: &mut Coverage| {
        let (_, mut b, x) = warm_up(mode);
        for (entries, reference) in inputs {
            let x = SVector::<f64, 5>::from_fn(|i, _| entries[i].unwrap_or(x[i]));
            let r = b.tick(&to_fixed(&x), Fix64::from_f64(reference.unwrap_or(0.1)));
            check_tick(&r, &b)?;
            coverage.record(r.status);
        }
        Ok(())
    });
    coverage.require(
        "runs of edge ticks",
        &[(Path::FixedSaturated, 0.25), (Path::Fault, 0.35), (Path::Rejected, 0.03), (Path::Learned, 0.04)],
    );
}

/// The shipped configuration in I32F32 in closed loop with sparse wild values (as
/// tests/tests/properties/wild_inputs.rs does for floats: [`adaptrack_tests::wild`]), 48 cases of
/// 2 s. Coverage: [`CONTROLLER_MINIMUM`] and fixed-saturated ticks, measured 16.0 %, at least 8 %.
#[test]
fn sparse_wild_values_in_closed_loop_keep_every_invariant_i32f32() {
    let coverage = run_cases(48, 9, controller_cases(CONTROLLER_TICKS, 4..20), |case, coverage| {
        controller_loop::<Fix64>(&case, CONTROLLER_TICKS, coverage)
    });
    let mut minimum = CONTROLLER_MINIMUM.to_vec();
    minimum.push((Path::FixedSaturated, 0.08));
    coverage.require("sparse wild values, i32f32", &minimum);
}

/// Operands whose exact product is mostly within I32F32's range: any bit patterns shifted right by
/// 0 to 63 bits each (the product's bits are in range when the shifts add up to more than about
/// 31: 87 % of the pairs), and NaR now and then.
fn multiply_operands() -> impl Strategy<Value = (i64, i64)> {
    let shifted = (any::<i64>(), 0u32..64).prop_map(|(bits, shift)| bits >> shift);
    let operand = prop_oneof![15 => shifted, 1 => Just(i64::MIN)];
    (operand.clone(), operand)
}

/// The multiply of I32F32 on operands drawn mostly in range (the core's own property draws any
/// two bit patterns, whose product is out of range in all but a few cases): within one unit in
/// the last place of the exact product (i128 arithmetic on the bits) when that is in range, NaR
/// when it is out of range or an operand is NaR. Counts the branches taken and asserts that each
/// of in-range, out-of-range and NaR operand is reached at least half as often as measured
/// (1606 / 193 / 249 of 2048).
#[test]
fn multiply_is_exact_in_range_and_nar_out_of_range() {
    let counts = run_cases(2048, 10, multiply_operands(), |(a, b), counts: &mut [u64; 3]| {
        let (x, y) = (Fix64::from_fixed(I32F32::from_bits(a)), Fix64::from_fixed(I32F32::from_bits(b)));
        let got = x * y;
        let max = i128::from(i64::MAX);
        let one = 1i128 << 32;
        let exact = i128::from(a) * i128::from(b);
        let floor = exact.div_euclid(one);
        if x.is_nar() || y.is_nar() {
            counts[2] += 1;
            prop_assert!(got.is_nar(), "{x:?} * {y:?} -> {got:?}");
        } else if floor.abs() > max + 1 {
            counts[1] += 1;
            prop_assert!(got.is_nar(), "{x:?} * {y:?} -> {got:?}, beyond the range");
        } else if floor.abs() < max - 1 {
            counts[0] += 1;
            prop_assert!(!got.is_nar(), "{x:?} * {y:?} -> NaR within the range");
            let bits = i128::from(got.to_fixed().to_bits()) * one;
            prop_assert!((bits - exact).abs() < one, "{x:?} * {y:?} -> {got:?}: off by more than one ulp");
        }
        Ok(())
    });
    println!("multiply: in range {}, out of range {}, NaR operand {}", counts[0], counts[1], counts[2]);
    assert!(counts[0] >= 800 && counts[1] >= 96 && counts[2] >= 120, "branches not reached: {counts:?}");
}

#[test]
fn a_roll_angle_at_the_formats_edge_saturates_and_gets_the_safe_command() {
    let (_, mut b, x) = warm_up(Mode::TrackerOnly);
    let held = *b.last_command();
    let mut edge = to_fixed(&x);
    edge[flexwing::ROLL] = Fix64::MAX;
    let r = b.tick(&edge, Fix64::from_f64(0.1));
    // e = 57.3 (0.1 - MAX) overflows: NaR error, NaR command, safe command held.
    assert!(r.status.contains(Status::FIXED_NAR | Status::COMMAND_FAULT | Status::HOLDING), "{}", r.status);
    assert!(r.tracking_error.is_nar());
    assert_eq!(r.command, held);
    assert!(weights_are_real(&b));
    // Back to the plant's values: the error memory holds NaR for two more ticks (as an infinity
    // would in f32), then the controller computes again.
    let mut last = r;
    for _ in 0..4 {
        last = b.tick(&to_fixed(&x), Fix64::from_f64(0.1));
    }
    assert!(!last.status.intersects(Status::FIXED_NAR | Status::FAULTS), "{}", last.status);
    assert!(!last.command[0].is_nar());
}
