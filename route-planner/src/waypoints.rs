//! The waypoint file: TOML (the plan's options and `[[waypoint]]` tables) or CSV (a header of
//! column names, then a waypoint a line; the options come from the caller).

use std::fmt;
use std::path::Path;

use serde::Deserialize;

/// One waypoint: where the route passes, and optionally its heading there (rad, checked
/// against the route's direction), the speed from there on (m/s) and whether it stops there
/// (only the last one may; the last one always does).
#[derive(Clone, Copy, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// rad.
    #[serde(default)]
    pub heading: Option<f64>,
    /// m/s.
    #[serde(default)]
    pub speed: Option<f64>,
    /// Stop here.
    #[serde(default)]
    pub stop: bool,
}

/// How a route is planned through its waypoints.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Options {
    /// Radius of the circular arc each corner would be rounded with, m: the blend starts and
    /// ends where that arc would (its tangent points), and is tighter in its middle.
    pub corner_radius_m: f64,
    /// Cruise speed where no waypoint sets one, m/s.
    pub speed_mps: f64,
    /// Longitudinal acceleration and deceleration of the speed profile, m/s^2.
    pub accel_mps2: f64,
    /// Segment duration, s (the last segment, the approach to the goal, is set apart).
    pub segment_s: f64,
    /// Yaw rate the speed is capped to in the corners, rad/s: a skid-steered robot turns by
    /// dragging its tyres sideways, and tracks a slow turn far better than one at the node's
    /// limit.
    pub yaw_rate_radps: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            corner_radius_m: 0.5,
            speed_mps: 0.5,
            accel_mps2: 0.5,
            segment_s: 0.5,
            yaw_rate_radps: 0.3,
        }
    }
}

/// A waypoint file's content.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteFile {
    /// The plan's options (TOML's top-level keys).
    #[serde(flatten)]
    pub options: Options,
    /// At least two.
    #[serde(rename = "waypoint")]
    pub waypoints: Vec<Waypoint>,
}

/// A waypoint file that cannot be read.
#[derive(Debug)]
pub struct FileError {
    /// The file.
    pub path: String,
    /// What is wrong, with the line where there is one.
    pub why: String,
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.why)
    }
}

impl std::error::Error for FileError {}

/// Largest waypoint file read, bytes: a route is a few kB (the committed kilometre is 1.1 kB);
/// a larger file is refused before it is parsed.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

impl RouteFile {
    /// Reads `path` (at most [`MAX_FILE_BYTES`]): CSV if it ends in `.csv` (with `options`), else TOML (whose own options
    /// replace `options`' defaults).
    pub fn read(path: &Path, options: Options) -> Result<Self, FileError> {
        let fail = |why: String| FileError {
            path: path.display().to_string(),
            why,
        };
        use std::io::Read;
        let mut text = String::new();
        // the size before a byte is read, and again while reading (a file that grows)
        let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
        let len = file.metadata().map_err(|e| fail(e.to_string()))?.len();
        if len <= MAX_FILE_BYTES {
            file.take(MAX_FILE_BYTES + 1)
                .read_to_string(&mut text)
                .map_err(|e| fail(e.to_string()))?;
        }
        if len.max(text.len() as u64) > MAX_FILE_BYTES {
            return Err(fail(format!(
                "larger than its cap of {MAX_FILE_BYTES} bytes; a route is a few kB"
            )));
        }
        if path.extension().is_some_and(|e| e == "csv") {
            Ok(Self {
                options,
                waypoints: parse_csv(&text).map_err(fail)?,
            })
        } else {
            toml::from_str(&text).map_err(|e| fail(e.to_string()))
        }
    }
}

/// The CSV body: a header naming the columns (x and y, and any of heading, speed, stop), then
/// one waypoint a line; empty cells leave a field unset, `#` starts a comment.
fn parse_csv(text: &str) -> Result<Vec<Waypoint>, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (_, header) = lines.next().ok_or("no header line (x,y,...)")?;
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    for c in &columns {
        if !["x", "y", "heading", "speed", "stop"].contains(c) {
            return Err(format!(
                "line 1: unknown column {c:?} (x, y, heading, speed, stop)"
            ));
        }
    }
    for needed in ["x", "y"] {
        if !columns.contains(&needed) {
            return Err(format!("line 1: no {needed} column"));
        }
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != columns.len() {
            return Err(format!(
                "line {n}: {} cells for {} columns",
                cells.len(),
                columns.len()
            ));
        }
        let mut w = Waypoint::default();
        let (mut x, mut y) = (None, None);
        for (c, cell) in columns.iter().zip(&cells) {
            if cell.is_empty() {
                continue;
            }
            let number = || {
                cell.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or(format!("line {n}: {c} {cell:?} is not a finite number"))
            };
            match *c {
                "x" => x = Some(number()?),
                "y" => y = Some(number()?),
                "heading" => w.heading = Some(number()?),
                "speed" => w.speed = Some(number()?),
                _ => {
                    w.stop = match *cell {
                        "1" | "true" => true,
                        "0" | "false" => false,
                        _ => {
                            return Err(format!(
                                "line {n}: stop {cell:?} is not 0, 1, true or false"
                            ))
                        }
                    }
                }
            }
        }
        w.x = x.ok_or(format!("line {n}: no x"))?;
        w.y = y.ok_or(format!("line {n}: no y"))?;
        out.push(w);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_takes_its_columns_by_name_and_names_the_line_of_a_bad_cell() {
        let w = parse_csv("# a comment\ny, x, speed\n1, 2,\n3, 4, 0.8 # fast\n").unwrap();
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].x, w[0].y, w[0].speed), (2.0, 1.0, None));
        assert_eq!((w[1].x, w[1].y, w[1].speed), (4.0, 3.0, Some(0.8)));
        let bad = [
            ("x,y\n1,nan\n", "line 2: y \"nan\" is not a finite number"),
            ("x,y\n1\n", "line 2: 1 cells for 2 columns"),
            ("x,z\n", "line 1: unknown column \"z\""),
            ("x,speed\n1,2\n", "line 1: no y column"),
            (
                "x,y,stop\n1,2,yes\n",
                "line 2: stop \"yes\" is not 0, 1, true or false",
            ),
        ];
        for (text, why) in bad {
            let e = parse_csv(text).unwrap_err();
            assert!(e.starts_with(why), "{text:?}: {e}");
        }
    }
}
