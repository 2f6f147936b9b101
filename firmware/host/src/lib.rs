//! firmware-host's library: what its two binaries share. `firmware-host` runs the node on
//! Linux; `ssmr-param` sets its parameters over the bus.

pub mod eds;
pub mod sdo_client;
