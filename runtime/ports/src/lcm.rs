//! The LCM carrier: a port is one channel on the process's LCM instance.

use std::sync::Arc;
use std::time::Duration;

use lookaround_lcm::{Lcm, RecvError, SubscribeOptions, Subscription};

use crate::{ByteReceiver, ByteSender, LcmBinding, PortError};

fn err(channel: &str, e: impl std::fmt::Display) -> PortError {
    PortError::Carrier {
        carrier: "lcm",
        target: channel.to_owned(),
        message: e.to_string(),
    }
}

#[derive(Debug)]
pub(crate) struct LcmSender {
    lcm: Arc<Lcm>,
    channel: String,
}

impl LcmSender {
    pub(crate) fn new(lcm: Arc<Lcm>, binding: &LcmBinding) -> Self {
        Self {
            lcm,
            channel: binding.channel.clone(),
        }
    }
}

impl ByteSender for LcmSender {
    fn send(&mut self, bytes: &[u8]) -> Result<(), PortError> {
        self.lcm
            .publish(&self.channel, bytes)
            .map_err(|e| err(&self.channel, e))
    }
}

#[derive(Debug)]
pub(crate) struct LcmReceiver {
    channel: String,
    subscription: Subscription,
}

impl LcmReceiver {
    /// A subscription to `binding`'s channel that queues only messages of the type whose fingerprint is
    /// `fingerprint` (others are counted, never queued: they cannot push real messages out).
    pub(crate) fn new(
        lcm: &Lcm,
        binding: &LcmBinding,
        queue_depth: usize,
        fingerprint: u64,
    ) -> Result<Self, PortError> {
        // The channel is a name, not a pattern: escape it so `LOOKAROUND.RGBD` matches only itself.
        let pattern = regex::escape(&binding.channel);
        let options = SubscribeOptions {
            queue_capacity: queue_depth,
            fingerprint: Some(fingerprint),
            ..SubscribeOptions::default()
        };
        let subscription = lcm
            .subscribe_with(&pattern, options)
            .map_err(|e| err(&binding.channel, e))?;
        Ok(Self {
            channel: binding.channel.clone(),
            subscription,
        })
    }
}

impl ByteReceiver for LcmReceiver {
    fn recv_with(&mut self, timeout: Duration, f: &mut dyn FnMut(&[u8])) -> Result<bool, PortError> {
        match self.subscription.recv_timeout(timeout) {
            Ok(message) => {
                f(&message.payload);
                Ok(true)
            }
            Err(RecvError::Timeout) => Ok(false),
            Err(RecvError::Ended) => Err(PortError::Ended {
                target: self.channel.clone(),
            }),
        }
    }

    fn rejected(&self) -> u64 {
        self.subscription.rejected()
    }
}
