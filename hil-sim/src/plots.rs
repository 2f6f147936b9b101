//! PNG plots of one run, after the paper's Fig. 8: (a) the XY path against the reference,
//! (b) desired, commanded and actual v and w, (c) the left and right side forces; plus the
//! tracking errors over time; and, for a run that stopped, how it stopped. The font is embedded (DejaVu Sans), so no system fonts are needed.

use crate::log::Row;
use crate::stopping::StopReport;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);
type PlotResult = Result<(), Box<dyn std::error::Error>>;

const REFERENCE: RGBColor = RGBColor(120, 120, 120);
const COMMAND: RGBColor = RGBColor(220, 120, 0);
const ACTUAL: RGBColor = RGBColor(0, 90, 200);
const RIGHT: RGBColor = RGBColor(200, 30, 30);

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file; failure would only mean no text.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

fn range(series: &[Series]) -> (f64, f64) {
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.2.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// A legend entry: a short line in the series' colour and width.
pub(crate) fn legend_line(
    color: RGBColor,
    width: u32,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width))
}

/// The chart's legend box, at `position` (any coordinates: linear or log).
pub(crate) fn draw_legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    position: SeriesLabelPosition,
) -> PlotResult {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    y_label: &str,
    series: &[Series],
) -> PlotResult {
    let t_end = series
        .iter()
        .flat_map(|s| s.2.last())
        .map(|p| p.0)
        .fold(1e-3, f64::max);
    let (lo, hi) = range(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_label)
        .draw()?;
    for (name, color, points) in series {
        let c = *color;
        chart
            .draw_series(LineSeries::new(
                points.iter().copied().filter(|p| p.1.is_finite()),
                c.stroke_width(2),
            ))?
            .label(*name)
            .legend(legend_line(c, 2));
    }
    draw_legend(&mut chart, SeriesLabelPosition::MiddleRight)
}

fn every(rows: &[Row]) -> impl Iterator<Item = &Row> {
    let stride = (rows.len() / 4000).max(1);
    rows.iter().step_by(stride)
}

fn series<'a>(rows: &[Row], name: &'a str, color: RGBColor, f: impl Fn(&Row) -> f64) -> Series<'a> {
    (name, color, every(rows).map(|r| (r.t, f(r))).collect())
}

/// Writes xy.png, velocities.png, forces.png and errors.png into `dir`.
pub fn plot_run(dir: &Path, rows: &[Row], d: f64, title: &str) -> PlotResult {
    register_font();
    plot_path(&dir.join("xy.png"), rows, d, title)?;
    plot_velocities(&dir.join("velocities.png"), rows, title)?;
    plot_forces(&dir.join("forces.png"), rows, title)?;
    plot_errors(&dir.join("errors.png"), rows, d, title)
}

/// xy.png: the path of the COG, the point VFO steers, against the reference's.
fn plot_path(file: &Path, rows: &[Row], d: f64, title: &str) -> PlotResult {
    let cog = |x: f64, y: f64, th: f64| (x - d * th.cos(), y - d * th.sin());
    let root = BitMapBackend::new(file, (900, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let reference: Vec<(f64, f64)> = every(rows)
        .map(|r| {
            cog(
                r.reference.q_d[0] as f64,
                r.reference.q_d[1] as f64,
                r.reference.q_d[2] as f64,
            )
        })
        .collect();
    let actual: Vec<(f64, f64)> = every(rows)
        .map(|r| cog(r.truth.x, r.truth.y, r.truth.theta))
        .collect();
    let all = reference.iter().chain(&actual);
    let (x0, x1, y0, y1) = all.fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |b, p| {
        (b.0.min(p.0), b.1.max(p.0), b.2.min(p.1), b.3.max(p.1))
    });
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + 0.2).max(0.5);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}: COG path"), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)?;
    chart
        .configure_mesh()
        .x_desc("X [m]")
        .y_desc("Y [m]")
        .draw()?;
    for (name, color, width, pts) in [
        ("reference", REFERENCE, 5, reference),
        ("robot", ACTUAL, 2, actual),
    ] {
        let start = pts.first().copied();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(width)))?
            .label(name)
            .legend(legend_line(color, 2));
        if let Some(p) = start {
            chart.draw_series(std::iter::once(Circle::new(p, 6, color.filled())))?;
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present()?;
    Ok(())
}

/// velocities.png: the linear and angular velocities, desired, commanded and actual.
fn plot_velocities(file: &Path, rows: &[Row], title: &str) -> PlotResult {
    let root = BitMapBackend::new(file, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let parts = root.split_evenly((2, 1));
    let v = [
        series(rows, "v_d (desired)", REFERENCE, |r| r.reference.v_d as f64),
        series(rows, "v_c (commanded)", COMMAND, |r| {
            r.step.map_or(f64::NAN, |s| s.kinematic.v_c as f64)
        }),
        series(rows, "v_x (actual)", ACTUAL, |r| r.truth.vx),
    ];
    panel(
        &parts[0],
        &format!("{title}: linear velocity"),
        "v [m/s]",
        &v,
    )?;
    let w = [
        series(rows, "w_d (desired)", REFERENCE, |r| r.reference.w_d as f64),
        series(rows, "w_c (commanded)", COMMAND, |r| {
            r.step.map_or(f64::NAN, |s| s.kinematic.w_c as f64)
        }),
        series(rows, "w (actual)", ACTUAL, |r| r.truth.w),
    ];
    panel(&parts[1], "angular velocity", "w [rad/s]", &w)?;
    root.present()?;
    Ok(())
}

/// forces.png: the side forces the controller commands.
fn plot_forces(file: &Path, rows: &[Row], title: &str) -> PlotResult {
    let root = BitMapBackend::new(file, (1200, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let f = [
        series(rows, "F_L (left)", ACTUAL, |r| {
            r.step.map_or(f64::NAN, |s| s.velocity.force[0] as f64)
        }),
        series(rows, "F_R (right)", RIGHT, |r| {
            r.step.map_or(f64::NAN, |s| s.velocity.force[1] as f64)
        }),
    ];
    panel(&root, &format!("{title}: side forces"), "F [N]", &f)?;
    root.present()?;
    Ok(())
}

/// errors.png: the COG's position error and the heading error.
fn plot_errors(file: &Path, rows: &[Row], d: f64, title: &str) -> PlotResult {
    let root = BitMapBackend::new(file, (1200, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let parts = root.split_evenly((2, 1));
    let e = [series(rows, "|q_cd - q_c|", ACTUAL, |r| r.pos_err(d))];
    panel(
        &parts[0],
        &format!("{title}: COG position error"),
        "[m]",
        &e,
    )?;
    let h = [series(rows, "theta_d - theta", ACTUAL, Row::heading_err)];
    panel(&parts[1], "heading error", "[rad]", &h)?;
    root.present()?;
    Ok(())
}

/// Writes stop.png: the COM's path from the stop's start (in the robot's frame then, cm:
/// forward and left) and its speed and yaw rate, from 0.5 s before the stop to 0.5 s after
/// standstill (or the end of the run).
pub fn plot_stop(dir: &Path, rows: &[Row], stop: &StopReport, title: &str) -> PlotResult {
    register_font();
    let t0 = stop.from_t_s;
    let t1 = t0 + stop.time_to_standstill_s.unwrap_or(f64::INFINITY) + 0.5;
    let window: Vec<&Row> = rows
        .iter()
        .filter(|r| r.t >= t0 - 0.5 && r.t <= t1)
        .collect();
    let Some(origin) = rows.iter().find(|r| r.t >= t0 - 1e-9) else {
        return Ok(());
    };
    let (c, s) = (origin.truth.theta.cos(), origin.truth.theta.sin());
    let local = |r: &Row| {
        let (dx, dy) = (r.truth.x - origin.truth.x, r.truth.y - origin.truth.y);
        (100.0 * (c * dx + s * dy), 100.0 * (-s * dx + c * dy))
    };
    let file = dir.join("stop.png");
    let root = BitMapBackend::new(&file, (1400, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(700);
    stop_path(&left, &window, local, stop, title)?;
    let parts = right.split_evenly((2, 1));
    let speed: Vec<Row> = window
        .iter()
        .map(|r| Row {
            t: r.t - t0 + 0.5,
            ..**r
        })
        .collect();
    panel(
        &parts[0],
        "COM speed (t = 0.5 s: the stop starts)",
        "[m/s]",
        &[series(&speed, "|v|", ACTUAL, |r| {
            r.truth.vx.hypot(r.truth.vy)
        })],
    )?;
    panel(
        &parts[1],
        "yaw rate",
        "[rad/s]",
        &[series(&speed, "w", ACTUAL, |r| r.truth.w)],
    )?;
    root.present()?;
    Ok(())
}

/// stop.png's left half: the COM's path from 0.5 s before the stop, in the robot's frame at
/// the stop's start (`local`, cm), the braking part and its end marked.
fn stop_path(
    area: &DrawingArea<BitMapBackend, Shift>,
    window: &[&Row],
    local: impl Fn(&Row) -> (f64, f64),
    stop: &StopReport,
    title: &str,
) -> PlotResult {
    let t0 = stop.from_t_s;
    let path: Vec<(f64, f64)> = window.iter().map(|r| local(r)).collect();
    let braking: Vec<(f64, f64)> = window
        .iter()
        .filter(|r| r.t >= t0 - 1e-9)
        .map(|r| local(r))
        .collect();
    let reach = path
        .iter()
        .fold(5.0f64, |m, p| m.max(p.0.abs()).max(p.1.abs()))
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "{title}: stop in {:.1} cm (floor {:.1} cm)",
                100.0 * stop.distance_m,
                100.0 * stop.floor_m
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-reach..reach, -reach..reach)?;
    chart
        .configure_mesh()
        .x_desc("forward at the stop's start [cm]")
        .y_desc("left [cm]")
        .draw()?;
    chart
        .draw_series(LineSeries::new(path, REFERENCE.stroke_width(2)))?
        .label("COM, 0.5 s before")
        .legend(legend_line(REFERENCE, 2));
    let end = braking.last().copied();
    chart
        .draw_series(LineSeries::new(braking, ACTUAL.stroke_width(3)))?
        .label("COM while stopping")
        .legend(legend_line(ACTUAL, 3));
    chart.draw_series(
        [(0.0, 0.0)]
            .into_iter()
            .chain(end)
            .map(|p| Circle::new(p, 6, RIGHT.filled())),
    )?;
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}
