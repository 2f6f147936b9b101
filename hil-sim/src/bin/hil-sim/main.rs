//! `hil-sim`: closed-loop runs of the 4WD SSMR controller against a simulated robot.

mod run;
mod sweep;

use clap::{Parser, Subcommand};
use controller_core::ControllerKind;
use hil_sim::fault_table;
use hil_sim::limits::{check_count, MAX_PLANT_STEPS, MAX_REPEAT, MAX_SERVE_S};
use hil_sim::nodes::DriveProfileKind;
use hil_sim::output::Staging;
use hil_sim::scenario::Scenario;
use hil_sim::table::{markdown, run_table, table_scenarios};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "hil-sim",
    about = "Closed-loop simulation of the 4WD skid-steered robot and its controller"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size difference between the variants does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// One run: writes log.csv, summary.json and PNG plots into --out.
    Run(run::RunArgs),
    /// Every controller on every preset at p = 0, 0.3, 0.875 and 1.5: table.md and table.json.
    Table {
        #[arg(long, default_value = "out/table")]
        out: PathBuf,
        /// Simulated seconds per run [default: the preset's: circle 40, figure-eight 80,
        /// line 20]
        #[arg(long, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Refuse a table of more plant steps than this, all runs together.
        #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
        max_plant_steps: u64,
    },
    /// The table's route rows: every committed route (hil-sim/routes/ but the kilometre) with
    /// every controller at p = 0, 0.3, 0.875 and 1.5, through the firmware on the in-process
    /// bus, to its goal and the hold: routes.md and routes.json.
    Routes {
        #[arg(long, default_value = "out/routes")]
        out: PathBuf,
    },
    /// Many runs of sampled scenarios from a spec (examples/sweep/spec.toml): runs.csv, one
    /// row per run; summary.md and summary.json, quantiles per controller; cdf.png and
    /// error-vs-KEY.png. `sweep merge` joins the shards' folders.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep(sweep::SweepArgs),
    /// Simulated seconds per wall second of the main job (the paper circle at p = 0.875,
    /// 40 s): with full logs in-process, and summary only in-process and direct. Median of
    /// `--repeat` runs on one thread.
    Bench {
        /// Runs of each mode, 1 to 100.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
    /// The range of every numeric scenario key, as a Markdown table (the one in
    /// hil-sim/scenarios/README.md).
    Keys,
    /// Print the EDS file (CiA 306) of the emulated CiA 402 drive (hil-sim/cia402-drive.eds).
    Eds,
    /// One emulated CiA 402 drive on a SocketCAN interface, at rest, for a CANopen master of
    /// any make to configure and drive (tests/vcan-hil.sh's canopen case); prints what it saw.
    Drive {
        #[arg(long)]
        can: String,
        /// Its node ID, 1 to 127.
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=127))]
        node: u8,
        /// Wall-clock seconds to serve.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// Every fault scenario of a folder on the in-process bus, on the paper circle and the
    /// line: the outcome and how the robot stopped (faults.md and faults.json).
    Faults {
        #[arg(long, default_value = "hil-sim/scenarios/faults")]
        scenarios: PathBuf,
        #[arg(long, default_value = "out/faults")]
        out: PathBuf,
        /// The drives every scenario runs on [default: each file's, native].
        #[arg(long, value_enum)]
        drive_profile: Option<DriveProfileKind>,
        /// Refuse a table of more plant steps than this, all runs together.
        #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
        max_plant_steps: u64,
    },
}

/// A controller kind on the command line.
#[derive(Clone, Copy, Debug)]
struct Kind(ControllerKind);

impl clap::ValueEnum for Kind {
    fn value_variants<'a>() -> &'a [Self] {
        const ALL: [Kind; ControllerKind::ALL.len()] = {
            let mut out = [Kind(ControllerKind::FlCtm); ControllerKind::ALL.len()];
            let mut i = 0;
            while i < out.len() {
                out[i] = Kind(ControllerKind::ALL[i]);
                i += 1;
            }
            out
        };
        &ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.0.name()))
    }
}

fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// How a command ended, when it did not fail.
enum Outcome {
    /// As the scenario expects.
    Expected,
    /// The run stopped, or its controller refused steps, although nothing asked for it.
    Unasked(String),
}

/// Runs the command that `cli` names.
fn dispatch(cli: Cli) -> Result<Outcome, Box<dyn std::error::Error>> {
    match cli.command {
        // the one command whose run may end other than as expected
        Command::Run(args) => return run::run(args),
        Command::Table {
            out,
            duration,
            max_plant_steps,
        } => {
            let scenarios = table_scenarios(duration)?;
            let table = (run_table, markdown);
            run_and_write(&out, "table", &scenarios, Some(max_plant_steps), table)?;
        }
        Command::Routes { out } => {
            use hil_sim::route_table::{markdown, route_scenarios, run_routes};
            let scenarios = route_scenarios()?;
            run_and_write(&out, "routes", &scenarios, None, (run_routes, markdown))?;
        }
        Command::Sweep(args) => sweep::sweep(args)?,
        Command::Bench { repeat } => {
            if repeat == 0 {
                return Err("--repeat 0: at least one run".into());
            }
            check_count("--repeat", repeat.into(), MAX_REPEAT.into())?;
            say(&hil_sim::bench::bench(repeat)?)?;
        }
        Command::Keys => say(hil_sim::bounds::markdown().trim_end())?,
        Command::Eds => say(hil_sim::nodes::cia402::dictionary::eds().trim_end())?,
        Command::Drive { can, node, seconds } => {
            firmware_linux::socket::check_name(&can).map_err(|e| format!("--can {e}"))?;
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_SERVE_S) {
                return Err(format!("--seconds {seconds}: must be in (0, {MAX_SERVE_S}]").into());
            }
            let node = can_protocol::canopen::NodeId::new(node).ok_or("--node: 1 to 127")?;
            let served = hil_sim::transport::socketcan::serve_drive(&can, node, seconds)?;
            say(&serde_json::to_string(&served)?)?;
        }
        Command::Faults {
            scenarios,
            out,
            drive_profile,
            max_plant_steps,
        } => {
            let scenarios = fault_table::fault_scenarios(&scenarios, drive_profile)?;
            check_work(
                scenarios.iter().map(|(_, s)| s.plant_steps()).sum(),
                max_plant_steps,
            )?;
            check_out(&out, "faults")?;
            let progress = |what: &str| eprintln!("running {what}");
            let rows = fault_table::run_faults(&scenarios, progress)?;
            write_table(&out, "faults", &fault_table::markdown(&rows), &rows)?;
        }
    }
    Ok(Outcome::Expected)
}

/// A table's scenarios, each validated (and all within `max_plant_steps` when given), run by
/// `run` on every core with a progress bar, written as NAME.md (by `md`) and NAME.json into
/// `out`.
fn run_and_write<T: serde::Serialize>(
    out: &Path,
    name: &str,
    scenarios: &[Scenario],
    max_plant_steps: Option<u64>,
    (run, md): (
        impl FnOnce(
            &[Scenario],
            usize,
            &(dyn Fn(u64) + Sync),
        ) -> Result<Vec<T>, hil_sim::scenario::ScenarioError>,
        impl FnOnce(&[T]) -> String,
    ),
) -> Result<(), Box<dyn std::error::Error>> {
    for sc in scenarios {
        sc.validate()?;
    }
    if let Some(max) = max_plant_steps {
        check_work(scenarios.iter().map(Scenario::plant_steps).sum(), max)?;
    }
    check_out(out, name)?;
    let total: u64 = scenarios
        .iter()
        .map(|s| (s.duration_s * s.control_rate_hz).round() as u64)
        .sum();
    let bar = progress_bar(total, &format!("{} runs of {name}", scenarios.len()));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows = run(scenarios, threads, &|done| bar.set_position(done))?;
    bar.finish_and_clear();
    write_table(out, name, &md(&rows), &rows)
}

/// Writes NAME.md and NAME.json (`{"rows": [...]}`) into `out`, all or nothing, and prints
/// the Markdown.
fn write_table(
    out: &Path,
    name: &str,
    md: &str,
    rows: &impl serde::Serialize,
) -> Result<(), Box<dyn std::error::Error>> {
    let staging = Staging::new(out)?;
    staging.write(&format!("{name}.md"), md)?;
    let json = serde_json::to_string_pretty(&serde_json::json!({ "rows": rows }))? + "\n";
    staging.write(&format!("{name}.json"), json)?;
    staging.commit(&[])?;
    say(&format!("{md}wrote {}", out.display()))?;
    Ok(())
}

/// Refuses more than `cap` plant steps, saying how to raise the cap.
fn check_work(steps: f64, cap: u64) -> Result<(), String> {
    if steps > cap as f64 {
        return Err(format!(
            "{steps:.3e} plant steps (duration_s + the 5 s start-up limit, x control_rate_hz x plant_steps_per_tick): over the cap of {cap:.0e}; raise it with --max-plant-steps {:.0}",
            steps.ceil()
        ));
    }
    Ok(())
}

/// One line (or block) on stdout. A reader that went away (`hil-sim run ... | head -1`) is not
/// an error: the outputs are written by then.
fn say(text: &str) -> Result<(), String> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.map_err(|e| format!("cannot write to stdout: {e}")),
    }
}

/// Longest line of an error message printed: a parser's echo of a 100 kB line is cut.
const MAX_MESSAGE_LINE: usize = 300;

/// `message` with each line over [`MAX_MESSAGE_LINE`] characters cut, saying how much.
fn shorten(message: &str) -> String {
    let lines: Vec<String> = message
        .lines()
        .map(|l| match l.char_indices().nth(MAX_MESSAGE_LINE) {
            Some((cut, _)) => {
                let more = l[cut..].chars().count();
                format!("{}... ({more} more characters)", &l[..cut])
            }
            None => l.to_string(),
        })
        .collect();
    lines.join("\n")
}

/// Checks before the run that `--out` can be written, so that a bad one fails at once rather
/// than after the whole simulation, and without creating anything: it must be a folder, or not
/// exist yet under a folder this process can write into, and hold no other command's outputs.
/// The error names the path.
fn check_out(out: &Path, command: &str) -> Result<(), String> {
    hil_sim::output::check_owner(out, command)?;
    let shown = out.display();
    if out.exists() && !out.is_dir() {
        return Err(format!("--out {shown}: exists and is not a folder"));
    }
    let absolute = std::path::absolute(out).map_err(|e| format!("--out {shown}: {e}"))?;
    let Some(existing) = absolute.ancestors().find(|a| a.exists()) else {
        return Err(format!("--out {shown}: no part of the path exists"));
    };
    if !existing.is_dir() {
        return Err(format!(
            "--out {shown}: {} is not a folder",
            existing.display()
        ));
    }
    let probe = existing.join(format!(".hil-sim-write-test-{}", std::process::id()));
    let _registered = hil_sim::interrupt::register(&probe, None);
    std::fs::write(&probe, b"")
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| {
            format!(
                "--out {shown}: cannot write into {}: {e}",
                existing.display()
            )
        })
}

/// Exit codes: 0 when the run ended as its scenario expects; 2 when it stopped for a reason
/// nothing asked for (the outputs are kept, summary.json names the cause); 1 for an input or
/// I/O error, command-line errors included.
fn main() -> ExitCode {
    if let Err(e) = hil_sim::interrupt::install() {
        eprintln!("hil-sim: error: {e}");
        return ExitCode::FAILURE;
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 1 } else { 0 });
        }
    };
    match dispatch(cli) {
        Ok(Outcome::Expected) => ExitCode::SUCCESS,
        Ok(Outcome::Unasked(why)) => {
            eprintln!("hil-sim: stopped unasked: {why}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("hil-sim: error: {}", shorten(&e.to_string()));
            ExitCode::FAILURE
        }
    }
}
