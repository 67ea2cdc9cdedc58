//! The UDP multicast provider: sockets, the send path and the receive thread.
//!
//! Sockets are set up as the C library does on Linux: the receive socket is bound to the group's port with
//! SO_REUSEADDR and SO_REUSEPORT (so any number of LCM processes share it) and joins the group on the
//! interface the kernel's multicast route selects (`224.0.0.0/4 dev lo` on a single host); the send socket
//! has IP_MULTICAST_LOOP on, so a process receives what it publishes, and IP_MULTICAST_TTL from the URL.

use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use socket2::{Domain, Protocol, SockAddr, Socket, Type};

use crate::error::LcmError;
use crate::reassembly::{Outcome, Reassembler, ReassemblyConfig, ReassemblyStats};
use crate::subscription::{Dispatcher, ReceivedMessage};
use crate::url::UdpmUrl;
use crate::wire;

/// How often the receive thread looks at its stop flag while the network is quiet.
const STOP_POLL: Duration = Duration::from_millis(50);

/// What the kernel granted for the receive buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecvBuffer {
    /// Bytes asked for with `recv_buf_size` (0 when not asked).
    pub requested_bytes: usize,
    /// What `getsockopt(SO_RCVBUF)` reports afterwards. Linux reports twice the usable size and caps a plain
    /// SO_RCVBUF at `2 × net.core.rmem_max`; SO_RCVBUFFORCE (root only) lifts the cap.
    pub granted_bytes: usize,
    /// Whether SO_RCVBUFFORCE was needed and worked.
    pub forced: bool,
}

#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub messages_published: AtomicU64,
    pub datagrams_sent: AtomicU64,
    pub bytes_published: AtomicU64,
    pub recv_errors: AtomicU64,
    pub reassembly: Mutex<ReassemblyStats>,
}

#[derive(Debug)]
struct Sender {
    socket: Socket,
    seqno: u32,
}

/// A live udpm provider.
#[derive(Debug)]
pub(crate) struct Udpm {
    sender: Mutex<Sender>,
    destination: SockAddr,
    counters: Arc<Counters>,
    recv_buffer: RecvBuffer,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn io_error(what: &'static str) -> impl FnOnce(io::Error) -> LcmError {
    move |source| LcmError::Io { what, source }
}

impl Udpm {
    pub(crate) fn open(
        url: &UdpmUrl,
        reassembly: ReassemblyConfig,
        dispatcher: Arc<Dispatcher>,
    ) -> Result<Self, LcmError> {
        let mut reassembler = Reassembler::new(reassembly)?;
        let group = SocketAddrV4::new(url.group, url.port);

        let recv = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
            .map_err(io_error("creating the udpm receive socket"))?;
        recv.set_reuse_address(true)
            .map_err(io_error("setting SO_REUSEADDR"))?;
        recv.set_reuse_port(true)
            .map_err(io_error("setting SO_REUSEPORT"))?;
        let recv_buffer = set_recv_buffer(&recv, url.recv_buf_size_bytes)?;
        recv.bind(&SocketAddr::V4(SocketAddrV4::new(url.group, url.port)).into())
            .map_err(io_error("binding the udpm receive socket to the group's port"))?;
        recv.join_multicast_v4(&url.group, &Ipv4Addr::UNSPECIFIED)
            .map_err(io_error(
                "joining the multicast group (is there a route for 224.0.0.0/4?)",
            ))?;
        recv.set_read_timeout(Some(STOP_POLL))
            .map_err(io_error("setting the receive timeout"))?;
        let recv: UdpSocket = recv.into();

        let send = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
            .map_err(io_error("creating the udpm send socket"))?;
        send.set_multicast_ttl_v4(u32::from(url.ttl))
            .map_err(io_error("setting IP_MULTICAST_TTL"))?;
        send.set_multicast_loop_v4(true)
            .map_err(io_error("setting IP_MULTICAST_LOOP"))?;

        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let counters = Arc::clone(&counters);
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name(format!("lcm-udpm-{}", url.port))
                .spawn(move || receive_loop(&recv, &mut reassembler, &dispatcher, &counters, &stop))
                .map_err(io_error("starting the udpm receive thread"))?
        };
        Ok(Self {
            sender: Mutex::new(Sender {
                socket: send,
                seqno: 0,
            }),
            destination: SocketAddr::V4(group).into(),
            counters,
            recv_buffer,
            stop,
            thread: Some(thread),
        })
    }

    pub(crate) fn publish(&self, channel: &str, payload: &[u8]) -> Result<(), LcmError> {
        // One lock for the whole message: fragments stay contiguous and sequence numbers unique.
        let mut sender = self.sender.lock().unwrap_or_else(PoisonError::into_inner);
        let datagrams = wire::datagrams(sender.seqno, channel, payload)?;
        // Spent even if a send fails below, so a half-sent message never shares its number with the next.
        sender.seqno = sender.seqno.wrapping_add(1);
        let mut sent = 0u64;
        for part in datagrams {
            let nul = [0u8];
            let mut slices = [
                io::IoSlice::new(part.header()),
                io::IoSlice::new(&[]),
                io::IoSlice::new(&[]),
                io::IoSlice::new(part.data),
            ];
            if part.has_channel() {
                slices[1] = io::IoSlice::new(part.channel);
                slices[2] = io::IoSlice::new(&nul);
            }
            let written = sender
                .socket
                .send_to_vectored(&slices, &self.destination)
                .map_err(io_error("sending a udpm datagram"))?;
            if written != part.len() {
                return Err(LcmError::Io {
                    what: "sending a udpm datagram",
                    source: io::Error::new(
                        io::ErrorKind::WriteZero,
                        format!("{written} of {} bytes sent", part.len()),
                    ),
                });
            }
            sent += 1;
        }
        drop(sender);
        self.counters.messages_published.fetch_add(1, Ordering::Relaxed);
        self.counters.datagrams_sent.fetch_add(sent, Ordering::Relaxed);
        self.counters
            .bytes_published
            .fetch_add(payload.len() as u64, Ordering::Relaxed);
        Ok(())
    }

    pub(crate) fn counters(&self) -> &Counters {
        &self.counters
    }

    pub(crate) fn recv_buffer(&self) -> RecvBuffer {
        self.recv_buffer
    }
}

impl Drop for Udpm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            // A panic in the receive thread has already been reported on stderr; nothing to add.
            let _ = thread.join();
        }
    }
}

fn set_recv_buffer(socket: &Socket, requested: Option<usize>) -> Result<RecvBuffer, LcmError> {
    let Some(requested_bytes) = requested else {
        let granted_bytes = socket.recv_buffer_size().map_err(io_error("reading SO_RCVBUF"))?;
        return Ok(RecvBuffer {
            requested_bytes: 0,
            granted_bytes,
            forced: false,
        });
    };
    socket
        .set_recv_buffer_size(requested_bytes)
        .map_err(io_error("setting SO_RCVBUF"))?;
    let mut granted_bytes = socket.recv_buffer_size().map_err(io_error("reading SO_RCVBUF"))?;
    let mut forced = false;
    // Linux doubles the request for its bookkeeping and reports the doubled value, so a buffer the kernel
    // did not cap reads back as at least twice the request.
    if granted_bytes < requested_bytes.saturating_mul(2) {
        // Above net.core.rmem_max only CAP_NET_ADMIN may go (SO_RCVBUFFORCE); without it keep what we have.
        let size = i32::try_from(requested_bytes).unwrap_or(i32::MAX) as usize;
        if nix::sys::socket::setsockopt(socket, nix::sys::socket::sockopt::RcvBufForce, &size).is_ok() {
            forced = true;
            granted_bytes = socket.recv_buffer_size().map_err(io_error("reading SO_RCVBUF"))?;
        }
    }
    Ok(RecvBuffer {
        requested_bytes,
        granted_bytes,
        forced,
    })
}

fn now_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

fn receive_loop(
    socket: &UdpSocket,
    reassembler: &mut Reassembler,
    dispatcher: &Dispatcher,
    counters: &Counters,
    stop: &AtomicBool,
) {
    // One datagram buffer, one byte longer than any legal datagram so an oversized one shows as such.
    let mut buf = vec![0u8; wire::MAX_DATAGRAM_BYTES + 1];
    while !stop.load(Ordering::Relaxed) {
        let (len, source) = match socket.recv_from(&mut buf) {
            Ok(got) => got,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) =>
            {
                continue;
            }
            Err(_) => {
                counters.recv_errors.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        };
        let recv_time_us = now_us();
        let mut wanted = |channel: &str| dispatcher.wants(channel);
        let message = match reassembler.push_from(source, &buf[..len], &mut wanted) {
            Outcome::Short { channel, payload, .. } => Some(ReceivedMessage {
                channel: channel.into(),
                payload: payload.into(),
                recv_time_us,
            }),
            Outcome::Complete(m) => Some(ReceivedMessage {
                channel: m.channel.into(),
                payload: m.payload.into(),
                recv_time_us,
            }),
            Outcome::Pending | Outcome::NotWanted | Outcome::Dropped(_) => None,
        };
        *counters.reassembly.lock().unwrap_or_else(PoisonError::into_inner) = *reassembler.stats();
        if let Some(message) = message {
            dispatcher.dispatch(&message, false);
        }
    }
}

/// Why this host cannot run LCM over loopback multicast.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "multicast on loopback is not set up: {problem}. As root, run:\n    ip link set lo multicast on\n    ip route add 224.0.0.0/4 dev lo"
)]
pub struct LoopbackSetupError {
    /// What is missing.
    pub problem: String,
}

/// Checks that `lo` has MULTICAST and that 224.0.0.0/4 is routed to it (what LCM on one host needs).
pub fn check_loopback_multicast() -> Result<(), LoopbackSetupError> {
    let read = |path: &str| {
        std::fs::read_to_string(path).map_err(|e| LoopbackSetupError {
            problem: format!("cannot read {path} ({e})"),
        })
    };
    check_loopback_tables(&read("/sys/class/net/lo/flags")?, &read("/proc/net/route")?)
}

/// [`check_loopback_multicast`] over the contents of `/sys/class/net/lo/flags` and `/proc/net/route`.
pub fn check_loopback_tables(lo_flags: &str, proc_net_route: &str) -> Result<(), LoopbackSetupError> {
    const IFF_MULTICAST: u32 = 0x1000;
    let flags = u32::from_str_radix(lo_flags.trim().trim_start_matches("0x"), 16).map_err(|_| {
        LoopbackSetupError {
            problem: format!("unreadable lo flags {:?}", lo_flags.trim()),
        }
    })?;
    if flags & IFF_MULTICAST == 0 {
        return Err(LoopbackSetupError {
            problem: "interface lo has no MULTICAST flag".to_owned(),
        });
    }
    // Columns: Iface Destination Gateway Flags RefCnt Use Metric Mask ...; addresses as the kernel holds
    // them (network order read as a little-endian word), in hex.
    let group = u32::from(crate::url::DEFAULT_GROUP).swap_bytes();
    let routed_to_lo = proc_net_route.lines().skip(1).any(|line| {
        let cols: Vec<&str> = line.split_whitespace().collect();
        let hex = |i: usize| cols.get(i).and_then(|c| u32::from_str_radix(c, 16).ok());
        match (cols.first(), hex(1), hex(7)) {
            (Some(&"lo"), Some(dest), Some(mask)) => mask != 0 && group & mask == dest & mask,
            _ => false,
        }
    });
    if !routed_to_lo {
        return Err(LoopbackSetupError {
            problem: "no route sends 224.0.0.0/4 to lo".to_owned(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;

    const HEADER: &str =
        "Iface\tDestination\tGateway \tFlags\tRefCnt\tUse\tMetric\tMask\t\tMTU\tWindow\tIRTT\n";
    const DEFAULT_VIA_ETH0: &str = "eth0\t00000000\t010200C0\t0003\t0\t0\t0\t00000000\t0\t0\t0\n";
    const MULTICAST_ON_LO: &str = "lo\t000000E0\t00000000\t0001\t0\t0\t0\t000000F0\t0\t0\t0\n";

    #[test]
    fn multicast_route_on_lo_passes() {
        let routes = format!("{HEADER}{DEFAULT_VIA_ETH0}{MULTICAST_ON_LO}");
        assert_eq!(
            check_loopback_tables("0x9\n", &routes).map_err(|e| e.problem),
            Err("interface lo has no MULTICAST flag".to_owned())
        );
        assert!(check_loopback_tables("0x1009\n", &routes).is_ok());
    }

    #[test]
    fn missing_route_names_the_fix() {
        let routes = format!("{HEADER}{DEFAULT_VIA_ETH0}");
        let message = check_loopback_tables("0x1009", &routes).unwrap_err().to_string();
        assert!(message.contains("ip route add 224.0.0.0/4 dev lo"), "{message}");
        assert!(message.contains("ip link set lo multicast on"), "{message}");
    }

    #[test]
    fn instances_can_be_shared_between_threads() {
        fn shareable<T: Send + Sync>() {}
        shareable::<crate::Lcm>();
        shareable::<crate::Subscription>();
    }
}
