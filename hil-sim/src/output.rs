//! A command's output folder, written all or nothing. Every file of hil-sim's goes into a
//! staging folder inside `--out` first and is renamed into place when the whole command has
//! written it, so a failed run leaves the folder as it was; a finished run then removes
//! hil-sim's own files of an earlier run that it did not write again (an old bus.log, stale
//! plots). Files that other programs put there stay. Every I/O error names its path. Ctrl-C
//! and SIGTERM remove the staging folder too ([`crate::interrupt`]).

use crate::interrupt::{self, Registered};
use crate::plots::{plot_run, plot_stop};
use crate::record::PlotRows;
use crate::stopping::StopReport;
use std::fs;
use std::path::{Path, PathBuf};

/// The files `hil-sim run` writes; those of an earlier run it does not write again are removed.
pub const RUN_FILES: [&str; 10] = [
    "log.csv",
    "run.mcap",
    "summary.json",
    "scenario.toml",
    "bus.log",
    "xy.png",
    "velocities.png",
    "forces.png",
    "errors.png",
    "stop.png",
];

const STAGING_PREFIX: &str = ".hil-sim-staging-";

/// Each command that writes an output folder, and the files only it writes there: a folder
/// holding one command's is refused as another's `--out` (a run into a sweep's folder had
/// left a summary.json that contradicted its runs.csv).
pub const OWNERS: [(&str, &[&str]); 5] = [
    ("run", &["log.csv", "scenario.toml", "bus.log", "run.mcap"]),
    ("sweep", &["runs.csv", "sweep.json", "cdf.png"]),
    ("table", &["table.md", "table.json"]),
    ("routes", &["routes.md", "routes.json"]),
    ("faults", &["faults.md", "faults.json"]),
];

/// Refuses an `--out` of `command` that holds another command's outputs, naming the file.
pub fn check_owner(out: &Path, command: &str) -> Result<(), String> {
    for (other, files) in OWNERS.iter().filter(|(c, _)| *c != command) {
        if let Some(f) = files.iter().find(|f| out.join(f).exists()) {
            return Err(format!(
                "--out {}: it holds a {other}'s outputs ({f}); {command} writes its own folder (remove them or choose another)",
                out.display()
            ));
        }
    }
    Ok(())
}

/// Whether `name` matches `pattern`, which may hold one `*`.
fn matches(pattern: &str, name: &str) -> bool {
    match pattern.split_once('*') {
        Some((head, tail)) => {
            name.len() >= head.len() + tail.len() && name.starts_with(head) && name.ends_with(tail)
        }
        None => pattern == name,
    }
}

/// The staging folder of one command's outputs. Dropped without [`Staging::commit`], it is
/// removed, and so is `--out` if this command created it.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    created_out: bool,
    committed: bool,
    _registered: Registered,
}

fn io_error(what: &str, path: &Path, e: std::io::Error) -> String {
    format!("cannot {what} {}: {e}", path.display())
}

impl Staging {
    /// Creates `out` if it is missing, and the staging folder in it; removes staging folders
    /// that killed runs left behind.
    pub fn new(out: &Path) -> Result<Self, String> {
        let created_out = !out.exists();
        let dir = out.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        // registered before it exists: a signal from here on removes what was made
        let registered = interrupt::register(&dir, created_out.then_some(out));
        fs::create_dir_all(out).map_err(|e| io_error("create", out, e))?;
        remove_abandoned(out);
        if dir.exists() {
            fs::remove_dir_all(&dir).map_err(|e| io_error("remove", &dir, e))?;
        }
        fs::create_dir(&dir).map_err(|e| io_error("create", &dir, e))?;
        Ok(Self {
            out: out.to_path_buf(),
            dir,
            created_out,
            committed: false,
            _registered: registered,
        })
    }

    /// The folder the outputs are written into until the commit.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes `name` into the staging folder.
    pub fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> Result<(), String> {
        let path = self.dir.join(name);
        fs::write(&path, bytes).map_err(|e| io_error("write", &path, e))
    }

    /// Moves every staged file into `--out` (replacing the earlier run's), then removes the
    /// files of `own` (names, or patterns with one `*`) that this command did not write.
    pub fn commit(mut self, own: &[&str]) -> Result<(), String> {
        // a signal waits for the commit to end
        let mut held = interrupt::lock();
        let staged: Vec<PathBuf> = fs::read_dir(&self.dir)
            .map_err(|e| io_error("list", &self.dir, e))?
            .map(|entry| entry.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(|e| io_error("list", &self.dir, e))?;
        // Nothing is renamed while a destination is a folder: that rename would fail halfway.
        for from in &staged {
            let to = self.out.join(from.file_name().unwrap_or_default());
            if to.is_dir() {
                return Err(format!("cannot replace {}: it is a folder", to.display()));
            }
        }
        for from in &staged {
            let to = self.out.join(from.file_name().unwrap_or_default());
            fs::rename(from, &to).map_err(|e| io_error("move into place", &to, e))?;
        }
        let written = |name: &str| staged.iter().any(|p| p.file_name() == Some(name.as_ref()));
        let present: Vec<String> = fs::read_dir(&self.out)
            .map_err(|e| io_error("list", &self.out, e))?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .collect();
        let stale = present
            .iter()
            .filter(|n| own.iter().any(|p| matches(p, n)) && !written(n));
        for name in stale {
            let stale = self.out.join(name);
            if stale.is_file() {
                fs::remove_file(&stale).map_err(|e| io_error("remove the stale", &stale, e))?;
            }
        }
        self.committed = true;
        self._registered.release(&mut held);
        fs::remove_dir(&self.dir).map_err(|e| io_error("remove", &self.dir, e))
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.dir);
            if self.created_out {
                // only if empty: nothing else is lost
                let _ = fs::remove_dir(&self.out);
            }
        }
    }
}

/// Staging folders in `out` whose process is gone (Linux: no /proc/PID).
fn remove_abandoned(out: &Path) {
    let Ok(entries) = fs::read_dir(out) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(STAGING_PREFIX)) else {
            continue;
        };
        if cfg!(target_os = "linux") && !Path::new("/proc").join(pid).exists() {
            let _ = fs::remove_dir_all(entry.path());
        }
    }
}

/// Writes summary.json and, when `plots` has a title, the PNG plots (stop.png too when the
/// run stopped) into the staging folder; gives the JSON written.
pub fn write_summary_and_plots(
    staging: &Staging,
    summary: &impl serde::Serialize,
    plots: Option<(&str, &PlotRows)>,
    stop: Option<&StopReport>,
    d: f64,
) -> Result<String, String> {
    let json = serde_json::to_string_pretty(summary).map_err(|e| e.to_string())? + "\n";
    staging.write("summary.json", &json)?;
    if let Some((title, rows)) = plots {
        let dir = staging.dir();
        let out = staging.out.display();
        plot_run(dir, &rows.run, d, title).map_err(|e| {
            format!(
                "cannot write the plots of {out} (staged in {}): {e}",
                dir.display()
            )
        })?;
        if let Some(stop) = stop {
            plot_stop(dir, &rows.stop, stop, title).map_err(|e| {
                format!(
                    "cannot write {out}/stop.png (staged in {}): {e}",
                    dir.display()
                )
            })?;
        }
    }
    Ok(json)
}
