//! The firmware binary for `thumbv7em-none-eabihf` (Cortex-M4F): the bare-metal half of the
//! template. Everything board-independent is in the library (`adaptrack_firmware`); this file adds
//! the reset entry, the 1 kHz SysTick task, deadline-overrun counting (the SysTick period is the
//! task's instruction budget, 1 ms at 168 MHz: see `PERIOD`), logging, and the panic and fault
//! handlers.
//!
//! Out of the box it runs the nominal OTA2 scenario on QEMU's `mps2-an386` board, with the wing
//! simulated on the MCU: 10 s of simulated time (10 001 ticks), then it prints the final gains,
//! the RMS tracking error and the timing, and exits through semihosting (status 0, or 1 on a
//! panic or fault, so `cargo run` fails).
//!
//! On the host this file builds to a stub, so that the library's tests can run there.
#![cfg_attr(target_os = "none", no_std, no_main)]
#![deny(unsafe_code)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "adaptrack-firmware runs on thumbv7em-none-eabihf: `cargo run --release` in firmware-template/ \
         boots it on QEMU; `cargo test --target x86_64-unknown-linux-gnu` tests the library on the host"
    );
}

#[cfg(target_os = "none")]
mod firmware {
    use core::cell::RefCell;

    use adaptrack::{Algorithm, Mode};
    use adaptrack_firmware::sim::{DegreesProfile, SimulatedWing};
    use adaptrack_firmware::store::WeightStore;
    use adaptrack_firmware::store::flash::FlashStore;
    use adaptrack_firmware::store::gate::{SaveGate, SavePolicy};
    use adaptrack_firmware::store::sim_flash::SimFlash;
    use adaptrack_firmware::summary::RunSummary;
    use adaptrack_firmware::task::{DeadlineMonitor, WingLoop, period_for_budget};
    use adaptrack_firmware::{
        NOMINAL_TICKS, QEMU_ICOUNT_INSTRUCTIONS_PER_S, TASK_BUDGET_INSTRUCTIONS, TICK_HZ,
    };
    use cortex_m::peripheral::syst::SystClkSource;
    use cortex_m::peripheral::{SCB, SYST};
    use cortex_m_rt::{entry, exception};
    use cortex_m_semihosting::hio;
    use critical_section::Mutex;
    #[cfg(feature = "defmt")]
    use defmt_rtt as _;
    use flexwing::presets::{self, WingController};

    /// The SysTick clock: the processor clock of QEMU's mps2-an386 (25 MHz). On a real board it
    /// comes from the HAL's clock configuration.
    const CORE_CLOCK_HZ: u32 = 25_000_000;

    /// How fast the core executes: under the runner's `-icount shift=0` (`.cargo/config.toml`)
    /// QEMU runs one instruction per nanosecond of virtual time, whatever the board's clock, so
    /// `CORE_CLOCK_HZ / TICK_HZ` would give the task 1 000 000 instructions, about 50 times its
    /// work. On a board: the core clock (about one instruction a cycle).
    const INSTRUCTIONS_PER_S: u64 = QEMU_ICOUNT_INSTRUCTIONS_PER_S;

    /// SysTick counts per tick: the time in which this core executes [`TASK_BUDGET_INSTRUCTIONS`]
    /// (what a 168 MHz Cortex-M4F runs in 1 ms); under QEMU 168 000 ns of virtual time, 4 200
    /// counts. The period is the deadline: a tick whose work exceeds the budget finds SysTick
    /// pending at its end and is counted as an overrun. On a board at 168 MHz the same formula
    /// gives `CORE_CLOCK_HZ / TICK_HZ`.
    const PERIOD: u32 = match period_for_budget(TASK_BUDGET_INSTRUCTIONS, INSTRUCTIONS_PER_S, CORE_CLOCK_HZ) {
        Some(period) => period,
        None => panic!("the task's budget is no SysTick period at this clock"),
    };

    /// Length of a snapshot of the wing controller (f32).
    const IMAGE_LEN: usize = WingController::<f32>::SNAPSHOT_LEN;

    /// A snapshot image of the wing controller.
    type Image = [u8; IMAGE_LEN];

    /// When to keep the learned weights: at most once a second, and only after a second with no
    /// fault, rejection or guard (`SaveGate`'s rule). On a board, make the period minutes: flash
    /// wears out (see README.md).
    const SAVE_POLICY: SavePolicy = SavePolicy::new(TICK_HZ, TICK_HZ);

    /// The flash the weights are kept in: QEMU's board has none to write, so a simulated NOR
    /// flash in RAM (two 1 KiB pages of two records each, 4-byte words) stands in for it. It runs
    /// the same `FlashStore` code as a board's internal flash, page erases included.
    type Flash = SimFlash<2048, 4, 1024>;

    /// The weight store.
    type Store = FlashStore<&'static mut Flash>;

    /// Everything the control task owns. Built in `main`, then lent to the SysTick handler.
    struct App {
        task: WingLoop,
        wing: SimulatedWing,
        reference: DegreesProfile,
        deadline: DeadlineMonitor,
        /// Says when the weights are worth a snapshot (runs in the tick, costs a few integer ops).
        gate: SaveGate,
        /// The true tracking error of the simulated plant (the harness's measurement, not the
        /// controller's): f64 roll against the f64 reference, as host-sim measures it.
        truth: flexwing::RmsAccumulator,
    }

    /// Hands the application from `main` to the SysTick handler (taken on its first run).
    static HANDOFF: Mutex<RefCell<Option<&'static mut App>>> = Mutex::new(RefCell::new(None));

    /// The run's summary and the final snapshot (if the weights were accepted: see
    /// [`SAVE_POLICY`]), handed back by the SysTick handler after the last tick.
    static FINISHED: Mutex<RefCell<Option<Finished>>> = Mutex::new(RefCell::new(None));

    /// What the last tick hands back: the summary and the final snapshot, if accepted.
    type Finished = (RunSummary, Option<Image>);

    /// A periodic snapshot taken by the SysTick handler, for `main` to write to the store in the
    /// background (on a board, flash writes are far too slow for the 1 kHz task).
    static PENDING_IMAGE: Mutex<RefCell<Option<Image>>> = Mutex::new(RefCell::new(None));

    #[entry]
    fn main() -> ! {
        // cortex-m-rt turns these into `&'static mut`, safely (`main` runs once).
        static mut APP: Option<App> = None;
        static mut FLASH: Flash = Flash::new();

        logger::init();
        let mut store: Store = match FlashStore::new(FLASH, IMAGE_LEN) {
            Ok(store) => store,
            Err((_, error)) => fail(format_args!("weight store does not fit the flash: {error}")),
        };
        let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let mut controller = match WingController::<f32>::try_new(config) {
            Ok(controller) => controller,
            Err(error) => fail(format_args!("invalid controller configuration: {error}")),
        };
        // Come back with what was learned before the reset, if the store holds a valid image.
        let mut image = [0u8; IMAGE_LEN];
        match store.load(&mut image) {
            Ok(Some(_)) => match controller.restore(&image) {
                Ok(()) => {
                    controller.restart();
                    adaptrack::info!("restored the learned weights from the store");
                }
                Err(error) => {
                    adaptrack::warn!("stored weights rejected ({}); starting from the preset", error)
                }
            },
            Ok(None) => adaptrack::info!("no stored weights; starting from the preset"),
            Err(error) => adaptrack::warn!("weight store unreadable ({}); starting from the preset", error),
        }
        adaptrack::info!(
            "adaptrack firmware: nominal OTA2, f32 controller, {} ticks at {} Hz",
            NOMINAL_TICKS,
            TICK_HZ
        );
        let app = APP.insert(App {
            task: WingLoop::new(controller),
            wing: SimulatedWing::nominal(),
            reference: DegreesProfile::nominal(),
            deadline: DeadlineMonitor::new(PERIOD),
            gate: SaveGate::new(SAVE_POLICY),
            truth: flexwing::RmsAccumulator::new(),
        });
        critical_section::with(|cs| HANDOFF.borrow_ref_mut(cs).replace(app));

        let Some(mut core) = cortex_m::Peripherals::take() else {
            fail(format_args!("core peripherals already taken"))
        };
        start_tick(&mut core.SYST);

        let mut saved = 0u32;
        loop {
            // Check and sleep with interrupts masked: a tick that becomes pending after the check
            // still wakes the WFI (and runs when the critical section ends), so no wake-up is lost.
            let (finished, pending) = critical_section::with(|cs| {
                let finished = FINISHED.borrow_ref_mut(cs).take();
                let pending = PENDING_IMAGE.borrow_ref_mut(cs).take();
                if finished.is_none() && pending.is_none() {
                    cortex_m::asm::wfi();
                }
                (finished, pending)
            });
            // The flash writes (and page erases) happen here, in the idle loop, never in the tick.
            if let Some(image) = pending {
                match store.save(&image) {
                    Ok(()) => saved += 1,
                    Err(error) => adaptrack::warn!("could not store a snapshot: {}", error),
                }
            }
            if let Some((summary, final_image)) = finished {
                core.SYST.disable_interrupt();
                core.SYST.disable_counter();
                adaptrack::info!(
                    "done: rms {} deg, {} overruns, max tick {} of {} counts",
                    summary.rms_error_deg,
                    summary.overruns,
                    summary.max_tick_counts,
                    summary.period_counts
                );
                // On shutdown: store the final weights (if accepted), then check that they would
                // restore.
                match final_image.map(|image| store.save(&image)) {
                    Some(Ok(())) => saved += 1,
                    Some(Err(error)) => adaptrack::warn!("could not store the final snapshot: {}", error),
                    None => {
                        adaptrack::warn!("final weights not accepted (fault or rejection in the last second)")
                    }
                }
                let restore_ok = restore_check(&mut store, &summary);
                adaptrack::info!(
                    "{} snapshots stored (newest record {:?}); restore check {}",
                    saved,
                    store.newest_sequence().ok().flatten(),
                    restore_ok
                );
                let summary = RunSummary {
                    stack_bytes: stack_high_water(),
                    snapshots_saved: saved,
                    restore_check_ok: restore_ok,
                    ..summary
                };
                if let Ok(mut out) = hio::hstdout() {
                    // The output is best effort: a lost line must not turn a good run into a failure.
                    let _ = summary.write(&mut out);
                }
                adaptrack_semihosting::exit(restore_ok);
            }
        }
    }

    /// What a reboot would do: load the stored image into a fresh controller, restore it, and
    /// compare the learned gains with the ones the run ended with.
    fn restore_check(store: &mut impl WeightStore, summary: &RunSummary) -> bool {
        let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let Ok(mut fresh) = WingController::<f32>::try_new(config) else { return false };
        let mut image = [0u8; IMAGE_LEN];
        if !matches!(store.load(&mut image), Ok(Some(IMAGE_LEN))) || fresh.restore(&image).is_err() {
            return false;
        }
        fresh.tracker_gain().iter().zip(&summary.tracker_gain).all(|(a, b)| a.to_bits() == b.to_bits())
            && fresh
                .optimizer_gain()
                .iter()
                .zip(&summary.optimizer_gain)
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }

    /// SysTick from the processor clock, one interrupt every [`PERIOD`] counts (one tick of the
    /// 1 kHz task at 168 MHz: see [`PERIOD`]), interrupt enabled.
    fn start_tick(syst: &mut SYST) {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(PERIOD - 1);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
    }

    /// The 1 kHz control task: sensor read, controller tick, actuator write, then the deadline
    /// check. The work of one tick is [`WingLoop::step`]; this handler adds the timing.
    #[exception]
    fn SysTick() {
        static mut APP: Option<&'static mut App> = None;

        if APP.is_none() {
            *APP = critical_section::with(|cs| HANDOFF.borrow_ref_mut(cs).take());
        }
        let Some(app) = APP.as_deref_mut() else { return };
        if app.task.stats().ticks >= NOMINAL_TICKS {
            return; // the run is over; `main` stops the timer
        }

        // The harness measures the true error before the controller acts on this sample.
        app.truth.push(flexwing::roll_error_deg(app.reference.peek_rad(), &app.wing.state()));
        let outcome = {
            let (mut sensor, mut bar) = app.wing.split();
            app.task.step(&mut sensor, &mut app.reference, &mut bar)
        };

        // Deadline: read the counter first, then whether it has wrapped again since this period
        // began (SysTick pending while its handler is active). The other order could miss an
        // overrun that happens between the two reads.
        let current = SYST::get_current();
        let overran = SCB::is_pendst_pending();
        app.deadline.record(current, overran);

        let stats = *app.task.stats();
        if overran {
            adaptrack::warn!(
                "tick {} overran its deadline ({} so far)",
                stats.ticks,
                app.deadline.overruns()
            );
        }
        if let Some(kind) = outcome.sensor_error {
            adaptrack::warn!("tick {}: sensor error {:?}", stats.ticks, kind);
        }
        if let Some(kind) = outcome.actuator_error {
            adaptrack::warn!("tick {}: actuator error {:?}", stats.ticks, kind);
        }
        if let Some(kind) = outcome.reference_error {
            adaptrack::warn!("tick {}: reference error {:?}", stats.ticks, kind);
        }
        if stats.ticks % TICK_HZ == 1 {
            adaptrack::info!(
                "t = {} s: e = {} deg, U_T = {}, C = {}, status {}",
                (stats.ticks - 1) / TICK_HZ,
                outcome.report.tracking_error,
                outcome.report.command[0],
                outcome.report.tracker_command,
                outcome.report.status
            );
        }

        // Offer the weights to the idle loop when the gate accepts them (the last tick's snapshot
        // goes with the summary instead).
        if app.gate.observe(outcome.report.status) && stats.ticks < NOMINAL_TICKS {
            let mut image = [0u8; IMAGE_LEN];
            if app.task.controller().snapshot(&mut image).is_ok() {
                critical_section::with(|cs| PENDING_IMAGE.borrow_ref_mut(cs).replace(image));
            }
        }

        if stats.ticks == NOMINAL_TICKS {
            let controller = app.task.controller();
            let mut tracker_gain = [0.0; 3];
            tracker_gain.iter_mut().zip(controller.tracker_gain().iter()).for_each(|(o, g)| *o = *g);
            let mut optimizer_gain = [0.0; 5];
            optimizer_gain.iter_mut().zip(controller.optimizer_gain().iter()).for_each(|(o, g)| *o = *g);
            let summary = RunSummary {
                tracker_gain,
                optimizer_gain,
                rms_error_deg: app.truth.rms(),
                rms_error_seen_deg: stats.rms_error_deg(),
                ticks: stats.ticks,
                overruns: app.deadline.overruns(),
                fault_ticks: stats.fault_ticks,
                io_errors: stats.sensor_errors + stats.reference_errors + stats.actuator_errors,
                period_counts: app.deadline.period(),
                max_tick_counts: app.deadline.max_used(),
                mean_tick_counts: app.deadline.mean_used(),
                timer_hz: CORE_CLOCK_HZ,
                stack_bytes: 0, // measured by `main` once the timer is stopped
                snapshots_saved: 0,
                restore_check_ok: false,
            };
            let mut image = [0u8; IMAGE_LEN];
            let image = (app.gate.is_quiet() && controller.snapshot(&mut image).is_ok()).then_some(image);
            critical_section::with(|cs| FINISHED.borrow_ref_mut(cs).replace((summary, image)));
        }
    }

    /// The deepest the stack has been since reset, in bytes: cortex-m-rt's `paint-stack` filled
    /// the stack region with `STACK_PAINT_VALUE` before `main`; the lowest word that no longer holds
    /// it marks the high-water line.
    #[allow(unsafe_code)]
    fn stack_high_water() -> u32 {
        unsafe extern "C" {
            static _stack_start: u32;
            static _stack_end: u32;
        }
        let top = (&raw const _stack_start) as usize;
        let bottom = (&raw const _stack_end) as usize;
        let mut p = bottom;
        // SAFETY: every word in `_stack_end .. _stack_start` is RAM reserved for the stack (the
        // linker script says so); reading it, even the part not in use, has no side effect.
        while p < top
            && unsafe { core::ptr::read_volatile(p as *const u32) } == cortex_m_rt::STACK_PAINT_VALUE
        {
            p += 4;
        }
        (top - p) as u32
    }

    /// Reports `message` on the semihosting stderr (after a line through the log shim) and exits
    /// with failure; a failure while reporting exits at once (`adaptrack_semihosting::fail_after`).
    fn fail(message: core::fmt::Arguments<'_>) -> ! {
        adaptrack_semihosting::fail_after(
            || adaptrack::error!("fatal error; exiting with failure"),
            "adaptrack-firmware",
            message,
        )
    }

    adaptrack_semihosting::fault_handlers!(fail);

    /// The `log` back end of adaptrack's logging shim: each record becomes one semihosting line,
    /// readable under QEMU (or a debugger) without a decoder.
    #[cfg(feature = "log")]
    mod logger {
        use cortex_m_semihosting::hprintln;

        struct Semihosting;

        impl log::Log for Semihosting {
            fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
                metadata.level() <= log::max_level()
            }

            fn log(&self, record: &log::Record<'_>) {
                if self.enabled(record.metadata()) {
                    hprintln!("[{:<5}] {}", record.level(), record.args());
                }
            }

            fn flush(&self) {}
        }

        static LOGGER: Semihosting = Semihosting;

        /// Installs the semihosting logger at level Info.
        pub fn init() {
            if log::set_logger(&LOGGER).is_ok() {
                log::set_max_level(log::LevelFilter::Info);
            }
        }
    }

    /// Without the `log` feature there is nothing to install (defmt-rtt, or no logging).
    #[cfg(not(feature = "log"))]
    mod logger {
        pub fn init() {}
    }
}
