//! ssmr-param: the controller node's parameters by name over SocketCAN, for the robot's
//! computer. Lists, gets, sets, saves and restores them through the node's SDO server; prints
//! units and ranges, and a refusal as its abort text with the offending value.
//!
//! `ssmr-param --can can0 list`, `get tuning.smc.rho_v`, `set tuning.smc.rho_v 0.8`, `save`,
//! `restore`, `info`, `read-set FILE`, `write-set FILE`, `route FILE` (a waypoint file planned,
//! uploaded and committed), `drive [V W]` (velocity mode's set-points, from the arguments or
//! stdin); `ssmr-param eds`, `route FILE --dry-run` and `drive V W --dry-run` need no bus.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use firmware::od;
use firmware::params::{self, Param, Ty, TABLE};
use firmware_host::sdo_client::{SdoClient, SdoFail};

/// The controller node's parameters over SocketCAN.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// CAN interface of the node's FDCAN1 (where the host is), e.g. can0 or vcan0.
    #[arg(long, default_value = "can0")]
    can: String,
    /// The node's CANopen node ID.
    #[arg(long, default_value_t = 5)]
    node: u8,
    /// Seconds to wait for each answer.
    #[arg(long, default_value_t = 1.0)]
    timeout: f64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The node's identity, software version, where its parameters came from and its state.
    Info,
    /// Every parameter: its value on the node, unit, range and when it may be written.
    List,
    /// One parameter's value.
    Get { key: String },
    /// Writes one parameter (taken at the node's next start of tracking; `save` keeps it).
    Set { key: String, value: String },
    /// Stores the node's parameters in its flash (0x1010): kept across restarts.
    Save,
    /// Restores the compiled-in defaults (0x1011), now and at the next boot.
    Restore,
    /// Reads the whole set (the 0x2100 record) into a file.
    ReadSet { file: std::path::PathBuf },
    /// Writes a whole set from a file (as `read-set` wrote it), checked by the node as one.
    WriteSet { file: std::path::PathBuf },
    /// Prints the node's EDS file (CiA 306), from its parameter table.
    Eds,
    /// Plans the route of a waypoint file (TOML or CSV) within the node's compiled-in limits
    /// (the node checks each segment against its own), prints its duration and peaks, and
    /// uploads it (0x2300-0x2302) and commits it, to be driven with MissionCommand
    /// Select(Route) then Start. A route longer than the node's 256 segments streams: the
    /// rest follows as the robot drives, as the node makes room.
    Route {
        file: std::path::PathBuf,
        /// Plan and check it only, as the node would: no bus.
        #[arg(long)]
        dry_run: bool,
        /// Also writes the planned segments to this CSV file, one a line: index, duration_s,
        /// then each knot's x, y, x', y', x'', y'' (start, then end), for a client of one's
        /// own to pack (the record's layout: firmware/README.md, "Routes").
        #[arg(long)]
        segments: Option<std::path::PathBuf>,
        /// Also writes a plot of the route (its path, and its speed and yaw rate against time)
        /// to this PNG file.
        #[arg(long)]
        plot: Option<std::path::PathBuf>,
    },
    /// Velocity mode: sends set-points (VelocityCommand, 0x051) at `--rate`. With V and W,
    /// that one for `--seconds`; without, one per stdin line "V W", repeated at the rate until
    /// the next, and none once a line is older than the node's deadman (so a host that stops
    /// typing stops the robot as a silent one would). A set-point beyond the node's command
    /// limits is refused with its bound and not sent. At the end it sends no more: the node's
    /// deadman brakes the robot to a stop (`--stop`: it asks for the stop at once).
    Drive {
        /// Speed, m/s (+ forward).
        #[arg(allow_negative_numbers = true)]
        v_mps: Option<f32>,
        /// Yaw rate, rad/s (+ counter-clockwise).
        #[arg(allow_negative_numbers = true)]
        w_radps: Option<f32>,
        /// How long V and W are sent, s.
        #[arg(long, default_value_t = 1.0)]
        seconds: f64,
        /// Set-points a second, 10-50.
        #[arg(long, default_value_t = 20.0)]
        rate: f64,
        /// Selects velocity mode and starts it first (the node in Ready).
        #[arg(long)]
        start: bool,
        /// Sends MissionCommand Stop at the end instead of leaving the stop to the deadman.
        #[arg(long)]
        stop: bool,
        /// Prints the frames as `cansend` arguments, one a line: no bus.
        #[arg(long)]
        dry_run: bool,
    },
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ssmr-param: {e}");
            ExitCode::FAILURE
        }
    }
}

fn client(args: &Args) -> Result<SdoClient, String> {
    if !(args.timeout > 0.0 && args.timeout <= 60.0) {
        return Err(format!("--timeout {} s must be in (0, 60]", args.timeout));
    }
    firmware_linux::socket::check_name(&args.can).map_err(|e| format!("--can {e}"))?;
    let socket = firmware_linux::socket::open(&args.can)?;
    Ok(SdoClient::new(
        socket,
        args.node,
        Duration::from_secs_f64(args.timeout),
    ))
}

fn key(name: &str) -> Result<&'static Param, String> {
    params::param(name).ok_or_else(|| {
        let near: Vec<&str> = TABLE
            .iter()
            .map(|p| p.key)
            .filter(|k| k.contains(name.rsplit('.').next().unwrap_or(name)))
            .take(5)
            .collect();
        format!(
            "{name}: no such parameter (`ssmr-param list` shows them all){}",
            if near.is_empty() {
                String::new()
            } else {
                format!("; did you mean {}?", near.join(", "))
            }
        )
    })
}

/// A value as the table shows it: its number, its choice's name, its unit.
fn shown(p: &Param, x: f32) -> String {
    let choice = p
        .choices
        .get(x as usize)
        .filter(|_| p.ty != Ty::Real32)
        .map_or(String::new(), |c| format!(" ({c})"));
    let unit = if p.unit == "-" {
        String::new()
    } else {
        format!(" {}", p.unit)
    };
    format!("{x}{unit}{choice}")
}

fn parse(p: &Param, text: &str) -> Result<f32, String> {
    if let Some(k) = p.choices.iter().position(|c| *c == text) {
        return Ok(k as f32);
    }
    text.parse::<f32>().map_err(|_| {
        let choices = if p.choices.is_empty() {
            String::new()
        } else {
            format!(" or one of {}", p.choices.join(", "))
        };
        format!("{} = {text}: not a number{choices}", p.key)
    })
}

fn read(c: &SdoClient, p: &Param) -> Result<f32, String> {
    let bytes = c
        .upload(p.index, p.sub)
        .map_err(|e| format!("{}: {e}", p.key))?;
    p.ty.decode(&bytes)
        .ok_or_else(|| format!("{}: {} bytes, not a {:?}", p.key, bytes.len(), p.ty))
}

fn run(args: &Args) -> Result<(), String> {
    match &args.command {
        Command::Eds => {
            print!("{}", firmware_host::eds::eds());
            Ok(())
        }
        Command::Info => {
            let c = client(args)?;
            let text = |i| {
                c.upload(i, 0)
                    .map(|b| String::from_utf8_lossy(&b).into_owned())
                    .map_err(|e| format!("{i:#06x}: {e}"))
            };
            let word = |i, s| {
                c.upload(i, s)
                    .map_err(|e| format!("{i:#06x}:{s}: {e}"))
                    .map(|b| b.iter().rev().fold(0u32, |a, x| a << 8 | u32::from(*x)))
            };
            println!("name     {}", text(0x1008)?);
            println!("hardware {}", text(0x1009)?);
            println!("software {}", text(0x100A)?);
            println!(
                "product  {:#010x}, revision {:#010x}",
                word(0x1018, 2)?,
                word(0x1018, 3)?
            );
            let source = match word(od::SET_STATUS, 1)? {
                0 => "compiled-in defaults (nothing stored)",
                1 => "the stored set",
                2 => "compiled-in defaults: the store cannot be read",
                3 => "compiled-in defaults: the stored set is corrupt",
                4 => "compiled-in defaults: the stored set is of another build",
                5 => "compiled-in defaults: a stored value is refused",
                _ => "?",
            };
            println!("booted   with {source}");
            println!(
                "pending  {}",
                if word(od::SET_STATUS, 2)? == 1 {
                    "a written set, taken at the next start of tracking"
                } else {
                    "none"
                }
            );
            println!(
                "state    {}, stop cause {}, SDO aborts {}",
                word(od::STATUS, 1)?,
                word(od::STATUS, 2)?,
                word(od::STATUS, 10)?
            );
            Ok(())
        }
        Command::List => {
            let c = client(args)?;
            for p in TABLE {
                let x = read(&c, p)?;
                let when = match p.access {
                    params::Access::Moving => "any time",
                    params::Access::Still => "still",
                    params::Access::Boot => "still, at boot",
                    params::Access::ReadOnly => "read-only",
                };
                println!("{:<40} {:>14}  {} [{when}]", p.key, shown(p, x), p.range);
            }
            Ok(())
        }
        Command::Get { key: k } => {
            let p = key(k)?;
            let c = client(args)?;
            println!(
                "{} = {}  ({}; {})",
                p.key,
                shown(p, read(&c, p)?),
                p.range,
                p.why
            );
            Ok(())
        }
        Command::Set { key: k, value } => {
            let p = key(k)?;
            let x = parse(p, value)?;
            let c = client(args)?;
            let bytes = p.ty.encode(x);
            match c.download(
                p.index,
                p.sub,
                bytes.get(..usize::from(p.ty.size())).unwrap_or(&[]),
            ) {
                Ok(()) => {
                    println!(
                        "{} = {} (taken at the next start of tracking; `ssmr-param save` keeps it)",
                        p.key,
                        shown(p, x)
                    );
                    Ok(())
                }
                Err(SdoFail::Abort(a)) => Err(format!(
                    "{} = {}: refused, {a}; it must be {} ({}), written {}",
                    p.key,
                    shown(p, x),
                    p.range,
                    p.why,
                    match p.access {
                        params::Access::Moving => "at any time",
                        params::Access::ReadOnly => "never",
                        _ => "only while the robot does not move",
                    }
                )),
                Err(e) => Err(format!("{}: {e}", p.key)),
            }
        }
        Command::Save | Command::Restore => {
            let (index, word, what) = match args.command {
                Command::Save => (od::STORE, od::SAVE, "saved"),
                _ => (
                    od::RESTORE,
                    od::LOAD,
                    "restored to the compiled-in defaults",
                ),
            };
            let c = client(args)?;
            c.download(index, 1, &word.to_le_bytes())
                .map_err(|e| format!("{index:#06x}: {e}"))?;
            println!("parameters {what}");
            Ok(())
        }
        Command::ReadSet { file } => {
            let c = client(args)?;
            let bytes = c.upload(od::SET, 0).map_err(|e| format!("0x2100: {e}"))?;
            std::fs::write(file, &bytes).map_err(|e| format!("{}: {e}", file.display()))?;
            println!("{} bytes to {}", bytes.len(), file.display());
            Ok(())
        }
        Command::Route {
            file,
            dry_run,
            segments,
            plot,
        } => route(args, file, *dry_run, (segments.as_deref(), plot.as_deref())),
        Command::Drive {
            v_mps,
            w_radps,
            seconds,
            rate,
            start,
            stop,
            dry_run,
        } => drive(
            args,
            (*v_mps, *w_radps),
            (*seconds, *rate),
            (*start, *stop, *dry_run),
        ),
        Command::WriteSet { file } => {
            let bytes = std::fs::read(file).map_err(|e| format!("{}: {e}", file.display()))?;
            let c = client(args)?;
            c.download(od::SET, 0, &bytes)
                .map_err(|e| format!("{}: the node refused the set, {e}", file.display()))?;
            println!("{} bytes written as the whole set", bytes.len());
            Ok(())
        }
    }
}

/// `ssmr-param route FILE [--dry-run]`.
fn route(
    args: &Args,
    file: &std::path::Path,
    dry_run: bool,
    (segments, plot): (Option<&std::path::Path>, Option<&std::path::Path>),
) -> Result<(), String> {
    use firmware::stream::{self, Milestone, StreamError, Streamer};
    let waypoints = route_planner::RouteFile::read(file, route_planner::Options::default())
        .map_err(|e| e.to_string())?;
    let limits =
        controller_core::route::RouteLimits::within(&params::NodeParams::DEFAULT.command_limits());
    let plan =
        route_planner::plan(&waypoints, &limits).map_err(|e| format!("{}: {e}", file.display()))?;
    println!(
        "{}: {} segments, {}",
        file.display(),
        plan.segments.len(),
        plan.summary
    );
    if let Some(out) = segments {
        let mut csv =
            String::from("index,duration_s,x0,y0,vx0,vy0,ax0,ay0,x1,y1,vx1,vy1,ax1,ay1\n");
        for s in &plan.segments {
            let fields: Vec<String> = [s.duration_s]
                .into_iter()
                .chain(s.start.fields())
                .chain(s.end.fields())
                .map(|x| x.to_string())
                .collect();
            csv.push_str(&format!("{},{}\n", s.index, fields.join(",")));
        }
        std::fs::write(out, csv).map_err(|e| format!("{}: {e}", out.display()))?;
        println!(
            "{} segments written to {}",
            plan.segments.len(),
            out.display()
        );
    }
    if let Some(out) = plot {
        let name = file.file_name().map_or(file.display().to_string(), |n| {
            n.to_string_lossy().into_owned()
        });
        let title = format!(
            "{name}: {} segments, {:.1} s, {:.2} m",
            plan.segments.len(),
            plan.summary.duration_s,
            plan.summary.length_m
        );
        firmware_host::route_plot::plot(out, &plan.segments, &title)?;
        println!("plot written to {}", out.display());
    }
    if dry_run {
        println!("every segment passes the node's checks (its compiled-in limits)");
        return Ok(());
    }
    let c = client(args)?;
    let refused = |c: &SdoClient, e: SdoFail| {
        // the node's account of the refusal (0x2301), when it gives one
        let detail = |sub: u8| {
            c.upload(od::ROUTE_STATUS, sub)
                .ok()
                .and_then(|b| b.get(..4).map(|b| [b[0], b[1], b[2], b[3]]))
        };
        let f32_of = |sub| detail(sub).map(f32::from_le_bytes);
        match (
            detail(od::route_status::SEGMENT).map(u32::from_le_bytes),
            f32_of(od::route_status::VALUE),
            f32_of(od::route_status::BOUND),
        ) {
            (Some(seg), Some(value), Some(bound)) if seg != u32::MAX => {
                format!("segment {seg} refused: {e} (value {value}, bound {bound})")
            }
            _ => format!("refused: {e}"),
        }
    };
    // the route's first segments, committed, then the rest as the node makes room (0x2301:1)
    let total = plan.segments.len();
    let mut streamer = Streamer::new(total, stream::COMMIT_AFTER);
    let wait = Duration::from_secs_f64(stream::ANSWER_TIMEOUT_S);
    let clock = std::time::Instant::now();
    let mut last_report = clock;
    let fail = |c: &SdoClient, e: StreamError| match e {
        StreamError::Refused { code, .. } => refused(c, SdoFail::Abort(code)),
        e => e.to_string(),
    };
    while !streamer.done() {
        let now = || clock.elapsed().as_secs_f64();
        let Some(request) = streamer
            .request(now(), &plan.segments)
            .map_err(|e| fail(&c, e))?
        else {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        let answer = c
            .transact(request, wait)
            .map_err(|e| format!("socket: {e}"))?;
        let Some(answer) = answer else { continue };
        match streamer.answer(now(), &answer).map_err(|e| fail(&c, e))? {
            Some(Milestone::Committed) => println!(
                "{} segments uploaded and committed: select the route and start it",
                streamer.taken()
            ),
            Some(Milestone::Segment { taken })
                if last_report.elapsed() >= Duration::from_secs(5) =>
            {
                println!("streamed {taken} of {total} segments");
                last_report = std::time::Instant::now();
            }
            _ => {}
        }
    }
    let sent = streamer.taken();
    println!("all {sent} segments sent");
    Ok(())
}

/// `ssmr-param drive [V W] [--seconds S] [--rate HZ] [--start] [--stop] [--dry-run]`.
fn drive(
    args: &Args,
    setpoint: (Option<f32>, Option<f32>),
    (seconds, rate): (f64, f64),
    (start, stop, dry_run): (bool, bool, bool),
) -> Result<(), String> {
    use firmware_host::drive::{self, cansend_arg, check, parse_line, setpoint_frame};
    use std::sync::mpsc;
    if !drive::RATE_HZ.contains(&rate) {
        return Err(format!(
            "--rate {rate}: must be in [10, 50] set-points a second (the bus-load table's budget)"
        ));
    }
    if !(seconds > 0.0 && seconds <= 3600.0) {
        return Err(format!("--seconds {seconds}: must be in (0, 3600]"));
    }
    let node = params::NodeParams::DEFAULT;
    let limits = node.command_limits();
    let fixed = match setpoint {
        (Some(v), Some(w)) => Some(check(v, w, &limits)?),
        (None, None) => None,
        _ => return Err("drive takes both V and W, or neither (then stdin's lines)".into()),
    };
    let mut tx = can_protocol::Transmitter::default();
    let period = Duration::from_secs_f64(1.0 / rate);
    if dry_run {
        let Some(eta) = fixed else {
            return Err("--dry-run prints a fixed set-point's frames: give V and W".into());
        };
        if start {
            for f in drive::start_frames(&mut tx)? {
                println!("{}", cansend_arg(&f));
            }
        }
        for _ in 0..(seconds * rate).round() as u64 {
            println!("{}", cansend_arg(&setpoint_frame(&mut tx, eta)?));
        }
        return Ok(());
    }
    firmware_linux::socket::check_name(&args.can).map_err(|e| format!("--can {e}"))?;
    let socket = firmware_linux::socket::open(&args.can)?;
    let send = |f: can_protocol::CanFrame| -> Result<(), String> {
        use embedded_can::Frame as _;
        let frame = socketcan::CanFrame::new(f.id(), f.data()).ok_or("a frame")?;
        socketcan::Socket::write_frame(&socket, &frame).map_err(|e| format!("{}: {e}", args.can))
    };
    if start {
        for f in drive::start_frames(&mut tx)? {
            send(f)?;
        }
    }
    let deadman = Duration::from_secs_f64(f64::from(node.timeouts.deadman_s));
    let began = std::time::Instant::now();
    let mut sent = 0u64;
    match fixed {
        Some(eta) => {
            while began.elapsed().as_secs_f64() < seconds {
                send(setpoint_frame(&mut tx, eta)?)?;
                sent += 1;
                std::thread::sleep(period);
            }
        }
        None => {
            // stdin's lines on their own thread: the set-points go out at the rate meanwhile
            let (lines, from_stdin) = mpsc::channel();
            std::thread::spawn(move || {
                for line in std::io::stdin().lines() {
                    if lines.send(line).is_err() {
                        return;
                    }
                }
            });
            let mut current: Option<([f32; 2], std::time::Instant)> = None;
            let mut n = 0usize;
            loop {
                match from_stdin.try_recv() {
                    Ok(Ok(line)) => {
                        n += 1;
                        match parse_line(&line, &limits) {
                            Ok(Some(eta)) => current = Some((eta, std::time::Instant::now())),
                            Ok(None) => {}
                            Err(e) => {
                                // refused: not sent, and the last one no longer either
                                eprintln!("ssmr-param: line {n}: {e}; not sent");
                                current = None;
                            }
                        }
                        continue;
                    }
                    Ok(Err(e)) => return Err(format!("stdin: {e}")),
                    Err(mpsc::TryRecvError::Disconnected) => break,
                    Err(mpsc::TryRecvError::Empty) => {}
                }
                if let Some((eta, _)) = current.filter(|(_, at)| at.elapsed() < deadman) {
                    send(setpoint_frame(&mut tx, eta)?)?;
                    sent += 1;
                }
                std::thread::sleep(period);
            }
        }
    }
    if stop {
        send(drive::mission_frame(
            &mut tx,
            can_protocol::MissionCommand::Stop,
        )?)?;
    }
    println!(
        "{sent} set-points sent in {:.1} s; {}",
        began.elapsed().as_secs_f64(),
        if stop {
            "asked the node to stop"
        } else {
            "none more: the node's deadman brakes the robot to a stop"
        }
    );
    Ok(())
}
