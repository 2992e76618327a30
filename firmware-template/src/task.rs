//! The body of the 1 kHz control task and the run's bookkeeping, independent of the board.
//!
//! [`ClosedLoop::step`] is one tick: read X from the [`StateSensor`], get `T_k` from the
//! [`ReferenceSource`], call the controller's `tick`, accumulate the squared tracking error, and
//! write `U_T` to the [`ControlBar`]. For the nominal scenario with the [`crate::sim`] I/O it does
//! exactly this loop (the host simulation and the QEMU test run the same, so results are
//! bit-identical):
//!
//! ```text
//! for k in 0..=n {
//!     let t = k as f64 * ts;
//!     let reference = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
//!     let x: SVector<f32, 5> = SVector::from_fn(|i, _| wing.state()[i] as f32);
//!     let report = controller.tick(&x, reference as f32);
//!     let e = report.tracking_error as f64;
//!     sum_sq += e * e;
//!     wing.step(report.command[0] as f64);
//! }
//! let rms = libm::sqrt(sum_sq / (n + 1) as f64);
//! ```
//!
//! A failed read does not skip the tick: the controller is given NaN for the missing input, so
//! that it flags the fault, applies its safe command and learns nothing from the sample
//! (adaptrack's safety rules), and the error is counted here.
//!
//! [`DeadlineMonitor`] turns the timer readings the firmware takes at the end of each tick into
//! an overrun count and the worst-case time used.
//!
//! ```
//! use adaptrack::{Algorithm, Mode};
//! use flexwing::presets::{self, WingController};
//! use adaptrack_firmware::sim::{DegreesProfile, SimulatedWing};
//! use adaptrack_firmware::task::ClosedLoop;
//!
//! let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut task = ClosedLoop::new(WingController::try_new(config).unwrap());
//! let (mut wing, mut reference) = (SimulatedWing::nominal(), DegreesProfile::nominal());
//! for _ in 0..100 {
//!     let (mut sensor, mut bar) = wing.split();
//!     let outcome = task.step(&mut sensor, &mut reference, &mut bar);
//!     assert!(outcome.is_clean());
//! }
//! assert_eq!(task.stats().ticks, 100);
//! assert!(task.stats().rms_error_deg() > 0.0);
//! ```

use adaptrack::{Controller, CriticUpdate, Status, TickReport};
use flexwing::presets::WingController;
use nalgebra::SVector;

use crate::hal::actuator::{self, ControlBar, Error as _};
use crate::hal::reference::{self, Error as _, ReferenceSource};
use crate::hal::sensor::{self, Error as _, StateSensor};

/// What one [`ClosedLoop::step`] did: the controller's report and the I/O errors, if any.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOutcome {
    /// The controller's report for this tick.
    pub report: TickReport<f32, 1>,
    /// The sensor's error, if the read failed (the controller then saw NaN).
    pub sensor_error: Option<sensor::ErrorKind>,
    /// The reference source's error, if it failed (the controller then saw NaN).
    pub reference_error: Option<reference::ErrorKind>,
    /// The bar's error, if the write failed.
    pub actuator_error: Option<actuator::ErrorKind>,
}

impl TickOutcome {
    /// True if every I/O call succeeded and the controller flagged no fault.
    pub fn is_clean(&self) -> bool {
        self.sensor_error.is_none()
            && self.reference_error.is_none()
            && self.actuator_error.is_none()
            && !self.report.status.is_fault()
    }
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunStats {
    /// Ticks run.
    pub ticks: u32,
    /// Sum over the ticks of the squared tracking error `e_k^2` (degrees^2 for the wing), in f64.
    pub sum_sq_error: f64,
    /// Ticks whose sensor read failed.
    pub sensor_errors: u32,
    /// Ticks whose reference read failed.
    pub reference_errors: u32,
    /// Ticks whose actuator write failed.
    pub actuator_errors: u32,
    /// Ticks on which the controller flagged a fault ([`Status::FAULTS`]).
    pub fault_ticks: u32,
    /// Every status flag raised during the run.
    pub statuses: Status,
}

impl RunStats {
    /// RMS tracking error over the ticks run, `sqrt(sum e_k^2 / ticks)` (0 before the first tick).
    pub fn rms_error_deg(&self) -> f64 {
        if self.ticks == 0 { 0.0 } else { libm::sqrt(self.sum_sq_error / self.ticks as f64) }
    }
}

/// The control task for a controller with one control input (see the [module docs](self)).
///
/// `C` is the controller's type: any `adaptrack::Controller<f32, N, 1, ..>`, whatever its sizes
/// and its critics' updates (gradient or recursive least squares). Name it with the core's
/// `adaptrack::controller_type!`, which takes the independent sizes (N states, M = 1 control, NE
/// error samples, NC past commands) and computes the rest; for the wing use [`WingLoop`]:
///
/// ```
/// use adaptrack_firmware::task::ClosedLoop;
/// /// A plant of 7 states, the tracker on 3 error samples and no past command.
/// type MyLoop = ClosedLoop<adaptrack::controller_type!(f32, 7, 1, 3, 0)>;
/// /// The same, both critics learning by recursive least squares.
/// type MyRlsLoop = ClosedLoop<adaptrack::controller_type!(f32, 7, 1, 3, 0, rls)>;
/// ```
#[derive(Clone, Debug)]
pub struct ClosedLoop<C> {
    controller: C,
    stats: RunStats,
}

/// The control task of the paper's wing (5 states, 6 x 6 state critic, 3 error samples).
pub type WingLoop = ClosedLoop<WingController<f32>>;

impl<
    const N: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    UX: CriticUpdate,
    UE: CriticUpdate,
> ClosedLoop<Controller<f32, N, 1, D, NE, NC, NS, DE, UX, UE>>
{
    /// A task around a (validated) controller.
    pub fn new(controller: Controller<f32, N, 1, D, NE, NC, NS, DE, UX, UE>) -> Self {
        Self { controller, stats: RunStats::default() }
    }

    /// One tick: sensor read, reference, controller tick, error accumulation, actuator write.
    /// Never panics; I/O errors are counted and reported in the outcome.
    pub fn step<S, R, A>(&mut self, sensor: &mut S, reference: &mut R, bar: &mut A) -> TickOutcome
    where
        S: StateSensor<N>,
        R: ReferenceSource,
        A: ControlBar,
    {
        let (x, sensor_error) = match sensor.read_state() {
            Ok(x) => (x, None),
            Err(e) => (SVector::repeat(f32::NAN), Some(e.kind())),
        };
        let (r, reference_error) = match reference.next_reference() {
            Ok(r) => (r, None),
            Err(e) => (f32::NAN, Some(e.kind())),
        };
        let report = self.controller.tick(&x, r);
        let e = report.tracking_error as f64;
        self.stats.sum_sq_error += e * e;
        let actuator_error = bar.set_command(report.command[0]).err().map(|e| e.kind());

        let stats = &mut self.stats;
        stats.ticks = stats.ticks.saturating_add(1);
        stats.sensor_errors += u32::from(sensor_error.is_some());
        stats.reference_errors += u32::from(reference_error.is_some());
        stats.actuator_errors += u32::from(actuator_error.is_some());
        stats.fault_ticks += u32::from(report.status.is_fault());
        stats.statuses |= report.status;
        TickOutcome { report, sensor_error, reference_error, actuator_error }
    }

    /// The controller (its gains, critics and configuration).
    pub fn controller(&self) -> &Controller<f32, N, 1, D, NE, NC, NS, DE, UX, UE> {
        &self.controller
    }

    /// The run's counters.
    pub fn stats(&self) -> &RunStats {
        &self.stats
    }
}

/// The timer period, in counts of a `timer_hz` timer, in which a core executing
/// `instructions_per_s` instructions a second runs `budget` instructions: `budget * timer_hz /
/// instructions_per_s`, rounded down (a tick never gets more than its budget). `None` if that is
/// 0 or more than SysTick's 24-bit reload allows (2^24 counts), or if `instructions_per_s` is 0.
///
/// Under QEMU's `-icount shift=0` (10^9 instructions a second) with the mps2-an386's 25 MHz
/// SysTick, a 168 000-instruction budget (1 ms at 168 MHz) is 4 200 counts; on a 168 MHz board
/// (about one instruction a cycle) it is 168 000 counts of the core clock, 1 ms.
///
/// ```
/// use adaptrack_firmware::task::period_for_budget;
/// assert_eq!(period_for_budget(168_000, 1_000_000_000, 25_000_000), Some(4_200));
/// assert_eq!(period_for_budget(168_000, 168_000_000, 168_000_000), Some(168_000));
/// assert_eq!(period_for_budget(10, 1_000_000_000, 25_000_000), None); // under one count
/// ```
pub const fn period_for_budget(budget: u32, instructions_per_s: u64, timer_hz: u32) -> Option<u32> {
    if instructions_per_s == 0 {
        return None;
    }
    let counts = budget as u64 * timer_hz as u64 / instructions_per_s;
    if counts == 0 || counts > 1 << 24 { None } else { Some(counts as u32) }
}

/// Deadline bookkeeping for a periodic task driven by a down-counting timer such as SysTick.
///
/// At the end of each tick the firmware reads the counter and whether the timer has expired
/// again since the tick started (SysTick pending); [`DeadlineMonitor::record`] turns that into
/// the time used since the period began and counts the ticks that ran past the next period
/// (overruns).
///
/// ```
/// use adaptrack_firmware::task::DeadlineMonitor;
/// let mut m = DeadlineMonitor::new(25_000); // 1 kHz at 25 MHz
/// m.record(24_999 - 2_000, false);          // finished 2000 counts into the period
/// m.record(24_999 - 30_000 % 25_000, true); // ran into the next period
/// assert_eq!((m.overruns(), m.max_used()), (1, 30_000));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DeadlineMonitor {
    period: u32,
    ticks: u32,
    overruns: u32,
    max_used: u32,
    total_used: u64,
}

impl DeadlineMonitor {
    /// A monitor for a timer period of `period` counts (reload value + 1); at least 1.
    pub fn new(period: u32) -> Self {
        Self { period: period.max(1), ticks: 0, overruns: 0, max_used: 0, total_used: 0 }
    }

    /// Records one tick from the counter value `current` read at its end (the counter runs down
    /// from `period - 1` to 0) and `expired_again`: the timer expired after this tick's period
    /// began (the next tick is already due). An overrun is counted as at least one full period
    /// plus the counts into the next one (the exact number of missed periods is not visible).
    pub fn record(&mut self, current: u32, expired_again: bool) {
        let into_period = (self.period - 1).saturating_sub(current.min(self.period - 1));
        let used = if expired_again { self.period.saturating_add(into_period) } else { into_period };
        self.ticks = self.ticks.saturating_add(1);
        self.overruns += u32::from(expired_again);
        self.max_used = self.max_used.max(used);
        self.total_used += u64::from(used);
    }

    /// The timer period, counts.
    pub fn period(&self) -> u32 {
        self.period
    }

    /// Ticks recorded.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Ticks that did not finish before the next period began.
    pub fn overruns(&self) -> u32 {
        self.overruns
    }

    /// The longest time used by a tick, counts from the start of its period.
    pub fn max_used(&self) -> u32 {
        self.max_used
    }

    /// The mean time used by a tick, counts (0 before the first tick).
    pub fn mean_used(&self) -> u32 {
        if self.ticks == 0 { 0 } else { (self.total_used / u64::from(self.ticks)) as u32 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{DegreesProfile, SimulatedWing};
    use adaptrack::{Algorithm, Mode};
    use core::convert::Infallible;
    use flexwing::presets::{self, WingController};

    fn controller() -> WingController<f32> {
        WingController::try_new(presets::wing_robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap()
    }

    /// The scenario loop as the host simulation writes it, for `n + 1` ticks.
    fn reference_loop(n: usize) -> (WingController<f32>, f64) {
        let mut controller = controller();
        let ts = flexwing::TS_PAPER;
        let mut wing = flexwing::Wing::nominal();
        let mut sum_sq = 0.0f64;
        for k in 0..=n {
            let t = k as f64 * ts;
            let reference = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
            let x: SVector<f32, 5> = SVector::from_fn(|i, _| wing.state()[i] as f32);
            let report = controller.tick(&x, reference as f32);
            let e = report.tracking_error as f64;
            sum_sq += e * e;
            wing.step(report.command[0] as f64);
        }
        (controller, libm::sqrt(sum_sq / (n + 1) as f64))
    }

    #[test]
    fn the_task_is_the_scenario_loop_bit_for_bit() {
        let n = 2_000;
        let (expected, expected_rms) = reference_loop(n);
        let mut task = WingLoop::new(controller());
        let (mut wing, mut reference) = (SimulatedWing::nominal(), DegreesProfile::nominal());
        for _ in 0..=n {
            let (mut sensor, mut bar) = wing.split();
            assert!(task.step(&mut sensor, &mut reference, &mut bar).is_clean());
        }
        assert_eq!(task.controller().tracker_gain(), expected.tracker_gain());
        assert_eq!(task.controller().optimizer_gain(), expected.optimizer_gain());
        assert_eq!(task.stats().rms_error_deg().to_bits(), expected_rms.to_bits());
        assert_eq!(task.stats().ticks as usize, n + 1);
        assert_ne!(*task.controller().tracker_gain(), *controller().tracker_gain(), "nothing learned");
    }

    struct FailingSensor;
    impl sensor::ErrorType for FailingSensor {
        type Error = sensor::ErrorKind;
    }
    impl StateSensor<5> for FailingSensor {
        fn read_state(&mut self) -> Result<SVector<f32, 5>, sensor::ErrorKind> {
            Err(sensor::ErrorKind::Bus)
        }
    }

    struct Fixed(f32);
    impl reference::ErrorType for Fixed {
        type Error = Infallible;
    }
    impl ReferenceSource for Fixed {
        fn next_reference(&mut self) -> Result<f32, Infallible> {
            Ok(self.0)
        }
    }

    #[test]
    fn a_failed_read_gets_the_safe_command_and_is_counted() {
        let mut task = WingLoop::new(controller());
        let mut wing = SimulatedWing::nominal();
        {
            let (mut sensor, mut bar) = wing.split();
            assert!(task.step(&mut sensor, &mut Fixed(0.0), &mut bar).is_clean());
        }
        let gains = *task.controller().tracker_gain();
        let (_, mut bar) = wing.split();
        let outcome = task.step(&mut FailingSensor, &mut Fixed(0.0), &mut bar);
        assert_eq!(outcome.sensor_error, Some(sensor::ErrorKind::Bus));
        assert!(outcome.report.status.contains(Status::MEASUREMENT_FAULT | Status::HOLDING));
        assert!(outcome.report.command[0].is_finite());
        assert_eq!(*task.controller().tracker_gain(), gains);
        assert_eq!((task.stats().sensor_errors, task.stats().fault_ticks), (1, 1));
    }

    #[test]
    fn the_period_is_the_budget_rounded_down_and_fits_systick() {
        // 40 instructions a count: 4 200 counts is exactly 168 000 instructions; 39 over a
        // multiple of 40 is rounded away (the tick gets less, never more).
        assert_eq!(period_for_budget(168_039, 1_000_000_000, 25_000_000), Some(4_200));
        assert_eq!(period_for_budget(40, 1_000_000_000, 25_000_000), Some(1));
        assert_eq!(period_for_budget(39, 1_000_000_000, 25_000_000), None);
        assert_eq!(period_for_budget(1 << 24, 1, 1), Some(1 << 24));
        assert_eq!(period_for_budget((1 << 24) + 1, 1, 1), None);
        assert_eq!(period_for_budget(u32::MAX, 1, u32::MAX), None); // no overflow in u64
        assert_eq!(period_for_budget(168_000, 0, 25_000_000), None);
    }

    #[test]
    fn deadline_monitor_counts_overruns_and_the_worst_case() {
        let mut m = DeadlineMonitor::new(100);
        m.record(99, false);
        m.record(49, false);
        m.record(89, true);
        assert_eq!((m.ticks(), m.overruns(), m.max_used(), m.mean_used()), (3, 1, 110, 53));
        m.record(1_000, false); // out-of-range reading: clamped, never panics
        assert_eq!(m.max_used(), 110);
        assert_eq!(DeadlineMonitor::new(0).period(), 1);
    }
}
