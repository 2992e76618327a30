//! The command line (clap) and what each command does.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use rayon::prelude::*;

use crate::config_file::Overrides;
use crate::metrics::{Summary, summarize};
use crate::output::{ensure_dir, write_json, write_timeseries};
use crate::plant::ContinuousWing;
use crate::poles::{closed_loop_poles, describe, discrete_to_continuous};
use crate::scenario::{ModeName, Precision, PresetName, ScenarioName};
use crate::sim::{Record, RunSpec, Trace, simulate};
use crate::{linalg, plots, table};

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
    /// optimizer).
    #[arg(long, value_enum)]
    pub mode: ModeName,
    /// Common experiment options.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Output folder (default: out/run-MODE-SCENARIO).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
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
    let summary = summarize(&trace, spec.mode, spec.scenario, spec.preset, spec.precision, spec.seed);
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
pub fn run(args: &RunArgs) -> Result<Summary> {
    let spec = args.common.spec(args.mode)?;
    let dir = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("out/run-{}-{}", args.mode.label(), args.common.scenario.label()))
    });
    ensure_dir(&dir)?;
    let (trace, summary) = run_one(&spec)?;
    write_run(&trace, &summary, &dir)?;
    println!("{}", table::comparison(std::slice::from_ref(&summary)));
    println!("wrote {}", dir.display());
    Ok(summary)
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
        Some(Command::Run(a)) => run(&a).map(|_| ()),
        Some(Command::Poles(a)) => poles(&a),
    }
}
