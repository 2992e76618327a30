//! Installs the firmware workspace's memory map of QEMU's mps2-an386
//! (`firmware-template/mps2-an386.x`) as `memory.x` on the linker's search path and, for the
//! bare-metal target only, passes the cortex-m-rt (and, with the `defmt` feature, defmt) linker
//! scripts. On the host (unit tests of the library) nothing is linked specially.

use std::env;
use std::fs;
use std::io;
use std::path::PathBuf;

fn main() -> io::Result<()> {
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or_else(|| io::Error::other("OUT_DIR not set"))?);
    fs::write(out.join("memory.x"), include_bytes!("../../mps2-an386.x"))?;
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=../../mps2-an386.x");
    println!("cargo:rerun-if-changed=build.rs");

    if env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        if env::var_os("CARGO_FEATURE_DEFMT").is_some() {
            println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
        }
    }
    Ok(())
}
