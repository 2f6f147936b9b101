//! The one error of hil-sim's library: what stops a run, in words that name the key, flag or
//! path at fault.

use std::fmt;

/// A run that cannot be done: a scenario key, a flag, a file, the bus or the controller, named.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError(pub String);

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}
