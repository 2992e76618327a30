//! The plant file: its TOML form, parsed strictly (unknown keys are an error), and the checks
//! that turn it into a [`PlantSpec`] or one clear line naming what is wrong.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

/// A plant file that cannot be used: the message names the key and the value. `host-sim` exits
/// with status 2 on it, like on a bad option.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantFileError(pub String);

impl std::fmt::Display for PlantFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlantFileError {}

fn fail<T>(message: impl Into<String>) -> Result<T, PlantFileError> {
    Err(PlantFileError(message.into()))
}

/// `b` as a column (`[[0.0], [1.0]]`) or as a flat list (`[0.0, 1.0]`).
#[derive(Deserialize, Debug, Clone)]
#[serde(untagged)]
enum Column {
    Flat(Vec<f64>),
    Nested(Vec<Vec<f64>>),
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct RawPlant {
    name: Option<String>,
    source: Option<String>,
    description: Option<String>,
    ts: f64,
    a: Vec<Vec<f64>>,
    b: Column,
    x0: Option<Vec<f64>>,
    tracked: usize,
    duration: f64,
    command_limits: Option<[f64; 2]>,
    tracking_weight: Option<f64>,
    command_weight: Option<f64>,
    reference: RawReference,
    learner: Option<LearnerOverrides>,
    noise: Option<Vec<f64>>,
    noise_seed: Option<u64>,
    quantisation: Option<Vec<f64>>,
    disturbance: Option<Disturbance>,
    drift: Option<RawDrift>,
    delay: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct RawDrift {
    b_end_factor: f64,
    a_end_factor: Option<f64>,
}

/// The `[disturbance]` table: an unmeasured constant input `value` (command units) added to the
/// command at the plant, after the command limits, from `time` (s) on.
#[derive(Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// When it starts, seconds.
    pub time: f64,
    /// Its value, in the command's units.
    pub value: f64,
}

/// The `[drift]` table: the plant's continuous B (and A) scaled by a factor that moves linearly
/// from 1 at t = 0 to the end factor at the end of the run (`duration`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drift {
    /// The factor on B at the end of the run.
    pub b_end_factor: f64,
    /// The factor on A at the end of the run (1: A does not drift).
    pub a_end_factor: f64,
}

impl Drift {
    /// The factors `(on A, on B)` at time `t` of a run of `duration` seconds.
    pub fn factors(&self, t: f64, duration: f64) -> (f64, f64) {
        let s = (t / duration).clamp(0.0, 1.0);
        (1.0 + (self.a_end_factor - 1.0) * s, 1.0 + (self.b_end_factor - 1.0) * s)
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum RawReference {
    Steps(RawSteps),
    Sine(RawSine),
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct RawSteps {
    times: Vec<f64>,
    values: Vec<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct RawSine {
    amplitude: f64,
    period: f64,
    offset: Option<f64>,
}

/// The optional `[learner]` table: settings that override the defaults host-sim derives from
/// the plant file (docs/TUNING.md says how each default is chosen).
#[derive(Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LearnerOverrides {
    /// Typical magnitude of each state (default: from the bump test).
    pub state_scales: Option<Vec<f64>>,
    /// Typical magnitude of the command (default: half the command range, or from the bump test).
    pub command_scale: Option<f64>,
    /// Integral action (default: on for steps, off for a sine).
    pub integral: Option<bool>,
    /// Weight S_i of the squared integral of the error (default: `100 S / horizon^2`).
    pub integral_weight: Option<f64>,
    /// Horizon of the discounted cost, seconds.
    pub horizon: Option<f64>,
    /// Length of an evaluation window, seconds.
    pub window: Option<f64>,
    /// Probing amplitude at start, as a fraction of the command scale.
    pub probing: Option<f64>,
    /// Angular frequency of the lowest probing sinusoid, rad/s.
    pub probing_frequency: Option<f64>,
    /// The initial policy gain over `[x; w; xi]`.
    pub initial_gain: Option<Vec<f64>>,
    /// How the learner evaluates its policies: `"bellman"` (default) or `"model"`.
    pub method: Option<String>,
}

/// The reference of a plant file.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// Piecewise constant: `values[i]` from `times[i]` (and `values[0]` before `times[0]`).
    Steps {
        /// Switching times, seconds, increasing.
        times: Vec<f64>,
        /// The levels (the tracked state's units).
        values: Vec<f64>,
    },
    /// `offset + amplitude sin(2 pi t / period)`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Period, seconds.
        period: f64,
        /// Offset.
        offset: f64,
    },
}

impl ReferenceSpec {
    /// The reference at time `t` (seconds).
    pub fn at(&self, t: f64) -> f64 {
        match self {
            Self::Steps { times, values } => {
                let i = times.iter().rposition(|s| *s <= t + 1e-12).unwrap_or(0);
                values[i]
            }
            Self::Sine { amplitude, period, offset } => {
                offset + amplitude * (2.0 * std::f64::consts::PI * t / period).sin()
            }
        }
    }

    /// The largest magnitude the reference reaches.
    pub fn magnitude(&self) -> f64 {
        match self {
            Self::Steps { values, .. } => values.iter().fold(0.0, |m, v| m.max(v.abs())),
            Self::Sine { amplitude, offset, .. } => amplitude.abs() + offset.abs(),
        }
    }

    /// The reference's time scale, seconds: the shortest step segment within `duration`, or the
    /// sine's period.
    pub fn time_scale(&self, duration: f64) -> f64 {
        match self {
            Self::Steps { .. } => self.segments(duration).iter().map(|(a, b)| b - a).fold(duration, f64::min),
            Self::Sine { period, .. } => *period,
        }
    }

    /// The step segments `[start, end)` within `duration` (one segment for a sine).
    pub fn segments(&self, duration: f64) -> Vec<(f64, f64)> {
        match self {
            Self::Steps { times, .. } => {
                let mut edges: Vec<f64> =
                    times.iter().copied().filter(|t| *t > 0.0 && *t < duration).collect();
                edges.insert(0, 0.0);
                edges.push(duration);
                edges.windows(2).map(|w| (w[0], w[1])).filter(|(a, b)| b > a).collect()
            }
            Self::Sine { .. } => vec![(0.0, duration)],
        }
    }

    /// Reference states the learner needs (NR): a level for steps, a level and a rate for a
    /// sine about zero, and three for a sine with an offset.
    pub fn order(&self) -> usize {
        match self {
            Self::Steps { .. } => 1,
            Self::Sine { offset, .. } if *offset == 0.0 => 2,
            Self::Sine { .. } => 3,
        }
    }

    /// The angular frequency of the reference (rad/s; for steps, 2 pi over its time scale).
    pub fn frequency(&self, duration: f64) -> f64 {
        2.0 * std::f64::consts::PI / self.time_scale(duration)
    }
}

/// A checked plant file.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSpec {
    /// Name (default: the file's stem).
    pub name: String,
    /// Where the model comes from.
    pub source: Option<String>,
    /// Sample time, seconds.
    pub ts: f64,
    /// Continuous drift matrix A (n x n).
    pub a: DMatrix<f64>,
    /// Continuous input matrix B (n x 1).
    pub b: DVector<f64>,
    /// Initial state.
    pub x0: DVector<f64>,
    /// Index of the tracked state.
    pub tracked: usize,
    /// Duration of a run, seconds.
    pub duration: f64,
    /// Saturation limits of the command.
    pub command_limits: Option<(f64, f64)>,
    /// Weight S of the squared tracking error.
    pub tracking_weight: f64,
    /// Weight M of the squared command (None: host-sim's default, see [`super::defaults`]).
    pub command_weight: Option<f64>,
    /// The reference.
    pub reference: ReferenceSpec,
    /// The `[learner]` table.
    pub learner: LearnerOverrides,
    /// Standard deviation of the white Gaussian measurement noise on each state (None: none).
    /// The controller sees `x + noise`; the plant and the metrics use the true `x`.
    pub noise: Option<Vec<f64>>,
    /// Seed of the noise: every controller of one run sees the same realisation.
    pub noise_seed: u64,
    /// Quantisation step of each state's measurement (0: none), applied after the noise: the
    /// controller sees `round(x / q) q`.
    pub quantisation: Option<Vec<f64>>,
    /// An unmeasured constant input at the plant.
    pub disturbance: Option<Disturbance>,
    /// A linear drift of the plant's B (and A) over the run.
    pub drift: Option<Drift>,
    /// Input (transport) delay between the controller's command and the plant, seconds (it is
    /// `round(delay / ts)` samples).
    pub delay: f64,
}

impl PlantSpec {
    /// The state dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }

    /// Samples in a run.
    pub fn ticks(&self) -> usize {
        (self.duration / self.ts).round() as usize
    }

    /// The input delay in samples, `round(delay / ts)`.
    pub fn delay_samples(&self) -> usize {
        (self.delay / self.ts).round() as usize
    }

    /// The controller's measurement is corrupted (noise or quantisation).
    pub fn corrupts_measurement(&self) -> bool {
        self.noise.as_ref().is_some_and(|s| s.iter().any(|v| *v > 0.0))
            || self.quantisation.as_ref().is_some_and(|q| q.iter().any(|v| *v > 0.0))
    }

    /// The same plant with an ideal sensor: no measurement noise and no quantisation (the plant's
    /// disturbance, drift and delay stay).
    pub fn without_sensor_errors(&self) -> Self {
        Self { noise: None, quantisation: None, ..self.clone() }
    }

    /// Reads and checks a plant file.
    pub fn from_file(path: &Path) -> Result<Self, PlantFileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PlantFileError(format!("cannot read plant file {}: {e}", path.display())))?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Self::parse(&text, &stem).map_err(|e| PlantFileError(format!("{}: {e}", path.display())))
    }

    /// Parses and checks the text of a plant file; `default_name` names it when it has no `name`.
    pub fn parse(text: &str, default_name: &str) -> Result<Self, PlantFileError> {
        let raw: RawPlant = toml::from_str(text).map_err(|e| {
            let message = e.message().lines().next().unwrap_or("invalid TOML").to_string();
            // A type error's message does not name the key: take it from where the error is.
            match e.span().and_then(|span| key_at(text, span.start)) {
                Some(key) if !message.contains(&format!("`{}`", key.rsplit('.').next().unwrap_or(&key))) => {
                    PlantFileError(format!("`{key}`: {message}"))
                }
                _ => PlantFileError(message),
            }
        })?;
        check(raw, default_name)
    }
}

/// The dotted key of the `key = value` line that holds byte `offset` of `text` (with the table
/// header above it, if any).
fn key_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[start..].lines().next().unwrap_or("");
    let key = line.split_once('=')?.0.trim();
    if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.') {
        return None;
    }
    let table =
        text[..start].lines().rev().map(str::trim).find(|l| l.starts_with('[') && !l.starts_with("[["));
    Some(match table.and_then(|t| t.strip_prefix('[')?.split(']').next()) {
        Some(t) => format!("{}.{key}", t.trim()),
        None => key.to_string(),
    })
}

fn finite(values: &[f64], key: &str) -> Result<(), PlantFileError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => fail(format!("`{key}` has a non-finite entry at index {i}")),
        None => Ok(()),
    }
}

fn check(raw: RawPlant, default_name: &str) -> Result<PlantSpec, PlantFileError> {
    let _ = raw.description;
    if !(raw.ts.is_finite() && raw.ts > 0.0) {
        return fail(format!("`ts` must be a positive number of seconds, got {}", raw.ts));
    }
    let n = raw.a.len();
    if !(1..=6).contains(&n) {
        return fail(format!("`a` must have 1 to 6 rows (the state dimension), got {n}"));
    }
    if let Some((i, row)) = raw.a.iter().enumerate().find(|(_, r)| r.len() != n) {
        return fail(format!("`a` must be square ({n} x {n}): row {i} has {} entries", row.len()));
    }
    let a_flat: Vec<f64> = raw.a.iter().flatten().copied().collect();
    finite(&a_flat, "a")?;
    let b: Vec<f64> = match raw.b {
        Column::Flat(v) => v,
        Column::Nested(rows) => {
            if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != 1) {
                return fail(format!("`b` must be n x 1 (one command): row {i} has {} entries", r.len()));
            }
            rows.into_iter().flatten().collect()
        }
    };
    if b.len() != n {
        return fail(format!("`b` must have {n} entries (one per state), got {}", b.len()));
    }
    finite(&b, "b")?;
    if b.iter().all(|v| *v == 0.0) {
        return fail("`b` is all zeros: the command cannot move the plant");
    }
    let x0 = raw.x0.unwrap_or_else(|| vec![0.0; n]);
    if x0.len() != n {
        return fail(format!("`x0` must have {n} entries, got {}", x0.len()));
    }
    finite(&x0, "x0")?;
    if raw.tracked >= n {
        return fail(format!(
            "`tracked` = {} is out of range: the state has {n} entries (0 to {})",
            raw.tracked,
            n - 1
        ));
    }
    if !(raw.duration.is_finite() && raw.duration > 0.0) {
        return fail(format!("`duration` must be a positive number of seconds, got {}", raw.duration));
    }
    if raw.duration / raw.ts > 1e7 {
        return fail(format!("`duration` / `ts` = {:.0} samples is more than 10^7", raw.duration / raw.ts));
    }
    if let Some([lo, hi]) = raw.command_limits
        && !(lo.is_finite() && hi.is_finite() && lo < hi)
    {
        return fail(format!("`command_limits` must be [lower, upper] with lower < upper, got [{lo}, {hi}]"));
    }
    let tracking_weight = raw.tracking_weight.unwrap_or(1.0);
    if !(tracking_weight.is_finite() && tracking_weight > 0.0) {
        return fail(format!("`tracking_weight` must be positive, got {tracking_weight}"));
    }
    if let Some(m) = raw.command_weight
        && !(m.is_finite() && m > 0.0)
    {
        return fail(format!("`command_weight` must be positive, got {m}"));
    }
    let reference = match raw.reference {
        RawReference::Steps(s) => {
            if s.times.is_empty() || s.times.len() != s.values.len() {
                return fail(format!(
                    "`reference.times` and `reference.values` must be non-empty and of one length, got {} and {}",
                    s.times.len(),
                    s.values.len()
                ));
            }
            finite(&s.times, "reference.times")?;
            finite(&s.values, "reference.values")?;
            if s.times.windows(2).any(|w| w[1] <= w[0]) || s.times[0] < 0.0 {
                return fail("`reference.times` must start at or after 0 and increase");
            }
            ReferenceSpec::Steps { times: s.times, values: s.values }
        }
        RawReference::Sine(s) => {
            let offset = s.offset.unwrap_or(0.0);
            finite(&[s.amplitude, s.period, offset], "reference")?;
            if s.period <= 0.0 {
                return fail(format!("`reference.period` must be positive, got {}", s.period));
            }
            if s.period < 4.0 * raw.ts {
                return fail(format!("`reference.period` = {} s is shorter than 4 samples", s.period));
            }
            ReferenceSpec::Sine { amplitude: s.amplitude, period: s.period, offset }
        }
    };
    if reference.magnitude() == 0.0 {
        return fail("the reference is zero everywhere: give it a level or an amplitude");
    }
    let learner = raw.learner.unwrap_or_default();
    if let Some(s) = &learner.state_scales {
        if s.len() != n {
            return fail(format!("`learner.state_scales` must have {n} entries, got {}", s.len()));
        }
        if s.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return fail("`learner.state_scales` must be positive numbers");
        }
    }
    for (key, value) in [
        ("learner.command_scale", learner.command_scale),
        ("learner.integral_weight", learner.integral_weight),
        ("learner.horizon", learner.horizon),
        ("learner.window", learner.window),
        ("learner.probing", learner.probing),
        ("learner.probing_frequency", learner.probing_frequency),
    ] {
        if let Some(v) = value
            && !(v.is_finite() && v > 0.0)
        {
            return fail(format!("`{key}` must be positive, got {v}"));
        }
    }
    if let Some(k) = &learner.initial_gain {
        finite(k, "learner.initial_gain")?;
    }
    for (key, values) in [("noise", &raw.noise), ("quantisation", &raw.quantisation)] {
        if let Some(v) = values {
            if v.len() != n {
                return fail(format!("`{key}` must have {n} entries (one per state), got {}", v.len()));
            }
            finite(v, key)?;
            if let Some(i) = v.iter().position(|s| *s < 0.0) {
                return fail(format!("`{key}` must be zero or positive: entry {i} is {}", v[i]));
            }
        }
    }
    if let Some(d) = raw.disturbance {
        if !(d.time.is_finite() && d.time >= 0.0) {
            return fail(format!(
                "`disturbance.time` must be zero or a positive number of seconds, got {}",
                d.time
            ));
        }
        finite(&[d.value], "disturbance.value")?;
    }
    let drift = match raw.drift {
        Some(d) => {
            let a = d.a_end_factor.unwrap_or(1.0);
            for (key, v) in [("drift.b_end_factor", d.b_end_factor), ("drift.a_end_factor", a)] {
                if !(v.is_finite() && v > 0.0) {
                    return fail(format!("`{key}` must be a positive factor, got {v}"));
                }
            }
            Some(Drift { b_end_factor: d.b_end_factor, a_end_factor: a })
        }
        None => None,
    };
    let delay = raw.delay.unwrap_or(0.0);
    if !(delay.is_finite() && delay >= 0.0) {
        return fail(format!("`delay` must be zero or a positive number of seconds, got {delay}"));
    }
    if delay / raw.ts > 1e5 {
        return fail(format!("`delay` = {delay} s is more than 10^5 samples of `ts`"));
    }
    Ok(PlantSpec {
        name: raw.name.unwrap_or_else(|| default_name.to_string()),
        source: raw.source,
        ts: raw.ts,
        a: DMatrix::from_row_slice(n, n, &a_flat),
        b: DVector::from_vec(b),
        x0: DVector::from_vec(x0),
        tracked: raw.tracked,
        duration: raw.duration,
        command_limits: raw.command_limits.map(|[lo, hi]| (lo, hi)),
        tracking_weight,
        command_weight: raw.command_weight,
        reference,
        learner,
        noise: raw.noise,
        noise_seed: raw.noise_seed.unwrap_or(0),
        quantisation: raw.quantisation,
        disturbance: raw.disturbance,
        drift,
        delay,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MOTOR: &str = r#"
        ts = 0.01
        a = [[0.0, 1.0], [0.0, -10.0]]
        b = [[0.0], [20.0]]
        tracked = 0
        duration = 20.0
        [reference]
        kind = "steps"
        times = [0.0, 10.0]
        values = [1.0, -1.0]
    "#;

    fn error_of(text: &str) -> String {
        PlantSpec::parse(text, "t").unwrap_err().0
    }

    #[test]
    fn a_good_file_parses() {
        let p = PlantSpec::parse(MOTOR, "motor").unwrap();
        assert_eq!((p.n(), p.tracked, p.ticks()), (2, 0, 2000));
        assert_eq!(p.b.as_slice(), &[0.0, 20.0]);
        assert_eq!(p.reference.at(9.99), 1.0);
        assert_eq!(p.reference.at(10.0), -1.0);
        assert_eq!(p.reference.segments(20.0), vec![(0.0, 10.0), (10.0, 20.0)]);
        assert_eq!(p.name, "motor");
        let flat = MOTOR.replace("b = [[0.0], [20.0]]", "b = [0.0, 20.0]");
        assert_eq!(PlantSpec::parse(&flat, "motor").unwrap(), p);
    }

    #[test]
    fn bad_files_name_the_key() {
        let cases = [
            (MOTOR.replace("tracked = 0", "tracked = 0\nspeed = 3"), "unknown field `speed`"),
            (MOTOR.replace("[0.0, -10.0]]", "[0.0]]"), "`a` must be square"),
            (MOTOR.replace("[[0.0], [20.0]]", "[1.0]"), "`b` must have 2 entries"),
            (MOTOR.replace("ts = 0.01", "ts = 0.0"), "`ts` must be a positive"),
            (MOTOR.replace("ts = 0.01", "ts = -1.0"), "`ts` must be a positive"),
            (MOTOR.replace("tracked = 0", "tracked = 2"), "`tracked` = 2 is out of range"),
            (MOTOR.replace("-10.0", "nan"), "`a` has a non-finite entry at index 3"),
            (MOTOR.replace("values = [1.0, -1.0]", "values = [1.0]"), "of one length"),
            (
                MOTOR.replace("times = [0.0, 10.0]", "times = [5.0, 1.0]"),
                "must start at or after 0 and increase",
            ),
            (MOTOR.replace("kind = \"steps\"", "kind = \"ramp\""), "unknown variant `ramp`"),
            (MOTOR.replace("duration = 20.0\n", ""), "missing field `duration`"),
            (MOTOR.replace("[reference]", "command_limits = [1.0, -1.0]\n[reference]"), "`command_limits`"),
        ];
        for (text, want) in cases {
            let got = error_of(&text);
            assert!(got.contains(want), "want '{want}', got '{got}'");
            assert_eq!(got.lines().count(), 1, "one line: {got}");
        }
    }

    #[test]
    fn unknown_keys_in_the_reference_and_learner_tables_are_errors() {
        let text = MOTOR.replace("values = [1.0, -1.0]", "values = [1.0, -1.0]\nperiod = 3.0");
        assert!(error_of(&text).contains("unknown field `period`"), "{}", error_of(&text));
        let text = format!("{MOTOR}\n[learner]\nwindows = 2.0\n");
        assert!(error_of(&text).contains("unknown field `windows`"), "{}", error_of(&text));
    }

    #[test]
    fn the_reference_order_follows_its_kind() {
        let sine = |offset: f64| ReferenceSpec::Sine { amplitude: 1.0, period: 2.0, offset };
        assert_eq!(sine(0.0).order(), 2);
        assert_eq!(sine(0.5).order(), 3);
        assert!((sine(0.5).at(0.5) - 1.5).abs() < 1e-12);
        assert_eq!(PlantSpec::parse(MOTOR, "m").unwrap().reference.order(), 1);
    }
}
