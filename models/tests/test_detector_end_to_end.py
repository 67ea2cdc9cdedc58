"""Frames from ``lookaround sim`` -> ``lookaround-detect`` -> ``lookaround run``, all over loopback LCM.

No Rust change is needed to put the node in the loop: the simulator and the daemon read their own config
files, so the simulator's synthetic detections go to a channel nobody reads (``[ports.detections]`` in the
sim's file) and the daemon reads ``LOOKAROUND_DETECTIONS``, which only the node publishes. The node runs a
seeded untrained network (class probabilities near 1/7, speckled masks), so this file lowers the node's and
the map's score thresholds to 0 and turns the map's mask erosion off: the test is of the wire and the fusion,
not of the weights. The daemon's
``LOOKAROUND_DISAGREEMENT`` is decoded with the real ``lcm`` and lcm-gen types and must hold objects whose
score vectors are the node's (seven entries, background last).
"""

import os
import subprocess
import time

import lookaround_lcm_types as lcm_types
import torch
from lookaround_models.detector.dataset import write_toml
from lookaround_models.detector.model import DetectorConfig, build_detector, save_weights

URL = f"udpm://239.255.76.67:{7970 + os.getpid() % 8}?ttl=0&recv_buf_size=16777216"


def test_sim_node_daemon(tmp_path, lookaround_bin, lcm_listen, detector_node):
    types = lcm_types.load()
    weights = tmp_path / "detector.pt"
    torch.manual_seed(0)
    config = DetectorConfig(score_thresh=0.0)
    save_weights(weights, build_detector(config), config)
    sim_toml, run_toml = tmp_path / "sim.toml", tmp_path / "run.toml"
    write_toml(
        {
            "lcm": {"url": URL},
            "sim": {"camera": {"width": 160, "height": 120}},
            "ports": {"detections": {"carrier": "lcm", "channel": "LOOKAROUND_SIM_DETECTIONS"}},
        },
        sim_toml,
    )
    write_toml(
        {
            "lcm": {"url": URL},
            "map": {"score_threshold": 0.0, "erosion_px": 1},
            "sync": {"deadline_ns": 5_000_000_000},
            "daemon": {"disagreement_period_s": 1.0},
        },
        run_toml,
    )

    got = lcm_listen(
        URL,
        {
            "LOOKAROUND_DISAGREEMENT": types.disagreement_map_t,
            "LOOKAROUND_DETECTIONS": types.detections_t,
            "LOOKAROUND_STATUS": types.status_t,
            "LOOKAROUND_DETECTOR_STATUS": types.status_t,
        },
    )
    node = detector_node(weights, URL, "--score-threshold", "0.0")
    daemon = subprocess.Popen(
        [str(lookaround_bin), "run", "--config", str(run_toml)], stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 600  # torch's import alone took minutes on a loaded 2-core machine
        while not (got["LOOKAROUND_STATUS"] and got["LOOKAROUND_DETECTOR_STATUS"]):  # both up and subscribed
            assert node.poll() is None and daemon.poll() is None, "the node or the daemon exited at start"
            assert time.monotonic() < deadline, "no status from the node or the daemon"
            time.sleep(0.1)
        sim_cmd = [str(lookaround_bin), "sim", "--config", str(sim_toml)]
        sim = subprocess.run([*sim_cmd, *"--steps 24 --walk spin --rate-hz 1".split()], capture_output=True,
                             text=True, timeout=300)  # fmt: skip
        assert sim.returncode == 0, sim.stderr
        deadline = time.monotonic() + 60
        while not (got["LOOKAROUND_DISAGREEMENT"] and got["LOOKAROUND_DISAGREEMENT"][-1].num_objects > 0):
            assert node.poll() is None, node.stderr.read()
            assert daemon.poll() is None, daemon.stderr.read()
            assert time.monotonic() < deadline, (
                f"no objects in the map ({len(got['LOOKAROUND_DETECTIONS'])} detection messages)"
            )
            time.sleep(0.2)
        d = got["LOOKAROUND_DISAGREEMENT"][-1]
        assert all(o.num_scores == 7 for o in d.objects)
        assert any(o.num_views >= 2 for o in d.objects)
        assert sum(d.disagreement) > 0
        assert got["LOOKAROUND_DETECTIONS"] and all(
            m.detector_name.startswith("lookaround-detect ") for m in got["LOOKAROUND_DETECTIONS"]
        )
    finally:
        daemon.terminate()
        daemon.wait(30)
