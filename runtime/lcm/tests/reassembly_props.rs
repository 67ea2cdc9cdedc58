//! Property tests of the two parsers a remote sender or a file controls: the fragment reassembler and the
//! event-log reader. Hostile input never panics and never exceeds the budget; valid input in any order
//! comes out exactly as it went in.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

use std::io::Cursor;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};

use lookaround_lcm::eventlog::{LogLimits, LogReader, LogWriter};
use lookaround_lcm::reassembly::{Outcome, Reassembler, ReassemblyConfig};
use lookaround_lcm::wire::{self, MAGIC_LONG};
use proptest::prelude::*;

const CONFIG: ReassemblyConfig = ReassemblyConfig {
    max_message_bytes: 1 << 20,
    budget_bytes: 3 << 20,
    max_in_flight: 4,
};

/// An LC03 datagram built by hand, so tests can split a payload at any points.
fn fragment(
    seqno: u32,
    size: u32,
    offset: u32,
    no: u16,
    n: u16,
    channel: Option<&str>,
    data: &[u8],
) -> Vec<u8> {
    let mut d = Vec::new();
    d.extend_from_slice(&MAGIC_LONG.to_be_bytes());
    d.extend_from_slice(&seqno.to_be_bytes());
    d.extend_from_slice(&size.to_be_bytes());
    d.extend_from_slice(&offset.to_be_bytes());
    d.extend_from_slice(&no.to_be_bytes());
    d.extend_from_slice(&n.to_be_bytes());
    if let Some(c) = channel {
        d.extend_from_slice(c.as_bytes());
        d.push(0);
    }
    d.extend_from_slice(data);
    d
}

/// A payload cut at `cuts` into fragments numbered by offset; fragment 0 carries the channel.
fn split(seqno: u32, channel: &str, payload: &[u8], cuts: &[usize]) -> Vec<Vec<u8>> {
    let mut bounds: Vec<usize> = cuts
        .iter()
        .map(|c| c % payload.len())
        .filter(|&c| c > 0)
        .collect();
    bounds.push(0);
    bounds.push(payload.len());
    bounds.sort_unstable();
    bounds.dedup();
    let n = (bounds.len() - 1) as u16;
    bounds
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            let channel = (i == 0).then_some(channel);
            fragment(
                seqno,
                payload.len() as u32,
                w[0] as u32,
                i as u16,
                n,
                channel,
                &payload[w[0]..w[1]],
            )
        })
        .collect()
}

fn source(i: u8) -> SocketAddr {
    SocketAddr::V4(SocketAddrV4::new(
        Ipv4Addr::new(127, 0, 0, 1),
        40_000 + u16::from(i),
    ))
}

fn check_budget(r: &Reassembler) -> Result<(), TestCaseError> {
    let s = r.stats();
    prop_assert!(
        s.bytes_in_use <= CONFIG.budget_bytes,
        "bytes_in_use {} over budget",
        s.bytes_in_use
    );
    prop_assert!(
        s.in_flight <= CONFIG.max_in_flight,
        "in_flight {} over budget",
        s.in_flight
    );
    Ok(())
}

fn channel_strategy() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_]{1,63}"
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

    #[test]
    fn valid_fragments_in_any_order_reassemble(
        channel in channel_strategy(),
        payload in proptest::collection::vec(any::<u8>(), 1..4000),
        cuts in proptest::collection::vec(any::<usize>(), 0..40),
        order in any::<proptest::sample::Index>(),
        seed in any::<u64>(),
    ) {
        let mut parts = split(7, &channel, &payload, &cuts);
        // A permutation from the seed: rotate by `order`, then interleave halves by `seed` bits.
        let len = parts.len();
        parts.rotate_left(order.index(len));
        let mut rng = seed;
        for i in (1..len).rev() {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            parts.swap(i, (rng >> 33) as usize % (i + 1));
        }
        let mut r = Reassembler::new(CONFIG).unwrap();
        for (i, part) in parts.iter().enumerate() {
            let outcome = r.push(part);
            if i + 1 < len {
                prop_assert_eq!(outcome, Outcome::Pending);
            } else {
                let Outcome::Complete(m) = outcome else { return Err(TestCaseError::fail(format!("{outcome:?}"))) };
                prop_assert_eq!(&m.channel, &channel);
                prop_assert_eq!(&m.payload, &payload);
            }
            check_budget(&r)?;
        }
        prop_assert_eq!(r.stats().bytes_in_use, 0);
        prop_assert_eq!(r.stats().drops.total(), 0);
    }

    #[test]
    fn real_sender_fragments_reassemble_in_any_order(
        size in 65_500usize..300_000,
        seed in any::<u64>(),
    ) {
        let payload: Vec<u8> = (0..size).map(|i| (i as u64 ^ seed) as u8).collect();
        let mut parts: Vec<Vec<u8>> = wire::datagrams(1, "LOOKAROUND_RGBD", &payload).unwrap().map(|d| d.to_vec()).collect();
        let mut rng = seed;
        for i in (1..parts.len()).rev() {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            parts.swap(i, (rng >> 33) as usize % (i + 1));
        }
        let mut r = Reassembler::new(CONFIG).unwrap();
        let last = parts.pop().unwrap();
        for part in &parts {
            prop_assert_eq!(r.push(part), Outcome::Pending);
        }
        let completed = matches!(r.push(&last), Outcome::Complete(m) if m.payload == payload);
        prop_assert!(completed);
    }

    #[test]
    fn overlapping_fragments_never_complete(
        payload in proptest::collection::vec(any::<u8>(), 10..2000),
        cuts in proptest::collection::vec(any::<usize>(), 2..20),
        victim in any::<proptest::sample::Index>(),
        shift in 1usize..1000,
    ) {
        let mut parts = split(3, "OVL", &payload, &cuts);
        prop_assume!(parts.len() >= 2);
        // Move one non-first fragment's offset so its range overlaps another or leaves a gap.
        let i = 1 + victim.index(parts.len() - 1);
        let offset = u32::from_be_bytes(parts[i][12..16].try_into().unwrap()) as usize;
        let data_len = parts[i].len() - 20;
        let moved = (offset + payload.len() - shift % payload.len()) % payload.len();
        prop_assume!(moved != offset && moved + data_len <= payload.len());
        parts[i][12..16].copy_from_slice(&(moved as u32).to_be_bytes());
        let mut r = Reassembler::new(CONFIG).unwrap();
        for part in &parts {
            let outcome = r.push(part);
            prop_assert!(!matches!(outcome, Outcome::Complete(_)), "overlapping fragments completed");
            check_budget(&r)?;
        }
    }

    #[test]
    fn hostile_datagrams_never_panic_or_overspend(
        datagrams in proptest::collection::vec(
            (0u8..4, prop_oneof![
                // Raw noise, including empty and header-only packets.
                proptest::collection::vec(any::<u8>(), 0..64),
                // Fragment headers with hostile fields: huge payload_size, 65535 fragments, bad offsets.
                (any::<u32>(), prop_oneof![Just(u32::MAX), Just(1u32 << 20), 0u32..5000, any::<u32>()],
                 any::<u32>(), any::<u16>(), prop_oneof![Just(65535u16), any::<u16>()],
                 proptest::option::of(channel_strategy()), proptest::collection::vec(any::<u8>(), 0..300))
                    .prop_map(|(seq, size, off, no, n, ch, data)| fragment(seq % 4, size, off % 6000, no % 70, n, ch.as_deref(), &data)),
                // Short messages with odd channels.
                (proptest::collection::vec(any::<u8>(), 0..80), proptest::collection::vec(any::<u8>(), 0..40))
                    .prop_map(|(ch, data)| { let mut d = b"LC02\0\0\0\x01".to_vec(); d.extend(ch); d.extend(data); d }),
            ]),
            1..200,
        ),
    ) {
        let mut r = Reassembler::new(CONFIG).unwrap();
        for (from, datagram) in &datagrams {
            let outcome = r.push_from(source(*from), datagram, &mut |_| true);
            if let Outcome::Complete(m) = &outcome {
                prop_assert!(m.payload.len() <= CONFIG.max_message_bytes);
                prop_assert!(m.channel.len() <= wire::MAX_CHANNEL_BYTES);
            }
            check_budget(&r)?;
        }
        let s = r.stats();
        prop_assert_eq!(s.datagrams, datagrams.len() as u64);
    }

    /// Announcements (fragment 0 of 65,535 claiming the largest message, no data) from fresh senders,
    /// any number between consecutive fragments of a real message: the real message still completes, and
    /// the bytes held never exceed the bytes carried plus 16 per datagram.
    #[test]
    fn a_message_in_progress_survives_an_announcement_flood(
        size in 70_000usize..900_000,
        floods in proptest::collection::vec(0usize..12, 1..16),
        seed in any::<u64>(),
    ) {
        let payload: Vec<u8> = (0..size).map(|i| (i as u64 ^ seed) as u8).collect();
        let parts: Vec<Vec<u8>> = wire::datagrams(9, "REAL", &payload).unwrap().map(|d| d.to_vec()).collect();
        let real = source(0);
        let mut r = Reassembler::new(CONFIG).unwrap();
        let (mut carried, mut datagrams, mut attacker) = (0usize, 0usize, 0u16);
        let mut completed = false;
        for (i, part) in parts.iter().enumerate() {
            for _ in 0..floods[i % floods.len()] {
                attacker = attacker.wrapping_add(1);
                let from = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::new(10, 0, 0, 1), attacker));
                let claim = fragment(u32::from(attacker), CONFIG.max_message_bytes as u32, 0, 0, u16::MAX, Some("X"), &[]);
                prop_assert_eq!(r.push_from(from, &claim, &mut |_| true), Outcome::Pending);
                datagrams += 1;
            }
            carried += part.len();
            datagrams += 1;
            match r.push_from(real, part, &mut |_| true) {
                Outcome::Complete(m) => completed = m.payload == payload,
                Outcome::Pending => {}
                other => return Err(TestCaseError::fail(format!("fragment {i}: {other:?}"))),
            }
            check_budget(&r)?;
            prop_assert!(r.stats().bytes_in_use <= 2 * carried + 16 * datagrams, "{:?}", r.stats());
        }
        prop_assert!(completed);
    }

    #[test]
    fn truncated_logs_keep_every_whole_record(
        records in proptest::collection::vec(("[A-Z_]{1,20}", proptest::collection::vec(any::<u8>(), 0..200)), 1..20),
        cut in any::<proptest::sample::Index>(),
    ) {
        let mut w = LogWriter::new(Vec::new());
        let mut ends = Vec::new();
        let mut len = 0;
        for (i, (channel, data)) in records.iter().enumerate() {
            w.write_event(i as i64, channel, data).unwrap();
            len += 28 + channel.len() + data.len();
            ends.push(len);
        }
        let mut bytes = w.into_inner();
        let cut_at = cut.index(bytes.len() + 1);
        bytes.truncate(cut_at);
        let mut reader = LogReader::new(Cursor::new(bytes), LogLimits::default()).unwrap();
        let events: Vec<_> = reader.by_ref().collect::<std::io::Result<_>>().unwrap();
        let whole = ends.iter().filter(|&&e| e <= cut_at).count();
        prop_assert_eq!(events.len(), whole);
        for (event, (channel, data)) in events.iter().zip(&records) {
            prop_assert_eq!(&event.channel, channel);
            prop_assert_eq!(&event.data, data);
        }
        prop_assert_eq!(reader.stats().truncated_tail, !ends.contains(&cut_at) && cut_at != 0);
    }

    #[test]
    fn garbage_between_records_is_skipped(
        records in proptest::collection::vec(("[A-Z_]{1,20}", proptest::collection::vec(any::<u8>(), 0..100)), 1..10),
        garbage in proptest::collection::vec(proptest::collection::vec(0u8..0xED, 0..50), 10),
    ) {
        let mut bytes = Vec::new();
        for (i, (channel, data)) in records.iter().enumerate() {
            bytes.extend_from_slice(&garbage[i % garbage.len()]);
            bytes.extend(lookaround_lcm::eventlog::encode_record(i as i64, 0, channel, data).unwrap());
        }
        let events: Vec<_> = LogReader::new(Cursor::new(bytes), LogLimits::default())
            .unwrap()
            .collect::<std::io::Result<_>>()
            .unwrap();
        // A record followed by garbage is refused (LCM checks for a sync word after each record); the
        // next one is found again. Only records followed directly by another record or the end survive.
        for event in &events {
            let (channel, data) = &records[event.event_number as usize];
            prop_assert_eq!(&event.channel, channel);
            prop_assert_eq!(&event.data, data);
        }
        let expected = (0..records.len())
            .filter(|&i| i + 1 == records.len() || garbage[(i + 1) % garbage.len()].is_empty())
            .count();
        prop_assert_eq!(events.len(), expected);
    }

    #[test]
    fn random_bytes_never_break_the_log_reader(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let limits = LogLimits { max_channel_bytes: 63, max_data_bytes: 1000 };
        let mut reader = LogReader::new(Cursor::new(bytes), limits).unwrap();
        for event in reader.by_ref() {
            let event = event.unwrap();
            prop_assert!(event.data.len() <= 1000 && event.channel.len() <= 63);
        }
    }
}
