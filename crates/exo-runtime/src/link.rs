//! The hand-off between the two loops: the 100 Hz control tick publishes its
//! [`TickOutput`] (F_ref, motor enable, velocity feedforward) and the 1 kHz force loop
//! publishes its latest load-cell and drive readings, its fault bits and the plant's energy
//! meter, each through a sequence lock made of atomics. Neither side ever blocks, allocates or
//! waits for the other: a reader that races a writer retries the few loads, at most
//! [`MAX_READ_ATTEMPTS`] times (a writer pre-empted mid-write by a higher-priority reader on
//! the same CPU would otherwise keep it spinning for ever), then reports nothing and the caller
//! keeps its last reading, which ages into a stale one the checks act on; a writer never
//! waits. The same link joins the loops when they run on two threads
//! ([`crate::runner`], real-time pace) and when one thread steps them in lock-step, so both
//! executors run the same code. No equation of its own.

use core::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering, fence};
use core::time::Duration;

use exo_hal::{ActuatorState, FaultFlags};

use crate::checks::{Reading, error_of_status, status_code};
use crate::tick::TickOutput;

/// Reads of a sequence lock tried before giving up on a writer that does not finish.
pub const MAX_READ_ATTEMPTS: u32 = 64;

/// `N` words written by one thread and read by any: a sequence lock of atomics (the sequence
/// is odd while a write is in progress; a read that saw it change retries).
#[derive(Debug)]
struct SeqWords<const N: usize> {
    seq: AtomicU64,
    words: [AtomicU64; N],
}

impl<const N: usize> SeqWords<N> {
    fn new(words: [u64; N]) -> Self {
        Self { seq: AtomicU64::new(0), words: words.map(AtomicU64::new) }
    }

    /// Single writer: the link gives each `SeqWords` to one loop.
    fn write(&self, words: [u64; N]) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s.wrapping_add(1), Ordering::Relaxed);
        fence(Ordering::Release);
        for (w, v) in self.words.iter().zip(words) {
            w.store(v, Ordering::Relaxed);
        }
        self.seq.store(s.wrapping_add(2), Ordering::Release);
    }

    /// The words and the sequence number of the write they come from; `None` when every one of
    /// [`MAX_READ_ATTEMPTS`] reads raced a write.
    fn read(&self) -> Option<([u64; N], u64)> {
        for _ in 0..MAX_READ_ATTEMPTS {
            let before = self.seq.load(Ordering::Acquire);
            let words = core::array::from_fn(|i| self.words[i].load(Ordering::Relaxed));
            fence(Ordering::Acquire);
            if before.is_multiple_of(2) && self.seq.load(Ordering::Relaxed) == before {
                return Some((words, before));
            }
            core::hint::spin_loop();
        }
        None
    }
}

/// What the force loop last read from its devices.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceReadings {
    /// The load cell, N.
    pub load_cell: Reading<f64>,
    /// The drive's state.
    pub actuator: Reading<ActuatorState>,
}

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The shared state of the two loops.
#[derive(Debug)]
pub struct LoopLink {
    output: SeqWords<3>,
    readings: SeqWords<9>,
    faults: AtomicU32,
    energy: AtomicU64,
    force_overruns: AtomicU64,
    quit: AtomicBool,
}

impl LoopLink {
    /// A link whose first output is `initial` (pretension, motor disabled).
    pub fn new(initial: TickOutput) -> Self {
        let link = Self {
            output: SeqWords::new([0; 3]),
            readings: SeqWords::new([0; 9]),
            faults: AtomicU32::new(0),
            energy: AtomicU64::new(0f64.to_bits()),
            force_overruns: AtomicU64::new(0),
            quit: AtomicBool::new(false),
        };
        link.publish_output(&initial);
        link.publish_readings(&ForceReadings::default());
        link
    }

    /// Control side: the tick's output for the force loop.
    pub fn publish_output(&self, o: &TickOutput) {
        self.output.write([o.force_ref.to_bits(), u64::from(o.motor_enabled), o.velocity_ff.to_bits()]);
    }

    /// Force side: the latest output of the tick (`None`: the read kept racing a write).
    pub fn output(&self) -> Option<TickOutput> {
        self.output_and_sequence().map(|(o, _)| o)
    }

    /// Force side: the latest output and a number that changes with every publication (the
    /// force loop's watchdog on the control tick); `None`: the read kept racing a write.
    pub fn output_and_sequence(&self) -> Option<(TickOutput, u64)> {
        let ([f, enabled, v], seq) = self.output.read()?;
        Some((TickOutput { force_ref: f64::from_bits(f), motor_enabled: enabled != 0, velocity_ff: f64::from_bits(v) }, seq))
    }

    /// Force side: this step's readings.
    pub fn publish_readings(&self, r: &ForceReadings) {
        let (l, a) = (&r.load_cell, &r.actuator);
        let statuses = u64::from(status_code(l)) | (u64::from(status_code(a)) << 8) | (u64::from(a.value.faults.bits()) << 16);
        self.readings.write([
            l.value.to_bits(),
            ns(l.timestamp),
            a.value.position.to_bits(),
            a.value.velocity.to_bits(),
            a.value.current.to_bits(),
            ns(a.timestamp),
            statuses,
            0,
            0,
        ]);
    }

    /// Whether the force loop has published readings yet (beyond the defaults the link starts
    /// with: [`LoopLink::new`]'s one write leaves the sequence at 2).
    pub fn readings_published(&self) -> bool {
        const AFTER_NEW: u64 = 2;
        self.readings.seq.load(Ordering::Acquire) > AFTER_NEW
    }

    /// Control side: the force loop's latest readings (`None`: the read kept racing a write).
    pub fn readings(&self) -> Option<ForceReadings> {
        let (w, _) = self.readings.read()?;
        let flags = FaultFlags::from_bits((w[6] >> 16) as u16).unwrap_or(FaultFlags::DRIVE);
        Some(ForceReadings {
            load_cell: Reading { value: f64::from_bits(w[0]), timestamp: Duration::from_nanos(w[1]), error: error_of_status(w[6] as u8) },
            actuator: Reading {
                value: ActuatorState { position: f64::from_bits(w[2]), velocity: f64::from_bits(w[3]), current: f64::from_bits(w[4]), faults: flags },
                timestamp: Duration::from_nanos(w[5]),
                error: error_of_status((w[6] >> 8) as u8),
            },
        })
    }

    /// Force side: reports fault bits (accumulated until the next tick takes them).
    pub fn report_faults(&self, bits: u32) {
        if bits != 0 {
            self.faults.fetch_or(bits, Ordering::AcqRel);
        }
    }

    /// Control side: the fault bits reported since the last call.
    pub fn take_faults(&self) -> u32 {
        self.faults.swap(0, Ordering::AcqRel)
    }

    /// Plant side: the actuator's supply energy so far, J (the simulator's meter; a hardware
    /// backend's power monitor).
    pub fn publish_energy(&self, joules: f64) {
        self.energy.store(joules.to_bits(), Ordering::Release);
    }

    /// The actuator's supply energy so far, J.
    pub fn energy(&self) -> f64 {
        f64::from_bits(self.energy.load(Ordering::Acquire))
    }

    /// Force side: counts one overrun (a step that ended after the next deadline).
    pub fn count_force_overrun(&self) {
        self.force_overruns.fetch_add(1, Ordering::Relaxed);
    }

    /// Force-loop overruns so far (the control tick logs them).
    pub fn force_overruns(&self) -> u64 {
        self.force_overruns.load(Ordering::Relaxed)
    }

    /// Asks the force loop's thread to end (after the control side has made the device safe).
    pub fn request_quit(&self) {
        self.quit.store(true, Ordering::Release);
    }

    /// Whether the force loop should end.
    pub fn quit_requested(&self) -> bool {
        self.quit.load(Ordering::Acquire)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn outputs_and_readings_round_trip_bit_for_bit() {
        let link = LoopLink::new(TickOutput { force_ref: 5.0, motor_enabled: false, velocity_ff: 0.0 });
        assert_eq!(link.output(), Some(TickOutput { force_ref: 5.0, motor_enabled: false, velocity_ff: 0.0 }));
        let o = TickOutput { force_ref: 123.456_789, motor_enabled: true, velocity_ff: -1e-300 };
        link.publish_output(&o);
        assert_eq!(link.output(), Some(o));
        let r = ForceReadings {
            load_cell: Reading { value: f64::NAN, timestamp: Duration::from_nanos(17), error: Some(exo_hal::ErrorKind::Disconnected) },
            actuator: Reading {
                value: ActuatorState { position: 0.1, velocity: -0.2, current: 1.5, faults: FaultFlags::OVER_CURRENT },
                timestamp: Duration::from_millis(3),
                error: None,
            },
        };
        link.publish_readings(&r);
        let back = link.readings().unwrap();
        assert!(back.load_cell.value.is_nan());
        assert_eq!((back.load_cell.timestamp, back.load_cell.error), (r.load_cell.timestamp, Some(exo_hal::ErrorKind::Disconnected)));
        assert_eq!(back.actuator, r.actuator);
    }

    #[test]
    fn faults_accumulate_until_taken() {
        let link = LoopLink::new(TickOutput { force_ref: 5.0, motor_enabled: false, velocity_ff: 0.0 });
        link.report_faults(1);
        link.report_faults(4);
        assert_eq!(link.take_faults(), 5);
        assert_eq!(link.take_faults(), 0);
    }

    #[test]
    fn a_reader_never_sees_a_torn_output() {
        // The writer publishes outputs whose three fields agree; a torn read would not.
        let link = std::sync::Arc::new(LoopLink::new(TickOutput { force_ref: 0.0, motor_enabled: false, velocity_ff: 0.0 }));
        let writer = {
            let link = std::sync::Arc::clone(&link);
            std::thread::spawn(move || {
                for i in 0..200_000u32 {
                    let x = f64::from(i);
                    link.publish_output(&TickOutput { force_ref: x, motor_enabled: i % 2 == 1, velocity_ff: -x });
                }
                link.request_quit();
            })
        };
        let mut reads = 0u64;
        while !link.quit_requested() || reads < 1000 {
            let Some(o) = link.output() else { continue };
            assert_eq!(o.velocity_ff, -o.force_ref, "torn read {o:?}");
            assert_eq!(o.motor_enabled, (o.force_ref as u64) % 2 == 1, "torn read {o:?}");
            reads += 1;
        }
        writer.join().unwrap();
    }

    #[test]
    fn the_loop_link_does_not_spin_without_bound_on_a_stalled_writer() {
        // A writer pre-empted mid-write (sequence odd) never finishes while the reader spins:
        // the read gives up after MAX_READ_ATTEMPTS instead of spinning for ever.
        let link = LoopLink::new(TickOutput { force_ref: 5.0, motor_enabled: false, velocity_ff: 0.0 });
        link.output.seq.fetch_add(1, Ordering::AcqRel);
        link.readings.seq.fetch_add(1, Ordering::AcqRel);
        let started = std::time::Instant::now();
        assert_eq!(link.output(), None);
        assert_eq!(link.readings(), None);
        assert!(started.elapsed() < Duration::from_millis(100), "{:?}", started.elapsed());
        // The writer finishes: readable again.
        link.output.seq.fetch_add(1, Ordering::AcqRel);
        assert!(link.output().is_some());
    }
}
