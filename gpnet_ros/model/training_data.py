"""Training samples for GPNet from the dataset: one (object, view) at a time, with the paper's
proposal targets and its 3:7 positive:negative sampling of antipodal-validity proposals.

Frames: a sample's cloud and ground truth are in the frame the planner sees at run time
(gpnet_ros.planning.registry.plan_grasps): origin on the table under the CLOUD's centroid,
z up. Training optionally rotates the sample about z (the pitch convention is invariant to it).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpnet_ros.core.grasp_distances import rotation_angle_rows
from gpnet_ros.core.grasp_frame import contacts_to_pose
from gpnet_ros.core.reserved_objects import check_dataset_source
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.data.storage import read_manifest, read_record
from gpnet_ros.model.preprocess import centre_frame, crop, resample
from gpnet_ros.model.proposals import (
    GroundTruth,
    ProposalConfig,
    ProposalTargets,
    anchor_grid,
    contact_matches,
    group_rank,
    match_pairs,
    proposal_pairs,
    proposal_targets,
    prune_anchors,
)


@dataclass(frozen=True)
class RenderSource:
    """What renders an object's views online: its mesh (model frame) and resting pose."""

    mesh_path: str
    T_world_model: np.ndarray    # (4, 4)
    T_world_object: np.ndarray   # (4, 4)


@dataclass
class ObjectData:
    name: str
    category: str
    c1: np.ndarray        # (K,3) object frame
    c2: np.ndarray
    centres: np.ndarray
    pitch: np.ndarray     # (K,)
    positive: np.ndarray  # (K,) bool
    views: list[np.ndarray]   # stored views (object frame); empty when they are rendered online
    render: RenderSource | None = None


def load_split(root: Path, split: str) -> tuple[list[ObjectData], dict]:
    """All objects of a split (ground truth and views), and the manifest."""
    root = Path(root)
    manifest = read_manifest(root)
    out = []
    for e in manifest["objects"]:
        if e["split"] != split:
            continue
        check_dataset_source(e["name"])
        a = read_record(root / e["file"], e["sha256"]).arrays
        check_dataset_source(json.loads(str(a["object_json"])).get("source", ""))
        if len(a["grasp_labels"]) == 0:
            continue
        off = a["view_offsets"]
        out.append(ObjectData(e["name"], e["category"], a["grasp_contacts1"].astype(float),
                              a["grasp_contacts2"].astype(float),
                              a["grasp_centres"].astype(float), a["grasp_pitch"].astype(float),
                              a["grasp_labels"] == TrialLabel.SUCCESS,
                              [a["view_points"][off[v]:off[v + 1]].astype(float) for v in range(len(off) - 1)]))
    if not out:
        raise ValueError(f"no objects with grasps in split '{split}' of {root}")
    return out, manifest


def load_label_split(labels: Path, objects: Path, split: str) -> tuple[list[ObjectData], dict]:
    """All objects of a split of a committed label set (gpnet_ros.data.labels), ground truth and
    what renders their views (the objects rebuilt into ``objects/<shard>/``), and the manifest."""
    from gpnet_ros.data.labels import load_shard, read_label_manifest, rebuild_objects

    manifest = read_label_manifest(labels)
    out = []
    for shard in manifest["shards"]:
        name = shard["recipe"]["name"]
        folder = rebuild_objects(labels, name, Path(objects) / name, manifest)
        a = load_shard(labels, name, manifest)
        for k, obj in enumerate(a["names"]):
            if a["splits"][k] != split or a["offsets"][k] == a["offsets"][k + 1]:
                continue
            check_dataset_source(str(obj))
            check_dataset_source(json.loads(str(a["definitions"][k])).get("source", ""))
            rows = slice(int(a["offsets"][k]), int(a["offsets"][k + 1]))
            mesh = json.loads((folder / f"{obj}.json").read_text())["mesh_path"]
            out.append(ObjectData(str(obj), str(a["categories"][k]), a["grasp_contacts1"][rows].astype(float),
                                  a["grasp_contacts2"][rows].astype(float), a["grasp_centres"][rows].astype(float),
                                  a["grasp_pitch"][rows].astype(float),
                                  a["grasp_labels"][rows] == TrialLabel.SUCCESS, [],
                                  RenderSource(str(folder / mesh), a["T_world_model"][k], a["T_world_object"][k])))
    if not out:
        raise ValueError(f"no objects with grasps in split '{split}' of {labels}")
    return out, manifest


@dataclass(frozen=True, eq=False)
class CloudSample:
    """One training cloud with its proposals (indices into ``contacts`` / ``anchors``) and targets.

    points (N,3); contact_idx (C,) into points; anchors (A,3); pair_contact/pair_anchor (P,);
    targets for those P proposals; ap_sel / reg_sel: indices (into P) used by the losses;
    gt and gt_rotations (2K,3,3) for classification labels; matches[c]: gt rows at contact c."""

    points: np.ndarray
    contact_idx: np.ndarray
    anchors: np.ndarray
    pair_contact: np.ndarray
    pair_anchor: np.ndarray
    targets: ProposalTargets
    ap_sel: np.ndarray
    reg_sel: np.ndarray
    gt: GroundTruth
    gt_rotations: np.ndarray
    matches: list[np.ndarray]


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_sample(obj: ObjectData, view: int, num_points: int, num_contacts: int, config: ProposalConfig,
                rng: np.random.Generator, augment: bool = True, num_ap: int = 600,
                num_reg: int = 256) -> CloudSample | None:
    """A training sample from stored view ``view``, or None when the view has too few points or
    no usable proposal."""
    return sample_from_cloud(obj, obj.views[view], num_points, num_contacts, config, rng, augment, num_ap, num_reg)


def input_points(cloud: np.ndarray, num_points: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
    """The network's input from ``cloud`` (N, 3), a view in its object frame, as training prepares
    it: the crop, exactly ``num_points`` points (drawn from ``rng``), and the translation (3,) to
    the run-time frame (not yet applied); None when fewer than 32 points are left."""
    pts = crop(cloud)
    if len(pts) < 32:
        return None
    pts = resample(pts, num_points, rng)
    return pts, centre_frame(pts)


def sample_from_cloud(obj: ObjectData, cloud: np.ndarray, num_points: int, num_contacts: int,
                      config: ProposalConfig, rng: np.random.Generator, augment: bool = True, num_ap: int = 600,
                      num_reg: int = 256) -> CloudSample | None:
    """A training sample from ``cloud`` (N, 3), a view of ``obj`` in its object frame, or None."""
    prepared = input_points(cloud, num_points, rng)
    if prepared is None:
        return None
    pts, t = prepared
    R = _rot_z(rng.uniform(-np.pi, np.pi)) if augment else np.eye(3)
    pts = (pts + t) @ R.T
    c1, c2, centres = ((x + t) @ R.T for x in (obj.c1, obj.c2, obj.centres))
    gt = GroundTruth.from_arrays(c1, c2, centres, obj.pitch, obj.positive)
    matches = contact_matches(pts, gt, config.contact_match_distance)
    has_pos = np.array([bool(len(m)) and bool(gt.positive[m].any()) for m in matches])
    # contacts: half at points where a positive grasp touches, half anywhere
    n_pos_c = min(int(has_pos.sum()), num_contacts // 2)
    pos_c = rng.choice(np.nonzero(has_pos)[0], n_pos_c, replace=False) if n_pos_c else np.zeros(0, dtype=int)
    rest = np.setdiff1d(np.arange(len(pts)), pos_c)
    contact_idx = np.concatenate([pos_c, rng.choice(rest, min(num_contacts - n_pos_c, len(rest)), replace=False)])
    anchors = anchor_grid(config)
    anchors = anchors[prune_anchors(anchors, pts, config.bbox_margin)]
    pc, pa = proposal_pairs(pts[contact_idx], anchors, config.pair_max_distance)
    if len(pc) == 0:
        return None
    cm = [matches[i] for i in contact_idx]
    targets = proposal_targets(pts[contact_idx], anchors, pc, pa, cm, gt, config)
    pos = np.nonzero(targets.ap_label > 0)[0]
    neg = np.nonzero(targets.ap_label == 0)[0]
    n_pos = min(len(pos), int(0.3 * num_ap))           # the paper's 3:7
    n_neg = min(len(neg), num_ap - n_pos if n_pos else num_ap)
    ap_sel = np.concatenate([rng.choice(pos, n_pos, replace=False), rng.choice(neg, n_neg, replace=False)])
    reg = np.nonzero(targets.reg_mask)[0]
    reg_sel = rng.choice(reg, min(len(reg), num_reg), replace=False) if len(reg) else np.zeros(0, dtype=int)
    gt_rot = contacts_to_pose(gt.contact, 2 * gt.centre - gt.contact, gt.pitch).rotations
    return CloudSample(pts, contact_idx, anchors, pc, pa, targets, ap_sel, reg_sel, gt, gt_rot, cm)


def classification_labels(sample: CloudSample, pair_rows: np.ndarray, centres: np.ndarray, pitch: np.ndarray,
                          max_distance: float = 0.025, max_angle: float = np.deg2rad(30.0)) -> np.ndarray:
    """Labels (P,) of regressed grasps (proposal rows ``pair_rows``, predicted centres (P,3),
    pitch (P,) radians): 1 when a positive ground-truth grasp at the same contact is within
    ``max_distance`` and ``max_angle`` and no negative one is closer (distance measured as
    centre/max_distance + angle/max_angle)."""
    out = np.zeros(len(pair_rows), dtype=np.float32)
    if len(pair_rows) == 0:
        return out
    contacts = sample.points[sample.contact_idx[sample.pair_contact[pair_rows]]]
    other = 2 * centres - contacts
    ok = np.linalg.norm(other - contacts, axis=1) > 1e-4
    R_pred = np.zeros((len(pair_rows), 3, 3))
    if ok.any():
        R_pred[ok] = contacts_to_pose(contacts[ok], other[ok], pitch[ok]).rotations
    qs = np.nonzero(ok)[0]
    owner, rows = match_pairs(sample.matches, sample.pair_contact[pair_rows[qs]])   # owner: index into qs
    d = np.linalg.norm(sample.gt.centre[rows] - centres[qs][owner], axis=1)
    near = d <= 2 * max_distance
    owner, rows, d = owner[near], rows[near], d[near]
    ang = rotation_angle_rows(R_pred[qs][owner], sample.gt_rotations[rows])
    cost = d / max_distance + ang / max_angle
    posm = sample.gt.positive[rows]
    best_neg = np.full(len(qs), np.inf)
    np.minimum.at(best_neg, owner[~posm], cost[~posm])
    # the nearest positive of each grasp (ties: the first in match order, as argmin takes it)
    order = np.lexsort((np.where(posm, cost, np.inf), owner))
    best = order[group_rank(owner[order]) == 0]
    best = best[posm[best]]
    within = (d[best] <= max_distance) & (ang[best] <= max_angle)
    out[qs[owner[best]]] = (within & (cost[best] <= best_neg[owner[best]])).astype(np.float32)
    return out
