//! Prints the bus-load budget of the schedule (the table in `can-protocol/README.md`):
//! `cargo run -p can-protocol --example bus-load`.

fn main() -> std::fmt::Result {
    let mut report = String::new();
    can_protocol::bus_load::write_report(&mut report)?;
    print!("{report}");
    Ok(())
}
