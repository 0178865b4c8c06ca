"""GPNet (Grasp Proposal Networks, NeurIPS 2020, Sec. 4) in pure PyTorch.

Pipeline for one object-frame cloud (metres; origin on the table under the object, z up):
  1. PointNet++ backbone -> per-point features f (N, F) (input scaled by (0.11, 0.11, 0.22)).
  2. Contacts p_i (a subset of the cloud) x anchors x~_j (grid, pruned) -> proposals.
  3. Proposal feature: a shared MLP over each contact's k neighbours (the k*stride nearest,
     every stride-th: a fixed-size sample of the neighbourhood, as the paper's resampling to
     100 points) [f(p'), (p' - p_i)/spacing], max-pooled over the ANCHOR-DEPENDENT
     neighbourhood of eq. (7): |p' - p_i| (|cos(p_i->p', x~_j->p_i)| + 1) <= eps.
     Two ways to pool (``direction_bins``):
       0  exact: a masked max-pool per proposal;
       D  binned: eq. (7) evaluated once per contact for D fixed directions covering the
          hemisphere (|cos| makes u and -u the same), each proposal takes the bin nearest its
          direction x~_j -> p_i. Per-contact work instead of per-proposal work: the
          proposal stage then costs a gather plus the heads' small layers.
     Then [pooled; anchor coordinates] (GPNet-Naive drops the anchor coordinates). The first
     layer of each head is split into its pooled part (applied once per contact and bin) and
     its anchor part (applied per proposal) - the same linear map, computed in less time.
  4. Heads: antipodal validity (logit), regression (anchor offset / positive radius, and the
     pitch as (cos, sin): the dataset's pitch spans (-pi/2, pi/2), whose sign a cosine alone
     cannot give), classification of the REGRESSED grasp from the neighbourhood recomputed with
     the predicted centre in place of the anchor: [pooled'; x^; cos phi^, sin phi^].
A predicted grasp is (c1 = p_i, c2 = 2 x^ - p_i, phi^), see gpnet_ros.core.grasp_frame.
  5. Optional contact head (not in the paper; ``contact_head`` > 0): an MLP on a point's backbone
     features, trained after the rest (gpnet_ros.training.contact_head) to rank contacts by the
     best product score of the grasps steps 2-4 propose there, so that inference can run steps
     2-4 on the best ``contact_keep`` of the sampled contacts only.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from gpnet_ros.model.pointnet2 import PointNet2Backbone, PointNet2Config
from gpnet_ros.model.proposals import ProposalConfig

SCALE = (0.11, 0.11, 0.22)


def cpu_backbone() -> PointNet2Config:
    """The default backbone: the official 4-level MSG layout (radii, neighbourhood sizes) with
    a quarter of the centroids (256/64/16/4 for 1024 input points) and narrower deep layers
    (1.5M parameters in all; faster to train than the official widths, docs/DESIGN_NOTES.md):
    a CPU training budget of an hour. PointNet2Config.official()
    restores the paper's layout."""
    return PointNet2Config(
        npoints=(256, 64, 16, 4),
        sa_mlps=(((16, 16, 32), (32, 32, 64)), ((64, 64, 128), (64, 64, 128)),
                 ((128, 128, 256), (128, 128, 256)), ((256, 256, 256), (256, 256, 256))),
        fp_mlps=((128, 128), (128, 128), (256, 256), (256, 256)))


@dataclass(frozen=True)
class GPNetConfig:
    num_points: int = 1024          # cloud size fed to the backbone
    contacts: int = 256             # contact points sampled per cloud at inference (GPNetPlanner, validation)
    contact_sampling: str = "random"  # how they are drawn: "random" (uniform) or "fps" (farthest point)
    neighbours: int = 48            # k points per contact (candidates of eq. 7) ...
    neighbour_stride: int = 5       # ... every stride-th of the k*stride nearest (reach ~3.5 cm, eps 3.8 cm)
    direction_bins: int = 12        # eq. (7) pooled once per contact for D directions; 0: exact per proposal
    neighbourhood_eps: float = 0.022 * float(np.sqrt(3.0))  # eps of eq. (7), metres
    local_dim: int = 128
    head_hidden: int = 128
    naive: bool = False             # GPNet-Naive: no anchor coordinates in proposal features
    contact_head: int = 0           # hidden width of the contact head (0: none): one logit per point from its
                                    # backbone features, how good the best grasp proposed at that contact is
    contact_keep: int = 0           # at inference, the contacts kept of those sampled, best by the contact
                                    # head (0: all); the proposals, heads and checks scale with it
    proposals: ProposalConfig = field(default_factory=ProposalConfig)
    backbone: PointNet2Config = field(default_factory=cpu_backbone)

    def __post_init__(self) -> None:
        check_contact_sampling(self.contact_sampling)
        if self.contact_head < 0 or self.contact_keep < 0:
            raise ValueError(f"contact_head and contact_keep must be >= 0, "
                             f"got {self.contact_head}, {self.contact_keep}")
        if self.contact_keep and not self.contact_head:
            raise ValueError("contact_keep needs a contact head (contact_head > 0) to choose the contacts")

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "GPNetConfig":
        """The config a checkpoint stored. Keys added after a checkpoint was written take the
        value that checkpoint was trained with, not today's default."""
        d = {**LEGACY, **d}
        d["proposals"] = ProposalConfig(**d.get("proposals", {}))
        d["backbone"] = PointNet2Config(**{k: _tuplify(v) for k, v in dict(d.get("backbone", {})).items()})
        return GPNetConfig(**d)


#: Fields newer than the first checkpoints, with the behaviour those had (every nearest point,
#: eq. (7) per proposal, 256 contacts at inference); today's defaults may differ.
LEGACY = {"neighbour_stride": 1, "direction_bins": 0, "contacts": 256, "contact_sampling": "random",
          "contact_head": 0, "contact_keep": 0}

#: GPNetConfig.contact_sampling values.
CONTACT_SAMPLING = ("random", "fps")


def check_contact_sampling(value: str) -> None:
    """ValueError unless ``value`` is one of CONTACT_SAMPLING."""
    if value not in CONTACT_SAMPLING:
        raise ValueError(f"contact_sampling must be one of {', '.join(CONTACT_SAMPLING)}, got {value!r}")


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
    dist (C,k); hidden (C,k,L) neighbour features; contact_xyz (C,3); binned (C,D,L) the
    eq. (7) pools per direction bin (None with exact pooling)."""

    xyz: torch.Tensor
    knn: torch.Tensor
    rel: torch.Tensor
    dist: torch.Tensor
    hidden: torch.Tensor
    contact_xyz: torch.Tensor
    binned: torch.Tensor | None = None


def hemisphere_directions(n: int) -> np.ndarray:
    """(n,3) unit vectors spread evenly over the upper hemisphere (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = i / n
    r = np.sqrt(1.0 - z ** 2)
    theta = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=1)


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
        self.contact_head = _mlp([f, config.contact_head, 1]) if config.contact_head else None
        self.register_buffer("scale", torch.tensor(SCALE, dtype=torch.float32), persistent=False)
        dirs = hemisphere_directions(max(config.direction_bins, 1))
        self.register_buffer("directions", torch.tensor(dirs, dtype=torch.float32), persistent=False)

    # -- features ------------------------------------------------------------------------
    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        """The backbone (see :meth:`encode`); the heads are called per cloud afterwards."""
        return self.encode(xyz)

    def encode(self, xyz: torch.Tensor) -> torch.Tensor:
        """(B,N,3) object-frame metres -> (B,N,F) per-point features."""
        return self.backbone(xyz / self.scale)

    def contact_logits(self, feats: torch.Tensor) -> torch.Tensor:
        """(C,F) backbone features of contact points -> (C,) contact-head logits (the model must
        have a contact head): higher where the best grasp proposed at that contact scores higher."""
        if self.contact_head is None:
            raise ValueError("this model has no contact head (contact_head = 0)")
        return self.contact_head(feats).squeeze(1)

    def local_context(self, xyz: torch.Tensor, feats: torch.Tensor, contact_idx: torch.Tensor) -> LocalContext:
        """One cloud: xyz (N,3), feats (N,F), contact_idx (C,) -> LocalContext."""
        cfg = self.config
        stride = max(cfg.neighbour_stride, 1)
        k = min(cfg.neighbours * stride, len(xyz))
        c_xyz = xyz[contact_idx]
        d = torch.cdist(c_xyz, xyz)                                  # (C,N)
        dist, knn = d.topk(k, dim=1, largest=False)                  # (C,k), nearest first (self at 0)
        dist, knn = dist[:, ::stride], knn[:, ::stride]
        rel = xyz[knn] - c_xyz[:, None, :]
        # first layer split into its point part (once per point) and its offset part
        first, F = self.local_mlp[0], feats.shape[1]
        h = (feats @ first.weight[:, :F].T)[knn] + (rel / cfg.proposals.spacing) @ first.weight[:, F:].T + first.bias
        hidden = self.local_mlp[1:](h)
        binned = self._binned_pools(rel, dist, hidden) if cfg.direction_bins > 0 else None
        return LocalContext(xyz, knn, rel, dist, hidden, c_xyz, binned)

    def _binned_pools(self, rel: torch.Tensor, dist: torch.Tensor, hidden: torch.Tensor,
                      chunk: int = 64) -> torch.Tensor:
        """(C,D,L): max of ``hidden`` over the neighbours eq. (7) keeps for each direction bin.

        With autograd, the arg-max is found on the (C,D,k,L) masked tensor without a graph and
        the maxima are gathered from ``hidden``: the same values and gradients (the max's
        gradient goes to its arg-max), for a (C,D,L) scatter instead of the backward of ops on
        (C,D,k,L) tensors, which was most of a training step's backward pass (docs/DESIGN_NOTES.md)."""
        keep = (rel @ self.directions.T).abs() + dist[..., None] <= self.config.neighbourhood_eps  # (C,k,D)
        keep[:, 0, :] = True                                                                      # p_i itself
        keep = keep.transpose(1, 2)[..., None]                                                    # (C,D,k,1)
        neg = hidden.new_tensor(float("-inf"))

        def masked(h, s):                                                                         # (chunk,D,k,L)
            return torch.where(keep[s:s + chunk], h[s:s + chunk, None], neg)

        starts = range(0, len(hidden), chunk)
        if not (torch.is_grad_enabled() and hidden.requires_grad):
            # hidden >= 0 (local_mlp ends in a ReLU) and p_i itself is always kept: zeroing the
            # others gives the same maxima as -inf, in fewer passes over smaller chunks (inference)
            kf, small = keep.to(hidden.dtype), max(chunk // 4, 1)
            return torch.cat([(kf[s:s + small] * hidden[s:s + small, None]).amax(dim=2)
                              for s in range(0, len(hidden), small)])
        with torch.no_grad():
            arg = torch.cat([masked(hidden.detach(), s).max(dim=2).indices for s in starts])      # (C,D,L) in [0,k)
        return hidden.gather(1, arg)

    def direction_bin(self, ctx: LocalContext, pair_contact: torch.Tensor, towards: torch.Tensor) -> torch.Tensor:
        """(P,) the direction bin of each proposal's direction towards -> p."""
        v = ctx.contact_xyz[pair_contact] - towards
        return (v @ self.directions.T).abs().argmax(dim=1)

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

    # -- heads ---------------------------------------------------------------------------
    def _head(self, head: nn.Sequential, ctx: LocalContext, pair_contact: torch.Tensor, towards: torch.Tensor,
              extra: torch.Tensor, bins: torch.Tensor | None = None) -> torch.Tensor:
        """``head`` on [pool(contact, towards); extra (P,E)]; with binned pooling the first
        layer's pooled part is applied per (contact, bin) and gathered."""
        first, L = head[0], self.config.local_dim
        if ctx.binned is None:
            x = first(torch.cat([self.pooled(ctx, pair_contact, towards), extra], 1))
        else:
            bins = self.direction_bin(ctx, pair_contact, towards) if bins is None else bins
            table = ctx.binned @ first.weight[:, :L].T                            # (C,D,H)
            x = table[pair_contact, bins] + F.linear(extra, first.weight[:, L:].contiguous(), first.bias)
        return head[1:](x)

    def _anchor_features(self, contact_xyz: torch.Tensor, anchor_xyz: torch.Tensor) -> torch.Tensor:
        return torch.cat([anchor_xyz / self.scale,
                          (anchor_xyz - contact_xyz) / self.config.proposals.pair_max_distance], 1)

    def _proposal_inputs(self, ctx: LocalContext, pair_contact: torch.Tensor, anchor_xyz: torch.Tensor):
        if self.config.naive:
            extra = anchor_xyz.new_zeros((len(anchor_xyz), 0))
        else:
            extra = self._anchor_features(ctx.contact_xyz[pair_contact], anchor_xyz)
        bins = None if ctx.binned is None else self.direction_bin(ctx, pair_contact, anchor_xyz)
        return extra, bins

    def antipodal_logits(self, ctx: LocalContext, pair_contact: torch.Tensor, anchor_xyz: torch.Tensor) -> torch.Tensor:
        """Antipodal logits (P,) alone (inference scores every proposal with this head first)."""
        extra, bins = self._proposal_inputs(ctx, pair_contact, anchor_xyz)
        return self._head(self.ap_head, ctx, pair_contact, anchor_xyz, extra, bins).squeeze(1)

    def regress(self, ctx: LocalContext, pair_contact: torch.Tensor, anchor_xyz: torch.Tensor):
        """Offsets (P,3) in units of the positive radius and pitch (cos, sin) (P,2) unit vectors."""
        extra, bins = self._proposal_inputs(ctx, pair_contact, anchor_xyz)
        reg = self._head(self.reg_head, ctx, pair_contact, anchor_xyz, extra, bins)
        pitch = reg[:, 3:5] / reg[:, 3:5].norm(dim=1, keepdim=True).clamp_min(1e-6)
        return reg[:, :3], pitch

    def propose(self, ctx: LocalContext, pair_contact: torch.Tensor, anchor_xyz: torch.Tensor):
        """Antipodal logits (P,), offsets (P,3) in units of the positive radius, pitch (cos, sin)
        (P,2) unit vectors, for proposals (contact index, anchor position (P,3))."""
        extra, bins = self._proposal_inputs(ctx, pair_contact, anchor_xyz)
        if ctx.binned is None:  # pool once for both heads
            x = torch.cat([self.pooled(ctx, pair_contact, anchor_xyz), extra], 1)
            ap, reg = self.ap_head(x).squeeze(1), self.reg_head(x)
        else:
            ap = self._head(self.ap_head, ctx, pair_contact, anchor_xyz, extra, bins).squeeze(1)
            reg = self._head(self.reg_head, ctx, pair_contact, anchor_xyz, extra, bins)
        pitch = reg[:, 3:5] / reg[:, 3:5].norm(dim=1, keepdim=True).clamp_min(1e-6)
        return ap, reg[:, :3], pitch

    def centres(self, anchor_xyz: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        return anchor_xyz + offset * self.config.proposals.positive_radius

    def classify(self, ctx: LocalContext, pair_contact: torch.Tensor, centre: torch.Tensor,
                 pitch: torch.Tensor) -> torch.Tensor:
        """Grasp-classification logits (P,) of regressed grasps (centre (P,3), pitch (P,2));
        centre and pitch are treated as inputs (no gradient into the regression)."""
        centre, pitch = centre.detach(), pitch.detach()
        extra = torch.cat([self._anchor_features(ctx.contact_xyz[pair_contact], centre), pitch], 1)
        return self._head(self.cls_head, ctx, pair_contact, centre, extra).squeeze(1)
