//! A sweep's spec (a TOML file): the base scenario, the controllers, the parameters to sample
//! and how. Run `i`'s scenario follows from (spec, seed, i) alone, so a shard on another
//! machine builds the same one.

use crate::limits::{read_text, MAX_INPUT_BYTES, MAX_RUNS};
use crate::rng::Rng;
use crate::scenario::{set_dotted, Scenario, ScenarioError};
use crate::transport::direct::carried_out;
use controller_core::ControllerKind;
use serde::Deserialize;
use std::path::Path;

mod vary;

pub use vary::{Normal, Vary};

/// Keys a spec sets in its own way, not by `vary`.
const UNVARIED: [&str; 1] = ["controller"];

/// Tries at drawing a bounded normal inside its bounds before the spec is refused.
const NORMAL_TRIES: u32 = 1000;

/// The spec file, as written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// The preset every run starts from (`paper-circle` when neither this nor `scenario`)...
    pub preset: Option<String>,
    /// ...or a scenario file, relative to the spec's folder.
    pub scenario: Option<String>,
    /// The controllers; every sample runs with each.
    pub controllers: Vec<ControllerKind>,
    /// Random draws per grid point.
    pub samples: u64,
    /// Seed of the draws; sample `s` draws from its own generator, seeded from (seed, s).
    pub seed: u64,
    /// `in-process` (the firmware application and the simulated drives on the in-memory bus)
    /// or `direct` (controller-core alone).
    #[serde(default)]
    pub transport: SweepTransport,
    /// Scenario keys every run gets, as in a scenario file.
    #[serde(default)]
    pub set: toml::Table,
    /// The sampled keys, in the order they are drawn.
    #[serde(default)]
    pub vary: Vec<Vary>,
}

/// How the runs reach the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepTransport {
    #[default]
    InProcess,
    Direct,
}

/// A spec checked and ready to give any run's scenario.
#[derive(Clone, Debug)]
pub struct Plan {
    pub spec: Spec,
    /// The spec's text, which shards compare before they are merged.
    pub text: String,
    /// The scenario file's keys (empty for a preset), under `set`.
    base: toml::Table,
    /// The grid's points (1 without a grid): every combination of the grid keys' values,
    /// the first key's slowest. A point is decoded from its index, never listed.
    points: u64,
}

fn err<T>(msg: String) -> Result<T, ScenarioError> {
    Err(ScenarioError(msg))
}

/// A value as runs.csv writes it (and as a plot reads it, when numeric).
pub fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(x) => zmij::Buffer::new().format(*x).to_string(),
        other => other.to_string(),
    }
}

/// SplitMix64's finaliser of (seed, sample): a different stream per sample.
fn mix(seed: u64, sample: u64) -> u64 {
    let mut z = seed ^ sample.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The value at the dotted `key` of `table`, if there is one.
fn dotted<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let (head, rest) = key.split_once('.').unwrap_or((key, ""));
    match (table.get(head)?, rest) {
        (v, "") => Some(v),
        (toml::Value::Table(t), rest) => dotted(t, rest),
        (v, _) => Some(v),
    }
}

/// `over` merged into `base`, table by table.
fn overlay(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => overlay(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl Spec {
    /// The lists a spec names: at least one controller, none twice, each varied key once and
    /// not also set, a preset or a scenario file but not both.
    fn check_lists(&self) -> Result<(), ScenarioError> {
        if self.controllers.is_empty() {
            return err("controllers is empty: name at least one".into());
        }
        if self.preset.is_some() && self.scenario.is_some() {
            return err("give preset or scenario, not both".into());
        }
        for (i, c) in self.controllers.iter().enumerate() {
            if self.controllers[..i].contains(c) {
                return err(format!("controllers lists {} twice", c.name()));
            }
        }
        for v in &self.vary {
            v.check()?;
            if self.vary.iter().filter(|w| w.key == v.key).count() > 1 {
                return err(format!("vary `{}` appears twice", v.key));
            }
            if let Some(value) = dotted(&self.set, &v.key) {
                return err(format!(
                    "vary `{}`: [set] gives it too ({value}); a key is set or varied, not both",
                    v.key
                ));
            }
        }
        Ok(())
    }

    /// The grid's points, once the runs they make with the samples and controllers are
    /// known to be 1 to [`MAX_RUNS`]: the count is checked before anything of its size exists.
    fn grid_points(&self) -> Result<u64, ScenarioError> {
        let mut lens = self
            .vary
            .iter()
            .filter_map(|v| v.grid.as_ref().map(Vec::len));
        let points = lens.try_fold(1u64, |n, len| n.checked_mul(len as u64));
        let runs = points
            .and_then(|p| p.checked_mul(self.samples))
            .and_then(|s| s.checked_mul(self.controllers.len() as u64));
        let shown = |n: Option<u64>| n.map_or("over 2^64".to_string(), |n| n.to_string());
        match (runs, points) {
            (Some(r), Some(p)) if (1..=MAX_RUNS).contains(&r) => Ok(p),
            _ => err(format!(
                "samples = {} gives {} runs ({} grid points x {} controllers): must be 1 to {MAX_RUNS}",
                self.samples,
                shown(runs),
                shown(points),
                self.controllers.len()
            )),
        }
    }
}

impl Plan {
    /// Reads and checks a spec file.
    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        let shown = path.display();
        let text = read_text(path, "the spec", MAX_INPUT_BYTES).map_err(ScenarioError)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, dir).map_err(|e| ScenarioError(format!("{shown}: {e}")))
    }

    /// Checks a spec's text; a scenario file it names is read from `dir`.
    pub fn parse(text: &str, dir: &Path) -> Result<Self, ScenarioError> {
        let spec: Spec = toml::from_str(text).map_err(|e| ScenarioError(e.to_string()))?;
        spec.check_lists()?;
        let base = match &spec.scenario {
            None => toml::Table::new(),
            Some(file) => {
                let path = dir.join(file);
                let text = read_text(&path, "the scenario", MAX_INPUT_BYTES)
                    .map_err(|e| ScenarioError(format!("scenario = {file}: {e}")))?;
                text.parse().map_err(|e: toml::de::Error| {
                    ScenarioError(format!("scenario = {file}: {e}"))
                })?
            }
        };
        let points = spec.grid_points()?;
        let plan = Self {
            text: text.to_string(),
            spec,
            base,
            points,
        };
        plan.check_shared()?;
        Ok(plan)
    }

    /// The keys and the values every run shares, checked once before any run: a typo fails
    /// the spec, a bad draw only its run. A direct sweep also refuses what no direct run
    /// carries out: the shared keys, then each sampled key at each end of its range and at
    /// each listed value.
    fn check_shared(&self) -> Result<(), ScenarioError> {
        let typical: Vec<toml::Value> = self.spec.vary.iter().map(Vary::typical).collect();
        let first = self.spec.controllers[0];
        let sc = self.scenario_with(typical.clone(), first, 0).map_err(|e| {
            ScenarioError(format!("with every sampled key at its typical value: {e}"))
        })?;
        if self.spec.transport != SweepTransport::Direct {
            return Ok(());
        }
        const NAMED: &str = "transport = \"direct\"";
        carried_out(&sc, NAMED)?;
        for (i, v) in self.spec.vary.iter().enumerate() {
            for value in v.ends() {
                let mut values = typical.clone();
                values[i] = value.clone();
                // a value out of its range fails its own rows, as it would anyway
                let Ok(sc) = self.scenario_with(values, first, 0) else {
                    continue;
                };
                carried_out(&sc, NAMED).map_err(|e| {
                    ScenarioError(format!("vary `{}` at {}: {e}", v.key, show(&value)))
                })?;
            }
        }
        Ok(())
    }

    /// Samples (draws x grid points).
    pub fn samples(&self) -> u64 {
        self.spec.samples * self.points
    }

    /// Runs: every sample with every controller; run `i` is sample `i / controllers`.
    pub fn runs(&self) -> u64 {
        self.samples() * self.spec.controllers.len() as u64
    }

    /// Sample and controller of run `i`.
    pub fn run_of(&self, i: u64) -> (u64, ControllerKind) {
        let n = self.spec.controllers.len() as u64;
        (i / n, self.spec.controllers[(i % n) as usize])
    }

    /// The values drawn for sample `s`, one per `vary` key in spec order.
    pub fn values_of(&self, s: u64) -> Result<Vec<toml::Value>, ScenarioError> {
        let draws = self.spec.samples.max(1);
        let point = self.point((s / draws).min(self.points - 1));
        let mut rng = Rng::new(mix(self.spec.seed, s));
        let mut grid_values = point.into_iter();
        self.spec
            .vary
            .iter()
            .map(|v| v.draw(&mut rng, v.grid.as_ref().and_then(|_| grid_values.next())))
            .collect()
    }

    /// Grid point `p`'s value of each grid key, in spec order: `p` in mixed radix, the last
    /// key's digit the fastest.
    fn point(&self, mut p: u64) -> Vec<&toml::Value> {
        let lists: Vec<&Vec<toml::Value>> = self
            .spec
            .vary
            .iter()
            .filter_map(|v| v.grid.as_ref())
            .collect();
        let mut values: Vec<&toml::Value> = lists
            .iter()
            .rev()
            .map(|list| {
                let n = list.len() as u64;
                let v = &list[(p % n) as usize];
                p /= n;
                v
            })
            .collect();
        values.reverse();
        values
    }

    /// Run `i`'s scenario: the base, `set`, the sample's values, its controller, and a noise
    /// seed from (seed, sample) unless the spec sets or varies `seed`.
    pub fn scenario_of(&self, i: u64) -> Result<Scenario, ScenarioError> {
        let (s, kind) = self.run_of(i);
        self.scenario_with(self.values_of(s)?, kind, s)
    }

    fn scenario_with(
        &self,
        values: Vec<toml::Value>,
        kind: ControllerKind,
        s: u64,
    ) -> Result<Scenario, ScenarioError> {
        let mut user = self.base.clone();
        overlay(&mut user, &self.spec.set);
        if let Some(p) = &self.spec.preset {
            user.insert("preset".into(), toml::Value::String(p.clone()));
        }
        let seeded = user.contains_key("seed") || self.spec.vary.iter().any(|v| v.key == "seed");
        if !seeded {
            // within the i64 of a TOML integer
            let seed = (mix(self.spec.seed, s) >> 1) as i64;
            user.insert("seed".into(), toml::Value::Integer(seed));
        }
        for (v, value) in self.spec.vary.iter().zip(values) {
            set_dotted(&mut user, &v.key, value)?;
        }
        let mut sc = Scenario::from_table(&user, "paper-circle")?;
        sc.controller = kind;
        sc.validate()?;
        Ok(sc)
    }
}

#[cfg(test)]
mod tests;
