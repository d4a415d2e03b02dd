//! Device emulators: the other end of each driver's link, for labs and end-to-end tests without
//! hardware.
//!
//! Each emulator speaks the device's protocol on the transport the real device uses (a
//! [`ByteStream`](crate::ByteStream): the master of [`SerialPort::pty_pair`](crate::SerialPort::pty_pair),
//! whose slave the driver opens by path, or a [`MemoryPipe`](crate::MemoryPipe); a
//! [`CanBus`](crate::can::CanBus); a UDP socket on 127.0.0.1), takes what it reports from a
//! caller-provided [`Source`] of truth each time it sends, and has fault switches.
//!
//! | emulator | emulates | faults |
//! |---|---|---|
//! | [`Vn100Emulator`] | a VN-100: `$VNRRG` 1/3/4/6/7/75, `$VNWRG` 6/7/75, `$VNASY`, `$VNERR`, ASCII and binary async output | unplug, garbage, bad checksums, silence |
//! | [`SlcanAdapterEmulator`] | a Lawicel SLCAN adapter bridging a byte stream to a [`CanBus`](crate::can::CanBus) | bus-off, unplug, garbage |
//! | [`AkDriveEmulator`] | an AK drive in MIT mode on a CAN bus ([`AkEmulator`](crate::ak::AkEmulator)) driven by a [`MotorPlant`] | those of [`AkEmulator`](crate::ak::AkEmulator): silence, error code, temperature |
//! | [`NetFtServer`] | a Net F/T's RDT server on 127.0.0.1 | lost datagrams, status bits, silence |
//! | [`LoadCellStreamEmulator`] | an amplifier printing lines on a byte stream ([`LineOutput`]) or sending a CAN field ([`CanOutput`]) | garbage, silence, unplug |
//!
//! ```text
//! Source (closure / SharedValue) --sample(now)--> emulator.poll(now) --bytes/frames/datagrams--> driver
//!                                                  ^ fault switches           <--commands--
//! EmulatorThread::spawn(emulator, period): poll on a thread until stopped, dropped, or the limit
//! ```
//!
//! Each emulator's module says what it emulates and what it does not; the types are also
//! re-exported here. Every emulator is polled: [`Emulate::poll`] takes `now` (any monotonic time base the caller
//! keeps; only differences matter), does what is due without waiting and returns. It fails only
//! when the emulator cannot go on (its stream unplugged or gone): a thread then ends. Emulators
//! allocate when they answer (they are not on the control path); outputs are bounded per poll.
//!
//! Limits common to all: timing follows the poll (a thread polling every millisecond sends a
//! 100 Hz output within about a millisecond of its period, not with a device's crystal
//! accuracy); a serial port's baud rate is not enforced (a pseudo-terminal carries any rate), so
//! `$VNERR` 12 (insufficient baud rate) and byte-time effects are not emulated.

use core::time::Duration;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

use crate::can::CanError;

pub mod ak;
pub mod loadcell;
pub mod netft;
pub mod slcan;
pub mod vn100;

pub use ak::{AkDriveEmulator, MotorPlant};
pub use loadcell::{CanOutput, LineOutput, LoadCellFaults, LoadCellOutput, LoadCellStreamEmulator};
pub use netft::{NetFtFaults, NetFtServer, NetFtServerConfig, NetFtServerStats};
pub use slcan::{SlcanAdapterConfig, SlcanAdapterEmulator, SlcanAdapterStats, SlcanFaults};
pub use vn100::{Vn100Emulator, Vn100EmulatorConfig, Vn100EmulatorStats, Vn100Faults};

/// Where an emulator takes what it reports: the truth at `now`. Closures `FnMut(Duration) -> T`
/// are sources; so is a [`SharedValue`].
pub trait Source<T> {
    /// The value at `now` (the time the emulator was polled with).
    fn sample(&mut self, now: Duration) -> T;
}

impl<T, F: FnMut(Duration) -> T> Source<T> for F {
    fn sample(&mut self, now: Duration) -> T {
        self(now)
    }
}

/// A value shared between a test (or a simulator) and an emulator on another thread: the test
/// sets it, the emulator reports it. Cloning shares it.
#[derive(Debug, Default)]
pub struct SharedValue<T>(Arc<Mutex<T>>);

impl<T> Clone for SharedValue<T> {
    fn clone(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

impl<T: Clone> SharedValue<T> {
    /// A value starting at `value`.
    pub fn new(value: T) -> Self {
        Self(Arc::new(Mutex::new(value)))
    }

    /// Replaces it.
    pub fn set(&self, value: T) {
        *lock(&self.0) = value;
    }

    /// The present value.
    pub fn get(&self) -> T {
        lock(&self.0).clone()
    }
}

impl<T: Clone> Source<T> for SharedValue<T> {
    fn sample(&mut self, _now: Duration) -> T {
        self.get()
    }
}

/// A poisoned lock still holds a usable value here (an emulator's state or a test value).
fn lock<T: ?Sized>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Why an emulator stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// Its unplug switch was thrown: the stream is closed.
    #[error("the emulated device is unplugged")]
    Unplugged,
    /// Its stream or socket failed (the driver's end closed).
    #[error("the emulated device's link failed: {0:?}")]
    Io(io::ErrorKind),
    /// Its CAN bus failed in a way it cannot go on from.
    #[error("the emulated device's CAN bus: {0}")]
    Can(CanError),
}

impl From<io::Error> for EmulatorError {
    fn from(e: io::Error) -> Self {
        Self::Io(e.kind())
    }
}

/// A configuration an emulator cannot hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("emulator setting {field} must be {expected}")]
pub struct ConfigError {
    /// The field.
    pub field: &'static str,
    /// Its domain.
    pub expected: &'static str,
}

/// Writes `bytes`, or drops them when the host does not take them in time (a full pty or
/// serial buffer: nobody is reading), counting them in `dropped`: a device's output does not
/// wait for its host. Other errors (the host end closed) are errors.
pub(crate) fn write_or_drop(
    stream: &mut impl crate::ByteStream,
    bytes: &[u8],
    dropped: &mut u64,
) -> Result<(), EmulatorError> {
    match stream.write_all(bytes) {
        Ok(()) => Ok(()),
        Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => {
            *dropped += 1;
            Ok(())
        }
        Err(e) => Err(e.into()),
    }
}

/// A polled device emulator.
pub trait Emulate {
    /// Does what is due at `now` without waiting: answers what arrived, sends what is due.
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError>;
}

/// Deterministic garbage: bytes of a xorshift generator, never `$`, `\r`, `\n`, so garbage alone
/// does not frame a message of any protocol here (`0xFA`, the VN-100 binary sync, is avoided too).
#[derive(Debug, Clone)]
pub(crate) struct Garbage {
    state: u32,
    pending: Vec<u8>,
}

impl Garbage {
    pub(crate) fn new() -> Self {
        Self { state: 0x9E37_79B9, pending: Vec::new() }
    }

    /// Queues `n` garbage bytes for the next write.
    pub(crate) fn queue(&mut self, n: usize) {
        for _ in 0..n {
            let byte = loop {
                self.state ^= self.state << 13;
                self.state ^= self.state >> 17;
                self.state ^= self.state << 5;
                let b = (self.state >> 24) as u8;
                if !matches!(b, b'$' | b'\r' | b'\n' | 0xFA) {
                    break b;
                }
            };
            self.pending.push(byte);
        }
    }

    /// Queues bytes as they are.
    pub(crate) fn queue_bytes(&mut self, bytes: &[u8]) {
        self.pending.extend_from_slice(bytes);
    }

    /// The queued bytes, emptying the queue.
    pub(crate) fn take(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.pending)
    }
}

/// When a periodic output is next due.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Schedule {
    next: Option<Duration>,
}

impl Schedule {
    /// Restarts: the next [`Schedule::due`] fires at once.
    pub(crate) fn restart(&mut self) {
        self.next = None;
    }

    /// How many outputs of `period` are due at `now` (at most `max`); a schedule more than `max`
    /// periods behind (a stalled poll) starts again from `now` instead of bursting.
    pub(crate) fn due(&mut self, now: Duration, period: Duration, max: u32) -> u32 {
        if period.is_zero() {
            return 0;
        }
        let next = *self.next.get_or_insert(now);
        if now < next {
            return 0;
        }
        let mut n = 0;
        let mut t = next;
        while t <= now && n < max {
            t += period;
            n += 1;
        }
        self.next = Some(if t <= now { now + period } else { t });
        n
    }
}

/// An emulator polled on its own thread: see [`EmulatorThread::spawn`]. Dropping it stops the
/// thread and waits for it (at most one poll and one period).
#[derive(Debug)]
pub struct EmulatorThread<E> {
    emulator: Arc<Mutex<E>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Option<EmulatorError>>>,
}

impl<E: Emulate + Send + 'static> EmulatorThread<E> {
    /// Polls `emulator` every `period` (with the time since this call) until stopped, dropped,
    /// or the emulator fails. `Err` if the OS cannot start a thread.
    pub fn spawn(emulator: E, period: Duration) -> io::Result<Self> {
        Self::spawn_limited(emulator, period, None)
    }

    /// The same, ending by itself once `limit` has passed (`None`: no limit).
    pub fn spawn_limited(emulator: E, period: Duration, limit: Option<Duration>) -> io::Result<Self> {
        let emulator = Arc::new(Mutex::new(emulator));
        let stop = Arc::new(AtomicBool::new(false));
        let (shared, stop_flag) = (Arc::clone(&emulator), Arc::clone(&stop));
        let thread = std::thread::Builder::new().name("exo-emulator".to_owned()).spawn(move || {
            let started = Instant::now();
            while !stop_flag.load(Ordering::Relaxed) {
                let now = started.elapsed();
                if limit.is_some_and(|l| now >= l) {
                    return None;
                }
                if let Err(e) = lock(&shared).poll(now) {
                    return Some(e);
                }
                std::thread::sleep(period);
            }
            None
        })?;
        Ok(Self { emulator, stop, thread: Some(thread) })
    }
}

impl<E> EmulatorThread<E> {
    /// Runs `f` on the emulator between two polls: flip a fault switch, read its counters.
    pub fn with<R>(&self, f: impl FnOnce(&mut E) -> R) -> R {
        f(&mut lock(&self.emulator))
    }

    /// Whether the thread is still polling.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the thread, waits for it, and says why it had ended (`None`: stopped, or limit).
    pub fn stop(&mut self) -> Option<EmulatorError> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok().flatten())
    }
}

impl<E> Drop for EmulatorThread<E> {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_schedule_fires_per_period_and_does_not_burst_after_a_stall() {
        let ms = Duration::from_millis;
        let mut s = Schedule::default();
        assert_eq!(s.due(ms(100), ms(10), 4), 1, "at once");
        assert_eq!(s.due(ms(105), ms(10), 4), 0);
        assert_eq!(s.due(ms(110), ms(10), 4), 1);
        assert_eq!(s.due(ms(131), ms(10), 4), 2, "120 and 130");
        assert_eq!(s.due(ms(1000), ms(10), 4), 4, "bounded");
        assert_eq!(s.due(ms(1005), ms(10), 4), 0, "restarted from the stall");
        assert_eq!(s.due(ms(1010), ms(10), 4), 1);
    }

    #[test]
    fn garbage_never_frames_a_message() {
        let mut g = Garbage::new();
        g.queue(10_000);
        let bytes = g.take();
        assert_eq!(bytes.len(), 10_000);
        assert!(!bytes.iter().any(|b| matches!(b, b'$' | b'\r' | b'\n' | 0xFA)));
        assert!(g.take().is_empty());
    }
}
