//! What `lookaround spy` shows: per-channel statistics, JSON renderings of decoded messages, and ([`plot`]) the
//! daemon's STATUS over time as a picture.
//!
//! For: people reading live traffic or a log in a terminal (the real `lcm-spy` is the graphical peer; it
//! needs the Java classes of our types). Not for: transport — the caller feeds received messages in, so the
//! same code serves `udpm://` and `file://` sources. Messages are recognised by their fingerprint, looked up
//! in [`lcm_types::registry`], never by channel name.

pub mod plot;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use lcm_types::codec::TypeInfo;
use serde_json::{Value, json};

/// The type whose fingerprint starts `payload`, if it is one of ours.
pub fn identify(payload: &[u8]) -> Option<&'static TypeInfo> {
    let fingerprint = u64::from_be_bytes(*payload.first_chunk::<8>()?);
    lcm_types::registry()
        .iter()
        .find(|t| t.fingerprint == fingerprint)
}

/// One received message as `lookaround spy --json` prints it: channel, receive time, size, type, and the
/// decoded fields (or the reason it did not decode).
pub fn message_json(channel: &str, recv_time_us: i64, payload: &[u8]) -> Value {
    let mut out = json!({ "channel": channel, "recv_utime": recv_time_us, "size": payload.len() });
    match identify(payload) {
        None => {
            out["type"] = Value::Null;
            out["error"] = json!(match payload.first_chunk::<8>() {
                Some(fp) => format!("unknown fingerprint {:#018x}", u64::from_be_bytes(*fp)),
                None => "shorter than a fingerprint".to_owned(),
            });
        }
        Some(info) => {
            out["type"] = json!(info.name);
            match (info.decode_json)(payload) {
                Ok(fields) => out["msg"] = fields,
                Err(e) => out["error"] = json!(e.to_string()),
            }
        }
    }
    out
}

/// Counters of one channel.
#[derive(Debug, Clone, Default)]
pub struct ChannelStats {
    /// Type of the last message, if ours.
    pub type_name: Option<&'static str>,
    pub messages: u64,
    pub bytes: u64,
    /// Messages whose fingerprint is ours but whose body did not decode.
    pub decode_errors: u64,
    /// Messages with a fingerprint that is not one of our types.
    pub unknown_type: u64,
    /// Messages per second over the last interval between two [`Spy::tick`] calls.
    pub rate_hz: f64,
    pub last_recv_us: i64,
    /// Receive (or, from a log, recording) time of the first message.
    pub first_recv_us: i64,
    messages_at_tick: u64,
}

/// Per-channel statistics of everything seen. Bounded: at most [`Spy::MAX_CHANNELS`] channels are
/// tracked; messages on further channels are only counted in [`Spy::untracked`].
#[derive(Debug, Default)]
pub struct Spy {
    channels: BTreeMap<String, ChannelStats>,
    /// Messages on channels beyond the tracking limit.
    pub untracked: u64,
    last_tick_us: Option<i64>,
}

impl Spy {
    pub const MAX_CHANNELS: usize = 256;

    pub fn new() -> Self {
        Self::default()
    }

    /// Counts one message, decoding it to check it.
    pub fn observe(&mut self, channel: &str, recv_time_us: i64, payload: &[u8]) {
        if !self.channels.contains_key(channel) && self.channels.len() >= Self::MAX_CHANNELS {
            self.untracked += 1;
            return;
        }
        let stats = self.channels.entry(channel.to_owned()).or_default();
        if stats.messages == 0 {
            stats.first_recv_us = recv_time_us;
        }
        stats.messages += 1;
        stats.bytes += payload.len() as u64;
        stats.last_recv_us = recv_time_us;
        match identify(payload) {
            None => stats.unknown_type += 1,
            Some(info) => {
                stats.type_name = Some(info.name);
                if (info.decode_json)(payload).is_err() {
                    stats.decode_errors += 1;
                }
            }
        }
    }

    /// Updates the rates; call about once a second.
    pub fn tick(&mut self, now_us: i64) {
        let dt_s = self
            .last_tick_us
            .map(|t| (now_us - t) as f64 / 1e6)
            .filter(|dt| *dt > 0.0);
        for stats in self.channels.values_mut() {
            if let Some(dt_s) = dt_s {
                stats.rate_hz = (stats.messages - stats.messages_at_tick) as f64 / dt_s;
            }
            stats.messages_at_tick = stats.messages;
        }
        self.last_tick_us = Some(now_us);
    }

    /// Sets each channel's rate from its messages' own times (first to last), for a log read faster than
    /// it was recorded, where rates between wall-clock ticks mean nothing.
    pub fn rates_over_recorded_time(&mut self) {
        for stats in self.channels.values_mut() {
            let span_s = (stats.last_recv_us - stats.first_recv_us) as f64 / 1e6;
            stats.rate_hz = if stats.messages > 1 && span_s > 0.0 {
                (stats.messages - 1) as f64 / span_s
            } else {
                0.0
            };
        }
    }

    pub fn channels(&self) -> impl Iterator<Item = (&str, &ChannelStats)> {
        self.channels.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// The table `lookaround spy` redraws: one row per channel.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:<28} {:<30} {:>8} {:>8} {:>10} {:>7} {:>7}",
            "CHANNEL", "TYPE", "MSGS", "HZ", "BYTES/MSG", "BADMSG", "UNKNOWN"
        );
        for (channel, s) in &self.channels {
            let per_msg = s.bytes.checked_div(s.messages).unwrap_or(0);
            let _ = writeln!(
                out,
                "{:<28} {:<30} {:>8} {:>8.1} {:>10} {:>7} {:>7}",
                printable(channel),
                s.type_name.unwrap_or("?"),
                s.messages,
                s.rate_hz,
                per_msg,
                s.decode_errors,
                s.unknown_type
            );
        }
        if self.untracked > 0 {
            let _ = writeln!(
                out,
                "({} messages on channels beyond the first {})",
                self.untracked,
                Self::MAX_CHANNELS
            );
        }
        out
    }
}

/// `name` safe for a terminal: control characters (escape sequences, newlines, bells) as `\u{1b}`-style
/// escapes, the rest as it is. A channel name is whatever a sender put on the wire.
pub fn printable(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_unicode().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;
    use lcm_types::Message;
    use lcm_types::examples;
    use lcm_types::lookaround::Goal;

    #[test]
    fn a_goal_is_printed_with_every_scalar_field() {
        let goal = Goal {
            x_m: 1.5,
            y_m: -2.0,
            policy_name: "random".into(),
            replan_count: 7,
            ..Goal::default()
        };
        let line = message_json("LOOKAROUND_GOAL", 42, &goal.encode_to_vec());
        assert_eq!(line["type"], "lookaround.goal_t");
        assert_eq!(line["channel"], "LOOKAROUND_GOAL");
        assert_eq!(line["recv_utime"], 42);
        assert_eq!(line["msg"]["x_m"], 1.5);
        assert_eq!(line["msg"]["policy_name"], "random");
        assert_eq!(line["msg"]["replan_count"], 7);
    }

    #[test]
    fn long_arrays_are_a_length_and_a_checksum() {
        let frame = examples::rgbd_frame(64, 48, 3);
        let line = message_json("LOOKAROUND_RGBD", 0, &frame.encode_to_vec());
        assert_eq!(line["msg"]["width"], 64);
        assert_eq!(line["msg"]["color_rgb8"]["len"], 64 * 48 * 3);
        assert_eq!(line["msg"]["color_rgb8"]["crc32"].as_str().map(str::len), Some(8));
    }

    #[test]
    fn foreign_and_broken_messages_say_why() {
        let unknown = message_json("X", 0, &[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        assert!(unknown["type"].is_null());
        assert!(unknown["error"].as_str().unwrap().contains("0x0102030405060708"));
        let mut truncated = Goal::default().encode_to_vec();
        truncated.truncate(12);
        let broken = message_json("G", 0, &truncated);
        assert_eq!(broken["type"], "lookaround.goal_t");
        assert!(
            broken["error"].as_str().unwrap().contains("truncated"),
            "{broken}"
        );
        assert!(message_json("G", 0, &[1]).get("msg").is_none());
    }

    #[test]
    fn the_table_counts_rates_and_errors_per_channel() {
        let mut spy = Spy::new();
        spy.tick(0);
        let goal = Goal::default().encode_to_vec();
        for _ in 0..10 {
            spy.observe("LOOKAROUND_GOAL", 0, &goal);
        }
        spy.observe("LOOKAROUND_GOAL", 0, &goal[..10]);
        spy.observe("OTHER", 0, b"not lcm at all");
        spy.tick(2_000_000);
        let stats: BTreeMap<_, _> = spy.channels().map(|(k, v)| (k.to_owned(), v.clone())).collect();
        assert_eq!(stats["LOOKAROUND_GOAL"].messages, 11);
        assert_eq!(stats["LOOKAROUND_GOAL"].decode_errors, 1);
        assert!((stats["LOOKAROUND_GOAL"].rate_hz - 5.5).abs() < 1e-9);
        assert_eq!(stats["OTHER"].unknown_type, 1);
        let table = spy.table();
        assert!(
            table.contains("lookaround.goal_t") && table.contains("OTHER"),
            "{table}"
        );
    }

    #[test]
    fn status_counters_show_by_name_and_value_not_as_a_checksum() {
        use lcm_types::lookaround::{Counter, Status};
        let counters: Vec<Counter> = (0..30)
            .map(|i| Counter {
                name: format!("c{i}"),
                value: i,
            })
            .collect();
        let status = Status {
            num_counters: 30,
            counters,
            ..Status::default()
        };
        let line = message_json("LOOKAROUND_STATUS", 0, &status.encode_to_vec());
        let shown = line["msg"]["counters"]
            .as_array()
            .expect("an array, not {len, crc32}");
        assert_eq!(shown.len(), 30);
        assert_eq!(
            (shown[29]["name"].as_str(), shown[29]["value"].as_i64()),
            (Some("c29"), Some(29))
        );
        // Long arrays of numbers (pixels) still show as length and checksum.
        let frame = examples::rgbd_frame(8, 8, 1);
        let line = message_json("LOOKAROUND_RGBD", 0, &frame.encode_to_vec());
        assert!(
            line["msg"]["color_rgb8"]["crc32"].is_string(),
            "{}",
            line["msg"]["color_rgb8"]
        );
    }

    #[test]
    fn control_characters_in_channel_names_reach_the_terminal_escaped() {
        let mut spy = Spy::new();
        spy.observe("EVIL\u{1b}[2J\u{1b}[H\n\u{7}", 0, b"x");
        spy.observe("CAFÉ", 0, b"x");
        let table = spy.table();
        assert!(!table.chars().any(|c| c.is_control() && c != '\n'), "{table:?}");
        assert!(table.contains("EVIL\\u{1b}[2J\\u{1b}[H\\u{a}\\u{7}"), "{table}");
        assert!(table.contains("CAFÉ"));
        assert_eq!(table.lines().count(), 3);
    }

    #[test]
    fn a_log_read_at_once_has_the_rates_it_was_recorded_at() {
        let mut spy = Spy::new();
        let goal = Goal::default().encode_to_vec();
        for k in 0..11 {
            spy.observe("LOOKAROUND_GOAL", k * 100_000, &goal);
        }
        spy.rates_over_recorded_time();
        let rate = spy.channels().next().unwrap().1.rate_hz;
        assert!((rate - 10.0).abs() < 1e-9, "{rate}");
    }

    #[test]
    fn channels_beyond_the_limit_are_counted_not_tracked() {
        let mut spy = Spy::new();
        for i in 0..Spy::MAX_CHANNELS + 5 {
            spy.observe(&format!("C{i}"), 0, b"x");
        }
        assert_eq!(spy.channels().count(), Spy::MAX_CHANNELS);
        assert_eq!(spy.untracked, 5);
    }
}
