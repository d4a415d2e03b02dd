//! [`SlcanAdapterEmulator`]: a Lawicel SLCAN adapter (CAN232 / CANUSB command set) between a
//! byte stream and a [`CanBus`], usually a [`LoopbackHandle`](crate::can::loopback::LoopbackHandle)
//! on the bus of an [`AkDriveEmulator`](super::AkDriveEmulator), so that [`SlcanBus`](crate::can::slcan::SlcanBus)
//! over a pseudo-terminal reaches an emulated drive as it would a real one through a USB stick.
//!
//! As the manual says: `Sn` (bit rate), `Zn` (timestamps) only with the channel closed, `O` only
//! closed, `C` only open, `F` (status flags, `Fxx`) and frames (`t`, `T`, `r`, `R`) only open,
//! each answered `\r` or BEL; a frame it puts on the bus is acknowledged `z\r` / `Z\r`; frames
//! from the bus are sent as `t`/`T`/`r`/`R` lines, with the milliseconds within the minute when
//! timestamps are on; `V` and `N` (version, serial number) are answered at any time. A command
//! line longer than the longest frame is refused with BEL.
//!
//! Bus-off: thrown by [`SlcanFaults::bus_off`] or seen on the bus (its `send` or `try_recv`
//! says [`CanError::BusOff`], e.g. [`LoopbackBus::set_bus_off`](crate::can::loopback::LoopbackBus::set_bus_off)),
//! it is reported by `F` as error passive with bus errors (`F A0`, what
//! [`SlcanSettings::bus_off_flags`](crate::can::slcan::SlcanSettings::bus_off_flags) defaults to;
//! Lawicel has no bus-off flag), optionally by a Linux-style bus-state line `sb…`
//! ([`SlcanAdapterConfig::bus_state_lines`]), and frames are refused (BEL) and not forwarded.
//! When the bus is back, `F` reports no flags again and frames flow.
//!
//! Not emulated: the bit rate itself (frames pass whatever `Sn` says, even with none set), the
//! acceptance filters (`M`, `m`), `s` (BTR registers), the auto-poll and auto-start settings,
//! error frames, and the adapter's FIFO overruns (the bus's own queue drops instead).

use core::time::Duration;

use super::{Emulate, EmulatorError, Garbage};
use crate::ByteStream;
use crate::can::slcan::{FRAME_LINE_MAX, LINE_MAX, Message, StatusFlags, Timestamp, encode_frame, parse_line};
use crate::can::{CanBus, CanError, CanFrame};

const BEL: &[u8] = &[0x07];
const OK: &[u8] = b"\r";
/// Reads of the stream per poll at most.
const MAX_READS_PER_POLL: usize = 16;
/// Frames taken from the bus per poll at most.
const MAX_FRAMES_PER_POLL: usize = 64;

/// What the emulated adapter answers about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlcanAdapterConfig {
    /// The `V` reply (hardware and software version). Default `V1013`.
    pub version: String,
    /// The `N` reply (serial number). Default `NA123`.
    pub serial_number: String,
    /// Whether bus-off and its end are also sent as bus-state lines (`sb256256`, `sa000000`), as
    /// CANable-style firmware does. Default false (a Lawicel adapter reports through `F` only).
    pub bus_state_lines: bool,
}

impl Default for SlcanAdapterConfig {
    fn default() -> Self {
        Self { version: "V1013".to_owned(), serial_number: "NA123".to_owned(), bus_state_lines: false }
    }
}

/// The fault switches of an [`SlcanAdapterEmulator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlcanFaults {
    /// The adapter's CAN controller is bus-off.
    pub bus_off: bool,
}

/// What an [`SlcanAdapterEmulator`] has done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlcanAdapterStats {
    /// Command lines received.
    pub commands: u64,
    /// BEL replies sent.
    pub refused: u64,
    /// Frames put on the bus.
    pub frames_to_bus: u64,
    /// Frames from the bus sent to the host.
    pub frames_to_host: u64,
    /// Replies and frames the host did not take in time (not reading), dropped.
    pub dropped: u64,
}

/// An emulated SLCAN adapter: see the [module documentation](self).
#[derive(Debug)]
pub struct SlcanAdapterEmulator<S, B> {
    stream: Option<S>,
    bus: B,
    config: SlcanAdapterConfig,
    open: bool,
    timestamps: bool,
    line: [u8; LINE_MAX + 1],
    len: usize,
    overflowed: bool,
    /// Bus-off seen on the bus itself.
    bus_reports_off: bool,
    /// Whether the host was last told bus-off by a bus-state line.
    reported_off: bool,
    garbage: Garbage,
    commands: Vec<String>,
    /// The fault switches, set freely between polls.
    pub faults: SlcanFaults,
    stats: SlcanAdapterStats,
}

impl<S: ByteStream, B: CanBus> SlcanAdapterEmulator<S, B> {
    /// An adapter on `stream` (its host side) bridging to `bus`, channel closed.
    pub fn new(stream: S, bus: B, config: SlcanAdapterConfig) -> Self {
        Self {
            stream: Some(stream),
            bus,
            config,
            open: false,
            timestamps: false,
            line: [0; LINE_MAX + 1],
            len: 0,
            overflowed: false,
            bus_reports_off: false,
            reported_off: false,
            garbage: Garbage::new(),
            commands: Vec::new(),
            faults: SlcanFaults::default(),
            stats: SlcanAdapterStats::default(),
        }
    }

    /// Pulls the USB plug: the stream is dropped (a pseudo-terminal's other end reads a
    /// hang-up). Polls fail from now on.
    pub fn unplug(&mut self) {
        self.stream = None;
    }

    /// Sends `n` garbage bytes (none of them CR or LF) at the next poll.
    pub fn inject_garbage(&mut self, n: usize) {
        self.garbage.queue(n);
    }

    /// Sends `bytes` as they are at the next poll.
    pub fn inject_bytes(&mut self, bytes: &[u8]) {
        self.garbage.queue_bytes(bytes);
    }

    /// Whether the channel is open.
    pub fn is_open(&self) -> bool {
        self.open
    }

    /// Whether the adapter is bus-off (the switch, or the bus).
    pub fn is_bus_off(&self) -> bool {
        self.faults.bus_off || self.bus_reports_off
    }

    /// The command lines received, without their CR (a bounded log: the last 1024).
    pub fn commands(&self) -> &[String] {
        &self.commands
    }

    /// Counters.
    pub fn stats(&self) -> SlcanAdapterStats {
        self.stats
    }

    /// The bus side, to inspect it.
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), EmulatorError> {
        if bytes == BEL {
            self.stats.refused += 1;
        }
        super::write_or_drop(self.stream.as_mut().ok_or(EmulatorError::Unplugged)?, bytes, &mut self.stats.dropped)
    }

    fn status_flags(&self) -> StatusFlags {
        if self.is_bus_off() { StatusFlags::ERROR_PASSIVE.union(StatusFlags::BUS_ERROR) } else { StatusFlags::EMPTY }
    }

    fn answer(&mut self) -> Result<(), EmulatorError> {
        let line = &self.line[..self.len];
        self.stats.commands += 1;
        if self.commands.len() >= 1024 {
            self.commands.remove(0);
        }
        self.commands.push(String::from_utf8_lossy(line).into_owned());
        let (open, bus_off) = (self.open, self.is_bus_off());
        let reply: Vec<u8> = match line {
            b"C" if open => {
                self.open = false;
                OK.to_vec()
            }
            b"O" if !open => {
                self.open = true;
                OK.to_vec()
            }
            [b'S', b'0'..=b'8'] if !open => OK.to_vec(),
            [b'Z', z @ (b'0' | b'1')] if !open => {
                self.timestamps = *z == b'1';
                OK.to_vec()
            }
            b"F" if open => format!("F{:02X}\r", self.status_flags().bits()).into_bytes(),
            b"V" => format!("{}\r", self.config.version).into_bytes(),
            b"N" => format!("{}\r", self.config.serial_number).into_bytes(),
            [b't' | b'T' | b'r' | b'R', ..] if open && !bus_off => match parse_line(line) {
                Ok(Message::Frame { frame, timestamp: None }) => match self.bus.send(&frame) {
                    Ok(()) => {
                        self.stats.frames_to_bus += 1;
                        if frame.raw_id().1 { b"Z\r".to_vec() } else { b"z\r".to_vec() }
                    }
                    Err(CanError::BusOff) => {
                        self.bus_reports_off = true;
                        BEL.to_vec()
                    }
                    Err(_) => BEL.to_vec(),
                },
                _ => BEL.to_vec(),
            },
            _ => BEL.to_vec(),
        };
        self.write(&reply)
    }

    fn read_host(&mut self) -> Result<(), EmulatorError> {
        let mut buf = [0u8; 256];
        for _ in 0..MAX_READS_PER_POLL {
            let n = self.stream.as_mut().ok_or(EmulatorError::Unplugged)?.read_available(&mut buf)?;
            if n == 0 {
                break;
            }
            for &byte in &buf[..n] {
                match byte {
                    b'\r' => {
                        if std::mem::replace(&mut self.overflowed, false) {
                            self.write(BEL)?;
                        } else {
                            self.answer()?;
                        }
                        self.len = 0;
                    }
                    b'\n' => {}
                    _ if self.len < self.line.len() => {
                        self.line[self.len] = byte;
                        self.len += 1;
                    }
                    _ => self.overflowed = true,
                }
            }
        }
        Ok(())
    }

    fn forward_bus(&mut self, now: Duration) -> Result<(), EmulatorError> {
        for _ in 0..MAX_FRAMES_PER_POLL {
            let frame: CanFrame = match self.bus.try_recv() {
                Ok(Some(frame)) => {
                    self.bus_reports_off = false;
                    frame
                }
                Ok(None) => {
                    self.bus_reports_off = false;
                    break;
                }
                Err(CanError::BusOff) => {
                    self.bus_reports_off = true;
                    break;
                }
                // The CAN side unplugged, a queue full: nothing arrives, the adapter lives on.
                Err(_) => break,
            };
            // A closed channel, or a bus-off controller, receives nothing.
            if !self.open || self.is_bus_off() {
                continue;
            }
            let ms = (now.as_millis() % 60_000) as u16;
            let timestamp = if self.timestamps { Timestamp::new(ms) } else { None };
            let mut out = [0u8; FRAME_LINE_MAX];
            let n = encode_frame(&frame, timestamp, &mut out);
            self.stats.frames_to_host += 1;
            self.write(&out[..n])?;
        }
        Ok(())
    }
}

impl<S: ByteStream, B: CanBus> Emulate for SlcanAdapterEmulator<S, B> {
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError> {
        let garbage = self.garbage.take();
        if !garbage.is_empty() {
            self.write(&garbage)?;
        }
        self.read_host()?;
        self.forward_bus(now)?;
        if self.config.bus_state_lines && self.open && self.is_bus_off() != self.reported_off {
            self.reported_off = self.is_bus_off();
            let line: &[u8] = if self.reported_off { b"sb256256\r" } else { b"sa000000\r" };
            self.write(line)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::MemoryPipe;
    use crate::can::loopback::LoopbackBus;

    fn talk(emu: &mut SlcanAdapterEmulator<MemoryPipe, impl CanBus>, host: &mut MemoryPipe, cmd: &[u8]) -> Vec<u8> {
        host.write_all(cmd).unwrap();
        emu.poll(Duration::from_millis(1500)).unwrap();
        let mut buf = [0u8; 256];
        let n = host.read_available(&mut buf).unwrap();
        buf[..n].to_vec()
    }

    #[test]
    fn the_command_set_and_frames_both_ways() {
        let bus = LoopbackBus::new();
        let (mut host, adapter) = MemoryPipe::pair();
        let mut node = bus.handle();
        let mut emu = SlcanAdapterEmulator::new(adapter, bus.handle(), SlcanAdapterConfig::default());
        assert_eq!(talk(&mut emu, &mut host, b"C\r"), BEL, "closed already");
        assert_eq!(talk(&mut emu, &mut host, b"S8\rZ1\rO\r"), b"\r\r\r");
        assert_eq!(talk(&mut emu, &mut host, b"S6\r"), BEL, "open");
        assert_eq!(talk(&mut emu, &mut host, b"F\r"), b"F00\r");
        assert_eq!(talk(&mut emu, &mut host, b"t1232AABB\r"), b"z\r");
        assert_eq!(node.try_recv().unwrap(), CanFrame::standard(0x123, &[0xAA, 0xBB]));
        node.send(&CanFrame::standard(0x001, &[7]).unwrap()).unwrap();
        assert_eq!(talk(&mut emu, &mut host, b""), b"t00110705DC\r", "1500 ms = 0x05DC");
        emu.faults.bus_off = true;
        assert_eq!(talk(&mut emu, &mut host, b"F\r"), b"FA0\r");
        assert_eq!(talk(&mut emu, &mut host, b"t0010\r"), BEL);
        assert_eq!(talk(&mut emu, &mut host, b"t0123456789012345678901234567890\r"), BEL, "too long");
        assert_eq!(emu.stats().refused, 4);
    }
}
