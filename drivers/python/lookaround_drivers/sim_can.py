"""``lookaround-sim-can``: the simulated robot's motion as its base's CAN encoder frames, so that the wheel
odometry driver can be tested end to end: ``lookaround sim`` → CAN → ``lookaround-can-odometry`` →
``LOOKAROUND_ODOM`` → ``lookaround run``.

Run the simulator with its odometry on another channel (``[ports.odometry] channel = "SIM_TRUTH_ODOM"``):
this process reads those poses, turns each step's motion into left and right wheel travel along one arc
(:func:`lookaround_drivers.wheel_odometry.wheel_travel`, the inverse of the driver's integration) for the
base of the driver's own config (``[base]``), and sends ``WHEEL_ENCODERS`` frames of the DBC at ``--rate-hz``
(50, as a motor controller would) with the cumulative counts, the rolling counter and the checksum. Counts
carry their fractional ticks from step to step, so quantisation never accumulates. A step's motion goes out
in the first frame after it: the simulator moves in jumps (0.25 m per forward step), which the driver takes
only with ``max_wheel_speed_m_s`` at least 0.25 m per frame interval (12.5 m/s at 50 Hz); its tick-jump rule
is tested on its own.

It stops when the simulator has been silent for ``--idle-exit-s`` after its first pose, or on SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import select
import signal
import sys
import time
from pathlib import Path

from lookaround_drivers.can_odometry import DEFAULT_CONFIG, REPO, Config
from lookaround_drivers.wheel_odometry import EncoderFrames, encode, wheel_travel


def _yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def run(args: argparse.Namespace) -> int:
    import can
    import lcm
    import lookaround_lcm_types

    config = Config.load(args.config)
    interface = args.interface or config.can.interface
    channel = args.channel or config.can.channel
    dbc = Path(config.can.dbc)
    frames = EncoderFrames(dbc if dbc.is_absolute() else REPO / dbc, config.can.message)
    base = config.base
    types = lookaround_lcm_types.load()
    lc = lcm.LCM(args.url) if args.url else lcm.LCM()
    poses: list[tuple[float, float, float]] = []
    lc.subscribe(args.truth_channel, lambda _c, data: poses.append(_pose(types.odometry_t.decode(data))))
    bus = can.Bus(interface=interface, channel=channel, **config.can.options)
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    print(
        f"lookaround-sim-can: poses from {args.truth_channel} as {config.can.message} frames on {interface} "
        f"{channel} at {args.rate_hz} Hz",
        file=sys.stderr,
    )
    ticks = [0.0, 0.0]  # cumulative, fractional
    counter = sent = 0
    last_pose = None
    last_heard = None
    period = 1.0 / args.rate_hz
    due = time.monotonic()
    try:
        while not stopping:
            wait = max(0.0, due - time.monotonic())
            if select.select([lc.fileno()], [], [], wait)[0]:
                lc.handle()
                last_heard = time.monotonic()
                continue
            for pose in poses:
                if last_pose is not None:
                    left, right = wheel_travel(base, *last_pose, *pose)
                    ticks[0] += left / base.metres_per_tick
                    ticks[1] += right / base.metres_per_tick
                last_pose = pose
            poses.clear()
            if last_pose is not None:
                data = encode(frames.message, round(ticks[0]), round(ticks[1]), counter)
                bus.send(can.Message(arbitration_id=frames.message.frame_id, data=data, is_extended_id=False))
                counter, sent = counter + 1, sent + 1
            due += period
            if last_heard is not None and time.monotonic() - last_heard > args.idle_exit_s:
                break
    finally:
        bus.shutdown()
    print(f"lookaround-sim-can: stopped; {sent} frames sent", file=sys.stderr)
    return 0


def _pose(m) -> tuple[float, float, float]:
    return m.pose.position_m[0], m.pose.position_m[1], _yaw(m.pose.orientation_xyzw)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lookaround-sim-can",
        description="The simulated robot's motion as wheel-encoder CAN frames, for lookaround-can-odometry.",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG if DEFAULT_CONFIG.exists() else None,
        help="the driver's config: [can] (bus, DBC) and [base] (geometry) are used",
    )
    p.add_argument("--interface", help="python-can interface, overriding [can] interface")
    p.add_argument("--channel", help="CAN channel, overriding [can] channel")
    p.add_argument("--url", help="LCM URL the simulator publishes on")
    p.add_argument("--truth-channel", default="SIM_TRUTH_ODOM", help="the simulator's odometry channel")
    p.add_argument("--rate-hz", type=float, default=50.0, help="frames per second on the bus")
    p.add_argument(
        "--idle-exit-s", type=float, default=2.0, help="stop after the simulator is silent this long"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.rate_hz) and args.rate_hz > 0):
        print(
            f"lookaround-sim-can: error: --rate-hz {args.rate_hz}: expected a number above 0", file=sys.stderr
        )
        return 2
    try:
        return run(args)
    except (ValueError, OSError) as e:
        print(f"lookaround-sim-can: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
