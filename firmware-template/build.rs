//! Installs QEMU mps2-an386's memory map as `memory.x` for the binary and passes the cortex-m-rt
//! (and, with the `defmt` feature, defmt) linker scripts for the bare-metal target:
//! `adaptrack_memory_map::install` (`qemu/memory-map/`, shared with the rigs). A real board
//! installs its own `memory.x` instead (`boards/stm32f429i-disc/build.rs`).
//!
//! No file in this directory may be called `memory.x`: the linker runs in the workspace root
//! (this directory) and looks for `memory.x` there before the search path, so every member (the
//! board, the Cortex-M0 rig) would link with it instead of its own.

fn main() -> std::io::Result<()> {
    adaptrack_memory_map::install(adaptrack_memory_map::MPS2_AN386)
}
