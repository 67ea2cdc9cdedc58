"""The command line never surprises: negative numbers reach their own check, errors are said once with no
backtrace, a reader that leaves a pipe ends the command quietly, plain log paths work where a `file://` URL
does, a filter that matches nothing says so, wire limits are checked when the file is read, a relative
model path names the directory it is relative to, the binary protocol is not written to a terminal, and
`lookaround config` prints the shipped file and checks one."""

import os
import pty
import subprocess

import pytest


def _run(lookaround_bin, *args, cwd=None, env=None, stdout=subprocess.PIPE):
    return subprocess.run(
        [str(lookaround_bin), *map(str, args)],
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        cwd=cwd,
        env=env,
    )


@pytest.fixture(scope="module")
def log(lookaround_bin, tmp_path_factory):
    """A short log the simulator recorded."""
    path = tmp_path_factory.mktemp("log") / "sim.lcmlog"
    made = _run(
        lookaround_bin,
        "sim",
        "--steps",
        12,
        "--walk",
        "spin",
        "--rate-hz",
        0,
        "--url",
        f"file://{path}?mode=w",
    )
    assert made.returncode == 0, made.stderr
    return path


def test_negative_numbers_reach_their_own_check(lookaround_bin):
    steps = _run(lookaround_bin, "sim", "--steps", "-1")
    assert steps.returncode == 2 and "invalid value '-1' for '--steps <STEPS>'" in steps.stderr, steps.stderr
    assert "unexpected argument" not in steps.stderr
    for args in (
        ["replay", "--speed", "-1", "x.lcmlog"],
        ["run", "--seconds", "-2"],
        ["sim", "--rate-hz", "nan"],
    ):
        bad = _run(lookaround_bin, *args)
        assert bad.returncode == 2 and "is not a finite number >= 0" in bad.stderr, (args, bad.stderr)


def test_an_error_is_said_once_without_a_backtrace(lookaround_bin, tmp_path):
    env = {**os.environ, "RUST_BACKTRACE": "1"}
    missing = _run(lookaround_bin, "run", "--config", tmp_path / "nope.toml", env=env)
    assert missing.returncode == 1
    err = missing.stderr
    assert err.startswith("error: cannot read config"), err
    assert err.count("No such file or directory") == 1, err
    assert "backtrace" not in err.lower(), err


def test_a_reader_that_leaves_ends_the_command_quietly(lookaround_bin, log):
    spy = subprocess.Popen(
        [str(lookaround_bin), "spy", "--url", str(log), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    first = spy.stdout.readline()
    spy.stdout.close()  # as `| head -1` does
    _, err = spy.communicate(timeout=60)
    assert first.startswith(b"{"), first
    assert spy.returncode == 0, err
    assert b"Broken pipe" not in err and b"panicked" not in err, err


def test_plain_log_paths_work_where_urls_do(lookaround_bin, log, tmp_path):
    spy = _run(lookaround_bin, "spy", "--url", log, "--json")
    assert spy.returncode == 0, spy.stderr
    assert spy.stdout.count("LOOKAROUND_RGBD") == 12
    mapped = _run(lookaround_bin, "map", "--input", log, "--snapshot-dir", tmp_path / "snap")
    assert mapped.returncode == 0, mapped.stderr
    assert (tmp_path / "snap" / "objects.json").exists()


def test_a_filter_that_matches_nothing_says_so(lookaround_bin, log):
    replay = _run(lookaround_bin, "replay", "--speed", 0, "--channels", "NOPE", "--url", "memq://", log)
    assert replay.returncode == 1
    assert '--channels "NOPE" matched none of the input\'s channels' in replay.stderr, replay.stderr
    assert "LOOKAROUND_RGBD" in replay.stderr
    spy = _run(lookaround_bin, "spy", "--url", log, "--channel", "NOPE")
    assert spy.returncode == 0
    assert 'no message on a channel matching --channel "NOPE"' in spy.stderr, spy.stderr


def test_wire_limits_are_checked_when_the_file_is_read(lookaround_bin, tmp_path):
    config = tmp_path / "long.toml"
    config.write_text(f'[ports.status]\ncarrier = "lcm"\nchannel = "{"S" * 70}"\n')
    run = _run(lookaround_bin, "run", "--config", config, "--seconds", 1)
    assert run.returncode == 1
    assert "ports.status.channel" in run.stderr and "(70 bytes)" in run.stderr and "63 bytes" in run.stderr


def test_a_relative_model_path_names_its_directory(lookaround_bin, tmp_path):
    run = _run(lookaround_bin, "run", "--policy", "onnx", "--seconds", 1, cwd=tmp_path)
    assert run.returncode == 1
    assert "models/policies/untrained.onnx" in run.stderr
    assert f"relative path is taken from the working directory, {tmp_path}" in run.stderr, run.stderr


def test_the_gym_protocol_is_not_written_to_a_terminal(lookaround_bin):
    parent, child = pty.openpty()
    try:
        gym = _run(lookaround_bin, "gym", stdout=child)
    finally:
        os.close(child)
        os.close(parent)
    assert gym.returncode == 1
    assert "binary protocol" in gym.stderr and "stdout is a terminal" in gym.stderr, gym.stderr


def test_the_demo_talks_on_the_url_it_is_given(lookaround_bin, udpm_url, tmp_path):
    import select

    import lcm

    lc = lcm.LCM(udpm_url)
    got = []
    lc.subscribe("LOOKAROUND_STATUS", lambda _c, data: got.append(data))
    demo = subprocess.Popen(
        [
            str(lookaround_bin),
            "demo",
            "--url",
            udpm_url,
            "--carrier",
            "udpm",
            "--steps",
            "40",
            "--out-dir",
            str(tmp_path / "demo"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    while demo.poll() is None:
        if select.select([lc.fileno()], [], [], 0.1)[0]:
            lc.handle()
    out, err = demo.communicate()
    assert demo.returncode == 0, err
    assert udpm_url in out, out
    assert got, "STATUS heard on the given URL"
    bad = _run(lookaround_bin, "demo", "--url", "memq://", "--steps", 1, "--out-dir", tmp_path / "x")
    assert bad.returncode == 1 and "needs a udpm:// URL" in bad.stderr, bad.stderr


def test_config_prints_the_shipped_file_and_checks_one(lookaround_bin, tmp_path):
    import tomllib
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[2] / "config" / "lookaround.toml"
    printed = _run(lookaround_bin, "config")
    assert printed.returncode == 0, printed.stderr
    assert printed.stdout == shipped.read_text()
    parsed = tomllib.loads(printed.stdout)  # a TOML reader other than ours takes it
    assert parsed["daemon"]["replan_steps"] == 40 and "queue" not in parsed
    good = _run(lookaround_bin, "config", "--check", shipped)
    assert good.returncode == 0 and good.stdout.strip().endswith(": ok"), good.stderr
    # The other shipped simulator configuration reads too (every key known, every value in range).
    calibrated = shipped.with_name("sim-detector-learned-B.toml")
    good = _run(lookaround_bin, "config", "--check", calibrated)
    assert good.returncode == 0 and good.stdout.strip().endswith(": ok"), good.stderr
    bad_file = tmp_path / "bad.toml"
    bad_file.write_text("[map]\nvoxel_size_m = 0.0\n")
    bad = _run(lookaround_bin, "config", "--check", bad_file)
    assert bad.returncode == 1 and "voxel_size_m" in bad.stderr and bad.stdout == "", bad.stderr
