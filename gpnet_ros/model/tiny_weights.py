"""Zero the weights too small to matter, which make CPU matrix products slow.

Adam's coupled weight decay drives the weights of units that stop receiving gradient (dead
ReLUs) towards zero without ever reaching it. Their products with activations are float32
subnormals, which x86 CPUs handle in microcode, many times slower (figures for the shipped
model: models/README.md). A weight below ``TINY`` changes no output: its contribution (|w x| < 1e-20
for |x| < 1) is far below the float32 resolution of the sums it joins.
"""
from __future__ import annotations

import torch
from torch import nn

#: |w| below this is set to 0 (float32 normals start at 1.2e-38).
TINY = 1e-20


@torch.no_grad()
def zero_tiny_weights(module: nn.Module, threshold: float = TINY) -> int:
    """Set every floating-point parameter of ``module`` with |w| < ``threshold`` (and w != 0) to
    exactly 0, in place; returns how many were changed."""
    changed = 0
    for p in module.parameters():
        if not p.is_floating_point():
            continue
        small = (p.abs() < threshold) & (p != 0)
        n = int(small.sum())
        if n:
            p.masked_fill_(small, 0.0)
            changed += n
    return changed
