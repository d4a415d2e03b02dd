//! SLCAN: CAN over a serial line, the ASCII protocol of the Lawicel CAN232 and CANUSB adapters
//! (LAWICEL AB, "CAN232 Version 3 Manual", 2010, and the CANUSB manual: the same command set),
//! which most USB-CAN sticks (CANable, USBtin, many CH340 clones) speak too.
//!
//! Every message is one ASCII line ended by CR (`\r`); hex digits are upper case when we write
//! them and either case when we read them.
//!
//! | host sends | meaning | adapter answers |
//! |---|---|---|
//! | `S0`..`S8` | bit rate 10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k, 1M ([`Bitrate`]) | `\r`, or BEL |
//! | `O` / `C` | open / close the CAN channel | `\r`, or BEL (`C` on a closed channel) |
//! | `Z0` / `Z1` | receive timestamps off / on (channel closed) | `\r`, or BEL |
//! | `F` | read the status flags | `Fxx\r` ([`StatusFlags`]) |
//! | `tiiildd..` | send a data frame, 11-bit id `iii`, `l` = dlc 0..8, `dd` per byte | `z\r` (CAN232; some send `\r`), BEL |
//! | `Tiiiiiiiildd..` | the same with a 29-bit id | `Z\r` (or `\r`), BEL |
//! | `riiil` / `Riiiiiiiil` | send a remote frame (dlc, no data) | as `t` / `T` |
//!
//! The adapter sends received frames in the same `t`/`T`/`r`/`R` form, followed, when
//! timestamps are on, by 4 hex digits: the milliseconds within the current minute,
//! 0..=0xEA5F (59 999), then `\r`. The longest line is therefore an extended data frame with
//! 8 bytes and a timestamp: 1 + 8 + 1 + 16 + 4 = 30 characters ([`LINE_MAX`]) and its CR.
//!
//! Beyond Lawicel, the decoder reads the bus-state lines of the Linux kernel's SLCAN driver
//! (`drivers/net/can/slcan/slcan-core.c`), which CANable-style firmwares send:
//! `s` + `a`/`w`/`p`/`b` (error active, warning, passive, bus-off) + the receive and transmit
//! error counters as 3 decimal digits each, e.g. `sb256256\r`.
//!
//! The codec is ours and allocation-free: [`encode_frame`] writes into a fixed
//! `[u8; FRAME_LINE_MAX]`; [`Decoder`] is an incremental parser fed arbitrary chunks (a frame
//! may be split anywhere). It validates every field (hex digits, id range, dlc 0..8, data length
//! against the dlc, timestamp range), drops a bad line whole and resynchronises at the next CR,
//! and drops (and counts) lines longer than [`LINE_MAX`] without buffering them.
//!
//! [`SlcanBus`] puts the codec on a [`ByteStream`] and implements [`CanBus`]:
//!
//! ```text
//! open:     C\r  -> \r | BEL      (close whatever was open; BEL if it was closed)
//!           Sn\r -> \r            (bit rate)
//!          [Zn\r -> \r]           (timestamps, if the settings ask)
//!           O\r  -> \r            (open)       each reply awaited at most reply_timeout
//! send:     frame -> encode_frame -> stream.write_all
//! try_recv: stream.read_available -> 256-byte chunk -> Decoder -> frame | ack | status | BEL
//! ```
//!
//! Lawicel's status flags have no bus-off bit; [`SlcanSettings::bus_off_flags`] says which
//! flags mean bus-off for the adapter at hand, and a bus-state line `sb…` always does.

use std::io;
use std::time::{Duration, Instant};

use embedded_can::{ExtendedId, Frame as _, Id, StandardId};

use super::{CanBus, CanError, CanFrame};
use crate::ByteStream;

/// The longest line an adapter sends, without its CR: an extended data frame with 8 bytes and
/// a timestamp (`T` + 8 id digits + dlc + 16 data digits + 4 timestamp digits).
pub const LINE_MAX: usize = 30;

/// The buffer [`encode_frame`] writes into: the longest line and its CR.
pub const FRAME_LINE_MAX: usize = LINE_MAX + 1;

const CR: u8 = b'\r';
const BEL: u8 = 0x07;
const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

/// Hex digit values, `INVALID` for anything else: one load per digit.
const HEX_VALUE: [u8; 256] = {
    let mut table = [INVALID; 256];
    let mut i = 0;
    while i < 10 {
        table[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        table[b'A' as usize + i] = 10 + i as u8;
        table[b'a' as usize + i] = 10 + i as u8;
        i += 1;
    }
    table
};
const INVALID: u8 = 0xFF;

/// The CAN bit rates of the `S0`..`S8` commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Bitrate {
    /// 10 kbit/s (`S0`).
    K10,
    /// 20 kbit/s (`S1`).
    K20,
    /// 50 kbit/s (`S2`).
    K50,
    /// 100 kbit/s (`S3`).
    K100,
    /// 125 kbit/s (`S4`).
    K125,
    /// 250 kbit/s (`S5`).
    K250,
    /// 500 kbit/s (`S6`).
    K500,
    /// 800 kbit/s (`S7`).
    K800,
    /// 1 Mbit/s (`S8`), what the AK-series actuators use.
    M1,
}

impl Bitrate {
    /// Every bit rate, in the order of its command digit.
    pub const ALL: [Self; 9] =
        [Self::K10, Self::K20, Self::K50, Self::K100, Self::K125, Self::K250, Self::K500, Self::K800, Self::M1];

    /// The rate in bit/s.
    pub fn bits_per_second(self) -> u32 {
        match self {
            Self::K10 => 10_000,
            Self::K20 => 20_000,
            Self::K50 => 50_000,
            Self::K100 => 100_000,
            Self::K125 => 125_000,
            Self::K250 => 250_000,
            Self::K500 => 500_000,
            Self::K800 => 800_000,
            Self::M1 => 1_000_000,
        }
    }

    /// The SLCAN rate for `bits_per_second`, if it has one.
    pub fn from_bits_per_second(bits_per_second: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|b| b.bits_per_second() == bits_per_second)
    }

    /// The digit of its `S` command, `b'0'`..=`b'8'`.
    pub fn code(self) -> u8 {
        b'0' + self as u8
    }
}

/// A receive timestamp: the milliseconds within the adapter's current minute, 0..=0xEA5F.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Timestamp(u16);

impl Timestamp {
    /// The largest timestamp, 59 999 ms: the counter wraps to 0 each minute.
    pub const MAX_MS: u16 = 0xEA5F;

    /// A timestamp, if `ms` <= [`Timestamp::MAX_MS`].
    pub fn new(ms: u16) -> Option<Self> {
        (ms <= Self::MAX_MS).then_some(Self(ms))
    }

    /// The milliseconds within the minute.
    pub fn millis(self) -> u16 {
        self.0
    }
}

/// The status flags of the `F` reply (Lawicel: the SJA1000's interrupt flags, cleared on read).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StatusFlags(u8);

impl StatusFlags {
    /// No flag.
    pub const EMPTY: Self = Self(0);
    /// Bit 0: the adapter's receive FIFO is full (frames are being lost).
    pub const RX_FIFO_FULL: Self = Self(0x01);
    /// Bit 1: the adapter's transmit FIFO is full.
    pub const TX_FIFO_FULL: Self = Self(0x02);
    /// Bit 2: error warning (an error counter reached 96).
    pub const ERROR_WARNING: Self = Self(0x04);
    /// Bit 3: data overrun in the CAN controller.
    pub const DATA_OVERRUN: Self = Self(0x08);
    /// Bit 5: error passive (an error counter reached 128).
    pub const ERROR_PASSIVE: Self = Self(0x20);
    /// Bit 6: arbitration lost.
    pub const ARBITRATION_LOST: Self = Self(0x40);
    /// Bit 7: bus error.
    pub const BUS_ERROR: Self = Self(0x80);

    /// The flags of a raw byte.
    pub const fn from_bits(bits: u8) -> Self {
        Self(bits)
    }

    /// The raw byte.
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// Whether every flag of `other` is set.
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether no flag is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Both sets of flags.
    pub const fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

/// The CAN controller's error state, from a bus-state line (`sa`, `sw`, `sp`, `sb`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BusState {
    /// Error active: normal operation.
    ErrorActive,
    /// An error counter is at 96 or more.
    ErrorWarning,
    /// An error counter is at 128 or more: the controller only flags errors passively.
    ErrorPassive,
    /// The transmit error counter passed 255: the controller is off the bus.
    BusOff,
}

/// A host command other than a frame: each is a constant line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `Sn`: set the bit rate (channel closed).
    SetBitrate(Bitrate),
    /// `O`: open the channel.
    Open,
    /// `C`: close the channel.
    Close,
    /// `Z0` / `Z1`: receive timestamps off / on (channel closed).
    Timestamps(bool),
    /// `F`: read the status flags.
    ReadStatus,
}

impl Command {
    /// The command's line, with its CR.
    pub fn bytes(self) -> &'static [u8] {
        const RATES: [&[u8]; 9] = [b"S0\r", b"S1\r", b"S2\r", b"S3\r", b"S4\r", b"S5\r", b"S6\r", b"S7\r", b"S8\r"];
        match self {
            Self::SetBitrate(rate) => RATES[rate as usize],
            Self::Open => b"O\r",
            Self::Close => b"C\r",
            Self::Timestamps(false) => b"Z0\r",
            Self::Timestamps(true) => b"Z1\r",
            Self::ReadStatus => b"F\r",
        }
    }

    /// The command as text without its CR, for error messages.
    pub fn name(self) -> &'static str {
        const RATES: [&str; 9] = ["S0", "S1", "S2", "S3", "S4", "S5", "S6", "S7", "S8"];
        match self {
            Self::SetBitrate(rate) => RATES[rate as usize],
            Self::Open => "O",
            Self::Close => "C",
            Self::Timestamps(false) => "Z0",
            Self::Timestamps(true) => "Z1",
            Self::ReadStatus => "F",
        }
    }
}

/// Writes `frame` (and the receive `timestamp`, which only an adapter or its emulator sends) as
/// an SLCAN line with its CR into `out`; returns the line's length.
pub fn encode_frame(frame: &CanFrame, timestamp: Option<Timestamp>, out: &mut [u8; FRAME_LINE_MAX]) -> usize {
    let (raw_id, extended) = frame.raw_id();
    let remote = frame.is_remote_frame();
    out[0] = match (extended, remote) {
        (false, false) => b't',
        (false, true) => b'r',
        (true, false) => b'T',
        (true, true) => b'R',
    };
    let id_digits = if extended { 8 } else { 3 };
    for i in 0..id_digits {
        let shift = 4 * (id_digits - 1 - i);
        out[1 + i] = HEX_UPPER[((raw_id >> shift) & 0xF) as usize];
    }
    let mut n = 1 + id_digits;
    // A remote frame's dlc is below 9 too: CanFrame guarantees it.
    out[n] = b'0' + (frame.dlc() as u8 & 0x0F);
    n += 1;
    for &byte in frame.bytes() {
        out[n] = HEX_UPPER[usize::from(byte >> 4)];
        out[n + 1] = HEX_UPPER[usize::from(byte & 0xF)];
        n += 2;
    }
    if let Some(ts) = timestamp {
        let ms = ts.millis();
        for shift in [12, 8, 4, 0] {
            out[n] = HEX_UPPER[usize::from((ms >> shift) & 0xF)];
            n += 1;
        }
    }
    out[n] = CR;
    n + 1
}

/// One message from the adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// A received CAN frame, with its timestamp when timestamps are on.
    Frame {
        /// The frame.
        frame: CanFrame,
        /// The adapter's receive time, when timestamps are on.
        timestamp: Option<Timestamp>,
    },
    /// `\r`: the last command succeeded (some adapters also answer frames so).
    Ok,
    /// BEL: the last command or frame was refused.
    Refused,
    /// `z\r` / `Z\r`: a standard / extended frame was queued for transmission.
    TxAck {
        /// Whether it acknowledges an extended (`T`/`R`) frame.
        extended: bool,
    },
    /// `Fxx\r`: the status flags.
    Status(StatusFlags),
    /// `s<state><rx><tx>\r`: the controller's error state and counters (Linux SLCAN extension).
    BusState {
        /// The error state.
        state: BusState,
        /// Receive error counter.
        rx_errors: u16,
        /// Transmit error counter.
        tx_errors: u16,
    },
}

/// Why a line from the adapter was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// The line starts with a character no SLCAN message starts with.
    #[error("SLCAN line of unknown type {0:#04x}")]
    UnknownType(u8),
    /// A character that should be a hex digit is not.
    #[error("SLCAN line: {byte:#04x} at column {column} is not a hex digit")]
    NotHex {
        /// Zero-based column in the line.
        column: u8,
        /// The character.
        byte: u8,
    },
    /// The data length code is not a digit 0..8.
    #[error("SLCAN frame: dlc {0:#04x} is not a digit 0-8")]
    BadDlc(u8),
    /// A standard frame's id is above 0x7FF, or an extended one's above 0x1FFF_FFFF.
    #[error("SLCAN frame: id {id:#x} does not fit in {bits} bits")]
    IdOutOfRange {
        /// The id read.
        id: u32,
        /// 11 for a standard frame, 29 for an extended one.
        bits: u8,
    },
    /// The line's length does not match its type (and, for a frame, its dlc, with or without
    /// a timestamp).
    #[error("SLCAN line of type {kind:?} is {length} characters long, {expected} expected (+4 with a timestamp)")]
    WrongLength {
        /// The line type character.
        kind: char,
        /// The length read.
        length: u8,
        /// The length without a timestamp.
        expected: u8,
    },
    /// A timestamp above 0xEA5F.
    #[error("SLCAN frame: timestamp {0:#06x} above 0xEA5F")]
    TimestampOutOfRange(u16),
    /// A bus-state line with an unknown state letter or non-decimal counters.
    #[error("SLCAN bus-state line: bad state {state:?} or counters")]
    BadBusState {
        /// The state character.
        state: char,
    },
    /// A line longer than [`LINE_MAX`]: dropped unread.
    #[error("SLCAN line longer than {LINE_MAX} characters, dropped")]
    LineTooLong,
}

/// What a [`Decoder`] has seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Messages decoded (frames included).
    pub messages: u64,
    /// Frames decoded.
    pub frames: u64,
    /// Lines dropped because they did not parse (over-long ones included).
    pub parse_errors: u64,
    /// Lines dropped because they were longer than [`LINE_MAX`].
    pub overlong_lines: u64,
}

/// An incremental SLCAN parser: feed it bytes as they come ([`Decoder::push`] or
/// [`Decoder::decode`]); it keeps at most one partial line, in a fixed buffer.
#[derive(Debug, Clone)]
pub struct Decoder {
    line: [u8; LINE_MAX],
    len: usize,
    /// The current line passed [`LINE_MAX`]: skip to its CR.
    overlong: bool,
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            line: [0; LINE_MAX],
            len: 0,
            overlong: false,
            stats: DecoderStats { messages: 0, frames: 0, parse_errors: 0, overlong_lines: 0 },
        }
    }

    /// What it has decoded and dropped so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Drops the partial line, if any (after a reconnection).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overlong = false;
    }

    /// Takes one byte; returns the message (or the reason its line was dropped) when the byte
    /// ends one.
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, ParseError>> {
        self.next_message(&[byte]).1
    }

    /// Decodes `bytes` up to and including the first line end (CR or BEL): returns how many
    /// bytes it took, and the message (or the reason its line was dropped) if a line ended.
    /// Without a line end it keeps the bytes as a partial line and takes them all.
    ///
    /// A line that lies whole in `bytes` is parsed where it is; only a line split across calls
    /// is copied into the decoder's buffer.
    #[inline]
    pub fn next_message(&mut self, bytes: &[u8]) -> (usize, Option<Result<Message, ParseError>>) {
        match bytes.iter().position(|&b| b == CR || b == BEL) {
            None => {
                self.extend(bytes);
                (bytes.len(), None)
            }
            Some(end) => (end + 1, Some(self.finish(&bytes[..end], bytes[end]))),
        }
    }

    /// The messages (and dropped lines) that `bytes` completes, in order; a line left
    /// unfinished at the end of `bytes` is kept for the next call.
    pub fn decode<'d, 'b>(&'d mut self, bytes: &'b [u8]) -> Decoded<'d, 'b> {
        Decoded { decoder: self, bytes }
    }

    /// Appends part of a line. Lines may start with LF (adapters that end lines with CR LF).
    fn extend(&mut self, bytes: &[u8]) {
        if self.overlong {
            return;
        }
        let bytes = if self.len == 0 { skip_line_feeds(bytes) } else { bytes };
        let end = self.len + bytes.len();
        if end > LINE_MAX {
            // Not kept: only its end matters, to resynchronise.
            self.overlong = true;
        } else {
            self.line[self.len..end].copy_from_slice(bytes);
            self.len = end;
        }
    }

    /// Ends the line whose last part is `tail` with `terminator` (CR or BEL).
    fn finish(&mut self, tail: &[u8], terminator: u8) -> Result<Message, ParseError> {
        let result = if self.len == 0 && !self.overlong {
            let line = skip_line_feeds(tail);
            if terminator == BEL {
                self.refused(!line.is_empty())
            } else if line.len() > LINE_MAX {
                self.stats.overlong_lines += 1;
                Err(ParseError::LineTooLong)
            } else {
                parse_line(line)
            }
        } else {
            self.extend(tail);
            if terminator == BEL {
                self.refused(true)
            } else if self.overlong {
                self.stats.overlong_lines += 1;
                Err(ParseError::LineTooLong)
            } else {
                parse_line(&self.line[..self.len])
            }
        };
        self.reset();
        match &result {
            Ok(message) => {
                self.stats.messages += 1;
                if matches!(message, Message::Frame { .. }) {
                    self.stats.frames += 1;
                }
            }
            Err(_) => self.stats.parse_errors += 1,
        }
        result
    }

    /// BEL is a whole reply on its own; bytes before it were noise or a line the adapter cut
    /// short: dropped, and counted.
    fn refused(&mut self, dropped_bytes: bool) -> Result<Message, ParseError> {
        if dropped_bytes {
            self.stats.parse_errors += 1;
        }
        Ok(Message::Refused)
    }
}

fn skip_line_feeds(mut bytes: &[u8]) -> &[u8] {
    while let [b'\n', rest @ ..] = bytes {
        bytes = rest;
    }
    bytes
}

/// The iterator of [`Decoder::decode`].
#[derive(Debug)]
pub struct Decoded<'d, 'b> {
    decoder: &'d mut Decoder,
    bytes: &'b [u8],
}

impl Iterator for Decoded<'_, '_> {
    type Item = Result<Message, ParseError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.bytes.is_empty() {
            let (used, message) = self.decoder.next_message(self.bytes);
            self.bytes = &self.bytes[used..];
            if message.is_some() {
                return message;
            }
        }
        None
    }
}

/// Parses one complete line from the adapter, without its CR.
pub fn parse_line(line: &[u8]) -> Result<Message, ParseError> {
    let Some(&kind) = line.first() else { return Ok(Message::Ok) };
    match kind {
        b't' | b'r' | b'T' | b'R' => parse_frame(kind, line),
        b'z' | b'Z' if line.len() == 1 => Ok(Message::TxAck { extended: kind == b'Z' }),
        b'F' if line.len() == 3 => Ok(Message::Status(StatusFlags(hex_value(line, 1, 2)? as u8))),
        b's' if line.len() == 8 => parse_bus_state(line),
        b'z' | b'Z' | b'F' | b's' => Err(ParseError::WrongLength {
            kind: char::from(kind),
            length: line.len() as u8,
            expected: match kind {
                b'F' => 3,
                b's' => 8,
                _ => 1,
            },
        }),
        _ => Err(ParseError::UnknownType(kind)),
    }
}

/// The value of the `digits` hex digits at `line[start..]` (at most 8); the caller has checked
/// the length. Branch-free over the digits: an invalid one (table value 0xFF) is caught once
/// at the end, and only then located.
#[inline]
fn hex_value(line: &[u8], start: usize, digits: usize) -> Result<u32, ParseError> {
    let digits = &line[start..start + digits];
    let mut value = 0u32;
    let mut invalid = 0u8;
    for &byte in digits {
        let digit = HEX_VALUE[usize::from(byte)];
        invalid |= digit;
        value = (value << 4) | u32::from(digit & 0x0F);
    }
    if invalid & 0xF0 != 0 {
        return Err(not_hex(digits, start));
    }
    Ok(value)
}

/// Decodes `out.len()` bytes, two hex digits each, from `line[start..]`; the caller has checked
/// the length.
#[inline]
fn hex_bytes(line: &[u8], start: usize, out: &mut [u8]) -> Result<(), ParseError> {
    let digits = &line[start..start + 2 * out.len()];
    let mut invalid = 0u8;
    for (byte, pair) in out.iter_mut().zip(digits.chunks_exact(2)) {
        let (high, low) = (HEX_VALUE[usize::from(pair[0])], HEX_VALUE[usize::from(pair[1])]);
        invalid |= high | low;
        *byte = (high << 4) | (low & 0x0F);
    }
    if invalid & 0xF0 != 0 {
        return Err(not_hex(digits, start));
    }
    Ok(())
}

/// The error for the first non-hex character of `digits`, which start at column `start`.
#[cold]
fn not_hex(digits: &[u8], start: usize) -> ParseError {
    let (i, &byte) = digits.iter().enumerate().find(|&(_, &b)| HEX_VALUE[usize::from(b)] == INVALID).unwrap_or((0, &0));
    ParseError::NotHex { column: (start + i) as u8, byte }
}

#[inline]
fn parse_frame(kind: u8, line: &[u8]) -> Result<Message, ParseError> {
    let extended = kind.is_ascii_uppercase();
    let remote = kind == b'r' || kind == b'R';
    let id_digits = if extended { 8 } else { 3 };
    let dlc_at = 1 + id_digits;
    let wrong_length = |expected: usize| ParseError::WrongLength {
        kind: char::from(kind),
        length: line.len() as u8,
        expected: expected as u8,
    };
    if line.len() <= dlc_at {
        return Err(wrong_length(dlc_at + 1));
    }
    let id = hex_value(line, 1, id_digits)?;
    let dlc_char = line[dlc_at];
    if !(b'0'..=b'8').contains(&dlc_char) {
        return Err(ParseError::BadDlc(dlc_char));
    }
    let dlc = usize::from(dlc_char - b'0');
    let data_at = dlc_at + 1;
    // A remote frame's dlc is the length it requests: no data follows.
    let body_end = data_at + if remote { 0 } else { 2 * dlc };
    let timestamp = match line.len().checked_sub(body_end) {
        Some(0) => None,
        Some(4) => {
            let ms = hex_value(line, body_end, 4)? as u16;
            Some(Timestamp::new(ms).ok_or(ParseError::TimestampOutOfRange(ms))?)
        }
        _ => return Err(wrong_length(body_end)),
    };
    let id: Id = if extended {
        ExtendedId::new(id).ok_or(ParseError::IdOutOfRange { id, bits: 29 })?.into()
    } else {
        u16::try_from(id).ok().and_then(StandardId::new).ok_or(ParseError::IdOutOfRange { id, bits: 11 })?.into()
    };
    let frame = if remote {
        CanFrame::new_remote(id, dlc)
    } else {
        let mut data = [0u8; 8];
        hex_bytes(line, data_at, &mut data[..dlc])?;
        CanFrame::new(id, &data[..dlc])
    };
    // Both constructors accept any dlc up to 8, checked above.
    let frame = frame.ok_or(ParseError::BadDlc(dlc_char))?;
    Ok(Message::Frame { frame, timestamp })
}

fn parse_bus_state(line: &[u8]) -> Result<Message, ParseError> {
    let state_char = char::from(line[1]);
    let bad = ParseError::BadBusState { state: state_char };
    let state = match line[1] {
        b'a' => BusState::ErrorActive,
        b'w' => BusState::ErrorWarning,
        b'p' => BusState::ErrorPassive,
        b'b' => BusState::BusOff,
        _ => return Err(bad),
    };
    let decimal = |digits: &[u8]| {
        digits.iter().try_fold(0u16, |acc, &d| d.is_ascii_digit().then(|| acc * 10 + u16::from(d - b'0')))
    };
    let rx_errors = decimal(&line[2..5]).ok_or(bad)?;
    let tx_errors = decimal(&line[5..8]).ok_or(bad)?;
    Ok(Message::BusState { state, rx_errors, tx_errors })
}

/// How [`SlcanBus::open_with`] sets up the adapter.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlcanSettings {
    /// The CAN bit rate.
    pub bitrate: Bitrate,
    /// The longest wait for each reply while opening: a silent adapter is an error after it.
    pub reply_timeout: Duration,
    /// `Some(on)` sends `Z1`/`Z0` before opening; `None` leaves the adapter's setting (the
    /// decoder reads frames with and without timestamps).
    pub timestamps: Option<bool>,
    /// The status flags that, all set in an `F` reply, mean bus-off. Lawicel's flags have no
    /// bus-off bit; the default, error passive together with bus errors, is the nearest they
    /// come (a controller that keeps failing while passive is on its way off, or alone on the
    /// bus). [`StatusFlags::EMPTY`] disables it; bus-state lines (`sb…`) count whatever this is.
    pub bus_off_flags: StatusFlags,
    /// The adapter's name in errors (its port, `/dev/ttyACM0`).
    pub adapter: String,
}

impl SlcanSettings {
    /// `bitrate`, a 500 ms reply timeout, timestamps left as they are, bus-off on error passive
    /// with bus errors, and the adapter called "SLCAN adapter".
    pub fn new(bitrate: Bitrate) -> Self {
        Self {
            bitrate,
            reply_timeout: Duration::from_millis(500),
            timestamps: None,
            bus_off_flags: StatusFlags::ERROR_PASSIVE.union(StatusFlags::BUS_ERROR),
            adapter: "SLCAN adapter".to_owned(),
        }
    }

    /// The same, naming the adapter `adapter` in errors.
    pub fn named(mut self, adapter: impl Into<String>) -> Self {
        self.adapter = adapter.into();
        self
    }
}

/// Why an SLCAN adapter could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SlcanError {
    /// No reply to a command within the reply timeout.
    #[error(
        "{adapter} did not answer `{command}` within {waited:?}: is it an SLCAN adapter, powered, at the right serial baud rate?"
    )]
    NoReply {
        /// The adapter's name.
        adapter: String,
        /// The command.
        command: &'static str,
        /// How long we waited.
        waited: Duration,
    },
    /// The adapter answered BEL.
    #[error("{adapter} refused `{command}` (BEL)")]
    Refused {
        /// The adapter's name.
        adapter: String,
        /// The command.
        command: &'static str,
    },
    /// The stream failed.
    #[error("{adapter}: I/O error during `{command}`: {source}")]
    Io {
        /// The adapter's name.
        adapter: String,
        /// The command.
        command: &'static str,
        /// The stream's error.
        #[source]
        source: io::Error,
    },
}

impl exo_hal::Error for SlcanError {
    fn kind(&self) -> exo_hal::ErrorKind {
        use exo_hal::ErrorKind;
        match self {
            Self::NoReply { .. } => ErrorKind::Timeout,
            Self::Refused { .. } => ErrorKind::Protocol,
            Self::Io { source, .. } if is_disconnection(source.kind()) => ErrorKind::Disconnected,
            Self::Io { .. } => ErrorKind::Other,
        }
    }
}

fn is_disconnection(kind: io::ErrorKind) -> bool {
    matches!(
        kind,
        io::ErrorKind::BrokenPipe
            | io::ErrorKind::NotConnected
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::UnexpectedEof
            | io::ErrorKind::NotFound
    )
}

/// A write's error: a write that timed out left the frame (or part of it) unsent, as a full
/// queue does.
fn can_error(error: &io::Error) -> CanError {
    match error.kind() {
        kind if is_disconnection(kind) => CanError::Disconnected,
        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock => CanError::TxFull,
        kind => CanError::Io(kind),
    }
}

/// A read's error.
fn read_error(error: &io::Error) -> CanError {
    match error.kind() {
        kind if is_disconnection(kind) => CanError::Disconnected,
        kind => CanError::Io(kind),
    }
}

/// What an [`SlcanBus`] has done and seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlcanStats {
    /// Frames written to the adapter.
    pub frames_sent: u64,
    /// Frames received.
    pub frames_received: u64,
    /// Transmit acknowledgements (`z`, `Z`, or `\r` after opening).
    pub tx_acks: u64,
    /// BEL replies after opening (a frame or command refused).
    pub refused: u64,
    /// Status replies and bus-state lines.
    pub status_reports: u64,
    /// Times the adapter reported bus-off.
    pub bus_off_events: u64,
    /// What the decoder dropped.
    pub decoder: DecoderStats,
}

/// Bytes taken from the stream per read.
const RX_CHUNK: usize = 256;

/// Reads per [`SlcanBus::try_recv`] call at most, so that a stream of acknowledgements or noise
/// cannot hold the caller.
const MAX_READS_PER_RECV: usize = 4;

/// A CAN bus through an SLCAN adapter on a [`ByteStream`] (a [`crate::SerialPort`], or a
/// pseudo-terminal or [`crate::MemoryPipe`] to an emulator).
///
/// `try_recv` reads what the stream holds into a 256-byte buffer and decodes it lazily: frames
/// are returned one per call, acknowledgements and status replies are counted, a BEL is
/// [`CanError::Protocol`], a bus-off report is [`CanError::BusOff`] (and `send` refuses frames
/// until the adapter reports otherwise or [`SlcanBus::reopen`] succeeds), a closed stream is
/// [`CanError::Disconnected`].
#[derive(Debug)]
pub struct SlcanBus<S: ByteStream> {
    stream: S,
    settings: SlcanSettings,
    decoder: Decoder,
    rx: [u8; RX_CHUNK],
    rx_pos: usize,
    rx_len: usize,
    bus_off: bool,
    status: Option<StatusFlags>,
    bus_state: Option<BusState>,
    last_timestamp: Option<Timestamp>,
    stats: SlcanStats,
}

impl<S: ByteStream> SlcanBus<S> {
    /// Sets up the adapter on `stream` at `bitrate` with the defaults of
    /// [`SlcanSettings::new`], and opens the channel.
    pub fn open(stream: S, bitrate: Bitrate) -> Result<Self, SlcanError> {
        Self::open_with(stream, SlcanSettings::new(bitrate))
    }

    /// Sets up the adapter on `stream` with `settings` (`C`, `S<n>`, `Z<n>` if asked, `O`,
    /// each reply awaited) and opens the channel.
    pub fn open_with(stream: S, settings: SlcanSettings) -> Result<Self, SlcanError> {
        let mut bus = Self {
            stream,
            settings,
            decoder: Decoder::new(),
            rx: [0; RX_CHUNK],
            rx_pos: 0,
            rx_len: 0,
            bus_off: false,
            status: None,
            bus_state: None,
            last_timestamp: None,
            stats: SlcanStats::default(),
        };
        bus.reopen()?;
        Ok(bus)
    }

    /// Closes and opens the channel again with the same settings: how a Lawicel adapter leaves
    /// bus-off. Clears the bus-off state on success.
    pub fn reopen(&mut self) -> Result<(), SlcanError> {
        self.discard_input(Command::Close)?;
        // `C` on a closed channel is refused: either answer will do.
        self.command(Command::Close, true)?;
        self.command(Command::SetBitrate(self.settings.bitrate), false)?;
        if let Some(on) = self.settings.timestamps {
            self.command(Command::Timestamps(on), false)?;
        }
        self.command(Command::Open, false)?;
        self.bus_off = false;
        Ok(())
    }

    /// Closes the channel (`C`), without waiting for the reply, and gives the stream back.
    pub fn close(mut self) -> (S, io::Result<()>) {
        let result = self.stream.write_all(Command::Close.bytes());
        (self.stream, result)
    }

    /// Closes the channel (`C`) without waiting for the reply and keeps the stream (the
    /// shutdown path of an owner that cannot give the bus up by value).
    pub fn close_channel(&mut self) -> io::Result<()> {
        self.stream.write_all(Command::Close.bytes())
    }

    /// Asks for the status flags (`F`) without waiting: the reply is read by `try_recv`, which
    /// updates [`SlcanBus::status`] and reports bus-off.
    pub fn request_status(&mut self) -> Result<(), CanError> {
        self.stream.write_all(Command::ReadStatus.bytes()).map_err(|e| can_error(&e))
    }

    /// The last status flags the adapter reported.
    pub fn status(&self) -> Option<StatusFlags> {
        self.status
    }

    /// The last bus state the adapter reported (adapters with bus-state lines only).
    pub fn bus_state(&self) -> Option<BusState> {
        self.bus_state
    }

    /// Whether the adapter last reported bus-off.
    pub fn is_bus_off(&self) -> bool {
        self.bus_off
    }

    /// The adapter's receive timestamp of the frame `try_recv` last returned (`None` when
    /// timestamps are off).
    pub fn last_timestamp(&self) -> Option<Timestamp> {
        self.last_timestamp
    }

    /// The settings it was opened with.
    pub fn settings(&self) -> &SlcanSettings {
        &self.settings
    }

    /// Counters of frames, replies and dropped lines.
    pub fn stats(&self) -> SlcanStats {
        SlcanStats { decoder: self.decoder.stats(), ..self.stats }
    }

    /// The stream, to inspect it.
    pub fn stream(&self) -> &S {
        &self.stream
    }

    /// Drops what the adapter sent before now (frames of an open channel, a partial line).
    fn discard_input(&mut self, during: Command) -> Result<(), SlcanError> {
        self.rx_pos = 0;
        self.rx_len = 0;
        self.decoder.reset();
        // Bounded: an adapter streaming faster than we read cannot hold us here.
        for _ in 0..64 {
            match self.stream.read_available(&mut self.rx) {
                Ok(0) => break,
                Ok(_) => {}
                Err(source) => return Err(self.io_error(during, source)),
            }
        }
        Ok(())
    }

    fn io_error(&self, command: Command, source: io::Error) -> SlcanError {
        SlcanError::Io { adapter: self.settings.adapter.clone(), command: command.name(), source }
    }

    /// Sends `command` and waits for `\r` (or BEL, an error unless `refusal_ok`), skipping the
    /// frames and acknowledgements that come before it.
    fn command(&mut self, command: Command, refusal_ok: bool) -> Result<(), SlcanError> {
        self.stream.write_all(command.bytes()).map_err(|e| self.io_error(command, e))?;
        let started = Instant::now();
        loop {
            while self.rx_pos < self.rx_len {
                let (used, message) = self.decoder.next_message(&self.rx[self.rx_pos..self.rx_len]);
                self.rx_pos += used;
                match message {
                    Some(Ok(Message::Ok)) => return Ok(()),
                    Some(Ok(Message::Refused)) if refusal_ok => return Ok(()),
                    Some(Ok(Message::Refused)) => {
                        return Err(SlcanError::Refused {
                            adapter: self.settings.adapter.clone(),
                            command: command.name(),
                        });
                    }
                    _ => {}
                }
            }
            let waited = started.elapsed();
            if waited >= self.settings.reply_timeout {
                return Err(SlcanError::NoReply {
                    adapter: self.settings.adapter.clone(),
                    command: command.name(),
                    waited,
                });
            }
            let n = self.stream.read_available(&mut self.rx).map_err(|e| self.io_error(command, e))?;
            self.rx_pos = 0;
            self.rx_len = n;
            if n == 0 {
                // Start-up only: a USB adapter answers within a millisecond or two.
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }

    /// Applies a message that is not a frame; `Err` for those the caller must hear of.
    fn handle(&mut self, message: Message) -> Result<(), CanError> {
        match message {
            Message::Frame { .. } => {}
            Message::Ok | Message::TxAck { .. } => self.stats.tx_acks += 1,
            Message::Refused => {
                self.stats.refused += 1;
                return Err(CanError::Protocol("the SLCAN adapter refused a frame or command (BEL)"));
            }
            Message::Status(flags) => {
                self.stats.status_reports += 1;
                self.status = Some(flags);
                let mask = self.settings.bus_off_flags;
                return self.set_bus_off(!mask.is_empty() && flags.contains(mask));
            }
            Message::BusState { state, .. } => {
                self.stats.status_reports += 1;
                self.bus_state = Some(state);
                return self.set_bus_off(state == BusState::BusOff);
            }
        }
        Ok(())
    }

    fn set_bus_off(&mut self, bus_off: bool) -> Result<(), CanError> {
        if bus_off && !self.bus_off {
            self.stats.bus_off_events += 1;
        }
        self.bus_off = bus_off;
        if bus_off { Err(CanError::BusOff) } else { Ok(()) }
    }
}

impl<S: ByteStream> CanBus for SlcanBus<S> {
    /// Encodes `frame` and writes it; [`CanError::BusOff`] while the adapter reports bus-off.
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        if self.bus_off {
            return Err(CanError::BusOff);
        }
        let mut line = [0u8; FRAME_LINE_MAX];
        let n = encode_frame(frame, None, &mut line);
        self.stream.write_all(&line[..n]).map_err(|e| can_error(&e))?;
        self.stats.frames_sent += 1;
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        let mut reads = 0;
        loop {
            while self.rx_pos < self.rx_len {
                let (used, message) = self.decoder.next_message(&self.rx[self.rx_pos..self.rx_len]);
                self.rx_pos += used;
                match message {
                    Some(Ok(Message::Frame { frame, timestamp })) => {
                        self.stats.frames_received += 1;
                        self.last_timestamp = timestamp;
                        // Frames arrive: the controller is on the bus again.
                        self.bus_off = false;
                        return Ok(Some(frame));
                    }
                    Some(Ok(message)) => self.handle(message)?,
                    // Counted by the decoder; the next line resynchronises.
                    Some(Err(_)) | None => {}
                }
            }
            if reads == MAX_READS_PER_RECV {
                break;
            }
            reads += 1;
            let n = self.stream.read_available(&mut self.rx).map_err(|e| read_error(&e))?;
            self.rx_pos = 0;
            self.rx_len = n;
            if n == 0 {
                break;
            }
        }
        if self.bus_off { Err(CanError::BusOff) } else { Ok(None) }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn line(frame: &CanFrame, ts: Option<Timestamp>) -> Vec<u8> {
        let mut out = [0u8; FRAME_LINE_MAX];
        let n = encode_frame(frame, ts, &mut out);
        out[..n].to_vec()
    }

    #[test]
    fn commands_are_the_lawicel_lines() {
        assert_eq!(Command::SetBitrate(Bitrate::K10).bytes(), b"S0\r");
        assert_eq!(Command::SetBitrate(Bitrate::M1).bytes(), b"S8\r");
        assert_eq!(Command::Timestamps(true).bytes(), b"Z1\r");
        for (i, rate) in Bitrate::ALL.into_iter().enumerate() {
            assert_eq!(rate.code(), b'0' + i as u8);
            assert_eq!(Bitrate::from_bits_per_second(rate.bits_per_second()), Some(rate));
            assert_eq!(Command::SetBitrate(rate).name().as_bytes()[1], rate.code());
        }
        assert_eq!(Bitrate::from_bits_per_second(333_000), None);
    }

    #[test]
    fn frames_encode_upper_case_with_their_cr() {
        let f = CanFrame::standard(0x7E3, &[0x11, 0x22, 0xab]).unwrap();
        assert_eq!(line(&f, None), b"t7E331122AB\r");
        let r = CanFrame::new_remote(ExtendedId::new(0x1ABC_DEF0).unwrap(), 8).unwrap();
        assert_eq!(line(&r, Some(Timestamp::new(0xEA5F).unwrap())), b"R1ABCDEF08EA5F\r");
        let longest = CanFrame::extended(0x1FFF_FFFF, &[0xff; 8]).unwrap();
        assert_eq!(line(&longest, Timestamp::new(1)).len(), FRAME_LINE_MAX);
    }

    #[test]
    fn replies_parse() {
        assert_eq!(parse_line(b""), Ok(Message::Ok));
        assert_eq!(parse_line(b"z"), Ok(Message::TxAck { extended: false }));
        assert_eq!(parse_line(b"Z"), Ok(Message::TxAck { extended: true }));
        assert_eq!(parse_line(b"F0a"), Ok(Message::Status(StatusFlags::from_bits(0x0A))));
        assert_eq!(
            parse_line(b"sb256255"),
            Ok(Message::BusState { state: BusState::BusOff, rx_errors: 256, tx_errors: 255 })
        );
        assert!(matches!(parse_line(b"sx000000"), Err(ParseError::BadBusState { .. })));
        assert!(matches!(parse_line(b"F1"), Err(ParseError::WrongLength { .. })));
        assert_eq!(parse_line(b"V1013"), Err(ParseError::UnknownType(b'V')));
    }
}
