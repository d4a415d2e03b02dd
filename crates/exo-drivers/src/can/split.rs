//! One CAN bus shared by two drivers on the same thread: the AK drive's replies and a load-cell
//! amplifier's frames arrive on one adapter, and each driver's `poll` would otherwise swallow
//! the other's frames as foreign.
//!
//! ```text
//!                    +-> queue of port 0 (every frame the rule does not claim) -> AkActuator
//! adapter --try_recv-+
//!                    +-> queue of port 1 (frames with the rule's id)           -> CanLoadCell
//! ```
//!
//! A port's `try_recv` takes its own queue's oldest frame; when that is empty it first moves
//! what has arrived on the bus (at most [`DRAIN_PER_RECV`] frames) into both queues. Sends go
//! straight to the bus. The queues are fixed rings of [`QUEUE_FRAMES`] frames: a port nobody
//! reads loses its oldest frames (counted), it never grows. A bus error (bus-off, unplugged) is
//! returned to the port that met it; the other meets it on its own next drain.

use std::sync::{Arc, Mutex, PoisonError};

use super::{CanBus, CanError, CanFrame};

/// Frames each port's queue holds.
pub const QUEUE_FRAMES: usize = 64;
/// Frames moved from the bus per drain at most (a bound on the time one call takes).
pub const DRAIN_PER_RECV: usize = 64;

/// Which frames go to port 1: data frames with this identifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitRule {
    /// The identifier (11 or 29 bits).
    pub id: u32,
    /// Whether it is an extended (29-bit) identifier.
    pub extended: bool,
}

impl SplitRule {
    fn claims(&self, frame: &CanFrame) -> bool {
        frame.raw_id() == (self.id, self.extended)
    }
}

#[derive(Debug)]
struct Ring {
    frames: [CanFrame; QUEUE_FRAMES],
    head: usize,
    len: usize,
    overflowed: u64,
}

impl Ring {
    fn new() -> Self {
        let empty = CanFrame {
            id: embedded_can::Id::Standard(embedded_can::StandardId::ZERO),
            remote: false,
            dlc: 0,
            data: [0; 8],
        };
        Self { frames: [empty; QUEUE_FRAMES], head: 0, len: 0, overflowed: 0 }
    }

    fn push(&mut self, frame: CanFrame) {
        if self.len == QUEUE_FRAMES {
            // Full: the oldest frame goes.
            self.head = (self.head + 1) % QUEUE_FRAMES;
            self.len -= 1;
            self.overflowed += 1;
        }
        self.frames[(self.head + self.len) % QUEUE_FRAMES] = frame;
        self.len += 1;
    }

    fn pop(&mut self) -> Option<CanFrame> {
        (self.len > 0).then(|| {
            let frame = self.frames[self.head];
            self.head = (self.head + 1) % QUEUE_FRAMES;
            self.len -= 1;
            frame
        })
    }
}

#[derive(Debug)]
struct Shared<B> {
    bus: B,
    rule: Option<SplitRule>,
    queues: [Ring; 2],
}

/// One of the two ends of a split bus (see the [module documentation](self)).
#[derive(Debug)]
pub struct BusPort<B> {
    shared: Arc<Mutex<Shared<B>>>,
    index: usize,
}

/// Splits `bus` in two: port 0 receives every frame `rule` does not claim, port 1 the frames
/// it claims (none without a rule: port 0 then has the bus to itself). Both may send.
pub fn split<B: CanBus>(bus: B, rule: Option<SplitRule>) -> (BusPort<B>, BusPort<B>) {
    let shared = Arc::new(Mutex::new(Shared { bus, rule, queues: [Ring::new(), Ring::new()] }));
    (BusPort { shared: Arc::clone(&shared), index: 0 }, BusPort { shared, index: 1 })
}

impl<B> BusPort<B> {
    /// Frames this port's queue lost because nobody took them in time.
    pub fn overflowed(&self) -> u64 {
        self.shared.lock().unwrap_or_else(PoisonError::into_inner).queues[self.index].overflowed
    }

    /// The bus itself, for diagnostics (closing an adapter).
    pub fn with_bus<R>(&self, f: impl FnOnce(&mut B) -> R) -> R {
        f(&mut self.shared.lock().unwrap_or_else(PoisonError::into_inner).bus)
    }
}

impl<B: CanBus> CanBus for BusPort<B> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        self.shared.lock().unwrap_or_else(PoisonError::into_inner).bus.send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        // A poisoned lock only means the other driver panicked mid-call; the rings stay
        // consistent (every update is a single push or pop), so carry on.
        let mut shared = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(frame) = shared.queues[self.index].pop() {
            return Ok(Some(frame));
        }
        for _ in 0..DRAIN_PER_RECV {
            let Some(frame) = shared.bus.try_recv()? else {
                break;
            };
            let claimed = shared.rule.is_some_and(|r| r.claims(&frame));
            let to = usize::from(claimed && !embedded_can::Frame::is_remote_frame(&frame));
            shared.queues[to].push(frame);
        }
        Ok(shared.queues[self.index].pop())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::can::loopback::LoopbackBus;

    #[test]
    fn each_port_gets_its_own_frames_in_order() {
        let bus = LoopbackBus::new();
        let mut other = bus.handle();
        let (mut drive, mut cell) = split(bus.handle(), Some(SplitRule { id: 0x100, extended: false }));
        other.send(&CanFrame::standard(0x001, &[1]).unwrap()).unwrap();
        other.send(&CanFrame::standard(0x100, &[2]).unwrap()).unwrap();
        other.send(&CanFrame::standard(0x001, &[3]).unwrap()).unwrap();
        other.send(&CanFrame::extended(0x100, &[4]).unwrap()).unwrap();
        assert_eq!(cell.try_recv().unwrap().unwrap().bytes(), [2]);
        assert_eq!(cell.try_recv().unwrap(), None);
        let got: Vec<u8> = std::iter::from_fn(|| drive.try_recv().unwrap()).map(|f| f.bytes()[0]).collect();
        // The extended frame with the same number is not the rule's.
        assert_eq!(got, [1, 3, 4]);
    }

    #[test]
    fn an_unread_port_drops_its_oldest_frames_and_counts_them() {
        let bus = LoopbackBus::new();
        let mut other = bus.handle();
        let (mut drive, cell) = split(bus.handle(), Some(SplitRule { id: 0x100, extended: false }));
        for i in 0..(QUEUE_FRAMES + 10) {
            other.send(&CanFrame::standard(0x100, &[i as u8]).unwrap()).unwrap();
            // The drive's polls move the cell's frames into its queue.
            assert_eq!(drive.try_recv().unwrap(), None);
        }
        assert_eq!(cell.overflowed(), 10);
        let mut cell = cell;
        assert_eq!(cell.try_recv().unwrap().unwrap().bytes(), [10]);
    }

    #[test]
    fn a_bus_error_reaches_the_port_that_meets_it() {
        let bus = LoopbackBus::new();
        let (mut drive, _cell) = split(bus.handle(), Some(SplitRule { id: 0x100, extended: false }));
        bus.set_bus_off(true);
        assert_eq!(drive.try_recv(), Err(CanError::BusOff));
    }
}
