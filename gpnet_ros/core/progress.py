"""Progress of long work, readable wherever it goes: a tqdm bar (rate, ETA) on a terminal, and
plain lines in a log (stderr not a terminal: CI, nohup, a file), one every ``every_s`` seconds
and one at the end, never carriage returns.

  for step in Progress(range(start, steps), total=steps, initial=start, desc="train", unit="step"):
      ...
  bar = Progress(total=n, desc="eval", unit="view"); bar.update(1); bar.set_postfix(ok="3/4"); bar.close()

A plain line: ``[eval] 120/960 views (12%), 2.1 views/s, ETA 6m40s, ok=3/4``.
"""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class Progress:
    """tqdm's ``update`` / ``set_postfix`` / ``set_postfix_str`` / ``close`` / iteration, with
    plain lines instead of a bar when ``stream`` (default stderr) is not a terminal."""

    def __init__(self, iterable: Iterable | None = None, total: int | None = None, initial: int = 0,
                 desc: str = "", unit: str = "it", disable: bool = False, stream=None,
                 every_s: float | None = None) -> None:
        self._iterable = iterable
        self.total = total if total is not None else (len(iterable) if hasattr(iterable, "__len__") else None)
        self.n, self._start_n = initial, initial
        self.desc, self.unit, self.disable = desc, unit, disable
        self._stream = stream or sys.stderr
        self._every = float(os.environ.get("GPNET_PROGRESS_EVERY", 30.0) if every_s is None else every_s)
        self._postfix = ""
        self._t0 = self._last = time.monotonic()
        self._closed = False
        self._bar = None
        if not disable and getattr(self._stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=initial, desc=desc, unit=unit, file=self._stream,
                             dynamic_ncols=True)

    # -- tqdm's interface -------------------------------------------------------------------
    def __iter__(self) -> Iterator:
        try:
            for item in self._iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._bar is not None:
            self._bar.update(n)
        elif not self.disable and time.monotonic() - self._last >= self._every:
            self._line()

    def set_postfix(self, **values) -> None:
        self.set_postfix_str(", ".join(f"{k}={v}" for k, v in values.items()))

    def set_postfix_str(self, text: str) -> None:
        self._postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def write(self, line: str) -> None:
        """A line of its own (above the bar on a terminal)."""
        if self._bar is not None:
            self._bar.write(line)
        else:
            print(line, file=self._stream, flush=True)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif not self.disable and self.n > self._start_n:
            self._line()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    # -- plain lines ------------------------------------------------------------------------
    def line(self) -> str:
        """The plain progress line for the state now."""
        elapsed = time.monotonic() - self._t0
        done = self.n - self._start_n
        rate = done / elapsed if elapsed > 0 else 0.0
        parts = [f"{self.n}/{self.total} {self.unit}s" if self.total else f"{self.n} {self.unit}s"]
        if self.total:
            parts[0] += f" ({100 * self.n / self.total:.0f}%)"
        parts.append(f"{rate:.2g} {self.unit}s/s" if rate >= 1 or rate == 0 else f"{1 / rate:.3g} s/{self.unit}")
        if self.total and rate > 0 and self.n < self.total:
            parts.append(f"ETA {_clock((self.total - self.n) / rate)}")
        elif self.total and self.n >= self.total:
            parts.append(f"done in {_clock(elapsed)}")
        if self._postfix:
            parts.append(self._postfix)
        return f"[{self.desc or 'progress'}] " + ", ".join(parts)

    def _line(self) -> None:
        self._last = time.monotonic()
        print(self.line(), file=self._stream, flush=True)
