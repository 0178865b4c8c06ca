"""A small project-owned launcher: start installed gpnet_ros executables as processes, found
through the ament index exactly as ``ros2 run gpnet_ros <name>`` finds them, and stop them
with SIGINT (``ros2 launch`` is not available from pip).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

PACKAGE = "gpnet_ros"


def ensure_ament_prefix() -> None:
    """Default AMENT_PREFIX_PATH to this interpreter's prefix when it is unset and the prefix
    is a ROS install (the pip set-up: .venv holds share/ament_index)."""
    if not os.environ.get("AMENT_PREFIX_PATH") and (Path(sys.prefix) / "share" / "ament_index").is_dir():
        os.environ["AMENT_PREFIX_PATH"] = sys.prefix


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


def ros_environment(domain_id: int | None = None, localhost_only: bool = True) -> dict[str, str]:
    """The current environment with ROS_DOMAIN_ID and localhost-only discovery set."""
    ensure_ament_prefix()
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

    def start(self) -> "NodeProcess":
        cmd = [str(executable_path(self.name))]
        if self.ros_args:
            cmd += ["--ros-args", *self.ros_args]
        out = open(self.log_path, "w") if self.log_path else subprocess.DEVNULL
        self.process = subprocess.Popen(cmd, env=self.env or ros_environment(), stdout=out,
                                        stderr=subprocess.STDOUT, start_new_session=True)
        return self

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


def wait_for(predicate, timeout: float, period: float = 0.05) -> bool:
    """Poll ``predicate()`` until true or ``timeout`` seconds passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
