//! firmware-host: the controller node's application (the same `firmware::App` as on the
//! STM32G474) on Linux over SocketCAN. A fixed-rate loop sleeps to absolute deadlines with
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, optionally under SCHED_FIFO, and reports
//! deadline overruns and period jitter.
//!
//! `firmware-host --can vcan0 [--rate 1000] [--fifo 80] [--duration 60]`

use std::io::ErrorKind;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::Parser;
use firmware::{App, AppConfig};
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Socket};

use firmware::clock::{self, Clock, Jitter};

/// The controller node on a SocketCAN interface.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// CAN interface, e.g. vcan0 or can0.
    #[arg(long)]
    can: String,
    /// Control rate, Hz (the controller's step follows it).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Run under SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE).
    #[arg(long)]
    fifo: Option<i32>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Seconds between progress lines on stderr.
    #[arg(long, default_value_t = 1.0)]
    report_every: f64,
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
    let socket = open(&args.can)?;
    if let Some(priority) = args.fifo {
        clock::set_fifo(priority).map_err(|e| format!("--fifo {priority}: {e}"))?;
    }
    // SAFETY: installs a handler that only stores to an atomic.
    let handler: extern "C" fn(libc::c_int) = on_sigint;
    unsafe { libc::signal(libc::SIGINT, handler as libc::sighandler_t) };

    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut config = AppConfig::paper();
    config.controller.dt = period.as_secs_f32();
    let mut app = App::new(config);
    let mut clock = Clock::start(period);
    let mut jitter = Jitter::default();
    let (mut ticks, mut sent, mut send_errors, mut error_frames) = (0u64, 0u64, 0u64, 0u64);
    let total_ticks = args.duration.map(|d| (d * args.rate).round() as u64);
    let report_ticks = ((args.report_every * args.rate).round() as u64).max(1);
    eprintln!(
        "firmware-host: {} at {} Hz{}",
        args.can,
        args.rate,
        args.fifo
            .map_or(String::new(), |p| format!(", SCHED_FIFO {p}"))
    );
    while !STOP.load(Ordering::Relaxed) && total_ticks.is_none_or(|n| ticks < n) {
        let late = clock.wait();
        jitter.add(late.lateness);
        app.record_overruns(late.missed);
        // Measure: every frame that arrived during the period.
        loop {
            match socket.read_frame() {
                Ok(CanFrame::Error(_)) => error_frames += 1,
                Ok(frame) => app.on_frame(&frame),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => return Err(format!("reading {}: {e}", args.can)),
            }
        }
        // Decide and act.
        for f in app.tick().frames() {
            let frame = CanFrame::new(f.id(), f.data())
                .ok_or_else(|| format!("frame {:?} does not fit a CAN frame", f))?;
            match socket.write_frame(&frame) {
                Ok(()) => sent += 1,
                // A full transmit queue drops the frame: the drives' watchdogs see the gap.
                Err(_) => send_errors += 1,
            }
        }
        ticks += 1;
        if ticks % report_ticks == 0 {
            let rx = app.rx_stats();
            eprintln!(
                "t={:.1} s state={} overruns={} jitter(max {:.0} us, p99 {:.0} us) rx ok={} rejected={} tx={} tx_errors={}",
                ticks as f64 / args.rate,
                app.state().name(),
                app.overruns(),
                jitter.max_us(),
                jitter.p99_us(),
                rx.accepted,
                rx.rejected(),
                sent,
                send_errors
            );
        }
    }
    let rx = app.rx_stats();
    println!(
        "firmware-host: {ticks} ticks, final state {} ({:?}), deadline overruns {}, period jitter mean {:.1} us max {:.1} us p99 {:.1} us, frames accepted {} rejected {} ({:?}), error frames {error_frames}, sent {sent}, send errors {send_errors}",
        app.state().name(),
        app.cause(),
        app.overruns(),
        jitter.mean_us(),
        jitter.max_us(),
        jitter.p99_us(),
        rx.accepted,
        rx.rejected(),
        rx,
    );
    Ok(())
}

/// Opens the interface non-blocking, with an error that says what is wrong and what to do.
fn open(iface: &str) -> Result<CanSocket, String> {
    let socket = CanSocket::open(iface).map_err(|e| {
        let hint = match e.raw_os_error() {
            Some(libc::ENODEV) => format!(
                "no such interface; create a virtual one with `ip link add dev {iface} type vcan && ip link set up {iface}`"
            ),
            Some(libc::EAFNOSUPPORT) => {
                "this kernel has no SocketCAN support (load can, can-raw and vcan)".to_string()
            }
            _ => "is the interface up?".to_string(),
        };
        format!("cannot open CAN interface `{iface}`: {e}: {hint}")
    })?;
    socket
        .set_nonblocking(true)
        .map_err(|e| format!("cannot make `{iface}` non-blocking: {e}"))?;
    Ok(socket)
}
