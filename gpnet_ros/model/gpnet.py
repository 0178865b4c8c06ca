"""GPNet (Grasp Proposal Networks, NeurIPS 2020, Sec. 4) in pure PyTorch.

Pipeline for one object-frame cloud (metres; origin on the table under the object, z up):
  1. PointNet++ backbone -> per-point features f (N, F) (input scaled by (0.11, 0.11, 0.22)).
  2. Contacts p_i (a subset of the cloud) x anchors x~_j (grid, pruned) -> proposals.
  3. Proposal feature: a shared MLP over each contact's k nearest neighbours
     [f(p'), (p' - p_i)/spacing], max-pooled over the ANCHOR-DEPENDENT neighbourhood of
     eq. (7): |p' - p_i| (|cos(p_i->p', x~_j->p_i)| + 1) <= eps. (The paper resamples the
     neighbourhood to 100 points; a masked max-pool over the k nearest is its order-free,
     batched equivalent and much cheaper on a CPU.) Then [pooled; anchor coordinates]
     (GPNet-Naive drops the anchor coordinates).
  4. Heads: antipodal validity (logit), regression (anchor offset / positive radius, and the
     pitch as (cos, sin): the dataset's pitch spans (-pi/2, pi/2), whose sign a cosine alone
     cannot give), classification of the REGRESSED grasp from the neighbourhood recomputed with
     the predicted centre in place of the anchor: [pooled'; x^; cos phi^, sin phi^].
A predicted grasp is (c1 = p_i, c2 = 2 x^ - p_i, phi^), see gpnet_ros.core.grasp_geometry.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from gpnet_ros.model.pointnet2 import PointNet2Backbone, PointNet2Config
from gpnet_ros.model.proposals import ProposalConfig

SCALE = (0.11, 0.11, 0.22)


def cpu_backbone() -> PointNet2Config:
    """The default backbone: the official 4-level MSG layout (radii, neighbourhood sizes) with
    a quarter of the centroids (256/64/16/4 for 1024 input points) and narrower deep layers
    (1.5M parameters in all, 0.6 s per 4-cloud training step on one CPU thread, against 0.9 s
    for the official widths): a CPU training budget of an hour. PointNet2Config.official()
    restores the paper's layout."""
    return PointNet2Config(
        npoints=(256, 64, 16, 4),
        sa_mlps=(((16, 16, 32), (32, 32, 64)), ((64, 64, 128), (64, 64, 128)),
                 ((128, 128, 256), (128, 128, 256)), ((256, 256, 256), (256, 256, 256))),
        fp_mlps=((128, 128), (128, 128), (256, 256), (256, 256)))


@dataclass(frozen=True)
class GPNetConfig:
    num_points: int = 1024          # cloud size fed to the backbone
    neighbours: int = 32            # k nearest points per contact (candidates of eq. 7)
    neighbourhood_eps: float = 0.022 * float(np.sqrt(3.0))  # eps of eq. (7), metres
    local_dim: int = 128
    head_hidden: int = 128
    naive: bool = False             # GPNet-Naive: no anchor coordinates in proposal features
    proposals: ProposalConfig = field(default_factory=ProposalConfig)
    backbone: PointNet2Config = field(default_factory=cpu_backbone)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "GPNetConfig":
        d = dict(d)
        d["proposals"] = ProposalConfig(**d.get("proposals", {}))
        d["backbone"] = PointNet2Config(**{k: _tuplify(v) for k, v in dict(d.get("backbone", {})).items()})
        return GPNetConfig(**d)


def _tuplify(v):
    """Lists (from YAML/JSON) back to the nested tuples the config dataclasses use."""
    return tuple(_tuplify(x) for x in v) if isinstance(v, (list, tuple)) else v


def _mlp(sizes: list[int], last_activation: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


@dataclass
class LocalContext:
    """Per-cloud tensors reused by every proposal of that cloud.

    xyz (N,3) metres; knn (C,k) neighbour indices of each contact; rel (C,k,3) p' - p_i;
    dist (C,k); hidden (C,k,L) neighbour features; contact_xyz (C,3)."""

    xyz: torch.Tensor
    knn: torch.Tensor
    rel: torch.Tensor
    dist: torch.Tensor
    hidden: torch.Tensor
    contact_xyz: torch.Tensor


class GPNet(nn.Module):
    def __init__(self, config: GPNetConfig = GPNetConfig()):
        super().__init__()
        self.config = config
        self.backbone = PointNet2Backbone(config.backbone)
        f = self.backbone.out_channels
        L, H = config.local_dim, config.head_hidden
        self.local_mlp = _mlp([f + 3, L, L], last_activation=True)
        anchor_dim = 0 if config.naive else 6
        self.ap_head = _mlp([L + anchor_dim, H, H // 2, 1])
        self.reg_head = _mlp([L + anchor_dim, H, H // 2, 5])
        self.cls_head = _mlp([L + 8, H, H // 2, 1])
        self.register_buffer("scale", torch.tensor(SCALE, dtype=torch.float32), persistent=False)

    # -- features ------------------------------------------------------------------------
    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        """The backbone (see :meth:`encode`); the heads are called per cloud afterwards."""
        return self.encode(xyz)

    def encode(self, xyz: torch.Tensor) -> torch.Tensor:
        """(B,N,3) object-frame metres -> (B,N,F) per-point features."""
        return self.backbone(xyz / self.scale)

    def local_context(self, xyz: torch.Tensor, feats: torch.Tensor, contact_idx: torch.Tensor) -> LocalContext:
        """One cloud: xyz (N,3), feats (N,F), contact_idx (C,) -> LocalContext."""
        k = min(self.config.neighbours, len(xyz))
        c_xyz = xyz[contact_idx]
        d = torch.cdist(c_xyz, xyz)                                  # (C,N)
        dist, knn = d.topk(k, dim=1, largest=False)                  # (C,k), nearest first (self at 0)
        rel = xyz[knn] - c_xyz[:, None, :]
        spacing = self.config.proposals.spacing
        hidden = self.local_mlp(torch.cat([feats[knn], rel / spacing], dim=2))
        return LocalContext(xyz, knn, rel, dist, hidden, c_xyz)

    def pooled(self, ctx: LocalContext, pair_contact: torch.Tensor, towards: torch.Tensor) -> torch.Tensor:
        """Anchor-dependent neighbourhood features (P,L) for proposals whose contact is
        ``pair_contact`` (P,) and whose anchor (or predicted centre) is ``towards`` (P,3).

        Exact shortcut: where eq. (7) keeps all k candidates, the pooled feature is the
        contact's plain max over its k neighbours, computed once per contact."""
        eps = self.config.neighbourhood_eps
        full = ctx.hidden.max(dim=1).values                                   # (C,L)
        v = ctx.contact_xyz[pair_contact] - towards                            # x~ -> p
        v = v / v.norm(dim=1, keepdim=True).clamp_min(1e-9)
        rel, dist = ctx.rel[pair_contact], ctx.dist[pair_contact]              # (P,k,3), (P,k)
        cos = (rel * v[:, None, :]).sum(2) / dist.clamp_min(1e-9)
        keep = dist * (cos.abs() + 1.0) <= eps
        keep[:, 0] = True                                                      # p_i itself
        out = full[pair_contact]
        partial = torch.nonzero(~keep.all(dim=1)).flatten()
        for s in range(0, len(partial), 4096):
            rows = partial[s:s + 4096]
            h = ctx.hidden[pair_contact[rows]].masked_fill(~keep[rows][..., None], float("-inf"))
            out = out.index_put((rows,), h.max(dim=1).values)
        return out

    def _anchor_features(self, contact_xyz: torch.Tensor, anchor_xyz: torch.Tensor) -> torch.Tensor:
        return torch.cat([anchor_xyz / self.scale, (anchor_xyz - contact_xyz) / self.config.proposals.pair_max_distance], 1)

    # -- heads ---------------------------------------------------------------------------
    def propose(self, ctx: LocalContext, pair_contact: torch.Tensor, anchor_xyz: torch.Tensor):
        """Antipodal logits (P,), offsets (P,3) in units of the positive radius, pitch (cos, sin)
        (P,2) unit vectors, for proposals (contact index, anchor position (P,3))."""
        x = self.pooled(ctx, pair_contact, anchor_xyz)
        if not self.config.naive:
            x = torch.cat([x, self._anchor_features(ctx.contact_xyz[pair_contact], anchor_xyz)], 1)
        ap = self.ap_head(x).squeeze(1)
        reg = self.reg_head(x)
        pitch = reg[:, 3:5] / reg[:, 3:5].norm(dim=1, keepdim=True).clamp_min(1e-6)
        return ap, reg[:, :3], pitch

    def centres(self, anchor_xyz: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        return anchor_xyz + offset * self.config.proposals.positive_radius

    def classify(self, ctx: LocalContext, pair_contact: torch.Tensor, centre: torch.Tensor, pitch: torch.Tensor) -> torch.Tensor:
        """Grasp-classification logits (P,) of regressed grasps (centre (P,3), pitch (P,2));
        centre and pitch are treated as inputs (no gradient into the regression)."""
        centre, pitch = centre.detach(), pitch.detach()
        x = self.pooled(ctx, pair_contact, centre)
        x = torch.cat([x, self._anchor_features(ctx.contact_xyz[pair_contact], centre), pitch], 1)
        return self.cls_head(x).squeeze(1)
