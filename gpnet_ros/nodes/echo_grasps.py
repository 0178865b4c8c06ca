"""echo_grasps: print grasp messages as they arrive (the pip set-up has no `ros2 topic echo`).

  ros2 run gpnet_ros echo_grasps                      # /grasps/scored, one line per grasp
  ros2 run gpnet_ros echo_grasps --ros-args -p count:=1 -p topic:=/grasps/scored
"""
from __future__ import annotations

from rclpy.node import Node

from gpnet_msgs.msg import GraspArray
from gpnet_ros.nodes.node_runner import run_node
from gpnet_ros.ros.names import GRASPS_SCORED
from gpnet_ros.ros.parameters import Param, declare_parameters


def format_grasp_array(msg: GraspArray, limit: int = 10) -> str:
    """Human-readable summary: header, then one line per grasp (best first)."""
    lines = [f"frame '{msg.header.frame_id}' stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d} "
             f"planner '{msg.planner}' {len(msg.grasps)} grasps in {msg.planning_time * 1e3:.0f} ms"]
    for i, g in enumerate(msg.grasps[:limit]):
        p, q = g.pose.position, g.pose.orientation
        lines.append(f"  #{i:<3d} score {g.score:.3f} width {g.width * 1e3:5.1f} mm "
                     f"xyz ({p.x:+.3f}, {p.y:+.3f}, {p.z:+.3f}) m  "
                     f"q_xyzw ({q.x:+.3f}, {q.y:+.3f}, {q.z:+.3f}, {q.w:+.3f})")
    if len(msg.grasps) > limit:
        lines.append(f"  ... {len(msg.grasps) - limit} more")
    return "\n".join(lines)


class EchoGrasps(Node):
    def __init__(self) -> None:
        super().__init__("echo_grasps")
        self._p = declare_parameters(self, [Param("topic", GRASPS_SCORED, "gpnet_msgs/GraspArray topic"),
                                  Param("count", 0, "exit after this many messages (0: never)"),
                                  Param("limit", 10, "grasps printed per message")])
        self._seen = 0
        self.create_subscription(GraspArray, self._p["topic"], self._on_msg, 10)

    def _on_msg(self, msg: GraspArray) -> None:
        print(format_grasp_array(msg, int(self._p["limit"])), flush=True)
        self._seen += 1
        count = int(self._p["count"])
        if count and self._seen >= count:
            raise SystemExit(0)


def main(args: list[str] | None = None) -> int:
    try:
        return run_node(EchoGrasps, args)
    except SystemExit as stop:
        return int(stop.code or 0)


if __name__ == "__main__":
    raise SystemExit(main())
