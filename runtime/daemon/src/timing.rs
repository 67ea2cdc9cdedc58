//! Latency samples for STATUS (bounded windows, nearest-rank percentiles) and the wall-clock stamp of
//! the messages the daemon sends.

use std::collections::VecDeque;

/// Samples kept for latency percentiles.
pub const LATENCY_WINDOW: usize = 512;

/// Appends a latency sample, dropping the oldest beyond `LATENCY_WINDOW`.
pub fn push_bounded(q: &mut VecDeque<u64>, v: u64) {
    if q.len() >= LATENCY_WINDOW {
        q.pop_front();
    }
    q.push_back(v);
}

/// The `p`-th percentile (0..=100) of `samples`, nearest rank; 0 when empty.
pub fn percentile(samples: &VecDeque<u64>, p: f64) -> u64 {
    if samples.is_empty() {
        return 0;
    }
    let mut sorted: Vec<u64> = samples.iter().copied().collect();
    sorted.sort_unstable();
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Now since the Unix epoch, nanoseconds (0 before 1970, saturating in 2262).
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}
