"""``gpnet demo``: run the demo with its defaults (see gpnet_ros.launch.perception_demo)."""
from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the end-to-end demo over ROS 2 processes")
    p.add_argument("--planner", default="gpnet", help="grasp planner used by grasp_server")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for grasps")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gpnet_ros.launch.perception_demo import run_perception_demo

    return run_perception_demo(planner=args.planner, timeout=args.timeout)
