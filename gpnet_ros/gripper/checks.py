"""The parallel-jaw gripper's collision checks, shared by every planner.

A grasp (grasp frame: origin between the pads, ``+x`` closing axis, ``+z`` approach; object
frame: table at ``z = 0``; metres) passes when, with the fingers opened to :meth:`GripperChecks.opening`,
no corner of a pad, finger bar or the palm box is below ``table_clearance``, no sample point of
those boxes is inside the height-map solid (the observed object completed down to the table), at
most ``collision_tolerance`` cloud points lie inside a finger or the palm or on their way in (the
boxes swept back along the approach over ``approach_sweep``, from the pre-grasp), and at least
``min_support`` points lie between the pads. A grasp that fails is tried again backed away
along its approach (:meth:`GripperChecks.depths`); the first depth that passes is kept.
The box model is :class:`~gpnet_ros.gripper.spec.GripperSpec`'s. Details: docs/PLANNERS.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Optional

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from gpnet_ros.core.cell_defaults import PRE_GRASP_DISTANCE
from gpnet_ros.core.grasp_frame import GraspPoses, backed_off, depth_steps
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.gripper.box_kernels import any_in_solid, box_hits
from gpnet_ros.gripper.spec import STROKE, GripperSpec

#: A viewpoint nearer than this to a cloud point is not a sensor's (GripperChecks.shadow), metres.
MIN_SENSOR_RANGE = 0.1


@dataclass(frozen=True)
class HeightMap:
    """Highest observed point per column of a regular xy grid (object frame, metres).

    ``heights[i, j]`` covers ``x in [x0 + i cell, x0 + (i + 1) cell)`` and likewise for y;
    ``-inf`` where nothing was observed. Columns outside the grid are empty.
    """

    origin: np.ndarray  # (2,) x0, y0
    cell: float
    heights: np.ndarray  # (nx, ny)

    @staticmethod
    def build(points: np.ndarray, cell: float, close_radius: int = 1) -> "HeightMap":
        """Height map of ``points`` (N, 3) whose gaps narrower than about ``2 close_radius``
        cells are closed: the filled-cell mask goes through a morphological closing with a disc
        of ``close_radius`` cells (fills holes and notches, does not grow the outline) and each
        newly filled cell takes the highest height within that disc."""
        k = max(int(close_radius), 0)
        margin = k + 2
        origin = points[:, :2].min(axis=0) - margin * cell
        idx = np.floor((points[:, :2] - origin) / cell).astype(int)
        shape = tuple(idx.max(axis=0) + 1 + margin)
        heights = np.full(shape, -np.inf)
        np.maximum.at(heights, (idx[:, 0], idx[:, 1]), points[:, 2])
        if k > 0:
            r = np.arange(-k, k + 1)
            disc = (r[:, None] ** 2 + r[None, :] ** 2) <= k * k + k  # a rounder disc than k^2
            filled = np.isfinite(heights)
            closed = ndimage.binary_closing(filled, structure=disc)
            highest = ndimage.maximum_filter(heights, footprint=disc, mode="constant", cval=-np.inf)
            new = closed & ~filled
            heights[new] = highest[new]
        return HeightMap(origin, float(cell), heights)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Column heights at ``xy`` (..., 2); ``-inf`` outside the grid or in empty cells (the
        grid's outer ring is always empty, so indices are clipped onto it)."""
        nx, ny = self.heights.shape
        ix = np.clip(np.floor((xy[..., 0] - self.origin[0]) / self.cell), 0, nx - 1).astype(np.intp)
        iy = np.clip(np.floor((xy[..., 1] - self.origin[1]) / self.cell), 0, ny - 1).astype(np.intp)
        return self.heights.ravel()[ix * ny + iy]

    def solid(self, pts: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
        """bool (...): the points lie under their column's height by more than ``tolerance``
        (and above the table)."""
        return (pts[..., 2] < self.height_at(pts[..., :2]) - tolerance) & (pts[..., 2] > -tolerance)

    def mass_centre(self) -> np.ndarray:
        """Centroid (3,) of the filled columns (each from the table up to its height)."""
        h = np.where(np.isfinite(self.heights), np.clip(self.heights, 0.0, None), 0.0)
        total = h.sum()
        ix, iy = np.meshgrid(np.arange(h.shape[0]), np.arange(h.shape[1]), indexing="ij")
        xs = self.origin[0] + (ix + 0.5) * self.cell
        ys = self.origin[1] + (iy + 0.5) * self.cell
        if total <= 0:
            return np.array([xs.mean(), ys.mean(), 0.0])
        return np.array([(h * xs).sum() / total, (h * ys).sum() / total, 0.5 * (h * h).sum() / total])


def voxel_downsample(points: np.ndarray, size: float) -> np.ndarray:
    """The mean point (M, 3) of each occupied ``size`` voxel of ``points`` (N, 3), on the grid
    Open3D's ``voxel_down_sample`` uses (cells from the points' minimum minus half a voxel), so
    the same points come out, in another order."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 3))
    lo = pts.min(axis=0) - 0.5 * size
    idx = np.floor((pts - lo) / size).astype(np.int64)
    _, inverse, counts = np.unique(idx, axis=0, return_inverse=True, return_counts=True)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse.reshape(-1), pts)
    return sums / counts[:, None]


def _grid(lo, hi, counts) -> np.ndarray:
    """(prod(counts), 3) points on a regular grid spanning the box [lo, hi] (counts per axis;
    a count of 1 takes the middle)."""
    axes = [np.linspace(low, high, c) if c > 1 else np.array([(low + high) / 2])
            for low, high, c in zip(lo, hi, counts, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass(frozen=True)
class GripperChecks:
    """The checks' parameters (metres, counts) and the checks themselves.

    Attributes:
        open_width: opening at which the fingers are checked (the evaluation harness opens to
            the full stroke); None: ``width + pad_clearance`` per grasp.
        pad_clearance: see ``open_width``.
        table_clearance: lowest allowed gripper corner (object-frame z).
        max_depth, depth_step: grasp depth: a grasp whose gripper collides is tried again backed
            away along its approach by ``depth_step``, ``2 depth_step``, ... up to ``max_depth``.
        depth_penalty: a grasp at depth ``d`` has its score multiplied by
            ``1 - depth_penalty * d / max_depth`` (contacts near the pads' tips hold less).
        collision_margin: growth of the gripper boxes for the cloud-point test.
        collision_tolerance: cloud points allowed inside the gripper (noise).
        approach_sweep: the cloud-point test (the object's cloud and :meth:`clear_of_points`' other
            objects) covers the gripper's path in from a pre-grasp this far back along the
            approach: each finger and the palm swept back by it (the executor's
            ``pre_grasp_distance``; 0: the grasp pose only). The height map and the shadow are
            tested at the grasp pose only.
        use_heightmap: test the gripper against the height-map solid.
        heightmap_cell, heightmap_tolerance: grid cell and depth tolerance of that test.
        min_support: fewest cloud points between the pads.
        voxel_size: the cloud is downsampled on this grid before the checks.
        min_points: fewer (downsampled) points: no grasp passes.
        shadow_depths, shadow_tolerance, shadow_gap: the occluded space, when the sensor's
            position is known (:meth:`shadow`): at most ``shadow_tolerance`` of its points may lie
            inside the gripper (None: not checked).
        gripper: gripper dimensions.
    """

    open_width: Optional[float] = STROKE
    pad_clearance: float = 0.01
    table_clearance: float = 0.002
    max_depth: float = 0.016
    depth_step: float = 0.004
    depth_penalty: float = 0.3
    collision_margin: float = 0.001
    collision_tolerance: int = 2
    approach_sweep: float = PRE_GRASP_DISTANCE
    use_heightmap: bool = True
    heightmap_cell: float = 0.004
    heightmap_tolerance: float = 0.003
    min_support: int = 5
    voxel_size: float = 0.003
    min_points: int = 10
    shadow_depths: tuple[float, ...] = (0.008, 0.016, 0.024, 0.032, 0.040)
    shadow_tolerance: Optional[int] = 10
    shadow_gap: float = 0.005
    gripper: GripperSpec = field(default_factory=GripperSpec)

    # -- the public checks ----------------------------------------------------------------
    def clear_of_table(self, grasps: GraspSet) -> np.ndarray:
        """bool (G,): every corner of the gripper boxes, opened as checked, of each grasp
        (object frame, table at ``z = 0``) lies at least ``table_clearance`` above the table."""
        if len(grasps) == 0:
            return np.zeros(0, dtype=bool)
        return self.clear_of_table_at(grasps.centres, grasps.rotations, self.opening(grasps.widths))

    def table_free(self, grasps: GraspSet) -> GraspSet:
        """The grasps whose gripper clears the table at some depth, each moved to the first such
        depth, order kept. Needs no cloud."""
        R, width = grasps.rotations, grasps.widths
        opening = self.opening(width)

        def clear(c: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self.clear_of_table_at(c, R[idx], opening[idx]), np.zeros(len(idx), dtype=int)

        ok, centres, _, _ = self.at_first_depth(grasps.centres, R, clear)
        return GraspSet(GraspPoses(centres[ok], R[ok], width[ok]), grasps.scores[ok], grasps.frame)

    def collision_free(self, points: np.ndarray, grasps: GraspSet, viewpoint: np.ndarray | None = None) -> GraspSet:
        """The grasps (object frame) that pass every check against the cloud (object frame) at
        some depth, each moved to the first depth that passes with its score lowered by
        ``depth_penalty`` there, order kept (deep grasps' scores may then be out of order).
        ``viewpoint``: the sensor's position (3,), object frame, for the occlusion check."""
        return self.cloud_checker(points, viewpoint)(grasps)

    def cloud_checker(self, points: np.ndarray, viewpoint: np.ndarray | None = None) -> Callable[[GraspSet], GraspSet]:
        """:meth:`collision_free` against one cloud as a function ``GraspSet -> GraspSet``: the
        cloud is downsampled, its height map and its shadow built once, for grasps checked in
        blocks."""
        pts = np.asarray(points, dtype=float)
        pts = pts[np.all(np.isfinite(pts), axis=1)] if pts.ndim == 2 else np.zeros((0, 3))
        P = voxel_downsample(pts, self.voxel_size) if len(pts) >= self.min_points else np.zeros((0, 3))
        P = P[np.lexsort((P[:, 2], P[:, 1], P[:, 0]))]  # no normals needed here
        hmap = self.height_map(P)[1] if len(P) >= self.min_points else None
        unseen = self.shadow(P, viewpoint, hmap)

        def check(grasps: GraspSet) -> GraspSet:
            if len(grasps) == 0 or hmap is None:
                return grasps.subset(np.zeros(0, dtype=int))
            R, width = grasps.rotations, grasps.widths
            ok, centres, _, depth = self.checked(P, hmap, grasps.centres, R, width, self.opening(width), unseen)
            scores = grasps.scores * self.depth_factor(depth)
            return GraspSet(GraspPoses(centres[ok], R[ok], width[ok]), scores[ok], grasps.frame)

        return check

    def clear_of_points(self, points: np.ndarray, grasps: GraspSet) -> np.ndarray:
        """bool (G,): at most ``collision_tolerance`` of ``points`` (K, 3, the grasps' frame: the
        rest of a scene, e.g. the other objects; downsampled on ``voxel_size``) lie inside each
        grasp's gripper, opened as checked (the finger and palm boxes of :meth:`cloud_counts`)."""
        if len(grasps) == 0:
            return np.zeros(0, dtype=bool)
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) == 0:
            return np.ones(len(grasps), dtype=bool)
        P = voxel_downsample(pts, self.voxel_size)
        hits, _ = self.cloud_counts(P, grasps.centres, grasps.rotations, grasps.widths, self.opening(grasps.widths),
                                    support=False, limit=self.collision_tolerance, sweep=self.approach_sweep)
        return hits <= self.collision_tolerance

    # -- building blocks (the antipodal planner runs them on its own candidates) ----------------
    def height_map(self, P: np.ndarray) -> tuple[cKDTree, HeightMap]:
        """KD-tree of the downsampled cloud ``P`` (M, 3) and its height map, whose gaps are
        closed over 1.5 x the median point spacing."""
        tree = cKDTree(P)
        spacing = float(np.median(tree.query(P, k=2)[0][:, 1]))
        return tree, HeightMap.build(P, self.heightmap_cell,
                                     close_radius=int(np.ceil(1.5 * spacing / self.heightmap_cell)))

    def opening(self, width: np.ndarray) -> np.ndarray:
        """(G,) jaw opening at which the gripper is checked: ``open_width`` when set, else
        ``width + pad_clearance`` within the stroke; never narrower than the grasp."""
        opening = (np.full(len(width), self.open_width) if self.open_width is not None
                   else np.minimum(width + self.pad_clearance, self.gripper.max_width))
        return np.maximum(opening, width)

    def depth_factor(self, depth: np.ndarray) -> np.ndarray:
        """(G,) score factors ``1 - depth_penalty * depth / max_depth`` (1 at depth 0)."""
        if self.max_depth <= 0:
            return np.ones(len(depth))
        return 1.0 - self.depth_penalty * np.asarray(depth, dtype=float) / self.max_depth

    def depths(self) -> np.ndarray:
        """The grasp depths tried, m: 0, ``depth_step``, ... ``max_depth``."""
        return depth_steps(self.max_depth, self.depth_step)

    def at_first_depth(self, centres: np.ndarray, R: np.ndarray, test) -> tuple[np.ndarray, ...]:
        """Try every grasp at the depths of :meth:`depths` in turn until ``test`` passes it.

        ``test(c (K, 3), idx (K,))`` checks grasps ``idx`` with their centres moved to ``c`` and
        returns (passed (K,) bool, value (K,) int). Returns (ok (G,) bool, centres (G, 3) at the
        first depth that passed (unchanged where none did), value (G,) there, depth (G,) m)."""
        ok = np.zeros(len(centres), dtype=bool)
        out, value = np.array(centres, dtype=float, copy=True), np.zeros(len(centres), dtype=int)
        chosen = np.zeros(len(centres))
        for depth in self.depths():
            todo = np.nonzero(~ok)[0]
            if len(todo) == 0:
                break
            c = backed_off(centres[todo], R[todo], depth)
            passed, val = test(c, todo)
            idx = todo[passed]
            ok[idx], out[idx], value[idx], chosen[idx] = True, c[passed], val[passed], depth
        return ok, out, value, chosen

    def checked(self, P: np.ndarray, hmap: HeightMap, centres: np.ndarray, R: np.ndarray, width: np.ndarray,
                opening: np.ndarray, unseen: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every check at the depths of :meth:`depths`: (ok (G,) bool, centres (G, 3) moved to
        the first depth that passed (unchanged where none did), support (G,) int points in the
        closing region there, depth (G,) m). ``unseen``: :meth:`shadow`'s points (K, 3)."""
        unseen = np.zeros((0, 3)) if unseen is None or self.shadow_tolerance is None else unseen

        def passes(c: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            Rt, wt, ot = R[idx], width[idx], opening[idx]
            good = self.clear_of_table_at(c, Rt, ot)
            if self.use_heightmap and good.any():
                good[good] = self.clear_of_heightmap(c[good], Rt[good], ot[good], hmap)
            # the shadow before the cloud: on partial views it rejects most of what the height map
            # passes, the cloud test almost nothing more (the same result, in either order)
            if len(unseen) and good.any():
                hits, _ = self.cloud_counts(unseen, c[good], Rt[good], wt[good], ot[good], support=False,
                                            limit=self.shadow_tolerance)
                good[good] = hits <= self.shadow_tolerance
            support = np.zeros(len(idx), dtype=int)
            if good.any():
                hits, support[good] = self.cloud_counts(P, c[good], Rt[good], wt[good], ot[good],
                                                        limit=self.collision_tolerance, sweep=self.approach_sweep)
                good[good] = (hits <= self.collision_tolerance) & (support[good] >= self.min_support)
            return good, support

        return self.at_first_depth(centres, R, passes)

    def shadow(self, P: np.ndarray, viewpoint: np.ndarray | None, hmap: HeightMap | None = None) -> np.ndarray:
        """Points (K, 3) where the unseen back of the object may be: each point of the
        downsampled cloud ``P`` (M, 3) pushed away from the sensor at ``viewpoint`` (3,), along
        its line of sight, by each of ``shadow_depths``; less those above the table by under 2 mm,
        those within ``shadow_gap`` of ``P`` and those inside the height map ``hmap``'s solid (its
        own check covers them, and counting them again would be most of the work). A finger
        that closes on the hidden side of an object otherwise lands on whatever the camera did not
        see (most of the planners' top grasps that collided in simulation, docs/DESIGN_NOTES.md).
        Empty without a viewpoint, with the check off, or with a viewpoint within
        ``MIN_SENSOR_RANGE`` of the cloud (no sensor sees from there: a cloud in a frame whose
        origin is not the sensor's)."""
        if viewpoint is None or self.shadow_tolerance is None or len(P) == 0:
            return np.zeros((0, 3))
        ray = P - np.asarray(viewpoint, dtype=float).reshape(1, 3)
        dist = np.linalg.norm(ray, axis=1, keepdims=True)
        if dist.min() < MIN_SENSOR_RANGE:
            return np.zeros((0, 3))
        ray /= dist
        S = np.concatenate([P + d * ray for d in self.shadow_depths])
        S = S[S[:, 2] > 0.002]
        if hmap is not None and len(S):
            S = S[~hmap.solid(S, self.heightmap_tolerance)]
        if len(S) == 0:
            return S
        return S[cKDTree(P).query(S, k=1)[0] > self.shadow_gap]

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Gripper boxes in the grasp frame as ``(lo (3,), hi (3,), side)``: the box's x range
        is ``[lo_x, hi_x] + side * opening / 2`` (side -1 / +1 for the two jaws, 0 for the
        palm). Two pads, two finger bars (from the pads' back edge to the palm face), the palm."""
        g = self.gripper
        pw, pl, t = g.pad_width / 2, g.pad_length / 2, g.pad_thickness
        sb, ft = g.finger_setback, g.finger_thickness
        out = []
        for side in (-1.0, 1.0):
            for x0, x1, z0, z1 in ((0.0, t, -pl, pl), (sb, sb + ft, -g.palm_offset, -pl)):
                xs = sorted((side * x0, side * x1))
                out.append((np.array([xs[0], -pw, z0]), np.array([xs[1], pw, z1]), side))
        px, py, _ = g.palm_size
        out.append((np.array([-px / 2, -py / 2, -g.tcp_depth]),
                    np.array([px / 2, py / 2, -g.palm_offset]), 0.0))
        return out

    @staticmethod
    def to_world(centres: np.ndarray, R: np.ndarray, opening: np.ndarray, local: np.ndarray,
                  side: np.ndarray) -> np.ndarray:
        """Grasp-frame points ``local`` (K, 3), moved ``side (K,) * opening / 2`` along x, in the
        parent frame for every grasp: (G, K, 3). One matrix product for the rotations."""
        # torch's matrix product, not numpy's: numpy's BLAS threads keep spinning after the
        # call and slow the next torch call (docs/DESIGN_NOTES.md)
        import torch

        def t(a):
            return torch.tensor(np.asarray(a, dtype=np.float32))

        Rt = t(R)
        rot = (t(local) @ Rt.permute(2, 0, 1).reshape(3, -1)).reshape(len(local), len(R), 3).permute(1, 0, 2)
        shift = (0.5 * t(opening))[:, None, None] * t(side)[None, :, None] * Rt[:, None, :, 0]
        return (rot + shift + t(centres)[:, None, :]).numpy()

    def box_samples(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame points (K, 3) and jaw sides (K,) on the gripper boxes: ``"corners"``
        (8 per box) or ``"volume"`` (grids; pads and bars inset by a quarter of their
        thickness, so that a pad next to the object does not read as inside it)."""
        if kind not in ("corners", "volume"):
            raise ValueError(f"kind must be 'corners' or 'volume', got {kind!r}")
        return self._corner_samples if kind == "corners" else self._volume_samples

    @cached_property
    def _corner_samples(self) -> tuple[np.ndarray, np.ndarray]:
        return self._box_samples("corners")

    @cached_property
    def _volume_samples(self) -> tuple[np.ndarray, np.ndarray]:
        return self._box_samples("volume")

    def _box_samples(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`box_samples`, computed (once per instance, read-only)."""
        pts, sides = [], []
        for lo, hi, side in self.boxes():
            if kind == "corners":
                grid = lo + _grid((0, 0, 0), (1, 1, 1), (2, 2, 2)) * (hi - lo)
            elif side == 0.0:
                grid = _grid(lo, hi, (4, 3, 4))
            else:
                inset = np.array([0.25 * (hi[0] - lo[0]), 0.0, 0.0])
                grid = _grid(lo + inset, hi - inset, (2, 3, 4))
            pts.append(grid)
            sides.append(np.full(len(grid), side))
        pts, sides = np.concatenate(pts), np.concatenate(sides)
        pts.setflags(write=False)
        sides.setflags(write=False)
        return pts, sides

    def clear_of_table_at(self, centres: np.ndarray, R: np.ndarray, opening: np.ndarray) -> np.ndarray:
        """bool (G,): every gripper box corner is at least ``table_clearance`` above the table.

        In closed form: a box's lowest corner has, along each of its axes, whichever of the
        two faces the grasp's rotation puts lower (``z = c_z + sum_a R[2, a] p_a``), so no
        corner is computed."""
        R = np.asarray(R, dtype=float)
        r2 = R[:, 2, :]                                              # (G, 3): world z of each grasp axis
        lowest = np.full(len(R), np.inf)
        for lo, hi, side in self.boxes():
            z = np.minimum(r2 * lo, r2 * hi).sum(axis=1) + side * 0.5 * np.asarray(opening) * r2[:, 0]
            lowest = np.minimum(lowest, z)
        return np.asarray(centres)[:, 2] + lowest >= self.table_clearance

    def clear_of_heightmap(self, centres, R, opening, hmap: HeightMap) -> np.ndarray:
        """bool (G,): no sample point of the gripper boxes lies inside the height-map solid
        (compiled: each grasp stops at its first point inside, gpnet_ros.gripper.box_kernels)."""
        local, side = self.box_samples("volume")
        if len(centres) == 0:
            return np.zeros(0, dtype=bool)
        return ~any_in_solid(_f64(centres), _f64(R), 0.5 * _f64(opening), _f64(local), _f64(side),
                             _f64(hmap.origin), float(hmap.cell), _f64(hmap.heights), float(self.heightmap_tolerance))

    def cloud_counts(self, P, centres, R, width, opening, support: bool = True, limit: int = -1,
                     sweep: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Per grasp: cloud points inside the gripper, and points in the closing region (both
        (G,) int; the second all zero when ``support`` is False). For this count each finger is
        one box from its pad's inner face to the back of its bar (``pad_length/2`` down to the
        palm face), a little larger than the pad + bar pair; all boxes are grown by
        ``collision_margin``. ``limit`` >= 0: a grasp's count stops at ``limit + 1`` points
        inside (its closing-region count is then partial): enough to compare with a tolerance.
        ``sweep`` >= 0: the finger and palm boxes reach that much further back along -approach
        (the path in from a pre-grasp). Compiled loops (gpnet_ros.gripper.box_kernels)."""
        g = self.gripper
        if len(centres) == 0:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        finger = np.array([g.pad_width / 2, g.pad_length / 2,
                           max(g.pad_thickness, g.finger_setback + g.finger_thickness), g.palm_offset])
        palm = np.array([g.palm_size[0] / 2, g.palm_size[1] / 2, g.tcp_depth])
        reach = 0.5 * _f64(width) + 0.003
        return box_hits(_f64(P).reshape(-1, 3), _f64(centres), _f64(R), 0.5 * _f64(opening), reach, finger, palm,
                        float(self.collision_margin), int(limit), bool(support), float(sweep))


def _f64(a) -> np.ndarray:
    """A C-contiguous float64 copy of ``a`` where it is not one already (the kernels' input)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def open_gripper_bounds(spec: GripperSpec) -> np.ndarray:
    """Points (K, 3) in the TCP frame that bound the gripper opened to its full stroke: the pads'
    outer tip corners and the palm's corners (the executor keeps them above the table)."""
    h = spec.max_width / 2 + spec.pad_thickness
    pts = [(sx * h, sy * spec.pad_width / 2, spec.pad_length / 2) for sx in (-1, 1) for sy in (-1, 1)]
    px, py, _ = spec.palm_size
    for z in (-spec.palm_offset, -spec.tcp_depth):
        pts += [(sx * px / 2, sy * py / 2, z) for sx in (-1, 1) for sy in (-1, 1)]
    return np.array(pts)
