//! `ssmr-param route FILE --plot OUT.png`: the planned route as the node will drive it, the
//! COG's path in the plane (left) and its speed and yaw rate against time (right), sampled at
//! 50 ms along each segment's quintic.

use std::path::Path;

use controller_core::route::{Quintic, Segment};
use plotters::prelude::*;

/// One sample: time (s), COG [x, y] (m), speed (m/s), yaw rate (rad/s).
type Sample = (f64, [f64; 2], f64, f64);

fn samples(segments: &[Segment]) -> Vec<Sample> {
    let mut out = vec![];
    let mut t0 = 0.0;
    for s in segments {
        let q = Quintic::new(&s.start, &s.end, s.duration_s);
        let n = (f64::from(s.duration_s) / 0.05).ceil().max(1.0) as u32;
        for k in 0..n {
            let tau = s.duration_s * k as f32 / n as f32;
            let [p, d1, d2, _] = q.at(tau);
            let v2 = d1[0] * d1[0] + d1[1] * d1[1];
            let w = if v2 > 1e-6 {
                (d1[0] * d2[1] - d1[1] * d2[0]) / v2
            } else {
                0.0
            };
            out.push((
                t0 + f64::from(tau),
                p.map(f64::from),
                f64::from(v2.sqrt()),
                f64::from(w),
            ));
        }
        t0 += f64::from(s.duration_s);
    }
    if let Some(s) = segments.last() {
        out.push((t0, s.end.p.map(f64::from), 0.0, 0.0));
    }
    out
}

/// Writes the plot of `segments` to `file` (PNG), titled `title`.
pub fn plot(file: &Path, segments: &[Segment], title: &str) -> Result<(), String> {
    let _ =
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", file.display());
    let pts = samples(segments);
    let root = BitMapBackend::new(file, (1100, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| err(&e))?;
    let (left, right) = root.split_horizontally(470);
    // the path, on equal axes
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (_, [x, y], _, _) in &pts {
        (x0, x1, y0, y1) = (x0.min(*x), x1.max(*x), y0.min(*y), y1.max(*y));
    }
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + 0.3).max(0.5);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut xy = ChartBuilder::on(&left)
        .margin(15)
        .caption("COG path (m)", ("sans-serif", 15))
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(|e| err(&e))?;
    xy.configure_mesh()
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| err(&e))?;
    xy.draw_series(LineSeries::new(
        pts.iter().map(|(_, p, _, _)| (p[0], p[1])),
        BLUE.stroke_width(2),
    ))
    .map_err(|e| err(&e))?;
    if let (Some(a), Some(b)) = (pts.first(), pts.last()) {
        xy.draw_series([
            Circle::new((a.1[0], a.1[1]), 6, GREEN.filled()),
            Circle::new((b.1[0], b.1[1]), 6, RED.filled()),
        ])
        .map_err(|e| err(&e))?;
    }
    // speed and yaw rate against time
    let t_end = pts.last().map_or(1.0, |p| p.0).max(1e-3);
    let top = pts.iter().map(|p| p.2.max(p.3)).fold(0.1, f64::max) * 1.1;
    let bottom = pts.iter().map(|p| p.3).fold(0.0, f64::min) * 1.1;
    let mut tv = ChartBuilder::on(&right)
        .margin(15)
        .caption(
            "speed (m/s, blue) and yaw rate (rad/s, orange) against time (s)",
            ("sans-serif", 15),
        )
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..t_end, bottom..top)
        .map_err(|e| err(&e))?;
    tv.configure_mesh()
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| err(&e))?;
    tv.draw_series(LineSeries::new(
        pts.iter().map(|p| (p.0, p.2)),
        BLUE.stroke_width(2),
    ))
    .map_err(|e| err(&e))?;
    tv.draw_series(LineSeries::new(
        pts.iter().map(|p| (p.0, p.3)),
        RGBColor(220, 120, 0).stroke_width(2),
    ))
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}
