"""The frame queue's MCAP files through the official Python `mcap` reader: every message of every file reads,
its schema is the `.lcm` source, its fingerprint is in the channel metadata, and it decodes with the types the
real lcm-gen makes. Also after a crash: the file a killed writer left is recovered on the next start and reads
the same way.

The files come from the crate's example `write_demo` (tools/test.sh builds it with every target)."""

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parent.parent.parent
LCM_SOURCES = {p.read_text() for p in (ROOT / "lcm_types" / "lcm").glob("*.lcm")}


@pytest.fixture(scope="session")
def write_demo() -> Path:
    """The example binary, as `cargo build --workspace --all-targets` leaves it."""
    default = ROOT / "target" / "debug" / "examples" / "write_demo"
    path = Path(os.environ.get("LOOKAROUND_QUEUE_WRITE_DEMO", default))
    if not path.exists():
        pytest.fail(
            f"{path} missing: run `cargo build -p lookaround_queue --example write_demo` "
            "(tools/test.sh does) or set LOOKAROUND_QUEUE_WRITE_DEMO"
        )
    return path


def _run(write_demo, *args):
    return subprocess.run([str(write_demo), *map(str, args)], capture_output=True, text=True, timeout=300)


def _read_all(path, lcm_py_types):
    """(channel, decoded message) of every message in one file, checking what a reader relies on."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path} has no summary"
        assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "lcm"
            assert schema.encoding == "lcm"
            assert schema.data.decode() in LCM_SOURCES
            cls = getattr(lcm_py_types, schema.name.removeprefix("lookaround."))
            fingerprint = int(channel.metadata["fingerprint"], 16)
            assert message.data[:8] == cls._get_packed_fingerprint() == fingerprint.to_bytes(8, "big")
            out.append((channel.topic, cls.decode(message.data)))
        assert len(out) == summary.statistics.message_count
    return out


def test_every_file_reads_and_every_message_decodes(tmp_path, write_demo, lcm_py_types):
    done = _run(write_demo, tmp_path, "--frames", "30", "--noise")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    files = sorted(tmp_path.glob("session-*.mcap"))
    assert len(files) == report["files_rotated"] + 1 >= 2, [f.name for f in files]
    assert not list(tmp_path.glob("*.part"))

    messages = [m for f in files for m in _read_all(f, lcm_py_types)]
    assert len(messages) == report["messages_written"]
    frames = [m for channel, m in messages if channel == "LOOKAROUND_RGBD"]
    assert len(frames) == report["keyframes"]
    for frame in frames:
        assert (frame.width, frame.height) == (640, 480)
        assert len(frame.color_rgb8) == 640 * 480 * 3 and len(frame.depth_z16) == 640 * 480 * 2
    detections = [m for channel, m in messages if channel == "LOOKAROUND_DETECTIONS"]
    assert [d.frame_sequence for d in detections] == [f.sequence for f in frames]
    odometry = [m for channel, m in messages if channel == "LOOKAROUND_ODOM"]
    assert len(odometry) == 30 and odometry[-1].pose.position_m[0] == pytest.approx(0.3 * 29)


def test_a_killed_writer_is_recovered_and_reads(tmp_path, write_demo, lcm_py_types):
    killed = _run(write_demo, tmp_path, "--frames", "30", "--abort-after", "8")
    assert killed.returncode == -signal.SIGABRT, killed.stderr
    parts = list(tmp_path.glob("*.mcap.part"))
    assert len(parts) == 1

    restarted = _run(write_demo, tmp_path, "--frames", "0")
    assert restarted.returncode == 0, restarted.stderr
    assert json.loads(restarted.stdout)["files_recovered"] == 1
    assert not list(tmp_path.glob("*.part")) and not list(tmp_path.glob("*.corrupt"))
    recovered = tmp_path / parts[0].name.removesuffix(".part")
    messages = _read_all(recovered, lcm_py_types)
    frames = [m for channel, m in messages if channel == "LOOKAROUND_RGBD"]
    # 4 MiB chunks hold three 1.5 MB frames: of the eight written, the chunks finished before the kill stay.
    assert 3 <= len(frames) < 8
    assert [f.sequence for f in frames] == list(range(0, 2 * len(frames), 2))
