"""A peer on the real Python `lcm` package (its core is the C library), driven by the Rust transport tests.

Every payload made here is `pattern(size, seed)`: byte i is (31 * i + seed) mod 256, the same formula as
the Rust tests, and every message reported is printed as one JSON line {"channel", "size", "crc32"}.

Subcommands:
  receive        print each message on --channel until --count distinct (size, crc32) pairs were seen
  publish        publish pattern payloads of the given --sizes, --repeat times, --interval s apart
  echo           republish every message from --channel on --out, until --count were echoed
  bench-publish  publish --size byte frames at --hz for --seconds; bytes 0..8 seq, 8..16 send time (ns)
  log-read       print every event of an LCM log read with lcm.EventLog
  decode         decode every message on --channel as --type (from --ppath) and print its fields
"""

import argparse
import importlib
import json
import struct
import sys
import time
import zlib

import lcm
import numpy as np


def pattern(size: int, seed: int) -> bytes:
    return ((np.arange(size, dtype=np.uint64) * 31 + seed) % 256).astype(np.uint8).tobytes()


def report(channel: str, data: bytes, **extra) -> None:
    line = {"channel": channel, "size": len(data), "crc32": zlib.crc32(data) & 0xFFFFFFFF}
    line.update(extra)
    print(json.dumps(line), flush=True)


def ready() -> None:
    print("READY", flush=True)


def cmd_receive(args) -> int:
    lc = lcm.LCM(args.url)
    seen = set()

    def handler(channel, data):
        key = (len(data), zlib.crc32(data))
        if key not in seen:
            seen.add(key)
            report(channel, data)

    lc.subscribe(args.channel, handler)
    ready()
    deadline = time.monotonic() + args.timeout
    while len(seen) < args.count and time.monotonic() < deadline:
        lc.handle_timeout(100)
    return 0 if len(seen) >= args.count else 1


def cmd_publish(args) -> int:
    lc = lcm.LCM(args.url)
    payloads = [pattern(int(s), args.seed) for s in args.sizes.split(",")]
    ready()
    for _ in range(args.repeat):
        for p in payloads:
            lc.publish(args.channel, p)
        time.sleep(args.interval)
    return 0


def cmd_echo(args) -> int:
    lc = lcm.LCM(args.url)
    echoed = 0

    def handler(channel, data):
        nonlocal echoed
        lc.publish(args.out, data)
        echoed += 1
        report(channel, data)

    lc.subscribe(args.channel, handler)
    ready()
    deadline = time.monotonic() + args.timeout
    while echoed < args.count and time.monotonic() < deadline:
        lc.handle_timeout(100)
    return 0 if echoed >= args.count else 1


def cmd_bench_publish(args) -> int:
    lc = lcm.LCM(args.url)
    frame = bytearray(pattern(args.size, 0))
    period = 1.0 / args.hz
    n = int(args.hz * args.seconds)
    ready()
    start = time.monotonic()
    for seq in range(n):
        due = start + seq * period
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        struct.pack_into(">QQ", frame, 0, seq, time.time_ns())
        lc.publish(args.channel, bytes(frame))
    print(json.dumps({"sent": n}), flush=True)
    return 0


def cmd_log_read(args) -> int:
    log = lcm.EventLog(args.path, "r")
    for event in log:
        report(event.channel, event.data, eventnum=event.eventnum, timestamp=event.timestamp)
    return 0


def cmd_decode(args) -> int:
    sys.path.insert(0, args.ppath)
    package, name = args.type.rsplit(".", 1)
    cls = getattr(importlib.import_module(package), name)
    lc = lcm.LCM(args.url)
    done = 0

    def handler(channel, data):
        nonlocal done
        msg = cls.decode(data)
        fields = {}
        for slot in cls.__slots__:
            value = getattr(msg, slot)
            if isinstance(value, (int, float, str, bool)):
                fields[slot] = value
        report(channel, data, fields=fields, reencoded_equal=msg.encode() == data)
        if args.echo:
            lc.publish(args.echo, msg.encode())
        done += 1

    lc.subscribe(args.channel, handler)
    ready()
    deadline = time.monotonic() + args.timeout
    while done < args.count and time.monotonic() < deadline:
        lc.handle_timeout(100)
    return 0 if done >= args.count else 1


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("receive")
    p.add_argument("--url", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--timeout", type=float, default=20.0)
    p.set_defaults(func=cmd_receive)

    p = sub.add_parser("publish")
    p.add_argument("--url", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--sizes", required=True, help="comma-separated payload sizes in bytes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--interval", type=float, default=0.2)
    p.set_defaults(func=cmd_publish)

    p = sub.add_parser("echo")
    p.add_argument("--url", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--timeout", type=float, default=20.0)
    p.set_defaults(func=cmd_echo)

    p = sub.add_parser("bench-publish")
    p.add_argument("--url", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--size", type=int, default=640 * 480 * 5)
    p.add_argument("--hz", type=float, default=30.0)
    p.add_argument("--seconds", type=float, default=30.0)
    p.set_defaults(func=cmd_bench_publish)

    p = sub.add_parser("log-read")
    p.add_argument("path")
    p.set_defaults(func=cmd_log_read)

    p = sub.add_parser("decode")
    p.add_argument("--url", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--type", required=True, help="package.type_t, generated by lcm-gen into --ppath")
    p.add_argument("--ppath", required=True)
    p.add_argument("--echo", default="", help="republish the re-encoded message on this channel")
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--timeout", type=float, default=20.0)
    p.set_defaults(func=cmd_decode)

    args = parser.parse_args()
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
