//! The controller node's control step on a Cortex-M4F, instruction by instruction: the frames
//! of one cycle through `App::on_frame` (four drive feedbacks, pose, yaw rate) and `App::tick`
//! (estimator, controller-core step, torque command and status encode), over 1,200 varied
//! cycles. Run under QEMU's mps2-an386 with `-icount shift=10`, where the APB timer counts
//! exactly 25.6 ticks per instruction. Prints one line for tests/timing-budget.sh to check.
#![no_std]
#![no_main]

#[cfg_attr(feature = "cia402", allow(unused_imports))] // the native drives' messages
use can_protocol::{
    CanFrame, ControllerState as State, ControllerStatus, Drive, DriveCommand, DriveFault,
    DriveFeedback, DriveState, DriveStatus, Message, MissionCommand, Pose, SensorState,
    SensorStatus, Transmitter, YawRate,
};
use core::f32::consts::PI;

#[cfg(feature = "cia402")]
use can_protocol::canopen;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use embedded_can::Frame;
use firmware::od::{Server, Source, View};
use firmware::{App, AppConfig, Outbox};

/// CMSDK APB timer 0: counts down at 25 MHz.
const TIMER0: *mut u32 = 0x4000_0000 as *mut u32;
const CYCLES: usize = 1200;
const WARM_UP: usize = 200;

fn timer_start() {
    // SAFETY: the mps2-an386 APB timer 0 registers; nothing else uses them.
    unsafe {
        TIMER0.add(2).write_volatile(u32::MAX); // RELOAD
        TIMER0.add(1).write_volatile(u32::MAX); // VALUE
        TIMER0.write_volatile(1); // CTRL: enable
    }
}

#[inline(always)]
fn timer() -> u32 {
    // SAFETY: as above; reading VALUE has no side effect.
    unsafe { TIMER0.add(1).read_volatile() }
}

/// Timer ticks to instructions: 1024 ns per instruction, 40 ns per tick.
fn instructions(ticks: u32) -> u32 {
    (ticks as u64 * 40 / 1024) as u32
}

/// Stack painting: the free RAM below the stack pointer is filled with a pattern, and the
/// deepest word that periods overwrote is their stack's depth ([`one_period`]: on the board the
/// control task's poll holds the App's inlined frames the same way).
mod stack {
    extern "C" {
        /// cortex-m-rt's link.x: the first address past .bss and .data.
        static __sheap: u32;
    }
    const PAINT: u32 = 0x5AFE_C0DE;
    /// The painting's own call stays within this below the stack pointer.
    const GAP: usize = 128;

    fn sp() -> usize {
        let sp: usize;
        // SAFETY: reads the stack pointer into a register; no memory is touched.
        unsafe { core::arch::asm!("mov {}, sp", out(reg) sp) };
        sp
    }

    fn bottom() -> usize {
        // only the symbol's address is taken
        core::ptr::addr_of!(__sheap) as usize
    }

    /// Paints [the end of static RAM, the stack pointer - GAP); returns the stack pointer.
    #[inline(never)]
    pub fn paint() -> usize {
        let top = sp();
        let mut p = bottom();
        while p < top - GAP {
            // SAFETY: free RAM between the statics and the stack, which nothing uses yet.
            unsafe { (p as *mut u32).write_volatile(PAINT) };
            p += 4;
        }
        top
    }

    /// Bytes of stack used below `top` since [`paint`].
    #[inline(never)]
    pub fn used_below(top: usize) -> usize {
        let mut p = bottom();
        // SAFETY: as in `paint`; reading the pattern back.
        while p < top && unsafe { (p as *const u32).read_volatile() } == PAINT {
            p += 4;
        }
        top - p
    }
}

/// xorshift32: the varied inputs, the same on every run.
struct Rng(u32);

impl Rng {
    fn unit(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        (self.0 >> 8) as f32 / (1u32 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// The drives and pose sensor of the cycle: frames in, drive-control frames obeyed.
struct Nodes {
    tx: Transmitter,
    drives: [DriveState; 4],
    /// CiA 402 drives: each one's state, and the SDO answers and boot-ups due.
    #[cfg(feature = "cia402")]
    cia402: Cia402Drives,
}

/// Four CiA 402 drives as far as the master sees them: boot-up, an answer to every SDO
/// request (the objects it reads have their emulated drive's values), the state machine on
/// the controlword, TPDO1 with the wheel speed.
#[cfg(feature = "cia402")]
struct Cia402Drives {
    state: [canopen::cia402::State; 4],
    word: [u16; 4],
    answers: [Option<CanFrame>; 8],
    booted: bool,
}

#[cfg(feature = "cia402")]
impl Cia402Drives {
    fn node(k: usize) -> canopen::NodeId {
        canopen::layout::drive_node(Drive::ALL[k])
    }

    fn frame(m: &canopen::Message) -> CanFrame {
        match canopen::encode(m) {
            Ok(f) => f,
            Err(_) => fail("a CANopen test frame did not encode"),
        }
    }

    /// What the drives send before this cycle: boot-ups once, the SDO answers due.
    fn pending(&mut self) -> impl Iterator<Item = CanFrame> + '_ {
        let boots = (!core::mem::replace(&mut self.booted, true)).then(|| {
            (0..4).map(|k| {
                Self::frame(&canopen::Message::Heartbeat(
                    Self::node(k),
                    canopen::NmtState::BootUp,
                ))
            })
        });
        boots
            .into_iter()
            .flatten()
            .chain(self.answers.iter_mut().filter_map(Option::take))
    }

    fn obey(&mut self, f: &CanFrame) {
        use canopen::sdo::{SdoRequest, SdoResponse, SdoValue};
        let Ok(m) = canopen::decode(f) else { return };
        match m {
            canopen::Message::SdoRequest(node, r) => {
                let answer = match r {
                    SdoRequest::Upload { index, sub } => {
                        let v = match index {
                            0x1000 => 0x0002_0192,
                            0x6076 => 1000,
                            _ => 1,
                        };
                        SdoResponse::Uploaded {
                            index,
                            sub,
                            value: SdoValue::u32(v),
                        }
                    }
                    SdoRequest::Download { index, sub, .. } => {
                        SdoResponse::Downloaded { index, sub }
                    }
                    SdoRequest::Abort { .. } => return,
                };
                if let Some(slot) = self.answers.iter_mut().find(|a| a.is_none()) {
                    *slot = Some(Self::frame(&canopen::Message::SdoResponse(node, answer)));
                }
            }
            // a reset: they boot again
            canopen::Message::Nmt {
                command: canopen::NmtCommand::ResetCommunication,
                ..
            } => {
                self.booted = false;
            }
            canopen::Message::Rpdo(_, node, data) => {
                let Some(k) = (0..4).find(|k| Self::node(*k) == node) else {
                    return;
                };
                let b = data.as_slice();
                let word = u16::from_le_bytes([b[0], b[1]]);
                self.state[k] = canopen::cia402::next_state(self.state[k], word, self.word[k]);
                self.word[k] = word;
            }
            _ => {}
        }
    }

    /// TPDO1 of drive `k` at wheel speed `speed` (rad/s): statusword, torque, velocity in
    /// milli-rad/s at the 50:1 motor.
    fn tpdo(&self, k: usize, speed: f32) -> CanFrame {
        let status = self.state[k].statusword();
        let velocity = (speed * 50_000.0) as i32;
        let map = match canopen::pdo::PdoMap::new(&canopen::pdo::TPDO1) {
            Ok(m) => m,
            Err(_) => fail("TPDO1's map"),
        };
        let data = map.pack(&[u32::from(status), 200, velocity as u32]);
        Self::frame(&canopen::Message::Tpdo(
            canopen::PdoNumber::P1,
            Self::node(k),
            data,
        ))
    }
}

impl Nodes {
    fn encode(&mut self, m: Message) -> CanFrame {
        match self.tx.encode(&m) {
            Ok(f) => f,
            Err(_) => fail("a test frame did not encode"),
        }
    }

    fn obey(&mut self, out: &Outbox) {
        for f in out.frames() {
            #[cfg(feature = "cia402")]
            self.cia402.obey(f);
            if let Ok(d) = can_protocol::decode(f) {
                if let Message::DriveControl(c) = d.message {
                    if c.command == DriveCommand::Enable {
                        self.drives[c.drive as usize] = DriveState::Enabled;
                    }
                }
            }
        }
    }

    /// One cycle's frames: four feedbacks (TPDO1s of CiA 402 drives), pose and yaw rate.
    fn cycle(&mut self, pose: Pose, speeds: [f32; 4], w: f32) -> [CanFrame; 6] {
        #[cfg(feature = "cia402")]
        let fb = |n: &mut Self, i: usize| n.cia402.tpdo(i, speeds[i]);
        #[cfg(not(feature = "cia402"))]
        let fb = |n: &mut Self, i: usize| {
            let (drive, state) = (Drive::ALL[i], n.drives[i]);
            n.encode(Message::DriveFeedback(DriveFeedback {
                drive,
                state,
                speed_radps: speeds[i],
                speed_clamped: false,
                torque_nm: 10.0,
            }))
        };
        [
            fb(self, 0),
            fb(self, 1),
            fb(self, 2),
            fb(self, 3),
            self.encode(Message::Pose(pose)),
            self.encode(Message::YawRate(YawRate { w_radps: w })),
        ]
    }

    /// The heartbeats, at 10 Hz.
    fn heartbeats(&mut self) -> [CanFrame; 5] {
        #[cfg(feature = "cia402")]
        let hb = |_: &mut Self, i: usize| {
            let beat =
                canopen::Message::Heartbeat(Cia402Drives::node(i), canopen::NmtState::Operational);
            Cia402Drives::frame(&beat)
        };
        #[cfg(not(feature = "cia402"))]
        let hb = |n: &mut Self, i: usize| {
            let (drive, state) = (Drive::ALL[i], n.drives[i]);
            n.encode(Message::DriveStatus(DriveStatus {
                drive,
                state,
                fault: DriveFault::None,
                angle_rad: 1.0,
            }))
        };
        [
            hb(self, 0),
            hb(self, 1),
            hb(self, 2),
            hb(self, 3),
            self.encode(Message::SensorStatus(SensorStatus {
                state: SensorState::Valid,
            })),
        ]
    }
}

/// The pose of a cycle of `class` 0 (anywhere within 20 m, any heading), 1 (0.1 m inside the
/// paper's circle at time `t`, heading on) or else (within 0.5 m of it, any heading).
fn varied_pose(rng: &mut Rng, class: usize, t: f32) -> Pose {
    let (s, c) = (libm::sinf(0.2 * t), libm::cosf(0.2 * t));
    let on_path = [2.5 * c, 2.5 * s];
    match class {
        0 => Pose {
            x_m: rng.range(-20.0, 20.0),
            y_m: rng.range(-20.0, 20.0),
            theta_rad: rng.range(-PI, PI),
        },
        1 => Pose {
            x_m: on_path[0] - 0.1 * s,
            y_m: on_path[1] + 0.1 * c,
            theta_rad: 0.2 * t % 3.0,
        },
        _ => Pose {
            x_m: on_path[0] + rng.range(-0.5, 0.5),
            y_m: on_path[1] + rng.range(-0.5, 0.5),
            theta_rad: rng.range(-PI, PI),
        },
    }
}

fn fail(why: &str) -> ! {
    hprintln!("timing-budget: {}", why);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        core::hint::spin_loop();
    }
}

#[entry]
fn main() -> ! {
    timer_start();
    #[cfg(not(feature = "cia402"))]
    let config = AppConfig::paper();
    #[cfg(feature = "cia402")]
    let config = AppConfig::from_params(&firmware::params::NodeParams {
        profile: firmware::params::ProfileKind::Cia402,
        ..firmware::params::NodeParams::DEFAULT
    });
    let overhead = {
        let t0 = timer();
        let t1 = timer();
        t0.wrapping_sub(t1)
    };
    // The FPU paths that only exist on this target (vsqrt, the f32 trigonometry) give the
    // values the host tests check.
    let (s, c) = controller_core::math::sin_cos(2.0);
    let root = controller_core::math::sqrt(2.0);
    let close = |a: f32, b: f32| (a - b).abs() <= 3e-7;
    if !(close(root, core::f32::consts::SQRT_2) && close(s, 0.909_297_4) && close(c, -0.416_146_84))
    {
        fail("sqrt or sin_cos on the FPU differ from their reference values");
    }
    hprintln!(
        "build: {}{}",
        if cfg!(feature = "sim-diagnostics") {
            "the simulator's App (with sim-diagnostics: the per-tick diagnostics for its log)"
        } else {
            "the board's App (without the simulator's diagnostics)"
        },
        if cfg!(feature = "cia402") {
            ", CiA 402 drives (four TPDO1s in, four RPDO1s and two SYNCs out)"
        } else {
            ", native drives"
        }
    );
    // the preset (the paper circle in closed form), then the same circle as an uploaded route
    // of half-second segments (three segment changes among the measured periods), then a
    // go-to-pose mission (the posture law, `controller_core::posture`): the preset's periods
    // are the checked line, the route's and the goal's are printed on their own lines
    let mut stack_bytes = 0;
    let mut preset = [0u32; CYCLES];
    for run in [Run::Preset, Run::Route, Run::Goal, Run::Velocity] {
        let m = measure(config, run, overhead);
        let mut counts = m.counts;
        counts.sort_unstable();
        match run {
            Run::Preset => preset = counts,
            Run::Route | Run::Goal | Run::Velocity => hprintln!(
                "{} periods: min={} median={} max={}",
                run.name(),
                counts[0],
                counts[CYCLES / 2],
                counts[CYCLES - 1]
            ),
        }
        stack_bytes = stack_bytes.max(m.stack_bytes);
    }
    hprintln!(
        "stack: control period {} bytes (on_frame of a period's frames, tick_into, SDO answers; the larger of the two runs)",
        stack_bytes
    );
    hprintln!(
        "control_step instructions: min={} median={} max={}",
        preset[0],
        preset[CYCLES / 2],
        preset[CYCLES - 1]
    );
    #[cfg(not(feature = "cia402"))]
    laws(overhead);
    #[cfg(not(feature = "cia402"))]
    cursor(overhead);
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        core::hint::spin_loop();
    }
}

/// Tracking, or holding a goal (Arrived): a period the control step runs its law.
fn on_mission(s: State) -> bool {
    matches!(s, State::Tracking | State::Arrived)
}

/// What a measured run tracks.
#[derive(Clone, Copy, PartialEq)]
enum Run {
    /// The paper circle in closed form.
    Preset,
    /// The paper circle as an uploaded route.
    Route,
    /// A go-to-pose mission to the circle's first point, from the poses the run varies.
    Goal,
    /// Velocity mode, a varied set-point every 20 periods (50 Hz).
    Velocity,
}

impl Run {
    fn name(self) -> &'static str {
        match self {
            Run::Preset => "preset",
            Run::Route => "route",
            Run::Goal => "goal",
            Run::Velocity => "velocity",
        }
    }
}

/// One run's measured periods and the stack of a control period.
struct Measured {
    counts: [u32; CYCLES],
    stack_bytes: usize,
}

/// The node from start-up into tracking the paper circle, as its preset or as an uploaded
/// route, or into a go-to-pose mission, measured over [`CYCLES`] tracking periods after
/// [`WARM_UP`]; prints its profile, SDO and start-of-tracking lines.
fn measure(config: AppConfig, run: Run, overhead: u32) -> Measured {
    let name = run.name();
    let route = run != Run::Preset;
    let mut app = App::new(config);
    // the node's dictionary, a thread-mode task on the board: its work is counted on its own
    let mut od = Server::new(config.params, Source::Defaults, "QEMU mps2-an386");
    let mut serve_max = 0u32;
    // a gain written before the start (request 8: 1.5, not the default), so that the start
    // of tracking takes a set that differs: its period is measured on its own
    od.on_request(0, sdo_request(8).data());
    // the node's route buffers (a static on the board): for the route run, the paper circle
    // in 256 half-second segments, uploaded and committed by the dictionary's side (its work,
    // not the control task's), and chosen by the host
    let mut routes = firmware::mission::Routes::new();
    if route {
        let trajectory = match run {
            Run::Route => {
                upload_circle(&mut routes, &config);
                can_protocol::Trajectory::Route
            }
            Run::Velocity => can_protocol::Trajectory::Velocity,
            _ => {
                if routes.set_goal([2.5, 0.0, core::f32::consts::FRAC_PI_2]).is_err() {
                    fail("the goal was refused");
                }
                can_protocol::Trajectory::GoToPose
            }
        };
        let select = MissionCommand::Select(trajectory);
        let mut tx = Transmitter::default();
        match tx.encode::<CanFrame>(&Message::MissionCommand(select)) {
            Ok(f) => app.on_frame(&f),
            Err(_) => fail("a test frame did not encode"),
        }
    }
    let mut held: Option<CanFrame> = od.serve(0, &mut routes);
    // where the App writes its view (a static on the board)
    let mut view = View::BOOT;
    od.publish();
    let mut start_period = 0u32;
    let mut rng = Rng(0x2026_1212);
    let mut nodes = Nodes {
        tx: Transmitter::default(),
        drives: [DriveState::Disabled; 4],
        #[cfg(feature = "cia402")]
        cia402: Cia402Drives {
            state: [canopen::cia402::State::SwitchOnDisabled; 4],
            word: [0; 4],
            answers: [None; 8],
            // until the master's reset
            booted: true,
        },
    };
    let mut counts = [0u32; CYCLES];
    // (on_frame of the cycle's frames, tick) of each measured cycle
    let mut split = [(0u32, 0u32); CYCLES];
    let mut started = false;
    // the board keeps one outbox for every period (firmware/src/main.rs), as here
    let mut out = Outbox::default();
    let mut measured = 0;
    let (mut sdo_periods, mut sdo_max) = (0u32, 0u32);
    #[cfg(feature = "cia402")]
    let mut walk = [0.0f32; 4];
    for k in 0..(WARM_UP + CYCLES + 1000) {
        // The inputs: a quarter each of large errors (saturating), the near-singular field
        // (robot ahead of its reference, h* ~ 0), moderate errors, and errors with a bad frame.
        let class = k % 4;
        let t = k as f32 * 1e-3;
        let pose = varied_pose(&mut rng, class, t);
        #[cfg(not(feature = "cia402"))]
        let speeds = [
            rng.range(-15.0, 15.0),
            rng.range(-15.0, 15.0),
            rng.range(-15.0, 15.0),
            rng.range(-15.0, 15.0),
        ];
        // CiA 402 TPDOs are taken only when the wheel could have got there (2 rad/s a period
        // at most): a random walk, so that every one goes the whole way through the checks
        #[cfg(feature = "cia402")]
        let speeds = {
            for w in walk.iter_mut() {
                *w = (*w + rng.range(-1.5, 1.5)).clamp(-15.0, 15.0);
            }
            walk
        };
        let mut frames = nodes.cycle(pose, speeds, rng.range(-3.0, 3.0));
        if class == 3 {
            // Corrupt one frame (CRC no longer matches): dropped and counted, not used.
            let f = &mut frames[k / 4 % 6];
            let mut data = [0u8; 8];
            let n = f.dlc();
            data[..n].copy_from_slice(f.data());
            data[n - 1] ^= 0x40;
            *f = CanFrame::new(f.id(), &data[..n]).unwrap_or(*f);
        }
        if k % 100 == 0 {
            for f in &nodes.heartbeats() {
                app.on_frame(f);
            }
        }
        #[cfg(feature = "cia402")]
        for f in nodes.cia402.pending() {
            app.on_frame(&f);
        }
        // (again while Ready: a route starts only from within 1 m of its first knot, and a
        // quarter of the poses are anywhere within 20 m)
        if app.state() == State::Ready && (!started || route) {
            let start = nodes.encode(Message::MissionCommand(MissionCommand::Start));
            app.on_frame(&start);
            started = true;
        }
        let tracking = on_mission(app.state());
        let ready = app.state() == State::Ready;
        // a host's SDO request every 37 periods (past the node's 34-period pacing, so each is
        // answered in the period it arrives), while tracking: the period that serves it
        // is measured with the others
        // (the receive task routes it to the dictionary, not the control task)
        if tracking && k % 37 == 0 {
            od.on_request(app.ticks(), sdo_request(k / 37).data());
        }
        // velocity mode's set-point, at 50 Hz, within the command limits
        let setpoint = (run == Run::Velocity && k % 20 == 0).then(|| {
            let l = &config.controller.commands;
            nodes.encode(Message::VelocityCommand(can_protocol::VelocityCommand {
                v_mps: rng.range(-l.v_mps, l.v_mps),
                w_radps: rng.range(-l.w_radps, l.w_radps),
            }))
        });
        let t0 = timer();
        for f in &frames {
            app.on_frame(f);
        }
        if let Some(f) = &setpoint {
            app.on_frame(f);
        }
        // the board's control task: the pending set only at a start, the dictionary's frame
        if app.wants_set() {
            app.offer_set(od.published());
        }
        if app.relay_free() {
            if let Some(f) = held.take() {
                app.relay(f);
            }
        }
        let tm = timer();
        app.tick_into(&mut out, &mut routes);
        let viewed = app.view_into(&mut view);
        let status = app.status();
        let t1 = timer();
        // the dictionary task's turn, after the control task's
        let s0 = timer();
        dictionary_turn(
            &mut od,
            viewed.then_some(&view),
            status,
            &mut held,
            app.ticks(),
            &mut routes,
        );
        let s1 = timer();
        if ready && app.state() == State::Tracking {
            start_period = instructions(t0.wrapping_sub(t1).wrapping_sub(overhead));
            if app.running_params() != od.pending() {
                fail("the start of tracking did not take the pending set");
            }
        }
        if tracking {
            serve_max = serve_max.max(instructions(s0.wrapping_sub(s1).wrapping_sub(overhead)));
        }
        if tracking && (WARM_UP..WARM_UP + CYCLES).contains(&measured) {
            // the two halves, for the profile line
            let (frames_in, tick) = (t0.wrapping_sub(tm), tm.wrapping_sub(t1));
            split[measured - WARM_UP] = (instructions(frames_in), instructions(tick));
        }
        nodes.obey(&out);
        if tracking && on_mission(app.state()) {
            if (WARM_UP..WARM_UP + CYCLES).contains(&measured) {
                let n = instructions(t0.wrapping_sub(t1).wrapping_sub(overhead));
                counts[measured - WARM_UP] = n;
                // a period that answered (the node may hold a request for a quieter one)
                let answered = out.frames().any(|f| f.id() == sdo_answer_id());
                if answered {
                    sdo_periods += 1;
                    sdo_max = sdo_max.max(n);
                }
            }
            measured += 1;
        }
        if measured >= WARM_UP + CYCLES {
            break;
        }
        if started && !on_mission(app.state()) && app.state() != State::Ready {
            hprintln!("stopped: {:?}", app.cause());
            fail("the node left Tracking during the measurement");
        }
    }
    if measured < WARM_UP + CYCLES {
        hprintln!("state {:?}, cause {:?}", app.state(), app.cause());
        fail("the node did not reach Tracking");
    }
    // the stack of 1,000 more tracking periods, each one call (the measured loop above inlines
    // the App into main's frame, where painting cannot see it)
    let stack_top = stack::paint();
    for k in 0..1000 {
        let t = k as f32 * 1e-3;
        let pose = varied_pose(&mut rng, k % 4, t);
        let frames = nodes.cycle(pose, [2.0; 4], rng.range(-3.0, 3.0));
        // with the host's SDO session as above
        if k % 37 == 0 {
            od.on_request(app.ticks(), sdo_request(k / 37).data());
        }
        let (viewed, status) = one_period(
            &mut app,
            &frames,
            &mut out,
            &mut held,
            &mut routes,
            &mut view,
        );
        dictionary_turn(
            &mut od,
            viewed.then_some(&view),
            status,
            &mut held,
            app.ticks(),
            &mut routes,
        );
        nodes.obey(&out);
    }
    let stack_bytes = stack::used_below(stack_top);
    let mut frames_in: [u32; CYCLES] = core::array::from_fn(|i| split[i].0);
    let mut ticks: [u32; CYCLES] = core::array::from_fn(|i| split[i].1);
    frames_in.sort_unstable();
    ticks.sort_unstable();
    hprintln!(
        "{} profile: on_frame (the cycle's frames) median {} max {}; tick median {} max {}",
        name,
        frames_in[CYCLES / 2],
        frames_in[CYCLES - 1],
        ticks[CYCLES / 2],
        ticks[CYCLES - 1]
    );
    hprintln!(
        "{} sdo: {} measured periods sent an answer (a gain written and read, a counter, a refusal, a segmented upload), max {}; the dictionary task's turn (thread mode, outside the step) max {}",
        name,
        sdo_periods,
        sdo_max,
        serve_max
    );
    hprintln!(
        "{} start of tracking: {} instructions (the period that takes a changed set: AppConfig::from_params, checked, the controller reconfigured)",
        name,
        start_period
    );
    Measured {
        counts,
        stack_bytes,
    }
}

/// The paper circle as 256 segments of 0.5 s into the buffer the App drives next, committed.
fn upload_circle(routes: &mut firmware::mission::Routes, config: &AppConfig) {
    use controller_core::route::{Knot, RouteLimits, Segment};
    let knot = |t: f32| {
        let (r, v) = (2.5f32, 0.5f32);
        let (s, c) = controller_core::math::sin_cos(v * t / r);
        Knot {
            p: [r * c, r * s],
            v: [-v * s, v * c],
            a: [-v * v / r * c, -v * v / r * s],
        }
    };
    let limits = RouteLimits::within(&config.controller.commands);
    let mut upload = firmware::mission::Upload::new();
    if upload.begin(routes).is_err() {
        fail("a route upload did not begin");
    }
    for index in 0..firmware::mission::ROUTE_CAPACITY as u32 {
        let t = index as f32 * 0.5;
        let seg = Segment {
            index,
            duration_s: 0.5,
            start: knot(t),
            end: knot(t + 0.5),
        };
        let record = firmware::mission::encode(&seg);
        if upload.segment(routes, &record, &limits).is_err() {
            fail("a segment of the circle was refused");
        }
    }
    if upload.commit(routes, true).is_err() {
        fail("the circle's route was not committed");
    }
}

/// The ID of the node's SDO answers.
fn sdo_answer_id() -> embedded_can::Id {
    embedded_can::Id::Standard(
        embedded_can::StandardId::new(0x585).unwrap_or(embedded_can::StandardId::ZERO),
    )
}

/// The `n`-th request of a host's session with the node's SDO server, in turn: a gain
/// written (a row moving allows, checked with the whole set's checks across values), read
/// back, a counter read, a value out of range refused, and the node's name uploaded in
/// segments (initiate, then three segments).
fn sdo_request(n: usize) -> CanFrame {
    let rho_w = firmware::params::param("tuning.smc.rho_w");
    let (index, sub) = rho_w.map_or((0, 0), |p| (p.index, p.sub));
    let [i0, i1] = index.to_le_bytes();
    let value = if n % 16 < 8 { 1.0f32 } else { 1.5 };
    let [v0, v1, v2, v3] = value.to_le_bytes();
    let [h0, h1, h2, h3] = 1e6f32.to_le_bytes();
    let bytes: [u8; 8] = match n % 8 {
        0 => [0x23, i0, i1, sub, v0, v1, v2, v3],
        1 => [0x40, i0, i1, sub, 0, 0, 0, 0],
        2 => [0x40, 0x00, 0x22, 3, 0, 0, 0, 0],
        3 => [0x23, i0, i1, sub, h0, h1, h2, h3],
        4 => [0x40, 0x08, 0x10, 0, 0, 0, 0, 0],
        5 => [0x60, 0, 0, 0, 0, 0, 0, 0],
        6 => [0x70, 0, 0, 0, 0, 0, 0, 0],
        _ => [0x60, 0, 0, 0, 0, 0, 0, 0],
    };
    let id = embedded_can::StandardId::new(0x605).unwrap_or(embedded_can::StandardId::ZERO);
    CanFrame::new(id, &bytes).unwrap_or_else(|| fail("an SDO request frame"))
}

/// One control period as the board's control task runs it: the period's frames, the
/// dictionary's frame, the tick, and the view for the dictionary.
#[inline(never)]
fn one_period(
    app: &mut App,
    frames: &[CanFrame],
    out: &mut Outbox,
    held: &mut Option<CanFrame>,
    routes: &mut firmware::mission::Routes,
    view: &mut View,
) -> (bool, Option<ControllerStatus>) {
    for f in frames {
        app.on_frame(f);
    }
    if app.relay_free() {
        if let Some(f) = held.take() {
            app.relay(f);
        }
    }
    app.tick_into(out, routes);
    (app.view_into(view), app.status())
}

/// The dictionary task's turn, as the board's runs it after a control period: what the App
/// now is, its next frame (held until the control task takes it), its pending set published.
fn dictionary_turn(
    od: &mut Server,
    view: Option<&View>,
    status: Option<ControllerStatus>,
    held: &mut Option<CanFrame>,
    now: u64,
    routes: &mut firmware::mission::Routes,
) {
    if let Some(v) = view {
        od.observe(v);
    }
    if let Some(s) = status {
        od.send_status(s);
    }
    if held.is_none() {
        *held = od.serve(now, routes);
    }
    od.publish();
}

/// Each velocity law's `Controller::step` alone (controller-core, the paper's circle), over
/// 1,200 measurements on, near and far from the path with random speeds, after 200 of warm-up:
/// one line per law for tests/timing-budget.sh.
#[cfg(not(feature = "cia402"))]
fn laws(overhead: u32) {
    use controller_core::{Controller, ControllerConfig, ControllerKind, Measurement, RobotState};
    for kind in [
        ControllerKind::VfoPidSmc,
        ControllerKind::VfoSta,
        ControllerKind::VfoEso,
    ] {
        let Ok(mut c) = Controller::new(ControllerConfig::paper(kind)) else {
            fail("a law's paper configuration was refused")
        };
        let mut rng = Rng(0x2026_1214);
        let mut counts = [0u32; CYCLES];
        for k in 0..(WARM_UP + CYCLES) {
            let t = k as f32 * 1e-3;
            let pose = varied_pose(&mut rng, k % 4, t);
            let m = Measurement {
                t,
                state: RobotState {
                    x: pose.x_m,
                    y: pose.y_m,
                    theta: pose.theta_rad,
                    v_x: rng.range(-1.0, 1.0),
                    w: rng.range(-2.0, 2.0),
                    v_y: rng.range(-0.05, 0.05),
                },
                omega: [0; 4].map(|_| rng.range(-15.0, 15.0)),
            };
            let t0 = timer();
            let step = c.step(&m);
            let t1 = timer();
            if core::hint::black_box(step).outcome.is_err() {
                fail("a law's step refused its measurement");
            }
            if k >= WARM_UP {
                counts[k - WARM_UP] = instructions(t0.wrapping_sub(t1).wrapping_sub(overhead));
            }
        }
        counts.sort_unstable();
        hprintln!(
            "law {} instructions: min={} median={} max={}",
            kind.name(),
            counts[0],
            counts[CYCLES / 2],
            counts[CYCLES - 1]
        );
    }
}

/// The route's cursor alone (`Cursor::next`: the reference now and one period on) over the
/// paper circle as half-second segments, 1,200 periods after 200 of warm-up (two segment
/// changes among them), against `reference` of the closed form: one line for the profile.
fn cursor(overhead: u32) {
    use controller_core::route::Cursor;
    use controller_core::trajectory::{reference, Path};
    let config = AppConfig::paper();
    let mut routes = firmware::mission::Routes::new();
    upload_circle(&mut routes, &config);
    routes.take_commit();
    let Some(mut c) = Cursor::start(routes.active(), 1.0, 1e-3) else {
        fail("the circle's route holds no segment")
    };
    let (mut route_counts, mut closed) = ([0u32; CYCLES], [0u32; CYCLES]);
    for k in 0..(WARM_UP + CYCLES) {
        let t0 = timer();
        let r = c.next(routes.active(), 0.05);
        let t1 = timer();
        let e = reference(&Path::PAPER_CIRCLE, 0.05, k as f32 * 1e-3);
        let t2 = timer();
        core::hint::black_box((r, e));
        if k >= WARM_UP {
            route_counts[k - WARM_UP] = instructions(t0.wrapping_sub(t1).wrapping_sub(overhead));
            closed[k - WARM_UP] = instructions(t1.wrapping_sub(t2).wrapping_sub(overhead));
        }
    }
    route_counts.sort_unstable();
    closed.sort_unstable();
    hprintln!(
        "reference: route cursor min={} median={} max={}; the closed-form circle median={} max={}",
        route_counts[0],
        route_counts[CYCLES / 2],
        route_counts[CYCLES - 1],
        closed[CYCLES / 2],
        closed[CYCLES - 1]
    );
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("timing-budget: panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        core::hint::spin_loop();
    }
}
