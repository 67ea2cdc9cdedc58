//! Typed helpers over byte subscriptions: decode with [`lcm_types::Message`] and count what does not decode.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use lcm_types::{DecodeError, Message};

use crate::subscription::{ReceivedMessage, RecvError, Subscription};

/// A decoded message and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct TypedMessage<T> {
    /// The channel it came on.
    pub channel: std::sync::Arc<str>,
    /// The decoded value.
    pub message: T,
    /// When it was received (or recorded, for a replay), µs since the UNIX epoch.
    pub recv_time_us: i64,
}

/// A subscription that hands out decoded `T`s; payloads that fail to decode are counted and skipped.
#[derive(Debug)]
pub struct TypedSubscription<T> {
    inner: Subscription,
    decode_errors: AtomicU64,
    last_error: Mutex<Option<DecodeError>>,
    _type: PhantomData<fn() -> T>,
}

impl<T: Message> TypedSubscription<T> {
    pub(crate) fn new(inner: Subscription) -> Self {
        Self {
            inner,
            decode_errors: AtomicU64::new(0),
            last_error: Mutex::new(None),
            _type: PhantomData,
        }
    }

    /// The byte subscription underneath (queue drops, pattern).
    pub fn raw(&self) -> &Subscription {
        &self.inner
    }

    /// Payloads that did not decode as `T` (wrong fingerprint, truncated, ...).
    pub fn decode_errors(&self) -> u64 {
        self.decode_errors.load(Ordering::Relaxed)
    }

    /// The most recent decode error, if any.
    pub fn last_decode_error(&self) -> Option<DecodeError> {
        self.last_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    fn decode(&self, raw: ReceivedMessage) -> Option<TypedMessage<T>> {
        match T::decode(&raw.payload) {
            Ok(message) => Some(TypedMessage {
                channel: raw.channel,
                message,
                recv_time_us: raw.recv_time_us,
            }),
            Err(e) => {
                self.decode_errors.fetch_add(1, Ordering::Relaxed);
                *self.last_error.lock().unwrap_or_else(PoisonError::into_inner) = Some(e);
                None
            }
        }
    }

    /// Waits up to `timeout` for the next message that decodes.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<TypedMessage<T>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let raw = self.inner.recv_timeout(left)?;
            if let Some(typed) = self.decode(raw) {
                return Ok(typed);
            }
        }
    }

    /// The next queued message that decodes, without waiting.
    pub fn try_recv(&self) -> Result<TypedMessage<T>, RecvError> {
        loop {
            let raw = self.inner.try_recv()?;
            if let Some(typed) = self.decode(raw) {
                return Ok(typed);
            }
        }
    }
}
