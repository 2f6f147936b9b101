use super::*;
use crate::scenario::Scenario;
use crate::world::plant::PlantState;

/// 10 s at 1 kHz of rows at 1 m/s whose COG drifts at `crab(k)` rad and whose yaw rate
/// is `w(k)` against w_d = 0.
fn rows(crab: impl Fn(usize) -> f64, w: impl Fn(usize) -> f64) -> Vec<Row> {
    let d = Scenario::preset("line").unwrap().vehicle.d as f64;
    (0..10_000)
        .map(|k| {
            let truth = PlantState {
                vx: 1.0,
                w: w(k),
                vy: crab(k).tan() + d * w(k),
                ..Default::default()
            };
            let mut r = Row::of(
                k as f64 * 1e-3,
                &truth,
                &Default::default(),
                [0.0; 4],
                [0.0; 4],
            );
            r.step_ok = true;
            r
        })
        .collect()
}

#[test]
fn the_crab_floor_keeps_a_steady_drift_and_drops_a_wobble_of_the_window_period() {
    let sc = Scenario::preset("line").unwrap();
    let wobble = |k: usize| 0.2 * (2.0 * std::f64::consts::PI * k as f64 / 1000.0).sin();
    let s = summarize(&sc.setup(), &rows(|k| 0.05 + wobble(k), |_| 0.0));
    assert!((s.steady_crab_floor_rad - 0.05).abs() < 1e-3, "{s:?}");
    // without the wobble's average it would be the RMS of the angle, about 0.15
    let still = summarize(&sc.setup(), &rows(wobble, |_| 0.0));
    assert!(still.steady_crab_floor_rad < 1e-3, "{still:?}");
}

#[test]
fn stick_slip_counts_a_yaw_rate_that_sticks_then_breaks_loose_and_not_a_ripple() {
    let sc = Scenario::preset("line").unwrap();
    let cycles = |w: &dyn Fn(usize) -> f64| {
        summarize(&sc.setup(), &rows(|_| 0.0, w)).steady_stick_slip_cycles
    };
    // stuck for 0.5 s, then a 0.3 s burst to 0.3 rad/s, every 0.8 s: the steady window
    // (the last 2.5 s, rows 7,500-9,999) holds bursts starting at rows 7,700, 8,500 and
    // 9,300
    let stick_slip = |k: usize| {
        let phase = k % 800;
        if phase < 500 {
            0.0
        } else {
            0.3 * (std::f64::consts::PI * (phase - 500) as f64 / 300.0).sin()
        }
    };
    assert_eq!(cycles(&stick_slip), Some(3));
    // a stick as short as 50 ms before each burst is a zero crossing, not a stick
    let brief = |k: usize| match k % 800 {
        0..50 => 0.0,
        phase @ 50..350 => 0.3 * (std::f64::consts::PI * (phase - 50) as f64 / 300.0).sin(),
        _ => 0.05,
    };
    assert_eq!(cycles(&brief), Some(0));
    // a 5 mrad/s ripple at 2 Hz crosses zero, never sticks; a robot that never turns
    // never slips
    let ripple = |k: usize| 0.005 * (4.0 * std::f64::consts::PI * k as f64 / 1000.0).sin();
    assert_eq!(cycles(&ripple), Some(0));
    assert_eq!(cycles(&|_| 0.0), Some(0));
    // a run that ends before its steady window does has no count, and says why
    let mut short = rows(|_| 0.0, stick_slip);
    short.truncate(5_000);
    let mut setup = sc.setup();
    setup.info.duration_s = 10.0;
    let mut tally = Tally::new(setup, 10_000);
    for r in &short {
        tally.push(r);
    }
    let s = tally.finish();
    assert_eq!(s.steady_stick_slip_cycles, None);
    assert!(s.null_reasons.contains_key("steady_stick_slip_cycles"));
}

#[test]
fn a_robot_standing_over_the_steady_window_has_no_crab_floor_only_a_reason() {
    let sc = Scenario::preset("line").unwrap();
    let mut standing = rows(|_| 0.5, |_| 0.0);
    for r in standing.iter_mut().skip(5_000) {
        // at rest with a little noise: atan2 of it is anything up to pi
        (r.truth.vx, r.truth.vy) = (-0.001, 0.002);
    }
    let s = summarize(&sc.setup(), &standing);
    assert!(s.steady_crab_floor_rad.is_nan(), "{s:?}");
    assert!(s.null_reasons["steady_crab_floor_rad"].contains("slower than 0.05"));
    // moving, the same rows give the drift
    let moving = summarize(&sc.setup(), &rows(|_| 0.5, |_| 0.0));
    assert!(
        (moving.steady_crab_floor_rad - 0.5).abs() < 1e-9,
        "{moving:?}"
    );
}

#[test]
fn the_fast_yaw_ripple_keeps_a_2_hz_cycle_and_leaves_out_a_path_rate() {
    let sc = Scenario::preset("line").unwrap();
    let tau = std::f64::consts::TAU;
    // the crab angle's rate on a changing curvature: 0.05 rad/s at 0.05 Hz
    let path = |k: usize| 0.05 * (tau * 0.05 * k as f64 * 1e-3).sin();
    let cycle = |k: usize| 0.01 * (tau * 2.0 * k as f64 * 1e-3).sin();
    let slow = summarize(&sc.setup(), &rows(|_| 0.0, path));
    assert!(slow.steady_yaw_ripple_radps > 0.005, "{slow:?}");
    assert!(slow.steady_yaw_ripple_fast_radps < 1e-4, "{slow:?}");
    // a 2 Hz limit cycle on top: the window holds a whole number of its periods
    let both = summarize(&sc.setup(), &rows(|_| 0.0, |k| path(k) + cycle(k)));
    let rms = 0.01 / 2f64.sqrt();
    assert!(
        (both.steady_yaw_ripple_fast_radps - rms).abs() < 0.02 * rms,
        "{both:?}"
    );
}

#[test]
fn the_centred_chattering_leaves_out_a_ramp_that_the_chattering_index_counts() {
    let sc = Scenario::preset("line").unwrap();
    let r = sc.vehicle.r;
    // both sides' force F(k) N, half on each wheel
    let forces = |f: &dyn Fn(usize) -> f32| -> Vec<Row> {
        rows(|_| 0.0, |_| 0.0)
            .into_iter()
            .enumerate()
            .map(|(k, mut row)| {
                row.tau = [f(k) * r / 2.0; 4];
                row
            })
            .collect()
    };
    // 200 N/s: the first-order 50 ms low-pass lags it by 10 N
    let ramp = summarize(&sc.setup(), &forces(&|k| 200.0 * k as f32 * 1e-3));
    assert!((ramp.chattering_index - 10.0).abs() < 0.1, "{ramp:?}");
    assert!(ramp.chattering_centred_n < 0.01, "{ramp:?}");
    // 20 N at two periods a window (8.5 Hz) is all chattering, RMS 20 / sqrt 2
    let window = 2.0 * (CHATTER_CENTRED_S * 1e3 / 2.0).round() + 1.0;
    let hz = 2.0 / (window * 1e-3);
    let shake = summarize(
        &sc.setup(),
        &forces(&|k| 20.0 * (std::f64::consts::TAU * hz * k as f64 * 1e-3).sin() as f32),
    );
    let rms = 20.0 / 2f64.sqrt();
    assert!(
        (shake.chattering_centred_n - rms).abs() < 0.01 * rms,
        "{shake:?}"
    );
}

#[test]
fn the_yaw_ripple_is_the_spread_of_w_around_its_mean() {
    let sc = Scenario::preset("line").unwrap();
    let s = summarize(
        &sc.setup(),
        &rows(|_| 0.0, |k| 0.3 + if k % 2 == 0 { 1.0 } else { -1.0 }),
    );
    assert!((s.steady_yaw_ripple_radps - 1.0).abs() < 1e-9, "{s:?}");
}

#[test]
fn a_run_that_ends_early_has_null_steady_metrics_with_the_reason() {
    let sc = Scenario::preset("line").unwrap();
    let all = rows(|_| 0.01, |_| 0.0);
    let mut tally = Tally::new(sc.setup(), 20_000);
    for r in &all {
        tally.push(r);
    }
    let s = tally.finish();
    assert!(s.steady_rms_pos_err_m.is_nan() && s.steady_crab_floor_rad.is_nan());
    assert!(s.max_pos_err_m.is_finite());
    assert_eq!(s.null_reasons.len(), Metric::STEADY.len());
    assert!(s.null_reasons["steady_rms_pos_err_m"].contains("10000 of its 20000"));
    let json = serde_json::to_value(&s).unwrap();
    for m in Metric::STEADY {
        assert!(json[m.key()].is_null(), "{}: {json}", m.key());
    }
    // with every row it expected, nothing is null
    let full = summarize(&sc.setup(), &all);
    assert!(full.null_reasons.is_empty() && full.steady_rms_pos_err_m.is_finite());
}

/// Every metric's key in `null_reasons` is the name of the field it leaves null: a run of no
/// tracking tick, with a disturbance step, has a reason for each of them, and each such
/// field is null in summary.json.
#[test]
fn every_null_reason_is_keyed_by_the_field_it_leaves_null() {
    let mut setup = Scenario::preset("line").unwrap().setup();
    setup.disturbance_start_s = Some(1.0);
    let s = Tally::new(setup, 1_000).finish();
    let json = serde_json::to_value(&s).unwrap();
    let fields = json.as_object().unwrap();
    for (key, why) in &s.null_reasons {
        assert!(
            fields.get(key).is_some_and(|v| v.is_null()),
            "null_reasons names {key} ({why}), which is no null field of {json}"
        );
    }
    for m in Metric::STEADY.iter().chain(&Metric::WHOLE_RUN) {
        assert!(s.null_reasons.contains_key(m.key()), "{m:?}: {json}");
    }
    assert!(s.null_reasons.contains_key(Metric::Recovery.key()));
}

/// summary.json leaves recovery_s out of a run without a disturbance step, writes it null
/// (with its reason) for a step run that never recovered, and reads each back as it was.
#[test]
fn recovery_is_absent_without_a_step_and_null_when_it_never_came() {
    let mut setup = Scenario::preset("line").unwrap().setup();
    let plain = Tally::new(setup.clone(), 1_000).finish();
    setup.disturbance_start_s = Some(1.0);
    let stepped = Tally::new(setup, 1_000).finish();
    let (a, b) = (
        serde_json::to_value(&plain).unwrap(),
        serde_json::to_value(&stepped).unwrap(),
    );
    assert!(!a.as_object().unwrap().contains_key("recovery_s"), "{a}");
    assert!(
        b["recovery_s"].is_null() && b["null_reasons"]["recovery_s"].is_string(),
        "{b}"
    );
    assert_eq!((plain.recovery_s, stepped.recovery_s), (None, Some(None)));
    // read back (runs that went to their end: a null metric does not read back as an f64)
    let mut setup = Scenario::preset("line").unwrap().setup();
    let all = rows(|_| 0.0, |_| 0.0);
    for step in [None, Some(1.0)] {
        setup.disturbance_start_s = step;
        let s = summarize(&setup, &all);
        let text = serde_json::to_string(&s).unwrap();
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert_eq!(back.recovery_s, s.recovery_s, "{text}");
        assert_eq!(s.recovery_s.is_some(), step.is_some(), "{text}");
        // a null read back is a step run that never recovered, not a run without a step
        let mut json = serde_json::to_value(&s).unwrap();
        json["recovery_s"] = serde_json::Value::Null;
        let back: Summary = serde_json::from_value(json).unwrap();
        assert_eq!(back.recovery_s, Some(None));
    }
}
