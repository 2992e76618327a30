//! adaptrack on a real board: the STM32F429I-DISC1 (STM32F429ZIT6, Cortex-M4F at 168 MHz, 2 MiB
//! of dual-bank flash), on stm32f4xx-hal 0.23 and RTIC 2. **Built in CI, never run there** (no
//! board, no probe); the QEMU template (`firmware-template/`) is the tested path.
//!
//! - The 1 kHz task is an RTIC hardware task on TIM2's update interrupt (priority 2): sensor
//!   read, `controller.tick`, PWM write (`ClosedLoop::step` from the template's library), then
//!   the deadline check (TIM2's update flag set again means the next period has begun) and the
//!   [`SaveGate`] (a snapshot only after a second with no fault, rejection or guard, at most every
//!   [`SAVE_PERIOD_TICKS`]).
//! - The control bar is TIM9 channel 1 on PE5 at 50 Hz (a servo: 1 ms .. 2 ms for the bar's
//!   travel) through `PwmControlBar`; the HAL's `PwmChannel` implements embedded-hal 1.0's
//!   `SetDutyCycle`.
//! - The state sensor is a placeholder on the board's gyroscope over SPI5 (PF7, PF8, PF9; chip
//!   select PC1): see [`gyro`]. Replace it with a real estimator.
//! - The weights live in the last two 128 KiB sectors of flash bank 2 (kept out of `memory.x`),
//!   through `FlashStore` on the HAL's `NorFlash`. Saves run in the RTIC idle loop, never in the
//!   tick. On this chip, erasing or programming bank 2 does not stall code running from bank 1
//!   (read-while-write between the banks), so the 1 kHz task keeps its deadline while a sector
//!   erase (seconds) runs in the background. On a single-bank STM32F4 (F401, F405/407, F411,
//!   F446) every flash access stalls during an erase: there, defer the saves that
//!   `FlashStore::next_save_erases` flags to a moment when the controller may stop.
//! - Logging with defmt over RTT; panics print through panic-probe. `cargo run --release` flashes
//!   the board with probe-rs (`.cargo/config.toml`).
#![no_std]
#![no_main]

use defmt_rtt as _;
use panic_probe as _;

mod gyro;

/// Ticks between two saves of the weights, at most: 10 minutes. Each save is one 412-byte record;
/// a 128 KiB sector takes 318 of them before the log moves to the other sector and erases it, so
/// at this period each sector is erased about once every 4.4 days (the STM32F4 guarantees 10 000
/// erase cycles per sector).
pub const SAVE_PERIOD_TICKS: u32 = 600 * adaptrack_firmware::TICK_HZ;

#[rtic::app(device = stm32f4xx_hal::pac, peripherals = true)]
mod app {
    use adaptrack::safety::CommandRange;
    use adaptrack::{Algorithm, Mode};
    use adaptrack_firmware::TICK_HZ;
    use adaptrack_firmware::hal::actuator::BarLimits;
    use adaptrack_firmware::pwm::{DutySpan, PwmControlBar};
    use adaptrack_firmware::sim::DegreesProfile;
    use adaptrack_firmware::store::flash::{FlashRegion, FlashStore};
    use adaptrack_firmware::store::gate::{SaveGate, SavePolicy};
    use adaptrack_firmware::store::{Error as _, WeightStore};
    use adaptrack_firmware::task::WingLoop;
    use cortex_m::peripheral::DWT;
    use flexwing::presets::{self, WingController};
    use nalgebra::SVector;
    use stm32f4xx_hal::flash::{FlashExt, LockedFlash};
    use stm32f4xx_hal::gpio::{Output, PC1};
    use stm32f4xx_hal::pac::{SPI5, TIM2, TIM9};
    use stm32f4xx_hal::prelude::*;
    use stm32f4xx_hal::rcc::Config;
    use stm32f4xx_hal::spi::{Mode as SpiMode, Phase, Polarity, Spi};
    use stm32f4xx_hal::timer::{CounterHz, Event, Flag, PwmChannel};

    use super::SAVE_PERIOD_TICKS;
    use crate::gyro::GyroPlaceholder;

    /// The core clock (from the 8 MHz HSE the on-board ST-LINK provides).
    const SYSCLK_HZ: u32 = 168_000_000;
    /// The bar's travel in controller units, also the controller's saturation limits.
    const BAR: (f32, f32) = (-0.35, 0.35);
    /// Where the weights are kept: sectors 22 and 23 (bank 2), offsets from 0x0800_0000.
    const STORE_START: u32 = 0x1C_0000;
    const STORE_LEN: u32 = 0x4_0000;
    /// Length of a snapshot of the wing controller (f32).
    const IMAGE_LEN: usize = WingController::<f32>::SNAPSHOT_LEN;
    type Image = [u8; IMAGE_LEN];

    type Bar = PwmControlBar<PwmChannel<TIM9, 0>>;
    type Gyro = GyroPlaceholder<Spi<SPI5>, PC1<Output>>;

    /// Everything the 1 kHz task owns.
    pub struct Control {
        task: WingLoop,
        sensor: Gyro,
        bar: Bar,
        reference: DegreesProfile,
        gate: SaveGate,
        timer: CounterHz<TIM2>,
        overruns: u32,
        max_cycles: u32,
    }

    #[shared]
    struct Shared {
        /// A snapshot for the idle loop to write to flash.
        pending: Option<Image>,
    }

    #[local]
    struct Local {
        control: Control,
        flash: LockedFlash,
    }

    #[init]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        let mut core = cx.core;
        let mut rcc = dp.RCC.freeze(Config::hse(8.MHz()).sysclk(SYSCLK_HZ.Hz()));
        core.DCB.enable_trace();
        core.DWT.enable_cycle_counter();

        // The controller, with the bar's travel as its saturation limits.
        let mut config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.actuator.limits =
            Some(CommandRange { lower: SVector::from([BAR.0]), upper: SVector::from([BAR.1]) });
        let mut controller = match WingController::<f32>::try_new(config) {
            Ok(controller) => controller,
            Err(error) => defmt::panic!("invalid controller configuration: {}", error),
        };

        // Come back with the weights learned before the reset, if flash holds a valid record.
        let mut flash = LockedFlash::new(dp.FLASH);
        let mut image = [0u8; IMAGE_LEN];
        match with_store(&mut flash, |store| store.load(&mut image)) {
            Some(Ok(Some(_))) => match controller.restore(&image) {
                Ok(()) => {
                    controller.restart();
                    defmt::info!("restored the learned weights from flash");
                }
                Err(error) => defmt::warn!("stored weights rejected ({}); starting from the preset", error),
            },
            Some(Ok(None)) => defmt::info!("no stored weights; starting from the preset"),
            Some(Err(error)) => {
                defmt::warn!("weight store unreadable ({}); starting from the preset", error.kind())
            }
            None => defmt::warn!("weight store does not fit the flash"),
        }

        // The control bar: TIM9 channel 1 on PE5, 50 Hz, 1 ms .. 2 ms.
        let gpioe = dp.GPIOE.split(&mut rcc);
        let (_, (ch1, ..)) = dp.TIM9.pwm_hz(50.Hz(), &mut rcc);
        let mut ch1 = ch1.with(gpioe.pe5);
        ch1.enable();
        let (Some(limits), Some(span)) = (BarLimits::new(BAR.0, BAR.1), DutySpan::new(0.05, 0.10)) else {
            defmt::panic!("bar limits")
        };
        let Ok(bar) = PwmControlBar::with_span(ch1, limits, span) else { defmt::panic!("bar limits") };

        // The placeholder sensor: the gyro on SPI5, mode 3, 5.25 MHz.
        let gpiof = dp.GPIOF.split(&mut rcc);
        let gpioc = dp.GPIOC.split(&mut rcc);
        let mode = SpiMode { polarity: Polarity::IdleHigh, phase: Phase::CaptureOnSecondTransition };
        let spi =
            dp.SPI5.spi((Some(gpiof.pf7), Some(gpiof.pf8), Some(gpiof.pf9)), mode, 5250.kHz(), &mut rcc);
        let cs = gpioc.pc1.into_push_pull_output_in_state(true.into());
        let (sensor, started) = GyroPlaceholder::new(spi, cs);
        if let Err(error) = started {
            defmt::warn!("gyro not started ({}); the tick will report sensor errors", error);
        }

        // The 1 kHz task: TIM2's update interrupt.
        let mut timer = dp.TIM2.counter_hz(&mut rcc);
        if timer.start(TICK_HZ.Hz()).is_err() {
            defmt::panic!("TIM2 cannot run at {} Hz", TICK_HZ);
        }
        timer.listen(Event::Update);
        defmt::info!("adaptrack on STM32F429I-DISC1: OTA2, f32 controller, {} Hz", TICK_HZ);

        let control = Control {
            task: WingLoop::new(controller),
            sensor,
            bar,
            reference: DegreesProfile::nominal(),
            gate: SaveGate::new(SavePolicy::new(SAVE_PERIOD_TICKS, TICK_HZ)),
            timer,
            overruns: 0,
            max_cycles: 0,
        };
        (Shared { pending: None }, Local { control, flash })
    }

    /// The 1 kHz control task.
    #[task(binds = TIM2, priority = 2, local = [control], shared = [pending])]
    fn tick(mut cx: tick::Context) {
        let start = DWT::cycle_count();
        let c = &mut *cx.local.control;
        c.timer.clear_flags(Flag::Update);
        let outcome = c.task.step(&mut c.sensor, &mut c.reference, &mut c.bar);

        // Deadline: the update flag set again while this task runs means the next period began.
        let cycles = DWT::cycle_count().wrapping_sub(start);
        c.max_cycles = c.max_cycles.max(cycles);
        if c.timer.flags().contains(Flag::Update) {
            c.overruns += 1;
            defmt::warn!("tick overran its deadline ({} so far)", c.overruns);
        }

        // Offer accepted weights to the idle loop; the flash write happens there.
        if c.gate.observe(outcome.report.status) {
            let mut image = [0u8; IMAGE_LEN];
            if c.task.controller().snapshot(&mut image).is_ok() {
                cx.shared.pending.lock(|pending| *pending = Some(image));
            }
        }

        let stats = c.task.stats();
        if stats.ticks % TICK_HZ == 0 {
            defmt::info!(
                "t = {} s: e = {}, U_T = {}, status {}, worst tick {} cycles, {} overruns, {} sensor errors",
                stats.ticks / TICK_HZ,
                outcome.report.tracking_error,
                outcome.report.command[0],
                outcome.report.status,
                c.max_cycles,
                c.overruns,
                stats.sensor_errors
            );
        }
    }

    /// The background: writes offered snapshots to flash (a sector erase takes seconds; the tick
    /// preempts it), otherwise sleeps until the next interrupt.
    #[idle(local = [flash], shared = [pending])]
    fn idle(mut cx: idle::Context) -> ! {
        loop {
            match cx.shared.pending.lock(|pending| pending.take()) {
                Some(image) => match with_store(cx.local.flash, |store| store.save(&image)) {
                    Some(Ok(())) => defmt::info!("learned weights saved to flash"),
                    Some(Err(error)) => defmt::warn!("could not save the weights: {}", error.kind()),
                    None => defmt::warn!("weight store does not fit the flash"),
                },
                // (With a debug probe attached, sleeping may need DBGMCU's DBG_SLEEP bit; probe-rs
                // usually manages.)
                None => cortex_m::asm::wfi(),
            }
        }
    }

    /// Runs `f` on the weight store over the flash, unlocked for the call (locked again when the
    /// HAL's `UnlockedFlash` is dropped). `None` if the store does not fit the region.
    fn with_store<R>(
        flash: &mut LockedFlash,
        f: impl FnOnce(&mut FlashStore<FlashRegion<&mut stm32f4xx_hal::flash::UnlockedFlash<'_>>>) -> R,
    ) -> Option<R> {
        let mut unlocked = flash.unlocked();
        let region = FlashRegion::new(&mut unlocked, STORE_START, STORE_LEN).ok()?;
        let mut store = FlashStore::new(region, IMAGE_LEN).ok()?;
        Some(f(&mut store))
    }
}
