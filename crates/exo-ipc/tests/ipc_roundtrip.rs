//! The state and command services end to end over iceoryx2 shared memory, in one process: a
//! synthetic controller thread ticks at 100 Hz through [`ControllerIpc`] the way the runtime
//! will (value checks in the IPC layer, state checks in its handler); the test is the host.
//! Each test uses its own device name, so the tests run in parallel without clashing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use exo_ipc::{
    Command, CommandClient, CommandLimits, CommandRequest, CommandServer, ControllerIpc, IpcError,
    IpcNode, LiveSettings, Refusal, RefusalReason, Reply, ServiceNames, StatePublisher, StateSample, StateSubscriber,
    shared_memory_available,
};
use exo_record::{Law, LawCode, SupervisorCode, TickRecord, fault};

const WAIT: Duration = Duration::from_secs(5);

fn names(test: &str) -> ServiceNames {
    ServiceNames::new("exo-test", &format!("rt-{test}-{}", std::process::id())).unwrap()
}

fn skip() -> bool {
    if !shared_memory_available() {
        println!("skipped: /dev/shm is not available, iceoryx2 needs POSIX shared memory");
        return true;
    }
    false
}

/// What the synthetic controller applies commands to.
struct Plant {
    record: TickRecord,
    settings: LiveSettings,
}

impl Plant {
    fn new() -> Self {
        let record = TickRecord { supervisor: SupervisorCode::Assisting as u8, law: LawCode::Mfac as u8, ..TickRecord::default() };
        Self { record, settings: LiveSettings { w_r: 0.5, constant_fraction: 0.15, ..LiveSettings::default() } }
    }

    /// The runtime's part: refuse for state reasons, else apply.
    fn apply(&mut self, command: Command) -> Reply {
        match command {
            Command::EmergencyStop => {
                self.record.supervisor = SupervisorCode::Stopped as u8;
                self.record.faults |= fault::EMERGENCY_STOP;
            }
            Command::Reset => {
                let s = self.record.supervisor;
                if s != SupervisorCode::Fault as u8 && s != SupervisorCode::Stopped as u8 {
                    return Reply::refused(RefusalReason::NotInFault);
                }
                self.record.supervisor = SupervisorCode::Assisting as u8;
                self.record.faults = 0;
            }
            Command::SetSuppression(w_r) => self.settings.w_r = w_r,
            Command::SetLaw(law) => {
                self.record.law = law.code() as u8;
                if let Law::Constant { fraction } = law {
                    self.settings.constant_fraction = fraction;
                }
            }
        }
        Reply::Accepted
    }
}

/// A controller thread: every 10 ms polls commands, then publishes the tick.
struct Controller {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Controller {
    fn start(names: ServiceNames, limits: CommandLimits) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let mut ipc = ControllerIpc::start(names, limits).unwrap();
        let thread = std::thread::spawn(move || {
            let mut plant = Plant::new();
            let start = Instant::now();
            let mut tick = 0u64;
            while !flag.load(Ordering::Relaxed) {
                ipc.poll(|c| plant.apply(c));
                let stats = ipc.stats();
                plant.settings.commands_accepted = stats.accepted;
                plant.settings.commands_refused = stats.refused;
                plant.record.tick = tick;
                plant.record.time_ns = tick * 10_000_000;
                plant.record.knee_flexion = (tick as f64 * 0.01).sin();
                assert!(ipc.publish(&plant.record, &plant.settings), "the relay fell behind");
                tick += 1;
                let next = start + Duration::from_millis(10 * tick);
                std::thread::sleep(next.saturating_duration_since(Instant::now()));
            }
            let stats = ipc.shutdown();
            assert_eq!(stats.relay_errors, 0);
            assert_eq!(stats.states_dropped, 0);
        });
        Self { stop, thread: Some(thread) }
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let result = t.join();
            if !std::thread::panicking() {
                result.expect("the controller thread failed");
            }
        }
    }
}

/// The first sample whose tick comes after the reply to a command arrived.
fn sample_after(subscriber: &StateSubscriber) -> StateSample {
    let _ = subscriber.latest().unwrap();
    subscriber.next_within(WAIT).unwrap().expect("the controller keeps publishing")
}

#[test]
fn samples_arrive_in_order_and_bit_exact() {
    if skip() {
        return;
    }
    let names = names("state");
    let _controller = Controller::start(names.clone(), CommandLimits::default());
    let node = IpcNode::new("exo-test-monitor", names).unwrap();
    let subscriber = StateSubscriber::open_within(&node, WAIT).unwrap();
    let first = subscriber.next_within(WAIT).unwrap().unwrap();
    let mut last = first;
    while last.record.tick < first.record.tick + 30 {
        let s = subscriber.next_within(WAIT).unwrap().unwrap();
        assert_eq!(s.record.tick, last.record.tick + 1, "no sample lost or reordered");
        assert_eq!(s.record.time_ns, s.record.tick * 10_000_000);
        assert_eq!(s.record.knee_flexion, (s.record.tick as f64 * 0.01).sin(), "payload bit-exact");
        last = s;
    }
    assert_eq!(last.settings.w_r, 0.5);
    assert_eq!(last.record.supervisor, SupervisorCode::Assisting as u8);
}

#[test]
fn set_w_r_is_applied_and_shows_in_the_next_sample() {
    if skip() {
        return;
    }
    let names = names("wr");
    let _controller = Controller::start(names.clone(), CommandLimits::new(0.1, 0.9, 0.3).unwrap());
    let node = IpcNode::new("exo-test-host", names).unwrap();
    let subscriber = StateSubscriber::open_within(&node, WAIT).unwrap();
    let client = CommandClient::open_within(&node, WAIT).unwrap();
    assert_eq!(sample_after(&subscriber).settings.w_r, 0.5);

    assert_eq!(client.send(CommandRequest::set_suppression(0.8), WAIT).unwrap(), Reply::Accepted);
    let s = sample_after(&subscriber);
    assert_eq!(s.settings.w_r, 0.8);
    assert_eq!((s.settings.commands_accepted, s.settings.commands_refused), (1, 0));

    // Out of the configured bounds, NaN, and a constant fraction above p_max: refused with the
    // value and bounds, and nothing changes.
    let reply = client.send(CommandRequest::set_suppression(0.95), WAIT).unwrap();
    assert_eq!(reply, Reply::Refused(Refusal { reason: RefusalReason::OutOfRange, value: 0.95, lower: 0.1, upper: 0.9 }));
    let Reply::Refused(r) = client.send(CommandRequest::set_suppression(f64::NAN), WAIT).unwrap() else {
        panic!("NaN accepted")
    };
    assert_eq!(r.reason, RefusalReason::NotFinite);
    let reply = client.send(CommandRequest::set_law(Law::Constant { fraction: 0.5 }), WAIT).unwrap();
    assert_eq!(reply, Reply::Refused(Refusal { reason: RefusalReason::OutOfRange, value: 0.5, lower: 0.0, upper: 0.3 }));
    let s = sample_after(&subscriber);
    assert_eq!(s.settings.w_r, 0.8);
    assert_eq!(s.record.law, LawCode::Mfac as u8);
    assert_eq!(s.settings.constant_fraction, 0.15);
    assert_eq!((s.settings.commands_accepted, s.settings.commands_refused), (1, 3));

    // A law change within bounds.
    let reply = client.send(CommandRequest::set_law(Law::Constant { fraction: 0.2 }), WAIT).unwrap();
    assert_eq!(reply, Reply::Accepted);
    let s = sample_after(&subscriber);
    assert_eq!((s.record.law, s.settings.constant_fraction), (LawCode::Constant as u8, 0.2));
}

#[test]
fn emergency_stop_then_reset_and_reset_refused_when_not_in_fault() {
    if skip() {
        return;
    }
    let names = names("estop");
    let _controller = Controller::start(names.clone(), CommandLimits::default());
    let node = IpcNode::new("exo-test-host", names).unwrap();
    let subscriber = StateSubscriber::open_within(&node, WAIT).unwrap();
    let client = CommandClient::open_within(&node, WAIT).unwrap();

    // Reset while assisting: refused by the runtime's handler, nothing changes.
    assert_eq!(client.send(CommandRequest::reset(), WAIT).unwrap(), Reply::refused(RefusalReason::NotInFault));
    let s = sample_after(&subscriber);
    assert_eq!((s.record.supervisor, s.record.faults), (SupervisorCode::Assisting as u8, 0));

    assert_eq!(client.send(CommandRequest::emergency_stop(), WAIT).unwrap(), Reply::Accepted);
    let s = sample_after(&subscriber);
    assert_eq!(s.record.supervisor, SupervisorCode::Stopped as u8);
    assert_eq!(s.record.faults, fault::EMERGENCY_STOP);

    assert_eq!(client.send(CommandRequest::reset(), WAIT).unwrap(), Reply::Accepted);
    let s = sample_after(&subscriber);
    assert_eq!((s.record.supervisor, s.record.faults), (SupervisorCode::Assisting as u8, 0));
}

#[test]
fn unknown_command_codes_are_refused() {
    if skip() {
        return;
    }
    let names = names("unknown");
    let _controller = Controller::start(names.clone(), CommandLimits::default());
    let node = IpcNode::new("exo-test-host", names).unwrap();
    let client = CommandClient::open_within(&node, WAIT).unwrap();
    let Reply::Refused(r) = client.send(CommandRequest { kind: 42, law: 0, value: 0.0 }, WAIT).unwrap() else {
        panic!("unknown code accepted")
    };
    assert_eq!((r.reason, r.value), (RefusalReason::UnknownCommand, 42.0));
}

#[test]
fn without_a_controller_hosts_get_a_clear_error() {
    if skip() {
        return;
    }
    let names = names("absent");
    let node = IpcNode::new("exo-test-host", names.clone()).unwrap();
    assert!(StateSubscriber::open(&node).unwrap().is_none());
    assert!(CommandClient::open(&node).unwrap().is_none());
    let e = StateSubscriber::open_within(&node, Duration::from_millis(50)).unwrap_err();
    assert!(matches!(e, IpcError::NoController { .. }));
    assert_eq!(e.to_string(), format!("no controller is serving {}", names.state()));
    let e = CommandClient::open_within(&node, Duration::from_millis(50)).unwrap_err();
    assert_eq!(e.to_string(), format!("no controller is serving {}", names.commands()));
}

#[test]
fn the_command_server_drops_a_command_nobody_waits_for_any_more() {
    if skip() {
        return;
    }
    let names = names("late");
    let node = IpcNode::new("exo-test-controller", names.clone()).unwrap();
    let _publisher = StatePublisher::create(&node).unwrap();
    let mut server = CommandServer::create(&node, CommandLimits::default()).unwrap();
    let host = IpcNode::new("exo-test-host", names.clone()).unwrap();
    let client = CommandClient::open(&host).unwrap().unwrap();

    // The controller does not poll in time: the host gives up.
    let e = client.send(CommandRequest::set_suppression(0.3), Duration::from_millis(30)).unwrap_err();
    assert_eq!(e.to_string(), format!("no reply from {} within 30ms", names.commands()));
    let mut applied = Vec::new();
    assert_eq!(server.poll(|c| { applied.push(c); Reply::Accepted }).unwrap(), 0);
    assert!(applied.is_empty(), "a command whose sender gave up was applied: {applied:?}");

    // A second controller for the same device is refused, naming the service.
    let other = IpcNode::new("exo-test-controller-2", names.clone()).unwrap();
    let e = StatePublisher::create(&other).unwrap_err();
    assert!(e.to_string().contains("is another controller running for this device?"), "{e}");
    let e = CommandServer::create(&other, CommandLimits::default()).unwrap_err();
    assert!(e.to_string().contains("is another controller running for this device?"), "{e}");
    let e = ControllerIpc::start(names.clone(), CommandLimits::default()).unwrap_err();
    let message = e.to_string();
    assert!(message.starts_with(&format!("iceoryx2 service {}: publisher creation", names.state())), "{message}");
}

#[test]
fn a_stopped_controller_is_noticed() {
    if skip() {
        return;
    }
    let names = names("gone");
    let controller = Controller::start(names.clone(), CommandLimits::default());
    let node = IpcNode::new("exo-test-host", names).unwrap();
    let subscriber = StateSubscriber::open_within(&node, WAIT).unwrap();
    let client = CommandClient::open_within(&node, WAIT).unwrap();
    assert!(subscriber.next_within(WAIT).unwrap().is_some());
    drop(controller);
    let _ = subscriber.latest().unwrap();
    assert!(subscriber.next_within(Duration::from_millis(100)).unwrap().is_none());
    let e = client.send(CommandRequest::emergency_stop(), Duration::from_millis(200)).unwrap_err();
    assert!(matches!(e, IpcError::NoController { .. }), "{e}");
}

/// Set in the child process of [`a_killed_controller_can_be_restarted_while_hosts_stay`].
const CHILD_DEVICE: &str = "EXO_IPC_TEST_CHILD_DEVICE";

/// Not a test of its own: the controller process that the test below kills with SIGKILL.
#[test]
#[ignore = "run as a child process by a_killed_controller_can_be_restarted_while_hosts_stay"]
fn child_controller() {
    let Ok(device) = std::env::var(CHILD_DEVICE) else {
        return;
    };
    let mut ipc = ControllerIpc::start(ServiceNames::new("exo-test", &device).unwrap(), CommandLimits::default()).unwrap();
    let mut record = TickRecord::default();
    loop {
        record.tick += 1;
        ipc.publish(&record, &LiveSettings::default());
        ipc.poll(|_| Reply::Accepted);
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_killed_controller_can_be_restarted_while_hosts_stay() {
    if skip() {
        return;
    }
    let names = names("killed");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_controller", "--ignored", "--nocapture"])
        .env(CHILD_DEVICE, names.device())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let node = IpcNode::new("exo-test-host", names.clone()).unwrap();
    let subscriber = StateSubscriber::open_within(&node, WAIT).unwrap();
    let client = CommandClient::open_within(&node, WAIT).unwrap();
    assert!(subscriber.next_within(WAIT).unwrap().is_some(), "the child controller publishes");
    child.kill().unwrap(); // SIGKILL: no clean-up in the child
    child.wait().unwrap();

    // The host still holds both services open; a new controller for the device starts anyway
    // (iceoryx2 removes the dead node's ports when a node is created) and serves the host.
    let _controller = Controller::start(names, CommandLimits::default());
    let _ = subscriber.latest().unwrap();
    let s = subscriber.next_within(WAIT).unwrap().expect("the restarted controller reaches the old subscriber");
    assert_eq!(s.settings.w_r, 0.5, "a sample of the new controller");
    assert_eq!(client.send(CommandRequest::set_suppression(0.25), WAIT).unwrap(), Reply::Accepted);
}
