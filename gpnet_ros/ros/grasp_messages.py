"""Conversions between core GraspSet values and ROS messages (the one boundary for grasps).

PoseArray / GraspArray / MarkerArray are all in the header's frame; quaternions (x, y, z, w).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseArray
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from gpnet_msgs.msg import Grasp, GraspArray
from gpnet_ros.core.cell_defaults import PRE_GRASP_DISTANCE
from gpnet_ros.core.grasp_frame import GraspPoses
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.core.gripper_outline import gripper_segments
from gpnet_ros.core.rotations import quat_xyzw_to_rotation_batch
from gpnet_ros.gripper.spec import GripperSpec


def _pose(centre: np.ndarray, quat_xyzw: np.ndarray) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in centre)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in quat_xyzw)
    return p


def _point(xyz: np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def to_pose_array(grasps: GraspSet, header: Header) -> PoseArray:
    """Best-first PoseArray of the grasp (TCP) frames, in ``header.frame_id``."""
    msg = PoseArray(header=header)
    if len(grasps):
        q = grasps.poses.quats_xyzw()
        msg.poses = [_pose(c, qi) for c, qi in zip(grasps.centres, q, strict=True)]
    return msg


#: The 2F-85 on a UR flange: tool0 is this far behind the grasp frame along -approach, metres.
TCP_OFFSET = GripperSpec().tcp_depth
APPROACH_DISTANCE = PRE_GRASP_DISTANCE


def tool0_centres(grasps: GraspSet, tcp_offset: float = TCP_OFFSET, back_off: float = 0.0) -> np.ndarray:
    """(N,3) origins of the tool0 frames that put each grasp frame at its pose (tool0 has the
    grasp's orientation, ``tcp_offset`` behind it along -approach), backed off by ``back_off``."""
    if len(grasps) == 0:
        return np.zeros((0, 3))
    return grasps.centres - (tcp_offset + back_off) * grasps.rotations[:, :, 2]


def to_tool0_pose_array(grasps: GraspSet, header: Header, tcp_offset: float = TCP_OFFSET,
                        back_off: float = 0.0) -> PoseArray:
    """Best-first PoseArray of the tool0 poses of the grasps (``back_off`` > 0: pre-grasps)."""
    msg = PoseArray(header=header)
    if len(grasps):
        q = grasps.poses.quats_xyzw()
        msg.poses = [_pose(c, qi) for c, qi in zip(tool0_centres(grasps, tcp_offset, back_off), q, strict=True)]
    return msg


def to_grasp_array(grasps: GraspSet, header: Header, planner: str = "", planning_time: float = 0.0,
                   tcp_offset: float = TCP_OFFSET, approach_distance: float = APPROACH_DISTANCE,
                   object_ids=None, seed: int = 0) -> GraspArray:
    """gpnet_msgs/GraspArray with scores, widths, contacts, pitch, the tool0 / pre-grasp poses
    and each grasp's object id (``object_ids`` (N,) or one int for all; -1 = not known), in
    ``header.frame_id``; ``seed``: the one the planner sampled with."""
    msg = GraspArray(header=header, planner=planner, planning_time=float(planning_time), seed=int(seed))
    if len(grasps) == 0:
        return msg
    q = grasps.poses.quats_xyzw()
    c1, c2, phi = grasps.contacts()
    tool0 = tool0_centres(grasps, tcp_offset)
    pre = tool0_centres(grasps, tcp_offset, approach_distance)
    ids = np.broadcast_to(np.asarray(-1 if object_ids is None else object_ids, dtype=int), (len(grasps),))
    for i in range(len(grasps)):
        msg.grasps.append(
            Grasp(
                pose=_pose(grasps.centres[i], q[i]),
                tool0_pose=_pose(tool0[i], q[i]),
                pre_grasp_pose=_pose(pre[i], q[i]),
                width=float(grasps.widths[i]),
                score=float(grasps.scores[i]),
                contact_1=_point(c1[i]),
                contact_2=_point(c2[i]),
                pitch=float(phi[i]),
                antipodal_score=float("nan"),
                object_id=int(ids[i]),
            )
        )
    return msg


def from_grasp_array(msg: GraspArray) -> GraspSet:
    """Core GraspSet (frame = msg.header.frame_id) from a GraspArray, order kept."""
    n = len(msg.grasps)
    if n == 0:
        return GraspSet.empty(msg.header.frame_id)
    centres = np.array([[g.pose.position.x, g.pose.position.y, g.pose.position.z] for g in msg.grasps])
    quats = np.array([[g.pose.orientation.x, g.pose.orientation.y, g.pose.orientation.z, g.pose.orientation.w]
                      for g in msg.grasps])
    poses = GraspPoses(centres, quat_xyzw_to_rotation_batch(quats).reshape(n, 3, 3),
                       np.array([g.width for g in msg.grasps]))
    return GraspSet(poses, np.array([g.score for g in msg.grasps]), msg.header.frame_id)


def score_colour(score: float) -> ColorRGBA:
    """Red (score 0) to green (score 1), opaque."""
    s = float(np.clip(score, 0.0, 1.0))
    return ColorRGBA(r=1.0 - s, g=s, b=0.1, a=1.0)


def to_markers(grasps: GraspSet, header: Header, ns: str = "grasps") -> MarkerArray:
    """Gripper outlines (LINE_LIST, one marker per grasp) coloured by score.

    The first marker is a DELETEALL so outlines of an earlier, longer list disappear.
    Outline geometry: gpnet_ros.core.gripper_outline.gripper_segments.
    """
    out = MarkerArray()
    out.markers.append(Marker(header=header, ns=ns, action=Marker.DELETEALL))
    if len(grasps) == 0:
        return out
    segments = gripper_segments(grasps.centres, grasps.rotations, grasps.widths)
    for i, segs in enumerate(segments):
        m = Marker(header=header, ns=ns, id=i, type=Marker.LINE_LIST, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.scale.x = 0.002
        m.color = score_colour(grasps.scores[i])
        m.points = [_point(p) for p in segs.reshape(-1, 3)]
        out.markers.append(m)
    return out
