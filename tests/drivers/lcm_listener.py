"""What a driver under test publishes: decoded LCM messages by channel, handled while it runs."""

import select
import time

import lcm


class Listener:
    """Decoded LCM messages by channel, as they arrive (subscribed before the driver starts)."""

    def __init__(self, url, channels):
        self.lc = lcm.LCM(url)
        self.got = {c: [] for c in channels}
        for channel, cls in channels.items():
            sub = self.lc.subscribe(channel, lambda ch, data, cls=cls: self.got[ch].append(cls.decode(data)))
            sub.set_queue_capacity(100_000)  # LCM's default keeps 30 unhandled messages per subscription

    def pump(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if select.select([self.lc.fileno()], [], [], 0.05)[0]:
                self.lc.handle()

    def until_exit(self, proc, seconds=30.0, then=0.5):
        """Handles messages while ``proc`` runs (at most ``seconds``), then for ``then`` seconds more."""
        end = time.monotonic() + seconds
        while proc.poll() is None and time.monotonic() < end:
            self.pump(0.1)
        self.pump(then)
