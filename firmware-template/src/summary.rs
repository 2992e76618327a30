//! The end-of-run report: a readable block and machine-readable lines with exact bit patterns,
//! written to any `core::fmt::Write` (semihosting under QEMU, a UART on a board).
//!
//! Machine-readable lines are `key value [0xbits]`, one value per line, and nothing else starts
//! with one of these keys:
//!
//! ```text
//! tracker_gain[0] 0.58440197 0x3f159b7a        f32 value, then its IEEE-754 bits
//! optimizer_gain[4] -0.0012 0xba9d4952
//! rms_error_deg 3.1234567890123 0x4008fcd6...  f64 value, then its bits
//! ticks 10001
//! overruns 0
//! ```
//!
//! Floats are printed with Rust's shortest round-trip formatting, so the decimal alone also
//! reproduces the value exactly; the hex is there so a test can compare bits without parsing.
//!
//! ```
//! use adaptrack_firmware::summary::write_f32_line;
//! let mut out = String::new();
//! write_f32_line(&mut out, "tracker_gain", Some(0), 0.5).unwrap();
//! assert_eq!(out, "tracker_gain[0] 0.5 0x3f000000\n");
//! ```

use core::fmt::{self, Write};

/// Writes `key[index] value 0xbits` for an f32 (`key value 0xbits` without an index).
pub fn write_f32_line<W: Write>(w: &mut W, key: &str, index: Option<usize>, value: f32) -> fmt::Result {
    write_key(w, key, index)?;
    writeln!(w, " {value} {:#010x}", value.to_bits())
}

/// Writes `key[index] value 0xbits` for an f64 (`key value 0xbits` without an index).
pub fn write_f64_line<W: Write>(w: &mut W, key: &str, index: Option<usize>, value: f64) -> fmt::Result {
    write_key(w, key, index)?;
    writeln!(w, " {value} {:#018x}", value.to_bits())
}

/// Writes `key value` for a count.
pub fn write_count_line<W: Write>(w: &mut W, key: &str, value: u64) -> fmt::Result {
    writeln!(w, "{key} {value}")
}

fn write_key<W: Write>(w: &mut W, key: &str, index: Option<usize>) -> fmt::Result {
    match index {
        Some(i) => write!(w, "{key}[{i}]"),
        None => w.write_str(key),
    }
}

/// What a run of the firmware produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// The final tracker gain `Omega_a` (1 x 3).
    pub tracker_gain: [f32; 3],
    /// The final optimizer gain `Upsilon_a` (1 x 5).
    pub optimizer_gain: [f32; 5],
    /// RMS of the true roll tracking error over all ticks, degrees: the simulated plant's f64 roll
    /// against the f64 reference (`flexwing::roll_error_deg`), as host-sim measures it.
    pub rms_error_deg: f64,
    /// RMS of the tracking error as the controller saw it (`TickReport::tracking_error`, f32).
    pub rms_error_seen_deg: f64,
    /// Ticks run.
    pub ticks: u32,
    /// Ticks that did not finish before the next period (the firmware's period is the task's
    /// budget: see `TASK_BUDGET_INSTRUCTIONS`).
    pub overruns: u32,
    /// Ticks on which the controller flagged a fault.
    pub fault_ticks: u32,
    /// Ticks with a failed sensor, reference or actuator call.
    pub io_errors: u32,
    /// The timer period, counts.
    pub period_counts: u32,
    /// The longest tick, timer counts from the start of its period.
    pub max_tick_counts: u32,
    /// The mean tick, timer counts.
    pub mean_tick_counts: u32,
    /// The timer's clock, Hz (to convert counts to time).
    pub timer_hz: u32,
    /// The stack's high-water mark, bytes (0 if not measured).
    pub stack_bytes: u32,
    /// Snapshots of the learned weights written to the weight store.
    pub snapshots_saved: u32,
    /// The stored final snapshot restored into a fresh controller with identical gains.
    pub restore_check_ok: bool,
}

impl RunSummary {
    /// Writes the readable block, then the machine-readable lines.
    pub fn write<W: Write>(&self, w: &mut W) -> fmt::Result {
        let us = |counts: u32| counts as f64 * 1e6 / self.timer_hz.max(1) as f64;
        writeln!(w, "== adaptrack firmware: nominal OTA2 (robust preset, Algorithm 2), f32 controller ==")?;
        writeln!(w, "tracker gain   Omega_a   = {:?}", self.tracker_gain)?;
        writeln!(w, "optimizer gain Upsilon_a = {:?}", self.optimizer_gain)?;
        writeln!(w, "RMS tracking error       = {} deg over {} ticks", self.rms_error_deg, self.ticks)?;
        writeln!(w, "  (as the controller saw it, f32: {} deg)", self.rms_error_seen_deg)?;
        writeln!(
            w,
            "tick work: max {} counts ({:.1} us), mean {} counts ({:.1} us) of a {} count period; {} overruns",
            self.max_tick_counts,
            us(self.max_tick_counts),
            self.mean_tick_counts,
            us(self.mean_tick_counts),
            self.period_counts,
            self.overruns
        )?;
        writeln!(w, "faulty ticks {}, I/O errors {}", self.fault_ticks, self.io_errors)?;
        writeln!(w, "stack high-water mark {} bytes", self.stack_bytes)?;
        writeln!(
            w,
            "{} snapshots of the learned weights stored; final snapshot restores: {}",
            self.snapshots_saved,
            if self.restore_check_ok { "yes" } else { "NO" }
        )?;
        writeln!(w, "-- machine-readable --")?;
        for (i, g) in self.tracker_gain.iter().enumerate() {
            write_f32_line(w, "tracker_gain", Some(i), *g)?;
        }
        for (i, g) in self.optimizer_gain.iter().enumerate() {
            write_f32_line(w, "optimizer_gain", Some(i), *g)?;
        }
        write_f64_line(w, "rms_error_deg", None, self.rms_error_deg)?;
        write_f64_line(w, "rms_error_seen_deg", None, self.rms_error_seen_deg)?;
        write_count_line(w, "ticks", self.ticks.into())?;
        write_count_line(w, "overruns", self.overruns.into())?;
        write_count_line(w, "fault_ticks", self.fault_ticks.into())?;
        write_count_line(w, "io_errors", self.io_errors.into())?;
        write_count_line(w, "period_counts", self.period_counts.into())?;
        write_count_line(w, "timer_hz", self.timer_hz.into())?;
        write_count_line(w, "max_tick_counts", self.max_tick_counts.into())?;
        write_count_line(w, "mean_tick_counts", self.mean_tick_counts.into())?;
        write_count_line(w, "stack_bytes", self.stack_bytes.into())?;
        write_count_line(w, "snapshots_saved", self.snapshots_saved.into())?;
        write_count_line(w, "restore_check_ok", u64::from(self.restore_check_ok))?;
        writeln!(w, "-- end --")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip() {
        let mut out = String::new();
        write_f32_line(&mut out, "g", Some(3), -1.25e-7).unwrap();
        write_f64_line(&mut out, "rms", None, core::f64::consts::PI).unwrap();
        write_count_line(&mut out, "ticks", 10_001).unwrap();
        let lines: Vec<Vec<&str>> = out.lines().map(|l| l.split_whitespace().collect()).collect();
        assert_eq!(lines[0][0], "g[3]");
        assert_eq!(lines[0][1].parse::<f32>().unwrap(), -1.25e-7);
        assert_eq!(u32::from_str_radix(&lines[0][2][2..], 16).unwrap(), (-1.25e-7f32).to_bits());
        assert_eq!(lines[1][1].parse::<f64>().unwrap(), core::f64::consts::PI);
        assert_eq!(lines[1][2], "0x400921fb54442d18");
        assert_eq!(lines[2], ["ticks", "10001"]);
    }

    #[test]
    fn the_summary_has_every_key() {
        let s = RunSummary {
            tracker_gain: [1.0, 2.0, 3.0],
            optimizer_gain: [0.0; 5],
            rms_error_deg: 2.5,
            rms_error_seen_deg: 2.5,
            ticks: 10_001,
            overruns: 0,
            fault_ticks: 0,
            io_errors: 0,
            period_counts: 25_000,
            max_tick_counts: 400,
            mean_tick_counts: 300,
            timer_hz: 25_000_000,
            stack_bytes: 2048,
            snapshots_saved: 11,
            restore_check_ok: true,
        };
        let mut out = String::new();
        s.write(&mut out).unwrap();
        for key in [
            "tracker_gain[2] 3 ",
            "optimizer_gain[4] 0 0x00000000",
            "rms_error_deg 2.5 ",
            "ticks 10001",
            "period_counts 25000",
            "timer_hz 25000000",
            "restore_check_ok 1",
        ] {
            assert!(out.contains(key), "{key:?} missing from\n{out}");
        }
        assert!(out.contains("(16.0 us)"), "{out}");
    }
}
