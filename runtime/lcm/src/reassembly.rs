//! Reassembly of LC03 fragments into messages, inside a budget of bytes and of in-flight buffers.
//!
//! One message is in flight per sender, as in the C library: a fragment with a new sequence number (or a
//! different size) from the same sender abandons the old one. Unlike the C and Java receivers, fragments
//! may arrive in any order (fragment 0 included); the byte ranges are checked for overlaps and gaps before
//! a message is handed out. Every datagram that is not used is counted with its [`DropReason`].
//!
//! Bounds, all checked before allocating:
//! - `payload_size` above [`ReassemblyConfig::max_message_bytes`] is dropped;
//! - a message costs what it holds, never what it claims: the bytes of the fragments received (the run
//!   from offset 0 in one buffer that grows geometrically as data arrives, so at most twice what it
//!   holds and never more than the payload can still need; fragments beyond a gap each in their own)
//!   plus 16 bytes of bookkeeping per fragment received (numbers are kept in a sorted set, not a slot per
//!   announced fragment). So the work and memory a datagram causes are bounded by the bytes it carries:
//!   a 22-byte datagram announcing a 16 MiB message costs 16 bytes, not 16 MiB of zeroing. A whole
//!   message never costs more than `payload_size + 16 × n_fragments`, the bound the budget is checked
//!   against.
//! - the sum stays at or under [`ReassemblyConfig::budget_bytes`] and the count at or under
//!   [`ReassemblyConfig::max_in_flight`]. To make room, messages that have not shown progress (one
//!   fragment carrying under 1 KiB: an announcement) go first, then the one whose last fragment is
//!   oldest: a flood of fresh announcements from many senders evicts its own announcements, never a
//!   message whose fragments carry data and keep arriving.

use std::collections::{BTreeMap, BTreeSet};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};

use crate::wire::{self, Datagram, DropReason, FragmentHeader};

/// Budgets of the reassembler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReassemblyConfig {
    /// Largest message accepted, in bytes (the C library allows 256 MiB).
    pub max_message_bytes: usize,
    /// Bytes all in-flight messages may hold together, bookkeeping included.
    pub budget_bytes: usize,
    /// Most messages in flight at once (one per sender at most).
    pub max_in_flight: usize,
}

impl Default for ReassemblyConfig {
    fn default() -> Self {
        Self {
            max_message_bytes: 32 << 20,
            budget_bytes: 64 << 20,
            max_in_flight: 64,
        }
    }
}

/// A reassembly budget that cannot work.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The largest message would not fit the byte budget.
    #[error(
        "max_message_bytes {max_message_bytes} needs a budget_bytes of at least {needed}, got {budget_bytes}"
    )]
    BudgetTooSmall {
        max_message_bytes: usize,
        budget_bytes: usize,
        needed: usize,
    },
    /// No message could ever be in flight.
    #[error("max_in_flight must be at least 1")]
    NoBuffers,
}

/// How many datagrams were dropped, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounts {
    /// See [`DropReason::BadMagic`].
    pub bad_magic: u64,
    /// See [`DropReason::ShortPacket`].
    pub short_packet: u64,
    /// See [`DropReason::ChannelUnterminated`].
    pub channel_unterminated: u64,
    /// See [`DropReason::ChannelTooLong`].
    pub channel_too_long: u64,
    /// See [`DropReason::ChannelNotUtf8`].
    pub channel_not_utf8: u64,
    /// See [`DropReason::PayloadTooLarge`].
    pub payload_too_large: u64,
    /// See [`DropReason::BadFragmentCount`].
    pub bad_fragment_count: u64,
    /// See [`DropReason::FragmentOutOfRange`].
    pub fragment_out_of_range: u64,
    /// See [`DropReason::DuplicateFragment`].
    pub duplicate_fragment: u64,
    /// See [`DropReason::Overlap`].
    pub overlap: u64,
    /// See [`DropReason::EvictedIncomplete`].
    pub evicted_incomplete: u64,
    /// See [`DropReason::SupersededIncomplete`].
    pub superseded_incomplete: u64,
}

impl DropCounts {
    /// Adds one drop.
    pub fn record(&mut self, reason: DropReason) {
        let counter = match reason {
            DropReason::BadMagic => &mut self.bad_magic,
            DropReason::ShortPacket => &mut self.short_packet,
            DropReason::ChannelUnterminated => &mut self.channel_unterminated,
            DropReason::ChannelTooLong => &mut self.channel_too_long,
            DropReason::ChannelNotUtf8 => &mut self.channel_not_utf8,
            DropReason::PayloadTooLarge => &mut self.payload_too_large,
            DropReason::BadFragmentCount => &mut self.bad_fragment_count,
            DropReason::FragmentOutOfRange => &mut self.fragment_out_of_range,
            DropReason::DuplicateFragment => &mut self.duplicate_fragment,
            DropReason::Overlap => &mut self.overlap,
            DropReason::EvictedIncomplete => &mut self.evicted_incomplete,
            DropReason::SupersededIncomplete => &mut self.superseded_incomplete,
        };
        *counter += 1;
    }

    /// All drops together.
    pub fn total(&self) -> u64 {
        self.bad_magic
            + self.short_packet
            + self.channel_unterminated
            + self.channel_too_long
            + self.channel_not_utf8
            + self.payload_too_large
            + self.bad_fragment_count
            + self.fragment_out_of_range
            + self.duplicate_fragment
            + self.overlap
            + self.evicted_incomplete
            + self.superseded_incomplete
    }
}

/// Counters of a reassembler.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReassemblyStats {
    /// Datagrams pushed.
    pub datagrams: u64,
    /// LC02 messages accepted.
    pub short_messages: u64,
    /// LC03 messages completed.
    pub fragmented_messages: u64,
    /// Messages (whole or from fragment 0) on channels nobody subscribes to; not drops.
    pub not_wanted: u64,
    /// Drops by reason.
    pub drops: DropCounts,
    /// Messages in flight now.
    pub in_flight: usize,
    /// Bytes the in-flight messages hold now.
    pub bytes_in_use: usize,
    /// Most bytes ever held at once.
    pub peak_bytes_in_use: usize,
}

/// A message rebuilt from its fragments.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reassembled {
    /// Channel name, from fragment 0.
    pub channel: String,
    /// The whole payload.
    pub payload: Vec<u8>,
    /// The sender's sequence number.
    pub seqno: u32,
}

/// What one datagram amounted to.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome<'a> {
    /// A whole LC02 message, borrowed from the datagram.
    Short {
        seqno: u32,
        channel: &'a str,
        payload: &'a [u8],
    },
    /// The last missing fragment of a message arrived.
    Complete(Reassembled),
    /// A fragment was stored; its message is still incomplete.
    Pending,
    /// A message (or fragment of one) on a channel nobody wants.
    NotWanted,
    /// The datagram was dropped (and counted).
    Dropped(DropReason),
}

/// Bookkeeping bytes per fragment held, charged to the budget (its number in the set, and its offset and
/// buffer while it waits beyond a gap).
const FRAGMENT_BYTES: usize = 16;
/// Data a single fragment must carry for its message to count as progressing (see [`Reassembler`]'s
/// eviction): more than a bare announcement's.
const PROGRESS_BYTES: usize = 1024;

#[derive(Debug, Default)]
struct Collecting {
    channel: Option<String>,
    /// The payload from offset 0, as far as it is contiguous.
    prefix: Vec<u8>,
    /// Bytes charged for `prefix` (its reserved capacity).
    prefix_charged: usize,
    /// Fragments past a gap, by offset; never overlapping each other or the prefix.
    beyond: BTreeMap<u32, Vec<u8>>,
    beyond_bytes: usize,
    /// Fragment numbers received.
    numbers: BTreeSet<u16>,
}

impl Collecting {
    /// Whether the message has shown progress: two fragments, or data beyond what an announcement carries.
    fn progressed(&self) -> bool {
        self.numbers.len() >= 2 || self.prefix.len() + self.beyond_bytes >= PROGRESS_BYTES
    }

    /// Whether `offset..offset + len` overlaps a range already held.
    fn overlaps(&self, offset: u32, len: usize) -> bool {
        let (start, end) = (offset as usize, offset as usize + len);
        if len == 0 {
            return false;
        }
        if start < self.prefix.len() {
            return true;
        }
        let before = self
            .beyond
            .range(..=offset)
            .next_back()
            .is_some_and(|(o, d)| *o as usize + d.len() > start);
        let after = self
            .beyond
            .range(offset..)
            .next()
            .is_some_and(|(o, _)| (*o as usize) < end);
        before || after
    }

    /// Cost after storing `data` at `offset` (not overlapping), with the prefix reserve that would take.
    fn cost_after(&self, offset: u32, data: &[u8], payload_size: usize) -> (usize, usize) {
        let numbers = (self.numbers.len() + 1) * FRAGMENT_BYTES;
        if offset as usize != self.prefix.len() {
            return (
                self.prefix_charged + self.beyond_bytes + data.len() + numbers,
                self.prefix_charged,
            );
        }
        // Appending: the prefix swallows the fragments it reaches.
        let mut end = self.prefix.len() + data.len();
        let mut swallowed = 0;
        for (o, d) in self.beyond.range(end as u32..) {
            if *o as usize != end {
                break;
            }
            end += d.len();
            swallowed += d.len();
        }
        let beyond_after = self.beyond_bytes - swallowed;
        // Grow geometrically, but never reserve more than the payload can still need: the prefix and the
        // fragments beyond together hold at most `payload_size` bytes.
        let reserve = if end <= self.prefix_charged {
            self.prefix_charged
        } else {
            end.max(self.prefix_charged * 2).min(payload_size - beyond_after)
        };
        (reserve + beyond_after + numbers, reserve)
    }

    fn store(&mut self, number: u16, offset: u32, data: &[u8], reserve: usize) {
        self.numbers.insert(number);
        if data.is_empty() {
            return;
        }
        if offset as usize != self.prefix.len() {
            self.beyond.insert(offset, data.to_vec());
            self.beyond_bytes += data.len();
            return;
        }
        if reserve > self.prefix.capacity() {
            self.prefix.reserve_exact(reserve - self.prefix.len());
        }
        self.prefix_charged = reserve;
        self.prefix.extend_from_slice(data);
        while let Some(next) = self.beyond.remove(&(self.prefix.len() as u32)) {
            self.beyond_bytes -= next.len();
            self.prefix.extend_from_slice(&next);
        }
    }
}

#[derive(Debug)]
enum State {
    Collecting(Collecting),
    /// Fragment 0 named a channel nobody wants: later fragments are ignored without buffering.
    Ignored,
}

#[derive(Debug)]
struct InFlight {
    source: SocketAddr,
    seqno: u32,
    payload_size: u32,
    n_fragments: u16,
    cost_bytes: usize,
    /// When a fragment was last stored (a tick of the reassembler's counter): eviction goes by this.
    last_progress: u64,
    state: State,
}

/// Rebuilds LCM messages from datagrams. Plain data in, plain data out: no sockets, no clock.
#[derive(Debug)]
pub struct Reassembler {
    config: ReassemblyConfig,
    in_flight: Vec<InFlight>,
    tick: u64,
    stats: ReassemblyStats,
}

/// The source used by [`Reassembler::push`], for callers with one sender.
pub const ANY_SOURCE: SocketAddr = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0));

impl Reassembler {
    /// A reassembler with these budgets.
    pub fn new(config: ReassemblyConfig) -> Result<Self, ConfigError> {
        if config.max_in_flight == 0 {
            return Err(ConfigError::NoBuffers);
        }
        let needed = message_cost(config.max_message_bytes, wire::MAX_FRAGMENTS);
        if config.budget_bytes < needed {
            return Err(ConfigError::BudgetTooSmall {
                max_message_bytes: config.max_message_bytes,
                budget_bytes: config.budget_bytes,
                needed,
            });
        }
        Ok(Self {
            config,
            in_flight: Vec::with_capacity(config.max_in_flight),
            tick: 0,
            stats: ReassemblyStats::default(),
        })
    }

    /// The budgets in force.
    pub fn config(&self) -> &ReassemblyConfig {
        &self.config
    }

    /// Counters so far.
    pub fn stats(&self) -> &ReassemblyStats {
        &self.stats
    }

    /// Pushes a datagram from a single, unnamed sender, wanting every channel.
    pub fn push<'a>(&mut self, datagram: &'a [u8]) -> Outcome<'a> {
        self.push_from(ANY_SOURCE, datagram, &mut |_| true)
    }

    /// Pushes a datagram from `source`; `wanted` says whether anyone subscribes to a channel.
    pub fn push_from<'a>(
        &mut self,
        source: SocketAddr,
        datagram: &'a [u8],
        wanted: &mut dyn FnMut(&str) -> bool,
    ) -> Outcome<'a> {
        self.stats.datagrams += 1;
        let outcome = match wire::parse_datagram(datagram) {
            Err(reason) => Outcome::Dropped(reason),
            Ok(Datagram::Short {
                seqno,
                channel,
                payload,
            }) => {
                if wanted(channel) {
                    self.stats.short_messages += 1;
                    Outcome::Short {
                        seqno,
                        channel,
                        payload,
                    }
                } else {
                    self.stats.not_wanted += 1;
                    Outcome::NotWanted
                }
            }
            Ok(Datagram::Fragment {
                header,
                channel,
                data,
            }) => self.push_fragment(source, header, channel, data, wanted),
        };
        if let Outcome::Dropped(reason) = outcome {
            self.stats.drops.record(reason);
        }
        self.stats.in_flight = self.in_flight.len();
        outcome
    }

    fn push_fragment<'a>(
        &mut self,
        source: SocketAddr,
        header: FragmentHeader,
        channel: Option<&str>,
        data: &[u8],
        wanted: &mut dyn FnMut(&str) -> bool,
    ) -> Outcome<'a> {
        let payload_size = header.payload_size as usize;
        if payload_size > self.config.max_message_bytes {
            return Outcome::Dropped(DropReason::PayloadTooLarge);
        }
        // Every fragment after the first carries at least one byte, so a payload of P bytes has at most
        // P + 1 fragments; anything more can never complete.
        if header.n_fragments == 0 || usize::from(header.n_fragments) > payload_size + 1 {
            return Outcome::Dropped(DropReason::BadFragmentCount);
        }
        if header.fragment_no >= header.n_fragments
            || u64::from(header.fragment_offset) + data.len() as u64 > payload_size as u64
        {
            return Outcome::Dropped(DropReason::FragmentOutOfRange);
        }

        let index = match self.in_flight.iter().position(|m| m.source == source) {
            Some(i)
                if self.in_flight[i].seqno == header.seqno
                    && self.in_flight[i].payload_size == header.payload_size
                    && self.in_flight[i].n_fragments == header.n_fragments =>
            {
                i
            }
            found => {
                if let Some(i) = found {
                    self.remove(i, Some(DropReason::SupersededIncomplete));
                }
                match self.open(source, header) {
                    Some(i) => i,
                    None => return Outcome::Dropped(DropReason::PayloadTooLarge),
                }
            }
        };

        let entry = &mut self.in_flight[index];
        let State::Collecting(collecting) = &mut entry.state else {
            return Outcome::NotWanted;
        };
        if collecting.numbers.contains(&header.fragment_no) {
            return Outcome::Dropped(DropReason::DuplicateFragment);
        }
        if collecting.overlaps(header.fragment_offset, data.len()) {
            self.remove(index, None);
            return Outcome::Dropped(DropReason::Overlap);
        }
        if let Some(name) = channel {
            if !wanted(name) {
                entry.state = State::Ignored;
                self.release_bytes(index);
                self.stats.not_wanted += 1;
                return Outcome::NotWanted;
            }
            collecting.channel = Some(name.to_owned());
        }
        let (cost_after, reserve) = collecting.cost_after(header.fragment_offset, data, payload_size);
        let index = self.make_room(index, cost_after);
        let entry = &mut self.in_flight[index];
        let State::Collecting(collecting) = &mut entry.state else {
            return Outcome::NotWanted;
        };
        collecting.store(header.fragment_no, header.fragment_offset, data, reserve);
        self.stats.bytes_in_use = self.stats.bytes_in_use - entry.cost_bytes + cost_after;
        self.stats.peak_bytes_in_use = self.stats.peak_bytes_in_use.max(self.stats.bytes_in_use);
        entry.cost_bytes = cost_after;
        self.tick += 1;
        entry.last_progress = self.tick;
        if collecting.numbers.len() < usize::from(header.n_fragments) {
            return Outcome::Pending;
        }
        let coherent = collecting.prefix.len() == payload_size && collecting.beyond.is_empty();
        let channel = collecting.channel.take();
        let payload = std::mem::take(&mut collecting.prefix);
        self.remove(index, None);
        match (coherent, channel) {
            (true, Some(channel)) => {
                self.stats.fragmented_messages += 1;
                Outcome::Complete(Reassembled {
                    channel,
                    payload,
                    seqno: header.seqno,
                })
            }
            _ => Outcome::Dropped(DropReason::Overlap),
        }
    }

    /// Opens an in-flight message, evicting the least recently progressing one if every buffer is taken;
    /// `None` if the message could never fit the byte budget.
    fn open(&mut self, source: SocketAddr, header: FragmentHeader) -> Option<usize> {
        let cost = message_cost(header.payload_size as usize, usize::from(header.n_fragments));
        if cost > self.config.budget_bytes {
            return None;
        }
        while self.in_flight.len() >= self.config.max_in_flight {
            let stalest = self.stalest(None)?;
            self.remove(stalest, Some(DropReason::EvictedIncomplete));
        }
        self.tick += 1;
        self.in_flight.push(InFlight {
            source,
            seqno: header.seqno,
            payload_size: header.payload_size,
            n_fragments: header.n_fragments,
            cost_bytes: 0,
            last_progress: self.tick,
            state: State::Collecting(Collecting::default()),
        });
        Some(self.in_flight.len() - 1)
    }

    /// Evicts the least recently progressing other messages until the message at `index` can cost
    /// `cost_after` within the budget; returns its index (which eviction may move).
    fn make_room(&mut self, mut index: usize, cost_after: usize) -> usize {
        let own = self.in_flight[index].cost_bytes;
        while self.stats.bytes_in_use - own + cost_after > self.config.budget_bytes {
            let Some(stalest) = self.stalest(Some(index)) else {
                break;
            };
            let last = self.in_flight.len() - 1;
            self.remove(stalest, Some(DropReason::EvictedIncomplete));
            // swap_remove moved the last entry into the hole.
            if index == last {
                index = stalest;
            }
        }
        index
    }

    /// The in-flight message to evict first, other than `except`: one that has not progressed (an
    /// announcement) before one that has, then the one whose last fragment is oldest.
    fn stalest(&self, except: Option<usize>) -> Option<usize> {
        self.in_flight
            .iter()
            .enumerate()
            .filter(|(i, _)| Some(*i) != except)
            .min_by_key(|(_, m)| {
                let progressed = matches!(&m.state, State::Collecting(c) if c.progressed());
                (progressed, m.last_progress)
            })
            .map(|(i, _)| i)
    }

    fn release_bytes(&mut self, index: usize) {
        let entry = &mut self.in_flight[index];
        self.stats.bytes_in_use -= entry.cost_bytes;
        entry.cost_bytes = 0;
    }

    fn remove(&mut self, index: usize, reason: Option<DropReason>) {
        self.release_bytes(index);
        let entry = self.in_flight.swap_remove(index);
        if let (Some(reason), State::Collecting(_)) = (reason, &entry.state) {
            self.stats.drops.record(reason);
        }
        self.stats.in_flight = self.in_flight.len();
    }
}

/// The most a message of `payload_size` bytes in `n_fragments` fragments can cost when whole.
fn message_cost(payload_size: usize, n_fragments: usize) -> usize {
    payload_size.saturating_add(n_fragments.saturating_mul(FRAGMENT_BYTES))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;
    use crate::wire::datagrams;

    fn fragments(seqno: u32, channel: &str, payload: &[u8]) -> Vec<Vec<u8>> {
        datagrams(seqno, channel, payload)
            .unwrap()
            .map(|d| d.to_vec())
            .collect()
    }

    #[test]
    fn short_and_fragmented_messages_come_out() {
        let mut r = Reassembler::new(ReassemblyConfig::default()).unwrap();
        let small = fragments(1, "A", b"hello");
        assert_eq!(
            r.push(&small[0]),
            Outcome::Short {
                seqno: 1,
                channel: "A",
                payload: b"hello"
            }
        );
        let big: Vec<u8> = (0..200_000u32).map(|i| i as u8).collect();
        let parts = fragments(2, "B", &big);
        assert_eq!(parts.len(), 4);
        for part in &parts[..3] {
            assert_eq!(r.push(part), Outcome::Pending);
        }
        let Outcome::Complete(m) = r.push(&parts[3]) else {
            panic!("not complete")
        };
        assert_eq!((m.channel.as_str(), m.seqno, m.payload == big), ("B", 2, true));
        assert_eq!(r.stats().bytes_in_use, 0);
        assert_eq!(r.stats().in_flight, 0);
    }

    #[test]
    fn reversed_order_reassembles() {
        let mut r = Reassembler::new(ReassemblyConfig::default()).unwrap();
        let big = vec![7u8; 300_000];
        let mut parts = fragments(9, "REV", &big);
        parts.reverse();
        let last = parts.pop().unwrap();
        for part in &parts {
            assert_eq!(r.push(part), Outcome::Pending);
        }
        assert!(matches!(r.push(&last), Outcome::Complete(m) if m.payload == big));
    }

    #[test]
    fn duplicates_oversize_and_superseding_are_counted() {
        let config = ReassemblyConfig {
            max_message_bytes: 1 << 20,
            budget_bytes: 4 << 20,
            max_in_flight: 2,
        };
        let mut r = Reassembler::new(config).unwrap();
        let parts = fragments(1, "D", &vec![1u8; 200_000]);
        assert_eq!(r.push(&parts[0]), Outcome::Pending);
        assert_eq!(r.push(&parts[0]), Outcome::Dropped(DropReason::DuplicateFragment));
        let newer = fragments(2, "D", &vec![2u8; 200_000]);
        assert_eq!(r.push(&newer[1]), Outcome::Pending);
        assert_eq!(r.stats().drops.superseded_incomplete, 1);
        let huge = fragments(3, "H", &vec![0u8; 2 << 20]);
        assert_eq!(r.push(&huge[1]), Outcome::Dropped(DropReason::PayloadTooLarge));
        assert_eq!(r.stats().drops.duplicate_fragment, 1);
        assert_eq!(r.stats().drops.payload_too_large, 1);
    }

    #[test]
    fn unwanted_channels_are_not_buffered() {
        let mut r = Reassembler::new(ReassemblyConfig::default()).unwrap();
        let parts = fragments(1, "NOBODY", &vec![1u8; 200_000]);
        let mut nobody = |_: &str| false;
        assert_eq!(
            r.push_from(ANY_SOURCE, &parts[0], &mut nobody),
            Outcome::NotWanted
        );
        assert_eq!(r.stats().bytes_in_use, 0);
        assert_eq!(
            r.push_from(ANY_SOURCE, &parts[1], &mut nobody),
            Outcome::NotWanted
        );
        assert_eq!(r.stats().not_wanted, 1);
        assert_eq!(r.stats().drops.total(), 0);
    }

    /// A fragment 0 of 65,535 claiming 16 MiB, with no data: what a hostile sender sends.
    fn announcement(seqno: u32) -> Vec<u8> {
        let mut d = Vec::new();
        d.extend_from_slice(&wire::MAGIC_LONG.to_be_bytes());
        d.extend_from_slice(&seqno.to_be_bytes());
        d.extend_from_slice(&(16u32 << 20).to_be_bytes());
        d.extend_from_slice(&0u32.to_be_bytes());
        d.extend_from_slice(&0u16.to_be_bytes());
        d.extend_from_slice(&u16::MAX.to_be_bytes());
        d.extend_from_slice(b"X\0");
        d
    }

    fn sender(port: u16) -> SocketAddr {
        SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))
    }

    #[test]
    fn an_announcement_costs_the_bytes_it_carries_not_the_size_it_claims() {
        let mut r = Reassembler::new(ReassemblyConfig::default()).unwrap();
        assert_eq!(r.push(&announcement(1)), Outcome::Pending);
        assert_eq!(r.stats().in_flight, 1);
        assert!(
            r.stats().bytes_in_use <= 16,
            "a 22-byte datagram holds {} bytes",
            r.stats().bytes_in_use
        );
    }

    #[test]
    fn announcements_from_many_senders_cannot_evict_a_message_in_progress() {
        let config = ReassemblyConfig {
            max_in_flight: 4,
            ..ReassemblyConfig::default()
        };
        let mut r = Reassembler::new(config).unwrap();
        let frame: Vec<u8> = (0..1_536_000u32).map(|i| (i % 251) as u8).collect();
        let parts = fragments(7, "RGBD", &frame);
        let mut attacker = 0u16;
        let mut done = None;
        for part in &parts {
            // Between any two fragments of the frame, announcements from fresh senders (more of them
            // than there are buffers).
            for _ in 0..5 {
                attacker += 1;
                r.push_from(sender(attacker), &announcement(u32::from(attacker)), &mut |_| {
                    true
                });
            }
            if let Outcome::Complete(m) = r.push_from(sender(0), part, &mut |_| true) {
                done = Some(m);
            }
        }
        assert_eq!(done.map(|m| m.payload == frame), Some(true), "{:?}", r.stats());
        assert!(
            r.stats().drops.evicted_incomplete > 0,
            "the announcements evicted each other"
        );
    }

    #[test]
    fn budget_is_validated() {
        let bad = ReassemblyConfig {
            max_message_bytes: 10 << 20,
            budget_bytes: 1 << 20,
            max_in_flight: 4,
        };
        assert!(matches!(
            Reassembler::new(bad),
            Err(ConfigError::BudgetTooSmall { .. })
        ));
        let none = ReassemblyConfig {
            max_in_flight: 0,
            ..ReassemblyConfig::default()
        };
        assert!(matches!(Reassembler::new(none), Err(ConfigError::NoBuffers)));
    }
}
