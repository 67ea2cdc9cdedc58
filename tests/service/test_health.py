"""Health as STATUS says it, with real processes over loopback multicast: a daemon with no input is
degraded (stale inputs), becomes ok while a simulated robot publishes, goes stale again when the robot
stops, and reports a second robot publishing on the same channels as a conflicting publisher, clearing a
window after it leaves. Every rule is also tested alone in `runtime/daemon/src/health.rs`."""

import select
import signal
import subprocess
import time

import lcm

CONFIG = """\
[daemon]
status_period_s = 0.5
[daemon.health]
window_s = 3.0
stale_rgbd_s = 1.5
stale_odometry_s = 1.5
stale_detections_s = 1.5
"""


class Statuses:
    """STATUS messages as they arrive, decoded, with their arrival time."""

    def __init__(self, url, types):
        self.lc = lcm.LCM(url)
        self.types = types
        self.got = []
        self.lc.subscribe("LOOKAROUND_STATUS", lambda _c, data: self.got.append((time.monotonic(), data)))

    def wait_for(self, predicate, seconds):
        """The first STATUS from now on for which `predicate` holds, or None after `seconds`."""
        start = len(self.got)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ready, _, _ = select.select([self.lc.fileno()], [], [], 0.1)
            if ready:
                self.lc.handle()
            for _, data in self.got[start:]:
                status = self.types.status_t.decode(data)
                if predicate(status):
                    return status
            start = len(self.got)
        return None


def _sim(lookaround_bin, url, steps, seed=0):
    return subprocess.Popen(
        [
            str(lookaround_bin),
            "sim",
            "--url",
            url,
            "--steps",
            str(steps),
            "--rate-hz",
            "10",
            "--walk",
            "goals",
            "--scene-seed",
            str(seed),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )


def test_health_follows_its_causes_both_ways(lookaround_bin, lcm_py_types, udpm_url, tmp_path):
    ok, degraded = lcm_py_types.status_t.HEALTH_OK, lcm_py_types.status_t.HEALTH_DEGRADED
    config = tmp_path / "lookaround.toml"
    config.write_text(CONFIG)
    statuses = Statuses(udpm_url, lcm_py_types)
    daemon = subprocess.Popen(
        [str(lookaround_bin), "run", "--config", config, "--url", udpm_url, "--seconds", "120"],
        stderr=subprocess.PIPE,
        text=True,
    )
    sims = []
    try:
        # No input at all: not ok, and it says which inputs and since when.
        s = statuses.wait_for(lambda s: s.health == degraded, 10)
        assert s is not None and "no rgbd message since start" in s.health_detail, s and s.health_detail
        assert "no odometry message since start" in s.health_detail

        # A robot publishes: ok while it does.
        sims.append(_sim(lookaround_bin, udpm_url, steps=250))
        s = statuses.wait_for(lambda s: s.health == ok, 12)
        assert s is not None, "ok while the robot publishes"
        assert s.health_detail == "ok" and s.frames_fused > 0

        # A second robot on the same channels, in another home, its stamps a second or so behind the first's
        # (within the reordering tolerance): a conflicting publisher, not late messages.
        sims.append(_sim(lookaround_bin, udpm_url, steps=30, seed=7))
        s = statuses.wait_for(lambda s: "second publisher" in s.health_detail, 10)
        assert s is not None and s.health == degraded, "the second publisher is reported"
        counters = {c.name: c.value for c in s.counters}
        assert counters["odometry_publisher_conflicts"] + counters["frame_publisher_conflicts"] > 0, counters
        _, err = sims[1].communicate(timeout=30)
        assert sims[1].returncode == 0, err

        # It left: ok again within a window, the first robot still publishing.
        s = statuses.wait_for(lambda s: s.health == ok, 8)
        assert s is not None, "ok again a window after the second publisher left"
        assert sims[0].poll() is None, "the first robot was still publishing"

        # The robot stops: stale again, and it says for how long.
        _, err = sims[0].communicate(timeout=60)
        assert sims[0].returncode == 0, err
        s = statuses.wait_for(lambda s: s.health == degraded, 6)
        assert s is not None and "no rgbd message for" in s.health_detail, s and s.health_detail
    finally:
        for sim in sims:
            if sim.poll() is None:
                sim.kill()
                sim.communicate()
        daemon.send_signal(signal.SIGTERM)
        _, daemon_err = daemon.communicate(timeout=30)
    assert daemon.returncode == 0, daemon_err
