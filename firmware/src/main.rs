//! The controller node on the NUCLEO-G474RE (STM32G474RE, Cortex-M4F at 170 MHz).
//!
//! - FDCAN1 at 1 Mbit/s (PA11 RX, PA12 TX) to a CAN transceiver; with the `cia402` feature
//!   (CiA 402 drives, two on each bus) FDCAN2 too (PB12 RX, PB13 TX), to a second one.
//! - The control loop: a task on an interrupt executor at the highest priority, woken every
//!   1 ms by embassy-time's hardware timer (TIM2). Each tick drains the receive queue into
//!   `App::on_frame`, tells the App each FDCAN's error state and the receive queue's
//!   overflows, runs `App::tick`, hands its frames to the mailboxes without waiting
//!   (`App::transmit`: a frame no mailbox takes is dropped and counted, as is one pushed out),
//!   counts a deadline overrun when the tick ends after its period, and pets the watchdog.
//! - At boot the reset flags (RCC_CSR) say why the MCU started; the App keeps it with its
//!   link counts (`App::link`).
//! - Reception: the FDCAN RX-FIFO interrupt wakes a thread-mode task that moves frames into a
//!   fixed-capacity queue (no heap); a full queue drops the frame and counts it.
//! - The node's object dictionary (`firmware::od::Server`): a thread-mode task below the
//!   control task. The receive task routes the SDO requests (0x605) to it; it serves them,
//!   runs its jobs (decoding, encoding, saving a set in bank 2), encodes the 1 Hz link health
//!   (ControllerHealth) and queues each frame, which the control task sends in a quiet
//!   period. The control task tells it its state and counters (`App::view_into`) and copies its
//!   pending set only at a start of tracking: no SDO work and no health encoding in the
//!   control step. At boot: the set stored in bank 2, or the compiled-in one.
//! - A panic logs over defmt/RTT and resets the MCU; the drives' command watchdogs zero their
//!   torques meanwhile. A stalled loop is reset by the watchdog after 20 ms.
//!
//! On any other target this file is a program that says so: build it with
//! `cargo build --release -p firmware --target thumbv7em-none-eabihf`, or run `firmware-host`.
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod mcu {
    use core::sync::atomic::{AtomicU32, Ordering};

    use can_protocol::canopen::layout::Bus;
    use core::task::Poll;
    use defmt_rtt as _;
    use embassy_executor::{Executor, InterruptExecutor, Spawner};

    use can_protocol::{BusState, ControllerStatus, ResetCause};
    use core::cell::{Cell, RefCell};
    use embassy_stm32::can::enums::BusErrorMode;
    use embassy_stm32::can::{self, CanRx, CanTx, Frame, Properties};
    use embassy_stm32::flash::{Blocking, Flash};
    use embassy_stm32::interrupt::{self, InterruptExt, Priority};
    #[cfg(feature = "cia402")]
    use embassy_stm32::peripherals::FDCAN2;
    use embassy_stm32::peripherals::{FDCAN1, IWDG};
    use embassy_stm32::rcc::{self, mux};
    use embassy_stm32::time::Hertz;
    use embassy_stm32::wdg::IndependentWatchdog;
    use embassy_stm32::{bind_interrupts, Config};
    use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex;
    use embassy_sync::blocking_mutex::Mutex;
    use embassy_sync::channel::Channel;
    use embassy_sync::signal::Signal;
    use embassy_time::{Duration, Instant, Ticker};
    use embedded_can::Frame as _;
    use firmware::mission::{RouteAccess, Routes};
    use firmware::od::{Published, Server, View};
    use firmware::params::NodeParams;
    use firmware::store::SetStore;
    use firmware::{App, AppConfig, Outbox, Sent, TrySend};
    use static_cell::StaticCell;

    bind_interrupts!(struct Irqs {
        FDCAN1_IT0 => can::IT0InterruptHandler<FDCAN1>;
        FDCAN1_IT1 => can::IT1InterruptHandler<FDCAN1>;
    });

    #[cfg(feature = "cia402")]
    bind_interrupts!(struct Irqs2 {
        FDCAN2_IT0 => can::IT0InterruptHandler<FDCAN2>;
        FDCAN2_IT1 => can::IT1InterruptHandler<FDCAN2>;
    });

    /// The node's configuration: native drives, or with the `cia402` feature CiA 402 drives
    /// set up as `firmware::Cia402Config::DEFAULT` says (gear ratio, units, torque limit).
    fn config() -> AppConfig {
        #[cfg(feature = "cia402")]
        let profile = firmware::params::ProfileKind::Cia402;
        #[cfg(not(feature = "cia402"))]
        let profile = firmware::params::ProfileKind::Native;
        AppConfig::from_params(&firmware::params::NodeParams {
            profile,
            ..firmware::params::NodeParams::DEFAULT
        })
    }

    /// One FDCAN's transmit half and its status registers.
    struct Fdcan {
        tx: CanTx<'static>,
        properties: Properties,
    }

    impl TrySend for Fdcan {
        /// One poll of embassy's write: ready when a mailbox took the frame (maybe pushing a
        /// lower-priority one out), pending when none could; the pending future is dropped
        /// with nothing queued, so the control task never waits on the bus.
        fn try_send(&mut self, f: &can_protocol::CanFrame) -> Sent {
            let Some(frame) = <Frame as embedded_can::Frame>::new(f.id(), f.data()) else {
                return Sent::Refused;
            };
            match embassy_futures::poll_once(self.tx.write(&frame)) {
                Poll::Ready(None) => Sent::Queued,
                Poll::Ready(Some(out)) => Sent::PushedOut(*out.id()),
                Poll::Pending => Sent::Refused,
            }
        }
    }

    impl Fdcan {
        fn state(&self) -> BusState {
            match self.properties.bus_error_mode() {
                BusErrorMode::ErrorActive => BusState::ErrorActive,
                BusErrorMode::ErrorPassive => BusState::ErrorPassive,
                BusErrorMode::BusOff => BusState::BusOff,
            }
        }
    }

    /// The buses: FDCAN1, and FDCAN2 with CiA 402 drives.
    struct Transmit {
        fdcan1: Fdcan,
        #[cfg(feature = "cia402")]
        fdcan2: Fdcan,
    }

    /// Why the MCU started, from RCC_CSR's reset flags (then cleared, so the next reset's
    /// flags stand alone). The watchdog first: a stalled loop is what this must tell.
    fn reset_cause() -> ResetCause {
        // RCC_CSR (RM0440 7.4.29): RCC at 0x4002_1000, CSR at +0x94; embassy-stm32 keeps its
        // PAC private, so the one register is read and written here.
        const RCC_CSR: *mut u32 = 0x4002_1094 as *mut u32;
        const RMVF: u32 = 1 << 23;
        let flag = |csr: u32, bit: u32| csr & (1 << bit) != 0;
        // SAFETY: an aligned device register of this chip, read once at boot before any
        // driver touches RCC; writing RMVF clears the reset flags and nothing else.
        let csr = unsafe { core::ptr::read_volatile(RCC_CSR) };
        let cause = if flag(csr, 29) {
            ResetCause::Watchdog // IWDGRSTF
        } else if flag(csr, 28) {
            ResetCause::Software // SFTRSTF
        } else if flag(csr, 27) {
            ResetCause::PowerOn // BORRSTF: power-on and brown-out
        } else if flag(csr, 26) {
            ResetCause::Pin // PINRSTF
        } else {
            ResetCause::Other
        };
        // SAFETY: as above.
        unsafe { core::ptr::write_volatile(RCC_CSR, csr | RMVF) };
        cause
    }

    /// Control period.
    const PERIOD: Duration = Duration::from_micros(1000);
    /// Frames received between two ticks: 4 feedbacks, pose, yaw rate and some heartbeats
    /// per period at the schedule's rates; 64 leaves room for bursts.
    static RX_QUEUE: Channel<CriticalSectionRawMutex, Frame, 64> = Channel::new();
    static RX_OVERFLOWS: AtomicU32 = AtomicU32::new(0);
    static CONTROL_EXECUTOR: InterruptExecutor = InterruptExecutor::new();
    static THREAD_EXECUTOR: StaticCell<Executor> = StaticCell::new();
    /// SDO requests from the receive tasks to the dictionary task, and those a full queue
    /// dropped. A client waits for each answer; 4 absorb a burst.
    static SDO_REQUESTS: Channel<CriticalSectionRawMutex, Frame, 4> = Channel::new();
    static SDO_DROPPED: AtomicU32 = AtomicU32::new(0);
    /// The dictionary's next frame (an SDO answer, the link health), for the control task to
    /// send.
    static RELAYED: Channel<CriticalSectionRawMutex, can_protocol::CanFrame, 1> = Channel::new();
    /// The App's state and counters, for the dictionary (`App::view_into`, 10 Hz and on
    /// changes), written in place by the control task, and whether the dictionary has yet to
    /// take them (a copy of 168 bytes under the critical section, in thread mode).
    static VIEW: Mutex<CriticalSectionRawMutex, RefCell<(View, bool)>> =
        Mutex::new(RefCell::new((View::BOOT, false)));
    /// The App's 10 Hz status, for the dictionary to encode (`App::status`).
    static STATUS: Signal<CriticalSectionRawMutex, ControllerStatus> = Signal::new();
    /// The dictionary's pending set, as it last published it, copied by the control task at a
    /// start of tracking.
    static PENDING: Mutex<CriticalSectionRawMutex, Cell<Published>> =
        Mutex::new(Cell::new(Published {
            set: NodeParams::DEFAULT,
            generation: 0,
        }));
    /// The route buffers (16 KiB), shared by the dictionary (which fills one) and the control
    /// task (which drives the other): each call takes the critical section for a copy or an
    /// index, never for a segment's checks (`firmware::mission`).
    static ROUTES: Mutex<CriticalSectionRawMutex, RefCell<Routes>> =
        Mutex::new(RefCell::new(Routes::new()));

    /// [`ROUTES`], locked for each call.
    struct BoardRoutes;

    impl RouteAccess for BoardRoutes {
        fn with<R>(&mut self, f: impl FnOnce(&mut Routes) -> R) -> R {
            ROUTES.lock(|r| f(&mut r.borrow_mut()))
        }
    }

    /// The parameter store's two 2 KiB pages at the start of bank 2 (0x0804_0000). The code
    /// runs from bank 1 (memory.x, dual-bank mode): a page erase in bank 2 does not stall bank
    /// 1's instruction fetches (read-while-write), and embassy's whole-flash blocking calls
    /// take no critical section (its region types do, for each page erase: some 20 ms with
    /// every interrupt off), so the control task preempts the dictionary task throughout.
    struct Bank2 {
        flash: Flash<'static, Blocking>,
    }

    /// Bank 2, as an offset from the flash's start, and the store's size.
    const STORE_AT: u32 = 0x4_0000;
    const STORE_PAGES: u32 = 2;
    const PAGE: u32 = 2048;

    impl embedded_storage_async::nor_flash::ErrorType for Bank2 {
        type Error = embassy_stm32::flash::Error;
    }

    impl embedded_storage_async::nor_flash::ReadNorFlash for Bank2 {
        const READ_SIZE: usize = 1;
        async fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
            self.flash.blocking_read(STORE_AT + offset, bytes)
        }
        fn capacity(&self) -> usize {
            (STORE_PAGES * PAGE) as usize
        }
    }

    impl embedded_storage_async::nor_flash::NorFlash for Bank2 {
        const WRITE_SIZE: usize = 8;
        const ERASE_SIZE: usize = PAGE as usize;
        async fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
            self.flash.blocking_erase(STORE_AT + from, STORE_AT + to)
        }
        async fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
            self.flash.blocking_write(STORE_AT + offset, bytes)
        }
    }

    /// The control executor runs in this (otherwise unused) interrupt's handler; the vector
    /// table finds it by name, as bind_interrupts! does for the FDCAN handlers.
    #[no_mangle]
    unsafe extern "C" fn UART4() {
        // SAFETY: the handler of the interrupt the executor was started on.
        unsafe { CONTROL_EXECUTOR.on_interrupt() }
    }

    /// 24 MHz HSE crystal (X3 on the NUCLEO) -> PLL: /6 x85 /2 = 170 MHz SYSCLK; FDCAN
    /// clocked from the HSE, 24 time quanta per bit at 1 Mbit/s.
    fn clocks() -> Config {
        let mut config = Config::default();
        config.rcc.hse = Some(rcc::Hse {
            freq: Hertz(24_000_000),
            mode: rcc::HseMode::Oscillator,
        });
        config.rcc.pll = Some(rcc::Pll {
            source: rcc::PllSource::HSE,
            prediv: rcc::PllPreDiv::DIV6,
            mul: rcc::PllMul::MUL85,
            divp: None,
            divq: None,
            divr: Some(rcc::PllRDiv::DIV2),
        });
        config.rcc.sys = rcc::Sysclk::PLL1_R;
        config.rcc.boost = true;
        config.rcc.mux.fdcansel = mux::Fdcansel::HSE;
        config
    }

    #[cortex_m_rt::entry]
    fn main() -> ! {
        let cause = reset_cause();
        let p = embassy_stm32::init(clocks());
        defmt::info!("controller node: booting after {}", cause);

        let mut can = can::CanConfigurator::new(p.FDCAN1, p.PA11, p.PA12, Irqs);
        can.set_bitrate(1_000_000);
        let (tx, rx, properties) = can.start(can::OperatingMode::NormalOperationMode).split();
        #[cfg(feature = "cia402")]
        let (tx2, rx2) = {
            let mut can2 = can::CanConfigurator::new(p.FDCAN2, p.PB12, p.PB13, Irqs2);
            can2.set_bitrate(1_000_000);
            let (tx2, rx2, properties2) =
                can2.start(can::OperatingMode::NormalOperationMode).split();
            (
                Fdcan {
                    tx: tx2,
                    properties: properties2,
                },
                rx2,
            )
        };
        let transmit = Transmit {
            fdcan1: Fdcan { tx, properties },
            #[cfg(feature = "cia402")]
            fdcan2: tx2,
        };

        // The parameter set, before the watchdog runs: the stored one if it is whole, of this
        // build's table and valid, else the compiled-in defaults.
        let base = config().params;
        let mut store = match SetStore::new(
            Bank2 {
                flash: Flash::new_blocking(p.FLASH),
            },
            0..STORE_PAGES * PAGE,
        ) {
            Some(store) => store,
            None => defmt::panic!("the parameter store's range is not whole pages"),
        };
        let (set, source) = embassy_futures::block_on(firmware::store::boot_set(&mut store, &base));
        defmt::info!("parameters: {}", defmt::Debug2Format(&source));

        PENDING.lock(|c| c.set(Published { set, generation: 0 }));
        let mut watchdog = IndependentWatchdog::new(p.IWDG, 20_000);
        watchdog.unleash();

        interrupt::UART4.set_priority(Priority::P0);
        let control_spawner = CONTROL_EXECUTOR.start(interrupt::UART4);
        match control(transmit, watchdog, cause, set) {
            Ok(token) => control_spawner.spawn(token),
            Err(_) => defmt::panic!("control task already running"),
        }
        THREAD_EXECUTOR
            .init(Executor::new())
            .run(|spawner: Spawner| {
                match dictionary(Server::new(set, source, "NUCLEO-G474RE"), store) {
                    Ok(token) => spawner.spawn(token),
                    Err(_) => defmt::panic!("dictionary task already running"),
                }
                match receive(rx) {
                    Ok(token) => spawner.spawn(token),
                    Err(_) => defmt::panic!("receive task already running"),
                }
                #[cfg(feature = "cia402")]
                match receive(rx2) {
                    Ok(token) => spawner.spawn(token),
                    Err(_) => defmt::panic!("FDCAN2's receive task already running"),
                }
            })
    }

    /// Frames from an FDCAN RX FIFO into the control task's queue, SDO requests into the
    /// dictionary's (one task per bus; the application does not need to know which bus a
    /// frame came on: node IDs tell the drives apart).
    #[embassy_executor::task(pool_size = 2)]
    async fn receive(mut rx: CanRx<'static>) {
        let sdo = embedded_can::StandardId::new(firmware::od::SDO_REQUEST_ID)
            .map(embedded_can::Id::Standard);
        loop {
            match rx.read().await {
                Ok(envelope) if Some(envelope.frame.id()) == sdo.as_ref() => {
                    if SDO_REQUESTS.try_send(envelope.frame).is_err() {
                        SDO_DROPPED.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Ok(envelope) => {
                    if RX_QUEUE.try_send(envelope.frame).is_err() {
                        RX_OVERFLOWS.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(e) => defmt::warn!("CAN bus error: {}", e),
            }
        }
    }

    /// The object dictionary, in thread mode below the control task, once a period: the
    /// requests, what the App now is, its next frame (the 1 Hz link health or an SDO answer,
    /// held until the control task has taken the last), the job it leaves (decoding, encoding,
    /// saving and restoring a set in bank 2: a save waits here on the flash, preempted by the
    /// control task throughout), and its pending set published when it changed. Its clock is
    /// the control period's.
    #[embassy_executor::task]
    async fn dictionary(mut od: Server, mut store: SetStore<Bank2>) {
        let mut ticker = Ticker::every(PERIOD);
        let mut held: Option<can_protocol::CanFrame> = None;
        loop {
            ticker.next().await;
            let now = Instant::now().as_micros() / PERIOD.as_micros();
            while let Ok(frame) = SDO_REQUESTS.try_receive() {
                od.on_request(now, frame.data());
            }
            od.count_dropped(SDO_DROPPED.swap(0, Ordering::Relaxed));
            let fresh = VIEW.lock(|v| {
                let (view, fresh) = &mut *v.borrow_mut();
                core::mem::take(fresh).then_some(*view)
            });
            if let Some(view) = fresh {
                od.observe(&view);
            }
            if let Some(status) = STATUS.try_take() {
                od.send_status(status);
            }
            if held.is_none() {
                held = od.serve(now, &mut BoardRoutes);
            }
            if let Some(frame) = held {
                if RELAYED.try_send(frame).is_ok() {
                    held = None;
                }
            }
            firmware::store::run_job(&mut od, &mut store).await;
            if let Some(published) = od.publish() {
                PENDING.lock(|c| c.set(published));
            }
        }
    }

    /// The fixed-rate control loop: measure (drain the queue), decide (`App::tick`), act
    /// (send its frames).
    #[embassy_executor::task]
    async fn control(
        mut tx: Transmit,
        mut watchdog: IndependentWatchdog<'static, IWDG>,
        cause: ResetCause,
        set: NodeParams,
    ) {
        let mut app = App::new(AppConfig::from_params(&set));
        app.set_reset_cause(cause);
        let mut out = Outbox::default();
        let mut ticker = Ticker::every(PERIOD);
        let mut state = app.state();
        loop {
            ticker.next().await;
            let deadline = Instant::now() + PERIOD;
            while let Ok(frame) = RX_QUEUE.try_receive() {
                app.on_frame(&frame);
            }
            app.record_rx_overflows(RX_OVERFLOWS.swap(0, Ordering::Relaxed));
            app.on_bus_state(Bus::Fdcan1, tx.fdcan1.state());
            #[cfg(feature = "cia402")]
            app.on_bus_state(Bus::Fdcan2, tx.fdcan2.state());
            if app.wants_set() {
                app.offer_set(&PENDING.lock(Cell::get));
            }
            if app.relay_free() {
                if let Ok(frame) = RELAYED.try_receive() {
                    app.relay(frame);
                }
            }
            app.tick_into(&mut out, &mut BoardRoutes);
            app.transmit(&out, Bus::Fdcan1, &mut tx.fdcan1);
            #[cfg(feature = "cia402")]
            app.transmit(&out, Bus::Fdcan2, &mut tx.fdcan2);
            VIEW.lock(|v| {
                let (view, fresh) = &mut *v.borrow_mut();
                *fresh |= app.view_into(view);
            });
            if let Some(status) = app.status() {
                STATUS.signal(status);
            }
            if Instant::now() > deadline {
                app.record_overruns(1);
            }
            if app.state() != state {
                state = app.state();
                defmt::info!(
                    "state {} (cause {}), rx overflows {}, tx refused {}",
                    state.name(),
                    app.cause(),
                    app.link().rx_overflows,
                    app.link().tx.refused_total()
                );
            }
            watchdog.pet();
        }
    }

    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo) -> ! {
        defmt::error!("panic: {}", defmt::Display2Format(info));
        cortex_m::peripheral::SCB::sys_reset()
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "firmware: this is the STM32G474 binary. Build it with \
         `cargo build --release -p firmware --target thumbv7em-none-eabihf` (or `cargo run \
         --release` inside firmware/ to flash it), or run the Linux twin: \
         `cargo run --release -p firmware-host -- --can vcan0`."
    );
    std::process::exit(2);
}
