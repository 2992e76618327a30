//! `adaptrack-qlqt-f64`: the timing firmware of the Q-learning LQT learner in double precision,
//! for a Cortex-M7 whose FPU computes in double precision (QEMU `mps2-an500`; built with
//! `-C target-cpu=cortex-m7` and the rig's `fpu-f64` feature, which also makes the core's roots
//! the FPU's `vsqrt.f64`). The run is [`adaptrack_timing::qlqt_f64`]: the learner on the wing as
//! host-sim's `run --mode qlqt` runs it, 10 s, with the fault schedule in its last second.
//!
//! Each tick is bracketed by the markers of the instruction-counting plugin, as in the main timing
//! firmware (`src/main.rs`), whose output format this one shares (`t` records carry the status
//! bits and a SysTick count, here 0: the plugin's counts are cross-checked against SysTick by the
//! M4F's run), followed by the learned gain's bit patterns:
//! ```text
//! adaptrack-timing 1
//! calibration 4
//! segment qlqt-f64 nominal 10000
//! t 0 0040:0 0040:0 ...
//! ...
//! digest 1a2b3c4d
//! gain 3fd8f5... (7 numbers, hex bit patterns)
//! done
//! ```
//! On the host, and without the `fpu-f64` feature, this binary is not built
//! (`required-features`).
#![cfg_attr(target_os = "none", no_std, no_main)]
#![deny(unsafe_code)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "adaptrack-qlqt-f64 runs on a Cortex-M7 (thumbv7em-none-eabihf, -C target-cpu=cortex-m7) under QEMU \
         mps2-an500 with the icount plugin: `cargo test -p adaptrack-tests --test on_target -- timing_m7::`"
    );
}

#[cfg(target_os = "none")]
mod firmware {
    use core::fmt::Write as _;
    use core::hint::black_box;

    use adaptrack::qlqt::LearnerReport;
    use adaptrack_timing::DIGEST_START;
    use adaptrack_timing::markers::measured;
    use adaptrack_timing::qlqt_f64::{self, Learner, TICKS};
    use cortex_m_rt::entry;
    use nalgebra::SVector;

    /// Empty regions measured first: the cost of the markers themselves, subtracted by the test.
    const CALIBRATION_REGIONS: u32 = 4;

    /// Ticks per output line.
    const PER_LINE: usize = 25;

    /// One tick between the markers (as the main timing firmware's `timed`).
    #[inline(never)]
    fn timed(learner: &mut Learner, x: &SVector<f64, 5>, reference: f64) -> LearnerReport<f64> {
        measured((learner, x, reference), |(l, x, r)| {
            let report = l.tick(x, r);
            black_box(l);
            report
        })
    }

    /// An empty region with the same marker calls and `black_box` traffic as [`timed`].
    #[inline(never)]
    fn calibration(x: &SVector<f64, 5>, reference: f64) -> f64 {
        measured((x, reference), |(x, r)| r + 0.0 * x[0])
    }

    type Line = adaptrack_semihosting::Line<512>;

    #[entry]
    fn main() -> ! {
        static mut STATUS: [u16; TICKS as usize] = [0; TICKS as usize];
        static mut LINE: Line = Line::new();
        let status: &mut [u16; TICKS as usize] = STATUS;
        let line: &mut Line = LINE;

        let _ = write!(line, "adaptrack-timing 1");
        line.flush();
        let x = SVector::<f64, 5>::zeros();
        for _ in 0..CALIBRATION_REGIONS {
            black_box(calibration(&x, 0.0));
        }
        let _ = write!(line, "calibration {CALIBRATION_REGIONS}");
        line.flush();

        let mut learner = match qlqt_f64::learner() {
            Ok(l) => l,
            Err(e) => fail(format_args!("qlqt-f64: {e}")),
        };
        let mut digest = DIGEST_START;
        qlqt_f64::drive(&mut learner, &mut |l, x, r| timed(l, x, r), &mut |k, report| {
            if let Some(s) = status.get_mut(k as usize) {
                *s = report.status.bits() as u16;
            }
            digest = qlqt_f64::digest(digest, report);
        });

        let _ = write!(line, "segment qlqt-f64 nominal {TICKS}");
        line.flush();
        for (chunk, records) in status.chunks(PER_LINE).enumerate() {
            let _ = write!(line, "t {}", chunk * PER_LINE);
            for s in records {
                let _ = write!(line, " {s:04x}:0");
            }
            line.flush();
        }
        let _ = write!(line, "digest {digest:08x}");
        line.flush();
        let _ = write!(line, "gain");
        for bits in qlqt_f64::gain_bits(&learner) {
            let _ = write!(line, " {bits:016x}");
        }
        line.flush();
        let _ = write!(line, "done");
        line.flush();
        adaptrack_semihosting::exit(true)
    }

    /// Reports `message` on the semihosting stderr and exits with failure.
    fn fail(message: core::fmt::Arguments<'_>) -> ! {
        adaptrack_semihosting::fail("adaptrack-qlqt-f64", message)
    }

    adaptrack_semihosting::fault_handlers!(fail);
}
