"""matplotlib for the figures and reports: the headless backend, figures written atomically."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt

from ._io import atomic_path


def pyplot():  # type: ignore[no-untyped-def]
    """``matplotlib.pyplot`` on the Agg backend (no display needed), chosen on first use."""
    matplotlib.use("Agg")
    return plt


def save_figure(fig, path: Path, dpi: int) -> Path:  # type: ignore[no-untyped-def]
    """Write ``fig`` to ``path`` (format from its suffix) atomically at ``dpi``, then close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path
