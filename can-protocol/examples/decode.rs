//! Decodes candump lines: `cargo run -p can-protocol --example decode [LINE...]` (three sample
//! lines without arguments), or `-` for lines on stdin
//! (`candump -L vcan0 | cargo run -p can-protocol --example decode -- -`). Each line is parsed,
//! decoded with its E2E checks, and printed as the message it carries, or as the typed error
//! that refused it.

use can_protocol::{candump, decode};
use std::io::BufRead;

/// A torque command and a drive feedback from a run's bus.log, and the command with one bit
/// flipped (its CRC refuses it).
const SAMPLE: [&str; 3] = [
    "(0000000002.999500) sim0 010#FF074CCEE4C9911C",
    "(0000000000.000000) sim0 020#DE00000000",
    "(0000000002.999500) sim0 010#FF074CCEE4C9911D",
];

fn show(line: &str) {
    match candump::parse_line(line) {
        Err(e) => println!("{line}: not a candump line: {e}"),
        Ok(l) => match decode(&l.frame) {
            Ok(d) => println!(
                "{} us {}: {:?} (counter {:?})",
                l.time_us, l.iface, d.message, d.counter
            ),
            Err(e) => println!("{} us {}: refused: {e}", l.time_us, l.iface),
        },
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.as_slice() {
        [] => SAMPLE.iter().for_each(|l| show(l)),
        [dash] if dash == "-" => std::io::stdin()
            .lock()
            .lines()
            .map_while(Result::ok)
            .for_each(|l| show(&l)),
        lines => lines.iter().for_each(|l| show(l)),
    }
}
