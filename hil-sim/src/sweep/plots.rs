//! A sweep's plots: the CDF of the steady position error per controller (cdf.png), and the
//! error against each numeric sampled key (error-vs-KEY.png), on a log scale.

use super::runs::{RunRow, METRICS};
use crate::plots::{draw_legend, legend_line, register_font};
use plotters::prelude::*;
use std::path::Path;

/// Smallest error drawn, m: the log axis needs a floor (a perfect run draws here).
const FLOOR_M: f64 = 1e-5;

const COLORS: [RGBColor; 6] = [
    RGBColor(0, 90, 200),
    RGBColor(220, 120, 0),
    RGBColor(30, 150, 60),
    RGBColor(200, 30, 30),
    RGBColor(120, 60, 170),
    RGBColor(100, 100, 100),
];

/// A run on the plots: its drawn values and its steady error (m, at least [`FLOOR_M`]).
type Point<'a> = (&'a [String], f64);

/// A controller's points.
type Series<'a> = (String, Vec<Point<'a>>);

/// Each controller's runs that went to the end.
fn by_controller(rows: &[RunRow]) -> Vec<Series<'_>> {
    let err_col = METRICS
        .iter()
        .position(|m| *m == "steady_rms_pos_err_m")
        .unwrap_or(0);
    let mut out: Vec<Series> = vec![];
    for r in rows.iter().filter(|r| r.status.ran_to_the_end()) {
        let e = r.metrics[err_col];
        if !e.is_finite() {
            continue;
        }
        let point = (r.values.as_slice(), e.max(FLOOR_M));
        match out.iter_mut().find(|(c, _)| *c == r.controller) {
            Some((_, v)) => v.push(point),
            None => out.push((r.controller.clone(), vec![point])),
        }
    }
    out
}

fn error_range(series: &[Series]) -> (f64, f64) {
    let (lo, hi) = series
        .iter()
        .flat_map(|(_, v)| v.iter().map(|p| p.1))
        .fold((f64::MAX, f64::MIN), |(lo, hi), e| (lo.min(e), hi.max(e)));
    if lo > hi {
        (FLOOR_M, 1.0)
    } else {
        (lo / 1.5, hi * 1.5)
    }
}

/// Writes cdf.png and one error-vs-KEY.png per numeric key of `keys` into `dir`.
pub fn plot_sweep(
    dir: &Path,
    keys: &[String],
    rows: &[RunRow],
) -> Result<(), Box<dyn std::error::Error>> {
    register_font();
    let series = by_controller(rows);
    let range = error_range(&series);
    plot_cdf(&dir.join("cdf.png"), &series, range)?;
    for (j, key) in keys.iter().enumerate() {
        let path = dir.join(format!("error-vs-{}.png", key.replace('.', "-")));
        plot_against(&path, key, j, &series, range)?;
    }
    Ok(())
}

/// cdf.png: each controller's share of runs at or under each steady RMS position error, the
/// errors' axis over `(lo, hi)`.
fn plot_cdf(
    path: &Path,
    series: &[Series],
    (lo, hi): (f64, f64),
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Steady RMS position error over the sweep",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc("steady RMS position error [m]")
        .y_desc("share of runs at or under")
        .draw()?;
    for (k, (name, points)) in series.iter().enumerate() {
        let mut es: Vec<f64> = points.iter().map(|p| p.1).collect();
        es.sort_by(f64::total_cmp);
        let n = es.len() as f64;
        let c = COLORS[k % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                es.iter().enumerate().map(|(i, e)| (*e, (i + 1) as f64 / n)),
                c.stroke_width(2),
            ))?
            .label(format!("{name} ({} runs)", es.len()))
            .legend(legend_line(c, 2));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    root.present()?;
    Ok(())
}

/// error-vs-KEY.png at `path`: each run's steady RMS position error against the `j`-th varied
/// key's value, when every run's value of it is a number (none is drawn otherwise).
fn plot_against(
    path: &Path,
    key: &str,
    j: usize,
    series: &[Series],
    (lo, hi): (f64, f64),
) -> Result<(), Box<dyn std::error::Error>> {
    let value = |p: &Point| p.0.get(j).and_then(|v| v.parse::<f64>().ok());
    let xs: Vec<f64> = series
        .iter()
        .flat_map(|(_, v)| v.iter().filter_map(value))
        .collect();
    if xs.is_empty() || xs.len() < series.iter().map(|s| s.1.len()).sum() {
        return Ok(()); // not numeric (a choice of presets)
    }
    let (x_lo, x_hi) = xs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    let pad = ((x_hi - x_lo) * 0.05).max(1e-6);
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Steady RMS position error against {key}"),
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x_lo - pad..x_hi + pad, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(key)
        .y_desc("steady RMS position error [m]")
        .draw()?;
    for (k, (controller, points)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        chart
            .draw_series(
                points
                    .iter()
                    .filter_map(|p| value(p).map(|x| Circle::new((x, p.1), 3, c.filled()))),
            )?
            .label(controller.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present()?;
    Ok(())
}
