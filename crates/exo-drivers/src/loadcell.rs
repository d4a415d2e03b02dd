//! Load-cell amplifiers: the tendon tension `F_lc` of eqs 4-6 of the MFAC paper
//! (`mfac-knee-exoskeleton.md`), as a [`LoadCell`] (N, positive pulling).
//!
//! Two transports, one scaling (`F = raw scale + offset - tare`):
//!
//! - [`SerialLoadCell`]: an amplifier that streams text lines over a [`ByteStream`] (a serial
//!   port): one number per line, optionally followed by a unit (`"12.34\r\n"`, `"+0012.340 kg\n"`),
//!   parsed by [`LineParser`] ([`LineFormat`]: the unit, whether it must be there). The line
//!   buffer is bounded ([`LINE_CAPACITY`] bytes): a longer line, or one that is not a number with
//!   the configured unit, is dropped and counted, and parsing resynchronises at the next line
//!   end (`\n`; a `\r` before it is ignored).
//! - [`CanLoadCell`]: an amplifier that sends the reading in a CAN frame: [`CanField`] says
//!   where (id, byte offset, width 1-4 bytes, signedness, byte order).
//!
//! The parsers need no transport: they are fuzzable, and their encoders
//! ([`LineFormat::encode`], [`CanField::encode`]) serve emulators. The drivers take what has
//! arrived without waiting (bounded per poll) and keep the latest reading, stamped with its
//! arrival on the injected clock; none yet, or one older than the timeout, is an error of kind
//! `Timeout`. [`tare`](SerialLoadCell::tare) makes the present reading zero (in software: it
//! works with any amplifier), [`clear_tare`](SerialLoadCell::clear_tare) undoes it.
//!
//! No particular amplifier's documentation is implied: the format is configuration. (Text
//! output of this kind is what HX711 boards and most weighing-indicator "continuous output"
//! modes print; CAN amplifiers put a 16- or 32-bit integer at a fixed offset.)

use core::time::Duration;
use std::io;

use exo_hal::{Clock, ErrorType, LoadCell, Stamped};

use crate::can::{CanBus, CanError, CanFrame};
use crate::stream::ByteStream;

/// Longest line kept, bytes (without its terminator).
pub const LINE_CAPACITY: usize = 64;
/// Bytes read per poll at most, so a flooding amplifier cannot stall the loop.
pub const MAX_BYTES_PER_POLL: usize = 4096;
/// Frames taken per poll at most.
pub const MAX_FRAMES_PER_POLL: usize = 64;
/// Longest unit text.
pub const MAX_UNIT_LEN: usize = 8;

/// Raw reading to newtons: `F = raw scale + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// N per raw unit (9.80665 for kg, 4.448222 for lbf; negative to flip the sign). Default 1.
    pub scale: f64,
    /// N added after scaling (a fixed zero offset). Default 0.
    pub offset: f64,
}

impl Default for Scaling {
    fn default() -> Self {
        Self {
            scale: 1.0,
            offset: 0.0,
        }
    }
}

impl Scaling {
    /// The force of a raw value, N.
    #[inline]
    pub fn apply(&self, raw: f64) -> f64 {
        raw * self.scale + self.offset
    }

    fn validate(&self) -> Result<(), LoadCellError> {
        if !(self.scale.is_finite() && self.scale != 0.0) {
            return Err(LoadCellError::InvalidSetting {
                field: "scaling.scale",
                value: self.scale,
                expected: "finite, not 0",
            });
        }
        if !self.offset.is_finite() {
            return Err(LoadCellError::InvalidSetting {
                field: "scaling.offset",
                value: self.offset,
                expected: "finite",
            });
        }
        Ok(())
    }
}

/// What can go wrong with a load cell. `Copy`: no allocation on the error path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LoadCellError {
    /// No reading has arrived yet.
    #[error("no reading from the load cell yet")]
    NoData,
    /// The latest reading is older than the timeout.
    #[error("the latest load-cell reading is {age:?} old (limit {limit:?})")]
    Stale {
        /// Its age.
        age: Duration,
        /// The configured timeout.
        limit: Duration,
    },
    /// The serial stream failed (`BrokenPipe`, `NotConnected`: unplugged).
    #[error("load-cell stream: {kind:?}")]
    Io {
        /// The OS error's kind.
        kind: io::ErrorKind,
    },
    /// The CAN bus failed.
    #[error("load-cell CAN bus: {0}")]
    Can(#[from] CanError),
    /// A bad configuration field.
    #[error("load-cell setting {field} must be {expected}, got {value}")]
    InvalidSetting {
        /// The field.
        field: &'static str,
        /// Its value (NaN for a text field).
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
}

impl From<io::Error> for LoadCellError {
    fn from(e: io::Error) -> Self {
        Self::Io { kind: e.kind() }
    }
}

impl exo_hal::Error for LoadCellError {
    fn kind(&self) -> exo_hal::ErrorKind {
        use exo_hal::ErrorKind;
        match self {
            Self::NoData | Self::Stale { .. } => ErrorKind::Timeout,
            Self::Io {
                kind:
                    io::ErrorKind::BrokenPipe
                    | io::ErrorKind::NotConnected
                    | io::ErrorKind::UnexpectedEof,
            } => ErrorKind::Disconnected,
            Self::Io { .. } | Self::InvalidSetting { .. } => ErrorKind::Other,
            Self::Can(e) => e.kind(),
        }
    }
}

/// Counters of the input (garbage is counted, not hidden).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoadCellStats {
    /// Bytes read (serial).
    pub bytes: u64,
    /// Readings accepted.
    pub readings: u64,
    /// Lines that are not a number with the configured unit (or not finite).
    pub garbage: u64,
    /// Lines longer than [`LINE_CAPACITY`], dropped.
    pub overflows: u64,
    /// Empty lines (skipped, not garbage).
    pub empty: u64,
    /// Frames of other ids (CAN).
    pub foreign: u64,
    /// Frames of our id too short for the field (CAN).
    pub malformed: u64,
}

/// The shape of a text line: `[ws] number [ws] [unit] [ws]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LineFormat {
    /// The unit after the number, if the amplifier prints one (ASCII letters, `/` or `%`, at
    /// most [`MAX_UNIT_LEN`]). Default none.
    pub unit: Option<String>,
    /// Whether a line without the unit is garbage (else the unit is optional). Default false.
    pub unit_required: bool,
}

impl LineFormat {
    fn validate(&self) -> Result<(), LoadCellError> {
        if let Some(unit) = &self.unit {
            let ok = !unit.is_empty()
                && unit.len() <= MAX_UNIT_LEN
                && unit
                    .bytes()
                    .all(|b| b.is_ascii_alphabetic() || b == b'/' || b == b'%');
            if !ok {
                return Err(LoadCellError::InvalidSetting {
                    field: "format.unit",
                    value: f64::NAN,
                    expected: "1 to 8 ASCII letters, '/' or '%'",
                });
            }
        } else if self.unit_required {
            return Err(LoadCellError::InvalidSetting {
                field: "format.unit_required",
                value: 1.0,
                expected: "false when no unit is given",
            });
        }
        Ok(())
    }

    /// The number of one line (without its terminator), or `None` when it is garbage.
    pub fn parse(&self, line: &[u8]) -> Option<f64> {
        let text = core::str::from_utf8(line).ok()?.trim();
        let number = match &self.unit {
            Some(unit) => match text.strip_suffix(unit.as_str()) {
                Some(rest) => rest.trim_end(),
                None if self.unit_required => return None,
                None => text,
            },
            None => text,
        };
        // Only digits, sign, point and exponent: `f64::from_str` would take "inf" and "NaN".
        if number.is_empty()
            || !number
                .bytes()
                .all(|b| b.is_ascii_digit() || b"+-.eE".contains(&b))
        {
            return None;
        }
        number.parse::<f64>().ok().filter(|v| v.is_finite())
    }

    /// A line for `value` (the encoder of emulators): `"{value:.3} {unit}\r\n"`.
    pub fn encode(&self, value: f64) -> String {
        match &self.unit {
            Some(unit) => format!("{value:.3} {unit}\r\n"),
            None => format!("{value:.3}\r\n"),
        }
    }
}

/// A bounded line splitter: feed it bytes, it yields lines; see the [module documentation](self).
#[derive(Debug, Clone)]
pub struct LineParser {
    buf: [u8; LINE_CAPACITY],
    len: usize,
    overflow: bool,
}

impl Default for LineParser {
    fn default() -> Self {
        Self {
            buf: [0; LINE_CAPACITY],
            len: 0,
            overflow: false,
        }
    }
}

/// What one byte completed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineEvent<'a> {
    /// A whole line (without `\r\n`).
    Line(&'a [u8]),
    /// A line longer than [`LINE_CAPACITY`] ended: dropped.
    Overflow,
}

impl LineParser {
    /// A parser at the start of a line.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the partial line.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Takes one byte; returns the line it ends, if it is `\n`.
    #[inline]
    pub fn push(&mut self, byte: u8) -> Option<LineEvent<'_>> {
        match byte {
            b'\n' => {
                let overflow = core::mem::take(&mut self.overflow);
                let len = core::mem::take(&mut self.len);
                if overflow {
                    return Some(LineEvent::Overflow);
                }
                let line = &self.buf[..len];
                Some(LineEvent::Line(line.strip_suffix(b"\r").unwrap_or(line)))
            }
            _ if self.overflow => None,
            _ if self.len == LINE_CAPACITY => {
                self.overflow = true;
                self.len = 0;
                None
            }
            _ => {
                self.buf[self.len] = byte;
                self.len += 1;
                None
            }
        }
    }
}

/// Byte order of a CAN field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Endian {
    /// Most significant byte first (Motorola).
    #[default]
    Big,
    /// Least significant byte first (Intel).
    Little,
}

/// Where a CAN frame carries the reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanField {
    /// The frame's id.
    pub id: u32,
    /// Whether the id is extended (29 bits).
    pub extended: bool,
    /// Index of the field's first byte.
    pub offset: u8,
    /// Width in bytes, 1-4.
    pub width: u8,
    /// Two's-complement signed (else unsigned).
    pub signed: bool,
    /// Byte order.
    pub endian: Endian,
}

impl CanField {
    fn validate(&self) -> Result<(), LoadCellError> {
        let bad = |field, value: u32, expected| {
            Err(LoadCellError::InvalidSetting {
                field,
                value: f64::from(value),
                expected,
            })
        };
        let id_max = if self.extended { 1 << 29 } else { 1 << 11 };
        if self.id >= id_max {
            return bad(
                "field.id",
                self.id,
                "< 2^11 (standard) or < 2^29 (extended)",
            );
        }
        if !(1..=4).contains(&self.width) {
            return bad("field.width", u32::from(self.width), "1 to 4 bytes");
        }
        if usize::from(self.offset) + usize::from(self.width) > 8 {
            return bad(
                "field.offset",
                u32::from(self.offset),
                "offset + width <= 8",
            );
        }
        Ok(())
    }

    /// Whether `frame` is this field's frame (id and id type).
    pub fn matches(&self, frame: &CanFrame) -> bool {
        frame.raw_id() == (self.id, self.extended)
    }

    /// The raw value in `data`, or `None` when the frame is too short.
    #[inline]
    pub fn decode(&self, data: &[u8]) -> Option<i64> {
        let (start, width) = (usize::from(self.offset), usize::from(self.width));
        let bytes = data.get(start..start + width)?;
        let mut raw: u32 = 0;
        for i in 0..width {
            let b = match self.endian {
                Endian::Big => bytes[i],
                Endian::Little => bytes[width - 1 - i],
            };
            raw = (raw << 8) | u32::from(b);
        }
        let bits = 8 * width as u32;
        if self.signed && bits < 32 && raw & (1 << (bits - 1)) != 0 {
            Some(i64::from(raw) - (1i64 << bits))
        } else if self.signed {
            Some(i64::from(raw as i32))
        } else {
            Some(i64::from(raw))
        }
    }

    /// The frame carrying `raw` (the encoder of emulators; `raw` is truncated to the width),
    /// with `len` data bytes (at least offset + width).
    pub fn encode(&self, raw: i64, len: usize) -> Option<CanFrame> {
        let width = usize::from(self.width);
        let start = usize::from(self.offset);
        let mut data = [0u8; 8];
        let len = len.clamp(start + width, 8);
        let bytes = (raw as u32).to_be_bytes();
        for i in 0..width {
            let b = bytes[4 - width + i];
            match self.endian {
                Endian::Big => data[start + i] = b,
                Endian::Little => data[start + width - 1 - i] = b,
            }
        }
        if self.extended {
            CanFrame::extended(self.id, &data[..len])
        } else {
            CanFrame::standard(self.id as u16, &data[..len])
        }
    }
}

/// The state both drivers share: scaling, tare, the latest reading, counters.
#[derive(Debug, Clone)]
struct Core<C: Clock> {
    clock: C,
    scaling: Scaling,
    timeout: Duration,
    tare: f64,
    /// The latest reading before the tare, N.
    latest: Option<Stamped<f64>>,
    stats: LoadCellStats,
}

impl<C: Clock> Core<C> {
    fn new(clock: C, scaling: Scaling, timeout: Duration) -> Result<Self, LoadCellError> {
        scaling.validate()?;
        if timeout.is_zero() {
            return Err(LoadCellError::InvalidSetting {
                field: "timeout",
                value: 0.0,
                expected: "> 0 s",
            });
        }
        Ok(Self {
            clock,
            scaling,
            timeout,
            tare: 0.0,
            latest: None,
            stats: LoadCellStats::default(),
        })
    }

    fn accept(&mut self, raw: f64) {
        self.stats.readings += 1;
        self.latest = Some(Stamped::new(self.clock.now(), self.scaling.apply(raw)));
    }

    /// The latest untared reading, if fresh.
    fn fresh(&self) -> Result<Stamped<f64>, LoadCellError> {
        let latest = self.latest.ok_or(LoadCellError::NoData)?;
        let age = self.clock.now().saturating_sub(latest.timestamp);
        if age > self.timeout {
            return Err(LoadCellError::Stale {
                age,
                limit: self.timeout,
            });
        }
        Ok(latest)
    }

    fn read(&self) -> Result<Stamped<f64>, LoadCellError> {
        Ok(self.fresh()?.map(|f| f - self.tare))
    }

    fn tare(&mut self) -> Result<f64, LoadCellError> {
        self.tare = self.fresh()?.value;
        Ok(self.tare)
    }
}

/// Settings of a [`SerialLoadCell`].
#[derive(Debug, Clone, PartialEq)]
pub struct SerialLoadCellConfig {
    /// The line format.
    pub format: LineFormat,
    /// Number to newtons.
    pub scaling: Scaling,
    /// A reading older than this is stale. Default 20 ms (the runtime's default staleness).
    pub timeout: Duration,
}

impl Default for SerialLoadCellConfig {
    fn default() -> Self {
        Self {
            format: LineFormat::default(),
            scaling: Scaling::default(),
            timeout: DEFAULT_TIMEOUT,
        }
    }
}

const DEFAULT_TIMEOUT: Duration = Duration::from_millis(20);

/// A load-cell amplifier streaming text lines over a [`ByteStream`].
#[derive(Debug)]
pub struct SerialLoadCell<S: ByteStream, C: Clock> {
    stream: S,
    format: LineFormat,
    parser: LineParser,
    core: Core<C>,
}

impl<S: ByteStream, C: Clock> SerialLoadCell<S, C> {
    /// The driver of the amplifier on `stream`; validates `config`.
    pub fn new(stream: S, clock: C, config: SerialLoadCellConfig) -> Result<Self, LoadCellError> {
        config.format.validate()?;
        let core = Core::new(clock, config.scaling, config.timeout)?;
        Ok(Self {
            stream,
            format: config.format,
            parser: LineParser::new(),
            core,
        })
    }

    /// Input counters.
    pub fn stats(&self) -> &LoadCellStats {
        &self.core.stats
    }

    /// The stream (to send the amplifier a command of its own, for instance).
    pub fn stream_mut(&mut self) -> &mut S {
        &mut self.stream
    }

    /// Reads what has arrived (at most [`MAX_BYTES_PER_POLL`] bytes); returns the readings taken.
    pub fn poll(&mut self) -> Result<usize, LoadCellError> {
        let mut chunk = [0u8; 256];
        let mut taken = 0;
        let mut read = 0;
        while read < MAX_BYTES_PER_POLL {
            let n = match self.stream.read_available(&mut chunk) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e)
                    if e.kind() == io::ErrorKind::WouldBlock
                        || e.kind() == io::ErrorKind::TimedOut =>
                {
                    break;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.into()),
            };
            read += n;
            self.core.stats.bytes += n as u64;
            for &byte in &chunk[..n] {
                let value = match self.parser.push(byte) {
                    None => continue,
                    Some(LineEvent::Overflow) => {
                        self.core.stats.overflows += 1;
                        continue;
                    }
                    Some(LineEvent::Line(line)) if line.iter().all(u8::is_ascii_whitespace) => {
                        self.core.stats.empty += 1;
                        continue;
                    }
                    Some(LineEvent::Line(line)) => self.format.parse(line),
                };
                match value {
                    Some(v) => {
                        self.core.accept(v);
                        taken += 1;
                    }
                    None => self.core.stats.garbage += 1,
                }
            }
        }
        Ok(taken)
    }

}


/// Settings of a [`CanLoadCell`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanLoadCellConfig {
    /// Where the frame carries the reading.
    pub field: CanField,
    /// Raw value to newtons.
    pub scaling: Scaling,
    /// A reading older than this is stale. Default 20 ms.
    pub timeout: Duration,
}

impl CanLoadCellConfig {
    /// `field` with unit scaling and the default timeout.
    pub fn new(field: CanField) -> Self {
        Self {
            field,
            scaling: Scaling::default(),
            timeout: DEFAULT_TIMEOUT,
        }
    }
}

/// A load-cell amplifier sending its reading in CAN frames.
#[derive(Debug)]
pub struct CanLoadCell<B: CanBus, C: Clock> {
    bus: B,
    field: CanField,
    core: Core<C>,
}

impl<B: CanBus, C: Clock> CanLoadCell<B, C> {
    /// The driver of the amplifier on `bus`; validates `config`.
    pub fn new(bus: B, clock: C, config: CanLoadCellConfig) -> Result<Self, LoadCellError> {
        config.field.validate()?;
        Ok(Self {
            bus,
            field: config.field,
            core: Core::new(clock, config.scaling, config.timeout)?,
        })
    }

    /// Input counters.
    pub fn stats(&self) -> &LoadCellStats {
        &self.core.stats
    }

    /// The bus.
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    /// Takes the frames that have arrived (at most [`MAX_FRAMES_PER_POLL`]); returns the
    /// readings taken.
    pub fn poll(&mut self) -> Result<usize, LoadCellError> {
        let mut taken = 0;
        for _ in 0..MAX_FRAMES_PER_POLL {
            let Some(frame) = self.bus.try_recv()? else {
                break;
            };
            if !self.field.matches(&frame) || embedded_can::Frame::is_remote_frame(&frame) {
                self.core.stats.foreign += 1;
                continue;
            }
            match self.field.decode(frame.bytes()) {
                Some(raw) => {
                    self.core.accept(raw as f64);
                    taken += 1;
                }
                None => self.core.stats.malformed += 1,
            }
        }
        Ok(taken)
    }

}


/// What both drivers share on top of their own `poll` and `core: Core<C>`: the tare and the
/// [`LoadCell`] impl (a fresh poll, then the core's latest reading less the tare).
macro_rules! tared_load_cell {
    ($name:ident < $t:ident : $bound:path >) => {
        impl<$t: $bound, C: Clock> $name<$t, C> {
            /// Polls, then makes the present reading zero; returns the tare, N (before it).
            pub fn tare(&mut self) -> Result<f64, LoadCellError> {
                self.poll()?;
                self.core.tare()
            }

            /// Removes the tare.
            pub fn clear_tare(&mut self) {
                self.core.tare = 0.0;
            }

            /// The tare in force, N.
            pub fn tare_value(&self) -> f64 {
                self.core.tare
            }
        }

        impl<$t: $bound, C: Clock> ErrorType for $name<$t, C> {
            type Error = LoadCellError;
        }

        impl<$t: $bound, C: Clock> LoadCell for $name<$t, C> {
            fn read_force(&mut self) -> Result<Stamped<f64>, LoadCellError> {
                self.poll()?;
                self.core.read()
            }
        }
    };
}

tared_load_cell!(SerialLoadCell<S: ByteStream>);
tared_load_cell!(CanLoadCell<B: CanBus>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_parse_with_and_without_units() {
        let kg = LineFormat {
            unit: Some("kg".into()),
            unit_required: false,
        };
        assert_eq!(kg.parse(b"  +0012.340 kg"), Some(12.34));
        assert_eq!(kg.parse(b"-1.5kg "), Some(-1.5));
        assert_eq!(kg.parse(b"3"), Some(3.0), "the unit is optional");
        assert_eq!(kg.parse(b"3 N"), None, "another unit");
        let strict = LineFormat {
            unit_required: true,
            ..kg.clone()
        };
        assert_eq!(strict.parse(b"3"), None);
        let bare = LineFormat::default();
        for garbage in [
            &b"inf"[..],
            b"NaN",
            b"1.2.3",
            b"",
            b"12 kg",
            b"\xff\xfe",
            b"1e999",
        ] {
            assert_eq!(bare.parse(garbage), None, "{garbage:?}");
        }
        assert_eq!(bare.parse(b"1e3"), Some(1000.0));
    }

    #[test]
    fn the_line_parser_is_bounded_and_resynchronises() {
        let mut p = LineParser::new();
        let mut lines = Vec::new();
        let input: Vec<u8> = [&b"1.0\r\n"[..], &[b'9'; LINE_CAPACITY + 10], b"\n2.5\n"].concat();
        for &b in &input {
            match p.push(b) {
                Some(LineEvent::Line(l)) => lines.push(Some(l.to_vec())),
                Some(LineEvent::Overflow) => lines.push(None),
                None => {}
            }
        }
        assert_eq!(
            lines,
            vec![Some(b"1.0".to_vec()), None, Some(b"2.5".to_vec())]
        );
    }

    #[test]
    fn can_fields_decode_every_width_signedness_and_order() {
        let f = |width, signed, endian| CanField {
            id: 0x100,
            extended: false,
            offset: 2,
            width,
            signed,
            endian,
        };
        let data = [0u8, 0, 0xFF, 0xFE, 0x01, 0x80, 0, 0];
        assert_eq!(f(1, true, Endian::Big).decode(&data), Some(-1));
        assert_eq!(f(1, false, Endian::Big).decode(&data), Some(255));
        assert_eq!(f(2, true, Endian::Big).decode(&data), Some(-2));
        assert_eq!(f(2, true, Endian::Little).decode(&data), Some(-257));
        assert_eq!(f(3, false, Endian::Big).decode(&data), Some(0xFFFE01));
        assert_eq!(
            f(4, true, Endian::Big).decode(&data),
            Some(0xFFFE_0180_u32 as i32 as i64)
        );
        assert_eq!(f(4, false, Endian::Little).decode(&data), Some(0x8001_FEFF));
        assert_eq!(
            f(4, false, Endian::Big).decode(&data[..5]),
            None,
            "too short"
        );
    }
}
