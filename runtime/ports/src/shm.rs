//! The iceoryx2 carrier: publish/subscribe over shared memory between processes on one host.
//!
//! A port's bytes (an LCM-encoded message, fingerprint first) travel in one sample of an iceoryx2
//! `[u8]` publish/subscribe service; an event service of the same name wakes the reader, so a blocking
//! `recv` costs no polling. The publisher's data segment is allocated once, statically sized from
//! [`ShmBinding`], and never grows: a message larger than `max_message_bytes` is an error, not a
//! reallocation. When a reader falls behind, the oldest unread samples are overwritten (iceoryx2's safe
//! overflow), the behaviour a camera stream wants.
//!
//! Receiving is zero copy: the reader decodes straight out of shared memory. Sending copies the encoded
//! bytes once into the loaned sample.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::{ByteReceiver, ByteSender, PortError, ShmBinding};

type Ipc = ipc_threadsafe::Service;
type DataService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>;
type EventService = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

fn err(service: &str, what: &str, e: impl std::fmt::Display) -> PortError {
    PortError::Carrier {
        carrier: "iceoryx2",
        target: service.to_owned(),
        message: format!("{what}: {e}"),
    }
}

/// The one iceoryx2 node of this process. Ports created through the same [`crate::Ports`] share it.
#[derive(Debug)]
pub(crate) struct ShmNode {
    node: Node<Ipc>,
}

impl ShmNode {
    pub(crate) fn new() -> Result<Self, PortError> {
        // iceoryx2 warns on stderr that it runs without a config file, which is how we run it; its log
        // level can still be raised with IOX2_LOG_LEVEL.
        set_log_level_from_env_or(LogLevel::Error);
        let node = NodeBuilder::new()
            // The daemon owns SIGINT/SIGTERM; iceoryx2 must not install handlers of its own.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| err("<node>", "cannot create iceoryx2 node", e))?;
        Ok(Self { node })
    }

    fn services(&self, binding: &ShmBinding) -> Result<(DataService, EventService), PortError> {
        let name = ServiceName::new(&binding.service)
            .map_err(|e| err(&binding.service, "bad iceoryx2 service name", e))?;
        let data = self
            .node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .subscriber_max_buffer_size(binding.queue_depth)
            .history_size(0)
            .max_publishers(1)
            .max_subscribers(binding.max_readers)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| {
                err(
                    &binding.service,
                    "cannot open or create publish/subscribe service",
                    e,
                )
            })?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .open_or_create()
            .map_err(|e| err(&binding.service, "cannot open or create event service", e))?;
        Ok((data, event))
    }

    pub(crate) fn sender(&self, binding: &ShmBinding) -> Result<ShmSender, PortError> {
        let (data, event) = self.services(binding)?;
        let publisher = data
            .publisher_builder()
            .initial_max_slice_len(binding.max_message_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(|e| err(&binding.service, "cannot create publisher", e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| err(&binding.service, "cannot create notifier", e))?;
        Ok(ShmSender {
            service: binding.service.clone(),
            max_bytes: binding.max_message_bytes,
            publisher,
            notifier,
        })
    }

    pub(crate) fn receiver(&self, binding: &ShmBinding) -> Result<ShmReceiver, PortError> {
        let (data, event) = self.services(binding)?;
        let subscriber = data
            .subscriber_builder()
            .buffer_size(binding.queue_depth)
            .create()
            .map_err(|e| err(&binding.service, "cannot create subscriber", e))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| err(&binding.service, "cannot create listener", e))?;
        Ok(ShmReceiver {
            service: binding.service.clone(),
            subscriber,
            listener,
        })
    }
}

pub(crate) struct ShmSender {
    service: String,
    max_bytes: usize,
    publisher: Publisher<Ipc, [u8], ()>,
    notifier: Notifier<Ipc>,
}

impl std::fmt::Debug for ShmSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmSender")
            .field("service", &self.service)
            .finish_non_exhaustive()
    }
}

impl ByteSender for ShmSender {
    fn send(&mut self, bytes: &[u8]) -> Result<(), PortError> {
        if bytes.len() > self.max_bytes {
            return Err(PortError::TooLarge {
                target: self.service.clone(),
                len: bytes.len(),
                max: self.max_bytes,
            });
        }
        let sample = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| err(&self.service, "cannot loan a sample", e))?;
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(|e| err(&self.service, "cannot send", e))?;
        self.notifier
            .notify()
            .map_err(|e| err(&self.service, "cannot notify readers", e))?;
        Ok(())
    }
}

pub(crate) struct ShmReceiver {
    service: String,
    subscriber: Subscriber<Ipc, [u8], ()>,
    listener: Listener<Ipc>,
}

impl std::fmt::Debug for ShmReceiver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmReceiver")
            .field("service", &self.service)
            .finish_non_exhaustive()
    }
}

impl ShmReceiver {
    fn take(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<bool, PortError> {
        match self
            .subscriber
            .receive()
            .map_err(|e| err(&self.service, "cannot receive", e))?
        {
            Some(sample) => {
                f(sample.payload());
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

impl ByteReceiver for ShmReceiver {
    fn recv_with(&mut self, timeout: Duration, f: &mut dyn FnMut(&[u8])) -> Result<bool, PortError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if self.take(f)? {
                return Ok(true);
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(false);
            }
            // Nothing queued: sleep on the event service until a writer notifies (a notification may
            // belong to a sample already taken, hence the loop).
            self.listener
                .timed_wait(|_| {}, left)
                .map_err(|e| err(&self.service, "cannot wait", e))?;
        }
    }
}
