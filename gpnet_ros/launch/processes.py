"""A small project-owned launcher: start installed gpnet_ros executables as processes, found
through the ament index exactly as ``ros2 run gpnet_ros <name>`` finds them, stop them with
SIGINT, and respawn the ones that die (``ros2 launch`` and its ``respawn`` are not on PyPI).
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from gpnet_ros.core.ament_prefix import ensure_ament_prefix
from gpnet_ros.ros.dds_profile import ensure_dds_profile

PACKAGE = "gpnet_ros"


def executable_path(name: str, package: str = PACKAGE) -> Path:
    """``<prefix>/lib/<package>/<name>`` via the ament index; clear error when missing."""
    ensure_ament_prefix()
    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, OSError) as exc:
        raise FileNotFoundError(
            f"package '{package}' is not in the ament index (AMENT_PREFIX_PATH="
            f"{os.environ.get('AMENT_PREFIX_PATH', '')!r}); run `make setup` or source your workspace") from exc
    path = prefix / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} is not an executable of '{package}'")
    return path


def config_file(name: str, package: str = PACKAGE) -> Path:
    """An installed parameters file, ``<share>/<package>/config/<name>``."""
    ensure_ament_prefix()
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory(package)) / "config" / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} is not installed; run `make setup`")
    return path


def launch_domain_id(explicit: int | None = None) -> int:
    """The ROS_DOMAIN_ID a launcher's own nodes use (the one rule for demos, replay and benches):
    ``explicit`` when given, else ROS_DOMAIN_ID when the environment sets one (a caller chose it),
    else one of 30-89 from the process id, so that two launchers seldom share one."""
    if explicit is not None:
        return int(explicit)
    env = os.environ.get("ROS_DOMAIN_ID", "")
    return int(env) if env.isdigit() else 30 + os.getpid() % 60


def ros_environment(domain_id: int | None = None, localhost_only: bool = True) -> dict[str, str]:
    """The current environment with ROS_DOMAIN_ID, localhost-only discovery and the Fast DDS
    profile (``ensure_dds_profile``) set."""
    ensure_ament_prefix()
    ensure_dds_profile()
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    if localhost_only:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass
class NodeProcess:
    """One running executable. ``ros_args`` go after ``--ros-args`` (e.g. ["-p", "planner:=random"])."""

    name: str
    ros_args: list[str] = field(default_factory=list)
    env: dict[str, str] | None = None
    log_path: Path | None = None
    process: subprocess.Popen | None = None
    starts: int = 0

    def start(self) -> "NodeProcess":
        """Start the executable; a second start (a respawn) appends to the same log."""
        cmd = [str(executable_path(self.name))]
        if self.ros_args:
            cmd += ["--ros-args", *self.ros_args]
        out = open(self.log_path, "a" if self.starts else "w") if self.log_path else subprocess.DEVNULL
        try:
            self.process = subprocess.Popen(cmd, env=self.env or ros_environment(), stdout=out,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        finally:
            if out is not subprocess.DEVNULL:
                out.close()  # the child holds its own descriptor
        self.starts += 1
        return self

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def kill(self) -> None:
        """SIGKILL, as a crash would end it (for fault tests)."""
        if self.alive():
            self.process.kill()
            self.process.wait()

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, wait up to ``timeout`` s, then SIGKILL. Returns the exit code."""
        if self.process is None:
            return 0
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode

    def log_text(self) -> str:
        return self.log_path.read_text() if self.log_path and self.log_path.exists() else ""

    def __enter__(self) -> "NodeProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class Supervisor:
    """Keeps long-running nodes up, as ROS launch's ``respawn=True`` does: a node that exits while
    it should run is started again, each at most ``max_restarts`` times, with a log line.

    ``poll()`` does the checking; call it periodically (``wait_while`` does) from one thread.
    """

    def __init__(self, nodes: list[NodeProcess], max_restarts: int = 3,
                 log: Callable[[str], None] = lambda line: print(line, flush=True), prefix: str = "[launch]") -> None:
        self.nodes = list(nodes)
        self.max_restarts = max_restarts
        self.restarts: dict[str, int] = {n.name: 0 for n in self.nodes}
        self.given_up: list[str] = []
        self._log, self._prefix = log, prefix

    def start(self) -> "Supervisor":
        for n in self.nodes:
            n.start()
        return self

    def poll(self) -> bool:
        """Respawn the dead nodes that have restarts left; False once one has none left."""
        for n in self.nodes:
            if n.alive() or n.name in self.given_up:
                continue
            code = n.process.returncode if n.process is not None else None
            if self.restarts[n.name] >= self.max_restarts:
                self.given_up.append(n.name)
                self._log(f"{self._prefix} {n.name} exited (code {code}); {self.max_restarts} restarts used, "
                          f"not respawning (log: {n.log_path})")
                continue
            self.restarts[n.name] += 1
            self._log(f"{self._prefix} {n.name} exited (code {code}); respawning "
                      f"({self.restarts[n.name]}/{self.max_restarts})")
            n.start()
        return not self.given_up

    def wait_while(self, busy: Callable[[], bool], timeout: float, period: float = 0.5) -> bool:
        """Poll (respawning) while ``busy()``; True when it ended, False on timeout or when a node
        ran out of restarts."""
        end = time.monotonic() + timeout
        while busy():
            if not self.poll() or time.monotonic() > end:
                return False
            time.sleep(period)
        return True

    def stop(self) -> list[int]:
        """Stop every node (SIGINT, then SIGKILL); their exit codes, in order."""
        return [n.stop() for n in self.nodes]


def wait_for(predicate, timeout: float, period: float = 0.05) -> bool:
    """Poll ``predicate()`` until true or ``timeout`` seconds passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
