"""Zero the weights too small to matter, which make CPU matrix products slow.

Adam's coupled weight decay drives the weights of units that stop receiving gradient (dead
ReLUs) towards zero without ever reaching it: the shipped model had 673k of its 1.47M weights
between 1e-38 and 1e-35. Their products with activations are float32 subnormals, which x86 CPUs
handle in microcode: one 128 x 64 layer of the antipodal head took 48 ms on 25k proposals
instead of 2 ms, and a whole prediction (2048 points, gripper checks on) 422 ms instead of 149 ms
(models/README.md). A weight below ``TINY`` changes no output: its contribution (|w x| < 1e-20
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
