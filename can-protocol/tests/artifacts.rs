//! What the crate writes for other tools: the committed DBC file, the README's bus-load
//! figures, candump logs; and the frame-length arithmetic behind the budget.

// The workspace lints keep panics off the robot's code paths; a test's helpers may panic.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can_protocol::bus_load::{frame_bits, load, worst_case_bits, write_report, MAX_LOAD};
use can_protocol::{candump, dbc, CanFrame};
use embedded_can::{ExtendedId, Frame, Id, StandardId};
use proptest::prelude::*;

fn crate_file(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn committed_dbc_is_what_the_tables_say() {
    let mut dbc = String::new();
    dbc::write_dbc(&mut dbc).unwrap();
    assert!(
        crate_file("ssmr.dbc") == dbc,
        "can-protocol/ssmr.dbc is out of date: cargo run -p can-protocol --example dbc > can-protocol/ssmr.dbc"
    );
}

#[test]
fn readme_bus_load_figures_are_the_codes() {
    let mut report = String::new();
    write_report(&mut report).unwrap();
    assert!(
        crate_file("README.md").contains(&report),
        "can-protocol/README.md's bus-load section differs from `cargo run -p can-protocol --example bus-load`:\n{report}"
    );
}

#[test]
fn readme_cia402_layout_figures_are_the_codes() {
    let mut report = String::new();
    can_protocol::canopen::layout::write_report(&mut report).unwrap();
    assert!(
        crate_file("README.md").contains(&report),
        "can-protocol/README.md's CiA 402 load section differs from `cargo run -p can-protocol --example bus-load`:\n{report}"
    );
}

/// Each bus of the CiA 402 layout stays under the budget with every flow at its worst case,
/// and a single bus for all four drives would not.
#[test]
fn each_cia402_bus_fits_the_budget_and_one_bus_would_not() {
    use can_protocol::canopen::layout::{load as bus_load, Bus, CONTROL_HZ};
    for bus in Bus::ALL {
        let l = bus_load(bus, CONTROL_HZ, 1e6);
        assert!(
            l <= MAX_LOAD,
            "{}: worst-case load {:.1} %",
            bus.name(),
            100.0 * l
        );
    }
    let both = bus_load(Bus::Fdcan1, CONTROL_HZ, 1e6) + bus_load(Bus::Fdcan2, CONTROL_HZ, 1e6);
    assert!(
        both > 1.0,
        "the two buses' traffic would fit one bus: {:.1} %",
        100.0 * both
    );
}

#[test]
fn the_schedule_fits_the_budget_at_1_khz_on_1_mbit() {
    let l = load(1000.0, 1e6);
    assert!(
        l <= MAX_LOAD,
        "worst-case load {:.1} % > {:.0} %",
        100.0 * l,
        100.0 * MAX_LOAD
    );
}

#[test]
fn worst_case_lengths_match_the_literature() {
    // Davis et al. 2007: 135 bits for 8 bytes with an 11-bit ID, 160 with a 29-bit one.
    assert_eq!(worst_case_bits(8, false), 135);
    assert_eq!(worst_case_bits(8, true), 160);
    assert_eq!(worst_case_bits(0, false), 55);
}

#[test]
fn stuffing_of_an_all_zero_frame_counted_by_hand() {
    // ID 0, DLC 0: 19 zero bits, CRC-15 of zeros is zero, so 34 zeros; after the first five
    // a stuff bit follows every five (the stuff bit 1 starts a new run): 6 stuff bits.
    let f = CanFrame::new(StandardId::ZERO, &[]).unwrap();
    assert_eq!(frame_bits(&f), 34 + 6 + 13);
}

fn any_frame() -> impl Strategy<Value = CanFrame> {
    (
        any::<bool>(),
        any::<u32>(),
        prop::collection::vec(any::<u8>(), 0..=8),
        any::<bool>(),
        0usize..=8,
    )
        .prop_map(|(ext, raw, data, remote, dlc)| {
            let id: Id = if ext {
                ExtendedId::new(raw & 0x1FFF_FFFF).unwrap().into()
            } else {
                StandardId::new((raw & 0x7FF) as u16).unwrap().into()
            };
            if remote {
                CanFrame::new_remote(id, dlc).unwrap()
            } else {
                CanFrame::new(id, &data).unwrap()
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    /// The exact length of any frame lies between its unstuffed length and the bound.
    #[test]
    fn every_frame_is_within_the_worst_case_bound(f in any_frame()) {
        let n = f.data().len();
        let nominal = if f.is_extended() { 67 } else { 47 } + 8 * n as u32;
        let bits = frame_bits(&f);
        prop_assert!(bits >= nominal && bits <= worst_case_bits(n, f.is_extended()), "{bits} bits for {f:?}");
    }

    /// A candump line reads back as the frame and time it was written with.
    #[test]
    fn candump_lines_round_trip(f in any_frame(), time_us in 0u64..10_000_000_000_000_000) {
        let mut line = String::new();
        candump::write_line(&mut line, time_us, "can0", &f).unwrap();
        let back = candump::parse_line(&line).unwrap();
        prop_assert_eq!((back.time_us, back.iface, back.frame), (time_us, "can0", f));
    }
}
