//! Running inner builds and QEMU from a test: the firmware workspaces (`firmware-template/`,
//! `firmware-timing/`, `firmware-fixed/`) and `tools/icount-plugin/` are built by their own cargo,
//! with the outer test run's build variables removed, and every child process runs under
//! `timeout`, so that a hung QEMU cannot hang the test suite.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The repository's root (the parent of `tests/`).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The cargo that runs this test (same toolchain), or `cargo` from PATH.
pub fn cargo() -> OsString {
    std::env::var_os("CARGO")
        .or_else(|| option_env!("CARGO").map(OsString::from))
        .unwrap_or_else(|| "cargo".into())
}

/// True for variables of the outer cargo run that must not leak into an inner build: target dir,
/// target triple, flags, wrappers, profiles and the per-crate variables cargo sets for this test.
/// Registry, network, home and terminal settings are kept.
pub fn is_outer_build_var(name: &str) -> bool {
    const KEEP: &[&str] =
        &["CARGO_HOME", "CARGO_NET_", "CARGO_HTTP_", "CARGO_REGISTRIES_", "CARGO_REGISTRY_", "CARGO_TERM_"];
    const DROP: &[&str] = &[
        "RUSTFLAGS",
        "RUSTDOCFLAGS",
        "RUSTC_WORKSPACE_WRAPPER",
        "CARGO",
        "CARGO_MAKEFLAGS",
        "MAKEFLAGS",
        "MFLAGS",
    ];
    if DROP.contains(&name) || name.starts_with("__CARGO") {
        return true;
    }
    name.starts_with("CARGO_") && !KEEP.iter().any(|k| name.starts_with(k))
}

/// `timeout --kill-after=10 <secs> <program> <args>` in `dir`, stdin closed, with the outer
/// build's variables removed. Panics (this is test code) only if `timeout` cannot be started.
pub fn run(dir: &Path, secs: u32, program: impl Into<OsString>, args: &[&str]) -> Output {
    let program = program.into();
    let mut cmd = Command::new("timeout");
    cmd.arg("--kill-after=10").arg(secs.to_string()).arg(&program).args(args);
    cmd.current_dir(dir).stdin(Stdio::null());
    for (name, _) in std::env::vars_os() {
        if name.to_str().is_some_and(is_outer_build_var) {
            cmd.env_remove(&name);
        }
    }
    cmd.output().unwrap_or_else(|e| panic!("could not start `timeout {program:?} {}`: {e}", args.join(" ")))
}

/// A failure message for `what`: the exit status (124 is `timeout`'s) and both outputs.
pub fn describe(what: &str, out: &Output) -> String {
    let code = match out.status.code() {
        Some(124) => "124 (timed out)".to_string(),
        Some(c) => c.to_string(),
        None => "killed by a signal".to_string(),
    };
    format!(
        "{what} failed with status {code}\n--- stdout ---\n{}\n--- stderr ---\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// True if `qemu-system-arm --version` runs.
pub fn qemu_available() -> bool {
    Command::new("qemu-system-arm")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outer_build_variables_are_dropped_and_registry_settings_kept() {
        for name in
            ["CARGO_TARGET_DIR", "CARGO_BUILD_TARGET", "RUSTFLAGS", "CARGO", "__CARGO_FIX", "CARGO_PKG_NAME"]
        {
            assert!(is_outer_build_var(name), "{name}");
        }
        for name in
            ["CARGO_HOME", "CARGO_NET_OFFLINE", "CARGO_REGISTRIES_X_INDEX", "CARGO_TERM_COLOR", "PATH"]
        {
            assert!(!is_outer_build_var(name), "{name}");
        }
    }
}
