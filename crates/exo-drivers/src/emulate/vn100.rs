//! [`Vn100Emulator`]: a VectorNav VN-100 on a byte stream (VN-100 User Manual UM001).
//!
//! What it does as the device does: it answers `$VNRRG` for registers 1 (model), 3 (serial
//! number), 4 (firmware), 6, 7 and 75; `$VNWRG` 6 (ASCII async output type: `$VNYPR` 1,
//! `$VNQTN` 2, `$VNQMR` 8, `$VNYMR` 14, or 0 for none), 7 (its rate, one of
//! [`AsyncRate::VALID_HZ`]) and 75 (binary output 1, common group: rate 800 Hz / divisor), each
//! echoed; `$VNASY,0|1` pauses and resumes the async outputs; anything else is a `$VNERR`
//! (invalid checksum 3, invalid command 4, not enough / too many parameters 5 / 6, invalid
//! parameter 7, invalid register 8, read-only register 9, serial buffer overflow 2 for a command
//! over 256 bytes). Commands may carry either checksum, or `XX` (the manual's way to skip it);
//! replies and outputs carry the configured [`ChecksumMode`]. It starts as a factory-fresh
//! device: `$VNYMR` at 40 Hz, binary output off.
//!
//! What it does not: registers other than those above (register 30, the checksum mode, among
//! them: the reply checksum is configuration), binary groups other than 1 (a write of another
//! group is refused with `$VNERR` 7; the real device accepts it), binary output on a second
//! port or outputs 2 and 3, `$VNWNV`/`$VNRFS`/`$VNRST`, the baud-rate check, and the attitude
//! filter: it reports the source's values as they are, at the configured rate.

use core::time::Duration;

use super::{ConfigError, Emulate, EmulatorError, Garbage, Schedule, Source};
use crate::ByteStream;
use crate::vn100::ascii::LineError;
use crate::vn100::encode::{self, BinaryOutputValues, FrameBuf, Measurement};
use crate::vn100::{
    AsciiOutput, AsyncMode, AsyncRate, BinaryOutput, ChecksumMode, DeviceError, FirmwareVersion, check_line, reg,
};

/// The device's serial input buffer, bytes: a longer command overflows it.
const INPUT_CAP: usize = 256;
/// Reads per poll at most.
const MAX_READS_PER_POLL: usize = 16;
/// Outputs of one kind per poll at most (a stalled poll restarts the schedule).
const MAX_OUTPUTS_PER_POLL: u32 = 4;

/// What the emulated device is and how it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct Vn100EmulatorConfig {
    /// Register 1. Default `VN-100T`.
    pub model: String,
    /// Register 3. Default 100 012 345.
    pub serial_number: u32,
    /// Register 4. Default 2.1.0.0.
    pub firmware: FirmwareVersion,
    /// Checksum of replies and outputs. Default 8-bit XOR (the factory setting).
    pub checksum: ChecksumMode,
    /// The ASCII async output at power-up. Default `$VNYMR`.
    pub ascii_output: Option<AsciiOutput>,
    /// Its rate at power-up, Hz: one of [`AsyncRate::VALID_HZ`]. Default 40.
    pub ascii_rate_hz: u16,
    /// Binary output 1 at power-up. Default off.
    pub binary: Option<BinaryOutput>,
    /// Whether `$VNASY` is echoed (current firmware does; UM001 documents no reply). Default true.
    pub echo_async_command: bool,
}

impl Default for Vn100EmulatorConfig {
    fn default() -> Self {
        Self {
            model: "VN-100T".to_owned(),
            serial_number: 100_012_345,
            firmware: FirmwareVersion([2, 1, 0, 0]),
            checksum: ChecksumMode::Xor8,
            ascii_output: Some(AsciiOutput::Ymr),
            ascii_rate_hz: 40,
            binary: None,
            echo_async_command: true,
        }
    }
}

/// The fault switches of a [`Vn100Emulator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Vn100Faults {
    /// Sends nothing at all (no outputs, no replies), as a hung device; commands are read and
    /// dropped.
    pub silent: bool,
    /// Every line and packet sent has a wrong checksum (or CRC).
    pub bad_checksums: bool,
    /// Garbage bytes put before every message sent (0: none).
    pub garbage_per_message: usize,
}

/// What a [`Vn100Emulator`] has done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Vn100EmulatorStats {
    /// Commands received (complete lines).
    pub commands: u64,
    /// `$VNERR` replies sent.
    pub errors_sent: u64,
    /// ASCII output lines sent.
    pub ascii_sent: u64,
    /// Binary packets sent.
    pub binary_sent: u64,
    /// Messages the host did not take in time (not reading), dropped.
    pub dropped: u64,
}

/// An emulated VN-100: see the [module documentation](self).
#[derive(Debug)]
pub struct Vn100Emulator<S, M> {
    stream: Option<S>,
    source: M,
    config: Vn100EmulatorConfig,
    ascii_output: Option<AsciiOutput>,
    ascii_rate: AsyncRate,
    binary: Option<BinaryOutput>,
    paused: bool,
    ascii_schedule: Schedule,
    binary_schedule: Schedule,
    input: Vec<u8>,
    overflowed: bool,
    garbage: Garbage,
    out: FrameBuf,
    /// The fault switches, set freely between polls.
    pub faults: Vn100Faults,
    stats: Vn100EmulatorStats,
}

impl<S: ByteStream, M: Source<Measurement>> Vn100Emulator<S, M> {
    /// A device on `stream` reporting what `source` gives, as `config` says; `Err` names a
    /// configuration field the device could not hold.
    pub fn new(stream: S, source: M, config: Vn100EmulatorConfig) -> Result<Self, ConfigError> {
        let ascii_rate = AsyncRate::new(config.ascii_rate_hz).ok_or(ConfigError {
            field: "ascii_rate_hz",
            expected: "one of 1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200",
        })?;
        if config.model.is_empty() || config.model.len() > crate::vn100::registers::MODEL_NUMBER_LEN {
            return Err(ConfigError { field: "model", expected: "1 to 24 characters" });
        }
        if config.binary.is_some_and(|b| b.rate_divisor == 0) {
            return Err(ConfigError { field: "binary.rate_divisor", expected: "1 to 65535" });
        }
        Ok(Self {
            stream: Some(stream),
            source,
            ascii_output: config.ascii_output,
            ascii_rate,
            binary: config.binary,
            config,
            paused: false,
            ascii_schedule: Schedule::default(),
            binary_schedule: Schedule::default(),
            input: Vec::with_capacity(INPUT_CAP),
            overflowed: false,
            garbage: Garbage::new(),
            out: FrameBuf::new(),
            faults: Vn100Faults::default(),
            stats: Vn100EmulatorStats::default(),
        })
    }

    /// Pulls the cable: the stream is dropped (a pseudo-terminal's other end reads a hang-up;
    /// for a [`MemoryPipe`](crate::MemoryPipe), close a clone of it too). Polls fail from now on.
    pub fn unplug(&mut self) {
        self.stream = None;
    }

    /// Sends `n` garbage bytes at the next poll (none of them `$`, CR, LF or 0xFA).
    pub fn inject_garbage(&mut self, n: usize) {
        self.garbage.queue(n);
    }

    /// Sends `bytes` as they are at the next poll.
    pub fn inject_bytes(&mut self, bytes: &[u8]) {
        self.garbage.queue_bytes(bytes);
    }

    /// The ASCII output now configured.
    pub fn ascii_output(&self) -> Option<AsciiOutput> {
        self.ascii_output
    }

    /// Its rate.
    pub fn ascii_rate(&self) -> AsyncRate {
        self.ascii_rate
    }

    /// Binary output 1 as now configured.
    pub fn binary_output(&self) -> Option<BinaryOutput> {
        self.binary
    }

    /// Whether `$VNASY,0` paused the outputs.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Counters.
    pub fn stats(&self) -> Vn100EmulatorStats {
        self.stats
    }

    fn stream(&mut self) -> Result<&mut S, EmulatorError> {
        self.stream.as_mut().ok_or(EmulatorError::Unplugged)
    }

    /// Sends what `self.out` holds, with the faults applied.
    fn send_out(&mut self, binary: bool) -> Result<(), EmulatorError> {
        if self.faults.silent {
            return Ok(());
        }
        self.garbage.queue(self.faults.garbage_per_message);
        let garbage = self.garbage.take();
        let mut bytes = self.out.as_bytes().to_vec();
        if self.faults.bad_checksums && !bytes.is_empty() {
            // The last checksum character (before CR LF), or the last CRC byte.
            let at = if binary { bytes.len() - 1 } else { bytes.len().saturating_sub(3) };
            bytes[at] = if binary { bytes[at] ^ 0x5A } else { corrupt_hex_digit(bytes[at]) };
        }
        let mut dropped = self.stats.dropped;
        let stream = self.stream()?;
        if !garbage.is_empty() {
            super::write_or_drop(stream, &garbage, &mut dropped)?;
        }
        let result = super::write_or_drop(stream, &bytes, &mut dropped);
        self.stats.dropped = dropped;
        result
    }

    fn error(&mut self, error: DeviceError) -> Result<(), EmulatorError> {
        self.stats.errors_sent += 1;
        let _ = encode::device_error(&mut self.out, self.config.checksum, error);
        self.send_out(false)
    }

    fn read_commands(&mut self) -> Result<(), EmulatorError> {
        let mut buf = [0u8; 256];
        for _ in 0..MAX_READS_PER_POLL {
            let n = self.stream()?.read_available(&mut buf)?;
            if n == 0 {
                break;
            }
            for &byte in &buf[..n] {
                if byte == b'\n' {
                    let line = std::mem::take(&mut self.input);
                    let overflowed = std::mem::replace(&mut self.overflowed, false);
                    let line = line.strip_suffix(b"\r").unwrap_or(&line);
                    if overflowed {
                        self.error(DeviceError::SerialBufferOverflow)?;
                    } else if !line.is_empty() {
                        self.answer(line)?;
                    }
                    self.input.clear();
                } else if self.input.len() < INPUT_CAP {
                    self.input.push(byte);
                } else {
                    self.overflowed = true;
                }
            }
        }
        Ok(())
    }

    fn answer(&mut self, line: &[u8]) -> Result<(), EmulatorError> {
        self.stats.commands += 1;
        let mode = self.config.checksum;
        let sentence = match check_line(line, true) {
            Ok(s) => s,
            Err(LineError::ChecksumMismatch { .. } | LineError::ChecksumFormat) => {
                return self.error(DeviceError::InvalidChecksum);
            }
            Err(LineError::Header) => return self.error(DeviceError::InvalidCommand),
            // Not a command at all (noise on the line): the device ignores it.
            Err(_) => return Ok(()),
        };
        let fields = sentence.fields;
        let mut parts = fields.split(|&b| b == b',');
        let first = if fields.is_empty() { None } else { parts.next() };
        let rest_start = first.map_or(fields.len(), |f| (f.len() + 1).min(fields.len()));
        let values = &fields[rest_start..];
        let values_text = String::from_utf8_lossy(values).into_owned();
        match sentence.header {
            b"VNASY" => {
                let resume = match (first, values.is_empty()) {
                    (Some(b"0"), true) => false,
                    (Some(b"1"), true) => true,
                    (None, _) => return self.error(DeviceError::NotEnoughParameters),
                    (Some(_), false) => return self.error(DeviceError::TooManyParameters),
                    (Some(_), true) => return self.error(DeviceError::InvalidParameter),
                };
                self.paused = !resume;
                self.ascii_schedule.restart();
                self.binary_schedule.restart();
                if self.config.echo_async_command {
                    let _ = encode::async_output(&mut self.out, mode, resume);
                    return self.send_out(false);
                }
                Ok(())
            }
            b"VNRRG" => {
                let Some(register) = first else { return self.error(DeviceError::NotEnoughParameters) };
                if !values.is_empty() {
                    return self.error(DeviceError::TooManyParameters);
                }
                let Some(register) = parse_register(register) else {
                    return self.error(DeviceError::InvalidRegister);
                };
                self.read_register(register)
            }
            b"VNWRG" => {
                let Some(register) = first else { return self.error(DeviceError::NotEnoughParameters) };
                let Some(register) = parse_register(register) else {
                    return self.error(DeviceError::InvalidRegister);
                };
                if values.is_empty() {
                    return self.error(DeviceError::NotEnoughParameters);
                }
                self.write_register(register, values, &values_text)
            }
            _ => self.error(DeviceError::InvalidCommand),
        }
    }

    fn read_register(&mut self, register: u8) -> Result<(), EmulatorError> {
        let mode = self.config.checksum;
        let out = &mut self.out;
        let encoded = match register {
            reg::MODEL_NUMBER => encode::read_reply(out, mode, register, format_args!("{}", self.config.model)),
            reg::SERIAL_NUMBER => {
                encode::read_reply(out, mode, register, format_args!("{:010}", self.config.serial_number))
            }
            reg::FIRMWARE_VERSION => {
                let [a, b, c, d] = self.config.firmware.0;
                encode::read_reply(out, mode, register, format_args!("{a}.{b}.{c}.{d}"))
            }
            reg::ASYNC_OUTPUT_TYPE => {
                let code = self.ascii_output.map_or(0, AsciiOutput::code);
                encode::read_reply(out, mode, register, format_args!("{code}"))
            }
            reg::ASYNC_OUTPUT_FREQUENCY => {
                encode::read_reply(out, mode, register, format_args!("{}", self.ascii_rate.hz()))
            }
            reg::BINARY_OUTPUT_1 => {
                let config = self.binary.unwrap_or(BinaryOutput {
                    mode: AsyncMode::None,
                    rate_divisor: 1,
                    fields: crate::vn100::CommonFields::NONE,
                });
                encode::read_reply(out, mode, register, format_args!("{}", BinaryOutputValues(&config)))
            }
            _ => return self.error(DeviceError::InvalidRegister),
        };
        if encoded.is_err() {
            return self.error(DeviceError::OutputBufferOverflow);
        }
        self.send_out(false)
    }

    fn write_register(&mut self, register: u8, values: &[u8], text: &str) -> Result<(), EmulatorError> {
        let single = || core::str::from_utf8(values).ok().filter(|v| !v.contains(',')).map(str::trim);
        match register {
            reg::MODEL_NUMBER | reg::SERIAL_NUMBER | reg::FIRMWARE_VERSION => {
                return self.error(DeviceError::UnauthorizedAccess);
            }
            reg::ASYNC_OUTPUT_TYPE => {
                let Some(v) = single() else { return self.error(DeviceError::TooManyParameters) };
                match v.parse::<u32>() {
                    Ok(0) => self.ascii_output = None,
                    Ok(code) => match AsciiOutput::from_code(code) {
                        Some(output) => self.ascii_output = Some(output),
                        None => return self.error(DeviceError::InvalidParameter),
                    },
                    Err(_) => return self.error(DeviceError::InvalidParameter),
                }
                self.ascii_schedule.restart();
            }
            reg::ASYNC_OUTPUT_FREQUENCY => {
                let Some(v) = single() else { return self.error(DeviceError::TooManyParameters) };
                match v.parse::<u16>().ok().and_then(AsyncRate::new) {
                    Some(rate) => self.ascii_rate = rate,
                    None => return self.error(DeviceError::InvalidParameter),
                }
                self.ascii_schedule.restart();
            }
            reg::BINARY_OUTPUT_1 => match BinaryOutput::parse(values) {
                Ok(config) => {
                    self.binary = (config.mode != AsyncMode::None).then_some(config);
                    self.binary_schedule.restart();
                }
                Err(_) => return self.error(DeviceError::InvalidParameter),
            },
            _ => return self.error(DeviceError::InvalidRegister),
        }
        if encode::write_register(&mut self.out, self.config.checksum, register, format_args!("{text}")).is_err() {
            return self.error(DeviceError::OutputBufferOverflow);
        }
        self.send_out(false)
    }

    fn stream_outputs(&mut self, now: Duration) -> Result<(), EmulatorError> {
        if self.paused {
            return Ok(());
        }
        if let Some(output) = self.ascii_output {
            let period = Duration::from_secs(1) / u32::from(self.ascii_rate.hz());
            for _ in 0..self.ascii_schedule.due(now, period, MAX_OUTPUTS_PER_POLL) {
                let m = self.source.sample(now);
                if encode::ascii_output(&mut self.out, self.config.checksum, output, &m).is_ok() {
                    self.stats.ascii_sent += 1;
                    self.send_out(false)?;
                }
            }
        }
        if let Some(binary) = self.binary {
            let period = Duration::from_secs_f64(1.0 / binary.rate_hz());
            for _ in 0..self.binary_schedule.due(now, period, MAX_OUTPUTS_PER_POLL) {
                let m = self.source.sample(now);
                if encode::binary(&mut self.out, binary.fields, &m).is_ok() {
                    self.stats.binary_sent += 1;
                    self.send_out(true)?;
                }
            }
        }
        Ok(())
    }
}

impl<S: ByteStream, M: Source<Measurement>> Emulate for Vn100Emulator<S, M> {
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError> {
        let garbage = self.garbage.take();
        if !garbage.is_empty() {
            let mut dropped = self.stats.dropped;
            super::write_or_drop(self.stream()?, &garbage, &mut dropped)?;
            self.stats.dropped = dropped;
        }
        self.read_commands()?;
        if self.faults.silent {
            // A hung device: nothing due is sent, and nothing is owed once it wakes.
            self.ascii_schedule.restart();
            self.binary_schedule.restart();
            return Ok(());
        }
        self.stream_outputs(now)
    }
}

/// A register number: decimal, one to three digits (`6`, `06`, `075`).
fn parse_register(field: &[u8]) -> Option<u8> {
    if field.is_empty() || field.len() > 3 || !field.iter().all(u8::is_ascii_digit) {
        return None;
    }
    core::str::from_utf8(field).ok()?.parse().ok()
}

/// Another hex digit (so the checksum stays well-formed but wrong).
fn corrupt_hex_digit(d: u8) -> u8 {
    if d == b'0' { b'1' } else { b'0' }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::MemoryPipe;

    fn rig() -> (Vn100Emulator<MemoryPipe, impl Source<Measurement>>, MemoryPipe) {
        let (host, device) = MemoryPipe::pair();
        let source = |_now: Duration| Measurement { ypr: [1.0, 2.0, 3.0], ..Measurement::default() };
        (Vn100Emulator::new(device, source, Vn100EmulatorConfig::default()).unwrap(), host)
    }

    fn exchange(
        emu: &mut Vn100Emulator<MemoryPipe, impl Source<Measurement>>,
        host: &mut MemoryPipe,
        cmd: &[u8],
    ) -> String {
        host.write_all(cmd).unwrap();
        emu.read_commands().unwrap();
        let mut buf = [0u8; 512];
        let n = host.read_available(&mut buf).unwrap();
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    #[test]
    fn commands_are_answered_as_the_manual_says() {
        let (mut emu, mut host) = rig();
        assert_eq!(
            exchange(&mut emu, &mut host, b"$VNRRG,01*72\r\n"),
            "$VNRRG,01,VN-100T*4A\r\n"
                .replace("*4A", &format!("*{:02X}", crate::vn100::checksum8(b"VNRRG,01,VN-100T")))
        );
        assert!(exchange(&mut emu, &mut host, b"$VNRRG,01*73\r\n").starts_with("$VNERR,03*"), "bad checksum");
        assert!(exchange(&mut emu, &mut host, b"$VNRRG,01*E15F\r\n").starts_with("$VNRRG,01,VN-100T*"), "CRC");
        assert!(exchange(&mut emu, &mut host, b"$VNXYZ,01*XX\r\n").starts_with("$VNERR,04*"));
        assert!(exchange(&mut emu, &mut host, b"$VNRRG,99*XX\r\n").starts_with("$VNERR,08*"));
        assert!(exchange(&mut emu, &mut host, b"$VNWRG,01,X*XX\r\n").starts_with("$VNERR,09*"));
        assert!(exchange(&mut emu, &mut host, b"$VNWRG,07,3*XX\r\n").starts_with("$VNERR,07*"), "3 Hz");
        assert!(exchange(&mut emu, &mut host, b"$VNWRG,07*XX\r\n").starts_with("$VNERR,05*"));
        assert!(exchange(&mut emu, &mut host, b"$VNWRG,07,100*XX\r\n").starts_with("$VNWRG,07,100*"));
        assert_eq!(emu.ascii_rate().hz(), 100);
        assert!(exchange(&mut emu, &mut host, b"$VNRRG,03*XX\r\n").starts_with("$VNRRG,03,0100012345*"));
        assert!(exchange(&mut emu, &mut host, b"$VNRRG,04*XX\r\n").starts_with("$VNRRG,04,2.1.0.0*"));
        let long = [b'A'; 300];
        host.write_all(&long).unwrap();
        assert!(exchange(&mut emu, &mut host, b"\r\n").starts_with("$VNERR,02*"), "overflow");
    }

    #[test]
    fn outputs_follow_the_configured_rate() {
        let (mut emu, mut host) = rig();
        for ms in 0..1000 {
            emu.poll(Duration::from_millis(ms)).unwrap();
        }
        assert_eq!(emu.stats().ascii_sent, 40, "40 Hz");
        let mut buf = vec![0u8; 65536];
        let n = host.read_available(&mut buf).unwrap();
        assert!(String::from_utf8_lossy(&buf[..n]).starts_with("$VNYMR,+001.000,+002.000,+003.000,"));
    }
}
