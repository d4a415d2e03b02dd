//! [`LoadCellStreamEmulator`]: a load-cell amplifier streaming the tension of a [`Source`] at a
//! rate, as text lines on a byte stream ([`LineOutput`], in the format of
//! [`LineFormat::encode`]: `"12.345 kg\r\n"`) or as a field of a CAN frame ([`CanOutput`], per a
//! [`CanField`]). The tension (N) is turned into the amplifier's raw value by inverting the
//! driver's [`Scaling`]: `raw = (F - offset) / scale` (rounded for CAN; truncated to the
//! field's width as the amplifier's integer would wrap).
//!
//! Not emulated: any particular amplifier's commands (tare, rate or filter settings), its
//! ADC noise and filtering, its own zero drift.

use core::time::Duration;

use super::{Emulate, EmulatorError, Garbage, Schedule, Source};
use crate::ByteStream;
use crate::can::{CanBus, CanError};
use crate::loadcell::{CanField, LineFormat, Scaling};

/// Outputs per poll at most.
const MAX_OUTPUTS_PER_POLL: u32 = 8;

/// Where an amplifier sends its readings.
pub trait LoadCellOutput {
    /// Sends one raw reading.
    fn send(&mut self, raw: f64) -> Result<(), EmulatorError>;
    /// Sends garbage (bytes on a stream; ignored on CAN, where a frame has no garbage).
    fn send_garbage(&mut self, bytes: &[u8]) -> Result<(), EmulatorError>;
    /// Pulls the cable.
    fn unplug(&mut self);
}

/// Text lines on a byte stream.
#[derive(Debug)]
pub struct LineOutput<S> {
    stream: Option<S>,
    format: LineFormat,
    /// Lines the host did not take in time (not reading), dropped.
    pub dropped: u64,
}

impl<S: ByteStream> LineOutput<S> {
    /// Lines in `format` on `stream`.
    pub fn new(stream: S, format: LineFormat) -> Self {
        Self { stream: Some(stream), format, dropped: 0 }
    }
}

impl<S: ByteStream> LoadCellOutput for LineOutput<S> {
    fn send(&mut self, raw: f64) -> Result<(), EmulatorError> {
        let line = self.format.encode(raw);
        super::write_or_drop(self.stream.as_mut().ok_or(EmulatorError::Unplugged)?, line.as_bytes(), &mut self.dropped)
    }

    fn send_garbage(&mut self, bytes: &[u8]) -> Result<(), EmulatorError> {
        super::write_or_drop(self.stream.as_mut().ok_or(EmulatorError::Unplugged)?, bytes, &mut self.dropped)
    }

    /// Drops the stream (a pseudo-terminal's other end reads a hang-up).
    fn unplug(&mut self) {
        self.stream = None;
    }
}

/// A field of a CAN frame on a bus.
#[derive(Debug)]
pub struct CanOutput<B> {
    bus: Option<B>,
    field: CanField,
    /// The frame's data length (at least offset + width).
    len: usize,
}

impl<B: CanBus> CanOutput<B> {
    /// Frames of `len` data bytes carrying `field` on `bus`.
    pub fn new(bus: B, field: CanField, len: usize) -> Self {
        Self { bus: Some(bus), field, len }
    }
}

impl<B: CanBus> LoadCellOutput for CanOutput<B> {
    fn send(&mut self, raw: f64) -> Result<(), EmulatorError> {
        let bus = self.bus.as_mut().ok_or(EmulatorError::Unplugged)?;
        let Some(frame) = self.field.encode(raw.round() as i64, self.len) else { return Ok(()) };
        match bus.send(&frame) {
            // The amplifier keeps sending whatever the bus does; a real one cannot tell either.
            Ok(()) | Err(CanError::BusOff | CanError::TxFull | CanError::Disconnected) => Ok(()),
            Err(e) => Err(EmulatorError::Can(e)),
        }
    }

    fn send_garbage(&mut self, _bytes: &[u8]) -> Result<(), EmulatorError> {
        Ok(())
    }

    /// Drops the bus handle (a [`LoopbackHandle`](crate::can::loopback::LoopbackHandle) detaches).
    fn unplug(&mut self) {
        self.bus = None;
    }
}

/// The fault switches of a [`LoadCellStreamEmulator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoadCellFaults {
    /// Sends nothing.
    pub silent: bool,
    /// A line of this many garbage bytes before every reading (0: none; stream outputs only).
    pub garbage_per_line: usize,
}

/// An emulated amplifier: see the [module documentation](self).
#[derive(Debug)]
pub struct LoadCellStreamEmulator<O, T> {
    output: O,
    source: T,
    scaling: Scaling,
    period: Duration,
    schedule: Schedule,
    garbage: Garbage,
    unplugged: bool,
    /// The fault switches, set freely between polls.
    pub faults: LoadCellFaults,
    /// Readings sent.
    pub sent: u64,
}

impl<O: LoadCellOutput, T: Source<f64>> LoadCellStreamEmulator<O, T> {
    /// An amplifier sending `source`'s tension (N) on `output` `rate_hz` times a second, its
    /// raw value per `scaling` (the driver's). `Err` for a rate that is not positive and finite
    /// or a scale that is zero or not finite.
    pub fn new(output: O, source: T, scaling: Scaling, rate_hz: f64) -> Result<Self, super::ConfigError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 100_000.0) {
            return Err(super::ConfigError { field: "rate_hz", expected: "in (0, 100000]" });
        }
        if !(scaling.scale.is_finite() && scaling.scale != 0.0 && scaling.offset.is_finite()) {
            return Err(super::ConfigError { field: "scaling", expected: "a finite non-zero scale, a finite offset" });
        }
        Ok(Self {
            output,
            source,
            scaling,
            period: Duration::from_secs_f64(1.0 / rate_hz),
            schedule: Schedule::default(),
            garbage: Garbage::new(),
            unplugged: false,
            faults: LoadCellFaults::default(),
            sent: 0,
        })
    }

    /// Pulls the cable: polls fail from now on.
    pub fn unplug(&mut self) {
        self.unplugged = true;
        self.output.unplug();
    }

    /// Sends `n` garbage bytes (none of them CR or LF) at the next poll.
    pub fn inject_garbage(&mut self, n: usize) {
        self.garbage.queue(n);
    }
}

impl<O: LoadCellOutput, T: Source<f64>> Emulate for LoadCellStreamEmulator<O, T> {
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError> {
        if self.unplugged {
            return Err(EmulatorError::Unplugged);
        }
        let garbage = self.garbage.take();
        if !garbage.is_empty() {
            self.output.send_garbage(&garbage)?;
        }
        let due = self.schedule.due(now, self.period, MAX_OUTPUTS_PER_POLL);
        if self.faults.silent {
            return Ok(());
        }
        for _ in 0..due {
            let tension = self.source.sample(now);
            let raw = (tension - self.scaling.offset) / self.scaling.scale;
            if self.faults.garbage_per_line > 0 {
                // A line of its own: the driver drops it and reads the next.
                self.garbage.queue(self.faults.garbage_per_line);
                self.garbage.queue_bytes(b"\r\n");
                let bytes = self.garbage.take();
                self.output.send_garbage(&bytes)?;
            }
            self.output.send(raw)?;
            self.sent += 1;
        }
        Ok(())
    }
}
