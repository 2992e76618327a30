//! # adaptrack-firmware
//!
//! The board-independent half of the adaptrack firmware template: everything here is `no_std`,
//! safe, and builds (and is unit-tested) on the host as well as on `thumbv7em-none-eabihf`. The
//! binary (`src/main.rs`) adds only what is bare-metal: the reset entry, the 1 kHz SysTick task,
//! deadline-overrun counting (its period is the task's budget, [`TASK_BUDGET_INSTRUCTIONS`]), the
//! semihosting logger and the panic/fault handlers.
//!
//! - [`hal`]: the controller's I/O as traits in the style of embedded-hal 1.0 (`ErrorType` plus
//!   `Error::kind()`): the control-bar actuator [`hal::actuator::ControlBar`], the state sensor
//!   [`hal::sensor::StateSensor`] (X = `[v_l, p, r, phi, psi]` for the wing) and the reference
//!   source [`hal::reference::ReferenceSource`].
//! - [`pwm`]: a [`hal::actuator::ControlBar`] on any `embedded_hal::pwm::SetDutyCycle` channel,
//!   clamping the command to the bar's limits and scaling it to `max_duty_cycle()`.
//! - [`sim`]: the paper's flexible wing (the `flexwing` crate, f64) behind the sensor and
//!   actuator traits, and the scenario's reference, so that the whole closed loop runs on the MCU.
//! - [`task`]: the body of the 1 kHz task (read, tick, write) and the run's statistics.
//! - [`summary`]: the end-of-run report, readable and machine-readable (exact bit patterns).
//! - [`store`]: persisting the learned weights across resets and power loss
//!   ([`store::WeightStore`]; [`store::flash::FlashStore`] on any embedded-storage `NorFlash`;
//!   [`store::sim_flash::SimFlash`], the RAM flash QEMU uses; [`store::gate::SaveGate`], which
//!   snapshots to keep).
//!
//! A real board replaces [`sim`] with drivers implementing the [`hal`] traits; [`task`] and the
//! binary's timing code stay as they are.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod hal;
pub mod pwm;
pub mod sim;
pub mod store;
pub mod summary;
pub mod task;

/// Number of states of the wing's lateral model, `X = [v_l, p, r, phi, psi]`.
pub const WING_STATES: usize = flexwing::STATES;

/// Sample rate of the control task, Hz (the paper's Ts = 1 ms).
pub const TICK_HZ: u32 = 1_000;

/// The whole 1 kHz task's budget per tick, instructions: 1 ms of a 168 MHz Cortex-M4F (such as
/// the STM32F407) at one instruction a cycle, issue 17's absolute goal (`M4F_1MS` in
/// `tests/src/goals.rs`). The binary's SysTick period is this budget ([`task::period_for_budget`]),
/// so its overrun count is the count of ticks over budget; `tests/tests/on_target/firmware_qemu.rs`
/// checks the period it reports against the goal.
pub const TASK_BUDGET_INSTRUCTIONS: u32 = 168_000;

/// Instructions per second of virtual time under QEMU's `-icount shift=0` (one a nanosecond), the
/// runner's setting in `.cargo/config.toml`.
pub const QEMU_ICOUNT_INSTRUCTIONS_PER_S: u64 = 1_000_000_000;

/// Number of samples of the nominal scenario: `n + 1` ticks for `t = 0 .. 10 s` inclusive.
pub const NOMINAL_TICKS: u32 = 10_001;
