"""Sweep figures: each metric against each swept parameter, heatmaps over 2-D grids, and the
trade-off front of peak muscle activation against peak strap force."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from exojax.report.plots import CASE_COLORS

# the metrics a designer reads first (heatmaps and the front use them)
KEY_METRICS = ("peak_activation_max", "peak_strap_force_max_N", "peak_knee_jrf_N", "peak_grf_N.vertical",
               "peak_torque_Nm.knee_extension", "peak_torque_Nm.hip_abduction")


def derived(table):
    """Summary columns over groups: the most active of the six muscles, the largest strap force."""
    cols = {}
    act = [k for k in table if k.startswith("peak_activation.")]
    if act:
        cols["peak_activation_max"] = np.max([table[k] for k in act], axis=0)
    strap = [k for k in table if k.startswith("peak_strap_force_N.") and k.endswith(".magnitude")]
    if strap:
        cols["peak_strap_force_max_N"] = np.max([table[k] for k in strap], axis=0)
    return cols


def metric_names(table, params):
    skip = set(params) | {"design_id", "controller", "comfort_ok"}
    return [k for k in table if k not in skip and np.issubdtype(np.asarray(table[k]).dtype, np.number)]


def pareto_front(x, y):
    """Indices of the points not dominated when minimizing both x and y, sorted by x."""
    order = np.lexsort((y, x))
    front, best = [], np.inf
    for i in order:
        if y[i] < best:
            front.append(i)
            best = y[i]
    return np.array(front, dtype=int)


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=90)


def _by_controller(table):
    ctrl = np.asarray(table["controller"]).astype(str)
    return {c: ctrl == c for c in dict.fromkeys(ctrl)}


def metric_vs_parameter(path, table, param, metrics):
    ncols = 6
    nrows = math.ceil(len(metrics) / ncols)
    fig = Figure(figsize=(3.0 * ncols, 2.3 * nrows), layout="constrained")
    x = np.asarray(table[param], dtype=float)
    log = x.min() > 0 and x.max() / x.min() > 50
    for i, m in enumerate(metrics):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        for c, sel in _by_controller(table).items():
            ax.plot(x[sel], np.asarray(table[m], float)[sel], ".", ms=3, color=CASE_COLORS.get(c), label=c)
        ax.set_title(m, fontsize=7)
        ax.tick_params(labelsize=6)
        if log:
            ax.set_xscale("log")
    fig.axes[0].legend(fontsize=6)
    fig.suptitle(f"metrics against {param}")
    _save(fig, path)


def heatmap(path, table, params, metric, controller):
    sel = np.asarray(table["controller"]).astype(str) == controller
    a, b = (np.asarray(table[p], float)[sel] for p in params)
    ua, ub = np.unique(a), np.unique(b)
    z = np.full((len(ua), len(ub)), np.nan)
    z[np.searchsorted(ua, a), np.searchsorted(ub, b)] = np.asarray(table[metric], float)[sel]
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    im = ax.pcolormesh(np.arange(len(ub) + 1), np.arange(len(ua) + 1), z, shading="flat")
    ax.set_xticks(np.arange(len(ub)) + 0.5, [f"{v:.3g}" for v in ub], fontsize=6, rotation=90)
    ax.set_yticks(np.arange(len(ua)) + 0.5, [f"{v:.3g}" for v in ua], fontsize=6)
    ax.set_xlabel(params[1])
    ax.set_ylabel(params[0])
    fig.colorbar(im, ax=ax, label=metric)
    ax.set_title(f"{metric} ({controller})", fontsize=9)
    _save(fig, path)


def tradeoff_front(path, table):
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    x, y = np.asarray(table["peak_strap_force_max_N"], float), np.asarray(table["peak_activation_max"], float)
    for c, sel in _by_controller(table).items():
        color = CASE_COLORS.get(c)
        ax.plot(x[sel], y[sel], ".", ms=4, alpha=0.5, color=color, label=c)
        idx = np.nonzero(sel)[0][pareto_front(x[sel], y[sel])]
        ax.plot(x[idx], y[idx], "-o", ms=3, color=color, label=f"{c} front")
    ax.set_xlabel("peak strap force magnitude, largest strap (N)")
    ax.set_ylabel("peak activation, most active of the six muscles")
    ax.legend(fontsize=7)
    ax.set_title("trade-off: muscle activation vs strap force")
    _save(fig, path)


def sweep_figures(out, table, spec):
    """All sweep figures into ``out``; returns the paths written."""
    out = Path(out)
    table = {**table, **derived(table)}
    params = spec.names
    metrics = metric_names(table, params)
    paths = []
    for p in params:
        paths.append(out / f"metrics_vs_{p}.png")
        metric_vs_parameter(paths[-1], table, p, metrics)
    if not spec.samples and len(params) == 2:
        for c in _by_controller(table):
            for m in KEY_METRICS:
                if m in table:
                    paths.append(out / f"heatmap_{c}_{m}.png")
                    heatmap(paths[-1], table, params, m, c)
    if "peak_strap_force_max_N" in table and "peak_activation_max" in table:
        paths.append(out / "tradeoff_activation_vs_strap.png")
        tradeoff_front(paths[-1], table)
    return paths
