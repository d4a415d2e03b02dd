//! The command service: a controller-side [`CommandServer`] polled once per tick and a
//! host-side [`CommandClient`] that sends one command and waits for its reply.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::{BackpressureStrategy, ipc};
use iceoryx2::service::builder::request_response::RequestResponseOpenError;

use crate::command::{Command, CommandLimits, CommandReply, CommandRequest, Reply};
use crate::{IpcError, IpcNode, service_name};

/// Hosts that may hold the command service open at once.
pub const MAX_CLIENTS: usize = 8;
/// Commands one host may have awaiting a reply at once.
pub const MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 2;
/// Most commands [`CommandServer::poll`] handles in one call, so a flood of commands cannot
/// stretch a tick; the rest wait for the next tick.
pub const MAX_COMMANDS_PER_POLL: usize = MAX_CLIENTS * MAX_ACTIVE_REQUESTS_PER_CLIENT;

type CommandService = ipc::Service;
/// A received command awaiting its reply (the relay holds these across ticks).
pub(crate) type PendingCommand = iceoryx2::active_request::ActiveRequest<CommandService, CommandRequest, (), CommandReply, ()>;

/// Counters of a [`CommandServer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CommandStats {
    /// Commands the handler accepted.
    pub accepted: u64,
    /// Commands refused, by the value checks or by the handler.
    pub refused: u64,
    /// Replies that could not be delivered (the host went away meanwhile).
    pub replies_lost: u64,
}

/// The serving end of the command service. Not for the real-time thread: iceoryx2 0.10
/// allocates per received request and sets up new clients' connections inside `receive`; the
/// controller serves through [`ControllerIpc`](super::ControllerIpc), whose relay thread
/// owns this.
#[derive(Debug)]
pub struct CommandServer {
    server: Server<CommandService, CommandRequest, (), CommandReply, ()>,
    limits: CommandLimits,
    stats: CommandStats,
}

impl CommandServer {
    /// Creates (or opens) the device's command service and its only server; commands are
    /// checked against `limits` before the handler sees them.
    pub fn create(node: &IpcNode, limits: CommandLimits) -> Result<Self, IpcError> {
        let name = node.names().commands();
        let err = |what, reason: String| IpcError::Service { service: name.clone(), what, reason };
        let service = node
            .node()
            .service_builder(&service_name(&name)?)
            .request_response::<CommandRequest, CommandReply>()
            // A command whose sender gave up waiting is dropped, not applied behind its back.
            .enable_fire_and_forget_requests(false)
            // Neither side ever blocks on a full queue.
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            .max_active_requests_per_client(MAX_ACTIVE_REQUESTS_PER_CLIENT)
            .max_response_buffer_size(1)
            .max_loaned_requests(1)
            .max_clients(MAX_CLIENTS)
            .max_servers(1)
            .open_or_create()
            .map_err(|e| err("open or create", e.to_string()))?;
        let server = service
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| err("server creation (is another controller running for this device?)", e.to_string()))?;
        Ok(Self { server, limits, stats: CommandStats::default() })
    }

    /// The limits commands are checked against.
    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    /// The counters since creation.
    pub fn stats(&self) -> CommandStats {
        self.stats
    }

    /// The next command that arrived, if any, for the caller to reply to later.
    pub(crate) fn receive(&self) -> Result<Option<PendingCommand>, IpcError> {
        self.server.receive().map_err(IpcError::Receive)
    }

    /// Handles the commands that arrived since the last call, without blocking: each is
    /// checked against the limits (a bad value is refused without reaching `handler`), then
    /// given to `handler`, which applies it or refuses it for a state reason (and then must
    /// change nothing); every command gets the resulting reply. At most
    /// [`MAX_COMMANDS_PER_POLL`] are handled. Returns how many were.
    ///
    /// Call it between ticks. The handler must accept [`Command::EmergencyStop`] in any state.
    pub fn poll(&mut self, mut handler: impl FnMut(Command) -> Reply) -> Result<usize, IpcError> {
        let mut handled = 0;
        while handled < MAX_COMMANDS_PER_POLL {
            let Some(request) = self.server.receive().map_err(IpcError::Receive)? else {
                break;
            };
            let reply = match request.payload().validate(&self.limits) {
                Ok(command) => handler(command),
                Err(refusal) => Reply::Refused(refusal),
            };
            match reply {
                Reply::Accepted => self.stats.accepted += 1,
                Reply::Refused(_) => self.stats.refused += 1,
            }
            if request.send_copy(CommandReply::from(reply)).is_err() {
                self.stats.replies_lost += 1;
            }
            handled += 1;
        }
        Ok(handled)
    }
}

/// A host's end of the command service.
#[derive(Debug)]
pub struct CommandClient {
    client: Client<CommandService, CommandRequest, (), CommandReply, ()>,
    service: String,
}

impl CommandClient {
    /// Opens the device's command service if it exists (`None`: no controller created it).
    pub fn open(node: &IpcNode) -> Result<Option<Self>, IpcError> {
        let name = node.names().commands();
        let opened = node
            .node()
            .service_builder(&service_name(&name)?)
            .request_response::<CommandRequest, CommandReply>()
            .open();
        let service = match opened {
            Ok(s) => s,
            Err(RequestResponseOpenError::DoesNotExist) => return Ok(None),
            Err(e) => return Err(IpcError::Service { service: name, what: "open", reason: e.to_string() }),
        };
        let client = service
            .client_builder()
            .create()
            .map_err(|e| IpcError::Service { service: name.clone(), what: "client creation", reason: e.to_string() })?;
        Ok(Some(Self { client, service: name }))
    }

    /// Opens the command service, retrying until `timeout` while it does not exist yet.
    pub fn open_within(node: &IpcNode, timeout: Duration) -> Result<Self, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(c) = Self::open(node)? {
                return Ok(c);
            }
            if start.elapsed() >= timeout {
                return Err(IpcError::NoController { service: node.names().commands() });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Sends `request` and waits up to `timeout` for the controller's reply.
    /// [`IpcError::NoController`] when no controller serves the device,
    /// [`IpcError::NoReply`] when it does not answer in time (the command is then dropped
    /// unapplied if the controller had not read it yet).
    pub fn send(&self, request: CommandRequest, timeout: Duration) -> Result<Reply, IpcError> {
        let pending = self.client.send_copy(request).map_err(IpcError::Request)?;
        if pending.number_of_server_connections() == 0 {
            return Err(IpcError::NoController { service: self.service.clone() });
        }
        let start = Instant::now();
        loop {
            if let Some(response) = pending.receive().map_err(IpcError::Receive)? {
                return response.payload().decode();
            }
            // The server dropped the request without answering (it went away): a last look
            // for a reply that raced with the check, then give up.
            if !pending.is_connected() {
                if let Some(response) = pending.receive().map_err(IpcError::Receive)? {
                    return response.payload().decode();
                }
                return Err(IpcError::NoController { service: self.service.clone() });
            }
            if start.elapsed() >= timeout {
                return Err(IpcError::NoReply { service: self.service.clone(), timeout });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
