//! The state service: one [`TickRecord`] per tick, zero-copy, with the [`LiveSettings`] header.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;

use crate::{IpcError, IpcNode, service_name};
use exo_record::TickRecord;

/// Monitors (and other subscribers) one device's state service supports at once.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Samples a subscriber's queue holds before the oldest is overwritten (safe overflow).
pub const SUBSCRIBER_BUFFER: usize = 16;

/// The settings commands change that the [`TickRecord`] does not carry, published as the
/// header of every state sample so a monitor (and a test) sees a command take effect.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("exo::ipc::LiveSettings/v1")]
pub struct LiveSettings {
    /// The suppression factor w_r in use (eq 29).
    pub w_r: f64,
    /// The fraction of the constant assistance law (used while that law is active).
    pub constant_fraction: f64,
    /// Commands accepted since start-up.
    pub commands_accepted: u64,
    /// Commands refused since start-up.
    pub commands_refused: u64,
}

type StateService = ipc::Service;

/// The publishing end of the state service. Not for the real-time thread: iceoryx2 0.10
/// allocates one `Rc` per loaned sample and sets up new subscribers' connections inside
/// `publish`; the controller publishes through [`ControllerIpc`](super::ControllerIpc),
/// whose relay thread owns this.
#[derive(Debug)]
pub struct StatePublisher {
    publisher: Publisher<StateService, TickRecord, LiveSettings>,
}

impl StatePublisher {
    /// Creates (or opens) the device's state service and a publisher on it. At most one
    /// publisher per device: a second controller for the same device is refused here.
    pub fn create(node: &IpcNode) -> Result<Self, IpcError> {
        let name = node.names().state();
        let err = |what, reason: String| IpcError::Service { service: name.clone(), what, reason };
        let service = node
            .node()
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<TickRecord>()
            .user_header::<LiveSettings>()
            .enable_safe_overflow(true)
            .history_size(0)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(1)
            .open_or_create()
            .map_err(|e| err("open or create", e.to_string()))?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| err("publisher creation (is another controller running for this device?)", e.to_string()))?;
        Ok(Self { publisher })
    }

    /// Publishes one tick: loans a sample from the pre-allocated shared-memory segment, writes
    /// `record` and `settings` into it in place and delivers it. Returns the number of
    /// subscribers reached. Never blocks (safe overflow: a full subscriber queue loses its
    /// oldest sample).
    pub fn publish(&self, record: &TickRecord, settings: &LiveSettings) -> Result<usize, IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(IpcError::Loan)?;
        *sample.user_header_mut() = *settings;
        sample.write_payload(*record).send().map_err(IpcError::Send)
    }
}

/// One received state sample, copied out of shared memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSample {
    /// The command-settable settings in effect at this tick.
    pub settings: LiveSettings,
    /// The tick's signals.
    pub record: TickRecord,
}

/// A host's end: receives the controller's samples.
#[derive(Debug)]
pub struct StateSubscriber {
    subscriber: Subscriber<StateService, TickRecord, LiveSettings>,
    service: String,
}

impl StateSubscriber {
    /// Subscribes to the device's state service if it exists (`None`: no controller has
    /// created it). Never creates the service, so a monitor cannot leave one behind.
    pub fn open(node: &IpcNode) -> Result<Option<Self>, IpcError> {
        let name = node.names().state();
        let opened = node
            .node()
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<TickRecord>()
            .user_header::<LiveSettings>()
            .open();
        let service = match opened {
            Ok(s) => s,
            Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
            Err(e) => return Err(IpcError::Service { service: name, what: "open", reason: e.to_string() }),
        };
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::Service { service: name.clone(), what: "subscriber creation", reason: e.to_string() })?;
        Ok(Some(Self { subscriber, service: name }))
    }

    /// Opens the state service, retrying until `timeout` while it does not exist yet.
    pub fn open_within(node: &IpcNode, timeout: Duration) -> Result<Self, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(s) = Self::open(node)? {
                return Ok(s);
            }
            if start.elapsed() >= timeout {
                return Err(IpcError::NoController { service: node.names().state() });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The oldest unread sample, if any.
    pub fn receive(&self) -> Result<Option<StateSample>, IpcError> {
        let sample = self.subscriber.receive().map_err(IpcError::Receive)?;
        Ok(sample.map(|s| StateSample { settings: *s.user_header(), record: *s.payload() }))
    }

    /// The newest sample, discarding older unread ones, and how many were read.
    pub fn latest(&self) -> Result<(Option<StateSample>, usize), IpcError> {
        let mut newest = None;
        let mut count = 0;
        while let Some(s) = self.receive()? {
            newest = Some(s);
            count += 1;
        }
        Ok((newest, count))
    }

    /// Waits up to `timeout` for the next sample.
    pub fn next_within(&self, timeout: Duration) -> Result<Option<StateSample>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.receive()? {
                return Ok(Some(s));
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
