"""The real lcm-spy decodes every channel of a running robot and daemon: `tools/lcm-spy` builds the jar of our
types (lcm-gen --java) with the RGB-D image plugin, and a check program on the same classpath decodes each
message exactly as lcm-spy does (`LCMTypeDatabase` by fingerprint, the class's `DataInput` constructor),
with the socket's default receive buffer as lcm-spy has it. Then lcm-spy itself runs under Xvfb, finds the
plugin, and a screenshot of it is taken (`tools/lcm-spy-plugin/lcm-spy.png` is one)."""

import shutil
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHANNELS = {
    "LOOKAROUND_RGBD": "lookaround.rgbd_frame_t",
    "LOOKAROUND_ODOM": "lookaround.odometry_t",
    "LOOKAROUND_DETECTIONS": "lookaround.detections_t",
    "LOOKAROUND_GOAL": "lookaround.goal_t",
    "LOOKAROUND_STATUS": "lookaround.status_t",
    "LOOKAROUND_DISAGREEMENT": "lookaround.disagreement_map_t",
}


def _classpath(tmp_path):
    built = subprocess.run([ROOT / "tools" / "lcm-spy", "--build-only"], capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    cp = subprocess.run(
        [ROOT / "tools" / "lcm-spy", "--print-classpath"], capture_output=True, text=True, check=True
    ).stdout.strip()
    classes = tmp_path / "classes"
    javac = subprocess.run(
        ["javac", "-nowarn", "-cp", cp, "-d", classes, ROOT / "tests" / "transport" / "SpyCheck.java"],
        capture_output=True,
        text=True,
    )
    assert javac.returncode == 0, javac.stderr
    return f"{cp}:{classes}"


def _robot(lookaround_bin, url, steps):
    daemon = subprocess.Popen(
        [str(lookaround_bin), "run", "--url", url, "--seconds", "60", "--log-period-s", "0"],
        stderr=subprocess.DEVNULL,
    )
    time.sleep(0.5)
    sim = subprocess.Popen(
        [str(lookaround_bin), "sim", "--url", url, "--steps", str(steps), "--rate-hz", "10"],
        stderr=subprocess.DEVNULL,
    )
    return daemon, sim


def test_lcm_spy_decodes_every_channel_and_loses_no_frame(lookaround_bin, udpm_url, tmp_path):
    rmem = int(Path("/proc/sys/net/core/rmem_default").read_text())
    assert rmem >= 8 << 20, f"net.core.rmem_default is {rmem}: run tools/bootstrap.sh (it raises it)"
    cp = _classpath(tmp_path)
    check = subprocess.Popen(
        ["java", "-Djava.net.preferIPv4Stack=true", "-cp", cp, "SpyCheck", "decode", udpm_url, "12"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    for line in check.stdout:  # lcm's own start-up lines first
        if line.strip() == "READY":
            break
    daemon, sim = _robot(lookaround_bin, udpm_url, steps=40)
    try:
        assert sim.wait(timeout=60) == 0
        out, _ = check.communicate(timeout=60)
    finally:
        daemon.terminate()
        daemon.wait(timeout=30)
    lines = [line.split() for line in out.splitlines()]
    seen = {w[1]: (w[2], int(w[3]), int(w[4])) for w in lines if w[0] == "channel"}
    for channel, type_name in CHANNELS.items():
        assert channel in seen, (channel, out)
        got_type, decoded, errors = seen[channel]
        assert (got_type, errors) == (type_name, 0), (channel, seen[channel])
        assert decoded > 0
    assert seen["LOOKAROUND_RGBD"][1] == 40, f"every 640x480 frame arrives at the default buffer: {out}"
    rgbd = next(w for w in lines if w[0] == "rgbd")
    assert rgbd[2] == "640x480" and rgbd[3] == rgbd[4], f"the plugin draws the frame's own pixel: {rgbd}"
    assert rgbd[6] == "640x480", "the plugin draws depth"


def test_lcm_spy_itself_finds_the_plugin_under_xvfb(lookaround_bin, udpm_url, tmp_path):
    assert shutil.which("xvfb-run"), "xvfb-run missing: run tools/bootstrap.sh"
    cp = _classpath(tmp_path)
    daemon, sim = _robot(lookaround_bin, udpm_url, steps=60)
    shot = tmp_path / "lcm-spy.png"
    try:
        spy = subprocess.run(
            [
                "xvfb-run",
                "-a",
                "-s",
                "-screen 0 1024x640x24",
                "java",
                "-Djava.net.preferIPv4Stack=true",
                "-cp",
                cp,
                "SpyCheck",
                "screenshot",
                udpm_url,
                "5",
                shot,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        sim.kill()
        daemon.terminate()
        sim.wait()
        daemon.wait(timeout=30)
    assert spy.returncode == 0, spy.stdout + spy.stderr
    assert "Found 1 plugins" in spy.stdout and "lookaround_spy.RgbdFramePlugin" in spy.stdout, spy.stdout
    assert shot.stat().st_size > 2000, "a screenshot of the channel table"
