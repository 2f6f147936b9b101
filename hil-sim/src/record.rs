//! Where a run's rows and bus frames go as they come: the summary's and the stop's running
//! sums, log.csv and bus.log streamed to files (or kept in memory for the library's callers),
//! and the few rows the plots draw. Memory stays flat whatever the duration unless all rows
//! are asked for.

use crate::error::ScenarioError;
use crate::foxglove::McapLog;
use crate::log::Row;
use crate::metrics::{Summary, Tally};
use crate::scenario::Scenario;
use crate::stopping::{StopReport, StopTally};
use can_protocol::{candump, CanFrame};
use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

/// Points per series the plots draw at most (`plots.rs` strides to it).
pub const PLOT_POINTS: u64 = 4000;
/// The stop plot shows this long before the first fault, s...
pub const STOP_BEFORE_S: f64 = 0.5;
/// ...and at most this long after it, s.
pub const STOP_AFTER_S: f64 = 30.0;

/// What a run keeps.
#[derive(Clone, Debug, Default)]
pub struct Keep {
    /// Every row and the bus log in memory (tests and library callers).
    pub all_in_memory: bool,
    /// log.csv (and bus.log for a bus run) streamed into this folder.
    pub dir: Option<PathBuf>,
    /// The rows the plots need.
    pub plots: bool,
    /// run.mcap in `dir` (Foxglove).
    pub mcap: bool,
}

impl Keep {
    /// Every row and frame in memory.
    pub fn memory() -> Self {
        Self {
            all_in_memory: true,
            ..Self::default()
        }
    }
}

/// A text file written line by line; the first error is kept (with the path) and ends the
/// writing.
struct Sink {
    path: PathBuf,
    w: BufWriter<File>,
    error: Option<String>,
}

impl Sink {
    fn create(path: PathBuf) -> Result<Self, ScenarioError> {
        let file = File::create(&path)
            .map_err(|e| ScenarioError(format!("cannot create {}: {e}", path.display())))?;
        Ok(Self {
            // 256 KiB a write: the main job's 31 MB in 120 writes, not 3,900
            w: BufWriter::with_capacity(1 << 18, file),
            path,
            error: None,
        })
    }

    /// Writes `text` and a newline.
    fn line(&mut self, text: &str) {
        self.write(text);
        self.write("\n");
    }

    /// Writes `text` as it is.
    fn write(&mut self, text: &str) {
        self.write_bytes(text.as_bytes());
    }

    /// Writes `bytes` as they are.
    fn write_bytes(&mut self, bytes: &[u8]) {
        if self.error.is_none() {
            if let Err(e) = self.w.write_all(bytes) {
                self.error = Some(format!("cannot write {}: {e}", self.path.display()));
            }
        }
    }

    /// Flushes the buffer; a write error (a full disk) is reported. The file is not synced
    /// to the disk: an fsync of the main job's 31 MB took a quarter of the run's wall time,
    /// and a run's files follow again from its scenario.toml.
    fn finish(mut self) -> Result<(), ScenarioError> {
        if let Some(e) = self.error {
            return Err(ScenarioError(e));
        }
        self.w
            .flush()
            .map_err(|e| ScenarioError(format!("cannot write {}: {e}", self.path.display())))
    }
}

/// The rows the plots draw: every `stride`-th row of the run, and the rows around the stop.
#[derive(Clone, Debug, Default)]
pub struct PlotRows {
    pub run: Vec<Row>,
    /// From `STOP_BEFORE_S` before the first fault to `STOP_AFTER_S` after it.
    pub stop: Vec<Row>,
}

/// A run's rows and frames, as they come.
pub struct Recorder {
    tally: Tally,
    stop: Option<(f64, StopTally)>,
    rows: Option<Vec<Row>>,
    csv: Option<Sink>,
    candump_memory: Option<String>,
    candump_file: Option<Sink>,
    /// One line of log.csv, reused.
    line: String,
    /// Writes bus.log's lines (in memory, in the file), keeping the last timestamp's text.
    candump_lines: candump::LineWriter,
    plots: Option<(u64, PlotRows, VecDeque<Row>)>,
    mcap: Option<McapLog>,
    n: u64,
}

/// What a run recorded.
pub struct Recording {
    pub summary: Summary,
    pub stop: Option<StopReport>,
    /// Every row, when kept in memory (else empty).
    pub rows: Vec<Row>,
    /// The bus log, when kept in memory (else empty).
    pub candump: String,
    pub plots: PlotRows,
}

impl Recorder {
    /// For a run of `expected` rows; `bus` says whether there is a bus log. Creates log.csv
    /// (and bus.log) in `keep.dir`.
    pub fn new(
        sc: &Scenario,
        expected: u64,
        bus: bool,
        keep: &Keep,
    ) -> Result<Self, ScenarioError> {
        let file = |name: &str| keep.dir.as_deref().map(|d| Sink::create(d.join(name)));
        let mut csv = file("log.csv").transpose()?;
        if let Some(csv) = &mut csv {
            csv.line(&Row::header());
        }
        let candump_file = if bus {
            file("bus.log").transpose()?
        } else {
            None
        };
        let stride = (expected / PLOT_POINTS).max(1);
        let mcap = match (&keep.dir, keep.mcap) {
            (Some(dir), true) => Some(McapLog::create(dir)?),
            _ => None,
        };
        Ok(Self {
            tally: Tally::new(sc.setup(), expected),
            stop: None,
            rows: keep
                .all_in_memory
                .then(|| Vec::with_capacity(expected as usize)),
            csv,
            candump_memory: (bus && keep.all_in_memory).then(String::new),
            candump_file,
            line: String::new(),
            candump_lines: candump::LineWriter::default(),
            plots: keep
                .plots
                .then(|| (stride, PlotRows::default(), VecDeque::new())),
            mcap,
            n: 0,
        })
    }

    /// From tracking time `from_t_s` on, the rows also feed the stop report.
    pub fn arm_stop(&mut self, v: &controller_core::VehicleParams, from_t_s: f64, decel_mps2: f64) {
        if self.stop.is_none() {
            let dt = 1.0 / self.tally.setup().info.control_rate_hz;
            self.stop = Some((from_t_s, StopTally::new(*v, from_t_s, decel_mps2, dt)));
        }
    }

    pub fn row(&mut self, r: Row) {
        self.tally.push(&r);
        if let Some((_, stop)) = &mut self.stop {
            stop.push(&r);
        }
        if let Some(csv) = &mut self.csv {
            self.line.clear();
            r.write_csv(self.tally.setup().vehicle.d as f64, &mut self.line);
            self.line.push('\n');
            csv.write(&self.line);
        }
        if let Some((stride, plots, before)) = &mut self.plots {
            if self.n.is_multiple_of(*stride) {
                plots.run.push(r);
            }
            match self.stop {
                None => {
                    before.push_back(r);
                    while before.front().is_some_and(|b| b.t < r.t - STOP_BEFORE_S) {
                        before.pop_front();
                    }
                }
                Some((from, _)) => {
                    plots.stop.extend(before.drain(..));
                    if r.t <= from + STOP_AFTER_S {
                        plots.stop.push(r);
                    }
                }
            }
        }
        if let Some(mcap) = &mut self.mcap {
            mcap.row(&r, self.tally.setup().vehicle.d as f64);
        }
        if let Some(rows) = &mut self.rows {
            rows.push(r);
        }
        self.n += 1;
    }

    /// Rows recorded so far.
    pub fn rows(&self) -> u64 {
        self.n
    }

    /// Tracking's t = 0 is `power_up_s` after power-up (run.mcap's clock is power-up time).
    pub fn tracking_starts(&mut self, power_up_s: f64) {
        if let Some(mcap) = &mut self.mcap {
            mcap.tracking_starts(power_up_s);
        }
    }

    /// Whether `frame` keeps anything: a bus log or run.mcap.
    pub fn keeps_frames(&self) -> bool {
        self.mcap.is_some() || self.candump_memory.is_some() || self.candump_file.is_some()
    }

    /// A frame on the bus at `us` since power-up.
    pub fn frame(&mut self, us: u64, iface: &str, frame: &CanFrame) {
        if let Some(mcap) = &mut self.mcap {
            mcap.frame(us, iface, frame);
        }
        if let Some(text) = &mut self.candump_memory {
            let _ = self.candump_lines.write(text, us, iface, frame);
        }
        if let Some(sink) = &mut self.candump_file {
            self.candump_lines
                .write_bytes(us, iface, frame, |part| sink.write_bytes(part));
        }
    }

    /// The first write error, naming its file: the run should end.
    pub fn error(&self) -> Option<ScenarioError> {
        [&self.csv, &self.candump_file]
            .into_iter()
            .flatten()
            .find_map(|s| s.error.clone())
            .or_else(|| self.mcap.as_ref().and_then(McapLog::error))
            .map(ScenarioError)
    }

    /// Flushes the files (run.mcap with the run's `events`, each at its time since
    /// power-up, s) and gives what was recorded.
    pub fn finish(self, events: &[(f64, serde_json::Value)]) -> Result<Recording, ScenarioError> {
        for sink in [self.csv, self.candump_file].into_iter().flatten() {
            sink.finish()?;
        }
        if let Some(mcap) = self.mcap {
            mcap.finish(events)?;
        }
        Ok(Recording {
            summary: self.tally.finish(),
            stop: self.stop.and_then(|(_, s)| s.finish()),
            rows: self.rows.unwrap_or_default(),
            candump: self.candump_memory.unwrap_or_default(),
            plots: self.plots.map(|(_, p, _)| p).unwrap_or_default(),
        })
    }
}
