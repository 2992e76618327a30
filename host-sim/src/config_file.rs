//! TOML overrides of a preset: any field of the controller's configuration, and the plant's
//! initial state. Unknown keys are an error that names the key.
//!
//! ```toml
//! [tracker]
//! error_weight = 1e-4            # scalar (times I), diagonal list, or full matrix
//! initial_gain = [1.0, 0.0, 0.0]
//! [tracker.learning]
//! critic_rate = 0.05
//! normalized = true
//! [optimizer]
//! state_weight = [0.0625, 25, 25, 100, 100]
//! critic_action = "applied"      # or "own"
//! [plant]
//! initial_state = [40, 1.6, 0.8, -0.8, 0.2]
//! [actuator]
//! lower = -2.0
//! upper = 2.0
//! rate_limit = 0.05
//! [safety]
//! hold_ticks = 20
//! ```
//!
//! The file is not a copy of the configuration's fields: it is merged into the preset's own
//! serialised form (the core's `serde` feature, [`adaptrack::config_serde`]), table by table, and
//! the result is read back as the core's types, which name any unknown key and read a matrix as a
//! number (times I), a diagonal or its rows. Keys are the configuration's field names
//! (`[tracker.learning.critic] rate = 0.05`, `[actuator.limits]`, `[optimizer.probing]`), plus the
//! short forms of the file's first version: in a `learning` table, `critic_rate`, `regressor`,
//! `normalized`, `discount` and `rls_forgetting`, `rls_initial_covariance`,
//! `rls_max_covariance_trace` for the fields of its `critic` table (`rate`, ..., `forgetting`,
//! ...); in `[actuator]`, `lower` and `upper` for `limits.lower` and `limits.upper`. A `critic`
//! table holds the settings of the loop's update: `algorithm`, `regressor`, `rate`, `normalized`
//! and `discount` for the `paper` and `robust` presets' gradient updates, `discount`,
//! `forgetting`, `initial_covariance` and `max_covariance_trace` for the `rls` preset's recursive
//! least squares; a key of the other update is an unknown field there. A `probing` table whose
//! `amplitude` is not positive switches that loop's noise off. The mode and the critics'
//! algorithm are chosen by `--mode`, not here.

use anyhow::{Context, Result, anyhow, bail};
use serde::Deserialize;
use toml::{Table, Value};

use adaptrack::critic::UpdateSettings;
use adaptrack::{Algorithm, ControllerConfig, Mode};
use flexwing::presets::{WingConfig, WingRlsConfig};

use crate::plant::State;

/// The short keys of a loop's `learning` table and the paths (below that table) they stand for.
const LEARNING_SHORT_KEYS: [(&str, &[&str]); 7] = [
    ("critic_rate", &["critic", "rate"]),
    ("regressor", &["critic", "regressor"]),
    ("normalized", &["critic", "normalized"]),
    ("discount", &["critic", "discount"]),
    ("rls_forgetting", &["critic", "forgetting"]),
    ("rls_initial_covariance", &["critic", "initial_covariance"]),
    ("rls_max_covariance_trace", &["critic", "max_covariance_trace"]),
];

/// The short keys of the `actuator` table.
const ACTUATOR_SHORT_KEYS: [(&str, &[&str]); 2] =
    [("lower", &["limits", "lower"]), ("upper", &["limits", "upper"])];

/// The keys `--mode` chooses.
const CHOSEN_BY_MODE: [&[&str]; 3] = [
    &["mode"],
    &["tracker", "learning", "critic", "algorithm"],
    &["optimizer", "learning", "critic", "algorithm"],
];

/// The loops, each with its own `learning` and `probing` tables.
const LOOPS: [&str; 2] = ["tracker", "optimizer"];

/// A critic update's settings in `f64`, as the override file's merge reads and writes them: back
/// in `T` they are the settings `C` they came from.
pub trait InF64<T: adaptrack::Scalar, C>:
    UpdateSettings<f64, Cast<T> = C> + serde::Serialize + serde::de::DeserializeOwned
{
}

impl<T: adaptrack::Scalar, C, W> InF64<T, C> for W where
    W: UpdateSettings<f64, Cast<T> = C> + serde::Serialize + serde::de::DeserializeOwned
{
}

/// The `[plant]` table.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlantOverrides {
    /// X_0 (5 entries, SI, rad).
    initial_state: Option<Vec<f64>>,
}

/// The whole override file: the controller's part, its short keys resolved, and the plant's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Merged into the preset's serialised configuration.
    controller: Table,
    /// X_0, if overridden.
    initial_state: Option<State>,
}

/// A TOML error on one line.
fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string().trim().replace('\n', " ")
}

fn vector5(v: &[f64], key: &str) -> Result<State> {
    if v.len() != 5 {
        bail!("{key}: expected 5 entries, got {}", v.len());
    }
    Ok(State::from_column_slice(v))
}

/// The table at `path` below `table`, created if absent.
fn table_at<'a>(table: &'a mut Table, path: &[&str], prefix: &str) -> Result<&'a mut Table> {
    let mut here = table;
    for key in path {
        let entry = here.entry(key.to_string()).or_insert_with(|| Value::Table(Table::new()));
        here = match entry {
            Value::Table(t) => t,
            _ => bail!("{prefix}.{key}: expected a table"),
        };
    }
    Ok(here)
}

/// Moves each short key of `table` (called `prefix`) to the path it stands for.
fn resolve_short_keys(table: &mut Table, short_keys: &[(&str, &[&str])], prefix: &str) -> Result<()> {
    for (short, path) in short_keys {
        let Some(value) = table.remove(*short) else { continue };
        let Some((last, parents)) = path.split_last() else { continue };
        let parent = table_at(table, parents, prefix)?;
        if parent.contains_key(*last) {
            bail!("{prefix}.{short}: given twice (also as {prefix}.{})", path.join("."));
        }
        parent.insert(last.to_string(), value);
    }
    Ok(())
}

/// The value at `path` below `table`, if any.
fn lookup<'a>(table: &'a Table, path: &[&str]) -> Option<&'a Value> {
    let (first, rest) = path.split_first()?;
    rest.iter().try_fold(table.get(*first)?, |v, key| v.as_table()?.get(*key))
}

/// Overrides `base` with `file`: tables merge key by key, any other value replaces.
fn merge(base: &mut Table, file: &Table) {
    for (key, value) in file {
        match (base.get_mut(key), value) {
            (Some(Value::Table(b)), Value::Table(f)) => merge(b, f),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// True if the file switches a loop's probing off (an amplitude that is not positive).
fn probing_off(file: &Table, loop_name: &str) -> bool {
    let amplitude = lookup(file, &[loop_name, "probing", "amplitude"]);
    let value = amplitude.and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
    value.is_some_and(|a| a.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
}

/// `preset` serialised, with the file's `controller` table merged in.
fn merged(preset: &impl serde::Serialize, controller: &Table) -> Result<Value> {
    let Value::Table(mut value) = Value::try_from(preset).context("cannot serialise the preset")? else {
        bail!("the preset does not serialise to a table");
    };
    merge(&mut value, controller);
    for loop_name in LOOPS {
        if probing_off(controller, loop_name)
            && let Some(Value::Table(t)) = value.get_mut(loop_name)
        {
            t.remove("probing");
        }
    }
    Ok(Value::Table(value))
}

/// A merged configuration read back (an error names the key, on one line).
fn read<C: serde::de::DeserializeOwned>(value: Value) -> Result<C, toml::de::Error> {
    C::deserialize(value)
}

impl Overrides {
    /// Reads and parses a TOML file.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_toml(&text).with_context(|| format!("in {}", path.display()))
    }

    /// Parses TOML text. An unknown key is refused here; a matrix of the wrong size, or a value
    /// out of its type's range, when the overrides are applied to a preset.
    pub fn from_toml(text: &str) -> Result<Self> {
        let mut controller: Table = toml::from_str(text).map_err(|e| anyhow!("{}", one_line(e)))?;
        let initial_state = match controller.remove("plant") {
            Some(plant) => {
                let plant: PlantOverrides =
                    plant.try_into().map_err(|e| anyhow!("plant: {}", one_line(e)))?;
                plant.initial_state.map(|v| vector5(&v, "plant.initial_state")).transpose()?
            }
            None => None,
        };
        for loop_name in LOOPS {
            if let Some(Value::Table(t)) = controller.get_mut(loop_name)
                && let Some(Value::Table(learning)) = t.get_mut("learning")
            {
                resolve_short_keys(learning, &LEARNING_SHORT_KEYS, &format!("{loop_name}.learning"))?;
            }
        }
        if let Some(Value::Table(actuator)) = controller.get_mut("actuator") {
            resolve_short_keys(actuator, &ACTUATOR_SHORT_KEYS, "actuator")?;
        }
        for path in CHOSEN_BY_MODE {
            if lookup(&controller, path).is_some() {
                bail!("{}: chosen by --mode, not by the file", path.join("."));
            }
        }
        // Every key must name a field: checked against the robust and the rls presets (their
        // sizes may not be the ones the overrides are applied to, so only a key unknown to both
        // fails here; one of the other critic update fails when the overrides are applied).
        let robust = flexwing::presets::wing_robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let rls = flexwing::presets::wing_rls::<f64>(Mode::TrackerAndOptimizer);
        let checked: Result<WingConfig<f64>, _> = read(merged(&robust, &controller)?);
        let checked_rls: Result<WingRlsConfig<f64>, _> = read(merged(&rls, &controller)?);
        let unknown = |e: &toml::de::Error| e.to_string().starts_with("unknown field");
        if let (Err(e), Err(e_rls)) = (checked, checked_rls)
            && unknown(&e)
            && unknown(&e_rls)
        {
            bail!("{}", one_line(e));
        }
        Ok(Self { controller, initial_state })
    }

    /// The initial state, if overridden.
    pub fn initial_state(&self) -> Result<Option<State>> {
        Ok(self.initial_state)
    }

    /// Applies the overrides to a configuration (validation happens when the controller is
    /// built), whatever its sizes and its critics' updates (CX, CE: their settings). The merge
    /// runs in `f64`; values go back to `T` as [`ControllerConfig::cast`] converts them (the
    /// preset's exactly).
    pub fn apply<
        T: adaptrack::Scalar,
        const N: usize,
        const M: usize,
        const D: usize,
        const NE: usize,
        const NC: usize,
        const NS: usize,
        const DE: usize,
        CX: UpdateSettings<T, Cast<f64>: InF64<T, CX>>,
        CE: UpdateSettings<T, Cast<f64>: InF64<T, CE>>,
    >(
        &self,
        cfg: &mut ControllerConfig<T, N, M, D, NE, NC, NS, DE, CX, CE>,
    ) -> Result<()> {
        if !self.controller.is_empty() {
            let wide: ControllerConfig<f64, N, M, D, NE, NC, NS, DE, CX::Cast<f64>, CE::Cast<f64>> =
                read(merged(&cfg.cast::<f64>(), &self.controller)?)
                    .map_err(|e| anyhow!("{}", one_line(e)))?;
            *cfg = wide.cast();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::optimizer::CriticAction;
    use adaptrack::{ActorStep, Regressor};
    use flexwing::presets;
    use nalgebra::SMatrix;

    #[test]
    fn overrides_apply() {
        let o = Overrides::from_toml(
            "[tracker]\ninitial_gain = [2, 0, 0]\n[tracker.learning]\ncritic_rate = 0.05\n\
             [optimizer]\nstate_weight = 3.0\n[actuator]\nlower = -1\nupper = 1\n",
        )
        .unwrap();
        let mut cfg = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        o.apply(&mut cfg).unwrap();
        assert_eq!(cfg.tracker.initial_gain[0], 2.0);
        // The rls preset's critics learn by recursive least squares: no critic rate there.
        let mut rls = presets::wing_rls::<f64>(Mode::TrackerOnly);
        let err = o.apply(&mut rls).unwrap_err().to_string();
        assert!(err.contains("unknown field `rate`") && err.contains("tracker.learning.critic"), "{err}");
        let sized =
            Overrides::from_toml("[tracker]\ninitial_gain = [2, 0, 0]\n[optimizer]\nstate_weight = 3.0\n");
        sized.unwrap().apply(&mut rls).unwrap();
        assert_eq!((rls.tracker.initial_gain[0], rls.optimizer.state_weight[(4, 4)]), (2.0, 3.0));
        let too_big = Overrides::from_toml("[tracker]\nerror_weight = [1, 2, 3]\n").unwrap();
        assert!(too_big.apply(&mut rls).is_err(), "a 3 x 3 S does not fit the rls tracker");
        assert_eq!(cfg.tracker.learning.critic.rate, 0.05);
        assert_eq!(cfg.optimizer.state_weight[(4, 4)], 3.0);
        assert!(cfg.actuator.limits.is_some());
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Overrides::from_toml("[tracker]\nbogus_key = 1\n").unwrap_err().to_string();
        assert!(err.contains("bogus_key"), "{err}");
    }

    #[test]
    fn wrong_size_is_named() {
        let o = Overrides::from_toml("[tracker]\ninitial_gain = [1, 2]\n").unwrap();
        let mut cfg = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        let err = o.apply(&mut cfg).unwrap_err().to_string();
        assert!(err.contains("tracker.initial_gain"), "{err}");
    }

    /// Every key of the file's first version, each to a value the presets do not have.
    const EVERY_SHORT_KEY: &str = "
        [tracker]
        error_weight = [[2, 0.5, 0], [0.5, 3, 0], [0, 0, 4]]
        command_weight = 0.5
        error_scale = 2.0
        initial_critic = 3.0
        initial_gain = [[0.5, 0.25, 0.125]]
        [tracker.learning]
        regressor = 'basis-of-difference'
        critic_rate = 0.25
        normalized = false
        discount = 0.75
        actor_rate = 0.125
        control_guard = 0.5
        reject_guard_failure = false
        critic_limit = 1e3
        gain_limit = 1e2
        actor_step = 'toward-greedy'
        [tracker.probing]
        amplitude = 0.5
        decay = 0.25
        duration_ticks = 7
        seed = 3
        [optimizer]
        state_weight = [1, 2, 3, 4, 5]
        control_weight = 6
        critic_action = 'own'
        initial_critic = 7
        initial_gain = 0.5
        [optimizer.learning]
        critic_rate = 0.375
        [plant]
        initial_state = [1, 2, 3, 4, 5]
        [actuator]
        lower = -3
        upper = 4
        rate_limit = 0.5
        limited_learning = 'learn-applied'
        [safety]
        measurement_lower = [-1, -2, -3, -4, -5]
        measurement_upper = [1, 2, 3, 4, 5]
        reference_lower = -0.5
        reference_upper = 0.5
        hold_ticks = 9
        neutral_command = 0.25
    ";

    #[test]
    fn every_key_of_the_first_version_lands_in_its_field() {
        let o = Overrides::from_toml(EVERY_SHORT_KEY).unwrap();
        let mut c = presets::wing_robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        o.apply(&mut c).unwrap();
        let t = &c.tracker;
        let s3 = SMatrix::<f64, 3, 3>::new(2.0, 0.5, 0.0, 0.5, 3.0, 0.0, 0.0, 0.0, 4.0);
        assert_eq!(t.error_weight, s3);
        assert_eq!((t.command_weight, t.error_scale), (0.5, 2.0));
        assert_eq!(t.initial_critic, SMatrix::<f64, 4, 4>::identity() * 3.0);
        assert_eq!(t.initial_gain, SMatrix::<f64, 1, 3>::new(0.5, 0.25, 0.125));
        let l = &t.learning;
        assert_eq!(l.critic.regressor, Regressor::BasisOfDifference);
        assert_eq!((l.critic.rate, l.critic.normalized, l.critic.discount), (0.25, false, 0.75));
        assert_eq!((l.actor_rate, l.control_guard, l.reject_guard_failure), (0.125, 0.5, false));
        assert_eq!((l.critic_limit, l.gain_limit, l.actor_step), (1e3, 1e2, ActorStep::TowardGreedy));
        let p = t.probing.unwrap();
        assert_eq!((p.amplitude, p.decay, p.duration_ticks, p.seed), (0.5, 0.25, 7, 3));
        let op = &c.optimizer;
        assert_eq!(op.state_weight, SMatrix::<f64, 5, 5>::from_diagonal(&[1.0, 2.0, 3.0, 4.0, 5.0].into()));
        assert_eq!(op.control_weight[(0, 0)], 6.0);
        assert_eq!(op.critic_action, CriticAction::OwnCommand);
        assert_eq!(op.initial_critic, SMatrix::<f64, 6, 6>::identity() * 7.0);
        assert_eq!(op.initial_gain, SMatrix::<f64, 1, 5>::repeat(0.5));
        assert_eq!(op.learning.critic.rate, 0.375);
        assert_eq!(o.initial_state().unwrap(), Some(State::new(1.0, 2.0, 3.0, 4.0, 5.0)));
        let range = c.actuator.limits.unwrap();
        assert_eq!((range.lower[0], range.upper[0]), (-3.0, 4.0));
        assert_eq!(c.actuator.rate_limit.unwrap()[0], 0.5);
        assert_eq!(c.actuator.limited_learning, adaptrack::safety::LimitedLearning::LearnApplied);
        let s = &c.safety;
        assert_eq!(s.measurement_lower, State::new(-1.0, -2.0, -3.0, -4.0, -5.0));
        assert_eq!(s.measurement_upper, State::new(1.0, 2.0, 3.0, 4.0, 5.0));
        assert_eq!((s.reference_lower, s.reference_upper, s.hold_ticks), (-0.5, 0.5, 9));
        assert_eq!(s.neutral_command[0], 0.25);
        // The fields the file did not name keep the preset's values.
        let preset = presets::wing_robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        assert_eq!(op.learning.actor_rate, preset.optimizer.learning.actor_rate);
        assert_eq!((c.mode, t.tracked_state), (preset.mode, preset.tracker.tracked_state));
    }

    #[test]
    fn an_override_of_nothing_leaves_every_preset_bit_for_bit() {
        // A value equal to the preset's, so that the merge and the casts run.
        let o = Overrides::from_toml("[safety]\nhold_ticks = 20\n").unwrap();
        for mode in [Mode::TrackerOnly, Mode::TrackerAndOptimizer] {
            for algorithm in [Algorithm::Direct, Algorithm::Modified] {
                let mut c = presets::wing_paper::<f32>(mode, algorithm);
                o.apply(&mut c).unwrap();
                assert_eq!(c, presets::wing_paper::<f32>(mode, algorithm));
                let mut c = presets::wing_robust::<f64>(mode, algorithm);
                o.apply(&mut c).unwrap();
                assert_eq!(c, presets::wing_robust::<f64>(mode, algorithm));
            }
            let mut c = presets::wing_rls::<f32>(mode);
            o.apply(&mut c).unwrap();
            assert_eq!(c, presets::wing_rls::<f32>(mode));
        }
    }

    #[test]
    fn the_rls_short_keys_land_in_the_rls_presets_critic() {
        let o = Overrides::from_toml(
            "[tracker.learning]\ndiscount = 0.75\nrls_forgetting = 0.5\nrls_initial_covariance = 2.0\n\
             rls_max_covariance_trace = 8.0\n",
        )
        .unwrap();
        let mut c = presets::wing_rls::<f64>(Mode::TrackerAndOptimizer);
        o.apply(&mut c).unwrap();
        let rls = &c.tracker.learning.critic;
        assert_eq!((rls.discount, rls.forgetting), (0.75, 0.5));
        assert_eq!((rls.initial_covariance, rls.max_covariance_trace), (2.0, 8.0));
        // The gradient updates have no covariance.
        let mut robust = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        let err = o.apply(&mut robust).unwrap_err().to_string();
        assert!(err.contains("unknown field `forgetting`"), "{err}");
        // A key of neither update is refused when the file is read.
        let err = Overrides::from_toml("[tracker.learning.critic]\nbogus = 1\n").unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
    }

    #[test]
    fn full_field_names_work_and_a_key_given_twice_is_refused() {
        let o = Overrides::from_toml(
            "[tracker.learning.critic]\nrate = 0.25\n[actuator.limits]\nlower = [-1]\nupper = [1]\n",
        )
        .unwrap();
        let mut c = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        o.apply(&mut c).unwrap();
        assert_eq!(c.tracker.learning.critic.rate, 0.25);
        assert_eq!(c.actuator.limits.map(|r| (r.lower[0], r.upper[0])), Some((-1.0, 1.0)));
        let mut rls = presets::wing_rls::<f64>(Mode::TrackerOnly);
        let full = Overrides::from_toml("[tracker.learning.critic]\nforgetting = 0.5\n").unwrap();
        full.apply(&mut rls).unwrap();
        assert_eq!(rls.tracker.learning.critic.forgetting, 0.5);
        let twice = "[tracker.learning]\ncritic_rate = 0.25\n[tracker.learning.critic]\nrate = 0.5\n";
        let err = Overrides::from_toml(twice).unwrap_err().to_string();
        assert!(err.contains("tracker.learning.critic_rate: given twice"), "{err}");
    }

    #[test]
    fn the_mode_and_the_algorithm_are_not_the_files() {
        for text in ["mode = 'tracker-only'", "[optimizer.learning.critic]\nalgorithm = 'direct'"] {
            let err = Overrides::from_toml(text).unwrap_err().to_string();
            assert!(err.contains("chosen by --mode"), "{err}");
        }
    }

    #[test]
    fn a_probing_amplitude_of_zero_switches_the_noise_off() {
        let mut c = presets::wing_robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let on = "[tracker.probing]\namplitude = 0.5\ndecay = 0.5\nduration_ticks = 2\nseed = 1\n";
        Overrides::from_toml(on).unwrap().apply(&mut c).unwrap();
        assert!(c.tracker.probing.is_some());
        Overrides::from_toml("[tracker.probing]\namplitude = 0\n").unwrap().apply(&mut c).unwrap();
        assert_eq!(c.tracker.probing, None);
    }

    #[test]
    fn bad_values_are_named() {
        let mut c = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        for (text, key) in [
            ("[tracker]\nerror_weight = [[1, 0], [0, 1]]", "tracker.error_weight"),
            ("[optimizer]\ncritic_action = 'mine'", "optimizer.critic_action"),
            ("[safety]\nhold_ticks = -1", "safety.hold_ticks"),
            ("[tracker.probing]\namplitude = 1.0", "tracker.probing"),
        ] {
            let err = Overrides::from_toml(text).unwrap().apply(&mut c).unwrap_err().to_string();
            assert!(err.contains(key) && !err.contains('\n'), "{text}: {err}");
        }
        let err = Overrides::from_toml("[plant]\ninitial_state = [1, 2]").unwrap_err().to_string();
        assert!(err.contains("plant.initial_state"), "{err}");
    }
}
