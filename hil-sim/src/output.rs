//! Writing a run to its output folder: log.csv, summary.json and the plots.

use crate::plots::plot_run;
use crate::sim::{Row, COLUMNS};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes log.csv and summary.json into `dir` (created if missing), the bus log `bus.log`
/// (candump format) when there is one, and the PNG plots titled `title` unless `plots` is false.
pub fn write_run(
    dir: &Path,
    rows: &[Row],
    summary: &impl serde::Serialize,
    candump: Option<&str>,
    d: f64,
    plots: Option<&str>,
) -> Result<(), Box<dyn std::error::Error>> {
    fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let log = dir.join("log.csv");
    let mut w = BufWriter::new(
        fs::File::create(&log).map_err(|e| format!("cannot write {}: {e}", log.display()))?,
    );
    writeln!(w, "{}", COLUMNS.join(","))?;
    for row in rows {
        writeln!(w, "{}", row.csv(d))?;
    }
    w.flush()?;
    fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(summary)? + "\n",
    )?;
    if let Some(text) = candump {
        fs::write(dir.join("bus.log"), text)?;
    }
    if let Some(title) = plots {
        plot_run(dir, rows, d, title)?;
    }
    Ok(())
}
