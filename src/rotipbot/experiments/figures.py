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


def grouped_bars(
    ax: Any,
    groups: list[str],
    series: dict[str, list[float]],
    reference: dict[str, list[float | None]] | None = None,
    reference_label: str = "paper",
) -> None:
    """One bar per group and series (NaN: no bar) and, where given, the reference value of
    that bar as a black line across it: our numbers and the paper's read off in one look."""
    import numpy as np
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    width = 0.8 / max(len(series), 1)
    x = np.arange(len(groups), dtype=float)
    handles: list[Any] = []
    for k, (name, values) in enumerate(series.items()):
        if len(values) != len(groups):
            raise ValueError(f"series '{name}' has {len(values)} values for {len(groups)} groups")
        pos = x - 0.4 + width * (k + 0.5)
        v = np.asarray(values, dtype=float)
        ax.bar(pos[np.isfinite(v)], v[np.isfinite(v)], width * 0.9, color=f"C{k}")
        handles.append(Patch(color=f"C{k}", label=name))
        ref = (reference or {}).get(name)
        if ref is not None:
            r = np.array([np.nan if y is None else y for y in ref], dtype=float)
            ok = np.isfinite(r)
            ax.hlines(r[ok], pos[ok] - width * 0.5, pos[ok] + width * 0.5, colors="k", linewidth=2, zorder=3)
    if reference:
        handles.append(Line2D([], [], color="k", linewidth=2, label=reference_label))
    ax.set_xticks(x, groups, rotation=20, ha="right")
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))


def bar_figure(
    path: Path,
    groups: list[str],
    series: dict[str, list[float]],
    reference: dict[str, list[float | None]] | None = None,
    *,
    ylabel: str,
    title: str,
    width: float = 7.0,
) -> Path:
    """A bench's rates as ``grouped_bars`` on one axis from 0 to 1, saved as a PNG."""
    fig, ax = pyplot().subplots(figsize=(width, 3.6))
    grouped_bars(ax, groups, series, reference)
    ax.set(ylabel=ylabel, ylim=(0, 1.1), title=title)
    return save_figure(fig, path, dpi=110)
