"""Frames per second that `lookaround-can-odometry` turns into poses on one core, beside its floor: the same
frames decoded by cantools alone (the DBC lookup the driver cannot avoid), and its whole per-frame path
(decode, checks, integration, the odometry_t built and encoded, no socket).

    .venv/bin/python tools/bench/can_decode.py [--frames 100000]
"""

import argparse
import os
import time

import can
import cantools
import lookaround_lcm_types
from lookaround_drivers.can_odometry import REPO, Config, Driver
from lookaround_drivers.wheel_odometry import EncoderFrames, encode

DBC = REPO / "config" / "can" / "lookaround_base.dbc"


class _NoLcm:
    def publish(self, channel, data):
        pass


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100_000)
    n = ap.parse_args().frames
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    message = EncoderFrames(DBC).message
    frames = [
        can.Message(
            arbitration_id=0x101,
            data=encode(message, 13 * k, 12 * k, k),
            is_extended_id=False,
            timestamp=0.01 * k,
        )
        for k in range(n)
    ]
    db = cantools.database.load_file(str(DBC))
    started = time.perf_counter()
    for f in frames:
        db.decode_message(f.arbitration_id, f.data, decode_choices=False, scaling=False)
    floor = n / (time.perf_counter() - started)
    driver = Driver(Config(), _NoLcm(), lookaround_lcm_types.load())
    started = time.perf_counter()
    for f in frames:
        driver.take(f, time.monotonic_ns())
    whole = n / (time.perf_counter() - started)
    assert driver.counters["published"] == n, driver.counters
    print(
        f"{n} frames on one core: cantools decode alone {floor:,.0f} frames/s; "
        f"the driver's whole path {whole:,.0f} frames/s ({whole / floor:.2f} of the floor); "
        f"a base at 100 Hz uses {100 / whole * 100:.2f} % of a core"
    )


if __name__ == "__main__":
    main()
