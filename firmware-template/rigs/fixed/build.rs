//! Writes the board's `memory.x` (chosen from the target) into `OUT_DIR`, puts it on the linker's
//! search path and, for the bare-metal targets, passes cortex-m-rt's linker script. On the host
//! (unit tests of the library) nothing is linked specially.

use std::env;
use std::fs;
use std::io;
use std::path::PathBuf;

/// The memory map of QEMU's board for each target.
fn memory(target: &str) -> &'static str {
    match target {
        // BBC micro:bit (nRF51822, Cortex-M0): 256 KiB flash, 16 KiB RAM.
        "thumbv6m-none-eabi" => {
            "MEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 256K\n  RAM : ORIGIN = 0x20000000, LENGTH = 16K\n}\n"
        }
        // TI Stellaris LM3S6965 (Cortex-M3): 256 KiB flash, 64 KiB RAM.
        "thumbv7m-none-eabi" => {
            "MEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 256K\n  RAM : ORIGIN = 0x20000000, LENGTH = 64K\n}\n"
        }
        // ARM MPS2 AN386 (Cortex-M4F): the firmware workspace's map.
        _ => include_str!("../../mps2-an386.x"),
    }
}

fn main() -> io::Result<()> {
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or_else(|| io::Error::other("OUT_DIR not set"))?);
    let target = env::var("TARGET").unwrap_or_default();
    fs::write(out.join("memory.x"), memory(&target))?;
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../../mps2-an386.x");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    }
    Ok(())
}
