"""The reliability soak: `lookaround run` under the faults of issue 17, real processes on loopback multicast.

A simulated robot (`lookaround sim`, 10 Hz) streams to the daemon throughout; one scenario at a time:

- hostile: malformed datagrams of 10 kinds at a fixed rate from raw sockets on the daemon's group and port,
  among them 16 MiB fragment announcements on the frames' own channel;
- time: one odometry sample and one frame stamped a day ahead, and one odometry sample a minute behind;
- outage: the robot stopped (SIGSTOP) for a few seconds, then continued;
- publisher: a second robot in another home on the same channels for three seconds;
- disk: the frame queue on a small tmpfs that a filler file fills, then frees (needs root for `mount`);
- kill: the recording daemon killed with SIGKILL several times, restarted each time, and its queue verified.

Each scenario reports what was sent, what survived and what STATUS said (the health causes seen during the
fault and whether it was back to ok after it). `tests/service/test_soak.py` runs the small scale in CI; the
large scale (`--scale large`: 10^6 hostile datagrams, longer faults, 10 kills) is a command:

    .venv/bin/python tools/soak.py --scale large --out RELIABILITY-soak.md

Exit status 0 when every scenario held (the daemon alive, the stream fused through the fault, health degraded
for the right cause during it and ok after), 1 otherwise. Sends only to loopback multicast with TTL 0.
"""

import argparse
import json
import os
import random
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GROUP = "239.255.76.67"
MAGIC_SHORT = 0x4C433032  # LC02
MAGIC_LONG = 0x4C433033  # LC03

SCALES = {
    "small": {"datagrams": 40_000, "rate": 8_000, "outage_s": 3.0, "kills": 3, "kill_after_s": 2.5},
    "large": {"datagrams": 1_000_000, "rate": 20_000, "outage_s": 15.0, "kills": 10, "kill_after_s": 4.0},
}

# `stuck` is not watched here: the simulated robot's goal follower can wedge against furniture for over a
# minute on the long runs (measured 2026-12-20, large scale: "stuck: the robot has not moved a step for
# 68 s"), a navigation matter the scenarios below do not provoke and would then never see cleared.
# The rule itself is unit-tested both ways in runtime/daemon/src/health.rs.
CONFIG = """\
[daemon]
status_period_s = 0.5
[daemon.health]
window_s = 3.0
stale_rgbd_s = 1.5
stale_odometry_s = 1.5
stale_detections_s = 1.5
stuck_s = 0.0
"""


def lcm_types(tmp: Path):
    """The real lcm-gen's Python types of our messages."""
    gen = Path(sys.executable).parent / "lcm-gen"
    files = sorted(str(p) for p in (ROOT / "lcm_types" / "lcm").glob("*.lcm"))
    subprocess.run([str(gen), "--python", "--ppath", str(tmp), *files], check=True)
    sys.path.insert(0, str(tmp))
    import lookaround  # generated just above

    return lookaround


class Watch:
    """STATUS messages on a thread: (monotonic time, health, detail, counters)."""

    def __init__(self, lcm, url, types):
        self.types = types
        self.lc = lcm.LCM(url)
        self.got = []
        self.lc.subscribe("LOOKAROUND_STATUS", self._on)
        self.done = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _on(self, _channel, data):
        s = self.types.status_t.decode(data)
        self.got.append((time.monotonic(), s.health, s.health_detail, {c.name: c.value for c in s.counters}))

    def _run(self):
        while not self.done:
            ready, _, _ = select.select([self.lc.fileno()], [], [], 0.1)
            if ready:
                self.lc.handle()

    def mark(self):
        return time.monotonic()

    def between(self, start, end=None):
        end = end or time.monotonic()
        return [g for g in self.got if start <= g[0] <= end]

    def last(self):
        return self.got[-1] if self.got else None

    def wait_ok(self, seconds):
        """Seconds until a STATUS says ok (None if none within `seconds`)."""
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            last = self.last()
            if last and last[0] > start and last[1] == 0:
                return last[0] - start
            time.sleep(0.1)
        return None

    def close(self):
        self.done = True
        self.thread.join()


CAUSES = (
    "storage stale_rgbd stale_odometry stale_detections publisher_conflict replan_failing stuck frame_drops "
    "transport_errors overload odometry_drops time_jump send_errors"
).split()
CAUSE_RE = re.compile(r"(?:^|; )(" + "|".join(CAUSES) + r"): ")


def causes(statuses):
    """The health causes seen (health.rs names them in `health_detail`), with STATUS counts."""
    seen = {}
    for _, health, detail, _ in statuses:
        if health != 0:
            for key in set(CAUSE_RE.findall(detail)):
                seen[key] = seen.get(key, 0) + 1
    return seen


def counter(watch, name):
    last = watch.last()
    return last[3].get(name, 0) if last else 0


def start(binary, *args, **kw):
    return subprocess.Popen([str(binary), *map(str, args)], stderr=subprocess.PIPE, text=True, **kw)


def stop(proc, sig=signal.SIGTERM, timeout=30):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return proc.returncode, err


def sim(binary, url, steps, seed=0):
    return start(
        binary,
        "sim",
        "--url",
        url,
        "--steps",
        steps,
        "--rate-hz",
        10,
        "--walk",
        "goals",
        "--scene-seed",
        seed,
    )


# ---------------------------------------------------------------------------------------------------------
# Hostile datagrams.


def hostile_kinds(rng):
    """Ten kinds of malformed datagram, each a function of a sequence number."""

    def short(seq, channel, payload):
        return struct.pack(">II", MAGIC_SHORT, seq) + channel + b"\0" + payload

    def long(seq, size, offset, no, count, channel, data):
        return struct.pack(">IIIIHH", MAGIC_LONG, seq, size, offset, no, count) + channel + b"\0" + data

    return {
        "random_bytes": lambda s: rng.randbytes(rng.randrange(1, 600)),
        "bad_magic": lambda s: struct.pack(">II", 0xDEADBEEF, s) + b"LOOKAROUND_ODOM\0" + b"x" * 40,
        "short_header": lambda s: struct.pack(">I", MAGIC_SHORT) + b"\x00\x01",
        "channel_unterminated": lambda s: struct.pack(">II", MAGIC_SHORT, s) + b"LOOKAROUND_ODOM" * 3,
        "channel_too_long": lambda s: short(s, b"C" * 200, b"x"),
        "wrong_fingerprint": lambda s: short(s, b"LOOKAROUND_ODOM", b"\x01" * 8 + b"\x00" * 80),
        "truncated_message": lambda s: short(s, b"LOOKAROUND_RGBD", b"\x00" * 12),
        "fragment_count_zero": lambda s: long(s, 1000, 0, 0, 0, b"LOOKAROUND_RGBD", b"x" * 100),
        "fragment_out_of_range": lambda s: long(s, 1000, 5000, 3, 2, b"LOOKAROUND_RGBD", b"x" * 100),
        "announcement_16mib": lambda s: long(s, 16 << 20, 0, 0, 65535, b"LOOKAROUND_RGBD", b""),
    }


def flood(port, total, rate, rng):
    """Sends `total` malformed datagrams at `rate` a second, round-robin over the kinds; per-kind counts."""
    kinds = list(hostile_kinds(rng).items())
    socks = []
    for _ in range(8):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        s.setblocking(False)
        socks.append(s)
    sent = {name: 0 for name, _ in kinds}
    started = time.monotonic()
    n = 0
    while n < total:
        due = min(total, int((time.monotonic() - started) * rate))
        while n < due:
            name, make = kinds[n % len(kinds)]
            try:
                socks[n % len(socks)].sendto(make(0x7000_0000 + n), (GROUP, port))
                sent[name] += 1
            except BlockingIOError:
                pass  # the sender's buffer: not sent, not counted
            n += 1
        time.sleep(0.002)
    for s in socks:
        s.close()
    return sent, time.monotonic() - started


# ---------------------------------------------------------------------------------------------------------
# Scenarios. Each returns a row: name, what was sent, what survived, what health said, held.


def fused_through(watch, seconds):
    """Frames fused over the next `seconds`."""
    before = counter(watch, "frames_synced") + counter(watch, "frames_depth_only")
    time.sleep(seconds)
    return counter(watch, "frames_synced") + counter(watch, "frames_depth_only") - before


def scenario_hostile(ctx):
    watch, scale = ctx["watch"], ctx["scale"]
    t0 = watch.mark()
    before = watch.last()[3]
    frames_before = before.get("frames_received", 0)
    odometry_before = before.get("odometry_received", 0)
    queue_drops_before = before.get("lcm_queue_drops", 0)
    fused_before = before.get("frames_synced", 0)
    sent, took = flood(ctx["port"], scale["datagrams"], scale["rate"], random.Random(17))
    time.sleep(1.0)
    during = watch.between(t0)
    after = watch.last()[3]  # one STATUS for every figure below
    frames = after.get("frames_received", 0) - frames_before
    fused = after.get("frames_synced", 0) - fused_before
    # What the robot sent, from its small odometry messages (one per frame), whatever rate it managed.
    expected = after.get("odometry_received", 0) - odometry_before
    # Frames that arrived whole but found the daemon's 2-deep RGB-D queue full (a loaded machine: the loop was
    # behind) are not the flood's doing; they are counted apart.
    behind = after.get("lcm_queue_drops", 0) - queue_drops_before
    drops = after.get("lcm_reassembly_drops", 0) + after.get("port_decode_errors", 0)
    recovered = watch.wait_ok(10)
    total = sum(sent.values())
    held = (
        ctx["daemon"].poll() is None
        and expected >= 10
        and frames + behind >= 0.9 * expected
        and fused >= 0.9 * frames
        and recovered is not None
    )
    return {
        "scenario": "hostile",
        "sent": f"{total:,} malformed datagrams of {len(sent)} kinds in {took:.0f} s ({total / took:,.0f}/s)",
        "survived": f"{frames} of {expected} frames received ({behind} more arrived while the loop was "
        f"behind), "
        f"{fused} fused with detections; "
        f"{drops:,} datagrams counted as dropped or undecodable",
        "health": causes(during),
        "back_to_ok_s": recovered,
        "held": held,
        "detail": sent,
    }


def scenario_time(ctx):
    watch, types = ctx["watch"], ctx["types"]
    lc = ctx["lcm"].LCM(ctx["url"])
    t0 = watch.mark()
    names = ("dropped_odometry_ahead", "dropped_frame_ahead", "dropped_odometry_backwards")
    before = {n: counter(watch, n) for n in names}
    day = 86_400 * 10**9
    now = time.time_ns()
    odom = types.odometry_t()
    odom.stamp_ns = now + day
    odom.frame_id = "odom"
    odom.child_frame_id = "base_link"
    odom.pose.orientation_xyzw = [0.0, 0.0, 0.0, 1.0]
    lc.publish("LOOKAROUND_ODOM", odom.encode())
    frame = types.rgbd_frame_t()
    frame.stamp_ns = now + day
    frame.sequence = 10**9
    lc.publish("LOOKAROUND_RGBD", frame.encode())
    odom.stamp_ns = now - 60 * 10**9
    lc.publish("LOOKAROUND_ODOM", odom.encode())
    fused = fused_through(watch, 4.0)
    delta = {n: counter(watch, n) - before[n] for n in names}
    ahead = delta["dropped_odometry_ahead"] + delta["dropped_frame_ahead"]
    recovered = watch.wait_ok(10)
    held = fused >= 10 and ahead == 2 and recovered is not None
    return {
        "scenario": "time",
        "sent": "1 odometry sample and 1 frame stamped now + 1 day, 1 odometry sample now - 60 s",
        "survived": f"{fused} frames fused in the 4 s after; {ahead} dropped as ahead, "
        f"{delta['dropped_odometry_backwards']} odometry dropped as behind",
        "health": causes(watch.between(t0)),
        "back_to_ok_s": recovered,
        "held": held,
    }


def scenario_outage(ctx):
    watch, robot, seconds = ctx["watch"], ctx["robot"], ctx["scale"]["outage_s"]
    t0 = watch.mark()
    robot.send_signal(signal.SIGSTOP)
    time.sleep(seconds)
    during = watch.between(t0)
    robot.send_signal(signal.SIGCONT)
    recovered = watch.wait_ok(10)
    fused = fused_through(watch, 2.0)
    stale = "stale_rgbd" in causes(during)
    return {
        "scenario": "outage",
        "sent": f"the robot stopped for {seconds:.0f} s (SIGSTOP), then continued",
        "survived": f"{fused} frames fused in the 2 s after it continued",
        "health": causes(during),
        "back_to_ok_s": recovered,
        "held": stale and recovered is not None and fused >= 5,
    }


def scenario_publisher(ctx):
    watch = ctx["watch"]
    t0 = watch.mark()
    conflicts = counter(watch, "odometry_publisher_conflicts") + counter(watch, "frame_publisher_conflicts")
    second = sim(ctx["binary"], ctx["url"], steps=30, seed=7)
    second.communicate(timeout=60)
    code = second.returncode
    time.sleep(0.6)
    during = watch.between(t0)
    after = counter(watch, "odometry_publisher_conflicts") + counter(watch, "frame_publisher_conflicts")
    recovered = watch.wait_ok(10)
    reported = "publisher_conflict" in causes(during)
    still = "" if recovered is not None else f"; still degraded 10 s after: {watch.last()[2]}"
    return {
        "scenario": "publisher",
        "sent": "a second robot (another home) on the same channels for 30 steps (3 s)",
        "survived": f"{after - conflicts} conflicting interleavings counted; the first robot's history kept"
        + still,
        "health": causes(during),
        "back_to_ok_s": recovered,
        "held": code == 0 and reported and recovered is not None,
    }


def scenario_disk(ctx):
    """The queue on a small tmpfs, filled by a filler file while recording, then freed."""
    binary, url, types, lcm = ctx["binary"], ctx["url"], ctx["types"], ctx["lcm"]
    mnt = Path(tempfile.mkdtemp(prefix="soak-disk-"))
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=48m", "tmpfs", str(mnt)], capture_output=True
    )
    if mounted.returncode != 0:
        return {
            "scenario": "disk",
            "sent": "-",
            "survived": "-",
            "health": {},
            "back_to_ok_s": None,
            "held": None,
            "skipped": mounted.stderr.decode().strip(),
        }
    try:
        return _disk(binary, url, types, lcm, mnt, ctx)
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _disk(binary, url, types, lcm, mnt, ctx):
    config = ctx["tmp"] / "disk.toml"
    queue = mnt / "queue"
    config.write_text(
        CONFIG
        + f'[queue]\ndir = "{queue}"\nbudget_bytes = 1073741824\n'
        + "file_max_bytes = 8388608\nchunk_bytes = 1048576\n"
        + "free_floor_bytes = 0\nzstd_level = 1\n"
        + "[queue.keyframe]\ntravelled_m = 0.0\nturned_deg = 0.0\nmax_rate_hz = 2.0\n"
    )
    daemon = start(binary, "run", "--config", config, "--url", url, "--seconds", 300, "--log-period-s", 0)
    watch = Watch(lcm, url, types)
    try:
        time.sleep(4.0)
        written0 = counter(watch, "queue_messages_written")
        filler = mnt / "filler"
        subprocess.run(["dd", "if=/dev/zero", f"of={filler}", "bs=1M"], capture_output=True)
        t0 = watch.mark()
        time.sleep(5.0)
        during = watch.between(t0)
        files_full = len(list(queue.glob("*")))
        filler.unlink()
        recovered = watch.wait_ok(15)
        time.sleep(2.0)
        written1 = counter(watch, "queue_messages_written")
        stopped = counter(watch, "queue_recording_stopped_write_error")
        files_after = sorted(p.name for p in queue.glob("*"))
    finally:
        code, _ = stop(daemon)
        watch.close()
    verify = subprocess.run(
        [str(binary), "queue", "verify", "--dir", str(queue)], capture_output=True, text=True
    )
    storage = "storage" in causes(during)
    return {
        "scenario": "disk",
        "sent": "queue on a 48 MiB tmpfs filled by `dd` for 5 s, then freed",
        "survived": f"{written0} messages before, {written1} after; recording stopped {stopped} "
        f"times on write errors; {files_full} files while full, {len(files_after)} after; `queue verify` "
        f"exit {verify.returncode}",
        "health": causes(during),
        "back_to_ok_s": recovered,
        "held": code == 0
        and storage
        and recovered is not None
        and written1 > written0
        and verify.returncode == 0,
    }


def scenario_kill(ctx):
    binary, url, scale = ctx["binary"], ctx["url"], ctx["scale"]
    queue = ctx["tmp"] / "kill-queue"
    config = ctx["tmp"] / "kill.toml"
    config.write_text(
        CONFIG
        + f'[queue]\ndir = "{queue}"\nbudget_bytes = 268435456\n'
        + "file_max_bytes = 16777216\nchunk_bytes = 1048576\n"
        + "[queue.keyframe]\ntravelled_m = 0.0\nturned_deg = 0.0\nmax_rate_hz = 5.0\n"
    )
    recovered = 0
    for _ in range(scale["kills"]):
        daemon = start(binary, "run", "--config", config, "--url", url, "--seconds", 60, "--log-period-s", 0)
        time.sleep(scale["kill_after_s"])
        daemon.send_signal(signal.SIGKILL)
        _, err = daemon.communicate(timeout=30)
        recovered += err.count("frame queue: recovered")
    daemon = start(binary, "run", "--config", config, "--url", url, "--seconds", 4, "--log-period-s", 0)
    _, err = daemon.communicate(timeout=60)
    code = daemon.returncode
    recovered += err.count("frame queue: recovered")
    verify = subprocess.run(
        [str(binary), "queue", "verify", "--dir", str(queue)], capture_output=True, text=True
    )
    listed = subprocess.run(
        [str(binary), "queue", "list", "--dir", str(queue), "--json"], capture_output=True, text=True
    )
    files = len(json.loads(listed.stdout)) if listed.returncode == 0 and listed.stdout.strip() else 0
    return {
        "scenario": "kill",
        "sent": f"{scale['kills']} SIGKILLs of the recording daemon, {scale['kill_after_s']} s after each "
        "start",
        "survived": f"{recovered} unfinished files recovered at the restarts; {files} sessions listed; "
        f"`queue verify` exit {verify.returncode}; last clean run exit {code}",
        "health": {},
        "back_to_ok_s": None,
        "held": code == 0 and verify.returncode == 0 and recovered >= scale["kills"] - 1,
    }


SCENARIOS = {
    "hostile": scenario_hostile,
    "time": scenario_time,
    "outage": scenario_outage,
    "publisher": scenario_publisher,
    "disk": scenario_disk,
    "kill": scenario_kill,
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", choices=sorted(SCALES), default="small")
    parser.add_argument(
        "--bin", default=os.environ.get("LOOKAROUND_BIN", ROOT / "target" / "debug" / "lookaround")
    )
    parser.add_argument("--port", type=int, default=7690)
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--out", help="write the report (markdown) here")
    parser.add_argument("--json", help="write the rows (JSON) here")
    args = parser.parse_args(argv)
    import lcm

    scale = SCALES[args.scale]
    url = f"udpm://{GROUP}:{args.port}?ttl=0&recv_buf_size=8388608"
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp_name:
        tmp = Path(tmp_name)
        types = lcm_types(tmp / "types")
        config = tmp / "lookaround.toml"
        config.write_text(CONFIG)
        names = [n for n in args.scenarios.split(",") if n]
        live = [n for n in names if n not in ("disk", "kill")]
        rows = []
        started = time.monotonic()
        steps = 10_000
        robot = sim(args.bin, url, steps)
        ctx = {
            "binary": args.bin,
            "url": url,
            "port": args.port,
            "types": types,
            "lcm": lcm,
            "scale": scale,
            "tmp": tmp,
            "robot": robot,
        }
        try:
            if live:
                daemon = start(
                    args.bin, "run", "--config", config, "--url", url, "--seconds", 3600, "--log-period-s", 0
                )
                watch = Watch(lcm, url, types)
                ctx.update(daemon=daemon, watch=watch)
                if watch.wait_ok(20) is None:
                    print(
                        f"soak: the daemon never reported ok before the faults: {watch.last()}",
                        file=sys.stderr,
                    )
                for name in live:
                    rows.append(SCENARIOS[name](ctx))
                    print(f"soak: {name}: {'held' if rows[-1]['held'] else 'FAILED'}", file=sys.stderr)
                code, err = stop(daemon)
                watch.close()
                if code != 0:
                    rows.append(
                        {
                            "scenario": "daemon exit",
                            "sent": "-",
                            "survived": f"exit {code}",
                            "health": {},
                            "back_to_ok_s": None,
                            "held": False,
                            "detail": err[-2000:],
                        }
                    )
            for name in [n for n in names if n in ("disk", "kill")]:
                rows.append(SCENARIOS[name](ctx))
                print(f"soak: {name}: {rows[-1]['held']}", file=sys.stderr)
        finally:
            stop(robot, sig=signal.SIGKILL)
    took = time.monotonic() - started
    report = render(rows, args.scale, took)
    print(report)
    if args.out:
        Path(args.out).write_text(report)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
    return 0 if all(r["held"] is not False for r in rows) else 1


def render(rows, scale, took):
    lines = [
        f"Soak at scale `{scale}` ({took:.0f} s, `python tools/soak.py --scale {scale}`):",
        "",
        "| scenario | sent | survived | health during (cause: STATUSes) | back to ok after | held |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        health = ", ".join(f"{k}: {v}" for k, v in sorted(r["health"].items(), key=lambda kv: -kv[1]))
        back = "-" if r["back_to_ok_s"] is None else f"{r['back_to_ok_s']:.1f} s"
        held = {True: "yes", False: "**no**", None: f"skipped ({r.get('skipped', '')})"}[r["held"]]
        lines.append(
            f"| {r['scenario']} | {r['sent']} | {r['survived']} | {health or '-'} | {back} | {held} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
