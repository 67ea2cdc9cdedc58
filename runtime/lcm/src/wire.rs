//! The LCM UDP datagram formats: LC02 (one datagram) and LC03 (fragments), both big-endian.
//!
//! ```text
//! LC02: magic 0x4c433032 | seqno u32 | channel bytes | NUL | payload
//! LC03: magic 0x4c433033 | seqno u32 | payload_size u32 | fragment_offset u32 | fragment_no u16
//!       | n_fragments u16 | (fragment 0 only: channel bytes | NUL) | payload bytes
//! ```
//!
//! Sizes follow the C library on Linux: a message whose `channel + NUL + payload` fits in
//! [`SHORT_MESSAGE_MAX_BYTES`] goes as one LC02 datagram; otherwise every fragment carries up to
//! [`FRAGMENT_MAX_BYTES`] bytes (channel included in fragment 0), so every datagram fits the 65 507 bytes
//! of an IPv4 UDP payload. Fragments are produced in order, offsets contiguous.

/// "LC02": a whole message in one datagram.
pub const MAGIC_SHORT: u32 = 0x4c43_3032;
/// "LC03": one fragment of a larger message.
pub const MAGIC_LONG: u32 = 0x4c43_3033;
/// Bytes of the LC02 header (magic, seqno).
pub const SHORT_HEADER_BYTES: usize = 8;
/// Bytes of the LC03 header.
pub const LONG_HEADER_BYTES: usize = 20;
/// Longest channel name LCM allows, in bytes (without the NUL).
pub const MAX_CHANNEL_BYTES: usize = 63;
/// Largest `channel + NUL + payload` sent as one LC02 datagram (LCM_SHORT_MESSAGE_MAX_SIZE on Linux).
pub const SHORT_MESSAGE_MAX_BYTES: usize = 65_499;
/// Largest fragment body, channel included in fragment 0 (LCM_FRAGMENT_MAX_PAYLOAD on Linux).
pub const FRAGMENT_MAX_BYTES: usize = 65_487;
/// Largest datagram any LCM peer sends: the IPv4 UDP payload limit.
pub const MAX_DATAGRAM_BYTES: usize = 65_507;
/// The fragment count is a u16 on the wire.
pub const MAX_FRAGMENTS: usize = u16::MAX as usize;

/// Why a message cannot be put on the wire.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The channel name is longer than LCM allows.
    #[error("channel name {channel:?} is {len} bytes, LCM allows at most {MAX_CHANNEL_BYTES}")]
    ChannelTooLong { channel: String, len: usize },
    /// The channel name is empty or holds a NUL byte.
    #[error("channel name {channel:?} is empty or holds a NUL byte")]
    BadChannel { channel: String },
    /// More than 65 535 fragments would be needed.
    #[error("payload of {payload_bytes} bytes on {channel:?} needs more than {MAX_FRAGMENTS} fragments")]
    PayloadTooLarge { channel: String, payload_bytes: usize },
}

/// Checks a channel name against LCM's rules (1..=63 bytes, no NUL).
pub fn check_channel(channel: &str) -> Result<(), EncodeError> {
    if channel.len() > MAX_CHANNEL_BYTES {
        return Err(EncodeError::ChannelTooLong {
            channel: channel.to_owned(),
            len: channel.len(),
        });
    }
    if channel.is_empty() || channel.as_bytes().contains(&0) {
        return Err(EncodeError::BadChannel {
            channel: channel.to_owned(),
        });
    }
    Ok(())
}

/// One datagram to send: a header, the channel (with its NUL) when this datagram carries it, and a slice
/// of the payload. Kept in parts so a sender can hand them to `sendmsg` without copying the payload.
#[derive(Debug, Clone, Copy)]
pub struct DatagramParts<'a> {
    header: [u8; LONG_HEADER_BYTES],
    header_len: usize,
    /// The channel name bytes, without NUL; empty when this datagram carries no channel.
    pub channel: &'a [u8],
    /// The part of the payload this datagram carries.
    pub data: &'a [u8],
}

impl<'a> DatagramParts<'a> {
    /// The header bytes (8 for LC02, 20 for LC03).
    pub fn header(&self) -> &[u8] {
        &self.header[..self.header_len]
    }

    /// Whether a NUL follows the channel (true exactly when this datagram carries the channel).
    pub fn has_channel(&self) -> bool {
        !self.channel.is_empty()
    }

    /// Total datagram length in bytes.
    pub fn len(&self) -> usize {
        self.header_len + self.channel.len() + usize::from(self.has_channel()) + self.data.len()
    }

    /// Never true: every datagram has a header.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The datagram as one buffer.
    pub fn to_vec(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.len());
        out.extend_from_slice(self.header());
        if self.has_channel() {
            out.extend_from_slice(self.channel);
            out.push(0);
        }
        out.extend_from_slice(self.data);
        out
    }
}

/// The datagrams of one message, in the order they must be sent.
#[derive(Debug, Clone)]
pub struct Datagrams<'a> {
    seqno: u32,
    channel: &'a [u8],
    payload: &'a [u8],
    n_fragments: usize,
    next_fragment: usize,
    offset: usize,
}

impl Datagrams<'_> {
    /// How many datagrams this message takes (1 for LC02).
    pub fn datagram_count(&self) -> usize {
        self.n_fragments.max(1)
    }

    /// Whether the message goes as LC03 fragments.
    pub fn is_fragmented(&self) -> bool {
        self.n_fragments > 0
    }
}

/// Splits a message into LC02 or LC03 datagrams exactly as the C library does.
pub fn datagrams<'a>(seqno: u32, channel: &'a str, payload: &'a [u8]) -> Result<Datagrams<'a>, EncodeError> {
    check_channel(channel)?;
    let body = channel.len() + 1 + payload.len();
    let n_fragments = if body <= SHORT_MESSAGE_MAX_BYTES {
        0
    } else {
        body.div_ceil(FRAGMENT_MAX_BYTES)
    };
    if n_fragments > MAX_FRAGMENTS || u32::try_from(payload.len()).is_err() {
        return Err(EncodeError::PayloadTooLarge {
            channel: channel.to_owned(),
            payload_bytes: payload.len(),
        });
    }
    Ok(Datagrams {
        seqno,
        channel: channel.as_bytes(),
        payload,
        n_fragments,
        next_fragment: 0,
        offset: 0,
    })
}

impl<'a> Iterator for Datagrams<'a> {
    type Item = DatagramParts<'a>;

    fn next(&mut self) -> Option<DatagramParts<'a>> {
        let mut header = [0u8; LONG_HEADER_BYTES];
        if self.n_fragments == 0 {
            if self.next_fragment > 0 {
                return None;
            }
            self.next_fragment = 1;
            header[0..4].copy_from_slice(&MAGIC_SHORT.to_be_bytes());
            header[4..8].copy_from_slice(&self.seqno.to_be_bytes());
            return Some(DatagramParts {
                header,
                header_len: SHORT_HEADER_BYTES,
                channel: self.channel,
                data: self.payload,
            });
        }
        if self.next_fragment >= self.n_fragments {
            return None;
        }
        let fragment_no = self.next_fragment;
        let (channel, room) = if fragment_no == 0 {
            (self.channel, FRAGMENT_MAX_BYTES - (self.channel.len() + 1))
        } else {
            (&[][..], FRAGMENT_MAX_BYTES)
        };
        let len = room.min(self.payload.len() - self.offset);
        let data = &self.payload[self.offset..self.offset + len];
        // Both casts are checked in `datagrams`: the payload fits u32 and the count fits u16.
        let payload_size = self.payload.len() as u32;
        header[0..4].copy_from_slice(&MAGIC_LONG.to_be_bytes());
        header[4..8].copy_from_slice(&self.seqno.to_be_bytes());
        header[8..12].copy_from_slice(&payload_size.to_be_bytes());
        header[12..16].copy_from_slice(&(self.offset as u32).to_be_bytes());
        header[16..18].copy_from_slice(&(fragment_no as u16).to_be_bytes());
        header[18..20].copy_from_slice(&(self.n_fragments as u16).to_be_bytes());
        self.offset += len;
        self.next_fragment += 1;
        Some(DatagramParts {
            header,
            header_len: LONG_HEADER_BYTES,
            channel,
            data,
        })
    }
}

/// Header fields of an LC03 fragment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FragmentHeader {
    /// The sender's message sequence number.
    pub seqno: u32,
    /// Size of the whole message payload in bytes (channel excluded).
    pub payload_size: u32,
    /// Where this fragment's data starts in the payload.
    pub fragment_offset: u32,
    /// Index of this fragment.
    pub fragment_no: u16,
    /// Number of fragments in the message.
    pub n_fragments: u16,
}

/// A datagram, parsed but not yet checked against any reassembly state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Datagram<'a> {
    /// A whole LC02 message.
    Short {
        seqno: u32,
        channel: &'a str,
        payload: &'a [u8],
    },
    /// One LC03 fragment; `channel` is present in fragment 0 only.
    Fragment {
        header: FragmentHeader,
        channel: Option<&'a str>,
        data: &'a [u8],
    },
}

/// Why a datagram was not accepted as (part of) a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Neither LC02 nor LC03 magic.
    BadMagic,
    /// Shorter than its header.
    ShortPacket,
    /// No NUL ends the channel name within the datagram.
    ChannelUnterminated,
    /// The channel name is longer than 63 bytes (or empty).
    ChannelTooLong,
    /// The channel name is not UTF-8.
    ChannelNotUtf8,
    /// `payload_size` is above the configured maximum message size.
    PayloadTooLarge,
    /// `n_fragments` is zero or more than the payload can be split into.
    BadFragmentCount,
    /// `fragment_no >= n_fragments`, or the data runs past `payload_size`.
    FragmentOutOfRange,
    /// A fragment number that already arrived for this message.
    DuplicateFragment,
    /// Fragments whose byte ranges overlap or leave gaps.
    Overlap,
    /// An incomplete message evicted to respect the byte or buffer budget.
    EvictedIncomplete,
    /// An incomplete message abandoned because its sender started another one.
    SupersededIncomplete,
}

/// Parses a datagram's header and channel; never panics, never allocates.
pub fn parse_datagram(bytes: &[u8]) -> Result<Datagram<'_>, DropReason> {
    let word = |at: usize| -> Option<u32> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    };
    let half = |at: usize| -> Option<u16> { bytes.get(at..at + 2).map(|b| u16::from_be_bytes([b[0], b[1]])) };
    let magic = word(0).ok_or(DropReason::ShortPacket)?;
    match magic {
        MAGIC_SHORT => {
            let seqno = word(4).ok_or(DropReason::ShortPacket)?;
            let (channel, payload) = split_channel(&bytes[SHORT_HEADER_BYTES..])?;
            Ok(Datagram::Short {
                seqno,
                channel,
                payload,
            })
        }
        MAGIC_LONG => {
            let (
                Some(seqno),
                Some(payload_size),
                Some(fragment_offset),
                Some(fragment_no),
                Some(n_fragments),
            ) = (word(4), word(8), word(12), half(16), half(18))
            else {
                return Err(DropReason::ShortPacket);
            };
            let header = FragmentHeader {
                seqno,
                payload_size,
                fragment_offset,
                fragment_no,
                n_fragments,
            };
            let rest = &bytes[LONG_HEADER_BYTES..];
            if fragment_no == 0 {
                let (channel, data) = split_channel(rest)?;
                Ok(Datagram::Fragment {
                    header,
                    channel: Some(channel),
                    data,
                })
            } else {
                Ok(Datagram::Fragment {
                    header,
                    channel: None,
                    data: rest,
                })
            }
        }
        _ => Err(DropReason::BadMagic),
    }
}

fn split_channel(bytes: &[u8]) -> Result<(&str, &[u8]), DropReason> {
    // Look for the NUL only as far as a legal channel can reach.
    let window = &bytes[..bytes.len().min(MAX_CHANNEL_BYTES + 1)];
    let nul = match window.iter().position(|&b| b == 0) {
        Some(0) => return Err(DropReason::ChannelTooLong),
        Some(nul) => nul,
        None if bytes.len() > MAX_CHANNEL_BYTES => return Err(DropReason::ChannelTooLong),
        None => return Err(DropReason::ChannelUnterminated),
    };
    let channel = std::str::from_utf8(&bytes[..nul]).map_err(|_| DropReason::ChannelNotUtf8)?;
    Ok((channel, &bytes[nul + 1..]))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;

    #[test]
    fn small_message_is_one_lc02_datagram() {
        let mut d = datagrams(7, "CH", b"abc").unwrap();
        assert!(!d.is_fragmented());
        let only = d.next().unwrap().to_vec();
        assert!(d.next().is_none());
        assert_eq!(
            only,
            [
                0x4c, 0x43, 0x30, 0x32, 0, 0, 0, 7, b'C', b'H', 0, b'a', b'b', b'c'
            ]
        );
        assert_eq!(
            parse_datagram(&only).unwrap(),
            Datagram::Short {
                seqno: 7,
                channel: "CH",
                payload: b"abc"
            }
        );
    }

    #[test]
    fn threshold_matches_the_c_library() {
        let channel = "C";
        let fits = vec![0u8; SHORT_MESSAGE_MAX_BYTES - 2];
        assert!(!datagrams(0, channel, &fits).unwrap().is_fragmented());
        let over = vec![0u8; SHORT_MESSAGE_MAX_BYTES - 1];
        let d = datagrams(0, channel, &over).unwrap();
        assert!(d.is_fragmented());
        assert_eq!(d.datagram_count(), 2);
        for part in d {
            assert!(part.len() <= MAX_DATAGRAM_BYTES);
        }
    }

    #[test]
    fn fragments_are_in_order_and_contiguous() {
        let payload: Vec<u8> = (0..1_500_000u32).map(|i| (i % 251) as u8).collect();
        let d = datagrams(3, "LOOKAROUND_RGBD", &payload).unwrap();
        let n = d.datagram_count();
        assert_eq!(n, (16 + payload.len()).div_ceil(FRAGMENT_MAX_BYTES));
        let mut next_offset = 0u32;
        let mut rebuilt = Vec::new();
        for (i, part) in d.enumerate() {
            let bytes = part.to_vec();
            assert!(bytes.len() <= MAX_DATAGRAM_BYTES);
            let Datagram::Fragment {
                header,
                channel,
                data,
            } = parse_datagram(&bytes).unwrap()
            else {
                panic!("fragment {i} is not LC03");
            };
            assert_eq!(header.fragment_no as usize, i);
            assert_eq!(header.n_fragments as usize, n);
            assert_eq!(header.payload_size as usize, payload.len());
            assert_eq!(header.fragment_offset, next_offset);
            assert_eq!(channel.is_some(), i == 0);
            next_offset += data.len() as u32;
            rebuilt.extend_from_slice(data);
        }
        assert_eq!(rebuilt, payload);
    }

    #[test]
    fn bad_channels_are_refused() {
        let long = "x".repeat(64);
        assert!(matches!(
            datagrams(0, &long, b""),
            Err(EncodeError::ChannelTooLong { len: 64, .. })
        ));
        assert!(datagrams(0, &"x".repeat(63), b"").is_ok());
        assert!(matches!(
            datagrams(0, "", b""),
            Err(EncodeError::BadChannel { .. })
        ));
        assert!(matches!(
            datagrams(0, "a\0b", b""),
            Err(EncodeError::BadChannel { .. })
        ));
    }

    #[test]
    fn hostile_headers_are_classified() {
        assert_eq!(parse_datagram(b"LC0"), Err(DropReason::ShortPacket));
        assert_eq!(parse_datagram(b"XXXXabcd"), Err(DropReason::BadMagic));
        assert_eq!(
            parse_datagram(b"LC02\0\0\0\x01CH"),
            Err(DropReason::ChannelUnterminated)
        );
        let mut long = b"LC02\0\0\0\x01".to_vec();
        long.extend(std::iter::repeat_n(b'a', 70));
        assert_eq!(parse_datagram(&long), Err(DropReason::ChannelTooLong));
        assert_eq!(
            parse_datagram(b"LC02\0\0\0\x01\xff\0"),
            Err(DropReason::ChannelNotUtf8)
        );
        assert_eq!(
            parse_datagram(b"LC03\0\0\0\x01\0\0\0\x10"),
            Err(DropReason::ShortPacket)
        );
    }
}
