//! Writing a run to its output folder: log.csv, summary.json and the plots.

use crate::plots::plot_run;
use crate::sim::{Run, COLUMNS};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes log.csv and summary.json into `dir` (created if missing), and the PNG plots unless
/// `plots` is false.
pub fn write_run(
    dir: &Path,
    run: &Run,
    d: f64,
    plots: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let log = dir.join("log.csv");
    let mut w = BufWriter::new(
        fs::File::create(&log).map_err(|e| format!("cannot write {}: {e}", log.display()))?,
    );
    writeln!(w, "{}", COLUMNS.join(","))?;
    for row in &run.rows {
        writeln!(w, "{}", row.csv(d))?;
    }
    w.flush()?;
    fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&run.summary)? + "\n",
    )?;
    if plots {
        let s = &run.summary;
        let title = format!("{} p={}", s.controller, s.perturbation);
        plot_run(dir, &run.rows, d, &title)?;
    }
    Ok(())
}
