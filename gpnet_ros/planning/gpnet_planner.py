"""GPNet as a planner: object-frame cloud -> antipodal filter -> regression -> scoring ->
gripper checks -> ranked grasps (NMS and max_grasps are applied by plan_grasps)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from gpnet_ros.core.grasp_frame import contacts_to_pose
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.gripper.checks import GripperChecks
from gpnet_ros.gripper.spec import STROKE
from gpnet_ros.model.gpnet import GPNet, check_contact_sampling
from gpnet_ros.model.pointnet2_ops import farthest_point_sample
from gpnet_ros.model.preprocess import crop, resample
from gpnet_ros.model.proposals import anchor_grid, proposal_pairs, prune_anchors
from gpnet_ros.planning.nms import GraspSelection

MAX_WIDTH = STROKE  # the widest valid grasp
#: GPNetPlanner.width_bias default, metres (see its docstring).
WIDTH_BIAS = 0.006
#: GPNetPlanner.checks values.
CHECKS = ("cloud", "table", "none")


def default_model_path(naive: bool = False) -> Path:
    """The shipped model: <share>/gpnet_ros/models/ when installed, else models/ in the source tree."""
    name = "gpnet_naive.pt" if naive else "gpnet.pt"
    try:
        from ament_index_python.packages import get_package_share_directory

        from gpnet_ros.core.ament_prefix import ensure_ament_prefix

        ensure_ament_prefix()
        installed = Path(get_package_share_directory("gpnet_ros")) / "models" / name
        if installed.is_file():
            return installed
    except Exception:  # no ament index (plain pip use)
        pass
    return Path(__file__).resolve().parents[2] / "models" / name


@dataclass
class GPNetPlanner:
    """Inference with a trained GPNet.

    num_contacts: contact points sampled from the cloud (None: the model's ``contacts``, the
    number it was validated with); contact_sampling: how they are drawn (None: the model's;
    "random": uniformly without replacement; "fps": farthest point sampling from a random
    first point, which spreads few contacts over the whole visible surface); contact_keep: how
    many of them the model's contact head keeps, the best by its logit (None: the model's
    ``contact_keep``; 0: all; ignored by a model without a contact head); ap_threshold: keep proposals whose
    antipodal probability exceeds it (paper: 0.5); score_threshold: keep regressed grasps whose
    classification score reaches it (official code: 0.5); min_keep: when fewer pass a
    threshold, the best min_keep by that score are kept instead, so that enough candidates
    reach the gripper checks (bowls keep a rim grasp more often; docs/DESIGN_NOTES.md).

    rank: what orders the grasps. "product" (default): classification score x antipodal
    probability of the proposal the grasp was regressed from; "score": the classification
    score alone (the official code). The product ranks lower the grasps that would squeeze
    out of the pads, e.g. on a lying bottle's upper half (docs/DESIGN_NOTES.md).
    checks: the physics violations ruled out before ranking (the paper's real test executes
    "the top confident grasp without physics violation"), with the antipodal baseline's box
    model of the gripper opened to the full stroke (gpnet_ros.gripper.checks.GripperChecks):
      "cloud" (default): the gripper stays clear of the table, of the observed points and of
        the height-map solid under them, with points between the pads, at the first grasp
        depth that passes (the grasp backed away along its approach, up to 16 mm). Most failures of the
        network's top grasps in simulation were a finger landing on the object (a width or
        centre off by a few mm; their gain over "table": models/README.md);
      "table": only the table (object frame z = 0), which needs no cloud; without it bowls
        were grasped by their foot, through the table;
      "none": the network's grasps as they are.
    A check that removes every grasp leaves the view without grasps (NO_GRASPS).

    width_bias: metres added to every regressed width (the contacts pushed apart symmetrically
    about the centre, at most to the stroke). The default adds 6 mm because the shipped model's
    widths fall short of the object's width at the contacts (``gpnet bench widths``;
    docs/DESIGN_NOTES.md, gpnet_ros/planning/gpnet_planner.py: widths)."""

    model: GPNet
    num_contacts: int | None = None
    contact_sampling: str | None = None
    contact_keep: int | None = None
    ap_threshold: float = 0.5
    score_threshold: float = 0.5
    min_keep: int = 150
    rank: str = "product"
    checks: str = "cloud"
    check_block: int = 256
    enough_checked: int = 300
    device: str = "cpu"
    width_bias: float = WIDTH_BIAS
    name: str = "gpnet"
    info: dict = field(default_factory=dict)
    gripper_checks: GripperChecks = field(default_factory=GripperChecks)

    def __post_init__(self) -> None:
        if self.rank not in ("product", "score"):
            raise ValueError(f"rank must be 'product' or 'score', got {self.rank!r}")
        if self.contact_sampling is not None:
            check_contact_sampling(self.contact_sampling)
        if self.contact_keep is not None and self.contact_keep < 0:
            raise ValueError(f"contact_keep must be >= 0, got {self.contact_keep}")
        if self.checks not in CHECKS:
            raise ValueError(f"checks must be one of {', '.join(CHECKS)}, got {self.checks!r}")

    @classmethod
    def from_checkpoint(cls, path: Path | None = None, device: str = "cpu", naive: bool = False,
                        **kwargs) -> "GPNetPlanner":
        from gpnet_ros.model.checkpoint import load_model

        path = Path(path) if path else default_model_path(naive)
        model, payload = load_model(path, map_location=device)
        kwargs.setdefault("name", "gpnet_naive" if model.config.naive else "gpnet")
        return cls(model, device=device, info={"checkpoint": str(path), "metrics": payload.get("metrics", {}),
                                                           "dataset": payload.get("dataset", {})}, **kwargs)

    @torch.no_grad()
    def plan(self, points: np.ndarray, rng: np.random.Generator, viewpoint: np.ndarray | None = None,
             selection: GraspSelection | None = None) -> GraspSet:
        """Grasps in the object frame, best first (``viewpoint``: the sensor's position (3,),
        object frame, for the cloud checks' occlusion test; ``selection``: what the caller keeps
        of them, which lets the cloud checks stop once it is settled); ``stats`` holds the
        seconds of each stage that ran (an early return has fewer), the proposals evaluated and
        the grasps checked."""
        return self.plan_many([(points, rng, viewpoint, selection)])[0]

    @torch.no_grad()
    def plan_many(self, requests: list[tuple]) -> list[GraspSet]:
        """:meth:`plan` for several clouds, ``(points, rng, viewpoint, selection)`` each, with
        one batched pass of the backbone for all of them (a scene's objects): each result is
        the one :meth:`plan` gives for its cloud (the same draws from its rng), up to float
        rounding in the batched matrix products. ``backbone`` in each result's stats is its
        share of the batched pass."""
        inputs = [self._inputs(points, rng) for points, rng, _, _ in requests]
        ready = [i for i, x in enumerate(inputs) if isinstance(x, _Inputs)]
        feats = {}
        if ready:
            dev = torch.device(self.device)
            t0 = time.perf_counter()
            xyz = torch.stack([torch.as_tensor(inputs[i].pts, dtype=torch.float32, device=dev) for i in ready])
            batch = self.model.encode(xyz)
            share = (time.perf_counter() - t0) / len(ready)
            feats = {i: (xyz[k], batch[k], share) for k, i in enumerate(ready)}
        out = []
        for i, (points, _, viewpoint, selection) in enumerate(requests):
            x = inputs[i]
            out.append(x if isinstance(x, GraspSet) else self._finish(x, *feats[i], points, viewpoint, selection))
        return out

    def _inputs(self, points: np.ndarray, rng: np.random.Generator) -> "_Inputs | GraspSet":
        """The network's inputs for one object-frame cloud (its rng's draws: the resampling,
        then the contacts), or an empty result when the cloud gives no proposal. With a contact
        head choosing among the contacts, the proposals wait for its choice (:meth:`_finish`)."""
        cfg = self.model.config
        stats = {"proposals_evaluated": 0}
        pts = crop(np.asarray(points, dtype=float))
        if len(pts) < 16:
            return GraspSet.empty().with_stats(stats)
        pts = resample(pts, cfg.num_points, rng)
        contacts = cfg.contacts if self.num_contacts is None else self.num_contacts
        sampling = cfg.contact_sampling if self.contact_sampling is None else self.contact_sampling
        contact_idx = _contacts(pts, min(contacts, len(pts)), sampling, rng)
        x = _Inputs(pts, contact_idx, self._anchors(pts))
        if self._kept_contacts(len(contact_idx)) < len(contact_idx):
            return x
        x = x.with_pairs(cfg.proposals.pair_max_distance)
        return x if len(x.pc) else GraspSet.empty().with_stats(stats)

    def _anchors(self, pts: np.ndarray) -> np.ndarray:
        """(A, 3) the model's anchor grid pruned to the box around the cloud ``pts`` (N, 3)."""
        proposals = self.model.config.proposals
        anchors = anchor_grid(proposals)
        return anchors[prune_anchors(anchors, pts, proposals.bbox_margin)]

    def _kept_contacts(self, sampled: int) -> int:
        """How many of ``sampled`` contacts go on to the proposals: ``contact_keep`` (this
        planner's, else the model's) where the model has a contact head to choose them."""
        keep = self.model.config.contact_keep if self.contact_keep is None else self.contact_keep
        return min(keep, sampled) if keep > 0 and self.model.contact_head is not None else sampled

    def _finish(self, x: "_Inputs", xyz: torch.Tensor, feats: torch.Tensor, backbone_s: float, points: np.ndarray,
                viewpoint: np.ndarray | None, selection: GraspSelection | None) -> GraspSet:
        """Proposals, heads and checks of one cloud from its backbone features ``feats`` (N, F).

        With a contact head choosing (``x`` without pairs yet): the best contacts by the head
        first; when none of their grasps is left (after the checks), every sampled contact, which
        is what the model plans without the head (stats ``contacts_fallback`` 1)."""
        pmd = self.model.config.proposals.pair_max_distance
        if x.pc is not None:
            return self._grasps(x, xyz, feats, backbone_s, points, viewpoint, selection)
        logits = self.model.contact_logits(feats[torch.as_tensor(x.contact_idx, device=xyz.device)])
        best = torch.sort(logits.topk(self._kept_contacts(len(x.contact_idx))).indices).values.cpu().numpy()
        kept = _Inputs(x.pts, x.contact_idx[best], x.anchors).with_pairs(pmd)
        grasps = self._grasps(kept, xyz, feats, backbone_s, points, viewpoint, selection)
        if len(grasps):
            return grasps
        every = x.with_pairs(pmd)
        if len(every.pc) == 0:
            return grasps
        again = self._grasps(every, xyz, feats, backbone_s, points, viewpoint, selection)
        stats = {**again.stats, "contacts_fallback": 1}
        for stage in ("proposals", "classification", "checks", "checked"):   # both passes' time and work
            if stage in grasps.stats:
                stats[stage] = stats.get(stage, 0) + grasps.stats[stage]
        return again.with_stats(stats)

    def _grasps(self, x: "_Inputs", xyz: torch.Tensor, feats: torch.Tensor, backbone_s: float, points: np.ndarray,
                viewpoint: np.ndarray | None, selection: GraspSelection | None) -> GraspSet:
        """The grasps of the proposals of ``x`` (its pairs made), checked and ranked."""
        t1 = time.perf_counter()
        stats = {"backbone": backbone_s, "proposals_evaluated": len(x.pc), "contacts": len(x.contact_idx)}
        if len(x.pc) == 0:
            return GraspSet.empty().with_stats(stats)
        ctx, pc_t, anchor_t = self._proposal_tensors(x, xyz, feats)
        # antipodal head on every proposal, regression only on those it keeps
        ap = self._antipodal(ctx, pc_t, anchor_t)
        keep = _threshold_or_top(ap, self.ap_threshold, self.min_keep)
        regressed = self._regressed(ctx, pc_t[keep], anchor_t[keep], ap[keep])
        if regressed is None:
            return GraspSet.empty().with_stats(stats)
        pc_t, centre, contact, pitch, ap = regressed
        t2 = time.perf_counter()
        score = torch.sigmoid(self.model.classify(ctx, pc_t, centre, pitch))
        keep = _threshold_or_top(score, self.score_threshold, self.min_keep)
        c1 = contact[keep].double().cpu().numpy()
        c2 = (2.0 * centre[keep] - contact[keep]).double().cpu().numpy()
        c1, c2 = _widened(c1, c2, self.width_bias)
        phi = torch.atan2(pitch[keep, 1], pitch[keep, 0]).double().cpu().numpy()
        t3 = time.perf_counter()
        final = score[keep] if self.rank == "score" else score[keep] * ap[keep]
        grasps = GraspSet(contacts_to_pose(c1, c2, phi), final.double().cpu().numpy())
        if self.checks == "cloud":
            grasps = self._checked_best_first(points, grasps, viewpoint, selection, stats)
        elif self.checks == "table":
            grasps = self.gripper_checks.table_free(grasps)
        stats.update(proposals=t2 - t1, classification=t3 - t2, checks=time.perf_counter() - t3)
        return grasps.with_stats(stats)

    def _proposal_tensors(self, x: "_Inputs", xyz: torch.Tensor, feats: torch.Tensor):
        """The local context of ``x``'s contacts (backbone features ``feats`` (N, F) of ``xyz``
        (N, 3)), and its proposals as tensors on their device: contact index (P,), anchor (P, 3)."""
        dev = xyz.device
        ctx = self.model.local_context(xyz, feats, torch.as_tensor(x.contact_idx, device=dev))
        pc_t = torch.as_tensor(x.pc, device=dev)
        return ctx, pc_t, torch.as_tensor(x.anchors[x.pa], dtype=torch.float32, device=dev)

    def _antipodal(self, ctx, pc_t: torch.Tensor, anchor_t: torch.Tensor) -> torch.Tensor:
        """(P,) antipodal probabilities of the proposals (contact index, anchor (P, 3)), in chunks:
        the head's (proposals, 128) activations stay in cache (the same values)."""
        chunks = range(0, len(pc_t), _HEAD_CHUNK)
        return torch.sigmoid(torch.cat([self.model.antipodal_logits(ctx, pc_t[s:s + _HEAD_CHUNK],
                                                                    anchor_t[s:s + _HEAD_CHUNK]) for s in chunks]))

    def _regressed(self, ctx, pc_t: torch.Tensor, anchor_t: torch.Tensor, ap: torch.Tensor):
        """The proposals' regressed grasps whose width is valid: (contact index (G,), centre (G, 3),
        contact (G, 3), pitch (G, 2) as (cos, sin), antipodal probability (G,)), or None."""
        offset, pitch = self.model.regress(ctx, pc_t, anchor_t)
        centre = self.model.centres(anchor_t, offset)
        contact = ctx.contact_xyz[pc_t]
        width = 2.0 * (centre - contact).norm(dim=1)
        ok = (width > 0.002) & (width <= MAX_WIDTH)
        if not ok.any():
            return None
        return pc_t[ok], centre[ok], contact[ok], pitch[ok], ap[ok]

    @torch.no_grad()
    def contact_scores(self, pts: np.ndarray, feats: torch.Tensor, contact_idx: np.ndarray) -> torch.Tensor:
        """(C,) for contacts ``contact_idx`` of the network's input cloud ``pts`` (N, 3; its
        backbone features ``feats`` (N, F)): the best ranking score (classification x antipodal
        probability, as ``rank`` "product") of the grasps the heads regress at each contact from
        the proposals above ``ap_threshold``; 0 where none has a valid width. What the contact
        head learns to predict (gpnet_ros.training.contact_head); no checks."""
        x = _Inputs(pts, contact_idx, self._anchors(pts)).with_pairs(self.model.config.proposals.pair_max_distance)
        out = torch.zeros(len(contact_idx))
        if len(x.pc) == 0:
            return out
        ctx, pc_t, anchor_t = self._proposal_tensors(x, torch.as_tensor(pts, dtype=torch.float32), feats)
        ap = self._antipodal(ctx, pc_t, anchor_t)
        sel = torch.nonzero(ap > self.ap_threshold).flatten()
        regressed = self._regressed(ctx, pc_t[sel], anchor_t[sel], ap[sel]) if len(sel) else None
        if regressed is None:
            return out
        pc_t, centre, _, pitch, ap = regressed
        score = torch.sigmoid(self.model.classify(ctx, pc_t, centre, pitch))
        return out.scatter_reduce(0, pc_t, score * ap, reduce="amax")

    def _checked_best_first(self, points: np.ndarray, grasps: GraspSet, viewpoint: np.ndarray | None,
                            selection: GraspSelection | None = None, stats: dict | None = None) -> GraspSet:
        """The grasps that pass the cloud checks, best first, checked in blocks of
        ``check_block`` in descending score (the gripper checks' cost grows with the grasps
        checked: thousands pass the thresholds on some shapes).

        With a ``selection`` (what the caller keeps), the grasps that NMS would drop behind
        one already final are never checked (a check lowers a score and backs the grasp away
        by at most ``max_depth``, its rotation unchanged), and the checks stop once
        ``max_keep`` are final: what the caller keeps is exactly what it would keep of every
        grasp checked. Without one, they stop once ``enough_checked`` have passed and no
        unchecked grasp can rank above them any more."""
        check = self.gripper_checks.cloud_checker(points, viewpoint)
        ranked = grasps.sorted()
        todo = np.ones(len(ranked), dtype=bool)   # neither checked nor sure to be dropped
        parts, checked = [], 0
        while todo.any():
            block = np.flatnonzero(todo)[:self.check_block]
            parts.append(check(ranked.subset(block)))
            todo[block] = False
            checked += len(block)
            rest = np.flatnonzero(todo)
            if len(rest) == 0:
                break
            bound = float(ranked.scores[rest[0]])
            if selection is None:
                kept = np.sort(np.concatenate([x.scores for x in parts]))[::-1]
                # a deep grasp's score drops by up to depth_penalty: go on while the next unchecked
                # grasp could still rank above the enough_checked-th kept one
                if len(kept) >= self.enough_checked and bound <= kept[self.enough_checked - 1]:
                    break
                continue
            final = selection.final_survivors(GraspSet.concatenate(parts, grasps.frame), bound)
            if selection.max_keep is not None and len(final) >= selection.max_keep:
                break
            todo[rest[selection.suppressed(final, ranked.subset(rest), self.gripper_checks.max_depth)]] = False
        if stats is not None:
            stats["checked"] = checked
        return GraspSet.concatenate(parts, grasps.frame).sorted() if parts else ranked


@dataclass(frozen=True)
class _Inputs:
    """One cloud's network inputs: resampled points (N, 3), contact indices (C,), pruned anchors
    (A, 3) and the proposal pairs (contact, anchor) (P,) each, object frame (None until
    :meth:`with_pairs`)."""

    pts: np.ndarray
    contact_idx: np.ndarray
    anchors: np.ndarray
    pc: np.ndarray | None = None
    pa: np.ndarray | None = None

    def with_pairs(self, max_distance: float) -> "_Inputs":
        """These inputs with every (contact, anchor) pair within ``max_distance``."""
        pc, pa = proposal_pairs(self.pts[self.contact_idx], self.anchors, max_distance)
        return _Inputs(self.pts, self.contact_idx, self.anchors, pc, pa)


#: Proposals per call of the antipodal head at inference (about 25,000 per cloud at 128 contacts).
_HEAD_CHUNK = 8192


def _contacts(pts: np.ndarray, n: int, sampling: str, rng: np.random.Generator) -> np.ndarray:
    """(n,) distinct indices into ``pts`` (N,3): uniform draws, or farthest point sampling from
    a point the rng draws (one draw either way)."""
    if sampling == "random":
        return rng.choice(len(pts), n, replace=False)
    start = int(rng.integers(len(pts)))
    xyz = torch.as_tensor(pts, dtype=torch.float32)[None]
    return farthest_point_sample(xyz, n, start)[0].numpy()


def _widened(c1: np.ndarray, c2: np.ndarray, bias: float) -> tuple[np.ndarray, np.ndarray]:
    """Contacts (N, 3) each moved ``bias`` / 2 apart along their line (the width grows by
    ``bias``, at most to MAX_WIDTH, never below 2 mm); the midpoint stays."""
    if bias == 0 or len(c1) == 0:
        return c1, c2
    d = c2 - c1
    w = np.linalg.norm(d, axis=1, keepdims=True)
    new = np.clip(w + bias, 0.002, MAX_WIDTH * (1 - 1e-9))   # the norm of the new span may round up
    mid, u = 0.5 * (c1 + c2), d / np.maximum(w, 1e-12)
    return mid - 0.5 * new * u, mid + 0.5 * new * u


def _threshold_or_top(values: torch.Tensor, threshold: float, min_keep: int) -> torch.Tensor:
    idx = torch.nonzero(values > threshold).flatten()
    if len(idx) >= min_keep:
        return idx
    return values.topk(min(min_keep, len(values))).indices
