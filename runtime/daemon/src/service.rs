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

    /// Before recovering an unfinished queue file of `bytes` (start-up, before READY): extends systemd's
    /// start timeout by what that may take at the slowest measured recovery rate
    /// ([`RECOVERY_WORST_BYTES_PER_S`]) plus a margin, so a large file at a high zstd level does not get the
    /// service killed mid-recovery and recovered again at every restart. Returns the extension sent.
    pub fn extend_for_recovery(&mut self, bytes: u64) -> Duration {
        let extension = recovery_allowance(bytes);
        self.send(&[&format!("EXTEND_TIMEOUT_USEC={}", extension.as_micros())]);
        extension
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

/// The slowest recovery rate measured (a zstd 19 file, `runtime/queue/README.md`, Recovery time: 0.7 MB/s),
/// rounded down, bytes per second.
pub const RECOVERY_WORST_BYTES_PER_S: u64 = 500_000;

/// How long recovering a file of `bytes` may take: at [`RECOVERY_WORST_BYTES_PER_S`], plus 10 s.
pub fn recovery_allowance(bytes: u64) -> Duration {
    Duration::from_secs(10) + Duration::from_secs_f64(bytes as f64 / RECOVERY_WORST_BYTES_PER_S as f64)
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

/// The file as it now runs after a reload of `new` over `running` that refused `refused`: `new` with each
/// refused key put back to its value in `running` (removed where `running` had none). The next reload
/// compares against this, so a file changed and then changed back reports nothing refused.
pub fn in_effect(running: &toml::Table, new: &toml::Table, refused: &[String]) -> toml::Table {
    let mut out = new.clone();
    for key in refused {
        let path: Vec<&str> = key.split('.').collect();
        let old = lookup(running, &path).cloned();
        set_path(&mut out, &path, old);
    }
    out
}

fn lookup<'a>(table: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let (last, parents) = path.split_last()?;
    let mut t = table;
    for p in parents {
        t = t.get(*p)?.as_table()?;
    }
    t.get(*last)
}

fn set_path(table: &mut toml::Table, path: &[&str], value: Option<toml::Value>) {
    let Some((last, parents)) = path.split_last() else {
        return;
    };
    let mut t = table;
    for p in parents {
        if value.is_none() && !t.contains_key(*p) {
            return;
        }
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(inner) = entry.as_table_mut() else { return };
        t = inner;
    }
    match value {
        Some(v) => {
            t.insert(last.to_string(), v);
        }
        None => {
            t.remove(*last);
        }
    }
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
    fn a_file_changed_and_changed_back_reports_nothing_refused() {
        let original = table("[daemon]\nreplan_steps = 40\n[map]\nbudget_bytes = 5\n");
        let edited = table("[daemon]\nreplan_steps = 20\n[map]\nbudget_bytes = 9\n[lcm]\nurl = \"x\"\n");
        let changed = changed_keys(&original, &edited);
        let refused: Vec<String> = changed.iter().filter(|k| !reloadable(k)).cloned().collect();
        assert_eq!(refused, ["lcm.url", "map.budget_bytes"]);
        let running = in_effect(&original, &edited, &refused);
        // What runs: the applied key from the new file, the refused ones as they were.
        assert_eq!(
            running,
            table("[daemon]\nreplan_steps = 20\n[map]\nbudget_bytes = 5\n[lcm]\n")
        );
        // Back to the original file: only the applied key changed, nothing to refuse.
        let back = changed_keys(&running, &original);
        assert_eq!(back, ["daemon.replan_steps"]);
        assert!(back.iter().all(|k| reloadable(k)));
    }

    #[test]
    fn a_recovery_allowance_covers_the_slowest_measured_rate() {
        // 256 MiB (the largest file) at 0.7 MB/s takes ~6.4 minutes; the allowance is longer.
        let big = recovery_allowance(256 << 20);
        assert!(
            big > Duration::from_secs_f64((256u64 << 20) as f64 / 700_000.0),
            "{big:?}"
        );
        assert_eq!(recovery_allowance(0), Duration::from_secs(10));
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
