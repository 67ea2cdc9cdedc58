//! LCM transport for lookaround, wire-compatible with the real LCM C, Java and Python libraries.
//!
//! For: moving bytes on named channels through an LCM URL, exactly as LCM does, so the real `lcm-spy`,
//! `lcm-logger` and `lcm-logplayer` work on our traffic:
//! - `udpm://group:port?ttl=N&recv_buf_size=B`: UDP multicast, LC02 datagrams and in-order LC03
//!   fragments, reassembled inside a byte and buffer budget ([`reassembly`]);
//! - `file:///path?mode=r|w|a&speed=S&start_timestamp=US`: LCM event logs ([`eventlog`]);
//! - `memq://`: in-process, for tests in one process.
//!
//! Subscriptions match a regex anchored like LCM (`^pattern$`) and queue into bounded queues
//! ([`subscription`]); typed helpers decode [`lcm_types::Message`]s and count what does not decode.
//! Counters come out as a plain [`Stats`].
//!
//! Not for: message definitions or their codec (`lcm_types`), port names and carrier binding
//! (`lookaround_ports`), or anything above transport.
//!
//! ```no_run
//! # fn main() -> Result<(), lookaround_lcm::LcmError> {
//! let lcm = lookaround_lcm::Lcm::new("udpm://239.255.76.67:7667?ttl=0")?;
//! let sub = lcm.subscribe("LOOKAROUND_.*")?;
//! lcm.publish("LOOKAROUND_STATUS", b"bytes")?;
//! let got = sub.recv_timeout(std::time::Duration::from_secs(1));
//! # let _ = got; Ok(()) }
//! ```

pub mod error;
pub mod eventlog;
mod file;
pub mod reassembly;
pub mod subscription;
pub mod typed;
pub mod udpm;
pub mod url;
pub mod wire;

use std::sync::Arc;
use std::sync::PoisonError;
use std::sync::atomic::Ordering;

pub use error::LcmError;
pub use eventlog::{LogEvent, LogLimits, LogReadStats, LogReader, LogWriter};
pub use reassembly::{DropCounts, Reassembler, ReassemblyConfig};
pub use subscription::{Overflow, ReceivedMessage, RecvError, SubscribeOptions, Subscription};
pub use typed::{TypedMessage, TypedSubscription};
pub use udpm::{RecvBuffer, check_loopback_multicast};
pub use url::{FileMode, FileUrl, LcmUrl, UdpmUrl};

use subscription::Dispatcher;

/// Budgets of an LCM instance; the defaults suit 640×480 RGB-D at 30 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LcmConfig {
    /// Fragment reassembly budget (udpm).
    pub reassembly: ReassemblyConfig,
    /// What the log reader accepts (file, `mode=r`).
    pub log_limits: LogLimits,
}

/// Counters of one LCM instance, all since it was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Messages published.
    pub messages_published: u64,
    /// Datagrams sent (udpm).
    pub datagrams_sent: u64,
    /// Payload bytes published.
    pub bytes_published: u64,
    /// Datagrams received (udpm), whatever became of them.
    pub datagrams_received: u64,
    /// Whole messages received: LC02, completed LC03, replayed log events, memq deliveries.
    pub messages_received: u64,
    /// Messages on channels no subscription matches (not drops).
    pub messages_not_wanted: u64,
    /// Datagrams dropped by the reassembler, by reason.
    pub drops: DropCounts,
    /// Incomplete messages in flight now.
    pub reassembly_in_flight: usize,
    /// Bytes the reassembler holds now.
    pub reassembly_bytes_in_use: usize,
    /// Most bytes the reassembler held at once.
    pub reassembly_peak_bytes: usize,
    /// Messages dropped from full subscription queues.
    pub queue_drops: u64,
    /// Socket receive errors.
    pub recv_errors: u64,
    /// The receive buffer asked for and granted (udpm).
    pub recv_buffer: RecvBuffer,
    /// Log replay counters (file, `mode=r`).
    pub log: LogReadStats,
    /// Events written to the log (file, `mode=w|a`).
    pub log_events_written: u64,
}

#[derive(Debug)]
enum Provider {
    Udpm(udpm::Udpm),
    File(file::FileProvider),
    Memq {
        published: std::sync::atomic::AtomicU64,
        bytes: std::sync::atomic::AtomicU64,
    },
}

/// An LCM instance: one provider, any number of subscriptions. `Send + Sync`; share it with an `Arc`.
#[derive(Debug)]
pub struct Lcm {
    url: LcmUrl,
    dispatcher: Arc<Dispatcher>,
    provider: Provider,
}

impl Lcm {
    /// Opens `url` with the default budgets; an empty URL means `LCM_DEFAULT_URL`, then the LCM default.
    pub fn new(url: &str) -> Result<Self, LcmError> {
        Self::with_config(&LcmUrl::parse(url)?, LcmConfig::default())
    }

    /// Opens a parsed URL with explicit budgets.
    pub fn with_config(url: &LcmUrl, config: LcmConfig) -> Result<Self, LcmError> {
        let dispatcher = Arc::new(Dispatcher::default());
        let provider = match url {
            LcmUrl::Udpm(u) => {
                Provider::Udpm(udpm::Udpm::open(u, config.reassembly, Arc::clone(&dispatcher))?)
            }
            LcmUrl::File(f) => Provider::File(file::FileProvider::open(
                f,
                config.log_limits,
                Arc::clone(&dispatcher),
            )?),
            LcmUrl::Memq => Provider::Memq {
                published: 0.into(),
                bytes: 0.into(),
            },
        };
        Ok(Self {
            url: url.clone(),
            dispatcher,
            provider,
        })
    }

    /// The URL this instance was opened with.
    pub fn url(&self) -> &LcmUrl {
        &self.url
    }

    /// Publishes raw bytes on `channel` (at most 63 bytes, as in LCM).
    pub fn publish(&self, channel: &str, payload: &[u8]) -> Result<(), LcmError> {
        match &self.provider {
            Provider::Udpm(u) => u.publish(channel, payload),
            Provider::File(f) => f.publish(channel, payload),
            Provider::Memq { published, bytes } => {
                wire::check_channel(channel)?;
                published.fetch_add(1, Ordering::Relaxed);
                bytes.fetch_add(payload.len() as u64, Ordering::Relaxed);
                let message = ReceivedMessage {
                    channel: channel.into(),
                    payload: payload.into(),
                    recv_time_us: file::now_us(),
                };
                self.dispatcher.dispatch(&message, false);
                Ok(())
            }
        }
    }

    /// Encodes and publishes a typed message.
    pub fn publish_msg<T: lcm_types::Message>(&self, channel: &str, message: &T) -> Result<(), LcmError> {
        self.publish(channel, &message.encode_to_vec())
    }

    /// Subscribes to channels matching `pattern` (anchored: `^pattern$`) with the default queue.
    pub fn subscribe(&self, pattern: &str) -> Result<Subscription, LcmError> {
        self.subscribe_with(pattern, SubscribeOptions::default())
    }

    /// Subscribes with an explicit queue capacity and overflow policy.
    pub fn subscribe_with(&self, pattern: &str, options: SubscribeOptions) -> Result<Subscription, LcmError> {
        Ok(self.dispatcher.subscribe(pattern, options)?)
    }

    /// Subscribes and decodes every message as `T`.
    pub fn subscribe_msg<T: lcm_types::Message>(
        &self,
        pattern: &str,
    ) -> Result<TypedSubscription<T>, LcmError> {
        Ok(TypedSubscription::new(self.subscribe(pattern)?))
    }

    /// Subscribes with explicit queue options and decodes every message as `T`.
    pub fn subscribe_msg_with<T: lcm_types::Message>(
        &self,
        pattern: &str,
        options: SubscribeOptions,
    ) -> Result<TypedSubscription<T>, LcmError> {
        Ok(TypedSubscription::new(self.subscribe_with(pattern, options)?))
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> Stats {
        let mut stats = Stats {
            queue_drops: self.dispatcher.queue_drops(),
            ..Stats::default()
        };
        match &self.provider {
            Provider::Udpm(u) => {
                let c = u.counters();
                let r = *c.reassembly.lock().unwrap_or_else(PoisonError::into_inner);
                stats.messages_published = c.messages_published.load(Ordering::Relaxed);
                stats.datagrams_sent = c.datagrams_sent.load(Ordering::Relaxed);
                stats.bytes_published = c.bytes_published.load(Ordering::Relaxed);
                stats.recv_errors = c.recv_errors.load(Ordering::Relaxed);
                stats.datagrams_received = r.datagrams;
                stats.messages_received = r.short_messages + r.fragmented_messages;
                stats.messages_not_wanted = r.not_wanted;
                stats.drops = r.drops;
                stats.reassembly_in_flight = r.in_flight;
                stats.reassembly_bytes_in_use = r.bytes_in_use;
                stats.reassembly_peak_bytes = r.peak_bytes_in_use;
                stats.recv_buffer = u.recv_buffer();
            }
            Provider::File(f) => {
                if let Some(log) = f.read_stats() {
                    stats.messages_received = log.events;
                    stats.log = log;
                }
                stats.log_events_written = f.events_written();
                stats.messages_published = stats.log_events_written;
            }
            Provider::Memq { published, bytes } => {
                stats.messages_published = published.load(Ordering::Relaxed);
                stats.messages_received = stats.messages_published;
                stats.bytes_published = bytes.load(Ordering::Relaxed);
            }
        }
        stats
    }
}

impl Drop for Lcm {
    fn drop(&mut self) {
        // Wake anything waiting (a replay on its gate or on a full queue); the provider joins its thread after.
        self.dispatcher.stop();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;
    use std::time::Duration;

    #[test]
    fn memq_delivers_in_process() {
        let lcm = Lcm::new("memq://").unwrap();
        let sub = lcm.subscribe("A|B").unwrap();
        lcm.publish("A", b"1").unwrap();
        lcm.publish("C", b"2").unwrap();
        lcm.publish("B", b"3").unwrap();
        let got: Vec<u8> = (0..2)
            .map(|_| sub.recv_timeout(Duration::from_secs(1)).unwrap().payload[0])
            .collect();
        assert_eq!(got, b"13");
        assert_eq!(sub.try_recv(), Err(RecvError::Timeout));
        assert!(matches!(
            lcm.publish(&"x".repeat(64), b""),
            Err(LcmError::Encode(_))
        ));
        assert_eq!(lcm.stats().messages_published, 3);
    }
}
