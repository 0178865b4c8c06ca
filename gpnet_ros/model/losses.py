"""GPNet's loss (paper eqs. 8-11): L = L_AP + alpha * L_CLS + beta * L_REG."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def antipodal_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of antipodal validity (eq. 8)."""
    if logits.numel() == 0:
        return logits.sum() * 0.0
    return F.binary_cross_entropy_with_logits(logits, labels)


def regression_loss(offset: torch.Tensor, offset_target: torch.Tensor, pitch: torch.Tensor,
                    pitch_targets: torch.Tensor, pitch_mask: torch.Tensor, delta: float = 0.05) -> torch.Tensor:
    """Eq. (9): ||Delta* - Delta|| + (1/K) sum_k w_k d_k over the K ground-truth pitches of the
    proposal, with w_k inversely proportional to d_k (detached, normalised to mean 1 over the
    K targets), so the nearest target pulls hardest. The paper's d_k = |cos phi - cos phi*_k|;
    here d_k = |cos phi - cos phi*_k| + |sin phi - sin phi*_k| since our pitches have a sign.

    offset, offset_target (P,3); pitch (P,2) unit (cos, sin); pitch_targets (P,K) radians;
    pitch_mask (P,K) bool (at least one True per row)."""
    if offset.numel() == 0:
        return offset.sum() * 0.0
    l_off = (offset - offset_target).norm(dim=1)
    d = (pitch[:, :1] - torch.cos(pitch_targets)).abs() + (pitch[:, 1:] - torch.sin(pitch_targets)).abs()
    m = pitch_mask.float()
    w = m / (d.detach() + delta)
    w = w * m.sum(1, keepdim=True) / w.sum(1, keepdim=True).clamp_min(1e-9)
    l_pitch = (w * d).sum(1) / m.sum(1).clamp_min(1.0)
    return (l_off + l_pitch).mean()


def classification_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of grasp classification of the regressed grasps (eq. 10)."""
    if logits.numel() == 0:
        return logits.sum() * 0.0
    return F.binary_cross_entropy_with_logits(logits, labels)
