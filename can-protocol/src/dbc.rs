//! The DBC description of the bus, written from the same tables the codec uses. The committed
//! `ssmr.dbc` is this output (a test keeps it so), and an independent decoder (cantools)
//! checks it against frames from the Rust encoder.

use core::fmt;

use crate::enums::{Drive, Node};
use crate::signal::Signal;
use crate::spec::{MessageSpec, Rate, Sender, E2E_SIGNALS, MESSAGES};

/// Control rate the DBC's cycle times assume, Hz.
pub const CONTROL_HZ: f32 = 1000.0;

/// Writes the DBC file.
pub fn write_dbc(w: &mut impl fmt::Write) -> fmt::Result {
    writeln!(
        w,
        "VERSION \"\"\n\nNS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\nBS_:\n"
    )?;
    w.write_str("BU_:")?;
    for name in Node::NAMES {
        write!(w, " {name}")?;
    }
    writeln!(w, "\n")?;
    for_each_frame(|spec, id, name, sender| {
        writeln!(w, "BO_ {id} {name}: {} {sender}", spec.len)?;
        for s in signals(spec) {
            let sign = if s.signed { '-' } else { '+' };
            write!(
                w,
                " SG_ {} : {}|{}@1{sign} ({},0) [{}|{}] \"{}\" ",
                s.name,
                s.start,
                s.len,
                s.lsb,
                s.min(),
                s.max(),
                s.unit
            )?;
            receivers(w, spec)?;
        }
        writeln!(w)
    })?;
    writeln!(
        w,
        "CM_ \"4WD SSMR motion-control bus: classic CAN, 1 Mbit/s, 11-bit IDs.\";"
    )?;
    for_each_frame(|spec, id, _, _| {
        writeln!(w, "CM_ BO_ {id} \"{}\";", spec.comment)?;
        for s in signals(spec) {
            writeln!(w, "CM_ SG_ {id} {} \"{}\";", s.name, s.comment)?;
        }
        Ok(())
    })?;
    writeln!(w, "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;")?;
    writeln!(w, "BA_DEF_DEF_ \"GenMsgCycleTime\" 0;")?;
    for_each_frame(|spec, id, _, _| match spec.rate {
        Rate::EveryCycle => writeln!(
            w,
            "BA_ \"GenMsgCycleTime\" BO_ {id} {};",
            1000.0 / CONTROL_HZ
        ),
        Rate::Periodic(hz) => writeln!(w, "BA_ \"GenMsgCycleTime\" BO_ {id} {};", 1000.0 / hz),
        Rate::Sporadic(_) => Ok(()),
    })?;
    for_each_frame(|spec, id, _, _| {
        for s in signals(spec).filter(|s| !s.values.is_empty()) {
            write!(w, "VAL_ {id} {}", s.name)?;
            for (raw, name) in s.values.iter().enumerate() {
                write!(w, " {raw} \"{name}\"")?;
            }
            writeln!(w, " ;")?;
        }
        Ok(())
    })
}

/// A message's signals as the DBC lists them: E2E first, then the payload.
fn signals(spec: &MessageSpec) -> impl Iterator<Item = &Signal> {
    let e2e: &[Signal] = if spec.e2e { &E2E_SIGNALS } else { &[] };
    e2e.iter().chain(spec.signals)
}

/// Calls `f(spec, id, name, sender)` for every frame of the plan (per-drive messages once per
/// drive, named `Name_FL` ... `Name_RR`).
fn for_each_frame(
    mut f: impl FnMut(&MessageSpec, u16, &dyn fmt::Display, &str) -> fmt::Result,
) -> fmt::Result {
    for spec in MESSAGES {
        for k in 0..spec.instances() {
            let drive = Drive::ALL.get(usize::from(k)).copied();
            let sender = match spec.sender {
                Sender::Node(node) => node.name(),
                Sender::EachDrive => drive.map_or("Vector__XXX", |d| d.node().name()),
                Sender::Any => "Vector__XXX",
            };
            let name = FrameName {
                spec,
                drive: drive.filter(|_| spec.per_drive),
            };
            f(spec, spec.id + k, &name, sender)?;
        }
    }
    Ok(())
}

struct FrameName<'a> {
    spec: &'a MessageSpec,
    drive: Option<Drive>,
}

impl fmt::Display for FrameName<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.drive {
            Some(d) => write!(f, "{}_{}", self.spec.name, d.name()),
            None => f.write_str(self.spec.name),
        }
    }
}

fn receivers(w: &mut impl fmt::Write, spec: &MessageSpec) -> fmt::Result {
    for (k, node) in spec.receivers.iter().enumerate() {
        if k > 0 {
            w.write_char(',')?;
        }
        w.write_str(node.name())?;
    }
    w.write_char('\n')
}
