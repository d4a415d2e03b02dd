//! ATI Net F/T six-axis force/torque sensors over RDT (Raw Data Transfer), as the iT-Shoe's
//! [`WrenchSensor`]s (eq 2 of the MFAC paper, `mfac-knee-exoskeleton.md`: one sensor at the
//! front and one at the rear of each shoe).
//!
//! Protocol: ATI's "Net F/T Installation and Operation Manual" (9620-05-NET FT), section "RDT
//! Interface"; the status bits as ATI's manual lists them in "System Status Code" (and as the
//! netft/netft-cpp SDK decodes them, `test/test_status.cpp`). UDP, port [`RDT_PORT`] 49152 on
//! the sensor, every field big-endian (network order):
//!
//! ```text
//! request, 8 bytes:  u16 header 0x1234 | u16 command | u32 sample count (0 = endless)
//!                    commands: 0 stop, 2 start real-time, 3 start buffered, 4 start multi-unit,
//!                              0x41 reset threshold latch, 0x42 set software bias
//! record, 36 bytes:  u32 rdt_sequence | u32 ft_sequence | u32 status | i32 Fx Fy Fz Tx Ty Tz
//! ```
//!
//! A datagram carries one record in real-time mode, several in buffered mode: any positive
//! multiple of 36 bytes decodes. Forces are `counts / counts_per_force` in the sensor's force
//! unit (`cfgcpf` and the unit of the active calibration in the sensor's `netftapi2.xml`;
//! 1 000 000 counts per N and N m is a common setting, not a universal one), converted to SI by
//! [`NetFtScale`].
//!
//! The codec ([`RdtRequest`], [`RdtRecord`], [`RdtStatus`], [`SequenceTracker`]) needs no
//! socket: it is fuzzable, and its encoders serve emulators. [`NetFt`] owns a non-blocking
//! [`UdpSocket`] connected to the sensor: `read_wrench` takes what has arrived (at most
//! [`MAX_DATAGRAMS_PER_POLL`] datagrams) and returns the latest record, stamped with its arrival
//! on the injected clock.
//!
//! Nothing is hidden: the RDT sequence tracks loss (`lost`, `gaps`), duplicates and reordering
//! (dropped, counted) and a sensor restart; malformed datagrams are counted; a status with the
//! error bit (bit 31) is an error ([`NetFtError::Status`], kind `OutOfRange` for a saturated
//! transducer, `Other` otherwise), except `0x8001_0000` (only the user's threshold monitor has
//! latched), which is counted as a warning and the reading returned. No record yet, or one older
//! than `timeout`, is an error of kind `Timeout`.

use core::fmt;
use core::time::Duration;
use std::io;
use std::net::{SocketAddr, UdpSocket};

use exo_core::kinematics::Wrench;
use exo_hal::{Clock, ErrorType, Stamped, WrenchSensor};

/// The sensor's RDT port.
pub const RDT_PORT: u16 = 49152;
/// The first field of every request.
pub const RDT_HEADER: u16 = 0x1234;
/// Bytes of a request.
pub const REQUEST_LEN: usize = 8;
/// Bytes of a record.
pub const RECORD_LEN: usize = 36;
/// The largest datagram read (an Ethernet payload; 41 records): longer ones are malformed.
pub const MAX_DATAGRAM: usize = 1472;
/// Datagrams taken per poll at most (100 ms of a 1 kHz stream at a 10 ms tick needs 10).
pub const MAX_DATAGRAMS_PER_POLL: usize = 256;

/// An RDT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RdtCommand {
    /// 0x0000: stop streaming.
    Stop,
    /// 0x0002: start high-speed real-time streaming (one record per datagram).
    StartRealTime,
    /// 0x0003: start high-speed buffered streaming (several records per datagram).
    StartBuffered,
    /// 0x0004: start multi-unit streaming.
    StartMultiUnit,
    /// 0x0041: reset the threshold latch.
    ResetThresholdLatch,
    /// 0x0042: set the software bias (the present load reads zero from now on).
    SetSoftwareBias,
}

impl RdtCommand {
    /// The command's code.
    pub const fn code(self) -> u16 {
        match self {
            Self::Stop => 0x0000,
            Self::StartRealTime => 0x0002,
            Self::StartBuffered => 0x0003,
            Self::StartMultiUnit => 0x0004,
            Self::ResetThresholdLatch => 0x0041,
            Self::SetSoftwareBias => 0x0042,
        }
    }

    /// The command of a code.
    pub const fn from_code(code: u16) -> Option<Self> {
        Some(match code {
            0x0000 => Self::Stop,
            0x0002 => Self::StartRealTime,
            0x0003 => Self::StartBuffered,
            0x0004 => Self::StartMultiUnit,
            0x0041 => Self::ResetThresholdLatch,
            0x0042 => Self::SetSoftwareBias,
            _ => return None,
        })
    }
}

/// Why RDT bytes do not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RdtDecodeError {
    /// The wrong number of bytes: `expected` says what would do.
    Length {
        /// Bytes received.
        len: usize,
        /// What was expected.
        expected: &'static str,
    },
    /// A request whose header is not 0x1234.
    Header(u16),
    /// A request with an unknown command code.
    Command(u16),
}

impl fmt::Display for RdtDecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Length { len, expected } => write!(f, "RDT: {len} bytes, expected {expected}"),
            Self::Header(h) => write!(f, "RDT request header {h:#06x}, expected 0x1234"),
            Self::Command(c) => write!(f, "RDT request with unknown command {c:#06x}"),
        }
    }
}

impl std::error::Error for RdtDecodeError {}

/// A request to the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RdtRequest {
    /// What to do.
    pub command: RdtCommand,
    /// Records to send (0: until stopped).
    pub sample_count: u32,
}

impl RdtRequest {
    /// Start endless real-time streaming.
    pub const START: Self = Self {
        command: RdtCommand::StartRealTime,
        sample_count: 0,
    };
    /// Stop streaming.
    pub const STOP: Self = Self {
        command: RdtCommand::Stop,
        sample_count: 0,
    };

    /// The request's 8 bytes.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut b = [0u8; REQUEST_LEN];
        b[0..2].copy_from_slice(&RDT_HEADER.to_be_bytes());
        b[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        b[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        b
    }

    /// Decodes a request (what a sensor or an emulator does).
    pub fn decode(bytes: &[u8]) -> Result<Self, RdtDecodeError> {
        let b: &[u8; REQUEST_LEN] = bytes.try_into().map_err(|_| RdtDecodeError::Length {
            len: bytes.len(),
            expected: "8",
        })?;
        let header = u16::from_be_bytes([b[0], b[1]]);
        if header != RDT_HEADER {
            return Err(RdtDecodeError::Header(header));
        }
        let code = u16::from_be_bytes([b[2], b[3]]);
        let command = RdtCommand::from_code(code).ok_or(RdtDecodeError::Command(code))?;
        Ok(Self {
            command,
            sample_count: u32::from_be_bytes([b[4], b[5], b[6], b[7]]),
        })
    }
}

/// One RDT record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RdtRecord {
    /// Datagram sequence: +1 per record sent in this stream (loss, duplicates, order).
    pub rdt_sequence: u32,
    /// The sensor's internal measurement sequence (advances at its internal rate).
    pub ft_sequence: u32,
    /// The system status code ([`RdtStatus`]).
    pub status: u32,
    /// Fx, Fy, Fz, Tx, Ty, Tz in counts.
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// The record's 36 bytes (the encoder of emulators).
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut b = [0u8; RECORD_LEN];
        b[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        b[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        b[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            b[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        b
    }

    /// Decodes exactly one record.
    #[inline]
    pub fn decode(bytes: &[u8]) -> Result<Self, RdtDecodeError> {
        let b: &[u8; RECORD_LEN] = bytes.try_into().map_err(|_| RdtDecodeError::Length {
            len: bytes.len(),
            expected: "36",
        })?;
        let word = |i: usize| [b[i], b[i + 1], b[i + 2], b[i + 3]];
        let mut counts = [0i32; 6];
        for (k, c) in counts.iter_mut().enumerate() {
            *c = i32::from_be_bytes(word(12 + 4 * k));
        }
        Ok(Self {
            rdt_sequence: u32::from_be_bytes(word(0)),
            ft_sequence: u32::from_be_bytes(word(4)),
            status: u32::from_be_bytes(word(8)),
            counts,
        })
    }

    /// The records of a datagram (a positive multiple of 36 bytes), in order.
    pub fn records(datagram: &[u8]) -> Result<impl Iterator<Item = Self> + '_, RdtDecodeError> {
        if datagram.is_empty() || !datagram.len().is_multiple_of(RECORD_LEN) {
            return Err(RdtDecodeError::Length {
                len: datagram.len(),
                expected: "a positive multiple of 36",
            });
        }
        Ok(datagram
            .chunks_exact(RECORD_LEN)
            .filter_map(|c| Self::decode(c).ok()))
    }
}

/// How bad a status is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StatusSeverity {
    /// 0: healthy.
    Ok,
    /// `0x8001_0000`: only the user-configured threshold monitor has latched.
    Warning,
    /// Anything else: the reading is not to be trusted.
    Error,
}

/// The system status code of a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RdtStatus(pub u32);

impl RdtStatus {
    /// Bit 31: error summary (set with any error).
    pub const ERROR: u32 = 1 << 31;
    /// Bit 17: transducer saturation or A/D error.
    pub const SATURATION: u32 = 1 << 17;
    /// Bit 16: the threshold monitor condition has latched.
    pub const MONITOR_CONDITION: u32 = 1 << 16;

    /// The severity: healthy, monitor warning, or error.
    pub const fn severity(self) -> StatusSeverity {
        match self.0 {
            0 => StatusSeverity::Ok,
            s if s == Self::ERROR | Self::MONITOR_CONDITION => StatusSeverity::Warning,
            _ => StatusSeverity::Error,
        }
    }

    /// Whether the transducer saturated (or its A/D failed).
    pub const fn is_saturated(self) -> bool {
        self.0 & Self::SATURATION != 0
    }

    /// The status for people: `ok`, `warning: threshold monitor latched`, `error`, or
    /// `error: saturated`.
    pub const fn summary(self) -> &'static str {
        match self.severity() {
            StatusSeverity::Ok => "ok",
            StatusSeverity::Warning => "warning: threshold monitor latched",
            StatusSeverity::Error if self.is_saturated() => "error: saturated",
            StatusSeverity::Error => "error",
        }
    }
}

/// What a record's RDT sequence says about the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SequenceEvent {
    /// The first record, or the next one after `lost` missing ones: accept.
    Next {
        /// Records missing before this one.
        lost: u32,
    },
    /// The same sequence again: drop.
    Duplicate,
    /// An older record arriving late: drop.
    Reordered,
    /// A jump no loss explains (the sensor restarted its stream): accept, start over.
    Restart,
}

/// Follows the RDT sequence of one stream (wrapping `u32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SequenceTracker {
    last: Option<u32>,
}

impl SequenceTracker {
    /// Records older than this many sequences are a restart, not a late arrival.
    pub const REORDER_WINDOW: u32 = 64;
    /// A forward jump longer than this (two and a half minutes at 7 kHz) is a restart.
    pub const MAX_GAP: u32 = 1 << 20;

    /// Forgets the stream (after a new start request).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The last accepted sequence.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// Classifies `sequence` and, unless it is dropped, takes it as the last.
    pub fn observe(&mut self, sequence: u32) -> SequenceEvent {
        let Some(last) = self.last else {
            self.last = Some(sequence);
            return SequenceEvent::Next { lost: 0 };
        };
        let ahead = sequence.wrapping_sub(last);
        let behind = last.wrapping_sub(sequence);
        let event = if ahead == 0 {
            return SequenceEvent::Duplicate;
        } else if ahead <= Self::MAX_GAP {
            SequenceEvent::Next { lost: ahead - 1 }
        } else if behind <= Self::REORDER_WINDOW {
            return SequenceEvent::Reordered;
        } else {
            SequenceEvent::Restart
        };
        self.last = Some(sequence);
        event
    }
}

/// Counts to SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtScale {
    /// Counts per force unit (`cfgcpf`). Default 1e6.
    pub counts_per_force: f64,
    /// Counts per torque unit (`cfgcpt`). Default 1e6.
    pub counts_per_torque: f64,
    /// N per force unit (1 for N, 4.448222 for lbf). Default 1.
    pub force_unit: f64,
    /// N m per torque unit (1 for N m, 0.1129848 for lbf in). Default 1.
    pub torque_unit: f64,
}

impl Default for NetFtScale {
    fn default() -> Self {
        Self {
            counts_per_force: 1e6,
            counts_per_torque: 1e6,
            force_unit: 1.0,
            torque_unit: 1.0,
        }
    }
}

impl NetFtScale {
    /// `[f; tau]` in N and N m.
    #[inline]
    pub fn wrench(&self, record: &RdtRecord) -> Wrench {
        let f = self.force_unit / self.counts_per_force;
        let t = self.torque_unit / self.counts_per_torque;
        let c = record.counts.map(f64::from);
        Wrench::new(c[0] * f, c[1] * f, c[2] * f, c[3] * t, c[4] * t, c[5] * t)
    }

    /// The counts of a wrench (rounded; the encoder of emulators).
    pub fn counts(&self, wrench: &Wrench) -> [i32; 6] {
        let f = self.counts_per_force / self.force_unit;
        let t = self.counts_per_torque / self.torque_unit;
        core::array::from_fn(|i| (wrench[i] * if i < 3 { f } else { t }).round() as i32)
    }

    fn validate(&self) -> Result<(), NetFtError> {
        let fields = [
            ("scale.counts_per_force", self.counts_per_force),
            ("scale.counts_per_torque", self.counts_per_torque),
            ("scale.force_unit", self.force_unit),
            ("scale.torque_unit", self.torque_unit),
        ];
        for (field, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(NetFtError::InvalidSetting {
                    field,
                    value,
                    expected: "finite and > 0",
                });
            }
        }
        Ok(())
    }
}

/// Where the sensor is and how to read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtConfig {
    /// The sensor's RDT address (ATI's factory default `192.168.1.1:49152`).
    pub sensor: SocketAddr,
    /// The local address to bind. Default `0.0.0.0:0` (any interface, any port).
    pub local: SocketAddr,
    /// Counts to SI.
    pub scale: NetFtScale,
    /// A record older than this is stale. Default 20 ms (the runtime's default staleness).
    pub timeout: Duration,
}

impl NetFtConfig {
    /// The defaults for a sensor at `sensor`.
    pub fn new(sensor: SocketAddr) -> Self {
        Self {
            sensor,
            local: SocketAddr::from(([0, 0, 0, 0], 0)),
            scale: NetFtScale::default(),
            timeout: Duration::from_millis(20),
        }
    }
}

/// What can go wrong with a Net F/T. `Copy`: no allocation on the error path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NetFtError {
    /// A socket operation failed (`ConnectionRefused`: nothing listens at the sensor's port).
    #[error("Net F/T socket: {kind:?}")]
    Io {
        /// The OS error's kind.
        kind: io::ErrorKind,
    },
    /// No record has arrived since the stream started.
    #[error("no record from the Net F/T yet")]
    NoData,
    /// The latest record is older than the timeout.
    #[error("the latest Net F/T record is {age:?} old (limit {limit:?})")]
    Stale {
        /// Its age.
        age: Duration,
        /// The configured timeout.
        limit: Duration,
    },
    /// The latest record's status has the error bit.
    #[error("Net F/T status {status:#010x}")]
    Status {
        /// The status code.
        status: u32,
    },
    /// A bad configuration field.
    #[error("Net F/T setting {field} must be {expected}, got {value}")]
    InvalidSetting {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
}

impl From<io::Error> for NetFtError {
    fn from(e: io::Error) -> Self {
        Self::Io { kind: e.kind() }
    }
}

impl exo_hal::Error for NetFtError {
    fn kind(&self) -> exo_hal::ErrorKind {
        use exo_hal::ErrorKind;
        match self {
            Self::Io {
                kind: io::ErrorKind::ConnectionRefused | io::ErrorKind::NotConnected,
            } => ErrorKind::Disconnected,
            Self::Io { .. } => ErrorKind::Other,
            Self::NoData | Self::Stale { .. } => ErrorKind::Timeout,
            Self::Status { status } if RdtStatus(*status).is_saturated() => ErrorKind::OutOfRange,
            Self::Status { .. } | Self::InvalidSetting { .. } => ErrorKind::Other,
        }
    }
}

/// Counters of the stream (loss and status are reported here, not hidden).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NetFtStats {
    /// Datagrams received.
    pub datagrams: u64,
    /// Records accepted.
    pub records: u64,
    /// Records missing (the sum of the sequence gaps).
    pub lost: u64,
    /// Gaps (one or more records missing).
    pub gaps: u64,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Late records dropped.
    pub reordered: u64,
    /// Stream restarts seen in the sequence.
    pub restarts: u64,
    /// Datagrams that are not a positive multiple of 36 bytes (or too long).
    pub malformed: u64,
    /// Accepted records whose status is an error.
    pub status_errors: u64,
    /// Accepted records whose status is the monitor warning.
    pub status_warnings: u64,
    /// Accepted records repeating the previous measurement (same `ft_sequence`).
    pub ft_repeats: u64,
}

/// One Net F/T over RDT: see the [module documentation](self).
#[derive(Debug)]
pub struct NetFt<C: Clock> {
    socket: UdpSocket,
    clock: C,
    config: NetFtConfig,
    tracker: SequenceTracker,
    stats: NetFtStats,
    latest: Option<Stamped<RdtRecord>>,
    buf: [u8; MAX_DATAGRAM + 1],
    /// Whether the last request sent was a start (dropping the driver then stops the stream).
    streaming: bool,
}

impl<C: Clock> NetFt<C> {
    /// Binds a non-blocking UDP socket, connects it to the sensor and starts endless
    /// real-time streaming.
    pub fn connect(config: NetFtConfig, clock: C) -> Result<Self, NetFtError> {
        config.scale.validate()?;
        if config.timeout.is_zero() {
            return Err(NetFtError::InvalidSetting {
                field: "timeout",
                value: 0.0,
                expected: "> 0 s",
            });
        }
        let socket = UdpSocket::bind(config.local)?;
        socket.connect(config.sensor)?;
        socket.set_nonblocking(true)?;
        let mut sensor = Self {
            socket,
            clock,
            config,
            tracker: SequenceTracker::default(),
            stats: NetFtStats::default(),
            latest: None,
            buf: [0; MAX_DATAGRAM + 1],
            streaming: false,
        };
        sensor.start()?;
        Ok(sensor)
    }

    /// The configuration.
    pub fn config(&self) -> &NetFtConfig {
        &self.config
    }

    /// Stream counters.
    pub fn stats(&self) -> &NetFtStats {
        &self.stats
    }

    /// The latest accepted record, stamped with its arrival.
    pub fn latest_record(&self) -> Option<&Stamped<RdtRecord>> {
        self.latest.as_ref()
    }

    /// The local address of the socket.
    pub fn local_addr(&self) -> Result<SocketAddr, NetFtError> {
        Ok(self.socket.local_addr()?)
    }

    /// Sends a request.
    pub fn send(&mut self, request: RdtRequest) -> Result<(), NetFtError> {
        self.socket.send(&request.encode())?;
        Ok(())
    }

    /// (Re)starts endless real-time streaming; the sequence starts over.
    pub fn start(&mut self) -> Result<(), NetFtError> {
        self.tracker.reset();
        self.send(RdtRequest::START)?;
        self.streaming = true;
        Ok(())
    }

    /// Stops streaming.
    pub fn stop(&mut self) -> Result<(), NetFtError> {
        self.send(RdtRequest::STOP)?;
        self.streaming = false;
        Ok(())
    }

    /// Sets the sensor's software bias: the present load reads zero from now on (the tare).
    pub fn bias(&mut self) -> Result<(), NetFtError> {
        self.send(RdtRequest {
            command: RdtCommand::SetSoftwareBias,
            sample_count: 0,
        })
    }

    /// Takes the datagrams that have arrived (at most [`MAX_DATAGRAMS_PER_POLL`]); returns the
    /// records accepted.
    pub fn poll(&mut self) -> Result<usize, NetFtError> {
        let mut accepted = 0;
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let n = match self.socket.recv(&mut self.buf) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.into()),
            };
            self.stats.datagrams += 1;
            let now = self.clock.now();
            let records = match RdtRecord::records(&self.buf[..n.min(MAX_DATAGRAM + 1)]) {
                Ok(records) if n <= MAX_DATAGRAM => records,
                _ => {
                    self.stats.malformed += 1;
                    continue;
                }
            };
            for record in records {
                let event = self.tracker.observe(record.rdt_sequence);
                let stats = &mut self.stats;
                match event {
                    SequenceEvent::Duplicate => {
                        stats.duplicates += 1;
                        continue;
                    }
                    SequenceEvent::Reordered => {
                        stats.reordered += 1;
                        continue;
                    }
                    SequenceEvent::Restart => stats.restarts += 1,
                    SequenceEvent::Next { lost } if lost > 0 => {
                        stats.gaps += 1;
                        stats.lost += u64::from(lost);
                    }
                    SequenceEvent::Next { .. } => {}
                }
                match RdtStatus(record.status).severity() {
                    StatusSeverity::Ok => {}
                    StatusSeverity::Warning => stats.status_warnings += 1,
                    StatusSeverity::Error => stats.status_errors += 1,
                }
                if self
                    .latest
                    .is_some_and(|l| l.value.ft_sequence == record.ft_sequence)
                {
                    stats.ft_repeats += 1;
                }
                stats.records += 1;
                self.latest = Some(Stamped::new(now, record));
                accepted += 1;
            }
        }
        Ok(accepted)
    }
}

impl<C: Clock> ErrorType for NetFt<C> {
    type Error = NetFtError;
}

impl<C: Clock> WrenchSensor for NetFt<C> {
    /// Polls, then the latest record as a wrench: an error when none has come, when it is older
    /// than the timeout, or when its status has the error bit.
    fn read_wrench(&mut self) -> Result<Stamped<Wrench>, NetFtError> {
        self.poll()?;
        let latest = self.latest.ok_or(NetFtError::NoData)?;
        let age = self.clock.now().saturating_sub(latest.timestamp);
        if age > self.config.timeout {
            return Err(NetFtError::Stale {
                age,
                limit: self.config.timeout,
            });
        }
        if RdtStatus(latest.value.status).severity() == StatusSeverity::Error {
            return Err(NetFtError::Status {
                status: latest.value.status,
            });
        }
        Ok(latest.map(|r| self.config.scale.wrench(&r)))
    }
}

impl<C: Clock> Drop for NetFt<C> {
    /// Stops the stream (best effort) unless it was stopped already, so the sensor does not
    /// keep sending to a closed port.
    fn drop(&mut self) {
        if self.streaming {
            let _ = self.stop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sequence_tracker_counts_gaps_and_drops_old_records() {
        let mut t = SequenceTracker::default();
        assert_eq!(t.observe(u32::MAX - 1), SequenceEvent::Next { lost: 0 });
        assert_eq!(t.observe(u32::MAX), SequenceEvent::Next { lost: 0 });
        assert_eq!(
            t.observe(2),
            SequenceEvent::Next { lost: 2 },
            "0 and 1 lost across the wrap"
        );
        assert_eq!(t.observe(2), SequenceEvent::Duplicate);
        assert_eq!(t.observe(u32::MAX), SequenceEvent::Reordered);
        assert_eq!(t.last(), Some(2));
        assert_eq!(
            t.observe(2 + SequenceTracker::MAX_GAP + 1),
            SequenceEvent::Restart
        );
        assert_eq!(
            t.observe(1),
            SequenceEvent::Restart,
            "far behind: the sensor restarted"
        );
    }

    #[test]
    fn status_severity() {
        assert_eq!(RdtStatus(0).severity(), StatusSeverity::Ok);
        assert_eq!(RdtStatus(0x8001_0000).severity(), StatusSeverity::Warning);
        assert_eq!(RdtStatus(0x8002_0000).severity(), StatusSeverity::Error);
        assert_eq!(RdtStatus(0x0001_0000).severity(), StatusSeverity::Error);
        assert!(RdtStatus(0x8002_0000).is_saturated());
    }

    #[test]
    fn requests_round_trip_and_reject_bad_headers() {
        let r = RdtRequest::START;
        assert_eq!(r.encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
        assert_eq!(RdtRequest::decode(&r.encode()), Ok(r));
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x35, 0, 2, 0, 0, 0, 0]),
            Err(RdtDecodeError::Header(0x1235))
        );
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x34, 0, 9, 0, 0, 0, 0]),
            Err(RdtDecodeError::Command(9))
        );
        assert!(matches!(
            RdtRequest::decode(&[0; 7]),
            Err(RdtDecodeError::Length { len: 7, .. })
        ));
    }
}
