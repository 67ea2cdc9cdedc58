"""Fixtures of the models/ tests: our binary (as tools/test.sh's cargo build leaves it) and a small camera.

Everything runs the real binary and the real libraries; a missing one is a failure that says how to get it.
"""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _binary(name: str) -> Path:
    return ROOT / "target" / "debug" / name


@pytest.fixture(scope="session")
def lookaround_bin() -> Path:
    """The debug `lookaround` binary (or $LOOKAROUND_BIN)."""
    path = Path(os.environ.get("LOOKAROUND_BIN", _binary("lookaround")))
    if not path.exists():
        pytest.fail(f"{path} missing: run `cargo build --workspace --all-targets` (tools/test.sh does)")
    return path


@pytest.fixture(scope="session")
def evaluate_bin() -> Path:
    """The policy crate's `evaluate` example: the daemon's tract runner on inputs from a file."""
    path = ROOT / "target" / "debug" / "examples" / "evaluate"
    if not path.exists():
        pytest.fail(f"{path} missing: run `cargo build --workspace --all-targets` (tools/test.sh does)")
    return path


@pytest.fixture(scope="session")
def small_config(tmp_path_factory) -> Path:
    """A 160 x 120 camera (same field of view), so an episode in the debug build takes seconds."""
    path = tmp_path_factory.mktemp("config") / "small.toml"
    path.write_text("[sim.camera]\nwidth = 160\nheight = 120\n")
    return path


@pytest.fixture
def lcm_listen():
    """``listen(url, {channel: lcm-gen type})``: a dict channel -> decoded messages, filled by a thread
    with the real ``lcm`` until the test ends."""
    import threading

    import lcm

    stops = []

    def listen(url: str, channels: dict) -> dict[str, list]:
        lc = lcm.LCM(url)
        got: dict[str, list] = {c: [] for c in channels}
        for channel, kind in channels.items():
            lc.subscribe(channel, lambda c, data, kind=kind: got[c].append(kind.decode(data)))
        stop = threading.Event()

        def pump():
            while not stop.is_set():
                lc.handle_timeout(50)

        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        stops.append((stop, thread))
        return got

    yield listen
    for stop, thread in stops:
        stop.set()
        thread.join()


@pytest.fixture
def detector_node():
    """``start(weights, url, *flags)``: a ``lookaround-detect`` child (``python -m``, this checkout's code),
    terminated when the test ends."""
    import subprocess
    import sys

    children = []

    def start(weights: Path, url: str, *flags: str) -> "subprocess.Popen":
        node_cmd = [sys.executable, "-m", "lookaround_models.detector.node", "--weights", str(weights)]
        child = subprocess.Popen([*node_cmd, "--url", url, *flags], stderr=subprocess.PIPE, text=True)
        children.append(child)
        return child

    yield start
    for child in children:
        child.terminate()
        child.wait(30)
