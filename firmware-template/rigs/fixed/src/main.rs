//! The fixed-point firmware for `thumbv6m-none-eabi` (Cortex-M0, QEMU `microbit`) and
//! `thumbv7m-none-eabi` (Cortex-M3, QEMU `lm3s6965evb`); it also builds for
//! `thumbv7em-none-eabihf` (Cortex-M4F, `mps2-an386`) for the comparison with a hardware FPU.
//!
//! Runs, with the wing simulated on the MCU (f64, soft float where there is no FPU):
//! 1. the nominal STA2 scenario in I32F32, 10 001 ticks, and prints its result;
//! 2. for the instruction counts, [`TIMING_TICKS`] ticks each of OTA2 in I32F32, and of STA2 and
//!    OTA2 in `f32` (soft float on M0/M3, the FPU on M4F);
//! 3. the stress runs of STA2 and OTA2 in I32F32 (`adaptrack_fixed::stress`: saturation, the
//!    guards firing, bad input), each followed by a `stress NAME ticks N saturated ...` line that
//!    counts the ticks of each condition.
//!
//! Every controller `tick` is bracketed by the markers `adaptrack_tick_begin` /
//! `adaptrack_tick_end`, so that the instruction-counting plugin (`../icount-plugin/`) yields
//! one count per tick, in the order of the runs. Output (semihosting stdout):
//! ```text
//! adaptrack-fixed 1
//! calibration 4                                  <- 4 empty regions (the markers' own cost) first
//! run sta2-i32f32 10001                          <- the next 10001 regions are this run's ticks
//! result sta2-i32f32 ticks 10001 gains 0.58.. 0.58.. 0.58.. rms 3.76.. saturated 0 faults 0
//! ...
//! done
//! ```
//! Numbers are printed as Rust prints an `f64` (shortest round trip), so a reader gets the exact
//! bits. It exits through semihosting with status 0, or 1 on a panic, a fault, an invalid
//! configuration or a saturated tick in the STA2 scenario.
#![cfg_attr(target_os = "none", no_std, no_main)]
#![deny(unsafe_code)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "adaptrack-fixed runs on thumbv6m-none-eabi / thumbv7m-none-eabi under QEMU: \
         `bash scripts/ci.sh rigs` (repository root) builds and runs it"
    );
}

/// Ticks of each timing run (OTA2 in I32F32, STA2 and OTA2 in f32): 2 s of the scenario, the
/// transient and steady learning.
#[cfg(target_os = "none")]
const TIMING_TICKS: u32 = 2_000;

#[cfg(target_os = "none")]
mod firmware {
    use core::fmt::Write as _;
    use core::hint::black_box;

    use adaptrack::fixed_point::Fix64;
    use adaptrack::{Mode, Scalar, TickReport};
    use adaptrack_fixed::markers::measured;
    use adaptrack_fixed::stress::{SEGMENT_TICKS, run_stress};
    use adaptrack_fixed::{NOMINAL_TICKS, RunResult, run};
    use cortex_m_rt::entry;
    use flexwing::presets::WingController;
    use nalgebra::SVector;

    /// Empty regions measured first: the cost of the markers themselves, subtracted from the counts.
    const CALIBRATION_REGIONS: u32 = 4;

    /// One tick between the markers; `black_box` keeps the tick's loads and stores inside them.
    #[inline(never)]
    fn timed<T: Scalar>(c: &mut WingController<T>, x: &SVector<T, 5>, r: T) -> TickReport<T, 1> {
        measured((c, x, r), |(c, x, r)| {
            let report = c.tick(x, r);
            black_box(c);
            report
        })
    }

    /// An empty region with the same marker calls and `black_box` traffic as [`timed`].
    #[inline(never)]
    fn calibration(x: &SVector<Fix64, 5>, r: Fix64) -> Fix64 {
        measured((x, r), |(x, r)| if x[0].is_nar() { x[1] } else { r })
    }

    /// A line of output, built in RAM and written with one semihosting call.
    type Line = adaptrack_semihosting::Line<256>;

    fn one<T: Scalar>(line: &mut Line, name: &str, mode: Mode, ticks: u32) -> RunResult {
        let _ = write!(line, "run {name} {ticks}");
        line.flush();
        let result = match run::<T>(mode, ticks, timed::<T>) {
            Ok(result) => result,
            Err(e) => fail(format_args!("{name}: invalid configuration: {e}")),
        };
        let g = result.tracker_gain;
        let _ = write!(
            line,
            "result {name} ticks {} gains {:?} {:?} {:?} rms {:?} saturated {} faults {}",
            result.ticks, g[0], g[1], g[2], result.rms_error_deg, result.saturated_ticks, result.fault_ticks
        );
        line.flush();
        result
    }

    /// The stress run (saturation, guards, bad input) for `mode`: its ticks, then the number of
    /// ticks that showed each condition.
    fn stress<T: Scalar>(line: &mut Line, name: &str, mode: Mode) {
        let _ = write!(line, "run {name} {}", 3 * SEGMENT_TICKS);
        line.flush();
        let c = match run_stress::<T>(mode, timed::<T>) {
            Ok(counts) => counts,
            Err(e) => fail(format_args!("{name}: invalid configuration: {e}")),
        };
        let _ = write!(
            line,
            "stress {name} ticks {} saturated {} tracker-guard {} optimizer-guard {} \
             measurement-fault {} reference-fault {} holding {} neutral {}",
            c.ticks,
            c.saturated,
            c.tracker_guard,
            c.optimizer_guard,
            c.measurement_fault,
            c.reference_fault,
            c.holding,
            c.neutral
        );
        line.flush();
    }

    #[entry]
    fn main() -> ! {
        static mut LINE: Line = Line::new();
        let line: &mut Line = LINE;

        let _ = write!(line, "adaptrack-fixed 1");
        line.flush();
        let x = SVector::<Fix64, 5>::zeros();
        for _ in 0..CALIBRATION_REGIONS {
            black_box(calibration(&x, Fix64::ZERO));
        }
        let _ = write!(line, "calibration {CALIBRATION_REGIONS}");
        line.flush();

        let sta2 = one::<Fix64>(line, "sta2-i32f32", Mode::TrackerOnly, NOMINAL_TICKS);
        one::<Fix64>(line, "ota2-i32f32", Mode::TrackerAndOptimizer, super::TIMING_TICKS);
        one::<f32>(line, "sta2-f32", Mode::TrackerOnly, super::TIMING_TICKS);
        one::<f32>(line, "ota2-f32", Mode::TrackerAndOptimizer, super::TIMING_TICKS);
        stress::<Fix64>(line, "sta2-i32f32-stress", Mode::TrackerOnly);
        stress::<Fix64>(line, "ota2-i32f32-stress", Mode::TrackerAndOptimizer);
        let _ = write!(line, "done");
        line.flush();
        if sta2.saturated_ticks != 0 || sta2.fault_ticks != 0 {
            fail(format_args!("the STA2 scenario saturated or faulted: {sta2:?}"));
        }
        adaptrack_semihosting::exit(true)
    }

    /// Reports `message` on the semihosting stderr and exits with failure.
    fn fail(message: core::fmt::Arguments<'_>) -> ! {
        adaptrack_semihosting::fail("adaptrack-fixed", message)
    }

    adaptrack_semihosting::fault_handlers!(fail);
}
