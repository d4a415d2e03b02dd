//! Serial ports as [`ByteStream`]s: a UART, a USB CDC-ACM or USB-serial adapter, or one end of
//! a pseudo-terminal pair.
//!
//! [`SerialPort`] opens a device by path with a baud rate, 8 data bits, no parity, one stop bit
//! and no flow control (8N1, what the VN-100, the SLCAN adapters and the load-cell amplifiers
//! speak), through the `serialport` crate (built without libudev). Reads never wait: they take
//! what the driver already holds. Writes wait at most [`SerialSettings::write_timeout`] in all.
//!
//! A device that goes away (USB unplugged, the other end of a pseudo-terminal closed) reads and
//! writes [`io::ErrorKind::BrokenPipe`] or [`io::ErrorKind::NotConnected`], as the
//! [`ByteStream`] contract says, so a driver maps it to `Disconnected` without knowing the
//! transport. Errors name the port and what failed.
//!
//! [`available_ports`] lists the serial devices of this machine for `exo hw probe`.

use std::fmt;
use std::io::{self, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use serialport::SerialPort as _;

use crate::ByteStream;

/// How a serial port is opened. [`SerialSettings::new`] gives 8N1 at the baud rate, no flow
/// control, a 100 ms write timeout and exclusive access.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialSettings {
    /// Line speed in bit/s (the pseudo-terminals of the tests accept any).
    pub baud_rate: u32,
    /// The longest a [`ByteStream::write_all`] may wait for the device to take the bytes.
    pub write_timeout: Duration,
    /// Lock the device (TIOCEXCL and `flock`) so that a second program cannot open it.
    pub exclusive: bool,
}

impl SerialSettings {
    /// 8N1 at `baud_rate`, no flow control, a 100 ms write timeout, exclusive.
    pub fn new(baud_rate: u32) -> Self {
        Self { baud_rate, write_timeout: Duration::from_millis(100), exclusive: true }
    }

    fn validate(&self, port: &str) -> Result<(), SerialError> {
        if self.baud_rate == 0 {
            return Err(SerialError::InvalidSetting {
                port: port.to_owned(),
                field: "baud_rate",
                value: "0".to_owned(),
            });
        }
        if self.write_timeout.is_zero() || self.write_timeout > MAX_WRITE_TIMEOUT {
            return Err(SerialError::InvalidSetting {
                port: port.to_owned(),
                field: "write_timeout",
                value: format!("{:?} (must be in (0, {MAX_WRITE_TIMEOUT:?}])", self.write_timeout),
            });
        }
        Ok(())
    }
}

/// A command that cannot be written in 10 s is not going to be written: a longer write timeout
/// would only stall the caller.
const MAX_WRITE_TIMEOUT: Duration = Duration::from_secs(10);

/// Writes go out in chunks of at most this many bytes: the device file is in blocking mode (the
/// `serialport` crate clears `O_NONBLOCK`), and a tty reports itself writable while it has room
/// for a few bytes, so a small chunk after a positive poll is taken without blocking.
const WRITE_CHUNK: usize = 64;

/// Why a serial port could not be opened, configured or listed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SerialError {
    /// The device could not be opened or configured.
    #[error("cannot open serial port {port} at {baud_rate} baud (8N1, no flow control): {source}")]
    Open {
        /// The device path.
        port: String,
        /// The requested line speed.
        baud_rate: u32,
        /// What the operating system said.
        #[source]
        source: serialport::Error,
    },
    /// A setting is out of range.
    #[error("serial port {port}: invalid {field} {value}")]
    InvalidSetting {
        /// The device path.
        port: String,
        /// The setting.
        field: &'static str,
        /// Its value, and the allowed range.
        value: String,
    },
    /// A pseudo-terminal pair could not be made.
    #[error("cannot create a pseudo-terminal pair: {source}")]
    Pty {
        /// What the operating system said.
        #[source]
        source: serialport::Error,
    },
    /// The serial devices could not be listed.
    #[error("cannot list serial ports ({what}): {source}")]
    List {
        /// What was being read.
        what: String,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
}

impl exo_hal::Error for SerialError {
    fn kind(&self) -> exo_hal::ErrorKind {
        use exo_hal::ErrorKind;
        match self {
            Self::Open { source, .. } => match source.kind() {
                serialport::ErrorKind::NoDevice => ErrorKind::Disconnected,
                serialport::ErrorKind::Io(io::ErrorKind::NotFound) => ErrorKind::Disconnected,
                serialport::ErrorKind::InvalidInput => ErrorKind::OutOfRange,
                _ => ErrorKind::Other,
            },
            Self::InvalidSetting { .. } => ErrorKind::OutOfRange,
            Self::Pty { .. } | Self::List { .. } => ErrorKind::Other,
        }
    }
}

/// An open serial port: a non-blocking [`ByteStream`].
pub struct SerialPort {
    port: Box<dyn serialport::SerialPort>,
    name: String,
    write_timeout: Duration,
    /// A pseudo-terminal master is never hung up by the kernel (only its slave is), so its
    /// byte count stays at zero when the slave closes: only a read sees that. Real devices and
    /// slaves are told apart by the cheaper byte count alone.
    probe_reads: bool,
}

impl fmt::Debug for SerialPort {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SerialPort").field("name", &self.name).finish_non_exhaustive()
    }
}

impl SerialPort {
    /// Opens `path` (`/dev/ttyACM0`, `/dev/ttyUSB0`, a `/dev/pts/N` slave) at `baud_rate`, 8N1,
    /// no flow control, with the defaults of [`SerialSettings::new`].
    pub fn open(path: impl AsRef<Path>, baud_rate: u32) -> Result<Self, SerialError> {
        Self::open_with(path, &SerialSettings::new(baud_rate))
    }

    /// Opens `path` with `settings`.
    pub fn open_with(path: impl AsRef<Path>, settings: &SerialSettings) -> Result<Self, SerialError> {
        let name = path.as_ref().to_string_lossy().into_owned();
        settings.validate(&name)?;
        let open_error = |source| SerialError::Open { port: name.clone(), baud_rate: settings.baud_rate, source };
        let builder = serialport::new(name.as_str(), settings.baud_rate)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::ZERO);
        #[cfg(unix)]
        let port: Box<dyn serialport::SerialPort> = {
            let mut port = serialport::TTYPort::open(&builder).map_err(open_error)?;
            if !settings.exclusive {
                port.set_exclusive(false).map_err(open_error)?;
            }
            Box::new(port)
        };
        #[cfg(not(unix))]
        let port = builder.open().map_err(open_error)?;
        Ok(Self { port, name, write_timeout: settings.write_timeout, probe_reads: false })
    }

    /// A connected pseudo-terminal pair `(master, slave)`, both raw 8N1: what one writes the
    /// other reads, and closing either makes the other read as disconnected. For tests and
    /// device emulators; the slave's path ([`SerialPort::name`]) can also be opened with
    /// [`SerialPort::open`], as a real device would be. (An idle master's reads go through the
    /// serialport crate's zero-timeout read, which allocates its timeout error: fine for an
    /// emulator, not for the control loop, which reads real devices and slaves.)
    #[cfg(unix)]
    pub fn pty_pair() -> Result<(Self, Self), SerialError> {
        let (master, slave) = serialport::TTYPort::pair().map_err(|source| SerialError::Pty { source })?;
        let slave_name = slave.name().unwrap_or_else(|| "pseudo-terminal slave".to_owned());
        let write_timeout = SerialSettings::new(0).write_timeout;
        let mut master = Self {
            port: Box::new(master),
            name: format!("pseudo-terminal master of {slave_name}"),
            write_timeout,
            probe_reads: true,
        };
        let mut slave = Self { port: Box::new(slave), name: slave_name, write_timeout, probe_reads: false };
        for end in [&mut master, &mut slave] {
            end.port.set_timeout(Duration::ZERO).map_err(|source| SerialError::Pty { source })?;
        }
        Ok((master, slave))
    }

    /// Sets how long [`ByteStream::write_all`] may wait in all (a device emulator's output,
    /// like a real device's, should not wait at all for a host that is not reading: 1 ms).
    /// Clamped to (0, 1 s].
    pub fn set_write_timeout(&mut self, timeout: Duration) {
        self.write_timeout = timeout.clamp(Duration::from_micros(1), MAX_WRITE_TIMEOUT);
    }

    /// The device path (or a description of a pseudo-terminal master).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Discards what has been received and not read yet, and what is waiting to be sent: a
    /// clean start after opening a device that was already talking.
    pub fn clear(&mut self) -> io::Result<()> {
        self.port.clear(serialport::ClearBuffer::All).map_err(|e| self.device_error("clear the buffers", e))
    }

    /// A serialport error as an `io::Error` that names the port. EIO, ENXIO and ENODEV, which
    /// the serialport crate reports as `Unknown`, are what a vanished device gives.
    fn device_error(&self, what: &str, error: serialport::Error) -> io::Error {
        let (kind, gone) = match error.kind() {
            serialport::ErrorKind::Unknown => (io::ErrorKind::BrokenPipe, " (the device is gone)"),
            serialport::ErrorKind::NoDevice => (io::ErrorKind::NotConnected, " (the device is gone)"),
            serialport::ErrorKind::InvalidInput => (io::ErrorKind::InvalidInput, ""),
            serialport::ErrorKind::Io(kind) => (kind, ""),
        };
        io::Error::new(kind, format!("serial port {}: cannot {what}{gone}: {}", self.name, error.description))
    }

    fn io_error(&self, what: &str, error: &io::Error) -> io::Error {
        let kind = match error.kind() {
            // See `device_error`: serialport's `Unknown` becomes `Other`.
            io::ErrorKind::Other => io::ErrorKind::BrokenPipe,
            kind => kind,
        };
        io::Error::new(kind, format!("serial port {}: cannot {what}: {error}", self.name))
    }

    /// One read of at most `buf.len()` bytes that does not wait (the port's timeout is zero).
    fn read_now(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self.port.read(buf) {
            // The poll said readable, and the read found the end: the device hung up.
            Ok(0) => Err(io::Error::new(
                io::ErrorKind::NotConnected,
                format!("serial port {}: the device hung up (end of file)", self.name),
            )),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(self.io_error("read", &e)),
        }
    }
}

impl ByteStream for SerialPort {
    /// Asks the driver how many bytes it holds (FIONREAD), then reads at most that many, so the
    /// read never waits and an idle port costs one system call without allocating. A hung-up
    /// device fails the byte count with EIO: [`io::ErrorKind::BrokenPipe`].
    fn read_available(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let available = self.port.bytes_to_read().map_err(|e| self.device_error("count the received bytes", e))?;
        let available = usize::try_from(available).unwrap_or(usize::MAX);
        if available == 0 {
            return if self.probe_reads { self.read_now(buf) } else { Ok(0) };
        }
        let n = available.min(buf.len());
        self.read_now(&mut buf[..n])
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let deadline = Instant::now() + self.write_timeout;
        let mut rest = bytes;
        let result = loop {
            if rest.is_empty() {
                break Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    format!(
                        "serial port {}: {} of {} bytes not taken within {:?}",
                        self.name,
                        rest.len(),
                        bytes.len(),
                        self.write_timeout
                    ),
                ));
            }
            if let Err(e) = self.port.set_timeout(left) {
                break Err(self.device_error("set the write timeout", e));
            }
            let chunk = &rest[..rest.len().min(WRITE_CHUNK)];
            match self.port.write(chunk) {
                Ok(0) => {
                    break Err(io::Error::new(
                        io::ErrorKind::WriteZero,
                        format!("serial port {}: the device took no bytes", self.name),
                    ));
                }
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // The deadline has passed: the loop head reports it with the byte count.
                Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                Err(e) => break Err(self.io_error("write", &e)),
            }
        };
        // Reads must not wait: back to a zero timeout whatever happened.
        let restored =
            self.port.set_timeout(Duration::ZERO).map_err(|e| self.device_error("reset the read timeout", e));
        result.and(restored)
    }
}

/// What kind of device a serial port is, as far as the system says.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum PortKind {
    /// A USB device (CDC-ACM or a USB-serial bridge), with its descriptors.
    Usb {
        /// USB vendor id.
        vid: u16,
        /// USB product id.
        pid: u16,
        /// Serial number string, if the device has one.
        serial_number: Option<String>,
        /// Manufacturer string.
        manufacturer: Option<String>,
        /// Product string.
        product: Option<String>,
    },
    /// A PCI serial card.
    Pci,
    /// A Bluetooth RFCOMM port.
    Bluetooth,
    /// An on-board UART or a device the system says nothing more about.
    Unknown,
}

/// One serial device of this machine.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortInfo {
    /// The path to open (`/dev/ttyACM0`).
    pub path: String,
    /// What the system says the device is.
    pub kind: PortKind,
}

/// Device-name prefixes of serial ports under `/dev`: USB-serial bridges (FTDI, CP210x,
/// CH34x), USB CDC-ACM devices (most SLCAN adapters, the VN-100's USB cable), on-board UARTs
/// (8250 and the Raspberry Pi's PL011), and macOS's call-out devices.
const DEVICE_PREFIXES: [&str; 5] = ["ttyUSB", "ttyACM", "ttyS", "ttyAMA", "cu."];

/// Whether a `/dev` entry's name is one of the serial devices [`available_ports`] lists:
/// a known prefix followed by a device number or name.
pub fn is_serial_device_name(name: &str) -> bool {
    DEVICE_PREFIXES.iter().any(|prefix| {
        name.strip_prefix(prefix)
            .is_some_and(|rest| !rest.is_empty() && (prefix.ends_with('.') || rest.bytes().all(|b| b.is_ascii_digit())))
    })
}

/// The serial devices of this machine, sorted by path.
///
/// On Linux, the serialport crate without libudev scans `/sys/class/tty` and describes USB
/// devices, but skips devices whose bus it does not know (many on-board UARTs), and it panics
/// when `/sys/class/tty` does not exist (some containers). So it is asked only when that
/// directory exists, and its answer is completed by the `/dev` entries named like serial ports
/// ([`is_serial_device_name`]), which are listed as [`PortKind::Unknown`]. Note that
/// `/dev/ttyS0`..`ttyS31` exist on most PCs whether or not a UART is behind them: opening one
/// tells.
pub fn available_ports() -> Result<Vec<PortInfo>, SerialError> {
    let mut ports = Vec::new();
    if !cfg!(target_os = "linux") || Path::new("/sys/class/tty").is_dir() {
        let found = serialport::available_ports()
            .map_err(|e| SerialError::List { what: "the system's serial devices".to_owned(), source: e.into() })?;
        ports.extend(found.into_iter().map(|p| PortInfo { path: p.port_name, kind: port_kind(p.port_type) }));
    }
    if cfg!(unix) {
        let dev = Path::new("/dev");
        let entries =
            dev.read_dir().map_err(|source| SerialError::List { what: "the directory /dev".to_owned(), source })?;
        for entry in entries {
            let entry = entry.map_err(|source| SerialError::List { what: "the directory /dev".to_owned(), source })?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if !is_serial_device_name(name) {
                continue;
            }
            let path = dev.join(name).to_string_lossy().into_owned();
            if !ports.iter().any(|p| p.path == path) {
                ports.push(PortInfo { path, kind: PortKind::Unknown });
            }
        }
    }
    ports.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(ports)
}

fn port_kind(kind: serialport::SerialPortType) -> PortKind {
    match kind {
        serialport::SerialPortType::UsbPort(usb) => PortKind::Usb {
            vid: usb.vid,
            pid: usb.pid,
            serial_number: usb.serial_number,
            manufacturer: usb.manufacturer,
            product: usb.product,
        },
        serialport::SerialPortType::PciPort => PortKind::Pci,
        serialport::SerialPortType::BluetoothPort => PortKind::Bluetooth,
        serialport::SerialPortType::Unknown => PortKind::Unknown,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn serial_device_names_are_recognised() {
        for name in ["ttyUSB0", "ttyACM12", "ttyS3", "ttyAMA0", "cu.usbmodem1101"] {
            assert!(is_serial_device_name(name), "{name}");
        }
        for name in ["tty", "tty0", "ttyS", "ttyUSB", "ttyACMx", "ptmx", "console", "cu."] {
            assert!(!is_serial_device_name(name), "{name}");
        }
    }

    #[test]
    fn invalid_settings_are_refused_with_the_port_named() {
        let e = SerialPort::open("/dev/ttyUSB9", 0).unwrap_err();
        assert!(e.to_string().contains("/dev/ttyUSB9") && e.to_string().contains("baud_rate"), "{e}");
        let mut s = SerialSettings::new(115_200);
        s.write_timeout = Duration::ZERO;
        let e = SerialPort::open_with("/dev/ttyUSB9", &s).unwrap_err();
        assert!(e.to_string().contains("write_timeout"), "{e}");
    }

    #[test]
    fn a_missing_device_is_an_open_error_naming_it() {
        let e = SerialPort::open("/dev/ttyUSB-exo-missing", 115_200).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("/dev/ttyUSB-exo-missing") && text.contains("115200 baud"), "{text}");
        assert_eq!(exo_hal::Error::kind(&e), exo_hal::ErrorKind::Disconnected);
    }

    #[test]
    fn listing_ports_does_not_fail() {
        let ports = available_ports().unwrap();
        assert!(ports.windows(2).all(|w| w[0].path < w[1].path), "sorted, no duplicates");
    }
}
