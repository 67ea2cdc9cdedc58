"""The reliability soak (`tools/soak.py`) at its small scale: every scenario holds — hostile datagrams,
stamps a day ahead, an outage, a second publisher, a full disk on a tmpfs this test mounts, SIGKILLs while
recording — with the daemon alive, the stream fused through each fault, health degraded for the right
cause and ok after it. The large scale is a command (RELIABILITY.md)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_soak_scenario_holds_at_small_scale(lookaround_bin, tmp_path, udpm_url):
    port = udpm_url.split(":")[2].split("?")[0]
    rows = tmp_path / "rows.json"
    run = subprocess.run(
        [sys.executable, ROOT / "tools" / "soak.py", "--scale", "small", "--port", port, "--json", rows],
        env={"LOOKAROUND_BIN": str(lookaround_bin), "PATH": "/usr/sbin:/usr/bin:/sbin:/bin"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    got = {r["scenario"]: r for r in json.loads(rows.read_text())}
    assert set(got) == {"hostile", "time", "outage", "publisher", "disk", "kill"}, got
    assert all(r["held"] is True for r in got.values()), run.stdout
    assert "transport_errors" in got["hostile"]["health"], got["hostile"]
    assert "stale_rgbd" in got["outage"]["health"]
    assert "publisher_conflict" in got["publisher"]["health"]
    assert "storage" in got["disk"]["health"]
