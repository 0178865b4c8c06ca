"""A one-slot background worker: the newest item wins, stale ones are dropped, never queued.

Nodes hand every incoming message to :meth:`LatestWorker.submit` from their subscription
callback (cheap, never blocks the executor); one thread processes the newest pending message.
Messages that arrive while one is being processed replace each other; each replaced one is
counted as dropped.
"""
from __future__ import annotations

import logging
import threading
from typing import Any, Callable

log = logging.getLogger(__name__)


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
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        with self._cond:
            if self._has_pending:
                self._on_drop()
            self._pending, self._has_pending = item, True
            self._cond.notify()

    def idle(self) -> bool:
        with self._cond:
            return not self._has_pending and not self._busy

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._has_pending and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                item, self._pending, self._has_pending = self._pending, None, False
                self._busy = True
            try:
                self._handle(item)
            except Exception:  # a bad message must not end the worker
                log.exception("worker %s failed on one item", self._thread.name)
            finally:
                with self._cond:
                    self._busy = False

    def stop(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout)
