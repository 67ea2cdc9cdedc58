//! How `lookaround run` lives under systemd (`config/systemd/`): readiness and the watchdog over the
//! notify socket (`Type=notify`; nothing is sent when `NOTIFY_SOCKET` is unset), and what a SIGHUP may
//! change in the running daemon.
//!
//! Reload rule: the file is read and checked in full first; a file that does not parse changes nothing.
//! Then only keys whose new value cannot break running state are applied — `[daemon]` (replanning, steps,
//! planner, goal sources, reporting periods) except the policy kind and model, and `[queue.keyframe]` —
//! and every other changed key is reported as refused: it needs a restart (ports, LCM URL and map budget
//! size allocations made once at start; the queue's directory and budget own files on disk).

use std::collections::BTreeMap;
use std::os::linux::net::SocketAddrExt as _;
use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

/// Readiness, watchdog and status for the service manager, over the `NOTIFY_SOCKET` datagram protocol of
/// sd_notify(3). Written here rather than with the `sd-notify` crate because that crate's socket blocks
/// when the manager's queue is full, and the daemon's loop must never wait on it: ours is non-blocking,
/// and a notification that does not fit is dropped and counted.
#[derive(Debug)]
pub struct Notifier {
    socket: Option<(UnixDatagram, String)>,
    /// Half the watchdog period systemd asked for (None: no watchdog).
    feed_every: Option<Duration>,
    next_feed: Instant,
    /// Notifications that could not be sent (the first failure is logged).
    pub errors: u64,
}

impl Notifier {
    /// Reads `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID` from the environment systemd gives the
    /// service; without `NOTIFY_SOCKET` nothing is ever sent.
    pub fn from_env() -> Self {
        let socket = std::env::var("NOTIFY_SOCKET").ok().and_then(|path| {
            let sock = UnixDatagram::unbound().ok()?;
            sock.set_nonblocking(true).ok()?;
            Some((sock, path))
        });
        let pid_is_ours = std::env::var("WATCHDOG_PID").map_or(true, |pid| {
            pid.trim().parse::<u32>().ok() == Some(std::process::id())
        });
        let watchdog = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|us| us.trim().parse::<u64>().ok())
            .filter(|us| *us > 0 && pid_is_ours)
            .map(Duration::from_micros);
        Self {
            socket,
            feed_every: watchdog.map(|d| d / 2),
            next_feed: Instant::now(),
            errors: 0,
        }
    }

    /// The watchdog period systemd set, if any.
    pub fn watchdog(&self) -> Option<Duration> {
        self.feed_every.map(|d| d * 2)
    }

    fn send(&mut self, lines: &[&str]) {
        let Some((sock, path)) = &self.socket else { return };
        let message = lines.join("\n");
        let sent = match path.strip_prefix('@') {
            // An abstract socket name (what systemd uses in containers and user managers).
            Some(name) => std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
                .and_then(|addr| sock.send_to_addr(message.as_bytes(), &addr)),
            None => sock.send_to(message.as_bytes(), path),
        };
        if let Err(e) = sent {
            if self.errors == 0 {
                tracing::warn!("cannot notify the service manager at {path}: {e} (counted, not retried)");
            }
            self.errors += 1;
        }
    }

    /// Start-up is done: ports open, model loaded, queue recovered.
    pub fn ready(&mut self, status: &str) {
        self.send(&["READY=1", &format!("STATUS={}", one_line(status))]);
    }

    /// Called once per loop turn that completed: feeds the watchdog (with the status line) when due. A loop
    /// that stops turning — stuck in a call, deadlocked — stops feeding, and systemd restarts the service.
    pub fn turned(&mut self, status: impl FnOnce() -> String) {
        let Some(every) = self.feed_every else { return };
        let now = Instant::now();
        if now >= self.next_feed {
            self.next_feed = now + every;
            let status = format!("STATUS={}", one_line(&status()));
            self.send(&["WATCHDOG=1", &status]);
        }
    }

    /// A reload begins: `RELOADING=1` with the `CLOCK_MONOTONIC` time systemd asks for since v253.
    pub fn reloading(&mut self) {
        let monotonic = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
            .map(|t| i128::from(t.tv_sec()) * 1_000_000 + i128::from(t.tv_nsec()) / 1000);
        match monotonic {
            Ok(us) => self.send(&["RELOADING=1", &format!("MONOTONIC_USEC={us}")]),
            Err(_) => self.send(&["RELOADING=1"]),
        }
    }

    /// The daemon is stopping.
    pub fn stopping(&mut self) {
        self.send(&["STOPPING=1"]);
    }
}

/// A status text on one line (a newline would start a new assignment in the protocol).
fn one_line(text: &str) -> String {
    text.replace(['\n', '\r'], " ")
}

/// What a reload did.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ReloadReport {
    /// Changed keys now in effect.
    pub applied: Vec<String>,
    /// Changed keys left at their running value (they need a restart).
    pub refused: Vec<String>,
}

impl ReloadReport {
    /// One line for the log.
    pub fn line(&self) -> String {
        let list = |keys: &[String]| {
            if keys.is_empty() {
                "none".to_string()
            } else {
                keys.join(", ")
            }
        };
        format!(
            "applied: {}; refused (restart to change): {}",
            list(&self.applied),
            list(&self.refused)
        )
    }
}

/// Whether a changed key may be applied to the running daemon.
pub fn reloadable(key: &str) -> bool {
    let in_table = |table: &str| key == table || key.starts_with(&format!("{table}."));
    (in_table("daemon")
        && !in_table("daemon.policy")
        && !in_table("daemon.model_path")
        && !in_table("daemon.onnx"))
        || in_table("queue.keyframe")
}

/// Every key (dotted, `daemon.frontier.min_gain`) whose value differs between two TOML documents, a key
/// present in only one of them included. Arrays compare whole. Sorted.
pub fn changed_keys(old: &toml::Table, new: &toml::Table) -> Vec<String> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten("", old, &mut a);
    flatten("", new, &mut b);
    let mut keys: Vec<String> = a
        .keys()
        .chain(b.keys())
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

fn flatten<'a>(prefix: &str, table: &'a toml::Table, out: &mut BTreeMap<String, &'a toml::Value>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(&key, t, out),
            other => {
                out.insert(key, other);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        text.parse().expect("test TOML parses")
    }

    #[test]
    fn changed_keys_are_dotted_and_include_added_and_removed_ones() {
        let old = table("[daemon]\nreplan_steps = 40\n[daemon.frontier]\nmin = 1\n[map]\nbudget_bytes = 5\n");
        let new = table("[daemon]\nreplan_steps = 20\n[daemon.frontier]\nmin = 1\n[queue]\ndir = \"/q\"\n");
        assert_eq!(
            changed_keys(&old, &new),
            ["daemon.replan_steps", "map.budget_bytes", "queue.dir"]
        );
        assert!(changed_keys(&old, &old).is_empty());
    }

    #[test]
    fn only_the_daemon_loop_and_keyframing_reload() {
        assert!(reloadable("daemon.replan_steps"));
        assert!(reloadable("daemon.frontier.min_gain_cells"));
        assert!(reloadable("queue.keyframe.travelled_m"));
        for refused in [
            "daemon.policy",
            "daemon.model_path",
            "map.budget_bytes",
            "ports.rgbd.channel",
            "lcm.url",
        ] {
            assert!(!reloadable(refused), "{refused}");
        }
        assert!(!reloadable("queue.budget_bytes") && !reloadable("daemonx.a"));
    }
}
