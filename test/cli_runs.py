"""Helpers for tests that run the real ``gpnet`` command line as a subprocess (kill and resume,
torchrun, Ray): the command, a poll-then-SIGKILL, a free loopback port."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[1]


def gpnet(*args: str | Path) -> list[str]:
    """``python -m gpnet_ros.cli.main ARGS`` with this test run's interpreter (run from the
    repository root, so it is the source tree's gpnet_ros)."""
    return [sys.executable, "-m", "gpnet_ros.cli.main", *map(str, args)]


def run(cmd: list[str], timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run to completion; stdout and stderr captured as text."""
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def kill_when(cmd: list[str], ready: Callable[[], bool], timeout: float = 240) -> subprocess.Popen:
    """Start ``cmd``, poll ``ready()`` every 20 ms and SIGKILL the process as soon as it holds.
    Fails (AssertionError) if the process ends first or ``ready()`` does not hold within
    ``timeout`` s (a hang guard, not a speed check)."""
    with tempfile.TemporaryFile("w+") as log:  # a file, not a pipe: a full pipe would stall the child
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, text=True)
        end = time.monotonic() + timeout
        try:
            while not ready():
                if proc.poll() is not None:
                    log.seek(0)
                    raise AssertionError(f"{cmd} ended (rc {proc.returncode}) before it could be killed:\n"
                                         f"{log.read()[-3000:]}")
                if time.monotonic() > end:
                    raise AssertionError(f"{cmd}: no progress within {timeout} s")
                time.sleep(0.02)
            assert proc.poll() is None, "the process ended in the poll interval: nothing was interrupted"
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            assert proc.returncode == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)
    return proc


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
