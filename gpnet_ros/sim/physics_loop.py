"""PhysicsLoop: one thread owns a PyBullet world (PyBullet is not thread-safe). It runs the
commands queued by other threads one at a time and, between them, steps the idle world; the
world's step callback calls ``pace()``, which holds simulated time to ``real_time_factor`` x wall
time (``idle_real_time_factor`` while idle, so a held world leaves the CPU to other processes)."""
from __future__ import annotations

import queue
import threading
import time
from typing import Any, Callable


class Stopping(RuntimeError):
    """Raised from a step when the loop stops, to end a running command at once."""


class PhysicsLoop:
    """``step()`` advances the idle world one control period; ``sim_time()`` reads its clock (s).
    Real-time factors: 0 = unpaced; an idle factor of 0 means the running one."""

    def __init__(self, step: Callable[[], None], sim_time: Callable[[], float], real_time_factor: float,
                 idle_real_time_factor: float = 0.0, name: str = "physics") -> None:
        rtf, idle = float(real_time_factor), float(idle_real_time_factor)
        self.real_time_factor = rtf
        self.idle_real_time_factor = rtf if idle <= 0 else (min(idle, rtf) if rtf > 0 else idle)
        self._step, self._sim_time, self._name = step, sim_time, name
        self._commands: queue.Queue = queue.Queue()
        self._running = True
        self._thread: threading.Thread | None = None
        self.idle = False
        self._anchor: tuple[float, float] | None = None   # (wall s, sim s) pacing is measured from
        self._anchor_idle = False

    @property
    def running(self) -> bool:
        return self._running

    def start(self) -> None:
        """Start the thread; until then ``run`` calls its function directly (start-up)."""
        self._anchor, self._anchor_idle = (time.monotonic(), self._sim_time()), False
        self._thread = threading.Thread(target=self._loop, name=self._name, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop after the current step (a running command ends with :class:`Stopping`)."""
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _loop(self) -> None:
        while self._running:
            try:
                fn, done = self._commands.get_nowait()
            except queue.Empty:
                self.idle = True
                try:
                    self._step()   # idle: the world holds still, at the idle pace
                except Stopping:
                    break
                continue
            self.idle = False
            try:
                done["value"] = fn()
            except Exception as exc:  # a failed command answers its caller, the loop goes on
                done["error"] = exc
            done["event"].set()

    def run(self, fn: Callable[[], Any], timeout: float = 120.0) -> tuple[bool, Any]:
        """Run ``fn`` on the physics thread: (True, its value) or (False, why it failed)."""
        if self._thread is None:
            try:
                return True, fn()
            except Exception as exc:
                return False, str(exc)
        done: dict = {"event": threading.Event()}
        self._commands.put((fn, done))
        if not done["event"].wait(timeout):
            return False, "timed out waiting for the simulation"
        if "error" in done:
            return False, str(done["error"])
        return True, done["value"]

    def pace(self) -> None:
        """Sleep so that sim time runs at most the real-time factor times wall time; after a stall
        (a reset, rendering) pacing restarts from now instead of racing to catch up."""
        rtf = self.idle_real_time_factor if self.idle else self.real_time_factor
        if rtf <= 0 or self._anchor is None:
            return
        if self.idle != self._anchor_idle:   # the pace changed: measure from now
            self._anchor, self._anchor_idle = (time.monotonic(), self._sim_time()), self.idle
        wall0, sim0 = self._anchor
        ahead = wall0 + (self._sim_time() - sim0) / rtf - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -0.2:
            self._anchor = (time.monotonic(), self._sim_time())
