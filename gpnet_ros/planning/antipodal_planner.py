"""The classical baseline: sample antipodal contact pairs on the cloud, then filter and score them.

This is the "sample, then evaluate" pipeline GPNet argues against (paper, sections 1-2): every
candidate is built from local surface geometry, checked against a box model of the gripper
(:mod:`gpnet_ros.gripper.checks`) and ranked by a hand-made quality. No learning. Points and
grasps are in the object frame (docs/ARCHITECTURE.md); the pipeline, its score and its measured
results are in docs/PLANNERS.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Optional

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from gpnet_ros.core.grasp_frame import GraspPoses, contacts_to_pose
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.gripper.checks import GripperChecks, HeightMap, voxel_downsample
from gpnet_ros.gripper.spec import STROKE, GripperSpec

_C = GripperChecks  # the gripper checks' defaults are this planner's


@dataclass
class AntipodalPlanner:
    """Sample-then-score antipodal grasp planner on partial object clouds (docs/PLANNERS.md).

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
            the width a single-contact march saw (docs/PLANNERS.md, step 4).
        open_width, pad_clearance, table_clearance, max_depth, depth_step, depth_penalty,
        collision_margin, collision_tolerance, approach_sweep, use_heightmap (also needed for single-contact
        grasps), heightmap_cell, heightmap_tolerance, min_support: the gripper checks'
            parameters (:class:`~gpnet_ros.gripper.checks.GripperChecks`, :attr:`checks`).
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
    max_width: float = STROKE
    width_clearance: float = 0.005
    min_width: float = 0.005
    voxel_size: float = _C.voxel_size
    normal_radius: float = 0.01
    normal_max_nn: int = 30
    viewpoint: Optional[np.ndarray] = None
    single_contact: bool = True
    single_contact_alignment: float = 0.2
    single_contact_max_tilt: float = float(np.deg2rad(30.0))
    single_contact_width_bias: float = 1.0
    single_contact_min_flatness: float = 0.93
    march_step: float = 0.002
    open_width: Optional[float] = _C.open_width
    pad_clearance: float = _C.pad_clearance
    table_clearance: float = _C.table_clearance
    max_depth: float = _C.max_depth
    depth_step: float = _C.depth_step
    depth_penalty: float = _C.depth_penalty
    collision_margin: float = _C.collision_margin
    collision_tolerance: int = _C.collision_tolerance
    approach_sweep: float = _C.approach_sweep
    use_heightmap: bool = _C.use_heightmap
    heightmap_cell: float = _C.heightmap_cell
    heightmap_tolerance: float = _C.heightmap_tolerance
    min_support: int = _C.min_support
    support_ref: int = 40
    centre_sigma: float = 0.04
    max_approach_z: float = 0.0
    w_align: float = 0.35
    w_support: float = 0.2
    w_centre: float = 0.3
    w_top: float = 0.15
    min_points: int = _C.min_points
    shadow_depths: tuple[float, ...] = _C.shadow_depths
    shadow_tolerance: Optional[int] = _C.shadow_tolerance
    shadow_gap: float = _C.shadow_gap
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "antipodal"

    @property
    def checks(self) -> GripperChecks:
        """The gripper checks with this planner's parameters."""
        return GripperChecks(**{f.name: getattr(self, f.name) for f in fields(GripperChecks)})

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
    def plan(self, points: np.ndarray, rng: np.random.Generator, viewpoint: np.ndarray | None = None) -> GraspSet:
        """Grasps (object frame) for an object-frame cloud ``points`` (N, 3), best first;
        ``viewpoint``: the sensor's position (3,), object frame, for the occlusion check."""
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
        checks = self.checks
        tree, hmap = checks.height_map(P)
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
        opening = checks.opening(width)

        ok, tcp, support, depth = checks.checked(P, hmap, centres, R, width, opening, checks.shadow(P, viewpoint, hmap))
        if not np.any(ok):
            return GraspSet.empty()
        mids, centres, R, width, q_align, support, depth = (
            a[ok] for a in (centres, tcp, R, width, q_align, support, depth))

        # scored on the contacts' midpoints (the closing line), lowered for depth once
        scores = self._score(mids, R, q_align, support, com) * checks.depth_factor(depth)
        order = np.argsort(-scores, kind="stable")
        poses = GraspPoses(centres[order], R[order], width[order])
        return GraspSet(poses, scores[order], "object")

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
        q = GripperChecks.to_world(c1, R, zeros, local, np.zeros(len(local))).reshape(len(c1), len(lines), len(s), 3)
        occ = hmap.solid(q, tolerance=-0.001).any(axis=1)  # (G, S); on the surface counts
        gap = ~occ[:, :-1] & ~occ[:, 1:]
        ends = np.where(gap.any(axis=1), np.argmax(gap, axis=1), -1)  # first 2-step gap
        seen = np.where(ends > 0, s[np.maximum(ends - 1, 0)] + 0.5 * self.march_step, np.nan)
        seen[(ends <= 0) | (seen > max_w) | (seen < self.min_width)] = np.nan
        # The march sees a lower bound: the far side is unseen (and round objects bulge out
        # under their silhouette), so the unseen side gets more of the stroke.
        return seen + self.single_contact_width_bias * (max_w - seen)

    def _score(self, centres, R, q_align, support, com) -> np.ndarray:
        """Scores (G,) in [0, 1] (the formula: docs/PLANNERS.md)."""
        a = R[:, :, 0]
        r = com[None, :] - centres
        d = np.linalg.norm(r - np.einsum("gi,gi->g", r, a)[:, None] * a, axis=1)
        q_centre = np.exp(-0.5 * (d / self.centre_sigma) ** 2)
        q_support = np.minimum(1.0, support / float(self.support_ref))
        q_top = np.clip(-R[:, 2, 2], 0.0, 1.0)
        w = np.array([self.w_align, self.w_support, self.w_centre, self.w_top], float)
        terms = np.stack([q_align, q_support, q_centre, q_top], axis=1)
        return np.clip(terms @ w / w.sum(), 0.0, 1.0)


__all__ = ["AntipodalPlanner"]
