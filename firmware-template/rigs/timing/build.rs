//! Installs QEMU mps2-an386's memory map as `memory.x` for the binaries and passes cortex-m-rt's
//! linker script for the bare-metal target (`adaptrack_memory_map::install`, shared with the
//! template and the fixed-point rig).

fn main() -> std::io::Result<()> {
    adaptrack_memory_map::install(adaptrack_memory_map::MPS2_AN386)
}
