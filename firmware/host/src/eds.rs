//! The controller node's EDS file (CiA 306), from the object dictionary's fixed objects and
//! `firmware::params::TABLE`: every parameter with its type, access, default and, from its
//! range, LowLimit and HighLimit (an excluded end as the nearest f32 inside it).
//! `ssmr-param eds` prints it; firmware/controller.eds is its output (a test keeps it so).

use controller_core::range::Edge;
use firmware::od;
use firmware::params::{Access, Param, Ty, TABLE};
use std::fmt::Write as _;

/// The first f32 inside an end: the end itself when included, else the next one in.
fn inside(edge: Edge<f32>, up: bool) -> f32 {
    match edge {
        Edge::In(b) => b,
        Edge::Ex(b) if up => b.next_up(),
        Edge::Ex(b) => b.next_down(),
    }
}

fn value(ty: Ty, x: f32) -> String {
    match ty {
        Ty::Real32 => format!("{x:?}"),
        Ty::U8 | Ty::U32 => format!("{}", x as u32),
    }
}

struct Var<'a> {
    name: &'a str,
    ty: u16,
    access: &'a str,
    default: String,
    limits: Option<(String, String)>,
}

fn var(s: &mut String, section: &str, v: &Var) {
    let _ = writeln!(
        s,
        "[{section}]\nParameterName={}\nObjectType=0x7\nDataType=0x{:04X}\nAccessType={}\nDefaultValue={}",
        v.name, v.ty, v.access, v.default
    );
    if let Some((low, high)) = &v.limits {
        let _ = writeln!(s, "LowLimit={low}\nHighLimit={high}");
    }
    let _ = writeln!(s, "PDOMapping=0\n");
}

fn record(s: &mut String, index: u16, name: &str, subs: &[Var]) {
    let _ = writeln!(
        s,
        "[{index:04X}]\nParameterName={name}\nObjectType=0x9\nSubNumber={}\n",
        subs.len() + 1
    );
    var(
        s,
        &format!("{index:04X}sub0"),
        &Var {
            name: "Highest sub-index supported",
            ty: 0x0005,
            access: "ro",
            default: subs.len().to_string(),
            limits: None,
        },
    );
    for (k, v) in subs.iter().enumerate() {
        var(s, &format!("{index:04X}sub{:X}", k + 1), v);
    }
}

fn param_var(p: &Param) -> Var<'_> {
    let r = p.range32;
    let limits = match (r.min, r.max) {
        (Some(lo), Some(hi)) => Some((
            value(p.ty, inside(lo, true)),
            value(p.ty, inside(hi, false)),
        )),
        _ => None,
    };
    Var {
        name: p.key,
        ty: p.ty.code(),
        access: match p.access {
            Access::ReadOnly => "ro",
            _ => "rw",
        },
        default: value(p.ty, p.default()),
        limits,
    }
}

/// The section names of the parameter objects.
const SECTIONS: [(u16, &str); 11] = [
    (0x2000, "node: law, period, drives, time-outs"),
    (0x2001, "vehicle"),
    (0x2002, "tuning.vfo"),
    (0x2003, "tuning.fl"),
    (0x2004, "tuning.velocity"),
    (0x2005, "tuning.smc"),
    (0x2006, "tuning.sta"),
    (0x2007, "tuning.eso"),
    (0x2008, "traction and drive"),
    (0x2009, "brake"),
    (0x200A, "cia402"),
];

/// The EDS file.
pub fn eds() -> String {
    let mut s = String::new();
    let _ = writeln!(s, "; Written by `ssmr-param eds` from firmware/src/params.rs and firmware/src/od.rs: edit those, not this file.");
    let _ = writeln!(s, "[FileInfo]\nFileName=controller.eds\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\nDescription={}: the SSMR controller node\nCreatedBy=ssmr-param\n", od::DEVICE_NAME);
    let _ = writeln!(s, "[DeviceInfo]\nVendorName=SSMR project\nVendorNumber=0x00000000\nProductName={}\nProductNumber=0x{:08X}\nRevisionNumber=0x{:08X}\nOrderCode=-\nBaudRate_10=0\nBaudRate_20=0\nBaudRate_50=0\nBaudRate_125=0\nBaudRate_250=0\nBaudRate_500=0\nBaudRate_800=0\nBaudRate_1000=1\nSimpleBootUpMaster=1\nSimpleBootUpSlave=0\nGranularity=0\nDynamicChannelsSupported=0\nGroupMessaging=0\nNrOfRXPDO=0\nNrOfTXPDO=0\nLSS_Supported=0\n", od::DEVICE_NAME, od::PRODUCT_CODE, od::REVISION);
    let _ = writeln!(s, "[DummyUsage]\nDummy0001=0\nDummy0002=0\nDummy0003=0\nDummy0004=0\nDummy0005=0\nDummy0006=0\nDummy0007=0\n");
    let mandatory = [0x1000u16, 0x1001, 0x1018];
    let optional = [0x1008u16, 0x1009, 0x100A, 0x1010, 0x1011, 0x1017];
    let manufacturer: Vec<u16> = SECTIONS
        .iter()
        .map(|(i, _)| *i)
        .chain([
            od::SET,
            od::SET_STATUS,
            od::STATUS,
            od::ROUTE_SEGMENT,
            od::ROUTE_STATUS,
            od::ROUTE_CONTROL,
            od::ROUTE_GOAL,
        ])
        .collect();
    for (name, list) in [
        ("MandatoryObjects", &mandatory[..]),
        ("OptionalObjects", &optional[..]),
        ("ManufacturerObjects", &manufacturer[..]),
    ] {
        let _ = writeln!(s, "[{name}]\nSupportedObjects={}", list.len());
        for (k, i) in list.iter().enumerate() {
            let _ = writeln!(s, "{}=0x{i:04X}", k + 1);
        }
        let _ = writeln!(s);
    }
    let ro = |name, ty, default: String| Var {
        name,
        ty,
        access: "ro",
        default,
        limits: None,
    };
    var(
        &mut s,
        "1000",
        &ro("Device type", 0x0007, "0x00000000".into()),
    );
    var(&mut s, "1001", &ro("Error register", 0x0005, "0".into()));
    let _ = writeln!(
        s,
        "[1018]\nParameterName=Identity object\nObjectType=0x9\nSubNumber=5\n"
    );
    var(
        &mut s,
        "1018sub0",
        &ro("Highest sub-index supported", 0x0005, "4".into()),
    );
    var(
        &mut s,
        "1018sub1",
        &ro("Vendor-ID", 0x0007, "0x00000000".into()),
    );
    var(
        &mut s,
        "1018sub2",
        &ro(
            "Product code",
            0x0007,
            format!("0x{:08X}", od::PRODUCT_CODE),
        ),
    );
    var(
        &mut s,
        "1018sub3",
        &ro("Revision number", 0x0007, format!("0x{:08X}", od::REVISION)),
    );
    var(
        &mut s,
        "1018sub4",
        &ro("Serial number", 0x0007, "0x00000000".into()),
    );
    var(
        &mut s,
        "1008",
        &ro("Manufacturer device name", 0x0009, od::DEVICE_NAME.into()),
    );
    var(
        &mut s,
        "1009",
        &ro("Manufacturer hardware version", 0x0009, "-".into()),
    );
    var(
        &mut s,
        "100A",
        &ro(
            "Manufacturer software version",
            0x0009,
            env!("CARGO_PKG_VERSION").into(),
        ),
    );
    let store = |name| Var {
        name,
        ty: 0x0007,
        access: "rw",
        default: "0x00000001".into(),
        limits: None,
    };
    record(
        &mut s,
        od::STORE,
        "Store parameters",
        &[store("Save all parameters (write 0x65766173, \"save\")")],
    );
    record(
        &mut s,
        od::RESTORE,
        "Restore default parameters",
        &[store(
            "Restore all default parameters (write 0x64616F6C, \"load\")",
        )],
    );
    var(
        &mut s,
        "1017",
        &ro(
            "Producer heartbeat time",
            0x0006,
            can_protocol::canopen::layout::MASTER_HEARTBEAT_MS.to_string(),
        ),
    );
    for (index, name) in SECTIONS {
        let subs: Vec<Var> = TABLE
            .iter()
            .filter(|p| p.index == index)
            .map(param_var)
            .collect();
        record(&mut s, index, name, &subs);
    }
    var(
        &mut s,
        &format!("{:04X}", od::SET),
        &Var {
            name: "The whole parameter set (postcard record, layout code, CRC-32)",
            ty: 0x000F,
            access: "rw",
            default: String::new(),
            limits: None,
        },
    );
    let u8ro = |name| ro(name, 0x0005, "0".into());
    let u32ro = |name| ro(name, 0x0007, "0".into());
    record(
        &mut s,
        od::SET_STATUS,
        "Parameter set status",
        &[
            u8ro(
                "Source (0 defaults, 1 stored, 2 unreadable, 3 corrupt, 4 other layout, 5 refused)",
            ),
            u8ro("Pending set differs from the running one"),
            u32ro("Store writes"),
            u32ro("Store failures"),
            ro(
                "Layout code",
                0x0007,
                format!("0x{:08X}", firmware::params::LAYOUT),
            ),
        ],
    );
    record(
        &mut s,
        od::STATUS,
        "Node status",
        &[
            u8ro("State"),
            u8ro("Stop cause (0 none)"),
            u32ro("Deadline overruns"),
            u32ro("Frames refused by the transmitters"),
            u32ro("Frames pushed out of a mailbox"),
            u32ro("Receive queue overflows"),
            u32ro("Outbox overflows"),
            u32ro("Bus-off events"),
            u8ro("Reset cause"),
            u32ro("SDO aborts sent"),
            u32ro("SDO requests dropped (inbox full)"),
            u32ro("Velocity set-points taken"),
            u32ro("Velocity set-points refused: beyond the command limits"),
            u32ro("Velocity set-points refused: not in velocity mode"),
        ],
    );
    let wo = |name, ty| Var {
        name,
        ty,
        access: "wo",
        default: String::new(),
        limits: None,
    };
    var(
        &mut s,
        &format!("{:04X}", od::ROUTE_SEGMENT),
        &wo(
            "Route segment (60 bytes: index u32, duration, start and end knots as 13 f32, CRC-32C)",
            0x000F,
        ),
    );
    let real = |name| ro(name, 0x0008, "0".into());
    record(
        &mut s,
        od::ROUTE_STATUS,
        "Route upload status",
        &[
            ro("Free segments in the buffer being filled", 0x0006, "0".into()),
            u32ro("Index the next segment must carry"),
            u32ro("Segments taken since the upload began"),
            u8ro("Last refusal (0 none, 1 length, 2 CRC, 3 not begun, 4 empty, 5 state, 6 order, 7 not finite, 8 bound, 9 full, 10 after goal, 11 reversing)"),
            u32ro("Segment refused (0xFFFFFFFF: no segment)"),
            u8ro("Quantity of the bound (0 none, 1 duration, 2-4 jump in position, velocity, acceleration, 5 speed, 6 yaw rate, 7 longitudinal, 8 lateral acceleration, 9 goal acceleration)"),
            real("Its value"),
            real("Its bound"),
            real("Where in the segment, s"),
            u8ro("A commit waits for Ready"),
            u8ro("Last start on the route or goal refused (0 no, 1 none uploaded, 2 too far, 3 no pose, 4 set refused)"),
        ],
    );
    let mut control = wo("Route upload control (1 begin, 2 commit)", 0x0005);
    control.default = "0".into();
    var(&mut s, &format!("{:04X}", od::ROUTE_CONTROL), &control);
    let goal = Var {
        access: "rw",
        ..wo(
            "Go-to-pose goal (12 bytes: COG x, y in m and theta in rad as 3 f32)",
            0x000F,
        )
    };
    var(&mut s, &format!("{:04X}", od::ROUTE_GOAL), &goal);
    s
}
