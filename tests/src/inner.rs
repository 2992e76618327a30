//! Running inner builds and QEMU from a test: the firmware workspace (`firmware-template/`: the
//! template and the on-target rigs under `firmware-template/rigs/`, among them the QEMU plugin
//! `rigs/icount-plugin/`) is built by its own cargo, with the outer test run's build variables
//! removed, and every child process runs under `timeout`, so that a hung QEMU cannot hang the test
//! suite.
//!
//! Target directory: the firmware workspace's own `target/`, unless `ADAPTRACK_INNER_TARGET_DIR`
//! names another (`scripts/ci.sh` sets it to `target/inner/`, shared with the fuzz targets'
//! workspace, so that they share the crates they have in common); then the inner builds use that
//! directory ([`target_dir`]), and reuse what the script built. The outer run's own
//! `CARGO_TARGET_DIR` is not passed on.
//!
//! Skipping: [`skip`] prints a `SKIPPED` line past the test harness's capture and, when the
//! environment variable `CI` is set, fails instead (nothing may be skipped silently in CI).

use std::ffi::OsString;
use std::io::Write;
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

/// The firmware workspace: the template, the board's example and the on-target rigs.
pub fn firmware_workspace() -> PathBuf {
    repo().join("firmware-template")
}

/// The on-target rig `name` of the firmware workspace (`firmware-template/rigs/NAME/`).
pub fn rig(name: &str) -> PathBuf {
    firmware_workspace().join("rigs").join(name)
}

/// The target directory shared by the inner workspaces: `ADAPTRACK_INNER_TARGET_DIR`, made
/// absolute against the repository root; `None` if it is not set (or empty).
pub fn shared_target_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("ADAPTRACK_INNER_TARGET_DIR").filter(|d| !d.is_empty())?);
    Some(if dir.is_absolute() { dir } else { repo().join(dir) })
}

/// Where [`run`] builds the firmware workspace: the shared target directory if there is one, else
/// the workspace's own `target/`.
pub fn target_dir() -> PathBuf {
    shared_target_dir().unwrap_or_else(|| firmware_workspace().join("target"))
}

/// The host's target triple (the `host:` line of `rustc -vV`): the icount plugin builds for it.
pub fn host_triple() -> Result<String, String> {
    let out = Command::new("rustc")
        .arg("-vV")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("could not run `rustc -vV`: {e}"))?;
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|line| line.strip_prefix("host: "))
        .map(str::to_owned)
        .ok_or_else(|| "`rustc -vV` printed no `host:` line".to_string())
}

/// The instruction-counting QEMU plugin (`rigs/icount-plugin/`, release, for the host: its
/// `.cargo/config.toml` says `build.target = "host-tuple"`), built (or found up to date) by the
/// firmware workspace's cargo: its path, or the build's failure message.
pub fn build_icount_plugin() -> Result<PathBuf, String> {
    let out = run(&rig("icount-plugin"), 1200, cargo(), &["build", "--release"]);
    if !out.status.success() {
        return Err(describe("`cargo build --release` in firmware-template/rigs/icount-plugin/", &out));
    }
    Ok(target_dir().join(host_triple()?).join("release").join("libadaptrack_icount_plugin.so"))
}

/// True when the environment variable `CI` is set (to anything): then nothing may be skipped.
pub fn in_ci() -> bool {
    std::env::var_os("CI").is_some()
}

/// A skip of `what` in test `test`, for reason `why`: fails (panics) when `CI` is set; otherwise
/// prints a `SKIPPED` line straight to stderr (past the test harness's capture, so that it shows
/// in a plain `cargo test`) and returns, for the caller to skip.
pub fn skip(test: &str, what: &str, why: &str) {
    match skip_message(in_ci(), test, what, why) {
        Ok(message) => {
            let _ = writeln!(std::io::stderr(), "\n{message}");
        }
        Err(failure) => panic!("{failure}"),
    }
}

/// [`skip`]'s decision: the `SKIPPED` line to print, or, in CI, the failure.
pub fn skip_message(ci: bool, test: &str, what: &str, why: &str) -> Result<String, String> {
    if ci {
        Err(format!("{test}: {what} would be skipped ({why}), but CI is set: nothing is skipped in CI"))
    } else {
        Ok(format!("SKIPPED {test}: {what} ({why}; this fails when CI is set)"))
    }
}

/// True if `ADAPTRACK_SKIP_QEMU=1` asks to skip the QEMU test `test` (after [`skip`]'s message;
/// fails instead when `CI` is set).
pub fn skip_qemu(test: &str) -> bool {
    let asked = std::env::var("ADAPTRACK_SKIP_QEMU").is_ok_and(|v| v == "1");
    if asked {
        skip(test, "the QEMU test", "ADAPTRACK_SKIP_QEMU=1");
    }
    asked
}

/// `timeout --kill-after=10 <secs> <program> <args>` in `dir`, stdin closed, with the outer
/// build's variables removed and `CARGO_TARGET_DIR` set to the shared target directory
/// ([`shared_target_dir`]) if there is one. Panics (this is test code) only if `timeout` cannot be
/// started.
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
    if let Some(shared) = shared_target_dir() {
        cmd.env("CARGO_TARGET_DIR", shared);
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

    #[test]
    fn a_skip_fails_in_ci_and_says_so_outside() {
        let failure = skip_message(true, "t", "the QEMU test", "ADAPTRACK_SKIP_QEMU=1").unwrap_err();
        assert!(failure.contains("CI is set"), "{failure}");
        let message = skip_message(false, "t", "the QEMU test", "ADAPTRACK_SKIP_QEMU=1").unwrap();
        assert!(message.starts_with("SKIPPED t: the QEMU test"), "{message}");
    }
}
