//! `hil-sim run`: its flags and the one run they ask for.

use crate::{check_out, check_work, progress_bar, say, Kind, Outcome};
use hil_sim::limits::MAX_PLANT_STEPS;
use hil_sim::metrics::Metric;
use hil_sim::nodes::DriveProfileKind;
use hil_sim::output::{write_summary_and_plots, Staging, RUN_FILES};
use hil_sim::record::Keep;
use hil_sim::report::{BusSummary, Pacing};
use hil_sim::scenario::{Expect, Flag, Scenario};
use hil_sim::transport::direct::simulate_with;
use hil_sim::transport::memory::simulate_bus_with;
use hil_sim::transport::socketcan::simulate_socket;
use hil_sim::world::plant::PlantModel;
use std::path::PathBuf;

/// One run: writes log.csv, summary.json and PNG plots into --out.
#[derive(clap::Args)]
pub struct RunArgs {
    /// paper-circle, figure-eight or line (ignored when --scenario names its own preset).
    #[arg(long, default_value = "paper-circle")]
    pub preset: String,
    /// A TOML file that sets any parameter; the flags below override it.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[arg(long, value_enum)]
    pub controller: Option<Kind>,
    /// Plant = (1 + p) x the controller's model in mass, inertia and friction; p in (-1, 10].
    #[arg(long, allow_negative_numbers = true)]
    pub perturbation: Option<f64>,
    /// Simulated seconds.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// The plant model [default: the scenario's, full].
    #[arg(long, value_enum)]
    pub plant: Option<PlantModel>,
    /// What the drives speak [default: the scenario's, native]: cia402 puts two CANopen
    /// drives on each of two buses (over SocketCAN: `--can` and `--can2`).
    #[arg(long, value_enum)]
    pub drive_profile: Option<DriveProfileKind>,
    /// Seed of the measurement noise, 0 to 2^63 - 1 (what a TOML file holds).
    #[arg(long, allow_negative_numbers = true,
          value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
    pub seed: Option<u64>,
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Refuse a run of more plant steps than this (ticks including the 5 s start-up limit,
    /// times plant_steps_per_tick).
    #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
    pub max_plant_steps: u64,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write run.mcap for Foxglove: the poses and frame tree, every log.csv signal,
    /// every CAN frame decoded on its message's channel, the events.
    #[arg(long)]
    pub mcap: bool,
    #[arg(long, value_enum, default_value_t = Transport::InProcess)]
    pub transport: Transport,
    /// Run against a controller node on this SocketCAN interface (vcan0, can0: the board
    /// or firmware-host) instead of in-process.
    #[arg(long)]
    pub can: Option<String>,
    /// With `--drive-profile cia402` and `--can`: FDCAN2's interface (the drives FR and RR;
    /// `--can` is FDCAN1's: FL, RL, the pose sensor and the host).
    #[arg(long, requires = "can")]
    pub can2: Option<String>,
    #[arg(long, value_enum, default_value_t = Pacing::Lockstep)]
    pub clock: Pacing,
    /// Follow the route of this waypoint file (TOML or CSV, as `hil-sim/routes/` has them),
    /// planned within the node's limits, instead of the preset's path: from its first knot
    /// (unless --scenario sets the start), for its duration and, ending at a goal, 10 s
    /// more to arrive and hold it. On the bus its host uploads it to the node and streams
    /// it; `--transport direct` drives the node's cursor without a bus.
    #[arg(long)]
    pub route: Option<PathBuf>,
    /// Who uploads and starts `--route`: `hil-sim` (its simulated host, as `ssmr-param
    /// route` would), or `external`, another client on the bus (python canopen in the VM
    /// suite): the host then neither uploads nor starts it, and the run waits up to 120 s
    /// for the start.
    #[arg(long, value_enum, default_value_t = RouteClient::HilSim, requires = "route")]
    pub route_client: RouteClient,
}

/// How the run reaches the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// The firmware application, the emulated drives, pose sensor and host on an in-memory CAN
    /// bus, in lockstep.
    InProcess,
    /// controller-core alone, fed the true state plus noise, without a bus.
    Direct,
}

/// Who uploads and starts a route.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RouteClient {
    /// The simulated host.
    HilSim,
    /// Another client on the bus.
    External,
}

/// `hil-sim run`: the scenario from the file and flags, checked as one, run on the transport
/// asked for, its outputs staged and committed together.
pub fn run(args: RunArgs) -> Result<Outcome, Box<dyn std::error::Error>> {
    let sc = scenario_of(&args)?;
    check_work(sc.plant_steps(), args.max_plant_steps)?;
    let ifaces = interfaces(&args, &sc)?;
    let out = &args.out;
    check_out(out, "run")?;
    let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
    let title = format!("{} p={}", sc.controller.name(), sc.perturbation);
    let bar = progress_bar(ticks, &title);
    let progress = |k: u64| {
        if k.is_multiple_of(1000) {
            bar.set_position(k);
        }
    };
    let d = sc.vehicle.d as f64;
    let staging = Staging::new(out)?;
    let keep = Keep {
        all_in_memory: false,
        dir: Some(staging.dir().to_path_buf()),
        plots: !args.no_plots,
        mcap: args.mcap,
    };
    let (summary, diverged, unsettled, mut outcome) = if args.transport == Transport::Direct {
        let run = simulate_with(&sc, &keep, progress)?;
        let plots = keep.plots.then_some((title.as_str(), &run.plots));
        let json = write_summary_and_plots(&staging, &run.summary, plots, None, d)?;
        let outcome = match run.summary.step_errors {
            0 => Outcome::Expected,
            n => Outcome::Unasked(format!(
                "the controller refused {n} of {ticks} steps (zero torque)"
            )),
        };
        let unsettled = never_settled(&run.summary);
        (json, run.summary.diverged, unsettled, outcome)
    } else {
        let run = if ifaces.is_empty() {
            simulate_bus_with(&sc, args.clock, &keep, progress)?
        } else {
            simulate_socket(&sc, &ifaces, args.clock, &keep, progress)?
        };
        let summary = BusSummary {
            tracking: &run.summary,
            bus: &run.report,
        };
        let plots = keep.plots.then_some((title.as_str(), &run.plots));
        let json = write_summary_and_plots(&staging, &summary, plots, run.report.stop.as_ref(), d)?;
        let outcome = unasked(&run.report).map_or(Outcome::Expected, Outcome::Unasked);
        let unsettled = never_settled(&run.summary);
        (json, run.summary.diverged.clone(), unsettled, outcome)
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
    Ok(outcome)
}

/// The flags that set a scenario key, each with the key it sets and its value as typed.
fn flags(args: &RunArgs) -> Vec<Flag> {
    let name = |s: &str| toml::Value::String(s.into());
    [
        (
            "controller",
            "--controller",
            args.controller.as_ref().map(|Kind(c)| name(c.name())),
        ),
        (
            "perturbation",
            "--perturbation",
            args.perturbation.map(as_typed),
        ),
        ("duration_s", "--duration", args.duration.map(as_typed)),
        ("plant.model", "--plant", args.plant.map(|p| name(p.name()))),
        (
            "drive_profile",
            "--drive-profile",
            args.drive_profile
                .and_then(|p| toml::Value::try_from(p).ok()),
        ),
        (
            "seed",
            "--seed",
            args.seed.map(|s| toml::Value::Integer(s as i64)),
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
    .collect()
}

/// The scenario of the file and flags, following `--route` when it is given (its own keys
/// checked with the rest before anything is written).
fn scenario_of(args: &RunArgs) -> Result<Scenario, Box<dyn std::error::Error>> {
    let file = args.scenario.as_deref();
    let mut sc = Scenario::from_file_and_flags(file, &flags(args), &args.preset)?;
    if let Some(route) = &args.route {
        let mut planned = hil_sim::route::PlannedRoute::read(route, &sc.route_limits()?)?;
        planned.external = args.route_client == RouteClient::External;
        eprintln!(
            "route {}: {} segments, {}",
            planned.file,
            planned.segments.len(),
            planned.summary
        );
        sc.follow(planned, file.is_none());
        if let Some(d) = args.duration {
            sc.duration_s = d;
        }
        sc.validate()?;
    }
    Ok(sc)
}

/// The interfaces of `--can` and `--can2` (none in-process), once the transport is known to
/// carry out the run: refused with the reason when it cannot.
fn interfaces<'a>(
    args: &'a RunArgs,
    sc: &Scenario,
) -> Result<Vec<&'a str>, Box<dyn std::error::Error>> {
    if args.can.is_some() && args.transport == Transport::Direct {
        return Err("--can needs the bus: drop --transport direct".into());
    }
    if args.clock == Pacing::Realtime && args.transport == Transport::Direct {
        return Err("--transport direct cannot carry out --clock realtime: it has no bus whose periods keep a wall-clock deadline, and runs as fast as it computes; drop one of the two".into());
    }
    for (flag, iface) in [("--can", &args.can), ("--can2", &args.can2)] {
        if let Some(iface) = iface {
            firmware_linux::socket::check_name(iface).map_err(|e| format!("{flag} {e}"))?;
        }
    }
    let ifaces: Vec<&str> = args
        .can
        .iter()
        .chain(&args.can2)
        .map(String::as_str)
        .collect();
    if !ifaces.is_empty() {
        hil_sim::transport::socketcan::check_ifaces(sc.drive_profile, &ifaces)?;
    }
    Ok(ifaces)
}

/// How a bus run ended otherwise than its scenario expected, when it did.
fn unasked(report: &hil_sim::report::BusReport) -> Option<String> {
    let stop = report.unasked_stop.as_ref()?;
    let cause = stop.cause.map_or(String::new(), |c| format!(", {c:?}"));
    let state = stop.state.name();
    let events = "summary.json has the events";
    Some(match report.expected {
        Expect::Arrive => format!(
            "the run was to arrive at its goal and ended in {state}{cause}; {events}"
        ),
        Expect::UnderrunStop => format!(
            "the run was to end in its route's underrun stop and ended in {state}{cause}; {events}"
        ),
        Expect::DeadmanStop => format!(
            "the run was to end in velocity mode's deadman stop and ended in {state}{cause}; {events}"
        ),
        Expect::Auto | Expect::Track => format!(
            "the controller stopped ({state}{cause}) with no fault injected and no emergency stop on the bus; {events}"
        ),
    })
}

/// Why a run's settling time is null, when it never settled.
fn never_settled(s: &hil_sim::metrics::Summary) -> Option<String> {
    match s.settling_time_s {
        Some(_) => None,
        None => s.null_reasons.get(Metric::SettlingTime.key()).cloned(),
    }
}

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
