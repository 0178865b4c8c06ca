"""Where an installed gpnet_ros is found: the ament index of this interpreter's prefix (the
pip set-up installs into .venv) when no ROS environment is sourced."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def ensure_ament_prefix() -> None:
    """Default AMENT_PREFIX_PATH to this interpreter's prefix when it is unset and the prefix
    is a ROS install (the pip set-up: .venv holds share/ament_index)."""
    if not os.environ.get("AMENT_PREFIX_PATH") and (Path(sys.prefix) / "share" / "ament_index").is_dir():
        os.environ["AMENT_PREFIX_PATH"] = sys.prefix
