//! CAN transports: a frame type and the bus trait the actuator drivers use.
//!
//! [`CanFrame`] is a classic CAN 2.0 frame (11- or 29-bit id, up to 8 data bytes, or a remote
//! frame) in a fixed buffer, implementing `embedded_can::Frame`. [`CanBus`] is non-blocking:
//! `try_recv` returns what has arrived, so a driver polls it from the 1 kHz loop.
//!
//! The buses:
//!
//! | bus | module | over |
//! |---|---|---|
//! | [`slcan::SlcanBus`] | [`slcan`] | a Lawicel SLCAN adapter on any [`crate::ByteStream`] (serial port, pty, pipe) |
//! | [`loopback::LoopbackBus`] | [`loopback`] | nothing: handles in one process, for tests and emulators |
//! | `socketcan::SocketCanBus` | `socketcan` (feature `socketcan`) | a Linux SocketCAN interface (`can0`, `vcan0`) |
//!
//! All of them follow one error contract: a vanished interface or adapter is
//! [`CanError::Disconnected`], a bus-off report is [`CanError::BusOff`] from both `send` and
//! `try_recv` until the controller is back on the bus, a full transmit queue is
//! [`CanError::TxFull`].

pub mod loopback;
pub mod slcan;
pub mod split;
#[cfg(feature = "socketcan")]
pub mod socketcan;

use embedded_can::{ExtendedId, Frame, Id, StandardId};

/// A classic CAN frame: id, up to 8 data bytes (or a remote request of `dlc` bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    id: Id,
    remote: bool,
    dlc: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// The data bytes (empty for a remote frame).
    pub fn bytes(&self) -> &[u8] {
        if self.remote { &[] } else { &self.data[..usize::from(self.dlc)] }
    }

    /// The id as a number (11 or 29 bits) and whether it is extended.
    pub fn raw_id(&self) -> (u32, bool) {
        match self.id {
            Id::Standard(id) => (u32::from(id.as_raw()), false),
            Id::Extended(id) => (id.as_raw(), true),
        }
    }

    /// A data frame with a standard (11-bit) id, if `id` < 0x800 and `data` has at most 8 bytes.
    pub fn standard(id: u16, data: &[u8]) -> Option<Self> {
        Frame::new(StandardId::new(id)?, data)
    }

    /// A data frame with an extended (29-bit) id, if `id` < 2^29 and `data` has at most 8 bytes.
    pub fn extended(id: u32, data: &[u8]) -> Option<Self> {
        Frame::new(ExtendedId::new(id)?, data)
    }
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        if data.len() > 8 {
            return None;
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Some(Self { id: id.into(), remote: false, dlc: data.len() as u8, data: buf })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        if dlc > 8 {
            return None;
        }
        Some(Self { id: id.into(), remote: true, dlc: dlc as u8, data: [0; 8] })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        self.bytes()
    }
}

/// What can go wrong on a CAN bus. `Copy`, so returning it from the 1 kHz loop does not
/// allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CanError {
    /// The controller went bus-off (too many errors): nothing is sent or received until it
    /// recovers.
    #[error("the CAN bus is off")]
    BusOff,
    /// The interface or adapter is gone (unplugged, closed).
    #[error("the CAN interface is gone")]
    Disconnected,
    /// The transmit queue is full: the frame was not sent.
    #[error("the CAN transmit queue is full")]
    TxFull,
    /// The adapter answered with something that does not parse, or reported an error.
    #[error("the CAN adapter: {0}")]
    Protocol(&'static str),
    /// An operating-system error of the interface.
    #[error("CAN interface I/O error: {0:?}")]
    Io(std::io::ErrorKind),
}

impl exo_hal::Error for CanError {
    fn kind(&self) -> exo_hal::ErrorKind {
        use exo_hal::ErrorKind;
        match self {
            Self::BusOff => ErrorKind::BusOff,
            Self::Disconnected => ErrorKind::Disconnected,
            Self::TxFull => ErrorKind::Timeout,
            Self::Protocol(_) => ErrorKind::Protocol,
            Self::Io(_) => ErrorKind::Other,
        }
    }
}

/// A CAN bus: send a frame, or take the next received one without waiting.
pub trait CanBus {
    /// Queues `frame` for transmission without waiting ([`CanError::TxFull`] if it cannot).
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError>;

    /// The next received frame, if one has arrived.
    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError>;
}

impl<T: CanBus + ?Sized> CanBus for &mut T {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        (**self).send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        (**self).try_recv()
    }
}

impl<T: CanBus + ?Sized> CanBus for Box<T> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        (**self).send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        (**self).try_recv()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn frames_hold_ids_and_at_most_eight_bytes() {
        let f = CanFrame::standard(0x141, &[1, 2, 3]).unwrap();
        assert_eq!((f.raw_id(), f.bytes(), f.dlc(), f.is_extended()), ((0x141, false), &[1u8, 2, 3][..], 3, false));
        assert!(CanFrame::standard(0x800, &[]).is_none(), "11 bits");
        assert!(CanFrame::extended(1 << 29, &[]).is_none(), "29 bits");
        assert!(CanFrame::standard(1, &[0; 9]).is_none(), "8 bytes at most");
        let r = CanFrame::new_remote(StandardId::new(5).unwrap(), 4).unwrap();
        assert!(r.is_remote_frame() && r.bytes().is_empty() && r.dlc() == 4);
        let e = CanFrame::extended(0x1234_5678, &[0xff; 8]).unwrap();
        assert_eq!(e.raw_id(), (0x1234_5678, true));
    }
}
