"""GPNet's grasp proposals (paper Sec. 4.1-4.2), in numpy: the anchor grid, the pruning of
(contact, anchor) pairs, and the training targets of the three heads.

Frames and units: everything in the OBJECT frame (origin on the table under the object's centre,
z up), metres. A proposal is a pair (contact point p_i of the observed cloud, anchor x~_j). A
ground-truth grasp g = (c1, c2, phi) gives two "contact-first" versions, (c1, x, phi) and
(c2, x, -phi) (the jaw symmetry), so either of its contacts can be the proposal's contact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class ProposalConfig:
    """Paper defaults: r = 10 anchors per axis in a cube of side b = 0.22 m (x, y centred, z from
    0 to b); positive radius = grid spacing * sqrt(3); contact-anchor pairs within 0.075 m;
    ground-truth contacts match observed points within 3.5 mm (official code)."""

    grid_num: int = 10
    grid_size: float = 0.22
    pair_max_distance: float = 0.075
    contact_match_distance: float = 0.0035
    bbox_margin: float = 0.02        # anchors kept inside the cloud's bounding box grown by this
    max_pitch_targets: int = 9

    @property
    def spacing(self) -> float:
        return self.grid_size / self.grid_num

    @property
    def positive_radius(self) -> float:
        return self.spacing * np.sqrt(3.0)


def anchor_grid(config: ProposalConfig) -> np.ndarray:
    """(r^3, 3) anchors at the centres of the r x r x r cells of the cube
    [-b/2, b/2] x [-b/2, b/2] x [0, b]."""
    r, b = config.grid_num, config.grid_size
    ticks = (np.arange(r) + 0.5) * (b / r)
    x, y, z = np.meshgrid(ticks - b / 2, ticks - b / 2, ticks, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def prune_anchors(anchors: np.ndarray, points: np.ndarray, margin: float) -> np.ndarray:
    """Indices of anchors inside the cloud's axis-aligned bounding box grown by ``margin``
    (the paper prunes by the object's shape; only the observed cloud exists at test time)."""
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    return np.nonzero(np.all((anchors >= lo) & (anchors <= hi), axis=1))[0]


def proposal_pairs(contacts: np.ndarray, anchors: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """All (contact index, anchor index) pairs within ``max_distance``: two (P,) int arrays."""
    if len(contacts) == 0 or len(anchors) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    d = np.linalg.norm(contacts[:, None, :] - anchors[None, :, :], axis=2)
    ci, ai = np.nonzero(d <= max_distance)
    return ci.astype(np.int64), ai.astype(np.int64)


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """An object's trial-labelled grasps in contact-first form (2K rows for K grasps):
    contact (2K,3), centre (2K,3), pitch (2K,), positive (2K,) bool, grasp index (2K,)."""

    contact: np.ndarray
    centre: np.ndarray
    pitch: np.ndarray
    positive: np.ndarray
    grasp: np.ndarray

    @staticmethod
    def from_arrays(c1: np.ndarray, c2: np.ndarray, centres: np.ndarray, pitch: np.ndarray,
                    positive: np.ndarray) -> "GroundTruth":
        k = len(c1)
        return GroundTruth(np.concatenate([c1, c2]).astype(np.float64),
                           np.concatenate([centres, centres]).astype(np.float64),
                           np.concatenate([pitch, -pitch]).astype(np.float64), np.concatenate([positive, positive]),
                           np.concatenate([np.arange(k), np.arange(k)]))


@dataclass(frozen=True, eq=False)
class ProposalTargets:
    """Training targets for P proposals.

    ap_label (P,) float {0,1}: some ground-truth grasp has its contact at p_i (within the match
      distance) and its centre within the positive radius of the anchor.
    reg_mask (P,) bool: some POSITIVE ground-truth grasp does; only these train regression.
    offset (P,3): (x* - anchor) / positive_radius of the positive grasp nearest the anchor.
    pitch (P, max_pitch_targets), pitch_mask: pitches of up to that many positive grasps nearest
      the anchor (the one-to-many targets of the weighted angle loss).
    """

    ap_label: np.ndarray
    reg_mask: np.ndarray
    offset: np.ndarray
    pitch: np.ndarray
    pitch_mask: np.ndarray


def contact_matches(points: np.ndarray, gt: GroundTruth, max_distance: float) -> list[np.ndarray]:
    """For each point, the ground-truth rows whose contact lies within ``max_distance``."""
    tree = cKDTree(gt.contact)
    return [np.asarray(m, dtype=np.int64) for m in tree.query_ball_point(points, max_distance)]


def match_pairs(matches: list[np.ndarray], owner_contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (owner, ground-truth row) pair, flattened: owner ``i`` (e.g. a proposal) pairs with
    each row of ``matches[owner_contact[i]]``. Returns (owner (M,), row (M,)), owners ascending
    and each owner's rows in their order in ``matches``."""
    lengths = np.fromiter((len(m) for m in matches), dtype=np.int64, count=len(matches))
    flat = np.concatenate([np.asarray(m, dtype=np.int64) for m in matches]) if len(matches) else np.zeros(0, np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    count = lengths[owner_contact]
    owner = np.repeat(np.arange(len(owner_contact)), count)
    first = np.repeat(np.cumsum(count) - count, count)               # index of each owner's first pair
    rows = flat[np.repeat(starts[owner_contact], count) + np.arange(len(owner)) - first]
    return owner, rows


def group_rank(sorted_owner: np.ndarray) -> np.ndarray:
    """For owners sorted ascending, each entry's position within its owner's run (0, 1, ...)."""
    idx = np.arange(len(sorted_owner))
    new = np.concatenate([[True], sorted_owner[1:] != sorted_owner[:-1]]) if len(idx) else np.zeros(0, bool)
    return idx - np.maximum.accumulate(np.where(new, idx, 0))


def proposal_targets(contacts: np.ndarray, anchors: np.ndarray, pair_contact: np.ndarray, pair_anchor: np.ndarray,
                     matches: list[np.ndarray], gt: GroundTruth, config: ProposalConfig) -> ProposalTargets:
    """Targets of the proposals (pair_contact[i], pair_anchor[i]); ``matches[c]`` lists the
    ground-truth rows whose contact matches contact ``c`` (see :func:`contact_matches`).
    Computed on the flat (proposal, matching row) pairs, without a loop over proposals."""
    p = len(pair_contact)
    kp = config.max_pitch_targets
    ap = np.zeros(p, dtype=np.float32)
    reg = np.zeros(p, dtype=bool)
    offset = np.zeros((p, 3), dtype=np.float32)
    pitch = np.zeros((p, kp), dtype=np.float32)
    pmask = np.zeros((p, kp), dtype=bool)
    rad = config.positive_radius
    owner, rows = match_pairs(matches, np.asarray(pair_contact))
    a = anchors[pair_anchor[owner]]
    d = np.linalg.norm(gt.centre[rows] - a, axis=1)
    near = d <= rad
    ap[owner[near]] = 1.0
    pos = near & gt.positive[rows]
    owner, rows, d = owner[pos], rows[pos], d[pos]
    order = np.lexsort((d, owner))                                    # by proposal, nearest first
    owner, rows = owner[order], rows[order]
    rank = group_rank(owner)
    first = rank == 0
    q = owner[first]
    reg[q] = True
    offset[q] = (gt.centre[rows[first]] - anchors[pair_anchor[q]]) / rad
    take = rank < kp
    pitch[owner[take], rank[take]] = gt.pitch[rows[take]]
    pmask[owner[take], rank[take]] = True
    return ProposalTargets(ap, reg, offset, pitch, pmask)
