//! Absolute per-tick goals (issue 17), in instructions: fixed targets that a tick may not exceed,
//! whatever its measured budget (the ratchet) says. Counted under QEMU at one instruction a cycle,
//! so "1 ms at 168 MHz" is 168 000 instructions.

/// 1 ms at 168 MHz (a Cortex-M4F such as the STM32F407): every Cortex-M4F run's goal, and the
/// firmware template's whole 1 kHz task's deadline: its SysTick period under QEMU is this many
/// instructions (`TASK_BUDGET_INSTRUCTIONS`), so each tick over it is an overrun.
pub const M4F_1MS: u64 = 168_000;

/// The paper's OTA2 controller (robust preset, `f32`) on the Cortex-M4F.
pub const OTA2_GOAL: u64 = 2_000;

/// 1 ms at the clock README.md's Timing section quotes for each fixed-point controller: STA2 and
/// OTA2 on the Cortex-M3 at 28 and 74 MHz, on the Cortex-M0 at 154 and 444 MHz.
pub const M3_STA2_1MS: u64 = 28_000;
/// See [`M3_STA2_1MS`].
pub const M3_OTA2_1MS: u64 = 74_000;
/// See [`M3_STA2_1MS`].
pub const M0_STA2_1MS: u64 = 154_000;
/// See [`M3_STA2_1MS`].
pub const M0_OTA2_1MS: u64 = 444_000;
