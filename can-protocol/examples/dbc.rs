//! Prints the DBC file of the bus: `cargo run -p can-protocol --example dbc > can-protocol/ssmr.dbc`.

fn main() {
    let mut dbc = String::new();
    can_protocol::dbc::write_dbc(&mut dbc).expect("writing to a String cannot fail");
    print!("{dbc}");
}
