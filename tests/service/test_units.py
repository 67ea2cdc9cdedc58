"""The systemd units in config/systemd/ through the real `systemd-analyze`: `verify` accepts them with the
binaries where the units expect them, and `security` rates the sandbox of each service."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent.parent
UNITS = ROOT / "config" / "systemd"
SERVICES = [
    "lookaround.service",
    "lookaround-detect.service",
    "lookaround-nightly.service",
    "lookaround-can-odometry.service",
    "lookaround-realsense.service",
]
ALL_UNITS = [*SERVICES, "lookaround-nightly.timer"]


@pytest.fixture(scope="module")
def system_root(lookaround_bin, tmp_path_factory):
    """An image root holding systemd's own units, our units, and the executables our units name."""
    if shutil.which("systemd-analyze") is None:
        pytest.fail("systemd-analyze missing: tools/bootstrap.sh installs the `systemd` package")
    root = tmp_path_factory.mktemp("root")
    shutil.copytree("/usr/lib/systemd", root / "usr/lib/systemd", symlinks=True)
    (root / "etc/systemd/system").mkdir(parents=True)
    for unit in ALL_UNITS:
        shutil.copy(UNITS / unit, root / "etc/systemd/system" / unit)
    venv_bin = ROOT / ".venv" / "bin"
    for source, target in [
        (lookaround_bin, "usr/local/bin/lookaround"),
        (venv_bin / "lookaround-detect", "opt/lookaround/venv/bin/lookaround-detect"),
        (venv_bin / "lookaround-nightly", "opt/lookaround/venv/bin/lookaround-nightly"),
        (venv_bin / "lookaround-can-odometry", "opt/lookaround/venv/bin/lookaround-can-odometry"),
        (venv_bin / "lookaround-realsense", "opt/lookaround/venv/bin/lookaround-realsense"),
        ("/bin/kill", "bin/kill"),
        ("/bin/systemctl", "bin/systemctl"),
    ]:
        (root / target).parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(Path(source).resolve(), root / target)
        except OSError:
            shutil.copy(source, root / target)
    return root


def test_systemd_analyze_verify_accepts_the_units(system_root):
    done = subprocess.run(
        ["systemd-analyze", "verify", f"--root={system_root}", *ALL_UNITS],
        capture_output=True,
        text=True,
        timeout=120,
    )
    # verify prints (and still exits 0 on) unknown keys and misplaced settings: silence is the pass.
    assert done.returncode == 0 and done.stdout == done.stderr == "", done.stdout + done.stderr


@pytest.mark.parametrize(
    ("service", "at_most"),
    [
        ("lookaround.service", 2.0),
        ("lookaround-detect.service", 2.0),
        ("lookaround-nightly.service", 1.0),
        ("lookaround-can-odometry.service", 2.0),
        ("lookaround-realsense.service", 2.0),
    ],
)
def test_systemd_analyze_security_rates_the_sandbox(system_root, service, at_most):
    done = subprocess.run(
        ["systemd-analyze", "security", "--offline=true", f"--root={system_root}", service],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    found = re.search(rf"Overall exposure level for {re.escape(service)}: ([0-9.]+)", done.stdout)
    assert found, done.stdout
    # 0 is a sealed box, 10 an unsandboxed root service; systemd calls < 2 "OK" and < 1 "SAFE".
    assert float(found[1]) <= at_most, done.stdout
