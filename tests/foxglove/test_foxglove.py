"""`lookaround foxglove` and `queue export --foxglove` against the readers Foxglove users have.

One simulated robot (`lookaround sim` + `lookaround run` over loopback multicast) runs for 4 s while the real
`lcm-logger` records it and `lookaround foxglove` bridges it to a WebSocket client in this process that speaks
Foxglove's protocol (`foxglove.sdk.v1`: serverInfo, advertise, subscribe, binary message data). Every payload
is decoded with Foxglove's own compiled protobuf schemas (`foxglove-schemas-protobuf`) and compared with what
the logger recorded. The log is then converted to MCAP, and a frame-queue session made from it exported, and
both files read with the official `mcap` reader (CRCs checked) and its protobuf decoder
(`mcap-protobuf-support`).
"""

import asyncio
import base64
import json
import re
import signal
import struct
import subprocess
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

import lcm
import numpy as np
import pytest
import websockets
from foxglove_schemas_protobuf import (
    CameraCalibration_pb2,
    FrameTransforms_pb2,
    Grid_pb2,
    ImageAnnotations_pb2,
    Log_pb2,
    Odometry_pb2,
    PoseInFrame_pb2,
    PosesInFrame_pb2,
    RawImage_pb2,
    SceneEntityDeletion_pb2,
    SceneUpdate_pb2,
)
from google.protobuf import descriptor_pb2
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

STEPS = 40
# Foxglove's schema name -> its official message class.
OFFICIAL = {
    "foxglove.RawImage": RawImage_pb2.RawImage,
    "foxglove.CameraCalibration": CameraCalibration_pb2.CameraCalibration,
    "foxglove.FrameTransforms": FrameTransforms_pb2.FrameTransforms,
    "foxglove.Odometry": Odometry_pb2.Odometry,
    "foxglove.PoseInFrame": PoseInFrame_pb2.PoseInFrame,
    "foxglove.PosesInFrame": PosesInFrame_pb2.PosesInFrame,
    "foxglove.ImageAnnotations": ImageAnnotations_pb2.ImageAnnotations,
    "foxglove.Grid": Grid_pb2.Grid,
    "foxglove.SceneUpdate": SceneUpdate_pb2.SceneUpdate,
    "foxglove.Log": Log_pb2.Log,
}


def _official_fields(name):
    return [(f.name, f.number, f.type) for f in OFFICIAL[name].DESCRIPTOR.fields]


def _schema_fields(name, schema: bytes):
    """The fields of message `name` in a FileDescriptorSet as a channel carries it."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema)
    for file in files.file:
        for message in file.message_type:
            if f"{file.package}.{message.name}" == name:
                return [(f.name, f.number, f.type) for f in message.field]
    raise AssertionError(f"{name} not in its own schema")


class FoxgloveClient(threading.Thread):
    """Connects to ws://127.0.0.1:port as the Foxglove app does, subscribes to every channel the server
    advertises and keeps each message as (topic, log time, decoded official message or JSON)."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.port = port
        self.channels = {}
        self.messages = []
        self.server_info = None
        self.stop = threading.Event()
        self.error = None

    def run(self):
        try:
            asyncio.run(self._run())
        except Exception as e:  # reported by the test, not lost in the thread
            self.error = e

    async def _run(self):
        uri = f"ws://127.0.0.1:{self.port}"
        async with websockets.connect(uri, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            subscriptions = {}
            retries = 0
            while not self.stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "serverInfo":
                        self.server_info = op
                    elif op["op"] == "advertise":
                        subscribe = []
                        for channel in op["channels"]:
                            self.channels[channel["id"]] = channel
                            sid = len(subscriptions) + 1
                            subscriptions[sid] = channel
                            subscribe.append({"id": sid, "channelId": channel["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscribe}))
                    elif op["op"] == "status" and op["message"].startswith("Unknown channel ID: "):
                        # A channel created while this client connected can be advertised before the server
                        # accepts subscriptions to it (1 run in 8 lost every colour image so): ask again.
                        channel_id = int(op["message"].rsplit(" ", 1)[1])
                        again = [
                            {"id": sid, "channelId": c["id"]}
                            for sid, c in subscriptions.items()
                            if c["id"] == channel_id
                        ]
                        if again and retries < 20:
                            retries += 1
                            await asyncio.sleep(0.05)
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": again}))
                    continue
                assert frame[0] == 1, f"binary opcode {frame[0]}"
                sid, log_time = struct.unpack_from("<IQ", frame, 1)
                channel = subscriptions[sid]
                payload = frame[13:]
                if channel["encoding"] == "protobuf":
                    decoded = OFFICIAL[channel["schemaName"]].FromString(payload)
                else:
                    decoded = json.loads(payload)
                self.messages.append((channel["topic"], log_time, decoded))


def _log_events(path, lcm_py_types):
    """Every event of an LCM log as (channel, timestamp µs, decoded with the real lcm-gen's types)."""
    types = {
        t._get_packed_fingerprint(): t
        for t in (
            lcm_py_types.rgbd_frame_t,
            lcm_py_types.odometry_t,
            lcm_py_types.detections_t,
            lcm_py_types.goal_t,
            lcm_py_types.disagreement_map_t,
            lcm_py_types.status_t,
        )
    }
    out = []
    for event in lcm.EventLog(str(path), "r"):
        t = types.get(event.data[:8])
        if t is not None:
            out.append((event.channel, event.timestamp, t.decode(event.data)))
    return out


@pytest.fixture(scope="module")
def robot(lookaround_bin, tmp_path_factory, lcm_py_types, udpm_urls):
    """The 4 s robot run: the logger's log, and what the WebSocket client received."""
    url = udpm_urls()
    tmp = tmp_path_factory.mktemp("robot")
    log = tmp / "robot.lcmlog"
    # The real lcm-logger, not the venv's Python wrapper: the wrapper runs it as a child, so a signal to the
    # wrapper ended the wrapper and left the logger running after the tests.
    logger = subprocess.Popen([str(Path(lcm.LCM_BIN_DIR) / "lcm-logger"), f"--lcm-url={url}", "-q", str(log)])
    bridge = subprocess.Popen(
        [str(lookaround_bin), "foxglove", "--url", url, "--bind", "127.0.0.1:0", "--seconds", "60"],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = bridge.stdout.readline()
    port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", line).group(1))
    client = FoxgloveClient(port)
    client.start()
    deadline = time.monotonic() + 10
    while client.server_info is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert client.server_info is not None, f"no serverInfo from {line!r}: {client.error}"
    daemon = subprocess.Popen(
        [str(lookaround_bin), "run", "--url", url, "--seconds", "60", "--log-period-s", "0"],
        stderr=subprocess.DEVNULL,
    )
    time.sleep(0.5)
    sim = subprocess.run(
        [str(lookaround_bin), "sim", "--url", url, "--steps", str(STEPS), "--rate-hz", "10"],
        stderr=subprocess.DEVNULL,
        timeout=60,
    )
    assert sim.returncode == 0
    time.sleep(1.0)  # the daemon's last goal and status, the bridge's last messages
    client.stop.set()
    client.join(timeout=10)
    # SIGTERM, not SIGINT: started from a background job (as CI may run us), children inherit SIGINT ignored,
    # and lcm-logger keeps that (it stopped only on SIGTERM there).
    for p in (daemon, logger, bridge):
        p.send_signal(signal.SIGTERM)
    for p in (daemon, logger, bridge):
        p.wait(timeout=30)
    summary = bridge.stdout.read()
    assert client.error is None, client.error
    return {"log": log, "client": client, "summary": summary, "events": _log_events(log, lcm_py_types)}


def test_the_live_bridge_serves_every_channel_in_foxglove_schemas(robot):
    client, events = robot["client"], robot["events"]
    topics = {c["topic"]: c for c in client.channels.values()}
    for topic in (
        "/LOOKAROUND_RGBD/color",
        "/LOOKAROUND_RGBD/depth",
        "/LOOKAROUND_RGBD/calibration",
        "/LOOKAROUND_ODOM/odometry",
        "/LOOKAROUND_ODOM/pose",
        "/LOOKAROUND_ODOM/path",
        "/LOOKAROUND_DETECTIONS/annotations",
        "/LOOKAROUND_GOAL/goal",
        "/LOOKAROUND_GOAL/path",
        "/LOOKAROUND_DISAGREEMENT/disagreement",
        "/LOOKAROUND_DISAGREEMENT/explored",
        "/LOOKAROUND_DISAGREEMENT/objects",
        "/LOOKAROUND_STATUS",
        "/LOOKAROUND_STATUS/log",
        "/tf",
    ):
        assert topic in topics, f"{topic} not advertised: {sorted(topics)}"
    for channel in topics.values():
        if channel["encoding"] == "protobuf":
            # The advertised schema is Foxglove's own: same fields, numbers and types as the official one.
            assert channel["schemaEncoding"] == "protobuf"
            schema = base64.b64decode(channel["schema"])
            name = channel["schemaName"]
            assert _schema_fields(name, schema) == _official_fields(name)
        else:
            assert channel["encoding"] == "json", channel

    # Every colour and depth image is the frame the logger recorded with the same stamp, pixel for pixel.
    frames = {m.stamp_ns: m for ch, _, m in events if ch == "LOOKAROUND_RGBD"}
    assert len(frames) == STEPS
    by_topic = defaultdict(list)
    for topic, _, msg in client.messages:
        by_topic[topic].append(msg)
    colour, depth = by_topic["/LOOKAROUND_RGBD/color"], by_topic["/LOOKAROUND_RGBD/depth"]
    # The first frame of a channel goes out before the client can subscribe to it; no other may be lost.
    assert len(colour) >= STEPS - 1 and len(depth) >= STEPS - 1, (len(colour), len(depth))
    for image, encoding, field in [(m, "rgb8", "color_rgb8") for m in colour] + [
        (m, "16UC1", "depth_z16") for m in depth
    ]:
        frame = frames[image.timestamp.seconds * 10**9 + image.timestamp.nanos]
        assert (image.width, image.height, image.encoding) == (frame.width, frame.height, encoding)
        assert image.step * image.height == len(image.data)
        assert image.data == bytes(getattr(frame, field))
        assert image.frame_id == frame.frame_id

    # Goals and their paths, the maps as grids: the same numbers as the log's.
    goals = defaultdict(list)  # a replan without a new frame repeats the stamp
    for ch, _, m in events:
        if ch == "LOOKAROUND_GOAL":
            goals[m.stamp_ns].append(m)
    assert goals and by_topic["/LOOKAROUND_GOAL/goal"] and by_topic["/LOOKAROUND_GOAL/path"]
    for pose in by_topic["/LOOKAROUND_GOAL/goal"]:
        same = goals[pose.timestamp.seconds * 10**9 + pose.timestamp.nanos]
        assert (pose.pose.position.x, pose.pose.position.y) in [(g.x_m, g.y_m) for g in same]
    for path in by_topic["/LOOKAROUND_GOAL/path"]:
        same = goals[path.timestamp.seconds * 10**9 + path.timestamp.nanos]
        waypoints = [(p.position.x, p.position.y) for p in path.poses]
        assert waypoints in [[tuple(w) for w in g.path_xy_m] for g in same]
    maps = {m.stamp_ns: m for ch, _, m in events if ch == "LOOKAROUND_DISAGREEMENT"}
    grids = by_topic["/LOOKAROUND_DISAGREEMENT/disagreement"]
    assert grids
    for grid in grids:
        m = maps[grid.timestamp.seconds * 10**9 + grid.timestamp.nanos]
        assert grid.column_count == m.size_cells and grid.row_stride == 4 * m.size_cells
        assert (grid.pose.position.x, grid.pose.position.y) == tuple(m.origin_xy_m)
        assert grid.cell_size.x == m.resolution_m
        cells = np.frombuffer(grid.data, "<f4")
        np.testing.assert_array_equal(cells, np.asarray(m.disagreement, np.float32))
    scenes = by_topic["/LOOKAROUND_DISAGREEMENT/objects"]
    last = maps[max(maps)]
    assert len(scenes[-1].entities) == last.num_objects
    # Each update replaces the last: delete all, then the current objects.
    assert scenes[-1].deletions[0].type == SceneEntityDeletion_pb2.SceneEntityDeletion.Type.Value("ALL")

    # STATUS as JSON with every counter by name (its health Log goes out on changes only: see the MCAP test).
    status = by_topic["/LOOKAROUND_STATUS"]
    assert status and "frames_fused" in status[-1] and status[-1]["counters"][0]["name"]
    assert "0 not our types" not in robot["summary"] and "foxglove:" in robot["summary"]


def _read_mcap(path):
    """Every message of an MCAP file through the official reader (chunk CRCs checked) and its protobuf
    decoder; JSON channels parsed. Returns the summary and per topic the decoded messages."""
    protobuf = DecoderFactory()
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.chunk_indexes, "no chunk index: readers cannot seek"
        out = defaultdict(list)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
                assert schema is None
            else:
                assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
                assert schema.name in OFFICIAL
                assert _schema_fields(schema.name, schema.data) == _official_fields(schema.name)
                decoded = protobuf.decoder_for(channel.message_encoding, schema)(message.data)
                # The official class reads the same fields from the same bytes.
                official = OFFICIAL[schema.name].FromString(message.data)
                assert MessageToDict(official) == MessageToDict(decoded)
            out[channel.topic].append((message.log_time, decoded))
    return summary, out


def test_a_log_converts_to_an_mcap_of_well_known_schemas(robot, lookaround_bin, tmp_path):
    out = tmp_path / "robot.mcap"
    done = subprocess.run(
        [str(lookaround_bin), "foxglove", "--url", robot["log"], "--mcap", out],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "skipped" not in done.stdout, done.stdout
    summary, topics = _read_mcap(out)
    events = robot["events"]
    counts = Counter(ch for ch, _, _ in events)
    # One Foxglove message per LCM message on every per-message topic, at the log's own times.
    for topic, channel in [
        ("/LOOKAROUND_RGBD/color", "LOOKAROUND_RGBD"),
        ("/LOOKAROUND_RGBD/depth", "LOOKAROUND_RGBD"),
        ("/LOOKAROUND_ODOM/odometry", "LOOKAROUND_ODOM"),
        ("/LOOKAROUND_DETECTIONS/annotations", "LOOKAROUND_DETECTIONS"),
        ("/LOOKAROUND_GOAL/goal", "LOOKAROUND_GOAL"),
        ("/LOOKAROUND_DISAGREEMENT/disagreement", "LOOKAROUND_DISAGREEMENT"),
        ("/LOOKAROUND_STATUS", "LOOKAROUND_STATUS"),
    ]:
        assert len(topics[topic]) == counts[channel], topic
        log_times = [t for ch, t, _ in events if ch == channel]
        assert [t for t, _ in topics[topic]] == [t * 1000 for t in log_times], topic
    frames = [m for ch, _, m in events if ch == "LOOKAROUND_RGBD"]
    for (_, image), frame in zip(topics["/LOOKAROUND_RGBD/color"], frames, strict=True):
        assert image.data == bytes(frame.color_rgb8)
    calibration = topics["/LOOKAROUND_RGBD/calibration"][0][1]
    f0 = frames[0]
    assert list(calibration.K) == [f0.fx_px, 0, f0.cx_px, 0, f0.fy_px, f0.cy_px, 0, 0, 1]
    # Detections: one outline per box, at the box's corners.
    detections = [m for ch, _, m in events if ch == "LOOKAROUND_DETECTIONS"]
    for (_, notes), d in zip(topics["/LOOKAROUND_DETECTIONS/annotations"], detections, strict=True):
        assert len(notes.points) == d.num_detections == len(notes.texts)
        for outline, det in zip(notes.points, d.detections, strict=True):
            x0, y0, x1, y1 = (np.float32(v) for v in det.box_xyxy_px)
            assert [(p.x, p.y) for p in outline.points] == [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    # The odometry path: bounded, published about once a second of log time, ending at the last pose.
    odometry = [m for ch, _, m in events if ch == "LOOKAROUND_ODOM"]
    paths = topics["/LOOKAROUND_ODOM/path"]
    assert 1 <= len(paths) <= 2 + (events[-1][1] - events[0][1]) / 1e6
    assert summary.statistics.message_count == sum(len(v) for v in topics.values())
    # The daemon's health as a Log line when it changes: the first STATUS says it.
    first_status = next(m for ch, _, m in events if ch == "LOOKAROUND_STATUS")
    health = topics["/LOOKAROUND_STATUS/log"]
    assert health and health[0][1].message.startswith("health ")
    assert health[0][1].message in ("health ok", f"health ok: {first_status.health_detail}")
    assert odometry and paths[-1][1].poses


def test_a_queue_session_exports_to_foxglove(robot, lookaround_bin, tmp_path):
    queue = tmp_path / "queue"
    config = tmp_path / "lookaround.toml"
    keep_every_frame = "[queue.keyframe]\ntravelled_m = 0.0\nturned_deg = 0.0\nmax_rate_hz = 1000.0\n"
    config.write_text(f'[queue]\ndir = "{queue}"\n{keep_every_frame}')
    run = subprocess.run(
        [str(lookaround_bin), "run", "--config", config, "--url", robot["log"]],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    keyframes, snapshots = map(int, re.search(r"(\d+) keyframes, (\d+) map snapshots", run.stderr).groups())
    assert keyframes > 0 and snapshots > 0
    out = tmp_path / "session.mcap"
    done = subprocess.run(
        [str(lookaround_bin), "queue", "export", "--dir", queue, "--foxglove", out],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    _, topics = _read_mcap(out)
    colour = [t for t in topics if t.endswith("/color")]
    assert len(colour) == 1 and len(topics[colour[0]]) == keyframes
    [objects] = [t for t in topics if t.endswith("/objects")]
    assert len(topics[objects]) == snapshots
    # The last snapshot's objects as boxes, each of positive size, labelled with a class name.
    scene = topics[objects][-1][1]
    assert scene.entities
    for entity in scene.entities:
        [cube] = entity.cubes
        assert min(cube.size.x, cube.size.y, cube.size.z) > 0
        assert entity.texts[0].text and not entity.texts[0].text.startswith("class ")
    # A second export onto the same file is refused with the reason, the first file untouched.
    again = subprocess.run(
        [str(lookaround_bin), "queue", "export", "--dir", queue, "--foxglove", out],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert again.returncode != 0 and "must not exist" in again.stderr
    assert _read_mcap(out)[1].keys() == topics.keys()


def test_bad_arguments_are_refused_with_the_fix(lookaround_bin, tmp_path):
    def run(*args):
        return subprocess.run(
            [str(lookaround_bin), "foxglove", *map(str, args)], capture_output=True, text=True, timeout=60
        )

    bad = run("--url", "memq://", "--bind", "localhost")
    assert bad.returncode == 1 and "is not HOST:PORT" in bad.stderr, bad.stderr
    bad = run("--url", "memq://", "--bind", "127.0.0.1:99999")
    assert bad.returncode == 1 and "not a number from 0 to 65535" in bad.stderr, bad.stderr
    taken = tmp_path / "taken.mcap"
    taken.write_bytes(b"someone's file")
    bad = run("--url", "memq://", "--mcap", taken)
    assert bad.returncode == 1 and "must not exist" in bad.stderr, bad.stderr
    assert taken.read_bytes() == b"someone's file"
