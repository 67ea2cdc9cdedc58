//! Subscriptions: a channel regex anchored like LCM (`^pattern$`) and a bounded queue per subscriber.
//!
//! Thread-safety rule: a provider's receive thread calls [`Dispatcher::dispatch`]; any number of threads
//! may hold and read [`Subscription`]s. A queue holds at most `capacity` messages; when full, live
//! providers (udpm, memq) apply the subscription's [`Overflow`] policy and count the drop, while log
//! replay (file) waits for room, so a replay is lossless.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError, RwLock, Weak};
use std::time::{Duration, Instant};

use regex::Regex;

/// What a full queue does with one more message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Overflow {
    /// Drop the oldest queued message (the default: a robot wants the freshest frame).
    #[default]
    DropOldest,
    /// Drop the arriving message (what the C library does).
    DropNewest,
}

/// How a subscription queues.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubscribeOptions {
    /// Messages the queue holds at most (LCM's default is 30).
    pub queue_capacity: usize,
    /// What happens when it is full.
    pub overflow: Overflow,
    /// Queue only messages whose payload starts with this type fingerprint (its 8 big-endian bytes, as LCM
    /// encodes them); the others are counted in [`Subscription::rejected`] and never take a slot, so a
    /// typed subscriber's queue cannot be filled by another type's messages or by bytes too short to be
    /// one. `None`: every message on the channel is queued.
    pub fingerprint: Option<u64>,
}

impl Default for SubscribeOptions {
    fn default() -> Self {
        Self {
            queue_capacity: 30,
            overflow: Overflow::DropOldest,
            fingerprint: None,
        }
    }
}

/// A message as delivered to a subscriber. Cloning shares the payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReceivedMessage {
    /// The channel it came on.
    pub channel: Arc<str>,
    /// The payload bytes (for typed messages: fingerprint first).
    pub payload: Arc<[u8]>,
    /// When it was received (live providers) or recorded (file replay), µs since the UNIX epoch.
    pub recv_time_us: i64,
}

/// Why a receive returned without a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RecvError {
    /// Nothing arrived in time.
    #[error("no message before the timeout")]
    Timeout,
    /// The queue is empty and nothing more will come (the log ended, or the LCM instance is gone).
    #[error("the provider has ended and the queue is empty")]
    Ended,
}

/// Why a subscription could not be made.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SubscribeError {
    /// The channel pattern is not a valid regex.
    #[error("channel pattern {pattern:?} is not a valid regex: {source}")]
    BadPattern { pattern: String, source: regex::Error },
    /// A queue must hold at least one message.
    #[error("queue_capacity must be at least 1")]
    ZeroCapacity,
}

#[derive(Debug)]
struct Queue {
    messages: VecDeque<ReceivedMessage>,
}

#[derive(Debug)]
struct SubShared {
    pattern: String,
    regex: Regex,
    options: SubscribeOptions,
    queue: Mutex<Queue>,
    not_empty: Condvar,
    not_full: Condvar,
    dropped: AtomicU64,
    delivered: AtomicU64,
    /// Messages refused for a fingerprint other than [`SubscribeOptions::fingerprint`].
    rejected: AtomicU64,
    closed: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding a queue lock leaves a queue that is still consistent (push/pop only).
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Fan-out from a provider to its subscriptions.
#[derive(Debug, Default)]
pub struct Dispatcher {
    subscriptions: RwLock<Vec<Weak<SubShared>>>,
    queue_drops: AtomicU64,
    ended: AtomicBool,
    stopping: AtomicBool,
    /// Opened by the first receive call; a log replay waits for it (LCM dispatches on `handle()` too).
    gate: Gate,
}

#[derive(Debug, Default)]
struct Gate {
    open: Mutex<bool>,
    opened: Condvar,
}

impl Dispatcher {
    /// Registers a subscription.
    pub fn subscribe(
        self: &Arc<Self>,
        pattern: &str,
        options: SubscribeOptions,
    ) -> Result<Subscription, SubscribeError> {
        if options.queue_capacity == 0 {
            return Err(SubscribeError::ZeroCapacity);
        }
        let regex = Regex::new(&format!("^(?:{pattern})$")).map_err(|source| SubscribeError::BadPattern {
            pattern: pattern.to_owned(),
            source,
        })?;
        let shared = Arc::new(SubShared {
            pattern: pattern.to_owned(),
            regex,
            options,
            queue: Mutex::new(Queue {
                messages: VecDeque::with_capacity(options.queue_capacity),
            }),
            not_empty: Condvar::new(),
            not_full: Condvar::new(),
            dropped: AtomicU64::new(0),
            delivered: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        });
        let mut subs = self.subscriptions.write().unwrap_or_else(PoisonError::into_inner);
        subs.retain(|s| s.strong_count() > 0);
        subs.push(Arc::downgrade(&shared));
        Ok(Subscription {
            shared,
            dispatcher: Arc::clone(self),
        })
    }

    /// Whether any live subscription matches `channel`.
    pub fn wants(&self, channel: &str) -> bool {
        let subs = self.subscriptions.read().unwrap_or_else(PoisonError::into_inner);
        subs.iter()
            .filter_map(Weak::upgrade)
            .any(|s| !s.closed.load(Ordering::Relaxed) && s.regex.is_match(channel))
    }

    /// Delivers to every matching subscription; `wait_for_room` makes a full queue wait instead of dropping.
    /// Returns how many subscriptions took the message.
    pub fn dispatch(&self, message: &ReceivedMessage, wait_for_room: bool) -> usize {
        let matching: Vec<Arc<SubShared>> = {
            let subs = self.subscriptions.read().unwrap_or_else(PoisonError::into_inner);
            subs.iter()
                .filter_map(Weak::upgrade)
                .filter(|s| s.regex.is_match(&message.channel))
                .collect()
        };
        let mut taken = 0;
        for sub in matching {
            if self.deliver(&sub, message, wait_for_room) {
                taken += 1;
            }
        }
        taken
    }

    fn deliver(&self, sub: &SubShared, message: &ReceivedMessage, wait_for_room: bool) -> bool {
        if let Some(fingerprint) = sub.options.fingerprint
            && message.payload.get(..8) != Some(&fingerprint.to_be_bytes()[..])
        {
            sub.rejected.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        let mut queue = lock(&sub.queue);
        while wait_for_room && queue.messages.len() >= sub.options.queue_capacity {
            if sub.closed.load(Ordering::Relaxed) || self.stopping.load(Ordering::Relaxed) {
                return false;
            }
            queue = sub
                .not_full
                .wait_timeout(queue, Duration::from_millis(50))
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        if sub.closed.load(Ordering::Relaxed) {
            return false;
        }
        if queue.messages.len() >= sub.options.queue_capacity {
            sub.dropped.fetch_add(1, Ordering::Relaxed);
            self.queue_drops.fetch_add(1, Ordering::Relaxed);
            match sub.options.overflow {
                Overflow::DropNewest => return false,
                Overflow::DropOldest => {
                    queue.messages.pop_front();
                }
            }
        }
        queue.messages.push_back(message.clone());
        sub.delivered.fetch_add(1, Ordering::Relaxed);
        drop(queue);
        sub.not_empty.notify_one();
        true
    }

    /// Messages dropped from full queues, all subscriptions together.
    pub fn queue_drops(&self) -> u64 {
        self.queue_drops.load(Ordering::Relaxed)
    }

    /// Marks the stream as finished: receivers drain their queues, then get [`RecvError::Ended`].
    pub fn end(&self) {
        self.ended.store(true, Ordering::SeqCst);
        let subs = self.subscriptions.read().unwrap_or_else(PoisonError::into_inner);
        for sub in subs.iter().filter_map(Weak::upgrade) {
            // Take the lock so a receiver between its check and its wait cannot miss the wake-up.
            drop(lock(&sub.queue));
            sub.not_empty.notify_all();
        }
    }

    /// Asks a waiting dispatch to give up (the provider is shutting down).
    pub fn stop(&self) {
        self.stopping.store(true, Ordering::SeqCst);
        self.open_gate();
        self.end();
    }

    /// Whether [`Dispatcher::stop`] was called.
    pub fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::Relaxed)
    }

    /// Opens the gate a replay waits on.
    pub fn open_gate(&self) {
        let mut open = lock(&self.gate.open);
        if !*open {
            *open = true;
            self.gate.opened.notify_all();
        }
    }

    /// Blocks until the gate is opened (first receive, or stop).
    pub fn wait_for_gate(&self) {
        let mut open = lock(&self.gate.open);
        while !*open {
            open = self
                .gate
                .opened
                .wait(open)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// A live subscription. Dropping it unsubscribes.
#[derive(Debug)]
pub struct Subscription {
    shared: Arc<SubShared>,
    dispatcher: Arc<Dispatcher>,
}

impl Subscription {
    /// The pattern as given (matched as `^pattern$`).
    pub fn pattern(&self) -> &str {
        &self.shared.pattern
    }

    /// Messages dropped from this queue because it was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Messages refused before queueing for a fingerprint other than [`SubscribeOptions::fingerprint`].
    pub fn rejected(&self) -> u64 {
        self.shared.rejected.load(Ordering::Relaxed)
    }

    /// Messages put into this queue.
    pub fn delivered(&self) -> u64 {
        self.shared.delivered.load(Ordering::Relaxed)
    }

    /// Messages waiting now.
    pub fn queued(&self) -> usize {
        lock(&self.shared.queue).messages.len()
    }

    /// The next message if one is queued.
    pub fn try_recv(&self) -> Result<ReceivedMessage, RecvError> {
        self.dispatcher.open_gate();
        let mut queue = lock(&self.shared.queue);
        match queue.messages.pop_front() {
            Some(m) => {
                drop(queue);
                self.shared.not_full.notify_one();
                Ok(m)
            }
            None if self.dispatcher.ended.load(Ordering::SeqCst) => Err(RecvError::Ended),
            None => Err(RecvError::Timeout),
        }
    }

    /// Waits up to `timeout` for the next message.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<ReceivedMessage, RecvError> {
        self.dispatcher.open_gate();
        let deadline = Instant::now() + timeout;
        let mut queue = lock(&self.shared.queue);
        loop {
            if let Some(m) = queue.messages.pop_front() {
                drop(queue);
                self.shared.not_full.notify_one();
                return Ok(m);
            }
            if self.dispatcher.ended.load(Ordering::SeqCst) {
                return Err(RecvError::Ended);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RecvError::Timeout);
            }
            queue = self
                .shared
                .not_empty
                .wait_timeout(queue, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

impl Drop for Subscription {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::SeqCst);
        drop(lock(&self.shared.queue));
        self.shared.not_full.notify_all();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;

    fn message(channel: &str, byte: u8) -> ReceivedMessage {
        ReceivedMessage {
            channel: channel.into(),
            payload: vec![byte].into(),
            recv_time_us: 0,
        }
    }

    #[test]
    fn patterns_are_anchored_like_lcm() {
        let d = Arc::new(Dispatcher::default());
        let sub = d.subscribe("LOOKAROUND_.*", SubscribeOptions::default()).unwrap();
        let exact = d.subscribe("ODOM", SubscribeOptions::default()).unwrap();
        assert!(d.wants("LOOKAROUND_RGBD"));
        assert!(!d.wants("X_LOOKAROUND_RGBD"));
        assert_eq!(d.dispatch(&message("LOOKAROUND_RGBD", 1), false), 1);
        assert_eq!(d.dispatch(&message("ODOM2", 1), false), 0);
        assert_eq!(d.dispatch(&message("ODOM", 1), false), 1);
        assert_eq!(sub.try_recv().unwrap().channel.as_ref(), "LOOKAROUND_RGBD");
        assert_eq!(exact.try_recv().unwrap().channel.as_ref(), "ODOM");
        assert!(matches!(
            d.subscribe("(", SubscribeOptions::default()),
            Err(SubscribeError::BadPattern { .. })
        ));
    }

    #[test]
    fn overflow_policies_drop_and_count() {
        let d = Arc::new(Dispatcher::default());
        let oldest = d
            .subscribe(
                "C",
                SubscribeOptions {
                    queue_capacity: 2,
                    overflow: Overflow::DropOldest,
                    fingerprint: None,
                },
            )
            .unwrap();
        let newest = d
            .subscribe(
                "C",
                SubscribeOptions {
                    queue_capacity: 2,
                    overflow: Overflow::DropNewest,
                    fingerprint: None,
                },
            )
            .unwrap();
        for byte in 0..5 {
            d.dispatch(&message("C", byte), false);
        }
        let first = |s: &Subscription| s.try_recv().unwrap().payload[0];
        assert_eq!((first(&oldest), first(&oldest)), (3, 4));
        assert_eq!((first(&newest), first(&newest)), (0, 1));
        assert_eq!((oldest.dropped(), newest.dropped(), d.queue_drops()), (3, 3, 6));
    }

    #[test]
    fn messages_of_another_type_never_take_a_typed_subscriptions_slot() {
        let d = Arc::new(Dispatcher::default());
        let fingerprint = 0x0123_4567_89ab_cdef_u64;
        let typed = d
            .subscribe(
                "C",
                SubscribeOptions {
                    queue_capacity: 2,
                    fingerprint: Some(fingerprint),
                    ..SubscribeOptions::default()
                },
            )
            .unwrap();
        let raw = d.subscribe("C", SubscribeOptions::default()).unwrap();
        let with = |head: &[u8], tag: u8| ReceivedMessage {
            channel: "C".into(),
            payload: [head, &[tag]].concat().into(),
            recv_time_us: 0,
        };
        d.dispatch(&with(&fingerprint.to_be_bytes(), 1), false);
        for _ in 0..100 {
            d.dispatch(&with(&[0xde, 0xad], 0), false);
            d.dispatch(&with(&(fingerprint + 1).to_be_bytes(), 0), false);
        }
        d.dispatch(&with(&fingerprint.to_be_bytes(), 2), false);
        let tags: Vec<u8> = std::iter::from_fn(|| typed.try_recv().ok())
            .map(|m| m.payload[8])
            .collect();
        assert_eq!(tags, [1, 2], "both real messages kept");
        assert_eq!((typed.rejected(), typed.dropped()), (200, 0));
        assert_eq!(
            (raw.rejected(), raw.delivered()),
            (0, 202),
            "an untyped subscriber sees everything"
        );
    }

    #[test]
    fn dropped_subscriptions_stop_matching() {
        let d = Arc::new(Dispatcher::default());
        let sub = d.subscribe("C", SubscribeOptions::default()).unwrap();
        drop(sub);
        assert!(!d.wants("C"));
        assert_eq!(d.dispatch(&message("C", 0), false), 0);
    }

    #[test]
    fn ended_stream_drains_then_reports_end() {
        let d = Arc::new(Dispatcher::default());
        let sub = d.subscribe("C", SubscribeOptions::default()).unwrap();
        d.dispatch(&message("C", 9), false);
        d.end();
        assert_eq!(sub.recv_timeout(Duration::from_secs(5)).unwrap().payload[0], 9);
        assert_eq!(sub.recv_timeout(Duration::from_secs(5)), Err(RecvError::Ended));
    }
}
