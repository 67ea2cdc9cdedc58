//! The `file://` provider: replays an event log to subscribers (`mode=r`) or records what is published
//! (`mode=w`, `mode=a`).
//!
//! Replay starts when a subscription first asks for a message (as LCM dispatches from `handle()`), keeps
//! the recorded spacing divided by `speed` (0: no pacing), and waits for room in full queues rather than
//! dropping, so every subscriber sees every event. When the log ends, subscriptions drain and then report
//! [`crate::RecvError::Ended`].

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::error::LcmError;
use crate::eventlog::{LogLimits, LogReadStats, LogReader, LogWriter};
use crate::subscription::{Dispatcher, ReceivedMessage};
use crate::url::{FileMode, FileUrl};

/// Longest single sleep, so a stop request is noticed.
const SLEEP_SLICE: Duration = Duration::from_millis(50);

#[derive(Debug)]
pub(crate) enum FileProvider {
    Reader {
        stats: Arc<Mutex<LogReadStats>>,
        stop: Arc<AtomicBool>,
        thread: Option<JoinHandle<()>>,
    },
    Writer {
        log: Mutex<LogWriter<std::fs::File>>,
    },
}

impl FileProvider {
    pub(crate) fn open(
        url: &FileUrl,
        limits: LogLimits,
        dispatcher: Arc<Dispatcher>,
    ) -> Result<Self, LcmError> {
        let open_err = |source: io::Error| LcmError::OpenLog {
            path: url.path.clone(),
            source,
        };
        match url.mode {
            FileMode::Write | FileMode::Append => {
                let log = LogWriter::create(&url.path, url.mode == FileMode::Append).map_err(open_err)?;
                Ok(Self::Writer { log: Mutex::new(log) })
            }
            FileMode::Read => {
                let reader = LogReader::open(&url.path, limits).map_err(open_err)?;
                let stats = Arc::new(Mutex::new(LogReadStats::default()));
                let stop = Arc::new(AtomicBool::new(false));
                let replay = Replay {
                    reader,
                    speed: url.speed,
                    start_timestamp_us: url.start_timestamp_us,
                    dispatcher,
                    stats: Arc::clone(&stats),
                    stop: Arc::clone(&stop),
                };
                let thread = std::thread::Builder::new()
                    .name("lcm-file-replay".to_owned())
                    .spawn(move || replay.run())
                    .map_err(|source| LcmError::Io {
                        what: "starting the log replay thread",
                        source,
                    })?;
                Ok(Self::Reader {
                    stats,
                    stop,
                    thread: Some(thread),
                })
            }
        }
    }

    pub(crate) fn publish(&self, channel: &str, payload: &[u8]) -> Result<(), LcmError> {
        match self {
            Self::Reader { .. } => Err(LcmError::ReadOnly { provider: "file" }),
            Self::Writer { log } => {
                crate::wire::check_channel(channel)?;
                log.lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .write_event(now_us(), channel, payload)
                    .map_err(|source| LcmError::Io {
                        what: "writing a log event",
                        source,
                    })
            }
        }
    }

    pub(crate) fn read_stats(&self) -> Option<LogReadStats> {
        match self {
            Self::Reader { stats, .. } => Some(*stats.lock().unwrap_or_else(PoisonError::into_inner)),
            Self::Writer { .. } => None,
        }
    }

    pub(crate) fn events_written(&self) -> u64 {
        match self {
            Self::Reader { .. } => 0,
            Self::Writer { log } => log
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .events_written(),
        }
    }
}

impl Drop for FileProvider {
    fn drop(&mut self) {
        if let Self::Reader { stop, thread, .. } = self {
            stop.store(true, Ordering::SeqCst);
            if let Some(thread) = thread.take() {
                // A panic in the replay thread has already been reported on stderr; nothing to add.
                let _ = thread.join();
            }
        }
    }
}

pub(crate) fn now_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

struct Replay {
    reader: LogReader<std::fs::File>,
    speed: f64,
    start_timestamp_us: Option<i64>,
    dispatcher: Arc<Dispatcher>,
    stats: Arc<Mutex<LogReadStats>>,
    stop: Arc<AtomicBool>,
}

impl Replay {
    fn run(mut self) {
        self.dispatcher.wait_for_gate();
        // (wall clock, log time) of the first event replayed.
        let mut origin: Option<(Instant, i64)> = None;
        while !self.stop.load(Ordering::Relaxed) && !self.dispatcher.is_stopping() {
            let event = self.reader.next_event();
            *self.stats.lock().unwrap_or_else(PoisonError::into_inner) = *self.reader.stats();
            let Ok(Some(event)) = event else { break };
            if self
                .start_timestamp_us
                .is_some_and(|start| event.timestamp_us < start)
            {
                continue;
            }
            if self.speed > 0.0 {
                let (wall0, log0) = *origin.get_or_insert((Instant::now(), event.timestamp_us));
                let offset_us = (event.timestamp_us.saturating_sub(log0)).max(0) as f64 / self.speed;
                let due = wall0 + Duration::from_secs_f64(offset_us / 1e6);
                if !self.sleep_until(due) {
                    break;
                }
            }
            let message = ReceivedMessage {
                channel: event.channel.into(),
                payload: event.data.into(),
                recv_time_us: event.timestamp_us,
            };
            self.dispatcher.dispatch(&message, true);
        }
        self.dispatcher.end();
    }

    /// Sleeps until `due`; false if asked to stop meanwhile.
    fn sleep_until(&self, due: Instant) -> bool {
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return false;
            }
            let now = Instant::now();
            if now >= due {
                return true;
            }
            std::thread::sleep((due - now).min(SLEEP_SLICE));
        }
    }
}
