"""Foxglove 3D-panel content from numpy: point clouds, the table patch, gripper outlines and frame
transforms as foxglove-sdk message objects (``foxglove.messages``), ready for a channel's ``log``.

ROS-free: the viewer node (gpnet_ros.nodes.viewer) converts ROS messages to arrays at its
boundary and calls these. Every object is expressed in the frame it is given (``frame_id``); no
transform is applied here. Stamps are ``(sec, nanosec)`` pairs as in a ROS header; one that a
Foxglove timestamp cannot hold (negative, past 2**32 s) is left out (the viewer then shows the
object at the time it arrives). Units metres; quaternions (x, y, z, w); colours RGBA in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from gpnet_ros.core.gripper_outline import gripper_segments

Stamp = tuple[int, int]
RGBA = tuple[float, float, float, float]

#: Colours of the two clouds (the panel can override them: "Color mode" of the topic).
SCENE_CLOUD_RGBA: RGBA = (0.62, 0.70, 0.85, 1.0)
OBJECT_CLOUD_RGBA: RGBA = (1.0, 0.55, 0.10, 1.0)
TABLE_RGBA: RGBA = (0.55, 0.55, 0.60, 0.35)
BEST_RGBA: RGBA = (1.0, 0.9, 0.1, 1.0)

#: Line widths of the gripper outlines, metres: the others, the best grasp, its highlight.
GRASP_THICKNESS = 0.002
BEST_GRASP_THICKNESS = 0.004
HIGHLIGHT_THICKNESS = 0.006

#: Side and thickness of the table patch, metres.
TABLE_SIZE = 0.6
TABLE_THICKNESS = 0.002

#: Entity ids on the /grasps and /table_plane topics.
GRASP_ID = "grasp/{}"
BEST_ID = "best"
TABLE_ID = "table"

#: Bytes per point of :func:`point_cloud`: x, y, z float32 then red, green, blue, alpha uint8.
POINT_STRIDE = 16
_POINT_DTYPE = np.dtype({"names": ["x", "y", "z", "red", "green", "blue", "alpha"],
                         "formats": ["<f4", "<f4", "<f4", "u1", "u1", "u1", "u1"],
                         "offsets": [0, 4, 8, 12, 13, 14, 15], "itemsize": POINT_STRIDE})
_FLOAT32 = PackedElementFieldNumericType.Float32
_UINT8 = PackedElementFieldNumericType.Uint8
_POINT_FIELDS = [PackedElementField(name="x", offset=0, type=_FLOAT32),
                 PackedElementField(name="y", offset=4, type=_FLOAT32),
                 PackedElementField(name="z", offset=8, type=_FLOAT32),
                 PackedElementField(name="red", offset=12, type=_UINT8),
                 PackedElementField(name="green", offset=13, type=_UINT8),
                 PackedElementField(name="blue", offset=14, type=_UINT8),
                 PackedElementField(name="alpha", offset=15, type=_UINT8)]


# -- small values ------------------------------------------------------------------------
def timestamp(stamp: Stamp | None) -> Timestamp | None:
    """Foxglove Timestamp of a ``(sec, nanosec)`` stamp; None when it cannot hold it."""
    if stamp is None:
        return None
    sec, nsec = int(stamp[0]), int(stamp[1])
    if not (0 <= sec < 2**32 and 0 <= nsec < 10**9):
        return None
    return Timestamp(sec, nsec)


def colour(rgba: RGBA) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


def score_rgba(score: float) -> RGBA:
    """Red (score 0) to green (score 1), opaque: the RViz markers' colours (grasp_messages)."""
    s = float(np.clip(score, 0.0, 1.0)) if np.isfinite(score) else 0.0
    return (1.0 - s, s, 0.1, 1.0)


def _pose(position: np.ndarray | None = None, quat_xyzw: np.ndarray | None = None) -> Pose:
    """Pose from (3,) and (4,) arrays; identity parts where None (Foxglove's default quaternion
    is all zeros, not the identity)."""
    x, y, z = (0.0, 0.0, 0.0) if position is None else (float(v) for v in position)
    qx, qy, qz, qw = (0.0, 0.0, 0.0, 1.0) if quat_xyzw is None else (float(v) for v in quat_xyzw)
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def _point(p: np.ndarray) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


# -- point clouds ------------------------------------------------------------------------
def subsample_indices(n: int, max_points: int) -> np.ndarray:
    """(min(n, max_points),) increasing indices spread evenly over ``range(n)``: the same
    cloud always gives the same subset (no random draw)."""
    if max_points <= 0:
        raise ValueError(f"max_points must be positive, got {max_points}")
    if n <= max_points:
        return np.arange(n)
    return (np.arange(max_points, dtype=np.int64) * n) // max_points


def point_cloud(points: np.ndarray, frame_id: str, stamp: Stamp | None, rgba: RGBA,
                max_points: int) -> PointCloud:
    """Foxglove PointCloud of the finite rows of ``points`` (N, 3) in ``frame_id``, at most
    ``max_points`` of them (:func:`subsample_indices`), each coloured ``rgba``.

    Layout: ``POINT_STRIDE`` bytes per point, x, y, z float32 (little-endian) then red, green,
    blue, alpha uint8 (Foxglove's "RGBA (separate fields)" colour mode). The cloud's pose is
    the identity. Raises ValueError when ``points`` is not (N, 3).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    pts = pts[subsample_indices(len(pts), max_points)]
    buf = np.zeros(len(pts), dtype=_POINT_DTYPE)
    buf["x"], buf["y"], buf["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    for name, value in zip(("red", "green", "blue", "alpha"), rgba, strict=True):
        buf[name] = int(round(float(np.clip(value, 0.0, 1.0)) * 255))
    return PointCloud(timestamp=timestamp(stamp), frame_id=frame_id, pose=_pose(), point_stride=POINT_STRIDE,
                      fields=list(_POINT_FIELDS), data=buf.tobytes())


# -- the table ---------------------------------------------------------------------------
def _quat_z_to(normal: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (x, y, z, w) of the shortest rotation taking +z to the unit
    ``normal`` (3,); a half turn about x for -z."""
    z = np.array([0.0, 0.0, 1.0])
    w = 1.0 + float(np.dot(z, normal))
    if w < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = np.r_[np.cross(z, normal), w]
    return q / np.linalg.norm(q)


def table_scene(plane: np.ndarray | None, base: np.ndarray | None, frame_id: str, stamp: Stamp | None,
                size: float = TABLE_SIZE, thickness: float = TABLE_THICKNESS) -> SceneUpdate:
    """The table as a thin translucent square slab (entity ``TABLE_ID``) in ``frame_id``.

    ``plane`` (4,): a*x + b*y + c*z + d = 0 with the normal (a, b, c) pointing away from the
    table; ``base`` (3,): the point the slab is centred under (projected onto the plane; the
    origin's projection when None). The slab's top face lies on the plane. ``plane`` None (no
    table found) gives an update that deletes the slab. Raises ValueError for a non-finite
    plane or a zero normal.
    """
    ts = timestamp(stamp)
    if plane is None:
        return SceneUpdate(deletions=[_deletion(TABLE_ID, ts)])
    p = np.asarray(plane, dtype=float).reshape(-1)
    if p.shape != (4,) or not np.all(np.isfinite(p)) or np.linalg.norm(p[:3]) < 1e-9:
        raise ValueError(f"table plane must be 4 finite coefficients with a non-zero normal, got {p}")
    p = p / np.linalg.norm(p[:3])
    n = p[:3]
    b = np.zeros(3) if base is None else np.asarray(base, dtype=float).reshape(3)
    if not np.all(np.isfinite(b)):
        b = np.zeros(3)
    on_plane = b - (float(np.dot(n, b)) + p[3]) * n
    centre = on_plane - 0.5 * thickness * n
    cube = CubePrimitive(pose=_pose(centre, _quat_z_to(n)), size=Vector3(x=size, y=size, z=thickness),
                         color=colour(TABLE_RGBA))
    return SceneUpdate(entities=[SceneEntity(timestamp=ts, frame_id=frame_id, id=TABLE_ID, cubes=[cube])])


def _deletion(entity_id: str, ts: Timestamp | None) -> SceneEntityDeletion:
    return SceneEntityDeletion(timestamp=ts, type=SceneEntityDeletionType.MatchingId, id=entity_id)


# -- grasps ------------------------------------------------------------------------------
def _outline(segments: np.ndarray, rgba: RGBA, thickness: float) -> LinePrimitive:
    """One LINE_LIST of ``segments`` (S, 2, 3)."""
    return LinePrimitive(type=LinePrimitiveLineType.LineList, pose=_pose(), thickness=thickness,
                         points=[_point(p) for p in segments.reshape(-1, 3)], color=colour(rgba))


def grasp_scene(centres: np.ndarray, rotations: np.ndarray, widths: np.ndarray, scores: np.ndarray,
                frame_id: str, stamp: Stamp | None, previous_count: int = 0) -> SceneUpdate:
    """Gripper outlines of ``N`` grasps, best first, in ``frame_id``.

    ``centres`` (N, 3), ``rotations`` (N, 3, 3) (columns closing x, y, approach z), ``widths``
    (N,), ``scores`` (N,). Grasp ``i`` is entity ``GRASP_ID.format(i)``: the outline of
    gpnet_ros.core.gripper_outline.gripper_segments coloured by :func:`score_rgba`, grasp 0
    thicker; entity ``BEST_ID`` draws grasp 0 again, thick and yellow. Grasps whose outline
    is not finite are not drawn. Entities of an earlier update with ``previous_count`` grasps
    that this one does not replace are deleted, so the scene shows exactly these grasps.
    """
    n = len(scores)
    ts = timestamp(stamp)
    segments = gripper_segments(centres, rotations, widths) if n else np.zeros((0, 4, 2, 3))
    finite = np.isfinite(segments).all(axis=(1, 2, 3))
    entities = [_grasp_entity(i, segments[i], float(scores[i]), float(widths[i]), frame_id, ts)
                for i in range(n) if finite[i]]
    deletions = [_deletion(GRASP_ID.format(i), ts) for i in range(n) if not finite[i]]
    deletions += [_deletion(GRASP_ID.format(i), ts) for i in range(n, previous_count)]
    if n and finite[0]:
        entities.append(SceneEntity(timestamp=ts, frame_id=frame_id, id=BEST_ID,
                                    lines=[_outline(segments[0], BEST_RGBA, HIGHLIGHT_THICKNESS)],
                                    metadata=[KeyValuePair(key="grasp", value=GRASP_ID.format(0))]))
    else:
        deletions.append(_deletion(BEST_ID, ts))
    return SceneUpdate(deletions=deletions, entities=entities)


def _grasp_entity(rank: int, segments: np.ndarray, score: float, width: float, frame_id: str,
                  ts: Timestamp | None) -> SceneEntity:
    """Entity of the grasp at ``rank`` (0 = best) from its outline ``segments`` (4, 2, 3)."""
    thickness = BEST_GRASP_THICKNESS if rank == 0 else GRASP_THICKNESS
    meta = [KeyValuePair(key="rank", value=str(rank)), KeyValuePair(key="score", value=f"{score:.4f}"),
            KeyValuePair(key="width_mm", value=f"{width * 1e3:.1f}")]
    return SceneEntity(timestamp=ts, frame_id=frame_id, id=GRASP_ID.format(rank),
                       lines=[_outline(segments, score_rgba(score), thickness)], metadata=meta)


# -- frames ------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameEdge:
    """T_parent_child: the child frame's origin ``translation`` (3,) and orientation
    ``rotation_xyzw`` (4,) in ``parent``, at ``stamp``."""

    parent: str
    child: str
    translation: Sequence[float] | np.ndarray
    rotation_xyzw: Sequence[float] | np.ndarray
    stamp: Stamp | None = None


def frame_transform(edge: FrameEdge) -> FrameTransform:
    """Foxglove FrameTransform of ``edge``; frame names lose a leading '/' (as tf2 does), the
    quaternion is normalised. Raises ValueError for empty names, a non-finite translation or
    a zero / non-finite quaternion."""
    parent, child = edge.parent.lstrip("/"), edge.child.lstrip("/")
    t = np.asarray(edge.translation, dtype=float).reshape(3)
    q = np.asarray(edge.rotation_xyzw, dtype=float).reshape(4)
    if not parent or not child:
        raise ValueError(f"transform '{edge.parent}' -> '{edge.child}' needs two frame names")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
        raise ValueError(f"transform {parent} -> {child} has a non-finite translation or no valid rotation")
    q = q / np.linalg.norm(q)
    return FrameTransform(timestamp=timestamp(edge.stamp), parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                          rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def frame_transforms(transforms: list[FrameTransform]) -> FrameTransforms:
    """One FrameTransforms message of ``transforms`` (Foxglove's 3D panel reads it as tf)."""
    return FrameTransforms(transforms=list(transforms))
