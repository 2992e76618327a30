//! # adaptrack-memory-map
//!
//! The memory maps (cortex-m-rt's `memory.x`) of the QEMU machines the firmware workspace's
//! images run on, and the build-script step that installs one, so that the build scripts of the
//! template (`firmware-template/build.rs`) and of the rigs are each one call:
//!
//! ```no_run
//! // build.rs, with `adaptrack-memory-map` in [build-dependencies]
//! fn main() -> std::io::Result<()> {
//!     adaptrack_memory_map::install(adaptrack_memory_map::MPS2_AN386)
//! }
//! ```
//!
//! A real board has its own `memory.x` and build script (`boards/stm32f429i-disc/`).
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::env;
use std::fs;
use std::io;
use std::path::PathBuf;

/// QEMU's `mps2-an386` (Cortex-M4F, ARM's AN386 FPGA image for the MPS2 board): FLASH
/// `0x00000000` 4 MiB, RAM `0x20000000` 4 MiB. The template and the timing rig run on it.
pub const MPS2_AN386: &str = include_str!("../mps2-an386.x");

/// QEMU's `microbit` (the BBC micro:bit's nRF51822, Cortex-M0): 256 KiB of flash, 16 KiB of RAM.
pub const MICROBIT: &str = include_str!("../microbit.x");

/// QEMU's `lm3s6965evb` (TI's Stellaris LM3S6965, Cortex-M3): 256 KiB of flash, 64 KiB of RAM.
pub const LM3S6965EVB: &str = include_str!("../lm3s6965evb.x");

/// The map of the QEMU machine the workspace runs `target` on: [`MICROBIT`] for
/// `thumbv6m-none-eabi`, [`LM3S6965EVB`] for `thumbv7m-none-eabi`, [`MPS2_AN386`] for any other
/// (`thumbv7em-none-eabihf`, and the host, where nothing is linked with it).
///
/// ```
/// use adaptrack_memory_map::{LM3S6965EVB, MICROBIT, MPS2_AN386, for_target};
/// assert_eq!(for_target("thumbv6m-none-eabi"), MICROBIT);
/// assert_eq!(for_target("thumbv7m-none-eabi"), LM3S6965EVB);
/// assert_eq!(for_target("thumbv7em-none-eabihf"), MPS2_AN386);
/// ```
pub fn for_target(target: &str) -> &'static str {
    match target {
        "thumbv6m-none-eabi" => MICROBIT,
        "thumbv7m-none-eabi" => LM3S6965EVB,
        _ => MPS2_AN386,
    }
}

/// The build-script step: writes `memory_x` to `OUT_DIR` as `memory.x`, puts it on the link path
/// of the package's binaries and, for the bare-metal targets only, passes cortex-m-rt's linker
/// script (`-Tlink.x`) and, with the package's `defmt` feature, defmt's (`-Tdefmt.x`). On the host
/// (unit tests of a library) nothing is linked specially.
///
/// The binaries' link path (`rustc-link-arg-bins=-L`), not `rustc-link-search`: that would reach
/// every crate that depends on the package's library too (a board crate on the template's
/// library, with a `memory.x` of its own). No file called `memory.x` may sit in the firmware
/// workspace's root: the linker runs there and finds it before the link path, so every member
/// would link with it.
pub fn install(memory_x: &str) -> io::Result<()> {
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or_else(|| io::Error::other("OUT_DIR not set"))?);
    fs::write(out.join("memory.x"), memory_x)?;
    println!("cargo:rustc-link-arg-bins=-L{}", out.display());
    // The map is this crate's: a change to it rebuilds the build script, which then runs again.
    println!("cargo:rerun-if-changed=build.rs");

    if env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        if env::var_os("CARGO_FEATURE_DEFMT").is_some() {
            println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
        }
    }
    Ok(())
}
