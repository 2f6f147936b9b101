//! Prints the bus-load budget of the schedule (the table in `can-protocol/README.md`):
//! `cargo run -p can-protocol --example bus-load`.

fn main() {
    let mut report = String::new();
    can_protocol::bus_load::write_report(&mut report).expect("writing to a String cannot fail");
    print!("{report}");
}
