//! Prints the bus-load budget of the native schedule and of the CiA 402 layout (the tables in
//! `can-protocol/README.md`):
//! `cargo run -p can-protocol --example bus-load`.

fn main() -> std::fmt::Result {
    let mut report = String::new();
    can_protocol::bus_load::write_report(&mut report)?;
    report.push_str("\n## CiA 402 profile: bus layout and load\n\n");
    can_protocol::canopen::layout::write_report(&mut report)?;
    print!("{report}");
    Ok(())
}
