"""Shared plumbing for the PNGs the project writes (inspect, evaluation plots, training curves):
matplotlib without a screen, and one way to save a figure."""
from __future__ import annotations

from pathlib import Path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, png: Path, dpi: int = 110) -> Path:
    """Lay out, write ``png`` (creating its folder) and close ``fig``."""
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=dpi)
    pyplot().close(fig)
    return png
