//! The timing firmware for `thumbv7em-none-eabihf` (Cortex-M4F, QEMU `mps2-an386`).
//!
//! Runs every segment of every run of the library (`adaptrack_timing::Run`), and brackets each
//! controller `tick` with two marker functions, `adaptrack_tick_begin` and
//! `adaptrack_tick_end`. Under QEMU with the instruction-counting plugin
//! (`../icount-plugin/`), each begin/end pair yields the exact number of instructions executed
//! between them; this firmware prints, for every tick in the same order, the tick's status bits
//! and the SysTick counts it took (an independent, coarser measure: with `-icount shift=0` one
//! count of the 25 MHz SysTick is 40 instructions), so that the test can match each count with
//! what the tick did.
//!
//! Output (semihosting stdout), one record per line:
//! ```text
//! adaptrack-timing 1
//! calibration 4                     <- 4 empty regions (markers only) come first
//! segment sta1 steady 1000          <- the next 1000 regions are this segment's ticks
//! t 0 0040:12 0000:11 ...           <- from tick 0: status bits (hex) : SysTick counts, 25 per line
//! ...
//! done
//! ```
//! It exits through semihosting with status 0 (or 1 on a panic, fault or invalid configuration).
//!
//! On the host this file builds to a stub.
#![cfg_attr(target_os = "none", no_std, no_main)]
#![deny(unsafe_code)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "adaptrack-timing runs on thumbv7em-none-eabihf under QEMU with the icount plugin: \
         `bash scripts/ci.sh rigs` (repository root) builds and runs it"
    );
}

#[cfg(target_os = "none")]
mod firmware {
    use core::cell::Cell;
    use core::fmt::Write as _;
    use core::hint::black_box;

    use adaptrack::TickReport;
    use adaptrack_timing::markers::measured;
    use adaptrack_timing::{
        DIGEST_START, Plant, Run, RunController, SEGMENT_TICKS, Segment, SegmentVisitor, digest, drive,
        with_segment,
    };
    use cortex_m::peripheral::SYST;
    use cortex_m::peripheral::syst::SystClkSource;
    use cortex_m_rt::entry;
    use nalgebra::SVector;

    /// Empty regions measured first: the cost of the markers themselves, subtracted by the test.
    const CALIBRATION_REGIONS: u32 = 4;

    /// Ticks per output line.
    const PER_LINE: usize = 25;

    /// One tick between the markers. `black_box` keeps the compiler from moving any of the tick's
    /// work (loads of the controller and inputs, stores of its state and report) across a marker.
    #[inline(never)]
    fn timed<const N: usize, C: RunController<N>>(
        controller: &mut C,
        x: &SVector<f32, N>,
        reference: f32,
    ) -> TickReport<f32, 1> {
        measured((controller, x, reference), |(c, x, r)| {
            let report = c.tick(x, r);
            black_box(c);
            report
        })
    }

    /// An empty region with the same marker calls and `black_box` traffic as [`timed`].
    #[inline(never)]
    fn calibration(x: &SVector<f32, 5>, reference: f32) -> f32 {
        measured((x, reference), |(x, r)| r + 0.0 * x[0])
    }

    /// A line of output, built in RAM and written with one semihosting call.
    type Line = adaptrack_semihosting::Line<512>;

    /// The per-tick record of a segment: status bits and SysTick counts, and the digest of its
    /// commands.
    struct Records {
        status: [u16; SEGMENT_TICKS as usize],
        systick: [u32; SEGMENT_TICKS as usize],
        digest: u32,
    }

    fn print_segment(line: &mut Line, run: Run, segment: Segment, records: &Records) {
        let _ = write!(line, "segment {} {} {}", run.label(), segment.label(), SEGMENT_TICKS);
        line.flush();
        for (chunk, (status, systick)) in
            records.status.chunks(PER_LINE).zip(records.systick.chunks(PER_LINE)).enumerate()
        {
            let _ = write!(line, "t {}", chunk * PER_LINE);
            for (s, c) in status.iter().zip(systick) {
                let _ = write!(line, " {s:04x}:{c}");
            }
            line.flush();
        }
        let _ = write!(line, "digest {:08x}", records.digest);
        line.flush();
    }

    /// The firmware's [`SegmentVisitor`]: measures each segment it is handed into the records.
    struct Measure<'a>(&'a mut Records);

    impl SegmentVisitor for Measure<'_> {
        fn visit<const N: usize, C: RunController<N>, P: Plant<N>>(&mut self, controller: C, plant: P) {
            measure(controller, plant, self.0);
        }
    }

    /// Runs one segment with the markers around each tick, filling `records`.
    fn measure<const N: usize, C: RunController<N>, P: Plant<N>>(
        mut controller: C,
        mut plant: P,
        records: &mut Records,
    ) {
        let counts = Cell::new(0u32);
        records.digest = DIGEST_START;
        drive(
            &mut controller,
            &mut plant,
            &mut |c, x, r| {
                let start = SYST::get_current();
                let report = timed(c, x, r);
                let stop = SYST::get_current();
                counts.set(start.wrapping_sub(stop) & 0x00ff_ffff);
                report
            },
            &mut |k, report| {
                let k = k as usize;
                if let Some(s) = records.status.get_mut(k) {
                    *s = report.status.bits() as u16;
                }
                if let Some(s) = records.systick.get_mut(k) {
                    *s = counts.get();
                }
                records.digest = digest(records.digest, report);
            },
        );
    }

    #[entry]
    fn main() -> ! {
        static mut RECORDS: Records =
            Records { status: [0; SEGMENT_TICKS as usize], systick: [0; SEGMENT_TICKS as usize], digest: 0 };
        static mut LINE: Line = Line::new();
        let records: &mut Records = RECORDS;
        let line: &mut Line = LINE;

        let Some(mut core) = cortex_m::Peripherals::take() else {
            fail(format_args!("core peripherals already taken"))
        };
        // SysTick free-running from the core clock, no interrupt: with -icount shift=0 it counts
        // one per 40 instructions.
        core.SYST.set_clock_source(SystClkSource::Core);
        core.SYST.set_reload(0x00ff_ffff);
        core.SYST.clear_current();
        core.SYST.enable_counter();

        let _ = write!(line, "adaptrack-timing 1");
        line.flush();
        let x = SVector::<f32, 5>::zeros();
        for _ in 0..CALIBRATION_REGIONS {
            black_box(calibration(&x, 0.0));
        }
        let _ = write!(line, "calibration {CALIBRATION_REGIONS}");
        line.flush();

        for run in Run::ALL {
            for segment in Segment::ALL {
                if let Err(e) = with_segment(run, segment, &mut Measure(records)) {
                    fail(format_args!("{} {}: {e}", run.label(), segment.label()));
                }
                print_segment(line, run, segment, records);
            }
        }
        let _ = write!(line, "done");
        line.flush();
        adaptrack_semihosting::exit(true)
    }

    /// Reports `message` on the semihosting stderr and exits with failure.
    fn fail(message: core::fmt::Arguments<'_>) -> ! {
        adaptrack_semihosting::fail("adaptrack-timing", message)
    }

    adaptrack_semihosting::fault_handlers!(fail);
}
