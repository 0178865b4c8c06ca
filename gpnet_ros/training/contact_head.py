"""A contact head for a trained GPNet: which of the sampled contacts are worth their proposals.

At inference GPNet spends most of its time after the backbone on the proposals of every contact
(local context, antipodal head on about 200 anchors per contact, regression, classification,
checks), though the grasps that end up ranked first come from a few contacts. The contact head
(gpnet_ros.model.gpnet, ``contact_head``) is a small MLP on a point's backbone features trained
to predict the best ranking score (classification x antipodal probability) that the frozen
network's own heads give the grasps proposed at that contact
(:meth:`GPNetPlanner.contact_scores`); the planner then runs the proposals of the best
``contact_keep`` of its sampled contacts only. The rest of the network is not changed: its
weights are the teacher's, and the head learns the teacher's scores, not the labels.

Data: online views (training.online_views: the cell camera and noise the teacher was trained
on) of the TRAINING objects of committed label sets, ``views_per_object`` each, the points of
the network's input cloud as the planner prepares it (crop, resample, run-time frame), and
``points_per_view`` random points of each as contacts. Validation: the same from the label sets'
validation split (never the test split), measured as the planner uses the head: of
``contacts`` farthest-point contacts, the share of the best contact score that the kept
``keep`` hold (``kept_best``) and how often the best contact is among them (``best_kept``).
"""
from __future__ import annotations

import hashlib
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from gpnet_ros.core.progress import Progress
from gpnet_ros.model.gpnet import _mlp
from gpnet_ros.model.training_data import ObjectData, input_points
from gpnet_ros.planning.gpnet_planner import GPNetPlanner, _contacts
from gpnet_ros.training.online_views import OnlineViewConfig, _Renderers, render_cloud

log = logging.getLogger(__name__)

#: Version of the head's recipe (targets, data, fit), recorded in the checkpoint.
RECIPE = 1


@dataclass(frozen=True)
class ContactHeadConfig:
    """How a contact head is trained and how many contacts it keeps at inference.

    hidden: the MLP's hidden width; keep: ``contact_keep`` written into the model (of the
    model's ``contacts``); views_per_object / points_per_view: training data (online views of
    each training object, random contacts of each); epochs, batch, lr: Adam on the
    binary cross-entropy of the head's logit against the teacher's score in [0, 1]; val_objects:
    validation objects (1 view each); seed: every draw (views, points, batches, weights)."""

    hidden: int = 64
    keep: int = 64
    views_per_object: int = 2
    points_per_view: int = 128
    epochs: int = 20
    batch: int = 2048
    lr: float = 1e-3
    val_objects: int = 180
    seed: int = 0


@dataclass
class HeadData:
    """Contact features (M, F) float32 and the teacher's scores there (M,), with the cloud each
    row came from (M,) int."""

    features: torch.Tensor
    targets: torch.Tensor
    cloud: torch.Tensor


def input_cloud(cloud: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray | None:
    """The network's input (num_points, 3) from an object-frame view, in the run-time frame, as
    training prepares it (gpnet_ros.model.training_data.input_points), or None."""
    prepared = input_points(cloud, num_points, rng)
    return None if prepared is None else prepared[0] + prepared[1]


def collect(planner: GPNetPlanner, objects: list[ObjectData], views_per_object: int, points_per_view: int,
            seed: int, fps_contacts: int = 0, progress: bool = True, desc: str = "contact scores") -> HeadData:
    """Features and teacher scores of contacts on online views of ``objects``: ``points_per_view``
    random points of each view, or, with ``fps_contacts`` > 0, the planner's farthest-point
    contacts of that many (as inference draws them)."""
    model = planner.model
    rng = np.random.default_rng(seed)
    renderers = _Renderers(capacity=2)
    feats, targets, cloud = [], [], []
    try:
        for obj in Progress(objects, desc=desc, unit="object", disable=not progress):
            for _ in range(views_per_object):
                pts = input_cloud(render_cloud(obj, rng, OnlineViewConfig(), renderers), model.config.num_points,
                                  rng)
                if pts is None:
                    continue
                f = model.encode(torch.as_tensor(pts, dtype=torch.float32)[None])[0]
                idx = (_contacts(pts, fps_contacts, "fps", rng) if fps_contacts
                       else rng.choice(len(pts), min(points_per_view, len(pts)), replace=False))
                feats.append(f[torch.as_tensor(idx)])
                targets.append(planner.contact_scores(pts, f, idx))
                cloud.append(torch.full((len(idx),), len(cloud), dtype=torch.int64))
    finally:
        for r, _ in renderers.items.values():
            r.close()
    if not feats:
        raise ValueError("no view of these objects gave an input cloud")
    return HeadData(torch.cat(feats), torch.cat(targets), torch.cat(cloud))


def fit(feature_dim: int, data: HeadData, config: ContactHeadConfig,
        progress: bool = True) -> tuple[torch.nn.Module, list]:
    """A head (F -> hidden -> 1) fitted to ``data``; returns it and the mean loss of each epoch."""
    gen = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)
    head = _mlp([feature_dim, config.hidden, 1])
    optim = torch.optim.Adam(head.parameters(), lr=config.lr)
    losses = []
    for _ in Progress(range(config.epochs), desc="fit", unit="epoch", disable=not progress):
        order = torch.randperm(len(data.targets), generator=gen)
        total = 0.0
        for s in range(0, len(order), config.batch):
            rows = order[s:s + config.batch]
            loss = F.binary_cross_entropy_with_logits(head(data.features[rows]).squeeze(1), data.targets[rows])
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
            total += float(loss.detach()) * len(rows)
        losses.append(total / len(order))
    return head, losses


def kept_share(logits: torch.Tensor, targets: torch.Tensor, cloud: torch.Tensor, keep: int) -> dict:
    """Per cloud, the contacts the ``keep`` highest ``logits`` keep: mean share of the cloud's best
    target they hold (``kept_best``) and share of clouds whose best contact they include
    (``best_kept``), over the clouds whose best target is above 0."""
    shares, hits = [], []
    for c in torch.unique(cloud):
        rows = torch.nonzero(cloud == c).flatten()
        t = targets[rows]
        if float(t.max()) <= 0:
            continue
        kept = logits[rows].topk(min(keep, len(rows))).indices
        shares.append(float(t[kept].max() / t.max()))
        hits.append(bool(int(t.argmax()) in set(kept.tolist())))
    return {"kept_best": float(np.mean(shares)) if shares else float("nan"),
            "best_kept": float(np.mean(hits)) if hits else float("nan"), "clouds": len(shares)}


def validate(head: torch.nn.Module, data: HeadData, keep: int, seed: int) -> dict:
    """:func:`kept_share` of ``head`` on validation contacts, beside a random choice of as many."""
    with torch.no_grad():
        logits = head(data.features).squeeze(1)
    rand = torch.rand(len(logits), generator=torch.Generator().manual_seed(seed))
    return {"head": kept_share(logits, data.targets, data.cloud, keep),
            "random": kept_share(rand, data.targets, data.cloud, keep)}


def train_contact_head(teacher: Path, train_objects: list[ObjectData], val_objects: list[ObjectData],
                       config: ContactHeadConfig, dataset: dict, progress: bool = True) -> dict:
    """The checkpoint payload of ``teacher`` with a contact head trained on ``train_objects``
    (validated on ``val_objects``), ``contact_head``/``contact_keep`` in its config and a
    ``contact_head`` record (config, recipe, data, fit and validation figures, the teacher's
    sha256); everything else (weights, dataset, training record) is the teacher's."""
    from gpnet_ros.model.checkpoint import load_model, read_checkpoint

    model, _ = load_model(teacher)
    payload = read_checkpoint(teacher)
    planner = GPNetPlanner(model)
    with torch.no_grad():   # the teacher's features and scores; only the fit needs gradients
        data = collect(planner, train_objects, config.views_per_object, config.points_per_view, config.seed,
                       progress=progress, desc="training contacts")
        val = collect(planner, val_objects[:config.val_objects], 1, 0, config.seed + 1,
                      fps_contacts=model.config.contacts, progress=progress, desc="validation contacts")
    head, losses = fit(model.backbone.out_channels, data, config, progress)
    metrics = validate(head, val, config.keep, config.seed)
    log.info("contact head: validation %s", metrics)
    new_config = replace(model.config, contact_head=config.hidden, contact_keep=config.keep)
    state = {**payload["state_dict"], **{f"contact_head.{k}": v for k, v in head.state_dict().items()}}
    payload = {**payload, "config": new_config.to_dict(), "state_dict": state}
    payload["contact_head"] = {
        "teacher": {"path": str(teacher), "sha256": hashlib.sha256(Path(teacher).read_bytes()).hexdigest()},
        "config": asdict(config), "recipe": RECIPE, "dataset": dataset,
        "train_rows": len(data.targets), "train_clouds": int(data.cloud.max()) + 1,
        "target_mean": float(data.targets.mean()), "epoch_losses": losses, "validation": metrics}
    return payload
