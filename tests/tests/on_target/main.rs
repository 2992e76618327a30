//! On the target, under QEMU: what needs `qemu-system-arm`, the thumb targets and the firmware
//! workspace (`firmware-template/`, built by its own cargo, see [`adaptrack_tests::inner`]). The
//! template's firmware agrees with the host bit for bit and meets its deadline
//! ([`firmware_qemu`]); the fixed-point rig on the Cortex-M0 and M3 agrees with the host and fits
//! its instruction budgets ([`fixed_firmware`]); the timing rig's every tick on the Cortex-M4F
//! fits its budget, goal and spread ([`timing_mcu`]), and its `f64` learner's on the Cortex-M7
//! ([`timing_m7`]). One test binary, one module per rig.

mod firmware_qemu;
mod firmware_sizes;
mod fixed_firmware;
mod timing_m7;
// Its file stays at tests/tests/, where the core's documentation cites it.
#[path = "../timing_mcu.rs"]
mod timing_mcu;
