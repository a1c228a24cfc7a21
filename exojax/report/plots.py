"""Report figures: each helper writes one PNG.

Figures are built with ``matplotlib.figure.Figure`` and rendered by the Agg backend,
so pyplot's global state (and any interactive backend) is never touched and there is
no figure left open afterwards.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from exojax.errors import InputError

# one colour per case, same in every figure
CASE_COLORS = {
    "noexo": "tab:blue",
    "passive": "tab:orange",
    "mic": "tab:green",
    "mac": "tab:red",
    "measured": "black",
    "predicted": "tab:purple",
}
_OTHER_COLORS = ["tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
_CASE_ORDER = list(CASE_COLORS)


def _ordered(labels):
    """Known cases first in fixed order, then the rest as given."""
    known = [c for c in _CASE_ORDER if c in labels]
    return known + [lab for lab in labels if lab not in CASE_COLORS]


def _colors(labels):
    others = iter(_OTHER_COLORS * (len(labels) // len(_OTHER_COLORS) + 1))
    return {lab: CASE_COLORS.get(lab) or next(others) for lab in _ordered(labels)}


def _check(path, x, series, where):
    if not series:
        raise InputError(path, f"{where}: no series to plot")
    for lab, y in series.items():
        if np.ndim(y) != 1 or len(y) != len(x):
            raise InputError(path, f"{where}: series {lab!r} has shape {np.shape(y)}, x has {len(x)} points")


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png", dpi=120)
    fig.clear()


def plot_cases(path, x, series, title, ylabel, xlabel="gait cycle (%)"):
    """Overlay ``series`` (label -> 1D array over ``x``) in one axes; write PNG to ``path``."""
    x = np.asarray(x, float)
    _check(path, x, series, title)
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    colors = _colors(list(series))
    for lab in _ordered(list(series)):
        ax.plot(x, np.asarray(series[lab], float), color=colors[lab], label=lab, lw=1.6)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel, xlim=(x[0], x[-1]) if len(x) > 1 else None)
    ax.grid(alpha=0.3)
    ax.legend(frameon=False)
    _save(fig, path)


def plot_panels(path, x, panels, title, ylabel, ncols=3, xlabel="gait cycle (%)"):
    """Grid of subplots, one per panel (title -> {label -> 1D array}), shared legend; write PNG."""
    x = np.asarray(x, float)
    if not panels:
        raise InputError(path, f"{title}: no panels to plot")
    for name, series in panels.items():
        _check(path, x, series, f"{title} / {name}")
    n = len(panels)
    ncols = max(1, min(int(ncols), n))
    nrows = math.ceil(n / ncols)
    labels = []
    for series in panels.values():
        labels += [lab for lab in series if lab not in labels]
    # two legend entries per panel column fit the figure's width (one column: 2 x 2, not clipped)
    leg_cols = min(len(labels), 6, 2 * ncols)
    # fixed margins in inches (a constrained layout costs as much as the drawing)
    bottom = 0.5 + 0.25 * math.ceil(len(labels) / leg_cols)
    w, h = 3.6 * ncols, 2.9 * nrows + 0.6
    fig = Figure(figsize=(w, h))
    fig.subplots_adjust(left=1.0 / w, right=1 - 0.15 / w, top=1 - 0.65 / h, bottom=bottom / h,
                        wspace=0.5 / (w / ncols - 0.5), hspace=0.55 / (h / nrows - 0.55))
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    colors = _colors(labels)
    handles = {}
    for i, (name, series) in enumerate(panels.items()):
        ax = axes[i // ncols][i % ncols]
        for lab in _ordered(list(series)):
            (line,) = ax.plot(x, np.asarray(series[lab], float), color=colors[lab], label=lab, lw=1.4)
            handles.setdefault(lab, line)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        if i % ncols == 0:
            ax.set_ylabel(ylabel)
        if i // ncols == nrows - 1 or i + ncols >= n:
            ax.set_xlabel(xlabel)
            ax.tick_params(labelbottom=True)
    for j in range(n, nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    order = _ordered(list(handles))
    fig.suptitle(title, y=1 - 0.1 / h, va="top")
    fig.legend([handles[lab] for lab in order], order, loc="lower center", bbox_to_anchor=(0.5, 0.02 / h),
               ncols=leg_cols, frameon=False)
    _save(fig, path)
