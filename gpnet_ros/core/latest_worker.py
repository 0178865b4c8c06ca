"""A one-slot background worker: the newest item wins, stale ones are dropped, never queued.

Nodes hand every incoming message to :meth:`LatestWorker.submit` from their subscription
callback (cheap, never blocks the executor); one thread processes the newest pending message.
Messages that arrive while one is being processed replace each other; each replaced one is
counted as dropped. At most one item waits and one is being handled: the queue bound is 1.

The counters in :class:`WorkerState` are taken under the worker's lock, so every snapshot
satisfies ``submitted == handled + dropped + pending + busy`` exactly.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any, Callable

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WorkerState:
    """One consistent snapshot of a :class:`LatestWorker`'s counters.

    submitted: items given to ``submit``; handled: items whose handler returned or raised;
    failed: those of ``handled`` whose handler raised; dropped: items replaced by a newer one
    before they were handled; pending: 0 or 1 item waiting; busy: 0 or 1 item being handled."""

    submitted: int = 0
    handled: int = 0
    failed: int = 0
    dropped: int = 0
    pending: int = 0
    busy: int = 0

    @property
    def in_flight(self) -> int:
        """Items submitted but neither handled nor dropped yet (0..2)."""
        return self.pending + self.busy

    def counters(self, noun: str = "items") -> dict[str, int]:
        """The snapshot as ``{noun}_received / _dropped_stale / _answered / _failed / _pending /
        _in_progress`` (what the nodes publish on ``~/stats``); answered = handled - failed."""
        return {f"{noun}_received": self.submitted, f"{noun}_dropped_stale": self.dropped,
                f"{noun}_answered": self.handled - self.failed, f"{noun}_failed": self.failed,
                f"{noun}_pending": self.pending, f"{noun}_in_progress": self.busy}


class LatestWorker:
    def __init__(self, handle: Callable[[Any], None], on_drop: Callable[[], None] | None = None,
                 name: str = "latest-worker") -> None:
        self._handle = handle
        self._on_drop = on_drop or (lambda: None)
        self._cond = threading.Condition()
        self._pending: Any = None
        self._has_pending = False
        self._busy = False
        self._stop = False
        self._counts = {"submitted": 0, "handled": 0, "failed": 0, "dropped": 0}
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        with self._cond:
            self._counts["submitted"] += 1
            if self._has_pending:
                self._counts["dropped"] += 1
                self._on_drop()
            self._pending, self._has_pending = item, True
            self._cond.notify()

    def idle(self) -> bool:
        with self._cond:
            return not self._has_pending and not self._busy

    def state(self) -> WorkerState:
        """The counters, all taken at one instant."""
        with self._cond:
            return WorkerState(pending=int(self._has_pending), busy=int(self._busy), **self._counts)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._has_pending and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                item, self._pending, self._has_pending = self._pending, None, False
                self._busy = True
            failed = False
            try:
                self._handle(item)
            except Exception:  # a bad message must not end the worker
                failed = True
                log.exception("worker %s failed on one item", self._thread.name)
            finally:
                del item  # the worker keeps no reference to a handled message
                with self._cond:
                    self._busy = False
                    self._counts["handled"] += 1
                    self._counts["failed"] += int(failed)

    def stop(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout)
