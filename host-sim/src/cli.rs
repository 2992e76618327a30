//! The command line (clap) and what each command does.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use rayon::prelude::*;

use crate::config_file::Overrides;
use crate::faults::FaultKind;
use crate::metrics::{Summary, summarize};
use crate::output::{ensure_dir, write_json, write_timeseries};
use crate::plant::ContinuousWing;
use crate::poles::{closed_loop_poles, describe, discrete_to_continuous};
use crate::registry::simulate;
use crate::run::RunSpec;
use crate::scenario::{ModeName, Precision, PresetName, ReferenceName, ScenarioName};
use crate::trace::{Record, Trace};
use crate::{experiments, linalg, plots, table};

/// Reproduces the experiments of Abouheaf, Gueaieb and Spinello (2019) on the flexible-wing
/// aircraft's lateral model with the adaptrack controller: standalone tracker (STA1/STA2) and
/// optimized tracker (OTA1/OTA2), nominal and uncertain scenarios.
///
/// With no command, runs the four learned modes on the nominal scenario (robust preset, f64),
/// prints the comparison table and writes every time series, summary and figure to `out/`.
#[derive(Parser, Debug)]
#[command(name = "host-sim", version, verbatim_doc_comment)]
pub struct Cli {
    /// What to do (default: `reproduce` with its defaults).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the four learned modes on one scenario, print the comparison table, write all outputs.
    Reproduce(ReproduceArgs),
    /// Run one experiment and write timeseries.csv, summary.json and the figures into a folder.
    Run(RunArgs),
    /// Print the open-loop and closed-loop continuous-time poles for optimizer gains K (u = +K x).
    Poles(PolesArgs),
    /// Run the four learned modes and the four baselines (lqt, pid, fixed3, pi-ls) side by side,
    /// with ratios to the model-based LQT.
    Compare(CompareArgs),
    /// Monte Carlo over seeds (in parallel): fraction bounded and median / p90 / worst metrics.
    Sweep(SweepArgs),
    /// The paper's value-function figure: Gamma^r along the run for five random initial
    /// conditions, Algorithm 1 (OTA1) dashed and Algorithm 2 (OTA2) solid.
    ValueFunction(ValueFunctionArgs),
    /// Print the documented search that tunes the pid and fixed3 baselines, and its result.
    Tune,
    /// The regulator check: the optimizer alone learning online (tracker off, reference 0) against
    /// the model-based discounted DARE gain.
    Regulator(RegulatorArgs),
    /// The seeded plant suite: N generated plants (orders 1 to 6, lags, resonances, integrators,
    /// delays, limits; host_sim::plant_file::suite), each with the learner, the LQT and the tuned
    /// PID; one row per plant, a summary, and suite.json.
    Suite(SuiteArgs),
}

/// Arguments of `suite`.
#[derive(Args, Debug, Clone)]
pub struct SuiteArgs {
    /// Plants: seeds 0 .. N-1.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub seeds: u64,
    /// Measurement noise of standard deviation F times each state's scale (seeded per plant).
    #[arg(long, value_name = "F", value_parser = non_negative)]
    pub noise: Option<f64>,
    /// Quantise each state's measurement to Q times its scale.
    #[arg(long, value_name = "Q", value_parser = non_negative)]
    pub quantisation: Option<f64>,
    /// B drifts linearly from 1 to this factor over each run.
    #[arg(long, value_name = "B", value_parser = positive_factor)]
    pub drift: Option<f64>,
    /// The learner's precision.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// How the learner evaluates its policies: bellman or model.
    #[arg(long, value_name = "METHOD", default_value = "bellman", value_parser = learner_method)]
    pub method: crate::plant_file::defaults::LearnerMethod,
    /// Output folder (suite.json).
    #[arg(long, value_name = "DIR", default_value = "out/suite")]
    pub out: PathBuf,
}

fn positive_factor(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(format!("must be a positive factor, got {s}")) }
}

/// Arguments of `regulator`.
#[derive(Args, Debug, Clone)]
pub struct RegulatorArgs {
    /// Common experiment options (the mode is the regulator and the reference 0).
    #[command(flatten)]
    pub common: CommonArgs,
    /// Also write the result as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Options of the multi-run commands.
#[derive(Args, Debug, Clone)]
pub struct BatchArgs {
    /// Learning preset of the learned modes.
    #[arg(long, value_enum, default_value_t = PresetName::Robust)]
    pub preset: PresetName,
    /// Precision of the learned modes (baselines run in f64).
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// Duration in seconds (default: the scenario's, 10 s).
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// TOML file overriding the learned modes' preset (see `run --help`).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Also write the result as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// A plant file (docs/TUNING.md; examples in docs/plants/): the learner (`qlqt`), the
    /// model-based LQT and a tuned PID on that plant instead of the paper's wing.
    #[arg(long, value_name = "FILE.toml", conflicts_with_all = ["scenario", "preset", "config"])]
    pub plant: Option<PathBuf>,
    /// Measurement noise of a plant file.
    #[command(flatten)]
    pub noise: NoiseArgs,
}

/// Measurement noise on a plant file (`--plant`), overriding the file's `noise` and
/// `noise_seed`.
#[derive(Args, Debug, Clone, Default)]
pub struct NoiseArgs {
    /// White Gaussian measurement noise of standard deviation F times each state's scale (the
    /// learner setup's state scales), replacing the plant file's `noise`; every controller of a
    /// run sees the same realisation.
    #[arg(long = "noise", value_name = "F", value_parser = non_negative)]
    pub fraction: Option<f64>,
    /// Seed of the measurement noise (replaces the plant file's `noise_seed`).
    #[arg(long = "noise-seed", value_name = "S")]
    pub noise_seed: Option<u64>,
}

impl NoiseArgs {
    /// The options apply to a plant file only.
    fn check_no_plant(&self) -> Result<()> {
        if self.fraction.is_some() || self.noise_seed.is_some() {
            return Err(crate::plant_file::PlantFileError(
                "--noise and --noise-seed apply to a plant file (--plant FILE.toml)".into(),
            )
            .into());
        }
        Ok(())
    }
}

fn non_negative(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(format!("must be zero or positive, got {s}")) }
}

/// Arguments of `compare`.
#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    /// Scenario.
    #[arg(long, value_enum, default_value_t = ScenarioName::Nominal)]
    pub scenario: ScenarioName,
    /// Seed of the random streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Shared options.
    #[command(flatten)]
    pub batch: BatchArgs,
}

/// Arguments of `sweep`.
#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// Scenario.
    #[arg(long, value_enum, default_value_t = ScenarioName::Uncertain)]
    pub scenario: ScenarioName,
    /// Number of seeds (0 .. N-1).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub seeds: u64,
    /// Modes to run (repeatable; default: the four learned modes).
    #[arg(long = "mode", value_enum)]
    pub modes: Vec<ModeName>,
    /// Start every run of the Q-learning LQT modes from this learner snapshot (`run --save`).
    #[arg(long, value_name = "FILE")]
    pub restore: Option<PathBuf>,
    /// The Q-learning LQT learner's reference states NR, 2 (default) or 4 (as `run
    /// --reference-order`; a snapshot restores only into a learner of its own order).
    #[arg(long, value_name = "NR", value_parser = reference_order)]
    pub reference_order: Option<usize>,
    /// Shared options.
    #[command(flatten)]
    pub batch: BatchArgs,
}

/// Arguments of `value-function`.
#[derive(Args, Debug, Clone)]
pub struct ValueFunctionArgs {
    /// Seed of the five random initial conditions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Learning preset.
    #[arg(long, value_enum, default_value_t = PresetName::Robust)]
    pub preset: PresetName,
    /// Output PNG.
    #[arg(long, value_name = "FILE.png", default_value = "out/value_function.png")]
    pub out: PathBuf,
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a positive number of seconds, got {s}"))
    }
}

/// Options shared by the commands that run experiments.
#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    /// Scenario: `nominal` (Ts = 1 ms, 10 s, phi_d = 25 sin(2 pi t/10) deg) or `uncertain`
    /// (Ts = 5 ms, 10 s, A and B perturbed up to +-50% every tick, learning rates scaled by U(0, 2)).
    #[arg(long, value_enum, default_value_t = ScenarioName::Nominal)]
    pub scenario: ScenarioName,
    /// Learning preset: `robust` (the working variant) or `paper` (the paper as printed).
    #[arg(long, value_enum, default_value_t = PresetName::Robust)]
    pub preset: PresetName,
    /// Controller precision: `f64` (reproduction) or `f32` (what the firmware runs).
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// Seed of the random streams (plant perturbations, learning rates, probing, faults).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Duration in seconds (default: the scenario's, 10 s).
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Sample time in seconds (default: the scenario's; other values re-discretise the plant).
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds, allow_hyphen_values = true)]
    pub ts: Option<f64>,
    /// Roll reference (default: the scenario's): `nominal`, `uncertain`, `step` (10 deg at 1 s),
    /// `zero` (a regulator run).
    #[arg(long, value_enum)]
    pub reference: Option<ReferenceName>,
    /// TOML file overriding weights, rates, initial conditions, initial critics and actors, limits
    /// (see host-sim/src/config_file.rs for the keys; unknown keys are an error).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

impl CommonArgs {
    fn spec(&self, mode: ModeName) -> Result<RunSpec> {
        let overrides = match &self.config {
            Some(path) => Overrides::from_file(path)?,
            None => Overrides::default(),
        };
        Ok(RunSpec {
            preset: self.preset,
            precision: self.precision,
            seed: self.seed,
            duration: self.duration,
            ts: self.ts,
            reference: self.reference.map(ReferenceName::reference),
            overrides,
            ..RunSpec::new(mode, self.scenario)
        })
    }
}

/// Arguments of `reproduce`.
#[derive(Args, Debug, Clone)]
pub struct ReproduceArgs {
    /// Common experiment options.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,
}

impl Default for ReproduceArgs {
    fn default() -> Self {
        Self {
            common: CommonArgs {
                scenario: ScenarioName::Nominal,
                preset: PresetName::Robust,
                precision: Precision::F64,
                seed: 0,
                duration: None,
                ts: None,
                reference: None,
                config: None,
            },
            out: PathBuf::from("out"),
        }
    }
}

/// Arguments of `run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Controller: `sta1`, `sta2` (tracker only, Algorithm 1 or 2), `ota1`, `ota2` (tracker plus
    /// optimizer), `regulator` (optimizer only), or a baseline: `lqt`, `pid`, `fixed3`, `pi-ls`.
    #[arg(long, value_enum)]
    pub mode: ModeName,
    /// Common experiment options.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Output folder (default: out/run-MODE-SCENARIO).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Inject a fault: `dropout` (NaN bursts on the roll sensor), `stuck` (roll sensor frozen for
    /// 0.5 s), `spike` (outliers on the roll sensor), `saturation` (actuator clipped to +-5).
    #[arg(long, value_enum)]
    pub fault: Option<FaultKind>,
    /// Learner options (`--mode qlqt` and `qlqt-ota`).
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// Write the learner's snapshot at the end of the run to this file.
    #[arg(long, value_name = "FILE")]
    pub save: Option<PathBuf>,
    /// A plant file (docs/TUNING.md; examples in docs/plants/) instead of the paper's wing:
    /// `--mode qlqt` (the learner on defaults derived from the file), `lqt` or `pid`.
    #[arg(long, value_name = "FILE.toml", conflicts_with_all = ["scenario", "preset", "ts", "reference", "config", "fault", "change", "restore", "reference_order", "save"])]
    pub plant: Option<PathBuf>,
    /// Measurement noise of a plant file.
    #[command(flatten)]
    pub noise: NoiseArgs,
}

/// Options of the Q-learning LQT modes.
#[derive(Args, Debug, Clone, Default)]
pub struct LearnerArgs {
    /// The learner's initial policy gain over [x; w] = [v_l, p, r, phi, psi, phi_d, rate]:
    /// seven numbers K1,...,K7 (default zero); with `--reference-order 4` nine, w = [phi_d and
    /// its scaled differences up to the third].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_name = "K1,...,K7|K9")]
    pub initial_gain: Option<Vec<f64>>,
    /// The learner's reference states NR: 2 (default; a level and a rate, exact for one
    /// sinusoid) or 4 (the level and three scaled differences, exact for two sinusoids such as
    /// the uncertain scenario's reference).
    #[arg(long, value_name = "NR", value_parser = reference_order)]
    pub reference_order: Option<usize>,
    /// At time T seconds, scale the plant's continuous B (`b=F@T`: an actuator losing
    /// effectiveness) or A (`a=F@T`: the dynamics changing in flight) by F.
    #[arg(long, value_parser = crate::run::PlantChange::parse, value_name = "a=F@T|b=F@T")]
    pub change: Option<crate::run::PlantChange>,
    /// Start the learner from this snapshot (written by `run --save`).
    #[arg(long, value_name = "FILE")]
    pub restore: Option<PathBuf>,
}

/// `--reference-order`: one of [`crate::qlqt::REFERENCE_ORDERS`].
fn reference_order(value: &str) -> std::result::Result<usize, String> {
    match value.parse::<usize>() {
        Ok(nr) if crate::qlqt::REFERENCE_ORDERS.contains(&nr) => Ok(nr),
        _ => Err(format!("the wing's learner has {:?} reference states", crate::qlqt::REFERENCE_ORDERS)),
    }
}

impl LearnerArgs {
    fn apply(&self, spec: RunSpec) -> Result<RunSpec> {
        let restore = match &self.restore {
            Some(path) => Some(std::fs::read(path).with_context(|| format!("reading {}", path.display()))?),
            None => None,
        };
        if (self.initial_gain.is_some() || restore.is_some() || self.reference_order.is_some())
            && !spec.mode.is_qlqt()
        {
            anyhow::bail!(
                "--initial-gain, --reference-order and --restore apply to --mode qlqt and qlqt-ota only"
            );
        }
        Ok(RunSpec {
            initial_gain: self.initial_gain.clone(),
            reference_order: self.reference_order,
            change: self.change,
            restore,
            ..spec
        })
    }
}

/// Arguments of `poles`.
#[derive(Args, Debug, Clone)]
pub struct PolesArgs {
    /// Optimizer gains K = k1,k2,k3,k4,k5 of u = +K x, x = [v_l, p, r, phi, psi].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    pub gains: Vec<f64>,
    /// Sample time of the discrete model the gains act on, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = flexwing::TS_PAPER, value_parser = positive_seconds, allow_hyphen_values = true)]
    pub ts: f64,
}

/// Writes one run's files into `dir`.
pub fn write_run(trace: &Trace, summary: &Summary, dir: &Path) -> Result<()> {
    ensure_dir(dir)?;
    write_timeseries(trace, &dir.join("timeseries.csv"))?;
    write_json(summary, &dir.join("summary.json"))?;
    plots::run_figures(trace, dir, &format!("{} {} {}", summary.mode, summary.scenario, summary.preset))
}

fn run_one(spec: &RunSpec) -> Result<(Trace, Summary)> {
    let trace = simulate(spec, Record::ALL).with_context(|| format!("running {}", spec.mode.label()))?;
    let mut summary = summarize(&trace, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
    if spec.mode.is_qlqt() {
        summary.qlqt = Some(crate::qlqt_report::report(spec, &trace)?);
    }
    Ok((trace, summary))
}

/// `reproduce`: the four learned modes side by side.
pub fn reproduce(args: &ReproduceArgs) -> Result<Vec<Summary>> {
    ensure_dir(&args.out)?;
    let specs: Vec<RunSpec> =
        ModeName::LEARNED.iter().map(|m| args.common.spec(*m)).collect::<Result<_>>()?;
    let runs: Vec<(Trace, Summary)> = specs.par_iter().map(run_one).collect::<Result<_>>()?;
    for (trace, summary) in &runs {
        write_run(trace, summary, &args.out.join(&summary.mode))?;
    }
    let summaries: Vec<Summary> = runs.iter().map(|r| r.1.clone()).collect();
    let labelled: Vec<(String, &Trace)> = runs.iter().map(|(t, s)| (s.mode.to_uppercase(), t)).collect();
    plots::comparison_figures(&labelled, &args.out)?;
    let naci: Vec<(String, f64)> = summaries.iter().map(|s| (s.mode.to_uppercase(), s.naci)).collect();
    plots::bars(&args.out.join("naci.png"), "NACI per mode", "NACI", &naci)?;
    write_json(&summaries, &args.out.join("comparison.json"))?;
    let c = &args.common;
    println!(
        "{} scenario, {} preset, {} precision, seed {}",
        c.scenario.label(),
        c.preset.label(),
        c.precision.label(),
        c.seed
    );
    println!("{}", table::comparison(&summaries));
    println!("wrote time series, summaries and figures to {}", args.out.display());
    Ok(summaries)
}

/// `run`: one experiment.
/// (With `--plant`, see [`run_command`].)
pub fn run(args: &RunArgs) -> Result<Summary> {
    let spec = args.learner.apply(RunSpec { fault: args.fault, ..args.common.spec(args.mode)? })?;
    let dir = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("out/run-{}-{}", args.mode.label(), args.common.scenario.label()))
    });
    ensure_dir(&dir)?;
    let (trace, summary) = if let Some(path) = &args.save {
        if !spec.mode.is_qlqt() {
            anyhow::bail!("--save applies to --mode qlqt and qlqt-ota only");
        }
        let mut policy = crate::registry::build_policy(&spec)?;
        let trace = crate::trace::simulate_with(&spec, policy.as_mut(), Record::ALL)?;
        let image = policy.snapshot().context("the learner made no snapshot")?;
        std::fs::write(path, &image).with_context(|| format!("writing {}", path.display()))?;
        let mut summary = summarize(&trace, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
        summary.qlqt = Some(crate::qlqt_report::report(&spec, &trace)?);
        (trace, summary)
    } else {
        run_one(&spec)?
    };
    write_run(&trace, &summary, &dir)?;
    println!("{}", table::comparison(std::slice::from_ref(&summary)));
    if let Some(q) = &summary.qlqt {
        print_learner_report(q);
    }
    if let Some(f) = &summary.fault {
        println!(
            "fault {}: {} corrupted samples, {} flagged as faults; RMS error {:.4} deg during, {:.4} deg after; recovered {}",
            f.kind,
            f.injected_ticks,
            f.ticks_in_fault,
            f.rms_during_deg,
            f.rms_after_deg,
            f.recovery_s.map_or("never".to_string(), |t| format!("{t:.3} s after the last fault")),
        );
    }
    println!("wrote {}", dir.display());
    Ok(summary)
}

/// `run`, on the wing or (`--plant`) on a plant file.
pub fn run_command(args: &RunArgs) -> Result<()> {
    match &args.plant {
        Some(path) => plant_commands::run(args, path),
        None => {
            args.noise.check_no_plant()?;
            run(args).map(|_| ())
        }
    }
}

/// Prints the learner's report of a run: its gain, the LQT's, and how it converged.
pub fn print_learner_report(q: &crate::metrics::QlqtSummary) {
    let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(", ");
    println!("policy gain K = [{}]", fmt(&q.policy_gain));
    if let Some(k) = &q.lqt_gain {
        println!("LQT gain      = [{}]", fmt(k));
    }
    let opt = |v: Option<f64>| v.map_or("none".to_string(), |x| format!("{x:.4}"));
    println!(
        "gain error {} converged_s {} reconverged_s {} frozen_jtrk_ratio {} adopted {} reverted {}",
        opt(q.gain_error_rel),
        opt(q.converged_s),
        opt(q.reconverged_s),
        opt(q.frozen_jtrk_ratio),
        q.adopted,
        q.reverted
    );
}

/// `poles`: open-loop and closed-loop poles for given gains.
pub fn poles(args: &PolesArgs) -> Result<()> {
    let k: [f64; 5] = args.gains.as_slice().try_into().context("--gains takes exactly five numbers")?;
    if k.iter().any(|v| !v.is_finite()) {
        anyhow::bail!("--gains must be finite numbers");
    }
    let (a, b) = ContinuousWing::paper().discretize(args.ts);
    let open = discrete_to_continuous(&linalg::eigenvalues(&a), args.ts);
    let closed = closed_loop_poles(&a, &b, &k, args.ts);
    println!("open-loop poles   (s = ln(lambda)/Ts, eigenvalues of A):     {}", describe(&open));
    println!("closed-loop poles (s = ln(lambda)/Ts, eigenvalues of A + B K): {}", describe(&closed));
    Ok(())
}

/// Runs the parsed command line.
pub fn execute(cli: Cli) -> Result<()> {
    match cli.command {
        None => reproduce(&ReproduceArgs::default()).map(|_| ()),
        Some(Command::Reproduce(a)) => reproduce(&a).map(|_| ()),
        Some(Command::Run(a)) => run_command(&a),
        Some(Command::Poles(a)) => poles(&a),
        Some(Command::Compare(a)) => compare(&a),
        Some(Command::Sweep(a)) => sweep(&a),
        Some(Command::ValueFunction(a)) => value_function(&a),
        Some(Command::Tune) => tune(),
        Some(Command::Regulator(a)) => regulator(&a),
        Some(Command::Suite(a)) => suite(&a),
    }
}

fn batch_spec(scenario: ScenarioName, seed: u64, batch: &BatchArgs) -> Result<RunSpec> {
    let overrides = match &batch.config {
        Some(path) => Overrides::from_file(path)?,
        None => Overrides::default(),
    };
    Ok(RunSpec {
        duration: batch.duration,
        overrides,
        ..experiments::base_spec(scenario, batch.preset, batch.precision, seed)
    })
}

fn check_json_target(path: &Option<PathBuf>) -> Result<()> {
    if let Some(dir) = path.as_ref().and_then(|p| p.parent()).filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir)?;
    }
    Ok(())
}

/// `compare`: every controller on one scenario and seed.
pub fn compare(args: &CompareArgs) -> Result<()> {
    check_json_target(&args.batch.json)?;
    if let Some(path) = &args.batch.plant {
        return plant_commands::compare(args, path);
    }
    args.batch.noise.check_no_plant()?;
    let spec = batch_spec(args.scenario, args.seed, &args.batch)?;
    let rows = experiments::compare(&spec)?;
    println!(
        "{} scenario, seed {}, {} preset, {} precision (learned modes); ratios are to lqt",
        args.scenario.label(),
        args.seed,
        args.batch.preset.label(),
        args.batch.precision.label()
    );
    println!("{}", table::compare(&rows));
    if let Some(path) = &args.batch.json {
        write_json(&rows, path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `sweep`: Monte Carlo over seeds.
pub fn sweep(args: &SweepArgs) -> Result<()> {
    check_json_target(&args.batch.json)?;
    if let Some(path) = &args.batch.plant {
        return plant_commands::sweep(args, path);
    }
    args.batch.noise.check_no_plant()?;
    let modes = if args.modes.is_empty() { ModeName::LEARNED.to_vec() } else { args.modes.clone() };
    let mut spec = batch_spec(args.scenario, 0, &args.batch)?;
    if let Some(path) = &args.restore {
        spec.restore = Some(std::fs::read(path).with_context(|| format!("reading {}", path.display()))?);
    }
    if (spec.restore.is_some() || args.reference_order.is_some()) && !modes.iter().any(|m| m.is_qlqt()) {
        anyhow::bail!("--reference-order and --restore apply to --mode qlqt and qlqt-ota only");
    }
    spec.reference_order = args.reference_order;
    let result = experiments::sweep(&spec, &modes, args.seeds as usize)?;
    println!(
        "{} scenario, seeds 0..{}, {} preset, {} precision: {:.1} s on {} threads",
        result.scenario,
        result.seeds,
        result.preset,
        result.precision,
        result.elapsed_s,
        rayon::current_num_threads()
    );
    println!("{}", table::sweep(&result));
    if let Some(path) = &args.batch.json {
        write_json(&result, path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `value-function`: the paper's figure of Gamma^r for five random initial conditions.
pub fn value_function(args: &ValueFunctionArgs) -> Result<()> {
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir)?;
    }
    let spec = experiments::base_spec(ScenarioName::Nominal, args.preset, Precision::F64, args.seed);
    experiments::value_function(&spec, &args.out)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// `tune`: the baselines' search and its result.
pub fn tune() -> Result<()> {
    let start = std::time::Instant::now();
    let (pid, fixed3) = crate::baselines::tuning::tuned();
    println!("search: see host-sim/src/baselines/tuning.rs (nominal scenario, minimising jtrk)");
    println!(
        "pid    [Kp, Ki, Kd] = [{:.6}, {:.6}, {:.6}]  jtrk {:.6}  ({} runs)",
        pid.gains[0], pid.gains[1], pid.gains[2], pid.jtrk, pid.evaluations
    );
    println!(
        "fixed3 K = [{:.6}, {:.6}, {:.6}]  jtrk {:.6}  ({} runs)",
        fixed3.gains[0], fixed3.gains[1], fixed3.gains[2], fixed3.jtrk, fixed3.evaluations
    );
    println!("took {:.2} s", start.elapsed().as_secs_f64());
    Ok(())
}

/// `regulator`: the learned regulator against the discounted DARE.
pub fn regulator(args: &RegulatorArgs) -> Result<()> {
    check_json_target(&args.json)?;
    let spec = args.common.spec(ModeName::Regulator)?;
    let r = experiments::regulator_check(&spec)?;
    let fmt = |g: &[f64; 5]| g.iter().map(|v| format!("{v:.5}")).collect::<Vec<_>>().join(", ");
    println!("regulator check, {} preset, discount {}", r.preset, r.discount);
    println!("  DARE gain    K = [{}]", fmt(&r.dare_gain));
    println!("  learned gain K = [{}]", fmt(&r.learned_gain));
    for (t, e) in &r.relative_error {
        println!("  |K - K_dare| / |K_dare| at {t:>5.2} s: {:.2}%", 100.0 * e);
    }
    match r.within_10pct_from_s {
        Some(t) => println!("  within 10% from t = {t:.3} s on"),
        None => println!("  not within 10% at the end of the run"),
    }
    if let Some(path) = &args.json {
        write_json(&r, path)?;
    }
    Ok(())
}

/// The `--method` argument.
fn learner_method(name: &str) -> Result<crate::plant_file::defaults::LearnerMethod, String> {
    crate::plant_file::defaults::LearnerMethod::parse(name).map_err(|e| e.0)
}

/// `suite`: the seeded plant suite.
pub fn suite(args: &SuiteArgs) -> Result<()> {
    use crate::plant_file::suite::{SuiteOptions, run_suite};
    if !matches!(args.precision, Precision::F64 | Precision::F32) {
        return Err(crate::plant_file::PlantFileError(format!(
            "the suite runs the learner in f64 or f32, not {}",
            args.precision.label()
        ))
        .into());
    }
    ensure_dir(&args.out)?;
    let options = SuiteOptions {
        seeds: args.seeds as usize,
        noise: args.noise,
        quantisation: args.quantisation,
        drift: args.drift,
        precision: args.precision,
        probe_seed: 0,
        method: args.method,
    };
    let result = run_suite(&options);
    println!("{}", crate::plant_file::report::suite_table(&result.rows));
    println!("{}", crate::plant_file::report::suite_summary(&result));
    let path = args.out.join("suite.json");
    write_json(&result, &path)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// `run`, `compare` and `sweep` with `--plant FILE.toml`.
mod plant_commands {
    use std::path::{Path, PathBuf};

    use anyhow::Result;

    use super::{CompareArgs, NoiseArgs, RunArgs, SweepArgs, check_json_target};
    use crate::output::write_json;
    use crate::plant_file::report::{compare_table, run_table, sweep_table, write_run};
    use crate::plant_file::{
        PlantFileError, PlantRun, PlantSpec, compare as compare_plant, run_mode, sweep as sweep_plant,
    };
    use crate::scenario::{ModeName, Precision};

    fn usage(message: String) -> anyhow::Error {
        PlantFileError(message).into()
    }

    fn load(
        path: &Path,
        duration: Option<f64>,
        precision: Precision,
        initial_gain: Option<&[f64]>,
        noise: &NoiseArgs,
    ) -> Result<PlantRun> {
        if !matches!(precision, Precision::F64 | Precision::F32) {
            return Err(usage(format!(
                "--plant runs the learner in f64 or f32, not {} (the fixed-point types are the paper's controller's)",
                precision.label()
            )));
        }
        let mut spec = PlantSpec::from_file(path)?;
        if let Some(d) = duration {
            spec.duration = d;
        }
        if let Some(seed) = noise.noise_seed {
            spec.noise_seed = seed;
        }
        let run = PlantRun { precision, ..PlantRun::new(spec, initial_gain)? };
        Ok(match noise.fraction {
            Some(f) => run.with_noise_fraction(f),
            None => run,
        })
    }

    fn check_mode(mode: ModeName) -> Result<()> {
        if matches!(mode, ModeName::Qlqt | ModeName::Lqt | ModeName::Pid) {
            Ok(())
        } else {
            Err(usage(format!(
                "--mode {} is the paper's wing controller; with --plant use qlqt, lqt or pid",
                mode.label()
            )))
        }
    }

    /// `run --plant`.
    pub fn run(args: &RunArgs, path: &Path) -> Result<()> {
        check_mode(args.mode)?;
        let c = &args.common;
        if args.learner.initial_gain.is_some() && args.mode != ModeName::Qlqt {
            return Err(usage("--initial-gain applies to --mode qlqt".into()));
        }
        let run = load(path, c.duration, c.precision, args.learner.initial_gain.as_deref(), &args.noise)?;
        let (trace, summary) = run_mode(&run, args.mode, c.seed)?;
        let dir = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("out/run-{}-{}", args.mode.label(), run.spec.name)));
        write_run(&trace, &summary, &dir)?;
        println!("{}", run_table(&summary));
        if let Some(q) = &summary.qlqt {
            super::print_learner_report(q);
        }
        println!("wrote {}", dir.display());
        Ok(())
    }

    /// `compare --plant`.
    pub fn compare(args: &CompareArgs, path: &Path) -> Result<()> {
        let run = load(path, args.batch.duration, args.batch.precision, None, &args.batch.noise)?;
        let rows = compare_plant(&run, args.seed)?;
        println!("{} (plant file {}), seed {}; ratios are to lqt", run.spec.name, path.display(), args.seed);
        println!("{}", compare_table(&rows));
        if let Some(json) = &args.batch.json {
            check_json_target(&args.batch.json)?;
            write_json(&rows, json)?;
            println!("wrote {}", json.display());
        }
        Ok(())
    }

    /// `sweep --plant`.
    pub fn sweep(args: &SweepArgs, path: &Path) -> Result<()> {
        if args.restore.is_some() || args.reference_order.is_some() {
            return Err(usage(
                "--restore and --reference-order apply to the wing's learner, not to --plant".into(),
            ));
        }
        let modes = if args.modes.is_empty() { vec![ModeName::Qlqt] } else { args.modes.clone() };
        for m in &modes {
            check_mode(*m)?;
        }
        let run = load(path, args.batch.duration, args.batch.precision, None, &args.batch.noise)?;
        let rows = sweep_plant(&run, &modes, args.seeds as usize)?;
        println!("{} (plant file {}), seeds 0..{}", run.spec.name, path.display(), args.seeds);
        println!("{}", sweep_table(&rows));
        if let Some(json) = &args.batch.json {
            write_json(&rows, json)?;
            println!("wrote {}", json.display());
        }
        Ok(())
    }
}
