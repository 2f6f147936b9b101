//! The committed routes (hil-sim/routes/) plan within the node's limits, and the plan is the
//! path its waypoints describe.

use std::path::PathBuf;

use controller_core::kinematic::CommandLimits;
use controller_core::route::{Checker, Cursor, Progress, Route, RouteLimits};
use controller_core::VehicleParams;
use route_planner::{plan, Options, PlanError, RouteFile, PLAN_MARGIN};

fn limits() -> RouteLimits {
    RouteLimits::within(&CommandLimits::for_vehicle(&VehicleParams::PAPER, 30.0))
}

fn routes() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../hil-sim/routes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    files
}

/// Each route: within the planning margin of every limit, and driven by the node's cursor from
/// its first knot to its last at rest, passing every waypoint within the corner blend's reach.
#[test]
fn every_committed_route_plans_within_the_limits_and_ends_at_rest_on_its_last_waypoint() {
    let l = limits();
    for path in routes() {
        let file = RouteFile::read(&path, Options::default()).unwrap();
        let plan = plan(&file, &l).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let s = plan.summary;
        let name = path.display();
        // the quintics between knots may overshoot the plan's 80 % a little, never the node's
        assert!(s.speed_mps <= 0.85 * f64::from(l.v_mps), "{name}: {s}");
        assert!(s.a_long_mps2 <= f64::from(l.a_long_mps2), "{name}: {s}");
        assert!(s.a_lat_mps2 <= f64::from(l.a_lat_mps2), "{name}: {s}");
        assert!(s.yaw_rate_radps <= f64::from(l.w_radps), "{name}: {s}");
        // the cruise speed is reached somewhere (the profile is not needlessly slow)
        let cruise = file
            .waypoints
            .iter()
            .filter_map(|w| w.speed)
            .chain([file.options.speed_mps])
            .fold(0.0, f64::max);
        assert!(
            s.speed_mps > 0.95 * cruise.min(PLAN_MARGIN * 3.0),
            "{name}: {s}"
        );
        // every segment in one ring (the kilometre's 2,077 too), driven to the end
        let (mut checker, mut route) = (Checker::new(), Box::new(Route::<4096>::new()));
        for seg in &plan.segments {
            checker.append(seg, &l, &mut route).unwrap();
        }
        let mut cursor = Cursor::start(&route, 0.5, 1e-3).unwrap();
        let ticks = (s.duration_s * 1000.0).ceil() as usize + 2;
        let mut nearest = vec![f64::MAX; file.waypoints.len()];
        for _ in 0..ticks {
            let r = cursor.next(&mut route, 0.0);
            for (n, w) in nearest.iter_mut().zip(&file.waypoints) {
                let d = (f64::from(r.q_cd[0]) - w.x).hypot(f64::from(r.q_cd[1]) - w.y);
                *n = n.min(d);
            }
            assert_ne!(cursor.progress(), Progress::Underrun, "{name}");
        }
        assert_eq!(cursor.progress(), Progress::Ended, "{name}");
        // the cursor ends the approach where its speed falls below the node's minimum (the
        // node brakes from there): within the 1 cm of the goal
        let end = cursor.reference(0.0);
        let last = file.waypoints.last().unwrap();
        let off = (f64::from(end.q_cd[0]) - last.x).hypot(f64::from(end.q_cd[1]) - last.y);
        assert!(off < 0.01, "{name}: ends {off} m from its last waypoint");
        // a blend cuts a corner by at most r (1 - sin(phi / 2)) / cos(phi / 2): 0.41 r at 90
        // degrees, and a right angle is the sharpest turn here
        let r = file.options.corner_radius_m;
        for (i, n) in nearest.iter().enumerate() {
            assert!(
                *n <= 0.42 * r + 1e-3,
                "{name}: waypoint {i} missed by {n} m"
            );
        }
    }
}

#[test]
fn the_warehouse_loop_is_as_long_as_its_rectangle_with_rounded_corners() {
    let file = RouteFile::read(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../hil-sim/routes/warehouse-loop.toml"),
        Options::default(),
    )
    .unwrap();
    let s = plan(&file, &limits()).unwrap().summary;
    // between the rectangle with quarter arcs of 0.5 m (28 - 4 (2 - pi / 2) 0.5) and its sharp
    // corners (28 m)
    let arcs = 28.0 - 4.0 * (2.0 - std::f64::consts::FRAC_PI_2) * 0.5;
    assert!(s.length_m > arcs && s.length_m < 28.0, "{s}");
    // its blends are tighter than the arcs they replace, as the module says: 1.5 / r or so
    assert!(s.curvature_per_m > 2.0 && s.curvature_per_m < 4.0, "{s}");
}

#[test]
fn waypoints_that_make_no_route_are_refused_with_the_waypoint_named() {
    let wp = |x: f64, y: f64| route_planner::Waypoint {
        x,
        y,
        ..Default::default()
    };
    let l = limits();
    let file = |w: Vec<route_planner::Waypoint>, o: Options| RouteFile {
        options: o,
        waypoints: w,
    };
    let o = Options::default();
    let cases = [
        (
            file(vec![wp(0.0, 0.0)], o),
            "a route needs at least two waypoints",
        ),
        (
            file(vec![wp(0.0, 0.0), wp(0.0, 0.0)], o),
            "waypoint 1 is where waypoint 0 is",
        ),
        (
            file(vec![wp(0.0, 0.0), wp(0.4, 0.0), wp(0.4, 3.0)], o),
            "the corner at waypoint 1 needs 0.500 m of a 0.400 m leg",
        ),
        (
            file(vec![wp(0.0, 0.0), wp(2.0, 0.0), wp(0.0, 0.01)], o),
            "the route turns back at waypoint 1",
        ),
        (
            file(
                vec![
                    wp(0.0, 0.0),
                    route_planner::Waypoint {
                        stop: true,
                        ..wp(1.0, 0.0)
                    },
                    wp(2.0, 0.0),
                ],
                o,
            ),
            "waypoint 1 stops, but only the last one may",
        ),
        (
            file(
                vec![
                    wp(0.0, 0.0),
                    route_planner::Waypoint {
                        heading: Some(0.5),
                        ..wp(1.0, 0.0)
                    },
                ],
                o,
            ),
            "waypoint 1's heading 0.5000 rad is not the route's direction there, 0.0000 rad",
        ),
        (
            file(
                vec![wp(0.0, 0.0), wp(5.0, 0.0)],
                Options {
                    speed_mps: 2.5,
                    ..o
                },
            ),
            "speed_mps 2.5 must be within [0.1, 2.400]",
        ),
    ];
    for (f, why) in cases {
        let e = plan(&f, &l).unwrap_err();
        assert!(e.to_string().starts_with(why), "{e}");
    }
    // a segment the node's own check refuses comes back as the node's error: a planner asked
    // for segments shorter than the node takes cannot be, so the range check names it first
    let short = plan(
        &file(
            vec![wp(0.0, 0.0), wp(5.0, 0.0)],
            Options {
                segment_s: 0.1,
                ..o
            },
        ),
        &l,
    )
    .unwrap_err();
    assert!(
        matches!(
            short,
            PlanError::Value {
                what: "segment_s",
                ..
            }
        ),
        "{short}"
    );
}
