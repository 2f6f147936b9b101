//! Prints the DBC file of the bus: `cargo run -p can-protocol --example dbc > can-protocol/ssmr.dbc`.

fn main() -> std::fmt::Result {
    let mut dbc = String::new();
    can_protocol::dbc::write_dbc(&mut dbc)?;
    print!("{dbc}");
    Ok(())
}
