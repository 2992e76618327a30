//! Installs `mps2-an386.x` (QEMU's mps2-an386 memory map) as `memory.x` on the binary's linker
//! search path and, for the bare-metal target only, passes the cortex-m-rt (and, with the `defmt`
//! feature, defmt) linker scripts. On the host (unit tests of the library) nothing is linked
//! specially.
//!
//! No file in this directory may be called `memory.x`: the linker runs in the workspace root
//! (this directory) and looks for `memory.x` there before the search path, so every member (the
//! board, the Cortex-M0 rig) would link with it instead of its own.

use std::env;
use std::fs;
use std::io;
use std::path::PathBuf;

fn main() -> io::Result<()> {
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or_else(|| io::Error::other("OUT_DIR not set"))?);
    fs::write(out.join("memory.x"), include_bytes!("mps2-an386.x"))?;
    // For this package's binary only (`link-arg-bins`, not `link-search`, which would reach every
    // crate that depends on this library, e.g. a board crate with a `memory.x` of its own).
    println!("cargo:rustc-link-arg-bins=-L{}", out.display());
    println!("cargo:rerun-if-changed=mps2-an386.x");
    println!("cargo:rerun-if-changed=build.rs");

    if env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        if env::var_os("CARGO_FEATURE_DEFMT").is_some() {
            println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
        }
    }
    Ok(())
}
