"""The classical baseline: sample antipodal contact pairs on the cloud, then filter and score them.

This is the "sample, then evaluate" pipeline GPNet argues against (paper, sections 1-2): every
candidate is built from local surface geometry, checked against a box model of the gripper and
ranked by a hand-made quality. No learning.

Frames and units
----------------
* Input points and output grasps are in the OBJECT frame (DESIGN.md section 2): origin on the
  table under the object's centre, z up, the table plane at ``z = 0``; metres, radians.
* Grasp (TCP) frame: origin between the pads, ``+x`` closing axis (from contact ``c1`` to
  ``c2``), ``+z`` approach (palm -> object), ``y = z x x``. The gripper model below is the one
  of :class:`gpnet_ros.sim.gripper.GripperSpec` (Robotiq 2F-85 sizes), in that frame.

Pipeline (:meth:`AntipodalPlanner.plan`)
----------------------------------------
1. **Preprocess.** Voxel-downsample the cloud (Open3D, ``voxel_size``), estimate normals
   (Open3D PCA over a hybrid ball, ``normal_radius`` / ``normal_max_nn``) and orient them
   outward: towards ``viewpoint`` when it is set (a surface seen by a camera faces it), else
   away from the cloud's centroid (right for convex-ish objects; it flips the normals of
   surfaces seen from inside a cavity, such as a mug's inner wall).
2. **Height map.** The highest observed point per ``heightmap_cell`` column of the table. The
   object is assumed to fill every column it was seen in, from the table up to that height
   (a "2.5-D" completion: true for objects seen from above without overhangs; under a mug's
   handle it is conservative). Gaps narrower than about three point spacings are closed (a
   morphological closing of the filled cells, radius ``1.5 x`` the median point spacing), so
   sparse sampling leaves no holes and the outline does not grow. The height map gives the
   width of single-contact grasps, a gripper collision test with the unseen part of the
   object, and the mass-centre estimate (the centroid of the filled columns: unlike the
   cloud's centroid it is not pulled towards the side the camera saw).
3. **Contacts.** ``num_samples`` points ``c1`` are drawn (seeded ``rng``). For each, ``c2`` is
   drawn uniformly among the cloud points with ``min_width <= |c2 - c1| <= max_width -
   width_clearance`` whose contact line ``v = (c2 - c1) / |c2 - c1|`` lies in both friction
   cones (outward normals ``n1``, ``n2``)::

       v . (-n1) >= cos(atan(friction))   and   v . n2 >= cos(atan(friction))

   Where no ``c2`` exists (the far side was not observed) and ``single_contact`` is on, a
   *single-contact* candidate closes along ``a = -n1`` instead (only where ``a`` is within
   ``single_contact_max_tilt`` of horizontal: with the object on the table and the camera
   above, the unseen far side is a side face, the bottom is on the table); its second
   contact comes from the height map (step 4), and only where the surface around ``c1`` is
   flat enough to trust its normal (``single_contact_min_flatness``: the mean ``n1 . n_j``
   over the points within half a pad width; a box edge, where the estimate blends two faces'
   normals into a diagonal, scores ~0.85, a face ~1, a 2 cm radius cylinder ~0.96).
4. **Poses.** Each candidate gets ``num_pitch`` approach angles ``phi`` evenly spaced in
   ``[-pi/2, pi/2]`` (``phi = 0`` the most top-down approach, see
   :func:`~gpnet_ros.core.grasp_geometry.contacts_to_pose`; this range never approaches from
   below). Single-contact widths: march from ``c1`` along ``a`` in ``march_step`` steps through
   the cross-section of the pads (5 lines: the pad centre line and 80 % out to each pad edge);
   a step is solid where any line lies inside the height-map solid. The width is where the
   first solid run ends (a gap of 2 steps ends it); if it does not end within the stroke,
   or is below ``min_width``, the candidate is dropped. What the march sees is a lower bound
   (the far side is unseen, and round objects bulge out under the silhouette), so the width
   becomes ``w_seen + beta (max_width - width_clearance - w_seen)``
   (``single_contact_width_bias``): the grasp centre moves towards the unseen side, which
   gets more of the open jaw's clearance. With the default ``beta = 1`` the width is the
   largest contact distance and the open near pad sits 2.5 mm outside the seen surface; the
   march then only decides whether the object ends within the stroke. In PyBullet trials
   (``TrialConfig.for_predictions``, full opening; soda can, bottle, mug, toy car, bowl,
   cuboid, 5 objects x 3 views each, top 10 after NMS) beta = 0 / 0.5 / 1 lifted
   83 / 86 / 91 % of the grasps: collisions with the unseen side fall faster than the cost
   of pushing the object by the offset rises. Without single-contact grasps 91 % of far
   fewer grasps succeed, and 52 of the 90 views get no grasp at all.
5. **Gripper checks** (grasp frame, fingers opened to ``open_width``, or to ``width +
   pad_clearance`` when ``open_width`` is None). Dropped when:

   * the approach points up (``approach_z > max_approach_z``);
   * any corner of a pad, finger bar or the palm box is below ``table_clearance``;
   * more than ``collision_tolerance`` (downsampled) cloud points lie inside a finger (one box
     per jaw covering its pad and finger bar) or the palm, boxes grown by ``collision_margin``;
   * a sample point of those boxes lies inside the height-map solid (deeper than
     ``heightmap_tolerance``);
   * fewer than ``min_support`` points lie in the closing region ``|x| <= width/2 + 3 mm``,
     ``|y| <= pad_width/2``, ``|z| <= pad_length/2``.

   A grasp that fails is tried again at a greater *depth*: the gripper backed away from the
   contacts along its approach in ``depth_step`` steps up to ``max_depth``, the contacts still
   on the 37 mm pads (graspnet's ``depth``). The first depth that passes is kept and the grasp
   centre (the TCP the arm goes to) moves with it. Without this, objects lower than about
   35 mm (a pen lying down, a plate) had no grasp: with the pads centred on the contacts, the
   lower half of a top-down pad reached into the table.

6. **Score** in ``[0, 1]``, a weighted mean of four terms::

       score = (w_align q_align + w_support q_support + w_centre q_centre + w_top q_top)
               / (w_align + w_support + w_centre + w_top)

       q_align   = 1 - (theta1 + theta2) / (2 atan(friction))  angles of v to -n1 and to n2
                   (single-contact grasps: ``single_contact_alignment``, the far normal is unseen)
       q_support = min(1, points in the closing region / support_ref)
       q_centre  = exp(-d^2 / (2 centre_sigma^2)), d = distance of the mass-centre estimate
                   (height-map centroid, step 2) from the closing line (gravity and the
                   shake twist the object about it)
       q_top     = -approach_z  (1 top-down, 0 horizontal)

Cost: everything is vectorised (the per-grasp point transforms are one matrix product per
block of grasps). Measured on one pinned core of a machine busy with another job, 300 samples
x 9 pitches: 28-58 ms for 1024-point clouds and 37-106 ms for 4096 points (rendered views of
six categories and a synthetic box, median of 5 runs each).

Physics (``TrialConfig.for_predictions``, top 10 after NMS 40 mm / 60 deg, ``viewpoint`` set,
objects ``generate_object(category, 10..17)``, 3 views each; the parameters were tuned on
seeds 0..4): success rate cylinder 83 %, soda can 91 %, bottle 78 %, mug 93 %, toy car 88 %,
tissue box 98 %, cuboid 96 %, bowl 79 %; 89 % overall. Views with no grasp are objects wider
than the stroke in every horizontal direction, bar a few near top-down views of boxes whose
sides are barely seen.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import open3d as o3d
from scipy import ndimage
from scipy.spatial import cKDTree

from gpnet_ros.core.grasp_geometry import GraspPoses, backed_off, contacts_to_pose, depth_steps
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.sim.gripper import GripperSpec

#: Grasps per block in the cloud-in-box counts (bounds memory to ~block x points x 3 floats).
_BLOCK = 512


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
    axes = [np.linspace(l, h, c) if c > 1 else np.array([(l + h) / 2]) for l, h, c in zip(lo, hi, counts)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass
class AntipodalPlanner:
    """Sample-then-score antipodal grasp planner on partial object clouds (module docstring).

    Attributes (metres, radians, counts):
        num_samples: first contacts ``c1`` drawn per call.
        num_pitch: approach angles per contact pair, evenly over ``[-pi/2, pi/2]`` (odd counts
            include the top-down ``phi = 0``).
        friction: Coulomb coefficient ``gamma`` of the friction cones.
        max_width: gripper stroke; contacts are at most ``max_width - width_clearance`` apart.
        width_clearance: room left between the open pads and the contacts.
        min_width: smallest contact distance.
        voxel_size, normal_radius, normal_max_nn: preprocessing (Open3D).
        viewpoint: optional (3,) sensor position in the object frame; normals face it.
        single_contact: propose single-contact grasps where no antipodal partner is observed.
        single_contact_alignment: their ``q_align``.
        single_contact_max_tilt: largest angle of their closing axis to the table plane (the
            unseen far side of an object on a table is a side, not its bottom).
        march_step: step of the single-contact width march.
        single_contact_min_flatness: smallest mean ``n1 . n_j`` over the points within half a
            pad width of ``c1`` (edges, where the normal is a blend of two faces, fail).
        single_contact_width_bias: fraction ``beta`` of the room left in the stroke added to
            the width a single-contact march saw (see step 4).
        open_width: opening at which the fingers are checked (the evaluation harness opens to
            the full stroke); None: ``width + pad_clearance`` per grasp.
        pad_clearance: see ``open_width``.
        table_clearance: lowest allowed gripper corner (object-frame z).
        max_depth, depth_step: grasp depth. A grasp whose gripper collides is tried again
            backed away along its approach by ``depth_step``, ``2 depth_step``, ... up to
            ``max_depth`` (the contacts stay on the pads); the first depth that passes every
            check is kept, its centre moved by ``-depth * approach`` (step 5).
        depth_penalty: a grasp at depth ``d`` has its score multiplied by
            ``1 - depth_penalty * d / max_depth`` (contacts near the pads' tips hold less).
        collision_margin: growth of the gripper boxes for the cloud-point test.
        collision_tolerance: cloud points allowed inside the gripper (noise).
        use_heightmap: test the gripper against the height-map solid (also needed for
            single-contact grasps).
        heightmap_cell, heightmap_tolerance: grid cell and depth tolerance of that test.
        min_support: fewest cloud points between the pads.
        support_ref: points between the pads that give ``q_support = 1``.
        centre_sigma: length scale of ``q_centre``.
        max_approach_z: largest allowed world-z component of the approach.
        w_align, w_support, w_centre, w_top: score weights.
        min_points: fewer (downsampled) points give an empty result.
        gripper: gripper dimensions.
    """

    num_samples: int = 300
    num_pitch: int = 9
    friction: float = 0.5
    max_width: float = 0.085
    width_clearance: float = 0.005
    min_width: float = 0.005
    voxel_size: float = 0.003
    normal_radius: float = 0.01
    normal_max_nn: int = 30
    viewpoint: Optional[np.ndarray] = None
    single_contact: bool = True
    single_contact_alignment: float = 0.2
    single_contact_max_tilt: float = float(np.deg2rad(30.0))
    single_contact_width_bias: float = 1.0
    single_contact_min_flatness: float = 0.93
    march_step: float = 0.002
    open_width: Optional[float] = 0.085
    pad_clearance: float = 0.01
    table_clearance: float = 0.002
    max_depth: float = 0.016
    depth_step: float = 0.004
    depth_penalty: float = 0.3
    collision_margin: float = 0.001
    collision_tolerance: int = 2
    use_heightmap: bool = True
    heightmap_cell: float = 0.004
    heightmap_tolerance: float = 0.003
    min_support: int = 5
    support_ref: int = 40
    centre_sigma: float = 0.04
    max_approach_z: float = 0.0
    w_align: float = 0.35
    w_support: float = 0.2
    w_centre: float = 0.3
    w_top: float = 0.15
    min_points: int = 10
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "antipodal"

    # ------------------------------------------------------------------
    def preprocess(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Downsampled points (M, 3) and outward unit normals (M, 3), object frame, in a
        canonical (lexicographic) order so that results do not depend on Open3D's internals."""
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(voxel_downsample(points, self.voxel_size)))
        if len(pcd.points) < 3:
            return np.zeros((0, 3)), np.zeros((0, 3))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=self.normal_radius,
                                                                  max_nn=self.normal_max_nn))
        pts = np.asarray(pcd.points)
        nrm = np.asarray(pcd.normals)
        order = np.lexsort((pts[:, 2], pts[:, 1], pts[:, 0]))
        pts, nrm = pts[order], nrm[order]
        if self.viewpoint is not None:
            ref = np.asarray(self.viewpoint, float).reshape(3) - pts  # towards the sensor
        else:
            ref = pts - pts.mean(axis=0)  # away from the centroid
        flip = np.einsum("ij,ij->i", nrm, ref) < 0
        nrm[flip] *= -1
        norm = np.linalg.norm(nrm, axis=1, keepdims=True)
        good = norm[:, 0] > 0.5
        return pts[good], nrm[good] / norm[good]

    # ------------------------------------------------------------------
    def plan(self, points: np.ndarray, rng: np.random.Generator) -> GraspSet:
        """Grasps (object frame) for an object-frame cloud ``points`` (N, 3), best first."""
        pts = np.asarray(points, dtype=float)
        if pts.size == 0:
            return GraspSet.empty()
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must be (N, 3), got {pts.shape}")
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) < self.min_points:
            return GraspSet.empty()
        P, N = self.preprocess(pts)
        if len(P) < self.min_points:
            return GraspSet.empty()
        tree, hmap = self._height_map(P)
        com = hmap.mass_centre()

        c1, axis, width, q_align, single = self._contacts(P, N, tree, rng)
        if len(c1) == 0:
            return GraspSet.empty()
        phis = np.linspace(-np.pi / 2, np.pi / 2, self.num_pitch) if self.num_pitch > 1 else np.zeros(1)
        k = len(phis)
        c1 = np.repeat(c1, k, axis=0)
        axis = np.repeat(axis, k, axis=0)
        width = np.repeat(width, k)
        q_align = np.repeat(q_align, k)
        single = np.repeat(single, k)
        phi = np.tile(phis, len(c1) // k)
        R = contacts_to_pose(c1, c1 + axis, phi).rotations
        keep = R[:, 2, 2] <= self.max_approach_z + 1e-9
        c1, axis, width, q_align, single, R = (a[keep] for a in (c1, axis, width, q_align, single, R))

        if np.any(single):
            w_single = self._march_widths(c1[single], R[single], hmap)
            width[single] = w_single
        ok = np.isfinite(width)
        c1, axis, width, q_align, single, R = (a[ok] for a in (c1, axis, width, q_align, single, R))
        centres = c1 + 0.5 * width[:, None] * axis
        opening = self._opening(width)

        ok, tcp, support, depth = self._checked(P, hmap, centres, R, width, opening)
        if not np.any(ok):
            return GraspSet.empty()
        mids, centres, R, width, q_align, support, depth = (
            a[ok] for a in (centres, tcp, R, width, q_align, support, depth))

        # scored on the contacts' midpoints (the closing line), lowered for depth once
        scores = self._score(mids, R, q_align, support, com) * self._depth_factor(depth)
        order = np.argsort(-scores, kind="stable")
        poses = GraspPoses(centres[order], R[order], width[order])
        return GraspSet(poses, scores[order], "object")

    def _height_map(self, P: np.ndarray) -> tuple[cKDTree, HeightMap]:
        """KD-tree of the downsampled cloud ``P`` (M, 3) and its height map, whose gaps are
        closed over 1.5 x the median point spacing (module docstring, step 2)."""
        tree = cKDTree(P)
        spacing = float(np.median(tree.query(P, k=2)[0][:, 1]))
        return tree, HeightMap.build(P, self.heightmap_cell,
                                     close_radius=int(np.ceil(1.5 * spacing / self.heightmap_cell)))

    def clear_of_table(self, grasps: GraspSet) -> np.ndarray:
        """bool (G,): every corner of the gripper boxes, opened as this planner checks them, of
        each grasp (object frame, table at ``z = 0``) lies at least ``table_clearance`` above
        the table. Needs no cloud: for filtering other planners' grasps."""
        if len(grasps) == 0:
            return np.zeros(0, dtype=bool)
        return self._clear_of_table(grasps.centres, grasps.rotations, self._opening(grasps.widths))

    def table_free(self, grasps: GraspSet) -> GraspSet:
        """The grasps whose gripper clears the table (as :meth:`clear_of_table`) at some depth,
        each moved to the first such depth, order kept. Needs no cloud."""
        R, width = grasps.rotations, grasps.widths
        opening = self._opening(width)

        def clear(c: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self._clear_of_table(c, R[idx], opening[idx]), np.zeros(len(idx), dtype=int)

        ok, centres, _, _ = self._at_first_depth(grasps.centres, R, clear)
        return GraspSet(GraspPoses(centres[ok], R[ok], width[ok]), grasps.scores[ok], grasps.frame)

    def _opening(self, width: np.ndarray) -> np.ndarray:
        """(G,) jaw opening at which the gripper is checked: ``open_width`` when set, else
        ``width + pad_clearance`` within the stroke; never narrower than the grasp."""
        opening = (np.full(len(width), self.open_width) if self.open_width is not None
                   else np.minimum(width + self.pad_clearance, self.gripper.max_width))
        return np.maximum(opening, width)

    def collision_free(self, points: np.ndarray, grasps: GraspSet) -> GraspSet:
        """The grasps (object frame) that pass this planner's gripper checks against the cloud
        (object frame) at some depth: clear of the table, of the height-map solid and of the
        cloud, with points between the pads; each moved to the first depth that passes (see
        ``max_depth``) with its score lowered by ``depth_penalty`` there, order kept (the scores
        of deep grasps may then be out of order: re-sort when it matters). For filtering other
        planners' grasps."""
        return self.cloud_checker(points)(grasps)

    def cloud_checker(self, points: np.ndarray):
        """:meth:`collision_free` against one cloud as a function ``GraspSet -> GraspSet``: the
        cloud is downsampled and its height map built once, for grasps checked in blocks."""
        pts = np.asarray(points, dtype=float)
        pts = pts[np.all(np.isfinite(pts), axis=1)] if pts.ndim == 2 else np.zeros((0, 3))
        P = voxel_downsample(pts, self.voxel_size) if len(pts) >= self.min_points else np.zeros((0, 3))
        P = P[np.lexsort((P[:, 2], P[:, 1], P[:, 0]))]  # no normals needed here
        hmap = self._height_map(P)[1] if len(P) >= self.min_points else None

        def check(grasps: GraspSet) -> GraspSet:
            if len(grasps) == 0 or hmap is None:
                return grasps.subset(np.zeros(0, dtype=int))
            R, width = grasps.rotations, grasps.widths
            ok, centres, _, depth = self._checked(P, hmap, grasps.centres, R, width, self._opening(width))
            scores = grasps.scores * self._depth_factor(depth)
            return GraspSet(GraspPoses(centres[ok], R[ok], width[ok]), scores[ok], grasps.frame)

        return check

    def _depth_factor(self, depth: np.ndarray) -> np.ndarray:
        """(G,) score factors ``1 - depth_penalty * depth / max_depth`` (1 at depth 0)."""
        if self.max_depth <= 0:
            return np.ones(len(depth))
        return 1.0 - self.depth_penalty * np.asarray(depth, dtype=float) / self.max_depth

    def depths(self) -> np.ndarray:
        """The grasp depths tried, m: 0, ``depth_step``, ... ``max_depth``."""
        return depth_steps(self.max_depth, self.depth_step)

    def _at_first_depth(self, centres: np.ndarray, R: np.ndarray, test) -> tuple[np.ndarray, ...]:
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

    def _checked(self, P: np.ndarray, hmap: HeightMap, centres: np.ndarray, R: np.ndarray, width: np.ndarray,
                 opening: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The gripper checks of step 5 at the depths of :meth:`depths`: (ok (G,) bool, centres
        (G, 3) moved to the first depth that passed (unchanged where none did), support (G,)
        int points in the closing region there, depth (G,) m)."""

        def passes(c: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            Rt, wt, ot = R[idx], width[idx], opening[idx]
            good = self._clear_of_table(c, Rt, ot)
            if self.use_heightmap and good.any():
                good[good] = self._clear_of_heightmap(c[good], Rt[good], ot[good], hmap)
            support = np.zeros(len(idx), dtype=int)
            if good.any():
                hits, support[good] = self._cloud_counts(P, c[good], Rt[good], wt[good], ot[good])
                good[good] = (hits <= self.collision_tolerance) & (support[good] >= self.min_support)
            return good, support

        return self._at_first_depth(centres, R, passes)

    # ------------------------------------------------------------------
    def _contacts(self, P: np.ndarray, N: np.ndarray, tree: cKDTree, rng: np.random.Generator):
        """Candidates: first contact (S, 3), closing axis (S, 3), width (S,) (NaN for
        single-contact ones, filled by the march), q_align (S,), single (S,) bool."""
        m = len(P)
        idx = rng.choice(m, size=min(self.num_samples, m), replace=False)
        p1, n1 = P[idx], N[idx]
        v = P[None, :, :] - p1[:, None, :]  # (S, M, 3)
        d = np.linalg.norm(v, axis=2)
        u = v / np.where(d > 0, d, 1.0)[..., None]
        cos1 = -np.einsum("smi,si->sm", u, n1)
        cos2 = np.einsum("smi,mi->sm", u, N)
        cos_a = 1.0 / np.sqrt(1.0 + self.friction ** 2)
        valid = ((d >= self.min_width) & (d <= self.max_width - self.width_clearance)
                 & (cos1 >= cos_a) & (cos2 >= cos_a))
        keys = np.where(valid, rng.random(valid.shape), -1.0)
        j = np.argmax(keys, axis=1)
        has = valid[np.arange(len(idx)), j]

        rows = np.nonzero(has)[0]
        jj = j[rows]
        axis_p = u[rows, jj]
        theta_max = np.arctan(self.friction)
        theta = np.arccos(np.clip(cos1[rows, jj], -1, 1)) + np.arccos(np.clip(cos2[rows, jj], -1, 1))
        qa_p = np.clip(1.0 - theta / (2.0 * theta_max), 0.0, 1.0)
        parts = [(p1[rows], axis_p, d[rows, jj], qa_p, np.zeros(len(rows), bool))]
        if self.single_contact and self.use_heightmap:
            # Flatness: mean n1 . n_j over the cloud points within half a pad width of c1
            # (1 on a face, ~0.85 on a box edge whose normals the estimate blends).
            d_nb, j_nb = tree.query(p1, k=40, distance_upper_bound=0.5 * self.gripper.pad_width)
            found = np.isfinite(d_nb)
            dots = np.einsum("si,ski->sk", n1, N[np.minimum(j_nb, m - 1)])
            flat = (dots * found).sum(axis=1) / np.maximum(found.sum(axis=1), 1)
            rest = np.nonzero(~has & (np.abs(n1[:, 2]) <= np.sin(self.single_contact_max_tilt))
                              & (flat >= self.single_contact_min_flatness))[0]
            parts.append((p1[rest], -n1[rest], np.full(len(rest), np.nan),
                          np.full(len(rest), float(self.single_contact_alignment)), np.ones(len(rest), bool)))
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(5))

    def _march_widths(self, c1: np.ndarray, R: np.ndarray, hmap: HeightMap) -> np.ndarray:
        """Single-contact widths (G,) from the height map (NaN where none is valid)."""
        g = self.gripper
        max_w = self.max_width - self.width_clearance
        s = np.arange(1, int(np.ceil(max_w / self.march_step)) + 3) * self.march_step  # (S,)
        hy, hz = 0.4 * g.pad_width, 0.4 * g.pad_length
        lines = np.array([[0, 0], [hy, 0], [-hy, 0], [0, hz], [0, -hz]])  # (L, 2) in (y, z)
        # Grasp-frame points (s, y, z) on the L lines, line-major: (L * S, 3).
        local = np.concatenate([np.column_stack([s, np.full_like(s, y), np.full_like(s, z)])
                                for y, z in lines])
        zeros = np.zeros(len(c1))
        q = self._to_world(c1, R, zeros, local, np.zeros(len(local))).reshape(len(c1), len(lines), len(s), 3)
        occ = hmap.solid(q, tolerance=-0.001).any(axis=1)  # (G, S); on the surface counts
        gap = ~occ[:, :-1] & ~occ[:, 1:]
        ends = np.where(gap.any(axis=1), np.argmax(gap, axis=1), -1)  # first 2-step gap
        seen = np.where(ends > 0, s[np.maximum(ends - 1, 0)] + 0.5 * self.march_step, np.nan)
        seen[(ends <= 0) | (seen > max_w) | (seen < self.min_width)] = np.nan
        # The march sees a lower bound: the far side is unseen (and round objects bulge out
        # under their silhouette), so the unseen side gets more of the stroke.
        return seen + self.single_contact_width_bias * (max_w - seen)

    def _boxes(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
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
    def _to_world(centres: np.ndarray, R: np.ndarray, opening: np.ndarray, local: np.ndarray,
                  side: np.ndarray) -> np.ndarray:
        """Grasp-frame points ``local`` (K, 3), moved ``side (K,) * opening / 2`` along x, in the
        parent frame for every grasp: (G, K, 3). One matrix product for the rotations."""
        # torch's matrix product, not numpy's: numpy's BLAS threads go on spinning after the
        # call and slowed the next torch call of a GPNet planner 4x (backbone 25 -> 100 ms)
        import torch

        def t(a):
            return torch.tensor(np.asarray(a, dtype=np.float32))

        Rt = t(R)
        rot = (t(local) @ Rt.permute(2, 0, 1).reshape(3, -1)).reshape(len(local), len(R), 3).permute(1, 0, 2)
        shift = (0.5 * t(opening))[:, None, None] * t(side)[None, :, None] * Rt[:, None, :, 0]
        return (rot + shift + t(centres)[:, None, :]).numpy()

    def _samples(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame points (K, 3) and jaw sides (K,) on the gripper boxes: ``"corners"``
        (8 per box) or ``"volume"`` (grids; pads and bars inset by a quarter of their
        thickness, so that a pad next to the object does not read as inside it)."""
        pts, sides = [], []
        for lo, hi, side in self._boxes():
            if kind == "corners":
                grid = lo + _grid((0, 0, 0), (1, 1, 1), (2, 2, 2)) * (hi - lo)
            elif side == 0.0:
                grid = _grid(lo, hi, (4, 3, 4))
            else:
                inset = np.array([0.25 * (hi[0] - lo[0]), 0.0, 0.0])
                grid = _grid(lo + inset, hi - inset, (2, 3, 4))
            pts.append(grid)
            sides.append(np.full(len(grid), side))
        return np.concatenate(pts), np.concatenate(sides)

    def _clear_of_table(self, centres: np.ndarray, R: np.ndarray, opening: np.ndarray) -> np.ndarray:
        """bool (G,): every gripper box corner is at least ``table_clearance`` above the table."""
        local, side = self._samples("corners")
        z = self._to_world(centres, R, opening, local, side)[..., 2]
        return z.min(axis=1) >= self.table_clearance

    def _clear_of_heightmap(self, centres, R, opening, hmap: HeightMap) -> np.ndarray:
        """bool (G,): no sample point of the gripper boxes lies inside the height-map solid."""
        local, side = self._samples("volume")
        world = self._to_world(centres, R, opening, local, side)
        return ~hmap.solid(world, self.heightmap_tolerance).any(axis=1)

    def _cloud_counts(self, P, centres, R, width, opening) -> tuple[np.ndarray, np.ndarray]:
        """Per grasp: cloud points inside the gripper, and points in the closing region (both
        (G,) int). For this count each finger is one box from its pad's inner face to the back
        of its bar (``pad_length/2`` down to the palm face), a little larger than the pad +
        bar pair; all boxes are grown by ``collision_margin``."""
        g = self.gripper
        m = self.collision_margin
        pw, pl = g.pad_width / 2, g.pad_length / 2
        depth = max(g.pad_thickness, g.finger_setback + g.finger_thickness)
        px, py, _ = g.palm_size
        import torch  # its matrix product, not numpy's: see _to_world

        hits = np.zeros(len(centres), dtype=int)
        support = np.zeros(len(centres), dtype=int)
        Pt = torch.from_numpy(np.ascontiguousarray(P, dtype=np.float32))
        for s0 in range(0, len(centres), _BLOCK):
            sl = slice(s0, s0 + _BLOCK)
            Rb = torch.from_numpy(np.ascontiguousarray(R[sl], dtype=np.float32))
            cb = torch.from_numpy(np.ascontiguousarray(centres[sl], dtype=np.float32))
            # loc[m, g] = (P[m] - c[g]) @ R[g], as one matrix product (M, 3) @ (3, G*3).
            loc = (Pt @ Rb.permute(1, 0, 2).reshape(3, -1)).reshape(len(Pt), -1, 3)
            loc -= torch.einsum("gi,gij->gj", cb, Rb)[None]
            ax, ay, z = loc[..., 0].abs(), loc[..., 1].abs(), loc[..., 2]
            half = torch.from_numpy((0.5 * opening[sl]).astype(np.float32))[None]
            finger = ((ay <= pw + m) & (ax >= half - m) & (ax <= half + depth + m)
                      & (z >= -g.palm_offset - m) & (z <= pl + m))
            palm = ((z <= -g.palm_offset + m) & (z >= -g.tcp_depth - m)
                    & (ax <= px / 2 + m) & (ay <= py / 2 + m))
            hits[sl] = (finger | palm).sum(dim=0).numpy()
            reach = torch.from_numpy((0.5 * width[sl] + 0.003).astype(np.float32))[None]
            closing = (ax <= reach) & (ay <= pw) & (z.abs() <= pl)
            support[sl] = closing.sum(dim=0).numpy()
        return hits, support

    def _score(self, centres, R, q_align, support, com) -> np.ndarray:
        """Scores (G,) in [0, 1] (formula in the module docstring)."""
        a = R[:, :, 0]
        r = com[None, :] - centres
        d = np.linalg.norm(r - np.einsum("gi,gi->g", r, a)[:, None] * a, axis=1)
        q_centre = np.exp(-0.5 * (d / self.centre_sigma) ** 2)
        q_support = np.minimum(1.0, support / float(self.support_ref))
        q_top = np.clip(-R[:, 2, 2], 0.0, 1.0)
        w = np.array([self.w_align, self.w_support, self.w_centre, self.w_top], float)
        terms = np.stack([q_align, q_support, q_centre, q_top], axis=1)
        return np.clip(terms @ w / w.sum(), 0.0, 1.0)


__all__ = ["AntipodalPlanner", "HeightMap"]
