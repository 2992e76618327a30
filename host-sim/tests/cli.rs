//! The binary's command line: every invalid input gets a one-line error naming the problem and a
//! non-zero exit, never a panic; the commands that work write what they promise.

use assert_cmd::Command;
use predicates::prelude::*;

fn host_sim() -> Command {
    Command::cargo_bin("host-sim").unwrap()
}

/// Runs with `args`, expects failure, and returns stderr after checking it is short and clean.
fn fails(args: &[&str], mentions: &str) {
    let out = host_sim().args(args).assert().failure().get_output().clone();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{args:?}: panic: {stderr}");
    assert!(!stderr.contains("RUST_BACKTRACE"), "{args:?}: backtrace hint: {stderr}");
    let first = stderr.lines().next().unwrap_or("");
    assert!(first.starts_with("error"), "{args:?}: first line {first:?}");
    assert!(first.contains(mentions), "{args:?}: {first:?} does not mention {mentions:?}");
    assert!(stderr.lines().count() <= 2, "{args:?}: too long: {stderr}");
}

#[test]
fn unknown_mode() {
    fails(&["run", "--mode", "sta9"], "sta9");
}

#[test]
fn bad_number() {
    fails(&["run", "--mode", "sta1", "--seed", "abc"], "abc");
    fails(&["run", "--mode", "sta1", "--duration", "ten"], "ten");
    fails(&["poles", "--gains", "1,2,x,4,5"], "x");
}

#[test]
fn non_positive_duration_or_ts() {
    fails(&["run", "--mode", "sta1", "--duration", "0"], "positive");
    fails(&["run", "--mode", "sta1", "--duration", "-1"], "positive");
    fails(&["run", "--mode", "sta1", "--ts", "-0.001"], "positive");
    fails(&["poles", "--gains", "0,0,0,0,0", "--ts", "0"], "positive");
}

#[test]
fn unwritable_output_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let inside = file.join("sub");
    fails(
        &["run", "--mode", "sta1", "--duration", "0.01", "--out", inside.to_str().unwrap()],
        "output folder",
    );
}

#[test]
fn malformed_or_unknown_toml() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[tracker\ncritic_rate = ").unwrap();
    fails(&["run", "--mode", "sta1", "--duration", "0.01", "--config", bad.to_str().unwrap()], "bad.toml");
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "[tracker]\nbogus = 1\n").unwrap();
    fails(&["run", "--mode", "sta1", "--duration", "0.01", "--config", unknown.to_str().unwrap()], "bogus");
    let invalid = dir.path().join("invalid.toml");
    std::fs::write(&invalid, "[tracker.learning]\ncritic_rate = 3.0\n").unwrap();
    fails(
        &["run", "--mode", "sta1", "--duration", "0.01", "--config", invalid.to_str().unwrap()],
        "critic.rate",
    );
    fails(&["run", "--mode", "sta1", "--config", "/nonexistent/x.toml"], "x.toml");
}

#[test]
fn run_writes_timeseries_summary_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    host_sim()
        .args([
            "run",
            "--mode",
            "ota2",
            "--duration",
            "0.5",
            "--precision",
            "f32",
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .success()
        .stdout(predicate::str::contains("ota2"));
    for f in [
        "timeseries.csv",
        "summary.json",
        "roll.png",
        "error.png",
        "actors.png",
        "critics.png",
        "states.png",
        "poles.png",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "mode",
        "scenario",
        "preset",
        "precision",
        "seed",
        "ts",
        "ticks",
        "rms_error_deg",
        "rms_error_last5s_deg",
        "naci",
        "jtrk",
        "tracker_gains",
        "optimizer_gains",
        "tracker_settle_s",
        "bounded",
        "open_loop_poles",
        "closed_loop_poles",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["ticks"], 501);
    assert_eq!(summary["precision"], "f32");
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "t_s",
        "reference_deg",
        "roll_deg",
        "error_deg",
        "u",
        "c",
        "u_t",
        "v_l",
        "psi",
        "tracker_gain_2",
        "optimizer_gain_4",
        "tracker_critic_33",
        "state_critic_55",
    ] {
        assert!(header.split(',').any(|h| h == col), "timeseries.csv lacks {col}");
    }
    assert_eq!(csv.lines().count(), 502);
}

#[test]
fn poles_prints_open_and_closed_loop() {
    host_sim()
        .args(["poles", "--gains", "0,0,0,0,0"])
        .assert()
        .success()
        .stdout(predicate::str::contains("-22.6096").and(predicate::str::contains("-0.2712 +- 0.9071i")));
}

#[test]
fn help_explains_every_option() {
    let out = host_sim().args(["run", "--help"]).assert().success().get_output().stdout.clone();
    let text = String::from_utf8_lossy(&out);
    for opt in [
        "--mode",
        "--scenario",
        "--preset",
        "--precision",
        "--seed",
        "--duration",
        "--ts",
        "--out",
        "--config",
    ] {
        assert!(text.contains(opt), "--help lacks {opt}");
    }
}

fn json_file(dir: &tempfile::TempDir, name: &str) -> (String, std::path::PathBuf) {
    let path = dir.path().join(name);
    (path.to_str().unwrap().to_string(), path)
}

#[test]
fn compare_prints_every_controller_and_writes_json() {
    let dir = tempfile::tempdir().unwrap();
    let (arg, path) = json_file(&dir, "compare.json");
    host_sim().args(["compare", "--duration", "0.5", "--json", &arg]).assert().success().stdout(
        predicate::str::contains("lqt")
            .and(predicate::str::contains("pi-ls"))
            .and(predicate::str::contains("jtrk / lqt")),
    );
    let rows: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    let modes: Vec<&str> = rows.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["sta1", "sta2", "ota1", "ota2", "lqt", "pid", "fixed3", "pi-ls"]);
    for r in rows {
        for key in [
            "rms_error_deg",
            "rms_error_last5s_deg",
            "naci",
            "jtrk",
            "bounded",
            "rms_ratio_to_lqt",
            "rms_last5s_ratio_to_lqt",
            "jtrk_ratio_to_lqt",
        ] {
            assert!(r.get(key).is_some(), "compare JSON row lacks {key}");
        }
    }
    assert_eq!(rows[4]["jtrk_ratio_to_lqt"], 1.0);
}

#[test]
fn sweep_runs_seeds_and_writes_json() {
    let dir = tempfile::tempdir().unwrap();
    let (arg, path) = json_file(&dir, "sweep.json");
    host_sim()
        .args([
            "sweep",
            "--seeds",
            "3",
            "--duration",
            "0.5",
            "--mode",
            "sta2",
            "--mode",
            "ota2",
            "--json",
            &arg,
        ])
        .assert()
        .success()
        .stdout(predicate::str::contains("sta2").and(predicate::str::contains("bounded")));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for key in ["scenario", "preset", "precision", "seeds", "elapsed_s", "modes"] {
        assert!(v.get(key).is_some(), "sweep JSON lacks {key}");
    }
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    for m in modes {
        assert_eq!(m["seeds"], 3);
        for key in ["fraction_bounded", "rms_error_deg", "rms_error_last5s_deg", "naci"] {
            assert!(m.get(key).is_some(), "sweep mode lacks {key}");
        }
        for stat in ["median", "p90", "worst"] {
            assert!(m["rms_error_deg"].get(stat).is_some(), "spread lacks {stat}");
        }
    }
}

#[test]
fn value_function_figure_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vf.png");
    host_sim().args(["value-function", "--out", out.to_str().unwrap()]).assert().success();
    assert!(std::fs::metadata(&out).unwrap().len() > 10_000);
}

const MOTOR: &str = "ts = 0.01\na = [[-10.0, 1.0], [-0.02, -2.0]]\nb = [[0.0], [2.0]]\ntracked = 0\nduration = 4.0\n[reference]\nkind = \"steps\"\ntimes = [0.0, 2.0]\nvalues = [1.0, 0.5]\n";

fn plant_file(dir: &tempfile::TempDir, name: &str, text: &str) -> String {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// Like [`fails`], and the exit status is 2 (a usage error, as for a bad option).
fn fails_with_usage(args: &[&str], mentions: &str) {
    fails(args, mentions);
    host_sim().args(args).assert().code(2);
}

#[test]
fn bad_plant_files_get_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (MOTOR.replace("[0.0, -10.0]", "x").replace("[-0.02, -2.0]]", "[-0.02]]"), "`a` must be square"),
        (MOTOR.replace("b = [[0.0], [2.0]]", "b = [1.0, 2.0, 3.0]"), "`b` must have 2 entries"),
        (MOTOR.replace("-10.0", "inf"), "non-finite"),
        (MOTOR.replace("tracked = 0", "tracked = 5"), "`tracked` = 5 is out of range"),
        (MOTOR.replace("ts = 0.01", "ts = 0.0"), "`ts` must be a positive"),
        (MOTOR.replace("duration = 4.0", "duration = 4.0\nspeed = 1"), "unknown field `speed`"),
        (MOTOR.replace("[[-10.0, 1.0], [-0.02, -2.0]]", "[[0.5, 1.0], [0.0, -2.0]]"), "open-loop unstable"),
    ];
    for (i, (text, mentions)) in cases.iter().enumerate() {
        let path = plant_file(&dir, &format!("p{i}.toml"), text);
        fails_with_usage(&["run", "--plant", &path, "--mode", "qlqt"], mentions);
    }
    let unstable = plant_file(&dir, "unstable.toml", &cases[6].0);
    fails_with_usage(&["run", "--plant", &unstable, "--mode", "qlqt"], "--initial-gain");
    let good = plant_file(&dir, "motor.toml", MOTOR);
    fails_with_usage(&["run", "--plant", &good, "--mode", "sta2"], "with --plant use qlqt, lqt or pid");
    fails_with_usage(
        &["run", "--plant", &good, "--mode", "qlqt", "--initial-gain", "1,2"],
        "takes 4 numbers",
    );
    fails_with_usage(&["run", "--plant", &good, "--mode", "qlqt", "--precision", "i32f32"], "f64 or f32");
    fails(&["run", "--plant", "/nonexistent/p.toml", "--mode", "qlqt"], "p.toml");
    fails_with_usage(
        &["run", "--plant", &good, "--mode", "qlqt", "--duration", "0.001"],
        "shorter than two samples",
    );
    // The wing's own options conflict with a plant file.
    fails_with_usage(&["run", "--plant", &good, "--mode", "qlqt", "--scenario", "uncertain"], "--scenario");
}

#[test]
fn a_plant_file_run_writes_the_documented_columns_and_keys() {
    let dir = tempfile::tempdir().unwrap();
    let path = plant_file(&dir, "motor.toml", MOTOR);
    let out = dir.path().join("run");
    host_sim()
        .args(["run", "--plant", &path, "--mode", "qlqt", "--out", out.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("LQT gain"));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t,reference,output,error,command,x0,x1,status,k0"), "{header}");
    assert_eq!(csv.lines().count(), 401, "a header and 400 samples");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "mode",
        "jtrk",
        "bounded",
        "rms_error",
        "rms_error_second_half",
        "steady_state_errors",
        "policy_gain",
        "lqt_gain",
        "frozen_jtrk_ratio",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}: {summary}");
    }
    assert_eq!(summary["steady_state_errors"].as_array().unwrap().len(), 2, "one per step");
    assert!(out.join("tracking.png").exists());
}

#[test]
fn compare_and_sweep_take_a_plant_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = plant_file(&dir, "motor.toml", MOTOR);
    let json = dir.path().join("compare.json");
    host_sim()
        .args(["compare", "--plant", &path, "--json", json.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("pid"));
    let rows: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let modes: Vec<&str> = rows.as_array().unwrap().iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["qlqt", "lqt", "pid"]);
    assert_eq!(rows[1]["jtrk_ratio"], 1.0);
    let json = dir.path().join("sweep.json");
    host_sim()
        .args(["sweep", "--plant", &path, "--seeds", "3", "--json", json.to_str().unwrap()])
        .assert()
        .success();
    let rows: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(rows[0]["seeds"], 3);
}

#[test]
fn the_wings_learner_options_are_checked() {
    fails(&["run", "--mode", "qlqt", "--reference-order", "3"], "reference states");
    fails(&["run", "--mode", "qlqt", "--initial-gain", "1,2", "--duration", "0.1"], "takes 7 numbers");
    fails(
        &[
            "run",
            "--mode",
            "qlqt",
            "--reference-order",
            "4",
            "--initial-gain",
            "0,0,0,0,0,0,0",
            "--duration",
            "0.1",
        ],
        "takes 9 numbers",
    );
    fails(&["run", "--mode", "sta2", "--reference-order", "4"], "apply to --mode qlqt");
    fails(&["sweep", "--mode", "qlqt", "--reference-order", "5"], "reference states");
    fails(&["sweep", "--seeds", "1", "--reference-order", "4"], "apply to --mode qlqt");
    // A snapshot restores only into a learner of its own order.
    let dir = tempfile::tempdir().unwrap();
    let snapshot = dir.path().join("nr4.snapshot");
    let snap = snapshot.to_str().unwrap();
    let out = dir.path().join("run");
    host_sim()
        .args(["run", "--mode", "qlqt", "--reference-order", "4", "--duration", "0.1", "--save", snap])
        .args(["--out", out.to_str().unwrap()])
        .assert()
        .success();
    fails(&["run", "--mode", "qlqt", "--duration", "0.1", "--restore", snap], "cannot restore");
    host_sim()
        .args(["run", "--mode", "qlqt", "--reference-order", "4", "--duration", "0.1", "--restore", snap])
        .args(["--out", out.to_str().unwrap()])
        .assert()
        .success();
}
