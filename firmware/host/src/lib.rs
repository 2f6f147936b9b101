//! firmware-host's library: what its two binaries share. `firmware-host` runs the node on
//! Linux; `ssmr-param` sets its parameters, uploads routes and drives it by velocity over the bus.

pub mod drive;
pub mod eds;
pub mod route_plot;
pub mod sdo_client;
