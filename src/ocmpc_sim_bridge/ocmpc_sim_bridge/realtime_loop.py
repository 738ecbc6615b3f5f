"""A fixed-rate loop on its own thread: the simulated robot's clock.

The Sawyer's joint states arrive at 100 Hz whatever the camera does; in the bridge one Kinect hd
frame with sensor noise takes ~0.5 s to render, which on the executor's thread stalled the physics
and /joint_states past the push executor's 0.5 s staleness limit (most pushes of a held-out hd
demo were not executed). On this thread `tick(dt_s)` keeps time while frames render (MuJoCo and
numpy release the GIL). A late tick is handed the time it missed, at most `max_catch_up_s`, so the
physics stays in real time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class RealTimeLoop:
    def __init__(self, period_s: float, tick: Callable[[float], None],
                 on_error: Callable[[BaseException], None] | None = None,
                 max_catch_up_s: float = 0.1) -> None:
        if period_s <= 0 or max_catch_up_s < period_s:
            raise ValueError(f"need 0 < period_s <= max_catch_up_s, got {period_s}, "
                             f"{max_catch_up_s}")
        self.period_s, self.max_catch_up_s = period_s, max_catch_up_s
        self._tick, self._on_error = tick, on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="realtime_loop", daemon=True)
        self.ticks, self.late_ticks = 0, 0  # late: handed more than one period

    def start(self) -> RealTimeLoop:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join()

    def _run(self) -> None:
        last = time.monotonic()
        deadline = last + self.period_s
        while not self._stop.wait(max(0.0, deadline - time.monotonic())):
            now = time.monotonic()
            dt = min(now - last, self.max_catch_up_s)
            last, deadline = now, deadline + self.period_s
            if deadline <= now:  # behind: the missed time went into dt, not into extra ticks
                deadline = now + self.period_s
            self.ticks += 1
            self.late_ticks += dt > 1.5 * self.period_s
            try:
                self._tick(dt)
            except Exception as exc:  # noqa: BLE001 - the robot's clock must not die silently
                if self._on_error is None or self._stop.is_set():
                    continue
                self._on_error(exc)
