//! The parameter table: every row's default in its range, objects and keys unique, every bound
//! enforced on both sides and told apart, a record that round-trips and is never taken when
//! damaged, and every set the table allows one that controller-core takes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use controller_core::range::Edge;
use firmware::params::{self, Access, NodeParams, RecordError, Ty, Why, RECORD_MAX, TABLE};
use firmware::AppConfig;

#[test]
fn the_compiled_in_set_is_the_papers_configuration_and_passes_its_own_table() {
    NodeParams::DEFAULT.validate().unwrap();
    for p in TABLE {
        p.check(p.default()).unwrap_or_else(|e| panic!("{e}"));
    }
    assert_eq!(
        AppConfig::from_params(&NodeParams::DEFAULT),
        AppConfig::paper()
    );
    assert_eq!(
        AppConfig::paper().controller,
        controller_core::ControllerConfig::paper(controller_core::ControllerKind::VfoPidSmc)
    );
}

#[test]
fn keys_and_objects_are_unique_and_a_set_fits_its_capacity() {
    for (k, a) in TABLE.iter().enumerate() {
        for b in &TABLE[k + 1..] {
            assert_ne!(a.key, b.key);
            assert_ne!((a.index, a.sub), (b.index, b.sub), "{a:?} and {b:?}");
        }
        assert!((0x2000..0x2100).contains(&a.index) && a.sub >= 1, "{a:?}");
        assert!(a.choices.is_empty() || a.ty == Ty::U8, "{a:?}");
    }
    assert!(params::stored().count() <= params::MAX_PARAMS);
    // rows in object order, subs from 1 without a gap: what `at` relies on
    for w in TABLE.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!(
            (b.index == a.index && b.sub == a.sub + 1) || (b.index == a.index + 1 && b.sub == 1),
            "{a:?} then {b:?}"
        );
    }
    for p in TABLE {
        assert_eq!(params::at(p.index, p.sub).map(|q| q.key), Some(p.key));
        assert!(params::at(p.index, p.sub + 1).is_none_or(|q| q.index == p.index));
        assert!(params::at(p.index, 0).is_none());
    }
    assert!(params::at(0x1fff, 1).is_none() && params::at(0x200B, 1).is_none());
}

/// Just outside `edge`: the bound itself when it is excluded, else one step beyond.
fn outside(edge: Edge<f64>, ty: Ty, up: bool) -> f32 {
    let step = |b: f64| {
        let b = b as f32;
        if ty != Ty::Real32 {
            return if up { b + 1.0 } else { b - 1.0 };
        }
        let m = b.abs().max(1e-30) * 1e-6;
        if up {
            b + m
        } else {
            b - m
        }
    };
    match edge {
        Edge::Ex(b) => b as f32,
        Edge::In(b) => step(b),
    }
}

#[test]
fn every_bound_is_refused_just_outside_and_named_as_too_low_or_too_high() {
    for p in TABLE {
        if let Some(e) = p.range.min {
            let x = outside(e, p.ty, false);
            let err = p.check(x).unwrap_err();
            assert_eq!(err.why, Why::TooLow, "{p:?} at {x}");
            assert!(err.to_string().starts_with(p.key), "{err}");
        }
        if let Some(e) = p.range.max {
            let x = outside(e, p.ty, true);
            assert_eq!(p.check(x).unwrap_err().why, Why::TooHigh, "{p:?} at {x}");
        }
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(p.check(x).unwrap_err().why, Why::Invalid, "{p:?} at {x}");
        }
        if p.ty != Ty::Real32 {
            assert_eq!(p.check(p.default() + 0.5).unwrap_err().why, Why::Invalid);
        }
        // a bound as written is itself allowed, though its f32 is not exactly it
        if let Some(Edge::In(b)) = p.range.min {
            p.check(b as f32).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let e = params::param("vehicle.m").unwrap().check(5.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "vehicle.m = 5: must be in [10, 2000] kg (a mobile robot: 10 kg to 2 t (the paper: 150))"
    );
}

#[test]
fn the_checks_across_values_name_both() {
    let mut p = NodeParams::DEFAULT;
    p.tuning.velocity.tau_max = 200.0;
    let e = p.validate().unwrap_err();
    assert_eq!(
        e.to_string(),
        "tuning.velocity.tau_max = 200: must be <= drive.tau_max_nm = 150 (the controller would command torque the drives cut without telling it)"
    );
    let mut p = NodeParams::DEFAULT;
    p.vehicle.d = 0.3;
    assert_eq!(p.validate().unwrap_err().key, "vehicle.d");
    let mut p = NodeParams::DEFAULT;
    p.timeouts.feedback_periods = 10;
    assert_eq!(p.validate().unwrap_err().key, "node.max_lost_frames");
}

/// Every row at each end of its range (or next to an excluded end), the others at their
/// defaults: each set the table allows builds a controller that controller-core takes.
#[test]
fn every_set_the_table_allows_is_one_controller_core_takes() {
    let mut tried = 0;
    for p in TABLE.iter().filter(|p| p.access != Access::ReadOnly) {
        for edge in [p.range.min, p.range.max].into_iter().flatten() {
            let x = match edge {
                Edge::In(b) => b as f32,
                Edge::Ex(b) => {
                    let b = b as f32;
                    let inward = if Some(edge) == p.range.min { 1.0 } else { -1.0 };
                    b + inward * b.abs().max(1e-3) * 1e-3
                }
            };
            let mut set = NodeParams::DEFAULT;
            (p.set)(&mut set, x);
            if set.validate().is_err() {
                continue; // refused by a check across values: not a set the table allows
            }
            tried += 1;
            let c = AppConfig::from_params(&set);
            c.controller
                .validate()
                .unwrap_or_else(|e| panic!("{} = {x}: controller-core refuses {e}", p.key));
        }
    }
    assert!(tried > 100, "{tried}");
}

#[test]
fn a_record_round_trips_and_any_damage_is_refused_not_loaded() {
    let mut set = NodeParams::DEFAULT;
    set.tuning.smc.rho_v /= 2.0;
    set.controller = controller_core::ControllerKind::VfoEso;
    let mut buf = [0; RECORD_MAX];
    let bytes = set.to_record(&mut buf).to_vec();
    assert!(!bytes.is_empty() && bytes.len() <= RECORD_MAX);
    assert_eq!(
        NodeParams::from_record(&bytes, &NodeParams::DEFAULT),
        Ok(set)
    );
    for k in 0..bytes.len() {
        for bit in [0x01, 0x80] {
            let mut b = bytes.clone();
            b[k] ^= bit;
            assert!(
                NodeParams::from_record(&b, &NodeParams::DEFAULT).is_err(),
                "byte {k} bit {bit:#x} flipped was taken"
            );
        }
    }
    for n in 0..bytes.len() {
        assert!(NodeParams::from_record(&bytes[..n], &NodeParams::DEFAULT).is_err());
    }
}

#[test]
fn a_record_of_another_layout_or_with_a_refused_value_is_not_loaded() {
    use firmware::params::{Record, LAYOUT};
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
    let good: Vec<f32> = params::stored().map(|p| p.default()).collect();
    let encode = |layout: u32, values: &[f32]| {
        let r = Record {
            layout,
            values: heapless::Vec::from_slice(values).unwrap(),
        };
        let mut buf = [0; RECORD_MAX];
        postcard::to_slice_crc32(&r, &mut buf, crc.digest())
            .unwrap()
            .to_vec()
    };
    let other = encode(LAYOUT ^ 1, &good);
    assert_eq!(
        NodeParams::from_record(&other, &NodeParams::DEFAULT),
        Err(RecordError::OtherLayout { layout: LAYOUT ^ 1 })
    );
    let mut bad = good.clone();
    bad[1] = -1.0;
    assert!(matches!(
        NodeParams::from_record(&encode(LAYOUT, &bad), &NodeParams::DEFAULT),
        Err(RecordError::Refused(_))
    ));
    assert_eq!(
        NodeParams::from_record(&encode(LAYOUT, &good[1..]), &NodeParams::DEFAULT),
        Err(RecordError::Corrupt)
    );
}

#[test]
fn the_readme_lists_the_table() {
    let mut table = String::new();
    params::markdown(&mut table).unwrap();
    let readme = include_str!("../README.md");
    if !readme.contains(&table) {
        let out = concat!(env!("CARGO_MANIFEST_DIR"), "/../target/params-table.md");
        std::fs::write(out, &table).unwrap();
        panic!("firmware/README.md does not have the current parameter table: paste {out}");
    }
}

/// Each row's `set` writes what its `get` reads, for every value it may take (at each end and
/// the default): a set built row by row (a restore, the read-only rows a commissioning tool's
/// node is given) is the set the rows describe.
#[test]
fn every_row_sets_what_it_reads() {
    for p in TABLE {
        let ends = [p.range32.min, p.range32.max]
            .into_iter()
            .flatten()
            .map(|e| match e {
                Edge::In(b) | Edge::Ex(b) => b,
            });
        for x in ends.chain([p.default()]).filter(|x| p.check(*x).is_ok()) {
            let mut set = NodeParams::DEFAULT;
            (p.set)(&mut set, x);
            assert_eq!((p.get)(&set), x, "{}", p.key);
        }
    }
}
