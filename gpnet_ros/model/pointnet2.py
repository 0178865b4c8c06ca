"""PointNet++ backbone with point-wise features (Qi et al., NeurIPS 2017), pure PyTorch.

GPNet (Wu et al., NeurIPS 2020) extracts one feature vector per input point with the
multi-scale-grouping (MSG) PointNet++ segmentation network; this module provides it without
custom CUDA/C++ ops, so it runs unchanged on CPU and CUDA. Everything is batch-first and
channels-last: clouds are ``(B, N, 3)``, features ``(B, N, C)``.

Coordinates: the radii are in the *normalised* coordinates the caller feeds in. GPNet scales
the object-frame cloud by ``(1/0.11, 1/0.11, 1/0.22)`` per axis (x, y, z) so that its
22 cm workspace cube, ``[-0.11, 0.11]^2 x [0, 0.22]`` m, maps to ``[-1, 1]^2 x [0, 1]``;
the default radii 0.05 ... 0.8 are meant for that frame.

Ops (no learnable parameters, no gradient through indices):

- :func:`farthest_point_sample` - iterative farthest point sampling (FPS).
- :func:`ball_query` - first ``nsample`` points within a radius, official padding rule
  (:func:`ball_query_multi`: several radii sharing one distance computation).
- :func:`group` - gather ``(B, N, C)`` rows by ``(B, S, K)`` indices.
- :func:`three_nn` / :func:`three_nn_interpolate` - inverse-distance interpolation.

Modules: :class:`SetAbstractionMSG`, :class:`FeaturePropagation`, :class:`PointNet2Backbone`
configured by :class:`PointNet2Config`.

Normalisation: the shared MLPs use GroupNorm (``gcd(C, 8)`` groups) by default, not the
BatchNorm of the reference implementation. GPNet trains on batches of 1-8 clouds, each one
view of one object, so a batch's statistics are those of very few, strongly correlated
samples and BatchNorm's running averages lag behind them; the network then computes a
different function in eval mode than the one it was trained as. GroupNorm normalises each
cloud with its own statistics, has no running state, and so behaves identically in train and
eval mode for any batch size, including 1. ``norm="batch"`` (BatchNorm over all points of the
batch, as the reference) and ``norm="none"`` are available for comparison.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Sequence, Union

import torch
from torch import Tensor, nn

__all__ = [
    "FeaturePropagation",
    "NearestNeighbours",
    "PointNet2Backbone",
    "PointNet2Config",
    "SetAbstractionMSG",
    "SetAbstractionOutput",
    "SharedMLP",
    "ball_query",
    "ball_query_multi",
    "farthest_point_sample",
    "group",
    "three_nn",
    "three_nn_interpolate",
]

# Largest number of (query, point) pairs whose distances are held at once by ball_query and
# three_nn; about 40 bytes a pair at peak (float32 distances, int64 keys, temporaries),
# so ~170 MB. Queries are processed in chunks beyond that.
_MAX_PAIRS = 1 << 22


# --------------------------------------------------------------------------------------------
# input checks


def _check_cloud(name: str, xyz: Tensor) -> None:
    if not isinstance(xyz, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(xyz).__name__}")
    if xyz.dim() != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (B, N, 3), got {tuple(xyz.shape)}")
    if not xyz.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {xyz.dtype}")
    if xyz.shape[1] == 0:
        raise ValueError(f"{name} must hold at least one point, got {tuple(xyz.shape)}")


def _check_same_batch(a_name: str, a: Tensor, b_name: str, b: Tensor) -> None:
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"batch sizes differ: {a_name} {tuple(a.shape)} vs {b_name} {tuple(b.shape)}")
    if a.device != b.device:
        raise ValueError(f"devices differ: {a_name} on {a.device}, {b_name} on {b.device}")


def _check_positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")


def _query_chunks(batch: int, num_queries: int, num_points: int) -> list[slice]:
    """Slices of the query axis with ``batch * len(chunk) * num_points <= _MAX_PAIRS``
    (at least one query a chunk)."""
    chunk = max(1, _MAX_PAIRS // max(1, batch * num_points))
    return [slice(s0, min(s0 + chunk, num_queries)) for s0 in range(0, num_queries, chunk)]


def _square_distances(queries: Tensor, points: Tensor) -> Tensor:
    """Squared Euclidean distances ``(B, S, 3), (B, N, 3) -> (B, S, N)``.

    Computed from coordinate differences, ``dx^2 + dy^2 + dz^2`` in that order (not the
    ``|a|^2 + |b|^2 - 2ab`` expansion), so a point's distance to itself is exactly 0 and the
    values are those of the obvious per-pair formula, bit for bit.
    """
    q = queries.transpose(1, 2).contiguous()  # (B, 3, S): contiguous rows per coordinate
    p = points.transpose(1, 2).contiguous()  # (B, 3, N)
    d2 = (q[:, 0, :, None] - p[:, 0, None, :]).square_()
    d2 += (q[:, 1, :, None] - p[:, 1, None, :]).square_()
    d2 += (q[:, 2, :, None] - p[:, 2, None, :]).square_()
    return d2


# --------------------------------------------------------------------------------------------
# ops


def farthest_point_sample(
    xyz: Tensor, npoint: int, start_idx: Union[None, int, Tensor] = None
) -> Tensor:
    """Iterative farthest point sampling.

    Starting from ``start_idx``, repeatedly adds the point whose distance to the already
    chosen set is largest (ties: lowest index). Deterministic given the start index; loops
    over the ``npoint`` iterations (inherently sequential), vectorised over the batch.

    Args:
        xyz: ``(B, N, 3)`` points.
        npoint: number of points to choose, ``1 <= npoint <= N``.
        start_idx: first point: ``None`` (index 0, as the reference CUDA op), an int used for
            every cloud, or a ``(B,)`` integer tensor, one index per cloud.

    Returns:
        ``(B, npoint)`` int64 indices into ``N``; ``idx[:, 0] == start_idx``. Clouds with fewer
        than ``npoint`` distinct points repeat indices once all distances are zero.
    """
    _check_cloud("xyz", xyz)
    B, N, _ = xyz.shape
    _check_positive_int("npoint", npoint)
    if npoint > N:
        raise ValueError(f"npoint ({npoint}) exceeds the number of points N ({N})")
    if start_idx is None:
        farthest = torch.zeros(B, dtype=torch.long, device=xyz.device)
    elif isinstance(start_idx, Tensor):
        if start_idx.shape != (B,) or start_idx.dtype not in (torch.int32, torch.int64, torch.int16, torch.uint8):
            raise ValueError(
                f"start_idx must be a ({B},) integer tensor, got {start_idx.dtype} {tuple(start_idx.shape)}"
            )
        farthest = start_idx.to(device=xyz.device, dtype=torch.long)
        if bool((farthest < 0).any()) or bool((farthest >= N).any()):
            raise ValueError(f"start_idx values must lie in [0, {N})")
    elif isinstance(start_idx, int) and not isinstance(start_idx, bool):
        if not 0 <= start_idx < N:
            raise ValueError(f"start_idx must lie in [0, {N}), got {start_idx}")
        farthest = torch.full((B,), start_idx, dtype=torch.long, device=xyz.device)
    else:
        raise ValueError(f"start_idx must be None, an int or a (B,) tensor, got {type(start_idx).__name__}")

    if B == 1 and xyz.device.type == "cpu":  # one cloud (inference): numpy's per-step overhead is lower
        return _farthest_point_sample_one(xyz.detach()[0].T.contiguous().numpy(), npoint, int(farthest[0]))[None]
    with torch.no_grad():
        # coordinate-major copy: the per-step broadcast subtract runs over contiguous rows
        xyz_t = xyz.detach().transpose(1, 2).contiguous()  # (B, 3, N)
        min_d2 = torch.full((B, N), math.inf, dtype=xyz.dtype, device=xyz.device)
        diff = torch.empty_like(xyz_t)
        d2 = torch.empty_like(min_d2)
        chosen = [farthest]
        for _ in range(npoint - 1):
            centre = xyz_t.gather(2, farthest.view(B, 1, 1).expand(B, 3, 1))  # (B, 3, 1)
            torch.sub(xyz_t, centre, out=diff)
            torch.sum(diff.square_(), dim=1, out=d2)
            torch.minimum(min_d2, d2, out=min_d2)
            farthest = min_d2.argmax(dim=-1)  # first maximum: lowest index on ties
            chosen.append(farthest)
    return torch.stack(chosen, dim=1)


def _farthest_point_sample_one(xyz_t, npoint: int, start: int) -> Tensor:
    """:func:`farthest_point_sample` of one cloud given coordinate-major (3, N) as a numpy array:
    the same steps in the same precision, so the same indices (npoint,), at less than torch's
    per-step cost on a CPU (the loop is a few small operations per step; docs/DESIGN_NOTES.md,
    gpnet_ros/model/pointnet2.py)."""
    import numpy as np

    min_d2 = np.full(xyz_t.shape[1], np.inf, dtype=xyz_t.dtype)
    diff, d2 = np.empty_like(xyz_t), np.empty_like(min_d2)
    chosen = np.empty(npoint, dtype=np.int64)
    chosen[0] = farthest = start
    for i in range(1, npoint):
        np.subtract(xyz_t, xyz_t[:, farthest:farthest + 1], out=diff)
        np.square(diff, out=diff)
        np.sum(diff, axis=0, out=d2)
        np.minimum(min_d2, d2, out=min_d2)
        chosen[i] = farthest = int(min_d2.argmax())  # first maximum: lowest index on ties
    return torch.from_numpy(chosen)


def ball_query(xyz: Tensor, new_xyz: Tensor, radius: float, nsample: int) -> Tensor:
    """Neighbourhoods of ``new_xyz`` in ``xyz`` with the official PointNet++ semantics.

    For each centre, takes the first ``nsample`` points, in index order, with squared distance
    strictly below ``radius**2``, and fills the remaining slots with the first of them. A
    centre with no point within the radius gets its nearest point (lowest index on ties) in
    every slot (the reference CUDA op would give index 0 there). Distances are computed for
    chunks of centres so that at most ``_MAX_PAIRS`` pairs (~170 MB) are held at once.

    Args:
        xyz: ``(B, N, 3)`` points searched.
        new_xyz: ``(B, S, 3)`` centres (same batch and device as ``xyz``).
        radius: ball radius, > 0, in the units of ``xyz``.
        nsample: neighbourhood size ``K``, >= 1 (may exceed ``N``: slots are then padded).

    Returns:
        ``(B, S, nsample)`` int64 indices into ``N``.
    """
    return ball_query_multi(xyz, new_xyz, [radius], [nsample])[0]


def ball_query_multi(
    xyz: Tensor, new_xyz: Tensor, radii: Sequence[float], nsamples: Sequence[int]
) -> list[Tensor]:
    """:func:`ball_query` for several ``(radius, nsample)`` scales sharing one distance
    computation: returns ``[ball_query(xyz, new_xyz, r, k) for r, k in zip(radii, nsamples)]``,
    each ``(B, S, k)``."""
    _check_cloud("xyz", xyz)
    _check_cloud("new_xyz", new_xyz)
    _check_same_batch("xyz", xyz, "new_xyz", new_xyz)
    if len(radii) != len(nsamples) or len(radii) == 0:
        raise ValueError(f"need one nsample per radius, got {len(radii)} radii and {len(nsamples)} nsamples")
    for radius, nsample in zip(radii, nsamples, strict=True):
        _check_positive_int("nsample", nsample)
        if isinstance(radius, bool) or not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive finite number, got {radius!r}")
    B, N, _ = xyz.shape
    S = new_xyz.shape[1]
    outs = [torch.empty(B, S, k, dtype=torch.long, device=xyz.device) for k in nsamples]
    with torch.no_grad():
        xyz, new_xyz = xyz.detach(), new_xyz.detach().to(xyz.dtype)
        order = torch.arange(N, device=xyz.device)
        for chunk in _query_chunks(B, S, N):
            d2 = _square_distances(new_xyz[:, chunk], xyz)  # (B, s, N)
            for radius, nsample, out in zip(radii, nsamples, outs, strict=True):
                k = min(nsample, N)
                # index of each point inside the ball, N (beyond any index) outside; the k
                # smallest keys are the first k points inside, in index order
                keys = torch.where(d2 < radius * radius, order, N)
                first = keys.topk(k, dim=-1, largest=False, sorted=True).values  # (B, s, k)
                head = first[..., 0]  # (B, s) first point inside, N if none
                empty = head >= N
                if bool(empty.any()):
                    head = torch.where(empty, d2.argmin(dim=-1), head)
                out[:, chunk, :k] = torch.where(first < N, first, head[..., None])
                out[:, chunk, k:] = head[..., None]
    return outs


def group(points: Tensor, idx: Tensor) -> Tensor:
    """Gather rows: ``out[b, s, k] = points[b, idx[b, s, k]]``.

    Args:
        points: ``(B, N, C)`` values (differentiable).
        idx: ``(B, S, K)`` integer indices into ``N``.

    Returns:
        ``(B, S, K, C)``.
    """
    if not isinstance(points, Tensor) or points.dim() != 3:
        raise ValueError(f"points must have shape (B, N, C), got {getattr(points, 'shape', type(points))}")
    if not isinstance(idx, Tensor) or idx.dim() != 3 or idx.is_floating_point() or idx.is_complex():
        raise ValueError(f"idx must be an integer tensor of shape (B, S, K), got {getattr(idx, 'shape', type(idx))}")
    _check_same_batch("points", points, "idx", idx)
    B, N, C = points.shape
    _, S, K = idx.shape
    if idx.numel() and (bool((idx < 0).any()) or bool((idx >= N).any())):
        raise ValueError(f"idx values must lie in [0, {N})")
    flat = idx.reshape(B, S * K, 1).expand(B, S * K, C).long()
    return points.gather(1, flat).reshape(B, S, K, C)


class NearestNeighbours(NamedTuple):
    """Result of :func:`three_nn`: Euclidean ``dist`` and ``idx``, both ``(B, n, k)``,
    sorted by increasing distance."""

    dist: Tensor
    idx: Tensor


def three_nn(unknown: Tensor, known: Tensor, k: int = 3) -> NearestNeighbours:
    """The ``min(k, m)`` nearest ``known`` points of every ``unknown`` point.

    Args:
        unknown: ``(B, n, 3)`` query points.
        known: ``(B, m, 3)`` points searched.
        k: neighbours wanted (3 for PointNet++ feature propagation).

    Returns:
        :class:`NearestNeighbours` with ``(B, n, min(k, m))`` distances and int64 indices
        into ``m``; no gradient.
    """
    _check_cloud("unknown", unknown)
    _check_cloud("known", known)
    _check_same_batch("unknown", unknown, "known", known)
    _check_positive_int("k", k)
    B, n, _ = unknown.shape
    m = known.shape[1]
    kk = min(k, m)
    dist = torch.empty(B, n, kk, dtype=known.dtype, device=known.device)
    idx = torch.empty(B, n, kk, dtype=torch.long, device=known.device)
    with torch.no_grad():
        unknown, known = unknown.detach().to(known.dtype), known.detach()
        for chunk in _query_chunks(B, n, m):
            d2 = _square_distances(unknown[:, chunk], known)  # (B, s, m)
            top = d2.topk(kk, dim=-1, largest=False, sorted=True)
            dist[:, chunk] = top.values.sqrt()
            idx[:, chunk] = top.indices
    return NearestNeighbours(dist, idx)


def three_nn_interpolate(unknown: Tensor, known: Tensor, known_feats: Tensor) -> Tensor:
    """Inverse-distance weighted interpolation from the 3 nearest known points.

    ``out_i = sum_j w_ij f_j / sum_j w_ij`` with ``w_ij = 1 / (d_ij + 1e-8)`` over the 3 nearest
    known points ``j`` of unknown point ``i`` (all ``m`` of them when ``m < 3``), ``d`` the
    Euclidean distance. Differentiable in ``known_feats``; not in the coordinates (as the
    reference op).

    Args:
        unknown: ``(B, n, 3)`` points to interpolate at.
        known: ``(B, m, 3)`` points with features.
        known_feats: ``(B, m, C)`` their features.

    Returns:
        ``(B, n, C)`` interpolated features.
    """
    _check_cloud("unknown", unknown)
    _check_cloud("known", known)
    if not isinstance(known_feats, Tensor) or known_feats.dim() != 3 or known_feats.shape[:2] != known.shape[:2]:
        raise ValueError(
            f"known_feats must have shape (B, m, C) = ({known.shape[0]}, {known.shape[1]}, C), "
            f"got {getattr(known_feats, 'shape', type(known_feats))}"
        )
    dist, idx = three_nn(unknown, known, 3)
    weight = 1.0 / (dist + 1e-8)
    weight = (weight / weight.sum(dim=-1, keepdim=True)).to(known_feats.dtype)  # (B, n, k)
    return (group(known_feats, idx) * weight[..., None]).sum(dim=2)


# --------------------------------------------------------------------------------------------
# modules


def _num_groups(channels: int) -> int:
    return math.gcd(channels, 8)


class _Norm(nn.Module):
    """Normalisation over the last (channel) axis of a ``(B, ..., C)`` tensor."""

    def __init__(self, channels: int, kind: str) -> None:
        super().__init__()
        self.kind = kind
        if kind == "group":
            self.norm = nn.GroupNorm(_num_groups(channels), channels)
        elif kind == "batch":
            self.norm = nn.BatchNorm1d(channels)
        else:
            raise ValueError(f"unknown norm {kind!r}")

    def forward(self, x: Tensor) -> Tensor:
        shape = x.shape
        C = shape[-1]
        if self.kind == "batch":  # statistics over every point of the batch
            return self.norm(x.reshape(-1, C)).reshape(shape)
        # group: statistics per cloud over all its points and the channels of a group. The
        # (B, C, L, 1) view of channels-last data is in torch.channels_last memory format,
        # which GroupNorm's CPU kernel handles without a copy.
        y = x.reshape(shape[0], -1, 1, C).permute(0, 3, 1, 2)
        return self.norm(y).permute(0, 2, 3, 1).reshape(shape)


class SharedMLP(nn.Sequential):
    """Per-point MLP on the last axis: ``[Linear -> norm -> ReLU] * len(channels)``.

    Input ``(..., channels[0])`` (leading dims ``B, ...``), output ``(..., channels[-1])``.
    ``norm`` is ``"group"``, ``"batch"`` or ``"none"`` (then the Linear layers have biases).
    """

    def __init__(self, in_channels: int, channels: Sequence[int], norm: str = "group") -> None:
        if norm not in ("group", "batch", "none"):
            raise ValueError(f"norm must be 'group', 'batch' or 'none', got {norm!r}")
        if len(channels) == 0 or any(c < 1 for c in channels):
            raise ValueError(f"channels must be a non-empty list of positive ints, got {channels!r}")
        layers: list[nn.Module] = []
        for c_in, c_out in zip([in_channels, *channels[:-1]], channels, strict=True):
            layers.append(nn.Linear(c_in, c_out, bias=norm == "none"))
            if norm != "none":
                layers.append(_Norm(c_out, norm))
            layers.append(nn.ReLU(inplace=True))
        super().__init__(*layers)
        self.in_channels = in_channels
        self.out_channels = channels[-1]


class SetAbstractionOutput(NamedTuple):
    """Output of :class:`SetAbstractionMSG`: centroids ``xyz`` ``(B, S, 3)``, their
    ``features`` ``(B, S, out_channels)`` and their indices ``idx`` ``(B, S)`` in the input."""

    xyz: Tensor
    features: Tensor
    idx: Tensor


class SetAbstractionMSG(nn.Module):
    """Multi-scale-grouping set abstraction level.

    ``S = min(npoint, N)`` centroids by FPS; for each scale ``r, K``: ball query, group the
    neighbours' coordinates relative to the centroid concatenated with their features
    ``(B, S, K, 3 + C)``, shared MLP, max-pool over the ``K`` neighbours; the scales'
    features are concatenated (``out_channels = sum(mlp[-1] for mlp in mlps)``).

    Args:
        npoint: number of centroids (fewer when the input has fewer points).
        radii: ball radius per scale.
        nsamples: neighbourhood size per scale.
        in_channels: ``C`` of the input features (0: coordinates only).
        mlps: output widths of each scale's shared MLP.
        norm: normalisation of the MLPs, see :class:`SharedMLP`.
    """

    def __init__(
        self,
        npoint: int,
        radii: Sequence[float],
        nsamples: Sequence[int],
        in_channels: int,
        mlps: Sequence[Sequence[int]],
        norm: str = "group",
    ) -> None:
        super().__init__()
        _check_positive_int("npoint", npoint)
        if not (len(radii) == len(nsamples) == len(mlps) >= 1):
            raise ValueError(
                f"radii, nsamples and mlps need one entry per scale, got {len(radii)}, {len(nsamples)}, {len(mlps)}"
            )
        if in_channels < 0:
            raise ValueError(f"in_channels must be >= 0, got {in_channels}")
        self.npoint = npoint
        self.radii = [float(r) for r in radii]
        self.nsamples = [int(k) for k in nsamples]
        self.in_channels = in_channels
        self.mlps = nn.ModuleList(SharedMLP(3 + in_channels, list(mlp), norm) for mlp in mlps)
        self.out_channels = sum(mlp.out_channels for mlp in self.mlps)

    def forward(
        self, xyz: Tensor, features: Optional[Tensor] = None, start_idx: Union[None, int, Tensor] = None
    ) -> SetAbstractionOutput:
        """``xyz (B, N, 3)``, ``features (B, N, in_channels)`` or None when in_channels is 0;
        ``start_idx`` is the FPS start (see :func:`farthest_point_sample`)."""
        _check_cloud("xyz", xyz)
        _check_features("features", features, xyz, self.in_channels)
        idx = farthest_point_sample(xyz, min(self.npoint, xyz.shape[1]), start_idx)  # (B, S)
        new_xyz = group(xyz, idx[..., None])[:, :, 0]  # (B, S, 3)
        pooled = []
        neighbourhoods = ball_query_multi(xyz, new_xyz, self.radii, self.nsamples)
        for nbr, mlp in zip(neighbourhoods, self.mlps, strict=True):  # nbr (B, S, K) per scale
            x = group(xyz, nbr) - new_xyz[:, :, None, :]  # (B, S, K, 3)
            if features is not None:
                x = torch.cat([x, group(features, nbr)], dim=-1)  # (B, S, K, 3 + C)
            pooled.append(mlp(x).amax(dim=2))  # (B, S, C_scale)
        return SetAbstractionOutput(new_xyz, torch.cat(pooled, dim=-1), idx)


class FeaturePropagation(nn.Module):
    """Feature propagation level: 3-NN interpolation from the coarse level, concatenation
    with the fine level's own (skip) features, shared MLP.

    Args:
        in_channels: coarse feature channels + skip feature channels.
        mlp: output widths of the shared MLP.
        norm: normalisation of the MLP, see :class:`SharedMLP`.
    """

    def __init__(self, in_channels: int, mlp: Sequence[int], norm: str = "group") -> None:
        super().__init__()
        self.in_channels = in_channels
        self.mlp = SharedMLP(in_channels, list(mlp), norm)
        self.out_channels = self.mlp.out_channels

    def forward(
        self, unknown_xyz: Tensor, known_xyz: Tensor, known_feats: Tensor, unknown_feats: Optional[Tensor] = None
    ) -> Tensor:
        """``unknown_xyz (B, n, 3)``, ``known_xyz (B, m, 3)``, ``known_feats (B, m, C1)``,
        ``unknown_feats (B, n, C2)`` or None, ``C1 + C2 == in_channels`` -> ``(B, n, out_channels)``."""
        x = three_nn_interpolate(unknown_xyz, known_xyz, known_feats)
        if unknown_feats is not None:
            if unknown_feats.dim() != 3 or unknown_feats.shape[:2] != unknown_xyz.shape[:2]:
                raise ValueError(
                    f"unknown_feats must have shape {tuple(unknown_xyz.shape[:2])} + (C,), "
                    f"got {tuple(unknown_feats.shape)}"
                )
            x = torch.cat([x, unknown_feats], dim=-1)
        if x.shape[-1] != self.in_channels:
            raise ValueError(f"expected {self.in_channels} channels (coarse + skip), got {x.shape[-1]}")
        return self.mlp(x)


def _check_features(name: str, features: Optional[Tensor], xyz: Tensor, channels: int) -> None:
    if features is None:
        if channels:
            raise ValueError(f"{name} of shape (B, N, {channels}) required, got None")
        return
    if not isinstance(features, Tensor) or features.dim() != 3 or features.shape != (*xyz.shape[:2], channels):
        raise ValueError(
            f"{name} must have shape ({xyz.shape[0]}, {xyz.shape[1]}, {channels}), "
            f"got {getattr(features, 'shape', type(features))}"
        )


@dataclass(frozen=True)
class PointNet2Config:
    """Layout of :class:`PointNet2Backbone`.

    Defaults: the official GPNet / PointNet++ MSG segmentation backbone (layer widths, radii,
    neighbourhood sizes) with half the centroids per level for CPU inference:
    ``npoints`` 512/128/32/8 instead of 1024/256/64/16 (:meth:`official` gives those). Radii
    are in GPNet's normalised coordinates (cloud scaled by ``1/(0.11, 0.11, 0.22)``, see the
    module docstring).

    Attributes:
        in_channels: per-point input feature channels (0: coordinates only).
        npoints: centroids per set-abstraction level.
        radii: ball radii per level and scale.
        nsamples: neighbourhood sizes per level and scale.
        sa_mlps: shared-MLP widths per level and scale.
        fp_mlps: feature-propagation MLP widths, finest level first (``fp_mlps[0]`` produces
            the per-point output; ``fp_mlps[i]`` brings level ``i + 1`` to level ``i``).
        norm: "group" (default, see module docstring), "batch" or "none".
    """

    in_channels: int = 0
    npoints: tuple[int, ...] = (512, 128, 32, 8)
    radii: tuple[tuple[float, ...], ...] = ((0.05, 0.1), (0.1, 0.2), (0.2, 0.4), (0.4, 0.8))
    nsamples: tuple[tuple[int, ...], ...] = ((16, 32), (16, 32), (16, 32), (16, 32))
    sa_mlps: tuple[tuple[tuple[int, ...], ...], ...] = (
        ((16, 16, 32), (32, 32, 64)),
        ((64, 64, 128), (64, 96, 128)),
        ((128, 196, 256), (128, 196, 256)),
        ((256, 256, 512), (256, 384, 512)),
    )
    fp_mlps: tuple[tuple[int, ...], ...] = ((128, 128), (256, 256), (512, 512), (512, 512))
    norm: str = "group"

    def __post_init__(self) -> None:
        levels = len(self.npoints)
        if levels < 1:
            raise ValueError("at least one set-abstraction level is needed")
        if not (len(self.radii) == len(self.nsamples) == len(self.sa_mlps) == len(self.fp_mlps) == levels):
            raise ValueError(
                "npoints, radii, nsamples, sa_mlps and fp_mlps need one entry per level, got "
                f"{levels}, {len(self.radii)}, {len(self.nsamples)}, {len(self.sa_mlps)}, {len(self.fp_mlps)}"
            )
        if self.in_channels < 0:
            raise ValueError(f"in_channels must be >= 0, got {self.in_channels}")
        if self.norm not in ("group", "batch", "none"):
            raise ValueError(f"norm must be 'group', 'batch' or 'none', got {self.norm!r}")

    @classmethod
    def official(cls, **overrides) -> "PointNet2Config":
        """The official GPNet backbone: 1024/256/64/16 centroids."""
        return cls(**{"npoints": (1024, 256, 64, 16), **overrides})

    @property
    def out_channels(self) -> int:
        return self.fp_mlps[0][-1]


class PointNet2Backbone(nn.Module):
    """PointNet++ MSG encoder-decoder giving one feature vector per input point.

    ``len(config.npoints)`` set-abstraction levels (N -> npoints[0] -> ... centroids), then as
    many feature-propagation levels back to the ``N`` input points, each with the skip features
    of its level (the input features at level 0).
    """

    def __init__(self, config: Optional[PointNet2Config] = None) -> None:
        super().__init__()
        self.config = config = config or PointNet2Config()
        self.sa = nn.ModuleList()
        channels = [config.in_channels]  # feature channels per level, 0 = input
        for npoint, radii, nsamples, mlps in zip(config.npoints, config.radii, config.nsamples, config.sa_mlps,
                                                 strict=True):
            level = SetAbstractionMSG(npoint, radii, nsamples, channels[-1], mlps, config.norm)
            self.sa.append(level)
            channels.append(level.out_channels)
        self.fp = nn.ModuleList()
        coarse = channels[-1]
        fps: list[FeaturePropagation] = []
        for i in reversed(range(len(config.fp_mlps))):  # coarsest first
            fp = FeaturePropagation(coarse + channels[i], config.fp_mlps[i], config.norm)
            fps.append(fp)
            coarse = fp.out_channels
        self.fp.extend(reversed(fps))  # self.fp[i]: level i + 1 -> level i
        self.out_channels = config.out_channels

    def forward(
        self, xyz: Tensor, features: Optional[Tensor] = None, fps_start_idx: Union[None, int, Tensor] = None
    ) -> Tensor:
        """Per-point features.

        Args:
            xyz: ``(B, N, 3)`` points in normalised coordinates, any ``N >= 1``.
            features: ``(B, N, config.in_channels)``, or None when ``in_channels == 0``.
            fps_start_idx: first FPS point of the first level (default index 0); the deeper
                levels start at their first centroid, which is that same point.

        Returns:
            ``(B, N, out_channels)``.
        """
        _check_cloud("xyz", xyz)
        _check_features("features", features, xyz, self.config.in_channels)
        xyzs, feats = [xyz], [features]
        for i, sa in enumerate(self.sa):
            out = sa(xyzs[-1], feats[-1], fps_start_idx if i == 0 else None)
            xyzs.append(out.xyz)
            feats.append(out.features)
        x = feats[-1]
        for i in reversed(range(len(self.fp))):
            x = self.fp[i](xyzs[i], xyzs[i + 1], x, feats[i])
        return x
