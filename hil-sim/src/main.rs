//! `hil-sim`: closed-loop runs of the 4WD SSMR controller against a simulated robot.

use clap::{Parser, Subcommand};
use controller_core::ControllerKind;
use hil_sim::fault_table;
use hil_sim::limits::{check_count, MAX_JOBS, MAX_PLANT_STEPS, MAX_REPEAT, MAX_SERVE_S};
use hil_sim::nodes::DriveProfileKind;
use hil_sim::output::{write_summary_and_plots, Staging, RUN_FILES};
use hil_sim::record::Keep;
use hil_sim::report::{BusSummary, Pacing};
use hil_sim::scenario::{Expect, Flag, Scenario};
use hil_sim::table::{markdown, run_table, table_scenarios};
use hil_sim::transport::direct::simulate_with;
use hil_sim::transport::memory::simulate_bus_with;
use hil_sim::transport::socketcan::simulate_socket;
use hil_sim::world::plant::PlantModel;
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
    Run {
        /// paper-circle, figure-eight or line (ignored when --scenario names its own preset).
        #[arg(long, default_value = "paper-circle")]
        preset: String,
        /// A TOML file that sets any parameter; the flags below override it.
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, value_enum)]
        controller: Option<Kind>,
        /// Plant = (1 + p) x the controller's model in mass, inertia and friction; p in (-1, 10].
        #[arg(long, allow_negative_numbers = true)]
        perturbation: Option<f64>,
        /// Simulated seconds.
        #[arg(long, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// The plant model [default: the scenario's, full].
        #[arg(long, value_enum)]
        plant: Option<PlantModel>,
        /// What the drives speak [default: the scenario's, native]: cia402 puts two CANopen
        /// drives on each of two buses (over SocketCAN: `--can` and `--can2`).
        #[arg(long, value_enum)]
        drive_profile: Option<DriveProfileKind>,
        /// Seed of the measurement noise, 0 to 2^63 - 1 (what a TOML file holds).
        #[arg(long, allow_negative_numbers = true,
              value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
        seed: Option<u64>,
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Refuse a run of more plant steps than this (ticks including the 5 s start-up limit,
        /// times plant_steps_per_tick).
        #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
        max_plant_steps: u64,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
        /// Also write run.mcap for Foxglove: the poses and frame tree, every log.csv signal,
        /// every CAN frame decoded on its message's channel, the events.
        #[arg(long)]
        mcap: bool,
        #[arg(long, value_enum, default_value_t = Transport::InProcess)]
        transport: Transport,
        /// Run against a controller node on this SocketCAN interface (vcan0, can0: the board
        /// or firmware-host) instead of in-process.
        #[arg(long)]
        can: Option<String>,
        /// With `--drive-profile cia402` and `--can`: FDCAN2's interface (the drives FR and RR;
        /// `--can` is FDCAN1's: FL, RL, the pose sensor and the host).
        #[arg(long, requires = "can")]
        can2: Option<String>,
        #[arg(long, value_enum, default_value_t = Pacing::Lockstep)]
        clock: Pacing,
        /// Follow the route of this waypoint file (TOML or CSV, as `hil-sim/routes/` has them),
        /// planned within the node's limits, instead of the preset's path: from its first knot
        /// (unless --scenario sets the start), for its duration and, ending at a goal, 10 s
        /// more to arrive and hold it. On the bus its host uploads it to the node and streams
        /// it; `--transport direct` drives the node's cursor without a bus.
        #[arg(long)]
        route: Option<PathBuf>,
        /// Who uploads and starts `--route`: `hil-sim` (its simulated host, as `ssmr-param
        /// route` would), or `external`, another client on the bus (python canopen in the VM
        /// suite): the host then neither uploads nor starts it, and the run waits up to 120 s
        /// for the start.
        #[arg(long, value_enum, default_value_t = RouteClient::HilSim, requires = "route")]
        route_client: RouteClient,
    },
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
    Sweep {
        #[command(subcommand)]
        merge: Option<SweepCommand>,
        /// The spec (TOML): base scenario, controllers, samples, seed and the sampled keys.
        #[arg(long, required = true)]
        spec: Option<PathBuf>,
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Worker threads, 1 to 256 [default: every core].
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only the runs whose index is I modulo N (`--shard $SLURM_ARRAY_TASK_ID/N`).
        #[arg(long)]
        shard: Option<hil_sim::sweep::Shard>,
        /// Refuse a run of more plant steps than this (the run is a row with that cause).
        #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
        max_plant_steps: u64,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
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

#[derive(Subcommand)]
enum SweepCommand {
    /// Joins shards' folders into one sweep (the same runs.csv as an unsharded run).
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
}

/// How the run reaches the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Transport {
    /// The firmware application, the emulated drives, pose sensor and host on an in-memory CAN
    /// bus, in lockstep.
    InProcess,
    /// controller-core alone, fed the true state plus noise, without a bus.
    Direct,
}

/// Who uploads and starts a route.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum RouteClient {
    /// The simulated host.
    HilSim,
    /// Another client on the bus.
    External,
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

fn run(cli: Cli) -> Result<Outcome, Box<dyn std::error::Error>> {
    let mut outcome = Outcome::Expected;
    match cli.command {
        Command::Run {
            preset,
            scenario,
            controller,
            perturbation,
            duration,
            plant,
            drive_profile,
            seed,
            out,
            max_plant_steps,
            no_plots,
            mcap,
            transport,
            can,
            can2,
            clock,
            route,
            route_client,
        } => {
            let flags: Vec<Flag> = [
                (
                    "controller",
                    "--controller",
                    controller.map(|Kind(c)| toml::Value::String(c.name().into())),
                ),
                ("perturbation", "--perturbation", perturbation.map(as_typed)),
                ("duration_s", "--duration", duration.map(as_typed)),
                (
                    "plant.model",
                    "--plant",
                    plant.map(|p| toml::Value::String(p.name().into())),
                ),
                (
                    "drive_profile",
                    "--drive-profile",
                    drive_profile.and_then(|p| toml::Value::try_from(p).ok()),
                ),
                (
                    "seed",
                    "--seed",
                    seed.map(|s| toml::Value::Integer(s as i64)),
                ),
            ]
            .into_iter()
            .filter_map(|(key, flag, value)| {
                Some(Flag {
                    key,
                    flag,
                    value: value?,
                })
            })
            .collect();
            let mut sc = Scenario::from_file_and_flags(scenario.as_deref(), &flags, &preset)?;
            if let Some(file) = &route {
                let mut planned = hil_sim::route::PlannedRoute::read(file, &sc.route_limits()?)?;
                planned.external = route_client == RouteClient::External;
                eprintln!(
                    "route {}: {} segments, {}",
                    planned.file,
                    planned.segments.len(),
                    planned.summary
                );
                sc.follow(planned, scenario.is_none());
                if let Some(d) = duration {
                    sc.duration_s = d;
                }
            }
            if route.is_some() {
                // the route's own keys, checked with the rest before anything is written
                sc.validate()?;
            }
            check_work(sc.plant_steps(), max_plant_steps)?;
            if can.is_some() && transport == Transport::Direct {
                return Err("--can needs the bus: drop --transport direct".into());
            }
            if clock == Pacing::Realtime && transport == Transport::Direct {
                return Err("--transport direct cannot carry out --clock realtime: it has no bus whose periods keep a wall-clock deadline, and runs as fast as it computes; drop one of the two".into());
            }
            for (flag, iface) in [("--can", &can), ("--can2", &can2)] {
                if let Some(iface) = iface {
                    firmware_linux::socket::check_name(iface).map_err(|e| format!("{flag} {e}"))?;
                }
            }
            let ifaces: Vec<&str> = can.iter().chain(&can2).map(String::as_str).collect();
            if !ifaces.is_empty() {
                hil_sim::transport::socketcan::check_ifaces(sc.drive_profile, &ifaces)?;
            }
            check_out(&out, "run")?;
            let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
            let title = format!("{} p={}", sc.controller.name(), sc.perturbation);
            let bar = progress_bar(ticks, &title);
            let progress = |k: u64| {
                if k.is_multiple_of(1000) {
                    bar.set_position(k);
                }
            };
            let d = sc.vehicle.d as f64;
            let staging = Staging::new(&out)?;
            let keep = Keep {
                all_in_memory: false,
                dir: Some(staging.dir().to_path_buf()),
                plots: !no_plots,
                mcap,
            };
            let (summary, diverged, unsettled) = if transport == Transport::Direct {
                let run = simulate_with(&sc, &keep, progress)?;
                let plots = keep.plots.then_some((title.as_str(), &run.plots));
                let json = write_summary_and_plots(&staging, &run.summary, plots, None, d)?;
                if run.summary.step_errors > 0 {
                    outcome = Outcome::Unasked(format!(
                        "the controller refused {} of {ticks} steps (zero torque)",
                        run.summary.step_errors,
                    ));
                }
                let unsettled = never_settled(&run.summary);
                (json, run.summary.diverged, unsettled)
            } else {
                let run = if ifaces.is_empty() {
                    simulate_bus_with(&sc, clock, &keep, progress)?
                } else {
                    simulate_socket(&sc, &ifaces, clock, &keep, progress)?
                };
                let summary = BusSummary {
                    tracking: &run.summary,
                    bus: &run.report,
                };
                let plots = keep.plots.then_some((title.as_str(), &run.plots));
                let json = write_summary_and_plots(
                    &staging,
                    &summary,
                    plots,
                    run.report.stop.as_ref(),
                    d,
                )?;
                if let Some(stop) = &run.report.unasked_stop {
                    let cause = stop.cause.map_or(String::new(), |c| format!(", {c:?}"));
                    let state = stop.state.name();
                    outcome = Outcome::Unasked(match run.report.expected {
                        Expect::Arrive => format!(
                            "the run was to arrive at its goal and ended in {state}{cause}; summary.json has the events"
                        ),
                        Expect::UnderrunStop => format!(
                            "the run was to end in its route's underrun stop and ended in {state}{cause}; summary.json has the events"
                        ),
                        Expect::DeadmanStop => format!(
                            "the run was to end in velocity mode's deadman stop and ended in {state}{cause}; summary.json has the events"
                        ),
                        Expect::Auto | Expect::Track => format!(
                            "the controller stopped ({state}{cause}) with no fault injected and no emergency stop on the bus; summary.json has the events"
                        ),
                    });
                }
                let unsettled = never_settled(&run.summary);
                (json, run.summary.diverged.clone(), unsettled)
            };
            bar.finish_and_clear();
            staging.write("scenario.toml", toml::to_string(&sc)?)?;
            staging.commit(&RUN_FILES)?;
            if let Some(d) = diverged {
                let at = d
                    .t_s
                    .map_or("before tracking".into(), |t| format!("at t = {t:.3} s"));
                outcome = Outcome::Unasked(format!(
                    "the plant diverged {at}: {}; the log up to there is in {}",
                    d.what,
                    out.display()
                ));
            }
            say(&format!("{summary}wrote {}", out.display()))?;
            if let Some(why) = unsettled {
                eprintln!("hil-sim: note: settling_time_s is null: {why}");
            }
        }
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
        Command::Sweep {
            merge:
                Some(SweepCommand::Merge {
                    dirs,
                    out,
                    no_plots,
                }),
            ..
        } => {
            check_out(&out, "sweep")?;
            let dirs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
            let (info, rows) = hil_sim::sweep::merge(&dirs, &out)?;
            write_sweep(&out, &info, &rows, !no_plots)?;
        }
        Command::Sweep {
            merge: None,
            spec,
            out,
            jobs,
            shard,
            max_plant_steps,
            no_plots,
        } => {
            let spec = spec.ok_or("--spec FILE is required")?;
            let plan = hil_sim::sweep::spec::Plan::read(&spec)?;
            check_out(&out, "sweep")?;
            let indices = hil_sim::sweep::indices(&plan, shard);
            if let (Some(s), true) = (shard, indices.is_empty()) {
                // an empty selection is an error, not an empty runs.csv
                return Err(format!(
                    "--shard {}/{} selects none of the spec's {} runs (shard I takes runs I, I + N, ...): use at most {} shards",
                    s.index,
                    s.count,
                    plan.runs(),
                    plan.runs()
                )
                .into());
            }
            let jobs = match jobs {
                Some(0) => return Err("--jobs 0: at least one worker thread".into()),
                Some(n) => {
                    check_count("--jobs", n as u64, MAX_JOBS as u64)?;
                    n
                }
                None => std::thread::available_parallelism().map_or(1, |n| n.get()),
            };
            let what = match shard {
                Some(s) => format!("shard {}/{} of {} runs", s.index, s.count, plan.runs()),
                None => format!("{} runs", plan.runs()),
            };
            let bar = progress_bar(indices.len() as u64, &what);
            let rows =
                hil_sim::sweep::run_all(&plan, &indices, jobs, max_plant_steps, &|| bar.inc(1))?;
            bar.finish_and_clear();
            let info = hil_sim::sweep::SweepInfo {
                spec: plan.text.clone(),
                shard,
                runs_total: plan.runs(),
                runs_here: rows.len() as u64,
                keys: plan.spec.vary.iter().map(|v| v.key.clone()).collect(),
                options: hil_sim::sweep::RunOptions { max_plant_steps },
            };
            write_sweep(&out, &info, &rows, !no_plots)?;
        }
        Command::Bench { repeat } => {
            if repeat == 0 {
                return Err("--repeat 0: at least one run".into());
            }
            check_count("--repeat", repeat.into(), MAX_REPEAT.into())?;
            say(&bench(repeat)?)?;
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
    Ok(outcome)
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

/// Writes a sweep's folder, all or nothing, and prints its summary.
fn write_sweep(
    out: &Path,
    info: &hil_sim::sweep::SweepInfo,
    rows: &[hil_sim::sweep::runs::RunRow],
    plots: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let staging = Staging::new(out)?;
    let md = hil_sim::sweep::write(&staging, info, rows, plots)?;
    staging.commit(&hil_sim::sweep::SWEEP_FILES)?;
    let failed = rows.iter().filter(|r| !r.status.ran_to_the_end()).count();
    say(&format!(
        "{md}{failed} of {} runs did not run to their end (runs.csv has each cause)\nwrote {}",
        rows.len(),
        out.display()
    ))?;
    Ok(())
}

/// The benchmark's three modes of the main job, median simulated seconds per wall second,
/// each against its target (issue 15: 200x with full logs, 500x in sweep mode).
fn bench(repeat: u32) -> Result<String, Box<dyn std::error::Error>> {
    let mut sc = Scenario::preset("paper-circle")?;
    sc.perturbation = 0.875;
    let simulated = sc.duration_s;
    type Run<'a> = &'a dyn Fn(&Keep) -> Result<(), hil_sim::scenario::ScenarioError>;
    let bus = |k: &Keep| simulate_bus_with(&sc, Pacing::Lockstep, k, |_| {}).map(|_| ());
    let direct = |k: &Keep| simulate_with(&sc, k, |_| {}).map(|_| ());
    let modes: [(&str, bool, Run, f64); 3] = [
        (
            "in-process, full logs (log.csv, bus.log)",
            true,
            &bus,
            200.0,
        ),
        ("in-process, summary only (sweep mode)", false, &bus, 500.0),
        ("direct, summary only (sweep mode)", false, &direct, 500.0),
    ];
    let mut text = format!(
        "main job: paper-circle, vfo-pid-smc, p = 0.875, {simulated} s simulated; median of {repeat}, one thread, on {}\n",
        machine()
    );
    for (name, logs, run, target) in modes {
        let mut walls = vec![];
        for k in 0..repeat {
            // each run logs into a new empty folder, removed after its timing: what is timed
            // is the run, not the removal of an earlier run's 31 MB
            let dir = logs.then(|| bench_dir(k)).transpose()?;
            let keep = Keep {
                dir: dir.as_ref().map(|d| d.path().to_path_buf()),
                ..Keep::default()
            };
            let t0 = std::time::Instant::now();
            run(&keep)?;
            walls.push(t0.elapsed().as_secs_f64());
            drop(dir);
        }
        walls.sort_by(f64::total_cmp);
        let wall = walls[walls.len() / 2];
        let ratio = simulated / wall;
        // the spread says how much of the margin this machine's hour takes
        let (slowest, fastest) = (simulated / walls[walls.len() - 1], simulated / walls[0]);
        let met = if ratio >= target { "met" } else { "NOT met" };
        text += &format!(
            "{name}: {wall:.3} s wall, {ratio:.0}x real time, {slowest:.0}-{fastest:.0}x over the {repeat} runs (target {target}x: {met})\n"
        );
    }
    Ok(text.trim_end().to_string())
}

/// The CPU the benchmark ran on and the cores it saw, as /proc/cpuinfo names it: ratios
/// from two machines (or two hours of one shared machine) differ by up to half.
fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "an unnamed CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cpu}, {cores} cores")
}

/// A new empty folder for the log files of the benchmark's `k`-th run, removed when dropped.
fn bench_dir(k: u32) -> Result<hil_sim::interrupt::TempFolder, String> {
    let dir = std::env::temp_dir().join(format!("hil-sim-bench-{}-{k}", std::process::id()));
    hil_sim::interrupt::TempFolder::new(dir)
}

/// Why a run's settling time is null, when it never settled.
fn never_settled(s: &hil_sim::metrics::Summary) -> Option<String> {
    match s.settling_time_s {
        Some(_) => None,
        None => s.null_reasons.get("settling_time_s").cloned(),
    }
}

/// Refuses more than `cap` plant steps, saying how to raise the cap.
/// A number flag's value as a file would hold what was typed: a whole number as an integer
/// (`--perturbation 12` is refused as `perturbation = 12`, not 12.0), else its float.
fn as_typed(x: f64) -> toml::Value {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53: every integer below is an f64
    if x.fract() == 0.0 && x.abs() < EXACT {
        toml::Value::Integer(x as i64)
    } else {
        toml::Value::Float(x)
    }
}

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
    match run(cli) {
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
