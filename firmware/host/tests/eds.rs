//! firmware/controller.eds is what `ssmr-param eds` writes from the parameter table today, and
//! every parameter of the table is in it with its range and default.

#[test]
fn the_committed_eds_is_the_tables() {
    let committed = include_str!("../../controller.eds");
    let eds = firmware_host::eds::eds();
    assert!(
        committed == eds,
        "firmware/controller.eds is out of date: cargo run -p firmware-host --bin ssmr-param -- eds > firmware/controller.eds"
    );
    for p in firmware::params::TABLE {
        let section = format!("[{:04X}sub{:X}]\nParameterName={}\n", p.index, p.sub, p.key);
        assert!(eds.contains(&section), "{} is not in the EDS", p.key);
    }
}
