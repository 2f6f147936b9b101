//! One sampled key of a sweep: its distribution, the checks it passes, its typical value and
//! ends, and a draw of it.

use super::{err, show, NORMAL_TRIES, UNVARIED};
use crate::limits::MAX_VALUES;
use crate::rng::Rng;
use crate::scenario::ScenarioError;
use serde::Deserialize;

/// One sampled key: exactly one of `uniform`, `normal`, `choice`, `grid`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vary {
    /// A dotted scenario key (`perturbation`, `initial.theta_rad`, `noise.position_m`, ...).
    pub key: String,
    /// Uniform in [min, max].
    pub uniform: Option<Vec<f64>>,
    /// Normal, redrawn until inside [min, max].
    pub normal: Option<Normal>,
    /// One of these values, each equally likely.
    pub choice: Option<Vec<toml::Value>>,
    /// Every one of these values: the samples repeat for each (a grid over all grid keys).
    pub grid: Option<Vec<toml::Value>>,
}

/// A normal distribution bounded to [min, max].
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normal {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

/// Vary `k`'s `name` list (choice or grid): 1 to [`MAX_VALUES`] distinct values of one kind,
/// each a plain runs.csv cell.
fn check_list(k: &str, name: &str, list: &[toml::Value]) -> Result<(), ScenarioError> {
    if list.is_empty() {
        return err(format!("vary `{k}`: {name} is empty"));
    }
    if list.len() > MAX_VALUES {
        return err(format!(
            "vary `{k}`: {name} has {} values, over the cap of {MAX_VALUES}",
            list.len()
        ));
    }
    for (i, v) in list.iter().enumerate() {
        let text = show(v);
        if v.is_table() || v.is_array() || text.contains([',', '"', '\n', '\r']) {
            return err(format!(
                "vary `{k}`: {name} value {v} must be a number, a boolean or a string without commas, quotes or line breaks (it is a runs.csv cell)"
            ));
        }
        if kind(v) != kind(&list[0]) {
            return err(format!(
                "vary `{k}`: {name} mixes a {} ({}) and a {} ({v})",
                kind(&list[0]),
                list[0],
                kind(v)
            ));
        }
        if list[..i].contains(v) {
            return err(format!("vary `{k}`: {name} lists {v} twice"));
        }
    }
    Ok(())
}

impl Vary {
    pub(super) fn check(&self) -> Result<(), ScenarioError> {
        let k = &self.key;
        let set = [
            self.uniform.is_some(),
            self.normal.is_some(),
            self.choice.is_some(),
            self.grid.is_some(),
        ];
        if set.iter().filter(|s| **s).count() != 1 {
            return err(format!(
                "vary `{k}`: give exactly one of uniform, normal, choice, grid"
            ));
        }
        if k.is_empty() || k.split('.').any(str::is_empty) {
            return err(format!("vary `{k}`: not a dotted scenario key"));
        }
        if UNVARIED.contains(&k.as_str()) {
            return err(format!(
                "vary `{k}`: a sweep may not vary it (the `controllers` list gives each run's controller)"
            ));
        }
        if let Some(u) = &self.uniform {
            let [lo, hi] = u[..] else {
                return err(format!(
                    "vary `{k}`: uniform has {} values; it takes two, [min, max]",
                    u.len()
                ));
            };
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return err(format!(
                    "vary `{k}`: uniform = [{lo}, {hi}] needs finite min <= max"
                ));
            }
        }
        if let Some(n) = self.normal {
            if !([n.mean, n.std, n.min, n.max].iter().all(|x| x.is_finite())
                && n.std >= 0.0
                && n.min <= n.max)
            {
                return err(format!(
                    "vary `{k}`: normal = {n:?} needs finite values, std >= 0 and min <= max"
                ));
            }
            if !(n.min..=n.max).contains(&n.mean) {
                return err(format!(
                    "vary `{k}`: normal's mean {} is outside its bounds [{}, {}]",
                    n.mean, n.min, n.max
                ));
            }
        }
        for (name, list) in [("choice", &self.choice), ("grid", &self.grid)] {
            if let Some(list) = list {
                check_list(k, name, list)?;
            }
        }
        Ok(())
    }

    /// A value the key takes in the middle of its distribution (the first listed one).
    pub(super) fn typical(&self) -> toml::Value {
        if let Some(&[lo, hi]) = self.uniform.as_deref() {
            return toml::Value::Float(0.5 * (lo + hi));
        }
        if let Some(n) = self.normal {
            return toml::Value::Float(n.mean.clamp(n.min, n.max));
        }
        let list = self.choice.as_ref().or(self.grid.as_ref());
        list.and_then(|l| l.first().cloned())
            .unwrap_or(toml::Value::Boolean(false))
    }

    /// The values that bound what the key takes: a range's two ends, or every listed value.
    pub(super) fn ends(&self) -> Vec<toml::Value> {
        if let Some(&[lo, hi]) = self.uniform.as_deref() {
            return vec![toml::Value::Float(lo), toml::Value::Float(hi)];
        }
        if let Some(n) = self.normal {
            return vec![toml::Value::Float(n.min), toml::Value::Float(n.max)];
        }
        let list = self.choice.as_ref().or(self.grid.as_ref());
        list.cloned().unwrap_or_default()
    }

    /// This key's value in a sample, drawn from `rng` (grid keys take `grid_value`).
    pub(super) fn draw(
        &self,
        rng: &mut Rng,
        grid_value: Option<&toml::Value>,
    ) -> Result<toml::Value, ScenarioError> {
        if let Some(v) = grid_value {
            return Ok(v.clone());
        }
        if let Some(&[lo, hi]) = self.uniform.as_deref() {
            return Ok(toml::Value::Float(lo + (hi - lo) * (1.0 - rng.uniform())));
        }
        if let Some(n) = self.normal {
            for _ in 0..NORMAL_TRIES {
                let x = n.mean + rng.normal(n.std);
                if (n.min..=n.max).contains(&x) {
                    return Ok(toml::Value::Float(x));
                }
            }
            return err(format!(
                "vary `{}`: no draw of {NORMAL_TRIES} fell inside [{}, {}]; widen the bounds",
                self.key, n.min, n.max
            ));
        }
        let list = self.choice.as_deref().unwrap_or_default();
        let i = ((1.0 - rng.uniform()) * list.len() as f64) as usize;
        Ok(list[i.min(list.len() - 1)].clone())
    }
}

/// The kind of a listed value, as a message names it: integers and floats are both numbers.
fn kind(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::Integer(_) | toml::Value::Float(_) => "number",
        toml::Value::Boolean(_) => "boolean",
        _ => "string",
    }
}
