//! Named ports bound by configuration to a carrier.
//!
//! For: code above the transport that wants to say "read frames from `/lookaround/rgbd:i`" without knowing
//! whether the bytes come over LCM (UDP multicast, seen by `lcm-spy`) or iceoryx2 shared memory (large
//! frames between processes on one host). A [`Binding`] from the configuration picks the carrier;
//! [`InputPort`] and [`OutputPort`] are the same for both. Not for: message layout (see `lcm_types`) or
//! the wire protocol (see `lookaround_lcm`).
//!
//! On both carriers a message travels as its LCM encoding (fingerprint first), so a port can be moved
//! from one carrier to the other by configuration alone and a wrong type on a port is caught by the
//! fingerprint check, counted in [`PortStats::decode_errors`].
//!
//! Thread-safety: a port is owned by one thread at a time (`Send`, not `Sync`).

mod lcm;
mod name;
mod shm;

use std::marker::PhantomData;
use std::sync::Arc;
use std::time::Duration;

use lcm_types::{DecodeError, EncodeError, Message};
use lookaround_lcm::Lcm;
use serde::Deserialize;

pub use name::{Direction, PortName, PortNameError};

/// What can go wrong creating or using a port.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error(transparent)]
    Name(#[from] PortNameError),
    #[error("port {port} is an {actual:?} port but was opened as {wanted:?}")]
    Direction {
        port: PortName,
        actual: Direction,
        wanted: Direction,
    },
    #[error("{carrier} carrier for {target}: {message}")]
    Carrier {
        carrier: &'static str,
        target: String,
        message: String,
    },
    #[error("message of {len} bytes on {target} exceeds max_message_bytes = {max}")]
    TooLarge { target: String, len: usize, max: usize },
    #[error("port {port}: message not sent: {source}")]
    Encode { port: PortName, source: EncodeError },
    #[error("port {port} is bound to LCM but no LCM instance was given to Ports")]
    NoLcm { port: PortName },
    /// The source has ended (a replayed log reached its end) and nothing more will arrive.
    #[error("{target}: the source has ended")]
    Ended { target: String },
}

/// How one port is carried. In TOML: `carrier = "lcm"` with `channel`, or `carrier = "iceoryx2"` with
/// `service` and its bounds.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(tag = "carrier", rename_all = "lowercase")]
pub enum Binding {
    Lcm(LcmBinding),
    Iceoryx2(ShmBinding),
}

/// An LCM channel on the process's LCM URL (`[lcm] url`, else `LCM_DEFAULT_URL`, else LCM's default).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LcmBinding {
    /// LCM channel name, at most 63 bytes (LCM's limit).
    pub channel: String,
    /// Messages an input port queues before dropping the oldest (each drop is counted by the LCM instance).
    #[serde(default = "LcmBinding::default_queue_depth")]
    pub queue_depth: usize,
}

impl LcmBinding {
    fn default_queue_depth() -> usize {
        8
    }
    /// A binding with the default queue depth.
    pub fn new(channel: impl Into<String>) -> Self {
        Self {
            channel: channel.into(),
            queue_depth: Self::default_queue_depth(),
        }
    }
}

/// An iceoryx2 publish/subscribe service in shared memory (`/dev/shm`).
///
/// Shared memory used by one service is about `max_message_bytes × (max_readers × queue_depth + 2)`:
/// a 640×480 RGB-D frame (1.55 MB) with 2 readers and depth 2 needs about 9.3 MB, so `/dev/shm` must
/// hold at least that per frame service (Docker's default of 64 MB is enough for a handful).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShmBinding {
    /// iceoryx2 service name, e.g. `lookaround/rgbd`.
    pub service: String,
    /// Largest message the writer may send, in bytes; the data segment is allocated for this once.
    #[serde(default = "ShmBinding::default_max_message_bytes")]
    pub max_message_bytes: usize,
    /// Unread messages kept per reader; the oldest is overwritten when a reader falls behind.
    #[serde(default = "ShmBinding::default_queue_depth")]
    pub queue_depth: usize,
    /// Most readers that may attach to the service.
    #[serde(default = "ShmBinding::default_max_readers")]
    pub max_readers: usize,
}

impl ShmBinding {
    fn default_max_message_bytes() -> usize {
        // 640×480 rgb8 + z16 and headers, with room to spare.
        2 * 1024 * 1024
    }
    fn default_queue_depth() -> usize {
        2
    }
    fn default_max_readers() -> usize {
        4
    }
    /// A binding with the default bounds.
    pub fn new(service: impl Into<String>) -> Self {
        Self {
            service: service.into(),
            max_message_bytes: Self::default_max_message_bytes(),
            queue_depth: Self::default_queue_depth(),
            max_readers: Self::default_max_readers(),
        }
    }
}

/// A carrier's writing end: moves one encoded message.
pub trait ByteSender: Send + std::fmt::Debug {
    fn send(&mut self, bytes: &[u8]) -> Result<(), PortError>;
}

/// A carrier's reading end.
pub trait ByteReceiver: Send + std::fmt::Debug {
    /// Waits up to `timeout` for one message and lends its bytes to `f`; `Ok(false)` if none came.
    fn recv_with(&mut self, timeout: Duration, f: &mut dyn FnMut(&[u8])) -> Result<bool, PortError>;

    /// Messages the carrier refused before queueing them because they were not of the port's type.
    fn rejected(&self) -> u64 {
        0
    }
}

/// What a port has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PortStats {
    /// Messages sent or received and decoded.
    pub messages: u64,
    /// Received messages that did not decode as the port's type (wrong fingerprint, truncated...), those
    /// the carrier refused before queueing for a wrong fingerprint included.
    pub decode_errors: u64,
}

/// The writing end of a port carrying messages of type `T`.
#[derive(Debug)]
pub struct OutputPort<T> {
    name: PortName,
    carrier: Box<dyn ByteSender>,
    scratch: Vec<u8>,
    stats: PortStats,
    _type: PhantomData<fn(&T)>,
}

impl<T: Message> OutputPort<T> {
    /// Wraps a carrier's writing end. Most code gets ports from [`Ports::output`].
    pub fn new(name: PortName, carrier: Box<dyn ByteSender>) -> Result<Self, PortError> {
        expect_direction(&name, Direction::Output)?;
        Ok(Self {
            name,
            carrier,
            scratch: Vec::new(),
            stats: PortStats::default(),
            _type: PhantomData,
        })
    }

    /// Checks, encodes and sends one message; a message whose length fields disagree with its arrays is
    /// an error, never a corrupt packet.
    pub fn send(&mut self, message: &T) -> Result<(), PortError> {
        message.validate().map_err(|source| PortError::Encode {
            port: self.name.clone(),
            source,
        })?;
        self.scratch.clear();
        message.encode(&mut self.scratch);
        self.carrier.send(&self.scratch)?;
        self.stats.messages += 1;
        Ok(())
    }

    pub fn name(&self) -> &PortName {
        &self.name
    }

    pub fn stats(&self) -> PortStats {
        self.stats
    }
}

/// The reading end of a port carrying messages of type `T`.
#[derive(Debug)]
pub struct InputPort<T> {
    name: PortName,
    carrier: Box<dyn ByteReceiver>,
    stats: PortStats,
    last_error: Option<DecodeError>,
    _type: PhantomData<fn() -> T>,
}

impl<T: Message> InputPort<T> {
    /// Wraps a carrier's reading end. Most code gets ports from [`Ports::input`].
    pub fn new(name: PortName, carrier: Box<dyn ByteReceiver>) -> Result<Self, PortError> {
        expect_direction(&name, Direction::Input)?;
        Ok(Self {
            name,
            carrier,
            stats: PortStats::default(),
            last_error: None,
            _type: PhantomData,
        })
    }

    /// Waits up to `timeout` for the next message that decodes as `T`. Messages that do not decode are
    /// counted in [`PortStats::decode_errors`] (the last error is kept) and skipped; `Ok(None)` when the
    /// time is up.
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<T>, PortError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let mut decoded = None;
            let got = self.carrier.recv_with(
                deadline.saturating_duration_since(std::time::Instant::now()),
                &mut |bytes| {
                    decoded = Some(T::decode(bytes));
                },
            )?;
            match decoded {
                Some(Ok(message)) => {
                    self.stats.messages += 1;
                    return Ok(Some(message));
                }
                Some(Err(e)) => {
                    self.stats.decode_errors += 1;
                    self.last_error = Some(e);
                }
                None => {}
            }
            if !got || std::time::Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    pub fn name(&self) -> &PortName {
        &self.name
    }

    pub fn stats(&self) -> PortStats {
        PortStats {
            decode_errors: self.stats.decode_errors + self.carrier.rejected(),
            ..self.stats
        }
    }

    /// The most recent decode error, for the status report.
    pub fn last_error(&self) -> Option<&DecodeError> {
        self.last_error.as_ref()
    }
}

fn expect_direction(name: &PortName, wanted: Direction) -> Result<(), PortError> {
    let actual = name.direction();
    if actual == wanted {
        Ok(())
    } else {
        Err(PortError::Direction {
            port: name.clone(),
            actual,
            wanted,
        })
    }
}

/// Opens ports on their carriers. Holds what the carriers share within one process: the LCM instance
/// and the iceoryx2 node (created on first use).
#[derive(Debug, Default)]
pub struct Ports {
    lcm: Option<Arc<Lcm>>,
    shm: Option<shm::ShmNode>,
}

impl Ports {
    /// Ports without LCM: only iceoryx2 bindings can be opened.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ports whose LCM bindings use `lcm`.
    pub fn with_lcm(lcm: Arc<Lcm>) -> Self {
        Self {
            lcm: Some(lcm),
            shm: None,
        }
    }

    /// The LCM instance LCM bindings use, if any (for its counters: queue and reassembly drops).
    pub fn lcm_instance(&self) -> Option<&Arc<Lcm>> {
        self.lcm.as_ref()
    }

    fn lcm(&self, port: &PortName) -> Result<&Arc<Lcm>, PortError> {
        self.lcm
            .as_ref()
            .ok_or_else(|| PortError::NoLcm { port: port.clone() })
    }

    fn shm(&mut self) -> Result<&shm::ShmNode, PortError> {
        if self.shm.is_none() {
            self.shm = Some(shm::ShmNode::new()?);
        }
        self.shm.as_ref().ok_or_else(|| unreachable_carrier("iceoryx2"))
    }

    /// Opens the writing end of `name` on its binding.
    pub fn output<T: Message>(&mut self, name: &str, binding: &Binding) -> Result<OutputPort<T>, PortError> {
        let name = PortName::parse(name)?;
        expect_direction(&name, Direction::Output)?;
        let carrier: Box<dyn ByteSender> = match binding {
            Binding::Iceoryx2(b) => Box::new(self.shm()?.sender(b)?),
            Binding::Lcm(b) => Box::new(lcm::LcmSender::new(Arc::clone(self.lcm(&name)?), b)),
        };
        OutputPort::new(name, carrier)
    }

    /// Opens the reading end of `name` on its binding.
    pub fn input<T: Message>(&mut self, name: &str, binding: &Binding) -> Result<InputPort<T>, PortError> {
        let name = PortName::parse(name)?;
        expect_direction(&name, Direction::Input)?;
        let carrier: Box<dyn ByteReceiver> = match binding {
            Binding::Iceoryx2(b) => Box::new(self.shm()?.receiver(b)?),
            Binding::Lcm(b) => Box::new(lcm::LcmReceiver::new(
                self.lcm(&name)?,
                b,
                b.queue_depth,
                T::FINGERPRINT,
            )?),
        };
        InputPort::new(name, carrier)
    }
}

fn unreachable_carrier(carrier: &'static str) -> PortError {
    PortError::Carrier {
        carrier,
        target: String::new(),
        message: "carrier failed to initialise".into(),
    }
}
