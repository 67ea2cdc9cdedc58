"""`lookaround run` as systemd runs it: READY=1 on the notify socket once started, WATCHDOG=1 from its loop,
SIGHUP applies what may change and names what it refused (against what runs: a file changed back refuses
nothing), a bad file changes nothing, SIGTERM says
STOPPING=1 and exits cleanly. The socket is a real AF_UNIX datagram socket, as systemd's is; a manager that
stops reading it (its queue full) must not stall the daemon."""

import signal
import socket
import subprocess
import threading
import time

import lcm

CONFIG = """\
[daemon]
status_period_s = 1.0
[map]
budget_bytes = 33554432
"""


class Manager:
    """The service manager's end of the notify socket: collects every datagram on a thread."""

    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.1)
        self.got = []
        self.reading = threading.Event()
        self.reading.set()
        self.done = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.done:
            if not self.reading.is_set():
                time.sleep(0.05)
                continue
            try:
                self.got.append(self.sock.recv(4096).decode().splitlines())
            except TimeoutError:
                pass

    def since(self, n):
        """Datagrams after the first `n`, as lists of lines."""
        return self.got[n:]

    def close(self):
        self.done = True
        self.thread.join()
        self.sock.close()


def _statuses(url, lcm_py_types, seconds):
    """STATUS messages received within `seconds`."""
    got = []
    lc = lcm.LCM(url)
    lc.subscribe("LOOKAROUND_STATUS", lambda _c, data: got.append(lcm_py_types.status_t.decode(data)))
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        lc.handle_timeout(max(1, int(left * 1000)))
    return got


def test_ready_watchdog_reload_and_stop(lookaround_bin, lcm_py_types, udpm_url, tmp_path):
    manager = Manager(tmp_path / "notify")
    config = tmp_path / "lookaround.toml"
    config.write_text(CONFIG)
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "400000", "PATH": "/usr/bin:/bin"}
    daemon = subprocess.Popen(
        [
            str(lookaround_bin),
            "run",
            "--config",
            config,
            "--url",
            udpm_url,
            "--seconds",
            "60",
            "--log-period-s",
            "0",
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        time.sleep(2.0)
        first = manager.since(0)
        assert first and "READY=1" in first[0] and any(line.startswith("STATUS=") for line in first[0]), first
        # WATCHDOG=1 at half the 0.4 s period while the loop turns, with the one-line health as STATUS.
        fed = [d for d in first[1:] if "WATCHDOG=1" in d]
        assert len(fed) >= 5, first
        assert all(any(line.startswith("STATUS=") for line in d) for d in fed)

        # A manager that stops reading: the daemon goes on (STATUS keeps coming at 1 Hz).
        manager.reading.clear()
        before = _statuses(udpm_url, lcm_py_types, 3.2)
        assert 2 <= len(before) <= 5, "STATUS at 1 Hz"
        manager.reading.set()
        time.sleep(0.3)

        # SIGHUP: the STATUS period is reloadable, the map budget (allocated at start) is not.
        config.write_text(
            CONFIG.replace("status_period_s = 1.0", "status_period_s = 0.2").replace("33554432", "16777216")
        )
        mark = len(manager.got)
        daemon.send_signal(signal.SIGHUP)
        after = _statuses(udpm_url, lcm_py_types, 2.0)
        notes = manager.since(mark)
        reloading = [i for i, d in enumerate(notes) if "RELOADING=1" in d]
        assert reloading and any(x.startswith("MONOTONIC_USEC=") for x in notes[reloading[0]]), notes
        assert any("READY=1" in d for d in notes[reloading[0] :]), notes
        assert len(after) >= 7, f"STATUS at 5 Hz after the reload: {len(after)}"
        counters = {c.name: c.value for c in after[-1].counters}
        assert counters["config_reloads"] == 1 and counters["config_reloads_failed"] == 0
        assert after[-1].map_budget_bytes == 33554432, "the refused budget kept its running value"

        # A file that does not parse changes nothing and is counted.
        config.write_text("[daemon]\nstatus_period_z = 1.0\n")
        daemon.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        late = _statuses(udpm_url, lcm_py_types, 1.0)
        assert len(late) >= 3, "still at 5 Hz"
        counters = {c.name: c.value for c in late[-1].counters}
        assert counters["config_reloads"] == 1 and counters["config_reloads_failed"] == 1
        assert daemon.poll() is None

        # Back to the original file: compared with what runs (the budget never changed), nothing is refused.
        config.write_text(CONFIG)
        daemon.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        back = _statuses(udpm_url, lcm_py_types, 2.5)
        assert 1 <= len(back) <= 4, "STATUS at 1 Hz again"
        counters = {c.name: c.value for c in back[-1].counters}
        assert counters["config_reloads"] == 2

        mark = len(manager.got)
        daemon.send_signal(signal.SIGTERM)
        _, err = daemon.communicate(timeout=30)
        assert daemon.returncode == 0, err
        time.sleep(0.3)
        assert any("STOPPING=1" in d for d in manager.since(mark)), manager.since(mark)
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.communicate()
        manager.close()
    assert "systemd watchdog every 0.4 s" in err
    assert "applied: daemon.status_period_s; refused (restart to change): map.budget_bytes" in err, err
    assert "status_period_z" in err and "keeping the running configuration" in err, err
    assert "applied: daemon.status_period_s; refused (restart to change): none" in err, err
