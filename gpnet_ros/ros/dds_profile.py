"""gpnet_ros's Fast DDS profile (config/fastdds.xml): 16 MB shared-memory segments, so depth
clouds (about 0.9 MB) cross processes on one host through shared memory. With Fast DDS's
built-in 0.5 MB segments they go over UDP loopback in fragments, and a best-effort reader loses a
cloud whenever one fragment is lost (docs/DESIGN_NOTES.md, gpnet_ros/ros/dds_profile.py)."""
from __future__ import annotations

import os
from pathlib import Path

from gpnet_ros.core.ament_prefix import ensure_ament_prefix

#: Environment variables Fast DDS reads its XML profile from (2.x and 3.x names).
DDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def installed_profile() -> Path | None:
    """``share/gpnet_ros/config/fastdds.xml`` of the installed package, or None."""
    ensure_ament_prefix()
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        path = Path(get_package_share_directory("gpnet_ros")) / "config" / "fastdds.xml"
    except (PackageNotFoundError, ValueError, OSError):
        return None
    return path if path.is_file() else None


def ensure_dds_profile() -> str:
    """Point this process (and the children it starts) at gpnet_ros's profile unless a profile
    is chosen already (either variable set, even to '') or another RMW than Fast DDS is. Call
    before ``rclpy.init``. Returns the profile in use ('' for Fast DDS's defaults)."""
    if any(v in os.environ for v in DDS_PROFILE_VARS):
        return next((os.environ[v] for v in DDS_PROFILE_VARS if os.environ.get(v)), "")
    if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return ""
    path = installed_profile()
    if path is None:
        return ""
    for v in DDS_PROFILE_VARS:
        os.environ[v] = str(path)
    return str(path)
