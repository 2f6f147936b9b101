//! firmware-host: the controller node's application (the same `firmware::App` as on the
//! STM32G474) on Linux over SocketCAN. A fixed-rate loop sleeps to absolute deadlines with
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, optionally under SCHED_FIFO, and reports
//! deadline overruns and period jitter.
//!
//! `firmware-host --can vcan0 [--rate 1000] [--fifo 80] [--duration 60]`, or with CiA 402
//! drives on two buses `firmware-host --drive-profile cia402 --can vcan0 --can2 vcan1`.

use std::io::ErrorKind;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use can_protocol::canopen::layout::LostController;
use can_protocol::canopen::{self, layout, PdoNumber};
use can_protocol::{decode, Decoded, Drive, Message};
use clap::Parser;
use embassy_futures::block_on;
use firmware::node::Node;
use firmware::od::Source;
use firmware::params::{NodeParams, ProfileKind};
use firmware::store::{self, SetStore};
use firmware::{AppConfig, Cia402Config, Sent, TrySend};
use firmware_linux::flash::{self, ImageFlash};
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Socket};

use firmware_linux::clock::{self, Clock, Jitter};

/// The controller node on a SocketCAN interface.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// CAN interface, e.g. vcan0 or can0: FDCAN1's bus (every native drive; with CiA 402
    /// drives FL and RL, with the pose sensor and the host).
    #[arg(long)]
    can: String,
    /// What the drives speak: native (can-protocol, four drives on --can) or cia402 (CANopen
    /// CiA 402, FL and RL on --can, FR and RR on --can2).
    #[arg(long, default_value = "native", value_parser = ["native", "cia402"])]
    drive_profile: String,
    /// With --drive-profile cia402: FDCAN2's interface, e.g. vcan1.
    #[arg(long)]
    can2: Option<String>,
    /// With --drive-profile cia402: what each drive does by itself when it loses this node
    /// (0x6007): quick-stop (brake to standstill, then disable) or torque-off (disable at once).
    #[arg(long, default_value = "quick-stop", value_parser = ["quick-stop", "torque-off"])]
    on_lost_controller: String,
    /// Control rate, Hz (the controller's step follows it).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1000.0)]
    rate: f64,
    /// Run under SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE).
    #[arg(long, allow_negative_numbers = true, value_parser = clap::value_parser!(i32).range(1..=99))]
    fifo: Option<i32>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Seconds between progress lines on stderr.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    report_every: f64,
    /// realtime: tick on the wall clock (default); lockstep: tick when the period's feedback
    /// of every drive heard in the last three periods has arrived (a native feedback frame, a
    /// CiA 402 TPDO1), or 20 ms after the period's first frame (a drive may have gone
    /// silent); while no drive is heard (CiA 402 drives before their start, or stopped, send
    /// none), 2 ms after the last frame. For a simulator slower than real time (`hil-sim
    /// --can IFACE --clock lockstep`).
    #[arg(long, default_value = "realtime", value_parser = ["realtime", "lockstep"])]
    clock: String,
    /// Also write the final counts as JSON to this file.
    #[arg(long)]
    summary: Option<std::path::PathBuf>,
    /// The parameter store: a file holding the node's flash pages (two of 2 KiB, as on the
    /// board), created when missing. The node boots with the set saved there (0x1010), or
    /// with the compiled-in defaults when there is none or it is not whole; a restart keeps it.
    #[arg(long, default_value = "firmware-host.store")]
    store: std::path::PathBuf,
}

/// Pages of the parameter store.
const STORE_PAGES: usize = 2;

/// In lockstep, how long a period waits for the rest of the drives' feedback after the first.
const LOCKSTEP_WINDOW: Duration = Duration::from_millis(20);
/// In lockstep, the longest wait for any feedback before ticking anyway (the safety rules
/// then count the missing periods).
const LOCKSTEP_IDLE: Duration = Duration::from_millis(200);
/// In lockstep, a drive whose feedback this many periods in a row lacked (silent for good) is
/// no longer waited for; the others still are. Waiting for none of them once one is silent
/// (the 2 ms quiet instead of the window, as before) ended a period 2 ms into any silence, so
/// a simulator starved of its CPU for some 6 ms (a loaded VM) made the firmware tick three
/// empty periods, past its feedback timeout: in the silent-drive case that cut off the right
/// side's last drive while braking, and the robot coasted at 0.4 m/s (seen with a build running
/// beside the VM). One period alone does not: a late frame is not a silent drive.
const LOCKSTEP_MISSES: u32 = 3;
/// In lockstep, while no drive's feedback is expected: the quiet that ends a period (the
/// simulator's frames of a period come together).
const LOCKSTEP_QUIET: Duration = Duration::from_millis(2);

/// The drive whose period feedback `frame` is: a native feedback frame, a CiA 402 TPDO1.
fn feedback_of(frame: &CanFrame) -> Option<Drive> {
    if let Ok(Decoded {
        message: Message::DriveFeedback(f),
        ..
    }) = decode(frame)
    {
        return Some(f.drive);
    }
    match canopen::decode(frame) {
        Ok(canopen::Message::Tpdo(PdoNumber::P1, node, _)) => layout::drive_at(node),
        _ => None,
    }
}

/// Waits for one lockstep period's frames on every socket, giving each to the application.
/// `expected`: the drives heard recently, whose feedback this period waits for (up to the
/// window); with none expected the period ends at a quiet of [`LOCKSTEP_QUIET`]. Returns the
/// drives whose feedback came.
fn lockstep_period(
    sockets: &[CanSocket],
    node: &mut Node,
    error_frames: &mut u64,
    expected: [bool; 4],
) -> std::io::Result<[bool; 4]> {
    let begin = Instant::now();
    let mut first: Option<Instant> = None;
    let mut last = begin;
    let mut seen = [false; 4];
    loop {
        let mut read_any = false;
        for socket in sockets {
            match socket.read_frame() {
                Ok(CanFrame::Error(_)) => *error_frames += 1,
                Ok(frame) => {
                    read_any = true;
                    node.on_frame(&frame);
                    last = Instant::now();
                    first.get_or_insert(last);
                    if let Some(d) = feedback_of(&frame) {
                        seen[d as usize] = true;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(e) => return Err(e),
            }
        }
        if !read_any {
            let now = Instant::now();
            let all = seen.iter().all(|s| *s);
            let waited_for = expected.iter().zip(seen).all(|(e, s)| !e || s);
            let done = if expected.iter().any(|e| *e) {
                waited_for
                    || first.is_some_and(|t| now - t > LOCKSTEP_WINDOW)
                    || now - begin > LOCKSTEP_IDLE
            } else {
                all || now - last > LOCKSTEP_QUIET
            };
            if done {
                // Whatever else is already queued belongs to this period too.
                drain(sockets, node, error_frames)?;
                return Ok(seen);
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }
}

/// Gives every frame already received on every socket to the application.
fn drain(sockets: &[CanSocket], node: &mut Node, error_frames: &mut u64) -> std::io::Result<()> {
    for socket in sockets {
        loop {
            match socket.read_frame() {
                Ok(CanFrame::Error(_)) => *error_frames += 1,
                Ok(frame) => node.on_frame(&frame),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

/// A non-blocking SocketCAN socket as the node's transmitter: a full queue (ENOBUFS, EAGAIN)
/// or any other write error refuses the frame, which the application counts; never a wait,
/// never an exit.
struct SocketTx<'a> {
    socket: &'a CanSocket,
    sent: &'a mut u64,
}

impl TrySend for SocketTx<'_> {
    fn try_send(&mut self, f: &can_protocol::CanFrame) -> Sent {
        let written = CanFrame::new(f.id(), f.data()).map(|frame| self.socket.write_frame(&frame));
        match written {
            Some(Ok(())) => {
                *self.sent += 1;
                Sent::Queued
            }
            _ => Sent::Refused,
        }
    }
}

/// Where the node's parameters came from and what its store did, as JSON.
fn params_json(p: &firmware::od::ParamState) -> String {
    format!(
        "{{\"source\": \"{:?}\", \"store_writes\": {}, \"store_failures\": {}}}",
        p.source, p.store_writes, p.store_failures
    )
}

/// The node's link counts as JSON: refused and pushed-out frames by message, the overflows,
/// and each bus's error history.
fn link_json(l: &firmware::LinkCounts) -> String {
    let by_message = |counts: &firmware::link::PerMessage| {
        let fields: Vec<String> = firmware::Outgoing::ALL
            .iter()
            .zip(counts)
            .map(|(m, n)| format!("\"{}\": {n}", m.name()))
            .collect();
        format!("{{{}}}", fields.join(", "))
    };
    let buses: Vec<String> = l
        .buses
        .iter()
        .map(|b| {
            format!(
                "{{\"state\": \"{}\", \"error_passive_events\": {}, \"bus_off_events\": {}, \"bus_off_periods\": {}}}",
                b.state.name(),
                b.error_passive_events,
                b.bus_off_events,
                b.bus_off_periods
            )
        })
        .collect();
    format!(
        "{{\"tx_refused\": {}, \"tx_pushed_out\": {}, \"outbox_overflows\": {}, \"rx_overflows\": {}, \"buses\": [{}], \"reset_cause\": \"{}\"}}",
        by_message(&l.tx.refused),
        by_message(&l.tx.pushed_out),
        l.outbox_overflows,
        l.rx_overflows,
        buses.join(", "),
        l.reset_cause.name()
    )
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("firmware-host: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    if !(args.rate > 0.0 && args.rate <= 10_000.0) {
        return Err(format!("--rate {} Hz is outside (0, 10000]", args.rate));
    }
    if let Some(d) = args.duration {
        if !(d > 0.0 && d.is_finite()) {
            return Err(format!("--duration {d} s must be positive"));
        }
    }
    // every flag is checked before the interface is opened
    if !(args.report_every.is_finite() && args.report_every >= 1.0 / args.rate) {
        return Err(format!(
            "--report-every {} s must be finite and at least one period ({} s at --rate {})",
            args.report_every,
            1.0 / args.rate,
            args.rate
        ));
    }
    if let Some(path) = &args.summary {
        let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
        if path.is_dir() || parent.is_some_and(|p| !p.is_dir()) {
            return Err(format!(
                "--summary {}: must be a file in an existing folder",
                path.display()
            ));
        }
    }
    let cia402 = args.drive_profile == "cia402";
    let ifaces: Vec<&str> = match (&args.can2, cia402) {
        (Some(can2), true) => vec![&args.can, can2],
        (None, false) => vec![&args.can],
        (None, true) => {
            return Err(
                "--drive-profile cia402 has two buses: give FDCAN2's (FR and RR) with --can2, for example vcan1"
                    .into(),
            )
        }
        (Some(can2), false) => {
            return Err(format!(
                "--can2 {can2}: native drives are all on --can; --can2 is for --drive-profile cia402"
            ))
        }
    };
    if !cia402 && args.on_lost_controller != "quick-stop" {
        return Err(format!(
            "--on-lost-controller {}: for --drive-profile cia402 only (native drives quick-stop on their own watchdog)",
            args.on_lost_controller
        ));
    }
    for (flag, iface) in ["--can", "--can2"].iter().zip(&ifaces) {
        firmware_linux::socket::check_name(iface).map_err(|e| format!("{flag} {e}"))?;
    }
    let sockets = ifaces
        .iter()
        .map(|iface| firmware_linux::socket::open(iface))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(priority) = args.fifo {
        clock::set_fifo(priority).map_err(|e| format!("--fifo {priority}: {e}"))?;
    }
    // SAFETY: installs a handler that only stores to an atomic.
    let handler: extern "C" fn(libc::c_int) = on_sigint;
    unsafe { libc::signal(libc::SIGINT, handler as libc::sighandler_t) };

    let period = Duration::from_secs_f64(1.0 / args.rate);
    // the flags give the read-only rows (period, drives) and the defaults; a stored set
    // overrides every row it may
    let base = NodeParams {
        dt: period.as_secs_f32(),
        profile: if cia402 {
            ProfileKind::Cia402
        } else {
            ProfileKind::Native
        },
        cia402: Cia402Config {
            lost_controller: match args.on_lost_controller.as_str() {
                "torque-off" => LostController::TorqueOff,
                _ => LostController::QuickStop,
            },
            ..Cia402Config::DEFAULT
        },
        ..NodeParams::DEFAULT
    };
    let flash = ImageFlash::in_file(args.store.clone(), STORE_PAGES)
        .map_err(|e| format!("--store {}: {e}", args.store.display()))?;
    let mut store = SetStore::new(flash, 0..(STORE_PAGES * flash::PAGE) as u32)
        .ok_or("the parameter store's flash range is not whole pages")?;
    let (set, source) = block_on(store::boot_set(&mut store, &base));
    eprintln!(
        "firmware-host: parameters {} ({})",
        match source {
            Source::Stored => "as stored",
            Source::Defaults => "compiled in: nothing stored",
            Source::Unreadable => "compiled in: the store cannot be read",
            Source::Corrupt => "compiled in: the stored set is corrupt",
            Source::OtherLayout => "compiled in: the stored set is of another build's table",
            Source::Refused => "compiled in: a stored value is refused",
        },
        args.store.display()
    );
    let mut node = Node::new(
        AppConfig::from_params(&set),
        source,
        "firmware-host (Linux)",
    );
    let mut clock = Clock::start(period);
    let mut jitter = Jitter::default();
    let (mut ticks, mut sent, mut error_frames) = (0u64, 0u64, 0u64);
    let total_ticks = args.duration.map(|d| (d * args.rate).round() as u64);
    let report_ticks = ((args.report_every * args.rate).round() as u64).max(1);
    eprintln!(
        "firmware-host: {} drives on {} at {} Hz, {} clock{}",
        args.drive_profile,
        ifaces.join(" and "),
        args.rate,
        args.clock,
        args.fifo
            .map_or(String::new(), |p| format!(", SCHED_FIFO {p}"))
    );
    let lockstep = args.clock == "lockstep";
    // per drive, periods in a row without its feedback (none heard yet: wait for the first)
    let mut misses = [LOCKSTEP_MISSES; 4];
    while !STOP.load(Ordering::Relaxed) && total_ticks.is_none_or(|n| ticks < n) {
        // Measure: every frame of the period.
        let read = if lockstep {
            lockstep_period(
                &sockets,
                &mut node,
                &mut error_frames,
                misses.map(|m| m < LOCKSTEP_MISSES),
            )
            .map(|seen| {
                for (m, s) in misses.iter_mut().zip(seen) {
                    *m = if s { 0 } else { (*m + 1).min(LOCKSTEP_MISSES) };
                }
            })
        } else {
            let late = clock.wait();
            jitter.add(late.lateness);
            node.app.record_overruns(late.missed);
            drain(&sockets, &mut node, &mut error_frames)
        };
        read.map_err(|e| format!("reading {}: {e}", ifaces.join(" or ")))?;
        // Decide and act.
        let out = node.tick();
        let app = &mut node.app;
        for (socket, bus) in sockets.iter().zip(layout::Bus::ALL) {
            let mut tx = SocketTx {
                socket,
                sent: &mut sent,
            };
            app.transmit(&out, bus, &mut tx);
        }
        // Outside the step: the job the dictionary left (decoding a set, the store's work).
        block_on(store::run_job(&mut node.od, &mut store));
        ticks += 1;
        if ticks % report_ticks == 0 {
            let rx = app.rx_stats();
            eprintln!(
                "t={:.1} s state={} overruns={} jitter(max {:.0} us, p99 {:.0} us) rx ok={} rejected={} tx={} tx_refused={}",
                ticks as f64 / args.rate,
                app.state().name(),
                app.overruns(),
                jitter.max_us(),
                jitter.p99_us(),
                rx.accepted,
                rx.rejected(),
                sent,
                app.link().tx.refused_total()
            );
        }
    }
    // Frames that arrived before the stop count too: a summary that left them unread would
    // miss the last ones another client sent.
    drain(&sockets, &mut node, &mut error_frames)
        .map_err(|e| format!("reading {}: {e}", ifaces.join(" or ")))?;
    let app = &node.app;
    let rx = app.rx_stats();
    println!(
        "firmware-host: {ticks} ticks, final state {} ({:?}), deadline overruns {}, period jitter mean {:.1} us max {:.1} us p99 {:.1} us, frames accepted {} rejected {} ({:?}), error frames {error_frames}, sent {sent}, refused {}",
        app.state().name(),
        app.cause(),
        app.overruns(),
        jitter.mean_us(),
        jitter.max_us(),
        jitter.p99_us(),
        rx.accepted,
        rx.rejected(),
        rx,
        app.link().tx.refused_total(),
    );
    if let Some(path) = &args.summary {
        let cause = app
            .cause()
            .map_or("null".to_string(), |c| format!("\"{c:?}\""));
        let json = format!(
            "{{\"ticks\": {ticks}, \"state\": \"{}\", \"cause\": {cause}, \"overruns\": {}, \"accepted\": {}, \"rejected\": {}, \"lost\": {}, \"unknown_id\": {}, \"remote\": {}, \"bad_length\": {}, \"bad_crc\": {}, \"reserved_bits\": {}, \"out_of_range\": {}, \"repeated\": {}, \"stale\": {}, \"error_frames\": {error_frames}, \"sent\": {sent}, \"setpoints\": {{\"taken\": {}, \"out_of_range\": {}, \"outside_mode\": {}}}, \"params\": {}, \"link\": {}}}\n",
            app.state().name(),
            app.overruns(),
            rx.accepted,
            rx.rejected(),
            rx.lost,
            rx.unknown_id,
            rx.remote,
            rx.bad_length,
            rx.bad_crc,
            rx.reserved_bits,
            rx.out_of_range,
            rx.repeated,
            rx.stale,
            app.setpoints().taken,
            app.setpoints().out_of_range,
            app.setpoints().outside_mode,
            params_json(node.od.params()),
            link_json(app.link()),
        );
        std::fs::write(path, json).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}
