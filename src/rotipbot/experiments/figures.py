"""Figures for the benches: headless matplotlib and atomic PNG writes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rotipbot._atomic import write_atomic


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend: benches run on machines without a display."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path, dpi: int = 120) -> Path:
    fig.tight_layout()
    write_atomic(path, lambda p: fig.savefig(p, dpi=dpi, format="png"))
    pyplot().close(fig)
    return path
