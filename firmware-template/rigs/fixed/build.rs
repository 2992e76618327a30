//! Installs the memory map of the target's QEMU machine as `memory.x` for the binary (the
//! micro:bit's for the Cortex-M0, the LM3S6965's for the M3, mps2-an386's for the M4F) and passes
//! cortex-m-rt's linker script for the bare-metal targets (`adaptrack_memory_map`, shared with
//! the template and the timing rig).

fn main() -> std::io::Result<()> {
    let target = std::env::var("TARGET").unwrap_or_default();
    adaptrack_memory_map::install(adaptrack_memory_map::for_target(&target))
}
